"""Manifests (paths relative to the manifest, outputs kept inside the output root, every check
before the first bake) and config layering (config file < manifest < flags, unknown keys named)."""

from __future__ import annotations

import json
import os
import shutil

import pytest
from click.testing import CliRunner

import cubebake
from cubebake.cli import main
from cubebake.config import find_config, settings_from_config
from cubebake.manifest import plan_manifest
from tests.conftest import SAMPLES


@pytest.fixture
def project(tmp_path, monkeypatch):
    """tmp_path/project with maps/sun_sky.hdr and maps/studio.exr, and the working folder there."""
    root = tmp_path / "project"
    (root / "maps").mkdir(parents=True)
    shutil.copy(SAMPLES / "sun_sky.hdr", root / "maps" / "sun_sky.hdr")
    shutil.copy(SAMPLES / "studio.exr", root / "maps" / "studio.exr")
    (root / "pyproject.toml").write_text("[project]\nname = 'assets'\n")  # the project root: the search stops here
    monkeypatch.chdir(root)
    return root


def write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


MANIFEST = """
[defaults]
irradiance-size = 4
size = 8

[[asset]]
input = "../maps/sun_sky.hdr"
output = "{name}/{size}-{lobe}"
vary = { size = [4, 8], lobe = ["phong", "blinn"] }

[[asset]]
input = "../maps/studio.exr"
"""


def test_a_manifest_bakes_every_asset_and_variation(project):
    write(project / "manifests" / "bake.toml", MANIFEST)
    result = CliRunner().invoke(main, ["batch", "manifests/bake.toml", "-o", "out"])
    assert result.exit_code == 0, result.output
    sidecars = sorted(str(p.relative_to(project / "out")) for p in (project / "out").rglob("*.json"))
    assert sidecars == [
        "studio/studio.json",
        "sun_sky/4-blinn/sun_sky.json",
        "sun_sky/4-phong/sun_sky.json",
        "sun_sky/8-blinn/sun_sky.json",
        "sun_sky/8-phong/sun_sky.json",
    ]
    side = json.loads((project / "out" / "sun_sky" / "4-blinn" / "sun_sky.json").read_text())
    assert side["face_size"] == 4 and side["lobe"] == "blinn" and side["irradiance_size"] == 4
    assert side["input"]["path"] == os.path.join("maps", "sun_sky.hdr")  # relative to the manifest's folder


@pytest.mark.parametrize(
    "output, words",
    [
        ("../elsewhere", "leaves the output root with '..'"),
        ("{name}/../../x", "leaves the output root"),
        ("/tmp/abs", "is absolute"),
        ("link/{name}", "through a symbolic link"),
    ],
)
def test_an_output_outside_the_root_is_refused_before_any_bake(project, output, words):
    (project / "out").mkdir()
    os.symlink(project.parent, project / "out" / "link")
    manifest = write(
        project / "bake.toml",
        f'[defaults]\nsize = 4\nirradiance_size = 0\n[[asset]]\ninput = "maps/studio.exr"\n'
        f'[[asset]]\ninput = "maps/sun_sky.hdr"\noutput = "{output}"\n',
    )
    result = CliRunner().invoke(main, ["batch", str(manifest), "-o", "out"])
    assert result.exit_code == 2
    assert words in result.stderr and "[[asset]] 2 (maps/sun_sky.hdr)" in result.stderr
    assert result.stderr.count("\n") == 1
    assert sorted(p.name for p in (project / "out").iterdir()) == ["link"]  # studio did not bake either
    assert not list(project.parent.glob("*.json")) and not (project.parent / "sun_sky").exists()


@pytest.mark.parametrize(
    "text, words",
    [
        ('[[asset]]\ninput = "maps/studio.exr"\nsise = 4\n', "unknown key 'sise' in [[asset]] 1 (maps/studio.exr)"),
        ('[default]\nsize = 4\n[[asset]]\ninput = "maps/studio.exr"\n', "unknown top-level key 'default'"),
        ('[[asset]]\noutput = "x"\n', "[[asset]] 1 has no input"),
        ('[[asset]]\ninput = "maps/studio.exr"\nsize = "big"\n', "size in [[asset]] 1 (maps/studio.exr): --size must"),
        ('[[asset]]\ninput = "maps/studio.exr"\noutput = "{nmae}"\n', "names {nmae}, which is not a field"),
        ('[[asset]]\ninput = "maps/studio.exr"\n[[asset]]\ninput = "maps/studio.exr"\n', "write"),
        ("[[asset]\n", "not valid TOML"),
    ],
)
def test_manifest_mistakes_are_one_line_errors_naming_the_file(project, text, words):
    manifest = write(project / "bake.toml", text)
    with pytest.raises(cubebake.SettingsError) as caught:
        plan_manifest(manifest, project / "out")
    assert words in str(caught.value) and str(manifest) in str(caught.value) and "\n" not in str(caught.value)


