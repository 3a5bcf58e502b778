"""Bad input as users make it, through the CLI: each case gives exactly one line
``cubebake: error: <file>: <problem>; <fix>`` on stderr, exit code 1 (input, failed write) or 2
(settings, usage), no traceback, nothing on stdout, and leaves every folder as it was: a previous
bake's outputs in the output folder stay byte-identical and no new file or folder appears.

The cases are data (CASES); each names the command line with placeholders, the exit code, the
file the message must start with and a pattern of the problem.
"""

from __future__ import annotations

import json
import os
import pathlib
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from cubebake.cli import main
from tests.conftest import ROOT
from tests.imagefiles import truncate, write_oiio

ERROR_LINE = re.compile(r"cubebake: error: (?P<text>.+)")


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """Every bad input as ``<case>/env.<ext>`` (so a bake would write env.*), and a previous bake of
    a good ``env.exr`` in ``prior/`` to copy into each case's output folder."""
    root = tmp_path_factory.mktemp("user_errors")
    rng = np.random.default_rng(7)

    def case(name: str) -> pathlib.Path:
        folder = root / name
        folder.mkdir()
        return folder

    good = rng.uniform(0.1, 1.0, (16, 32, 3)).astype(np.float32)
    write_oiio(case("good") / "env.exr", good)
    (case("empty") / "env.hdr").write_bytes(b"")
    (case("text") / "env.hdr").write_text("sky colours, not an image\n")
    write_oiio(root / "big.exr", rng.uniform(0.1, 1.0, (64, 128, 3)).astype(np.float32))
    truncate(root / "big.exr", case("truncated") / "env.exr", 0.5)
    write_oiio(case("two_channels") / "env.exr", good[:, :, :2].copy())
    write_oiio(case("aspect_3_2") / "env.exr", rng.uniform(0.1, 1.0, (20, 30, 3)).astype(np.float32))
    write_oiio(case("black") / "env.exr", np.zeros((16, 32, 3), np.float32))
    write_oiio(case("all_nan") / "env.exr", np.full((16, 32, 3), np.nan, np.float32))
    faces = case("faces")
    for face in ("px", "nx", "py", "ny", "pz"):  # nz is missing
        write_oiio(faces / f"env_{face}.exr", rng.uniform(0.1, 1.0, (8, 8, 3)).astype(np.float32))
    (case("folder_input") / "env.exr").mkdir()
    write_oiio(case("one_texel") / "env.exr", np.full((1, 1, 3), 0.5, np.float32))
    tall = case("faces_tall")  # px is 8 wide and 12 high, the others 8 x 8
    mixed = case("faces_mixed")  # nz is 4 x 4, the others 8 x 8
    for face in ("px", "nx", "py", "ny", "pz", "nz"):
        write_oiio(
            tall / f"env_{face}.exr", rng.uniform(0.1, 1.0, (12 if face == "px" else 8, 8, 3)).astype(np.float32)
        )
        write_oiio(
            mixed / f"env_{face}.exr",
            rng.uniform(0.1, 1.0, (4, 4, 3) if face == "nz" else (8, 8, 3)).astype(np.float32),
        )
    (case("not_a_texture") / "env.ktx2").write_text("not a KTX2 file")
    ktx2_identifier = bytes([0xAB, 0x4B, 0x54, 0x58, 0x20, 0x32, 0x30, 0xBB, 0x0D, 0x0A, 0x1A, 0x0A])
    (case("ktx2_input") / "env.ktx2").write_bytes(ktx2_identifier + bytes(100))
    (case("truncated_pfm") / "env.pfm").write_bytes(b"PF\n32 16\n-1.0\n" + bytes(1000))
    (case("bad_pfm_header") / "env.pfm").write_bytes(b"PF\n32 sixteen\n-1.0\n" + bytes(32 * 16 * 12))
    (case("unknown_format") / "env.xyz").write_bytes(b"\x00\x01 no image format has these bytes")
    (root / "a_file").write_text("a file where a folder should be")
    (root / "a_folder.exr").mkdir()

    prior = root / "prior"
    result = CliRunner().invoke(
        main,
        [
            "bake",
            str(root / "good" / "env.exr"),
            "-o",
            str(prior),
            "--size",
            "8",
            "--irradiance-size",
            "4",
            "--format",
            "exr",
            "--format",
            "dds",
            "-q",
        ],
    )
    assert result.exit_code == 0, result.output
    return root


