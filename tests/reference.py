"""The truth every number of a bake is measured against: float64 brute-force sums over the input
file's own texels, written apart from cubebake.texels and its kernels (numpy, and one plain numba
double loop for the lobe sums).

Each input texel j is a point at its centre direction d_j (after --rotate-y / --mirror-x) with its
exact solid angle Omega_j and radiance L_j:

    level of lobe exponent e:  out(R) = sum_j L_j Omega_j w(R . d_j) / sum_j Omega_j w(R . d_j),
                               w(x) = max(x, 0)^e
    irradiance:                E(n)   = sum_j L_j Omega_j max(n . d_j, 0)
    GGX of roughness alpha:    the same ratio with w(x) = D(sqrt((1 + x) / 2)) max(x, 0), see ggx_reference

Directions and solid angles, from the conventions (docs/conventions.md):

* lat-long H x W: lat_j = pi/2 - pi (j + 1/2) / H, lon_i = pi - 2 pi (i + 1/2) / W,
  d = (sin lon cos lat, sin lat, cos lon cos lat); Omega = (2 pi / W)(sin lat_top - sin lat_bottom);
* cube faces N x N in the D3D / OpenGL face table; Omega of the texel rectangle [s0, s1] x [t0, t1]
  at unit distance = F(s1, t1) - F(s0, t1) - F(s1, t0) + F(s0, t0), F(x, y) = atan(x y / sqrt(1 + x^2 + y^2));
* angular probe: a = 2 (i + 1/2) / W - 1, b = 1 - 2 (j + 1/2) / H, r = |(a, b)|,
  d = (sin(pi r) a / r, sin(pi r) b / r, cos(pi r)); Omega = integral over the texel's part of
  the unit disc of pi sin(pi r) / r da db (a 24 x 24 midpoint rule here, 200 x 200 where the rim
  crosses the texel).
* octahedral N x N: a = 2 (i + 1/2) / N - 1 (+X), b = 2 (j + 1/2) / N - 1 (+Y), the point
  (a, b, 1 - |a| - |b|) on the octahedron, folded out for |a| + |b| > 1 (x = sgn a (1 - |b|),
  y = sgn b (1 - |a|)), normalized; Omega = the sum over a 16 x 16 subdivision of the texel
  (4 x 4 above 32 texels) of the two spherical triangles of each sub-square's corner directions
  (L'Huilier's theorem), each square cut along the diagonal parallel to its quadrant's fold line
  |a| + |b| = 1, so that no triangle crosses a fold (the grid lines meet the folds at sub-square
  corners: the subdivision is even). Straight lines of one fold's triangle map to great circles
  (a plane through the origin cuts the octahedron's face in a line), so each triangle is exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

# (c, u, v) of each face: direction(s, t) = c + s u + t v (the D3D / OpenGL table, written out again)
FACES = np.array(
    [
        [[1, 0, 0], [0, 0, -1], [0, -1, 0]],
        [[-1, 0, 0], [0, 0, 1], [0, -1, 0]],
        [[0, 1, 0], [1, 0, 0], [0, 0, 1]],
        [[0, -1, 0], [1, 0, 0], [0, 0, -1]],
        [[0, 0, 1], [1, 0, 0], [0, -1, 0]],
        [[0, 0, -1], [-1, 0, 0], [0, -1, 0]],
    ],
    dtype=np.float64,
)


@dataclass(frozen=True)
class Texels:
    """directions (K, 3) unit float64, solid_angles (K,) float64 sr, radiance (K, 3) float64."""

    directions: np.ndarray
    solid_angles: np.ndarray
    radiance: np.ndarray

    def brightest(self) -> np.ndarray:
        """The unit direction of the texel of largest luminance."""
        luma = self.radiance @ np.array([0.2126, 0.7152, 0.0722])
        return self.directions[int(np.argmax(luma))]


def orientation(rotate_y: float = 0.0, mirror_x: bool = False) -> np.ndarray:
    """The matrix taking input directions to output directions: x -> -x after a right-handed turn
    of rotate_y degrees about +Y (+Z towards +X)."""
    a = np.radians(rotate_y)
    turn = np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])
    return np.diag([-1.0 if mirror_x else 1.0, 1.0, 1.0]) @ turn


def cube_directions(n: int) -> np.ndarray:
    """(6, n, n, 3) unit texel-centre directions of an n-face cube."""
    c = (np.arange(n) + 0.5) * 2.0 / n - 1.0
    d = (
        FACES[:, None, None, 0]
        + c[None, None, :, None] * FACES[:, None, None, 1]
        + c[None, :, None, None] * FACES[:, None, None, 2]
    )
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def _cube_solid_angles(n: int) -> np.ndarray:
    e = np.linspace(-1.0, 1.0, n + 1)

    def f(x, y):
        return np.arctan(x * y / np.sqrt(1.0 + x * x + y * y))

    s0, s1 = e[None, :-1], e[None, 1:]
    t0, t1 = e[:-1, None], e[1:, None]
    return f(s1, t1) - f(s0, t1) - f(s1, t0) + f(s0, t0)


def _probe(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    a = 2.0 * (np.arange(w) + 0.5) / w - 1.0
    b = 1.0 - 2.0 * (np.arange(h) + 0.5) / h
    aa, bb = np.meshgrid(a, b)
    r = np.hypot(aa, bb)
    theta = np.pi * np.minimum(r, 1.0)
    k = np.where(r > 0, np.sin(theta) / np.where(r > 0, r, 1.0), np.pi)
    d = np.stack([k * aa, k * bb, np.cos(theta)], axis=-1)

    def density_sum(rows, cols, m):  # midpoint sums of the density over the texels (rows, cols), m x m each
        sub = (np.arange(m) + 0.5) / m
        total = np.zeros(len(rows))
        inside = np.zeros(len(rows))
        for p in sub:
            for q in sub:
                x = -1.0 + (cols + q) * 2.0 / w
                y = 1.0 - (rows + p) * 2.0 / h
                rr = np.hypot(x, y)
                dens = np.where(
                    rr > 0, np.pi * np.sin(np.pi * np.minimum(rr, 1.0)) / np.where(rr > 0, rr, 1.0), np.pi**2
                )
                total += np.where(rr <= 1.0, dens, 0.0)
                inside += rr <= 1.0
        return total * (2.0 / w) * (2.0 / h) / (m * m), inside / (m * m)

    jj, ii = (g.reshape(-1) for g in np.meshgrid(np.arange(h), np.arange(w), indexing="ij"))
    omega, covered = density_sum(jj, ii, 24)
    rim = np.flatnonzero((covered > 0) & (covered < 1))  # texels the rim crosses: a finer rule
    omega[rim] = density_sum(jj[rim], ii[rim], 200)[0]
    return d, omega.reshape(h, w)


def _octahedral_point(a, b):
    """(x, y, z) arrays: the octahedron point of octahedral coordinates (a, b), folded for |a| + |b| > 1."""
    z = 1.0 - np.abs(a) - np.abs(b)
    fold = z < 0
    sa = np.where(a < 0, -1.0, 1.0)
    sb = np.where(b < 0, -1.0, 1.0)
    x = np.where(fold, sa * (1.0 - np.abs(b)), a)
    y = np.where(fold, sb * (1.0 - np.abs(a)), b)
    return np.stack([x, y, z], axis=-1)


def _unit(p):
    return p / np.linalg.norm(p, axis=-1, keepdims=True)


def _lhuilier(p, q, r):
    """Solid angle of spherical triangles with unit vertices p, q, r (..., 3), by L'Huilier's theorem."""

    def arc(u, v):
        return np.arctan2(np.linalg.norm(np.cross(u, v), axis=-1), np.einsum("...k,...k->...", u, v))

    a, b, c = arc(q, r), arc(r, p), arc(p, q)
    s = 0.5 * (a + b + c)
    t = np.tan(0.5 * s) * np.tan(0.5 * (s - a)) * np.tan(0.5 * (s - b)) * np.tan(0.5 * (s - c))
    return 4.0 * np.arctan(np.sqrt(np.maximum(t, 0.0)))


def octahedral_texels(n: int, sub: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(directions (n, n, 3), solid angles (n, n)) of an n x n octahedral map (see the module docstring)."""
    sub = (16 if n <= 32 else 4) if sub is None else sub
    c = (np.arange(n) + 0.5) * 2.0 / n - 1.0
    d = _unit(_octahedral_point(c[None, :], c[:, None]))
    g = n * sub
    e = np.arange(g + 1) * 2.0 / g - 1.0
    corners = _unit(_octahedral_point(e[None, :], e[:, None]))  # [b, a]
    p00, p01 = corners[:-1, :-1], corners[:-1, 1:]  # (b0, a0), (b0, a1)
    p10, p11 = corners[1:, :-1], corners[1:, 1:]
    mid = 0.5 * (e[:-1] + e[1:])
    same_sign = (mid[None, :] >= 0) == (mid[:, None] >= 0)  # quadrants (+, +) and (-, -): fold a + b = +-1
    # (+, +): the fold runs from (1, 0) to (0, 1), parallel to the diagonal (a0, b1) - (a1, b0)
    split_anti = _lhuilier(p00, p01, p10) + _lhuilier(p11, p10, p01)
    split_main = _lhuilier(p00, p01, p11) + _lhuilier(p00, p11, p10)
    fine = np.where(same_sign, split_anti, split_main)
    omega = fine.reshape(n, sub, n, sub).sum(axis=(1, 3))
    return d, omega


