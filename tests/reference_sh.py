"""Slow, obviously-correct float64 references for cubebake.sh (numpy only, no numba).

Every fast kernel in cubebake/kernels/sh.py is tested against one of these.
"""

from __future__ import annotations

import math

import numpy as np

from cubebake import cubemap

SQRT = math.sqrt
PI = math.pi


def basis_cartesian(directions) -> np.ndarray:
    """Real SH l <= 4 from the textbook Cartesian table (unit x, y, z): (..., 25) float64.

    Written out term by term from the closed forms (e.g. the "table of spherical harmonics",
    real forms, with Y_11 = +sqrt(3 / 4 pi) x); independent of the recurrence in the kernel.
    """
    d = np.asarray(directions, dtype=np.float64)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    one = np.ones_like(x)
    terms = [
        0.5 * SQRT(1 / PI) * one,
        SQRT(3 / (4 * PI)) * y,
        SQRT(3 / (4 * PI)) * z,
        SQRT(3 / (4 * PI)) * x,
        0.5 * SQRT(15 / PI) * x * y,
        0.5 * SQRT(15 / PI) * y * z,
        0.25 * SQRT(5 / PI) * (3 * z * z - 1),
        0.5 * SQRT(15 / PI) * x * z,
        0.25 * SQRT(15 / PI) * (x * x - y * y),
        0.25 * SQRT(35 / (2 * PI)) * y * (3 * x * x - y * y),
        0.5 * SQRT(105 / PI) * x * y * z,
        0.25 * SQRT(21 / (2 * PI)) * y * (4 * z * z - x * x - y * y),
        0.25 * SQRT(7 / PI) * z * (2 * z * z - 3 * x * x - 3 * y * y),
        0.25 * SQRT(21 / (2 * PI)) * x * (4 * z * z - x * x - y * y),
        0.25 * SQRT(105 / PI) * z * (x * x - y * y),
        0.25 * SQRT(35 / (2 * PI)) * x * (x * x - 3 * y * y),
        0.75 * SQRT(35 / PI) * x * y * (x * x - y * y),
        0.75 * SQRT(35 / (2 * PI)) * y * z * (3 * x * x - y * y),
        0.75 * SQRT(5 / PI) * x * y * (7 * z * z - 1),
        0.75 * SQRT(5 / (2 * PI)) * y * z * (7 * z * z - 3),
        3 / 16 * SQRT(1 / PI) * (35 * z**4 - 30 * z * z + 3),
        0.75 * SQRT(5 / (2 * PI)) * x * z * (7 * z * z - 3),
        3 / 8 * SQRT(5 / PI) * (x * x - y * y) * (7 * z * z - 1),
        0.75 * SQRT(35 / (2 * PI)) * x * z * (x * x - 3 * y * y),
        3 / 16 * SQRT(35 / PI) * (x * x * (x * x - 3 * y * y) - y * y * (3 * x * x - y * y)),
    ]
    return np.stack(terms, axis=-1)


def project_reference(faces, order: int) -> np.ndarray:
    """L_lm = sum_j L_j Y_lm(d_j) Omega_j with the Cartesian table: (n_coeffs, C) float64."""
    faces = np.asarray(faces, dtype=np.float64)
    n = faces.shape[1]
    basis = basis_cartesian(cubemap.texel_directions(n))[..., : (order + 1) ** 2]
    omega = cubemap.texel_solid_angles(n)
    return np.einsum("fjik,fjic,ji->kc", basis, faces, omega)


def lambert_factor_quadrature(l: int) -> float:
    """A_l = 2 pi integral_0^1 t P_l(t) dt by 64-point Gauss-Legendre (exact for l <= 125)."""
    t, w = np.polynomial.legendre.leggauss(64)
    t = 0.5 * (t + 1.0)
    w = 0.5 * w
    p = np.polynomial.legendre.Legendre.basis(l)(t)
    return float(2 * PI * np.sum(w * t * p))


def gauss_cube_quadrature(points: int) -> tuple[np.ndarray, np.ndarray]:
    """Directions (6 p^2, 3) and weights (6 p^2,) of a product Gauss-Legendre rule on the cube.

    On a face, d omega = ds dt / (1 + s^2 + t^2)^(3/2); the weights sum to 4 pi and integrate
    smooth functions on the sphere to near machine precision.
    """
    s, w = np.polynomial.legendre.leggauss(points)
    ss, tt = np.meshgrid(s, s, indexing="xy")
    ww = np.outer(w, w) / (1.0 + ss * ss + tt * tt) ** 1.5
    dirs = np.concatenate([cubemap.face_uv_to_direction(f, ss, tt).reshape(-1, 3) for f in range(6)])
    weights = np.tile(ww.reshape(-1), 6)
    return dirs, weights


