"""Strict reading of the JSON metadata cubebake writes: the sidecar's ``outputs`` entries and the
KTX2 ``cubebake`` key.

Metadata is input like any other bytes: a reader checks every field it uses before it uses it
(type, finiteness, range, known values, agreement with the file it describes). Every check here
raises :class:`MetadataError`, a ValueError whose message is a phrase ("'range' is Infinity; it
must be ..."); the reader turns it into a one-line FormatError naming the file.

JSON is read strictly: ``NaN``, ``Infinity`` and ``-Infinity`` (which Python's json accepts but
JSON does not have), numbers out of the float range (``1e999``), keys that appear twice in one
object and nesting deeper than Python's recursion limit are all refused. Keys a reader does not
know are kept as they are (a newer cubebake may add fields).
"""

from __future__ import annotations

import json
import math

import numpy as np

from ..encode import ALL_SPECS, EncodingSpec

MAX_RANGE = float(np.finfo(np.float32).max)
"""Largest range R accepted: decoded texels (R times a value in [0, 1]) stay finite in float32."""

MAX_LEVELS = 17
"""Most MIP levels a cube can have (a face of io.texfile.MAX_DIMENSION = 65536 texels)."""

OUTPUT_CONTAINERS = ("exr", "dds", "ktx2", "hlsl", "glsl", "png", "json")
OUTPUT_ROLES = ("specular", "irradiance", "irradiance-sh", "miplevel", "shader", "preview", "preview-levels")
UNRANGED_CONTAINERS = ("hlsl", "glsl", "png", "json")
"""The shader includes and the preview's pictures: their entries have no ``range``."""
TEXTURE_ROLES = ("specular", "irradiance", "miplevel")
"""Roles of the sidecar's ``outputs`` entries and of a KTX2 file's ``cubebake`` key (docs/sidecar.md)."""


class MetadataError(ValueError):
    """A metadata field is missing, of the wrong type, out of range or inconsistent.

    The message is a phrase about one field ("'range' is null; ...") or about the whole value
    ("is not valid JSON (...)"): see :func:`about`.
    """


def about(what: str, exc: MetadataError) -> str:
    """The problem of ``what`` ("the 'cubebake' key", "outputs[2]") as one phrase."""
    text = str(exc)
    return f"{what}'s {text}" if text.startswith("'") else f"{what} {text}"


