"""The container rules (io.ktx2_rules, io.dds_rules, cubebake inspect --validate).

- every file cubebake's writers make (each encoding x KTX2 / DDS / legacy DDS) meets every rule;
- each expected Data Format Descriptor is the byte values of the Data Format spec's tables;
- a table of mutations breaks each rule of a good file once and the checker reports exactly that
  rule (or the few a mutation cannot help breaking together, as ``ktx validate`` reports them);
- corrupt bytes never make a checker raise; the CLI prints a line per broken rule and exits 1.

Files the writers cannot make (2-D, arrays, BC6H, VK_FORMAT_UNDEFINED, supercompression global
data) come from :func:`build_ktx2`, a layout written here from the KTX 2.0 spec's File Structure,
checked against the writer's bytes for the files both make.
"""

from __future__ import annotations

import json
import math
import pathlib
import struct

import numpy as np
import pytest
from chains import encoded_chain
from click.testing import CliRunner

from cubebake.cli import main
from cubebake.encode import ALL_SPECS
from cubebake.inspect import validate_file
from cubebake.io import dds, ktx2
from cubebake.io import dds_rules as D
from cubebake.io import ktx2_rules as K
from cubebake.settings import DDS_LEGACY_ENCODINGS, ENCODINGS

ROOT = pathlib.Path(__file__).resolve().parent.parent
ALL = list(ENCODINGS) + ["r8"]
CUSTOM_KEY = {"KTX2-7010"}  # the validator's warning for a custom key such as 'cubebake': allowed


def rules_of(findings) -> set[str]:
    return {f.rule for f in findings}


# ---------------------------------------------------------------------------------------------
# The writers' files meet every rule


@pytest.mark.parametrize("encoding", ALL)
@pytest.mark.parametrize(("n", "count"), [(8, 4), (5, 3), (1, 1)])
def test_cubebake_ktx2_files_meet_every_rule(encoding, n, count, rng):
    levels = encoded_chain(rng, encoding, n=n, count=count)
    meta = ktx2.cubebake_metadata(encoding, 4.0, count)
    assert K.check_ktx2(ktx2.ktx2_bytes(levels, encoding, {"cubebake": meta})) == [
        K.Finding("KTX2-7010", "warning", "custom key 'cubebake'")
    ]
    assert K.check_ktx2(ktx2.ktx2_bytes(levels, encoding)) == []


@pytest.mark.parametrize("encoding", ALL)
@pytest.mark.parametrize(("n", "count"), [(8, 4), (5, 3), (1, 1)])
def test_cubebake_dds_files_meet_every_rule(encoding, n, count, rng):
    levels = encoded_chain(rng, encoding, n=n, count=count)
    assert D.check_dds(dds.dds_bytes(levels, encoding)) == []
    if encoding in DDS_LEGACY_ENCODINGS + ("r8",):
        assert D.check_dds(dds.dds_bytes(levels, encoding, legacy=True)) == []


def test_every_encoding_has_an_expected_descriptor():
    """The checker knows every format cubebake writes (no KTX2-C001 'not checked' for any)."""
    assert {ALL_SPECS[e].vk_format for e in ALL} <= set(K.FORMATS)
    for encoding in ALL:
        spec, size = ALL_SPECS[encoding], D.DXGI_SIZES[ALL_SPECS[encoding].dxgi_format]
        assert size.compressed or size.bits == 8 * spec.bytes_per_texel, encoding
        assert K.FORMATS[spec.vk_format].type_size == spec.type_size, encoding


# ---------------------------------------------------------------------------------------------
# Expected descriptors against the Data Format spec's tables
#
# Each row: the 32-bit words of dfdTotalSize + the basic block, as the Data Format Specification
# 1.3 (KhronosGroup/DataFormat df.txt) lays them out: word 1 vendorId | descriptorType << 17, word
# 2 versionNumber | descriptorBlockSize << 16, word 3 colorModel | colorPrimaries << 8 |
# transferFunction << 16 | flags << 24, word 4 texelBlockDimension0..3 (minus one), words 5-6
# bytesPlane0..7, then per sample: bitOffset | (bitLength - 1) << 16 | channelType << 24,
# samplePosition0..3, sampleLower, sampleUpper.


def _sample(offset, bits, channel, lower, upper):
    return [offset | (bits - 1) << 16 | channel << 24, 0, lower, upper]


def _header(samples, model, transfer, block=0, nbytes=0):
    size = 24 + 16 * samples
    return [4 + size, 0, 2 | size << 16, model | 1 << 8 | transfer << 16, block, nbytes, 0]


