"""The octahedral chain two ways against the input-texel brute force (docs/octahedral.md).

For every level of ``--shape octahedral`` at SIZE faces: the lobe sums evaluated at the
octahedral texel centres (what a bake does, cubebake.prefilter.octahedral_chain), and the cube chain
at N and at 2N looked up bilinearly there (cubebake.resample.sample_cube_bilinear); each against
tests/reference.py's prefilter_reference at 300 random core texels, relative luminance error
(floor 1e-4 of the level's largest), RMS and max. Prints the wall time of each chain too.

    PYTHONPATH=. python bench/bench_octahedral.py [MAP] [SIZE]
"""

from __future__ import annotations

import sys
import time

import numpy as np

from cubebake import layouts, octahedral, pipeline, prefilter, resample
from cubebake.settings import BakeSettings
from cubebake.texels import bin_texels, input_texels
from tests import reference as R

LUMA = np.array([0.2126, 0.7152, 0.0722])


def _error(got: np.ndarray, want: np.ndarray) -> str:
    yg, yw = got @ LUMA, want @ LUMA
    e = np.abs(yg - yw) / np.maximum(yw, 1e-4 * yw.max())
    return f"{np.sqrt((e**2).mean()):.1e} / {e.max():.1e}"


def _bilinear(cube_level, side, pick):
    core = resample.sample_cube_bilinear(cube_level, octahedral.level_directions(side).reshape(-1, 3)[pick])
    return core.astype(np.float64)


def main(path: str = "sample_envmaps/sun_sky.hdr", size: int = 64) -> None:
    env = layouts.load_envmap(path)
    truth = R.input_texels(env)
    rows = pipeline.level_table(BakeSettings(size=size, shape="octahedral"))
    exponents = [row["exponent"] for row in rows]
    sizes = [row["size"] for row in rows]
    sides = octahedral.level_sides(size, len(rows))
    texels = input_texels(env)
    plan = prefilter.plan_chain(texels, exponents, sizes)
    sums = bin_texels(texels, plan.block_sets, bright=plan.bright)
    t0 = time.perf_counter()
    direct = prefilter.octahedral_chain(plan, sums, texels, sides)
    t1 = time.perf_counter()
    cube = prefilter.filter_chain(plan, sums, texels)
    t2 = time.perf_counter()
    plan2 = prefilter.plan_chain(texels, exponents, [2 * n for n in sizes])
    cube2 = prefilter.filter_chain(plan2, bin_texels(texels, plan2.block_sets, bright=plan2.bright), texels)
    print(f"{path} at {size} faces: direct {t1 - t0:.2f} s, cube chain {t2 - t1:.2f} s")
    print("level (side): direct | cube chain, bilinear | cube chain at 2N, bilinear  (RMS / max)")
    rng = np.random.default_rng(0)
    for m, side in enumerate(sides):
        dirs = octahedral.level_directions(side).reshape(-1, 3)
        pick = rng.choice(len(dirs), min(300, len(dirs)), replace=False)
        want = R.prefilter_reference(truth, exponents[m], dirs[pick])
        got = direct[m][1:-1, 1:-1].reshape(-1, 3)[pick].astype(np.float64)
        print(
            f"{m} ({side}): {_error(got, want)} | {_error(_bilinear(cube[m], side, pick), want)} | "
            f"{_error(_bilinear(cube2[m], side, pick), want)}"
        )


if __name__ == "__main__":
    main(*(sys.argv[1:2] or []), *(int(v) for v in sys.argv[2:3]))