def input_texels(source, rotate_y: float = 0.0, mirror_x: bool = False) -> Texels:
    """The texels of ``source``: an EnvMap (kind latlong, cube, probe or octahedral) or a cube array (6, N, N, 3)."""
    kind = getattr(source, "kind", "cube")
    pixels = np.asarray(getattr(source, "pixels", source), dtype=np.float64)
    if kind == "latlong":
        h, w = pixels.shape[:2]
        edges = np.pi / 2.0 - np.arange(h + 1) * np.pi / h
        lat = 0.5 * (edges[:-1] + edges[1:])
        lon = np.pi - (np.arange(w) + 0.5) * 2.0 * np.pi / w
        la, lo = np.meshgrid(lat, lon, indexing="ij")
        d = np.stack([np.sin(lo) * np.cos(la), np.sin(la), np.cos(lo) * np.cos(la)], axis=-1)
        omega = np.repeat((2.0 * np.pi / w) * (np.sin(edges[:-1]) - np.sin(edges[1:])), w)
    elif kind == "cube":
        n = pixels.shape[1]
        d = cube_directions(n)
        omega = np.broadcast_to(_cube_solid_angles(n), (6, n, n)).reshape(-1)
    elif kind == "octahedral":
        d, omega = octahedral_texels(pixels.shape[0])
        omega = omega.reshape(-1)
    else:
        h, w = pixels.shape[:2]
        d, omega = _probe(h, w)
        omega = omega.reshape(-1)
    d = d.reshape(-1, 3) @ orientation(rotate_y, mirror_x).T
    keep = omega > 0
    return Texels(
        np.ascontiguousarray(d[keep]),
        np.ascontiguousarray(omega[keep]),
        np.ascontiguousarray(pixels.reshape(-1, 3)[keep]),
    )


