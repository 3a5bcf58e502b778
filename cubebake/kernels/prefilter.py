"""numba kernels of the prefiltered specular chain: moment blocks and the lobe convolution.

The integral
------------
Level m of the chain is the normalized-lobe convolution of the input's own texels
(cubebake.texels, cubebake.lobes), with the discrete normalization:

    out(R) = N(R) / A(R),  N_c(R) = sum_j L_jc Omega_j w(R . d_j),  A(R) = sum_j Omega_j w(R . d_j),   (1)

w(x) = max(x, 0)^e, over every texel j (centre direction d_j, exact solid angle Omega_j). A is
the same sum for a map of radiance 1, taken by the same taps as N, so a constant map comes out
constant to float rounding, whatever the taps' own error; for a fine input A is the analytic
2 pi / (e + 1) to O(h^2).

Moment blocks
-------------
A block B is a set of texels (every texel in exactly one block, so (1) is an exact sum over
blocks: cubebake.kernels.texels.bin_faces_rows). With luminance weights
w_j = (max(Y_j, 0) + delta) Omega_j it keeps

    E_c   = sum_B L_jc Omega_j                      energy per channel, exact
    A     = sum_B Omega_j                           solid angle, exact
    m     = sum_B w_j d_j / W,   W = sum_B w_j       mean direction (|m| <= 1, not renormalized)
    Sigma = sum_B w_j (d_j - m)(d_j - m)^T / W      covariance of the directions
    o_c   = sum_B L_jc Omega_j (d_j - m)            per-channel offset (0 for a block of one colour)
    o_A   = sum_B Omega_j (d_j - m)                 the solid angle's offset

and (1) restricted to B is approximated by the expansion of h(x) = x^e about x = R . m. Channel
c's sum has first moment R . o_c and (for the luminance, used for every channel) variance
R^T Sigma R about R . m, so

    sum_B L_jc Omega_j (R . d_j)^e ~ E_c h(x) + h'(x) R . o_c + 1/2 E_c h''(x) R^T Sigma R
        = E_c x^e [1 + q] + e x^(e-1) R . o_c,   q = e (e - 1) / 2 * R^T Sigma R / x^2,   x = R . m   (2)

and the same with (A, o_A) for A(R); (2) is exact for a single texel (Sigma = 0, o = 0, m = d_j),
and a block of a constant map has E_c = c A and o_c = c o_A, so N_c = c A term by term. The
kernels use 1 + q (1 + K q) for 1 + q, the next term of the block's moment generating function
(SPREAD_QUADRATIC). Luminance-weighted means put a block holding a sun at the sun (a geometric
centre was tens of percent off next to it); the o_c term keeps chromatic gradients right (without
it a blue sky gradient was 5% off at block width sigma).

Taps are kept in cells (CSR): cell c (the block, or a cell of point taps) holds taps
starts[c] .. starts[c + 1] - 1, so empty blocks cost nothing and a cell may hold many point taps.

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
mu = 1 - |m|^2 taken from the float64 mean (0 for point taps): float32 is then accurate near
the peak, where the lobe of e = 2048 would turn the 1e-7 rounding of |R| and |m| into 2e-4.
Then x^e = exp(e ln(1 - y)) (as x^(e-2) x^2 where the moment terms are used, see
:func:`_series_lanes`) with ln(1 - y) by its Taylor polynomial (sharp lobes, SHORT_SERIES_ERROR),
as -2 atanh(y / (2 - y)) by the odd series (y <= 0.6), or as 8 ln(x^(1/8)) (wide lobes), and
exp(z) = p(z / 32)^32 (p(z / 64)^64 for wide lobes) with p the degree-6 Taylor polynomial, z in
[ln cutoff, 0]: relative error |z / 32|^7 / 5040 x 32, 2e-6 at the cutoff 1e-6 (|z / 32| <= 0.43)
and 1e-7 at 1e-4 of the peak. Relative to the tap's own weight, not to the peak: a sun of 1e5 x
the sky seen through its lobe's tail sets the level's value there, and p(z / 16)^16 had left
1e-4 of it. Bright cells are cut down to 1e-12 (bright_classes in cubebake.prefilter), where the
error is 2e-3 of a weight that counts for nothing. Wide lobes reach the horizon, where (2) is
singular for e < 2: see :func:`_wide_lanes`. A polynomial lobe sum_k c_k max(x, 0)^k (a GGX
level's wide terms) needs neither: Horner's rule gives it and its derivatives (:func:`_poly_lanes`).
A ladder lobe sum_k c_k x^(e_k), e_(k+1) = 2 e_k - 1 (a GGX level's sharpest terms, on point
taps) takes one x^(e_0) as above and each next power by squaring (:func:`_ladder_lanes`).

Arrays: taps (T, TAP_FIELDS) float32 (cubebake.kernels.texels); outputs (6, n, n, 3) float32
(out = N / A) or (6, n, n, 4) float32 (N and A, for levels completed by interpolation).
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
# The small helpers inside the lane bodies (_tap_record, _along, _accumulate, _exp32) are
# numba-inlined: as plain functions LLVM optimized each on its own first and the lanes' float
# rounding changed (a bake's bytes with it); inlined, the machine code is the old one's, for a
# little more compile time (docs/kernel-cache.md, "Helpers in the kernels").

TILE_X = 4
TILE_Y = 4
LANES = TILE_X * TILE_Y  # 16 float32 lanes: two AVX2 registers per quantity, fully unrolled (8 lanes: ~12% slower)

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

TAP_FACE_AXES = np.array(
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
"""The cube faces (c, u, v) the taps' cells lie on: cubebake.cubemap.FACE_AXES (tests/test_octahedral.py
checks they agree). The output grid's ``face_axes`` may differ (any affine patches c + s u + t v
whose angles are at most their face-coordinate distances: the octahedral chain's)."""

# lane buffer fields (each LANES wide): direction, R R^T products, four row accumulators (N_c, A)
_RX, _RY, _RZ, _PXX, _PYY, _PZZ, _PXY, _PXZ, _PYZ, _A0, _A1, _A2, _A3 = range(13)
_LANE_FIELDS = 13
SUMS = 4
"""Sums per output texel: N_0, N_1, N_2 and A of (1)."""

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


