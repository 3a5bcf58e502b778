"""Texel encodings of a prefiltered MIP chain: float, scaled gamma 8/10-bit, sRGB, shared exponent, packed
11/11/10-bit float, RGBM.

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
r11g11b10f : DXGI R11G11B10_FLOAT = Vulkan B10G11R11_UFLOAT_PACK32, one little-endian uint32: R
    bits 0-10, G 11-21, B 22-31, each an unsigned float of a 5-bit exponent (bias 15) above a 6-bit
    (R, G) or 5-bit (B) mantissa, no sign. Round to nearest even of the mantissa (from the float32
    significand, one rounding); negatives -> 0; values above the largest finite 65024 (R, G) /
    64512 (B) clamped to it (counted as clipped, per channel). Unscaled (R = 1). No alpha: the
    level is in the separate cube; decoded alpha = 1.
rgbm : RGBA8 UNORM holding RGB * M in linear space: with x = min(c / R, 1) per channel,
    M = max(x_r, x_g, x_b, 1/255) rounded UP to a multiple of 1/255 (m8 = ceil(255 M - 0.001), 1..255;
    the 0.001 keeps float noise on an exact multiple from bumping M a step up), and
    rgb8 = round(255 x / (m8 / 255)). decode rgb = R * (rgb8 / 255) * (m8 / 255). The floor 1/255
    keeps black texels well defined (m8 = 1, rgb8 = 0). The error of a channel is at most half a
    step of m8 / 255**2 * R. Alpha is the multiplier; the level is in the separate cube; decoded
    alpha = m8 / 255.

bc6h : BC6H_UF16 blocks (DXGI BC6H_UF16 = 95, Vulkan BC6H_UFLOAT_BLOCK = 143): 16 bytes per 4 x 4
    texels, unsigned half-float RGB, no alpha (the level is in the separate cube). Encoded by
    :mod:`cubebake.bc6h` (the ISPC encoder, ``--bc6h-quality``); an encoded level is
    (6, ceil(n / 4), ceil(n / 4), 16) uint8 blocks (``EncodingSpec.level_shape``). Its spec lives
    in ``BLOCK_SPECS`` (settings.BLOCK_ENCODINGS), apart from the per-texel ENCODING_SPECS.

The internal ``r8`` (``MIPLEVEL_SPEC``, R8 UNORM) holds the separate MIP-level cube:
round(255 m / (M - 1)), the same size and chain as the colour cube (``<name>_miplevel.dds/.ktx2``).

Quantization is round-to-nearest (floor(x + 0.5) on non-negative values, IEEE round-to-nearest-even
for the float formats), so encode -> decode is within half a step of the (clipped) input.

The kernels
-----------
Encoding runs in serial numba row kernels (cubebake.kernels.encode, on threads by
cubebake.kernels._threads, compiled without fastmath): :func:`encode_chain` makes one pass per
level that encodes every texel and, for the scaled encodings, measures the decode error of the
sampled ones; a per-face scan gives the clip statistics (the solid-angle sums are numpy's einsum
of the same float32 planes as before). Their bytes and figures are the former float64 numpy
definitions bit for bit (that code is kept as tests/numpy_encode.py, the reference of
tests/test_encode_kernels.py): the same IEEE operations on the same float64 values, pow-based
transfers replaced by numpy-computed code thresholds (:func:`_thresholds`). Each texel depends
only on itself: the same bytes at any thread count.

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
from .settings import BLOCK_ENCODINGS, ENCODINGS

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
R11_MAX = 65024.0  # (1 + 63 / 64) * 2**15: the largest finite 11-bit unsigned float (6-bit mantissa)
R10_MAX = 64512.0  # (1 + 31 / 32) * 2**15: the largest finite 10-bit unsigned float (5-bit mantissa)

ROW_TEXELS = 16384
"""Texels a kernel call takes at least before a second thread is worth starting."""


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
    block : texels along the edge of a compression block (4 for bc6h), 1 for per-texel formats;
        bytes_per_texel is then the block's bytes over its texels.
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
    block: int = 1

    @property
    def block_bytes(self) -> int:
        """Bytes of one block (of one texel for the per-texel formats)."""
        return self.bytes_per_texel * self.block * self.block

    def level_shape(self, n: int) -> tuple[int, int, int, int]:
        """The shape of an encoded level of n-texel faces: (6, n, n, B), or (6, b, b, block
        bytes) with b = ceil(n / block) for a block format."""
        b = -(-int(n) // self.block)
        return (6, b, b, self.block_bytes)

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
    "r11g11b10f": EncodingSpec(
        "r11g11b10f",
        4,
        26,
        "DXGI_FORMAT_R11G11B10_FLOAT",
        122,
        "VK_FORMAT_B10G11R11_UFLOAT_PACK32",
        4,
        "linear",
        "none",
        False,
        "uint32 little-endian: R bits 0-10, G 11-21 (5-bit exponent, 6-bit mantissa), B 22-31 (5e, 5m)",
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

BLOCK_SPECS: dict[str, EncodingSpec] = {
    "bc6h": EncodingSpec(
        "bc6h",
        1,
        95,
        "DXGI_FORMAT_BC6H_UF16",
        143,
        "VK_FORMAT_BC6H_UFLOAT_BLOCK",
        1,
        "linear",
        "none",
        False,
        "4 x 4 texel blocks of 16 bytes: unsigned half-float RGB endpoints and weights (BC6H)",
        block=4,
    ),
}
"""The block-compressed encodings (settings.BLOCK_ENCODINGS)."""

ALL_SPECS: dict[str, EncodingSpec] = {**ENCODING_SPECS, **BLOCK_SPECS, MIPLEVEL_SPEC.name: MIPLEVEL_SPEC}

assert tuple(ENCODING_SPECS) == ENCODINGS  # the registry and the settings agree
assert tuple(BLOCK_SPECS) == BLOCK_ENCODINGS


def encoding_spec(encoding: str) -> EncodingSpec:
    """The spec of ``encoding`` (one of settings.ENCODINGS or "r8"); SettingsError otherwise."""
    spec = ALL_SPECS.get(encoding)
    if spec is None:
        raise SettingsError(
            f"unknown encoding {encoding!r}", fix=f"use one of: {', '.join(ENCODINGS + BLOCK_ENCODINGS)}"
        )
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
# The kernels' tables and calls (cubebake.kernels.encode)


def _thresholds(transfer, bits: int) -> np.ndarray:
    """The float64 thresholds of a UNORM transfer: element k - 1 is the smallest x in [0, 1] with
    floor(clip(transfer(x), 0, 1) (2**bits - 1) + 0.5) >= k, found by bisection over the float64
    bit patterns (ordered like the values for x >= 0) with numpy's own transfer, so that the
    kernels' code of x, the count of thresholds <= x, is numpy's code of x (the code is
    non-decreasing in x: tests/test_encode_kernels.py checks both sides of every threshold)."""
    top = (1 << bits) - 1
    wanted = np.arange(1, top + 1)
    lo = np.zeros(top, np.int64)  # 0.0: code 0
    hi = np.full(top, np.float64(1.0).view(np.int64))  # 1.0: code top
    while np.any(hi - lo > 1):
        mid = lo + (hi - lo) // 2
        reached = _unorm(transfer(mid.view(np.float64)), bits) >= wanted
        hi = np.where(reached, mid, hi)
        lo = np.where(reached, lo, mid)
    return hi.view(np.float64)


class _Tables:
    """The kernels' transfer tables, computed once with numpy: ``thresholds`` (3, 1023) of gamma
    2.2 at 10 bits, at 8 bits and of the sRGB OETF at 8 bits (:func:`_thresholds`; the 8-bit rows
    padded with +inf), ``guesses`` (3, GUESS_BUCKETS + 1) the code of (k / GUESS_BUCKETS)**2 in
    each (where the kernels' search starts), and the decoded unit value of every code (gamma
    10-bit, 8-bit gamma, 8-bit sRGB) as :func:`_decode_face` computes it."""

    _cache: dict = {}

    @classmethod
    def get(cls) -> dict:
        if not cls._cache:
            from .kernels.encode import GUESS_BUCKETS

            gamma = lambda x: np.power(x, 1.0 / GAMMA)  # noqa: E731
            thresholds = np.full((3, 1023), np.inf)
            thresholds[0] = _thresholds(gamma, 10)
            thresholds[1, :255] = _thresholds(gamma, 8)
            thresholds[2, :255] = _thresholds(srgb_encode, 8)
            starts = (np.arange(GUESS_BUCKETS + 1) / GUESS_BUCKETS) ** 2
            guesses = np.stack([np.searchsorted(row, starts, side="right") for row in thresholds]).astype(np.int64)
            cls._cache.update(
                thresholds=thresholds,
                guesses=guesses,
                dec10=np.power(np.arange(1024, dtype=np.uint32) / 1023.0, GAMMA),
                dec_gamma8=np.power(np.arange(256, dtype=np.uint32) / 255.0, GAMMA),
                dec_srgb8=srgb_decode(np.arange(256, dtype=np.uint32) / 255.0),
            )
        return cls._cache


def _kernel_code(name: str) -> int:
    from .kernels import encode as K

    return {
        "rgba16f": K.CODE_RGBA16F,
        "rgba32f": K.CODE_RGBA32F,
        "rgb10a2": K.CODE_RGB10A2,
        "rgba8": K.CODE_RGBA8,
        "rgba8-srgb": K.CODE_RGBA8_SRGB,
        "rgb9e5": K.CODE_RGB9E5,
        "r11g11b10f": K.CODE_R11G11B10F,
        "rgbm": K.CODE_RGBM,
        "r8": K.CODE_R8,
    }[name]


def _flat_texels(level: np.ndarray) -> np.ndarray:
    """Texels (..., C) as contiguous float32 (T, C) (no copy when they already are)."""
    return np.ascontiguousarray(level, dtype=np.float32).reshape(-1, level.shape[-1])


def _encode(level: np.ndarray, spec: EncodingSpec, range_: float, alpha_one: bool = False, measure=None):
    """Encode texels (..., width, C) float32 (a level (6, n, n, C)) with the kernels, in rows of
    ``width``: (..., width, B) uint8, and with ``measure`` = (floors, step) also the relative
    decode errors of every step-th texel (float32; floors: one for all texels or one per texel
    measured), else None."""
    from .kernels import encode as K
    from .kernels._threads import run_rows

    shape = level.shape[:-1]
    x = _flat_texels(level)
    if spec.name == "rgba32f":  # the float32 bytes themselves (alpha 0 for RGB input)
        if x.shape[1] == 4 and not alpha_one and x.dtype == np.dtype("<f4"):  # the texels' own memory
            view = x.view(np.uint8).reshape(shape + (16,))
            view.flags.writeable = False
            return view, None
        out = np.zeros((x.shape[0], 4), "<f4")
        out[:, : x.shape[1]] = x[:, :4]
        if alpha_one:
            out[:, 3] = 1.0
        return out.view(np.uint8).reshape(shape + (16,)), None
    t = _Tables.get()
    out = np.empty((x.shape[0], spec.bytes_per_texel), np.uint8)
    code = _kernel_code(spec.name)
    args = (x, x.view(np.uint32), code, float(range_), bool(alpha_one), t["thresholds"], t["guesses"])
    width = shape[-1]
    rows = x.shape[0] // width
    min_rows = max(1, ROW_TEXELS // width)
    if measure is None:
        run_rows(K.encode_rows, rows, *args, out, width, min_rows=min_rows)
        return out.reshape(shape + (-1,)), None
    floors, step = measure
    errors = np.empty(-(-x.shape[0] // step), np.float32)
    dec8 = t["dec_srgb8"] if spec.name == "rgba8-srgb" else t["dec_gamma8"]
    floors = np.ascontiguousarray(floors, np.float64).reshape(-1)
    run_rows(
        K.encode_error_rows, rows, *args, t["dec10"], dec8, floors, int(step), out, errors, width, min_rows=min_rows
    )
    return out.reshape(shape + (-1,)), errors


# ---------------------------------------------------------------------------------------------
# Decoders (numpy): (n, n, B) uint8 -> (n, n, 4) float64


def _small_float_decode(bits: np.ndarray, mantissa_bits: int) -> np.ndarray:
    """The value of unsigned 5-bit-exponent (bias 15) floats with ``mantissa_bits`` mantissa bits."""
    exponent = (bits >> mantissa_bits).astype(np.int64)
    mantissa = (bits & ((1 << mantissa_bits) - 1)).astype(np.float64)
    normal = np.ldexp(1.0 + mantissa / (1 << mantissa_bits), exponent - 15)
    return np.where(exponent == 0, np.ldexp(mantissa, -14 - mantissa_bits), normal)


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
    if name == "r11g11b10f":
        word = raw.view("<u4").reshape(n0, n1)
        out[..., 0] = _small_float_decode(word & 0x7FF, 6)
        out[..., 1] = _small_float_decode((word >> 11) & 0x7FF, 6)
        out[..., 2] = _small_float_decode(word >> 22, 5)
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
    For "r8" pass (6, n, n, 1) values in [0, 1]. For "bc6h" the result is the level's blocks,
    (6, ceil(n / 4), ceil(n / 4), 16) uint8 (:func:`cubebake.bc6h.encode_levels`, quality basic).
    The alpha channel is quantized as given; :func:`encode_chain` sets it for a whole chain.
    Other dtypes are converted to float32 first (the encodings are defined on float32 texels).
    Raises ValueError for non-finite input or a wrong shape.
    """
    spec = encoding_spec(encoding)
    if spec.block > 1:
        from .bc6h import encode_levels

        return encode_levels([np.asarray(rgba, np.float32)])[0]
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
    return _encode(rgba, spec, _check_range(spec, range_))[0]


