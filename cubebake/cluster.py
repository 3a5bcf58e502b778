"""Batches on a Dask distributed cluster: each map of a batch is one task that a worker bakes with
:func:`cubebake.batch.run_task`, reading its input and writing its outputs through paths every
worker sees (a shared file system). The optional dependency ``distributed`` (``cubebake[dask]``)
is imported only here, and only once a scheduler is asked for (:func:`connect`).

Where the tasks run (:class:`Scheduler`, from the command line's options or the environment):
an existing scheduler's address (``--scheduler tcp://HOST:PORT``, or ``DASK_SCHEDULER_ADDRESS``,
Dask's own variable), its scheduler file (``--scheduler-file PATH``, what ``dask scheduler
--scheduler-file`` and dask-jobqueue write), or a local cluster of N single-threaded worker
processes that cubebake starts and stops (``--dask-local N``).

What :func:`run_on_client` does, in order:

1. Asks every connected worker (``Client.run``, a quick call) for its host, pid, processors,
   cubebake version, a digest of cubebake's sources, the versions of numba, llvmlite, numpy and
   OpenImageIO, and whether the kernels are warm there (:func:`cubebake.warmup.is_warm`). A
   worker with other sources or versions could write other bytes: the batch is refused before
   anything runs (:class:`ClusterError`).
2. Warms the kernels up on one worker of each host where they are cold (a task pinned to it), so
   that two worker processes of one host never both compile them (a cold compile is about a
   minute on 2 cores), and every bake loads them from numba's cache, as a local bake does (that
   is what makes the first bake's bytes those of the later ones: cubebake.warmup).
3. Submits one task per map, keyed by the batch and the task's index (a unique key: the scheduler
   never confuses two batches, and a task it reruns after a worker died is the same task), with
   ``retries``. A worker that dies mid-task (killed, out of memory, its host gone) is noticed by
   the scheduler, which reruns the task on another worker, up to Dask's
   ``distributed.scheduler.allowed-failures`` (3) deaths; after that the map is a failed result
   and the others finish. A rerun is safe because a bake publishes atomically: the dead bake's
   files sit in its staging folder, which the rerun removes (its ``.owner`` lock died with the
   process: cubebake.io.staging), and nothing of it reached the output folder, or, if it died
   between two renames, the rerun's publish replaces the whole bake.
4. Gathers the results in task order (``on_result`` sees them in finishing order), so that the
   report does not depend on which worker was faster.

On the worker, a bake runs with ``settings.threads`` kernel threads when the batch sets it, else
with its processors divided by the number of worker processes that share them (measured in step
1: :func:`threads_per_cpu_set`), and one bake at a time per worker process (a lock: ``run_task``
records warnings through Python's process-wide warnings state, and a relative path needs the
client's working folder, which is process-wide too). Start workers with ``--nthreads 1``: more threads per worker process
add nothing. A task whose paths are relative is baked in the client's working folder, which must
exist at the same path on the worker (the sidecar records the paths as given, as a local run
does); absolute paths need nothing of the sort.

The outputs and the report are the same bytes as a local run's: a bake's bytes depend on neither
the thread count nor the process (docs/cli.md), provided the worker's host compiles for the same
CPU as the local run's (numba compiles for the host it runs on). The command line asks numba for
512-bit vectors on AVX-512 hosts (cubebake.kernels.prefer_wide_vectors); a client that did so
(:func:`prefers_wide_vectors`) has every worker make the same choice before it loads a kernel.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import os
import pathlib
import socket
import threading
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence

from .errors import CubebakeError, CubebakeWarning, SettingsError
from .machine import cores

SCHEDULER_ENV = "DASK_SCHEDULER_ADDRESS"
"""The environment variable Dask reads a scheduler's address from (used when no option is given)."""

CONNECT_TIMEOUT = 10.0
"""Seconds to wait for the scheduler to answer."""

WORKER_TIMEOUT = 120.0
"""Seconds to wait for a first worker at a scheduler that has none (a job queue may start them late)."""

RETRIES = 2
"""Reruns of a task whose function raised on the worker (a worker's death is Dask's
allowed-failures, not a retry)."""

TASK_PREFIX = "cubebake-bake"
"""Prefix of the tasks' keys, as the Dask dashboard shows them."""

