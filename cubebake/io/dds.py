"""DDS cube maps: writer (DX10 or legacy header) and a strict reader.

Layout (Microsoft, "DDS" programming guide: DDS_HEADER, DDS_PIXELFORMAT, DDS_HEADER_DXT10):

    "DDS "  magic, 4 bytes
    DDS_HEADER (124 bytes): dwSize = 124, dwFlags, dwHeight, dwWidth, dwPitchOrLinearSize, dwDepth,
        dwMipMapCount, dwReserved1[11], DDS_PIXELFORMAT (32 bytes: dwSize = 32, dwFlags, dwFourCC,
        dwRGBBitCount, dwR/G/B/ABitMask), dwCaps, dwCaps2, dwCaps3, dwCaps4, dwReserved2
    DDS_HEADER_DXT10 (20 bytes, when dwFourCC = "DX10"): dxgiFormat, resourceDimension (3 =
        TEXTURE2D), miscFlag (0x4 = DDS_RESOURCE_MISC_TEXTURECUBE), arraySize (number of cubes = 1),
        miscFlags2 (alpha mode)
    data: for each face +X -X +Y -Y +Z -Z, each of its levels, largest first, rows tightly packed.

Our files set DDSD_CAPS | DDSD_HEIGHT | DDSD_WIDTH | DDSD_PITCH | DDSD_PIXELFORMAT |
DDSD_MIPMAPCOUNT, pitch = width x bytes per texel; for the block-compressed BC6H_UF16 (95)
DDSD_LINEARSIZE instead of DDSD_PITCH, with dwPitchOrLinearSize the bytes of level 0's face,
max(1, ceil(width / 4)) x max(1, ceil(height / 4)) x 16, and each level's face stored as its
ceil(n / 4) x ceil(n / 4) blocks, row by row ("Programming guide for DDS": pitch and linear size
of block-compressed formats). DDSCAPS_COMPLEX | DDSCAPS_TEXTURE (plus
DDSCAPS_MIPMAP when there is more than one level, as DirectXTex does) and DDSCAPS2_CUBEMAP with
all six face bits. The DX10 alpha mode is DDS_ALPHA_MODE_CUSTOM (4) for the formats whose alpha is
not opacity (MIP level, RGBM multiplier) and UNKNOWN (0) for formats without alpha.

The legacy (pre-DX10) header, for old readers and OpenImageIO, exists for R8G8B8A8_UNORM (rgba8 and
rgbm: DDPF_RGB | DDPF_ALPHAPIXELS, 32 bits, masks R 0xff, G 0xff00, B 0xff0000, A 0xff000000) and
R8_UNORM (the MIP-level cube: DDPF_LUMINANCE, 8 bits, mask 0xff). Legacy headers cannot say
sRGB, 10-bit, float or shared exponent formats.
"""

from __future__ import annotations

import os
import struct

import numpy as np

from ..encode import ALL_SPECS
from ..errors import FormatError, SettingsError
from ..settings import DDS_LEGACY_ENCODINGS, level_sizes
from .atomic import write_bytes_atomic
from .texfile import DDS_MAGIC, MAX_DIMENSION, TextureFile, check_levels, parse_strictly

MAGIC = DDS_MAGIC
HEADER_SIZE = 124
PIXELFORMAT_SIZE = 32
DX10_SIZE = 20

DDSD_CAPS, DDSD_HEIGHT, DDSD_WIDTH, DDSD_PITCH = 0x1, 0x2, 0x4, 0x8
DDSD_PIXELFORMAT, DDSD_MIPMAPCOUNT, DDSD_LINEARSIZE, DDSD_DEPTH = 0x1000, 0x20000, 0x80000, 0x800000
DDPF_ALPHAPIXELS, DDPF_FOURCC, DDPF_RGB, DDPF_LUMINANCE = 0x1, 0x4, 0x40, 0x20000
DDSCAPS_COMPLEX, DDSCAPS_TEXTURE, DDSCAPS_MIPMAP = 0x8, 0x1000, 0x400000
DDSCAPS2_CUBEMAP, DDSCAPS2_VOLUME = 0x200, 0x200000
DDSCAPS2_CUBEMAP_ALLFACES = 0xFC00  # +X 0x400, -X 0x800, +Y 0x1000, -Y 0x2000, +Z 0x4000, -Z 0x8000
D3D10_RESOURCE_DIMENSION_TEXTURE2D = 3
DDS_RESOURCE_MISC_TEXTURECUBE = 0x4
DDS_ALPHA_MODE_UNKNOWN, DDS_ALPHA_MODE_CUSTOM = 0, 4

