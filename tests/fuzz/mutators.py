"""Mutations of cubebake's files: blind binary ones and ones that know the formats.

Every mutator takes a ``random.Random`` and bytes and returns (new bytes, a short description of
what it did); none raises on any input (a mutator that does not apply returns a binary mutation
instead). The structure-aware ones edit one field of a real file so that the reader gets past the
checks before it and meets the edited value:

* DDS: any DDS_HEADER / DDS_PIXELFORMAT / DDS_HEADER_DXT10 field set to an interesting value,
  the DX10 header added or removed, a consistent header for another size and level count;
* KTX2: any header field, any level index entry, any word of the data format descriptor, the
  key/value data rebuilt (entries dropped, duplicated, reordered, unterminated, their lengths
  wrong, the ``cubebake`` JSON changed as below), offsets kept consistent;
* EXR: any header attribute's value, size or type name, with the rest of the file as it was;
* JSON (the sidecar beside a DDS / EXR file, the KTX2 ``cubebake`` key): a value replaced by one
  of the wrong type, a non-finite or huge number (written as ``NaN``, ``Infinity``, ``1e999``),
  a key deleted or added, an entry duplicated, deep nesting, or the text itself cut or flipped.
"""

from __future__ import annotations

import json
import math
import random
import struct

INTERESTING_32 = (
    0,
    1,
    2,
    3,
    4,
    5,
    6,
    7,
    8,
    9,
    15,
    16,
    17,
    31,
    32,
    33,
    63,
    64,
    127,
    128,
    255,
    256,
    1023,
    1024,
    4095,
    4096,
    0x7FFF,
    0x8000,
    0xFFFF,
    0x10000,
    0x10001,
    0x7FFFFFFF,
    0x80000000,
    0xFFFFFFFE,
    0xFFFFFFFF,
)
INTERESTING_64 = INTERESTING_32 + (1 << 32, 1 << 40, (1 << 63) - 1, 1 << 63, (1 << 64) - 1)

# -- binary -----------------------------------------------------------------------------------


