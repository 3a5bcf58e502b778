"""DDS cube maps: write -> read byte-exact for every encoding, header fields, OpenImageIO, broken files."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from chains import encoded_chain

from cubebake import encode as E
from cubebake.errors import FormatError, SettingsError
from cubebake.io import dds
from cubebake.settings import ENCODINGS

ALL = list(ENCODINGS) + ["r8"]


@pytest.mark.parametrize("encoding", ALL)
def test_write_read_round_trip_is_byte_exact(encoding, rng, tmp_path):
    levels = encoded_chain(rng, encoding)
    path = tmp_path / "cube.dds"
    dds.write_dds(path, levels, encoding)
    tex = dds.read_dds(path)
    assert (tex.container, tex.face_size, tex.mip_count, tex.is_cube, tex.legacy) == ("dds", 8, 4, True, False)
    assert tex.dxgi_format == E.ALL_SPECS[encoding].dxgi_format
    assert tex.encoding == ("rgba8" if encoding == "rgbm" else encoding)
    for got, want in zip(tex.levels, levels, strict=True):
        np.testing.assert_array_equal(got, want)
    first = path.read_bytes()
    dds.write_dds(path, levels, encoding)
    assert path.read_bytes() == first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cube.dds"]  # atomic: no temporary left


@pytest.mark.parametrize("encoding", ["rgba8", "rgbm", "r8"])
def test_legacy_round_trip(encoding, rng, tmp_path):
    levels = encoded_chain(rng, encoding, n=4, count=3)
    path = tmp_path / "legacy.dds"
    dds.write_dds(path, levels, encoding, legacy=True)
    tex = dds.read_dds(path)
    assert tex.legacy and tex.mip_count == 3
    for got, want in zip(tex.levels, levels, strict=True):
        np.testing.assert_array_equal(got, want)
    assert len(path.read_bytes()) == 128 + 6 * sum(n * n * levels[0].shape[3] for n in (4, 2, 1))


@pytest.mark.parametrize("encoding", ["rgba8-srgb", "rgb10a2", "rgba16f", "rgb9e5"])
def test_legacy_refuses_formats_it_cannot_describe(encoding, rng, tmp_path):
    with pytest.raises(SettingsError, match="legacy"):
        dds.write_dds(tmp_path / "x.dds", encoded_chain(rng, encoding, n=2, count=1), encoding, legacy=True)
    assert not list(tmp_path.iterdir())


def test_header_fields(rng, tmp_path):
    path = tmp_path / "h.dds"
    dds.write_dds(path, encoded_chain(rng, "rgba16f", n=8, count=4), "rgba16f")
    data = path.read_bytes()
    size, flags, height, width, pitch, depth, count = struct.unpack_from("<7I", data, 4)
    assert (size, height, width, pitch, depth, count) == (124, 8, 8, 64, 0, 4)
    assert flags == 0x1 | 0x2 | 0x4 | 0x8 | 0x1000 | 0x20000
    caps, caps2 = struct.unpack_from("<II", data, 108)
    assert caps == 0x8 | 0x1000 | 0x400000
    assert caps2 == 0x200 | 0x400 | 0x800 | 0x1000 | 0x2000 | 0x4000 | 0x8000
    assert data[84:88] == b"DX10"
    assert struct.unpack_from("<5I", data, 128) == (10, 3, 0x4, 1, 4)
    assert len(data) == 148 + 6 * 8 * (64 + 16 + 4 + 1)
    # face-major data: face 1 starts after all four levels of face 0
    tex = dds.read_dds(path)
    face1 = data[148 + 8 * 85 : 148 + 8 * 85 + 8 * 64]
    assert face1 == tex.levels[0][1].tobytes()


def test_single_level_omits_the_mipmap_cap(rng, tmp_path):
    path = tmp_path / "one.dds"
    dds.write_dds(path, encoded_chain(rng, "rgba8", n=4, count=1), "rgba8")
    (caps,) = struct.unpack_from("<I", path.read_bytes(), 108)
    assert caps == 0x8 | 0x1000
    assert dds.read_dds(path).mip_count == 1


# -- OpenImageIO's own DDS reader ----------------------------------------------------------------


def _oiio_level0(path, n):
    oiio = pytest.importorskip("OpenImageIO")
    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    try:
        spec = inp.spec()
        assert spec.get_string_attribute("textureformat") == "CubeFace Environment"
        # OIIO presents the cube as one image of the six faces stacked vertically, +X at the top
        assert (spec.width, spec.height, spec.nchannels) == (n, 6 * n, 4)
        assert spec.get_string_attribute("dds:CubeMapSides") == "+x -x +y -y +z -z"
        pixels = inp.read_image(0, 0, 0, 4, "uint8")
        assert pixels is not None, inp.geterror()
    finally:
        inp.close()
    return np.asarray(pixels).reshape(6, n, n, 4)


@pytest.mark.parametrize(
    "encoding,legacy", [("rgba8", False), ("rgba8", True), ("rgba8-srgb", False), ("rgb10a2", False)]
)
def test_openimageio_reads_our_cube_faces(encoding, legacy, rng, tmp_path):
    n = 16
    levels = encoded_chain(rng, encoding, n=n, count=5)
    path = tmp_path / f"{encoding}.dds"
    dds.write_dds(path, levels, encoding, legacy=legacy)
    faces = _oiio_level0(path, n)
    if encoding == "rgb10a2":
        # OIIO hands 10-bit channels out as their top 8 bits and the 2-bit alpha as a * 85
        word = levels[0].view("<u4")[..., 0].astype(np.int64)
        want = np.stack([((word >> (10 * c)) & 0x3FF) >> 2 for c in range(3)] + [(word >> 30) * 85], axis=-1)
    else:
        want = levels[0]
    np.testing.assert_array_equal(faces.astype(np.int64), want.astype(np.int64))


# -- Broken files ---------------------------------------------------------------------------------


@pytest.fixture
def good_file(rng, tmp_path):
    path = tmp_path / "good.dds"
    dds.write_dds(path, encoded_chain(rng, "rgba8", n=4, count=3), "rgba8")
    return path


def _write(tmp_path, data: bytes):
    path = tmp_path / "broken.dds"
    path.write_bytes(data)
    return path


def _read_bytes_as_dds(tmp_path, data: bytes):
    path = tmp_path / "broken.dds"
    path.write_bytes(data)
    return dds.read_dds(path)


@pytest.mark.slow
def test_truncation_at_every_offset_is_a_format_error(good_file, tmp_path):
    data = good_file.read_bytes()
    for cut in range(len(data)):
        with pytest.raises(FormatError, match="broken.dds"):
            _read_bytes_as_dds(tmp_path, data[:cut])
    with pytest.raises(FormatError, match="after the last level"):
        _read_bytes_as_dds(tmp_path, data + b"\0")


@pytest.mark.parametrize(
    "offset,value,message",
    [
        (0, b"DDX ", "not a DDS"),
        (4, 100, "header size"),
        (8, 0x1000, "flags"),
        (12, 5, "square"),
        (16, 0, "square"),
        (16, 1 << 20, "square"),
        (20, 7, "pitch"),
        (28, 9, "mip count"),
        (28, 2, "truncated|after the last level"),
        (76, 31, "pixel format size"),
        (84, b"DXT5", "FourCC"),
        (112, 0x1000, "not a cube map"),
        (112, 0x200 | 0x400, "lacks faces"),
        (112, 0x200 | 0xFC00 | 0x200000, "volume"),
        (128, 999, "DXGI format"),
        (132, 4, "resource dimension"),
        (136, 0, "TEXTURECUBE"),
        (140, 2, "array size"),
        (144, 5, "alpha mode"),
        (144, 0x80000000, "alpha mode"),
    ],
)
def test_flipped_header_fields_are_format_errors(good_file, tmp_path, offset, value, message):
    data = bytearray(good_file.read_bytes())
    data[offset : offset + 4] = value if isinstance(value, bytes) else struct.pack("<I", value)
    with pytest.raises(FormatError, match=message):
        _read_bytes_as_dds(tmp_path, bytes(data))


def test_any_header_word_garbage_never_crashes(good_file, tmp_path):
    data = good_file.read_bytes()
    for offset in range(0, 148, 4):
        for value in (0, 0xFFFFFFFF, 0x80000000, 1):
            broken = bytearray(data)
            broken[offset : offset + 4] = struct.pack("<I", value)
            try:
                tex = _read_bytes_as_dds(tmp_path, bytes(broken))
            except FormatError as err:
                assert "\n" not in str(err) and "broken.dds" in str(err)
            else:
                assert tex.face_size == 4  # only ignorable fields (reserved, masks of a DX10 file...) may change


def test_missing_and_folder_paths(tmp_path):
    with pytest.raises(FormatError, match="not found"):
        dds.read_dds(tmp_path / "nope.dds")
    with pytest.raises(FormatError, match="folder"):
        dds.read_dds(tmp_path)


def test_random_byte_flips_never_crash(good_file, tmp_path):
    data = good_file.read_bytes()
    flips = np.random.default_rng(7)
    for _ in range(300):
        broken = bytearray(data)
        for position in flips.integers(0, len(data), size=flips.integers(1, 5)):
            broken[position] = flips.integers(0, 256)
        try:
            dds.read_dds(_write(tmp_path, bytes(broken)))
        except FormatError as err:
            assert "\n" not in str(err)


@pytest.mark.parametrize("encoding,legacy", [("rgba8", True), ("rgba8-srgb", False)])
def test_huge_mip_count_in_a_file_openimageio_reads(rng, tmp_path, encoding, legacy):
    """OpenImageIO's DDS reader lets one seek to MIP level 2**31 of a file claiming that many
    levels, and walks them all when reading (seconds): such a header is refused before it, and
    counting levels by seeking stops at the most a w x h image can have."""
    import time

    import OpenImageIO as oiio

    from cubebake.errors import InputError
    from cubebake.io.read import mip_level_count
    from cubebake.layouts import load_envmap

    path = tmp_path / "many.dds"
    dds.write_dds(path, encoded_chain(rng, encoding, n=8, count=4), encoding, legacy=legacy)
    data = bytearray(path.read_bytes())
    struct.pack_into("<I", data, 28, 1414831606)
    path.write_bytes(bytes(data))
    began = time.perf_counter()
    with pytest.raises(FormatError, match="mip count"):
        dds.read_dds(path)
    with pytest.raises(
        InputError, match="many.dds: DDS header claims 1414831606 MIP levels, a 8 x 8 image has at most 4"
    ):
        load_envmap(path)
    inp = oiio.ImageInput.open(str(path))
    assert mip_level_count(inp) <= (47).bit_length() + 1  # 8 x 48: OpenImageIO stacks the six faces
    inp.close()
    assert time.perf_counter() - began < 1
