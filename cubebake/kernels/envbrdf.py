"""numba kernel of :mod:`cubebake.envbrdf`: the split-sum quadrature, one point at a time.

Arrays in, arrays out; no validation (the wrapper ``cubebake.envbrdf.split_sum`` does it). The
derivation of the two pieces of the integral, the variable zeta = log(tan theta) and the node
rules is in cubebake/envbrdf.py; this is its loop. The row kernel writes each point from one
call in a fixed order, so results are bit-identical at any thread count.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._config import JIT

BLINN, GGX = 0, 1
"""Model codes."""

IMPLICIT, KSK, SMITH, SMITH_CORRELATED, SMITH_SCHLICK = 0, 1, 2, 3, 4
"""Visibility codes."""


@njit(**JIT)
def _walter_g1(a):
    """Walter et al. 2007 eq. 27: Beckmann's Smith G1 as a rational function of a, 1 from 1.6."""
    if a >= 1.6:
        return 1.0
    return (3.535 * a + 2.181 * a * a) / (1.0 + 2.276 * a + 2.577 * a * a)


@njit(**JIT)
def _integrand(mu, sin_v, nh, vh, nl, param, visibility):
    """X = 4 Vis (n.l)(v.h) / (n.h) of each visibility term (cubebake.envbrdf, equation (1))."""
    if visibility == IMPLICIT:
        return nl * vh / nh
    if visibility == KSK:
        return nl / (vh * nh)
    if visibility == SMITH:
        scale = math.sqrt(0.5 * param + 1.0)
        g_l = _walter_g1(scale * nl / math.sqrt(max(1.0 - nl * nl, 1e-300)))
        g_v = _walter_g1(scale * mu / max(sin_v, 1e-300))
        return g_l * g_v * vh / (nh * mu)
    a2 = param * param
    if visibility == SMITH_CORRELATED:
        lam = nl * math.sqrt(mu * mu * (1.0 - a2) + a2) + mu * math.sqrt(nl * nl * (1.0 - a2) + a2)
        return 2.0 * nl * vh / (nh * lam)
    k = 0.5 * param
    return nl * vh / (nh * (nl * (1.0 - k) + k) * (mu * (1.0 - k) + k))


@njit(**JIT)
def _pdf_zeta(theta, param, model):
    """The marginal pdf of theta per unit zeta = log(tan theta)."""
    c = math.cos(theta)
    s = math.sin(theta)
    if model == BLINN:
        return (param + 2.0) * math.exp((param + 2.0) * math.log(c)) * s * s
    t = s / c
    a2 = param * param
    return 2.0 * a2 * t * t / ((a2 + t * t) * (a2 + t * t))


@njit(**JIT)
def split_sum_rows(mu_all, param_all, model, visibility, xt, wt, xp, wp, low_mass, high_mass, out, row0, row1):
    """(A, B) of points row0 .. row1-1 into out[p, 0], out[p, 1] (float64).

    mu_all, param_all : (P,) n.v in (0, 1] and alpha_p (blinn) or alpha (ggx); model, visibility :
    the codes above; xt, wt / xp, wp : Gauss-Legendre nodes and weights on [-1, 1] for zeta and
    for the arcs in phi (the rings take the midpoint rule with as many nodes as xp);
    low_mass, high_mass : the cut-offs of zeta (cubebake.envbrdf.LOW_MASS, HIGH_MASS).
    """
    n_theta = xt.size
    n_phi = xp.size
    ring_cos = np.cos((np.arange(n_phi) + 0.5) * (math.pi / n_phi))
    quarter = 0.25 * math.pi
    for p in range(row0, row1):
        mu = mu_all[p]
        param = param_all[p]
        sin_v = math.sqrt(max(1.0 - mu * mu, 0.0))
        theta_v = math.acos(mu)
        theta_1 = quarter - 0.5 * theta_v
        theta_2 = quarter + 0.5 * theta_v
        if model == BLINN:  # mass below theta: 1 - cos^(a+2) theta
            low = math.sqrt(2.0 * low_mass / (param + 2.0))
            mass = -math.expm1((param + 2.0) * math.log(math.cos(low)))
            high = math.acos(math.exp(math.log(high_mass) / (param + 2.0)))
        else:  # mass below theta: t^2 / (alpha^2 + t^2)
            t = param * math.sqrt(low_mass / (1.0 - low_mass))
            low = math.atan(t)
            mass = t * t / (param * param + t * t)
            high = 0.5 * math.pi
        fc_0 = (1.0 - mu) ** 5
        x_0 = _integrand(mu, sin_v, 1.0, mu, mu, param, visibility)  # h = n
        sum_a = mass * x_0 * (1.0 - fc_0)
        sum_b = mass * x_0 * fc_0
        for piece in range(2):
            if piece == 0:  # whole rings
                start = low
                end = max(low, min(theta_1, high))
            else:  # arcs |phi| < phi_max
                start = max(low, theta_1)
                end = max(low, min(theta_2, high))
            if end <= start:
                continue
            z0 = math.log(math.tan(start))
            half = 0.5 * (math.log(math.tan(end)) - z0)
            for k in range(n_theta):
                theta = math.atan(math.exp(z0 + half * (xt[k] + 1.0)))
                weight = half * wt[k] * _pdf_zeta(theta, param, model)
                nh = math.cos(theta)
                sh = math.sin(theta)
                phi_max = math.pi
                if piece == 1:
                    c0 = 1.0
                    if sin_v > 0.0:
                        c0 = -mu * math.cos(2.0 * theta) / (sin_v * math.sin(2.0 * theta))
                    phi_max = math.acos(min(max(c0, -1.0), 1.0))
                ring_a = 0.0
                ring_b = 0.0
                for m in range(n_phi):
                    if piece == 0:  # the midpoint rule on [0, pi]: phi = (m + 0.5) pi / n_phi
                        cos_phi = ring_cos[m]
                        phi_weight = 1.0 / n_phi
                    else:
                        cos_phi = math.cos(0.5 * phi_max * (xp[m] + 1.0))
                        phi_weight = 0.5 * phi_max * wp[m] / math.pi
                    vh = sin_v * sh * cos_phi + mu * nh
                    nl = max(2.0 * vh * nh - mu, 0.0)
                    x = _integrand(mu, sin_v, nh, vh, nl, param, visibility) * phi_weight
                    fc = (1.0 - min(vh, 1.0)) ** 5
                    ring_a += x * (1.0 - fc)
                    ring_b += x * fc
                sum_a += weight * ring_a
                sum_b += weight * ring_b
        out[p, 0] = sum_a
        out[p, 1] = sum_b
