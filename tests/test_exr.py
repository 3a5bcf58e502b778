"""OpenEXR output: images, and the tiled MIP-mapped cube read back by OpenImageIO and OpenEXR."""

from __future__ import annotations

import time

import numpy as np
import pytest

from cubebake.errors import FormatError, OutputError
from cubebake.io.exr import (
    exr_cube_level_images,
    exr_level_shapes,
    exr_stack_to_faces,
    faces_to_exr_stack,
    read_exr_cube,
    write_exr,
)
from cubebake.outputs import write_exr_cube
from cubebake.resample import complete_chain, reduce_cube
from tests.conftest import SAMPLES, shared_envmap


def chain(rng, n: int, count: int, c: int) -> list[np.ndarray]:
    return [rng.uniform(0, 50, (6, max(n >> m, 1), max(n >> m, 1), c)).astype(np.float32) for m in range(count)]


def as_half(a: np.ndarray) -> np.ndarray:
    return a.astype(np.float16).astype(np.float32)


def oiio_levels(path) -> list[np.ndarray]:
    """Every MIP level as stored (EXR orientation), read with OpenImageIO."""
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    out = []
    m = 0
    while inp.seek_subimage(0, m):  # not oiio:miplevels, which OpenImageIO 3.1 does not report
        s = inp.spec()
        out.append(inp.read_image(0, m, 0, s.nchannels, "float").reshape(s.height, s.width, s.nchannels))
        m += 1
    inp.close()
    return out


@pytest.mark.parametrize("n,count,c", [(16, 5, 4), (16, 2, 3), (12, 4, 4), (1, 1, 4), (8, 1, 3)])
def test_cube_chain_round_trip(tmp_path, rng, n, count, c):
    levels = chain(rng, n, count, c)
    path = tmp_path / "cube.exr"
    write_exr_cube(path, levels)
    back = read_exr_cube(path)
    assert len(back) == count
    for want, got in zip(levels, back):
        assert got.shape == want.shape and got.dtype == np.float32
        np.testing.assert_array_equal(got, as_half(want))
    # every stored EXR level, with OpenImageIO: the given ones in OpenEXR's orientation
    stored = oiio_levels(path)
    assert [(a.shape[1], a.shape[0]) for a in stored] == exr_level_shapes(n)
    assert len(stored) == (6 * n).bit_length()
    for m, want in enumerate(levels):
        k = 6 * want.shape[1]
        np.testing.assert_array_equal(stored[m][:k], as_half(faces_to_exr_stack(want)))
        np.testing.assert_array_equal(stored[m][k:], 0.0)  # ROUND_DOWN padding rows of odd sizes
    # the completion of a short chain: solid-angle area averages of the level above
    full = exr_cube_level_images(complete_chain(levels))
    for m in range(count, n.bit_length()):
        prev = np.stack([f for f in read_exr_cube_level(full, m - 1)])
        np.testing.assert_allclose(
            stored[m][: 6 * max(n >> m, 1)], as_half(faces_to_exr_stack(reduce_cube(prev, max(n >> m, 1)))), rtol=2e-3
        )


def read_exr_cube_level(images, m):
    return exr_stack_to_faces(images[m])


def test_openexr_bindings_read_the_same_file(tmp_path, rng):
    import OpenEXR

    levels = chain(rng, 16, 5, 4)
    path = tmp_path / "cube.exr"
    write_exr_cube(path, levels)
    part = OpenEXR.File(str(path)).parts[0]
    header = part.header
    assert header["envmap"] == OpenEXR.ENVMAP_CUBE
    tiles = header["tiles"]
    assert (tiles.xSize, tiles.ySize) == (64, 64)
    assert tiles.mode == OpenEXR.MIPMAP_LEVELS and tiles.roundingMode == OpenEXR.ROUND_DOWN
    assert header["cubebake:levels"] == 5
    assert "capDate" not in header  # no timestamp
    # the bindings (OpenEXR 3.5) read level 0 of a MIP-mapped file; the other levels are
    # checked with OpenImageIO above
    rgba = part.channels["RGBA"].pixels
    assert rgba.dtype == np.float16 and rgba.shape == (96, 16, 4)
    np.testing.assert_array_equal(rgba.astype(np.float32), as_half(faces_to_exr_stack(levels[0])))