def _texels(source) -> Texels:
    return source if isinstance(source, Texels) else input_texels(source)


def prefilter_reference(source, exponent: float, directions: np.ndarray) -> np.ndarray:
    """out(R) at unit directions (Q, 3): (Q, 3) float64. source: Texels, EnvMap or cube array.

    A plain float64 double loop (numba, no fastmath): for every direction and every texel,
    w = Omega (R . d)^e where R . d > 0, both sums accumulated in texel order. Texels where the
    lobe is below 1e-20 of its peak are skipped (their share of either sum is below 1e-20 of the
    peak's weight times 4 pi / Omega_min, far below float64 rounding); to find them fast the
    texels are sorted by latitude (asin d_y), and only those within the cutoff angle of R's
    latitude are visited (the angle between two directions is at least their latitudes' difference).
    """
    tx = _texels(source)
    directions = np.ascontiguousarray(directions, dtype=np.float64).reshape(-1, 3)
    lat, order = _by_latitude(tx)
    out = np.empty((len(directions), 3))
    cut = 1e-20 ** (1.0 / exponent)
    _lobe_sums(
        directions,
        lat,
        tx.directions[order],
        tx.solid_angles[order],
        tx.radiance[order],
        float(exponent),
        cut,
        float(np.arccos(max(cut, 0.0))),
        out,
    )
    return out


