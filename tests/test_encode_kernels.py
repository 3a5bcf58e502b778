"""The numba encoders (cubebake/kernels/encode.py) against the float64 numpy path they replaced
(tests/numpy_encode.py): the same bytes for every encoding, the same clip statistics, auto range
and decode errors, on random data with the edge values (zeros of both signs, float32 subnormals,
values at and around R and the formats' maxima, huge values, exact rounding ties, the float32
neighbours of every UNORM threshold), at any thread count."""

from __future__ import annotations

import numba
import numpy as np
import numpy_encode as N
import pytest

from cubebake import encode as E
from cubebake.settings import ENCODINGS

OLD = [e for e in ENCODINGS if e != "r11g11b10f"]  # the encodings the numpy path had
SCALED = [e for e in OLD if E.ENCODING_SPECS[e].scaled]


def _cube(values: np.ndarray) -> np.ndarray:
    """Values (k, 4) float32 as a cube (6, n, n, 4), padded with ones."""
    n = int(np.ceil(np.sqrt(len(values) / 6)))
    out = np.ones((6 * n * n, 4), np.float32)
    out[: len(values)] = values
    return out.reshape(6, n, n, 4)


def _edge_values(rng, range_: float) -> np.ndarray:
    """Channel values that sit on the encoders' decisions, as float32."""
    f32 = np.float32
    tiny = np.array([0.0, -0.0, 1e-45, 1.4e-45, 2.0**-149, 2.0**-126, 2.0**-127, 2.0**-24, 2.0**-25, 2.0**-14], f32)
    tops = [range_, E.HALF_MAX, E.RGB9E5_MAX, E.R11_MAX, E.R10_MAX, 65520.0, 1.0, 0.5]
    around = np.concatenate(
        [[np.nextafter(f32(v), f32(-np.inf)), f32(v), np.nextafter(f32(v), f32(np.inf))] for v in tops]
    )
    huge = np.array([1e30, np.finfo(f32).max, 3.0e38, 7e4, 1e5, -1.0, -1e30, -65504.0, -70000.0], f32)
    # float16 ties: a 10-bit mantissa plus exactly half a step (the 13 low float32 bits 0x1000)
    bits = (rng.integers(103, 143, 400).astype(np.uint32) << 23) | (
        rng.integers(0, 1 << 10, 400).astype(np.uint32) << 13
    )
    ties = (bits | np.uint32(0x1000)).view(f32)
    # rgb9e5 / UNORM ties: k + 1/2 steps
    unorm = np.concatenate([(np.arange(256) + 0.5) / 255, (np.arange(1024) + 0.5) / 1023]).astype(f32) * f32(range_)
    e5 = (np.arange(512) + 0.5).astype(f32) * f32(2.0**-8)
    return np.concatenate([tiny, around, huge, ties, unorm, e5])


