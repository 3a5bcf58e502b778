"""The order of the steps of a bake, from an input file to files on disk and a :class:`BakeResult`.

Data flows one way:

    file -> EnvMap -> the input's texels (directions, solid angles, radiance: cubebake.texels)
         -> one pass: moment blocks, SH (radiance of the unnormalized input), irradiance moments,
            average_rgb
         -> MIP chain (M levels, RGB) / average -> + MIP level in alpha (RGBA)
         -> irradiance cube (normalized like the chain)
         -> encoded levels -> EXR / DDS / KTX2 files -> JSON sidecar (written last)

No global state: everything a step needs comes from :class:`~cubebake.settings.BakeSettings` and
its inputs. Each file is written atomically; the sidecar is written after every output it lists.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import os
import pathlib
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import __version__
from .errors import CubebakeWarning, InputError, MemoryLimitError, SettingsError, raise_if_stopped, stop_deferred
from .io.atomic import make_folder, writing
from .io.publish import publish, sha256_of
from .settings import BakeSettings, level_sizes


@dataclass(frozen=True)
class BakeResult:
    """What a bake produced.

    sidecar : the sidecar dictionary (as written to ``sidecar_path``).
    sidecar_path : path of the JSON sidecar.
    outputs : every file written, sidecar last.
    chain : M arrays (6, n_m, n_m, 4) float32: normalized (if requested) linear RGB, alpha = m / (M - 1);
        with ``shape="octahedral"`` M arrays (S_m, S_m, 4), S_m = (2N) >> m: square octahedral maps
        with a 1-texel gutter (cubebake.octahedral).
    irradiance : (6, n, n, 3) float32 diffuse irradiance cube E(n) = integral L max(n.w, 0) dw by
        exact cosine convolution (a constant radiance c gives pi c), normalized like the chain;
        None when irradiance_size is 0.
    irradiance_sh : (6, n, n, 3) float32 the SH reconstruction of ``irradiance`` (same units), or None.
    sh_radiance : (n_coeffs, 3) float64 SH coefficients of the unnormalized input radiance.
    average_rgb : (3,) float64 solid-angle-weighted mean of the input (what normalization divides out).
    """

    sidecar: dict
    sidecar_path: pathlib.Path
    outputs: tuple[pathlib.Path, ...]
    chain: list
    irradiance: np.ndarray | None
    irradiance_sh: np.ndarray | None
    sh_radiance: np.ndarray
    average_rgb: np.ndarray


STAGES = (
    "read",
    "warmup",
    "bin",
    "prefilter",
    "irradiance",
    "irradiance_sh",
    "sh_sidecar",
    "sha256",
    "write_exr",
    "write_textures",
    "write_shaders",
    "sidecar",
    "preview",
    "publish",
)
"""Names of the stages that ``bake(..., timings=...)`` reports, in pipeline order."""


@contextlib.contextmanager
def _stage(timings: dict | None, name: str):
    """Add the wall time (seconds) of the block to ``timings[name]`` when timings is a dict. A
    stage neither starts nor ends once the process was asked to stop (errors.request_stop)."""
    raise_if_stopped()
    if timings is None:
        yield
        raise_if_stopped()
        return
    start = time.perf_counter()
    try:
        yield
    finally:
        timings[name] = timings.get(name, 0.0) + (time.perf_counter() - start)
    raise_if_stopped()


@contextlib.contextmanager
def _numba_threads(threads: int | None):
    """Limit numba's thread count for the duration of a bake (thread-local in numba), then restore."""
    if threads is None:
        yield
        return
    import numba

    previous = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        yield
    finally:
        numba.set_num_threads(previous)


def output_name(input_path: str | os.PathLike) -> str:
    """The stem of the outputs: the input's file name without extension and without ``{face}``."""
    name = pathlib.Path(os.fspath(input_path)).name
    stem = name.rsplit(".", 1)[0] if "." in name else name
    stem = stem.replace("{face}", "").strip("_-. ")
    return stem or "envmap"


