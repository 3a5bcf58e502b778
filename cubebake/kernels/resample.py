"""numba kernels of :mod:`cubebake.resample`: arrays in, arrays out, no validation.

Face geometry comes in as ``face_axes`` (:data:`cubebake.cubemap.FACE_AXES`, (6, 3, 3) float64:
direction = c + s u + t v), so the face table is never restated here. Accumulators are float64,
outputs float32. Every kernel is deterministic at any thread count: the row kernels
(``*_rows``, serial ``nogil`` functions over a row range, run on threads by
:func:`cubebake.kernels._threads.run_rows`) write each output element from one call only, and
scatters run serially in input order.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._config import JIT
from ._threads import run_rows


@njit(**JIT)
def _corner(x, y):
    # Solid angle of the face rectangle [0, x] x [0, y] at unit distance (cubemap.corner_area).
    return math.atan2(x * y, math.sqrt(x * x + y * y + 1.0))


@njit(**JIT)
def _rect(s0, t0, s1, t1):
    return _corner(s1, t1) - _corner(s0, t1) - _corner(s1, t0) + _corner(s0, t0)


@njit(**JIT)
def _locate(dx, dy, dz, face_axes, n):
    """(face, j, i) of the n x n texel holding direction (dx, dy, dz); ties to the lower face."""
    ax = abs(dx)
    ay = abs(dy)
    az = abs(dz)
    if ax >= ay and ax >= az:
        f = 0 if dx >= 0.0 else 1
    elif ay >= az:
        f = 2 if dy >= 0.0 else 3
    else:
        f = 4 if dz >= 0.0 else 5
    c = face_axes[f, 0]
    u = face_axes[f, 1]
    v = face_axes[f, 2]
    major = dx * c[0] + dy * c[1] + dz * c[2]
    s = (dx * u[0] + dy * u[1] + dz * u[2]) / major
    t = (dx * v[0] + dy * v[1] + dz * v[2]) / major
    i = int(math.floor((s + 1.0) * 0.5 * n))
    j = int(math.floor((t + 1.0) * 0.5 * n))
    if i < 0:
        i = 0
    elif i > n - 1:
        i = n - 1
    if j < 0:
        j = 0
    elif j > n - 1:
        j = n - 1
    return f, j, i


_locate_inlined = njit(inline="always", **JIT)(_locate.py_func)
"""_locate inlined (numba IR) into per-sample loops: a called numba function with array arguments
is not inlined by LLVM, and the call costs more than its body there (3x in scatter_bright)."""


# ---------------------------------------------------------------------------------------------
# Cube -> cube, same orientation: exact rectangle overlap
#
# Output texel T = [s0, s1] x [t0, t1] of face f covers input texels U_k of the same face; the
# solid-angle-weighted mean of the piecewise-constant input over T is
#     L(T) = sum_k L_k Omega(T n U_k) / sum_k Omega(T n U_k),
# with Omega of a face rectangle exact (Girard; cubemap.rectangle_solid_angle). The denominator
# is Omega(T), so sum_T L(T) Omega(T) = sum_k L_k Omega(U_k): energy is kept exactly.


def cube_overlap(src, n):
    """src (6, M, M, C) float32 -> (6, n, n, C) float32, exact area-weighted overlap.

    src must be C-contiguous float32 (one compiled signature); rows run on threads.
    """
    out = np.empty((6, n, n, src.shape[3]), dtype=np.float32)
    run_rows(cube_overlap_rows, 6 * n, src, n, out, min_rows=16)
    return out


@njit(**JIT)
def cube_overlap_rows(src, n, out, row0, row1):
    """Output rows row0 .. row1 - 1 (row = face n + j) of :func:`cube_overlap` into out."""
    m = src.shape[1]
    nc = src.shape[3]
    acc = np.zeros(nc, dtype=np.float64)
    for row in range(row0, row1):
        f = row // n
        j = row - f * n
        t0 = 2.0 * j / n - 1.0
        t1 = 2.0 * (j + 1) / n - 1.0
        jj0 = int(math.floor((t0 + 1.0) * 0.5 * m))
        jj1 = min(int(math.ceil((t1 + 1.0) * 0.5 * m)), m)
        for i in range(n):
            s0 = 2.0 * i / n - 1.0
            s1 = 2.0 * (i + 1) / n - 1.0
            ii0 = int(math.floor((s0 + 1.0) * 0.5 * m))
            ii1 = min(int(math.ceil((s1 + 1.0) * 0.5 * m)), m)
            acc[:] = 0.0
            wsum = 0.0
            for jj in range(jj0, jj1):
                a0 = max(t0, 2.0 * jj / m - 1.0)
                a1 = min(t1, 2.0 * (jj + 1) / m - 1.0)
                if a1 <= a0:
                    continue
                for ii in range(ii0, ii1):
                    b0 = max(s0, 2.0 * ii / m - 1.0)
                    b1 = min(s1, 2.0 * (ii + 1) / m - 1.0)
                    if b1 <= b0:
                        continue
                    w = _rect(b0, a0, b1, a1)
                    wsum += w
                    for ch in range(nc):
                        acc[ch] += w * src[f, jj, ii, ch]
            for ch in range(nc):
                out[f, j, i, ch] = acc[ch] / wsum


# ---------------------------------------------------------------------------------------------
# Projection (lat-long, probe, rotated cube -> cube): exact-weight gather of the background
#
# L(T) = integral_T L d(omega) / Omega(T) for the piecewise-constant input. T is split into
# q x q sub-rectangles of its face; each carries its exact solid angle (Girard,
# cubemap.rectangle_solid_angle) and the value of the input texel that holds its centre
# direction (mapped back through the inverse orientation). The weights partition Omega(T)
# exactly, so a constant map stays constant to rounding. The midpoint rule misassigns the
# sub-rectangles cut by input-texel boundaries; one balancing step (Sinkhorn-Knopp) removes
# the resulting energy error per input texel: scale texel k by Omega_k / Omega_hat_k, where
# Omega_hat_k is the solid angle its samples received, and divide T by its summed scaled
# weights. Used on the background only (contrast bounded by resample.BRIGHT_FACTOR), where the
# remaining error is far below a percent; bright texels go through scatter_bright.


@njit(inline="always", **JIT)
def _texel_of(kind, src_h, src_w, dx, dy, dz, face_axes):
    """Flat input texel index holding direction (dx, dy, dz) (any length).

    kind 0: lat-long H x W (OpenEXR LatLong); 1: angular probe H x W; 2: cube of M = src_w
    (index (face M + j) M + i).
    """
    if kind == 2:
        f, j, i = _locate_inlined(dx, dy, dz, face_axes, src_w)
        return (f * src_w + j) * src_w + i
    norm = math.sqrt(dx * dx + dy * dy + dz * dz)
    x = dx / norm
    y = dy / norm
    z = dz / norm
    if kind == 0:
        u = 0.5 * (1.0 - math.atan2(x, z) / math.pi)
        v = 0.5 - math.asin(min(1.0, max(-1.0, y))) / math.pi
    else:
        rho = math.sqrt(x * x + y * y)
        theta = math.acos(min(1.0, max(-1.0, z)))
        if rho > 1e-12:
            k = theta / (math.pi * rho)
        else:
            k = 1.0 / math.pi
        u = 0.5 * (k * x + 1.0)
        v = 0.5 * (1.0 - k * y)
    i = int(math.floor(u * src_w))
    j = int(math.floor(v * src_h))
    i = min(max(i, 0), src_w - 1)
    j = min(max(j, 0), src_h - 1)
    return j * src_w + i


@njit(**JIT)
def sample_rows(kind, src_h, src_w, n, inverse, q, face_axes, base_row, kbuf, wbuf, row0, row1):
    """Midpoint samples of output rows row0 .. row1 - 1 (row = face n + j), q x q per texel.

    Writes, for texel i of row r, its q^2 input texel indices and exact sub-rectangle solid
    angles to kbuf / wbuf[((r - base_row) n + i) q^2 + b q + a] (int64 / float64). Each row is
    written by one call (deterministic); rows run on threads (:func:`run_rows`).
    """
    qq = q * q
    h = 2.0 / (n * q)
    prev = np.empty(q + 1, dtype=np.float64)
    cur = np.empty(q + 1, dtype=np.float64)
    for row in range(row0, row1):
        f = row // n
        j = row - f * n
        c = face_axes[f, 0]
        u = face_axes[f, 1]
        v = face_axes[f, 2]
        t0 = 2.0 * j / n - 1.0
        for i in range(n):
            s0 = 2.0 * i / n - 1.0
            base = ((row - base_row) * n + i) * qq
            # corner areas on the (q + 1)^2 sub-grid, shared by neighbouring sub-rectangles
            for a in range(q + 1):
                prev[a] = _corner(s0 + a * h, t0)
            for b in range(q):
                tb0 = t0 + b * h
                tm = tb0 + 0.5 * h
                for a in range(q + 1):
                    cur[a] = _corner(s0 + a * h, tb0 + h)
                for a in range(q):
                    sm = s0 + (a + 0.5) * h
                    x = c[0] + sm * u[0] + tm * v[0]
                    y = c[1] + sm * u[1] + tm * v[1]
                    z = c[2] + sm * u[2] + tm * v[2]
                    dx = inverse[0, 0] * x + inverse[0, 1] * y + inverse[0, 2] * z
                    dy = inverse[1, 0] * x + inverse[1, 1] * y + inverse[1, 2] * z
                    dz = inverse[2, 0] * x + inverse[2, 1] * y + inverse[2, 2] * z
                    kbuf[base + b * q + a] = _texel_of(kind, src_h, src_w, dx, dy, dz, face_axes)
                    wbuf[base + b * q + a] = cur[a + 1] - cur[a] - prev[a + 1] + prev[a]
                for a in range(q + 1):
                    prev[a] = cur[a]


@njit(**JIT)
def accumulate(kbuf, wbuf, count, cov):
    """cov[k] += w over the first ``count`` samples, serially in sample order (deterministic)."""
    for e in range(count):
        cov[kbuf[e]] += wbuf[e]


@njit(**JIT)
def reduce_rows(src_flat, scale, kbuf, wbuf, n, q, base_row, out, row0, row1):
    """out[f, j, i] = sum w s_k L_k / sum w s_k over each texel's samples (rows row0 .. row1-1;
    the buffers hold rows from base_row on)."""
    qq = q * q
    for row in range(row0, row1):
        f = row // n
        j = row - f * n
        for i in range(n):
            base = ((row - base_row) * n + i) * qq
            a0 = 0.0
            a1 = 0.0
            a2 = 0.0
            ws_sum = 0.0
            for e in range(base, base + qq):
                k = kbuf[e]
                ws = wbuf[e] * scale[k]
                a0 += ws * src_flat[k, 0]
                a1 += ws * src_flat[k, 1]
                a2 += ws * src_flat[k, 2]
                ws_sum += ws
            if ws_sum <= 0.0:  # every sample in texels without solid angle (a probe's rim)
                for e in range(base, base + qq):
                    k = kbuf[e]
                    a0 += wbuf[e] * src_flat[k, 0]
                    a1 += wbuf[e] * src_flat[k, 1]
                    a2 += wbuf[e] * src_flat[k, 2]
                    ws_sum += wbuf[e]
            out[f, j, i, 0] = a0 / ws_sum
            out[f, j, i, 1] = a1 / ws_sum
            out[f, j, i, 2] = a2 / ws_sum


# Lat-long input, rotation about +Y (and mirror): sample indices from angle tables.
#
# On the sub-sample grid g = n q (centres s_a, t_b of cubemap's face coordinates), every face's
# sample longitude and latitude come from three tables (derived from the face table): side faces
# (+X, -X, +Z, -Z: direction c + s u + t v) have lon = atan(s) + pi/2, -pi/2, 0, pi (lon_side
# (g,)) and lat = atan2(-t, sqrt(1 + s^2)) (lat_side (g, g)); +Y has lon = atan2(s, t),
# lat = atan2(1, sqrt(s^2 + t^2)) (lon_top, lat_top (g, g)); -Y has lon = atan2(s, -t) (lon_top
# with rows reversed), lat = -lat_top. weights (g, g): the exact sub-rectangle solid angles, the
# same on every face. The input longitude is sigma lon - theta (sigma = -1 when mirrored): a
# rotation about +Y only shifts longitude.
#
# The input texel k = jj W + ii of a sample is tabulated once (latlong_index_coverage): on the side
# faces the column ii depends on gi and the face only, the row jj on (gj, gi) only (shared by the
# four faces); +Y and -Y get a (g, g) table each. The coverage pass and the balanced reduction
# then read indices instead of recomputing them, and no per-sample buffer is kept.


@njit(**JIT)
def _side_offset(f):
    """Longitude of the centre of side face f (0 on +-Y, unused there)."""
    if f == 0:
        return 0.5 * math.pi
    if f == 1:
        return -0.5 * math.pi
    if f == 5:
        return math.pi
    return 0.0


@njit(**JIT)
def _latlong_column(lon, src_w, sigma, theta):
    u = 0.5 * (1.0 - (sigma * lon - theta) / math.pi)
    u = u - math.floor(u)
    return min(max(int(math.floor(u * src_w)), 0), src_w - 1)


@njit(**JIT)
def _latlong_row(lat, src_h):
    v = 0.5 - lat / math.pi
    return min(max(int(math.floor(v * src_h)), 0), src_h - 1)


SIDE_FACES = (0, 1, 4, 5)
"""Faces whose samples use the side tables, in the order of ``column_side``'s rows."""


