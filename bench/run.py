"""`make bench`: every benchmark of cubebake, one after the other, each printing its own table.

bench/bench_*.py are standalone scripts (kernel timings, accuracy); this driver also times the
whole `cubebake bake` process, warm (numba cache filled) and cold (empty NUMBA_CACHE_DIR), with
each process's own peak resident memory, and prints where the time of one warm bake goes
(imports, then every pipeline stage as ``cubebake.pipeline.bake(..., timings=...)`` reports it),
and the same for a cold bake, its kernels compiled by the warm-up's child processes
(cubebake.warmup) and, with CUBEBAKE_WARMUP=0, in its own process (with the time of every numba compilation); and
the warm process and its memory for rooitou_park resized to 4096 x 2048 and 8192 x 4096.
Figures are printed with the machine they were measured on. The machine may be shared: every
warm figure is the minimum of several runs.

    python bench/run.py                         # everything
    python bench/run.py --cli-only              # only the CLI tables (no bench_*.py scripts)
    python bench/run.py --cli-only --size 256   # the CLI tables at one face size (repeatable)
"""

from __future__ import annotations

import json
import os
import pathlib
import platform
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
ENVMAP = ROOT.parent / "shared" / "envmaps" / "polyhaven_rooitou_park_1k.hdr"
WARM_RUNS = 3


def machine() -> str:
    cpu = platform.processor() or "unknown CPU"
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numba
    import numpy as np

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (
        f"{cpu}; {os.cpu_count()} cores; load average {load:.2f}; Python {platform.python_version()}; "
        f"numpy {np.__version__}; numba {numba.__version__} ({numba.get_num_threads()} threads); "
        f"{platform.system()} {platform.release()}"
    )


def _env(cache_dir: str) -> dict:
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    return dict(os.environ, NUMBA_CACHE_DIR=cache_dir, PYTHONPATH=path)


def run_measured(cmd: list[str], env: dict) -> tuple[float, float, int, str]:
    """Run one child process: (wall s, its own peak RSS MiB, exit code, stdout).

    The peak RSS comes from ``os.wait4`` on that child alone (ru_maxrss of the child and the
    processes it waited for), not from the running maximum of RUSAGE_CHILDREN.
    """
    start = time.perf_counter()
    # stderr (the bake's warnings, e.g. SH ringing on this sunny map) is not part of the figures
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    out = proc.stdout.read()
    proc.stdout.close()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    rss_kib = usage.ru_maxrss if sys.platform != "darwin" else usage.ru_maxrss / 1024.0
    return wall, rss_kib / 1024.0, proc.returncode, out


def time_cli(size: int, lobe: str, cache_dir: str, out: str, envmap: pathlib.Path = ENVMAP) -> tuple[float, float]:
    """Wall time (s) and peak RSS (MiB) of one `cubebake bake` process."""
    cmd = [
        sys.executable,
        "-m",
        "cubebake",
        "bake",
        str(envmap),
        "-o",
        out,
        "--size",
        str(size),
        "--lobe",
        lobe,
        "--quiet",
    ]
    wall, rss, code, _ = run_measured(cmd, _env(cache_dir))
    if code != 0:
        raise SystemExit(f"bench: {' '.join(cmd)} failed with exit code {code}")
    return wall, rss


def cli_table(tmp: str, sizes=(256, 512), lobes=("phong", "blinn")) -> dict:
    """Cold and warm CLI figures (caches and outputs under ``tmp``); returns {(size, lobe): cache
    folder} of the filled caches."""
    print("\n## Whole `cubebake bake` process (rooitou_park 1k lat-long, full chain, SH, irradiance, EXR)")
    print(f"{'size':>5} {'lobe':>6} {'cold s':>8} {'warm s':>8} {'peak RSS MiB':>13}")
    caches = {}
    for size in sizes:
        for lobe in lobes:
            cache = os.path.join(tmp, f"cache-{size}-{lobe}")
            out = os.path.join(tmp, "out")
            cold, _ = time_cli(size, lobe, cache, out)
            runs = [time_cli(size, lobe, cache, out) for _ in range(WARM_RUNS)]
            warm = min(r[0] for r in runs)
            rss = max(r[1] for r in runs)
            print(f"{size:5d} {lobe:>6} {cold:8.2f} {warm:8.2f} {rss:13.0f}", flush=True)
            caches[(size, lobe)] = cache
    print(
        f"(warm: minimum of {WARM_RUNS} runs; peak RSS: the largest of those runs, each measured for its own process)"
    )
    return caches