_LEGACY_RGBA8 = (DDPF_RGB | DDPF_ALPHAPIXELS, 32, 0x000000FF, 0x0000FF00, 0x00FF0000, 0xFF000000)
_LEGACY_R8 = (DDPF_LUMINANCE, 8, 0xFF, 0, 0, 0)
LEGACY_ENCODINGS = DDS_LEGACY_ENCODINGS + ("r8",)  # and the R8 MIP-level cube

# DXGI format -> the encoding a reader reports (R8G8B8A8_UNORM is rgba8 or rgbm; see TextureFile)
_BY_DXGI = {}
for _spec in ALL_SPECS.values():
    _BY_DXGI.setdefault(_spec.dxgi_format, _spec.name)


def dds_bytes(levels, encoding: str, legacy: bool = False, face_size: int | None = None) -> bytes:
    """The bytes of a DDS cube map (see the module docstring); see :func:`write_dds`."""
    spec, n0 = check_levels(levels, encoding, face_size)
    count = len(levels)
    if legacy and encoding not in LEGACY_ENCODINGS:
        raise SettingsError(
            f"the legacy DDS header cannot describe the {encoding} encoding",
            fix="drop --dds-legacy or use --encoding rgba8 or rgbm",
        )
    flags = DDSD_CAPS | DDSD_HEIGHT | DDSD_WIDTH | DDSD_PIXELFORMAT | DDSD_MIPMAPCOUNT
    if spec.block > 1:
        flags |= DDSD_LINEARSIZE
        pitch = levels[0][0].size  # level 0's face: its blocks' bytes
    else:
        flags |= DDSD_PITCH
        pitch = n0 * spec.bytes_per_texel
    if legacy:
        pf_flags, bits, rmask, gmask, bmask, amask = _LEGACY_R8 if encoding == "r8" else _LEGACY_RGBA8
        pixelformat = struct.pack(
            "<II4sIIIII", PIXELFORMAT_SIZE, pf_flags, b"\0\0\0\0", bits, rmask, gmask, bmask, amask
        )
    else:
        pixelformat = struct.pack("<II4sIIIII", PIXELFORMAT_SIZE, DDPF_FOURCC, b"DX10", 0, 0, 0, 0, 0)
    caps = DDSCAPS_COMPLEX | DDSCAPS_TEXTURE | (DDSCAPS_MIPMAP if count > 1 else 0)
    faces = levels[0].shape[0]  # 6: a cube map; 1: a 2-D texture (the octahedral chain)
    caps2 = DDSCAPS2_CUBEMAP | DDSCAPS2_CUBEMAP_ALLFACES if faces == 6 else 0
    header = (
        struct.pack("<7I44x", HEADER_SIZE, flags, n0, n0, pitch, 0, count)
        + pixelformat
        + struct.pack("<5I", caps, caps2, 0, 0, 0)
    )
    parts = [MAGIC, header]
    if not legacy:
        alpha_mode = DDS_ALPHA_MODE_UNKNOWN if spec.alpha == "none" else DDS_ALPHA_MODE_CUSTOM
        parts.append(
            struct.pack(
                "<5I",
                spec.dxgi_format,
                D3D10_RESOURCE_DIMENSION_TEXTURE2D,
                DDS_RESOURCE_MISC_TEXTURECUBE if faces == 6 else 0,
                1,
                alpha_mode,
            )
        )
    for f in range(faces):
        for level in levels:
            parts.append(memoryview(np.ascontiguousarray(level[f])).cast("B"))  # joined once, not copied twice
    return b"".join(parts)


def write_dds(
    path: str | os.PathLike, levels, encoding: str, legacy: bool = False, face_size: int | None = None
) -> None:
    """Write a DDS cube map (or a square 2-D texture) atomically.

    levels : M arrays (6, n_m, n_m, B) uint8 of encoded texels (encode.encode_level), largest
        first; for bc6h M arrays (6, b_m, b_m, 16) of blocks; (1, n_m, n_m, B) for a 2-D texture
        (no cube flags, the octahedral chain).
    encoding : one of settings.ENCODINGS, settings.BLOCK_ENCODINGS or "r8" (the DXGI format).
    legacy : write the pre-DX10 header (rgba8, rgbm and r8 only; SettingsError otherwise).
    face_size : n of level 0; needed for a block format whose faces are not a multiple of 4
        (else 4 x the blocks of level 0).
    """
    write_bytes_atomic(path, dds_bytes(levels, encoding, legacy, face_size))


# -- 2-D textures of two float channels (the split-sum tables of cubebake.envbrdf) ---------------

DXGI_FORMAT_R16G16_FLOAT, DXGI_FORMAT_R32G32_FLOAT = 34, 16
TABLE_DXGI = {16: DXGI_FORMAT_R16G16_FLOAT, 32: DXGI_FORMAT_R32G32_FLOAT}
"""DXGI format of a two-channel float texture by bits per channel."""


