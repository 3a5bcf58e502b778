"""Settings and the registry of named choices, shared by the Python API and the CLI.

Everything here imports without numpy's heavy friends (numba, OpenImageIO), so that the CLI can
build its ``click.Choice`` lists and ``--help`` from it in well under a second.

:class:`BakeSettings` is frozen: the same object describes a bake in ``cubebake.bake()``, in the
CLI and (later) in build-system and cluster batches, and it can be hashed and compared.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from .errors import SettingsError

# -- The registry of named choices ---------------------------------------------------------------
# Implementations register under exactly these names (tests check that they agree).

LAYOUTS = ("latlong", "hcross", "vcross", "hstrip", "vstrip", "faces", "probe", "exrcube", "dds", "octahedral")
"""Input layouts (``--layout``); output layouts of ``convert`` are the same names but ``probe``
and ``dds``. ``octahedral`` (cubebake.octahedral) is never detected: a square image is a probe
unless ``--layout octahedral`` says otherwise."""

OUT_LAYOUTS = ("latlong", "hcross", "vcross", "hstrip", "vstrip", "faces", "exrcube", "octahedral")

SHAPES = ("cube", "octahedral")
"""What the chain's levels are (``--shape``): cube faces, or square octahedral maps with a 1-texel
gutter (cubebake.octahedral; level m is (2 N) >> m texels a side for the face size N)."""

LOBE_EXPONENT_SCALE = {"phong": 1.0, "blinn": 0.25}
"""The prefilter lobes (``--lobe``) and the exponent e = scale * alpha_p each filters with (the
derivation is in :mod:`cubebake.lobes`)."""

LOBES = (*LOBE_EXPONENT_SCALE, "ggx")
"""Prefilter lobes (``--lobe``): see :mod:`cubebake.lobes`. ``ggx`` (Trowbridge-Reitz / GGX, the
split-sum lobe of Karis 2013) has no exponent: its levels are set by ROUGHNESS_MAPS."""

ROUGHNESS_MAPS = ("gltf", "filament")
"""How a GGX chain's level m of M maps to perceptual roughness r (``--roughness-map``), lod = m / (M - 1):
gltf (Khronos glTF-IBL-Sampler, glTF Sample Viewer) r = lod; filament (cmgen) lod = r (2 - r).
alpha = r^2 either way (:func:`cubebake.lobes.ggx_roughness`)."""

MAPPINGS = ("hoffman", "gloss")
"""Roughness-to-power mappings: alpha_max ** s (Hoffman 2010) or 2 ** (scale g + bias) (CubeMapGen / cmft)."""

OUTPUT_SUFFIXES = {
    "specular": "",
    "miplevel": "_miplevel",
    "irradiance": "_irradiance",
    "irradiance-sh": "_irradiance_sh",
    "shader": "",
    "preview": "_preview",
    "preview-levels": "_preview_levels",
}
"""The roles of a bake's files and what follows the bake's name in each one's file name, before
the container's extension (cubebake.outputs)."""

ENCODINGS = ("rgba16f", "rgba32f", "rgb10a2", "rgba8", "rgba8-srgb", "rgb9e5", "r11g11b10f", "rgbm")
"""Texel encodings (``--encoding``): see :mod:`cubebake.encode`."""

BLOCK_ENCODINGS = ("bc6h",)
"""Block-compressed encodings (``--encoding``): 4 x 4 texel blocks, see :mod:`cubebake.bc6h`. Kept
apart from ENCODINGS, whose encodings store one texel at a time (encode.ENCODING_SPECS)."""

ENCODING_NAMES = ENCODINGS + BLOCK_ENCODINGS
"""Every name ``--encoding`` takes."""

BC6H_QUALITIES = ("veryfast", "fast", "basic", "slow", "veryslow")
"""The ISPC BC6H encoder's profiles (``--bc6h-quality``), fastest first; see :mod:`cubebake.bc6h`."""

SCALED_ENCODINGS = ("rgb10a2", "rgba8", "rgba8-srgb", "rgbm")
"""Encodings that store radiance / R and so take ``--range`` (encode.ENCODING_SPECS[...].scaled)."""

