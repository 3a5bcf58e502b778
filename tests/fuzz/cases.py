"""Fuzz cases: how case i is made from the corpus, and what running it must do.

A case is one seed file of the corpus, mutated one to three times (binary or format-aware, see
:mod:`fuzz.mutators`), written as ``tiny.<ext>`` into a folder, with the bake's sidecar
``tiny.json`` beside DDS and EXR files (itself mutated in some cases). Case i depends only on
(seed, i) and the corpus: ``python tests/fuzz/cases.py --show I`` writes it out again.

Running a case calls every reader that applies, and the CLI's ``inspect --json`` on some: each
must return or raise an InputError (FormatError is one) whose message is one line naming a
file; anything else (another exception, a traceback from the CLI, NaN in the JSON, a case
slower than the time limit) is a failure, reported with the case's number and mutations.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import random
import signal
import sys
import time
import traceback
import warnings
from dataclasses import dataclass

if __package__ in (None, ""):  # run as a script: tests/ on the path, like pytest
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))

from fuzz import mutators  # noqa: E402
from fuzz.corpus import SIDECAR, Corpus, load_corpus  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
SEED = 20261214
KIND_WEIGHTS = (("dds", 0.4), ("ktx2", 0.35), ("exr", 0.25))
CLI_EVERY = 8
"""Every CLI_EVERY-th case also runs ``cubebake inspect --json`` in-process (click's runner)."""
CASE_TIME_LIMIT = 10.0
"""Seconds one case may take (all its readers); the tiny files take milliseconds."""


@dataclass(frozen=True)
class Case:
    index: int
    kind: str  # the seed's container
    label: str  # the seed's bake
    name: str  # the file name it is written under (the seed's: tiny.dds, tiny_irradiance.ktx2, ...)
    data: bytes
    sidecar: bytes | None  # tiny.json beside it, or None for none
    mutations: tuple

    def describe(self) -> str:
        return f"case {self.index}: {self.label}/{self.name}: " + "; ".join(self.mutations)


def make_case(corpus: Corpus, index: int, seed: int = SEED) -> Case:
    rng = random.Random(seed * 1_000_003 + index)
    roll, total = rng.random(), 0.0
    for kind, weight in KIND_WEIGHTS:  # noqa: B007 (the kind the roll lands on is used below)
        total += weight
        if roll < total:
            break
    seeds = corpus.of_kind(kind)
    chosen = rng.choice(seeds)
    data, done = chosen.data, []
    sidecar = corpus.sidecars[chosen.label] if kind in ("dds", "exr") else None
    if sidecar is not None and rng.random() < (0.45 if kind == "dds" else 0.15):
        # metadata cases: the file as baked, its sidecar changed (once or twice)
        for _ in range(rng.choice((1, 1, 2))):
            sidecar, what = mutators.json_mutation(rng, sidecar)
            done.append(f"sidecar: {what}")
        if rng.random() < 0.2:
            sidecar = None
            done.append("no sidecar")
        if rng.random() > 0.25:
            return Case(index, kind, chosen.label, chosen.name, data, sidecar, tuple(done))
    for _ in range(rng.choice((1, 1, 1, 2, 3))):
        roll = rng.random()
        if roll < 0.55:
            data, what = mutators.structured(rng, kind, data)
        elif roll < 0.93:
            data, what = mutators.binary(rng, data)
        else:
            data, what = mutators.splice(rng, data, rng.choice(seeds).data)
        done.append(what)
    return Case(index, kind, chosen.label, chosen.name, data, sidecar, tuple(done))


def write_case(case: Case, folder: pathlib.Path) -> pathlib.Path:
    """Write the case's file (and sidecar) into ``folder``, emptied first; returns the file's path."""
    folder.mkdir(parents=True, exist_ok=True)
    for old in folder.iterdir():
        old.unlink()
    path = folder / case.name
    path.write_bytes(case.data)
    if case.sidecar is not None:
        (folder / SIDECAR).write_bytes(case.sidecar)
    return path


class CaseTimeout(Exception):
    """A case ran longer than CASE_TIME_LIMIT."""


def _alarm(signum, frame):
    raise CaseTimeout(f"slower than {CASE_TIME_LIMIT} s")


def _strict_json(text: str):
    def refuse(name):
        raise ValueError(f"{name} in inspect --json output")

    return json.loads(text, parse_constant=refuse)


def readers(kind: str | None):
    """(name, function of a path) of every reader to call on a file of ``kind`` (None: all)."""
    from cubebake.inspect import format_report, inspect_file, to_json
    from cubebake.io.dds import read_dds
    from cubebake.io.exr import read_exr_cube
    from cubebake.io.ktx2 import read_ktx2
    from cubebake.io.texture import read_texture
    from cubebake.layouts import load_envmap

    def inspect(path):  # what `cubebake inspect [--json]` prints: strict JSON, UTF-8 text
        info = inspect_file(path)
        _strict_json(to_json(info))
        format_report(info).encode("utf-8")

    common = [("inspect_file", inspect), ("load_envmap", load_envmap)]
    if kind == "dds":
        return [("read_dds", read_dds), ("read_texture", read_texture)] + common
    if kind == "ktx2":
        return [("read_ktx2", read_ktx2), ("read_texture", read_texture)] + common
    if kind == "exr":
        return [("read_exr_cube", read_exr_cube)] + common
    return [
        ("read_dds", read_dds),
        ("read_ktx2", read_ktx2),
        ("read_texture", read_texture),
        ("read_exr_cube", read_exr_cube),
    ] + common


def cli_inspect(path: pathlib.Path) -> str | None:
    """``cubebake inspect --json`` in-process: None when it behaved, else what went wrong."""
    from click.testing import CliRunner

    from cubebake.cli import main

    result = CliRunner().invoke(main, ["inspect", "--json", str(path)])
    if result.exit_code == 0:
        try:
            _strict_json(result.stdout)
        except ValueError as exc:
            return f"inspect --json printed no strict JSON: {exc}"
        return None
    if result.exit_code != 1 or not isinstance(result.exception, SystemExit):
        return f"inspect exited {result.exit_code}: {''.join(traceback.format_exception(result.exception))[-1500:]}"
    lines = result.stderr.strip().splitlines()
    if len(lines) != 1 or not lines[0].startswith("cubebake: error: "):
        return f"inspect's error is not one line: {result.stderr[:500]!r}"
    return None


def run_case(case: Case, folder: pathlib.Path, with_cli: bool) -> tuple[list[str], list[tuple[str, str]]]:
    """Write the case and run every reader on it: see :func:`check_file`."""
    return check_file(write_case(case, folder), case.kind, with_cli, CASE_TIME_LIMIT)


def check_file(
    path: pathlib.Path, kind: str | None, with_cli: bool, time_limit: float | None = None
) -> tuple[list[str], list[tuple[str, str]]]:
    """Run every reader of ``kind`` ("dds", "ktx2", "exr"; None: all of them) on ``path``.

    Returns (failures, [(reader, outcome)]), outcome "ok", the name of the InputError class
    raised, "crash" or "timeout". time_limit : seconds for all readers (SIGALRM; main thread
    only), or None.
    """
    from cubebake.errors import InputError

    failures, outcomes = [], []
    calls = readers(kind) + ([("cubebake inspect --json", cli_inspect)] if with_cli else [])
    if time_limit is not None:
        signal.setitimer(signal.ITIMER_REAL, time_limit)
    try:
        for name, call in calls:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    problem = call(path)
                if name.startswith("cubebake inspect") and problem is not None:
                    failures.append(f"{name}: {problem}")
                outcome = "ok"
            except InputError as err:
                text = str(err)
                if "\n" in text or err.path is None:
                    failures.append(f"{name}: error message is not one line naming a file: {text[:300]!r}")
                outcome = type(err).__name__
            except CaseTimeout as exc:
                failures.append(f"{name}: {exc}")
                outcomes.append((name, "timeout"))
                break
            except Exception as exc:  # noqa: BLE001 - anything else is what fuzzing looks for
                failures.append(f"{name}: {type(exc).__name__}: {exc}\n{traceback.format_exc()[-1500:]}")
                outcome = "crash"
            outcomes.append((name, outcome))
    finally:
        if time_limit is not None:
            signal.setitimer(signal.ITIMER_REAL, 0)
    return failures, outcomes


# -- running many: in this process or in a pool of worker processes -----------------------------

_WORKER = {}


def init_worker(corpus_folder: str, work_folder: str) -> None:
    """Load the corpus once per worker process and arm the per-case time limit."""
    signal.signal(signal.SIGALRM, _alarm)
    corpus = load_corpus(corpus_folder)
    folder = pathlib.Path(work_folder) / f"worker-{os.getpid()}"
    _WORKER.update(corpus=corpus, folder=folder)
    for kind in ("dds", "ktx2", "exr"):  # imports and numba cache loads, so that case times are the readers'
        seed = corpus.of_kind(kind)[0]
        run_case(Case(-1, kind, seed.label, seed.name, seed.data, corpus.sidecars[seed.label], ()), folder, True)


def run_range(bounds: tuple[int, int, int]) -> dict:
    """Cases start .. stop - 1 of ``seed`` in this worker: failures, outcome counts, slowest case."""
    start, stop, seed = bounds
    corpus, folder = _WORKER["corpus"], _WORKER["folder"]
    report = {"cases": 0, "failures": [], "outcomes": {}, "slowest": (0.0, None), "by_kind": {}}
    for index in range(start, stop):
        case = make_case(corpus, index, seed)
        began = time.perf_counter()
        failures, outcomes = run_case(case, folder, with_cli=index % CLI_EVERY == 0)
        took = time.perf_counter() - began
        report["cases"] += 1
        report["by_kind"][case.kind] = report["by_kind"].get(case.kind, 0) + 1
        for _, outcome in outcomes:
            report["outcomes"][outcome] = report["outcomes"].get(outcome, 0) + 1
        if took > report["slowest"][0]:
            report["slowest"] = (took, case.describe())
        report["failures"] += [f"{case.describe()}\n  {failure}" for failure in failures]
    return report


def run_many(
    corpus_folder: pathlib.Path,
    work_folder: pathlib.Path,
    start: int,
    stop: int,
    seed: int = SEED,
    processes: int = 2,
    batch: int = 100,
    timeout: float = 600.0,
) -> dict:
    """Cases start .. stop - 1 on ``processes`` worker processes (spawned: a case that crashes or
    hangs the interpreter takes its worker down, not the caller); the merged report."""
    import multiprocessing

    bounds = [(first, min(first + batch, stop), seed) for first in range(start, stop, batch)]
    context = multiprocessing.get_context("spawn")
    total = {"cases": 0, "failures": [], "outcomes": {}, "slowest": (0.0, None), "by_kind": {}}
    with context.Pool(processes, initializer=init_worker, initargs=(str(corpus_folder), str(work_folder))) as pool:
        pending = pool.map_async(run_range, bounds)
        try:
            reports = pending.get(timeout)
        except multiprocessing.TimeoutError:
            pool.terminate()
            raise RuntimeError(
                f"fuzz cases did not finish within {timeout} s: a case hangs outside Python "
                f"(run `python tests/fuzz/cases.py --processes 1 --cases {start}:{stop}` to find it)"
            ) from None
    for report in reports:
        total["cases"] += report["cases"]
        total["failures"] += report["failures"]
        for key in ("outcomes", "by_kind"):
            for name, number in report[key].items():
                total[key][name] = total[key].get(name, 0) + number
        total["slowest"] = max(total["slowest"], report["slowest"], key=lambda item: item[0])
    return total


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="Run or show fuzz cases of cubebake's readers.")
    parser.add_argument(
        "--corpus",
        type=pathlib.Path,
        default=ROOT / ".fuzz" / "seed-bakes",
        help="folder of the seed bakes (made when missing)",
    )
    parser.add_argument("--cases", default="0:3000", help="START:STOP")
    parser.add_argument("--seed", type=int, default=SEED)
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--show", type=int, metavar="I", help="write case I into .fuzz/case-I/ and say what it is")
    args = parser.parse_args(argv)
    if not (args.corpus / "float").is_dir():
        from fuzz.corpus import bake_corpus

        bake_corpus(args.corpus)
    corpus = load_corpus(args.corpus)
    if args.show is not None:
        case = make_case(corpus, args.show, args.seed)
        path = write_case(case, ROOT / ".fuzz" / f"case-{args.show}")
        print(f"{case.describe()}\nwritten to {path}")
        return 0
    start, stop = (int(part) for part in args.cases.split(":"))
    began = time.perf_counter()
    work = ROOT / ".fuzz" / "work"
    if args.processes > 1:
        report = run_many(args.corpus, work, start, stop, args.seed, args.processes, timeout=24 * 3600.0)
    else:
        init_worker(str(args.corpus), str(work))
        report = run_range((start, stop, args.seed))
    for failure in report["failures"]:
        print(failure, end="\n\n")
    print(
        f"{report['cases']} cases ({report['by_kind']}) in {time.perf_counter() - began:.1f} s; reader outcomes "
        f"{report['outcomes']}; slowest {report['slowest'][0] * 1000:.0f} ms ({report['slowest'][1]}); "
        f"{len(report['failures'])} failures"
    )
    return 1 if report["failures"] else 0


if __name__ == "__main__":
    sys.exit(main())
