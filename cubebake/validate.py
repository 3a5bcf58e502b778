"""``cubebake validate``: bake one superbright texel (and a small disc) with the user's settings and
compare every level with the highlight the shading model gives for the same lobe parameter.

The check
---------
The environment is black but for one input texel of radiance 1 / Omega (energy 1) at a known
direction d (case "texel"), or a disc of about 2 degrees radius of total energy 1 (case "disc").
It is baked by :func:`cubebake.bake` with the user's settings (size, mips, lobe, mapping,
roughness map, alpha_max / gloss, exact, keep_base; the output encoding, containers, orientation and diffuse
settings do not change the chain's lobe and are set to the fastest: EXR only, no irradiance
cube). Each level, times the recorded ``average_rgb`` (normalization undone), is compared at its
own texel centres R_i with the analytic highlight of the same level,

    A(R_i) = sum_j L_j Omega_j k(angle(R_i, d_j)),

the sum over the non-black input texels j and k the highlight kernel of the lobe (1/sr, below).
Per level:

* peak ratio: baked / analytic at the output texel where the analytic is largest (the texel
  nearest the highlight);
* width ratio: baked / analytic half-energy width, the angle from the highlight's centre within
  which half of the level's energy lies (sum of value x texel solid angle, texels sorted by
  angle, linearly interpolated). It is estimated identically from the same texels for both, so
  the texel grid's coarseness cancels; unlike a width at half maximum it does not depend on how
  near a texel centre falls to the peak;
* energy ratio: sum_i baked(R_i) Omega_i / sum_i A(R_i) Omega_i over the level's texels.

A level passes when |ratio - 1| <= t0 + K / p for each of the three, with (t0, K) per lobe and
figure in :data:`TOLERANCES` and p the level's lobe parameter alpha_p (for GGX, t0 + K alpha;
its K is 0, so t0 at every level, the mirror's included).

The analytic highlights (n = v = R, the usual prefiltered-cubemap assumption)
-------------------------------------------------------------------------------
With the viewer in the mirror direction, n = v = R, a light direction L at angle theta from R has
n.l = cos(theta) and, the half vector h halfway between v and L, n.h = cos(theta / 2). The
highlight kernel is what the BRDF, times n.l, weighs the incoming radiance with:

``phong``: the normalized Phong lobe (Phong 1975; normalization in :mod:`cubebake.lobes`),
    k(theta) = (alpha_p + 1) / (2 pi) cos^alpha_p(theta), theta < pi / 2, integral 1. It is the
    lobe the bake filters with, so every ratio is 1 up to the discretization.

``blinn``: the seed's specular BRDF without Fresnel, the normalized Blinn-Phong distribution
    with implicit visibility, (alpha_p + 2) / (8 pi) (n.h)^alpha_p (Hoffman 2010, eq. 10 of the
    course notes, "Crafting Physically Motivated Shading Models for Game Development"), times n.l:

        k(theta) = (alpha_p + 2) / (8 pi) cos^alpha_p(theta / 2) cos(theta),   theta < pi / 2.

    Its integral over the sphere (u = cos(theta / 2), cos(theta) = 2 u^2 - 1,
    sin(theta) d(theta) = 4 u du):

        2 pi (a + 2) / (8 pi) int_{1/sqrt 2}^1 u^a (2 u^2 - 1) 4 u du
          = (a + 2) [2 (1 - 2^-(a+4)/2) / (a + 4) - (1 - 2^-(a+2)/2) / (a + 2)]
          ~ a / (a + 4)  (large a),

    0.341 at a = 1 (:func:`blinn_albedo`). The bake filters with the reflection lobe
    (e + 1) / (2 pi) cos^e(theta), e = alpha_p / 4, integral 1 (:mod:`cubebake.lobes`). For small
    theta, cos^a(theta / 2) cos(theta) ~ exp(-(a + 4) theta^2 / 8) and cos^(a/4)(theta) ~
    exp(-a theta^2 / 8), so the known differences are, to first order in 1 / a:

        peak   (a + 4) / (a + 2)  = 1 + 2 / a + ...   (exact: both peaks in closed form)
        energy 1 / albedo         = 1 + 4 / a + ...   (the bake's lobe integrates to 1)
        width  1 + 0.65 / a + ...                      (half-energy widths, by quadrature: the
               theta^4 terms of the logarithms, a theta^4 ~ 1 / a, cancel most of the 2 / a of
               the theta^2 terms)

    small at the sharp levels (1e-3 at a = 2048) and large at the widest (a = 1: 1.67, 2.93 and
    1.27, continuous). :data:`TOLERANCES` allows for them; a level filtered with e = alpha_p
    instead (no / 4) has a peak ratio of about 4 and a width ratio of 1 / 2 at every sharp level.

``ggx``: the split-sum highlight (Karis 2013, "Real Shading in Unreal Engine 4"). The
    prefiltered radiance of the split sum is the radiance weighted by the BRDF's distribution
    term times n.l, over the sum of those weights, with the viewer in the mirror direction
    (Karis's n = v = R); the Fresnel and visibility terms go into the second sum (the DFG table,
    :mod:`cubebake.envbrdf`). With the GGX / Trowbridge-Reitz distribution (Walter et al. 2007,
    eq. 33) D(c) = alpha^2 / (pi (c^2 (alpha^2 - 1) + 1)^2) at c = n.h = cos(theta / 2) and
    n.l = cos(theta):

        k(theta) = D(cos(theta / 2)) cos(theta) / Z(alpha),   theta < pi / 2,
        Z(alpha) = 2 pi int_0^{pi/2} D(cos(theta / 2)) cos(theta) sin(theta) d(theta)

    (by quadrature; in half-vector space, d(omega_l) = 4 (v.h) d(omega_h) and v.h = n.h, it is
    4 int D (n.h) (2 (n.h)^2 - 1) d(omega_h) over n.h > cos(pi / 4): 4 for a sharp lobe, 1 at
    alpha = 1, where k = cos(theta) / pi). This is the weight the GGX chain filters with
    (:func:`cubebake.lobes.ggx_weight`, there summed over the input's texels and divided by the
    sum of the weights), so, like phong, every ratio is 1 up to the discretization and the fit of
    the weight by cosine powers (2e-4). Level m has the perceptual roughness r of the bake's
    roughness map, r = m / (M - 1) ("gltf") or m / (M - 1) = r (2 - r) ("filament"), and alpha =
    r^2 (:func:`cubebake.lobes.ggx_roughness`, :func:`cubebake.lobes.ggx_alpha`); s = 1 - r in the
    report, as in the preview.

    Level 0 (r = 0) is the mirror: the input resampled to the level's N x N faces. It is checked as
    one, against the input's bright texels box-filtered into the level's texels: A(R_i) =
    sum_{j in i} L_j Omega_j / Omega_i, the input texels j whose centres fall in output texel i
    (the test inputs are power-of-two multiples of N, so each input texel lies in one output
    texel). A level 0 that were blurred, or moved, fails the peak and width ratios.

Integrals over the sphere of these kernels are 1-D: 2 pi int_0^{pi/2} k(theta) sin(theta)
d(theta), by composite Gauss-Legendre on panels that shrink towards theta = 0
(:func:`sphere_integral`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import math
import pathlib
import tempfile
import warnings
from dataclasses import dataclass

import numpy as np

from .errors import SettingsError
from .settings import LOBE_EXPONENT_SCALE, LOBES, BakeSettings

# -- the analytic highlights --------------------------------------------------------------------


def phong_highlight(theta, alpha_p: float) -> np.ndarray:
    """Normalized Phong lobe (alpha_p + 1) / (2 pi) cos^alpha_p(theta), 0 beyond pi / 2 (1/sr)."""
    c = np.maximum(np.cos(np.asarray(theta, dtype=np.float64)), 0.0)
    return (alpha_p + 1.0) / (2.0 * np.pi) * np.power(c, alpha_p)


def blinn_highlight(theta, alpha_p: float) -> np.ndarray:
    """(alpha_p + 2) / (8 pi) cos^alpha_p(theta / 2) cos(theta), 0 beyond pi / 2 (1/sr): the
    normalized Blinn-Phong BRDF (implicit visibility, no Fresnel) times n.l at n = v = R."""
    theta = np.asarray(theta, dtype=np.float64)
    c = np.maximum(np.cos(theta), 0.0)
    return (alpha_p + 2.0) / (8.0 * np.pi) * np.power(np.cos(0.5 * np.minimum(theta, np.pi)), alpha_p) * c


def ggx_distribution(c, alpha: float) -> np.ndarray:
    """GGX D(c) = alpha^2 / (pi (c^2 (alpha^2 - 1) + 1)^2), c = n.h (1/sr), alpha > 0."""
    c = np.asarray(c, dtype=np.float64)
    a2 = alpha * alpha
    return a2 / (np.pi * (c * c * (a2 - 1.0) + 1.0) ** 2)


def _ggx_unnormalized(theta, alpha: float) -> np.ndarray:
    theta = np.asarray(theta, dtype=np.float64)
    return ggx_distribution(np.cos(0.5 * np.minimum(theta, np.pi)), alpha) * np.maximum(np.cos(theta), 0.0)


def ggx_highlight(theta, alpha: float) -> np.ndarray:
    """The split-sum GGX highlight D(cos(theta / 2)) cos(theta), normalized to integral 1 (1/sr)."""
    z = sphere_integral(lambda t: _ggx_unnormalized(t, alpha), _ggx_width_hint(alpha))
    return _ggx_unnormalized(theta, alpha) / z


def _ggx_width_hint(alpha: float) -> float:
    return max(2.0 * alpha, 1e-4)  # D falls off over theta ~ 2 alpha (n.h = cos(theta/2))


HIGHLIGHTS = {"phong": phong_highlight, "blinn": blinn_highlight, "ggx": ggx_highlight}
"""The highlight kernel k(theta, p) of each lobe (module docstring); p is the level's parameter
(:func:`level_parameter`). Only the lobes in cubebake.settings.LOBES are validated."""


def level_parameter(lobe: str, level: int, mip_count: int, alpha_p: float, roughness_map: str = "gltf") -> float:
    """The parameter the lobe's highlight takes at ``level``: alpha_p for phong and blinn; for ggx
    the GGX alpha = r^2 of the level's perceptual roughness r under ``roughness_map``
    (:func:`cubebake.lobes.ggx_roughness`; 0 at level 0, the mirror)."""
    if lobe == "ggx":
        return float(ggx_alpha(level_roughness(level, mip_count, roughness_map)))
    return float(alpha_p)


def level_roughness(level: int, mip_count: int, roughness_map: str = "gltf") -> float:
    """The perceptual roughness r of level ``level`` of a GGX chain (:func:`cubebake.lobes.ggx_roughness`)."""
    from .lobes import ggx_roughness

    return float(ggx_roughness(mip_count, roughness_map)[int(level)])


def ggx_alpha(roughness) -> np.ndarray:
    """alpha = r^2, computed here rather than by cubebake.lobes.ggx_alpha, which the debug
    :func:`ggx_alpha_power` replaces during the bake: the analytic side stays right."""
    r = np.asarray(roughness, dtype=np.float64)
    return r * r


def sphere_integral(f, width: float, nodes: int = 24, upper: float = np.pi / 2) -> float:
    """2 pi int_0^upper f(theta) sin(theta) d(theta) for a kernel f concentrated within about
    ``width`` radians of theta = 0 (upper <= pi / 2, where the kernels end): composite
    Gauss-Legendre (``nodes`` per panel) on panels of width w / 4 up to 4 w, doubling beyond
    (exact to ~1e-12 for the kernels above)."""
    upper = min(float(upper), np.pi / 2)
    edges = [0.0]
    step = min(float(width), np.pi / 2) / 4.0
    while edges[-1] < upper:
        edges.append(min(edges[-1] + step, upper))
        if edges[-1] >= 4.0 * width:
            step *= 2.0
    x, w = _gauss_legendre(nodes)
    a, b = np.array(edges[:-1])[:, None], np.array(edges[1:])[:, None]
    t = 0.5 * (b - a) * x + 0.5 * (b + a)  # every panel's nodes, one call of f
    return 2.0 * np.pi * float(np.sum(0.5 * (b - a) * w * f(t) * np.sin(t)))


@functools.lru_cache(maxsize=4)
def _gauss_legendre(nodes: int) -> tuple[np.ndarray, np.ndarray]:
    return np.polynomial.legendre.leggauss(nodes)


def blinn_albedo(alpha_p: float) -> float:
    """Closed form of the blinn highlight's integral over the sphere (module docstring)."""
    a = float(alpha_p)
    return (a + 2.0) * (
        2.0 * (1.0 - 2.0 ** (-(a + 4.0) / 2.0)) / (a + 4.0) - (1.0 - 2.0 ** (-(a + 2.0) / 2.0)) / (a + 2.0)
    )


