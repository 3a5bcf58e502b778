"""The Khronos glTF-IBL-Sampler as a peer (tests/peer_khronos.py, docs/peer-khronos.md).

A: the sampler's GGX chain against the brute force over the input's texels
(tests/reference.ggx_reference) at alpha = r^2, r = m / (M - 1), within its own sampling error:
this proves the adapter's orientation (a quarter turn about +Y) and level mapping; the other
candidates (no turn, alpha = r, r = m / M) are far off on the same texels.
B: cubebake's GGX chain (lobe "ggx", roughness map "gltf") and the sampler's agree level by level
within the sampler's error plus cubebake's own accuracy target. Skipped until cubebake has a
GGX lobe.

The input is rooitou_park at half resolution with its sun capped (tests/peer_khronos.capped_hdr):
with the sun, 256 samples leave errors of tens of percent next to it (docs/peer-khronos.md has
the full-size figures, bench/bench_khronos.py measures them). Without the sampler or a Vulkan
device the tests skip with the reason, and fail in CI (CI=true), where tests/peer/setup.sh must
have installed them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cubebake.cubemap import luminance
from cubebake.layouts import load_envmap
from cubebake.settings import LOBES
from tests import peer_khronos as peer
from tests import reference
from tests.conftest import shared_envmap
from tests.tolerances import (
    KHRONOS_LEVEL0_FLUX,
    KHRONOS_LEVEL0_MEDIAN,
    KHRONOS_SAMPLER_MAX,
    KHRONOS_SAMPLER_RMS,
    KHRONOS_WRONG_RMS,
    PREFILTER_FAST_MAX,
    PREFILTER_FAST_RMS,
)

pytestmark = pytest.mark.slow

SIZE = 128  # faces of the sampler's chain: M = 7 levels, 128 down to 2
SAMPLES = 256  # the sampler's -sampleCount
CAP = 4.0  # luminance cap of the input (its 99.9th percentile is 6.6; the sun is 6.5e4)
SHRINK = 2  # 1024 x 512 -> 512 x 256 input texels: the brute force runs 4 times faster
RANDOM = 48  # random output texels per level, and the 32 next to the brightest input texel


def _require_sampler() -> None:
    reason = peer.missing()
    if reason is None:
        return
    if peer.in_ci():
        pytest.fail(f"CI=true but the Khronos sampler cannot run: {reason}", pytrace=False)
    pytest.skip(reason)


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    """The capped input, its texels, the sampler's chain and, per level m >= 1, the sampled
    texels and the reference luminances there at alpha = r_m^2."""
    source = shared_envmap("polyhaven_rooitou_park_1k.hdr")
    _require_sampler()
    hdr = peer.capped_hdr(source, tmp_path_factory.mktemp("khronos") / "rooitou_capped.hdr", CAP, SHRINK)
    truth = reference.input_texels(load_envmap(hdr))
    chain = peer.run(hdr, SIZE, SAMPLES)
    rng = np.random.default_rng(20261212)
    picks, wants = [None], [None]
    for m in range(1, len(chain.levels)):
        n = chain.levels[m].shape[1]
        flat = peer.sample_texels(n, truth.brightest(), rng, RANDOM)
        picks.append(flat)
        wants.append(peer.ggx_truth(truth, chain.alpha[m], n, flat))
    return dict(hdr=hdr, truth=truth, chain=chain, picks=picks, wants=wants)


def _rms_max(rel: np.ndarray) -> tuple[float, float]:
    return float(np.sqrt(np.mean(rel**2))), float(rel.max())


def test_the_chain_has_floor_log2_size_levels_down_to_two_texels(case):
    levels = case["chain"].levels
    assert len(levels) == int(math.log2(SIZE)) == peer.default_level_count(SIZE)
    assert [lvl.shape for lvl in levels] == [(6, SIZE >> m, SIZE >> m, 3) for m in range(len(levels))]
    assert case["chain"].roughness[0] == 0.0 and case["chain"].roughness[-1] == 1.0


def test_every_level_matches_the_ggx_brute_force_at_alpha_r_squared(case):
    chain = case["chain"]
    report = []
    for m in range(1, len(chain.levels)):
        rms, worst = _rms_max(peer.relative_errors(chain.levels[m], case["wants"][m], case["picks"][m]))
        report.append(f"level {m} (alpha {chain.alpha[m]:.3f}): RMS {100 * rms:.2f}%, max {100 * worst:.2f}%")
        assert rms <= KHRONOS_SAMPLER_RMS and worst <= KHRONOS_SAMPLER_MAX, "\n".join(report)


def test_the_other_conventions_are_far_off(case):
    """The same texels with no quarter turn, with alpha = r, or with r = m / M: each is worse than
    the adapter's mapping at every sharp level (1 to 3), the first two by far."""
    chain, truth = case["chain"], case["truth"]
    unturned = chain.raw  # the file's faces taken as cubebake's
    count = len(chain.levels)
    worst_wrong = {"no turn": 0.0, "alpha = r": 0.0, "r = m / M": 0.0}
    for m in (1, 2, 3):
        n, flat = chain.levels[m].shape[1], case["picks"][m]
        right, _ = _rms_max(peer.relative_errors(chain.levels[m], case["wants"][m], flat))
        candidates = {
            "no turn": peer.relative_errors(unturned[m], case["wants"][m], flat),
            "alpha = r": peer.relative_errors(
                chain.levels[m], peer.ggx_truth(truth, chain.roughness[m], n, flat), flat
            ),
            "r = m / M": peer.relative_errors(chain.levels[m], peer.ggx_truth(truth, (m / count) ** 2, n, flat), flat),
        }
        for name, rel in candidates.items():
            rms, _ = _rms_max(rel)
            assert rms > right, f"level {m}: {name} fits better ({100 * rms:.2f}% vs {100 * right:.2f}%)"
            worst_wrong[name] = max(worst_wrong[name], rms)
    assert worst_wrong["no turn"] > KHRONOS_WRONG_RMS and worst_wrong["alpha = r"] > KHRONOS_WRONG_RMS, worst_wrong