def snapshot(folder: pathlib.Path) -> dict[str, bytes | None]:
    """Every file and folder below ``folder``: relative path -> bytes (None for a folder)."""
    out = {}
    for path in sorted(folder.rglob("*")):
        out[str(path.relative_to(folder))] = None if path.is_dir() else path.read_bytes()
    return out


G = "{root}/good/env.exr"
O = "{out}"
# (id, command line, exit code, the file the message names, pattern of "<problem>; <fix>")
CASES = [
    # -- input files (exit 1)
    (
        "missing file",
        ["bake", "{root}/good/nope.hdr", "-o", O],
        1,
        "{root}/good/nope.hdr",
        r"file not found; check the path",
    ),
    (
        "folder as input",
        ["bake", "{root}/folder_input/env.exr", "-o", O],
        1,
        "{root}/folder_input/env.exr",
        r"is a folder, not an image file; pass an image file",
    ),
    (
        "empty file",
        ["bake", "{root}/empty/env.hdr", "-o", O],
        1,
        "{root}/empty/env.hdr",
        r"file is empty \(0 bytes\); export or download the file again",
    ),
    (
        "text renamed .hdr",
        ["bake", "{root}/text/env.hdr", "-o", O],
        1,
        "{root}/text/env.hdr",
        r"cannot read the image \(.+\); pass an \.hdr, \.exr",
    ),
    (
        "truncated exr",
        ["bake", "{root}/truncated/env.exr", "-o", O],
        1,
        "{root}/truncated/env.exr",
        r"cannot read the pixels, the file is truncated or damaged \(.+\); export or download the file again",
    ),
    (
        "truncated pfm",
        ["bake", "{root}/truncated_pfm/env.pfm", "-o", O],
        1,
        "{root}/truncated_pfm/env.pfm",
        r"PFM pixel data is truncated: 1000 bytes after the header, where 32 x 16 texels of 3 float32 channel\(s\) "
        r"need 6144; export or download the file again",
    ),
    (
        "bad pfm header",
        ["bake", "{root}/bad_pfm_header/env.pfm", "-o", O],
        1,
        "{root}/bad_pfm_header/env.pfm",
        r"PFM header is broken: the height 'sixteen' is not a whole number; export or download the file again",
    ),
    (
        "KTX2 as input",
        ["bake", "{root}/ktx2_input/env.ktx2", "-o", O],
        1,
        "{root}/ktx2_input/env.ktx2",
        r"is a KTX2 file, which cubebake writes but does not read; bake from the \.exr",
    ),
    (
        "unknown format",
        ["bake", "{root}/unknown_format/env.xyz", "-o", O],
        1,
        "{root}/unknown_format/env.xyz",
        r"cannot read the image \(no reader knows this file's format\); pass an \.hdr",
    ),
    (
        "2 channels",
        ["bake", "{root}/two_channels/env.exr", "-o", O],
        1,
        "{root}/two_channels/env.exr",
        r"image has 2 channels \(R, G\), cubebake needs grey, RGB or RGBA; save it with 1, 3 or 4 channels",
    ),
    (
        "3:2 image",
        ["bake", "{root}/aspect_3_2/env.exr", "-o", O],
        1,
        "{root}/aspect_3_2/env.exr",
        r"a 30 x 20 image fits no environment-map layout; use one of the aspect ratios 2:1 lat-long",
    ),
    (
        "face file missing",
        ["bake", "{root}/faces/env_{{face}}.exr", "-o", O],
        1,
        "{root}/faces/env_{{face}}.exr",
        r"face file\(s\) missing: env_nz\.exr; provide all six faces",
    ),
    (
        "1 x 1 image",
        ["bake", "{root}/one_texel/env.exr", "-o", O, "--size", "8"],
        1,
        "{root}/one_texel/env.exr",
        r"a 1 x 1 image is one colour, not an angular probe; pass --layout probe to bake it as one",
    ),
    (
        "face not square",
        ["bake", "{root}/faces_tall/env_{{face}}.exr", "-o", O],
        1,
        "{root}/faces_tall/env_px.exr",
        r"face is 8 x 12 texels \(width x height\), but a cube face must be square; export all six faces at one square size",
    ),
    (
        "faces of two sizes",
        ["bake", "{root}/faces_mixed/env_{{face}}.exr", "-o", O],
        1,
        "{root}/faces_mixed/env_nz.exr",
        r"face is 4 x 4 texels, but env_px\.exr is 8 x 8: every face must have the same size; export all six faces at one",
    ),
    (
        "all black",
        ["bake", "{root}/black/env.exr", "-o", O, "--size", "8"],
        1,
        "{root}/black/env.exr",
        r"the environment's mean is zero in channel R, so it cannot be normalized .*; pass --no-normalize",
    ),
    (
        "all NaN",
        ["bake", "{root}/all_nan/env.exr", "-o", O, "--size", "8"],
        1,
        "{root}/all_nan/env.exr",
        r"mean is zero in channel R.*; pass --no-normalize",
    ),
    (
        "layout mismatch",
        ["bake", G, "-o", O, "--layout", "hcross"],
        1,
        G,
        r"a 32 x 16 image does not fit --layout hcross, which needs an aspect ratio of 4:3 .*; pass the layout",
    ),
    (
        "layout faces without pattern",
        ["bake", G, "-o", O, "--layout", "faces"],
        1,
        G,
        r"--layout faces needs a file pattern containing \{face\}; pass e\.g\. sky_\{face\}\.hdr",
    ),
    # -- the output folder
    (
        "output is a file",
        ["bake", G, "-o", "{root}/a_file"],
        2,
        "{root}/a_file",
        r"output path exists and is not a folder; pass -o with a folder",
    ),
    (
        "output below a file",
        ["bake", G, "-o", "{root}/a_file/baked"],
        2,
        "{root}/a_file/baked",
        r"output path is inside .*a_file, which is a file; pass -o with a folder",
    ),
    # -- settings and usage (exit 2)
    (
        "size 0",
        ["bake", G, "-o", O, "--size", "0"],
        2,
        None,
        r"--size must be a positive whole number, got 0; pass --size N with N >= 1",
    ),
    (
        "size huge",
        ["bake", G, "-o", O, "--size", "100000"],
        2,
        None,
        r"--size 100000 is larger than the limit 8192; pass --size N with N <= 8192",
    ),
    (
        "mips too many",
        ["bake", G, "-o", O, "--size", "16", "--mips", "9"],
        2,
        None,
        r"--mips 9 does not fit a 16-texel face, whose full chain has 5 levels; pass --mips between 1 and 5",
    ),
    (
        "alpha-max 0.5",
        ["bake", G, "-o", O, "--alpha-max", "0.5"],
        2,
        None,
        r"--alpha-max must be a finite number >= 1, got 0\.5; pass e\.g\. --alpha-max 2048",
    ),
    (
        "lobe cook",
        ["bake", G, "-o", O, "--lobe", "cook"],
        2,
        None,
        r"invalid value for '--lobe': 'cook' is not one of 'phong', 'blinn', 'ggx'; see 'cubebake bake --help'",
    ),
    (
        "range with rgba16f",
        ["bake", G, "-o", O, "--range", "4"],
        2,
        None,
        r"--range applies to the scaled encodings .*, not to rgba16f.*; drop --range or pick a scaled --encoding",
    ),
    (
        "range that clips everything",
        ["bake", G, "-o", O, "--encoding", "rgba8", "--format", "dds", "--range", "1e-30", "--size", "8"],
        2,
        None,
        r"--range 1e-30 clips 100% of the chain's texels and 100% of its energy: the rgba8 levels would be flat at R; "
        r"pass a larger --range, or --range auto",
    ),
    (
        "range not a number",
        ["bake", G, "-o", O, "--encoding", "rgba8", "--range", "bright"],
        2,
        None,
        r"invalid value: 'bright' is neither 'auto' nor a number; see 'cubebake bake --help'",
    ),
    (
        "dds-legacy with rgb10a2",
        ["bake", G, "-o", O, "--encoding", "rgb10a2", "--format", "dds", "--dds-legacy"],
        2,
        None,
        r"--dds-legacy cannot describe the rgb10a2 encoding .*; drop --dds-legacy or use --encoding rgba8",
    ),
    (
        "dds-legacy without dds",
        ["bake", G, "-o", O, "--encoding", "rgba8", "--dds-legacy"],
        2,
        None,
        r"--dds-legacy needs --format dds; add --format dds",
    ),
    ("threads 0", ["bake", G, "-o", O, "--threads", "0"], 2, None, r"--threads must be a positive whole number"),
    ("sh-order 5", ["bake", G, "-o", O, "--sh-order", "5"], 2, None, r"--sh-order must be 0 \.\. 4, got 5; pass"),
    (
        "format twice",
        ["bake", G, "-o", O, "--format", "dds", "--format", "dds"],
        2,
        None,
        r"--format repeats a container: dds, dds; give each --format once",
    ),
    ("rotate-y inf", ["bake", G, "-o", O, "--rotate-y", "inf"], 2, None, r"--rotate-y must be a finite number"),
    (
        "window param without window",
        ["bake", G, "-o", O, "--sh-window-param", "3"],
        2,
        None,
        r"--sh-window-param 3 was given without a window; pass --sh-window hann or lanczos",
    ),
    (
        "unknown option",
        ["bake", G, "-o", O, "--mipss", "8"],
        2,
        None,
        r"no such option:? '?--mipss'?; did you mean '?--mips'?\? \(see 'cubebake bake --help'\)",
    ),  # click's quotes vary
    ("missing -o", ["bake", G], 2, None, r"missing option '-o' / '--output'; see 'cubebake bake --help'"),
    ("unknown command", ["frobnicate"], 2, None, r"no such command 'frobnicate'; see 'cubebake --help'"),
    # -- convert
    (
        "convert missing file",
        ["convert", "{root}/good/nope.hdr", "{out}/x.exr"],
        1,
        "{root}/good/nope.hdr",
        r"file not found",
    ),
    (
        "convert truncated",
        ["convert", "{root}/truncated/env.exr", "{out}/x.exr"],
        1,
        "{root}/truncated/env.exr",
        r"truncated or damaged",
    ),
    (
        "convert to .png",
        ["convert", G, "{out}/x.png"],
        2,
        "{out}/x.png",
        r"cannot write \.png; name the output \.exr or \.hdr",
    ),
    (
        "convert onto a folder",
        ["convert", G, "{root}/a_folder.exr"],
        2,
        "{root}/a_folder.exr",
        r"the output is an existing folder; pass a file name",
    ),
    (
        "convert into a file",
        ["convert", G, "{root}/a_file/x.exr"],
        2,
        "{root}/a_file/x.exr",
        r".*a_file is a file, not a folder; pass an output path in a folder",
    ),
    (
        "convert onto its input",
        ["convert", G, G],
        2,
        G,
        r"this output would overwrite the input file; pass another output path",
    ),
    (
        "convert onto its input, spelt otherwise",
        ["convert", G, "{root}/good/../good/env.exr", "--out-layout", "hcross"],
        2,
        "{root}/good/../good/env.exr",
        r"this output would overwrite the input file; pass another output path",
    ),
    (
        "convert onto an input face",
        [
            "convert",
            "{root}/faces_mixed/env_{{face}}.exr",
            "{root}/faces_mixed/env_{{face}}.exr",
            "--out-layout",
            "faces",
        ],
        2,
        "{root}/faces_mixed/env_px.exr",
        r"this output would overwrite the input file; pass another output path",
    ),
    (
        "convert layout mismatch",
        ["convert", G, "{out}/x.exr", "--layout", "vcross"],
        1,
        G,
        r"does not fit --layout vcross",
    ),
    (
        "convert size 0",
        ["convert", G, "{out}/x.exr", "--size", "0"],
        2,
        None,
        r"invalid value for '--size': 0 is not in the range 1<=x<=8192; see 'cubebake convert --help'",
    ),
    # -- inspect
    ("inspect missing", ["inspect", "{out}/nope.dds"], 1, "{out}/nope.dds", r"file not found; check the path"),
    ("inspect folder", ["inspect", "{out}"], 1, "{out}", r"is a folder, not a file; pass one output file"),
    (
        "inspect not a texture",
        ["inspect", "{root}/not_a_texture/env.ktx2"],
        1,
        "{root}/not_a_texture/env.ktx2",
        r"not a DDS, KTX2 or EXR file \(unknown first bytes\); inspect a file written by cubebake",
    ),
    (
        "inspect truncated",
        ["inspect", "{root}/truncated/env.exr"],
        1,
        "{root}/truncated/env.exr",
        r"cannot read EXR .*; the file is truncated or damaged",
    ),
]


