"""What the DDS and KTX2 readers return, the checks both writers apply to their input, and the
first bytes that tell the containers apart (shared by io.dds, io.ktx2 and io.texture)."""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass, field

import numpy as np

from ..encode import ALL_SPECS, EncodingSpec, encoding_spec
from ..errors import FormatError

MAX_DIMENSION = 1 << 16
"""Largest face size a reader accepts (guards allocations on corrupt headers)."""

DDS_MAGIC = b"DDS "
KTX2_IDENTIFIER = bytes([0xAB, 0x4B, 0x54, 0x58, 0x20, 0x32, 0x30, 0xBB, 0x0D, 0x0A, 0x1A, 0x0A])
EXR_MAGIC = bytes([0x76, 0x2F, 0x31, 0x01])


def container_of(head: bytes) -> str | None:
    """ "dds", "ktx2" or "exr" from a file's first 12 (or more) bytes, or None for anything else."""
    if head[:4] == DDS_MAGIC:
        return "dds"
    if head[:12] == KTX2_IDENTIFIER:
        return "ktx2"
    if head[:4] == EXR_MAGIC:
        return "exr"
    return None


@dataclass(frozen=True)
class TextureFile:
    """A cube map read back from a DDS or KTX2 file.

    path : the file.
    container : "dds" or "ktx2".
    encoding : the cubebake encoding name of the texel format (one of settings.ENCODINGS or "r8").
        R8G8B8A8_UNORM is both rgba8 and rgbm: KTX2 tells them apart by its ``cubebake`` key; DDS
        readers report "rgba8" (the sidecar says when it is rgbm).
    dxgi_format, vk_format : the format as DXGI_FORMAT and VkFormat values.
    face_size : n of level 0.
    mip_count : M, the number of levels in the file.
    is_cube : True (the readers accept cube maps only; 2D files are a FormatError).
    levels : M arrays (6, n_m, n_m, B) uint8 of encoded texels, largest first.
    key_values : KTX2 key/value data (str for NUL-terminated UTF-8 values, bytes otherwise);
        empty for DDS.
    legacy : DDS only: the file has a pre-DX10 header.
    metadata : KTX2 only: the ``cubebake`` key as checked by io.metadata.check_ktx2_key (encoding,
        range, mip_count, transfer, alpha, ...), or None when the file has no such key.
    """

    path: str
    container: str
    encoding: str
    dxgi_format: int
    vk_format: int
    face_size: int
    mip_count: int
    is_cube: bool
    levels: list
    key_values: dict = field(default_factory=dict)
    legacy: bool = False
    metadata: dict | None = None

    @property
    def spec(self) -> EncodingSpec:
        return ALL_SPECS[self.encoding]


def check_levels(levels, encoding: str, face_size: int | None = None) -> tuple[EncodingSpec, int]:
    """Validate encoded levels for a writer: (spec, face size of level 0).

    levels : M arrays (F, n_m, n_m, B) uint8 with n_m = max(n_0 >> m, 1), M <= floor(log2 n_0) + 1,
        F = 6 (a cube) or 1 (a square 2-D texture: the octahedral chain), the same F for every
        level; for a block format (bc6h, cubes only) M arrays spec.level_shape(n_m), and n_0 = 4 x
        the blocks of level 0 (a 1- or 2-texel face is one block: write such a file with ``face_size``).
    Raises ValueError (a programming error of the caller, not a user error).
    """
    spec = encoding_spec(encoding)
    if not levels:
        raise ValueError("no levels to write")
    n0 = levels[0].shape[1] * spec.block if np.ndim(levels[0]) == 4 else 0
    if face_size is not None:
        n0 = int(face_size) if spec.level_shape(face_size)[1] * spec.block == n0 else 0
    if n0 < 1 or len(levels) > int(n0).bit_length():
        raise ValueError(f"{len(levels)} levels do not fit a face of size {n0}")
    faces = 1 if levels[0].shape[0] == 1 else 6
    for m, level in enumerate(levels):
        want = spec.level_shape(max(n0 >> m, 1))
        want = (faces,) + want[1:]
        if not isinstance(level, np.ndarray) or level.dtype != np.uint8 or level.shape != want:
            got = getattr(level, "shape", None), getattr(level, "dtype", None)
            raise ValueError(f"level {m} must be a {want} uint8 array for {encoding}, got {got}")
    return spec, n0


def read_file_bytes(path: str | os.PathLike, what: str, size: int = -1) -> bytes:
    """The whole file (or its first ``size`` bytes), or FormatError naming it when it cannot be read."""
    try:
        with open(path, "rb") as fh:
            return fh.read(size)
    except FileNotFoundError:
        raise FormatError(f"{what} file not found", path=path, fix="check the path and the current folder") from None
    except IsADirectoryError:
        raise FormatError(f"is a folder, not a {what} file", path=path, fix="pass the file") from None
    except OSError as exc:
        raise FormatError(
            f"cannot read the {what} file ({exc.strerror})", path=path, fix="check its permissions"
        ) from None


def parse_strictly(path: str | os.PathLike, what: str, parse) -> TextureFile:
    """Read ``path`` and run ``parse(data, path_str)``; any error becomes one FormatError line.

    ``parse`` raises FormatError for every inconsistency it checks; a check it missed (a struct
    error, an index out of range) still becomes a one-line FormatError naming the file, never a
    traceback.
    """
    data = read_file_bytes(path, what)
    try:
        return parse(data, os.fspath(path))
    except FormatError:
        raise
    except (struct.error, ValueError, IndexError, OverflowError) as exc:
        raise FormatError(f"malformed {what} file ({exc})", path=path) from None