def half_energy_angle(f, width: float) -> float:
    """The angle within which half of the kernel f's integral over the sphere lies (radians)."""
    total = sphere_integral(f, width)
    lo, hi = 0.0, np.pi / 2
    for _ in range(42):  # to 2^-42 pi / 2 < 1e-12 rad
        mid = 0.5 * (lo + hi)
        inside = sphere_integral(f, width, upper=mid)
        lo, hi = (mid, hi) if inside < 0.5 * total else (lo, mid)
    return 0.5 * (lo + hi)


# -- tolerances -----------------------------------------------------------------------------------

TOLERANCES = {
    "phong": {"peak": (0.01, 0.0), "width": (0.01, 0.0), "energy": (0.01, 0.0)},
    "blinn": {"peak": (0.01, 2.5), "width": (0.01, 4.0), "energy": (0.01, 5.0)},
    "ggx": {"peak": (0.005, 0.0), "width": (0.005, 0.0), "energy": (0.005, 0.0)},
}
"""(t0, K) per lobe and figure: a level passes when |ratio - 1| <= t0 + K / p (p the level's
parameter; for ggx, where K is 0, t0 alone, the mirror level 0 included).

t0 = 1% is the discretization: the fast prefilter's largest error (0.75%, docs/prefilter.md) at
the one texel the peak is read at, the normalization by the summed discrete weights instead of
2 pi / (e + 1), and the half-energy width interpolated between the texel centres of coarse levels
(the 1 x 1 and 2 x 2 levels have 6 and 24 texels). On the phong lobe, whose analytic kernel is the
filter itself, the three differ from 1 by at most 0.05% at 16 to 256 faces, alpha_max 256 and
2048, both cases (docs/validate-preview.md).

K is the blinn reflection lobe's known difference from the true highlight, 2 / a in peak and
4 / a in energy to first order, 0.65 / a in the continuous half-energy width (module docstring),
plus what the texel grid adds: measured, (|ratio - 1| - t0) a is at most 2.0 (peak), 3.2 (width:
the half-energy widths of a 16- or 8-face level, estimated from their texel centres, differ by up
to 8% where the continuous ones differ by 1.5%) and 4.1 (energy) over the same bakes; K is that
with a 25% margin. It allows what the cos^(alpha_p / 4) approximation does at wide lobes (at
a = 1: peak 1.79, width 1.64, energy 3.0 times the true highlight's, as baked) and no more than
1.2 to 1.25% at a = 2048.

ggx: the filter is the analytic kernel (as phong), up to the fit of the weight by cosine powers
(2e-4 of w at every angle), the fast prefilter's error and the discretization; the mirror level 0
is the input's area resampling, exact to float32 rounding. Measured at the defaults, 64 and 256
faces, gltf and filament maps, both cases: every ratio within 0.05% of 1 (docs/validate-preview.md);
t0 = 0.5% is ten times that, and 1/20 of what filtering with alpha = r instead of r^2 gives at
the sharpest lobes.
"""


