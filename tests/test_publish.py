"""Publishing replaces the previous bake of the same name as a whole: the files an earlier bake
wrote (its sidecar's ``outputs``) that this bake does not write are removed, and only those; the
sidecar lists each output's sha256."""

from __future__ import annotations

import hashlib
import json
import os
import pathlib

import numpy as np
import pytest
from click.testing import CliRunner

from cubebake.cli import main
from tests.imagefiles import write_oiio


def _sha256(path: pathlib.Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _bake(*args) -> None:
    result = CliRunner().invoke(main, ["bake", *map(str, args), "--size", "8", "--irradiance-size", "4", "-q"])
    assert result.exit_code == 0, result.output
    return result


@pytest.fixture
def sky(tmp_path) -> pathlib.Path:
    path = tmp_path / "src" / "sky.exr"
    path.parent.mkdir()
    write_oiio(path, np.random.default_rng(5).uniform(0.1, 1.0, (16, 32, 3)).astype(np.float32))
    return path


def _listed_and_present(out: pathlib.Path) -> tuple[dict, set[str]]:
    sidecar = json.loads((out / "sky.json").read_text())
    present = {p.name for p in out.iterdir()} - {"sky.json"}
    return sidecar, present


def test_a_new_bake_of_the_same_name_replaces_the_old_one_as_a_whole(sky, tmp_path):
    out = tmp_path / "baked"
    _bake(sky, "-o", out, "--format", "dds", "--emit-shader", "hlsl", "--encoding", "rgba8")
    first, present = _listed_and_present(out)
    assert present == {"sky.dds", "sky_irradiance.dds", "sky.hlsl"}
    assert {e["path"] for e in first["outputs"]} == present
    _bake(sky, "-o", out, "--format", "dds", "--encoding", "rgb9e5")
    second, present = _listed_and_present(out)
    assert "sky.hlsl" not in present  # written by the first bake only: gone with it
    assert present == {"sky.dds", "sky_miplevel.dds", "sky_irradiance.dds"}
    assert sorted(e["path"] for e in second["outputs"]) == sorted(present)
    for entry in second["outputs"]:
        assert entry["sha256"] == _sha256(out / entry["path"]), entry["path"]


def test_every_output_has_its_sha256(sky, tmp_path):
    out = tmp_path / "baked"
    _bake(sky, "-o", out, "--format", "exr", "--format", "ktx2", "--emit-shader", "glsl")
    sidecar, present = _listed_and_present(out)
    assert {e["path"] for e in sidecar["outputs"]} == present
    for entry in sidecar["outputs"]:
        assert entry["sha256"] == _sha256(out / entry["path"])


def test_only_files_the_old_sidecar_safely_names_are_removed(sky, tmp_path):
    """An old sidecar may list anything (hand-edited, another version, damaged): nothing outside
    the output folder, no path with a folder in it, no link, nothing missing and nothing changed
    since it was written is removed (inputs: the next test); its own stale outputs are."""
    out = tmp_path / "baked"
    _bake(sky, "-o", out, "--emit-shader", "hlsl")
    sidecar = json.loads((out / "sky.json").read_text())
    (tmp_path / "outside.txt").write_text("not cubebake's")
    (out / "sub").mkdir()
    (out / "sub" / "deep.txt").write_text("not cubebake's")
    (out / "mine.txt").write_text("the user's own notes")
    os.symlink(tmp_path / "outside.txt", out / "link.txt")
    (out / "old_changed.txt").write_text("changed since")
    (out / "old_unchanged.txt").write_text("as written")
    (out / "old_without_sha.txt").write_text("from an older cubebake")
    template = {k: v for k, v in sidecar["outputs"][0].items() if k != "sha256"}  # a valid entry
    written = hashlib.sha256(b"as written").hexdigest()
    sidecar["outputs"] += [
        dict(template, path=path, **extra)
        for path, extra in [
            ("../outside.txt", {}),
            (str(tmp_path / "outside.txt"), {}),
            ("sub/deep.txt", {}),
            ("sub", {}),
            ("link.txt", {}),
            ("missing.dds", {}),
            ("..", {}),
            ("old_changed.txt", {"sha256": written}),
            ("old_unchanged.txt", {"sha256": written}),
            ("old_without_sha.txt", {}),
        ]
    ]
    (out / "sky.json").write_text(json.dumps(sidecar))
    result = CliRunner().invoke(main, ["bake", str(sky), "-o", str(out), "--size", "8", "--irradiance-size", "4", "-q"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "outside.txt").read_text() == "not cubebake's"
    assert (out / "sub" / "deep.txt").exists() and (out / "mine.txt").exists() and (out / "link.txt").is_symlink()
    assert (out / "old_changed.txt").exists()  # kept, with a warning
    assert not (out / "old_unchanged.txt").exists() and not (out / "old_without_sha.txt").exists()
    assert not (out / "sky.hlsl").exists()
    [warning] = result.stderr.splitlines()
    assert warning == (
        f"cubebake: warning: {out / 'old_changed.txt'}: an earlier bake of sky wrote this file, but "
        "it changed since (its sha256 is not the one sky.json recorded), so it was kept; delete it "
        "yourself if you no longer need it"
    )


def test_an_input_the_old_sidecar_lists_is_never_removed(tmp_path):
    """Baking ``baked/sky_src.exr`` into ``baked/`` as ``sky_src``: an old sidecar of that name that
    lists the input (hand-edited) does not make the bake remove its own input."""
    out = tmp_path / "baked"
    out.mkdir()
    source = out / "sky_src.exr"
    write_oiio(source, np.random.default_rng(6).uniform(0.1, 1.0, (16, 32, 3)).astype(np.float32))
    (out / "sky_src.json").write_text(
        json.dumps(
            {
                "cubebake": "0",
                "outputs": [
                    {"path": "sky_src.exr", "container": "exr", "role": "specular", "encoding": "rgba16f", "range": 1.0}
                ],
            }
        )
    )
    before = source.read_bytes()
    result = CliRunner().invoke(main, ["bake", str(source), "-o", str(out), "--size", "8", "--format", "dds", "-q"])
    assert result.exit_code == 0, result.output
    assert source.read_bytes() == before


@pytest.mark.parametrize("damage", ["{ not json", "entry not an object", "entry without path"])
def test_a_broken_old_sidecar_removes_nothing(sky, tmp_path, damage):
    out = tmp_path / "baked"
    _bake(sky, "-o", out, "--emit-shader", "hlsl")
    if damage.startswith("{"):
        (out / "sky.json").write_text(damage)
    else:
        sidecar = json.loads((out / "sky.json").read_text())
        sidecar["outputs"].append("not an object" if "object" in damage else {"encoding": "rgba16f", "range": 1.0})
        (out / "sky.json").write_text(json.dumps(sidecar))
    _bake(sky, "-o", out)
    assert (out / "sky.hlsl").exists()  # nobody can tell it was ours: kept
    sidecar, present = _listed_and_present(out)
    assert {e["path"] for e in sidecar["outputs"]} == present - {"sky.hlsl"}
