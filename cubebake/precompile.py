"""Compile the kernels a bake needs into numba's cache first, in parallel child processes.

Why
---
* Speed. A cold bake (empty numba cache) spends nearly all its time compiling: about 13 s of
  a 14.5 s bake at 256 faces on a 2-core Xeon, half of it the prefilter's ``filter_rows``
  (9.5 to 12 s in all with this step). numba compiles under one lock per process, so one process
  compiles one kernel at a time; child processes that each compile a share use every core.
* Determinism. The bake then loads every kernel from the cache, as every later bake does. A
  process that compiled ``filter_rows`` itself ran code that differed from the cached code in
  the last bits of some texels (up to 1.3e-6 relative; most likely the cold process called the
  separately compiled copies of its callees, the cached code the copies linked into it). With
  this step the first bake on a machine writes the same bytes as the ones after it.

How
---
The kernels are in GROUPS, each with a function that runs them once on tiny inputs through the
same wrappers a bake uses (so with the argument types of a bake: numba caches one compiled
version per signature, and tests/test_precompile.py checks that bakes after this step compile
nothing). :func:`ensure_compiled` looks up each group's kernels in numba's cache index (for this
CPU's code-generation settings) and runs the groups that miss one in ``python -m
cubebake.precompile GROUP ...`` children, split over up to ``workers`` processes by their
measured compile times; the children write numba's cache (numba writes each entry to a temporary
name and renames it) and exit; the calling process then loads from it.

Nothing depends on it: if a child fails or hangs (CHILD_TIMEOUT), or numba cannot cache (no
writable cache folder), or the cache index cannot be read, the bake compiles what it needs in its
own process as before. Layouts other than lat-long and cube inputs (probes) and the lat-long output path use
kernels outside GROUPS, compiled in-process on first use. CUBEBAKE_PRECOMPILE=0 turns the step
off.
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

CHILD_TIMEOUT = 600.0
"""Seconds a bake waits for its compiling children before it stops them and compiles in-process
(a cold compile takes 10 to 30 s on a 2-core Xeon)."""

_CHILD_ENV = "CUBEBAKE_PRECOMPILE_CHILD"
_SWITCH_ENV = "CUBEBAKE_PRECOMPILE"


def _filter_group() -> None:
    """The prefilter's tap kernel (filter_rows and its callees)."""
    from . import cubemap, prefilter
    from .kernels import prefilter as kernels
    from .kernels.texels import TAP_FIELDS

    blocks = 2
    taps = np.zeros((6 * blocks * blocks, TAP_FIELDS), dtype=np.float32)
    taps[:, 3] = 1.0  # unit mean directions (along +x), zero energy
    starts = np.arange(6 * blocks * blocks + 1, dtype=np.int64)
    kernels.filter_level(taps, starts, prefilter.block_edges(blocks), 0.0, cubemap.FACE_AXES, 4, -0.75, 0.5, 8.0,
                         0.1, False, True, *prefilter._no_bright(), np.full(kernels.CUT_CLASSES, 0.1))


def _texels_group() -> None:
    """The one pass over the input's texels (lat-long, cube and probe inputs), the tap records,
    the bright split, the interpolation of smooth levels and the bright irradiance."""
    from . import prefilter, sh, texels
    from .kernels import prefilter as kernels

    pixels = np.ones((8, 16, 3), dtype=np.float32)
    pixels[3, 5] = 1e4  # a bright texel: the split, bright taps, exact bright irradiance
    cube = np.ones((6, 4, 4, 3), dtype=np.float32)
    probe = np.ones((8, 8, 3), dtype=np.float32)
    for source in (texels.texels_of("latlong", pixels, np.eye(3)), texels.cube_texels(cube),
                   texels.texels_of("probe", probe, np.eye(3))):
        bright = prefilter.split_bright(source)
        sums = texels.bin_texels(source, (1, 3), irradiance_size=2, sh_order=2, bright=bright)  # 1: cut from 3
        texels.block_taps(sums.sets[1])
        texels.point_taps(source, 2, bright)
        if bright is not None:
            sh.irradiance_from_sums(sums, 2)
        source.directions(np.arange(2))
    coarse = np.ones((6, 8, 8, kernels.SUMS), dtype=np.float32)
    level = prefilter._interpolate(coarse, 4, 2, 3, add_to=np.zeros((6, 4, 4, kernels.SUMS), dtype=np.float32))
    kernels.divide_level(level)


