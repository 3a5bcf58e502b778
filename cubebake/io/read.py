"""Reading one image file into linear float32 RGB, through OpenImageIO.

Every format OpenImageIO reads works (.hdr .exr .pfm .tif .dds .png .jpg .tga ...). The policy:

* Pixels: the first subimage, MIP level 0, as float32 ``(H, W, 3)`` linear radiance.
* Channels: 3 or 4 channels give RGB (alpha is dropped); 1 channel is grey and is copied to R, G
  and B; 2 channels (grey + alpha, or two data channels) are refused; more than 4 are accepted
  only when channels named R, G and B exist (those are taken).
* Transfer function: integer-typed pixels of the display formats (PNG, JPEG, Targa, BMP, GIF,
  or any file whose ``oiio:ColorSpace`` says sRGB) are decoded from sRGB with the exact
  piecewise curve (IEC 61966-2-1): c <= 0.04045 ? c / 12.92 : ((c + 0.055) / 1.055) ** 2.4.
  Float files (.hdr .exr .pfm, float TIFF) are taken as linear. Integer DDS files are taken as
  linear UNORM, except cubebake's own rgba8 / rgba8-srgb / rgb10a2 / rgbm outputs (gamma or RGBM
  with a range R, recognized by the sidecar beside them), which are refused.
* Bad texels: a texel with a NaN, an infinity or a negative channel is set to 0 in all three
  channels; the number of such texels is warned about (``warnings.warn`` naming the file) and
  kept in :attr:`Image.replaced`. Never silent.
* PFM files are read by :mod:`cubebake.io.pfm`, not OpenImageIO (whose row order for PFM changed
  between releases): the orientation comes from the format's rule (rows stored bottom to top),
  and they are returned top row first like every other format, with the same policy and metadata.
* Size: at most :data:`cubebake.settings.MAX_INPUT_TEXELS` texels; larger headers are refused
  before any pixel is read.

OpenImageIO reports errors by returning None / False and leaving a message in ``geterror()``;
each such return is turned into an :class:`~cubebake.errors.InputError` at once.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import CubebakeWarning, InputError
from ..settings import MAX_INPUT_TEXELS
from . import pfm

_KTX2_IDENTIFIER = bytes([0xAB, 0x4B, 0x54, 0x58, 0x20, 0x32, 0x30, 0xBB, 0x0D, 0x0A, 0x1A, 0x0A])

_SRGB_FORMATS = {"png", "jpeg", "targa", "bmp", "gif", "ico", "pnm", "webp"}


class ReplacedTexelsWarning(CubebakeWarning):
    """Non-finite or negative input texels were replaced by 0."""


@dataclass(frozen=True)
class Image:
    """One decoded image.

    pixels : ndarray (H, W, 3) float32, linear radiance, finite and >= 0.
    path : the file it came from.
    file_format : OpenImageIO's format name ("openexr", "hdr", "dds", "png", ...).
    metadata : what layout detection needs: ``envmap`` ("cube", "latlong" or None, from the
        OpenEXR ``envmap`` attribute or the DDS cube flag), ``textureformat``, ``miplevels``,
        ``subimages``, ``channels`` (names), ``pixel_type``, ``srgb_decoded`` (bool),
        ``dds_cube`` (bool).
    replaced : number of texels whose NaN / Inf / negative values were set to 0.
    """

    pixels: np.ndarray
    path: str
    file_format: str
    metadata: dict = field(default_factory=dict)
    replaced: int = 0

    @property
    def height(self) -> int:
        return int(self.pixels.shape[0])

    @property
    def width(self) -> int:
        return int(self.pixels.shape[1])


def srgb_to_linear(values: np.ndarray) -> np.ndarray:
    """Exact sRGB decoding (IEC 61966-2-1) of values in [0, 1]; float64 in, float64 out."""
    v = np.asarray(values, dtype=np.float64)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def _oiio():
    import OpenImageIO as oiio

    return oiio


def open_input(path: str | os.PathLike):
    """Open ``path`` with OpenImageIO; InputError (naming the file) when missing, unreadable or
    with absurd tiles (:func:`check_tiles`).

    Returns (ImageInput, ImageSpec). The caller closes the input.
    """
    path = os.fspath(path)
    check_file(path)
    return _open_oiio(path)


def check_file(path: str) -> bytes:
    """InputError (naming the file) unless ``path`` is a non-empty regular file that is not a KTX2
    file nor a DDS file claiming more MIP levels than its size has; returns its first 12 bytes."""
    if not os.path.exists(path):
        raise InputError("file not found", path=path, fix="check the path and the current folder")
    if os.path.isdir(path):
        raise InputError("is a folder, not an image file", path=path, fix="pass an image file")
    if not os.path.isfile(path):
        raise InputError("is not a regular file", path=path, fix="pass an image file")
    if os.path.getsize(path) == 0:
        raise InputError("file is empty (0 bytes)", path=path, fix="export or download the file again")
    with open(path, "rb") as fh:
        head = fh.read(32)
    if head[:12] == _KTX2_IDENTIFIER:
        raise InputError(
            "is a KTX2 file, which cubebake writes but does not read",
            path=path,
            fix="bake from the .exr (or a DDS / OpenEXR cube map) of the same environment",
        )
    if head[:4] == b"DDS " and len(head) == 32:
        _check_dds_mip_count(head, path)
    return head[:12]


def _check_dds_mip_count(head: bytes, path: str) -> None:
    """InputError for a DDS header that claims more MIP levels than its size has, before
    OpenImageIO sees it: its DDS reader walks every claimed level (1.4e9 of them took 3 s)."""
    import struct

    flags, height, width, _pitch, depth, count = struct.unpack_from("<6I", head, 8)
    most = max(width, height, depth, 1).bit_length()
    if flags & 0x20000 and count > most:  # DDSD_MIPMAPCOUNT
        raise InputError(
            f"DDS header claims {count} MIP levels, a {width} x {height} image has at most {most}",
            path=path,
            fix="the file is damaged: export or download it again",
        )


def oiio_error(source) -> str:
    """``source.geterror()`` (an ImageInput, or the OpenImageIO module for the global error).

    OpenImageIO quotes bytes of a broken header in some messages, and its Python binding then
    raises UnicodeDecodeError instead of returning the message: those bytes are replaced by U+FFFD.
    """
    try:
        return source.geterror() or ""
    except UnicodeDecodeError as exc:
        return exc.object.decode("utf-8", "replace") if isinstance(exc.object, bytes) else "(message not UTF-8)"


def _open_oiio(path: str):
    oiio = _oiio()
    inp = oiio.ImageInput.open(path)
    if inp is None:
        msg = oiio_error(oiio) or "unknown OpenImageIO error"
        raise InputError(
            f"cannot read the image ({_short(msg, path)})",
            path=path,
            fix="pass an .hdr, .exr, .pfm, .tif, .dds, .png, .jpg or .tga image that opens in an image viewer",
        )
    spec = inp.spec()
    try:
        check_tiles(spec, path)
    except InputError:
        inp.close()
        raise
    return inp, spec


def _short(msg: str, path: str) -> str:
    """OpenImageIO's message without a repeated file name, on one line."""
    msg = " ".join(str(msg).split())
    for quoted in (f'"{path}"', f"({path})", path):
        msg = msg.replace(quoted, "").strip()
    msg = msg.replace(" .", ".").replace(" ,", ",")  # where the name stood before a full stop
    if "could not find a format reader" in msg:
        return "no reader knows this file's format"
    return msg.rstrip(".")


