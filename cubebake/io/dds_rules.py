"""The rules of a valid DDS file, checked from its bytes alone: :func:`check_dds`.

What Microsoft's DirectXTex (DirectXTexDDS.cpp: ``DecodeDDSHeader`` reading, ``_EncodeDDSHeader``
writing) accepts and writes, and what the DDS programming guide (learn.microsoft.com: "DDS_HEADER
structure", "DDS_PIXELFORMAT structure", "DDS_HEADER_DXT10 structure", "Programming Guide for DDS")
requires. Facts only: no code is shared with either. Rule ids are this module's own (``DDS-0xx``);
docs/container-rules.md gives each with its source.

The size of every format cubebake writes (and of the common DXGI formats) is tabled in
:data:`DXGI_SIZES`; a format outside it gets a warning (DDS-C01) and no size checks.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from .ktx2_rules import Finding, Rule

MAGIC = b"DDS "
HEADER_SIZE = 124
PIXELFORMAT_SIZE = 32
DX10_SIZE = 20

DDSD_CAPS, DDSD_HEIGHT, DDSD_WIDTH, DDSD_PITCH = 0x1, 0x2, 0x4, 0x8
DDSD_PIXELFORMAT, DDSD_MIPMAPCOUNT, DDSD_LINEARSIZE, DDSD_DEPTH = 0x1000, 0x20000, 0x80000, 0x800000
DDSD_REQUIRED = DDSD_CAPS | DDSD_HEIGHT | DDSD_WIDTH | DDSD_PIXELFORMAT
DDPF_ALPHAPIXELS, DDPF_FOURCC, DDPF_RGB, DDPF_LUMINANCE = 0x1, 0x4, 0x40, 0x20000
DDSCAPS_COMPLEX, DDSCAPS_TEXTURE, DDSCAPS_MIPMAP = 0x8, 0x1000, 0x400000
DDSCAPS2_CUBEMAP, DDSCAPS2_VOLUME = 0x200, 0x200000
DDSCAPS2_ALLFACES = 0xFC00  # +X 0x400, -X 0x800, +Y 0x1000, -Y 0x2000, +Z 0x4000, -Z 0x8000
DIMENSION_TEXTURE1D, DIMENSION_TEXTURE2D, DIMENSION_TEXTURE3D = 2, 3, 4
MISC_TEXTURECUBE = 0x4
ALPHA_MODE_MASK, ALPHA_MODE_LAST = 0x7, 4  # UNKNOWN, STRAIGHT, PREMULTIPLIED, OPAQUE, CUSTOM
MAX_TEXTURE2D, MAX_TEXTURECUBE, MAX_MIPS, MAX_ARRAY = 16384, 16384, 15, 2048  # Direct3D 11/12 required limits
DXGI_LAST = 191  # DirectXTex IsValid: 1 .. 191
DXGI_PALETTIZED = (111, 112, 113, 114)  # AI44, IA44, P8, A8P8: DirectXTex refuses them in DX10 files


@dataclass(frozen=True)
class DxgiSize:
    """bits : bits per texel (uncompressed) or 0; block_bytes : bytes per 4x4 block (BC formats) or 0."""

    bits: int = 0
    block_bytes: int = 0

    @property
    def compressed(self) -> bool:
        return self.block_bytes > 0


def _sizes() -> dict[int, DxgiSize]:
    """DXGI_FORMAT -> size, from the DXGI_FORMAT enumeration (Microsoft, "DXGI_FORMAT enumeration")."""
    out = {}
    for first, last, bits in (
        (1, 4, 128),
        (5, 8, 96),
        (9, 18, 64),
        (19, 22, 64),
        (23, 47, 32),
        (48, 59, 16),
        (60, 65, 8),
        (67, 67, 32),
        (85, 86, 16),
        (87, 93, 32),
        (115, 115, 16),
    ):
        for fmt in range(first, last + 1):
            out[fmt] = DxgiSize(bits=bits)
    for first, last, nbytes in ((70, 72, 8), (73, 78, 16), (79, 81, 8), (82, 84, 16), (94, 99, 16)):
        for fmt in range(first, last + 1):
            out[fmt] = DxgiSize(block_bytes=nbytes)
    return out


DXGI_SIZES: dict[int, DxgiSize] = _sizes()
# Legacy (pre-DX10) pixel formats this checker knows: (flags, bits, R, G, B, A masks) -> DXGI format
LEGACY_FORMATS = {
    (DDPF_RGB | DDPF_ALPHAPIXELS, 32, 0xFF, 0xFF00, 0xFF0000, 0xFF000000): 28,  # A8B8G8R8 = R8G8B8A8_UNORM
    (DDPF_LUMINANCE, 8, 0xFF, 0, 0, 0): 61,  # L8 = R8_UNORM
}
LEGACY_FOURCC = {b"DXT1": 71, b"DXT3": 74, b"DXT5": 77, b"BC4U": 80, b"ATI1": 80, b"BC5U": 83, b"ATI2": 83}

_MS = "Microsoft DDS_HEADER"
_PF = "Microsoft DDS_PIXELFORMAT"
_X = "Microsoft DDS_HEADER_DXT10"
_TEX = "DirectXTex DecodeDDSHeader"
_ENC = "DirectXTex _EncodeDDSHeader"
# fmt: off
RULES: dict[str, Rule] = {
    row[0]: Rule(*row)
    for row in (
        ("DDS-001", "error", "the file starts with the magic 'DDS '", "Microsoft Programming Guide for DDS, File Layout"),
        ("DDS-002", "error", "the file holds the whole header (4 + 124 bytes, + 20 with DX10)", "Microsoft Programming Guide for DDS, File Layout"),
        ("DDS-003", "error", "dwSize is 124", f"{_MS}, dwSize; {_TEX}"),
        ("DDS-004", "error", "ddspf.dwSize is 32", f"{_PF}, dwSize; {_TEX}"),
        ("DDS-005", "error", "dwFlags has DDSD_CAPS, DDSD_HEIGHT, DDSD_WIDTH and DDSD_PIXELFORMAT", f"{_MS}, dwFlags ('required in every .dds file')"),
        ("DDS-006", "error", "dwFlags has DDSD_MIPMAPCOUNT when there is more than one level", f"{_MS}, dwFlags (DDSD_MIPMAPCOUNT: required in a mipmapped texture)"),
        ("DDS-007", "error", "dwFlags has at most one of DDSD_PITCH and DDSD_LINEARSIZE", f"{_MS}, dwPitchOrLinearSize"),
        ("DDS-008", "error", "DDSD_PITCH for uncompressed formats, DDSD_LINEARSIZE for block-compressed ones", f"{_MS}, dwFlags; {_ENC}"),
        ("DDS-009", "error", "dwPitchOrLinearSize is the row pitch ((w * bits + 7) / 8; BC: max(1, (w + 3) / 4) x block bytes) or, with LINEARSIZE, the top level's size", f"Microsoft Programming Guide for DDS, Pitch; {_ENC}"),
        ("DDS-010", "error", "dwWidth and dwHeight are not 0", f"{_MS}, dwHeight, dwWidth"),
        ("DDS-011", "error", "cube map faces are square", "Direct3D cube textures (D3D11_TEXTURECUBE: width = height)"),
        ("DDS-012", "error", "dwCaps has DDSCAPS_TEXTURE", f"{_MS}, dwCaps (DDSCAPS_TEXTURE: required)"),
        ("DDS-013", "error", "dwCaps has DDSCAPS_COMPLEX when the file has more than one surface (mipmaps, cube faces)", f"{_MS}, dwCaps; {_ENC}"),
        ("DDS-014", "error", "dwCaps has DDSCAPS_MIPMAP when there is more than one level", f"{_MS}, dwCaps; {_ENC}"),
        ("DDS-015", "error", "a cube map (DDSCAPS2_CUBEMAP) has all six face bits", f"{_MS}, dwCaps2; {_TEX} ('we require all six faces')"),
        ("DDS-016", "error", "the DX10 header's TEXTURECUBE and dwCaps2's DDSCAPS2_CUBEMAP agree", f"{_ENC} (a cube sets both)"),
        ("DDS-017", "error", "a cube map is not a volume texture (no DDSD_DEPTH, no DDSCAPS2_VOLUME)", f"{_MS}, dwCaps2"),
        ("DDS-018", "error", "dwMipMapCount <= floor(log2(max(width, height))) + 1", f"{_TEX} (CalculateMipLevels)"),
        ("DDS-019", "error", "the DX10 dxgiFormat is a DXGI_FORMAT value (1 .. 191) and not a palettized one", f"{_X}, dxgiFormat; {_TEX}"),
        ("DDS-020", "error", "resourceDimension is TEXTURE1D (2), TEXTURE2D (3) or TEXTURE3D (4)", f"{_X}, resourceDimension; {_TEX}"),
        ("DDS-021", "error", "a cube map's resourceDimension is TEXTURE2D (3)", f"{_X}, miscFlag (TEXTURECUBE: 2-D texture that is a cube)"),
        ("DDS-022", "warning", "arraySize is not 0 (DirectXTex reads 0 as 1; a cube's arraySize counts cubes)", f"{_X}, arraySize; {_TEX}"),
        ("DDS-023", "error", "miscFlags2 is an alpha mode 0 .. 4 (UNKNOWN .. CUSTOM) and no other bits", f"{_X}, miscFlags2"),
        ("DDS-024", "error", "the file is as long as its header and every image of every face and level, exactly", f"Microsoft Programming Guide for DDS, File Layout; {_TEX}"),
        ("DDS-025", "error", "width, height <= 16384, at most 15 levels, at most 2048 array elements", f"{_TEX} (refuses larger files without DDS_FLAGS_ALLOW_LARGE_FILES)"),
        ("DDS-026", "error", "a TEXTURE3D resource has DDSD_DEPTH", f"{_TEX}"),
        ("DDS-C01", "warning", "the pixel format is one this checker knows the size of (else sizes are not checked)", "this checker's format table"),
    )
}
# fmt: on


class _Report:
    def __init__(self):
        self.findings: list[Finding] = []

    def __call__(self, rule: str, message: str) -> None:
        self.findings.append(Finding(rule, RULES[rule].severity, message))


def _row_pitch(size: DxgiSize, width: int) -> int:
    if size.compressed:
        return max(1, (width + 3) // 4) * size.block_bytes
    return (width * size.bits + 7) // 8


def _image_size(size: DxgiSize, width: int, height: int) -> int:
    rows = max(1, (height + 3) // 4) if size.compressed else height
    return _row_pitch(size, width) * rows


def check_dds(data: bytes) -> list[Finding]:
    """Every broken rule of :data:`RULES` in the bytes of a DDS file ([] when it meets them all)."""
    report = _Report()
    data = bytes(data)
    if data[:4] != MAGIC:
        report("DDS-001", f"the first four bytes are {data[:4]!r}, not b'DDS '")
        return report.findings
    if len(data) < 4 + HEADER_SIZE:
        report("DDS-002", f"the file is {len(data)} bytes, the header needs {4 + HEADER_SIZE}")
        return report.findings
    size, flags, height, width, pitch, depth, mip_count = struct.unpack_from("<7I", data, 4)
    pf_size, pf_flags, fourcc, bits, rmask, gmask, bmask, amask = struct.unpack_from("<II4sIIIII", data, 76)
    caps, caps2 = struct.unpack_from("<II", data, 108)
    if size != HEADER_SIZE:
        report("DDS-003", f"dwSize is {size}, not {HEADER_SIZE}")
    if pf_size != PIXELFORMAT_SIZE:
        report("DDS-004", f"ddspf.dwSize is {pf_size}, not {PIXELFORMAT_SIZE}")
    if flags & DDSD_REQUIRED != DDSD_REQUIRED:
        report(
            "DDS-005",
            f"dwFlags 0x{flags:x} lacks 0x{DDSD_REQUIRED & ~flags:x} (CAPS, HEIGHT, WIDTH, PIXELFORMAT are required)",
        )
    levels = max(mip_count, 1) if flags & DDSD_MIPMAPCOUNT else 1
    if mip_count > 1 and not flags & DDSD_MIPMAPCOUNT:
        report("DDS-006", f"dwMipMapCount is {mip_count} but dwFlags lacks DDSD_MIPMAPCOUNT")
        levels = mip_count  # DirectXTex reads dwMipMapCount whatever the flag says
    if width == 0 or height == 0:
        report("DDS-010", f"the image is {width} x {height}")

    # format
    offset = 4 + HEADER_SIZE
    dx10 = bool(pf_flags & DDPF_FOURCC) and fourcc == b"DX10"
    dimension, array_size, misc = DIMENSION_TEXTURE2D, 1, 0
    if dx10:
        if len(data) < offset + DX10_SIZE:
            report("DDS-002", f"the file is {len(data)} bytes, the DX10 header needs {offset + DX10_SIZE}")
            return report.findings
        dxgi, dimension, misc, array_size, misc2 = struct.unpack_from("<5I", data, offset)
        offset += DX10_SIZE
        if not 1 <= dxgi <= DXGI_LAST or dxgi in DXGI_PALETTIZED:
            report("DDS-019", f"dxgiFormat {dxgi} is not a DXGI_FORMAT DirectXTex reads")
        if dimension not in (DIMENSION_TEXTURE1D, DIMENSION_TEXTURE2D, DIMENSION_TEXTURE3D):
            report("DDS-020", f"resourceDimension is {dimension}")
        if array_size == 0:
            report("DDS-022", "arraySize is 0")
        if misc2 & ~ALPHA_MODE_MASK or misc2 & ALPHA_MODE_MASK > ALPHA_MODE_LAST:
            report("DDS-023", f"miscFlags2 is 0x{misc2:x}; the alpha modes are 0 .. {ALPHA_MODE_LAST}")
        if dimension == DIMENSION_TEXTURE3D and not flags & DDSD_DEPTH:
            report("DDS-026", "resourceDimension is TEXTURE3D but dwFlags lacks DDSD_DEPTH")
        format_size = DXGI_SIZES.get(dxgi)
        what = f"DXGI format {dxgi}"
    elif pf_flags & DDPF_FOURCC:
        dxgi = LEGACY_FOURCC.get(fourcc)
        format_size = DXGI_SIZES.get(dxgi) if dxgi else None
        what = f"FourCC {fourcc!r}"
    else:
        key = (pf_flags & (DDPF_RGB | DDPF_ALPHAPIXELS | DDPF_LUMINANCE), bits, rmask, gmask, bmask, amask)
        dxgi = LEGACY_FORMATS.get(key)
        format_size = DXGI_SIZES.get(dxgi) if dxgi else None
        what = f"legacy pixel format (flags 0x{pf_flags:x}, {bits} bits, masks 0x{rmask:x} 0x{gmask:x} 0x{bmask:x} 0x{amask:x})"
    if format_size is None:
        report("DDS-C01", f"{what}: pitch and file size are not checked")

    # cube map, volume, array
    cube_caps = bool(caps2 & DDSCAPS2_CUBEMAP)
    cube = bool(misc & MISC_TEXTURECUBE) if dx10 else cube_caps
    if cube_caps and caps2 & DDSCAPS2_ALLFACES != DDSCAPS2_ALLFACES:
        report("DDS-015", f"dwCaps2 0x{caps2:x} marks a cube map without all six faces")
    if dx10 and cube != cube_caps:
        report(
            "DDS-016",
            f"the DX10 miscFlag says {'a' if cube else 'no'} cube map, dwCaps2 says {'a' if cube_caps else 'no'} cube map",
        )
    if (cube or cube_caps) and (flags & DDSD_DEPTH or caps2 & DDSCAPS2_VOLUME):
        report("DDS-017", "a cube map is marked as a volume texture (DDSD_DEPTH or DDSCAPS2_VOLUME)")
    if cube and dx10 and dimension != DIMENSION_TEXTURE2D:
        report("DDS-021", f"a cube map has resourceDimension {dimension}, not TEXTURE2D (3)")
    if (cube or cube_caps) and width != height:
        report("DDS-011", f"cube faces are {width} x {height}")
    volume = (dimension == DIMENSION_TEXTURE3D) if dx10 else bool(flags & DDSD_DEPTH)
    slices = max(depth, 1) if volume else 1
    faces = 6 if cube else 1
    elements = max(array_size, 1) * faces

    # caps
    if not caps & DDSCAPS_TEXTURE:
        report("DDS-012", f"dwCaps 0x{caps:x} lacks DDSCAPS_TEXTURE")
    if (levels > 1 or cube or cube_caps) and not caps & DDSCAPS_COMPLEX:
        report(
            "DDS-013", f"dwCaps 0x{caps:x} lacks DDSCAPS_COMPLEX although the file has {levels} levels x {faces} faces"
        )
    if levels > 1 and not caps & DDSCAPS_MIPMAP:
        report("DDS-014", f"dwCaps 0x{caps:x} lacks DDSCAPS_MIPMAP although there are {levels} levels")

    # levels and limits
    largest = max(width, height, slices if volume else 0, 1)
    if levels > largest.bit_length():
        report("DDS-018", f"dwMipMapCount {levels} is more than the {largest.bit_length()} a {largest}-texel image has")
    limit = MAX_TEXTURECUBE if cube else MAX_TEXTURE2D
    if width > limit or height > limit or levels > MAX_MIPS or max(array_size, 1) > MAX_ARRAY:
        report("DDS-025", f"{width} x {height}, {levels} levels, arraySize {array_size}: beyond Direct3D's limits")

    # pitch / linear size and file size
    if flags & DDSD_PITCH and flags & DDSD_LINEARSIZE:
        report("DDS-007", "dwFlags has both DDSD_PITCH and DDSD_LINEARSIZE")
    if format_size is None:
        return report.findings
    if format_size.compressed and flags & DDSD_PITCH and not flags & DDSD_LINEARSIZE:
        report("DDS-008", "a block-compressed format with DDSD_PITCH; it takes DDSD_LINEARSIZE (the top level's size)")
    elif not format_size.compressed and flags & DDSD_LINEARSIZE and not flags & DDSD_PITCH:
        report("DDS-008", "an uncompressed format with DDSD_LINEARSIZE; it takes DDSD_PITCH (the row pitch)")
    if flags & DDSD_PITCH and not flags & DDSD_LINEARSIZE and not format_size.compressed:
        if pitch != _row_pitch(format_size, width):
            report(
                "DDS-009",
                f"dwPitchOrLinearSize is {pitch}, a {width}-texel row is {_row_pitch(format_size, width)} bytes",
            )
    elif flags & DDSD_LINEARSIZE and not flags & DDSD_PITCH and format_size.compressed:
        if pitch != _image_size(format_size, width, height):
            report(
                "DDS-009",
                f"dwPitchOrLinearSize is {pitch}, the top level is {_image_size(format_size, width, height)} bytes",
            )
    if levels > largest.bit_length():
        return report.findings  # DDS-018 said so; no file size follows from an impossible chain
    chain = sum(
        _image_size(format_size, max(1, width >> m), max(1, height >> m)) * max(1, slices >> m) for m in range(levels)
    )
    expected = offset + elements * chain
    if len(data) != expected:
        problem = "is truncated" if len(data) < expected else f"has {len(data) - expected} bytes too many"
        report(
            "DDS-024", f"the file {problem}: {len(data)} bytes, header and {elements} x {levels} images are {expected}"
        )
    return report.findings
