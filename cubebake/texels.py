"""The input's own texels: where each one looks, how much of the sphere it covers, and the one
pass that sums them for the chain, the SH and the irradiance cube.

The truth of a bake
-------------------
Every number a bake writes is a sum over the texels j of the user's map, each a point at its
centre direction d_j (after ``--rotate-y`` / ``--mirror-x``) with its exact solid angle Omega_j
and radiance L_j, and nothing is resampled first (resampling spreads a sun over the texels it
lands in, which widens every lobe by the texel's own variance):

    level m:     out(R) = sum_j L_j Omega_j w(R . d_j) / sum_j Omega_j w(R . d_j),  w(x) = max(x, 0)^e
    SH:          L_lm   = sum_j L_j Omega_j Y_lm(d_j)
    irradiance:  E(n)   = sum_j L_j Omega_j max(n . d_j, 0)
    average:     a      = sum_j L_j Omega_j / sum_j Omega_j

(the prefilter's discrete normalization, dividing by the summed weights, keeps a constant map
constant to float rounding at every level and size). Directions and solid angles per layout
(:mod:`cubebake.cubemap`): lat-long texel centres with their exact band areas; cube faces (every
cube layout: crosses, strips, face files, OpenEXR and DDS cubes) with the exact texel solid angles
of the face grid; angular probes with their exact texel solid angles (0 outside the disc);
octahedral maps with their exact texel solid angles (closed form, :mod:`cubebake.octahedral`).
``tests/reference.py`` computes the same sums by brute force, written apart from this code.

One pass
--------
:func:`bin_texels` reads every texel once (kernels in :mod:`cubebake.kernels.texels`): each
texel is located on the cube (the face of its direction's major axis, and there the cells of
every grid whose rectangle holds its centre) and added to the moment sums of its cell in each
block set the chain needs, to the irradiance grid, to the SH projection and to the totals. The
blocks hold the input exactly (energy, the luminance-weighted mean direction and covariance of
their texel centres, offsets): nothing is blurred before filtering.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from . import cubemap

KINDS = ("latlong", "cube", "probe", "octahedral")

_CODES = {"latlong": 0, "cube": 1, "probe": 2, "octahedral": 2}
"""The kernels' layout code of each kind (cubebake.kernels.texels LATLONG, CUBE, PROBE): an
octahedral map is read like a probe, from a per-texel table of directions and solid angles."""


@dataclass(frozen=True, eq=False)
class InputTexels:
    """The texels of an input map as the kernels read them.

    kind : "latlong", "cube", "probe" or "octahedral"; pixels : (K, 3) float32 linear radiance,
    flat in storage order (a lat-long, probe or octahedral image row by row; a cube face by face); shape : the map's shape
    ((H, W) or (6, N, N)); width : texels per storage row (W, or N for a cube); rows, cols,
    grid : the geometry tables of :mod:`cubebake.kernels.texels`; transform : (3, 3) float64,
    input direction -> output direction (``resample.orientation_matrix``); texel_angle : the
    largest angular extent of a texel in radians (2 pi / W at a lat-long's equator, 2 / N at a
    cube face's centre, 2 pi / W across a probe's rim, 3 x 2 / W at an octahedral map's
    face centres).
    """

    kind: str
    pixels: np.ndarray
    shape: tuple
    width: int
    rows: np.ndarray
    cols: np.ndarray
    grid: np.ndarray
    transform: np.ndarray
    texel_angle: float

    @property
    def code(self) -> int:
        return _CODES[self.kind]

    @property
    def count(self) -> int:
        """K, the number of texels (those without solid angle included)."""
        return int(self.pixels.shape[0])

    def kernel_geometry(self) -> tuple:
        """(code, width, rows, cols, grid, face_axes, transform): the geometry arguments of the kernels."""
        return self.code, self.width, self.rows, self.cols, self.grid, cubemap.FACE_AXES, self.transform

    @functools.cached_property
    def located(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(faces (K,) uint8, order (K',) int32, starts (7,) int64): each texel's cube face
        (NO_FACE without solid angle), and the texel indices grouped by face in input order,
        face f's at order[starts[f]:starts[f + 1]]."""
        from .kernels import texels as kernels
        from .kernels._threads import run_rows

        faces = np.empty(self.count, dtype=np.uint8)
        run_rows(kernels.texel_faces_rows, self.count // self.width, *self.kernel_geometry(), faces, min_rows=64)
        order = np.empty(int(np.count_nonzero(faces != kernels.NO_FACE)), dtype=np.int32)
        starts = np.zeros(7, dtype=np.int64)
        kernels.sort_by_face(faces, order, starts)
        return faces, order, starts

    @functools.cached_property
    def luminance(self) -> np.ndarray:
        """(K,) float32 Rec. 709 luminance of every texel, the same values as cubemap.luminance
        (a kernel without its three temporary copies: 150 ms of fresh pages at 4096 x 2048)."""
        from .kernels import texels as kernels
        from .kernels._threads import run_rows

        out = np.empty(self.count, dtype=np.float32)
        run_rows(
            kernels.luminance_rows,
            -(-self.count // 1024),
            self.pixels,
            cubemap.LUMINANCE_WEIGHTS.astype(np.float32),
            out,
            min_rows=64,
        )
        return out

    def solid_angles(self) -> np.ndarray:
        """(K,) float64 exact solid angle of every texel, sr."""
        if self.kind == "latlong":
            return np.repeat(self.rows[:, 2], self.width)
        if self.kind == "cube":
            return np.broadcast_to(self.grid[..., 1], (6,) + self.grid.shape[:2]).reshape(-1).copy()
        return self.grid[..., 3].reshape(-1).copy()

    def weighted_sum(self, values: np.ndarray) -> float:
        """sum_k values[k] Omega_k in float64 for values (K,) (without a (K,) float64 copy of the
        solid angles for lat-long and cube maps)."""
        if self.kind == "latlong":
            per_row = values.reshape(-1, self.width).sum(axis=1, dtype=np.float64)
            return float((per_row * self.rows[:, 2]).sum())
        if self.kind == "cube":
            n = self.width
            return float((values.reshape(6, n, n).sum(axis=0, dtype=np.float64) * self.grid[..., 1]).sum())
        return float((values.reshape(self.grid.shape[:2]).astype(np.float64) * self.grid[..., 3]).sum())

    def directions(self, texels: np.ndarray) -> np.ndarray:
        """(T, 3) float64 turned unit centre directions of the flat texel indices ``texels``."""
        from .kernels import texels as kernels

        texels = np.ascontiguousarray(texels, dtype=np.int32).reshape(-1)
        out = np.empty((texels.shape[0], 4))
        kernels.texel_geometry(*self.kernel_geometry(), texels, 0, texels.shape[0], out)
        return out[:, :3]

    def valid(self) -> np.ndarray | None:
        """(K,) bool: texels with solid angle, or None when every texel has some."""
        if self.kind != "probe":
            return None
        return self.grid[..., 3].reshape(-1) > 0.0


def input_texels(envmap, rotate_y: float = 0.0, mirror_x: bool = False) -> InputTexels:
    """The texels of an :class:`~cubebake.layouts.EnvMap` (any kind of KINDS), turned by
    ``rotate_y`` degrees about +Y and then mirrored in x (``resample.orientation_matrix``)."""
    from .resample import orientation_matrix

    return texels_of(envmap.kind, envmap.pixels, orientation_matrix(rotate_y, mirror_x))


def cube_texels(faces: np.ndarray) -> InputTexels:
    """The texels of a cube (6, N, N, 3) float32 in the face table, not turned."""
    return texels_of("cube", faces, np.eye(3))


def texels_of(kind: str, pixels: np.ndarray, transform: np.ndarray) -> InputTexels:
    """InputTexels of ``pixels`` ((H, W, 3) for latlong, probe and octahedral (H = W); (6, N, N, 3)
    for cube)."""
    if kind not in KINDS:
        raise ValueError(f"unknown texel kind {kind!r}")
    pixels = np.asarray(pixels)
    shape = pixels.shape[:-1]
    if pixels.ndim != (4 if kind == "cube" else 3) or pixels.shape[-1] != 3 or min(shape) < 1:
        raise ValueError(
            f"{kind} pixels must have shape {'(6, N, N, 3)' if kind == 'cube' else '(H, W, 3)'}, got {pixels.shape}"
        )
    if kind == "cube" and (shape[0] != 6 or shape[1] != shape[2]):
        raise ValueError(f"cube pixels must have shape (6, N, N, 3), got {pixels.shape}")
    if kind == "octahedral" and shape[0] != shape[1]:
        raise ValueError(f"octahedral pixels must have shape (N, N, 3), got {pixels.shape}")
    flat = np.ascontiguousarray(pixels, dtype=np.float32).reshape(-1, 3)
    transform = np.ascontiguousarray(transform, np.float64)
    if kind == "latlong":
        h, w = shape
        lat = np.pi * (0.5 - (np.arange(h) + 0.5) / h)
        lon = np.pi * (1.0 - 2.0 * (np.arange(w) + 0.5) / w)
        rows = np.stack([np.sin(lat), np.cos(lat), cubemap.latlong_solid_angles(h, w)], axis=1)
        cols = np.stack([np.sin(lon), np.cos(lon), np.zeros(w)], axis=1)
        return InputTexels(
            kind, flat, shape, w, rows, cols, np.zeros((1, 1, 4)), transform, max(np.pi / h, 2.0 * np.pi / w)
        )
    if kind == "cube":
        n = shape[1]
        c = cubemap.texel_centers(n)
        table = np.stack([c, np.zeros(n), np.zeros(n)], axis=1)
        grid = np.zeros((n, n, 4))
        grid[..., 0] = 1.0 / np.sqrt(1.0 + c[None, :] ** 2 + c[:, None] ** 2)
        grid[..., 1] = cubemap.texel_solid_angles(n)
        return InputTexels(kind, flat, shape, n, table, table, grid, transform, 2.0 / n)
    no_table = np.zeros((1, 3))
    if kind == "octahedral":
        from . import octahedral

        n = shape[0]
        grid = np.zeros((n, n, 4))
        grid[..., :3] = octahedral.texel_directions(n)
        grid[..., 3] = octahedral.texel_solid_angles(n)
        return InputTexels(kind, flat, shape, n, no_table, no_table, grid, transform, octahedral.TEXEL_ANGLE * 2.0 / n)
    h, w = shape
    a = 2.0 * (np.arange(w) + 0.5) / w - 1.0
    b = 1.0 - 2.0 * (np.arange(h) + 0.5) / h
    grid = np.zeros((h, w, 4))
    grid[..., :3] = cubemap.probe_to_direction(a[None, :], b[:, None])
    grid[..., 3] = cubemap.probe_texel_solid_angles(h, w)
    return InputTexels(kind, flat, shape, w, no_table, no_table, grid, transform, 2.0 * np.pi / min(h, w))


def block_edges(blocks: int) -> np.ndarray:
    """Boundaries (blocks + 1,) float64 in face coordinates of equal-angle blocks: tan(-pi/4 + b pi / (2 blocks)).

    Along a face axis the angle a block subtends, at most atan(s1) - atan(s0) (on the face's
    middle row; less towards its corners), is then pi / (2 blocks) everywhere, where a regular grid's
    texels shrink threefold in angle from the centre to the border.
    """
    edges = np.tan(-0.25 * math.pi + np.arange(blocks + 1) * (0.5 * math.pi / blocks))
    edges[0], edges[-1] = -1.0, 1.0
    return edges


@dataclass(frozen=True, eq=False)
class BrightTexels:
    """The brightest texels, split into a clamped rest and their excess (see prefilter.split_bright).

    index : (B,) int64 flat texel indices, increasing; scale : (B,) float32, rest = radiance x
    scale (in float32); energy : (B, 3) float64 the excess (radiance - rest) x Omega; direction :
    (B, 3) float64 turned unit centre directions; threshold : the luminance T the rest is clamped
    to; median : the median luminance; cutoff : the lobe cutoff the rest's taps may use.
    """

    index: np.ndarray
    scale: np.ndarray
    energy: np.ndarray
    direction: np.ndarray
    threshold: float
    median: float
    cutoff: float


@dataclass(frozen=True, eq=False)
class TexelSums:
    """What :func:`bin_texels` summed.

    sets : {blocks B: raw sums (6, 2 B, 2 B, RAW_FIELDS) float64 of the clamped rest in the quarters
        of the B x B blocks (the 2 B equal-angle grid, which nests the B one), see block_taps};
    margins : {blocks B: how far (face coordinates) a texel of a block may lie outside it: 0 for
        the finest set, binned from the texels, half a unit for the sets cut from it (CUT)};
    irradiance : (6, F, F, 3, 3) float64 per cell and channel sum L_c Omega d of the rest, or None;
    sh_moments : (P, 3) float64 moments sum_j L_j Omega_j d_j^powers[k] of the full radiance for
        the monomials of sh_powers(sh_order), or None (cubebake.sh.coefficients turns them into L_lm);
    sh_order : the band the moments reach (-1 when there are none);
    energy : (3,) float64 sum L Omega; solid_angle : sum Omega (about 4 pi);
    bright : the BrightTexels the rest was clamped by, or None.
    """

    sets: dict
    margins: dict
    irradiance: np.ndarray | None
    sh_moments: np.ndarray | None
    sh_order: int
    energy: np.ndarray
    solid_angle: float
    bright: BrightTexels | None

    @property
    def average(self) -> np.ndarray:
        """(3,) float64 solid-angle-weighted mean radiance sum L Omega / sum Omega."""
        return self.energy / self.solid_angle


def luminance_floor(texels: InputTexels) -> float:
    """delta of the luminance weights (max(Y, 0) + delta) Omega: 1e-6 of the map's mean luminance
    (black blocks then fall back to solid-angle weights instead of 0 / 0)."""
    valid = texels.valid()
    luma = texels.luminance if valid is None else np.where(valid, texels.luminance, 0.0)
    mean = texels.weighted_sum(np.maximum(luma, 0.0)) / (4.0 * math.pi)
    return 1e-6 * max(mean, 0.0) + 1e-30


def _bright_lists(texels: InputTexels, bright: BrightTexels | None):
    """(bright_k (B,) int64, scale (B,) float32, starts (7,) int64): the bright texels grouped by
    face, increasing index within a face (the order bin_faces_rows meets them)."""
    if bright is None or len(bright.index) == 0:
        return np.zeros(1, np.int64), np.ones(1, np.float32), np.zeros(7, np.int64)
    faces = texels.located[0][bright.index]
    order = np.argsort(faces, kind="stable")
    starts = np.searchsorted(faces[order], np.arange(7)).astype(np.int64)
    return (
        np.ascontiguousarray(bright.index[order], dtype=np.int64),
        np.ascontiguousarray(bright.scale[order], dtype=np.float32),
        starts,
    )


def bin_texels(
    texels: InputTexels, block_sets=(), irradiance_size: int = 0, sh_order: int = -1, bright: BrightTexels | None = None
) -> TexelSums:
    """One pass over the input's texels (see the module docstring).

    block_sets : block counts B per face side: the raw moment sums of the clamped rest in the
        quarters of B x B equal-angle blocks (block_edges) per face (see block_taps);
    irradiance_size : F > 0 for the irradiance moments of the rest on an F x F regular grid per face;
    sh_order : >= 0 for the SH projection of the full radiance up to that band;
    bright : the split whose rest the blocks and the irradiance grid hold (None: the full radiance).
    Faces on threads; each cell summed in input order by one call: bit-identical at any thread count.
    """
    from .kernels import texels as kernels
    from .kernels._threads import run_rows

    block_sets = sorted(set(int(b) for b in block_sets))
    # the finest set is binned from the texels, every other one cut from its quarters (see
    # cut_sets: memory-bound, independent of the input's size and of the number of levels)
    finest = max(block_sets, default=0)
    binned = [finest] if block_sets else []
    _, order, starts = texels.located
    nb_max = 2 * finest
    set_edges = np.zeros((max(len(binned), 1), nb_max + 1))
    set_nb = np.array([2 * b for b in binned], dtype=np.int64)
    set_offsets = np.zeros(len(binned) + 1, dtype=np.int64)
    for t, b in enumerate(binned):  # each set as the quarters of its blocks (see block_taps)
        set_edges[t, : 2 * b + 1] = block_edges(2 * b)
        set_offsets[t + 1] = set_offsets[t] + 6 * 4 * b * b * kernels.RAW_FIELDS
    set_out = np.zeros(max(int(set_offsets[-1]), 1))
    irr_out = np.zeros(max(6 * irradiance_size * irradiance_size * kernels.IRRADIANCE_FIELDS, 1))
    powers = sh_powers(sh_order)
    sh_out = np.zeros((6, max(len(powers), 1), 3))
    totals = np.zeros((6, 4))
    bright_k, scale, bright_starts = _bright_lists(texels, bright)
    run_rows(
        kernels.bin_faces_rows,
        6,
        texels.pixels,
        tuple(texels.kernel_geometry()),
        (order, starts),
        (bright_k, scale, bright_starts),
        (cubemap.LUMINANCE_WEIGHTS, luminance_floor(texels)),
        (set_edges, set_nb, set_offsets, set_out),
        (int(irradiance_size), irr_out),
        (powers, sh_out),
        totals,
    )
    sets = {
        b: set_out[set_offsets[t] : set_offsets[t + 1]].reshape(6, 2 * b, 2 * b, kernels.RAW_FIELDS)
        for t, b in enumerate(binned)
    }
    margins = {b: 0.0 for b in binned}  # binned by their centres, the texels lie in their quarters
    cut = [b for b in block_sets if b not in sets]
    if cut:
        units = sets[finest]
        g = units.shape[1]
        targets = [(((np.arange(g) + 0.5) * (2 * b) / g).astype(np.int64), 2 * b) for b in cut]
        for b, part in zip(cut, cut_sets(units, targets)):
            sets[b] = part
            # a unit belongs to the quarter holding its centre: its texels lie within half a unit
            # of it (at most tan(pi / (4 g)) in face coordinates, the widest unit being central)
            margins[b] = math.tan(0.25 * math.pi / g) * (1.0 + 1e-9)
    irradiance = irr_out.reshape(6, irradiance_size, irradiance_size, 3, 3) if irradiance_size > 0 else None
    sh_moments = sh_out.sum(axis=0) if len(powers) else None  # summed over the faces in face order
    total = totals.sum(axis=0)
    return TexelSums(
        sets=sets,
        margins=margins,
        irradiance=irradiance,
        sh_moments=sh_moments,
        sh_order=int(sh_order) if len(powers) else -1,
        energy=total[:3],
        solid_angle=float(total[3]),
        bright=bright,
    )


def sh_powers(order: int) -> np.ndarray:
    """(P, 3) int64 exponents (a, b, c) of the monomials x^a y^b z^c, a + b + c <= order (none for
    order < 0), in a fixed order: the moments bin_texels sums for the SH projection."""
    if order < 0:
        return np.zeros((0, 3), dtype=np.int64)
    return np.array(
        [(a, b, t - a - b) for t in range(order + 1) for a in range(t, -1, -1) for b in range(t - a, -1, -1)],
        dtype=np.int64,
    )


CUT = """Every block set but the finest is cut from the finest set's quarters ("units"): a unit
belongs to the quarter of the coarser set holding its centre (in angle along either face axis:
the grids are equal-angle, so that is (i + 1/2) n / g for unit i of g), so a quarter's edges move by up to
half a unit and its texels lie within half a unit of it (the set's margin). Consecutive levels'
sets differ by a factor of 1.4 to 1.6 in blocks per side, so a quarter holds 1.4 units or more;
measured on studio_small_03 and kiara_1_dawn at 64, 256 and 512 faces against binning every set
from the texels: the worst level's maximum error stayed within 0.1 percentage point (0.41% ->
0.41%, 0.30% -> 0.34%), the splitting of uneven blocks (SPLIT_OFFSET) taking in the ragged ones."""


def cut_sets(units: np.ndarray, targets) -> list[np.ndarray]:
    """Raw sums of coarser grids cut from ``units`` (6, g, g, RAW_FIELDS) (see CUT): targets is a
    list of (first (g,) int64, n), unit (j, i) going to cell (first[j], first[i]) of an n x n grid
    per face; returns [(6, n, n, RAW_FIELDS) float64]."""
    from .kernels import texels as kernels
    from .kernels._threads import run_rows

    g = units.shape[1]
    firsts = np.stack([first for first, _ in targets])
    sizes = np.array([n for _, n in targets], dtype=np.int64)
    offsets = np.zeros(len(targets) + 1, dtype=np.int64)
    offsets[1:] = np.cumsum(6 * sizes * sizes * kernels.RAW_FIELDS)
    out = np.zeros(int(offsets[-1]))
    run_rows(
        kernels.cut_rows,
        6,
        np.ascontiguousarray(units).reshape(6, g, g * kernels.RAW_FIELDS),
        firsts,
        sizes,
        offsets,
        out,
    )
    return [out[offsets[t] : offsets[t + 1]].reshape(6, n, n, kernels.RAW_FIELDS) for t, (_, n) in enumerate(targets)]


def point_taps(texels: InputTexels, cells: int, bright: BrightTexels | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Every texel as an exact point tap (the clamped rest of ``bright``, the full radiance
    without), grouped by the cells x cells equal-angle cells per face holding their centres:
    (taps (K', TAP_FIELDS) float32, starts (6 cells^2 + 1,) int64; cell c's taps at starts[c] ..
    starts[c + 1], in input order)."""
    from .kernels import texels as kernels
    from .kernels._threads import run_rows

    _, order, starts = texels.located
    geometry = texels.kernel_geometry()
    edges = block_edges(cells)
    cell_of = np.empty(order.shape[0], dtype=np.int64)
    run_rows(kernels.point_cells_rows, 6, *geometry, order, starts, edges, cell_of)
    counts = np.bincount(cell_of, minlength=6 * cells * cells)
    cell_starts = np.zeros(6 * cells * cells + 1, dtype=np.int64)
    np.cumsum(counts, out=cell_starts[1:])
    rank = np.empty(order.shape[0], dtype=np.int64)
    kernels.stable_ranks(cell_of, cell_starts, rank)
    taps = np.empty((order.shape[0], kernels.TAP_FIELDS), dtype=np.float32)
    kernels.point_taps_fill(texels.pixels, *geometry, order, starts, *_bright_lists(texels, bright), rank, taps)
    return taps, cell_starts


SPLIT_OFFSET = 0.05
"""A block is replaced by its four quarters where its luminance-weighted mean direction lies more
than this fraction of its width (pi / (2 B)) from its solid-angle-weighted mean: a block holding
an edge (half bright, half dark) has them a quarter of its width apart, a smooth gradient of
relative slope g across it only g / 12. The second-order moment expansion misses such a block's
skewed spread. Measured on studio_small_03 (softboxes), every texel of the 32-face level of a
64-face Blinn chain: no splitting 1.6%, 0.1 0.82%, 0.07 0.38%, 0.05 0.23% maximum error (at
+10%, +20% of that level's taps); kiara_1_dawn's worst level went from 0.55% to 0.11% at 0.1."""


def block_taps(fine: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tap records of B x B blocks per face from the raw sums of their quarters, fine (6, 2 B,
    2 B, RAW_FIELDS) (bin_texels' sets): each block's own record, or its quarters' where
    SPLIT_OFFSET says it is not smooth enough. Returns (taps (T, TAP_FIELDS) float32, starts
    (6 B^2 + 1,) int64; block c's records at starts[c] .. starts[c + 1])."""
    from .kernels import texels as kernels
    from .kernels._threads import run_rows

    b = fine.shape[1] // 2
    limit = (SPLIT_OFFSET * 0.5 * math.pi / b) ** 2
    counts = np.empty(6 * b * b, dtype=np.int64)
    run_rows(kernels.block_counts_rows, 6 * b, fine, limit, counts, min_rows=16)
    starts = np.zeros(6 * b * b + 1, dtype=np.int64)
    np.cumsum(counts, out=starts[1:])
    taps = np.empty((int(starts[-1]), kernels.TAP_FIELDS), dtype=np.float32)
    run_rows(kernels.block_taps_rows, 6 * b, fine, limit, starts, taps, min_rows=16)
    return taps, starts
