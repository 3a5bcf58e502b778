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


# -- cubebake validate and preview (validate.py, preview.py) ---------------------------------------
VALIDATE_QUADRATURE = 1e-9  # the 1-D sphere integrals of the analytic highlights vs their closed forms and
#   vs 1 (Gauss-Legendre panels; a 4e5-point midpoint sum for the brute force, error ~1e-11)
VALIDATE_PHONG_MEASURED = 2e-3  # phong at 64 and 256 faces: every ratio vs 1 (measured <= 4.7e-4 at 16 to
#   256 faces: the analytic kernel is the filter, so only the discretization remains)
VALIDATE_GGX_MEASURED = 2.5e-3  # ggx, gltf and filament maps, 64 and 256 faces, both cases: every ratio vs 1
#   (measured <= 2.9e-4 at first, 1.01e-3 since the sharp terms read coarser blocks (ggx-speed), level 1
#   at 64 faces, filament: the fit of the weight by cosine powers, 2e-4, and the fast prefilter's error,
#   whose target is 0.25% RMS; the mirror level 0 exactly 1); validate's own t0 (0.5%) allows it more
PREVIEW_CONSTANT = 2e-3  # a constant map's preview vs L (F0 + (1 - F0)(1 - n.v)^5) + albedo L per pixel,
#   relative: the EXR chain's half floats (2^-11) times the half-stored average's round trip
PREVIEW_GGX_CONSTANT = 2e-3  # a constant map's GGX preview vs L (F0 A + B) + albedo L per pixel, A and B by
#   envbrdf.split_sum at the pixel's own n.v and r: the half floats of PREVIEW_CONSTANT and the preview's
#   128-column table read linearly in n.v (measured 8.0e-4 at 128 x 64, 9.7e-4 at 512 x 256; 4e-4 at
#   n.v >= 1/128; a table with its end columns half a column inside was 9e-3 off at the silhouette)
PREVIEW_SAMPLER = 1e-6  # the cube sampler at texel centres vs the texel, relative (float32 texels, float64 sums)


# -- BC6H (bc6h.py, tests/test_bc6h.py) ----------------------------------------------------------------
# The relative error r of cubebake.encode (the worst channel against the texel's brightest, floor
# 1e-3 of the level's mean), decoded by imagecodecs (bcdec) against the float chain, of the bundled
# sun_sky.hdr at 32 faces, --bc6h-quality basic. One 4 x 4 block holds two line segments of colours
# interpolated in half-float bit space, so a block holding the sun and the sky fits neither well:
# the small levels, where one block covers a large part of a face, lose most.
BC6H_RMS = {32: 0.03, 16: 0.035, 8: 0.09, 4: 0.2, 2: 0.12, 1: 2e-3}  # per face size: solid-angle-
#   weighted RMS of r (measured 1.6 %, 1.9 %, 5.1 %, 12.3 %, 6.5 %, 0.06 %)
BC6H_MEDIAN = {32: 3e-3, 16: 7e-3, 8: 0.012, 4: 0.1, 2: 6e-3, 1: 1e-3}  # ... weighted median (measured
#   0.12 %, 0.34 %, 0.58 %, 5.4 %, 0.29 %, 0.04 %)
BC6H_MAX = 0.65  # the largest r of any texel of any level (measured 44.5 %, a 16-texel face's sun edge)
BC6H_CONSTANT = 2e-3  # a constant cube, every level and texel: half rounding (2**-11) and the endpoint
#   quantization of one-colour blocks (measured 0.06 %)
BC6H_SIDECAR = 1e-6  # the sidecar's per-level figures vs the test's own recomputation from the file
#   (same decoded values; float32 vs float64 sums)
BC6H_DECODERS = 0.0  # OpenImageIO's BC6H decode of our DDS vs imagecodecs' of the same blocks: both
#   follow the format's exact integer decode to half floats (measured identical)
GPU_BC6H = 0.0  # WebGL2 (SwiftShader) sampling of our BC6H cube vs imagecodecs' decode of the same
#   blocks, per texel: the GPU returns the same halves (measured identical)


