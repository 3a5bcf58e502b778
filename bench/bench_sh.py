"""Benchmark of cubebake.sh: SH projection and the exact irradiance cube of a 256-face cube.

Standalone: ``PYTHONPATH=. python bench/bench_sh.py [--size 256] [--irradiance-size 32]
[--threads N] [--repeat 5]``. Prints the machine first, then the best (minimum) warm wall time
of each step over the repeats, after one untimed call that compiles (or loads) the kernels.
Target: projection + irradiance cube under 0.2 s warm on 2 cores for 256 faces.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))

# This benchmark's test maps and references use matrix products, after which OpenBLAS's threads
# busy-wait on every core for a while and slow the timed calls that follow (cubebake itself calls
# no BLAS, see cubebake.cubemap.luminance). One BLAS thread keeps the timings clean.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from bench.run import machine  # noqa: E402


def sun_and_sky(n: int) -> np.ndarray:
    """A smooth sky and a small sun of radiance 5e3: (6, n, n, 3) float32."""
    from cubebake import cubemap

    d = cubemap.texel_directions(n)
    sun = np.array([0.4, 0.5, 0.77]) / np.linalg.norm([0.4, 0.5, 0.77])
    sky = np.stack([0.3 + 0.2 * d[..., 1], 0.4 + 0.3 * d[..., 1] ** 2, 0.6 + 0.1 * d[..., 0]], axis=-1)
    sky += 5e3 * (d @ sun > 0.9995)[..., None]
    return sky.astype(np.float32)


def best_of(repeat: int, fn) -> tuple[float, object]:
    times = []
    result = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return min(times), result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=256, help="source face size (default 256)")
    parser.add_argument("--irradiance-size", type=int, default=32, help="irradiance cube face size (default 32)")
    parser.add_argument("--threads", type=int, default=None, help="numba threads (default: all)")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()

    import numba

    if args.threads:
        numba.set_num_threads(args.threads)
    from cubebake import sh

    print(f"machine: {machine()}")
    faces = sun_and_sky(args.size)
    t0 = time.perf_counter()
    coeffs = sh.project_sh(faces)
    sh.irradiance_cube(faces, args.irradiance_size)
    sh.min_irradiance(sh.irradiance_sh(coeffs))
    print(f"first call (compile or cache load): {time.perf_counter() - t0:.3f} s")

    t_proj, coeffs = best_of(args.repeat, lambda: sh.project_sh(faces))
    t_cube, exact = best_of(args.repeat, lambda: sh.irradiance_cube(faces, args.irradiance_size))
    e_lm = sh.irradiance_sh(coeffs)
    t_sh_cube, approx = best_of(args.repeat, lambda: sh.irradiance_cube_from_sh(e_lm, args.irradiance_size))
    t_min, _ = best_of(args.repeat, lambda: sh.min_irradiance(e_lm))
    t_hann, _ = best_of(max(1, args.repeat // 2), lambda: sh.irradiance_sh(coeffs, "hann", 0))
    stats = sh.compare_irradiance(exact, approx)
    n, m = args.size, args.irradiance_size
    print(f"project_sh            {n:4d} faces, order 2:        {t_proj:.4f} s")
    print(f"irradiance_cube       {n:4d} faces -> {m} faces:   {t_cube:.4f} s")
    print(f"  total (target < 0.2 s on 2 cores):             {t_proj + t_cube:.4f} s")
    print(f"irradiance_cube_from_sh          -> {m} faces:   {t_sh_cube:.4f} s")
    print(f"min_irradiance                                   {t_min:.4f} s")
    print(f"irradiance_sh hann, automatic width              {t_hann:.4f} s")
    print(
        f"order-2 SH vs exact (sun 5e3 x sky): rms {stats['rms_relative']:.4f}, "
        f"max {stats['max_relative']:.4f}, max / mean {stats['max_relative_to_mean']:.4f}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
