"""The one coordinate convention of cubebake: cube faces, lat-long and angular-probe mappings.

Every other module gets directions, texel centres and solid angles from here; nothing else
knows the face table. See ``docs/conventions.md`` for the same facts in prose.

Cube faces
----------
Faces are stored in the order +X, -X, +Y, -Y, +Z, -Z (``FACE_NAMES`` px nx py ny pz nz), each an
N x N array indexed ``[row j, column i]``. Texel centres sit at

    s = 2 (i + 0.5) / N - 1,    t = 2 (j + 0.5) / N - 1

and the (unnormalized) direction of face coordinate (s, t) is the D3D / OpenGL / Vulkan face table
that DDS and KTX2 cube maps mean:

    +X ( 1, -t, -s)    -X (-1, -t,  s)
    +Y ( s,  1,  t)    -Y ( s, -1, -t)
    +Z ( s, -t,  1)    -Z (-s, -t, -1)

Written as ``direction = c + s u + t v`` with the face's major axis ``c`` and in-face axes ``u``
(columns, increasing i) and ``v`` (rows, increasing j): ``FACE_AXES[f] = (c, u, v)``.

Lat-long
--------
OpenEXR's ImfEnvmap LatLong mapping with texel centres at u = (i + 0.5) / W, v = (j + 0.5) / H:

    lon = pi (1 - 2 u),  lat = pi (1/2 - v),
    d = (sin lon cos lat, sin lat, cos lon cos lat)

top row +Y, centre column +Z, u = 1/4 looks along +X.

Angular light probe (Debevec)
-----------------------------
A 1:1 image whose centre looks along +Z, image right along +X and image up along +Y, with the
angle from +Z proportional to the distance from the centre (r = 1 is -Z):
with a = 2 (i + 0.5) / W - 1, b = 1 - 2 (j + 0.5) / H, r = sqrt(a^2 + b^2) <= 1,

    d = (sin(pi r) a / r, sin(pi r) b / r, cos(pi r)).

This is the mapping of P. Debevec's light-probe gallery ("angular map"): u = Dx r', v = Dy r',
r' = acos(Dz) / (pi sqrt(Dx^2 + Dy^2)).

Units: directions are unit vectors (float64 unless stated), solid angles are steradians.
"""

from __future__ import annotations

import functools

import numpy as np

FACE_NAMES = ("px", "nx", "py", "ny", "pz", "nz")

# FACE_AXES[f] = (c, u, v): direction(s, t) = c + s * u + t * v, for the table in the docstring.
FACE_AXES = np.array(
    [
        [[1, 0, 0], [0, 0, -1], [0, -1, 0]],  # +X ( 1, -t, -s)
        [[-1, 0, 0], [0, 0, 1], [0, -1, 0]],  # -X (-1, -t,  s)
        [[0, 1, 0], [1, 0, 0], [0, 0, 1]],  # +Y ( s,  1,  t)
        [[0, -1, 0], [1, 0, 0], [0, 0, -1]],  # -Y ( s, -1, -t)
        [[0, 0, 1], [1, 0, 0], [0, -1, 0]],  # +Z ( s, -t,  1)
        [[0, 0, -1], [-1, 0, 0], [0, -1, 0]],  # -Z (-s, -t, -1)
    ],
    dtype=np.float64,
)


def texel_centers(n: int) -> np.ndarray:
    """Face coordinates of the texel centres of an n-texel row: shape (n,), float64 in (-1, 1)."""
    return (2.0 * (np.arange(n, dtype=np.float64) + 0.5)) / n - 1.0