@njit(inline="always", **JIT)
def _unit_direction(face_axes, f, s, t):
    """The unit direction of face point c_f + s u_f + t v_f (face coordinates s, t)."""
    dx = face_axes[f, 0, 0] + s * face_axes[f, 1, 0] + t * face_axes[f, 2, 0]
    dy = face_axes[f, 0, 1] + s * face_axes[f, 1, 1] + t * face_axes[f, 2, 1]
    dz = face_axes[f, 0, 2] + s * face_axes[f, 1, 2] + t * face_axes[f, 2, 2]
    r = 1.0 / math.sqrt(dx * dx + dy * dy + dz * dz)
    return dx * r, dy * r, dz * r


_INTERPOLATE_RING = 8
"""Coarse rows interpolated along the row kept by interpolate_rows (at least the 2 apron points)."""


def interpolate_level(coarse, size, factor, apron, weights, add_to=None):
    """A level (6, size, size, C) float32 from its values at every factor-th texel (see
    cubebake.prefilter.interpolate_sums): coarse (6, m, m, C) float32 at texels factor (q - apron) of
    each axis, q = 0 .. m - 1; weights (factor - 1, 2 apron) float64, row r - 1 for texel
    factor q + r from coarse samples q - apron + 1 .. q + apron. Along rows, then along columns
    (float64 sums, see interpolate_rows; each output row by one call).

    add_to: None, or a C-contiguous (6, size, size, C) float32 array the level is added to (in
    float32, in place: the same values as ``add_to + level``), which is returned."""
    if weights.shape[1] > _INTERPOLATE_RING:
        raise ValueError(f"at most {_INTERPOLATE_RING} interpolation points, got {weights.shape[1]}")
    m, channels = coarse.shape[1], coarse.shape[3]
    if add_to is None:
        out = np.empty((6, size, size, channels), dtype=np.float32)
    else:
        out = add_to
        if out.shape != (6, size, size, channels) or out.dtype != np.float32 or not out.flags.c_contiguous:
            raise ValueError(f"add_to must be a C-contiguous (6, {size}, {size}, {channels}) float32 array")
    coarse = np.ascontiguousarray(coarse, dtype=np.float32).reshape(6, m, m * channels)
    run_rows(
        interpolate_rows,
        6 * size,
        coarse,
        factor,
        apron,
        weights,
        channels,
        add_to is not None,
        out.reshape(6, size, size * channels),
        min_rows=16,
    )
    return out


@njit(**LANE_JIT)
def interpolate_rows(coarse, factor, apron, weights, channels, add, out, row0, row1):
    """interpolate_level for output rows row0 .. row1 - 1 (row = face size + j), into out (added
    to it in float32 when ``add``): coarse (6, m, m C) float32 and out (6, size, size C) float32
    hold the levels' texels (i, channel c) at i C + c, C = ``channels``.

    Output row j reads the coarse rows q it needs (q = apron + j / factor when factor divides j,
    else j // factor + 1 .. j // factor + 2 apron), each interpolated along the row first into a
    ring of _INTERPOLATE_RING rows (size * C,) float64 (a row is computed once per call, as the
    rows go by in order; rows (face, q) are the same whichever call computes them); then the
    column sum over them. The loops run over the contiguous texel-channel index i C + c, a
    phase of the row (texels i = r mod factor) at a time, with unsigned indices so that LLVM
    vectorizes them (numba's negative-index wraparound keeps loops from vectorizing).
    """
    m = coarse.shape[1]
    size = out.shape[1]
    points = weights.shape[1]
    width = size * channels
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
                for c in range(channels):
                    dst[k * factor * channels + c] = src[(apron + k) * channels + c]
            for rr in range(1, factor):
                count = (size - rr + factor - 1) // factor  # texels k factor + rr
                span = np.uint64(count * channels)
                for x in range(span):
                    phase[x] = 0.0
                for a in range(points):
                    w = weights[rr - 1, a]
                    part = src[(1 + a) * channels :]
                    for x in range(span):
                        phase[x] += w * part[x]
                for k in range(count):
                    for c in range(channels):
                        dst[(k * factor + rr) * channels + c] = phase[k * channels + c]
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
    """Add the float32 lane sums of buf into acc (SUMS, LANES) float64 and clear them."""
    for c in range(SUMS):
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


@njit(inline="always", **LANE_JIT)
def _tap_record(taps, index):
    """Tap record taps[index] (TAP_FIELDS, see cubebake.kernels.texels) as (energies (E0, E1, E2, A),
    offsets (o0, o1, o2, oA: 12), mx, my, mz, mu, the luminance's covariance Sigma (xx yy zz xy xz
    yz), the solid angle's second moment (the same six))."""
    t = taps[index]
    energies = (t[0], t[1], t[2], t[22])
    offsets = (t[13], t[14], t[15], t[16], t[17], t[18], t[19], t[20], t[21], t[23], t[24], t[25])
    spread_l = (t[7], t[8], t[9], t[10], t[11], t[12])
    spread_a = (t[26], t[27], t[28], t[29], t[30], t[31])
    return energies, offsets, t[3], t[4], t[5], t[6], spread_l, spread_a


@njit(inline="always", **LANE_JIT)
def _along(buf, l, spread):
    """R^T Sigma R for lane l (buf's products R R^T, off-diagonal ones doubled) and a spread Sigma
    (xx yy zz xy xz yz)."""
    sxx, syy, szz, sxy, sxz, syz = spread
    return (
        sxx * buf[_PXX * LANES + l]
        + syy * buf[_PYY * LANES + l]
        + szz * buf[_PZZ * LANES + l]
        + sxy * buf[_PXY * LANES + l]
        + sxz * buf[_PXZ * LANES + l]
        + syz * buf[_PYZ * LANES + l]
    )


@njit(inline="always", **LANE_JIT)
def _accumulate(buf, l, energies, offsets, base, base_a, slope, slope_a, rx, ry, rz):
    """Add one tap's terms of (2) to lane l's sums N_c and A: E_c base + slope R . o_c (the solid
    angle with base_a, slope_a)."""
    e0, e1, e2, e3 = energies
    o0x, o0y, o0z, o1x, o1y, o1z, o2x, o2y, o2z, o3x, o3y, o3z = offsets
    buf[_A0 * LANES + l] += e0 * base + slope * (rx * o0x + ry * o0y + rz * o0z)
    buf[_A1 * LANES + l] += e1 * base + slope * (rx * o1x + ry * o1y + rz * o1z)
    buf[_A2 * LANES + l] += e2 * base + slope * (rx * o2x + ry * o2y + rz * o2z)
    buf[_A3 * LANES + l] += e3 * base_a + slope_a * (rx * o3x + ry * o3y + rz * o3z)