TRIM_VARIABLE = "MALLOC_TRIM_THRESHOLD_"
"""glibc's variable that Dask's nanny sets to 65536 in the worker processes it starts
(``distributed.nanny.pre-spawn-environ``). Setting it turns off glibc's adjustment of its
mmap threshold: every large array of a bake is then a fresh mmap, its pages faulted in and
zeroed again (5 to 7 times the page faults, 15 to 20% more CPU time: docs/dask.md). ``--dask-local`` starts its workers
without it; workers started with it are reported (:class:`SlowWorkerWarning`)."""

NO_TRIM = {f"distributed.nanny.pre-spawn-environ.{TRIM_VARIABLE}": None}
"""The Dask config that makes a nanny start its worker without TRIM_VARIABLE (None unsets it)."""


class SlowWorkerWarning(CubebakeWarning):
    """Workers run with a setting that makes bakes slower (TRIM_VARIABLE)."""


class ClusterError(CubebakeError):
    """The Dask cluster cannot run the batch: the scheduler is unreachable, has no worker, or its
    workers run other cubebake sources; or ``distributed`` is not installed."""

    exit_code = 1


@dataclasses.dataclass(frozen=True)
class Scheduler:
    """Where a batch's tasks run; exactly one field is set.

    address : a running scheduler's address (``tcp://HOST:PORT``).
    scheduler_file : the JSON file a running scheduler wrote its address into.
    local_workers : start a local cluster of this many worker processes (1 thread each), and stop
        it when the batch ends.
    """

    address: str | None = None
    scheduler_file: str | None = None
    local_workers: int | None = None

    def __post_init__(self):
        given = [v for v in (self.address, self.scheduler_file, self.local_workers) if v is not None]
        if len(given) != 1:
            raise SettingsError("give one of --scheduler, --scheduler-file and --dask-local", fix="drop the others")
        if self.local_workers is not None and (
            isinstance(self.local_workers, bool) or not isinstance(self.local_workers, int) or self.local_workers < 1
        ):
            raise SettingsError(
                f"--dask-local must be a positive whole number of worker processes, got {self.local_workers!r}",
                fix="pass --dask-local 2, for instance",
            )
        if self.address is not None and not self.address.strip():
            raise SettingsError("--scheduler is empty", fix="pass the scheduler's address, tcp://HOST:PORT")

    def describe(self) -> str:
        """A few words for messages: where the batch runs."""
        if self.address is not None:
            return f"the Dask scheduler at {self.address}"
        if self.scheduler_file is not None:
            return f"the Dask scheduler of {self.scheduler_file}"
        return f"a local Dask cluster of {self.local_workers} worker process{'es' if self.local_workers > 1 else ''}"


def scheduler_from_options(
    address: str | None = None,
    scheduler_file: str | os.PathLike | None = None,
    local_workers: int | None = None,
    environ: Mapping[str, str] | None = None,
) -> Scheduler | None:
    """The :class:`Scheduler` the options ask for; without any, the address in DASK_SCHEDULER_ADDRESS
    (``environ``, default os.environ) when it is set and not empty; else None (bake locally).
    SettingsError when more than one option is given. Imports nothing of Dask."""
    scheduler_file = None if scheduler_file is None else os.fspath(scheduler_file)
    if address is None and scheduler_file is None and local_workers is None:
        from_env = (os.environ if environ is None else environ).get(SCHEDULER_ENV, "").strip()
        return Scheduler(address=from_env) if from_env else None
    return Scheduler(address=address, scheduler_file=scheduler_file, local_workers=local_workers)


def refuse_jobs(jobs) -> None:
    """SettingsError unless ``jobs`` is 1: on a cluster its workers decide how many maps bake at once."""
    if jobs != 1:
        raise SettingsError(
            "--jobs and a Dask scheduler were both given", fix="drop --jobs: the cluster's workers decide"
        )


def _distributed():
    try:
        import distributed
    except ImportError:
        raise ClusterError(
            "running on a Dask cluster needs the optional dependency 'distributed', which is not installed",
            fix="pip install 'cubebake[dask]' (on the client and on every worker)",
        ) from None
    return distributed


