"""numba kernels of :mod:`cubebake.sh`: SH basis, projection, evaluation, cosine convolution.

Arrays in, arrays out; no validation, no I/O, no user-facing errors (the wrappers in
``cubebake/sh.py`` do that). The row kernels (``*_rows``: serial ``nogil`` functions over a row
range, run on threads by :func:`cubebake.kernels._threads.run_rows`) write each output element from
one call in a fixed order, and every reduction runs over a fixed chunking (one partial per face
row) that is summed serially in row order, so results are bit-identical at any thread count.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._config import JIT


@njit(inline='always', **JIT)
def sh_basis_into(x, y, z, order, norm, out):
    """Real SH basis Y_lm(x, y, z), l = 0..order, written to out[l*l + l + m] (float64).

    (x, y, z) must be a unit vector. With x = sin(theta) cos(phi), y = sin(theta) sin(phi),
    z = cos(theta) the real SH are

        Y_l0  = K_l0 P_l^0(z)
        Y_lm  = sqrt(2) K_lm P_l^m(z) cos(m phi)      m > 0
        Y_l-m = sqrt(2) K_lm P_l^m(z) sin(m phi)      m > 0
        K_lm  = sqrt((2l + 1) / (4 pi) (l - m)! / (l + m)!)       (passed in ``norm``)

    with P_l^m the associated Legendre functions WITHOUT the Condon-Shortley phase (so that
    Y_11 = +0.488603 x, as in Ramamoorthi and Hanrahan 2001). Trigonometry is avoided:
    P_l^m(z) = sin^m(theta) Pbar_l^m(z) and sin^m(theta) (cos m phi, sin m phi) = (Re, Im) of
    (x + i y)^m, with the polynomial recurrences

        Pbar_m^m     = (2m - 1)!!
        Pbar_{m+1}^m = (2m + 1) z Pbar_m^m
        Pbar_l^m     = ((2l - 1) z Pbar_{l-1}^m - (l + m - 1) Pbar_{l-2}^m) / (l - m).
    """
    cm = 1.0  # Re (x + i y)^m
    sm = 0.0  # Im (x + i y)^m
    pmm = 1.0  # Pbar_m^m
    for m in range(order + 1):
        if m > 0:
            cm, sm = x * cm - y * sm, x * sm + y * cm
            pmm *= 2.0 * m - 1.0
        p2 = 0.0
        p1 = 0.0
        for l in range(m, order + 1):
            if l == m:
                p = pmm
            elif l == m + 1:
                p = (2.0 * m + 1.0) * z * pmm
            else:
                p = ((2.0 * l - 1.0) * z * p1 - (l + m - 1.0) * p2) / (l - m)
            centre = l * l + l
            if m == 0:
                out[centre] = norm[centre] * p
            else:
                out[centre + m] = norm[centre + m] * p * cm
                out[centre - m] = norm[centre - m] * p * sm
            p2 = p1
            p1 = p


@njit(**JIT)
def project_rows(faces, solid_angles, face_axes, centres, order, norm, partial, row0, row1):
    """Per-face-row partial sums of sum_texels L * Omega * Y_lm into partial (6 N, n_coeffs, C)
    float64 (zero on entry), face rows row0 .. row1 - 1 (row r = face * N + j).

    faces : (6, N, N, C) float32 radiance; solid_angles : (N, N) float64 sr; face_axes : (6, 3, 3)
    cubemap.FACE_AXES; centres : (N,) cubemap.texel_centers(N).
    """
    n = faces.shape[1]
    channels = faces.shape[3]
    n_coeffs = (order + 1) * (order + 1)
    basis = np.empty(n_coeffs)
    for r in range(row0, row1):
        f = r // n
        j = r % n
        t = centres[j]
        for i in range(n):
            s = centres[i]
            dx = face_axes[f, 0, 0] + s * face_axes[f, 1, 0] + t * face_axes[f, 2, 0]
            dy = face_axes[f, 0, 1] + s * face_axes[f, 1, 1] + t * face_axes[f, 2, 1]
            dz = face_axes[f, 0, 2] + s * face_axes[f, 1, 2] + t * face_axes[f, 2, 2]
            inv = 1.0 / np.sqrt(dx * dx + dy * dy + dz * dz)
            sh_basis_into(dx * inv, dy * inv, dz * inv, order, norm, basis)
            w = solid_angles[j, i]
            for c in range(channels):
                lw = np.float64(faces[f, j, i, c]) * w
                for k in range(n_coeffs):
                    partial[r, k, c] += basis[k] * lw


@njit(**JIT)
def eval_sh_rows(directions, coeffs, order, norm, out, row0, row1):
    """out[q, c] = sum_k coeffs[k, c] Y_k(d_q) for unit directions (M, 3), q in row0 .. row1 - 1;
    out (M, C) float64."""
    n_coeffs = (order + 1) * (order + 1)
    channels = coeffs.shape[1]
    basis = np.empty(n_coeffs)
    for q in range(row0, row1):
        sh_basis_into(directions[q, 0], directions[q, 1], directions[q, 2], order, norm, basis)
        for c in range(channels):
            acc = 0.0
            for k in range(n_coeffs):
                acc += coeffs[k, c] * basis[k]
            out[q, c] = acc


@njit(**JIT)
def reduce_moments_rows(faces, vector_solid_angles, solid_angles, face_axes, factor, moments, energy, row0, row1):
    """Energy-exact box reduction of a cube by ``factor`` with first moments, reduced rows
    row0 .. row1 - 1 (row r = face * Nr + reduced row).

    faces : (6, N, N, C) float32 radiance; vector_solid_angles : (N, N, 3) float64, the integral of
    omega over each texel in the face-local frame (u, v, c) (see sh.texel_vector_solid_angles);
    solid_angles : (N, N) float64; factor : block size k (N % k == 0), Nr = N / k.

    Adds into (moments (6, Nr, Nr, C, 3), energy (6, Nr, Nr, C)) float64 (zero on entry), where
    for each block B
        moments[.., c, :] = sum_{texel in B} L_c * integral_texel omega d omega   (W, sr-weighted)
        energy[.., c]     = sum_{texel in B} L_c * Omega_texel.
    """
    channels = faces.shape[3]
    nr = moments.shape[1]
    for r in range(row0, row1):
        f = r // nr
        pj = r % nr
        for pi in range(nr):
            for j in range(pj * factor, (pj + 1) * factor):
                for i in range(pi * factor, (pi + 1) * factor):
                    vu = vector_solid_angles[j, i, 0]
                    vv = vector_solid_angles[j, i, 1]
                    vc = vector_solid_angles[j, i, 2]
                    gx = vc * face_axes[f, 0, 0] + vu * face_axes[f, 1, 0] + vv * face_axes[f, 2, 0]
                    gy = vc * face_axes[f, 0, 1] + vu * face_axes[f, 1, 1] + vv * face_axes[f, 2, 1]
                    gz = vc * face_axes[f, 0, 2] + vu * face_axes[f, 1, 2] + vv * face_axes[f, 2, 2]
                    w = solid_angles[j, i]
                    for c in range(channels):
                        value = np.float64(faces[f, j, i, c])
                        moments[f, pj, pi, c, 0] += value * gx
                        moments[f, pj, pi, c, 1] += value * gy
                        moments[f, pj, pi, c, 2] += value * gz
                        energy[f, pj, pi, c] += value * w


NODE_FIELDS = 4
"""Leading fields of a quadtree node record: centre direction x, y, z and sin(rho); the moments
W (C channels x 3 components, channel-major) follow."""


@njit(**JIT)
def cosine_convolve_rows(normals, nodes, offsets, roots, rows, out, row0, row1):
    """E_c(n) = sum over fine texels q of max(n . W_qc, 0), by descending a moment quadtree:
    normals (K, 3) float64 -> (K, C) float64, C = 3 channels.

    nodes : (count, 4 + 3 C) float32 records [d_x, d_y, d_z, sin rho, W_c0x, W_c0y, W_c0z, ...],
    level by level from the roots (``offsets[l]`` = first row of level l, ``offsets[-1]`` = count),
    the 4 children of node r of level l being rows offsets[l+1] + 4 (r - offsets[l]) + 0..3 (so a
    node's children are contiguous in memory). W is the sum of the moments W = L V of the fine
    texels under the node (radiance x sr), d its unit centre direction and rho the angle from d to
    its farthest corner. A node with n . d > sin rho lies entirely above the horizon of n, so each
    fine texel under it has n . W_q > 0 and their terms sum to n . W exactly; one with
    n . d < -sin rho lies entirely below (all terms 0). Only the nodes that may straddle are
    opened; at the fine level every reached node adds max(n . W_q, 0).

    Breadth-first, level by level, over a frontier kept in index order (branch-free compaction),
    so the order of every float64 sum is fixed. ``rows`` output rows of K / rows normals each are
    the work items (rows row0 .. row1 - 1 here, into out (K, C) float64).
    """
    count = normals.shape[0]
    channels = out.shape[1]
    per_row = count // rows
    levels = offsets.shape[0] - 1
    capacity = offsets[levels] - offsets[levels - 1]
    frontier = np.empty(capacity, np.int64)
    following = np.empty(capacity, np.int64)
    acc = np.empty(channels)
    for r in range(row0, row1):
        for q in range(r * per_row, (r + 1) * per_row):
            _irradiance_at(normals[q, 0], normals[q, 1], normals[q, 2], nodes, offsets, roots, channels,
                           frontier, following, acc)
            for c in range(channels):
                out[q, c] = acc[c]


@njit(**JIT)
def _irradiance_at(nx, ny, nz, nodes, offsets, roots, channels, frontier, following, acc):
    """One normal of :func:`cosine_convolve` for C = 3 channels; the result goes to acc (3,)."""
    levels = offsets.shape[0] - 1
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    size = roots
    for k in range(roots):
        frontier[k] = k
    for level in range(levels - 1):
        base = offsets[level]
        child = offsets[level + 1]
        opened = 0
        for k in range(size):
            g = frontier[k]
            rec = nodes[g]
            t = nx * np.float64(rec[0]) + ny * np.float64(rec[1]) + nz * np.float64(rec[2])
            s = np.float64(rec[3])
            if t > s:
                a0 += nx * np.float64(rec[4]) + ny * np.float64(rec[5]) + nz * np.float64(rec[6])
                a1 += nx * np.float64(rec[7]) + ny * np.float64(rec[8]) + nz * np.float64(rec[9])
                a2 += nx * np.float64(rec[10]) + ny * np.float64(rec[11]) + nz * np.float64(rec[12])
            first = child + 4 * (g - base)
            following[opened] = first
            following[opened + 1] = first + 1
            following[opened + 2] = first + 2
            following[opened + 3] = first + 3
            opened += 4 if abs(t) <= s else 0
        frontier, following = following, frontier
        size = opened
    for k in range(size):
        rec = nodes[frontier[k]]
        a0 += max(nx * np.float64(rec[4]) + ny * np.float64(rec[5]) + nz * np.float64(rec[6]), 0.0)
        a1 += max(nx * np.float64(rec[7]) + ny * np.float64(rec[8]) + nz * np.float64(rec[9]), 0.0)
        a2 += max(nx * np.float64(rec[10]) + ny * np.float64(rec[11]) + nz * np.float64(rec[12]), 0.0)
    acc[0] = a0
    acc[1] = a1
    acc[2] = a2


_sh_basis_called = njit(**JIT)(sh_basis_into.py_func)
"""sh_basis_into as an ordinary (called, not inlined) function: refine_minima evaluates the basis at
two sites, where inlining it twice would double that kernel's compile time."""


@njit(**JIT)
def refine_minima(coeffs, order, norm, starts, step, levels):
    """Refine a minimum of sum_k coeffs[k, c] Y_k(d) over the sphere from each start direction.

    coeffs : (n_coeffs, C); starts : (C, 3) unit directions. At every level a 5 x 5 grid of
    tangent-plane offsets (spacing ``step``, halved per level) around the best point so far is
    evaluated and the best kept. Returns (values (C,), directions (C, 3)); serial, fixed order.
    """
    channels = coeffs.shape[1]
    n_coeffs = (order + 1) * (order + 1)
    basis = np.empty(n_coeffs)
    values = np.empty(channels)
    where = np.empty((channels, 3))
    for c in range(channels):
        dx, dy, dz = starts[c, 0], starts[c, 1], starts[c, 2]
        _sh_basis_called(dx, dy, dz, order, norm, basis)
        best = 0.0
        for k in range(n_coeffs):
            best += coeffs[k, c] * basis[k]
        h = step
        for _ in range(levels):
            # tangent basis e1, e2 at d
            if abs(dx) < 0.9:
                hx, hy, hz = 1.0, 0.0, 0.0
            else:
                hx, hy, hz = 0.0, 1.0, 0.0
            e1x = dy * hz - dz * hy
            e1y = dz * hx - dx * hz
            e1z = dx * hy - dy * hx
            inv = 1.0 / np.sqrt(e1x * e1x + e1y * e1y + e1z * e1z)
            e1x *= inv
            e1y *= inv
            e1z *= inv
            e2x = dy * e1z - dz * e1y
            e2y = dz * e1x - dx * e1z
            e2z = dx * e1y - dy * e1x
            bx, by, bz = dx, dy, dz
            for a in range(-2, 3):
                for b in range(-2, 3):
                    if a == 0 and b == 0:
                        continue
                    px = dx + h * (a * e1x + b * e2x)
                    py = dy + h * (a * e1y + b * e2y)
                    pz = dz + h * (a * e1z + b * e2z)
                    inv = 1.0 / np.sqrt(px * px + py * py + pz * pz)
                    px *= inv
                    py *= inv
                    pz *= inv
                    _sh_basis_called(px, py, pz, order, norm, basis)
                    v = 0.0
                    for k in range(n_coeffs):
                        v += coeffs[k, c] * basis[k]
                    if v < best:
                        best = v
                        bx, by, bz = px, py, pz
            dx, dy, dz = bx, by, bz
            h *= 0.5
        values[c] = best
        where[c, 0] = dx
        where[c, 1] = dy
        where[c, 2] = dz
    return values, where