def tolerance(lobe: str, figure: str, parameter: float) -> float:
    """The allowed |ratio - 1| of ``figure`` ("peak", "width", "energy") at a level of the lobe."""
    t0, k = TOLERANCES[lobe][figure]
    if lobe == "ggx":
        return t0 + k * parameter
    return t0 + k / parameter


# -- the test environments -------------------------------------------------------------------------

SOURCE_TEXELS_PER_LOBE = 2.0
"""The input cube is fine enough that its texels (about (pi / 2) / N wide at a face's centre) are
at most half the sharpest lobe's width 1 / sqrt(e + 1) (phong and blinn): a coarser input cannot
hold the lobe (the discrete normalization over its texels is then off, by 4x for e = 2048 from a
16-face input; a 64-face input, one texel per lobe width, is already within 0.1%)."""

GGX_SOURCE_TEXELS_PER_LOBE = 1.0
"""The same for the GGX lobe (width ~ alpha, :func:`ggx_equivalent_exponent`): one texel per lobe
width is enough, its heavy tails spread the normalization over many texels (measured: every ratio
within 0.03% of 1 at 64 and 256 faces, filament map, as with two texels, whose 1024-face input
takes 7 times as long at 256 faces)."""

MAX_SOURCE_SIZE = 1024


def source_size(size: int, sharpest_exponent: float, texels_per_lobe: float = SOURCE_TEXELS_PER_LOBE) -> int:
    """Face size of the test input: a power of two >= the bake's size and >= SOURCE_TEXELS_PER_LOBE
    texels per lobe width (at most MAX_SOURCE_SIZE). The lobe width of a cosine power e is
    1 / sqrt(e + 1); pass the GGX lobe as :func:`ggx_equivalent_exponent`."""
    need = texels_per_lobe * (math.pi / 2.0) * math.sqrt(float(sharpest_exponent) + 1.0)
    n = 1 << max(int(math.ceil(math.log2(max(need, size, 16)))), 0)
    return min(n, MAX_SOURCE_SIZE)


