"""cubebake validate: the analytic highlights on their own (normalization, the closed forms, the
known blinn differences), and the check itself: default settings pass for phong and blinn at 64
and 256 faces, the Blinn lobe without its / 4 exponent conversion fails with the level and the
figure named, the CLI's exit codes, report and plots."""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from cubebake import validate as v
from cubebake.cli import DEBUG_LOBE_SCALE, main
from cubebake.settings import LOBES, BakeSettings
from tests import tolerances as tol

ALPHAS = (1.0, 3.5, 45.0, 2048.0)


@pytest.mark.parametrize("alpha", ALPHAS)
def test_phong_highlight_integrates_to_one(alpha):
    assert (
        abs(v.sphere_integral(lambda t: v.phong_highlight(t, alpha), 1 / math.sqrt(alpha + 1)) - 1)
        < tol.VALIDATE_QUADRATURE
    )


@pytest.mark.parametrize("alpha", ALPHAS)
def test_blinn_highlight_integral_is_its_closed_form(alpha):
    got = v.sphere_integral(lambda t: v.blinn_highlight(t, alpha), 1 / math.sqrt(alpha + 1))
    assert abs(got - v.blinn_albedo(alpha)) < tol.VALIDATE_QUADRATURE
    # and the large-a form a / (a + 4) of the docstring
    assert abs(v.blinn_albedo(2048.0) - 2048.0 / 2052.0) < 1e-9


def test_blinn_albedo_by_brute_force():
    """The closed form against a plain midpoint sum over theta (no Gauss rule, no panels)."""
    theta = (np.arange(400_000) + 0.5) * (np.pi / 2) / 400_000
    for alpha in (1.0, 45.0):
        brute = 2 * np.pi * np.sum(v.blinn_highlight(theta, alpha) * np.sin(theta)) * (np.pi / 2) / 400_000
        assert abs(brute - v.blinn_albedo(alpha)) < tol.VALIDATE_QUADRATURE


@pytest.mark.parametrize("alpha", (0.02, 0.1, 0.5, 1.0))
def test_ggx_distribution_and_highlight_are_normalized(alpha):
    """D is a distribution of normals: the integral of D(n.h) (n.h) over the hemisphere of h is 1;
    the split-sum highlight, normalized, integrates to 1 over the sphere of L."""
    got = v.sphere_integral(lambda t: v.ggx_distribution(np.cos(t), alpha) * np.cos(t), max(alpha, 1e-3))
    assert abs(got - 1) < tol.VALIDATE_QUADRATURE
    got = v.sphere_integral(lambda t: v.ggx_highlight(t, alpha), max(2 * alpha, 1e-3))
    assert abs(got - 1) < tol.VALIDATE_QUADRATURE
    # alpha = 1: D = 1 / pi, the highlight cos(theta) / pi
    assert np.allclose(v.ggx_highlight(np.array([0.0, 0.5, 1.0]), 1.0), np.cos([0.0, 0.5, 1.0]) / np.pi, rtol=1e-9)


def test_ggx_is_validated_only_when_cubebake_has_the_lobe():
    from cubebake.errors import SettingsError

    assert "ggx" in v.HIGHLIGHTS and v.level_parameter("ggx", 2, 5, 0.0) == 0.25
    # filament: m / (M - 1) = r (2 - r), so level 2 of 5 has r = 1 - sqrt(1/2)
    assert abs(v.level_parameter("ggx", 2, 5, 0.0, "filament") - (1 - 0.5**0.5) ** 2) < 1e-15
    if "ggx" not in LOBES:
        with pytest.raises(SettingsError, match="ggx"):
            v.validate(size=4, lobe="ggx")
    else:  # merged with the GGX lobe: level 0 is checked as the mirror, every other level as a lobe
        report = v.validate(size=8, lobe="ggx", cases=("texel",), notify=lambda line: None)
        assert not report.skipped and len(report.checks) == 4 and report.passed, report.format_table()
        assert report.checks[0].parameter == 0 and report.checks[0].roughness == 0 and report.checks[0].s == 1


