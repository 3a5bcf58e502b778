"""Benchmark of the GGX chain against a peer, the Khronos glTF-IBL-Sampler (tests/peer_khronos.py,
docs/peer-khronos.md): accuracy against the brute force over the input's texels and wall time.

Bakes ROOT/../shared/envmaps/polyhaven_rooitou_park_1k.hdr (a 1k lat-long with a bright sun) at
--size faces with the sampler (GGX, --samples per texel, R32G32B32A32_SFLOAT, its own
floor(log2 size) levels) and with cubebake (`cubebake bake --lobe ggx --roughness-map gltf --mips
M`, the same level count), and prints the machine, then per level m: the perceptual roughness
r = m / (M - 1), alpha = r^2, and each tool's RMS and max relative luminance error against
tests/reference.ggx_reference at the same output texels (--random random ones and the 32 next to
the brightest input texel, floor 1e-4 of the level's largest luminance); level 0 (the mirror) has
each tool's flux instead (solid-angle-weighted sum of the level vs the input's, luminance). Then
both wall times and their ratio: the sampler's whole process (Vulkan start, pipelines, panorama
to cube, filtering, KTX2) and cubebake's whole `cubebake bake` process with its numba cache warm
(the minimum of two runs after a first one). When cubebake has no GGX lobe yet, it says so and
prints the sampler's rows alone.

    PYTHONPATH=. python bench/bench_khronos.py [--size 256] [--samples 1024] [--random 200] [--envmap PATH]
    PYTHONPATH=. python bench/bench_khronos.py --samples 64 1024      # both sample counts, side by side
    PYTHONPATH=. python bench/bench_khronos.py --cap 4                # the map with its luminance capped at 4 (no sun)
    PYTHONPATH=. python bench/bench_khronos.py --search               # only the orientation search

--search tries all 48 symmetries of the cube as the sampler's frame (tests/peer_khronos.TO_SAMPLER)
on the map with its luminance capped at 4 (its sun removed; --size faces, 256 samples): per
candidate, level 0's median relative difference to the lat-long texel holding each texel centre
and levels 1 to 3's RMS error against the brute force; it prints the five best.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import subprocess
import sys
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as bench_prefilter.py: no busy-waiting BLAS threads

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.run import machine  # noqa: E402
from cubebake.cubemap import luminance  # noqa: E402
from cubebake.layouts import load_envmap  # noqa: E402
from cubebake.settings import LOBES  # noqa: E402
from tests import peer_khronos as peer  # noqa: E402
from tests import reference  # noqa: E402

ENVMAP = ROOT.parent / "shared" / "envmaps" / "polyhaven_rooitou_park_1k.hdr"


def cubebake_ggx(envmap: pathlib.Path, size: int, levels: int, tmp: str) -> tuple[list, float]:
    """cubebake's GGX chain (unnormalized, RGB levels) and the wall time of a warm `cubebake bake` process."""
    import cubebake

    cmd = [sys.executable, "-m", "cubebake", "bake", str(envmap), "-o", os.path.join(tmp, "cli"), "--size", str(size)]
    cmd += ["--lobe", "ggx", "--roughness-map", "gltf", "--mips", str(levels), "--no-normalize", "--quiet"]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p))
    walls = []
    for _ in range(3):  # the first run fills the numba cache when it is cold
        start = time.perf_counter()
        subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        walls.append(time.perf_counter() - start)
    result = cubebake.bake(
        envmap, os.path.join(tmp, "api"), size=size, lobe="ggx", roughness_map="gltf", mips=levels, normalize=False
    )
    return [level[..., :3] for level in result.chain], min(walls[1:])


