"""cubebake preview: the cube sampler against its texels, a constant map's spheres against the
formula, a sun map's rough spheres darker and smoother than its smooth ones, an rgba8 bake with a
too-small range visibly clipped (the preview reads the encoded files), and the CLI."""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest
from click.testing import CliRunner

import cubebake
from cubebake import preview as pv
from cubebake.cli import main
from cubebake.io.exr import write_exr
from tests import tolerances as tol
from tests.conftest import SAMPLES

QUIET = {"notify": lambda line: None}


def _view(levels, stored=None):
    return pv.BakeView(levels, stored, np.ones(3), np.zeros((9, 3)), [], pathlib.Path("x"), "", "")


@pytest.mark.slow  # alone, most of it is loading numba and the kernel (about 1.5 s)
def test_sampler_returns_each_texel_at_its_centre(rng):
    from cubebake.cubemap import texel_directions

    levels = [rng.random((6, n, n, 3), dtype=np.float32) for n in (8, 4, 2, 1)]
    view = _view(levels)
    for m, level in enumerate(levels):
        n = level.shape[1]
        directions = texel_directions(n).reshape(6 * n, n, 3)
        got, used = pv.sample_cube(view, directions, np.full((6 * n, n), float(m)))
        assert np.allclose(got, level.reshape(6 * n, n, 3), rtol=tol.PREVIEW_SAMPLER, atol=0)
        assert np.all(used == m)


def test_sampler_is_seamless_and_trilinear(rng):
    """A constant cube reads constant everywhere (edges and corners: the taps that hang over an edge
    come from the neighbouring face), and halfway between two levels is their mean."""
    levels = [np.full((6, n, n, 3), 2.0, np.float32) for n in (4, 2, 1)]
    d = rng.normal(size=(64, 64, 3))
    d[0, :8] = [[1, 1, 1], [1, -1, 1], [-1, 1e-9, 1], [1, 1, 0], [0, 1, 1], [1, 0, 0], [1, 1e-12, -1], [-1, -1, -1]]
    got, _ = pv.sample_cube(_view(levels), d, rng.uniform(0, 2, (64, 64)))
    assert np.allclose(got, 2.0, rtol=tol.PREVIEW_SAMPLER)
    two = [np.full((6, 2, 2, 3), 1.0, np.float32), np.full((6, 1, 1, 3), 3.0, np.float32)]
    got, _ = pv.sample_cube(_view(two), d, np.full((64, 64), 0.5))
    assert np.allclose(got, 2.0, rtol=tol.PREVIEW_SAMPLER)


def test_stored_level_raises_the_level_read():
    """max(wanted, stored level at the hardware's LOD x (M - 1)): a stored 1 / (M - 1) everywhere
    lifts a wanted 0 to level 1."""
    levels = [np.full((6, n, n, 3), float(k), np.float32) for k, n in enumerate((4, 2, 1))]
    stored = [np.full((6, n, n), 0.5, np.float32) for n in (4, 2, 1)]
    d = np.ones((2, 2, 3))
    got, used = pv.sample_cube(_view(levels, stored), d, np.zeros((2, 2)), np.zeros((2, 2)))
    assert np.allclose(used, 1.0) and np.allclose(got, 1.0)
    got, used = pv.sample_cube(_view(levels, stored), d, np.full((2, 2), 1.5), np.zeros((2, 2)))
    assert np.allclose(used, 1.5) and np.allclose(got, 1.5)


@pytest.mark.slow
def test_constant_environment_renders_the_formula(tmp_path):
    L = 0.7
    write_exr(tmp_path / "flat.exr", np.full((32, 64, 3), L, np.float32), half=False)
    result = cubebake.bake(tmp_path / "flat.exr", tmp_path / "out", size=16, irradiance_size=0, **QUIET)
    view = pv.load_bake(result.sidecar_path)
    picture = pv.render(view, 128, 64)
    geo = pv.scene(128, 64)
    on = geo.sphere >= 0
    ndotv = np.clip(np.sum(geo.normal * geo.view, axis=-1), 0, 1)[..., None]
    f0 = np.where((geo.row == 0)[..., None], np.array(pv.GOLD_F0), pv.DIELECTRIC_F0)
    albedo = np.where((geo.row == 1)[..., None], np.array(pv.DIELECTRIC_ALBEDO), 0.0)
    want = L * (f0 + (1 - f0) * (1 - ndotv) ** 5) + albedo * L
    assert on.sum() > 1000
    assert np.allclose(picture[on], want[on], rtol=tol.PREVIEW_CONSTANT, atol=0)
    assert np.allclose(picture[~on], L, rtol=tol.PREVIEW_CONSTANT)


