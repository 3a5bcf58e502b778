"""The pre-integrated split-sum tables of the environment BRDF (``cubebake envbrdf``).

The split sum
-------------
With image-based lighting the specular integral is split in two (Karis 2013, "Real Shading in
Unreal Engine 4", SIGGRAPH course; Lagarde and de Rousiers 2014, "Moving Frostbite to PBR",
section 4.9): the prefiltered radiance (the cube of ``cubebake bake``) times the directional
albedo of the specular BRDF f for the view direction v,

    E(v) = integral over the hemisphere n.l > 0 of f(l, v) (n.l) d(omega_l).

With Schlick's Fresnel F = F0 + (1 - F0) Fc, Fc = (1 - v.h)^5 (Schlick 1994), f = F f1 where f1
is f with F = 1, and E is linear in F0:

    E(v) = F0 A + B,   A = integral f1 (1 - Fc) (n.l) d(omega_l),   B = integral f1 Fc (n.l) d(omega_l).

A and B depend on n.v and the roughness only (isotropic BRDFs, the normal n as the pole); they are
what this module tabulates. Units: f1 is 1/sr, A and B are dimensionless in [0, ~1].

The BRDFs
---------
Both models are microfacet BRDFs (Walter et al. 2007, "Microfacet Models for Refraction through
Rough Surfaces", EGSR, eq. 20), with h = (l + v) / |l + v|:

    f1(l, v) = D(h) G(l, v) / (4 (n.l)(n.v)) = D(h) Vis(l, v),   Vis = G / (4 (n.l)(n.v)).

D is a normalized distribution of normals: integral D(h) (n.h) d(omega_h) = 1.

``blinn`` (issue 16; the seed's model, Hoffman 2010, "Crafting Physically Motivated Shading
Models for Game Development", SIGGRAPH course). The normalized Blinn-Phong distribution of
power alpha_p,

    D(h) = (alpha_p + 2) / (2 pi) (n.h)^alpha_p,

normalized because integral (n.h)^(alpha_p + 1) d(omega_h) = 2 pi integral_0^1 x^(alpha_p + 1) dx
= 2 pi / (alpha_p + 2). The power is alpha_p = alpha_max ** s (or 2 ** (scale s + bias), the
"gloss" mapping) with the gloss s in [0, 1], 1 the sharpest: the mapping of ``bake``
(:func:`cubebake.lobes.specular_powers` for a table's rows). Three visibility terms:

* ``implicit``: G = (n.l)(n.v), so Vis = 1/4 and f1 = (alpha_p + 2) / (8 pi) (n.h)^alpha_p, the
  seed's specular term (Hoffman 2010 writes the whole term (alpha_p + 2)/(8 pi) (n.h)^alpha_p F:
  D times 1/4 is (alpha_p + 2)/(2 pi) / 4 = (alpha_p + 2)/(8 pi), so the seed's term is exactly
  this D with the "implicit" geometry term, which cancels the 1/((n.l)(n.v)) of the microfacet
  form). It is not energy conserving: G = (n.l)(n.v) darkens grazing views (A + B ~ n.v for sharp
  lobes there) and can exceed Smith's shadowing elsewhere (docs/envbrdf.md has the figures).
* ``ksk``: Kelemen and Szirmay-Kalos 2001 ("A Microfacet Based Coupled Specular-Matte BRDF
  Model with Importance Sampling", Eurographics short papers): G / ((n.l)(n.v)) = 1 / (l.h)^2,
  so Vis = 1 / (4 (l.h)^2) (l.h = v.h).
* ``smith``: Smith's separable G = G1(l) G1(v) with Walter et al. 2007's rational approximation
  of Beckmann's G1 (their eq. 27), applied to Blinn-Phong through the Phong-Beckmann
  correspondence alpha_p = 2 / alpha_b^2 - 2 (their section 5.2):
  a = sqrt(0.5 alpha_p + 1) / tan(theta), theta the angle of l (or v) from n,
  G1 = (3.535 a + 2.181 a^2) / (1 + 2.276 a + 2.577 a^2) for a < 1.6, else 1.

``ggx`` (issue 17; Walter et al. 2007 eq. 33, Trowbridge and Reitz 1975), over the perceptual
roughness r in [0, 1] (0 the sharpest) with alpha = r^2 (Burley 2012, Karis 2013):

    D(h) = alpha^2 / (pi ((n.h)^2 (alpha^2 - 1) + 1)^2).

* ``smith-correlated``: the height-correlated Smith G2 = 1 / (1 + Lambda(l) + Lambda(v)) (Heitz
  2014, "Understanding the Masking-Shadowing Function in Microfacet-Based BRDFs", JCGT 3(2),
  eq. 99), which for GGX gives (Filament's "V_SmithGGXCorrelated", Guy and Agopian, Physically
  Based Rendering in Filament, section 4.4.2)
  Vis = 0.5 / ((n.l) sqrt((n.v)^2 (1 - alpha^2) + alpha^2) + (n.v) sqrt((n.l)^2 (1 - alpha^2) + alpha^2)).
* ``smith-schlick``: Schlick's separable approximation with Karis 2013's k = alpha / 2 (his choice
  for image-based lighting): G1(x) = (n.x) / ((n.x)(1 - k) + k), so
  Vis = 1 / (4 ((n.l)(1 - k) + k)((n.v)(1 - k) + k)).

Both conserve energy (A + B <= 1: single scattering only, the rest is lost, see multiscatter);
as alpha -> 0, D -> a delta at h = n, G -> 1, so A -> 1 - (1 - n.v)^5 and B -> (1 - n.v)^5: the
Fresnel of the mirror.

The integral in half-vector space
---------------------------------
With l the reflection of v about h, d(omega_l) = 4 (v.h) d(omega_h) (Walter et al. 2007 eq. 14),
so with the pdf p(h) = D(h) (n.h) of the normals (it integrates to 1):

    integral f1 (n.l) d(omega_l) = integral [4 Vis (n.l)(v.h) / (n.h)] p(h) d(omega_h)   (1)

over the h whose reflection l lies above the horizon. Write h in spherical coordinates about n
(theta from n, phi from the plane of n and v), v = (sin theta_v, 0, cos theta_v). Then
v.h = sin theta_v sin theta cos phi + cos theta_v cos theta and n.l = 2 (v.h)(n.h) - n.v, which
decreases with phi on [0, pi]; n.l > 0 exactly when

    cos phi > c0(theta) = -cot(theta_v) cot(2 theta),

so for theta <= theta_1 = (pi/2 - theta_v)/2 the whole ring of phi counts, for
theta_1 < theta < theta_2 = (pi/2 + theta_v)/2 the arc |phi| < phi_max = acos(c0), and beyond
theta_2 nothing (l below the horizon for every phi). The integrand of (1) vanishes at the
horizon (linearly in n.l for every visibility here), so each of the two pieces is a smooth
integral over a domain whose boundary is known in closed form:

    (1) = integral_0^theta_1 p(theta) <X>_ring(theta) d(theta)
          + integral_theta_1^theta_2 p(theta) (1/pi) integral_0^phi_max(theta) X d(phi) d(theta),

with p(theta) = 2 pi sin(theta) (n.h) D the marginal pdf of theta and X the bracket of (1)
(symmetric in phi). Both theta integrals are computed in zeta = log(tan theta), with
d(theta) = sin(theta) cos(theta) d(zeta), by Gauss-Legendre rules: the log spacing resolves a
sharp lobe at theta ~ sqrt(1 / alpha_p) or alpha as well as the features of a grazing view at
theta ~ theta_1 and pi/2 - theta_2 ~ n.v / 2, so one node count serves every texel. The ring
average uses the midpoint rule over [0, pi] (the integrand is even and periodic in phi: the rule
converges geometrically), the arc a Gauss-Legendre rule over [0, phi_max]. The lower end of zeta
is cut where the pdf's mass below it is 1e-8 (that mass is added with X at h = n), the upper end
of a Blinn-Phong lobe where the mass above it is 1e-12. Everything is deterministic and smooth in
n.v and the roughness (the nodes move smoothly with both); no random numbers. The loop over the
nodes is the numba kernel cubebake.kernels.envbrdf.split_sum_rows. The marginal pdfs:

    blinn: p(theta) d(theta) = (alpha_p + 2) cos^(alpha_p + 1) sin d(theta)
                             = (alpha_p + 2) cos^(alpha_p + 2) sin^2 d(zeta)
    ggx:   p(theta) d(theta) = 2 alpha^2 t^2 / (alpha^2 + t^2)^2 d(zeta),   t = tan(theta).

Multiscattering (``--multiscatter``, GGX only)
----------------------------------------------
Filament's energy compensation (Guy and Agopian, section 5.3.4.7, after Kulla and Conty 2017 and
Fdez-Aguera 2019) scales the single-scattering specular by 1 + F0 (1 / E_ss - 1), where
E_ss = A + B is the directional albedo with F = 1, and reads its table as dfg.x = B,
dfg.y = A + B, so that F0 A + B = mix(dfg.x, dfg.y, F0). With ``multiscatter`` the table stores
exactly that: R = B, G = A + B (the same two integrals, arranged as Filament's shaders read
them); without it R = A, G = B.

The table
---------
A W x H table (row j, column i) holds its two values at n.v = (i + 0.5) / W and, for ``blinn``,
the gloss s = (j + 0.5) / H (alpha_p = alpha_max ** s, row H - 1 the sharpest), for ``ggx`` the
perceptual roughness r = (j + 0.5) / H (alpha = r^2, row 0 the sharpest). A shader samples it
bilinearly at texture coordinates (n.v, s) or (n.v, r) with row 0 at coordinate 0 (the first row
in the file, as D3D, Vulkan and OpenGL upload it).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .errors import SettingsError
from .settings import ENVBRDF_ENCODINGS, ENVBRDF_MODELS, ENVBRDF_VISIBILITIES, MAPPINGS

MAX_TABLE_SIZE = 4096
"""Largest width or height of a table (a 4096 x 4096 table takes minutes; 32 to 256 is usual)."""

THETA_NODES = 48
"""Gauss-Legendre nodes in zeta = log(tan theta) for each of the two pieces of the integral."""

PHI_NODES = 32
"""Nodes in phi per ring (midpoint rule on [0, pi]) or arc (Gauss-Legendre on [0, phi_max])."""

LOW_MASS = 1e-8
"""Mass of the pdf of theta below the lower end of zeta: added with the integrand at h = n."""

HIGH_MASS = 1e-12
"""Mass of a Blinn-Phong pdf above the upper end of zeta: dropped (GGX's tail is kept to theta_2)."""


MIN_POWER, MAX_POWER = 2.0**-20, 2.0**23
"""The range of a Blinn-Phong row's power (the bounds of cubebake.settings on a bake's lobes)."""


def default_visibility(model: str) -> str:
    """The visibility term a model uses unless told: ``implicit`` (the seed's) for blinn,
    ``smith-correlated`` for ggx."""
    _check_model(model)
    return ENVBRDF_VISIBILITIES[model][0]


@dataclasses.dataclass(frozen=True)
class EnvBrdfSettings:
    """Everything that decides a table's bytes. Immutable; validated on construction.

    width, height : the table's size in texels (1 .. MAX_TABLE_SIZE); height None is width.
    model : one of settings.ENVBRDF_MODELS; visibility : one of ENVBRDF_VISIBILITIES[model], or
        None for the model's default.
    multiscatter : store Filament's (B, A + B) instead of (A, B) (ggx only).
    mapping, alpha_max, gloss_scale, gloss_bias : the gloss -> power mapping of the blinn rows,
        as :class:`cubebake.settings.BakeSettings` has them (ggx takes none of them).
    encoding : "rgba16f" (two half channels) or "rgba32f" (two floats).
    """

    width: int = 64
    height: int | None = None
    model: str = "blinn"
    visibility: str | None = None
    multiscatter: bool = False
    mapping: str = "hoffman"
    alpha_max: float = 2048.0
    gloss_scale: float = 10.0
    gloss_bias: float = 1.0
    encoding: str = "rgba16f"

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            value = getattr(self, name)
            if value is None and name == "height":
                object.__setattr__(self, "height", self.width)
                continue
            flag = "--size" if name == "width" else "--height"
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise SettingsError(f"{flag} must be a whole number, got {value!r}", fix=f"pass {flag} 64")
            if not 1 <= value <= MAX_TABLE_SIZE:
                raise SettingsError(
                    f"{flag} must be 1 .. {MAX_TABLE_SIZE}, got {value}",
                    fix=f"pass e.g. {flag} 64 (32 to 256 is usual)",
                )
            object.__setattr__(self, name, int(value))
        _check_model(self.model)
        if self.visibility is None:
            object.__setattr__(self, "visibility", default_visibility(self.model))
        if self.visibility not in ENVBRDF_VISIBILITIES[self.model]:
            other = (
                next(m for m, names in ENVBRDF_VISIBILITIES.items() if self.visibility in names)
                if any(self.visibility in names for names in ENVBRDF_VISIBILITIES.values())
                else None
            )
            hint = f" (it belongs to --model {other})" if other else ""
            raise SettingsError(
                f"--visibility {self.visibility} does not apply to --model {self.model}{hint}",
                fix=f"use one of: {', '.join(ENVBRDF_VISIBILITIES[self.model])}",
            )
        if not isinstance(self.multiscatter, (bool, np.bool_)):
            raise SettingsError(f"multiscatter must be True or False, got {self.multiscatter!r}")
        object.__setattr__(self, "multiscatter", bool(self.multiscatter))
        if self.multiscatter and self.model != "ggx":
            raise SettingsError(
                "--multiscatter is Filament's energy compensation for GGX with Smith visibility, and the "
                f"model is {self.model}",
                fix="pass --model ggx, or drop --multiscatter",
            )
        if self.mapping not in MAPPINGS:
            raise SettingsError(f"unknown mapping {self.mapping!r}", fix=f"use one of: {', '.join(MAPPINGS)}")
        for name in ("alpha_max", "gloss_scale", "gloss_bias"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise SettingsError(f"--{name.replace('_', '-')} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise SettingsError(f"--{name.replace('_', '-')} must be finite, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.alpha_max < 1.0:
            raise SettingsError(
                f"--alpha-max must be a number >= 1, got {self.alpha_max!r}", fix="pass e.g. --alpha-max 2048"
            )
        if self.model == "blinn" and self.mapping == "hoffman" and self.alpha_max > MAX_POWER:
            raise SettingsError(
                f"--alpha-max {self.alpha_max:g} is above the largest power {MAX_POWER:.0f} (2^23)",
                fix=f"pass --alpha-max {MAX_POWER:.0f} or less",
            )
        if self.model == "blinn" and self.mapping == "gloss":
            powers = row_powers(self)
            if not (np.all(np.isfinite(powers)) and powers.min() >= MIN_POWER and powers.max() <= MAX_POWER):
                raise SettingsError(
                    f"--gloss-scale {self.gloss_scale:g} with --gloss-bias {self.gloss_bias:g} gives powers "
                    f"outside 2^-20 .. 2^23",
                    fix="keep --gloss-bias and --gloss-scale + --gloss-bias between -20 and 23",
                )
        if self.encoding not in ENVBRDF_ENCODINGS:
            raise SettingsError(
                f"--encoding {self.encoding} is not a table encoding", fix=f"use one of: {', '.join(ENVBRDF_ENCODINGS)}"
            )

    def record(self) -> dict:
        """The settings as the sidecar writes them (JSON values)."""
        out = {
            "model": self.model,
            "visibility": self.visibility,
            "multiscatter": self.multiscatter,
            "width": self.width,
            "height": self.height,
            "encoding": self.encoding,
        }
        if self.model == "blinn":
            out["mapping"] = self.mapping
            if self.mapping == "hoffman":
                out["alpha_max"] = self.alpha_max
            else:
                out["gloss_scale"] = self.gloss_scale
                out["gloss_bias"] = self.gloss_bias
        return out


def check_given(settings: EnvBrdfSettings, given) -> None:
    """SettingsError when a flag that was given has no effect: the blinn mapping's flags with
    ggx, --alpha-max with the gloss mapping. ``given``: the names of the fields set on purpose."""
    given = set(given)
    if settings.model == "ggx":
        for name in ("alpha_max", "gloss_scale", "gloss_bias"):
            if name in given:
                flag = "--" + name.replace("_", "-")
                raise SettingsError(
                    f"{flag} applies to --model blinn (alpha_p = alpha_max ** s); ggx rows are the perceptual "
                    "roughness r, alpha = r^2",
                    fix=f"drop {flag}",
                )
    if "alpha_max" in given and settings.mapping == "gloss":
        raise SettingsError(
            "--alpha-max has no effect with the gloss mapping (--gloss-scale / --gloss-bias)",
            fix="drop --alpha-max, or drop --gloss-scale and --gloss-bias",
        )


def row_coordinates(height: int) -> np.ndarray:
    """The roughness coordinate of each row: (j + 0.5) / H, shape (H,), float64 (s for blinn,
    r for ggx)."""
    return (np.arange(int(height), dtype=np.float64) + 0.5) / int(height)


def column_coordinates(width: int) -> np.ndarray:
    """n.v of each column: (i + 0.5) / W, shape (W,), float64."""
    return (np.arange(int(width), dtype=np.float64) + 0.5) / int(width)


def row_powers(settings: EnvBrdfSettings) -> np.ndarray:
    """The distribution parameter of each row: alpha_p for blinn (the ``bake`` mapping of s),
    alpha = r^2 for ggx; shape (H,), float64."""
    x = row_coordinates(settings.height)
    if settings.model == "ggx":
        return x * x
    if settings.mapping == "hoffman":
        return np.power(settings.alpha_max, x)
    with np.errstate(over="ignore"):
        return np.exp2(settings.gloss_scale * x + settings.gloss_bias)


def split_sum(n_dot_v, parameter, model: str = "blinn", visibility: str | None = None, *, nodes=None):
    """The split-sum terms (A, B) at n.v and a distribution parameter (module docstring).

    n_dot_v : array-like in (0, 1]; parameter : alpha_p > 0 for blinn, alpha in (0, 1] for ggx
        (alpha = r^2); broadcast against each other.
    model, visibility : as :class:`EnvBrdfSettings`.
    nodes : (theta nodes, phi nodes), default (THETA_NODES, PHI_NODES).
    Returns (A, B): two float64 arrays of the broadcast shape.
    """
    _check_model(model)
    visibility = default_visibility(model) if visibility is None else visibility
    if visibility not in ENVBRDF_VISIBILITIES[model]:
        raise SettingsError(
            f"visibility {visibility!r} does not apply to model {model!r}",
            fix=f"use one of: {', '.join(ENVBRDF_VISIBILITIES[model])}",
        )
    mu, param = np.broadcast_arrays(np.asarray(n_dot_v, np.float64), np.asarray(parameter, np.float64))
    shape = mu.shape
    mu, param = mu.ravel(), param.ravel()
    if mu.size and not (np.all(mu > 0) and np.all(mu <= 1)):
        raise SettingsError("n.v must lie in (0, 1]", fix="pass cosines of view angles above the horizon")
    if mu.size and not (np.all(param > 0) and np.all(np.isfinite(param)) and (model == "blinn" or param.max() <= 1)):
        what = "alpha_p must be > 0" if model == "blinn" else "alpha must lie in (0, 1]"
        raise SettingsError(f"{what}", fix="pass the distribution parameter of each point")
    n_theta, n_phi = (THETA_NODES, PHI_NODES) if nodes is None else (int(nodes[0]), int(nodes[1]))
    a, b = _integrate(np.ascontiguousarray(mu), np.ascontiguousarray(param), model, visibility, _rules(n_theta, n_phi))
    return a.reshape(shape), b.reshape(shape)


def envbrdf_table(
    size: int = 64,
    height: int | None = None,
    model: str = "blinn",
    visibility: str | None = None,
    multiscatter: bool = False,
    settings: EnvBrdfSettings | None = None,
    **mapping,
) -> np.ndarray:
    """The W x H split-sum table: shape (H, W, 2) float64, [..., 0] = A and [..., 1] = B at
    n.v = (i + 0.5) / W and s (blinn) or r (ggx) = (j + 0.5) / H (module docstring); with
    ``multiscatter`` [..., 0] = B and [..., 1] = A + B (Filament's layout).

    size : W; height : H (default W); model, visibility, multiscatter : as EnvBrdfSettings;
    mapping : alpha_max=, mapping=, gloss_scale=, gloss_bias= for blinn. Or pass ``settings``.
    """
    if settings is None:
        settings = EnvBrdfSettings(
            width=size, height=height, model=model, visibility=visibility, multiscatter=multiscatter, **mapping
        )
    mu = column_coordinates(settings.width)[None, :]
    param = row_powers(settings)[:, None]
    a, b = split_sum(mu, param, settings.model, settings.visibility)
    if settings.multiscatter:
        return np.stack([b, a + b], axis=-1)
    return np.stack([a, b], axis=-1)


# -- Files ---------------------------------------------------------------------------------------

TABLE_CONTAINERS = {".exr": "exr", ".dds": "dds", ".ktx2": "ktx2"}
"""The table's container by its file's extension."""

_FORMATS = {
    ("exr", "rgba16f"): "R, G half",
    ("exr", "rgba32f"): "R, G float",
    ("dds", "rgba16f"): "DXGI_FORMAT_R16G16_FLOAT",
    ("dds", "rgba32f"): "DXGI_FORMAT_R32G32_FLOAT",
    ("ktx2", "rgba16f"): "VK_FORMAT_R16G16_SFLOAT",
    ("ktx2", "rgba32f"): "VK_FORMAT_R32G32_SFLOAT",
}


def layout(settings: EnvBrdfSettings) -> dict:
    """What the table's texels hold, as the sidecar (and the KTX2 ``cubebake`` key) state it."""
    w, h = settings.width, settings.height
    if settings.model == "blinn":
        if settings.mapping == "hoffman":
            power = f"alpha_p = {settings.alpha_max:g} ** s"
        else:
            power = f"alpha_p = 2 ** ({settings.gloss_scale:g} s + {settings.gloss_bias:g})"
        rows = f"gloss s = (j + 0.5) / {h}, {power}; row {h - 1} the sharpest"
    else:
        rows = f"perceptual roughness r = (j + 0.5) / {h}, alpha = r^2; row 0 the sharpest"
    r, g = ("B", "A + B") if settings.multiscatter else ("A", "B")
    return {
        "r": r,
        "g": g,
        "columns": f"n.v = (i + 0.5) / {w}",
        "rows": rows,
        "order": "texel (row j, column i); row 0 first in the file, at texture coordinate v = 0",
        "lookup": "F0 * A + B = mix(R, G, F0)" if settings.multiscatter else "F0 * A + B = F0 * R + G",
    }


def write_envbrdf(path, table: np.ndarray | None = None, settings: EnvBrdfSettings | None = None, **fields):
    """Write the table to ``path`` (.exr, .dds or .ktx2), any shader includes, and the sidecar
    ``<stem>.json`` last; all appear at once or not at all (staged, then published).

    table : (H, W, 2) from :func:`envbrdf_table` for these settings, or None to compute it.
    settings : an EnvBrdfSettings, or its fields as keywords; ``emit_shader=("hlsl", "glsl")``
        also writes ``<stem>.hlsl`` / ``<stem>.glsl`` (:func:`cubebake.shader.emit_envbrdf_shader`).
    Returns (the sidecar dict, the published paths).
    """
    import pathlib

    from . import __version__
    from .errors import stop_deferred
    from .io.atomic import make_folder, write_bytes_atomic, writing
    from .io.publish import publish, sha256_of
    from .io.sidecar import write_sidecar
    from .io.staging import StagingFolder

    languages = tuple(fields.pop("emit_shader", ()))
    for language in languages:
        if language not in ("hlsl", "glsl"):
            raise SettingsError(f"unknown shader language {language!r}", fix="use hlsl or glsl")
    if len(set(languages)) != len(languages):
        raise SettingsError("--emit-shader repeats a language", fix="give each language once")
    settings = EnvBrdfSettings(**fields) if settings is None else settings
    path = pathlib.Path(path)
    container = TABLE_CONTAINERS.get(path.suffix.lower())
    if container is None:
        raise SettingsError(
            f"cannot write a table as {path.suffix or 'a file without extension'}",
            path=path,
            fix="name the output .exr, .dds or .ktx2",
        )
    if table is None:
        table = envbrdf_table(settings=settings)
    table = np.asarray(table, dtype=np.float64)
    if table.shape != (settings.height, settings.width, 2) or not np.all(np.isfinite(table)):
        raise ValueError(
            f"the table must be finite with shape {(settings.height, settings.width, 2)}, got {table.shape}"
        )
    out_dir = path.parent if str(path.parent) else pathlib.Path(".")
    name = path.stem
    bits = 16 if settings.encoding == "rgba16f" else 32
    furnace = table[..., 1] if settings.multiscatter else table.sum(axis=-1)
    sidecar = {
        "cubebake": __version__,
        "kind": "envbrdf",
        **settings.record(),
        "layout": layout(settings),
        "max_a_plus_b": float(furnace.max()),
        "quadrature": {"theta_nodes": THETA_NODES, "phi_nodes": PHI_NODES},
    }
    _check_previous_sidecar(out_dir / f"{name}.json")
    created = make_folder(out_dir)  # the outermost folder made here (removed again on failure), or None
    stage = None
    try:
        with writing(out_dir):
            stage = StagingFolder.create(out_dir, name)
        staged = stage.path / path.name
        if container == "exr":
            from .io.exr import write_exr

            lay = sidecar["layout"]
            attributes = {"cubebake:envbrdf": f"R = {lay['r']}, G = {lay['g']}; {lay['columns']}; {lay['rows']}"}
            write_exr(staged, table.astype(np.float32), half=bits == 16, attributes=attributes)
        elif container == "dds":
            from .io.dds import write_dds_2d

            write_dds_2d(staged, table, bits)
        else:
            import json

            from .io.ktx2 import write_ktx2_2d

            key = json.dumps({"kind": "envbrdf", **settings.record()}, sort_keys=True, separators=(",", ":"))
            write_ktx2_2d(staged, table, bits, {"cubebake": key})
        files = [staged]
        outputs = [
            {
                "path": path.name,
                "container": container,
                "encoding": settings.encoding,
                "format": _FORMATS[container, settings.encoding],
                "range": 1.0,
                "levels": 1,
                "transfer": "linear",
                "sha256": sha256_of(staged),
            }
        ]
        if languages:
            from .shader import emit_envbrdf_shader

            for language in languages:
                shader_path = stage.path / f"{name}.{language}"
                text = emit_envbrdf_shader(language, settings, path.name)
                write_bytes_atomic(shader_path, text.encode("utf-8"))
                files.append(shader_path)
                outputs.append(
                    {
                        "path": shader_path.name,
                        "container": language,
                        "role": "shader",
                        "encoding": settings.encoding,
                        "sha256": sha256_of(shader_path),
                    }
                )
        sidecar["outputs"] = outputs
        write_sidecar(stage.path / f"{name}.json", sidecar)
        files.append(stage.path / f"{name}.json")
        with stop_deferred():  # every rename done, or none
            published = publish(files, out_dir, [], name)
    except BaseException:
        if stage is not None:
            stage.remove()
            stage = None
        folder = out_dir
        while created is not None and folder.is_dir() and not any(folder.iterdir()):
            folder.rmdir()
            if folder == created:
                break
            folder = folder.parent
        raise
    finally:
        if stage is not None:
            stage.remove()
    return sidecar, published


def _check_previous_sidecar(sidecar) -> None:
    """SettingsError when ``sidecar`` (the table's ``<stem>.json``) exists and is not an earlier
    table's: publishing would replace it, and a bake's sidecar would take the bake's files with it
    (cubebake.io.publish removes the files a replaced sidecar lists)."""
    from .errors import CubebakeError
    from .io.sidecar import read_sidecar

    if not sidecar.exists():
        return
    try:
        kind = read_sidecar(sidecar).get("kind")
    except CubebakeError:
        kind = None
    if kind != "envbrdf":
        what = "a bake's sidecar" if kind is None and _is_cubebake_json(sidecar) else "not a table's sidecar"
        raise SettingsError(
            f"{sidecar.name} beside it is {what}, which writing this table would replace",
            path=sidecar,
            fix="name the table differently (its stem names the sidecar), or move that file",
        )


def _is_cubebake_json(path) -> bool:
    import json

    try:
        return "cubebake" in json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, TypeError):
        return False


# -- The quadrature (module docstring, "The integral in half-vector space") ------------------------


def _rules(n_theta: int, n_phi: int):
    """Gauss-Legendre nodes and weights on [-1, 1] for zeta and for the arcs in phi."""
    if n_theta < 1 or n_phi < 1:
        raise SettingsError(f"quadrature nodes must be >= 1, got {(n_theta, n_phi)}")
    xt, wt = np.polynomial.legendre.leggauss(n_theta)
    xp, wp = np.polynomial.legendre.leggauss(n_phi)
    return xt, wt, xp, wp


def _integrate(mu, param, model, visibility, rules) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the 1-D arrays mu, param by the kernel (cubebake.kernels.envbrdf), on threads."""
    from .kernels import envbrdf as kernels
    from .kernels._threads import run_rows

    xt, wt, xp, wp = rules
    model_code = {"blinn": kernels.BLINN, "ggx": kernels.GGX}[model]
    visibility_code = {
        "implicit": kernels.IMPLICIT,
        "ksk": kernels.KSK,
        "smith": kernels.SMITH,
        "smith-correlated": kernels.SMITH_CORRELATED,
        "smith-schlick": kernels.SMITH_SCHLICK,
    }[visibility]
    out = np.empty((mu.size, 2))
    args = (mu, param, model_code, visibility_code, xt, wt, xp, wp, LOW_MASS, HIGH_MASS, out)
    run_rows(kernels.split_sum_rows, mu.size, *args, min_rows=16)
    return out[:, 0], out[:, 1]


def _check_model(model: str) -> None:
    if model not in ENVBRDF_MODELS:
        raise SettingsError(f"unknown model {model!r}", fix=f"use one of: {', '.join(ENVBRDF_MODELS)}")