@pytest.mark.slow
def test_same_levels_same_bytes(tmp_path, rng):
    levels = chain(rng, 8, 4, 4)
    write_exr_cube(tmp_path / "a.exr", levels)
    time.sleep(1.1)  # a timestamp in the header would differ now
    write_exr_cube(tmp_path / "b.exr", levels)
    assert (tmp_path / "a.exr").read_bytes() == (tmp_path / "b.exr").read_bytes()
    write_exr(tmp_path / "c.exr", levels[0][0])
    write_exr(tmp_path / "d.exr", levels[0][0])
    assert (tmp_path / "c.exr").read_bytes() == (tmp_path / "d.exr").read_bytes()


def test_float_cube(tmp_path, rng):
    levels = chain(rng, 4, 3, 3)
    write_exr_cube(tmp_path / "f.exr", levels, half=False)
    for want, got in zip(levels, read_exr_cube(tmp_path / "f.exr")):
        np.testing.assert_array_equal(got, want)


def test_reads_the_shared_openexr_cube():
    levels = read_exr_cube(shared_envmap("openexr_KernerEnvCube.exr"))
    assert [lvl.shape[1] for lvl in levels] == [256 >> m for m in range(9)]
    assert all(lvl.shape[3] == 4 for lvl in levels)
    # level 1 is (close to) the area average of level 0, which checks per-level reading
    ratio = levels[1].mean() / levels[0].mean()
    assert abs(ratio - 1) < 0.05


def test_bad_chains_and_paths(tmp_path, rng):
    with pytest.raises(ValueError, match="level 1 must have shape"):
        write_exr_cube(tmp_path / "x.exr", [np.zeros((6, 8, 8, 4), np.float32), np.zeros((6, 3, 3, 4), np.float32)])
    with pytest.raises(ValueError, match="3 | 4"):
        write_exr_cube(tmp_path / "x.exr", [np.zeros((6, 8, 8, 2), np.float32)])
    with pytest.raises(OutputError, match=r"x\.hdr: an OpenEXR cube map must be named \.exr"):
        write_exr_cube(tmp_path / "x.hdr", chain(rng, 4, 1, 4))
    with pytest.raises(OutputError, match="output folder does not exist"):
        write_exr_cube(tmp_path / "nope" / "x.exr", chain(rng, 4, 1, 4))
    with pytest.raises(OutputError, match=r"cannot write \.png; name the output \.exr or \.hdr"):
        write_exr(tmp_path / "x.png", np.zeros((2, 2, 3), np.float32))
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    with pytest.raises(FormatError, match="is not an OpenEXR cube map"):
        read_exr_cube(SAMPLES / "studio.exr")


def test_write_exr_and_hdr(tmp_path, rng):
    from cubebake.io.read import read_image

    img = rng.uniform(0, 10, (6, 10, 4)).astype(np.float32)
    write_exr(tmp_path / "a.exr", img)
    write_exr(tmp_path / "a.hdr", img)
    np.testing.assert_array_equal(read_image(tmp_path / "a.exr").pixels, as_half(img[..., :3]))
    err = np.abs(read_image(tmp_path / "a.hdr").pixels - img[..., :3]) / img[..., :3].max(axis=-1, keepdims=True)
    assert err.max() <= 2**-7


# -- The cubebake:levels attribute read back is checked ------------------------------------------


@pytest.mark.parametrize(
    "value,message",
    [
        ("many", r"cubebake:levels is 'many'; it must be an integer in 1 .. 4"),
        (2.0, r"cubebake:levels is 2.0; it must be an integer in 1 .. 4"),
        (0, r"cubebake:levels is 0; it must be an integer in 1 .. 4"),
        (-3, r"cubebake:levels is -3; it must be an integer in 1 .. 4"),
        (9, r"cubebake:levels is 9; it must be an integer in 1 .. 4"),
    ],
)
def test_levels_attribute_is_checked(tmp_path, rng, value, message):
    import OpenImageIO as oiio

    path = tmp_path / "c.exr"
    write_exr_cube(path, chain(rng, 8, 4, 4))
    # the same file with the attribute replaced: copied level by level through OpenImageIO
    inp = oiio.ImageInput.open(str(path))
    out = oiio.ImageOutput.create(str(tmp_path / "d.exr"))
    m = 0
    while inp.seek_subimage(0, m):
        spec = inp.spec()
        pixels = inp.read_image(0, m, 0, spec.nchannels, "float")
        spec.attribute("cubebake:levels", value)
        assert out.open(str(tmp_path / "d.exr"), spec, "create" if m == 0 else "appendmiplevel")
        assert out.write_image(pixels)
        m += 1
    out.close()
    inp.close()
    with pytest.raises(FormatError, match=message) as info:
        read_exr_cube(tmp_path / "d.exr")
    assert str(info.value).startswith(str(tmp_path / "d.exr"))


