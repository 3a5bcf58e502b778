"""The files a bake writes: their names, one record per file, and the writers that make them.

For a bake named ``<name>`` (the input's stem), in the order a bake writes them:

    <name>.exr                   the prefiltered chain, OpenEXR cube ("specular")
    <name>_irradiance.exr        the exact irradiance cube ("irradiance")
    <name>_irradiance_sh.exr     its SH reconstruction, for comparison ("irradiance-sh")
    <name>.dds / <name>.ktx2     the chain in the bake's encoding ("specular")
    <name>_miplevel.dds / .ktx2  the R8 MIP-level cube, when the encoding's alpha cannot hold the
                                 level ("miplevel")
    <name>_irradiance.dds / .ktx2  the irradiance cube in the bake's encoding ("irradiance")
    <name>.hlsl / <name>.glsl    the shader include ("shader")
    <name>_preview.png           with --preview: spheres lit by the bake ("preview"), rendered
                                 from the staged files, and <name>_preview_levels.png / .json,
                                 every level and its legend ("preview-levels")
    <name>.json                  the sidecar (cubebake.io.sidecar), last

Every file is described by one :class:`Output` record, built here and nowhere else; its
:meth:`Output.entry` is the file's object in the sidecar's ``outputs`` list (docs/sidecar.md).
The writers encode (cubebake.encode) and hand the bytes to cubebake.io, which only serializes.
Each KTX2 file also carries a ``cubebake`` key with the essentials of its entry (encoding,
range, mip_count, transfer, alpha, role), so a loader can decode it without the sidecar.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib

import numpy as np

from .errors import SettingsError
from .settings import OUTPUT_SUFFIXES as SUFFIXES

ROLES = tuple(SUFFIXES)

TEXTURE_CONTAINERS = ("dds", "ktx2")
SHADER_CONTAINERS = ("hlsl", "glsl")
PREVIEW_CONTAINERS = ("png", "json")


def file_name(name: str, role: str, container: str) -> str:
    """The file name of a bake's output: ``<name><suffix of role>.<container>``."""
    return f"{name}{SUFFIXES[role]}.{container}"


@dataclasses.dataclass(frozen=True)
class Output:
    """One file of a bake.

    path : where it was written (the staging folder during a bake); the sidecar lists its name.
    container : "exr", "dds", "ktx2", "hlsl" or "glsl"; role : one of ROLES.
    format : the DXGI / Vulkan format name, or "RGBA half" ... for EXR (None for shaders).
    levels : MIP levels (of the chain it belongs to, for shaders); encoding : cubebake's name.
    transfer : "linear", "gamma2.2", "srgb" or "rgbm"; range : R (1 for floats, None for the R8 cube).
    mip_level_in : "alpha", the name of the separate MIP-level file, or None.
    DDS and KTX2 only: clipped_texel_fraction, clipped_energy_fraction, decode (math / hlsl / glsl),
    range_choice (how R was chosen), decode_error (per level median and p99, scaled encodings;
    bc6h also rms and max), encoder (bc6h: the encoder, its version and quality).
    sha256 : of the file's bytes, once it is complete.
    """

    path: pathlib.Path
    container: str
    role: str
    format: str | None
    levels: int
    encoding: str
    transfer: str | None
    range: float | None
    mip_level_in: str | None
    clipped_texel_fraction: float = 0.0
    clipped_energy_fraction: float = 0.0
    decode: dict | None = None
    range_choice: dict | None = None
    decode_error: list | None = None
    encoder: dict | None = None
    sha256: str | None = None

    def entry(self) -> dict:
        """The file's object in the sidecar's ``outputs`` list."""
        out = {
            "path": self.path.name,
            "container": self.container,
            "role": self.role,
            "encoding": self.encoding,
            "levels": self.levels,
            "mip_level_in": self.mip_level_in,
        }
        if self.container not in SHADER_CONTAINERS + PREVIEW_CONTAINERS:
            out.update(format=self.format, transfer=self.transfer, range=self.range)
        if self.container in TEXTURE_CONTAINERS:
            out.update(
                clipped_texel_fraction=self.clipped_texel_fraction,
                clipped_energy_fraction=self.clipped_energy_fraction,
                decode=self.decode,
                range_choice=self.range_choice,
                decode_error=self.decode_error,
            )
            if self.encoder is not None:
                out["encoder"] = self.encoder
        if self.sha256 is not None:
            out["sha256"] = self.sha256
        return out


