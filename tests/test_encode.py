"""Texel encodings: registry, exact agreement with the scalar references, half-step round trips, range."""

from __future__ import annotations

import math

import numpy as np
import pytest
from naive_encode import encode_texel
from tolerances import ENCODE_HALF_STEP, ENCODE_SLACK, RGB9E5_SLACK_REL

from cubebake import encode as E
from cubebake.cubemap import texel_solid_angles
from cubebake.errors import SettingsError
from cubebake.settings import ENCODINGS

SCALED = [e for e in ENCODINGS if E.ENCODING_SPECS[e].scaled]


def _test_cube(rng, n: int = 6, range_: float = 8.0) -> np.ndarray:
    """(6, n, n, 4) float32: random values spanning 0 .. 3 R (log-uniform), exact boundaries, alpha in [0, 1]."""
    x = np.exp(rng.uniform(np.log(1e-6), np.log(3 * range_), size=(6, n, n, 4))).astype(np.float32)
    x[..., 3] = rng.random((6, n, n))
    x[0, 0, 0] = [0, 0, 0, 0]
    x[0, 0, 1] = [range_, range_, range_, 1]
    x[0, 0, 2] = [np.nextafter(np.float32(range_), np.float32(np.inf)), 0, range_ / 2, 0.5]
    x[0, 1, 0] = [65504.0, 70000.0, 65408.0, 1 / 3]
    x[0, 1, 1] = [1e-30, 2.0**-24, 2.0**-14, 2 / 3]
    x[0, 1, 2] = [range_ * 0.999, range_ * 0.001, 0.0, 0.25]
    return x


def test_registry_is_keyed_by_exactly_the_settings_encodings():
    assert tuple(E.ENCODING_SPECS) == ENCODINGS
    for spec in E.ALL_SPECS.values():
        assert spec.bytes_per_texel in (1, 4, 8, 16)
        assert spec.transfer in ("linear", "gamma2.2", "srgb", "rgbm")
    assert E.MIPLEVEL_SPEC.dxgi_format == 61 and E.MIPLEVEL_SPEC.vk_format == 9
    with pytest.raises(SettingsError):
        E.encoding_spec("bc7")  # bc6h is known since --encoding bc6h (tests/test_bc6h.py)


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_vectorized_encoder_matches_scalar_reference(encoding, rng):
    x = _test_cube(rng)
    got = E.encode_level(x, encoding, 8.0)
    want = np.frombuffer(b"".join(encode_texel(t, encoding, 8.0) for t in x.reshape(-1, 4)), np.uint8)
    assert got.dtype == np.uint8 and got.shape == (6, 6, 6, E.ENCODING_SPECS[encoding].bytes_per_texel)
    np.testing.assert_array_equal(got.reshape(-1), want)


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_encoding_is_deterministic(encoding, rng):
    x = _test_cube(rng)
    assert E.encode_level(x, encoding, 8.0).tobytes() == E.encode_level(x.copy(), encoding, 8.0).tobytes()


