"""Batches: many bakes in one run, planned before anything runs, each bake isolated from the others.

Two steps, so that any executor can run the second:

1. Planning: inputs (or a manifest, :mod:`cubebake.manifest`) -> a list of frozen, picklable
   :class:`BakeTask` with resolved paths and settings. Every check that can fail before a pixel is
   read happens here, for the whole batch: settings, two tasks writing the same outputs, an output
   folder outside its root (:func:`check_inside`). A planning error is a
   :class:`~cubebake.errors.SettingsError` and nothing has run.
2. Running: :func:`run_task` bakes one task and returns an :class:`AssetResult`; it never raises
   for a bad input or a failed write (the result says ``failed`` with the one-line error), so one
   broken map does not stop the others. Only an interrupt (:class:`~cubebake.errors.Interrupted`,
   KeyboardInterrupt) leaves it. :func:`run_tasks` runs a list serially or on a local process pool
   and returns the results in task order.

Executors. ``jobs=1`` bakes in the calling process (the kernels load once for the whole batch);
``jobs=N`` starts N worker processes (forkserver where the platform has it, else spawn: never a
plain fork of a process that may hold numba's threads), each baking whole maps with
``settings.threads`` kernel threads; when that is None it is set to cores // N for each task, so
that jobs x threads = cores. Output bytes do not depend on either (docs/cli.md), so a parallel
batch writes what a serial one writes. ``client``, a ``distributed.Client``, runs the tasks on
a Dask cluster instead (:mod:`cubebake.cluster`).
"""

from __future__ import annotations

import os
import pathlib
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace

from .errors import (
    CubebakeError,
    Interrupted,
    SettingsError,
    exit_now,
    reported_warnings,
    stop_on_signals,
    stop_requested,
)
from .machine import cores
from .settings import OUTPUT_LAYOUTS, BakeSettings

STATUSES = ("baked", "skipped", "failed")
"""What became of a task: baked (new outputs in place), skipped (up to date, see
:mod:`cubebake.incremental`), failed (nothing changed in its output folder; ``error`` says why)."""


@dataclass(frozen=True)
class BakeTask:
    """One bake of a batch, resolved: nothing in it depends on the working folder or a config file.

    input : the input path (a ``{face}`` pattern for six face files), as the run spells it (a
        manifest's paths joined to the manifest's folder); the sidecar records it.
    output_dir : the folder the outputs go into.
    name : the stem of the outputs (``<name>.exr``, ``<name>.json``, ...: pipeline.output_name).
    settings : the bake's settings, final.
    force : bake even when the outputs are up to date (:mod:`cubebake.incremental`).
    level_means : also report each level's solid-angle-weighted mean luminance (the single-map
        command line's table); costs a pass over the chain.
    """

    input: str
    output_dir: str
    name: str
    settings: BakeSettings
    force: bool = False
    level_means: bool = False


@dataclass(frozen=True)
class AssetResult:
    """What became of one :class:`BakeTask`.

    status : one of STATUSES; error : the one-line error of a failed task (None otherwise), and
        exit_code its exit code (0 when it did not fail; 1 bad input or failed write, 2 bad
        settings).
    outputs : (path, sha256) of every output file, sidecar last (the files in place for a
        skipped task); empty for a failed one.
    input_files : the files the bake reads (six for a ``{face}`` pattern).
    warnings : cubebake's warnings for this asset, one line each.
    timings : wall seconds per stage (pipeline.STAGES, ``check`` for the up-to-date check, and
        ``total``); they vary from run to run, unlike everything else here.
    sidecar : the sidecar dictionary (baked or skipped), or None.
    level_means : per level mean luminance when the task asked for it, else None.
    """

    input: str
    output_dir: str
    name: str
    status: str
    error: str | None = None
    exit_code: int = 0
    outputs: tuple[tuple[str, str], ...] = ()
    input_files: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    timings: dict = field(default_factory=dict, compare=False)
    sidecar: dict | None = field(default=None, compare=False, repr=False)
    level_means: tuple[float, ...] | None = None


def check_inside(root: str | os.PathLike, folder: str | os.PathLike, where: str) -> None:
    """SettingsError unless ``folder`` (a path relative to ``root``) stays inside ``root``: not
    absolute, no ``..`` part, and no symbolic link on the way that leads outside (the existing
    part of the path is resolved). ``where`` says what asked for the folder (a manifest entry)."""
    text = os.fspath(folder)
    parts = pathlib.PurePath(text).parts
    fix = "give an output sub-folder inside the output root, such as '{name}' or '{name}/{size}'"
    if os.path.isabs(text) or pathlib.PurePosixPath(text).is_absolute() or pathlib.PureWindowsPath(text).drive:
        raise SettingsError(f"{where}: the output folder {text!r} is absolute", fix=fix)
    if ".." in parts or ".." in pathlib.PureWindowsPath(text).parts:
        raise SettingsError(f"{where}: the output folder {text!r} leaves the output root with '..'", fix=fix)
    real_root = os.path.realpath(root)
    real = os.path.realpath(os.path.join(root, text))
    if os.path.commonpath([real_root, real]) != real_root:
        raise SettingsError(
            f"{where}: the output folder {text!r} leads outside the output root {os.fspath(root)!r} "
            f"through a symbolic link (to {real})",
            fix="remove the link, or give another output sub-folder",
        )