def ggx_equivalent_exponent(alpha: float) -> float:
    """The cosine power whose lobe width 1 / sqrt(e + 1) is the GGX lobe's: near its peak the GGX
    weight is ~ 1 / (2 alpha^2 + theta^2 / 2)^2, half its peak at theta = 1.29 alpha, where a
    cosine power's is at 1.18 / sqrt(e + 1): width ~ alpha, e + 1 = 1 / alpha^2."""
    return 1.0 / (float(alpha) * float(alpha)) - 1.0


CASES = ("texel", "disc")
DISC_RADIUS_DEG = 2.0
"""Angular radius of the disc case (at least two input texels: it grows at small sizes)."""

SOURCE_FACE, SOURCE_S, SOURCE_T = 4, 0.23, -0.31
"""Where the bright texel sits: face +Z at face coordinates near (0.23, -0.31), away from the axes,
edges and corners, so that no level's texel grid is symmetric about it."""


@dataclass(frozen=True)
class Source:
    """A test environment: the input cube (6, n, n, 3) float32, its bright texels' directions
    (k, 3), solid angles (k,) and radiance (k,), and the centre direction of the highlight."""

    name: str
    cube: np.ndarray
    directions: np.ndarray
    solid_angles: np.ndarray
    radiance: np.ndarray
    centre: np.ndarray


def make_source(case: str, size: int) -> Source:
    """The input cube of ``case`` ("texel" or "disc") at face size ``size``, energy 1."""
    from .cubemap import face_coordinate_to_index, texel_centers, texel_directions, texel_solid_angles

    n = int(size)
    i = int(face_coordinate_to_index(SOURCE_S, n))
    j = int(face_coordinate_to_index(SOURCE_T, n))
    c = texel_centers(n)
    dirs = texel_directions(n)
    omega = np.broadcast_to(texel_solid_angles(n), (6, n, n))
    centre = dirs[SOURCE_FACE, j, i]
    if case == "texel":
        mask = np.zeros((6, n, n), dtype=bool)
        mask[SOURCE_FACE, j, i] = True
    elif case == "disc":
        radius = max(math.radians(DISC_RADIUS_DEG), 2.0 * (c[1] - c[0]) if n > 1 else 0.0)
        mask = (dirs * centre).sum(axis=-1) >= math.cos(radius)
    else:
        raise ValueError(f"unknown case {case!r}; use one of {CASES}")
    energy = float(omega[mask].sum())
    cube = np.zeros((6, n, n, 3), dtype=np.float32)
    cube[mask] = np.float32(1.0 / energy)
    radiance = cube[mask][:, 0].astype(np.float64)  # what the bake reads back (float32)
    return Source(case, cube, dirs[mask], np.asarray(omega[mask], dtype=np.float64), radiance, centre)


# -- the report -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class LevelCheck:
    """One level of one case: the three ratios, the widths (degrees), the tolerances and failures."""

    case: str
    level: int
    size: int
    s: float
    alpha_p: float
    parameter: float
    peak_ratio: float
    width_ratio: float
    energy_ratio: float
    baked_width_deg: float
    analytic_width_deg: float
    tolerances: dict
    failures: tuple
    roughness: float | None = None
    """ggx only: the level's perceptual roughness r (s = 1 - r; alpha_p is None, parameter alpha)."""

    @property
    def passed(self) -> bool:
        return not self.failures


@dataclass
class Profile:
    """A level's samples for the plots: angle from the highlight's centre (radians), baked and
    analytic values (1/sr) at the level's texels near the highlight, and the level's cumulative
    energy (sorted angles, fraction of the level's energy within each)."""

    case: str
    level: int
    angles: np.ndarray
    baked: np.ndarray
    analytic: np.ndarray
    cumulative_angles: np.ndarray
    cumulative: np.ndarray


