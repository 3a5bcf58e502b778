"""DDS or KTX2, whichever a file is: :func:`read_texture` recognizes the container by its first
bytes, :func:`write_texture` writes either (the records and checks are in :mod:`cubebake.io.texfile`)."""

from __future__ import annotations

import os

from ..errors import FormatError
from .dds import read_dds, write_dds
from .ktx2 import read_ktx2, write_ktx2
from .texfile import TextureFile, container_of, read_file_bytes

__all__ = ["TextureFile", "container_of", "read_texture", "write_texture"]


def write_texture(
    path: str | os.PathLike,
    levels,
    encoding: str,
    container: str,
    *,
    legacy: bool = False,
    key_values: dict | None = None,
    face_size: int | None = None,
) -> None:
    """Write encoded levels to a "dds" or "ktx2" file (atomic); see io.dds.write_dds / io.ktx2.write_ktx2.

    legacy applies to DDS only, key_values to KTX2 only; face_size (n of level 0) is needed for
    a block format whose faces are not a multiple of 4.
    """
    if container == "dds":
        write_dds(path, levels, encoding, legacy=legacy, face_size=face_size)
    elif container == "ktx2":
        write_ktx2(path, levels, encoding, key_values, face_size=face_size)
    else:
        raise ValueError(f"write_texture writes dds or ktx2, not {container!r}")


def read_texture(path: str | os.PathLike) -> TextureFile:
    """Read a DDS or KTX2 cube map, recognized by its first bytes; FormatError for anything else."""
    kind = container_of(read_file_bytes(path, "texture", 12))
    if kind == "dds":
        return read_dds(path)
    if kind == "ktx2":
        return read_ktx2(path)
    raise FormatError("not a DDS or KTX2 file (unknown first bytes)", path=path, fix="pass a DDS or KTX2 file")
