"""KTX 2.0 cube maps: writer and a strict reader.

Layout (Khronos KTX File Format Specification 2.0, "File Structure"):

    identifier            12 bytes  AB 4B 54 58 20 32 30 BB 0D 0A 1A 0A
    vkFormat, typeSize, pixelWidth, pixelHeight, pixelDepth (0), layerCount (0), faceCount (6),
    levelCount (M), supercompressionScheme (0)                          9 x UInt32
    dfdByteOffset, dfdByteLength, kvdByteOffset, kvdByteLength           4 x UInt32
    sgdByteOffset, sgdByteLength (0, 0)                                  2 x UInt64
    level index: M x (byteOffset, byteLength, uncompressedByteLength)    UInt64 each, level 0 first
    data format descriptor: dfdTotalSize, one basic descriptor block
    key/value data: (keyAndValueByteLength, key NUL value, pad to 4) sorted by key
    mip level array: levels smallest first, each at an offset aligned to lcm(texel size, 4), each
        level the six faces +X -X +Y -Y +Z -Z in order, rows tightly packed.

The data format descriptor is the one the Khronos reference library (libktx ``vk2dfd``,
lib/dfdutils/createdfd.c) builds for the format: model RGBSDA, primaries BT709, transfer LINEAR
(SRGB only for the _SRGB format, whose alpha sample then carries the LINEAR qualifier), one sample
per channel (float formats: FLOAT | SIGNED qualifiers, sampleLower -1.0f, sampleUpper 1.0f; UNORM:
lower 0, upper 2**bits - 1) and the six-sample descriptor of E5B9G9R9 (a 9-bit mantissa with upper
8448 and a 5-bit EXPONENT sample at bit 27 with lower 15 / upper 31 per channel). B10G11R11's
three unsigned float samples (R 11 bits at 0, G 11 at 11, B 10 at 22) carry FLOAT without SIGNED,
sampleLower 0.0f and sampleUpper 1.0f (libktx's UFLOAT). BC6H_UFLOAT_BLOCK
(143, typeSize 1) has libktx's compressed descriptor: model KHR_DF_MODEL_BC6H (133), primaries
BT709, transfer LINEAR, texelBlockDimension 4 x 4 x 1 (stored 3, 3, 0, 0), bytesPlane0 16 and one
128-bit sample of channel BC6H_COLOR (0) with the FLOAT qualifier, sampleLower 0.0f, sampleUpper
1.0f; each level is its six faces' ceil(n / 4) x ceil(n / 4) blocks, aligned to lcm(16, 4). See
the Khronos Data Format Specification 1.3, chapters 5, 10 and 21 (BC6H).

Cube faces are "rd" (top-left origin, s right, t down) as the KTX spec requires for cube maps, and
``KTXorientation`` says so. ``KTXwriter`` names cubebake. A ``cubebake`` key carries the compact
JSON of the sidecar essentials (encoding, range, MIP levels...) that a loader needs to decode.
"""

from __future__ import annotations

import json
import math
import os
import struct

import numpy as np

from .. import __version__
from ..encode import ALL_SPECS, EncodingSpec
from ..errors import FormatError
from ..settings import level_sizes
from .atomic import write_bytes_atomic
from .metadata import MetadataError, about, check_ktx2_key
from .texfile import KTX2_IDENTIFIER, MAX_DIMENSION, TextureFile, check_levels, parse_strictly

IDENTIFIER = KTX2_IDENTIFIER
HEADER_SIZE = 80  # identifier + 9 UInt32 + 4 UInt32 + 2 UInt64
LEVEL_ENTRY = 24
ORIENTATION = "rd"
CUBEBAKE_KEY = "cubebake"

KHR_DF_MODEL_RGBSDA = 1
KHR_DF_MODEL_BC6H = 133
KHR_DF_CHANNEL_BC6H_COLOR = 0
KHR_DF_PRIMARIES_BT709 = 1
KHR_DF_TRANSFER_LINEAR, KHR_DF_TRANSFER_SRGB = 1, 2
KHR_DF_VERSIONNUMBER_1_3 = 2
QUALIFIER_LINEAR, QUALIFIER_EXPONENT, QUALIFIER_SIGNED, QUALIFIER_FLOAT = 0x10, 0x20, 0x40, 0x80
CHANNEL_R, CHANNEL_G, CHANNEL_B, CHANNEL_A = 0, 1, 2, 15
_FLOAT_ONE, _FLOAT_MINUS_ONE, _FLOAT_ZERO = 0x3F800000, 0xBF800000, 0x00000000

