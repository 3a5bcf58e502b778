"""A real GPU API reads cubebake's DDS and KTX2 files: headless Chromium, WebGL2 (ANGLE on
SwiftShader), one browser launch for every file.

The page (tests/js/gpu_page.js) parses each file with its own DDS parser or with ktx-parse,
uploads every face and level with texImage2D in the file's GPU format (RGBA16F, RGBA32F, RGB10_A2,
RGBA8, SRGB8_ALPHA8, RGB9_E5, R8), samples the texel centre of every texel of every level with
textureLod and NEAREST filtering into an RGBA32F framebuffer, and reads the pixels back. The
direction of face f texel (i, j) comes from cubebake.cubemap.FACE_AXES, the GL table. Then:

* exact texels: what the GPU returns equals what the GL spec says the sampler returns for the
  bytes cubebake's encoder produced (so face order, level order, row order and bit layout of the
  containers are what a GPU expects; sRGB decoded by the hardware);
* decoded radiance matches the float chain that went in, within half a quantization step of the
  encoding, mapped through its decode;
* the MIP level is in the sampled alpha (alpha (M - 1) = m) or in the separate R8 cube;
* BC6H (--encoding bc6h) through EXT_texture_compression_bptc, which SwiftShader exposes: every
  texel of every level and face, uploaded with compressedTexSubImage2D (the 2 x 2 and 1 x 1
  levels one block each), equals imagecodecs' decode of the same blocks and the float chain
  within the BC6H tolerances (tests/test_bc6h.py checks those on the CPU);
* the emitted include, run on the same textures in the page, decodes the texels as the test does,
  picks max(level wanted, level the hardware picked), decodes the irradiance cube and evaluates
  the SH irradiance: the GLSL include directly, the HLSL include compiled to SPIR-V by
  glslangValidator and translated to GLSL ES 3.00 by spirv-cross (so D3D semantics such as
  float4x4 construction and mul order are those of a real HLSL front end).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from cubebake import cubemap, sh, shader
from cubebake.encode import decode_level
from cubebake.settings import ENCODINGS
from tests.js import cases as C
from tests.js import harness
from tests.test_shader import sh_sum
from tests.tolerances import (
    BC6H_MAX,
    GPU_BC6H,
    GPU_INCLUDE_DECODE,
    GPU_LEVEL_FROM_ALPHA,
    GPU_SH_IRRADIANCE,
    GPU_SRGB_DECODE,
    GPU_TEXEL,
    GPU_TRILINEAR_LOD,
)

pytestmark = pytest.mark.slow  # a browser per module: make test only

CONTAINERS = ("dds", "ktx2")
TRILINEAR_GRIDS = (12, 6)  # pixels per face edge over a 16-texel face: LOD 0.415 and 1.415
INCLUDE_CHAINS = ("8", "16")  # the include tests: M = 4 (rgb10a2 keeps the level in alpha) and M = 5


@pytest.fixture(scope="module")
def baked(tmp_path_factory):
    harness.require("node", "chromium", "node_modules")
    folder = tmp_path_factory.mktemp("gpu_outputs")
    rng = np.random.default_rng(20261212)
    return folder, {c.key: c for c in C.bake_cases(folder, rng)}


def _include_jobs(case: C.Case, sh_coeffs: np.ndarray) -> list[dict]:
    """Page jobs running the GLSL include on the KTX2 textures of one case."""
    separate = case.encoded.miplevel is not None
    include = shader.emit_shader(
        "glsl",
        case.encoding,
        case.range,
        case.mip_count,
        sh_coeffs,
        separate,
        irradiance_range=case.irradiance_encoded.range_info.range,
    )
    textures = [f"{case.key}_ktx2"] + ([f"{case.key}_ktx2_miplevel"] if separate else [])
    level_src = "cube2" if separate else "cube"
    jobs = []
    count = case.mip_count
    for k in range(count):
        jobs.append(
            dict(
                id=f"{case.key}/decode/{k}",
                textures=textures,
                prelude=include,
                k=k,
                lod=k,
                expr="vec4(cubebake_sample_level(cube, dir, lod), 1.0)",
            )
        )
    for k in range(count):
        if max(case.size >> k, 1) < 2:
            continue  # a 1-texel grid: its 2 x 2 pixel quads straddle faces, derivatives are meaningless
        jobs.append(
            dict(
                id=f"{case.key}/hwlevel/{k}",
                textures=textures,
                prelude=include,
                k=k,
                expr=f"vec4(cubebake_hardware_level({level_src}, dir))",
            )
        )
        for wanted in sorted({0, 1, count - 1}):
            s = 1.0 - wanted / (count - 1)
            args = "cube, cube2, dir, s_param" if separate else "cube, dir, s_param"
            jobs.append(
                dict(
                    id=f"{case.key}/specular/{k}/{wanted}",
                    textures=textures,
                    prelude=include,
                    k=k,
                    s=s,
                    expr=f"vec4(cubebake_specular({args}), 1.0)",
                )
            )
    if case.size == 16:
        # Trilinear, as an engine binds the cubes: on a grid of m pixels per face edge the GPU picks
        # the fractional LOD log2(16 / m), and the interpolated level channel must return it.
        for m in TRILINEAR_GRIDS:
            jobs.append(
                dict(
                    id=f"{case.key}/hwlevel_trilinear/{m}",
                    textures=textures,
                    prelude=include,
                    gridSize=m,
                    filter="trilinear",
                    expr=f"vec4(cubebake_hardware_level({level_src}, dir))",
                )
            )
    jobs.append(
        dict(
            id=f"{case.key}/irradiance_cube",
            textures=[f"{case.key}_ktx2_irradiance"],
            prelude=include,
            k=0,
            expr="vec4(cubebake_irradiance_cube(cube, dir), 1.0)",
        )
    )
    jobs.append(
        dict(
            id=f"{case.key}/irradiance",
            textures=textures,
            prelude=include,
            k=0,
            expr="vec4(cubebake_irradiance(normalize(dir)), 1.0)",
        )
    )
    return jobs


HLSL_GRID = """{include}
TextureCube cube : register(t0);
TextureCube cube2 : register(t1);
SamplerState samp : register(s0);
// job = (lod, s, pixels per face edge, what); axes = cubebake.cubemap.FACE_AXES (c, u, v) per face
cbuffer CubebakeJob : register(b0) {{ float4 job; float4 axes[18]; }};

