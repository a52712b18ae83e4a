"""The independent blackbox decoder the log-reader tests compare against, and the real logs.

orangebox (PyPI, GPL-3.0, pure Python) cannot be installed by pip as published: its 0.5.0 wheel
declares a console script without a callable and pip refuses it.  Its modules import fine from
the wheel file itself (a zip), so the tests download the wheel once into ``.cache/oracle/`` (never
installed, never a dependency of the package) and put it on ``sys.path``; where the download
fails (no network) the tests that need it skip, saying so.  The real logs (GPL data, not in this
repository) are found as ``../shared/real-logs`` from the repository root, or in
``$MJCSD_REAL_LOGS``.
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
ORACLE_DIR = ROOT / ".cache" / "oracle"
ORANGEBOX = "orangebox==0.5.0"


def real_logs_dir() -> Path | None:
    for candidate in (os.environ.get("MJCSD_REAL_LOGS"), ROOT.parent / "shared" / "real-logs"):
        if candidate and Path(candidate).is_dir() and sorted(Path(candidate).glob("*.BFL")):
            return Path(candidate)
    return None


def real_logs() -> list[Path]:
    folder = real_logs_dir()
    return sorted(folder.glob("*.BFL")) if folder else []


def require_real_logs() -> list[Path]:
    logs = real_logs()
    if not logs:
        pytest.skip("no real blackbox logs: ../shared/real-logs is absent and $MJCSD_REAL_LOGS is unset")
    return logs


_ORANGEBOX = None


def orangebox():
    """The orangebox package, imported from its wheel; skips the test where it cannot be had."""
    global _ORANGEBOX
    if _ORANGEBOX is not None:
        return _ORANGEBOX
    wheels = sorted(ORACLE_DIR.glob("orangebox-0.5.0-*.whl"))
    if not wheels:
        ORACLE_DIR.mkdir(parents=True, exist_ok=True)
        try:
            subprocess.run([sys.executable, "-m", "pip", "download", ORANGEBOX, "--no-deps", "-d", str(ORACLE_DIR)],
                           capture_output=True, timeout=120, check=True)
        except (subprocess.SubprocessError, OSError) as error:
            pytest.skip(f"orangebox (the test oracle) could not be downloaded: {type(error).__name__}")
        wheels = sorted(ORACLE_DIR.glob("orangebox-0.5.0-*.whl"))
        if not wheels:
            pytest.skip("orangebox (the test oracle) could not be downloaded")
    if str(wheels[0]) not in sys.path:
        sys.path.insert(0, str(wheels[0]))
    import orangebox as module

    logging.getLogger("orangebox").setLevel(logging.ERROR)
    _ORANGEBOX = module
    return module


def orangebox_decode(path: Path, log_number: int = 1, *, limit: int | None = None):
    """orangebox's frames of one log: (field names, int64 rows, its frames' byte offsets, how it ended).

    Offsets are where each frame's marker byte is in the log's frame data (the reader's position
    before the frame, as orangebox keeps it).  Missing slow/GPS values ('' before the first such
    frame) are 0.  orangebox raises at the end of a log without an end marker, and on some damage;
    what it yielded before that is returned, with the exception's name.
    """
    module = orangebox()
    parser = module.Parser.load(str(path), log_number)
    reader = parser.reader
    starts = []
    parse_frame = parser._parse_frame

    def recording(fdefs, reader_):  # orangebox parses each frame from just after its marker byte
        starts.append(reader_.tell() - 1)
        return parse_frame(fdefs, reader_)

    parser._parse_frame = recording
    rows, offsets = [], []
    ending = "end marker"
    frames = parser.frames()
    try:
        while limit is None or len(rows) < limit:
            frame = next(frames)
            rows.append([0 if value == "" else value for value in frame.data])
            offsets.append(starts[-1])
    except StopIteration:
        pass
    except Exception as error:  # noqa: BLE001 - orangebox's way of ending a damaged log
        ending = type(error).__name__
    width = len(parser.field_names)
    table = np.array(rows, dtype=object).reshape(len(rows), width) if rows else np.zeros((0, width), object)
    return parser.field_names, table, np.array(offsets, np.int64), ending
