"""Batches on real Dask clusters (cubebake.cluster): a LocalCluster of 2 worker processes, and a
``dask scheduler`` with two ``dask worker`` processes on 127.0.0.1. Each runs the same manifest
through ``cubebake batch --scheduler`` and must write the bytes of a local serial run, report
included (but its timings); killing a worker process in the middle of a bake still completes the
batch with the same bytes and no staging folder left.

The runs share one working folder and one output folder (``out/``, removed between runs), so that
the paths in the sidecars and the report are spelled the same; the paths are relative, so the
workers bake in the client's working folder (cubebake.cluster.bake_on_worker).
"""

from __future__ import annotations

import dataclasses
import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from click.testing import CliRunner

import cubebake
from cubebake.cli import main
from tests.conftest import ROOT, SAMPLES
from tests.imagefiles import write_oiio

distributed = pytest.importorskip("distributed")  # the test extra installs it: CI never skips

MANIFEST = """\
[defaults]
size = 16
irradiance_size = 4

[[asset]]
input = "maps/sky.hdr"

[[asset]]
input = "maps/studio.exr"
formats = ["exr", "ktx2"]
encoding = "rgb9e5"

[[asset]]
input = "maps/faces.exr"

[[asset]]
input = "maps/noise_a.exr"

[[asset]]
input = "maps/noise_b.exr"
lobe = "blinn"

[[asset]]
input = "maps/sky_wide.hdr"
size = 64

[[asset]]
input = "maps/broken.hdr"
"""
"""Seven maps: six bake (one with a KTX2, one at 64 faces), one fails (not an image)."""

DASK_CONFIG = """\
distributed:
  nanny:
    pre-spawn-environ:
      MALLOC_TRIM_THRESHOLD_: null
"""
"""The Dask config docs/dask.md gives the workers (cubebake.cluster.TRIM_VARIABLE)."""

WORKER_WAIT = 60.0
"""Seconds to wait for the workers of the subprocess cluster to connect."""


@pytest.fixture(scope="module")
def batch_folder(tmp_path_factory):
    """A working folder with maps/ and manifest.toml (MANIFEST)."""
    folder = tmp_path_factory.mktemp("dask-batch")
    maps = folder / "maps"
    maps.mkdir()
    shutil.copy(SAMPLES / "sun_sky.hdr", maps / "sky.hdr")
    shutil.copy(SAMPLES / "sun_sky.hdr", maps / "sky_wide.hdr")
    shutil.copy(SAMPLES / "studio.exr", maps / "studio.exr")
    shutil.copy(SAMPLES / "labelled_faces.exr", maps / "faces.exr")
    rng = np.random.default_rng(20261223)
    for name in ("noise_a", "noise_b"):
        write_oiio(maps / f"{name}.exr", rng.uniform(0.0, 4.0, (16, 32, 3)).astype(np.float32))
    (maps / "broken.hdr").write_bytes(b"#?RADIANCE\nnot really\n")
    (folder / "manifest.toml").write_text(MANIFEST)
    return folder


def _batch(folder: pathlib.Path, *options: str, env: dict | None = None):
    """``cubebake batch manifest.toml -o out --report report.json OPTIONS`` run in ``folder``."""
    previous = os.getcwd()
    os.chdir(folder)
    try:
        return CliRunner().invoke(
            main, ["batch", "manifest.toml", "-o", "out", "--report", "report.json", "-q", *options], env=env
        )
    finally:
        os.chdir(previous)


def _outputs(folder: pathlib.Path) -> dict[str, bytes]:
    """Every file under ``folder/out`` (hidden ones too: a staging folder left behind shows), by path."""
    out = folder / "out"
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


def _report(folder: pathlib.Path) -> dict:
    report = json.loads((folder / "report.json").read_text())
    assert set(report["timings"]) == {a["id"] for a in report["assets"]}
    del report["timings"]
    return report


def _clear(folder: pathlib.Path) -> None:
    shutil.rmtree(folder / "out", ignore_errors=True)
    (folder / "report.json").unlink(missing_ok=True)


