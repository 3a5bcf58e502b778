"""Spherical harmonics and diffuse irradiance (cubebake.sh) against references and physics."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cubebake import cubemap, sh
from cubebake.errors import InputError, SettingsError
from tests import reference as ref_prefilter
from tests import reference_sh as ref
from tests import tolerances as tol

Y00 = math.sqrt(1 / (4 * math.pi))


def sun_and_sky(n: int, sun_dir, sun_radiance: float, sun_cos: float = 0.9995) -> np.ndarray:
    """A smooth coloured sky plus a small disc of high radiance: (6, n, n, 3) float32."""
    d = cubemap.texel_directions(n)
    sky = np.stack([0.3 + 0.2 * d[..., 1], 0.4 + 0.3 * d[..., 1] ** 2, 0.6 + 0.1 * d[..., 0]], axis=-1)
    sun_dir = np.asarray(sun_dir, float) / np.linalg.norm(sun_dir)
    sky += sun_radiance * (d @ sun_dir > sun_cos)[..., None]
    return sky.astype(np.float32)


def single_texel(n: int, face: int, j: int, i: int, power: float = 1.0) -> np.ndarray:
    """A black cube with one texel of radiance power / Omega (total power ``power`` in every channel)."""
    faces = np.zeros((6, n, n, 3), np.float32)
    faces[face, j, i] = power / cubemap.texel_solid_angles(n)[j, i]
    return faces


def k2(t):
    """The order-2 clamped-cosine kernel: the SH irradiance of a unit-power delta at cos angle t."""
    t = np.asarray(t, float)
    return 0.25 * (1 + 2 * t + 0.625 * (3 * t * t - 1))


# -- The basis ---------------------------------------------------------------------------------------


def test_basis_matches_the_cartesian_table(rng):
    d = rng.normal(size=(2000, 3))
    got = sh.eval_sh(np.eye(25), d)
    np.testing.assert_allclose(got, ref.basis_cartesian(d), rtol=0, atol=tol.SH_BASIS)
    # the poles and axes, where an angle-based evaluation would divide by zero
    axes = np.concatenate([np.eye(3), -np.eye(3)])
    np.testing.assert_allclose(sh.eval_sh(np.eye(25), axes), ref.basis_cartesian(axes), atol=tol.SH_BASIS)


def test_basis_formulas_are_the_published_constants():
    assert sh.basis_formulas(2) == [
        "Y00 = 0.282095",
        "Y1-1 = 0.488603 y",
        "Y10 = 0.488603 z",
        "Y11 = 0.488603 x",
        "Y2-2 = 1.092548 xy",
        "Y2-1 = 1.092548 yz",
        "Y20 = 0.315392 (3z^2 - 1)",
        "Y21 = 1.092548 xz",
        "Y22 = 0.546274 (x^2 - y^2)",
    ]
    assert len(sh.BASIS_FORMULAS) == 25
    # every printed constant is the table's value at a point where the polynomial part is known
    d = np.array([[0.48, 0.6, 0.64]])  # unit
    x, y, z = d[0]
    poly = {
        "": 1,
        "y": y,
        "z": z,
        "x": x,
        "xy": x * y,
        "yz": y * z,
        "(3z^2 - 1)": 3 * z * z - 1,
        "xz": x * z,
        "(x^2 - y^2)": x * x - y * y,
        "y (3x^2 - y^2)": y * (3 * x * x - y * y),
        "xyz": x * y * z,
        "y (5z^2 - 1)": y * (5 * z * z - 1),
        "z (5z^2 - 3)": z * (5 * z * z - 3),
        "x (5z^2 - 1)": x * (5 * z * z - 1),
        "z (x^2 - y^2)": z * (x * x - y * y),
        "x (x^2 - 3y^2)": x * (x * x - 3 * y * y),
        "xy (x^2 - y^2)": x * y * (x * x - y * y),
        "yz (3x^2 - y^2)": y * z * (3 * x * x - y * y),
        "xy (7z^2 - 1)": x * y * (7 * z * z - 1),
        "yz (7z^2 - 3)": y * z * (7 * z * z - 3),
        "(35z^4 - 30z^2 + 3)": 35 * z**4 - 30 * z * z + 3,
        "xz (7z^2 - 3)": x * z * (7 * z * z - 3),
        "(x^2 - y^2)(7z^2 - 1)": (x * x - y * y) * (7 * z * z - 1),
        "xz (x^2 - 3y^2)": x * z * (x * x - 3 * y * y),
        "(x^4 - 6x^2y^2 + y^4)": x**4 - 6 * x * x * y * y + y**4,
    }
    values = ref.basis_cartesian(d)[0]
    for k, text in enumerate(sh.BASIS_FORMULAS):
        const, _, rest = text.split(" = ")[1].partition(" ")
        assert float(const) * poly[rest] == pytest.approx(values[k], abs=6e-7 * 10), text


def test_basis_is_orthonormal():
    dirs, weights = ref.gauss_cube_quadrature(40)
    assert weights.sum() == pytest.approx(4 * math.pi, abs=1e-12)
    b = sh.eval_sh(np.eye(25), dirs)
    gram = np.einsum("qk,ql,q->kl", b, b, weights)
    np.testing.assert_allclose(gram, np.eye(25), atol=tol.SH_ORTHONORMAL_GAUSS)
    # the projection itself on a fine cube: project the basis functions (midpoint rule, O(1/N^2))
    n = 64
    faces = ref.basis_cartesian(cubemap.texel_directions(n))
    gram_cube = np.stack([sh.project_sh(faces[..., [k, k, k]].astype(np.float32), 4)[:, 0] for k in range(0, 25, 4)])
    np.testing.assert_allclose(gram_cube, np.eye(25)[::4], atol=tol.SH_ORTHONORMAL_CUBE64)


def test_projection_matches_the_reference(rng):
    faces = rng.uniform(0, 4, size=(6, 8, 8, 3)).astype(np.float32)
    for order in range(5):
        got = sh.project_sh(faces, order)
        want = ref.project_reference(faces, order)
        assert got.shape == (sh.n_coeffs(order), 3) and got.dtype == np.float64
        np.testing.assert_allclose(got, want, rtol=0, atol=tol.SH_PROJECTION * np.abs(want).max())


def test_lambert_band_factors_closed_form_and_quadrature():
    a = sh.lambert_band_factors(4)
    np.testing.assert_allclose(a, [math.pi, 2 * math.pi / 3, math.pi / 4, 0.0, -math.pi / 24], rtol=1e-15, atol=1e-15)
    for l in range(5):
        assert a[l] == pytest.approx(ref.lambert_factor_quadrature(l), abs=1e-13)


# -- Physical cases -----------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [5, 16, 32])
def test_constant_environment(n):
    c = 2.5
    faces = np.full((6, n, n, 3), c, np.float32)
    coeffs = sh.project_sh(faces, 4)
    np.testing.assert_allclose(coeffs[0], c * math.sqrt(4 * math.pi), rtol=tol.SH_CONSTANT_L00)
    assert np.abs(coeffs[1:16]).max() < tol.SH_CONSTANT_OTHERS * c
    assert np.abs(coeffs[16:]).max() < tol.SH_CONSTANT_BAND4 * c / n**2
    e_lm = sh.irradiance_sh(coeffs[:9])
    normals = cubemap.texel_directions(7).reshape(-1, 3)
    np.testing.assert_allclose(sh.eval_sh(e_lm, normals), math.pi * c, rtol=tol.SH_IRRADIANCE_CONSTANT)
    assert sh.min_irradiance(e_lm) == pytest.approx(np.full(3, math.pi * c), rel=tol.SH_IRRADIANCE_CONSTANT)
    np.testing.assert_allclose(sh.irradiance_cube_from_sh(e_lm, 4), math.pi * c, rtol=1e-6)
    for window in ("hann", "lanczos"):
        np.testing.assert_allclose(
            sh.eval_sh(sh.irradiance_sh(coeffs[:9], window, 0), normals), math.pi * c, rtol=tol.SH_IRRADIANCE_CONSTANT
        )


def test_constant_environment_exact_cube():
    c = 1.5
    faces = np.full((6, 64, 64, 3), c, np.float32)
    exact = sh.irradiance_cube(faces, 8)
    assert exact.shape == (6, 8, 8, 3) and exact.dtype == np.float32
    # the texel-centre sum of max(n . w, 0) Omega is pi to the midpoint rule's accuracy
    np.testing.assert_allclose(exact, math.pi * c, rtol=tol.EXACT_CONSTANT)
    want = ref_prefilter.irradiance_reference(faces, cubemap.texel_directions(8).reshape(-1, 3))
    np.testing.assert_allclose(exact.reshape(-1, 3), want, rtol=tol.EXACT_STORAGE)


def test_irradiance_cube_is_the_texel_sum_where_cells_are_texels(rng):
    """With the irradiance grid as fine as a cube input, every cell holds one texel and (**) of
    sh.irradiance_from_sums is the brute-force sum over the input's texels, to float32 storage."""
    faces = rng.uniform(0, 1, size=(6, 12, 12, 3)).astype(np.float32)
    faces[2, 3, 4] = 500.0  # a bright texel, summed apart
    normals = cubemap.texel_directions(5).reshape(-1, 3)
    cube = sh.irradiance_cube(faces, 5, fine_size=12).astype(np.float64).reshape(-1, 3)
    want = ref_prefilter.irradiance_reference(faces, normals)
    np.testing.assert_allclose(cube, want, rtol=0, atol=tol.EXACT_STORAGE * want.max())


