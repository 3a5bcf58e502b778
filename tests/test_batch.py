"""Several maps in one run: planning before anything runs, failure isolation, the Python API."""

from __future__ import annotations

import pickle
import shutil
import subprocess
import sys

import pytest
from click.testing import CliRunner

import cubebake
from cubebake.batch import BakeTask, check_collisions, plan, run_task
from cubebake.cli import main
from tests.conftest import ROOT, SAMPLES, child_env

SMALL = ["--size", "8", "--irradiance-size", "4"]
SMALL_SETTINGS = cubebake.BakeSettings(size=8, irradiance_size=4)


@pytest.fixture
def inputs(tmp_path):
    """good1.hdr, broken.hdr (not an image), good2.exr in tmp_path/in."""
    folder = tmp_path / "in"
    folder.mkdir()
    shutil.copy(SAMPLES / "sun_sky.hdr", folder / "good1.hdr")
    (folder / "broken.hdr").write_bytes(b"#?RADIANCE\nnot really\n")
    shutil.copy(SAMPLES / "studio.exr", folder / "good2.exr")
    return folder


def test_a_broken_input_fails_alone(inputs, tmp_path):
    out = tmp_path / "out"
    args = [str(inputs / n) for n in ("good1.hdr", "broken.hdr", "good2.exr")]
    result = CliRunner().invoke(main, ["bake", *args, "-o", str(out), *SMALL])
    assert result.exit_code == 1, result.output
    errors = [line for line in result.stderr.splitlines() if line.startswith("cubebake: error: ")]
    assert len(errors) == 1 and str(inputs / "broken.hdr") in errors[0]
    assert sorted(p.name for p in out.iterdir()) == ["good1", "good2"]  # nothing at all for broken
    for name in ("good1", "good2"):
        assert (out / name / f"{name}.json").is_file() and (out / name / f"{name}.exr").is_file()
    assert "3 maps: 2 baked, 0 skipped (up to date), 1 failed" in result.stderr