# -- The Khronos glTF-IBL-Sampler as a peer (tests/peer_khronos.py, tests/test_khronos_peer.py) ------
# Its chain of rooitou_park at 512 x 256 with the luminance capped at 4, 128 faces, 256 samples
# (GGX, R32G32B32A32_SFLOAT), against the input-texel GGX brute force; relative luminance error at
# 48 random texels and the 32 next to the brightest input texel per level (docs/peer-khronos.md).
KHRONOS_SAMPLER_RMS = 0.10  # every level 1..6: measured 3.2, 4.7, 4.8, 4.4, 6.9, 8.1 % (its filtered
#   importance sampling: 256 Hammersley samples read from a mip of its own cube; 1024 samples quarter it)
KHRONOS_SAMPLER_MAX = 0.30  # ... max: measured 12.1, 12.1, 13.7, 11.1, 15.0, 20.2 %
KHRONOS_WRONG_RMS = 0.25  # the worst RMS of levels 1..3 must exceed this with no quarter turn (measured
#   121 %) and with alpha = r (85 %): an orientation or roughness mapping that is wrong fails by far
KHRONOS_LEVEL0_FLUX = 5e-3  # level 0 vs the input, solid-angle-weighted sum per channel (measured
#   -0.02 %, -0.01 %, -0.002 % on the capped map; with the sun, at 256 faces: -1.9, -1.7, -1.3 %)
KHRONOS_LEVEL0_MEDIAN = 0.025  # level 0 vs the lat-long texel holding each texel centre, median relative
#   luminance difference (a bilinear point sample of its resampled cube; measured 1.3 %, 37 % with no turn)


# -- r11g11b10f (tests/test_r11g11b10f.py) ---------------------------------------------------------
R11G11B10F_HALF_STEP_REL = 0.0  # decode vs clipped input beyond half a mantissa step, relative: the
# rounding is exact (nearest of the representable values; the differences are exact in float64), measured 0


# -- The split-sum tables (envbrdf.py, tests/test_envbrdf.py) -------------------------------------
ENVBRDF_QUADRATURE = 5e-5  # A and B at the default nodes (48 x 32) vs 2x the nodes in each direction,
#   absolute: the integration error (measured <= 3e-5 for blinn smith, at the kink of Walter's G1 at
#   a = 1.6; <= 5e-6 for the others on a 64 x 64 table)
ENVBRDF_NOISE_D2 = 1e-4  # second differences (along n.v and along the rows) of that error: the integration
#   noise a table's curvature carries, far below the 1e-3 a half-float table resolves (|A| <= 1)
ENVBRDF_MC_BLINN = 0.01  # quadrature vs the independent Monte Carlo (tests/reference_envbrdf.py), |dA| and |dB|
ENVBRDF_MC_GGX = 0.005  # relative to A + B, at n.v >= 0.3 and moderate lobes; the MC's standard error must be
#   <= a quarter of the tolerance (measured 0.015 % to 0.074 % at 2^21 samples), so a pass is not luck;
#   the differences measured 0.15 % at most (Blinn-Phong) and 0.13 % (GGX), within 2.3 standard errors
ENVBRDF_MIRROR = 1e-4  # alpha -> 0 (GGX alpha = 1e-6, Blinn-Phong alpha_p = 1e8) vs the mirror's Fresnel,
#   absolute: the lobe's width changes A and B by O(alpha / n.v) for smith-schlick (k = alpha / 2),
#   O(1 / (alpha_p n.v^2)) for ksk, less for the others, at n.v >= 0.05
ENVBRDF_FURNACE = 1e-5  # A + B <= 1 + this for the energy-conserving terms: the quadrature error at the
#   sharpest GGX rows, where A + B is 1 - 4e-9 (measured max 1 + 5e-6 at 48 x 32 nodes)
ENVBRDF_SMITH_BLINN_MAX = (1.15, 1.30)  # blinn + smith: Walter's Beckmann G1 on a Blinn-Phong D is not
#   Smith's G1 of that D, so A + B exceeds 1 at rough, grazing texels: 1.236 at n.v = 1/128, s = 1/128 (64 wide)
ENVBRDF_GPU_BILINEAR = 1e-4  # the include on WebGL2 (SwiftShader) vs float64 bilinear interpolation of the
#   table's half floats, absolute: float32 arithmetic, and filter weights that GPUs hold in fixed point
#   (the test's quarter-texel positions make them exact; measured 3.7e-9); a flipped row order is off by
#   0.1 and more


