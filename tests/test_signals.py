"""Interrupted and killed bakes, for real: a ``python -m cubebake`` process is stopped by a signal
at a known moment (the test polls for its staging folder and the files in it, never sleeps
blindly). SIGTERM and SIGHUP end it like SIGINT: one line, exit code 128 + the signal, staging
removed. A SIGKILL leaves its staging folder, which the next bake removes; a running bake's
folder is never removed. The previous outputs stay as they were in every case."""

from __future__ import annotations

import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import time

import pytest
from click.testing import CliRunner

from cubebake.cli import main
from cubebake.io import staging
from tests.conftest import SAMPLES, child_env

SUN = SAMPLES / "sun_sky.hdr"
SLOW = ["--size", "256", "--format", "exr", "--format", "dds", "--format", "ktx2", "--encoding", "rgba8"]
"""A bake of the sample that stages for about half a second: the EXR chain, then the 8-bit DDS and
KTX2 chains (about 0.4 s on 2 cores) before it publishes."""

pytestmark = [pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="POSIX signals only")]


def _snapshot(folder: pathlib.Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


def _stages(folder: pathlib.Path) -> list[pathlib.Path]:
    return [p for p in folder.iterdir() if p.name.endswith(staging.STAGING_SUFFIX)]


@pytest.fixture
def baked(tmp_path) -> pathlib.Path:
    """An output folder holding a previous (small) bake of the sample."""
    out = tmp_path / "baked"
    result = CliRunner().invoke(
        main,
        [
            "bake",
            str(SUN),
            "-o",
            str(out),
            "--size",
            "8",
            "--irradiance-size",
            "4",
            "--format",
            "exr",
            "--format",
            "dds",
            "-q",
        ],
    )
    assert result.exit_code == 0, result.output
    return out


def _start(out: pathlib.Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "cubebake", "bake", str(SUN), "-o", str(out), *SLOW, "-q"],
        env=child_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for(proc: subprocess.Popen, out: pathlib.Path, moment: str, timeout: float = 120.0) -> pathlib.Path:
    """Poll until the bake's staging folder is owned ("staged") or holds the finished chain EXR
    ("writing"); returns the folder. Fails if the bake ends first."""
    deadline = time.monotonic() + timeout
    want = staging.OWNER_FILE if moment == "staged" else "sun_sky.exr"
    while time.monotonic() < deadline:
        for stage in _stages(out):
            if (stage / want).exists():
                return stage
        assert proc.poll() is None, f"the bake ended before {moment}: {proc.communicate()}"
        time.sleep(0.001)
    proc.kill()
    raise AssertionError(f"no staging folder reached {moment} in {timeout} s")


def _finish(proc: subprocess.Popen) -> tuple[int, str]:
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err


@pytest.mark.slow  # a bake process of about a second
@pytest.mark.parametrize(
    "signum,moment",
    [(signal.SIGTERM, "staged"), (signal.SIGTERM, "writing"), (signal.SIGHUP, "writing")],
    ids=["TERM-staged", "TERM-writing", "HUP-writing"],
)
def test_term_and_hup_end_a_bake_like_an_interrupt(baked, signum, moment):
    before = _snapshot(baked)
    proc = _start(baked)
    _wait_for(proc, baked, moment)
    proc.send_signal(signum)
    code, err = _finish(proc)
    assert code == 128 + signum, err
    name = signal.Signals(signum).name
    assert err.splitlines() == [
        f"cubebake: error: interrupted by {name}; outputs already in place were left as they "
        "were, and this bake's staged files were removed"
    ]
    assert _stages(baked) == []
    assert _snapshot(baked) == before


@pytest.mark.slow  # a bake process of about a second
@pytest.mark.parametrize("moment", ["staged", "writing"])
def test_a_killed_bake_leaves_staging_that_the_next_bake_removes(baked, moment):
    before = _snapshot(baked)
    proc = _start(baked)
    stage = _wait_for(proc, baked, moment)
    proc.kill()
    code, _ = _finish(proc)
    assert code == -signal.SIGKILL
    assert _stages(baked) == [stage]  # no process could remove it
    assert _snapshot(baked) == before  # the previous bake is untouched
    result = CliRunner().invoke(
        main, ["bake", str(SUN), "-o", str(baked), "--size", "8", "--irradiance-size", "4", "-q"]
    )
    assert result.exit_code == 0, result.output
    assert _stages(baked) == []


@pytest.mark.slow  # a bake process of about a second
def test_a_running_bake_keeps_its_staging(baked, tmp_path):
    """A bake frozen (SIGSTOP) after staging is alive: another bake into the same folder leaves its
    staging folder alone, and the frozen bake, continued, publishes its files."""
    proc = _start(baked)
    stage = _wait_for(proc, baked, "writing")
    proc.send_signal(signal.SIGSTOP)
    try:
        other = tmp_path / "other.hdr"
        shutil.copy(SUN, other)
        result = CliRunner().invoke(main, ["bake", str(other), "-o", str(baked), "--size", "8", "-q"])
        assert result.exit_code == 0, result.output
        assert stage.is_dir() and (stage / "sun_sky.exr").is_file()
    finally:
        proc.send_signal(signal.SIGCONT)
    code, err = _finish(proc)
    assert code == 0, err
    assert _stages(baked) == []
    assert {"sun_sky.ktx2", "sun_sky.dds", "other.json"} <= {p.name for p in baked.iterdir()}


# -- the ownership rules, one by one -------------------------------------------------------------


def _folder(out: pathlib.Path, record: str | None, age: float = 0.0) -> pathlib.Path:
    folder = out / f".sky.test{len(list(out.iterdir()))}{staging.STAGING_SUFFIX}"
    folder.mkdir()
    if record is not None:
        (folder / staging.OWNER_FILE).write_text(record)
    then = time.time() - age
    os.utime(folder, (then, then))
    return folder


def test_ownership_without_flock(tmp_path, monkeypatch):
    """Where flock is missing the owner record decides: this host, a pid that is dead or that
    started at another time is stale; a live pid with its start time, this process, another
    host, a broken record are not."""
    monkeypatch.setattr(staging, "fcntl", None)
    host = staging.socket.gethostname()
    parent = os.getppid()
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    ).stdout.strip()
    assert staging.is_stale(_folder(tmp_path, f"{dead} - {host}\n"))
    assert staging.is_stale(_folder(tmp_path, f"{parent} 1 {host}\n"))  # the pid was reused since
    assert not staging.is_stale(_folder(tmp_path, f"{parent} {staging._start_token(parent) or '-'} {host}\n"))
    assert not staging.is_stale(_folder(tmp_path, f"{os.getpid()} - {host}\n"))
    assert not staging.is_stale(_folder(tmp_path, f"{dead} - another-host\n"))
    assert not staging.is_stale(_folder(tmp_path, "garbage"))


