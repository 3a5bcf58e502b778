"""KTX2 cube maps: write -> read byte-exact, header / DFD / key-value layout per spec, broken files."""

from __future__ import annotations

import json
import math
import struct

import numpy as np
import pytest
from chains import encoded_chain

from cubebake import encode as E
from cubebake.errors import FormatError
from cubebake.io import ktx2
from cubebake.settings import ENCODINGS

ALL = list(ENCODINGS) + ["r8"]


@pytest.mark.parametrize("encoding", ALL)
def test_write_read_round_trip_is_byte_exact(encoding, rng, tmp_path):
    levels = encoded_chain(rng, encoding, n=8, count=4)
    meta = ktx2.cubebake_metadata(encoding, 4.0, 4, role="specular")
    path = tmp_path / "cube.ktx2"
    ktx2.write_ktx2(path, levels, encoding, {"cubebake": meta, "zzz-binary": b"\x01\x02\x00\x03"})
    tex = ktx2.read_ktx2(path)
    assert (tex.container, tex.face_size, tex.mip_count, tex.is_cube, tex.encoding) == ("ktx2", 8, 4, True, encoding)
    assert tex.vk_format == E.ALL_SPECS[encoding].vk_format
    for got, want in zip(tex.levels, levels, strict=True):
        np.testing.assert_array_equal(got, want)
    assert tex.key_values["KTXorientation"] == "rd"
    assert tex.key_values["cubebake"] == meta and json.loads(meta)["range"] == 4.0
    assert tex.key_values["zzz-binary"] == b"\x01\x02\x00\x03"
    assert tex.key_values["KTXwriter"].startswith("cubebake ")
    first = path.read_bytes()
    ktx2.write_ktx2(path, levels, encoding, {"zzz-binary": b"\x01\x02\x00\x03", "cubebake": meta})
    assert path.read_bytes() == first  # deterministic, and independent of the dict's order
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cube.ktx2"]


def test_rgbm_is_told_apart_from_rgba8_by_the_cubebake_key(rng, tmp_path):
    levels = encoded_chain(rng, "rgbm", n=2, count=2)
    ktx2.write_ktx2(tmp_path / "a.ktx2", levels, "rgbm", {"cubebake": ktx2.cubebake_metadata("rgbm", 8.0, 2)})
    ktx2.write_ktx2(tmp_path / "b.ktx2", levels, "rgbm")
    assert ktx2.read_ktx2(tmp_path / "a.ktx2").encoding == "rgbm"
    assert ktx2.read_ktx2(tmp_path / "b.ktx2").encoding == "rgba8"


def test_header_index_and_level_layout(rng, tmp_path):
    levels = encoded_chain(rng, "rgba32f", n=8, count=4)
    path = tmp_path / "h.ktx2"
    ktx2.write_ktx2(path, levels, "rgba32f", {"cubebake": "{}"})
    data = path.read_bytes()
    assert data[:12] == b"\xabKTX 20\xbb\r\n\x1a\n"
    assert struct.unpack_from("<9I", data, 12) == (109, 4, 8, 8, 0, 0, 6, 4, 0)
    dfd_off, dfd_len, kvd_off, kvd_len, sgd_off, sgd_len = struct.unpack_from("<4I2Q", data, 48)
    assert dfd_off == 80 + 4 * 24 and kvd_off == dfd_off + dfd_len and (sgd_off, sgd_len) == (0, 0)
    entries = [struct.unpack_from("<3Q", data, 80 + 24 * m) for m in range(4)]
    for m, (offset, length, uncompressed) in enumerate(entries):
        n = 8 >> m
        assert length == uncompressed == 6 * n * n * 16
        assert offset % math.lcm(16, 4) == 0
        assert data[offset : offset + length] == levels[m].tobytes()  # faces +X..-Z in order
    assert entries[3][0] < entries[2][0] < entries[1][0] < entries[0][0]  # smallest first
    assert entries[3][0] >= kvd_off + kvd_len and entries[3][0] - (kvd_off + kvd_len) < 16
    assert entries[0][0] + entries[0][1] == len(data)
    # key/value data: sorted keys, NUL-terminated strings, 4-byte padding
    kvd = data[kvd_off : kvd_off + kvd_len]
    keys, pos = [], 0
    while pos < len(kvd):
        (length,) = struct.unpack_from("<I", kvd, pos)
        body = kvd[pos + 4 : pos + 4 + length]
        keys.append(body.split(b"\0")[0])
        assert body.endswith(b"\0")
        pos += 4 + length + (-length % 4)
    assert keys == sorted(keys) == [b"KTXorientation", b"KTXwriter", b"cubebake"]
    assert kvd.startswith(struct.pack("<I", 18) + b"KTXorientation\0rd\0")


