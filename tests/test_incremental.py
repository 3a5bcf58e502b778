"""The report, the depfile and the skip rule (up-to-date outputs are not baked again)."""

from __future__ import annotations

import json
import os
import shutil

import pytest
from click.testing import CliRunner

from cubebake.cli import main
from cubebake.io.depfile import format_depfile
from tests.conftest import SAMPLES

SMALL = ["--size", "8", "--irradiance-size", "4"]


@pytest.fixture
def maps(tmp_path, monkeypatch):
    """maps/sky.hdr, maps/studio.exr, maps/broken.hdr and the faces of maps/cube_{face}.exr, and
    the working folder tmp_path (relative paths, as a build system spells them)."""
    folder = tmp_path / "maps"
    folder.mkdir()
    shutil.copy(SAMPLES / "sun_sky.hdr", folder / "sky.hdr")
    shutil.copy(SAMPLES / "studio.exr", folder / "studio.exr")
    (folder / "broken.hdr").write_bytes(b"broken")
    from cubebake.convert import convert

    convert(str(SAMPLES / "labelled_faces.exr"), str(folder / "cube_{face}.exr"), out_layout="faces")
    monkeypatch.chdir(tmp_path)
    return folder


def bake(*args):
    return CliRunner().invoke(main, ["bake", *args, *SMALL])


def report_without_timings(path):
    data = json.loads(open(path).read())
    assert set(data) == {"cubebake", "summary", "assets", "timings"}
    del data["timings"]
    return json.dumps(data, sort_keys=True)


def test_the_report_lists_every_asset_and_is_the_same_bytes_but_timings(maps):
    args = ["maps/sky.hdr", "maps/broken.hdr", "maps/cube_{face}.exr", "-o", "out", "--force"]
    first = bake(*args, "--report", "r1.json")
    assert first.exit_code == 1, first.output
    second = bake(*args, "--report", "r2.json")
    assert second.exit_code == 1
    assert report_without_timings("r1.json") == report_without_timings("r2.json")
    data = json.loads(open("r1.json").read())
    assert data["summary"] == {"baked": 2, "skipped": 0, "failed": 1, "total": 3}
    sky, broken, cube = data["assets"]
    assert (sky["status"], broken["status"], cube["status"]) == ("baked", "failed", "baked")
    assert broken["error"].startswith("maps/broken.hdr: ") and broken["outputs"] == [] and broken["exit_code"] == 1
    assert [o["path"] for o in sky["outputs"]] == [
        "out/sky/sky.exr",
        "out/sky/sky_irradiance.exr",
        "out/sky/sky_irradiance_sh.exr",
        "out/sky/sky.json",
    ]
    from cubebake.io.publish import sha256_of

    assert all(sha256_of(o["path"]) == o["sha256"] for o in sky["outputs"] + cube["outputs"])
    assert len(cube["input_files"]) == 6 and cube["name"] == "cube"
    assert {"read", "prefilter", "publish", "total"} <= set(data["timings"]["out/sky/sky"])
    assert list(open("r1.json").read().splitlines())[0] == "{"  # indented JSON, sorted keys


def test_the_depfile_names_every_output_and_every_input_file(maps):
    (maps.parent / "cubebake.toml").write_text("lobe = 'blinn'\n")
    done = bake("maps/sky.hdr", "maps/cube_{face}.exr", "maps/broken.hdr", "-o", "out", "--depfile", "out.d")
    assert done.exit_code == 1
    text = open("out.d").read()
    faces = " \\\n  ".join(f"maps/cube_{face}.exr" for face in ("px", "nx", "py", "ny", "pz", "nz"))
    config = str(maps.parent / "cubebake.toml")
    assert text == (
        "out/sky/sky.exr out/sky/sky_irradiance.exr out/sky/sky_irradiance_sh.exr out/sky/sky.json: \\\n"
        f"  maps/sky.hdr \\\n  {config}\n"
        "out/cube/cube.exr out/cube/cube_irradiance.exr out/cube/cube_irradiance_sh.exr out/cube/cube.json: \\\n"
        f"  {faces} \\\n  {config}\n"
    )  # nothing for the map that failed: the build system runs it again


def test_depfile_escapes_what_make_reads_specially():
    assert format_depfile([(["a b.json"], ["$x#.hdr"])]) == "a\\ b.json: \\\n  $$x\\#.hdr\n"


def test_an_up_to_date_bake_is_skipped_cheaply_and_says_so(maps):
    assert bake("maps/sky.hdr", "maps/studio.exr", "-o", "out").exit_code == 0
    before = {p: p.read_bytes() for p in (maps.parent / "out").rglob("*") if p.is_file()}
    old = os.stat("out/sky/sky.json").st_mtime_ns
    os.utime("out/sky/sky.json", ns=(old - 10**10, old - 10**10))
    again = bake("maps/sky.hdr", "maps/studio.exr", "-o", "out", "--report", "r.json")
    assert again.exit_code == 0
    assert "skipped maps/sky.hdr: up to date in out/sky" in again.stderr
    assert "2 maps: 0 baked, 2 skipped" in again.stderr
    assert {p: p.read_bytes() for p in (maps.parent / "out").rglob("*") if p.is_file()} == before
    assert os.stat("out/sky/sky.json").st_mtime_ns > old - 10**10  # refreshed, for make and ninja
    report = json.loads(open("r.json").read())
    assert [a["status"] for a in report["assets"]] == ["skipped", "skipped"]
    assert set(report["timings"]["out/sky/sky"]) == {"check", "total"}  # no stage of a bake ran


@pytest.mark.parametrize(
    "change, args",
    [
        ("settings", ["--size", "4"]),
        ("--force", ["--force"]),
        ("input", []),
        ("output", []),
        ("version", []),
        ("thread count (no: it changes no byte)", ["--threads", "1"]),
    ],
)
def test_what_makes_a_bake_run_again(maps, change, args):
    assert bake("maps/sky.hdr", "-o", "out").exit_code == 0
    if change == "input":
        with open(maps / "sky.hdr", "ab") as fh:  # trailing bytes: the same image, another sha256
            fh.write(b"\n")
    elif change == "output":
        with open("out/sky_irradiance.exr", "ab") as fh:
            fh.write(b"x")
    elif change == "version":
        side = json.loads(open("out/sky.json").read())
        side["cubebake"] = "0.0.1"
        open("out/sky.json", "w").write(json.dumps(side))
    again = CliRunner().invoke(main, ["bake", "maps/sky.hdr", "-o", "out", *SMALL, *args])
    assert again.exit_code == 0, again.output
    skipped = "up to date" in again.stderr
    assert skipped == change.startswith("thread count"), again.stderr


def test_the_sidecar_records_the_settings_that_decide_its_bytes(maps):
    assert bake("maps/sky.hdr", "-o", "out", "--threads", "1", "--max-memory", "4GB").exit_code == 0
    recorded = json.loads(open("out/sky.json").read())["settings"]
    assert recorded["size"] == 8 and recorded["formats"] == ["exr"] and recorded["range"] is None
    assert "threads" not in recorded and "max_memory" not in recorded