def search(envmap: pathlib.Path, size: int, random: int) -> None:
    """The orientation search of --search (see the module docstring)."""
    with tempfile.TemporaryDirectory(prefix="bench-khronos-") as tmp:
        capped = peer.capped_hdr(envmap, pathlib.Path(tmp) / "capped.hdr", 4.0)
        pixels = load_envmap(capped).pixels
        truth = reference.input_texels(load_envmap(capped))
        raw = peer.run(capped, size, 256).raw
    rng = np.random.default_rng(7)
    dirs0 = reference.cube_directions(size).reshape(-1, 3)
    want0 = luminance(peer.latlong_texel(pixels, dirs0))
    every = np.arange(len(dirs0))
    picks = [peer.sample_texels(size >> m, truth.brightest(), rng, random) for m in (1, 2, 3)]
    wants = [peer.ggx_truth(truth, (m / (len(raw) - 1)) ** 2, size >> m, f) for m, f in zip((1, 2, 3), picks)]
    rows = []
    for a in peer.cube_symmetries():
        level0 = peer.luminance_at(peer.to_cubebake(raw[0], a), every)
        median = float(np.median(np.abs(level0 - want0) / want0))
        rel = np.concatenate(
            [peer.relative_errors(peer.to_cubebake(raw[m], a), w, f) for m, w, f in zip((1, 2, 3), wants, picks)]
        )
        rows.append((float(np.sqrt(np.mean(rel**2))), median, a))
    rows.sort(key=lambda row: row[0])
    print(f"\n## Orientation search: 48 cube symmetries, {size} faces, 256 samples, luminance capped at 4")
    print(f"{'levels 1-3 RMS':>15} {'level 0 median':>15}  matrix (cubebake d -> sampler)")
    for rms, median, a in rows[:5]:
        mark = "  <- TO_SAMPLER" if np.array_equal(a, peer.TO_SAMPLER) else ""
        print(f"{100 * rms:14.2f}% {100 * median:14.2f}%  {a.tolist()}{mark}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--samples", type=int, nargs="+", default=[1024], help="the sampler's -sampleCount")
    parser.add_argument("--random", type=int, default=200, help="random output texels per level")
    parser.add_argument("--envmap", default=str(ENVMAP))
    parser.add_argument("--search", action="store_true", help="only the orientation search")
    parser.add_argument("--cap", type=float, default=None, help="bake a copy with the luminance capped at this")
    args = parser.parse_args()
    envmap = pathlib.Path(args.envmap)
    print(f"machine: {machine()}")
    if not envmap.is_file():
        print(f"skipping: {envmap} is absent (the team's envmaps live in ../shared/envmaps)")
        return 0
    reason = peer.missing()
    if reason:
        print(f"skipping: {reason}")
        return 0
    if args.search:
        search(envmap, args.size, args.random)
        return 0
    if args.cap is None:
        return compare(envmap, args)
    with tempfile.TemporaryDirectory(prefix="bench-khronos-") as tmp:
        print(f"input  : {envmap} with its luminance capped at {args.cap}")
        return compare(peer.capped_hdr(envmap, pathlib.Path(tmp) / f"{envmap.stem}_capped.hdr", args.cap), args)


def compare(envmap: pathlib.Path, args) -> int:
    """The table of the module docstring for ``envmap``."""

    truth = reference.input_texels(load_envmap(envmap))
    flux_in = float(luminance((truth.radiance * truth.solid_angles[:, None]).sum(axis=0)))
    runs = {}
    for samples in args.samples:
        runs[samples] = peer.run(envmap, args.size, samples)
        print(f"sampler, {samples} samples: {runs[samples].seconds:.2f} s", flush=True)
    first = runs[args.samples[0]]
    count = len(first.levels)
    print(f"envmap : {envmap}\nsampler: gltf-ibl-sampler {peer.VERSION} on {first.device}; {count} levels")

    columns = [(f"khronos {s}", run.levels) for s, run in runs.items()]
    ggx_wall = None
    if "ggx" in LOBES:
        with tempfile.TemporaryDirectory(prefix="bench-khronos-") as tmp:
            chain, ggx_wall = cubebake_ggx(envmap, args.size, count, tmp)
        columns.append(("cubebake", chain))
    else:
        print(
            "cubebake's GGX is missing on this branch (no 'ggx' in cubebake.settings.LOBES): the sampler's rows alone"
        )

    rng = np.random.default_rng(7)
    head = "".join(f" {name + ' RMS':>16} {name + ' max':>16}" for name, _ in columns)
    print(f"\n{'m':>2} {'size':>5} {'r':>6} {'alpha':>7}{head}")
    for m in range(count):
        n = first.levels[m].shape[1]
        if m == 0:
            cells = []
            for _, levels in columns:
                change = float(luminance(peer.flux(levels[0]))) / flux_in - 1.0
                cells.append(f" {'flux ' + format(100 * change, '+.2f') + '%':>16} {'':>16}")
            print(f"{m:2d} {n:5d} {0.0:6.3f} {0.0:7.4f}{''.join(cells)}")
            continue
        flat = peer.sample_texels(n, truth.brightest(), rng, args.random)
        want = peer.ggx_truth(truth, first.alpha[m], n, flat)
        cells = []
        for _, levels in columns:
            rel = peer.relative_errors(levels[m], want, flat)
            cells.append(f" {100 * np.sqrt(np.mean(rel**2)):15.3f}% {100 * rel.max():15.3f}%")
        print(f"{m:2d} {n:5d} {first.roughness[m]:6.3f} {first.alpha[m]:7.4f}{''.join(cells)}")
    print(
        f"(relative luminance error vs tests/reference.ggx_reference at {args.random} random texels per level "
        f"and the 32 next to the brightest input texel; level 0: flux of the level vs the input's, luminance)"
    )
    print()
    for samples, run in runs.items():
        line = f"wall: khronos {samples} samples {run.seconds:.2f} s (whole process; CPU {run.cpu_seconds:.2f} s)"
        if ggx_wall is not None:
            line += (
                f"; cubebake {ggx_wall:.2f} s (whole `cubebake bake` process, warm); ratio {run.seconds / ggx_wall:.2f}"
            )
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
