"""The convert command: every layout to every other, and every bad input with its message,
exit code and no output file."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from cubebake import cubemap
from cubebake.cli import main
from cubebake.io.exr import read_exr_cube, write_exr
from cubebake.io.read import read_image
from cubebake.layouts import assemble, load_envmap
from cubebake.settings import OUT_LAYOUTS
from tests.conftest import ROOT, SAMPLES
from tests.imagefiles import truncate, write_oiio, write_radiance_header
from tests.tolerances import HALF


def run(*args):
    return CliRunner().invoke(main, ["convert", *map(str, args)])


def files(folder) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


@pytest.fixture
def cube_file(tmp_path, rng):
    faces = rng.uniform(0.1, 4, (6, 8, 8, 3)).astype(np.float32)
    write_exr(tmp_path / "in.exr", assemble(faces, "hcross"), half=False)
    return tmp_path / "in.exr", faces


@pytest.mark.parametrize(
    "out_layout", [lay for lay in OUT_LAYOUTS if lay not in ("latlong", "octahedral")]
)  # resampled
def test_pure_layout_changes_are_exact(tmp_path, cube_file, out_layout):
    path, faces = cube_file
    out = tmp_path / ("out_{face}.exr" if out_layout == "faces" else "out.exr")
    result = run(path, out, "--out-layout", out_layout)
    assert result.exit_code == 0, result.output
    back = load_envmap(out)
    assert back.layout == out_layout
    np.testing.assert_array_equal(back.pixels, faces.astype(np.float16).astype(np.float32))
    if out_layout == "exrcube":
        levels = read_exr_cube(out)
        assert len(levels) == 1 and levels[0].shape == (6, 8, 8, 3)


def test_latlong_to_cube_to_latlong(tmp_path):
    out = tmp_path / "c.exr"
    assert run(SAMPLES / "studio.exr", out, "--out-layout", "vcross", "--size", 33).exit_code == 0
    env = load_envmap(out)
    assert env.layout == "vcross" and env.pixels.shape == (6, 33, 33, 3)
    r = run(out, tmp_path / "ll.hdr", "--out-layout", "latlong")
    assert r.exit_code == 0 and "vcross -> latlong (66)" in r.output
    ll = read_image(tmp_path / "ll.hdr").pixels
    assert ll.shape == (66, 132, 3)
    src = read_image(SAMPLES / "studio.exr").pixels
    mean = lambda px: np.einsum("jic,j->c", px.astype(float), cubemap.latlong_solid_angles(*px.shape[:2])) / (4 * np.pi)  # noqa: E731
    np.testing.assert_allclose(mean(ll), mean(src), rtol=0.01)  # RGBE + two resamplings


def test_default_sizes_and_layout(tmp_path):
    r = run(SAMPLES / "sun_sky.hdr", tmp_path / "a.exr")
    assert r.exit_code == 0 and "latlong -> latlong (128)" in r.output
    np.testing.assert_allclose(
        read_image(tmp_path / "a.exr").pixels, read_image(SAMPLES / "sun_sky.hdr").pixels, rtol=HALF
    )
    r = run(SAMPLES / "sun_sky.hdr", tmp_path / "b.exr", "--out-layout", "hstrip")
    assert r.exit_code == 0 and "(64)" in r.output  # W / 4


def test_rotate_and_mirror(tmp_path):
    r = run(SAMPLES / "labelled_faces.exr", tmp_path / "r.exr", "--rotate-y", 90, "--mirror-x")
    assert r.exit_code == 0, r.output
    faces = load_envmap(tmp_path / "r.exr").pixels
    src = load_envmap(SAMPLES / "labelled_faces.exr").pixels
    # +Z (blue) turns to +X, then x -> -x: blue ends on -X
    np.testing.assert_allclose(faces[1, 4, 4], src[4, 4, 4], atol=0.02)


# -- errors: message, exit code, nothing written --------------------------------------------------


def check_error(result, code: int, pattern: str, folder, before: list[str]):
    import re

    assert result.exit_code == code, result.output
    assert re.search(pattern, result.output), result.output
    assert result.output.startswith("cubebake: error: ")
    assert files(folder) == before


def test_missing_input(tmp_path):
    check_error(run(tmp_path / "nope.hdr", tmp_path / "o.exr"), 1, r"nope\.hdr: file not found", tmp_path, [])


def test_unreadable_input(tmp_path):
    (tmp_path / "j.exr").write_bytes(b"garbage" * 10)
    check_error(run(tmp_path / "j.exr", tmp_path / "o.exr"), 1, r"j\.exr: cannot read the image", tmp_path, ["j.exr"])


def test_truncated_input(tmp_path):
    write_exr(tmp_path / "full.exr", np.random.default_rng(1).uniform(0, 1, (256, 512, 3)).astype(np.float32))
    truncate(tmp_path / "full.exr", tmp_path / "t.exr", 0.5)
    (tmp_path / "full.exr").unlink()
    check_error(
        run(tmp_path / "t.exr", tmp_path / "o.exr"),
        1,
        r"t\.exr: cannot read the pixels, the file is truncated",
        tmp_path,
        ["t.exr"],
    )


def test_zero_and_absurd_size(tmp_path, monkeypatch):
    write_radiance_header(tmp_path / "z.hdr", 0, 0)
    check_error(run(tmp_path / "z.hdr", tmp_path / "o.exr"), 1, r"z\.hdr: ", tmp_path, ["z.hdr"])
    monkeypatch.setattr("cubebake.io.read.MAX_INPUT_TEXELS", 1000)
    check_error(
        run(SAMPLES / "sun_sky.hdr", tmp_path / "o.exr"),
        1,
        r"larger than the limit of 1000 texels",
        tmp_path,
        ["z.hdr"],
    )


def test_wrong_channel_count(tmp_path):
    write_oiio(tmp_path / "two.exr", np.ones((8, 16, 2), np.float32))
    check_error(
        run(tmp_path / "two.exr", tmp_path / "o.exr"), 1, r"two\.exr: image has 2 channels", tmp_path, ["two.exr"]
    )


def test_layout_mismatch_and_no_layout(tmp_path):
    write_exr(tmp_path / "w.exr", np.ones((10, 17, 3), np.float32))
    check_error(
        run(tmp_path / "w.exr", tmp_path / "o.exr"),
        1,
        r"a 17 x 10 image fits no environment-map layout; use one of the aspect ratios",
        tmp_path,
        ["w.exr"],
    )
    check_error(
        run(SAMPLES / "sun_sky.hdr", tmp_path / "o.exr", "--layout", "hcross"),
        1,
        r"sun_sky\.hdr: a 256 x 128 image does not fit --layout hcross",
        tmp_path,
        ["w.exr"],
    )


def test_faces_pattern_with_a_missing_face(tmp_path):
    for name in cubemap.FACE_NAMES[1:]:
        write_exr(tmp_path / f"s_{name}.exr", np.ones((4, 4, 3), np.float32))
    before = files(tmp_path)
    check_error(
        run(tmp_path / "s_{face}.exr", tmp_path / "o.exr"), 1, r"face file\(s\) missing: s_px\.exr", tmp_path, before
    )


def test_usage_errors_exit_2(tmp_path):
    check_error(run(SAMPLES / "sun_sky.hdr", tmp_path / "o.png"), 2, r"o\.png: cannot write \.png", tmp_path, [])
    check_error(
        run(SAMPLES / "sun_sky.hdr", tmp_path / "o.hdr", "--out-layout", "exrcube"),
        2,
        "writes an OpenEXR file",
        tmp_path,
        [],
    )
    check_error(
        run(SAMPLES / "sun_sky.hdr", tmp_path / "o.exr", "--out-layout", "faces"),
        2,
        r"needs an output pattern with \{face\}",
        tmp_path,
        [],
    )
    r = run(SAMPLES / "sun_sky.hdr", tmp_path / "o.exr", "--layout", "cubic")
    assert r.exit_code == 2 and "invalid value for '--layout'" in r.output and files(tmp_path) == []
    r = run(SAMPLES / "sun_sky.hdr", tmp_path / "o.exr", "--size", 0)
    assert r.exit_code == 2 and files(tmp_path) == []


def test_nan_and_negative_texels_warn_and_convert(tmp_path):
    px = np.ones((8, 16, 3), np.float32)
    px[1, 1] = np.nan
    px[2, 2, 0] = -5
    write_oiio(tmp_path / "n.exr", px)
    r = run(tmp_path / "n.exr", tmp_path / "o.exr")
    assert r.exit_code == 0
    assert (
        r"cubebake: warning: " in r.output
        and "n.exr: 2 texel(s) with NaN, infinite or negative values were set to 0" in r.output
    )
    out = read_image(tmp_path / "o.exr").pixels
    assert np.all(np.isfinite(out)) and out[1, 1].max() == 0


def test_help_imports_no_heavy_modules():
    code = "import cubebake.cli, sys; assert 'numba' not in sys.modules and 'OpenImageIO' not in sys.modules"
    subprocess.run(
        [sys.executable, "-c", code], check=True, cwd=ROOT, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}
    )
    r = CliRunner().invoke(main, ["convert", "--help"])
    assert r.exit_code == 0 and "--out-layout" in r.output and "exrcube" in r.output