def _resample_group() -> None:
    """Lat-long inputs to a cube (reduced first when much finer; a bright texel takes the exact
    scatter), cube inputs to a cube (also the EXR writer's levels below the chain)."""
    from .layouts import EnvMap
    from .resample import PREREDUCE, to_cube

    pixels = np.ones((4 * PREREDUCE, 8 * PREREDUCE, 3), dtype=np.float32)
    pixels[5, 7] = 1e4
    latlong = EnvMap("latlong", pixels, "latlong", "precompile", pixels.shape[1], pixels.shape[0])
    to_cube(latlong, 2)  # 4 PREREDUCE rows > PREREDUCE x 2: reduced first
    to_cube(latlong, 8)
    to_cube(EnvMap("cube", np.ones((6, 4, 4, 3), dtype=np.float32), "cube", "precompile", 4, 24), 2)


def _sh_group() -> None:
    """SH evaluation and minimum, and the irradiance cube's quadtree walk."""
    from . import sh

    coeffs = sh.project_sh(np.ones((6, 4, 4, 3), dtype=np.float32), 2)
    irradiance = sh.irradiance_sh(coeffs)
    sh.irradiance_cube_from_sh(irradiance, 2)
    sh.min_irradiance(irradiance, return_direction=True)
    sh.irradiance_cube(np.ones((6, 4, 4, 3), dtype=np.float32), 2)


@dataclass(frozen=True)
class Group:
    """Kernels compiled together: ``kernels`` as (module under cubebake.kernels, name), ``run``
    calls them once, ``seconds`` is their measured cold compile time (2-core Xeon, for the split)."""

    kernels: tuple
    run: Callable[[], None]
    seconds: float


GROUPS = {
    "filter": Group((("prefilter", "filter_rows"),), _filter_group, 11.7),
    "texels": Group((("texels", "texel_faces_rows"), ("texels", "sort_by_face"), ("texels", "luminance_rows"), ("texels", "texel_geometry"),
                     ("texels", "bin_faces_rows"), ("texels", "point_cells_rows"), ("texels", "point_taps_fill"),
                     ("texels", "block_counts_rows"), ("texels", "block_taps_rows"), ("texels", "cut_rows"), ("texels", "bright_irradiance_rows"),
                     ("prefilter", "interpolate_rows"), ("prefilter", "divide_rows")), _texels_group, 5.0),
    "resample": Group((("resample", "latlong_index_coverage"), ("resample", "latlong_reduce_rows"),
                       ("resample", "scatter_bright_latlong_input"), ("resample", "cube_overlap_rows"),
                       ("resample", "latlong_overlap_rows")), _resample_group, 4.8),
    "sh": Group((("sh", "eval_sh_rows"), ("sh", "refine_minima"), ("sh", "cosine_convolve_tiles")), _sh_group, 4.0),
}
"""The kernel groups, with ``seconds`` each group's cold compile in a child of its own (2-core
Xeon, child start-up of about 0.5 s not included)."""


def _is_cached(module: str, name: str) -> bool | None:
    """Whether numba's cache holds a compiled version of cubebake.kernels.<module>.<name> for the
    current source and this CPU's code-generation settings; None when that cannot be told."""
    import importlib

    try:
        dispatcher = getattr(importlib.import_module(f"cubebake.kernels.{module}"), name)
    except Exception:  # caching is off or the module cannot load: do not second-guess numba
        return None
    return dispatcher_cached(dispatcher)


