"""Layouts: detection, slicing into the face table, assembling back, and their orientation."""

from __future__ import annotations

import numpy as np
import pytest

from cubebake import cubemap
from cubebake.errors import InputError, SettingsError
from cubebake.io.exr import exr_stack_to_faces, faces_to_exr_stack, write_exr
from cubebake.layouts import ACCEPTED_ASPECTS, assemble, detect_layout, face_paths, load_envmap, slice_image
from cubebake.settings import LAYOUTS, OUT_LAYOUTS
from tests.conftest import SAMPLES, shared_envmap
from tests.imagefiles import write_dds_cube_rgba8

CUBE_LAYOUTS = ("hcross", "vcross", "hstrip", "vstrip", "exrcube")


def direction_faces(n: int) -> np.ndarray:
    """Faces (6, n, n, 3) whose texels hold their own unit direction."""
    return cubemap.texel_directions(n).astype(np.float32)


def test_registry_names_are_the_settings_names():
    import cubebake.layouts as L

    assert set(L.ASPECTS) | {"faces"} == set(LAYOUTS)
    assert set(OUT_LAYOUTS) <= set(LAYOUTS)


@pytest.mark.parametrize(
    "layout,shape",
    [
        ("latlong", (64, 128)),
        ("hcross", (48, 64)),
        ("vcross", (64, 48)),
        ("hstrip", (16, 96)),
        ("vstrip", (96, 16)),
        ("probe", (50, 50)),
    ],
)
def test_detect_by_aspect(layout, shape):
    assert detect_layout(shape[1], shape[0]) == layout


def test_detect_from_headers():
    assert detect_layout(16, 96, {"envmap": "cube", "file_format": "openexr"}) == "exrcube"
    assert detect_layout(16, 96, {"dds_cube": True, "envmap": "cube", "file_format": "dds"}) == "dds"
    assert detect_layout(16, 96, {"envmap": None}) == "vstrip"


def test_shape_that_fits_no_layout_lists_the_ratios():
    with pytest.raises(
        InputError,
        match=r"x\.exr: a 100 x 70 image fits no environment-map layout; use one of the aspect ratios 2:1 lat-long, 4:3",
    ):
        detect_layout(100, 70, path="x.exr")
    assert "1:1 angular probe" in ACCEPTED_ASPECTS


@pytest.mark.parametrize("layout", CUBE_LAYOUTS)
@pytest.mark.parametrize("n", [1, 5, 8])
def test_slice_assemble_round_trip_is_exact(layout, n, rng):
    faces = rng.uniform(0, 1, (6, n, n, 3)).astype(np.float32)
    image = assemble(faces, layout)
    np.testing.assert_array_equal(slice_image(image, layout), faces)


def test_faces_layout_round_trip(rng):
    faces = rng.uniform(0, 1, (6, 4, 4, 4)).astype(np.float32)
    six = assemble(faces, "faces")
    assert len(six) == 6
    np.testing.assert_array_equal(np.stack(six), faces)


def test_cross_to_strip_to_faces_chain_is_exact(rng):
    faces = rng.uniform(0, 1, (6, 6, 6, 3)).astype(np.float32)
    a = slice_image(assemble(faces, "hcross"), "hcross")
    b = slice_image(assemble(a, "vstrip"), "vstrip")
    c = slice_image(assemble(b, "vcross"), "vcross")
    d = exr_stack_to_faces(faces_to_exr_stack(slice_image(assemble(c, "hstrip"), "hstrip")))
    np.testing.assert_array_equal(d, faces)


def _max_step_across(image: np.ndarray, cells: list[tuple[tuple[int, int], tuple[int, int], str]], n: int) -> float:
    """Largest angle (in texels of arc) between neighbouring texels across the given cell edges."""
    worst = 0.0
    for (r0, c0), (r1, c1), side in cells:
        a = image[r0 * n : (r0 + 1) * n, c0 * n : (c0 + 1) * n]
        b = image[r1 * n : (r1 + 1) * n, c1 * n : (c1 + 1) * n]
        if side == "right":  # b is right of a
            pa, pb = a[:, -1], b[:, 0]
        else:  # b is below a
            pa, pb = a[-1, :], b[0, :]
        ang = np.arccos(np.clip(np.sum(pa * pb, axis=-1), -1, 1))
        worst = max(worst, float(ang.max()) / (np.pi / 2 / n))
    return worst