def test_directional_light_coefficients():
    # N odd: the centre texel of +Z looks exactly along +z, of +X along +x
    n, power = 15, 3.0
    c = n // 2
    coeffs = sh.project_sh(single_texel(n, 4, c, c, power))
    want = np.zeros(9)
    want[0], want[2], want[6] = 0.282095, 0.488603, 0.315392 * 2
    np.testing.assert_allclose(coeffs[:, 1] / power, want, atol=1e-6)
    want_exact = np.array([Y00, 0, math.sqrt(3 / (4 * math.pi)), 0, 0, 0, 2 * math.sqrt(5 / (16 * math.pi)), 0, 0])
    np.testing.assert_allclose(coeffs[:, 0] / power, want_exact, atol=1e-12)
    coeffs_x = sh.project_sh(single_texel(n, 0, c, c, power)) / power
    want_x = np.array(
        [
            Y00,
            0,
            0,
            math.sqrt(3 / (4 * math.pi)),
            0,
            0,
            -math.sqrt(5 / (16 * math.pi)),
            0,
            math.sqrt(15 / (16 * math.pi)),
        ]
    )
    np.testing.assert_allclose(coeffs_x[:, 2], want_x, atol=1e-12)
    # any texel: L_lm = power * Y_lm(d_j), the delta's analytic coefficients
    d = cubemap.texel_directions(n)[3, 2, 11]
    np.testing.assert_allclose(
        sh.project_sh(single_texel(n, 3, 2, 11, power), 4)[:, 0],
        power * ref.basis_cartesian(d),
        atol=1e-12 * power * 10,
    )


