"""Texel encoders, decoders and the chain statistics of cubebake.encode as serial row kernels.

Every kernel takes a flat texel array ``x`` (T, C) float32 (a level reshaped to 6 n n texels, C = 3
or 4; C = 3 means alpha 0) and works on the texels of rows ``[row0, row1)`` of ``width`` texels
each, so that :func:`cubebake.kernels._threads.run_rows` can split a level over threads. Each
texel's result depends only on that texel: the bytes are the same at any thread count.

Bit identity with the float64 numpy definitions of cubebake.encode (kept as the reference in
tests/numpy_encode.py): every step is the same IEEE operation on the same float64 values (the
input float32 widened, divisions by R, clips, floor(x + 0.5), ceil), compiled without fastmath
(``ENCODE_JIT``: contraction into FMA or reassociation would change bits). The two transfer
functions that call ``pow`` (gamma 2.2 and the sRGB OETF) are not evaluated here: numpy's
``np.power`` may be glibc's or a SIMD library's depending on the CPU, so the code of a value is
found by binary search in a table of thresholds that cubebake.encode computes with numpy itself
(the smallest float64 input that reaches each code), and the decoded values come from tables of
numpy's decode of every code.

Codes (``CODE_*``) name the encodings; the MIP-level cube's R8 is one of them.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ._config import ENCODE_JIT

CODE_RGBA16F, CODE_RGBA32F, CODE_RGB10A2, CODE_RGBA8, CODE_RGBA8_SRGB = 0, 1, 2, 3, 4
CODE_RGB9E5, CODE_RGBM, CODE_R11G11B10F, CODE_R8 = 5, 6, 7, 8

HALF_MAX = 65504.0
RGB9E5_MAX = 65408.0
R11_MAX, R10_MAX = 65024.0, 64512.0
RGBM_CEIL_TOLERANCE = 1e-3


GUESS_BUCKETS = 4096
"""Buckets of sqrt(x) in [0, 1] of the code tables' first guesses (under one code per bucket)."""


@numba.njit(**ENCODE_JIT)
def _code(thresholds, guesses, x):
    """The number of thresholds <= x (thresholds ascending, x in [0, 1]): the code of x. Starts
    from the guess of x's bucket of sqrt(x) and steps to the exact count, so the result does not
    depend on the guess."""
    top = thresholds.shape[0]
    k = min(np.int64(math.sqrt(x) * GUESS_BUCKETS), GUESS_BUCKETS)
    code = guesses[k]
    while code > 0 and thresholds[code - 1] > x:
        code -= 1
    while code < top and thresholds[code] <= x:
        code += 1
    return code


@numba.njit(**ENCODE_JIT)
def _unorm(x, top):
    """floor(clip(x, 0, 1) top + 0.5) of a float64."""
    return np.int64(math.floor(min(max(x, 0.0), 1.0) * top + 0.5))


@numba.njit(**ENCODE_JIT)
def _round_shift(value, shift):
    """value >> shift (value >= 0, 1 <= shift <= 62) rounded to nearest, ties to even."""
    keep = value >> shift
    rest = value & ((np.int64(1) << shift) - 1)
    half = np.int64(1) << (shift - 1)
    if rest > half or (rest == half and (keep & 1) == 1):
        keep += 1
    return keep


@numba.njit(**ENCODE_JIT)
def _small_float(bits, mantissa_bits):
    """The bits (exponent, mantissa; no sign) of a float of 5 exponent bits (bias 15) and
    ``mantissa_bits`` mantissa bits nearest to the float32 of bits ``bits`` (sign bit clear, value
    at most the format's largest finite one), ties to even: the float32's 24-bit significand
    shifted and rounded once (no double rounding). Below 2**-14 the result is subnormal, in units
    of 2**(-14 - mantissa_bits); a rounding carry moves into the exponent as in the bit pattern."""
    e = (bits >> 23) & 0xFF
    mantissa = bits & 0x7FFFFF
    if e >= 113:  # 2**(e - 127) >= 2**-14: normal
        return ((e - 112) << mantissa_bits) + _round_shift(mantissa, 23 - mantissa_bits)
    shift = 136 - mantissa_bits - e  # value = (2**23 + mantissa) 2**(e - 150) in units 2**(-14 - M)
    if e == 0 or shift > 24:  # below half a unit (float32 subnormals are far below)
        return np.int64(0)
    return _round_shift(mantissa | (np.int64(1) << 23), shift)


@numba.njit(**ENCODE_JIT)
def _half_bits(x, bits):
    """IEEE binary16 bits of the float32 x (its bits ``bits``) clipped to +-65504, round to
    nearest even, as numpy's cast of the clipped float64; signed zeros and subnormals kept."""
    sign = (bits >> 16) & 0x8000
    if x > HALF_MAX or x < -HALF_MAX:
        return sign | 0x7BFF  # 65504
    return sign | _small_float(bits & 0x7FFFFFFF, 10)


