"""A map converted with ``cubebake convert`` bakes like the original: lat-long -> every cube layout
(hcross, vcross, hstrip, vstrip, six ``x_{face}.exr`` files, OpenEXR cube) -> bake, against
lat-long -> bake; an angular probe made from a cube bakes like that cube. Also the sidecar of a
bake with every container and a separate MIP-level cube against docs/sidecar.md.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

import cubebake
from cubebake import cubemap
from cubebake.cli import main
from cubebake.io.exr import write_exr
from cubebake.layouts import load_envmap
from tests.conftest import SAMPLES
from tests.tolerances import (
    HALF,
    QA_CONVERTED_AVERAGE,
    QA_CONVERTED_L1,
    QA_CONVERTED_MAX,
    QA_CONVERTED_SAME_SIZE,
    QA_CONVERTED_SH,
    QA_PROBE_L1,
    QA_PROBE_MAX,
)

SOURCE = SAMPLES / "studio.exr"  # lat-long 256 x 128 with sharp-edged softboxes
SIZE = 32
CONVERTED = 128  # face size of the converted cubes: texels finer than the lat-long's own (1.4 degrees)
CUBE_LAYOUTS = ["hcross", "vcross", "hstrip", "vstrip", "faces", "exrcube"]
BAKE = dict(irradiance_size=8)


def convert(tmp_path, source, layout: str, size: int) -> str:
    out = tmp_path / ("x_{face}.exr" if layout == "faces" else f"x_{layout}.exr")
    result = CliRunner().invoke(main, ["convert", str(source), str(out), "--out-layout", layout, "--size", str(size)])
    assert result.exit_code == 0, result.output
    return str(out)


@pytest.fixture(scope="module")
def direct(tmp_path_factory):
    """The bakes of the lat-long itself at SIZE and SIZE / 2."""
    out = tmp_path_factory.mktemp("direct")
    return {n: cubebake.bake(SOURCE, out / str(n), size=n, **BAKE) for n in (SIZE, SIZE // 2)}


def per_texel_relative(want: np.ndarray, got: np.ndarray) -> float:
    a, b = want[..., :3].astype(np.float64), got[..., :3].astype(np.float64)
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(a), 1e-30)))


def l1_relative(want: np.ndarray, got: np.ndarray) -> float:
    """Solid-angle-weighted sum |want - got| / sum |want| over a level's RGB."""
    omega = cubemap.texel_solid_angles(want.shape[1])[None, :, :, None]
    a, b = want[..., :3].astype(np.float64), got[..., :3].astype(np.float64)
    return float((np.abs(a - b) * omega).sum() / (np.abs(a) * omega).sum())


def max_relative_to_peak(want: np.ndarray, got: np.ndarray) -> float:
    a, b = want[..., :3].astype(np.float64), got[..., :3].astype(np.float64)
    return float(np.abs(a - b).max() / np.abs(a).max())


def check_sh_and_average(want, got) -> None:
    l00 = np.abs(want.sh_radiance[0]).max()
    assert np.abs(got.sh_radiance - want.sh_radiance).max() / l00 <= QA_CONVERTED_SH
    np.testing.assert_allclose(got.average_rgb, want.average_rgb, rtol=QA_CONVERTED_AVERAGE)


@pytest.fixture(scope="module")
def converted_bakes(tmp_path_factory):
    """The map converted to every cube layout at CONVERTED faces, and the bake of each at SIZE."""
    tmp = tmp_path_factory.mktemp("converted")
    bakes = {}
    for layout in CUBE_LAYOUTS:
        path = convert(tmp, SOURCE, layout, CONVERTED)
        assert load_envmap(path).layout == layout  # detected again without --layout
        bakes[layout] = cubebake.bake(path, tmp / f"baked_{layout}", size=SIZE, **BAKE)
    return bakes


def test_every_cube_layout_bakes_the_same(converted_bakes):
    """The six layouts hold the same texels (the conversion's cube): the same chain, texel for texel."""
    first = converted_bakes[CUBE_LAYOUTS[0]]
    for layout in CUBE_LAYOUTS[1:]:
        got = converted_bakes[layout]
        for a, b in zip(first.chain, got.chain):
            assert a.tobytes() == b.tobytes(), layout
        assert got.sh_radiance.tobytes() == first.sh_radiance.tobytes(), layout