@dataclass
class ValidationReport:
    """What :func:`validate` found: the settings, one LevelCheck per case and level, the skipped
    levels (with why) and the profiles for :func:`write_plots`."""

    settings: BakeSettings
    lobe_scale: float
    checks: list
    skipped: list
    profiles: list
    powers: np.ndarray

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    def failures(self) -> list[str]:
        """One line per failed figure: case, level, the figure and its allowed range."""
        lines = []
        for c in self.checks:
            for figure in c.failures:
                ratio = getattr(c, f"{figure}_ratio")
                if c.roughness is None:
                    where = f"s = {c.s:.3f}, alpha_p = {c.alpha_p:.4g}"
                else:
                    where = f"r = {c.roughness:.3f}, alpha = {c.parameter:.4g}"
                lines.append(
                    f"level {c.level} ({c.case}, {c.size} faces, {where}): "
                    f"{figure} ratio {ratio:.4f}, allowed 1 +- {c.tolerances[figure]:.4f}"
                )
        return lines

    def to_dict(self) -> dict:
        return {
            "settings": self.settings.record(),
            "lobe": self.settings.lobe,
            "lobe_exponent_scale": self.lobe_scale,
            "passed": self.passed,
            "tolerances": {k: list(v) for k, v in TOLERANCES[self.settings.lobe].items()},
            "levels": [dataclasses.asdict(c) | {"passed": c.passed} for c in self.checks],
            "skipped": self.skipped,
        }

    def to_json(self) -> str:
        return json.dumps(_plain(self.to_dict()), indent=2, sort_keys=True) + "\n"

    def format_table(self) -> str:
        ggx = self.settings.lobe == "ggx"
        if ggx:
            title = f"validate: ggx lobe ({self.settings.roughness_map} roughness map)"
            wrong = "" if self.lobe_scale == 1.0 else f" (alpha = r^{GGX_ALPHA_POWER * self.lobe_scale:g})"
            columns = "  case   level  size      r      alpha     peak    width   energy   width (deg) baked / analytic"
        else:
            title = f"validate: {self.settings.lobe} lobe"
            same = self.lobe_scale == LOBE_EXPONENT_SCALE.get(self.settings.lobe)
            wrong = "" if same else f" (exponent scale {self.lobe_scale:g})"
            columns = "  case   level  size      s    alpha_p   peak   width  energy   width (deg) baked / analytic"
        lines = [f"{title}, {self.settings.size} faces, {self.settings.mip_count} levels{wrong}", columns]
        for c in self.checks:
            mark = "ok" if c.passed else "FAIL " + ", ".join(c.failures)
            if ggx:  # one more digit: the ratios are within 1e-3 of 1
                figures = f"{c.roughness:6.3f} {c.parameter:10.4g} {c.peak_ratio:8.4f} {c.width_ratio:8.4f} {c.energy_ratio:8.4f}"
            else:
                figures = f"{c.s:6.3f} {c.alpha_p:10.4g} {c.peak_ratio:6.3f} {c.width_ratio:7.3f} {c.energy_ratio:7.3f}"
            lines.append(
                f"  {c.case:6} {c.level:5d} {c.size:5d} {figures}   "
                f"{c.baked_width_deg:8.3f} / {c.analytic_width_deg:8.3f}  {mark}"
            )
        for row in self.skipped:
            lines.append(f"  level {row['level']} skipped: {row['reason']}")
        return "\n".join(lines)


def _plain(value):
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return value


# -- the bake and the comparison ---------------------------------------------------------------------


@contextlib.contextmanager
def exponent_scale(lobe: str, scale: float | None):
    """Debug only: filter ``lobe`` with e = scale x alpha_p for the duration of the block (the
    registry's LOBE_EXPONENT_SCALE entry is replaced and restored; not thread-safe). None: as is."""
    if scale is None:
        yield
        return
    previous = LOBE_EXPONENT_SCALE[lobe]
    LOBE_EXPONENT_SCALE[lobe] = float(scale)
    try:
        yield
    finally:
        LOBE_EXPONENT_SCALE[lobe] = previous


GGX_ALPHA_POWER = 2.0
"""alpha = r^GGX_ALPHA_POWER: the GGX chain's mapping (cubebake.lobes.ggx_alpha), which the debug
lobe scale multiplies (0.5: alpha = r, the deliberately wrong setting)."""


@contextlib.contextmanager
def ggx_alpha_power(scale: float | None):
    """Debug only: bake GGX chains with alpha = r^(GGX_ALPHA_POWER x scale) for the duration of the
    block (cubebake.lobes.ggx_alpha, which the pipeline's level table and the fits call, is
    replaced and restored; not thread-safe). None or 1: as is."""
    from . import lobes

    if scale is None or scale == 1.0:
        yield
        return
    previous = lobes.ggx_alpha
    power = GGX_ALPHA_POWER * float(scale)

    def wrong_alpha(roughness):
        return np.power(np.asarray(roughness, dtype=np.float64), power)

    lobes.ggx_alpha = wrong_alpha
    try:
        yield
    finally:
        lobes.ggx_alpha = previous


def validation_settings(settings: BakeSettings) -> BakeSettings:
    """The user's settings with what does not change the chain's lobe set to the fastest."""
    return settings.replace(
        formats=("exr",),
        encoding="rgba16f",
        range=None,
        dds_legacy=False,
        emit_shader=(),
        preview=False,
        irradiance_size=0,
        rotate_y=0.0,
        mirror_x=False,
        layout=None,
        sh_window="auto",
        sh_window_param=0.0,
    )


