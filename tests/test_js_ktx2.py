"""Every KTX2 output, read by ktx-parse (npm, Don McCurdy), a reader nobody on the team wrote.

For every encoding and chain length, and for the separate MIP-level cube: ktx-parse's ``read``
sees a cube map (faceCount 6, layerCount 0, pixelDepth 0) of M levels in our vkFormat, with the
Data Format Descriptor that the Khronos reference tool (KTX-Software's vk2dfd / createdfd.c)
produces for that vkFormat (model, primaries, transfer, flags, bytesPlane, every sample), level
data of the right size in the right place; and ``write(read(file))`` gives back our file byte for
byte (ktx-parse lays out a file as the KTX 2.0 spec says: level index, DFD, key/value data sorted
by key and 4-byte padded, levels smallest first, each aligned to lcm(texel size, 4)).
"""

from __future__ import annotations

import base64
import json

import numpy as np
import pytest

from cubebake.encode import ALL_SPECS
from cubebake.settings import ENCODINGS
from tests.js import cases as C
from tests.js import harness

# Khronos Data Format Specification constants
MODEL_RGBSDA, PRIMARIES_BT709 = 1, 1
TRANSFER_LINEAR, TRANSFER_SRGB = 1, 2
CH_R, CH_G, CH_B, CH_A = 0, 1, 2, 15
Q_LINEAR, Q_EXPONENT, Q_SIGNED, Q_FLOAT = 0x10, 0x20, 0x40, 0x80
F32_ONE, F32_MINUS_ONE = 0x3F800000, 0xBF800000


def _sample(offset, bits, channel, lower, upper):
    return dict(
        bitOffset=offset,
        bitLength=bits - 1,
        channelType=channel,
        samplePosition=[0, 0, 0, 0],
        sampleLower=lower,
        sampleUpper=upper,
    )


def expected_dfd(vk_format: int) -> dict:
    """The basic DFD of an uncompressed vkFormat, as the Khronos Data Format Spec (and vk2dfd) give it."""
    transfer = TRANSFER_LINEAR
    if vk_format in (97, 109):  # R16G16B16A16_SFLOAT, R32G32B32A32_SFLOAT
        size = 2 if vk_format == 97 else 4
        q = Q_FLOAT | Q_SIGNED
        samples = [
            _sample(8 * size * i, 8 * size, ch | q, F32_MINUS_ONE, F32_ONE)
            for i, ch in enumerate((CH_R, CH_G, CH_B, CH_A))
        ]
        planes = 4 * size
    elif vk_format == 64:  # A2B10G10R10_UNORM_PACK32: R bits 0-9 ... A 30-31
        samples = [
            _sample(0, 10, CH_R, 0, 1023),
            _sample(10, 10, CH_G, 0, 1023),
            _sample(20, 10, CH_B, 0, 1023),
            _sample(30, 2, CH_A, 0, 3),
        ]
        planes = 4
    elif vk_format in (37, 43):  # R8G8B8A8_UNORM / _SRGB (sRGB alpha is linear)
        srgb = vk_format == 43
        transfer = TRANSFER_SRGB if srgb else TRANSFER_LINEAR
        samples = [
            _sample(8 * i, 8, ch | (Q_LINEAR if srgb and ch == CH_A else 0), 0, 255)
            for i, ch in enumerate((CH_R, CH_G, CH_B, CH_A))
        ]
        planes = 4
    elif vk_format == 123:  # E5B9G9R9_UFLOAT_PACK32: mantissa, then the shared exponent, per channel
        samples = []
        for i, ch in enumerate((CH_R, CH_G, CH_B)):
            samples.append(_sample(9 * i, 9, ch, 0, 8448))
            samples.append(_sample(27, 5, ch | Q_EXPONENT, 15, 31))
        planes = 4
    elif vk_format == 122:  # B10G11R11_UFLOAT_PACK32: unsigned floats (FLOAT, not SIGNED), lower 0.0f
        samples = [
            _sample(0, 11, CH_R | Q_FLOAT, 0, F32_ONE),
            _sample(11, 11, CH_G | Q_FLOAT, 0, F32_ONE),
            _sample(22, 10, CH_B | Q_FLOAT, 0, F32_ONE),
        ]
        planes = 4
    elif vk_format == 9:  # R8_UNORM
        samples = [_sample(0, 8, CH_R, 0, 255)]
        planes = 1
    else:
        raise AssertionError(vk_format)
    return dict(
        vendorId=0,
        descriptorType=0,
        versionNumber=2,
        colorModel=MODEL_RGBSDA,
        colorPrimaries=PRIMARIES_BT709,
        transferFunction=transfer,
        flags=0,
        texelBlockDimension=[0, 0, 0, 0],
        bytesPlane=[planes, 0, 0, 0, 0, 0, 0, 0],
        samples=samples,
    )