def test_config_file_then_manifest_then_flags(project):
    write(project / "pyproject.toml", '[project]\nname = "assets"\n[tool.cubebake]\nsize = 16\nlobe = "blinn"\n')
    manifest = write(project / "bake.toml", '[defaults]\nsize = 8\n[[asset]]\ninput = "maps/studio.exr"\nmips = 2\n')
    from cubebake.config import config_layers

    (task,) = plan_manifest(manifest, project / "out", below=config_layers())
    assert (task.settings.size, task.settings.lobe, task.settings.mips) == (8, "blinn", 2)
    result = CliRunner().invoke(main, ["batch", str(manifest), "-o", "out", "--size", "4", "--irradiance-size", "0"])
    assert result.exit_code == 0, result.output
    side = json.loads((project / "out" / "studio" / "studio.json").read_text())
    assert (side["face_size"], side["lobe"], side["mip_count"]) == (4, "blinn", 2)


def test_cubebake_config_says_where_each_setting_came_from(project):
    write(project / "pyproject.toml", '[project]\nname = "assets"\n[tool.cubebake]\nsize = 64\n')
    sub = project / "a" / "b"
    write(sub / "cubebake.toml", 'lobe = "blinn"\nrange = "auto"\nencoding = "rgbm"\nformats = ["dds"]\n')
    os.chdir(sub)
    shown = CliRunner().invoke(main, ["config", "--irradiance-size", "8", "--json"])
    assert shown.exit_code == 0, shown.output
    data = json.loads(shown.stdout)
    # the nearest file wins; the pyproject.toml above it is not read
    assert data["settings"]["size"] == 256 and data["sources"]["size"] == "default"
    assert data["settings"]["lobe"] == "blinn" and data["sources"]["lobe"] == str(sub / "cubebake.toml")
    assert data["sources"]["irradiance_size"] == "command line"
    assert data["settings"]["range"] is None and data["settings"]["formats"] == ["dds"]
    text = CliRunner().invoke(main, ["config", "--irradiance-size", "8"]).stdout
    assert "irradiance_size = 8" in text and "# --irradiance-size on the command line" in text
    assert f"# config file: {sub / 'cubebake.toml'}" in text
    os.chdir(project)
    assert find_config() == project / "pyproject.toml"
    assert settings_from_config({"mips": 3}).size == 64 and settings_from_config({"mips": 3}).mips == 3


def test_a_bake_reads_the_config_file_and_flags_override_it(project):
    write(project / "cubebake.toml", "size = 4\nirradiance_size = 0\nmips = 2\n")
    result = CliRunner().invoke(main, ["bake", "maps/studio.exr", "-o", "out", "--mips", "1"])
    assert result.exit_code == 0, result.output
    side = json.loads((project / "out" / "studio.json").read_text())
    assert (side["face_size"], side["mip_count"], side["irradiance_size"]) == (4, 1, 0)


@pytest.mark.parametrize(
    "text, words",
    [
        ("sise = 4\n", "unknown key 'sise'"),
        ("[tool.cubebake]\nsize = 4\n", "unknown key 'tool'"),
        ("size = 4.5\n", "size: --size must be a whole number"),
    ],
)
def test_config_mistakes_name_the_key_and_the_file(project, text, words):
    config = write(project / "cubebake.toml", text)
    result = CliRunner().invoke(main, ["bake", "maps/studio.exr", "-o", "out"])
    assert result.exit_code == 2 and not (project / "out").exists()
    assert result.stderr.startswith(f"cubebake: error: {config}: ") and words in result.stderr


def test_conflicts_across_layers_name_the_files(project):
    write(project / "cubebake.toml", "alpha_max = 4096\n")
    result = CliRunner().invoke(main, ["bake", "maps/studio.exr", "-o", "out", "--gloss-scale", "8"])
    assert result.exit_code == 2 and "--alpha-max has no effect" in result.stderr
    assert f"settings from {project / 'cubebake.toml'}" in result.stderr
    unknown_in_pyproject = write(project / "pyproject.toml", "[tool.cubebake]\nsizes = 4\n")
    (project / "cubebake.toml").unlink()
    result = CliRunner().invoke(main, ["config"])
    assert result.exit_code == 2 and f"{unknown_in_pyproject}: unknown key 'sizes' in [tool.cubebake]" in result.stderr


def test_a_higher_layer_undoes_a_lower_ones_value_by_writing_the_default(project):
    manifest = write(
        project / "bake.toml",
        '[defaults]\nencoding = "rgb10a2"\nformats = ["dds"]\nrange = 4\nsize = 4\n'
        '[[asset]]\ninput = "maps/studio.exr"\nencoding = "rgb9e5"\nrange = "auto"\n'
        '[[asset]]\ninput = "maps/sun_sky.hdr"\n',
    )
    studio, sky = plan_manifest(manifest, project / "out")
    assert (studio.settings.encoding, studio.settings.range) == ("rgb9e5", None)
    assert (sky.settings.encoding, sky.settings.range) == ("rgb10a2", 4.0)
    broken = write(project / "b.toml", '[defaults]\nrange = 4\n[[asset]]\ninput = "maps/studio.exr"\n')
    with pytest.raises(cubebake.SettingsError, match="--range applies to the scaled encodings"):
        plan_manifest(broken, project / "out")
