"""The outputs the independent readers check: small float chains, encoded and written with
cubebake's own DDS / KTX2 writers, plus what a GPU must return for them.

Everything the GPU side compares against is computed here from first principles (the format
definitions of the Vulkan / D3D / GL specs), not with cubebake's decoders, so that a reader and a
writer that share one mistake cannot agree by accident. cubebake.encode is used only to *produce*
the files and to say which encoding keeps the MIP level where.
"""

from __future__ import annotations

import dataclasses
import pathlib

import numpy as np

from cubebake import cubemap
from cubebake.encode import encode_chain
from cubebake.settings import ENCODINGS, full_chain_length

CHAINS = {"4": (4, 3), "8": (8, 4), "16": (16, 5), "16m1": (16, 1), "16m3": (16, 3)}
"""Chain label -> (face size, M): the full chains of 4, 8, 16 texels (M = 3 and 5 need rgb10a2's
separate cube, M = 4 does not) and two partial chains of a 16-texel face (one level; three)."""
SCALED_RANGE = 8.0  # R for the scaled encodings; the chains reach a little above it (clipping)
AUTO_RANGE_CHAINS = ("8",)  # these bake with the auto range: specular and irradiance then get their own R


@dataclasses.dataclass
class Case:
    """One bake: the float chain and irradiance cube, their encoding and the files that
    cubebake.outputs.write_texture_outputs wrote from them."""

    encoding: str
    label: str  # key of CHAINS
    size: int
    chain: list  # M arrays (6, n, n, 4) float32, alpha = m / (M - 1)
    encoded: object  # cubebake.encode.EncodedChain of the chain (what the writer encoded)
    irradiance: np.ndarray  # (6, IRRADIANCE_SIZE, IRRADIANCE_SIZE, 3) float32
    irradiance_encoded: object  # EncodedChain of the one-level irradiance cube
    files: dict  # container -> path of the specular cube
    miplevel_files: dict  # container -> path of the R8 MIP-level cube (empty when alpha holds it)
    irradiance_files: dict  # container -> path of the irradiance cube
    entries: dict  # (role, container) -> the sidecar entry write_texture_outputs returned
    legacy_files: dict  # role -> path, the same outputs with the pre-DX10 DDS header (rgba8, rgbm)

    @property
    def mip_count(self) -> int:
        return len(self.chain)

    @property
    def range(self) -> float:
        return self.encoded.range_info.range

    @property
    def key(self) -> str:
        return f"{self.encoding}_{self.label}"


