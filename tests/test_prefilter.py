"""The prefiltered specular chain (cubebake.prefilter) against the sum over the input's own texels
(tests/reference.py), on photographed and synthetic maps, and its invariants."""

from __future__ import annotations

import functools
import os

import numpy as np
import pytest

from cubebake import cubemap, lobes
from cubebake.layouts import EnvMap
from cubebake.prefilter import block_plan, plan_chain, prefilter_chain
from cubebake.settings import full_chain_length, level_sizes
from cubebake.texels import block_edges, input_texels
from tests import reference
from tests.conftest import shared_envmap
from tests.reference import interpolate_reference, prefilter_reference
from tests.tolerances import (
    PREFILTER_CONSTANT,
    PREFILTER_ENERGY,
    PREFILTER_EXACT,
    PREFILTER_FAST_MAX,
    PREFILTER_FAST_RMS,
    PREFILTER_FLOOR,
    PREFILTER_INTERPOLATE,
    PREFILTER_PROFILE,
)

PHOTOGRAPHED = (
    "polyhaven_rooitou_park_1k.hdr",
    "polyhaven_kiara_1_dawn_1k.hdr",
    "polyhaven_studio_small_03_1k.hdr",
    "polyhaven_st_fagans_interior_1k.hdr",
)
SIZES = (16, 32, 64, 128, 256, 512)
NEAR = 32  # the output texels nearest the brightest input texel, in every level's sample
RANDOM = 48  # random output texels per level (all of them for levels of fewer)


def full_chain(n, lobe, alpha_max=2048.0):
    m = full_chain_length(n)
    return lobes.level_exponents(m, lobe, alpha_max=alpha_max), level_sizes(n, m)


def sky(h: int, w: int) -> np.ndarray:
    """A smooth coloured sky with some ripple, (h, w, 3) float32 lat-long."""
    d = cubemap.latlong_directions(h, w)
    return (
        0.5
        + 0.4 * d[..., 1:2] * np.array([0.6, 0.8, 1.0])
        + 0.1 * np.sin(5.0 * d[..., 0:1])
        + 0.05 * np.cos(9.0 * d[..., 2:3])
    ).astype(np.float32)


def nearest_latlong_texel(h: int, w: int, direction) -> tuple[int, int]:
    u, v = cubemap.direction_to_latlong(np.asarray(direction, float))
    return min(int(v * h), h - 1), min(int(u * w), w - 1)


def one_texel_sun(h: int, w: int, direction, peak: float = 1e5) -> EnvMap:
    """The sky with one texel of 1e5 at the lat-long texel holding ``direction``."""
    pixels = sky(h, w)
    j, i = nearest_latlong_texel(h, w, direction)
    pixels[j, i] = peak * np.array([1.0, 0.9, 0.7], np.float32)
    return EnvMap("latlong", pixels, "latlong", "synthetic", w, h)


def disc_sun(h: int, w: int, direction, diameter_deg: float = 0.53, peak: float = 3e4) -> EnvMap:
    """The sky with a sun disc of the given diameter (texel centres inside it at ``peak``)."""
    pixels = sky(h, w)
    sun = np.asarray(direction, float) / np.linalg.norm(direction)
    inside = cubemap.latlong_directions(h, w) @ sun >= np.cos(np.radians(0.5 * diameter_deg))
    assert inside.sum() >= 1
    pixels[inside] = peak * np.array([1.0, 0.95, 0.85], np.float32)
    return EnvMap("latlong", pixels, "latlong", "synthetic", w, h)


NEAR_CORNER = np.array([1.0, 0.96, 0.98])  # a degree or two from the +X +Y +Z corner
ON_EDGE = np.array([1.0, 0.3, 1.0])  # on the edge between +X and +Z
FACE_CENTRE = np.array([0.0, 0.0, 1.0])  # the centre of +Z

