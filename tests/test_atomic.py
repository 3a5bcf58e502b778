"""Atomic writes: a failed write leaves the user's file and no temporary behind."""

from __future__ import annotations

import pytest

from cubebake.errors import OutputError
from cubebake.io.atomic import atomic_path, write_bytes_atomic


def test_write_replaces_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "a.bin"
    target.write_bytes(b"old")
    write_bytes_atomic(target, b"new")
    assert target.read_bytes() == b"new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin"]
    import os

    mask = os.umask(0)
    os.umask(mask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~mask


def test_failure_keeps_the_old_file(tmp_path):
    target = tmp_path / "a.exr"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            assert tmp.suffix == ".exr" and tmp.parent == tmp_path
            tmp.write_bytes(b"partial")
            raise RuntimeError("interrupted")
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.exr"]


def test_missing_folder_is_a_clear_error(tmp_path):
    with pytest.raises(OutputError, match="output folder does not exist"):
        write_bytes_atomic(tmp_path / "nope" / "a.bin", b"x")