def _half_ulp(v: np.ndarray) -> np.ndarray:
    """Spacing of float16 at |v| (subnormal spacing 2**-24 below 2**-14)."""
    a = np.abs(v.astype(np.float64))
    _, e = np.frexp(np.maximum(a, 2.0**-14))
    return np.ldexp(1.0, e - 11)


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_decode_is_within_half_a_step(encoding, rng):
    R = 8.0
    x = _test_cube(rng, n=8, range_=R).astype(np.float64)
    data = E.encode_level(x.astype(np.float32), encoding, R)
    y = E.decode_level(data, encoding, R).astype(np.float64)
    rgb, a = x[..., :3], x[..., 3]
    h = ENCODE_HALF_STEP
    if encoding == "rgba32f":
        np.testing.assert_array_equal(y, x.astype(np.float32))
        return
    if encoding == "rgba16f":
        want = np.clip(x, -E.HALF_MAX, E.HALF_MAX)
        assert np.all(np.abs(y - want) <= h * _half_ulp(want))
        return
    if encoding == "rgb9e5":
        want = np.clip(rgb, 0, E.RGB9E5_MAX)
        # half a mantissa step 2**(E - 15 - 9) of the texel's shared exponent E ...
        exponent = (data.view("<u4")[..., 0] >> 27).astype(np.int64)
        step = np.ldexp(1.0, exponent - 24)
        # ... which is the smallest exponent that holds the largest channel
        _, e = np.frexp(np.maximum(want.max(axis=-1), 2.0**-16))  # max = f 2**e, f in [0.5, 1)
        assert np.all((exponent == e + 15) | (exponent == e + 16))
        assert np.all(np.abs(y[..., :3] - want) <= h * step[..., None] * (1 + RGB9E5_SLACK_REL))
        assert np.all(y[..., 3] == 1)
        return
    if encoding == "r11g11b10f":
        top = np.array([E.R11_MAX, E.R11_MAX, E.R10_MAX])
        want = np.clip(rgb, 0, top)
        # half a mantissa step 2**(e - 15 - M) of each channel's exponent e (subnormal below 2**-14)
        _, e = np.frexp(np.maximum(want, 2.0**-14))  # want = f 2**e, f in [0.5, 1)
        step = np.ldexp(1.0, e - 1 - np.array([6, 6, 5]))
        assert np.all(np.abs(y[..., :3] - want) <= h * step)
        assert np.all(y[..., 3] == 1)
        return
    unit = np.clip(rgb / R, 0, 1)
    got = np.clip(y[..., :3] / R, 0, None)
    if encoding in ("rgb10a2", "rgba8"):
        top = 1023 if encoding == "rgb10a2" else 255
        err = np.abs(got ** (1 / E.GAMMA) - unit ** (1 / E.GAMMA))
        assert err.max() <= h / top + ENCODE_SLACK
    elif encoding == "rgba8-srgb":
        err = np.abs(E.srgb_encode(got) - E.srgb_encode(unit))
        assert err.max() <= h / 255 + ENCODE_SLACK
    elif encoding == "rgbm":
        multiplier = y[..., 3:4]
        assert np.all(np.abs(got - unit) <= h * multiplier / 255 + ENCODE_SLACK)
        # the multiplier is the smallest 1/255 step that holds the largest channel
        peak = np.maximum(unit.max(axis=-1), 1 / 255)
        assert np.all(multiplier[..., 0] >= peak - E.RGBM_CEIL_TOLERANCE / 255 - ENCODE_SLACK)
        assert np.all(multiplier[..., 0] - 1 / 255 < peak)
    if E.ENCODING_SPECS[encoding].alpha_holds_level:
        top = 3 if encoding == "rgb10a2" else 255
        assert np.abs(y[..., 3] - a).max() <= h / top + ENCODE_SLACK


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_every_stored_code_survives_decode_then_encode(encoding, rng):
    """decode(code) re-encodes to the same code: the quantizer and the decode agree at the boundaries."""
    spec = E.ENCODING_SPECS[encoding]
    R = 5.0
    n = 16
    if spec.bytes_per_texel == 4:
        raw = rng.integers(0, 256, size=(6, n, n, 4), dtype=np.uint8)
        if encoding == "rgb9e5":
            words = raw.view("<u4")[..., 0]
            # canonical encodings only: the largest mantissa needs the top bit unless the exponent is 0
            mant = np.stack([(words >> (9 * c)) & 0x1FF for c in range(3)], axis=-1)
            words = np.where(mant.max(axis=-1) >= 256, words, words | (1 << 8) | (1 << 17) | (1 << 26))
            raw = words.astype("<u4").view(np.uint8).reshape(6, n, n, 4)
        if encoding == "r11g11b10f":  # finite codes only: exponent 31 is infinity / NaN
            words = raw.view("<u4")[..., 0]
            for shift, bits in ((0, 6), (11, 6), (22, 5)):
                exponent_bit = 1 << (shift + bits + 4)  # clearing the top exponent bit keeps e <= 15
                words = np.where(((words >> (shift + bits)) & 31) == 31, words & ~np.uint32(exponent_bit), words)
            raw = words.astype("<u4").view(np.uint8).reshape(6, n, n, 4)
        if encoding == "rgbm":
            raw[..., 3] = np.maximum(raw[..., 3], 1)
            raw[..., :3] = np.minimum(raw[..., :3], 255)
            raw[..., 0] = 255  # a full channel makes the stored multiplier the minimal one
        if encoding == "rgba8":
            codes = np.arange(256, dtype=np.uint8)
            raw[0].reshape(-1, 4)[:256] = codes[:, None]
    else:
        x = rng.random((6, n, n, 4)).astype(np.float32) * 3
        raw = E.encode_level(x, encoding, R)
    decoded = E.decode_level(raw, encoding, R)
    np.testing.assert_array_equal(E.encode_level(decoded, encoding, R), raw)


