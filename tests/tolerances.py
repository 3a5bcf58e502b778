"""Every numerical tolerance of the test suite, in one place, with the reason for each.

Relative tolerances are |got - want| / |want| unless stated. Keep each section to its concept.
"""

# -- Conventions (cubemap.py) ----------------------------------------------------------------------
SOLID_ANGLE_SUM = 1e-12  # 6 N^2 exact texel solid angles vs 4 pi, absolute, float64
ROUND_TRIP_DIRECTION = 1e-12  # direction -> (face, s, t) -> direction, absolute per component
LUMINANCE_FLOAT32 = 1e-6  # cubemap.luminance of float32 RGB vs the float64 sum, relative (float32 rounding)


# -- Layouts and resampling (layouts.py, resample.py) ----------------------------------------------
CONSTANT_MAP = 2e-6  # a constant map through any layout / resample, relative per texel: float32
#   rounding of a weighted mean of equal values (sum w c / sum w), a few ulps at 1.0
ENERGY = 5e-3  # solid-angle-weighted sum of each channel, input vs resampled cube, relative
#   (balanced midpoint rule + exact bright scatter; measured <= 0.07 % on the shared maps)
CUBE_OVERLAP_REFERENCE = 1e-5  # fast exact cube -> cube vs float64 numpy reference, relative
#   (float32 output of the same float64 sums)
LATLONG_REFERENCE_MEDIAN = 0.01  # lat-long -> cube vs a finely supersampled float64 reference:
#   median relative per-texel difference on a smooth map with a sharp bright patch
LATLONG_REFERENCE_MAX = 0.06  # max difference relative to the patch's level: bright texels are
#   scattered as sub-texels of 1/8 of the smallest output texel, so an edge texel can be off by a
#   few percent of the patch's level (energy stays exact; measured 2.5 % and 5 %)
ROUND_TRIP_SMOOTH = 0.03  # smooth lat-long (32 rows) -> cube (48) -> lat-long, max relative per texel:
#   two box resamplings of a gradient, each shifting values by up to half a texel (measured 1.8 %)
HALF = 1.0 / 1024  # relative precision of an OpenEXR half (10-bit mantissa), for write/read checks
KERNER_MEAN = 5e-3  # KernerEnvCube vs KernerEnvLatLong resampled at 32: solid-angle means, relative
KERNER_DIRECTION_DEG = 1.0  # luminance-weighted mean directions, degrees
KERNER_TEXEL_MEDIAN = 0.01  # per-texel relative luminance difference at 32 x 32 faces: median
KERNER_TEXEL_P90 = 0.04  # ... 90th percentile, and 99th: the two files differ in texel-centre
KERNER_TEXEL_P99 = 0.15  # convention (OpenEXR cube texels sit on the face edges) and in their own
#   resampling, so the edges of bright objects differ (measured 0.34 %, 1.9 %, 8.1 %; max 24 %)


# -- Prefilter (lobes.py, prefilter.py) -----------------------------------------------------------
LOBE_MAPPING = 1e-12  # level <-> roughness <-> power round trips, float64 arithmetic only
LOBE_INTEGRAL = 1e-6  # trapezoid rule on 2e6 intervals of the normalized lobe vs 1
PREFILTER_EXACT = 1e-4  # exact=True vs the input-texel reference, relative, every texel (float32 taps, 1e-9 cutoff)
PREFILTER_FAST_RMS = 2.5e-3  # fast default vs the input-texel reference: RMS relative luminance error
#   per level over random texels and the 32 next to the brightest input texel (the accuracy target)
PREFILTER_FAST_MAX = 7.5e-3  # ... and the largest relative error per level
PREFILTER_FLOOR = 1e-4  # ... relative to max(reference, this x the level's largest luminance)
PREFILTER_CONSTANT = 5e-6  # a constant map through every level, size and lobe, relative: N and A of the
#   same taps, so only float32 rounding: c A and A stored as float32 taps, summed in float32 lanes of
#   up to 64 taps (8 ulps each), then divided (measured up to 2.1e-6, 23 ulps at 0.75)
PREFILTER_ENERGY = 5e-3  # solid-angle-weighted mean of every level vs the input's, where the output grid
#   resolves the lobe and the input's texels are finer than it (the discrete normalization keeps the
#   energy to O(h^2) there)
PREFILTER_PROFILE = 2e-3  # one bright texel: the level vs (e+1)/(2 pi) cos^e times its energy, where > 1e-3 of peak
PREFILTER_INTERPOLATE = 1e-6  # interpolate_level vs its float64 numpy reference, relative to the largest
#   value: float32 rounding of the same float64 sums (summation order may differ)