@pytest.fixture(scope="module")
def inspected(tmp_path_factory):
    harness.require("node", "node_modules")
    folder = tmp_path_factory.mktemp("ktx2_outputs")
    baked = C.bake_cases(folder, np.random.default_rng(20261212))
    paths = []
    for case in baked:
        if "ktx2" not in case.files:
            pytest.fail("cubebake.io.ktx2 is missing: no KTX2 file to check", pytrace=False)
        paths.append(case.files["ktx2"])
        if "ktx2" in case.miplevel_files:
            paths.append(case.miplevel_files["ktx2"])
        paths.append(case.irradiance_files["ktx2"])
    # Control: one of our files with 4 stray bytes at its end, and one whose DFD says sRGB. ktx-parse
    # must report the first as not reproduced and the second's transfer as sRGB (the checks can fail).
    ours = baked[0].files["ktx2"].read_bytes()
    (folder / "control_trailing.ktx2").write_bytes(ours + b"\0\0\0\0")
    dfd_offset = int.from_bytes(ours[48:52], "little")
    tampered = bytearray(ours)
    tampered[dfd_offset + 4 + 10] = TRANSFER_SRGB  # transferFunction byte of the basic block
    (folder / "control_transfer.ktx2").write_bytes(bytes(tampered))
    paths += [folder / "control_trailing.ktx2", folder / "control_transfer.ktx2"]
    out = folder / "rewritten"
    out.mkdir()
    report = harness.run_node_json("ktx_inspect.mjs", out, *paths)
    by_path = {r["file"]: r for r in report}
    return {case.key: case for case in baked}, by_path


def _targets(inspected, key):
    """(encoding, encoded levels, ktx-parse report, role) of every KTX2 output of one bake."""
    cases, by_path = inspected
    case = cases[key]
    out = [(case.encoding, case.encoded.levels, by_path[str(case.files["ktx2"])], "specular")]
    if "ktx2" in case.miplevel_files:
        out.append(("r8", case.encoded.miplevel, by_path[str(case.miplevel_files["ktx2"])], "miplevel"))
    out.append(
        (case.encoding, case.irradiance_encoded.levels, by_path[str(case.irradiance_files["ktx2"])], "irradiance")
    )
    return case, out


def test_controls_are_caught(inspected):
    _cases, by_path = inspected
    trailing = next(r for p, r in by_path.items() if p.endswith("control_trailing.ktx2"))
    assert not trailing["identical"] and trailing["rewrittenLength"] == trailing["ourLength"] - 4
    transfer = next(r for p, r in by_path.items() if p.endswith("control_transfer.ktx2"))
    assert (
        transfer["dfd"]["transferFunction"] == TRANSFER_SRGB != expected_dfd(transfer["vkFormat"])["transferFunction"]
    )


KEYS = [f"{enc}_{chain}" for enc in ENCODINGS for chain in C.CHAINS]