def test_rgb10a2_all_codes_survive():
    codes = np.arange(1024, dtype=np.uint32)
    words = codes | (codes[::-1] << 10) | ((codes * 7 % 1024) << 20) | ((codes % 4) << 30)
    raw = np.zeros((6, 16, 16, 4), np.uint8)
    flat = raw.reshape(-1, 4)
    flat[:1024] = words.astype("<u4").view(np.uint8).reshape(1024, 4)
    decoded = E.decode_level(raw, "rgb10a2", 3.0)
    np.testing.assert_array_equal(E.encode_level(decoded, "rgb10a2", 3.0), raw)


def test_rgb9e5_known_words():
    # 1.0 = 256 * 2**(16 - 15 - 9 + ...) : mantissa 256, exponent 16
    x = np.zeros((6, 1, 1, 4), np.float32)
    x[0, 0, 0, :3] = [1.0, 0.5, 0.0]
    x[1, 0, 0, :3] = [65408.0, 1e9, 0.0]
    word = E.encode_level(x, "rgb9e5", None).view("<u4")[..., 0]
    assert word[0, 0, 0] == 256 | (128 << 9) | (16 << 27)
    assert word[1, 0, 0] == 511 | (511 << 9) | (31 << 27)
    assert word[2, 0, 0] == 0


def test_level_alpha_and_the_separate_cube():
    assert not E.needs_miplevel_cube("rgba16f", 9)
    assert not E.needs_miplevel_cube("rgba8", 14)
    assert [E.needs_miplevel_cube("rgb10a2", m) for m in (1, 2, 3, 4, 5)] == [False, False, True, False, True]
    assert E.needs_miplevel_cube("rgb9e5", 2) and E.needs_miplevel_cube("rgbm", 9)
    assert not E.needs_miplevel_cube("rgbm", 1)
    levels = E.miplevel_levels([8, 4, 2, 1], 4)
    assert [lv.shape for lv in levels] == [(6, 8, 8, 1), (6, 4, 4, 1), (6, 2, 2, 1), (6, 1, 1, 1)]
    assert [lv[0, 0, 0, 0] for lv in levels] == [np.float32(v) for v in (0.0, 1 / 3, 2 / 3, 1.0)]
    # 2-bit alpha is exact for M = 4
    chain = [np.concatenate([np.ones((6, n, n, 3), np.float32), lv], axis=-1) for n, lv in zip([8, 4, 2, 1], levels)]
    enc = E.encode_chain(chain, "rgb10a2", 1.0)
    assert enc.miplevel is None
    for m, level in enumerate(enc.levels):
        assert np.all(E.decode_level(level, "rgb10a2", 1.0)[..., 3] == np.float32(m / 3))
    # M = 3: alpha is 1, the level goes to the R8 cube, 0 / 128 / 255
    chain3 = [
        np.concatenate([np.ones((6, n, n, 3), np.float32), lv], axis=-1)
        for n, lv in zip([4, 2, 1], E.miplevel_levels([4, 2, 1], 3))
    ]
    enc3 = E.encode_chain(chain3, "rgb10a2", 1.0)
    assert all(np.all(E.decode_level(lv, "rgb10a2", 1.0)[..., 3] == 1) for lv in enc3.levels)
    assert [int(lv[0, 0, 0, 0]) for lv in enc3.miplevel] == [0, 128, 255]


def _chain(rng, n=16, count=5, sun=200.0):
    levels = []
    for m in range(count):
        size = max(n >> m, 1)
        x = (rng.pareto(1.5, size=(6, size, size, 4)) * 0.5).astype(np.float32)  # heavy tail: a clipped few
        x[2, 0, 0, :3] = sun / (1 + m)  # a bright spot that filtering spreads out
        x[..., 3] = m / (count - 1)
        levels.append(x)
    return levels


