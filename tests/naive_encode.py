"""Slow, obviously-correct scalar references of the texel encodings (one texel at a time, float64).

Written from the format definitions, not from cubebake/encode.py: every vectorized encoder must
produce exactly these bytes.
"""

from __future__ import annotations

import math
import struct

GAMMA = 2.2


def _unorm(x: float, bits: int) -> int:
    top = (1 << bits) - 1
    x = min(max(x, 0.0), 1.0)
    return int(math.floor(x * top + 0.5))


def _srgb(x: float) -> float:
    return 12.92 * x if x <= 0.0031308 else 1.055 * x ** (1 / 2.4) - 0.055


def rgb9e5_word(r: float, g: float, b: float) -> int:
    """EXT_texture_shared_exponent, section "RGB9E5 encoding", step by step."""
    n, bias, emax = 9, 15, 31
    sharedexp_max = (2**n - 1) / 2**n * 2 ** (emax - bias)
    rc, gc, bc = (max(0.0, min(sharedexp_max, c)) for c in (r, g, b))
    max_c = max(rc, gc, bc)
    floor_log2 = math.floor(math.log2(max_c)) if max_c > 0 else -bias - 1
    # guard log2 rounding: make 2**floor_log2 <= max_c < 2**(floor_log2 + 1) hold exactly
    if max_c > 0:
        while 2.0**floor_log2 > max_c:
            floor_log2 -= 1
        while 2.0 ** (floor_log2 + 1) <= max_c:
            floor_log2 += 1
    exp_p = max(-bias - 1, floor_log2) + 1 + bias
    max_s = math.floor(max_c / 2.0 ** (exp_p - bias - n) + 0.5)
    exp_shared = exp_p + 1 if max_s == 2**n else exp_p
    scale = 2.0 ** (exp_shared - bias - n)
    rs, gs, bs = (int(math.floor(c / scale + 0.5)) for c in (rc, gc, bc))
    return rs | (gs << 9) | (bs << 18) | (exp_shared << 27)


def small_float_value(code: int, mantissa_bits: int) -> float:
    """The value of an unsigned float code of 5 exponent bits (bias 15) and ``mantissa_bits``
    mantissa bits (exponent 0: subnormal m 2**(-14 - M); 31 is not a finite value)."""
    e, m = code >> mantissa_bits, code & ((1 << mantissa_bits) - 1)
    if e == 0:
        return m * 2.0 ** (-14 - mantissa_bits)
    return (1 + m / 2**mantissa_bits) * 2.0 ** (e - 15)


def small_float_code(v: float, mantissa_bits: int) -> int:
    """The code nearest to v among the finite non-negative values (ties to the even code, that is
    the even mantissa), v <= 0 -> 0 and v above the largest finite value -> that value: a
    search over the representable values, not bit manipulation."""
    top = (30 << mantissa_bits) | ((1 << mantissa_bits) - 1)
    if not v > 0:
        return 0
    if v >= small_float_value(top, mantissa_bits):
        return top
    lo, hi = 0, top  # value(lo) <= v < value(hi)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if small_float_value(mid, mantissa_bits) <= v:
            lo = mid
        else:
            hi = mid
    below, above = v - small_float_value(lo, mantissa_bits), small_float_value(hi, mantissa_bits) - v
    if below != above:
        return lo if below < above else hi
    return lo if lo % 2 == 0 else hi


def encode_texel(rgba, encoding: str, range_: float) -> bytes:
    """Bytes of one texel (r, g, b, a) floats."""
    r, g, b, a = (float(v) for v in rgba)
    if encoding == "rgba32f":
        return struct.pack("<4f", r, g, b, a)
    if encoding == "rgba16f":
        top = 65504.0
        return struct.pack("<4e", *(min(max(v, -top), top) for v in (r, g, b, a)))
    if encoding == "rgb9e5":
        return struct.pack("<I", rgb9e5_word(r, g, b))
    if encoding == "r11g11b10f":
        word = small_float_code(r, 6) | (small_float_code(g, 6) << 11) | (small_float_code(b, 5) << 22)
        return struct.pack("<I", word)
    x = [min(max(v / range_, 0.0), 1.0) for v in (r, g, b)]
    if encoding == "rgb10a2":
        q = [_unorm(v ** (1 / GAMMA), 10) for v in x]
        return struct.pack("<I", q[0] | (q[1] << 10) | (q[2] << 20) | (_unorm(a, 2) << 30))
    if encoding == "rgba8":
        return bytes([_unorm(v ** (1 / GAMMA), 8) for v in x] + [_unorm(a, 8)])
    if encoding == "rgba8-srgb":
        return bytes([_unorm(_srgb(v), 8) for v in x] + [_unorm(a, 8)])
    if encoding == "rgbm":
        m8 = min(max(math.ceil(max(max(x), 1 / 255) * 255 - 1e-3), 1), 255)
        return bytes([_unorm(v / (m8 / 255), 8) for v in x] + [m8])
    raise ValueError(encoding)