DDS_LEGACY_ENCODINGS = ("rgba8", "rgbm")
"""Encodings a pre-DX10 DDS header can describe (8-bit RGBA)."""

OUTPUT_LAYOUTS = ("flat", "per-input")
"""Where the outputs of several inputs go (``--layout-out``): flat, all in the output folder
(names must differ); per-input, each in ``<output>/<name>/`` (the default for several inputs; one
input bakes into the output folder itself)."""

CONTAINERS = ("exr", "dds", "ktx2")
"""Output containers (``--format``, repeatable)."""

SH_WINDOWS = ("auto", "none", "hann", "lanczos")
"""Deringing windows for SH irradiance (``--sh-window``): auto (the default) is none where the
irradiance stays non-negative without one, else the weakest hann that keeps it so
(:func:`cubebake.sh.resolve_window`)."""

ENVBRDF_VISIBILITIES = {
    "blinn": ("implicit", "ksk", "smith"),
    "ggx": ("smith-correlated", "smith-schlick"),
}
"""``cubebake envbrdf``: the specular models (``--model``) and the visibility terms each takes
(``--visibility``), the first the default (see :mod:`cubebake.envbrdf`)."""

ENVBRDF_MODELS = tuple(ENVBRDF_VISIBILITIES)

ENVBRDF_ENCODINGS = ("rgba16f", "rgba32f")
"""``cubebake envbrdf --encoding``: two half (RG16F) or float (RG32F) channels in every container."""

MAX_FACE_SIZE = 8192
"""Largest face size accepted. Not every machine can bake it: a full chain at 8192 faces needs about
20 GiB (24 GiB with DDS and KTX2 outputs), 4096 faces 5.4 to 7 GiB, by the estimate that
:mod:`cubebake.memory` checks against the available memory before any pixel is read."""

MAX_SH_ORDER = 4

MAX_INPUT_TEXELS = 16384 * 8192
"""Largest input image accepted, in texels (width x height, summed over the six files of a
``faces`` input): a 16384 x 8192 lat-long, 1.5 GiB as float32 RGB. Larger files are refused with
an InputError before their pixels are read."""