def _clipped_energy(levels, r):
    energy = clipped = 0.0
    for lv in levels:
        omega = texel_solid_angles(lv.shape[1])
        rgb = lv[..., :3].astype(np.float64)
        energy += np.einsum("fjic,ji->", np.maximum(rgb, 0), omega)
        clipped += np.einsum("fjic,ji->", np.maximum(rgb - r, 0), omega)
    return clipped / energy


def _naive_quantile(values, weights, q):
    """Weighted quantile the slow way: the smallest value whose cumulative weight reaches q."""
    pairs = sorted(zip(values.tolist(), weights.tolist()))
    total, running = sum(w for _, w in pairs), 0.0
    for v, w in pairs:
        running += w
        if running >= q * total:
            return v
    return pairs[-1][0]


def _naive_level_error(level, encoding, r):
    """(median, p99) of the decode error of one level by the definition in encode.py's docstring."""
    f = level[..., :3].astype(np.float64)
    d = E.decode_level(E.encode_level(level, encoding, r), encoding, r)[..., :3].astype(np.float64)
    omega = np.broadcast_to(texel_solid_angles(level.shape[1]), level.shape[:3])
    brightness = f.max(axis=-1)
    floor = E.ERROR_FLOOR * (brightness * omega).sum() / omega.sum()
    err = np.abs(d - f).max(axis=-1) / np.maximum(brightness, floor)
    return [_naive_quantile(err.reshape(-1), omega.reshape(-1), q) for q in (0.5, 0.99)]


@pytest.mark.parametrize("encoding", SCALED)
def test_decode_errors_follow_their_definition(encoding, rng):
    levels = _chain(rng, n=8, count=4)
    r = 6.0
    errors = E.decode_errors(levels, [E.encode_level(lv, encoding, r) for lv in levels], encoding, r)
    for m, (level, got) in enumerate(zip(levels, errors)):
        median, p99 = _naive_level_error(level, encoding, r)
        assert got.level == m
        # the reference decodes to float32 (decode_level): |d - f| differs by float32 rounding of d
        assert got.median == pytest.approx(median, abs=1e-6) and got.p99 == pytest.approx(p99, abs=1e-6)


@pytest.mark.parametrize("encoding", SCALED)
def test_auto_range_minimizes_the_stated_objective(encoding, rng):
    """R is a ladder value; its objective (the worst level's weighted 99th percentile of the decode
    error) is within the slack of the best ladder value's, and no larger R within it was passed over."""
    levels = _chain(rng)
    info = E.choose_range(levels, encoding)
    mantissa = info.range / 10 ** math.floor(math.log10(info.range))
    assert any(math.isclose(mantissa, m) for m in E.RANGE_LADDER)
    assert info.method == "auto"
    samples = E._Samples(levels)
    spec = E.ENCODING_SPECS[encoding]
    peak = max(float(lv[..., :3].max()) for lv in levels)
    every = {c: samples.objective(spec, c) for c in E._ladder(samples.level_median_brightness(), peak)}
    assert info.objective == every[info.range]
    assert info.objective <= min(every.values()) * (1 + E.AUTO_OBJECTIVE_SLACK) * (1 + 1e-12)
    # brute force over the whole ladder gives the same R (the coarse-then-fine search misses nothing here)
    best = min(every.values())
    assert info.range == max(c for c, v in every.items() if v <= best * (1 + E.AUTO_OBJECTIVE_SLACK))
    energy, clipped, texels, clipped_texels, _ = E._clip_stats(levels, info.range)
    assert info.clipped_energy_fraction == pytest.approx(_clipped_energy(levels, info.range), rel=1e-6, abs=1e-12)
    assert info.clipped_texel_fraction == clipped_texels / texels


def test_a_small_sun_clips_in_the_sharp_levels_to_buy_precision(rng):
    """One texel of 2000 in the sharpest level only (a sun the blur spreads out): auto clips it,
    and every level's median decode error is smaller than with an R that keeps the sun."""
    levels = []
    for m in range(5):
        n = 32 >> m
        x = (0.2 + rng.random((6, n, n, 4))).astype(np.float32)
        x[..., 3] = m / 4
        levels.append(x)
    levels[0][4, 16, 16, :3] = 2000.0
    levels[1][4, 8, 8, :3] = 2000.0 / 4**2
    info = E.choose_range(levels, "rgba8")
    keep = E.choose_range(levels, "rgba8", 2000.0)
    assert info.range < 10 and info.clipped_energy_fraction > 0.05 and keep.clipped_energy_fraction == 0.0
    auto = E.encode_chain(levels, "rgba8")
    kept = E.encode_chain(levels, "rgba8", 2000.0)
    assert all(a.median < k.median / 4 for a, k in zip(auto.errors, kept.errors))
    assert max(e.median for e in auto.errors) < E.MEDIAN_ERROR_WARNING < min(e.median for e in kept.errors)


