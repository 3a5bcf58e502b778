"""Area-correct resampling of environment maps to a cube (and of a cube to a lat-long).

Each output texel T gets the solid-angle-weighted mean of the input over T's footprint,

    L(T) = integral_T L(omega) d(omega) / Omega(T),

for a piecewise-constant input (every input texel a constant over its footprint):

* cube -> cube without rotation (any sizes, up or down): exact. Output and input texels of the
  same face are axis-aligned rectangles in (s, t); each overlap is weighted by the exact solid
  angle of the intersection rectangle (:func:`cubebake.cubemap.rectangle_solid_angle`).
* lat-long -> smaller lat-long (a pre-reduction of inputs much finer than the output): exact
  separable overlap.
* lat-long, angular probe, or a rotated / mirrored cube -> cube: the input is split into a
  background (each texel's channel sum capped at BRIGHT_FACTOR times the map's mean) and the
  excess of the few bright texels. The background is integrated by a midpoint rule with exact
  weights: T is split into q x q face sub-rectangles (at most half an input texel wide), each
  weighted by its exact solid angle and valued by the input texel holding its centre, followed
  by one balancing step (Sinkhorn-Knopp) that scales each input texel's samples by
  Omega_k / (its sampled solid angle). The bright excess is scattered: each bright texel is
  split into sub-texels (at most 1/8 of the smallest output texel) carrying their exact solid
  angles, whose energy is deposited in the output texel holding their centre, and added as
  E(T) / Omega(T). So a sun's energy is kept exactly and lands within 1/8 texel, where a fixed
  4 x 4 point sampling moved it by percents.

A constant map stays constant to float rounding (weights are normalized per output texel);
the energy sum_T L(T) Omega(T) equals the input's sum_k L_k Omega_k exactly for cube -> cube and
to under 0.1 % otherwise (worst 0.07 % over the team's maps at N = 16, 64, 512; the test bound
is tests/tolerances.ENERGY).

Orientation: ``rotate_y`` (degrees, right-handed about +Y: +Z turns towards +X) and then
``mirror_x`` (x -> -x) act on input directions: the input seen along d appears in the output
along M R_y d. The default is the identity.

Determinism: the row kernels (run on threads over disjoint row ranges) write each output element
(a sample, an output texel) from one call; the scatters (the solid angle each input texel
received, the bright texels) run serially in a fixed order; results are bit-identical at any
thread count.
"""

from __future__ import annotations

import math

import numpy as np

from . import cubemap
from .errors import SettingsError
from .settings import MAX_FACE_SIZE

_MIN_EXTENT = math.sqrt(2.0) / 3.0  # smallest angular extent of a texel, in units of 2 / N


def check_size(size, what="face size") -> int:
    """``size`` as an int when it is a whole number in 1 .. MAX_FACE_SIZE, else SettingsError
    naming ``what`` (the --size flag's rule)."""
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
        raise SettingsError(f"{what} must be a positive whole number, got {size!r}", fix="pass --size N with N >= 1")
    if size > MAX_FACE_SIZE:
        raise SettingsError(
            f"{what} {size} is larger than the limit {MAX_FACE_SIZE}", fix=f"pass --size N with N <= {MAX_FACE_SIZE}"
        )
    return int(size)


def orientation_matrix(rotate_y: float = 0.0, mirror_x: bool = False) -> np.ndarray:
    """The (3, 3) float64 matrix M R_y that maps input directions to output directions.

    R_y(theta) = [[cos, 0, sin], [0, 1, 0], [-sin, 0, cos]] (right-handed; 90 degrees takes +Z
    to +X); M = diag(-1, 1, 1) when mirror_x. Exact for multiples of 90 degrees.
    """
    if not math.isfinite(rotate_y):
        raise SettingsError(
            f"--rotate-y must be finite, got {rotate_y!r}", fix="pass an angle in degrees, e.g. --rotate-y 90"
        )
    q = float(rotate_y) % 360.0
    exact = {0.0: (1.0, 0.0), 90.0: (0.0, 1.0), 180.0: (-1.0, 0.0), 270.0: (0.0, -1.0)}
    c, s = exact.get(q, (math.cos(math.radians(q)), math.sin(math.radians(q))))
    rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]], dtype=np.float64)
    if mirror_x:
        rot = rot * np.array([[-1.0], [1.0], [1.0]])  # M R_y: the x row negated
    return rot


