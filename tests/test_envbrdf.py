"""``cubebake envbrdf``: the split-sum tables against an independent Monte Carlo estimate, their
physical limits (furnace, mirror), trends and smoothness, the files through outside readers, the
command line and the shader include."""

from __future__ import annotations

import base64
import json
import re
import struct
import subprocess

import numpy as np
import pytest
from click.testing import CliRunner

import cubebake
from cubebake import envbrdf as E
from cubebake import shader
from cubebake.cli import main
from cubebake.errors import SettingsError
from tests.js import harness
from tests.reference_envbrdf import mc_split_sums
from tests.tolerances import (
    ENVBRDF_FURNACE,
    ENVBRDF_GPU_BILINEAR,
    ENVBRDF_MC_BLINN,
    ENVBRDF_MC_GGX,
    ENVBRDF_MIRROR,
    ENVBRDF_NOISE_D2,
    ENVBRDF_QUADRATURE,
    ENVBRDF_SMITH_BLINN_MAX,
)

TERMS = [
    ("blinn", "implicit"),
    ("blinn", "ksk"),
    ("blinn", "smith"),
    ("ggx", "smith-correlated"),
    ("ggx", "smith-schlick"),
]


@pytest.mark.slow
def test_quadrature_agrees_with_monte_carlo():
    """Moderate lobes at n.v >= 0.3, where cosine-weighted sampling of l has a modest variance
    (at grazing views and sharp lobes its samples are heavy-tailed: the sample mean is low more
    often than not and the sample deviation understates the error, docs/envbrdf.md)."""
    checked = 0
    for nv, power, alpha in ((0.35, 2.0, 0.8), (0.75, 8.0, 0.4)):
        cases = [("blinn", vis, power) for vis in ("implicit", "ksk", "smith")]
        cases += [("ggx", vis, alpha) for vis in ("smith-correlated", "smith-schlick")]
        for (model, vis, param), (a, b, sa, sb) in zip(cases, mc_split_sums(nv, cases, count=1 << 21, seed=7)):
            qa, qb = E.split_sum(nv, param, model, vis)
            scale = qa + qb
            tol = (ENVBRDF_MC_BLINN if model == "blinn" else ENVBRDF_MC_GGX) * scale
            assert max(sa, sb) <= tol / 4, (model, vis, param, nv, sa, sb)  # enough samples for the tolerance
            assert abs(qa - a) <= tol and abs(qb - b) <= tol, (model, vis, param, nv, qa, a, qb, b)
            checked += 1
    assert checked == 10


@pytest.mark.parametrize("model,visibility", TERMS)
def test_quadrature_is_converged_and_smooth(model, visibility):
    """The default nodes against twice as many in theta and phi: the integration error, and the
    noise it adds to the table's second differences (a smooth quadrature adds none to speak of)."""
    settings = E.EnvBrdfSettings(width=12, height=10, model=model, visibility=visibility)
    mu = E.column_coordinates(12)[None, :]
    param = E.row_powers(settings)[:, None]
    a, b = E.split_sum(mu, param, model, visibility)
    a2, b2 = E.split_sum(mu, param, model, visibility, nodes=(2 * E.THETA_NODES, 2 * E.PHI_NODES))
    for got, fine in ((a, a2), (b, b2)):
        noise = got - fine
        assert np.abs(noise).max() <= ENVBRDF_QUADRATURE
        assert np.abs(np.diff(noise, 2, axis=0)).max() <= ENVBRDF_NOISE_D2
        assert np.abs(np.diff(noise, 2, axis=1)).max() <= ENVBRDF_NOISE_D2