def input_files(input_path: str) -> list[pathlib.Path]:
    """The files a bake reads: the input, or its six face files for a ``{face}`` pattern."""
    from .cubemap import FACE_NAMES

    if "{face}" in input_path:
        return [pathlib.Path(input_path.replace("{face}", f)) for f in FACE_NAMES]
    return [pathlib.Path(input_path)]


def input_digest(input_path: str | os.PathLike) -> str:
    """sha256 of the input file (of the six face files' digests, in face order, for a pattern)."""
    files = input_files(os.fspath(input_path))
    if len(files) == 1:
        return sha256_of(files[0])
    digest = hashlib.sha256()
    for f in files:
        digest.update(sha256_of(f).encode())
    return digest.hexdigest()


def normalization(average: np.ndarray, path: str, normalize: bool) -> np.ndarray:
    """What every level is divided by: the input's solid-angle-weighted mean RGB ``average``
    (3,) float64, or ones without normalization. An environment whose mean is zero in some
    channel cannot be normalized: InputError with the fix."""
    if not normalize:
        return np.ones(3)
    if np.any(average <= 0.0):
        channel = "RGB"[int(np.argmin(average))]
        raise InputError(
            f"the environment's mean is zero in channel {channel}, so it cannot be normalized by its average",
            path=path,
            fix="pass --no-normalize",
        )
    return average


def level_table(settings: BakeSettings) -> list[dict]:
    """Per-level facts of the chain: level, size, s, alpha_p, exponent, filtered; for lobe "ggx"
    level, size, lod (m / (M - 1)), roughness r, alpha (r^2), components and fit_error (of its
    sum of cosine powers, lobes.ggx_cosine_powers; null for the mirror), filtered."""
    from .lobes import lobe_exponent, roughness_of_level, specular_powers

    if settings.lobe == "ggx":
        return _ggx_level_table(settings)
    count = settings.mip_count
    sizes = level_sizes(settings.size, count)
    powers = specular_powers(count, settings.mapping, settings.alpha_max, settings.gloss_scale, settings.gloss_bias)
    exponents = lobe_exponent(powers, settings.lobe)
    rows = []
    for m in range(count):
        base_kept = settings.keep_base and m == 0
        rows.append(
            {
                "level": m,
                "size": sizes[m],
                "s": float(roughness_of_level(m, count)),
                "alpha_p": float(powers[m]),
                "exponent": None if base_kept else float(exponents[m]),
                "filtered": not base_kept,
            }
        )
    return rows


def _ggx_level_table(settings: BakeSettings) -> list[dict]:
    from .lobes import ggx_alpha, ggx_roughness, settings_ggx_levels

    count = settings.mip_count
    sizes = level_sizes(settings.size, count)
    roughness = ggx_roughness(count, settings.roughness_map)
    alphas = ggx_alpha(roughness)
    fits = [None, *settings_ggx_levels(settings)]
    rows = []
    for m in range(count):
        fit = fits[m]
        rows.append(
            {
                "level": m,
                "size": sizes[m],
                "lod": m / (count - 1) if count > 1 else 0.0,
                "roughness": float(roughness[m]),
                "alpha": float(alphas[m]),
                "components": None if fit is None else len(fit[0]),
                "fit_error": None if fit is None else float(fit[2]),
                "filtered": m > 0,
                "mixture": None if fit is None else (fit[0], fit[1]),
            }
        )
    return rows


def with_mip_alpha(levels: list[np.ndarray]) -> list[np.ndarray]:
    """Append alpha = m / (M - 1) (0 when M = 1) to each RGB level: M arrays (6, n, n, 4) float32
    (or (S, S, 4) for the octahedral chain's (S, S, 3) levels)."""
    count = len(levels)
    out = []
    for m, rgb in enumerate(levels):
        alpha = np.float32(m / (count - 1)) if count > 1 else np.float32(0.0)
        rgba = np.empty(rgb.shape[:-1] + (4,), dtype=np.float32)
        texels, source = rgba.reshape(-1, 4), rgb.reshape(-1, 3)
        for c in range(3):  # one channel at a time: 2.4x faster than rgba[..., :3] = rgb
            texels[:, c] = source[:, c]
        texels[:, 3] = alpha
        out.append(rgba)
    return out