# -- Spherical harmonics (sh.py) --------------------------------------------------------------------
SH_BASIS = 1e-13  # numba recurrence vs the Cartesian table, absolute (|Y_lm| < 3), float64 rounding
SH_ORTHONORMAL_GAUSS = 1e-11  # Gram matrix of bands 0..4 by a 40^2-point Gauss rule per face (rounding)
SH_ORTHONORMAL_CUBE64 = 3e-4  # same by the texel midpoint rule at N = 64: O(1 / N^2), measured 1.5e-4
SH_PROJECTION = 1e-12  # kernel vs numpy reference, relative to max |L_lm| (float64 summation order)
SH_CONSTANT_L00 = 1e-12  # constant cube: L00 vs c sqrt(4 pi), relative (solid angles sum to 4 pi)
SH_CONSTANT_OTHERS = 1e-9  # constant cube, bands 1..3 (zero by the cube's symmetry), absolute per unit c
SH_CONSTANT_BAND4 = 2.0  # band 4 of a constant: midpoint-rule error, |L_4m| <= this x c / N^2 (measured 1.68)
SH_IRRADIANCE_CONSTANT = 1e-12  # SH irradiance of a constant vs pi c, relative
EXACT_AXIS_NORMALS = 1e-12  # exact cube at axis normals (horizon on texel edges, even N), relative
EXACT_CONSTANT = 1.5e-4  # exact cube of a constant at N = 64: horizon band only, measured 6.6e-5, rel.
EXACT_FLOAT64 = 1e-12  # tiled quadtree walk (float64) vs numpy brute force (*), rel. (measured 2e-14)
EXACT_STORAGE = 1e-6  # irradiance_cube (float32 output) vs float64 numpy brute force, rel. to max
DELTA_ORDER2_BOUND = 3.0 / 32.0  # max_t |k_2(t) - max(t, 0)|, attained at t = 0 (RH2001's "9 %"), x power
DELTA_EXACT_N15 = 4e-3  # one texel of an N = 15 cube vs an ideal delta: |V / Omega - d| + horizon, x power
SH_MATRIX = 1e-12  # n^T M n vs sum E_lm Y_lm, relative to max |E|
SH_ROTATION = 1e-12  # coefficients of a 90-degree-rotated cube vs the rotation rule, relative to L00
SH_MIN_IRRADIANCE = 1e-9  # min_irradiance of a delta vs -19/480 power, relative
AVERAGE_VS_L00 = 1e-6  # average_rgb vs L00 Y00, relative (the brief's bound; rounding in fact)
# irradiance_cube of a 256-face sun-and-sky cube, fine level 64 / 128 vs 256: (max |dE| / mean E,
# max |dE| / E), measured (2.5e-3, 2.0e-2) and (4.0e-4, 2.7e-3), the largest at the sun's horizon
PYRAMID_64 = (4e-3, 3e-2)
PYRAMID_128 = (8e-4, 5e-3)
KERNER_CUBE_VS_LATLONG = 5e-3  # SH9 of the Kerner cube vs lat-long files, max |dL| / L00 (measured 2.5e-3 at 64 faces)
# Order-2 SH irradiance vs the exact cube for each team envmap (64-face cube, 16-face irradiance):
# ceilings on (mean_relative, max_relative_to_mean) of compare_irradiance, 1.25 x the measured values
# (in brackets). Order 2 allows at most (3/32) x power = 0.375 x the mean irradiance anywhere (the
# clamped-cosine truncation bound, checked separately for every map); sun-dominated maps come near
# it, overcast ones are far below. RH2001 report < 1 % mean for their (sun-free) maps.
SH_ENVMAP_ERRORS = {
    "openexr_KernerEnvCube.exr": (0.062, 0.17),  # (0.0495, 0.1305) sunny parking lot
    "openexr_KernerEnvLatLong.exr": (0.062, 0.17),  # (0.0496, 0.1302) same scene
    "openexr_OrientationCube.exr": (0.0012, 0.0045),  # (0.0009, 0.0035) synthetic, smooth
    "openexr_OrientationLatLong.exr": (0.0012, 0.0045),  # (0.0009, 0.0035)
    "polyhaven_forest_slope_1k.hdr": (0.029, 0.055),  # (0.0226, 0.0435) diffused sun
    "polyhaven_kiara_1_dawn_1k.hdr": (0.044, 0.155),  # (0.0346, 0.1233) dawn
    "polyhaven_potsdamer_platz_1k.hdr": (0.023, 0.033),  # (0.0177, 0.0259) overcast
    "polyhaven_rooitou_park_1k.hdr": (0.34, 0.37),  # (0.2669, 0.2923) sun 6.5e4: rings below zero
    "polyhaven_st_fagans_interior_1k.hdr": (0.025, 0.11),  # (0.0193, 0.0862) windows and lamps
    "polyhaven_studio_small_03_1k.hdr": (0.34, 0.35),  # (0.2692, 0.2760) spot light: rings below zero
    "threejs_moonless_golf_1k.hdr": (0.059, 0.16),  # (0.0469, 0.1265) lamps at night
}


