"""The float64 numpy texel encoders cubebake used before its numba kernels (cubebake/encode.py
at commit 91cc2c9), kept verbatim but for its imports as the reference the kernels must match bit for bit: bytes,
clip statistics, the auto range and the decode errors (tests/test_encode_kernels.py).

Only the encoding and the statistics live here; the specs, the decoders, the ladder and the
quantiles are cubebake.encode's (unchanged by the kernels).
"""

from __future__ import annotations

import math

import numpy as np

from cubebake.encode import (
    AUTO_COARSE_STEP,
    AUTO_OBJECTIVE_SLACK,
    ENCODING_SPECS,
    ERROR_FLOOR,
    ERROR_QUANTILES,
    ERROR_SAMPLES,
    GAMMA,
    HALF_MAX,
    REFUSED_CLIP_FRACTION,
    REPORT_SAMPLES,
    RGB9E5_MAX,
    RGBM_CEIL_TOLERANCE,
    EncodedChain,
    EncodingSpec,
    LevelError,
    RangeInfo,
    _check_range,
    _ladder,
    encoding_spec,
    miplevel_levels,
    needs_miplevel_cube,
    relative_errors,
    srgb_decode,
    srgb_encode,
    weighted_quantiles,
)
from cubebake.errors import SettingsError

_RGB9E5_N, _RGB9E5_B = 9, 15


def _unorm(x: np.ndarray, bits: int) -> np.ndarray:
    """Round-to-nearest UNORM quantization of x (clipped to [0, 1]) to ``bits`` bits: uint32 codes."""
    top = (1 << bits) - 1
    return np.floor(np.clip(x, 0.0, 1.0) * top + 0.5).astype(np.uint32)


# ---------------------------------------------------------------------------------------------
# Per-face encoders: (n, n, 4) float64 -> (n, n, B) uint8; decoders the reverse.


def _encode_face(x: np.ndarray, spec: EncodingSpec, range_: float) -> np.ndarray:
    n0, n1 = x.shape[:2]
    name = spec.name
    if name == "r8":
        return _unorm(x[..., :1], 8).astype(np.uint8)
    rgb, alpha = x[..., :3], x[..., 3]
    if name == "rgba16f":
        return np.clip(x, -HALF_MAX, HALF_MAX).astype("<f2").view(np.uint8).reshape(n0, n1, 8)
    if name == "rgba32f":
        return x.astype("<f4").view(np.uint8).reshape(n0, n1, 16)
    if name == "rgb9e5":
        return _pack_u32(_rgb9e5_encode(rgb))
    scaled = np.clip(rgb / range_, 0.0, 1.0)
    if name == "rgb10a2":
        q = _unorm(np.power(scaled, 1.0 / GAMMA), 10)
        a = _unorm(alpha, 2)
        return _pack_u32(q[..., 0] | (q[..., 1] << 10) | (q[..., 2] << 20) | (a << 30))
    if name == "rgba8":
        q = _unorm(np.power(scaled, 1.0 / GAMMA), 8)
        return np.concatenate([q, _unorm(alpha, 8)[..., None]], axis=-1).astype(np.uint8)
    if name == "rgba8-srgb":
        q = _unorm(srgb_encode(scaled), 8)
        return np.concatenate([q, _unorm(alpha, 8)[..., None]], axis=-1).astype(np.uint8)
    if name == "rgbm":
        peak = np.maximum(scaled.max(axis=-1), 1.0 / 255.0)
        m8 = np.clip(np.ceil(peak * 255.0 - RGBM_CEIL_TOLERANCE), 1, 255)
        q = _unorm(scaled / (m8[..., None] / 255.0), 8)
        return np.concatenate([q, m8.astype(np.uint32)[..., None]], axis=-1).astype(np.uint8)
    raise AssertionError(name)


def _decode_face(data: np.ndarray, spec: EncodingSpec, range_: float) -> np.ndarray:
    n0, n1 = data.shape[:2]
    name = spec.name
    raw = np.ascontiguousarray(data)
    if name == "rgba16f":
        return raw.view("<f2").reshape(n0, n1, 4).astype(np.float64)
    if name == "rgba32f":
        return raw.view("<f4").reshape(n0, n1, 4).astype(np.float64)
    if name == "r8":
        return raw.astype(np.float64) / 255.0
    out = np.empty((n0, n1, 4), dtype=np.float64)
    if name == "rgb9e5":
        word = raw.view("<u4").reshape(n0, n1)
        exponent = (word >> 27).astype(np.int64)
        scale = np.ldexp(1.0, exponent - _RGB9E5_B - _RGB9E5_N)
        for c in range(3):
            out[..., c] = ((word >> (9 * c)) & 0x1FF) * scale
        out[..., 3] = 1.0
        return out
    if name == "rgb10a2":
        word = raw.view("<u4").reshape(n0, n1)
        for c in range(3):
            out[..., c] = range_ * np.power(((word >> (10 * c)) & 0x3FF) / 1023.0, GAMMA)
        out[..., 3] = (word >> 30) / 3.0
        return out
    v = raw.astype(np.float64) / 255.0
    if name == "rgba8":
        out[..., :3] = range_ * np.power(v[..., :3], GAMMA)
    elif name == "rgba8-srgb":
        out[..., :3] = range_ * srgb_decode(v[..., :3])
    elif name == "rgbm":
        out[..., :3] = range_ * v[..., :3] * v[..., 3:4]
    else:
        raise AssertionError(name)
    out[..., 3] = v[..., 3]
    return out