def test_the_table_is_split_sum_on_its_texel_centres():
    table = E.envbrdf_table(size=6, height=4, model="blinn", alpha_max=64.0)
    assert table.shape == (4, 6, 2) and table.dtype == np.float64
    s = (np.arange(4) + 0.5) / 4
    a, b = E.split_sum(((np.arange(6) + 0.5) / 6)[None, :], (64.0**s)[:, None], "blinn", "implicit")
    np.testing.assert_array_equal(table[..., 0], a)
    np.testing.assert_array_equal(table[..., 1], b)
    ggx = E.envbrdf_table(size=5, height=3, model="ggx")
    r = (np.arange(3) + 0.5) / 3
    a, b = E.split_sum(((np.arange(5) + 0.5) / 5)[None, :], (r * r)[:, None], "ggx", "smith-correlated")
    np.testing.assert_array_equal(ggx[..., 0], a)
    multi = E.envbrdf_table(size=5, height=3, model="ggx", multiscatter=True)
    np.testing.assert_array_equal(multi[..., 0], b)  # Filament's dfg.x = B
    np.testing.assert_array_equal(multi[..., 1], a + b)  # dfg.y = A + B: mix(x, y, F0) = F0 A + B
    gloss = E.envbrdf_table(size=2, height=2, mapping="gloss", gloss_scale=8.0, gloss_bias=2.0)
    a, b = E.split_sum(np.array([[0.25, 0.75]]), np.exp2(8.0 * np.array([[0.25], [0.75]]) + 2.0))
    np.testing.assert_array_equal(gloss[..., 0], a)


@pytest.mark.parametrize("model,visibility", TERMS)
def test_furnace(model, visibility):
    """A + B is the albedo with F = 1: at most 1 where the visibility conserves energy; Walter's
    Beckmann G1 on a Blinn-Phong distribution does not, and exceeds 1 at rough, grazing texels."""
    table = E.envbrdf_table(size=64, height=16, model=model, visibility=visibility)
    total = table.sum(axis=-1)
    assert total.min() > 0
    if visibility == "smith":
        lo, hi = ENVBRDF_SMITH_BLINN_MAX
        assert lo <= total.max() <= hi
        assert np.unravel_index(total.argmax(), total.shape) == (0, 0)  # the roughest row, the most grazing view
    else:
        assert total.max() <= 1.0 + ENVBRDF_FURNACE


@pytest.mark.parametrize("model,visibility,param", [(m, v, 1e-6 if m == "ggx" else 1e8) for m, v in TERMS])
def test_mirror_limit(model, visibility, param):
    """As the lobe narrows, D -> a delta at h = n: l is the mirror direction, v.h = n.l = n.v, so
    A -> E (1 - (1 - n.v)^5) and B -> E (1 - n.v)^5 with E = 1 for the Smith terms and ksk
    (G -> 1 and G / ((n.l)(n.v)) = 1 / (l.h)^2 -> 1 / (n.v)^2) and E = (n.v)^2 for implicit."""
    nv = np.linspace(0.05, 1.0, 12)
    a, b = E.split_sum(nv, param, model, visibility)
    energy = nv * nv if visibility == "implicit" else 1.0
    fresnel = (1.0 - nv) ** 5
    np.testing.assert_allclose(a, energy * (1.0 - fresnel), rtol=0, atol=ENVBRDF_MIRROR)
    np.testing.assert_allclose(b, energy * fresnel, rtol=0, atol=ENVBRDF_MIRROR)


@pytest.mark.parametrize("model,visibility", TERMS)
def test_trends(model, visibility):
    """The share of the Fresnel term, B / (A + B), falls as the view rises everywhere; B itself, GGX's
    energy along the roughness and ksk's along the gloss fall, fall and rise away from grazing views
    (n.v >= 0.2: below, the shadowing of a lobe that reaches the horizon reverses them; implicit's
    darkening of grazing views reverses B's)."""
    table = E.envbrdf_table(size=24, height=12, model=model, visibility=visibility)
    a, b = table[..., 0], table[..., 1]
    assert np.all(np.diff(b / (a + b), axis=1) < 0)
    view = E.column_coordinates(24) >= 0.2
    if visibility != "implicit":
        assert np.all(np.diff(b[:, view], axis=1) < 0)
    if model == "ggx":
        assert np.all(np.diff((a + b)[:, view], axis=0) < 0)
    if visibility == "ksk":
        assert np.all(np.diff((a + b)[:, view], axis=0) > 0)


