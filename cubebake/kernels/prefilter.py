"""numba kernels of the prefiltered specular chain: moment blocks and the lobe convolution.

The integral
------------
Level m of the chain is the normalized-lobe convolution of the source cube (cubebake.lobes):

    out(R) = (e + 1) / (2 pi) * sum_j L_j Omega_j max(R . d_j, 0) ** e                     (1)

over every source texel j (centre direction d_j, exact solid angle Omega_j). The analytic factor
(e + 1) / (2 pi) = 1 / integral(max(R.l, 0)^e d omega) replaces a running weight sum.

Moment blocks
-------------
A block B is a set of source texels (every texel in exactly one block, so (1) is an exact sum
over blocks: :func:`split_source`, :func:`split_raw`). With luminance weights
w_j = (max(Y_j, 0) + delta) Omega_j it keeps

    E_c   = sum_B L_jc Omega_j                      energy per channel, exact
    m     = sum_B w_j d_j / W,   W = sum_B w_j       mean direction (|m| <= 1, not renormalized)
    Sigma = sum_B w_j (d_j - m)(d_j - m)^T / W      covariance of the directions
    o_c   = sum_B L_jc Omega_j (d_j - m)            per-channel offset (0 for a block of one colour)

and (1) restricted to B is approximated by the expansion of h(x) = x^e about x = R . m. Channel
c's sum has first moment R . o_c and (for the luminance, used for every channel) variance
R^T Sigma R about R . m, so

    sum_B L_jc Omega_j (R . d_j)^e ~ E_c h(x) + h'(x) R . o_c + 1/2 E_c h''(x) R^T Sigma R
        = E_c x^e [1 + q] + e x^(e-1) R . o_c,   q = e (e - 1) / 2 * R^T Sigma R / x^2,   x = R . m   (2)

which is exact for a single texel (Sigma = 0, o_c = 0, m = d_j). The kernels use 1 + q (1 + K q)
for 1 + q, the next term of the block's moment generating function (SPREAD_QUADRATIC).
Luminance-weighted means put a block holding a sun at the sun (a geometric centre was tens of
percent off next to it); the o_c term keeps chromatic gradients right (without it a blue sky
gradient was 5% off at block width sigma).

Taps and bounds
---------------
Taps with R . m below cos_cut = cutoff ** (1 / e) are dropped (the lobe is below ``cutoff`` of its
peak there). Output texels are filtered in tiles of TILE_X x TILE_Y neighbours (one SIMD lane each)
sharing one bounding cone: axis a (mean of the tile's directions), half-angle
theta_cut + tile radius. On each face c + s u + t v the cone (a . p)^2 >= k^2 |p|^2 (k = cos of
the half-angle), where it lies in front of the face, is an ellipse whose t- and s-ranges are the
zeros of the discriminants of that quadratic (:func:`_ellipse_range`). The blocks of a face form
a grid (rows and columns between ``edges``); a tile reads the rows and columns whose blocks
(widened by ``margin``: tap means lie that close to their block) meet those ranges, and trims
the ends of each row to the taps whose mean lies in the cone (per-row exact column bounds, two
square roots and binary searches per row, cost more than the trimming they saved). Where the
cone reaches the face's horizon the bounds fall back to whole rows; the per-lane test R . m >= cos_cut
decides in every case.

Fast pow
--------
Per tap, y = 1 - R . m is computed without cancellation as (|R - m|^2 + mu) / 2 for unit R, with
mu = 1 - |m|^2 taken from the float64 mean (0 for source texels): float32 is then accurate near
the peak, where the lobe of e = 2048 would turn the 1e-7 rounding of |R| and |m| into 2e-4.
Then x^e = exp(e ln(1 - y)) (as x^(e-2) x^2 where the moment terms are used, see
:func:`_series_lanes`) with ln(1 - y) by its Taylor polynomial (sharp lobes, SHORT_SERIES_ERROR),
as -2 atanh(y / (2 - y)) by the odd series (y <= 0.6), or as 8 ln(x^(1/8)) (wide lobes), and
exp(z) = p(z / 16)^16 (p(z / 64)^64 for wide lobes) with p the degree-6 Taylor polynomial, z in
[ln cutoff, 0]: relative error 7e-5 / 5040 x 16 ~ 1e-3 at the cutoff itself (|z / 16| <= 0.86),
below 1e-7 wherever the lobe is above 1e-2 of its peak, so below 1e-8 of the peak everywhere. Wide lobes reach the horizon, where (2) is singular for e < 2:
see :func:`_wide_lanes`.

Arrays: faces (6, N, N, 3) float32 linear radiance; taps (6 B^2, TAP_FIELDS) float32; raw
sums (6, B, B, RAW_FIELDS) float64; outputs (6, n, n, 3) float32.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._config import JIT
from ._threads import run_rows

# The lane loops divide; numba's default Python error model checks every float division for
# zero, which keeps LLVM from vectorizing them. The divisors here are bounded away from 0.
LANE_JIT = dict(JIT, error_model="numpy")
# The lane bodies (_series_lanes, _wide_lanes, _pow_unit) are plain functions, not numba-inlined:
# LLVM inlines them into _run_taps's loops all the same (same speed measured), where numba's
# inline="always" re-typed each of their six call sites and cost ~2-3 s of the cold compile.

TILE_X = 4
TILE_Y = 4
LANES = TILE_X * TILE_Y  # 16 float32 lanes: two AVX2 registers per quantity, fully unrolled (8 lanes: ~12% slower)
TAP_FIELDS = 24
"""Tap record, float32: E0 E1 E2 | mx my mz | mu = 1 - |m|^2 | Sxx Syy Szz Sxy Sxz Syz |
o0 (3) o1 (3) o2 (3) per-channel energy-weighted offsets sum L_c Omega (d - m) | 2 x pad."""
RAW_FIELDS = 22
"""Raw block sums, float64: W | E0 E1 E2 | W m (3) | W d d^T (6: xx yy zz xy xz yz) | P_c = sum L_c Omega d (9)."""

FAST_LOG_MAX_Y = 0.6
"""The atanh series of ln(1 - y) is used while 1 - cos_cut <= this; wider lobes use the x^(1/8) form."""

SHORT_SERIES_ERROR = 1e-4
"""... and the Taylor polynomial of degree 6 of ln(1 - y) (no division) where its relative error
at the cutoff, e y^7 / (7 (1 - y)) at y = 1 - cos_cut, is at most this (:func:`_short_series`):
e >= 66 at the cutoff 1e-6, e >= 54 at 1e-5. The error is largest at the cutoff, where a tap
weighs the cutoff times its peak, and falls as y^7 towards the peak. A texel whose value is mostly
such fringe taps (dark, beside a sun) errs by about a tenth of it: 9e-4 at the cutoff gave 1.1e-4
in an ``exact`` test."""

_FACE_HALF_ANGLE = 0.9553166181245093  # acos(1 / sqrt 3): every direction of a face is this close to its axis

# lane buffer fields (each LANES wide): direction, R R^T products, three row accumulators
_RX, _RY, _RZ, _PXX, _PYY, _PZZ, _PXY, _PXZ, _PYZ, _A0, _A1, _A2 = range(12)
_LANE_FIELDS = 12

SPREAD_QUADRATIC = 0.15
"""Coefficient K of the spread factor 1 + q (1 + K q), q = e (e - 1) / 2 R^T Sigma R / x^2, of (2).