@njit(**JIT)
def latlong_index_coverage(
    src_h,
    src_w,
    sigma,
    theta,
    lon_side,
    lat_side,
    lon_top,
    lat_top,
    n,
    q,
    weights,
    row_side,
    column_side,
    k_top,
    k_bottom,
    cov,
):
    """Fill the sample index tables, then cov[k] += w for every sample of the n-face cube.

    Tables (int32, g = n q): row_side (g, g): input row jj of side-face sample (gj, gi);
    column_side (4, g): input column ii of sample column gi on faces +X, -X, +Z, -Z; k_top,
    k_bottom (g, g): flat input index jj W + ii of the +Y / -Y samples. The coverage is summed
    serially in (row, texel, b, a) order (deterministic); both in one kernel (one compile, one
    cache load).
    """
    g = lon_side.shape[0]
    for e in range(4):
        off = _side_offset(SIDE_FACES[e])
        for gi in range(g):
            column_side[e, gi] = _latlong_column(lon_side[gi] + off, src_w, sigma, theta)
    for gj in range(g):
        for gi in range(g):
            row_side[gj, gi] = _latlong_row(lat_side[gj, gi], src_h)
            k_top[gj, gi] = _latlong_row(lat_top[gj, gi], src_h) * src_w + _latlong_column(
                lon_top[gj, gi], src_w, sigma, theta
            )
            k_bottom[gj, gi] = _latlong_row(-lat_top[gj, gi], src_h) * src_w + _latlong_column(
                lon_top[g - 1 - gj, gi], src_w, sigma, theta
            )
    for row in range(6 * n):
        f = row // n
        j = row - f * n
        top = k_top if f == 2 else k_bottom  # the table of a +-Y face
        e = f if f < 2 else f - 2  # the column table of a side face
        for i in range(n):
            for b in range(q):
                gj = j * q + b
                for a in range(q):
                    gi = i * q + a
                    if f == 2 or f == 3:
                        k = top[gj, gi]
                    else:
                        k = row_side[gj, gi] * src_w + column_side[e, gi]
                    cov[k] += weights[gj, gi]