def _metal_row(picture, geo, k):
    """Luminance of the pixels of sphere k of the metal row."""
    from cubebake.cubemap import luminance

    return luminance(picture[geo.sphere == k])


@pytest.mark.slow
def test_sun_map_rough_end_darker_at_the_sun_and_smoother(tmp_path):
    result = cubebake.bake(SAMPLES / "sun_sky.hdr", tmp_path, size=64, irradiance_size=0, **QUIET)
    picture = pv.render(pv.load_bake(result.sidecar_path))
    geo = pv.scene()
    rough, smooth = _metal_row(picture, geo, 0), _metal_row(picture, geo, pv.SPHERES - 1)
    assert rough.max() < 0.2 * smooth.max()  # the sun's glint spreads out
    assert np.var(rough) < 0.05 * np.var(smooth)  # and the sphere is smoother
    peaks = [_metal_row(picture, geo, k).max() for k in range(pv.SPHERES)]
    assert all(a <= b for a, b in zip(peaks, peaks[1:])), peaks  # darker glint at every rougher step


@pytest.mark.slow
def test_a_too_small_range_clips_in_the_preview(tmp_path):
    """rgba8 with --range 2 clips the sun (normalized values far above 2): the preview, read from the
    KTX2, loses the glint that the rgba16f KTX2 shows; the bake itself is the same chain."""
    pictures = {}
    for encoding, extra in (("rgba16f", {}), ("rgba8", {"range": 2.0})):
        folder = tmp_path / encoding
        result = cubebake.bake(
            SAMPLES / "sun_sky.hdr",
            folder,
            size=32,
            irradiance_size=0,
            formats=("ktx2",),
            encoding=encoding,
            **QUIET,
            **extra,
        )
        view = pv.load_bake(result.sidecar_path)
        assert view.source.suffix == ".ktx2" and view.encoding == encoding
        pictures[encoding] = pv.render(view, 128, 64)
        files = pv.write_preview(result.sidecar_path, folder / "p.png")
        pictures[encoding + " png"] = files.picture.read_bytes()
    limit = 2.0 * max(view.average_rgb)
    smooth = pv.scene(128, 64).sphere == pv.SPHERES - 1
    assert pictures["rgba8"][smooth].max() <= limit * (1 + 1e-6)  # F <= 1 times R x average
    assert pictures["rgba16f"][smooth].max() > 5 * limit
    assert pictures["rgba8 png"] != pictures["rgba16f png"]


@pytest.mark.slow
def test_cli_preview_and_bake_preview(tmp_path):
    runner = CliRunner()
    out = runner.invoke(
        main,
        [
            "bake",
            str(SAMPLES / "sun_sky.hdr"),
            "-o",
            str(tmp_path),
            "--size",
            "16",
            "--irradiance-size",
            "0",
            "--preview",
        ],
    )
    assert out.exit_code == 0, out.stderr
    for name in ("sun_sky_preview.png", "sun_sky_preview_levels.png", "sun_sky_preview_levels.json"):
        assert (tmp_path / name).is_file(), out.stderr
    first = (tmp_path / "sun_sky_preview.png").read_bytes()
    legend = json.loads((tmp_path / "sun_sky_preview_levels.json").read_text())
    assert [row["level"] for row in legend["levels"]] == list(range(5)) and legend["source"] == "sun_sky.exr"
    out = runner.invoke(main, ["preview", str(tmp_path / "sun_sky.json"), "-o", str(tmp_path / "again.png")])
    assert out.exit_code == 0, out.stderr
    assert (tmp_path / "again.png").read_bytes() == first  # same bake, same bytes
    out = runner.invoke(main, ["preview", str(tmp_path / "missing.json"), "-o", str(tmp_path / "x.png")])
    assert out.exit_code == 1 and out.stderr.count("\n") == 1 and "missing.json" in out.stderr
    out = runner.invoke(
        main, ["preview", str(tmp_path / "sun_sky.json"), "-o", str(tmp_path / "x.png"), "--from", "ktx2"]
    )
    assert out.exit_code == 1 and "lists no specular ktx2 file" in out.stderr
