"""The rules of a valid KTX 2.0 file, checked from its bytes alone: :func:`check_ktx2`.

A stand-in for the Khronos validator (``ktx validate`` of KTX-Software, tools/ktx/validate.cpp),
which cannot be installed everywhere. Rule ids are the validator's issue numbers (``KTX2-3012`` is
its 3012, "typeSize mismatch"), so a finding can be looked up in either tool; rules the KTX 2.0
specification states but the validator does not check have ids ``KTX2-C...``. docs/container-rules.md
lists every rule with the section it comes from.

Sources (facts only; no code is shared with either):

- KTX File Format Specification 2.0 (KhronosGroup/KTX-Specification, ktxspec.adoc): File
  Structure, Field Descriptions, Index, Level Index, Data Format Descriptor / Restrictions,
  Key/Value Data, Mip Level Array, Predefined Key/Value Pairs.
- Khronos Data Format Specification 1.3 (KhronosGroup/DataFormat, df.txt): the basic descriptor
  block (chapter 5) and its example descriptors (E5B9G9R9, BC6H unsigned, 16-bit float).
- The validator's checks (validate.cpp) and messages (validation_messages.h), and libktx's
  ``vk2dfd`` (external/dfdutils), whose descriptor the validator compares samples against.

This module reads nothing of cubebake's writers: the expected descriptor of each format is
written out below from the Data Format Specification, so a writer that builds it wrongly fails.
Formats outside :data:`FORMATS` are checked for everything but their descriptor's contents, the
typeSize and the exact level sizes (a warning, KTX2-C001, says so).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

IDENTIFIER = bytes([0xAB, 0x4B, 0x54, 0x58, 0x20, 0x32, 0x30, 0xBB, 0x0D, 0x0A, 0x1A, 0x0A])
HEADER_SIZE = 80
LEVEL_ENTRY = 24

# Data Format Specification 1.3 enumerants (chapter 5; headers/khr_df.h)
MODEL_RGBSDA, MODEL_YUVSDA, MODEL_BC6H, MODEL_ETC1S = 1, 2, 133, 163
PRIMARIES_BT709, PRIMARIES_MAX_KNOWN = 1, 11  # ADOBERGB = 11 is the last defined value
TRANSFER_UNSPECIFIED, TRANSFER_LINEAR, TRANSFER_SRGB, TRANSFER_MAX_KNOWN = 0, 1, 2, 19  # HLG_UNNORMALIZED_OETF
VERSION_1_3 = 2
FLAG_ALPHA_PREMULTIPLIED = 1
Q_LINEAR, Q_EXPONENT, Q_SIGNED, Q_FLOAT = 0x10, 0x20, 0x40, 0x80
R, G, B, A = 0, 1, 2, 15
F32_ZERO, F32_ONE, F32_MINUS_ONE = 0x00000000, 0x3F800000, 0xBF800000

# supercompressionScheme (KTX spec, supercompressionScheme table)
SC_NONE, SC_BASIS_LZ, SC_ZSTD, SC_ZLIB, SC_UASTC_HDR_6X6 = 0, 1, 2, 3, 4
SC_WITH_GLOBAL_DATA = (SC_BASIS_LZ, SC_UASTC_HDR_6X6)
SC_VENDOR_RANGE = (0x10000, 0x1FFFF)


@dataclass(frozen=True)
class Finding:
    """One broken rule: its id, "error" or "warning", and what was found."""

    rule: str
    severity: str
    message: str

    def as_dict(self) -> dict:
        return {"rule": self.rule, "severity": self.severity, "message": self.message}


@dataclass(frozen=True)
class Rule:
    id: str
    severity: str
    summary: str
    source: str


def _rules(*rows: tuple[str, str, str, str]) -> dict[str, Rule]:
    return {row[0]: Rule(*row) for row in rows}


_SPEC = "KTX 2.0 spec"
_DF = "Data Format spec 1.3"
# fmt: off
RULES: dict[str, Rule] = _rules(
    ("KTX2-1003", "error", "the file ends before a section its header points to", f"{_SPEC}, File Structure"),
    ("KTX2-2001", "error", "the first 12 bytes are the KTX 2.0 identifier", f"{_SPEC}, identifier"),
    ("KTX2-3001", "error", "vkFormat is not one of the prohibited formats", f"{_SPEC}, vkFormat, Prohibited Formats"),
    ("KTX2-3002", "error", "vkFormat is a VkFormat value", f"{_SPEC}, vkFormat"),
    ("KTX2-3003", "warning", "vkFormat is a known (non-extension) format", f"{_SPEC}, vkFormat"),
    ("KTX2-3005", "error", "typeSize is 1 for block-compressed formats and VK_FORMAT_UNDEFINED", f"{_SPEC}, typeSize"),
    ("KTX2-3006", "error", "pixelWidth is not 0", f"{_SPEC}, pixelWidth, pixelHeight, pixelDepth"),
    ("KTX2-3007", "error", "pixelHeight is not 0 for block-compressed formats", f"{_SPEC}, pixelWidth, pixelHeight, pixelDepth"),
    ("KTX2-3008", "error", "a cube map (faceCount 6) has pixelHeight = pixelWidth", f"{_SPEC}, pixelWidth, pixelHeight, pixelDepth"),
    ("KTX2-3009", "error", "pixelHeight is not 0 when pixelDepth is not 0", f"{_SPEC}, Texture Type"),
    ("KTX2-3012", "error", "typeSize is the format's component size (PACKxx: xx / 8)", f"{_SPEC}, typeSize"),
    ("KTX2-3013", "error", "a cube map has pixelDepth 0", f"{_SPEC}, pixelWidth, pixelHeight, pixelDepth"),
    ("KTX2-3015", "error", "faceCount is 6 (cube maps) or 1", f"{_SPEC}, faceCount"),
    ("KTX2-3016", "error", "levelCount <= floor(log2(max(width, height, depth))) + 1", f"{_SPEC}, levelCount"),
    ("KTX2-3017", "error", "levelCount is not 0 for block-compressed formats", f"{_SPEC}, levelCount"),
    ("KTX2-3018", "warning", "supercompressionScheme is not in the vendor range (cannot be checked)", f"{_SPEC}, supercompressionScheme"),
    ("KTX2-3019", "error", "supercompressionScheme is a defined scheme (0 .. 4) or a vendor scheme", f"{_SPEC}, supercompressionScheme"),
    ("KTX2-3020", "error", "the file has a Data Format Descriptor (dfdByteOffset and dfdByteLength not 0)", f"{_SPEC}, File Structure"),
    ("KTX2-3021", "error", "dfdByteOffset is the end of the level index", f"{_SPEC}, File Structure; dfdByteOffset"),
    ("KTX2-3022", "error", "kvdByteOffset is the end of the DFD (4-aligned)", f"{_SPEC}, File Structure; kvdByteOffset"),
    ("KTX2-3023", "error", "kvdByteOffset is 0 when kvdByteLength is 0", f"{_SPEC}, kvdByteOffset"),
    ("KTX2-3024", "error", "sgdByteOffset is the end of the key/value data, 8-aligned", f"{_SPEC}, supercompressionGlobalData"),
    ("KTX2-3025", "error", "sgdByteOffset is 0 when sgdByteLength is 0", f"{_SPEC}, sgdByteOffset"),
    ("KTX2-3026", "error", "schemes with global data (BasisLZ, UASTC HDR 6x6) have sgdByteLength > 0", f"{_SPEC}, sgdByteLength"),
    ("KTX2-3027", "error", "schemes without global data have sgdByteLength 0", f"{_SPEC}, sgdByteLength"),
    ("KTX2-3028", "error", "dfdByteLength = kvdByteOffset - dfdByteOffset when there is key/value data", f"{_SPEC}, dfdByteLength"),
    ("KTX2-4001", "error", "the level index is ordered largest level first", f"{_SPEC}, Level Index"),
    ("KTX2-4002", "error", "level data is stored smallest level first (byteOffset decreases with the index)", f"{_SPEC}, levelCount; Mip Level Array"),
    ("KTX2-4003", "error", "byteOffset is a multiple of lcm(texel block size, 4)", f"{_SPEC}, mipPadding"),
    ("KTX2-4004", "error", "byteOffset is where the previous (smaller) level ends, plus mipPadding", f"{_SPEC}, Level Index; mipPadding"),
    ("KTX2-4005", "error", "byteLength is the level's size from the format, the dimensions, faces and layers", f"{_SPEC}, levels[p].byteLength; levelImages"),
    ("KTX2-4006", "error", "uncompressedByteLength = byteLength when supercompressionScheme is 0", f"{_SPEC}, levels[p].uncompressedByteLength"),
    ("KTX2-4007", "error", "uncompressedByteLength is 0 for BasisLZ", f"{_SPEC}, levels[p].uncompressedByteLength"),
    ("KTX2-4010", "error", "uncompressedByteLength is divisible by faceCount * max(1, layerCount)", f"{_SPEC}, levels[p].uncompressedByteLength"),
    ("KTX2-6001", "error", "dfdTotalSize = dfdByteLength", f"{_SPEC}, dfdByteLength; dfdTotalSize"),
    ("KTX2-6003", "warning", "every descriptor block is a known one", f"{_DF}, Descriptor block"),
    ("KTX2-6004", "error", "the DFD ends with a whole descriptor block header (8 bytes)", f"{_DF}, Descriptor block"),
    ("KTX2-6005", "warning", "there is one basic descriptor block", f"{_SPEC}, Data Format Descriptor"),
    ("KTX2-6006", "error", "descriptorBlockSize >= 8", f"{_DF}, descriptorBlockSize"),
    ("KTX2-6007", "error", "descriptorBlockSize fits in the DFD", f"{_DF}, descriptorBlockSize"),
    ("KTX2-6008", "error", "the first descriptor block is the Khronos basic block (vendorId 0, descriptorType 0)", f"{_SPEC}, Data Format Descriptor"),
    ("KTX2-6009", "error", "the basic block's descriptorBlockSize is 24 + 16 x samples", f"{_DF}, descriptorBlockSize"),
    ("KTX2-6010", "error", "the basic block's descriptorBlockSize is at least 24", f"{_DF}, descriptorBlockSize"),
    ("KTX2-6011", "error", "versionNumber is KHR_DF_VERSIONNUMBER_1_3 (2)", f"{_DF}, versionNumber; {_SPEC}, Data Format Descriptor"),
    ("KTX2-6012", "error", "transferFunction is a defined value (0 .. 19)", f"{_DF}, transferFunction"),
    ("KTX2-6013", "error", "sRGB formats have transferFunction KHR_DF_TRANSFER_SRGB", f"{_SPEC}, DFD Restrictions"),
    ("KTX2-6014", "error", "formats with an sRGB variant do not have transferFunction SRGB", f"{_SPEC}, DFD Restrictions"),
    ("KTX2-6015", "error", "colorModel is KHR_DF_MODEL_RGBSDA for uncompressed formats", f"{_SPEC}, DFD Restrictions"),
    ("KTX2-6016", "error", "colorModel is the block-compressed format's model (e.g. BC6H = 133)", f"{_SPEC}, DFD Restrictions; {_DF}, colorModel for compressed formats"),
    ("KTX2-6019", "error", "colorPrimaries is a defined value (0 .. 11)", f"{_DF}, colorPrimaries"),
    ("KTX2-6021", "error", "bytesPlane0..7 are the format's (bytesPlane0 = texel block bytes, others 0)", f"{_SPEC}, DFD Restrictions"),
    ("KTX2-6025", "error", "the basic block has the format's number of samples", f"{_SPEC}, DFD Restrictions"),
    ("KTX2-6028", "error", "each sample's bitOffset, bitLength, channelId, qualifiers (float, signed, exponent), samplePosition and sampleLower/Upper are the format's", f"{_SPEC}, DFD Restrictions; {_DF}, Sample information"),
    ("KTX2-6101", "error", "each sample's channelId is a channel of the colorModel", f"{_DF}, colorModel"),
    ("KTX2-6108", "error", "no sample has the LINEAR qualifier when transferFunction is LINEAR or UNSPECIFIED", f"{_SPEC}, DFD Restrictions"),
    ("KTX2-6109", "error", "with a non-linear transferFunction the alpha sample, and only it, has the LINEAR qualifier", f"{_SPEC}, DFD Restrictions"),
    ("KTX2-7002", "error", "key/value data ends with whole entries (at least 6 bytes each)", f"{_SPEC}, Key/Value Data"),
    ("KTX2-7003", "error", "keyAndValueByteLength fits in the key/value data", f"{_SPEC}, keyAndValueByteLength"),
    ("KTX2-7004", "error", "keyAndValueByteLength is at least 2", f"{_SPEC}, keyAndValueByteLength"),
    ("KTX2-7005", "error", "each key is NUL-terminated", f"{_SPEC}, keyAndValue"),
    ("KTX2-7006", "error", "keys have no byte order mark", f"{_SPEC}, keyAndValue"),
    ("KTX2-7007", "error", "keys are UTF-8", f"{_SPEC}, keyAndValue"),
    ("KTX2-7008", "error", "kvdByteLength is the sum of the entries and their padding", f"{_SPEC}, Key/Value Data"),
    ("KTX2-7009", "error", "keys starting KTX or ktx are ones the spec defines", f"{_SPEC}, keyAndValue"),
    ("KTX2-7010", "warning", "a key the spec does not define (custom metadata: allowed)", f"{_SPEC}, keyAndValue"),
    ("KTX2-7011", "error", "padding bytes (valuePadding, mipPadding, between sections) are 0", f"{_SPEC}, valuePadding; mipPadding; File Structure align()"),
    ("KTX2-7012", "error", "entries are sorted by key (Unicode code points = UTF-8 byte order)", f"{_SPEC}, Key/Value Data"),
    ("KTX2-7013", "error", "keys are not empty and appear once", f"{_SPEC}, Key/Value Data"),
    ("KTX2-7101", "error", "KTXcubemapIncomplete's two high bits are 0", f"{_SPEC}, KTXcubemapIncomplete"),
    ("KTX2-7102", "warning", "KTXcubemapIncomplete does not mark all six faces (then it is not needed)", f"{_SPEC}, KTXcubemapIncomplete"),
    ("KTX2-7103", "error", "KTXcubemapIncomplete marks at least one face", f"{_SPEC}, KTXcubemapIncomplete"),
    ("KTX2-7104", "error", "with KTXcubemapIncomplete, layerCount is a multiple of the faces present", f"{_SPEC}, KTXcubemapIncomplete"),
    ("KTX2-7105", "error", "with KTXcubemapIncomplete, faceCount is 1", f"{_SPEC}, KTXcubemapIncomplete"),
    ("KTX2-7106", "error", "KTXcubemapIncomplete's value is 1 byte", f"{_SPEC}, KTXcubemapIncomplete"),
    ("KTX2-7107", "error", "KTXorientation's value is NUL-terminated", f"{_SPEC}, KTXorientation"),
    ("KTX2-7108", "error", "KTXorientation has one letter per dimension (cube maps: 2)", f"{_SPEC}, KTXorientation"),
    ("KTX2-7109", "error", "KTXorientation matches /^[rl]$/, /^[rl][du]$/ or /^[rl][du][oi]$/", f"{_SPEC}, KTXorientation"),
    ("KTX2-7110", "error", "KTXglFormat's value is 12 bytes", f"{_SPEC}, KTXglFormat"),
    ("KTX2-7111", "error", "KTXglFormat only with vkFormat VK_FORMAT_UNDEFINED", f"{_SPEC}, KTXglFormat"),
    ("KTX2-7113", "error", "KTXdxgiFormat__'s value is 4 bytes", f"{_SPEC}, KTXdxgiFormat__"),
    ("KTX2-7114", "error", "KTXdxgiFormat__ only with vkFormat VK_FORMAT_UNDEFINED", f"{_SPEC}, KTXdxgiFormat__"),
    ("KTX2-7115", "error", "KTXmetalPixelFormat's value is 4 bytes", f"{_SPEC}, KTXmetalPixelFormat"),
    ("KTX2-7116", "error", "KTXmetalPixelFormat only with vkFormat VK_FORMAT_UNDEFINED", f"{_SPEC}, KTXmetalPixelFormat"),
    ("KTX2-7117", "error", "KTXswizzle's value is NUL-terminated", f"{_SPEC}, KTXswizzle"),
    ("KTX2-7118", "error", "KTXswizzle's value is 5 bytes", f"{_SPEC}, KTXswizzle"),
    ("KTX2-7119", "error", "KTXswizzle matches /^[rgba01]{4}$/", f"{_SPEC}, KTXswizzle"),
    ("KTX2-7122", "error", "KTXwriter's value is NUL-terminated", f"{_SPEC}, KTXwriter"),
    ("KTX2-7123", "error", "KTXwriter's value is UTF-8", f"{_SPEC}, KTXwriter"),
    ("KTX2-7124", "error", "KTXwriter is present when KTXwriterScParams is", f"{_SPEC}, KTXwriterScParams"),
    ("KTX2-7125", "warning", "KTXwriter is present (writers are strongly encouraged to name themselves)", f"{_SPEC}, KTXwriter"),
    ("KTX2-7126", "error", "KTXwriterScParams's value is NUL-terminated", f"{_SPEC}, KTXwriterScParams"),
    ("KTX2-7127", "error", "KTXwriterScParams's value is UTF-8", f"{_SPEC}, KTXwriterScParams"),
    ("KTX2-7128", "error", "KTXanimData's value is 12 bytes", f"{_SPEC}, KTXanimData"),
    ("KTX2-7129", "error", "KTXanimData only on array textures (layerCount > 0)", f"{_SPEC}, KTXanimData"),
    ("KTX2-7130", "error", "KTXanimData and KTXcubemapIncomplete are not both present", f"{_SPEC}, KTXcubemapIncomplete"),
    ("KTX2-7131", "error", "KTXastcDecodeMode's value is NUL-terminated", f"{_SPEC}, KTXastcDecodeMode"),
    ("KTX2-7132", "error", "KTXastcDecodeMode is rgb9e5 or unorm8", f"{_SPEC}, KTXastcDecodeMode"),
    ("KTX2-7136", "error", "KTXmapRange's value is 8 bytes", f"{_SPEC}, KTXmapRange"),
    ("KTX2-C001", "warning", "vkFormat is one this checker has the expected descriptor of (else DFD samples, typeSize and level sizes are not checked)", "this checker's format table"),
    ("KTX2-C002", "error", "the file ends where the largest level ends (no bytes after the mip level array)", f"{_SPEC}, levels[p].byteLength (size of the image data to the end of the file)"),
    ("KTX2-C003", "error", "texelBlockDimension0..3 are the format's block size minus one", f"{_SPEC}, DFD Restrictions"),
    ("KTX2-C004", "error", "flags has no bits but KHR_DF_FLAG_ALPHA_PREMULTIPLIED (the only one defined)", f"{_DF}, flags"),
    ("KTX2-C005", "error", "cube map faces are oriented rd: KTXorientation, when present, is \"rd\"", f"{_SPEC}, faceCount"),
)
# fmt: on


# ---------------------------------------------------------------------------------------------
# The formats this checker knows completely: typeSize, texel block, descriptor.


@dataclass(frozen=True)
class Sample:
    """One sample of a basic descriptor block (Data Format spec 1.3, "Sample information").

    channel : channelId with the qualifier bits (LINEAR 0x10, EXPONENT 0x20, SIGNED 0x40, FLOAT 0x80).
    lower, upper : sampleLower / sampleUpper as stored (uint32; floats as their IEEE-754 bits).
    """

    bit_offset: int
    bit_length: int
    channel: int
    lower: int
    upper: int
    position: int = 0  # samplePosition0..3 packed in one word (all 0 for these formats)


@dataclass(frozen=True)
class FormatFacts:
    vk_format: int
    name: str
    type_size: int
    block: tuple[int, int, int]  # texel block width, height, depth
    block_bytes: int
    model: int
    srgb: bool
    has_srgb_variant: bool
    samples: tuple[Sample, ...]
    source: str

    @property
    def block_compressed(self) -> bool:
        return self.block != (1, 1, 1)


def _float_samples(bits: int, channels: tuple[int, ...], signed: bool) -> tuple[Sample, ...]:
    """Unpacked float components: F (and S) qualifiers, sampleLower -1.0f (0.0f unsigned), upper 1.0f."""
    q = Q_FLOAT | (Q_SIGNED if signed else 0)
    lower = F32_MINUS_ONE if signed else F32_ZERO
    return tuple(Sample(bits * i, bits, ch | q, lower, F32_ONE) for i, ch in enumerate(channels))


def _unorm8_samples(channels: tuple[int, ...], srgb: bool) -> tuple[Sample, ...]:
    """8-bit UNORM components: lower 0, upper 255; in sRGB formats alpha carries LINEAR."""
    return tuple(Sample(8 * i, 8, ch | (Q_LINEAR if srgb and ch == A else 0), 0, 255) for i, ch in enumerate(channels))


_RGBA = (R, G, B, A)
_KDF_FLOAT = "Data Format spec 1.3: sampleLower/Upper of float channels are -1.0f / 1.0f (0.0f for unsigned), example 'A standard signed 16-bit floating-point red value'"
# fmt: off
FORMATS: dict[int, FormatFacts] = {
    f.vk_format: f
    for f in (
        # vkFormat, name, typeSize, texel block, block bytes, colorModel, sRGB, has an sRGB variant, samples, source
        FormatFacts(9, "VK_FORMAT_R8_UNORM", 1, (1, 1, 1), 1, MODEL_RGBSDA, False, True, _unorm8_samples((R,), False),
                    "Data Format spec 1.3, example 'A single 8-bit monochrome channel' (as red)"),
        FormatFacts(37, "VK_FORMAT_R8G8B8A8_UNORM", 1, (1, 1, 1), 4, MODEL_RGBSDA, False, True, _unorm8_samples(_RGBA, False),
                    "Data Format spec 1.3, sampleLower/Upper (UNORM: 0 .. 2^bits - 1); bytes R, G, B, A in order"),
        FormatFacts(43, "VK_FORMAT_R8G8B8A8_SRGB", 1, (1, 1, 1), 4, MODEL_RGBSDA, True, False, _unorm8_samples(_RGBA, True),
                    "Data Format spec 1.3, example 'Four co-sited 8-bit sRGB channels' (alpha LINEAR); KTX spec DFD Restrictions"),
        FormatFacts(64, "VK_FORMAT_A2B10G10R10_UNORM_PACK32", 4, (1, 1, 1), 4, MODEL_RGBSDA, False, False,
                    (Sample(0, 10, R, 0, 1023), Sample(10, 10, G, 0, 1023), Sample(20, 10, B, 0, 1023), Sample(30, 2, A, 0, 3)),
                    "Data Format spec 1.3, example '565 RGB packed 16-bit format' (packed: bit offsets from the least significant bit)"),
        FormatFacts(83, "VK_FORMAT_R16G16_SFLOAT", 2, (1, 1, 1), 4, MODEL_RGBSDA, False, False, _float_samples(16, (R, G), True), _KDF_FLOAT),
        FormatFacts(97, "VK_FORMAT_R16G16B16A16_SFLOAT", 2, (1, 1, 1), 8, MODEL_RGBSDA, False, False, _float_samples(16, _RGBA, True), _KDF_FLOAT),
        FormatFacts(103, "VK_FORMAT_R32G32_SFLOAT", 4, (1, 1, 1), 8, MODEL_RGBSDA, False, False, _float_samples(32, (R, G), True), _KDF_FLOAT),
        FormatFacts(109, "VK_FORMAT_R32G32B32A32_SFLOAT", 4, (1, 1, 1), 16, MODEL_RGBSDA, False, False, _float_samples(32, _RGBA, True), _KDF_FLOAT),
        FormatFacts(122, "VK_FORMAT_B10G11R11_UFLOAT_PACK32", 4, (1, 1, 1), 4, MODEL_RGBSDA, False, False,
                    (Sample(0, 11, R | Q_FLOAT, F32_ZERO, F32_ONE), Sample(11, 11, G | Q_FLOAT, F32_ZERO, F32_ONE),
                     Sample(22, 10, B | Q_FLOAT, F32_ZERO, F32_ONE)),
                    "Data Format spec 1.3, 'Unsigned 11-bit / 10-bit floating-point numbers' and the unsigned-float range 0.0f / 1.0f"),
        FormatFacts(123, "VK_FORMAT_E5B9G9R9_UFLOAT_PACK32", 4, (1, 1, 1), 4, MODEL_RGBSDA, False, False,
                    tuple(s for i, ch in enumerate((R, G, B)) for s in (Sample(9 * i, 9, ch, 0, 8448), Sample(27, 5, ch | Q_EXPONENT, 15, 31))),
                    "Data Format spec 1.3, example 'E5B9G9R9 shared-exponent format'"),
        FormatFacts(143, "VK_FORMAT_BC6H_UFLOAT_BLOCK", 1, (4, 4, 1), 16, MODEL_BC6H, False, False, (Sample(0, 128, 0 | Q_FLOAT, F32_ZERO, F32_ONE),),
                    "Data Format spec 1.3, example 'Example BC6H unsigned descriptor'"),
    )
}
# fmt: on

# VkFormat values (Vulkan registry): 1 .. 184 core, and the extension formats KTX2 may carry
_PROHIBITED = frozenset(
    (11, 12, 18, 19, 25, 26, 32, 33, 39, 40, 46, 47, 53, 54, 60, 61, 66, 67, 72, 73, 79, 80, 86, 87, 93, 94)
    + tuple(range(1000156002, 1000156007))
    + tuple(range(1000156012, 1000156017))
    + tuple(range(1000156022, 1000156027))
    + tuple(range(1000156029, 1000156034))
    + tuple(range(1000330000, 1000330004))
)  # KTX spec, Prohibited Formats table
_CORE_LAST = 184  # VK_FORMAT_ASTC_12x12_SRGB_BLOCK
_EXTENSION_RANGES = (
    (1000054000, 1000054007),  # PVRTC
    (1000066000, 1000066013),  # ASTC HDR
    (1000156000, 1000156033),  # YCbCr (the planar ones are prohibited)
    (1000288000, 1000288029),  # ASTC 3D
    (1000330000, 1000330003),
    (1000340000, 1000340001),  # A4R4G4B4, A4B4G4R4
    (1000464000, 1000464000),  # R16G16_SFIXED5
    (1000470000, 1000470001),  # A1B5G5R5, A8
)
_SRGB = frozenset((15, 22, 29, 36, 43, 50, 57, 132, 134, 136, 138, 146, 148, 150, 152) + tuple(range(158, 185, 2)))
_BLOCK_COMPRESSED_CORE = range(131, 185)  # BC1 .. ASTC_12x12
_BC_MODEL = {143: MODEL_BC6H, 144: MODEL_BC6H}


def _is_block_compressed(vk: int) -> bool:
    return vk in _BLOCK_COMPRESSED_CORE or any(
        lo <= vk <= hi for lo, hi in _EXTENSION_RANGES[:2] + _EXTENSION_RANGES[3:4]
    )


def _valid_channels(model: int) -> frozenset | None:
    """channelIds a colorModel defines (Data Format spec 1.3, colorModel), None when not tabled here."""
    if model == MODEL_RGBSDA:
        return frozenset((0, 1, 2, 13, 14, 15))  # red, green, blue, stencil, depth, alpha
    if model == MODEL_BC6H:
        return frozenset((0,))  # KHR_DF_CHANNEL_BC6H_COLOR (= DATA)
    return None


def expected_dfd(vk_format: int) -> bytes:
    """The Data Format Descriptor (dfdTotalSize + one basic block) a file of this format carries:
    primaries BT709, transfer SRGB for the _SRGB formats and LINEAR otherwise, flags 0."""
    f = FORMATS[vk_format]
    size = 24 + 16 * len(f.samples)
    bw, bh, bd = f.block
    words = [
        0,  # vendorId 0 (Khronos), descriptorType 0 (basic)
        VERSION_1_3 | (size << 16),
        f.model | (PRIMARIES_BT709 << 8) | ((TRANSFER_SRGB if f.srgb else TRANSFER_LINEAR) << 16),
        (bw - 1) | ((bh - 1) << 8) | ((bd - 1) << 16),
        f.block_bytes,
        0,
    ]
    for s in f.samples:
        words += [s.bit_offset | ((s.bit_length - 1) << 16) | (s.channel << 24), s.position, s.lower, s.upper]
    return struct.pack(f"<{len(words) + 1}I", 4 + size, *words)


# ---------------------------------------------------------------------------------------------
# The checker


class _Report:
    def __init__(self):
        self.findings: list[Finding] = []

    def __call__(self, rule: str, message: str) -> None:
        self.findings.append(Finding(rule, RULES[rule].severity, message))


class _Fatal(Exception):
    """The rest of the file cannot be read (no identifier, or truncated before the index)."""


def _u32(data: bytes, offset: int, count: int = 1):
    return struct.unpack_from(f"<{count}I", data, offset)


def _utf8_error(raw: bytes) -> int | None:
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        return exc.start
    return None


def _align(value: int, alignment: int) -> int:
    return -(-value // alignment) * alignment


def check_ktx2(data: bytes) -> list[Finding]:
    """Every broken rule of :data:`RULES` in the bytes of a KTX 2.0 file, in file order.

    An empty list means the file meets every rule checked here. Findings with severity "warning"
    are the validator's warnings (allowed, worth knowing); "error" ones make the file invalid.
    """
    report = _Report()
    try:
        _check(bytes(data), report)
    except _Fatal:
        pass
    return report.findings


def _check(data: bytes, report: _Report) -> None:
    if data[:12] != IDENTIFIER:
        report("KTX2-2001", "the first 12 bytes are not the KTX 2.0 identifier «KTX 20»\\r\\n\\x1A\\n")
        raise _Fatal
    if len(data) < HEADER_SIZE:
        report("KTX2-1003", f"the file is {len(data)} bytes, the header needs {HEADER_SIZE}")
        raise _Fatal
    vk, type_size, width, height, depth, layers, faces, level_count, scheme = _u32(data, 12, 9)
    dfd_off, dfd_len, kvd_off, kvd_len = _u32(data, 48, 4)
    sgd_off, sgd_len = struct.unpack_from("<2Q", data, 64)
    facts = FORMATS.get(vk)
    block_compressed = facts.block_compressed if facts else _is_block_compressed(vk)

    # vkFormat
    if vk in _PROHIBITED:
        report("KTX2-3001", f"vkFormat {vk} is prohibited in KTX2 files")
    elif vk != 0 and not (vk <= _CORE_LAST or any(lo <= vk <= hi for lo, hi in _EXTENSION_RANGES)):
        if vk < 1000001000:
            report("KTX2-3002", f"vkFormat {vk} is not a VkFormat value")
        else:
            report("KTX2-3003", f"vkFormat {vk} is not a format this checker knows (an extension format?)")
    elif facts is None and vk != 0:  # VK_FORMAT_UNDEFINED: the descriptor is the format
        report("KTX2-C001", f"vkFormat {vk}: descriptor samples, typeSize and level sizes are not checked")

    # typeSize
    if (vk == 0 or block_compressed) and type_size != 1:
        report("KTX2-3005", f"typeSize is {type_size}; block-compressed and VK_FORMAT_UNDEFINED files need 1")
    elif facts is not None and not block_compressed and type_size != facts.type_size:
        report("KTX2-3012", f"typeSize is {type_size}, {facts.name} needs {facts.type_size}")

    # dimensions, faces, levels
    if width == 0:
        report("KTX2-3006", "pixelWidth is 0")
    if block_compressed and height == 0:
        report("KTX2-3007", "pixelHeight is 0 in a block-compressed file")
    if faces == 6 and width != height:
        report("KTX2-3008", f"a cube map's faces are {width} x {height}: pixelHeight must equal pixelWidth")
    if depth != 0 and height == 0:
        report("KTX2-3009", f"pixelDepth is {depth} but pixelHeight is 0")
    if faces == 6 and depth != 0:
        report("KTX2-3013", f"a cube map has pixelDepth {depth}; cube faces are 2-D (0)")
    if faces not in (1, 6):
        report("KTX2-3015", f"faceCount is {faces}; 6 for cube maps, 1 otherwise")
    if block_compressed and level_count == 0:
        report("KTX2-3017", "levelCount is 0 in a block-compressed file")
    num_levels = max(level_count, 1)
    max_dim = max(width, height, depth)
    if num_levels > max(max_dim, 1).bit_length():
        report(
            "KTX2-3016",
            f"levelCount {level_count} is more than the {max(max_dim, 1).bit_length()} a {max_dim}-texel image has",
        )
    dimensions = 3 if depth else 2 if height else 1

    # supercompressionScheme
    if SC_VENDOR_RANGE[0] <= scheme <= SC_VENDOR_RANGE[1]:
        report("KTX2-3018", f"supercompressionScheme 0x{scheme:x} is a vendor scheme")
    elif scheme > SC_UASTC_HDR_6X6:
        report("KTX2-3019", f"supercompressionScheme {scheme} is not defined")

    # index
    index_end = HEADER_SIZE + LEVEL_ENTRY * num_levels
    if dfd_off == 0 or dfd_len == 0:
        report("KTX2-3020", f"dfdByteOffset {dfd_off}, dfdByteLength {dfd_len}: the descriptor is required")
    want = _align(index_end, 4)
    if dfd_off != want:
        report("KTX2-3021", f"dfdByteOffset is {dfd_off}; the descriptor follows the level index at {want}")
    position = want + dfd_len
    if dfd_off and dfd_len and kvd_off and dfd_len != kvd_off - dfd_off:
        report("KTX2-3028", f"dfdByteLength is {dfd_len}, kvdByteOffset - dfdByteOffset is {kvd_off - dfd_off}")
    if kvd_len:
        want = _align(position, 4)
        if kvd_off != want:
            report("KTX2-3022", f"kvdByteOffset is {kvd_off}; the key/value data follows the descriptor at {want}")
        position = want + kvd_len
    elif kvd_off:
        report("KTX2-3023", f"kvdByteOffset is {kvd_off} although kvdByteLength is 0")
    if sgd_len:
        want = _align(position, 8)
        if sgd_off != want:
            report("KTX2-3024", f"sgdByteOffset is {sgd_off}; it must be {want} (after the key/value data, 8-aligned)")
    elif sgd_off:
        report("KTX2-3025", f"sgdByteOffset is {sgd_off} although sgdByteLength is 0")
    if scheme in SC_WITH_GLOBAL_DATA and not sgd_len:
        report("KTX2-3026", f"supercompressionScheme {scheme} needs global data, sgdByteLength is 0")
    elif scheme in (SC_NONE, SC_ZSTD, SC_ZLIB) and sgd_len:
        report("KTX2-3027", f"sgdByteLength is {sgd_len}; supercompressionScheme {scheme} has no global data")
    if len(data) < index_end:
        report("KTX2-1003", f"the file is {len(data)} bytes, its level index ends at {index_end}")
        raise _Fatal
    for name, off, length in (
        ("descriptor", dfd_off, dfd_len),
        ("key/value data", kvd_off, kvd_len),
        ("global data", sgd_off, sgd_len),
    ):
        if off and length and off + length > len(data):
            report("KTX2-1003", f"the {name} ends at {off + length}, the file at {len(data)}")
            raise _Fatal

    # data format descriptor
    block = _check_dfd(data, dfd_off, dfd_len, vk, facts, scheme, report) if dfd_off and dfd_len else None
    if facts is None and block is not None and block["bytes_plane0"]:  # an unknown format: trust the descriptor
        texel = (block["block"], block["bytes_plane0"])
    elif facts is not None:
        texel = (facts.block, facts.block_bytes)
    else:
        texel = None

    # key/value data
    if kvd_off and kvd_len:
        _check_kvd(
            data[kvd_off : kvd_off + kvd_len], kvd_off, vk, faces, layers, width, height, depth, dimensions, report
        )
    else:
        report("KTX2-7125", "there is no KTXwriter key (no key/value data)")

    # level index and mip level array
    entries = [struct.unpack_from("<3Q", data, HEADER_SIZE + LEVEL_ENTRY * m) for m in range(num_levels)]
    _check_levels(
        data,
        entries,
        texel,
        scheme,
        vk,
        width,
        height,
        depth,
        layers,
        faces,
        (dfd_off, dfd_len),
        (kvd_off, kvd_len),
        (sgd_off, sgd_len),
        report,
    )


def _check_dfd(data, offset, length, vk, facts, scheme, report) -> dict | None:
    """The descriptor's rules; returns the basic block's texel block and bytesPlane0 (or None)."""
    dfd = data[offset : offset + length]
    if length < 4:
        report("KTX2-6004", f"dfdByteLength is {length}: no room for dfdTotalSize and a block")
        return None
    (total,) = _u32(dfd, 0)
    if total != length:
        report("KTX2-6001", f"dfdTotalSize is {total}, dfdByteLength is {length}")
    pos, number, basic = 4, 0, None
    while pos < len(dfd):
        number += 1
        if len(dfd) - pos < 8:
            report("KTX2-6004", f"{len(dfd) - pos} bytes are left in the descriptor, a block header needs 8")
            break
        word0, word1 = _u32(dfd, pos, 2)
        vendor, kind, version, size = word0 & 0x1FFFF, word0 >> 17, word1 & 0xFFFF, word1 >> 16
        if size < 8:
            report("KTX2-6006", f"descriptor block {number} has descriptorBlockSize {size}")
        elif size > len(dfd) - pos:
            report("KTX2-6007", f"descriptor block {number} is {size} bytes, {len(dfd) - pos} are left")
        elif vendor == 0 and kind == 0:
            if basic is not None:
                report("KTX2-6005", f"descriptor block {number} is a second basic block")
            elif number != 1:
                pass  # reported below as a missing (first) basic block
            elif size < 24:
                report("KTX2-6010", f"the basic block's descriptorBlockSize is {size}, at least 24")
                basic = False
            else:
                basic = _check_basic(dfd[pos : pos + size], version, size, vk, facts, scheme, report)
        elif not (vendor == 0 and kind in (0x6001, 0x6002)):  # additional planes / dimensions
            report("KTX2-6003", f"descriptor block {number} (vendorId {vendor}, descriptorType {kind}) is not known")
        pos += max(size, 8)
    if basic is None:
        report("KTX2-6008", "the descriptor's first block is not the Khronos basic descriptor block")
    return basic or None


def _check_basic(block: bytes, version, size, vk, facts, scheme, report) -> dict:
    if (size - 24) % 16:
        report("KTX2-6009", f"the basic block's descriptorBlockSize {size} is not 24 + 16 x samples")
    if version != VERSION_1_3:
        report("KTX2-6011", f"versionNumber is {version}, KTX2 needs KHR_DF_VERSIONNUMBER_1_3 (2)")
    model, primaries, transfer, flags = block[8], block[9], block[10], block[11]
    dims = tuple(b + 1 for b in block[12:16])
    planes = tuple(block[16:24])
    samples = [_u32(block, 24 + 16 * i, 4) for i in range((size - 24) // 16)]
    if transfer > TRANSFER_MAX_KNOWN:
        report("KTX2-6012", f"transferFunction {transfer} is not defined (0 .. {TRANSFER_MAX_KNOWN})")
    if vk in _SRGB and transfer != TRANSFER_SRGB:
        report("KTX2-6013", f"transferFunction is {transfer}, an sRGB format needs KHR_DF_TRANSFER_SRGB (2)")
    if facts is not None and facts.has_srgb_variant and transfer == TRANSFER_SRGB:
        report("KTX2-6014", "transferFunction is SRGB although the format has an sRGB variant")
    if vk != 0:
        want_model = facts.model if facts else _BC_MODEL.get(vk)
        if not (facts.block_compressed if facts else _is_block_compressed(vk)):
            if model != MODEL_RGBSDA and not (model == MODEL_YUVSDA and facts is None):
                report("KTX2-6015", f"colorModel is {model}, an uncompressed format needs KHR_DF_MODEL_RGBSDA (1)")
        elif want_model is not None and model != want_model:
            report("KTX2-6016", f"colorModel is {model}, {facts.name if facts else vk} needs {want_model}")
    if primaries > PRIMARIES_MAX_KNOWN:
        report("KTX2-6019", f"colorPrimaries {primaries} is not defined (0 .. {PRIMARIES_MAX_KNOWN})")
    if flags & ~FLAG_ALPHA_PREMULTIPLIED:
        report("KTX2-C004", f"flags is 0x{flags:02x}; only KHR_DF_FLAG_ALPHA_PREMULTIPLIED (1) is defined")
    channels = _valid_channels(model)
    for i, (word, *_rest) in enumerate(samples):
        channel_id = (word >> 24) & 0xF
        if channels is not None and channel_id not in channels:
            report("KTX2-6101", f"sample {i} has channelId {channel_id}, not a channel of colorModel {model}")
    if facts is not None and scheme in (SC_NONE, SC_ZSTD, SC_ZLIB):
        if dims != (*facts.block, 1):
            report(
                "KTX2-C003",
                f"texelBlockDimension is {'x'.join(map(str, dims))}, {facts.name} has {'x'.join(map(str, (*facts.block, 1)))}",
            )
        want_planes = (facts.block_bytes, 0, 0, 0, 0, 0, 0, 0)
        if planes != want_planes and not (scheme != SC_NONE and planes[0] == 0):
            report("KTX2-6021", f"bytesPlane0..7 are {list(planes)}, {facts.name} has {list(want_planes)}")
        if len(samples) != len(facts.samples):
            report("KTX2-6025", f"the basic block has {len(samples)} samples, {facts.name} has {len(facts.samples)}")
        for i, (got, want) in enumerate(zip(samples, facts.samples)):
            _check_sample(i, got, want, facts.name, report)
    for i, (word, *_rest) in enumerate(samples):
        linear, channel_id = (word >> 24) & Q_LINEAR, (word >> 24) & 0xF
        if transfer in (TRANSFER_UNSPECIFIED, TRANSFER_LINEAR):
            if linear:
                report("KTX2-6108", f"sample {i} has the LINEAR qualifier although transferFunction is {transfer}")
        elif transfer <= TRANSFER_MAX_KNOWN and bool(linear) != (channel_id == A):
            which = "the alpha sample lacks" if channel_id == A else "a colour sample has"
            report("KTX2-6109", f"sample {i}: {which} the LINEAR qualifier under a non-linear transferFunction")
    return {"block": dims[:3], "bytes_plane0": planes[0]}


def _check_sample(i: int, got: tuple, want: Sample, name: str, report) -> None:
    word, position, lower, upper = got
    fields = {
        "bitOffset": (word & 0xFFFF, want.bit_offset),
        "bitLength": (((word >> 16) & 0xFF) + 1, want.bit_length),
        "channelId": ((word >> 24) & 0xF, want.channel & 0xF),
        "qualifierExponent": ((word >> 24) & Q_EXPONENT, want.channel & Q_EXPONENT),
        "qualifierSigned": ((word >> 24) & Q_SIGNED, want.channel & Q_SIGNED),
        "qualifierFloat": ((word >> 24) & Q_FLOAT, want.channel & Q_FLOAT),
        "samplePosition": (position, want.position),
        "sampleLower": (lower, want.lower),
        "sampleUpper": (upper, want.upper),
    }
    wrong = [f"{field} {g:#x} (want {w:#x})" for field, (g, w) in fields.items() if g != w]
    if wrong:
        report("KTX2-6028", f"sample {i} of {name}: " + ", ".join(wrong))


_KNOWN_KEYS = (
    "KTXcubemapIncomplete",
    "KTXorientation",
    "KTXglFormat",
    "KTXdxgiFormat__",
    "KTXmetalPixelFormat",
    "KTXswizzle",
    "KTXwriter",
    "KTXwriterScParams",
    "KTXastcDecodeMode",
    "KTXanimData",
    "KTXmapRange",
)  # KTX spec, Predefined Key/Value Pairs


def _check_kvd(kvd: bytes, base: int, vk, faces, layers, width, height, depth, dimensions, report) -> None:
    entries: list[tuple[bytes, bytes]] = []
    seen = set()
    pos = 0
    while pos < len(kvd):
        left = len(kvd) - pos
        if left < 6:
            report("KTX2-7002", f"{left} bytes are left at the end of the key/value data, an entry needs at least 6")
            pos = len(kvd)
            break
        (length,) = _u32(kvd, pos)
        body_start = pos + 4
        if length < 2:
            report("KTX2-7004", f"the entry at {base + pos} has keyAndValueByteLength {length}")
        else:
            if body_start + length > len(kvd):
                report("KTX2-7003", f"the entry at {base + pos} is {length} bytes, {len(kvd) - body_start} are left")
                length = len(kvd) - body_start
            body = kvd[body_start : body_start + length]
            nul = body.find(b"\0")
            key = body if nul < 0 else body[:nul]
            if not key:
                report("KTX2-7013", f"the entry at {base + pos} has an empty key")
            else:
                if key.startswith(b"\xef\xbb\xbf"):
                    report("KTX2-7006", f"key {key[3:]!r} starts with a byte order mark")
                if _utf8_error(key) is not None:
                    report("KTX2-7007", f"key {key!r} is not UTF-8 (byte {_utf8_error(key)})")
                if nul < 0:
                    report("KTX2-7005", f"key {key!r} has no NUL terminator")
                if key in seen:
                    report("KTX2-7013", f"key {key.decode('utf-8', 'replace')!r} appears twice")
                seen.add(key)
                entries.append((key, body[nul + 1 :] if nul >= 0 else b""))
        pos = body_start + length
        if kvd[pos : _align(pos, 4)].strip(b"\0"):
            report("KTX2-7011", f"valuePadding after the entry ending at {base + pos} is not zero")
        pos = _align(pos, 4)
    if pos != len(kvd):
        report("KTX2-7008", f"the entries take {pos} bytes, kvdByteLength is {len(kvd)}")
    keys = [key for key, _ in entries]
    if keys != sorted(keys):
        report("KTX2-7012", "the entries are not sorted by key")
    values = {}
    for key, value in entries:
        name = key.decode("utf-8", "replace")
        values.setdefault(name, value)
        if name not in _KNOWN_KEYS:
            if name[:3] in ("KTX", "ktx"):
                report("KTX2-7009", f"key {name!r} is reserved (KTX / ktx prefix) but not defined by the spec")
            else:
                report("KTX2-7010", f"custom key {name!r}")
    _check_known_keys(values, vk, faces, layers, width, height, depth, dimensions, report)


def _string_value(value: bytes, rule_nul: str, rule_utf8: str | None, key: str, report) -> str:
    if not value.endswith(b"\0"):
        report(rule_nul, f"{key}'s value is not NUL-terminated")
    text = value[:-1] if value.endswith(b"\0") else value
    if rule_utf8 and _utf8_error(text) is not None:
        report(rule_utf8, f"{key}'s value is not UTF-8 (byte {_utf8_error(text)})")
    return text.decode("utf-8", "replace")


def _check_known_keys(values: dict, vk, faces, layers, width, height, depth, dimensions, report) -> None:
    if "KTXcubemapIncomplete" in values:
        value = values["KTXcubemapIncomplete"]
        if len(value) != 1:
            report("KTX2-7106", f"KTXcubemapIncomplete's value is {len(value)} bytes, not 1")
        if value:
            bits = value[0]
            if bits & 0xC0:
                report("KTX2-7101", f"KTXcubemapIncomplete is {bits:08b}; the two high bits must be 0")
            present = bin(bits & 0x3F).count("1")
            if present == 6:
                report("KTX2-7102", "KTXcubemapIncomplete marks all six faces present")
            if present == 0:
                report("KTX2-7103", "KTXcubemapIncomplete marks no face present")
            elif layers % present:
                report("KTX2-7104", f"layerCount {layers} is not a multiple of the {present} faces present")
            if faces != 1:
                report("KTX2-7105", f"faceCount is {faces} with KTXcubemapIncomplete; it must be 1")
            if height != width and faces != 6:  # faceCount 6 has had the header's check
                report("KTX2-3008", f"incomplete cube faces are {width} x {height}: they must be square")
            if depth and faces != 6:
                report("KTX2-3013", f"incomplete cube faces have pixelDepth {depth}; it must be 0")
        if "KTXanimData" in values:
            report("KTX2-7130", "KTXanimData and KTXcubemapIncomplete are both present")
    if "KTXorientation" in values:
        text = _string_value(values["KTXorientation"], "KTX2-7107", None, "KTXorientation", report)
        if len(text) != dimensions:
            report("KTX2-7108", f"KTXorientation {text!r} has {len(text)} letters, the texture {dimensions} dimensions")
        for i, allowed in enumerate(("rl", "du", "oi")[: min(len(text), dimensions)]):
            if text[i] not in allowed:
                report("KTX2-7109", f"KTXorientation letter {i} is {text[i]!r}, not one of {allowed!r}")
        if faces == 6 and text != "rd":
            report("KTX2-C005", f"KTXorientation is {text!r}; cube map faces are always 'rd'")
    for key, size, rule_size, rule_vk in (
        ("KTXglFormat", 12, "KTX2-7110", "KTX2-7111"),
        ("KTXdxgiFormat__", 4, "KTX2-7113", "KTX2-7114"),
        ("KTXmetalPixelFormat", 4, "KTX2-7115", "KTX2-7116"),
    ):
        if key in values:
            if len(values[key]) != size:
                report(rule_size, f"{key}'s value is {len(values[key])} bytes, not {size}")
            if vk != 0:
                report(rule_vk, f"{key} is present although vkFormat is {vk}, not VK_FORMAT_UNDEFINED")
    if "KTXswizzle" in values:
        value = values["KTXswizzle"]
        text = _string_value(value, "KTX2-7117", None, "KTXswizzle", report)
        if len(value) != 5:
            report("KTX2-7118", f"KTXswizzle's value is {len(value)} bytes, not 5")
        for i, ch in enumerate(text[:4]):
            if ch not in "rgba01":
                report("KTX2-7119", f"KTXswizzle character {i} is {ch!r}, not one of 'rgba01'")
    if "KTXwriter" in values:
        _string_value(values["KTXwriter"], "KTX2-7122", "KTX2-7123", "KTXwriter", report)
    elif "KTXwriterScParams" in values:
        report("KTX2-7124", "KTXwriterScParams is present without KTXwriter")
    else:
        report("KTX2-7125", "there is no KTXwriter key")
    if "KTXwriterScParams" in values:
        _string_value(values["KTXwriterScParams"], "KTX2-7126", "KTX2-7127", "KTXwriterScParams", report)
    if "KTXastcDecodeMode" in values:
        text = _string_value(values["KTXastcDecodeMode"], "KTX2-7131", None, "KTXastcDecodeMode", report)
        if text not in ("rgb9e5", "unorm8"):
            report("KTX2-7132", f"KTXastcDecodeMode is {text!r}, not 'rgb9e5' or 'unorm8'")
    if "KTXanimData" in values:
        if len(values["KTXanimData"]) != 12:
            report("KTX2-7128", f"KTXanimData's value is {len(values['KTXanimData'])} bytes, not 12")
        if layers == 0:
            report("KTX2-7129", "KTXanimData is present but layerCount is 0 (not an array texture)")
    if "KTXmapRange" in values and len(values["KTXmapRange"]) != 8:
        report("KTX2-7136", f"KTXmapRange's value is {len(values['KTXmapRange'])} bytes, not 8")


def _check_levels(data, entries, texel, scheme, vk, width, height, depth, layers, faces, dfd, kvd, sgd, report) -> None:
    num_levels = len(entries)
    block_bytes = texel[1] if texel else 1
    alignment = math.lcm(block_bytes, 4) if scheme == SC_NONE else 1
    first = next((off + length for off, length in (sgd, kvd, dfd) if length), HEADER_SIZE + LEVEL_ENTRY * num_levels)
    first = _align(first, alignment)
    for m in range(1, num_levels):
        if entries[m][2] > entries[m - 1][2]:
            report(
                "KTX2-4001",
                f"level {m} ({entries[m][2]} bytes) is larger than level {m - 1} ({entries[m - 1][2]} bytes)",
            )
        if entries[m][0] > entries[m - 1][0]:
            report(
                "KTX2-4002",
                f"level {m} is stored after level {m - 1} (byteOffset {entries[m][0]} > {entries[m - 1][0]})",
            )

    def level_size(m: int) -> int:
        (bw, bh, bd), nbytes = texel
        w, h, d = max(1, width >> m), max(1, height >> m), max(1, depth >> m)
        return -(-w // bw) * -(-h // bh) * -(-d // bd) * nbytes * faces * max(1, layers)

    sizes_known = texel is not None and vk != 0 and scheme == SC_NONE
    expected = first
    previous_end = first
    for m in reversed(range(num_levels)):
        offset, length, uncompressed = entries[m]
        want = expected if sizes_known else _align(previous_end, alignment)
        if offset % alignment:
            report("KTX2-4003", f"level {m} byteOffset {offset} is not a multiple of {alignment} (expected {want})")
        elif offset != want:
            report("KTX2-4004", f"level {m} byteOffset is {offset}, expected {want}")
        if sizes_known:
            size = level_size(m)
            if length != size:
                report("KTX2-4005", f"level {m} byteLength is {length}, its images are {size} bytes")
            if uncompressed != size:
                report("KTX2-4006", f"level {m} uncompressedByteLength is {uncompressed}, expected {size}")
            expected = _align(expected + size, alignment)
        if scheme == SC_BASIS_LZ and uncompressed:
            report("KTX2-4007", f"level {m} uncompressedByteLength is {uncompressed}; BasisLZ needs 0")
        elif vk == 0 and scheme != SC_BASIS_LZ and uncompressed % max(faces * max(1, layers), 1):
            report(
                "KTX2-4010", f"level {m} uncompressedByteLength {uncompressed} is not divisible by the images per level"
            )
        previous_end = offset + length
    ends = [offset + length for offset, length, _ in entries]
    if max(ends, default=0) > len(data):
        report("KTX2-1003", f"the levels end at {max(ends)}, the file at {len(data)}")
        return
    if len(data) > max(ends):
        report("KTX2-C002", f"{len(data) - max(ends)} bytes follow the mip level array's end at {max(ends)}")
    # padding: every byte between sections is zero (the validator's validatePaddings)
    position = HEADER_SIZE + LEVEL_ENTRY * num_levels
    regions = [("the descriptor", *dfd), ("the key/value data", *kvd), ("the global data", *sgd)]
    regions += [(f"level {m}", entries[m][0], entries[m][1]) for m in reversed(range(num_levels))]
    for name, offset, length in regions:
        if not offset or not length:
            continue
        if offset >= position and data[position:offset].strip(b"\0"):
            report("KTX2-7011", f"padding before {name} (bytes {position} .. {offset - 1}) is not zero")
        position = max(position, offset + length)
