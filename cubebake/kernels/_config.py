"""numba options, set in this one place.

``cache=True`` stores compiled kernels next to the sources (``__pycache__``); when the package
directory is read-only numba falls back to a per-user cache folder by itself, and the environment
variable ``NUMBA_CACHE_DIR`` moves the cache anywhere (set it before cubebake is imported).

fastmath is limited to the flags that allow reassociation and contraction inside a single
output texel's sum; no flag that assumes finite values is used, because inputs are checked for
NaN / Inf before any kernel runs and kernels must never hide one.
"""

from __future__ import annotations

FASTMATH = {"contract", "arcp", "reassoc", "nsz"}

JIT = dict(cache=True, nogil=True, fastmath=FASTMATH)
"""Options for the kernels (for ``numba.njit``, which is always nopython). No kernel uses
``parallel=True``: they are serial row kernels run on threads by :mod:`cubebake.kernels._threads`,
which compile 3-4x faster than prange drivers (docs/accuracy-and-speed.md)."""

ENCODE_JIT = dict(cache=True, nogil=True, error_model="numpy")
"""Options for the texel encoders (cubebake.kernels.encode): no fastmath at all. Their bytes must
equal the float64 numpy definitions bit for bit, and ``contract`` (a * b + c fused into one FMA,
one rounding instead of two) or ``reassoc`` change the last bit of an intermediate, which moves a
value sitting on a code's rounding boundary to the next code. ``error_model="numpy"``: a division
never raises (none divides by zero) and the loop needs no exception checks."""
