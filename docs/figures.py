"""The README's pictures: `make figures` writes docs/images/sun_sky_chain.png, sun_sky_preview.png,
validate_profiles_blinn.png and validate_width_blinn.png.

sun_sky_preview.png: `cubebake preview` of sun_sky.hdr baked at 128 faces (defaults), 512 x 256.
validate_*.png: `cubebake validate --lobe blinn --size 256 --plots` (the one-texel case).

sun_sky_chain.png:

The bundled sample sun_sky.hdr baked at 128 faces (Phong lobe, alpha_max 2048): its levels 0 to
5 (128 down to 4 faces; levels 6 and 7, of 2 and 1, show little but their faces) as lat-long views
of 96 x 192 texels, left to right and top to bottom from the mirror level 0 to the widest lobe,
each looked up as a renderer would: bilinear within the face (clamped at its edges); tone-mapped
x / (1 + x) after an exposure of 0.7 on the normalized values (mean 1), then sRGB-encoded to 8 bits.
"""

from __future__ import annotations

import pathlib
import sys
import tempfile

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
IMAGES = ROOT / "docs" / "images"
OUT = IMAGES / "sun_sky_chain.png"
HEIGHT = 96
COLUMNS = 3
LEVELS = 6
GAP = 4


def srgb(x: np.ndarray) -> np.ndarray:
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(np.maximum(x, 0.0031308), 1 / 2.4) - 0.055)


def bilinear(level: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """RGB of a cube level (6, n, n, C) at unit directions (..., 3), bilinear within each face."""
    from cubebake import cubemap

    n = level.shape[1]
    face, s, t = cubemap.direction_to_face_uv(directions.reshape(-1, 3))
    x = np.clip((s + 1.0) * 0.5 * n - 0.5, 0.0, n - 1.0)
    y = np.clip((t + 1.0) * 0.5 * n - 0.5, 0.0, n - 1.0)
    x0, y0 = np.minimum(np.floor(x).astype(int), n - 1), np.minimum(np.floor(y).astype(int), n - 1)
    x1, y1 = np.minimum(x0 + 1, n - 1), np.minimum(y0 + 1, n - 1)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    rgb = level[..., :3].astype(np.float64)
    out = (1 - fy) * ((1 - fx) * rgb[face, y0, x0] + fx * rgb[face, y0, x1]) + fy * (
        (1 - fx) * rgb[face, y1, x0] + fx * rgb[face, y1, x1]
    )
    return out.reshape(directions.shape[:-1] + (3,))


def main() -> int:
    sys.path.insert(0, str(ROOT))
    import OpenImageIO as oiio

    import cubebake
    from cubebake import cubemap

    with tempfile.TemporaryDirectory() as folder:
        result = cubebake.bake(
            ROOT / "sample_envmaps" / "sun_sky.hdr", folder, size=128, irradiance_size=0, notify=lambda line: None
        )
    directions = cubemap.latlong_directions(HEIGHT, 2 * HEIGHT)
    views = [bilinear(level, directions) for level in result.chain[:LEVELS]]
    rows = -(-len(views) // COLUMNS)
    width = 2 * HEIGHT
    sheet = np.ones((rows * HEIGHT + (rows - 1) * GAP, COLUMNS * width + (COLUMNS - 1) * GAP, 3), dtype=np.float32)
    for k, view in enumerate(views):
        y, x = divmod(k, COLUMNS)
        exposed = 0.7 * view
        sheet[y * (HEIGHT + GAP) : y * (HEIGHT + GAP) + HEIGHT, x * (width + GAP) : x * (width + GAP) + width] = srgb(
            exposed / (1.0 + exposed)
        )
    pixels = np.clip(np.round(sheet * 255.0), 0, 255).astype(np.uint8)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    out = oiio.ImageOutput.create(str(OUT))
    out.open(str(OUT), oiio.ImageSpec(pixels.shape[1], pixels.shape[0], 3, oiio.UINT8))
    out.write_image(pixels)
    out.close()
    print(f"{OUT.relative_to(ROOT)}: levels 0 to {len(views) - 1}, {pixels.shape[1]} x {pixels.shape[0]}")
    preview_and_validation()
    return 0


def preview_and_validation() -> None:
    """The preview of the sample and the blinn validation plots (copied out of temporary folders)."""
    import shutil

    import cubebake
    from cubebake import validate
    from cubebake.preview import write_preview

    with tempfile.TemporaryDirectory() as folder:
        result = cubebake.bake(
            ROOT / "sample_envmaps" / "sun_sky.hdr", folder, size=128, irradiance_size=0, notify=lambda line: None
        )
        files = write_preview(result.sidecar_path, pathlib.Path(folder) / "preview.png")
        shutil.copyfile(files.picture, IMAGES / "sun_sky_preview.png")
        print(f"docs/images/sun_sky_preview.png: from {files.source.name} in {files.seconds:.2f} s")
    report = validate.validate(size=256, lobe="blinn", cases=("texel",), notify=lambda line: None)
    with tempfile.TemporaryDirectory() as folder:
        written = {p.name: p for p in validate.write_plots(report, folder)}
        shutil.copyfile(written["profiles_texel.png"], IMAGES / "validate_profiles_blinn.png")
        shutil.copyfile(written["width_vs_s.png"], IMAGES / "validate_width_blinn.png")
    print(f"docs/images/validate_*_blinn.png: {'passed' if report.passed else 'FAILED'}")


if __name__ == "__main__":
    sys.exit(main())