@njit(**JIT)
def latlong_reduce_rows(src_flat, scale, n, q, src_w, row_side, column_side, k_top, k_bottom, weights, out, row0, row1):
    """out[f, j, i] = sum w s_k L_k / sum w s_k over each texel's q x q samples, rows row0 .. row1-1
    (the lat-long form of :func:`reduce_rows`, same order of the sums). A lat-long texel always
    has solid angle, so sum w s_k > 0 (no fallback as in reduce_rows)."""
    for row in range(row0, row1):
        f = row // n
        j = row - f * n
        top = k_top if f == 2 else k_bottom
        e = f if f < 2 else f - 2
        for i in range(n):
            a0 = 0.0
            a1 = 0.0
            a2 = 0.0
            ws_sum = 0.0
            for b in range(q):
                gj = j * q + b
                for a in range(q):
                    gi = i * q + a
                    if f == 2 or f == 3:
                        k = top[gj, gi]
                    else:
                        k = row_side[gj, gi] * src_w + column_side[e, gi]
                    ws = weights[gj, gi] * scale[k]
                    a0 += ws * src_flat[k, 0]
                    a1 += ws * src_flat[k, 1]
                    a2 += ws * src_flat[k, 2]
                    ws_sum += ws
            out[f, j, i, 0] = a0 / ws_sum
            out[f, j, i, 1] = a1 / ws_sum
            out[f, j, i, 2] = a2 / ws_sum