@numba.njit(**ENCODE_JIT)
def _r11g11b10_channel(x, bits, limit, mantissa_bits):
    """One unsigned float channel of r11g11b10f from the float32 x (bits ``bits``): negatives and
    zeros -> 0, above ``limit`` (the largest finite value) -> the largest finite value, else
    round to nearest even."""
    if not x > 0.0:
        return np.int64(0)
    if x > limit:
        return (np.int64(30) << mantissa_bits) | ((np.int64(1) << mantissa_bits) - 1)
    return _small_float(bits, mantissa_bits)


@numba.njit(**ENCODE_JIT)
def _pow2(k):
    """2.0 ** k exactly for an integer -62 <= k <= 62."""
    return np.float64(np.int64(1) << k) if k >= 0 else 1.0 / np.float64(np.int64(1) << -k)


@numba.njit(**ENCODE_JIT)
def _put_u32(out, t, word):
    out[t, 0] = word & 0xFF
    out[t, 1] = (word >> 8) & 0xFF
    out[t, 2] = (word >> 16) & 0xFF
    out[t, 3] = (word >> 24) & 0xFF


@numba.njit(**ENCODE_JIT)
def _get_u32(data, t):
    return (
        np.int64(data[t, 0]) | (np.int64(data[t, 1]) << 8) | (np.int64(data[t, 2]) << 16) | (np.int64(data[t, 3]) << 24)
    )


@numba.njit(**ENCODE_JIT)
def _encode_texel(x, xb, t, code, range_, alpha_one, thresholds, guesses, out):
    """Encode texel t of x (T, C) float32 (xb: the same array viewed as uint32 bits) into out[t],
    the bytes of the format. thresholds / guesses: those of the encoding's transfer
    (:func:`_transfer_tables`)."""
    channels = x.shape[1]
    r = np.float64(x[t, 0])
    if code == CODE_R8:
        out[t, 0] = _unorm(r, 255.0)
        return
    g = np.float64(x[t, 1])
    b = np.float64(x[t, 2])
    a = np.float64(x[t, 3]) if channels > 3 else 0.0
    if alpha_one:
        a = 1.0
    if code == CODE_RGBA16F:
        for c in range(3):
            h = _half_bits(x[t, c], np.int64(xb[t, c]))
            out[t, 2 * c] = h & 0xFF
            out[t, 2 * c + 1] = h >> 8
        h = _half_bits(x[t, 3], np.int64(xb[t, 3])) if channels > 3 and not alpha_one else (0x3C00 if alpha_one else 0)
        out[t, 6] = h & 0xFF
        out[t, 7] = h >> 8
        return
    if code == CODE_RGB9E5:
        # EXT_texture_shared_exponent: clamp to [0, 65408], exponent from the largest channel
        # (floor(log2) read off its float32 exponent field; float32 subnormals and zero give the
        # floor -16), max_s, the shared exponent, then each mantissa floor(c / 2**(e - 24) + 0.5)
        rc = min(max(r, 0.0), RGB9E5_MAX)
        gc = min(max(g, 0.0), RGB9E5_MAX)
        bc = min(max(b, 0.0), RGB9E5_MAX)
        max_c = max(max(rc, gc), bc)
        floor_log2 = np.int64(-16)
        if max_c >= RGB9E5_MAX:
            floor_log2 = np.int64(15)
        elif max_c > 0.0:
            k = 0 if max_c == rc else (1 if max_c == gc else 2)
            field = (np.int64(xb[t, k]) >> 23) & 0xFF
            if field > 0:
                floor_log2 = max(field - 127, np.int64(-16))
        exp_p = floor_log2 + 16
        max_s = math.floor(max_c / _pow2(exp_p - 24) + 0.5)
        exp_shared = exp_p + 1 if max_s >= 512.0 else exp_p
        scale = _pow2(exp_shared - 24)
        word = (
            np.int64(math.floor(rc / scale + 0.5))
            | (np.int64(math.floor(gc / scale + 0.5)) << 9)
            | (np.int64(math.floor(bc / scale + 0.5)) << 18)
            | (exp_shared << 27)
        )
        _put_u32(out, t, word)
        return
    if code == CODE_R11G11B10F:
        word = (
            _r11g11b10_channel(x[t, 0], np.int64(xb[t, 0]), R11_MAX, 6)
            | (_r11g11b10_channel(x[t, 1], np.int64(xb[t, 1]), R11_MAX, 6) << 11)
            | (_r11g11b10_channel(x[t, 2], np.int64(xb[t, 2]), R10_MAX, 5) << 22)
        )
        _put_u32(out, t, word)
        return
    sr = min(max(r / range_, 0.0), 1.0)
    sg = min(max(g / range_, 0.0), 1.0)
    sb = min(max(b / range_, 0.0), 1.0)
    if code == CODE_RGB10A2:
        word = (
            _code(thresholds, guesses, sr)
            | (_code(thresholds, guesses, sg) << 10)
            | (_code(thresholds, guesses, sb) << 20)
            | (_unorm(a, 3.0) << 30)
        )
        _put_u32(out, t, word)
        return
    if code == CODE_RGBA8 or code == CODE_RGBA8_SRGB:
        out[t, 0] = _code(thresholds, guesses, sr)
        out[t, 1] = _code(thresholds, guesses, sg)
        out[t, 2] = _code(thresholds, guesses, sb)
        out[t, 3] = _unorm(a, 255.0)
        return
    # CODE_RGBM
    peak = max(max(max(sr, sg), sb), 1.0 / 255.0)
    m8 = min(max(math.ceil(peak * 255.0 - RGBM_CEIL_TOLERANCE), 1.0), 255.0)
    m = m8 / 255.0
    out[t, 0] = _unorm(sr / m, 255.0)
    out[t, 1] = _unorm(sg / m, 255.0)
    out[t, 2] = _unorm(sb / m, 255.0)
    out[t, 3] = np.int64(m8)


