"""The prefiltered specular chain (cubebake.prefilter) against the float64 reference (tests/reference.py)."""

from __future__ import annotations

import numpy as np
import pytest

from cubebake import cubemap, lobes
from cubebake.prefilter import block_edges, block_plan, plan_chain, prefilter_chain, pyramid_sizes
from cubebake.settings import full_chain_length, level_sizes
from tests.conftest import shared_envmap
from tests.reference import interpolate_reference, prefilter_reference, reference_texels
from tests.tolerances import (
    PREFILTER_CONSTANT,
    PREFILTER_ENERGY,
    PREFILTER_EXACT,
    PREFILTER_FAST_CONSTANT,
    PREFILTER_FAST_MAX,
    PREFILTER_FAST_RMS,
    PREFILTER_INTERPOLATE,
    PREFILTER_PROFILE,
)

SUN_NEAR_CORNER = np.array([1.0, 0.93, 0.97])  # a few degrees from the +X +Y +Z corner
SUN_ON_EDGE = np.array([1.0, 0.3, 1.0])  # on the edge between +X and +Z


def sun_sky(n: int, sun_direction, sun_radius: float = 0.03, sun_peak: float = 1e4) -> np.ndarray:
    """An analytic sky (coloured gradient with some ripple) and a Gaussian sun, (6, n, n, 3) float32."""
    d = cubemap.texel_directions(n)
    sun = np.asarray(sun_direction, dtype=np.float64)
    sun = sun / np.linalg.norm(sun)
    sky = 0.5 + 0.4 * d[..., 1:2] * np.array([0.6, 0.8, 1.0]) + 0.1 * np.sin(5.0 * d[..., 0:1])
    angle = np.arccos(np.clip(d @ sun, -1.0, 1.0))
    disc = sun_peak * np.exp(-((angle / sun_radius) ** 2))[..., None] * np.array([1.0, 0.9, 0.7])
    return (sky + disc).astype(np.float32)


def sample_texels(size: int, count: int, near, rng) -> np.ndarray:
    """(K, 3) rows (face, j, i): ``count`` random texels plus the ``count`` nearest to ``near``."""
    dirs = cubemap.texel_directions(size).reshape(-1, 3)
    total = len(dirs)
    pick = rng.choice(total, min(total, count), replace=False)
    if near is not None:
        near = np.asarray(near, float) / np.linalg.norm(near)
        pick = np.concatenate([pick, np.argsort(-(dirs @ near))[:count]])
    pick = np.unique(pick)
    return np.stack(np.unravel_index(pick, (6, size, size)), axis=-1)


def relative_errors(level: np.ndarray, faces, exponent, texels) -> np.ndarray:
    want = reference_texels(faces, exponent, level.shape[1], texels)
    got = level[texels[:, 0], texels[:, 1], texels[:, 2]].astype(np.float64)
    return np.abs(got - want) / np.abs(want)


def full_chain(n, lobe, alpha_max=2048.0):
    m = full_chain_length(n)
    return lobes.level_exponents(m, lobe, alpha_max=alpha_max), level_sizes(n, m)


# -- exact mode ----------------------------------------------------------------------------------


# Even sizes: with an odd N some source texel centres lie exactly on the horizon R . d = 0 of a
# face-centre output texel, where the Blinn lobe of the last level (e = 0.25 < 1) has an infinite
# slope and float32 directions cannot tell 4e-17 from 6e-8 (an error of up to 8e-4 next to a sun).
@pytest.mark.parametrize("n", [8, 12, 16])
@pytest.mark.parametrize("lobe", ["phong", "blinn"])
def test_exact_matches_the_reference_everywhere(n, lobe):
    faces = sun_sky(n, SUN_NEAR_CORNER, sun_radius=0.1)
    exponents, sizes = full_chain(n, lobe)
    chain = prefilter_chain(faces, exponents, sizes, exact=True)
    for level, e, size in zip(chain, exponents, sizes):
        assert level.shape == (6, size, size, 3) and level.dtype == np.float32
        want = prefilter_reference(faces, e, cubemap.texel_directions(size).reshape(-1, 3))
        rel = np.abs(level.reshape(-1, 3) - want) / np.abs(want)
        assert rel.max() < PREFILTER_EXACT, (size, e, rel.max())


