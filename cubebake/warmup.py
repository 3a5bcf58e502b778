"""The compiled kernels as an artifact cubebake owns: ``cubebake warmup`` compiles them into
numba's cache and writes a stamp beside it; a bake reads the stamp and warms up first, once, when
it is missing or stale.

Why
---
* Speed. A cold bake (empty numba cache) spends nearly all its time compiling, and numba compiles
  one function at a time per process: child processes that each compile a share of the kernels
  use every core.
* Determinism. A process that compiled the prefilter kernel itself ran code that differed from
  the cached code in the last bits of some texels (up to 1.3e-6 relative). Warmed up first, a
  bake loads every kernel from the cache as every later bake does, so the first bake on a
  machine writes the same bytes as the ones after it.

The stamp
---------
``cubebake-kernels-<key>.json`` in the cache folder (:func:`cache_folder`, :func:`stamp_path`): cubebake's version, numba's
and llvmlite's, Python's, the CPU name and features numba compiles for (with NUMBA_CPU_NAME /
NUMBA_CPU_FEATURES as set), and the name, size, modification time and sha256 of every kernel
source file (numba keys its cache on the first two). It is valid when all of that matches this
process. Nothing here reads numba's private structures: numba decides by itself what its cache
holds; the stamp only says that cubebake's warm-up ran for exactly these sources, versions and
CPU settings, into this folder.

How
---
GROUPS are the kernels in sets of about equal compile time, each with a function that calls
them once on tiny inputs through the public functions a bake calls (so with a bake's argument
types: numba caches one compiled version per signature; tests/test_warmup.py checks that a bake
after a warm-up compiles nothing). :func:`warm_up` runs the groups in ``python -m
cubebake.warmup --child PID GROUP ...`` children spread over up to ``workers`` processes by their measured
compile times, waits at most CHILD_TIMEOUT for them (a child never outlives the process that
started it: it is killed with its parent on Linux, and on any error or interruption of the
parent), and writes the stamp. Without a Python interpreter to start (an application embedding
Python), or when a child fails, the groups are compiled in the calling process instead.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import pathlib
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable

import numpy as np

from .machine import cores

STAMP_PREFIX = "cubebake-kernels"

CHILD_TIMEOUT = 300.0
"""Seconds a warm-up waits for its compiling children before it stops them and compiles in its own
process (a cold compile takes 15 to 30 s on 2 cores)."""

SECONDS_HINT = "15 to 30 s on 2 cores"
"""How long a warm-up usually takes, for the message a first bake prints."""

_CHILD_FLAG = "--child"


def kernel_sources() -> list[pathlib.Path]:
    """The kernel source files: every module of cubebake.kernels."""
    return sorted((pathlib.Path(__file__).resolve().parent / "kernels").glob("*.py"))


def cache_folder() -> pathlib.Path:
    """Where numba caches the kernels and cubebake keeps the stamp: NUMBA_CACHE_DIR when set, else
    the kernels' ``__pycache__`` folder (numba's own choice for a writable package), else a
    per-user folder (numba falls back to one of its own when the package is read-only; the stamp
    then lives apart from numba's files)."""
    import numba

    if numba.config.CACHE_DIR:
        return pathlib.Path(numba.config.CACHE_DIR)
    beside = pathlib.Path(__file__).resolve().parent / "kernels" / "__pycache__"
    if os.access(beside if beside.exists() else beside.parent, os.W_OK):
        return beside
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return pathlib.Path(root) / "cubebake"


def stamp_path() -> pathlib.Path:
    """The stamp of this process's CPU settings: ``cubebake-kernels-<8 hex digits>.json`` (numba
    keeps the code of every CPU setting apart, and so do the stamps: the command line, which asks
    for 512-bit vectors on AVX-512 CPUs, and a library user who does not, each keep theirs)."""
    key = hashlib.sha256(json.dumps(_cpu(), sort_keys=True).encode()).hexdigest()[:8]
    return cache_folder() / f"{STAMP_PREFIX}-{key}.json"


def _cpu() -> dict:
    import llvmlite
    import llvmlite.binding as ll

    try:
        features = ll.get_host_cpu_features().flatten()
    except RuntimeError:  # LLVM cannot tell on this host
        features = ""
    return {
        "name": ll.get_host_cpu_name(),
        "features": features,
        "llvmlite": llvmlite.__version__,
        "NUMBA_CPU_NAME": os.environ.get("NUMBA_CPU_NAME", ""),
        "NUMBA_CPU_FEATURES": os.environ.get("NUMBA_CPU_FEATURES", ""),
    }


def current_stamp() -> dict:
    """What the stamp must say for this process (see the module docstring)."""
    import numba

    from . import __version__

    sources = []
    for path in kernel_sources():
        data = path.read_bytes()
        info = path.stat()
        sources.append(
            {
                "file": path.name,
                "size": info.st_size,
                "mtime_ns": info.st_mtime_ns,
                "sha256": hashlib.sha256(data).hexdigest(),
            }
        )
    return {
        "cubebake": __version__,
        "numba": numba.__version__,
        "python": platform.python_version(),
        "cpu": _cpu(),
        "sources": sources,
    }


def read_stamp() -> dict | None:
    """The stamp in the cache folder, or None when there is none or it cannot be read."""
    try:
        return json.loads(stamp_path().read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def is_warm() -> bool:
    """Whether the stamp matches this process: the kernels were warmed up for these sources,
    versions and CPU settings."""
    return read_stamp() == current_stamp()


def write_stamp() -> pathlib.Path:
    """Write the stamp of this process atomically (temporary name, then rename); returns its path."""
    path = stamp_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(current_stamp(), fh, indent=1, sort_keys=True)
        os.replace(tmp, path)
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise
    return path


# -- the groups -------------------------------------------------------------------------------------


def _filter_group() -> None:
    """The prefilter's tap kernel (filter_rows and its callees)."""
    from . import prefilter, texels
    from .kernels.texels import TAP_FIELDS

    blocks = 2
    records = np.zeros((6 * blocks * blocks, TAP_FIELDS), dtype=np.float32)
    records[:, 3] = 1.0  # unit mean directions (along +x), zero energy
    starts = np.arange(6 * blocks * blocks + 1, dtype=np.int64)
    level = prefilter.LevelPlan(
        size=4, exponent=8.0, cos_cut=0.1, blocks=blocks, wide=False, moments=True, bright_cos_cut=0.1
    )
    prefilter.filter_level(prefilter.TapSet(records, starts, texels.block_edges(blocks), 0.0), level)


def _texels_group() -> None:
    """The one pass over the input's texels (lat-long, cube and probe inputs), the tap records,
    the bright split, the interpolation of smooth levels and the bright irradiance."""
    from . import prefilter, sh, texels
    from .kernels.prefilter import SUMS

    pixels = np.ones((8, 16, 3), dtype=np.float32)
    pixels[3, 5] = 1e4  # a bright texel: the split, bright taps, exact bright irradiance
    cube = np.ones((6, 4, 4, 3), dtype=np.float32)
    probe = np.ones((8, 8, 3), dtype=np.float32)
    for source in (
        texels.texels_of("latlong", pixels, np.eye(3)),
        texels.cube_texels(cube),
        texels.texels_of("probe", probe, np.eye(3)),
    ):
        bright = prefilter.split_bright(source)
        sums = texels.bin_texels(source, (1, 3), irradiance_size=2, sh_order=2, bright=bright)  # 1: cut from 3
        texels.block_taps(sums.sets[1])
        texels.point_taps(source, 2, bright)
        if bright is not None:
            sh.irradiance_from_sums(sums, 2)
        source.directions(np.arange(2))
    coarse = np.ones((6, 8, 8, SUMS), dtype=np.float32)
    prefilter.divide_sums(
        prefilter.interpolate_sums(coarse, 4, 2, 3, add_to=np.zeros((6, 4, 4, SUMS), dtype=np.float32))
    )


def _resample_group() -> None:
    """Lat-long inputs to a cube (reduced first when much finer; a bright texel takes the exact
    scatter), cube inputs to a cube (also the EXR writer's levels below the chain)."""
    from .layouts import EnvMap
    from .resample import PREREDUCE, to_cube

    pixels = np.ones((4 * PREREDUCE, 8 * PREREDUCE, 3), dtype=np.float32)
    pixels[5, 7] = 1e4
    latlong = EnvMap("latlong", pixels, "latlong", "warmup", pixels.shape[1], pixels.shape[0])
    to_cube(latlong, 2)  # 4 PREREDUCE rows > PREREDUCE x 2: reduced first
    to_cube(latlong, 8)
    to_cube(EnvMap("cube", np.ones((6, 4, 4, 3), dtype=np.float32), "cube", "warmup", 4, 24), 2)


def _sh_group() -> None:
    """SH evaluation and minimum, and the irradiance cube's quadtree walk."""
    from . import sh

    coeffs = sh.project_sh(np.ones((6, 4, 4, 3), dtype=np.float32), 2)
    irradiance = sh.irradiance_sh(coeffs)
    sh.irradiance_cube_from_sh(irradiance, 2)
    sh.min_irradiance(irradiance, return_direction=True)
    sh.irradiance_cube(np.ones((6, 4, 4, 3), dtype=np.float32), 2)


def _preview_group() -> None:
    """The preview's cube sampler (trilinear, seamless), with and without a stored MIP level."""
    import pathlib

    from . import preview

    levels = [np.ones((6, 2, 2, 3), dtype=np.float32), np.ones((6, 1, 1, 3), dtype=np.float32)]
    stored = [np.zeros((6, 2, 2), dtype=np.float32), np.ones((6, 1, 1), dtype=np.float32)]
    view = preview.BakeView(levels, stored, np.ones(3), np.zeros((9, 3)), [], pathlib.Path("warmup"), "", "")
    directions = np.ones((2, 2, 3))
    preview.sample_cube(view, directions, np.zeros((2, 2)), np.zeros((2, 2)))
    preview.sample_cube(view, directions, np.zeros((2, 2)))


def _encode_group() -> None:
    """The texel encoders: one pass per level that encodes and measures the decode error, the
    clip statistics of a chain, plain encoding (the MIP-level cube) and the auto range's samples."""
    from . import encode

    chain = [np.full((6, n, n, 4), 0.5, dtype=np.float32) for n in (4, 2, 1)]
    chain[0][0, 0, 0, :3] = 100.0  # something to clip
    encode.encode_chain(chain, "rgb10a2")  # scaled, auto range, the separate R8 cube
    encode.encode_chain(chain, "rgba16f")


def _envbrdf_group() -> None:
    """The split-sum quadrature of ``cubebake envbrdf`` (one kernel for every model and visibility)."""
    from . import envbrdf

    envbrdf.split_sum(np.array([0.5]), np.array([8.0]), "blinn", "implicit")


@dataclasses.dataclass(frozen=True)
class Group:
    """Kernels compiled together: ``run`` calls them once, ``seconds`` is their cold compile time
    in a child of its own (2-core machine, child start-up not included: for the split)."""

    run: Callable[[], None]
    seconds: float


GROUPS = {
    "filter": Group(_filter_group, 8.4),
    "texels": Group(_texels_group, 9.0),
    "resample": Group(_resample_group, 4.3),
    "sh": Group(_sh_group, 3.9),
    "preview": Group(_preview_group, 1.0),
    "encode": Group(_encode_group, 4.0),  # 7.8 s measured on a 2-core machine running ~5 other jobs
    "envbrdf": Group(_envbrdf_group, 5.0),
}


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


@dataclasses.dataclass(frozen=True)
class WarmUp:
    """What :func:`warm_up` did: seconds, the groups compiled, how (``children`` or ``in-process``,
    with the reason when the children could not do it), and the stamp's path."""

    seconds: float
    groups: tuple
    how: str
    stamp: pathlib.Path


def warm_up(workers: int | None = None) -> WarmUp:
    """Compile every group into numba's cache in up to ``workers`` child processes (default: every
    core), then write the stamp."""
    start = time.perf_counter()
    names = list(GROUPS)
    workers = max(1, int(workers or cores()))
    how = _in_children(names, workers)
    if how != "children":
        for name in names:  # compiled in this process: loaded from the cache by later ones
            GROUPS[name].run()
    path = write_stamp()
    return WarmUp(seconds=time.perf_counter() - start, groups=tuple(names), how=how, stamp=path)


SWITCH = "CUBEBAKE_WARMUP"
"""CUBEBAKE_WARMUP=0: bakes never warm up; each compiles what it misses in its own process."""


def ensure_warm(workers: int | None = None, notify: Callable[[str], None] | None = None) -> WarmUp | None:
    """Warm up when the stamp is missing or stale (:func:`is_warm`), telling ``notify`` (one line
    each: before, and when the children could not do it); None when it was warm (or
    CUBEBAKE_WARMUP=0)."""
    if os.environ.get(SWITCH, "1") == "0" or is_warm():
        return None
    notify = notify or (lambda line: print(line, file=sys.stderr, flush=True))
    notify(
        f"cubebake: compiling the kernels for this machine, once (usually {SECONDS_HINT}; "
        f"later bakes load them at once)"
    )
    done = warm_up(workers)
    if done.how != "children":
        notify(f"cubebake: warning: compiled {done.how}")
    return done


def _in_children(names: list[str], workers: int) -> str:
    """Run the groups in children; "children" when they all succeeded, else the reason."""
    python = _interpreter()
    if python is None:
        return "in-process: no Python interpreter to start (Python embedded in an application)"
    root = str(pathlib.Path(__file__).resolve().parent.parent)  # this cubebake, whatever sys.path found it by
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH", "")) if p))
    children = []
    try:
        for batch in split(names, workers):
            log = tempfile.TemporaryFile()
            child = subprocess.Popen(
                [python, "-m", "cubebake.warmup", _CHILD_FLAG, str(os.getpid()), *batch],
                env=env,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
            )
            children.append((child, log))
        deadline = time.monotonic() + CHILD_TIMEOUT
        for child, log in children:
            try:
                code = child.wait(timeout=max(deadline - time.monotonic(), 0.0))
            except subprocess.TimeoutExpired:
                return f"in-process: a compiling child did not finish within {CHILD_TIMEOUT:.0f} s"
            if code != 0:
                log.seek(0)
                last = log.read().decode("utf-8", "replace").strip().splitlines()[-1:] or ["no output"]
                return f"in-process: a compiling child failed with exit code {code} ({last[0][-200:]})"
        return "children"
    except OSError as err:
        return f"in-process: cannot start a compiling child ({err})"
    finally:
        for child, log in children:  # finished, failed, timed out or interrupted: none is left running
            if child.poll() is None:
                child.kill()
                child.wait()
            log.close()


def _die_with_parent(parent: int) -> None:
    """In a child of process ``parent``: be killed when it dies (Linux prctl PR_SET_PDEATHSIG);
    elsewhere a thread checks that it is still there. Exits at once when it died already (before
    the call: the child was started moments before)."""
    import signal
    import threading

    if os.getppid() != parent:
        os._exit(1)
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
        if os.getppid() != parent:  # the parent died before the call
            os._exit(1)
        return

    def watch():
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(0.5)

    threading.Thread(target=watch, daemon=True).start()


def main(argv) -> int:
    """``python -m cubebake.warmup --child PARENT_PID GROUP ...``: compile those groups (a warm-up's
    child)."""
    if len(argv) < 2 or argv[0] != _CHILD_FLAG or not argv[1].isdigit():
        print("cubebake.warmup: run `cubebake warmup`; this module's entry point is for its children", file=sys.stderr)
        return 2
    unknown = [name for name in argv[2:] if name not in GROUPS]
    if unknown:
        print(f"cubebake.warmup: unknown group {unknown[0]!r}; groups: {', '.join(GROUPS)}", file=sys.stderr)
        return 2
    _die_with_parent(int(argv[1]))
    import numba

    numba.set_num_threads(1)  # tiny inputs: no helper threads
    for name in argv[2:]:
        GROUPS[name].run()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