def face_uv_to_direction(face, s, t) -> np.ndarray:
    """Unit direction of face coordinate (s, t) on ``face``; arrays broadcast, result (..., 3) float64."""
    face = np.asarray(face)
    s = np.asarray(s, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    axes = FACE_AXES[face]  # (..., 3, 3)
    d = axes[..., 0, :] + s[..., None] * axes[..., 1, :] + t[..., None] * axes[..., 2, :]
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def direction_to_face_uv(directions) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`face_uv_to_direction`.

    directions : array (..., 3), any non-zero length.
    Returns (face int64, s float64, t float64), each of shape (...). Ties between major axes go to
    the lower face index (+X before +Y before +Z), so every direction has exactly one face.
    """
    d = np.asarray(directions, dtype=np.float64)
    a = np.abs(d)
    axis = np.argmax(a, axis=-1)  # 0, 1, 2; first maximum wins on ties
    comp = np.take_along_axis(d, axis[..., None], axis=-1)[..., 0]
    face = 2 * axis + (comp < 0)
    axes = FACE_AXES[face]
    major = np.einsum("...k,...k->...", d, axes[..., 0, :])
    p = d / major[..., None]
    s = np.einsum("...k,...k->...", p, axes[..., 1, :])
    t = np.einsum("...k,...k->...", p, axes[..., 2, :])
    return face, s, t


def texel_directions(n: int) -> np.ndarray:
    """Unit directions of the texel centres of an n x n cube: shape (6, n, n, 3), float64."""
    c = texel_centers(n)
    s = c[None, None, :]
    t = c[None, :, None]
    face = np.arange(6)[:, None, None]
    return face_uv_to_direction(face, s, t)


def corner_area(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Solid angle subtended by the face rectangle [0, x] x [0, y] at unit distance (signed).

    For the plane z = 1 the solid angle of the rectangle from the origin to (x, y) is
    atan2(x y, sqrt(x^2 + y^2 + 1)) (Girard's theorem on the spherical quad; e.g. Driscoll,
    "Cubemap texel solid angle", 2012). A texel's solid angle is the inclusion-exclusion of its
    four corners.
    """
    return np.arctan2(x * y, np.sqrt(x * x + y * y + 1.0))


def rectangle_solid_angle(s0, t0, s1, t1) -> np.ndarray:
    """Exact solid angle (sr) of the face rectangle [s0, s1] x [t0, t1] (any face; float64)."""
    s0, t0, s1, t1 = (np.asarray(v, dtype=np.float64) for v in (s0, t0, s1, t1))
    return corner_area(s1, t1) - corner_area(s0, t1) - corner_area(s1, t0) + corner_area(s0, t0)


def texel_solid_angles(n: int) -> np.ndarray:
    """Exact solid angle of every texel of an n x n face: shape (n, n) [row j, column i], float64, sr.

    The same array holds for all six faces; the 6 n^2 values sum to 4 pi. The array is read-only
    and shared: a bake asks for the same n in many steps, so tables up to SOLID_ANGLE_CACHE_LIMIT
    are computed once per process (copy it before writing to it).
    """
    n = int(n)
    return _texel_solid_angles_cached(n) if n <= SOLID_ANGLE_CACHE_LIMIT else _texel_solid_angles(n)


SOLID_ANGLE_CACHE_LIMIT = 2048
"""Face sizes up to this have their :func:`texel_solid_angles` table cached (at most 32 MiB each)."""


@functools.lru_cache(maxsize=8)
def _texel_solid_angles_cached(n: int) -> np.ndarray:
    return _texel_solid_angles(n)


def _texel_solid_angles(n: int) -> np.ndarray:
    edges = np.linspace(-1.0, 1.0, n + 1, dtype=np.float64)
    s0 = edges[None, :-1]
    s1 = edges[None, 1:]
    t0 = edges[:-1, None]
    t1 = edges[1:, None]
    omega = rectangle_solid_angle(s0, t0, s1, t1)
    omega.setflags(write=False)
    return omega


def face_coordinate_to_index(s, n: int) -> np.ndarray:
    """Texel index (int64, clipped to [0, n-1]) whose footprint holds face coordinate s."""
    i = np.floor((np.asarray(s, dtype=np.float64) + 1.0) * (0.5 * n)).astype(np.int64)
    return np.clip(i, 0, n - 1)


# ---------------------------------------------------------------------------------------------
# Lat-long (OpenEXR ImfEnvmap LatLong)


def latlong_to_direction(u, v) -> np.ndarray:
    """Direction of lat-long image coordinate (u, v) in [0, 1]^2 (u right, v down): (..., 3) float64."""
    u, v = np.broadcast_arrays(np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64))
    lon = np.pi * (1.0 - 2.0 * u)
    lat = np.pi * (0.5 - v)
    cl = np.cos(lat)
    return np.stack([np.sin(lon) * cl, np.sin(lat), np.cos(lon) * cl], axis=-1)