def dds_2d_bytes(image, bits: int = 16) -> bytes:
    """The bytes of a single-level 2-D DDS of two float channels (R, G), DX10 header.

    image : (H, W, 2) float array, row 0 first in the file; bits : 16 (DXGI_FORMAT_R16G16_FLOAT,
        half) or 32 (DXGI_FORMAT_R32G32_FLOAT). The header is the cube's without the cube bits:
        DDSD_CAPS | HEIGHT | WIDTH | PITCH | PIXELFORMAT | MIPMAPCOUNT (1), DDSCAPS_TEXTURE, caps2
        0, DX10 TEXTURE2D with miscFlag 0, arraySize 1 and alpha mode UNKNOWN (no alpha).
    """
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 2 or min(image.shape[:2]) < 1 or bits not in TABLE_DXGI:
        raise ValueError(f"a two-channel 2-D DDS needs an (H, W, 2) image and 16 or 32 bits, got {image.shape}, {bits}")
    height, width = image.shape[:2]
    texels = np.ascontiguousarray(image, dtype="<f2" if bits == 16 else "<f4")
    flags = DDSD_CAPS | DDSD_HEIGHT | DDSD_WIDTH | DDSD_PITCH | DDSD_PIXELFORMAT | DDSD_MIPMAPCOUNT
    pixelformat = struct.pack("<II4sIIIII", PIXELFORMAT_SIZE, DDPF_FOURCC, b"DX10", 0, 0, 0, 0, 0)
    header = (
        struct.pack("<7I44x", HEADER_SIZE, flags, height, width, width * texels.itemsize * 2, 0, 1)
        + pixelformat
        + struct.pack("<5I", DDSCAPS_TEXTURE, 0, 0, 0, 0)
    )
    dx10 = struct.pack("<5I", TABLE_DXGI[bits], D3D10_RESOURCE_DIMENSION_TEXTURE2D, 0, 1, DDS_ALPHA_MODE_UNKNOWN)
    return MAGIC + header + dx10 + texels.tobytes()


def write_dds_2d(path: str | os.PathLike, image, bits: int = 16) -> None:
    """Write :func:`dds_2d_bytes` atomically."""
    write_bytes_atomic(path, dds_2d_bytes(image, bits))


def read_dds(path: str | os.PathLike) -> TextureFile:
    """Read a DDS cube map written by cubebake (or any uncompressed cube in our formats), strictly.

    Every inconsistency (magic, sizes, flags, format, DX10 fields, mip count, file size) raises FormatError
    with a one-line message naming the file.
    """
    return parse_strictly(path, "DDS", _parse)


def _fail(path: str, problem: str) -> FormatError:
    return FormatError(problem, path=path, fix="write the file again (it is broken or not a cubebake DDS)")


