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
    PYTHONPATH=. python bench/bench_khronos.py --lut                  # only the LUT's layout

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
    cmd += ["--lobe", "ggx", "--roughness-map", "gltf", "--mips", str(levels), "--no-normalize", "--quiet", "--force"]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p))
    walls = []
    for _ in range(3):  # the first run fills the numba cache when it is cold; --force: the later ones bake too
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


def split_sum(nv: float, r: float, steps: int = 256) -> tuple[float, float]:
    """The split-sum BRDF terms (scale, bias) at n.v = nv and perceptual roughness r (alpha = r^2):
    the integrals over l of f(l, v) (n.l) (1 - F_c) and f (n.l) F_c for F = F_c + f0 (1 - F_c),
    F_c = (1 - v.h)^5, with the GGX distribution and the height-correlated Smith visibility
    V = 1 / (2 (n.l sqrt(nv^2 (1 - a^2) + a^2) + nv sqrt(nl^2 (1 - a^2) + a^2))), a = alpha.
    A steps x steps midpoint rule over half vectors drawn by the inverse GGX CDF (u -> cos^2
    theta_h = (1 - u) / (1 + (a^2 - 1) u), phi uniform): with dl = 4 (v.h) dh and the density
    D (n.h), each point weighs V (n.l) 4 (v.h) / (n.h)."""
    a2 = r**4
    v = np.array([np.sqrt(max(0.0, 1.0 - nv * nv)), 0.0, nv])
    u, phi = np.meshgrid(
        (np.arange(steps) + 0.5) / steps, (np.arange(steps) + 0.5) * 2.0 * np.pi / steps, indexing="ij"
    )
    nh = np.sqrt((1.0 - u) / (1.0 + (a2 - 1.0) * u))
    sh = np.sqrt(1.0 - nh * nh)
    h = np.stack([sh * np.cos(phi), sh * np.sin(phi), nh], axis=-1)
    vh = h[..., 0] * v[0] + h[..., 1] * v[1] + h[..., 2] * v[2]
    nl = 2.0 * vh * nh - nv
    lit = nl > 0.0
    nl = np.where(lit, nl, 0.0)
    vis = 0.5 / (nl * np.sqrt(nv * nv * (1.0 - a2) + a2) + nv * np.sqrt(nl * nl * (1.0 - a2) + a2))
    g = np.where(lit, vis * nl * 4.0 * vh / nh, 0.0)
    fc = (1.0 - vh) ** 5
    return float(np.mean(g * (1.0 - fc))), float(np.mean(g * fc))


def lut_check(size: int, samples: int) -> None:
    """The sampler's LUT (lut.png, size x size like its cube's faces) against split_sum at 8 x 8
    of its texels, read with both row orders."""
    import OpenImageIO as oiio

    with tempfile.TemporaryDirectory(prefix="bench-khronos-") as tmp:
        grey = pathlib.Path(tmp) / "grey.hdr"
        peer.write_hdr(grey, np.full((8, 16, 3), 0.5, np.float32))
        peer.run(grey, size, samples, keep=tmp)
        buf = oiio.ImageBuf(str(pathlib.Path(tmp) / "lut.png"))
        spec = buf.spec()
        pixels = buf.get_pixels(oiio.UINT8).astype(np.float64) / 255.0
    h, w = pixels.shape[:2]
    print(f"\n## The LUT: {w} x {h}, {spec.nchannels} channels of {spec.format}, {samples} samples")
    worst = {"row 0 = roughness 0 (top)": 0.0, "row 0 = roughness 1 (bottom)": 0.0}
    for row in np.linspace(0, h - 1, 8).astype(int):
        for col in np.linspace(0, w - 1, 8).astype(int):
            nv = max((col + 0.5) / w, 1e-3)
            for name, r in zip(worst, ((row + 0.5) / h, 1.0 - (row + 0.5) / h)):
                scale, bias = split_sum(nv, r)
                worst[name] = max(worst[name], abs(pixels[row, col, 0] - scale), abs(pixels[row, col, 1] - bias))
    for name, value in worst.items():
        print(f"  R = scale, G = bias, columns n.v = (i + 1/2) / {w}, {name}: largest difference {value:.3f}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--samples", type=int, nargs="+", default=[1024], help="the sampler's -sampleCount")
    parser.add_argument("--random", type=int, default=200, help="random output texels per level")
    parser.add_argument("--envmap", default=str(ENVMAP))
    parser.add_argument("--search", action="store_true", help="only the orientation search")
    parser.add_argument("--lut", action="store_true", help="only the LUT's layout against the split-sum integral")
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
    if args.lut:
        lut_check(args.size, args.samples[0])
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