def test_directional_light_irradiance():
    n, power = 15, 2.0
    c = n // 2
    faces = single_texel(n, 4, c, c, power)
    light = np.array([0.0, 0.0, 1.0])
    coeffs = sh.project_sh(faces)
    power = coeffs[0, 0] / Y00  # the power the float32 cube holds (float32 rounding of power / Omega)
    e_lm = sh.irradiance_sh(coeffs)
    normals = ref.gauss_cube_quadrature(12)[0]
    t = normals @ light
    e = sh.eval_sh(e_lm, normals)[:, 0]
    # the SH irradiance is exactly the order-2 kernel...
    np.testing.assert_allclose(e, power * k2(t), atol=1e-12 * power)
    # ...within 3/32 of the power of the true max(n . l, 0), the bound attained at the terminator
    err = np.abs(e - power * np.maximum(t, 0))
    assert err.max() <= tol.DELTA_ORDER2_BOUND * power * (1 + 1e-12)
    horizon = np.array([[1.0, 0.0, 0.0]])
    assert sh.eval_sh(e_lm, horizon)[0, 0] == pytest.approx(power * 3 / 32, rel=1e-12)
    # the minimum: k2'(t) = 0 at t = -8/15, k2 = -19/480
    assert sh.min_irradiance(e_lm)[0] == pytest.approx(-19 / 480 * power, rel=tol.SH_MIN_IRRADIANCE)
    minima, where = sh.min_irradiance(e_lm, return_direction=True)
    assert where[0] @ light == pytest.approx(-8 / 15, abs=1e-6)
    # the exact cube: power max(n . l, 0) up to the texel's extent
    normals = cubemap.texel_directions(6).reshape(-1, 3)
    exact = sh.irradiance_cube(faces, 6).reshape(-1, 3)[:, 1]
    np.testing.assert_allclose(exact, power * np.maximum(normals @ light, 0), atol=tol.DELTA_EXACT_N15 * power)


# -- Rotations ---------------------------------------------------------------------------------------


def analytic_environment(directions) -> np.ndarray:
    """A smooth, asymmetric environment with content in every band: (..., 3) float."""
    a = np.array([0.3, -0.5, 0.8])
    b = np.array([-0.7, 0.2, 0.4])
    d = directions
    f0 = np.exp(1.5 * d @ a)
    f1 = 1 + (d @ b) ** 2 + 0.3 * d[..., 0] * d[..., 1] * d[..., 2]
    f2 = 2 + d[..., 0] ** 3 - d[..., 2] * d[..., 1] ** 3
    return np.stack([f0, f1, f2], axis=-1)


