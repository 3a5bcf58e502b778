"""The octahedral map: direction <-> image coordinates, texel centres, exact texel solid angles,
the 1-texel gutter of the chain's levels and their bilinear lookup.

See ``docs/conventions.md`` (section "Octahedral map") for the same facts in prose.

Convention
----------
An N x N image indexed ``[row j, column i]``, row 0 first in memory (the top row of the file).
Octahedral coordinates of texel centres (the same formula as a cube face's):

    a = 2 (i + 0.5) / N - 1   (columns, towards +X),    b = 2 (j + 0.5) / N - 1   (rows, towards +Y)

and the direction of (a, b) in [-1, 1]^2 is d = P / |P| with the point P on the octahedron
|x| + |y| + |z| = 1:

    |a| + |b| <= 1 (the inner diamond, z >= 0):  P = (a, b, 1 - |a| - |b|)
    |a| + |b| >= 1 (the four corners, z <= 0):   P = (sgn(a) (1 - |b|), sgn(b) (1 - |a|), 1 - |a| - |b|)

so the image centre looks along +Z, the centres of its four edges along +X (right), -X (left),
+Y (bottom row side), -Y (top row side), and its four corners along -Z; the lower hemisphere is
folded out over the diamond's edges (each corner triangle is the reflection of the octant it
holds across the diamond edge). This is the octahedral map of Godot 4's radiance maps
(``servers/rendering/renderer_rd/shaders/oct_inc.glsl`` in godotengine/godot: ``vec3_to_oct`` /
``oct_to_vec3``, uv = (a, b) / 2 + 1/2, uv (0, 0) the first texel in memory) and of Blender EEVEE's
``mapping_octahedron`` (``source/blender/draw/engines/eevee/shaders/octahedron_lib.glsl``), both
fed the world direction unchanged: the image centre is +Z of the frame the direction is
given in (cubebake's frame, +Y up, has the same X, Y, Z as Godot's). sgn(0) = +1.

Inverse: p = d / (|x| + |y| + |z|); (a, b) = (p_x, p_y) for z >= 0, else
((1 - |p_y|) sgn(p_x), (1 - |p_x|) sgn(p_y)).

Texel solid angles (exact, closed form)
---------------------------------------
Inside each of the eight triangles (a quadrant of the square, inside or outside the diamond) the
map (a, b) -> P is affine onto one face of the octahedron, a plane triangle, and P -> P / |P| is
the gnomonic (central) projection of that plane: straight lines go to great circles. So the part
of a texel inside one triangle is a convex polygon whose image on the sphere is a spherical
polygon with great-circle edges, whose solid angle is exact by the Van Oosterom and Strackee
triangle formula (IEEE Trans. Biomed. Eng. 30, 1983),

    tan(Omega / 2) = |A . (B x C)| / (1 + A . B + B . C + C . A)   (unit vectors A, B, C),

summed over a fan. For 0 <= a, b <= 1 let F(a, b) be the solid angle of the rectangle [0, a] x
[0, b]: its part inside the diamond is the polygon (0, 0), (a, 0), (a, min(b, 1 - a)),
(min(a, 1 - b), b), (0, b) (four distinct vertices when a + b <= 1), mapped by P = (a, b, 1 - a - b);
the rest is the triangle (a, 1 - a), (a, b), (1 - b, b) (empty when a + b <= 1), mapped by
P = (1 - b, 1 - a, 1 - a - b). The density |dP/da x dP/db| . P / |P|^3 = 1 / |P|^3 (the faces'
normals (+-1, +-1, +-1) / sqrt 3 lie at distance 1 / sqrt 3 and project onto the (a, b) plane with
factor 1 / sqrt 3) is even in a and in b, so with G(a, b) = sgn(a) sgn(b) F(|a|, |b|) the solid
angle of any texel [a0, a1] x [b0, b1] is G(a1, b1) - G(a0, b1) - G(a1, b0) + G(a0, b0), for any N
(odd N's texels straddle the axes). F(1, 1) = pi (a quadrant holds two octants); the N^2 values sum to 4 pi to rounding.

The chain's levels: a 1-texel gutter
------------------------------------
A level of the octahedral chain is an S x S image (S = 2 n for a cube level of face size n):
the map proper (the "core", C = S - 2 texels a side) and a gutter of one texel around it. The
texture coordinate of a direction is uv = (1 + (C / 2)(1 + (a, b))) / S, i.e. Godot's
``vec3_to_oct_with_border(d, vec2(1 / S, 1 - 2 / S))``. The gutter repeats the core mirrored across
the fold, as the octahedral map continues beyond its edges ((1 + e, b) is the direction of
(1 - e, -b); likewise for the other edges; corners look along -Z from all four): gutter texel
(J, I) of the image holds core texel (r, c) with r = clip(J - 1, 0, C - 1), c = clip(I - 1, 0, C - 1),
then r -> C - 1 - r when I is a gutter column (0 or S - 1) and c -> C - 1 - c when J is a gutter row.
A bilinear lookup at any uv of the core region [1 / S, 1 - 1 / S]^2 reads the same texels as at the
direction's mirror image across an edge, so it is continuous over the whole sphere.
"""