def test_exact_matches_the_reference_at_32(rng):
    faces = sun_sky(32, SUN_ON_EDGE)
    exponents, sizes = full_chain(32, "phong")
    chain = prefilter_chain(faces, exponents, sizes, exact=True)
    for level, e in zip(chain, exponents):
        texels = sample_texels(level.shape[1], 150, SUN_ON_EDGE, rng)
        assert relative_errors(level, faces, e, texels).max() < PREFILTER_EXACT


# -- fast default --------------------------------------------------------------------------------


@pytest.mark.parametrize("lobe", ["phong", "blinn"])
@pytest.mark.parametrize("sun", [SUN_NEAR_CORNER, SUN_ON_EDGE], ids=["corner", "edge"])
def test_fast_chain_accuracy_at_64(lobe, sun, rng):
    faces = sun_sky(64, sun)
    exponents, sizes = full_chain(64, lobe)
    chain = prefilter_chain(faces, exponents, sizes)
    for level, e in zip(chain, exponents):
        rel = relative_errors(level, faces, e, sample_texels(level.shape[1], 200, sun, rng))
        assert np.sqrt(np.mean(rel ** 2)) < PREFILTER_FAST_RMS, (level.shape[1], e)
        assert rel.max() < PREFILTER_FAST_MAX, (level.shape[1], e)


@pytest.mark.parametrize("lobe", ["phong", "blinn"])
def test_fast_chain_accuracy_at_128(lobe, rng):
    faces = sun_sky(128, SUN_NEAR_CORNER, sun_radius=0.02)
    exponents, sizes = full_chain(128, lobe)
    chain = prefilter_chain(faces, exponents, sizes)
    for level, e in zip(chain, exponents):
        rel = relative_errors(level, faces, e, sample_texels(level.shape[1], 60, SUN_NEAR_CORNER, rng))
        assert np.sqrt(np.mean(rel ** 2)) < PREFILTER_FAST_RMS, (level.shape[1], e)
        assert rel.max() < PREFILTER_FAST_MAX, (level.shape[1], e)


def test_blocks_follow_the_rule():
    assert pyramid_sizes(100) == [100, 50, 25, 13, 7, 4, 2, 1]
    # e = 2048: pi / 2 * sqrt(2048) / 0.8 = 88.9 -> 89 blocks per side, cut from the 256-face source
    assert block_plan(256, 2048.0) == (89, 0)
    assert block_plan(256, 2048.0, exact=True) == (0, 0)
    assert block_plan(64, 2048.0) == (0, 0)  # blocks would be narrower than 1.5 texels: the source
    assert block_plan(512, 1.0) == (24, 2)  # MIN_BLOCKS; units of 4 texels (0.0156) are <= 1/4 block (0.0655)
    assert block_plan(512, 1.0, min_blocks=16) == (16, 2)  # units of 4 texels (0.0156) <= 1/4 block (0.0246)
    plans = plan_chain(256, [2048.0, 45.25, 11.31, 1.0], [256, 16, 8, 1])
    assert [(p.wide, p.blocks) for p in plans] == [(False, 89), (False, 24), (True, 16), (True, 16)]
    edges = block_edges(89)
    angles = np.diff(np.arctan(edges))
    assert edges[0] == -1.0 and edges[-1] == 1.0
    np.testing.assert_allclose(angles, 0.5 * np.pi / 89, rtol=1e-12)


# -- invariants -----------------------------------------------------------------------------------


@pytest.mark.parametrize("lobe", ["phong", "blinn"])
@pytest.mark.parametrize("n, exact", [(64, True), (128, False), (100, False)])
def test_constant_map_stays_constant(lobe, n, exact):
    # The texel-centre sum (the reference's definition) of a lobe is 1 only to O(e h^2) (h the
    # texel angle; 7.6e-4 for e = 128 at 64 faces): exact=True is held to 1e-4 where e h^2 < 0.01
    # (alpha_max 4 at 64 faces), the fast default to its accuracy target at alpha_max 512.
    faces = np.full((6, n, n, 3), 0.75, dtype=np.float32)
    faces[..., 2] = 2.5
    exponents, sizes = full_chain(n, lobe, alpha_max=4.0 if exact else 512.0)
    for level, e in zip(prefilter_chain(faces, exponents, sizes, exact=exact), exponents):
        # e < 1 (Blinn's last levels) has a cusp at the horizon: the texel-centre rule is O(h) there
        tolerance = PREFILTER_CONSTANT if exact and e >= 1.0 else PREFILTER_FAST_CONSTANT
        np.testing.assert_allclose(level[..., 0], 0.75, rtol=tolerance)
        np.testing.assert_allclose(level[..., 2], 2.5, rtol=tolerance)


