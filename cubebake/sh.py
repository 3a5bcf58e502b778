"""Diffuse lighting: real spherical harmonics, irradiance SH and diffuse irradiance cubes.

Everything follows R. Ramamoorthi and P. Hanrahan, "An Efficient Representation for Irradiance
Environment Maps", SIGGRAPH 2001 (below: RH2001), in the cube frame of :mod:`cubebake.cubemap`.

Arrays
------
faces : ndarray (6, N, N, 3) float32, linear radiance (any non-negative unit, e.g. W sr^-1 m^-2),
    the cube convention of cubemap.py.
L_lm : ndarray (n_coeffs, 3) float64, radiance SH coefficients, n_coeffs = (order + 1)^2, row
    k = l^2 + l + m (l = 0..order, m = -l..l), columns R, G, B. Units: radiance x sr^(1/2)
    (a constant radiance c gives L_00 = c sqrt(4 pi)).
E_lm : ndarray (n_coeffs, 3) float64, irradiance SH coefficients (E_lm = w_l A_l L_lm), so that
    E(n) = sum_lm E_lm Y_lm(n) is the irradiance (radiance x sr) on a surface of normal n.

Basis
-----
Real SH in the cube frame, (x, y, z) the components of the unit direction (:data:`BASIS_FORMULAS`):

    Y00 = 0.282095            Y1-1 = 0.488603 y        Y10 = 0.488603 z      Y11 = 0.488603 x
    Y2-2 = 1.092548 xy        Y2-1 = 1.092548 yz       Y20 = 0.315392 (3z^2 - 1)
    Y21 = 1.092548 xz         Y22 = 0.546274 (x^2 - y^2)

(the printed constants are roundings of sqrt(1/(4 pi)), sqrt(3/(4 pi)), sqrt(15/(4 pi)),
sqrt(5/(16 pi)), sqrt(15/(16 pi))). Bands 3 and 4 continue the same convention: z is the polar
axis, Y_lm ~ cos(m phi) for m > 0 and sin(|m| phi) for m < 0 with phi measured from +x towards
+y, associated Legendre functions without the Condon-Shortley phase, orthonormal over the sphere
(the recurrences are in :func:`cubebake.kernels.sh.sh_basis_into`).

Typical use (the bake: one pass over the input's texels, cubebake.texels.bin_texels)
-------------------------------------------------------------------------------------
    sums = bin_texels(texels, irradiance_size=FINE_SOURCE_SIZE, sh_order=order, bright=...)
    coeffs = coefficients(sums)                              # L_lm of the NOT normalized input
    average = sums.average                                   # = coeffs[0] * Y00 (sum Omega = 4 pi)
    e_lm = irradiance_sh(coeffs, window, window_param)
    stats = compare_irradiance(irradiance_from_sums(sums, size), irradiance_cube_from_sh(e_lm, size))
    sidecar["sh"] = sh_sidecar(coeffs, average, order, window, window_param, stats)

(``project_sh(texels)`` and ``irradiance_cube(texels)`` do the same one step at a time.)
Everything is linear in the radiance: the irradiance cube of the normalized input is
irradiance_from_sums(...) / average per channel.

References
----------
R. Ramamoorthi, P. Hanrahan, "An Efficient Representation for Irradiance Environment Maps",
    Proc. SIGGRAPH 2001, 497-500 (eqs. 3, 7-9, 12-13).
R. Ramamoorthi, P. Hanrahan, "On the relationship between radiance and irradiance: determining
    the illumination from images of a convex Lambertian object", JOSA A 18(10), 2001 (the
    Funk-Hecke derivation of A_l).
J. Arvo, "Applications of Irradiance Tensors to the Simulation of Non-Lambertian Phenomena",
    SIGGRAPH 1995 (the vector solid angle of a polygon, after J. H. Lambert 1760).
P.-P. Sloan, "Stupid Spherical Harmonics (SH) Tricks", GDC 2008 (windowing to reduce ringing).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from . import cubemap
from .errors import InputError, SettingsError
from .settings import MAX_SH_ORDER, SH_WINDOWS

SH_BASIS_NAME = "real-sh-rh2001"
"""Short name of the basis above, written to the sidecar."""

MIN_SEARCH_SIZE = 64
"""Face size of the cube of directions that :func:`min_irradiance` samples before refining."""

FINE_SOURCE_SIZE = 64
"""Face size of the grid :func:`irradiance_cube` bins the input's texels on: a balance of speed
(the cost grows about 2.5 x per doubling) and fidelity (a finer grid changes the result only in
each normal's horizon band, by at most sum_straddling E_q sin(rho_q), and the sun's excess is
exact at any grid)."""

CACHE_LIMIT = 256
"""Quadtree geometry tables are cached for face sizes up to this."""


def n_coeffs(order: int) -> int:
    """Number of SH coefficients of bands 0..order: (order + 1)^2."""
    return (order + 1) * (order + 1)


def sh_index(l: int, m: int) -> int:
    """Row of coefficient (l, m) in an L_lm / E_lm array: l^2 + l + m."""
    return l * l + l + m


def _check_order(order) -> int:
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 0 <= order <= MAX_SH_ORDER:
        raise SettingsError(
            f"SH order must be a whole number 0 .. {MAX_SH_ORDER}, got {order!r}",
            fix=f"pass --sh-order between 0 and {MAX_SH_ORDER}",
        )
    return int(order)


def _order_of(coeffs: np.ndarray) -> int:
    count = coeffs.shape[0]
    order = math.isqrt(count) - 1
    if coeffs.ndim != 2 or n_coeffs(order) != count or order > MAX_SH_ORDER:
        raise ValueError(
            f"SH coefficients must have shape ((order + 1)^2, C) with order <= {MAX_SH_ORDER}, got {coeffs.shape}"
        )
    return order


@functools.cache
def _normalization(order: int) -> np.ndarray:
    """K_lm (times sqrt 2 for m != 0) per coefficient row: shape (n_coeffs,), float64, read-only."""
    norm = np.empty(n_coeffs(order))
    for l in range(order + 1):
        for m in range(-l, l + 1):
            am = abs(m)
            k = math.sqrt((2 * l + 1) / (4.0 * math.pi) * math.factorial(l - am) / math.factorial(l + am))
            norm[sh_index(l, m)] = k if m == 0 else math.sqrt(2.0) * k
    norm.setflags(write=False)
    return norm


# The Cartesian form of every basis function (unit x, y, z), in row order, for the sidecar and the
# documentation. Constants are exact expressions; the strings print them to 6 decimals.
_BASIS_TABLE = (
    (0, 0, math.sqrt(1 / (4 * math.pi)), ""),
    (1, -1, math.sqrt(3 / (4 * math.pi)), "y"),
    (1, 0, math.sqrt(3 / (4 * math.pi)), "z"),
    (1, 1, math.sqrt(3 / (4 * math.pi)), "x"),
    (2, -2, math.sqrt(15 / (4 * math.pi)), "xy"),
    (2, -1, math.sqrt(15 / (4 * math.pi)), "yz"),
    (2, 0, math.sqrt(5 / (16 * math.pi)), "(3z^2 - 1)"),
    (2, 1, math.sqrt(15 / (4 * math.pi)), "xz"),
    (2, 2, math.sqrt(15 / (16 * math.pi)), "(x^2 - y^2)"),
    (3, -3, 0.25 * math.sqrt(35 / (2 * math.pi)), "y (3x^2 - y^2)"),
    (3, -2, 0.5 * math.sqrt(105 / math.pi), "xyz"),
    (3, -1, 0.25 * math.sqrt(21 / (2 * math.pi)), "y (5z^2 - 1)"),
    (3, 0, 0.25 * math.sqrt(7 / math.pi), "z (5z^2 - 3)"),
    (3, 1, 0.25 * math.sqrt(21 / (2 * math.pi)), "x (5z^2 - 1)"),
    (3, 2, 0.25 * math.sqrt(105 / math.pi), "z (x^2 - y^2)"),
    (3, 3, 0.25 * math.sqrt(35 / (2 * math.pi)), "x (x^2 - 3y^2)"),
    (4, -4, 0.75 * math.sqrt(35 / math.pi), "xy (x^2 - y^2)"),
    (4, -3, 0.75 * math.sqrt(35 / (2 * math.pi)), "yz (3x^2 - y^2)"),
    (4, -2, 0.75 * math.sqrt(5 / math.pi), "xy (7z^2 - 1)"),
    (4, -1, 0.75 * math.sqrt(5 / (2 * math.pi)), "yz (7z^2 - 3)"),
    (4, 0, 3 / 16 * math.sqrt(1 / math.pi), "(35z^4 - 30z^2 + 3)"),
    (4, 1, 0.75 * math.sqrt(5 / (2 * math.pi)), "xz (7z^2 - 3)"),
    (4, 2, 3 / 8 * math.sqrt(5 / math.pi), "(x^2 - y^2)(7z^2 - 1)"),
    (4, 3, 0.75 * math.sqrt(35 / (2 * math.pi)), "xz (x^2 - 3y^2)"),
    (4, 4, 3 / 16 * math.sqrt(35 / math.pi), "(x^4 - 6x^2y^2 + y^4)"),
)


def basis_formulas(order: int = 2) -> list[str]:
    """The basis functions of bands 0..order as strings, e.g. ``"Y1-1 = 0.488603 y"``, in row order."""
    order = _check_order(order)
    out = []
    for l, m, const, poly in _BASIS_TABLE[: n_coeffs(order)]:
        out.append(f"Y{l}{m} = {const:.6f}" + (f" {poly}" if poly else ""))
    return out


BASIS_FORMULAS = tuple(basis_formulas(MAX_SH_ORDER))
"""All (MAX_SH_ORDER + 1)^2 basis functions as strings, in row order."""


def _check_cube(faces) -> np.ndarray:
    """Validate a cube (6, N, N, 3) of finite values; return it as C-contiguous float32."""
    arr = np.asarray(faces)
    if arr.ndim != 4 or arr.shape[0] != 6 or arr.shape[1] != arr.shape[2] or arr.shape[1] < 1 or arr.shape[3] != 3:
        raise ValueError(f"faces must have shape (6, N, N, 3), got {arr.shape}")
    if not np.issubdtype(arr.dtype, np.floating):
        raise ValueError(f"faces must be floating point (float32), got {arr.dtype}")
    arr = np.ascontiguousarray(arr, dtype=np.float32)
    if not np.isfinite(arr).all():
        raise InputError(
            "the environment contains NaN or infinite texels", fix="repair the source image (or clamp it) before baking"
        )
    return arr


# ---------------------------------------------------------------------------------------------
# Projection


@functools.lru_cache(maxsize=8)
def sh_of_moments(order: int) -> np.ndarray:
    """(n_coeffs, P) float64 C with Y_lm(d) = sum_k C[lm, k] d^powers[k] for unit d.

    Each real SH of band l <= order is a polynomial of degree l in the direction's components,
    so L_lm = sum_j L_j Omega_j Y_lm(d_j) = sum_k C[lm, k] M_k with the moments
    M_k = sum_j L_j Omega_j d_j^powers[k], exactly (to float64 rounding). C is built by running
    the recurrences of cubebake.kernels.sh.sh_basis_into on polynomials (dicts of exponents to
    coefficients) instead of numbers: (x + i y)^m for sin^m(theta) (cos m phi, sin m phi) and the
    three-term recurrence of Pbar_l^m(z), times the normalization K_lm (sqrt 2 K_lm for m != 0)."""
    from .texels import sh_powers

    def times(p, q):
        out = {}
        for (a1, b1, c1), u in p.items():
            for (a2, b2, c2), v in q.items():
                key = (a1 + a2, b1 + b2, c1 + c2)
                out[key] = out.get(key, 0.0) + u * v
        return out

    def plus(p, q, u=1.0, v=1.0):
        out = {k: u * c for k, c in p.items()}
        for k, c in q.items():
            out[k] = out.get(k, 0.0) + v * c
        return out

    x, y, z = {(1, 0, 0): 1.0}, {(0, 1, 0): 1.0}, {(0, 0, 1): 1.0}
    norm = _normalization(order)
    rows = [None] * n_coeffs(order)
    cm, sm, pmm = {(0, 0, 0): 1.0}, {}, 1.0
    for m in range(order + 1):
        if m > 0:
            cm, sm = plus(times(x, cm), times(y, sm), 1.0, -1.0), plus(times(x, sm), times(y, cm))
            pmm *= 2.0 * m - 1.0
        p1 = p2 = {}
        for l in range(m, order + 1):
            if l == m:
                p = {(0, 0, 0): pmm}
            elif l == m + 1:
                p = {(0, 0, 1): (2.0 * m + 1.0) * pmm}
            else:
                p = plus(times(z, p1), p2, (2.0 * l - 1.0) / (l - m), -(l + m - 1.0) / (l - m))
            if m == 0:
                rows[sh_index(l, 0)] = {k: norm[sh_index(l, 0)] * c for k, c in p.items()}
            else:
                rows[sh_index(l, m)] = {k: norm[sh_index(l, m)] * c for k, c in times(p, cm).items()}
                rows[sh_index(l, -m)] = {k: norm[sh_index(l, -m)] * c for k, c in times(p, sm).items()}
            p2, p1 = p1, p
    index = {tuple(int(v) for v in e): k for k, e in enumerate(sh_powers(order))}
    matrix = np.zeros((len(rows), len(index)))
    for r, poly in enumerate(rows):
        for key, c in poly.items():
            matrix[r, index[key]] += c
    matrix.setflags(write=False)
    return matrix


def coefficients(sums) -> np.ndarray:
    """Radiance SH coefficients L_lm (n_coeffs, 3) float64 from the monomial moments that
    :func:`cubebake.texels.bin_texels` summed (``sh_order`` >= 0): L_lm = sum_k C[lm, k] M_k
    (see :func:`sh_of_moments`)."""
    if sums.sh_moments is None:
        raise ValueError("these sums hold no SH moments: bin_texels was called without sh_order")
    matrix = sh_of_moments(sums.sh_order)
    return (matrix[:, :, None] * sums.sh_moments[None, :, :]).sum(axis=1)


def project_sh(source, order: int = 2) -> np.ndarray:
    """Radiance SH coefficients L_lm of an input's texels: shape (n_coeffs, 3) float64.

    source : :class:`cubebake.texels.InputTexels`, or a cube (6, N, N, 3) float32 of linear
        radiance (other float dtypes are converted to float32), whose texels are the input.
    order : highest band l, 0 .. MAX_SH_ORDER (2 gives the 9 coefficients of RH2001).

    Derivation (RH2001 eq. 3 with the input's texels as quadrature): L_lm = integral_S2 L(w)
    Y_lm(w) dw. Every texel j is taken at its centre direction d_j with its exact solid angle
    Omega_j (cubebake.texels):

        L_lm = sum_j L_j Y_lm(d_j) Omega_j,

    accumulated in float64. Because the Omega_j sum to 4 pi, a constant radiance c gives
    L_00 = c sqrt(4 pi) to rounding; for a cube, by its symmetry, every other band-1..3
    coefficient is zero to rounding, and band 4 keeps the midpoint-rule error of order 1 / N^2.

    One pass over the texels (:func:`cubebake.texels.bin_texels`), faces on threads, each face's
    sum in input order, the six summed in face order: bit-identical at any thread count.
    """
    order = _check_order(order)
    from .texels import bin_texels

    return coefficients(bin_texels(_as_texels(source), sh_order=order))


def eval_sh(coeffs, directions) -> np.ndarray:
    """Evaluate sum_lm coeffs_lm Y_lm(d): shape (..., C) float64.

    coeffs : (n_coeffs, C) float64 (L_lm, E_lm, ...), n_coeffs = (order + 1)^2, order <= 4.
    directions : (..., 3) float, finite and non-zero; normalized here.
    """
    coeffs = np.ascontiguousarray(coeffs, dtype=np.float64)
    order = _order_of(coeffs)
    d = np.asarray(directions, dtype=np.float64)
    if d.shape[-1:] != (3,):
        raise ValueError(f"directions must have shape (..., 3), got {d.shape}")
    lengths = np.linalg.norm(d, axis=-1, keepdims=True)
    if not (np.isfinite(d).all() and np.all(lengths > 0)):
        raise ValueError("directions must be finite and non-zero")
    flat = np.ascontiguousarray((d / lengths).reshape(-1, 3))
    from .kernels import sh as kernels
    from .kernels._threads import run_rows

    out = np.empty((flat.shape[0], coeffs.shape[1]))
    run_rows(kernels.eval_sh_rows, flat.shape[0], flat, coeffs, order, _normalization(order), out, min_rows=8192)
    return out.reshape(d.shape[:-1] + (coeffs.shape[1],))


# ---------------------------------------------------------------------------------------------
# Irradiance


def lambert_band_factors(order: int) -> np.ndarray:
    """A_l of the clamped cosine for l = 0..order: shape (order + 1,), float64.

    Derivation (RH2001 eqs. 7-9). The irradiance is the convolution of the radiance with the
    clamped cosine, E(n) = integral L(w) max(n . w, 0) dw. By the Funk-Hecke theorem a zonal
    kernel k(n . w) multiplies band l by  A_l = 2 pi integral_{-1}^{1} k(t) P_l(t) dt,  so
    E_lm = A_l L_lm with

        A_l = 2 pi integral_0^1 t P_l(t) dt
            = pi (l = 0),  2 pi / 3 (l = 1),  0 (odd l > 1),
            = 2 pi (-1)^(l/2 - 1) / ((l + 2)(l - 1)) * l! / (2^l ((l/2)!)^2)   (even l),

    (RH2001 eq. 9 for the normalized hat-A_l), giving A_0 = pi, A_1 = 2 pi / 3, A_2 = pi / 4,
    A_3 = 0, A_4 = -pi / 24.
    """
    order = _check_order(order)
    a = np.zeros(order + 1)
    for l in range(order + 1):
        if l == 1:
            a[l] = 2.0 * math.pi / 3.0
        elif l % 2 == 0:
            h = l // 2
            a[l] = (
                2.0
                * math.pi
                * (-1.0) ** (h - 1)
                / ((l + 2) * (l - 1))
                * math.factorial(l)
                / (2.0**l * math.factorial(h) ** 2)
            )
    return a


def _window_shape(window: str, x: np.ndarray) -> np.ndarray:
    """The window's weight at x = l / W (x >= 0); zero for x >= 1."""
    inside = x < 1.0
    if window == "hann":
        w = 0.5 * (1.0 + np.cos(np.pi * x))
    else:  # lanczos: sinc(x) = sin(pi x) / (pi x)
        w = np.sinc(x)
    return np.where(inside, w, 0.0)


def _kernel_minimum(weights: np.ndarray) -> float:
    """Minimum over t in [-1, 1] of the windowed clamped-cosine kernel

        k_w(t) = sum_l w_l A_l (2l + 1) / (4 pi) P_l(t)

    (the irradiance of a unit-power delta light at angle acos(t), by the SH addition theorem).
    Exact up to root finding: endpoints and the real critical points of the Legendre series.
    """
    order = len(weights) - 1
    series = np.polynomial.legendre.Legendre(
        weights * lambert_band_factors(order) * (2 * np.arange(order + 1) + 1) / (4 * np.pi)
    )
    candidates = [-1.0, 1.0]
    if order >= 2:
        roots = series.deriv().roots()
        candidates += [r.real for r in roots if abs(r.imag) < 1e-12 and -1.0 <= r.real <= 1.0]
    return float(min(series(np.array(candidates))))


SAFE_WINDOW_PARAMS = {
    ("hann", 0): 8.0,
    ("lanczos", 0): 8.0,
    **{("hann", order): 2.0 for order in range(1, 5)},
    **{("lanczos", order): 1.6574002402579708 for order in range(1, 5)},
}
"""safe_window_param per (window, order), as its scan (:func:`scan_safe_window_param`) finds them:
stored, because the scan (a few hundred kernel minima) would otherwise run in every process's
first bake; tests/test_sh.py checks that the scan still gives these, bit for bit."""


def safe_window_param(order: int, window: str) -> float:
    """The largest width W for which the windowed clamped-cosine kernel k_w is non-negative
    (:func:`scan_safe_window_param`, stored in SAFE_WINDOW_PARAMS)."""
    stored = SAFE_WINDOW_PARAMS.get((window, order)) if type(order) is int else None
    return stored if stored is not None else scan_safe_window_param(order, window)


@functools.cache
def scan_safe_window_param(order: int, window: str) -> float:
    """The largest width W for which the windowed clamped-cosine kernel k_w is non-negative.

    Since E_w(n) = integral L(w) k_w(n . w) dw (Funk-Hecke), at this W the irradiance of EVERY
    non-negative environment is non-negative. For both windows and order >= 1 this W leaves only
    w_1 = 1/2 and zeroes bands >= 2 (hann: W = 2; lanczos: W = 1.6574), which is why
    ``window_param = 0`` searches per environment instead (:func:`resolve_window_param`).
    Found by a scan of W in steps of 1/16 from 8 (order + 1) down to 1 and 40 bisections.
    """
    order = _check_order(order)
    if window not in ("hann", "lanczos"):
        raise SettingsError(f"no width for SH window {window!r}", fix="use hann or lanczos")
    bands = np.arange(order + 1, dtype=np.float64)

    def ok(width: float) -> bool:
        return _kernel_minimum(_window_shape(window, bands / width)) >= 0.0

    hi = _max_window_param(order)
    step = 1.0 / 16.0
    width = hi
    while width > 1.0 and not ok(width):
        width -= step
    if width >= hi or width <= 1.0:
        return max(width, 1.0)
    lo, up = width, width + step  # ok(lo), not ok(up)
    for _ in range(40):
        mid = 0.5 * (lo + up)
        lo, up = (mid, up) if ok(mid) else (lo, mid)
    return lo


def _max_window_param(order: int) -> float:
    """Upper end of the automatic search: W = 8 (order + 1) (band weights above 0.98 for hann)."""
    return 8.0 * (order + 1)


def _check_window(window: str, window_param) -> float:
    if window not in SH_WINDOWS:
        raise SettingsError(f"unknown SH window {window!r}", fix=f"use one of: {', '.join(SH_WINDOWS)}")
    try:
        param = float(window_param)
    except (TypeError, ValueError):
        raise SettingsError(f"SH window parameter must be a number, got {window_param!r}") from None
    if not math.isfinite(param) or param < 0:
        raise SettingsError(
            f"SH window parameter must be finite and >= 0, got {window_param!r}",
            fix="pass 0 for the automatic width or a width W > 0 in bands",
        )
    if window in ("none", "auto") and param != 0.0:
        raise SettingsError(
            f"an SH window parameter ({param:g}) was given without a window",
            fix="pass --sh-window hann or lanczos, or drop --sh-window-param",
        )
    return param


AUTO_WINDOW = "hann"
"""The window ``auto`` applies when the unwindowed irradiance rings below zero."""


def resolve_window(L_lm, window: str = "auto", window_param: float = 0.0) -> tuple[str, float]:
    """The window and width (W in bands) a window setting means for this environment.

    window "auto": no window when the unwindowed SH irradiance is non-negative everywhere (every
    channel, :func:`min_irradiance`), else the weakest AUTO_WINDOW (hann) that makes it so
    (:func:`resolve_window_param` with width 0): the weakest window that keeps the irradiance
    non-negative, and none at all for maps that need none. Any other window: itself, with
    :func:`resolve_window_param`'s width. The sign of the minimum does not depend on a positive
    scale per channel, so the normalized and the raw coefficients give the same answer.
    """
    param = _check_window(window, window_param)
    if window != "auto":
        return window, resolve_window_param(L_lm, window, param)
    coeffs = np.asarray(L_lm, dtype=np.float64)
    order = _order_of(coeffs)
    if order == 0 or np.all(min_irradiance(_apply_bands(coeffs, lambert_band_factors(order))) >= 0.0):
        return "none", 0.0
    return AUTO_WINDOW, resolve_window_param(coeffs, AUTO_WINDOW, 0.0)


def sh_window_weights(order: int, window: str = "none", width: float = 0.0) -> np.ndarray:
    """Per-band deringing factors w_l, l = 0..order: shape (order + 1,), float64 in [-0.22, 1].

    window : "none" (w_l = 1; width must be 0), "hann" or "lanczos" (settings.SH_WINDOWS).
    width : the window width W in bands (> 0; resolve 0 first with :func:`resolve_window_param`).
    Band l is scaled by

        hann     w_l = (1 + cos(pi l / W)) / 2
        lanczos  w_l = sinc(l / W) = sin(pi l / W) / (pi l / W)

    for l < W and by 0 for l >= W, so w_0 = 1 (the mean irradiance is kept) and a smaller W
    smooths more (Sloan 2008 discusses both windows for SH ringing).
    """
    order = _check_order(order)
    width = _check_window(window, width)
    if window == "auto":
        raise SettingsError(
            "the auto SH window depends on the environment", fix="resolve it first with resolve_window(L_lm, 'auto')"
        )
    if window == "none":
        return np.ones(order + 1)
    if width <= 0:
        raise SettingsError(f"SH window {window} needs a width W > 0", fix="resolve 0 with resolve_window_param")
    return _window_shape(window, np.arange(order + 1, dtype=np.float64) / width)


def resolve_window_param(L_lm, window: str = "none", window_param: float = 0.0) -> float:
    """The width W that a window parameter means for this environment (0.0 for "none").

    window_param > 0 is W itself. window_param = 0 (the default) picks, for this environment, the
    weakest window that makes its reconstructed irradiance non-negative: the largest W in
    [safe_window_param, 8 (order + 1)] with min_irradiance >= 0 in every channel, found by 24
    bisections on W (a feasible W is kept at every step, so the result is feasible whenever the
    lower end is, which holds for every non-negative environment). A map whose irradiance is
    already non-negative gets W = 8 (order + 1), i.e. almost no smoothing.
    """
    param = _check_window(window, window_param)
    if window == "auto":
        return resolve_window(L_lm, window, param)[1]
    if window == "none" or param > 0:
        return param
    coeffs = np.asarray(L_lm, dtype=np.float64)
    order = _order_of(coeffs)
    if order == 0:
        return _max_window_param(0)

    def ok(width: float) -> bool:
        e_lm = _apply_bands(coeffs, lambert_band_factors(order) * sh_window_weights(order, window, width))
        return bool(np.all(min_irradiance(e_lm) >= 0.0))

    lo, hi = safe_window_param(order, window), _max_window_param(order)
    if ok(hi):
        return hi
    for _ in range(24):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def _apply_bands(coeffs: np.ndarray, per_band: np.ndarray) -> np.ndarray:
    order = len(per_band) - 1
    bands = np.repeat(np.arange(order + 1), 2 * np.arange(order + 1) + 1)
    return coeffs * per_band[bands][:, None]


def irradiance_sh(L_lm, window: str = "none", window_param: float = 0.0) -> np.ndarray:
    """Irradiance SH coefficients E_lm = w_l A_l L_lm: shape (n_coeffs, C) float64.

    L_lm : (n_coeffs, C) radiance coefficients from :func:`project_sh`.
    A_l : :func:`lambert_band_factors` (RH2001 eq. 9).
    window, window_param : deringing window and its width W in bands (0: automatic, see
        :func:`resolve_window_param`; window "auto": see :func:`resolve_window`); w_l from
        :func:`sh_window_weights`.
    E(n) = sum E_lm Y_lm(n) is the irradiance (radiance x sr) at normal n; a constant radiance c
    gives E = pi c with any window.
    """
    coeffs = np.asarray(L_lm, dtype=np.float64)
    order = _order_of(coeffs)
    window, width = resolve_window(coeffs, window, window_param)
    return _apply_bands(coeffs, lambert_band_factors(order) * sh_window_weights(order, window, width))


# RH2001 eq. 12: the constants of the quadratic form, as exact expressions.
C1 = math.pi / 4 * math.sqrt(15 / (16 * math.pi))  # A_2 * 0.546274 = 0.429043
C2 = 2 * math.pi / 3 * math.sqrt(3 / (4 * math.pi)) / 2  # A_1 * 0.488603 / 2 = 0.511664
C3 = math.pi / 4 * 3 * math.sqrt(5 / (16 * math.pi))  # A_2 * 3 * 0.315392 = 0.743125
C4 = math.pi * math.sqrt(1 / (4 * math.pi))  # A_0 * 0.282095 = 0.886227
C5 = math.pi / 4 * math.sqrt(5 / (16 * math.pi))  # A_2 * 0.315392 = 0.247708


def irradiance_matrices(L_lm, window: str = "none", window_param: float = 0.0) -> np.ndarray:
    """RH2001 eq. 13: E(n) = n^T M n with n = (x, y, z, 1): shape (C, 4, 4) float64, symmetric.

        M = | c1 L22   c1 L2-2  c1 L21   c2 L11          |
            | c1 L2-2  -c1 L22  c1 L2-1  c2 L1-1         |
            | c1 L21   c1 L2-1  c3 L20   c2 L10          |
            | c2 L11   c2 L1-1  c2 L10   c4 L00 - c5 L20 |

    c1..c5 = 0.429043, 0.511664, 0.743125, 0.886227, 0.247708 (:data:`C1` ..). The form is the
    order-2 irradiance; coefficients of bands above 2 are ignored, missing bands count as 0. The
    window's w_1, w_2 (the same width as :func:`irradiance_sh` resolves) multiply bands 1 and 2.
    """
    coeffs = np.asarray(L_lm, dtype=np.float64)
    order = _order_of(coeffs)
    padded = np.zeros((9, coeffs.shape[1]))
    padded[: min(9, coeffs.shape[0])] = coeffs[:9]
    window, width = resolve_window(coeffs, window, window_param)
    w = np.ones(3)
    w[: order + 1] = sh_window_weights(order, window, width)[:3]
    if order < 2:
        w[order + 1 :] = 0.0
    L00 = padded[0]
    L1m1, L10, L11 = w[1] * padded[1], w[1] * padded[2], w[1] * padded[3]
    L2m2, L2m1, L20, L21, L22 = (w[2] * padded[k] for k in range(4, 9))
    m = np.empty((coeffs.shape[1], 4, 4))
    m[:, 0] = np.stack([C1 * L22, C1 * L2m2, C1 * L21, C2 * L11], axis=-1)
    m[:, 1] = np.stack([C1 * L2m2, -C1 * L22, C1 * L2m1, C2 * L1m1], axis=-1)
    m[:, 2] = np.stack([C1 * L21, C1 * L2m1, C3 * L20, C2 * L10], axis=-1)
    m[:, 3] = np.stack([C2 * L11, C2 * L1m1, C2 * L10, C4 * L00 - C5 * L20], axis=-1)
    return m


@functools.lru_cache(maxsize=1)
def _search_directions() -> np.ndarray:
    dirs = np.ascontiguousarray(cubemap.texel_directions(MIN_SEARCH_SIZE).reshape(-1, 3))
    dirs.setflags(write=False)
    return dirs


NEGATIVE_TOLERANCE = 1e-9
"""A minimum counts as negative (the irradiance rings below zero) when it is below -NEGATIVE_TOLERANCE
times the channel's mean irradiance E_00 Y_00: a window that reaches exactly zero (hann at its safe
width under a single sun) leaves a float64 rounding residue of ~1e-15 of the mean, which is not
ringing."""


def irradiance_negative(E_lm, minima=None) -> bool:
    """Whether the SH irradiance rings below zero in some channel: its minimum over the sphere
    (:func:`min_irradiance`, or ``minima`` when already known) below -NEGATIVE_TOLERANCE of the
    channel's mean irradiance."""
    coeffs = np.asarray(E_lm, dtype=np.float64)
    minima = min_irradiance(coeffs) if minima is None else np.asarray(minima, dtype=np.float64)
    mean = np.abs(coeffs[0]) * (0.5 / math.sqrt(math.pi))  # E_00 Y_00
    return bool(np.any(minima < -NEGATIVE_TOLERANCE * mean))


@functools.cache
def _search_basis(order: int) -> np.ndarray:
    """Y_k at the search directions: (n_coeffs, 24576) float64, evaluated once per order (at most
    25 x 24576 values, 4.7 MiB) by the kernel itself (eval_sh of the unit coefficient vectors)."""
    n_coeffs = (order + 1) * (order + 1)
    basis = np.ascontiguousarray(eval_sh(np.eye(n_coeffs), _search_directions()).T)
    basis.setflags(write=False)
    return basis


def min_irradiance(E_lm, return_direction: bool = False):
    """Minimum over the sphere of the reconstructed irradiance sum E_lm Y_lm(n), per channel.

    E_lm : (n_coeffs, C) irradiance coefficients. Returns (C,) float64 (and, with
    ``return_direction``, the unit normals (C, 3) float64 where the minima are).

    The SH are sampled at the texel centres of a MIN_SEARCH_SIZE-face cube (24576 directions,
    at most ~0.017 rad apart); then, per channel, a 5 x 5 grid of tangent-plane offsets with
    spacing h around the best point so far is evaluated and the best taken, for h halving from
    0.012 rad over 32 levels (a fixed amount of work). The value is the minimum of the basin the
    dense sampling found (the global minimum unless two minima within one sample spacing differ
    by less than the sampling error). A negative value means the SH irradiance rings below zero
    somewhere: choose a window (:func:`irradiance_sh`).
    """
    coeffs = np.ascontiguousarray(E_lm, dtype=np.float64)
    order = _order_of(coeffs)
    dirs, basis = _search_directions(), _search_basis(order)
    # the dense sampling, sum_k E_k Y_k per channel over the stored basis: a window search calls
    # this 26 times per bake, and the basis is the same every time
    values = np.zeros((coeffs.shape[1], basis.shape[1]))
    for k in range(basis.shape[0]):
        values += coeffs[k][:, None] * basis[k]
    starts = np.ascontiguousarray(dirs[np.argmin(values, axis=1)])
    from .kernels import sh as kernels

    minima, where = kernels.refine_minima(
        coeffs, order, _normalization(order), starts, 0.5 * (0.5 * np.pi / MIN_SEARCH_SIZE), 32
    )
    return (minima, where) if return_direction else minima


# ---------------------------------------------------------------------------------------------
# The exact diffuse irradiance cube


def _texel_cone_sines(n: int) -> np.ndarray:
    """sin(rho) per texel (n, n) float64: rho = angle from the texel centre to its farthest corner."""
    edges = np.linspace(-1.0, 1.0, n + 1, dtype=np.float64)
    corners = np.stack(np.broadcast_arrays(edges[None, :], edges[:, None], 1.0), axis=-1)
    corners /= np.linalg.norm(corners, axis=-1, keepdims=True)
    c = cubemap.texel_centers(n)
    centre = np.stack(np.broadcast_arrays(c[None, :], c[:, None], 1.0), axis=-1)
    centre /= np.linalg.norm(centre, axis=-1, keepdims=True)
    quad = (corners[:-1, :-1], corners[:-1, 1:], corners[1:, 1:], corners[1:, :-1])
    cos = np.min([np.einsum("...k,...k->...", centre, q) for q in quad], axis=0)
    return np.sqrt(np.maximum(0.0, 1.0 - cos * cos))


def irradiance_cube(source, size: int = 32, fine_size: int = FINE_SOURCE_SIZE) -> np.ndarray:
    """The diffuse irradiance cube by direct cosine convolution: (6, size, size, 3) float32.

    source : the input's texels (:class:`cubebake.texels.InputTexels`) or a cube (6, N, N, 3)
        float32 of linear radiance (its texels). size : output face size (>= 1), evaluated at
        the output texel centres. Units: radiance x sr (a constant radiance c gives pi c, to the
        quadrature of the texel centres).
    fine_size : face size of the grid the texels are binned on (see :func:`irradiance_from_sums`).

    The bright texels (:func:`cubebake.prefilter.split_bright`) are summed exactly, the rest
    through the binned moments (:func:`irradiance_from_sums`).
    """
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
        raise SettingsError(
            f"irradiance cube size must be a positive whole number, got {size!r}",
            fix="pass --irradiance-size N with N >= 1 (or 0 to skip the cube)",
        )
    if isinstance(fine_size, bool) or not isinstance(fine_size, (int, np.integer)) or fine_size < 1:
        raise ValueError(f"fine_size must be a positive whole number, got {fine_size!r}")
    from .prefilter import split_bright
    from .texels import bin_texels

    texels = _as_texels(source)
    sums = bin_texels(texels, irradiance_size=int(fine_size), bright=split_bright(texels))
    return irradiance_from_sums(sums, int(size))


BRIGHT_IRRADIANCE_TEXELS = 16384
"""Bright texels are added to the irradiance one by one (exactly) up to this many; beyond it they
are merged per cell of the finest regular grid that keeps at most this many cells."""


def irradiance_from_sums(sums, size: int) -> np.ndarray:
    """The irradiance cube of the texels that :func:`cubebake.texels.bin_texels` summed (with
    ``irradiance_size`` > 0): (6, size, size, 3) float32.

    Derivation. The irradiance at normal n is E(n) = integral L(w) max(n . w, 0) dw (RH2001
    eq. 1); over the input's texels (cubebake.texels) it is the sum

        E(n) = sum_j L_j Omega_j max(n . d_j, 0).                                      (*)

    Split the texels into the bright ones (their excess over the clamped rest, see
    cubebake.prefilter.split_bright) and the rest. The excess is summed as it stands (*),
    texel by texel (or, beyond BRIGHT_IRRADIANCE_TEXELS of them, per cell of a fine grid as
    below). The rest is binned on a regular F x F grid per face (F = ``irradiance_size``):
    cell q keeps W_q = sum_{j in q} L_j Omega_j d_j per channel. A cell entirely in n . w >= 0
    contributes exactly n . W_q, one entirely below contributes 0 = max(n . W_q, 0); a cell the
    horizon n . w = 0 crosses contributes max(n . W_q, 0), and both it and the true value lie in
    [0, E_q sin(rho_q)] (E_q = sum L Omega of the cell, rho_q the angle from the cell's centre to
    its farthest corner, which bounds its texels' centres), so

        E(n) = sum_q max(n . W_q, 0)                                                   (**)

    errs by at most sum_straddling E_q sin(rho_q): a thin band where the cosine is below
    sin(rho_q), and of the clamped rest only, the sun being exact.

    Speed without changing (**): moments add, so the grid is the fine level of an exact 2 x 2
    pyramid whose every node holds the float64 sum of its children's W. For a tile of
    IRRADIANCE_TILE x IRRADIANCE_TILE neighbouring output normals (their cone (m, beta)) a node
    entirely above the horizon of every normal of the tile contributes n . W to each, one
    entirely below contributes 0, and only nodes that may straddle some normal's horizon are
    opened, down to blocks of at most 4 x 4 fine cells; each normal then sums max(n . W_q, 0)
    over the fine cells of the open blocks (:func:`cubebake.kernels.sh.cosine_convolve_tiles`).
    The result is (**) up to float64 summation order. Numba, tile rows on threads, each texel
    summed serially in a fixed order (deterministic).
    """
    if sums.irradiance is None:
        raise ValueError("the texel sums hold no irradiance grid (bin_texels(..., irradiance_size=F))")
    e = _cosine_convolve(sums.irradiance, int(size))
    if sums.bright is not None and len(sums.bright.index):
        from .kernels import sh as kernels
        from .kernels._threads import run_rows

        energy, direction = _bright_irradiance_sources(sums.bright)
        normals = cubemap.texel_directions(int(size)).reshape(-1, 3)
        run_rows(kernels.bright_irradiance_rows, normals.shape[0], normals, energy, direction, e, min_rows=64)
    return e.reshape(6, size, size, 3).astype(np.float32)


def _bright_irradiance_sources(bright) -> tuple[np.ndarray, np.ndarray]:
    """(energy (B, 3), direction (B, 3)) float64 of the bright excess for (*) of
    irradiance_from_sums: the texels themselves; beyond BRIGHT_IRRADIANCE_TEXELS of them, one
    source per cell of a regular grid of at most that many cells, holding the cell's energy per
    channel at the luminance-weighted mean direction of its texels (exact away from the cell's
    horizon band for a cell of one colour)."""
    energy, direction = bright.energy, bright.direction
    if len(energy) <= BRIGHT_IRRADIANCE_TEXELS:
        return np.ascontiguousarray(energy), np.ascontiguousarray(direction)
    grid = max(1, int(math.sqrt(BRIGHT_IRRADIANCE_TEXELS / 6.0)))
    face, s, t = cubemap.direction_to_face_uv(direction)
    key = (face * grid + cubemap.face_coordinate_to_index(t, grid)) * grid + cubemap.face_coordinate_to_index(s, grid)
    keys, group = np.unique(key, return_inverse=True)
    total = np.stack([np.bincount(group, weights=energy[:, c], minlength=len(keys)) for c in range(3)], axis=1)
    w = cubemap.luminance(energy) + 1e-300
    moment = np.stack([np.bincount(group, weights=w * direction[:, a], minlength=len(keys)) for a in range(3)], axis=1)
    moment /= np.linalg.norm(moment, axis=1, keepdims=True)
    return np.ascontiguousarray(total), np.ascontiguousarray(moment)


def _as_texels(source):
    """InputTexels of ``source`` (InputTexels, or a cube array (6, N, N, 3), validated)."""
    from .texels import InputTexels, cube_texels

    if isinstance(source, InputTexels):
        return source
    return cube_texels(_check_cube(source))


IRRADIANCE_TILE = 4
"""Edge of the tiles of output normals of :func:`irradiance_cube` (4 x 4 normals share one quadtree
walk; 2 and 8 made the kernel 1.3x slower at 64 -> 32: more walks, or a wider band per normal)."""


def _cosine_convolve(fine: np.ndarray, size: int) -> np.ndarray:
    """The sum (*) of :func:`irradiance_cube` for fine moments (6, s, s, 3, 3) float64 at the
    texel centres of a size-face cube: (6 size^2, 3) float64, cube order."""
    from .kernels import sh as kernels
    from .kernels._threads import run_rows

    quadtree = _moment_quadtree(fine)
    normals = cubemap.texel_directions(size).reshape(-1, 3)
    tile = IRRADIANCE_TILE
    rows = 6 * (-(-size // tile))
    e = np.empty((normals.shape[0], 3))
    run_rows(kernels.cosine_convolve_tiles, rows, normals, size, tile, quadtree, e, min_rows=1)
    return e


def _moment_quadtree(fine: np.ndarray):
    """The quadtree of :func:`cubebake.kernels.sh.cosine_convolve_tiles` for fine moments
    (6, s, s, 3, 3) float64: (geometry (M, 5) float64, moments (M, 9) float64, fine_w
    (fine count / span, 9, span) float64, offsets (levels + 1,) int64, stop).

    The top level is the first odd (or 1) face size s0 = s / 2^k; each level's nodes are ordered
    so that a node's 4 children are contiguous ((dj, di) = 00 01 10 11), i.e. the fine texels in
    the order (face, J0, I0, j bit k-1, i bit k-1, ..., j bit 0, i bit 0): one transpose of the
    grid. A node's moment is then the sum of 4 consecutive nodes of the level below (exact float64
    sums of the fine moments). The walk tests levels 0 .. stop = max(0, levels - 3) (M =
    offsets[stop + 1] nodes) and leaves runs of span = 4^(levels - 1 - stop) <= 16 fine texels to
    the band; fine_w holds the fine moments run by run, each run as a structure of arrays.
    """
    size = fine.shape[1]
    geometry, orders, offsets = _quadtree_geometry_cached(size) if size <= CACHE_LIMIT else _quadtree_geometry(size)
    levels = len(orders)
    k = levels - 1
    s0 = size >> k
    stop = max(0, levels - 3)
    span = 4 ** (levels - 1 - stop)
    grid = fine.reshape((6, s0) + (2,) * k + (s0,) + (2,) * k + (9,))
    axes = [0, 1, k + 2] + [a for bit in range(k) for a in (2 + bit, k + 3 + bit)] + [2 * k + 3]
    level_w = grid.transpose(axes).reshape(-1, 9)
    fine_w = np.ascontiguousarray(level_w.reshape(-1, span, 9).transpose(0, 2, 1))
    walked = int(offsets[stop + 1])
    moments = np.empty((walked, 9))
    for level in range(levels - 1, -1, -1):
        if level < levels - 1:
            level_w = level_w.reshape(-1, 4, 9).sum(axis=1)
        if level <= stop:
            moments[offsets[level] : offsets[level + 1]] = level_w
    return geometry[:walked], moments, fine_w, offsets, stop


@functools.lru_cache(maxsize=4)
def _quadtree_geometry_cached(size: int):
    return _quadtree_geometry(size)


def _quadtree_geometry(size: int) -> tuple[np.ndarray, tuple[np.ndarray, ...], np.ndarray]:
    """For a fine face size: (geometry (count, 5) float64 [d_x, d_y, d_z, sin rho, cos rho] per
    node, per-level node orders (flat (face, j, i) grid indices), offsets (levels + 1,) int64)."""
    sizes = [size]
    while sizes[0] % 2 == 0:
        sizes.insert(0, sizes[0] // 2)
    orders = []
    geometry = []
    face = j = i = None
    for level, s in enumerate(sizes):
        if level == 0:
            face, j, i = (a.reshape(-1) for a in np.meshgrid(np.arange(6), np.arange(s), np.arange(s), indexing="ij"))
        else:  # children of the previous level's rows, in row order, (dj, di) = 00 01 10 11
            face = np.repeat(face, 4)
            j = (2 * j[:, None] + np.array([0, 0, 1, 1])[None, :]).reshape(-1)
            i = (2 * i[:, None] + np.array([0, 1, 0, 1])[None, :]).reshape(-1)
        order = (face * s + j) * s + i
        geo = np.empty((order.size, 5))
        geo[:, :3] = cubemap.texel_directions(s).reshape(-1, 3)[order]
        sine = _texel_cone_sines(s).reshape(-1)[j * s + i]
        geo[:, 3] = sine
        geo[:, 4] = np.sqrt(1.0 - sine * sine)
        orders.append(order)
        geometry.append(geo)
    offsets = np.concatenate([[0], np.cumsum([g.shape[0] for g in geometry])]).astype(np.int64)
    geometry = np.concatenate(geometry)
    for a in (geometry, offsets, *orders):
        a.setflags(write=False)
    return geometry, tuple(orders), offsets


def irradiance_cube_from_sh(E_lm, size: int = 32) -> np.ndarray:
    """The SH irradiance sum E_lm Y_lm(n) at the texel centres of a cube: (6, size, size, C) float32."""
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
        raise SettingsError(f"irradiance cube size must be a positive whole number, got {size!r}")
    coeffs = np.ascontiguousarray(E_lm, dtype=np.float64)
    return eval_sh(coeffs, cubemap.texel_directions(int(size))).astype(np.float32)


def compare_irradiance(exact, approx) -> dict:
    """Relative error of an irradiance cube against the exact one: a dict of plain floats.

    exact, approx : (6, N, N, C) irradiance cubes (e.g. :func:`irradiance_cube` and
    :func:`irradiance_cube_from_sh`). With the per-texel relative error
    r = |approx - exact| / max(exact, 1e-6 max(exact)) (per channel; the floor keeps r finite where
    the exact irradiance is 0) and the texel solid angles Omega as weights:

        rms_relative          sqrt(sum Omega r^2 / sum Omega)      (over texels and channels)
        mean_relative         sum Omega r / sum Omega               (an "average error" as in RH2001)
        max_relative          max r                                 (a "maximum error" as in RH2001)
        max_relative_to_mean  max |approx - exact| / mean irradiance of the channel
        mean_relative_to_mean sum Omega |approx - exact| / sum Omega exact   (mean over channels)

    The last two measure the difference against the mean irradiance, so they stay meaningful
    where the exact irradiance is near 0 (surfaces facing away from a sun), where r is huge.
    """
    e = np.asarray(exact, dtype=np.float64)
    a = np.asarray(approx, dtype=np.float64)
    if e.shape != a.shape or e.ndim != 4 or e.shape[0] != 6 or e.shape[1] != e.shape[2]:
        raise ValueError(f"exact and approx must be cubes (6, N, N, C) of one shape, got {e.shape} and {a.shape}")
    omega = cubemap.texel_solid_angles(e.shape[1])[None, :, :, None]
    peak = np.max(e, axis=(0, 1, 2))
    floor = np.where(peak > 0, 1e-6 * peak, np.finfo(np.float64).tiny)
    diff = np.abs(a - e)
    r = diff / np.maximum(e, floor)
    weight = np.broadcast_to(omega, r.shape)
    mean_e = np.sum(e * omega, axis=(0, 1, 2)) / (6.0 * omega.sum())
    mean_e = np.where(mean_e > 0, mean_e, np.finfo(np.float64).tiny)
    return {
        "rms_relative": float(np.sqrt(np.sum(weight * r * r) / np.sum(weight))),
        "mean_relative": float(np.sum(weight * r) / np.sum(weight)),
        "max_relative": float(np.max(r)),
        "max_relative_to_mean": float(np.max(np.max(diff, axis=(0, 1, 2)) / mean_e)),
        "mean_relative_to_mean": float(np.mean(np.sum(diff * omega, axis=(0, 1, 2)) / (6.0 * omega.sum()) / mean_e)),
    }


# ---------------------------------------------------------------------------------------------
# Sidecar


def _plain(array) -> list:
    """A float64 array as nested lists of Python floats (JSON-serializable)."""
    return np.asarray(array, dtype=np.float64).tolist()


def sh_sidecar(
    L_lm,
    average_rgb,
    order: int,
    window: str = "none",
    window_param: float = 0.0,
    irradiance_stats: dict | None = None,
    requested: tuple[str, float] | None = None,
) -> dict:
    """The sidecar's ``sh`` object: plain lists, floats, strings (JSON-serializable).

    L_lm : (n_coeffs, 3) radiance coefficients of the NOT normalized environment, order ``order``.
    average_rgb : (3,) solid-angle-weighted mean radiance (cubemap.solid_angle_weighted_mean),
        which equals L_00 Y_00; ``normalized_radiance`` is L_lm / average_rgb per channel, or None
        when a channel's average is not positive.
    irradiance_stats : the :func:`compare_irradiance` dict of the exact vs SH irradiance cube, or None.
    requested : (window, window_param) as the settings gave them, when ``window`` and
        ``window_param`` are what :func:`resolve_window` made of them (the bake resolves once);
        None when they are the settings themselves.

    Keys: basis {name, formulas, row}, order, radiance, irradiance (E_lm with the window),
    normalized_radiance, average_rgb, irradiance_matrix (per channel R, G, B: 4 x 4, n = (x,y,z,1)),
    window {requested (the setting, e.g. "auto"), name (the window applied: requested, or for
    "auto" "none" or "hann", see resolve_window), requested_param, param (the W used, see
    resolve_window_param), band_weights},
    min_irradiance [r, g, b],
    irradiance_negative, irradiance_vs_exact.
    """
    order = _check_order(order)
    coeffs = np.asarray(L_lm, dtype=np.float64)
    if coeffs.shape != (n_coeffs(order), 3):
        raise ValueError(f"L_lm must have shape ({n_coeffs(order)}, 3) for order {order}, got {coeffs.shape}")
    avg = np.asarray(average_rgb, dtype=np.float64).reshape(-1)
    if avg.shape != (3,) or not np.isfinite(avg).all():
        raise ValueError(f"average_rgb must be 3 finite numbers, got {average_rgb!r}")
    requested_window, requested_param = (window, window_param) if requested is None else requested
    window, width = resolve_window(coeffs, window, window_param)
    e_lm = irradiance_sh(coeffs, window, width)
    minima = min_irradiance(e_lm)
    stats = None
    if irradiance_stats is not None:
        stats = {str(k): float(v) for k, v in irradiance_stats.items()}
    return {
        "basis": {
            "name": SH_BASIS_NAME,
            "formulas": basis_formulas(order),
            "row": "k = l*l + l + m; x, y, z are the unit direction in the cube frame (+X -X +Y -Y +Z -Z faces)",
        },
        "order": order,
        "radiance": _plain(coeffs),
        "irradiance": _plain(e_lm),
        "normalized_radiance": _plain(coeffs / avg) if np.all(avg > 0) else None,
        "average_rgb": _plain(avg),
        "irradiance_matrix": _plain(irradiance_matrices(coeffs, window, width)),
        "window": {
            "requested": requested_window,
            "name": window,
            "requested_param": float(requested_param),
            "param": float(width),
            "band_weights": _plain(sh_window_weights(order, window, width)),
        },
        "min_irradiance": _plain(minima),
        "irradiance_negative": irradiance_negative(e_lm, minima),
        "irradiance_vs_exact": stats,
    }
