"""The coordinate convention: face table, texel centres, solid angles, lat-long and probe maps."""

from __future__ import annotations

import numpy as np
import pytest

from cubebake import cubemap
from tests.tolerances import LUMINANCE_FLOAT32, ROUND_TRIP_DIRECTION, SOLID_ANGLE_SUM


@pytest.mark.parametrize("n", [1, 2, 3, 7, 16, 64, 100, 512, 1024])
def test_texel_solid_angles_sum_to_4pi(n):
    omega = cubemap.texel_solid_angles(n)
    assert omega.shape == (n, n)
    assert np.all(omega > 0)
    assert abs(6.0 * omega.sum() - 4.0 * np.pi) < SOLID_ANGLE_SUM


def test_face_table_matches_the_documented_formulas():
    s, t = 0.3, -0.7
    want = {
        0: (1, -t, -s),
        1: (-1, -t, s),
        2: (s, 1, t),
        3: (s, -1, -t),
        4: (s, -t, 1),
        5: (-s, -t, -1),
    }
    for face, d in want.items():
        d = np.array(d, float) / np.linalg.norm(d)
        np.testing.assert_allclose(cubemap.face_uv_to_direction(face, s, t), d, atol=1e-15)


def test_face_centres_look_along_their_axes():
    dirs = cubemap.face_uv_to_direction(np.arange(6), 0.0, 0.0)
    np.testing.assert_array_equal(dirs, [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])


@pytest.mark.parametrize("n", [1, 5, 32])
def test_direction_face_round_trip(n):
    dirs = cubemap.texel_directions(n)
    face, s, t = cubemap.direction_to_face_uv(dirs)
    np.testing.assert_array_equal(face, np.broadcast_to(np.arange(6)[:, None, None], (6, n, n)))
    c = cubemap.texel_centers(n)
    np.testing.assert_allclose(s, np.broadcast_to(c[None, None, :], (6, n, n)), atol=ROUND_TRIP_DIRECTION)
    np.testing.assert_allclose(t, np.broadcast_to(c[None, :, None], (6, n, n)), atol=ROUND_TRIP_DIRECTION)
    back = cubemap.face_uv_to_direction(face, s, t)
    np.testing.assert_allclose(back, dirs, atol=ROUND_TRIP_DIRECTION)


def test_random_directions_round_trip(rng):
    d = rng.normal(size=(10000, 3))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    face, s, t = cubemap.direction_to_face_uv(d)
    assert np.all(np.abs(s) <= 1) and np.all(np.abs(t) <= 1)
    np.testing.assert_allclose(cubemap.face_uv_to_direction(face, s, t), d, atol=ROUND_TRIP_DIRECTION)


def test_latlong_convention_and_round_trip(rng):
    # top row +Y, centre column +Z, u = 1/4 along +X
    np.testing.assert_allclose(cubemap.latlong_to_direction(0.5, 0.0), [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(cubemap.latlong_to_direction(0.5, 0.5), [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(cubemap.latlong_to_direction(0.25, 0.5), [1, 0, 0], atol=1e-15)
    u = rng.uniform(0.001, 0.999, 1000)
    v = rng.uniform(0.001, 0.999, 1000)
    u2, v2 = cubemap.direction_to_latlong(cubemap.latlong_to_direction(u, v))
    np.testing.assert_allclose(u2, u, atol=1e-12)
    np.testing.assert_allclose(v2, v, atol=1e-12)


@pytest.mark.parametrize("h", [1, 4, 33, 512])
def test_latlong_solid_angles_sum_to_4pi(h):
    omega = cubemap.latlong_solid_angles(h, 2 * h)
    assert abs(2 * h * omega.sum() - 4 * np.pi) < SOLID_ANGLE_SUM


def test_probe_convention_and_round_trip(rng):
    np.testing.assert_allclose(cubemap.probe_to_direction(0.0, 0.0), [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(cubemap.probe_to_direction(0.5, 0.0), [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(cubemap.probe_to_direction(0.0, 0.5), [0, 1, 0], atol=1e-15)
    r = np.sqrt(rng.uniform(0, 0.98, 1000))
    phi = rng.uniform(0, 2 * np.pi, 1000)
    a, b = r * np.cos(phi), r * np.sin(phi)
    a2, b2 = cubemap.direction_to_probe(cubemap.probe_to_direction(a, b))
    np.testing.assert_allclose(a2, a, atol=1e-12)
    np.testing.assert_allclose(b2, b, atol=1e-12)


def test_probe_density_integrates_to_4pi():
    n = 2000
    c = (np.arange(n) + 0.5) / n * 2 - 1
    dens = cubemap.probe_solid_angle_density(c[None, :], c[:, None])
    total = dens.sum() * (2.0 / n) ** 2
    assert abs(total - 4 * np.pi) < 2e-3 * 4 * np.pi  # midpoint rule on a disc edge


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_luminance_is_the_rec709_sum_in_the_input_dtype(dtype, rng):
    rgb = rng.standard_normal((5, 7, 3)).astype(dtype) * 10.0
    got = cubemap.luminance(rgb)
    assert got.dtype == dtype and got.shape == (5, 7)
    want = 0.2126 * rgb[..., 0].astype(np.float64) + 0.7152 * rgb[..., 1] + 0.0722 * rgb[..., 2]
    np.testing.assert_allclose(
        got, want, rtol=LUMINANCE_FLOAT32 if dtype == np.float32 else 1e-15, atol=10 * LUMINANCE_FLOAT32
    )
    assert cubemap.luminance(np.array([1.0, 1.0, 1.0])) == pytest.approx(1.0, abs=1e-15)