@contextlib.contextmanager
def connect(scheduler: Scheduler, *, worker_timeout: float = WORKER_TIMEOUT) -> Iterator[object]:
    """A ``distributed.Client`` of ``scheduler``, once at least one worker is connected; closed (and
    a local cluster stopped) when the block ends. ClusterError when the scheduler cannot be
    reached or no worker comes within ``worker_timeout`` seconds."""
    distributed = _distributed()
    cluster = client = None
    try:
        if scheduler.local_workers is not None:
            import logging

            import dask

            # NO_TRIM: read when each nanny is made (TRIM_VARIABLE)
            with dask.config.set(NO_TRIM), _workers_ignore_ctrl_c():
                cluster = distributed.LocalCluster(
                    n_workers=scheduler.local_workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=":0",
                    silence_logs=logging.CRITICAL,  # a worker ended by close() logs errors; results say what failed
                )
            client = distributed.Client(cluster)
        else:
            client = _client(distributed, scheduler)
        try:
            client.wait_for_workers(1, timeout=worker_timeout)
        except (TimeoutError, distributed.TimeoutError):
            raise ClusterError(
                f"no worker connected to {scheduler.describe()} within {worker_timeout:.0f} s",
                fix=f"start workers with 'dask worker {scheduler.address or '--scheduler-file ' + str(scheduler.scheduler_file)} "
                "--nthreads 1' on hosts that see the inputs and the output folder",
            ) from None
        yield client
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