def bake(
    input_path: str | os.PathLike,
    output_dir: str | os.PathLike,
    settings: BakeSettings | None = None,
    *,
    timings: dict | None = None,
    notify: Callable[[str], None] | None = None,
    **overrides,
) -> BakeResult:
    """Bake one environment map into ``output_dir``.

    input_path : an environment map in any supported layout (see ``cubebake.layouts``), or a
        ``{face}`` pattern of six face files.
    output_dir : existing or new folder; outputs are ``<name>.<ext>`` and ``<name>.json``.
    settings : a BakeSettings; keyword overrides replace its fields (``bake(p, o, size=128)``).
    timings : optional dict, filled with the wall time in seconds of each stage that ran (keys
        from :data:`STAGES`; a stage's first use in a process includes its imports and numba
        cache loads). Off (None) by default; it changes nothing else.
    notify : called with a one-line message when the bake compiles the kernels first (once per
        machine, see :mod:`cubebake.warmup`); default: printed on stderr.
    Raises CubebakeError subclasses for bad input or settings; never leaves partial files.
    """
    if settings is None:
        settings = BakeSettings(**overrides)
    elif overrides:
        settings = dataclasses.replace(settings, **overrides)
    input_path = os.fspath(input_path)
    out_dir = pathlib.Path(output_dir)
    existing = next((p for p in (out_dir, *out_dir.parents) if p.exists()), None)
    if existing is not None and not existing.is_dir():
        where = "exists and is not a folder" if existing == out_dir else f"is inside {existing}, which is a file"
        raise SettingsError(f"output path {where}", path=out_dir, fix="pass -o with a folder")

    if settings.encoding == "bc6h" and {"dds", "ktx2"} & set(settings.formats):
        from .bc6h import require_encoder

        require_encoder()  # the optional encoder is missing: say so before any pixel is read
    budget: dict = {}
    try:
        with _numba_threads(settings.threads):
            return _bake(input_path, out_dir, settings, timings, notify, budget)
    except MemoryError:
        # no partial output: the staging folder and temporary files were removed on the way out
        raise _out_of_memory(input_path, settings, budget) from None


def _out_of_memory(input_path: str, settings: BakeSettings, budget: dict) -> MemoryLimitError:
    """The one-line error of a MemoryError met while baking (``budget``: what the bake estimated)."""
    from .memory import format_bytes

    estimate = budget.get("estimate")
    known = "" if estimate is None else f" (cubebake's estimate: about {format_bytes(estimate.peak)})"
    return MemoryLimitError(
        f"ran out of memory while baking{known}; no output was written",
        path=input_path,
        fix=f"lower --size (now {settings.size}) or --irradiance-size, close other programs, "
        "or bake on a machine with more memory",
    )


def _check_memory(input_path: str, settings: BakeSettings, extent, budget: dict) -> None:
    """Estimate the bake's peak memory and refuse it when it does not fit (cubebake.memory)."""
    from .memory import check, estimate

    budget["estimate"] = estimate(extent, settings)
    check(budget["estimate"], settings, extent, input_path)


