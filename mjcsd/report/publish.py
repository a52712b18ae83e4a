"""Publish a study's generated report into the documentation, stamped with where it came from.

The README's results point at pages under ``docs/`` that the studies write themselves
(``experiments/reproduce_paper.py --publish docs``): nothing in them is copied by hand.  Each
page opens with a stamp that says which commit of the code produced it (and whether the working
tree had changes), on which machine, with which Python and when, so a reader can tell a stale page
from a current one and rerun the exact command that wrote it.  Figures go beside the page in a
folder of its name, and the report's figure links are rewritten to point there.

Standard library only (the report layer imports no study); `subprocess` asks git for the commit
and answers "not a git checkout" where there is none (an installed wheel).
"""

from __future__ import annotations

import datetime
import os
import platform
import re
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

from mjcsd.io import write_bytes_atomic, write_text_atomic

__all__ = ["Stamp", "provenance", "publish_page"]

Stamp = Mapping[str, Any]


def _git(root: Path, *args: str) -> str | None:
    try:
        done = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace").splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _memory_gib() -> float | None:
    try:
        for line in Path("/proc/meminfo").read_text(encoding="utf-8").splitlines():
            if line.startswith("MemTotal:"):
                return round(int(line.split()[1]) / 2**20, 1)
    except (OSError, ValueError, IndexError):
        pass
    return None


def provenance(root: str | os.PathLike[str] | None = None, *, command: Sequence[str] | None = None) -> dict[str, Any]:
    """Where a result comes from: the commit of the code at `root` (default: the package's
    checkout), whether its tracked files had changes, the machine (CPU model, cores, memory, OS),
    Python, the time (UTC) and the command line (default: this process's)."""
    root = Path(root) if root is not None else Path(__file__).resolve().parents[2]
    commit = _git(root, "rev-parse", "HEAD")
    dirty = None
    if commit is not None:
        status = _git(root, "status", "--porcelain", "--untracked-files=no")
        dirty = bool(status) if status is not None else None
    argv = list(sys.argv if command is None else command)
    if argv:
        argv[0] = os.path.relpath(argv[0], root) if os.path.isabs(argv[0]) else argv[0]
    return {
        "commit": commit,
        "working_tree_changed": dirty,
        "machine": f"{_cpu_model()}, {os.cpu_count()} cores, {_memory_gib()} GiB, {platform.system()} {platform.release()}",
        "python": platform.python_version(),
        "utc": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "command": shlex.join(argv) if argv else None,
    }


def _stamp_markdown(stamp: Stamp) -> str:
    if stamp.get("commit"):
        code = f"commit `{stamp['commit'][:12]}`" + (" with local changes" if stamp.get("working_tree_changed") else "")
    else:
        code = "code not in a git checkout"
    command = f" by `{stamp['command']}`" if stamp.get("command") else ""
    return (f"> Generated{command} from {code}, on {stamp['machine']}, Python {stamp['python']}, "
            f"{stamp['utc']}. Do not edit by hand: rerun the command.")


def publish_page(markdown: str, figures: Mapping[str, bytes], docs_dir: str | os.PathLike[str], page: str, *,
                 stamp: Stamp, figure_folder: str = "figures") -> Path:
    """Write `markdown` as ``docs_dir/page`` (a ``.md`` name) below a provenance `stamp`, and each
    of `figures` (name -> PNG bytes, as the report links them, ``figure_folder/<name>.png``) as
    ``docs_dir/<page stem>/<name>.png``, rewriting the links; returns the page's path.  Every file
    is written atomically; figures first, so a page never links a figure that is not there."""
    if not page.endswith(".md") or "/" in page or page.startswith("."):
        raise ValueError(f"page must be a plain .md file name, got {page!r}")
    docs = Path(docs_dir)
    if docs.exists() and not docs.is_dir():
        raise ValueError(f"{docs} is not a folder")
    stem = page[:-3]
    for name in figures:
        if not re.fullmatch(r"[A-Za-z0-9_.-]+", name) or name.startswith("."):
            raise ValueError(f"figure names are plain file names, got {name!r}")
    for name, png in figures.items():
        write_bytes_atomic(docs / stem / f"{name}.png", png)
    body = markdown.replace(f"]({figure_folder}/", f"]({stem}/")
    lines = body.splitlines()
    # The stamp goes under the page's title, where a reader looks first.
    at = 1 if lines and lines[0].startswith("# ") else 0
    lines[at:at] = ["", _stamp_markdown(stamp), ""]
    text = re.sub(r"\n{3,}", "\n\n", "\n".join(lines).strip() + "\n")
    return write_text_atomic(docs / page, text)
