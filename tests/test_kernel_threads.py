"""The thread driver of the row kernels, and that a kernel compiled cold gives the same bytes as
the same kernel loaded from numba's cache."""

from __future__ import annotations

import pytest

from cubebake.kernels._threads import row_blocks, run_rows
from tests.conftest import cold_and_cached_output


@pytest.mark.parametrize("rows", [0, 1, 5, 16, 97, 6 * 256])
@pytest.mark.parametrize("threads", [1, 2, 3, 8])
def test_row_blocks_cover_every_row_once_in_order(rows, threads):
    blocks = row_blocks(rows, threads, min_rows=4)
    covered = [r for a, b in blocks for r in range(a, b)]
    assert covered == list(range(rows))
    assert all(b > a for a, b in blocks)
    if threads == 1:
        assert len(blocks) <= 1
    elif rows >= 4 * threads * 4:
        assert len(blocks) >= threads  # every thread gets work


def test_run_rows_runs_every_range_and_reraises():
    seen = []
    run_rows(lambda tag, a, b: seen.append((tag, a, b)), 40, "x", row_range=(3, 40))
    assert sorted(r for _, a, b in seen for r in range(a, b)) == list(range(3, 40))

    def fail(a, b):
        raise ValueError(f"rows {a} {b}")

    with pytest.raises(ValueError, match="rows"):
        run_rows(fail, 64)


_CHILD = r"""
import sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from cubebake import cubemap, sh
from cubebake.layouts import EnvMap
from cubebake.resample import to_cube

rng = np.random.default_rng(7)
ll = EnvMap("latlong", (rng.random((32, 64, 3)) ** 6 * 40).astype(np.float32), "latlong", "x", 64, 32)
faces = to_cube(ll, 16)
coeffs = sh.project_sh(faces, 4)
values = sh.eval_sh(coeffs, cubemap.texel_directions(5).reshape(-1, 3))
low = [sh.min_irradiance(sh.irradiance_sh(c), return_direction=True) for c in (coeffs[:9], coeffs)]
lows = b"".join(v.tobytes() + d.tobytes() for v, d in low)
sys.stdout.write((faces.tobytes() + coeffs.tobytes() + values.tobytes() + lows).hex())
"""


@pytest.mark.slow
def test_cold_compiled_and_cached_kernels_give_the_same_bytes(tmp_path):
    """The first process compiles the resample and SH kernels into an empty cache, the second
    loads them from it. (A helper called from a kernel once made the two differ in the last bits
    of order-4 SH: LLVM inlined it when compiling but the cached code called it.)"""
    cold, cached = cold_and_cached_output(_CHILD, tmp_path)
    assert cold == cached
    assert len(cold) > 0