For a sharp lobe x^e ~ exp(-e y) (y = 1 - x, linear in the direction), a block contributes
exp(-e y0) E[exp(-e (Y - y0))]: the moment generating function of the block's spread of Y, whose
expansion 1 + q + c4 q^2 + ... has c4 = 1/2 for a Gaussian spread, 3/10 for a uniform one (a
square block seen along an axis) and less for a triangular one (along a diagonal); the second-order
expansion (2) stops at 1 + q. Measured on rooitou_park at 256 faces (bench/bench_prefilter.py,
blocks of 0.8 sigma), K = 0, 0.1, 0.15, 0.2, 0.3, 0.5 gave a worst-level RMS of 6.4, 3.5, 3.1,
4.5, 8.3, 17 x 1e-4: photographed blocks are flatter than uniform on average."""

FLUSH_TAPS = 64
"""The float32 lane sums go into the float64 tile sums after the first row that brings them to
this many taps (and at the end): a float32 sum of ~64 terms keeps about 8 sqrt(64) = 64 ulps
(4e-6) at worst, 5e-7 typically; flushes every 32 taps cost 5% more, a flush per short row ~10%."""


def taps_from_raw(raw, taps):
    """Fill tap records taps (6 n^2, TAP_FIELDS) float32 from raw sums (6, n, n, RAW_FIELDS)."""
    run_rows(taps_from_raw_rows, 6 * raw.shape[1], raw, taps, min_rows=16)


@njit(**JIT)
def taps_from_raw_rows(raw, taps, row0, row1):
    """taps_from_raw for face rows row0 .. row1 - 1 (row = face n + j)."""
    n = raw.shape[1]
    for fj in range(row0, row1):
        f = fj // n
        j = fj % n
        for i in range(n):
            r = raw[f, j, i]
            inv = 1.0 / r[0]
            mx = r[4] * inv
            my = r[5] * inv
            mz = r[6] * inv
            tp = taps[(f * n + j) * n + i]
            tp[0] = r[1]
            tp[1] = r[2]
            tp[2] = r[3]
            tp[3] = mx
            tp[4] = my
            tp[5] = mz
            tp[6] = max(1.0 - (mx * mx + my * my + mz * mz), 0.0)
            tp[7] = max(r[7] * inv - mx * mx, 0.0)
            tp[8] = max(r[8] * inv - my * my, 0.0)
            tp[9] = max(r[9] * inv - mz * mz, 0.0)
            tp[10] = r[10] * inv - mx * my
            tp[11] = r[11] * inv - mx * mz
            tp[12] = r[12] * inv - my * mz
            for c in range(3):
                tp[13 + 3 * c] = r[13 + 3 * c] - r[1 + c] * mx
                tp[14 + 3 * c] = r[14 + 3 * c] - r[1 + c] * my
                tp[15 + 3 * c] = r[15 + 3 * c] - r[1 + c] * mz


def taps_from_source(faces, face_axes, omega, taps):
    """Fill tap records taps (6 N^2, TAP_FIELDS) float32 of the source itself (see taps_from_source_rows)."""
    run_rows(taps_from_source_rows, 6 * faces.shape[1], faces, face_axes, omega, taps, min_rows=16)


@njit(inline="always", **JIT)
def _unit_direction(face_axes, f, s, t):
    """The unit direction of face point c_f + s u_f + t v_f (face coordinates s, t)."""
    dx = face_axes[f, 0, 0] + s * face_axes[f, 1, 0] + t * face_axes[f, 2, 0]
    dy = face_axes[f, 0, 1] + s * face_axes[f, 1, 1] + t * face_axes[f, 2, 1]
    dz = face_axes[f, 0, 2] + s * face_axes[f, 1, 2] + t * face_axes[f, 2, 2]
    r = 1.0 / math.sqrt(dx * dx + dy * dy + dz * dz)
    return dx * r, dy * r, dz * r


@njit(**JIT)
def taps_from_source_rows(faces, face_axes, omega, taps, row0, row1):
    """Fill tap records taps (6 N^2, TAP_FIELDS) float32 of the source itself (pyramid level 0).

    Point taps at the texel centres: no covariance, no offsets, mu = 0 (a unit vector: the
    float32 rounding of |d| is not a shortening). Face rows row0 .. row1 - 1 (row = face N + j).
    """
    n = faces.shape[1]
    for fj in range(row0, row1):
        f = fj // n
        j = fj % n
        t = 2.0 * (j + 0.5) / n - 1.0
        for i in range(n):
            s = 2.0 * (i + 0.5) / n - 1.0
            dx, dy, dz = _unit_direction(face_axes, f, s, t)
            tp = taps[(f * n + j) * n + i]
            o = omega[j, i]
            tp[0] = np.float64(faces[f, j, i, 0]) * o
            tp[1] = np.float64(faces[f, j, i, 1]) * o
            tp[2] = np.float64(faces[f, j, i, 2]) * o
            tp[3] = dx
            tp[4] = dy
            tp[5] = dz
            for c in range(6, TAP_FIELDS):
                tp[c] = 0.0


def split_source(faces, face_axes, omega, luma, delta, targets):
    """Raw sums of blocks of source texels for several block sets: targets is a list of
    (first (N,) int64, nb); returns the list of raw sums (6, nb, nb, RAW_FIELDS) float64.

    Texel (j, i) of a face belongs to block (first[j], first[i]) of that face (first
    non-decreasing, values 0 .. nb - 1: the block whose rectangle holds the texel's centre), so
    the blocks' energies add up to the source's exactly. Each texel is a point at its centre, as
    in the texel-centre rule, with the luminance weight max(Y, 0) + delta (times its solid angle).
    faces (6, N, N, 3) float32; face_axes (6, 3, 3) float64; omega (N, N) float64 sr; luma (3,)
    luminance weights; delta > 0 weight floor. Faces on threads, each block summed in a fixed
    order (deterministic): along a texel row a block's run of texels is summed in ``run`` and
    added to the block when the run ends, texel row after texel row. Each texel's fields are
    computed once for every set: a third faster than a pass per set (4 sets of a 256-face source,
    one thread: 54 against 82 ms). A vectorized version took 50 ms but 2.2 s longer to compile
    cold, and the cold first bake has the tighter budget.
    """
    firsts, nbs, offsets, out = _block_sets(targets, faces.shape[1])
    run_rows(split_source_rows, 6, faces, face_axes, omega, luma, delta, firsts, nbs, offsets, out)
    return _block_set_sums(out, nbs, offsets)


def _block_sets(targets, n):
    """The block sets of split_source / split_raw_many for the kernels: firsts (T, n) int64 (the
    targets' first arrays), nbs (T,) int64, offsets (T + 1,) int64 and out (offsets[-1],) float64
    zeros, target t's raw sums (6, nb, nb, RAW_FIELDS) at offsets[t]."""
    firsts = np.empty((len(targets), n), dtype=np.int64)
    nbs = np.empty(len(targets), dtype=np.int64)
    offsets = np.zeros(len(targets) + 1, dtype=np.int64)
    for t, (first, nb) in enumerate(targets):
        firsts[t] = first
        nbs[t] = nb
        offsets[t + 1] = offsets[t] + 6 * nb * nb * RAW_FIELDS
    return firsts, nbs, offsets, np.zeros(offsets[-1], dtype=np.float64)


def _block_set_sums(out, nbs, offsets):
    """The list of raw sums (6, nb, nb, RAW_FIELDS) float64 (views of out) of _block_sets' targets."""
    return [out[offsets[t]:offsets[t + 1]].reshape(6, nbs[t], nbs[t], RAW_FIELDS) for t in range(len(nbs))]


@njit(**JIT)
def split_source_rows(faces, face_axes, omega, luma, delta, firsts, nbs, offsets, out, row0, row1):
    """split_source for faces row0 .. row1 - 1, into out (offsets[-1],) float64: target t's sums
    (6, nb, nb, RAW_FIELDS) at offsets[t]. Each texel's fields are computed once and added to
    the run of every target."""
    n = faces.shape[1]
    count = nbs.shape[0]
    v = np.empty(RAW_FIELDS, dtype=np.float64)
    run = np.zeros((count, RAW_FIELDS), dtype=np.float64)
    for f in range(row0, row1):
        for j in range(n):
            for i in range(n):
                _texel_raw(faces, face_axes, omega, luma, delta, f, j, i, v)
                for t in range(count):
                    for c in range(RAW_FIELDS):
                        run[t, c] += v[c]
                    b = firsts[t, i]
                    if i + 1 < n and firsts[t, i + 1] == b:
                        continue  # the run of block b goes on
                    nb = nbs[t]
                    base = offsets[t] + ((f * nb + firsts[t, j]) * nb + b) * RAW_FIELDS
                    for c in range(RAW_FIELDS):
                        out[base + c] += run[t, c]
                        run[t, c] = 0.0


@njit(inline="always", **JIT)
def _texel_raw(faces, face_axes, omega, luma, delta, f, j, i, v):
    """v (RAW_FIELDS,) = the raw sums of source texel (f, j, i) (see split_source)."""
    n = faces.shape[1]
    t = 2.0 * (j + 0.5) / n - 1.0
    s = 2.0 * (i + 0.5) / n - 1.0
    dx, dy, dz = _unit_direction(face_axes, f, s, t)
    o = omega[j, i]
    l0 = np.float64(faces[f, j, i, 0]) * o
    l1 = np.float64(faces[f, j, i, 1]) * o
    l2 = np.float64(faces[f, j, i, 2]) * o
    y = max(luma[0] * l0 + luma[1] * l1 + luma[2] * l2, 0.0) + delta * o
    v[0] = y
    v[1] = l0
    v[2] = l1
    v[3] = l2
    v[4] = y * dx
    v[5] = y * dy
    v[6] = y * dz
    v[7] = y * dx * dx
    v[8] = y * dy * dy
    v[9] = y * dz * dz
    v[10] = y * dx * dy
    v[11] = y * dx * dz
    v[12] = y * dy * dz
    v[13] = l0 * dx
    v[14] = l0 * dy
    v[15] = l0 * dz
    v[16] = l1 * dx
    v[17] = l1 * dy
    v[18] = l1 * dz
    v[19] = l2 * dx
    v[20] = l2 * dy
    v[21] = l2 * dz


def split_raw(raw, first, nb):
    """As split_source from the raw sums (6, n, n, RAW_FIELDS) of a pyramid level: unit (j, i) (a
    block of that level) belongs to block (first[j], first[i])."""
    return split_raw_many(raw, [(first, nb)])[0]


def split_raw_many(raw, targets):
    """split_raw for several block sets of one pyramid level in one pass over its raw sums (the
    pass is bound by memory: 69 MB of level-1 sums at 512 faces): targets is a list of
    (first (n,) int64, nb); returns the list of raw sums (6, nb, nb, RAW_FIELDS) float64."""
    n = raw.shape[1]
    firsts, nbs, offsets, out = _block_sets(targets, n)
    run_rows(split_raw_rows, 6, np.ascontiguousarray(raw).reshape(6, n, n * RAW_FIELDS), firsts, nbs, offsets, out)
    return _block_set_sums(out, nbs, offsets)


@njit(**LANE_JIT)
def split_raw_rows(raw, firsts, nbs, offsets, out, row0, row1):
    """split_raw_many for faces row0 .. row1 - 1 of raw (6, n, n RAW_FIELDS) float64 (unit i's
    sums at i RAW_FIELDS), into out (offsets[-1],) float64: target t's sums (6, nb, nb,
    RAW_FIELDS) at offsets[t].

    Each unit row of a face is read once and added into its block row of every target, unit by
    unit in column order (per block the same order as one add per unit, row by row), each unit's
    RAW_FIELDS sums in one loop with unsigned indices, which LLVM vectorizes (numba's
    negative-index wraparound keeps loops from vectorizing).
    """
    n = raw.shape[1]
    fields = np.uint64(RAW_FIELDS)
    for f in range(row0, row1):
        for j in range(n):
            src = raw[f, j]
            for t in range(nbs.shape[0]):
                nb = nbs[t]
                base = offsets[t] + (f * nb + firsts[t, j]) * nb * RAW_FIELDS
                for i in range(n):
                    d = np.uint64(base + firsts[t, i] * RAW_FIELDS)
                    p = np.uint64(i * RAW_FIELDS)
                    for c in range(fields):
                        out[d + c] += src[p + c]


_INTERPOLATE_RING = 8
"""Coarse rows interpolated along the row kept by interpolate_rows (at least the 2 apron points)."""


def interpolate_level(coarse, size, factor, apron, weights, add_to=None):
    """A level (6, size, size, 3) float32 from its values at every factor-th texel (see
    cubebake.prefilter._interpolate): coarse (6, m, m, 3) float32 at texels factor (q - apron) of
    each axis, q = 0 .. m - 1; weights (factor - 1, 2 apron) float64, row r - 1 for texel
    factor q + r from coarse samples q - apron + 1 .. q + apron. Along rows, then along columns
    (float64 sums, see interpolate_rows; each output row by one call).

    add_to: None, or a C-contiguous (6, size, size, 3) float32 array the level is added to (in
    float32, in place: the same values as ``add_to + level``), which is returned."""
    if weights.shape[1] > _INTERPOLATE_RING:
        raise ValueError(f"at most {_INTERPOLATE_RING} interpolation points, got {weights.shape[1]}")
    if add_to is None:
        out = np.empty((6, size, size, 3), dtype=np.float32)
    else:
        out = add_to
        if out.shape != (6, size, size, 3) or out.dtype != np.float32 or not out.flags.c_contiguous:
            raise ValueError(f"add_to must be a C-contiguous (6, {size}, {size}, 3) float32 array")
    m = coarse.shape[1]
    coarse = np.ascontiguousarray(coarse, dtype=np.float32).reshape(6, m, m * 3)
    run_rows(interpolate_rows, 6 * size, coarse, factor, apron, weights, add_to is not None,
             out.reshape(6, size, size * 3), min_rows=16)
    return out


@njit(**LANE_JIT)
def interpolate_rows(coarse, factor, apron, weights, add, out, row0, row1):
    """interpolate_level for output rows row0 .. row1 - 1 (row = face size + j), into out (added
    to it in float32 when ``add``): coarse (6, m, m 3) float32 and out (6, size, size 3) float32
    hold the levels' texels (i, channel c) at i 3 + c.

    Output row j reads the coarse rows q it needs (q = apron + j / factor when factor divides j,
    else j // factor + 1 .. j // factor + 2 apron), each interpolated along the row first into a
    ring of _INTERPOLATE_RING rows (size * 3,) float64 (a row is computed once per call, as the
    rows go by in order; rows (face, q) are the same whichever call computes them); then the
    column sum over them. The loops run over the contiguous texel-channel index i 3 + c, a
    phase of the row (texels i = r mod factor) at a time, with unsigned indices so that LLVM
    vectorizes them (numba's negative-index wraparound keeps loops from vectorizing).
    """
    m = coarse.shape[1]
    size = out.shape[1]
    points = weights.shape[1]
    width = size * 3
    ring = np.empty((_INTERPOLATE_RING, width), dtype=np.float64)
    held = np.empty(_INTERPOLATE_RING, dtype=np.int64)  # face m + q of the row in each ring slot
    for slot in range(_INTERPOLATE_RING):
        held[slot] = -1  # (a loop: np.full costs 0.3 s more to compile)
    phase = np.empty(width, dtype=np.float64)  # one phase of a row, then a column sum
    for fj in range(row0, row1):
        f = fj // size
        j = fj % size
        base = j // factor
        r = j - base * factor
        q_lo = apron + base if r == 0 else base + 1
        q_hi = apron + base if r == 0 else base + points
        for q in range(q_lo, q_hi + 1):
            slot = q % _INTERPOLATE_RING
            if held[slot] == f * m + q:
                continue
            held[slot] = f * m + q
            src = coarse[f, q]
            dst = ring[slot]
            for k in range(-(-size // factor)):  # texels k factor (phase 0): copies
                for c in range(3):
                    dst[k * factor * 3 + c] = src[(apron + k) * 3 + c]
            for rr in range(1, factor):
                count = (size - rr + factor - 1) // factor  # texels k factor + rr
                span = np.uint64(count * 3)
                for x in range(span):
                    phase[x] = 0.0
                for a in range(points):
                    w = weights[rr - 1, a]
                    part = src[(1 + a) * 3:]
                    for x in range(span):
                        phase[x] += w * part[x]
                for k in range(count):
                    for c in range(3):
                        dst[(k * factor + rr) * 3 + c] = phase[k * 3 + c]
        if r == 0:
            held_row = ring[q_lo % _INTERPOLATE_RING]
        else:
            for x in range(np.uint64(width)):
                phase[x] = 0.0
            for a in range(points):
                w = weights[r - 1, a]
                held_row = ring[(base + 1 + a) % _INTERPOLATE_RING]
                for x in range(np.uint64(width)):
                    phase[x] += w * held_row[x]
            held_row = phase
        row = out[f, j]
        if add:
            for x in range(np.uint64(width)):
                row[x] += np.float32(held_row[x])
        else:
            for x in range(np.uint64(width)):
                row[x] = held_row[x]


@njit(inline="always", **LANE_JIT)
def _flush(buf, acc):
    """Add the float32 lane sums of buf into acc (3, LANES) float64 and clear them."""
    for c in range(3):
        for l in range(LANES):
            acc[c, l] += buf[(_A0 + c) * LANES + l]
            buf[(_A0 + c) * LANES + l] = 0.0


@njit(inline="always", **LANE_JIT)
def _outside(taps, index, ax, ay, az, cos_tile):
    """True when the tap's mean direction is more than acos(cos_tile) from the tile axis a.

    a . m < cos_tile (1 - mu) implies a . m_hat < cos_tile, as |m| = sqrt(1 - mu) >= 1 - mu.
    """
    am = ax * taps[index, 3] + ay * taps[index, 4] + az * taps[index, 5]
    return am < cos_tile * (1.0 - taps[index, 6])


@njit(**JIT)
def _ellipse_range(a_c, a_w, a_other, kk):
    """Range of one face coordinate over the ellipse a cone cuts from the face plane.

    With the plane point p = c + w W + o O, the boundary (a.p)^2 = k^2 |p|^2 has extremes in w
    where its discriminant in o vanishes: (1 - a_c^2 - k^2) w^2 + 2 a_c a_w w + (a_c^2 + a_o^2 - k^2) = 0.
    Returns (lo, hi), or (1, -1) when the cone misses the plane.
    """
    alpha = 1.0 - a_c * a_c - kk
    beta = a_c * a_w
    gamma = a_c * a_c + a_other * a_other - kk
    disc = beta * beta - alpha * gamma
    if disc < 0.0:
        return 1.0, -1.0
    sq = math.sqrt(disc)
    r1 = (-beta + sq) / alpha
    r2 = (-beta - sq) / alpha
    return min(r1, r2), max(r1, r2)


@njit(**LANE_JIT)
def _series_lanes(buf, taps, index, ycut, z_scale, e32, c2, atanh_series):
    """Accumulate one tap into the LANES row accumulators (lobes with 1 - cos_cut <= 0.6).

    x^e comes as x^(e-2) x^2 (see the module docstring): with q = c2 R^T Sigma R / x^2,
    x^e (1 + q (1 + K q)) = x^(e-2) (x^2 + c2 R^T Sigma R (1 + K c2 R^T Sigma R)) (K q^2 taken
    at x = 1: a correction to a correction, where the lobe weighs x is within a few 1 / e of 1,
    and K itself is a measured coefficient), and
    e x^(e-1) = e x^(e-2) x. ln(1 - y) is -2 atanh(y / (2 - y)) by the odd series
    (``atanh_series``, 1 - cos_cut <= FAST_LOG_MAX_Y), or its Taylor polynomial of degree 6 where
    that is accurate enough (:func:`_short_series`: no division).
    """
    e0 = taps[index, 0]
    e1 = taps[index, 1]
    e2 = taps[index, 2]
    mx = taps[index, 3]
    my = taps[index, 4]
    mz = taps[index, 5]
    mu = taps[index, 6]
    sxx = taps[index, 7]
    syy = taps[index, 8]
    szz = taps[index, 9]
    sxy = taps[index, 10]
    sxz = taps[index, 11]
    syz = taps[index, 12]
    o0x = taps[index, 13]
    o0y = taps[index, 14]
    o0z = taps[index, 15]
    o1x = taps[index, 16]
    o1y = taps[index, 17]
    o1z = taps[index, 18]
    o2x = taps[index, 19]
    o2y = taps[index, 20]
    o2z = taps[index, 21]
    one = np.float32(1.0)
    half = np.float32(0.5)
    # w = (e - 2) ln(x) / 16 = -(e - 2) / 16 (-ln(1 - y)), in terms of h = 2 y = |R - m|^2 + mu:
    # the short series sum_k y^k / k = sum_k h^k / (k 2^k) with its factor folded in (Estrin's
    # scheme: the lanes are bound by the latency of this chain, not by the count of operations)
    k_w = np.float32(-0.125) * (np.float32(64.0) * z_scale - np.float32(2.0))  # -(e - 2) / 8
    k1 = np.float32(0.25) * k_w
    k2 = np.float32(1.0 / 16.0) * k_w
    k3 = np.float32(1.0 / 48.0) * k_w
    k4 = np.float32(1.0 / 128.0) * k_w
    k5 = np.float32(1.0 / 320.0) * k_w
    k6 = np.float32(1.0 / 768.0) * k_w
    hcut = np.float32(2.0) * ycut
    spread = np.float32(SPREAD_QUADRATIC) * c2
    for l in range(LANES):
        rx = buf[_RX * LANES + l]
        ry = buf[_RY * LANES + l]
        rz = buf[_RZ * LANES + l]
        dx = rx - mx
        dy = ry - my
        dz = rz - mz
        h = dx * dx + dy * dy + dz * dz + mu
        if atanh_series:  # -ln(1 - y) = 2 atanh(u), u = y / (2 - y) <= 0.43
            yc = min(half * h, ycut)
            u = yc / (np.float32(2.0) - yc)
            u2 = u * u
            w = k_w * u * (one + u2 * (np.float32(1.0 / 3.0) + u2 * (np.float32(0.2) + u2 * (
                np.float32(1.0 / 7.0) + u2 * (np.float32(1.0 / 9.0) + u2 * np.float32(1.0 / 11.0))))))
        else:  # beyond the cutoff (h > hcut) the value is not used
            h2 = h * h
            w = h * ((k1 + k2 * h) + h2 * ((k3 + k4 * h) + h2 * (k5 + k6 * h)))
        w2 = w * w
        p = (one + w) + w2 * ((half + np.float32(1.0 / 6.0) * w) + w2 * (
            (np.float32(1.0 / 24.0) + np.float32(1.0 / 120.0) * w) + np.float32(1.0 / 720.0) * w2))
        p = p * p
        p = p * p
        p = p * p
        p = p * p
        x = one - half * h
        qv = (sxx * buf[_PXX * LANES + l] + syy * buf[_PYY * LANES + l] + szz * buf[_PZZ * LANES + l]
              + sxy * buf[_PXY * LANES + l] + sxz * buf[_PXZ * LANES + l] + syz * buf[_PYZ * LANES + l])
        base = p * (x * x + c2 * qv * (one + spread * qv))
        slope = e32 * p * x
        inside = h <= hcut
        base = base if inside else np.float32(0.0)
        slope = slope if inside else np.float32(0.0)
        buf[_A0 * LANES + l] += e0 * base + slope * (rx * o0x + ry * o0y + rz * o0z)
        buf[_A1 * LANES + l] += e1 * base + slope * (rx * o1x + ry * o1y + rz * o1z)
        buf[_A2 * LANES + l] += e2 * base + slope * (rx * o2x + ry * o2y + rz * o2z)


@njit(inline="always", **JIT)
def _short_series(exponent, cos_cut):
    """True when the degree-6 Taylor polynomial of ln(1 - y) is accurate enough (SHORT_SERIES_ERROR)."""
    y = 1.0 - cos_cut
    return exponent * y ** 7 <= 7.0 * SHORT_SERIES_ERROR * (1.0 - y)


@njit(**LANE_JIT)
def _pow_unit(x, k_over_64):
    """x ** k for x in (0, 1], float32: exp(k ln x) with ln x = 8 ln(x^(1/8)) by the odd series
    of atanh (x^(1/8) >= 0.42 for x >= 1e-3, so 7 terms keep 2e-6) and exp(z) = p(z / 64)^64;
    values below e^-64 come out as about e^-64."""
    one = np.float32(1.0)
    r8 = math.sqrt(math.sqrt(math.sqrt(x)))
    u = (one - r8) / (one + r8)
    u2 = u * u
    ser = one + u2 * (np.float32(1.0 / 3.0) + u2 * (np.float32(0.2) + u2 * (np.float32(1.0 / 7.0) + u2 * (
        np.float32(1.0 / 9.0) + u2 * (np.float32(1.0 / 11.0) + u2 * np.float32(1.0 / 13.0))))))
    # z = k ln(x) / 64, clamped at -1 (x^k >= e^-64, far below anything that counts; the
    # polynomial stays positive and within 2e-4 there, exact to 1e-7 for z >= -0.3)
    z = max(np.float32(-16.0) * k_over_64 * u * ser, np.float32(-1.0))
    p = one + z * (one + z * (np.float32(0.5) + z * (np.float32(1.0 / 6.0) + z * (
        np.float32(1.0 / 24.0) + z * (np.float32(1.0 / 120.0) + z * np.float32(1.0 / 720.0))))))
    p = p * p
    p = p * p
    p = p * p
    p = p * p
    p = p * p
    return p * p


@njit(**LANE_JIT)
def _wide_lanes(buf, taps, index, ycut, z_scale, e32, c2, band):
    """As _series_lanes for wide lobes (1 - cos_cut > 0.6), which reach the horizon x = 0.

    ln x comes from x^(1/8) (:func:`_pow_unit`). A block whose spread along R is not small
    against x straddles the horizon, where h' and h'' of (2) are singular for e < 2; there
    R . d is taken as uniform on [x - a, x + a] with the block's variance a^2 / 3 = R^T Sigma R:
    E[max(X, 0)^e] = ((x + a)^(e+1) - max(x - a, 0)^(e+1)) / (2 a (e + 1)), which agrees with (2)
    to second order and stays bounded at the horizon. Without ``band`` the lanes take (2) alone,
    which is what they all take when the caller knows the spread is small on every lane
    (:func:`_run_taps`); the band's two powers are then not computed.
    """
    e0 = taps[index, 0]
    e1 = taps[index, 1]
    e2 = taps[index, 2]
    mx = taps[index, 3]
    my = taps[index, 4]
    mz = taps[index, 5]
    mu = taps[index, 6]
    sxx = taps[index, 7]
    syy = taps[index, 8]
    szz = taps[index, 9]
    sxy = taps[index, 10]
    sxz = taps[index, 11]
    syz = taps[index, 12]
    o0x = taps[index, 13]
    o0y = taps[index, 14]
    o0z = taps[index, 15]
    o1x = taps[index, 16]
    o1y = taps[index, 17]
    o1z = taps[index, 18]
    o2x = taps[index, 19]
    o2y = taps[index, 20]
    o2z = taps[index, 21]
    one = np.float32(1.0)
    tiny = np.float32(1e-15)  # x below it counts as 1e-15: 1 / x^2 stays finite in float32
    k1_scale = z_scale + np.float32(1.0 / 64.0)  # (e + 1) / 64
    inv_e1 = one / (np.float32(64.0) * k1_scale)
    for l in range(LANES):
        rx = buf[_RX * LANES + l]
        ry = buf[_RY * LANES + l]
        rz = buf[_RZ * LANES + l]
        dx = rx - mx
        dy = ry - my
        dz = rz - mz
        y = np.float32(0.5) * (dx * dx + dy * dy + dz * dz + mu)
        x = one - y
        xc = max(x, tiny)
        p = _pow_unit(xc, z_scale)
        inv_x = one / xc
        qv = (sxx * buf[_PXX * LANES + l] + syy * buf[_PYY * LANES + l] + szz * buf[_PZZ * LANES + l]
              + sxy * buf[_PXY * LANES + l] + sxz * buf[_PXZ * LANES + l] + syz * buf[_PYZ * LANES + l])
        spread = qv * inv_x * inv_x
        base = p * (one + c2 * spread)
        slope = e32 * p * inv_x
        inside = y <= ycut
        if band:
            smooth = qv <= np.float32(0.25 / 3.0) * xc * xc
            a = max(math.sqrt(np.float32(3.0) * qv), tiny)
            x_hi = min(x + a, one)
            x_lo = x - a
            hi = _pow_unit(max(x_hi, tiny), k1_scale)
            lo = _pow_unit(max(x_lo, tiny), k1_scale)
            hi = hi if x_hi > np.float32(0.0) else np.float32(0.0)
            lo = lo if x_lo > np.float32(0.0) else np.float32(0.0)
            base = base if smooth else (hi - lo) * inv_e1 / (np.float32(2.0) * a)
            slope = slope if smooth else np.float32(0.0)
            inside = inside if smooth else (x_hi > one - ycut)
        base = base if inside else np.float32(0.0)
        slope = slope if inside else np.float32(0.0)
        buf[_A0 * LANES + l] += e0 * base + slope * (rx * o0x + ry * o0y + rz * o0z)
        buf[_A1 * LANES + l] += e1 * base + slope * (rx * o1x + ry * o1y + rz * o1z)
        buf[_A2 * LANES + l] += e2 * base + slope * (rx * o2x + ry * o2y + rz * o2z)


@njit(**JIT)
def _block_range(edges, margin, lo, hi):
    """Blocks b whose interval [edges[b] - margin, edges[b + 1] + margin] meets [lo, hi]: (first, last).

    edges (B + 1,) float64 increasing block boundaries in face coordinates (binary search).
    """
    nb = edges.shape[0] - 1
    a = 0
    b = nb
    while a < b:  # first block with edges[b + 1] + margin >= lo
        mid = (a + b) // 2
        if edges[mid + 1] + margin < lo:
            a = mid + 1
        else:
            b = mid
    first = a
    a = -1
    b = nb - 1
    while a < b:  # last block with edges[b] - margin <= hi
        mid = (a + b + 1) // 2
        if edges[mid] - margin > hi:
            b = mid - 1
        else:
            a = mid
    return first, a


@njit(**LANE_JIT)
def _filter_tile(taps, edges, margin, face_axes, f, ti, tj, n, origin, spacing, exponent, cos_cut, wide, moments,
                 bright, cells, cell_starts, cos_cut_bright, out, norm, buf, acc, dirs):
    """Filter one TILE_X x TILE_Y tile (face f, tile column ti, row tj) of an n x n grid of points
    origin + (i, j) spacing in face coordinates (see filter_level).

    Returns the number of taps read (each evaluated on all LANES lanes), bright taps included.
    """
    # scratch of the calling thread: buf (_LANE_FIELDS LANES,) float32 lane data and sums (the
    # sums are zero between tiles: every _flush clears them), acc (3, LANES) float64, dirs (LANES, 3)
    acc[:, :] = 0.0
    ax = 0.0
    ay = 0.0
    az = 0.0
    for l in range(LANES):
        i = min(ti * TILE_X + l % TILE_X, n - 1)
        j = min(tj * TILE_Y + l // TILE_X, n - 1)
        s = origin + i * spacing
        t = origin + j * spacing
        dx, dy, dz = _unit_direction(face_axes, f, s, t)
        dirs[l, 0] = dx
        dirs[l, 1] = dy
        dirs[l, 2] = dz
        ax += dx
        ay += dy
        az += dz
        buf[_RX * LANES + l] = dx
        buf[_RY * LANES + l] = dy
        buf[_RZ * LANES + l] = dz
        buf[_PXX * LANES + l] = dx * dx
        buf[_PYY * LANES + l] = dy * dy
        buf[_PZZ * LANES + l] = dz * dz
        buf[_PXY * LANES + l] = 2.0 * dx * dy
        buf[_PXZ * LANES + l] = 2.0 * dx * dz
        buf[_PYZ * LANES + l] = 2.0 * dy * dz
    r = 1.0 / math.sqrt(ax * ax + ay * ay + az * az)
    ax *= r
    ay *= r
    az *= r
    nearest = 1.0
    for l in range(LANES):
        nearest = min(nearest, ax * dirs[l, 0] + ay * dirs[l, 1] + az * dirs[l, 2])
    radius = math.acos(max(nearest, -1.0))
    cos_radius = math.cos(radius)
    sin_radius = math.sin(radius)
    lobe_angle = math.acos(cos_cut) + radius + 1e-6
    cos_tile = math.cos(lobe_angle)
    # a face is missed when the angle from a to its axis exceeds lobe_angle + the face's half-angle,
    # and the cone cuts an ellipse from its plane while that angle is below pi / 2 - lobe_angle
    miss_angle = lobe_angle + _FACE_HALF_ANGLE + 1e-6
    cos_miss = math.cos(miss_angle) if miss_angle < math.pi else -2.0
    front_angle = 0.5 * math.pi - 1e-9 - lobe_angle
    cos_front = math.cos(front_angle) if front_angle > 0.0 else 2.0
    kk = cos_tile * cos_tile
    sharp = _short_series(exponent, cos_cut)

    # without moments every tap is a point at its mean direction (see filter_level)
    e32 = np.float32(exponent) if moments else np.float32(0.0)
    z_scale = np.float32(exponent / 64.0)
    c2 = np.float32(0.5 * exponent * (exponent - 1.0)) if moments else np.float32(0.0)
    ycut = np.float32(1.0 - cos_cut)
    nb = edges.shape[0] - 1
    visited = 0
    pending = 0
    for g in range(6 if nb > 0 else 0):
        base_index = g * nb * nb
        j_lo = 0
        j_hi = nb - 1
        i_first = 0
        i_last = nb - 1
        ellipse = False
        a_c = ax * face_axes[g, 0, 0] + ay * face_axes[g, 0, 1] + az * face_axes[g, 0, 2]
        a_u = ax * face_axes[g, 1, 0] + ay * face_axes[g, 1, 1] + az * face_axes[g, 1, 2]
        a_v = ax * face_axes[g, 2, 0] + ay * face_axes[g, 2, 1] + az * face_axes[g, 2, 2]
        if not wide:
            if a_c < cos_miss:
                continue  # the cone misses the face (every tap mean lies on its face)
            ellipse = a_c > cos_front
        if ellipse:
            # the cone cuts an ellipse from the face plane: its t- and s-ranges bound the rows
            # and columns (tap means lie within ``margin`` of their block's rectangle); each row
            # is then trimmed to the chord (cheaper than bounding every row's columns exactly)
            t_lo, t_hi = _ellipse_range(a_c, a_v, a_u, kk)
            s_min, s_max = _ellipse_range(a_c, a_u, a_v, kk)
            if t_lo > t_hi or s_min > s_max:
                continue
            j_lo, j_hi = _block_range(edges, margin, t_lo, t_hi)
            i_first, i_last = _block_range(edges, margin, s_min, s_max)
        for jj in range(j_lo, j_hi + 1):
            i_lo = i_first
            i_hi = i_last
            row_index = base_index + jj * nb
            if not wide:
                # trim the row's ends to the taps whose mean lies in the tile's cone (a tap beyond
                # it is below the cutoff on every lane, so the result is the same, bit for bit)
                while i_lo <= i_hi and _outside(taps, row_index + i_lo, ax, ay, az, cos_tile):
                    i_lo += 1
                while i_hi >= i_lo and _outside(taps, row_index + i_hi, ax, ay, az, cos_tile):
                    i_hi -= 1
            if i_lo > i_hi:
                continue
            visited += i_hi + 1 - i_lo
            _run_taps(buf, taps, row_index + i_lo, row_index + i_hi + 1, ycut, z_scale, e32, c2, wide, sharp,
                      ax, ay, az, cos_radius, sin_radius)
            pending += i_hi + 1 - i_lo
            if pending >= FLUSH_TAPS:
                _flush(buf, acc)
                pending = 0
    _flush(buf, acc)
    if cells.shape[0] > 0:
        visited += _bright_taps(bright, cells, cell_starts, ax, ay, az, radius, exponent, cos_cut_bright, z_scale, e32, c2,
                                wide, buf, acc)
    for l in range(LANES):
        i = ti * TILE_X + l % TILE_X
        j = tj * TILE_Y + l // TILE_X
        if i < n and j < n:
            for c in range(3):
                out[f, j, i, c] = norm * acc[c, l]
    return visited


@njit(**LANE_JIT)
def _bright_taps(bright, cells, cell_starts, ax, ay, az, radius, exponent, cos_cut, z_scale, e32, c2, wide, buf, acc):
    """Add the bright taps (see filter_level) to one tile's sums acc.

    Cell by cell (a cell's taps lie within r = cells[c, 3] radians of its axis cells[c, 0:3];
    cells[c, 4:6] = cos r, sin r), every tap of the cells that reach the tile's cone (half-angle
    theta_cut + tile radius) in their fixed order (the per-lane cutoff decides), the float32 lane
    sums flushed into acc (3, LANES) float64 every FLUSH_TAPS taps. Returns the taps read.
    """
    lobe_angle = math.acos(cos_cut) + radius + 1e-6
    cos_lobe = math.cos(lobe_angle)
    sin_lobe = math.sin(lobe_angle)
    cos_radius = math.cos(radius)
    sin_radius = math.sin(radius)
    ycut = np.float32(1.0 - cos_cut)
    sharp = _short_series(exponent, cos_cut)
    visited = 0
    pending = 0
    for c in range(cells.shape[0]):
        # skip the cell when the angle to its axis exceeds lobe_angle + r: cos(lobe_angle + r) > a . axis
        if lobe_angle + cells[c, 3] < math.pi and (ax * cells[c, 0] + ay * cells[c, 1] + az * cells[c, 2]
                                                   < cos_lobe * cells[c, 4] - sin_lobe * cells[c, 5]):
            continue
        count = cell_starts[c + 1] - cell_starts[c]
        _run_taps(buf, bright, cell_starts[c], cell_starts[c + 1], ycut, z_scale, e32, c2, wide, sharp,
                  ax, ay, az, cos_radius, sin_radius)
        visited += count
        pending += count
        if pending >= FLUSH_TAPS:
            _flush(buf, acc)
            pending = 0
    _flush(buf, acc)
    return visited


@njit(**LANE_JIT)
def _run_taps(buf, taps, first, end, ycut, z_scale, e32, c2, wide, sharp, ax, ay, az, cos_r, sin_r):
    """Accumulate taps[first:end] into the lane sums of buf with the lane form the lobe needs
    (one compiled copy of each form, shared by the block rows and the bright cells).

    Wide lobes: the lanes lie within r radians of the unit axis a (cos_r, sin_r = cos r, sin r), so
    every lane has x = R . m >= |m| cos(theta + r) = (a . m) cos r - sqrt(|m|^2 - (a . m)^2) sin r
    (theta the angle from a to m, while theta + r <= pi), and R^T Sigma R <= trace Sigma (Sigma is
    positive semi-definite). Where those bounds show the block's spread small on every lane
    (3 trace Sigma <= x^2 / 4, with 1% to spare for float32 rounding) the band form is skipped.
    """
    if wide:
        for index in range(first, end):
            mx = taps[index, 3]
            my = taps[index, 4]
            mz = taps[index, 5]
            am = ax * mx + ay * my + az * mz
            x_min = am * cos_r - math.sqrt(max(mx * mx + my * my + mz * mz - am * am, 0.0)) * sin_r
            trace = taps[index, 7] + taps[index, 8] + taps[index, 9]
            if x_min > 0.0 and 3.0 * trace <= 0.2475 * x_min * x_min:
                _wide_lanes(buf, taps, index, ycut, z_scale, e32, c2, False)
            else:
                _wide_lanes(buf, taps, index, ycut, z_scale, e32, c2, True)
    elif sharp:
        for index in range(first, end):
            _series_lanes(buf, taps, index, ycut, z_scale, e32, c2, False)  # short: no division
    else:
        for index in range(first, end):
            _series_lanes(buf, taps, index, ycut, z_scale, e32, c2, True)


@njit(**JIT)
def _row_cells(cells, face_axes, f, tj, n, origin, spacing, reach, near):
    """The bright cells that may lie within ``reach`` radians of a lane of a tile of tile row
    (f, tj), into near (C,) int64 in cell order; returns their count (see _bright_near).

    The tile centres _bright_near uses lie on the segment c + t v + s u, s0 <= s <= s1, of the
    row's plane through the origin (normal w): a cell of axis a and radius r_c passes the
    per-tile test cos(angle(d, a)) >= cos(reach + r_c) only if the largest cosine to a direction
    of that plane, sqrt(1 - (a . w)^2), reaches cos(reach + r_c), and only if a lies within
    reach + r_c + rho of the segment's middle direction (rho: the segment's angular half-length).
    Both bounds are kept a little loose (1e-9 in cosine, 1e-7 rad), so every cell that passes
    the per-tile test is kept and the tile-by-tile result stays the same.
    """
    tiles_x = (n + TILE_X - 1) // TILE_X
    j = 0.5 * (tj * TILE_Y + min(tj * TILE_Y + TILE_Y - 1, n - 1))
    t = origin + j * spacing
    last = tiles_x - 1
    s0 = origin + 0.5 * min(TILE_X - 1, n - 1) * spacing
    s1 = origin + 0.5 * (last * TILE_X + min(last * TILE_X + TILE_X - 1, n - 1)) * spacing
    bx = face_axes[f, 0, 0] + t * face_axes[f, 2, 0]
    by = face_axes[f, 0, 1] + t * face_axes[f, 2, 1]
    bz = face_axes[f, 0, 2] + t * face_axes[f, 2, 2]
    ux = face_axes[f, 1, 0]
    uy = face_axes[f, 1, 1]
    uz = face_axes[f, 1, 2]
    wx = by * uz - bz * uy
    wy = bz * ux - bx * uz
    wz = bx * uy - by * ux
    r = 1.0 / math.sqrt(wx * wx + wy * wy + wz * wz)
    wx *= r
    wy *= r
    wz *= r
    sm = 0.5 * (s0 + s1)
    mx = bx + sm * ux
    my = by + sm * uy
    mz = bz + sm * uz
    r = 1.0 / math.sqrt(mx * mx + my * my + mz * mz)
    mx *= r
    my *= r
    mz *= r
    # the segment's ends are the farthest of its directions from the middle one
    ex = bx + s0 * ux
    ey = by + s0 * uy
    ez = bz + s0 * uz
    cos0 = (ex * mx + ey * my + ez * mz) / math.sqrt(ex * ex + ey * ey + ez * ez)
    ex = bx + s1 * ux
    ey = by + s1 * uy
    ez = bz + s1 * uz
    cos1 = (ex * mx + ey * my + ez * mz) / math.sqrt(ex * ex + ey * ey + ez * ez)
    rho = math.acos(min(max(min(cos0, cos1), -1.0), 1.0))
    cos_reach = math.cos(reach)
    sin_reach = math.sin(reach)
    count = 0
    for c in range(cells.shape[0]):
        keep = reach + cells[c, 3] >= math.pi
        if not keep:
            aw = cells[c, 0] * wx + cells[c, 1] * wy + cells[c, 2] * wz
            plane = math.sqrt(max(1.0 - aw * aw, 0.0))
            if plane >= cos_reach * cells[c, 4] - sin_reach * cells[c, 5] - 1e-9:
                am = cells[c, 0] * mx + cells[c, 1] * my + cells[c, 2] * mz
                keep = math.acos(min(max(am, -1.0), 1.0)) <= reach + cells[c, 3] + rho + 1e-7
        if keep:
            near[count] = c
            count += 1
    return count


@njit(inline="always", **JIT)
def _bright_near(cells, near, count, face_axes, f, ti, tj, n, origin, spacing, reach):
    """True when a bright cell may lie within ``reach`` radians of a lane of tile (f, ti, tj):
    of the cells near[:count] of its tile row (_row_cells keeps every cell that may)."""
    if count == 0:
        return False
    i = 0.5 * (ti * TILE_X + min(ti * TILE_X + TILE_X - 1, n - 1))
    j = 0.5 * (tj * TILE_Y + min(tj * TILE_Y + TILE_Y - 1, n - 1))
    s = origin + i * spacing
    t = origin + j * spacing
    dx = face_axes[f, 0, 0] + s * face_axes[f, 1, 0] + t * face_axes[f, 2, 0]
    dy = face_axes[f, 0, 1] + s * face_axes[f, 1, 1] + t * face_axes[f, 2, 1]
    dz = face_axes[f, 0, 2] + s * face_axes[f, 1, 2] + t * face_axes[f, 2, 2]
    r = 1.0 / math.sqrt(dx * dx + dy * dy + dz * dz)
    cos_reach = math.cos(reach)
    sin_reach = math.sin(reach)
    for k in range(count):
        c = near[k]
        if reach + cells[c, 3] >= math.pi:
            return True
        if r * (dx * cells[c, 0] + dy * cells[c, 1] + dz * cells[c, 2]) >= cos_reach * cells[c, 4] - sin_reach * cells[c, 5]:
            return True
    return False


def filter_level(taps, edges, margin, face_axes, n, origin, spacing, exponent, cos_cut, wide, moments, bright,
                 cells, cell_starts, cos_cut_bright):
    """The lobe convolution (1) at a grid of n x n directions per face from a set of blocks.

    Point (f, j, i) is the direction of c_f + s u_f + t v_f with s = origin + i spacing and
    t = origin + j spacing (an output level of face size n: origin = 1 / n - 1, spacing = 2 / n;
    points beyond the face, |s| > 1, are directions on its neighbours).

    taps (6 B^2, TAP_FIELDS) float32: the tap records of B x B blocks per face, block (g, row j,
    column i) at (g B + j) B + i; edges (B + 1,) float64: the blocks' boundaries in face
    coordinates, the same along s and t and on every face (block i spans edges[i] .. edges[i+1]);
    margin >= 0: every tap's mean direction lies within ``margin`` (face coordinates) of its
    block's rectangle; exponent e > 0; cos_cut = cutoff ** (1 / e); wide selects the x^(1/8) form
    of the fast log (needed when 1 - cos_cut > FAST_LOG_MAX_Y; every tap is then read, as a block
    straddling the cone's edge may count); moments enables the first- and second-order terms of
    (2) (they need e >= 2: h' and h'' are singular at the horizon x = 0 for smaller e).
    bright (B', TAP_FIELDS) float32: tap records (point taps or small blocks, the moment
    expansion applies) of the bright excess of source texels, grouped in cells: cell c holds bright[cell_starts[c]:cell_starts[c+1]]
    (cell_starts (C + 1,) int64), all within r = cells[c, 3] radians of the unit axis cells[c, 0:3]
    (cells (C, 6) float64, cells[c, 4:6] = cos r, sin r; C = 0: none); they are cut at cos_cut_bright (the blocks, holding the
    clamped rest, at cos_cut). Each tile is computed by
    one thread in a fixed order, so the result is bit-identical at any thread count.

    B = 0 (edges of length 1) reads no blocks, only the bright taps.

    Returns (out (6, n, n, 3) float32, visited): visited (tiles,) int64 counts the taps each tile
    read (each one is evaluated on all LANES lanes). Rows of tiles run on threads (run_rows), each
    tile computed by one call in a fixed order, so the result is bit-identical at any thread count.
    """
    out = np.zeros((6, n, n, 3), dtype=np.float32)
    tiles_x = (n + TILE_X - 1) // TILE_X
    tiles_y = (n + TILE_Y - 1) // TILE_Y
    visited = np.zeros(6 * tiles_y * tiles_x, dtype=np.int64)
    run_rows(filter_rows, 6 * tiles_y, taps, edges, margin, face_axes, n, origin, spacing, exponent, cos_cut, wide,
             moments, bright, cells, cell_starts, cos_cut_bright, out, visited)
    return out, visited


@njit(**LANE_JIT)
def filter_rows(taps, edges, margin, face_axes, n, origin, spacing, exponent, cos_cut, wide, moments, bright, cells,
                cell_starts, cos_cut_bright, out, visited, row0, row1):
    """filter_level for rows of tiles row0 .. row1 - 1 (row = face tiles_y + tile row), into out
    and visited."""
    tiles_x = (n + TILE_X - 1) // TILE_X
    tiles_y = (n + TILE_Y - 1) // TILE_Y
    norm = (exponent + 1.0) / (2.0 * math.pi)
    # a tile's lanes lie within the planar half-diagonal of the tile from its centre, and angles
    # are at most face-coordinate distances: the bright cutoff angle plus that bounds their reach
    reach = math.acos(cos_cut_bright) + 0.5 * math.hypot(TILE_X - 1, TILE_Y - 1) * spacing + 1e-6
    buf = np.zeros(_LANE_FIELDS * LANES, dtype=np.float32)
    acc = np.zeros((3, LANES), dtype=np.float64)
    dirs = np.empty((LANES, 3), dtype=np.float64)
    near = np.empty(cells.shape[0], dtype=np.int64)  # bright-only pass: the cells near the tile row
    for row in range(row0, row1):
        f = row // tiles_y
        tj = row % tiles_y
        count = _row_cells(cells, face_axes, f, tj, n, origin, spacing, reach, near) if edges.shape[0] == 1 else 0
        for ti in range(tiles_x):
            if edges.shape[0] == 1 and (count == 0 or not _bright_near(cells, near, count, face_axes, f, ti, tj, n,
                                                                        origin, spacing, reach)):
                continue  # a bright-only pass (no blocks) and no bright cell near this tile
            visited[row * tiles_x + ti] = _filter_tile(taps, edges, margin, face_axes, f, ti, tj, n, origin, spacing,
                                                       exponent, cos_cut, wide, moments, bright, cells, cell_starts,
                                                       cos_cut_bright, out, norm, buf, acc, dirs)