SYNTHETIC = {
    "sun-near-corner": lambda: one_texel_sun(512, 1024, NEAR_CORNER),
    "sun-on-edge": lambda: one_texel_sun(512, 1024, ON_EDGE),
    "sun-at-face-centre": lambda: one_texel_sun(512, 1024, FACE_CENTRE),
    "disc-sun-2048": lambda: disc_sun(1024, 2048, [0.3, 0.6, -0.74]),
    "sun-256x128": lambda: one_texel_sun(128, 256, [-0.5, 0.4, 0.77]),
}


@functools.lru_cache(maxsize=2)
def texels_of(name: str):
    """(cubebake's input texels, the reference's texels) of a named map (photographed or synthetic)."""
    if name in SYNTHETIC:
        env = SYNTHETIC[name]()
    else:
        from cubebake.layouts import load_envmap

        env = load_envmap(shared_envmap(name))
    return input_texels(env), reference.input_texels(env)


def sample(size: int, near, rng) -> np.ndarray:
    """(K, 3) rows (face, j, i): RANDOM random output texels and the NEAR nearest ``near``."""
    dirs = reference.cube_directions(size).reshape(-1, 3)
    pick = rng.choice(len(dirs), min(len(dirs), RANDOM), replace=False)
    pick = np.unique(np.concatenate([pick, np.argsort(-(dirs @ near))[:NEAR]]))
    return np.stack(np.unravel_index(pick, (6, size, size)), axis=-1)


def level_errors(level, exponent, truth, texels) -> np.ndarray:
    """Relative luminance errors of a level at output texels against the reference, with the
    floor PREFILTER_FLOOR of the level's largest luminance."""
    want = cubemap.luminance(reference.reference_texels(truth, exponent, level.shape[1], texels))
    got = cubemap.luminance(level[texels[:, 0], texels[:, 1], texels[:, 2]].astype(np.float64))
    floor = PREFILTER_FLOOR * float(cubemap.luminance(level).max())
    return np.abs(got - want) / np.maximum(want, floor)


def check_chain(chain, exponents, truth, rng, rms_bound=PREFILTER_FAST_RMS, max_bound=PREFILTER_FAST_MAX):
    near = truth.brightest()
    for level, e in zip(chain, exponents):
        rel = level_errors(level, e, truth, sample(level.shape[1], near, rng))
        rms, worst = float(np.sqrt(np.mean(rel**2))), float(rel.max())
        assert rms <= rms_bound and worst <= max_bound, (
            f"level of {level.shape[1]} faces, e = {e:.2f}: RMS {100 * rms:.3f}%, max {100 * worst:.3f}%"
        )


# -- the accuracy target: every level, every size, both lobes ---------------------------------------


LOBE_NAMES = ("phong", "blinn")


def _matrix(names, slow_name=None):
    """(name, size, lobe) of the accuracy matrix: every map at every size, and each map and each
    size with both lobes, the lobe alternating along both axes (map i at size j with lobe (i + j) mod 2),
    half the cases of the full product (which took 4 of make test's 10 minutes): the two lobes
    differ only by the exponent they filter with, and both run at every size and on every map.
    With CUBEBAKE_FULL_MATRIX=1 every cell has both lobes (run it when the prefilter changes, and
    before a release). Sizes above 16 and ``slow_name`` (the 2048 x 1024 disc sun, whose
    reference is the costliest) are in the slow group."""
    full = os.environ.get("CUBEBAKE_FULL_MATRIX") == "1"
    for i, name in enumerate(names):
        for j, size in enumerate(SIZES):
            slow = size > 16 or name == slow_name
            for lobe in LOBE_NAMES if full else (LOBE_NAMES[(i + j) % 2],):
                marks = pytest.mark.slow if slow else ()
                yield pytest.param(name, size, lobe, marks=marks, id=f"{name}-{size}-{lobe}")


@pytest.mark.parametrize("name, size, lobe", list(_matrix(PHOTOGRAPHED)))
def test_fast_chain_within_the_target_on_photographed_maps(name, size, lobe, rng):
    texels, truth = texels_of(name)
    exponents, sizes = full_chain(size, lobe)
    check_chain(prefilter_chain(texels, exponents, sizes), exponents, truth, rng)


