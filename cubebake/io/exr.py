"""OpenEXR output (and Radiance .hdr by extension), and the tiled MIP-mapped OpenEXR cube map.

Everything is written atomically (:mod:`cubebake.io.atomic`) through OpenImageIO, whose
None / False + ``geterror()`` results become :class:`~cubebake.errors.OutputError` /
:class:`~cubebake.errors.FormatError` at once. No timestamps are written: the same arrays give
the same bytes.

The cube file (``write_exr_cube``) is what OpenImageIO's ``maketx --envcube`` makes: one tiled
(64 x 64), MIP-mapped (ROUND_DOWN), zip-compressed image with header ``envmap = cube``, the six
faces of each level stacked top to bottom in the order +X -X +Y -Y +Z -Z in OpenEXR's own
in-face orientation (see :mod:`cubebake.layouts`), RGBA half when C = 4.

OpenEXR's MIP chain has levels of max(N >> m, 1) x max(6N >> m, 1) pixels down to 1 x 1, i.e.
``(6N).bit_length()`` levels, more than the cube's own ``N.bit_length()``. So:

* Levels given by the caller are written as they are. Level m holds 6 max(N >> m, 1) face rows;
  when ROUND_DOWN makes the EXR level taller (non-power-of-two N), the extra rows at the bottom
  are black (OpenEXR's own ``sizeOfFace`` ignores them).
* The cube's own levels go down to 1 x 1 faces (N.bit_length() of them); the caller completes a
  shorter chain (:func:`cubebake.resample.complete_chain`: each new face level the exact area
  average of the level above) and says how many levels were its own (``given``).
* Below a 1 x 1 face the EXR chain goes on with 1 x 3 and 1 x 1 images (for N >= 1): each is a
  2:1 vertical box average of the level above.

The header attribute ``cubebake:levels`` records how many levels the caller gave;
:func:`read_exr_cube` returns exactly those (or, for other files, every level whose face is at
least 1 x 1).
"""

from __future__ import annotations

import os
import pathlib

import numpy as np

from ..errors import FormatError, OutputError
from .atomic import atomic_path

TILE = 64
LEVELS_ATTRIBUTE = "cubebake:levels"

CUBE_COMPRESSION = "zip"
"""OpenEXR compression of the cube maps a bake writes (lossless, deterministic).

Measured (bench, rooitou_park 1k, the three EXR files of a default bake, OpenImageIO 3.2,
2-core Xeon; wall / size): --size 256: zip 0.093 s / 1.21 MB, zip:1 0.078 s / 1.29 MB,
rle 0.065 s / 2.04 MB, none 0.051 s / 4.30 MB, piz slower than zip; --size 512: zip 0.23 s /
3.31 MB, zip:1 0.21 s / 3.55 MB, rle 0.16 s / 7.02 MB, none 0.10 s / 16.9 MB. OpenImageIO
compresses the tiles of one write on one thread. zip stays: at most 0.13 s more than no
compression at 512 faces, for files 2 to 5 times smaller (maketx's choice too)."""


def _oiio():
    import OpenImageIO as oiio

    return oiio


def _check_image(image: np.ndarray, path) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim == 2:
        image = image[:, :, None]
    if image.ndim != 3 or image.shape[2] not in (1, 2, 3, 4) or image.shape[0] < 1 or image.shape[1] < 1:
        raise ValueError(f"write_exr: image must have shape (H, W, 1 | 2 | 3 | 4), got {image.shape} for {path}")
    if image.shape[2] == 2 and pathlib.Path(path).suffix.lower() != ".exr":  # two channels: R, G (EXR only)
        raise ValueError(f"write_exr: a two-channel image can only be written as .exr, not {path}")
    return np.ascontiguousarray(image, dtype=np.float32)