# ---------------------------------------------------------------------------------------------
# Bright texels: exact-energy scatter
#
# The bright part of the input (see resample.project) is a sparse set of texels. Each is split
# into K x K sub-texels with their own solid angle omega (lat-long: the exact band formula
# (2 pi / (W K)) (cos theta0 - cos theta1); cube: the Girard rectangle; probe: the Jacobian
# pi sin(pi r) / r times the sub-texel area), and each sub-texel's energy L omega is deposited
# in the output texel holding its centre direction. The deposited energies sum to the texel's
# energy exactly (to rounding); the output adds E(T) / Omega(T). Sub-texels are at most 1/8 of
# the smallest output texel, so the energy lands within 1/8 texel of where it belongs.
# Serial, in the order of ``texels``: deterministic.


def scatter_bright(excess, texels, kind, src_h, src_w, k, transform, face_axes, n, acc, hit):
    """acc (6, n, n, 3) float64 += energy of the bright texels' sub-texels; hit (6 n n,) uint8 set
    to 1 for every output texel that received a deposit.

    excess (B, 3) float32, the excess of bright texel e; texels (B,) int64 flat input indices;
    kind 0 lat-long, 1 probe, 2 cube (src_w = M); k sub-texels per side; transform (3, 3)
    input -> output. One kernel per kind, so that a bake compiles only the one it uses.
    """
    if kind == 0:
        scatter_bright_latlong_input(excess, texels, src_h, src_w, k, transform, face_axes, n, acc, hit)
    elif kind == 1:
        scatter_bright_probe(excess, texels, src_h, src_w, k, transform, face_axes, n, acc, hit)
    else:
        scatter_bright_cube(excess, texels, src_w, k, transform, face_axes, n, acc, hit)


