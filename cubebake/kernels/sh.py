"""numba kernels of :mod:`cubebake.sh`: SH basis, evaluation, cosine convolution, minima.

Arrays in, arrays out; no validation, no I/O, no user-facing errors (the wrappers in
``cubebake/sh.py`` do that). The projection onto the basis is part of the one pass over the
input's texels (:mod:`cubebake.kernels.texels`). The row kernels (``*_rows``: serial ``nogil``
functions over a row range, run on threads by :func:`cubebake.kernels._threads.run_rows`) write
each output element from one call in a fixed order, so results are bit-identical at any thread
count.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._config import JIT


@njit(inline="always", **JIT)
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


BAND_CHUNK = 256
"""Fine texels per block of a tile's band buffer: 9 x 256 float64 = 18 KiB, so that a block stays
in L1 while every normal of the tile is summed over it (must be a multiple of the run length)."""


@njit(inline="always", **JIT)
def _node_test(geometry, g, mx, my, mz, cb, sb):
    """(t, s) of node g for a tile of axis m (unit) whose normals lie within angle b of it (cb, sb
    = cos b, sin b): t = m . d_g, and the node lies above every normal's horizon when t > s,
    below when t < -s, and is opened otherwise (s = sin(rho_g + b); 2, always opened, once rho_g + b
    reaches pi / 2; see cosine_convolve_tiles)."""
    t = mx * geometry[g, 0] + my * geometry[g, 1] + mz * geometry[g, 2]
    sr = geometry[g, 3]
    cr = geometry[g, 4]
    s = sr * cb + cr * sb if cr * cb - sr * sb > 0.0 else 2.0
    return t, s


@njit(**JIT)
def cosine_convolve_tiles(normals, size, tile, quadtree, out, row0, row1):
    """E_c(n) = sum over fine texels q of max(n . W_qc, 0) for every output normal, C = 3 channels,
    a tile of neighbouring normals at a time, by one walk of a moment quadtree per tile.

    normals : (6 size^2, 3) float64 unit output normals, in cube order (face, row j, column i).
    size : output face size; tile : tile edge in texels (tiles of tile x tile normals on a face,
    smaller at the right and bottom edges); the work items are the 6 ceil(size / tile) tile rows
    row0 .. row1 - 1 (row r = face * ceil(size / tile) + tile row).
    quadtree = (geometry, moments, fine_w, offsets, stop):
    offsets : (levels + 1,) int64, first node of each quadtree level (level 0 = the roots, the
    last level = the fine texels; ``offsets[-1]`` = node count). The children of node g of level l
    are nodes offsets[l+1] + 4 (g - offsets[l]) + 0..3, so all descendants of a node at any level
    are contiguous: those at the fine level are span = 4^(levels - 1 - stop) texels for a node of
    level ``stop``.
    geometry : (offsets[stop + 1], 5) float64 per node of levels 0 .. stop: unit centre direction
    d (3), sin rho, cos rho (rho: angle from d to the node's farthest corner, so the node lies in
    the cone (d, rho)). moments : (offsets[stop + 1], 9) float64 per node of those levels: W =
    sum of the fine moments W_q under it (radiance x sr), channel-major (c0 x y z, c1 ..., c2 ...).
    fine_w : (fine count / span, 9, span) float64, the fine moments W_q in the fine level's node
    order, one run of span texels (the fine descendants of one node of level ``stop``) after the
    other, each as a structure of arrays (row 3 c + k: component k of channel c). stop : last level
    walked (span must divide BAND_CHUNK). out : (6 size^2, 3) float64.

    Derivation (the cone test of the per-normal walk, widened to a tile). Let the tile's normals
    lie in the cone (m, beta): m their normalized mean, cos beta = min_n m . n (sin beta rounded
    up by 1e-7, so the tests stay conservative under float64 rounding). A node in the cone
    (d, rho) with rho + beta < pi/2 and m . d > sin(rho + beta) = sin rho cos beta + cos rho
    sin beta lies entirely above the horizon of every normal n of the tile (angle(n, w) <=
    angle(m, d) + beta + rho < pi/2 for every w in it), so each of its fine texels has
    n . W_q > 0 (non-negative radiance) and their terms of (*) sum to n . W exactly: the tile
    adds W to a running moment W_above. With m . d < -sin(rho + beta) it lies below every
    horizon (all terms 0); otherwise (or if rho + beta >= pi/2) the node is opened. The walk
    stops at level ``stop``: the fine texels under every still-open node (its band, contiguous
    runs of span texels) are copied into a buffer, and every normal of the tile sums
    max(n . W_q, 0) over them directly. So for each n

        E(n) = n . W_above + sum_{q in band} max(n . W_q, 0),

    which is (*) exactly: every fine texel is in exactly one of above, below or band. Stopping
    short of the fine level trades fine-level tests (a serial, branch-free compaction) for more
    band terms, which run in vectorized float64 loops over 256-texel blocks of the band
    (L1-resident, two normals per pass sharing the loads).

    Each output texel is written by one call, its terms summed in a fixed order (walk order,
    blocks in order, fixed vector lanes), so the result does not depend on the thread count.
    """
    geometry, moments, fine_w, offsets, stop = quadtree
    levels = offsets.shape[0] - 1
    nt = (size + tile - 1) // tile
    nfine = offsets[levels] - offsets[levels - 1]
    span = 1
    for _ in range(levels - 1 - stop):
        span *= 4
    walked = geometry.shape[0]
    frontier = np.empty(walked, np.int64)
    following = np.empty(walked, np.int64)
    above = np.empty(walked, np.int64)
    band = np.empty((min(16, (nfine + BAND_CHUNK - 1) // BAND_CHUNK), 9, BAND_CHUNK))  # grown on demand
    lanes = tile * tile + 1  # one spare lane: normals go in pairs
    tile_n = np.empty((3, lanes))
    tile_q = np.empty(lanes, np.int64)
    acc = np.empty((lanes, 3))
    for r in range(row0, row1):
        f = r // nt
        j0 = (r % nt) * tile
        j1 = min(size, j0 + tile)
        for i0 in range(0, size, tile):
            i1 = min(size, i0 + tile)
            cnt, mx, my, mz, cb, sb = _tile_cone(normals, f, size, j0, j1, i0, i1, tile_n, tile_q)
            n_above, width, open_nodes = _walk_tile(
                geometry, offsets, stop, mx, my, mz, cb, sb, above, frontier, following
            )
            w = _above_moment(moments, above, n_above)
            nb = width * span  # fine texels in the band
            blocks = (nb + BAND_CHUNK - 1) // BAND_CHUNK
            if blocks > band.shape[0]:
                band = np.empty((max(blocks, 2 * band.shape[0]), 9, BAND_CHUNK))
            _gather_band(fine_w, open_nodes, width, offsets[stop], span, band)
            _band_sums(band, nb, tile_n, cnt, acc)
            _store_tile(w, tile_n, tile_q, cnt, acc, out)


@njit(inline="always", **JIT)
def _tile_cone(normals, f, size, j0, j1, i0, i1, tile_n, tile_q):
    """The normals of the tile (rows j0 .. j1 - 1, columns i0 .. i1 - 1 of face f) into tile_n
    (3, lanes) and their indices into tile_q, the last one repeated in the spare lane; returns
    (count, m (3), cos beta, sin beta): their cone (m, beta), sin beta rounded up by 1e-7."""
    cnt = 0
    mx = 0.0
    my = 0.0
    mz = 0.0
    for j in range(j0, j1):
        for i in range(i0, i1):
            q = (f * size + j) * size + i
            tile_q[cnt] = q
            tile_n[0, cnt] = normals[q, 0]
            tile_n[1, cnt] = normals[q, 1]
            tile_n[2, cnt] = normals[q, 2]
            mx += normals[q, 0]
            my += normals[q, 1]
            mz += normals[q, 2]
            cnt += 1
    inv = 1.0 / np.sqrt(mx * mx + my * my + mz * mz)
    mx *= inv
    my *= inv
    mz *= inv
    cb = 1.0
    for k in range(cnt):
        cb = min(cb, mx * tile_n[0, k] + my * tile_n[1, k] + mz * tile_n[2, k])
    sb = np.sqrt(max(0.0, 1.0 - cb * cb)) + 1e-7
    for c in range(3):
        tile_n[c, cnt] = tile_n[c, cnt - 1]
    return cnt, mx, my, mz, cb, sb


@njit(inline="always", **JIT)
def _walk_tile(geometry, offsets, stop, mx, my, mz, cb, sb, above, frontier, following):
    """Walk levels 0 .. stop for a tile of cone (m, beta): the nodes above every normal's horizon
    into above, the nodes still open at level ``stop`` into one of frontier and following (the
    other is the walk's scratch). Returns (how many above, how many open, the array holding the
    open ones)."""
    n_above = 0
    width = 0
    for g in range(offsets[1]):
        t, s = _node_test(geometry, g, mx, my, mz, cb, sb)
        above[n_above] = g
        n_above += 1 if t > s else 0
        frontier[width] = g
        width += 1 if abs(t) <= s else 0
    for level in range(1, stop + 1):
        parent = offsets[level - 1]
        child = offsets[level]
        opened = 0
        for k in range(width):
            first = child + 4 * (frontier[k] - parent)
            for g in range(first, first + 4):
                t, s = _node_test(geometry, g, mx, my, mz, cb, sb)
                above[n_above] = g
                n_above += 1 if t > s else 0
                following[opened] = g
                opened += 1 if abs(t) <= s else 0
        frontier, following = following, frontier
        width = opened
    return n_above, width, frontier


@njit(inline="always", **JIT)
def _above_moment(moments, above, n_above):
    """W_above: the sum of the moments (9) of the nodes above[:n_above], in walk order."""
    w0 = w1 = w2 = w3 = w4 = w5 = w6 = w7 = w8 = 0.0
    for k in range(n_above):
        g = above[k]
        w0 += moments[g, 0]
        w1 += moments[g, 1]
        w2 += moments[g, 2]
        w3 += moments[g, 3]
        w4 += moments[g, 4]
        w5 += moments[g, 5]
        w6 += moments[g, 6]
        w7 += moments[g, 7]
        w8 += moments[g, 8]
    return w0, w1, w2, w3, w4, w5, w6, w7, w8


@njit(inline="always", **JIT)
def _gather_band(fine_w, open_nodes, width, base, span, band):
    """The band: the fine texels under the open nodes open_nodes[:width] of level ``stop`` (its first
    node ``base``), run after run of span texels, into blocks of BAND_CHUNK of band (blocks, 9,
    BAND_CHUNK)."""
    spanu = np.uint64(span)
    for k in range(width):
        run = np.uint64(open_nodes[k] - base)
        block = np.uint64((k * span) // BAND_CHUNK)
        pos = np.uint64((k * span) % BAND_CHUNK)
        for c in range(9):
            for b in range(spanu):
                band[block, c, pos + b] = fine_w[run, c, b]


@njit(inline="always", **JIT)
def _band_sums(band, nb, tile_n, cnt, acc):
    """acc[k, c] = sum over the band's nb fine texels of max(n_k . W_qc, 0) for the tile's normals
    tile_n[:, :cnt] (two per pass, sharing the loads; the spare lane pairs an odd last one), block
    by block of BAND_CHUNK."""
    for k in range(cnt + 1):
        acc[k, 0] = 0.0
        acc[k, 1] = 0.0
        acc[k, 2] = 0.0
    for block in range((nb + BAND_CHUNK - 1) // BAND_CHUNK):
        bu = np.uint64(block)
        length = np.uint64(min(BAND_CHUNK, nb - block * BAND_CHUNK))
        for k in range(0, cnt, 2):
            nx = tile_n[0, k]
            ny = tile_n[1, k]
            nz = tile_n[2, k]
            ox = tile_n[0, k + 1]
            oy = tile_n[1, k + 1]
            oz = tile_n[2, k + 1]
            a0 = 0.0
            a1 = 0.0
            a2 = 0.0
            b0 = 0.0
            b1 = 0.0
            b2 = 0.0
            for b in range(length):  # unsigned: no wraparound test, so LLVM vectorizes
                x0 = band[bu, 0, b]
                x1 = band[bu, 1, b]
                x2 = band[bu, 2, b]
                x3 = band[bu, 3, b]
                x4 = band[bu, 4, b]
                x5 = band[bu, 5, b]
                x6 = band[bu, 6, b]
                x7 = band[bu, 7, b]
                x8 = band[bu, 8, b]
                a0 += max(nx * x0 + ny * x1 + nz * x2, 0.0)
                a1 += max(nx * x3 + ny * x4 + nz * x5, 0.0)
                a2 += max(nx * x6 + ny * x7 + nz * x8, 0.0)
                b0 += max(ox * x0 + oy * x1 + oz * x2, 0.0)
                b1 += max(ox * x3 + oy * x4 + oz * x5, 0.0)
                b2 += max(ox * x6 + oy * x7 + oz * x8, 0.0)
            acc[k, 0] += a0
            acc[k, 1] += a1
            acc[k, 2] += a2
            acc[k + 1, 0] += b0
            acc[k + 1, 1] += b1
            acc[k + 1, 2] += b2


@njit(inline="always", **JIT)
def _store_tile(w, tile_n, tile_q, cnt, acc, out):
    """E(n) = n . W_above + the band's sum, for the tile's normals, into out."""
    w0, w1, w2, w3, w4, w5, w6, w7, w8 = w
    for k in range(cnt):
        nx = tile_n[0, k]
        ny = tile_n[1, k]
        nz = tile_n[2, k]
        q = tile_q[k]
        out[q, 0] = (nx * w0 + ny * w1 + nz * w2) + acc[k, 0]
        out[q, 1] = (nx * w3 + ny * w4 + nz * w5) + acc[k, 1]
        out[q, 2] = (nx * w6 + ny * w7 + nz * w8) + acc[k, 2]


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


@njit(**JIT)
def bright_irradiance_rows(normals, energy, directions, out, row0, row1):
    """out[q, c] += sum_b energy[b, c] max(n_q . d_b, 0) for normals q in row0 .. row1 - 1
    (the bright excess's exact irradiance; normals (Q, 3), energy (B, 3), directions (B, 3),
    out (Q, 3) float64)."""
    for q in range(row0, row1):
        nx = normals[q, 0]
        ny = normals[q, 1]
        nz = normals[q, 2]
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        for b in range(energy.shape[0]):
            c = nx * directions[b, 0] + ny * directions[b, 1] + nz * directions[b, 2]
            if c > 0.0:
                a0 += energy[b, 0] * c
                a1 += energy[b, 1] * c
                a2 += energy[b, 2] * c
        out[q, 0] += a0
        out[q, 1] += a1
        out[q, 2] += a2