def test_all_good_exits_0_and_one_input_keeps_its_layout(inputs, tmp_path):
    both = CliRunner().invoke(
        main, ["bake", str(inputs / "good1.hdr"), str(inputs / "good2.exr"), "-o", str(tmp_path / "a"), *SMALL]
    )
    assert both.exit_code == 0, both.output
    one = CliRunner().invoke(main, ["bake", str(inputs / "good1.hdr"), "-o", str(tmp_path / "b"), *SMALL])
    assert one.exit_code == 0, one.output
    assert (tmp_path / "b" / "good1.json").is_file()  # today's layout: the folder itself
    # the same bytes either way
    for name in ("good1.exr", "good1_irradiance.exr", "good1.json"):
        assert (tmp_path / "a" / "good1" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


def test_flat_layout_puts_every_map_in_the_folder(inputs, tmp_path):
    result = CliRunner().invoke(
        main,
        ["bake", str(inputs / "good1.hdr"), str(inputs / "good2.exr"), "-o", str(tmp_path), "--layout-out", "flat"]
        + SMALL,
    )
    assert result.exit_code == 0, result.output
    assert (tmp_path / "good1.json").is_file() and (tmp_path / "good2.json").is_file()


def test_two_inputs_with_one_name_are_refused_before_anything_runs(inputs, tmp_path):
    other = tmp_path / "other"
    other.mkdir()
    shutil.copy(inputs / "good1.hdr", other / "good1.hdr")
    out = tmp_path / "out"
    for layout in ("per-input", "flat"):
        result = CliRunner().invoke(
            main,
            ["bake", str(inputs / "good2.exr"), str(inputs / "good1.hdr"), str(other / "good1.hdr"), "-o", str(out)]
            + ["--layout-out", layout, *SMALL],
        )
        assert result.exit_code == 2
        assert result.stderr.count("\n") == 1 and str(other / "good1.hdr") in result.stderr
        assert not out.exists()  # good2 did not bake either
    twice = CliRunner().invoke(main, ["bake", str(inputs / "good1.hdr"), str(inputs / "good1.hdr"), "-o", str(out)])
    assert twice.exit_code == 2 and "is given twice" in twice.stderr


def test_json_takes_one_input(inputs, tmp_path):
    result = CliRunner().invoke(
        main, ["bake", str(inputs / "good1.hdr"), str(inputs / "good2.exr"), "-o", str(tmp_path / "out"), "--json"]
    )
    assert result.exit_code == 2 and "--json" in result.stderr and not (tmp_path / "out").exists()


def test_collisions_compare_names_as_a_case_insensitive_file_system_does(tmp_path):
    tasks = [
        BakeTask(input="a/Sky.hdr", output_dir=str(tmp_path), name="Sky", settings=SMALL_SETTINGS),
        BakeTask(input="b/sky.exr", output_dir=str(tmp_path) + "/.", name="sky", settings=SMALL_SETTINGS),
    ]
    with pytest.raises(cubebake.SettingsError, match="b/sky.exr"):
        check_collisions(tasks)


def test_bake_many_returns_one_result_per_input_in_order(inputs, tmp_path):
    seen = []
    results = cubebake.bake_many(
        [inputs / "good2.exr", inputs / "broken.hdr", inputs / "good1.hdr"],
        tmp_path / "out",
        SMALL_SETTINGS,
        on_result=seen.append,
    )
    assert [r.status for r in results] == ["baked", "failed", "baked"]
    assert [r.name for r in results] == ["good2", "broken", "good1"]
    assert seen == results
    failed = results[1]
    assert failed.exit_code == 1 and failed.error.startswith(str(inputs / "broken.hdr") + ": ")
    assert failed.outputs == () and "\n" not in failed.error
    good = results[2]
    assert [p for p, _ in good.outputs][-1] == str(tmp_path / "out" / "good1" / "good1.json")
    for path, sha in good.outputs:
        assert cubebake.io.publish.sha256_of(path) == sha
    assert good.input_files == (str(inputs / "good1.hdr"),)
    assert {"read", "prefilter", "publish", "total"} <= set(good.timings)


def test_run_task_never_raises_for_a_bad_input_and_tasks_and_results_pickle(tmp_path):
    task = BakeTask(
        input=str(tmp_path / "missing.hdr"), output_dir=str(tmp_path / "o"), name="m", settings=SMALL_SETTINGS
    )
    assert pickle.loads(pickle.dumps(task)) == task
    result = run_task(task)
    assert result.status == "failed" and "missing.hdr" in result.error and result.exit_code == 1
    assert pickle.loads(pickle.dumps(result)) == result
    assert not (tmp_path / "o").exists()


def test_planning_refuses_no_input_and_an_unknown_layout(tmp_path):
    with pytest.raises(cubebake.SettingsError, match="no input"):
        plan([], tmp_path)
    with pytest.raises(cubebake.SettingsError, match="layout-out"):
        plan(["a.hdr"], tmp_path, layout_out="nested")
    with pytest.raises(cubebake.SettingsError, match="distributed.Client"):  # tests/test_dask.py runs real ones
        cubebake.bake_many(["a.hdr"], tmp_path, client=object())


def test_quiet_prints_only_errors_and_a_pipe_gets_one_line_per_map(inputs, tmp_path):
    args = [str(inputs / n) for n in ("good1.hdr", "broken.hdr", "good2.exr")]
    quiet = CliRunner().invoke(main, ["bake", *args, "-o", str(tmp_path / "q"), "-q", *SMALL])
    assert quiet.exit_code == 1 and quiet.stderr.startswith("cubebake: error: ") and quiet.stderr.count("\n") == 1
    loud = CliRunner().invoke(main, ["bake", *args, "-o", str(tmp_path / "l"), *SMALL])
    lines = loud.stderr.splitlines()
    assert [line.split(" ", 1)[0] for line in lines] == ["baked", "cubebake:", "baked", "cubebake:"]


@pytest.mark.slow
def test_jobs_give_the_bytes_of_a_serial_run(inputs, tmp_path):
    names = ["good1.hdr", "broken.hdr", "good2.exr"]
    for n in range(3):  # five good maps, so that both workers bake several
        shutil.copy(inputs / "good1.hdr", inputs / f"more{n}.hdr")
        names.append(f"more{n}.hdr")
    args = [str(inputs / n) for n in names]
    serial = CliRunner().invoke(main, ["bake", *args, "-o", str(tmp_path / "serial"), *SMALL])
    parallel = CliRunner().invoke(
        main,
        ["bake", *args, "-o", str(tmp_path / "parallel"), "--jobs", "2", "--report", str(tmp_path / "r.json")] + SMALL,
    )
    assert serial.exit_code == parallel.exit_code == 1, parallel.output
    files = sorted(p.relative_to(tmp_path / "serial") for p in (tmp_path / "serial").rglob("*") if p.is_file())
    assert len(files) == 5 * 4
    for path in files:
        assert (tmp_path / "serial" / path).read_bytes() == (tmp_path / "parallel" / path).read_bytes(), path
    import json

    report = json.loads((tmp_path / "r.json").read_text())
    assert [a["input"] for a in report["assets"]] == args  # in input order, whatever finished first
    assert [a["status"] for a in report["assets"]].count("failed") == 1


def test_a_terminal_gets_a_progress_bar_with_failures_and_errors_above_it(monkeypatch):
    import io
    import sys

    from cubebake.batch import AssetResult
    from cubebake.cli import _Progress

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    screen = Terminal()
    monkeypatch.setattr(sys, "stderr", screen)
    with _Progress(2, quiet=False) as progress:
        progress.done(AssetResult(input="a.hdr", output_dir="o/a", name="a", status="baked", timings={"total": 0.2}))
        progress.done(AssetResult(input="b.hdr", output_dir="o/b", name="b", status="failed", error="b.hdr: broken"))
    text = screen.getvalue()
    assert "cubebake: error: b.hdr: broken\n" in text
    assert "2/2" in text and "failed=1" in text and "baked a.hdr" not in text


def test_another_library_s_warning_is_shown_and_the_bake_ends(tmp_path):
    """A warning of another library met while baking is shown on stderr as Python shows it, once
    (and by Python's filters: a ResourceWarning, which a stop signal can cause, is not shown), and
    the bake's own warnings reach its result. (Shown inside the recording block, each one
    was recorded again into the list being read: the bake never ended. In a child process, so
    that a regression fails here instead of hanging the suite.)"""
    script = f"""
import warnings
import cubebake
from cubebake import pipeline
from cubebake.batch import BakeTask, run_task
from cubebake.errors import CubebakeWarning

real = pipeline.bake
def bake(*args, **kwargs):
    warnings.warn("from another library", RuntimeWarning)
    warnings.warn("an unclosed file", ResourceWarning)
    warnings.warn("from cubebake", CubebakeWarning)
    return real(*args, **kwargs)
pipeline.bake = bake
task = BakeTask(input={str(SAMPLES / "sun_sky.hdr")!r}, output_dir={str(tmp_path / "o")!r}, name="sky",
                settings=cubebake.BakeSettings(size=8, irradiance_size=4), force=True)
result = run_task(task)
print(result.status, result.warnings)
"""
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=60, env=child_env(), cwd=ROOT
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "baked ('from cubebake',)"
    assert done.stderr.count("RuntimeWarning: from another library") == 1, done.stderr
    assert "ResourceWarning" not in done.stderr, done.stderr


def test_a_bug_met_while_baking_is_that_map_s_failure_in_one_line(monkeypatch, tmp_path):
    from cubebake import pipeline

    def broken(*args, **kwargs):
        raise ValueError("boom\nsecond line")

    monkeypatch.setattr(pipeline, "bake", broken)
    task = BakeTask(input="sky.hdr", output_dir=str(tmp_path), name="sky", settings=SMALL_SETTINGS, force=True)
    result = run_task(task)
    assert result.status == "failed" and result.exit_code == 1
    assert result.error == "sky.hdr: unexpected error (ValueError: boom second line); please report it as a bug"