@pytest.fixture(scope="module")
def local_run(batch_folder):
    """The outputs and the report (without timings) of the serial run in this process."""
    _clear(batch_folder)
    result = _batch(batch_folder)
    assert result.exit_code == 1, result.output  # the broken map fails, the others bake
    outputs, report = _outputs(batch_folder), _report(batch_folder)
    assert report["summary"] == {"baked": 6, "failed": 1, "skipped": 0, "total": 7}
    assert any(name.endswith(".ktx2") for name in outputs) and "sky_wide/sky_wide.json" in outputs
    _clear(batch_folder)
    return outputs, report


def _assert_same_as_local(folder: pathlib.Path, result, local_run) -> None:
    outputs, report = local_run
    assert result.exit_code == 1, result.output
    errors = [line for line in result.stderr.splitlines() if line.startswith("cubebake: error:")]
    assert len(errors) == 1 and "maps/broken.hdr" in errors[0], result.stderr
    got = _outputs(folder)
    assert sorted(got) == sorted(outputs)  # no staging folder, nothing extra
    assert [name for name in got if got[name] != outputs[name]] == []
    assert _report(folder) == report


def _local_cluster(workers: int = 2):
    """A LocalCluster of single-threaded worker processes, started as cubebake's --dask-local does
    (without Dask's MALLOC_TRIM_THRESHOLD_: cubebake.cluster.TRIM_VARIABLE)."""
    import dask

    from cubebake.cluster import NO_TRIM

    with dask.config.set(NO_TRIM):
        return distributed.LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=":0"
        )


@pytest.mark.slow
def test_a_local_cluster_of_two_processes_writes_the_bytes_of_a_local_run(batch_folder, local_run):
    with _local_cluster() as cluster:
        with distributed.Client(cluster) as client:
            assert len(client.scheduler_info()["workers"]) == 2
            pids = set(client.run(os.getpid).values())
        assert os.getpid() not in pids and len(pids) == 2
        try:
            result = _batch(batch_folder, "--scheduler", cluster.scheduler_address)
            _assert_same_as_local(batch_folder, result, local_run)
        finally:
            _clear(batch_folder)
        with distributed.Client(cluster) as client:  # a cold host gets one warm-up, on one of its workers
            from cubebake.cluster import warm_up_workers, worker_facts

            facts = client.run(worker_facts)
            cold = {address: dataclasses.replace(fact, warm=False) for address, fact in facts.items()}
            assert warm_up_workers(client, cold) == sorted({fact.host for fact in facts.values()})


@pytest.mark.slow
def test_one_map_with_dask_local_is_the_bake_of_one_map(batch_folder):
    """``cubebake bake IN -o out --dask-local 1``: the one-map report (levels, SH) and the bytes of a
    local bake, the local cluster started and stopped by cubebake."""

    def bake(*options):
        _clear(batch_folder)
        previous = os.getcwd()
        os.chdir(batch_folder)
        try:
            result = CliRunner().invoke(
                main, ["bake", "maps/studio.exr", "-o", "out", "--size", "8", "--report", "report.json", *options]
            )
        finally:
            os.chdir(previous)
        assert result.exit_code == 0, result.output
        return result.stderr, _outputs(batch_folder), _report(batch_folder)

    try:
        local, on_dask = bake(), bake("--dask-local", "1")
    finally:
        _clear(batch_folder)
    assert on_dask[1] == local[1] and on_dask[2] == local[2]
    assert sorted(on_dask[1]) == ["studio.exr", "studio.json", "studio_irradiance.exr", "studio_irradiance_sh.exr"]
    table = [line for line in local[0].splitlines() if line.startswith("  ")]
    assert table and table == [line for line in on_dask[0].splitlines() if line.startswith("  ")]


# -- a dask scheduler and two dask workers, as processes ------------------------------------------------


