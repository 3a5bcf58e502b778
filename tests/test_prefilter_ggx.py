"""The GGX chain (``--lobe ggx``): the cosine-power fit of the weight (cubebake.lobes), the chain
against the brute force over the input's texels (tests/reference.py ggx_reference), its
smoothness, and the settings, sidecar and shader entries that come with it."""

from __future__ import annotations

import functools
import json
import math
import subprocess
import sys

import numpy as np
import pytest

import cubebake
from cubebake import cubemap, lobes, shader
from cubebake.errors import SettingsError
from cubebake.layouts import EnvMap
from cubebake.prefilter import filter_chain, plan_mixture_chain, prefilter_mixture_chain
from cubebake.settings import BakeSettings, full_chain_length, level_sizes
from cubebake.texels import bin_texels, input_texels
from tests import reference
from tests.conftest import ROOT, child_env, shared_envmap
from tests.js import harness
from tests.test_prefilter import one_texel_sun, sky
from tests.test_shader import glslang, sample_coeffs
from tests.tolerances import (
    GGX_FIT,
    GGX_LADDER_EXACT,
    GGX_LADDER_FAST,
    GGX_POLYNOMIAL_EXACT,
    GGX_POLYNOMIAL_FAST,
    GGX_SMOOTH,
    PREFILTER_CONSTANT,
    PREFILTER_FAST_MAX,
    PREFILTER_FAST_RMS,
    PREFILTER_FLOOR,
)

NEAR = 32  # output texels nearest the brightest input texel, per level
RANDOM = 120  # random output texels per level (the brute force has no cutoff: a few hundred in all)


def ggx_weight_by_hand(x: np.ndarray, alpha: float) -> np.ndarray:
    """D(n.h) cos(theta), n.h = cos(theta / 2) = sqrt((1 + x) / 2), written out apart from lobes."""
    nh = np.cos(0.5 * np.arccos(np.clip(x, -1.0, 1.0)))
    a2 = alpha * alpha
    d = a2 / (math.pi * (nh * nh * (a2 - 1.0) + 1.0) ** 2)
    return np.where(x > 0.0, d * x, 0.0)


def chain_alphas():
    """Every alpha of the levels of 2- to 10-level chains, both roughness maps."""
    out = set()
    for count in range(2, 11):
        for name in ("gltf", "filament"):
            out.update(float(a) for a in lobes.ggx_alpha(lobes.ggx_roughness(count, name))[1:])
    return sorted(out)


@pytest.mark.slow
def test_the_cosine_power_fit_matches_the_ggx_weight():
    theta = np.linspace(0.0, 0.5 * math.pi * (1.0 - 1e-6), 40001)
    x = np.cos(theta)
    worst = 0.0
    for alpha in chain_alphas():
        e, c, stated = lobes.ggx_cosine_powers(alpha)
        assert (c > 0.0).all() and (e >= 1.0).all() and np.all(np.diff(e) < 0)
        fitted = np.power(x[:, None], e) @ c
        error = float(np.abs(fitted / ggx_weight_by_hand(x, alpha) - 1.0).max())
        assert error <= GGX_FIT, f"alpha = {alpha}: {error:.2e}"
        assert stated <= GGX_FIT and abs(stated - error) <= 0.2 * GGX_FIT
        worst = max(worst, error)
    assert worst > 0.0
    e, c, stated = lobes.ggx_cosine_powers(1.0)  # D = 1 / pi: the weight is x / pi exactly
    assert e.tolist() == [1.0] and c[0] == pytest.approx(1.0 / math.pi) and stated == 0.0
    np.testing.assert_allclose(lobes.ggx_weight(x, 0.3), ggx_weight_by_hand(x, 0.3), rtol=1e-12)


FITS_OF_LONG_CHAINS = """
from cubebake import lobes
for count in range(11, 15):  # 1024- to 8192-face chains
    for name in ("gltf", "filament"):
        for a in lobes.ggx_alpha(lobes.ggx_roughness(count, name))[1:-1]:
            print(float(a), lobes.ggx_cosine_powers(float(a))[2])
"""