def validate(
    settings: BakeSettings | None = None,
    *,
    cases=CASES,
    lobe_scale: float | None = None,
    notify=None,
    **overrides,
) -> ValidationReport:
    """Bake the test environments with ``settings`` (plus keyword overrides) and compare every level
    with the lobe's analytic highlight (module docstring).

    lobe_scale : debug only: filter with e = lobe_scale x alpha_p instead of the lobe's own scale
        (1.0 for blinn is the Blinn lobe without the / 4 conversion, which must fail); for ggx,
        with alpha = r^(2 lobe_scale) instead of r^2 (0.5: alpha = r, which must fail).
    notify : passed to :func:`cubebake.bake` (the first-compile line).
    """
    from .lobes import specular_powers
    from .pipeline import bake

    if settings is None:
        settings = BakeSettings(**overrides)
    elif overrides:
        settings = settings.replace(**overrides)
    if settings.lobe not in HIGHLIGHTS or settings.lobe not in LOBES:
        raise SettingsError(f"no analytic highlight for the {settings.lobe} lobe", fix=f"use one of {LOBES}")
    if lobe_scale is not None and not (math.isfinite(lobe_scale) and lobe_scale > 0):
        raise SettingsError(f"--debug-lobe-scale must be a positive number, got {lobe_scale!r}")
    baked_settings = validation_settings(settings)
    count = settings.mip_count
    powers = specular_powers(count, settings.mapping, settings.alpha_max, settings.gloss_scale, settings.gloss_bias)
    ggx = settings.lobe == "ggx"
    scale = (1.0 if ggx else LOBE_EXPONENT_SCALE[settings.lobe]) if lobe_scale is None else float(lobe_scale)
    if ggx:  # the sharpest lobe is level 1's (level 0 is the mirror): its correct alpha is the smaller
        alpha_1 = level_parameter("ggx", 1, count, 0.0, settings.roughness_map) if count > 1 else 1.0
        # and twice the bake's size, so that the mirror's texels each box-filter four input texels
        input_size = max(
            source_size(settings.size, ggx_equivalent_exponent(alpha_1), GGX_SOURCE_TEXELS_PER_LOBE),
            min(2 * settings.size, MAX_SOURCE_SIZE),
        )
        debug = functools.partial(ggx_alpha_power, lobe_scale)
    else:
        input_size = source_size(settings.size, scale * float(np.max(powers)))
        debug = functools.partial(exponent_scale, settings.lobe, lobe_scale)
    checks, skipped, profiles = [], [], []
    for case in cases:
        source = make_source(case, input_size)
        with tempfile.TemporaryDirectory(prefix="cubebake-validate-") as folder:
            from .io.exr import write_exr
            from .layouts import assemble

            path = pathlib.Path(folder) / f"{case}.exr"  # a float 6:1 strip, read back as the face table
            write_exr(path, assemble(source.cube, "hstrip"), half=False)
            with warnings.catch_warnings(), debug():
                warnings.simplefilter("ignore")  # e.g. SH ringing of a one-texel map: not this check's
                result = bake(path, pathlib.Path(folder) / "out", baked_settings, notify=notify)
        average = float(np.mean(result.average_rgb)) if settings.normalize else 1.0
        for m, level in enumerate(result.chain):
            p = level_parameter(settings.lobe, m, count, powers[m], settings.roughness_map)
            if settings.keep_base and m == 0 and not ggx:
                if case == cases[0]:
                    skipped.append({"level": 0, "reason": "--keep-base: level 0 is the unfiltered input, a mirror"})
                continue
            values = level[..., :3].astype(np.float64).mean(axis=-1) * average
            r = level_roughness(m, count, settings.roughness_map) if ggx else None
            check, profile = _compare(settings.lobe, case, m, count, float(powers[m]), p, values, source, r)
            checks.append(check)
            profiles.append(profile)
    return ValidationReport(settings, scale, checks, skipped, profiles, powers)


def _kernel(lobe: str, p: float):
    """HIGHLIGHTS[lobe], with the GGX normalization computed once for parameter p."""
    if lobe != "ggx":
        return HIGHLIGHTS[lobe]
    z = sphere_integral(lambda t: _ggx_unnormalized(t, p), _ggx_width_hint(p))

    def kernel(theta, alpha, z=z):
        return _ggx_unnormalized(theta, alpha) / z

    return kernel


def _mirror(source: Source, n: int, omega: np.ndarray) -> np.ndarray:
    """The mirror level of n x n faces: the source's bright texels box-filtered into its texels,
    sum_{j in i} L_j Omega_j / Omega_i (module docstring), (6 n^2,) float64 in 1/sr."""
    from .cubemap import direction_to_face_uv, face_coordinate_to_index

    face, u, v = direction_to_face_uv(source.directions)
    i = face_coordinate_to_index(u, n)
    j = face_coordinate_to_index(v, n)
    out = np.zeros(6 * n * n)
    np.add.at(out, (np.asarray(face) * n + j) * n + i, source.radiance * source.solid_angles)
    return out / omega