def check_tiles(spec, path: str) -> None:
    """FormatError for tiles absurdly larger than the image (OpenImageIO allocates a buffer of one
    tile before it reads any: 64 x 2**20 texels took seconds and a GiB). Allowed: up to 4 times
    the image's texels, and always up to 1024 x 1024."""
    from ..errors import FormatError

    tile_width, tile_height = int(spec.tile_width), int(spec.tile_height)
    tile = tile_width * tile_height * max(int(spec.tile_depth), 1)
    if tile > max(4 * int(spec.width) * int(spec.height), 1 << 20):
        raise FormatError(
            f"tiles of {tile_width} x {tile_height} texels for a {spec.width} x {spec.height} image",
            path=path,
            fix="the header is damaged: write or export the file again",
        )


def check_size(width: int, height: int, path: str, texels_before: int = 0) -> None:
    """InputError for a zero or absurd image size (see MAX_INPUT_TEXELS)."""
    if width < 1 or height < 1:
        raise InputError(
            f"image has zero size ({width} x {height})", path=path, fix="the file is empty or broken; export it again"
        )
    total = texels_before + width * height
    if total > MAX_INPUT_TEXELS:
        raise InputError(
            f"image of {width} x {height} texels is larger than the limit of {MAX_INPUT_TEXELS} texels",
            path=path,
            fix="downsample it first (e.g. oiiotool --resize)",
        )