def test_the_fits_of_long_chains_end_and_match_the_weight():
    """The fits of the 11- to 14-level chains (1024 to 8192 faces) end, in a child process with a
    timeout (the non-negative least squares once crept for ever towards a bound at alpha = 1 /
    121, the gltf chain of 2048 faces: a bake that never started), and match the weight as
    test_the_cosine_power_fit_matches_the_ggx_weight's do."""
    done = subprocess.run(
        [sys.executable, "-c", FITS_OF_LONG_CHAINS],
        capture_output=True,
        text=True,
        timeout=120,
        env=child_env(),
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stderr
    fits = [tuple(float(v) for v in line.split()) for line in done.stdout.splitlines()]
    assert any(abs(alpha - 1.0 / 121.0) < 1e-12 for alpha, _ in fits)  # the fit that did not end
    x = np.cos(np.linspace(0.0, 0.5 * math.pi * (1.0 - 1e-6), 40001))
    for alpha, stated in fits:
        e, c, _ = lobes.ggx_cosine_powers(alpha)
        error = float(np.abs(np.power(x[:, None], e) @ c / ggx_weight_by_hand(x, alpha) - 1.0).max())
        assert error <= GGX_FIT and stated <= GGX_FIT, f"alpha = {alpha}: {error:.2e}"


def test_roughness_maps_and_their_inverse():
    r = lobes.ggx_roughness(9, "gltf")
    np.testing.assert_allclose(r, np.arange(9) / 8)
    f = lobes.ggx_roughness(9, "filament")
    np.testing.assert_allclose(f * (2.0 - f), np.arange(9) / 8, atol=1e-15)
    assert f[0] == 0.0 and f[-1] == 1.0 and np.all(np.diff(f) > 0)
    for name, values in (("gltf", r), ("filament", f)):
        np.testing.assert_allclose(lobes.level_of_ggx_roughness(values, 9, name), np.arange(9), atol=1e-12)
    np.testing.assert_allclose(lobes.ggx_alpha(f), f * f)
    assert lobes.ggx_roughness(1, "gltf").tolist() == [0.0]
    with pytest.raises(ValueError):
        lobes.ggx_roughness(4, "unreal")


# -- the chain against the brute force ------------------------------------------------------------


@functools.lru_cache(maxsize=2)
def texels_of(name: str):
    env = sun_map() if name == "sun" else _load(name)
    return input_texels(env), reference.input_texels(env)


def _load(name):
    from cubebake.layouts import load_envmap

    return load_envmap(shared_envmap(name))


def sun_map() -> EnvMap:
    """A smooth sky with one texel of 1e5, a degree or two from a cube corner."""
    return one_texel_sun(256, 512, np.array([1.0, 0.96, 0.98]))


def ggx_chain(texels, size: int, roughness_map: str):
    """Levels 1 .. M-1 of the GGX chain of ``size`` faces (0 is the mirror): (levels, alphas)."""
    count = full_chain_length(size)
    alphas = lobes.ggx_alpha(lobes.ggx_roughness(count, roughness_map))[1:]
    mixtures = [lobes.ggx_cosine_powers(float(a))[:2] for a in alphas]
    plan = plan_mixture_chain(texels, mixtures, level_sizes(size, count)[1:])
    sums = bin_texels(texels, plan.block_sets, bright=plan.bright)
    return filter_chain(plan, sums, texels), alphas


def level_errors(level, alpha, truth, rng) -> np.ndarray:
    """Relative luminance errors at RANDOM random texels and the NEAR next to the brightest input
    texel, floor PREFILTER_FLOOR of the level's largest luminance (as tests/test_prefilter.py)."""
    n = level.shape[1]
    dirs = reference.cube_directions(n).reshape(-1, 3)
    pick = rng.choice(len(dirs), min(len(dirs), RANDOM), replace=False)
    pick = np.unique(np.concatenate([pick, np.argsort(-(dirs @ truth.brightest()))[:NEAR]]))
    texels = np.stack(np.unravel_index(pick, (6, n, n)), axis=-1)
    want = cubemap.luminance(reference.ggx_reference_texels(truth, float(alpha), n, texels))
    got = cubemap.luminance(level[texels[:, 0], texels[:, 1], texels[:, 2]].astype(np.float64))
    floor = PREFILTER_FLOOR * float(cubemap.luminance(level).max())
    return np.abs(got - want) / np.maximum(want, floor)


def check_ggx_chain(name: str, size: int, roughness_map: str, rng):
    texels, truth = texels_of(name)
    chain, alphas = ggx_chain(texels, size, roughness_map)
    for level, alpha in zip(chain, alphas):
        rel = level_errors(level, alpha, truth, rng)
        rms, worst = float(np.sqrt(np.mean(rel**2))), float(rel.max())
        assert rms <= PREFILTER_FAST_RMS and worst <= PREFILTER_FAST_MAX, (
            f"{name}, {size} faces, {roughness_map}: level of {level.shape[1]} faces, alpha = {alpha:.4f}: "
            f"RMS {100 * rms:.3f}%, max {100 * worst:.3f}%"
        )


ROOITOU = "polyhaven_rooitou_park_1k.hdr"

CASES = [
    (ROOITOU, 32, "gltf"),
    ("sun", 64, "filament"),
    (ROOITOU, 256, "gltf"),
    (ROOITOU, 512, "filament"),
]


@pytest.mark.slow
@pytest.mark.parametrize("name,size,roughness_map", CASES)
def test_ggx_chain_within_the_target(name, size, roughness_map, rng):
    """Every level; the other sizes and maps are in bench/bench_prefilter.py --ggx-accuracy
    (docs/accuracy-and-speed.md)."""
    check_ggx_chain(name, size, roughness_map, rng)


@pytest.mark.slow
def test_dark_texels_beside_softboxes():
    """Every texel of the levels of 16 faces and fewer of a 128-face chain of a dark studio with
    bright softboxes, where merged bright blocks straddling a texel's horizon had made the
    darkest texels up to 1.4% wrong (cubebake.prefilter.MIXTURE_POLY_BRIGHT_SHARE)."""
    texels, truth = texels_of("polyhaven_studio_small_03_1k.hdr")
    chain, alphas = ggx_chain(texels, 128, "gltf")
    for level, alpha in zip(chain, alphas):
        n = level.shape[1]
        if n > 16:
            continue
        want = cubemap.luminance(reference.ggx_reference(truth, float(alpha), reference.cube_directions(n)))
        got = cubemap.luminance(level.reshape(-1, 3).astype(np.float64))
        rel = np.abs(got - want) / np.maximum(want, PREFILTER_FLOOR * float(got.max()))
        assert np.sqrt(np.mean(rel**2)) <= PREFILTER_FAST_RMS and rel.max() <= PREFILTER_FAST_MAX, (n, rel.max())


@pytest.mark.slow
def test_ggx_chain_is_smooth():
    """Noise-free: on a smooth map the level's second differences along a row of texels are the
    brute force's (an importance-sampled sum would add noise of its own at every texel)."""
    env = EnvMap("latlong", sky(128, 256), "latlong", "synthetic", 256, 128)
    texels, truth = input_texels(env), reference.input_texels(env)
    chain, alphas = ggx_chain(texels, 64, "gltf")
    for level, alpha in list(zip(chain, alphas))[:3]:
        n = level.shape[1]
        row = np.stack([np.full(n, 4), np.full(n, n // 3), np.arange(n)], axis=-1)
        got = cubemap.luminance(level[4, n // 3].astype(np.float64))
        want = cubemap.luminance(reference.ggx_reference_texels(truth, float(alpha), n, row))
        mean = float(want.mean())
        assert np.abs(np.diff(got - want, 2)).max() <= GGX_SMOOTH * mean, f"{n} faces"


def test_a_constant_map_stays_constant():
    env = EnvMap("latlong", np.full((32, 64, 3), 0.75, np.float32), "latlong", "synthetic", 64, 32)
    chain, _ = ggx_chain(input_texels(env), 16, "filament")
    for level in chain:
        np.testing.assert_allclose(level, 0.75, rtol=PREFILTER_CONSTANT)


def test_bit_identical_at_any_thread_count():
    import numba

    env = one_texel_sun(64, 128, np.array([0.3, 0.5, -0.8]))
    mixtures = [lobes.ggx_cosine_powers(float(a))[:2] for a in (0.05, 0.3)]
    runs = [
        prefilter_mixture_chain(input_texels(env), mixtures, [16, 8], threads=t)
        for t in sorted({1, numba.config.NUMBA_NUM_THREADS})
    ]
    for level in range(2):
        assert runs[0][level].tobytes() == runs[-1][level].tobytes()


@pytest.mark.slow
def test_interpolated_terms_are_evaluated_once_per_chain():
    """A term interpolated at its largest level has one cutoff and block set in every level, and
    the smaller levels from 16 faces up read its samples: their taps are the bright ones only
    (and their polynomial lobe's, which is their own)."""
    env = one_texel_sun(64, 128, np.array([0.3, 0.5, -0.8]))
    alphas = (0.02, 0.1, 0.3)
    mixtures = [lobes.ggx_cosine_powers(a)[:2] for a in alphas]
    sizes = [64, 32, 16]
    plan = plan_mixture_chain(input_texels(env), mixtures, sizes)
    first = {}
    for level in plan.levels:
        for part in level.components:
            if part.poly or part.ladder:  # the wide terms, the sharpest: lobes of the level's own coefficients
                continue
            if part.exponent not in first:
                first[part.exponent] = part
            elif first[part.exponent].interpolate > 1:
                assert (part.cos_cut, part.blocks) == (first[part.exponent].cos_cut, first[part.exponent].blocks)
    assert sum(part.interpolate > 1 for part in first.values()) >= 3
    chain_stats, alone_stats = [], []
    prefilter_mixture_chain(input_texels(env), mixtures, sizes, stats=chain_stats)
    prefilter_mixture_chain(input_texels(env), mixtures[2:], sizes[2:], stats=alone_stats)
    # measured 0.505: the rest of the shared terms costs nothing there, their bright taps and the
    # level's own polynomial lobe (its wide terms) what they cost alone (0.046 before that lobe)
    assert chain_stats[2]["taps"] < 0.6 * alone_stats[0]["taps"]


def mixture_by_hand(env: EnvMap, exponents, coefficients, directions: np.ndarray) -> np.ndarray:
    """sum_j L_j Omega_j w(R . d_j) / sum_j Omega_j w(R . d_j), w(x) = sum_k c_k max(x, 0)^e_k, over
    the input's texels (tests/reference.py's), float64, written out apart from the kernels."""
    tx = reference.input_texels(env)
    x = np.maximum(np.einsum("qa,ja->qj", directions, tx.directions), 0.0)
    w = sum(c * x**e for e, c in zip(exponents, coefficients)) * tx.solid_angles[None, :]
    return np.einsum("qj,jc->qc", w, tx.radiance) / w.sum(axis=1)[:, None]


def largest_error_by_hand(env: EnvMap, exponents, coefficients, chain) -> list:
    """Per level of ``chain``, the largest relative luminance error of its texels against
    mixture_by_hand (floor PREFILTER_FLOOR of the level's largest): (face size, error)."""
    errors = []
    for level in chain:
        n = level.shape[1]
        dirs = reference.cube_directions(n).reshape(-1, 3)
        want = cubemap.luminance(mixture_by_hand(env, exponents, coefficients, dirs))
        got = cubemap.luminance(level.reshape(-1, 3).astype(np.float64))
        errors.append((n, float((np.abs(got - want) / np.maximum(want, PREFILTER_FLOOR * want.max())).max())))
    return errors


@pytest.mark.parametrize("exact", [False, True])
def test_wide_integer_terms_are_one_polynomial_lobe(exact, rng):
    """A mixture's wide terms of integer exponent are summed as one polynomial lobe (its band form at
    the horizon included): every texel of every level is the brute force's, next to a sun and at
    its horizon, with blocks (GGX_POLYNOMIAL_FAST) and with point taps (GGX_POLYNOMIAL_EXACT)."""
    sun = np.array([0.3, 0.05, -0.95])
    env = one_texel_sun(64, 128, sun, peak=1e4)
    exponents, coefficients = (9.0, 6.0, 5.0, 3.0, 2.0, 1.0), (0.3, 0.02, 0.2, 0.1, 0.05, 0.04)
    sizes = [16, 4, 1]
    plan = plan_mixture_chain(input_texels(env), [(np.array(exponents), np.array(coefficients))] * 3, sizes, exact)
    for level in plan.levels:
        (part,) = level.components  # every term is wide and of integer exponent: one lobe
        assert part.poly == (0.0, 0.04, 0.05, 0.1, 0.0, 0.2, 0.02, 0.0, 0.0, 0.3)
        assert part.exponent == 9.0 and level.weights == (1.0,)
    chain = prefilter_mixture_chain(
        input_texels(env), [(np.array(exponents), np.array(coefficients))] * 3, sizes, exact=exact
    )
    for n, error in largest_error_by_hand(env, exponents, coefficients, chain):
        assert error < (GGX_POLYNOMIAL_EXACT if exact else GGX_POLYNOMIAL_FAST), (n, error)


@pytest.mark.parametrize("exact", [False, True])
def test_sharp_point_terms_are_ladder_lobes(exact):
    """A mixture's sharp terms on point taps whose exponents double (e_(k+1) = 2 e_k - 1) are summed
    as ladder lobes of at most LADDER_TERMS terms (one exponential per tap, the sharper powers by
    squaring): every texel of every level is the brute force's, beside a 1e4 sun."""
    from cubebake.kernels.prefilter import LADDER_TERMS

    env = one_texel_sun(64, 128, np.array([0.3, 0.5, -0.8]), peak=1e4)
    exponents = np.array([2.0**k + 1.0 for k in range(8, 15)])  # 257 .. 16385
    coefficients = np.array([0.5, 2.0, 5.0, 9.0, 6.0, 3.0, 0.4])
    sizes = [32, 16]
    mixtures = [(exponents, coefficients)] * len(sizes)
    plan = plan_mixture_chain(input_texels(env), mixtures, sizes, exact)
    for level in plan.levels:
        ladders = [part for part in level.components if part.ladder]
        assert all(part.points for part in level.components)  # 8192 texels: too few for blocks
        assert [len(part.ladder) for part in ladders] == [LADDER_TERMS, len(exponents) - LADDER_TERMS]
        assert [part.exponent for part in ladders] == [257.0, 2.0**13 + 1.0]
        assert ladders[0].ladder + ladders[1].ladder == tuple(coefficients) and level.weights == (1.0, 1.0)
    chain = prefilter_mixture_chain(input_texels(env), mixtures, sizes, exact=exact)
    for n, error in largest_error_by_hand(env, exponents, coefficients, chain):
        assert error < (GGX_LADDER_EXACT if exact else GGX_LADDER_FAST), (n, error)


def test_a_term_reads_point_taps_only_below_sharper_point_terms():
    """From the sharpest term down, a term whose blocks would hold under MIXTURE_POINT_BLOCK_TEXELS
    texels reads point taps while every sharper term of its level does; below a term on blocks it
    keeps its own blocks (they cost fewer taps than its texels would)."""
    from cubebake.prefilter import MIXTURE_POINT_BLOCK_TEXELS

    texels = input_texels(EnvMap("latlong", sky(256, 512), "latlong", "synthetic", 512, 256))
    count = 256 * 512
    exponents = np.array([2.0**k + 1.0 for k in range(11, 15)])  # 2049 .. 16385
    # 128 faces: blocks of e / 2.6 (MIXTURE_LARGE_COARSEN), 156, 110, 78 and 55 per side for e =
    # 16385 .. 2049; under 6 texels a block (131072 texels) from 61 up. A sharpest term of a tiny
    # share reads 16 times coarser blocks (39 per side): the others keep theirs
    for sharpest_share, want_points in ((1.0, [True, True, True, False]), (1e-4, [False, False, False, False])):
        coefficients = np.array([1.0, 1.0, 1.0, sharpest_share]) * (exponents + 1.0)  # energy shares
        (level,) = plan_mixture_chain(texels, [(exponents, coefficients)], [128]).levels
        parts = sorted(
            [p for p in level.components if not p.wide], key=lambda p: -(p.sharpest if p.ladder else p.exponent)
        )
        points = []
        for part in parts:
            points += [part.points] * max(len(part.ladder), 1)
        assert points == want_points
        for part in parts:  # the blocks that stayed would hold enough texels, or a sharper term reads blocks
            if not part.points:
                holds = count / (6 * part.blocks**2)
                assert holds >= MIXTURE_POINT_BLOCK_TEXELS or not want_points[0]


# -- settings, bake, sidecar, shader --------------------------------------------------------------


def test_settings_of_the_ggx_lobe():
    s = BakeSettings(size=256, lobe="ggx", roughness_map="filament", min_size=16)
    assert s.mip_count == 5  # 256, 128, 64, 32, 16
    assert BakeSettings(size=256, min_size=17).mip_count == 4
    assert BakeSettings(size=8, min_size=1).mip_count == 4
    record = s.record()
    assert record["roughness_map"] == "filament" and record["min_size"] == 16
    phong = BakeSettings(size=256).record()
    assert "roughness_map" not in phong and "min_size" not in phong  # the records of existing bakes
    for bad, words in (
        (dict(lobe="ggx", alpha_max=512.0), "--alpha-max"),
        (dict(lobe="ggx", mapping="gloss"), "--mapping"),
        (dict(lobe="ggx", gloss_bias=2.0, mapping="gloss"), "--"),
        (dict(roughness_map="filament"), "--roughness-map applies to --lobe ggx"),
        (dict(lobe="ggx", roughness_map="unreal"), "unknown roughness map"),
        (dict(min_size=16, mips=3), "--min-size and --mips"),
        (dict(min_size=512), "--min-size must be 1 .. --size"),
    ):
        with pytest.raises(SettingsError, match=words):
            BakeSettings(size=256, **bad)


@pytest.mark.slow
def test_bake_ggx_writes_the_levels_roughness(tmp_path):
    out = tmp_path / "ggx"
    result = cubebake.bake(
        "sample_envmaps/sun_sky.hdr", out, size=16, lobe="ggx", roughness_map="filament", emit_shader=("glsl",)
    )
    side = json.loads((out / "sun_sky.json").read_text())
    assert side["lobe"] == "ggx" and side["roughness_map"] == "filament"
    assert side["mapping"] is None and side["alpha_max"] is None and side["gloss"] is None
    r = lobes.ggx_roughness(5, "filament")
    assert [row["roughness"] for row in side["levels"]] == pytest.approx(r.tolist())
    assert [row["alpha"] for row in side["levels"]] == pytest.approx((r * r).tolist())
    assert [row["lod"] for row in side["levels"]] == pytest.approx([0, 0.25, 0.5, 0.75, 1.0])
    assert side["levels"][0]["filtered"] is False and side["levels"][0]["components"] is None
    assert all(row["fit_error"] <= GGX_FIT for row in side["levels"][1:])
    assert "r * (2.0 - r)" in (out / "sun_sky.glsl").read_text()
    # level 0 is the mirror: what --keep-base keeps
    mirror = cubebake.bake("sample_envmaps/sun_sky.hdr", tmp_path / "phong", size=16, keep_base=True)
    np.testing.assert_array_equal(result.chain[0], mirror.chain[0])
    assert result.chain[1].shape == (6, 8, 8, 4) and np.all(result.chain[4][..., 3] == 1.0)


GGX_MAIN = {
    "glsl": """
uniform highp samplerCube u_specular;
uniform float u_r;
in vec3 v_dir;
out vec4 o_color;
void main()
{
    o_color = vec4(cubebake_specular_roughness(u_specular, normalize(v_dir), u_r)
                   + cubebake_sample_level(u_specular, v_dir, cubebake_level_from_roughness(u_r)), 1.0);
}
""",
    "hlsl": """
TextureCube g_specular : register(t0);
SamplerState g_sampler : register(s0);
cbuffer Params : register(b0) { float g_r; };
float4 main(float3 dir : TEXCOORD0) : SV_Target
{
    return float4(cubebake_specular_roughness(g_specular, g_sampler, normalize(dir), g_r), 1.0);
}
""",
}


@pytest.mark.parametrize("roughness_map", ["gltf", "filament"])
def test_roughness_to_level_in_the_include(tmp_path, rng, roughness_map):
    coeffs = sample_coeffs(rng)
    glsl = shader.emit_shader("glsl", "rgba16f", 1.0, 9, coeffs, False, roughness_map=roughness_map)
    hlsl = shader.emit_shader("hlsl", "rgba16f", 1.0, 9, coeffs, False, roughness_map=roughness_map)
    lod = "r * (2.0 - r)" if roughness_map == "filament" else "(r)"
    assert lod in glsl and lod in hlsl
    assert "cubebake_level_from_roughness" not in shader.emit_shader("glsl", "rgba16f", 1.0, 9, coeffs, False)
    harness.require("glslang")
    path = tmp_path / "ggx.frag"
    path.write_text(f"#version 330\nprecision highp float;\n{glsl}{GGX_MAIN['glsl']}")
    proc = glslang(path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    path = tmp_path / "ggx.hlsl"
    path.write_text(hlsl + GGX_MAIN["hlsl"])
    proc = glslang(path, "-D", "-V", "-e", "main", "-S", "frag", "-o", str(tmp_path / "ggx.spv"))
    assert proc.returncode == 0, proc.stdout + proc.stderr
