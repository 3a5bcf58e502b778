"""``cubebake preview``: a CPU rendering of a bake as an engine uses it, from its encoded files.

:func:`load_bake` reads the files a sidecar lists (the specular chain from KTX2, DDS or EXR, any
encoding, decoded by :mod:`cubebake.encode` with the sidecar's range; the MIP-level channel from
alpha or the ``_miplevel`` cube; each file's sha256 checked against the sidecar), so what the
encoding lost shows. :func:`render` draws two rows of spheres with s from 0 (left, the widest
lobe) to 1 (right, a mirror) over the environment (level 0) as background; :func:`contact_sheet`
shows every level in cross layout.

The shading (the seed's model, cubebake.shader's include)
---------------------------------------------------------
A pinhole camera at the origin looks along -Z (+Y up, +X right, focal length = image width, so
the view spans about 53 degrees across); sphere k sits at distance DISTANCE. At a sphere's pixel,
n the normal, v the direction to the eye, R = 2 (n.v) n - v:

    out = average_rgb x F(n.v) x spec(R, s)  +  albedo / pi x E(n)

* F(c) = F0 + (1 - F0)(1 - c)^5 (Schlick 1994), F0 = c_spec per channel;
* spec(R, s): the chain sampled at R (:mod:`cubebake.kernels.preview`: trilinear between levels,
  bilinear within a face, seamless across faces) at level max(L_s, L_hw), L_s =
  :func:`cubebake.lobes.level_of_roughness` (s) and L_hw the stored MIP level (alpha or the
  _miplevel cube, times M - 1) sampled at the level of detail the hardware would pick:
  log2(rho), rho = max(|dR/dx|, |dR/dy|) N / 2 texels per pixel (dR the change of R to the next
  pixel, N / 2 the texels per radian at a face's centre; finite differences within the sphere);
* the chain is normalized by average_rgb (the sidecar's): multiplied back here;
* E(n): the irradiance from the sidecar's SH coefficients E_lm (``sh.irradiance``: the clamped-
  cosine convolution of Ramamoorthi and Hanrahan 2001, windowed as the bake chose), evaluated by
  :func:`cubebake.sh.eval_sh`; E of a constant radiance L is pi L, so the diffuse term is albedo L;
* no (1 - F) on the diffuse term, no shadowing, no horizon: the prefiltered-cubemap model.

A constant environment of radiance L therefore renders every sphere pixel as
L (F0 + (1 - F0)(1 - n.v)^5) + albedo L.

A GGX bake (the sidecar's ``lobe`` "ggx") is rendered with the split sum of its model instead
(Karis 2013, "Real Shading in Unreal Engine 4"):

    out = average_rgb x spec(R, r) x (F0 A(n.v, r) + B(n.v, r))  +  albedo / pi x E(n)

* the sphere's perceptual roughness is r = 1 - s (s = 0 .. 1 left to right as above, so r = 1
  at the left, the mirror r = 0 at the right), alpha = r^2;
* spec(R, r): as above, at level max(L_r, L_hw) with L_r =
  :func:`cubebake.lobes.level_of_ggx_roughness` (r) under the sidecar's ``roughness_map`` (the
  inverse of the chain's mapping: r (M - 1) for "gltf", r (2 - r) (M - 1) for "filament");
* A, B: the GGX split-sum terms with height-correlated Smith visibility
  (:func:`cubebake.envbrdf.split_sum`, model "ggx", visibility "smith-correlated", the default of
  ``cubebake envbrdf --model ggx``), computed once per process on a small table, DFG_COLUMNS
  values of n.v = i / (DFG_COLUMNS - 1) from the silhouette to the spheres' centres (n.v = 0
  taken at DFG_GRAZING) at each sphere's own r, read linearly in n.v: :func:`dfg_rows`. r = 0
  takes alpha = DFG_MIRROR_ALPHA, the mirror's Fresnel to 1e-4 (tests/tolerances.py
  ENVBRDF_MIRROR).

So a constant environment L renders a GGX sphere pixel as L (F0 A + B) + albedo L.

Rows: top, gold (F0 = GOLD_F0, no diffuse); bottom, a dielectric (F0 = 0.04, albedo
DIELECTRIC_ALBEDO). The background is level 0 at the camera ray.

Tone mapping: exposure x = 2^ev x KEY / Y_median (Y_median the median Rec. 709 luminance of level
0's texels: ev = 0 puts a typical texel of the environment, not its sun, at KEY), then the ACES filmic fit of Narkowicz 2015,
f(x) = x (2.51 x + 0.03) / (x (2.43 x + 0.59) + 0.14) clamped to [0, 1], then the sRGB OETF
(IEC 61966-2-1), rounded to 8 bits, written as PNG by OpenImageIO.
"""