@pytest.mark.parametrize("lobe", ["phong", "blinn"])
def test_every_level_keeps_the_energy(lobe):
    # every level at the source size and alpha_max 256, so that the output grid resolves each lobe
    # (on coarser grids the texel-centre sum of a narrow lobe is not 1, for the reference too)
    n = 64
    faces = sun_sky(n, SUN_NEAR_CORNER)
    exponents = lobes.level_exponents(5, lobe, alpha_max=256.0)
    want = cubemap.solid_angle_weighted_mean(faces)
    for level in prefilter_chain(faces, exponents, [n] * 5):
        got = cubemap.solid_angle_weighted_mean(level)
        np.testing.assert_allclose(got, want, rtol=PREFILTER_ENERGY)


def edge_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Every pair of texels that meet across a cube edge: two (K, 3) arrays of (face, j, i)."""
    c = cubemap.texel_centers(n)
    here, there = [], []
    beyond = 1.0 + 1.0 / n  # half a texel past the edge, on the face's own plane
    for f in range(6):
        for s, t in [(np.full(n, beyond), c), (np.full(n, -beyond), c), (c, np.full(n, beyond)), (c, np.full(n, -beyond))]:
            axes = cubemap.FACE_AXES[f]
            d = axes[0] + s[:, None] * axes[1] + t[:, None] * axes[2]
            g, s2, t2 = cubemap.direction_to_face_uv(d)
            i2 = cubemap.face_coordinate_to_index(s2, n)
            j2 = cubemap.face_coordinate_to_index(t2, n)
            i = cubemap.face_coordinate_to_index(np.clip(s, -1, 1), n)
            j = cubemap.face_coordinate_to_index(np.clip(t, -1, 1), n)
            here.append(np.stack([np.full(n, f), j, i], -1))
            there.append(np.stack([g, j2, i2], -1))
    return np.concatenate(here), np.concatenate(there)


@pytest.mark.parametrize("lobe", ["phong", "blinn"])
def test_no_seams_across_cube_edges(lobe):
    faces = sun_sky(48, SUN_ON_EDGE)
    exponents, sizes = full_chain(48, lobe)
    chain = prefilter_chain(faces, exponents, sizes)
    for level, e in zip(chain, exponents):
        n = level.shape[1]
        a, b = edge_pairs(n)
        assert np.all(a[:, 0] != b[:, 0])
        got = level[a[:, 0], a[:, 1], a[:, 2]].astype(np.float64) - level[b[:, 0], b[:, 1], b[:, 2]]
        ref_a = reference_texels(faces, e, n, a)
        want = ref_a - reference_texels(faces, e, n, b)
        assert np.max(np.abs(got - want) / np.abs(ref_a)) < PREFILTER_FAST_MAX, (n, e)


@pytest.mark.parametrize("exact", [False, True])
def test_a_single_bright_texel_spreads_into_the_lobe(exact):
    n, e = 64, 300.0
    faces = np.zeros((6, n, n, 3), dtype=np.float32)
    faces[4, 37, 22] = 1000.0
    source = cubemap.texel_directions(n)[4, 37, 22]
    energy = 1000.0 * cubemap.texel_solid_angles(n)[37, 22]
    (level,) = prefilter_chain(faces, [e], [n], exact=exact)
    dirs = cubemap.texel_directions(n)
    want = lobes.lobe_weight(dirs @ source, e) * energy  # (e + 1) / (2 pi) cos^e, times the energy
    lit = want > 1e-3 * want.max()
    assert lit.sum() > 50
    np.testing.assert_allclose(level[..., 1][lit], want[lit], rtol=PREFILTER_PROFILE)
    assert np.all(level[..., 1][~lit] <= 1.01e-3 * want.max())


def test_bit_identical_at_any_thread_count():
    faces = sun_sky(64, SUN_NEAR_CORNER)
    exponents, sizes = full_chain(64, "phong")
    one = prefilter_chain(faces, exponents, sizes, threads=1)
    two = prefilter_chain(faces, exponents, sizes, threads=2)
    for a, b in zip(one, two):
        assert a.tobytes() == b.tobytes()


def test_keep_base_and_free_sizes():
    faces = sun_sky(24, SUN_ON_EDGE, sun_radius=0.1)
    chain = prefilter_chain(faces, [2048.0, 40.0, 3.0], [24, 20, 7], keep_base=True)
    assert chain[0].tobytes() == faces.tobytes()
    assert [lvl.shape for lvl in chain] == [(6, 24, 24, 3), (6, 20, 20, 3), (6, 7, 7, 3)]
    for level, e in zip(chain[1:], [40.0, 3.0]):
        want = prefilter_reference(faces, e, cubemap.texel_directions(level.shape[1]).reshape(-1, 3))
        rel = np.abs(level.reshape(-1, 3) - want) / want
        assert rel.max() < PREFILTER_FAST_MAX


@pytest.mark.parametrize(
    "faces, exponents, sizes, kwargs",
    [
        (np.zeros((6, 8, 8, 4), np.float32), [10.0], [8], {}),
        (np.zeros((6, 8, 9, 3), np.float32), [10.0], [8], {}),
        (np.zeros((6, 8, 8, 3), np.float64), [10.0], [8], {}),
        (np.full((6, 8, 8, 3), np.nan, np.float32), [10.0], [8], {}),
        (np.zeros((6, 8, 8, 3), np.float32), [10.0, 2.0], [8], {}),
        (np.zeros((6, 8, 8, 3), np.float32), [0.0], [8], {}),
        (np.zeros((6, 8, 8, 3), np.float32), [10.0], [0], {}),
        (np.zeros((6, 8, 8, 3), np.float32), [10.0], [4], {"keep_base": True}),
        (np.zeros((6, 8, 8, 3), np.float32), [10.0], [8], {"threads": 0}),
    ],
)
def test_bad_arguments_raise(faces, exponents, sizes, kwargs):
    with pytest.raises(ValueError):
        prefilter_chain(faces, exponents, sizes, **kwargs)


# -- photographed maps ---------------------------------------------------------------------------


@pytest.mark.parametrize("name, lobe", [("polyhaven_rooitou_park_1k.hdr", "phong"),
                                        ("polyhaven_kiara_1_dawn_1k.hdr", "blinn")])
def test_fast_chain_accuracy_on_photographed_maps(name, lobe, rng):
    from cubebake import layouts, resample

    faces = resample.to_cube(layouts.load_envmap(shared_envmap(name)), 64)
    dirs = cubemap.texel_directions(64).reshape(-1, 3)
    brightest = dirs[np.argmax(faces.reshape(-1, 3) @ cubemap.LUMINANCE_WEIGHTS)]
    exponents, sizes = full_chain(64, lobe)
    chain = prefilter_chain(faces, exponents, sizes)
    for level, e in zip(chain, exponents):
        rel = relative_errors(level, faces, e, sample_texels(level.shape[1], 150, brightest, rng))
        assert np.sqrt(np.mean(rel ** 2)) < PREFILTER_FAST_RMS, (level.shape[1], e)
        assert rel.max() < PREFILTER_FAST_MAX, (level.shape[1], e)


@pytest.mark.parametrize("size, lobe, level", [(256, "phong", 0), (256, "phong", 2), (128, "blinn", 0)])
def test_fast_level_accuracy_on_a_photographed_map(size, lobe, level, rng):
    """Single levels of rooitou_park chains where the plan changes: level 0 at 256 faces
    (evaluated at every other texel and interpolated), level 2 at 256 (64 faces from blocks of
    35 per side; power-of-two blocks of 1.2 sigma once broke the maximum there, 1.3%) and a
    128-face Blinn level 0 (blocks of 2.8 texels; fractional texel shares and interpolation once
    reached 0.77% there)."""
    from cubebake import layouts, resample

    faces = resample.to_cube(layouts.load_envmap(shared_envmap("polyhaven_rooitou_park_1k.hdr")), size)
    dirs = cubemap.texel_directions(size).reshape(-1, 3)
    brightest = dirs[np.argmax(faces.reshape(-1, 3) @ cubemap.LUMINANCE_WEIGHTS)]
    exponents, sizes = full_chain(size, lobe)
    (out,) = prefilter_chain(faces, exponents[level:level + 1], sizes[level:level + 1])
    rel = relative_errors(out, faces, exponents[level], sample_texels(out.shape[1], 150, brightest, rng))
    assert np.sqrt(np.mean(rel ** 2)) < PREFILTER_FAST_RMS
    assert rel.max() < PREFILTER_FAST_MAX


def test_bright_split_conserves_the_energy_and_clamps_the_rest():
    from cubebake import prefilter
    from cubebake.kernels import prefilter as kernels

    n = 32
    faces = sun_sky(n, SUN_NEAR_CORNER)
    rest, bright, cutoff = prefilter._split_bright(faces)
    omega = np.broadcast_to(cubemap.texel_solid_angles(n), (6, n, n))[..., None]
    total = (faces.astype(np.float64) * omega).sum(axis=(0, 1, 2))
    split = (rest.astype(np.float64) * omega).sum(axis=(0, 1, 2)) + bright.energy.sum(axis=0)
    np.testing.assert_allclose(split, total, rtol=1e-6)
    luma = faces.astype(np.float64) @ cubemap.LUMINANCE_WEIGHTS
    threshold = prefilter.BRIGHT_RATIO * np.median(luma)
    assert 0 < len(bright.energy) <= prefilter.BRIGHT_MAX_FRACTION * luma.size
    assert (rest.astype(np.float64) @ cubemap.LUMINANCE_WEIGHTS).max() <= threshold * (1 + 1e-5)
    assert prefilter.CUTOFF <= cutoff <= prefilter.RESIDUAL_MAX_CUTOFF
    for block in (1, 2, 4):
        records, cells, starts = prefilter._bright_taps(bright, block, kernels)
        # merged blocks keep the energy; every record's direction lies within its cell's cone
        np.testing.assert_allclose(records[:, :3].astype(np.float64).sum(axis=0), bright.energy.sum(axis=0),
                                   rtol=1e-6)
        assert starts[0] == 0 and starts[-1] == len(records) and np.all(np.diff(starts) > 0)
        assert len(cells) == len(starts) - 1
        for c in range(len(cells)):
            members = records[starts[c]:starts[c + 1], 3:6].astype(np.float64)
            members /= np.linalg.norm(members, axis=1, keepdims=True)
            assert np.arccos(np.clip(members @ cells[c, :3], -1, 1)).max() <= cells[c, 3] + 1e-6
    assert len(prefilter._bright_taps(bright, 1, kernels)[0]) == len(bright.energy)
    assert prefilter.bright_block_size(512, 2048.0) == 2 and prefilter.bright_block_size(128, 2048.0) == 1
    # a constant map has nothing bright: the single cutoff
    _, none, cutoff = prefilter._split_bright(np.ones((6, n, n, 3), np.float32))
    assert none is None and cutoff == prefilter.CUTOFF


@pytest.mark.parametrize("n, blocks", [(64, 17), (100, 24)])
def test_block_sums_hold_every_texel_once(n, blocks):
    """split_source (and split_raw on top of it) against a dense float64 sum: every texel goes
    to the block holding its centre, energies and moments add up exactly, for every block set
    of one pass."""
    from cubebake.kernels import prefilter as kernels

    faces = np.random.default_rng(1).random((6, n, n, 3)).astype(np.float32)
    edges = block_edges(blocks)
    centres = -1.0 + (np.arange(n) + 0.5) * 2.0 / n
    first = np.clip(np.searchsorted(edges, centres, side="right") - 1, 0, blocks - 1).astype(np.int64)
    pairs = np.arange(n, dtype=np.int64) // 2
    omega = cubemap.texel_solid_angles(n)
    raws = kernels.split_source(faces, cubemap.FACE_AXES, omega, cubemap.LUMINANCE_WEIGHTS, 1e-9,
                                [(first, blocks), (pairs, (n + 1) // 2)])
    energy = faces.astype(np.float64) * omega[None, :, :, None]
    dirs = cubemap.texel_directions(n)
    luma = np.maximum(energy @ cubemap.LUMINANCE_WEIGHTS, 0.0) + 1e-9 * omega
    for raw, assign, count in zip(raws, (first, pairs), (blocks, (n + 1) // 2)):
        weights = np.zeros((n, count))
        weights[np.arange(n), assign] = 1.0
        want = np.einsum("jb,ia,fjic->fbac", weights, weights, energy)
        np.testing.assert_allclose(raw[..., 1:4], want, rtol=1e-12, atol=1e-15)
        moment = np.einsum("jb,ia,fjic,fjix->fbacx", weights, weights, energy, dirs)
        np.testing.assert_allclose(raw[..., 13:22].reshape(moment.shape), moment, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(raw[..., 0], np.einsum("jb,ia,fji->fba", weights, weights, luma), rtol=1e-12)
        second = np.einsum("jb,ia,fji,fjix,fjiy->fbaxy", weights, weights, luma, dirs, dirs)
        np.testing.assert_allclose(raw[..., 7:10], np.diagonal(second, axis1=3, axis2=4), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(raw[..., 10], second[..., 0, 1], rtol=1e-12, atol=1e-15)
    raw = raws[0]
    # merging 2 x 2 of those blocks (as the pyramid does) keeps the sums
    merged = kernels.split_raw(raw, np.arange(blocks, dtype=np.int64) // 2, (blocks + 1) // 2)
    np.testing.assert_allclose(merged.sum(axis=(1, 2)), raw.sum(axis=(1, 2)), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("size, factor", [(40, 2), (37, 2), (30, 4)])
def test_interpolation_matches_the_reference(size, factor):
    """interpolate_level (used for levels evaluated at every other texel) against the float64
    numpy reference, the same bytes at 1 and 2 threads."""
    import numba

    from cubebake import prefilter
    from cubebake.kernels import prefilter as kernels

    apron = prefilter.INTERPOLATE_POINTS // 2
    m = -(-size // factor) + 2 * apron
    coarse = (np.random.default_rng(3).random((6, m, m, 3)) * 2.0 - 0.5).astype(np.float32)
    weights = prefilter._lagrange_weights(2 * apron, factor)
    want = interpolate_reference(coarse, size, factor, apron, weights)
    previous = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = kernels.interpolate_level(coarse, size, factor, apron, weights)
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        two = kernels.interpolate_level(coarse, size, factor, apron, weights)
    finally:
        numba.set_num_threads(previous)
    assert one.shape == (6, size, size, 3) and one.dtype == np.float32
    assert np.abs(one - want).max() <= PREFILTER_INTERPOLATE * np.abs(want).max()
    assert np.array_equal(one, two)
    # texels on the coarse grid are the coarse samples themselves
    assert np.array_equal(one[:, ::factor, ::factor], coarse[:, apron:m - apron, apron:m - apron])
    # added in place to another level (the bright taps): the same as adding the two
    other = np.random.default_rng(4).random(one.shape).astype(np.float32)
    added = kernels.interpolate_level(coarse, size, factor, apron, weights, add_to=other.copy())
    assert np.array_equal(added, other + one)


@pytest.mark.parametrize("kind", ["sun", "signed", "ties", "sparse"])
def test_bright_split_picks_the_sorted_thresholds(kind):
    """_split_bright's threshold (BRIGHT_RATIO x the median, raised to the (cap + 1)-th largest
    luminance when more than cap texels exceed it) and texels, against a full sort."""
    from cubebake import prefilter

    n = 24
    rng = np.random.default_rng(7)
    faces = {
        "sun": lambda: sun_sky(n, SUN_ON_EDGE),
        "signed": lambda: rng.standard_normal((6, n, n, 3)) * 3.0,
        "ties": lambda: rng.integers(1, 5, (6, n, n, 1)) * np.where(rng.random((6, n, n, 1)) < 0.02, 1e3, 1.0)
        * np.ones(3),  # more than cap bright texels, of four values: the threshold rises to a tie
        "sparse": lambda: np.where(rng.random((6, n, n, 1)) < 0.003, 500.0, 0.0) * np.ones(3),
    }[kind]().astype(np.float32)
    luma = cubemap.luminance(faces).reshape(-1).astype(np.float64)  # float32 luminances, as the split's
    ordered = np.sort(luma)
    size = len(luma)
    cap = int(prefilter.BRIGHT_MAX_FRACTION * size)
    threshold = prefilter.BRIGHT_RATIO * max(0.5 * (ordered[size // 2 - 1] + ordered[size // 2]), 0.0)
    if np.count_nonzero(luma > threshold) > cap:
        threshold = max(ordered[size - cap - 1], 0.0)
    index = np.flatnonzero(luma > threshold)
    rest, bright, _ = prefilter._split_bright(faces)
    assert 0 < len(index) <= cap and bright is not None
    want = faces.reshape(-1, 3).copy()
    want[index] *= (threshold / luma[index]).astype(np.float32)[:, None]
    assert np.array_equal(rest.reshape(-1, 3), want)
    assert np.array_equal(np.ravel_multi_index((bright.face, bright.row, bright.column), (6, n, n)), index)


@pytest.mark.parametrize("n, reach, most", [(40, 0.05, 0.1), (17, 0.3, 0.5), (64, 1.2, 1.0)])
def test_row_cells_keep_every_cell_near_a_tile(n, reach, most):
    """The bright-only pass tests a tile only against the cells _row_cells keeps for its tile
    row: every cell within reach of a tile centre (the per-tile test) must be among them."""
    from cubebake.kernels import prefilter as kernels

    rng = np.random.default_rng(11)
    axes = rng.standard_normal((300, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    radius = rng.random(300) * 0.05
    radius[:3] = np.pi - reach  # cells that reach everything
    cells = np.column_stack([axes, radius, np.cos(radius), np.sin(radius)])
    origin, spacing = 1.0 / n - 1.0, 2.0 / n
    tiles = -(-n // kernels.TILE_X)
    centre = lambda k: 0.5 * (k * kernels.TILE_X + np.minimum(k * kernels.TILE_X + kernels.TILE_X - 1, n - 1))
    near = np.empty(len(cells), dtype=np.int64)
    kept_total = 0
    for f in range(6):
        c, u, v = cubemap.FACE_AXES[f]
        for tj in range(tiles):
            count = kernels._row_cells(cells, cubemap.FACE_AXES, f, tj, n, origin, spacing, reach, near)
            kept = set(near[:count].tolist())
            kept_total += count
            s = origin + centre(np.arange(tiles)) * spacing
            d = c + s[:, None] * u + (origin + centre(tj) * spacing) * v
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            hit = (d @ axes.T >= np.cos(reach) * cells[:, 4] - np.sin(reach) * cells[:, 5]) | (reach + radius >= np.pi)
            assert set(np.flatnonzero(hit.any(axis=0)).tolist()) <= kept
    assert kept_total <= most * 6 * tiles * len(cells)  # narrow reaches leave most cells out of most rows


def test_tap_sets_cut_together_or_alone_agree():
    """Block sets cut from a pyramid level in one pass (the chain's plan) or one at a time, in
    any order, and split_raw_many against split_raw: the same bytes."""
    from cubebake import prefilter
    from cubebake.kernels import prefilter as kernels

    faces = sun_sky(40, SUN_NEAR_CORNER)
    wanted = [(12, 0), (10, 1), (7, 2), (5, 2), (3, 3)]
    together = prefilter._TapSets(faces, kernels, wanted)
    alone = prefilter._TapSets(faces, kernels)
    for key in wanted + [(6, 1)]:  # (6, 1) is not planned: level 1 is cut again
        a = together.get(*key)
        b = alone.get(*key)
        assert np.array_equal(a[0][:, :22], b[0][:, :22]) and np.array_equal(a[1], b[1]) and a[2] == b[2]
    assert not together.cut and 1 not in together.raw  # level 1 was let go after its planned cuts
    raw = together._pyramid(1)
    targets = [(together._first(7, 1), 7), (np.arange(raw.shape[1], dtype=np.int64) // 2, (raw.shape[1] + 1) // 2)]
    for part, (first, nb) in zip(kernels.split_raw_many(raw, targets), targets):
        assert np.array_equal(part, kernels.split_raw(raw, first, nb))


_COLD_CHILD = r"""
import sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from cubebake import prefilter
from cubebake.kernels import prefilter as kernels

rng = np.random.default_rng(5)
coarse = rng.random((6, 15, 15, 3)).astype(np.float32)
level = kernels.interpolate_level(coarse, 18, 2, 3, prefilter._lagrange_weights(6, 2))
raw = rng.random((6, 12, 12, kernels.RAW_FIELDS))
parts = kernels.split_raw_many(raw, [(np.arange(12) // 2, 6), (np.arange(12) // 5, 3)])
sys.stdout.write((level.tobytes() + b"".join(p.tobytes() for p in parts)).hex())
"""


def test_interpolation_and_cuts_cold_and_cached_give_the_same_bytes(tmp_path):
    """interpolate_level and split_raw_many compiled into an empty numba cache (first process)
    and loaded from it (second): the same bytes (see tests/test_kernel_threads.py)."""
    from tests.conftest import cold_and_cached_output

    cold, cached = cold_and_cached_output(_COLD_CHILD, tmp_path)
    assert cold == cached and len(cold) > 0