def _check_choice(name: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise SettingsError(f"unknown {name} {value!r}", fix=f"use one of: {', '.join(choices)}")


@dataclass(frozen=True)
class BakeSettings:
    """Everything that decides a bake's output bytes. Immutable; validated on construction.

    size : face size N of level 0 in texels (1 .. MAX_FACE_SIZE); the chain has levels of size
        max(N >> m, 1).
    mips : number of MIP levels M, or None for the full chain down to 1 x 1 (or to min_size; 2 x 2
        for the octahedral shape).
    lobe : one of LOBES: "phong", "blinn" (cosine powers of alpha_p), or "ggx" (GGX levels of
        perceptual roughness r = roughness_map(m / (M - 1)), alpha = r^2, level 0 the mirror;
        alpha_max, mapping and the gloss settings do not apply to it).
    alpha_max : specular power of the sharpest level (>= 1) for the "hoffman" mapping:
        alpha_p(m) = alpha_max ** s_m, s_m = 1 - m / (M - 1).
    mapping : "hoffman" or "gloss"; "gloss" uses alpha_p(m) = 2 ** (gloss_scale g + gloss_bias)
        with g = 1 - m / (M - 1) (CubeMapGen / cmft).
    keep_base : level 0 is the resampled source unfiltered (a mirror reflection).
    normalize : divide every level by the solid-angle-weighted mean RGB of the input.
    exact : filter every level from the full-resolution source with a 1e-7 lobe cutoff (slow).
    threads : numba thread count, or None for all cores.
    rotate_y : rotation of the environment about +Y in degrees, applied to input directions.
    mirror_x : mirror input directions in x (after the rotation).
    layout : force the input layout (one of LAYOUTS) or None to detect it.
    sh_order, sh_window, sh_window_param : spherical-harmonic projection settings.
    irradiance_size : face size of the diffuse irradiance cube (0 to skip it).
    encoding, formats, range : output encoding, containers and range R (None = auto).
    dds_legacy : write the pre-DX10 DDS header (RGBA8 only).
    emit_shader : shader languages for the matching include ("hlsl", "glsl").
    bc6h_quality : the BC6H encoder's profile (one of BC6H_QUALITIES), for ``encoding="bc6h"``.
    roughness_map : for lobe "ggx", one of ROUGHNESS_MAPS: "gltf" r = m / (M - 1), "filament"
        m / (M - 1) = r (2 - r).
    min_size : stop the chain at the first level whose face is this size (or smaller): M is the
        number of levels of at least min_size texels (the last of them when none is), None = the
        full chain; not with mips.
    preview : also write <name>_preview.png (spheres lit by the bake, rendered from its encoded
        files: cubebake.preview) and <name>_preview_levels.png / .json (every level), published
        with the bake's other files and listed in its sidecar.
    max_memory : refuse the bake when its estimated peak memory is larger (bytes, or a size such
        as "4GB" or "512MiB", see :func:`parse_memory`; None: only the machine's available memory
        limits it). It changes no output byte. See :mod:`cubebake.memory`.
    shape : "cube" (the default) or "octahedral": the chain's levels as square octahedral maps
        with a 1-texel gutter (SHAPES, :mod:`cubebake.octahedral`).
    """

    size: int = 256
    mips: int | None = None
    lobe: str = "phong"
    alpha_max: float = 2048.0
    mapping: str = "hoffman"
    gloss_scale: float = 10.0
    gloss_bias: float = 1.0
    keep_base: bool = False
    normalize: bool = True
    exact: bool = False
    threads: int | None = None
    rotate_y: float = 0.0
    mirror_x: bool = False
    layout: str | None = None
    sh_order: int = 2
    sh_window: str = "auto"
    sh_window_param: float = 0.0
    irradiance_size: int = 32
    encoding: str = "rgba16f"
    formats: tuple[str, ...] = ("exr",)
    range: float | None = None
    dds_legacy: bool = False
    emit_shader: tuple[str, ...] = field(default=())
    bc6h_quality: str = "basic"
    max_memory: int | None = None
    preview: bool = False
    shape: str = "cube"
    roughness_map: str = "gltf"
    min_size: int | None = None

    def __post_init__(self) -> None:
        # Types first (one SettingsError per wrong value, never a TypeError from deeper down), each
        # value stored as the type the sidecar writes (an int 2048 and a float 2048.0 give the same
        # bytes), then ranges, then the exponents every level gets, then conflicting values.
        for name, kind in _FIELD_KINDS.items():
            object.__setattr__(self, name, _coerce(name, kind, getattr(self, name)))
        if self.size < 1:
            raise SettingsError(
                f"--size must be a positive whole number, got {self.size!r}", fix="pass --size N with N >= 1"
            )
        if self.size > MAX_FACE_SIZE:
            raise SettingsError(
                f"--size {self.size} is larger than the limit {MAX_FACE_SIZE}",
                fix=f"pass --size N with N <= {MAX_FACE_SIZE}",
            )
        chain = full_chain_length(self.size)
        if self.mips is not None and not 1 <= self.mips <= chain:
            raise SettingsError(
                f"--mips {self.mips} does not fit a {self.size}-texel face, whose full chain has {chain} levels",
                fix=f"pass --mips between 1 and {chain}",
            )
        if self.min_size is not None:
            if not 1 <= self.min_size <= self.size:
                raise SettingsError(
                    f"--min-size must be 1 .. --size ({self.size}), got {self.min_size!r}",
                    fix="pass e.g. --min-size 16 (Filament's smallest face), or drop it for the full chain",
                )
            if self.mips is not None:
                raise SettingsError(
                    "--min-size and --mips both set the chain's length",
                    fix="pass one of them: --mips M, or --min-size N (M follows from it)",
                )
        _check_choice("shape", self.shape, SHAPES)
        if self.shape == "octahedral" and self.size & (self.size - 1):
            raise SettingsError(
                f"--shape octahedral needs a power-of-two --size (every level's map an even number of "
                f"texels a side), got {self.size}",
                fix=f"pass --size {1 << (self.size.bit_length() - 1)} or {1 << self.size.bit_length()}",
            )
        if self.shape == "octahedral" and (self.size < 2 or (self.mips is not None and self.mips >= chain)):
            raise SettingsError(
                f"--shape octahedral needs every level at least 2 faces wide (4 x 4 octahedral texels: a 2 x 2 "
                f"map and its gutter), and --size {self.size}"
                + ("" if self.mips is None else f" --mips {self.mips}")
                + " goes below",
                fix=f"pass --size 2 or more and --mips up to {max(chain - 1, 1)}, or drop --mips",
            )
        if self.shape == "octahedral" and self.emit_shader:
            raise SettingsError(
                "--emit-shader writes cube lookups, and --shape octahedral bakes octahedral maps",
                fix="drop --emit-shader (docs/octahedral.md has the lookup) or bake --shape cube",
            )
        if self.shape == "octahedral" and self.encoding in BLOCK_ENCODINGS:
            raise SettingsError(
                f"--encoding {self.encoding} is written for cube chains only, and --shape octahedral bakes "
                "square 2-D maps",
                fix="use --encoding rgb9e5, r11g11b10f or rgba16f with --shape octahedral, or bake --shape cube",
            )
        if self.shape == "octahedral" and self.preview:
            raise SettingsError(
                "--preview renders cube chains, and --shape octahedral bakes octahedral maps",
                fix="drop --preview, or bake --shape cube",
            )
        if self.shape == "octahedral" and self.lobe == "ggx":
            raise SettingsError(
                "--lobe ggx is filtered for cube chains only so far, and --shape octahedral bakes octahedral maps",
                fix="bake --shape cube with --lobe ggx, or --shape octahedral with --lobe phong or blinn",
            )
        _check_choice("lobe", self.lobe, LOBES)
        _check_choice("mapping", self.mapping, MAPPINGS)
        _check_choice("roughness map", self.roughness_map, ROUGHNESS_MAPS)
        if not (math.isfinite(self.alpha_max) and self.alpha_max >= 1.0):
            raise SettingsError(
                f"--alpha-max must be a finite number >= 1, got {self.alpha_max!r}", fix="pass e.g. --alpha-max 2048"
            )
        for name in ("gloss_scale", "gloss_bias", "rotate_y", "sh_window_param"):
            if not math.isfinite(getattr(self, name)):
                flag = flag_name(name)
                raise SettingsError(
                    f"{flag} must be a finite number, got {getattr(self, name)!r}",
                    fix=f"pass a number to {flag}, or drop it for the default",
                )
        if self.threads is not None and self.threads < 1:
            raise SettingsError(
                f"--threads must be a positive whole number, got {self.threads!r}",
                fix="pass --threads 1 or more, or drop it to use every core",
            )
        if self.layout is not None:
            _check_choice("layout", self.layout, LAYOUTS)
        if not 0 <= self.sh_order <= MAX_SH_ORDER:
            raise SettingsError(
                f"--sh-order must be 0 .. {MAX_SH_ORDER}, got {self.sh_order!r}",
                fix=f"pass --sh-order 2 (9 coefficients) or another order up to {MAX_SH_ORDER}",
            )
        _check_choice("SH window", self.sh_window, SH_WINDOWS)
        if self.sh_window_param < 0:
            raise SettingsError(
                f"--sh-window-param must be >= 0, got {self.sh_window_param!r}",
                fix="pass 0 for the automatic width or a width W > 0 in bands",
            )
        if not 0 <= self.irradiance_size <= MAX_FACE_SIZE:
            raise SettingsError(
                f"--irradiance-size must be 0 .. {MAX_FACE_SIZE}, got {self.irradiance_size!r}",
                fix="pass e.g. --irradiance-size 32, or 0 to skip the irradiance cube",
            )
        _check_choice("encoding", self.encoding, ENCODING_NAMES)
        _check_choice("BC6H quality", self.bc6h_quality, BC6H_QUALITIES)
        if not self.formats:
            raise SettingsError("no output format given", fix=f"pass --format with one of: {', '.join(CONTAINERS)}")
        for f in self.formats:
            _check_choice("format", f, CONTAINERS)
        if len(set(self.formats)) != len(self.formats):
            raise SettingsError(
                f"--format repeats a container: {', '.join(self.formats)}", fix="give each --format once"
            )
        if self.range is not None and not (math.isfinite(self.range) and self.range > 0):
            raise SettingsError(
                f"--range must be a positive number or 'auto', got {self.range!r}",
                fix="pass e.g. --range 4, or --range auto",
            )
        if self.dds_legacy and self.encoding not in DDS_LEGACY_ENCODINGS:
            raise SettingsError(
                f"--dds-legacy cannot describe the {self.encoding} encoding (legacy DDS headers hold 8-bit RGBA only)",
                fix="drop --dds-legacy or use --encoding rgba8 or rgbm",
            )
        if self.dds_legacy and "dds" not in self.formats:
            raise SettingsError("--dds-legacy needs --format dds", fix="add --format dds or drop --dds-legacy")
        for lang in self.emit_shader:
            _check_choice("shader language", lang, ("hlsl", "glsl"))
        _check_exponents(self)
        # from Python a value is "given" when it differs from the default (the CLI knows which
        # flags were typed and calls check_given itself)
        check_given(self, {f.name for f in dataclasses.fields(self) if getattr(self, f.name) != _default(f)})

    @property
    def mip_count(self) -> int:
        """M, the number of levels in the chain."""
        if self.mips is not None:
            return self.mips
        # an octahedral chain stops at 2-texel faces (a 4 x 4 level: 2 x 2 map and its gutter)
        full = full_chain_length(self.size) - (1 if self.shape == "octahedral" else 0)
        if self.min_size is not None:
            return max(1, min(full, sum(1 for n in level_sizes(self.size, full) if n >= self.min_size)))
        return full

    def record(self) -> dict:
        """The fields that decide the output bytes (all but ``threads`` and ``max_memory``) as JSON
        values (tuples as lists): the sidecar's ``settings``, which the up-to-date check compares.
        ``bc6h_quality`` is there for encoding "bc6h" only, ``roughness_map`` for lobe "ggx" only,
        ``shape`` when it is not "cube", ``min_size`` when it is set and ``preview`` when true (they came later: the
        records of the bakes before them, and their bytes, stay as they were)."""
        return {
            f.name: list(v) if isinstance(v := getattr(self, f.name), tuple) else v
            for f in dataclasses.fields(self)
            if f.name not in RUN_ONLY_FIELDS
            and not (f.name == "bc6h_quality" and self.encoding != "bc6h")
            and not (f.name == "roughness_map" and self.lobe != "ggx")
            and not (f.name == "shape" and self.shape == "cube")
            and not (f.name == "min_size" and self.min_size is None)
            and not (f.name == "preview" and not self.preview)
        }

    def replace(self, **changes) -> BakeSettings:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


RUN_ONLY_FIELDS = ("threads", "max_memory")
"""BakeSettings fields that change how a bake runs but not one byte it writes."""

MIN_EXPONENT = 2.0**-20
"""Smallest lobe exponent e of a level: below it max(R.L, 0) ** e is the hemisphere's step to
1e-5 (x ** e = exp(e ln x) and e |ln x| < 1.4e-5 for x >= 1e-6), so a smaller e changes nothing
but risks 1 / e overflowing in the cutoff cosines (``--gloss-bias -2000`` gave e = 0)."""

MAX_EXPONENT = 2.0**23
"""Largest lobe exponent e: a lobe about 1 / sqrt(e) = 3.5e-4 rad wide, one texel of the largest
lat-long cubebake reads (16384 wide: 2 pi / 16384 = 3.8e-4 rad), so no input resolves a sharper
one (the level would be a point sample of the input, black between its texel centres); beyond it
the exponents of absurd gloss settings overflow (``--gloss-scale 2000``: 2 ** 2001)."""

_FIELD_KINDS = {
    "size": "int",
    "mips": "int?",
    "lobe": "str",
    "alpha_max": "float",
    "mapping": "str",
    "gloss_scale": "float",
    "gloss_bias": "float",
    "keep_base": "bool",
    "normalize": "bool",
    "exact": "bool",
    "threads": "int?",
    "rotate_y": "float",
    "mirror_x": "bool",
    "layout": "str?",
    "sh_order": "int",
    "sh_window": "str",
    "sh_window_param": "float",
    "irradiance_size": "int",
    "encoding": "str",
    "formats": "names",
    "range": "float?",
    "dds_legacy": "bool",
    "emit_shader": "names",
    "bc6h_quality": "str",
    "max_memory": "memory?",
    "preview": "bool",
    "shape": "str",
    "roughness_map": "str",
    "min_size": "int?",
}
"""How each BakeSettings field is checked and stored: int, float, bool, str (a registry name),
names (a tuple of them; one name is accepted for one), and ? for None allowed."""

_CHOICES = {
    "lobe": LOBES,
    "mapping": MAPPINGS,
    "roughness_map": ROUGHNESS_MAPS,
    "layout": LAYOUTS,
    "sh_window": SH_WINDOWS,
    "encoding": ENCODING_NAMES,
    "bc6h_quality": BC6H_QUALITIES,
    "formats": CONTAINERS,
    "emit_shader": ("hlsl", "glsl"),
    "shape": SHAPES,
}

_FLAGS = {"formats": "--format"}


def flag_name(name: str) -> str:
    """The CLI flag of a BakeSettings field (the name messages use, from the API too)."""
    return _FLAGS.get(name, "--" + name.replace("_", "-"))


def coerce_field(name: str, value):
    """``value`` checked and converted for the BakeSettings field ``name`` as the constructor does
    (SettingsError naming the flag): for config files and manifests, which check each value where
    it is written."""
    return _coerce(name, _FIELD_KINDS[name], value)


def _coerce(name: str, kind: str, value):
    """``value`` as the type of its field (int, float, bool, str or a tuple of str), or a
    SettingsError naming the flag. numpy scalars are accepted; bools are not numbers here and
    numbers are not bools; a float is not a whole number even when it is integral."""
    import numbers

    flag = flag_name(name)
    optional = kind.endswith("?")
    kind = kind.rstrip("?")
    if value is None and optional:
        return None
    # numpy.bool_ (named "bool" in numpy 2) without importing numpy here
    is_bool = isinstance(value, bool) or (
        type(value).__module__ == "numpy" and type(value).__name__ in ("bool", "bool_")
    )
    if kind == "int":
        if isinstance(value, numbers.Integral) and not is_bool:
            return int(value)
        raise SettingsError(
            f"{flag} must be a whole number{' or None' if optional else ''}, got {value!r}",
            fix=f"pass {name}=N with N a whole number (not a string, float or True / False)",
        )
    if kind == "float":
        if isinstance(value, numbers.Real) and not is_bool:
            return float(value)
        what = "a positive number or None (auto)" if name == "range" else "a number"
        raise SettingsError(
            f"{flag} must be {what}, got {value!r}",
            fix=f"pass {name}={'None for auto, or ' if name == 'range' else ''}a number such as "
            f"{_default_of(name) if name != 'range' else 4.0!r}, not a string or True / False",
        )
    if kind == "memory":
        if isinstance(value, str):
            return parse_memory(value)
        if isinstance(value, numbers.Integral) and not is_bool and value > 0:
            return int(value)
        raise SettingsError(
            f"{flag} must be a size such as 4GB or 512MiB (or bytes), got {value!r}",
            fix=f"pass {flag} 4GB, or drop it to let the available memory decide",
        )
    if kind == "bool":
        if is_bool:
            return bool(value)
        raise SettingsError(f"{flag} must be True or False, got {value!r}", fix=f"pass {name}=True or False")
    choices = _CHOICES[name]
    if kind == "str":
        if isinstance(value, str):
            return value
        raise SettingsError(
            f"{flag} must be one of {', '.join(choices)}{' or None' if optional else ''}, got {value!r}",
            fix=f"pass {name}={choices[0]!r}",
        )
    # names: one name, or an iterable of names
    if isinstance(value, str):
        return (value,)
    what = "a container name" if name == "formats" else "a shader language"
    try:
        names = tuple(value)
    except TypeError:
        names = None
    if names is None or not all(isinstance(v, str) for v in names):
        raise SettingsError(
            f"{flag} must be {what} or a list of them, got {value!r}",
            fix=f"pass {name}=({', '.join(repr(c) for c in choices[:2])}) or one name",
        )
    return names


_MEMORY_UNITS = {
    "": 1,
    "b": 1,
    "k": 1 << 10,
    "kib": 1 << 10,
    "kb": 10**3,
    "m": 1 << 20,
    "mib": 1 << 20,
    "mb": 10**6,
    "g": 1 << 30,
    "gib": 1 << 30,
    "gb": 10**9,
    "t": 1 << 40,
    "tib": 1 << 40,
    "tb": 10**12,
}


def parse_memory(text: str) -> int:
    """Bytes of a size such as "4GB", "4 GiB", "512M", "1.5g" or "1000000": KB, MB, GB, TB are
    powers of 1000, KiB, MiB, GiB, TiB and the bare K, M, G, T powers of 1024 (as ``ulimit`` and
    container runtimes read them). SettingsError for anything else, or a size that is not positive."""
    import re

    match = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][0-9]+)?)\s*([a-zA-Z]*)\s*", text)
    unit = match and _MEMORY_UNITS.get(match[2].lower())
    value = float(match[1]) * unit if unit else 0.0
    if not (match and unit and math.isfinite(value) and value >= 1):
        raise SettingsError(
            f"--max-memory must be a size such as 4GB or 512MiB, got {text!r}",
            fix="pass a number with KB, MB, GB (powers of 1000) or KiB, MiB, GiB, K, M, G (powers of 1024)",
        )
    return int(value)


