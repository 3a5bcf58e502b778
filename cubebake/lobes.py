"""Specular lobes, their normalization, and the roughness <-> specular power <-> MIP level mapping.

The chain
---------
A prefiltered chain has M levels; level m has face size max(N >> m, 1). Each level stands for
one point of a perceptually linear roughness coordinate (Hoffman 2010, "Crafting Physically
Motivated Shading Models for Game Development", SIGGRAPH course *Physically-Based Shading Models
in Film and Game Production*):

    s_m = 1 - m / (M - 1)            (s = 1 when M = 1; s in [0, 1], 1 = sharpest)

and the Blinn-Phong specular power of level m is

    "hoffman":  alpha_p(m) = alpha_max ** s_m                      (alpha_p in [1, alpha_max])
    "gloss":    alpha_p(m) = 2 ** (gloss_scale * g_m + gloss_bias),  g_m = s_m

the second being the gloss form of ATI CubeMapGen and cmft (their ``glossScale`` /
``glossBias``). A shader that knows s (or the power) picks the level (1 - s)(M - 1), linear in s:
:func:`level_of_roughness`, :func:`roughness_of_level` and :func:`level_of_power` are the inverses.

The lobes
---------
Both lobes are lobes around the reflection (lookup) direction R, w(L) ~ max(R.L, 0) ** e:

``phong``: e = alpha_p (a Phong reflection lobe of power alpha_p).

``blinn``: the reflection lobe that matches a Blinn-Phong highlight (n.h) ** alpha_p. With the
    usual cubemap assumption n = v = R, the half vector h of L lies halfway between R and L, so
    the angle theta between R and L is twice the angle between n and h. For small angles
    (n.h) ** a = cos^a(theta / 2) ~ exp(-a theta^2 / 8), while
    (R.L) ** (a / 4) = cos^(a/4)(theta) ~ exp(-(a / 4) theta^2 / 2) = exp(-a theta^2 / 8):
    the two agree to second order in theta, hence e = alpha_p / 4.

Normalization
-------------
Every lobe is scaled so that it integrates to 1 over the sphere. With theta the angle from R,
d(omega) = sin(theta) d(theta) d(phi) and x = cos(theta):

    integral over S^2 of max(R.L, 0) ** e d(omega)
        = 2 pi * integral_0^{pi/2} cos^e(theta) sin(theta) d(theta)
        = 2 pi * integral_0^1 x^e dx = 2 pi / (e + 1),

so the normalized lobe is  w(L) = (e + 1) / (2 pi) * max(R.L, 0) ** e  (units 1/sr), and a
prefiltered texel is  out(R) = integral L(l) w(l) d(omega), the radiance a perfectly uniform
region would keep unchanged.

All powers and exponents are float64 arrays; directions are unit vectors.
"""

from __future__ import annotations

import math

import numpy as np

from .settings import LOBE_EXPONENT_SCALE, LOBES, MAPPINGS


def roughness_of_level(level, mip_count: int) -> np.ndarray:
    """Roughness coordinate s of MIP level ``level`` (float or array) in a chain of ``mip_count``.

    s = 1 - level / (M - 1), and s = 1 for M = 1. Float64, in [0, 1] for levels 0 .. M-1.
    """
    _check_mip_count(mip_count)
    level = np.asarray(level, dtype=np.float64)
    if mip_count == 1:
        return np.ones_like(level)
    return 1.0 - level / (mip_count - 1)


def level_of_roughness(s, mip_count: int) -> np.ndarray:
    """Inverse of :func:`roughness_of_level`: the (fractional) MIP level (1 - s)(M - 1), float64."""
    _check_mip_count(mip_count)
    return (1.0 - np.asarray(s, dtype=np.float64)) * (mip_count - 1)