from __future__ import annotations

import functools
import json
import math
import pathlib
from dataclasses import dataclass

import numpy as np

from .errors import FormatError, InputError
from .settings import ROUGHNESS_MAPS

GOLD_F0 = (1.0, 0.782, 0.344)
"""F(0) of gold, linear RGB: Hoffman, "Physics and Math of Shading", SIGGRAPH 2013 course
(Physically Based Shading in Theory and Practice), table of F(0) values of metals."""

F0_TABLE = {
    "gold": GOLD_F0,
    "silver": (0.972, 0.960, 0.915),
    "copper": (0.955, 0.638, 0.538),
    "aluminium": (0.913, 0.922, 0.924),
}
"""F(0) of a few metals (linear RGB, the same table of Hoffman 2013)."""

DIELECTRIC_F0 = 0.04
DIELECTRIC_ALBEDO = (0.5, 0.08, 0.06)
"""The dielectric row: F0 = 0.04 (common plastics and paint, Hoffman 2013), a red albedo."""

SPHERES = 6
DISTANCE = 10.0
RADIUS = 0.42
"""Sphere radius as a fraction of a cell's width (cells: SPHERES across, two rows)."""
KEY = 0.18
WIDTH, HEIGHT = 512, 256


@dataclass(frozen=True)
class BakeView:
    """A bake read back from its files: ``levels`` M arrays (6, n, n, 3) float32 (normalized
    radiance as decoded), ``stored_level`` M arrays (6, n, n) float32 (m / (M - 1) as stored) or
    None, the sidecar's ``average_rgb``, ``irradiance_sh`` (E_lm, (K, 3)), the level table
    (``levels`` of the sidecar), and which file was read."""

    levels: list
    stored_level: list | None
    average_rgb: np.ndarray
    irradiance_sh: np.ndarray
    table: list
    source: pathlib.Path
    encoding: str
    container: str
    lobe: str | None = None
    roughness_map: str | None = None
    """The sidecar's ``lobe`` and, for "ggx", its ``roughness_map`` (module docstring)."""


PREFERENCE = ("ktx2", "dds", "exr")
"""Which specular file a preview reads when the bake wrote several: the encoded textures first."""


def load_bake(sidecar_path, container: str | None = None) -> BakeView:
    """Read the bake whose sidecar is ``sidecar_path``: its specular chain from ``container``
    (``ktx2``, ``dds``, ``exr``; default the first of PREFERENCE it wrote), decoded."""
    from .encode import decode_level
    from .io.exr import read_exr_cube
    from .io.publish import sha256_of
    from .io.sidecar import read_sidecar
    from .io.texture import read_texture

    sidecar_path = pathlib.Path(sidecar_path)
    side = read_sidecar(sidecar_path)
    folder = sidecar_path.parent
    specular = [e for e in side["outputs"] if e["role"] == "specular"]
    by_container = {e["container"]: e for e in specular}
    if container is None:
        container = next((c for c in PREFERENCE if c in by_container), None)
    entry = by_container.get(container)
    if entry is None:
        raise InputError(
            f"lists no specular {container or 'chain'} file (it has: {', '.join(by_container) or 'none'})",
            path=sidecar_path,
            fix="pass --from with one of those, or bake with that --format",
        )

    def checked(name: str) -> pathlib.Path:
        path = folder / name
        if not path.is_file():
            raise InputError(f"lists {name}, which is missing", path=sidecar_path, fix="bake again")
        listed = next((e.get("sha256") for e in side["outputs"] if e["path"] == name), None)
        if listed is not None and sha256_of(path) != listed:
            raise FormatError(
                f"{name} changed since the bake (its sha256 is not the sidecar's)", path=sidecar_path, fix="bake again"
            )
        return path

    path = checked(entry["path"])
    if side.get("lobe") == "ggx" and side.get("roughness_map") not in ROUGHNESS_MAPS:
        raise FormatError(
            f"is a GGX bake without a valid roughness_map ({side.get('roughness_map')!r})",
            path=sidecar_path,
            fix="bake again",
        )
    count = int(side["mip_count"])
    if container == "exr":
        rgba = read_exr_cube(path)
        encoding = "rgba32f" if entry["encoding"] == "rgba32f" else "rgba16f (half EXR)"
    else:
        tex = read_texture(path)
        rgba = [decode_level(level, entry["encoding"], entry["range"]) for level in tex.levels]
        encoding = entry["encoding"]
    if len(rgba) != count:
        raise FormatError(f"{path.name} has {len(rgba)} levels, the sidecar says {count}", path=sidecar_path)
    levels = [np.ascontiguousarray(level[..., :3], dtype=np.float32) for level in rgba]
    where = entry.get("mip_level_in")
    stored = None
    if where == "alpha":
        stored = [np.ascontiguousarray(level[..., 3], dtype=np.float32) for level in rgba]
    elif where:
        level_entry = next((e for e in side["outputs"] if e["path"] == where), None)
        tex = read_texture(checked(where))
        encoding_of = level_entry["encoding"] if level_entry else "r8"
        stored = [decode_level(level, encoding_of, None)[..., 0].astype(np.float32) for level in tex.levels]
    return BakeView(
        levels=levels,
        stored_level=stored,
        average_rgb=np.asarray(side["average_rgb"], dtype=np.float64),
        irradiance_sh=np.asarray(side["sh"]["irradiance"], dtype=np.float64),
        table=side["levels"],
        source=path,
        encoding=encoding,
        container=container,
        lobe=side.get("lobe"),
        roughness_map=side.get("roughness_map"),
    )