def write_exr(path: str | os.PathLike, image: np.ndarray, half: bool = True, attributes: dict | None = None) -> None:
    """Write an image (H, W, C) float (C = 1, 3 or 4, linear; or 2, R and G, .exr only) atomically.

    ``.exr``: scanline OpenEXR, half (or float with half=False), zip compression.
    ``.hdr``: Radiance RGBE (alpha dropped; C = 1 is written as grey RGB).
    attributes : extra header attributes (name -> str / int / float), e.g. {"textureformat":
        "CubeFace Environment"} to mark an OpenEXR cube.
    Raises OutputError when the extension is neither or the write fails.
    """
    path = pathlib.Path(path)
    check_image_extension(path)
    with atomic_path(path) as tmp:
        write_image_to(tmp, image, path, half=half, attributes=attributes)


def check_image_extension(path: pathlib.Path) -> None:
    """OutputError unless ``path`` ends in .exr or .hdr."""
    if path.suffix.lower() not in (".exr", ".hdr"):
        raise OutputError(
            f"cannot write {path.suffix or 'a file without extension'}", path=path, fix="name the output .exr or .hdr"
        )


def write_image_to(
    tmp: pathlib.Path, image: np.ndarray, path: pathlib.Path, half: bool = True, attributes: dict | None = None
) -> None:
    """Write ``image`` to the temporary file ``tmp`` (same extension as ``path``, the name used in
    messages). Not atomic by itself: use :func:`write_exr`, or wrap it in ``atomic_path``."""
    image = _check_image(image, path)
    ext = pathlib.Path(path).suffix.lower()
    if ext == ".hdr":
        image = np.repeat(image, 3, axis=2) if image.shape[2] == 1 else image[:, :, :3]
    oiio = _oiio()
    h, w, c = image.shape
    spec = oiio.ImageSpec(w, h, c, "half" if (half and ext == ".exr") else "float")
    spec.attribute("DateTime", "")  # OpenImageIO stamps the write time otherwise (capDate)
    if ext == ".exr":
        spec.attribute("compression", "zip")
        if c == 4:
            spec.channelnames = ("R", "G", "B", "A")
        elif c == 2:
            spec.channelnames = ("R", "G")
    for name, value in (attributes or {}).items():
        spec.attribute(name, value)
    out = oiio.ImageOutput.create(str(tmp))
    if out is None:
        raise OutputError(f"cannot create the writer ({oiio.geterror()})", path=path)
    try:
        if not out.open(str(tmp), spec):
            raise OutputError(f"cannot open for writing ({out.geterror()})", path=path)
        if not out.write_image(image):
            raise OutputError(f"write failed ({out.geterror()})", path=path)
    finally:
        out.close()


# -- OpenEXR face orientation (the cube file; cubebake/layouts.py reads vstrip images with it too)


# OpenEXR in-face orientation relative to the face table: "h" mirrors columns, "v" flips rows.
EXR_FACE_FLIP = ("h", "h", "v", "v", "h", "h")


def exr_block_to_face(block: np.ndarray, face: int) -> np.ndarray:
    """An OpenEXR cube block (N, N, C) of ``face`` -> the same face in the face table (a view).

    The mapping is its own inverse, so :func:`face_to_exr_block` is the same operation.
    """
    return block[:, ::-1] if EXR_FACE_FLIP[face] == "h" else block[::-1, :]


def face_to_exr_block(face_pixels: np.ndarray, face: int) -> np.ndarray:
    """A face-table face (N, N, C) -> OpenEXR's orientation of the same face (a view)."""
    return exr_block_to_face(face_pixels, face)