def _row_max_cos(height: int) -> np.ndarray:
    """Largest cos(latitude) within each of ``height`` lat-long rows: (height,) float64."""
    lat_top = np.pi * (0.5 - np.arange(height) / height)
    lat_bot = np.pi * (0.5 - (np.arange(height) + 1) / height)
    straddles = (lat_top >= 0) & (lat_bot <= 0)
    return np.where(straddles, 1.0, np.maximum(np.cos(lat_top), np.cos(lat_bot)))


def _sub_omega(rows: int, width: int, kmax: int) -> np.ndarray:
    """(rows, kmax + 1) float64: solid angle of one sub-texel of sub-row r when a texel of the
    width-texel row is split k ways: (2 pi / (width k)) (cos(pi r / rows) - cos(pi (r+1) / rows))."""
    band = cubemap.latlong_solid_angles(rows, 1)  # 2 pi (cos - cos) for a full-width cell
    k = np.arange(kmax + 1, dtype=np.float64)
    k[0] = 1.0
    return np.ascontiguousarray(band[:, None] / (width * k[None, :]))


def to_cube(envmap, size: int, rotate_y: float = 0.0, mirror_x: bool = False) -> np.ndarray:
    """Resample an :class:`~cubebake.layouts.EnvMap` to a cube of face size ``size``.

    envmap : EnvMap of kind "cube" (pixels (6, M, M, 3)), "latlong" (H, W, 3), "probe" (H, W, 3)
        or "octahedral" (S, S, 3), float32 linear radiance (octahedral maps: the balanced midpoint
        rule of :func:`octahedral_to_cube`, without the bright split).
    size : output face size N (1 .. MAX_FACE_SIZE), any value (not only powers of two).
    rotate_y, mirror_x : orientation applied to input directions (see the module docstring).
    Returns faces : ndarray (6, N, N, 3) float32, face table of :mod:`cubebake.cubemap`.

    Steps: an input much finer than the output is first reduced exactly (lat-long to
    PREREDUCE N rows by the separable overlap; a rotated cube to PREREDUCE N faces by the
    rectangle overlap), which bounds the work; then :func:`project` samples it onto the N-texel
    cube. (The reduction moves small sources by up to one reduced texel, 1 / PREREDUCE of an
    output texel or less.)
    """
    from .kernels import resample as kernels

    n = check_size(size)
    transform = orientation_matrix(rotate_y, mirror_x)
    src = np.ascontiguousarray(envmap.pixels, dtype=np.float32)
    kind = envmap.kind
    if kind == "octahedral":
        return octahedral_to_cube(src, n, transform)
    if kind == "cube":
        if np.array_equal(transform, np.eye(3)):
            return kernels.cube_overlap(src, n)
        if src.shape[1] > PREREDUCE * n:
            src = kernels.cube_overlap(src, PREREDUCE * n)
    elif kind == "latlong":
        if src.shape[0] > PREREDUCE * n:
            h2 = PREREDUCE * n
            src = kernels.latlong_overlap(src, h2, max(1, round(src.shape[1] * h2 / src.shape[0])))
    elif kind != "probe":
        raise ValueError(f"to_cube: unknown envmap kind {kind!r}")
    return project(src, kind, n, transform)


