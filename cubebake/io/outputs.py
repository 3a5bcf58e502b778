"""The engine-ready outputs of a bake: the encoded chain (and irradiance, and MIP-level cube) as DDS / KTX2.

One call for the pipeline: :func:`write_texture_outputs` encodes once per cube, writes every
requested container (atomically) and returns the sidecar ``outputs`` entries of what it wrote.

File names, for a bake named ``<name>``:
    <name>.dds / <name>.ktx2                        the prefiltered specular chain ("specular")
    <name>_miplevel.dds / <name>_miplevel.ktx2      the R8 MIP-level cube, when the encoding's alpha
                                                    cannot hold the level ("miplevel")
    <name>_irradiance.dds / <name>_irradiance.ktx2  the single-level irradiance cube ("irradiance")

Each KTX2 file carries a ``cubebake`` key with the compact JSON of its sidecar entry's essentials
(encoding, range, mip_count, transfer, alpha, role), so a loader can decode it without the sidecar.
"""

from __future__ import annotations

import os
import pathlib

import numpy as np

from ..encode import ALL_SPECS, OBJECTIVE, EncodedChain, decode_expressions, encode_chain
from ..errors import SettingsError
from .dds import LEGACY_ENCODINGS
from .ktx2 import cubebake_metadata
from .texture import write_texture

TEXTURE_CONTAINERS = ("dds", "ktx2")


def check_output_settings(encoding: str, containers, legacy: bool) -> None:
    """SettingsError before anything is written when the DDS legacy header cannot hold the encoding."""
    if legacy and "dds" in containers and encoding not in LEGACY_ENCODINGS:
        raise SettingsError(f"--dds-legacy cannot describe the {encoding} encoding (legacy DDS headers hold "
                            "8-bit RGBA only)", fix="drop --dds-legacy or use --encoding rgba8 or rgbm")


def _entry(path: pathlib.Path, container: str, role: str, encoding: str, levels: int, range_: float | None,
           chain: EncodedChain | None, mip_level_in) -> dict:
    spec = ALL_SPECS[encoding]
    entry = {
        "path": path.name,
        "container": container,
        "role": role,
        "format": spec.dxgi_name if container == "dds" else spec.vk_name,
        "levels": levels,
        "mip_level_in": mip_level_in,
        "encoding": encoding,
        "transfer": spec.transfer,
        "range": range_,
    }
    # every DDS / KTX2 entry carries the clipping figures and the decode (README's sidecar schema);
    # the R8 MIP-level cube holds m / (M - 1) in [0, 1] exactly, so it never clips
    entry["clipped_texel_fraction"] = 0.0 if chain is None else chain.range_info.clipped_texel_fraction
    entry["clipped_energy_fraction"] = 0.0 if chain is None else chain.range_info.clipped_energy_fraction
    entry["decode"] = decode_expressions(encoding, range_)
    # how R was chosen and what the scaled encodings lose per level (encode.py's module docstring)
    info = None if chain is None else chain.range_info
    entry["range_choice"] = (None if info is None else
                             {"method": info.method, "objective": OBJECTIVE if info.objective is not None else None,
                              "value": info.objective})
    entry["decode_error"] = (None if chain is None or chain.errors is None else
                             [{"level": e.level, "median": e.median, "p99": e.p99} for e in chain.errors])
    return entry


def write_texture_outputs(out_dir: str | os.PathLike, name: str, chain: list[np.ndarray],
                          irradiance: np.ndarray | None, encoding: str, containers,
                          range_: float | None = None, legacy: bool = False) -> list[tuple[pathlib.Path, dict]]:
    """Encode and write the DDS / KTX2 outputs of a bake; returns [(path, sidecar entry)] in write order.

    chain : M arrays (6, n_m, n_m, 4) float32, normalized linear RGB, alpha = m / (M - 1).
    irradiance : (6, n, n, 3) float32 or None.
    encoding : one of settings.ENCODINGS; containers : any of "exr", "dds", "ktx2" (exr is ignored
        here: the EXR writer is separate).
    range_ : R, or None for auto; the irradiance cube gets its own auto range unless R is given.
    legacy : pre-DX10 DDS header (rgba8 / rgbm only).
    """
    containers = [c for c in containers if c in TEXTURE_CONTAINERS]
    check_output_settings(encoding, containers, legacy)
    if not containers:
        return []
    out_dir = pathlib.Path(out_dir)
    count = len(chain)
    specular = encode_chain(chain, encoding, range_)
    r = specular.range_info.range
    irr = None
    if irradiance is not None:
        irr_rgba = np.concatenate([irradiance[..., :3], np.zeros(irradiance.shape[:3] + (1,), np.float32)], axis=-1)
        irr = encode_chain([irr_rgba], encoding, range_)
    written = []
    for container in containers:
        ext = container
        level_path = out_dir / f"{name}_miplevel.{ext}"
        mip_level_in = level_path.name if specular.miplevel is not None else "alpha"
        path = out_dir / f"{name}.{ext}"
        entry = _entry(path, container, "specular", encoding, count, r, specular, mip_level_in)
        meta = cubebake_metadata(encoding, r, count, role="specular", mip_level_in=mip_level_in)
        write_texture(path, specular.levels, encoding, container, legacy=legacy, key_values={"cubebake": meta})
        written.append((path, entry))
        if specular.miplevel is not None:
            entry = _entry(level_path, container, "miplevel", "r8", count, None, None, None)
            meta = cubebake_metadata("r8", 1.0, count, role="miplevel")
            write_texture(level_path, specular.miplevel, "r8", container, legacy=legacy,
                          key_values={"cubebake": meta})
            written.append((level_path, entry))
        if irr is not None:
            ipath = out_dir / f"{name}_irradiance.{ext}"
            ir = irr.range_info.range
            entry = _entry(ipath, container, "irradiance", encoding, 1, ir, irr, None)
            meta = cubebake_metadata(encoding, ir, 1, role="irradiance")
            write_texture(ipath, irr.levels, encoding, container, legacy=legacy, key_values={"cubebake": meta})
            written.append((ipath, entry))
    return written