@njit(inline="always", **LANE_JIT)
def _exp32(w):
    """exp(32 w) as p(w)^32, p the degree-6 Taylor polynomial of exp (see the module docstring)."""
    one = np.float32(1.0)
    w2 = w * w
    p = (one + w) + w2 * (
        (np.float32(0.5) + np.float32(1.0 / 6.0) * w)
        + w2 * ((np.float32(1.0 / 24.0) + np.float32(1.0 / 120.0) * w) + np.float32(1.0 / 720.0) * w2)
    )
    p = p * p
    p = p * p
    p = p * p
    p = p * p
    return p * p


@njit(inline="always", **LANE_JIT)
def _log_coefficients(z_scale):
    """(k_w, k_1 .. k_6) of _log_w for a lobe of exponent e = 64 z_scale: k_w = -(e - 2) / 16 and
    the short series' k_w / (k 2^(k+1)) (its factor folded in)."""
    k_w = np.float32(-0.0625) * (np.float32(64.0) * z_scale - np.float32(2.0))
    return (
        k_w,
        np.float32(0.25) * k_w,
        np.float32(1.0 / 16.0) * k_w,
        np.float32(1.0 / 48.0) * k_w,
        np.float32(1.0 / 128.0) * k_w,
        np.float32(1.0 / 320.0) * k_w,
        np.float32(1.0 / 768.0) * k_w,
    )


@njit(inline="always", **LANE_JIT)
def _log_w(h, ycut, hcut, ks, atanh_series):
    """w = (e - 2) ln(x) / 32, x = 1 - h / 2 = 1 - y (ks from _log_coefficients): -ln(1 - y) =
    2 atanh(u), u = y / (2 - y) <= 0.43, by its odd series (``atanh_series``, y held at ycut), or
    the short series sum_k y^k / k = sum_k h^k / (k 2^k) (Estrin's scheme: the lanes are bound by
    the latency of this chain, not by the count of operations), h held at the cutoff hcut = 2
    ycut: beyond it the value is not used, and unbounded it could underflow the powers made from
    it to zero, which is slow on some CPUs (15% of _ladder_lanes's loop). For h <= hcut both are
    the value itself, bit for bit."""
    k_w, k1, k2, k3, k4, k5, k6 = ks
    one = np.float32(1.0)
    if atanh_series:
        yc = min(np.float32(0.5) * h, ycut)
        u = yc / (np.float32(2.0) - yc)
        u2 = u * u
        return (
            k_w
            * u
            * (
                one
                + u2
                * (
                    np.float32(1.0 / 3.0)
                    + u2
                    * (
                        np.float32(0.2)
                        + u2 * (np.float32(1.0 / 7.0) + u2 * (np.float32(1.0 / 9.0) + u2 * np.float32(1.0 / 11.0)))
                    )
                )
            )
        )
    hs = min(h, hcut)
    h2 = hs * hs
    return hs * ((k1 + k2 * hs) + h2 * ((k3 + k4 * hs) + h2 * (k5 + k6 * hs)))


@njit(inline="always", **LANE_JIT)
def _lane_h(buf, l, mx, my, mz, mu):
    """Lane l's direction R (rx, ry, rz) and h = |R - m|^2 + mu = 2 (1 - R . m) for a tap of mean m
    (mu = 1 - |m|^2: no cancellation near the peak, see the module docstring)."""
    rx = buf[_RX * LANES + l]
    ry = buf[_RY * LANES + l]
    rz = buf[_RZ * LANES + l]
    dx = rx - mx
    dy = ry - my
    dz = rz - mz
    return rx, ry, rz, dx * dx + dy * dy + dz * dz + mu


@njit(inline="always", **LANE_JIT)
def _lane_power(buf, l, mx, my, mz, mu, ycut, hcut, ks, atanh_series):
    """_lane_h's R and h, x = 1 - h / 2 and p = x^(e - 2) by _log_w and _exp32 (ks from
    _log_coefficients)."""
    rx, ry, rz, h = _lane_h(buf, l, mx, my, mz, mu)
    p = _exp32(_log_w(h, ycut, hcut, ks, atanh_series))
    x = np.float32(1.0) - np.float32(0.5) * h
    return rx, ry, rz, h, x, p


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
    energies, offsets, mx, my, mz, mu, spread_l, spread_a = _tap_record(taps, index)
    one = np.float32(1.0)
    # w = (e - 2) ln(x) / 32 = -(e - 2) / 32 (-ln(1 - y)), in terms of h = 2 y = |R - m|^2 + mu
    ks = _log_coefficients(z_scale)
    hcut = np.float32(2.0) * ycut
    spread = np.float32(SPREAD_QUADRATIC) * c2
    for l in range(LANES):
        rx, ry, rz, h, x, p = _lane_power(buf, l, mx, my, mz, mu, ycut, hcut, ks, atanh_series)
        qv = _along(buf, l, spread_l)
        qa = _along(buf, l, spread_a)
        xx = x * x
        base = p * (xx + c2 * qv * (one + spread * qv))
        base_a = p * (xx + c2 * qa * (one + spread * qa))
        slope = e32 * p * x
        inside = h <= hcut
        base = base if inside else np.float32(0.0)
        base_a = base_a if inside else np.float32(0.0)
        slope = slope if inside else np.float32(0.0)
        _accumulate(buf, l, energies, offsets, base, base_a, slope, slope, rx, ry, rz)


@njit(inline="always", **JIT)
def _short_series(exponent, cos_cut):
    """True when the degree-6 Taylor polynomial of ln(1 - y) is accurate enough (SHORT_SERIES_ERROR)."""
    y = 1.0 - cos_cut
    return exponent * y**7 <= 7.0 * SHORT_SERIES_ERROR * (1.0 - y)