def test_cube_flag_on_an_image_that_is_no_cube(tmp_path):
    from cubebake.inspect import inspect_file

    path = tmp_path / "flat.exr"
    write_exr(path, np.ones((4, 4, 3), np.float32), attributes={"textureformat": "CubeFace Environment"})
    with pytest.raises(FormatError, match=r"flat.exr: is marked as a cube map .* but none of its 1 level"):
        inspect_file(path)
    with pytest.raises(FormatError, match=r"flat.exr: is marked as a cube map"):
        read_exr_cube(path)


def _patched_attribute(data: bytes, name: bytes, type_name: bytes, value: bytes, size: int | None = None) -> bytes:
    """The EXR ``data`` with attribute ``name`` rewritten as type_name / size / value."""
    import struct

    at = data.index(name + b"\0")
    type_end = data.index(b"\0", at + len(name) + 1)
    (old_size,) = struct.unpack_from("<i", data, type_end + 1)
    end = type_end + 5 + old_size
    size = len(value) if size is None else size
    return data[:at] + name + b"\0" + type_name + b"\0" + struct.pack("<i", size) + value + data[end:]


def test_openimageio_messages_that_are_not_utf8(tmp_path, rng):
    """OpenImageIO quotes a broken header's bytes in its message, and its binding then raises
    UnicodeDecodeError from geterror(): every reader still gives one FormatError / InputError."""
    from cubebake.errors import InputError
    from cubebake.inspect import inspect_file
    from cubebake.layouts import load_envmap

    write_exr_cube(tmp_path / "c.exr", chain(rng, 8, 4, 4))
    path = tmp_path / "bad.exr"
    path.write_bytes(
        _patched_attribute((tmp_path / "c.exr").read_bytes(), b"cubebake:levels", b"\xb3nt", b"\4\0\0\0", size=1000)
    )
    for read in (read_exr_cube, inspect_file, load_envmap):
        with pytest.raises(InputError, match=r"bad.exr: .*EXR Error"):
            read(path)


def test_textureformat_of_another_type(tmp_path, rng):
    """A header whose textureformat has a type OpenImageIO does not know: it hands out the value
    as a uint8 array, which is no string."""
    from cubebake.inspect import inspect_file
    from cubebake.layouts import load_envmap

    write_exr_cube(tmp_path / "c.exr", chain(rng, 8, 4, 4))
    path = tmp_path / "odd.exr"
    path.write_bytes(
        _patched_attribute((tmp_path / "c.exr").read_bytes(), b"textureformat", b"strinq", b"CubeFace Environment")
    )
    with pytest.raises(FormatError, match="odd.exr: is not an OpenEXR cube map"):
        read_exr_cube(path)
    assert load_envmap(path).layout == "vstrip"  # no longer marked as a cube: its 1:6 shape decides
    assert not inspect_file(path)["is_cube"]


def test_absurd_tile_size_is_refused_before_reading(tmp_path, rng):
    """A tile of 64 x 2**20 texels for a 4 x 24 image: OpenImageIO would allocate a 1 GiB tile
    buffer and take seconds; every reader refuses it from the header."""
    import struct
    import time

    from cubebake.inspect import inspect_file
    from cubebake.layouts import load_envmap

    write_exr_cube(tmp_path / "c.exr", chain(rng, 4, 3, 3))
    path = tmp_path / "tiles.exr"
    path.write_bytes(
        _patched_attribute(
            (tmp_path / "c.exr").read_bytes(), b"tiles", b"tiledesc", struct.pack("<IIB", 64, 1 << 20, 1)
        )
    )
    began = time.perf_counter()
    for read in (read_exr_cube, inspect_file, load_envmap):
        with pytest.raises(FormatError, match=r"tiles.exr: tiles of 64 x 1048576 texels for a 4 x 24 image"):
            read(path)
    assert time.perf_counter() - began < 1.0
