"""Texel encodings of a prefiltered MIP chain: float, scaled gamma 8/10-bit, sRGB, shared exponent, RGBM.

Why scaled low-precision encodings work
---------------------------------------
A prefiltered environment map normalized by its mean radiance reaches ~20-100 x display white in
linear units (the sun and sky survive the wide lobes), but only ~4-8 x in a gamma-2.2 space
(100 ** (1 / 2.2) = 8.1). Dividing by a range R and storing (c / R) ** (1 / 2.2) in 8 or 10 bits
keeps the relative error small over the whole range; the shader multiplies the decoded value by R.

Input and output arrays
-----------------------
rgba : ndarray (6, n, n, 4) float32 -- one level: linear normalized radiance in RGB (>= 0, any
    magnitude), alpha = m / (M - 1), the MIP level of the level (0 when M = 1). (6, n, n, 3) is
    accepted and means alpha = 0.
encoded : ndarray (6, n, n, B) uint8 -- the little-endian texels exactly as they lie in a DDS /
    KTX2 file, B = bytes_per_texel of the encoding.
decoded : ndarray (6, n, n, 4) float32 -- linear radiance in RGB, alpha as documented per encoding
    (the MIP level m / (M - 1) for the level-alpha encodings, 1 for rgb9e5, the multiplier for rgbm).

Encodings (``ENCODING_SPECS``, keyed by exactly ``settings.ENCODINGS``)
------------------------------------------------------------------------
rgba16f : R16G16B16A16 float, linear. Round to nearest even (IEEE); values beyond the largest half
    65504 are clamped to it (counted as clipped). alpha = m / (M - 1) to within half precision
    (relative error <= 2**-11, e.g. 1/3 is stored as 0.33325).
rgba32f : R32G32B32A32 float, linear, exact; alpha exact.
rgb10a2 : R10G10B10A2 UNORM in one little-endian uint32 (R bits 0-9, G 10-19, B 20-29, A 30-31).
    stored = round(1023 (min(c / R, 1)) ** (1 / 2.2)); decode rgb = R * (stored / 1023) ** 2.2.
    Alpha holds the level only when 2 bits represent every m / (M - 1) exactly, that is when
    M - 1 divides 3 (M = 1, 2, 4); otherwise alpha is 3 (1.0) and the level is in the separate R8
    cube (``needs_miplevel_cube``). M = 3 needs the cube: 1/2 is not a 2-bit value.
rgba8 : R8G8B8A8 UNORM, stored = round(255 (min(c / R, 1)) ** (1 / 2.2)), alpha = round(255 a).
rgba8-srgb : R8G8B8A8 UNORM_SRGB, stored = round(255 srgb_oetf(min(c / R, 1))) (IEC 61966-2-1), so
    the sampler decodes to linear c / R; the shader multiplies by R. Alpha is linear (as in every
    _SRGB format), round(255 a).
rgb9e5 : R9G9B9E5 shared exponent (DXGI R9G9B9E5_SHAREDEXP = Vulkan E5B9G9R9_UFLOAT_PACK32, R
    bits 0-8, G 9-17, B 18-26, E 27-31), encoded with the exact algorithm of
    EXT_texture_shared_exponent / the D3D11 functional spec (N = 9, B = 15, Emax = 31, values
    clamped to [0, 65408], round to nearest). Unscaled (R = 1). No alpha: the level is in the
    separate cube; decoded alpha = 1.
rgbm : RGBA8 UNORM holding RGB * M in linear space: with x = min(c / R, 1) per channel,
    M = max(x_r, x_g, x_b, 1/255) rounded UP to a multiple of 1/255 (m8 = ceil(255 M - 0.001), 1..255;
    the 0.001 keeps float noise on an exact multiple from bumping M a step up), and
    rgb8 = round(255 x / (m8 / 255)). decode rgb = R * (rgb8 / 255) * (m8 / 255). The floor 1/255
    keeps black texels well defined (m8 = 1, rgb8 = 0). The error of a channel is at most half a
    step of m8 / 255**2 * R. Alpha is the multiplier; the level is in the separate cube; decoded
    alpha = m8 / 255.

The internal ``r8`` (``MIPLEVEL_SPEC``, R8 UNORM) holds the separate MIP-level cube:
round(255 m / (M - 1)), the same size and chain as the colour cube (``<name>_miplevel.dds/.ktx2``).

Quantization is round-to-nearest (floor(x + 0.5) on non-negative values, IEEE round-to-nearest-even
for the float formats), so encode -> decode is within half a step of the (clipped) input; all
arithmetic is float64 numpy on fixed shapes, hence deterministic.

The decode error (``decode_errors``)
-----------------------------------
What a scaled encoding loses, per level, against the float chain it encodes. With f the float RGB
of a texel (the chain as the bake computed it, float32) and d its decoded RGB,

    r = max_c |d_c - f_c| / max(max_c f_c, floor),   floor = ERROR_FLOOR x mean_level(max_c f_c)

the error of the texel's worst channel relative to its brightest one (a dark channel of a
saturated colour is measured against the colour's brightness, not against itself), with a floor
of 1e-3 of the level's solid-angle-weighted mean brightness so that black texels count as
absolute errors. The sidecar records per level the median and the 99th percentile of r over the
level's texels weighted by their solid angle (the value below which that fraction of the sphere
lies; a texel clipped at R has r = 1 - R / max_c f_c, nearly 1 for a clipped sun), over every
texel of levels up to REPORT_SAMPLES texels, every k-th of larger ones. A level whose
median is above MEDIAN_ERROR_WARNING (5%) is warned about: the encoding bands visibly there.

The range R (``choose_range``)
------------------------------
Auto range (the default of the scaled encodings rgb10a2, rgba8, rgba8-srgb, rgbm) minimizes the
objective

    J(R) = max over levels of the 99th percentile of r (as above)

over the ladder {1, 1.25, 1.5, 2, 2.5, 3, 4, 5, 6, 8} x 10**k, from the largest weighted median
texel brightness of the levels (clipping half a level's sphere is never better) up to the first
ladder value at or above the chain's peak (which clips nothing): at every third ladder value,
then at every one around the best of those (J has one valley: it falls while a larger R clips
less and rises as the steps coarsen). It takes the largest R whose J is within
AUTO_OBJECTIVE_SLACK (2%) of the minimum found (less clipping for a difference one cannot see,
and a choice that tiny input changes do not flip). J is evaluated on at most ERROR_SAMPLES texels
per level (every k-th texel, k coprime with the face size: deterministic).
A larger R keeps more of a sun but makes every step of the 8 or 10 bits coarser (the relative
step of gamma 2.2 grows as R ** (1 / 2.2)); R just above the peak keeps all the energy (the
clip-energy rule cubebake used before chose about that) and left rooitou_park's levels at a
17% median error in rgba8. Under J a sun may clip in the sharp levels, where it covers less than
1% of the sphere, when that buys precision everywhere else; the blurred levels, where its glow
covers more, keep it. The chosen R, J and what R clips (``clipped_texel_fraction``,
``clipped_energy_fraction``: solid-angle-weighted energy above R over the chain's energy,
E = sum_m sum_texels sum_c max(c, 0) Omega_texel) are recorded. An explicit R (``--range``) that
clips at least REFUSED_CLIP_FRACTION (90%) of the chain's texels is refused (SettingsError): the
stored levels would be flat at R. The float encodings (rgba16f, rgba32f, rgb9e5) use R = 1 and
clip only at their largest finite value.

References: D3D11.3 functional spec 3.2.2 / EXT_texture_shared_exponent (RGB9E5); IEC 61966-2-1
(sRGB); Khronos Data Format Specification 1.3, chapter 13 (transfer functions); Microsoft
DXGI_FORMAT and Vulkan VkFormat enumerations (format numbers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import SettingsError
from .settings import ENCODINGS

GAMMA = 2.2
"""Exponent of the gamma transfer of rgb10a2 and rgba8: stored = x ** (1 / GAMMA)."""

ERROR_FLOOR = 1e-3
"""Floor of the relative decode error's denominator, a fraction of the level's mean brightness."""

ERROR_QUANTILES = (0.5, 0.99)
"""The quantiles of the decode error the sidecar records per level (median, 99th percentile)."""

MEDIAN_ERROR_WARNING = 0.05
"""A level whose median decode error is above this is warned about."""

ERROR_SAMPLES = 8192
"""Texels per level (at most) on which the auto range's objective is evaluated."""

