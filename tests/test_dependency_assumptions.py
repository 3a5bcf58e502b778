"""Every assumption cubebake (and its tests) makes about a dependency's behaviour, one test each.

docs/dependencies.md lists them: where the code relies on each, what happens when it breaks and
which test here guards it. A failure names the dependency, its installed version and what
changed, so that a new release that breaks an assumption says so here first, in one line, rather
than as a wrong picture or a numba internals traceback somewhere else.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
import threading
from importlib.metadata import version

import numpy as np
import pytest

from cubebake.io.exr import exr_level_shapes, write_exr
from cubebake.outputs import write_exr_cube
from tests.conftest import SHARED_ENVMAPS
from tests.imagefiles import truncate, write_dds_cube_rgba8, write_oiio


def about(dist: str, what: str) -> str:
    """A failure message: the dependency, its installed version, what changed."""
    return f"{dist} {version(dist)}: {what}"


def oiio():
    import OpenImageIO

    return OpenImageIO


# -- OpenImageIO ----------------------------------------------------------------------------------


def test_openimageio_reports_a_failed_open_as_none_and_geterror(tmp_path):
    """A1: ImageInput.open returns None and leaves the reason in OpenImageIO.geterror()
    (cubebake.io.read, cubebake.inspect); an unknown format's reason says 'could not find a
    format reader' (read._short turns it into 'no reader knows this file's format')."""
    (tmp_path / "junk.xyz").write_bytes(b"\x00\x01 no image format has these bytes")
    inp = oiio().ImageInput.open(str(tmp_path / "junk.xyz"))
    assert inp is None, about("OpenImageIO", "ImageInput.open of an unknown format no longer returns None")
    message = oiio().geterror()
    assert message, about("OpenImageIO", "a failed ImageInput.open leaves no message in geterror()")
    assert "could not find a format reader" in message, about(
        "OpenImageIO",
        f"an unknown format is now reported as {message!r}: read._short passes that text through "
        "(still one line) and test_user_errors' 'unknown format' case needs the new wording",
    )


def test_openimageio_reports_a_failed_write_as_none_or_false_and_geterror(tmp_path):
    """A2: ImageOutput.create returns None (message in OpenImageIO.geterror()) and open /
    write_image return False (message in out.geterror()) (cubebake.io.exr)."""
    assert oiio().ImageOutput.create(str(tmp_path / "x.notaformat")) is None, about(
        "OpenImageIO", "ImageOutput.create of an unknown extension no longer returns None"
    )
    assert oiio().geterror(), about("OpenImageIO", "a failed ImageOutput.create leaves no message in geterror()")
    out = oiio().ImageOutput.create(str(tmp_path / "x.exr"))
    opened = out.open(str(tmp_path / "no" / "such" / "folder" / "x.exr"), oiio().ImageSpec(2, 2, 3, "float"))
    assert opened is False, about(
        "OpenImageIO", f"ImageOutput.open into a missing folder returned {opened!r}, not False"
    )
    assert out.geterror(), about("OpenImageIO", "a failed ImageOutput.open leaves no message in out.geterror()")


def test_openimageio_read_image_takes_subimage_and_miplevel_explicitly(tmp_path):
    """A3: read_image(subimage, miplevel, chbegin, chend, format) reads that MIP level, as an
    ndarray (H, W, C); the short form read_image(chbegin, chend, format) reads level 0 even after
    seek_subimage(0, m), which is why cubebake.io.exr.read_exr_cube and cubebake.inspect always
    pass subimage and miplevel."""
    levels = [np.full((6, 4, 4, 4), 1.0, np.float32), np.full((6, 2, 2, 4), 2.0, np.float32)]
    write_exr_cube(tmp_path / "c.exr", levels)
    inp = oiio().ImageInput.open(str(tmp_path / "c.exr"))
    try:
        assert inp.seek_subimage(0, 1), about("OpenImageIO", "seek_subimage(0, 1) failed on a MIP-mapped EXR")
        data = inp.read_image(0, 1, 0, 4, "float")
        assert data is not None and np.shape(data) == (12, 2, 4), about(
            "OpenImageIO",
            f"read_image(0, 1, 0, 4, 'float') gave {None if data is None else np.shape(data)}, not level 1 "
            "(12, 2, 4): the argument order (subimage, miplevel, chbegin, chend, format) changed",
        )
        assert np.all(np.asarray(data)[:12] == 2.0), about("OpenImageIO", "read_image(0, 1, ...) did not read level 1")
    finally:
        inp.close()


def test_openimageio_flags_a_truncated_read(tmp_path, rng):
    """A4: reading the pixels of a truncated file returns None or sets has_error, with a message
    in geterror() (cubebake.io.read: 'the file is truncated or damaged')."""
    write_exr(tmp_path / "big.exr", rng.uniform(0, 10, (256, 512, 3)).astype(np.float32))
    truncate(tmp_path / "big.exr", tmp_path / "cut.exr", 0.5)
    inp = oiio().ImageInput.open(str(tmp_path / "cut.exr"))
    assert inp is not None, about("OpenImageIO", "a half-truncated EXR no longer opens (its header is whole)")
    try:
        data = inp.read_image(0, 0, 0, 3, "float")
        assert data is None or inp.has_error, about(
            "OpenImageIO",
            "read_image of a truncated EXR returned pixels without has_error: damaged files would be baked",
        )
        assert inp.geterror() or oiio().geterror(), about("OpenImageIO", "a failed read_image leaves no message")
    finally:
        inp.close()


def test_openimageio_writes_the_mip_mapped_cube_exr(tmp_path, rng):
    """A5: the writer of cubebake.io.exr.write_exr_cube: supports('mipmap'), open modes 'create'
    then 'appendmiplevel', 'openexr:roundingmode' 0 = ROUND_DOWN (level sizes of a 12-texel face),
    64 x 64 tiles, zip, 'textureformat' 'CubeFace Environment' read back as such, and a file that
    is complete once close() returns (OpenImageIO 3.0 left it empty). Its levels are counted by
    seeking until seek_subimage fails, which leaves no error (read.mip_level_count: OpenImageIO
    3.1 has no 'oiio:miplevels' attribute)."""
    out = oiio().ImageOutput.create(str(tmp_path / "x.exr"))
    assert out.supports("mipmap"), about("OpenImageIO", "the OpenEXR writer no longer supports('mipmap')")
    levels = [rng.uniform(0, 4, (6, n, n, 4)).astype(np.float32) for n in (12, 6, 3, 1)]
    write_exr_cube(tmp_path / "c.exr", levels)
    inp = oiio().ImageInput.open(str(tmp_path / "c.exr"))
    assert inp is not None, about("OpenImageIO", f"the cube EXR it wrote does not open ({oiio().geterror()})")
    try:
        spec = inp.spec()
        got = {
            "textureformat": spec.getattribute("textureformat"),
            "compression": spec.getattribute("compression"),
            "tile": (spec.tile_width, spec.tile_height),
        }
        want = {"textureformat": "CubeFace Environment", "compression": "zip", "tile": (64, 64)}
        assert got == want, about("OpenImageIO", f"the cube EXR reads back as {got}, not {want}")
        shapes = []
        while inp.seek_subimage(0, len(shapes)):  # how read.mip_level_count counts them
            m = len(shapes)
            shapes.append((inp.spec().width, inp.spec().height))
            assert inp.read_image(0, m, 0, 4, "float") is not None, about(
                "OpenImageIO",
                f"level {m} of the cube EXR it wrote cannot be read: the file is incomplete after close()",
            )
        assert not inp.has_error and not inp.geterror(), about(
            "OpenImageIO",
            "seeking past the last MIP level now leaves an error: read.mip_level_count's reads "
            "would report the file as damaged",
        )
        assert shapes == exr_level_shapes(12), about(
            "OpenImageIO", f"'openexr:roundingmode' 0 gave levels {shapes}, not ROUND_DOWN's {exr_level_shapes(12)}"
        )
    finally:
        inp.close()


def test_openimageio_writes_no_timestamp_when_datetime_is_empty(tmp_path):
    """A6: spec.attribute('DateTime', '') keeps OpenImageIO from writing the time of the write
    (capDate in OpenEXR), so the same arrays give the same bytes (cubebake.io.exr; docs/cli.md's
    byte determinism)."""
    import OpenEXR

    write_exr(tmp_path / "a.exr", np.ones((2, 2, 3), np.float32))
    header = OpenEXR.File(str(tmp_path / "a.exr")).parts[0].header
    stamps = sorted(k for k in header if k.lower() in ("capdate", "datetime"))
    assert stamps == [], about(
        "OpenImageIO",
        f"an EXR written with DateTime '' has the timestamp(s) {stamps}: outputs would differ from bake to bake",
    )


@pytest.mark.parametrize(
    "name,fmt,pixel,want",
    [
        ("a.png", "png", "uint8", "png"),
        ("a.jpg", "jpeg", "uint8", "jpeg"),
        ("a.tga", "targa", "uint8", "targa"),
        ("a.ppm", "pnm", "uint8", "pnm"),
        ("a.tif", "tiff", "float", "tiff"),
        ("a.exr", "openexr", "half", "openexr"),
        ("a.hdr", "hdr", "float", "hdr"),
    ],
)
def test_openimageio_format_names(tmp_path, name, fmt, pixel, want):
    """A7: format_name() strings and the TypeDesc basetypes that cubebake.io.read uses to decide
    sRGB decoding (_SRGB_FORMATS: integer pixels of png, jpeg, targa, ...) and DDS handling."""
    write_oiio(tmp_path / name, np.ones((2, 2, 3), np.uint8 if pixel == "uint8" else np.float32), pixel)
    inp = oiio().ImageInput.open(str(tmp_path / name))
    try:
        assert inp.format_name() == want, about(
            "OpenImageIO", f"{name} is now format {inp.format_name()!r}, not {want!r}: read._SRGB_FORMATS needs it"
        )
        base = inp.spec().format.basetype
        floats = (oiio().FLOAT, oiio().HALF, oiio().DOUBLE)
        assert (base in floats) == (pixel != "uint8"), about(
            "OpenImageIO", f"{name}'s basetype {base} is not as written"
        )
    finally:
        inp.close()


def test_openimageio_reads_a_dds_cube_as_six_stacked_faces(tmp_path):
    """A8: a DDS cube read by OpenImageIO is one image N wide and 6N tall, faces +X -X +Y -Y +Z -Z
    from the top, with 'dds:CubeMapSides' set and textureformat 'CubeFace Environment'
    (cubebake.io.read's dds_cube metadata; cubebake.layouts' 'dds' layout)."""
    n = 2
    faces = np.zeros((6, n, n, 4), np.float32)
    faces[..., 0] = np.arange(6)[:, None, None] / 5.0  # red = face index
    faces[..., 3] = 1.0
    write_dds_cube_rgba8(tmp_path / "cube.dds", faces)
    inp = oiio().ImageInput.open(str(tmp_path / "cube.dds"))
    assert inp is not None, about("OpenImageIO", f"a legacy RGBA8 DDS cube no longer opens ({oiio().geterror()})")
    try:
        spec = inp.spec()
        assert inp.format_name() == "dds", about("OpenImageIO", f"a DDS file is now format {inp.format_name()!r}")
        assert (spec.width, spec.height) == (n, 6 * n), about(
            "OpenImageIO", f"a DDS cube of {n}-texel faces reads as {spec.width} x {spec.height}, not {n} x {6 * n}"
        )
        assert spec.getattribute("dds:CubeMapSides"), about("OpenImageIO", "'dds:CubeMapSides' is no longer set")
        assert str(spec.getattribute("textureformat") or "").startswith("CubeFace"), about(
            "OpenImageIO", f"a DDS cube's textureformat is {spec.getattribute('textureformat')!r}"
        )
        red = np.asarray(inp.read_image(0, 0, 0, 4, "uint8")).reshape(6, n, n, 4)[:, 0, 0, 0]
        assert red.tolist() == [round(k * 51) for k in range(6)], about(
            "OpenImageIO",
            f"the faces of a DDS cube come in the order {red.tolist()}, not +X -X +Y -Y +Z -Z from the top",
        )
    finally:
        inp.close()


@pytest.mark.parametrize("encoding", ["rgba16f", "rgba32f", "rgb9e5"])
def test_dx10_float_dds_cubes_load_whichever_reader_takes_them(tmp_path, rng, encoding):
    """A9: OpenImageIO (3.2 at least) cannot read DX10 float / shared-exponent DDS ('Unsupported
    DXGI format'); cubebake.layouts.load_envmap then uses cubebake's own DDS reader. Should
    OpenImageIO learn them, load_envmap takes its pixels instead: that must give the same faces,
    which this test checks either way."""
    from cubebake.encode import decode_level, encode_level
    from cubebake.io.dds import write_dds
    from cubebake.layouts import load_envmap

    faces = rng.uniform(0, 4, (6, 4, 4, 4)).astype(np.float32)
    texels = encode_level(faces, encoding, None)
    write_dds(tmp_path / "f.dds", [texels], encoding)
    want = decode_level(texels, encoding, None)[..., :3]
    env = load_envmap(tmp_path / "f.dds")
    assert env.layout == "dds" and env.pixels.shape == (6, 4, 4, 3)
    inp = oiio().ImageInput.open(str(tmp_path / "f.dds"))
    if inp is None:
        oiio().geterror()  # take the message, or OpenImageIO prints it at exit
    else:
        inp.close()
    reader = "cubebake's reader" if inp is None else "OpenImageIO, which now reads this format"
    np.testing.assert_array_equal(
        env.pixels,
        want,
        err_msg=about("OpenImageIO", f"a DX10 {encoding} DDS cube read by {reader} differs from its encoded texels"),
    )


def test_pfm_does_not_go_through_openimageio(tmp_path, monkeypatch):
    """A10: PFM row order changed between OpenImageIO 3.2.2 (file order) and 3.2.3 (top first),
    so cubebake.io.pfm reads PFM itself: read_image never asks OpenImageIO. The tests also take
    OpenImageIO's PFM writer as per the format (rows bottom to top), to check our reader on a
    file that another program wrote."""
    from cubebake.io import read

    px = np.arange(2 * 3 * 3, dtype=np.float32).reshape(2, 3, 3)
    write_oiio(tmp_path / "o.pfm", px, "float")
    data = (tmp_path / "o.pfm").read_bytes()
    rows = np.frombuffer(data[len(data) - px.nbytes :], "<f4" if b"-" in data[:16] else ">f4").reshape(px.shape)
    np.testing.assert_array_equal(
        rows[::-1],
        px,
        err_msg=about(
            "OpenImageIO",
            "its PFM writer no longer stores the rows bottom to top: "
            "test_read's OpenImageIO-written PFM tests need another writer",
        ),
    )
    monkeypatch.setattr(read, "_oiio", lambda: pytest.fail("read_image asked OpenImageIO for a PFM"))
    np.testing.assert_array_equal(read.read_image(tmp_path / "o.pfm").pixels, px)


def test_openimageio_refuses_a_huge_header_on_a_tiny_file_or_cubebake_does(tmp_path):
    """A11: a Radiance header claiming 60000 x 30000 texels on a 64-byte file: OpenImageIO 3.1+
    refuses it at open ('corrupt' / 'exceed'); where it does not, cubebake's own size limit
    (checked before any pixel is read) does. Either way: an InputError naming the file."""
    from cubebake.errors import InputError
    from cubebake.io.read import read_image
    from tests.imagefiles import write_radiance_header

    write_radiance_header(tmp_path / "huge.hdr", 60000, 30000, b"\0" * 64)
    with pytest.raises(InputError, match=r"huge\.hdr: (cannot read the image|image of 60000 x 30000 texels is larger)"):
        read_image(tmp_path / "huge.hdr")


def test_openimageio_reads_openexr_envmap_headers():
    """A12: OpenImageIO reports OpenEXR's envmap header as textureformat 'CubeFace Environment'
    or 'LatLong Environment' (cubebake.io.read's envmap metadata; layout detection)."""
    want = {"openexr_KernerEnvCube.exr": "CubeFace", "openexr_KernerEnvLatLong.exr": "LatLong"}
    if not all((SHARED_ENVMAPS / name).is_file() for name in want):
        pytest.skip(f"{SHARED_ENVMAPS} lacks the OpenEXR sample envmaps")
    for name, prefix in want.items():
        inp = oiio().ImageInput.open(str(SHARED_ENVMAPS / name))
        texture = str(inp.spec().getattribute("textureformat") or "")
        inp.close()
        assert texture.startswith(prefix), about(
            "OpenImageIO", f"{name} (envmap {prefix}) reads as textureformat {texture!r}"
        )


# -- OpenEXR's Python bindings (tests only) --------------------------------------------------------


def test_openexr_bindings_read_level_0_and_the_tiled_header(tmp_path, rng):
    """B1: OpenEXR.File(path).parts[0] gives the header (envmap, tiles with xSize / ySize / mode /
    roundingMode) and channels['RGBA'].pixels, level 0 only of a MIP-mapped file
    (tests/test_exr.py checks the other levels with OpenImageIO)."""
    import OpenEXR

    assert hasattr(OpenEXR, "File"), about(
        "OpenEXR", "no OpenEXR.File (the 3.3 bindings' API); tests/test_exr.py needs it"
    )
    levels = [rng.uniform(0, 4, (6, n, n, 4)).astype(np.float32) for n in (8, 4)]
    write_exr_cube(tmp_path / "c.exr", levels)
    part = OpenEXR.File(str(tmp_path / "c.exr")).parts[0]
    header = part.header
    tiles = header["tiles"]
    got = (header["envmap"], tiles.xSize, tiles.ySize, tiles.mode, tiles.roundingMode)
    assert got == (OpenEXR.ENVMAP_CUBE, 64, 64, OpenEXR.MIPMAP_LEVELS, OpenEXR.ROUND_DOWN), about(
        "OpenEXR", f"the cube's header reads as {got}"
    )
    pixels = part.channels["RGBA"].pixels
    assert pixels.dtype == np.float16 and pixels.shape == (48, 8, 4), about(
        "OpenEXR", f"channels['RGBA'].pixels is {pixels.dtype} {pixels.shape}, not level 0 as float16 (48, 8, 4)"
    )


# -- numba and llvmlite -----------------------------------------------------------------------------

_CACHE_PROBE = """
import json, sys
sys.path.insert(0, sys.argv[1])
import numba
import probe_kernel
f = probe_kernel.add_one
report = {"dispatcher": isinstance(f, numba.core.registry.CPUDispatcher), "cache_dir": numba.config.CACHE_DIR}
f(1.0)
report["hits"], report["misses"] = len(f.stats.cache_hits), len(f.stats.cache_misses)
print(json.dumps(report))
"""


@pytest.mark.slow
def test_numba_cache_persists_across_processes_in_numba_cache_dir(tmp_path):
    """C1: cubebake.warmup relies on numba's documented cache: ``cache=True`` functions compiled by
    one process (the warm-up's children) are loaded by the next from the folder NUMBA_CACHE_DIR
    names (``numba.config.CACHE_DIR``, where the stamp goes too), as ``*.nbi`` index files; the
    tests count compilations with ``stats.cache_hits`` / ``cache_misses`` of a
    ``numba.core.registry.CPUDispatcher``. Run twice in fresh processes on one empty cache: the
    first compiles, the second loads. If this breaks, a warmed-up bake compiles in-process again
    (slower, and its float32 chain differs from later bakes' in the last bits)."""
    (tmp_path / "probe").mkdir()
    (tmp_path / "probe" / "probe_kernel.py").write_text(
        textwrap.dedent("""
        import numba

        @numba.njit(cache=True)
        def add_one(x):
            return x + 1.0
    """)
    )
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    import json

    runs = []
    for _ in range(2):
        run = subprocess.run(
            [sys.executable, "-c", _CACHE_PROBE, str(tmp_path / "probe")],
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert run.returncode == 0, about("numba", f"the cache probe failed: {run.stderr[-1500:]}")
        runs.append(json.loads(run.stdout.strip().splitlines()[-1]))
    cold, warm = runs
    assert cold["dispatcher"], about("numba", "an njit function is no longer a numba.core.registry.CPUDispatcher")
    assert cold["cache_dir"] == str(tmp_path / "cache"), about(
        "numba", f"numba.config.CACHE_DIR is {cold['cache_dir']!r}, not NUMBA_CACHE_DIR"
    )
    assert list((tmp_path / "cache").rglob("*.nbi")), about("numba", "no *.nbi index file in NUMBA_CACHE_DIR")
    assert (cold["misses"], warm["hits"], warm["misses"]) == (1, 1, 0), about(
        "numba",
        f"stats.cache_misses / cache_hits are {cold['misses']}, {warm['hits']} / {warm['misses']}, "
        "not 1 miss then 1 hit: the cache did not carry over to the next process",
    )


_CONFIG_PROBE = """
import os
import numba.core.config as config
import llvmlite.binding as ll
features = ll.get_host_cpu_features()
flat = features.flatten()
assert isinstance(flat, str) and flat[:1] in "+-", flat
assert isinstance(features.get("avx512f", False), bool)
os.environ["NUMBA_CPU_FEATURES"] = "+sse2"
config.reload_config()
print(repr(config.CPU_FEATURES))
"""


def test_numba_config_reload_and_llvmlite_host_features():
    """C2: cubebake.prefer_wide_vectors (which the command line calls first) sets NUMBA_CPU_FEATURES
    to llvmlite's ``get_host_cpu_features().flatten()`` plus ',-prefer-256-bit' on AVX-512 hosts,
    and, when numba is already imported, calls ``numba.core.config.reload_config()`` so that numba
    sees it. Without reload_config the setting would silently not apply."""
    clean = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CPU_FEATURES", "NUMBA_CPU_NAME")}
    run = subprocess.run([sys.executable, "-c", _CONFIG_PROBE], env=clean, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, about(
        "numba", f"llvmlite {version('llvmlite')}: the CPU-feature probe failed: {run.stderr[-1500:]}"
    )
    assert run.stdout.strip() == "'+sse2'", about(
        "numba", f"config.reload_config() did not pick up NUMBA_CPU_FEATURES (CPU_FEATURES = {run.stdout.strip()})"
    )


def test_numba_thread_count_is_per_calling_thread():
    """C3: numba.set_num_threads holds for the calling thread only (cubebake.pipeline sets the
    bake's --threads in its own thread; kernels/_threads reads get_num_threads() there)."""
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one numba thread only: nothing to tell apart")
    before = numba.get_num_threads()
    seen = {}

    def other():
        numba.set_num_threads(1)
        seen["other"] = numba.get_num_threads()

    thread = threading.Thread(target=other)
    thread.start()
    thread.join()
    assert seen["other"] == 1 and numba.get_num_threads() == before, about(
        "numba",
        f"set_num_threads(1) in another thread changed this thread's count from {before} to "
        f"{numba.get_num_threads()}: concurrent bakes would take each other's --threads",
    )


# -- click -----------------------------------------------------------------------------------------


def test_click_usage_errors_and_the_test_runner():
    """D1: cubebake.cli catches click.exceptions.NoArgsIsHelpError (click 8.2+; without it the
    CLI falls back to click's own no-args help) before click.UsageError, whose
    format_message() reads "No such option '--x'. Did you mean '--y'?" (click 8.5; 8.2.1 has no
    quotes and no full stop): cli._Group splits the fix off at '[.] Did you mean '. The tests read CliRunner results' stdout and stderr apart
    (click 8.2+)."""
    import click
    from click.testing import CliRunner

    from cubebake.cli import main

    assert issubclass(getattr(click.exceptions, "NoArgsIsHelpError", click.UsageError), click.UsageError), about(
        "click", "NoArgsIsHelpError is no longer a UsageError"
    )
    result = CliRunner().invoke(main, ["bake", "x.exr", "-o", "out", "--mipss", "8"])
    assert result.exit_code == 2 and result.stdout == "", about(
        "click", f"a usage error gave {result.exit_code} / {result.stdout!r}"
    )
    pattern = r"cubebake: error: no such option:? '?--mipss'?; did you mean '?--mips'?\? \(see 'cubebake bake --help'\)"
    assert re.fullmatch(pattern, result.stderr.strip()), about(
        "click",
        f"the usage error for --mipss now reads {result.stderr.strip()!r}: cli._Group's split of click's "
        "message at '[.] Did you mean ' needs the new wording",
    )