def subdivided_cube(n: int, k: int):
    """Each texel of an n-cube split into k x k sub-texels: (directions (6, n, n, k*k, 3),
    solid angles (n, n, k*k)), exact sub-solid angles, sub-centres as directions."""
    m = n * k
    dirs = cubemap.texel_directions(m).reshape(6, n, k, n, k, 3).transpose(0, 1, 3, 2, 4, 5).reshape(6, n, n, k * k, 3)
    omega = cubemap.texel_solid_angles(m).reshape(n, k, n, k).transpose(0, 2, 1, 3).reshape(n, n, k * k)
    return dirs, omega


def irradiance_by_subdivision(faces, normals, k: int = 24) -> np.ndarray:
    """E(n) = integral L max(n . w, 0) dw for a piecewise-constant cube, by midpoint sums over
    k x k sub-texels of every texel: (K, C) float64. Converges to the exact value as k grows
    (error of order (texel size / k)^2 away from the horizon)."""
    faces = np.asarray(faces, dtype=np.float64)
    n = faces.shape[1]
    dirs, omega = subdivided_cube(n, k)
    normals = np.asarray(normals, dtype=np.float64)
    out = np.zeros((normals.shape[0], faces.shape[3]))
    for f in range(6):
        cos = np.einsum("jisk,qk->qjis", dirs[f], normals)
        weight = np.maximum(cos, 0.0) * omega[None]
        out += np.einsum("qjis,jic->qc", weight, faces[f])
    return out


def texel_cone_radius(n: int) -> np.ndarray:
    """rho_j: the angle from each texel's centre to its farthest corner, (n, n) float64 rad."""
    edges = np.linspace(-1.0, 1.0, n + 1)
    corners = np.stack(np.broadcast_arrays(edges[None, :], edges[:, None], 1.0), axis=-1)
    corners /= np.linalg.norm(corners, axis=-1, keepdims=True)
    c = cubemap.texel_centers(n)
    centre = np.stack(np.broadcast_arrays(c[None, :], c[:, None], 1.0), axis=-1)
    centre /= np.linalg.norm(centre, axis=-1, keepdims=True)
    quad = (corners[:-1, :-1], corners[:-1, 1:], corners[1:, 1:], corners[1:, :-1])
    cos = np.min([np.einsum("...k,...k->...", centre, q) for q in quad], axis=0)
    return np.arccos(np.clip(cos, -1.0, 1.0))


def horizon_band_bound(energy, normals) -> np.ndarray:
    """sum over texels j straddling the horizon of n of E_j sin(2 rho_j): (K, C) float64.

    energy : (6, n, n, C) float64, L_j Omega_j. A texel straddles when |n . d_j| <= sin(rho_j);
    the irradiance error of the moment sum of cubebake.sh.irradiance_cube is at most this.
    """
    energy = np.asarray(energy, dtype=np.float64)
    n = energy.shape[1]
    rho = texel_cone_radius(n)
    dirs = cubemap.texel_directions(n)
    cos = np.einsum("fjik,qk->qfji", dirs, np.asarray(normals, dtype=np.float64))
    straddle = np.abs(cos) <= np.sin(rho)[None, None] * (1 + 1e-12)
    return np.einsum("qfji,fjic,ji->qc", straddle.astype(np.float64), energy, np.sin(2 * rho))


def box_reduce_energy(faces, factor: int) -> np.ndarray:
    """sum of L Omega over factor x factor blocks: (6, n / factor, n / factor, C) float64."""
    faces = np.asarray(faces, dtype=np.float64)
    n = faces.shape[1]
    e = faces * cubemap.texel_solid_angles(n)[None, :, :, None]
    r = n // factor
    return e.reshape(6, r, factor, r, factor, -1).sum(axis=(2, 4))


def rotation(axis: str, degrees: float) -> np.ndarray:
    """Right-handed rotation matrix about x, y or z: (3, 3) float64."""
    a = math.radians(degrees)
    c, s = math.cos(a), math.sin(a)
    if degrees % 90 == 0:  # exact zeros and ones for quarter turns
        c, s = round(c), round(s)
    i = "xyz".index(axis)
    j, k = (i + 1) % 3, (i + 2) % 3
    r = np.eye(3)
    r[j, j], r[j, k], r[k, j], r[k, k] = c, -s, s, c
    return r


def band2_matrix(coeffs) -> np.ndarray:
    """The symmetric traceless Q (3, 3) with sum_m L_2m Y_2m(d) = d^T Q d on the unit sphere."""
    l2m2, l2m1, l20, l21, l22 = coeffs[4:9]
    h = 0.5 * SQRT(15 / (4 * PI))
    a = SQRT(5 / (16 * PI))
    b = SQRT(15 / (16 * PI))
    return np.array(
        [
            [-a * l20 + b * l22, h * l2m2, h * l21],
            [h * l2m2, -a * l20 - b * l22, h * l2m1],
            [h * l21, h * l2m1, 2 * a * l20],
        ]
    )