REPORT_SAMPLES = 1 << 19
"""Texels per level (at most) on which the recorded decode error is measured: every texel up to
256-texel faces (393216), every k-th of larger levels (quantiles within about 0.2% of all texels')."""

AUTO_COARSE_STEP = 3
"""The auto range evaluates every third ladder value, then every one around the best of those."""

AUTO_OBJECTIVE_SLACK = 0.02
"""The auto range takes the largest R whose objective is within this fraction of the minimum."""

REFUSED_CLIP_FRACTION = 0.9
"""An explicit range that clips at least this fraction of the chain's texels is refused."""

OBJECTIVE = "max over levels of the 99th percentile of the solid-angle-weighted relative decode error"
"""The auto range's objective, in words (recorded in the sidecar)."""

RANGE_LADDER = (1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0)
"""Mantissas of the stable range values m x 10**k."""

RGBM_CEIL_TOLERANCE = 1e-3
"""Slack, in multiplier codes, of RGBM's ceil: a peak within 0.001 / 255 above k / 255 keeps m8 = k."""

HALF_MAX = 65504.0
RGB9E5_MAX = 65408.0  # (2**9 - 1) / 2**9 * 2**(31 - 15)
_RGB9E5_N, _RGB9E5_B = 9, 15


@dataclass(frozen=True)
class EncodingSpec:
    """Facts of one texel encoding.

    name : registry name (settings.ENCODINGS, or "r8").
    bytes_per_texel : B, size of one texel in bytes.
    dxgi_format, dxgi_name : DXGI_FORMAT value and name (DDS DX10 header).
    vk_format, vk_name : VkFormat value and name (KTX2 vkFormat).
    type_size : KTX2 typeSize (component size, or 4 for the PACK32 formats).
    transfer : "linear", "gamma2.2", "srgb" or "rgbm".
    alpha : what alpha holds: "level" (m / (M - 1)), "level-2bit" (the level when M - 1 divides 3,
        else 1 and the level is in the separate cube), "multiplier" (RGBM's M), "none".
    scaled : True when the range R applies (stored values are radiance / R).
    channels : the texel layout in words.
    """

    name: str
    bytes_per_texel: int
    dxgi_format: int
    dxgi_name: str
    vk_format: int
    vk_name: str
    type_size: int
    transfer: str
    alpha: str
    scaled: bool
    channels: str

    @property
    def alpha_holds_level(self) -> bool:
        """True when alpha can carry the MIP level (always for "level", for short chains for "level-2bit")."""
        return self.alpha in ("level", "level-2bit")