def _bake(
    input_path: str,
    out_dir: pathlib.Path,
    settings: BakeSettings,
    timings: dict | None,
    notify: Callable[[str], None] | None,
    budget: dict,
) -> BakeResult:
    from .io.sidecar import write_sidecar

    with _stage(timings, "read"):
        from .layouts import envmap_extent, input_extent, load_envmap

        extent = input_extent(input_path, settings.layout)  # from the headers: before any pixel is read
        if extent is not None:
            _check_memory(input_path, settings, extent, budget)
        env = load_envmap(input_path, settings.layout)
        if extent is None:  # headers that did not tell the size (e.g. a DX10 DDS cube): now it is known
            _check_memory(input_path, settings, envmap_extent(env), budget)
    levels = level_table(settings)
    filtered = [row for row in levels if row["filtered"]]
    with _stage(timings, "warmup"):  # the kernels compiled once per machine (cubebake.warmup), in parallel
        from .kernels._threads import thread_count
        from .warmup import ensure_warm

        ensure_warm(thread_count(), notify)
    with _stage(timings, "bin"):  # the one pass over the input's texels: blocks, SH, irradiance moments
        from .prefilter import plan_chain
        from .sh import FINE_SOURCE_SIZE, coefficients
        from .texels import bin_texels, input_texels

        texels = input_texels(env, rotate_y=settings.rotate_y, mirror_x=settings.mirror_x)
        if settings.lobe == "ggx":
            from .prefilter import plan_mixture_chain

            plan = plan_mixture_chain(
                texels, [row.pop("mixture") for row in filtered], [row["size"] for row in filtered], settings.exact
            )
            levels[0].pop("mixture")
        else:
            plan = plan_chain(
                texels, [row["exponent"] for row in filtered], [row["size"] for row in filtered], exact=settings.exact
            )
        sums = bin_texels(
            texels,
            plan.block_sets,
            irradiance_size=FINE_SOURCE_SIZE if settings.irradiance_size else 0,
            sh_order=settings.sh_order,
            bright=plan.bright,
        )
        average = sums.average
        divisor = normalization(average, input_path, settings.normalize)
        sh_radiance = coefficients(sums) if sums.sh_moments is not None else None

    with _stage(timings, "prefilter"):
        from .prefilter import filter_chain, octahedral_chain

        scale = (1.0 / divisor).astype(np.float32)
        if settings.shape == "octahedral":  # the lobe sums at the octahedral texels (docs/octahedral.md)
            from . import octahedral

            sides = octahedral.level_sides(settings.size, len(levels))
            kept = int(settings.keep_base)  # level 0 is then the kept base, inserted below
            chain_rgb = octahedral_chain(plan, sums, texels, sides[kept:])
        else:
            chain_rgb = filter_chain(plan, sums, texels)
        chain_rgb = [np.multiply(level, scale, out=level) for level in chain_rgb]
        if settings.keep_base or settings.lobe == "ggx":  # level 0: the input resampled to N (a mirror)
            from .resample import to_cube

            base = to_cube(env, settings.size, rotate_y=settings.rotate_y, mirror_x=settings.mirror_x)
            if settings.shape == "octahedral":  # the cube resampled area-correctly to the level's core
                from .resample import cube_to_octahedral

                base = octahedral.add_gutter(cube_to_octahedral(base, octahedral.core_size(sides[0])))
            chain_rgb.insert(0, np.multiply(base, scale, out=base))
        chain = with_mip_alpha(chain_rgb)
        del chain_rgb

    state = _Chain(input_path, env, texels, settings, levels, sums, sh_radiance, average, divisor, chain)
    name = output_name(input_path)
    created = make_folder(out_dir)  # the outermost folder this bake created, or None
    try:
        with _staging(out_dir, name) as stage:
            # the chain's EXR (zip compression on one core) is written while the rest is computed
            with _chain_exr_in_background(stage, name, chain, settings, timings) as chain_exr:
                diffuse = _diffuse(state, timings)
                sidecar = _sidecar(state, diffuse, timings)
            outputs = chain_exr + _write_outputs(stage, name, chain, diffuse, settings, timings)
            _warn_about_losses(out_dir, outputs, settings)
            if settings.emit_shader:
                with _stage(timings, "write_shaders"):
                    from .outputs import write_shaders

                    roughness_map = settings.roughness_map if settings.lobe == "ggx" else None
                    outputs += write_shaders(stage, name, settings.emit_shader, diffuse.coeffs, outputs, roughness_map)
            with _stage(timings, "sidecar"):
                outputs = [dataclasses.replace(o, sha256=sha256_of(o.path)) for o in outputs]
                sidecar["outputs"] = [o.entry() for o in outputs]
                write_sidecar(stage / f"{name}.json", sidecar)
            if settings.preview:  # rendered from the staged files and their sidecar, then listed in it
                with _stage(timings, "preview"):
                    from .outputs import write_preview_outputs

                    previews, _ = write_preview_outputs(stage, name, stage / f"{name}.json", outputs)
                    outputs += [dataclasses.replace(o, sha256=sha256_of(o.path)) for o in previews]
                    sidecar["outputs"] = [o.entry() for o in outputs]
                    write_sidecar(stage / f"{name}.json", sidecar)
            staged = [o.path for o in outputs] + [stage / f"{name}.json"]
            with _stage(timings, "publish"), stop_deferred():  # a signal waits until every rename is done
                written = tuple(publish(staged, out_dir, input_files(input_path), name))
    except BaseException:
        if created is not None:
            _remove_empty_folders(out_dir, created)
        raise
    sidecar_path = out_dir / f"{name}.json"
    return BakeResult(
        sidecar=sidecar,
        sidecar_path=sidecar_path,
        outputs=written,
        chain=chain,
        irradiance=diffuse.irradiance,
        irradiance_sh=diffuse.from_sh,
        sh_radiance=sh_radiance,
        average_rgb=average,
    )