def test_an_explicit_range_that_clips_nearly_everything_is_refused(rng):
    levels = _chain(rng)
    with pytest.raises(
        SettingsError,
        match=r"--range 1e-30 clips 100% of the chain's texels and 100% of its "
        r"energy: the rgba8 levels would be flat at R; pass a larger --range",
    ):
        E.choose_range(levels, "rgba8", 1e-30)
    info = E.choose_range(levels, "rgba8", 0.3)  # clips most, but not 90% of the texels: allowed (and warned of)
    assert info.method == "given" and info.clipped_texel_fraction < E.REFUSED_CLIP_FRACTION


def test_auto_range_is_stable_under_tiny_changes(rng):
    levels = _chain(rng)
    wobbled = [lv * np.float32(1 + 1e-5) for lv in levels]
    assert E.choose_range(levels, "rgba8").range == E.choose_range(wobbled, "rgba8").range


def test_explicit_and_float_ranges(rng):
    levels = _chain(rng)
    info = E.choose_range(levels, "rgba8", 4.0)
    assert info.range == 4.0 and info.clipped_energy_fraction > 0
    info16 = E.choose_range(levels, "rgba16f")
    assert info16 == E.RangeInfo(1.0, 0.0, 0.0)
    with pytest.raises(SettingsError):
        E.choose_range(levels, "rgba16f", 8.0)
    assert E.choose_range([np.zeros((6, 2, 2, 4), np.float32)], "rgbm").range == 1.0


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_decode_expressions_agree_with_decode_level(encoding, rng):
    R = 6.0
    expr = E.decode_expressions(encoding, R)
    assert set(expr) == {"math", "hlsl", "glsl"}
    x = _test_cube(rng, n=3, range_=R)
    data = E.encode_level(x, encoding, R)
    s = E.stored_values(data, encoding).astype(np.float64)
    if E.ENCODING_SPECS[encoding].transfer == "srgb":
        s[..., :3] = E.srgb_decode(s[..., :3])  # what the sampler does
    # evaluate the GLSL expression with numpy stand-ins for its few built-ins
    code = expr["glsl"].replace("s.rgb", "s[..., :3]").replace("s.a", "s[..., 3:4]").replace("vec3", "float")
    got = eval(code, {"pow": np.power, "float": float, "s": s})
    want = E.decode_level(data, encoding, R)[..., :3]
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7)


def test_encode_rejects_bad_input():
    with pytest.raises(ValueError):
        E.encode_level(np.full((6, 2, 2, 4), np.nan, np.float32), "rgba8", 1.0)
    with pytest.raises(ValueError):
        E.encode_level(np.zeros((5, 2, 2, 4), np.float32), "rgba8", 1.0)
    with pytest.raises(ValueError):
        E.encode_level(np.zeros((6, 2, 2, 4), np.float32), "rgba8", None)


def test_rgb_input_means_alpha_zero(rng):
    rgb = rng.random((6, 4, 4, 3)).astype(np.float32)
    rgba = np.concatenate([rgb, np.zeros((6, 4, 4, 1), np.float32)], axis=-1)
    for encoding in ENCODINGS:
        assert E.encode_level(rgb, encoding, 2.0).tobytes() == E.encode_level(rgba, encoding, 2.0).tobytes()


def test_float_formats_report_what_they_clip():
    x = np.ones((6, 2, 2, 4), np.float32)
    x[0, 0, 0, 0] = 1e5  # above both the half and the shared-exponent maximum
    for encoding in ("rgba16f", "rgb9e5"):
        info = E.choose_range([x], encoding)
        assert info.range == 1.0 and info.clipped_texel_fraction == 1 / 24 and info.clipped_energy_fraction > 0
    assert E.choose_range([x], "rgba32f").clipped_texel_fraction == 0