@numba.njit(**ENCODE_JIT)
def _relative_error(x, t, data, code, range_, dec10, dec8, floor):
    """r = max_c |d_c - f_c| / max(max_c f_c, floor) of texel t (f its float RGB, d the decode of
    its bytes ``data[t]``) for the scaled encodings; ``dec10`` / ``dec8`` the decoded unit value
    of every code (gamma 2.2 or sRGB for 8 bits)."""
    worst = 0.0
    brightest = -np.inf
    if code == CODE_RGB10A2:
        word = _get_u32(data, t)
    for c in range(3):
        f = np.float64(x[t, c])
        if code == CODE_RGB10A2:
            d = range_ * dec10[(word >> (10 * c)) & 0x3FF]
        elif code == CODE_RGBM:
            d = range_ * (data[t, c] / 255.0) * (data[t, 3] / 255.0)
        else:
            d = range_ * dec8[data[t, c]]
        worst = max(worst, abs(d - f))
        brightest = max(brightest, f)
    return worst / max(brightest, floor)


@numba.njit(**ENCODE_JIT)
def _transfer_tables(code, tables, guesses):
    """The thresholds and guesses of an encoding's transfer: rows 0 (gamma 10-bit), 1 (gamma
    8-bit) and 2 (sRGB 8-bit) of the tables (3, 1023) and guesses (3, GUESS_BUCKETS + 1)."""
    if code == CODE_RGB10A2:
        return tables[0], guesses[0]
    row = 2 if code == CODE_RGBA8_SRGB else 1
    return tables[row, :255], guesses[row]


@numba.njit(**ENCODE_JIT)
def encode_rows(x, xb, code, range_, alpha_one, tables, guesses, out, width, row0, row1):
    """Encode the texels of rows [row0, row1) (``width`` texels each) of x into out (T, B) uint8."""
    thresholds, first = _transfer_tables(code, tables, guesses)
    stop = min(row1 * width, x.shape[0])
    for t in range(row0 * width, stop):
        _encode_texel(x, xb, t, code, range_, alpha_one, thresholds, first, out)


@numba.njit(**ENCODE_JIT)
def encode_error_rows(
    x, xb, code, range_, alpha_one, tables, guesses, dec10, dec8, floors, step, out, errors, width, row0, row1
):
    """:func:`encode_rows`, and for every ``step``-th texel t the relative error of its decode
    into errors[t // step] (float32), against floors[t // step] (or floors[0] when floors has
    one element): one pass that encodes and measures a level."""
    thresholds, first = _transfer_tables(code, tables, guesses)
    start, stop = row0 * width, min(row1 * width, x.shape[0])
    k = (start + step - 1) // step  # the next measured texel is k step
    for t in range(start, stop):
        _encode_texel(x, xb, t, code, range_, alpha_one, thresholds, first, out)
        if t == k * step:
            floor = floors[0] if floors.shape[0] == 1 else floors[k]
            errors[k] = np.float32(_relative_error(x, t, out, code, range_, dec10, dec8, floor))
            k += 1


@numba.njit(**ENCODE_JIT)
def scan_face_rows(x, n, face, limits, want_planes, positive, over, brightness, counts, peaks, row0, row1):
    """The clip statistics of rows [row0, row1) of face ``face`` of a level x (6 n n, C) float32.

    For each texel of the face's row j: positive[c, j, i] = max(f_c, 0) (float32), over[c, j, i] =
    max(f_c - limits[c], 0) (float32; both only when ``want_planes``: the solid-angle sums are
    numpy's einsum of these planes, as before), brightness[j, i] = max_c f_c; counts[j] = (texels
    with some channel above its limit, then per channel the texels above it), peaks[j] = the row's
    largest channel value (at least 0)."""
    for j in range(row0, row1):
        any_over = 0
        over_c = np.zeros(3, np.int64)
        peak = np.float32(0.0)
        base = (face * n + j) * n
        for i in range(n):
            t = base + i
            some = False
            bright = x[t, 0]
            for c in range(3):
                v = x[t, c]
                if v > limits[c]:
                    some = True
                    over_c[c] += 1
                if want_planes:
                    positive[c, j, i] = max(v, np.float32(0.0))
                    over[c, j, i] = max(v - limits[c], np.float32(0.0))
                bright = max(bright, v)
                peak = max(peak, v)
            brightness[j, i] = bright
            if some:
                any_over += 1
        counts[j, 0] = any_over
        for c in range(3):
            counts[j, 1 + c] = over_c[c]
        peaks[j] = peak
