"""Benchmark of the prefiltered specular chain: kernel time, taps, memory, and accuracy against the
sum over the input's own texels.

Filters ROOT/../shared/envmaps/polyhaven_rooitou_park_1k.hdr (a 1k lat-long with a bright sun)
to the full chain at 128, 256 and 512 faces for both lobes, straight from the map's texels (the
binning pass included, as a bake runs it). Prints the machine first, then one row per (size,
lobe): the first call (numba cache load included, so only the very first row pays for it), the
warm time (median of --repeats calls), the CPU time of one call on one thread (min of 2; robust
when other processes share the cores), tap evaluations (one tap x one output texel, SIMD lanes of
partial tiles included), the process' peak RSS, and per level the relative luminance error against
the float64 brute force over the input's texels (tests/reference.py): RMS and max over --samples
random output texels, and over the 32 output texels nearest the brightest input texel.

    PYTHONPATH=. python bench/bench_prefilter.py [--sizes 128 256 512] [--repeats 5] [--envmap PATH]

--ggx SIZE instead times the GGX chain (``--lobe ggx``, levels 1 .. M-1: level 0 is the mirror, a
copy) against the Phong chain of the same size in one run, alternating Phong, GGX, Phong, GGX
(--repeats pairs, binning included; --roughness-map gltf or filament), and prints both medians
and their ratio; with
--ggx-accuracy SIZE ... also the GGX chain's per-level error against tests/reference.py's
ggx_reference for both roughness maps (--samples random texels and the 32 next to the sun).

    PYTHONPATH=. python bench/bench_prefilter.py --ggx 256 --repeats 3
    PYTHONPATH=. python bench/bench_prefilter.py --ggx-accuracy 32 64 128 256 512 --samples 200
"""

from __future__ import annotations

import argparse
import os
import pathlib
import resource
import statistics
import sys
import time

# The reference (tests/reference.py) uses matrix products, after which OpenBLAS's threads
# busy-wait on every core for a while and slow the timed calls that follow (cubebake itself calls
# no BLAS, see cubebake.cubemap.luminance). One BLAS thread keeps the timings clean.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.run import machine  # noqa: E402
from cubebake import cubemap, layouts, lobes, prefilter  # noqa: E402
from cubebake.settings import full_chain_length, level_sizes  # noqa: E402
from cubebake.texels import input_texels  # noqa: E402
from tests import reference  # noqa: E402

ENVMAP = ROOT.parent / "shared" / "envmaps" / "polyhaven_rooitou_park_1k.hdr"
NEAR = 32