@dataclass(frozen=True)
class _Chain:
    """A bake once its chain is filtered: what the diffuse terms, the sidecar and the files need."""

    input_path: str
    env: object  # layouts.EnvMap
    texels: object  # texels.InputTexels
    settings: BakeSettings
    levels: list  # level_table rows
    sums: object  # texels.TexelSums
    sh_radiance: np.ndarray  # L_lm of the unnormalized input
    average: np.ndarray
    divisor: np.ndarray
    chain: list


@dataclass(frozen=True)
class _Diffuse:
    """The diffuse terms of a bake: the windowed irradiance SH of the normalized input (E_lm, what
    the irradiance cube's SH reconstruction and the shader include use), the irradiance cubes
    (None without --irradiance-size) and the sidecar's ``sh`` object."""

    coeffs: np.ndarray
    irradiance: np.ndarray | None
    from_sh: np.ndarray | None
    sh_entry: dict


def _diffuse(state: _Chain, timings: dict | None) -> _Diffuse:
    """SH irradiance (the window resolved once, here), the exact irradiance cube and its SH
    reconstruction, and how far they differ."""
    settings = state.settings
    irradiance = from_sh = stats = None
    normalized = state.sh_radiance / state.divisor
    with _stage(timings, "irradiance_sh"):
        from .sh import irradiance_sh, resolve_window

        window, width = resolve_window(normalized, settings.sh_window, settings.sh_window_param)
        coeffs = irradiance_sh(normalized, window, width)
    if settings.irradiance_size:
        with _stage(timings, "irradiance"):
            from .sh import irradiance_from_sums

            irradiance = irradiance_from_sums(state.sums, settings.irradiance_size)
            irradiance /= state.divisor.astype(np.float32)
        with _stage(timings, "irradiance_sh"):
            from .sh import compare_irradiance, irradiance_cube_from_sh

            from_sh = irradiance_cube_from_sh(coeffs, settings.irradiance_size)
            stats = compare_irradiance(irradiance, from_sh)
    with _stage(timings, "sh_sidecar"):
        from .sh import sh_sidecar

        sh_entry = sh_sidecar(
            state.sh_radiance,
            state.average,
            settings.sh_order,
            window,
            width,
            irradiance_stats=stats,
            requested=(settings.sh_window, settings.sh_window_param),
        )
    return _Diffuse(coeffs, irradiance, from_sh, sh_entry)


