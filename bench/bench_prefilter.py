"""Benchmark of the prefiltered specular chain: kernel time, taps per second, memory, accuracy.

Bakes ROOT/../shared/envmaps/polyhaven_rooitou_park_1k.hdr (a 1k lat-long with a bright sun) to
cubes of 128, 256 and 512 faces and filters the full chain for both lobes. Prints the machine
first, then one row per (size, lobe): the first call (JIT compile or cache load included, so only
the very first row pays for numba), the warm time (min of --repeats calls), the CPU time of one
call on one thread (min of 2; robust when other processes share the cores), tap evaluations per
second (one tap x one output texel, SIMD lanes of partial tiles included), the process' peak RSS
after the kernel calls (before the reference runs; it includes the decoded envmap and earlier rows),
and per level the RMS and max relative error against the float64 reference of tests/reference.py
on a sample of texels (random ones plus the ones nearest the sun).

    PYTHONPATH=. python bench/bench_prefilter.py [--sizes 128 256 512] [--repeats 5] [--threads N]
"""

from __future__ import annotations

import argparse
import os
import pathlib
import platform
import resource
import sys
import time

# The reference (tests/reference.py) runs large matrix products, after which OpenBLAS's threads
# busy-wait on every core for a while and slow the timed calls that follow (cubebake itself calls
# no BLAS, see cubebake.cubemap.luminance). One BLAS thread keeps the timings clean.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cubebake import cubemap, layouts, lobes, prefilter, resample  # noqa: E402
from cubebake.settings import full_chain_length, level_sizes  # noqa: E402
from tests.reference import reference_texels  # noqa: E402

ENVMAP = ROOT.parent / "shared" / "envmaps" / "polyhaven_rooitou_park_1k.hdr"


def cpu_model() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def working_set_mib(size: int, exponents, sizes) -> float:
    """Bytes the kernels allocate for one chain, in MiB: the tap records of every block set read
    (the source's own records where a level reads the source), the float64 raw sums of the
    pyramid levels the blocks are cut from and the output levels."""
    from cubebake.kernels.prefilter import RAW_FIELDS, TAP_FIELDS

    plans = prefilter.plan_chain(size, exponents, sizes)
    pyramid = prefilter.pyramid_sizes(size)
    sets = {(p.blocks, p.unit_level) for p in plans}
    taps = sum(6 * (b if b else size) ** 2 * TAP_FIELDS * 4 for b, _ in sets)
    raw = sum(6 * pyramid[k] ** 2 * RAW_FIELDS * 8 for k in range(1, max(k for _, k in sets) + 1))
    outputs = sum(6 * n * n * 3 * 4 for n in sizes)
    return (taps + raw + outputs) / 2 ** 20


def sample(size: int, count: int, near: np.ndarray, rng) -> np.ndarray:
    dirs = cubemap.texel_directions(size).reshape(-1, 3)
    pick = rng.choice(len(dirs), min(len(dirs), count), replace=False)
    pick = np.unique(np.concatenate([pick, np.argsort(-(dirs @ near))[: count // 2]]))
    return np.stack(np.unravel_index(pick, (6, size, size)), axis=-1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[128, 256, 512])
    parser.add_argument("--lobes", nargs="+", default=["phong", "blinn"])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--samples", type=int, default=120, help="random texels per level for the accuracy")
    parser.add_argument("--envmap", default=str(ENVMAP))
    args = parser.parse_args()

    import numba

    if args.threads:
        numba.set_num_threads(args.threads)
    print(f"machine : {cpu_model()}, {os.cpu_count()} cores, {platform.system()} {platform.machine()}")
    print(f"python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}, "
          f"threading layer {numba.config.THREADING_LAYER}, threads {numba.get_num_threads()}")
    print(f"envmap  : {args.envmap}")
    envmap = layouts.load_envmap(args.envmap)
    rng = np.random.default_rng(7)
    rows = []
    first = True
    for size in args.sizes:
        faces = resample.to_cube(envmap, size)
        dirs = cubemap.texel_directions(size).reshape(-1, 3)
        sun = dirs[np.argmax(faces.reshape(-1, 3) @ cubemap.LUMINANCE_WEIGHTS)]
        mips = full_chain_length(size)
        sizes = level_sizes(size, mips)
        for lobe in args.lobes:
            exponents = lobes.level_exponents(mips, lobe)
            t0 = time.perf_counter()
            prefilter.prefilter_chain(faces, exponents, sizes)
            cold = time.perf_counter() - t0
            warm = np.inf
            for _ in range(args.repeats):
                stats: list = []
                t0 = time.perf_counter()
                chain = prefilter.prefilter_chain(faces, exponents, sizes, stats=stats)
                warm = min(warm, time.perf_counter() - t0)
            # CPU time of one thread: robust against other processes on a shared machine
            cpu_one = np.inf
            for _ in range(2):
                c0 = time.process_time()
                prefilter.prefilter_chain(faces, exponents, sizes, threads=1)
                cpu_one = min(cpu_one, time.process_time() - c0)
            taps = sum(s["taps"] for s in stats)
            peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
            errors = []
            for level, e in zip(chain, exponents):
                texels = sample(level.shape[1], args.samples, sun, rng)
                want = reference_texels(faces, e, level.shape[1], texels)
                got = level[texels[:, 0], texels[:, 1], texels[:, 2]].astype(np.float64)
                rel = np.abs(got - want) / np.abs(want)
                errors.append((float(np.sqrt(np.mean(rel ** 2))), float(rel.max())))
            rows.append((size, lobe, cold, (warm, cpu_one), taps, (peak_mib, working_set_mib(size, exponents, sizes)),
                         errors, stats, first))
            first = False
            print(f"  done {size} {lobe}: warm {warm:.3f} s, one-thread CPU {cpu_one:.3f} s", flush=True)

    print()
    print(f"{'faces':>5} {'lobe':>6} {'levels':>6} {'first call s':>12} {'warm s':>8} {'1-thr CPU s':>11} {'Mtaps':>8} "
          f"{'Gtaps/s':>8} {'peak RSS MiB':>12} {'arrays MiB':>10} {'worst RMS':>9} {'worst max':>9}")
    for size, lobe, cold, warm, taps, peak, errors, stats, was_first in rows:
        note = " (incl. JIT/cache load)" if was_first else ""
        print(f"{size:5d} {lobe:>6} {len(errors):6d} {cold:12.3f} {warm[0]:8.3f} {warm[1]:11.3f} {taps / 1e6:8.1f} "
              f"{taps / warm[0] / 1e9:8.2f} {peak[0]:12.0f} {peak[1]:10.0f} {max(e[0] for e in errors):9.2e} "
              f"{max(e[1] for e in errors):9.2e}{note}")
    print()
    print("per level: face size, exponent, blocks per face side (0: the source texels) and the pyramid level they")
    print("are cut from, interpolation factor, taps, RMS and max relative error vs reference")
    for size, lobe, cold, warm, taps, peak, errors, stats, _ in rows:
        print(f"  {size} {lobe}")
        for s, (rms, mx) in zip(stats, errors):
            print(f"    {s['size']:4d}  e={s['exponent']:8.2f}  blocks={s['blocks']:3d} from k={s['unit_level']}  "
                  f"x{s['interpolate']}  taps={s['taps'] / 1e6:7.2f}M  rms={rms:.2e}  max={mx:.2e}")


if __name__ == "__main__":
    main()