def test_unowned_folders_are_stale_only_when_old(tmp_path):
    young = _folder(tmp_path, None, age=5.0)
    old = _folder(tmp_path, None, age=staging.UNOWNED_GRACE + 60.0)
    assert not staging.is_stale(young) and staging.is_stale(old)
    assert staging.remove_stale_staging(tmp_path) == [old]
    assert young.is_dir()


def test_a_lock_held_by_a_live_process_is_respected(tmp_path):
    with staging.staging_folder(tmp_path, "sky") as stage:
        assert not staging.is_stale(stage)  # this process holds its lock
        assert staging.remove_stale_staging(tmp_path) == []
        assert stage.is_dir()
    assert not stage.exists()
    dead = _folder(tmp_path, "1 - elsewhere\n")  # unlocked: its owner is gone, whatever it says
    assert staging.is_stale(dead)


def test_only_staging_folders_are_considered(tmp_path):
    (tmp_path / ".sky.x.cubebake-tmp.txt").write_text("a file")
    (tmp_path / "sky.x.cubebake-tmp").mkdir()  # not hidden
    target = tmp_path / "elsewhere"
    target.mkdir()
    os.symlink(target, tmp_path / f".sky.link{staging.STAGING_SUFFIX}")
    old = time.time() - staging.UNOWNED_GRACE - 60
    for p in tmp_path.iterdir():
        os.utime(p, (old, old), follow_symlinks=False)
    assert staging.remove_stale_staging(tmp_path) == []
    assert len(list(tmp_path.iterdir())) == 4


def test_a_signal_while_publishing_waits_for_the_last_rename(monkeypatch, baked, tmp_path):
    """SIGTERM raised by the real handler in the middle of publishing: every new file and the
    sidecar are renamed into place before the bake stops (no half-published bake), and the bake
    then ends as interrupted."""
    from cubebake import errors, pipeline
    from cubebake.io import publish as publishing

    real_replace = os.replace
    renamed = []

    def replace(src, dst):  # os.replace everywhere (the module is shared): count the publishing renames
        if pathlib.Path(dst).parent == baked:
            renamed.append(pathlib.Path(dst).name)
            if len(renamed) == 1:
                os.kill(os.getpid(), signal.SIGTERM)  # handled at the next Python step, mid-publish
        real_replace(src, dst)

    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    monkeypatch.setattr(errors, "_stop_signal", None)
    try:
        errors.stop_on_signals()
        monkeypatch.setattr(publishing.os, "replace", replace)
        with pytest.raises(errors.Interrupted):
            pipeline.bake(SUN, baked, size=8, irradiance_size=4, formats=("exr", "dds"))
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    assert renamed[-1] == "sun_sky.json" and len(renamed) == 6  # all five files, then the sidecar
    assert _stages(baked) == []
    side = json.loads((baked / "sun_sky.json").read_text())
    assert side["face_size"] == 8 and {e["path"] for e in side["outputs"]} | {"sun_sky.json"} == set(_snapshot(baked))