def _pack_u32(word: np.ndarray) -> np.ndarray:
    """uint32 words (n, n) -> their little-endian bytes (n, n, 4) uint8."""
    word = np.ascontiguousarray(word.astype("<u4"))
    return word.view(np.uint8).reshape(word.shape + (4,))


def _rgb9e5_encode(rgb: np.ndarray) -> np.ndarray:
    """EXT_texture_shared_exponent encode of float64 rgb (n, n, 3): packed uint32 words (n, n).

    rc = clamp(c, 0, sharedexp_max); exp_p = max(-B - 1, floor(log2(max_c))) + 1 + B;
    max_s = floor(max_c / 2**(exp_p - B - N) + 0.5); exp = exp_p + (max_s == 2**N);
    c_s = floor(rc / 2**(exp - B - N) + 0.5). floor(log2) is taken exactly from frexp.
    """
    n_bits, bias = _RGB9E5_N, _RGB9E5_B
    rc = np.clip(rgb, 0.0, RGB9E5_MAX)
    max_c = rc.max(axis=-1)
    _, e = np.frexp(max_c)  # max_c = f 2**e, f in [0.5, 1): floor(log2 max_c) = e - 1
    floor_log2 = np.where(max_c > 0.0, e.astype(np.int64) - 1, -bias - 1)
    exp_p = np.maximum(-bias - 1, floor_log2) + 1 + bias
    max_s = np.floor(max_c / np.ldexp(1.0, exp_p - bias - n_bits) + 0.5)
    exp_shared = np.where(max_s >= (1 << n_bits), exp_p + 1, exp_p)
    scale = np.ldexp(1.0, exp_shared - bias - n_bits)
    mant = np.floor(rc / scale[..., None] + 0.5).astype(np.uint32)
    return mant[..., 0] | (mant[..., 1] << 9) | (mant[..., 2] << 18) | (exp_shared.astype(np.uint32) << 27)


def encode_level(rgba: np.ndarray, encoding: str, range_: float | None) -> np.ndarray:
    """Encode one level: (6, n, n, 4) (or 3) float32 linear -> (6, n, n, B) uint8 little-endian texels.

    range_ : R for the scaled encodings (rgb10a2, rgba8, rgba8-srgb, rgbm), ignored (None or any)
        for the float ones. Values above R (or above the format's largest value) are clipped.
    For "r8" pass (6, n, n, 1) values in [0, 1].
    The alpha channel is quantized as given; :func:`encode_chain` sets it for a whole chain.
    Raises ValueError for non-finite input or a wrong shape.
    """
    spec = encoding_spec(encoding)
    rgba = np.asarray(rgba)
    channels = 1 if spec.name == "r8" else None
    if (
        rgba.ndim != 4
        or rgba.shape[0] != 6
        or rgba.shape[1] != rgba.shape[2]
        or (rgba.shape[3] not in ((1,) if channels else (3, 4)))
    ):
        raise ValueError(f"expected a cube (6, n, n, {'1' if channels else '3 or 4'}), got shape {rgba.shape}")
    if not np.all(np.isfinite(rgba)):
        raise ValueError("cannot encode NaN or infinite values")
    r = _check_range(spec, range_)
    n = rgba.shape[1]
    out = np.empty((6, n, n, spec.bytes_per_texel), dtype=np.uint8)
    for f in range(6):
        x = rgba[f].astype(np.float64)
        if x.shape[-1] == 3:
            x = np.concatenate([x, np.zeros(x.shape[:2] + (1,))], axis=-1)
        out[f] = _encode_face(x, spec, r)
    return out


