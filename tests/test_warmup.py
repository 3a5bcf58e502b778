"""The compiled kernels as an artifact (cubebake.warmup): the stamp, the split over processes, the
fallbacks, and a cold machine's first bake."""

from __future__ import annotations

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

from cubebake import warmup
from tests.conftest import ROOT, SAMPLES


def test_split_puts_the_longest_groups_first_on_the_least_loaded_process(monkeypatch):
    groups = {
        name: warmup.Group(lambda: None, seconds)
        for name, seconds in (("a", 1.0), ("b", 9.0), ("c", 4.0), ("d", 3.0), ("e", 5.0))
    }
    monkeypatch.setattr(warmup, "GROUPS", groups)
    names = list(groups)
    assert warmup.split(names, 1) == [["b", "e", "c", "d", "a"]]
    assert warmup.split(names, 2) == [["b", "d"], ["e", "c", "a"]]  # 12 s and 10 s
    assert sorted(warmup.split(names, 9)) == [[n] for n in sorted(names)]
    assert warmup.split(["c"], 2) == [["c"]] and warmup.split([], 2) == []


def test_the_child_entry_point_refuses_what_is_not_a_child_call(capsys):
    assert warmup.main([]) == 2 and "run `cubebake warmup`" in capsys.readouterr().err
    assert warmup.main(["filter"]) == 2 and warmup.main(["--child", "filter"]) == 2
    assert warmup.main(["--child", str(os.getppid()), "nonsense"]) == 2
    assert "unknown group 'nonsense'" in capsys.readouterr().err


@pytest.fixture
def stamp_folder(tmp_path, monkeypatch):
    """The stamp kept in a folder of the test's own (numba's cache stays where it is)."""
    monkeypatch.setattr(warmup, "cache_folder", lambda: tmp_path)
    monkeypatch.delenv(warmup.SWITCH, raising=False)
    return tmp_path


def test_the_stamp_is_valid_only_for_the_same_sources_versions_and_cpu(stamp_folder):
    assert not warmup.is_warm() and warmup.read_stamp() is None
    path = warmup.write_stamp()
    assert path.parent == stamp_folder and path.name.startswith("cubebake-kernels-") and warmup.is_warm()
    assert [p.name for p in stamp_folder.iterdir()] == [path.name]  # no temporary file left
    stamp = json.loads(path.read_text())
    assert {s["file"] for s in stamp["sources"]} >= {"prefilter.py", "texels.py", "resample.py", "sh.py"}
    for edit in (
        lambda s: s.update(numba="0.1.0"),
        lambda s: s.update(cubebake="0.0.0"),
        lambda s: s["cpu"].update(features="+sse2"),
        lambda s: s["sources"][0].update(sha256="0" * 64),
        lambda s: s["sources"].pop(),
    ):
        changed = json.loads(json.dumps(stamp))
        edit(changed)
        path.write_text(json.dumps(changed))
        assert not warmup.is_warm()
    path.write_text("{not json")
    assert not warmup.is_warm() and warmup.read_stamp() is None


def test_the_stamp_depends_on_the_cpu_settings(stamp_folder, monkeypatch):
    default = warmup.stamp_path()
    monkeypatch.setenv("NUMBA_CPU_NAME", "generic")
    assert warmup.stamp_path() != default and warmup.stamp_path().parent == default.parent


def test_a_bake_warms_up_only_when_the_stamp_is_missing_or_stale(stamp_folder, monkeypatch):
    calls = []
    monkeypatch.setattr(
        warmup,
        "warm_up",
        lambda workers=None: calls.append(workers) or warmup.WarmUp(0.0, (), "children", warmup.write_stamp()),
    )
    lines = []
    assert warmup.ensure_warm(2, lines.append) is not None and calls == [2]
    assert len(lines) == 1 and "compiling the kernels for this machine, once" in lines[0]
    assert warmup.ensure_warm(2, lines.append) is None and calls == [2] and len(lines) == 1
    monkeypatch.setenv(warmup.SWITCH, "0")
    warmup.stamp_path().unlink()
    assert warmup.ensure_warm(2, lines.append) is None and calls == [2]


