"""The prefiltered specular MIP chain: validation, the filtering plan, calls into the kernels.

Level m of the chain (face size ``sizes[m]``, lobe exponent ``exponents[m]``, see
:mod:`cubebake.lobes`) is the normalized-lobe convolution of the source cube,

    out(R) = (e + 1) / (2 pi) * sum_j L_j Omega_j max(R . d_j, 0) ** e,

the sum running over every source texel (centre direction d_j, exact solid angle Omega_j). The
integral runs over the sphere, across faces, so texels that meet at a cube edge agree at every
level: there are no seams to fix.

How it is evaluated (the derivations are in :mod:`cubebake.kernels.prefilter`):

* very bright texels (luminance above BRIGHT_RATIO x the median, at most BRIGHT_MAX_FRACTION of
  them) are split off (:func:`_split_bright`): the blocks below hold the source clamped to that
  threshold T, and each bright texel's excess is filtered apart, as exact point taps or merged in
  blocks at most BRIGHT_BLOCK_RATIO lobe widths wide, with the cutoff CUTOFF, so that no block of
  the rest straddles a sun;
* each level reads equal-angle blocks (:func:`block_edges`): B x B rectangles per face whose
  sides subtend pi / (2 B) along either axis, at most BLOCK_LOBE_RATIO x the lobe's angular
  standard deviation 1 / sqrt(e) and at least MIN_BLOCKS (MIN_BLOCKS_WIDE for wide lobes) per
  side (:func:`block_plan`). A block
  holds the texels whose centres lie in it (whole texels: sharing a boundary texel between two
  blocks by the fraction inside each put its centre outside both and was less accurate). Blocks are cut from the source, or from a power-of-two
  pyramid level of it whose texels are at most 1 / UNITS_PER_BLOCK of a block. A block keeps its
  exact energy, the luminance-weighted mean direction and covariance of its texel centres and a
  per-channel offset; each tap is weighted by the moment expansion of the lobe about the mean;
  where blocks would be narrower than SOURCE_BLOCK_TEXELS texels the source texels are the taps;
* taps where the lobe is below a cutoff of its peak are skipped (the rest's cutoff is larger,
  see :func:`_split_bright`: the clamped rest is at most T, so no dropped tap weighs more than
  under the single CUTOFF), with exact bounds of the cone on every face;
* levels of at least INTERPOLATE_MIN_SIZE faces whose lobe is at least 2 INTERPOLATE_SIGMA_TEXELS
  output texels wide evaluate the blocks at every other texel (and an apron beyond the face)
  and interpolate (:func:`_interpolate`); their bright taps are added at every texel;
* ``exact=True`` filters every level from the full-resolution source with EXACT_CUTOFF.
* output texels go in SIMD tiles of 4 x 4 sharing one bounding cone, rows of tiles on threads
  (cubebake.kernels._threads; each tile by one call, so results are bit-identical at any thread
  count).

Accuracy (measured by tests/test_prefilter.py and bench/bench_prefilter.py against the float64
reference in tests/reference.py, on random texels and the texels nearest the brightest one):
the fast default stays within 0.25% RMS and 0.75% max relative error per level next to an
analytic 1e4 x sun at a cube corner or on an edge and on photographed maps (bench, rooitou_park:
worst level 0.03-0.05% RMS and 0.2-0.4% max at 256 and 512 faces, 0.05% and 0.55% at a
128-face Blinn level 0); ``exact=True`` within
1e-4 (about 4e-6 measured). A constant map is reproduced to the texel-centre rule's own accuracy,
which is O(e h^2) for texel angle h (7.6e-4 for e = 128 at 64 faces, in the reference as well).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import cubemap

CUTOFF = 1e-6
"""Taps where the lobe is below this fraction of its peak are skipped (1e-4 lost 6.7% at a sun)."""

EXACT_CUTOFF = 1e-9
"""The cutoff of ``exact=True`` (1e-7 left 2.4e-4 next to a 1e4 x sun; 1e-9 costs ~30% more taps)."""

BLOCK_LOBE_RATIO = 0.8
"""Largest block width along either face axis, in units of the lobe's angular standard deviation
1 / sqrt(e) (the blocks are equal-angle, see block_edges)."""

MIN_BLOCKS = 24
"""Blocks per face side are never fewer than this (lobes of e < 92, where the 0.8-sigma rule gives
fewer: the moment expansion of a block is only good while the lobe is smooth across it) ..."""

MIN_BLOCKS_WIDE = 16
"""... or than this for wide lobes (the x^(1/8) form, e < 15: smooth across a block of 0.33 sigma
at 16 blocks). Measured on rooitou_park at 256 faces against 24: the worst level went from 0.04%
to 0.15% maximum error (a 4-face Blinn level, e = 1.7), and the wide levels, which read every
tap, from 9 M to 5 M taps for Blinn; 12 blocks reached 0.37%."""

SOURCE_BLOCK_TEXELS = 1.5
"""A level is filtered from the source texels themselves when its blocks would be narrower than
this many source texels at the face centre (wider blocks hold at least one texel centre each)."""

UNITS_PER_BLOCK = 4
"""Blocks are cut from the coarsest power-of-two pyramid level whose texels ("units") are at most
1 / UNITS_PER_BLOCK of a block wide at the face centre (the source when none is)."""

INTERPOLATE_SIGMA_TEXELS = 1.3
"""Levels whose lobe is at least 2 x this many output texels wide (1 / sqrt(e) against the texel
angle 2 / n at the face centre) are evaluated at every F-th texel and interpolated, F the largest
power of two (up to INTERPOLATE_MAX_FACTOR) that leaves the lobe this many samples wide (measured
on rooitou_park: 1.4 samples per lobe width, 6 points, added ~1e-4; 0.9 added 2.5%)."""

INTERPOLATE_MAX_FACTOR = 2
"""F = 4 at 1.4 samples per lobe width (a 256-face Blinn level 0) reached 0.7% where F = 2 at the
same samples per lobe width (a 256-face Phong level 0) stayed at 0.15%; it is not used."""

INTERPOLATE_MIN_SIZE = 256
"""... and whose face size is at least this: at fewer faces the lobe spans more of the map's own
detail per texel (rooitou_park: a 128-face Blinn level 0 at 2.8 texels per lobe width went from
0.33% to 0.77% maximum error when interpolated, a 32-face level at 3 texels from 0.09% to 0.6%;
256-face levels at 2.8 texels stay at 0.12-0.15%)."""

INTERPOLATE_POINTS = 6
"""Points of the (tensor-product Lagrange) interpolation along each axis."""

BRIGHT_RATIO = 32.0
"""Source texels of luminance above BRIGHT_RATIO x the median luminance are split (see _split_bright)."""

BRIGHT_MAX_FRACTION = 1.0 / 128.0
"""At most this fraction of the source texels becomes bright point taps (the threshold rises if needed)."""

BRIGHT_CELL = 16
"""Bright taps are grouped in cells of this many source texels per side (see _bright_taps)."""

BRIGHT_BLOCK_RATIO = 0.4
"""Bright texels are merged in blocks at most this many lobe widths 1 / sqrt(e) wide (see
bright_block_size): the moment expansion's error goes as the fourth power of the width, about
1e-5 of the bright contribution here."""

RESIDUAL_MAX_CUTOFF = 1e-5
"""Largest cutoff of the clamped rest: a uniform sky loses that fraction of the lobe's energy."""