@pytest.mark.parametrize("axis", ["x", "y", "z"])
@pytest.mark.parametrize("degrees", [90, 180, 270])
def test_rotation_permutes_and_signs_coefficients(axis, degrees):
    n = 12
    rot = ref.rotation(axis, degrees)
    d = cubemap.texel_directions(n)
    base = sh.project_sh(analytic_environment(d).astype(np.float32), 4)
    # the environment rotated by R: f'(d) = f(R^T d), evaluated at the same texel centres
    turned = sh.project_sh(analytic_environment(d @ rot).astype(np.float32), 4)
    scale = tol.SH_ROTATION * np.abs(base[0]).max()
    np.testing.assert_allclose(turned[0], base[0], atol=scale)
    # band 1: (L11, L1-1, L10) is a vector, v' = R v
    v = base[[3, 1, 2]]
    np.testing.assert_allclose(turned[[3, 1, 2]], rot @ v, atol=scale)
    # band 2: the quadratic form d^T Q d turns as Q' = R Q R^T
    for c in range(3):
        q = ref.band2_matrix(base[:, c])
        np.testing.assert_allclose(ref.band2_matrix(turned[:, c]), rot @ q @ rot.T, atol=scale)
    if axis == "z":  # every band: (L_lm, L_l-m) turns by the angle m alpha
        alpha = math.radians(degrees)
        for l in range(5):
            for m in range(1, l + 1):
                a, b = base[sh.sh_index(l, m)], base[sh.sh_index(l, -m)]
                cm, sm = round(math.cos(m * alpha)), round(math.sin(m * alpha))
                np.testing.assert_allclose(turned[sh.sh_index(l, m)], a * cm - b * sm, atol=scale)
                np.testing.assert_allclose(turned[sh.sh_index(l, -m)], a * sm + b * cm, atol=scale)
            np.testing.assert_allclose(turned[sh.sh_index(l, 0)], base[sh.sh_index(l, 0)], atol=scale)


# -- The quadratic form, windows, minimum -------------------------------------------------------------


def test_irradiance_matrix_equals_sh_evaluation(rng):
    faces = sun_and_sky(12, [0.2, 0.9, 0.3], 50.0, 0.99)
    coeffs = sh.project_sh(faces)
    # RH2001's printed c1..c5 are products of already-rounded values: they match the exact
    # expressions to the 6th decimal (c3 = 0.7431239 exactly vs 0.743125 printed)
    assert (sh.C1, sh.C2, sh.C3, sh.C4, sh.C5) == pytest.approx(
        (0.429043, 0.511664, 0.743125, 0.886227, 0.247708), abs=1.5e-6
    )
    normals = rng.normal(size=(500, 3))
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    n4 = np.concatenate([normals, np.ones((500, 1))], axis=-1)
    for window, param in (("none", 0), ("hann", 0), ("lanczos", 2.5)):
        m = sh.irradiance_matrices(coeffs, window, param)
        assert m.shape == (3, 4, 4)
        np.testing.assert_array_equal(m, np.swapaxes(m, 1, 2))
        quad = np.einsum("qi,cij,qj->qc", n4, m, n4)
        want = sh.eval_sh(sh.irradiance_sh(coeffs, window, param), normals)
        np.testing.assert_allclose(quad, want, atol=tol.SH_MATRIX * np.abs(want).max())
    # higher orders: the matrix is the order-2 part
    coeffs4 = sh.project_sh(faces, 4)
    np.testing.assert_allclose(sh.irradiance_matrices(coeffs4), sh.irradiance_matrices(coeffs4[:9]), rtol=1e-15)


def test_window_weights():
    assert np.array_equal(sh.sh_window_weights(2, "none"), [1, 1, 1])
    hann = [0.5 * (1 + math.cos(math.pi * l / 4)) for l in range(4)] + [0.0]
    np.testing.assert_allclose(sh.sh_window_weights(4, "hann", 4.0), hann, atol=1e-16)
    lanczos = [1.0] + [math.sin(math.pi * l / 3) / (math.pi * l / 3) for l in (1, 2)]
    np.testing.assert_allclose(sh.sh_window_weights(2, "lanczos", 3.0), lanczos, rtol=1e-15)
    for window in ("hann", "lanczos"):
        for order in (1, 2, 4):
            safe = sh.safe_window_param(order, window)
            w = sh.sh_window_weights(order, window, safe)
            assert sh._kernel_minimum(w) >= 0
            assert sh._kernel_minimum(sh.sh_window_weights(order, window, safe * 1.01)) < 0
    assert sh.safe_window_param(2, "hann") == pytest.approx(2.0, abs=1e-9)


def test_window_settings_are_validated():
    coeffs = np.zeros((9, 3))
    with pytest.raises(SettingsError, match="without a window"):
        sh.irradiance_sh(coeffs, "none", 2.0)
    with pytest.raises(SettingsError, match="unknown SH window"):
        sh.irradiance_sh(coeffs, "gauss")
    with pytest.raises(SettingsError, match=">= 0"):
        sh.irradiance_sh(coeffs, "hann", -1)
    with pytest.raises(SettingsError):
        sh.irradiance_sh(coeffs, "hann", float("nan"))
    for bad in (5, -1, 2.0, True):
        with pytest.raises(SettingsError):
            sh.project_sh(np.ones((6, 2, 2, 3), np.float32), bad)


