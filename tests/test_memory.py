"""The memory estimate and its check: a bake that would not fit is refused before its pixels are
read, with one line saying the estimate and what to lower; a MemoryError anywhere in a bake is the
same kind of line, with no partial output; the estimate stays above what a bake really uses."""

from __future__ import annotations

import pathlib
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

import cubebake
from cubebake import memory
from cubebake.cli import main
from cubebake.errors import MemoryLimitError, SettingsError
from cubebake.layouts import envmap_extent, input_extent, load_envmap
from cubebake.settings import BakeSettings, level_sizes, parse_memory
from tests.conftest import SAMPLES, child_env, shared_envmap
from tests.imagefiles import truncate, write_oiio

SUN = SAMPLES / "sun_sky.hdr"


def _one_error_line(result, code: int) -> str:
    assert result.exit_code == code, result.output
    assert "Traceback" not in result.stderr
    [line] = result.stderr.splitlines()
    assert line.startswith("cubebake: error: ") and "; " in line
    return line


def _snapshot(folder: pathlib.Path) -> dict:
    return {str(p.relative_to(folder)): (None if p.is_dir() else p.read_bytes()) for p in sorted(folder.rglob("*"))}


@pytest.fixture
def prior(tmp_path) -> pathlib.Path:
    out = tmp_path / "baked"
    result = CliRunner().invoke(main, ["bake", str(SUN), "-o", str(out), "--size", "8", "--irradiance-size", "4", "-q"])
    assert result.exit_code == 0, result.output
    return out


def test_max_memory_is_checked_before_the_pixels_are_read(tmp_path, prior):
    """A truncated EXR has a good header: the memory check refuses the bake before the reader
    meets the missing pixels."""
    whole = tmp_path / "whole.exr"
    write_oiio(whole, np.random.default_rng(1).uniform(0.1, 1, (64, 128, 3)).astype(np.float32))
    truncate(whole, tmp_path / "sky.exr", 0.5)
    before = _snapshot(prior)
    result = CliRunner().invoke(
        main, ["bake", str(tmp_path / "sky.exr"), "-o", str(prior), "--size", "512", "--max-memory", "200MB"]
    )
    line = _one_error_line(result, 1)
    assert re.fullmatch(
        rf"cubebake: error: {re.escape(str(tmp_path / 'sky.exr'))}: this bake needs about [0-9.]+ "
        r"MiB of memory \(cubebake's estimate for a 128 x 64 lat-long input at --size 512\), more "
        r"than the --max-memory limit of 191 MiB; .*raise --max-memory",
        line,
    ), line
    assert _snapshot(prior) == before
    result = CliRunner().invoke(main, ["bake", str(tmp_path / "sky.exr"), "-o", str(prior), "--size", "512"])
    assert "truncated" in _one_error_line(result, 1)  # without the limit the reader speaks


def test_too_little_available_memory_names_what_to_lower(monkeypatch, tmp_path):
    rooitou = shared_envmap("polyhaven_rooitou_park_1k.hdr")
    held = memory.process_rss() or 0
    monkeypatch.setattr(memory, "available_memory", lambda: 900 * 2**20)
    base = max(memory.BASE_BYTES, held + memory.HEADROOM_BYTES)
    result = CliRunner().invoke(main, ["bake", str(rooitou), "-o", str(tmp_path / "o"), "--size", "4096"])
    line = _one_error_line(result, 1)
    assert "more than the 900 MiB this machine has available (MemAvailable)" in line
    sizes = [int(s) for s in re.findall(r"lower --size \(--size (\d+) needs about", line)]
    assert len(sizes) == 1 and sizes[0] < 4096, line
    fits = memory.estimate(input_extent(str(rooitou)), BakeSettings(size=sizes[0]), base=base)
    assert memory.SAFETY * fits.peak - held <= 900 * 2**20
    assert not (tmp_path / "o").exists()


