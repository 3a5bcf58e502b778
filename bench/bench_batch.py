"""Batch throughput: 20 maps at 256 faces, baked three ways.

    A  20 separate `cubebake bake IN -o OUT` processes, one after the other (a build system's
       one-rule-per-map, serial)
    B  one `cubebake bake IN1 ... IN20 -o OUT` process (imports and kernel loads once)
    C  the same with --jobs 2

The 20 maps are the 1k maps of ../shared/envmaps and the bundled samples, copied under 20 names.
Every run passes --force (else the second run would skip every map). The three are run in turn,
A B C A B C ..., ROUNDS times, so that a change of the shared machine's speed hits all three; the
medians are printed, with B / A and C / A per round (their medians), maps per minute, and the CPU
seconds (user + system of every process) that say how much of the machine a run had.
Goals (issue 15): B under 50% of A, and at least 300 maps per minute on 2 cores.

    PYTHONPATH=. python bench/bench_batch.py [--rounds 3] [--maps 20] [--size 256]
"""

from __future__ import annotations

import argparse
import os
import pathlib
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared" / "envmaps"
SAMPLES = ROOT / "sample_envmaps"


def machine() -> str:
    sys.path.insert(0, str(ROOT / "bench"))
    from run import machine as describe

    return describe()


def sources() -> list[pathlib.Path]:
    """The 1k maps of ../shared/envmaps, then the bundled samples."""
    shared = sorted(SHARED.glob("*_1k.hdr")) if SHARED.is_dir() else []
    return shared + sorted(p for p in SAMPLES.iterdir() if p.suffix in (".hdr", ".exr"))


def copies(folder: pathlib.Path, count: int) -> list[str]:
    """``count`` inputs in ``folder``: the sources in turn, each under a name of its own."""
    found = sources()
    names = []
    for k in range(count):
        source = found[k % len(found)]
        target = folder / f"map{k:02d}_{source.stem}{source.suffix}"
        shutil.copy(source, target)
        names.append(str(target))
    return names


def timed(commands: list[list[str]], env: dict) -> tuple[float, float]:
    """Wall seconds and CPU seconds (user + system, of the processes and their workers) of running
    the commands one after the other (each must succeed)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    for command in commands:
        subprocess.run(command, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--maps", type=int, default=20)
    parser.add_argument("--size", type=int, default=256)
    args = parser.parse_args(argv)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p))
    cubebake = [sys.executable, "-m", "cubebake"]
    print(f"machine: {machine()}")
    subprocess.run([*cubebake, "warmup", "-q"], env=env, check=True)
    with tempfile.TemporaryDirectory(prefix="cubebake-bench-batch-") as tmp:
        folder = pathlib.Path(tmp)
        inputs = copies(folder, args.maps)
        common = ["--size", str(args.size), "--force", "-q"]
        ways = {
            "A": [
                [*cubebake, "bake", path, "-o", str(folder / "a" / pathlib.Path(path).stem), *common] for path in inputs
            ],
            "B": [[*cubebake, "bake", *inputs, "-o", str(folder / "b"), *common]],
            "C": [[*cubebake, "bake", *inputs, "-o", str(folder / "c"), "--jobs", "2", *common]],
        }
        for way in ways.values():  # one untimed run each: files cached, outputs in place
            timed(way, env)
        seconds = {name: [] for name in ways}
        cpu = {name: [] for name in ways}
        for _ in range(args.rounds):
            for name, way in ways.items():
                wall, used = timed(way, env)
                seconds[name].append(wall)
                cpu[name].append(used)
    kinds = sorted({pathlib.Path(p).suffix for p in inputs})
    print(
        f"{args.maps} maps ({len(sources())} sources: {', '.join(kinds)}), {args.size} faces, "
        f"median of {args.rounds} rounds (A B C in turn, each --force)"
    )
    labels = {
        "A": f"{args.maps} separate `cubebake bake` processes",
        "B": f"one {args.maps}-input `cubebake bake`",
        "C": f"one {args.maps}-input `cubebake bake --jobs 2`",
    }
    for name, label in labels.items():
        median = statistics.median(seconds[name])
        runs = ", ".join(f"{s:.2f}" for s in seconds[name])
        # the workers of --jobs are children of the forkserver, which no one waits for: their CPU
        # time is not counted in RUSAGE_CHILDREN
        used = "   n/a" if name == "C" else f"{statistics.median(cpu[name]):6.2f}"
        print(
            f"  {name} {label:<42} {median:6.2f} s  {60 * args.maps / median:5.0f} maps/min   "
            f"CPU {used} s   (runs: {runs} s)"
        )
    for name in ("B", "C"):
        ratios = [b / a for a, b in zip(seconds["A"], seconds[name])]
        print(
            f"  {name} / A per round: median {statistics.median(ratios):.2f} ({', '.join(f'{r:.2f}' for r in ratios)})"
        )
    print("goals: B / A under 0.50; B or C at least 300 maps/min on 2 cores")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