@pytest.mark.slow
def test_a_signal_stops_a_parallel_batch_and_leaves_each_map_whole_or_absent(tmp_path):
    """SIGTERM to a --jobs 2 batch once its first map is in place: the workers' bakes under way
    stop too, exit 143, every map's folder complete (its sidecar lists every file there) or
    absent, no staging folder, no traceback from a worker."""
    inputs = []
    for k in range(8):
        shutil.copy(SUN, tmp_path / f"sky{k}.hdr")
        inputs.append(str(tmp_path / f"sky{k}.hdr"))
    out = tmp_path / "out"
    bake = subprocess.Popen(
        [sys.executable, "-m", "cubebake", "bake", *inputs, "-o", str(out), "--jobs", "2", *SLOW, "-q"],
        env=child_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not list(out.glob("*/*.json")) and time.monotonic() < deadline and bake.poll() is None:
        time.sleep(0.02)
    bake.send_signal(signal.SIGTERM)
    _, stderr = bake.communicate(timeout=30)
    assert bake.returncode == 143, stderr
    assert "interrupted by SIGTERM" in stderr and "Traceback" not in stderr
    assert "resource_tracker" not in stderr, stderr  # no semaphore left to report (errors.exit_now)
    folders = sorted(out.iterdir())
    assert 1 <= len(folders) < 8
    for folder in folders:
        assert _stages(folder) == [], folder
        side = json.loads((folder / f"{folder.name}.json").read_text())
        assert {e["path"] for e in side["outputs"]} | {f"{folder.name}.json"} == set(_snapshot(folder))


@pytest.mark.slow
def test_a_stopped_batch_ends_while_a_worker_waits_for_work(tmp_path):
    """SIGTERM to a --jobs 2 batch of two maps once the quick one is in place: its worker waits
    for work (holding the pool queue's lock) when it is stopped, the other is baking. The bake
    under way cleans up and its worker ends instead of waiting on that lock for ever (as it did:
    the batch never ended). Exit 143 at once, the slow map absent, one line on stderr."""
    shutil.copy(SUN, tmp_path / "quick.hdr")
    shutil.copy(SUN, tmp_path / "slow.hdr")
    manifest = tmp_path / "maps.toml"
    manifest.write_text(
        '[[asset]]\ninput = "quick.hdr"\nsize = 16\n\n'
        '[[asset]]\ninput = "slow.hdr"\nsize = 1024\nformats = ["exr", "dds", "ktx2"]\n'
    )
    out = tmp_path / "out"
    bake = subprocess.Popen(
        [sys.executable, "-m", "cubebake", "batch", str(manifest), "-o", str(out), "--jobs", "2", "-q"],
        env=child_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, to end its workers too if it hangs
    )
    deadline = time.monotonic() + 120
    while not (out / "quick" / "quick.json").exists() and time.monotonic() < deadline and bake.poll() is None:
        time.sleep(0.02)
    time.sleep(0.3)  # the quick map's worker is back waiting for work
    bake.send_signal(signal.SIGTERM)
    try:
        _, stderr = bake.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(bake.pid, signal.SIGKILL)
        bake.communicate()
        pytest.fail("the stopped batch did not end within 30 s")
    assert bake.returncode == 143, stderr
    assert stderr.strip().splitlines() == [
        "cubebake: error: interrupted by SIGTERM; outputs already in place were left as they were, and this "
        "bake's staged files were removed"
    ]
    assert sorted(p.name for p in out.iterdir()) == ["quick"]


CALLBACK = """
import ctypes, os, signal
from cubebake import errors

errors.stop_on_signals()
compare_type = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_int))

def compare(a, b):  # called from C, as numba's LLVM calls Python when it loads a cached kernel
    os.kill(os.getpid(), signal.SIGTERM)  # handled here, inside the callback
    total = 0
    for i in range(1000):
        total += i
    return a[0] - b[0]

values = (ctypes.c_int * 3)(3, 1, 2)
ctypes.CDLL(None).qsort(values, 3, ctypes.sizeof(ctypes.c_int), compare_type(compare))
print("stopped", errors.stop_requested())
"""


def test_a_stop_inside_a_callback_from_c_prints_no_traceback(monkeypatch):
    """A stop signal handled inside a callback from C raises where Python can only print the
    exception: after a stop request, such unraisable errors are not reported (the stop is
    recorded and ends the command); before one, they are."""
    done = subprocess.run([sys.executable, "-c", CALLBACK], capture_output=True, text=True, env=child_env(), timeout=60)
    assert done.stdout.strip() == f"stopped {int(signal.SIGTERM)}" and done.stderr == "", done.stderr
    from cubebake import errors

    monkeypatch.setattr(errors, "_stop_signal", None)  # restored after the test
    seen = []
    hook = errors._quiet_after_stop(seen.append)
    hook("before")
    errors.request_stop(signal.SIGTERM)
    hook("after")
    assert seen == ["before"]