class _Processes:
    """The scheduler and worker processes of a subprocess cluster, and its scheduler file."""

    def __init__(self, folder: pathlib.Path):
        self.folder = folder
        self.scheduler_file = folder / "scheduler.json"
        config = folder / "dask-config"  # what docs/dask.md tells a cluster's workers
        config.mkdir()
        (config / "cubebake.yaml").write_text(DASK_CONFIG)
        path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)
        self.env = dict(os.environ, PYTHONPATH=path, DASK_CONFIG=str(config))
        self.procs: list[subprocess.Popen] = []

    def start(self, name: str, *args: str) -> None:
        log = open(self.folder / f"{name}.log", "wb")  # the child keeps its own copy
        self.procs.append(
            subprocess.Popen(
                [sys.executable, "-m", "dask", *args],
                env=self.env,
                cwd=self.folder,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,  # its own process group: the nanny and its worker go together
            )
        )
        log.close()

    def address(self) -> str:
        deadline = time.monotonic() + WORKER_WAIT
        while not self.scheduler_file.is_file():
            assert self.procs[0].poll() is None, (self.folder / "scheduler.log").read_text()
            assert time.monotonic() < deadline, "the scheduler wrote no scheduler file"
            time.sleep(0.1)
        return json.loads(self.scheduler_file.read_text())["address"]

    def stop(self) -> None:
        for proc in reversed(self.procs):
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
        for proc in reversed(self.procs):
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


@pytest.fixture(scope="module")
def dask_processes(tmp_path_factory):
    """``dask scheduler`` on 127.0.0.1 (a free port) and two ``dask worker --nthreads 1`` processes
    (each with its nanny, which restarts a worker that dies), running this checkout's cubebake;
    always stopped at the end. Yields the _Processes once both workers are connected."""
    cluster = _Processes(tmp_path_factory.mktemp("dask-processes"))
    try:
        cluster.start(
            "scheduler",
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            str(cluster.scheduler_file),
        )
        address = cluster.address()
        for k in range(2):
            cluster.start(
                f"worker{k}",
                "worker",
                address,
                "--nthreads",
                "1",
                "--host",
                "127.0.0.1",
                "--no-dashboard",
                "--name",
                f"worker{k}",
                "--local-directory",
                str(cluster.folder / f"worker{k}"),
                "--death-timeout",
                "60",  # a worker whose scheduler is gone ends by itself
            )
        with distributed.Client(address, timeout=WORKER_WAIT) as client:
            client.wait_for_workers(2, timeout=WORKER_WAIT)
        yield cluster
    finally:
        cluster.stop()


@pytest.mark.slow
def test_dask_scheduler_and_two_workers_write_the_bytes_of_a_local_run(batch_folder, local_run, dask_processes):
    try:
        result = _batch(batch_folder, "--scheduler", dask_processes.address())
        _assert_same_as_local(batch_folder, result, local_run)
    finally:
        _clear(batch_folder)


def _kill_a_baking_worker(out: pathlib.Path, killed: list, stop: threading.Event) -> None:
    """Watch ``out`` for a staging folder's owner record (cubebake.io.staging) and SIGKILL the
    process it names, once: a worker in the middle of a bake."""
    while not stop.is_set():
        for owner in out.glob("*/.*.cubebake-tmp/.owner"):
            try:
                pid = int(owner.read_text().split()[0])
            except (OSError, ValueError, IndexError):
                continue  # just renamed into place, or removed
            if pid == os.getpid():
                continue
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                continue  # that bake ended a moment ago
            killed.append((pid, owner.parent.parent.name))
            return
        time.sleep(0.002)