def _sidecar(state: _Chain, diffuse: _Diffuse, timings: dict | None) -> dict:
    """The sidecar dictionary, without ``outputs`` (docs/sidecar.md)."""
    settings, env = state.settings, state.env
    with _stage(timings, "sha256"):
        digest = input_digest(state.input_path)
    return {
        "cubebake": __version__,
        "input": {
            "path": state.input_path,
            "sha256": digest,
            "layout": env.layout,
            "width": env.width,
            "height": env.height,
            "texels": int(len(state.texels.located[1])),
        },
        "face_size": settings.size,
        "mip_count": len(state.chain),
        "shape": _shape_entry(settings, len(state.chain)),
        "lobe": settings.lobe,
        **_lobe_entries(settings),
        "keep_base": settings.keep_base,
        "exact": settings.exact,
        "levels": state.levels,
        "normalized": settings.normalize,
        "average_rgb": [float(v) for v in state.average],
        "orientation": {"rotate_y": settings.rotate_y, "mirror_x": settings.mirror_x},
        "sh": diffuse.sh_entry,
        "irradiance_size": settings.irradiance_size,
        "settings": settings.record(),
    }


def _shape_entry(settings: BakeSettings, count: int) -> dict:
    """The sidecar's ``shape``: cube, or the octahedral chain's sides, gutter and mapping."""
    if settings.shape != "octahedral":
        return {"kind": "cube"}
    from .octahedral import GUTTER, level_sides

    return {
        "kind": "octahedral",
        "sides": level_sides(settings.size, count),
        "gutter": GUTTER,
        "mapping": "Godot oct_inc.glsl vec3_to_oct: centre +Z, u +X, v +Y (row 0 first), corners -Z",
        "uv": "(1 + (S - 2) (1 + oct) / 2) / S",
    }


def _lobe_entries(settings: BakeSettings) -> dict:
    """The sidecar's mapping keys: mapping, alpha_max, gloss (phong, blinn); for ggx those are
    null and roughness_map says which map gave the levels' roughness."""
    if settings.lobe == "ggx":
        return {"mapping": None, "alpha_max": None, "gloss": None, "roughness_map": settings.roughness_map}
    return {
        "mapping": settings.mapping,
        "alpha_max": settings.alpha_max,
        "gloss": (
            {"scale": settings.gloss_scale, "bias": settings.gloss_bias} if settings.mapping == "gloss" else None
        ),
    }


@contextlib.contextmanager
def _chain_exr_in_background(stage: pathlib.Path, name: str, chain: list, settings: BakeSettings, timings: dict | None):
    """Write the chain's EXR into ``stage`` on a second thread while the block runs (OpenImageIO
    releases the GIL while it compresses); yields the list that holds its (path, entry) once the
    block is left (empty when EXR is not among the formats). The writer is always waited for; its
    error is raised when the block itself succeeded. (``timings["write_exr"]`` counts the writer's
    own time, which overlaps the stages of the block.)"""
    if "exr" not in settings.formats:
        yield []
        return
    from concurrent.futures import ThreadPoolExecutor

    from .outputs import write_chain_exr

    files: list = []

    def write():
        # numba's thread limit is per thread: the writer keeps --threads too (a short chain is
        # completed by the cube overlap kernel, whose rows run on threads)
        with _numba_threads(settings.threads), _stage(timings, "write_exr"):
            files.append(write_chain_exr(stage, name, chain, settings.encoding))

    with ThreadPoolExecutor(1) as pool:
        future = pool.submit(write)
        try:
            yield files
        finally:
            error = future.exception()  # waits for the writer
        if error is not None:
            raise error


def _remove_empty_folders(folder: pathlib.Path, outermost: pathlib.Path) -> None:
    """Remove ``folder`` and its parents up to ``outermost``, as far as they are empty: the folders a
    failed bake created and filled with nothing."""
    while True:
        try:
            folder.rmdir()
        except OSError:
            return
        if folder == outermost or folder.parent == folder:
            return
        folder = folder.parent


