"""Staging folders: where a bake writes its files before publishing them, and how a later bake
tells the folders of dead bakes from those of running ones.

A bake stages its files in ``<out>/.<name>.<random>.cubebake-tmp`` (:func:`staging_folder`) and
removes the folder when it ends, also when it fails or is interrupted (SIGINT, SIGTERM, SIGHUP:
see ``cubebake.cli.run``). A bake killed outright (SIGKILL, a power cut, the OOM killer) cannot,
so every bake first removes the staging folders that dead bakes left in its output folder
(:func:`remove_stale_staging`), and never one whose bake is alive.

Ownership. The owning bake holds an exclusive ``flock`` on the file ``.owner`` in its folder for
as long as it runs; the kernel releases it when the process dies, however it dies. The file is
locked under a temporary name first and then renamed to ``.owner``, so no other bake ever sees
an ``.owner`` that is not yet locked. It also records ``pid start-token host`` (the start token
is the process's start time in clock ticks from /proc, so a reused pid is not taken for the
owner), which decides where ``flock`` is unavailable (some network file systems, Windows).

A folder is stale when
  * its ``.owner`` can be locked (the owner is dead), or, without flock, its record names this
    host and a pid that is not alive or that started at another time than the record says;
  * it has no ``.owner`` and is older than UNOWNED_GRACE seconds: a bake killed in the
    microseconds between creating its folder and claiming it, or an older cubebake's folder.
Anything else (another host's record, a folder that cannot be read) is left alone. Removing a
stale folder never fails a bake: errors are ignored, the folder stays for the next one.
"""

from __future__ import annotations

import contextlib
import os
import pathlib
import shutil
import socket
import tempfile
import time
from collections.abc import Iterator

try:
    import fcntl
except ImportError:  # Windows: the pid record decides
    fcntl = None

STAGING_SUFFIX = ".cubebake-tmp"
"""Suffix of the staging folders (``.<name>.<random>.cubebake-tmp``)."""

OWNER_FILE = ".owner"
"""The file in a staging folder that its bake holds locked and that records its pid."""

UNOWNED_GRACE = 600.0
"""Seconds after which a staging folder without an owner file counts as stale."""


def _start_token(pid: int) -> str:
    """The start time of process ``pid`` (field 22 of /proc/<pid>/stat, clock ticks since boot),
    or "" where /proc does not tell (then a live pid counts as the owner)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            stat = fh.read().decode("ascii", "replace")
    except OSError:
        return ""
    # the command name (field 2) is in parentheses and may hold spaces: split after its ")"
    fields = stat[stat.rfind(")") + 2 :].split()
    return fields[19] if len(fields) > 19 else ""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    except OSError:
        return True  # cannot tell: keep the folder
    return True


def _owner_record() -> str:
    pid = os.getpid()
    return f"{pid} {_start_token(pid) or '-'} {socket.gethostname()}\n"


def _record_is_dead(text: str) -> bool:
    """True when an owner record names a process of this host that is not running any more."""
    parts = text.split()
    if len(parts) != 3 or not parts[0].isdigit():
        return False
    pid, token, host = int(parts[0]), parts[1], parts[2]
    if host != socket.gethostname() or pid == os.getpid():
        return False
    if not _alive(pid):
        return True
    return token != "-" and _start_token(pid) not in ("", token)


def is_stale(folder: str | os.PathLike, now: float | None = None) -> bool:
    """True when ``folder`` (a staging folder) belongs to no running bake (module docstring)."""
    folder = pathlib.Path(folder)
    owner = folder / OWNER_FILE
    try:
        fd = os.open(owner, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except FileNotFoundError:
        try:
            age = (time.time() if now is None else now) - folder.lstat().st_mtime
        except OSError:
            return False
        return age > UNOWNED_GRACE
    except OSError:
        return False
    try:
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return False  # its bake holds the lock: alive
            except OSError:
                pass  # no flock on this file system: the record decides
            else:
                return True  # nobody holds it: the owner is dead (the lock goes with our fd)
        try:
            text = os.read(fd, 256).decode("ascii", "replace")
        except OSError:
            return False
        return _record_is_dead(text)
    finally:
        os.close(fd)


def remove_stale_staging(out_dir: str | os.PathLike) -> list[pathlib.Path]:
    """Remove the staging folders of dead bakes in ``out_dir`` (every bake name); returns them.

    Only hidden folders named ``.*.cubebake-tmp`` (not links) are considered; errors are ignored.
    """
    removed = []
    try:
        entries = list(os.scandir(out_dir))
    except OSError:
        return removed
    for entry in entries:
        if not (entry.name.startswith(".") and entry.name.endswith(STAGING_SUFFIX)):
            continue
        try:
            if not entry.is_dir(follow_symlinks=False):
                continue
        except OSError:
            continue
        path = pathlib.Path(entry.path)
        if is_stale(path):
            shutil.rmtree(path, ignore_errors=True)
            if not path.exists():
                removed.append(path)
    return removed


def _claim(stage: pathlib.Path):
    """Lock and record the owner file of ``stage``: the open file object, which the bake keeps
    (closing it, or dying, releases the lock)."""
    fd, tmp = tempfile.mkstemp(prefix=".owner.", dir=stage)
    fh = os.fdopen(fd, "w", encoding="ascii")
    try:
        if fcntl is not None:
            with contextlib.suppress(OSError):  # no flock here: the record alone stands
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        fh.write(_owner_record())
        fh.flush()
        os.replace(tmp, stage / OWNER_FILE)
    except BaseException:
        fh.close()
        raise
    return fh


class StagingFolder:
    """A staging folder owned by this process: ``path`` (``out_dir/.<name>.<random>.cubebake-tmp``).

    :meth:`create` removes the stale folders of dead bakes first, makes the folder and claims it;
    :meth:`remove` removes it with everything in it (and releases the claim). OSError of creating
    it propagates (the caller names the folder).
    """

    def __init__(self, path: pathlib.Path, owner):
        self.path = path
        self._owner = owner

    @classmethod
    def create(cls, out_dir: str | os.PathLike, name: str) -> StagingFolder:
        remove_stale_staging(out_dir)
        stage = pathlib.Path(tempfile.mkdtemp(prefix=f".{name}.", suffix=STAGING_SUFFIX, dir=out_dir))
        try:
            return cls(stage, _claim(stage))
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise

    def remove(self) -> None:
        # the claim first: Windows cannot remove an open file (another bake may now take the
        # folder for stale and remove it too, which does no harm)
        self._owner.close()
        shutil.rmtree(self.path, ignore_errors=True)


@contextlib.contextmanager
def staging_folder(out_dir: str | os.PathLike, name: str) -> Iterator[pathlib.Path]:
    """:class:`StagingFolder` as a block: yields its path, removes it when the block ends."""
    stage = None
    try:
        stage = StagingFolder.create(out_dir, name)
        yield stage.path
    finally:
        if stage is not None:
            stage.remove()