def test_a_memory_error_anywhere_is_one_line_and_leaves_nothing(monkeypatch, prior):
    before = _snapshot(prior)

    def exhausted(*args, **kwargs):
        raise MemoryError

    for target in (
        "cubebake.prefilter.filter_chain",
        "cubebake.outputs.write_chain_exr",
        "cubebake.outputs.write_texture_outputs",
    ):
        with monkeypatch.context() as patch:
            patch.setattr(target, exhausted)
            result = CliRunner().invoke(
                main, ["bake", str(SUN), "-o", str(prior), "--size", "16", "--format", "exr", "--format", "dds"]
            )
        line = _one_error_line(result, 1)
        assert line.startswith(f"cubebake: error: {SUN}: ran out of memory while baking (cubebake's estimate: about ")
        assert line.endswith(
            "no output was written; lower --size (now 16) or --irradiance-size, close other "
            "programs, or bake on a machine with more memory"
        ), line
        assert _snapshot(prior) == before, target


def test_the_api_raises_memory_limit_error(tmp_path):
    with pytest.raises(MemoryLimitError, match="more than the --max-memory limit of 95.4 MiB") as caught:
        cubebake.bake(SUN, tmp_path / "o", size=64, max_memory="100MB")
    assert caught.value.exit_code == 1


def test_the_estimate_is_the_documented_inventory():
    """The terms of a 64-face bake of a 256 x 128 lat-long, by the formulas of the docstring."""
    extent = input_extent(str(SUN))
    assert (extent.kind, extent.texels, extent.channels) == ("latlong", 256 * 128, 3)
    settings = BakeSettings(size=64, formats=("exr", "dds"), encoding="rgba8", irradiance_size=16)
    e = memory.estimate(extent, settings, base=100 << 20)
    chain = sum(6 * n * n for n in level_sizes(64, 7))
    assert e.terms["input"] == 21 * 256 * 128
    assert e.terms["chain"] == 28 * chain + 16 * 6 * 64 * 64
    assert e.terms["irradiance"] == 152 * 6 * 16 * 16
    assert e.terms["exr"] == 16 * chain and e.terms["encoded"] == 2 * 4 * chain
    assert e.peak == max(e.moments.values()) and e.base == 100 << 20
    bigger = memory.estimate(extent, settings.replace(size=128), base=100 << 20)
    assert bigger.peak > e.peak


@pytest.mark.parametrize("name", ["sun_sky.hdr", "studio.exr", "labelled_faces.exr"])
def test_headers_tell_the_size_that_reading_gives(name, tmp_path):
    path = SAMPLES / name
    got = input_extent(str(path))
    want = envmap_extent(load_envmap(path))
    assert (got.kind, got.layout, got.texels, got.face_size) == (want.kind, want.layout, want.texels, want.face_size)


def test_face_patterns_and_crosses_from_their_headers(tmp_path):
    from cubebake.layouts import assemble

    faces = np.random.default_rng(2).uniform(0.1, 1, (6, 8, 8, 3)).astype(np.float32)
    for face, name in zip(faces, ("px", "nx", "py", "ny", "pz", "nz")):
        write_oiio(tmp_path / f"sky_{name}.exr", face)
    write_oiio(tmp_path / "cross.exr", assemble(faces, "hcross"))
    for path in (str(tmp_path / "sky_{face}.exr"), str(tmp_path / "cross.exr")):
        got, want = input_extent(path), envmap_extent(load_envmap(path))
        assert (got.kind, got.layout, got.texels, got.face_size) == (want.kind, want.layout, want.texels, 8)
    assert input_extent(str(tmp_path / "cross.exr")).image_texels == 12 * 64  # the whole cross is decoded


def test_sizes_parse_as_documented():
    assert parse_memory("4GB") == 4 * 10**9 and parse_memory("4GiB") == parse_memory("4g") == 4 << 30
    assert parse_memory("512 MiB") == 512 << 20 and parse_memory("1.5K") == 1536 and parse_memory("100") == 100
    for bad in ("lots", "0", "-1GB", "4 XB", ""):
        with pytest.raises(SettingsError, match="--max-memory must be a size such as 4GB"):
            parse_memory(bad)
    assert BakeSettings(max_memory="2GiB").max_memory == 2 << 30
    for bad in (True, 0, -5, 2.5, [1]):
        with pytest.raises(SettingsError, match="--max-memory must be a size"):
            BakeSettings(max_memory=bad)
    result = CliRunner().invoke(main, ["bake", str(SUN), "-o", "unused", "--max-memory", "lots"])
    assert result.exit_code == 2 and "--max-memory must be a size such as 4GB" in result.stderr


