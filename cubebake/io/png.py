"""8-bit PNG pictures (the preview's), written atomically through OpenImageIO."""

from __future__ import annotations

import os

import numpy as np

from ..errors import OutputError
from .atomic import atomic_path


def write_png(path: str | os.PathLike, pixels: np.ndarray) -> None:
    """An (H, W, 3) uint8 image as an 8-bit RGB PNG, atomically (no timestamp: same pixels, same bytes)."""
    import OpenImageIO as oiio

    pixels = np.ascontiguousarray(pixels)
    if pixels.dtype != np.uint8 or pixels.ndim != 3 or pixels.shape[2] != 3:
        raise ValueError(f"write_png: expected (H, W, 3) uint8, got {pixels.shape} {pixels.dtype}")
    with atomic_path(path, suffix=".png") as tmp:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None:
            raise OutputError(f"cannot create a PNG writer ({oiio.geterror()})", path=path)
        try:
            spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], 3, oiio.UINT8)
            spec.attribute("DateTime", "")
            if not out.open(str(tmp), spec) or not out.write_image(pixels):
                raise OutputError(f"cannot write the PNG ({out.geterror()})", path=path)
        finally:
            out.close()