_STAGES_CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import numpy
t1 = time.perf_counter()
import numba
from numba.core import event
t2 = time.perf_counter()
import OpenImageIO
t3 = time.perf_counter()
import cubebake.cli, cubebake.pipeline
t4 = time.perf_counter()


class Compiles(event.Listener):
    # wall time of every top-level numba compilation (callees compiled inside it are included)
    def __init__(self):
        self.depth, self.start, self.seconds = 0, 0.0, {}

    def on_start(self, ev):
        if self.depth == 0:
            self.start = time.perf_counter()
        self.depth += 1

    def on_end(self, ev):
        self.depth -= 1
        if self.depth == 0:
            func = ev.data["dispatcher"].py_func
            name = func.__module__.rsplit(".", 1)[-1] + "." + func.__qualname__
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - self.start


compiles = Compiles()
event.register("numba:compile", compiles)
envmap, out, size = sys.argv[1], sys.argv[2], int(sys.argv[3])
first, repeat = {}, {}
s = time.perf_counter()
cubebake.pipeline.bake(envmap, out, size=size, timings=first)
first_total = time.perf_counter() - s
first_compiles = dict(compiles.seconds)
s = time.perf_counter()
cubebake.pipeline.bake(envmap, out, size=size, timings=repeat)
repeat_total = time.perf_counter() - s
print(json.dumps({"imports": {"numpy": t1 - t0, "numba": t2 - t1, "OpenImageIO": t3 - t2, "cubebake": t4 - t3},
                  "first": first, "repeat": repeat, "first_total": first_total, "repeat_total": repeat_total,
                  "compiles": first_compiles}))