@pytest.mark.slow
def test_a_worker_killed_in_the_middle_of_a_bake_does_not_change_the_batch(batch_folder, local_run, dask_processes):
    from cubebake.cluster import worker_facts

    with distributed.Client(dask_processes.address(), timeout=WORKER_WAIT) as client:
        client.wait_for_workers(2, timeout=WORKER_WAIT)
        worker_pids = set(client.run(os.getpid).values())
        facts = client.run(worker_facts)
    assert [fact.trim for fact in facts.values()] == [None, None]  # the workers run as docs/dask.md says: fast
    killed: list = []
    stop = threading.Event()
    (batch_folder / "out").mkdir()
    killer = threading.Thread(target=_kill_a_baking_worker, args=(batch_folder / "out", killed, stop), daemon=True)
    killer.start()
    try:
        result = _batch(batch_folder, "--scheduler-file", str(dask_processes.scheduler_file))
        stop.set()
        killer.join()
        assert killed and killed[0][0] in worker_pids, (killed, worker_pids)
        _assert_same_as_local(batch_folder, result, local_run)  # also: the dead bake's staging folder is gone
    finally:
        stop.set()
        _clear(batch_folder)


# -- the parts that need no cluster --------------------------------------------------------------------


def test_the_scheduler_comes_from_one_option_or_the_environment():
    from cubebake.cluster import SCHEDULER_ENV, Scheduler, scheduler_from_options

    assert scheduler_from_options(environ={}) is None
    assert scheduler_from_options(environ={SCHEDULER_ENV: " "}) is None
    assert scheduler_from_options(environ={SCHEDULER_ENV: "tcp://10.0.0.1:8786"}) == Scheduler(
        address="tcp://10.0.0.1:8786"
    )
    given = scheduler_from_options("tcp://h:1", environ={SCHEDULER_ENV: "tcp://other:2"})
    assert given == Scheduler(address="tcp://h:1")  # an option wins over the variable
    assert scheduler_from_options(local_workers=2, environ={SCHEDULER_ENV: "tcp://other:2"}).local_workers == 2
    assert scheduler_from_options(scheduler_file=pathlib.Path("s.json")).scheduler_file == "s.json"
    for bad in ({"address": "tcp://h:1", "local_workers": 2}, {"local_workers": 0}, {"local_workers": True}):
        with pytest.raises(cubebake.SettingsError):
            scheduler_from_options(**bad)


def test_the_cli_refuses_bad_cluster_options_before_anything_bakes(tmp_path):
    args = ["bake", str(SAMPLES / "studio.exr"), "-o", str(tmp_path / "out"), "--size", "4"]
    both = CliRunner().invoke(main, [*args, "--dask-local", "2", "--scheduler", "tcp://127.0.0.1:1"])
    assert both.exit_code == 2 and "give one of --scheduler, --scheduler-file and --dask-local" in both.stderr
    jobs = CliRunner().invoke(main, [*args, "--jobs", "2", "--scheduler", "tcp://127.0.0.1:1"])
    assert jobs.exit_code == 2 and "--jobs and a Dask scheduler were both given" in jobs.stderr
    missing = CliRunner().invoke(main, [*args, "--scheduler-file", str(tmp_path / "none.json")])
    assert missing.exit_code == 1 and "no such scheduler file" in missing.stderr
    assert not (tmp_path / "out").exists()


def test_importing_cubebake_imports_no_dask():
    code = (
        "import sys, cubebake, cubebake.cli, cubebake.batch, cubebake.cluster; "
        "from cubebake.cluster import scheduler_from_options; scheduler_from_options(local_workers=2); "
        "loaded = [m for m in ('distributed', 'dask') if m in sys.modules]; assert not loaded, loaded"
    )
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr


def test_kernel_threads_share_the_processors_among_the_worker_processes_on_them():
    from cubebake.cluster import WorkerFacts, threads_per_cpu_set

    def fact(cpus, cores):
        return WorkerFacts("h", 1, cpus, cores, "0", "s", "p", {}, True)

    facts = {"a1": fact("a", 2), "a2": fact("a", 2), "b1": fact("b", 16), "b2": fact("b2", 8)}
    facts.update({f"c{k}": fact("c", 3) for k in range(5)})
    assert threads_per_cpu_set(facts) == {"a": 1, "b": 16, "b2": 8, "c": 1}


