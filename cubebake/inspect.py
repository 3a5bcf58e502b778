"""Read any cubebake output back (DDS, KTX2, EXR) and summarize it: format, size, levels, value ranges.

``inspect_file(path) -> dict`` is the library function behind ``cubebake inspect FILE [--json]``.
The container is recognized by its first bytes, not its extension.

Decoding the scaled encodings (rgb10a2, rgba8, rgba8-srgb, rgbm) needs the range R: a KTX2 file
carries it in its ``cubebake`` key; for a DDS file it is read from the bake's sidecar JSON beside
the file (``<name>.json``, where ``<name>`` is the file's stem without a trailing ``_irradiance`` or
``_miplevel``), from the entry of its ``outputs`` list whose ``path`` is the file's name. Without R
the statistics are of the raw stored values (UNORM codes / (2**bits - 1)), and the report says so.
Files are read by the readers of :mod:`cubebake.io` (``texture.read_texture``,
``sidecar.find_output_entry``), which check every metadata field they use: a broken KTX2 key or
sidecar, or a sidecar entry that does not describe the file (format, container, level count), is
a FormatError naming the file. A ``<name>.json`` that is not a cubebake sidecar at all (not JSON,
or no ``cubebake`` key) is ignored with a note.
EXR files are read through OpenImageIO, every subimage and every MIP level explicitly.

Statistics are per level and per channel over all texels of all faces: min, max and the mean,
as float64. For cube levels (DDS, KTX2, and EXR cube environment maps, whose six stacked faces
are unstacked first) the mean is solid-angle weighted, the mean over the sphere: 1 for a
normalized chain's sharp levels, like the bake's own report; for other images it is the plain
mean. ``mean_weighting`` says which.
"""

from __future__ import annotations

import json
import math
import os
import pathlib

import numpy as np

from .errors import FormatError, InputError

_ALPHA_TEXT = {
    "level": "MIP level m / (M - 1)",
    "multiplier": "RGBM multiplier M (rgb = R * s.rgb * s.a); MIP level in the _miplevel cube",
    "none": "none; MIP level in the _miplevel cube",
}


def _stats(values: np.ndarray) -> dict:
    """min / mean / max per channel of (..., C) values, as lists of floats.

    A cube (6, n, n, C) gets the solid-angle-weighted mean; an EXR cube env map (6n, n, C) is
    unstacked into its faces for it (face order and orientation do not change a mean).
    """
    from .cubemap import solid_angle_weighted_mean

    flat = values.reshape(-1, values.shape[-1]).astype(np.float64)
    cube = values
    if values.ndim == 3 and values.shape[0] == 6 * values.shape[1]:
        cube = values.reshape(6, values.shape[1], values.shape[1], values.shape[-1])
    if cube.ndim == 4 and cube.shape[0] == 6 and cube.shape[1] == cube.shape[2]:
        mean, weighting = solid_angle_weighted_mean(cube).tolist(), "solid-angle"
    else:
        mean, weighting = flat.mean(axis=0).tolist(), "plain"
    return {
        "min": flat.min(axis=0).tolist(),
        "mean": mean,
        "max": flat.max(axis=0).tolist(),
        "mean_weighting": weighting,
    }


def _sidecar_entry(path: pathlib.Path, tex) -> tuple[dict | None, str | None, list[str]]:
    """(entry, sidecar name, notes) for a DDS file from the bake's sidecar beside it, or Nones.

    The entry (io.sidecar.find_output_entry: every field checked) must describe this file: its
    format, and its container and level count where it gives them; FormatError naming the
    sidecar otherwise.
    """
    from .encode import ALL_SPECS
    from .io.sidecar import find_output_entry

    entry, sidecar, notes = find_output_entry(path)
    if entry is None:
        return None, None, notes
    spec = ALL_SPECS[entry["encoding"]]
    fix = "bake again (the sidecar and the file are not from the same bake)"
    if spec.dxgi_format != tex.dxgi_format:
        file_spec = ALL_SPECS[tex.encoding]
        raise FormatError(
            f"says {path.name} is {spec.name} ({spec.dxgi_name}), the file is {file_spec.dxgi_name}",
            path=sidecar,
            fix=fix,
        )
    if entry.get("container", tex.container) != tex.container:
        raise FormatError(
            f"says {path.name} is a {entry['container']} file, it is a {tex.container} file", path=sidecar, fix=fix
        )
    if entry.get("levels", tex.mip_count) != tex.mip_count:
        raise FormatError(
            f"says {path.name} has {entry['levels']} levels, the file has {tex.mip_count}", path=sidecar, fix=fix
        )
    return entry, sidecar.name, notes


