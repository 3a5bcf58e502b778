"""Generate the small synthetic environment maps in this folder (deterministic; ``make samples``).

Each map is computed analytically (no random numbers), supersampled 8 x 8 per texel where it has
edges, and written through cubebake's own writers, so the committed files are reproducible byte
for byte. See README.md for what each one is for.
"""

from __future__ import annotations

import pathlib
import sys

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from cubebake import cubemap  # noqa: E402
from cubebake.io.exr import write_exr  # noqa: E402
from cubebake.layouts import assemble  # noqa: E402

SUPER = 8
SUN_DIRECTION = np.array([0.5, 0.5, np.sqrt(0.5)])  # elevation 30 degrees, between +X and +Z
SUN_RADIUS_DEG = 3.0


def latlong_supersampled(height: int, radiance) -> np.ndarray:
    """(height, 2 height, 3) float32: mean of radiance(directions (..., 3)) over 8 x 8
    equal-angle sub-cells per texel, weighted by their exact solid angle."""
    width = 2 * height
    sub = cubemap.latlong_directions(height * SUPER, width * SUPER)
    values = radiance(sub)
    omega = cubemap.latlong_solid_angles(height * SUPER, width * SUPER)[:, None, None]
    weighted = (values * omega).reshape(height, SUPER, width, SUPER, 3).sum(axis=(1, 3))
    total = (
        np.broadcast_to(omega, (height * SUPER, width * SUPER, 1))
        .reshape(height, SUPER, width, SUPER, 1)
        .sum(axis=(1, 3))
    )
    return (weighted / total).astype(np.float32)


def sun_sky(d: np.ndarray) -> np.ndarray:
    y = d[..., 1:2]
    sky = np.array([0.25, 0.45, 0.9]) * (0.4 + 0.6 * np.clip(y, 0, 1)) + np.array([0.35, 0.3, 0.25]) * np.exp(
        -8 * np.abs(y)
    )
    ground = np.array([0.08, 0.07, 0.06]) * np.ones_like(y)
    out = np.where(y >= 0, sky, ground)
    cos_angle = d @ (SUN_DIRECTION / np.linalg.norm(SUN_DIRECTION))
    sun = cos_angle >= np.cos(np.radians(SUN_RADIUS_DEG))
    return np.where(sun[..., None], np.array([5000.0, 4750.0, 4400.0]), out)


SOFTBOXES = (  # (centre longitude deg, centre latitude deg, half width deg, half height deg, RGB)
    (0.0, 20.0, 20.0, 10.0, (20.0, 20.0, 20.0)),
    (90.0, 35.0, 8.0, 25.0, (12.0, 10.0, 8.0)),
    (-120.0, 10.0, 15.0, 6.0, (4.0, 5.0, 7.0)),
    (180.0, 60.0, 25.0, 5.0, (6.0, 6.0, 6.0)),
)


def studio(d: np.ndarray) -> np.ndarray:
    lon = np.degrees(np.arctan2(d[..., 0], d[..., 2]))
    lat = np.degrees(np.arcsin(np.clip(d[..., 1], -1, 1)))
    out = np.where((lat < 0)[..., None], np.array([0.05, 0.05, 0.05]), np.array([0.02, 0.02, 0.025]))
    for lon0, lat0, hw, hh, rgb in SOFTBOXES:
        dl = (lon - lon0 + 180.0) % 360.0 - 180.0
        inside = (np.abs(dl) <= hw) & (np.abs(lat - lat0) <= hh)
        out = np.where(inside[..., None], np.array(rgb), out)
    return out


def single_texel(n: int = 32) -> np.ndarray:
    faces = np.zeros((6, n, n, 3), np.float32)
    faces[4, n // 3, n // 2 + 3] = 1.0e4  # one texel on +Z, off centre
    return assemble(faces, "hstrip")


FACE_COLOURS = np.array(
    [
        [0.8, 0.1, 0.1],  # +X red
        [0.1, 0.6, 0.6],  # -X cyan
        [0.1, 0.7, 0.1],  # +Y green
        [0.6, 0.1, 0.6],  # -Y magenta
        [0.1, 0.2, 0.9],  # +Z blue
        [0.7, 0.7, 0.1],  # -Z yellow
    ],
    np.float32,
)


def labelled_faces(n: int = 32) -> np.ndarray:
    """hcross of n-texel faces: each face its colour, a white bar from the centre towards +s
    (increasing column i), a half-length grey bar towards +t (increasing row j) and a white
    texel at (j, i) = (0, 0)."""
    faces = np.broadcast_to(FACE_COLOURS[:, None, None, :], (6, n, n, 3)).copy()
    c = n // 2
    faces[:, c, c : n - 2] = 1.0
    faces[:, c : c + n // 4, c] = 0.4
    faces[:, 0, 0] = 1.0
    return assemble(faces, "hcross")


def main() -> None:
    write_exr(HERE / "sun_sky.hdr", latlong_supersampled(128, sun_sky))
    write_exr(HERE / "studio.exr", latlong_supersampled(128, studio))
    write_exr(HERE / "single_texel.exr", single_texel(), half=False)
    write_exr(HERE / "labelled_faces.exr", labelled_faces())


if __name__ == "__main__":
    main()