_SORTED = {}


def _by_latitude(tx: Texels):
    """(latitudes (K,) increasing, the order that sorts the texels so), cached per Texels."""
    key = id(tx)
    if key not in _SORTED or _SORTED[key][0] is not tx:
        lat = np.arcsin(np.clip(tx.directions[:, 1], -1.0, 1.0))
        order = np.argsort(lat, kind="stable")
        _SORTED.clear()
        _SORTED[key] = (tx, np.ascontiguousarray(lat[order]), order)
    return _SORTED[key][1], _SORTED[key][2]


@njit(cache=True, parallel=True)
def _lobe_sums(directions, latitudes, texel_directions, solid_angles, radiance, exponent, cut, angle, out):
    for q in prange(directions.shape[0]):
        rx, ry, rz = directions[q, 0], directions[q, 1], directions[q, 2]
        lat = np.arcsin(min(max(ry, -1.0), 1.0))
        first = np.searchsorted(latitudes, lat - angle - 1e-9)
        end = np.searchsorted(latitudes, lat + angle + 1e-9, side="right")
        n0 = n1 = n2 = a = 0.0
        for j in range(first, end):
            c = rx * texel_directions[j, 0] + ry * texel_directions[j, 1] + rz * texel_directions[j, 2]
            if c > cut:
                w = solid_angles[j] * c**exponent
                n0 += w * radiance[j, 0]
                n1 += w * radiance[j, 1]
                n2 += w * radiance[j, 2]
                a += w
        out[q, 0] = n0 / a
        out[q, 1] = n1 / a
        out[q, 2] = n2 / a


def ggx_reference(source, alpha: float, directions: np.ndarray) -> np.ndarray:
    """The GGX (Trowbridge-Reitz) chain's out(R) at unit directions (Q, 3): (Q, 3) float64.

    The split-sum assumption n = v = R (Karis 2013): the light direction l = d_j has half vector h
    halfway between R and d_j, so with cos(theta) = R . d_j, n . h = cos(theta / 2) and
    (n . h)^2 = (1 + cos(theta)) / 2. The weight is the N.L-weighted GGX distribution,

        w_j = Omega_j D(n . h) cos(theta)  where cos(theta) > 0, else 0,
        D(c) = alpha^2 / (pi (c^2 (alpha^2 - 1) + 1)^2),

    and out(R) = sum_j L_j w_j / sum_j w_j (the limit of the importance samplers' sum of
    L(l) (n.l) / sum of (n.l), l drawn from D / 4). No cutoff: GGX tails fall off as a power, so
    every texel of the hemisphere about R is summed, in texel order, float64, no fastmath.
    alpha > 0 (alpha = 0 is the mirror).
    """
    if not alpha > 0.0:
        raise ValueError(f"alpha must be > 0, got {alpha!r}")
    tx = _texels(source)
    directions = np.ascontiguousarray(directions, dtype=np.float64).reshape(-1, 3)
    out = np.empty((len(directions), 3))
    _ggx_sums(directions, tx.directions, tx.solid_angles, tx.radiance, float(alpha), out)
    return out