def _clip_stats(levels: list[np.ndarray], limit: float) -> tuple[float, float, int, int, float]:
    """(energy, clipped energy, texels, clipped texels, max) of the RGB of a chain for a clip limit.

    Channel planes one at a time (a reduction over the last axis of 3 or 4 is several times
    slower in numpy), float32 differences, float64 sums over the solid angles."""
    from cubebake.cubemap import texel_solid_angles

    energy = clipped = 0.0
    texels = clipped_texels = 0
    peak = 0.0
    limit32 = np.float32(min(limit, float(np.finfo(np.float32).max)))
    for level in levels:
        n = level.shape[1]
        omega = texel_solid_angles(n)
        for f in range(6):
            over_any = np.zeros((n, n), bool)
            for c in range(3):
                plane = level[f, :, :, c]
                energy += float(np.einsum("ji,ji->", np.maximum(plane, 0), omega))
                clipped += float(np.einsum("ji,ji->", np.maximum(plane - limit32, 0), omega))
                over_any |= plane > limit32
                peak = max(peak, float(plane.max(initial=0.0)))
            texels += n * n
            clipped_texels += int(np.count_nonzero(over_any))
    return energy, clipped, texels, clipped_texels, peak


def _floor(level: np.ndarray, omega: np.ndarray) -> float:
    """ERROR_FLOOR x the solid-angle-weighted mean of max_c f_c of a level (a positive number)."""
    brightness = np.maximum(np.maximum(level[..., 0], level[..., 1]), level[..., 2])  # (6, n, n)
    mean = float(np.einsum("fji,ji->", brightness, omega) / (6.0 * omega.sum()))
    return ERROR_FLOOR * mean if mean > 0 else ERROR_FLOOR


def decode_errors(
    levels: list[np.ndarray], encoded: list[np.ndarray], encoding: str, range_: float
) -> list[LevelError]:
    """:class:`LevelError` of every level: ``levels`` the float chain (M arrays (6, n, n, 3 or 4)
    float32), ``encoded`` the same levels encoded (:func:`encode_level`), over all their texels
    (levels of more than REPORT_SAMPLES texels: over every k-th, see :func:`_sample`)."""
    spec = encoding_spec(encoding)
    out = []
    for m, (level, data) in enumerate(zip(levels, encoded)):
        pick, weights, floor = _sample(level, REPORT_SAMPLES)
        reference = level.reshape(-1, level.shape[-1])[pick]
        decoded = _decode_face(data.reshape(-1, 1, data.shape[-1])[pick], spec, range_)[:, 0]
        r = relative_errors(reference, decoded, floor).astype(np.float32)
        median, p99 = weighted_quantiles(r, weights, ERROR_QUANTILES)
        out.append(LevelError(m, median, p99))
    return out


