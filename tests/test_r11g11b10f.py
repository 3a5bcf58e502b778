"""r11g11b10f (DXGI_FORMAT_R11G11B10_FLOAT / VK_FORMAT_B10G11R11_UFLOAT_PACK32): the encoder bit
for bit against a reference written from the format's definition (tests/naive_encode.py: the
nearest representable value, ties to the even mantissa), an independent decoder of the bit
fields, clipping counted like the other encodings', the containers and a whole bake."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest
from naive_encode import small_float_code, small_float_value
from tolerances import R11G11B10F_HALF_STEP_REL

from cubebake import encode as E
from cubebake.io import dds, ktx2

CHANNELS = ((0, 6), (11, 6), (22, 5))  # (bit offset, mantissa bits) of R, G, B


def independent_decode(words: np.ndarray) -> np.ndarray:
    """uint32 words (...) -> (..., 3) float64, from the bit fields: per channel a 5-bit exponent e
    above an M-bit mantissa m; e = 0: m 2**(-14 - M), else (1 + m / 2**M) 2**(e - 15)."""
    words = words.astype(np.int64)
    out = []
    for offset, bits in CHANNELS:
        field = (words >> offset) & ((1 << (bits + 5)) - 1)
        e, m = field >> bits, (field & ((1 << bits) - 1)).astype(np.float64)
        out.append(np.where(e == 0, m * 2.0 ** (-14 - bits), (1 + m / 2**bits) * np.exp2(e - 15.0)))
    return np.stack(out, axis=-1)


def _words(data: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(data).view("<u4")[..., 0]


def _cube(values: np.ndarray) -> np.ndarray:
    n = int(np.ceil(np.sqrt(len(values) / 6)))
    out = np.zeros((6 * n * n, 4), np.float32)
    out[: len(values)] = values
    return out.reshape(6, n, n, 4)


def _finite_values(bits: int) -> np.ndarray:
    return np.array([small_float_value(c, bits) for c in range(31 << bits)])


def _edge_inputs(rng) -> np.ndarray:
    """Every representable value, every midpoint between neighbours (exact ties in float32: the
    values have at most 8 significant bits) and their float32 neighbours, zeros, negatives,
    float32 subnormals, the maxima and above, random values: (k, 4) float32 in all channels."""
    f32 = np.float32
    parts = []
    for bits in (6, 5):
        v = _finite_values(bits).astype(f32)
        mid = ((v[:-1].astype(np.float64) + v[1:]) / 2).astype(f32)
        parts += [v, mid, np.nextafter(mid, f32(0)), np.nextafter(mid, f32(np.inf))]
    special = np.array(
        [0, -0.0, -1, -1e30, 1e-45, 2.0**-126, 2.0**-20, 2.0**-21, 2.0**-21 * 1.5, 2.0**-14, 65024, 64512, 65520,
         64513, 65025, 7e4, 1e30, np.finfo(f32).max],
        f32,
    )  # fmt: skip
    random = np.exp(rng.uniform(np.log(1e-9), np.log(1e6), 4000)).astype(f32)
    values = np.concatenate(parts + [special, random])
    return np.stack([values, np.roll(values, 5), np.roll(values, 11), np.ones_like(values)], axis=-1)


def test_the_independent_decoder_knows_the_format():
    assert independent_decode(np.array([0]))[0].tolist() == [0, 0, 0]
    one = (15 << 6) | ((15 << 6) << 11) | ((15 << 5) << 22)
    assert independent_decode(np.array([one]))[0].tolist() == [1, 1, 1]
    top = ((30 << 6) | 63) | (((30 << 6) | 63) << 11) | (((30 << 5) | 31) << 22)
    assert independent_decode(np.array([top]))[0].tolist() == [65024, 65024, 64512]
    assert independent_decode(np.array([1]))[0, 0] == 2.0**-20  # the smallest subnormal of R, G
    assert independent_decode(np.array([1 << 22]))[0, 2] == 2.0**-19  # and of B


@pytest.mark.slow
def test_encoder_is_bit_exact_against_the_reference(rng):
    x = _edge_inputs(rng)
    want = np.array(
        [small_float_code(r, 6) | (small_float_code(g, 6) << 11) | (small_float_code(b, 5) << 22) for r, g, b, _ in x],
        np.uint32,
    )
    got = _words(E.encode_level(_cube(x), "r11g11b10f", None)).reshape(-1)[: len(x)]
    np.testing.assert_array_equal(got, want)


def test_decode_level_is_the_bit_fields_and_every_code_survives(rng):
    """Every finite code of every channel, decoded by cubebake and independently, re-encodes to itself."""
    codes11, codes10 = np.arange(31 << 6), np.arange(31 << 5)
    k = len(codes11)
    words = (codes11 | (rng.permutation(codes11) << 11) | (np.resize(codes10, k) << 22)).astype("<u4")
    n = int(np.ceil(np.sqrt(k / 6)))
    padded = np.zeros(6 * n * n, "<u4")
    padded[:k] = words
    data = padded.view(np.uint8).reshape(6, n, n, 4)
    decoded = E.decode_level(data, "r11g11b10f", None)
    np.testing.assert_array_equal(decoded[..., :3].reshape(-1, 3), independent_decode(padded).astype(np.float32))
    assert np.all(decoded[..., 3] == 1)
    np.testing.assert_array_equal(E.encode_level(decoded, "r11g11b10f", None), data)
    np.testing.assert_array_equal(E.stored_values(data, "r11g11b10f"), decoded)


def test_decode_is_within_half_a_step_of_the_clipped_input(rng):
    x = _edge_inputs(rng)
    got = independent_decode(_words(E.encode_level(_cube(x), "r11g11b10f", None)).reshape(-1)[: len(x)])
    want = np.clip(x[:, :3].astype(np.float64), 0, [E.R11_MAX, E.R11_MAX, E.R10_MAX])
    # half a step: 2**(floor(log2 v) - M) / 2 for normals, 2**(-14 - M) / 2 below 2**-14
    exponent = np.floor(np.log2(np.maximum(want, 2.0**-14)))
    step = np.exp2(exponent - np.array([6, 6, 5]))
    assert np.all(np.abs(got - want) <= 0.5 * step * (1 + R11G11B10F_HALF_STEP_REL))


def test_clipping_is_counted_per_channel_limit():
    x = np.ones((6, 2, 2, 4), np.float32)
    x[0, 0, 0, 2] = 65000.0  # above blue's 64512, below red's and green's 65024
    x[1, 0, 0, 0] = 65000.0  # not clipped
    x[2, 0, 0, 1] = 1e5  # clipped
    info = E.choose_range([x], "r11g11b10f")
    energy = 4 * np.pi * 3  # ones on the sphere, plus the peaks (weighted by their solid angles)
    assert info.range == 1.0 and info.clipped_texel_fraction == 2 / 24
    assert 0 < info.clipped_energy_fraction < (1e5 - 65024 + 65000 - 64512) / energy
    assert E.needs_miplevel_cube("r11g11b10f", 3) and not E.needs_miplevel_cube("r11g11b10f", 1)


def test_descriptor_and_headers():
    spec = E.ENCODING_SPECS["r11g11b10f"]
    assert (spec.dxgi_format, spec.vk_format, spec.bytes_per_texel, spec.type_size) == (26, 122, 4, 4)
    # KTX2 DFD written out from the Khronos Data Format Specification 1.3 (basic block, RGBSDA,
    # BT709, LINEAR, 4 bytes per plane) and libktx's UFLOAT samples: FLOAT qualifier (0x80)
    # without SIGNED, sampleLower 0.0f, sampleUpper 1.0f; R 11 bits at 0, G 11 at 11, B 10 at 22
    words = list(struct.unpack("<19I", ktx2.data_format_descriptor("r11g11b10f")))
    assert words == [
        76, 0, 0x00480002, 0x00010101, 0, 4, 0,
        0x800A0000, 0, 0, 0x3F800000,
        0x810A000B, 0, 0, 0x3F800000,
        0x82090016, 0, 0, 0x3F800000,
    ]  # fmt: skip


def _chain(rng):
    levels = []
    for m, n in enumerate((8, 4, 2, 1)):
        level = np.exp(rng.normal(0, 2, (6, n, n, 4))).astype(np.float32)
        level[..., 3] = m / 3
        levels.append(level)
    levels[0][3, 0, 0, :3] = 1e5
    return levels


@pytest.mark.parametrize("container", ["dds", "ktx2"])
def test_containers_round_trip(container, rng, tmp_path):
    levels = _chain(rng)
    encoded = E.encode_chain(levels, "r11g11b10f")
    assert encoded.miplevel is not None and encoded.errors is None
    path = tmp_path / f"c.{container}"
    if container == "dds":
        dds.write_dds(path, encoded.levels, "r11g11b10f")
        raw = path.read_bytes()
        assert struct.unpack_from("<I", raw, 128)[0] == 26  # DX10 dxgiFormat
        assert struct.unpack_from("<I", raw, 144)[0] == dds.DDS_ALPHA_MODE_UNKNOWN
        tex = dds.read_dds(path)
    else:
        ktx2.write_ktx2(path, encoded.levels, "r11g11b10f")
        assert struct.unpack_from("<2I", path.read_bytes(), 12) == (122, 4)  # vkFormat, typeSize
        tex = ktx2.read_ktx2(path)
    assert tex.encoding == "r11g11b10f"
    for got, want, level in zip(tex.levels, encoded.levels, levels, strict=True):
        np.testing.assert_array_equal(got, want)
        decoded = independent_decode(_words(got))
        clipped = np.clip(level[..., :3], 0, [E.R11_MAX, E.R11_MAX, E.R10_MAX])
        assert np.all(np.abs(decoded - clipped) <= clipped * 2.0**-6 + 2.0**-21)


@pytest.mark.slow
def test_bake_writes_r11g11b10f_with_the_miplevel_cube(tmp_path):
    from cubebake import pipeline

    result = pipeline.bake(
        "sample_envmaps/sun_sky.hdr", tmp_path, size=16, encoding="r11g11b10f", formats=("exr", "dds", "ktx2")
    )
    sidecar = json.loads(result.sidecar_path.read_text())
    names = {p.name for p in result.outputs}
    assert {"sun_sky.dds", "sun_sky.ktx2", "sun_sky_miplevel.dds", "sun_sky_miplevel.ktx2"} <= names
    entries = [o for o in sidecar["outputs"] if o.get("encoding") == "r11g11b10f"]
    assert entries and all(o["decode"]["glsl"] == "s.rgb" for o in entries)
    specular = [o for o in entries if o["role"] == "specular" and o["container"] == "dds"][0]
    assert specular["mip_level_in"] == "sun_sky_miplevel.dds" and specular["decode_error"] is None
    assert specular["format"] == "DXGI_FORMAT_R11G11B10_FLOAT"
    tex = dds.read_dds(tmp_path / "sun_sky.dds")
    for got, level in zip(tex.levels, result.chain, strict=True):
        decoded = independent_decode(_words(got))
        clipped = np.clip(level[..., :3], 0, [E.R11_MAX, E.R11_MAX, E.R10_MAX])
        assert np.all(np.abs(decoded - clipped) <= clipped * 2.0**-6 + 2.0**-21)
