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

GGX
---
``ggx`` (Trowbridge and Reitz 1975; Walter, Marschner, Li and Torrance, "Microfacet Models for
Refraction through Rough Surfaces", EGSR 2007, eq. 33) has the normal distribution

    D(c) = alpha^2 / (pi (c^2 (alpha^2 - 1) + 1)^2),   c = n . h,

with alpha = r^2 of the perceptual roughness r (Burley 2012; Karis, "Real Shading in Unreal
Engine 4", SIGGRAPH 2013). The split-sum prefilter (Karis 2013) assumes n = v = R: a light
direction L at angle theta from R has its half vector halfway, n . h = cos(theta / 2), so
(n . h)^2 = (1 + x) / 2 with x = R . L, and the importance samplers' sum of L(l) (n . l) over l
drawn from D / 4 tends to the ratio with weight w(x) = D(sqrt((1 + x) / 2)) max(x, 0):

    w(x) = x g(x),  g(x) = (alpha^2 / pi) / (alpha^2 + b (1 - x))^2,  b = (1 - alpha^2) / 2.

Level m of an M-level chain has r = m / (M - 1) ("gltf": Khronos glTF-IBL-Sampler and the
glTF Sample Viewer) or m / (M - 1) = r (2 - r) ("filament": cmgen and Filament's shaders); level
0 (r = 0) is the mirror. :func:`ggx_roughness`, :func:`level_of_ggx_roughness`.

The kernels filter cosine powers max(x, 0)^e exactly and fast, so each level is filtered as a
positive sum of them, w(x) ~ sum_k c_k x^(e_k) (:func:`ggx_cosine_powers`); both sums of the
ratio are linear in w, so out = sum_k c_k N_k / sum_k c_k A_k with N_k, A_k the sums of
component k. Such a sum exists and converges fast: with t = -ln x, x^e = exp(-e t), and w(t) is
completely monotone in t (y = 1 - e^(-t) is a Bernstein function, (c + y)^(-2) is completely
monotone in y, their composition is, and so is its product with e^(-t) = x), so by Bernstein's
theorem w(t) = integral exp(-s t) d mu(s) with mu >= 0 on s >= 1. Near the peak
w ~ 1 / (c + t)^2 (c = 2 alpha^2 / (1 - alpha^2)) = integral s exp(-c s) exp(-s t) ds, whose
trapezoidal rule in ln s is shift-invariant (the same relative error at every t) and converges
like |Gamma(2 + 2 pi i / h)| for a step h = ln 2 (Beylkin and Monzon 2005 for such sums);
towards the horizon g(1 - e^(-t)) is a power series in e^(-t), whose atoms are the integer
exponents. Hence the exponents: 1 .. 8, and 1 + 4 2^k up to 1 + 8 / c; the coefficients are the
non-negative least-squares fit of the relative error (Lawson and Hanson, "Solving Least Squares
Problems", 1974).

All powers and exponents are float64 arrays; directions are unit vectors.
"""

from __future__ import annotations

import functools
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
    if lobe not in LOBE_EXPONENT_SCALE:
        raise ValueError(f"the {lobe} lobe has no exponent: see ggx_cosine_powers")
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


def settings_ggx_levels(settings) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """The GGX levels 1 .. M-1 of a BakeSettings with lobe "ggx" (level 0 is the mirror): one
    :func:`ggx_cosine_powers` (exponents, coefficients, error) each."""
    r = ggx_roughness(settings.mip_count, settings.roughness_map)
    return [ggx_cosine_powers(float(a)) for a in ggx_alpha(r[1:])]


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


# -- GGX ---------------------------------------------------------------------------------------

GGX_FIT_RATIO = 2.0
"""Ratio of neighbouring exponents 1 + s of the GGX fit above the integers (see ggx_cosine_powers)."""

GGX_FIT_INTEGERS = 8
"""The GGX fit's exponents include 1 .. GGX_FIT_INTEGERS (the horizon's expansion in powers of x)..."""

GGX_FIT_LOWEST = 4.0
"""... and 1 + s for s = GGX_FIT_LOWEST GGX_FIT_RATIO^k, k = 0, 1, ..., the same ladder for every
alpha (the levels share their block sets), up to the first s at or above GGX_FIT_TOP / c."""

GGX_FIT_TOP = 8.0
"""c = 2 alpha^2 / (1 - alpha^2) is the peak's scale in t = -ln x (w ~ 1 / (c + t)^2 near it); the
largest exponent is at least 1 + GGX_FIT_TOP / c (4 / c had left 2e-3 at the peak)."""

GGX_FIT_SAMPLES = 800
"""Angles of each of the fit's two sample sets (near the peak, over the hemisphere)."""

GGX_FIT_ITERATIONS = 300
"""Most steps of the non-negative least squares (Lawson and Hanson); the fits need fewer than 40."""


def ggx_roughness(mip_count: int, roughness_map: str = "gltf") -> np.ndarray:
    """Perceptual roughness r of every level of a GGX chain: (M,) float64 in [0, 1].

    lod = m / (M - 1) (0 for M = 1); "gltf" (Khronos glTF-IBL-Sampler, glTF Sample Viewer):
    r = lod; "filament" (cmgen, Filament's shaders, lod = r (2 - r)): r = 1 - sqrt(1 - lod).
    """
    from .settings import ROUGHNESS_MAPS

    _check_mip_count(mip_count)
    if roughness_map not in ROUGHNESS_MAPS:
        raise ValueError(f"unknown roughness map {roughness_map!r}; use one of {ROUGHNESS_MAPS}")
    lod = 1.0 - roughness_of_level(np.arange(mip_count), mip_count)
    if roughness_map == "gltf":
        return lod
    return 1.0 - np.sqrt(np.maximum(1.0 - lod, 0.0))


def ggx_alpha(roughness) -> np.ndarray:
    """GGX alpha = r^2 of perceptual roughness r (Burley 2012; Karis 2013), float64."""
    r = np.asarray(roughness, dtype=np.float64)
    return r * r


def level_of_ggx_roughness(roughness, mip_count: int, roughness_map: str = "gltf") -> np.ndarray:
    """Inverse of :func:`ggx_roughness`: the fractional level of perceptual roughness r, float64:
    r (M - 1) ("gltf") or r (2 - r) (M - 1) ("filament"); r is clamped to [0, 1]."""
    _check_mip_count(mip_count)
    r = np.clip(np.asarray(roughness, dtype=np.float64), 0.0, 1.0)
    lod = r if roughness_map == "gltf" else r * (2.0 - r)
    return lod * (mip_count - 1)


def ggx_weight(cos_angle, alpha: float) -> np.ndarray:
    """The GGX chain's weight w(x) = D(sqrt((1 + x) / 2)) max(x, 0) at x = R . L (float64), with
    D(c) = alpha^2 / (pi (c^2 (alpha^2 - 1) + 1)^2) (1/sr; see ggx_cosine_powers)."""
    x = np.maximum(np.asarray(cos_angle, dtype=np.float64), 0.0)
    a2 = float(alpha) ** 2
    d = 0.5 * (1.0 + x) * (a2 - 1.0) + 1.0
    return a2 * x / (np.pi * d * d)


@functools.lru_cache(maxsize=256)
def _ggx_fit(alpha: float) -> tuple[tuple[float, ...], tuple[float, ...], float]:
    a2 = alpha * alpha
    c = 2.0 * a2 / (1.0 - a2) if a2 < 1.0 else math.inf
    exponents = {float(k) for k in range(1, GGX_FIT_INTEGERS + 1)}
    s = GGX_FIT_LOWEST
    while True:
        exponents.add(1.0 + s)
        if s >= GGX_FIT_TOP / c:
            break
        s *= GGX_FIT_RATIO
    e = np.array(sorted(exponents, reverse=True))
    theta = np.concatenate(
        [
            np.linspace(0.0, min(30.0 * alpha, 1.5), GGX_FIT_SAMPLES),
            np.linspace(0.0, 0.5 * math.pi * (1.0 - 1e-7), GGX_FIT_SAMPLES),
        ]
    )
    x = np.unique(np.cos(theta))
    t = -np.log(x)
    basis = np.exp(-np.outer(t, e)) / ggx_weight(x, alpha)[:, None]
    coefficients = _nnls(basis, np.ones(len(x)))
    check = np.cos(np.linspace(0.0, 0.5 * math.pi * (1.0 - 1e-9), 20001))
    fitted = np.einsum("ik,k->i", np.power(check[:, None], e), coefficients)
    error = float(np.abs(fitted / ggx_weight(check, alpha) - 1.0).max())
    keep = coefficients > 0.0
    return tuple(e[keep].tolist()), tuple(coefficients[keep].tolist()), error


def ggx_cosine_powers(alpha: float) -> tuple[np.ndarray, np.ndarray, float]:
    """The GGX weight of roughness alpha as a positive sum of cosine powers: (exponents (K,),
    coefficients (K,), largest relative error over [0, pi/2)), float64, exponents descending.

    w(x) = D(sqrt((1 + x) / 2)) x  ~  sum_k c_k x^(e_k),  0 <= x = cos(theta) <= 1,

    fitted once per alpha (cached). Why it exists and converges (see the module's GGX section):
    w as a function of t = -ln x is completely monotone, so it is a positive mixture of
    exponentials exp(-e t) = x^e, and geometrically spaced exponents sample that mixture well.
    The coefficients are the non-negative least-squares fit (Lawson and Hanson 1974) of the
    relative error at GGX_FIT_SAMPLES angles near the peak and as many over the hemisphere, to
    the exponents 1 .. GGX_FIT_INTEGERS and the ladder 1 + GGX_FIT_LOWEST GGX_FIT_RATIO^k up to
    1 + GGX_FIT_TOP / c (c the peak's scale). alpha = 1 is exactly x / pi; 0 < alpha <= 1.
    """
    if not (math.isfinite(alpha) and 0.0 < alpha <= 1.0):
        raise ValueError(f"alpha must be in (0, 1], got {alpha!r}")
    if alpha == 1.0:
        return np.array([1.0]), np.array([1.0 / math.pi]), 0.0
    e, c, error = _ggx_fit(float(alpha))
    return np.array(e), np.array(c), error


def _nnls(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """min |a x - b| subject to x >= 0 (Lawson and Hanson's active-set method, on the normal
    equations: the columns are few), float64 (n,). No BLAS (tests/test_no_blas.py): einsum sums
    and :func:`_solve`, so the coefficients, and a bake's bytes, do not depend on the CPU's BLAS."""
    gram = np.einsum("ia,ib->ab", a, a)
    target = np.einsum("ia,i->a", a, b)
    n = len(target)
    passive = np.zeros(n, dtype=bool)
    x = np.zeros(n)
    for _ in range(GGX_FIT_ITERATIONS):
        gradient = target - np.einsum("ab,b->a", gram, x)
        if passive.all() or gradient[~passive].max() <= 1e-12 * np.abs(gradient).max():
            break
        passive[np.argmax(np.where(passive, -np.inf, gradient))] = True
        while True:
            z = np.zeros(n)
            z[passive] = _solve(gram[np.ix_(passive, passive)], target[passive])
            if (z[passive] > 0.0).all():
                x = z
                break
            negative = np.flatnonzero(passive & (z <= 0.0))
            ratios = x[negative] / (x[negative] - z[negative])
            first = int(np.argmin(ratios))  # the variable that reaches 0 first
            x = x + ratios[first] * (z - x)
            # it leaves exactly: rounding can leave it a hair above 0, and the steps then shrink
            # towards it for ever (the gltf fit at alpha = 1 / 121, a 2048-face chain, did)
            x[negative[first]] = 0.0
            passive &= x > 0.0
            x[~passive] = 0.0
    return x


def _solve(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """x of m x = v for a small square m (Gaussian elimination with partial pivoting), float64."""
    m = np.array(m, dtype=np.float64)
    x = np.array(v, dtype=np.float64)
    n = len(x)
    for k in range(n):
        p = k + int(np.argmax(np.abs(m[k:, k])))
        if p != k:
            m[[k, p]] = m[[p, k]]
            x[[k, p]] = x[[p, k]]
        factors = m[k + 1 :, k] / m[k, k]
        m[k + 1 :, k:] -= factors[:, None] * m[k, k:]
        x[k + 1 :] -= factors * x[k]
    for k in range(n - 1, -1, -1):
        x[k] = (x[k] - np.sum(m[k, k + 1 :] * x[k + 1 :])) / m[k, k]
    return x