@njit(**LANE_JIT)
def _pow_unit(x, k_over_64):
    """x ** k for x in (0, 1], float32: exp(k ln x) with ln x = 8 ln(x^(1/8)) by the odd series
    of atanh (x^(1/8) >= 0.42 for x >= 1e-3, so 7 terms keep 2e-6) and exp(z) = p(z / 64)^64;
    values below e^-64 come out as about e^-64."""
    one = np.float32(1.0)
    r8 = math.sqrt(math.sqrt(math.sqrt(x)))
    u = (one - r8) / (one + r8)
    u2 = u * u
    ser = one + u2 * (
        np.float32(1.0 / 3.0)
        + u2
        * (
            np.float32(0.2)
            + u2
            * (
                np.float32(1.0 / 7.0)
                + u2 * (np.float32(1.0 / 9.0) + u2 * (np.float32(1.0 / 11.0) + u2 * np.float32(1.0 / 13.0)))
            )
        )
    )
    # z = k ln(x) / 64, clamped at -1 (x^k >= e^-64, far below anything that counts; the
    # polynomial stays positive and within 2e-4 there, exact to 1e-7 for z >= -0.3)
    z = max(np.float32(-16.0) * k_over_64 * u * ser, np.float32(-1.0))
    p = one + z * (
        one
        + z
        * (
            np.float32(0.5)
            + z
            * (
                np.float32(1.0 / 6.0)
                + z * (np.float32(1.0 / 24.0) + z * (np.float32(1.0 / 120.0) + z * np.float32(1.0 / 720.0)))
            )
        )
    )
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
    energies, offsets, mx, my, mz, mu, spread_l, spread_a = _tap_record(taps, index)
    one = np.float32(1.0)
    tiny = np.float32(1e-15)  # x below it counts as 1e-15: 1 / x^2 stays finite in float32
    k1_scale = z_scale + np.float32(1.0 / 64.0)  # (e + 1) / 64
    inv_e1 = one / (np.float32(64.0) * k1_scale)
    for l in range(LANES):
        rx, ry, rz, h = _lane_h(buf, l, mx, my, mz, mu)
        y = np.float32(0.5) * h
        x = one - y
        xc = max(x, tiny)
        p = _pow_unit(xc, z_scale)
        inv_x = one / xc
        qv = _along(buf, l, spread_l)
        qa = _along(buf, l, spread_a)
        base = p * (one + c2 * qv * inv_x * inv_x)
        base_a = p * (one + c2 * qa * inv_x * inv_x)
        slope = e32 * p * inv_x
        slope_a = slope
        inside = y <= ycut
        inside_a = inside
        if band:
            base, slope, inside = _band(base, slope, inside, x, xc, qv, k1_scale, inv_e1, ycut)
            base_a, slope_a, inside_a = _band(base_a, slope_a, inside_a, x, xc, qa, k1_scale, inv_e1, ycut)
        base = base if inside else np.float32(0.0)
        slope = slope if inside else np.float32(0.0)
        base_a = base_a if inside_a else np.float32(0.0)
        slope_a = slope_a if inside_a else np.float32(0.0)
        _accumulate(buf, l, energies, offsets, base, base_a, slope, slope_a, rx, ry, rz)


@njit(inline="always", **LANE_JIT)
def _band(base, slope, inside, x, xc, qv, k1_scale, inv_e1, ycut):
    """The band form of _wide_lanes for a spread qv = R^T Sigma R along R: where the block
    straddles the horizon (qv > x^2 / 12), R . d uniform on [x - a, x + a], a^2 / 3 = qv, in
    place of (2), without the slope term; returns (base, slope, inside)."""
    one = np.float32(1.0)
    tiny = np.float32(1e-15)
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
    return base, slope, inside


POLY_DEGREE = 9
"""Degree of the polynomial lobes (_poly_lanes): their coefficient arrays have POLY_DEGREE + 1
entries (zeros above a lobe's own degree). A fixed degree lets LLVM unroll Horner's loop, keep
the lanes in registers and vectorize across them (a loop to the lobe's own degree through the
lane buffer was 2x slower than one x^e of _wide_lanes)."""


@njit(inline="always", **LANE_JIT)
def _antiderivative(poly, x):
    """G(x) = sum_k poly[k] x^(k + 1) / (k + 1) (G(0) = 0), float32, by Horner's rule."""
    big = np.float32(poly[POLY_DEGREE] / (POLY_DEGREE + 1))
    for k in range(POLY_DEGREE - 1, -1, -1):
        big = big * x + np.float32(poly[k] / (k + 1))
    return big * x


@njit(**LANE_JIT)
def _poly_lanes(buf, taps, index, poly, band):
    """As _wide_lanes for a polynomial lobe w(x) = sum_k poly[k] max(x, 0)^k, k <= POLY_DEGREE
    (a mixture's wide terms of integer exponents fused into one, see
    cubebake.prefilter._fuse_polynomial).

    g = w, g' and g'' by Horner's rule (3 POLY_DEGREE multiply-adds per lane, no logarithm or
    exponential), and (2) is exact to second order for a polynomial at any x > 0:
    N_c ~ E_c (g(x) + g''(x) R^T Sigma R / 2) + g'(x) R . o_c. A block that straddles the
    horizon (``band``, and qv > x^2 / 12 on the lane) takes, as _band does, R . d uniform on
    [x - a, x + a], a^2 / 3 = qv: E[w(max(X, 0))] = (G(min(x + a, 1)) - G(max(x - a, 0))) / (2 a),
    G the antiderivative (G(0) = 0), exactly. Every tap in front of the lane is summed (no cutoff)."""
    energies, offsets, mx, my, mz, mu, spread_l, spread_a = _tap_record(taps, index)
    one = np.float32(1.0)
    half = np.float32(0.5)
    zero = np.float32(0.0)
    tiny = np.float32(1e-15)
    for l in range(LANES):
        rx, ry, rz, h = _lane_h(buf, l, mx, my, mz, mu)
        x = one - half * h
        g = np.float32(poly[POLY_DEGREE])
        g1 = zero
        g2 = zero
        for k in range(POLY_DEGREE - 1, -1, -1):
            g2 = g2 * x + np.float32(2.0) * g1
            g1 = g1 * x + g
            g = g * x + np.float32(poly[k])
        qv = _along(buf, l, spread_l)
        qa = _along(buf, l, spread_a)
        g2 = half * g2
        base = g + g2 * qv
        base_a = g + g2 * qa
        slope = g1
        slope_a = g1
        inside = x > zero
        inside_a = inside
        if band:
            xc2 = np.float32(0.25 / 3.0) * max(x, tiny) * max(x, tiny)
            a = max(math.sqrt(np.float32(3.0) * qv), tiny)
            hi = min(x + a, one)
            band_base = (_antiderivative(poly, hi) - _antiderivative(poly, max(x - a, zero))) / (np.float32(2.0) * a)
            a_a = max(math.sqrt(np.float32(3.0) * qa), tiny)
            hi_a = min(x + a_a, one)
            band_a = (_antiderivative(poly, hi_a) - _antiderivative(poly, max(x - a_a, zero))) / (np.float32(2.0) * a_a)
            straddles = qv > xc2  # the band's mean, without the slope term
            base = band_base if straddles else base
            slope = zero if straddles else slope
            inside = (hi > zero) if straddles else inside
            straddles_a = qa > xc2
            base_a = band_a if straddles_a else base_a
            slope_a = zero if straddles_a else slope_a
            inside_a = (hi_a > zero) if straddles_a else inside_a
        base = base if inside else zero
        slope = slope if inside else zero
        base_a = base_a if inside_a else zero
        slope_a = slope_a if inside_a else zero
        _accumulate(buf, l, energies, offsets, base, base_a, slope, slope_a, rx, ry, rz)