@njit(inline="always", **JIT)
def _deposit(x, y, z, w, excess, e, transform, face_axes, n, acc, hit):
    """Add excess[e] * w to the output texel holding input direction (x, y, z)."""
    dx = transform[0, 0] * x + transform[0, 1] * y + transform[0, 2] * z
    dy = transform[1, 0] * x + transform[1, 1] * y + transform[1, 2] * z
    dz = transform[2, 0] * x + transform[2, 1] * y + transform[2, 2] * z
    fo, j, i = _locate_inlined(dx, dy, dz, face_axes, n)
    acc[fo, j, i, 0] += excess[e, 0] * w
    acc[fo, j, i, 1] += excess[e, 1] * w
    acc[fo, j, i, 2] += excess[e, 2] * w
    hit[(fo * n + j) * n + i] = 1


@njit(**JIT)
def scatter_bright_latlong_input(excess, texels, src_h, src_w, k, transform, face_axes, n, acc, hit):
    """scatter_bright for a lat-long input: sub-texel solid angle (2 pi / (W k)) (cos - cos).

    The solid angle and latitude of a sub-texel depend on its row a only, its longitude on its
    column b only: their sines and cosines are taken once per row and column of each texel.
    """
    w_row = np.empty(k)
    sin_lat = np.empty(k)
    cos_lat = np.empty(k)
    sin_lon = np.empty(k)
    cos_lon = np.empty(k)
    for e in range(texels.shape[0]):
        idx = texels[e]
        jj = idx // src_w
        ii = idx - jj * src_w
        for a in range(k):
            v0 = (jj * k + a) / (src_h * k)
            v1 = (jj * k + a + 1) / (src_h * k)
            w_row[a] = (2.0 * math.pi / (src_w * k)) * (math.cos(math.pi * v0) - math.cos(math.pi * v1))
            lat = math.pi * (0.5 - 0.5 * (v0 + v1))
            sin_lat[a] = math.sin(lat)
            cos_lat[a] = math.cos(lat)
        for b in range(k):
            lon = math.pi * (1.0 - 2.0 * (ii * k + b + 0.5) / (src_w * k))
            sin_lon[b] = math.sin(lon)
            cos_lon[b] = math.cos(lon)
        for a in range(k):
            for b in range(k):
                x = sin_lon[b] * cos_lat[a]
                y = sin_lat[a]
                z = cos_lon[b] * cos_lat[a]
                _deposit(x, y, z, w_row[a], excess, e, transform, face_axes, n, acc, hit)