# -- OpenEXR ----------------------------------------------------------------------------------------


def exr_encoding(encoding: str) -> tuple[str, bool]:
    """(encoding, half) of a bake's EXR files: float32 for ``rgba32f``, else half."""
    return ("rgba32f", False) if encoding == "rgba32f" else ("rgba16f", True)


def write_exr_cube(path: str | os.PathLike, levels, half: bool = True) -> None:
    """Write a MIP chain (1 .. N.bit_length() levels (6, n_m, n_m, C) float32, C = 3 or 4) as one
    tiled, MIP-mapped OpenEXR cube map, atomically: a short chain is completed down to 1 x 1
    faces first (:func:`cubebake.resample.complete_chain`; the file records how many levels were
    given, which is what :func:`cubebake.io.exr.read_exr_cube` returns)."""
    from .io.exr import write_exr_cube as write
    from .resample import complete_chain

    if not isinstance(levels, (list, tuple)) or not levels:
        raise ValueError("write_exr_cube: levels must be a non-empty list of (6, n, n, C) arrays")
    first = np.shape(levels[0])
    if len(first) != 4 or first[0] != 6 or first[1] != first[2] or len(levels) > int(first[1]).bit_length():
        raise ValueError(
            f"write_exr_cube: {len(levels)} levels of shape {first}: a chain of (6, N, N, C) faces "
            "has at most N.bit_length() levels"
        )
    write(path, complete_chain(levels), half=half, given=len(levels))


def write_chain_exr(folder: pathlib.Path, name: str, chain: list[np.ndarray], encoding: str) -> Output:
    """The chain as ``<name>.exr`` (RGBA, alpha = MIP level): a MIP-mapped cube, or for the
    octahedral chain ((S_m, S_m, 4) levels) a 2-D MIP-mapped image completed down to 1 x 1
    (cubebake.octahedral.complete_levels, ``cubebake:levels`` = the chain's M)."""
    enc, half = exr_encoding(encoding)
    path = folder / file_name(name, "specular", "exr")
    if np.ndim(chain[0]) == 3:
        from .io.exr import write_exr_mipmapped
        from .octahedral import GUTTER, complete_levels

        write_exr_mipmapped(path, complete_levels(chain), half=half, given=len(chain), gutter=GUTTER)
    else:
        write_exr_cube(path, chain, half=half)
    return Output(
        path, "exr", "specular", f"RGBA {'half' if half else 'float'}", len(chain), enc, "linear", 1.0, "alpha"
    )


def write_irradiance_exr(
    folder: pathlib.Path, name: str, irradiance: np.ndarray, from_sh: np.ndarray, encoding: str
) -> list[Output]:
    """The irradiance cube and its SH reconstruction as ``<name>_irradiance.exr`` and
    ``<name>_irradiance_sh.exr`` (RGB, one level)."""
    enc, half = exr_encoding(encoding)
    outputs = []
    for role, cube in (("irradiance", irradiance), ("irradiance-sh", from_sh)):
        path = folder / file_name(name, role, "exr")
        write_exr_cube(path, [cube], half=half)
        outputs.append(Output(path, "exr", role, f"RGB {'half' if half else 'float'}", 1, enc, "linear", 1.0, None))
    return outputs


# -- DDS and KTX2 -----------------------------------------------------------------------------------