def test_settings_are_checked():
    with pytest.raises(SettingsError, match="smith-correlated does not apply to --model blinn"):
        E.EnvBrdfSettings(model="blinn", visibility="smith-correlated")
    with pytest.raises(SettingsError, match="--visibility ksk does not apply to --model ggx"):
        E.EnvBrdfSettings(model="ggx", visibility="ksk")
    with pytest.raises(SettingsError, match="--multiscatter"):
        E.EnvBrdfSettings(model="blinn", multiscatter=True)
    for bad in (0, 5000, 2.5, True):
        with pytest.raises(SettingsError, match="--size"):
            E.EnvBrdfSettings(width=bad)
    for bad in (0.5, 1e9):
        with pytest.raises(SettingsError, match="--alpha-max"):
            E.EnvBrdfSettings(alpha_max=bad)
    with pytest.raises(SettingsError, match="--gloss-scale"):
        E.EnvBrdfSettings(mapping="gloss", gloss_scale=2000.0)
    with pytest.raises(SettingsError, match="--encoding"):
        E.EnvBrdfSettings(encoding="rgb9e5")
    with pytest.raises(SettingsError, match="--alpha-max applies to --model blinn"):
        E.check_given(E.EnvBrdfSettings(model="ggx"), {"alpha_max"})
    with pytest.raises(SettingsError, match="n.v"):
        E.split_sum(0.0, 8.0)
    with pytest.raises(SettingsError, match="alpha must lie"):
        E.split_sum(0.5, 2.0, "ggx")
    assert E.EnvBrdfSettings(model="ggx").visibility == "smith-correlated"
    assert E.EnvBrdfSettings().visibility == "implicit" and E.EnvBrdfSettings(width=8).height == 8


# -- Files ----------------------------------------------------------------------------------------


def _table(settings):
    return E.envbrdf_table(settings=settings)


def _parse_dds(data: bytes):
    """The header fields and texels of a two-channel 2-D DDS, read per Microsoft's DDS_HEADER /
    DDS_HEADER_DXT10 pages (OpenImageIO 3.2 does not read DXGI_FORMAT_R16G16_FLOAT)."""
    assert data[:4] == b"DDS "
    size, flags, height, width, pitch, depth, mips = struct.unpack_from("<7I", data, 4)
    pf_flags, fourcc = struct.unpack_from("<I4s", data, 80)
    caps, caps2 = struct.unpack_from("<II", data, 108)
    dxgi, dimension, misc, array_size, alpha = struct.unpack_from("<5I", data, 128)
    return dict(
        size=size, flags=flags, height=height, width=width, pitch=pitch, depth=depth, mips=mips,
        pf_flags=pf_flags, fourcc=fourcc, caps=caps, caps2=caps2, dxgi=dxgi, dimension=dimension,
        misc=misc, array_size=array_size, alpha=alpha,
    ), data[148:]  # fmt: skip


