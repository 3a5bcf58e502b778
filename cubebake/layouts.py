"""Environment-map layouts: detect them, slice them into the face table, and assemble them back.

Layout names are :data:`cubebake.settings.LAYOUTS`. Every cube layout is converted to the face
table of :mod:`cubebake.cubemap` (faces +X -X +Y -Y +Z -Z, face (s, t) -> direction as in the
D3D / OpenGL table, row j down, column i right); lat-long and probe maps stay images.

=========  ======  ==========================================================================
layout     aspect  content
=========  ======  ==========================================================================
latlong    2:1     OpenEXR LatLong: top row +Y, centre column +Z, u = 1/4 looks along +X
hcross     4:3     horizontal cross, face size W / 4 (see below)
vcross     3:4     vertical cross, face size W / 3 (see below)
hstrip     6:1     six faces left to right +X -X +Y -Y +Z -Z, each exactly as the face table
vstrip     1:6     six faces top to bottom +X -X +Y -Y +Z -Z, each exactly as the face table
faces      -       six files from a pattern with ``{face}`` -> px nx py ny pz nz, face table
probe      1:1     Debevec angular map (centre +Z, right +X, up +Y, rim -Z)
exrcube    1:6     OpenEXR ``envmap = cube``: faces stacked top to bottom in the order +X -X +Y
                   -Y +Z -Z, each in OpenEXR's own orientation (ImfEnvmap.cpp), see below
dds        1:6     a DDS cube map as OpenImageIO reads it: the six faces stacked top to bottom
                   in DDS order (+X -X +Y -Y +Z -Z), each exactly as the face table
octahedral 1:1     an octahedral map, the whole square (no gutter): centre +Z, right +X,
                   down +Y, corners -Z (:mod:`cubebake.octahedral`); never detected (a square
                   image is a probe), only by ``--layout octahedral``
=========  ======  ==========================================================================

Crosses (the CubeMapGen / cmft convention; faces look upright when seen from inside the cube
with +Y up)::

    hcross (4 x 3 faces)            vcross (3 x 4 faces)
          [+Y]                            [+Y]
    [-X]  [+Z]  [+X]  [-Z]          [-X]  [+Z]  [+X]
          [-Y]                            [-Y]
                                          [-Z]  (rotated 180 degrees)

In the horizontal cross every face is stored exactly as the face table (no rotation, no flip):
with that table, neighbouring faces of the cross share their edges (the right edge of +Z meets
the left edge of +X, the bottom of +Y meets the top of +Z, ...). The vertical cross is the same
but for -Z, which sits below -Y rotated by 180 degrees (``cross[j, i] = face[N-1-j, N-1-i]``),
so that its top edge meets the bottom edge of -Y. Unused cells are black on output and ignored
on input.

OpenEXR cube orientation
------------------------
From ``Imf::CubeMap::pixelPosition`` / ``direction`` in OpenEXR's ImfEnvmap.cpp, with (s, t)
the face coordinates of the stored block (column right, row down, both in [-1, 1]), OpenEXR's
faces look along

    +X ( 1, -t,  s)   -X (-1, -t, -s)   +Y ( s,  1, -t)
    -Y ( s, -1,  t)   +Z (-s, -t,  1)   -Z ( s, -t, -1)

Compared with the face table, the +-X and +-Z blocks are mirrored left-right
(``exr[j, i] = face[j, N-1-i]``) and the +-Y blocks are flipped top-bottom
(``exr[j, i] = face[N-1-j, i]``). OpenEXR puts texel centres on the face edges (a grid of
N - 1 steps); cubebake keeps its own edge-to-edge texel centres and only takes the orientation.

Detection order: ``{face}`` in the path -> faces; an OpenEXR ``envmap`` header (cube ->
exrcube, latlong -> latlong); a DDS cube flag -> dds; else the aspect ratio (1:6 without a
header is vstrip). ``layout=`` forces a layout; its shape is still checked.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from . import cubemap
from .errors import FormatError, InputError, SettingsError
from .io.exr import exr_stack_to_faces, faces_to_exr_stack
from .settings import LAYOUTS, OUT_LAYOUTS

ASPECTS = {
    "latlong": (2, 1),
    "hcross": (4, 3),
    "vcross": (3, 4),
    "hstrip": (6, 1),
    "vstrip": (1, 6),
    "probe": (1, 1),
    "exrcube": (1, 6),
    "dds": (1, 6),
    "octahedral": (1, 1),
}
"""Width : height of each single-image layout."""

ACCEPTED_ASPECTS = "2:1 lat-long, 4:3 horizontal cross, 3:4 vertical cross, 6:1 or 1:6 strip, 1:1 angular probe"

FACE_PLACEHOLDER = "{face}"

IMAGE_LAYOUTS = ("latlong", "probe", "octahedral")
"""Layouts that stay one image (their EnvMap kind is the layout's name); the others are cubes."""

# (row, column) of each face (face-table order) in the crosses, in face units.
HCROSS_CELLS = ((1, 2), (1, 0), (0, 1), (2, 1), (1, 1), (1, 3))
VCROSS_CELLS = ((1, 2), (1, 0), (0, 1), (2, 1), (1, 1), (3, 1))
_VCROSS_ROTATED = 5  # -Z is rotated 180 degrees in the vertical cross


@dataclass(frozen=True)
class EnvMap:
    """An input environment map, sliced into the convention of :mod:`cubebake.cubemap`.

    kind : "cube", "latlong", "probe" or "octahedral".
    pixels : cube: ndarray (6, N, N, 3) float32 in the face table; latlong / probe / octahedral:
        ndarray (H, W, 3) float32 (H = W for octahedral). Linear radiance, finite, >= 0.
    layout : the layout it was read as (one of LAYOUTS).
    path : the input path (the pattern for ``faces``).
    width, height : size in texels of the input image (of one face for ``faces``).
    replaced : number of NaN / Inf / negative texels set to 0 while reading.
    """

    kind: str
    pixels: np.ndarray
    layout: str
    path: str
    width: int
    height: int
    replaced: int = 0

    @property
    def face_size(self) -> int:
        """N of a cube (0 for lat-long and probe maps)."""
        return int(self.pixels.shape[1]) if self.kind == "cube" else 0


# ---------------------------------------------------------------------------------------------
# Detection


def _fits(layout: str, width: int, height: int) -> bool:
    aw, ah = ASPECTS[layout]
    return width * ah == height * aw and width % aw == 0 and height % ah == 0


def detect_layout(width: int, height: int, metadata: dict | None = None, path: str = "") -> str:
    """The layout of a single image from its header and aspect ratio (see the module docstring).

    Raises InputError listing the accepted aspect ratios when nothing fits.
    """
    metadata = metadata or {}
    if metadata.get("dds_cube"):
        return "dds"
    if metadata.get("envmap") == "cube" and metadata.get("file_format", "openexr") == "openexr":
        return "exrcube"
    if metadata.get("envmap") == "latlong":
        return "latlong"
    if width == height == 1:  # fits the probe's 1:1, but is a constant colour far more often than a probe
        raise InputError(
            "a 1 x 1 image is one colour, not an angular probe",
            path=path,
            fix="pass --layout probe to bake it as one, or a 2 x 1 lat-long for a constant environment",
        )
    for layout in ("latlong", "hcross", "vcross", "hstrip", "vstrip", "probe"):
        if _fits(layout, width, height):
            return layout
    raise InputError(
        f"a {width} x {height} image fits no environment-map layout",
        path=path,
        fix=f"use one of the aspect ratios {ACCEPTED_ASPECTS}, six files with a {FACE_PLACEHOLDER} pattern, "
        "or an OpenEXR / DDS cube map",
    )


def _check_forced(layout: str, width: int, height: int, path: str) -> None:
    if not _fits(layout, width, height):
        aw, ah = ASPECTS[layout]
        raise InputError(
            f"a {width} x {height} image does not fit --layout {layout}, which needs an "
            f"aspect ratio of {aw}:{ah} with a whole number of texels per face",
            path=path,
            fix="pass the layout the image is in, or omit --layout to detect it",
        )


# ---------------------------------------------------------------------------------------------
# Slicing (image -> faces) and assembling (faces -> image)


def slice_image(pixels: np.ndarray, layout: str) -> np.ndarray:
    """A single-image cube layout (H, W, C) -> faces (6, N, N, C) in the face table (a copy).

    layout : hcross, vcross, hstrip, vstrip, exrcube or dds. The shape must fit (see ASPECTS).
    """
    h, w = pixels.shape[:2]
    if layout == "hcross":
        n = w // 4
        faces = [pixels[r * n : (r + 1) * n, c * n : (c + 1) * n] for r, c in HCROSS_CELLS]
    elif layout == "vcross":
        n = w // 3
        faces = [pixels[r * n : (r + 1) * n, c * n : (c + 1) * n] for r, c in VCROSS_CELLS]
        faces[_VCROSS_ROTATED] = faces[_VCROSS_ROTATED][::-1, ::-1]
    elif layout == "hstrip":
        n = h
        faces = [pixels[:, f * n : (f + 1) * n] for f in range(6)]
    elif layout in ("vstrip", "dds"):
        n = w
        faces = [pixels[f * n : (f + 1) * n, :] for f in range(6)]
    elif layout == "exrcube":
        return np.ascontiguousarray(exr_stack_to_faces(pixels))
    else:
        raise ValueError(f"slice_image: {layout!r} is not a single-image cube layout")
    return np.ascontiguousarray(np.stack(faces))


def assemble(faces: np.ndarray, layout: str, height: int | None = None):
    """Faces (6, N, N, C) in the face table -> the image(s) of an output layout.

    layout : one of OUT_LAYOUTS. Returns an ndarray (H, W, C) of the same dtype, except
        ``faces``: a tuple of six (N, N, C) arrays in FACE_NAMES order.
    height : lat-long only: the output height (default 2N); resampled area-correctly by
        :func:`cubebake.resample.cube_to_latlong`; octahedral: the side (default 2N), by
        :func:`cubebake.resample.cube_to_octahedral` (the plain map, no gutter).
    Inverse of :func:`slice_image` (exact, texel for texel) for every cube layout.
    """
    if layout not in OUT_LAYOUTS:
        raise SettingsError(f"unknown output layout {layout!r}", fix=f"use one of: {', '.join(OUT_LAYOUTS)}")
    faces = np.asarray(faces)
    if faces.ndim != 4 or faces.shape[0] != 6 or faces.shape[1] != faces.shape[2]:
        raise ValueError(f"assemble: faces must have shape (6, N, N, C), got {faces.shape}")
    n, c = faces.shape[1], faces.shape[3]
    if layout == "faces":
        return tuple(np.ascontiguousarray(faces[f]) for f in range(6))
    if layout == "latlong":
        from .resample import cube_to_latlong

        return cube_to_latlong(faces, 2 * n if height is None else height)
    if layout == "octahedral":
        from .resample import cube_to_octahedral

        return cube_to_octahedral(faces, 2 * n if height is None else height)
    if layout == "exrcube":
        return faces_to_exr_stack(faces)
    if layout == "hstrip":
        return np.ascontiguousarray(np.concatenate(list(faces), axis=1))
    if layout == "vstrip":
        return np.ascontiguousarray(np.concatenate(list(faces), axis=0))
    cells, rows, cols = (HCROSS_CELLS, 3, 4) if layout == "hcross" else (VCROSS_CELLS, 4, 3)
    out = np.zeros((rows * n, cols * n, c), dtype=faces.dtype)
    for f, (r, col) in enumerate(cells):
        block = faces[f][::-1, ::-1] if (layout == "vcross" and f == _VCROSS_ROTATED) else faces[f]
        out[r * n : (r + 1) * n, col * n : (col + 1) * n] = block
    return out


# ---------------------------------------------------------------------------------------------
# Loading


@dataclass(frozen=True)
class InputExtent:
    """The size of an input as its headers tell it, before any pixel is read.

    kind : "cube", "latlong", "probe" or "octahedral"; layout : the layout it will be read as;
    image_texels : texels decoded from the file(s) (width x height, summed over a pattern's six);
    channels : channels per texel in the file (the largest over a pattern's six);
    texels : texels of the EnvMap's pixel array (width x height, or 6 N^2 for a cube);
    width, height : the image's size (one face's for a pattern); face_size : N of a cube (0 otherwise).
    """

    kind: str
    layout: str
    image_texels: int
    channels: int
    texels: int
    width: int
    height: int
    face_size: int = 0


def input_extent(path: str | os.PathLike, layout: str | None = None) -> InputExtent | None:
    """The :class:`InputExtent` of an input from its headers only, or None when the headers do
    not tell it cheaply (a file OpenImageIO cannot open, such as a DX10 float DDS cube, or one
    whose shape fits no layout): reading it then says what is wrong, or gives the size."""
    from .errors import CubebakeError
    from .io.read import read_header

    path = os.fspath(path)
    try:
        if FACE_PLACEHOLDER in path:
            if layout not in (None, "faces"):
                return None
            headers = [read_header(p) for p in face_paths(path)]
            n = headers[0].width
            return InputExtent(
                "cube",
                "faces",
                sum(h.width * h.height for h in headers),
                max(h.channels for h in headers),
                6 * n * n,
                n,
                headers[0].height,
                n,
            )
        header = read_header(path)
        w, h = header.width, header.height
        metadata = dict(header.metadata, file_format=header.file_format)
        if layout is None:
            layout = detect_layout(w, h, metadata, path)
        elif layout == "faces" or (layout == "dds" and header.file_format != "dds"):
            return None
        else:
            _check_forced(layout, w, h, path)
    except CubebakeError:
        return None
    if layout in IMAGE_LAYOUTS:
        return InputExtent(layout, layout, w * h, header.channels, w * h, w, h)
    n = {"hcross": w // 4, "vcross": w // 3, "hstrip": h}.get(layout, w)
    return InputExtent("cube", layout, w * h, header.channels, 6 * n * n, w, h, n)


def envmap_extent(env: EnvMap) -> InputExtent:
    """The :class:`InputExtent` of a map already read (for inputs whose headers did not tell it)."""
    texels = int(np.prod(env.pixels.shape[:-1]))
    return InputExtent(env.kind, env.layout, texels, 3, texels, env.width, env.height, env.face_size)


def face_paths(pattern: str) -> list[str]:
    """The six paths of a ``{face}`` pattern, in face-table order (px nx py ny pz nz)."""
    return [pattern.replace(FACE_PLACEHOLDER, name) for name in cubemap.FACE_NAMES]


def load_envmap(path: str | os.PathLike, layout: str | None = None) -> EnvMap:
    """Read an environment map in any layout and slice it into the face table.

    path : an image file, or a pattern containing ``{face}`` for six face files.
    layout : one of LAYOUTS to force it, or None to detect it (see the module docstring).
    Raises InputError (bad file, shape that fits no layout or not the forced one, missing face
    file) or SettingsError (unknown layout name).
    """
    from .io.read import read_dds_cube, read_image, replace_bad_texels

    path = os.fspath(path)
    if layout is not None and layout not in LAYOUTS:
        raise SettingsError(f"unknown layout {layout!r}", fix=f"use one of: {', '.join(LAYOUTS)}")
    is_pattern = FACE_PLACEHOLDER in path
    if layout == "faces" and not is_pattern:
        raise InputError(
            f"--layout faces needs a file pattern containing {FACE_PLACEHOLDER}",
            path=path,
            fix=f"pass e.g. sky_{FACE_PLACEHOLDER}.hdr for sky_px.hdr ... sky_nz.hdr",
        )
    if is_pattern and layout not in (None, "faces"):
        raise InputError(
            f"a path with {FACE_PLACEHOLDER} is a six-file pattern, not --layout {layout}",
            path=path,
            fix="omit --layout or pass --layout faces",
        )
    if is_pattern:
        return _load_faces(path)

    try:
        image = read_image(path)
    except InputError as err:
        # DDS cube formats OpenImageIO does not read (DX10 float): cubebake's own DDS reader; when
        # that cannot read the file either, OpenImageIO's reason stands
        try:
            own = read_dds_cube(path) if os.path.isfile(path) else None
        except FormatError:  # not a DDS cube cubebake's reader knows
            own = None
        if own is None:
            raise err from None
        if layout not in (None, "dds"):
            raise InputError(
                f"is a DDS cube map, not --layout {layout}", path=path, fix="omit --layout or pass --layout dds"
            ) from None
        from .encode import decode_level

        faces = np.ascontiguousarray(
            decode_level(own.levels[0], own.encoding, None, own.face_size)[..., :3], dtype=np.float32
        )
        replaced = replace_bad_texels(faces, path)
        n = faces.shape[1]
        return EnvMap(kind="cube", pixels=faces, layout="dds", path=path, width=n, height=6 * n, replaced=replaced)
    h, w = image.pixels.shape[:2]
    metadata = dict(image.metadata, file_format=image.file_format)
    if layout is None:
        layout = detect_layout(w, h, metadata, path)
    elif layout == "dds" and image.file_format != "dds":
        raise InputError(
            f"--layout dds needs a DDS file, this is {image.file_format}",
            path=path,
            fix="omit --layout, or pass vstrip for a 1:6 image with the faces as DDS stores them",
        )
    else:
        _check_forced(layout, w, h, path)
    if layout in IMAGE_LAYOUTS:
        return EnvMap(
            kind=layout, pixels=image.pixels, layout=layout, path=path, width=w, height=h, replaced=image.replaced
        )
    faces = slice_image(image.pixels, layout)
    return EnvMap(kind="cube", pixels=faces, layout=layout, path=path, width=w, height=h, replaced=image.replaced)


def _load_faces(pattern: str) -> EnvMap:
    from .io.read import read_image

    paths = face_paths(pattern)
    missing = [p for p in paths if not os.path.isfile(p)]
    if missing:
        names = ", ".join(os.path.basename(p) for p in missing)
        raise InputError(
            f"face file(s) missing: {names}",
            path=pattern,
            fix=f"provide all six faces {', '.join(cubemap.FACE_NAMES)} for the {FACE_PLACEHOLDER} pattern",
        )
    images = []
    texels = 0
    for p in paths:
        img = read_image(p, texels_before=texels)
        texels += img.width * img.height
        images.append(img)
    for img in images:
        if img.width != img.height:
            raise InputError(
                f"face is {img.width} x {img.height} texels (width x height), but a cube face must be square",
                path=img.path,
                fix="export all six faces at one square size",
            )
    n = images[0].width
    for img in images:
        if img.width != n:
            raise InputError(
                f"face is {img.width} x {img.height} texels, but {os.path.basename(paths[0])} is {n} x {n}: "
                "every face must have the same size",
                path=img.path,
                fix="export all six faces at one square size",
            )
    faces = np.ascontiguousarray(np.stack([img.pixels for img in images]))
    return EnvMap(
        kind="cube",
        pixels=faces,
        layout="faces",
        path=pattern,
        width=n,
        height=n,
        replaced=sum(img.replaced for img in images),
    )