@contextlib.contextmanager
def _staging(out_dir: pathlib.Path, name: str):
    """A hidden folder inside ``out_dir`` where a bake writes all its files before publishing them.

    A bake that fails or is interrupted leaves the user's previous outputs untouched: nothing
    reaches ``out_dir`` until every file (sidecar included) has been written. The folder is
    removed in every case; the folders of killed bakes are removed by the next bake into
    ``out_dir`` (:mod:`cubebake.io.staging`).
    """
    from .io.staging import StagingFolder

    stage = None
    try:  # the folder is removed whatever interrupts the block, even as soon as it exists
        with writing(out_dir):
            stage = StagingFolder.create(out_dir, name)
        yield stage.path
    finally:
        if stage is not None:
            stage.remove()


def _write_outputs(
    folder: pathlib.Path,
    name: str,
    chain: list[np.ndarray],
    diffuse: _Diffuse,
    settings: BakeSettings,
    timings: dict | None = None,
) -> list:
    """The irradiance EXR files and the DDS / KTX2 outputs (the chain's EXR is written beside the
    bake, :func:`_chain_exr_in_background`): their :class:`cubebake.outputs.Output` records in
    write order. EXR stores floats whatever the encoding (half, or float32 for ``rgba32f``); the
    SH reconstruction of the irradiance cube (for comparison) is written as EXR only."""
    from .outputs import write_irradiance_exr, write_texture_outputs

    outputs = []
    if "exr" in settings.formats and diffuse.irradiance is not None:
        with _stage(timings, "write_exr"):
            outputs += write_irradiance_exr(folder, name, diffuse.irradiance, diffuse.from_sh, settings.encoding)
    if any(c != "exr" for c in settings.formats):
        with _stage(timings, "write_textures"):
            outputs += write_texture_outputs(
                folder,
                name,
                chain,
                diffuse.irradiance,
                settings.encoding,
                settings.formats,
                range_=settings.range,
                legacy=settings.dds_legacy,
                bc6h_quality=settings.bc6h_quality,
            )
    return outputs


class EncodingLossWarning(CubebakeWarning):
    """A scaled encoding loses more than MEDIAN_ERROR_WARNING of some level (median decode error)."""


def _warn_about_losses(out_dir: pathlib.Path, outputs: list, settings: BakeSettings) -> None:
    """One warning per encoded cube (specular, irradiance) whose median decode error of some level
    is above encode.MEDIAN_ERROR_WARNING, naming its files, the worst level and what to do."""
    import warnings

    from .encode import MEDIAN_ERROR_WARNING

    for role in ("specular", "irradiance"):
        same = [o for o in outputs if o.role == role and o.decode_error]
        if not same:
            continue
        levels = same[0].decode_error
        over = [lv for lv in levels if lv["median"] > MEDIAN_ERROR_WARNING]
        if not over:
            continue
        worst = max(over, key=lambda lv: lv["median"])
        names = " and ".join(str(out_dir / o.path.name) for o in same)
        where = f"level {worst['level']}" if len(levels) > 1 else "its one level"
        more = f" ({len(over)} of {len(levels)} levels are over {MEDIAN_ERROR_WARNING:.0%})" if len(levels) > 1 else ""
        fix = "use --encoding rgb9e5 or rgba16f, which keep HDR precision"
        if settings.range is not None:
            fix += ", or --range auto"
        block = settings.encoding == "bc6h"  # no range; its loss shows as blocks
        warnings.warn(
            f"{names}: {settings.encoding}{'' if block else f' with range R = {same[0].range:g}'} loses "
            f"precision: decoded, {where} differs from the float chain by a median {worst['median']:.1%}{more}, "
            f"which shows as {'blocks' if block else 'banding'}; {fix}",
            EncodingLossWarning,
            stacklevel=2,
        )
