"""Resampling to a cube: constants, energy, references, round trips, orientation, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from cubebake import cubemap
from cubebake.errors import SettingsError
from cubebake.layouts import EnvMap, load_envmap
from cubebake.resample import cube_to_latlong, orientation_matrix, to_cube
from tests import naive_resample as naive
from tests.conftest import SAMPLES, shared_envmap, shared_envmap_names
from tests.tolerances import (
    CONSTANT_MAP,
    CUBE_OVERLAP_REFERENCE,
    ENERGY,
    KERNER_DIRECTION_DEG,
    KERNER_MEAN,
    KERNER_TEXEL_MEDIAN,
    KERNER_TEXEL_P90,
    KERNER_TEXEL_P99,
    LATLONG_REFERENCE_MAX,
    LATLONG_REFERENCE_MEDIAN,
    ROUND_TRIP_SMOOTH,
)


def env(kind, pixels):
    h, w = pixels.shape[-3:-1] if kind != "cube" else (pixels.shape[1], pixels.shape[1])
    return EnvMap(
        kind=kind, pixels=np.ascontiguousarray(pixels, np.float32), layout=kind, path="test", width=w, height=h
    )


CONSTANT = np.array([0.25, 1.0, 3.0], np.float32)


@pytest.mark.parametrize(
    "kind,shape,sizes",
    [
        ("latlong", (32, 64), [1, 5, 16, 33, 64]),
        ("latlong", (45, 90), [7, 31]),
        ("probe", (40, 40), [3, 12, 40]),
        ("cube", (9,), [1, 4, 9, 13, 32]),
    ],
)
@pytest.mark.parametrize("rotate_y,mirror_x", [(0.0, False), (37.0, True)])
def test_constant_map_stays_constant(kind, shape, sizes, rotate_y, mirror_x):
    if kind == "cube":
        px = np.broadcast_to(CONSTANT, (6, shape[0], shape[0], 3))
    else:
        px = np.broadcast_to(CONSTANT, shape + (3,))
        if kind == "probe":  # outside the disc is not part of the map: make it different
            a = 2 * (np.arange(shape[1]) + 0.5) / shape[1] - 1
            outside = (a[None, :] ** 2 + a[:, None] ** 2) > 1.0
            px = np.where(outside[..., None], 100.0, px)
    e = env(kind, px)
    for n in sizes:
        faces = to_cube(e, n, rotate_y, mirror_x)
        assert faces.shape == (6, n, n, 3) and faces.dtype == np.float32
        np.testing.assert_allclose(faces, np.broadcast_to(CONSTANT, faces.shape), rtol=CONSTANT_MAP)


def test_constant_cube_to_latlong():
    faces = np.broadcast_to(CONSTANT, (6, 7, 7, 3)).copy()
    for h in (1, 5, 16, 40):
        ll = cube_to_latlong(faces, h)
        assert ll.shape == (h, 2 * h, 3)
        np.testing.assert_allclose(ll, np.broadcast_to(CONSTANT, ll.shape), rtol=CONSTANT_MAP)


@pytest.mark.parametrize("m,n", [(4, 3), (3, 4), (6, 6), (8, 2), (5, 7)])
def test_cube_overlap_matches_the_float64_reference(m, n, rng):
    src = rng.uniform(0, 10, (6, m, m, 3)).astype(np.float32)
    got = to_cube(env("cube", src), n)
    np.testing.assert_allclose(got, naive.cube_overlap(src.astype(np.float64), n), rtol=CUBE_OVERLAP_REFERENCE)
    np.testing.assert_allclose(naive.cube_energy(got), naive.cube_energy(src), rtol=1e-6)


def test_identity_cube_resample_is_the_identity(rng):
    src = rng.uniform(0, 10, (6, 8, 8, 3)).astype(np.float32)
    np.testing.assert_allclose(to_cube(env("cube", src), 8), src, rtol=1e-6)
    # rotating by 360 degrees is the identity too
    np.testing.assert_allclose(to_cube(env("cube", src), 8, rotate_y=360.0), src, rtol=1e-6)


def smooth_and_sharp_latlong(h: int) -> np.ndarray:
    d = cubemap.latlong_directions(h, 2 * h)
    base = 1.0 + 0.5 * d[..., 0] + 0.25 * d[..., 1] ** 2
    px = np.stack([base, base * (1 + 0.3 * d[..., 2]), 2 - d[..., 1]], axis=-1)
    px[h // 3 : h // 3 + 2, h // 2 : h // 2 + 3] = 200.0  # a small bright patch
    return px.astype(np.float32)


def test_latlong_to_cube_matches_the_float64_reference():
    ll = smooth_and_sharp_latlong(24)
    for n in (4, 9, 16):
        got = to_cube(env("latlong", ll), n)
        want = naive.latlong_to_cube(ll, n, per_side=max(32, 512 // n))
        rel = np.abs(got - want) / want
        peak = np.abs(got - want) / want.max()  # at the patch's edges, relative to its level
        assert np.median(rel) < LATLONG_REFERENCE_MEDIAN and peak.max() < LATLONG_REFERENCE_MAX, (
            n,
            np.median(rel),
            peak.max(),
        )


def test_smooth_latlong_cube_latlong_round_trip():
    h = 32
    d = cubemap.latlong_directions(h, 2 * h)
    ll = np.stack([1.5 + d[..., 0], 1.5 + d[..., 1], 1.5 + d[..., 2]], axis=-1).astype(np.float32)
    back = cube_to_latlong(to_cube(env("latlong", ll), 48), h)
    rel = np.abs(back - ll) / ll
    assert rel.max() < ROUND_TRIP_SMOOTH, rel.max()
    np.testing.assert_allclose(naive.latlong_energy(back), naive.latlong_energy(ll), rtol=1e-3)


# Energy: the sun sample at 16, 64, 512 (it is small) and one photographed map at 16, 64, 512;
# every other shared map at 16 and 128, to keep the module fast.
ENERGY_CASES = [("sample:sun_sky.hdr", (16, 64, 512)), ("polyhaven_rooitou_park_1k.hdr", (16, 64, 512))]
ENERGY_CASES += [
    (name, (16, 128))
    for name in shared_envmap_names()
    if name not in ("polyhaven_rooitou_park_1k.hdr",) and "Orientation" not in name
]


@pytest.mark.parametrize("name,sizes", ENERGY_CASES, ids=[c[0] for c in ENERGY_CASES])
def test_energy_is_kept(name, sizes):
    path = SAMPLES / name.split(":", 1)[1] if name.startswith("sample:") else shared_envmap(name)
    e = load_envmap(path)
    want = naive.latlong_energy(e.pixels) if e.kind == "latlong" else naive.cube_energy(e.pixels)
    for n in sizes:
        got = naive.cube_energy(to_cube(e, n))
        assert np.all(np.abs(got / want - 1) < ENERGY), (n, got / want - 1)


def test_single_bright_texel_energy():
    ll = np.full((64, 128, 3), 0.01, np.float32)
    ll[20, 77] = 1e5
    e = env("latlong", ll)
    for n in (8, 16, 40, 64):
        got = naive.cube_energy(to_cube(e, n))
        assert np.all(np.abs(got / naive.latlong_energy(ll) - 1) < ENERGY), n


def mean_direction(faces: np.ndarray) -> np.ndarray:
    n = faces.shape[1]
    y = faces.astype(np.float64) @ cubemap.LUMINANCE_WEIGHTS * cubemap.texel_solid_angles(n)[None]
    d = np.einsum("fji,fjik->k", y, cubemap.texel_directions(n))
    return d / np.linalg.norm(d)


def test_kerner_cube_and_latlong_agree():
    a = to_cube(load_envmap(shared_envmap("openexr_KernerEnvLatLong.exr")), 32)
    b = to_cube(load_envmap(shared_envmap("openexr_KernerEnvCube.exr")), 32)
    np.testing.assert_allclose(
        cubemap.solid_angle_weighted_mean(b), cubemap.solid_angle_weighted_mean(a), rtol=KERNER_MEAN
    )
    angle = np.degrees(np.arccos(np.clip(np.dot(mean_direction(a), mean_direction(b)), -1, 1)))
    assert angle < KERNER_DIRECTION_DEG
    ya, yb = a @ cubemap.LUMINANCE_WEIGHTS, b @ cubemap.LUMINANCE_WEIGHTS
    rel = np.abs(ya - yb) / (0.5 * (ya + yb))
    assert np.median(rel) < KERNER_TEXEL_MEDIAN and np.percentile(rel, 90) < KERNER_TEXEL_P90
    assert np.percentile(rel, 99) < KERNER_TEXEL_P99


def _best_match(a: np.ndarray, b: np.ndarray) -> tuple[int, int]:
    """(face of b, dihedral transform index) that best matches each face of a, as a list."""
    out = []
    for f in range(6):
        scores = {}
        for g in range(6):
            for k in range(8):
                t = np.rot90(b[g], k % 4)
                t = t[:, ::-1] if k >= 4 else t
                scores[(g, k)] = np.mean((a[f] - t) ** 2)
        out.append(min(scores, key=scores.get))
    return out


def test_orientation_maps_land_on_the_table_faces():
    """OpenEXR's labelled-axes maps: the lat-long and the cube (each in its own convention) give
    the same faces, unrotated, and the dark ink of each axis label sits at its face centre."""
    a = to_cube(load_envmap(shared_envmap("openexr_OrientationLatLong.exr")), 32)
    b = to_cube(load_envmap(shared_envmap("openexr_OrientationCube.exr")), 32)
    assert _best_match(a, b) == [(f, 0) for f in range(6)]
    y = a @ cubemap.LUMINANCE_WEIGHTS
    for f in range(6):  # the label ("+X" ...) is drawn in black around each axis direction
        assert y[f, 14:18, 14:18].min() < 0.8 * np.median(y[f])


def test_rotation_and_mirror_move_content_as_documented():
    ll = np.zeros((32, 64, 3), np.float32)
    u, v = cubemap.direction_to_latlong(np.array([0.0, 0.0, 1.0]))  # a patch at +Z
    ll[int(v * 32) - 1 : int(v * 32) + 1, int(u * 64) - 1 : int(u * 64) + 1] = 1.0
    e = env("latlong", ll)
    face_of_peak = lambda faces: int(np.argmax(faces.sum(axis=(1, 2, 3))))  # noqa: E731
    assert face_of_peak(to_cube(e, 8)) == 4  # +Z
    assert face_of_peak(to_cube(e, 8, rotate_y=90)) == 0  # +Z -> +X
    assert face_of_peak(to_cube(e, 8, rotate_y=90, mirror_x=True)) == 1  # then x -> -x
    assert face_of_peak(to_cube(e, 8, rotate_y=-90)) == 1
    np.testing.assert_array_equal(orientation_matrix(90) @ [0, 0, 1], [1, 0, 0])


def test_results_do_not_depend_on_the_thread_count():
    import numba

    e = load_envmap(SAMPLES / "sun_sky.hdr")
    cube = env("cube", to_cube(e, 10))
    runs = []
    for threads in (1, numba.config.NUMBA_NUM_THREADS):
        numba.set_num_threads(threads)
        runs.append(
            (
                to_cube(e, 20, rotate_y=10.0),
                to_cube(cube, 7),
                to_cube(cube, 13, rotate_y=45.0),
                cube_to_latlong(cube.pixels, 9),
            )
        )
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    for x, y in zip(runs[0], runs[1]):
        assert x.tobytes() == y.tobytes()


def test_bad_sizes():
    e = env("latlong", np.ones((4, 8, 3)))
    for bad in (0, -3, 2.5, True, 10**6):
        with pytest.raises(SettingsError):
            to_cube(e, bad)
    with pytest.raises(SettingsError, match="finite"):
        to_cube(e, 4, rotate_y=float("nan"))