def test_no_child_is_started_from_an_application_embedding_python(stamp_folder, monkeypatch):
    monkeypatch.setattr(warmup.subprocess, "Popen", lambda *a, **k: pytest.fail("started a child"))
    ran = []
    monkeypatch.setattr(warmup, "GROUPS", {"g": warmup.Group(lambda: ran.append("g"), 1.0)})
    for app in ("/opt/autodesk/maya/bin/maya", "C:/Program Files/Blender/blender.exe", ""):
        monkeypatch.setattr(sys, "executable", app)
        done = warmup.warm_up(2)
        assert done.how.startswith("in-process: no Python interpreter") and ran.pop() == "g" and warmup.is_warm()
    for python in ("/usr/bin/python3.11", "C:/Python311/python.exe", "/opt/pypy/bin/pypy3"):
        monkeypatch.setattr(sys, "executable", python)
        assert warmup._interpreter() == python


def test_children_that_cannot_start_or_fail_leave_the_compile_to_this_process(stamp_folder, monkeypatch):
    ran = []
    python = sys.executable
    monkeypatch.setattr(warmup, "GROUPS", {"g": warmup.Group(lambda: ran.append("g"), 1.0)})
    monkeypatch.setattr(sys, "executable", "/nonexistent/python")
    done = warmup.warm_up(2)
    assert done.how.startswith("in-process: cannot start a compiling child") and ran == ["g"] and warmup.is_warm()
    monkeypatch.setattr(sys, "executable", python)
    ran.clear()
    done = warmup.warm_up(2)  # the child does not know group "g": it fails, this process compiles
    assert done.how.startswith("in-process: a compiling child failed with exit code 2") and ran == ["g"]
    assert "unknown group 'g'" in done.how


# -- whole processes -------------------------------------------------------------------------------


def _cold_env(tmp_path: pathlib.Path) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"), PYTHONPATH=str(ROOT))
    env.pop(warmup.SWITCH, None)
    return env


_BAKES = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
import numba
from numba.core import event
import cubebake
from cubebake import pipeline, warmup
cubebake.prefer_wide_vectors()  # as the command line does: the code the CLI's warm-up compiled
assert warmup.is_warm()
samples, out = sys.argv[2], sys.argv[3]
import numpy as np
from tests.imagefiles import write_oiio
probe = np.random.default_rng(1).random((32, 32, 3)).astype(np.float32)
write_oiio(f"{out}-probe.exr", probe)
compiled = []

class Listener(event.Listener):
    def on_start(self, ev):
        compiled.append(str(ev.data["dispatcher"].py_func.__qualname__))
    def on_end(self, ev):
        pass

runs = [("sun_sky.hdr", dict(size=16)), ("sun_sky.hdr", dict(size=256, mips=2, irradiance_size=0)),
        ("studio.exr", dict(size=8, exact=True, lobe="blinn")), ("studio.exr", dict(size=8, keep_base=True)),
        ("labelled_faces.exr", dict(size=16)), ("labelled_faces.exr", dict(size=64, encoding="rgbm", formats=("exr", "ktx2"))),
        (f"{out}-probe.exr", dict(size=16, layout="probe"))]
with event.install_listener("numba:compile", Listener()):
    for k, (name, kw) in enumerate(runs):
        pipeline.bake(name if name.startswith(out) else f"{samples}/{name}", f"{out}/{k}", **kw)