def _default(f: dataclasses.Field):
    return f.default_factory() if f.default is dataclasses.MISSING else f.default


def _default_of(name: str):
    return _default(next(f for f in dataclasses.fields(BakeSettings) if f.name == name))


def _check_exponents(s: BakeSettings) -> None:
    """SettingsError unless every level's lobe exponent e lies in MIN_EXPONENT .. MAX_EXPONENT.

    Computed in log2 (e = k 2 ** x, k the lobe's scale), so that an absurd mapping cannot overflow
    before it is reported; the message names the level farthest outside and the flags that set it.
    """
    if s.lobe == "ggx":  # no exponents: alpha = r^2 in [0, 1] (lobes.ggx_cosine_powers)
        return
    count = s.mip_count
    k = math.log2(LOBE_EXPONENT_SCALE[s.lobe])
    lo, hi = math.log2(MIN_EXPONENT), math.log2(MAX_EXPONENT)
    log_e = []
    for m in range(count):
        g = 1.0 - m / (count - 1) if count > 1 else 1.0  # the level's s (lobes.roughness_of_level)
        x = s.gloss_scale * g + s.gloss_bias if s.mapping == "gloss" else g * math.log2(s.alpha_max)
        log_e.append(x + k)
    outside = [(max(lo - v, v - hi), m) for m, v in enumerate(log_e) if not lo <= v <= hi]
    if not outside:
        return
    _, m = max(outside)
    shown = f"2^{log_e[m]:.4g}"
    limits = f"outside 2^{lo:g} .. 2^{hi:g} ({MIN_EXPONENT:.3g} .. {MAX_EXPONENT:.3g})"
    blinn = " (a quarter of alpha_p for --lobe blinn)" if s.lobe == "blinn" else ""
    if s.mapping == "gloss":
        raise SettingsError(
            f"--gloss-scale {s.gloss_scale:g} with --gloss-bias {s.gloss_bias:g} gives level {m} the lobe "
            f"exponent {shown}{blinn}, {limits}",
            fix=f"keep --gloss-bias and --gloss-scale + --gloss-bias between {lo - k:g} and {hi - k:g} "
            "(alpha_p = 2 ** (scale g + bias), g from 0 to 1)",
        )
    raise SettingsError(
        f"--alpha-max {s.alpha_max:g} gives level 0 the lobe exponent {shown}{blinn}, {limits}",
        fix=f"pass --alpha-max {2.0 ** (hi - k):g} or less",
    )