float4 main(float4 pos : SV_Position) : SV_Target
{{
    int m = int(job.z);
    int2 p = int2(pos.xy);
    int face = p.x / m;
    int i = p.x - face * m;
    float s = 2.0 * (float(i) + 0.5) / float(m) - 1.0;
    float t = 2.0 * (float(p.y) + 0.5) / float(m) - 1.0;
    float3 dir = axes[3 * face].xyz + s * axes[3 * face + 1].xyz + t * axes[3 * face + 2].xyz;
    int what = int(job.w);
    if (what == 0) return float4(cubebake_sample_level(cube, samp, dir, job.x), 1.0);
    if (what == 1) return float4(cubebake_specular(cube, {miplevel_arg}samp, dir, job.y), 1.0);
    if (what == 2) return cubebake_hardware_level({level_src}, samp, dir).xxxx;
    if (what == 3) return float4(cubebake_irradiance(normalize(dir)), 1.0);
    return float4(cubebake_irradiance_cube(cube, samp, dir), 1.0);
}}
"""


def _hlsl_jobs(case: C.Case, sh_coeffs: np.ndarray, folder) -> list[dict]:
    """The include jobs again, with the HLSL include: HLSL -> SPIR-V (glslang) -> GLSL ES (spirv-cross)."""
    separate = case.encoded.miplevel is not None
    include = shader.emit_shader(
        "hlsl",
        case.encoding,
        case.range,
        case.mip_count,
        sh_coeffs,
        separate,
        irradiance_range=case.irradiance_encoded.range_info.range,
    )
    source = HLSL_GRID.format(
        include=include, miplevel_arg="cube2, " if separate else "", level_src="cube2" if separate else "cube"
    )
    fragment = harness.hlsl_to_essl(source, folder, f"include_{case.key}")
    axes = np.concatenate([cubemap.FACE_AXES.reshape(18, 3), np.zeros((18, 1))], axis=1).ravel().tolist()
    textures = [f"{case.key}_ktx2"] + ([f"{case.key}_ktx2_miplevel"] if separate else [])
    count = case.mip_count

    def job(name, m, values, tex=textures):
        return dict(
            id=f"{case.key}/hlsl/{name}",
            textures=tex,
            fragment=fragment,
            gridSize=m,
            vec4s={"CubebakeJob": list(values) + axes},
        )

    jobs = [job(f"decode/{k}", max(case.size >> k, 1), (k, 0, max(case.size >> k, 1), 0)) for k in range(count)]
    for k in range(count):
        m = max(case.size >> k, 1)
        if m < 2:
            continue
        jobs.append(job(f"hwlevel/{k}", m, (0, 0, m, 2)))
        for wanted in sorted({0, 1, count - 1}):
            jobs.append(job(f"specular/{k}/{wanted}", m, (0, 1.0 - wanted / (count - 1), m, 1)))
    jobs.append(job("irradiance", case.size, (0, 0, case.size, 3)))
    jobs.append(
        job("irradiance_cube", C.IRRADIANCE_SIZE, (0, 0, C.IRRADIANCE_SIZE, 4), [f"{case.key}_ktx2_irradiance"])
    )
    return jobs


@pytest.fixture(scope="module")
def gpu(baked):
    """Run the browser once over every file and include job; returns (cases, results, sh_coeffs)."""
    folder, cases = baked
    files = []
    for case in cases.values():
        for container, path in case.files.items():
            files.append(dict(id=f"{case.key}_{container}", path=str(path), container=container))
        for container, path in case.miplevel_files.items():
            files.append(dict(id=f"{case.key}_{container}_miplevel", path=str(path), container=container))
        for container, path in case.irradiance_files.items():
            files.append(dict(id=f"{case.key}_{container}_irradiance", path=str(path), container=container))
        for role, path in case.legacy_files.items():
            files.append(dict(id=f"{case.key}_legacy_{role}", path=str(path), container="dds"))
    # Control files: the rgba32f chain with faces +X / -X swapped and with rows flipped. The GPU must
    # see them differ from the true chain exactly where they were changed (the check can fail).
    from cubebake.io.dds import write_dds

    control = cases["rgba32f_8"]
    swapped = [lv[[1, 0, 2, 3, 4, 5]] for lv in control.encoded.levels]
    flipped = [lv[:, ::-1] for lv in control.encoded.levels]
    for name, levels in (("swapped", swapped), ("flipped", flipped)):
        write_dds(folder / f"control_{name}.dds", levels, "rgba32f")
        files.append(dict(id=f"control_{name}", path=str(folder / f"control_{name}.dds"), container="dds"))
    # Irradiance SH of a random radiance SH through cubebake.sh (RH2001 A_l), as the bake makes it.
    radiance_sh = np.random.default_rng(7).normal(size=(9, 3)) * np.array([2.0, 1.0, 0.5])
    sh_coeffs = sh.irradiance_sh(radiance_sh)
    jobs = []
    for case in cases.values():
        if case.label in INCLUDE_CHAINS and "ktx2" in case.files:
            jobs += _include_jobs(case, sh_coeffs)
    if harness.available("glslang", "spirv-cross"):
        for case in cases.values():
            if case.label in INCLUDE_CHAINS and "ktx2" in case.files:
                jobs += _hlsl_jobs(case, sh_coeffs, folder)
    # the same irradiance given to emit_shader as cubebake.sh's quadratic-form matrices
    first = cases[f"{ENCODINGS[0]}_{INCLUDE_CHAINS[0]}"]
    if "ktx2" in first.files:
        include = shader.emit_shader(
            "glsl",
            first.encoding,
            first.range,
            first.mip_count,
            sh.irradiance_matrices(radiance_sh),
            first.encoded.miplevel is not None,
        )
        jobs.append(
            dict(
                id=f"{first.key}/irradiance_matrices",
                textures=[f"{first.key}_ktx2"],
                prelude=include,
                k=0,
                expr="vec4(cubebake_irradiance(normalize(dir)), 1.0)",
            )
        )
    for container, path in _bc6h_files(folder).items():
        files.append(dict(id=f"bc6h_{container}", path=str(path), container=container, needs="bptc"))
    manifest = folder / "manifest.json"
    manifest.write_text(json.dumps(dict(axes=C.face_axes_flat(), files=files, jobs=jobs)))
    out = folder / "gpu.json"
    harness.run_node("gpu_sample.mjs", manifest, out, timeout=300)
    return cases, json.loads(out.read_text()), sh_coeffs


BC6H_SIZE = 32  # levels 32 .. 1: the bake whose BC6H error tests/test_bc6h.py measures on the CPU


def _bc6h_files(folder) -> dict:
    """sun_sky.hdr baked in bc6h at 16 faces: {"dds": path, "ktx2": path}, or {} without the
    bc6h extra (the BC6H case then skips)."""
    import importlib.util

    import cubebake
    from tests.conftest import SAMPLES

    if not (importlib.util.find_spec("ispc_texcomp") and importlib.util.find_spec("imagecodecs")):
        return {}
    out = folder / "bc6h"
    cubebake.bake(
        SAMPLES / "sun_sky.hdr", out, size=BC6H_SIZE, encoding="bc6h", formats=("exr", "dds", "ktx2"), irradiance_size=0
    )
    return {"dds": out / "sun_sky.dds", "ktx2": out / "sun_sky.ktx2"}


@pytest.mark.parametrize("container", CONTAINERS)
def test_gpu_samples_bc6h_as_the_independent_decoder_does(baked, gpu, container):
    """The GPU's BC6H decode (COMPRESSED_RGB_BPTC_UNSIGNED_FLOAT_EXT) of every texel of every level
    and face equals imagecodecs' decode of the blocks the file holds, and so stays within the
    BC6H error of the float chain that went in."""
    imagecodecs = pytest.importorskip(
        "imagecodecs", reason="the bc6h extra (imagecodecs, ispc-texcomp) is not installed"
    )
    from cubebake.io.exr import read_exr_cube
    from cubebake.io.texture import read_texture

    folder, _ = baked
    _, results, _ = gpu
    if not results.get("bptc"):
        pytest.skip(f"{results['renderer']} exposes no EXT_texture_compression_bptc: BC6H cannot be uploaded")
    res = results["files"][f"bc6h_{container}"]
    tex = read_texture(folder / "bc6h" / f"sun_sky.{container}")
    chain = read_exr_cube(folder / "bc6h" / "sun_sky.exr")  # the float chain, in halves
    assert res["mipCount"] == tex.mip_count == BC6H_SIZE.bit_length() and res["size"] == BC6H_SIZE
    for m, blocks in enumerate(tex.levels):
        n = max(BC6H_SIZE >> m, 1)
        b = blocks.shape[1]
        want = np.stack(
            [
                imagecodecs.bcn_decode(blocks[f].tobytes(), imagecodecs.BCN.FORMAT.BC6HU, shape=(4 * b, 4 * b, 3))[
                    :n, :n
                ]
                for f in range(6)
            ]
        ).astype(np.float64)
        got = _sampled(res, m)[..., :3]
        assert got.shape == want.shape
        assert np.max(np.abs(got - want)) <= GPU_BC6H * np.max(want), f"level {m}"
        level = chain[m][..., :3].astype(np.float64)
        bright = level.max(axis=-1)
        floor = 1e-3 * float((bright * cubemap.texel_solid_angles(n)).sum() / (6 * cubemap.texel_solid_angles(n).sum()))
        assert np.all(np.abs(got - level).max(axis=-1) <= BC6H_MAX * np.maximum(bright, floor)), f"level {m}"


def _file_result(results, case, container, suffix=""):
    if container not in case.files:
        pytest.fail(f"no {container} file for {case.key}: cubebake.io.{container} is missing", pytrace=False)
    return results["files"][f"{case.key}_{container}{suffix}"]


def _sampled(result, level):
    return C.grid(result["levels"][level]).astype(np.float64)


PARAMS = [(enc, chain, cont) for enc in ENCODINGS for chain in C.CHAINS for cont in CONTAINERS]


@pytest.mark.parametrize("encoding,chain,container", PARAMS)
def test_gpu_reads_the_exact_texels(gpu, encoding, chain, container):
    cases, results, _ = gpu
    case = cases[f"{encoding}_{chain}"]
    size = case.size
    res = _file_result(results, case, container)
    assert res["mipCount"] == case.mip_count and res["size"] == size
    for m, data in enumerate(case.encoded.levels):
        want = C.sampled_values(data, encoding)
        got = _sampled(res, m)
        assert got.shape == want.shape
        if encoding == "rgba8-srgb":  # hardware sRGB decode: GL allows a small conversion error
            np.testing.assert_allclose(
                got[..., :3], want[..., :3], rtol=0, atol=GPU_SRGB_DECODE, err_msg=f"{container} level {m}: sRGB decode"
            )
            np.testing.assert_allclose(
                got[..., 3], want[..., 3], rtol=0, atol=GPU_TEXEL, err_msg=f"{container} level {m} alpha"
            )
        else:
            np.testing.assert_allclose(
                got,
                want,
                rtol=GPU_TEXEL,
                atol=GPU_TEXEL,
                err_msg=f"{container} {encoding} level {m}: GPU texel != format definition of our bytes",
            )


def test_gpu_check_sees_swapped_faces_and_flipped_rows(gpu):
    """Control: files with two faces swapped or rows flipped are caught by the exact-texel check,
    and read back exactly as the permuted data (the page's face table and row order are the GL ones)."""
    cases, results, _ = gpu
    control = cases["rgba32f_8"]
    for name, permute in (("swapped", lambda a: a[[1, 0, 2, 3, 4, 5]]), ("flipped", lambda a: a[:, ::-1])):
        res = results["files"][f"control_{name}"]
        for m, data in enumerate(control.encoded.levels):
            got = _sampled(res, m)
            true = C.sampled_values(data, "rgba32f")
            if data.shape[1] > 1 or name == "swapped":
                assert not np.allclose(got, true, rtol=GPU_TEXEL, atol=GPU_TEXEL), f"{name} level {m} not detected"
            np.testing.assert_allclose(got, permute(true), rtol=GPU_TEXEL, atol=GPU_TEXEL)


@pytest.mark.parametrize("encoding,chain,container", PARAMS)
def test_gpu_decoded_matches_the_float_chain(gpu, encoding, chain, container):
    cases, results, _ = gpu
    case = cases[f"{encoding}_{chain}"]
    res = _file_result(results, case, container)
    for m, level in enumerate(case.chain):
        got = _sampled(res, m)
        decoded = C.decode_sampled(got, encoding, case.range)
        want = C.clipped_input(level[..., :3], encoding, case.range)
        bound = C.quantization_bound(want, got, encoding, case.range)
        if encoding == "rgba8-srgb":  # plus the hardware's sRGB decode error
            bound = bound + GPU_SRGB_DECODE * case.range
        err = np.abs(decoded - want)
        worst = np.unravel_index(np.argmax(err - bound), err.shape)
        assert np.all(err <= bound), (
            f"{container} {encoding} level {m}: |decoded - input| {err[worst]:.3g} > step bound {bound[worst]:.3g} "
            f"at {worst} (input {want[worst]:.6g}, decoded {decoded[worst]:.6g})"
        )
        # and cubebake's own decoder agrees with the GPU on the same bytes
        ours = decode_level(case.encoded.levels[m], encoding, case.range).astype(np.float64)[..., :3]
        np.testing.assert_allclose(
            decoded,
            ours,
            rtol=GPU_INCLUDE_DECODE,
            atol=GPU_INCLUDE_DECODE * case.range,
            err_msg=f"{container} {encoding} level {m}: cubebake.encode.decode_level",
        )


@pytest.mark.parametrize("encoding,chain,container", PARAMS)
def test_gpu_mip_level_from_alpha_or_the_separate_cube(gpu, encoding, chain, container):
    cases, results, _ = gpu
    case = cases[f"{encoding}_{chain}"]
    count = case.mip_count
    separate = case.encoded.miplevel is not None
    assert separate == bool(case.miplevel_files)
    where = case.entries[("specular", container)]["mip_level_in"]
    assert where == (case.miplevel_files[container].name if separate else "alpha"), where
    if count == 1:  # a single level is level 0; no encoding needs the separate cube for it
        assert not separate
        return
    if separate:
        res = _file_result(results, case, container, "_miplevel")
        channel, step = 0, 1 / 255
    else:
        res = _file_result(results, case, container)
        channel = 3
        step = {"rgba16f": 2.0**-11, "rgba32f": 1e-7, "rgb10a2": 1e-7, "rgba8": 1 / 255, "rgba8-srgb": 1 / 255}[
            encoding
        ]
    assert res["mipCount"] == count
    for m in range(count):
        level = _sampled(res, m)[..., channel] * (count - 1)
        assert np.all(np.abs(level - m) <= (0.5 * step + GPU_LEVEL_FROM_ALPHA) * (count - 1)), (
            f"{container} {encoding} M={count} level {m}: sampled level {np.unique(level)[:4]}"
        )


@pytest.mark.parametrize("encoding,chain,container", PARAMS)
def test_gpu_reads_the_irradiance_cube(gpu, encoding, chain, container):
    """The one-level irradiance cube: exact texels and decoded values within the quantization step."""
    cases, results, _ = gpu
    case = cases[f"{encoding}_{chain}"]
    res = _file_result(results, case, container, "_irradiance")
    data = case.irradiance_encoded.levels[0]
    r = case.irradiance_encoded.range_info.range
    assert res["mipCount"] == 1 and res["size"] == C.IRRADIANCE_SIZE
    assert case.entries[("irradiance", container)]["range"] == r
    got = _sampled(res, 0)
    want = C.sampled_values(data, encoding)
    tol = GPU_SRGB_DECODE if encoding == "rgba8-srgb" else GPU_TEXEL
    np.testing.assert_allclose(got, want, rtol=GPU_TEXEL, atol=tol, err_msg=f"{container} irradiance texels")
    decoded = C.decode_sampled(got, encoding, r)
    clipped = C.clipped_input(case.irradiance, encoding, r)
    bound = C.quantization_bound(clipped, got, encoding, r) + (GPU_SRGB_DECODE * r if encoding == "rgba8-srgb" else 0.0)
    assert np.all(np.abs(decoded - clipped) <= bound), f"{container} {encoding} irradiance decode"


@pytest.mark.parametrize("encoding,chain", [(e, c) for e in C.LEGACY for c in C.CHAINS])
def test_gpu_reads_the_legacy_dds_header(gpu, encoding, chain):
    """--dds-legacy outputs (R8G8B8A8 masks, L8 for the MIP-level cube) read by the page's parser."""
    cases, results, _ = gpu
    case = cases[f"{encoding}_{chain}"]
    expected = {"specular": case.encoded.levels, "irradiance": case.irradiance_encoded.levels}
    if case.encoded.miplevel is not None:
        expected["miplevel"] = case.encoded.miplevel
    assert set(case.legacy_files) == set(expected)
    for role, levels in expected.items():
        res = results["files"][f"{case.key}_legacy_{role}"]
        assert res["info"]["dx10"] is None and res["mipCount"] == len(levels), role
        name = "r8" if role == "miplevel" else encoding
        for m, data in enumerate(levels):
            np.testing.assert_allclose(
                _sampled(res, m),
                C.sampled_values(data, name),
                rtol=GPU_TEXEL,
                atol=GPU_TEXEL,
                err_msg=f"legacy {role} level {m}",
            )


def test_dds_headers_as_the_page_parsed_them(gpu):
    """Header fields the page's own DDS parser saw: cube caps, mip count, pitch, DX10 cube flag."""
    cases, results, _ = gpu
    for case in cases.values():
        for suffix, count in (("", case.mip_count), ("_miplevel", case.mip_count), ("_irradiance", 1)):
            key = f"{case.key}_dds{suffix}"
            if key not in results["files"]:
                assert suffix == "_miplevel" and case.encoded.miplevel is None, key
                continue
            info = results["files"][key]["info"]
            h, dx10 = info["header"], info["dx10"]
            assert (h["caps2"] & 0xFE00) == 0xFE00, key  # CUBEMAP and all six faces
            assert h["caps"] & 0x1000 and (count == 1 or (h["caps"] & 0x400008) == 0x400008), key
            assert h["mipMapCount"] == count and h["flags"] & 0x20000, key
            assert dx10["resourceDimension"] == 3 and dx10["miscFlag"] & 4 and dx10["arraySize"] == 1, key
            assert info["trailingBytes"] == 0, key


# -- the shader include on the GPU: GLSL directly, HLSL through SPIR-V and spirv-cross -------------

INCLUDE_PARAMS = [(lang, enc, chain) for lang in ("glsl", "hlsl") for enc in ENCODINGS for chain in INCLUDE_CHAINS]


def _job(results, case, name, lang="glsl"):
    """A job's pixels; HLSL jobs ran the HLSL include cross-compiled to GLSL ES by way of SPIR-V."""
    if lang == "hlsl":
        harness.require("glslang", "spirv-cross")
    key = f"{case.key}/{'hlsl/' if lang == 'hlsl' else ''}{name}"
    if key not in results["jobs"]:
        pytest.fail(f"no include job {key}: the KTX2 files are missing", pytrace=False)
    return C.grid(results["jobs"][key]).astype(np.float64)


@pytest.mark.parametrize("lang,encoding,chain", INCLUDE_PARAMS)
def test_include_decode_on_the_gpu(gpu, lang, encoding, chain):
    cases, results, _ = gpu
    case = cases[f"{encoding}_{chain}"]
    res = _file_result(results, case, "ktx2")
    for k in range(case.mip_count):
        got = _job(results, case, f"decode/{k}", lang)[..., :3]
        want = C.decode_sampled(_sampled(res, k), encoding, case.range)
        np.testing.assert_allclose(
            got,
            want,
            rtol=GPU_INCLUDE_DECODE,
            atol=GPU_INCLUDE_DECODE * case.range,
            err_msg=f"include cubebake_decode, {encoding} level {k}",
        )


@pytest.mark.parametrize("lang,encoding,chain", INCLUDE_PARAMS)
def test_include_level_selection_on_the_gpu(gpu, lang, encoding, chain):
    """cubebake_hardware_level returns the LOD the GPU picked (grid of level k -> k), and
    cubebake_specular reads level max(wanted, k) at that direction."""
    cases, results, _ = gpu
    case = cases[f"{encoding}_{chain}"]
    size = case.size
    res = _file_result(results, case, "ktx2")
    count = case.mip_count
    for k in range(count):
        m = max(size >> k, 1)
        if m < 2:
            continue
        hw = _job(results, case, f"hwlevel/{k}", lang)[..., 0]
        assert np.all(np.abs(hw - k) <= 0.01 * (count - 1) + 1e-4), (
            f"{encoding} grid {k}: hardware level {np.unique(hw)[:4]}"
        )
        for wanted in sorted({0, 1, count - 1}):
            got = _job(results, case, f"specular/{k}/{wanted}", lang)[..., :3]
            level = max(wanted, k)
            ratio = 1 << (level - k)
            src = C.decode_sampled(_sampled(res, level), encoding, case.range)  # (6, n_l, n_l, 3)
            want = src[:, np.arange(m)[:, None] // ratio, np.arange(m)[None, :] // ratio]
            np.testing.assert_allclose(
                got,
                want,
                rtol=GPU_INCLUDE_DECODE,
                atol=GPU_INCLUDE_DECODE * case.range,
                err_msg=f"{encoding} grid {k}, wanted level {wanted}: expected level {level}",
            )


@pytest.mark.parametrize("lang,encoding,chain", INCLUDE_PARAMS)
def test_include_decodes_the_irradiance_cube_on_the_gpu(gpu, lang, encoding, chain):
    """cubebake_irradiance_cube decodes the <name>_irradiance cube with its own range."""
    cases, results, _ = gpu
    case = cases[f"{encoding}_{chain}"]
    res = _file_result(results, case, "ktx2", "_irradiance")
    r = case.irradiance_encoded.range_info.range
    got = _job(results, case, "irradiance_cube", lang)[..., :3]
    want = C.decode_sampled(_sampled(res, 0), encoding, r)
    np.testing.assert_allclose(got, want, rtol=GPU_INCLUDE_DECODE, atol=GPU_INCLUDE_DECODE * r)


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_include_hardware_level_with_trilinear_filtering(gpu, encoding):
    """With LINEAR_MIPMAP_LINEAR the level channel interpolates between levels, so
    cubebake_hardware_level returns the GPU's fractional LOD: about log2(16 / m) on a grid of m
    pixels per face edge (the GPU's own log2 is approximate), and for every encoding the same LOD
    as the exact float32 level channel of rgba32f, to within the encoding's level quantization."""
    cases, results, _ = gpu
    if not results["floatLinear"]:
        pytest.fail("the WebGL2 context lacks OES_texture_float_linear: RGBA32F cannot be filtered", pytrace=False)
    case = cases[f"{encoding}_16"]
    reference = cases["rgba32f_16"]
    count = case.mip_count
    step = 1 / 255 if case.encoded.miplevel is not None or encoding in ("rgba8", "rgba8-srgb") else 2.0**-11
    if encoding == "rgba32f":
        step = 0.0
    for m in TRILINEAR_GRIDS:
        hw = _job(results, case, f"hwlevel_trilinear/{m}")[..., 0]
        exact = _job(results, reference, f"hwlevel_trilinear/{m}")[..., 0]
        lod = np.log2(16 / m)
        assert np.abs(exact - lod).max() <= GPU_TRILINEAR_LOD, (
            f"grid {m}: GPU LOD {np.unique(exact)[:4]}, log2 {lod:.4f}"
        )
        err = np.abs(hw - exact).max()
        assert err <= 0.5 * step * (count - 1) + GPU_LEVEL_FROM_ALPHA * 10, (
            f"{encoding} grid {m}: level channel gives {np.unique(hw)[:4]}, the GPU's LOD is {np.unique(exact)[:4]}"
        )


@pytest.mark.parametrize("lang,encoding,chain", [p for p in INCLUDE_PARAMS if p[1] == ENCODINGS[0]])
def test_include_irradiance_on_the_gpu(gpu, lang, encoding, chain):
    """cubebake_irradiance at every texel direction equals cubebake.sh.eval_sh of the bake's E_lm
    (and the test's own term-by-term SH sum); also when the include was given RH2001 matrices."""
    cases, results, sh_coeffs = gpu
    case = cases[f"{encoding}_{chain}"]
    size = case.size
    directions = cubemap.texel_directions(size)
    want = sh.eval_sh(sh_coeffs, directions)
    np.testing.assert_allclose(want, sh_sum(sh_coeffs, directions), rtol=0, atol=1e-12)
    names = ["irradiance"]
    if lang == "glsl" and f"{case.key}/irradiance_matrices" in results["jobs"]:
        names.append("irradiance_matrices")
    assert lang == "hlsl" or chain != INCLUDE_CHAINS[0] or len(names) == 2
    for name in names:
        got = _job(results, case, name, lang)[..., :3]
        np.testing.assert_allclose(got, want, rtol=0, atol=GPU_SH_IRRADIANCE * np.abs(want).max(), err_msg=name)