LAUNCHER = (
    "import resource, subprocess, sys; code = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL).returncode; "
    "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); sys.exit(code)"
)


def _peak_rss(args: list[str]) -> int:
    """The peak resident memory (bytes) of a ``cubebake`` process with ``args``, started from a
    small launcher: a child's ru_maxrss counts the image it was forked from, and this test
    process may be larger than the bake (Linux: ru_maxrss in kilobytes)."""
    cmd = [sys.executable, "-c", LAUNCHER, sys.executable, "-m", "cubebake", *args]
    done = subprocess.run(cmd, env=child_env(), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return int(done.stdout.split()[-1]) * 1024


@pytest.mark.slow  # a 1024-face bake process
def test_the_estimate_stays_above_a_real_bake(tmp_path):
    """The calibration, at one point where the chain dominates: a 1024-face bake of a 1k lat-long
    (measured 624 MiB, estimated 701 MiB when this was written; bench/bench_memory.py has more)."""
    rooitou = shared_envmap("polyhaven_rooitou_park_1k.hdr")
    if sys.platform != "linux":
        pytest.skip("ru_maxrss is in kilobytes on Linux only")
    measured = _peak_rss(["bake", str(rooitou), "-o", str(tmp_path), "--size", "1024", "-q"])
    guess = memory.estimate(input_extent(str(rooitou)), BakeSettings(size=1024), base=memory.BASE_BYTES).peak
    assert measured <= memory.SAFETY * guess, (measured / 2**20, guess / 2**20)
    assert guess <= 1.5 * measured, (measured / 2**20, guess / 2**20)
    shutil.rmtree(tmp_path, ignore_errors=True)


@pytest.mark.slow  # two 256-face GGX bake processes
@pytest.mark.parametrize("mapping", ["gltf", "filament"])
def test_the_ggx_estimate_plans_the_bake_s_block_sets_and_stays_above_it(tmp_path, mapping):
    """A GGX chain's block sets are those the planner gives its components (coarsened by their
    share, point taps where blocks would hold few texels), not one set per exponent: the
    estimate reads them from the planner itself and the 256-face bake of a 1k lat-long stays
    within the calibration's band (measured 416 / 467 MiB, estimated 487 / 591 MiB when this was
    written; one set per exponent estimated 1383 / 1459 MiB)."""
    from cubebake.lobes import settings_ggx_levels
    from cubebake.prefilter import plan_mixture_chain
    from cubebake.texels import input_texels

    rooitou = shared_envmap("polyhaven_rooitou_park_1k.hdr")
    if sys.platform != "linux":
        pytest.skip("ru_maxrss is in kilobytes on Linux only")
    settings = BakeSettings(size=256, lobe="ggx", roughness_map=mapping)
    mixtures = [(exponents, coefficients) for exponents, coefficients, _ in settings_ggx_levels(settings)]
    sizes = level_sizes(256, settings.mip_count)[1:]
    plan = plan_mixture_chain(input_texels(load_envmap(str(rooitou))), mixtures, sizes)
    guess = memory.estimate(input_extent(str(rooitou)), settings, base=memory.BASE_BYTES)
    assert guess.terms["blocks"] == sum(6 * (2 * b) ** 2 * 32 * 8 for b in plan.block_sets)
    measured = _peak_rss(
        ["bake", str(rooitou), "-o", str(tmp_path), "--size", "256", "--lobe", "ggx", "--roughness-map", mapping, "-q"]
    )
    assert measured <= memory.SAFETY * guess.peak, (measured / 2**20, guess.peak / 2**20)
    assert guess.peak <= 1.5 * measured, (measured / 2**20, guess.peak / 2**20)


def test_the_estimate_from_python():
    settings = BakeSettings(size=128, formats=("exr", "ktx2"), encoding="rgbm")
    got = cubebake.estimate_memory(str(SUN), settings)
    assert got.peak == memory.estimate(input_extent(str(SUN)), settings, base=got.base).peak
    assert cubebake.estimate_memory(str(SAMPLES / "no_such_file.hdr"), settings) is None
