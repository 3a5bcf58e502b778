"""Shared fixtures: the team's photographed environment maps and small synthetic cubes."""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

import cubebake

cubebake.prefer_wide_vectors()  # as the `cubebake` command does: the suite's bakes share its kernels

ROOT = pathlib.Path(__file__).resolve().parent.parent
SHARED_ENVMAPS = ROOT.parent / "shared" / "envmaps"
SAMPLES = ROOT / "sample_envmaps"


def shared_envmap(name: str) -> pathlib.Path:
    """Path of ``../shared/envmaps/<name>``; skips the test with the reason when it is absent."""
    path = SHARED_ENVMAPS / name
    if not path.is_file():
        pytest.skip(f"{path} is absent: the team's envmaps live in ../shared/envmaps beside the project root")
    return path


def shared_envmap_names() -> list[str]:
    """Names of the photographed maps (lat-long and cube), or [] when the folder is absent."""
    if not SHARED_ENVMAPS.is_dir():
        return []
    return sorted(p.name for p in SHARED_ENVMAPS.iterdir() if p.suffix in (".hdr", ".exr"))


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded local generator: every test that draws numbers draws the same ones."""
    return np.random.default_rng(20261212)


def cold_and_cached_output(child: str, tmp_path: pathlib.Path) -> tuple[str, str]:
    """Run the Python source ``child`` (argv[1] = the project root) twice with one empty numba
    cache: the first process compiles into it, the second loads from it. Returns both stdouts;
    fails if a process fails or the first wrote no cache."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"))
    runs = [
        subprocess.run([sys.executable, "-c", child, str(ROOT)], env=env, capture_output=True, text=True, timeout=300)
        for _ in range(2)
    ]
    for run in runs:
        assert run.returncode == 0, run.stderr[-2000:]
    assert any((tmp_path / "numba-cache").rglob("*.nbi")), "the first process wrote no cache"
    return runs[0].stdout, runs[1].stdout