@njit(**JIT)
def scatter_bright_probe(excess, texels, src_h, src_w, k, transform, face_axes, n, acc, hit):
    """scatter_bright for an angular probe: sub-texel solid angle from the Jacobian pi sin(pi r) / r."""
    for e in range(texels.shape[0]):
        idx = texels[e]
        jj = idx // src_w
        ii = idx - jj * src_w
        for a in range(k):
            for b in range(k):
                da = 2.0 / (src_w * k)
                db = 2.0 / (src_h * k)
                pa = (ii * k + b + 0.5) * da - 1.0
                pb = 1.0 - (jj * k + a + 0.5) * db
                rr = math.sqrt(pa * pa + pb * pb)
                if rr > 1.0:
                    continue
                sr = math.sin(math.pi * rr) / rr if rr > 1e-12 else math.pi
                w = math.pi * sr * da * db
                _deposit(sr * pa, sr * pb, math.cos(math.pi * rr), w, excess, e, transform, face_axes, n, acc, hit)


@njit(**JIT)
def scatter_bright_cube(excess, texels, src_w, k, transform, face_axes, n, acc, hit):
    """scatter_bright for a cube input of face size M = src_w: exact Girard sub-texel solid angles."""
    mk = src_w * k
    hstep = 2.0 / mk
    for e in range(texels.shape[0]):
        idx = texels[e]
        f = idx // (src_w * src_w)
        rem = idx - f * src_w * src_w
        jj = rem // src_w
        ii = rem - jj * src_w
        c = face_axes[f, 0]
        u = face_axes[f, 1]
        v = face_axes[f, 2]
        for a in range(k):
            for b in range(k):
                s0 = 2.0 * (ii * k + b) / mk - 1.0
                t0 = 2.0 * (jj * k + a) / mk - 1.0
                w = _rect(s0, t0, s0 + hstep, t0 + hstep)
                sm = s0 + 0.5 * hstep
                tm = t0 + 0.5 * hstep
                x = c[0] + sm * u[0] + tm * v[0]
                y = c[1] + sm * u[1] + tm * v[1]
                z = c[2] + sm * u[2] + tm * v[2]
                _deposit(x, y, z, w, excess, e, transform, face_axes, n, acc, hit)