def _sample(level: np.ndarray, wanted: int) -> tuple[np.ndarray, np.ndarray, float]:
    """(flat texel indices, their solid angles, the level's floor) of the texels of a level
    (6, n, n, C) that the decode error is measured on: all of them, or every k-th when there are
    more than ``wanted``, k coprime with n so that the samples do not line up with the grid."""
    from cubebake.cubemap import texel_solid_angles

    n = level.shape[1]
    omega = texel_solid_angles(n)
    count = 6 * n * n
    step = max(1, -(-count // wanted))
    while math.gcd(step, n) != 1:
        step += 1
    pick = np.arange(0, count, step)
    return pick, omega.reshape(-1)[pick % (n * n)], _floor(level, omega)


class _Samples:
    """The texels of a chain on which the auto range's objective is evaluated: per level at most
    ERROR_SAMPLES texels (every k-th, :func:`_stride`), their float RGBA, solid angles and floors."""

    def __init__(self, levels: list[np.ndarray]):
        texels, weights, floors, self.bounds = [], [], [], [0]
        for level in levels:
            pick, omega, floor = _sample(level, ERROR_SAMPLES)
            rgba = np.zeros((len(pick), 4), np.float64)
            rgba[:, :3] = level.reshape(-1, level.shape[-1])[pick, :3]
            texels.append(rgba)
            weights.append(omega)
            floors.append(np.full(len(pick), floor))
            self.bounds.append(self.bounds[-1] + len(pick))
        self.rgba = np.concatenate(texels)[:, None, :]  # a (T, 1, 4) "face" for the per-face coders
        self.weights = np.concatenate(weights)
        self.floors = np.concatenate(floors)

    def level_median_brightness(self) -> float:
        """The largest weighted median over the levels of max_c f_c of the sampled texels."""
        brightness = self.rgba[:, 0, :3].max(axis=-1)
        return max(
            weighted_quantiles(brightness[a:b], self.weights[a:b], (0.5,))[0]
            for a, b in zip(self.bounds[:-1], self.bounds[1:])
        )

    def objective(self, spec: EncodingSpec, range_: float) -> float:
        """J(R): the largest over levels of the weighted 99th percentile of r on the samples."""
        decoded = _decode_face(_encode_face(self.rgba, spec, range_), spec, range_)
        r = relative_errors(self.rgba[:, 0], decoded[:, 0], self.floors).astype(np.float32)
        return max(
            weighted_quantiles(r[a:b], self.weights[a:b], (0.99,))[0] for a, b in zip(self.bounds[:-1], self.bounds[1:])
        )


def choose_range(levels: list[np.ndarray], encoding: str, range_: float | None = None) -> RangeInfo:
    """The range R for encoding the chain ``levels`` (M arrays (6, n, n, 3 or 4) float32).

    range_ : None for auto (the objective of the module docstring), or an explicit R for the
        scaled encodings (a SettingsError when it clips REFUSED_CLIP_FRACTION of the texels).
    The float encodings always use R = 1; an explicit range for them is a SettingsError.
    """
    spec = encoding_spec(encoding)
    if not levels:
        raise ValueError("empty chain")
    if not spec.scaled:
        if range_ is not None and range_ != 1.0:
            raise SettingsError(
                f"--range {range_:g} does not apply to the float encoding {spec.name}",
                fix="drop --range or use a scaled encoding (rgb10a2, rgba8, rgba8-srgb, rgbm)",
            )
        limit = {"rgba16f": HALF_MAX, "rgb9e5": RGB9E5_MAX}.get(spec.name, float(np.finfo(np.float32).max))
        energy, clipped, texels, clipped_texels, _ = _clip_stats(levels, limit)
        return RangeInfo(1.0, clipped_texels / texels, clipped / energy if energy > 0 else 0.0)
    samples = _Samples(levels)
    if range_ is not None:
        if not (math.isfinite(range_) and range_ > 0):
            raise SettingsError(f"--range must be a positive number, got {range_!r}")
        r, method = float(range_), "given"
        energy, clipped, texels, clipped_texels, _ = _clip_stats(levels, r)
        if clipped_texels >= REFUSED_CLIP_FRACTION * texels:
            raise SettingsError(
                f"--range {r:g} clips {100 * clipped_texels / texels:.0f}% of the chain's texels and "
                f"{100 * (clipped / energy if energy > 0 else 0):.0f}% of its energy: the {encoding} levels would be "
                "flat at R",
                fix="pass a larger --range, or --range auto to let cubebake choose it",
            )
    else:
        method = "auto"
        _, _, _, _, peak = _clip_stats(levels, math.inf)
        if peak <= 0.0:
            r = 1.0
        else:
            low = min(max(samples.level_median_brightness(), peak * 1e-12), peak)
            candidates = _ladder(low, peak)
            # every AUTO_COARSE_STEP-th ladder value, then every one around the best of those
            # (J falls while R clips less and rises as the steps coarsen: one valley)
            values = {
                k: samples.objective(spec, candidates[k])
                for k in sorted({*range(0, len(candidates), AUTO_COARSE_STEP), len(candidates) - 1})
            }
            coarse = min(values, key=lambda k: (values[k], -k))
            for k in range(max(0, coarse - AUTO_COARSE_STEP + 1), min(len(candidates), coarse + AUTO_COARSE_STEP)):
                if k not in values:
                    values[k] = samples.objective(spec, candidates[k])
            best = min(values.values())
            r = candidates[max(k for k, v in values.items() if v <= best * (1.0 + AUTO_OBJECTIVE_SLACK))]
        energy, clipped, texels, clipped_texels, _ = _clip_stats(levels, r)
    return RangeInfo(
        r, clipped_texels / texels, clipped / energy if energy > 0 else 0.0, method, samples.objective(spec, r)
    )


def encode_chain(levels: list[np.ndarray], encoding: str, range_: float | None = None) -> EncodedChain:
    """Encode a MIP chain (M arrays (6, n_m, n_m, 4) float32, alpha = m / (M - 1)).

    Chooses R (:func:`choose_range`), encodes every level, and builds the R8 MIP-level cube when
    :func:`needs_miplevel_cube`; rgb10a2 then stores alpha = 1. For the scaled encodings the
    decode error of every level is measured (:func:`decode_errors`).
    """
    info = choose_range(levels, encoding, range_)
    count = len(levels)
    separate = needs_miplevel_cube(encoding, count)
    encoded = []
    for level in levels:
        if separate and encoding == "rgb10a2":
            level = np.concatenate([level[..., :3], np.ones(level.shape[:3] + (1,), np.float32)], axis=-1)
        encoded.append(encode_level(level, encoding, info.range))
    miplevel = None
    if separate:
        miplevel = [encode_level(lv, "r8", None) for lv in miplevel_levels([lv.shape[1] for lv in levels], count)]
    errors = decode_errors(levels, encoded, encoding, info.range) if ENCODING_SPECS[encoding].scaled else None
    return EncodedChain(encoding, info, encoded, miplevel, errors)