def test_blinn_known_differences_at_the_peak_and_in_width():
    """The bake's blinn lobe against the true highlight, continuous: peak (a + 4) / (a + 2) exactly,
    half-energy width 1 + 0.65 / a for large a: within what TOLERANCES allows."""
    for a in (1.0, 45.0, 2048.0):
        e = a / 4
        baked_peak = (e + 1) / (2 * np.pi)
        assert abs(baked_peak / v.blinn_highlight(0.0, a) - (a + 4) / (a + 2)) < 1e-12
        baked_w = v.half_energy_angle(lambda t, e=e: v.phong_highlight(t, e), 1 / math.sqrt(e + 1))
        true_w = v.half_energy_angle(lambda t, a=a: v.blinn_highlight(t, a), 1 / math.sqrt(e + 1))
        ratio = baked_w / true_w
        assert abs(ratio - 1) <= v.tolerance("blinn", "width", a)
        if a == 2048.0:
            assert abs(a * (ratio - 1) - 0.654) < 0.01


def test_half_energy_angle_of_phong_by_hand():
    """For cos^e the energy within theta is 1 - cos^(e+1)(theta): half at acos(2^(-1/(e+1)))."""
    for e in (1.0, 100.0):
        got = v.half_energy_angle(lambda t, e=e: v.phong_highlight(t, e), 1 / math.sqrt(e + 1))
        assert abs(got - math.acos(2 ** (-1 / (e + 1)))) < 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("lobe", ["phong", "blinn"])
@pytest.mark.parametrize("size", [64, 256])
def test_default_settings_pass(lobe, size):
    report = v.validate(size=size, lobe=lobe, cases=("texel",) if size == 256 else v.CASES, notify=lambda line: None)
    assert report.passed, report.format_table()
    assert len(report.checks) == (1 if size == 256 else 2) * BakeSettings(size=size).mip_count
    if lobe == "phong":  # the filter is the analytic kernel: everything within the discretization
        worst = max(abs(getattr(c, f"{f}_ratio") - 1) for c in report.checks for f in ("peak", "width", "energy"))
        assert worst < tol.VALIDATE_PHONG_MEASURED


@pytest.mark.slow
def test_blinn_without_the_quarter_fails_at_the_sharp_levels():
    report = v.validate(size=64, lobe="blinn", lobe_scale=1.0, cases=("texel",), notify=lambda line: None)
    assert not report.passed
    failed = {c.level for c in report.checks if not c.passed}
    assert {0, 1, 2, 3} <= failed
    level0 = report.checks[0]
    assert 3.5 < level0.peak_ratio < 4.5 and 0.45 < level0.width_ratio < 0.55  # e = a: 4 x the peak, half as wide
    assert any(line.startswith("level 0 (texel, 64 faces") and "peak ratio" in line for line in report.failures())


@pytest.mark.slow
def test_cli_report_plots_and_exit_codes(tmp_path, monkeypatch):
    runner = CliRunner()
    out = runner.invoke(
        main,
        [
            "validate",
            "--size",
            "8",
            "--lobe",
            "blinn",
            "--plots",
            str(tmp_path / "plots"),
            "--json",
            str(tmp_path / "r.json"),
        ],
    )
    assert out.exit_code == 0, out.stderr
    assert "validate: blinn lobe, 8 faces, 4 levels" in out.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["passed"] and len(report["levels"]) == 8 and report["lobe_exponent_scale"] == 0.25
    for name in ("profiles_texel.png", "profiles_disc.png", "width_vs_s.png"):
        data = (tmp_path / "plots" / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) < 200_000
    monkeypatch.setenv(DEBUG_LOBE_SCALE, "1")
    out = runner.invoke(main, ["validate", "--size", "8", "--lobe", "blinn", "-q"])
    assert out.exit_code == 1
    first = out.stderr.splitlines()[0]
    assert first.startswith("cubebake: error: validate: level 0 (texel, 8 faces") and "peak ratio" in first
    assert DEBUG_LOBE_SCALE not in runner.invoke(main, ["validate", "--help"]).output