def bit_flips(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    out = bytearray(data) or bytearray(b"\0")
    positions = [_position(rng, len(out)) for _ in range(rng.choice((1, 1, 2, 3, 8)))]
    for p in positions:
        out[p] ^= 1 << rng.randrange(8)
    return bytes(out), f"bit flips at {positions}"


def byte_sets(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    out = bytearray(data) or bytearray(b"\0")
    positions = [_position(rng, len(out)) for _ in range(rng.choice((1, 2, 4)))]
    for p in positions:
        out[p] = rng.choice((0, 1, 0x7F, 0x80, 0xFF, rng.randrange(256)))
    return bytes(out), f"bytes set at {positions}"


def truncate(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    cut = _position(rng, len(data) + 1)
    return data[:cut], f"truncated to {cut} of {len(data)} bytes"


def insert(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    at = _position(rng, len(data) + 1)
    count = rng.choice((1, 1, 2, 3, 4, 8, 20, 64, rng.randrange(1, 600)))
    filler = rng.choice((b"\0" * count, b"\xff" * count, rng.randbytes(count), (data[at : at + count] or b"\0") * 1))
    return data[:at] + filler + data[at:], f"{len(filler)} bytes inserted at {at}"


def delete(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    at = _position(rng, len(data) + 1)
    count = rng.choice((1, 1, 2, 3, 4, 8, 20, 64, rng.randrange(1, 600)))
    return data[:at] + data[at + count :], f"{count} bytes deleted at {at}"


def word_set(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    """A 32-bit word of the first 256 bytes (headers, length fields) set to an interesting value."""
    if len(data) < 4:
        return bit_flips(rng, data)
    limit = min(len(data), 256) - 4
    at = rng.randrange(0, limit + 1, 4) if rng.random() < 0.8 else rng.randrange(limit + 1)
    (old,) = struct.unpack_from("<I", data, at)
    value = _interesting(rng, old, len(data))
    out = bytearray(data)
    struct.pack_into("<I", out, at, value)
    return bytes(out), f"word at {at} {old} -> {value}"


def splice(rng: random.Random, data: bytes, other: bytes) -> tuple[bytes, str]:
    """The start of one file and the end of another (of the same container)."""
    a, b = _position(rng, len(data) + 1), _position(rng, len(other) + 1)
    return data[:a] + other[b:], f"spliced {a} bytes with the tail of another file from {b}"


BINARY = (bit_flips, byte_sets, truncate, insert, delete, word_set)


def binary(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    return rng.choice(BINARY)(rng, data)


def _position(rng: random.Random, length: int) -> int:
    """A position in [0, length): half of them in the first 256 bytes, where the headers are."""
    if length <= 1:
        return 0
    if rng.random() < 0.5:
        return rng.randrange(min(length, 256))
    return rng.randrange(length)


def _interesting(rng: random.Random, old: int, length: int, bits: int = 32) -> int:
    mask = (1 << bits) - 1
    choices = INTERESTING_64 if bits == 64 else INTERESTING_32
    roll = rng.random()
    if roll < 0.5:
        return rng.choice(choices) & mask
    if roll < 0.7:
        return (old + rng.choice((-2, -1, 1, 2, 4, 8, 16, -16, 24, -24))) & mask
    if roll < 0.8:
        return (old * 2 if old else 1) & mask
    if roll < 0.9:
        return (length + rng.randrange(-32, 33)) & mask
    return rng.getrandbits(bits)


# -- DDS --------------------------------------------------------------------------------------

DDS_FIELDS = {  # name -> offset in the file (all UInt32)
    "dwSize": 4,
    "dwFlags": 8,
    "dwHeight": 12,
    "dwWidth": 16,
    "dwPitchOrLinearSize": 20,
    "dwDepth": 24,
    "dwMipMapCount": 28,
    "dwReserved1[0]": 32,
    "ddspf.dwSize": 76,
    "ddspf.dwFlags": 80,
    "ddspf.dwFourCC": 84,
    "ddspf.dwRGBBitCount": 88,
    "ddspf.dwRBitMask": 92,
    "ddspf.dwGBitMask": 96,
    "ddspf.dwBBitMask": 100,
    "ddspf.dwABitMask": 104,
    "dwCaps": 108,
    "dwCaps2": 112,
    "dwCaps3": 116,
    "dwCaps4": 120,
}
DX10_FIELDS = {"dxgiFormat": 128, "resourceDimension": 132, "miscFlag": 136, "arraySize": 140, "miscFlags2": 144}
DXGI_FORMATS = (0, 2, 9, 10, 24, 28, 29, 37, 41, 61, 67, 71, 87, 98, 115, 999)
FOURCCS = (b"DX10", b"DXT1", b"DXT5", b"ATI2", b"\0\0\0\0", b"q\0\0\0", b"DX11")
DDS_FLAG_BITS = (0x1, 0x2, 0x4, 0x8, 0x1000, 0x20000, 0x80000, 0x800000)
CAPS2_BITS = (0x200, 0x400, 0x800, 0x1000, 0x2000, 0x4000, 0x8000, 0x200000)


def _is_dx10(data: bytes) -> bool:
    return len(data) >= 148 and data[84:88] == b"DX10"


def dds_field(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    """One DDS header field (or DX10 field) set to an interesting value for it."""
    fields = dict(DDS_FIELDS, **(DX10_FIELDS if _is_dx10(data) else {}))
    name = rng.choice(sorted(fields))
    at = fields[name]
    if len(data) < at + 4:
        return binary(rng, data)
    (old,) = struct.unpack_from("<I", data, at)
    if name == "ddspf.dwFourCC":
        raw = rng.choice(FOURCCS)
        out = bytearray(data)
        out[at : at + 4] = raw
        return bytes(out), f"DDS {name} -> {raw!r}"
    if name == "dxgiFormat" and rng.random() < 0.7:
        value = rng.choice(DXGI_FORMATS)
    elif name in ("dwFlags", "dwCaps2", "ddspf.dwFlags") and rng.random() < 0.6:
        bits = (
            DDS_FLAG_BITS if name == "dwFlags" else CAPS2_BITS if name == "dwCaps2" else (0x1, 0x4, 0x40, 0x20000, 0x2)
        )
        value = old ^ rng.choice(bits)
    else:
        value = _interesting(rng, old, len(data))
    out = bytearray(data)
    struct.pack_into("<I", out, at, value)
    return bytes(out), f"DDS {name} {old} -> {value}"


def dds_header_kind(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    """The DX10 header removed (FourCC cleared) or one added to a legacy file (with a random format)."""
    if len(data) < 128:
        return binary(rng, data)
    out = bytearray(data)
    if _is_dx10(data):
        out[84:88] = rng.choice((b"\0\0\0\0", b"DX10"))
        struct.pack_into("<I", out, 80, rng.choice((0x41, 0x40, 0x20000, 0x4)))
        del out[128:148]
        return bytes(out), "DX10 header removed"
    out[84:88] = b"DX10"
    struct.pack_into("<I", out, 80, 0x4)
    dx10 = struct.pack("<5I", rng.choice(DXGI_FORMATS), 3, 4, 1, rng.choice((0, 4, 1)))
    return bytes(out[:128]) + dx10 + bytes(out[128:]), "DX10 header added"


def dds_resize(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    """A consistent header for another face size and level count, the data cut or padded to fit."""
    if len(data) < 128:
        return binary(rng, data)
    n = rng.choice((1, 2, 3, 4, 5, 8, 16))
    count = rng.randrange(1, n.bit_length() + 1)
    out = bytearray(data)
    struct.pack_into("<I", out, 12, n)
    struct.pack_into("<I", out, 16, n)
    struct.pack_into("<I", out, 28, count)
    header = 148 if _is_dx10(data) else 128
    old_n = struct.unpack_from("<I", data, 16)[0] or 1
    bpt = struct.unpack_from("<I", data, 20)[0] // old_n  # the pitch's bytes per texel, if sane
    bpt = bpt if bpt in (1, 4, 8, 16) else rng.choice((1, 4, 8, 16))
    struct.pack_into("<I", out, 20, n * bpt)
    size = header + 6 * sum(max(n >> m, 1) ** 2 for m in range(count)) * bpt
    body = bytes(out[:size]) + rng.randbytes(max(0, size - len(out)))
    return body, f"DDS resized to {n} faces, {count} levels"


DDS_MUTATORS = (dds_field, dds_field, dds_field, dds_header_kind, dds_resize)

# -- KTX2 -------------------------------------------------------------------------------------

KTX2_FIELDS = {  # name -> (offset, bits)
    "vkFormat": (12, 32),
    "typeSize": (16, 32),
    "pixelWidth": (20, 32),
    "pixelHeight": (24, 32),
    "pixelDepth": (28, 32),
    "layerCount": (32, 32),
    "faceCount": (36, 32),
    "levelCount": (40, 32),
    "supercompressionScheme": (44, 32),
    "dfdByteOffset": (48, 32),
    "dfdByteLength": (52, 32),
    "kvdByteOffset": (56, 32),
    "kvdByteLength": (60, 32),
    "sgdByteOffset": (64, 64),
    "sgdByteLength": (72, 64),
}
VK_FORMATS = (0, 9, 37, 43, 64, 97, 109, 122, 123, 1000)


def _ktx2_sections(data: bytes):
    """(levelCount, dfd offset, dfd length, kvd offset, kvd length) of a file, or None."""
    if len(data) < 80:
        return None
    count = max(struct.unpack_from("<I", data, 40)[0], 1)
    dfd_off, dfd_len, kvd_off, kvd_len = struct.unpack_from("<4I", data, 48)
    if 80 + 24 * count > len(data) or count > 20 or dfd_off + dfd_len > len(data) or kvd_off + kvd_len > len(data):
        return None
    return count, dfd_off, dfd_len, kvd_off, kvd_len


def ktx2_field(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    name = rng.choice(sorted(KTX2_FIELDS))
    at, bits = KTX2_FIELDS[name]
    if len(data) < at + bits // 8:
        return binary(rng, data)
    fmt = "<I" if bits == 32 else "<Q"
    (old,) = struct.unpack_from(fmt, data, at)
    value = (
        rng.choice(VK_FORMATS) if name == "vkFormat" and rng.random() < 0.7 else _interesting(rng, old, len(data), bits)
    )
    out = bytearray(data)
    struct.pack_into(fmt, out, at, value)
    return bytes(out), f"KTX2 {name} {old} -> {value}"


def ktx2_level_index(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    sections = _ktx2_sections(data)
    if sections is None:
        return binary(rng, data)
    count = sections[0]
    level, field = rng.randrange(count), rng.randrange(3)
    at = 80 + 24 * level + 8 * field
    (old,) = struct.unpack_from("<Q", data, at)
    if rng.random() < 0.3 and count > 1:  # another level's value
        value = struct.unpack_from("<Q", data, 80 + 24 * rng.randrange(count) + 8 * field)[0]
    else:
        value = _interesting(rng, old, len(data), 64)
    out = bytearray(data)
    struct.pack_into("<Q", out, at, value)
    return bytes(
        out
    ), f"KTX2 level {level} {('byteOffset', 'byteLength', 'uncompressedByteLength')[field]} {old} -> {value}"


def ktx2_dfd(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    sections = _ktx2_sections(data)
    if sections is None or sections[2] < 8:
        return binary(rng, data)
    _, dfd_off, dfd_len, _, _ = sections
    out = bytearray(data)
    if rng.random() < 0.5:
        at = dfd_off + 4 * rng.randrange(dfd_len // 4)
        (old,) = struct.unpack_from("<I", data, at)
        value = _interesting(rng, old, len(data))
        struct.pack_into("<I", out, at, value)
        return bytes(out), f"KTX2 DFD word at +{at - dfd_off} {old} -> {value}"
    at = dfd_off + rng.randrange(dfd_len)
    out[at] = rng.choice((0, 1, 2, 0x7F, 0x80, 0xFF, rng.randrange(256)))
    return bytes(out), f"KTX2 DFD byte at +{at - dfd_off} -> {out[at]}"


def parse_kvd(kvd: bytes) -> list[tuple[bytes, bytes]] | None:
    """[(key, value bytes)] of well-formed key/value data, or None."""
    out, pos = [], 0
    while pos < len(kvd):
        if pos + 4 > len(kvd):
            return None
        (length,) = struct.unpack_from("<I", kvd, pos)
        body = kvd[pos + 4 : pos + 4 + length]
        if len(body) != length or b"\0" not in body:
            return None
        key, _, value = body.partition(b"\0")
        out.append((key, value))
        pos += 4 + length + (-length % 4)
    return out


def build_kvd(entries, rng: random.Random | None = None) -> bytes:
    parts = []
    for key, value in entries:
        body = key + b"\0" + value
        length = len(body)
        if rng is not None and rng.random() < 0.05:
            length = _interesting(rng, length, len(body))
        pad = -len(body) % 4
        padding = b"\0" * pad if rng is None or rng.random() > 0.03 else b"\x01" * pad
        parts.append(struct.pack("<I", length) + body + padding)
    return b"".join(parts)


def replace_kvd(data: bytes, kvd: bytes) -> bytes | None:
    """The KTX2 file with its key/value data replaced and every offset after it moved to fit."""
    sections = _ktx2_sections(data)
    if sections is None:
        return None
    count, dfd_off, dfd_len, kvd_off, kvd_len = sections
    entries = [struct.unpack_from("<3Q", data, 80 + 24 * m) for m in range(count)]
    (vk,) = struct.unpack_from("<I", data, 12)
    texel = {9: 1, 37: 4, 43: 4, 64: 4, 97: 8, 109: 16, 123: 4}.get(vk, 4)
    alignment = math.lcm(texel, 4)
    start = kvd_off if kvd_len else dfd_off + dfd_len
    if start < 80 + 24 * count:  # a header already damaged: nothing consistent to keep
        return None
    position = start + len(kvd)
    placed = {}
    for m in sorted(range(count), key=lambda m: entries[m][0]):  # in file order (smallest level first)
        offset, length, _ = entries[m]
        if offset + length > len(data):
            return None
        position = -(-position // alignment) * alignment
        placed[m] = position
        position += length
    out = bytearray(data[:start]) + kvd
    struct.pack_into("<2I", out, 56, start if kvd else 0, len(kvd))
    for m in sorted(placed, key=lambda m: placed[m]):
        out += b"\0" * (placed[m] - len(out)) + data[entries[m][0] : entries[m][0] + entries[m][1]]
    for m in range(count):
        struct.pack_into("<Q", out, 80 + 24 * m, placed[m])
    return bytes(out)


def ktx2_key_values(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    """The key/value data rebuilt with one change, every offset kept consistent."""
    sections = _ktx2_sections(data)
    entries = None if sections is None else parse_kvd(data[sections[3] : sections[3] + sections[4]])
    if entries is None:
        return binary(rng, data)
    roll = rng.random()
    keys = [key for key, _ in entries]
    if roll < 0.55 and b"cubebake" in keys:
        i = keys.index(b"cubebake")
        text, what = json_mutation(rng, entries[i][1].rstrip(b"\0"))
        entries[i] = (b"cubebake", text + (b"\0" if rng.random() < 0.95 else b""))
        what = f"cubebake key: {what}"
    elif roll < 0.65:
        i = rng.randrange(len(entries))
        entries[i] = (
            entries[i][0],
            rng.choice(
                (
                    b"",
                    b"ru\0",
                    b"rd",
                    b"\xff\xfe\0",
                    b"x" * 5000 + b"\0",
                    b"rd\0rd\0",
                    rng.randbytes(rng.randrange(1, 40)),
                )
            ),
        )
        what = f"value of {entries[i][0]!r} replaced"
    elif roll < 0.72:
        i = rng.randrange(len(entries))
        del entries[i]
        what = f"key {keys[i]!r} removed"
    elif roll < 0.79:
        i = rng.randrange(len(entries))
        entries.insert(i, entries[i])
        what = f"key {keys[i]!r} twice"
    elif roll < 0.86:
        rng.shuffle(entries)
        what = "keys reordered"
    elif roll < 0.93:
        key = rng.choice((b"KTXswizzle", b"zz", b"\xff", b"KTXorientation", b"", b"cubebake", b"a" * 300))
        entries.append((key, rng.choice((b"rgba\0", b"{}\0", b"\0", b""))))
        what = f"key {key[:20]!r} added"
    else:
        kvd = build_kvd(entries, rng)
        out = replace_kvd(data, kvd)
        return (out, "key/value lengths or padding damaged") if out is not None else binary(rng, data)
    out = replace_kvd(data, build_kvd(entries))
    return (out, what) if out is not None else binary(rng, data)


KTX2_MUTATORS = (ktx2_field, ktx2_field, ktx2_level_index, ktx2_dfd, ktx2_key_values, ktx2_key_values, ktx2_key_values)

# -- EXR --------------------------------------------------------------------------------------


def parse_exr_header(data: bytes) -> list[tuple[int, bytes, bytes, int, int]] | None:
    """[(start, name, type name, value offset, value size)] of a single-part header, or None."""
    if len(data) < 8 or data[:4] != b"\x76\x2f\x31\x01":
        return None
    out, pos = [], 8
    while pos < len(data) and data[pos] != 0:
        end = data.find(b"\0", pos)
        type_end = data.find(b"\0", end + 1)
        if end < 0 or type_end < 0 or type_end + 5 > len(data):
            return None
        (size,) = struct.unpack_from("<i", data, type_end + 1)
        if size < 0 or type_end + 5 + size > len(data):
            return None
        out.append((pos, data[pos:end], data[end + 1 : type_end], type_end + 5, size))
        pos = type_end + 5 + size
    return out


EXR_VALUES = {
    b"int": lambda rng: struct.pack("<i", rng.choice((0, 1, -1, 2, 3, 4, 5, 9, 99, 1 << 30, -(1 << 31)))),
    b"float": lambda rng: struct.pack("<f", rng.choice((0.0, -1.0, 1e38, float("nan"), float("inf")))),
    b"box2i": lambda rng: struct.pack(
        "<4i", *[rng.choice((0, 1, -1, 7, 8, 47, 48, 95, 1 << 20, -(1 << 31), (1 << 31) - 1)) for _ in range(4)]
    ),
    b"string": lambda rng: rng.choice(
        (b"", b"CubeFace Environment", b"LatLong Environment", b"Plain Texture", b"\xff\xfe", b"x" * 300)
    ),
    b"compression": lambda rng: bytes([rng.choice((0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 255))]),
    b"envmap": lambda rng: bytes([rng.choice((0, 1, 2, 255))]),
    b"lineOrder": lambda rng: bytes([rng.choice((0, 1, 2, 3, 255))]),
    b"tiledesc": lambda rng: struct.pack(
        "<IIB",
        rng.choice((0, 1, 8, 64, 1 << 20, 0xFFFFFFFF)),
        rng.choice((0, 1, 8, 64, 1 << 20)),
        rng.choice((0, 1, 2, 0x10, 0x11, 3, 255)),
    ),
}


def exr_attribute(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    """One header attribute's value, size or type name changed; the rest of the file as it was."""
    attributes = parse_exr_header(data)
    if not attributes:
        return binary(rng, data)
    start, name, type_name, value_at, size = rng.choice(attributes)
    roll = rng.random()
    if roll < 0.6 and type_name in EXR_VALUES:
        value = EXR_VALUES[type_name](rng)
        if type_name == b"string" or len(value) == size:
            header = struct.pack("<i", len(value)) + value
            return (
                data[: value_at - 4] + header + data[value_at + size :],
                f"EXR {name.decode(errors='replace')} value -> {value[:24]!r}",
            )
    if roll < 0.75:
        new = (
            _interesting(rng, size, len(data)) & 0x7FFFFFFF
            if rng.random() < 0.5
            else max(0, size + rng.choice((-1, 1, 4)))
        )
        out = bytearray(data)
        struct.pack_into("<i", out, value_at - 4, new if new < 1 << 31 else -1)
        return bytes(out), f"EXR {name.decode(errors='replace')} size {size} -> {new}"
    if roll < 0.85:
        new_type = rng.choice((b"int", b"float", b"string", b"box2i", b"chlist", b"v2f", b"double", b"zzz"))
        name_end = start + len(name) + 1
        return (
            data[:name_end] + new_type + data[name_end + len(type_name) :],
            f"EXR {name.decode(errors='replace')} type {type_name!r} -> {new_type!r}",
        )
    if roll < 0.92:  # a byte of the value
        if size == 0:
            return binary(rng, data)
        out = bytearray(data)
        at = value_at + rng.randrange(size)
        out[at] = rng.choice((0, 1, 0x7F, 0x80, 0xFF, rng.randrange(256)))
        return bytes(out), f"EXR {name.decode(errors='replace')} value byte {at - value_at} -> {out[at]}"
    # the attribute removed
    return data[:start] + data[value_at + size :], f"EXR {name.decode(errors='replace')} removed"


def exr_levels_attribute(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    """cubebake:levels (the levels read_exr_cube returns) set to another int, float or string."""
    attributes = parse_exr_header(data) or []
    found = [a for a in attributes if a[1] == b"cubebake:levels"]
    if not found:
        return exr_attribute(rng, data)
    start, name, type_name, value_at, size = found[0]
    kind = rng.choice(("int", "int", "float", "string"))
    if kind == "int":
        value = struct.pack("<i", rng.choice((-1, 0, 1, 2, 3, 4, 5, 6, 99, 1 << 30)))
    elif kind == "float":
        value = struct.pack("<f", rng.choice((2.0, 2.5, float("nan"), -1.0)))
    else:
        value = rng.choice((b"3", b"many", b""))
    name_end = start + len(name) + 1
    return (
        data[:name_end] + kind.encode() + b"\0" + struct.pack("<i", len(value)) + value + data[value_at + size :],
        f"EXR cubebake:levels -> {kind} {value!r}",
    )


EXR_MUTATORS = (exr_attribute, exr_attribute, exr_levels_attribute)

# -- JSON -------------------------------------------------------------------------------------

NON_FINITE_TOKENS = ("NaN", "Infinity", "-Infinity", "1e999", "-1e999")
WRONG_VALUES = (
    None,
    True,
    False,
    0,
    -1,
    1,
    2.5,
    -0.0,
    1e-320,
    1e308,
    3.5e38,
    10**30,
    10**400,
    "",
    "x",
    "rgba8",
    "rgbm",
    "r8",
    "dds",
    "tiny.dds",
    "x" * 5000,
    [],
    [1, 2],
    ["rgba8"],
    {},
    {"a": None},
    [[[[[]]]]],
)


def json_mutation(rng: random.Random, text: bytes) -> tuple[bytes, str]:
    """A JSON document (sidecar, KTX2 key) with one change; text-level damage when it is not JSON."""
    try:
        doc = json.loads(text)
    except (ValueError, RecursionError):
        doc = None
    roll = rng.random()
    if doc is None or roll < 0.12:
        return _json_text_damage(rng, text)
    nodes = list(_nodes(doc, ()))
    # most edits go to the outputs entries and the KTX2 key's fields, which readers use
    weighted = [n for n in nodes if n[0][:1] == ("outputs",) or len(n[0]) == 1] or nodes
    path, value = rng.choice(weighted if rng.random() < 0.8 else nodes)
    token = None
    roll = rng.random()
    if roll < 0.2 and path:
        token = rng.choice(NON_FINITE_TOKENS)
        replacement, what = 123456.75, f"{_show(path)} = {token}"
    elif roll < 0.6 and path:
        replacement = rng.choice(WRONG_VALUES)
        what = f"{_show(path)} = {_short(replacement)}"
    elif roll < 0.75 and path:
        _delete(doc, path)
        return _dump(doc), f"{_show(path)} deleted"
    elif roll < 0.82 and isinstance(value, dict):
        value[rng.choice(("zzz", "range", "encoding", "path", "outputs"))] = rng.choice(WRONG_VALUES)
        return _dump(doc), f"key added to {_show(path)}"
    elif roll < 0.9 and isinstance(value, list) and value:
        value.append(value[rng.randrange(len(value))])
        return _dump(doc), f"an item of {_show(path)} twice"
    elif path:
        depth = rng.choice((3, 50, 5000))
        token, replacement = "[" * depth + "1" + "]" * depth, 123456.75
        what = f"{_show(path)} nested {depth} deep"
    else:
        replacement = rng.choice(WRONG_VALUES)
        what = f"document = {_short(replacement)}"
    if not path:
        doc = replacement
    else:
        _set(doc, path, replacement)
    out = _dump(doc)
    if token is not None:
        out = out.replace(b"123456.75", token.encode(), 1)
    return out, what


def _json_text_damage(rng: random.Random, text: bytes) -> tuple[bytes, str]:
    roll = rng.random()
    if roll < 0.3:
        return truncate(rng, text)
    if roll < 0.5:
        return bit_flips(rng, text)
    if roll < 0.6:
        return b"[" * 100000 + b"]" * 100000, "nested 100000 deep"
    if roll < 0.7:
        return text.replace(b":", b': NaN, "_":', 1), "a NaN inserted"
    if roll < 0.8:
        return text + b"\n" + text, "the document twice"
    if roll < 0.9:
        return b"\xff\xfe" + text, "not UTF-8"
    return insert(rng, text)


def _nodes(value, path):
    yield path, value
    if isinstance(value, dict):
        for key, item in value.items():
            yield from _nodes(item, path + (key,))
    elif isinstance(value, list):
        for index, item in enumerate(value):
            yield from _nodes(item, path + (index,))


def _parent(doc, path):
    for key in path[:-1]:
        doc = doc[key]
    return doc


def _set(doc, path, value):
    _parent(doc, path)[path[-1]] = value


def _delete(doc, path):
    del _parent(doc, path)[path[-1]]


def _dump(doc) -> bytes:
    return json.dumps(doc, allow_nan=True).encode()


def _show(path) -> str:
    return "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path) or "document"


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 30 else text[:27] + "..."


def structured(rng: random.Random, kind: str, data: bytes) -> tuple[bytes, str]:
    """A format-aware mutation of a file of container ``kind``.

    The format-aware mutators read fields of files that earlier mutations may have damaged; one
    that trips over such a file (a bug of the mutator, not of cubebake) gives way to a binary
    mutation, and the description says so.
    """
    mutator = rng.choice({"dds": DDS_MUTATORS, "ktx2": KTX2_MUTATORS, "exr": EXR_MUTATORS}[kind])
    try:
        return mutator(rng, data)
    except (struct.error, ValueError, IndexError, OverflowError, KeyError) as exc:
        out, what = binary(rng, data)
        return out, f"{what} ({mutator.__name__} failed: {type(exc).__name__})"