def check_output_settings(encoding: str, containers, legacy: bool) -> None:
    """SettingsError before anything is written when the DDS legacy header cannot hold the encoding."""
    from .settings import DDS_LEGACY_ENCODINGS

    if legacy and "dds" in containers and encoding not in DDS_LEGACY_ENCODINGS:
        raise SettingsError(
            f"--dds-legacy cannot describe the {encoding} encoding (legacy DDS headers hold 8-bit RGBA only)",
            fix="drop --dds-legacy or use --encoding rgba8 or rgbm",
        )


def _texture_output(
    path: pathlib.Path, container: str, role: str, encoding: str, levels: int, encoded, mip_level_in
) -> Output:
    """The record of a DDS / KTX2 file holding ``encoded`` (an encode.EncodedChain; None for the
    R8 MIP-level cube, which holds m / (M - 1) in [0, 1] exactly and never clips)."""
    from .encode import ALL_SPECS, OBJECTIVE, decode_expressions

    spec = ALL_SPECS[encoding]
    info = None if encoded is None else encoded.range_info
    range_ = None if info is None else info.range
    return Output(
        path,
        container,
        role,
        spec.dxgi_name if container == "dds" else spec.vk_name,
        levels,
        encoding,
        spec.transfer,
        range_,
        mip_level_in,
        clipped_texel_fraction=0.0 if info is None else info.clipped_texel_fraction,
        clipped_energy_fraction=0.0 if info is None else info.clipped_energy_fraction,
        decode=decode_expressions(encoding, range_),
        range_choice=(
            None
            if info is None
            else {
                "method": info.method,
                "objective": OBJECTIVE if info.objective is not None else None,
                "value": info.objective,
            }
        ),
        decode_error=(None if encoded is None or encoded.errors is None else [_level_error(e) for e in encoded.errors]),
        encoder=None if encoded is None else encoded.encoder,
    )


def _level_error(error) -> dict:
    """A level's decode error in the sidecar: level, median, p99 (and rms, max when measured)."""
    out = {"level": error.level, "median": error.median, "p99": error.p99}
    if error.rms is not None:
        out.update(rms=error.rms, max=error.max)
    return out


def write_texture_outputs(
    folder: str | os.PathLike,
    name: str,
    chain: list[np.ndarray],
    irradiance: np.ndarray | None,
    encoding: str,
    containers,
    range_: float | None = None,
    legacy: bool = False,
    bc6h_quality: str = "basic",
) -> list[Output]:
    """Encode the chain (and the irradiance cube, and the MIP-level cube when needed) once and
    write them in every requested texture container; returns the records in write order.

    chain : M arrays (6, n_m, n_m, 4) float32, normalized linear RGB, alpha = m / (M - 1); or
        (S_m, S_m, 4) for the octahedral chain (a 2-D texture with MIP levels in DDS and KTX2).
    irradiance : (6, n, n, 3) float32 or None.
    encoding : one of settings.ENCODINGS; containers : any of "exr", "dds", "ktx2" (exr is
        written by :func:`write_chain_exr`).
    range_ : R, or None for auto; the irradiance cube gets its own auto range unless R is given.
    legacy : pre-DX10 DDS header (rgba8 / rgbm only).
    bc6h_quality : the BC6H encoder's profile (encoding "bc6h" only).
    """
    from .encode import encode_chain
    from .io.ktx2 import cubebake_metadata
    from .io.texture import write_texture

    containers = [c for c in containers if c in TEXTURE_CONTAINERS]
    check_output_settings(encoding, containers, legacy)
    if not containers:
        return []
    folder = pathlib.Path(folder)
    count = len(chain)
    if np.ndim(chain[0]) == 3:  # the octahedral chain: square 2-D levels, written with faceCount 1
        chain = [level[None] for level in chain]
    specular = encode_chain(chain, encoding, range_, bc6h_quality)
    irr = None
    if irradiance is not None:
        rgba = np.concatenate([irradiance[..., :3], np.zeros(irradiance.shape[:3] + (1,), np.float32)], axis=-1)
        irr = encode_chain([rgba], encoding, range_, bc6h_quality)
    n0 = chain[0].shape[1]
    cubes = [("specular", encoding, specular.levels, specular, count, n0)]
    if specular.miplevel is not None:
        cubes.append(("miplevel", "r8", specular.miplevel, None, count, n0))
    if irr is not None:
        cubes.append(("irradiance", encoding, irr.levels, irr, 1, irradiance.shape[1]))
    written = []
    for container in containers:
        level_file = file_name(name, "miplevel", container)
        for role, enc, levels, encoded, mips, size in cubes:
            path = folder / file_name(name, role, container)
            mip_level_in = (level_file if specular.miplevel is not None else "alpha") if role == "specular" else None
            record = _texture_output(path, container, role, enc, mips, encoded, mip_level_in)
            meta = cubebake_metadata(
                enc,
                1.0 if record.range is None else record.range,
                mips,
                role=role,
                **({"mip_level_in": mip_level_in} if role == "specular" else {}),
            )
            write_texture(path, levels, enc, container, legacy=legacy, key_values={"cubebake": meta}, face_size=size)
            written.append(record)
    return written