print(json.dumps(compiled))
"""


def _files(folder: pathlib.Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def machine(tmp_path_factory) -> pathlib.Path:
    """A machine's numba cache, empty at first: the first test to use it warms it up (compiling
    costs about 30 s; the tests after it share the result)."""
    return tmp_path_factory.mktemp("machine")


@pytest.mark.slow
def test_a_cold_machine_warms_up_once_and_every_bake_then_loads_the_same_code(machine):
    """Into an empty numba cache: the first `cubebake bake` says that it compiles, writes the
    stamp, and writes the same bytes as a second bake; bakes of lat-long, cube and probe inputs
    (filtered, exact, interpolated, with a kept base) then compile nothing."""
    tmp_path = machine
    env = _cold_env(tmp_path)
    sample = str(SAMPLES / "sun_sky.hdr")
    errs = []
    for out in ("first", "second"):
        run = subprocess.run(
            [
                sys.executable,
                "-m",
                "cubebake",
                "bake",
                sample,
                "-o",
                str(tmp_path / out),
                "--size",
                "32",
                "--encoding",
                "rgba32f",
            ],
            env=env,
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert run.returncode == 0, run.stderr[-2000:]
        errs.append(run.stderr)
    assert "compiling the kernels for this machine, once" in errs[0] and "compiled in-process" not in errs[0]
    assert "compiling" not in errs[1]
    stamps = list((tmp_path / "numba-cache").glob("cubebake-kernels-*.json"))
    assert len(stamps) == 1
    cpu = json.loads(stamps[0].read_text())["cpu"]
    if "+avx512f" in cpu["features"]:  # the command line asked for 512-bit vectors first thing
        assert cpu["NUMBA_CPU_FEATURES"].endswith(",-prefer-256-bit")
    first, second = _files(tmp_path / "first"), _files(tmp_path / "second")
    assert first.keys() == second.keys() and len(first) > 1
    assert [name for name in first if first[name] != second[name]] == []
    run = subprocess.run(
        [sys.executable, "-c", _BAKES, str(ROOT), str(SAMPLES), str(tmp_path / "more")],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert json.loads(run.stdout.strip().splitlines()[-1]) == [], "compiled in a bake, not by the warm-up's groups"


@pytest.mark.slow
def test_the_warmup_command_on_a_warm_machine_says_so_and_compiles_nothing(machine):
    env = _cold_env(machine)
    stamps = sorted(machine.glob("numba-cache/cubebake-kernels-*.json"))
    assert stamps, "needs the warm machine of the test before"
    before = [p.stat().st_mtime_ns for p in stamps]
    run = subprocess.run(
        [sys.executable, "-m", "cubebake", "warmup", "-q"], env=env, capture_output=True, text=True, timeout=60
    )
    assert run.returncode == 0 and run.stderr == "", run.stderr[-2000:]
    run = subprocess.run(
        [sys.executable, "-m", "cubebake", "warmup"], env=env, capture_output=True, text=True, timeout=60
    )
    assert run.returncode == 0 and "up to date" in run.stderr
    assert [p.stat().st_mtime_ns for p in stamps] == before


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_killing_a_warmup_leaves_no_compiling_child(tmp_path):
    env = _cold_env(tmp_path)
    parent = subprocess.Popen(
        [sys.executable, "-m", "cubebake", "warmup", "--force", "--threads", "2"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    children = []
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(children) < 2:
        children = _children_of(parent.pid)
        time.sleep(0.05)
    assert children, "the warm-up started no child"
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(_alive(pid) for pid in children):
        time.sleep(0.05)
    assert [pid for pid in children if _alive(pid)] == []
    assert not list((tmp_path / "numba-cache").glob("cubebake-kernels-*.json"))


def _children_of(pid: int) -> list[int]:
    found = []
    for status in pathlib.Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = status.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(status.parent.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


_HOST = r"""
import gc, json, os, sys, threading
sys.path.insert(0, sys.argv[1])
import numba
from numba import njit

@njit(cache=False)
def host_kernel(x):
    return x + 1

host_kernel(1)  # the host already uses numba
import OpenImageIO  # and OpenImageIO, whose own import sets OpenImageIO_ROOT (that one is not cubebake's)
numba.set_num_threads(1)
gc.enable()

def state():
    return {"env": dict(os.environ), "threads": numba.get_num_threads(), "gc": gc.isenabled(),
            "features": numba.config.CPU_FEATURES, "name": numba.config.CPU_NAME,
            "live_threads": sorted(t.name for t in threading.enumerate())}

before = state()
import cubebake
from cubebake import pipeline
after_import = state()
pipeline.bake(sys.argv[2], sys.argv[3], size=16, threads=2)
after_bake = state()
print(json.dumps([before == after_import, before == after_bake,
                  [k for k in before if before[k] != after_bake[k]]]))
"""


@pytest.mark.slow
def test_importing_and_baking_change_nothing_in_the_host_process(machine):
    """A host that already uses numba (its own thread count, gc on) imports cubebake and bakes
    (warming up first where its CPU settings differ from the command line's): its environment,
    numba settings, thread count, gc state and threads are as before."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(machine / "numba-cache"))
    env.pop(warmup.SWITCH, None)
    run = subprocess.run(
        [sys.executable, "-c", _HOST, str(ROOT), str(SAMPLES / "sun_sky.hdr"), str(machine / "host")],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert json.loads(run.stdout.strip().splitlines()[-1]) == [True, True, []]