def test_level0_is_the_input_resampled(case):
    """Level 0 (the mirror) keeps the capped map's flux and sits on the input texel nearest each
    texel centre (a bilinear point sample of the sampler's own cube)."""
    level0, truth = case["chain"].levels[0], case["truth"]
    flux_in = (truth.radiance * truth.solid_angles[:, None]).sum(axis=0)
    change = peer.flux(level0) / flux_in - 1.0
    assert np.all(np.abs(change) <= KHRONOS_LEVEL0_FLUX), change
    every = np.arange(6 * SIZE * SIZE)
    want = luminance(
        peer.latlong_texel(load_envmap(case["hdr"]).pixels, reference.cube_directions(SIZE).reshape(-1, 3))
    )
    median = float(np.median(np.abs(peer.luminance_at(level0, every) - want) / want))
    assert median <= KHRONOS_LEVEL0_MEDIAN, f"median relative difference {100 * median:.2f}%"


@pytest.mark.skipif("ggx" not in LOBES, reason="cubebake has no ggx lobe on this branch")
def test_cubebake_ggx_agrees_with_the_sampler_level_by_level(case, tmp_path):
    """Relative to the brute force, |cubebake - sampler| <= |cubebake - reference| + |sampler -
    reference| at every texel, so the bound is the sum of both tools' bounds (RMS and max)."""
    import cubebake

    chain = case["chain"]
    count = len(chain.levels)
    result = cubebake.bake(
        case["hdr"], tmp_path, size=SIZE, lobe="ggx", roughness_map="gltf", mips=count, normalize=False
    )
    ours = [level[..., :3] for level in result.chain]
    assert [lvl.shape for lvl in ours] == [lvl.shape for lvl in chain.levels]
    report = []
    for m in range(1, count):
        flat = case["picks"][m]
        mine = peer.luminance_at(ours[m], flat)
        rms, worst = _rms_max(peer.relative_errors(chain.levels[m], case["wants"][m], flat, other=mine))
        report.append(f"level {m}: |cubebake - sampler| / reference RMS {100 * rms:.2f}%, max {100 * worst:.2f}%")
        assert rms <= KHRONOS_SAMPLER_RMS + PREFILTER_FAST_RMS, "\n".join(report)
        assert worst <= KHRONOS_SAMPLER_MAX + PREFILTER_FAST_MAX, "\n".join(report)
    every = np.arange(6 * SIZE * SIZE)
    a, b = peer.luminance_at(ours[0], every), peer.luminance_at(chain.levels[0], every)
    assert float(np.median(np.abs(a - b) / a)) <= 2 * KHRONOS_LEVEL0_MEDIAN