def project(src: np.ndarray, kind: str, n: int, transform: np.ndarray) -> np.ndarray:
    """Project src (lat-long / probe (H, W, 3), or cube (6, M, M, 3)) onto an n-texel cube.
    Returns (6, n, n, 3) float32.

    The input is split per texel into a background, whose channel sum is capped at
    BRIGHT_FACTOR times the map's mean, and the bright excess above the cap (same colour).
    The background goes through the exact-weight gather with balancing; the excess of the
    (few) bright texels through the exact-energy scatter (see :mod:`cubebake.kernels.resample`);
    the two add up. A constant map has no bright texels and stays constant.
    """
    from .kernels import resample as kernels

    if kind == "cube":
        m = src.shape[1]
        src_h, src_w, code = m, m, 2
        input_extent = 2.0 * _MIN_EXTENT / m  # smallest cube texel
        largest_input = 2.0 / m
        omega = np.broadcast_to(cubemap.texel_solid_angles(m)[None, :, :, None], src.shape[:3] + (1,))
    else:
        src_h, src_w = src.shape[:2]
        code = 0 if kind == "latlong" else 1
        if kind == "latlong":
            input_extent = np.pi / src_h
            largest_input = max(np.pi / src_h, 2.0 * np.pi / src_w)
            omega = cubemap.latlong_solid_angles(src_h, src_w)[:, None, None]
        else:
            input_extent = largest_input = 2.0 * np.pi / src_w
            a = 2.0 * (np.arange(src_w) + 0.5) / src_w - 1.0
            b = 1.0 - 2.0 * (np.arange(src_h) + 0.5) / src_h
            omega = (cubemap.probe_solid_angle_density(a[None, :], b[:, None]) * (4.0 / (src_w * src_h)))[..., None]
    omega_flat = np.ascontiguousarray(np.broadcast_to(omega, src.shape[:-1] + (1,)).reshape(-1))
    src_flat = src.reshape(-1, 3)
    total = (src_flat[:, 0].astype(np.float64) + src_flat[:, 1]) + src_flat[:, 2]  # = sum(axis=1), faster
    mean = float((total * omega_flat).sum() / max(omega_flat.sum(), 1e-300))
    cap = BRIGHT_FACTOR * mean
    # texels with no solid angle (a probe's corners) carry nothing, bright or not
    bright = np.flatnonzero((total > cap) & (omega_flat > 0.0)) if mean > 0.0 else np.zeros(0, np.int64)
    # background = the input with bright texels scaled down to the cap; excess (B, 3) = the rest
    # of the bright texels (zero for every other texel). Only the bright rows are computed (in
    # float64, then stored float32).
    background = src_flat.copy()
    excess = np.zeros((bright.size, 3), dtype=np.float32)
    if bright.size:
        bright_rgb = src_flat[bright].astype(np.float64)
        capped = bright_rgb * (cap / total[bright])[:, None]
        background[bright] = capped.astype(np.float32)
        excess[:] = bright_rgb - capped

    largest = 2.0 / n  # the face-centre texel's angular extent
    q0 = max(2, int(math.ceil(2.0 * largest / input_extent - 1e-9)))
    inverse = np.ascontiguousarray(transform.T)
    axes = cubemap.FACE_AXES
    faces = _gather(
        background, scale_source=omega_flat, code=code, src_h=src_h, src_w=src_w, n=n, inverse=inverse, q=q0
    )
    if bright.size:
        k = max(1, int(math.ceil(8.0 * largest_input / (2.0 * _MIN_EXTENT / n) - 1e-9)))
        acc = np.zeros((6, n, n, 3), dtype=np.float64)
        hit = np.zeros(6 * n * n, dtype=np.uint8)
        kernels.scatter_bright(
            excess, bright.astype(np.int64), code, src_h, src_w, k, np.ascontiguousarray(transform), axes, n, acc, hit
        )
        # add E(T) / Omega(T) where energy landed (elsewhere faces + 0 = faces exactly)
        acc_flat = acc.reshape(-1, 3)
        touched = np.flatnonzero(hit)
        omega_t = cubemap.texel_solid_angles(n).reshape(-1)[touched % (n * n)]
        faces_flat = faces.reshape(-1, 3)
        faces_flat[touched] = (faces_flat[touched] + acc_flat[touched] / omega_t[:, None]).astype(np.float32)
    return faces