def _compare(lobe, case, m, count, alpha_p, p, values, source: Source, roughness=None):
    """The LevelCheck and Profile of one level: ``values`` (6, n, n) float64 in 1/sr; ``roughness``
    the GGX level's r (None for the other lobes); a GGX level of alpha 0 is checked as the mirror."""
    from .cubemap import texel_directions, texel_solid_angles
    from .lobes import roughness_of_level

    n = values.shape[1]
    dirs = texel_directions(n).reshape(-1, 3)
    omega = np.broadcast_to(texel_solid_angles(n), (6, n, n)).reshape(-1)
    angle = np.arccos(np.clip((dirs * source.centre).sum(axis=-1), -1.0, 1.0))
    if lobe == "ggx" and p == 0.0:
        analytic = _mirror(source, n, omega)
    else:
        kernel = _kernel(lobe, p)
        # the kernel is below KERNEL_CUT of its peak beyond ``cut``: texels farther from every source
        # texel than that get 0 (a relative error below KERNEL_CUT; the disc case 10x faster)
        grid = np.linspace(0.0, np.pi, 8193)
        values_on_grid = kernel(grid, p)
        above = np.flatnonzero(values_on_grid > KERNEL_CUT * values_on_grid.max())
        cut = grid[min(above[-1] + 1, grid.size - 1)]
        spread = float(np.max(np.arccos(np.clip((source.directions * source.centre).sum(axis=-1), -1.0, 1.0))))
        near = np.flatnonzero(angle <= spread + cut)
        analytic = np.zeros(dirs.shape[0])
        for d, w, radiance in zip(source.directions, source.solid_angles, source.radiance):
            theta = np.arccos(np.clip((dirs[near] * d).sum(axis=-1), -1.0, 1.0))
            analytic[near] += radiance * w * kernel(theta, p)
    baked = values.reshape(-1)
    peak = int(np.argmax(analytic))
    peak_ratio = baked[peak] / analytic[peak]
    order = np.argsort(angle, kind="stable")
    baked_width, cum_angles, cum = _half_energy(angle[order], (baked * omega)[order])
    analytic_width, _, _ = _half_energy(angle[order], (analytic * omega)[order])
    energy_ratio = float(np.sum(baked * omega) / np.sum(analytic * omega))
    width_ratio = baked_width / analytic_width if analytic_width > 0 else (1.0 if baked_width == 0 else math.inf)
    ratios = {"peak": float(peak_ratio), "width": width_ratio, "energy": energy_ratio}
    tolerances = {figure: tolerance(lobe, figure, p) for figure in ratios}
    failures = tuple(f for f, r in ratios.items() if not abs(r - 1.0) <= tolerances[f])
    check = LevelCheck(
        case=case,
        level=m,
        size=n,
        s=float(roughness_of_level(m, count)) if roughness is None else 1.0 - roughness,
        alpha_p=alpha_p if roughness is None else None,
        parameter=p,
        peak_ratio=ratios["peak"],
        width_ratio=ratios["width"],
        energy_ratio=ratios["energy"],
        baked_width_deg=math.degrees(baked_width),
        analytic_width_deg=math.degrees(analytic_width),
        tolerances=tolerances,
        failures=failures,
        roughness=roughness,
    )
    near = angle <= max(4.0 * analytic_width, 2.0 * angle[peak] + 1e-9)
    pick = np.flatnonzero(near)
    if pick.size > PLOT_SAMPLES:
        pick = pick[np.linspace(0, pick.size - 1, PLOT_SAMPLES).astype(np.int64)]
    profile = Profile(case, m, angle[pick], baked[pick], analytic[pick], cum_angles, cum)
    return check, profile


KERNEL_CUT = 1e-12
"""Where the analytic sum stops: texels where the kernel is below this fraction of its peak."""

PLOT_SAMPLES = 3000
"""Texels per level kept for the profile plots (evenly spaced among those near the highlight)."""