def _pack(levels) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Levels (6, n, n, C) -> (T, C) float32 rows, offsets (M,) int64, sizes (M,) int64."""
    rows = [np.asarray(level, dtype=np.float32).reshape(-1, level.shape[-1]) for level in levels]
    sizes = np.array([level.shape[1] for level in levels], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum([r.shape[0] for r in rows])[:-1]]).astype(np.int64)
    return np.ascontiguousarray(np.concatenate(rows, axis=0)), offsets, sizes


def sample_cube(view: BakeView, directions, wanted, hardware=None) -> tuple[np.ndarray, np.ndarray]:
    """The chain at ``directions`` (H, W, 3) and levels ``wanted`` (H, W), the blurrier of those and
    the stored level at the hardware's ``hardware`` (H, W) levels of detail (None: ``wanted``
    only): (H, W, 3) float64 normalized radiance and the (H, W) levels read."""
    from .kernels import preview as kernels
    from .kernels._threads import run_rows

    directions = np.ascontiguousarray(directions, dtype=np.float64)
    h, w = directions.shape[:2]
    wanted = np.ascontiguousarray(np.broadcast_to(wanted, (h, w)), dtype=np.float64)
    texels, offsets, sizes = _pack(view.levels)
    if view.stored_level is None or hardware is None:
        lod = np.zeros((0, 1), dtype=np.float32)
        hardware = np.zeros((h, w))
    else:
        lod, _, _ = _pack([level[..., None] for level in view.stored_level])
        hardware = np.ascontiguousarray(np.broadcast_to(hardware, (h, w)), dtype=np.float64)
    out = np.empty((h, w, 3))
    used = np.empty((h, w))
    run_rows(kernels.sample_rows, h, texels, lod, offsets, sizes, directions, wanted, hardware, out, used, min_rows=8)
    return out, used


@dataclass(frozen=True)
class Scene:
    """The picture's geometry per pixel: ``sphere`` (H, W) int (-1: background), ``normal``, ``view``
    (to the eye), ``ray`` (from the eye) (H, W, 3), and ``footprint`` (H, W): max |dR| to the next
    pixel in x and y (radians, about), 0 off the spheres."""

    sphere: np.ndarray
    normal: np.ndarray
    view: np.ndarray
    ray: np.ndarray
    reflect: np.ndarray
    footprint: np.ndarray
    roughness: np.ndarray
    row: np.ndarray


def scene(width: int = WIDTH, height: int = HEIGHT, spheres: int = SPHERES) -> Scene:
    """Two rows of ``spheres`` spheres with s = 0 .. 1 left to right (module docstring)."""
    f = float(width)
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float64)
    ray = np.stack([(xs + 0.5 - width / 2) / f, -(ys + 0.5 - height / 2) / f, -np.ones_like(xs)], axis=-1)
    ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
    cell_w, cell_h = width / spheres, height / 2
    radius = RADIUS * min(cell_w, cell_h) / f * DISTANCE
    sphere = np.full((height, width), -1, dtype=np.int64)
    normal = np.zeros((height, width, 3))
    best = np.full((height, width), np.inf)
    for row in range(2):
        for k in range(spheres):
            cx, cy = (k + 0.5) * cell_w, (row + 0.5) * cell_h
            centre = DISTANCE * np.array([(cx - width / 2) / f, -(cy - height / 2) / f, -1.0])
            b = (ray * centre).sum(axis=-1)  # elementwise, no BLAS (tests/test_no_blas.py)
            disc = b * b - (float((centre * centre).sum()) - radius * radius)
            hit = disc >= 0
            t = np.where(hit, b - np.sqrt(np.maximum(disc, 0.0)), np.inf)
            take = hit & (t < best)
            best[take] = t[take]
            sphere[take] = row * spheres + k
            point = t[take][:, None] * ray[take]
            normal[take] = (point - centre) / radius
    on = sphere >= 0
    view = -ray
    ndotv = np.sum(normal * view, axis=-1, keepdims=True)
    reflect = np.where(on[..., None], 2.0 * ndotv * normal - view, ray)
    footprint = np.zeros((height, width))
    for axis in (0, 1):
        step = np.zeros((height, width))
        same = np.zeros((height, width), dtype=bool)
        diff = np.linalg.norm(np.diff(reflect, axis=axis), axis=-1)
        inside = np.diff(sphere, axis=axis) == 0
        lead = [slice(None)] * 2
        lead[axis] = slice(0, -1)
        trail = [slice(None)] * 2
        trail[axis] = slice(1, None)
        # forward difference where the next pixel is on the same sphere, else the backward one
        step[tuple(lead)] = np.where(inside, diff, 0.0)
        same[tuple(lead)] = inside
        back = np.zeros((height, width))
        back[tuple(trail)] = np.where(inside, diff, 0.0)
        step = np.where(same, step, back)
        footprint = np.maximum(footprint, step)
    footprint[~on] = 0.0
    index = np.where(on, sphere % spheres, 0)
    roughness = np.where(on, index / max(spheres - 1, 1), 1.0)
    return Scene(sphere, normal, view, ray, reflect, footprint, roughness, np.where(on, sphere // spheres, -1))


DFG_COLUMNS = 128
"""n.v columns of the preview's split-sum rows (:func:`dfg_rows`; tests/tolerances.py
PREVIEW_GGX_CONSTANT says how close to the split sum they are read)."""

DFG_GRAZING = 1e-4
"""The n.v the table's first column (n.v = 0, the silhouette) is computed at (split_sum needs n.v > 0)."""