from __future__ import annotations

import functools

import numpy as np

from .cubemap import texel_centers

GUTTER = 1
"""Texels of gutter on each side of every level of the octahedral chain."""


def _sgn(x: np.ndarray) -> np.ndarray:
    return np.where(x >= 0.0, 1.0, -1.0)


def octahedron_point(a, b) -> np.ndarray:
    """The point P (..., 3) float64 on |x| + |y| + |z| = 1 of octahedral coordinates (a, b) in [-1, 1]^2."""
    a, b = np.broadcast_arrays(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
    z = 1.0 - np.abs(a) - np.abs(b)
    lower = z < 0.0
    x = np.where(lower, _sgn(a) * (1.0 - np.abs(b)), a)
    y = np.where(lower, _sgn(b) * (1.0 - np.abs(a)), b)
    return np.stack([x, y, z], axis=-1)


def to_direction(a, b) -> np.ndarray:
    """Unit direction (..., 3) float64 of octahedral coordinates (a, b) in [-1, 1]^2."""
    p = octahedron_point(a, b)
    return p / np.linalg.norm(p, axis=-1, keepdims=True)


def from_direction(directions) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`to_direction`: (a, b) float64 in [-1, 1], shape (...), for any non-zero direction."""
    d = np.asarray(directions, dtype=np.float64)
    p = d / np.abs(d).sum(axis=-1, keepdims=True)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    lower = z < 0.0
    a = np.where(lower, (1.0 - np.abs(y)) * _sgn(x), x)
    b = np.where(lower, (1.0 - np.abs(x)) * _sgn(y), y)
    return a, b


def texel_directions(n: int) -> np.ndarray:
    """Unit directions (n, n, 3) float64 of the texel centres of an n x n octahedral map [row j, column i]."""
    c = texel_centers(n)
    return to_direction(c[None, :], c[:, None])


def _triangle_solid_angle(p0, p1, p2) -> np.ndarray:
    """Solid angle of the spherical triangles with vertices along p0, p1, p2 (tuples of x, y, z
    arrays, any length): 2 atan2(|A . (B x C)|, 1 + A . B + B . C + C . A) for the unit vectors
    (Van Oosterom and Strackee)."""
    a, b, c = (_unit(*p) for p in (p0, p1, p2))
    triple = (
        a[0] * (b[1] * c[2] - b[2] * c[1]) + a[1] * (b[2] * c[0] - b[0] * c[2]) + a[2] * (b[0] * c[1] - b[1] * c[0])
    )
    dot = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) + (b[0] * c[0] + b[1] * c[1] + b[2] * c[2])
    dot = dot + (c[0] * a[0] + c[1] * a[1] + c[2] * a[2])
    return 2.0 * np.arctan2(np.abs(triple), 1.0 + dot)


def _unit(x, y, z):
    r = 1.0 / np.sqrt(x * x + y * y + z * z)
    return x * r, y * r, z * r


def _upper(a, b):
    return a, b, 1.0 - a - b


def _lower(a, b):
    return 1.0 - b, 1.0 - a, 1.0 - a - b


def quadrant_solid_angle(a, b) -> np.ndarray:
    """F(a, b): the exact solid angle (sr) of the rectangle [0, a] x [0, b] of octahedral
    coordinates, 0 <= a, b <= 1 (arrays broadcast; see the module docstring)."""
    a, b = np.broadcast_arrays(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
    zero = np.zeros_like(a)
    v3 = (a, np.minimum(b, 1.0 - a))
    v4 = (np.minimum(a, 1.0 - b), b)
    fan = [_upper(zero, zero), _upper(a, zero), _upper(*v3), _upper(*v4), _upper(zero, b)]
    inside = sum(_triangle_solid_angle(fan[0], fan[k], fan[k + 1]) for k in range(1, 4))
    outside = _triangle_solid_angle(_lower(*v3), _lower(a, b), _lower(*v4))
    return inside + outside


def _signed_corner(a, b) -> np.ndarray:
    return _sgn(a) * _sgn(b) * quadrant_solid_angle(np.abs(a), np.abs(b))


def rectangle_solid_angle(a0, b0, a1, b1) -> np.ndarray:
    """Exact solid angle (sr) of the rectangles [a0, a1] x [b0, b1] of octahedral coordinates
    (arrays broadcast): G(a1, b1) - G(a0, b1) - G(a1, b0) + G(a0, b0) (module docstring)."""
    a0, b0, a1, b1 = (np.asarray(v, dtype=np.float64) for v in (a0, b0, a1, b1))
    return _signed_corner(a1, b1) - _signed_corner(a0, b1) - _signed_corner(a1, b0) + _signed_corner(a0, b0)


def texel_solid_angles(n: int) -> np.ndarray:
    """Exact solid angle (n, n) float64 (sr) of every texel of an n x n octahedral map, [row j,
    column i] (closed form, module docstring); the n^2 values sum to 4 pi. Read-only, cached."""
    return _texel_solid_angles(int(n))


@functools.lru_cache(maxsize=8)
def _texel_solid_angles(n: int) -> np.ndarray:
    e = np.linspace(-1.0, 1.0, n + 1)
    if n % 2 == 0:
        e[n // 2] = 0.0  # the axis exactly on a texel edge
    # F on the distinct |edges| only (the grid is symmetric), then signed: G(a, b) = sgn sgn F
    magnitude, position = np.unique(np.abs(e), return_inverse=True)
    f = quadrant_solid_angle(magnitude[None, :], magnitude[:, None])
    sign = _sgn(e)
    g = (sign[:, None] * sign[None, :]) * f[position[:, None], position[None, :]]  # [b edge, a edge]
    omega = g[1:, 1:] - g[1:, :-1] - g[:-1, 1:] + g[:-1, :-1]
    omega.setflags(write=False)
    return omega


TEXEL_ANGLE = 3.0
"""Largest angular stretch of the map, radians per unit of (a, b): at the octahedron's face
centres (the cube's corner directions, P = (1, 1, 1) / 3), dP/da = (1, 0, -1) and dP/db =
(0, 1, -1) are orthogonal to P, so the metric is [[2, 1], [1, 2]] / |P|^2 = 3 [[2, 1], [1, 2]],
singular values 3 (along a = b) and sqrt 3 (their product 3 sqrt 3 = 1 / |P|^3, the density).
The texel angle of an n-texel map is TEXEL_ANGLE x 2 / n."""

MIN_STRETCH = 0.6
"""A bound below the smallest stretch of the map (0.62 rad per unit of (a, b), by finite
differences over an 801 x 801 grid; 1 at the octahedron's vertices): the shortest angular extent
of a texel of an n-texel map is at least MIN_STRETCH x 2 / n."""


# ---------------------------------------------------------------------------------------------
# The chain's levels: core and gutter


def core_size(side: int) -> int:
    """C, the texels a side of the map proper of an S x S level with its gutter (S - 2 GUTTER)."""
    return int(side) - 2 * GUTTER


def gutter_source(side: int) -> tuple[np.ndarray, np.ndarray]:
    """(rows (S, S), columns (S, S)) int64: the core texel each texel of an S x S level holds
    (the module docstring's rule; core texels hold themselves)."""
    c = core_size(side)
    if c < 1:
        raise ValueError(f"an octahedral level of {side} x {side} texels has no room for a core and its gutter")
    k = np.arange(side)
    out = (k == 0) | (k == side - 1)
    r = np.clip(k - GUTTER, 0, c - 1)
    rows = np.broadcast_to(r[:, None], (side, side)).copy()
    cols = np.broadcast_to(r[None, :], (side, side)).copy()
    rows = np.where(out[None, :], c - 1 - rows, rows)
    cols = np.where(out[:, None], c - 1 - cols, cols)
    return rows, cols


def add_gutter(core: np.ndarray) -> np.ndarray:
    """An octahedral map (C, C, K) -> the level (C + 2, C + 2, K) with its gutter (same dtype)."""
    rows, cols = gutter_source(core.shape[0] + 2 * GUTTER)
    return np.ascontiguousarray(core[rows, cols])


def level_uv(directions, side: int) -> tuple[np.ndarray, np.ndarray]:
    """Texture coordinates (u, v) in [0, 1] of directions (..., 3) in an S x S level with its gutter:
    ((1 + (C / 2)(1 + a)) / S, (1 + (C / 2)(1 + b)) / S) (Godot's vec3_to_oct_with_border, border 1 / S)."""
    a, b = from_direction(directions)
    c = core_size(side)
    return (GUTTER + 0.5 * c * (1.0 + a)) / side, (GUTTER + 0.5 * c * (1.0 + b)) / side


def sample_bilinear(level: np.ndarray, directions, gutter: bool = True) -> np.ndarray:
    """What a GPU's bilinear lookup of an octahedral image returns at directions (..., 3):
    (..., K) float64. level : (S, S, K) with its gutter (``gutter=True``, :func:`level_uv`), or a
    plain map (C, C, K) looked up with clamp-to-edge addressing (``gutter=False``)."""
    level = np.asarray(level, dtype=np.float64)
    s = level.shape[0]
    if gutter:
        u, v = level_uv(directions, s)
    else:
        a, b = from_direction(directions)
        u, v = 0.5 * (1.0 + a), 0.5 * (1.0 + b)
    x = u * s - 0.5
    y = v * s - 0.5
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = (x - x0)[..., None]
    fy = (y - y0)[..., None]
    i0 = np.clip(x0.astype(np.int64), 0, s - 1)
    i1 = np.clip(x0.astype(np.int64) + 1, 0, s - 1)
    j0 = np.clip(y0.astype(np.int64), 0, s - 1)
    j1 = np.clip(y0.astype(np.int64) + 1, 0, s - 1)
    top = level[j0, i0] * (1.0 - fx) + level[j0, i1] * fx
    bottom = level[j1, i0] * (1.0 - fx) + level[j1, i1] * fx
    return top * (1.0 - fy) + bottom * fy


def level_directions(side: int) -> np.ndarray:
    """Unit directions (C, C, 3) of the core texels of an S x S level (C = S - 2)."""
    return texel_directions(core_size(side))


# ---------------------------------------------------------------------------------------------
# The octahedral chain


def level_sides(size: int, count: int) -> list[int]:
    """Sides S_m = (2 N) >> m of the M levels of the octahedral chain of a cube chain of face size N
    (the MIP rule of a 2-D texture of 2N texels: 2 n_m for power-of-two N); each at least 4."""
    return [(2 * int(size)) >> m for m in range(int(count))]


def complete_levels(levels) -> list[np.ndarray]:
    """A 2-D chain (S_m, S_m, C) completed down to 1 x 1 (what OpenEXR's MIP-mapped files need):
    each missing level the 2 x 2 box average of the level above (the last row and column of an odd
    side dropped). These filler levels are not octahedral maps with a gutter; the file says how
    many levels are the chain's (cubebake.io.exr ``cubebake:levels``)."""
    out = [np.ascontiguousarray(level, dtype=np.float32) for level in levels]
    while out[-1].shape[0] > 1:
        last = out[-1].astype(np.float64)
        h = last.shape[0] // 2
        box = last[: 2 * h, : 2 * h].reshape(h, 2, h, 2, -1).mean(axis=(1, 3))
        out.append(box.astype(np.float32))
    return out


def level_mean(level: np.ndarray) -> np.ndarray:
    """Solid-angle-weighted mean (C,) float64 of a level (S, S, C) with its gutter, over its core."""
    core = np.asarray(level, dtype=np.float64)[GUTTER:-GUTTER, GUTTER:-GUTTER]
    omega = texel_solid_angles(core.shape[0])
    return np.einsum("jic,ji->c", core, omega) / omega.sum()


PATCH_SCALE = TEXEL_ANGLE
"""Face coordinates of the prefilter's patches are (a, b) times this, so that angles between
points are at most their patch-coordinate distances (the prefilter's tile bounds assume it)."""

_QUADRANTS = ((1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0))


def patch_axes() -> np.ndarray:
    """(8, 3, 3) float64 (c, u, v) of the eight affine patches that evaluate a level directly.

    Patch k < 4 is the upper map of quadrant (sa, sb) = _QUADRANTS[k] over |a|, |b| in [0, 1]:
    P = (sa |a|, sb |b|, 1 - |a| - |b|) = c + s u + t v with s = PATCH_SCALE |a|, t = PATCH_SCALE |b|,
    c = (0, 0, 1), u = (sa, 0, -1) / PATCH_SCALE, v = (0, sb, -1) / PATCH_SCALE (valid where
    |a| + |b| <= 1). Patch 4 + k is its mirror z -> -z: evaluated at (|a|, |b|) = (1 - beta, 1 - alpha)
    it gives the lower-hemisphere texel (alpha, beta), alpha + beta >= 1, of the same quadrant
    (P = (sa (1 - beta), sb (1 - alpha), 1 - alpha - beta) is that point with z negated)."""
    axes = np.zeros((8, 3, 3))
    for k, (sa, sb) in enumerate(_QUADRANTS):
        for mirror, z in ((0, 1.0), (4, -1.0)):
            axes[k + mirror, 0] = (0.0, 0.0, z)
            axes[k + mirror, 1] = np.array([sa, 0.0, -z]) / PATCH_SCALE
            axes[k + mirror, 2] = np.array([0.0, sb, -z]) / PATCH_SCALE
    return axes


def patch_grids(side: int) -> list[tuple]:
    """The prefilter's output grids (face_axes (6, 3, 3), n, origin, spacing) for the core of an
    S x S level (C = S - 2 even): a quadrant of q = C / 2 texels a side per patch, texel i' of a
    quadrant at |a| = (i' + 1/2) 2 / C. Two grids of six patches (the second repeats patches 6 and 7
    to fill its six; :func:`assemble_patches` reads what it needs)."""
    c = core_size(side)
    if c % 2:
        raise ValueError(f"an octahedral level's core must have an even side, got {c}")
    axes = patch_axes()
    q = c // 2
    origin, spacing = PATCH_SCALE / c, PATCH_SCALE * 2.0 / c
    second = axes[[6, 7, 6, 7, 6, 7]]
    return [(np.ascontiguousarray(axes[:6]), q, origin, spacing), (np.ascontiguousarray(second), q, origin, spacing)]


def assemble_patches(outputs, side: int) -> np.ndarray:
    """The core (C, C, K) of a level from the two grids' outputs of :func:`patch_grids`
    ((6, q, q, K) each): each texel from the patch of its octant (module docstring)."""
    c = core_size(side)
    q = c // 2
    patches = np.concatenate([outputs[0], outputs[1][:2]])  # patches 0 .. 7
    core = np.empty((c, c, patches.shape[-1]), dtype=patches.dtype)
    k = np.arange(q)
    inside = (k[:, None] + k[None, :] + 1) <= q  # [j', i']: the upper map's triangle (|a| + |b| <= 1)
    for p, (sa, sb) in enumerate(_QUADRANTS):
        cols = q + k if sa > 0 else q - 1 - k  # image column of quadrant column i'
        rows = q + k if sb > 0 else q - 1 - k
        # lower patch texel (j', i') evaluated at (alpha', beta') = (i', j') holds image texel
        # alpha = 1 - beta' (column q - 1 - j'), beta = 1 - alpha' (row q - 1 - i'): a transpose and flip
        lower = patches[4 + p][::-1, ::-1].transpose(1, 0, 2)
        quadrant = np.where(inside[..., None], patches[p], lower)
        core[np.ix_(rows, cols)] = quadrant
    return core