@njit(cache=True, parallel=True)
def _ggx_sums(directions, texel_directions, solid_angles, radiance, alpha, out):
    a2 = alpha * alpha
    for q in prange(directions.shape[0]):
        rx, ry, rz = directions[q, 0], directions[q, 1], directions[q, 2]
        n0 = n1 = n2 = a = 0.0
        for j in range(texel_directions.shape[0]):
            c = rx * texel_directions[j, 0] + ry * texel_directions[j, 1] + rz * texel_directions[j, 2]
            if c > 0.0:
                nh2 = 0.5 * (1.0 + c)
                d = nh2 * (a2 - 1.0) + 1.0
                w = solid_angles[j] * c * a2 / (np.pi * d * d)
                n0 += w * radiance[j, 0]
                n1 += w * radiance[j, 1]
                n2 += w * radiance[j, 2]
                a += w
        out[q, 0] = n0 / a
        out[q, 1] = n1 / a
        out[q, 2] = n2 / a


def ggx_reference_texels(source, alpha: float, size: int, texels: np.ndarray) -> np.ndarray:
    """GGX reference values (K, 3) at output texels (K, 3) int rows (face, j, i) of a size-``size`` level."""
    return ggx_reference(source, alpha, cube_texel_directions(size, texels))


def cube_texel_directions(size: int, texels: np.ndarray) -> np.ndarray:
    """Unit centre directions (K, 3) of output texels (K, 3) int rows (face, j, i) of a size-face cube."""
    texels = np.asarray(texels).reshape(-1, 3)
    return cube_directions(size)[texels[:, 0], texels[:, 1], texels[:, 2]]


def reference_texels(source, exponent: float, size: int, texels: np.ndarray) -> np.ndarray:
    """Reference values (K, 3) at output texels (K, 3) int rows (face, j, i) of a size-``size`` level."""
    return prefilter_reference(source, exponent, cube_texel_directions(size, texels))


def irradiance_reference(source, normals: np.ndarray) -> np.ndarray:
    """E(n) = sum_j L_j Omega_j max(n . d_j, 0) at unit normals (Q, 3): (Q, 3) float64."""
    tx = _texels(source)
    normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    energy = tx.radiance * tx.solid_angles[:, None]
    chunk = max(1, (1 << 22) // len(tx.solid_angles))
    return np.concatenate(
        [np.maximum(normals[s : s + chunk] @ tx.directions.T, 0.0) @ energy for s in range(0, len(normals), chunk)]
    )


def interpolate_reference(coarse: np.ndarray, size: int, factor: int, apron: int, weights: np.ndarray) -> np.ndarray:
    """kernels.prefilter.interpolate_level in float64 numpy: (6, size, size, C) float64.

    coarse (6, m, m, C) holds the level at texels factor (q - apron), q = 0 .. m - 1, of each axis;
    texel factor k + r (0 < r < factor) is sum_a weights[r - 1, a] coarse[k + 1 + a] along the
    row, then the same along the column; texels factor k are the coarse samples k + apron.
    """
    c = coarse.astype(np.float64)

    def along(values, axis):
        picked = []
        for x in range(size):
            k, r = divmod(x, factor)
            if r == 0:
                picked.append(np.take(values, apron + k, axis=axis))
            else:
                rows = np.take(values, np.arange(k + 1, k + 1 + weights.shape[1]), axis=axis)
                picked.append(np.tensordot(rows, weights[r - 1], axes=([axis], [0])))
        return np.stack(picked, axis=axis)

    return along(along(c, 2), 1)