def float_chain(size: int, count: int, encoding: str, rng: np.random.Generator) -> list[np.ndarray]:
    """A chain of ``count`` levels of distinct texels: log-normal HDR radiance, some exact zeros,
    some values at and above the scaled range R, alpha = m / (M - 1)."""
    assert 1 <= count <= full_chain_length(size)
    top = SCALED_RANGE if encoding in ("rgb10a2", "rgba8", "rgba8-srgb", "rgbm") else 40.0
    levels = []
    for m in range(count):
        n = max(size >> m, 1)
        rgb = np.exp(rng.normal(np.log(0.3 * top), 1.6, size=(6, n, n, 3)))
        flat = rgb.reshape(-1, 3)
        k = flat.shape[0]
        flat[rng.integers(0, k, size=max(k // 16, 1)), rng.integers(0, 3)] = 0.0
        flat[rng.integers(0, k, size=max(k // 32, 1))] = 0.0
        flat[rng.integers(0, k, size=max(k // 32, 1)), 1] = top
        rgb = np.minimum(rgb, 1.2 * top)
        alpha = np.full((6, n, n, 1), m / (count - 1) if count > 1 else 0.0)
        levels.append(np.concatenate([rgb, alpha], axis=-1).astype(np.float32))
    return levels


IRRADIANCE_SIZE = 4
SCALED = ("rgb10a2", "rgba8", "rgba8-srgb", "rgbm")
LEGACY = ("rgba8", "rgbm")  # the pre-DX10 DDS header exists for R8G8B8A8_UNORM (and R8)


def bake_cases(folder: pathlib.Path, rng: np.random.Generator, encodings=ENCODINGS, chains=tuple(CHAINS)) -> list[Case]:
    """Write the DDS and KTX2 outputs of every (encoding, chain) into folder with the pipeline's
    writer, cubebake.outputs.write_texture_outputs (specular, MIP-level and irradiance cubes)."""
    from cubebake.outputs import write_texture_outputs

    cases = []
    for encoding in encodings:
        for label in chains:
            size, count = CHAINS[label]
            chain = float_chain(size, count, encoding, rng)
            irradiance = 0.2 * float_chain(IRRADIANCE_SIZE, 1, encoding, rng)[0][..., :3]
            range_ = SCALED_RANGE if encoding in SCALED and label not in AUTO_RANGE_CHAINS else None
            name = f"cube_{encoding}_{label}"
            written = write_texture_outputs(folder, name, chain, irradiance, encoding, ("dds", "ktx2"), range_)
            by_role: dict = {"specular": {}, "miplevel": {}, "irradiance": {}}
            entries = {}
            for out in written:
                by_role[out.role][out.container] = out.path
                entries[(out.role, out.container)] = out.entry()
            legacy_files = {}
            if encoding in LEGACY:
                for out in write_texture_outputs(
                    folder, f"{name}_legacy", chain, irradiance, encoding, ("dds",), range_, legacy=True
                ):
                    legacy_files[out.role] = out.path
            # the encoder is deterministic: this is what the writer encoded
            encoded = encode_chain(chain, encoding, range_)
            irr_rgba = np.concatenate([irradiance, np.zeros(irradiance.shape[:3] + (1,), np.float32)], axis=-1)
            irradiance_encoded = encode_chain([irr_rgba], encoding, range_)
            cases.append(
                Case(
                    encoding,
                    label,
                    size,
                    chain,
                    encoded,
                    irradiance,
                    irradiance_encoded,
                    by_role["specular"],
                    by_role["miplevel"],
                    by_role["irradiance"],
                    entries,
                    legacy_files,
                )
            )
    return cases


# ---------------------------------------------------------------------------------------------
# What a sampler returns for a texel, from the bytes (GL ES 3.0 / Vulkan format definitions)


def srgb_eotf(v: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 decode, as the GL ES 3.0 spec (eq. 3.27) defines sRGB texture conversion."""
    v = np.asarray(v, dtype=np.float64)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def sampled_values(data: np.ndarray, encoding: str) -> np.ndarray:
    """The RGBA a GL sampler returns for texels (6, n, n, B) uint8 of ``encoding``: (6, n, n, 4) float64.

    UNORM channels are code / (2^bits - 1); sRGB colour channels are sRGB-decoded, alpha linear;
    float formats are their values; RGB9E5 is mantissa * 2^(exponent - 15 - 9) with alpha 1;
    R8 gives (r, 0, 0, 1).
    """
    shape = data.shape[:-1]
    raw = np.ascontiguousarray(data)
    out = np.zeros(shape + (4,), dtype=np.float64)
    if encoding == "rgba16f":
        return raw.view("<f2").reshape(shape + (4,)).astype(np.float64)
    if encoding == "rgba32f":
        return raw.view("<f4").reshape(shape + (4,)).astype(np.float64)
    if encoding == "r8":
        out[..., 0] = raw[..., 0] / 255.0
        out[..., 3] = 1.0
        return out
    if encoding == "r11g11b10f":  # per channel a 5-bit exponent e (bias 15) above an M-bit mantissa m
        word = raw.view("<u4").reshape(shape).astype(np.int64)
        for c, (offset, bits) in enumerate(((0, 6), (11, 6), (22, 5))):
            e, m = (word >> (offset + bits)) & 31, ((word >> offset) & ((1 << bits) - 1)).astype(np.float64)
            out[..., c] = np.where(e == 0, m * 2.0 ** (-14 - bits), (1 + m / 2**bits) * 2.0 ** (e - 15.0))
        out[..., 3] = 1.0
        return out
    if encoding in ("rgb10a2", "rgb9e5"):
        word = raw.view("<u4").reshape(shape).astype(np.int64)
        if encoding == "rgb10a2":
            for c in range(3):
                out[..., c] = ((word >> (10 * c)) & 1023) / 1023.0
            out[..., 3] = (word >> 30) / 3.0
        else:
            scale = 2.0 ** ((word >> 27) - 24)
            for c in range(3):
                out[..., c] = ((word >> (9 * c)) & 511) * scale
            out[..., 3] = 1.0
        return out
    v = raw.astype(np.float64) / 255.0
    if encoding == "rgba8-srgb":
        out[..., :3] = srgb_eotf(v[..., :3])
        out[..., 3] = v[..., 3]
        return out
    return v  # rgba8, rgbm


def decode_sampled(sampled: np.ndarray, encoding: str, range_: float) -> np.ndarray:
    """Linear radiance (..., 3) from what the sampler returned, by the documented decode of each
    encoding (the math an engine's shader does)."""
    rgb = sampled[..., :3].astype(np.float64)
    if encoding in ("rgba16f", "rgba32f", "rgb9e5", "r11g11b10f"):
        return rgb
    if encoding in ("rgb10a2", "rgba8"):
        return range_ * rgb**2.2
    if encoding == "rgba8-srgb":
        return range_ * rgb
    if encoding == "rgbm":
        return range_ * rgb * sampled[..., 3:4]
    raise AssertionError(encoding)


def quantization_bound(chain_rgb: np.ndarray, sampled: np.ndarray, encoding: str, range_: float) -> np.ndarray:
    """Largest |decoded - input| (..., 3) a correct encoder can leave: half a code step, mapped
    through the decode, of the (clipped) input value."""
    c = np.asarray(chain_rgb, dtype=np.float64)
    if encoding == "rgba32f":
        return np.zeros_like(c)
    if encoding == "rgba16f":
        return np.maximum(np.abs(c) * 2.0**-11, 2.0**-25)
    if encoding == "r11g11b10f":  # half a 6-bit (R, G) or 5-bit (B) mantissa step, subnormal below 2**-14
        bits = np.array([6, 6, 5])
        return np.maximum(np.abs(c), 2.0**-14) * 2.0 ** (-bits - 1.0)
    if encoding == "rgb9e5":
        peak = c.max(axis=-1, keepdims=True)
        return np.broadcast_to(np.maximum(peak * 2.0**-9, 2.0**-25), c.shape).copy()
    x = np.clip(c / range_, 0.0, 1.0)
    if encoding in ("rgb10a2", "rgba8"):
        h = 0.5 / (1023.0 if encoding == "rgb10a2" else 255.0)
        g = x ** (1 / 2.2)
        up, down = np.minimum(g + h, 1.0) ** 2.2 - x, x - np.maximum(g - h, 0.0) ** 2.2
        return range_ * np.maximum(up, down) * (1 + 1e-6) + 1e-7 * range_
    if encoding == "rgba8-srgb":
        from cubebake.encode import srgb_encode  # the OETF only sets the size of a step

        g = srgb_encode(x)
        h = 0.5 / 255.0
        up, down = srgb_eotf(np.minimum(g + h, 1.0)) - x, x - srgb_eotf(np.maximum(g - h, 0.0))
        return range_ * np.maximum(up, down) * (1 + 1e-6) + 1e-7 * range_
    if encoding == "rgbm":
        return range_ * (0.5 / 255.0) * sampled[..., 3:4] * np.ones_like(c) + 1e-7 * range_
    raise AssertionError(encoding)


def clipped_input(chain_rgb: np.ndarray, encoding: str, range_: float) -> np.ndarray:
    """The input as the encoding can hold it: clipped to [0, R] (scaled) or the format's maximum."""
    c = np.asarray(chain_rgb, dtype=np.float64)
    top = {
        "rgba16f": 65504.0,
        "rgb9e5": 65408.0,
        "rgba32f": np.inf,
        "r11g11b10f": np.array([65024.0, 65024.0, 64512.0]),
    }
    top = top.get(encoding, range_)
    return np.clip(c, 0.0, top)


def grid(result: dict) -> np.ndarray:
    """A rendered grid {size m, rgba base64} -> (6, m, m, 4) float32 indexed [face, j, i]."""
    import base64

    m = result["size"]
    a = np.frombuffer(base64.b64decode(result["rgba"]), dtype=np.float32).reshape(m, 6, m, 4)
    return a.transpose(1, 0, 2, 3)


def face_axes_flat() -> list[float]:
    """cubebake.cubemap.FACE_AXES as the page wants it: 6 faces x (c, u, v) x 3 components."""
    return cubemap.FACE_AXES.ravel().tolist()