def _parse(data: bytes, path: str) -> TextureFile:
    if len(data) < 4 or data[:4] != MAGIC:
        raise _fail(path, "not a DDS file (the first four bytes are not 'DDS ')")
    if len(data) < 4 + HEADER_SIZE:
        raise _fail(path, f"DDS file is truncated: {len(data)} bytes, the header alone needs {4 + HEADER_SIZE}")
    size, flags, height, width, pitch, depth, count = struct.unpack_from("<7I", data, 4)
    pf_size, pf_flags, fourcc, bits, rmask, gmask, bmask, amask = struct.unpack_from("<II4sIIIII", data, 4 + 72)
    caps, caps2 = struct.unpack_from("<II", data, 4 + 104)
    if size != HEADER_SIZE:
        raise _fail(path, f"DDS header size is {size}, not {HEADER_SIZE}")
    if pf_size != PIXELFORMAT_SIZE:
        raise _fail(path, f"DDS pixel format size is {pf_size}, not {PIXELFORMAT_SIZE}")
    required = DDSD_CAPS | DDSD_HEIGHT | DDSD_WIDTH | DDSD_PIXELFORMAT
    if flags & required != required:
        raise _fail(path, f"DDS header flags 0x{flags:x} lack CAPS, HEIGHT, WIDTH or PIXELFORMAT")
    if not 1 <= width <= MAX_DIMENSION or height != width:
        raise _fail(path, f"DDS faces are {width} x {height}; a cube map needs square faces of 1 .. {MAX_DIMENSION}")
    if caps2 & DDSCAPS2_VOLUME or flags & DDSD_DEPTH:
        raise _fail(path, "DDS file is a volume texture, not a cube map")
    if not caps2 & DDSCAPS2_CUBEMAP:
        raise _fail(path, "DDS file is not a cube map (DDSCAPS2_CUBEMAP is not set)")
    if caps2 & DDSCAPS2_CUBEMAP_ALLFACES != DDSCAPS2_CUBEMAP_ALLFACES:
        raise _fail(path, f"DDS cube map lacks faces (caps2 0x{caps2:x}); only complete cubes are supported")
    if not caps & DDSCAPS_TEXTURE:
        raise _fail(path, "DDS caps lack DDSCAPS_TEXTURE")
    if flags & DDSD_MIPMAPCOUNT:
        count = max(count, 1)
    else:
        count = 1
    if count > width.bit_length():
        raise _fail(path, f"DDS mip count {count} is more than a {width}-texel face has ({width.bit_length()})")

    offset = 4 + HEADER_SIZE
    legacy = not (pf_flags & DDPF_FOURCC)
    if not legacy:
        if fourcc != b"DX10":
            raise _fail(path, f"unsupported DDS FourCC {fourcc!r} (only uncompressed DX10 formats are read)")
        if len(data) < offset + DX10_SIZE:
            raise _fail(path, "DDS file is truncated inside its DX10 header")
        dxgi, dimension, misc, array_size, alpha_mode = struct.unpack_from("<5I", data, offset)
        offset += DX10_SIZE
        encoding = _BY_DXGI.get(dxgi)
        if encoding is None:
            raise _fail(path, f"unsupported DXGI format {dxgi}")
        if dimension != D3D10_RESOURCE_DIMENSION_TEXTURE2D:
            raise _fail(path, f"DX10 resource dimension is {dimension}, a cube map needs 3 (TEXTURE2D)")
        if not misc & DDS_RESOURCE_MISC_TEXTURECUBE:
            raise _fail(path, "DX10 header lacks DDS_RESOURCE_MISC_TEXTURECUBE although caps2 says cube map")
        if array_size != 1:
            raise _fail(path, f"DX10 array size is {array_size}; only a single cube (1) is supported")
        if alpha_mode > DDS_ALPHA_MODE_CUSTOM:
            raise _fail(
                path, f"DX10 alpha mode (miscFlags2) is {alpha_mode}; the known modes are 0 .. {DDS_ALPHA_MODE_CUSTOM}"
            )
    else:
        key = (pf_flags & (DDPF_RGB | DDPF_ALPHAPIXELS | DDPF_LUMINANCE), bits, rmask, gmask, bmask, amask)
        if key == _LEGACY_RGBA8:
            encoding = "rgba8"
        elif key == _LEGACY_R8:
            encoding = "r8"
        else:
            raise _fail(
                path,
                f"unsupported legacy DDS pixel format (flags 0x{pf_flags:x}, {bits} bits, masks "
                f"0x{rmask:x} 0x{gmask:x} 0x{bmask:x} 0x{amask:x})",
            )
        dxgi = ALL_SPECS[encoding].dxgi_format
    spec = ALL_SPECS[encoding]
    bpt = spec.bytes_per_texel
    if spec.block > 1:
        linear = spec.level_shape(width)[1] ** 2 * spec.block_bytes
        if flags & DDSD_PITCH or (flags & DDSD_LINEARSIZE and pitch != linear):
            raise _fail(
                path,
                f"DDS pitch or linear size is {pitch} (flags 0x{flags:x}); a {width}-texel face of "
                f"{spec.dxgi_name} has the linear size {linear}",
            )
    elif flags & DDSD_PITCH and pitch != width * bpt:
        raise _fail(path, f"DDS pitch is {pitch}, a {width}-texel row of {bpt}-byte texels is {width * bpt}")

    sizes = level_sizes(width, count)
    shapes = [spec.level_shape(n) for n in sizes]
    face_bytes = [shape[1] * shape[2] * shape[3] for shape in shapes]
    expected = offset + 6 * sum(face_bytes)
    if len(data) < expected:
        raise _fail(path, f"DDS file is truncated: {len(data)} bytes, header and {count} levels need {expected}")
    if len(data) > expected:
        raise _fail(path, f"DDS file has {len(data) - expected} bytes after the last level")
    levels = [np.empty(shape, dtype=np.uint8) for shape in shapes]
    pos = offset
    for f in range(6):
        for m, shape in enumerate(shapes):
            levels[m][f] = np.frombuffer(data, dtype=np.uint8, count=face_bytes[m], offset=pos).reshape(shape[1:])
            pos += face_bytes[m]
    return TextureFile(
        path=path,
        container="dds",
        encoding=encoding,
        dxgi_format=dxgi,
        vk_format=spec.vk_format,
        face_size=width,
        mip_count=count,
        is_cube=True,
        levels=levels,
        key_values={},
        legacy=legacy,
    )
