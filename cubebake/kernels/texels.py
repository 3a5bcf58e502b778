"""numba kernels of :mod:`cubebake.texels`: the input's own texels, located and summed once.

Arrays in, arrays out; no validation, no I/O, no user-facing errors (``cubebake/texels.py``
does that).

Texel geometry
--------------
An input is K texels, flat index k, stored as rows of ``width`` texels (a lat-long or probe image
row by row; a cube face by face, row by row: k = (f N + j) N + i). Their unit centre directions d_k
and exact solid angles Omega_k come from small tables (:func:`texel_geometry`), for the three
kinds of :mod:`cubebake.cubemap`:

* LATLONG: rows[j] = (sin lat_j, cos lat_j, Omega_j), cols[i] = (sin lon_i, cos lon_i):
  d = (sin lon cos lat, sin lat, cos lon cos lat);
* CUBE: rows[j, 0] = t_j, cols[i, 0] = s_i (texel centres), grid[j, i] = (1 / |c + s u + t v|,
  Omega_ji): d = (c_f + s u_f + t v_f) / |c_f + s u_f + t v_f|;
* PROBE: grid[j, i] = (d, Omega_ji) (the direction of :func:`cubebake.cubemap.probe_to_direction`,
  Omega 0 outside the disc).

then turned by the orientation matrix (``transform``, input direction -> output direction).

Where a texel lands
-------------------
Every texel belongs to the cube face of the major axis of its direction (ties to the lower face,
as :func:`cubebake.cubemap.direction_to_face_uv`) and, on that face, to the cell of a grid whose
rectangle in face coordinates (s, t) holds its centre. A texel is a point at its centre: the sums
below are the exact sums over the input's texels of the quantities each cell keeps.

Determinism: :func:`bin_faces_rows` and the point kernels run one call per face (a row of
``run_rows`` is a face), reading that face's texels in input order (:func:`sort_by_face`): each
cell is summed by one call in a fixed order, so results are bit-identical at any thread count.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._config import JIT

LATLONG = 0
CUBE = 1
PROBE = 2

NO_FACE = 255
"""Face code of a texel without solid angle (a probe's corners outside its disc)."""

RAW_FIELDS = 32
"""Raw sums of a cell, float64: W | E0 E1 E2 | A | W m (3) | W d d^T (6: xx yy zz xy xz yz) |
P_c = sum L_c Omega d (9) | P_A = sum Omega d (3) | S_A = sum Omega d d^T (6). W = sum (max(Y, 0)
+ delta) Omega (luminance weights, Y of the clamped rest), E_c = sum L_c Omega, A = sum Omega."""

TAP_FIELDS = 32
"""Tap record, float32: E0 E1 E2 | mx my mz | mu = 1 - |m|^2 | Sxx Syy Szz Sxy Sxz Syz |
o0 (3) o1 (3) o2 (3) | A | oA (3) | Axx Ayy Azz Axy Axz Ayz: energies, the luminance-weighted mean
direction m and covariance, the per-channel offsets o_c = sum L_c Omega (d - m), the solid angle
A, its offset oA = sum Omega (d - m) and its own second moment about m, sum Omega (d - m)(d - m)^T / A
(see cubebake.kernels.prefilter)."""

CHUNK = 1024
"""Texels whose geometry the binning kernels compute at a time (in a loop of its own)."""

IRRADIANCE_FIELDS = 9
"""Irradiance moments of a cell, float64: P_c = sum L_c Omega d, channel c at 3 c .. 3 c + 2."""


@njit(inline="always", **JIT)
def _latlong_texel(j, i, rows, cols):
    """Direction (before the orientation) and solid angle of lat-long texel (j, i)."""
    return cols[i, 0] * rows[j, 1], rows[j, 0], cols[i, 1] * rows[j, 1], rows[j, 2]


@njit(inline="always", **JIT)
def _cube_texel(face, j, i, rows, cols, grid, face_axes):
    """Direction (before the orientation) and solid angle of texel (j, i) of cube face ``face``."""
    s = cols[i, 0]
    t = rows[j, 0]
    inv = grid[j, i, 0]
    dx = (face_axes[face, 0, 0] + s * face_axes[face, 1, 0] + t * face_axes[face, 2, 0]) * inv
    dy = (face_axes[face, 0, 1] + s * face_axes[face, 1, 1] + t * face_axes[face, 2, 1]) * inv
    dz = (face_axes[face, 0, 2] + s * face_axes[face, 1, 2] + t * face_axes[face, 2, 2]) * inv
    return dx, dy, dz, grid[j, i, 1]


@njit(inline="always", **JIT)
def _turned(transform, dx, dy, dz):
    """transform (3, 3) applied to the direction."""
    return (
        transform[0, 0] * dx + transform[0, 1] * dy + transform[0, 2] * dz,
        transform[1, 0] * dx + transform[1, 1] * dy + transform[1, 2] * dz,
        transform[2, 0] * dx + transform[2, 1] * dy + transform[2, 2] * dz,
    )


@njit(inline="always", **JIT)
def _face_of(dx, dy, dz):
    """Cube face of a direction: the major axis, ties to the lower face index."""
    ax = abs(dx)
    ay = abs(dy)
    az = abs(dz)
    if ax >= ay and ax >= az:
        return 0 if dx >= 0.0 else 1
    if ay >= az:
        return 2 if dy >= 0.0 else 3
    return 4 if dz >= 0.0 else 5


@njit(**JIT)
def texel_faces_rows(code, width, rows, cols, grid, face_axes, transform, out, row0, row1):
    """The face of every texel of storage rows row0 .. row1 - 1 (texels r width .. (r + 1) width - 1)
    into out (K,) uint8; NO_FACE for texels without solid angle.

    The layout's branch is taken once per row, outside the texel loop (inside it, the loop ran
    25 times slower: numba / LLVM neither vectorized it nor kept it lean)."""
    for r in range(row0, row1):
        base = r * width
        if code == LATLONG:
            for i in range(width):
                dx, dy, dz, o = _latlong_texel(r, i, rows, cols)
                dx, dy, dz = _turned(transform, dx, dy, dz)
                out[base + i] = _face_of(dx, dy, dz) if o > 0.0 else NO_FACE
        elif code == CUBE:
            face = r // width
            j = r - face * width
            for i in range(width):
                dx, dy, dz, o = _cube_texel(face, j, i, rows, cols, grid, face_axes)
                dx, dy, dz = _turned(transform, dx, dy, dz)
                out[base + i] = _face_of(dx, dy, dz) if o > 0.0 else NO_FACE
        else:
            for i in range(width):
                dx, dy, dz = _turned(transform, grid[r, i, 0], grid[r, i, 1], grid[r, i, 2])
                out[base + i] = _face_of(dx, dy, dz) if grid[r, i, 3] > 0.0 else NO_FACE


@njit(cache=True, nogil=True)
def luminance_rows(pixels, weights, out, row0, row1):
    """out[k] = (R w0 + G w1) + B w2 in float32 for texels k of rows row0 .. row1 - 1 of 1024
    (pixels (K, 3) float32, weights (3,) float32): cubemap.luminance's sum, in its order and
    without contraction (no fastmath), and without its temporaries."""
    count = pixels.shape[0]
    for r in range(row0, row1):
        for k in range(r * 1024, min((r + 1) * 1024, count)):
            out[k] = pixels[k, 0] * weights[0] + pixels[k, 1] * weights[1] + pixels[k, 2] * weights[2]


@njit(**JIT)
def texel_geometry(code, width, rows, cols, grid, face_axes, transform, texels, first, end, out):
    """Turned unit centre directions and solid angles of the flat texel indices texels[first:end]
    (int32) into out[:end - first] (float64 (dx, dy, dz, Omega) rows). Texels of one storage row
    after another are the fast case (one division per row); any order works. The layout's branch
    is outside the texel loop (see texel_faces_rows)."""
    row_start = 0
    row_end = 0
    face = 0
    j = 0
    count = end - first
    if code == LATLONG:
        for q in range(count):
            k = texels[first + q]
            if k >= row_end or k < row_start:
                j = k // width
                row_start = j * width
                row_end = row_start + width
            dx, dy, dz, o = _latlong_texel(j, k - row_start, rows, cols)
            out[q, 0], out[q, 1], out[q, 2] = _turned(transform, dx, dy, dz)
            out[q, 3] = o
    elif code == CUBE:
        for q in range(count):
            k = texels[first + q]
            if k >= row_end or k < row_start:
                row = k // width
                row_start = row * width
                row_end = row_start + width
                face = row // width
                j = row - face * width
            dx, dy, dz, o = _cube_texel(face, j, k - row_start, rows, cols, grid, face_axes)
            out[q, 0], out[q, 1], out[q, 2] = _turned(transform, dx, dy, dz)
            out[q, 3] = o
    else:
        for q in range(count):
            k = texels[first + q]
            if k >= row_end or k < row_start:
                j = k // width
                row_start = j * width
                row_end = row_start + width
            i = k - row_start
            out[q, 0], out[q, 1], out[q, 2] = _turned(transform, grid[j, i, 0], grid[j, i, 1], grid[j, i, 2])
            out[q, 3] = grid[j, i, 3]


@njit(**JIT)
def sort_by_face(faces, order, starts):
    """Counting sort of the texels by face, input order kept within a face: order (K',) int32 the
    texel indices (NO_FACE texels left out), starts (7,) int64 face f's at starts[f] .. starts[f+1]."""
    counts = np.zeros(7, dtype=np.int64)
    for k in range(faces.shape[0]):
        if faces[k] != NO_FACE:
            counts[faces[k] + 1] += 1
    for f in range(6):
        counts[f + 1] += counts[f]
    for f in range(7):
        starts[f] = counts[f]
    for k in range(faces.shape[0]):
        f = faces[k]
        if f != NO_FACE:
            order[counts[f]] = k
            counts[f] += 1


@njit(inline="always", **JIT)
def _walk(edges, nb, b, x):
    """The cell b' of increasing boundaries edges[:nb + 1] holding x, searched from cell b
    (consecutive texels lie in the same or a nearby cell); clamped to 0 .. nb - 1."""
    while b > 0 and x < edges[b]:
        b -= 1
    while b < nb - 1 and x >= edges[b + 1]:
        b += 1
    return b


@njit(inline="always", **JIT)
def _face_point(face_axes, f, dx, dy, dz):
    """Face coordinates (s, t) of a direction on face f (its major axis)."""
    major = dx * face_axes[f, 0, 0] + dy * face_axes[f, 0, 1] + dz * face_axes[f, 0, 2]
    s = (dx * face_axes[f, 1, 0] + dy * face_axes[f, 1, 1] + dz * face_axes[f, 1, 2]) / major
    t = (dx * face_axes[f, 2, 0] + dy * face_axes[f, 2, 1] + dz * face_axes[f, 2, 2]) / major
    return s, t


@njit(**JIT)
def bin_faces_rows(pixels, geometry, located, bright, weights, sets, irradiance, sh, totals, row0, row1):
    """One pass over the texels of faces row0 .. row1 - 1 (a row is a face), in input order.

    pixels (K, 3) float32 radiance; geometry = (code, width, rows, cols, grid, face_axes,
    transform), the texel geometry (texel_geometry); located = (order, starts), the texels by face
    (sort_by_face). bright = (bright_k, bright_scale, bright_starts): the clamped rest of texel k
    is its radiance times bright_scale[p] where bright_k[p] == k (face f's bright texels at
    bright_starts[f] .. bright_starts[f + 1], increasing k), else its radiance. Per texel (float64):

    * every block set t of sets = (set_edges, set_nb, set_offsets, set_out) (equal-angle
      boundaries set_edges[t, :set_nb[t] + 1]): the RAW_FIELDS sums of the rest, with luminance
      weights (max(Y, 0) + delta) Omega, Y = luma . rest (weights = (luma, delta)), into
      set_out[set_offsets[t] + ((f nb + row) nb + column) RAW_FIELDS ...];
    * irradiance = (irr_size, irr_out): the irradiance grid (irr_size x irr_size regular cells per
      face, 0: none), the IRRADIANCE_FIELDS moments of the rest into irr_out (6 irr_size^2
      IRRADIANCE_FIELDS,);
    * sh = (powers, sh_out): the moments of the full radiance for the SH projection, L_c Omega
      x^a y^b z^c for the exponents powers (P, 3) int64 (P = 0: none), into sh_out (6, P, 3);
    * totals (6, 4): sum L_c Omega (full radiance) and sum Omega.
    """
    code, width, rows, cols, grid, face_axes, transform = geometry
    order, starts = located
    bright_starts = bright[2]
    powers = sh[0]
    sets_count = sets[1].shape[0]
    degree = 0
    for kk in range(powers.shape[0]):
        degree = max(degree, powers[kk, 0] + powers[kk, 1] + powers[kk, 2])
    xp = np.ones((degree + 1, CHUNK))  # the chunk's direction components to the powers 0 .. degree
    yp = np.ones((degree + 1, CHUNK))
    zp = np.ones((degree + 1, CHUNK))
    energy = np.empty((3, CHUNK), dtype=np.float64)  # L_c Omega of the full radiance
    cell_i = np.zeros(sets_count, dtype=np.int64)
    cell_j = np.zeros(sets_count, dtype=np.int64)
    texel = np.empty((CHUNK, 4), dtype=np.float64)
    fields = np.empty((CHUNK, RAW_FIELDS), dtype=np.float64)  # each texel's sums, once for every set
    points = np.empty((CHUNK, 2), dtype=np.float64)  # each texel's face coordinates (s, t)
    for f in range(row0, row1):
        p = bright_starts[f]
        for q0 in range(starts[f], starts[f + 1], CHUNK):
            q1 = min(q0 + CHUNK, starts[f + 1])
            texel_geometry(code, width, rows, cols, grid, face_axes, transform, order, q0, q1, texel)
            p = _chunk_texels(
                pixels,
                order,
                q0,
                q1,
                f,
                face_axes,
                bright,
                p,
                weights,
                sets_count,
                irradiance,
                texel,
                energy,
                points,
                fields,
            )
            count = q1 - q0
            _add_totals(texel, energy, count, f, totals)
            _add_sh_moments(texel, energy, count, f, sh, degree, xp, yp, zp)
            _add_to_sets(points, fields, count, f, sets, cell_i, cell_j)


@njit(inline="always", **JIT)
def _chunk_texels(
    pixels, order, q0, q1, f, face_axes, bright, p, weights, sets_count, irradiance, texel, energy, points, fields
):
    """The texels order[q0:q1] of face f (their geometry in texel (CHUNK, 4)): L_c Omega of the full
    radiance into energy (3, CHUNK), face coordinates into points (CHUNK, 2), the irradiance
    moments of the rest into the grid, and (when there are block sets) the RAW_FIELDS sums of the
    rest into fields (CHUNK, RAW_FIELDS). p: face f's next bright texel; returns the one after the
    chunk's."""
    bright_k, bright_scale, bright_starts = bright
    luma, delta = weights
    irr_size, irr_out = irradiance
    p_end = bright_starts[f + 1]
    for g in range(q1 - q0):
        k = order[q0 + g]
        dx = texel[g, 0]
        dy = texel[g, 1]
        dz = texel[g, 2]
        o = texel[g, 3]
        r32 = pixels[k, 0]
        g32 = pixels[k, 1]
        b32 = pixels[k, 2]
        l0 = np.float64(r32) * o
        l1 = np.float64(g32) * o
        l2 = np.float64(b32) * o
        energy[0, g] = l0
        energy[1, g] = l1
        energy[2, g] = l2
        if p < p_end and bright_k[p] == k:  # the clamped rest (float32, as the split computed it)
            scale = bright_scale[p]
            p += 1
            l0 = np.float64(r32 * scale) * o
            l1 = np.float64(g32 * scale) * o
            l2 = np.float64(b32 * scale) * o
        s, t = _face_point(face_axes, f, dx, dy, dz)
        points[g, 0] = s
        points[g, 1] = t
        if irr_size > 0:
            _add_irradiance(irr_out, irr_size, f, s, t, l0, l1, l2, dx, dy, dz)
        if sets_count > 0:
            y = max(luma[0] * l0 + luma[1] * l1 + luma[2] * l2, 0.0) + delta * o
            _raw_fields(fields[g], y, l0, l1, l2, o, dx, dy, dz)
    return p


@njit(inline="always", **JIT)
def _add_irradiance(irr_out, irr_size, f, s, t, l0, l1, l2, dx, dy, dz):
    """Add one texel's irradiance moments L_c Omega d (rest) to its cell of the irradiance grid."""
    ii = min(max(int((s + 1.0) * 0.5 * irr_size), 0), irr_size - 1)
    jj = min(max(int((t + 1.0) * 0.5 * irr_size), 0), irr_size - 1)
    base = ((f * irr_size + jj) * irr_size + ii) * IRRADIANCE_FIELDS
    irr_out[base + 0] += l0 * dx
    irr_out[base + 1] += l0 * dy
    irr_out[base + 2] += l0 * dz
    irr_out[base + 3] += l1 * dx
    irr_out[base + 4] += l1 * dy
    irr_out[base + 5] += l1 * dz
    irr_out[base + 6] += l2 * dx
    irr_out[base + 7] += l2 * dy
    irr_out[base + 8] += l2 * dz


@njit(inline="always", **JIT)
def _raw_fields(v, y, l0, l1, l2, o, dx, dy, dz):
    """One texel's RAW_FIELDS sums into v: luminance weight y, energies L_c Omega (rest), solid
    angle o, direction d."""
    v[0] = y
    v[1] = l0
    v[2] = l1
    v[3] = l2
    v[4] = o
    v[5] = y * dx
    v[6] = y * dy
    v[7] = y * dz
    v[8] = y * dx * dx
    v[9] = y * dy * dy
    v[10] = y * dz * dz
    v[11] = y * dx * dy
    v[12] = y * dx * dz
    v[13] = y * dy * dz
    v[14] = l0 * dx
    v[15] = l0 * dy
    v[16] = l0 * dz
    v[17] = l1 * dx
    v[18] = l1 * dy
    v[19] = l1 * dz
    v[20] = l2 * dx
    v[21] = l2 * dy
    v[22] = l2 * dz
    v[23] = o * dx
    v[24] = o * dy
    v[25] = o * dz
    v[26] = o * dx * dx
    v[27] = o * dy * dy
    v[28] = o * dz * dz
    v[29] = o * dx * dy
    v[30] = o * dx * dz
    v[31] = o * dy * dz


@njit(inline="always", **JIT)
def _add_totals(texel, energy, count, f, totals):
    """Add a chunk's sum L_c Omega and sum Omega to totals[f] (plain loops over it: vectorized, in
    a fixed order)."""
    for c in range(3):
        acc = 0.0
        for g in range(count):
            acc += energy[c, g]
        totals[f, c] += acc
    acc = 0.0
    for g in range(count):
        acc += texel[g, 3]
    totals[f, 3] += acc


@njit(inline="always", **JIT)
def _add_sh_moments(texel, energy, count, f, sh, degree, xp, yp, zp):
    """Add a chunk's SH moments L_c Omega x^a y^b z^c (a + b + c <= the SH order, see
    texels.sh_powers) to sh_out[f]: the powers of the directions by plain loops into xp, yp, zp
    (degree + 1, CHUNK), then one loop over the chunk per monomial (vectorized, fixed order)."""
    powers, sh_out = sh
    if powers.shape[0] == 0:
        return
    for a in range(1, degree + 1):
        for g in range(count):
            xp[a, g] = xp[a - 1, g] * texel[g, 0]
            yp[a, g] = yp[a - 1, g] * texel[g, 1]
            zp[a, g] = zp[a - 1, g] * texel[g, 2]
    for kk in range(powers.shape[0]):
        xa = xp[powers[kk, 0]]
        yb = yp[powers[kk, 1]]
        zc = zp[powers[kk, 2]]
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        for g in range(count):
            m = xa[g] * yb[g] * zc[g]
            a0 += m * energy[0, g]
            a1 += m * energy[1, g]
            a2 += m * energy[2, g]
        sh_out[f, kk, 0] += a0
        sh_out[f, kk, 1] += a1
        sh_out[f, kk, 2] += a2


@njit(inline="always", **JIT)
def _add_to_sets(points, fields, count, f, sets, cell_i, cell_j):
    """Add a chunk's RAW_FIELDS sums to the cells of every block set: a set at a time over the chunk
    (its boundaries and offset at hand), each texel's cell found by walking from the previous
    texel's (cell_i, cell_j (sets,) int64 carry it from chunk to chunk)."""
    set_edges, set_nb, set_offsets, set_out = sets
    for ts in range(set_nb.shape[0]):
        nb = set_nb[ts]
        offset = set_offsets[ts]
        edges = set_edges[ts]
        bi = cell_i[ts]
        bj = cell_j[ts]
        for g in range(count):
            bi = _walk(edges, nb, bi, points[g, 0])
            bj = _walk(edges, nb, bj, points[g, 1])
            base = np.uint64(offset + ((f * nb + bj) * nb + bi) * RAW_FIELDS)
            row = fields[g]
            for c in range(np.uint64(RAW_FIELDS)):  # unsigned: no wraparound test, so LLVM vectorizes
                set_out[base + c] += row[c]
        cell_i[ts] = bi
        cell_j[ts] = bj


@njit(**JIT)
def point_cells_rows(code, width, rows, cols, grid, face_axes, transform, order, starts, edges, cell_of, row0, row1):
    """The cell (f nb + row) nb + column of the equal-angle grid ``edges`` (nb + 1) holding each
    texel of faces row0 .. row1 - 1, into cell_of (K',) int64, aligned with ``order``."""
    bi = 0
    bj = 0
    nb = edges.shape[0] - 1
    geometry = np.empty((CHUNK, 4), dtype=np.float64)
    for f in range(row0, row1):
        for q in range(starts[f], starts[f + 1]):
            g = (q - starts[f]) % CHUNK
            if g == 0:
                texel_geometry(
                    code,
                    width,
                    rows,
                    cols,
                    grid,
                    face_axes,
                    transform,
                    order,
                    q,
                    min(q + CHUNK, starts[f + 1]),
                    geometry,
                )
            s, t = _face_point(face_axes, f, geometry[g, 0], geometry[g, 1], geometry[g, 2])
            bi = _walk(edges, nb, bi, s)
            bj = _walk(edges, nb, bj, t)
            cell_of[q] = (f * nb + bj) * nb + bi


@njit(**JIT)
def stable_ranks(keys, starts, rank):
    """rank[i] = the position of item i when the items are ordered by keys (K',) int64, ties in
    item order: starts (C + 1,) int64 the first position of each key (the cumulative counts).
    The ranks of a stable argsort, by one counting pass."""
    nxt = starts[:-1].copy()
    for i in range(keys.shape[0]):
        k = keys[i]
        rank[i] = nxt[k]
        nxt[k] += 1


@njit(**JIT)
def point_taps_fill(
    pixels,
    code,
    width,
    rows,
    cols,
    grid,
    face_axes,
    transform,
    order,
    starts,
    bright_k,
    bright_scale,
    bright_starts,
    rank,
    taps,
):
    """Point tap records of texels: texel order[q] into taps[rank[q]] (TAP_FIELDS float32; energy
    L_c Omega of the clamped rest (bright texels scaled as in bin_faces_rows), the unit centre
    direction, solid angle A = Omega, no moments)."""
    geometry = np.empty((CHUNK, 4), dtype=np.float64)
    for f in range(6):
        p = bright_starts[f]
        p_end = bright_starts[f + 1]
        for q in range(starts[f], starts[f + 1]):
            g = (q - starts[f]) % CHUNK
            if g == 0:
                texel_geometry(
                    code,
                    width,
                    rows,
                    cols,
                    grid,
                    face_axes,
                    transform,
                    order,
                    q,
                    min(q + CHUNK, starts[f + 1]),
                    geometry,
                )
            k = order[q]
            scale = np.float32(1.0)
            if p < p_end and bright_k[p] == k:
                scale = bright_scale[p]
                p += 1
            o = geometry[g, 3]
            tp = taps[rank[q]]
            tp[0] = np.float64(pixels[k, 0] * scale) * o
            tp[1] = np.float64(pixels[k, 1] * scale) * o
            tp[2] = np.float64(pixels[k, 2] * scale) * o
            tp[3] = geometry[g, 0]
            tp[4] = geometry[g, 1]
            tp[5] = geometry[g, 2]
            for c in range(6, TAP_FIELDS):
                tp[c] = 0.0
            tp[22] = o


@njit(**JIT)
def cut_rows(units, firsts, sizes, offsets, out, row0, row1):
    """The cells of coarser grids from the raw sums of a finer one, faces row0 .. row1 - 1:
    units (6, g, g RAW_FIELDS) float64 (unit i's sums at i RAW_FIELDS), firsts (T, g) int64 the
    coarse cell holding each unit row / column, sizes (T,) their cells per side, out
    (offsets[-1],) float64 with target t's (6, n, n, RAW_FIELDS) sums at offsets[t]. Unit by
    unit in row order (each coarse cell summed in a fixed order), each unit's RAW_FIELDS sums in
    one loop with unsigned indices, which LLVM vectorizes."""
    g = units.shape[1]
    fields = np.uint64(RAW_FIELDS)
    for f in range(row0, row1):
        for j in range(g):
            src = units[f, j]
            for t in range(sizes.shape[0]):
                n = sizes[t]
                base = offsets[t] + (f * n + firsts[t, j]) * n * RAW_FIELDS
                for i in range(g):
                    d = np.uint64(base + firsts[t, i] * RAW_FIELDS)
                    p = np.uint64(i * RAW_FIELDS)
                    for c in range(fields):
                        out[d + c] += src[p + c]


@njit(inline="always", **JIT)
def _tap_of(r, tp):
    """The tap record tp (TAP_FIELDS,) float32 of a cell's raw sums r (RAW_FIELDS,) float64 (W > 0)."""
    inv = 1.0 / r[0]
    mx = r[5] * inv
    my = r[6] * inv
    mz = r[7] * inv
    tp[0] = r[1]
    tp[1] = r[2]
    tp[2] = r[3]
    tp[3] = mx
    tp[4] = my
    tp[5] = mz
    tp[6] = max(1.0 - (mx * mx + my * my + mz * mz), 0.0)
    tp[7] = max(r[8] * inv - mx * mx, 0.0)
    tp[8] = max(r[9] * inv - my * my, 0.0)
    tp[9] = max(r[10] * inv - mz * mz, 0.0)
    tp[10] = r[11] * inv - mx * my
    tp[11] = r[12] * inv - mx * mz
    tp[12] = r[13] * inv - my * mz
    for c in range(3):
        tp[13 + 3 * c] = r[14 + 3 * c] - r[1 + c] * mx
        tp[14 + 3 * c] = r[15 + 3 * c] - r[1 + c] * my
        tp[15 + 3 * c] = r[16 + 3 * c] - r[1 + c] * mz
    tp[22] = r[4]
    tp[23] = r[23] - r[4] * mx
    tp[24] = r[24] - r[4] * my
    tp[25] = r[25] - r[4] * mz
    # the solid angle's second moment about m: S_A / A - (P_A m^T + m P_A^T) / A + m m^T
    ia = 1.0 / r[4]
    px = r[23] * ia
    py = r[24] * ia
    pz = r[25] * ia
    tp[26] = max(r[26] * ia - 2.0 * px * mx + mx * mx, 0.0)
    tp[27] = max(r[27] * ia - 2.0 * py * my + my * my, 0.0)
    tp[28] = max(r[28] * ia - 2.0 * pz * mz + mz * mz, 0.0)
    tp[29] = r[29] * ia - px * my - mx * py + mx * my
    tp[30] = r[30] * ia - px * mz - mx * pz + mx * mz
    tp[31] = r[31] * ia - py * mz - my * pz + my * mz


@njit(inline="always", **JIT)
def _block(fine, f, j, i, limit, sums):
    """Block (f, j, i) of a grid of b x b blocks per face from its four quarters in ``fine``
    (6, 2 b, 2 b, RAW_FIELDS): its raw sums into ``sums`` and (split, quarters): split when it
    holds texels in more than one quarter and its luminance-weighted mean direction lies more
    than sqrt(limit) from its solid-angle-weighted one; quarters: how many hold texels."""
    for c in range(RAW_FIELDS):
        sums[c] = 0.0
    quarters = 0
    for dj in range(2):
        for di in range(2):
            r = fine[f, 2 * j + dj, 2 * i + di]
            if r[0] > 0.0:
                quarters += 1
                for c in range(RAW_FIELDS):
                    sums[c] += r[c]
    if quarters < 2:
        return False, quarters
    iw = 1.0 / sums[0]
    ia = 1.0 / sums[4]
    dx = sums[5] * iw - sums[23] * ia
    dy = sums[6] * iw - sums[24] * ia
    dz = sums[7] * iw - sums[25] * ia
    return dx * dx + dy * dy + dz * dz > limit, quarters


@njit(**JIT)
def block_counts_rows(fine, limit, counts, row0, row1):
    """Tap records per block (0, 1, or its quarters holding texels when it is split, see _block)
    into counts (6 b^2,) int64, block rows row0 .. row1 - 1 (row = face b + j)."""
    b = fine.shape[1] // 2
    sums = np.empty(RAW_FIELDS, dtype=np.float64)
    for fj in range(row0, row1):
        f = fj // b
        j = fj % b
        for i in range(b):
            split, quarters = _block(fine, f, j, i, limit, sums)
            counts[(f * b + j) * b + i] = quarters if split else min(quarters, 1)


@njit(**JIT)
def block_taps_rows(fine, limit, starts, taps, row0, row1):
    """The tap records of the blocks of rows row0 .. row1 - 1: block c's at taps[starts[c]:starts[c + 1]]
    (its own record, or those of its quarters holding texels in (row, column) order when split)."""
    b = fine.shape[1] // 2
    sums = np.empty(RAW_FIELDS, dtype=np.float64)
    for fj in range(row0, row1):
        f = fj // b
        j = fj % b
        for i in range(b):
            split, quarters = _block(fine, f, j, i, limit, sums)
            k = starts[(f * b + j) * b + i]
            if split:
                for dj in range(2):
                    for di in range(2):
                        r = fine[f, 2 * j + dj, 2 * i + di]
                        if r[0] > 0.0:
                            _tap_of(r, taps[k])
                            k += 1
            elif quarters > 0:
                _tap_of(sums, taps[k])
