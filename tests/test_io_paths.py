"""`mjcsd.io`: the one check of an output folder (`check_out_dir`, behind every ``--out``) and the one
clean-up of abandoned temp files (`remove_abandoned_temp_files`, behind every atomic write)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mjcsd import io


@pytest.mark.parametrize("path, fragment", [
    ("", "empty"),
    ("  ", "empty"),
    ("a\0b", "NUL"),
    ("x" * 256, "256 bytes, longer than the 255"),
    ("/".join(["d" * 250] * 17), "longer than the 4095"),
    ("é" * 128, "256 bytes"),  # bytes, not characters, count
])
def test_check_out_dir_refuses_paths_no_file_system_takes(path, fragment, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match=fragment):
        io.check_out_dir(path)
    assert list(tmp_path.iterdir()) == []


def test_check_out_dir_refuses_links_to_nothing_and_files_and_takes_good_folders(tmp_path):
    (tmp_path / "dangling").symlink_to(tmp_path / "missing")
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    (tmp_path / "a_file").write_text("x")
    (tmp_path / "real").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "real")
    for bad, fragment in (("dangling", "symbolic link to .*missing, which does not exist"),
                          ("dangling/sub/deeper", "a folder above"), ("loop", "symbolic link"),
                          ("a_file", "exists and is not a folder"), ("a_file/sub", "which is not a folder")):
        with pytest.raises(ValueError, match=fragment):
            io.check_out_dir(tmp_path / bad)
    for good in ("real", "link", "link/new/sub", "new"):
        assert io.check_out_dir(tmp_path / good) == tmp_path / good
    assert sorted(path.name for path in tmp_path.iterdir()) == ["a_file", "dangling", "link", "loop", "real"]
    assert not any((tmp_path / "real").iterdir())  # the write test left nothing


def _temp_name(target: str, pid: int, host: str | None = None) -> str:
    return f".{target}.ab12cd.{pid}-{io._host_tag(host)}.tmp"


def test_abandoned_temp_files_go_and_live_writers_keep_theirs(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True)
    dead_pid = int(dead.stdout)  # that process has exited (a reused pid would only keep a file)
    (tmp_path / "sub" / "deeper").mkdir(parents=True)
    gone = [tmp_path / _temp_name("ac1.png", dead_pid), tmp_path / "sub" / _temp_name("t.csv", dead_pid),
            tmp_path / ".old.csv.x1y2.tmp", tmp_path / _temp_name("far.csv", 1, host="another-host")]
    kept = [tmp_path / _temp_name("mine.png", os.getpid()), tmp_path / ".fresh.csv.q1w2.tmp",
            tmp_path / _temp_name("near.csv", 1, host="another-host-2"), tmp_path / "table.csv",
            tmp_path / "sub" / "deeper" / _temp_name("too_deep.csv", dead_pid)]
    for path in gone + kept:
        path.write_text("x")
    day_and_more = time.time() - io.FOREIGN_TEMP_AGE_S - 60
    for path in (gone[2], gone[3]):
        os.utime(path, (day_and_more, day_and_more))
    assert io.remove_abandoned_temp_files(tmp_path, depth=1) == len(gone)
    assert not any(path.exists() for path in gone) and all(path.exists() for path in kept)
    assert io.remove_abandoned_temp_files(tmp_path / "missing") == 0  # nothing to list: nothing done
    assert io.remove_abandoned_temp_files(tmp_path, depth=2, writers_gone=True) == 4  # a lock holder: all


def test_a_writer_names_its_temp_files_by_pid_and_host_within_the_name_limit(tmp_path, monkeypatch):
    seen = []
    real_replace = os.replace

    def spy(source, target):
        seen.append(Path(source).name)
        return real_replace(source, target)

    monkeypatch.setattr(os, "replace", spy)
    io.write_text_atomic(tmp_path / ("n" * 250), "x")
    match = io._TEMP_FILE.match(seen[0])
    assert match and int(match.group("pid")) == os.getpid() and match.group("host") == io._host_tag()
    assert len(seen[0].encode()) <= io.NAME_MAX
