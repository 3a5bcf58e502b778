"""Convert an environment map between layouts (the ``cubebake convert`` command's logic).

Any input layout (:data:`cubebake.settings.LAYOUTS`) to any output layout
(:data:`cubebake.settings.OUT_LAYOUTS`), through the face table: the input is read and sliced
(:mod:`cubebake.layouts`), resampled area-correctly to a cube (:mod:`cubebake.resample`), and
assembled. Pure layout changes between cube layouts at the same face size are exact, texel for
texel. Output: OpenEXR (half) or Radiance .hdr by extension; ``exrcube`` writes a tiled,
MIP-mapped OpenEXR cube (:func:`cubebake.outputs.write_exr_cube`, its MIP levels are area
averages of the face level); ``faces`` writes six files from a ``{face}`` pattern.

Default sizes (``size=None``), "matching the input resolution":

* cube output: the input's face size for cube inputs; H / 2 (= W / 4) for a lat-long, whose 4N
  equator texels then equal its W; round(pi W / 8) for an angular probe (the same rule at the
  probe's equator circle r = 1/2, whose circumference is pi W / 2 texels).
* lat-long output (``size`` is the height): the input's height for a lat-long, 2N for a cube,
  W / 2 for a probe.
* octahedral output (``size`` is the side of the square): 2N for a cube (the bake's
  ``--shape octahedral`` rule, see :mod:`cubebake.octahedral`), the input's side for an
  octahedral map, and twice the cube rule's face size for the others (H for a lat-long).
* an octahedral input: cube faces of S / 2, a lat-long of S rows.

Octahedral output is the plain map (no gutter, the ``octahedral`` input layout), resampled
area-correctly from the cube (:func:`cubebake.resample.cube_to_octahedral`): directly from a cube
input without rotation, else through the cube of the default face size (or ``size / 2``).

Default output layout: the input's layout when it is an output layout, else ``latlong`` (for
``probe`` and ``dds`` inputs).
"""

from __future__ import annotations

import contextlib
import math
import os
import pathlib
from dataclasses import dataclass

import numpy as np

from .errors import SettingsError
from .settings import OUT_LAYOUTS


@dataclass(frozen=True)
class ConvertResult:
    """What :func:`convert` wrote. outputs: the written paths; size: face size (or lat-long height)."""

    input_layout: str
    out_layout: str
    size: int
    outputs: tuple[str, ...]
    replaced: int


