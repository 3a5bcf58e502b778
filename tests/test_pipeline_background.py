"""The chain's EXR is written on a second thread while the bake computes the irradiance and the
sidecar: its errors, and errors of the steps it overlaps, must leave nothing behind."""

from __future__ import annotations

import json

import pytest

import cubebake.io.exr
import cubebake.outputs
import cubebake.sh
from cubebake import pipeline
from cubebake.errors import InputError, OutputError
from tests.conftest import SAMPLES

SUN = SAMPLES / "sun_sky.hdr"


def test_a_failing_background_write_raises_and_leaves_no_folder(tmp_path, monkeypatch):
    def failing(folder, name, chain, encoding):  # the chain's EXR, written in the background
        raise OutputError("disk full", path=folder / f"{name}.exr")

    monkeypatch.setattr(cubebake.outputs, "write_chain_exr", failing)
    with pytest.raises(OutputError, match="disk full"):
        pipeline.bake(SUN, tmp_path / "new" / "out", size=16, irradiance_size=4)
    assert not (tmp_path / "new").exists()


def test_a_failing_step_during_the_background_write_waits_for_it_and_cleans_up(tmp_path, monkeypatch):
    def failing(*args, **kwargs):
        raise InputError("irradiance failed", path=str(SUN))

    monkeypatch.setattr(cubebake.sh, "irradiance_from_sums", failing)
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(InputError, match="irradiance failed"):
        pipeline.bake(SUN, out, size=16, irradiance_size=4)
    assert list(out.iterdir()) == []  # the staging folder (and the chain written into it) is gone


def test_outputs_are_listed_in_write_order(tmp_path):
    timings = {}
    result = pipeline.bake(SUN, tmp_path, size=16, irradiance_size=4, formats=("exr", "dds"), timings=timings)
    sidecar = json.loads(result.sidecar_path.read_text())
    assert [(e["container"], e["role"]) for e in sidecar["outputs"]] == [
        ("exr", "specular"),
        ("exr", "irradiance"),
        ("exr", "irradiance-sh"),
        ("dds", "specular"),
        ("dds", "irradiance"),
    ]
    assert timings["write_exr"] > 0.0
    assert all(p.is_file() for p in result.outputs)
