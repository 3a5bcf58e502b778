"""The emitted shader include: it compiles as GLSL (ES 3.00, desktop 3.30, Vulkan 4.50) and HLSL with
glslangValidator, for every encoding and both places of the MIP level, and its SH quadratic form
equals the SH sum. (Its numbers on a GPU are checked in test_js_webgl.py.)"""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

from cubebake import shader
from cubebake.encode import needs_miplevel_cube
from cubebake.errors import SettingsError
from cubebake.settings import ENCODINGS
from tests.js import harness
from tests.tolerances import SHADER_SH_MATRIX

GLSL_MAIN = """
uniform highp samplerCube u_specular;
uniform highp samplerCube u_irradiance;
{miplevel_uniform}
uniform float u_s;
in vec3 v_dir;
out vec4 o_color;
void main()
{{
    vec3 n = normalize(v_dir);
    o_color = vec4(cubebake_specular(u_specular, {miplevel_arg}n, u_s) + cubebake_irradiance(n)
                   + cubebake_irradiance_cube(u_irradiance, n), 1.0);
}}
"""

HLSL_MAIN = """
TextureCube g_specular : register(t0);
TextureCube g_irradiance : register(t2);
{miplevel_uniform}
SamplerState g_sampler : register(s0);
cbuffer Params : register(b0) {{ float g_s; }};
float4 main(float3 dir : TEXCOORD0) : SV_Target
{{
    float3 n = normalize(dir);
    return float4(cubebake_specular(g_specular, {miplevel_arg}g_sampler, n, g_s) + cubebake_irradiance(n)
                  + cubebake_irradiance_cube(g_irradiance, g_sampler, n), 1.0);
}}
"""


def glsl_program(include: str, separate: bool, version: str) -> str:
    """A fragment shader around the GLSL include; version e.g. "300 es" or "330"."""
    main = GLSL_MAIN.format(
        miplevel_uniform="uniform highp samplerCube u_miplevel;" if separate else "",
        miplevel_arg="u_miplevel, " if separate else "",
    )
    return f"#version {version}\nprecision highp float;\n{include}{main}"


VULKAN_MAIN = """
layout(set = 0, binding = 0) uniform highp samplerCube u_specular;
layout(set = 0, binding = 2) uniform highp samplerCube u_irradiance;
{miplevel_uniform}
layout(push_constant) uniform Params {{ float s; }} params;
layout(location = 0) in vec3 v_dir;
layout(location = 0) out vec4 o_color;
void main()
{{
    vec3 n = normalize(v_dir);
    o_color = vec4(cubebake_specular(u_specular, {miplevel_arg}n, params.s) + cubebake_irradiance(n)
                   + cubebake_irradiance_cube(u_irradiance, n), 1.0);
}}
"""


def vulkan_program(include: str, separate: bool) -> str:
    """A Vulkan GLSL 450 fragment shader around the include (compiled to SPIR-V with -V)."""
    main = VULKAN_MAIN.format(
        miplevel_uniform="layout(set = 0, binding = 1) uniform highp samplerCube u_miplevel;" if separate else "",
        miplevel_arg="u_miplevel, " if separate else "",
    )
    return f"#version 450\n{include}{main}"


def hlsl_program(include: str, separate: bool) -> str:
    main = HLSL_MAIN.format(
        miplevel_uniform="TextureCube g_miplevel : register(t1);" if separate else "",
        miplevel_arg="g_miplevel, " if separate else "",
    )
    return include + main


def glslang(path, *flags) -> subprocess.CompletedProcess:
    return subprocess.run(["glslangValidator", *flags, str(path)], capture_output=True, text=True, timeout=60)


def sample_coeffs(rng) -> np.ndarray:
    return rng.normal(size=(9, 3)) * np.array([1.0, 0.5, 0.25])


CASES = [
    (enc, m, sep)
    for enc in ENCODINGS
    for m in (3, 5)
    for sep in (False, True)
    if sep or not needs_miplevel_cube(enc, m)
]


@pytest.mark.parametrize(
    "encoding,mips,separate", [c if k == 0 else pytest.param(*c, marks=pytest.mark.slow) for k, c in enumerate(CASES)]
)
def test_include_compiles(tmp_path, rng, encoding, mips, separate):
    harness.require("glslang")
    coeffs = sample_coeffs(rng)
    glsl = shader.emit_shader("glsl", encoding, 4.0, mips, coeffs, separate, irradiance_range=2.0)
    hlsl = shader.emit_shader("hlsl", encoding, 4.0, mips, coeffs, separate, irradiance_range=2.0)
    for version, name in (("300 es", "es.frag"), ("330", "gl330.frag")):
        path = tmp_path / name
        path.write_text(glsl_program(glsl, separate, version))
        proc = glslang(path)
        assert proc.returncode == 0, (
            f"GLSL {version} ({encoding}, M={mips}, separate={separate}):\n{proc.stdout}{proc.stderr}"
        )
    path = tmp_path / "vk.frag"
    path.write_text(vulkan_program(glsl, separate))
    proc = glslang(path, "-V", "-o", str(tmp_path / "vk.spv"))
    assert proc.returncode == 0, (
        f"Vulkan GLSL 450 ({encoding}, M={mips}, separate={separate}):\n{proc.stdout}{proc.stderr}"
    )
    path = tmp_path / "ps.hlsl"
    path.write_text(hlsl_program(hlsl, separate))
    proc = glslang(path, "-D", "-V", "-e", "main", "-S", "frag", "-o", str(tmp_path / "ps.spv"))
    assert proc.returncode == 0, f"HLSL ({encoding}, M={mips}, separate={separate}):\n{proc.stdout}{proc.stderr}"