def test_plots_without_matplotlib_is_one_line(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib raises ImportError
    out = CliRunner().invoke(main, ["validate", "--size", "4", "--plots", str(tmp_path)])
    assert out.exit_code == 2
    assert out.stderr == (
        "cubebake: error: --plots needs matplotlib, which is not installed; pip install 'cubebake[plots]', "
        "or drop --plots\n"
    )


def test_ggx_mirror_check_catches_a_moved_or_blurred_level_0():
    """Level 0 of a GGX chain against the input box-filtered into its texels: exact for the box
    filter itself; one texel off, or the energy spread over the texel's neighbours, fails."""
    source = v.make_source("texel", 64)
    n = 16
    from cubebake.cubemap import texel_solid_angles

    omega = np.broadcast_to(texel_solid_angles(n), (6, n, n)).reshape(-1)
    mirror = v._mirror(source, n, omega)
    energy = float(np.sum(source.radiance * source.solid_angles))  # 1 to float32 rounding
    assert abs(np.sum(mirror * omega) - energy) < 1e-12 and np.count_nonzero(mirror) == 1
    check, _ = v._compare("ggx", "texel", 0, 5, None, 0.0, mirror.reshape(6, n, n), source, 0.0)
    assert check.passed and check.peak_ratio == 1 and check.width_ratio == 1
    moved = np.roll(mirror.reshape(6, n, n), 1, axis=2)
    check, _ = v._compare("ggx", "texel", 0, 5, None, 0.0, moved, source, 0.0)
    assert "peak" in check.failures and "width" in check.failures
    energy = mirror.reshape(6, n, n) * omega.reshape(6, n, n)
    spread = sum(np.roll(energy, (dj, di), axis=(1, 2)) for dj in (-1, 0, 1) for di in (-1, 0, 1)) / 9
    check, _ = v._compare("ggx", "texel", 0, 5, None, 0.0, spread / omega.reshape(6, n, n), source, 0.0)
    assert check.peak_ratio < 0.2 and check.width_ratio > 2


@pytest.mark.slow
@pytest.mark.parametrize(("size", "roughness_map"), [(64, "gltf"), (64, "filament"), (256, "filament")])
def test_ggx_default_settings_pass(roughness_map, size):
    """The GGX chain filters with the split-sum highlight itself: every ratio of every level (the
    mirror level 0 included) within VALIDATE_GGX_MEASURED of 1. (256 faces with the gltf map, whose
    lobes are wider than filament's there, passes too, docs/validate-preview.md: 6.6 s, left out for
    the test budget.)"""
    cases = ("texel",) if size == 256 or roughness_map == "filament" else v.CASES
    report = v.validate(size=size, lobe="ggx", roughness_map=roughness_map, cases=cases, notify=lambda line: None)
    assert report.passed, report.format_table()
    assert len(report.checks) == len(cases) * BakeSettings(size=size).mip_count and not report.skipped
    worst = max(abs(getattr(c, f"{f}_ratio") - 1) for c in report.checks for f in ("peak", "width", "energy"))
    assert worst < tol.VALIDATE_GGX_MEASURED, report.format_table()


@pytest.mark.slow
@pytest.mark.parametrize("roughness_map", ["gltf"])  # filament: the CLI test below
def test_ggx_with_alpha_r_fails(roughness_map):
    """The chain filtered with alpha = r instead of r^2 (lobe_scale 0.5: the exponent of r halved)
    fails at every level between the mirror and r = 1, its lobes several times too wide."""
    report = v.validate(
        size=64, lobe="ggx", roughness_map=roughness_map, lobe_scale=0.5, cases=("texel",), notify=lambda line: None
    )
    failed = {c.level for c in report.checks if not c.passed}
    assert failed == {1, 2, 3, 4, 5}, report.format_table()  # level 0 (r = 0) and 6 (r = 1) are the same
    level1 = report.checks[1]
    assert level1.peak_ratio < 0.2 and level1.width_ratio > 4
    first = report.failures()[0]
    assert first.startswith("level 1 (texel, 32 faces, r = ") and "peak ratio" in first
    assert "(alpha = r^1)" in report.format_table().splitlines()[0]
    from cubebake import lobes

    assert lobes.ggx_alpha(0.5) == 0.25  # restored after the bake


@pytest.mark.slow
def test_cli_ggx_table_json_plots_and_the_wrong_alpha(tmp_path, monkeypatch):
    runner = CliRunner()
    args = ["validate", "--size", "8", "--lobe", "ggx", "--roughness-map", "filament"]
    out = runner.invoke(main, [*args, "--json", str(tmp_path / "r.json"), "--plots", str(tmp_path / "plots")])
    assert out.exit_code == 0, out.stderr
    assert "validate: ggx lobe (filament roughness map), 8 faces, 4 levels" in out.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["passed"] and len(report["levels"]) == 8 and report["levels"][1]["alpha_p"] is None
    assert abs(report["levels"][1]["roughness"] - (1 - (2 / 3) ** 0.5)) < 1e-12
    assert (tmp_path / "plots" / "width_vs_s.png").is_file()
    monkeypatch.setenv(DEBUG_LOBE_SCALE, "0.5")
    out = runner.invoke(main, [*args, "-q"])
    assert out.exit_code == 1
    first = out.stderr.splitlines()[0]
    assert first.startswith("cubebake: error: validate: level 1 (texel, 4 faces, r = 0.184") and "ratio" in first