def _first_line(text: str) -> str:
    """The first line of an OpenImageIO error, at most 200 characters."""
    lines = [line.strip() for line in (text or "").splitlines() if line.strip()]
    first = lines[0] if lines else "unknown error"
    return first if len(first) <= 200 else first[:197] + "..."


def _sniff(path: pathlib.Path) -> str:
    from .io.texture import container_of

    try:
        with open(path, "rb") as fh:
            head = fh.read(12)
    except FileNotFoundError:
        raise InputError("file not found", path=path, fix="check the path and the current folder") from None
    except IsADirectoryError:
        raise InputError("is a folder, not a file", path=path, fix="pass one output file of a bake") from None
    except OSError as exc:
        raise InputError(f"cannot read the file ({exc.strerror})", path=path, fix="check its permissions") from None
    kind = container_of(head)
    if kind is None:
        raise FormatError(
            "not a DDS, KTX2 or EXR file (unknown first bytes)", path=path, fix="inspect a file written by cubebake"
        )
    return kind


def inspect_file(path: str | os.PathLike) -> dict:
    """Summarize a DDS, KTX2 or EXR file. Returns a JSON-ready dict; broken files raise FormatError."""
    path = pathlib.Path(path)
    kind = _sniff(path)
    if kind == "exr":
        return _inspect_exr(path)
    return _inspect_texture(path)


def _inspect_texture(path: pathlib.Path) -> dict:
    from .encode import ALL_SPECS, decode_level, stored_values
    from .io.texture import read_texture

    tex = read_texture(path)
    kind = tex.container
    notes = []
    range_, source, encoding = None, None, tex.encoding
    if kind == "ktx2":
        if tex.metadata is not None:  # read_ktx2 has checked every field and chosen the encoding
            range_, source = float(tex.metadata["range"]), "KTX2 'cubebake' key"
    else:
        entry, sidecar, notes = _sidecar_entry(path, tex)
        if entry is not None:
            encoding, source = entry["encoding"], f"sidecar {sidecar}"
            range_ = None if entry["range"] is None else float(entry["range"])
    spec = ALL_SPECS[encoding]
    if encoding == "rgba8" and kind == "dds" and source is None:
        notes.append("R8G8B8A8_UNORM may also be rgbm; no sidecar says which")
    decoded = not spec.scaled or range_ is not None
    if not spec.scaled:
        range_, source = (1.0, "float encoding") if encoding != "r8" else (None, None)
    if not decoded:
        notes.append("no range R found: statistics are raw stored values, not radiance")
    levels = []
    for m, level in enumerate(tex.levels):
        n = max(tex.face_size >> m, 1)  # a block format's level holds ceil(n / 4) x ceil(n / 4) blocks
        values = decode_level(level, encoding, range_, n) if decoded else stored_values(level, encoding)
        levels.append({"level": m, "size": n, **_stats(values)})
    if spec.alpha == "level-2bit":
        alpha = (
            "MIP level m / (M - 1) in 2 bits"
            if 3 % max(tex.mip_count - 1, 1) == 0
            else "unused (1); MIP level in the _miplevel cube"
        )
    elif encoding == "r8":
        alpha = "none; R is the MIP level m / (M - 1)"
    else:
        alpha = _ALPHA_TEXT[spec.alpha]
    return {
        "path": str(path),
        "container": kind,
        "format": spec.dxgi_name if kind == "dds" else spec.vk_name,
        "dxgi_format": tex.dxgi_format,
        "vk_format": tex.vk_format,
        "encoding": encoding,
        "transfer": spec.transfer,
        "legacy_header": tex.legacy if kind == "dds" else None,
        "is_cube": tex.is_cube,
        "face_size": tex.face_size,
        "mip_count": tex.mip_count,
        "range": range_,
        "range_source": source,
        "values": "decoded" if decoded else "raw",
        "channels": ["R"] if encoding == "r8" else ["R", "G", "B", "A"],
        "alpha": alpha,
        "key_values": {k: v if isinstance(v, str) else v.hex() for k, v in tex.key_values.items()},
        "levels": levels,
        "notes": notes,
    }


