"""Reading one image: formats, channel policy, sRGB decoding, bad texels and every bad file."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from cubebake.errors import InputError
from cubebake.io.exr import write_exr
from cubebake.io.read import ReplacedTexelsWarning, read_image, srgb_to_linear
from cubebake.settings import MAX_INPUT_TEXELS
from tests.conftest import SAMPLES
from tests.imagefiles import truncate, write_oiio, write_radiance_header


def test_exr_round_trip_is_exact_to_half(tmp_path, rng):
    px = rng.uniform(0, 100, (5, 10, 3)).astype(np.float32)
    write_exr(tmp_path / "a.exr", px)
    img = read_image(tmp_path / "a.exr")
    assert img.pixels.dtype == np.float32 and img.pixels.shape == (5, 10, 3)
    np.testing.assert_array_equal(img.pixels, px.astype(np.float16).astype(np.float32))
    assert img.file_format == "openexr" and img.replaced == 0 and img.metadata["envmap"] is None


def test_hdr_round_trip_to_rgbe_precision(tmp_path, rng):
    px = rng.uniform(0.01, 1000, (4, 8, 3)).astype(np.float32)
    write_exr(tmp_path / "a.hdr", px)
    img = read_image(tmp_path / "a.hdr")
    assert img.file_format == "hdr"
    # RGBE: one shared exponent, 8-bit mantissas: error relative to the texel's largest channel
    err = np.abs(img.pixels - px) / px.max(axis=-1, keepdims=True)
    assert err.max() <= 2**-7


def test_float_tiff_is_linear(tmp_path, rng):
    px = rng.uniform(0, 10, (4, 6, 3)).astype(np.float32)
    write_oiio(tmp_path / "a.tif", px, "float")
    np.testing.assert_array_equal(read_image(tmp_path / "a.tif").pixels, px)


def pfm_bytes(px: np.ndarray, little: bool = True, header: bytes | None = None) -> bytes:
    """A PFM by hand, per the format: "PF" (3 channels) or "Pf" (1), width height, a scale whose
    sign gives the byte order (negative: little endian), then the rows bottom to top."""
    h, w, c = px.shape
    if header is None:
        header = b"%s\n%d %d\n%s\n" % (b"PF" if c == 3 else b"Pf", w, h, b"-1.0" if little else b"1.0")
    return header + px[::-1].astype("<f4" if little else ">f4").tobytes()


@pytest.mark.parametrize("channels", [3, 1], ids=["colour", "grey"])
@pytest.mark.parametrize("little", [True, False], ids=["little-endian", "big-endian"])
def test_pfm_is_read_top_row_first_like_the_same_exr(tmp_path, rng, channels, little):
    px = rng.uniform(0, 100, (4, 6, channels)).astype(np.float32)
    px[0, 0] = 1e30  # the top-left texel, far from the others
    (tmp_path / "a.pfm").write_bytes(pfm_bytes(px, little))
    write_oiio(tmp_path / "a.exr", px, "float")
    got, want = read_image(tmp_path / "a.pfm"), read_image(tmp_path / "a.exr")
    np.testing.assert_array_equal(got.pixels, np.repeat(px, 3 // channels, axis=2))
    np.testing.assert_array_equal(got.pixels, want.pixels)
    assert got.pixels.dtype == np.float32 and got.pixels.flags.c_contiguous and got.pixels.flags.writeable
    assert got.metadata == want.metadata  # the same keys and values as any float file
    assert got.file_format == "pnm" and got.replaced == 0


@pytest.mark.parametrize("channels", [3, 1], ids=["colour", "grey"])
def test_pfm_written_by_openimageio_is_read_top_row_first(tmp_path, rng, channels):
    px = rng.uniform(0, 100, (5, 3, channels)).astype(np.float32)
    write_oiio(tmp_path / "oiio.pfm", px, "float")
    write_oiio(tmp_path / "oiio.exr", px, "float")
    got = read_image(tmp_path / "oiio.pfm")
    np.testing.assert_array_equal(got.pixels, np.repeat(px, 3 // channels, axis=2))
    np.testing.assert_array_equal(got.pixels, read_image(tmp_path / "oiio.exr").pixels)


@pytest.mark.parametrize(
    "header",
    [
        b"PF 6 4 -1\n",  # one line
        b"PF\t6\t4\t-1.000000\n",  # tabs
        b"PF\r\n6 4\r\n-1.0\r\n",  # CR LF line ends
        b"PF\n# written by hand\n6 4 # width height\n-1\n",  # netpbm-style comments
        b"PF\n  6\n\n 4\n-2.5 ",  # blank lines, a scale of -2.5, one space
        b"PF\n6 4\n-1e0\x0c",  # exponent form, form feed
    ],
    ids=["one-line", "tabs", "crlf", "comments", "blanks", "exponent"],
)
def test_pfm_header_variants(tmp_path, rng, header):
    px = rng.uniform(0, 100, (4, 6, 3)).astype(np.float32)
    (tmp_path / "v.pfm").write_bytes(pfm_bytes(px, header=header))
    np.testing.assert_array_equal(read_image(tmp_path / "v.pfm").pixels, px)


def test_pfm_follows_the_read_policy(tmp_path, monkeypatch):
    px = np.ones((4, 8, 3), np.float32)
    px[1, 2] = [np.nan, 1, 1]
    px[3, 0, 2] = -1.0
    (tmp_path / "bad.pfm").write_bytes(pfm_bytes(px))
    with pytest.warns(ReplacedTexelsWarning, match=r"bad\.pfm: 2 texel\(s\) with NaN"):
        img = read_image(tmp_path / "bad.pfm")
    assert img.replaced == 2 and img.pixels[1, 2].tolist() == [0, 0, 0] and img.pixels[3, 0].tolist() == [0, 0, 0]
    # the size limit comes before any pixel is read: this header has no pixels at all
    (tmp_path / "huge.pfm").write_bytes(b"PF\n60000 30000\n-1\n")
    with pytest.raises(InputError, match=r"huge\.pfm: image of 60000 x 30000 texels is larger than the limit"):
        read_image(tmp_path / "huge.pfm")
    monkeypatch.setattr("cubebake.io.read.MAX_INPUT_TEXELS", 40)
    with pytest.raises(InputError, match=r"bad\.pfm: image of 8 x 4 texels is larger than the limit of 40"):
        read_image(tmp_path / "bad.pfm", texels_before=10)  # the other faces of a pattern count too
    (tmp_path / "zero.pfm").write_bytes(b"PF\n0 4\n-1\n")
    with pytest.raises(InputError, match=r"zero\.pfm: image has zero size \(0 x 4\)"):
        read_image(tmp_path / "zero.pfm")


def test_truncated_pfm(tmp_path):
    data = pfm_bytes(np.ones((4, 6, 3), np.float32))
    header = len(b"PF\n6 4\n-1.0\n")
    fix = r"; export or download the file again"
    for cut in range(3, len(data)):
        (tmp_path / "cut.pfm").write_bytes(data[:cut])
        if cut < header - 1:
            pattern = r"cut\.pfm: PFM header is broken: the file ends (before|within) the (width|height|scale)"
        elif cut == header - 1:
            pattern = r"cut\.pfm: PFM header is broken: the file ends within the scale .*before any pixel data"
        else:
            pattern = (
                rf"cut\.pfm: PFM pixel data is truncated: {cut - header} bytes after the header, where "
                r"6 x 4 texels of 3 float32 channel\(s\) need 288"
            )
        with pytest.raises(InputError, match=pattern + ".*" + fix):
            read_image(tmp_path / "cut.pfm")
    (tmp_path / "long.pfm").write_bytes(data + b"trailing bytes are ignored")
    np.testing.assert_array_equal(read_image(tmp_path / "long.pfm").pixels, 1.0)


@pytest.mark.parametrize(
    "header,problem",
    [
        (b"PF\nsix 4\n-1\n", r"the width 'six' is not a whole number"),
        (b"PF\n6 -4\n-1\n", r"the height '-4' is not a whole number"),
        (b"PF\n6 4.5\n-1\n", r"the height '4\.5' is not a whole number"),
        (b"PF\n6 4\nlittle\n", r"the scale 'little' is not a number"),
        (b"PF\n6 4\n0.0\n", r"the scale is '0\.0'; its sign must give the byte order"),
        (b"PF\n6 4\nnan\n", r"the scale is 'nan'; its sign must give the byte order"),
        (b"PF\n6 4\n-1#x\n", r"the scale must be followed by one whitespace character"),
        (b"PF\n" + b"#" * 5000 + b"\n6 4\n-1\n", r"no complete header in the first 4096 bytes"),
    ],
    ids=["width", "negative", "fraction", "scale-word", "scale-zero", "scale-nan", "comment-after-scale", "too-long"],
)
def test_bad_pfm_header(tmp_path, header, problem):
    (tmp_path / "bad.pfm").write_bytes(header + bytes(6 * 4 * 12))
    with pytest.raises(InputError, match=r"bad\.pfm: PFM header is broken: " + problem + r".*; export or download"):
        read_image(tmp_path / "bad.pfm")


def test_8bit_png_is_decoded_with_the_exact_srgb_curve(tmp_path):
    codes = np.array([0, 1, 10, 11, 128, 200, 255], np.uint8)
    px = np.repeat(codes[None, :, None], 3, axis=2)
    write_oiio(tmp_path / "a.png", px, "uint8")
    img = read_image(tmp_path / "a.png")
    c = codes / 255.0
    want = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    np.testing.assert_allclose(img.pixels[0, :, 0], want, rtol=1e-6, atol=1e-9)
    assert img.metadata["srgb_decoded"]
    np.testing.assert_allclose(srgb_to_linear([0.04045, 1.0]), [0.04045 / 12.92, 1.0])


def test_grey_becomes_rgb_and_alpha_is_dropped(tmp_path, rng):
    grey = rng.uniform(0, 5, (3, 6, 1)).astype(np.float32)
    write_oiio(tmp_path / "g.exr", grey, "float")
    img = read_image(tmp_path / "g.exr")
    np.testing.assert_array_equal(img.pixels, np.repeat(grey, 3, axis=2))
    rgba = rng.uniform(0, 5, (3, 6, 4)).astype(np.float32)
    write_oiio(tmp_path / "a.exr", rgba, "float")
    np.testing.assert_array_equal(read_image(tmp_path / "a.exr").pixels, rgba[..., :3])


def test_two_channels_are_refused(tmp_path):
    write_oiio(tmp_path / "two.exr", np.ones((4, 8, 2), np.float32), "float")
    with pytest.raises(InputError, match=r"two\.exr: image has 2 channels .*save it with 1, 3 or 4 channels"):
        read_image(tmp_path / "two.exr")


def test_nan_inf_and_negatives_are_replaced_with_a_warning(tmp_path):
    px = np.ones((4, 8, 3), np.float32)
    px[0, 0, 0] = np.nan
    px[1, 2, 1] = np.inf
    px[2, 3, 2] = -1.0
    px[3, 4] = [-np.inf, np.nan, -2]
    write_oiio(tmp_path / "bad.exr", px, "float")
    with pytest.warns(
        ReplacedTexelsWarning, match=r"bad\.exr: 4 texel\(s\) with NaN, infinite or negative values were set to 0"
    ):
        img = read_image(tmp_path / "bad.exr")
    assert img.replaced == 4
    assert np.all(np.isfinite(img.pixels)) and img.pixels.min() == 0.0
    for j, i in ((0, 0), (1, 2), (2, 3), (3, 4)):
        np.testing.assert_array_equal(img.pixels[j, i], 0.0)
    assert np.count_nonzero(img.pixels == 0) == 12


def test_clean_file_gives_no_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        img = read_image(SAMPLES / "studio.exr")
    assert img.replaced == 0 and img.pixels.shape == (128, 256, 3)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match=r"nope\.exr: file not found; check the path"):
        read_image(tmp_path / "nope.exr")


def test_folder_is_not_a_file(tmp_path):
    with pytest.raises(InputError, match="is a folder, not an image file"):
        read_image(tmp_path)


def test_unreadable_file(tmp_path):
    (tmp_path / "junk.exr").write_bytes(b"this is not an image at all")
    with pytest.raises(InputError, match=r"junk\.exr: cannot read the image \(.*\); pass an \.hdr, \.exr"):
        read_image(tmp_path / "junk.exr")


@pytest.mark.parametrize("name", ["sun_sky.hdr", "studio.exr"])
def test_truncated_file(tmp_path, name):
    src = tmp_path / ("big" + name[-4:])
    # a file large enough that truncation cuts pixel data, not the header
    px = np.random.default_rng(3).uniform(0, 10, (256, 512, 3)).astype(np.float32)
    write_exr(src, px)
    truncate(src, tmp_path / name, 0.5)
    with pytest.raises(InputError, match=rf"{name}: cannot read the pixels, the file is truncated or damaged"):
        read_image(tmp_path / name)


def test_zero_size(tmp_path):
    write_radiance_header(tmp_path / "zero.hdr", 0, 0)
    with pytest.raises(InputError, match=r"zero\.hdr: .*(zero size|at least 1x1)"):
        read_image(tmp_path / "zero.hdr")


def test_absurd_size_is_refused_before_reading(tmp_path, monkeypatch):
    # OpenImageIO 3.2 refuses a huge header on a tiny file itself, 3.1 leaves it to cubebake's cap
    write_radiance_header(tmp_path / "huge.hdr", 60000, 30000, b"\0" * 64)
    with pytest.raises(
        InputError,
        match=r"huge\.hdr: (cannot read the image \(.*(corrupt|exceed).*\)|"
        r"image of 60000 x 30000 texels is larger than the limit)",
    ):
        read_image(tmp_path / "huge.hdr")
    # cubebake's own cap (a real 16k x 8k file is too slow for a unit test: lower the cap)
    assert MAX_INPUT_TEXELS == 16384 * 8192
    monkeypatch.setattr("cubebake.io.read.MAX_INPUT_TEXELS", 1000)
    with pytest.raises(
        InputError,
        match=r"sun_sky\.hdr: image of 256 x 128 texels is larger than the limit of 1000 texels; downsample it first",
    ):
        read_image(SAMPLES / "sun_sky.hdr")
