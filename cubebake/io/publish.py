"""Publishing a bake: its staged files renamed into the output folder, replacing the previous bake
of the same name as a whole.

The order, and what a crash at each point leaves
------------------------------------------------
1. Checks, before anything moves: no destination is a folder, none is an input of the bake. The
   previous sidecar ``<name>.json`` is read now (:func:`previous_outputs`): the files it lists
   are the previous bake.
2. The new files are renamed into place one by one (each rename atomic, same file system).
   A crash here leaves some files new and the previous sidecar in place.
3. The new sidecar is renamed into place: the commit point. From here the sidecar lists exactly
   the new files, each with its sha256.
4. The previous bake's files that this bake did not write are removed. A crash between 3 and 4
   leaves some of them behind: files no sidecar lists, which nothing reads. Removing them before
   the new sidecar instead would leave, after a crash, a sidecar that names missing files.

What is removed in 4: only an entry of the previous sidecar (read by io.sidecar.read_sidecar; a
damaged one removes nothing) whose ``path`` is a plain
file name (no folder part, no ``..``, not absolute), that is a regular file (not a link, not a
folder) in the output folder, is not an input of this bake and not written by it, and whose content
still has the sha256 the sidecar recorded (a file changed since is kept, with a warning; entries of
older sidecars without a sha256 are removed).
"""

from __future__ import annotations

import hashlib
import os
import pathlib
import stat
import warnings

from ..errors import CubebakeError, CubebakeWarning, OutputError, SettingsError
from .atomic import writing


class KeptFileWarning(CubebakeWarning):
    """A file the previous bake wrote was kept because it changed since."""


def sha256_of(path: str | os.PathLike) -> str:
    """Hex sha256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _plain_name(path) -> bool:
    """True for a plain file name: no folder part, not '.', '..', absolute or empty."""
    return (
        isinstance(path, str)
        and path not in ("", ".", "..")
        and "/" not in path
        and "\\" not in path
        and "\0" not in path
        and not os.path.isabs(path)
        and os.path.basename(path) == path
    )


def previous_outputs(sidecar: pathlib.Path) -> list[tuple[str, str | None]]:
    """(file name, recorded sha256 or None) of each output a previous sidecar lists by a plain
    file name; [] when there is no sidecar or it is not one that :func:`cubebake.io.sidecar.read_sidecar`
    accepts (a damaged sidecar cannot say which files were its bake's: all are kept)."""
    from .sidecar import read_sidecar

    if not sidecar.is_file():
        return []
    try:
        data = read_sidecar(sidecar)
    except CubebakeError:
        return []
    listed = []
    for entry in data.get("outputs", []):
        if _plain_name(entry["path"]):
            sha = entry.get("sha256")
            listed.append((entry["path"], sha if isinstance(sha, str) else None))
    return listed


def _is_input(path: pathlib.Path, inputs: list[pathlib.Path]) -> bool:
    for source in inputs:
        try:
            if source.exists() and os.path.samefile(path, source):
                return True
        except OSError:
            return True  # cannot tell: treat as an input, never remove it
    return False


def publish(
    staged: list[pathlib.Path], out_dir: pathlib.Path, inputs: list[pathlib.Path], name: str
) -> list[pathlib.Path]:
    """Rename the staged files into ``out_dir``, the sidecar (the last of ``staged``) last, then
    remove the previous bake's files this one did not write (module docstring). Returns the
    published paths in order.

    Nothing is renamed when any destination is a folder or one of the ``inputs`` (baking
    ``baked/sky.exr`` into ``baked/`` would replace the source with its own bake).
    """
    for path in staged:
        dest = out_dir / path.name
        if dest.is_dir():
            raise OutputError("is a folder, not a file", path=dest, fix="remove or rename the folder")
        if dest.exists() and _is_input(dest, inputs):
            raise SettingsError(
                "this output would overwrite the input file",
                path=dest,
                fix="pass another -o folder, or rename the input",
            )
    sidecar = out_dir / f"{name}.json"
    previous = previous_outputs(sidecar)
    published = []
    for path in staged:
        dest = out_dir / path.name
        with writing(dest):
            os.replace(path, dest)
        published.append(dest)
    written = {p.name for p in staged}
    for file_name, sha in previous:
        if file_name not in written:
            _remove_previous(out_dir / file_name, sha, inputs + published, name)
    return published


def _remove_previous(path: pathlib.Path, sha: str | None, keep: list[pathlib.Path], name: str) -> None:
    """Remove one file of the previous bake when it is safe to (module docstring); errors leave
    it. ``keep``: the inputs and the files just published (by any spelling: "Sky.hlsl" is
    "sky.hlsl" on a case-insensitive file system)."""
    try:
        info = path.lstat()
    except OSError:
        return  # missing: nothing to do
    if not stat.S_ISREG(info.st_mode) or _is_input(path, keep):
        return
    try:
        if sha is not None and sha256_of(path) != sha:
            warnings.warn(
                f"{path}: an earlier bake of {name} wrote this file, but it changed since (its sha256 is "
                f"not the one {name}.json recorded), so it was kept; delete it yourself if you no longer "
                "need it",
                KeptFileWarning,
                stacklevel=3,
            )
            return
        path.unlink()
    except OSError:
        return