def _words(dfd: bytes) -> list[int]:
    return list(struct.unpack(f"<{len(dfd) // 4}I", dfd))


def test_descriptors_match_libktx_vk2dfd():
    # written out by hand from KTX-Software lib/dfdutils/createdfd.c (writeHeader / writeSample)
    srgb = [
        92,
        0,
        0x00580002,
        0x00020101,
        0,
        4,
        0,
        0x00070000,
        0,
        0,
        255,
        0x01070008,
        0,
        0,
        255,
        0x02070010,
        0,
        0,
        255,
        0x1F070018,
        0,
        0,
        255,
    ]
    assert _words(ktx2.data_format_descriptor("rgba8-srgb")) == srgb
    e5 = [
        124,
        0,
        0x00780002,
        0x00010101,
        0,
        4,
        0,
        0x00080000,
        0,
        0,
        8448,
        0x2004001B,
        0,
        15,
        31,
        0x01080009,
        0,
        0,
        8448,
        0x2104001B,
        0,
        15,
        31,
        0x02080012,
        0,
        0,
        8448,
        0x2204001B,
        0,
        15,
        31,
    ]
    assert _words(ktx2.data_format_descriptor("rgb9e5")) == e5
    half = [
        92,
        0,
        0x00580002,
        0x00010101,
        0,
        8,
        0,
        0xC00F0000,
        0,
        0xBF800000,
        0x3F800000,
        0xC10F0010,
        0,
        0xBF800000,
        0x3F800000,
        0xC20F0020,
        0,
        0xBF800000,
        0x3F800000,
        0xCF0F0030,
        0,
        0xBF800000,
        0x3F800000,
    ]
    assert _words(ktx2.data_format_descriptor("rgba16f")) == half
    a2b10 = [
        92,
        0,
        0x00580002,
        0x00010101,
        0,
        4,
        0,
        0x00090000,
        0,
        0,
        1023,
        0x0109000A,
        0,
        0,
        1023,
        0x02090014,
        0,
        0,
        1023,
        0x0F01001E,
        0,
        0,
        3,
    ]
    assert _words(ktx2.data_format_descriptor("rgb10a2")) == a2b10
    assert _words(ktx2.data_format_descriptor("r8")) == [44, 0, 0x00280002, 0x00010101, 0, 1, 0, 0x00070000, 0, 0, 255]
    assert ktx2.data_format_descriptor("rgbm") == ktx2.data_format_descriptor("rgba8")


def test_odd_texel_sizes_are_padded_to_lcm(rng, tmp_path):
    levels = encoded_chain(rng, "r8", n=8, count=4)  # 6 x 1 x 1 bytes: the next level needs padding to 4
    path = tmp_path / "r8.ktx2"
    ktx2.write_ktx2(path, levels, "r8")
    data = path.read_bytes()
    offsets = [struct.unpack_from("<Q", data, 80 + 24 * m)[0] for m in range(4)]
    assert all(o % 4 == 0 for o in offsets)
    assert ktx2.read_ktx2(path).levels[3].shape == (6, 1, 1, 1)