def errors(level: np.ndarray, exponent: float, truth, picks: np.ndarray) -> tuple[float, float]:
    """(RMS, max) relative luminance error at the output texels ``picks`` (flat indices), with the
    floor 1e-4 of the level's largest luminance."""
    dirs = reference.cube_directions(level.shape[1]).reshape(-1, 3)[picks]
    want = cubemap.luminance(reference.prefilter_reference(truth, exponent, dirs))
    got = cubemap.luminance(level.reshape(-1, 3)[picks].astype(np.float64))
    rel = np.abs(got - want) / np.maximum(want, 1e-4 * float(cubemap.luminance(level).max()))
    return float(np.sqrt(np.mean(rel**2))), float(rel.max())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[128, 256, 512])
    parser.add_argument("--lobes", nargs="+", default=["phong", "blinn"])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--samples", type=int, default=200, help="random texels per level for the accuracy")
    parser.add_argument("--envmap", default=str(ENVMAP))
    parser.add_argument("--ggx", type=int, default=None, metavar="SIZE", help="time GGX against Phong at SIZE")
    parser.add_argument("--ggx-accuracy", type=int, nargs="+", default=None, metavar="SIZE")
    parser.add_argument("--roughness-map", default="gltf", choices=("gltf", "filament"), help="of --ggx")
    args = parser.parse_args()

    import numba

    if args.threads:
        numba.set_num_threads(args.threads)
    print(f"machine : {machine()}")
    print(f"envmap  : {args.envmap}")
    envmap = layouts.load_envmap(args.envmap)
    if args.ggx is not None or args.ggx_accuracy is not None:
        if args.ggx is not None:
            ggx_speed(envmap, args.ggx, args.repeats, args.roughness_map)
        if args.ggx_accuracy is not None:
            ggx_accuracy(envmap, args.ggx_accuracy, args.samples)
        return
    truth = reference.input_texels(envmap)
    near_dir = truth.brightest()
    rng = np.random.default_rng(7)
    rows = []
    first = True
    for size in args.sizes:
        mips = full_chain_length(size)
        sizes = level_sizes(size, mips)
        for lobe in args.lobes:
            exponents = lobes.level_exponents(mips, lobe)
            t0 = time.perf_counter()
            prefilter.prefilter_chain(input_texels(envmap), exponents, sizes)
            cold = time.perf_counter() - t0
            warm = []
            for _ in range(args.repeats):
                stats: list = []
                texels = input_texels(envmap)  # the texels located and summed anew, as in a bake
                t0 = time.perf_counter()
                chain = prefilter.prefilter_chain(texels, exponents, sizes, stats=stats)
                warm.append(time.perf_counter() - t0)
            # CPU time of one thread: robust against other processes on a shared machine
            cpu_one = np.inf
            for _ in range(2):
                texels = input_texels(envmap)
                c0 = time.process_time()
                prefilter.prefilter_chain(texels, exponents, sizes, threads=1)
                cpu_one = min(cpu_one, time.process_time() - c0)
            taps = sum(s["taps"] for s in stats)
            peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
            level_errors = []
            for level, e in zip(chain, exponents):
                dirs = reference.cube_directions(level.shape[1]).reshape(-1, 3)
                random = rng.choice(len(dirs), min(len(dirs), args.samples), replace=False)
                nearest = np.argsort(-(dirs @ near_dir))[:NEAR]
                level_errors.append((errors(level, e, truth, random), errors(level, e, truth, nearest)))
            rows.append(
                (size, lobe, cold, statistics.median(warm), cpu_one, taps, peak_mib, level_errors, stats, first)
            )
            first = False
            print(
                f"  done {size} {lobe}: warm {statistics.median(warm):.3f} s, one-thread CPU {cpu_one:.3f} s",
                flush=True,
            )

    print()
    print(
        f"{'faces':>5} {'lobe':>6} {'levels':>6} {'first call s':>12} {'warm s':>8} {'1-thr CPU s':>11} {'Mtaps':>8} "
        f"{'peak RSS MiB':>12} {'rand RMS':>9} {'rand max':>9} {'near RMS':>9} {'near max':>9}"
    )
    for size, lobe, cold, warm, cpu_one, taps, peak, errs, _stats, was_first in rows:
        note = " (incl. cache load)" if was_first else ""
        print(
            f"{size:5d} {lobe:>6} {len(errs):6d} {cold:12.3f} {warm:8.3f} {cpu_one:11.3f} {taps / 1e6:8.1f} "
            f"{peak:12.0f} {max(r[0] for r, _ in errs):9.2e} {max(r[1] for r, _ in errs):9.2e} "
            f"{max(n[0] for _, n in errs):9.2e} {max(n[1] for _, n in errs):9.2e}{note}"
        )
    print("(warm: median of the calls; errors: the worst level; relative luminance, floor 1e-4 of the level's max)")
    print()
    print("per level: face size, exponent, blocks per face side (0: the input's texels as point taps),")
    print("interpolation factor, taps, and relative error vs the input-texel reference: random texels, the 32")
    print("next to the brightest input texel (RMS / max)")
    for size, lobe, _cold, _warm, _cpu_one, _taps, _peak, errs, stats, _ in rows:
        print(f"  {size} {lobe}")
        for s, ((r_rms, r_max), (n_rms, n_max)) in zip(stats, errs):
            print(
                f"    {s['size']:4d}  e={s['exponent']:8.2f}  blocks={s['blocks']:3d}  x{s['interpolate']}  "
                f"taps={s['taps'] / 1e6:7.2f}M  random {100 * r_rms:.3f}% / {100 * r_max:.3f}%  "
                f"near {100 * n_rms:.3f}% / {100 * n_max:.3f}%"
            )