def direction_to_latlong(directions) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`latlong_to_direction`: (u, v) in [0, 1], float64, shape (...)."""
    d = np.asarray(directions, dtype=np.float64)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    lon = np.arctan2(d[..., 0], d[..., 2])
    lat = np.arcsin(np.clip(d[..., 1], -1.0, 1.0))
    u = 0.5 * (1.0 - lon / np.pi)
    v = 0.5 - lat / np.pi
    return u, v


def latlong_directions(height: int, width: int) -> np.ndarray:
    """Unit directions of the texel centres of a height x width lat-long image: (H, W, 3) float64."""
    u = (np.arange(width, dtype=np.float64) + 0.5) / width
    v = (np.arange(height, dtype=np.float64) + 0.5) / height
    return latlong_to_direction(u[None, :], v[:, None])


def latlong_solid_angles(height: int, width: int) -> np.ndarray:
    """Exact solid angle of each texel of row j: shape (H,), float64, sr (same for every column).

    Row j spans lat from pi (1/2 - j/H) down to pi (1/2 - (j+1)/H) and 2 pi / W of longitude:
    Omega_j = (2 pi / W) (cos(pi j / H) - cos(pi (j + 1) / H)). The H W values sum to 4 pi.
    """
    j = np.arange(height + 1, dtype=np.float64)
    c = np.cos(np.pi * j / height)
    return (2.0 * np.pi / width) * (c[:-1] - c[1:])


# ---------------------------------------------------------------------------------------------
# Angular light probe (Debevec)


def probe_to_direction(a, b) -> np.ndarray:
    """Direction of probe coordinate (a right, b up) in the unit disc: (..., 3) float64.

    Points outside the disc (r > 1) are not part of the map; their result is undefined.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    r = np.sqrt(a * a + b * b)
    theta = np.pi * np.minimum(r, 1.0)
    # sin(pi r) / r -> pi as r -> 0
    k = np.where(r > 1e-12, np.sin(theta) / np.where(r > 1e-12, r, 1.0), np.pi)
    return np.stack([k * a, k * b, np.cos(theta)], axis=-1)