def test_a_worker_without_the_clients_sources_or_folder_fails_the_task_alone(tmp_path):
    from cubebake.batch import BakeTask, failed_result
    from cubebake.cluster import bake_on_worker, cpu_set, source_digest

    task = BakeTask(input="maps/sky.hdr", output_dir="out", name="sky", settings=cubebake.BakeSettings(size=4))
    ran = []

    def run(t):
        ran.append((t, os.getcwd()))
        return "baked"

    other = bake_on_worker(run, failed_result, task, "another digest", {}, str(tmp_path))
    assert other.status == "failed" and "runs other cubebake sources" in other.error and not ran
    gone = bake_on_worker(run, failed_result, task, source_digest(), {}, str(tmp_path / "not-here"))
    assert gone.status == "failed" and "does not exist on the Dask worker" in gone.error and not ran
    here = os.getcwd()
    assert bake_on_worker(run, failed_result, task, source_digest(), {cpu_set(): 3}, str(tmp_path)) == "baked"
    assert os.getcwd() == here  # back where it was
    assert ran[0][1] == str(tmp_path) and ran[0][0].settings.threads == 3  # in the client's folder, the host's threads


def test_a_client_that_is_not_a_dask_client_is_refused(tmp_path):
    with pytest.raises(cubebake.SettingsError, match="distributed.Client"):
        cubebake.bake_many([str(SAMPLES / "studio.exr")], tmp_path, client="tcp://127.0.0.1:8786")


def _die_on_sky(task):
    """A run_task that kills its worker process when it bakes the map named sky (a crash)."""
    from cubebake.batch import run_task

    if task.name == "sky":
        os._exit(70)
    return run_task(task)


@pytest.mark.slow
def test_a_map_whose_workers_keep_dying_fails_alone(batch_folder, tmp_path):
    import dask

    from cubebake.batch import failed_result, plan
    from cubebake.cluster import run_on_client

    maps = batch_folder / "maps"
    tasks = plan([maps / "sky.hdr", maps / "studio.exr"], tmp_path / "out", cubebake.BakeSettings(size=8))
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), _local_cluster() as cluster:
        with distributed.Client(cluster) as client:
            sky, studio = run_on_client(tasks, client, run=_die_on_sky, failed=failed_result)
    assert (
        sky.status == "failed" and "every Dask worker that baked it died" in sky.error and "KilledWorker" in sky.error
    )
    assert studio.status == "baked"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["studio"]  # nothing of sky, no staging


def test_workers_that_trim_memory_are_reported():
    from cubebake.cluster import SlowWorkerWarning, WorkerFacts, _warn_if_trimming

    def fact(trim):
        return WorkerFacts("h", 1, "c", 2, "0", "s", "p", {}, True, trim)

    _warn_if_trimming({"a": fact(None), "b": fact(None)})  # nothing to say
    with pytest.warns(SlowWorkerWarning, match="1 of the 2 Dask workers run with MALLOC_TRIM_THRESHOLD_=65536"):
        _warn_if_trimming({"a": fact(None), "b": fact("65536")})


def test_workers_with_other_sources_or_versions_are_refused_before_anything_runs():
    from cubebake.cluster import ClusterError, WorkerFacts, _facts, source_digest, stack_versions

    class Client:  # what _facts asks of a distributed.Client
        def __init__(self, facts):
            self.facts = facts

        def run(self, function, *args):
            return self.facts

    def fact(sources=None, **stack):
        return WorkerFacts("h", 1, "c", 2, "0", sources or source_digest(), "p", {**stack_versions(), **stack}, True)

    good = {"tcp://a:1": fact()}
    assert _facts(Client(good), False) == good
    with pytest.raises(ClusterError, match="tcp://b:2 on h runs cubebake 0 from p, whose sources differ"):
        _facts(Client({**good, "tcp://b:2": fact(sources="other")}), False)
    with pytest.raises(ClusterError, match="runs numba 0.1 .here"):
        _facts(Client({"tcp://b:2": fact(numba="0.1")}), False)