def test_converted_bakes_close_to_the_original(direct, converted_bakes):
    """The bake of the converted cube against the bake of the lat-long itself: the cube is an
    area-correct resampling of the lat-long's texels at CONVERTED faces, finer than them, so the
    chains differ by that resampling's blur at the softboxes' edges, most in the sharpest level."""
    want = direct[SIZE]
    got = converted_bakes["hcross"]
    for m, (a, b) in enumerate(zip(want.chain, got.chain)):
        assert l1_relative(a, b) <= QA_CONVERTED_L1, m
        assert max_relative_to_peak(a, b) <= QA_CONVERTED_MAX, m
    check_sh_and_average(want, got)


def test_latlong_converted_to_itself_bakes_the_same(tmp_path, direct):
    converted = convert(tmp_path, SOURCE, "latlong", 128)  # the input's own height: a copy
    got = cubebake.bake(converted, tmp_path / "baked", size=SIZE, **BAKE)
    for a, b in zip(direct[SIZE].chain, got.chain):
        assert per_texel_relative(a, b) <= QA_CONVERTED_SAME_SIZE


def angular_probe_from_cube(faces: np.ndarray, size: int, sub: int = 4) -> np.ndarray:
    """A Debevec angular map (size, size, 3) float32 of a cube (6, M, M, 3): each texel the
    solid-angle-weighted mean of sub x sub nearest-texel samples inside the disc (0 outside)."""
    g = (np.arange(size * sub) + 0.5) / (size * sub)
    a, b = np.meshgrid(2.0 * g - 1.0, 1.0 - 2.0 * g)
    inside = a * a + b * b <= 1.0
    face, s, t = cubemap.direction_to_face_uv(cubemap.probe_to_direction(a, b).reshape(-1, 3))
    m = faces.shape[1]
    values = faces[face, cubemap.face_coordinate_to_index(t, m), cubemap.face_coordinate_to_index(s, m)]
    values = values.reshape(size * sub, size * sub, 3).astype(np.float64)
    weight = np.where(inside, cubemap.probe_solid_angle_density(a, b), 0.0)[..., None]
    num = (values * weight).reshape(size, sub, size, sub, 3).sum(axis=(1, 3))
    den = weight.reshape(size, sub, size, sub, 1).sum(axis=(1, 3))
    return np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0).astype(np.float32)


def test_probe_bakes_like_the_cube_it_was_made_from(tmp_path):
    cube_file = convert(tmp_path, SOURCE, "hstrip", 64)
    probe_file = tmp_path / "probe.exr"
    write_exr(probe_file, angular_probe_from_cube(load_envmap(cube_file).pixels, 256), half=False)
    # alpha_max 64: lobes the 256-texel probe resolves; sharper lobes would compare the probe's own
    # resampling at the softbox edges rather than the layout
    settings = dict(BAKE, alpha_max=64.0)
    want = cubebake.bake(cube_file, tmp_path / "cube", size=16, **settings)
    got = cubebake.bake(probe_file, tmp_path / "probe", size=16, **settings)
    assert got.sidecar["input"]["layout"] == "probe"
    for m, (a, b) in enumerate(zip(want.chain, got.chain)):
        assert l1_relative(a, b) <= QA_PROBE_L1, m
        assert max_relative_to_peak(a, b) <= QA_PROBE_MAX, m
    check_sh_and_average(want, got)


@pytest.mark.parametrize("encoding,tolerance", [("rgba16f", HALF), ("rgb9e5", 1.0 / 256)])
def test_float_dds_output_bakes_again(tmp_path, encoding, tolerance):
    """A float DDS cube (what cubebake and other bakers write; OpenImageIO 3.2 cannot read DX10 float
    DDS) is read by cubebake's own reader as layout dds: level 0 comes back as baked."""
    first = cubebake.bake(SOURCE, tmp_path / "first", size=16, irradiance_size=0, formats=("dds",), encoding=encoding)
    env = load_envmap(tmp_path / "first" / "studio.dds")
    assert env.layout == "dds" and env.pixels.shape == (6, 16, 16, 3)
    want = first.chain[0][..., :3]
    np.testing.assert_allclose(env.pixels, want, rtol=tolerance, atol=tolerance * want.max() * 2.0**-14)
    again = cubebake.bake(tmp_path / "first" / "studio.dds", tmp_path / "again", size=16, irradiance_size=0)
    assert again.sidecar["input"]["layout"] == "dds"