LADDER_TERMS = 5
"""Terms of a ladder lobe (_ladder_lanes): at most this many powers x^(e_k), e_(k+1) = 2 e_k - 1,
of one coefficient array (POLY_DEGREE + 1 entries, zeros from here on). A fixed count lets LLVM
unroll the ladder and vectorize across the lanes."""

_LADDER_FLOOR = 1e-18
"""The ladder's powers are kept at least this, so that their squares stay normal floats (an
underflow to zero took 2.5 times as long as a normal product on this VM's AMD EPYC): a tap then
weighs at least 1e-18 times a coefficient, against the cutoff's 1e-6 of the peak."""


@njit(**LANE_JIT)
def _ladder_lanes(buf, taps, index, ycut, z_scale, ladder, atanh_series, moments):
    """As _series_lanes for a ladder lobe w(x) = sum_k ladder[k] x^(e_k), e_0 = e (z_scale =
    e / 64), e_(k+1) = 2 e_k - 1, k < LADDER_TERMS (a mixture's sharpest terms on point taps,
    cubebake.prefilter._fuse_ladder): one logarithm and exponential give x^(e_0 - 2) as there,
    and x^(e_(k+1) - 1) = (x^(e_k - 1))^2, one multiplication per further term. The taps are
    cut at e_0's cutoff (ycut), which reaches farthest. Without ``moments`` the taps are points
    (their sums E_c alone); with them (the bright taps, merged cells) each term takes (2) as
    _series_lanes does: E_c x^(e_k - 2) (x^2 + c2_k R^T Sigma R (1 + K c2_k R^T Sigma R)) +
    e_k x^(e_k - 1) R . o_c, c2_k = e_k (e_k - 1) / 2."""
    energies, offsets, mx, my, mz, mu, spread_l, spread_a = _tap_record(taps, index)
    e_0, e_1, e_2, e_a = energies
    one = np.float32(1.0)
    half = np.float32(0.5)
    zero = np.float32(0.0)
    floor = np.float32(_LADDER_FLOOR)
    ks = _log_coefficients(z_scale)
    hcut = np.float32(2.0) * ycut
    if not moments:
        c0 = np.float32(ladder[0])  # LADDER_TERMS of them
        c1 = np.float32(ladder[1])
        c2 = np.float32(ladder[2])
        c3 = np.float32(ladder[3])
        c4 = np.float32(ladder[4])
        for l in range(LANES):
            _, _, _, h, x, p = _lane_power(buf, l, mx, my, mz, mu, ycut, hcut, ks, atanh_series)
            q0 = p * x  # x^(e_k - 1), each the square of the one before
            q1 = max(q0 * q0, floor)
            q2 = max(q1 * q1, floor)
            q3 = max(q2 * q2, floor)
            q4 = max(q3 * q3, floor)
            base = ((c0 * q0 + c1 * q1) + (c2 * q2 + (c3 * q3 + c4 * q4))) * x
            base = base if h <= hcut else zero
            buf[_A0 * LANES + l] += e_0 * base
            buf[_A1 * LANES + l] += e_1 * base
            buf[_A2 * LANES + l] += e_2 * base
            buf[_A3 * LANES + l] += e_a * base
        return
    e = np.float32(64.0) * z_scale
    tiny = np.float32(1e-15)
    spread = np.float32(SPREAD_QUADRATIC)
    for l in range(LANES):
        rx, ry, rz, h, x, p = _lane_power(buf, l, mx, my, mz, mu, ycut, hcut, ks, atanh_series)
        inv_x = one / max(x, tiny)
        xx = x * x
        qv = _along(buf, l, spread_l)
        qa = _along(buf, l, spread_a)
        base = zero
        base_a = zero
        slope = zero
        q = p * x
        ek = e
        for k in range(LADDER_TERMS):
            ck = np.float32(ladder[k])
            c2k = half * ek * (ek - one)
            pk = q * inv_x  # x^(e_k - 2)
            base += ck * pk * (xx + c2k * qv * (one + spread * c2k * qv))
            base_a += ck * pk * (xx + c2k * qa * (one + spread * c2k * qa))
            slope += ck * ek * q
            q = max(q * q, floor)
            ek = np.float32(2.0) * ek - one
        inside = h <= hcut
        base = base if inside else zero
        base_a = base_a if inside else zero
        slope = slope if inside else zero
        _accumulate(buf, l, energies, offsets, base, base_a, slope, slope, rx, ry, rz)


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
def _filter_tile(tap_set, grid, lobe, bright_set, f, ti, tj, out, scratch):
    """Filter one TILE_X x TILE_Y tile (face f, tile column ti, row tj) of an n x n grid of points
    origin + (i, j) spacing in face coordinates (see filter_level for the tuples tap_set, grid,
    lobe and bright_set).

    Returns the number of taps read (each evaluated on all LANES lanes), bright taps included.
    """
    # scratch of the calling thread: buf (_LANE_FIELDS LANES,) float32 lane data and sums (the
    # sums are zero between tiles: every _flush clears them), acc (SUMS, LANES) float64, dirs (LANES, 3)
    buf, acc, dirs = scratch
    bright, cells, cell_starts, class_cos = bright_set
    exponent = lobe[0]
    wide = lobe[2]
    moments = lobe[3]
    poly = lobe[4]
    acc[:, :] = 0.0
    ax, ay, az = _tile_lanes(grid, f, ti, tj, buf, dirs)
    radius = _tile_radius(dirs, ax, ay, az)
    # without moments every tap is a point at its mean direction (see filter_level)
    e32 = np.float32(exponent) if moments else np.float32(0.0)
    z_scale = np.float32(exponent / 64.0)
    c2 = np.float32(0.5 * exponent * (exponent - 1.0)) if moments else np.float32(0.0)
    # a ladder's taps are points (no moments); its bright taps take them when ``moments``
    rest_c2 = np.float32(0.0) if poly.shape[0] > 0 and not wide else c2
    visited = _block_taps(tap_set, TAP_FACE_AXES, lobe, ax, ay, az, radius, z_scale, e32, rest_c2, buf, acc)
    if cells.shape[0] > 0:
        visited += _bright_taps(
            bright, cells, cell_starts, class_cos, ax, ay, az, radius, exponent, z_scale, e32, c2, wide, poly, buf, acc
        )
    _store_tile(acc, grid[1], f, ti, tj, out)
    return visited