ENCODING_SPECS: dict[str, EncodingSpec] = {
    "rgba16f": EncodingSpec(
        "rgba16f",
        8,
        10,
        "DXGI_FORMAT_R16G16B16A16_FLOAT",
        97,
        "VK_FORMAT_R16G16B16A16_SFLOAT",
        2,
        "linear",
        "level",
        False,
        "4 x float16 little-endian: R, G, B, A",
    ),
    "rgba32f": EncodingSpec(
        "rgba32f",
        16,
        2,
        "DXGI_FORMAT_R32G32B32A32_FLOAT",
        109,
        "VK_FORMAT_R32G32B32A32_SFLOAT",
        4,
        "linear",
        "level",
        False,
        "4 x float32 little-endian: R, G, B, A",
    ),
    "rgb10a2": EncodingSpec(
        "rgb10a2",
        4,
        24,
        "DXGI_FORMAT_R10G10B10A2_UNORM",
        64,
        "VK_FORMAT_A2B10G10R10_UNORM_PACK32",
        4,
        "gamma2.2",
        "level-2bit",
        True,
        "uint32 little-endian: R bits 0-9, G 10-19, B 20-29, A 30-31 (UNORM)",
    ),
    "rgba8": EncodingSpec(
        "rgba8",
        4,
        28,
        "DXGI_FORMAT_R8G8B8A8_UNORM",
        37,
        "VK_FORMAT_R8G8B8A8_UNORM",
        1,
        "gamma2.2",
        "level",
        True,
        "4 x uint8 UNORM: R, G, B, A",
    ),
    "rgba8-srgb": EncodingSpec(
        "rgba8-srgb",
        4,
        29,
        "DXGI_FORMAT_R8G8B8A8_UNORM_SRGB",
        43,
        "VK_FORMAT_R8G8B8A8_SRGB",
        1,
        "srgb",
        "level",
        True,
        "4 x uint8: R, G, B sRGB-encoded, A linear UNORM",
    ),
    "rgb9e5": EncodingSpec(
        "rgb9e5",
        4,
        67,
        "DXGI_FORMAT_R9G9B9E5_SHAREDEXP",
        123,
        "VK_FORMAT_E5B9G9R9_UFLOAT_PACK32",
        4,
        "linear",
        "none",
        False,
        "uint32 little-endian: R mantissa bits 0-8, G 9-17, B 18-26, shared exponent 27-31",
    ),
    "rgbm": EncodingSpec(
        "rgbm",
        4,
        28,
        "DXGI_FORMAT_R8G8B8A8_UNORM",
        37,
        "VK_FORMAT_R8G8B8A8_UNORM",
        1,
        "rgbm",
        "multiplier",
        True,
        "4 x uint8 UNORM: R*M, G*M, B*M (normalized), M",
    ),
}

MIPLEVEL_SPEC = EncodingSpec(
    "r8",
    1,
    61,
    "DXGI_FORMAT_R8_UNORM",
    9,
    "VK_FORMAT_R8_UNORM",
    1,
    "linear",
    "none",
    False,
    "1 x uint8 UNORM: the MIP level m / (M - 1)",
)
"""The one-channel cube that holds the MIP level for encodings whose alpha cannot."""

ALL_SPECS: dict[str, EncodingSpec] = {**ENCODING_SPECS, MIPLEVEL_SPEC.name: MIPLEVEL_SPEC}

assert tuple(ENCODING_SPECS) == ENCODINGS  # the registry and the settings agree


def encoding_spec(encoding: str) -> EncodingSpec:
    """The spec of ``encoding`` (one of settings.ENCODINGS or "r8"); SettingsError otherwise."""
    spec = ALL_SPECS.get(encoding)
    if spec is None:
        raise SettingsError(f"unknown encoding {encoding!r}", fix=f"use one of: {', '.join(ENCODINGS)}")
    return spec


def needs_miplevel_cube(encoding: str, mip_count: int) -> bool:
    """True when the MIP level of an M-level chain must go into a separate R8 cube.

    rgb9e5 and rgbm have no alpha for it; rgb10a2's 2-bit alpha represents m / (M - 1) exactly
    only for M = 1, 2, 4. A single-level chain (M = 1) never needs the cube (its level is 0).
    """
    spec = encoding_spec(encoding)
    if mip_count < 1:
        raise ValueError(f"mip_count must be >= 1, got {mip_count}")
    if mip_count == 1:
        return False
    if spec.alpha == "level":
        return False
    if spec.alpha == "level-2bit":
        return 3 % (mip_count - 1) != 0
    return spec.name != "r8"


def miplevel_levels(sizes, mip_count: int, faces: int = 6) -> list[np.ndarray]:
    """The MIP-level cube of a chain: level m is an array (6, n_m, n_m, 1) float32 filled with m / (M - 1).

    sizes : face sizes n_m of levels 0 .. M-1 (len(sizes) == mip_count).
    mip_count : M; the value is 0 everywhere when M = 1.
    """
    sizes = [int(n) for n in sizes]
    if len(sizes) != mip_count or mip_count < 1:
        raise ValueError(f"need {mip_count} level sizes, got {len(sizes)}")
    out = []
    for m, n in enumerate(sizes):
        value = m / (mip_count - 1) if mip_count > 1 else 0.0
        out.append(np.full((faces, n, n, 1), value, dtype=np.float32))
    return out