def check_collisions(tasks: Sequence[BakeTask]) -> None:
    """SettingsError when two tasks would write the same outputs (the same name in the same
    folder, compared as a case-insensitive file system would)."""
    seen: dict[tuple[str, str], BakeTask] = {}
    for task in tasks:
        key = (os.path.normcase(os.path.abspath(task.output_dir)).casefold(), task.name.casefold())
        first = seen.setdefault(key, task)
        if first is not task:
            where = os.path.join(task.output_dir, task.name)
            if first.input == task.input and first.settings == task.settings:
                raise SettingsError(
                    f"{task.input} is given twice (both would write {where}.json)", fix="give each input once"
                )
            raise SettingsError(
                f"{first.input} and {task.input} would both write {where}.json and its outputs",
                fix="rename one of the inputs, bake them into different folders (--layout-out per-input, "
                "or a manifest's output template such as '{name}/{size}'), or bake them in separate runs",
            )


def plan(
    inputs: Iterable[str | os.PathLike],
    output_dir: str | os.PathLike,
    settings: BakeSettings | None = None,
    *,
    layout_out: str | None = None,
    force: bool = False,
) -> list[BakeTask]:
    """Tasks for baking each of ``inputs`` with ``settings`` into ``output_dir``: one input into the
    folder itself, several into ``<output_dir>/<name>/`` (``layout_out`` "per-input"), or all into
    the folder (``layout_out`` "flat"). SettingsError (before anything runs) for no input, an
    unknown layout_out, or two inputs that would write the same outputs."""
    from .pipeline import output_name

    settings = BakeSettings() if settings is None else settings
    paths = [os.fspath(p) for p in inputs]
    if not paths:
        raise SettingsError("no input given", fix="pass one or more environment maps")
    if layout_out is None:
        layout_out = "flat" if len(paths) == 1 else "per-input"
    if layout_out not in OUTPUT_LAYOUTS:
        raise SettingsError(f"unknown --layout-out {layout_out!r}", fix=f"use one of: {', '.join(OUTPUT_LAYOUTS)}")
    root = os.fspath(output_dir)
    tasks = []
    for path in paths:
        name = output_name(path)
        folder = root if layout_out == "flat" else os.path.join(root, name)
        tasks.append(BakeTask(input=path, output_dir=folder, name=name, settings=settings, force=force))
    check_collisions(tasks)
    return tasks


def _input_files(task: BakeTask) -> tuple[str, ...]:
    from .pipeline import input_files

    return tuple(str(path) for path in input_files(task.input))


def _failed(task: BakeTask, error: str, exit_code: int) -> AssetResult:
    return AssetResult(
        input=task.input,
        output_dir=task.output_dir,
        name=task.name,
        status="failed",
        error=error,
        exit_code=exit_code,
        input_files=_input_files(task),
    )


def failed_result(task: BakeTask, error: str, exit_code: int = 1) -> AssetResult:
    """The failed result of a task that its executor could not run to its end (a Dask worker that
    kept dying, a worker without the client's files): ``error`` is its one-line message."""
    return _failed(task, " ".join(error.split()), exit_code)


def run_task(task: BakeTask, notify: Callable[[str], None] | None = None) -> AssetResult:
    """Bake one task (or skip it when it is up to date and not forced); never raises for a bad
    input, a bad setting met while baking or a failed write: the result is ``failed`` with the
    one-line error, and the output folder is as it was. An unexpected exception (a bug) is a
    failed result too, its message naming the exception. Interrupts propagate. Picklable and
    free of global state, so any executor can call it. ``notify``: told, in one line, when the
    bake first compiles the kernels of this machine (:func:`cubebake.bake`'s; default stderr)."""
    start = time.perf_counter()
    timings: dict = {}
    caught: list[str] = []
    with reported_warnings(lambda message: caught.append(" ".join(str(message).split()))):
        try:
            result = _run(task, timings, notify)
        except CubebakeError as err:
            if stop_requested() is not None:  # the error is an interrupt's doing
                raise Interrupted(stop_requested()) from None
            result = _failed(task, str(err), err.exit_code)
        except Exception as err:
            if stop_requested() is not None:
                raise Interrupted(stop_requested()) from None
            text = " ".join(f"{type(err).__name__}: {err}".split())
            result = _failed(task, f"{task.input}: unexpected error ({text}); please report it as a bug", 1)
    timings["total"] = time.perf_counter() - start
    return replace(result, warnings=tuple(caught) + result.warnings, timings=timings)


