"""``--help`` and ``--version``: every option explained, bake's options under their headings, the
command list not cut off, the program named ``cubebake``."""

from __future__ import annotations

import click
import pytest
from click.testing import CliRunner

import cubebake
from cubebake.cli import main

COMMANDS = sorted(main.commands)


def test_version():
    result = CliRunner().invoke(main, ["--version"])
    assert result.exit_code == 0 and result.output == f"cubebake, version {cubebake.__version__}\n"


def test_command_list_is_not_cut_off():
    result = CliRunner().invoke(main, ["--help"])
    assert result.exit_code == 0
    assert result.output.startswith("Usage: cubebake [OPTIONS] COMMAND")
    for name in COMMANDS:
        line = next(line for line in result.output.splitlines() if line.strip().startswith(name + " "))
        assert not line.rstrip().endswith("..."), line


@pytest.mark.parametrize("name", COMMANDS)
def test_every_option_is_explained(name):
    command = main.commands[name]
    result = CliRunner().invoke(main, [name, "--help"])
    assert result.exit_code == 0 and result.output.startswith(f"Usage: cubebake {name} [OPTIONS]")
    for param in command.params:
        if isinstance(param, click.Option):
            assert param.help and param.help[0].isupper() and param.help.rstrip().endswith((".", "]")), param.name
            assert param.opts[-1] in result.output


def test_bake_options_are_grouped():
    result = CliRunner().invoke(main, ["bake", "--help"])
    headings = [line for line in result.output.splitlines() if line and not line.startswith(" ")]
    assert headings[-5:] == [
        "Output:",
        "Input:",
        "Specular MIP chain:",
        "Diffuse (spherical harmonics, irradiance cube):",
        "Run:",
    ]
    assert "Other options:" not in result.output  # every option has its section
    assert "[default: 256]" in result.output and "[default: phong]" in result.output


def test_bake_report_counts_one_level(tmp_path):
    from tests.conftest import SAMPLES

    result = CliRunner().invoke(
        main, ["bake", str(SAMPLES / "studio.exr"), "-o", str(tmp_path), "--size", "1", "--irradiance-size", "0"]
    )
    assert result.exit_code == 0, result.output
    assert "-> 1-texel faces, 1 level, phong lobe;" in result.stderr.splitlines()[0]


def test_batch_and_config_options_are_grouped_too():
    for command in ("batch", "config"):
        result = CliRunner().invoke(main, [command, "--help"])
        assert result.exit_code == 0 and "Other options:" not in result.output, command
        assert "Specular MIP chain:" in result.output and "--size N" in result.output