RESIDUAL_DROP = 3e-4
"""... and a dropped rest tap weighs at most RESIDUAL_DROP x the median luminance per unit lobe
peak (the cutoff is at most RESIDUAL_DROP median / T: a dark studio with bright softboxes keeps
CUTOFF; 1e-5 there cost 0.3% RMS at e = 161)."""


@dataclass(frozen=True)
class LevelPlan:
    """How one output level is filtered.

    size : output face size; exponent : lobe exponent e; cos_cut : cos of the cutoff angle of the
    block taps; bright_cos_cut : of the bright point taps (CUTOFF);
    blocks : blocks per face side (0: the source texels themselves are the taps);
    unit_level : the pyramid level (0 = source) the blocks are cut from;
    wide : the lobe needs the x^(1/8) form of the fast log; moments : taps use the moment
    expansion (not exact: then every tap is a source texel); copy : level 0 kept as the source.
    """

    size: int
    exponent: float
    cos_cut: float
    blocks: int
    unit_level: int
    wide: bool
    moments: bool
    copy: bool = False
    bright_cos_cut: float = 1.0
    interpolate: int = 1


def pyramid_sizes(source_size: int) -> list[int]:
    """Face sizes of the pyramid levels 0, 1, ...: n_0 = N, n_{k+1} = ceil(n_k / 2), down to 1."""
    sizes = [int(source_size)]
    while sizes[-1] > 1:
        sizes.append((sizes[-1] + 1) // 2)
    return sizes


def block_edges(blocks: int) -> np.ndarray:
    """Boundaries (blocks + 1,) float64 in face coordinates of equal-angle blocks: tan(-pi/4 + b pi / (2 blocks)).

    Along a face axis the angle a block subtends, at most atan(s1) - atan(s0) (on the face's
    middle row; less towards its corners), is then pi / (2 blocks) everywhere, where a regular grid's
    texels shrink threefold in angle from the centre to the border.
    """
    edges = np.tan(-0.25 * math.pi + np.arange(blocks + 1) * (0.5 * math.pi / blocks))
    edges[0], edges[-1] = -1.0, 1.0
    return edges


def block_plan(source_size: int, exponent: float, exact: bool = False,
               min_blocks: int = MIN_BLOCKS) -> tuple[int, int]:
    """(blocks, unit_level) of a level of lobe exponent ``exponent`` filtered from an N-face source.

    blocks : the fewest equal-angle blocks per face side whose angle pi / (2 blocks) is at most
    BLOCK_LOBE_RATIO / sqrt(e), and at least min_blocks; 0 (the source texels themselves) when
    exact or when the blocks would be narrower than SOURCE_BLOCK_TEXELS texels at the face centre.
    unit_level : the coarsest pyramid level k whose texels 2^(k+1) / N are at most
    1 / UNITS_PER_BLOCK of a block's width at the face centre, about pi / (2 blocks).
    """
    if exact:
        return 0, 0
    n = int(source_size)
    blocks = max(math.ceil(0.5 * math.pi * math.sqrt(exponent) / BLOCK_LOBE_RATIO), min_blocks)
    width = 2.0 * math.tan(0.25 * math.pi / blocks)  # the narrowest block, in face coordinates
    if width < SOURCE_BLOCK_TEXELS * 2.0 / n:
        return 0, 0
    k = 0
    while 2.0 ** (k + 2) / n * UNITS_PER_BLOCK <= width:
        k += 1
    return blocks, k


def plan_chain(source_size: int, exponents, sizes, keep_base: bool = False,
               exact: bool = False, cutoff: float | None = None) -> list[LevelPlan]:
    """The :class:`LevelPlan` of every level (see :func:`prefilter_chain` for the arguments).

    cutoff : the block taps' cutoff (default CUTOFF, or EXACT_CUTOFF when exact); bright point
    taps always use CUTOFF (EXACT_CUTOFF when exact).
    """
    from .kernels.prefilter import FAST_LOG_MAX_Y

    bright_cutoff = EXACT_CUTOFF if exact else CUTOFF
    cutoff = bright_cutoff if cutoff is None else float(cutoff)
    plans = []
    for m, (e, n) in enumerate(zip(exponents, sizes)):
        e = float(e)
        cos_cut = cutoff ** (1.0 / e)
        bright_cos_cut = bright_cutoff ** (1.0 / e)
        wide = (1.0 - min(cos_cut, bright_cos_cut)) > FAST_LOG_MAX_Y
        blocks, unit_level = block_plan(source_size, e, exact, MIN_BLOCKS_WIDE if wide else MIN_BLOCKS)
        interpolate = 1
        if not exact and n >= INTERPOLATE_MIN_SIZE:
            lobe_texels = (1.0 / math.sqrt(e)) / (2.0 / n)
            while (2 * interpolate <= INTERPOLATE_MAX_FACTOR
                   and lobe_texels / (2 * interpolate) >= INTERPOLATE_SIGMA_TEXELS):
                interpolate *= 2
        plans.append(LevelPlan(size=int(n), exponent=e, cos_cut=cos_cut, blocks=blocks, unit_level=unit_level,
                               wide=wide, moments=not exact, copy=bool(keep_base and m == 0),
                               bright_cos_cut=bright_cos_cut, interpolate=interpolate))
    return plans


def prefilter_chain(faces: np.ndarray, exponents, sizes, *, keep_base: bool = False, exact: bool = False,
                    threads: int | None = None, stats: list | None = None) -> list[np.ndarray]:
    """The prefiltered specular MIP chain of a cube.

    faces : ndarray (6, N, N, 3) float32, linear HDR radiance, finite; face order and texel
        layout of cubebake.cubemap.
    exponents : sequence of M lobe exponents e > 0 (float), e.g. lobes.level_exponents(...).
    sizes : sequence of M output face sizes >= 1, e.g. settings.level_sizes(N, M).
    keep_base : level 0 is a copy of ``faces`` (needs sizes[0] == N), unfiltered.
    exact : filter every level from the full-resolution source with cutoff EXACT_CUTOFF.
    threads : numba threads for this call (restored afterwards), None = numba's current count.
        The result is bit-identical at any thread count.
    stats : if a list, one dict per level is appended: size, exponent, blocks, unit_level,
        interpolate (see LevelPlan) and taps (the number of tap x output-texel evaluations, SIMD
        lanes of partial tiles included).

    Returns a list of M arrays (6, sizes[m], sizes[m], 3) float32 (radiance, same units as faces).
    Raises ValueError for arrays or arguments of the wrong shape, dtype or range.
    """
    faces, exponents, sizes = _validate(faces, exponents, sizes, keep_base, threads)
    import numba

    from .kernels import prefilter as kernels

    n = faces.shape[1]
    if exact:
        rest, bright, cutoff = faces, None, None
    else:
        rest, bright, cutoff = _split_bright(faces)
    plans = plan_chain(n, exponents, sizes, keep_base, exact, cutoff)
    previous = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(threads)
    try:
        tap_sets = _TapSets(rest, kernels, [(plan.blocks, plan.unit_level) for plan in plans if not plan.copy])
        no_bright = _no_bright(kernels)
        bright_sets = {}  # block size -> (records, cells, cell_starts)
        chain = []
        for plan in plans:
            if plan.copy:
                chain.append(faces.copy())
                visited = 0
            else:
                taps, edges, margin = tap_sets.get(plan.blocks, plan.unit_level)
                size = plan.size
                if bright is None:
                    bright_taps = no_bright
                else:
                    # wide lobes (the band form of the expansion, at the horizon) keep point taps
                    block = 1 if plan.wide else bright_block_size(n, plan.exponent)
                    if block not in bright_sets:
                        bright_sets[block] = _bright_taps(bright, block, kernels)
                    bright_taps = bright_sets[block]
                args = (plan.exponent, plan.cos_cut, plan.wide, plan.moments)
                factor = plan.interpolate
                if factor > 1:
                    apron = INTERPOLATE_POINTS // 2
                    coarse, tile_taps = kernels.filter_level(
                        taps, edges, margin, cubemap.FACE_AXES, -(-size // factor) + 2 * apron,
                        1.0 / size - 1.0 - apron * factor * 2.0 / size, factor * 2.0 / size, *args, *no_bright,
                        plan.bright_cos_cut)
                    visited = int(tile_taps.sum()) * kernels.LANES
                    sun = None
                    if bright is not None:
                        sun, tile_taps = kernels.filter_level(
                            no_bright[0], np.zeros(1), 0.0, cubemap.FACE_AXES, size, 1.0 / size - 1.0, 2.0 / size,
                            *args, *bright_taps, plan.bright_cos_cut)
                        visited += int(tile_taps.sum()) * kernels.LANES
                    out = _interpolate(coarse, size, factor, apron, kernels, add_to=sun)  # sun + interpolated
                else:
                    out, tile_taps = kernels.filter_level(
                        taps, edges, margin, cubemap.FACE_AXES, size, 1.0 / size - 1.0, 2.0 / size, *args,
                        *bright_taps, plan.bright_cos_cut)
                    visited = int(tile_taps.sum()) * kernels.LANES
                chain.append(out)
            if stats is not None:
                stats.append(dict(size=plan.size, exponent=plan.exponent, blocks=plan.blocks,
                                  unit_level=plan.unit_level, interpolate=plan.interpolate, taps=visited))
        return chain
    finally:
        if threads is not None:
            numba.set_num_threads(previous)


def _lagrange_weights(points: int, factor: int) -> np.ndarray:
    """Lagrange weights (factor - 1, points) float64: row r - 1 interpolates at offset r / factor
    between the middle two of ``points`` equally spaced samples (at -points/2 + 1 .. points/2)."""
    xs = np.arange(points) - (points // 2 - 1)
    weights = np.ones((factor - 1, points))
    for r in range(1, factor):
        x = r / factor
        for a in range(points):
            for b in range(points):
                if b != a:
                    weights[r - 1, a] *= (x - xs[b]) / (xs[a] - xs[b])
    return weights


def _interpolate(coarse: np.ndarray, size: int, factor: int, apron: int, kernels, add_to=None) -> np.ndarray:
    """A level (6, size, size, 3) float32 from its values at every factor-th texel.

    coarse (6, m, m, 3) float32, m = ceil(size / factor) + 2 apron: the level at texels
    (factor q, factor p) for q, p = -apron .. ceil(size / factor) - 1 + apron (face coordinates
    extended beyond the face, where they are directions on the neighbouring faces). Those texels
    are copied, the others are the 2 apron-point Lagrange interpolation along each axis in turn
    (separable). The level is the lobe convolution of the clamped rest, smooth at the texel scale
    when the lobe is INTERPOLATE_SIGMA_TEXELS coarse samples wide (the bright taps, sharper, are
    evaluated at every texel: add_to, None or their level (6, size, size, 3) float32, to which the
    interpolated level is added in place and which is returned).
    """
    return kernels.interpolate_level(coarse, size, factor, apron, _lagrange_weights(2 * apron, factor), add_to)


def _no_bright(kernels):
    """(bright, cells, cell_starts) of no bright taps."""
    return np.zeros((1, kernels.TAP_FIELDS), dtype=np.float32), np.zeros((0, 6)), np.zeros(1, np.int64)


@dataclass(frozen=True)
class BrightTexels:
    """The bright excess of source texels (see _split_bright), B of them in face, row, column
    order: face, row, column (B,) int64; energy (B, 3) float64 (excess radiance x solid angle);
    direction (B, 3) float64 unit texel centres; n : the source face size."""

    face: np.ndarray
    row: np.ndarray
    column: np.ndarray
    energy: np.ndarray
    direction: np.ndarray
    n: int


def _split_bright(faces: np.ndarray):
    """Split the source into a clamped rest and the bright excess of its brightest texels.

    Texels of luminance Y above T = BRIGHT_RATIO x the median luminance (raised so that at most
    BRIGHT_MAX_FRACTION of the texels exceed it) are scaled by T / Y in the rest, which feeds the
    blocks; the difference (source - rest, per channel, times the texel's solid angle) is kept
    apart (:class:`BrightTexels`) and filtered with the finer cutoff CUTOFF as point taps or
    small blocks (:func:`_bright_taps`). The rest's luminance is at most T, so its taps may be
    cut at the larger C = max(CUTOFF, min(RESIDUAL_MAX_CUTOFF, CUTOFF Y_max / T, RESIDUAL_DROP Y_median / T)):
    a dropped rest tap then weighs at most C T <= CUTOFF Y_max (the old bound for any dropped tap)
    and <= RESIDUAL_DROP Y_median per unit lobe peak, and a uniform rest loses the fraction C of
    the lobe's energy.

    Returns (rest (6, N, N, 3) float32, BrightTexels or None, cutoff of the rest).
    """
    n = faces.shape[1]
    flat = cubemap.luminance(faces).reshape(-1)  # float32 luminances
    size = flat.size
    y_max = float(flat.max())
    cap = int(BRIGHT_MAX_FRACTION * size)
    # the median and the (cap + 1)-th largest luminance Y_cap, exact. np.partition selects one
    # rank fast (a list of ranks took 4x longer): the median's, then Y_cap's among the values
    # above it (in place); non-negative float32 values sort as their int32 bit patterns, which
    # partition twice as fast
    middle = (size - 1) // 2
    keys = flat.view(np.int32)
    if keys.min() < 0:  # negative values or -0.0
        keys = flat
    part = np.partition(keys, middle)
    values = part.view(np.float32)
    median = float(values[middle]) if size % 2 else 0.5 * (float(values[middle]) + float(values[middle + 1:].min()))
    median = max(median, 0.0)
    threshold = BRIGHT_RATIO * median
    highest = size - cap - 1
    if highest > middle:
        above = part[middle + 1:]
        above.partition(highest - middle - 1)
        y_cap = float(above.view(np.float32)[highest - middle - 1])
    else:
        y_cap = float(np.partition(flat, max(highest, 0))[max(highest, 0)])
    # more than cap texels exceed the threshold exactly when Y_cap does
    if highest >= 0 and y_cap > threshold:
        threshold = max(y_cap, 0.0)
    # flat > threshold in float32: the largest float32 not above the (float64) threshold
    with np.errstate(over="ignore"):
        below = np.float32(threshold)  # inf beyond the float32 range: then nothing is above
    if float(below) > threshold:
        below = np.nextafter(below, np.float32(-np.inf))
    index = np.flatnonzero(flat > below)
    if len(index) == 0 or y_max <= threshold:
        return faces, None, CUTOFF
    flat = flat[index].astype(np.float64)
    rest = faces.reshape(-1, 3).copy()
    rest[index] *= (threshold / flat).astype(np.float32)[:, None]
    face, j, i = np.unravel_index(index, (6, n, n))
    omega = cubemap.texel_solid_angles(n)[j, i]
    excess = faces.reshape(-1, 3)[index].astype(np.float64) - rest[index].astype(np.float64)
    centres = cubemap.texel_centers(n)
    d = cubemap.face_uv_to_direction(face, centres[i], centres[j])
    cutoff = CUTOFF
    if threshold > 0.0:
        cutoff = max(CUTOFF, min(RESIDUAL_MAX_CUTOFF, CUTOFF * y_max / threshold, RESIDUAL_DROP * median / threshold))
    bright = BrightTexels(face=face.astype(np.int64), row=j.astype(np.int64), column=i.astype(np.int64),
                          energy=excess * omega[:, None], direction=d, n=n)
    return rest.reshape(faces.shape), bright, cutoff


def bright_block_size(source_size: int, exponent: float) -> int:
    """Bright texels are merged in blocks of b x b source texels for a level of lobe exponent e:
    the largest power of two b <= BRIGHT_CELL whose width 2 b / N at the face centre is at most
    BRIGHT_BLOCK_RATIO / sqrt(e) (b = 1: exact point taps)."""
    b = 1
    while 2 * b <= BRIGHT_CELL and 2.0 * (2 * b) / source_size <= BRIGHT_BLOCK_RATIO / math.sqrt(exponent):
        b *= 2
    return b


def _bright_taps(bright: BrightTexels, block: int, kernels):
    """Tap records of the bright excess merged in block x block blocks of source texels, grouped
    in cells of BRIGHT_CELL x BRIGHT_CELL source texels with a bounding cone each, so that a tile
    finds the few that reach it.

    A block's record holds its exact energy and the luminance-weighted moments of its texel
    centres (as kernels.taps_from_raw; block = 1: point taps at the texel centres).
    Returns (records (R, TAP_FIELDS) float32 ordered by cell, cells (C, 6) float64 (unit axis,
    radius r in radians, cos r, sin r), cell_starts (C + 1,) int64).
    """
    n = bright.n
    per_side = (n + block - 1) // block
    key = (bright.face * per_side + bright.row // block) * per_side + bright.column // block
    keys, group = np.unique(key, return_inverse=True)  # sorted by face, block row, block column
    count = len(keys)

    def total(values):
        return np.bincount(group, weights=values, minlength=count)

    energy = bright.energy
    d = bright.direction
    records = np.zeros((count, kernels.TAP_FIELDS), dtype=np.float64)
    if block == 1:  # one texel per key, in the same order: point taps at the exact unit directions
        records[:, 0:3] = energy
        records[:, 3:6] = d
    else:
        w = np.maximum(cubemap.luminance(energy), 0.0) + 1e-30
        weight = total(w)
        for c in range(3):
            records[:, c] = total(energy[:, c])
        mean = np.stack([total(w * d[:, a]) for a in range(3)], axis=1) / weight[:, None]
        records[:, 3:6] = mean
        records[:, 6] = np.maximum(1.0 - np.einsum("ij,ij->i", mean, mean), 0.0)
        pairs = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]
        for field, (a, b) in enumerate(pairs):
            second = total(w * d[:, a] * d[:, b]) / weight - mean[:, a] * mean[:, b]
            records[:, 7 + field] = np.maximum(second, 0.0) if a == b else second
        for c in range(3):
            for a in range(3):
                records[:, 13 + 3 * c + a] = total(energy[:, c] * d[:, a]) - records[:, c] * mean[:, a]
    # cells: blocks of the same face and BRIGHT_CELL x BRIGHT_CELL source texels (block divides it)
    face = keys // (per_side * per_side)
    block_row = (keys // per_side) % per_side
    block_column = keys % per_side
    cells_per_side = (n + BRIGHT_CELL - 1) // BRIGHT_CELL
    cell = ((face * cells_per_side + block_row * block // BRIGHT_CELL) * cells_per_side
            + block_column * block // BRIGHT_CELL)
    order = np.argsort(cell, kind="stable")
    records = records[order]
    unit = records[:, 3:6] / np.linalg.norm(records[:, 3:6], axis=1, keepdims=True)
    cell_keys, starts = np.unique(cell[order], return_index=True)
    cell_starts = np.append(starts, count).astype(np.int64)
    cells = np.zeros((len(cell_keys), 6))
    for c in range(len(cell_keys)):
        members = unit[cell_starts[c]:cell_starts[c + 1]]
        axis = members.sum(axis=0)
        axis /= np.linalg.norm(axis)
        cells[c, 0:3] = axis
        cosines = members[:, 0] * axis[0] + members[:, 1] * axis[1] + members[:, 2] * axis[2]
        cells[c, 3] = float(np.arccos(np.clip(cosines, -1.0, 1.0)).max()) + 1e-6
    cells[:, 4] = np.cos(cells[:, 3])
    cells[:, 5] = np.sin(cells[:, 3])
    return records.astype(np.float32), cells, cell_starts


class _TapSets:
    """The tap records a chain reads, built on demand: the source texels (blocks = 0) or the
    equal-angle blocks of a level, cut from the raw sums of a power-of-two pyramid level.

    get(blocks, unit_level) -> (taps (6 B^2, TAP_FIELDS) float32, edges (B + 1,) float64, margin):
    the records of B x B blocks per face (B = N for the source), their boundaries in face
    coordinates and how far (face coordinates) a record's mean may lie outside its block: 0 for
    blocks of source texels (their centres lie in the block), half a unit for blocks cut from
    pyramid level k >= 1 (a unit belongs to the block holding its centre).

    wanted: the (blocks, unit_level) the chain will ask for. Everything cut from a pyramid level
    (its block sets and the next level) is cut in one pass over it: over the source texels for
    level 0 (each texel's fields computed once for every set), over the raw sums for k >= 1
    (memory-bound: 69 MB at level 1 of a 512-face source), which are then let go.
    """

    def __init__(self, faces: np.ndarray, kernels, wanted=()):
        self.faces = faces
        self.kernels = kernels
        self.n = faces.shape[1]
        self.omega = cubemap.texel_solid_angles(self.n)
        # luminance weight floor: black blocks fall back to solid-angle weights instead of 0 / 0
        mean_luma = float(cubemap.luminance(cubemap.solid_angle_weighted_mean(faces)))
        self.delta = 1e-6 * max(mean_luma, 0.0) + 1e-30
        self.wanted = sorted(set(wanted))
        self.raw = {}  # pyramid level k >= 1 -> raw sums (6, n_k, n_k, RAW_FIELDS) float64
        self.cut = {}  # (blocks, k >= 1) -> raw sums of a block set cut from level k, until built
        self.sets = {}  # (blocks, unit_level) -> the result of get

    def _first(self, blocks: int, k: int) -> np.ndarray:
        """(n_k,) int64: the block (of ``blocks`` equal-angle ones) holding each unit's centre."""
        units = pyramid_sizes(self.n)[k]
        bounds = np.minimum(-1.0 + np.arange(units + 1) * (2.0 ** (k + 1) / self.n), 1.0)
        centres = 0.5 * (bounds[:-1] + bounds[1:])
        first = np.clip(np.searchsorted(block_edges(blocks), centres, side="right") - 1, 0, blocks - 1)
        return first.astype(np.int64)

    def _pyramid(self, k: int) -> np.ndarray:
        if k not in self.raw:
            self._cut_level(k - 1, None)
        return self.raw[k]

    def _cut_level(self, k: int, blocks):
        """Cut from level k >= 0 (0: the source texels) the block set ``blocks`` (None: level
        k + 1), and with it everything else of ``wanted`` cut from level k that is not built yet."""
        below = pyramid_sizes(self.n)[k]
        pyramid = blocks is None or (any(u > k for _, u in self.wanted) and k + 1 not in self.raw)
        sets = [b for b, u in self.wanted if u == k and b > 0 and (b, k) not in self.sets and (b, k) not in self.cut]
        if blocks is not None and blocks not in sets:
            sets.append(blocks)
        targets = [(self._first(b, k), b) for b in sets]
        if pyramid:
            targets.append((np.arange(below, dtype=np.int64) // 2, (below + 1) // 2))
        if k == 0:
            parts = self.kernels.split_source(self.faces, cubemap.FACE_AXES, self.omega, cubemap.LUMINANCE_WEIGHTS,
                                              self.delta, targets)
        else:
            parts = self.kernels.split_raw_many(self._pyramid(k), targets)
        for b, part in zip(sets, parts):
            self.cut[(b, k)] = part
        if pyramid:
            self.raw[k + 1] = parts[-1]
        if k > 0:
            del self.raw[k]  # every planned cut from level k is made (an unplanned one recomputes it)

    def get(self, blocks: int, unit_level: int):
        key = (blocks, unit_level)
        if key not in self.sets:
            self.sets[key] = self._build(blocks, unit_level)
        return self.sets[key]

    def _build(self, blocks: int, unit_level: int):
        kernels = self.kernels
        n = self.n
        if blocks == 0:
            taps = np.empty((6 * n * n, kernels.TAP_FIELDS), dtype=np.float32)
            kernels.taps_from_source(self.faces, cubemap.FACE_AXES, self.omega, taps)
            return taps, np.linspace(-1.0, 1.0, n + 1), 0.0
        edges = block_edges(blocks)
        if (blocks, unit_level) not in self.cut:
            self._cut_level(unit_level, blocks)
        raw = self.cut.pop((blocks, unit_level))
        taps = np.empty((6 * blocks * blocks, kernels.TAP_FIELDS), dtype=np.float32)
        kernels.taps_from_raw(raw, taps)
        margin = 0.0 if unit_level == 0 else 2.0 ** unit_level / n
        return taps, edges, margin


def _validate(faces, exponents, sizes, keep_base, threads):
    if not isinstance(faces, np.ndarray):
        raise ValueError(f"faces must be a numpy array, got {type(faces).__name__}")
    if faces.ndim != 4 or faces.shape[0] != 6 or faces.shape[1] != faces.shape[2] or faces.shape[3] != 3:
        raise ValueError(f"faces must have shape (6, N, N, 3), got {faces.shape}")
    if faces.shape[1] < 1:
        raise ValueError("faces must have N >= 1")
    if faces.dtype != np.float32:
        raise ValueError(f"faces must be float32, got {faces.dtype}")
    if not np.isfinite(faces).all():
        raise ValueError("faces hold NaN or infinite values")
    faces = np.ascontiguousarray(faces)
    exponents = np.asarray(exponents, dtype=np.float64)
    if exponents.ndim != 1 or len(exponents) < 1:
        raise ValueError(f"exponents must be a non-empty 1-D sequence, got shape {exponents.shape}")
    if not (np.isfinite(exponents).all() and (exponents > 0).all()):
        raise ValueError(f"exponents must be finite and > 0, got {exponents.tolist()}")
    sizes_list = [int(v) for v in sizes]
    if len(sizes_list) != len(exponents) or any(v != s for v, s in zip(sizes_list, sizes)):
        raise ValueError("sizes must hold one whole number per exponent")
    if any(v < 1 for v in sizes_list):
        raise ValueError(f"sizes must be >= 1, got {sizes_list}")
    if keep_base and sizes_list[0] != faces.shape[1]:
        raise ValueError(f"keep_base needs sizes[0] == N = {faces.shape[1]}, got {sizes_list[0]}")
    if threads is not None:
        import numba

        if int(threads) != threads or not 1 <= threads <= numba.config.NUMBA_NUM_THREADS:
            raise ValueError(f"threads must be 1 .. {numba.config.NUMBA_NUM_THREADS}, got {threads!r}")
    return faces, exponents, sizes_list