@pytest.mark.parametrize("encoding", ["rgba16f", "rgba32f"])
def test_dds_and_exr_files(tmp_path, encoding):
    import OpenEXR

    settings = E.EnvBrdfSettings(width=8, height=4, model="ggx", encoding=encoding)
    table = _table(settings)
    dtype = np.float16 if encoding == "rgba16f" else np.float32
    E.write_envbrdf(tmp_path / "lut.dds", table, settings)
    header, texels = _parse_dds((tmp_path / "lut.dds").read_bytes())
    bpt = 4 if encoding == "rgba16f" else 8
    assert header["dxgi"] == (34 if encoding == "rgba16f" else 16)  # R16G16_FLOAT, R32G32_FLOAT
    assert (header["size"], header["width"], header["height"], header["pitch"], header["mips"]) == (
        124,
        8,
        4,
        8 * bpt,
        1,
    )
    assert header["fourcc"] == b"DX10" and header["caps"] == 0x1000 and header["caps2"] == 0
    assert (header["dimension"], header["misc"], header["array_size"], header["alpha"]) == (3, 0, 1, 0)
    got = np.frombuffer(texels, dtype=np.dtype(dtype).newbyteorder("<")).reshape(4, 8, 2)
    np.testing.assert_array_equal(got, table.astype(dtype))  # row 0 first

    E.write_envbrdf(tmp_path / "lut.exr", table, settings)
    channels = OpenEXR.File(str(tmp_path / "lut.exr")).channels()
    assert sorted(channels) == ["G", "R"]
    for c, name in enumerate("RG"):
        assert channels[name].pixels.dtype == dtype and channels[name].pixels.shape == (4, 8)
        np.testing.assert_array_equal(channels[name].pixels, table[..., c].astype(dtype))
    # the second table of the same name replaced the first (one sidecar, one table)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lut.exr", "lut.json"]
    first = (tmp_path / "lut.exr").read_bytes()
    E.write_envbrdf(tmp_path / "lut.exr", table, settings)
    assert (tmp_path / "lut.exr").read_bytes() == first  # deterministic


def test_ktx2_file_read_by_ktx_parse(tmp_path):
    harness.require("node", "node_modules")
    files = {}
    for bits, encoding in ((16, "rgba16f"), (32, "rgba32f")):
        settings = E.EnvBrdfSettings(width=8, height=5, model="blinn", visibility="smith", encoding=encoding)
        table = _table(settings)
        files[bits] = (tmp_path / f"lut{bits}.ktx2", table)
        E.write_envbrdf(files[bits][0], table, settings)
    out = tmp_path / "rewritten"
    out.mkdir()
    report = {r["file"]: r for r in harness.run_node_json("ktx_inspect.mjs", out, *(str(p) for p, _ in files.values()))}
    for bits, (path, table) in files.items():
        r = report[str(path)]
        assert r["vkFormat"] == (83 if bits == 16 else 103) and r["typeSize"] == bits // 8
        assert (r["pixelWidth"], r["pixelHeight"], r["pixelDepth"]) == (8, 5, 0)
        assert (r["layerCount"], r["faceCount"], r["levelCount"], r["supercompressionScheme"]) == (0, 1, 1, 0)
        dfd = r["dfd"]
        assert (dfd["colorModel"], dfd["colorPrimaries"], dfd["transferFunction"]) == (1, 1, 1)
        assert dfd["bytesPlane"][0] == bits // 4
        assert [(s["bitOffset"], s["bitLength"], s["channelType"]) for s in dfd["samples"]] == [
            (0, bits - 1, 0xC0),  # R, FLOAT | SIGNED
            (bits, bits - 1, 0xC1),  # G
        ]
        assert all((s["sampleLower"], s["sampleUpper"]) == (0xBF800000, 0x3F800000) for s in dfd["samples"])
        assert r["identical"], r  # ktx-parse writes our file back byte for byte
        (level,) = r["levels"]
        data = path.read_bytes()[level["byteOffset"] : level["byteOffset"] + level["byteLength"]]
        dtype = np.dtype("<f2" if bits == 16 else "<f4")
        np.testing.assert_array_equal(np.frombuffer(data, dtype).reshape(5, 8, 2), table.astype(dtype))
        value = r["keyValue"]["cubebake"]
        text = value["text"] if "text" in value else base64.b64decode(value["base64"]).rstrip(b"\0").decode()
        key = json.loads(text)
        assert key["model"] == "blinn" and key["visibility"] == "smith"