def _half_energy(angles: np.ndarray, energy: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Half-energy angle of texels sorted by angle, and the cumulative fraction (each texel
    counted as half inside at its own angle, so the curve is linear between texel centres)."""
    total = float(np.sum(energy))
    cum = (np.cumsum(energy) - 0.5 * energy) / total
    width = float(np.interp(0.5, cum, angles))
    return width, angles, cum


# -- the width across s (the "similarly blurry" check) -------------------------------------------------


def width_curves(report: ValidationReport, case: str = "texel", samples: int = 101) -> dict:
    """Half-energy widths (degrees) against s in [0, 1]: the analytic highlight's at the lobe
    parameter of s (the mapping evaluated at fractional levels), and the baked chain's as a
    shader reads it at level (1 - s)(M - 1), linear between the two levels around it (their
    cumulative energies mixed); plus the per-level points. For ggx, s = 1 - r: the analytic
    highlight at alpha = r^2, the chain read at the level of r under the bake's roughness map
    (:func:`cubebake.lobes.level_of_ggx_roughness`)."""
    from .lobes import level_of_ggx_roughness, level_of_roughness

    settings = report.settings
    count = settings.mip_count
    by_level = {p.level: p for p in report.profiles if p.case == case}
    s = np.linspace(0.0, 1.0, samples)
    analytic = np.full(samples, np.nan)
    baked = np.full(samples, np.nan)
    for k, sk in enumerate(s):
        if settings.lobe == "ggx":
            level = float(level_of_ggx_roughness(1.0 - sk, count, settings.roughness_map))
            p = float(ggx_alpha(1.0 - sk))
        else:
            level = float(level_of_roughness(sk, count))
            p = level_parameter(settings.lobe, level, count, _power_at(settings, sk))
        if p > 0:
            f = HIGHLIGHTS[settings.lobe]
            hint = _ggx_width_hint(p) if settings.lobe == "ggx" else 1.0 / math.sqrt(p + 1.0)
            analytic[k] = math.degrees(half_energy_angle(lambda t, f=f, p=p: f(t, p), hint))
        lo = int(math.floor(level))
        hi = min(lo + 1, count - 1)
        f = level - lo
        if lo in by_level and (hi in by_level or f == 0.0):
            a, b = by_level[lo], by_level.get(hi, by_level[lo])
            grid = np.union1d(a.cumulative_angles, b.cumulative_angles)
            cum = (1 - f) * np.interp(grid, a.cumulative_angles, a.cumulative) + f * np.interp(
                grid, b.cumulative_angles, b.cumulative
            )
            baked[k] = math.degrees(float(np.interp(0.5, cum, grid)))
    levels = [c for c in report.checks if c.case == case]
    return {
        "s": s,
        "analytic": analytic,
        "baked": baked,
        "level_s": np.array([c.s for c in levels]),
        "level_baked": np.array([c.baked_width_deg for c in levels]),
        "level_analytic": np.array([c.analytic_width_deg for c in levels]),
    }


def _power_at(settings: BakeSettings, s: float) -> float:
    """alpha_p of the mapping at a fractional s (lobes.specular_powers at the levels)."""
    if settings.mapping == "gloss":
        return 2.0 ** (settings.gloss_scale * s + settings.gloss_bias)
    return settings.alpha_max**s


# -- plots ------------------------------------------------------------------------------------------


def pyplot():
    """matplotlib.pyplot on the Agg backend, or SettingsError with the fix (``cubebake[plots]``)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise SettingsError(
            "--plots needs matplotlib, which is not installed", fix="pip install 'cubebake[plots]', or drop --plots"
        ) from None
    return plt


def write_plots(report: ValidationReport, folder) -> list[pathlib.Path]:
    """PNG plots into ``folder`` (created): ``profiles_<case>.png`` (baked texels and analytic
    curve of every level, against the angle from the highlight) and ``width_vs_s.png`` (the
    highlight's half-energy width against the map's blur across s). Needs matplotlib
    (``cubebake[plots]``): SettingsError with the fix when it is missing."""
    plt = pyplot()
    from .io.atomic import atomic_path, make_folder

    folder = pathlib.Path(folder)
    make_folder(folder)
    written = []
    cases = sorted({p.case for p in report.profiles}, key=CASES.index)
    for case in cases:
        profiles = [p for p in report.profiles if p.case == case]
        checks = {c.level: c for c in report.checks if c.case == case}
        columns = min(4, len(profiles))
        rows = -(-len(profiles) // columns)
        fig, axes = plt.subplots(rows, columns, figsize=(3.2 * columns, 2.4 * rows + 0.5), squeeze=False)
        for ax in axes.ravel()[len(profiles) :]:
            ax.axis("off")
        for ax, p in zip(axes.ravel(), profiles):
            c = checks[p.level]
            deg = np.degrees(p.angles)
            top = max(float(p.analytic.max()), float(p.baked.max()))
            if c.parameter > 0:  # no kernel curve for the mirror (ggx level 0)
                theta = np.linspace(0.0, float(p.angles.max()), 400)
                curve = _kernel(report.settings.lobe, c.parameter)(theta, c.parameter)
                top = max(top, float(curve.max()))
                ax.plot(np.degrees(theta), curve / top, "-", color="0.6", lw=0.8, label="kernel k")
            ax.plot(deg, p.analytic / top, "+", color="0.2", ms=3, label="analytic")
            ax.plot(deg, p.baked / top, ".", color="tab:orange" if c.passed else "tab:red", ms=2, label="baked")
            lobe = (
                f"r={c.roughness:.3f}  alpha={c.parameter:.3g}"
                if c.roughness is not None
                else f"s={c.s:.2f}  a={c.alpha_p:.3g}"
            )
            ax.set_title(
                f"level {p.level}  {lobe}\npeak {c.peak_ratio:.3f} width {c.width_ratio:.3f} "
                f"energy {c.energy_ratio:.3f}",
                fontsize=7,
            )
            ax.tick_params(labelsize=6)
        axes[0, 0].legend(fontsize=6)
        fig.supxlabel("angle from the highlight (degrees)", fontsize=8)
        fig.supylabel("value / peak", fontsize=8)
        fig.suptitle(f"{report.settings.lobe} lobe, {report.settings.size} faces, {case}", fontsize=9)
        fig.subplots_adjust(
            left=0.06, right=0.98, bottom=0.1, top=1 - 0.8 / (2.4 * rows + 0.5), hspace=0.7, wspace=0.25
        )
        written.append(_save(fig, folder / f"profiles_{case}.png", atomic_path, plt))
    curves = width_curves(report, cases[0]) if cases else None
    if curves is not None:
        fig, ax = plt.subplots(figsize=(5.0, 3.4))
        ax.semilogy(curves["s"], curves["analytic"], "-", color="0.2", lw=1.2, label="analytic highlight")
        ax.semilogy(curves["s"], curves["baked"], "--", color="tab:orange", lw=1.2, label="baked chain (trilinear)")
        ax.semilogy(curves["level_s"], curves["level_baked"], "o", color="tab:orange", ms=3, label="baked levels")
        ax.set_xlabel("s = 1 - r (1 = mirror)" if report.settings.lobe == "ggx" else "s (1 = mirror)")
        ax.set_ylabel("half-energy width (degrees)")
        ax.set_title(f"{report.settings.lobe} lobe, {report.settings.size} faces", fontsize=9)
        ax.legend(fontsize=7)
        fig.subplots_adjust(left=0.14, right=0.97, bottom=0.14, top=0.92)
        written.append(_save(fig, folder / "width_vs_s.png", atomic_path, plt))
    return written


def _save(fig, path: pathlib.Path, atomic_path, plt) -> pathlib.Path:
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=90, format="png", metadata={"Software": None})
    finally:
        plt.close(fig)
    return path


def write_report(report: ValidationReport, path) -> None:
    """The report as JSON (atomic)."""
    from .io.atomic import write_bytes_atomic

    write_bytes_atomic(path, report.to_json().encode())
