"""A slow, obviously-correct Monte Carlo estimate of the split-sum terms, written apart from
cubebake/envbrdf.py (which integrates over the half vector by Gauss-Legendre rules).

Here l is drawn over the hemisphere with the cosine-weighted pdf (n.l) / pi (Malley's method: a
uniform point in the unit disk lifted to the hemisphere), with a fixed seed, and the microfacet
BRDF is evaluated in its textbook form f = D G F / (4 (n.l)(n.v)) (Walter et al. 2007, eq. 20)
with h = normalize(l + v). The estimator of integral f (n.l) d(omega) is then the mean of
pi f over the samples; A takes F = 1 - Fc and B takes F = Fc, Fc = (1 - v.h)^5.

Each call returns the estimates and their standard errors (the sample standard deviation over
sqrt(N)), so that a test can check that it drew enough samples for its tolerance.
"""

from __future__ import annotations

import numpy as np


def cosine_hemisphere(count: int, seed: int) -> np.ndarray:
    """``count`` directions (count, 3) with pdf (n.l) / pi about n = +z."""
    rng = np.random.default_rng(seed)
    u1, u2 = rng.random(count), rng.random(count)
    r = np.sqrt(u1)
    phi = 2.0 * np.pi * u2
    return np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(1.0 - u1, 0.0))], axis=1)


def distribution(model: str, param: float, nh: np.ndarray) -> np.ndarray:
    """D(h): normalized Blinn-Phong (alpha_p = param) or GGX (alpha = param)."""
    if model == "blinn":
        return (param + 2.0) / (2.0 * np.pi) * nh**param
    a2 = param * param
    return a2 / (np.pi * (nh * nh * (a2 - 1.0) + 1.0) ** 2)


def beckmann_g1_walter(param: float, c: np.ndarray) -> np.ndarray:
    """Walter et al. 2007 eq. 27 with a = sqrt(0.5 alpha_p + 1) / tan(theta)."""
    tan = np.sqrt(1.0 - c * c) / c
    a = np.sqrt(0.5 * param + 1.0) / tan
    return np.where(a < 1.6, (3.535 * a + 2.181 * a**2) / (1.0 + 2.276 * a + 2.577 * a**2), 1.0)


def geometry(visibility: str, param: float, nl, nv, lh) -> np.ndarray:
    """G(l, v) of each visibility term (the microfacet form divides it by 4 (n.l)(n.v))."""
    if visibility == "implicit":
        return nl * nv
    if visibility == "ksk":
        return nl * nv / (lh * lh)
    if visibility == "smith":
        return beckmann_g1_walter(param, nl) * beckmann_g1_walter(param, nv)
    if visibility == "smith-schlick":
        k = param / 2.0
        return nl / (nl * (1 - k) + k) * nv / (nv * (1 - k) + k)
    if visibility == "smith-correlated":  # G2 = 1 / (1 + Lambda(l) + Lambda(v)), Heitz 2014
        a2 = param * param

        def lam(c):
            return 0.5 * (-1.0 + np.sqrt(1.0 + a2 * (1.0 - c * c) / (c * c)))

        return 1.0 / (1.0 + lam(nl) + lam(nv))
    raise ValueError(visibility)


def mc_split_sums(nv: float, cases, count: int = 1 << 20, seed: int = 1) -> list[tuple[float, float, float, float]]:
    """(A, B, standard error of A, standard error of B) at n.v for each (model, visibility,
    distribution parameter) of ``cases``, all from the same ``count`` directions l."""
    l = cosine_hemisphere(count, seed)
    v = np.array([np.sqrt(1.0 - nv * nv), 0.0, nv])
    h = l + v
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    nl, nh, lh = l[:, 2], h[:, 2], h @ v
    keep = nl > 1e-12
    nl, nh, lh = nl[keep], nh[keep], lh[keep]
    fc = (1.0 - lh) ** 5
    root = np.sqrt(count)
    out = []
    for model, visibility, param in cases:
        f1 = distribution(model, param, nh) * geometry(visibility, param, nl, nv, lh) / (4.0 * nl * nv)
        samples_a = np.zeros(count)
        samples_b = np.zeros(count)
        samples_a[keep] = np.pi * f1 * (1.0 - fc)
        samples_b[keep] = np.pi * f1 * fc
        out.append((samples_a.mean(), samples_b.mean(), samples_a.std() / root, samples_b.std() / root))
    return out


def mc_split_sum(nv: float, param: float, model: str, visibility: str, count: int = 1 << 20, seed: int = 1):
    """(A, B, standard error of A, standard error of B) at one point (see :func:`mc_split_sums`)."""
    return mc_split_sums(nv, [(model, visibility, param)], count, seed)[0]