def check_one_error_line(result, code: int, file: str | None, pattern: str) -> None:
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    assert result.exit_code == code, result.output
    assert result.stdout == ""
    lines = result.stderr.splitlines()
    assert "Traceback" not in result.stderr
    errors = [line for line in lines if line.startswith("cubebake: error: ")]
    assert len(errors) == 1, lines
    # anything else is a cubebake warning (e.g. the NaN texels that made a map black)
    assert all(line.startswith("cubebake: warning: ") for line in lines if line not in errors), lines
    text = ERROR_LINE.fullmatch(errors[0])["text"]
    if file is not None:
        assert text.startswith(f"{file}: "), text
        text = text[len(file) + 2 :]
    assert "; " in text, f"no fix given: {text}"
    assert re.search(pattern, text), text


@pytest.mark.parametrize("args,code,file,pattern", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_gives_one_line_and_changes_nothing(work, tmp_path, args, code, file, pattern):
    out = tmp_path / "baked"
    shutil.copytree(work / "prior", out)
    before_out, before_work = snapshot(out), snapshot(work)
    fill = {"root": str(work), "out": str(out)}
    result = CliRunner().invoke(main, [a.format(**fill) for a in args])
    check_one_error_line(result, code, None if file is None else file.format(**fill), pattern)
    assert snapshot(out) == before_out  # the previous bake is untouched, no staging folder is left
    assert snapshot(work) == before_work  # no output file or folder appeared anywhere else


def test_output_that_would_overwrite_the_input(work, tmp_path):
    shutil.copytree(work / "prior", tmp_path / "baked")
    before = snapshot(tmp_path)
    source = tmp_path / "baked" / "env.exr"  # a previous bake's chain, baked again into its own folder
    result = CliRunner().invoke(main, ["bake", str(source), "-o", str(tmp_path / "baked"), "--size", "8"])
    check_one_error_line(result, 2, str(source), r"this output would overwrite the input file; pass another -o")
    assert snapshot(tmp_path) == before
    result = CliRunner().invoke(main, ["bake", str(source), "-o", str(tmp_path / "again"), "--size", "8", "-q"])
    assert result.exit_code == 0, result.output


@pytest.mark.parametrize("encoding", ["rgbm", "rgba8"])
def test_scaled_dds_outputs_are_not_taken_for_radiance(work, tmp_path, encoding):
    """cubebake's 8-bit DDS outputs store gamma / RGBM values over a range R: read as linear UNORM
    they would bake wrong radiance without a word, so the sidecar beside them refuses them."""
    baked = tmp_path / "baked"
    result = CliRunner().invoke(
        main,
        [
            "bake",
            str(work / "good" / "env.exr"),
            "-o",
            str(baked),
            "--size",
            "8",
            "--irradiance-size",
            "0",
            "--format",
            "dds",
            "--encoding",
            encoding,
            "-q",
        ],
    )
    assert result.exit_code == 0, result.output
    names = ["env.dds"] + (["env_miplevel.dds"] if encoding == "rgbm" else [])
    for name in names:
        before = snapshot(tmp_path)
        result = CliRunner().invoke(main, ["bake", str(baked / name), "-o", str(tmp_path / "again")])
        role = "miplevel" if "miplevel" in name else "specular"
        check_one_error_line(
            result,
            1,
            str(baked / name),
            rf"is a cubebake (r8|{encoding}) output \({role}; env\.json says so\), not linear "
            r"radiance; bake from the \.exr",
        )
        assert snapshot(tmp_path) == before


def test_new_output_folder_is_not_left_behind(work, tmp_path):
    out = tmp_path / "new" / "deeper"
    result = CliRunner().invoke(main, ["bake", str(work / "black" / "env.exr"), "-o", str(out), "--size", "8"])
    check_one_error_line(result, 1, str(work / "black" / "env.exr"), r"the environment's mean is zero")
    assert list(tmp_path.iterdir()) == []


@pytest.fixture
def immutable_folder(work, tmp_path):
    """An output folder holding a previous bake that even root cannot write to (``chattr +i``)."""
    out = tmp_path / "locked"
    shutil.copytree(work / "prior", out)
    chattr = shutil.which("chattr")
    if chattr is None:
        pytest.skip("chattr is not installed: no folder is read-only for root without it")
    done = subprocess.run([chattr, "+i", str(out)], capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"chattr +i is not possible here ({done.stderr.strip()}); root ignores permission bits")
    try:
        yield out
    finally:
        subprocess.run([chattr, "-i", str(out)], check=True)


def test_unwritable_output_folder(work, immutable_folder):
    before = snapshot(immutable_folder)
    args = [
        "bake",
        str(work / "good" / "env.exr"),
        "-o",
        str(immutable_folder),
        "--size",
        "8",
        "--irradiance-size",
        "4",
    ]
    result = CliRunner().invoke(main, args)
    check_one_error_line(result, 1, str(immutable_folder), r"operation not permitted .*; choose a folder you can write")
    result = CliRunner().invoke(main, ["convert", str(work / "good" / "env.exr"), str(immutable_folder / "x.exr")])
    check_one_error_line(result, 1, str(immutable_folder / "x.exr"), r"operation not permitted")
    result = CliRunner().invoke(main, args[:3] + [str(immutable_folder / "sub")] + args[4:])
    check_one_error_line(result, 1, str(immutable_folder / "sub"), r"operation not permitted")
    assert snapshot(immutable_folder) == before


def test_nan_texels_are_one_warning_and_the_bake_succeeds(tmp_path):
    pixels = np.random.default_rng(3).uniform(0.1, 1.0, (16, 32, 3)).astype(np.float32)
    pixels[2, 3, 1] = np.nan
    pixels[4, 4] = -1.0
    pixels[5, 6, 0] = np.inf
    write_oiio(tmp_path / "env.exr", pixels)
    result = CliRunner().invoke(
        main,
        ["bake", str(tmp_path / "env.exr"), "-o", str(tmp_path / "out"), "--size", "8", "--irradiance-size", "4", "-q"],
    )
    assert result.exit_code == 0, result.output
    assert result.stderr.splitlines() == [
        f"cubebake: warning: {tmp_path / 'env.exr'}: 3 texel(s) with NaN, infinite or negative values were set to 0 "
        "(black), and the bake used them so; if they should have a colour, fix them where the map was made and "
        "export it again"
    ]
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "env.exr",
        "env.json",
        "env_irradiance.exr",
        "env_irradiance_sh.exr",
    ]