def test_deringing_a_sun_of_1e4_times_the_sky():
    n = 16
    faces = np.ones((6, n, n, 3), np.float32)  # sky of radiance 1
    sky_power = 4 * math.pi
    faces[4, 5, 9] += 1e4 * sky_power / cubemap.texel_solid_angles(n)[5, 9]  # sun: 1e4 x the sky's power
    coeffs = sh.project_sh(faces)
    plain = sh.min_irradiance(sh.irradiance_sh(coeffs))
    assert np.all(plain < -100)  # rings far below zero opposite the sun
    for window in ("hann", "lanczos"):
        width = sh.resolve_window_param(coeffs, window, 0)
        assert width >= sh.safe_window_param(2, window)
        minima = sh.min_irradiance(sh.irradiance_sh(coeffs, window, 0))
        assert np.all(minima >= 0)
        # a wider window (less smoothing) than the automatic one goes negative again
        assert np.any(sh.min_irradiance(sh.irradiance_sh(coeffs, window, width * 1.05)) < 0)
    # a low-range map needs no smoothing: the automatic width is the top of the search range
    mild = sh.project_sh(sun_and_sky(8, [0, 1, 0], 0.5, 0.9))
    assert sh.resolve_window_param(mild, "hann", 0) == pytest.approx(24.0)


# -- Exact cube: the pyramid and the comparison -------------------------------------------------------


def test_latlong_irradiance_is_the_texel_sum_within_the_horizon_band(rng):
    """A lat-long input with a sun: the bright excess exact, the rest through the 64-face grid,
    within the horizon band bound of the grid's cells of the brute-force sum over the texels."""
    from cubebake.layouts import EnvMap
    from cubebake.texels import input_texels

    h, w = 64, 128
    d = cubemap.latlong_directions(h, w)
    pixels = (0.5 + 0.3 * d[..., 1:2] * np.array([0.5, 0.8, 1.0]) * rng.uniform(0.5, 1.0, (h, w, 3))).astype(np.float32)
    pixels[20, 40] = 3e4
    env = EnvMap("latlong", pixels, "latlong", "x", w, h)
    normals = cubemap.texel_directions(6).reshape(-1, 3)
    cube = sh.irradiance_cube(input_texels(env, 25.0), 6).astype(np.float64).reshape(-1, 3)
    truth = ref_prefilter.input_texels(env, 25.0)
    want = ref_prefilter.irradiance_reference(truth, normals)
    fine = sh.FINE_SOURCE_SIZE
    f, s, t = cubemap.direction_to_face_uv(truth.directions)
    cell = (f * fine + cubemap.face_coordinate_to_index(t, fine)) * fine + cubemap.face_coordinate_to_index(s, fine)
    rest = np.minimum(truth.radiance, 3e4 / 10)  # the bound of the rest (the sun's excess is exact)
    energy = np.stack(
        [np.bincount(cell, weights=rest[:, c] * truth.solid_angles, minlength=6 * fine * fine) for c in range(3)],
        axis=1,
    ).reshape(6, fine, fine, 3)
    bound = ref.horizon_band_bound(energy, normals)
    assert np.all(np.abs(cube - want) <= bound + tol.EXACT_STORAGE * want.max())


@pytest.mark.parametrize(
    "n, fine, size",
    [(15, 15, 5), (30, 30, 7), (24, 24, 9), (64, 16, 6), pytest.param(64, 64, 13, marks=pytest.mark.slow)],
)
def test_tiled_walk_is_the_brute_force_sum_in_float64(rng, n, fine, size):
    # quadtrees of 1 (15), 2 (30), 4 (24 12 6 3), 5 (16 .. 1) and 7 (64 .. 1) levels; output sizes
    # that leave partial tiles; 64 -> 16 gives fine moments whose channels point different ways
    from cubebake.texels import bin_texels, cube_texels

    faces = sun_and_sky(n, [0.4, 0.5, 0.77], 2e3, 0.995) * rng.uniform(0.2, 1.0, (6, n, n, 3)).astype(np.float32)
    moments = bin_texels(cube_texels(faces), irradiance_size=fine).irradiance
    e = sh._cosine_convolve(moments, size)
    normals = cubemap.texel_directions(size).reshape(-1, 3)
    star = np.maximum(np.einsum("pck,qk->qpc", moments.reshape(-1, 3, 3), normals), 0).sum(axis=1)
    np.testing.assert_allclose(e, star, rtol=tol.EXACT_FLOAT64, atol=0)


