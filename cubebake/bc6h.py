"""BC6H_UF16 block compression of a MIP chain, with Intel's ISPC Texture Compressor, and its error.

The format (D3D11.3 functional spec 19.5.12, "BC6H"; Khronos Data Format Specification 1.3,
"BC6H"): every 4 x 4 texel block is 16 bytes, one or two line segments of unsigned half-float
RGB endpoints with 3- or 4-bit interpolation weights, no alpha. A face of n texels is
ceil(n / 4) x ceil(n / 4) blocks, row-major, each block's bytes as the format defines them; the
1 x 1 and 2 x 2 levels are one block each, of which the sampler reads the top-left texels.

Encoder: ISPC Texture Compressor (GameTechDev/ISPCTextureCompressor, MIT), through its Python
binding ``ispc-texcomp`` (PyPI, MIT): ``compress_blocks_bc6h(RGBASurface, BC6HEncSettings)``
takes half-float RGBA texels (8 bytes a texel, alpha ignored), a width and height that are
multiples of 4 and a row stride in bytes, and returns the blocks; it releases the GIL while it
runs. ``BC6HEncSettings.from_profile(q)`` for the qualities of ``settings.BC6H_QUALITIES``.

What cubebake gives it, per face: RGB clamped to [0, HALF_MAX] (the largest finite half, the
largest value BC6H_UF16 stores; counted as clipped by encode.choose_range) and rounded to half
(IEEE round to nearest even), alpha 1, and the face padded to a multiple of 4 texels by
replicating its last row and column (edge replicate): the padding texels are never sampled, and
copies of their neighbours cost the encoder no endpoint range.

Parallel: every (level, face, band of 16 block rows) is one task, encoded by itself; tasks run
on the threads of :mod:`cubebake.kernels._threads` (the bake's --threads). The ISPC encoder
works block by block (no state crosses a block), so the bytes are the same at any thread count.
They are the same on machines whose ISPC code path (SSE4 / AVX / AVX2 / AVX-512, chosen at run
time) is the same; the tests compare bytes within one machine.

Decoding (``decode_level``): imagecodecs' ``bcn_decode`` (bcdec, BSD-3, written apart from the
encoder), to half floats; :func:`cubebake.encode.block_errors` compares the decoded chain with the
float chain for the sidecar. Measured figures are in docs/encodings.md.
"""

from __future__ import annotations

import numpy as np

from .errors import SettingsError
from .settings import BC6H_QUALITIES

BLOCK = 4
"""Texels along a block's edge."""

BLOCK_BYTES = 16
"""Bytes of one block."""

HALF_MAX = 65504.0
"""The largest finite half float, the largest value BC6H_UF16 stores."""

BAND_ROWS = 16
"""Block rows per task: a 256-texel face is four tasks, so two threads share even one level."""

EXTRA = "bc6h"
"""The optional dependencies' extra: ``pip install 'cubebake[bc6h]'``."""


def _modules():
    """(ispc_texcomp, imagecodecs), or a SettingsError naming the extra when they are missing."""
    try:
        import imagecodecs
        import ispc_texcomp
    except ImportError as exc:
        raise SettingsError(
            f"--encoding bc6h needs the optional package {exc.name or 'ispc-texcomp'}, which is not installed",
            fix=f"pip install 'cubebake[{EXTRA}]' (the ISPC encoder and the decoder that measures its error)",
        ) from None
    return ispc_texcomp, imagecodecs


def require_encoder() -> None:
    """SettingsError naming the extra unless the encoder and its error's decoder are installed."""
    _modules()


def encoder_info(quality: str) -> dict:
    """The sidecar's record of the encoder: name, version, licence and quality."""
    ispc, codecs = _modules()
    return {
        "name": "ISPC Texture Compressor (ispc-texcomp)",
        "version": str(ispc.__version__),
        "license": "MIT",
        "quality": quality,
        "padding": "edge replicate to a multiple of 4 texels",
        "error_decoder": f"imagecodecs {codecs.__version__} bcn_decode ({codecs.bcn_version()})",
    }


def blocks_across(n: int) -> int:
    """Blocks along a face of n texels: ceil(n / 4)."""
    return -(-int(n) // BLOCK)


def padded_half(face: np.ndarray) -> np.ndarray:
    """A face (n, n, >= 3) float -> (4b, 4b, 4) float16 RGBA, b = ceil(n / 4): RGB clamped to
    [0, HALF_MAX] and rounded to half, alpha 1, the last row and column replicated."""
    n = face.shape[0]
    size = BLOCK * blocks_across(n)
    out = np.ones((size, size, 4), np.float16)
    out[:n, :n, :3] = np.clip(face[..., :3], 0.0, HALF_MAX).astype(np.float16)
    out[n:, :n] = out[n - 1 : n, :n]
    out[:, n:] = out[:, n - 1 : n]
    return out


def _check_quality(quality: str) -> None:
    if quality not in BC6H_QUALITIES:
        raise SettingsError(f"unknown BC6H quality {quality!r}", fix=f"use one of: {', '.join(BC6H_QUALITIES)}")


def encode_levels(levels: list[np.ndarray], quality: str = "basic") -> list[np.ndarray]:
    """BC6H blocks of every level of a chain: M arrays (6, n, n, >= 3) float32 -> M arrays
    (6, b, b, 16) uint8, b = ceil(n / 4), block rows top to bottom as they lie in a file."""
    from .kernels._threads import run_rows

    _check_quality(quality)
    ispc, _ = _modules()
    settings = ispc.BC6HEncSettings.from_profile(quality)
    for level in levels:
        if not np.all(np.isfinite(level[..., :3])):
            raise ValueError("cannot encode NaN or infinite values")
    sources = [[padded_half(level[f]) for f in range(6)] for level in levels]
    outputs = [
        np.empty((6, blocks_across(lv.shape[1]), blocks_across(lv.shape[1]), BLOCK_BYTES), np.uint8) for lv in levels
    ]
    tasks = []  # (level, face, first block row, block rows), largest first
    for m, level in enumerate(levels):
        b = blocks_across(level.shape[1])
        for f in range(6):
            tasks += [(m, f, r, min(BAND_ROWS, b - r)) for r in range(0, b, BAND_ROWS)]

    def run(first: int, stop: int) -> None:
        for m, f, row, rows in tasks[first:stop]:
            texels = sources[m][f][BLOCK * row : BLOCK * (row + rows)]
            width = texels.shape[1]
            surface = ispc.RGBASurface(texels, width, BLOCK * rows, width * 8)
            data = ispc.compress_blocks_bc6h(surface, settings)
            outputs[m][f, row : row + rows] = np.frombuffer(data, np.uint8).reshape(rows, width // BLOCK, BLOCK_BYTES)

    run_rows(run, len(tasks))
    return outputs


def decode_level(blocks: np.ndarray, size: int | None = None) -> np.ndarray:
    """Decode one level's blocks (6, b, b, 16) uint8 -> (6, n, n, 4) float32, alpha 1; n = size,
    or 4b (the padded faces) when None."""
    _, codecs = _modules()
    b = blocks.shape[1]
    n = BLOCK * b if size is None else int(size)
    out = np.ones((6, n, n, 4), np.float32)
    for f in range(6):
        rgb = codecs.bcn_decode(
            np.ascontiguousarray(blocks[f]).tobytes(), codecs.BCN.FORMAT.BC6HU, shape=(BLOCK * b, BLOCK * b, 3)
        )
        out[f, :, :, :3] = rgb[:n, :n]
    return out