DFG_MIRROR_ALPHA = 1e-6
"""The alpha the mirror sphere (r = 0) takes in the split sum (split_sum needs alpha > 0)."""


def sphere_roughness(s) -> np.ndarray:
    """The GGX perceptual roughness r = 1 - s of a sphere of coordinate s (module docstring)."""
    return 1.0 - np.asarray(s, dtype=np.float64)


@functools.lru_cache(maxsize=4)
def dfg_rows(spheres: int = SPHERES) -> tuple[np.ndarray, np.ndarray]:
    """The split-sum terms of the preview's GGX spheres: (spheres, DFG_COLUMNS, 2) float64, A and B
    at n.v = i / (DFG_COLUMNS - 1) (the first computed at DFG_GRAZING) and sphere k's
    r = 1 - k / (spheres - 1), GGX with height-correlated Smith visibility
    (:func:`cubebake.envbrdf.split_sum`); and the (DFG_COLUMNS,) n.v columns. Read-only, cached."""
    from .envbrdf import split_sum

    n_dot_v = np.arange(DFG_COLUMNS, dtype=np.float64) / (DFG_COLUMNS - 1)
    r = sphere_roughness(np.arange(spheres) / max(spheres - 1, 1))
    alpha = np.maximum(r * r, DFG_MIRROR_ALPHA)
    a, b = split_sum(np.maximum(n_dot_v, DFG_GRAZING)[None, :], alpha[:, None], "ggx", "smith-correlated")
    table = np.stack([a, b], axis=-1)
    table.setflags(write=False)
    return table, n_dot_v


