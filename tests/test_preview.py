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


def _split_sum_per_pixel(geo):
    """A and B at every sphere pixel's own n.v and r = 1 - s by the split sum's quadrature
    (cubebake.envbrdf.split_sum, not the preview's table), (H, W) each; 0 off the spheres."""
    from cubebake.envbrdf import split_sum

    on = geo.sphere >= 0
    ndotv = np.clip(np.sum(geo.normal * geo.view, axis=-1), 1e-4, 1)
    alpha = np.maximum(pv.sphere_roughness(geo.roughness) ** 2, pv.DFG_MIRROR_ALPHA)
    a, b = np.zeros(on.shape), np.zeros(on.shape)
    a[on], b[on] = split_sum(ndotv[on], alpha[on], "ggx", "smith-correlated")
    return a, b


@pytest.mark.slow
@pytest.mark.parametrize("roughness_map", ["gltf", "filament"])
def test_ggx_constant_environment_renders_the_split_sum(tmp_path, roughness_map):
    """L (F0 A + B) + albedo L per pixel, A and B of GGX with height-correlated Smith visibility
    at the pixel's n.v and the sphere's r = 1 - s, from the split sum's own quadrature."""
    L = 0.7
    write_exr(tmp_path / "flat.exr", np.full((32, 64, 3), L, np.float32), half=False)
    result = cubebake.bake(
        tmp_path / "flat.exr",
        tmp_path / "out",
        size=16,
        lobe="ggx",
        roughness_map=roughness_map,
        irradiance_size=0,
        **QUIET,
    )
    view = pv.load_bake(result.sidecar_path)
    assert view.lobe == "ggx" and view.roughness_map == roughness_map
    picture = pv.render(view, 128, 64)
    geo = pv.scene(128, 64)
    on = geo.sphere >= 0
    a, b = _split_sum_per_pixel(geo)
    f0 = np.where((geo.row == 0)[..., None], np.array(pv.GOLD_F0), pv.DIELECTRIC_F0)
    albedo = np.where((geo.row == 1)[..., None], np.array(pv.DIELECTRIC_ALBEDO), 0.0)
    want = L * (f0 * a[..., None] + b[..., None]) + albedo * L
    schlick = L * (f0 + (1 - f0) * (1 - np.clip(np.sum(geo.normal * geo.view, axis=-1), 0, 1)[..., None]) ** 5)
    assert on.sum() > 1000
    assert np.allclose(picture[on], want[on], rtol=tol.PREVIEW_GGX_CONSTANT, atol=0)
    assert np.abs(picture[on] - schlick[on] - albedo[on] * L).max() > 0.1 * L  # not the phong model
    assert np.allclose(picture[~on], L, rtol=tol.PREVIEW_CONSTANT)


def test_ggx_split_sum_rows_are_the_envbrdf_terms():
    """The preview's table at its own columns is split_sum there (r = 1 - s of each sphere), and the
    mirror sphere's (r = 0) the mirror's Fresnel, B = (1 - n.v)^5 and A + B = 1 (at n.v >= 0.05,
    where ENVBRDF_MIRROR holds)."""
    from cubebake.envbrdf import split_sum

    table, columns = pv.dfg_rows()
    assert columns[0] == 0 and columns[-1] == 1
    for k, r in ((0, 1.0), (3, 0.4)):
        a, b = split_sum(np.maximum(columns, pv.DFG_GRAZING), r * r, "ggx", "smith-correlated")
        assert np.allclose(table[k, :, 0], a, rtol=1e-14) and np.allclose(table[k, :, 1], b, rtol=1e-14)
    mirror, away = table[pv.SPHERES - 1], columns >= 0.05
    assert np.allclose(mirror[away, 1], (1 - columns[away]) ** 5, atol=tol.ENVBRDF_MIRROR)
    assert np.allclose(mirror[away].sum(axis=-1), 1.0, atol=tol.ENVBRDF_MIRROR)
    got_a, got_b = pv.split_sum_at(np.full(columns.shape, 2), columns)
    assert np.array_equal(got_a, table[2, :, 0]) and np.array_equal(got_b, table[2, :, 1])


@pytest.mark.parametrize("roughness_map", ["gltf", "filament"])
def test_ggx_sphere_reads_the_level_of_its_roughness(roughness_map):
    """A chain whose level m holds m everywhere: the metal row (no diffuse) divided by its F0 A + B
    is the level read, r (M - 1) or r (2 - r) (M - 1) with r = 1 - s (lobes.level_of_ggx_roughness)."""
    from cubebake.lobes import level_of_ggx_roughness

    count = 5
    levels = [np.full((6, n, n, 3), float(m), np.float32) for m, n in enumerate((16, 8, 4, 2, 1))]
    view = pv.BakeView(levels, None, np.ones(3), np.zeros((9, 3)), [], pathlib.Path("x"), "", "", "ggx", roughness_map)
    picture = pv.render(view, 192, 64)
    geo = pv.scene(192, 64)
    ndotv = np.clip(np.sum(geo.normal * geo.view, axis=-1), 0, 1)
    a, b = pv.split_sum_at(np.where(geo.sphere >= 0, geo.sphere % pv.SPHERES, 0), ndotv)
    for k in range(pv.SPHERES):
        pixels = geo.sphere == k
        r = 1 - k / (pv.SPHERES - 1)
        read = picture[pixels][:, 0] / (pv.GOLD_F0[0] * a[pixels] + b[pixels])
        assert np.allclose(read, level_of_ggx_roughness(r, count, roughness_map), rtol=1e-9, atol=1e-9), (k, read)


@pytest.mark.slow
def test_ggx_sun_map_rough_end_darker_at_the_sun(tmp_path):
    result = cubebake.bake(
        SAMPLES / "sun_sky.hdr", tmp_path, size=64, lobe="ggx", roughness_map="filament", irradiance_size=0, **QUIET
    )
    files = pv.write_preview(result.sidecar_path, tmp_path / "p.png")
    legend = json.loads(files.legend.read_text())
    assert [row["roughness"] for row in legend["spheres"]] == [1.0, 0.8, 0.6, 0.4, 0.2, 0.0]
    assert {"lod", "roughness", "alpha"} <= set(legend["levels"][1])
    picture = pv.render(pv.load_bake(result.sidecar_path))
    geo = pv.scene()
    rough, smooth = _metal_row(picture, geo, 0), _metal_row(picture, geo, pv.SPHERES - 1)
    assert rough.max() < 0.2 * smooth.max()  # the sun's glint spreads out
    assert np.var(rough) < 0.05 * np.var(smooth)
    peaks = [_metal_row(picture, geo, k).max() for k in range(pv.SPHERES)]
    assert all(a <= b for a, b in zip(peaks, peaks[1:])), peaks