def _run(task: BakeTask, timings: dict, notify: Callable[[str], None] | None) -> AssetResult:
    from .incremental import up_to_date
    from .pipeline import bake

    common = dict(input=task.input, output_dir=task.output_dir, name=task.name, input_files=_input_files(task))
    if not task.force:
        check = time.perf_counter()
        kept = up_to_date(task)
        timings["check"] = time.perf_counter() - check
        if kept is not None:
            return AssetResult(status="skipped", outputs=kept.outputs, sidecar=kept.sidecar, **common)
    result = bake(task.input, task.output_dir, task.settings, timings=timings, notify=notify)
    outputs = {entry["path"]: entry["sha256"] for entry in result.sidecar["outputs"]}
    listed = tuple((str(path), outputs.get(path.name, "")) for path in result.outputs[:-1])
    from .io.publish import sha256_of

    listed += ((str(result.sidecar_path), sha256_of(result.sidecar_path)),)
    means = None
    if task.level_means:
        from .cubemap import luminance, solid_angle_weighted_mean
        from .octahedral import level_mean

        mean = level_mean if task.settings.shape == "octahedral" else solid_angle_weighted_mean
        means = tuple(float(luminance(mean(level[..., :3]))) for level in result.chain)
    warnings_ = ()
    ringing = sh_ringing_warning(task.input, result.sidecar)
    if ringing is not None:
        warnings_ = (ringing,)
    return AssetResult(
        status="baked", outputs=listed, sidecar=result.sidecar, level_means=means, warnings=warnings_, **common
    )


def sh_ringing_warning(input_path: str, sidecar: dict) -> str | None:
    """The warning for a bake whose SH irradiance rings below zero (sidecar ``sh``), or None."""
    sh = sidecar["sh"]
    if not sh.get("irradiance_negative"):
        return None
    low = ", ".join(f"{v:.4g}" for v in sh["min_irradiance"])
    return (
        f"{input_path}: the SH irradiance rings below zero (minimum RGB {low}), so a shader that evaluates it "
        "gets negative diffuse light on surfaces facing away from the brightest light; pass --sh-window auto "
        "(the default) or hann / lanczos to dering it"
    )


def worker_threads(jobs: int) -> int:
    """Kernel threads per worker of a ``jobs``-process batch: cores // jobs, at least 1."""
    return max(1, cores() // max(1, jobs))


def run_tasks(
    tasks: Sequence[BakeTask],
    *,
    jobs: int = 1,
    client=None,
    on_result: Callable[[AssetResult], None] | None = None,
    notify: Callable[[str], None] | None = None,
) -> list[AssetResult]:
    """Run every task; results in task order. ``notify``: told when the kernels are compiled
    first on this machine (once; default: a line on stderr). ``on_result`` is called in this process with each
    result as it finishes (in finishing order). ``jobs`` > 1: that many worker processes (see the
    module docstring). ``client``: a ``distributed.Client``, whose workers bake the tasks
    (cubebake.cluster.run_on_client)."""
    if client is not None:  # a Dask cluster: cubebake.cluster
        from .cluster import refuse_jobs, run_on_client

        refuse_jobs(jobs)

        return run_on_client(tasks, client, run=run_task, failed=failed_result, on_result=on_result)
    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
        raise SettingsError(f"--jobs must be a positive whole number, got {jobs!r}", fix="pass --jobs 1 or more")
    report = on_result or (lambda result: None)
    jobs = min(jobs, len(tasks)) if tasks else 1
    if jobs == 1:
        results = []
        for task in tasks:
            results.append(run_task(task, notify))
            report(results[-1])
        return results
    return _run_in_pool(tasks, jobs, report, notify)


def _run_in_pool(
    tasks: Sequence[BakeTask], jobs: int, report: Callable[[AssetResult], None], notify: Callable[[str], None] | None
) -> list[AssetResult]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    from .warmup import ensure_warm

    ensure_warm(notify=notify)  # once, here: N workers finding the kernels cold would each compile them
    threads = worker_threads(jobs)
    tasks = [
        t if t.settings.threads is not None else replace(t, settings=t.settings.replace(threads=threads)) for t in tasks
    ]
    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    results: list[AssetResult | None] = [None] * len(tasks)
    others = set(multiprocessing.active_children())
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context(method), initializer=_idle)
    try:
        futures = {pool.submit(run_in_worker, task): index for index, task in enumerate(tasks)}
        for future in as_completed(futures):
            index = futures[future]
            try:
                results[index] = future.result()
            except BrokenProcessPool:  # a worker died (killed for memory, a crash): the rest cannot run
                results[index] = _failed(
                    tasks[index],
                    f"{tasks[index].input}: the worker process baking it or another map died (killed, or out "
                    "of memory) and the batch's pool with it; bake it again (with --jobs 1 a map that crashes "
                    "its process shows its own error)",
                    1,
                )
            report(results[index])
    except BaseException:
        # stopped (an interrupt, or a worker's): stop the bakes under way too
        _stop_workers(pool, set(multiprocessing.active_children()) - others)
        raise
    pool.shutdown(wait=True)
    return results


