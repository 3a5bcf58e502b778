"""The JSON sidecar: the contract between a bake and the engines and tools that load it.

Deterministic bytes: sorted keys, two-space indentation, floats written by Python's shortest
round-trip repr, no timestamps, no absolute paths that the user did not give, newline at the end.
The schema is documented in docs/sidecar.md; ``SCHEMA_VERSION`` changes whenever a
field changes meaning.
"""

from __future__ import annotations

import json
import math
import os
import pathlib

from ..errors import FormatError
from ..settings import OUTPUT_SUFFIXES
from .atomic import write_bytes_atomic
from .metadata import MetadataError, about, check_output_entry, check_text, describe, loads

SCHEMA_VERSION = 1


def _plain(value):
    """Convert numpy scalars / arrays and tuples into JSON-ready Python values; reject NaN / Inf."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "tolist"):  # numpy array or scalar
        return _plain(value.tolist())
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"sidecar value is not finite: {value!r}")
        return value
    return value


def dumps(sidecar: dict) -> str:
    """The sidecar as deterministic JSON text."""
    return json.dumps(_plain(sidecar), sort_keys=True, indent=2, allow_nan=False) + "\n"


def write_sidecar(path: str | os.PathLike, sidecar: dict) -> None:
    """Write ``sidecar`` to ``path`` atomically as deterministic JSON."""
    write_bytes_atomic(path, dumps(sidecar).encode("utf-8"))


class _NotASidecar(FormatError):
    """The file is not JSON, or not an object with a ``cubebake`` key: not a sidecar at all
    (:func:`find_output_entry` skips it)."""


def _parse(text: str | bytes, path) -> dict:
    """The sidecar of JSON ``text``, with the keys readers use checked (see :func:`read_sidecar`)."""
    try:
        data = loads(text)
    except MetadataError as exc:
        # JSON that Python's lenient reading takes (NaN, Infinity, 1e999, a key twice) as an object
        # with a "cubebake" key is a broken sidecar; anything else is not a sidecar at all
        try:
            lenient = json.loads(text)
        except (ValueError, RecursionError):
            lenient = None
        ours = isinstance(lenient, dict) and "cubebake" in lenient
        raise (FormatError if ours else _NotASidecar)(f"sidecar {exc}", path=path, fix="bake again") from None
    if not isinstance(data, dict) or "cubebake" not in data:
        raise _NotASidecar("not a cubebake sidecar (no 'cubebake' key)", path=path, fix="pass the .json a bake wrote")
    fix = "bake again to write it anew (or fix the value by hand)"
    try:
        check_text(data["cubebake"], "cubebake")
        if "outputs" in data and not isinstance(data["outputs"], list):
            raise MetadataError(f"'outputs' is {describe(data['outputs'])}; it must be a list of objects")
    except MetadataError as exc:
        raise FormatError(about("sidecar", exc), path=path, fix=fix) from None
    seen = set()
    for index, entry in enumerate(data.get("outputs", [])):
        try:
            check_output_entry(entry)
        except MetadataError as exc:
            raise FormatError(about(f"sidecar outputs[{index}]", exc), path=path, fix=fix) from None
        if entry["path"] in seen:
            raise FormatError(f"sidecar outputs[{index}] describes {entry['path']!r} a second time", path=path, fix=fix)
        seen.add(entry["path"])
    return data


def read_sidecar(path: str | os.PathLike) -> dict:
    """Read a sidecar back; a broken one raises FormatError naming the file.

    Checked (io.metadata): strict JSON (no NaN / Infinity, no key twice in one object), an object
    with a ``cubebake`` key (the version, a string) and, when present, ``outputs``: a list of
    entries each as :func:`cubebake.io.metadata.check_output_entry` requires, no path twice. The
    other keys are returned as they are.
    """
    try:
        with open(path, "rb") as fh:
            text = fh.read()
    except FileNotFoundError:
        raise FormatError("sidecar not found", path=path, fix="bake again to write it") from None
    except OSError as exc:
        raise FormatError(f"cannot read the sidecar ({exc.strerror})", path=path, fix="check its permissions") from None
    return _parse(text, path)


def sidecar_candidates(path: str | os.PathLike) -> list[pathlib.Path]:
    """Where the sidecar of a bake's output file can be: ``<stem>.json`` beside it, then, for
    ``<name>_irradiance.*``, ``<name>_miplevel.*`` ... (settings.OUTPUT_SUFFIXES), ``<name>.json``."""
    path = pathlib.Path(path)
    stem = path.stem
    names = [stem] + [stem[: -len(suffix)] for suffix in OUTPUT_SUFFIXES.values() if suffix and stem.endswith(suffix)]
    return [path.with_name(f"{name}.json") for name in names]


def find_output_entry(path: str | os.PathLike) -> tuple[dict | None, pathlib.Path | None, list[str]]:
    """The ``outputs`` entry of a bake's output file from the sidecar beside it.

    Returns (entry, sidecar path, notes): the first of :func:`sidecar_candidates` that is a file
    and has an entry whose ``path`` is the file's name, or (None, None, notes). A candidate that
    is not a cubebake sidecar at all (not JSON, or no ``cubebake`` key: another tool's file) is
    skipped with a note; a cubebake sidecar with a bad field raises FormatError naming it.
    """
    name = pathlib.Path(path).name
    notes = []
    for sidecar in sidecar_candidates(path):
        if not sidecar.is_file():
            continue
        try:
            data = read_sidecar(sidecar)
        except _NotASidecar as exc:
            notes.append(f"{sidecar.name} beside it is ignored: {exc.problem}")
            continue
        for entry in data.get("outputs", []):
            if entry["path"] == name:
                return entry, sidecar, notes
    return None, None, notes