def test_cross_neighbours_share_edges():
    """Faces upright as seen from inside: every edge of the cross joins texels that are
    neighbours on the sphere (about one texel of arc apart), including -Z under -Y rotated."""
    n = 16
    faces = direction_faces(n)
    h = assemble(faces, "hcross")
    hcells = [
        ((1, 0), (1, 1), "right"),
        ((1, 1), (1, 2), "right"),
        ((1, 2), (1, 3), "right"),
        ((0, 1), (1, 1), "below"),
        ((1, 1), (2, 1), "below"),
    ]
    assert _max_step_across(h, hcells, n) < 1.6
    v = assemble(faces, "vcross")
    vcells = [
        ((1, 0), (1, 1), "right"),
        ((1, 1), (1, 2), "right"),
        ((0, 1), (1, 1), "below"),
        ((1, 1), (2, 1), "below"),
        ((2, 1), (3, 1), "below"),
    ]
    assert _max_step_across(v, vcells, n) < 1.6
    # the wrap-around edge of the horizontal cross: right of -Z is -X
    assert (
        _max_step_across(
            np.concatenate([h[n : 2 * n, 3 * n :], h[n : 2 * n, :n]], axis=1), [((0, 0), (0, 1), "right")], n
        )
        < 1.6
    )


def test_cross_positions():
    n = 4
    faces = direction_faces(n)
    h = assemble(faces, "hcross")
    centre = lambda img, r, c: img[r * n + n // 2, c * n + n // 2]  # noqa: E731
    want = {(1, 2): "+X", (1, 0): "-X", (0, 1): "+Y", (2, 1): "-Y", (1, 1): "+Z", (1, 3): "-Z"}
    axes = {"+X": 0, "-X": 0, "+Y": 1, "-Y": 1, "+Z": 2, "-Z": 2}
    for (r, c), label in want.items():
        d = centre(h, r, c)
        assert np.argmax(np.abs(d)) == axes[label] and np.sign(d[axes[label]]) == (1 if label[0] == "+" else -1)
    np.testing.assert_array_equal(h[:n, :n], 0)  # unused cells are black


def openexr_direction(face: int, x: float, y: float, sof: int) -> np.ndarray:
    """OpenEXR's Imf::CubeMap::direction for pixel (x, y) of a face block (ImfEnvmap.cpp)."""
    # pixelPosition maps positionInFace (px, py) to block pixel (x, y); invert it per face:
    m = sof - 1
    px, py = {0: (m - y, x), 1: (m - y, m - x), 2: (x, m - y), 3: (x, y), 4: (m - x, m - y), 5: (x, m - y)}[face]
    a, b = px / m * 2 - 1, py / m * 2 - 1
    return np.array([(1, a, b), (-1, a, b), (a, 1, b), (a, -1, b), (a, b, 1), (a, b, -1)][face], float)


def test_exrcube_orientation_follows_imfenvmap():
    n = 8
    faces = direction_faces(n)
    stack = faces_to_exr_stack(faces)
    for f in range(6):
        for y in range(n):
            for x in range(n):
                want = openexr_direction(f, x, y, n)
                got = stack[f * n + y, x]
                # OpenEXR's texel centres sit on the face edges, cubebake's inside: compare the
                # direction within one texel of arc
                want = want / np.linalg.norm(want)
                assert np.degrees(np.arccos(np.clip(np.dot(want, got), -1, 1))) < 90.0 / n


def test_load_every_layout_from_files(tmp_path, rng):
    faces = rng.uniform(0, 4, (6, 8, 8, 3)).astype(np.float32)
    for layout in ("hcross", "vcross", "hstrip", "vstrip"):
        write_exr(tmp_path / f"{layout}.exr", assemble(faces, layout), half=False)
        env = load_envmap(tmp_path / f"{layout}.exr")
        assert env.kind == "cube" and env.layout == layout
        np.testing.assert_array_equal(env.pixels, faces)
    write_exr(
        tmp_path / "c.exr", faces_to_exr_stack(faces), half=False, attributes={"textureformat": "CubeFace Environment"}
    )
    env = load_envmap(tmp_path / "c.exr")
    assert env.layout == "exrcube"
    np.testing.assert_array_equal(env.pixels, faces)
    for name, img in zip(cubemap.FACE_NAMES, faces):
        write_exr(tmp_path / f"sky_{name}.exr", img, half=False)
    env = load_envmap(str(tmp_path / "sky_{face}.exr"))
    assert env.layout == "faces" and env.width == 8
    np.testing.assert_array_equal(env.pixels, faces)


def test_latlong_and_probe(tmp_path, rng):
    ll = rng.uniform(0, 1, (8, 16, 3)).astype(np.float32)
    write_exr(tmp_path / "ll.exr", ll, half=False)
    env = load_envmap(tmp_path / "ll.exr")
    assert (env.kind, env.layout, env.width, env.height) == ("latlong", "latlong", 16, 8)
    write_exr(tmp_path / "probe.exr", ll[:, :8], half=False)
    env = load_envmap(tmp_path / "probe.exr")
    assert env.kind == "probe" and env.pixels.shape == (8, 8, 3)


def test_shared_cube_and_latlong_headers_are_detected():
    assert load_envmap(shared_envmap("openexr_KernerEnvCube.exr")).layout == "exrcube"
    assert load_envmap(shared_envmap("openexr_KernerEnvLatLong.exr")).layout == "latlong"


def test_dds_cube_is_read_in_face_table_order(tmp_path, rng):
    faces = np.round(rng.uniform(0, 1, (6, 4, 4, 4)) * 255) / 255
    faces[..., 3] = 1
    write_dds_cube_rgba8(tmp_path / "c.dds", faces)
    env = load_envmap(tmp_path / "c.dds")
    assert env.layout == "dds" and env.kind == "cube"
    np.testing.assert_allclose(env.pixels, faces[..., :3], atol=1e-6)  # UNORM, taken as linear


def test_forced_layout(tmp_path, rng):
    faces = rng.uniform(0, 1, (6, 4, 4, 3)).astype(np.float32)
    write_exr(tmp_path / "s.exr", assemble(faces, "vstrip"), half=False)
    np.testing.assert_array_equal(
        load_envmap(tmp_path / "s.exr", "exrcube").pixels, exr_stack_to_faces(assemble(faces, "vstrip"))
    )
    with pytest.raises(
        InputError, match=r"s\.exr: a 4 x 24 image does not fit --layout hcross, which needs an aspect ratio of 4:3"
    ):
        load_envmap(tmp_path / "s.exr", "hcross")
    with pytest.raises(InputError, match="--layout dds needs a DDS file"):
        load_envmap(tmp_path / "s.exr", "dds")
    with pytest.raises(InputError, match=r"--layout faces needs a file pattern containing \{face\}"):
        load_envmap(tmp_path / "s.exr", "faces")
    with pytest.raises(SettingsError, match="unknown layout 'cubic'"):
        load_envmap(tmp_path / "s.exr", "cubic")


def test_faces_pattern_with_a_missing_face(tmp_path):
    for name in cubemap.FACE_NAMES[:4]:
        write_exr(tmp_path / f"sky_{name}.exr", np.ones((4, 4, 3), np.float32))
    with pytest.raises(
        InputError, match=r"sky_\{face\}\.exr: face file\(s\) missing: sky_pz\.exr, sky_nz\.exr; provide all six faces"
    ):
        load_envmap(str(tmp_path / "sky_{face}.exr"))


def test_faces_of_different_sizes(tmp_path):
    for k, name in enumerate(cubemap.FACE_NAMES):
        write_exr(tmp_path / f"s_{name}.exr", np.ones((4, 4 if k else 5, 3), np.float32))
    with pytest.raises(
        InputError, match=r"s_px\.exr: face is 5 x 4 texels \(width x height\), but a cube face must be square"
    ):
        load_envmap(str(tmp_path / "s_{face}.exr"))


def test_face_paths():
    assert face_paths("a/{face}.hdr") == [f"a/{n}.hdr" for n in ("px", "nx", "py", "ny", "pz", "nz")]


def test_labelled_sample_faces_are_where_the_table_says():
    env = load_envmap(SAMPLES / "labelled_faces.exr")
    assert env.layout == "hcross" and env.pixels.shape == (6, 32, 32, 3)
    colours = np.array(
        [[0.8, 0.1, 0.1], [0.1, 0.6, 0.6], [0.1, 0.7, 0.1], [0.6, 0.1, 0.6], [0.1, 0.2, 0.9], [0.7, 0.7, 0.1]]
    )
    for f in range(6):
        np.testing.assert_allclose(env.pixels[f, 4, 28], colours[f], atol=1e-3)
        assert env.pixels[f, 16, 20].min() > 0.99  # the +s bar, right of the centre
        np.testing.assert_allclose(env.pixels[f, 20, 16], 0.4, atol=1e-3)  # the +t bar, below
        assert env.pixels[f, 0, 0].min() > 0.99