def describe(value) -> str:
    """A short description of a JSON value for a message: 'a list', "'rgba9'", '1e+39', 'null'."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"a boolean ({'true' if value else 'false'})"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, str):
        return "an empty string" if not value else _short(repr(value))
    return _short(repr(value))


def _kind(value) -> str:
    """describe(), with the type of strings and numbers: for a value of the wrong type."""
    if isinstance(value, str) and value:
        return f"a string ({_short(repr(value))})"
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return f"a number ({_short(repr(value))})"
    return describe(value)


def _named(value) -> str:
    """describe() for a string that should have been another name, _kind() for anything else."""
    return describe(value) if isinstance(value, str) else _kind(value)


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _short(text: str, limit: int = 40) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _refuse_constant(name: str):
    raise MetadataError(f"{name} is not a JSON number")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise MetadataError(f"number {_short(text)} is out of range")
    return value


def _unique_object(pairs: list) -> dict:
    out = {}
    for key, value in pairs:
        if key in out:
            raise MetadataError(f"{_short(repr(key))} appears twice in one object")
        out[key] = value
    return out


def loads(text: str):
    """Parse JSON text strictly (see the module docstring); MetadataError("is not valid JSON (...)")."""
    try:
        return json.loads(
            text, parse_constant=_refuse_constant, parse_float=_finite_float, object_pairs_hook=_unique_object
        )
    except MetadataError as exc:
        raise MetadataError(f"is not valid JSON ({exc})") from None
    except RecursionError:
        raise MetadataError("is not valid JSON (nested too deeply)") from None
    except ValueError as exc:  # json.JSONDecodeError, an integer of more than 4300 digits
        raise MetadataError(f"is not valid JSON ({_short(str(exc), 120)})") from None


def get(record: dict, key: str, required: bool = True):
    """record[key]; MetadataError when a required key is missing (None when an optional one is)."""
    if key not in record:
        if required:
            raise MetadataError(f"'{key}' is missing")
        return None
    return record[key]


def check_choice(value, key: str, choices) -> str:
    """A string that is one of ``choices``."""
    if not isinstance(value, str) or value not in choices:
        raise MetadataError(f"'{key}' is {_named(value)}; it must be one of {', '.join(choices)}")
    return value


def check_text(value, key: str, nullable: bool = False) -> str | None:
    """A non-empty string (or None when ``nullable``)."""
    if value is None and nullable:
        return None
    if not isinstance(value, str) or not value:
        raise MetadataError(f"'{key}' is {_kind(value)}; it must be a non-empty string{' or null' if nullable else ''}")
    return value


def check_integer(value, key: str, low: int, high: int) -> int:
    """An integer (not a boolean, not 3.0) in [low, high]."""
    if not isinstance(value, int) or isinstance(value, bool) or not low <= value <= high:
        kind = describe(value) if _is_number(value) else _kind(value)
        raise MetadataError(f"'{key}' is {kind}; it must be an integer in {low} .. {high}")
    return value


def check_number(value, key: str, low: float, high: float, low_open: bool = False) -> float:
    """A finite number (int or float, not a boolean) in [low, high] ((low, high] with low_open)."""
    if not _is_number(value):
        raise MetadataError(f"'{key}' is {_kind(value)}; it must be a number")
    try:
        number = float(value)
    except OverflowError:  # an int beyond the float range
        number = math.inf
    inside = math.isfinite(number) and (low < number if low_open else low <= number) and number <= high
    if not inside:
        interval = f"{'(' if low_open else '['}{low:g}, {high:g}]"
        raise MetadataError(f"'{key}' is {describe(value)}; it must be a finite number in {interval}")
    return number


def check_range(value, key: str = "range") -> float:
    """The range R: a finite number in (0, MAX_RANGE]."""
    return check_number(value, key, 0.0, MAX_RANGE, low_open=True)


def check_encoding(value, key: str = "encoding") -> EncodingSpec:
    """The spec of a known encoding name (settings.ENCODINGS or "r8")."""
    return ALL_SPECS[check_choice(value, key, tuple(ALL_SPECS))]


def check_ktx2_key(value, vk_format: int, vk_name: str, level_count: int) -> dict:
    """The KTX2 ``cubebake`` key (io.ktx2.cubebake_metadata), checked against its file.

    value : the key's value as io.ktx2 read it (str for NUL-terminated UTF-8, bytes otherwise).
    vk_format, vk_name : the file's vkFormat; level_count : the number of levels in the file.
    Required: ``encoding`` (a known encoding of the file's vkFormat), ``range`` (finite, > 0),
    ``mip_count`` (= level_count), ``transfer`` and ``alpha`` (the encoding's). Optional: ``role``
    (specular, irradiance, miplevel), ``mip_level_in`` (a file name, "alpha" or null).
    Returns the object (every key, known or not).
    """
    if not isinstance(value, str):
        raise MetadataError("is not NUL-terminated UTF-8 text")
    meta = loads(value)
    if not isinstance(meta, dict):
        raise MetadataError(f"is not a JSON object ({describe(meta)})")
    spec = check_encoding(get(meta, "encoding"))
    if spec.vk_format != vk_format:
        raise MetadataError(f"'encoding' is '{spec.name}' ({spec.vk_name}), the file is {vk_name}")
    check_range(get(meta, "range"))
    count = get(meta, "mip_count")
    check_integer(count, "mip_count", 1, MAX_LEVELS)
    if count != level_count:
        raise MetadataError(f"'mip_count' is {count}, the file has {level_count} levels")
    for key in ("transfer", "alpha"):
        wanted = getattr(spec, key)
        got = get(meta, key)
        if got != wanted:
            raise MetadataError(f"'{key}' is {_named(got)}, {spec.name} is '{wanted}'")
    if "role" in meta:
        check_choice(meta["role"], "role", TEXTURE_ROLES)
    if "mip_level_in" in meta:
        check_text(meta["mip_level_in"], "mip_level_in", nullable=True)
    return meta


def check_output_entry(entry) -> dict:
    """One entry of the sidecar's ``outputs`` list (docs/sidecar.md).

    Required, as readers use them: ``path`` (a non-empty string), ``encoding`` (a known name) and,
    unless the entry is a shader (hlsl, glsl) or a preview's file (png, json), ``range``: a finite number in (0, MAX_RANGE], or
    null for the R8 MIP-level cube only. Checked when present: ``container`` and ``role`` (known
    values), ``levels`` (1 .. MAX_LEVELS), ``format`` (string), ``transfer`` (the encoding's;
    linear for EXR), ``mip_level_in`` (string or null), the clipped fractions (in [0, 1]) and
    ``decode`` (an object of strings). Returns the entry (every key, known or not).
    """
    if not isinstance(entry, dict):
        raise MetadataError(f"is {describe(entry)}, not an object")
    check_text(get(entry, "path"), "path")
    spec = check_encoding(get(entry, "encoding"))
    container = None
    if "container" in entry:
        container = check_choice(entry["container"], "container", OUTPUT_CONTAINERS)
    if "role" in entry:
        check_choice(entry["role"], "role", OUTPUT_ROLES)
    if "levels" in entry:
        check_integer(entry["levels"], "levels", 1, MAX_LEVELS)
    if container not in UNRANGED_CONTAINERS:
        range_ = get(entry, "range")
        if range_ is not None:
            check_range(range_)
        elif spec.name != "r8":
            raise MetadataError(f"'range' is null; {spec.name} needs a number (its range R, 1 for a float encoding)")
    if "format" in entry:
        check_text(entry["format"], "format")
    if "transfer" in entry:
        wanted = "linear" if container == "exr" else spec.transfer
        got = entry["transfer"]
        if got != wanted:
            raise MetadataError(
                f"'transfer' is {_named(got)}, {spec.name} in {container or 'its container'} is '{wanted}'"
            )
    if "mip_level_in" in entry:
        check_text(entry["mip_level_in"], "mip_level_in", nullable=True)
    for key in ("clipped_texel_fraction", "clipped_energy_fraction"):
        if key in entry:
            check_number(entry[key], key, 0.0, 1.0)
    if "decode" in entry:
        decode = entry["decode"]
        if not isinstance(decode, dict) or not all(isinstance(v, str) for v in decode.values()):
            raise MetadataError(f"'decode' is {describe(decode)}; it must be an object of strings")
    return entry