def ggx_mixtures(size: int, roughness_map: str):
    """(mixtures, sizes, alphas) of levels 1 .. M-1 of a GGX chain of ``size`` faces."""
    mips = full_chain_length(size)
    alphas = lobes.ggx_alpha(lobes.ggx_roughness(mips, roughness_map))[1:]
    return [lobes.ggx_cosine_powers(float(a))[:2] for a in alphas], level_sizes(size, mips)[1:], alphas


def ggx_speed(envmap, size: int, repeats: int, roughness_map: str = "gltf") -> None:
    """Phong and GGX chains of ``size`` faces, alternating, median wall times and their ratio."""
    mips = full_chain_length(size)
    exponents, sizes = lobes.level_exponents(mips, "phong"), level_sizes(size, mips)
    mixtures, ggx_sizes, _ = ggx_mixtures(size, roughness_map)
    prefilter.prefilter_chain(input_texels(envmap), exponents, sizes)  # warm: cache loads, fits
    prefilter.prefilter_mixture_chain(input_texels(envmap), mixtures, ggx_sizes)
    phong, ggx = [], []
    taps = {}
    for _ in range(repeats):
        for name, times in (("phong", phong), ("ggx", ggx)):
            texels = input_texels(envmap)
            stats: list = []
            t0 = time.perf_counter()
            if name == "phong":
                prefilter.prefilter_chain(texels, exponents, sizes, stats=stats)
            else:
                prefilter.prefilter_mixture_chain(texels, mixtures, ggx_sizes, stats=stats)
            times.append(time.perf_counter() - t0)
            taps[name] = sum(s["taps"] for s in stats)
    p, g = statistics.median(phong), statistics.median(ggx)
    print(f"{size} faces, {repeats} alternating pairs (binning included), GGX with --roughness-map {roughness_map}:")
    print(f"  phong chain {p:8.3f} s  {taps['phong'] / 1e6:8.1f} Mtaps  (all {[f'{t:.2f}' for t in phong]})")
    print(f"  ggx chain   {g:8.3f} s  {taps['ggx'] / 1e6:8.1f} Mtaps  (all {[f'{t:.2f}' for t in ggx]})")
    print(f"  ratio ggx / phong = {g / p:.2f} (taps {taps['ggx'] / taps['phong']:.2f})")


def ggx_accuracy(envmap, sizes: list, samples: int) -> None:
    """Per-level RMS / max relative luminance error of the GGX chain against ggx_reference."""
    truth = reference.input_texels(envmap)
    near_dir = truth.brightest()
    rng = np.random.default_rng(7)
    print("GGX chain vs tests/reference.py ggx_reference: per level RMS / max relative luminance error over")
    print(f"{samples} random texels and the {NEAR} next to the brightest input texel (floor 1e-4 of the level's max)")
    for size in sizes:
        for roughness_map in ("gltf", "filament"):
            mixtures, level_n, alphas = ggx_mixtures(size, roughness_map)
            stats: list = []
            t0 = time.perf_counter()
            chain = prefilter.prefilter_mixture_chain(input_texels(envmap), mixtures, level_n, stats=stats)
            seconds = time.perf_counter() - t0
            cells = []
            for level, alpha in zip(chain, alphas):
                dirs = reference.cube_directions(level.shape[1]).reshape(-1, 3)
                pick = rng.choice(len(dirs), min(len(dirs), samples), replace=False)
                pick = np.unique(np.concatenate([pick, np.argsort(-(dirs @ near_dir))[:NEAR]]))
                want = cubemap.luminance(reference.ggx_reference(truth, float(alpha), dirs[pick]))
                got = cubemap.luminance(level.reshape(-1, 3)[pick].astype(np.float64))
                rel = np.abs(got - want) / np.maximum(want, 1e-4 * float(cubemap.luminance(level).max()))
                cells.append(f"{level.shape[1]}: {100 * np.sqrt(np.mean(rel**2)):.3f}/{100 * rel.max():.3f}")
            print(f"  {size:4d} {roughness_map:>8} ({seconds:6.1f} s) " + "  ".join(cells), flush=True)


if __name__ == "__main__":
    main()
