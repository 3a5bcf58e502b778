"""The prefiltered specular MIP chain: validation, the filtering plan, calls into the kernels.

Level m of the chain (face size ``sizes[m]``, lobe exponent ``exponents[m]``, see
:mod:`cubebake.lobes`) is the normalized-lobe convolution of the input's own texels
(:mod:`cubebake.texels`), with the discrete normalization,

    out(R) = sum_j L_j Omega_j max(R . d_j, 0) ** e / sum_j Omega_j max(R . d_j, 0) ** e,

the sums running over every input texel (centre direction d_j, exact solid angle Omega_j). The
integral runs over the sphere, across faces, so texels that meet at a cube edge agree at every
level: there are no seams to fix; and a constant map stays constant to float rounding.

How it is evaluated (the derivations are in :mod:`cubebake.kernels.prefilter`):

* very bright texels (luminance above BRIGHT_RATIO x the median, at most BRIGHT_MAX_FRACTION of
  them) are split off (:func:`split_bright`): the blocks below hold the input clamped to that
  threshold T, and each bright texel's excess is filtered apart, as an exact point tap at its own
  direction with its own solid angle, or merged in blocks at most BRIGHT_BLOCK_RATIO lobe widths
  wide, with the cutoff CUTOFF, so that no block of the rest straddles a sun;
* each level reads equal-angle blocks (:func:`block_edges`): B x B rectangles per face whose
  sides subtend pi / (2 B) along either axis, at most BLOCK_LOBE_RATIO x the lobe's angular
  standard deviation 1 / sqrt(e) and at least MIN_BLOCKS (MIN_BLOCKS_WIDE for wide lobes) per
  side (:func:`block_plan`). A block holds the input texels whose centres lie in it, summed in
  one pass over the input (:func:`cubebake.texels.bin_texels`): its exact energy and solid
  angle, the luminance-weighted mean direction and covariance of its texel centres and
  per-channel offsets; each tap is weighted by the moment expansion of the lobe about the mean.
  Where there would be at least as many blocks as input texels, the input texels themselves are
  the taps (exact point taps of the clamped rest, beside the bright taps);
* taps where the lobe is below a cutoff of its peak are skipped (the rest's cutoff is larger,
  see :func:`split_bright`: the clamped rest is at most T, so no dropped tap weighs more than
  under the single CUTOFF), with exact bounds of the cone on every face;
* levels of at least INTERPOLATE_MIN_SIZE faces whose lobe is at least 2 INTERPOLATE_SIGMA_TEXELS
  output texels wide evaluate the blocks at every other texel (and an apron beyond the face)
  and interpolate both sums (:func:`interpolate_sums`); their bright taps are added at every texel;
* ``exact=True`` filters every level from the input's texels as point taps with EXACT_CUTOFF.
* a GGX level (:class:`MixturePlan`, :func:`prefilter_mixture_chain`) is the positive sum of
  cosine powers of :func:`cubebake.lobes.ggx_cosine_powers`; each component is a level of its
  own exponent as above (cutoffs, the shared bright split; the sharp ones on the blocks of
  e / MIXTURE_BLOCK_COARSEN, 1.3 times coarser from MIXTURE_LARGE_SIZE faces, or on point taps
  where those blocks would hold few texels), evaluated at every F-th texel and interpolated
  (bright taps at every texel) when it is MIXTURE_SAMPLES_PER_SIGMA samples wide, those samples
  taken once, at its largest level, and resampled for the smaller ones; its wide terms of
  integer exponent are one polynomial lobe (:func:`_fuse_polynomial`), its sharpest terms on
  point taps one ladder lobe (:func:`_fuse_ladder`); the level is sum_k c_k N_k / sum_k c_k A_k.
* output texels go in SIMD tiles of 4 x 4 sharing one bounding cone, rows of tiles on threads
  (cubebake.kernels._threads; each tile by one call, so results are bit-identical at any thread
  count).

Accuracy against the float64 brute force over the input's texels (tests/reference.py) is
measured by tests/test_prefilter.py and bench/bench_prefilter.py; the figures are in
docs/accuracy-and-speed.md.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from . import cubemap
from .texels import BrightTexels, InputTexels, bin_texels, block_edges, block_taps, cube_texels, point_taps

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

POINT_TEXELS_PER_CELL = 4
"""Point taps (the input's texels themselves) are kept in equal-angle cells holding about this
many texels on average (the cells only bound which taps a tile reads)."""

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
"""Input texels of luminance above BRIGHT_RATIO x the median luminance are split (see split_bright)."""

BRIGHT_MAX_FRACTION = 1.0 / 128.0
"""At most this fraction of the input texels becomes bright point taps (the threshold rises if needed)."""

BRIGHT_CELL = 16
"""Bright taps are grouped in cells of this many bright-grid cells per side (see _bright_taps)."""

BRIGHT_BLOCK_RATIO = 0.4
"""Bright texels are merged in blocks at most this many lobe widths 1 / sqrt(e) wide (see
bright_block_size): the moment expansion's error goes as the fourth power of the width, about
1e-5 of the bright contribution here."""

BRIGHT_DROP = 1e-5
"""A bright tap is cut where it would add at most BRIGHT_DROP x the median luminance to the level
(see bright_classes): a 1e5 sun one texel wide, cut at the single CUTOFF, left a step of 1.2% in a
32-face level of a 256 x 128 map where its lobe ended."""

RESIDUAL_MAX_CUTOFF = 1e-5
"""Largest cutoff of the clamped rest: a uniform sky loses that fraction of the lobe's energy."""

RESIDUAL_DROP = 3e-4
"""... and a dropped rest tap weighs at most RESIDUAL_DROP x the median luminance per unit lobe
peak (the cutoff is at most RESIDUAL_DROP median / T: a dark studio with bright softboxes keeps
CUTOFF; 1e-5 there cost 0.3% RMS at e = 161)."""


MIXTURE_SAMPLES_PER_SIGMA = 1.9
"""A component x^e of a mixture level (a GGX level, see plan_mixture_chain) is evaluated at every
F-th texel and interpolated when its width 1 / sqrt(e) spans at least this many of those samples
(2 F / n at the face centre), at any face size; F is the largest such power of two up to
MIXTURE_MAX_FACTOR. Its bright taps are summed at every texel (as filter_level's): interpolated
with the rest, a 16-face level of rooitou_park reached 0.89% where it is 0.009% (a sun's term of
a low power, max(R . d, 0)^e, has a kink at its horizon). 1.9 rather than 2.6 (e = 257 at the
128-face level to F = 2, e = 65 to 4, e = 17 to 8): 142 to 130 M taps for the 256-face gltf
chain of rooitou_park, every level's error the same to 0.001% there and on kiara_1_dawn and
studio_small_03 (64 and 256 faces, both maps)."""

MIXTURE_MIN_BLOCKS_WIDE = 12
"""Blocks per face side of a mixture's wide components (MIN_BLOCKS_WIDE = 16 for the phong and
blinn chains), which carry a small part of a GGX level's weight: measured on rooitou_park, the
256-face chain 1.2x faster, the worst level (1 face, x / pi) from 0.021% to 0.091% maximum error."""

MIXTURE_MAX_CUTOFF = 1e-3
"""A mixture's component k, of share f_k = c_k A_k / sum_j c_j A_j of the level's weight (A_k =
2 pi / (e_k + 1)), cuts its rest taps at C / f_k of its own peak (C the chain's rest cutoff, see
split_bright), at most this: it then loses at most the fraction C / f_k of its own energy, C of
the level's, as a lone lobe cut at C does."""

MIXTURE_BLOCK_COARSEN = 2.0
"""A mixture's sharp components read the block set of exponent e / MIXTURE_BLOCK_COARSEN (their
lobe BLOCK_LOBE_RATIO sqrt(MIXTURE_BLOCK_COARSEN) blocks wide), the set of the next term down
the fit's ladder (see docs/accuracy-and-speed.md, the GGX section, for the measured figures)."""

MIXTURE_LARGE_SIZE = 64
"""Levels of at least this face size, where the sharp terms cost most of a chain (the 128-face
level of a 256-face chain: 83 of its 127 M taps), ..."""

MIXTURE_LARGE_COARSEN = 1.3
"""... read their sharp components' blocks of exponent e / (MIXTURE_LARGE_COARSEN
MIXTURE_BLOCK_COARSEN), 1.29 lobe widths a block: with the ladder lobe and the point taps (see
MIXTURE_POINT_BLOCK_TEXELS), the 256-face gltf chain of rooitou_park from 127 to 108 M taps; the
worst level over five photographed maps, 32 to 512 faces, both roughness maps, from 0.09% /
0.30% to 0.14% / 0.38% (RMS / maximum; docs/accuracy-and-speed.md). 1.5 was as fast and reached
0.16% / 0.50% (st_fagans_interior's 256-face level of its 512-face chain); the factor 3 in
every level 0.16% / 0.58%, worst at the 16- and 32-face levels, which cost little: they keep
MIXTURE_BLOCK_COARSEN."""

MIXTURE_COARSEN_SHARE = 0.02
"""... and those of share f_k < MIXTURE_COARSEN_SHARE of the level's weight (see
MIXTURE_MAX_CUTOFF) the set of e / (MIXTURE_BLOCK_COARSEN sqrt(MIXTURE_COARSEN_SHARE / f_k))
(at most 16 times coarser again): a term's error counts in the level times f_k, so a term of a
small share may err more. In the GGX fits that is the sharpest term alone (f ~ 0.2%: its blocks
twice as wide, those of the next term, MIXTURE_SNAP; 19 to 6 M taps at the 128-face level of a
256-face gltf chain). Larger shares
are not worth it: at 0.1 and 0.2 (the terms of 4-8% coarsened too) the 128-face level of
kiara_1_dawn reached 0.60% and 0.64% maximum error, 0.19% at 0.02 (its sun's glow, clamped in
the rest, has an edge that a block wider than the lobe straddles)."""

MIXTURE_SNAP = 1.25
"""... and a coarsened term's blocks are rounded down to a set another term reads if one is at
most this factor coarser (see plan_mixture_chain)."""

MIXTURE_SNAP_FINER = 1.2
"""... and a sharp term's blocks are rounded up to a finer set a larger level reads if one is at
most this factor finer (the 32- and 16-face levels onto the 64-face level's sets, which
MIXTURE_LARGE_COARSEN makes a little finer): filament's 256-face chain of rooitou_park bins 10
sets instead of 12 (measured with MIXTURE_LARGE_COARSEN 1.5: 9 instead of 12, binning 0.076 to
0.059 s, the chain 0.715 to 0.683 s, medians of 15 shuffled in-process runs)."""

MIXTURE_POINT_BLOCK_TEXELS = 6.0
"""A mixture's sharp term reads the input's texels as point taps (B = 0) where its blocks would
hold fewer than this many texels on average and every sharper term of its level reads them too
(the phong and blinn chains, and the other terms: where there would be fewer than one). On a 1k
input, filament's 128-face level of a 256-face chain read 252, 178 and 146 blocks per side (1.4
to 4.1 texels a block): their finest set's quarters outnumbered the texels, 0.2 s of binning and
0.08 s of taps; as point taps they join the sharper terms' ladder lobe (see _fuse_ladder), which
reads them in one pass. 2 and 8 texels were slower. A term whose sharper neighbour reads blocks
keeps its own, where they cost fewer taps than its texels would (the 512-face gltf chain of
rooitou_park took 2.2 s with the e = 16385 term of its 256-face level alone on point taps, 1.4 s
on its blocks)."""

MIXTURE_MIN_BLOCKS = 16
"""Blocks per face side of a mixture's sharp components are never fewer than this (MIN_BLOCKS =
24 for the phong and blinn chains, whose one lobe carries the whole weight; the GGX terms below
e ~ 300 carry 1-8% each): the 256-face gltf chain of rooitou_park 29 M taps fewer, its worst
level from 0.067% / 0.27% to 0.090% / 0.33% (RMS / maximum; 12: 0.11% / 0.37%), kiara_1_dawn's
from 0.036% / 0.145% to 0.047% / 0.167%."""

MIXTURE_RESAMPLE_MIN_SIZE = 16
"""A mixture level evaluated at every texel (F = 1) reads a larger level's samples of the same
component (component_sums's shared) from this face size up; smaller levels cost little evaluated
directly, and the one face of an alpha = 1 level interpolated from a 16-face level's samples of
x^1 was 0.28% RMS from the brute force (0.03% evaluated there)."""

MIXTURE_POLY_MAX_DEGREE = 9
"""A mixture's wide components (1 - cos_cut > FAST_LOG_MAX_Y) of integer exponents up to this are
summed as one polynomial lobe (see _fuse_polynomial; at most the kernels' POLY_DEGREE); the GGX
fits' are 1 .. 9."""

MIXTURE_POLY_BRIGHT_SHARE = 0.2
"""A polynomial lobe carrying at least this share of its level's weight reads the bright texels
in blocks of at most MIXTURE_POLY_BRIGHT_BLOCK bright-grid cells (the rule of bright_block_size,
made for the smoothness of a lobe, allows 8 to 16 for its degree). A merged bright block that
straddles a texel's horizon, where max(x, 0)^e has its kink, takes the band form, which is exact
only for a uniform block: on studio_small_03 (softboxes in a dark room), a 512-face gltf chain's
16-, 32- and 8-face levels were 1.8%, 0.73% and 1.2% from the brute force at their darkest
texels (every texel compared), 0.015%, 0.096% and 0.023% with blocks of 4 (1 and 2: the same
to 0.01%). The 128-face level of a 256-face chain, where the lobe's share is 0.4%, keeps the
larger blocks: its bright taps there would cost as much as the lobe's rest."""

MIXTURE_POLY_BRIGHT_BLOCK = 4
"""See MIXTURE_POLY_BRIGHT_SHARE."""

MIXTURE_MAX_FACTOR = 64
"""Largest interpolation factor of a mixture's component (the apron then reaches 3 F texels
beyond the face, never more than a face: see _mixture_factor)."""


@dataclass(frozen=True)
class LevelPlan:
    """How one output level is filtered.

    size : output face size; exponent : lobe exponent e; cos_cut : cos of the cutoff angle of the
    taps; bright_cos_cut : of the bright taps (CUTOFF; brighter cells reach farther, see
    bright_classes); blocks : blocks per face side (0: the input's texels themselves are the
    taps, as points); wide : the lobe needs
    the x^(1/8) form of the fast log; moments : taps use the moment expansion (not for point
    taps); copy : level 0 kept as the source; interpolate : evaluated at every F-th texel;
    poly : () for the lobe x^e, else the coefficients c_0 .. c_D of a polynomial lobe
    sum_k c_k max(x, 0)^k (a mixture's fused wide terms, see plan_mixture_chain; exponent is
    then its degree D, which sets the blocks, the interpolation and the bright blocks);
    bright_block : 0, or the largest merged bright block of a polynomial lobe
    (MIXTURE_POLY_BRIGHT_BLOCK); ladder : () for the lobe x^e, else the coefficients c_0 .. c_(K-1)
    of a ladder lobe sum_k c_k x^(e_k), e_0 = exponent, e_(k+1) = 2 e_k - 1 (a mixture's sharpest
    terms on point taps, see _fuse_ladder).
    """

    size: int
    exponent: float
    cos_cut: float
    blocks: int
    wide: bool
    moments: bool
    copy: bool = False
    bright_cos_cut: float = 1.0
    interpolate: int = 1
    poly: tuple = ()
    bright_block: int = 0
    ladder: tuple = ()

    @property
    def points(self) -> bool:
        return self.blocks == 0

    @property
    def sharpest(self) -> float:
        """The largest exponent of the lobe: e_K-1 = 2^(K-1) (e - 1) + 1 of a ladder of K terms, else e."""
        return 2.0 ** (len(self.ladder) - 1) * (self.exponent - 1.0) + 1.0 if self.ladder else self.exponent

    @property
    def kernel_lobe(self) -> tuple:
        """The ``lobe`` tuple of :func:`cubebake.kernels.prefilter.filter_level` (a polynomial's or
        a ladder's coefficients padded with zeros to the kernel's POLY_DEGREE)."""
        from .kernels.prefilter import POLY_DEGREE

        coefficients = self.poly or self.ladder
        poly = np.zeros(POLY_DEGREE + 1 if coefficients else 0)
        poly[: len(coefficients)] = coefficients
        return (self.exponent, self.cos_cut, self.wide, self.moments, poly)


@dataclass(frozen=True)
class ChainPlan:
    """The plan of a chain: its levels, the block sets they read (B > 0), the cells per face side
    of the point taps (0: none read), the bright split (None: none) and the face size of the
    grid the bright texels are grouped on."""

    levels: tuple
    block_sets: tuple
    point_cells: int
    bright: BrightTexels | None
    bright_grid: int


def block_plan(texel_count: int, exponent: float, exact: bool = False, min_blocks: int = MIN_BLOCKS) -> int:
    """Blocks per face side of a level of lobe exponent ``exponent`` filtered from an input of
    ``texel_count`` texels: the fewest equal-angle blocks whose angle pi / (2 blocks) is at most
    BLOCK_LOBE_RATIO / sqrt(e), and at least min_blocks; 0 (the input's texels themselves) when
    exact or when there would be at least as many blocks (6 B^2) as texels."""
    if exact:
        return 0
    blocks = max(math.ceil(0.5 * math.pi * math.sqrt(exponent) / BLOCK_LOBE_RATIO), min_blocks)
    return 0 if 6 * blocks * blocks >= texel_count else blocks


def point_cells(texel_count: int) -> int:
    """Cells per face side of the point taps: about POINT_TEXELS_PER_CELL texels per cell."""
    return max(1, round(math.sqrt(texel_count / (6.0 * POINT_TEXELS_PER_CELL))))


def bright_grid(texels: InputTexels) -> int:
    """Face size of the regular grid the bright texels are grouped on: cells about one input
    texel wide at the face centre (2 / n = the input's texel angle)."""
    return max(1, math.ceil(2.0 / texels.texel_angle))


def plan_chain(texels: InputTexels, exponents, sizes, keep_base: bool = False, exact: bool = False) -> ChainPlan:
    """The :class:`ChainPlan` of a chain (see :func:`prefilter_chain` for the arguments): the
    bright split (none when exact) and every level's cutoffs, blocks and interpolation."""
    bright = None if exact else split_bright(texels)
    count = len(texels.located[1])
    levels = _level_plans(count, exponents, sizes, bright, keep_base, exact)
    used = [lp for lp in levels if not lp.copy]
    block_sets = tuple(sorted({lp.blocks for lp in used if lp.blocks > 0}))
    cells = point_cells(count) if any(lp.points for lp in used) else 0
    return ChainPlan(
        levels=tuple(levels), block_sets=block_sets, point_cells=cells, bright=bright, bright_grid=bright_grid(texels)
    )


def _level_plans(count: int, exponents, sizes, bright, keep_base: bool, exact: bool) -> list:
    """plan_chain's LevelPlans for an input of ``count`` texels and its bright split ``bright``
    (None: none; the rest is then cut at CUTOFF, or EXACT_CUTOFF when exact)."""
    from .kernels.prefilter import FAST_LOG_MAX_Y

    bright_cutoff = EXACT_CUTOFF if exact else CUTOFF
    rest_cutoff = bright.cutoff if bright is not None else bright_cutoff
    levels = []
    for m, (e, n) in enumerate(zip(exponents, sizes)):
        e = float(e)
        bright_cos_cut = bright_cutoff ** (1.0 / e)
        wide = (1.0 - min(rest_cutoff ** (1.0 / e), bright_cos_cut)) > FAST_LOG_MAX_Y
        blocks = block_plan(count, e, exact, MIN_BLOCKS_WIDE if wide else MIN_BLOCKS)
        cos_cut = rest_cutoff ** (1.0 / e)
        interpolate = 1
        if not exact and n >= INTERPOLATE_MIN_SIZE:
            lobe_texels = (1.0 / math.sqrt(e)) / (2.0 / n)
            while (
                2 * interpolate <= INTERPOLATE_MAX_FACTOR
                and lobe_texels / (2 * interpolate) >= INTERPOLATE_SIGMA_TEXELS
            ):
                interpolate *= 2
        levels.append(
            LevelPlan(
                size=int(n),
                exponent=e,
                cos_cut=cos_cut,
                blocks=blocks,
                wide=wide,
                moments=blocks > 0,
                copy=bool(keep_base and m == 0),
                bright_cos_cut=bright_cos_cut,
                interpolate=interpolate,
            )
        )
    return levels


@dataclass(frozen=True)
class MixturePlan:
    """A level whose weight is the positive sum of cosine powers sum_k c_k max(R.L, 0) ** e_k
    (a GGX level, :func:`cubebake.lobes.ggx_cosine_powers`): out = sum_k c_k N_k / sum_k c_k A_k,
    N_k and A_k the sums of component k (:class:`LevelPlan`, its own blocks, cutoffs and
    interpolation factor). size : output face size; weights : c_k; components : the LevelPlans."""

    size: int
    weights: tuple
    components: tuple
    copy: bool = False
    interpolate: int = 1

    @property
    def exponent(self) -> float:
        return self.components[0].exponent

    @property
    def blocks(self) -> int:
        return self.components[0].blocks


def _mixture_factor(size: int, exponent: float, exact: bool) -> int:
    """Interpolation factor F of a mixture component (MIXTURE_SAMPLES_PER_SIGMA): a power of two,
    at most MIXTURE_MAX_FACTOR and small enough that the apron (INTERPOLATE_POINTS / 2 samples,
    3 F texels) stays within one face of the face's edge."""
    if exact:
        return 1
    samples = (1.0 / math.sqrt(exponent)) / (2.0 / size)
    factor = 1
    while (
        2 * factor <= MIXTURE_MAX_FACTOR
        and samples / (2 * factor) >= MIXTURE_SAMPLES_PER_SIGMA
        and (INTERPOLATE_POINTS // 2) * 2 * factor <= size
    ):
        factor *= 2
    return factor


def plan_mixture_chain(texels: InputTexels, mixtures, sizes, exact: bool = False) -> ChainPlan:
    """The :class:`ChainPlan` of a chain of mixture levels: mixtures, one (exponents (K,),
    coefficients (K,)) per level (positive coefficients), sizes their face sizes. Each component
    is planned as a level of its own exponent (:func:`plan_chain`: blocks, cutoffs, one bright
    split for all), then given its interpolation factor (:func:`_mixture_factor`)."""
    flat_e, flat_n = _flat_components(mixtures, sizes)
    return _plan_mixture(
        plan_chain(texels, flat_e, flat_n, exact=exact), len(texels.located[1]), mixtures, sizes, exact
    )


def mixture_block_sets(texel_count: int, mixtures, sizes, exact: bool = False) -> tuple[tuple, bool]:
    """(the block sets B, whether point taps are read) of :func:`plan_mixture_chain` for an input
    of ``texel_count`` texels, before its texels are read (cubebake.memory's estimate). Planned
    as there without a bright split, which moves only the cutoffs and, among the widest terms,
    the boundary between the wide lobes' sets (MIXTURE_MIN_BLOCKS_WIDE) and the others."""
    flat_e, flat_n = _flat_components(mixtures, sizes)
    levels = _level_plans(texel_count, flat_e, flat_n, None, False, exact)
    base = ChainPlan(levels=tuple(levels), block_sets=(), point_cells=0, bright=None, bright_grid=0)
    plan = _plan_mixture(base, texel_count, mixtures, sizes, exact)
    return plan.block_sets, plan.point_cells > 0


def _flat_components(mixtures, sizes) -> tuple[list, list]:
    """Every mixture component's exponent and its level's face size, level by level."""
    flat_e, flat_n = [], []
    for (exponents, _), n in zip(mixtures, sizes):
        flat_e += [float(e) for e in exponents]
        flat_n += [int(n)] * len(exponents)
    return flat_e, flat_n


def _plan_mixture(base: ChainPlan, count: int, mixtures, sizes, exact: bool) -> ChainPlan:
    """plan_mixture_chain from the plan of every component as a level of its own (``base``) and
    the input's texel count."""
    rest_cutoff = EXACT_CUTOFF if exact else (base.bright.cutoff if base.bright is not None else CUTOFF)
    cutoffs, level_shares = [], []
    for exponents, coefficients in mixtures:
        energy = np.asarray(coefficients, dtype=np.float64) / (np.asarray(exponents, dtype=np.float64) + 1.0)
        shares = energy / energy.sum()
        level_shares.append(shares)
        cutoffs.append([min(rest_cutoff / share, max(rest_cutoff, MIXTURE_MAX_CUTOFF)) for share in shares])
    # an exponent interpolated at its largest level is evaluated there once for the whole chain
    # (component_sums's shared samples): every level cuts its taps at the smallest of its cutoffs
    shared_cutoff = {}
    for (exponents, _), n, level_cutoffs in zip(mixtures, sizes, cutoffs):
        for e, cutoff in zip(exponents, level_cutoffs):
            e = float(e)
            if e not in shared_cutoff and _mixture_factor(int(n), e, exact) <= 1:
                shared_cutoff[e] = None
            elif shared_cutoff.get(e, 0.0) is not None:
                shared_cutoff[e] = min(shared_cutoff.get(e, cutoff), cutoff)
    levels, k = [], 0
    coarsened = set()  # (level, part) of the terms that read coarser blocks by their share
    for (exponents, _), level_cutoffs, shares in zip(mixtures, cutoffs, level_shares):
        parts = []
        for lp, cutoff, share in zip(base.levels[k : k + len(exponents)], level_cutoffs, shares):
            if shared_cutoff.get(lp.exponent) is not None:
                cutoff = shared_cutoff[lp.exponent]
            change = {
                "interpolate": _mixture_factor(lp.size, lp.exponent, exact),
                "cos_cut": cutoff ** (1.0 / lp.exponent),
            }
            if lp.wide and lp.blocks > 0:
                change["blocks"] = block_plan(count, lp.exponent, exact, MIXTURE_MIN_BLOCKS_WIDE) or lp.blocks
            elif not exact:
                coarsen = MIXTURE_BLOCK_COARSEN * min(max(1.0, math.sqrt(MIXTURE_COARSEN_SHARE / share)), 16.0)
                if lp.size >= MIXTURE_LARGE_SIZE:
                    coarsen *= MIXTURE_LARGE_COARSEN
                change["blocks"] = block_plan(count, lp.exponent / coarsen, exact, MIXTURE_MIN_BLOCKS)
                # point taps too: their own moments are zero, and their bright cells need them
                change["moments"] = True
                if share < MIXTURE_COARSEN_SHARE:
                    coarsened.add((len(levels), len(parts)))
            parts.append(dataclasses.replace(lp, **change))
        k += len(exponents)
        # from the sharpest term down, a term whose blocks would hold few texels reads point
        # taps while every sharper one does (it then joins their ladder lobe, _fuse_ladder)
        sharper_points = True
        for j in sorted(range(len(parts)), key=lambda j: -parts[j].exponent):
            part = parts[j]
            if part.wide or exact:
                continue
            if part.blocks > 0 and sharper_points and 6 * part.blocks**2 * MIXTURE_POINT_BLOCK_TEXELS >= count:
                parts[j] = dataclasses.replace(part, blocks=0)
            sharper_points = sharper_points and parts[j].blocks == 0
        levels.append(parts)
    # a coarsened term reads the next coarser set the others read, where there is one within
    # MIXTURE_SNAP: one set fewer to bin and to turn into taps
    sets = {part.blocks for i, parts in enumerate(levels) for j, part in enumerate(parts) if (i, j) not in coarsened}
    for i, j in coarsened:
        near = [b for b in sets if levels[i][j].blocks / MIXTURE_SNAP <= b <= levels[i][j].blocks]
        if near:
            levels[i][j] = dataclasses.replace(levels[i][j], blocks=max(near))
    # a sharp term of a level reads a finer set a larger level's term reads, where there is one
    # within MIXTURE_SNAP_FINER (the levels in order, largest first: they cost the most)
    read = set()
    for parts in sorted(levels, key=lambda parts: -parts[0].size):
        for j, part in enumerate(parts):
            finer = [b for b in read if part.blocks < b <= part.blocks * MIXTURE_SNAP_FINER]
            if part.blocks > 0 and not part.wide and finer:
                parts[j] = dataclasses.replace(part, blocks=min(finer))
        read |= {part.blocks for part in parts if part.blocks > 0}
    plans = []
    for parts, coefficients, shares, n in zip(levels, (c for _, c in mixtures), level_shares, sizes):
        shared = {e for e, cutoff in shared_cutoff.items() if cutoff is not None}
        weights, parts = _fuse_ladder([float(c) for c in coefficients], parts, shared)
        weights, parts = _fuse_polynomial(weights, parts, shares)
        plans.append(MixturePlan(size=int(n), weights=tuple(weights), components=tuple(parts)))
    used = {part.blocks for level in plans for part in level.components}
    return dataclasses.replace(
        base,
        levels=tuple(plans),
        block_sets=tuple(sorted(used - {0})),
        point_cells=point_cells(count) if 0 in used else 0,
    )


def _fuse_ladder(weights: list, parts: list, shared: set) -> tuple[list, list]:
    """A mixture level's point-tap components evaluated at every texel (F = 1) whose exponents
    double (e_(k+1) = 2 e_k - 1, as lobes.ggx_cosine_powers makes them) fused in runs of at
    most the kernels' LADDER_TERMS into one ladder lobe of weight 1 (LevelPlan.ladder, in place
    of its first term): one pass over the point taps in place of one per term, one logarithm and
    exponential per tap and one multiplication per further term
    (cubebake.kernels.prefilter._ladder_lanes). It is cut where its widest term is (the others
    keep more of their tails than their own cutoffs would). The exponents in ``shared`` (whose
    samples a larger level keeps for the smaller ones, see _filter_mixture) are left alone.
    Returns the new (weights, parts)."""
    from .kernels.prefilter import LADDER_TERMS

    order = sorted(
        (
            i
            for i, part in enumerate(parts)
            if part.points and not part.wide and part.interpolate == 1 and part.exponent not in shared
        ),
        key=lambda i: parts[i].exponent,
    )
    runs, run = [], []
    for i in order:
        if run and (len(run) == LADDER_TERMS or parts[i].exponent != 2.0 * parts[run[-1]].exponent - 1.0):
            runs.append(run)
            run = []
        run.append(i)
    runs.append(run)
    runs = [r for r in runs if len(r) > 1]
    if not runs:
        return weights, parts
    first = {min(r): r for r in runs}
    fused = {i for r in runs for i in r}
    new_weights, new_parts = [], []
    for i, part in enumerate(parts):
        if i in first:
            run = first[i]
            new_parts.append(
                dataclasses.replace(
                    parts[run[0]],
                    cos_cut=min(parts[j].cos_cut for j in run),
                    bright_cos_cut=min(parts[j].bright_cos_cut for j in run),
                    ladder=tuple(weights[j] for j in run),
                )
            )
            new_weights.append(1.0)
        elif i not in fused:
            new_parts.append(part)
            new_weights.append(weights[i])
    return new_weights, new_parts


def _fuse_polynomial(weights: list, parts: list, shares) -> tuple[list, list]:
    """A mixture level's wide components of integer exponent e <= MIXTURE_POLY_MAX_DEGREE fused
    into one polynomial lobe sum_k c_k max(x, 0)^k of weight 1 (LevelPlan.poly, placed last):
    one pass over the taps in place of one per term, and no logarithm or exponential per tap
    (cubebake.kernels.prefilter._poly_lanes). It reads the blocks of its terms (the same, they
    are all wide) at the interpolation factor of its sharpest term, and every tap in front of
    an output texel (no cutoff); its bright texels in smaller blocks where it carries much of
    the level (MIXTURE_POLY_BRIGHT_SHARE; shares: the terms' f_k). Returns the new (weights, parts)."""
    fused = [
        i
        for i, part in enumerate(parts)
        if part.wide and float(part.exponent).is_integer() and part.exponent <= MIXTURE_POLY_MAX_DEGREE
    ]
    if not fused:
        return weights, parts
    degree = int(max(parts[i].exponent for i in fused))
    poly = [0.0] * (degree + 1)
    for i in fused:
        poly[int(parts[i].exponent)] += weights[i]
    sharpest = max(fused, key=lambda i: parts[i].exponent)
    blocks = max(parts[i].blocks for i in fused)
    share = sum(shares[i] for i in fused)
    lobe = dataclasses.replace(
        parts[sharpest],
        exponent=float(degree),
        cos_cut=0.0,
        bright_cos_cut=0.0,
        blocks=blocks,
        moments=blocks > 0,
        interpolate=min(parts[i].interpolate for i in fused),
        poly=tuple(poly),
        bright_block=MIXTURE_POLY_BRIGHT_BLOCK if share >= MIXTURE_POLY_BRIGHT_SHARE else 0,
    )
    keep = [i for i in range(len(parts)) if i not in fused]
    return [weights[i] for i in keep] + [1.0], [parts[i] for i in keep] + [lobe]


def prefilter_chain(
    source,
    exponents,
    sizes,
    *,
    keep_base: bool = False,
    exact: bool = False,
    threads: int | None = None,
    stats: list | None = None,
) -> list[np.ndarray]:
    """The prefiltered specular MIP chain of an input's texels.

    source : an :class:`~cubebake.texels.InputTexels` (``texels.input_texels(envmap, ...)``), or
        a cube ndarray (6, N, N, 3) float32 of linear HDR radiance, finite, in the face order and
        texel layout of cubebake.cubemap (its texels are the input).
    exponents : sequence of M lobe exponents e > 0 (float), e.g. lobes.level_exponents(...).
    sizes : sequence of M output face sizes >= 1, e.g. settings.level_sizes(N, M).
    keep_base : level 0 is a copy of the cube ``source`` (needs sizes[0] == N), unfiltered.
    exact : filter every level from the input's texels as point taps with cutoff EXACT_CUTOFF.
    threads : numba threads for this call (restored afterwards), None = numba's current count.
        The result is bit-identical at any thread count.
    stats : if a list, one dict per level is appended: size, exponent, blocks, interpolate (see
        LevelPlan) and taps (the number of tap x output-texel evaluations, SIMD lanes of partial
        tiles included).

    Returns a list of M arrays (6, sizes[m], sizes[m], 3) float32 (radiance, same units as the input).
    Raises ValueError for arrays or arguments of the wrong shape, dtype or range.
    """
    texels, faces, exponents, sizes = _validate(source, exponents, sizes, keep_base, threads)
    import numba

    previous = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(threads)
    try:
        plan = plan_chain(texels, exponents, sizes, keep_base, exact)
        sums = bin_texels(texels, plan.block_sets, bright=plan.bright)
        return filter_chain(plan, sums, texels, faces, stats)
    finally:
        if threads is not None:
            numba.set_num_threads(previous)


def prefilter_mixture_chain(
    source, mixtures, sizes, *, exact: bool = False, threads: int | None = None, stats: list | None = None
) -> list[np.ndarray]:
    """:func:`prefilter_chain` for levels whose weight is a positive sum of cosine powers (the GGX
    levels: ``mixtures`` = [lobes.ggx_cosine_powers(alpha)[:2] for each level]): one (exponents,
    coefficients) per level, all > 0; sizes, exact, threads and stats as there (stats: one dict
    per level, taps summed over its components). Returns M arrays (6, n, n, 3) float32."""
    mixtures = [(np.asarray(e, dtype=np.float64), np.asarray(c, dtype=np.float64)) for e, c in mixtures]
    for e, c in mixtures:
        if e.ndim != 1 or e.shape != c.shape or len(e) < 1 or not (e > 0).all() or not (c > 0).all():
            raise ValueError("each mixture must be (exponents, coefficients) of the same length, all > 0")
    texels, _, _, sizes = _validate(source, np.ones(len(mixtures)), sizes, False, threads)
    import numba

    previous = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(threads)
    try:
        plan = plan_mixture_chain(texels, mixtures, sizes, exact)
        sums = bin_texels(texels, plan.block_sets, bright=plan.bright)
        return filter_chain(plan, sums, texels, None, stats)
    finally:
        if threads is not None:
            numba.set_num_threads(previous)


@dataclass(frozen=True, eq=False)
class TapSet:
    """Taps of one kind in cells: records (T, TAP_FIELDS) float32 grouped by cell, starts
    (6 B B + 1,) int64 the first record of each of the B x B equal-angle cells per face,
    edges (B + 1,) their boundaries (:func:`~cubebake.texels.block_edges`), margin how far
    (face coordinates) a tap's texels may lie outside its cell."""

    records: np.ndarray
    starts: np.ndarray
    edges: np.ndarray
    margin: float


def filter_chain(
    plan: ChainPlan, sums, texels: InputTexels, base: np.ndarray | None = None, stats: list | None = None
) -> list[np.ndarray]:
    """The levels of ``plan`` from the block sums of :func:`cubebake.texels.bin_texels` (which
    must hold ``plan.block_sets``, summed with ``plan.bright``); point taps are made from
    ``texels`` when a level needs them; ``base``: the cube a kept level 0 copies."""
    tap_sets = {}  # blocks (0: point taps) -> TapSet, made once for the levels that share them
    bright_sets = {}  # bright block size -> (records, cells, cell_starts)
    shared = {}  # a mixture component's exponent -> its rest's coarse samples, for the smaller levels
    chain = []
    for lp in plan.levels:
        visited = 0
        if lp.copy:
            chain.append(base.copy())
        elif isinstance(lp, MixturePlan):
            out, visited = _filter_mixture(plan, sums, texels, lp, tap_sets, bright_sets, shared)
            chain.append(out)
        else:
            if lp.blocks not in tap_sets:
                tap_sets[lp.blocks] = _tap_set(plan, sums, texels, lp)
            bright = _level_bright(plan, lp, bright_sets)
            out, visited = filter_level(tap_sets[lp.blocks], lp, bright)
            chain.append(out)
        if stats is not None:
            stats.append(
                dict(size=lp.size, exponent=lp.exponent, blocks=lp.blocks, interpolate=lp.interpolate, taps=visited)
            )
    return chain


def _filter_mixture(
    plan: ChainPlan, sums, texels: InputTexels, lp: MixturePlan, tap_sets: dict, bright_sets: dict, shared: dict
):
    """A mixture level (6, n, n, 3) float32 and the taps visited: sum_k c_k N_k / sum_k c_k A_k
    over its components, summed in float32 in the components' order (positive terms, at most a
    few dozen: rounding of 1e-6; a float64 total of a 4096-face level would take 3 GiB).

    The levels of a GGX chain share their exponents (lobes.GGX_FIT_LOWEST), and a component's
    sums are the same function of R at every level: a component interpolated at its first (the
    largest) level keeps its rest's coarse samples in ``shared``, and the smaller levels
    interpolate theirs from them (:func:`resample_sums`, as many samples per lobe width), adding
    their own bright taps at every texel. Resampling is linear, so the components whose samples
    lie on the same grid are summed there (float64, c_k times each) and resampled once."""
    total = None
    visited = 0
    pending = {}
    for c, part in zip(lp.weights, lp.components):
        if part.blocks not in tap_sets:
            tap_sets[part.blocks] = _tap_set(plan, sums, texels, part)
        bright = _level_bright(plan, part, bright_sets, wide_points=False)
        # a polynomial's or a ladder's coefficients are the level's own: its samples are not shared
        held = None if part.poly or part.ladder else shared
        part_sums, taps = component_sums(tap_sets[part.blocks], part, bright, held, pending, c)
        visited += taps
        if part_sums is None:
            continue
        part_sums *= np.float32(c)
        if total is None:
            total = part_sums
        else:
            total += part_sums
    for (origin, spacing, _), coarse in pending.items():
        rest = resample_sums(coarse, origin, spacing, lp.size)
        if total is None:
            total = rest
        else:
            total += rest
    return divide_sums(total), visited


def component_sums(
    taps: TapSet, lp: LevelPlan, bright=None, shared: dict | None = None, pending: dict | None = None, weight=1.0
) -> tuple[np.ndarray | None, int]:
    """The lobe sums N (RGB) and A of one level plan, undivided: (6, size, size, SUMS) float32, and
    the taps visited; with lp.interpolate = F > 1 at every F-th texel and an apron of
    INTERPOLATE_POINTS / 2 samples and interpolated, the bright taps summed at every texel.
    shared: None, or a dict exponent -> (coarse sums, origin, spacing) of a larger level's
    samples of the same lobe and taps; a level interpolated (F > 1) reads them when there
    (:func:`resample_sums`) and leaves its own there otherwise. pending: None, or a dict
    (origin, spacing, shape) -> float64 samples to which weight x the shared samples read are
    added instead of being resampled here (the caller resamples each sum once); the returned
    sums then hold the bright taps only (None when there are none)."""
    from .kernels import prefilter as kernels
    from .kernels.prefilter import CUT_CLASSES

    no_bright = no_bright_taps()
    bright_taps, class_cos = bright if bright is not None else (no_bright, np.full(CUT_CLASSES, lp.bright_cos_cut))
    lobe = lp.kernel_lobe
    tap_set = (taps.records, taps.starts, taps.edges, taps.margin)
    axes = cubemap.FACE_AXES
    size, factor = lp.size, lp.interpolate
    full_grid = (axes, size, 1.0 / size - 1.0, 2.0 / size)
    key = (lp.exponent, lp.blocks, lp.cos_cut, lp.wide)
    held = shared.get(key) if shared is not None else None
    if factor <= 1 and (held is None or size < MIXTURE_RESAMPLE_MIN_SIZE):
        out, tile_taps = kernels.filter_level(tap_set, full_grid, lobe, (*bright_taps, class_cos), divide=False)
        return out, int(tile_taps.sum()) * kernels.LANES
    apron = INTERPOLATE_POINTS // 2
    coarse_grid = _coarse_grid(axes, size, factor, apron)
    visited = 0
    if held is None:
        coarse, tile_taps = kernels.filter_level(tap_set, coarse_grid, lobe, (*no_bright, class_cos), divide=False)
        visited = int(tile_taps.sum()) * kernels.LANES
        if shared is not None:
            shared[key] = (coarse, coarse_grid[2], coarse_grid[3])
    sun = None
    if bright_taps is not no_bright:
        no_taps = (no_bright[0], np.zeros(1, np.int64), np.zeros(1), 0.0)
        sun, tile_taps = kernels.filter_level(no_taps, full_grid, lobe, (*bright_taps, class_cos), divide=False)
        visited += int(tile_taps.sum()) * kernels.LANES
    if held is None:
        return interpolate_sums(coarse, size, factor, apron, add_to=sun), visited
    if pending is not None:
        coarse, origin, spacing = held
        grid = (origin, spacing, coarse.shape)
        part = coarse.astype(np.float64) * weight
        if grid in pending:
            pending[grid] += part
        else:
            pending[grid] = part
        return sun, visited
    rest = resample_sums(*held, size)
    if sun is not None:
        rest += sun
    return rest, visited


def resample_sums(coarse: np.ndarray, origin: float, spacing: float, size: int) -> np.ndarray:
    """Sums (6, size, size, C) float32 at the texel centres of a level of ``size`` faces from
    samples coarse (6, m, m, C) float32 at face coordinates origin + q spacing (q = 0 .. m - 1,
    on both axes), by the INTERPOLATE_POINTS-point Lagrange interpolation along each axis (the
    points about each texel centre: the samples must reach INTERPOLATE_POINTS / 2 beyond the
    face, as interpolate_sums's apron does). float64 sums, in a fixed order."""
    half = INTERPOLATE_POINTS // 2
    where = ((np.arange(size) + 0.5) * (2.0 / size) - 1.0 - origin) / spacing
    first = np.floor(where).astype(np.int64) - (half - 1)
    if first.min() < 0 or first.max() + INTERPOLATE_POINTS > coarse.shape[1]:
        raise ValueError("the samples do not reach far enough beyond the face")
    weights = np.ones((INTERPOLATE_POINTS, size))
    for k in range(INTERPOLATE_POINTS):
        for j in range(INTERPOLATE_POINTS):
            if j != k:
                weights[k] *= (where - (first + j)) / (k - j)
    # the points' weights applied one after another (float64, k = 0 .. P - 1): along t, then s
    samples = coarse.astype(np.float64)
    rows = weights[0][None, :, None, None] * samples[:, first]
    for k in range(1, INTERPOLATE_POINTS):
        rows += weights[k][None, :, None, None] * samples[:, first + k]
    out = weights[0][None, None, :, None] * rows[:, :, first]
    for k in range(1, INTERPOLATE_POINTS):
        out += weights[k][None, None, :, None] * rows[:, :, first + k]
    return out.astype(np.float32)


def _tap_set(plan: ChainPlan, sums, texels: InputTexels, lp: LevelPlan) -> TapSet:
    """The taps level ``lp`` reads: the input's texels as points, or its block set's moments."""
    if lp.points:
        records, starts = point_taps(texels, plan.point_cells, plan.bright)
        return TapSet(records, starts, block_edges(plan.point_cells), 0.0)
    records, starts = block_taps(sums.sets[lp.blocks])
    return TapSet(records, starts, block_edges(lp.blocks), sums.margins[lp.blocks])


def _level_bright(plan: ChainPlan, lp: LevelPlan, made: dict, wide_points: bool = True):
    """(bright taps (records, cells, cell_starts), class_cos (CUT_CLASSES,)) of level ``lp``:
    the plan's bright texels in blocks (made once per block size, in ``made``), each cell in its
    cutoff class; no bright taps when the plan has none. wide_points: wide lobes keep point
    taps (the chains of phong and blinn); False (a mixture's components, whose wide terms carry
    a small part of the weight and would read every bright texel at every texel) merges them too."""
    from .kernels.prefilter import CUT_CLASSES

    if plan.bright is None:
        return no_bright_taps(), np.full(CUT_CLASSES, lp.bright_cos_cut)
    # wide lobes (the band form of the expansion, at the horizon) keep point taps
    block = 1 if lp.wide and wide_points and not lp.poly else bright_block_size(plan.bright_grid, lp.sharpest)
    if lp.bright_block:
        block = min(block, lp.bright_block)
    if block not in made:
        made[block] = _bright_taps(plan.bright, plan.bright_grid, block)
    if lp.poly:  # a polynomial lobe: merged blocks for its degree, every tap in front (no cutoff)
        return made[block], np.zeros(CUT_CLASSES)
    records, cells, cell_starts = made[block]
    cells, class_cos = bright_classes(plan.bright, cells, lp.exponent)
    return (records, cells, cell_starts), class_cos


def filter_level(taps: TapSet, lp: LevelPlan, bright=None) -> tuple[np.ndarray, int]:
    """One level (6, size, size, 3) float32 (the normalized lobe sum N / A, see
    :func:`cubebake.kernels.prefilter.filter_level`) and the number of taps visited: the lobe sum
    over ``taps`` and the bright taps ``bright`` ((records, cells,
    cell_starts), class_cos) at every output texel centre, or, with ``lp.interpolate`` = F > 1,
    at every F-th texel (with an apron of INTERPOLATE_POINTS / 2 samples) and interpolated in
    between (:func:`interpolate_sums`, as :func:`component_sums` does), the bright taps then
    summed at every texel."""
    if lp.interpolate > 1:
        sums, visited = component_sums(taps, lp, bright)
        return divide_sums(sums), visited
    from .kernels import prefilter as kernels
    from .kernels.prefilter import CUT_CLASSES

    bright_taps, class_cos = (
        bright if bright is not None else (no_bright_taps(), np.full(CUT_CLASSES, lp.bright_cos_cut))
    )
    size = lp.size
    tap_set = (taps.records, taps.starts, taps.edges, taps.margin)
    grid = (cubemap.FACE_AXES, size, 1.0 / size - 1.0, 2.0 / size)
    out, tile_taps = kernels.filter_level(tap_set, grid, lp.kernel_lobe, (*bright_taps, class_cos))
    return out, int(tile_taps.sum()) * kernels.LANES


def filter_chain_at(plan: ChainPlan, sums, texels: InputTexels, grids) -> list[list[np.ndarray]]:
    """The levels of ``plan`` (none kept as a copy) at other output points than cube texels:
    grids[m] is a list of grids (face_axes (6, 3, 3), n, origin, spacing) of six affine patches
    each (see :func:`cubebake.kernels.prefilter.filter_level`; the octahedral chain's,
    cubebake.octahedral.patch_grids). Returns per level the (6, n, n, 3) float32 N / A of each of
    its grids, every point evaluated (no interpolation), the taps and bright taps as
    :func:`filter_chain` reads them."""
    from .kernels import prefilter as kernels

    tap_sets, bright_sets, chain = {}, {}, []
    for lp, level_grids in zip(plan.levels, grids):
        if lp.blocks not in tap_sets:
            tap_sets[lp.blocks] = _tap_set(plan, sums, texels, lp)
        taps = tap_sets[lp.blocks]
        bright_taps, class_cos = _level_bright(plan, lp, bright_sets)
        lobe = lp.kernel_lobe
        tap_set = (taps.records, taps.starts, taps.edges, taps.margin)
        chain.append([kernels.filter_level(tap_set, grid, lobe, (*bright_taps, class_cos))[0] for grid in level_grids])
    return chain


def octahedral_chain(plan: ChainPlan, sums, texels: InputTexels, sides) -> list[np.ndarray]:
    """The octahedral chain's levels (S_m, S_m, 3) float32 with their gutters (``sides`` S_m per
    level of ``plan``): the lobe sums at every core texel's own centre direction, through the
    eight affine patches of :func:`cubebake.octahedral.patch_grids` (:func:`filter_chain_at`)."""
    from .octahedral import add_gutter, assemble_patches, patch_grids

    outputs = filter_chain_at(plan, sums, texels, [patch_grids(side) for side in sides])
    return [add_gutter(assemble_patches(out, side)) for out, side in zip(outputs, sides)]


def divide_sums(sums: np.ndarray) -> np.ndarray:
    """(6, n, n, 3) float32 N / A of a level's lobe sums N (RGB) and A (6, n, n, SUMS) float32
    (0 where A = 0: no tap within the cutoff)."""
    from .kernels import prefilter as kernels

    return kernels.divide_level(sums)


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


def _coarse_grid(axes, size: int, factor: int, apron: int) -> tuple:
    """The grid (face_axes, n, origin, spacing) of a level of ``size`` faces evaluated at every
    factor-th texel, with ``apron`` samples beyond each face edge (see :func:`interpolate_sums`)."""
    return axes, -(-size // factor) + 2 * apron, 1.0 / size - 1.0 - apron * factor * 2.0 / size, factor * 2.0 / size


def interpolate_sums(coarse: np.ndarray, size: int, factor: int, apron: int, add_to=None) -> np.ndarray:
    """A level's sums (6, size, size, C) float32 from their values at every factor-th texel.

    coarse (6, m, m, C) float32, m = ceil(size / factor) + 2 apron: the level at texels
    (factor q, factor p) for q, p = -apron .. ceil(size / factor) - 1 + apron (face coordinates
    extended beyond the face, where they are directions on the neighbouring faces). Those texels
    are copied, the others are the 2 apron-point Lagrange interpolation along each axis in turn
    (separable). N and A of the clamped rest are smooth at the texel scale when the lobe is
    INTERPOLATE_SIGMA_TEXELS coarse samples wide (the bright taps, sharper, are evaluated at every
    texel: add_to, None or their sums (6, size, size, C) float32, to which the interpolated sums
    are added in place and which is returned).
    """
    from .kernels import prefilter as kernels

    return kernels.interpolate_level(coarse, size, factor, apron, _lagrange_weights(2 * apron, factor), add_to)


def no_bright_taps():
    """(bright, cells, cell_starts) of no bright taps."""
    from .kernels.texels import TAP_FIELDS

    return np.zeros((1, TAP_FIELDS), dtype=np.float32), np.zeros((0, 8)), np.zeros(1, np.int64)


def bright_classes(bright: BrightTexels, cells: np.ndarray, exponent: float) -> tuple[np.ndarray, np.ndarray]:
    """The cutoff classes of the bright cells for a level of lobe exponent e: (cells (C, 8) with
    column 6 each cell's class k, class_cos (CUT_CLASSES,) float64, the cos_cut of class k,
    (CUTOFF 10^-k)^(1 / e)).

    A tap of energy E at lobe weight w (w = 1 at the peak) adds w E / A to the level, A = 2 pi /
    (e + 1) the summed weights; the cutoff CUTOFF relative to the peak is enough for most taps,
    but a sun of 1e5 times the sky would leave a step where its lobe is cut. So a cell of largest
    tap energy E_max is cut at c = BRIGHT_DROP median 2 pi / ((e + 1) E_max), rounded down to a
    power of ten between CUTOFF and CUTOFF 10^-(CUT_CLASSES - 1) = 1e-12 (the fast exponential
    of the lanes, p(z / 16)^16, is within 4% down to 1e-12, and such far taps weigh nothing)."""
    from .kernels.prefilter import CUT_CLASSES

    class_cos = (CUTOFF * 10.0 ** -np.arange(CUT_CLASSES)) ** (1.0 / exponent)
    wanted = BRIGHT_DROP * bright.median * 2.0 * math.pi / ((exponent + 1.0) * np.maximum(cells[:, 7], 1e-300))
    with np.errstate(divide="ignore"):
        k = np.ceil(np.log10(CUTOFF / np.maximum(wanted, 1e-300)) - 1e-9)
    out = cells.copy()
    out[:, 6] = np.clip(k, 0, CUT_CLASSES - 1)
    return out, class_cos


def split_bright(texels: InputTexels) -> BrightTexels | None:
    """Split the input into a clamped rest and the bright excess of its brightest texels.

    Texels of luminance Y above T = BRIGHT_RATIO x the median luminance (raised so that at most
    BRIGHT_MAX_FRACTION of the texels exceed it) are scaled by T / Y in the rest, which feeds the
    blocks; the difference (radiance - rest, per channel, times the texel's solid angle) is kept
    apart and filtered with the finer cutoff CUTOFF as point taps or small blocks
    (:func:`_bright_taps`). The rest's luminance is at most T, so its taps may be cut at the
    larger C = max(CUTOFF, min(RESIDUAL_MAX_CUTOFF, CUTOFF Y_max / T, RESIDUAL_DROP Y_median / T)):
    a dropped rest tap then weighs at most C T <= CUTOFF Y_max (the old bound for any dropped tap)
    and <= RESIDUAL_DROP Y_median per unit lobe peak, and a uniform rest loses the fraction C of
    the lobe's energy. Texels without solid angle (a probe's corners) take no part.

    Returns the :class:`~cubebake.texels.BrightTexels`, or None when no texel is that bright.
    """
    flat = texels.luminance  # float32 luminances
    valid = texels.valid()
    if valid is not None:
        where = np.flatnonzero(valid)
        flat = flat[where]
    size = flat.size
    if size == 0:
        return None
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
    median = float(values[middle]) if size % 2 else 0.5 * (float(values[middle]) + float(values[middle + 1 :].min()))
    median = max(median, 0.0)
    threshold = BRIGHT_RATIO * median
    highest = size - cap - 1
    if highest > middle:
        above = part[middle + 1 :]
        above.partition(highest - middle - 1)
        y_cap = float(above.view(np.float32)[highest - middle - 1])
    else:
        y_cap = float(np.partition(flat, max(highest, 0))[max(highest, 0)])
    del part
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
        return None
    luma = flat[index].astype(np.float64)
    if valid is not None:
        index = where[index]
    scale = (threshold / luma).astype(np.float32)
    radiance = texels.pixels[index]
    rest = radiance * scale[:, None]  # float32, as the binning kernel clamps it
    omega = _solid_angles_at(texels, index)
    energy = (radiance.astype(np.float64) - rest.astype(np.float64)) * omega[:, None]
    cutoff = CUTOFF
    if threshold > 0.0:
        cutoff = max(CUTOFF, min(RESIDUAL_MAX_CUTOFF, CUTOFF * y_max / threshold, RESIDUAL_DROP * median / threshold))
    return BrightTexels(
        index=index.astype(np.int64),
        scale=scale,
        energy=energy,
        direction=texels.directions(index),
        threshold=float(threshold),
        median=median,
        cutoff=float(cutoff),
    )


def _solid_angles_at(texels: InputTexels, index: np.ndarray) -> np.ndarray:
    """(T,) float64 solid angles of the flat texel indices ``index``."""
    if texels.kind == "latlong":
        return texels.rows[index // texels.width, 2]
    if texels.kind in ("probe", "octahedral"):  # a per-texel table (cubebake.texels)
        return texels.grid[..., 3].reshape(-1)[index]
    n = texels.width
    return texels.grid[(index // n) % n, index % n, 1]


def bright_block_size(grid: int, exponent: float) -> int:
    """Bright texels are merged in blocks of b x b cells of the bright grid (face size ``grid``)
    for a level of lobe exponent e: the largest power of two b <= BRIGHT_CELL whose width 2 b / grid
    at the face centre is at most BRIGHT_BLOCK_RATIO / sqrt(e) (b = 1: exact point taps)."""
    b = 1
    while 2 * b <= BRIGHT_CELL and 2.0 * (2 * b) / grid <= BRIGHT_BLOCK_RATIO / math.sqrt(exponent):
        b *= 2
    return b


def _grid_keys(direction: np.ndarray, grid: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(face, row, column) int64 of the cells of a regular grid-face cube holding directions (T, 3)."""
    face, s, t = cubemap.direction_to_face_uv(direction)
    return (face.astype(np.int64), cubemap.face_coordinate_to_index(t, grid), cubemap.face_coordinate_to_index(s, grid))


def _bright_taps(bright: BrightTexels, grid: int, block: int):
    """Tap records of the bright excess, grouped in cells of BRIGHT_CELL x BRIGHT_CELL cells of the
    bright grid (face size ``grid``) with a bounding cone each, so that a tile finds the few that
    reach it.

    block = 1: every bright texel is a point tap at its own direction (exact); block > 1: the
    texels in each block x block cells of the grid are merged into one record holding its exact
    energy and the luminance-weighted moments of its texel centres (as the block sums).
    Returns (records (R, TAP_FIELDS) float32 ordered by cell, cells (C, 8) float64 (unit axis,
    radius r in radians, cos r, sin r, 0 (the class, see bright_classes), the largest luminance
    of a record's energy), cell_starts (C + 1,) int64).
    """
    from .kernels.texels import TAP_FIELDS

    face, row, column = _grid_keys(bright.direction, grid)
    per_side = (grid + block - 1) // block
    key = (face * per_side + row // block) * per_side + column // block
    energy = bright.energy
    d = bright.direction
    if block == 1:  # one record per texel, ordered by grid cell (then input order)
        order = np.argsort(key, kind="stable")
        keys = key[order]
        records = np.zeros((len(order), TAP_FIELDS), dtype=np.float64)
        records[:, 0:3] = energy[order]
        records[:, 3:6] = d[order]
    else:
        keys, group = np.unique(key, return_inverse=True)  # sorted by face, block row, block column
        count = len(keys)

        def total(values):
            return np.bincount(group, weights=values, minlength=count)

        w = np.maximum(cubemap.luminance(energy), 0.0) + 1e-30
        weight = total(w)
        records = np.zeros((count, TAP_FIELDS), dtype=np.float64)
        for c in range(3):
            records[:, c] = total(energy[:, c])
        mean = np.stack([total(w * d[:, a]) for a in range(3)], axis=1) / weight[:, None]
        records[:, 3:6] = mean
        records[:, 6] = np.maximum(1.0 - (mean * mean).sum(axis=1), 0.0)
        pairs = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]
        for field, (a, b) in enumerate(pairs):
            second = total(w * d[:, a] * d[:, b]) / weight - mean[:, a] * mean[:, b]
            records[:, 7 + field] = np.maximum(second, 0.0) if a == b else second
        for c in range(3):
            for a in range(3):
                records[:, 13 + 3 * c + a] = total(energy[:, c] * d[:, a]) - records[:, c] * mean[:, a]
    # cells: blocks of the same face and BRIGHT_CELL x BRIGHT_CELL grid cells (block divides it)
    face = keys // (per_side * per_side)
    block_row = (keys // per_side) % per_side
    block_column = keys % per_side
    cells_per_side = (grid + BRIGHT_CELL - 1) // BRIGHT_CELL
    cell = (
        face * cells_per_side + block_row * block // BRIGHT_CELL
    ) * cells_per_side + block_column * block // BRIGHT_CELL
    order = np.argsort(cell, kind="stable")
    records = records[order]
    unit = records[:, 3:6] / np.linalg.norm(records[:, 3:6], axis=1, keepdims=True)
    cell_keys, starts = np.unique(cell[order], return_index=True)
    cell_starts = np.append(starts, len(records)).astype(np.int64)
    cells = np.zeros((len(cell_keys), 8))
    largest = cubemap.luminance(records[:, 0:3])
    for c in range(len(cell_keys)):
        cells[c, 7] = largest[cell_starts[c] : cell_starts[c + 1]].max()
        members = unit[cell_starts[c] : cell_starts[c + 1]]
        axis = members.sum(axis=0)
        axis /= np.linalg.norm(axis)
        cells[c, 0:3] = axis
        cosines = members[:, 0] * axis[0] + members[:, 1] * axis[1] + members[:, 2] * axis[2]
        cells[c, 3] = float(np.arccos(np.clip(cosines, -1.0, 1.0)).max()) + 1e-6
    cells[:, 4] = np.cos(cells[:, 3])
    cells[:, 5] = np.sin(cells[:, 3])
    return records.astype(np.float32), cells, cell_starts


def _validate(source, exponents, sizes, keep_base, threads):
    """(texels, faces or None, exponents (M,) float64, sizes list) of prefilter_chain's arguments."""
    faces = None
    if isinstance(source, InputTexels):
        texels = source
    else:
        faces = source
        if not isinstance(faces, np.ndarray):
            raise ValueError(f"source must be InputTexels or a numpy array, got {type(faces).__name__}")
        if faces.ndim != 4 or faces.shape[0] != 6 or faces.shape[1] != faces.shape[2] or faces.shape[3] != 3:
            raise ValueError(f"faces must have shape (6, N, N, 3), got {faces.shape}")
        if faces.shape[1] < 1:
            raise ValueError("faces must have N >= 1")
        if faces.dtype != np.float32:
            raise ValueError(f"faces must be float32, got {faces.dtype}")
        if not np.isfinite(faces).all():
            raise ValueError("faces hold NaN or infinite values")
        faces = np.ascontiguousarray(faces)
        texels = cube_texels(faces)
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
    if keep_base and (faces is None or sizes_list[0] != faces.shape[1]):
        raise ValueError("keep_base needs a cube source of face size sizes[0]")
    if threads is not None:
        import numba

        if int(threads) != threads or not 1 <= threads <= numba.config.NUMBA_NUM_THREADS:
            raise ValueError(f"threads must be 1 .. {numba.config.NUMBA_NUM_THREADS}, got {threads!r}")
    return texels, faces, exponents, sizes_list
