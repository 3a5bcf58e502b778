"""Benchmark of the BC6H encoding (cubebake.bc6h): encode time and per-level error of a chain.

Standalone: ``PYTHONPATH=. python bench/bench_bc6h.py [--envmap FILE] [--size 256]
[--repeat 5] [--qualities basic,slow]``. Bakes the float chain of the map (rooitou_park by
default, from ``../shared/envmaps``), then for every quality prints the measured error of every
level against the float chain (solid-angle-weighted median, p99 and rms of the relative error
of cubebake.encode, and its largest value, over every texel) and the encode time, at 1 and 2
threads, alternating (1 2 1 2 ...), medians of the repeats; it checks that both thread counts
give the same bytes. The process's CPU time is printed beside each wall time: on a shared machine
the wall time says more about the other processes than about the encoder. Target: basic under 1 s for a 256-face chain on 2 cores.
"""

from __future__ import annotations

import argparse
import pathlib
import statistics
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.run import machine  # noqa: E402

ENVMAP = ROOT.parent / "shared" / "envmaps" / "polyhaven_rooitou_park_1k.hdr"


def float_chain(envmap: pathlib.Path, size: int) -> list:
    import cubebake

    with tempfile.TemporaryDirectory() as out:
        return cubebake.bake(envmap, out, size=size, formats=("exr",), irradiance_size=0).chain


def timed(levels, quality: str, threads: int) -> tuple[float, list]:
    import numba

    from cubebake import bc6h

    numba.set_num_threads(threads)
    start, cpu = time.perf_counter(), time.process_time()
    blocks = bc6h.encode_levels(levels, quality)
    return time.perf_counter() - start, time.process_time() - cpu, blocks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envmap", type=pathlib.Path, default=ENVMAP)
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--qualities", default="veryfast,fast,basic,slow,veryslow")
    args = parser.parse_args()
    if not args.envmap.is_file():
        print(f"bench_bc6h: skipped, {args.envmap} is not there (../shared/envmaps)")
        return
    import numba

    from cubebake import bc6h
    from cubebake.encode import block_errors

    try:
        bc6h.require_encoder()
    except Exception as exc:  # the optional encoder is not installed
        print(f"bench_bc6h: skipped, {exc}")
        return
    print(f"machine: {machine()}")
    levels = float_chain(args.envmap, args.size)
    threads = min(2, numba.config.NUMBA_NUM_THREADS)
    print(
        f"BC6H of {args.envmap.name} at {args.size} faces ({len(levels)} levels), {bc6h.encoder_info('basic')['name']}"
    )
    for quality in args.qualities.split(","):
        times = {1: [], threads: []}
        cpu = {1: [], threads: []}
        reference = None
        for _ in range(args.repeat):
            for t in sorted(times):
                seconds, used, blocks = timed(levels, quality, t)
                times[t].append(seconds)
                cpu[t].append(used)
                data = b"".join(b.tobytes() for b in blocks)
                if reference is None:
                    reference = data
                elif data != reference:
                    raise SystemExit(f"bench_bc6h: {quality} at {t} threads gave other bytes than at 1")
        errors = block_errors(levels, blocks)
        line = ", ".join(
            f"{t} thread{'s' if t > 1 else ''} {statistics.median(v):.3f} s (CPU {statistics.median(cpu[t]):.3f} s)"
            for t, v in times.items()
        )
        print(f"\n{quality}: encode {line} (medians of {args.repeat}, alternating; same bytes)")
        print("  level  size   median      p99      rms      max")
        for e in errors:
            n = levels[e.level].shape[1]
            print(
                f"  {e.level:5d} {n:5d} {100 * e.median:7.3f}% {100 * e.p99:7.3f}% {100 * e.rms:7.3f}% {100 * e.max:7.2f}%"
            )


if __name__ == "__main__":
    main()