def read_image(path: str | os.PathLike, texels_before: int = 0) -> Image:
    """Read ``path`` into an :class:`Image` (see the module docstring for the policy).

    texels_before : texels already read for the same input (the other files of a ``faces``
        pattern), counted against MAX_INPUT_TEXELS.
    Raises InputError: missing, unreadable or truncated file, zero or absurd size, 2 channels.
    """
    path = os.fspath(path)
    if pfm.is_pfm(check_file(path)):
        return _read_pfm(path, texels_before)
    inp, spec = _open_oiio(path)
    try:
        file_format = inp.format_name()
        width, height, nch = int(spec.width), int(spec.height), int(spec.nchannels)
        check_size(width, height, path, texels_before)
        names = tuple(spec.channelnames)
        channels = _pick_channels(names, nch, path)
        pixel_type = str(spec.format)
        metadata = {
            **_layout_metadata(spec, file_format),
            "miplevels": mip_level_count(inp),
            "subimages": max(spec.get_int_attribute("oiio:subimages", 1), 1),
            "channels": names,
            "pixel_type": pixel_type,
        }
        colorspace = spec.get_string_attribute("oiio:ColorSpace").lower()
        integer = spec.format.basetype not in (_oiio().FLOAT, _oiio().HALF, _oiio().DOUBLE)
        srgb = integer and (file_format in _SRGB_FORMATS or "srgb" in colorspace)
        if integer and file_format == "dds":
            _refuse_scaled_cubebake_dds(path)
        metadata["srgb_decoded"] = bool(srgb)
        data = inp.read_image(0, 0, 0, nch, "float")
        if data is None or inp.has_error:
            msg = oiio_error(inp) or oiio_error(_oiio()) or "read failed"
            raise InputError(
                f"cannot read the pixels, the file is truncated or damaged ({_short(msg, path)})",
                path=path,
                fix="export or download the file again",
            )
    finally:
        inp.close()
    data = np.asarray(data, dtype=np.float32).reshape(height, width, nch)
    return _image(data, channels, srgb, path, file_format, metadata)


@dataclass(frozen=True)
class Header:
    """What an image file's header says, without its pixels: ``width``, ``height``, ``channels``,
    ``file_format`` and the ``metadata`` layout detection reads (the keys of :class:`Image`'s
    that come from the header: envmap, textureformat, dds_cube)."""

    width: int
    height: int
    channels: int
    file_format: str
    metadata: dict


def read_header(path: str | os.PathLike) -> Header:
    """The header of ``path`` (opened and closed again; no pixel is read). Raises InputError as
    :func:`read_image` does for a missing, unreadable or absurdly large file."""
    path = os.fspath(path)
    if pfm.is_pfm(check_file(path)):
        with open(path, "rb") as fh:
            header = pfm.read_header(fh, path)
        check_size(header.width, header.height, path)
        return Header(
            header.width,
            header.height,
            header.channels,
            "pnm",
            {"envmap": None, "textureformat": None, "dds_cube": False},
        )
    inp, spec = _open_oiio(path)
    try:
        file_format = inp.format_name()
        width, height = int(spec.width), int(spec.height)
        check_size(width, height, path)
        return Header(width, height, int(spec.nchannels), file_format, _layout_metadata(spec, file_format))
    finally:
        inp.close()


