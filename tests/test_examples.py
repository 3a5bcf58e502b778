"""examples/make, examples/ninja and examples/cmake, built with the real tools: the first build bakes
every sample, a second does nothing, changing one input rebakes exactly that one, changing the
config rebakes all; a touched but unchanged file makes the build system run its bake, which
cubebake skips, and the build after it does nothing.

The tools are the PyPI ``ninja`` and ``cmake`` of this Python's environment when installed (the
``test`` extra), else those on PATH; make is the system's. A test is skipped when its tool is absent.
"""

from __future__ import annotations

import os
import pathlib
import shutil
import subprocess
import sys

import pytest

from tests.conftest import ROOT

MAPS = ("labelled_faces", "single_texel", "studio", "sun_sky")
VENV_BIN = pathlib.Path(sys.executable).parent


@pytest.fixture
def tree(tmp_path):
    """A copy of examples/ and sample_envmaps/ (so the test can change inputs), and the environment
    whose PATH finds a ``cubebake`` that runs this checkout, then this venv's tools."""
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    shutil.copytree(ROOT / "sample_envmaps", tmp_path / "sample_envmaps", ignore=shutil.ignore_patterns("*.py"))
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    wrapper = bin_dir / "cubebake"
    wrapper.write_text(f'#!/bin/sh\nPYTHONPATH="{ROOT}" exec "{sys.executable}" -m cubebake "$@"\n')
    wrapper.chmod(0o755)
    env = dict(os.environ, PATH=os.pathsep.join([str(bin_dir), str(VENV_BIN), os.environ.get("PATH", "")]))
    return tmp_path, env


def tool(name: str, env: dict) -> str:
    found = shutil.which(name, path=env["PATH"])
    if found is None:
        pytest.skip(f"{name} is not installed (pip install '.[test]' brings ninja and cmake)")
    return found


def builder(kind: str, root: pathlib.Path, env: dict):
    """A function that runs one build and returns what cubebake did: sorted (status, map name)."""
    if kind == "make":
        command, cwd = [tool("make", env), "--no-print-directory"], root / "examples" / "make"
    elif kind == "ninja":
        command, cwd = [tool("ninja", env), "-j1"], root / "examples" / "ninja"
    else:
        cmake = tool("cmake", env)
        ninja = tool("ninja", env)
        configure = subprocess.run(
            [
                cmake,
                "-S",
                root / "examples" / "cmake",
                "-B",
                root / "build",
                "-G",
                "Ninja",
                f"-DCMAKE_MAKE_PROGRAM={ninja}",
            ],
            env=env,
            capture_output=True,
            text=True,
        )
        assert configure.returncode == 0, configure.stdout + configure.stderr
        command, cwd = [cmake, "--build", root / "build", "-j1"], root

    # -j1: each bake already uses every core for its kernels; on 2 cores two bakes starting at
    # once took longer than the same bakes one after the other (18.6 s against 10.8 s)
    def build():
        done = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stdout + done.stderr
        found = []
        for line in (done.stdout + done.stderr).splitlines():
            status = line.split(" ", 1)[0]
            if status in ("baked", "skipped"):
                found.append((status, pathlib.Path(line.split()[1].rstrip(":")).stem))
        return sorted(found)

    return build


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["make", "ninja", "cmake"])
def test_the_example_builds_bake_what_changed(tree, kind):
    root, env = tree
    build = builder(kind, root, env)
    samples, config = root / "sample_envmaps", root / "examples" / "cubebake.toml"

    assert build() == [("baked", m) for m in MAPS]
    assert build() == []
    with open(samples / "sun_sky.hdr", "ab") as fh:  # the same image, other bytes: another sha256
        fh.write(b"\n")
    os.utime(samples / "studio.exr")  # touched, unchanged: the build system runs it, cubebake skips it
    assert build() == [("baked", "sun_sky"), ("skipped", "studio")]
    assert build() == []  # the skipped bake refreshed its outputs' times: the build converged
    config.write_text(config.read_text().replace("size = 16", "size = 8"))
    assert build() == [("baked", m) for m in MAPS]
    assert build() == []