def test_coarser_grids_stay_within_the_horizon_band_bound():
    n = 64
    faces = sun_and_sky(n, [0.4, 0.5, 0.77], 5e3)
    normals = cubemap.texel_directions(8).reshape(-1, 3)
    full = sh.irradiance_cube(faces, 8, fine_size=n).astype(np.float64).reshape(-1, 3)
    for fine in (32, 16):
        reduced = sh.irradiance_cube(faces, 8, fine_size=fine).astype(np.float64).reshape(-1, 3)
        bound = ref.horizon_band_bound(ref.box_reduce_energy(faces, n // fine), normals) + ref.horizon_band_bound(
            ref.box_reduce_energy(faces, 1), normals
        )
        assert np.all(np.abs(reduced - full) <= bound + 1e-5 * full)


def test_default_grid_changes_irradiance_by_a_tiny_amount():
    # 256-face cube with a sun of 5e3 x the sky: the default grid (64) and 128 vs 256 (the
    # brute-force sum over the texels); the changes sit in the band around the horizon, of the
    # rest only (the sun's excess is exact)
    faces = sun_and_sky(256, [0.4, 0.5, 0.77], 5e3)
    full = sh.irradiance_cube(faces, 12, fine_size=256).astype(np.float64)
    for fine, (to_mean, relative) in ((64, tol.PYRAMID_64), (128, tol.PYRAMID_128)):
        diff = np.abs(sh.irradiance_cube(faces, 12, fine_size=fine) - full)
        assert diff.max() / full.mean() < to_mean
        assert (diff / full).max() < relative
    assert sh.FINE_SOURCE_SIZE == 64


def test_compare_irradiance():
    exact = np.full((6, 4, 4, 3), 2.0, np.float32)
    same = sh.compare_irradiance(exact, exact)
    assert same == {
        "rms_relative": 0.0,
        "mean_relative": 0.0,
        "max_relative": 0.0,
        "max_relative_to_mean": 0.0,
        "mean_relative_to_mean": 0.0,
    }
    approx = exact.copy()
    approx[2, 1, 1, 0] = 2.2
    stats = sh.compare_irradiance(exact, approx)
    omega = cubemap.texel_solid_angles(4)
    assert stats["max_relative"] == pytest.approx(0.1, rel=1e-6)
    assert stats["mean_relative"] == pytest.approx(0.1 * omega[1, 1] / (3 * 4 * math.pi), rel=1e-6)
    assert stats["rms_relative"] == pytest.approx(math.sqrt(0.01 * omega[1, 1] / (3 * 4 * math.pi)), rel=1e-6)
    assert stats["max_relative_to_mean"] == pytest.approx(0.1, rel=1e-6)
    # channel R differs by 0.2 at one texel: mean |diff| / mean exact = 0.2 omega / (4 pi 2), a third of it over RGB
    assert stats["mean_relative_to_mean"] == pytest.approx(0.2 * omega[1, 1] / (4 * math.pi * 2) / 3, rel=1e-6)
    with pytest.raises(ValueError):
        sh.compare_irradiance(exact, exact[:, :2, :2])


# -- Normalization, sidecar, determinism, validation --------------------------------------------------


def test_average_rgb_is_band_zero(rng):
    faces = sun_and_sky(24, [0.1, -0.3, 0.9], 300.0, 0.99) * rng.uniform(0.5, 2, 3).astype(np.float32)
    average = cubemap.solid_angle_weighted_mean(faces)
    coeffs = sh.project_sh(faces)
    np.testing.assert_allclose(average, coeffs[0] * Y00, rtol=tol.AVERAGE_VS_L00)


def test_sidecar_object():
    faces = sun_and_sky(12, [0.3, 0.8, 0.5], 80.0, 0.99)
    coeffs = sh.project_sh(faces)
    average = cubemap.solid_angle_weighted_mean(faces)
    stats = sh.compare_irradiance(sh.irradiance_cube(faces, 8), sh.irradiance_cube_from_sh(sh.irradiance_sh(coeffs), 8))
    side = sh.sh_sidecar(coeffs, average, 2, "hann", 0, irradiance_stats=stats)
    text = json.dumps(side, allow_nan=False)
    back = json.loads(text)
    assert back["basis"]["name"] == "real-sh-rh2001" and back["basis"]["formulas"] == sh.basis_formulas(2)
    assert back["order"] == 2
    np.testing.assert_array_equal(back["radiance"], coeffs)
    np.testing.assert_allclose(back["normalized_radiance"], coeffs / average, rtol=1e-15)
    np.testing.assert_allclose(np.array(back["normalized_radiance"])[0] * Y00, 1.0, rtol=tol.AVERAGE_VS_L00)
    width = sh.resolve_window_param(coeffs, "hann", 0)
    assert back["window"] == {
        "requested": "hann",
        "name": "hann",
        "requested_param": 0.0,
        "param": width,
        "band_weights": sh.sh_window_weights(2, "hann", width).tolist(),
    }
    np.testing.assert_array_equal(back["irradiance"], sh.irradiance_sh(coeffs, "hann", 0))
    np.testing.assert_array_equal(back["irradiance_matrix"], sh.irradiance_matrices(coeffs, "hann", width))
    assert back["min_irradiance"] == sh.min_irradiance(sh.irradiance_sh(coeffs, "hann", 0)).tolist()
    assert back["irradiance_negative"] is False
    assert back["irradiance_vs_exact"] == stats
    plain = sh.sh_sidecar(coeffs, average, 2)
    assert plain["window"]["param"] == 0.0 and plain["irradiance_vs_exact"] is None
    assert sh.sh_sidecar(coeffs, [0.0, 1.0, 1.0], 2)["normalized_radiance"] is None
    with pytest.raises(ValueError):
        sh.sh_sidecar(coeffs, average, 4)


def test_results_are_bit_identical_at_any_thread_count():
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("numba has a single thread here: nothing to compare")
    faces = sun_and_sky(32, [0.4, 0.5, 0.77], 1e3, 0.99)
    dirs = cubemap.texel_directions(9).reshape(-1, 3)
    before = numba.get_num_threads()
    results = []
    try:
        for threads in (1, 2):
            numba.set_num_threads(threads)
            coeffs = sh.project_sh(faces, 4)
            results.append(
                (
                    coeffs.tobytes(),
                    sh.irradiance_cube(faces, 6, fine_size=16).tobytes(),
                    sh.eval_sh(coeffs, dirs).tobytes(),
                )
            )
    finally:
        numba.set_num_threads(before)
    assert results[0] == results[1]


def test_input_validation():
    with pytest.raises(ValueError, match=r"\(6, N, N, 3\)"):
        sh.project_sh(np.ones((6, 4, 5, 3), np.float32))
    with pytest.raises(ValueError, match=r"\(6, N, N, 3\)"):
        sh.irradiance_cube(np.ones((6, 4, 4, 4), np.float32))
    bad = np.ones((6, 4, 4, 3), np.float32)
    bad[1, 2, 3, 0] = np.nan
    with pytest.raises(InputError, match="NaN"):
        sh.project_sh(bad)
    with pytest.raises(SettingsError):
        sh.irradiance_cube(np.ones((6, 4, 4, 3), np.float32), 0)
    with pytest.raises(ValueError):
        sh.eval_sh(np.zeros((8, 3)), [[0, 0, 1]])
    with pytest.raises(ValueError):
        sh.eval_sh(np.zeros((9, 3)), [[0, 0, 0]])
    # float64 input is accepted (converted to float32)
    np.testing.assert_allclose(sh.project_sh(np.ones((6, 4, 4, 3))), sh.project_sh(np.ones((6, 4, 4, 3), np.float32)))


# -- The team's photographed maps (cubebake.layouts / cubebake.resample from branch io) ---------------

ENVMAP_FACES = 64
_cube_cache: dict[str, np.ndarray] = {}


def envmap_cube(name: str) -> np.ndarray:
    """``name`` from ../shared/envmaps as a 64-face cube (6, 64, 64, 3) float32 (cached per session)."""
    from tests.conftest import shared_envmap

    path = shared_envmap(name)  # skips when absent
    if name not in _cube_cache:
        from cubebake.layouts import load_envmap
        from cubebake.resample import to_cube

        _cube_cache[name] = np.asarray(to_cube(load_envmap(path), ENVMAP_FACES), np.float32)[..., :3]
    return _cube_cache[name]


@pytest.mark.parametrize("name", sorted(tol.SH_ENVMAP_ERRORS))
def test_envmap_sh_irradiance_within_what_order_2_allows(name):
    faces = envmap_cube(name)
    coeffs = sh.project_sh(faces)
    average = cubemap.solid_angle_weighted_mean(faces)
    np.testing.assert_allclose(average, coeffs[0] * Y00, rtol=tol.AVERAGE_VS_L00)
    exact = sh.irradiance_cube(faces, 16)
    approx = sh.irradiance_cube_from_sh(sh.irradiance_sh(coeffs), 16)
    # the bound for any non-negative environment: |E_SH - E| <= (3/32) x power, power = sqrt(4 pi) L00
    power = math.sqrt(4 * math.pi) * coeffs[0]
    worst = np.abs(approx.astype(np.float64) - exact).max(axis=(0, 1, 2))
    assert np.all(worst <= tol.DELTA_ORDER2_BOUND * power)
    stats = sh.compare_irradiance(exact, approx)
    mean_ceiling, max_ceiling = tol.SH_ENVMAP_ERRORS[name]
    assert stats["mean_relative"] <= mean_ceiling, stats
    assert stats["max_relative_to_mean"] <= max_ceiling, stats
    # maps that ring below zero are repaired by the automatic windows
    e_lm = sh.irradiance_sh(coeffs)
    if np.any(sh.min_irradiance(e_lm) < 0):
        for window in ("hann", "lanczos"):
            assert np.all(sh.min_irradiance(sh.irradiance_sh(coeffs, window, 0)) >= 0)


def test_kerner_cube_and_latlong_give_the_same_coefficients():
    cube = sh.project_sh(envmap_cube("openexr_KernerEnvCube.exr"))
    latlong = sh.project_sh(envmap_cube("openexr_KernerEnvLatLong.exr"))
    assert np.all(np.abs(cube - latlong) <= tol.KERNER_CUBE_VS_LATLONG * cube[0])


def test_analytic_delta_light(rng):
    # L_lm = power Y_lm(l) for a delta of power ``power`` along l, with no cube involved
    light = np.array([0.36, -0.48, 0.8])
    power = 7.0
    coeffs = np.repeat(power * ref.basis_cartesian(light)[:9, None], 3, axis=1)
    e_lm = sh.irradiance_sh(coeffs)
    normals = rng.normal(size=(400, 3))
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    t = normals @ light
    np.testing.assert_allclose(sh.eval_sh(e_lm, normals)[:, 0], power * k2(t), rtol=1e-13, atol=1e-13)
    n4 = np.concatenate([normals, np.ones((400, 1))], axis=-1)
    quad = np.einsum("qi,ij,qj->q", n4, sh.irradiance_matrices(coeffs)[0], n4)
    np.testing.assert_allclose(quad, power * k2(t), rtol=1e-12, atol=1e-12)
    assert np.abs(sh.eval_sh(e_lm, normals)[:, 0] - power * np.maximum(t, 0)).max() <= tol.DELTA_ORDER2_BOUND * power
    minima, where = sh.min_irradiance(e_lm, return_direction=True)
    np.testing.assert_allclose(minima, -19 / 480 * power, rtol=tol.SH_MIN_IRRADIANCE)
    np.testing.assert_allclose(where @ light, -8 / 15, atol=1e-6)


def test_auto_window_is_the_weakest_that_keeps_the_irradiance_non_negative():
    """``auto`` (the bake's default): no window where nothing rings, else hann at the width that
    resolve_window_param finds, whose irradiance is non-negative."""
    ringing = sh.project_sh(sun_and_sky(12, [0.3, 0.8, 0.5], 1000.0, 0.99))
    assert np.any(sh.min_irradiance(sh.irradiance_sh(ringing)) < 0)
    window, width = sh.resolve_window(ringing, "auto")
    assert (window, width) == ("hann", sh.resolve_window_param(ringing, "hann", 0))
    assert np.all(sh.min_irradiance(sh.irradiance_sh(ringing, "auto")) >= 0)
    np.testing.assert_array_equal(sh.irradiance_sh(ringing, "auto"), sh.irradiance_sh(ringing, "hann", width))
    smooth = sh.project_sh(sun_and_sky(12, [0.3, 0.8, 0.5], 2.0, 0.9))
    assert sh.resolve_window(smooth, "auto") == ("none", 0.0)
    np.testing.assert_array_equal(sh.irradiance_sh(smooth, "auto"), sh.irradiance_sh(smooth, "none"))
    with pytest.raises(SettingsError, match="resolve it first"):
        sh.sh_window_weights(2, "auto")
    side = sh.sh_sidecar(ringing, np.ones(3), 2, "hann", width, requested=("auto", 0.0))
    assert side["window"]["requested"] == "auto" and side["window"]["name"] == "hann"


def test_a_window_that_reaches_zero_exactly_is_not_ringing():
    """One texel of light: the automatic window is hann at its safe width, whose irradiance is
    exactly zero facing away from the texel; the float64 residue there (about -1e-15 of the mean)
    is not reported as ringing, while the unwindowed irradiance, which rings, is."""
    n = 16
    faces = np.zeros((6, n, n, 3), np.float32)
    faces[2, 3, 5] = 1.0  # a texel whose residue is negative (-1.6e-18, the mean is 2.3e-3)
    coeffs = sh.project_sh(faces)
    window, width = sh.resolve_window(coeffs, "auto")
    assert (window, width) == ("hann", sh.safe_window_param(2, "hann"))
    side = sh.sh_sidecar(coeffs, np.ones(3), 2, "auto")
    mean = side["irradiance"][0][0] * 0.5 / math.sqrt(math.pi)
    assert all(abs(m) < 1e-12 * mean for m in side["min_irradiance"])
    assert side["irradiance_negative"] is False
    plain = sh.sh_sidecar(coeffs, np.ones(3), 2, "none")
    assert min(plain["min_irradiance"]) < -0.01 * mean and plain["irradiance_negative"] is True
    assert sh.irradiance_negative(sh.irradiance_sh(coeffs)) is True


@pytest.mark.parametrize("window", ["hann", "lanczos"])
def test_the_stored_safe_widths_are_what_the_scan_finds(window):
    for order in range(0, 5):
        assert sh.SAFE_WINDOW_PARAMS[(window, order)] == sh.scan_safe_window_param(order, window)
        assert sh.safe_window_param(order, window) == sh.scan_safe_window_param(order, window)
