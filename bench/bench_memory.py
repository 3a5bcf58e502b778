"""The calibration of cubebake.memory: measured peak resident memory of whole `cubebake bake`
processes against the estimate, at several face sizes and input sizes.

    PYTHONPATH=. python bench/bench_memory.py            # the table of cubebake/memory.py
    PYTHONPATH=. python bench/bench_memory.py --quick    # the 1k rows only

Each row is one warm process (numba cache filled by a first run), measured with
``/usr/bin/time -v`` (its "Maximum resident set size"; ``os.wait4``'s ru_maxrss where there is no
/usr/bin/time); the estimate is ``cubebake.memory.estimate`` with the base a fresh process has
(BASE_BYTES). The 4096 x 2048 and 8192 x 4096 inputs are rooitou_park resized with OpenImageIO,
as bench/run.py makes them.
"""

from __future__ import annotations

import os
import pathlib
import re
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
ENVMAP = ROOT.parent / "shared" / "envmaps" / "polyhaven_rooitou_park_1k.hdr"

ROWS = [  # (input width, face size, extra flags)
    (1024, 8, []),
    (1024, 256, []),
    (1024, 512, []),
    (1024, 1024, []),
    (1024, 2048, []),
    (1024, 2048, ["--format", "exr", "--format", "dds", "--format", "ktx2", "--encoding", "rgba16f"]),
    (1024, 2048, ["--format", "dds", "--encoding", "rgba32f"]),
    (1024, 256, ["--exact"]),
    (1024, 8, ["--irradiance-size", "1024"]),
    (4096, 256, []),
    (4096, 1024, []),
    (4096, 2048, []),
    (4096, 64, ["--exact"]),
    (8192, 8, []),
    (8192, 2048, []),
]


def peak_rss(cmd: list[str], env: dict) -> int:
    """Peak resident memory in bytes of one child process running ``cmd``."""
    if os.path.exists("/usr/bin/time"):
        done = subprocess.run(["/usr/bin/time", "-v", *cmd], env=env, capture_output=True, text=True)
        if done.returncode != 0:
            raise SystemExit(f"bench: {' '.join(cmd)} failed: {done.stderr[-500:]}")
        return int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", done.stderr)[1]) * 1024
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"bench: {' '.join(cmd)} failed")
    return usage.ru_maxrss * 1024


def resized(width: int, folder: str) -> pathlib.Path:
    if width == 1024:
        return ENVMAP
    import OpenImageIO as oiio

    path = pathlib.Path(folder) / f"rooitou_{width}.hdr"
    if not path.exists():
        big = oiio.ImageBufAlgo.resize(oiio.ImageBuf(str(ENVMAP)), roi=oiio.ROI(0, width, 0, width // 2, 0, 1, 0, 3))
        if not big.write(str(path)):
            raise SystemExit(f"bench: cannot write {path}: {big.geterror()}")
    return path


def main(argv: list[str]) -> int:
    if not ENVMAP.is_file():
        print(f"skipping: {ENVMAP} is absent (the team's envmaps live in ../shared/envmaps)")
        return 0
    sys.path.insert(0, str(ROOT))
    from cubebake.layouts import input_extent
    from cubebake.memory import BASE_BYTES, estimate
    from cubebake.settings import BakeSettings

    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p))
    rows = [r for r in ROWS if r[0] == 1024] if "--quick" in argv else ROWS
    print(f"{'input':>12} {'faces':>6}  {'options':<58} {'measured':>9} {'estimate':>9} {'ratio':>6}")
    with tempfile.TemporaryDirectory(prefix="cubebake-memory-") as tmp:
        for width, size, flags in rows:
            path = resized(width, tmp)
            cmd = [
                sys.executable,
                "-m",
                "cubebake",
                "bake",
                str(path),
                "-o",
                os.path.join(tmp, "out"),
                "--size",
                str(size),
                "-q",
                *flags,
            ]
            peak_rss(cmd, env)  # the kernels this bake needs, compiled once
            measured = peak_rss(cmd, env)
            options = {}
            args = list(flags)
            while args:
                flag = args.pop(0).lstrip("-").replace("-", "_")
                if flag == "exact":
                    options["exact"] = True
                elif flag == "format":
                    options.setdefault("formats", []).append(args.pop(0))
                else:
                    value = args.pop(0)
                    options[flag] = int(value) if value.isdigit() else value
            settings = BakeSettings(size=size, **options)
            guess = estimate(input_extent(str(path)), settings, base=BASE_BYTES).peak
            label = f"{width} x {width // 2}"
            print(
                f"{label:>12} {size:6d}  {' '.join(flags):<58} {measured / 2**20:6.0f} MiB {guess / 2**20:5.0f} MiB "
                f"{guess / measured:6.2f}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