@pytest.mark.parametrize("key", KEYS)
def test_ktx_parse_reads_a_cube_with_our_format_and_dfd(inspected, key):
    case, targets = _targets(inspected, key)
    for encoding, levels, seen, _role in targets:
        spec = ALL_SPECS[encoding]
        size, count = levels[0].shape[1], len(levels)
        where = f"{seen['file']}"
        assert seen["vkFormat"] == spec.vk_format, where
        assert seen["typeSize"] == spec.type_size, where
        assert (seen["pixelWidth"], seen["pixelHeight"], seen["pixelDepth"]) == (size, size, 0), where
        assert (seen["layerCount"], seen["faceCount"], seen["levelCount"]) == (0, 6, count), where
        assert seen["supercompressionScheme"] == 0, where
        want = expected_dfd(spec.vk_format)
        got = dict(seen["dfd"])
        assert len(got["samples"]) == len(want["samples"]), f"{where}: sample count"
        for name in want:
            assert got[name] == want[name], f"{where}: DFD {name} is {got[name]}, expected {want[name]}"
        for m, (level, info) in enumerate(zip(levels, seen["levels"])):
            assert info["byteLength"] == level.nbytes == info["uncompressedByteLength"], f"{where} level {m}"
            align = np.lcm(spec.bytes_per_texel, 4)
            assert info["byteOffset"] % align == 0, f"{where} level {m} offset {info['byteOffset']} not {align}-aligned"


@pytest.mark.parametrize("key", KEYS)
def test_ktx_parse_level_data_is_our_texels(inspected, key):
    """The bytes ktx-parse hands out as level m are our encoded faces +X .. -Z in order."""
    case, targets = _targets(inspected, key)
    for _encoding, levels, seen, _role in targets:
        data = open(seen["file"], "rb").read()
        for m, (level, info) in enumerate(zip(levels, seen["levels"])):
            chunk = data[info["byteOffset"] : info["byteOffset"] + info["byteLength"]]
            assert chunk == np.ascontiguousarray(level).tobytes(), f"{seen['file']} level {m}"


@pytest.mark.parametrize("key", KEYS)
def test_ktx_parse_rewrites_our_file_byte_for_byte(inspected, key):
    _case, targets = _targets(inspected, key)
    for _encoding, _levels, seen, _role in targets:
        if not seen["identical"]:
            ours = open(seen["file"], "rb").read()
            theirs = open(seen["rewritten"], "rb").read()
            at = seen["firstDifference"]
            pytest.fail(
                f"{seen['file']}: write(read(file)) differs from our file at byte {at} "
                f"(ours {len(ours)} bytes: {ours[at : at + 16].hex()}, "
                f"ktx-parse {len(theirs)} bytes: {theirs[at : at + 16].hex()})",
                pytrace=False,
            )


@pytest.mark.parametrize("key", KEYS)
def test_ktx_parse_sees_our_key_values(inspected, key):
    """KTXorientation says rd (s right, t down: the row order of our faces); KTX-prefixed values
    are NUL-terminated strings (ktx-parse strips exactly the terminator); the ``cubebake`` key is a
    NUL-terminated JSON object with the encoding, range, level count and role a loader needs."""
    case, targets = _targets(inspected, key)
    for encoding, _levels, seen, role in targets:
        path, kv = seen["file"], seen["keyValue"]
        assert kv.get("KTXorientation") == {"text": "rd"}, path
        assert "text" in kv.get("KTXwriter", {}) and kv["KTXwriter"]["text"].startswith("cubebake"), path
        for name, value in kv.items():
            if name.startswith("KTX"):
                assert "text" in value and "\x00" not in value["text"], f"{path}: {name} = {value}"
        raw = base64.b64decode(kv["cubebake"]["base64"])
        assert raw.endswith(b"\0") and b"\0" not in raw[:-1], path
        meta = json.loads(raw[:-1])
        assert (meta["encoding"], meta["role"]) == (encoding, role), (path, meta)
        assert meta["mip_count"] == (case.mip_count if role != "irradiance" else 1), (path, meta)
        if role == "specular":
            assert meta["range"] == case.range, (path, meta)
        if role == "irradiance":
            assert meta["range"] == case.irradiance_encoded.range_info.range, (path, meta)