@njit(inline="always", **LANE_JIT)
def _tile_lanes(grid, f, ti, tj, buf, dirs):
    """The tile's lane directions R (lanes beyond the grid repeat its last row or column) and their
    products R R^T into buf, in float64 into dirs (LANES, 3); returns the unit mean direction a."""
    face_axes, n, origin, spacing = grid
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
    return ax * r, ay * r, az * r


@njit(inline="always", **LANE_JIT)
def _tile_radius(dirs, ax, ay, az):
    """The tile's radius: the largest angle from the axis a to a lane direction of dirs (LANES, 3)."""
    nearest = 1.0
    for l in range(LANES):
        nearest = min(nearest, ax * dirs[l, 0] + ay * dirs[l, 1] + az * dirs[l, 2])
    return math.acos(max(nearest, -1.0))


@njit(inline="always", **LANE_JIT)
def _block_taps(tap_set, face_axes, lobe, ax, ay, az, radius, z_scale, e32, c2, buf, acc):
    """Add the block (or point) taps of tap_set (see filter_level) to one tile's sums acc (SUMS,
    LANES) float64: on each face the rows and columns of cells its cone (axis a, half-angle
    theta_cut + radius) may reach (:func:`_face_cells`), each row's taps in order (trimmed to the
    cone's chord), the float32 lane sums of buf flushed into acc every FLUSH_TAPS taps. Returns
    the taps read."""
    taps, starts, edges, margin = tap_set
    exponent = lobe[0]
    cos_cut = lobe[1]
    wide = lobe[2]
    poly = lobe[4]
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
    ycut = np.float32(1.0 - cos_cut)
    nb = edges.shape[0] - 1
    visited = 0
    pending = 0
    for g in range(6 if nb > 0 else 0):
        j_lo, j_hi, i_first, i_last = _face_cells(
            face_axes, g, ax, ay, az, wide, cos_miss, cos_front, kk, edges, margin
        )
        for jj in range(j_lo, j_hi + 1):
            row_index = (g * nb + jj) * nb
            first = starts[row_index + i_first]  # the taps of the row's cells i_first .. i_last
            end = starts[row_index + i_last + 1]
            if not wide:
                # trim the row's ends to the taps whose mean lies in the tile's cone (a tap beyond
                # it is below the cutoff on every lane, so the result is the same, bit for bit)
                while first < end and _outside(taps, first, ax, ay, az, cos_tile):
                    first += 1
                while end > first and _outside(taps, end - 1, ax, ay, az, cos_tile):
                    end -= 1
            if first >= end:
                continue
            visited += end - first
            _run_taps(
                buf, taps, first, end, ycut, z_scale, e32, c2, wide, sharp, poly, ax, ay, az, cos_radius, sin_radius
            )
            pending += end - first
            if pending >= FLUSH_TAPS:
                _flush(buf, acc)
                pending = 0
    _flush(buf, acc)
    return visited


@njit(inline="always", **LANE_JIT)
def _face_cells(face_axes, g, ax, ay, az, wide, cos_miss, cos_front, kk, edges, margin):
    """The cell rows j_lo .. j_hi and columns i_first .. i_last of face g that a tile's cone (axis
    a, cos^2 of its half-angle kk) may reach: (j_lo, j_hi, i_first, i_last), no rows (j_lo > j_hi)
    when it misses the face. Wide lobes read every cell."""
    nb = edges.shape[0] - 1
    a_c = ax * face_axes[g, 0, 0] + ay * face_axes[g, 0, 1] + az * face_axes[g, 0, 2]
    if wide:
        return 0, nb - 1, 0, nb - 1
    if a_c < cos_miss:
        return 0, -1, 0, -1  # the cone misses the face (every tap mean lies on its face)
    if a_c <= cos_front:
        return 0, nb - 1, 0, nb - 1  # the cone reaches the face's horizon: whole rows
    # the cone cuts an ellipse from the face plane: its t- and s-ranges bound the rows and columns
    # (tap means lie within ``margin`` of their block's rectangle); each row is then trimmed to the
    # chord (cheaper than bounding every row's columns exactly)
    a_u = ax * face_axes[g, 1, 0] + ay * face_axes[g, 1, 1] + az * face_axes[g, 1, 2]
    a_v = ax * face_axes[g, 2, 0] + ay * face_axes[g, 2, 1] + az * face_axes[g, 2, 2]
    t_lo, t_hi = _ellipse_range(a_c, a_v, a_u, kk)
    s_min, s_max = _ellipse_range(a_c, a_u, a_v, kk)
    if t_lo > t_hi or s_min > s_max:
        return 0, -1, 0, -1
    j_lo, j_hi = _block_range(edges, margin, t_lo, t_hi)
    i_first, i_last = _block_range(edges, margin, s_min, s_max)
    return j_lo, j_hi, i_first, i_last


@njit(inline="always", **LANE_JIT)
def _store_tile(acc, n, f, ti, tj, out):
    """Write a tile's sums acc (SUMS, LANES) float64 into its texels of out (lanes beyond the grid
    are dropped): N / A (0 where A = 0) when out has 3 channels, else N and A themselves."""
    divide = out.shape[3] == 3
    for l in range(LANES):
        i = ti * TILE_X + l % TILE_X
        j = tj * TILE_Y + l // TILE_X
        if i < n and j < n:
            if divide:
                inv = 1.0 / acc[3, l] if acc[3, l] > 0.0 else 0.0
                for c in range(3):
                    out[f, j, i, c] = acc[c, l] * inv
            else:
                for c in range(SUMS):
                    out[f, j, i, c] = acc[c, l]


CUT_CLASSES = 7
"""Cutoff classes of the bright cells: class k cuts at 10^-k times the level's bright cutoff."""


