"""Incremental bakes: when a bake can be skipped, and the depfile that tells a build system what a
bake read.

The skip rule. A task is up to date when its sidecar ``<output_dir>/<name>.json`` exists and
records this cubebake version, the same input path and input sha256 (of the six face files for a
``{face}`` pattern), and the same settings (:meth:`~cubebake.settings.BakeSettings.record`: every
field but ``threads`` and ``max_memory``), and every output it lists exists with the sha256 it
records. Checking costs one read of the input and the outputs, no image decode. A skipped task
refreshes the modification times of its files (outputs, then the sidecar), so that a build system
that compares times (make, ninja) sees them newer than the inputs it found changed, and the next
build does nothing.

The depfile: one Make rule per baked or skipped asset, ``<its outputs>: <its input files> <extra>``
(``extra``: the manifest and the config file the run read), in Make's syntax, which ninja and
CMake's ``DEPFILE`` read too (docs/batches.md).
"""

from __future__ import annotations

import os
import pathlib
from collections.abc import Sequence
from dataclasses import dataclass

from . import __version__
from .errors import CubebakeError


@dataclass(frozen=True)
class Kept:
    """The files of an up-to-date task: ``outputs`` (path, sha256), sidecar last, and the sidecar."""

    outputs: tuple[tuple[str, str], ...]
    sidecar: dict


def up_to_date(task) -> Kept | None:
    """:class:`Kept` when ``task`` (a batch.BakeTask) need not bake (the module docstring's rule,
    its files' times refreshed), else None. Never raises for a missing or broken file: that is a
    reason to bake."""
    from .io.publish import sha256_of
    from .io.sidecar import read_sidecar
    from .pipeline import input_digest

    folder = pathlib.Path(task.output_dir)
    sidecar_path = folder / f"{task.name}.json"
    try:
        sidecar = read_sidecar(sidecar_path)
    except CubebakeError:
        return None
    recorded = sidecar.get("input")
    if (
        sidecar.get("cubebake") != __version__
        or sidecar.get("settings") != task.settings.record()
        or not isinstance(recorded, dict)
        or recorded.get("path") != task.input
    ):
        return None
    try:
        if recorded.get("sha256") != input_digest(task.input):
            return None
        outputs = []
        for entry in sidecar.get("outputs", []):
            path = folder / entry["path"]
            if not path.is_file() or sha256_of(path) != entry.get("sha256"):
                return None
            outputs.append((str(path), entry["sha256"]))
        outputs.append((str(sidecar_path), sha256_of(sidecar_path)))
        for path, _ in outputs:
            os.utime(path)
    except OSError:
        return None
    return Kept(tuple(outputs), sidecar)


def depfile_rules(results: Sequence, extra: Sequence[str] = ()) -> list[tuple[list[str], list[str]]]:
    """(targets, prerequisites) of each baked or skipped result (batch.AssetResult): its output
    files, and its input files followed by ``extra``."""
    rules = []
    for result in results:
        if result.status in ("baked", "skipped") and result.outputs:
            rules.append(([path for path, _ in result.outputs], [*result.input_files, *extra]))
    return rules
