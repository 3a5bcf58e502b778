"""--encoding bc6h: BC6H_UF16 blocks by the ISPC encoder, checked with decoders written apart from it.

The blocks of every level and face are decoded by imagecodecs (bcdec) and OpenImageIO (its own
DDS reader) and compared with the float chain of the bake; the files are parsed here byte by byte
(DDS header, DX10 header, linear size; KTX2 header, level index, DFD as the Khronos Data Format
Specification gives it for BC6H_UFLOAT_BLOCK) and by ktx-parse (npm); a hand-built block checks
the decoder itself.
"""

from __future__ import annotations

import json
import math
import struct
import sys

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import SAMPLES
from tolerances import (
    BC6H_CONSTANT,
    BC6H_DECODERS,
    BC6H_MAX,
    BC6H_MEDIAN,
    BC6H_RMS,
    BC6H_SIDECAR,
)

import cubebake
from cubebake import bc6h
from cubebake.cubemap import texel_solid_angles
from cubebake.errors import SettingsError
from cubebake.settings import BakeSettings

imagecodecs = pytest.importorskip("imagecodecs", reason="imagecodecs (the test extra) decodes BC6H here")
pytest.importorskip("ispc_texcomp", reason="ispc-texcomp (the bc6h extra) is the encoder")

SIZE = 32
LEVELS = 6  # 32, 16, 8, 4, 2, 1
DXGI_BC6H_UF16, VK_BC6H_UFLOAT = 95, 143


