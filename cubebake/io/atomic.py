"""Atomic output: write to a temporary name in the destination folder, rename into place.

An interrupted or failed write leaves the destination as it was (absent, or the user's previous
file) and removes its temporary file, so no reader ever sees a partial output.
"""

from __future__ import annotations

import contextlib
import errno
import os
import pathlib
import tempfile
from collections.abc import Iterator

from ..errors import OutputError

_OS_PROBLEMS = {
    errno.EACCES: ("permission denied", "choose a folder you can write to, or fix its permissions"),
    errno.EPERM: (
        "operation not permitted (read-only or immutable folder)",
        "choose a folder you can write to (check lsattr / the mount options)",
    ),
    errno.EROFS: ("the file system is read-only", "choose a folder on a writable file system"),
    errno.ENOSPC: ("no space left on the device", "free some space or choose another folder"),
    errno.EDQUOT: ("disk quota exceeded", "free some space or choose another folder"),
    errno.ENOTDIR: ("a part of the path is a file, not a folder", "pass a path whose parents are folders"),
    errno.EISDIR: ("is a folder, not a file", "pass a file name, or remove the folder"),
    errno.ENAMETOOLONG: ("the file name is too long", "choose a shorter name"),
}


def output_error(err: OSError, path: str | os.PathLike) -> OutputError:
    """The one-line OutputError for an OSError met while writing ``path`` (the file or folder)."""
    problem, fix = _OS_PROBLEMS.get(
        err.errno, (f"cannot write ({err.strerror or err})", "check the folder and the free space")
    )
    return OutputError(problem, path=path, fix=fix)


@contextlib.contextmanager
def writing(path: str | os.PathLike) -> Iterator[None]:
    """Turn any OSError raised inside the block into :func:`output_error` naming ``path``."""
    try:
        yield
    except OSError as err:
        raise output_error(err, path) from err


def make_folder(path: str | os.PathLike) -> pathlib.Path | None:
    """Create the folder ``path`` and its missing parents; OutputError when that is impossible.

    Returns the outermost folder created (what to remove to undo it), or None if it existed.
    An existing path that is not a folder is an OutputError.
    """
    folder = pathlib.Path(path)
    if folder.is_dir():
        return None
    if folder.exists():
        raise OutputError("exists and is not a folder", path=folder, fix="pass a folder, or remove the file")
    outermost = folder
    while not outermost.parent.exists() and outermost.parent != outermost:
        outermost = outermost.parent
    with writing(folder):
        folder.mkdir(parents=True)
    return outermost


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[pathlib.Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    suffix : extension of the temporary file (default: that of ``path``), for writers such as
        OpenImageIO that choose the format by extension.
    On any exception the temporary file is removed and the exception propagates; an OSError of
    creating or renaming the file becomes an OutputError naming ``path``.
    """
    dest = pathlib.Path(path)
    folder = dest.parent if str(dest.parent) else pathlib.Path(".")
    if not folder.is_dir():
        problem = "is not a folder" if folder.exists() else "output folder does not exist"
        raise OutputError(problem, path=folder, fix="create it or pass another output path")
    if dest.is_dir():
        raise OutputError("is a folder, not a file", path=dest, fix="pass a file name, or remove the folder")
    tmp_path = None
    try:  # the temporary file is removed whatever interrupts the block, even as soon as it exists
        with writing(dest):
            fd, tmp = tempfile.mkstemp(
                prefix=f".{dest.name}.", suffix=dest.suffix if suffix is None else suffix, dir=folder
            )
            tmp_path = pathlib.Path(tmp)
            os.close(fd)
        yield tmp_path
        with writing(dest):
            os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; give the file ordinary permissions
            os.replace(tmp_path, dest)
    except BaseException:
        if tmp_path is not None:
            with contextlib.suppress(FileNotFoundError):
                tmp_path.unlink()
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`)."""
    with atomic_path(path) as tmp, writing(path):
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
