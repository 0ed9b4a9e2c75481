"""pe_game.atomic: a write replaces the file whole or not at all, and leaves no temporary behind."""

from __future__ import annotations

import pytest

from pe_game.atomic import atomic_file, write_bytes_atomic, write_text_atomic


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
