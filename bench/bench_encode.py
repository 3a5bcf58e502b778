"""Benchmark of the texel encoders: encode + write the DDS and KTX2 outputs of the prefiltered
chain, every encoding, the numba kernels (cubebake.encode) against the former float64 numpy
path (tests/numpy_encode.py), beside the prefilter's own time.

Bakes ROOT/../shared/envmaps/polyhaven_rooitou_park_1k.hdr at each --sizes (the bake's
``prefilter`` stage time, median of --repeats bakes, and its chain), then for every encoding
times ``cubebake.outputs.write_texture_outputs(..., containers=("dds", "ktx2"))`` (choose R,
encode every level and the MIP-level cube once, measure the decode error, write both files; no
irradiance cube) with each implementation, alternating old and new --repeats times (medians,
ratio old / new). Then the peak traced memory (tracemalloc: every numpy allocation) of one such
call per implementation at the largest size, against the chain's float32 size.

    PYTHONPATH=. python bench/bench_encode.py [--sizes 256 1024] [--repeats 5] [--envmap PATH]
"""

from __future__ import annotations

import argparse
import contextlib
import pathlib
import statistics
import sys
import tempfile
import time
import tracemalloc

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

import numpy_encode  # noqa: E402

from cubebake import encode, outputs, pipeline  # noqa: E402
from cubebake.settings import ENCODINGS  # noqa: E402

ENVMAP = ROOT.parent / "shared" / "envmaps" / "polyhaven_rooitou_park_1k.hdr"
OLD_ENCODINGS = [e for e in ENCODINGS if e != "r11g11b10f"]  # the numpy path predates r11g11b10f


@contextlib.contextmanager
def implementation(name: str):
    """encode.encode_chain (what write_texture_outputs calls) as the numba kernels ("new") or the
    former numpy path ("old")."""
    kept = encode.encode_chain
    if name == "old":  # the numpy path predates bc6h and its quality argument, which it ignores

        def old(levels, encoding, range_=None, bc6h_quality="basic"):
            return numpy_encode.encode_chain(levels, encoding, range_)

        encode.encode_chain = old
    try:
        yield
    finally:
        encode.encode_chain = kept


def write_outputs(chain, encoding: str, folder: str) -> None:
    outputs.write_texture_outputs(folder, "bench", chain, None, encoding, ("dds", "ktx2"))


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[256, 1024])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--envmap", type=pathlib.Path, default=ENVMAP)
    args = parser.parse_args(argv)
    if not args.envmap.is_file():
        print(f"skipping: {args.envmap} is absent (the team's envmaps live in ../shared/envmaps)")
        return 0
    print("## Encode + write DDS and KTX2 (rooitou_park, full chain): numba kernels vs the former numpy path")
    print(f"(seconds, medians of {args.repeats} alternating runs; prefilter = the bake's own stage)")
    chains = {}
    with tempfile.TemporaryDirectory() as tmp:
        for size in args.sizes:
            prefilter = []
            for _ in range(args.repeats if size <= 256 else max(2, args.repeats // 2)):
                timings: dict = {}
                result = pipeline.bake(str(args.envmap), tmp, size=size, timings=timings)
                prefilter.append(timings["prefilter"])
            chain = chains[size] = result.chain
            write_outputs(chain, "rgb10a2", tmp)  # kernels loaded, tables built
            print(f"\n### {size} faces: prefilter {statistics.median(prefilter):.3f} s")
            print(f"{'encoding':<12} {'old s':>8} {'new s':>8} {'old/new':>8} {'new/prefilter':>14}")
            for encoding in ENCODINGS:
                seconds = {"old": [], "new": []}
                for _ in range(args.repeats):
                    for name in ("old", "new") if encoding in OLD_ENCODINGS else ("new",):
                        with implementation(name):
                            start = time.perf_counter()
                            write_outputs(chain, encoding, tmp)
                            seconds[name].append(time.perf_counter() - start)
                new = statistics.median(seconds["new"])
                old = statistics.median(seconds["old"]) if seconds["old"] else float("nan")
                print(
                    f"{encoding:<12} {old:8.3f} {new:8.3f} {old / new:8.2f} {new / statistics.median(prefilter):14.2f}",
                    flush=True,
                )
        size = max(args.sizes)
        chain = chains[size]
        chain_bytes = sum(level.nbytes for level in chain)
        print(
            f"\n### Peak traced memory of one encode + write at {size} faces (chain {chain_bytes / 2**20:.0f} MiB float32)"
        )
        print(f"{'encoding':<12} {'old MiB':>8} {'new MiB':>8} {'new/chain':>10}")
        for encoding in ENCODINGS:
            peaks = {}
            for name in ("old", "new") if encoding in OLD_ENCODINGS else ("new",):
                with implementation(name):
                    tracemalloc.start()
                    write_outputs(chain, encoding, tmp)
                    peaks[name] = tracemalloc.get_traced_memory()[1]
                    tracemalloc.stop()
            old = peaks.get("old", float("nan")) / 2**20
            print(
                f"{encoding:<12} {old:8.0f} {peaks['new'] / 2**20:8.0f} {peaks['new'] / chain_bytes:10.2f}", flush=True
            )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