def test_real_entry_point_prints_one_line(work):
    """``python -m cubebake`` (not the test runner): the program name, one line, exit 2, no traceback."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "cubebake",
            "bake",
            str(work / "good" / "env.exr"),
            "-o",
            str(work / "never"),
            "--lobe",
            "cook",
        ],
        capture_output=True,
        text=True,
        env=env,
    )
    assert done.returncode == 2
    assert done.stderr.splitlines() == [
        "cubebake: error: invalid value for '--lobe': 'cook' is not one of 'phong', 'blinn', 'ggx'; see 'cubebake bake --help'"
    ]
    assert not (work / "never").exists()


def test_quiet_keeps_warnings(tmp_path):
    """-q drops the report, not the warnings: the SH ringing of a map with a sun (without the
    default window, which keeps it non-negative) is one line saying what it means and what to do."""
    sun = ROOT / "sample_envmaps" / "sun_sky.hdr"
    result = CliRunner().invoke(
        main,
        ["bake", str(sun), "-o", str(tmp_path), "--size", "8", "--irradiance-size", "4", "--sh-window", "none", "-q"],
    )
    assert result.exit_code == 0, result.output
    assert result.stdout == ""
    [line] = result.stderr.splitlines()
    assert line.startswith(f"cubebake: warning: {sun}: the SH irradiance rings below zero (minimum RGB -")
    assert "negative diffuse light" in line
    assert line.endswith("; pass --sh-window auto (the default) or hann / lanczos to dering it")


def test_the_sample_bakes_without_a_warning(tmp_path):
    """``make bake`` on the bundled sample: its sun makes the unwindowed SH ring below zero, so
    the default window (auto) is the weakest hann that keeps it non-negative, and the sidecar
    says so; the report's SH line says what its numbers are."""
    sun = ROOT / "sample_envmaps" / "sun_sky.hdr"
    result = CliRunner().invoke(main, ["bake", str(sun), "-o", str(tmp_path), "--size", "16", "--irradiance-size", "8"])
    assert result.exit_code == 0, result.output
    assert "warning" not in result.stderr, result.stderr
    window = json.loads((tmp_path / "sun_sky.json").read_text())["sh"]["window"]
    assert window["requested"] == "auto" and window["name"] == "hann" and window["param"] > 0
    sidecar = json.loads((tmp_path / "sun_sky.json").read_text())
    assert min(sidecar["sh"]["min_irradiance"]) >= 0 and not sidecar["sh"]["irradiance_negative"]
    [line] = [line for line in result.stderr.splitlines() if "SH" in line]
    assert re.fullmatch(
        r"  diffuse light: 9 SH coefficients \(order 2, hann window W = [0-9.]+, the weakest that keeps "
        r"it non-negative\) differ from the exact irradiance cube by [0-9.]+% of the mean "
        r"irradiance on average, [0-9.]+% at most \(a few SH bands smooth a sun's light; the irradiance cube "
        r"holds it exactly\)",
        line,
    ), line


def test_auto_window_is_no_window_where_nothing_rings(work, tmp_path):
    result = CliRunner().invoke(
        main, ["bake", str(work / "good" / "env.exr"), "-o", str(tmp_path), "--size", "8", "--irradiance-size", "4"]
    )
    assert result.exit_code == 0, result.output
    window = json.loads((tmp_path / "env.json").read_text())["sh"]["window"]
    assert window == {
        "requested": "auto",
        "name": "none",
        "requested_param": 0.0,
        "param": 0.0,
        "band_weights": [1.0, 1.0, 1.0],
    }
    assert "(order 2, no window)" in result.stderr


def test_one_texel_bakes_as_a_probe_when_asked(work, tmp_path):
    result = CliRunner().invoke(
        main,
        ["bake", str(work / "one_texel" / "env.exr"), "-o", str(tmp_path), "--size", "8", "--layout", "probe", "-q"],
    )
    assert result.exit_code == 0, result.output