_BY_VK = {}
for _spec in ALL_SPECS.values():
    _BY_VK.setdefault(_spec.vk_format, _spec.name)


def _samples(spec: EncodingSpec) -> tuple[int, list[tuple[int, int, int, int, int]]]:
    """(transfer, samples) of libktx's descriptor: samples are (bitOffset, bits, channelType, lower, upper)."""
    name = spec.name
    rgba = (CHANNEL_R, CHANNEL_G, CHANNEL_B, CHANNEL_A)
    if name in ("rgba16f", "rgba32f"):
        bits = 16 if name == "rgba16f" else 32
        return KHR_DF_TRANSFER_LINEAR, [
            (bits * i, bits, ch | QUALIFIER_FLOAT | QUALIFIER_SIGNED, _FLOAT_MINUS_ONE, _FLOAT_ONE)
            for i, ch in enumerate(rgba)
        ]
    if name == "rgb10a2":
        return KHR_DF_TRANSFER_LINEAR, [
            (0, 10, CHANNEL_R, 0, 1023),
            (10, 10, CHANNEL_G, 0, 1023),
            (20, 10, CHANNEL_B, 0, 1023),
            (30, 2, CHANNEL_A, 0, 3),
        ]
    if name in ("rgba8", "rgbm"):
        return KHR_DF_TRANSFER_LINEAR, [(8 * i, 8, ch, 0, 255) for i, ch in enumerate(rgba)]
    if name == "rgba8-srgb":
        return KHR_DF_TRANSFER_SRGB, [
            (8 * i, 8, ch | (QUALIFIER_LINEAR if ch == CHANNEL_A else 0), 0, 255) for i, ch in enumerate(rgba)
        ]
    if name == "rgb9e5":
        out = []
        for i, ch in enumerate((CHANNEL_R, CHANNEL_G, CHANNEL_B)):
            out += [(9 * i, 9, ch, 0, 8448), (27, 5, ch | QUALIFIER_EXPONENT, 15, 31)]
        return KHR_DF_TRANSFER_LINEAR, out
    if name == "r11g11b10f":  # libktx's UFLOAT samples: FLOAT without SIGNED, lower 0.0f, upper 1.0f
        return KHR_DF_TRANSFER_LINEAR, [
            (0, 11, CHANNEL_R | QUALIFIER_FLOAT, _FLOAT_ZERO, _FLOAT_ONE),
            (11, 11, CHANNEL_G | QUALIFIER_FLOAT, _FLOAT_ZERO, _FLOAT_ONE),
            (22, 10, CHANNEL_B | QUALIFIER_FLOAT, _FLOAT_ZERO, _FLOAT_ONE),
        ]
    if name == "r8":
        return KHR_DF_TRANSFER_LINEAR, [(0, 8, CHANNEL_R, 0, 255)]
    if name == "bc6h":
        return KHR_DF_TRANSFER_LINEAR, [(0, 128, KHR_DF_CHANNEL_BC6H_COLOR | QUALIFIER_FLOAT, 0, _FLOAT_ONE)]
    raise AssertionError(name)


def data_format_descriptor(encoding: str) -> bytes:
    """The DFD (dfdTotalSize + one basic block) of the encoding's VkFormat, as libktx builds it."""
    spec = ALL_SPECS[encoding]
    transfer, samples = _samples(spec)
    block_size = 24 + 16 * len(samples)
    model = KHR_DF_MODEL_BC6H if spec.name == "bc6h" else KHR_DF_MODEL_RGBSDA
    edge = spec.block - 1
    words = [
        0,  # vendorId KHRONOS (0) | descriptorType BASICFORMAT (0) << 17
        KHR_DF_VERSIONNUMBER_1_3 | (block_size << 16),
        model | (KHR_DF_PRIMARIES_BT709 << 8) | (transfer << 16),  # flags ALPHA_STRAIGHT = 0
        edge | (edge << 8),  # texelBlockDimension0..3 (stored minus one): 1x1x1x1, or 4x4x1x1
        spec.block_bytes,  # bytesPlane0, bytesPlane1..3 = 0
        0,  # bytesPlane4..7
    ]
    for offset, bits, channel_type, lower, upper in samples:
        words += [offset | ((bits - 1) << 16) | (channel_type << 24), 0, lower, upper]
    return struct.pack(f"<I{len(words)}I", 4 + block_size, *words)