@njit(**LANE_JIT)
def _bright_taps(
    bright, cells, cell_starts, class_cos, ax, ay, az, radius, exponent, z_scale, e32, c2, wide, poly, buf, acc
):
    """Add the bright taps (see filter_level) to one tile's sums acc.

    Cell by cell (a cell's taps lie within r = cells[c, 3] radians of its axis cells[c, 0:3];
    cells[c, 4:6] = cos r, sin r; cells[c, 6] its cutoff class k, whose cos_cut is class_cos[k]),
    every tap of the cells that reach the tile's cone (half-angle theta_cut(k) + tile radius) in
    their fixed order (the per-lane cutoff decides), the float32 lane sums flushed into acc
    (SUMS, LANES) float64 every FLUSH_TAPS taps. Returns the taps read.
    """
    cos_radius = math.cos(radius)
    sin_radius = math.sin(radius)
    classes = class_cos.shape[0]
    lobe = np.empty(classes)
    cos_lobe = np.empty(classes)
    sin_lobe = np.empty(classes)
    for k in range(classes):
        lobe[k] = math.acos(class_cos[k]) + radius + 1e-6
        cos_lobe[k] = math.cos(lobe[k])
        sin_lobe[k] = math.sin(lobe[k])
    visited = 0
    pending = 0
    for c in range(cells.shape[0]):
        k = int(cells[c, 6])
        # skip the cell when the angle to its axis exceeds lobe_angle + r: cos(lobe_angle + r) > a . axis
        if lobe[k] + cells[c, 3] < math.pi and (
            ax * cells[c, 0] + ay * cells[c, 1] + az * cells[c, 2]
            < cos_lobe[k] * cells[c, 4] - sin_lobe[k] * cells[c, 5]
        ):
            continue
        count = cell_starts[c + 1] - cell_starts[c]
        _run_taps(
            buf,
            bright,
            cell_starts[c],
            cell_starts[c + 1],
            np.float32(1.0 - class_cos[k]),
            z_scale,
            e32,
            c2,
            wide,
            _short_series(exponent, class_cos[k]),
            poly,
            ax,
            ay,
            az,
            cos_radius,
            sin_radius,
        )
        visited += count
        pending += count
        if pending >= FLUSH_TAPS:
            _flush(buf, acc)
            pending = 0
    _flush(buf, acc)
    return visited


@njit(inline="always", **LANE_JIT)
def _tap_reach(taps, index, ax, ay, az):
    """(a . m, sqrt(|m|^2 - (a . m)^2), the larger trace of the tap's two spreads) of tap ``index``
    and the unit axis a: x = R . m lies within (a . m) cos r -+ sqrt(...) sin r on a tile of
    radius r (see _run_taps)."""
    mx = taps[index, 3]
    my = taps[index, 4]
    mz = taps[index, 5]
    am = ax * mx + ay * my + az * mz
    off_axis = math.sqrt(max(mx * mx + my * my + mz * mz - am * am, 0.0))
    trace = max(taps[index, 7] + taps[index, 8] + taps[index, 9], taps[index, 26] + taps[index, 27] + taps[index, 28])
    return am, off_axis, trace


@njit(**LANE_JIT)
def _run_taps(buf, taps, first, end, ycut, z_scale, e32, c2, wide, sharp, poly, ax, ay, az, cos_r, sin_r):
    """Accumulate taps[first:end] into the lane sums of buf with the lane form the lobe needs
    (one compiled copy of each form, shared by the block rows and the bright cells).

    Wide lobes: the lanes lie within r radians of the unit axis a (cos_r, sin_r = cos r, sin r), so
    every lane has x = R . m >= |m| cos(theta + r) = (a . m) cos r - sqrt(|m|^2 - (a . m)^2) sin r
    (theta the angle from a to m, while theta + r <= pi), and R^T Sigma R <= trace Sigma (Sigma is
    positive semi-definite; the larger of the luminance's and the solid angle's). Where those
    bounds show the block's spread small on every lane (3 trace Sigma <= x^2 / 4, with 1% to
    spare for float32 rounding) the band form is skipped. A polynomial lobe (poly of length > 0,
    always wide) takes :func:`_poly_lanes` and skips a tap when x_max + sqrt(3 trace Sigma) < 0,
    x_max = (a . m) cos r + sqrt(|m|^2 - (a . m)^2) sin r the largest R . m over the lanes (for m
    within r of a it is positive and the tap is kept): then x + a < 0 on every lane, band
    included, and the tap adds exactly 0.
    """
    if wide and poly.shape[0] > 0:
        for index in range(first, end):
            am, off_axis, trace = _tap_reach(taps, index, ax, ay, az)
            x_min = am * cos_r - off_axis * sin_r
            # behind every lane, its band included: it adds exactly 0 (1e-3 to spare for rounding)
            if am * cos_r + off_axis * sin_r + math.sqrt(3.0 * trace) < -1e-3:
                continue
            _poly_lanes(buf, taps, index, poly, not (x_min > 0.0 and 3.0 * trace <= 0.2475 * x_min * x_min))
    elif wide:
        for index in range(first, end):
            am, off_axis, trace = _tap_reach(taps, index, ax, ay, az)
            x_min = am * cos_r - off_axis * sin_r
            if x_min > 0.0 and 3.0 * trace <= 0.2475 * x_min * x_min:
                _wide_lanes(buf, taps, index, ycut, z_scale, e32, c2, False)
            else:
                _wide_lanes(buf, taps, index, ycut, z_scale, e32, c2, True)
    elif poly.shape[0] > 0:
        for index in range(first, end):
            _ladder_lanes(buf, taps, index, ycut, z_scale, poly, not sharp, c2 > 0.0)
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
        if (
            r * (dx * cells[c, 0] + dy * cells[c, 1] + dz * cells[c, 2])
            >= cos_reach * cells[c, 4] - sin_reach * cells[c, 5]
        ):
            return True
    return False