def split_sum_at(sphere_index, n_dot_v, spheres: int = SPHERES) -> tuple[np.ndarray, np.ndarray]:
    """A and B of :func:`dfg_rows` for sphere ``sphere_index`` (int array, its column) at ``n_dot_v``
    (same shape), linear in n.v between the table's columns, clamped at its ends: two float64 arrays."""
    table, columns = dfg_rows(spheres)
    k = np.asarray(sphere_index, dtype=np.int64)
    step = columns[1] - columns[0]
    x = np.clip((np.asarray(n_dot_v, dtype=np.float64) - columns[0]) / step, 0.0, columns.size - 1)
    i0 = np.minimum(np.floor(x).astype(np.int64), columns.size - 2)
    f = x - i0
    a = (1.0 - f) * table[k, i0, 0] + f * table[k, i0 + 1, 0]
    b = (1.0 - f) * table[k, i0, 1] + f * table[k, i0 + 1, 1]
    return a, b


def render(view: BakeView, width: int = WIDTH, height: int = HEIGHT, spheres: int = SPHERES) -> np.ndarray:
    """The linear HDR picture (H, W, 3) float64 in the input's radiance units (module docstring)."""
    from .lobes import level_of_ggx_roughness, level_of_roughness
    from .sh import eval_sh

    geo = scene(width, height, spheres)
    count = len(view.levels)
    on = geo.sphere >= 0
    ggx = view.lobe == "ggx"
    if ggx:
        if view.roughness_map not in ROUGHNESS_MAPS:
            raise ValueError(f"a GGX view needs its roughness_map, one of {ROUGHNESS_MAPS}; got {view.roughness_map!r}")
        levels_of_r = level_of_ggx_roughness(sphere_roughness(geo.roughness), count, view.roughness_map)
        wanted = np.where(on, levels_of_r, 0.0)
    else:
        wanted = np.where(on, level_of_roughness(geo.roughness, count), 0.0)
    rho = geo.footprint * view.levels[0].shape[1] / 2.0
    hardware = np.where(rho > 0, np.log2(np.maximum(rho, 1e-30)), 0.0)
    hardware = np.clip(hardware, 0.0, count - 1)
    spec, _ = sample_cube(view, geo.reflect, wanted, np.where(on, hardware, 0.0))
    spec *= view.average_rgb
    ndotv = np.clip(np.sum(geo.normal * geo.view, axis=-1), 0.0, 1.0)[..., None]
    f0 = np.where((geo.row == 0)[..., None], np.array(GOLD_F0), DIELECTRIC_F0)
    albedo = np.where((geo.row == 1)[..., None], np.array(DIELECTRIC_ALBEDO), 0.0)
    if ggx:  # the split sum's F0 A + B (module docstring)
        a, b = split_sum_at(np.where(on, geo.sphere % spheres, 0), ndotv[..., 0], spheres)
        fresnel = f0 * a[..., None] + b[..., None]
    else:
        fresnel = f0 + (1.0 - f0) * (1.0 - ndotv) ** 5
    irradiance = np.zeros((height, width, 3))
    if np.any(on):
        irradiance[on] = eval_sh(view.irradiance_sh, geo.normal[on])
    picture = fresnel * spec + albedo / np.pi * irradiance
    return np.where(on[..., None], picture, spec)


def exposure(view: BakeView, ev: float = 0.0) -> float:
    """2^ev x KEY / the median luminance of level 0's texels (times average_rgb; module docstring)."""
    from .cubemap import luminance

    y = float(np.median(luminance(view.levels[0].reshape(-1, 3).astype(np.float64) * view.average_rgb)))
    return 2.0**ev * KEY / y if y > 0 else 2.0**ev


def preview_path(sidecar) -> pathlib.Path:
    """Where ``bake --preview`` puts the picture: <name>_preview.png beside the sidecar <name>.json."""
    sidecar = pathlib.Path(sidecar)
    return sidecar.with_name(sidecar.stem + "_preview.png")


def tone_map(linear: np.ndarray, scale: float) -> np.ndarray:
    """Exposure, ACES fit (Narkowicz 2015), sRGB OETF, 8 bits: (H, W, 3) uint8."""
    x = np.maximum(np.asarray(linear, dtype=np.float64) * scale, 0.0)
    y = np.clip(x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0)
    srgb = np.where(y <= 0.0031308, 12.92 * y, 1.055 * np.power(y, 1.0 / 2.4) - 0.055)
    return np.clip(np.round(srgb * 255.0), 0, 255).astype(np.uint8)


SHEET_FACE = 32
SHEET_COLUMNS = 3
SHEET_GAP = 4