def bcdec(blocks: bytes, n: int) -> np.ndarray:
    """imagecodecs' decode of one face's blocks (ceil(n / 4)^2 x 16 bytes) -> (n, n, 3) float64."""
    b = -(-n // 4)
    rgb = imagecodecs.bcn_decode(blocks, imagecodecs.BCN.FORMAT.BC6HU, shape=(4 * b, 4 * b, 3))
    return rgb[:n, :n].astype(np.float64)


def relative_error(f: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(r, solid angles) per texel of a level (6, n, n, >= 3): max_c |d - f| / max(max_c f, floor),
    floor 1e-3 of the solid-angle-weighted mean of max_c f (docs/encodings.md), written here anew."""
    n = f.shape[1]
    omega = np.broadcast_to(texel_solid_angles(n), (6, n, n))
    bright = f[..., :3].max(axis=-1).astype(np.float64)
    floor = 1e-3 * float((bright * omega).sum() / omega.sum())
    r = np.abs(d[..., :3] - f[..., :3].astype(np.float64)).max(axis=-1) / np.maximum(bright, floor)
    return r.ravel(), omega.ravel()


def weighted_quantile(r: np.ndarray, w: np.ndarray, q: float) -> float:
    order = np.argsort(r, kind="stable")
    cumulative = np.cumsum(w[order])
    return float(r[order][np.searchsorted(cumulative, q * cumulative[-1])])


def parse_dds(data: bytes) -> tuple[dict, list[list[bytes]]]:
    """Header fields and the blocks [face][level] of a BC6H DDS cube, by the DDS programming guide."""
    assert data[:4] == b"DDS "
    size, flags, height, width, linear, depth, mips = struct.unpack_from("<7I", data, 4)
    fourcc = data[4 + 80 : 4 + 84]
    caps, caps2 = struct.unpack_from("<II", data, 4 + 104)
    dxgi, dimension, misc, array_size, alpha_mode = struct.unpack_from("<5I", data, 128)
    head = dict(
        size=size, flags=flags, height=height, width=width, linear=linear, mips=mips, fourcc=fourcc,
        caps=caps, caps2=caps2, dxgi=dxgi, dimension=dimension, misc=misc, array_size=array_size,
        alpha_mode=alpha_mode,
    )  # fmt: skip
    pos, faces = 148, []
    for _ in range(6):
        faces.append([])
        for m in range(mips):
            length = (-(-max(width >> m, 1) // 4)) ** 2 * 16
            faces[-1].append(data[pos : pos + length])
            pos += length
    assert pos == len(data), "bytes after the last level"
    return head, faces


def parse_ktx2(data: bytes) -> tuple[dict, list[list[bytes]], bytes]:
    """Header fields, the blocks [face][level] and the DFD of a KTX2 cube (KTX 2.0 spec)."""
    assert data[:12] == bytes([0xAB, 0x4B, 0x54, 0x58, 0x20, 0x32, 0x30, 0xBB, 0x0D, 0x0A, 0x1A, 0x0A])
    vk, type_size, width, height, depth, layers, faces, levels, scheme = struct.unpack_from("<9I", data, 12)
    dfd_offset, dfd_length = struct.unpack_from("<II", data, 48)
    head = dict(vk=vk, type_size=type_size, width=width, height=height, depth=depth, layers=layers, faces=faces,
                levels=levels, scheme=scheme, index=[])  # fmt: skip
    blocks = [[None] * levels for _ in range(6)]
    for m in range(levels):
        offset, length, uncompressed = struct.unpack_from("<3Q", data, 80 + 24 * m)
        head["index"].append((offset, length, uncompressed))
        face = length // 6
        for f in range(6):
            blocks[f][m] = data[offset + f * face : offset + (f + 1) * face]
    return head, blocks, data[dfd_offset : dfd_offset + dfd_length]


@pytest.fixture(scope="module")
def baked(tmp_path_factory):
    """sun_sky.hdr baked at 32 faces in bc6h (basic) into EXR, DDS and KTX2."""
    out = tmp_path_factory.mktemp("bc6h")
    result = cubebake.bake(
        SAMPLES / "sun_sky.hdr", out, size=SIZE, encoding="bc6h", formats=("exr", "dds", "ktx2"), irradiance_size=8
    )
    return out, result


def test_settings_take_the_quality_and_refuse_what_does_not_apply():
    s = BakeSettings(encoding="bc6h", formats=("dds",), bc6h_quality="slow")
    assert s.record()["bc6h_quality"] == "slow" and s.record()["encoding"] == "bc6h"
    assert "bc6h_quality" not in BakeSettings().record()  # other bakes' sidecars are unchanged
    with pytest.raises(SettingsError, match="unknown BC6H quality 'best'"):
        BakeSettings(encoding="bc6h", formats=("dds",), bc6h_quality="best")
    with pytest.raises(SettingsError, match="--bc6h-quality applies to --encoding bc6h"):
        BakeSettings(formats=("dds",), bc6h_quality="fast")
    with pytest.raises(SettingsError, match="applies to DDS and KTX2"):  # EXR alone stores halves
        BakeSettings(encoding="bc6h")
    assert (
        cubebake.settings_from_config(
            {"encoding": "bc6h", "bc6h_quality": "veryfast", "formats": ["ktx2"]}
        ).bc6h_quality
        == "veryfast"
    )


def test_a_missing_encoder_is_one_settings_error_naming_the_extra(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "ispc_texcomp", None)  # import fails as if not installed
    with pytest.raises(SettingsError, match=r"pip install 'cubebake\[bc6h\]'"):
        cubebake.bake(SAMPLES / "sun_sky.hdr", tmp_path / "out", size=8, encoding="bc6h", formats=("dds",))
    assert not (tmp_path / "out").exists()


def test_the_decoder_reads_a_hand_built_block():
    """Mode 11 (5 mode bits 00011): one region, 10-bit endpoints, not transformed. Both endpoints
    (r, g, b) = (400, 300, 200); unquantized e = ((x << 16) + 0x8000) >> 10, the UF16 output
    (e * 31) >> 6 as half-float bits, for every texel whatever its weight."""
    x = (400, 300, 200)
    bits = 0b00011 | (x[0] << 5) | (x[1] << 15) | (x[2] << 25) | (x[0] << 35) | (x[1] << 45) | (x[2] << 55)
    block = bits.to_bytes(16, "little")  # weights 0 (anchor 3 bits, then 4 bits a texel)
    want = np.array([((((v << 16) + 0x8000) >> 10) * 31) >> 6 for v in x], np.uint16).view(np.float16)
    got = bcdec(block, 4)
    assert np.array_equal(got, np.broadcast_to(want.astype(np.float64), (4, 4, 3)))


def test_padding_replicates_the_edge():
    face = np.arange(2 * 2 * 3, dtype=np.float32).reshape(2, 2, 3)
    padded = bc6h.padded_half(face).astype(np.float32)
    assert padded.shape == (4, 4, 4) and np.all(padded[..., 3] == 1)
    assert np.array_equal(padded[:2, :2, :3], face)
    assert np.array_equal(padded[:, 2:, :3], np.repeat(padded[:, 1:2, :3], 2, axis=1))
    assert np.array_equal(padded[2:, :, :3], np.repeat(padded[1:2, :, :3], 2, axis=0))
    huge = bc6h.padded_half(np.full((1, 1, 3), 1e6, np.float32))
    assert np.all(huge[..., :3] == np.float16(65504))  # clamped to the largest finite half


@pytest.mark.slow
def test_dds_holds_every_level_and_face_within_tolerance(baked):
    out, result = baked
    head, faces = parse_dds((out / "sun_sky.dds").read_bytes())
    assert head["fourcc"] == b"DX10" and head["dxgi"] == DXGI_BC6H_UF16 and head["alpha_mode"] == 0
    assert head["flags"] & 0x80000 and not head["flags"] & 0x8  # DDSD_LINEARSIZE, no DDSD_PITCH
    assert head["linear"] == (SIZE // 4) ** 2 * 16  # level 0's face
    assert head["mips"] == LEVELS and head["width"] == head["height"] == SIZE
    assert head["caps2"] & 0xFE00 == 0xFE00 and head["misc"] & 0x4 and head["array_size"] == 1
    assert [len(faces[0][m]) for m in range(LEVELS)] == [1024, 256, 64, 16, 16, 16]  # 2x2 and 1x1: one block
    entry = next(e for e in result.sidecar["outputs"] if e["path"] == "sun_sky.dds")
    assert entry["format"] == "DXGI_FORMAT_BC6H_UF16" and entry["mip_level_in"] == "sun_sky_miplevel.dds"
    assert entry["encoder"]["quality"] == "basic" and entry["encoder"]["version"] == "1.0.1"
    worst = 0.0
    for m, level in enumerate(result.chain):
        n = level.shape[1]
        decoded = np.stack([bcdec(faces[f][m], n) for f in range(6)])
        r, w = relative_error(level, decoded)
        rms = math.sqrt(float((w * r * r).sum() / w.sum()))
        median = weighted_quantile(r, w, 0.5)
        assert rms <= BC6H_RMS[n], (m, rms)
        assert median <= BC6H_MEDIAN[n], (m, median)
        worst = max(worst, float(r.max()))
        recorded = entry["decode_error"][m]
        assert recorded["level"] == m
        for key, value in (("rms", rms), ("max", r.max()), ("median", median), ("p99", weighted_quantile(r, w, 0.99))):
            assert abs(recorded[key] - value) <= BC6H_SIDECAR, (m, key, recorded[key], value)
    assert worst <= BC6H_MAX
    # the R8 MIP-level cube beside it (BC6H has no alpha): round(255 m / (M - 1))
    level_file = cubebake.io.dds.read_dds(out / "sun_sky_miplevel.dds")
    assert [int(lv[0, 0, 0, 0]) for lv in level_file.levels] == [round(255 * m / (LEVELS - 1)) for m in range(LEVELS)]
    # the EXR holds the float chain in halves, as for every encoding but rgba32f
    assert (out / "sun_sky.exr").is_file()


@pytest.mark.slow
def test_ktx2_header_index_and_dfd_follow_the_specs(baked):
    out, result = baked
    data = (out / "sun_sky.ktx2").read_bytes()
    head, blocks, dfd = parse_ktx2(data)
    assert (head["vk"], head["type_size"], head["faces"], head["levels"], head["scheme"]) == (143, 1, 6, LEVELS, 0)
    assert (head["width"], head["height"], head["depth"], head["layers"]) == (SIZE, SIZE, 0, 0)
    for m, (offset, length, uncompressed) in enumerate(head["index"]):
        assert length == uncompressed == 6 * (-(-max(SIZE >> m, 1) // 4)) ** 2 * 16
        assert offset % 16 == 0  # lcm(texel block size 16, 4)
    # Khronos Data Format Specification 1.3: BC6H descriptor, one 128-bit sample
    words = struct.unpack(f"<{len(dfd) // 4}I", dfd)
    assert words[0] == len(dfd) == 4 + 24 + 16
    assert words[2] == 2 | (40 << 16)  # version 1.3, block size 40
    assert (
        words[3] & 0xFF == 133 and (words[3] >> 8) & 0xFF == 1 and (words[3] >> 16) & 0xFF == 1
    )  # BC6H, BT709, linear
    assert words[4] == 3 | (3 << 8)  # 4 x 4 x 1 x 1 texel blocks
    assert words[5] == 16 and words[6] == 0  # bytesPlane0
    assert words[7] == (127 << 16) | (0x80 << 24)  # bit 0, 128 bits, BC6H_COLOR with FLOAT (unsigned)
    assert words[8] == 0 and words[9] == 0 and words[10] == 0x3F800000  # position, lower 0.0f, upper 1.0f
    dds_faces = parse_dds((out / "sun_sky.dds").read_bytes())[1]
    assert all(blocks[f][m] == dds_faces[f][m] for f in range(6) for m in range(LEVELS))  # the same blocks
    meta = json.loads(cubebake.io.ktx2.read_ktx2(out / "sun_sky.ktx2").key_values["cubebake"])
    assert meta["encoding"] == "bc6h" and meta["mip_level_in"] == "sun_sky_miplevel.ktx2"


@pytest.mark.slow
def test_ktx_parse_reads_and_rewrites_the_file(baked, tmp_path):
    from tests.js import harness

    harness.require("node", "node_modules")
    out, _ = baked
    (report,) = harness.run_node_json("ktx_inspect.mjs", tmp_path, out / "sun_sky.ktx2")
    assert report["vkFormat"] == 143 and report["typeSize"] == 1 and report["levelCount"] == LEVELS
    assert report["faceCount"] == 6 and report["supercompressionScheme"] == 0
    dfd = report["dfd"]
    assert (dfd["colorModel"], dfd["transferFunction"], dfd["texelBlockDimension"]) == (133, 1, [3, 3, 0, 0])
    assert dfd["bytesPlane"][0] == 16 and len(dfd["samples"]) == 1
    assert dfd["samples"][0]["bitLength"] == 127 and dfd["samples"][0]["sampleUpper"] == 0x3F800000
    assert report["identical"], report["firstDifference"]


@pytest.mark.slow
def test_openimageio_decodes_the_dds_as_imagecodecs_does(baked):
    oiio = pytest.importorskip("OpenImageIO")
    out, result = baked
    faces = parse_dds((out / "sun_sky.dds").read_bytes())[1]
    inp = oiio.ImageInput.open(str(out / "sun_sky.dds"))
    assert inp is not None, oiio.geterror()
    try:
        # level 0, the six faces stacked (OpenImageIO 3.2 reads the smaller levels of a DDS cube at
        # the wrong offsets, whatever the format: not a check of ours)
        pixels = inp.read_image(0, 0, 0, 3, "float")
        assert pixels is not None, inp.geterror()
        got = np.asarray(pixels, np.float64).reshape(6, SIZE, SIZE, 3)
        want = np.stack([bcdec(faces[f][0], SIZE) for f in range(6)])
        assert np.max(np.abs(got - want)) <= BC6H_DECODERS * np.max(want)
    finally:
        inp.close()


def test_constant_cube_every_level_within_half_precision():
    chain = [np.full((6, n, n, 4), (0.7, 1.3, 2.9, 0.0), np.float32) for n in (8, 4, 2, 1)]
    for level, blocks in zip(chain, bc6h.encode_levels(chain, "veryfast")):
        n = level.shape[1]
        decoded = np.stack([bcdec(blocks[f].tobytes(), n) for f in range(6)])
        assert relative_error(level, decoded)[0].max() <= BC6H_CONSTANT


def test_same_bytes_at_one_and_two_threads(rng):
    import numba

    chain = [np.exp(rng.normal(size=(6, n, n, 4))).astype(np.float32) for n in (64, 32, 16, 8, 4, 2, 1)]
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = bc6h.encode_levels(chain, "fast")
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        two = bc6h.encode_levels(chain, "fast")
    finally:
        numba.set_num_threads(before)
    assert all(np.array_equal(a, b) for a, b in zip(one, two))
    assert [a.shape for a in one] == [(6, 16, 16, 16), (6, 8, 8, 16), (6, 4, 4, 16), (6, 2, 2, 16)] + [
        (6, 1, 1, 16)
    ] * 3


@pytest.mark.slow
def test_inspect_reports_face_sizes_and_decoded_values(baked):
    from cubebake.inspect import inspect_file

    out, result = baked
    for name in ("sun_sky.dds", "sun_sky.ktx2"):
        report = inspect_file(out / name)
        assert [lv["size"] for lv in report["levels"]] == [SIZE >> m for m in range(LEVELS)]
        faces = parse_dds((out / "sun_sky.dds").read_bytes())[1]
        n = SIZE >> 3
        decoded = np.stack([bcdec(faces[f][3], n) for f in range(6)])
        assert np.allclose(report["levels"][3]["max"][:3], decoded.reshape(-1, 3).max(axis=0))


def test_faces_that_are_not_a_multiple_of_four_round_trip_through_both_containers(rng, tmp_path):
    from cubebake.io import dds, ktx2

    chain = [np.exp(rng.normal(size=(6, n, n, 4))).astype(np.float32) for n in (6, 3, 1)]
    blocks = bc6h.encode_levels(chain, "veryfast")
    dds.write_dds(tmp_path / "a.dds", blocks, "bc6h", face_size=6)
    ktx2.write_ktx2(tmp_path / "a.ktx2", blocks, "bc6h", face_size=6)
    for read in (dds.read_dds(tmp_path / "a.dds"), ktx2.read_ktx2(tmp_path / "a.ktx2")):
        assert read.encoding == "bc6h" and read.face_size == 6 and read.mip_count == 3
        assert all(np.array_equal(a, b) for a, b in zip(read.levels, blocks))
    with pytest.raises(ValueError):  # the face size must match the blocks
        dds.write_dds(tmp_path / "b.dds", blocks, "bc6h", face_size=9)


@pytest.mark.slow
def test_the_command_line_takes_bc6h_quality(tmp_path):
    from cubebake.cli import main

    out = tmp_path / "out"
    result = CliRunner().invoke(
        main,
        ["bake", str(SAMPLES / "sun_sky.hdr"), "-o", str(out), "--size", "8", "--format", "ktx2",
         "--encoding", "bc6h", "--bc6h-quality", "veryfast", "--irradiance-size", "0"],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "bc6h: ISPC Texture Compressor (ispc-texcomp) 1.0.1, quality veryfast" in result.stderr
    side = json.loads((out / "sun_sky.json").read_text())
    assert side["settings"]["bc6h_quality"] == "veryfast"
    entry = next(e for e in side["outputs"] if e["path"] == "sun_sky.ktx2")
    assert entry["encoder"]["quality"] == "veryfast" and len(entry["decode_error"]) == 4
    refused = CliRunner().invoke(
        main, ["bake", "x.hdr", "-o", str(tmp_path / "o"), "--format", "dds", "--bc6h-quality", "slow"]
    )
    assert refused.exit_code == 2 and "--bc6h-quality applies to --encoding bc6h" in refused.output