def _layout_metadata(spec, file_format: str) -> dict:
    """envmap ("cube", "latlong" or None), textureformat and dds_cube of an OpenImageIO spec."""
    # typed getters: a header attribute of an unknown type comes back as a uint8 array
    textureformat = spec.get_string_attribute("textureformat")
    if textureformat.startswith("CubeFace"):
        envmap = "cube"
    elif textureformat.startswith("LatLong"):
        envmap = "latlong"
    else:
        envmap = None
    return {
        "envmap": envmap,
        "textureformat": textureformat or None,
        "dds_cube": file_format == "dds" and bool(spec.get_string_attribute("dds:CubeMapSides")),
    }


def mip_level_count(inp) -> int:
    """The MIP levels of subimage 0 of the open ImageInput ``inp``, which is left at level 0.

    Counted by seeking: OpenImageIO 3.2 also reports them as ``oiio:miplevels``, 3.1 does not
    (docs/dependencies.md); seeking past the last level fails without an error in both. At most
    the levels of a w x h image rounding sizes up, (max(w, h) - 1).bit_length() + 1 (no fewer
    than rounding down): OpenImageIO's DDS reader lets one seek to every level a corrupt header
    claims (2**31 of them).
    """
    spec = inp.spec()
    most = (max(int(spec.width), int(spec.height), 1) - 1).bit_length() + 1
    count = 1
    while count < most and inp.seek_subimage(0, count):
        count += 1
    inp.seek_subimage(0, 0)
    return count


def _read_pfm(path: str, texels_before: int) -> Image:
    """A PFM through cubebake's own reader (:mod:`cubebake.io.pfm`), with the same policy and
    metadata keys as the formats OpenImageIO reads (file_format "pnm", OpenImageIO's name)."""
    with open(path, "rb") as fh:
        header = pfm.read_header(fh, path)
        check_size(header.width, header.height, path, texels_before)
        data = pfm.read_pixels(fh, header, path)
    names = ("R", "G", "B") if header.channels == 3 else ("Y",)
    metadata = {
        "envmap": None,
        "textureformat": None,
        "dds_cube": False,
        "miplevels": 1,
        "subimages": 1,
        "channels": names,
        "pixel_type": "float",
        "srgb_decoded": False,
    }
    return _image(data, _pick_channels(names, header.channels, path), False, path, "pnm", metadata)


def _image(
    data: np.ndarray, channels: tuple[int, ...], srgb: bool, path: str, file_format: str, metadata: dict
) -> Image:
    """The RGB Image of decoded pixels ``data`` (H, W, C) float32, top row first."""
    if len(channels) == 1:
        rgb = np.repeat(data[:, :, channels[0] : channels[0] + 1], 3, axis=2)
    elif data.shape[2] == 3 and channels == (0, 1, 2):
        rgb = data if data.flags.writeable else data.copy()  # already RGB (fresh from the reader)
    else:
        rgb = data[:, :, list(channels)]
    if srgb:
        rgb = srgb_to_linear(rgb).astype(np.float32)
    rgb = np.ascontiguousarray(rgb, dtype=np.float32)
    replaced = replace_bad_texels(rgb, path)
    return Image(pixels=rgb, path=path, file_format=file_format, metadata=metadata, replaced=replaced)


def _pick_channels(names: tuple[str, ...], nch: int, path: str) -> tuple[int, ...]:
    if nch == 1:
        return (0,)
    if nch == 2:
        raise InputError(
            f"image has 2 channels ({', '.join(names)}), cubebake needs grey, RGB or RGBA",
            path=path,
            fix="save it with 1, 3 or 4 channels",
        )
    if nch in (3, 4):
        return (0, 1, 2)
    upper = [n.upper() for n in names]
    if all(c in upper for c in ("R", "G", "B")):
        return tuple(upper.index(c) for c in ("R", "G", "B"))
    raise InputError(
        f"image has {nch} channels ({', '.join(names)}) and none named R, G, B", path=path, fix="save it as RGB or RGBA"
    )


