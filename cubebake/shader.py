"""The shader include that matches a bake: decode, roughness-to-level, level selection, SH irradiance.

:func:`emit_shader` returns the text of one HLSL or GLSL include for one bake. Everything that
the bake decided is baked into it as constants, so an engine that uses the include samples the
files exactly the way cubebake meant them:

* **decode** of the chosen texel encoding and range R (the expressions come from
  :func:`cubebake.encode.decode_expressions`, the same table the encoder is tested against);
* **lobe parameter to MIP level**: level m of an M-level chain was filtered with
  alpha_p(m) = alpha_max ** s_m, s_m = 1 - m / (M - 1) (Hoffman 2010; the "gloss" mapping uses the
  same g = 1 - m / (M - 1)), so a material with parameter s in [0, 1] (1 = mirror, 0 = widest
  lobe) reads level ``(1 - s) (M - 1)``;
* **level selection**: the level the hardware would pick for the pixel's footprint is read back
  from the texture itself: every texel of level m stores m / (M - 1) in alpha (or in the R channel
  of the separate ``<name>_miplevel`` cube, when alpha is taken or too coarse). A trilinear
  ``texture()`` / ``Sample()`` of that channel therefore returns the hardware's continuous LOD
  divided by (M - 1). The include samples ``max(level wanted, level the hardware picked)``, so a
  sharp level is never minified into aliasing (the technique of CubeMapGen / cmft's "mip level in
  alpha");
* **SH irradiance**: E(n) = sum_lm E_lm Y_lm(n) for l <= 2 with the real SH basis of Ramamoorthi
  and Hanrahan 2001 (their eq. 3 constants), evaluated as the quadratic form of their eq. 12,
  E(n) = (n, 1)^T M_c (n, 1) per colour channel c, with the three symmetric 4 x 4 matrices M_c
  written into the include as constants.

References: R. Ramamoorthi, P. Hanrahan, "An Efficient Representation for Irradiance Environment
Maps", SIGGRAPH 2001. N. Hoffman, "Crafting Physically Motivated Shading Models for Game
Development", SIGGRAPH 2010 course.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import SettingsError
from .settings import ENCODING_NAMES

LANGUAGES = ("hlsl", "glsl")

# Real SH basis constants, l <= 2 (Ramamoorthi and Hanrahan 2001, eq. 3), for the coefficient
# order (l, m) = (0,0), (1,-1), (1,0), (1,1), (2,-2), (2,-1), (2,0), (2,1), (2,2):
#   Y00 = K0, Y1-1 = K1 y, Y10 = K1 z, Y11 = K1 x,
#   Y2-2 = K2 x y, Y2-1 = K2 y z, Y20 = K3 (3 z^2 - 1), Y21 = K2 x z, Y22 = K4 (x^2 - y^2)
SH_K0 = 0.5 * math.sqrt(1.0 / math.pi)
SH_K1 = math.sqrt(3.0 / (4.0 * math.pi))
SH_K2 = 0.5 * math.sqrt(15.0 / math.pi)
SH_K3 = 0.25 * math.sqrt(5.0 / math.pi)
SH_K4 = 0.25 * math.sqrt(15.0 / math.pi)


def sh_irradiance_matrices(sh_coeffs) -> np.ndarray:
    """The quadratic-form matrices M_c of E(n) = (n, 1)^T M_c (n, 1) for irradiance SH E_lm.

    sh_coeffs : array (K, 3), K in {1, 4, 9}: irradiance coefficients E_lm (already convolved with
        the clamped cosine, units of irradiance W m^-2 or the bake's normalized units) in the order
        of the module docstring; missing bands count as zero.
    Returns (3, 4, 4) float64, symmetric, indexed [channel, row, column] with (x, y, z, 1).

    Expanding sum_lm E_lm Y_lm(n) with the basis constants above and collecting the monomials
    x^2, y^2, z^2, xy, yz, xz, x, y, z, 1 (using x^2 + y^2 + z^2 = 1 nowhere, so the form is exact
    for unit n only):  (R&H 2001 eq. 12 with their A_l c_i folded into E_lm)
        M00 = K4 E22      M11 = -K4 E22     M22 = 3 K3 E20     M33 = K0 E00 - K3 E20
        M01 = K2 E2-2 / 2 M12 = K2 E2-1 / 2 M02 = K2 E21 / 2
        M03 = K1 E11 / 2  M13 = K1 E1-1 / 2 M23 = K1 E10 / 2
    """
    e = np.asarray(sh_coeffs, dtype=np.float64)
    if e.ndim != 2 or e.shape[1] != 3 or e.shape[0] not in (1, 4, 9):
        raise SettingsError(
            f"SH coefficients must have shape (1|4|9, 3), got {e.shape}",
            fix="pass the irradiance coefficients E_lm of bands l <= 2",
        )
    if not np.all(np.isfinite(e)):
        raise SettingsError("SH coefficients contain NaN or infinity")
    c = np.zeros((9, 3), dtype=np.float64)
    c[: e.shape[0]] = e
    m = np.zeros((3, 4, 4), dtype=np.float64)
    for ch in range(3):
        e00, e1m1, e10, e11, e2m2, e2m1, e20, e21, e22 = c[:, ch]
        mat = m[ch]
        mat[0, 0] = SH_K4 * e22
        mat[1, 1] = -SH_K4 * e22
        mat[2, 2] = 3.0 * SH_K3 * e20
        mat[3, 3] = SH_K0 * e00 - SH_K3 * e20
        mat[0, 1] = mat[1, 0] = 0.5 * SH_K2 * e2m2
        mat[1, 2] = mat[2, 1] = 0.5 * SH_K2 * e2m1
        mat[0, 2] = mat[2, 0] = 0.5 * SH_K2 * e21
        mat[0, 3] = mat[3, 0] = 0.5 * SH_K1 * e11
        mat[1, 3] = mat[3, 1] = 0.5 * SH_K1 * e1m1
        mat[2, 3] = mat[3, 2] = 0.5 * SH_K1 * e10
    return m


def _float(x: float) -> str:
    """A float literal valid in both HLSL and GLSL that round-trips the float32 value."""
    x = float(np.float32(x))
    if not math.isfinite(x):
        raise SettingsError(f"shader constant {x!r} is not finite")
    text = f"{x:.9g}"  # 9 significant digits round-trip every float32
    if "e" in text:
        mant, exp = text.lower().split("e")
        if "." not in mant:
            mant += ".0"
        return f"{mant}e{int(exp)}"
    return text if "." in text else text + ".0"


def _matrix_literal(language: str, mat: np.ndarray) -> str:
    # GLSL mat4(...) takes columns; HLSL float4x4(...) takes rows. M is symmetric, so the same
    # 16 numbers in row order mean the same matrix in both.
    ctor = "mat4" if language == "glsl" else "float4x4"
    rows = [", ".join(_float(v) for v in mat[r]) for r in range(4)]
    inner = ",\n    ".join(rows)
    return f"{ctor}(\n    {inner})"


def emit_shader(
    language: str,
    encoding: str,
    range_: float,
    mip_count: int,
    sh_coeffs,
    miplevel_separate: bool,
    irradiance_range: float | None = None,
    roughness_map: str | None = None,
) -> str:
    """The text of the include (HLSL or GLSL) that matches one bake.

    language : "hlsl" or "glsl" (GLSL that compiles as ``#version 300 es`` and desktop 330+; the
        include has no ``#version`` line).
    encoding : one of settings.ENCODINGS; range_ : the range R the files were encoded with (> 0).
    mip_count : M >= 1, levels in the specular chain.
    sh_coeffs : (K, 3) irradiance SH E_lm, K in {1, 4, 9}, or (3, 4, 4) quadratic-form matrices
        (see :func:`sh_irradiance_matrices`).
    miplevel_separate : the MIP level is in the separate ``<name>_miplevel`` R8 cube (True) or in
        the alpha of the specular cube (False); see ``cubebake.encode.needs_miplevel_cube``.
    irradiance_range : the range R of the ``<name>_irradiance`` cube (it has its own auto range),
        or None when the bake wrote no irradiance cube; adds ``cubebake_irradiance_cube``.
    roughness_map : for a GGX chain (``--lobe ggx``), the map its levels were filtered with
        ("gltf" or "filament", settings.ROUGHNESS_MAPS); adds ``cubebake_level_from_roughness``
        (perceptual roughness r -> level: r (M - 1), or r (2 - r) (M - 1)) and
        ``cubebake_specular_roughness``. None (phong, blinn): the include is as before.
    """
    if language not in LANGUAGES:
        raise SettingsError(f"unknown shader language {language!r}", fix="use one of: hlsl, glsl")
    if encoding not in ENCODING_NAMES:
        raise SettingsError(f"unknown encoding {encoding!r}", fix=f"use one of: {', '.join(ENCODING_NAMES)}")
    if not (isinstance(range_, (int, float)) and math.isfinite(range_) and range_ > 0):
        raise SettingsError(f"range must be a positive finite number, got {range_!r}")
    if not isinstance(mip_count, (int, np.integer)) or mip_count < 1:
        raise SettingsError(f"mip count must be a whole number >= 1, got {mip_count!r}")
    from .encode import needs_miplevel_cube

    if not miplevel_separate and needs_miplevel_cube(encoding, int(mip_count)):
        raise SettingsError(
            f"the MIP level of {encoding} with {mip_count} levels cannot live in alpha",
            fix="pass miplevel_separate=True and bind the <name>_miplevel cube",
        )
    coeffs = np.asarray(sh_coeffs, dtype=np.float64)
    matrices = coeffs if coeffs.shape == (3, 4, 4) else sh_irradiance_matrices(coeffs)
    if not np.all(np.isfinite(matrices)):
        raise SettingsError("SH matrices contain NaN or infinity")
    decode = _decode_source(language, encoding, float(range_))
    irradiance_cube = ""
    if irradiance_range is not None:
        if not (
            isinstance(irradiance_range, (int, float)) and math.isfinite(irradiance_range) and irradiance_range > 0
        ):
            raise SettingsError(f"irradiance range must be a positive finite number, got {irradiance_range!r}")
        irradiance_cube = _IRRADIANCE_CUBE[language].format(
            range=_float(irradiance_range),
            range_repr=repr(float(irradiance_range)),
            decode=_decode_source(language, encoding, float(irradiance_range)),
        )
    body = _GLSL if language == "glsl" else _HLSL
    levels_note = (
        "the R channel of the separate <name>_miplevel cube (R8)"
        if miplevel_separate
        else "the alpha channel of the specular cube"
    )
    lvl = _LEVEL_SEPARATE if miplevel_separate else _LEVEL_ALPHA
    text = body.format(
        encoding=encoding,
        range=_float(range_),
        range_repr=repr(float(range_)),
        mips=int(mip_count),
        mips_f=_float(mip_count),
        levels_note=levels_note,
        decode=decode,
        level_fn=lvl[language],
        spec_params=_SPEC_PARAMS[language][miplevel_separate],
        spec_args=_SPEC_ARGS[language][miplevel_separate],
        m_r=_matrix_literal(language, matrices[0]),
        m_g=_matrix_literal(language, matrices[1]),
        m_b=_matrix_literal(language, matrices[2]),
        irradiance_cube=irradiance_cube,
    )
    if roughness_map is not None:
        if roughness_map not in _GGX_LOD:
            raise SettingsError(f"unknown roughness map {roughness_map!r}", fix="use one of: gltf, filament")
        block = _GGX_LEVEL[language].format(lod=_GGX_LOD[roughness_map], name=roughness_map)
        block = block.replace("SPEC_PARAMS", _SPEC_PARAMS[language][miplevel_separate])
        block = block.replace("SPEC_ARGS", _SPEC_ARGS[language][miplevel_separate])
        marker = "// Diffuse irradiance E(n)"
        text = text.replace(marker, block + marker, 1)
    return text


_GGX_LOD = {"gltf": "r", "filament": "r * (2.0 - r)"}
"""The level coordinate lod = level / (M - 1) of perceptual roughness r, per roughness map."""

_GGX_LEVEL = {
    "glsl": """// GGX chain ({name} roughness map): level m / (M - 1) = lod holds perceptual roughness r with
// lod = {lod} (alpha = r^2), so roughness r reads level lod (M - 1).
float cubebake_level_from_roughness(float roughness)
{{
    float r = clamp(roughness, 0.0, 1.0);
    return ({lod}) * (CUBEBAKE_MIP_COUNT - 1.0);
}}

// Prefiltered GGX radiance for perceptual roughness r in direction dir (the reflection vector),
// never sharper than the level the hardware picked.
vec3 cubebake_specular_roughness(SPEC_PARAMS, vec3 dir, float roughness)
{{
    float level = max(cubebake_level_from_roughness(roughness), cubebake_hardware_level(SPEC_ARGS));
    return cubebake_sample_level(specular, dir, level);
}}

""",
    "hlsl": """// GGX chain ({name} roughness map): level m / (M - 1) = lod holds perceptual roughness r with
// lod = {lod} (alpha = r^2), so roughness r reads level lod (M - 1).
float cubebake_level_from_roughness(float roughness)
{{
    float r = saturate(roughness);
    return ({lod}) * (CUBEBAKE_MIP_COUNT - 1.0);
}}

// Prefiltered GGX radiance for perceptual roughness r in direction dir (the reflection vector),
// never sharper than the level the hardware picked.
float3 cubebake_specular_roughness(SPEC_PARAMS, SamplerState samp, float3 dir, float roughness)
{{
    float level = max(cubebake_level_from_roughness(roughness), cubebake_hardware_level(SPEC_ARGS));
    return cubebake_sample_level(specular, samp, dir, level);
}}

""",
}


def _decode_source(language: str, encoding: str, range_: float) -> str:
    """The body of cubebake_decode(s) for ``language``, from encode.decode_expressions."""
    from .encode import decode_expressions

    # one expression of the sampled texel `s` (vec4 / float4), of type vec3 / float3
    return f"    return {decode_expressions(encoding, range_)[language]};"


_IRRADIANCE_CUBE = {
    "glsl": """
// Diffuse irradiance from the <name>_irradiance cube (one level, the same encoding as the specular
// cube but its own range R = {range_repr}), in direction n.
const float CUBEBAKE_IRRADIANCE_RANGE = {range};

vec3 cubebake_irradiance_cube(highp samplerCube irradiance, vec3 n)
{{
    vec4 s = textureLod(irradiance, n, 0.0);
{decode}
}}
""",
    "hlsl": """
// Diffuse irradiance from the <name>_irradiance cube (one level, the same encoding as the specular
// cube but its own range R = {range_repr}), in direction n.
static const float CUBEBAKE_IRRADIANCE_RANGE = {range};

float3 cubebake_irradiance_cube(TextureCube irradiance, SamplerState samp, float3 n)
{{
    float4 s = irradiance.SampleLevel(samp, n, 0.0);
{decode}
}}
""",
}

_LEVEL_ALPHA = {
    "glsl": """\
// The level the hardware picks for this pixel, in levels: alpha holds m / (M - 1) on level m, and
// an implicit-derivative (trilinear) texture() of it returns that LOD / (M - 1). Fragment shaders only.
float cubebake_hardware_level(highp samplerCube specular, vec3 dir)
{
    return texture(specular, dir).a * (CUBEBAKE_MIP_COUNT - 1.0);
}""",
    "hlsl": """\
// The level the hardware picks for this pixel, in levels: alpha holds m / (M - 1) on level m, and
// a trilinear Sample() of it returns that LOD / (M - 1). Pixel shaders only.
float cubebake_hardware_level(TextureCube specular, SamplerState samp, float3 dir)
{
    return specular.Sample(samp, dir).a * (CUBEBAKE_MIP_COUNT - 1.0);
}""",
}
_LEVEL_SEPARATE = {
    "glsl": """\
// The level the hardware picks for this pixel, in levels: the R8 cube <name>_miplevel holds
// m / (M - 1) on level m, and a trilinear texture() of it returns that LOD / (M - 1). Bind it with
// the same size, level count and LINEAR_MIPMAP_LINEAR filtering as the specular cube.
float cubebake_hardware_level(highp samplerCube miplevel, vec3 dir)
{
    return texture(miplevel, dir).r * (CUBEBAKE_MIP_COUNT - 1.0);
}""",
    "hlsl": """\
// The level the hardware picks for this pixel, in levels: the R8 cube <name>_miplevel holds
// m / (M - 1) on level m, and a trilinear Sample() of it returns that LOD / (M - 1). Bind it with
// the same size and level count as the specular cube and a trilinear sampler.
float cubebake_hardware_level(TextureCube miplevel, SamplerState samp, float3 dir)
{
    return miplevel.Sample(samp, dir).r * (CUBEBAKE_MIP_COUNT - 1.0);
}""",
}
_SPEC_PARAMS = {
    "glsl": {False: "highp samplerCube specular", True: "highp samplerCube specular, highp samplerCube miplevel"},
    "hlsl": {False: "TextureCube specular", True: "TextureCube specular, TextureCube miplevel"},
}
_SPEC_ARGS = {
    "glsl": {False: "specular, dir", True: "miplevel, dir"},
    "hlsl": {False: "specular, samp, dir", True: "miplevel, samp, dir"},
}

_GLSL = """\
// cubebake shader include (GLSL; #version 300 es or desktop 330+), generated for this bake:
//   encoding {encoding}, range R = {range_repr}, M = {mips} MIP levels,
//   MIP level stored in {levels_note}.
// Regenerate it with the bake; the constants below must match the files.
#ifndef CUBEBAKE_INCLUDED
#define CUBEBAKE_INCLUDED

const float CUBEBAKE_RANGE = {range};
const float CUBEBAKE_MIP_COUNT = {mips_f};

// Linear radiance of one sampled texel (the value textureLod / texture returned).
vec3 cubebake_decode(vec4 s)
{{
{decode}
}}

// MIP level for lobe parameter s in [0, 1] (1 = mirror, alpha_p = alpha_max^s; 0 = widest lobe):
// level m was filtered with s_m = 1 - m / (M - 1), so s reads level (1 - s) (M - 1).
float cubebake_level_from_s(float s)
{{
    return (1.0 - clamp(s, 0.0, 1.0)) * (CUBEBAKE_MIP_COUNT - 1.0);
}}

// Decoded radiance of the specular cube at an explicit level (any shader stage).
vec3 cubebake_sample_level(highp samplerCube specular, vec3 dir, float level)
{{
    return cubebake_decode(textureLod(specular, dir, level));
}}

{level_fn}

// Prefiltered specular radiance for lobe parameter s in direction dir (normally the reflection
// vector): the wanted level, but never sharper than the level the hardware picked.
vec3 cubebake_specular({spec_params}, vec3 dir, float s)
{{
    float level = max(cubebake_level_from_s(s), cubebake_hardware_level({spec_args}));
    return cubebake_sample_level(specular, dir, level);
}}

// Diffuse irradiance E(n) from the bake's SH (l <= 2) as (n, 1)^T M (n, 1) per channel
// (Ramamoorthi and Hanrahan 2001, eq. 12). n must be unit length. To change the coefficients at
// run time, replace the three constants by `uniform mat4 cubebake_sh_matrix[3];` (std140: 3 mat4,
// 192 bytes, r g b), filled with the same numbers (the matrices are symmetric, so row or column
// order does not matter).
const mat4 CUBEBAKE_SH_R = {m_r};
const mat4 CUBEBAKE_SH_G = {m_g};
const mat4 CUBEBAKE_SH_B = {m_b};

vec3 cubebake_irradiance(vec3 n)
{{
    vec4 p = vec4(n, 1.0);
    return vec3(dot(p, CUBEBAKE_SH_R * p), dot(p, CUBEBAKE_SH_G * p), dot(p, CUBEBAKE_SH_B * p));
}}
{irradiance_cube}
#endif // CUBEBAKE_INCLUDED
"""

_HLSL = """\
// cubebake shader include (HLSL, SM 4.0+), generated for this bake:
//   encoding {encoding}, range R = {range_repr}, M = {mips} MIP levels,
//   MIP level stored in {levels_note}.
// Regenerate it with the bake; the constants below must match the files.
#ifndef CUBEBAKE_INCLUDED
#define CUBEBAKE_INCLUDED

static const float CUBEBAKE_RANGE = {range};
static const float CUBEBAKE_MIP_COUNT = {mips_f};

// Linear radiance of one sampled texel (the value SampleLevel / Sample returned).
float3 cubebake_decode(float4 s)
{{
{decode}
}}

// MIP level for lobe parameter s in [0, 1] (1 = mirror, alpha_p = alpha_max^s; 0 = widest lobe):
// level m was filtered with s_m = 1 - m / (M - 1), so s reads level (1 - s) (M - 1).
float cubebake_level_from_s(float s)
{{
    return (1.0 - saturate(s)) * (CUBEBAKE_MIP_COUNT - 1.0);
}}

// Decoded radiance of the specular cube at an explicit level (any shader stage).
float3 cubebake_sample_level(TextureCube specular, SamplerState samp, float3 dir, float level)
{{
    return cubebake_decode(specular.SampleLevel(samp, dir, level));
}}

{level_fn}

// Prefiltered specular radiance for lobe parameter s in direction dir (normally the reflection
// vector): the wanted level, but never sharper than the level the hardware picked.
float3 cubebake_specular({spec_params}, SamplerState samp, float3 dir, float s)
{{
    float level = max(cubebake_level_from_s(s), cubebake_hardware_level({spec_args}));
    return cubebake_sample_level(specular, samp, dir, level);
}}

// Diffuse irradiance E(n) from the bake's SH (l <= 2) as (n, 1)^T M (n, 1) per channel
// (Ramamoorthi and Hanrahan 2001, eq. 12). n must be unit length. To change the coefficients at
// run time, replace the three constants by a constant buffer
// `cbuffer CubebakeSH {{ float4x4 cubebake_sh_matrix[3]; }}` (192 bytes, r g b) filled with the same
// numbers (the matrices are symmetric, so row- or column-major packing does not matter).
static const float4x4 CUBEBAKE_SH_R = {m_r};
static const float4x4 CUBEBAKE_SH_G = {m_g};
static const float4x4 CUBEBAKE_SH_B = {m_b};

float3 cubebake_irradiance(float3 n)
{{
    float4 p = float4(n, 1.0);
    return float3(dot(p, mul(CUBEBAKE_SH_R, p)), dot(p, mul(CUBEBAKE_SH_G, p)), dot(p, mul(CUBEBAKE_SH_B, p)));
}}
{irradiance_cube}
#endif // CUBEBAKE_INCLUDED
"""


# -- The split-sum table of cubebake envbrdf ------------------------------------------------------


def emit_envbrdf_shader(language: str, settings, file_name: str) -> str:
    """The include (HLSL or GLSL) that reads a ``cubebake envbrdf`` table (cubebake.envbrdf).

    language : "hlsl" or "glsl"; settings : the table's cubebake.envbrdf.EnvBrdfSettings;
    file_name : the table's file, named in the include's comment.
    ``cubebake_envbrdf(lut, n_dot_v, x, f0)`` returns F0 A + B, x the row coordinate (the gloss s
    for blinn, the perceptual roughness r for ggx): the table's texel (row j, column i) is at
    n.v = (i + 0.5) / W, x = (j + 0.5) / H, so texture coordinates (n.v, x) sample it with row 0
    at v = 0. With multiscatter the table holds Filament's (B, A + B) and
    ``cubebake_envbrdf_energy_compensation`` returns 1 + F0 (1 / (A + B) - 1) (Filament 5.3.4.7).
    """
    if language not in LANGUAGES:
        raise SettingsError(f"unknown shader language {language!r}", fix="use one of: hlsl, glsl")
    glsl = language == "glsl"
    vec3, vec2 = ("vec3", "vec2") if glsl else ("float3", "float2")
    params = "highp sampler2D lut" if glsl else "Texture2D lut, SamplerState samp"
    args = "lut" if glsl else "lut, samp"
    sample = (
        "textureLod(lut, vec2(clamp(n_dot_v, 0.0, 1.0), clamp(x, 0.0, 1.0)), 0.0).rg"
        if glsl
        else "lut.SampleLevel(samp, float2(saturate(n_dot_v), saturate(x)), 0.0).rg"
    )
    row = "gloss s (1 = sharpest)" if settings.model == "blinn" else "perceptual roughness r (0 = sharpest)"
    lines = [
        f"// cubebake envbrdf include ({'GLSL, #version 300 es or desktop 330+' if glsl else 'HLSL, SM 4.0+'}), generated",
        f"// for {file_name}: {settings.width} x {settings.height}, model {settings.model}, visibility "
        f"{settings.visibility}{', multiscatter' if settings.multiscatter else ''}.",
        f"// Texel (row j, column i): n.v = (i + 0.5) / {settings.width}, {row} = (j + 0.5) / {settings.height};",
        f"// R = {'B, G = A + B (Filament)' if settings.multiscatter else 'A, G = B'}. Bind it with bilinear filtering"
        " and clamp-to-edge addressing.",
        "#ifndef CUBEBAKE_ENVBRDF_INCLUDED",
        "#define CUBEBAKE_ENVBRDF_INCLUDED",
        "",
        "// The table's two values at (n.v, x), x the row coordinate.",
        f"{vec2} cubebake_envbrdf_texel({params}, float n_dot_v, float x)",
        "{",
        f"    return {sample};",
        "}",
        "",
        "// The split-sum specular factor F0 A + B: multiply the prefiltered radiance by it.",
        f"{vec3} cubebake_envbrdf({params}, float n_dot_v, float x, {vec3} f0)",
        "{",
        f"    {vec2} t = cubebake_envbrdf_texel({args}, n_dot_v, x);",
    ]
    if settings.multiscatter:
        lines += [
            "    return lerp(t.xxx, t.yyy, f0);" if not glsl else "    return mix(t.xxx, t.yyy, f0);",
            "}",
            "",
            "// Filament's energy compensation of the multiple scattering: multiply the specular by it.",
            f"{vec3} cubebake_envbrdf_energy_compensation({params}, float n_dot_v, float x, {vec3} f0)",
            "{",
            f"    {vec2} t = cubebake_envbrdf_texel({args}, n_dot_v, x);",
            "    return 1.0 + f0 * (1.0 / t.y - 1.0);",
        ]
    else:
        lines += ["    return f0 * t.x + t.y;"]
    lines += ["}", "", "#endif // CUBEBAKE_ENVBRDF_INCLUDED", ""]
    return "\n".join(lines)