def test_writer_refuses_reserved_keys_and_other_orientations(rng, tmp_path):
    levels = encoded_chain(rng, "rgba8", n=2, count=1)
    with pytest.raises(ValueError, match="reserved"):
        ktx2.write_ktx2(tmp_path / "x.ktx2", levels, "rgba8", {"KTXswizzle": "rgba"})
    with pytest.raises(ValueError, match="orientation"):
        ktx2.write_ktx2(tmp_path / "x.ktx2", levels, "rgba8", {"KTXorientation": "ru"})
    assert not list(tmp_path.iterdir())


# -- Broken files ---------------------------------------------------------------------------------


@pytest.fixture
def good_file(rng, tmp_path):
    path = tmp_path / "good.ktx2"
    ktx2.write_ktx2(
        path, encoded_chain(rng, "rgba8", n=4, count=3), "rgba8", {"cubebake": ktx2.cubebake_metadata("rgba8", 4.0, 3)}
    )
    return path


def _write(tmp_path, data: bytes):
    path = tmp_path / "broken.ktx2"
    path.write_bytes(data)
    return path


def _read(tmp_path, data: bytes):
    path = tmp_path / "broken.ktx2"
    path.write_bytes(data)
    return ktx2.read_ktx2(path)


@pytest.mark.slow
def test_truncation_at_every_offset_is_a_format_error(good_file, tmp_path):
    data = good_file.read_bytes()
    for cut in range(len(data)):
        with pytest.raises(FormatError, match="broken.ktx2"):
            _read(tmp_path, data[:cut])
    with pytest.raises(FormatError, match="after the last level"):
        _read(tmp_path, data + b"\0\0\0\0")


@pytest.mark.parametrize(
    "offset,value,message",
    [
        (0, 0x58544B00, "identifier"),
        (12, 44, "vkFormat"),
        (16, 4, "typeSize"),
        (20, 0, "square"),
        (24, 5, "square"),
        (28, 1, "depth"),
        (32, 2, "layerCount"),
        (36, 1, "cube"),
        (40, 7, "levelCount"),
        (40, 2, "dfdByteOffset"),
        (44, 1, "supercompression"),
        (48, 100, "dfdByteOffset"),
        (52, 40, "dfdByteLength"),
        (56, 4, "kvdByteOffset"),
        (60, 8, "key/value"),
        (64, 1, "global data"),
        (80, 1, "byteOffset"),
        (88, 7, "byteLength"),
        (96, 7, "uncompressedByteLength"),
    ],
)
def test_flipped_header_fields_are_format_errors(good_file, tmp_path, offset, value, message):
    data = bytearray(good_file.read_bytes())
    data[offset : offset + 4] = struct.pack("<I", value)
    with pytest.raises(FormatError, match=message):
        _read(tmp_path, bytes(data))


def test_broken_descriptor_and_key_values(good_file, tmp_path):
    data = good_file.read_bytes()
    dfd_off, dfd_len, kvd_off, kvd_len = struct.unpack_from("<4I", data, 48)
    # a sample's bit length changed: the descriptor no longer describes R8G8B8A8_UNORM
    broken = bytearray(data)
    broken[dfd_off + 28 + 2] = 3
    with pytest.raises(FormatError, match="descriptor"):
        _read(tmp_path, bytes(broken))
    broken = bytearray(data)
    broken[dfd_off + 14] = 2  # sRGB transfer on a UNORM format
    with pytest.raises(FormatError, match="descriptor"):
        _read(tmp_path, bytes(broken))
    allowed = bytearray(data)
    allowed[dfd_off + 13] = 0  # colour primaries unspecified: still R8G8B8A8_UNORM
    assert _read(tmp_path, bytes(allowed)).encoding == "rgba8"
    broken = bytearray(data)
    broken[dfd_off : dfd_off + 4] = struct.pack("<I", 200)
    with pytest.raises(FormatError, match="dfdTotalSize"):
        _read(tmp_path, bytes(broken))
    # the first key renamed so that it sorts after the second
    broken = bytearray(data)
    broken[kvd_off + 4 : kvd_off + 5] = b"z"
    with pytest.raises(FormatError, match="sorted"):
        _read(tmp_path, bytes(broken))
    broken = bytearray(data)
    broken[kvd_off : kvd_off + 4] = struct.pack("<I", 1 << 30)
    with pytest.raises(FormatError, match="impossible length"):
        _read(tmp_path, bytes(broken))
    broken = bytearray(data)
    broken[kvd_off + 4 + 15 : kvd_off + 4 + 17] = b"ru"
    with pytest.raises(FormatError, match="KTXorientation"):
        _read(tmp_path, bytes(broken))