# -- Octahedral maps (octahedral.py, --layout / --out-layout octahedral, --shape octahedral) --------
OCTAHEDRAL_SOLID_ANGLE = 1e-10  # closed-form texel solid angles vs the L'Huilier subdivision reference,
#   relative per texel (both exact up to rounding: measured 2.5e-13 at 33 texels)
OCTAHEDRAL_DENSITY_MIDPOINT = 1e-5  # ... vs a 300 x 300 midpoint rule of the density 1 / |P|^3, relative
#   (the rule's O(h^2) error; measured up to 1.1e-6)
OCTAHEDRAL_ENERGY = 1e-3  # cube -> octahedral -> cube through convert: solid-angle-weighted sum per channel,
#   relative (the brief's 0.1 %; balanced midpoint rule: measured 4.6e-6 there, 3.1e-4 back)
OCTAHEDRAL_CHAIN_VS_CUBE_RMS = 5e-3  # bilinear lookups of the octahedral and the cube chain of a smooth map
#   at random directions, relative luminance, levels of >= 16 faces: RMS (the brief's 0.5 %; measured
#   5.6e-4 and 2.0e-3 at 32 and 16 faces) ...
OCTAHEDRAL_CHAIN_VS_CUBE_MAX = 0.025  # ... and largest: bilinear interpolation errs to first order across
#   the creases of both maps (the octahedron's edges, the cube's), measured 0.81 % and 1.6 %
OCTAHEDRAL_SEAM_RATIO = 2.0  # largest step of a bilinear lookup along an arc crossing a fold line / the
#   largest step 2 to 8 samples around it: measured 1.02 with the gutter, 1e10 without (clamped edges)
OCTAHEDRAL_INPUT_VS_LATLONG = 0.02  # the bake of an octahedral map converted from a smooth lat-long vs the
#   lat-long's own bake, relative luminance per texel (the conversion's resampling: measured 1.3 % at
#   the sharpest level, <= 0.26 % below)


# -- the GGX chain (tests/test_prefilter_ggx.py): fit, smoothness; its accuracy targets are the
# PREFILTER_FAST_* above, on the same texels
GGX_FIT = 2.5e-4  # the sum of cosine powers vs the GGX weight, relative, over theta in [0, pi/2), every
#   alpha of 2- to 10-level chains (lobes.ggx_cosine_powers; measured at most 1.8e-4)
GGX_POLYNOMIAL_FAST = 5e-4  # a mixture of wide integer powers summed as one polynomial lobe (the fast
#   chain's blocks and interpolation) vs the brute force, relative luminance, largest per level, a
#   1e4 sun near a face's horizon (tests/test_prefilter_ggx.py; measured 7.2e-5)
GGX_POLYNOMIAL_EXACT = 1e-5  # ... the same with exact=True (point taps; measured 7.6e-7: float32 lanes)
GGX_LADDER_FAST = 2e-4  # a mixture's sharp point-tap terms of doubling exponents summed as ladder
#   lobes vs the brute force, relative luminance, largest per level, beside a 1e4 sun
#   (tests/test_prefilter_ggx.py; measured 4.1e-5: the terms' cutoffs)
GGX_LADDER_EXACT = 3e-5  # ... the same with exact=True (measured 7.2e-6: float32 lanes, the powers by squaring)
GGX_SMOOTH = 1e-4  # largest second difference along a row of (fast - brute force), relative to the
#   row's mean, on a smooth sky: no noise (measured 2.4e-5 at most; the brute force's own second
#   differences are 1e-2 to 5e-2 there, an importance sampler's noise would be of that order)