def filter_level(tap_set, grid, lobe, bright_set, divide=True):
    """The lobe convolution (1) at a grid of n x n directions per face from a set of taps.

    grid = (face_axes, n, origin, spacing): point (f, j, i) is the direction of c_f + s u_f + t v_f
    with s = origin + i spacing and t = origin + j spacing (an output level of face size n:
    origin = 1 / n - 1, spacing = 2 / n; points beyond the face, |s| > 1, are directions on its
    neighbours). face_axes (6, 3, 3) need not be the cube's (the taps' cells always are,
    TAP_FACE_AXES): any six affine patches whose angles between points are at most their
    distances in (s, t) (the tile bounds assume it), e.g. the octahedral chain's.

    tap_set = (taps, starts, edges, margin): taps (T, TAP_FIELDS) float32 tap records (moment
    blocks or point taps) kept in the cells of a B x B grid per face, cell (g, row j, column i)
    holding taps starts[c] .. starts[c + 1] - 1, c = (g B + j) B + i (starts (6 B^2 + 1,) int64);
    edges (B + 1,) float64: the cells' boundaries in face coordinates, the same along s and t and
    on every face (cell i spans edges[i] .. edges[i+1]); margin >= 0: every tap's mean direction
    lies within ``margin`` (face coordinates) of its cell's rectangle.

    lobe = (exponent, cos_cut, wide, moments, poly): exponent e > 0; cos_cut = cutoff ** (1 / e);
    wide selects the x^(1/8) form of the fast log (needed when 1 - cos_cut > FAST_LOG_MAX_Y; every
    tap is then read, as a block straddling the cone's edge may count); moments enables the
    first- and second-order terms of (2) (they need e >= 2: h' and h'' are singular at the
    horizon x = 0 for smaller e); poly (D + 1,) float64: empty for the lobe x^e, else the
    coefficients of a polynomial lobe sum_k poly[k] max(x, 0)^k when wide (:func:`_poly_lanes`,
    every tap in front of a lane counts: exponent, cos_cut and moments are not used), of a ladder
    lobe sum_k poly[k] x^(e_k), e_0 = exponent, e_(k+1) = 2 e_k - 1, k < LADDER_TERMS, cut at
    cos_cut, when not (:func:`_ladder_lanes`; the taps must be points, and moments applies to
    the bright taps alone).

    bright_set = (bright, cells, cell_starts, class_cos): bright (B', TAP_FIELDS) float32 tap
    records (point taps or small blocks, the moment expansion applies; no solid angle: A = 0) of
    the bright excess of the input's texels, grouped in cells: cell c holds
    bright[cell_starts[c]:cell_starts[c+1]] (cell_starts (C + 1,) int64), all within r =
    cells[c, 3] radians of the unit axis cells[c, 0:3] (cells (C, 7) float64, cells[c, 4:6] =
    cos r, sin r; C = 0: none); cell c's taps are cut at class_cos[cells[c, 6]] (class_cos
    (CUT_CLASSES,) float64: brighter cells reach farther; the blocks, holding the clamped rest,
    are cut at cos_cut).

    B = 0 (edges of length 1) reads no taps, only the bright taps.

    Returns (out, visited): out (6, n, n, 3) float32 N / A (0 where A = 0: no tap within the
    cutoff) when ``divide``, else (6, n, n, SUMS) float32 N and A; visited (tiles,) int64 counts
    the taps each tile read (each one is evaluated on all LANES lanes). Rows of tiles run on
    threads (run_rows), each tile computed by one call in a fixed order, so the result is
    bit-identical at any thread count.
    """
    if len(lobe[4]) not in (0, POLY_DEGREE + 1):
        raise ValueError(f"a polynomial lobe needs {POLY_DEGREE + 1} coefficients, got {len(lobe[4])}")
    if len(lobe[4]) and not lobe[2] and np.any(np.asarray(lobe[4])[LADDER_TERMS:] != 0.0):
        raise ValueError(f"a ladder lobe takes at most {LADDER_TERMS} coefficients")
    n = grid[1]
    out = np.zeros((6, n, n, 3 if divide else SUMS), dtype=np.float32)
    tiles_x = (n + TILE_X - 1) // TILE_X
    tiles_y = (n + TILE_Y - 1) // TILE_Y
    visited = np.zeros(6 * tiles_y * tiles_x, dtype=np.int64)
    run_rows(filter_rows, 6 * tiles_y, tuple(tap_set), tuple(grid), tuple(lobe), tuple(bright_set), out, visited)
    return out, visited


@njit(**LANE_JIT)
def filter_rows(tap_set, grid, lobe, bright_set, out, visited, row0, row1):
    """filter_level for rows of tiles row0 .. row1 - 1 (row = face tiles_y + tile row), into out
    and visited."""
    face_axes, n, origin, spacing = grid
    _, cells, _, class_cos = bright_set
    edges = tap_set[2]
    tiles_x = (n + TILE_X - 1) // TILE_X
    tiles_y = (n + TILE_Y - 1) // TILE_Y
    # a tile's lanes lie within the planar half-diagonal of the tile from its centre, and angles
    # are at most face-coordinate distances: the widest bright cutoff angle plus that bounds their reach
    widest = 1.0
    for c in range(cells.shape[0]):
        widest = min(widest, class_cos[int(cells[c, 6])])
    reach = math.acos(widest) + 0.5 * math.hypot(TILE_X - 1, TILE_Y - 1) * spacing + 1e-6
    buf = np.zeros(_LANE_FIELDS * LANES, dtype=np.float32)
    acc = np.zeros((SUMS, LANES), dtype=np.float64)
    dirs = np.empty((LANES, 3), dtype=np.float64)
    scratch = (buf, acc, dirs)
    near = np.empty(cells.shape[0], dtype=np.int64)  # bright-only pass: the cells near the tile row
    for row in range(row0, row1):
        f = row // tiles_y
        tj = row % tiles_y
        count = _row_cells(cells, face_axes, f, tj, n, origin, spacing, reach, near) if edges.shape[0] == 1 else 0
        for ti in range(tiles_x):
            if edges.shape[0] == 1 and (
                count == 0 or not _bright_near(cells, near, count, face_axes, f, ti, tj, n, origin, spacing, reach)
            ):
                continue  # a bright-only pass (no taps) and no bright cell near this tile
            visited[row * tiles_x + ti] = _filter_tile(tap_set, grid, lobe, bright_set, f, ti, tj, out, scratch)


@njit(**LANE_JIT)
def divide_rows(sums, out, row0, row1):
    """out = N / A (0 where A = 0) for rows row0 .. row1 - 1 of a level: sums (6 n, n, SUMS) float32,
    out (6 n, n, 3) float32."""
    for r in range(row0, row1):
        for i in range(sums.shape[1]):
            a = sums[r, i, 3]
            inv = np.float32(1.0) / a if a > 0.0 else np.float32(0.0)
            for c in range(3):
                out[r, i, c] = sums[r, i, c] * inv


def divide_level(sums):
    """(6, n, n, 3) float32 N / A of a level's sums (6, n, n, SUMS) float32."""
    n = sums.shape[1]
    out = np.empty((6, n, n, 3), dtype=np.float32)
    run_rows(divide_rows, 6 * n, sums.reshape(6 * n, n, SUMS), out.reshape(6 * n, n, 3), min_rows=64)
    return out
