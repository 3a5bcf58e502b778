"""What the scaled encodings lose, as a bake reports it: the decode error per level in the sidecar
and the summary, the range chosen by that error, a warning where it shows."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from click.testing import CliRunner

import cubebake
from cubebake import encode as E
from cubebake.cli import main
from cubebake.io.dds import read_dds
from tests.conftest import SAMPLES, shared_envmap

SUN = SAMPLES / "sun_sky.hdr"


@pytest.mark.filterwarnings("ignore::cubebake.pipeline.EncodingLossWarning")  # 16 faces of a sun in 8 bits
@pytest.mark.parametrize("encoding", ["rgba8", "rgbm"])
def test_the_sidecar_records_the_decode_error_of_the_files_written(tmp_path, encoding):
    result = cubebake.bake(SUN, tmp_path, size=16, irradiance_size=4, formats=("dds", "ktx2"), encoding=encoding)
    entries = {(e["role"], e["container"]): e for e in result.sidecar["outputs"]}
    spec = entries[("specular", "dds")]
    assert spec["range_choice"] == {"method": "auto", "objective": E.OBJECTIVE, "value": spec["range_choice"]["value"]}
    assert entries[("specular", "ktx2")]["decode_error"] == spec["decode_error"]
    written = read_dds(tmp_path / spec["path"])
    want = E.decode_errors(result.chain, written.levels, encoding, spec["range"])
    assert spec["decode_error"] == [{"level": e.level, "median": e.median, "p99": e.p99} for e in want]
    assert spec["range_choice"]["value"] == pytest.approx(max(e.p99 for e in want), rel=0.5)  # on samples
    irradiance = entries[("irradiance", "dds")]
    assert len(irradiance["decode_error"]) == 1 and irradiance["range_choice"]["method"] == "auto"
    if encoding == "rgbm":
        level = entries[("miplevel", "dds")]
        assert level["decode_error"] is None and level["range_choice"] is None


def test_float_encodings_record_no_decode_error(tmp_path):
    result = cubebake.bake(SUN, tmp_path, size=8, irradiance_size=0, formats=("dds",), encoding="rgb9e5")
    spec = next(e for e in result.sidecar["outputs"] if e["role"] == "specular")
    assert spec["decode_error"] is None
    assert spec["range_choice"] == {"method": "fixed", "objective": None, "value": None}


def test_the_summary_shows_the_error_per_level_and_the_range(tmp_path):
    result = CliRunner().invoke(
        main,
        [
            "bake",
            str(SUN),
            "-o",
            str(tmp_path),
            "--size",
            "16",
            "--irradiance-size",
            "4",
            "--format",
            "ktx2",
            "--encoding",
            "rgba8",
        ],
    )
    assert result.exit_code == 0, result.output
    lines = result.stderr.splitlines()
    lines = lines[[k for k, line in enumerate(lines) if line.startswith("baked ")][0] :]  # after any warning
    assert lines[1].endswith("rgba8 decode error: median   p99")
    side = json.loads((tmp_path / "sun_sky.json").read_text())
    errors = next(e for e in side["outputs"] if e["role"] == "specular")["decode_error"]
    for row, error in zip(lines[2:7], errors):
        assert row.endswith(f"{100 * error['median']:6.2f}% {100 * error['p99']:6.2f}%"), row
    [line] = [line for line in lines if "range R" in line]
    assert re.fullmatch(
        r"  rgba8 \(KTX2\): range R = [0-9.]+, chosen to make the worst level's 99th-percentile decode "
        r"error smallest \([0-9.]+%\); it clips [0-9.]+% of the chain's energy in [0-9.]+% of its "
        r"texels",
        line,
    ), line


def test_a_range_that_costs_precision_is_one_warning_per_cube(tmp_path):
    result = CliRunner().invoke(
        main,
        [
            "bake",
            str(SUN),
            "-o",
            str(tmp_path),
            "--size",
            "16",
            "--irradiance-size",
            "4",
            "--format",
            "dds",
            "--format",
            "ktx2",
            "--encoding",
            "rgba8",
            "--range",
            "1e5",
            "-q",
        ],
    )
    assert result.exit_code == 0, result.output
    warnings = result.stderr.splitlines()
    assert len(warnings) == 2, warnings
    specular, irradiance = warnings
    assert specular.startswith(
        f"cubebake: warning: {tmp_path / 'sun_sky.dds'} and {tmp_path / 'sun_sky.ktx2'}: "
        "rgba8 with range R = 100000 loses precision: decoded, level "
    )
    assert specular.endswith(
        "which shows as banding; use --encoding rgb9e5 or rgba16f, which keep HDR precision, or --range auto"
    )
    assert "its one level differs from the float chain by a median" in irradiance


def test_rooitou_park_in_rgba8_auto_range_stays_below_the_warning(tmp_path):
    """The clip-energy rule kept the sun (R = 3000) and left every level at a median error over
    5% in rgba8; the error-driven range clips the sun in the sharp levels and keeps all below."""
    rooitou = shared_envmap("polyhaven_rooitou_park_1k.hdr")
    auto = cubebake.bake(rooitou, tmp_path / "auto", size=64, irradiance_size=0, formats="dds", encoding="rgba8")
    spec = next(e for e in auto.sidecar["outputs"] if e["role"] == "specular")
    assert max(lv["median"] for lv in spec["decode_error"]) < E.MEDIAN_ERROR_WARNING
    assert spec["range"] < 100 and spec["clipped_energy_fraction"] > 0.1  # the sun, clipped
    with pytest.warns(cubebake.pipeline.EncodingLossWarning):
        kept = cubebake.bake(
            rooitou, tmp_path / "kept", size=64, irradiance_size=0, formats="dds", encoding="rgba8", range=3000.0
        )
    spec = next(e for e in kept.sidecar["outputs"] if e["role"] == "specular")
    assert min(lv["median"] for lv in spec["decode_error"]) > E.MEDIAN_ERROR_WARNING
    assert np.isclose(spec["clipped_energy_fraction"], 0.0)
