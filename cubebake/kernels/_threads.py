"""Row-parallel drivers for serial ``nogil`` kernels, on Python threads.

Why not ``prange``: numba compiles a ``parallel=True`` function (its parfor lowering and gufunc
wrapper) three to four times slower than the same loop in a serial function (docs/
accuracy-and-speed.md, "Measured design choices"), and a cold first bake pays that for every kernel. A serial kernel compiled
with ``nogil=True`` over a row range ``[row0, row1)``, called from a few Python threads on
disjoint ranges, runs as fast as the prange version (the GIL is released for the whole call).

Determinism: every output row is computed by exactly one call, in the kernel's fixed order; the
split into ranges only decides which thread computes a row, so results are bit-identical at any
thread count. The thread count is numba's (``numba.get_num_threads()``: the bake's ``--threads``
limit, set in the calling thread).
"""

from __future__ import annotations

import itertools
import threading

BLOCKS_PER_THREAD = 16
"""Row ranges per thread: threads take the next free range as they finish one, so ranges of
unequal cost (the +-Y faces, the prefilter's rows near a sun) balance out (4 ranges dealt out in
a fixed pattern left one of two threads idle for a third of a 256-face prefilter)."""


def thread_count() -> int:
    """numba's thread count for the calling thread (the bake's --threads limit)."""
    import numba

    return numba.get_num_threads()


def row_blocks(rows: int, threads: int, min_rows: int = 1) -> list[tuple[int, int]]:
    """Split [0, rows) into contiguous (row0, row1) ranges: BLOCKS_PER_THREAD per thread, each at
    least ``min_rows`` rows (one range when ``threads`` is 1)."""
    count = 1 if threads <= 1 else max(1, min(threads * BLOCKS_PER_THREAD, rows // max(1, min_rows)))
    edges = [rows * k // count for k in range(count + 1)]
    return [(edges[k], edges[k + 1]) for k in range(count) if edges[k + 1] > edges[k]]


def run_rows(kernel, rows: int, *args, min_rows: int = 1, row_range: tuple[int, int] | None = None) -> None:
    """Call ``kernel(*args, row0, row1)`` over disjoint ranges covering [0, rows) (or
    ``row_range``), on up to :func:`thread_count` threads; the kernel writes its own outputs.

    ``min_rows``: smallest range worth a thread (small work runs in the calling thread). Each
    thread takes the next range not yet taken (which thread computes a range does not change its
    result); the calling thread is one of them, the others are started for the call and joined
    before it returns (about 0.1 ms each: no pool outlives a call, nothing is left in the host
    process). Exceptions raised by a call are re-raised here.
    """
    start, stop = row_range if row_range is not None else (0, rows)
    threads = thread_count()
    blocks = [(start + a, start + b) for a, b in row_blocks(stop - start, threads, min_rows)]
    workers = min(threads, len(blocks))
    if workers <= 1:
        for a, b in blocks:
            kernel(*args, a, b)
        return

    taken = itertools.count()  # next() is atomic under the GIL: each range goes to one thread
    errors: list[BaseException] = []

    def share():
        try:
            for k in taken:
                if k >= len(blocks):
                    return
                kernel(*args, *blocks[k])
        except BaseException as err:  # re-raised in the calling thread
            errors.append(err)

    helpers = [threading.Thread(target=share, name="cubebake-rows", daemon=True) for _ in range(workers - 1)]
    for helper in helpers:
        helper.start()
    try:
        share()
    finally:
        for helper in helpers:
            helper.join()  # wait for every share before raising anything
    if errors:
        raise errors[0]
