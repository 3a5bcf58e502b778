"""A batch on Dask against the same batch baked locally: 20 maps at 256 faces, four ways.

    B  one `cubebake bake IN1 ... IN20 -o OUT` process, serial (every core per map)
    C  the same with --jobs 2
    D  the same with --dask-local 2 (cubebake starts and stops a 2-process LocalCluster: its start,
       the workers' imports and kernel loads are in the time)
    E  the same with --scheduler ADDRESS of a LocalCluster of 2 single-threaded worker processes
       started before the run, with Dask's default worker environment (MALLOC_TRIM_THRESHOLD_=65536,
       what a plain `dask worker` has)
    F  E's cluster started as docs/dask.md says (without MALLOC_TRIM_THRESHOLD_, as --dask-local)

The 20 maps are the 1k maps of ../shared/envmaps and the bundled samples, copied under 20 names
(bench_batch.py's set). Every run passes --force. They run in turn, B C D E F B C D E F ..., ROUNDS
times; medians are printed with maps per minute, and each run's report (without timings) is
checked to be the same bytes as B's. Beside the wall time, the CPU seconds (user + system) of the
processes each run started, once they ended (getrusage of the children: the command and its
workers; for E and F also the worker processes of the cluster, stopped after the run; the
scheduler of E and F runs in this process and is not counted): what the run cost a shared machine.

    PYTHONPATH=. python bench/bench_dask.py [--rounds 2] [--maps 20] [--size 256]
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent


def copies(folder: pathlib.Path, count: int) -> list[str]:
    """bench_batch's 20 maps, by their names in ``folder`` (the bakes run there)."""
    sys.path.insert(0, str(ROOT / "bench"))
    from bench_batch import copies as batch_copies

    return [pathlib.Path(path).name for path in batch_copies(folder, count)]


def children_cpu() -> float:
    """User + system CPU seconds of this process's children that ended."""
    import resource

    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def report_without_timings(path: pathlib.Path) -> str:
    report = json.loads(path.read_text())
    del report["timings"]
    return json.dumps(report, sort_keys=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--maps", type=int, default=20)
    parser.add_argument("--size", type=int, default=256)
    args = parser.parse_args()

    import dask
    import distributed

    from cubebake.cluster import NO_TRIM

    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))
    with tempfile.TemporaryDirectory() as tmp:
        folder = pathlib.Path(tmp)
        inputs = copies(folder, args.maps)
        base = [sys.executable, "-m", "cubebake", "bake", *inputs, "-o", "out", "--size", str(args.size)]
        base += ["--force", "-q", "--report"]
        ways = {
            "B serial": [],
            "C --jobs 2": ["--jobs", "2"],
            "D --dask-local 2": ["--dask-local", "2"],
            "E --scheduler, Dask's default": None,
            "F --scheduler, no trim": None,
        }
        seconds: dict[str, list[float]] = {name: [] for name in ways}
        cpu: dict[str, list[float]] = {name: [] for name in ways}
        for _ in range(args.rounds):
            for name, extra in ways.items():
                report = folder / f"report-{name[0]}.json"
                shutil.rmtree(folder / "out", ignore_errors=True)
                cluster = None
                if extra is None:
                    config = NO_TRIM if name[0] == "F" else {}
                    with dask.config.set(config):
                        cluster = distributed.LocalCluster(
                            n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=":0"
                        )
                    extra = ["--scheduler", cluster.scheduler_address]
                before = children_cpu()
                try:
                    start = time.perf_counter()
                    subprocess.run([*base, str(report), *extra], cwd=folder, env=env, check=True)
                    seconds[name].append(time.perf_counter() - start)
                finally:
                    if cluster is not None:
                        cluster.close()
                cpu[name].append(children_cpu() - before)
                if name[0] != "B":
                    same = report_without_timings(report) == report_without_timings(folder / "report-B.json")
                    assert same, f"{name}: the report differs from the serial run's"
        print(f"{args.maps} maps at {args.size} faces, {args.rounds} rounds, {os.cpu_count()} cores")
        for name, values in seconds.items():
            median = statistics.median(values)
            print(
                f"  {name:30s} {median:7.2f} s (runs: {', '.join(f'{v:.2f}' for v in values)})  "
                f"{args.maps / median * 60:6.1f} maps per minute; CPU {statistics.median(cpu[name]):6.1f} s "
                f"(runs: {', '.join(f'{v:.1f}' for v in cpu[name])})"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
