"""Slow, obviously correct float64 prefilter: the integral every fast kernel is tested against.

out(R) = (e + 1) / (2 pi) * sum over every source texel j of L_j Omega_j max(R . d_j, 0) ** e

with d_j the texel centre direction and Omega_j its exact solid angle (cubebake.cubemap), i.e.
the normalized lobe of cubebake.lobes integrated with the texel-centre rule.
"""

from __future__ import annotations

import numpy as np

from cubebake import cubemap


def prefilter_reference(faces: np.ndarray, exponent: float, directions: np.ndarray) -> np.ndarray:
    """faces (6, N, N, 3) any float dtype, linear; directions (K, 3) unit -> (K, 3) float64.

    Works through the directions in chunks of about 2^23 (direction, texel) pairs (64 MiB each).
    """
    n = faces.shape[1]
    chunk = max(1, (1 << 23) // (6 * n * n))
    d = cubemap.texel_directions(n).reshape(-1, 3)
    omega = np.broadcast_to(cubemap.texel_solid_angles(n), (6, n, n)).reshape(-1)
    energy = faces.reshape(-1, faces.shape[-1]).astype(np.float64) * omega[:, None]
    directions = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    out = np.empty((len(directions), faces.shape[-1]), dtype=np.float64)
    norm = (exponent + 1.0) / (2.0 * np.pi)
    for start in range(0, len(directions), chunk):
        cos = directions[start:start + chunk] @ d.T
        w = np.power(np.maximum(cos, 0.0), exponent)
        out[start:start + chunk] = norm * (w @ energy)
    return out


def reference_texels(faces: np.ndarray, exponent: float, size: int, texels: np.ndarray) -> np.ndarray:
    """Reference values at output texels (K, 3) int rows (face, j, i) of a size-``size`` level."""
    texels = np.asarray(texels).reshape(-1, 3)
    c = cubemap.texel_centers(size)
    dirs = cubemap.face_uv_to_direction(texels[:, 0], c[texels[:, 2]], c[texels[:, 1]])
    return prefilter_reference(faces, exponent, dirs)


def interpolate_reference(coarse: np.ndarray, size: int, factor: int, apron: int, weights: np.ndarray) -> np.ndarray:
    """kernels.prefilter.interpolate_level in float64 numpy: (6, size, size, 3) float64.

    coarse (6, m, m, 3) holds the level at texels factor (q - apron), q = 0 .. m - 1, of each axis;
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