def _default_size(env, out_layout: str) -> int:
    if out_layout == "octahedral":
        if env.kind == "octahedral":
            return env.pixels.shape[0]
        return 2 * _default_size(env, "hcross")
    if env.kind == "octahedral":
        return max(1, env.pixels.shape[0] // 2) * (2 if out_layout == "latlong" else 1)
    if out_layout == "latlong":
        if env.kind == "latlong":
            return env.pixels.shape[0]
        if env.kind == "cube":
            return 2 * env.pixels.shape[1]
        return max(1, env.pixels.shape[1] // 2)
    if env.kind == "cube":
        return env.pixels.shape[1]
    if env.kind == "latlong":
        return max(1, env.pixels.shape[0] // 2)
    return max(1, round(math.pi * env.pixels.shape[1] / 8))


def _check_not_input(targets: list[str], input_path: str) -> None:
    """SettingsError when an output file is an input file (the same file by any spelling): the
    converted map would replace the map it is made from."""
    from .layouts import FACE_PLACEHOLDER, face_paths

    inputs = face_paths(input_path) if FACE_PLACEHOLDER in input_path else [input_path]
    for target in targets:
        for source in inputs:
            same = (
                os.path.samefile(target, source)
                if os.path.exists(target) and os.path.exists(source)
                else os.path.realpath(target) == os.path.realpath(source)
            )
            if same:
                raise SettingsError(
                    f"{target}: this output would overwrite the input file", fix="pass another output path"
                )


def _check_output(out: str, out_layout: str, input_path: str) -> None:
    from .layouts import FACE_PLACEHOLDER, face_paths

    ext = pathlib.Path(out).suffix.lower()
    if ext not in (".exr", ".hdr"):
        raise SettingsError(
            f"{out}: cannot write {ext or 'a file without extension'}", fix="name the output .exr or .hdr"
        )
    if out_layout == "exrcube" and ext != ".exr":
        raise SettingsError(f"{out}: --out-layout exrcube writes an OpenEXR file", fix="name the output .exr")
    has = FACE_PLACEHOLDER in out
    if out_layout == "faces" and not has:
        raise SettingsError(
            f"{out}: --out-layout faces needs an output pattern with {FACE_PLACEHOLDER}",
            fix=f"pass e.g. out_{FACE_PLACEHOLDER}.exr",
        )
    if out_layout != "faces" and has:
        raise SettingsError(
            f"{out}: {FACE_PLACEHOLDER} in the output path needs --out-layout faces",
            fix="pass --out-layout faces or a plain file name",
        )
    targets = face_paths(out) if has else [out]
    _check_not_input(targets, input_path)
    folder = pathlib.Path(out).parent
    if str(folder) and not folder.is_dir():
        if folder.exists():
            raise SettingsError(f"{out}: {folder} is a file, not a folder", fix="pass an output path in a folder")
        raise SettingsError(f"{out}: output folder {folder} does not exist", fix="create it first")
    for target in targets:
        if os.path.isdir(target):
            raise SettingsError(f"{target}: the output is an existing folder", fix="pass a file name")


def convert(
    input_path: str | os.PathLike,
    output_path: str | os.PathLike,
    layout: str | None = None,
    size: int | None = None,
    out_layout: str | None = None,
    rotate_y: float = 0.0,
    mirror_x: bool = False,
) -> ConvertResult:
    """Convert ``input_path`` (any layout, or a ``{face}`` pattern) to ``output_path``.

    layout : force the input layout (None: detect). size : output face size, the height of
    a lat-long output or the side of an octahedral one (None: matching the input, see the module
    docstring). out_layout : one of OUT_LAYOUTS (None: the input's layout, or latlong). rotate_y, mirror_x : orientation applied
    to input directions (:func:`cubebake.resample.orientation_matrix`).
    Nothing is written when any error is raised (InputError, SettingsError, OutputError).
    """
    from .io.atomic import atomic_path
    from .io.exr import write_image_to
    from .layouts import assemble, face_paths, load_envmap
    from .outputs import write_exr_cube
    from .resample import (
        check_size,
        cube_to_latlong,
        cube_to_octahedral,
        orientation_matrix,
        reduce_latlong,
        to_cube,
    )

    input_path, output_path = os.fspath(input_path), os.fspath(output_path)
    if out_layout is not None and out_layout not in OUT_LAYOUTS:
        raise SettingsError(f"unknown output layout {out_layout!r}", fix=f"use one of: {', '.join(OUT_LAYOUTS)}")
    if size is not None:
        check_size(size)
    transform = orientation_matrix(rotate_y, mirror_x)
    identity = np.array_equal(transform, np.eye(3))
    if out_layout is not None:
        _check_output(output_path, out_layout, input_path)
    env = load_envmap(input_path, layout)
    if out_layout is None:
        out_layout = env.layout if env.layout in OUT_LAYOUTS else "latlong"
        _check_output(output_path, out_layout, input_path)
    n = size if size is not None else _default_size(env, out_layout)

    if out_layout == "octahedral":
        if env.kind == "octahedral" and identity and n == env.pixels.shape[0]:
            image = env.pixels
        else:
            cube = env.pixels if env.kind == "cube" and identity else to_cube(env, max(1, n // 2), rotate_y, mirror_x)
            image = cube_to_octahedral(cube, n)
        images = {output_path: image}
    elif out_layout == "latlong":
        if env.kind == "latlong" and identity:
            h = env.pixels.shape[0]
            image = env.pixels if n == h else reduce_latlong(env.pixels, n, 2 * n)
        else:
            if env.kind == "cube" and identity:
                cube = env.pixels
            else:
                cube = to_cube(env, max(1, n // 2) if env.kind != "cube" else env.pixels.shape[1], rotate_y, mirror_x)
            image = cube_to_latlong(cube, n)
        images = {output_path: image}
    else:
        faces = to_cube(env, n, rotate_y, mirror_x)
        if out_layout == "exrcube":
            write_exr_cube(output_path, [faces])
            return ConvertResult(env.layout, out_layout, n, (output_path,), env.replaced)
        if out_layout == "faces":
            images = dict(zip(face_paths(output_path), assemble(faces, "faces")))
        else:
            images = {output_path: assemble(faces, out_layout)}

    # all files renamed into place together, after every one was written
    with contextlib.ExitStack() as stack:
        for path, image in images.items():
            tmp = stack.enter_context(atomic_path(path))
            write_image_to(tmp, image, pathlib.Path(path))
    return ConvertResult(env.layout, out_layout, n, tuple(images), env.replaced)