def _text(value: str) -> str:
    """A header string from OpenImageIO as printable UTF-8: bytes that were not UTF-8 (which it
    hands out as lone surrogates) become U+FFFD."""
    return value.encode("utf-8", "surrogateescape").decode("utf-8", "replace")


def _inspect_exr(path: pathlib.Path) -> dict:
    import OpenImageIO as oiio

    from .io.read import check_tiles, oiio_error

    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise FormatError(
            f"OpenImageIO cannot open the EXR file ({_first_line(oiio_error(oiio))})",
            path=path,
            fix="the file is broken: write it again",
        )
    try:
        subimages = []
        sub = 0
        while inp.seek_subimage(sub, 0):
            spec = inp.spec()
            check_tiles(spec, str(path))
            channels = [_text(name) for name in spec.channelnames]
            texture = _text(spec.get_string_attribute("textureformat"))
            levels = []
            mip = 0
            while inp.seek_subimage(sub, mip):
                level_spec = inp.spec()
                pixels = inp.read_image(sub, mip, 0, level_spec.nchannels, "float")
                if pixels is None:
                    raise FormatError(
                        f"cannot read EXR subimage {sub} level {mip} ({_first_line(oiio_error(inp))})",
                        path=path,
                        fix="the file is truncated or damaged: write it again",
                    )
                pixels = np.asarray(pixels).reshape(level_spec.height, level_spec.width, level_spec.nchannels)
                levels.append({"level": mip, "width": level_spec.width, "height": level_spec.height, **_stats(pixels)})
                mip += 1
            subimages.append(
                {
                    "subimage": sub,
                    "channels": channels,
                    "format": str(spec.format),
                    "textureformat": texture or None,
                    "levels": levels,
                }
            )
            sub += 1
    finally:
        inp.close()
    if not subimages:
        raise FormatError("EXR file has no image", path=path, fix="write it again")
    first = subimages[0]
    is_cube = first["textureformat"] == "CubeFace Environment"
    notes = []
    levels = first["levels"]
    if is_cube:  # faces stacked vertically: cube levels are those with height = 6 x width
        cube_levels = [row for row in levels if row["height"] == 6 * row["width"]]
        if len(cube_levels) < len(levels):
            notes.append(
                f"{len(levels) - len(cube_levels)} trailing MIP level(s) are not cube levels "
                "(height != 6 x width) and are left out"
            )
        levels = cube_levels
        if not levels:
            raise FormatError(
                f"is marked as a cube map (textureformat {first['textureformat']!r}) but none of its "
                f"{len(first['levels'])} level(s) is 6 x as tall as wide",
                path=path,
                fix="write it again as a cube map (faces stacked top to bottom)",
            )
    return {
        "path": str(path),
        "container": "exr",
        "format": first["format"],
        "encoding": None,
        "transfer": "linear",
        "is_cube": is_cube,
        "face_size": levels[0]["width"] if is_cube else None,
        "mip_count": len(levels),
        "range": 1.0,
        "range_source": "EXR is linear float",
        "values": "decoded",
        "channels": first["channels"],
        "alpha": "A: the MIP level m / (M - 1) when cubebake wrote the file" if "A" in first["channels"] else "none",
        "levels": levels,
        "subimages": subimages,
        "notes": notes,
    }