def replace_bad_texels(rgb: np.ndarray, path: str) -> int:
    """Set texels with any NaN, Inf or negative channel to 0 in place; warn with the count.

    rgb : ndarray (..., 3) float32, modified in place. Returns the number of texels replaced.
    """
    if rgb.size == 0:
        return 0
    low, high = rgb.min(), rgb.max()  # NaN propagates to both; so the test below is exact
    if low >= 0.0 and high < np.inf:
        return 0
    bad = ~np.all(np.isfinite(rgb) & (rgb >= 0.0), axis=-1)
    count = int(np.count_nonzero(bad))
    if count:
        rgb[bad] = 0.0
        warnings.warn(
            f"{path}: {count} texel(s) with NaN, infinite or negative values were set to 0 (black), and "
            "the bake used them so; if they should have a colour, fix them where the map was made and "
            "export it again",
            ReplacedTexelsWarning,
            stacklevel=3,
        )
    return count


def read_dds_cube(path: str | os.PathLike):
    """A DDS cube map that OpenImageIO cannot read (DX10 R16G16B16A16_FLOAT, R32G32B32A32_FLOAT,
    R9G9B9E5_SHAREDEXP: what cubebake and other bakers write), through cubebake's own reader.

    Returns the :class:`~cubebake.io.texfile.TextureFile` (its level 0 holds the faces in the
    face table order: DDS stores +X -X +Y -Y +Z -Z exactly as the table; the caller decodes it,
    :func:`cubebake.encode.decode_level`), or None when ``path`` is not a DDS file. InputError
    when the DDS is a cube of a format that needs a range R (8-bit and 10-bit UNORM: OpenImageIO
    reads the plain ones) or of the R8 MIP-level cube.
    """
    from .dds import read_dds

    path = os.fspath(path)
    with open(path, "rb") as fh:
        if fh.read(4) != b"DDS ":
            return None
    tex = read_dds(path)  # FormatError (an InputError) when broken or not a cube map
    _refuse_scaled_cubebake_dds(path)
    if tex.encoding == "r8":
        raise InputError(
            "is a MIP-level cube (R8), not an environment map", path=path, fix="bake from the specular .dds or the .exr"
        )
    if tex.spec.scaled:
        raise InputError(
            f"stores {tex.spec.name} texels scaled by a range R that the file does not record",
            path=path,
            fix="bake from the .exr, or a float (rgba16f, rgba32f, rgb9e5) DDS",
        )
    return tex


def _refuse_scaled_cubebake_dds(path: str) -> None:
    """InputError when a cubebake sidecar beside ``path`` says the DDS holds a scaled encoding
    (c / R with gamma 2.2, sRGB or RGBM): read as linear UNORM it would be silently wrong.

    The sidecar is read by :func:`cubebake.io.sidecar.find_output_entry`: a broken one is an
    InputError naming it (not a FormatError, which the DDS fallback of layouts.load_envmap takes
    for "not a DDS cube this reader knows"); a JSON file that is no cubebake sidecar is ignored.
    """
    from ..errors import FormatError
    from ..settings import SCALED_ENCODINGS
    from .sidecar import find_output_entry

    try:
        entry, sidecar, _notes = find_output_entry(path)
    except FormatError as exc:
        raise InputError(exc.problem, path=exc.path, fix=exc.fix) from None
    if entry is not None and (entry["encoding"] in SCALED_ENCODINGS or entry.get("role") == "miplevel"):
        raise InputError(
            f"is a cubebake {entry['encoding']} output ({entry.get('role')}; "
            f"{sidecar.name} says so), not linear radiance",
            path=path,
            fix="bake from the .exr of that bake, or from an rgba16f / rgba32f / rgb9e5 DDS",
        )
