"""The octahedral map (cubebake/octahedral.py): the mapping, its texels' solid angles, the input
layout, convert, and the octahedral chain of ``bake --shape octahedral`` with its gutter."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

import cubebake
from cubebake import cubemap, layouts, octahedral, resample
from cubebake.errors import InputError, SettingsError
from tests import reference as R
from tests.imagefiles import write_oiio
from tests.tolerances import (
    OCTAHEDRAL_CHAIN_VS_CUBE_MAX,
    OCTAHEDRAL_CHAIN_VS_CUBE_RMS,
    OCTAHEDRAL_DENSITY_MIDPOINT,
    OCTAHEDRAL_ENERGY,
    OCTAHEDRAL_INPUT_VS_LATLONG,
    OCTAHEDRAL_SEAM_RATIO,
    OCTAHEDRAL_SOLID_ANGLE,
    PREFILTER_FAST_MAX,
    PREFILTER_FAST_RMS,
    PREFILTER_FLOOR,
    ROUND_TRIP_DIRECTION,
    SOLID_ANGLE_SUM,
)

LUMA = np.array([0.2126, 0.7152, 0.0722])
BLOB = 0.5


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _smooth_latlong(h=64):
    """A smooth lat-long (low-order polynomial and a broad blob): bilinear lookups of its levels are accurate."""
    d = cubemap.latlong_directions(h, 2 * h)
    blob = np.exp(8.0 * (d @ _unit(np.array([0.3, 0.5, -0.8])) - 1.0))
    value = 1.0 + 0.4 * d[..., 0] + 0.3 * d[..., 1] ** 2 - 0.2 * d[..., 2] + BLOB * blob
    return (value[..., None] * np.array([1.0, 0.8, 0.6])).astype(np.float32)


def _sharp_latlong(h=32):
    """A lat-long with a sun (one very bright texel) and a gradient sky."""
    d = cubemap.latlong_directions(h, 2 * h)
    sky = 0.5 + 0.4 * np.maximum(d[..., 1], 0.0)
    pixels = (sky[..., None] * np.array([0.6, 0.8, 1.0])).astype(np.float32)
    pixels[h // 4, 3 * h // 5] = 2000.0
    return pixels


# -- The mapping ------------------------------------------------------------------------------------


def test_round_trips(rng):
    d = _unit(rng.normal(size=(20000, 3)))
    d = np.concatenate([d, np.eye(3), -np.eye(3), _unit(np.array([[1, 1, 0], [0, -1, -1], [-1, 0, -1.0]]))])
    a, b = octahedral.from_direction(d)
    assert np.all(np.abs(a) <= 1.0) and np.all(np.abs(b) <= 1.0)
    assert np.abs(octahedral.to_direction(a, b) - d).max() < ROUND_TRIP_DIRECTION
    c = octahedral.texel_centers(10)
    a, b = octahedral.from_direction(octahedral.texel_directions(10))
    assert np.abs(a - c[None, :]).max() < ROUND_TRIP_DIRECTION and np.abs(b - c[:, None]).max() < ROUND_TRIP_DIRECTION


def test_convention_and_folds():
    to = octahedral.to_direction
    assert np.allclose(to(0.0, 0.0), [0, 0, 1])  # centre +Z
    assert np.allclose(to(1.0, 0.0), [1, 0, 0]) and np.allclose(to(-1.0, 0.0), [-1, 0, 0])  # right +X
    assert np.allclose(to(0.0, 1.0), [0, 1, 0]) and np.allclose(to(0.0, -1.0), [0, -1, 0])  # rows down: +Y
    for corner in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        assert np.allclose(to(*corner), [0, 0, -1])
    # the square's edges fold onto themselves: (1, b) ~ (1, -b), (a, 1) ~ (-a, 1), ...
    t = np.linspace(-1.0, 1.0, 101)
    for edge in (1.0, -1.0):
        assert np.abs(to(edge, t) - to(edge, -t)).max() < 1e-15
        assert np.abs(to(t, edge) - to(-t, edge)).max() < 1e-15
    # continuity across the diamond |a| + |b| = 1 and the axes: nearby points, nearby directions
    eps = 1e-9
    s = np.linspace(0.01, 0.99, 99)
    for sa in (1, -1):
        for sb in (1, -1):
            inner = to(sa * (s - eps), sb * (1 - s - eps))
            outer = to(sa * (s + eps), sb * (1 - s + eps))
            assert np.abs(inner - outer).max() < 1e-8
    assert np.abs(to(-eps, t) - to(eps, t)).max() < 1e-8 and np.abs(to(t, -eps) - to(t, eps)).max() < 1e-8


# -- Solid angles -----------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 3, 7, 8, 16, 33, 128])
def test_solid_angles_sum_to_4pi(n):
    omega = octahedral.texel_solid_angles(n)
    assert omega.shape == (n, n) and np.all(omega > 0)
    assert abs(omega.sum() - 4.0 * np.pi) < SOLID_ANGLE_SUM
    assert abs(octahedral.quadrant_solid_angle(1.0, 1.0) - np.pi) < SOLID_ANGLE_SUM  # two octants


@pytest.mark.parametrize("n", [3, 8, 9, 17])
def test_solid_angles_match_the_reference(n):
    """Closed form (Van Oosterom-Strackee fans of the G corners) vs the independent reference
    (L'Huilier triangles of a 16 x 16 subdivision of each texel, tests/reference.py)."""
    directions, want = R.octahedral_texels(n)
    got = octahedral.texel_solid_angles(n)
    assert np.abs(got / want - 1.0).max() < OCTAHEDRAL_SOLID_ANGLE
    assert np.abs(octahedral.texel_directions(n) - directions).max() < ROUND_TRIP_DIRECTION


def test_solid_angles_match_the_density_midpoint_rule():
    """A third way: the density 1 / |P|^3 of the map (P on the octahedron) by a 300 x 300 midpoint
    rule per texel, for texels inside the diamond, outside it, on it and at the centre."""
    n, m = 8, 300
    omega = octahedral.texel_solid_angles(n)
    u = (np.arange(m) + 0.5) / m
    for j, i in [(0, 0), (3, 4), (1, 5), (2, 5), (4, 4), (7, 2)]:
        a = -1.0 + (i + u[None, :]) * 2.0 / n
        b = -1.0 + (j + u[:, None]) * 2.0 / n
        p = octahedral.octahedron_point(a, b)
        estimate = (np.linalg.norm(p, axis=-1) ** -3).sum() * (2.0 / n / m) ** 2
        assert abs(estimate / omega[j, i] - 1.0) < OCTAHEDRAL_DENSITY_MIDPOINT, (j, i)


def test_tap_axes_are_the_face_table():
    from cubebake.kernels.prefilter import TAP_FACE_AXES

    assert np.array_equal(TAP_FACE_AXES, cubemap.FACE_AXES)


# -- Input layout and convert -----------------------------------------------------------------------


def test_layout_is_explicit_only(tmp_path):
    path = tmp_path / "square.exr"
    write_oiio(path, np.ones((16, 16, 3), np.float32))
    assert layouts.load_envmap(path).kind == "probe"  # a square is a probe unless told otherwise
    env = layouts.load_envmap(path, "octahedral")
    assert env.kind == "octahedral" and env.layout == "octahedral" and env.pixels.shape == (16, 16, 3)
    wide = tmp_path / "wide.exr"
    write_oiio(wide, np.ones((16, 32, 3), np.float32))
    with pytest.raises(InputError, match="octahedral"):
        layouts.load_envmap(wide, "octahedral")


@pytest.mark.slow
def test_input_texels_match_the_reference(rng):
    from cubebake.texels import texels_of

    n = 12
    pixels = rng.random((n, n, 3)).astype(np.float32)
    texels = texels_of("octahedral", pixels, np.eye(3))
    truth = R.input_texels(layouts.EnvMap("octahedral", pixels, "octahedral", "", n, n))
    assert np.abs(texels.solid_angles() / truth.solid_angles - 1.0).max() < OCTAHEDRAL_SOLID_ANGLE
    assert np.abs(texels.directions(np.arange(n * n)) - truth.directions).max() < 1e-12


def _energy_cube(faces):
    return np.einsum("fjic,ji->c", faces.astype(np.float64), cubemap.texel_solid_angles(faces.shape[1]))


def _energy_octahedral(image):
    return np.einsum("jic,ji->c", image.astype(np.float64), octahedral.texel_solid_angles(image.shape[0]))


@pytest.mark.slow
def test_convert_round_trip_keeps_energy(tmp_path):
    """cube -> octahedral -> cube through ``cubebake convert`` (files in between), and a constant map."""
    from cubebake.convert import convert

    n = 24
    d = cubemap.texel_directions(n)
    faces = ((1.0 + 0.5 * d[..., 0] + 0.3 * d[..., 1] ** 2)[..., None] * np.array([1.0, 0.7, 0.4])).astype(np.float32)
    faces[4, 5, 7] = 40.0  # a bright texel
    cube_path = tmp_path / "cube.exr"
    write_oiio(cube_path, layouts.assemble(faces, "hcross"))
    oct_path, back_path = tmp_path / "oct.exr", tmp_path / "back.exr"
    result = convert(cube_path, oct_path, out_layout="octahedral")
    assert result.size == 2 * n
    image = layouts.load_envmap(oct_path, "octahedral").pixels
    back = convert(oct_path, back_path, layout="octahedral", out_layout="hcross")
    assert back.size == n
    again = layouts.load_envmap(back_path).pixels
    e0 = _energy_cube(layouts.load_envmap(cube_path).pixels)  # the file's half floats
    assert np.abs(_energy_octahedral(image) / e0 - 1.0).max() < OCTAHEDRAL_ENERGY
    assert np.abs(_energy_cube(again) / e0 - 1.0).max() < OCTAHEDRAL_ENERGY
    constant = np.full((6, 8, 8, 3), 2.5, np.float32)
    assert np.abs(resample.cube_to_octahedral(constant, 16) / 2.5 - 1).max() < 1e-6
    assert np.abs(resample.octahedral_to_cube(np.full((16, 16, 3), 2.5, np.float32), 8) / 2.5 - 1).max() < 1e-6


# -- The octahedral chain ---------------------------------------------------------------------------


def test_gutter_rule():
    core = np.arange(16, dtype=np.float32).reshape(4, 4, 1)
    level = octahedral.add_gutter(core)[..., 0]
    assert level.shape == (6, 6) and np.array_equal(level[1:-1, 1:-1], core[..., 0])
    assert np.array_equal(level[0, 1:-1], core[0, ::-1, 0])  # top row: row 0 mirrored
    assert np.array_equal(level[1:-1, 0], core[::-1, 0, 0])  # left column: column 0 mirrored
    assert level[0, 0] == core[3, 3, 0] and level[5, 5] == core[0, 0, 0]  # corners: the opposite corner
    assert level[0, 5] == core[3, 0, 0] and level[5, 0] == core[0, 3, 0]


@pytest.fixture(scope="module")
def smooth_bakes(tmp_path_factory):
    """A smooth lat-long baked at 32 faces as a cube chain and as an octahedral chain."""
    folder = tmp_path_factory.mktemp("smooth")
    path = folder / "smooth.exr"
    write_oiio(path, _smooth_latlong(128))
    common = dict(size=32, irradiance_size=0, normalize=False)
    cube = cubebake.bake(path, folder / "cube", formats=("exr",), **common)
    octa = cubebake.bake(path, folder / "oct", shape="octahedral", formats=("exr", "dds", "ktx2"), **common)
    return path, cube, octa


@pytest.mark.slow
def test_chain_matches_the_reference(tmp_path):
    """Every level at its own texel centres vs the input-texel brute force (the fast path's bounds)."""
    path = tmp_path / "sun.exr"
    write_oiio(path, _sharp_latlong())
    result = cubebake.bake(path, tmp_path / "out", size=16, shape="octahedral", irradiance_size=0, normalize=False)
    truth = R.input_texels(layouts.load_envmap(path))
    exponents = [row["exponent"] for row in result.sidecar["levels"]]
    for level, e in zip(result.chain, exponents):
        directions = octahedral.level_directions(level.shape[0]).reshape(-1, 3)
        want = R.prefilter_reference(truth, e, directions) @ LUMA
        got = level[1:-1, 1:-1, :3].reshape(-1, 3).astype(np.float64) @ LUMA
        err = np.abs(got - want) / np.maximum(want, PREFILTER_FLOOR * want.max())
        assert np.sqrt((err**2).mean()) < PREFILTER_FAST_RMS and err.max() < PREFILTER_FAST_MAX, (e, err.max())


def test_chain_matches_the_cube_chain(smooth_bakes, rng):
    """Bilinear lookups of both chains at random directions, a smooth map, the levels of at least 16
    faces (coarser ones are undersampled by both grids: docs/octahedral.md has every level's
    figures); and the MIP level in alpha of every level."""
    _, cube, octa = smooth_bakes
    assert len(octa.chain) == len(cube.chain) - 1  # the octahedral chain stops at 2-texel faces
    directions = _unit(rng.normal(size=(3000, 3)))
    count = len(octa.chain)
    for m, level in enumerate(octa.chain):
        assert level.shape == ((64 >> m), (64 >> m), 4)
        assert np.all(level[..., 3] == np.float32(m / (count - 1)))
        if cube.chain[m].shape[1] < 16:
            continue
        got = octahedral.sample_bilinear(level[..., :3], directions) @ LUMA
        want = resample.sample_cube_bilinear(cube.chain[m][..., :3], directions) @ LUMA
        diff = np.abs(got / want - 1.0)
        assert np.sqrt((diff**2).mean()) < OCTAHEDRAL_CHAIN_VS_CUBE_RMS, m
        assert diff.max() < OCTAHEDRAL_CHAIN_VS_CUBE_MAX, m


def _crossing_paths(rng, count=24):
    """Short great-circle arcs (start, end) crossing the fold lines: the square's edges (the lower
    hemisphere's x = 0 and y = 0 half-planes), the diamond (z = 0) and the upper axes."""
    paths = []
    for _ in range(count):
        p = _unit(rng.normal(size=3) * [1, 1, 0.3] + [0, 0, -0.5])
        for axis in (0, 1):  # crossing x = 0 or y = 0 with z < 0: the square's outer edges
            a, b = p.copy(), p.copy()
            a[axis], b[axis] = -0.15, 0.15
            a[2] = b[2] = -abs(p[2]) - 0.2
            paths.append((_unit(a), _unit(b)))
        q = _unit(rng.normal(size=3))
        a, b = q.copy(), q.copy()
        a[2], b[2] = -0.15, 0.15  # the diamond
        paths.append((_unit(a), _unit(b)))
    return paths


def _max_jump_ratio(level, paths, gutter=True, samples=601):
    """max over paths of the largest step of the lookup along the path divided by the largest step
    of its neighbourhood (2 to 8 samples away on either side): about 1 where the lookup is
    continuous (its slope changes only at texel boundaries and creases), large at a jump."""
    worst = 0.0
    for a, b in paths:
        t = np.linspace(0.0, 1.0, samples)[:, None]
        path = _unit((1 - t) * a + t * b)
        values = octahedral.sample_bilinear(level, path, gutter=gutter) @ LUMA
        steps = np.abs(np.diff(values))
        k = int(np.argmax(steps[8:-8])) + 8
        around = np.concatenate([steps[k - 8 : k - 1], steps[k + 2 : k + 9]])
        worst = max(worst, steps[k] / max(around.max(), 1e-12 * np.abs(values).max()))
    return worst


def test_no_seams_under_bilinear_filtering(rng):
    """A level made from a map with detail everywhere: with its gutter, the lookup crosses every fold
    as smoothly as it moves inside the map; without it (clamped edges), the square's edges jump."""
    side = 34
    d = octahedral.level_directions(side)
    core = 1.0 + 0.5 * np.sin(5.0 * d[..., 0] + 2.0) * np.cos(4.0 * d[..., 1] - 1.0) + 0.3 * d[..., 2]
    core = (core[..., None] * np.array([1.0, 1.0, 1.0])).astype(np.float32)
    level = octahedral.add_gutter(core)
    paths = _crossing_paths(rng)
    assert _max_jump_ratio(level, paths) < OCTAHEDRAL_SEAM_RATIO
    assert _max_jump_ratio(core, paths, gutter=False) > 3 * OCTAHEDRAL_SEAM_RATIO  # the test can fail


def test_baked_levels_have_no_seams(smooth_bakes, rng):
    paths = _crossing_paths(rng, 8)
    for level in smooth_bakes[2].chain[:3]:
        assert _max_jump_ratio(level[..., :3], paths) < OCTAHEDRAL_SEAM_RATIO


def test_containers(smooth_bakes):
    from cubebake.io.exr import read_exr_mipmapped

    _, _, octa = smooth_bakes
    folder = octa.sidecar_path.parent
    count = len(octa.chain)
    shape = octa.sidecar["shape"]
    assert shape["kind"] == "octahedral" and shape["gutter"] == 1 and shape["sides"] == [64 >> m for m in range(count)]
    levels, info = read_exr_mipmapped(folder / "smooth.exr")
    assert info == {"levels": 7, "gutter": 1} and len(levels) == count  # completed to 1 x 1 in the file
    for got, want in zip(levels, octa.chain):
        assert np.allclose(got, want, rtol=2**-10, atol=0)
    ktx = (folder / "smooth.ktx2").read_bytes()
    vk_format, _, width, height, depth, layers, faces, mips, _ = struct.unpack("<9I", ktx[12:48])
    assert (width, height, depth, layers, faces, mips) == (64, 64, 0, 0, 1, count)
    dds = (folder / "smooth.dds").read_bytes()
    height, width, _, _, mips = struct.unpack("<5I", dds[12:32])
    caps2 = struct.unpack("<I", dds[112:116])[0]
    dimension, misc, array = struct.unpack("<3I", dds[132:144])
    assert (width, height, mips, caps2, dimension, misc, array) == (64, 64, count, 0, 3, 0, 1)
    assert len(dds) == 148 + sum(8 * (64 >> m) ** 2 for m in range(count))  # rgba16f, one image per level
    sidecar = json.loads(octa.sidecar_path.read_text())
    assert sidecar["settings"]["shape"] == "octahedral"


@pytest.mark.slow
def test_every_encoding(tmp_path):
    path = tmp_path / "smooth.exr"
    write_oiio(path, _smooth_latlong(16))
    for encoding in cubebake.settings.ENCODINGS:
        result = cubebake.bake(
            path, tmp_path / encoding, size=4, shape="octahedral", encoding=encoding, formats=("dds", "ktx2")
        )
        names = sorted(p.name for p in result.outputs)
        assert "smooth.ktx2" in names and "smooth.dds" in names, encoding
        ktx = (tmp_path / encoding / "smooth.ktx2").read_bytes()
        assert struct.unpack("<I", ktx[36:40])[0] == 1  # faceCount
        if (tmp_path / encoding / "smooth_miplevel.ktx2").exists():  # encodings whose alpha cannot hold the level
            level_file = (tmp_path / encoding / "smooth_miplevel.ktx2").read_bytes()
            assert struct.unpack("<I", level_file[36:40])[0] == 1


@pytest.mark.slow
def test_octahedral_input_bakes_like_the_latlong(tmp_path):
    """A lat-long converted to an octahedral map: its bake matches the brute force over its own
    texels (the fast path's bounds) and the lat-long's own bake within the resampling's blur."""
    from cubebake.convert import convert

    latlong = tmp_path / "sky.exr"
    write_oiio(latlong, _smooth_latlong(64))
    octa_path = tmp_path / "sky_oct.exr"
    convert(latlong, octa_path, out_layout="octahedral", size=64)
    common = dict(size=16, irradiance_size=0, normalize=False)
    from_octa = cubebake.bake(octa_path, tmp_path / "a", layout="octahedral", **common)
    from_latlong = cubebake.bake(latlong, tmp_path / "b", **common)
    assert from_octa.sidecar["input"]["layout"] == "octahedral"
    truth = R.input_texels(layouts.load_envmap(octa_path, "octahedral"))
    exponents = [row["exponent"] for row in from_octa.sidecar["levels"]]
    for m, (a, b, e) in enumerate(zip(from_octa.chain, from_latlong.chain, exponents)):
        n = a.shape[1]
        want = R.prefilter_reference(truth, e, R.cube_directions(n).reshape(-1, 3)) @ LUMA
        got = a[..., :3].reshape(-1, 3).astype(np.float64) @ LUMA
        err = np.abs(got - want) / np.maximum(want, PREFILTER_FLOOR * want.max())
        assert np.sqrt((err**2).mean()) < PREFILTER_FAST_RMS and err.max() < PREFILTER_FAST_MAX, m
        other = b[..., :3].reshape(-1, 3).astype(np.float64) @ LUMA
        assert np.abs(got / other - 1).max() < OCTAHEDRAL_INPUT_VS_LATLONG, m


def test_settings_errors(tmp_path):
    with pytest.raises(SettingsError, match="power-of-two"):
        cubebake.BakeSettings(size=24, shape="octahedral")
    with pytest.raises(SettingsError, match="emit-shader"):
        cubebake.BakeSettings(shape="octahedral", emit_shader=("glsl",))
    with pytest.raises(SettingsError, match="at least 2 faces"):
        cubebake.BakeSettings(size=16, mips=5, shape="octahedral")
    with pytest.raises(SettingsError, match="unknown shape"):
        cubebake.BakeSettings(shape="sphere")
    assert cubebake.BakeSettings(size=16, shape="octahedral").mip_count == 4
    assert cubebake.BakeSettings(size=16).mip_count == 5


def test_same_bytes_at_any_thread_count(tmp_path):
    path = tmp_path / "sun.exr"
    write_oiio(path, _sharp_latlong(16))
    files = []
    for threads in (1, 2):
        out = tmp_path / f"t{threads}"
        cubebake.bake(path, out, size=8, shape="octahedral", threads=threads, formats=("exr", "ktx2"))
        files.append([(out / name).read_bytes() for name in ("sun.exr", "sun.ktx2")])
    assert files[0] == files[1]