def dispatcher_cached(dispatcher) -> bool | None:
    """Whether the cache index of the ``cache=True`` numba function ``dispatcher`` has an entry
    compiled for this process's code-generation settings; None when that cannot be told.

    numba has no public call for this; it uses numba internals (numba 0.60 to 0.68, guarded by
    tests/test_dependency_assumptions.py, see docs/dependencies.md): ``dispatcher._cache.
    _cache_file._load_index()`` is the index, {} when absent or stale (other source or numba
    version), keyed by tuples (signature, codegen magic tuple, bytecode hashes), and
    ``dispatcher.targetctx.codegen().magic_tuple()`` is this process's magic tuple. The magic
    tuple is looked for anywhere in a key, so a reordered key still works; if anything else
    moved the answer is None and the bake compiles in-process, as without this step.
    """
    try:
        index = dispatcher._cache._cache_file._load_index()
        magic = dispatcher.targetctx.codegen().magic_tuple()
    except Exception:  # numba internals moved, or caching is off: do not second-guess numba
        return None
    if not isinstance(index, dict) or not all(isinstance(key, tuple) for key in index):
        return None
    return any(magic in key for key in index)


def missing_groups() -> list[str]:
    """The names of the GROUPS with a kernel known not to be in numba's cache."""
    return [name for name, group in GROUPS.items()
            if any(_is_cached(module, kernel) is False for module, kernel in group.kernels)]


def split(names, workers: int) -> list[list[str]]:
    """Groups over at most ``workers`` processes, longest first onto the least loaded (LPT)."""
    loads = [[0.0, []] for _ in range(max(1, min(int(workers), len(names))))]
    for name in sorted(names, key=lambda n: -GROUPS[n].seconds):
        least = min(loads, key=lambda load: load[0])
        least[0] += GROUPS[name].seconds
        least[1].append(name)
    return [names for _, names in loads if names]


def _interpreter() -> str | None:
    """sys.executable when it is a Python interpreter (python, python3.11, python.exe, pypy3, ...);
    None in an application that embeds Python (a DCC's sys.executable may be the application
    itself, which must not be started with ``-m``)."""
    name = pathlib.Path(sys.executable or "").name.lower()
    return sys.executable if name.startswith(("python", "pypy")) else None


def ensure_compiled(workers: int) -> list[str]:
    """Compile the GROUPS missing from numba's cache in up to ``workers`` child processes and wait
    for them. Returns the groups that were missing ([] when all were cached, or in a child, or
    with CUBEBAKE_PRECOMPILE=0). Without a Python interpreter to start (see _interpreter), or
    when a child fails, those kernels compile in-process as the bake calls them."""
    if os.environ.get(_CHILD_ENV) or os.environ.get(_SWITCH_ENV, "1") == "0":
        return []
    names = missing_groups()
    python = _interpreter()
    if not names or python is None:
        return names
    root = str(pathlib.Path(__file__).resolve().parent.parent)  # this cubebake, whatever sys.path found it by
    env = dict(os.environ, **{_CHILD_ENV: "1"})
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH", "")) if p)
    children = []
    try:
        for batch in split(names, min(workers, os.cpu_count() or 1)):
            children.append(subprocess.Popen([python, "-m", "cubebake.precompile", *batch], env=env,
                                             stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                             stderr=subprocess.DEVNULL))
        deadline = time.monotonic() + CHILD_TIMEOUT
        for child in children:
            child.wait(timeout=max(deadline - time.monotonic(), 0.0))
    except (OSError, subprocess.TimeoutExpired):  # no interpreter to start, or a child hangs: compile in-process
        pass
    finally:
        for child in children:  # timed out or interrupted: stop the others too
            if child.poll() is None:
                child.kill()
                child.wait()
    return names


def main(argv) -> int:
    """``python -m cubebake.precompile GROUP ...``: compile those groups (all when none given)."""
    unknown = [name for name in argv if name not in GROUPS]
    if unknown:
        print(f"cubebake.precompile: unknown group {unknown[0]!r}; groups: {', '.join(GROUPS)}", file=sys.stderr)
        return 2
    import numba

    numba.set_num_threads(1)  # tiny inputs: no helper threads
    for name in argv or list(GROUPS):
        GROUPS[name].run()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