def test_sidecar_and_staging(tmp_path):
    settings = E.EnvBrdfSettings(width=4, height=3, model="ggx", multiscatter=True)
    sidecar, written = E.write_envbrdf(tmp_path / "new" / "dfg.ktx2", settings=settings, emit_shader=("glsl",))
    assert [p.name for p in written] == ["dfg.ktx2", "dfg.glsl", "dfg.json"]  # the sidecar last
    on_disk = json.loads((tmp_path / "new" / "dfg.json").read_text())
    assert on_disk == json.loads(json.dumps(sidecar))
    assert on_disk["cubebake"] == cubebake.__version__ and on_disk["kind"] == "envbrdf"
    assert (on_disk["model"], on_disk["visibility"], on_disk["multiscatter"]) == ("ggx", "smith-correlated", True)
    assert (on_disk["width"], on_disk["height"]) == (4, 3) and "alpha_max" not in on_disk
    assert on_disk["layout"]["r"] == "B" and on_disk["layout"]["g"] == "A + B"
    assert on_disk["layout"]["columns"] == "n.v = (i + 0.5) / 4"
    assert on_disk["outputs"][0]["format"] == "VK_FORMAT_R16G16_SFLOAT"
    blinn = E.write_envbrdf(tmp_path / "b.exr", settings=E.EnvBrdfSettings(width=2, alpha_max=512.0))[0]
    assert blinn["alpha_max"] == 512.0 and blinn["mapping"] == "hoffman" and "512 ** s" in blinn["layout"]["rows"]
    # nothing staged is left behind, and a bad name writes nothing
    with pytest.raises(SettingsError, match=r"\.png"):
        E.write_envbrdf(tmp_path / "x.png", settings=settings)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.exr", "b.json", "new"]
    assert sorted(p.name for p in (tmp_path / "new").iterdir()) == ["dfg.glsl", "dfg.json", "dfg.ktx2"]


def test_command_line(tmp_path):
    runner = CliRunner()
    result = runner.invoke(
        main, ["envbrdf", "-o", str(tmp_path / "lut.dds"), "--size", "8", "--height", "4", "--encoding", "rgba32f"]
    )
    assert result.exit_code == 0, result.output
    assert "8 x 4 DXGI_FORMAT_R32G32_FLOAT, blinn / implicit: R = A, G = B" in result.stderr
    side = json.loads((tmp_path / "lut.json").read_text())
    assert (side["width"], side["height"], side["encoding"]) == (8, 4, "rgba32f")
    result = runner.invoke(main, ["envbrdf", "-o", str(tmp_path / "g.exr"), "--size", "4", "--gloss-bias", "3"])
    assert result.exit_code == 0, result.output
    assert json.loads((tmp_path / "g.json").read_text())["gloss_bias"] == 3.0
    for args, message in (
        (["--visibility", "smith-correlated"], "does not apply to --model blinn"),
        (["--model", "ggx", "--alpha-max", "2048"], "--alpha-max applies to --model blinn"),
        (["--model", "ggx", "--gloss-scale", "4"], "--gloss-scale applies to --model blinn"),
        (["--alpha-max", "8", "--gloss-bias", "1"], "--alpha-max has no effect"),
        (["--multiscatter"], "--multiscatter"),
        (["--size", "0"], "--size"),
    ):
        result = runner.invoke(main, ["envbrdf", "-o", str(tmp_path / "bad.exr"), *args])
        assert result.exit_code == 2 and message in result.stderr, (args, result.output)
    assert not (tmp_path / "bad.exr").exists()


# -- The shader include -----------------------------------------------------------------------------

GLSL_MAIN = """
uniform highp sampler2D u_lut;
uniform float u_x;
in vec2 v_uv;
out vec4 o_color;
void main()
{
    o_color = vec4(cubebake_envbrdf(u_lut, v_uv.x, u_x, vec3(0.04))%s, 1.0);
}
"""

HLSL_MAIN = """
Texture2D g_lut : register(t0);
SamplerState g_sampler : register(s0);
cbuffer Params : register(b0) { float g_x; };
float4 main(float2 uv : TEXCOORD0) : SV_Target
{
    return float4(cubebake_envbrdf(g_lut, g_sampler, uv.x, g_x, float3(0.04, 0.04, 0.04))%s, 1.0);
}
"""