def cubebake_metadata(encoding: str, range_: float, mip_count: int, **extra) -> str:
    """Compact JSON for the ``cubebake`` key: encoding, range, mip_count, transfer, alpha, plus ``extra``.

    Sorted keys, no spaces: deterministic. ``extra`` values must be JSON-ready (e.g. role, levels).
    """
    spec = ALL_SPECS[encoding]
    essentials = {
        "encoding": encoding,
        "range": float(range_),
        "mip_count": int(mip_count),
        "transfer": spec.transfer,
        "alpha": spec.alpha,
        **extra,
    }
    return json.dumps(essentials, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _key_value_data(key_values: dict) -> bytes:
    entries = dict(key_values)
    if entries.setdefault("KTXorientation", ORIENTATION) != ORIENTATION:
        raise ValueError(
            f"cube map faces are stored '{ORIENTATION}'; KTXorientation {entries['KTXorientation']!r} would lie"
        )
    entries.setdefault("KTXwriter", f"cubebake {__version__}")
    out = []
    for key in sorted(entries, key=lambda k: k.encode("utf-8")):  # UTF-8 byte order = code point order
        if not key or "\0" in key:
            raise ValueError(f"invalid KTX2 key {key!r}")
        if key[:3] in ("KTX", "ktx") and key not in ("KTXorientation", "KTXwriter", "KTXwriterScParams"):
            raise ValueError(f"KTX2 key {key!r} is reserved by the KTX specification")
        value = entries[key]
        if isinstance(value, str):
            payload = value.encode("utf-8") + b"\0"
        elif isinstance(value, (bytes, bytearray, memoryview)):
            payload = bytes(value)
        else:
            raise ValueError(f"KTX2 value of {key!r} must be str or bytes, got {type(value).__name__}")
        body = key.encode("utf-8") + b"\0" + payload
        out.append(struct.pack("<I", len(body)) + body + b"\0" * (-len(body) % 4))
    return b"".join(out)


def _align(value: int, alignment: int) -> int:
    return -(-value // alignment) * alignment


def ktx2_bytes(levels, encoding: str, key_values: dict | None = None, face_size: int | None = None) -> bytes:
    """The bytes of a KTX2 cube map (see the module docstring); see :func:`write_ktx2`."""
    spec, n0 = check_levels(levels, encoding, face_size)
    count = len(levels)
    dfd = data_format_descriptor(encoding)
    kvd = _key_value_data(key_values or {})
    dfd_offset = HEADER_SIZE + LEVEL_ENTRY * count
    kvd_offset = dfd_offset + len(dfd)
    alignment = math.lcm(spec.block_bytes, 4)
    position = kvd_offset + len(kvd)
    placed = {}
    for m in reversed(range(count)):  # smallest level first in the file
        position = _align(position, alignment)
        length = levels[m].size
        placed[m] = (position, length)
        position += length
    parts = [
        IDENTIFIER,
        # faceCount 6 for a cube, 1 for a 2-D texture (levels (1, n, n, B): the octahedral chain)
        struct.pack("<9I", spec.vk_format, spec.type_size, n0, n0, 0, 0, levels[0].shape[0], count, 0),
        struct.pack("<4I2Q", dfd_offset, len(dfd), kvd_offset, len(kvd), 0, 0),
    ]
    parts += [struct.pack("<3Q", placed[m][0], placed[m][1], placed[m][1]) for m in range(count)]
    parts += [dfd, kvd]
    cursor = kvd_offset + len(kvd)
    for m in reversed(range(count)):
        offset, length = placed[m]
        parts.append(b"\0" * (offset - cursor))
        parts.append(memoryview(np.ascontiguousarray(levels[m])).cast("B"))  # faces in order, rows packed; no copy
        cursor = offset + length
    return b"".join(parts)


def write_ktx2(
    path: str | os.PathLike, levels, encoding: str, key_values: dict | None = None, face_size: int | None = None
) -> None:
    """Write a KTX2 cube map (or a square 2-D texture) atomically.

    levels : M arrays (6, n_m, n_m, B) uint8 of encoded texels, largest first; (1, n_m, n_m, B)
        for a 2-D texture (faceCount 1, the octahedral chain).
    encoding : one of settings.ENCODINGS or "r8" (chooses vkFormat, typeSize and the DFD).
    key_values : extra metadata, str values (written NUL-terminated UTF-8) or bytes (as is); e.g.
        ``{"cubebake": cubebake_metadata(...)}``. KTXorientation ("rd") and KTXwriter are added.
    face_size : n of level 0; needed for a block format (bc6h, levels of (6, b, b, 16) blocks)
        whose faces are not a multiple of 4.
    """
    write_bytes_atomic(path, ktx2_bytes(levels, encoding, key_values, face_size))


# -- 2-D textures of two float channels (the split-sum tables of cubebake.envbrdf) ---------------

VK_FORMAT_R16G16_SFLOAT, VK_FORMAT_R32G32_SFLOAT = 83, 103
TABLE_VK = {16: VK_FORMAT_R16G16_SFLOAT, 32: VK_FORMAT_R32G32_SFLOAT}
"""vkFormat of a two-channel float texture by bits per channel."""


def table_data_format_descriptor(bits: int) -> bytes:
    """The DFD of VK_FORMAT_R16G16_SFLOAT (bits 16) or R32G32_SFLOAT (32), as libktx's vk2dfd
    builds it: model RGBSDA, BT709, LINEAR, bytesPlane0 = 2 bits / 8, samples R at bit 0 and G at
    bit ``bits``, each FLOAT | SIGNED with sampleLower -1.0f and sampleUpper 1.0f."""
    samples = [(bits * i, bits, ch | QUALIFIER_FLOAT | QUALIFIER_SIGNED) for i, ch in enumerate((CHANNEL_R, CHANNEL_G))]
    block_size = 24 + 16 * len(samples)
    words = [
        0,
        KHR_DF_VERSIONNUMBER_1_3 | (block_size << 16),
        KHR_DF_MODEL_RGBSDA | (KHR_DF_PRIMARIES_BT709 << 8) | (KHR_DF_TRANSFER_LINEAR << 16),
        0,
        2 * bits // 8,
        0,
    ]
    for offset, length, channel_type in samples:
        words += [offset | ((length - 1) << 16) | (channel_type << 24), 0, _FLOAT_MINUS_ONE, _FLOAT_ONE]
    return struct.pack(f"<I{len(words)}I", 4 + block_size, *words)


def ktx2_2d_bytes(image, bits: int = 16, key_values: dict | None = None) -> bytes:
    """The bytes of a single-level 2-D KTX2 of two float channels (R, G), row 0 first.

    image : (H, W, 2) float array; bits : 16 (VK_FORMAT_R16G16_SFLOAT) or 32 (R32G32_SFLOAT).
    pixelWidth W, pixelHeight H, pixelDepth 0, layerCount 0, faceCount 1, levelCount 1;
    KTXorientation "rd" (row 0 at the top, as stored). key_values : as :func:`ktx2_bytes`.
    """
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 2 or min(image.shape[:2]) < 1 or bits not in TABLE_VK:
        raise ValueError(
            f"a two-channel 2-D KTX2 needs an (H, W, 2) image and 16 or 32 bits, got {image.shape}, {bits}"
        )
    height, width = image.shape[:2]
    data = np.ascontiguousarray(image, dtype="<f2" if bits == 16 else "<f4").tobytes()
    dfd = table_data_format_descriptor(bits)
    kvd = _key_value_data(key_values or {})
    dfd_offset = HEADER_SIZE + LEVEL_ENTRY
    kvd_offset = dfd_offset + len(dfd)
    level_offset = _align(kvd_offset + len(kvd), math.lcm(2 * bits // 8, 4))
    return b"".join(
        [
            IDENTIFIER,
            struct.pack("<9I", TABLE_VK[bits], bits // 8, width, height, 0, 0, 1, 1, 0),
            struct.pack("<4I2Q", dfd_offset, len(dfd), kvd_offset, len(kvd), 0, 0),
            struct.pack("<3Q", level_offset, len(data), len(data)),
            dfd,
            kvd,
            b"\0" * (level_offset - kvd_offset - len(kvd)),
            data,
        ]
    )


def write_ktx2_2d(path: str | os.PathLike, image, bits: int = 16, key_values: dict | None = None) -> None:
    """Write :func:`ktx2_2d_bytes` atomically."""
    write_bytes_atomic(path, ktx2_2d_bytes(image, bits, key_values))


# ---------------------------------------------------------------------------------------------
# Reader


def read_ktx2(path: str | os.PathLike) -> TextureFile:
    """Read a KTX2 cube map in one of cubebake's formats, strictly.

    Every inconsistency (identifier, header, index, DFD, key/value data, level index, file size)
    raises FormatError with a one-line message naming the file.
    """
    return parse_strictly(path, "KTX2", _parse)


def _fail(path: str, problem: str) -> FormatError:
    return FormatError(problem, path=path, fix="write the file again (it is broken or not a cubebake KTX2)")


def _parse(data: bytes, path: str) -> TextureFile:
    if len(data) < 12 or data[:12] != IDENTIFIER:
        raise _fail(path, "not a KTX2 file (wrong identifier)")
    if len(data) < HEADER_SIZE:
        raise _fail(path, f"KTX2 file is truncated: {len(data)} bytes, the header needs {HEADER_SIZE}")
    vk, type_size, width, height, depth, layers, faces, level_count, scheme = struct.unpack_from("<9I", data, 12)
    dfd_offset, dfd_length, kvd_offset, kvd_length, sgd_offset, sgd_length = struct.unpack_from("<4I2Q", data, 48)
    encoding = _BY_VK.get(vk)
    if encoding is None:
        raise _fail(path, f"unsupported vkFormat {vk}")
    spec = ALL_SPECS[encoding]
    if type_size != spec.type_size:
        raise _fail(path, f"typeSize is {type_size}, {spec.vk_name} needs {spec.type_size}")
    if faces != 6:
        raise _fail(path, f"faceCount is {faces}: not a cube map (only cube maps are read)")
    if not 1 <= width <= MAX_DIMENSION or height != width or depth != 0:
        raise _fail(path, f"cube faces are {width} x {height} x {depth}; need square 1 .. {MAX_DIMENSION}, depth 0")
    if layers != 0:
        raise _fail(path, f"layerCount is {layers}: cube map arrays are not supported")
    if scheme != 0:
        raise _fail(path, f"supercompressionScheme is {scheme}; only uncompressed files (0) are supported")
    count = max(level_count, 1)
    if count > width.bit_length():
        raise _fail(path, f"levelCount {level_count} is more than a {width}-texel face has ({width.bit_length()})")
    index_end = HEADER_SIZE + LEVEL_ENTRY * count
    if len(data) < index_end:
        raise _fail(path, f"KTX2 file is truncated inside its level index ({len(data)} of {index_end} bytes)")

    # data format descriptor
    if dfd_offset != index_end:
        raise _fail(path, f"dfdByteOffset is {dfd_offset}, it must follow the level index at {index_end}")
    expected_dfd = data_format_descriptor(encoding)
    if dfd_length != len(expected_dfd):
        raise _fail(path, f"dfdByteLength is {dfd_length}; the {spec.vk_name} descriptor is {len(expected_dfd)} bytes")
    if len(data) < dfd_offset + dfd_length:
        raise _fail(path, f"KTX2 file is truncated inside its data format descriptor ({len(data)} bytes)")
    dfd = data[dfd_offset : dfd_offset + dfd_length]
    (total,) = struct.unpack_from("<I", dfd, 0)
    if total != dfd_length:
        raise _fail(path, f"dfdTotalSize {total} differs from dfdByteLength {dfd_length}")
    # bytes 4..12 vendor/type, version, block size; 12 colour model; 13 primaries; 14 transfer; 15 flags;
    # 16.. block dimensions, bytesPlane, samples. Primaries and the alpha-premultiplied flag may differ.
    if dfd[4:13] != expected_dfd[4:13] or dfd[14] != expected_dfd[14] or dfd[16:] != expected_dfd[16:]:
        raise _fail(path, f"data format descriptor does not describe {spec.vk_name}")

    # key/value data
    section_end = dfd_offset + dfd_length
    key_values = {}
    if kvd_length:
        if kvd_offset != section_end:
            raise _fail(path, f"kvdByteOffset is {kvd_offset}, it must follow the descriptor at {section_end}")
        if len(data) < kvd_offset + kvd_length:
            raise _fail(path, "KTX2 file is truncated inside its key/value data")
        key_values = _parse_kvd(data[kvd_offset : kvd_offset + kvd_length], path)
        section_end = kvd_offset + kvd_length
    elif kvd_offset != 0:
        raise _fail(path, f"kvdByteOffset is {kvd_offset} although kvdByteLength is 0")
    if sgd_offset or sgd_length:
        raise _fail(path, "supercompression global data present in an uncompressed file")
    orientation = key_values.get("KTXorientation", ORIENTATION)
    if orientation != ORIENTATION:
        raise _fail(path, f"KTXorientation is {orientation!r}; cube map faces must be {ORIENTATION!r}")

    # level index and mip level array
    alignment = math.lcm(spec.block_bytes, 4)
    sizes = level_sizes(width, count)
    shapes = [spec.level_shape(n) for n in sizes]
    entries = [struct.unpack_from("<3Q", data, HEADER_SIZE + LEVEL_ENTRY * m) for m in range(count)]
    position = section_end
    for m in reversed(range(count)):
        offset, length, uncompressed = entries[m]
        want = math.prod(shapes[m])
        if length != want or uncompressed != want:
            raise _fail(
                path,
                f"level {m} has byteLength {length} / uncompressedByteLength {uncompressed}; "
                f"six {sizes[m]}-texel faces of {spec.vk_name} are {want} bytes",
            )
        if offset != _align(position, alignment):
            raise _fail(
                path,
                f"level {m} byteOffset is {offset}, expected {_align(position, alignment)} "
                f"(levels smallest first, aligned to {alignment})",
            )
        position = offset + length
    if len(data) < position:
        raise _fail(path, f"KTX2 file is truncated: {len(data)} bytes, its levels end at {position}")
    if len(data) > position:
        raise _fail(path, f"KTX2 file has {len(data) - position} bytes after the last level")
    levels = []
    for m, shape in enumerate(shapes):
        offset = entries[m][0]
        levels.append(np.frombuffer(data, np.uint8, count=math.prod(shape), offset=offset).reshape(shape).copy())

    metadata = None
    if CUBEBAKE_KEY in key_values:
        try:
            metadata = check_ktx2_key(key_values[CUBEBAKE_KEY], vk, spec.vk_name, count)
        except MetadataError as exc:
            raise _fail(path, about(f"the '{CUBEBAKE_KEY}' key", exc)) from None
        encoding = metadata["encoding"]  # rgbm and rgba8 share R8G8B8A8_UNORM: the key tells them apart
    return TextureFile(
        path=path,
        container="ktx2",
        encoding=encoding,
        dxgi_format=ALL_SPECS[encoding].dxgi_format,
        vk_format=vk,
        face_size=width,
        mip_count=count,
        is_cube=True,
        levels=levels,
        key_values=key_values,
        legacy=False,
        metadata=metadata,
    )


def _parse_kvd(kvd: bytes, path: str) -> dict:
    """Key/value pairs; values that are NUL-terminated UTF-8 become str, others bytes."""
    out = {}
    pos = 0
    previous = None
    while pos < len(kvd):
        if pos + 4 > len(kvd):
            raise _fail(path, "key/value data ends inside an entry length")
        (length,) = struct.unpack_from("<I", kvd, pos)
        if length < 2 or pos + 4 + length > len(kvd):
            raise _fail(path, f"key/value entry at {pos} has an impossible length {length}")
        body = kvd[pos + 4 : pos + 4 + length]
        nul = body.find(b"\0")
        if nul <= 0:
            raise _fail(path, f"key/value entry at {pos} has no NUL-terminated key")
        try:
            key = body[:nul].decode("utf-8")
        except UnicodeDecodeError:
            raise _fail(path, f"key/value entry at {pos} has a key that is not UTF-8") from None
        if key in out:
            raise _fail(path, f"key {key!r} appears twice")
        if previous is not None and key.encode("utf-8") < previous.encode("utf-8"):
            raise _fail(path, f"keys are not sorted ({key!r} after {previous!r})")
        value = body[nul + 1 :]
        if value.endswith(b"\0") and b"\0" not in value[:-1]:
            try:
                value = value[:-1].decode("utf-8")
            except UnicodeDecodeError:
                pass
        out[key] = value
        previous = key
        pos += 4 + length
        padding = -pos % 4
        if kvd[pos : pos + padding] != b"\0" * padding:
            raise _fail(path, f"key/value padding after {key!r} is missing or not zero")
        pos += padding
    return out