SPEC_DFDS = {
    # "Example format descriptors": 'A single 8-bit monochrome channel' with the channel as RED (0)
    9: _header(1, 1, 1, 0, 1) + _sample(0, 8, 0x00, 0, 255),
    # sampleLower/Upper for UNORM (0 .. 2^8 - 1); channels R, G, B, A (15) in byte order
    37: _header(4, 1, 1, 0, 4) + sum((_sample(8 * i, 8, ch, 0, 255) for i, ch in enumerate((0, 1, 2, 15))), []),
    # 'Four co-sited 8-bit sRGB channels': transfer SRGB (2), alpha with the LINEAR qualifier (0x10)
    43: _header(4, 1, 2, 0, 4) + sum((_sample(8 * i, 8, ch, 0, 255) for i, ch in enumerate((0, 1, 2, 0x1F))), []),
    # packed 32-bit: R bits 0-9, G 10-19, B 20-29, A 30-31 (bit offsets from the least significant bit)
    64: _header(4, 1, 1, 0, 4)
    + _sample(0, 10, 0, 0, 1023)
    + _sample(10, 10, 1, 0, 1023)
    + _sample(20, 10, 2, 0, 1023)
    + _sample(30, 2, 15, 0, 3),
    # 'A standard signed 16-bit floating-point red value': F | S (0xC0), lower -1.0f, upper 1.0f
    83: _header(2, 1, 1, 0, 4)
    + _sample(0, 16, 0xC0, 0xBF800000, 0x3F800000)
    + _sample(16, 16, 0xC1, 0xBF800000, 0x3F800000),
    97: _header(4, 1, 1, 0, 8)
    + sum((_sample(16 * i, 16, 0xC0 | ch, 0xBF800000, 0x3F800000) for i, ch in enumerate((0, 1, 2, 15))), []),
    103: _header(2, 1, 1, 0, 8)
    + _sample(0, 32, 0xC0, 0xBF800000, 0x3F800000)
    + _sample(32, 32, 0xC1, 0xBF800000, 0x3F800000),
    109: _header(4, 1, 1, 0, 16)
    + sum((_sample(32 * i, 32, 0xC0 | ch, 0xBF800000, 0x3F800000) for i, ch in enumerate((0, 1, 2, 15))), []),
    # 'Unsigned 11-bit / 10-bit floating-point numbers': F only (0x80), lower 0.0f, upper 1.0f (as the
    # 'BC6H unsigned' example); R bits 0-10, G 11-21, B 22-31
    122: _header(3, 1, 1, 0, 4)
    + _sample(0, 11, 0x80, 0, 0x3F800000)
    + _sample(11, 11, 0x81, 0, 0x3F800000)
    + _sample(22, 10, 0x82, 0, 0x3F800000),
    # 'E5B9G9R9 shared-exponent format': totalSize 124, per channel a 9-bit mantissa (upper 8448 =
    # 0x2100) and the 5-bit exponent at bit 27 (E = 0x20, lower 15 = bias, upper 31)
    123: _header(6, 1, 1, 0, 4)
    + sum((_sample(9 * i, 9, ch, 0, 8448) + _sample(27, 5, 0x20 | ch, 15, 31) for i, ch in enumerate((0, 1, 2))), []),
    # 'Example BC6H unsigned descriptor': totalSize 44, model BC6H (133), 4x4 blocks (3, 3), 16
    # bytes, one 128-bit COLOR sample with F = 1, S = 0, lower 0x00000000, upper 0x3F800000
    143: [44, 0, 2 | 40 << 16, 133 | 1 << 8 | 1 << 16, 3 | 3 << 8, 16, 0] + _sample(0, 128, 0x80, 0, 0x3F800000),
}


@pytest.mark.parametrize("vk", sorted(SPEC_DFDS))
def test_expected_descriptor_is_the_spec_table(vk):
    words = SPEC_DFDS[vk]
    assert words[0] == 4 * len(words)  # dfdTotalSize counts itself
    assert K.expected_dfd(vk) == struct.pack(f"<{len(words)}I", *words)


def test_spec_byte_values_of_two_examples():
    """Two descriptors byte for byte as the spec's tables print them (E5B9G9R9: totalSize 124,
    descriptorBlockSize 120; BC6H unsigned: totalSize 44)."""
    e5 = K.expected_dfd(123)
    assert struct.unpack_from("<I", e5)[0] == 124 and struct.unpack_from("<H", e5, 10)[0] == 120
    assert e5[28:36] == bytes([0, 0, 8, 0x00, 0, 0, 0, 0])  # R mantissa: offset 0, bitLength 8 (= 9), RED
    assert e5[44:52] == bytes([27, 0, 4, 0x20, 0, 0, 0, 0])  # R exponent: offset 27, 4 (= 5), E | RED
    assert struct.unpack_from("<2I", e5, 36) == (0, 8448) and struct.unpack_from("<2I", e5, 52) == (15, 31)
    bc6h = K.expected_dfd(143)
    assert bc6h.hex() == "2c00000000000000020028008501010003030000100000000000000000007f8000000000000000000000803f"


# ---------------------------------------------------------------------------------------------
# A KTX2 layout written from the spec (for files the writer cannot make)


def kv(*entries, pad=b"\0\0\0") -> bytes:
    """Key/value data from (key, value) byte pairs in the given order: length, key NUL value, padding."""
    out = b""
    for key, value in entries:
        body = key + b"\0" + value
        out += struct.pack("<I", len(body)) + body + pad[: -len(body) % 4]
    return out


WRITER = (b"KTXwriter", b"cubebake test\0")  # 28 bytes: the KVD of a 1-level file ends 8-aligned
WRITER_KVD = kv(WRITER)