# -- the sidecar against docs/sidecar.md ------------------------------------------------------------

TOP_KEYS = {
    "cubebake",
    "input",
    "face_size",
    "mip_count",
    "lobe",
    "mapping",
    "alpha_max",
    "gloss",
    "keep_base",
    "exact",
    "levels",
    "normalized",
    "average_rgb",
    "orientation",
    "irradiance_size",
    "sh",
    "outputs",
}
SH_KEYS = {
    "basis",
    "order",
    "radiance",
    "irradiance",
    "normalized_radiance",
    "irradiance_matrix",
    "window",
    "min_irradiance",
    "irradiance_negative",
    "irradiance_vs_exact",
}
TEXTURE_ENTRY = {
    "path",
    "container",
    "role",
    "format",
    "levels",
    "encoding",
    "transfer",
    "range",
    "mip_level_in",
    "clipped_texel_fraction",
    "clipped_energy_fraction",
    "decode",
    "sha256",
}


@pytest.mark.parametrize("encoding,order", [("rgb9e5", 3), ("rgbm", 0), ("rgba8", 4)])
def test_sidecar_has_every_documented_key_and_lists_exactly_the_files(tmp_path, encoding, order):
    out = tmp_path / "baked"
    args = [
        "bake",
        str(SOURCE),
        "-o",
        str(out),
        "--size",
        "16",
        "--irradiance-size",
        "4",
        "--encoding",
        encoding,
        "--format",
        "exr",
        "--format",
        "dds",
        "--format",
        "ktx2",
        "--emit-shader",
        "hlsl",
        "--emit-shader",
        "glsl",
        "--sh-order",
        str(order),
        "--rotate-y",
        "90",
        "--mirror-x",
        "--gloss-bias",
        "2",
        "-q",
        "--json",
    ]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    side = json.loads((out / "studio.json").read_text())
    assert json.loads(result.stdout) == side
    assert set(side) >= TOP_KEYS
    assert set(side["input"]) >= {"path", "sha256", "layout", "width", "height"}
    assert side["input"]["path"] == str(SOURCE)
    assert side["orientation"] == {"rotate_y": 90.0, "mirror_x": True}
    assert side["mapping"] == "gloss" and side["gloss"] == {"scale": 10.0, "bias": 2.0}
    assert len(side["levels"]) == side["mip_count"] == 5
    assert set(side["sh"]) >= SH_KEYS and side["sh"]["order"] == order
    for key in ("radiance", "irradiance", "normalized_radiance"):
        assert len(side["sh"][key]) == (order + 1) ** 2
    np.testing.assert_allclose(
        side["average_rgb"], np.array(side["sh"]["radiance"][0]) * 0.5 / np.sqrt(np.pi), rtol=1e-6
    )
    listed = [entry["path"] for entry in side["outputs"]]
    assert sorted(listed + ["studio.json"]) == sorted(p.name for p in out.iterdir())
    assert all("/" not in path and "\\" not in path for path in listed)
    roles = set()
    for entry in side["outputs"]:
        roles.add(entry["role"])
        assert len(entry["sha256"]) == 64, entry["path"]
        if entry["container"] in ("dds", "ktx2"):
            assert set(entry) >= TEXTURE_ENTRY, entry["path"]
            assert set(entry["decode"]) == {"math", "hlsl", "glsl"}
    if encoding in ("rgb9e5", "rgbm"):
        assert "miplevel" in roles  # these encodings keep the level in a separate R8 cube
        level_entry = next(e for e in side["outputs"] if e["role"] == "miplevel")
        assert level_entry["clipped_energy_fraction"] == 0.0 and "(M - 1)" in level_entry["decode"]["math"]
    for path in listed:
        if path.endswith((".exr", ".dds", ".ktx2")):
            shown = CliRunner().invoke(main, ["inspect", "--json", str(out / path)])
            assert shown.exit_code == 0, shown.output
            assert len(json.loads(shown.stdout)["levels"]) >= 1