"""


def _stages(size: int, cache_dir: str, runs: int, **env) -> dict:
    """The stage child's figures: the fastest (imports + first bake) of ``runs`` processes (with
    the extra environment variables ``env``)."""
    with tempfile.TemporaryDirectory() as out:
        best = None
        for _ in range(runs):
            _, _, code, text = run_measured(
                [sys.executable, "-c", _STAGES_CHILD, str(ENVMAP), out, str(size)], dict(_env(cache_dir), **env)
            )
            if code != 0:
                raise SystemExit("bench: the stage breakdown child failed")
            data = json.loads(text)
            total = sum(data["imports"].values()) + data["first_total"]
            if best is None or total < best[0]:
                best = (total, data)
    return best[1]


def _print_stages(data: dict) -> None:
    for name, seconds in data["imports"].items():
        print(f"  import {name:<15} {seconds:7.3f}")
    print(
        f"  {'stage':<22} {'first':>7} {'repeat':>7}   (first: fresh process, incl. imports and numba cache "
        f"loads or compiles; repeat: the same bake again in that process)"
    )
    from cubebake.pipeline import STAGES

    for name in STAGES:
        if name in data["first"]:
            print(f"  {name:<22} {data['first'][name]:7.3f} {data['repeat'].get(name, 0.0):7.3f}")
    print(f"  {'bake total':<22} {data['first_total']:7.3f} {data['repeat_total']:7.3f}")


def stage_table(size: int, cache_dir: str) -> None:
    """Where the time of one warm bake goes: imports, then each stage of the first bake in a fresh
    process (with its imports and numba cache loads) and of a repeated bake (compute only)."""
    data = _stages(size, cache_dir, WARM_RUNS)
    print(f"\n## Stages of one warm bake at --size {size} (seconds; fastest of {WARM_RUNS} processes)")
    _print_stages(data)


def cold_stage_table(size: int, tmp: str) -> None:
    """The same breakdown for a cold bake (empty NUMBA_CACHE_DIR): as it runs, its kernels compiled
    by cubebake.warmup's child processes (the "warmup" stage), and with CUBEBAKE_WARMUP=0,
    every kernel compiled in the bake's process, with the wall time of each numba compilation
    (callees included in their caller's figure)."""
    for label, env in (
        ("kernels compiled by child processes", {}),
        ("CUBEBAKE_WARMUP=0: kernels compiled in the bake's process", {"CUBEBAKE_WARMUP": "0"}),
    ):
        cache = tempfile.mkdtemp(prefix=f"cold-stages-{size}-", dir=tmp)
        data = _stages(size, cache, 1, **env)
        print(f"\n## Stages of one cold bake at --size {size} (seconds; empty NUMBA_CACHE_DIR; {label})")
        _print_stages(data)
        compiles = sorted(data["compiles"].items(), key=lambda kv: -kv[1])
        print(
            f"  numba compilations in the bake's process: {sum(s for _, s in compiles):.2f} s in {len(compiles)} kernels"
        )
        for name, seconds in compiles:
            print(f"    {name:<40} {seconds:7.2f}")


def upsampled(width: int, folder: str) -> pathlib.Path:
    """ENVMAP resized to width x width / 2 (OpenImageIO's default filter), as a Radiance .hdr in ``folder``."""
    import OpenImageIO as oiio

    path = pathlib.Path(folder) / f"rooitou_{width}.hdr"
    big = oiio.ImageBufAlgo.resize(oiio.ImageBuf(str(ENVMAP)), roi=oiio.ROI(0, width, 0, width // 2, 0, 1, 0, 3))
    if not big.write(str(path)):
        raise SystemExit(f"bench: cannot write {path}: {big.geterror()}")
    return path


def large_table(tmp: str, cache: str) -> None:
    """Large inputs: the whole warm `cubebake bake` process and its peak memory for rooitou_park
    resized to 4096 x 2048 and 8192 x 4096 (their texels are what the bake filters: the binning pass
    grows with them, the filtering does not)."""
    print("\n## Large inputs: rooitou_park resized, 512 faces, Phong, whole warm process")
    print(f"{'input':>12} {'warm s':>8} {'peak RSS MiB':>13}")
    for width in (4096, 8192):
        path = upsampled(width, tmp)
        out = os.path.join(tmp, "out-large")
        time_cli(512, "phong", cache, out, path)  # the kernels this input size needs, loaded once
        runs = [time_cli(512, "phong", cache, out, path) for _ in range(WARM_RUNS)]
        print(
            f"{width:>6} x {width // 2:<5} {min(r[0] for r in runs):8.2f} {max(r[1] for r in runs):13.0f}", flush=True
        )
        path.unlink()
    print(f"(warm: minimum of {WARM_RUNS} runs)")


EXTRA_RUNS = {
    # the GGX chain against the Phong chain, in one process, alternated (the GGX lobe's speed target)
    "bench_prefilter.py": [
        ["--ggx", "256", "--repeats", "7"],
        ["--ggx", "256", "--repeats", "7", "--roughness-map", "filament"],
    ],
}
"""Further runs of a bench script, each after its default run."""


def main(argv: list[str]) -> int:
    if not ENVMAP.is_file():
        print(f"skipping benchmarks: {ENVMAP} is absent (the team's envmaps live in ../shared/envmaps)")
        return 0
    sys.path.insert(0, str(ROOT))
    print(f"# cubebake benchmarks\nmachine: {machine()}")
    if "--cli-only" not in argv:
        for script in sorted((ROOT / "bench").glob("bench_*.py")):
            for args in [[]] + EXTRA_RUNS.get(script.name, []):
                print(f"\n## {' '.join([script.name, *args])}", flush=True)
                subprocess.run([sys.executable, str(script), *args], check=True, cwd=ROOT)
    sizes = tuple(int(argv[k + 1]) for k, arg in enumerate(argv[:-1]) if arg == "--size") or (256, 512)
    with tempfile.TemporaryDirectory(prefix="cubebake-bench-") as tmp:
        caches = cli_table(tmp, sizes)
        large_table(tmp, caches[(sizes[-1], "phong")])
        for size in sizes:
            stage_table(size, caches[(size, "phong")])
        for size in sizes:
            cold_stage_table(size, tmp)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
