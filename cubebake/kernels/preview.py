"""The preview's cube sampler: trilinear between levels, bilinear within a face, seamless across faces.

A chain of M levels is packed into one array ``texels`` (T, C) float32, level m's six faces at
rows ``offsets[m]`` .. ``offsets[m] + 6 n_m^2`` in face-table order ([face, row j, column i]),
n_m = ``sizes[m]`` (cubebake.cubemap's convention).

Bilinear within a face: a direction d on face f at face coordinates (s, t) sits at texel position
x = (s + 1) n / 2 - 1/2 (y likewise); the four taps are the texels (floor(x) + {0, 1},
floor(y) + {0, 1}) with weights (1 - fx, fx) x (1 - fy, fy). Seamless: a tap outside the face
(index -1 or n) is the texel of the neighbouring face that holds the direction of that tap's
centre, c + s' u + t' v with s' = 2 (i + 1/2) / n - 1 just beyond the edge (at a corner the two
overhanging coordinates land on one of the three faces that meet there). This is the filtering of
seamless cube maps (D3D10+, OpenGL's TEXTURE_CUBE_MAP_SEAMLESS) up to the corner texel, which
hardware averages from three.

Trilinear: level L in [0, M - 1] reads levels floor(L) and floor(L) + 1 with weights 1 - f, f.

Level selection (cubebake.shader): the level asked for is max(wanted, the stored level of the
texel the hardware picks), the stored level being the trilinear sample of the MIP-level channel
(m / (M - 1) in every texel of level m) at the hardware's level of detail, times M - 1.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ._config import JIT
from .prefilter import TAP_FACE_AXES as _AXES  # (c, u, v) per face: cubebake.cubemap.FACE_AXES


@numba.njit(**JIT)
def _face_of(x, y, z):
    """(face, s, t) of a non-zero direction (ties to the lower face, as cubemap.direction_to_face_uv)."""
    ax, ay, az = abs(x), abs(y), abs(z)
    if ax >= ay and ax >= az:
        axis, comp = 0, x
    elif ay >= az:
        axis, comp = 1, y
    else:
        axis, comp = 2, z
    face = 2 * axis + (1 if comp < 0 else 0)
    major = x * _AXES[face, 0, 0] + y * _AXES[face, 0, 1] + z * _AXES[face, 0, 2]
    s = (x * _AXES[face, 1, 0] + y * _AXES[face, 1, 1] + z * _AXES[face, 1, 2]) / major
    t = (x * _AXES[face, 2, 0] + y * _AXES[face, 2, 1] + z * _AXES[face, 2, 2]) / major
    return face, s, t


@numba.njit(**JIT)
def _index(s, n):
    i = int(math.floor((s + 1.0) * 0.5 * n))
    return min(max(i, 0), n - 1)


@numba.njit(**JIT)
def _tap(face, i, j, n):
    """Row of texel (i, j) of ``face`` in an n-texel level, following overhanging taps onto the
    neighbouring face (module docstring)."""
    if 0 <= i < n and 0 <= j < n:
        return (face * n + j) * n + i
    s = 2.0 * (i + 0.5) / n - 1.0
    t = 2.0 * (j + 0.5) / n - 1.0
    x = _AXES[face, 0, 0] + s * _AXES[face, 1, 0] + t * _AXES[face, 2, 0]
    y = _AXES[face, 0, 1] + s * _AXES[face, 1, 1] + t * _AXES[face, 2, 1]
    z = _AXES[face, 0, 2] + s * _AXES[face, 1, 2] + t * _AXES[face, 2, 2]
    f2, s2, t2 = _face_of(x, y, z)
    return (f2 * n + _index(t2, n)) * n + _index(s2, n)


@numba.njit(**JIT)
def _bilinear(texels, offset, n, face, s, t, channel0, channels, out, weight):
    """Add ``weight`` x the bilinear sample of ``channels`` channels (from ``channel0``) of one level to ``out``."""
    x = (s + 1.0) * 0.5 * n - 0.5
    y = (t + 1.0) * 0.5 * n - 0.5
    i0 = int(math.floor(x))
    j0 = int(math.floor(y))
    fx = x - i0
    fy = y - j0
    for dj in range(2):
        wy = fy if dj else 1.0 - fy
        for di in range(2):
            w = weight * wy * (fx if di else 1.0 - fx)
            if w == 0.0:
                continue
            row = offset + _tap(face, i0 + di, j0 + dj, n)
            for c in range(channels):
                out[c] += w * texels[row, channel0 + c]


@numba.njit(**JIT)
def _trilinear(texels, offsets, sizes, level, face, s, t, channel0, channels, out):
    for c in range(channels):
        out[c] = 0.0
    top = sizes.shape[0] - 1
    level = min(max(level, 0.0), float(top))
    l0 = int(math.floor(level))
    f = level - l0
    l1 = min(l0 + 1, top)
    _bilinear(texels, offsets[l0], sizes[l0], face, s, t, channel0, channels, out, 1.0 - f)
    if f > 0.0:
        _bilinear(texels, offsets[l1], sizes[l1], face, s, t, channel0, channels, out, f)


@numba.njit(**JIT)
def sample_rows(texels, lod_texels, offsets, sizes, directions, wanted, hardware, out, levels_used, row0, row1):
    """Sample rows [row0, row1) of a (H, W) image of lookups.

    texels : (T, 3) float32 RGB of the packed chain; lod_texels : (T, 1) float32 stored MIP level
        m / (M - 1) (or an empty (0, 1) array: no stored level, the wanted level is used).
    directions : (H, W, 3) float64 lookup directions; wanted, hardware : (H, W) float64 levels.
    out : (H, W, 3) float64 RGB; levels_used : (H, W) float64 the level read.
    """
    count = sizes.shape[0]
    rgb = np.empty(3)
    stored = np.empty(1)
    width = directions.shape[1]
    for y in range(row0, row1):
        for x in range(width):
            face, s, t = _face_of(directions[y, x, 0], directions[y, x, 1], directions[y, x, 2])
            level = wanted[y, x]
            if lod_texels.shape[0] > 0 and count > 1:
                _trilinear(lod_texels, offsets, sizes, hardware[y, x], face, s, t, 0, 1, stored)
                level = max(level, stored[0] * (count - 1))
            _trilinear(texels, offsets, sizes, level, face, s, t, 0, 3, rgb)
            levels_used[y, x] = level
            for c in range(3):
                out[y, x, c] = rgb[c]