def build_ktx2(
    vk, type_size, width, height, depth, layers, faces, levels, block_bytes, kvd=WRITER_KVD, dfd=None,
    sgd=b"", scheme=0, level_count=None, dfd_gap=0, kvd_gap=0, level_gap=0, largest_first=False,
) -> bytes:  # fmt: skip
    """File Structure of the KTX 2.0 spec: header, level index, DFD, KVD, SGD (8-aligned), levels
    smallest first, each aligned to lcm(texel block size, 4). levels: bytes of level 0, 1, ..."""
    dfd = K.expected_dfd(vk) if dfd is None else dfd
    count = len(levels) if level_count is None else level_count
    index_end = 80 + 24 * max(len(levels), 1)
    dfd_off = index_end + dfd_gap
    kvd_off = dfd_off + len(dfd) + kvd_gap if kvd else 0
    end = (kvd_off + len(kvd)) if kvd else dfd_off + len(dfd)
    sgd_off = -(-end // 8) * 8 if sgd else 0
    end = sgd_off + len(sgd) if sgd else end
    alignment = math.lcm(block_bytes, 4) if scheme == 0 else 1
    position, placed = end + level_gap, {}
    for m in range(len(levels)) if largest_first else reversed(range(len(levels))):
        position = -(-position // alignment) * alignment
        placed[m] = position
        position += len(levels[m])
    out = bytearray(position)
    struct.pack_into("<12s9I", out, 0, K.IDENTIFIER, vk, type_size, width, height, depth, layers, faces, count, scheme)
    struct.pack_into("<4I2Q", out, 48, dfd_off, len(dfd), kvd_off, len(kvd), sgd_off, len(sgd))
    for m, level in enumerate(levels):
        struct.pack_into("<3Q", out, 80 + 24 * m, placed[m], len(level), len(level) if scheme != 1 else 0)
        out[placed[m] : placed[m] + len(level)] = level
    out[dfd_off : dfd_off + len(dfd)] = dfd
    if kvd:
        out[kvd_off : kvd_off + len(kvd)] = kvd
    out[sgd_off : sgd_off + len(sgd)] = sgd
    return bytes(out)


def writer_parts(data: bytes) -> dict:
    """The fields of a KTX2 file build_ktx2 needs to lay it out again (to change its KVD or DFD)."""
    vk, type_size, width, height, depth, layers, faces, count, _ = struct.unpack_from("<9I", data, 12)
    dfd_off, dfd_len, kvd_off, kvd_len = struct.unpack_from("<4I", data, 48)
    entries = [struct.unpack_from("<3Q", data, 80 + 24 * m) for m in range(max(count, 1))]
    return dict(
        vk=vk, type_size=type_size, width=width, height=height, depth=depth, layers=layers, faces=faces,
        levels=[data[o : o + n] for o, n, _ in entries], block_bytes=K.FORMATS[vk].block_bytes if vk in K.FORMATS else 8,
        kvd=data[kvd_off : kvd_off + kvd_len], dfd=data[dfd_off : dfd_off + dfd_len],
    )  # fmt: skip


def test_build_ktx2_lays_files_out_as_the_writer_does(rng):
    for encoding, n, count in (("rgba16f", 8, 4), ("r8", 5, 3), ("rgb9e5", 1, 1)):
        data = ktx2.ktx2_bytes(encoded_chain(rng, encoding, n=n, count=count), encoding, {"cubebake": "{}"})
        assert build_ktx2(**writer_parts(data)) == data


def _rand(rng, size: int) -> bytes:
    return rng.integers(1, 256, size, dtype=np.uint8).tobytes()  # never 0: misplaced data shows


@pytest.fixture(scope="module")
def bases() -> dict[str, bytes]:
    """Good files to break: writer outputs, and build_ktx2 files of the shapes the writer has not."""
    rng = np.random.default_rng(7)
    chain = encoded_chain(rng, "rgba16f", n=8, count=4)
    meta = {"cubebake": ktx2.cubebake_metadata("rgba16f", 1.0, 4)}
    out = {
        "cube": ktx2.ktx2_bytes(chain, "rgba16f", meta),
        "r8": ktx2.ktx2_bytes(encoded_chain(rng, "r8", n=5, count=3), "r8"),
        "srgb": ktx2.ktx2_bytes(encoded_chain(rng, "rgba8-srgb", n=4, count=3), "rgba8-srgb"),
        "rgba8": ktx2.ktx2_bytes(encoded_chain(rng, "rgba8", n=4, count=3), "rgba8"),
        "cube1": build_ktx2(97, 2, 1, 1, 0, 0, 6, [_rand(rng, 48)], 8),
        "flat": build_ktx2(97, 2, 1, 1, 0, 0, 1, [_rand(rng, 8)], 8),
        "bc6h": build_ktx2(143, 1, 4, 4, 0, 0, 1, [_rand(rng, 16)], 16),
        "array": build_ktx2(97, 2, 1, 1, 0, 6, 1, [_rand(rng, 48)], 8, kv((b"KTXcubemapIncomplete", b"\x07"), WRITER)),
        "undefined": build_ktx2(0, 1, 1, 1, 0, 0, 6, [_rand(rng, 48)], 8, dfd=K.expected_dfd(97)),
        "dds": dds.dds_bytes(chain, "rgba16f"),
        "dds1": dds.dds_bytes(encoded_chain(rng, "rgba16f", n=1, count=1), "rgba16f"),
        "legacy": dds.dds_bytes(encoded_chain(rng, "rgba8", n=4, count=3), "rgba8", legacy=True),
    }
    for name, data in out.items():
        check = D.check_dds if name.startswith(("dds", "legacy")) else K.check_ktx2
        assert rules_of(check(data)) <= CUSTOM_KEY, name
    return out


def put(fmt: str, offset: int, value):
    """A mutation writing ``value`` with struct format ``fmt`` at ``offset``."""

    def mutate(data: bytearray) -> None:
        struct.pack_into(fmt, data, offset, value)

    return mutate


def orr(fmt: str, offset: int, bits: int, clear: bool = False):
    def mutate(data: bytearray) -> None:
        (value,) = struct.unpack_from(fmt, data, offset)
        struct.pack_into(fmt, data, offset, value & ~bits if clear else value | bits)

    return mutate


def rebuilt(**changes):
    """A mutation laying the file out again with some parts changed (a new KVD, DFD, gaps...)."""

    def mutate(data: bytearray) -> bytes:
        return build_ktx2(**{**writer_parts(bytes(data)), **changes})

    return mutate


def built(*args, **kwargs):
    """Not a mutation of the base: a whole file from build_ktx2 (its base only names the kind)."""
    return lambda data: build_ktx2(*args, **kwargs)


def cat(*mutations):
    def mutate(data: bytearray):
        for m in mutations:
            result = m(data)
            if result is not None:
                data[:] = result

    return mutate


DFD0 = 80 + 24 * 4  # the cube base's DFD (4 levels in the index)
BLK, SMP = DFD0 + 4, DFD0 + 28  # its basic block, its first sample
BLK3 = 80 + 24 * 3 + 4  # the basic block of the 3-level bases (srgb, rgba8)
ORIENT, KW = (b"KTXorientation", b"rd\0"), (b"KTXwriter", b"cubebake\0")


def _r8_level(data: bytes, m: int) -> tuple[int, int]:
    return struct.unpack_from("<2Q", data, 80 + 24 * m)


def _r8_unaligned(data: bytearray) -> None:
    """Level 2 (first in the file, 6 bytes) moved 2 bytes on: zero the 2 bytes it leaves behind."""
    offset, length = _r8_level(data, 2)
    data[offset : offset + 2] = b"\0\0"
    data[offset + 2 : offset + 2 + length] = bytes(data[offset : offset + length])
    struct.pack_into("<Q", data, 80 + 48, offset + 2)


def _r8_padding(data: bytearray) -> None:
    offset, length = _r8_level(data, 2)
    assert data[offset + length] == 0  # the mipPadding after level 2 (1-byte texels, 4-aligned levels)
    data[offset + length] = 1


def _sgd_later(data: bytearray) -> None:
    """sgdByteOffset 8 bytes past the end of the key/value data (8-aligned, but not where it must be)."""
    (offset,) = struct.unpack_from("<Q", data, 64)
    struct.pack_into("<Q", data, 64, offset + 8)


def _truncate(n: int):
    def mutate(data: bytearray) -> bytes:
        return bytes(data[:n] if n >= 0 else data[:n])

    return mutate


def _append(extra: bytes):
    return lambda data: bytes(data) + extra


_UNKNOWN_BLOCK = struct.pack("<2I", 0x12345, 8 << 16)  # vendorId 0x12345: a block nobody defines
_DFD97 = K.expected_dfd(97)


def _dfd_with(*blocks: bytes) -> bytes:
    body = b"".join(blocks)
    return struct.pack("<I", 4 + len(body)) + body


KTX2_MUTATIONS = [
    # (id, base, mutation, the rules it breaks)
    ("identifier", "cube", put("B", 0, 0xAC), {"KTX2-2001"}),
    ("header truncated", "cube", _truncate(60), {"KTX2-1003"}),
    ("levels truncated", "cube", _truncate(-8), {"KTX2-1003"}),
    ("bytes after the levels", "cube", _append(b"\0\0\0\0"), {"KTX2-C002"}),
    ("prohibited format", "cube", put("<I", 12, 11), {"KTX2-3001"}),
    ("not a VkFormat", "cube", put("<I", 12, 500), {"KTX2-3002"}),
    ("unknown extension format", "cube", put("<I", 12, 1000001001), {"KTX2-3003"}),
    ("format without a table entry", "cube", put("<I", 12, 91), {"KTX2-C001"}),  # R16G16B16A16_UNORM
    ("typeSize", "cube", put("<I", 16, 4), {"KTX2-3012"}),
    ("typeSize of a block format", "bc6h", put("<I", 16, 2), {"KTX2-3005"}),
    ("width 0", "flat", put("<I", 20, 0), {"KTX2-3006"}),
    ("block format without height", "bc6h", put("<I", 24, 0), {"KTX2-3007"}),
    ("cube not square", "cube1", put("<I", 24, 0), {"KTX2-3008"}),
    ("depth without height", "flat", cat(put("<I", 24, 0), put("<I", 28, 1)), {"KTX2-3009"}),
    ("cube with depth", "cube1", put("<I", 28, 1), {"KTX2-3013"}),
    ("faceCount 2", "flat", put("<I", 36, 2), {"KTX2-3015", "KTX2-4005", "KTX2-4006"}),
    ("too many levels", "flat", built(97, 2, 1, 1, 0, 0, 1, [b"\1" * 8, b"\2" * 8], 8), {"KTX2-3016"}),
    ("block format with levelCount 0", "bc6h", put("<I", 40, 0), {"KTX2-3017"}),
    ("vendor supercompression", "flat", put("<I", 44, 0x10000), {"KTX2-3018"}),
    ("undefined supercompression", "flat", put("<I", 44, 9), {"KTX2-3019"}),
    ("BasisLZ without global data", "flat", put("<I", 44, 1), {"KTX2-3026", "KTX2-4007"}),
    ("global data without a scheme", "flat", built(97, 2, 1, 1, 0, 0, 1, [b"\1" * 8], 8, sgd=b"\0" * 8), {"KTX2-3027"}),
    (
        "global data misplaced",
        "flat",
        cat(built(97, 2, 1, 1, 0, 0, 1, [b"\1" * 8], 8, sgd=b"\0" * 8, scheme=1), _sgd_later),
        {"KTX2-3024", "KTX2-4004"},
    ),
    ("sgdByteOffset without length", "cube", put("<Q", 64, 8), {"KTX2-3025"}),
    ("no descriptor", "cube", put("<I", 48, 0), {"KTX2-3020", "KTX2-3021", "KTX2-7011"}),
    ("descriptor after a gap", "cube", rebuilt(dfd_gap=4), {"KTX2-3021", "KTX2-3022"}),
    ("key/value data after a gap", "cube", rebuilt(kvd_gap=4), {"KTX2-3022", "KTX2-3028"}),
    (
        "kvdByteOffset without length",
        "flat",
        cat(built(97, 2, 1, 1, 0, 0, 1, [b"\1" * 8], 8, kvd=b""), put("<I", 56, 80 + 24 + 92)),
        {"KTX2-3023", "KTX2-7125"},
    ),
    ("index order", "cube", put("<Q", 80 + 24 + 16, 10**6), {"KTX2-4001", "KTX2-4006"}),
    ("level order", "cube", rebuilt(largest_first=True), {"KTX2-4002", "KTX2-4004", "KTX2-7011"}),
    ("byteOffset unaligned", "r8", _r8_unaligned, {"KTX2-4003"}),
    ("byteOffset after extra padding", "cube", rebuilt(level_gap=8), {"KTX2-4004"}),
    ("byteLength", "cube", put("<Q", 88, 6 * 64 * 8 - 8), {"KTX2-4005", "KTX2-C002"}),
    ("uncompressedByteLength", "cube", put("<Q", 80 + 24 + 16, 6 * 16 * 8 + 1), {"KTX2-4006"}),
    ("uncompressedByteLength per image", "undefined", put("<Q", 96, 47), {"KTX2-4010"}),
    ("mipPadding not zero", "r8", _r8_padding, {"KTX2-7011"}),
    # data format descriptor
    ("dfdTotalSize", "cube", put("<I", DFD0, 4 + 24 + 16 * 4 + 4), {"KTX2-6001"}),
    ("a trailing half block", "cube", rebuilt(dfd=_dfd_with(_DFD97[4:], b"\0" * 4)), {"KTX2-6004"}),
    ("an unknown block", "cube", rebuilt(dfd=_dfd_with(_DFD97[4:], _UNKNOWN_BLOCK)), {"KTX2-6003"}),
    ("a second basic block", "cube", rebuilt(dfd=_dfd_with(_DFD97[4:], _DFD97[4:])), {"KTX2-6005"}),
    ("basic block not first", "cube", rebuilt(dfd=_dfd_with(_UNKNOWN_BLOCK, _DFD97[4:])), {"KTX2-6003", "KTX2-6008"}),
    (
        "descriptorBlockSize < 8",
        "cube",
        rebuilt(dfd=_dfd_with(struct.pack("<2I", 0, 2 | 4 << 16))),
        {"KTX2-6006", "KTX2-6008"},
    ),
    ("descriptorBlockSize too big", "cube", orr("<H", BLK + 6, 0x100), {"KTX2-6007", "KTX2-6008"}),
    (
        "descriptorBlockSize not 24 + 16 n",
        "cube",
        rebuilt(dfd=_dfd_with(_DFD97[4:10] + b"\x60\0" + _DFD97[12:], b"\0" * 8)),
        {"KTX2-6009"},
    ),
    (
        "basic block shorter than 24",
        "cube",
        rebuilt(dfd=_dfd_with(struct.pack("<2I", 0, 2 | 16 << 16), b"\0" * 8)),
        {"KTX2-6010"},
    ),
    ("versionNumber", "cube", put("<H", BLK + 4, 1), {"KTX2-6011"}),
    ("transferFunction undefined", "cube", put("B", BLK + 10, 20), {"KTX2-6012"}),
    ("sRGB format, linear transfer", "srgb", put("B", BLK3 + 10, 1), {"KTX2-6013", "KTX2-6108"}),
    ("UNORM format, sRGB transfer", "rgba8", put("B", BLK3 + 10, 2), {"KTX2-6014", "KTX2-6109"}),
    ("colorModel", "cube", put("B", BLK + 8, 2), {"KTX2-6015"}),
    ("colorModel of a block format", "bc6h", put("B", 80 + 24 + 4 + 8, 1), {"KTX2-6016"}),
    ("colorPrimaries undefined", "cube", put("B", BLK + 9, 12), {"KTX2-6019"}),
    ("colorPrimaries BT2020 (allowed)", "cube", put("B", BLK + 9, 4), set()),
    ("flags premultiplied (allowed)", "cube", put("B", BLK + 11, 1), set()),
    ("flags undefined bit", "cube", put("B", BLK + 11, 2), {"KTX2-C004"}),
    ("texelBlockDimension", "cube", put("B", BLK + 12, 3), {"KTX2-C003"}),
    ("bytesPlane0", "cube", put("B", BLK + 16, 16), {"KTX2-6021"}),
    ("bytesPlane1", "cube", put("B", BLK + 17, 8), {"KTX2-6021"}),
    (
        "sample count",
        "cube",
        rebuilt(dfd=struct.pack("<I", 4 + 72) + _DFD97[4:10] + b"\x48\0" + _DFD97[12:76]),
        {"KTX2-6025"},
    ),
    ("sample bitOffset", "cube", put("<H", SMP, 16), {"KTX2-6028"}),
    ("sample bitLength", "cube", put("B", SMP + 2, 31), {"KTX2-6028"}),
    ("sample channelId", "cube", put("B", SMP + 3, 0xC1), {"KTX2-6028"}),
    ("sample channelId not in the model", "cube", put("B", SMP + 3, 0xC3), {"KTX2-6028", "KTX2-6101"}),
    ("sample float qualifier", "cube", put("B", SMP + 3, 0x40), {"KTX2-6028"}),
    ("sample signed qualifier", "cube", put("B", SMP + 3, 0x80), {"KTX2-6028"}),
    ("sample exponent qualifier", "cube", put("B", SMP + 3, 0xE0), {"KTX2-6028"}),
    ("samplePosition", "cube", put("B", SMP + 4, 1), {"KTX2-6028"}),
    ("sampleLower", "cube", put("<I", SMP + 8, 0), {"KTX2-6028"}),
    ("sampleUpper", "cube", put("<I", SMP + 12, 0x3C00), {"KTX2-6028"}),
    ("LINEAR qualifier, linear transfer", "cube", put("B", SMP + 3, 0xD0), {"KTX2-6108"}),
    ("sRGB alpha without LINEAR", "srgb", orr("B", BLK3 + 24 + 48 + 3, 0x10, clear=True), {"KTX2-6109"}),
    # key/value data
    ("entry shorter than 6 bytes", "cube", rebuilt(kvd=kv(ORIENT, KW) + b"\0" * 4), {"KTX2-7002"}),
    ("keyAndValueByteLength too large", "cube", rebuilt(kvd=kv(ORIENT) + b"\xff\0\0\0" + kv(KW)[4:]), {"KTX2-7003"}),
    ("keyAndValueByteLength < 2", "cube", rebuilt(kvd=kv(ORIENT, KW) + b"\1\0\0\0a\0\0\0"), {"KTX2-7004"}),
    ("key without NUL", "cube", rebuilt(kvd=kv(ORIENT, KW) + b"\3\0\0\0zzz\0"), {"KTX2-7005", "KTX2-7010"}),
    ("key with a BOM", "cube", rebuilt(kvd=kv(ORIENT, KW, (b"\xef\xbb\xbfz", b"1\0"))), {"KTX2-7006", "KTX2-7010"}),
    ("key not UTF-8", "cube", rebuilt(kvd=kv(ORIENT, KW, (b"z\xff", b"1\0"))), {"KTX2-7007", "KTX2-7010"}),
    ("last padding missing", "cube", rebuilt(kvd=kv(ORIENT, KW, (b"zz", b"1\0"))[:-3]), {"KTX2-7008", "KTX2-7010"}),
    ("reserved KTX key", "cube", rebuilt(kvd=kv((b"KTXfoo", b"1\0"), ORIENT, KW)), {"KTX2-7009"}),
    ("custom key", "flat", rebuilt(kvd=kv(WRITER, (b"myapp", b"1\0"))), {"KTX2-7010"}),
    ("valuePadding not zero", "cube", rebuilt(kvd=kv(ORIENT, KW, pad=b"\1\0\0")), {"KTX2-7011"}),
    ("keys out of order", "cube", rebuilt(kvd=kv(KW, ORIENT)), {"KTX2-7012"}),
    ("duplicate key", "cube", rebuilt(kvd=kv(ORIENT, KW, KW)), {"KTX2-7013"}),
    ("empty key", "cube", rebuilt(kvd=kv((b"", b"x\0"), ORIENT, KW)), {"KTX2-7013"}),
    (
        "cubemapIncomplete high bits",
        "array",
        rebuilt(kvd=kv((b"KTXcubemapIncomplete", b"\x47"), WRITER)),
        {"KTX2-7101"},
    ),
    (
        "cubemapIncomplete all faces",
        "array",
        rebuilt(kvd=kv((b"KTXcubemapIncomplete", b"\x3f"), WRITER)),
        {"KTX2-7102"},
    ),
    ("cubemapIncomplete no face", "array", rebuilt(kvd=kv((b"KTXcubemapIncomplete", b"\0"), WRITER)), {"KTX2-7103"}),
    ("cubemapIncomplete layers", "array", rebuilt(kvd=kv((b"KTXcubemapIncomplete", b"\x0f"), WRITER)), {"KTX2-7104"}),
    (
        "cubemapIncomplete on a cube",
        "cube",
        rebuilt(kvd=kv((b"KTXcubemapIncomplete", b"\7"), ORIENT, KW)),
        {"KTX2-7105"},
    ),
    ("cubemapIncomplete size", "array", rebuilt(kvd=kv((b"KTXcubemapIncomplete", b"\7\0"), WRITER)), {"KTX2-7106"}),
    (
        "animData with cubemapIncomplete",
        "array",
        rebuilt(kvd=kv((b"KTXanimData", b"\0" * 12), (b"KTXcubemapIncomplete", b"\7"), WRITER)),
        {"KTX2-7130"},
    ),
    ("orientation without NUL", "cube", rebuilt(kvd=kv((b"KTXorientation", b"rd"), KW)), {"KTX2-7107"}),
    ("orientation 3 letters on 2-D", "flat", rebuilt(kvd=kv((b"KTXorientation", b"rdi\0"), WRITER)), {"KTX2-7108"}),
    ("orientation letter", "flat", rebuilt(kvd=kv((b"KTXorientation", b"xd\0"), WRITER)), {"KTX2-7109"}),
    ("orientation ru on 2-D (allowed)", "flat", rebuilt(kvd=kv((b"KTXorientation", b"ru\0"), WRITER)), set()),
    ("cube orientation ru", "cube", rebuilt(kvd=kv((b"KTXorientation", b"ru\0"), KW)), {"KTX2-C005"}),
    ("glFormat size", "undefined", rebuilt(kvd=kv((b"KTXglFormat", b"\0" * 8), WRITER), block_bytes=8), {"KTX2-7110"}),
    ("glFormat with a vkFormat", "flat", rebuilt(kvd=kv((b"KTXglFormat", b"\0" * 12), WRITER)), {"KTX2-7111"}),
    (
        "dxgiFormat size",
        "undefined",
        rebuilt(kvd=kv((b"KTXdxgiFormat__", b"\0" * 2), WRITER), block_bytes=8),
        {"KTX2-7113"},
    ),
    ("dxgiFormat with a vkFormat", "flat", rebuilt(kvd=kv((b"KTXdxgiFormat__", b"\0" * 4), WRITER)), {"KTX2-7114"}),
    (
        "metalPixelFormat size",
        "undefined",
        rebuilt(kvd=kv((b"KTXmetalPixelFormat", b"\0" * 2), WRITER), block_bytes=8),
        {"KTX2-7115"},
    ),
    (
        "metalPixelFormat with a vkFormat",
        "flat",
        rebuilt(kvd=kv((b"KTXmetalPixelFormat", b"\0" * 4), WRITER)),
        {"KTX2-7116"},
    ),
    ("swizzle without NUL", "flat", rebuilt(kvd=kv((b"KTXswizzle", b"rgba0"), WRITER)), {"KTX2-7117"}),
    ("swizzle size", "flat", rebuilt(kvd=kv((b"KTXswizzle", b"rgb\0"), WRITER)), {"KTX2-7118"}),
    ("swizzle letter", "flat", rebuilt(kvd=kv((b"KTXswizzle", b"rgbx\0"), WRITER)), {"KTX2-7119"}),
    ("writer without NUL", "flat", rebuilt(kvd=kv((b"KTXwriter", b"me"))), {"KTX2-7122"}),
    ("writer not UTF-8", "flat", rebuilt(kvd=kv((b"KTXwriter", b"\xff\0"))), {"KTX2-7123"}),
    ("writerScParams without writer", "flat", rebuilt(kvd=kv((b"KTXwriterScParams", b"-x\0"))), {"KTX2-7124"}),
    ("no writer", "flat", rebuilt(kvd=kv((b"myapp", b"1\0"))), {"KTX2-7125", "KTX2-7010"}),
    ("writerScParams without NUL", "flat", rebuilt(kvd=kv(WRITER, (b"KTXwriterScParams", b"-x"))), {"KTX2-7126"}),
    ("writerScParams not UTF-8", "flat", rebuilt(kvd=kv(WRITER, (b"KTXwriterScParams", b"\xff\0"))), {"KTX2-7127"}),
    ("animData size", "array", rebuilt(kvd=kv((b"KTXanimData", b"\0" * 8), WRITER)), {"KTX2-7128"}),
    ("animData on a non-array", "flat", rebuilt(kvd=kv((b"KTXanimData", b"\0" * 12), WRITER)), {"KTX2-7129"}),
    ("astcDecodeMode without NUL", "flat", rebuilt(kvd=kv((b"KTXastcDecodeMode", b"rgb9e5"), WRITER)), {"KTX2-7131"}),
    ("astcDecodeMode value", "flat", rebuilt(kvd=kv((b"KTXastcDecodeMode", b"foo\0"), WRITER)), {"KTX2-7132"}),
    ("mapRange size", "flat", rebuilt(kvd=kv((b"KTXmapRange", b"\0" * 4), WRITER)), {"KTX2-7136"}),
]


@pytest.mark.parametrize(("name", "base", "mutation", "expected"), KTX2_MUTATIONS, ids=[r[0] for r in KTX2_MUTATIONS])
def test_each_ktx2_rule_broken_once_is_caught(name, base, mutation, expected, bases):
    data = bytearray(bases[base])
    result = mutation(data)
    data = bytes(result if result is not None else data)
    before = rules_of(K.check_ktx2(bases[base]))
    after = rules_of(K.check_ktx2(data))
    assert after - (before - expected) == expected, K.check_ktx2(data)


DDS_MUTATIONS = [
    ("magic", "dds", put("B", 0, 0x64), {"DDS-001"}),
    ("header truncated", "dds", _truncate(100), {"DDS-002"}),
    ("DX10 header truncated", "dds", _truncate(140), {"DDS-002"}),
    ("dwSize", "dds", put("<I", 4, 120), {"DDS-003"}),
    ("ddspf.dwSize", "dds", put("<I", 76, 24), {"DDS-004"}),
    ("no DDSD_CAPS", "dds", orr("<I", 8, D.DDSD_CAPS, clear=True), {"DDS-005"}),
    ("no DDSD_PIXELFORMAT", "dds", orr("<I", 8, D.DDSD_PIXELFORMAT, clear=True), {"DDS-005"}),
    ("no DDSD_MIPMAPCOUNT", "dds", orr("<I", 8, D.DDSD_MIPMAPCOUNT, clear=True), {"DDS-006"}),
    ("PITCH and LINEARSIZE", "dds", orr("<I", 8, D.DDSD_LINEARSIZE), {"DDS-007"}),
    (
        "LINEARSIZE on an uncompressed format",
        "dds",
        cat(orr("<I", 8, D.DDSD_PITCH, clear=True), orr("<I", 8, D.DDSD_LINEARSIZE)),
        {"DDS-008"},
    ),
    ("pitch", "dds", put("<I", 20, 65), {"DDS-009"}),
    ("height 0", "dds1", put("<I", 12, 0), {"DDS-010", "DDS-011"}),
    ("faces not square", "dds", put("<I", 12, 4), {"DDS-011", "DDS-024"}),
    ("no DDSCAPS_TEXTURE", "dds", orr("<I", 108, D.DDSCAPS_TEXTURE, clear=True), {"DDS-012"}),
    ("no DDSCAPS_COMPLEX", "dds", orr("<I", 108, D.DDSCAPS_COMPLEX, clear=True), {"DDS-013"}),
    ("no DDSCAPS_MIPMAP", "dds", orr("<I", 108, D.DDSCAPS_MIPMAP, clear=True), {"DDS-014"}),
    ("a face missing", "dds", orr("<I", 112, 0x400, clear=True), {"DDS-015"}),
    ("legacy cube with a face missing", "legacy", orr("<I", 112, 0x8000, clear=True), {"DDS-015"}),
    ("no DDSCAPS2_CUBEMAP with TEXTURECUBE", "dds", orr("<I", 112, D.DDSCAPS2_CUBEMAP, clear=True), {"DDS-016"}),
    ("cube with DDSD_DEPTH", "dds", orr("<I", 8, D.DDSD_DEPTH), {"DDS-017"}),
    ("cube with DDSCAPS2_VOLUME", "dds", orr("<I", 112, D.DDSCAPS2_VOLUME), {"DDS-017"}),
    ("too many levels", "dds", put("<I", 28, 5), {"DDS-018"}),
    ("dxgiFormat unknown", "dds", put("<I", 128, 200), {"DDS-019", "DDS-C01"}),
    ("dxgiFormat palettized", "dds", put("<I", 128, 113), {"DDS-019", "DDS-C01"}),
    ("resourceDimension", "dds", put("<I", 132, 7), {"DDS-020", "DDS-021"}),
    ("cube as TEXTURE3D", "dds", put("<I", 132, 4), {"DDS-021", "DDS-026"}),
    ("arraySize 0", "dds", put("<I", 140, 0), {"DDS-022"}),
    ("alpha mode 5", "dds", put("<I", 144, 5), {"DDS-023"}),
    ("miscFlags2 other bits", "dds", put("<I", 144, 0x14), {"DDS-023"}),
    ("alpha mode premultiplied (allowed)", "dds", put("<I", 144, 2), set()),
    ("a byte too many", "dds", _append(b"\0"), {"DDS-024"}),
    ("a byte short", "dds", _truncate(-1), {"DDS-024"}),
    ("legacy file a byte short", "legacy", _truncate(-1), {"DDS-024"}),
    ("beyond Direct3D limits", "dds", put("<I", 140, 4096), {"DDS-025", "DDS-024"}),
    ("legacy pixel format unknown", "legacy", put("<I", 92, 0xFF00), {"DDS-C01"}),
]


@pytest.mark.parametrize(("name", "base", "mutation", "expected"), DDS_MUTATIONS, ids=[r[0] for r in DDS_MUTATIONS])
def test_each_dds_rule_broken_once_is_caught(name, base, mutation, expected, bases):
    data = bytearray(bases[base])
    result = mutation(data)
    data = bytes(result if result is not None else data)
    assert rules_of(D.check_dds(data)) == expected, D.check_dds(data)


def test_every_rule_has_a_mutation_and_a_line_in_the_docs():
    covered = set().union(*(r[3] for r in KTX2_MUTATIONS))
    covered |= set().union(*(r[3] for r in DDS_MUTATIONS))
    assert set(K.RULES) | set(D.RULES) == covered
    docs = (ROOT / "docs" / "container-rules.md").read_text()
    assert [rule for rule in [*K.RULES, *D.RULES] if f"`{rule}`" not in docs] == []


def test_corrupt_bytes_never_make_a_checker_raise(bases):
    rng = np.random.default_rng(11)
    for name, good in bases.items():
        check = D.check_dds if name.startswith(("dds", "legacy")) else K.check_ktx2
        for _ in range(60):
            data = bytearray(good)
            for at in rng.integers(0, len(data), 3):
                data[at] = rng.integers(0, 256)
            check(bytes(data))
            check(bytes(data[: rng.integers(0, len(data))]))
        check(b"")


# ---------------------------------------------------------------------------------------------
# cubebake inspect --validate


@pytest.mark.broken_containers
def test_validate_cli_reports_each_broken_rule_and_exits_1(bases, tmp_path):
    good, bad, bad_dds = tmp_path / "good.ktx2", tmp_path / "broken_bad.ktx2", tmp_path / "broken_bad.dds"
    good.write_bytes(bases["cube"])
    data = bytearray(bases["cube"])
    struct.pack_into("<I", data, 16, 4)
    struct.pack_into("B", data, 0, 0)  # and the identifier: told by the extension
    bad.write_bytes(data)
    bad_dds.write_bytes(bases["dds"][:-1])
    runner = CliRunner()
    ok = runner.invoke(main, ["inspect", "--validate", str(good)])
    assert ok.exit_code == 0
    assert ok.output.splitlines() == [
        f"{good}: KTX2-7010 warning: custom key 'cubebake'",
        f"{good}: valid KTX2 (0 errors, 1 warning)",
    ]
    broken = runner.invoke(main, ["inspect", "--validate", str(good), str(bad), str(bad_dds)])
    assert broken.exit_code == 1
    lines = broken.output.strip().splitlines()
    assert lines[2].startswith(f"{bad}: KTX2-2001 error: ") and lines[3] == f"{bad}: INVALID KTX2 (1 error, 0 warnings)"
    assert lines[4].startswith(f"{bad_dds}: DDS-024 error: the file is truncated")
    as_json = json.loads(runner.invoke(main, ["inspect", "--validate", "--json", str(good), str(bad_dds)]).output)
    assert as_json["valid"] is False and [f["valid"] for f in as_json["files"]] == [True, False]
    assert as_json["files"][0]["findings"] == [
        {"rule": "KTX2-7010", "severity": "warning", "message": "custom key 'cubebake'"}
    ]
    assert validate_file(bad_dds)["findings"][0]["rule"] == "DDS-024"


def test_validate_cli_on_files_it_cannot_check(tmp_path):
    (tmp_path / "x.txt").write_text("hello")
    runner = CliRunner()
    result = runner.invoke(main, ["inspect", "--validate", str(tmp_path / "x.txt"), str(tmp_path / "nope.dds")])
    assert result.exit_code == 1
    assert "x.txt: --validate checks DDS and KTX2 files" in result.output
    assert "nope.dds: texture file not found" in result.output
    two = runner.invoke(main, ["inspect", str(tmp_path / "a.dds"), str(tmp_path / "b.dds")])
    assert two.exit_code == 2 and "inspect reads one FILE (several only with --validate)" in two.output


def test_the_after_test_check_catches_what_the_reader_accepts(bases, tmp_path):
    """conftest's check of each test's files: a file the strict reader accepts (it lets the colour
    primaries differ) but that breaks a rule is reported; files the reader refuses are a test's
    deliberate breakage and are not."""
    from conftest import container_rule_problems

    from cubebake.io.texture import read_texture

    data = bytearray(bases["cube"])
    data[BLK + 9] = 12  # colorPrimaries: not a defined value
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "primaries.ktx2").write_bytes(data)
    (tmp_path / "refused.dds").write_bytes(bases["dds"][:-1])
    (tmp_path / "good.dds").write_bytes(bases["dds"])
    read_texture(tmp_path / "sub" / "primaries.ktx2")  # accepted
    assert container_rule_problems(tmp_path) == [
        "sub/primaries.ktx2: KTX2-6019 error: colorPrimaries 12 is not defined (0 .. 11)"
    ]
    (tmp_path / "sub" / "primaries.ktx2").unlink()  # the suite's own check would fail this test