def specular_powers(
    mip_count: int,
    mapping: str = "hoffman",
    alpha_max: float = 2048.0,
    gloss_scale: float = 10.0,
    gloss_bias: float = 1.0,
) -> np.ndarray:
    """Blinn-Phong specular power alpha_p of every level: shape (M,), float64, > 0.

    mapping "hoffman": alpha_max ** s_m (alpha_max >= 1); "gloss": 2 ** (gloss_scale s_m + gloss_bias).
    """
    _check_mip_count(mip_count)
    if mapping not in MAPPINGS:
        raise ValueError(f"unknown mapping {mapping!r}; use one of {MAPPINGS}")
    s = roughness_of_level(np.arange(mip_count), mip_count)
    if mapping == "hoffman":
        if not (math.isfinite(alpha_max) and alpha_max >= 1.0):
            raise ValueError(f"alpha_max must be finite and >= 1, got {alpha_max!r}")
        return np.power(float(alpha_max), s)
    return np.exp2(float(gloss_scale) * s + float(gloss_bias))


def level_of_power(alpha_p, mip_count: int, alpha_max: float = 2048.0) -> np.ndarray:
    """Inverse of the "hoffman" mapping: the fractional level of power alpha_p, float64.

    s = log(alpha_p) / log(alpha_max) and level = (1 - s)(M - 1); for alpha_max = 1 every power
    maps to level 0.
    """
    alpha_p = np.asarray(alpha_p, dtype=np.float64)
    if alpha_max == 1.0:
        return np.zeros_like(alpha_p)
    return level_of_roughness(np.log(alpha_p) / math.log(alpha_max), mip_count)


def lobe_exponent(alpha_p, lobe: str) -> np.ndarray:
    """Exponent e of the reflection lobe max(R.L, 0) ** e that stands for power alpha_p (float64)."""
    if lobe not in LOBES:
        raise ValueError(f"unknown lobe {lobe!r}; use one of {LOBES}")
    return LOBE_EXPONENT_SCALE[lobe] * np.asarray(alpha_p, dtype=np.float64)


def level_exponents(
    mip_count: int,
    lobe: str = "phong",
    mapping: str = "hoffman",
    alpha_max: float = 2048.0,
    gloss_scale: float = 10.0,
    gloss_bias: float = 1.0,
) -> np.ndarray:
    """The lobe exponent each level is filtered with (the sidecar's ``exponent``): (M,) float64, > 0."""
    return lobe_exponent(specular_powers(mip_count, mapping, alpha_max, gloss_scale, gloss_bias), lobe)


def settings_exponents(settings) -> np.ndarray:
    """:func:`level_exponents` for a :class:`cubebake.settings.BakeSettings`.

    With ``settings.keep_base`` level 0 is the unfiltered source (a mirror); its entry is still
    the nominal exponent of s = 1, which the caller may report as such or drop.
    """
    return level_exponents(
        settings.mip_count,
        settings.lobe,
        settings.mapping,
        settings.alpha_max,
        settings.gloss_scale,
        settings.gloss_bias,
    )


def lobe_integral(e) -> np.ndarray:
    """Integral of max(R.L, 0) ** e over the sphere, 2 pi / (e + 1) sr (derivation above); e > -1."""
    return 2.0 * np.pi / (np.asarray(e, dtype=np.float64) + 1.0)


def lobe_normalization(e) -> np.ndarray:
    """(e + 1) / (2 pi), the factor that makes the lobe integrate to 1 (1/sr)."""
    return (np.asarray(e, dtype=np.float64) + 1.0) / (2.0 * np.pi)


def lobe_weight(cos_angle, e) -> np.ndarray:
    """Normalized lobe (e + 1) / (2 pi) max(cos, 0) ** e, in 1/sr (float64, broadcasting)."""
    c = np.maximum(np.asarray(cos_angle, dtype=np.float64), 0.0)
    return lobe_normalization(e) * np.power(c, e)


def lobe_cutoff_cosine(e, fraction: float) -> np.ndarray:
    """cos of the angle where the lobe falls to ``fraction`` of its peak: fraction ** (1 / e)."""
    return np.power(float(fraction), 1.0 / np.asarray(e, dtype=np.float64))


def _check_mip_count(mip_count: int) -> None:
    if int(mip_count) != mip_count or mip_count < 1:
        raise ValueError(f"mip_count must be a whole number >= 1, got {mip_count!r}")