def contact_sheet(view: BakeView) -> tuple[np.ndarray, list[dict]]:
    """Every level as a horizontal cross (faces upscaled to SHEET_FACE texels by repetition, black
    where the cross has no face), in SHEET_COLUMNS columns: the linear (H, W, 3) float64 sheet
    (times average_rgb) and its legend, one dict per level (level, s, alpha_p, exponent, or for a
    GGX bake lod, roughness, alpha; and the cell's x, y, width, height in pixels)."""
    from .layouts import assemble

    count = len(view.levels)
    cell_w, cell_h = 4 * SHEET_FACE, 3 * SHEET_FACE
    rows = -(-count // SHEET_COLUMNS)
    columns = min(count, SHEET_COLUMNS)
    sheet = np.zeros((rows * cell_h + (rows - 1) * SHEET_GAP, columns * cell_w + (columns - 1) * SHEET_GAP, 3))
    legend = []
    for m, level in enumerate(view.levels):
        n = level.shape[1]
        rep = max(SHEET_FACE // n, 1)
        faces = np.repeat(np.repeat(level.astype(np.float64), rep, axis=1), rep, axis=2)
        if faces.shape[1] > SHEET_FACE:  # box-average larger faces down to SHEET_FACE
            k = faces.shape[1] // SHEET_FACE
            faces = faces.reshape(6, SHEET_FACE, k, SHEET_FACE, k, 3).mean(axis=(2, 4))
        cross = assemble(faces, "hcross") * view.average_rgb
        r, c = divmod(m, SHEET_COLUMNS)
        y, x = r * (cell_h + SHEET_GAP), c * (cell_w + SHEET_GAP)
        sheet[y : y + cell_h, x : x + cell_w] = cross
        row = view.table[m]
        if view.lobe == "ggx":
            lobe = {"lod": row["lod"], "roughness": row["roughness"], "alpha": row["alpha"]}
        else:
            lobe = {"s": row["s"], "alpha_p": row["alpha_p"], "exponent": row["exponent"]}
        legend.append(
            {
                "level": m,
                "size": n,
                **lobe,
                "x": x,
                "y": y,
                "width": cell_w,
                "height": cell_h,
            }
        )
    return sheet, legend


@dataclass(frozen=True)
class PreviewFiles:
    """What :func:`write_preview` wrote and read."""

    picture: pathlib.Path
    sheet: pathlib.Path
    legend: pathlib.Path
    source: pathlib.Path
    encoding: str
    seconds: float


def sheet_paths(picture) -> tuple[pathlib.Path, pathlib.Path]:
    """The contact sheet and its legend beside a preview picture: <stem>_levels.png / .json."""
    picture = pathlib.Path(picture)
    return picture.with_name(picture.stem + "_levels.png"), picture.with_name(picture.stem + "_levels.json")


def write_preview(
    sidecar_path, output, *, container: str | None = None, width: int = WIDTH, height: int = HEIGHT, ev: float = 0.0
) -> PreviewFiles:
    """Render the bake of ``sidecar_path`` into the PNG ``output``, its contact sheet beside it
    (:func:`sheet_paths`) and the sheet's legend (JSON)."""
    import time

    from .errors import SettingsError
    from .io.atomic import write_bytes_atomic
    from .io.png import write_png

    if width < 8 or height < 4:
        raise SettingsError(
            f"a preview of {width} x {height} is too small", fix="pass --width 8 and --height 4 or more"
        )
    if not math.isfinite(ev):
        raise SettingsError(f"--ev must be a finite number, got {ev!r}")
    output = pathlib.Path(output)
    if output.suffix.lower() != ".png":
        raise SettingsError("the preview is a PNG", path=output, fix="name the output .png")
    start = time.perf_counter()
    view = load_bake(sidecar_path, container)
    scale = exposure(view, ev)
    picture = tone_map(render(view, width, height), scale)
    sheet, legend = contact_sheet(view)
    sheet_png, legend_json = sheet_paths(output)
    write_png(output, picture)
    write_png(sheet_png, tone_map(sheet, scale))
    record = {"source": view.source.name, "encoding": view.encoding, "levels": legend}
    if view.lobe == "ggx":  # the spheres' roughness, left to right (r = 1 - s)
        s_of = np.arange(SPHERES) / max(SPHERES - 1, 1)
        record["spheres"] = [
            {"column": k, "s": round(float(v), 12), "roughness": round(float(sphere_roughness(v)), 12)}
            for k, v in enumerate(s_of)
        ]
    text = json.dumps(record, indent=2)
    write_bytes_atomic(legend_json, (text + "\n").encode())
    return PreviewFiles(output, sheet_png, legend_json, view.source, view.encoding, time.perf_counter() - start)