# -- Encodings and containers (encode.py, io/dds.py, io/ktx2.py) ----------------------------------
ENCODE_HALF_STEP = 0.5  # encode -> decode error bound, in quantization steps of the encoding
ENCODE_SLACK = 1e-6  # extra absolute slack in the unit stored domain: float32 decode + pow rounding
RGB9E5_SLACK_REL = 1e-6  # rgb9e5 decode vs clipped input, relative, beyond half a mantissa step (float32 output)


# -- Independent readers and the shader include (shader.py, tests/js) -------------------------------
SHADER_SH_MATRIX = 1e-12  # quadratic form (n,1)^T M (n,1) vs the SH sum, absolute, float64 (same algebra)
# The GPU (WebGL2 on ANGLE / SwiftShader, float32) against values computed in float64 from our bytes:
GPU_TEXEL = 1e-6  # UNORM code / (2^b - 1) and float texels through an RGBA32F target, rel. and abs.
GPU_SRGB_DECODE = 2e-5  # hardware sRGB -> linear vs IEC 61966-2-1 in float64, absolute on [0, 1] (SwiftShader: 7.7e-6)
GPU_LEVEL_FROM_ALPHA = 1e-6  # sampled alpha (M - 1) vs m, beyond half the alpha quantization step
GPU_INCLUDE_DECODE = 2e-5  # the include's decode (float32 pow on the GPU) vs float64, relative (abs: x R)
GPU_SH_IRRADIANCE = 1e-5  # the include's SH quadratic form in float32 vs the float64 SH sum, x max |E|
GPU_TRILINEAR_LOD = (
    0.05  # GPU's fractional cube LOD vs log2(footprint), levels (its log2 is approximate; SwiftShader 0.026)
)


# -- The whole bake (pipeline.py) ----------------------------------------------------------------
BAKE_AVERAGE_RGB = 5e-3  # solid-angle mean of the normalized sharpest level vs 1 (the prefilter's energy bound)


# -- OpenEXR's exrenvmap as an outside reader (tests/test_exr_independent.py) --------------------
EXR_ENVMAP_FILTER = 0.03  # |exrenvmap - f| for f = 1 + 0.6 d: its 5x5 antialiasing filter and half storage


# -- QA: baking converted maps and user-facing checks (tests/test_converted_bakes.py) ---------------
# studio.exr (lat-long, sharp softboxes) converted with `cubebake convert`, then baked, against the
# bake of studio.exr itself (levels RGB, irradiance cube 8):
QA_CONVERTED_SAME_SIZE = HALF  # converted at the bake's face size: cube -> cube is then a copy, so only
#   the half rounding of the converted EXR (<= 2^-11) remains, and once more through average_rgb;
#   per texel relative, every level (measured 4.3e-4 at 32 faces)
QA_CONVERTED_L1 = 0.02  # converted to a 128-face cube, baked at 32, vs the bake of the lat-long's own texels:
#   solid-angle-weighted sum |a - b| / sum |a| per level (the resampling's blur at the softbox edges)
QA_CONVERTED_MAX = 0.05  # ... largest |a - b| / max |a| per level
QA_PROBE_L1 = 0.04  # a 256-texel angular probe made from a 64-face cube of studio.exr (4 x 4 solid-angle-
#   weighted subsamples per texel), baked at 16, vs the bake of the 64-face cube: per level as above
#   (measured 2.1e-2 level 0, from the resampling of the probe at the softbox edges, 7.7 % L1 on the
#   -Z face where the probe's rim is; <= 5.1e-3 other levels)
QA_PROBE_MAX = 0.04  # ... largest |a - b| / max |a| per level (measured 2.5e-2)
QA_CONVERTED_SH = 2e-3  # SH coefficients, max |dL_lm| / L00, coarser and probe cases (measured 6.1e-4, 5.9e-4)
QA_CONVERTED_AVERAGE = 1e-3  # average_rgb, relative (measured 2e-4 and 1.4e-4)

# -- the GGX chain (tests/test_prefilter_ggx.py): fit, smoothness; its accuracy targets are the
# PREFILTER_FAST_* above, on the same texels
GGX_FIT = 2.5e-4  # the sum of cosine powers vs the GGX weight, relative, over theta in [0, pi/2), every
#   alpha of 2- to 10-level chains (lobes.ggx_cosine_powers; measured at most 1.8e-4)
GGX_SMOOTH = 1e-4  # largest second difference along a row of (fast - brute force), relative to the
#   row's mean, on a smooth sky: no noise (measured 2.4e-5 at most; the brute force's own second
#   differences are 1e-2 to 5e-2 there, an importance sampler's noise would be of that order)
