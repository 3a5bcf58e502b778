"""Shared fixtures: the team's photographed environment maps and small synthetic cubes."""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys
import time

import numpy as np
import pytest

import cubebake

cubebake.prefer_wide_vectors()  # as the `cubebake` command does: the suite's bakes share its kernels

ROOT = pathlib.Path(__file__).resolve().parent.parent
SHARED_ENVMAPS = ROOT.parent / "shared" / "envmaps"
SAMPLES = ROOT / "sample_envmaps"


def child_env() -> dict:
    """os.environ with the project root first on PYTHONPATH: a child Python process imports this
    checkout of cubebake."""
    return dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))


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


# ---------------------------------------------------------------------------------------------
# Every KTX2 and DDS file a test writes meets its container's rules (docs/container-rules.md)

CONTAINER_RULES_ALLOWED = frozenset({"KTX2-7010"})
"""Findings that do not fail a test: the validator's warning for a custom key (cubebake's own)."""

_container_check = {"files": 0, "seconds": 0.0}


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "broken_containers: the test writes KTX2 / DDS files that break container rules on purpose; "
        "the after-test check of its tmp_path (docs/container-rules.md) is skipped",
    )


def _rejected_by_the_reader(path: pathlib.Path) -> bool:
    """True when cubebake's strict reader refuses the file: a test broke it on purpose (a writer's
    file that breaks a rule is one the reader accepts, or the test's own read-back fails)."""
    from cubebake.errors import FormatError
    from cubebake.io.texture import read_texture

    try:
        read_texture(path)
    except FormatError:
        return True
    return False


def container_rule_problems(folder: pathlib.Path) -> list[str]:
    """A line per broken rule (but CONTAINER_RULES_ALLOWED) of every *.ktx2 / *.dds under ``folder``
    that cubebake's reader accepts."""
    from cubebake.io.dds_rules import check_dds
    from cubebake.io.ktx2_rules import check_ktx2

    problems = []
    for top, _dirs, names in os.walk(folder):
        for name in sorted(names):
            check = check_ktx2 if name.endswith(".ktx2") else check_dds if name.endswith(".dds") else None
            path = pathlib.Path(top, name)
            if check is None or not path.is_file():
                continue
            _container_check["files"] += 1
            findings = [f for f in check(path.read_bytes()) if f.rule not in CONTAINER_RULES_ALLOWED]
            if findings and _rejected_by_the_reader(path):
                continue
            problems += [f"{path.relative_to(folder)}: {f.rule} {f.severity}: {f.message}" for f in findings]
    return problems


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item):
    """After a test passes, check the KTX2 / DDS files under its tmp_path (a broken one fails it)."""
    result = yield
    folder = item.funcargs.get("tmp_path")
    if folder is not None and item.get_closest_marker("broken_containers") is None:
        start = time.perf_counter()
        problems = container_rule_problems(folder)
        _container_check["seconds"] += time.perf_counter() - start
        if problems:
            raise AssertionError(
                "files written by this test break container rules (docs/container-rules.md; mark the test "
                "@pytest.mark.broken_containers if it breaks them on purpose):\n  " + "\n  ".join(problems)
            )
    return result


def pytest_terminal_summary(terminalreporter):
    if _container_check["files"]:
        terminalreporter.write_line(
            f"container rules: {_container_check['files']} KTX2 / DDS files checked in "
            f"{_container_check['seconds']:.2f} s (tests/conftest.py)"
        )