@pytest.mark.slow
def test_any_header_or_index_word_garbage_never_crashes(good_file, tmp_path):
    data = good_file.read_bytes()
    dfd_off, dfd_len, kvd_off, kvd_len = struct.unpack_from("<4I", data, 48)
    for offset in range(0, kvd_off + kvd_len, 4):
        for value in (0, 0xFFFFFFFF, 0x80000000, 1, 3):
            broken = bytearray(data)
            broken[offset : offset + 4] = struct.pack("<I", value)
            try:
                tex = _read(tmp_path, bytes(broken))
            except FormatError as err:
                assert "\n" not in str(err) and "broken.ktx2" in str(err)
            else:
                assert tex.face_size == 4


def test_missing_file(tmp_path):
    with pytest.raises(FormatError, match="not found"):
        ktx2.read_ktx2(tmp_path / "nope.ktx2")


@pytest.mark.parametrize("container", ["dds", "ktx2"])
def test_write_texture_and_read_texture_dispatch(container, rng, tmp_path):
    from cubebake.io.texture import read_texture, write_texture

    levels = encoded_chain(rng, "rgb10a2", n=4, count=3)
    path = tmp_path / f"t.{container}"
    write_texture(path, levels, "rgb10a2", container)
    tex = read_texture(path)
    assert tex.container == container and tex.encoding == "rgb10a2"
    assert all(np.array_equal(a, b) for a, b in zip(tex.levels, levels, strict=True))
    (tmp_path / "junk.ktx2").write_bytes(b"0123456789abcdef")
    with pytest.raises(FormatError, match="not a DDS or KTX2"):
        read_texture(tmp_path / "junk.ktx2")


def test_key_values_must_be_str_or_bytes(rng, tmp_path):
    with pytest.raises(ValueError, match="str or bytes"):
        ktx2.write_ktx2(tmp_path / "x.ktx2", encoded_chain(rng, "rgba8", n=2, count=1), "rgba8", {"count": 5})


def test_random_byte_flips_never_crash(good_file, tmp_path):
    data = good_file.read_bytes()
    flips = np.random.default_rng(7)
    for _ in range(300):
        broken = bytearray(data)
        for position in flips.integers(0, len(data), size=flips.integers(1, 5)):
            broken[position] = flips.integers(0, 256)
        try:
            ktx2.read_ktx2(_write(tmp_path, bytes(broken)))
        except FormatError as err:
            assert "\n" not in str(err)


def test_cubebake_key_that_is_not_json_is_a_format_error(rng, tmp_path):
    path = tmp_path / "j.ktx2"
    for value in ("{not json", "[" * 100000 + "]" * 100000):
        ktx2.write_ktx2(path, encoded_chain(rng, "rgba8", n=2, count=1), "rgba8", {"cubebake": value})
        with pytest.raises(FormatError, match="JSON"):
            ktx2.read_ktx2(path)


# -- The cubebake key: every field checked ------------------------------------------------------