def decode_level(data: np.ndarray, encoding: str, range_: float | None, size: int | None = None) -> np.ndarray:
    """Decode one level: (6, n, n, B) uint8 -> (6, n, n, 4) float32 ((6, n, n, 1) for "r8").

    RGB is linear radiance (R times the unit-range value for the scaled encodings); alpha is the
    MIP level for rgba16f / rgba32f / rgba8 / rgba8-srgb / rgb10a2 (2-bit: stored / 3), 1 for
    rgb9e5 and the multiplier m8 / 255 for rgbm.
    bc6h: blocks (6, b, b, 16) -> (6, size, size, 4), alpha 1; without ``size`` the padded faces
    (6, 4b, 4b, 4). ``size`` is ignored by the per-texel encodings.
    """
    spec = encoding_spec(encoding)
    if spec.block > 1:
        from .bc6h import decode_level as decode_blocks

        return decode_blocks(np.asarray(data), size)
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
    if spec.name in ("rgba16f", "rgba32f", "rgb9e5", "r11g11b10f", "r8", "bc6h"):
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


def _limits(spec: EncodingSpec, range_: float) -> np.ndarray:
    """The largest encodable value of each RGB channel (float32): R for the scaled encodings,
    else the format's largest finite value (r11g11b10f's blue has one mantissa bit less)."""
    top = {
        "rgba16f": (HALF_MAX,) * 3,
        "rgb9e5": (RGB9E5_MAX,) * 3,
        "r11g11b10f": (R11_MAX, R11_MAX, R10_MAX),
        "bc6h": (HALF_MAX,) * 3,
    }.get(spec.name, (range_ if spec.scaled else math.inf,) * 3)
    return np.array([min(v, float(np.finfo(np.float32).max)) for v in top], np.float32)