@contextlib.contextmanager
def _workers_ignore_ctrl_c():
    """Start the local cluster's worker processes with SIGINT ignored (they keep that through
    exec): Ctrl-C in a terminal reaches every process of its group, and the client alone should
    stop (it closes the cluster, which ends the workers) instead of each worker printing its
    traceback. Only in the main thread, the one where signal handlers can be set; a worker that
    the cluster restarts later does not ignore it."""
    import signal

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _client(distributed, scheduler: Scheduler):
    """A client of a running scheduler (an address or a scheduler file)."""
    if scheduler.scheduler_file is not None:
        path = pathlib.Path(scheduler.scheduler_file)
        if not path.is_file():
            raise ClusterError(
                "no such scheduler file",
                path=path,
                fix="start the scheduler with 'dask scheduler --scheduler-file PATH', or pass the path it wrote",
            )
        where = {"scheduler_file": str(path)}
    else:
        where = {"address": scheduler.address}
    try:
        return distributed.Client(**where, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except (OSError, TimeoutError) as err:
        raise ClusterError(
            f"cannot reach {scheduler.describe()} within {CONNECT_TIMEOUT:.0f} s ({' '.join(str(err).split())})",
            fix="check the address and that 'dask scheduler' is running there",
        ) from None
    except ValueError as err:  # a malformed address or scheduler file
        raise ClusterError(
            f"{scheduler.describe()} is not a scheduler address cubebake can use ({' '.join(str(err).split())})",
            fix="pass tcp://HOST:PORT",
        ) from None


# -- what the worker runs ----------------------------------------------------------------------------


@functools.cache
def source_digest() -> str:
    """sha256 of cubebake's Python sources (each file's path in the package and its bytes): two
    processes with the same digest run the same cubebake."""
    root = pathlib.Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        if "__pycache__" in path.parts:
            continue
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()


STACK = ("numba", "llvmlite", "numpy", "OpenImageIO")
"""The libraries whose versions decide a bake's bytes besides cubebake's own sources."""


@functools.cache
def stack_versions() -> dict[str, str]:
    """Python's version and those of STACK (from their metadata: nothing is imported)."""
    import importlib.metadata
    import platform

    versions = {"python": platform.python_version()}
    for name in STACK:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = "absent"
    return versions


def cpu_set() -> str:
    """The host and the processors this process may run on, as one key: worker processes with the
    same key share those processors (two Slurm jobs on one node have keys of their own)."""
    try:
        cpus = ",".join(str(c) for c in sorted(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        cpus = f"0-{(os.cpu_count() or 1) - 1}"
    return f"{socket.gethostname()}:{hashlib.sha256(cpus.encode()).hexdigest()[:12]}"


@dataclasses.dataclass(frozen=True)
class WorkerFacts:
    """What a worker process says of itself (:func:`worker_facts`): its host, pid, processors
    (:func:`cpu_set` and how many), cubebake version, source digest and folder, the versions of
    the libraries that decide the bytes (:func:`stack_versions`), whether the kernels are warm,
    and its TRIM_VARIABLE."""

    host: str
    pid: int
    cpus: str
    cores: int
    version: str
    sources: str
    package: str
    stack: dict
    warm: bool
    trim: str | None = None


def prefers_wide_vectors() -> bool:
    """Whether this process asked numba for 512-bit vectors (cubebake.kernels.prefer_wide_vectors
    marks NUMBA_CPU_FEATURES so)."""
    return os.environ.get("NUMBA_CPU_FEATURES", "").endswith(",-prefer-256-bit")


def _match_vectors(wide: bool) -> None:
    """On a worker: the client's vector-width choice, before any kernel is loaded (a no-op once
    made, and on hosts without AVX-512)."""
    if wide:
        from .kernels import prefer_wide_vectors

        prefer_wide_vectors()


def worker_facts(wide: bool = False) -> WorkerFacts:
    """Run on a worker: its host, pid, cores, cubebake version, source digest and folder, and
    whether the kernels are warm there (for the vector width ``wide``)."""
    from . import __version__
    from .warmup import is_warm

    _match_vectors(wide)
    return WorkerFacts(
        host=socket.gethostname(),
        pid=os.getpid(),
        cpus=cpu_set(),
        cores=cores(),
        version=__version__,
        sources=source_digest(),
        package=str(pathlib.Path(__file__).resolve().parent),
        stack=stack_versions(),
        warm=is_warm(),
        trim=os.environ.get(TRIM_VARIABLE),
    )


def warm_worker(wide: bool = False) -> bool:
    """Run as a task on one worker of a host: warm the kernels up there (every core), unless they
    are warm already; True when it compiled."""
    from .warmup import ensure_warm

    _match_vectors(wide)
    return ensure_warm(cores(), lambda line: None) is not None


_ONE_BAKE = threading.Lock()
"""One bake at a time in a worker process (module docstring)."""


def _relative(task) -> bool:
    return not (os.path.isabs(task.input) and os.path.isabs(task.output_dir))


def bake_on_worker(
    run: Callable,
    failed: Callable,
    task,
    sources: str,
    threads: Mapping[str, int],
    cwd: str,
    wide: bool = False,
):
    """Run on a worker: ``run(task)`` (cubebake.batch.run_task), with the kernel threads of this
    process's processors (``threads``, by :func:`cpu_set`; all of them for a worker that joined
    later) unless the task sets them, in the client's working folder ``cwd`` when its paths are relative. A worker
    whose cubebake sources are not ``sources``, or that has no ``cwd``, returns
    ``failed(task, error)`` (cubebake.batch.failed_result)."""
    _match_vectors(wide)
    host = socket.gethostname()
    if source_digest() != sources:
        return failed(
            task,
            f"the Dask worker on {host} (pid {os.getpid()}) runs other cubebake sources than the client "
            f"({pathlib.Path(__file__).resolve().parent}); install the same cubebake on every worker",
        )
    if task.settings.threads is None:
        count = threads.get(cpu_set()) or cores()
        task = dataclasses.replace(task, settings=task.settings.replace(threads=count))
    with _ONE_BAKE:
        if not _relative(task):
            return run(task)
        previous = os.getcwd()
        try:
            os.chdir(cwd)
        except OSError:
            return failed(
                task,
                f"{task.input}: the client's working folder {cwd} does not exist on the Dask worker's host "
                f"{host}, and the paths are relative to it; pass absolute paths on storage every worker sees",
            )
        try:
            return run(task)
        finally:
            os.chdir(previous)


# -- what the client runs ----------------------------------------------------------------------------


def _facts(client, wide: bool) -> dict[str, WorkerFacts]:
    """{worker address: WorkerFacts} of every connected worker; ClusterError when a worker cannot
    import cubebake, or runs other sources or other versions of STACK than this process."""
    try:
        facts = client.run(worker_facts, wide)
    except (ImportError, AttributeError) as err:  # the worker cannot unpickle cubebake.cluster.worker_facts
        raise ClusterError(
            f"the Dask workers cannot import cubebake ({' '.join(str(err).split())})",
            fix="install cubebake (pip install 'cubebake[dask]') in every worker's environment",
        ) from None
    mine = source_digest()
    for address, fact in sorted(facts.items()):
        if fact.sources != mine:
            from . import __version__

            raise ClusterError(
                f"the Dask worker {address} on {fact.host} runs cubebake {fact.version} from {fact.package}, "
                f"whose sources differ from this process's (cubebake {__version__} from "
                f"{pathlib.Path(__file__).resolve().parent}), so its bytes could differ",
                fix="install the same cubebake on the client and every worker",
            )
        differ = [f"{k} {fact.stack.get(k)} (here {v})" for k, v in stack_versions().items() if fact.stack.get(k) != v]
        if differ:
            raise ClusterError(
                f"the Dask worker {address} on {fact.host} runs {', '.join(differ)}, so its bytes could differ "
                "from a local run's",
                fix="install the same versions on the client and every worker (pip install -c constraints.txt)",
            )
    return facts


def _warn_if_trimming(facts: Mapping[str, WorkerFacts]) -> None:
    trimming = sorted(address for address, fact in facts.items() if fact.trim)
    if not trimming:
        return
    import warnings

    warnings.warn(
        f"{len(trimming)} of the {len(facts)} Dask workers run with {TRIM_VARIABLE}="
        f"{facts[trimming[0]].trim} (Dask's nanny sets it), which costs a bake 15 to 20% more CPU time in page faults; give "
        f"'dask worker' a Dask config with distributed.nanny.pre-spawn-environ.{TRIM_VARIABLE}: null "
        "(docs/dask.md)",
        SlowWorkerWarning,
        stacklevel=3,
    )


def threads_per_cpu_set(facts: Mapping[str, WorkerFacts]) -> dict[str, int]:
    """Kernel threads of a bake, by :func:`cpu_set`: the processors over the worker processes
    that share them, at least 1 (a LocalCluster of 2 on 2 cores: 1 each; one worker per Slurm
    job of 8 CPUs: 8)."""
    processes: dict[str, int] = {}
    count: dict[str, int] = {}
    for fact in facts.values():
        processes[fact.cpus] = processes.get(fact.cpus, 0) + 1
        count[fact.cpus] = fact.cores
    return {cpus: max(1, count[cpus] // n) for cpus, n in processes.items()}


def warm_up_workers(client, facts: Mapping[str, WorkerFacts], wide: bool = False) -> list[str]:
    """Warm the kernels up on one worker of each host where they are cold, and wait; returns those
    hosts. A warm-up that fails (its worker died) is left to the bakes (each warms up when it
    must)."""
    cold: dict[str, str] = {}
    for address, fact in sorted(facts.items()):
        if not fact.warm:
            cold.setdefault(fact.host, address)
    futures = [
        client.submit(
            warm_worker, wide, key=f"cubebake-warmup-{host}-{uuid.uuid4().hex[:8]}", workers=[address], pure=False
        )
        for host, address in sorted(cold.items())
    ]
    for future in futures:
        with contextlib.suppress(Exception):
            future.result()
    return sorted(cold)


def run_on_client(
    tasks: Sequence,
    client,
    *,
    run: Callable,
    failed: Callable,
    on_result: Callable[[object], None] | None = None,
    retries: int = RETRIES,
) -> list:
    """Run every :class:`~cubebake.batch.BakeTask` on the workers of ``client`` (a
    ``distributed.Client``) with ``run`` (cubebake.batch.run_task: passed in, as cubebake.batch
    calls this); their :class:`~cubebake.batch.AssetResult` in task order (module docstring).
    ``on_result`` is called here with each result as it arrives. A task whose workers kept dying
    is ``failed(task, error)``; ClusterError before anything runs when the workers cannot run
    cubebake's tasks."""
    distributed = _distributed()
    if not isinstance(client, distributed.Client):
        raise SettingsError(
            f"client must be a distributed.Client, got {type(client).__name__}",
            fix="pass client=distributed.Client(ADDRESS), or client=None to bake here",
        )
    report = on_result or (lambda result: None)
    if not tasks:
        return []
    wide = prefers_wide_vectors()
    facts = _facts(client, wide)
    _warn_if_trimming(facts)
    warm_up_workers(client, facts, wide)
    threads = threads_per_cpu_set(facts)
    batch = uuid.uuid4().hex[:8]
    sources, cwd = source_digest(), os.getcwd()
    futures = {}
    for index, task in enumerate(tasks):
        future = client.submit(
            bake_on_worker,
            run,
            failed,
            task,
            sources,
            threads,
            cwd,
            wide,
            key=f"{TASK_PREFIX}-{batch}-{index:05d}-{task.name}",
            retries=retries,
            pure=False,
        )
        futures[future] = index
    results: list = [None] * len(tasks)
    try:
        for future in distributed.as_completed(list(futures), loop=client.loop):
            index = futures[future]
            try:
                result = future.result()
            except Exception as err:  # KilledWorker (its workers kept dying), or an error of Dask's
                result = failed(tasks[index], _lost(tasks[index], err))
            results[index] = result
            report(result)
    except BaseException:  # interrupted (or on_result failed): the maps not started never start
        client.cancel(list(futures))
        raise
    return results


def _lost(task, err: BaseException) -> str:
    """The error of a task that the cluster could not run to its end."""
    text = " ".join(f"{type(err).__name__}: {err}".split())
    if type(err).__name__ == "KilledWorker":
        return (
            f"{task.input}: every Dask worker that baked it died ({text}); its output folder holds the previous "
            "bake; look in the workers' logs (out of memory?), or bake it alone with --max-memory"
        )
    return f"{task.input}: the Dask cluster could not run its bake ({text})"