@pytest.mark.parametrize("model,multiscatter", [("blinn", False), ("ggx", True)])
def test_shader_include_compiles(tmp_path, model, multiscatter):
    harness.require("glslang")
    settings = E.EnvBrdfSettings(width=32, model=model, multiscatter=multiscatter)
    glsl = shader.emit_envbrdf_shader("glsl", settings, "lut.ktx2")
    hlsl = shader.emit_envbrdf_shader("hlsl", settings, "lut.dds")
    assert ("mix(t.xxx, t.yyy, f0)" in glsl) == multiscatter and ("f0 * t.x + t.y" in glsl) != multiscatter
    comp_glsl = " * cubebake_envbrdf_energy_compensation(u_lut, v_uv.x, u_x, vec3(0.04))" if multiscatter else ""
    comp_hlsl = (
        " * cubebake_envbrdf_energy_compensation(g_lut, g_sampler, uv.x, g_x, float3(0.04, 0.04, 0.04))"
        if multiscatter
        else ""
    )
    frag = tmp_path / "lut.frag"
    frag.write_text("#version 300 es\nprecision highp float;\n" + glsl + GLSL_MAIN % comp_glsl)
    proc = subprocess.run(["glslangValidator", str(frag)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    ps = tmp_path / "lut.hlsl"
    ps.write_text(hlsl + HLSL_MAIN % comp_hlsl)
    proc = subprocess.run(
        ["glslangValidator", "-D", "-V", "-e", "main", "-S", "frag", "-o", str(tmp_path / "ps.spv"), str(ps)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    # the compile can fail: an undefined name is refused
    frag.write_text(frag.read_text().replace("return f0 * t.x + t.y;", "return f0 * t.x + undefined_name;"))
    if not multiscatter:
        assert subprocess.run(["glslangValidator", str(frag)], capture_output=True, timeout=60).returncode != 0


def test_same_table_at_any_thread_count():
    import numba

    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = E.envbrdf_table(size=20, height=7, model="ggx")
    finally:
        numba.set_num_threads(before)
    np.testing.assert_array_equal(E.envbrdf_table(size=20, height=7, model="ggx"), one)


def test_a_failed_write_leaves_the_previous_table(tmp_path, monkeypatch):
    settings = E.EnvBrdfSettings(width=4, height=2)
    E.write_envbrdf(tmp_path / "lut.dds", settings=settings)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}

    def broken(path, data):  # the sidecar's write fails as a full disk makes it fail
        raise cubebake.OutputError("no space left on the device", path=path)

    monkeypatch.setattr("cubebake.io.sidecar.write_bytes_atomic", broken)
    with pytest.raises(cubebake.OutputError, match="no space left"):
        E.write_envbrdf(tmp_path / "lut.dds", settings=E.EnvBrdfSettings(width=8, height=2))
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before  # no staging folder, old files intact


def test_shader_include_goes_with_the_bakes_include(tmp_path, rng):
    """The bake's include and the table's include in one shader: no name of one clashes with the other."""
    harness.require("glslang")
    bake = shader.emit_shader("glsl", "rgba16f", 1.0, 6, rng.normal(size=(9, 3)), False)
    table = shader.emit_envbrdf_shader("glsl", E.EnvBrdfSettings(width=32), "lut.ktx2")
    main_source = """
uniform highp samplerCube u_specular;
uniform highp sampler2D u_lut;
uniform float u_gloss;
in vec3 v_n;
in vec3 v_v;
out vec4 o_color;
void main()
{
    vec3 n = normalize(v_n);
    vec3 v = normalize(v_v);
    vec3 e = cubebake_envbrdf(u_lut, max(dot(n, v), 1e-4), u_gloss, vec3(0.04));
    o_color = vec4(cubebake_specular(u_specular, reflect(-v, n), u_gloss) * e, 1.0);
}
"""
    frag = tmp_path / "both.frag"
    frag.write_text("#version 300 es\nprecision highp float;\n" + bake + table + main_source)
    proc = subprocess.run(["glslangValidator", str(frag)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def _bilinear(table: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """GL's LINEAR filtering with CLAMP_TO_EDGE of table (H, W, C) at texture coordinates (u, v),
    row 0 at v = 0 (float64)."""
    h, w = table.shape[:2]
    x, y = u * w - 0.5, v * h - 0.5
    i0, j0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - i0)[..., None], (y - j0)[..., None]
    i1, j1 = np.clip(i0 + 1, 0, w - 1), np.clip(j0 + 1, 0, h - 1)
    i0, j0 = np.clip(i0, 0, w - 1), np.clip(j0, 0, h - 1)
    top = table[j0, i0] * (1 - fx) + table[j0, i1] * fx
    bottom = table[j1, i0] * (1 - fx) + table[j1, i1] * fx
    return top * (1 - fy) + bottom * fy


GPU_GRID = (16, 8)
GPU_F0 = 0.25

GPU_GLSL_MAIN = """
uniform highp sampler2D u_lut;
out vec4 o_color;
void main()
{
    vec2 uv = gl_FragCoord.xy / vec2(%d.0, %d.0);  // pixel centres (p + 0.5) / columns, (q + 0.5) / rows
    o_color = vec4(cubebake_envbrdf(u_lut, uv.x, uv.y, vec3(%r)).x, %s, 0.0, 1.0);
}
"""

GPU_HLSL_MAIN = """
Texture2D g_lut : register(t0);
SamplerState g_sampler : register(s0);
float4 main(float4 position : SV_Position) : SV_Target
{
    float2 uv = position.xy / float2(%d.0, %d.0);
    return float4(cubebake_envbrdf(g_lut, g_sampler, uv.x, uv.y, float3(%r, %r, %r)).x, %s, 0.0, 1.0);
}
"""


@pytest.mark.slow
def test_the_include_reads_the_table_on_a_gpu(tmp_path):
    """Each table's KTX2 level bytes uploaded as they are (texImage2D, RG16F) and read by the GLSL
    include and by the HLSL include (glslangValidator, spirv-cross) at a grid twice as fine as the
    table, bilinear and clamped: F0 A + B (and Filament's compensation with multiscatter) of the
    texel at (n.v, x), row 0 at texture coordinate v = 0 as the layout says."""
    harness.require("node", "chromium", "node_modules", "glslang", "spirv-cross")
    columns, rows = GPU_GRID
    jobs, expected = [], []
    for settings in (
        E.EnvBrdfSettings(width=8, height=4),
        E.EnvBrdfSettings(width=8, height=4, model="ggx", multiscatter=True),
    ):
        name = f"{settings.model}.ktx2"
        E.write_envbrdf(tmp_path / name, settings=settings)
        data = (tmp_path / name).read_bytes()
        offset, length, _ = struct.unpack_from("<3Q", data, 80)  # the level index of the KTX2 header
        level = data[offset : offset + length]
        table = np.frombuffer(level, "<f2").reshape(4, 8, 2).astype(np.float64)
        compensation_glsl = compensation_hlsl = "0.0"
        if settings.multiscatter:
            compensation_glsl = f"cubebake_envbrdf_energy_compensation(u_lut, uv.x, uv.y, vec3({GPU_F0!r})).x"
            compensation_hlsl = (
                f"cubebake_envbrdf_energy_compensation(g_lut, g_sampler, uv.x, uv.y, float3({GPU_F0!r}, 0.0, 0.0)).x"
            )
        glsl = (
            "#version 300 es\nprecision highp float;\n"
            + shader.emit_envbrdf_shader("glsl", settings, name)
            + GPU_GLSL_MAIN % (columns, rows, GPU_F0, compensation_glsl)
        )
        hlsl = harness.hlsl_to_essl(
            shader.emit_envbrdf_shader("hlsl", settings, name)
            + GPU_HLSL_MAIN % (columns, rows, GPU_F0, GPU_F0, GPU_F0, compensation_hlsl),
            tmp_path,
            f"{settings.model}_ps",
        )
        sampler = re.search(r"uniform\s+(?:highp\s+)?sampler2D\s+(\w+);", hlsl)[1]
        jobs.append(
            {
                "width": 8,
                "height": 4,
                "texels": base64.b64encode(level).decode(),
                "shaders": [{"fragment": glsl, "sampler": "u_lut"}, {"fragment": hlsl, "sampler": sampler}],
            }
        )
        expected.append((table, settings.multiscatter))
    job = tmp_path / "job.json"
    job.write_text(json.dumps({"grid": GPU_GRID, "tables": jobs}))
    harness.run_node("envbrdf_gpu.mjs", job, tmp_path / "out.json")
    out = json.loads((tmp_path / "out.json").read_text())
    u = np.broadcast_to(((np.arange(columns) + 0.5) / columns)[None, :], (rows, columns))
    v = np.broadcast_to(((np.arange(rows) + 0.5) / rows)[:, None], (rows, columns))

    def lookup(table, multiscatter):
        """(F0 A + B, the energy compensation or 0) of the bilinear table at the grid."""
        t = _bilinear(table, u, v)
        if multiscatter:  # R = B, G = A + B: mix(R, G, F0) and 1 + F0 (1 / G - 1)
            return t[..., 0] + GPU_F0 * (t[..., 1] - t[..., 0]), 1.0 + GPU_F0 * (1.0 / t[..., 1] - 1.0)
        return GPU_F0 * t[..., 0] + t[..., 1], np.zeros_like(t[..., 0])

    assert len(out["rgba"]) == 2 and all(len(results) == 2 for results in out["rgba"])
    for (table, multiscatter), results in zip(expected, out["rgba"], strict=True):
        want, compensation = lookup(table, multiscatter)
        flipped, _ = lookup(table[::-1], multiscatter)
        for rgba in results:  # GLSL, then HLSL
            got = np.array(rgba, np.float64).reshape(rows, columns, 4)
            np.testing.assert_allclose(got[..., 0], want, rtol=0, atol=ENVBRDF_GPU_BILINEAR)
            np.testing.assert_allclose(got[..., 1], compensation, rtol=0, atol=ENVBRDF_GPU_BILINEAR)
            assert np.abs(got[..., 0] - flipped).max() > 50 * ENVBRDF_GPU_BILINEAR  # row orders told apart


def test_a_table_does_not_replace_a_bakes_sidecar_or_another_file(tmp_path):
    """Publishing replaces <stem>.json and removes the files a replaced sidecar listed: a table
    named like a bake (sky.dds beside sky.json) would take the bake's outputs with it."""
    bake_sidecar = {
        "cubebake": cubebake.__version__,
        "outputs": [{"path": "sky.exr", "encoding": "rgba16f", "range": 1.0}],
    }
    (tmp_path / "sky.json").write_text(json.dumps(bake_sidecar))
    (tmp_path / "sky.exr").write_bytes(b"the bake's chain")
    (tmp_path / "notes.json").write_text('{"mine": true}')
    for name, what in (("sky.dds", "a bake's sidecar"), ("notes.ktx2", "not a table's sidecar")):
        with pytest.raises(SettingsError, match=what):
            E.write_envbrdf(tmp_path / name, settings=E.EnvBrdfSettings(width=2))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.json", "sky.exr", "sky.json"]
    E.write_envbrdf(tmp_path / "lut.dds", settings=E.EnvBrdfSettings(width=2))
    E.write_envbrdf(tmp_path / "lut.exr", settings=E.EnvBrdfSettings(width=2))  # a table replaces a table
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lut.exr", "lut.json", "notes.json", "sky.exr", "sky.json"]