# -- shader includes --------------------------------------------------------------------------------


def write_shaders(
    folder: pathlib.Path,
    name: str,
    languages,
    irradiance_coeffs: np.ndarray,
    written: list[Output],
    roughness_map: str | None = None,
) -> list[Output]:
    """``<name>.hlsl`` / ``<name>.glsl`` includes matching the written textures: they decode the
    engine container's encoding (DDS / KTX2 when written, else the EXR's float encoding) and
    evaluate the *normalized* SH irradiance ``irradiance_coeffs`` (E_lm divided by average_rgb,
    like the stored maps; bands up to 2 go into the include); roughness_map: a GGX chain's (see
    :func:`cubebake.shader.emit_shader`), None for phong and blinn."""
    from .io.atomic import write_bytes_atomic
    from .shader import emit_shader

    textures = [o for o in written if o.container in TEXTURE_CONTAINERS] or list(written)
    specular = next(o for o in textures if o.role == "specular")
    irradiance = next((o for o in textures if o.role == "irradiance"), None)
    count = min(len(irradiance_coeffs), 9)
    count = 9 if count >= 9 else (4 if count >= 4 else 1)
    outputs = []
    for language in languages:
        text = emit_shader(
            language,
            specular.encoding,
            float(specular.range),
            specular.levels,
            irradiance_coeffs[:count],
            miplevel_separate=specular.mip_level_in != "alpha",
            irradiance_range=None if irradiance is None else float(irradiance.range),
            roughness_map=roughness_map,
        )
        path = folder / file_name(name, "shader", language)
        write_bytes_atomic(path, text.encode("utf-8"))
        outputs.append(
            Output(
                path, language, "shader", None, specular.levels, specular.encoding, None, None, specular.mip_level_in
            )
        )
    return outputs


# -- The preview (cubebake.preview) -----------------------------------------------------------------


def write_preview_outputs(folder: pathlib.Path, name: str, sidecar_path: pathlib.Path, written: list[Output]):
    """``<name>_preview.png`` (spheres lit by the bake) and ``<name>_preview_levels.png`` / ``.json``
    (every level and its legend), rendered from the staged files the sidecar ``sidecar_path``
    lists (:func:`cubebake.preview.write_preview`): (their Output records, the seconds it took).
    Their entries hold the container (png, json) and the encoding of the file they were read from."""
    from .preview import write_preview

    files = write_preview(sidecar_path, folder / file_name(name, "preview", "png"))
    source = next(o for o in written if o.path.name == files.source.name)
    records = [
        Output(path, path.suffix[1:], role, None, source.levels, source.encoding, None, None, None)
        for path, role in (
            (files.picture, "preview"),
            (files.sheet, "preview-levels"),
            (files.legend, "preview-levels"),
        )
    ]
    return records, files.seconds