def _gather(background, scale_source, code, src_h, src_w, n, inverse, q):
    """The balanced midpoint gather of the background: (6, n, n, 3) float32.

    The solid angle each input texel received is accumulated serially in sample order; then each
    output texel reduces its samples with the balancing scale Omega_k / Omega_hat_k (rows on
    threads). A lat-long input reads its samples' input texels from index tables (built from the
    angle tables of :func:`_latlong_tables` by the coverage kernel) in both passes; other inputs
    keep up to SAMPLE_BUFFER samples in buffers (larger outputs are processed in row chunks,
    sampled twice).
    """
    from .kernels import resample as kernels
    from .kernels._threads import run_rows

    cov = np.zeros(background.shape[0], dtype=np.float64)
    out = np.empty((6, n, n, 3), dtype=np.float32)
    rows = 6 * n
    if code == 0:
        sigma, theta, lon_side, lat_side, lon_top, lat_top, weights = _latlong_tables(n, inverse, q)
        g = n * q
        index = np.int32 if src_h * src_w < 2**31 else np.int64  # flat input texel indices
        row_side, k_top, k_bottom = (np.empty((g, g), dtype=index) for _ in range(3))
        column_side = np.empty((4, g), dtype=index)
        kernels.latlong_index_coverage(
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
        )
        indices = (src_w, row_side, column_side, k_top, k_bottom, weights)
        scale = np.divide(scale_source, cov, out=np.zeros_like(cov), where=cov > 0.0)
        run_rows(kernels.latlong_reduce_rows, rows, background, scale, n, q, *indices, out, min_rows=4)
        return out
    axes = cubemap.FACE_AXES
    per_row = n * q * q
    chunk = max(1, min(rows, SAMPLE_BUFFER // per_row))
    kbuf = np.empty(chunk * per_row, dtype=np.int64)
    wbuf = np.empty(chunk * per_row, dtype=np.float64)
    spans = [(r, min(r + chunk, rows)) for r in range(0, rows, chunk)]

    def sample(r0, r1):
        run_rows(
            kernels.sample_rows,
            rows,
            code,
            src_h,
            src_w,
            n,
            inverse,
            q,
            axes,
            r0,
            kbuf,
            wbuf,
            min_rows=4,
            row_range=(r0, r1),
        )

    for r0, r1 in spans:
        sample(r0, r1)
        kernels.accumulate(kbuf, wbuf, (r1 - r0) * per_row, cov)
    scale = np.divide(scale_source, cov, out=np.zeros_like(cov), where=cov > 0.0)
    for r0, r1 in spans:
        if len(spans) > 1:
            sample(r0, r1)
        run_rows(
            kernels.reduce_rows, rows, background, scale, kbuf, wbuf, n, q, r0, out, min_rows=4, row_range=(r0, r1)
        )
    return out


def _latlong_tables(n, inverse, q) -> tuple:
    """The angle tables of the lat-long sample kernels (see cubebake.kernels.resample):
    (sigma, theta, lon_side (g,), lat_side, lon_top, lat_top, weights (g, g)) float64, g = n q.

    The angles of the sub-sample grid are tabulated once (they are the same on the four side
    faces up to a longitude offset, and on +-Y up to a mirror), which saves the per-sample
    atan2 / asin. ``inverse`` is (M R_y(theta))^T; the input longitude is sigma lon - theta.
    """
    from .kernels._threads import thread_count

    forward = inverse.T  # M R_y(theta)
    sigma = -1.0 if np.linalg.det(forward) < 0 else 1.0
    rot = forward * np.array([[sigma], [1.0], [1.0]])  # R_y(theta)
    theta = math.atan2(rot[0, 2], rot[0, 0])
    g = n * q
    edges = np.linspace(-1.0, 1.0, g + 1)
    c = 0.5 * (edges[:-1] + edges[1:])
    s, t = c[None, :], c[:, None]
    lon_side = np.arctan(c)

    def side_and_top_longitudes():
        lat_side = np.ascontiguousarray(np.arctan2(-t, np.sqrt(1.0 + s * s)))  # (g, 1) with (1, g): (g, g)
        lon_top = np.ascontiguousarray(np.arctan2(s * np.ones((g, g)), t * np.ones((g, g))))
        return lat_side, lon_top

    def top_latitudes_and_weights():
        lat_top = np.ascontiguousarray(np.arctan2(1.0, np.sqrt(s * s + t * t)))
        corner = cubemap.corner_area(edges[None, :], edges[:, None])
        weights = np.ascontiguousarray(corner[1:, 1:] - corner[1:, :-1] - corner[:-1, 1:] + corner[:-1, :-1])
        return lat_top, weights

    # two independent halves of the tables; numpy releases the GIL, so a large grid uses 2 threads
    if g >= 256 and thread_count() > 1:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(1) as pool:
            other = pool.submit(side_and_top_longitudes)
            lat_top, weights = top_latitudes_and_weights()
            lat_side, lon_top = other.result()
    else:
        lat_side, lon_top = side_and_top_longitudes()
        lat_top, weights = top_latitudes_and_weights()
    return sigma, theta, lon_side, lat_side, lon_top, lat_top, weights


SAMPLE_BUFFER = 1 << 23
"""Largest number of midpoint samples held at once (8 Mi: 128 MiB of index + weight) for inputs
other than lat-long (whose samples are recomputed, never buffered)."""

BRIGHT_FACTOR = 8.0
"""Texels whose channel sum exceeds BRIGHT_FACTOR x the map's mean are bright (scattered)."""


PREREDUCE = 16
"""Inputs finer than PREREDUCE texels per output texel are first reduced exactly (see to_cube)."""


def reduce_cube(faces: np.ndarray, size: int) -> np.ndarray:
    """A cube (6, M, M, C) float32 (any C) at face size ``size`` by the exact overlap of the
    texels' areas on each face (face coordinates: each output texel is the mean of the input
    texels' parts it covers; for size <= M the usual box reduction, exact for any ratio)."""
    from .kernels import resample as kernels

    return kernels.cube_overlap(np.ascontiguousarray(faces, dtype=np.float32), check_size(size))


def complete_chain(levels) -> list[np.ndarray]:
    """A cube MIP chain completed down to 1 x 1 faces: ``levels`` (6, max(N >> m, 1), ..., C)
    float32, then each missing level the exact area average (:func:`reduce_cube`) of the one above
    (a 2 x 2 box weighted by the texels' areas for even sizes). What OpenEXR's MIP-mapped cube
    file needs below a short chain (cubebake.io.exr)."""
    faces = [np.ascontiguousarray(level, dtype=np.float32) for level in levels]
    n = faces[0].shape[1]
    while len(faces) < int(n).bit_length():
        faces.append(reduce_cube(faces[-1], max(faces[-1].shape[1] >> 1, 1)))
    return faces


def reduce_latlong(pixels: np.ndarray, height: int, width: int) -> np.ndarray:
    """A lat-long image (H, W, C) float32 at height x width texels by the exact overlap of the
    texels' rectangles in (longitude, latitude) (each output texel the solid-angle-weighted mean
    of the input texels' parts it covers)."""
    from .kernels import resample as kernels

    return kernels.latlong_overlap(np.ascontiguousarray(pixels, dtype=np.float32), int(height), int(width))


def cube_to_latlong(faces: np.ndarray, height: int) -> np.ndarray:
    """Resample a cube to a lat-long image of ``height`` x 2 ``height`` texels.

    faces : ndarray (6, M, M, C) float32 (any C), face table.
    Returns ndarray (height, 2 height, C) float32 in OpenEXR's LatLong mapping
    (:func:`cubebake.cubemap.latlong_to_direction`). Each output texel is the solid-angle-weighted
    mean over sub-cells finer than the smallest cube texel, balanced so that every cube texel
    contributes its exact energy (see the kernel's derivation).
    """
    from .kernels import resample as kernels

    h = check_size(height, "lat-long height")
    faces = np.ascontiguousarray(faces, dtype=np.float32)
    if faces.ndim != 4 or faces.shape[0] != 6 or faces.shape[1] != faces.shape[2]:
        raise ValueError(f"cube_to_latlong: faces must have shape (6, N, N, C), got {faces.shape}")
    w = 2 * h
    m = faces.shape[1]
    smallest = 2.0 * _MIN_EXTENT / m
    my = max(1, int(math.ceil(np.pi / h / smallest - 1e-9)))
    mx_rows = np.array(
        [max(1, int(math.ceil(2.0 * np.pi / w * c / smallest - 1e-9))) for c in _row_max_cos(h)], dtype=np.int64
    )
    sub_omega = _sub_omega(h * my, w, int(mx_rows.max()))
    # background / bright split as in project(): the bright excess is scattered exactly
    c = faces.shape[3]
    flat = faces.reshape(-1, c).astype(np.float64)
    omega = np.broadcast_to(cubemap.texel_solid_angles(m)[None], (6, m, m)).reshape(-1)
    total = flat.sum(axis=1)
    mean = float((total * omega).sum() / omega.sum())
    cap = BRIGHT_FACTOR * mean
    bright = np.flatnonzero(total > cap) if mean > 0.0 else np.zeros(0, np.int64)
    background = flat.copy()
    background[bright] *= (cap / total[bright])[:, None]
    excess = np.ascontiguousarray((flat - background).astype(np.float32))
    background = np.ascontiguousarray(background.astype(np.float32).reshape(faces.shape))
    cov = kernels.coverage_latlong(background, h, w, my, mx_rows, sub_omega, cubemap.FACE_AXES)
    scale = np.divide(omega, cov, out=np.zeros_like(cov), where=cov > 0.0)
    out = kernels.gather_latlong(background, scale, h, w, my, mx_rows, sub_omega, cubemap.FACE_AXES)
    if bright.size:
        k = max(1, int(math.ceil(8.0 * (2.0 / m) / (np.pi / h) - 1e-9)))
        acc = np.zeros((h, w, c), dtype=np.float64)
        kernels.scatter_bright_latlong(excess, bright.astype(np.int64), m, k, cubemap.FACE_AXES, h, w, acc)
        out = (out + acc / cubemap.latlong_solid_angles(h, w)[:, None, None]).astype(np.float32)
    return out


# ---------------------------------------------------------------------------------------------
# Octahedral maps (cubebake.octahedral)

OCTAHEDRAL_SAMPLES = 1 << 21
"""Midpoint samples the octahedral resamplers hold at a time (rows of output texels in chunks)."""


def _balanced_gather(pixels, omega_in, index_of, weights, out_texels, q, count):
    """The balanced midpoint rule of this module for a per-texel indexed input, in numpy.

    pixels (K, C) float64 input, omega_in (K,) its exact solid angles; index_of(first, end) ->
    (samples (count_rows q q,) int64 input texel of each sample of output texels first .. end - 1);
    weights(first, end) -> their exact sub-cell solid angles. Output (out_texels, C) float64:
    sum_s w_s beta_k L_k / sum_s w_s beta_k, beta_k = Omega_k / (the solid angle k received).
    """
    chunk = max(1, count // (q * q))
    spans = [(t, min(t + chunk, out_texels)) for t in range(0, out_texels, chunk)]
    received = np.zeros(pixels.shape[0])
    for first, end in spans:  # serial, in sample order: the same sums at any thread count
        received += np.bincount(index_of(first, end), weights(first, end), minlength=pixels.shape[0])
    beta = np.divide(omega_in, received, out=np.zeros_like(received), where=received > 0.0)
    out = np.empty((out_texels, pixels.shape[1]))
    for first, end in spans:
        k = index_of(first, end)
        w = (weights(first, end) * beta[k]).reshape(end - first, q * q)
        values = pixels[k].reshape(end - first, q * q, -1)
        total = w.sum(axis=1)
        out[first:end] = np.einsum("ts,tsc->tc", w, values) / np.where(total > 0.0, total, 1.0)[:, None]
    return out


def cube_to_octahedral(faces: np.ndarray, side: int) -> np.ndarray:
    """Resample a cube (6, M, M, C) float32 (any C) to a plain side x side octahedral map (no gutter):
    (side, side, C) float32, each texel the solid-angle-weighted mean of the cube over its footprint.

    The balanced midpoint rule of :func:`project`: each output texel is split into q x q sub-cells
    (the texels of the side q map, whose exact solid angles are octahedral.texel_solid_angles), at
    most half the smallest cube texel wide, each valued by the cube texel holding its centre
    direction, then one balancing step scales each cube texel's samples by Omega_k / (the solid
    angle it received), so each cube texel's energy goes out as a whole (up to the per-texel
    normalization, which keeps a constant map constant).
    """
    from . import octahedral

    side = check_size(side, "octahedral side")
    faces = np.ascontiguousarray(faces, dtype=np.float32)
    m, c = faces.shape[1], faces.shape[3]
    largest = octahedral.TEXEL_ANGLE * 2.0 / side
    q = max(2, int(math.ceil(2.0 * largest / (2.0 * _MIN_EXTENT / m) - 1e-9)))
    g = side * q
    sub = octahedral.texel_centers(g)
    sub_omega = octahedral.texel_solid_angles(g) if g <= 4096 else None
    rows_of = np.arange(side * side) // side
    cols_of = np.arange(side * side) % side
    offsets = np.arange(q)

    def grid_index(first, end):  # (texels, q, q) rows and columns of the sub-cells, in texel order
        r = rows_of[first:end, None, None] * q + offsets[None, :, None]
        cc = cols_of[first:end, None, None] * q + offsets[None, None, :]
        return np.broadcast_arrays(r, cc)

    def index_of(first, end):
        r, cc = grid_index(first, end)
        d = octahedral.to_direction(sub[cc], sub[r])
        f, s, t = cubemap.direction_to_face_uv(d)
        i = cubemap.face_coordinate_to_index(s, m)
        j = cubemap.face_coordinate_to_index(t, m)
        return ((f * m + j) * m + i).reshape(-1)

    def weights(first, end):
        r, cc = grid_index(first, end)
        if sub_omega is not None:
            return sub_omega[r, cc].reshape(-1)
        e = np.linspace(-1.0, 1.0, g + 1)  # the same closed form, per sub-cell
        return octahedral.rectangle_solid_angle(e[cc], e[r], e[cc + 1], e[r + 1]).reshape(-1)

    omega_in = np.broadcast_to(cubemap.texel_solid_angles(m)[None], (6, m, m)).reshape(-1)
    pixels = faces.reshape(-1, c).astype(np.float64)
    out = _balanced_gather(pixels, omega_in, index_of, weights, side * side, q, OCTAHEDRAL_SAMPLES)
    return out.reshape(side, side, c).astype(np.float32)


def octahedral_to_cube(pixels: np.ndarray, n: int, transform: np.ndarray | None = None) -> np.ndarray:
    """Resample a plain octahedral map (S, S, C) float32 to an n-face cube (6, n, n, C) float32 by the
    balanced midpoint rule (sub-cells of the face grid with their exact solid angles, each valued
    by the octahedral texel holding its direction, turned back by ``transform``'s inverse)."""
    from . import octahedral

    n = check_size(n)
    pixels = np.ascontiguousarray(pixels, dtype=np.float32)
    side, c = pixels.shape[0], pixels.shape[2]
    inverse = np.eye(3) if transform is None else np.asarray(transform, dtype=np.float64).T
    smallest = octahedral.MIN_STRETCH * 2.0 / side
    q = max(2, int(math.ceil(2.0 * (2.0 / n) / smallest - 1e-9)))
    g = n * q
    sub = cubemap.texel_centers(g)
    sub_omega = cubemap.texel_solid_angles(g)
    texel = np.arange(6 * n * n)
    face_of, rows_of, cols_of = texel // (n * n), (texel // n) % n, texel % n
    offsets = np.arange(q)

    def grid_index(first, end):
        r = rows_of[first:end, None, None] * q + offsets[None, :, None]
        cc = cols_of[first:end, None, None] * q + offsets[None, None, :]
        f = np.broadcast_to(face_of[first:end, None, None], r.shape[:1] + (q, q))
        return np.broadcast_arrays(f, r, cc)

    def index_of(first, end):
        f, r, cc = grid_index(first, end)
        d = np.einsum("...j,ij->...i", cubemap.face_uv_to_direction(f, sub[cc], sub[r]), inverse)  # no BLAS
        a, b = octahedral.from_direction(d)
        i = cubemap.face_coordinate_to_index(a, side)
        j = cubemap.face_coordinate_to_index(b, side)
        return (j * side + i).reshape(-1)

    def weights(first, end):
        _, r, cc = grid_index(first, end)
        return sub_omega[r, cc].reshape(-1)

    omega_in = octahedral.texel_solid_angles(side).reshape(-1)
    flat = pixels.reshape(-1, c).astype(np.float64)
    out = _balanced_gather(flat, omega_in, index_of, weights, 6 * n * n, q, OCTAHEDRAL_SAMPLES)
    return out.reshape(6, n, n, c).astype(np.float32)


def sample_cube_bilinear(faces: np.ndarray, directions) -> np.ndarray:
    """A seamless bilinear lookup of a cube (6, N, N, C) at unit directions (..., 3): (..., C) float64.

    Each face is padded with one texel taken from the neighbouring faces (the texel holding the
    direction of the padded texel's centre, as seamless cube filtering reads across an edge), then
    interpolated bilinearly in face coordinates at the direction's (s, t); texel centres are
    returned exactly.
    """
    faces = np.asarray(faces, dtype=np.float64)
    n = faces.shape[1]
    padded = _padded_faces(faces)
    f, s, t = cubemap.direction_to_face_uv(directions)
    x = (s + 1.0) * (0.5 * n) - 0.5 + 1.0  # padded texel coordinates
    y = (t + 1.0) * (0.5 * n) - 0.5 + 1.0
    x0 = np.clip(np.floor(x).astype(np.int64), 0, n)
    y0 = np.clip(np.floor(y).astype(np.int64), 0, n)
    fx = np.clip(x - x0, 0.0, 1.0)[..., None]
    fy = np.clip(y - y0, 0.0, 1.0)[..., None]
    top = padded[f, y0, x0] * (1.0 - fx) + padded[f, y0, x0 + 1] * fx
    bottom = padded[f, y0 + 1, x0] * (1.0 - fx) + padded[f, y0 + 1, x0 + 1] * fx
    return top * (1.0 - fy) + bottom * fy


def _padded_faces(faces: np.ndarray) -> np.ndarray:
    """(6, N + 2, N + 2, C): each face with a border of the neighbouring faces' texels."""
    n = faces.shape[1]
    c = (2.0 * (np.arange(n + 2) - 0.5)) / n - 1.0  # texel centres of the padded face, -1 - 1/N .. 1 + 1/N
    f = np.arange(6)[:, None, None]
    d = cubemap.face_uv_to_direction(f, c[None, None, :], c[None, :, None])
    face, s, t = cubemap.direction_to_face_uv(d)
    i = cubemap.face_coordinate_to_index(s, n)
    j = cubemap.face_coordinate_to_index(t, n)
    return faces[face, j, i]
