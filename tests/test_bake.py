"""The whole bake, end to end: files, sidecar contract, determinism, failure leaves nothing behind."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

import cubebake
from cubebake.cli import main
from cubebake.cubemap import solid_angle_weighted_mean
from cubebake.errors import InputError
from cubebake.io.sidecar import dumps
from tests.conftest import SAMPLES
from tests.tolerances import BAKE_AVERAGE_RGB, ENERGY, HALF, PREFILTER_FAST_MAX

SUN = SAMPLES / "sun_sky.hdr"
SIZE = 16


@pytest.fixture(scope="module")
def baked(tmp_path_factory):
    out = tmp_path_factory.mktemp("bake")
    settings = cubebake.BakeSettings(
        size=SIZE, formats=("exr", "dds", "ktx2"), emit_shader=("glsl", "hlsl"), irradiance_size=8
    )
    return cubebake.bake(SUN, out, settings), out


def test_outputs_are_the_files_the_sidecar_lists(baked):
    result, out = baked
    listed = [entry["path"] for entry in result.sidecar["outputs"]]
    assert sorted(p.name for p in out.iterdir()) == sorted(listed + ["sun_sky.json"])
    assert [p.name for p in result.outputs][-1] == "sun_sky.json"
    on_disk = json.loads((out / "sun_sky.json").read_text())
    assert on_disk == json.loads(dumps(result.sidecar))
    roles = {(e["container"], e["role"]) for e in result.sidecar["outputs"]}
    assert {
        ("exr", "specular"),
        ("exr", "irradiance"),
        ("dds", "specular"),
        ("ktx2", "specular"),
        ("dds", "irradiance"),
        ("ktx2", "irradiance"),
        ("glsl", "shader"),
        ("hlsl", "shader"),
    } <= roles


def test_sidecar_contract(baked):
    result, out = baked
    side = json.loads((out / "sun_sky.json").read_text())
    for key in (
        "cubebake",
        "input",
        "face_size",
        "mip_count",
        "lobe",
        "alpha_max",
        "levels",
        "normalized",
        "average_rgb",
        "orientation",
        "outputs",
        "sh",
    ):
        assert key in side, key
    assert side["cubebake"] == cubebake.__version__
    assert side["input"]["layout"] == "latlong" and (side["input"]["width"], side["input"]["height"]) == (256, 128)
    assert side["face_size"] == SIZE and side["mip_count"] == 5
    assert [lv["size"] for lv in side["levels"]] == [16, 8, 4, 2, 1]
    assert [lv["s"] for lv in side["levels"]] == [1.0, 0.75, 0.5, 0.25, 0.0]
    np.testing.assert_allclose([lv["alpha_p"] for lv in side["levels"]], 2048.0 ** np.array([1, 0.75, 0.5, 0.25, 0]))
    assert all(lv["exponent"] == lv["alpha_p"] for lv in side["levels"])  # phong
    assert set(side["sh"]["irradiance_vs_exact"]) >= {"rms_relative", "max_relative"}
    assert side["sh"]["order"] == 2 and len(side["sh"]["radiance"]) == 9
    for entry in side["outputs"]:
        if entry["role"] in ("specular", "irradiance", "miplevel"):
            assert {
                "path",
                "container",
                "format",
                "levels",
                "mip_level_in",
                "role",
                "encoding",
                "transfer",
                "range",
            } <= set(entry)


def test_chain_is_normalized_and_alpha_is_the_level(baked):
    result, _ = baked
    side = result.sidecar
    average = np.array(side["average_rgb"])
    assert side["normalized"]
    np.testing.assert_allclose(result.average_rgb, average)
    count = len(result.chain)
    for m, level in enumerate(result.chain):
        assert level.shape == (6, side["levels"][m]["size"], side["levels"][m]["size"], 4)
        assert level.dtype == np.float32
        assert np.all(level[..., 3] == np.float32(m / (count - 1)))


def test_normalized_levels_average_one(tmp_path):
    # The solid-angle-weighted mean of a normalized level is 1 wherever the level's texels sample
    # its lobe finely enough (here a blurry chain on small faces; a 2048-power lobe on 16-texel
    # faces would be point-sampled between texels and miss the sun).
    result = cubebake.bake(SUN, tmp_path, size=SIZE, alpha_max=8.0, mips=3, irradiance_size=0)
    for level in result.chain:
        np.testing.assert_allclose(solid_angle_weighted_mean(level[..., :3]), 1.0, rtol=BAKE_AVERAGE_RGB)
    # a kept base is the input resampled to the cube, divided by the input's own mean: 1 to the
    # resampling's energy error
    kept = cubebake.bake(SUN, tmp_path, size=SIZE, keep_base=True, mips=1, irradiance_size=0)
    np.testing.assert_allclose(solid_angle_weighted_mean(kept.chain[0][..., :3]), 1.0, rtol=ENERGY)


def test_exr_reads_back_as_the_chain(baked):
    from cubebake.io.exr import read_exr_cube

    result, out = baked
    levels = read_exr_cube(out / "sun_sky.exr")
    assert len(levels) == len(result.chain)
    for got, want in zip(levels, result.chain):
        np.testing.assert_allclose(got, want, rtol=HALF, atol=1e-7)


def test_average_is_sh_band_zero(baked):
    result, _ = baked
    y00 = 0.5 / np.sqrt(np.pi)
    np.testing.assert_allclose(result.average_rgb, result.sh_radiance[0] * y00, rtol=1e-6)


@pytest.mark.filterwarnings("ignore::cubebake.pipeline.EncodingLossWarning")  # rgba8 of a sun at 8 faces
def test_same_bytes_at_one_and_two_threads(tmp_path):
    runs = []
    for threads in (1, 2):
        out = tmp_path / f"t{threads}"
        cubebake.bake(
            SUN, out, size=SIZE, threads=threads, formats=("exr", "dds", "ktx2"), irradiance_size=8, encoding="rgba8"
        )
        runs.append({p.name: p.read_bytes() for p in sorted(out.iterdir())})
    assert runs[0].keys() == runs[1].keys()
    for name in runs[0]:
        assert runs[0][name] == runs[1][name], name


def test_keep_base_keeps_the_resampled_source(tmp_path):
    from cubebake.layouts import load_envmap
    from cubebake.resample import to_cube

    result = cubebake.bake(SUN, tmp_path, size=SIZE, keep_base=True, irradiance_size=0)
    base = to_cube(load_envmap(SUN), SIZE)
    np.testing.assert_allclose(result.chain[0][..., :3], base / result.average_rgb.astype(np.float32), rtol=1e-6)
    assert result.sidecar["levels"][0]["filtered"] is False and result.sidecar["levels"][0]["exponent"] is None
    assert result.sidecar["keep_base"] is True


def test_missing_input_exit_1_nothing_written(tmp_path):
    out = tmp_path / "out"
    r = CliRunner().invoke(main, ["bake", str(tmp_path / "nope.hdr"), "-o", str(out)])
    assert r.exit_code == 1
    assert "nope.hdr" in r.output and r.output.startswith("cubebake: error: ")
    assert not out.exists()


def test_failed_write_keeps_previous_outputs(tmp_path, monkeypatch):
    cubebake.bake(SUN, tmp_path, size=SIZE, irradiance_size=0)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}

    def broken(*args, **kwargs):
        raise InputError("disk full (simulated)")

    monkeypatch.setattr("cubebake.outputs.write_texture_outputs", broken)
    with pytest.raises(InputError, match="simulated"):
        cubebake.bake(SUN, tmp_path, size=SIZE, irradiance_size=0, alpha_max=64, formats=("exr", "dds"))
    after = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert after == before  # no new file, no temporary, the old bake intact


def test_cli_bake_prints_what_it_wrote(tmp_path):
    r = CliRunner().invoke(main, ["bake", str(SUN), "-o", str(tmp_path), "--size", str(SIZE), "--json"])
    assert r.exit_code == 0, r.output
    assert "wrote " in r.stderr and "sun_sky.json" in r.stderr
    assert json.loads(r.stdout)["face_size"] == SIZE


def test_small_faces_filter_the_inputs_own_texels(tmp_path):
    """A 16-texel bake with alpha_max 2048 (a lobe far narrower than a texel) point-samples the
    lobe sum over the input's texels: every texel of its sharpest level is the reference's (it
    came out 3.6x too bright on studio.exr when filtered from a 16-texel resampling)."""
    from cubebake.layouts import load_envmap
    from tests import reference

    result = cubebake.bake(SAMPLES / "studio.exr", tmp_path, size=16, irradiance_size=0)
    truth = reference.input_texels(load_envmap(SAMPLES / "studio.exr"))
    want = reference.prefilter_reference(truth, 2048.0, reference.cube_directions(16).reshape(-1, 3))
    got = result.chain[0][..., :3].reshape(-1, 3) * result.average_rgb
    np.testing.assert_allclose(got, want, rtol=PREFILTER_FAST_MAX, atol=1e-4 * want.max())
