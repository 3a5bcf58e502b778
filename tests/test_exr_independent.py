"""OpenEXR's own envmap code (``exrenvmap``, Debian package openexr) reads our cube EXRs and writes
lat-long and cube maps that we read: an outside check of the EXR cube face order and in-face
orientation and of the lat-long mapping (ImfEnvmap.cpp is the reference for both).

The test function is linear in the direction with a different axis per channel,
f(d) = (1 + A x, 1 + A y, 1 + A z), so a swapped face, a flipped row or a mirrored axis moves
values by up to 2 A while exrenvmap's small antialiasing filter leaves a linear function nearly
unchanged (EXR_ENVMAP_FILTER below).
"""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

import cubebake
from cubebake import cubemap
from cubebake.io.exr import write_exr
from cubebake.io.read import read_image
from cubebake.layouts import load_envmap
from cubebake.outputs import write_exr_cube
from tests.conftest import SAMPLES
from tests.js.harness import require
from tests.tolerances import EXR_ENVMAP_FILTER

A = 0.6


def linear_env(directions: np.ndarray) -> np.ndarray:
    return (1.0 + A * directions).astype(np.float32)


def exrenvmap(*args) -> None:
    subprocess.run(["exrenvmap", *map(str, args)], check=True, capture_output=True, timeout=120)


def test_our_cube_read_by_openexr(tmp_path):
    require("exrenvmap")
    n = 32
    faces = linear_env(cubemap.texel_directions(n))
    rgba = np.concatenate([faces, np.ones(faces.shape[:3] + (1,), np.float32)], axis=-1)
    write_exr_cube(tmp_path / "cube.exr", [rgba, rgba[:, ::2, ::2]])  # a MIP-mapped file like a bake's
    exrenvmap("-l", "-w", 128, tmp_path / "cube.exr", tmp_path / "ll.exr")
    got = read_image(tmp_path / "ll.exr").pixels
    want = linear_env(cubemap.latlong_directions(64, 128))
    np.testing.assert_allclose(got, want, atol=EXR_ENVMAP_FILTER)


def test_openexr_cube_read_by_us(tmp_path):
    require("exrenvmap")
    write_exr(tmp_path / "ll.exr", linear_env(cubemap.latlong_directions(128, 256)))
    exrenvmap("-c", "-li", "-w", 32, tmp_path / "ll.exr", tmp_path / "cube.exr")
    env = load_envmap(tmp_path / "cube.exr")
    assert env.layout == "exrcube" and env.pixels.shape == (6, 32, 32, 3)
    np.testing.assert_allclose(env.pixels, linear_env(cubemap.texel_directions(32)), atol=EXR_ENVMAP_FILTER)


def test_baked_chain_unwraps_to_the_input(tmp_path):
    """A real bake's EXR (level 0 kept as the resampled source) unwrapped by OpenEXR matches the input."""
    require("exrenvmap")
    source = SAMPLES / "studio.exr"
    result = cubebake.bake(source, tmp_path, size=64, keep_base=True, normalize=False, irradiance_size=0)
    exrenvmap("-l", "-w", 64, tmp_path / "studio.exr", tmp_path / "ll.exr")
    got = read_image(tmp_path / "ll.exr").pixels.astype(np.float64)
    want = cubebake.cube_to_latlong(result.chain[0][..., :3], 32).astype(np.float64)
    # same environment, two resamplers: compare the luminance-weighted mean directions and the
    # correlation of the two images (a face mix-up makes them unrelated)
    dirs = cubemap.latlong_directions(32, 64)
    omega = cubemap.latlong_solid_angles(32, 64)[:, None]
    lum_got = got @ cubemap.LUMINANCE_WEIGHTS
    lum_want = want @ cubemap.LUMINANCE_WEIGHTS
    mean_got = np.einsum("hw,hwk->k", lum_got * omega, dirs)
    mean_want = np.einsum("hw,hwk->k", lum_want * omega, dirs)
    angle = np.degrees(
        np.arccos(np.clip(mean_got @ mean_want / np.linalg.norm(mean_got) / np.linalg.norm(mean_want), -1, 1))
    )
    assert angle < 2.0
    assert np.corrcoef(lum_got.ravel(), lum_want.ravel())[0, 1] > 0.95


@pytest.mark.parametrize("face", range(6))
def test_face_centres_match_openexr(tmp_path, face):
    """One bright face at a time: OpenEXR's lat-long shows it around the direction of that face's axis."""
    require("exrenvmap")
    n = 16
    faces = np.full((6, n, n, 3), 0.01, np.float32)
    faces[face] = 1.0
    write_exr_cube(tmp_path / "cube.exr", [faces])
    exrenvmap("-l", "-w", 64, tmp_path / "cube.exr", tmp_path / "ll.exr")
    lum = read_image(tmp_path / "ll.exr").pixels @ cubemap.LUMINANCE_WEIGHTS
    dirs = cubemap.latlong_directions(32, 64)
    omega = cubemap.latlong_solid_angles(32, 64)[:, None]
    mean = np.einsum("hw,hwk->k", lum * omega, dirs)
    np.testing.assert_allclose(mean / np.linalg.norm(mean), cubemap.FACE_AXES[face, 0], atol=0.02)
