"""pe_game.atomic: a write replaces the file whole or not at all, and leaves no temporary behind."""

from __future__ import annotations

import os

import pytest

from pe_game import atomic
from pe_game.atomic import (
    REPORT_MARKER,
    FolderInUse,
    atomic_file,
    atomic_folder,
    remove_debris,
    write_bytes_atomic,
    write_text_atomic,
)


def test_success_replaces_and_creates_folders(tmp_path):
    path = tmp_path / "a" / "b" / "out.txt"
    write_text_atomic(path, "one")
    write_text_atomic(path, "two")
    write_bytes_atomic(tmp_path / "a" / "blob.bin", b"\x00\x01")
    assert path.read_text() == "two" and (tmp_path / "a" / "blob.bin").read_bytes() == b"\x00\x01"
    assert sorted(p.name for p in path.parent.iterdir()) == ["out.txt"]


def test_failure_keeps_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "out.txt"
    write_text_atomic(path, "old")
    with pytest.raises(RuntimeError, match="half-way"):
        with atomic_file(path, "w") as fh:
            fh.write("new, half")
            raise RuntimeError("half-way")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_written_files_get_the_mode_the_umask_gives(tmp_path):
    import os

    from pe_game.atomic import write_text_atomic

    old = os.umask(0o022)
    try:
        path = write_text_atomic(tmp_path / "a.txt", "x")
        assert (path.stat().st_mode & 0o777) == 0o644
        os.umask(0o077)
        assert (write_text_atomic(tmp_path / "b.txt", "x").stat().st_mode & 0o777) == 0o600
    finally:
        os.umask(old)


_KILL_MID_WRITE = """
import os, signal, sys
from pe_game.atomic import atomic_file, atomic_folder
target, what = sys.argv[1], sys.argv[2]
if what == "file":
    with atomic_file(target, "w") as fh:
        fh.write("half")
        fh.flush()
        os.kill(os.getpid(), signal.SIGKILL)
with atomic_folder(target) as stage:
    (stage / "report.json").write_text("new")
    os.kill(os.getpid(), signal.SIGKILL)
"""


def _killed_writer(target, what: str) -> None:
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", _KILL_MID_WRITE, str(target), what], check=False)
    assert proc.returncode == -9


def test_a_killed_writers_debris_goes_at_the_next_write(tmp_path):
    path = tmp_path / "out.txt"
    write_text_atomic(path, "old")
    _killed_writer(path, "file")
    names = sorted(p.name for p in tmp_path.iterdir())
    assert len(names) == 2 and names[0].startswith(".out.txt.") and names[0].endswith(".tmp")
    assert path.read_text() == "old"
    write_text_atomic(tmp_path / "other.txt", "x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other.txt", "out.txt"]


def test_a_live_writers_temporary_is_left_alone(tmp_path):
    live = tmp_path / f".out.txt.{atomic._host()}-{os.getpid()}.abc.tmp"
    live.write_text("being written")
    assert remove_debris(tmp_path) == 0 and live.exists()


def test_a_report_folder_is_replaced_whole_or_not_at_all(tmp_path):
    out = tmp_path / "report"
    with atomic_folder(out) as stage:
        (stage / "report.json").write_text("old")
        (stage / "old.png").write_text("old figure")
    with pytest.raises(RuntimeError):
        with atomic_folder(out) as stage:
            (stage / "report.json").write_text("new")
            raise RuntimeError("half-way")
    assert (out / "report.json").read_text() == "old"
    _killed_writer(out, "folder")
    assert (out / "report.json").read_text() == "old" and (out / "old.png").exists()
    with atomic_folder(out) as stage:
        (stage / "report.json").write_text("new")
    assert sorted(p.name for p in out.iterdir()) == [REPORT_MARKER, "report.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]  # the killed run's stage is gone


def test_a_report_never_replaces_a_folder_of_other_files(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(FolderInUse, match=r"holds files pe-game did not write \(notes.txt\)"):
        with atomic_folder(tmp_path):
            raise AssertionError("not reached")
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]


def test_a_report_folder_of_an_older_version_is_replaced(tmp_path):
    out = tmp_path / "report"
    (out / "env1-res1-dmp").mkdir(parents=True)
    for name in ("comparison.md", "comparison.json"):
        (out / name).write_text("old")
    for name in ("report.json", "report.md", "confusion.png", "trajectories.npz"):
        (out / "env1-res1-dmp" / name).write_text("old")
    with atomic_folder(out) as stage:
        (stage / "report.json").write_text("new")
    assert (out / "report.json").read_text() == "new" and not (out / "comparison.md").exists()
    old = tmp_path / "old"
    old.mkdir()
    (old / "report.json").write_text("old")
    (old / "notes.txt").write_text("mine")  # not a file a report writes
    with pytest.raises(FolderInUse, match="notes.txt"):
        with atomic_folder(old):
            pass
