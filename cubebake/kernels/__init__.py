"""All numba code of cubebake: arrays in, arrays out, no I/O, no user-facing errors.

The public, validating wrappers live in the concept modules (``texels``, ``prefilter``, ``sh``,
``resample``); import this package only from them, so that ``cubebake --help`` never loads numba.
Importing it changes nothing in the host process (no environment variable, no numba setting).

Vector width
------------
On CPUs with AVX-512, LLVM (and so numba) emits 256-bit vectors unless told otherwise: its
"prefer-256-bit" tuning default guards against the clock throttling of the first AVX-512 parts.
The prefilter's lane loops keep 16 float32 lanes per quantity, one 512-bit register, and 256-bit
code spills registers: 512-bit code ran a quarter to a third faster on an Intel AVX-512 host and
the same on an AMD one (docs/accuracy-and-speed.md). :func:`prefer_wide_vectors` asks numba
for them. numba has no per-function setting, so it holds for the whole process, and it takes
effect only if no numba function was compiled or loaded before (numba fixes the target machine
then): the ``cubebake`` command calls it first thing; a library user may call
``cubebake.prefer_wide_vectors()`` before anything else uses numba. It is a tuning choice:
results change only in float rounding, and numba's cache (and cubebake's warm-up stamp) keep the
code of each setting apart.
"""

from __future__ import annotations

import os
import sys


def prefer_wide_vectors() -> bool:
    """Set NUMBA_CPU_FEATURES to the host's features plus ``-prefer-256-bit`` where the host has
    AVX-512, unless NUMBA_CPU_NAME or NUMBA_CPU_FEATURES is already set or
    CUBEBAKE_PREFER_256_BIT=1. Returns whether it did. Process-wide (see the module docstring)."""
    if (
        os.environ.get("CUBEBAKE_PREFER_256_BIT", "") not in ("", "0")
        or "NUMBA_CPU_FEATURES" in os.environ
        or "NUMBA_CPU_NAME" in os.environ
    ):
        return False
    import llvmlite.binding as ll

    try:
        features = ll.get_host_cpu_features()
    except RuntimeError:  # LLVM cannot tell on this host: keep numba's default
        return False
    if not features.get("avx512f", False):
        return False
    os.environ["NUMBA_CPU_FEATURES"] = features.flatten() + ",-prefer-256-bit"
    config = sys.modules.get("numba.core.config")
    reload = getattr(config, "reload_config", None)
    if reload is not None:  # numba already imported: let its config see the variable
        reload()
    return True