# ---------------------------------------------------------------------------------------------
# Transfer functions (float64 in, float64 out)


def srgb_encode(x: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 sRGB OETF of linear x in [0, 1]."""
    x = np.asarray(x, dtype=np.float64)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(np.maximum(x, 0.0031308), 1.0 / 2.4) - 0.055)


def srgb_decode(v: np.ndarray) -> np.ndarray:
    """Inverse of :func:`srgb_encode` (the EOTF the sampler applies to _SRGB formats)."""
    v = np.asarray(v, dtype=np.float64)
    return np.where(v <= 0.04045, v / 12.92, np.power((np.maximum(v, 0.04045) + 0.055) / 1.055, 2.4))


def _unorm(x: np.ndarray, bits: int) -> np.ndarray:
    """Round-to-nearest UNORM quantization of x (clipped to [0, 1]) to ``bits`` bits: uint32 codes."""
    top = (1 << bits) - 1
    return np.floor(np.clip(x, 0.0, 1.0) * top + 0.5).astype(np.uint32)


# ---------------------------------------------------------------------------------------------
# Per-face encoders: (n, n, 4) float64 -> (n, n, B) uint8; decoders the reverse.


def _encode_face(x: np.ndarray, spec: EncodingSpec, range_: float) -> np.ndarray:
    n0, n1 = x.shape[:2]
    name = spec.name
    if name == "r8":
        return _unorm(x[..., :1], 8).astype(np.uint8)
    rgb, alpha = x[..., :3], x[..., 3]
    if name == "rgba16f":
        return np.clip(x, -HALF_MAX, HALF_MAX).astype("<f2").view(np.uint8).reshape(n0, n1, 8)
    if name == "rgba32f":
        return x.astype("<f4").view(np.uint8).reshape(n0, n1, 16)
    if name == "rgb9e5":
        return _pack_u32(_rgb9e5_encode(rgb))
    scaled = np.clip(rgb / range_, 0.0, 1.0)
    if name == "rgb10a2":
        q = _unorm(np.power(scaled, 1.0 / GAMMA), 10)
        a = _unorm(alpha, 2)
        return _pack_u32(q[..., 0] | (q[..., 1] << 10) | (q[..., 2] << 20) | (a << 30))
    if name == "rgba8":
        q = _unorm(np.power(scaled, 1.0 / GAMMA), 8)
        return np.concatenate([q, _unorm(alpha, 8)[..., None]], axis=-1).astype(np.uint8)
    if name == "rgba8-srgb":
        q = _unorm(srgb_encode(scaled), 8)
        return np.concatenate([q, _unorm(alpha, 8)[..., None]], axis=-1).astype(np.uint8)
    if name == "rgbm":
        peak = np.maximum(scaled.max(axis=-1), 1.0 / 255.0)
        m8 = np.clip(np.ceil(peak * 255.0 - RGBM_CEIL_TOLERANCE), 1, 255)
        q = _unorm(scaled / (m8[..., None] / 255.0), 8)
        return np.concatenate([q, m8.astype(np.uint32)[..., None]], axis=-1).astype(np.uint8)
    raise AssertionError(name)


def _decode_face(data: np.ndarray, spec: EncodingSpec, range_: float) -> np.ndarray:
    n0, n1 = data.shape[:2]
    name = spec.name
    raw = np.ascontiguousarray(data)
    if name == "rgba16f":
        return raw.view("<f2").reshape(n0, n1, 4).astype(np.float64)
    if name == "rgba32f":
        return raw.view("<f4").reshape(n0, n1, 4).astype(np.float64)
    if name == "r8":
        return raw.astype(np.float64) / 255.0
    out = np.empty((n0, n1, 4), dtype=np.float64)
    if name == "rgb9e5":
        word = raw.view("<u4").reshape(n0, n1)
        exponent = (word >> 27).astype(np.int64)
        scale = np.ldexp(1.0, exponent - _RGB9E5_B - _RGB9E5_N)
        for c in range(3):
            out[..., c] = ((word >> (9 * c)) & 0x1FF) * scale
        out[..., 3] = 1.0
        return out
    if name == "rgb10a2":
        word = raw.view("<u4").reshape(n0, n1)
        for c in range(3):
            out[..., c] = range_ * np.power(((word >> (10 * c)) & 0x3FF) / 1023.0, GAMMA)
        out[..., 3] = (word >> 30) / 3.0
        return out
    v = raw.astype(np.float64) / 255.0
    if name == "rgba8":
        out[..., :3] = range_ * np.power(v[..., :3], GAMMA)
    elif name == "rgba8-srgb":
        out[..., :3] = range_ * srgb_decode(v[..., :3])
    elif name == "rgbm":
        out[..., :3] = range_ * v[..., :3] * v[..., 3:4]
    else:
        raise AssertionError(name)
    out[..., 3] = v[..., 3]
    return out


def _pack_u32(word: np.ndarray) -> np.ndarray:
    """uint32 words (n, n) -> their little-endian bytes (n, n, 4) uint8."""
    word = np.ascontiguousarray(word.astype("<u4"))
    return word.view(np.uint8).reshape(word.shape + (4,))


def _rgb9e5_encode(rgb: np.ndarray) -> np.ndarray:
    """EXT_texture_shared_exponent encode of float64 rgb (n, n, 3): packed uint32 words (n, n).

    rc = clamp(c, 0, sharedexp_max); exp_p = max(-B - 1, floor(log2(max_c))) + 1 + B;
    max_s = floor(max_c / 2**(exp_p - B - N) + 0.5); exp = exp_p + (max_s == 2**N);
    c_s = floor(rc / 2**(exp - B - N) + 0.5). floor(log2) is taken exactly from frexp.
    """
    n_bits, bias = _RGB9E5_N, _RGB9E5_B
    rc = np.clip(rgb, 0.0, RGB9E5_MAX)
    max_c = rc.max(axis=-1)
    _, e = np.frexp(max_c)  # max_c = f 2**e, f in [0.5, 1): floor(log2 max_c) = e - 1
    floor_log2 = np.where(max_c > 0.0, e.astype(np.int64) - 1, -bias - 1)
    exp_p = np.maximum(-bias - 1, floor_log2) + 1 + bias
    max_s = np.floor(max_c / np.ldexp(1.0, exp_p - bias - n_bits) + 0.5)
    exp_shared = np.where(max_s >= (1 << n_bits), exp_p + 1, exp_p)
    scale = np.ldexp(1.0, exp_shared - bias - n_bits)
    mant = np.floor(rc / scale[..., None] + 0.5).astype(np.uint32)
    return mant[..., 0] | (mant[..., 1] << 9) | (mant[..., 2] << 18) | (exp_shared.astype(np.uint32) << 27)


# ---------------------------------------------------------------------------------------------
# Public level API


def _check_range(spec: EncodingSpec, range_) -> float:
    if not spec.scaled:
        return 1.0
    if range_ is None or not (math.isfinite(range_) and range_ > 0):
        raise ValueError(f"encoding {spec.name} needs a positive finite range R, got {range_!r}")
    return float(range_)


def encode_level(rgba: np.ndarray, encoding: str, range_: float | None) -> np.ndarray:
    """Encode one level: (6, n, n, 4) (or 3) float32 linear -> (6, n, n, B) uint8 little-endian texels.

    range_ : R for the scaled encodings (rgb10a2, rgba8, rgba8-srgb, rgbm), ignored (None or any)
        for the float ones. Values above R (or above the format's largest value) are clipped.
    For "r8" pass (6, n, n, 1) values in [0, 1].
    The alpha channel is quantized as given; :func:`encode_chain` sets it for a whole chain.
    Raises ValueError for non-finite input or a wrong shape.
    """
    spec = encoding_spec(encoding)
    rgba = np.asarray(rgba)
    channels = 1 if spec.name == "r8" else None
    if (
        rgba.ndim != 4
        or rgba.shape[0] not in (1, 6)
        or rgba.shape[1] != rgba.shape[2]
        or (rgba.shape[3] not in ((1,) if channels else (3, 4)))
    ):
        raise ValueError(f"expected a cube (6, n, n, {'1' if channels else '3 or 4'}), got shape {rgba.shape}")
    if not np.all(np.isfinite(rgba)):
        raise ValueError("cannot encode NaN or infinite values")
    r = _check_range(spec, range_)
    n = rgba.shape[1]
    out = np.empty((rgba.shape[0], n, n, spec.bytes_per_texel), dtype=np.uint8)
    for f in range(rgba.shape[0]):
        x = rgba[f].astype(np.float64)
        if x.shape[-1] == 3:
            x = np.concatenate([x, np.zeros(x.shape[:2] + (1,))], axis=-1)
        out[f] = _encode_face(x, spec, r)
    return out


def decode_level(data: np.ndarray, encoding: str, range_: float | None) -> np.ndarray:
    """Decode one level: (6, n, n, B) uint8 -> (6, n, n, 4) float32 ((6, n, n, 1) for "r8").

    RGB is linear radiance (R times the unit-range value for the scaled encodings); alpha is the
    MIP level for rgba16f / rgba32f / rgba8 / rgba8-srgb / rgb10a2 (2-bit: stored / 3), 1 for
    rgb9e5 and the multiplier m8 / 255 for rgbm.
    """
    spec = encoding_spec(encoding)
    data = np.asarray(data)
    if (
        data.dtype != np.uint8
        or data.ndim != 4
        or data.shape[0] not in (1, 6)
        or data.shape[1] != data.shape[2]
        or data.shape[3] != spec.bytes_per_texel
    ):
        raise ValueError(
            f"expected (6, n, n, {spec.bytes_per_texel}) uint8 for {encoding}, got {data.shape} {data.dtype}"
        )
    r = _check_range(spec, range_)
    n = data.shape[1]
    out = np.empty((data.shape[0], n, n, 1 if spec.name == "r8" else 4), dtype=np.float32)
    for f in range(data.shape[0]):
        out[f] = _decode_face(data[f], spec, r)
    return out


def stored_values(data: np.ndarray, encoding: str) -> np.ndarray:
    """The raw stored channel values of encoded texels, as a sampler returns them before any R scale.

    (6, n, n, B) uint8 -> (6, n, n, C) float32: UNORM codes / (2**bits - 1) (sRGB channels NOT
    decoded), float channels as stored, rgb9e5 decoded (it has no unit range). C = 4, or 1 for r8.
    """
    spec = encoding_spec(encoding)
    if spec.name in ("rgba16f", "rgba32f", "rgb9e5", "r8"):
        return decode_level(data, encoding, None)
    if spec.name == "rgb10a2":
        word = np.ascontiguousarray(data).view("<u4")[..., 0]
        out = np.stack([((word >> (10 * c)) & 0x3FF) / 1023.0 for c in range(3)] + [(word >> 30) / 3.0], axis=-1)
        return out.astype(np.float32)
    return (data.astype(np.float64) / 255.0).astype(np.float32)


# ---------------------------------------------------------------------------------------------
# Range


@dataclass(frozen=True)
class RangeInfo:
    """The range R of an encoded chain and what it clips.

    range : R in multiples of the normalized radiance (1 for the float encodings).
    clipped_texel_fraction : fraction of all texels of all levels with some RGB channel above the
        encodable maximum (R, or the float format's largest value).
    clipped_energy_fraction : clipped energy / energy, solid-angle weighted, summed over levels
        (see the module docstring).
    method : "auto" (chosen by the objective), "given" (an explicit R) or "fixed" (a float
        encoding's R = 1).
    objective : J(R) of the module docstring for a scaled encoding (on the sampled texels), else None.
    """

    range: float
    clipped_texel_fraction: float
    clipped_energy_fraction: float
    method: str = "fixed"
    objective: float | None = None


def _ladder(low: float, high: float) -> list[float]:
    """Ladder values m x 10**k from the largest one <= low up to the first one >= high (0 < low <= high)."""
    first = math.floor(math.log10(low)) - 1
    last = math.floor(math.log10(high)) + 1
    values = [float(f"{m:g}e{k}") for k in range(first, last + 1) for m in RANGE_LADDER]
    start = max(i for i, v in enumerate(values) if v <= low)
    stop = min(i for i, v in enumerate(values) if v >= high)
    return values[start : stop + 1]


def _clip_stats(levels: list[np.ndarray], limit: float) -> tuple[float, float, int, int, float]:
    """(energy, clipped energy, texels, clipped texels, max) of the RGB of a chain for a clip limit.

    Channel planes one at a time (a reduction over the last axis of 3 or 4 is several times
    slower in numpy), float32 differences, float64 sums over the solid angles."""
    energy = clipped = 0.0
    texels = clipped_texels = 0
    peak = 0.0
    limit32 = np.float32(min(limit, float(np.finfo(np.float32).max)))
    for level in levels:
        n = level.shape[1]
        omega = level_solid_angles(level)
        for f in range(level.shape[0]):
            over_any = np.zeros((n, n), bool)
            for c in range(3):
                plane = level[f, :, :, c]
                energy += float(np.einsum("ji,ji->", np.maximum(plane, 0), omega))
                clipped += float(np.einsum("ji,ji->", np.maximum(plane - limit32, 0), omega))
                over_any |= plane > limit32
                peak = max(peak, float(plane.max(initial=0.0)))
            texels += n * n
            clipped_texels += int(np.count_nonzero(over_any))
    return energy, clipped, texels, clipped_texels, peak


def weighted_quantiles(values: np.ndarray, weights: np.ndarray, qs) -> list[float]:
    """The q-quantiles of ``values`` weighted by ``weights`` (1-D, same length, weights >= 0), for
    each q of ``qs``: the smallest value v such that the values <= v hold at least the fraction q
    of the total weight (one sort for all of them)."""
    order = np.argsort(values, kind="stable")
    cumulative = np.cumsum(weights[order], dtype=np.float64)
    picks = np.minimum(np.searchsorted(cumulative, np.asarray(qs, np.float64) * cumulative[-1]), len(order) - 1)
    return [float(v) for v in values[order[picks]]]


def relative_errors(reference: np.ndarray, decoded: np.ndarray, floor) -> np.ndarray:
    """r = max_c |d_c - f_c| / max(max_c f_c, floor) per texel (module docstring): reference f and
    decoded d (..., >= 3) -> (...) float64; floor a number or an array of the texels' shape."""
    f = reference[..., :3].astype(np.float64)
    d = decoded[..., :3].astype(np.float64)
    return np.abs(d - f).max(axis=-1) / np.maximum(f.max(axis=-1), floor)


def level_solid_angles(level: np.ndarray) -> np.ndarray:
    """(n, n) float64 solid angles of the texels of one face of a level (F, n, n, C): a cube face's
    (F = 6), or those of an n x n octahedral map (F = 1, a level of the octahedral chain: its gutter
    texels weigh as if the map filled the square, a close enough weighting for the range and the
    decode statistics)."""
    from .cubemap import texel_solid_angles
    from .octahedral import texel_solid_angles as octahedral_solid_angles

    n = level.shape[1]
    return octahedral_solid_angles(n) if level.shape[0] == 1 else texel_solid_angles(n)


def _floor(level: np.ndarray, omega: np.ndarray) -> float:
    """ERROR_FLOOR x the solid-angle-weighted mean of max_c f_c of a level (a positive number)."""
    brightness = np.maximum(np.maximum(level[..., 0], level[..., 1]), level[..., 2])  # (6, n, n)
    mean = float(np.einsum("fji,ji->", brightness, omega) / (level.shape[0] * omega.sum()))
    return ERROR_FLOOR * mean if mean > 0 else ERROR_FLOOR


@dataclass(frozen=True)
class LevelError:
    """The decode error of one encoded level against the float level (module docstring).

    level : m; median, p99 : the solid-angle-weighted median and 99th percentile of r.
    """

    level: int
    median: float
    p99: float


def decode_errors(
    levels: list[np.ndarray], encoded: list[np.ndarray], encoding: str, range_: float
) -> list[LevelError]:
    """:class:`LevelError` of every level: ``levels`` the float chain (M arrays (6, n, n, 3 or 4)
    float32), ``encoded`` the same levels encoded (:func:`encode_level`), over all their texels
    (levels of more than REPORT_SAMPLES texels: over every k-th, see :func:`_sample`)."""
    spec = encoding_spec(encoding)
    out = []
    for m, (level, data) in enumerate(zip(levels, encoded)):
        pick, weights, floor = _sample(level, REPORT_SAMPLES)
        reference = level.reshape(-1, level.shape[-1])[pick]
        decoded = _decode_face(data.reshape(-1, 1, data.shape[-1])[pick], spec, range_)[:, 0]
        r = relative_errors(reference, decoded, floor).astype(np.float32)
        median, p99 = weighted_quantiles(r, weights, ERROR_QUANTILES)
        out.append(LevelError(m, median, p99))
    return out


def _sample(level: np.ndarray, wanted: int) -> tuple[np.ndarray, np.ndarray, float]:
    """(flat texel indices, their solid angles, the level's floor) of the texels of a level
    (6, n, n, C) that the decode error is measured on: all of them, or every k-th when there are
    more than ``wanted``, k coprime with n so that the samples do not line up with the grid."""
    n = level.shape[1]
    omega = level_solid_angles(level)
    count = level.shape[0] * n * n
    step = max(1, -(-count // wanted))
    while math.gcd(step, n) != 1:
        step += 1
    pick = np.arange(0, count, step)
    return pick, omega.reshape(-1)[pick % (n * n)], _floor(level, omega)


class _Samples:
    """The texels of a chain on which the auto range's objective is evaluated: per level at most
    ERROR_SAMPLES texels (every k-th, :func:`_stride`), their float RGBA, solid angles and floors."""

    def __init__(self, levels: list[np.ndarray]):
        texels, weights, floors, self.bounds = [], [], [], [0]
        for level in levels:
            pick, omega, floor = _sample(level, ERROR_SAMPLES)
            rgba = np.zeros((len(pick), 4), np.float64)
            rgba[:, :3] = level.reshape(-1, level.shape[-1])[pick, :3]
            texels.append(rgba)
            weights.append(omega)
            floors.append(np.full(len(pick), floor))
            self.bounds.append(self.bounds[-1] + len(pick))
        self.rgba = np.concatenate(texels)[:, None, :]  # a (T, 1, 4) "face" for the per-face coders
        self.weights = np.concatenate(weights)
        self.floors = np.concatenate(floors)

    def level_median_brightness(self) -> float:
        """The largest weighted median over the levels of max_c f_c of the sampled texels."""
        brightness = self.rgba[:, 0, :3].max(axis=-1)
        return max(
            weighted_quantiles(brightness[a:b], self.weights[a:b], (0.5,))[0]
            for a, b in zip(self.bounds[:-1], self.bounds[1:])
        )

    def objective(self, spec: EncodingSpec, range_: float) -> float:
        """J(R): the largest over levels of the weighted 99th percentile of r on the samples."""
        decoded = _decode_face(_encode_face(self.rgba, spec, range_), spec, range_)
        r = relative_errors(self.rgba[:, 0], decoded[:, 0], self.floors).astype(np.float32)
        return max(
            weighted_quantiles(r[a:b], self.weights[a:b], (0.99,))[0] for a, b in zip(self.bounds[:-1], self.bounds[1:])
        )


def choose_range(levels: list[np.ndarray], encoding: str, range_: float | None = None) -> RangeInfo:
    """The range R for encoding the chain ``levels`` (M arrays (6, n, n, 3 or 4) float32).

    range_ : None for auto (the objective of the module docstring), or an explicit R for the
        scaled encodings (a SettingsError when it clips REFUSED_CLIP_FRACTION of the texels).
    The float encodings always use R = 1; an explicit range for them is a SettingsError.
    """
    spec = encoding_spec(encoding)
    if not levels:
        raise ValueError("empty chain")
    if not spec.scaled:
        if range_ is not None and range_ != 1.0:
            raise SettingsError(
                f"--range {range_:g} does not apply to the float encoding {spec.name}",
                fix="drop --range or use a scaled encoding (rgb10a2, rgba8, rgba8-srgb, rgbm)",
            )
        limit = {"rgba16f": HALF_MAX, "rgb9e5": RGB9E5_MAX}.get(spec.name, float(np.finfo(np.float32).max))
        energy, clipped, texels, clipped_texels, _ = _clip_stats(levels, limit)
        return RangeInfo(1.0, clipped_texels / texels, clipped / energy if energy > 0 else 0.0)
    samples = _Samples(levels)
    if range_ is not None:
        if not (math.isfinite(range_) and range_ > 0):
            raise SettingsError(f"--range must be a positive number, got {range_!r}")
        r, method = float(range_), "given"
        energy, clipped, texels, clipped_texels, _ = _clip_stats(levels, r)
        if clipped_texels >= REFUSED_CLIP_FRACTION * texels:
            raise SettingsError(
                f"--range {r:g} clips {100 * clipped_texels / texels:.0f}% of the chain's texels and "
                f"{100 * (clipped / energy if energy > 0 else 0):.0f}% of its energy: the {encoding} levels would be "
                "flat at R",
                fix="pass a larger --range, or --range auto to let cubebake choose it",
            )
    else:
        method = "auto"
        _, _, _, _, peak = _clip_stats(levels, math.inf)
        if peak <= 0.0:
            r = 1.0
        else:
            low = min(max(samples.level_median_brightness(), peak * 1e-12), peak)
            candidates = _ladder(low, peak)
            # every AUTO_COARSE_STEP-th ladder value, then every one around the best of those
            # (J falls while R clips less and rises as the steps coarsen: one valley)
            values = {
                k: samples.objective(spec, candidates[k])
                for k in sorted({*range(0, len(candidates), AUTO_COARSE_STEP), len(candidates) - 1})
            }
            coarse = min(values, key=lambda k: (values[k], -k))
            for k in range(max(0, coarse - AUTO_COARSE_STEP + 1), min(len(candidates), coarse + AUTO_COARSE_STEP)):
                if k not in values:
                    values[k] = samples.objective(spec, candidates[k])
            best = min(values.values())
            r = candidates[max(k for k, v in values.items() if v <= best * (1.0 + AUTO_OBJECTIVE_SLACK))]
        energy, clipped, texels, clipped_texels, _ = _clip_stats(levels, r)
    return RangeInfo(
        r, clipped_texels / texels, clipped / energy if energy > 0 else 0.0, method, samples.objective(spec, r)
    )


# ---------------------------------------------------------------------------------------------
# Whole chains


@dataclass(frozen=True)
class EncodedChain:
    """An encoded MIP chain, ready for the DDS / KTX2 writers.

    encoding : the encoding name.
    range_info : the RangeInfo used.
    levels : M arrays (6, n_m, n_m, B) uint8, largest first.
    miplevel : M arrays (6, n_m, n_m, 1) uint8 of the separate R8 MIP-level cube, or None.
    errors : the :class:`LevelError` of every level for the scaled encodings (None for the others).
    """

    encoding: str
    range_info: RangeInfo
    levels: list
    miplevel: list | None
    errors: list | None = None


def encode_chain(levels: list[np.ndarray], encoding: str, range_: float | None = None) -> EncodedChain:
    """Encode a MIP chain (M arrays (6, n_m, n_m, 4) float32, alpha = m / (M - 1); (1, n_m, n_m, 4)
    for the octahedral chain's square levels).

    Chooses R (:func:`choose_range`), encodes every level, and builds the R8 MIP-level cube when
    :func:`needs_miplevel_cube`; rgb10a2 then stores alpha = 1. For the scaled encodings the
    decode error of every level is measured (:func:`decode_errors`).
    """
    info = choose_range(levels, encoding, range_)
    count = len(levels)
    separate = needs_miplevel_cube(encoding, count)
    encoded = []
    for level in levels:
        if separate and encoding == "rgb10a2":
            level = np.concatenate([level[..., :3], np.ones(level.shape[:3] + (1,), np.float32)], axis=-1)
        encoded.append(encode_level(level, encoding, info.range))
    miplevel = None
    if separate:
        sizes = [lv.shape[1] for lv in levels]
        miplevel = [encode_level(lv, "r8", None) for lv in miplevel_levels(sizes, count, levels[0].shape[0])]
    errors = decode_errors(levels, encoded, encoding, info.range) if ENCODING_SPECS[encoding].scaled else None
    return EncodedChain(encoding, info, encoded, miplevel, errors)


# ---------------------------------------------------------------------------------------------
# Shader decode


def _float_literal(value: float) -> str:
    text = f"{float(value):.9g}"
    if not any(ch in text for ch in ".en"):
        text += ".0"
    return text


def decode_expressions(encoding: str, range_: float | None) -> dict[str, str]:
    """The decode of a sampled texel ``s`` to linear radiance, in math, HLSL and GLSL.

    ``s`` is the float4 / vec4 the sampler returns (UNORM already in [0, 1], _SRGB already decoded
    to linear by the hardware, rgb9e5 and float formats already decoded). hlsl and glsl are single
    expressions of type float3 / vec3; math is one line of plain notation including the alpha.
    """
    spec = encoding_spec(encoding)
    if spec.name == "r8":
        return {"math": "level = s.r * (M - 1)", "hlsl": "s.rrr", "glsl": "s.rrr"}
    r = _check_range(spec, range_)
    lit = _float_literal(r)
    g = _float_literal(GAMMA)
    alpha = {
        "level": "MIP level = s.a * (M - 1)",
        "level-2bit": "MIP level = s.a * (M - 1) when M - 1 divides 3, else from the _miplevel cube (r * (M - 1))",
        "multiplier": "MIP level from the _miplevel cube (r * (M - 1))",
        "none": "MIP level from the _miplevel cube (r * (M - 1))",
    }[spec.alpha]
    if spec.transfer == "linear":
        return {"math": f"rgb = s.rgb; {alpha}", "hlsl": "s.rgb", "glsl": "s.rgb"}
    if spec.transfer == "gamma2.2":
        return {
            "math": f"rgb = {lit} * s.rgb ^ {g}; {alpha}",
            "hlsl": f"{lit} * pow(s.rgb, float3({g}, {g}, {g}))",
            "glsl": f"{lit} * pow(s.rgb, vec3({g}))",
        }
    if spec.transfer == "srgb":
        return {
            "math": f"rgb = {lit} * s.rgb (s.rgb sRGB-decoded by the sampler); {alpha}",
            "hlsl": f"{lit} * s.rgb",
            "glsl": f"{lit} * s.rgb",
        }
    if spec.transfer == "rgbm":
        return {
            "math": f"rgb = {lit} * s.rgb * s.a; {alpha}",
            "hlsl": f"{lit} * s.rgb * s.a",
            "glsl": f"{lit} * s.rgb * s.a",
        }
    raise AssertionError(spec.transfer)