# ---------------------------------------------------------------------------------------------
# Lat-long -> smaller lat-long: exact separable overlap
#
# Output row j spans [v0, v1], column i spans [u0, u1]. The overlap of input texel (J, I) has
# solid angle (2 pi du) (cos theta_a - cos theta_b), a product of a u-length and a band term,
# so L(j, i) = sum L_JI du_I dc_J / sum du_I dc_J is exact (energy and constants kept).


def latlong_overlap(src, h2, w2):
    """src (H, W, C) float32 C-contiguous -> (h2, w2, C) float32 by exact overlap (any h2, w2);
    rows run on threads."""
    out = np.empty((h2, w2, src.shape[2]), dtype=np.float32)
    run_rows(latlong_overlap_rows, h2, src, out, min_rows=8)
    return out


@njit(**JIT)
def latlong_overlap_rows(src, out, row0, row1):
    """Rows row0 .. row1 - 1 of :func:`latlong_overlap` into out (h2, w2, C)."""
    h = src.shape[0]
    w = src.shape[1]
    nc = src.shape[2]
    h2 = out.shape[0]
    w2 = out.shape[1]
    acc = np.zeros(nc, dtype=np.float64)
    for j in range(row0, row1):
        v0 = j / h2
        v1 = (j + 1) / h2
        jj0 = int(math.floor(v0 * h))
        jj1 = min(int(math.ceil(v1 * h)), h)
        for i in range(w2):
            u0 = i / w2
            u1 = (i + 1) / w2
            ii0 = int(math.floor(u0 * w))
            ii1 = min(int(math.ceil(u1 * w)), w)
            acc[:] = 0.0
            wsum = 0.0
            for jj in range(jj0, jj1):
                a0 = max(v0, jj / h)
                a1 = min(v1, (jj + 1) / h)
                if a1 <= a0:
                    continue
                dc = math.cos(math.pi * a0) - math.cos(math.pi * a1)
                for ii in range(ii0, ii1):
                    b0 = max(u0, ii / w)
                    b1 = min(u1, (ii + 1) / w)
                    if b1 <= b0:
                        continue
                    wt = dc * (b1 - b0)
                    wsum += wt
                    for ch in range(nc):
                        acc[ch] += wt * src[jj, ii, ch]
            for ch in range(nc):
                out[j, i, ch] = acc[ch] / wsum


# ---------------------------------------------------------------------------------------------
# Cube -> lat-long: gather
#
# Output texel (j, i) of an H x W lat-long is split into my x mx(j) sub-cells, each with its
# exact solid angle w (lat-long formula on the refined grid) and the value of the cube texel
# that holds its centre: L(j, i) = sum w s L / sum w s, with the balancing scale
# s_k = Omega_k / (solid angle cube texel k received) so that every cube texel contributes its
# exact energy (one Sinkhorn-Knopp step). Sub-cells are smaller than the smallest cube texel.


@njit(**JIT)
def _latlong_texel(faces, scale, coverage, height, width, j, i, my, mx, sub_omega, face_axes, acc):
    """Sub-cell sums of lat-long texel (j, i): acc[:C] += w s L, acc[C] += w s (s = scale[k] of
    the flat cube texel k, or 1); coverage[k] += w when coverage is non-empty (serial use)."""
    m = faces.shape[1]
    nc = faces.shape[3]
    use_scale = scale.shape[0] > 0
    use_cov = coverage.shape[0] > 0
    for a in range(my):
        r = j * my + a
        lat = math.pi * (0.5 - (r + 0.5) / (height * my))
        sl = math.sin(lat)
        cl = math.cos(lat)
        w = sub_omega[r, mx]
        for b in range(mx):
            u = (i * mx + b + 0.5) / (width * mx)
            lon = math.pi * (1.0 - 2.0 * u)
            f, jj, ii = _locate_inlined(math.sin(lon) * cl, sl, math.cos(lon) * cl, face_axes, m)
            k = (f * m + jj) * m + ii
            if use_cov:
                coverage[k] += w
            ws = w * scale[k] if use_scale else w
            for ch in range(nc):
                acc[ch] += ws * faces[f, jj, ii, ch]
            acc[nc] += ws