def exr_stack_to_faces(stack: np.ndarray) -> np.ndarray:
    """An OpenEXR cube image (>= 6N rows, N columns, C) -> faces (6, N, N, C), face table.

    Rows below 6N (present in MIP levels of non-power-of-two cubes) are ignored, as in
    ``Imf::CubeMap::sizeOfFace``.
    """
    n = min(stack.shape[1], stack.shape[0] // 6)
    return np.stack([exr_block_to_face(stack[f * n : (f + 1) * n, :n], f) for f in range(6)])


def faces_to_exr_stack(faces: np.ndarray) -> np.ndarray:
    """Faces (6, N, N, C) in the face table -> OpenEXR cube image (6N, N, C)."""
    return np.ascontiguousarray(np.concatenate([face_to_exr_block(faces[f], f) for f in range(6)], axis=0))


def exr_level_shapes(n: int) -> list[tuple[int, int]]:
    """(width, height) of every level of an N x 6N ROUND_DOWN OpenEXR MIP chain."""
    return [(max(n >> m, 1), max((6 * n) >> m, 1)) for m in range((6 * n).bit_length())]


def _validate_levels(levels) -> tuple[int, int]:
    if not isinstance(levels, (list, tuple)) or not levels:
        raise ValueError("write_exr_cube: levels must be a non-empty list of (6, n, n, C) arrays")
    first = np.asarray(levels[0])
    if first.ndim != 4 or first.shape[0] != 6 or first.shape[1] != first.shape[2] or first.shape[3] not in (3, 4):
        raise ValueError(f"write_exr_cube: level 0 must have shape (6, N, N, 3 | 4), got {first.shape}")
    n, c = first.shape[1], first.shape[3]
    if len(levels) != n.bit_length():
        raise ValueError(
            f"write_exr_cube: {len(levels)} levels for a {n}-texel face, whose full chain has "
            f"{n.bit_length()} (complete it with cubebake.resample.complete_chain)"
        )
    for m, lvl in enumerate(levels):
        want = (6, max(n >> m, 1), max(n >> m, 1), c)
        if np.shape(lvl) != want:
            raise ValueError(f"write_exr_cube: level {m} must have shape {want}, got {np.shape(lvl)}")
    return n, c


def exr_cube_level_images(levels) -> list[np.ndarray]:
    """The images (h_m, w_m, C) float32 of every OpenEXR MIP level for a complete cube chain
    (N.bit_length() levels, down to 1 x 1 faces; see the module docstring for the tail below)."""
    n, c = _validate_levels(levels)
    faces = [np.ascontiguousarray(lvl, dtype=np.float32) for lvl in levels]
    images = []
    for m, (w, h) in enumerate(exr_level_shapes(n)):
        if m < len(faces):
            stack = faces_to_exr_stack(faces[m])
            if stack.shape[0] < h:
                stack = np.concatenate([stack, np.zeros((h - stack.shape[0], w, c), np.float32)], axis=0)
        else:
            prev = images[-1].astype(np.float64)
            rows = prev[: 2 * h].reshape(h, 2, w, c).mean(axis=1) if prev.shape[0] >= 2 * h else prev[:h]
            stack = rows.astype(np.float32)
        images.append(np.ascontiguousarray(stack))
    return images


def write_exr_cube(path: str | os.PathLike, levels, half: bool = True, given: int | None = None) -> None:
    """Write a complete MIP chain as ONE tiled, MIP-mapped OpenEXR cube environment map, atomically.

    levels : list of N.bit_length() ndarrays (6, n_m, n_m, C) float32, C = 3 or 4, n_m =
        max(N >> m, 1), face table order and orientation (linear radiance; alpha as given); a
        shorter chain is completed first by :func:`cubebake.resample.complete_chain` (which
        :func:`cubebake.outputs.write_exr_cube` does).
    half : store half floats (default) or 32-bit floats.
    given : how many of the levels are the caller's own (recorded as ``cubebake:levels``, what
        :func:`read_exr_cube` returns); default all.
    Raises OutputError when the file cannot be written.
    """
    path = pathlib.Path(path)
    if path.suffix.lower() != ".exr":
        raise OutputError("an OpenEXR cube map must be named .exr", path=path, fix="name the output .exr")
    images = exr_cube_level_images(levels)
    count = len(levels) if given is None else int(given)
    _write_mip_levels(path, images, lambda img: _level_spec(img, half, "CubeFace Environment", count))


def read_exr_cube(path: str | os.PathLike) -> list[np.ndarray]:
    """Read an OpenEXR cube environment map (``envmap = cube``) into face-table levels.

    Returns a list of ndarray (6, n_m, n_m, C) float32 (C = the file's 3 or 4 channels): the
    ``cubebake:levels`` levels when the file has that attribute, else every level whose face is
    at least 1 x 1. Raises InputError / FormatError for a missing file, one that is not a cube, and a
    ``cubebake:levels`` that is not an integer in 1 .. the file's cube levels.
    """
    from .read import mip_level_count, oiio_error, open_input

    path = os.fspath(path)
    inp, spec = open_input(path)
    try:
        textureformat = spec.get_string_attribute("textureformat")  # "" when not a string
        if not textureformat.startswith("CubeFace"):
            raise FormatError(
                "is not an OpenEXR cube map (no envmap = cube header)",
                path=path,
                fix="pass a file written by write_exr_cube or maketx --envcube",
            )
        nch = int(spec.nchannels)
        if nch not in (3, 4):
            raise FormatError(f"cube map has {nch} channels, expected RGB or RGBA", path=path)
        given = spec.getattribute(LEVELS_ATTRIBUTE)
        shapes = []  # (width, height) of the cube levels: those whose face is at least 1 x 1
        total = mip_level_count(inp)  # counted, not read from oiio:miplevels (not in OpenImageIO 3.1)
        for m in range(total):
            if not inp.seek_subimage(0, m):
                raise FormatError(f"cannot seek to MIP level {m} ({oiio_error(inp)})", path=path)
            s = inp.spec()
            if min(s.width, s.height // 6) < 1:
                break
            shapes.append((s.width, s.height))
        if not shapes:
            raise FormatError(
                f"is marked as a cube map (textureformat {textureformat!r}) but "
                f"none of its {total} level(s) can hold six faces (fewer than 6 rows)",
                path=path,
                fix="write it again as a cube map (faces stacked top to bottom)",
            )
        if given is not None:
            if not isinstance(given, int) or isinstance(given, bool) or not 1 <= given <= len(shapes):
                raise FormatError(
                    f"{LEVELS_ATTRIBUTE} is {given!r}; it must be an integer in 1 .. {len(shapes)} "
                    f"(the file's cube levels)",
                    path=path,
                    fix="the file is damaged: write it again",
                )
            shapes = shapes[:given]
        levels = []
        for m, (width, height) in enumerate(shapes):
            if not inp.seek_subimage(0, m):
                raise FormatError(f"cannot seek to MIP level {m} ({oiio_error(inp)})", path=path)
            # pass subimage and miplevel explicitly: read_image(chbegin, chend, format) reads level 0
            data = inp.read_image(0, m, 0, nch, "float")
            if data is None:
                raise FormatError(
                    f"cannot read MIP level {m} ({oiio_error(inp)})",
                    path=path,
                    fix="the file is truncated or damaged; write it again",
                )
            levels.append(
                np.ascontiguousarray(exr_stack_to_faces(np.asarray(data, np.float32).reshape(height, width, nch)))
            )
    finally:
        inp.close()
    return levels


# -- 2-D MIP-mapped images (the octahedral chain) -----------------------------------------------

OCTAHEDRAL_ATTRIBUTE = "cubebake:octahedral_gutter"
"""Header attribute of an octahedral chain: the gutter, in texels, around each level's map."""


def write_exr_mipmapped(
    path: str | os.PathLike, levels, half: bool = True, given: int | None = None, gutter: int | None = None
) -> None:
    """Write a complete 2-D MIP chain as one tiled, MIP-mapped (ROUND_DOWN) OpenEXR image, atomically.

    levels : (S.bit_length() for S = the larger side) ndarrays (H_m, W_m, C) float32, C = 3 or 4,
        of max(H >> m, 1) x max(W >> m, 1) texels (the caller completes a short chain);
    given : how many levels are the caller's own (``cubebake:levels``); gutter : recorded as
        ``cubebake:octahedral_gutter`` when given. Same tiling and compression as the cube file.
    """
    path = pathlib.Path(path)
    if path.suffix.lower() != ".exr":
        raise OutputError("an OpenEXR image must be named .exr", path=path, fix="name the output .exr")
    images = [np.ascontiguousarray(level, dtype=np.float32) for level in levels]
    h, w, c = images[0].shape
    if c not in (3, 4) or len(images) != max(h, w).bit_length():
        raise ValueError(f"write_exr_mipmapped: {len(images)} levels of {images[0].shape}: need a full chain")
    for m, img in enumerate(images):
        if img.shape != (max(h >> m, 1), max(w >> m, 1), c):
            raise ValueError(
                f"write_exr_mipmapped: level {m} is {img.shape}, expected {(max(h >> m, 1), max(w >> m, 1), c)}"
            )
    count = len(images) if given is None else int(given)

    def spec_for(img):
        spec = _level_spec(img, half, "Plain Texture", count)
        if gutter is not None:
            spec.attribute(OCTAHEDRAL_ATTRIBUTE, int(gutter))
        return spec

    _write_mip_levels(path, images, spec_for)


def _level_spec(img: np.ndarray, half: bool, textureformat: str, given: int):
    """The ImageSpec of one MIP level (H, W, C) of the files written here: tiled, CUBE_COMPRESSION,
    ROUND_DOWN, no capDate timestamp (same arrays, same bytes), ``textureformat`` and the
    ``cubebake:levels`` count ``given``."""
    oiio = _oiio()
    spec = oiio.ImageSpec(img.shape[1], img.shape[0], img.shape[2], "half" if half else "float")
    spec.channelnames = ("R", "G", "B", "A")[: img.shape[2]]
    spec.tile_width = TILE
    spec.tile_height = TILE
    spec.attribute("compression", CUBE_COMPRESSION)
    spec.attribute("DateTime", "")
    spec.attribute("textureformat", textureformat)
    spec.attribute("openexr:roundingmode", 0)  # ROUND_DOWN
    spec.attribute(LEVELS_ATTRIBUTE, given)
    return spec


def _write_mip_levels(path, images, spec_for) -> None:
    """Write ``images`` (level 0 first) as the MIP levels of one OpenEXR file, atomically, each with
    the ImageSpec ``spec_for(image)``; an OutputError naming the file when a step fails."""
    import OpenImageIO as oiio

    with atomic_path(path) as tmp:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None:
            raise OutputError(f"cannot create the writer ({oiio.geterror()})", path=path)
        if not out.supports("mipmap"):
            raise OutputError("this OpenImageIO cannot write MIP-mapped OpenEXR", path=path)
        try:
            for m, img in enumerate(images):
                mode = "create" if m == 0 else "appendmiplevel"
                if not out.open(str(tmp), spec_for(img), mode):
                    raise OutputError(f"cannot open MIP level {m} for writing ({out.geterror()})", path=path)
                if not out.write_image(img):
                    raise OutputError(f"writing MIP level {m} failed ({out.geterror()})", path=path)
        finally:
            # the file is complete on disk only once the writer is closed
            out.close()
            del out


def read_exr_mipmapped(path: str | os.PathLike) -> tuple[list[np.ndarray], dict]:
    """Read a 2-D MIP-mapped OpenEXR image: (the ``cubebake:levels`` levels (or all) as (H_m, W_m, C)
    float32, {"levels": total, "gutter": the octahedral gutter or None})."""
    from .read import mip_level_count, oiio_error, open_input

    path = os.fspath(path)
    inp, spec = open_input(path)
    try:
        nch = int(spec.nchannels)
        total = mip_level_count(inp)
        given = spec.getattribute(LEVELS_ATTRIBUTE)
        gutter = spec.getattribute(OCTAHEDRAL_ATTRIBUTE)
        count = given if isinstance(given, int) and 1 <= given <= total else total
        levels = []
        for m in range(count):
            if not inp.seek_subimage(0, m):
                raise FormatError(f"cannot seek to MIP level {m} ({oiio_error(inp)})", path=path)
            s = inp.spec()
            data = inp.read_image(0, m, 0, nch, "float")
            if data is None:
                raise FormatError(f"cannot read MIP level {m} ({oiio_error(inp)})", path=path)
            levels.append(np.asarray(data, np.float32).reshape(s.height, s.width, nch))
    finally:
        inp.close()
    return levels, {"levels": total, "gutter": gutter}
