"""Compiling the kernels in child processes before a bake (cubebake.precompile)."""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys

import pytest

from cubebake import precompile
from tests.conftest import ROOT, SAMPLES


def test_split_puts_the_longest_groups_first_on_the_least_loaded_process(monkeypatch):
    groups = {name: precompile.Group((), lambda: None, seconds) for name, seconds in
              (("a", 1.0), ("b", 9.0), ("c", 4.0), ("d", 3.0), ("e", 5.0))}
    monkeypatch.setattr(precompile, "GROUPS", groups)
    names = list(groups)
    assert precompile.split(names, 1) == [["b", "e", "c", "d", "a"]]
    assert precompile.split(names, 2) == [["b", "d"], ["e", "c", "a"]]  # 12 s and 10 s
    assert sorted(precompile.split(names, 9)) == [[n] for n in sorted(names)]
    assert precompile.split(["c"], 2) == [["c"]] and precompile.split([], 2) == []


def test_the_real_groups_cover_distinct_kernels():
    kernels = [k for group in precompile.GROUPS.values() for k in group.kernels]
    assert len(kernels) == len(set(kernels)) and all(group.seconds > 0 for group in precompile.GROUPS.values())


def test_unknown_group_is_an_error(capsys):
    assert precompile.main(["nonsense"]) == 2
    assert "unknown group 'nonsense'" in capsys.readouterr().err


def test_switched_off_or_in_a_child_nothing_runs(monkeypatch):
    monkeypatch.setattr(precompile, "missing_groups", lambda: pytest.fail("looked up the cache"))
    monkeypatch.setenv("CUBEBAKE_PRECOMPILE", "0")
    assert precompile.ensure_compiled(2) == []
    monkeypatch.delenv("CUBEBAKE_PRECOMPILE")
    monkeypatch.setenv("CUBEBAKE_PRECOMPILE_CHILD", "1")
    assert precompile.ensure_compiled(2) == []


def test_no_child_is_started_from_an_application_embedding_python(monkeypatch):
    monkeypatch.delenv("CUBEBAKE_PRECOMPILE", raising=False)
    monkeypatch.delenv("CUBEBAKE_PRECOMPILE_CHILD", raising=False)
    monkeypatch.setattr(precompile, "missing_groups", lambda: ["sh"])
    monkeypatch.setattr(precompile.subprocess, "Popen", lambda *a, **k: pytest.fail("started a child"))
    for app in ("/opt/autodesk/maya/bin/maya", "C:/Program Files/Blender/blender.exe", ""):
        monkeypatch.setattr(sys, "executable", app)
        assert precompile.ensure_compiled(2) == ["sh"]
    for python in ("/usr/bin/python3.11", "C:/Python311/python.exe", "/opt/pypy/bin/pypy3"):
        monkeypatch.setattr(sys, "executable", python)
        assert precompile._interpreter() == python


def test_a_child_that_cannot_start_leaves_the_compile_to_the_bake(monkeypatch):
    monkeypatch.delenv("CUBEBAKE_PRECOMPILE", raising=False)
    monkeypatch.delenv("CUBEBAKE_PRECOMPILE_CHILD", raising=False)
    monkeypatch.setattr(precompile, "missing_groups", lambda: ["sh", "filter"])
    monkeypatch.setattr(sys, "executable", "/nonexistent/python")
    assert precompile.ensure_compiled(2) == ["sh", "filter"]  # no exception: the bake compiles them itself


_BAKES = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
import numba
import cubebake
from cubebake import pipeline, precompile
samples, out = sys.argv[2], sys.argv[3]
assert precompile.missing_groups() == [], precompile.missing_groups()
runs = [("sun_sky.hdr", dict(size=16)), ("sun_sky.hdr", dict(size=256, mips=2, irradiance_size=0)),
        ("studio.exr", dict(size=8, exact=True, lobe="blinn")), ("studio.exr", dict(size=8, keep_base=True)),
        ("labelled_faces.exr", dict(size=16)), ("labelled_faces.exr", dict(size=64))]
for k, (name, kw) in enumerate(runs):
    pipeline.bake(f"{samples}/{name}", f"{out}/{k}", **kw)
from cubebake.kernels import prefilter, resample, sh
misses = [f"{m.__name__}.{n}" for m in (prefilter, resample, sh) for n in dir(m)
          if isinstance(getattr(m, n), numba.core.registry.CPUDispatcher) and getattr(m, n).stats.cache_misses]
print(json.dumps(misses))
"""


def _files(folder: pathlib.Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_cold_bake_compiles_in_children_and_matches_a_cached_one(tmp_path):
    """Into an empty numba cache: a first `cubebake bake` (its kernels compiled by children, which
    fill the cache) and a second one write the same bytes, and bakes of lat-long and cube inputs
    (filtered, exact, interpolated, with a kept base) then compile nothing. (With
    CUBEBAKE_PRECOMPILE=0 the first bake compiled the prefilter itself and its float32 chain
    differed from the second's in the last bits.)"""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"), PYTHONPATH=str(ROOT))
    env.pop("CUBEBAKE_PRECOMPILE", None)
    sample = str(SAMPLES / "sun_sky.hdr")
    for out in ("first", "second"):
        run = subprocess.run([sys.executable, "-m", "cubebake", "bake", sample, "-o", str(tmp_path / out),
                              "--size", "32", "--encoding", "rgba32f", "-q"], env=env, capture_output=True, text=True, timeout=600)
        assert run.returncode == 0, run.stderr[-2000:]
        if out == "first":
            assert any((tmp_path / "numba-cache").rglob("*.nbi")), "no kernel went into the cache"
    first, second = _files(tmp_path / "first"), _files(tmp_path / "second")
    assert first.keys() == second.keys() and len(first) > 1
    assert [name for name in first if first[name] != second[name]] == []
    run = subprocess.run([sys.executable, "-c", _BAKES, str(ROOT), str(SAMPLES), str(tmp_path / "more")], env=env,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.strip().splitlines()[-1] == "[]", "compiled in the bake, not by cubebake.precompile's groups"