def _inputs(rng, range_: float) -> np.ndarray:
    """(6, n, n, 4) float32: random log-uniform values over 1e-8 .. 1e6, the edge values in every
    channel position, random alpha with its own edges."""
    edges = _edge_values(rng, range_)
    k = len(edges)
    rgb = [np.roll(edges, s) for s in (0, k // 3, 2 * k // 3)]
    shuffled = [rng.permutation(edges) for _ in range(3)]
    alpha = rng.choice(np.array([0, 1, 0.5, 1 / 3, 2 / 3, 1 / 6, 1 / 510, 0.25, -0.0, 2.0], np.float32), 2 * k)
    block = np.stack([np.concatenate([a, b]) for a, b in zip(rgb, shuffled)] + [alpha], axis=-1)
    random = np.exp(rng.uniform(np.log(1e-8), np.log(1e6), (4000, 4))).astype(np.float32)
    random[:, 3] = rng.random(4000)
    return _cube(np.concatenate([block, random]).astype(np.float32))


@pytest.mark.parametrize("range_", [8.0, 30.0, 1e-3, 2.0e4])
@pytest.mark.parametrize("encoding", OLD)
def test_kernel_bytes_are_the_numpy_bytes(encoding, range_, rng):
    x = _inputs(rng, range_)
    np.testing.assert_array_equal(E.encode_level(x, encoding, range_), N.encode_level(x, encoding, range_))
    rgb = np.ascontiguousarray(x[..., :3])  # RGB input: alpha 0
    np.testing.assert_array_equal(E.encode_level(rgb, encoding, range_), N.encode_level(rgb, encoding, range_))


@pytest.mark.parametrize("encoding", ["rgb10a2", "rgba8", "rgba8-srgb", "rgbm"])
def test_every_unorm_threshold_from_both_sides(encoding):
    """The float32 values next to every code boundary of the transfer (R = 1 and R = 3)."""
    table = E._Tables.get()["thresholds"]
    row = {"rgb10a2": 0, "rgba8": 1, "rgba8-srgb": 2, "rgbm": 1}[encoding]
    edges = table[row][np.isfinite(table[row])]
    for range_ in (1.0, 3.0):
        centre = (edges * range_).astype(np.float32)
        near = np.concatenate([centre] + [centre.view(np.int32) + d for d in (-2, -1, 1, 2)]).astype(np.int32)
        values = np.maximum(near, 0).view(np.float32)
        x = _cube(np.stack([values, np.roll(values, 1), np.roll(values, 2), np.ones_like(values)], axis=-1))
        np.testing.assert_array_equal(E.encode_level(x, encoding, range_), N.encode_level(x, encoding, range_))


def test_thresholds_are_where_numpys_code_changes():
    """Each threshold t_k: numpy's code at t_k is at least k, at the float64 below it less than k."""
    t = E._Tables.get()["thresholds"]
    below = np.nextafter
    for row, transfer, bits in (
        (0, lambda x: np.power(x, 1 / E.GAMMA), 10),
        (1, lambda x: np.power(x, 1 / E.GAMMA), 8),
        (2, E.srgb_encode, 8),
    ):
        k = np.arange(1, 1 << bits)
        edges = t[row][: len(k)]
        assert np.all(np.diff(edges) > 0)
        assert np.all(E._unorm(transfer(edges), bits) >= k)
        assert np.all(E._unorm(transfer(below(edges, -np.inf)), bits) < k)


def test_half_conversion_matches_numpy_on_random_bit_patterns(rng):
    """float32 -> float16 round to nearest even (and the clip to +-65504) on 600k random float32
    bit patterns over every exponent near the half range, plus every exact tie among them."""
    bits = rng.integers(0, 1 << 32, 300_000, dtype=np.uint64).astype(np.uint32)
    exponent = rng.integers(90, 145, 300_000).astype(np.uint32)
    bits = (bits & np.uint32(0x807FFFFF)) | (exponent << 23)
    ties = (bits & np.uint32(0xFFFFE000)) | np.uint32(0x1000)
    values = np.concatenate([bits, ties]).view(np.float32)
    x = _cube(np.stack([values, np.roll(values, 7), np.roll(values, 13), np.roll(values, 29)], axis=-1))
    got = E.encode_level(x, "rgba16f", None).view("<u2")
    want = np.clip(x.astype(np.float64), -E.HALF_MAX, E.HALF_MAX).astype("<f2").view("<u2")
    np.testing.assert_array_equal(got, want)


def _chain(rng, sizes=(32, 16, 8, 4, 2, 1), sun: float = 5e3) -> list[np.ndarray]:
    levels = []
    for m, n in enumerate(sizes):
        level = np.exp(rng.normal(0.0, 1.5, (6, n, n, 4))).astype(np.float32)
        level[2, : max(1, n // 8), : max(1, n // 8), :3] = sun / (m + 1)  # a sun that clips
        level[..., 3] = m / (len(sizes) - 1)
        levels.append(level)
    return levels


def _same_chain(a: E.EncodedChain, b: E.EncodedChain) -> None:
    assert a.range_info == b.range_info  # the dataclasses: every float exactly
    assert a.errors == b.errors
    for p, q in zip(a.levels, b.levels, strict=True):
        np.testing.assert_array_equal(p, q)
    assert (a.miplevel is None) == (b.miplevel is None)
    for p, q in zip(a.miplevel or [], b.miplevel or [], strict=True):
        np.testing.assert_array_equal(p, q)


@pytest.mark.parametrize("encoding", OLD)
def test_chain_statistics_and_errors_are_the_numpy_ones(encoding, rng, monkeypatch):
    """encode_chain: R, what it clips, the objective and the per-level decode errors exactly, with
    the sample counts lowered so that levels are sampled every k-th texel too."""
    chain = _chain(rng)
    _same_chain(E.encode_chain(chain, encoding), N.encode_chain(chain, encoding))
    for module in (E, N):
        monkeypatch.setattr(module, "REPORT_SAMPLES", 1000)
        monkeypatch.setattr(module, "ERROR_SAMPLES", 300)
    _same_chain(E.encode_chain(chain, encoding), N.encode_chain(chain, encoding))
    if encoding in SCALED:
        _same_chain(E.encode_chain(chain, encoding, 40.0), N.encode_chain(chain, encoding, 40.0))
        three = chain[:3]  # rgb10a2 with the separate cube (alpha forced to 1)
        _same_chain(E.encode_chain(three, encoding), N.encode_chain(three, encoding))


def test_fused_errors_equal_decode_errors(rng):
    """The errors measured while encoding are decode_errors of the bytes (numpy decode)."""
    chain = _chain(rng)
    for encoding in SCALED:
        encoded = E.encode_chain(chain, encoding)
        assert encoded.errors == E.decode_errors(chain, encoded.levels, encoding, encoded.range_info.range)


def test_the_same_bytes_at_any_thread_count(rng):
    chain = _chain(rng, sizes=(64, 32, 16, 8, 4, 2, 1))
    results = {}
    for threads in (1, numba.config.NUMBA_NUM_THREADS):
        numba.set_num_threads(threads)
        try:
            results[threads] = {e: E.encode_chain(chain, e) for e in ("rgb10a2", "rgbm", "rgba16f", "r11g11b10f")}
        finally:
            numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    one, many = results.values()
    for encoding in one:
        _same_chain(one[encoding], many[encoding])


def test_weighted_quantiles_fast_order_is_the_stable_sort(rng):
    values = rng.random(5000).astype(np.float32)
    values[::3] = values[1::3][: len(values[::3])]  # ties
    values[::11] = 0.0
    weights = rng.random(5000)
    qs = (0.01, 0.5, 0.99, 1.0)
    for v in (values, values - np.float32(0.5)):  # the fast path, and the stable argsort (negatives)
        order = np.argsort(v, kind="stable")
        cumulative = np.cumsum(weights[order])
        picks = np.minimum(np.searchsorted(cumulative, np.asarray(qs) * cumulative[-1]), len(order) - 1)
        assert E.weighted_quantiles(v, weights, qs) == [float(w) for w in v[order[picks]]]


def test_the_kernels_constants_are_the_encodings():
    from cubebake.kernels import encode as K

    for name in ("HALF_MAX", "RGB9E5_MAX", "R11_MAX", "R10_MAX", "RGBM_CEIL_TOLERANCE"):
        assert getattr(K, name) == getattr(E, name), name
    per_texel = [name for name in E.ALL_SPECS if name not in E.BLOCK_SPECS]  # bc6h has its own encoder
    assert {E._kernel_code(name) for name in per_texel} == set(range(len(per_texel)))