def test_validator_rejects_a_broken_include(tmp_path, rng):
    """The compile test can fail: an include with an undefined name is refused in both languages."""
    harness.require("glslang")
    glsl = shader.emit_shader("glsl", "rgba8", 4.0, 5, sample_coeffs(rng), False, irradiance_range=2.0)
    glsl = glsl.replace("(CUBEBAKE_MIP_COUNT - 1.0);\n}", "(CUBEBAKE_MIP_COUNT - undefined_name);\n}", 1)
    path = tmp_path / "bad.frag"
    path.write_text(glsl_program(glsl, False, "300 es"))
    assert glslang(path).returncode != 0
    hlsl = shader.emit_shader("hlsl", "rgba8", 4.0, 5, sample_coeffs(rng), False, irradiance_range=2.0)
    hlsl = hlsl.replace("(CUBEBAKE_MIP_COUNT - 1.0);\n}", "(CUBEBAKE_MIP_COUNT - undefined_name);\n}", 1)
    path = tmp_path / "bad.hlsl"
    path.write_text(hlsl_program(hlsl, False))
    assert glslang(path, "-D", "-V", "-e", "main", "-S", "frag", "-o", str(tmp_path / "bad.spv")).returncode != 0


def sh_sum(coeffs: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Slow reference: E(n) = sum_lm E_lm Y_lm(n) with the real basis written out term by term."""
    x, y, z = directions[..., 0], directions[..., 1], directions[..., 2]
    basis = np.stack(
        [
            np.full_like(x, 0.5 * np.sqrt(1 / np.pi)),
            np.sqrt(3 / (4 * np.pi)) * y,
            np.sqrt(3 / (4 * np.pi)) * z,
            np.sqrt(3 / (4 * np.pi)) * x,
            0.5 * np.sqrt(15 / np.pi) * x * y,
            0.5 * np.sqrt(15 / np.pi) * y * z,
            0.25 * np.sqrt(5 / np.pi) * (3 * z * z - 1),
            0.5 * np.sqrt(15 / np.pi) * x * z,
            0.25 * np.sqrt(15 / np.pi) * (x * x - y * y),
        ],
        axis=-1,
    )
    return basis @ coeffs


def test_sh_matrices_equal_the_sh_sum(rng):
    coeffs = sample_coeffs(rng)
    d = rng.normal(size=(200, 3))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    m = shader.sh_irradiance_matrices(coeffs)
    p = np.concatenate([d, np.ones((200, 1))], axis=-1)
    quad = np.einsum("ni,cij,nj->nc", p, m, p)
    np.testing.assert_allclose(quad, sh_sum(coeffs, d), rtol=0, atol=SHADER_SH_MATRIX)
    # lower orders: missing bands are zero
    np.testing.assert_allclose(
        np.einsum("ni,cij,nj->nc", p, shader.sh_irradiance_matrices(coeffs[:4]), p),
        sh_sum(np.concatenate([coeffs[:4], np.zeros((5, 3))]), d),
        atol=SHADER_SH_MATRIX,
    )


def test_emit_shader_constants_and_errors(rng):
    coeffs = sample_coeffs(rng)
    text = shader.emit_shader("glsl", "rgba8", 6.0, 7, coeffs, False)
    assert "const float CUBEBAKE_RANGE = 6.0;" in text and "const float CUBEBAKE_MIP_COUNT = 7.0;" in text
    assert "6.0 * pow(s.rgb, vec3(2.2))" in text
    with pytest.raises(SettingsError):
        shader.emit_shader("metal", "rgba8", 6.0, 7, coeffs, False)
    with pytest.raises(SettingsError):
        shader.emit_shader("glsl", "rgb9e5", 1.0, 7, coeffs, False)  # rgb9e5 has no alpha for the level
    with pytest.raises(SettingsError):
        shader.emit_shader("glsl", "rgba8", 0.0, 7, coeffs, False)
    with pytest.raises(SettingsError):
        shader.emit_shader("glsl", "rgba8", 1.0, 7, np.zeros((5, 3)), False)
    with pytest.raises(SettingsError):
        shader.emit_shader("glsl", "rgba8", 1.0, 7, coeffs, False, irradiance_range=float("nan"))
    assert "cubebake_irradiance_cube" not in text
    with_cube = shader.emit_shader("glsl", "rgba8", 6.0, 7, coeffs, False, irradiance_range=1.5)
    assert "const float CUBEBAKE_IRRADIANCE_RANGE = 1.5;" in with_cube and "1.5 * pow(s.rgb, vec3(2.2))" in with_cube
    # the same bake gives the same text
    assert text == shader.emit_shader("glsl", "rgba8", 6.0, 7, coeffs.copy(), False)