@njit(**JIT)
def coverage_latlong(faces, height, width, my, mx_rows, sub_omega, face_axes):
    """(6 M M,) float64: the sub-cell solid angle each cube texel received (serial)."""
    m = faces.shape[1]
    cov = np.zeros(6 * m * m, dtype=np.float64)
    none = np.empty(0, dtype=np.float64)
    acc = np.zeros(faces.shape[3] + 1, dtype=np.float64)
    for j in range(height):
        for i in range(width):
            _latlong_texel(faces, none, cov, height, width, j, i, my, mx_rows[j], sub_omega, face_axes, acc)
    return cov


def gather_latlong(faces, scale, height, width, my, mx_rows, sub_omega, face_axes):
    """faces (6, M, M, C) float32 -> (height, width, C) float32 lat-long; scale (6 M M,) from
    the balancing step (Omega_k / coverage_k), or empty for none. Rows run on threads."""
    out = np.empty((height, width, faces.shape[3]), dtype=np.float32)
    run_rows(gather_latlong_rows, height, faces, scale, my, mx_rows, sub_omega, face_axes, out, min_rows=4)
    return out


@njit(**JIT)
def gather_latlong_rows(faces, scale, my, mx_rows, sub_omega, face_axes, out, row0, row1):
    """Rows row0 .. row1 - 1 of :func:`gather_latlong` into out (height, width, C)."""
    nc = faces.shape[3]
    height = out.shape[0]
    width = out.shape[1]
    none = np.empty(0, dtype=np.float64)
    acc = np.zeros(nc + 1, dtype=np.float64)
    for j in range(row0, row1):
        for i in range(width):
            acc[:] = 0.0
            _latlong_texel(faces, scale, none, height, width, j, i, my, mx_rows[j], sub_omega, face_axes, acc)
            for ch in range(nc):
                out[j, i, ch] = acc[ch] / acc[nc]


@njit(**JIT)
def scatter_bright_latlong(excess, texels, m, k, face_axes, height, width, acc):
    """acc (height, width, C) float64 += energy of the bright cube texels' k x k sub-texels
    (exact Girard solid angles), each deposited in the lat-long texel holding its centre
    (the cube -> lat-long counterpart of scatter_bright). excess (6 M M, C) float32."""
    nc = excess.shape[1]
    mk = m * k
    hstep = 2.0 / mk
    for e in range(texels.shape[0]):
        idx = texels[e]
        f = idx // (m * m)
        rem = idx - f * m * m
        jj = rem // m
        ii = rem - jj * m
        c = face_axes[f, 0]
        u = face_axes[f, 1]
        v = face_axes[f, 2]
        for a in range(k):
            t0 = 2.0 * (jj * k + a) / mk - 1.0
            for b in range(k):
                s0 = 2.0 * (ii * k + b) / mk - 1.0
                w = _rect(s0, t0, s0 + hstep, t0 + hstep)
                sm = s0 + 0.5 * hstep
                tm = t0 + 0.5 * hstep
                x = c[0] + sm * u[0] + tm * v[0]
                y = c[1] + sm * u[1] + tm * v[1]
                z = c[2] + sm * u[2] + tm * v[2]
                norm = math.sqrt(x * x + y * y + z * z)
                uu = 0.5 * (1.0 - math.atan2(x, z) / math.pi)
                vv = 0.5 - math.asin(min(1.0, max(-1.0, y / norm))) / math.pi
                i = min(max(int(math.floor(uu * width)), 0), width - 1)
                j = min(max(int(math.floor(vv * height)), 0), height - 1)
                for ch in range(nc):
                    acc[j, i, ch] += excess[idx, ch] * w