STOP_GRACE = 20.0
"""Seconds a stopping batch gives its workers to end their bakes (each removes its staging
folder) before it kills the ones still running; the next bake removes a killed one's folder
(:mod:`cubebake.io.staging`)."""


def _stop_workers(pool, workers: set) -> None:
    """Stop a pool's workers: a stop signal to each (a bake under way cleans up, then its worker
    ends, run_in_worker; a worker between bakes ends at once, _idle), a wait until all have
    ended, up to STOP_GRACE seconds, a kill for any left, then the pool's shutdown.

    Every worker must end, none may go back for more work: a worker ended while it waited for
    work may leave the lock of the pool's task queue held, and a worker waiting on that lock then
    waits for ever, and so would the shutdown. ``workers``: the processes this batch started; the
    pool's own list is added."""
    from multiprocessing.connection import wait

    workers = set(workers) | set(list((getattr(pool, "_processes", None) or {}).values()))
    for worker in workers:
        worker.terminate()
    deadline = time.monotonic() + STOP_GRACE
    alive = [w for w in workers if w.is_alive()]
    while alive and deadline > time.monotonic():
        wait([w.sentinel for w in alive], timeout=deadline - time.monotonic())
        alive = [w for w in alive if w.is_alive()]
    for worker in alive:
        worker.kill()
    pool.shutdown(wait=True, cancel_futures=True)


def _exit_at_once(signum, frame) -> None:
    exit_now(128 + signum)


def _idle() -> None:
    """A worker between bakes ends at once, quietly, on a stop signal (the pool's own
    terminate included): it holds nothing to clean up."""
    import signal

    from .errors import STOP_SIGNALS

    for name in STOP_SIGNALS:
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), _exit_at_once)


def run_in_worker(task: BakeTask) -> AssetResult:
    """:func:`run_task` in a worker process of :func:`run_tasks`: while it bakes, a stop signal
    ends the bake as the command line's would (Interrupted: its staging folder removed, nothing
    half-published; errors.stop_on_signals) and then the worker (the batch sees a worker that
    died: BrokenProcessPool); between bakes the worker ends at once."""
    stopped = None
    try:
        stop_on_signals()
        result = run_task(task)
    except Interrupted as stop:
        stopped = stop.signum
    finally:
        try:
            _idle()
        except Interrupted as stop:  # a signal between the end of the bake and _idle's handlers
            stopped = stop.signum
    stopped = stop_requested() or stopped  # also a signal that the bake's code swallowed
    if stopped is not None:
        # end, rather than go back to the pool's queue for more work: its lock may be held for
        # ever (_stop_workers)
        exit_now(128 + stopped)
    return result


def bake_many(
    inputs: Iterable[str | os.PathLike],
    output_dir: str | os.PathLike,
    settings: BakeSettings | None = None,
    *,
    jobs: int = 1,
    client=None,
    force: bool = False,
    layout_out: str | None = None,
    on_result: Callable[[AssetResult], None] | None = None,
    notify: Callable[[str], None] | None = None,
) -> list[AssetResult]:
    """Bake each of ``inputs`` into ``output_dir`` (one input into the folder, several into
    ``<output_dir>/<name>/``), isolated: a failed input is a ``failed`` result and the others
    finish. Returns one :class:`AssetResult` per input, in input order. Planning errors (two
    inputs writing the same outputs, bad settings) raise SettingsError before anything runs.

    jobs : worker processes (1: this process); see :func:`run_tasks`. client : a
        ``distributed.Client``: the maps are baked by its workers (cubebake.cluster). force : bake
        even what is up to date. layout_out : see :func:`plan`. notify : see :func:`run_tasks`.
    """
    tasks = plan(inputs, output_dir, settings, layout_out=layout_out, force=force)
    return run_tasks(tasks, jobs=jobs, client=client, on_result=on_result, notify=notify)