@pytest.mark.parametrize("name, size, lobe", list(_matrix(SYNTHETIC, slow_name="disc-sun-2048")))
def test_fast_chain_within_the_target_next_to_small_suns(name, size, lobe, rng):
    texels, truth = texels_of(name)
    exponents, sizes = full_chain(size, lobe)
    check_chain(prefilter_chain(texels, exponents, sizes), exponents, truth, rng)


def test_the_suns_sit_where_the_cases_say():
    """The one-texel suns land next to a cube corner, on an edge and at a face centre."""
    for name, check in (
        ("sun-near-corner", lambda d: np.sort(np.abs(d))[0] > 0.95 * np.abs(d).max()),
        ("sun-on-edge", lambda d: abs(abs(d[0]) - abs(d[2])) < 0.01 * abs(d[0])),
        ("sun-at-face-centre", lambda d: abs(d[2]) > 0.9999),
    ):
        _, truth = texels_of(name)
        assert check(truth.brightest()), name


# -- exact mode ------------------------------------------------------------------------------------


def probe_sky(n: int) -> EnvMap:
    a = 2.0 * (np.arange(n) + 0.5) / n - 1.0
    d = cubemap.probe_to_direction(a[None, :], -a[:, None])
    pixels = (0.5 + 0.4 * d[..., 1:2] * np.array([0.6, 0.8, 1.0]) + 0.1 * np.sin(5.0 * d[..., 0:1])).astype(np.float32)
    pixels[n // 3, n // 2] = 3e3
    return EnvMap("probe", pixels, "probe", "synthetic", n, n)


def cube_sky(n: int) -> EnvMap:
    d = cubemap.texel_directions(n)
    faces = (0.5 + 0.4 * d[..., 1:2] * np.array([0.6, 0.8, 1.0]) + 0.1 * np.sin(5.0 * d[..., 0:1])).astype(np.float32)
    faces[0, n // 3, n // 2] = 3e3
    return EnvMap("cube", faces, "hcross", "synthetic", 4 * n, 3 * n)


EXACT_CASES = {
    "latlong": (lambda: one_texel_sun(64, 128, ON_EDGE, 3e3), 0.0, False),
    "cube-turned": (lambda: cube_sky(24), 30.0, True),
    "probe": (lambda: probe_sky(48), 0.0, False),
}


def _exact_params():
    """Every case at 8, 16 and 32 faces, both lobes; in the slow group: 32 faces, and the probe (a
    second a case) at 16."""
    for case in EXACT_CASES:
        for size in (8, 16, 32):
            slow = size == 32 or (case == "probe" and size == 16)
            for lobe in ("phong", "blinn"):
                yield pytest.param(case, size, lobe, marks=pytest.mark.slow if slow else (), id=f"{case}-{size}-{lobe}")


@pytest.mark.parametrize("case, size, lobe", list(_exact_params()))
def test_exact_matches_the_reference_everywhere(case, size, lobe):
    make, rotate_y, mirror_x = EXACT_CASES[case]
    env = make()
    truth = reference.input_texels(env, rotate_y, mirror_x)
    exponents, sizes = full_chain(size, lobe)
    chain = prefilter_chain(input_texels(env, rotate_y, mirror_x), exponents, sizes, exact=True)
    for level, e, n in zip(chain, exponents, sizes):
        assert level.shape == (6, n, n, 3) and level.dtype == np.float32
        want = prefilter_reference(truth, e, reference.cube_directions(n).reshape(-1, 3))
        rel = np.abs(level.reshape(-1, 3) - want) / np.abs(want)
        assert rel.max() < PREFILTER_EXACT, (n, e, rel.max())


# -- invariants -----------------------------------------------------------------------------------


def constant_inputs():
    return {
        "latlong": EnvMap("latlong", np.full((64, 128, 3), 0.75, np.float32), "latlong", "c", 128, 64),
        "cube": EnvMap("cube", np.full((6, 20, 20, 3), 0.75, np.float32), "hcross", "c", 80, 60),
        "probe": EnvMap("probe", np.full((40, 40, 3), 0.75, np.float32), "probe", "c", 40, 40),
    }


@pytest.mark.parametrize("lobe", ["phong", "blinn"])
@pytest.mark.parametrize("size, exact", [(16, False), (100, False), (256, False), (16, True)])
@pytest.mark.parametrize("kind", ["latlong", "cube", "probe"])
def test_constant_map_stays_constant_to_float_rounding(kind, size, exact, lobe):
    """The discrete normalization: N and A come from the same taps, so a constant map is that
    constant at every level, size and lobe, to float32 rounding (whatever the taps' own error)."""
    env = constant_inputs()[kind]
    env.pixels[..., 2] = 2.5
    exponents, sizes = full_chain(size, lobe)
    for level in prefilter_chain(input_texels(env, rotate_y=20.0), exponents, sizes, exact=exact):
        np.testing.assert_allclose(level[..., 0], 0.75, rtol=PREFILTER_CONSTANT)
        np.testing.assert_allclose(level[..., 2], 2.5, rtol=PREFILTER_CONSTANT)


@pytest.mark.parametrize("lobe", ["phong", "blinn"])
def test_every_level_keeps_the_energy(lobe):
    """Normalized lobes keep the energy: the solid-angle-weighted mean of every level is the
    input's, where the output grid resolves the lobe and the input's texels are finer than it
    (the discrete normalization keeps it to O(h^2) there, not exactly)."""
    texels, truth = texels_of("sun-on-edge")
    n = 64
    exponents = lobes.level_exponents(5, lobe, alpha_max=256.0)
    want = (truth.radiance * truth.solid_angles[:, None]).sum(axis=0) / truth.solid_angles.sum()
    for level in prefilter_chain(texels, exponents, [n] * 5):
        np.testing.assert_allclose(cubemap.solid_angle_weighted_mean(level), want, rtol=PREFILTER_ENERGY)


def edge_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Every pair of texels that meet across a cube edge: two (K, 3) arrays of (face, j, i)."""
    c = cubemap.texel_centers(n)
    here, there = [], []
    beyond = 1.0 + 1.0 / n  # half a texel past the edge, on the face's own plane
    for f in range(6):
        for s, t in [
            (np.full(n, beyond), c),
            (np.full(n, -beyond), c),
            (c, np.full(n, beyond)),
            (c, np.full(n, -beyond)),
        ]:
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


@pytest.mark.slow
@pytest.mark.parametrize("lobe", ["phong", "blinn"])
def test_no_seams_across_cube_edges(lobe):
    texels, truth = texels_of("sun-on-edge")
    exponents, sizes = full_chain(48, lobe)
    chain = prefilter_chain(texels, exponents, sizes)
    for level, e in zip(chain, exponents):
        n = level.shape[1]
        a, b = edge_pairs(n)
        assert np.all(a[:, 0] != b[:, 0])
        got = level[a[:, 0], a[:, 1], a[:, 2]].astype(np.float64) - level[b[:, 0], b[:, 1], b[:, 2]]
        ref_a = reference.reference_texels(truth, e, n, a)
        want = ref_a - reference.reference_texels(truth, e, n, b)
        assert np.max(np.abs(got - want) / np.abs(ref_a)) < PREFILTER_FAST_MAX, (n, e)


@pytest.mark.parametrize("exact", [False, True])
def test_a_single_bright_texel_spreads_into_the_lobe(exact):
    """One texel of 1000 on black: every level texel is E w(R . d) / A(R), the texel's energy
    times its normalized lobe (A(R) the summed weights of the black texels around it)."""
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
    texels, _ = texels_of("sun-near-corner")
    exponents, sizes = full_chain(64, "phong")
    one = prefilter_chain(texels, exponents, sizes, threads=1)
    two = prefilter_chain(texels, exponents, sizes, threads=2)
    for a, b in zip(one, two):
        assert a.tobytes() == b.tobytes()


def test_keep_base_and_free_sizes():
    faces = cube_sky(24).pixels
    chain = prefilter_chain(faces, [2048.0, 40.0, 3.0], [24, 20, 7], keep_base=True)
    assert chain[0].tobytes() == faces.tobytes()
    assert [lvl.shape for lvl in chain] == [(6, 24, 24, 3), (6, 20, 20, 3), (6, 7, 7, 3)]
    for level, e in zip(chain[1:], [40.0, 3.0]):
        want = prefilter_reference(faces, e, reference.cube_directions(level.shape[1]).reshape(-1, 3))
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
        ([1.0], [10.0], [8], {}),
    ],
)
def test_bad_arguments_raise(faces, exponents, sizes, kwargs):
    with pytest.raises(ValueError):
        prefilter_chain(faces, exponents, sizes, **kwargs)


# -- the plan -------------------------------------------------------------------------------------


def test_blocks_follow_the_rule():
    # e = 2048: pi / 2 * sqrt(2048) / 0.8 = 88.9 -> 89 blocks per side
    assert block_plan(524288, 2048.0) == 89
    assert block_plan(524288, 2048.0, exact=True) == 0
    assert block_plan(32768, 2048.0) == 0  # 6 x 89^2 blocks are more than the texels: the texels themselves
    assert block_plan(524288, 1.0) == 24  # MIN_BLOCKS
    assert block_plan(524288, 1.0, min_blocks=16) == 16
    texels, _ = texels_of("sun-near-corner")
    plan = plan_chain(texels, [2048.0, 45.25, 11.31, 1.0], [256, 16, 8, 1])
    assert [(lp.wide, lp.blocks) for lp in plan.levels] == [(False, 89), (False, 24), (True, 16), (True, 16)]
    assert plan.block_sets == (16, 24, 89) and plan.point_cells == 0 and plan.bright is not None
    assert plan.levels[0].interpolate == 2 and plan.levels[1].interpolate == 1
    coarse, _ = texels_of("sun-256x128")
    plan = plan_chain(coarse, [2048.0, 100.0], [64, 32])
    assert [lp.points for lp in plan.levels] == [True, False] and plan.point_cells > 0
    edges = block_edges(89)
    angles = np.diff(np.arctan(edges))
    assert edges[0] == -1.0 and edges[-1] == 1.0
    np.testing.assert_allclose(angles, 0.5 * np.pi / 89, rtol=1e-12)


# -- the parts ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kind, rotate_y, mirror_x",
    [
        ("latlong", 0.0, False),
        ("latlong", 37.0, True),
        ("cube", 90.0, False),
        pytest.param("probe", 17.0, True, marks=pytest.mark.slow),  # 1.2 s
    ],
)
def test_block_sums_hold_every_texel_once(kind, rotate_y, mirror_x):
    """bin_texels against a dense float64 sum: every texel goes to the block quarter of its face
    holding its centre (the finest set) or the quarter holding the centre of the finest set's
    quarter (the other sets), energies, solid angles and moments add up exactly; the tap records
    of a set are its blocks (or their quarters) with the same energy."""
    from cubebake.texels import bin_texels

    rng = np.random.default_rng(1)
    # sizes that put no texel centre exactly on a block boundary, where either side would be right
    # (checked below): no equator row, no texel at s = 0 or t = 0 (the middle boundary)
    shape = {"latlong": (38, 76, 3), "cube": (6, 16, 16, 3), "probe": (36, 36, 3)}[kind]
    env = EnvMap(kind, rng.random(shape).astype(np.float32), "x", "x", 1, 1)
    slack = 0.0
    if kind == "probe":
        # texels whose centre lies outside the disc (part of them inside) all look exactly along -Z,
        # on the middle boundary of that face: black here, and their solid angles the A sums' slack
        n = shape[0]
        a = 2.0 * (np.arange(n) + 0.5) / n - 1.0
        outside = np.hypot(a[None, :], a[:, None]) > 1.0
        env.pixels[outside] = 0.0
        slack = float(cubemap.probe_texel_solid_angles(n, n)[outside].sum())
    # the probe's solid angles are integrals, by two different quadratures here and in cubebake
    rtol = 1e-4 if kind == "probe" else 1e-12
    texels = input_texels(env, rotate_y, mirror_x)
    truth = reference.input_texels(env, rotate_y, mirror_x)
    sums = bin_texels(texels, (7, 12), irradiance_size=5, sh_order=2)
    f, s, t = cubemap.direction_to_face_uv(truth.directions)
    lit = truth.radiance.max(axis=1) > 0
    energy = truth.radiance * truth.solid_angles[:, None]

    # the finest set (12 x 12 blocks) holds its quarters (24 x 24) binned from the texels; the 7 x 7
    # set's quarters (14 x 14) are cut from those: each of its quarters holds the units whose
    # centre it holds
    def quarter(x, b):
        return np.clip(np.searchsorted(block_edges(b), x, "right") - 1, 0, b - 1)

    unit_centre = -0.25 * np.pi + (np.arange(24) + 0.5) * np.pi / 48  # the units' centres, as angles
    to_coarse = np.clip(np.searchsorted(np.arctan(block_edges(14)), unit_centre, "right") - 1, 0, 13)
    for b in (24, 14):
        raw = sums.sets[b // 2].reshape(-1, sums.sets[b // 2].shape[-1])
        edges = block_edges(b)
        uj, ui = quarter(t, 24), quarter(s, 24)
        cell = (f * 24 + uj) * 24 + ui if b == 24 else (f * 14 + to_coarse[uj]) * 14 + to_coarse[ui]

        gap = np.minimum(
            np.abs(s[:, None] - edges[None, 1:-1]).min(axis=1), np.abs(t[:, None] - edges[None, 1:-1]).min(axis=1)
        )
        assert b == 14 or gap[lit].min() > 1e-9

        def total(values, cell=cell, b=b):
            return np.bincount(cell, weights=values, minlength=6 * b * b)

        for c in range(3):
            np.testing.assert_allclose(raw[:, 1 + c], total(energy[:, c]), rtol=rtol, atol=1e-15)
            for a in range(3):
                np.testing.assert_allclose(
                    raw[:, 14 + 3 * c + a],
                    total(energy[:, c] * truth.directions[:, a]),
                    rtol=max(rtol, 1e-10),
                    atol=1e-14,
                )
        np.testing.assert_allclose(raw[:, 4], total(truth.solid_angles), rtol=rtol, atol=1e-15 + slack)
        for a in range(3):
            np.testing.assert_allclose(
                raw[:, 23 + a],
                total(truth.solid_angles * truth.directions[:, a]),
                rtol=max(rtol, 1e-10),
                atol=1e-14 + slack,
            )
    from cubebake.texels import block_taps

    for b in (7, 12):
        taps, starts = block_taps(sums.sets[b])
        assert starts.shape == (6 * b * b + 1,) and starts[-1] == len(taps)
        np.testing.assert_allclose(taps[:, :3].astype(np.float64).sum(axis=0), energy.sum(axis=0), rtol=max(rtol, 1e-6))
        np.testing.assert_allclose(taps[:, 22].astype(np.float64).sum(), truth.solid_angles.sum(), rtol=max(rtol, 1e-6))
    np.testing.assert_allclose(sums.energy, energy.sum(axis=0), rtol=rtol)
    np.testing.assert_allclose(sums.solid_angle, truth.solid_angles.sum(), rtol=rtol)
    moments = sums.irradiance.reshape(6 * 25, 3, 3)
    cell = (f * 5 + cubemap.face_coordinate_to_index(t, 5)) * 5 + cubemap.face_coordinate_to_index(s, 5)
    for c in range(3):
        for a in range(3):
            want = np.bincount(cell, weights=energy[:, c] * truth.directions[:, a], minlength=150)
            np.testing.assert_allclose(moments[:, c, a], want, rtol=max(rtol, 1e-10), atol=1e-14)


@pytest.mark.parametrize("items, keys", [(1, 1), (1000, 7), (20000, 30000)])
def test_point_taps_keep_input_order_within_a_cell(items, keys):
    """point_taps orders the texels by cell, ties in input order, by one counting pass
    (kernels.texels.stable_ranks): the ranks of a stable sort."""
    from cubebake.kernels.texels import stable_ranks

    cell = np.random.default_rng(items).integers(0, keys, items)
    starts = np.zeros(keys + 1, dtype=np.int64)
    np.cumsum(np.bincount(cell, minlength=keys), out=starts[1:])
    rank = np.empty(items, dtype=np.int64)
    stable_ranks(cell, starts, rank)
    want = np.empty(items, dtype=np.int64)
    want[np.argsort(cell, kind="stable")] = np.arange(items)
    np.testing.assert_array_equal(rank, want)


@pytest.mark.slow
def test_bright_split_conserves_the_energy_and_clamps_the_rest():
    from cubebake import prefilter

    texels, truth = texels_of("disc-sun-2048")
    bright = prefilter.split_bright(texels)
    luma = cubemap.luminance(texels.pixels.astype(np.float64))
    threshold = prefilter.BRIGHT_RATIO * np.median(luma)
    assert 0 < len(bright.index) <= prefilter.BRIGHT_MAX_FRACTION * texels.count
    rest = texels.pixels[bright.index] * bright.scale[:, None]
    assert cubemap.luminance(rest.astype(np.float64)).max() <= threshold * (1 + 1e-5)
    omega = texels.solid_angles()[bright.index]
    np.testing.assert_allclose(
        bright.energy + rest.astype(np.float64) * omega[:, None],
        texels.pixels[bright.index].astype(np.float64) * omega[:, None],
        rtol=1e-7,
    )
    np.testing.assert_allclose(bright.direction, texels.directions(bright.index), atol=1e-15)
    assert prefilter.CUTOFF <= bright.cutoff <= prefilter.RESIDUAL_MAX_CUTOFF
    grid = prefilter.bright_grid(texels)
    for block in (1, 2, 4):
        records, cells, starts = prefilter._bright_taps(bright, grid, block)
        # merged blocks keep the energy; every record's direction lies within its cell's cone
        np.testing.assert_allclose(records[:, :3].astype(np.float64).sum(axis=0), bright.energy.sum(axis=0), rtol=1e-6)
        assert np.all(records[:, 22:] == 0.0)  # no solid angle: the bright taps add to N only
        assert starts[0] == 0 and starts[-1] == len(records) and np.all(np.diff(starts) > 0)
        assert len(cells) == len(starts) - 1
        for c in range(len(cells)):
            members = records[starts[c] : starts[c + 1], 3:6].astype(np.float64)
            members /= np.linalg.norm(members, axis=1, keepdims=True)
            assert np.arccos(np.clip(members @ cells[c, :3], -1, 1)).max() <= cells[c, 3] + 1e-6
    assert len(prefilter._bright_taps(bright, grid, 1)[0]) == len(bright.index)
    assert prefilter.bright_block_size(512, 2048.0) == 2 and prefilter.bright_block_size(128, 2048.0) == 1
    # a constant map has nothing bright
    assert prefilter.split_bright(input_texels(constant_inputs()["latlong"])) is None


@pytest.mark.parametrize("kind", ["sun", "signed", "ties", "sparse"])
def test_bright_split_picks_the_sorted_thresholds(kind):
    """split_bright's threshold (BRIGHT_RATIO x the median, raised to the (cap + 1)-th largest
    luminance when more than cap texels exceed it) and texels, against a full sort."""
    from cubebake import prefilter

    h, w = 48, 96
    rng = np.random.default_rng(7)
    pixels = {
        "sun": lambda: one_texel_sun(h, w, ON_EDGE, 1e4).pixels,
        "signed": lambda: rng.standard_normal((h, w, 3)) * 3.0,
        "ties": lambda: (
            rng.integers(1, 5, (h, w, 1)) * np.where(rng.random((h, w, 1)) < 0.02, 1e3, 1.0) * np.ones(3)
        ),  # more than cap bright texels, of four values: the threshold rises to a tie
        "sparse": lambda: np.where(rng.random((h, w, 1)) < 0.003, 500.0, 0.0) * np.ones(3),
    }[kind]().astype(np.float32)
    texels = input_texels(EnvMap("latlong", pixels, "latlong", "x", w, h))
    luma = cubemap.luminance(pixels).reshape(-1).astype(np.float64)  # float32 luminances, as the split's
    ordered = np.sort(luma)
    size = len(luma)
    cap = int(prefilter.BRIGHT_MAX_FRACTION * size)
    threshold = prefilter.BRIGHT_RATIO * max(0.5 * (ordered[size // 2 - 1] + ordered[size // 2]), 0.0)
    if np.count_nonzero(luma > threshold) > cap:
        threshold = max(ordered[size - cap - 1], 0.0)
    index = np.flatnonzero(luma > threshold)
    bright = prefilter.split_bright(texels)
    assert 0 < len(index) <= cap and bright is not None
    assert np.array_equal(bright.index, index)
    assert np.array_equal(bright.scale, (threshold / luma[index]).astype(np.float32))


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

    def centre(k):
        return 0.5 * (k * kernels.TILE_X + np.minimum(k * kernels.TILE_X + kernels.TILE_X - 1, n - 1))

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


@pytest.mark.parametrize("size, factor", [(40, 2), (37, 2), (30, 4)])
def test_interpolation_matches_the_reference(size, factor):
    """interpolate_level (used for levels evaluated at every other texel, both sums N and A)
    against the float64 numpy reference, the same bytes at 1 and 2 threads."""
    import numba

    from cubebake import prefilter
    from cubebake.kernels import prefilter as kernels

    apron = prefilter.INTERPOLATE_POINTS // 2
    m = -(-size // factor) + 2 * apron
    coarse = (np.random.default_rng(3).random((6, m, m, kernels.SUMS)) * 2.0 - 0.5).astype(np.float32)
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
    assert one.shape == (6, size, size, kernels.SUMS) and one.dtype == np.float32
    assert np.abs(one - want).max() <= PREFILTER_INTERPOLATE * np.abs(want).max()
    assert np.array_equal(one, two)
    # texels on the coarse grid are the coarse samples themselves
    assert np.array_equal(one[:, ::factor, ::factor], coarse[:, apron : m - apron, apron : m - apron])
    # added in place to another level (the bright taps): the same as adding the two
    other = np.random.default_rng(4).random(one.shape).astype(np.float32)
    added = kernels.interpolate_level(coarse, size, factor, apron, weights, add_to=other.copy())
    assert np.array_equal(added, other + one)


_COLD_CHILD = r"""
import sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from cubebake import prefilter
from cubebake.kernels import prefilter as kernels

rng = np.random.default_rng(5)
coarse = rng.random((6, 15, 15, kernels.SUMS)).astype(np.float32)
level = kernels.interpolate_level(coarse, 18, 2, 3, prefilter._lagrange_weights(6, 2))
sys.stdout.write(kernels.divide_level(level).tobytes().hex())
"""


@pytest.mark.slow
def test_interpolation_cold_and_cached_give_the_same_bytes(tmp_path):
    """interpolate_level and divide_level compiled into an empty numba cache (first process) and
    loaded from it (second): the same bytes (see tests/test_kernel_threads.py)."""
    from tests.conftest import cold_and_cached_output

    cold, cached = cold_and_cached_output(_COLD_CHILD, tmp_path)
    assert cold == cached and len(cold) > 0