def _meta(**changes) -> str:
    """The cubebake key of a 3-level rgba8 file with ``changes`` (None deletes a key), as JSON text."""
    meta = json.loads(ktx2.cubebake_metadata("rgba8", 4.0, 3, role="specular", mip_level_in="alpha"))
    for key, value in changes.items():
        if value is None:
            del meta[key]
        else:
            meta[key] = value
    return json.dumps(meta)


@pytest.mark.parametrize(
    "value,message",
    [
        (_meta(encoding=["rgba8"]), "'encoding' is a list"),
        (_meta(encoding={"a": 1}), "'encoding' is an object"),
        (_meta(encoding="rgba9"), "'encoding' is 'rgba9'"),
        (
            _meta(encoding="rgb9e5"),
            r"'encoding' is 'rgb9e5' \(VK_FORMAT_E5B9G9R9_UFLOAT_PACK32\), the file is VK_FORMAT_R8G8B8A8_UNORM",
        ),
        (_meta(encoding=None), "'encoding' is missing"),
        (_meta(range="4"), "'range' is a string"),
        (_meta(range=True), "'range' is a boolean"),
        (_meta(range=[4]), "'range' is a list"),
        (_meta(range=0), "'range' is 0"),
        (_meta(range=-2.5), "'range' is -2.5"),
        (_meta(range=1e39), "'range' is 1e\\+39"),
        (_meta(range=10**400), "'range' is 1000000"),
        (_meta(range=None), "'range' is missing"),
        (_meta().replace('"range": 4.0', '"range": 1e999'), "1e999"),
        (_meta().replace('"range": 4.0', '"range": Infinity'), "Infinity"),
        (_meta().replace('"range": 4.0', '"range": NaN'), "NaN"),
        (_meta().replace('"range": 4.0', '"range": -Infinity'), "-Infinity"),
        (_meta(mip_count=2), "'mip_count' is 2, the file has 3 levels"),
        (_meta(mip_count=3.0), "'mip_count' is 3.0"),
        (_meta(mip_count="3"), "'mip_count' is a string"),
        (_meta(mip_count=None), "'mip_count' is missing"),
        (_meta(transfer="srgb"), "'transfer' is 'srgb', rgba8 is 'gamma2.2'"),
        (_meta(transfer=7), "'transfer' is a number"),
        (_meta(alpha="multiplier"), "'alpha' is 'multiplier', rgba8 is 'level'"),
        (_meta(role="diffuse"), "'role' is 'diffuse'"),
        (_meta(role=["specular"]), "'role' is a list"),
        (_meta(mip_level_in=3), "'mip_level_in' is a number"),
        (_meta(mip_level_in=""), "'mip_level_in' is an empty string"),
        ('{"range": 4.0, "range": 5.0}', "'range' appears twice"),
        ("[]", "not a JSON object"),
        ('"rgba8"', "not a JSON object"),
        ("4", "not a JSON object"),
        (b"\xff\xfe{}\0", "not NUL-terminated UTF-8 text"),
        (b"{}", "not NUL-terminated UTF-8 text"),
    ],
)
def test_cubebake_key_fields_are_checked(rng, tmp_path, value, message):
    path = tmp_path / "meta.ktx2"
    ktx2.write_ktx2(path, encoded_chain(rng, "rgba8", n=4, count=3), "rgba8", {"cubebake": value})
    with pytest.raises(FormatError, match=message) as info:
        ktx2.read_ktx2(path)
    text = str(info.value)
    assert text.startswith(f"{path}: the 'cubebake' key") and "\n" not in text and "write the file again" in text


def test_cubebake_key_extra_fields_are_kept(rng, tmp_path):
    path = tmp_path / "meta.ktx2"
    ktx2.write_ktx2(
        path, encoded_chain(rng, "rgba8", n=4, count=3), "rgba8", {"cubebake": _meta(future={"x": [1, None]})}
    )
    tex = ktx2.read_ktx2(path)
    assert tex.metadata["future"] == {"x": [1, None]} and tex.metadata["range"] == 4.0