def direction_to_probe(directions) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`probe_to_direction`: (a, b) in the unit disc, float64, shape (...)."""
    d = np.asarray(directions, dtype=np.float64)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    rho = np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2)
    theta = np.arccos(np.clip(d[..., 2], -1.0, 1.0))
    k = np.where(rho > 1e-12, theta / (np.pi * np.where(rho > 1e-12, rho, 1.0)), 1.0 / np.pi)
    return k * d[..., 0], k * d[..., 1]


def probe_solid_angle_density(a, b) -> np.ndarray:
    """Solid angle per unit area of probe coordinates: d(omega) / (da db) = pi sin(pi r) / r.

    From d(omega) = sin(theta) d(theta) d(phi) with theta = pi r and da db = r dr d(phi).
    """
    r = np.sqrt(np.asarray(a, dtype=np.float64) ** 2 + np.asarray(b, dtype=np.float64) ** 2)
    inside = r <= 1.0
    r_safe = np.where(r > 1e-12, r, 1.0)
    dens = np.where(r > 1e-12, np.pi * np.sin(np.pi * np.minimum(r, 1.0)) / r_safe, np.pi * np.pi)
    return np.where(inside, dens, 0.0)


def probe_texel_solid_angles(height: int, width: int) -> np.ndarray:
    """Exact solid angle of every texel of a height x width angular probe: (H, W) float64, sr.

    Omega_ij = integral over the part of the texel's square inside the unit disc of
    :func:`probe_solid_angle_density` (pi sin(pi r) / r, smooth on the closed disc and 0 on its
    rim r = 1), by 6 x 6-point Gauss-Legendre per texel entirely inside the disc and an m x m
    midpoint rule (m = 32 .. 256, more for small probes), counting only points inside, for texels
    the rim crosses (the integrand vanishes linearly at the rim, so the rule errs by O(1 / m^2)
    of a rim texel's own small solid angle). Texels entirely outside the disc get 0. The H W
    values sum to 4 pi within 3e-7 relative (2e-7 at 8 x 8 texels, 1e-9 at 1024). Read-only, cached.
    """
    return _probe_texel_solid_angles(int(height), int(width))


@functools.lru_cache(maxsize=4)
def _probe_texel_solid_angles(height: int, width: int) -> np.ndarray:
    ha, hb = 2.0 / width, 2.0 / height  # texel size in probe coordinates
    a0 = -1.0 + ha * np.arange(width, dtype=np.float64)  # left edges (a right)
    b0 = 1.0 - hb * np.arange(height, dtype=np.float64)  # top edges (b up)
    # nearest and farthest point of each texel from the centre: inside, outside or crossed by the rim
    near_a = np.where((a0 < 0.0) & (a0 + ha > 0.0), 0.0, np.minimum(np.abs(a0), np.abs(a0 + ha)))
    near_b = np.where((b0 > 0.0) & (b0 - hb < 0.0), 0.0, np.minimum(np.abs(b0), np.abs(b0 - hb)))
    far_a = np.maximum(np.abs(a0), np.abs(a0 + ha))
    far_b = np.maximum(np.abs(b0), np.abs(b0 - hb))
    near = np.sqrt(near_b[:, None] ** 2 + near_a[None, :] ** 2)
    far = np.sqrt(far_b[:, None] ** 2 + far_a[None, :] ** 2)
    omega = np.zeros((height, width))
    x, w = np.polynomial.legendre.leggauss(6)
    x = 0.5 * (x + 1.0)
    w = 0.5 * w
    for p, wp in zip(x, w):  # rows of Gauss points, all texels at once
        b = b0[:, None] - p * hb
        for q, wq in zip(x, w):
            a = a0[None, :] + q * ha
            omega += (wp * wq) * probe_solid_angle_density(a, b)
    omega *= ha * hb
    omega[near >= 1.0] = 0.0
    rim = np.argwhere((near < 1.0) & (far > 1.0))
    m = min(256, max(32, 4096 // width))  # rim texels are a larger share of small probes
    u = (np.arange(m) + 0.5) / m
    for j, i in rim:
        a = a0[i] + u[None, :] * ha
        b = b0[j] - u[:, None] * hb
        omega[j, i] = probe_solid_angle_density(a, b).sum() * (ha * hb / (m * m))
    omega.setflags(write=False)
    return omega


# ---------------------------------------------------------------------------------------------
# Colour


LUMINANCE_WEIGHTS = np.array([0.2126, 0.7152, 0.0722], dtype=np.float64)
"""Rec. 709 / sRGB luminance weights for linear RGB (Y = 0.2126 R + 0.7152 G + 0.0722 B)."""


def luminance(rgb: np.ndarray) -> np.ndarray:
    """Rec. 709 luminance of linear RGB (..., 3), in the input's float dtype: 0.2126 R + 0.7152 G + 0.0722 B.

    Elementwise, not ``rgb @ LUMINANCE_WEIGHTS``: numpy hands a matrix product to BLAS, and after
    a large one OpenBLAS's threads busy-wait on every core for a while, taking the CPU from the
    bake's own kernel threads (a 256-face prefilter chain on 2 threads: 0.14 s after such a call,
    0.10 s without); BLAS kernels also round differently from one CPU to the next. No cubebake
    code calls BLAS (tests/test_no_blas.py).
    """
    w = LUMINANCE_WEIGHTS.astype(rgb.dtype if rgb.dtype.kind == "f" else np.float64)
    return rgb[..., 0] * w[0] + rgb[..., 1] * w[1] + rgb[..., 2] * w[2]


def solid_angle_weighted_mean(faces: np.ndarray) -> np.ndarray:
    """Solid-angle-weighted mean of a cube (6, N, N, C) over the sphere: shape (C,), float64.

    mean = sum_texels L * Omega / (4 pi), accumulated in float64 (the six faces summed texel by
    texel first: a third of the time of weighting a float64 copy of every face).
    """
    n = faces.shape[1]
    omega = texel_solid_angles(n)
    total = np.einsum("jic,ji->c", faces.sum(axis=0, dtype=np.float64), omega)
    return total / (6.0 * omega.sum())