@dataclass
class _ChainStats:
    """What one scan of a chain found for a clip limit per channel (:func:`_scan`): energy and
    clipped energy (solid-angle weighted, float64), texels, clipped texels, the largest RGB
    value (>= 0), and per level the floor of the decode error (None unless asked for)."""

    energy: float
    clipped: float
    texels: int
    clipped_texels: int
    peak: float
    floors: list | None


def _solid_angles(levels: list[np.ndarray]) -> list[np.ndarray]:
    """The texel solid angles of every level's faces (:func:`level_solid_angles`, once per chain)."""
    return [level_solid_angles(level) for level in levels]


def _scan(
    levels: list[np.ndarray], limits: np.ndarray, omegas: list, energy: bool = True, floors: bool = False
) -> _ChainStats:
    """The clip statistics of a chain for per-channel limits (float32), one kernel pass per face
    (cubebake.kernels.encode.scan_face_rows), with the solid-angle sums taken by numpy's einsum
    over the same float32 planes as before the kernels (max(f_c, 0), and max(f_c - limit, 0) for
    the channels that clip at all: an all-zero plane sums to exactly 0), in the same order, so
    the figures are bit for bit the former ones. ``energy``: compute the energy (else 0);
    ``floors``: the floor of every level's decode error (:func:`_floor`); ``omegas``: the levels'
    texel solid angles (:func:`_solid_angles`)."""
    from .kernels import encode as K
    from .kernels._threads import run_rows

    total = clipped = 0.0
    texels = clipped_texels = 0
    peak = 0.0
    level_floors = [] if floors else None
    limits = np.ascontiguousarray(limits, np.float32)
    for level, omega in zip(levels, omegas):
        n = level.shape[1]
        x = _flat_texels(level)
        positive = np.empty((3, n, n), np.float32)
        over = np.empty((3, n, n), np.float32)
        brightness = np.empty((level.shape[0], n, n), np.float32)
        counts = np.empty((n, 4), np.int64)
        peaks = np.empty(n, np.float32)
        for f in range(level.shape[0]):
            run_rows(
                K.scan_face_rows,
                n,
                x,
                n,
                f,
                limits,
                True,
                positive,
                over,
                brightness[f],
                counts,
                peaks,
                min_rows=max(1, ROW_TEXELS // n),
            )
            for c in range(3):
                if energy:
                    total += float(np.einsum("ji,ji->", positive[c], omega))
                if counts[:, 1 + c].any():
                    clipped += float(np.einsum("ji,ji->", over[c], omega))
            texels += n * n
            clipped_texels += int(counts[:, 0].sum())
            peak = max(peak, float(peaks.max()))
        if floors:
            level_floors.append(_floor_of(brightness, omega))
    return _ChainStats(total, clipped, texels, clipped_texels, peak, level_floors)


def _clip_stats(levels: list[np.ndarray], limit: float) -> tuple[float, float, int, int, float]:
    """(energy, clipped energy, texels, clipped texels, max) of the RGB of a chain for one clip
    limit of every channel (see :func:`_scan`)."""
    stats = _scan(levels, np.full(3, min(limit, float(np.finfo(np.float32).max)), np.float32), _solid_angles(levels))
    return stats.energy, stats.clipped, stats.texels, stats.clipped_texels, stats.peak


def weighted_quantiles(values: np.ndarray, weights: np.ndarray, qs) -> list[float]:
    """The q-quantiles of ``values`` weighted by ``weights`` (1-D, same length, weights >= 0), for
    each q of ``qs``: the smallest value v such that the values <= v hold at least the fraction q
    of the total weight (one sort for all of them).

    The order is the stable sort's (ties by index, which fixes the float64 cumulative sums); for
    non-negative float32 values it is found as the sort of the unique 64-bit keys (value bits,
    index), the same permutation several times faster."""
    values = np.asarray(values)
    if values.dtype == np.float32 and len(values) < 2**32 and not np.signbit(values).any():
        keys = values.view(np.uint32).astype(np.uint64)  # in place from here on: two arrays at most
        keys <<= np.uint64(32)
        keys |= np.arange(len(values), dtype=np.uint64)
        keys.sort()
        keys &= np.uint64(0xFFFFFFFF)
        order = keys.view(np.int64)
    else:
        order = np.argsort(values, kind="stable")
    cumulative = np.asarray(weights, np.float64)[order]
    np.cumsum(cumulative, out=cumulative)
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


def _floor_of(brightness: np.ndarray, omega: np.ndarray) -> float:
    """ERROR_FLOOR x the solid-angle-weighted mean of the brightness max_c f_c (6, n, n) float32
    of a level (a positive number)."""
    mean = float(np.einsum("fji,ji->", brightness, omega) / (brightness.shape[0] * omega.sum()))
    return ERROR_FLOOR * mean if mean > 0 else ERROR_FLOOR


def _floor(level: np.ndarray, omega: np.ndarray) -> float:
    """ERROR_FLOOR x the solid-angle-weighted mean of max_c f_c of a level (a positive number)."""
    return _floor_of(np.maximum(np.maximum(level[..., 0], level[..., 1]), level[..., 2]), omega)


@dataclass(frozen=True)
class LevelError:
    """The decode error of one encoded level against the float level (module docstring).

    level : m; median, p99 : the solid-angle-weighted median and 99th percentile of r.
    rms, max : bc6h only (None for the others): the weighted root mean square and the largest r
        over every texel.
    """

    level: int
    median: float
    p99: float
    rms: float | None = None
    max: float | None = None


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


def block_errors(levels: list[np.ndarray], encoded: list[np.ndarray]) -> list[LevelError]:
    """:class:`LevelError` of every level of a bc6h chain, with rms and max: ``levels`` the float
    chain, ``encoded`` its blocks (bc6h.encode_levels) decoded (bc6h.decode_level) and compared
    over every texel (weighted median, p99, rms; the largest r)."""
    from .bc6h import decode_level
    from .cubemap import texel_solid_angles

    out = []
    for m, (level, blocks) in enumerate(zip(levels, encoded)):
        n = level.shape[1]
        omega = texel_solid_angles(n)
        r = relative_errors(level, decode_level(blocks, n), _floor(level, omega)).reshape(-1)
        weights = np.broadcast_to(omega, (6, n, n)).reshape(-1)
        median, p99 = weighted_quantiles(r.astype(np.float32), weights, ERROR_QUANTILES)
        rms = math.sqrt(float(np.einsum("i,i->", weights, r * r) / weights.sum()))
        out.append(LevelError(m, median, p99, rms, float(r.max())))
    return out


def _step(n: int, wanted: int, faces: int = 6) -> int:
    """Every how many texels a level of ``faces`` faces of size n is sampled to measure at most
    ``wanted`` of its F n n texels: 1, or the first k >= F n n / wanted coprime with n (samples
    that do not line up with the grid)."""
    step = max(1, -(-faces * n * n // wanted))
    while math.gcd(step, n) != 1:
        step += 1
    return step


def _sample(
    level: np.ndarray, wanted: int, floor: float | None = None, omega: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, float]:
    """(flat texel indices, their solid angles, the level's floor) of the texels of a level
    (6, n, n, C) that the decode error is measured on: every :func:`_step`-th one. ``floor``,
    ``omega``: the level's floor and texel solid angles when known (else computed)."""
    n, faces = level.shape[1], level.shape[0]
    omega = level_solid_angles(level) if omega is None else omega
    pick = np.arange(0, faces * n * n, _step(n, wanted, faces))
    return pick, omega.reshape(-1)[pick % (n * n)], _floor(level, omega) if floor is None else floor


class _Samples:
    """The texels of a chain on which the auto range's objective is evaluated: per level at most
    ERROR_SAMPLES texels (every k-th, :func:`_step`), their float RGB (alpha 0), solid angles and
    floors (``floors``, ``omegas``: the levels' floors from :func:`_scan` and solid angles, when
    known)."""

    def __init__(self, levels: list[np.ndarray], floors: list | None = None, omegas: list | None = None):
        omegas = _solid_angles(levels) if omegas is None else omegas
        floors = [_floor(level, omega) for level, omega in zip(levels, omegas)] if floors is None else floors
        texels, weights, per_texel, self.bounds = [], [], [], [0]
        for level, floor, omega in zip(levels, floors, omegas):
            pick, omega, floor = _sample(level, ERROR_SAMPLES, floor, omega)
            rgba = np.zeros((len(pick), 4), np.float32)
            rgba[:, :3] = level.reshape(-1, level.shape[-1])[pick, :3]
            texels.append(rgba)
            weights.append(omega)
            per_texel.append(np.full(len(pick), floor))
            self.bounds.append(self.bounds[-1] + len(pick))
        self.rgba = np.concatenate(texels)[:, None, :]  # (T, 1, 4): rows of one texel
        self.weights = np.concatenate(weights)
        self.floors = np.concatenate(per_texel)

    def level_median_brightness(self) -> float:
        """The largest weighted median over the levels of max_c f_c of the sampled texels."""
        brightness = self.rgba[:, 0, :3].max(axis=-1)
        return max(
            weighted_quantiles(brightness[a:b], self.weights[a:b], (0.5,))[0]
            for a, b in zip(self.bounds[:-1], self.bounds[1:])
        )

    def objective(self, spec: EncodingSpec, range_: float) -> float:
        """J(R): the largest over levels of the weighted 99th percentile of r on the samples."""
        _, r = _encode(self.rgba, spec, range_, measure=(self.floors, 1))
        return max(
            weighted_quantiles(r[a:b], self.weights[a:b], (0.99,))[0] for a, b in zip(self.bounds[:-1], self.bounds[1:])
        )


def _choose_range(
    levels: list[np.ndarray], encoding: str, range_: float | None, omegas: list
) -> tuple[RangeInfo, list | None]:
    """:func:`choose_range`, and the levels' decode-error floors for the scaled encodings."""
    spec = encoding_spec(encoding)
    if not spec.scaled:
        if range_ is not None and range_ != 1.0:
            raise SettingsError(
                f"--range {range_:g} does not apply to the float encoding {spec.name}",
                fix="drop --range or use a scaled encoding (rgb10a2, rgba8, rgba8-srgb, rgbm)",
            )
        stats = _scan(levels, _limits(spec, 1.0), omegas)
        energy, clipped = stats.energy, stats.clipped
        return RangeInfo(1.0, stats.clipped_texels / stats.texels, clipped / energy if energy > 0 else 0.0), None
    objective = None  # J(R), when the auto search has computed it
    if range_ is not None:
        if not (math.isfinite(range_) and range_ > 0):
            raise SettingsError(f"--range must be a positive number, got {range_!r}")
        r, method = float(range_), "given"
        stats = _scan(levels, _limits(spec, r), omegas, floors=True)
        floors, energy = stats.floors, stats.energy
        samples = _Samples(levels, floors, omegas)
        if stats.clipped_texels >= REFUSED_CLIP_FRACTION * stats.texels:
            raise SettingsError(
                f"--range {r:g} clips {100 * stats.clipped_texels / stats.texels:.0f}% of the chain's texels and "
                f"{100 * (stats.clipped / energy if energy > 0 else 0):.0f}% of its energy: the {encoding} levels "
                "would be flat at R",
                fix="pass a larger --range, or --range auto to let cubebake choose it",
            )
    else:
        method = "auto"
        first = _scan(levels, _limits(spec, math.inf), omegas, floors=True)
        floors, energy, peak = first.floors, first.energy, first.peak
        samples = _Samples(levels, floors, omegas)
        if peak <= 0.0:
            r = 1.0
        else:
            low = min(max(samples.level_median_brightness(), peak * 1e-12), peak)
            candidates = _ladder(low, peak)
            # every AUTO_COARSE_STEP-th ladder value, then every one around the best of those
            # (J falls while R clips less and rises as the steps coarsen: one valley)
            values = _objectives(
                samples, spec, candidates, sorted({*range(0, len(candidates), AUTO_COARSE_STEP), len(candidates) - 1})
            )
            coarse = min(values, key=lambda k: (values[k], -k))
            around = range(max(0, coarse - AUTO_COARSE_STEP + 1), min(len(candidates), coarse + AUTO_COARSE_STEP))
            values.update(_objectives(samples, spec, candidates, [k for k in around if k not in values]))
            best = min(values.values())
            chosen = max(k for k, v in values.items() if v <= best * (1.0 + AUTO_OBJECTIVE_SLACK))
            r, objective = candidates[chosen], values[chosen]
        stats = _scan(levels, _limits(spec, r), omegas, energy=False)  # the energy does not depend on R
    info = RangeInfo(
        r,
        stats.clipped_texels / stats.texels,
        stats.clipped / energy if energy > 0 else 0.0,
        method,
        samples.objective(spec, r) if objective is None else objective,
    )
    return info, floors


def _objectives(samples: _Samples, spec: EncodingSpec, candidates: list[float], keys: list[int]) -> dict:
    """{k: J(candidates[k])} for the ladder indices ``keys``: the candidates on up to the bake's
    threads at once, each candidate's encode in its thread alone (numba's thread count 1 there,
    so no more threads run than the bake's --threads); every value is computed by one call, so
    they are the same at any thread count. The threads are joined before it returns."""
    import threading

    from .kernels._threads import thread_count

    threads = min(thread_count(), len(keys))
    if threads <= 1:
        return {k: samples.objective(spec, candidates[k]) for k in keys}
    values, errors, taken = {}, [], iter(list(keys))
    lock = threading.Lock()

    def share():
        import numba

        numba.set_num_threads(1)  # this thread's own setting (C3 of docs/dependencies.md)
        try:
            while True:
                with lock:
                    k = next(taken, None)
                if k is None:
                    return
                values[k] = samples.objective(spec, candidates[k])
        except BaseException as err:  # re-raised in the calling thread
            errors.append(err)

    helpers = [threading.Thread(target=share, name="cubebake-range", daemon=True) for _ in range(threads)]
    for helper in helpers:
        helper.start()
    for helper in helpers:
        helper.join()
    if errors:
        raise errors[0]
    return {k: values[k] for k in keys}


def choose_range(levels: list[np.ndarray], encoding: str, range_: float | None = None) -> RangeInfo:
    """The range R for encoding the chain ``levels`` (M arrays (6, n, n, 3 or 4) float32).

    range_ : None for auto (the objective of the module docstring), or an explicit R for the
        scaled encodings (a SettingsError when it clips REFUSED_CLIP_FRACTION of the texels).
    The float encodings always use R = 1; an explicit range for them is a SettingsError.
    """
    if not levels:
        raise ValueError("empty chain")
    return _choose_range(levels, encoding, range_, _solid_angles(levels))[0]


# ---------------------------------------------------------------------------------------------
# Whole chains


@dataclass(frozen=True)
class EncodedChain:
    """An encoded MIP chain, ready for the DDS / KTX2 writers.

    encoding : the encoding name.
    range_info : the RangeInfo used.
    levels : M arrays (6, n_m, n_m, B) uint8, largest first (for rgba32f read-only views of the
        float32 chain itself when it is contiguous RGBA: its bytes are the encoding).
    miplevel : M arrays (6, n_m, n_m, 1) uint8 of the separate R8 MIP-level cube, or None.
    errors : the :class:`LevelError` of every level for the scaled encodings and bc6h (None for
        the others).
    encoder : bc6h only: the encoder's record (bc6h.encoder_info), else None.
    """

    encoding: str
    range_info: RangeInfo
    levels: list
    miplevel: list | None
    errors: list | None = None
    encoder: dict | None = None


def encode_chain(
    levels: list[np.ndarray], encoding: str, range_: float | None = None, bc6h_quality: str = "basic"
) -> EncodedChain:
    """Encode a MIP chain (M arrays (6, n_m, n_m, 4) float32, alpha = m / (M - 1); (1, n_m, n_m, 4)
    for the octahedral chain's square levels).

    Chooses R (:func:`choose_range`), then one kernel pass per level encodes it and, for the
    scaled encodings, measures the decode error of its sampled texels (the figures of
    :func:`decode_errors`, computed while encoding). Builds the R8 MIP-level cube when
    :func:`needs_miplevel_cube`; rgb10a2 then stores alpha = 1. bc6h (with ``bc6h_quality``) is
    :func:`_encode_block_chain`.
    """
    if encoding in BLOCK_SPECS:
        return _encode_block_chain(levels, encoding, range_, bc6h_quality)
    spec = encoding_spec(encoding)
    if not levels:
        raise ValueError("empty chain")
    omegas = _solid_angles(levels)
    info, floors = _choose_range(levels, encoding, range_, omegas)
    count = len(levels)
    separate = needs_miplevel_cube(encoding, count)
    alpha_one = separate and encoding == "rgb10a2"
    encoded, errors = [], [] if spec.scaled else None
    for m, level in enumerate(levels):
        if not spec.scaled:
            encoded.append(_encode(level, spec, info.range, alpha_one)[0])
            continue
        n, faces = level.shape[1], level.shape[0]
        step = _step(n, REPORT_SAMPLES, faces)
        data, r = _encode(level, spec, info.range, alpha_one, measure=(floors[m : m + 1], step))
        if step == 1:
            weights = np.tile(omegas[m].reshape(-1), faces)
        else:
            weights = omegas[m].reshape(-1)[np.arange(0, faces * n * n, step) % (n * n)]
        median, p99 = weighted_quantiles(r, weights, ERROR_QUANTILES)
        encoded.append(data)
        errors.append(LevelError(m, median, p99))
    miplevel = None
    if separate:
        sizes = [lv.shape[1] for lv in levels]
        miplevel = [encode_level(lv, "r8", None) for lv in miplevel_levels(sizes, count, levels[0].shape[0])]
    return EncodedChain(encoding, info, encoded, miplevel, errors)


def _encode_block_chain(levels: list[np.ndarray], encoding: str, range_: float | None, quality: str) -> EncodedChain:
    """bc6h: every level encoded by :mod:`cubebake.bc6h`, its error measured over all texels
    (median, p99, rms, max), the MIP level in the R8 cube (BC6H has no alpha)."""
    from . import bc6h

    info = choose_range(levels, encoding, range_)
    encoded = bc6h.encode_levels(levels, quality)
    errors = block_errors(levels, encoded)
    count = len(levels)
    miplevel = None
    if needs_miplevel_cube(encoding, count):
        miplevel = [encode_level(lv, "r8", None) for lv in miplevel_levels([lv.shape[1] for lv in levels], count)]
    return EncodedChain(encoding, info, encoded, miplevel, errors, bc6h.encoder_info(quality))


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