def validate_file(path: str | os.PathLike) -> dict:
    """Check a DDS or KTX2 file against its container's rules (``cubebake inspect --validate``).

    The KTX 2.0 rules are those of the specification and the Khronos validator
    (:mod:`cubebake.io.ktx2_rules`), the DDS ones Microsoft's and DirectXTex's
    (:mod:`cubebake.io.dds_rules`); docs/container-rules.md lists them. The container is told by
    the first bytes, or by the extension (.ktx2, .dds) when they are broken. Returns a JSON-ready
    dict: path, container, valid (no rule of severity "error" broken), errors, warnings and the
    findings (rule, severity, message), in file order. A file that cannot be read, or one that is
    neither DDS nor KTX2, is a FormatError naming it.
    """
    from .io.dds_rules import check_dds
    from .io.ktx2_rules import check_ktx2
    from .io.texfile import read_file_bytes
    from .io.texture import container_of

    path = pathlib.Path(path)
    data = read_file_bytes(path, "texture")  # FormatError naming the file when it cannot be read
    kind = container_of(data[:12]) or {".ktx2": "ktx2", ".dds": "dds"}.get(path.suffix.lower())
    if kind not in ("ktx2", "dds"):
        raise FormatError(
            "--validate checks DDS and KTX2 files, this is neither (by its first bytes and its extension)",
            path=path,
            fix="validate the .dds and .ktx2 outputs of a bake",
        )
    findings = check_ktx2(data) if kind == "ktx2" else check_dds(data)
    errors = sum(f.severity == "error" for f in findings)
    return {
        "path": str(path),
        "container": kind,
        "valid": errors == 0,
        "errors": errors,
        "warnings": len(findings) - errors,
        "findings": [f.as_dict() for f in findings],
    }


def format_validation(result: dict) -> str:
    """:func:`validate_file`'s result as text: a line per broken rule, then the verdict."""
    lines = [f"{result['path']}: {f['rule']} {f['severity']}: {f['message']}" for f in result["findings"]]
    verdict = "valid" if result["valid"] else "INVALID"
    lines.append(
        f"{result['path']}: {verdict} {result['container'].upper()} "
        f"({result['errors']} error{'s' if result['errors'] != 1 else ''}, "
        f"{result['warnings']} warning{'s' if result['warnings'] != 1 else ''})"
    )
    return "\n".join(lines)


NON_FINITE_JSON = {"nan": "NaN", "inf": "Infinity", "-inf": "-Infinity"}
"""How :func:`to_json` writes numbers that JSON cannot: as these strings (a tool tells +inf, -inf and
NaN apart, and ``float()`` in Python or ``Number()`` in JavaScript reads them back)."""


def _json_ready(value):
    if isinstance(value, float) and not math.isfinite(value):
        return NON_FINITE_JSON[repr(value)]
    if isinstance(value, dict):
        return {key: _json_ready(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(item) for item in value]
    return value


def to_json(info: dict) -> str:
    """:func:`inspect_file`'s result as strict JSON text (``cubebake inspect --json``): sorted keys,
    two-space indentation, NaN and infinities as the strings of NON_FINITE_JSON."""
    return json.dumps(_json_ready(info), sort_keys=True, indent=2, allow_nan=False)


def format_report(info: dict) -> str:
    """The human-readable form of :func:`inspect_file`'s result."""
    lines = []
    what = "cube map" if info.get("is_cube") else "image"
    enc = f" ({info['encoding']}, {info['transfer']})" if info.get("encoding") else ""
    size = f"{info['face_size']}-texel faces, " if info.get("face_size") else ""
    lines.append(
        f"{info['path']}: {info['container'].upper()} {what}, {info['format']}{enc}, "
        f"{size}{info['mip_count']} level{'s' if info['mip_count'] != 1 else ''}"
    )
    if info["values"] == "decoded":
        r = f"range R = {info['range']:g} ({info['range_source']}); " if info.get("range") is not None else ""
        lines.append(f"  {r}values: decoded")
    else:
        lines.append("  values: raw stored values (no range R known)")
    lines.append(f"  alpha: {info['alpha']}")
    for note in info.get("notes", []):
        lines.append(f"  note: {note}")
    channels = info["channels"]
    lines.append(
        f"  level  size   {'min':>{9 * len(channels)}}   {'mean':>{9 * len(channels)}}   "
        f"{'max':>{9 * len(channels)}}   ({' '.join(channels)})"
    )
    for row in info["levels"]:
        size = row.get("size", f"{row.get('width')}x{row.get('height')}")

        def cells(values):
            return " ".join(f"{v:8.4g}" for v in values)

        lines.append(
            f"  {row['level']:5d} {str(size):>5}   {cells(row['min'])}   {cells(row['mean'])}   {cells(row['max'])}"
        )
    return "\n".join(lines)