_EXR_ENCODINGS = ("rgba16f", "rgba32f")
"""Encodings that decide something about the EXR files too (half, or float for rgba32f); the
others only apply to DDS and KTX2."""


def check_given(s: BakeSettings, given) -> None:
    """SettingsError when a setting that was given has no effect or contradicts another.

    given : the names of the BakeSettings fields that were set on purpose: the flags typed on
        the command line (the CLI asks click which ones), or, from Python, the fields whose
        value differs from the default (so defaults never conflict, only explicit values do).
    """
    given = set(given)
    if s.lobe == "ggx":
        for name in ("alpha_max", "mapping", "gloss_scale", "gloss_bias"):
            if name in given:
                raise SettingsError(
                    f"{flag_name(name)} sets the powers of the phong and blinn lobes and has no effect with "
                    "--lobe ggx, whose levels have roughness r = m / (M - 1) (alpha = r^2)",
                    fix=f"drop {flag_name(name)}, and pick the GGX levels with --roughness-map gltf or filament",
                )
    elif "roughness_map" in given:
        raise SettingsError(
            f"--roughness-map applies to --lobe ggx only, and the lobe is {s.lobe!r}",
            fix="pass --lobe ggx, or drop --roughness-map",
        )
    if "alpha_max" in given and s.mapping == "gloss":
        raise SettingsError(
            "--alpha-max has no effect with the gloss mapping (--gloss-scale / --gloss-bias), "
            "whose powers are 2 ** (scale g + bias)",
            fix="drop --alpha-max, or drop --gloss-scale and --gloss-bias to use alpha_max ** s",
        )
    for name in ("gloss_scale", "gloss_bias"):
        if name in given and s.mapping != "gloss":
            raise SettingsError(
                f"{flag_name(name)} applies to the gloss mapping only, and the mapping is {s.mapping!r} (alpha_max ** s)",
                fix=f"pass mapping='gloss' (what the CLI's {flag_name(name)} means), or drop {name}",
            )
    if "range" in given and s.encoding not in SCALED_ENCODINGS:
        raise SettingsError(
            f"--range applies to the scaled encodings ({', '.join(SCALED_ENCODINGS)}), "
            f"not to {s.encoding}, which stores radiance as it is",
            fix="drop --range or pick a scaled --encoding",
        )
    if "encoding" in given and s.encoding not in _EXR_ENCODINGS and not {"dds", "ktx2"} & set(s.formats):
        raise SettingsError(
            f"--encoding {s.encoding} applies to DDS and KTX2 outputs, and only EXR is written "
            "(EXR stores half floats, or floats for rgba32f)",
            fix="add --format dds or --format ktx2, or drop --encoding",
        )
    if "bc6h_quality" in given and s.encoding != "bc6h":
        raise SettingsError(
            f"--bc6h-quality applies to --encoding bc6h, and the encoding is {s.encoding}",
            fix="add --encoding bc6h, or drop --bc6h-quality",
        )
    if "sh_window_param" in given and s.sh_window in ("none", "auto"):
        raise SettingsError(
            f"--sh-window-param {s.sh_window_param:g} was given without a window",
            fix="pass --sh-window hann or lanczos, or drop --sh-window-param",
        )
    if "sh_window" in given and s.sh_order == 0 and s.sh_window not in ("none", "auto"):
        raise SettingsError(
            f"--sh-window {s.sh_window} has no effect at --sh-order 0 (one coefficient, the "
            "mean, which no window changes)",
            fix="drop --sh-window, or raise --sh-order",
        )


def full_chain_length(size: int) -> int:
    """Number of levels from an N-texel face down to 1 x 1 with level sizes max(N >> m, 1)."""
    return int(size).bit_length()


def level_sizes(size: int, count: int) -> list[int]:
    """Face sizes of levels 0 .. count-1: max(size >> m, 1)."""
    return [max(size >> m, 1) for m in range(count)]
