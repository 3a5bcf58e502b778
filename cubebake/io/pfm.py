"""Portable float maps (.pfm), read by cubebake itself rather than through OpenImageIO.

Why: OpenImageIO 3.2.2 returned a PFM's rows in file order (bottom row first) and 3.2.3 returns
them top row first, so a reader that corrects for one release bakes every PFM upside down with
the other. The format is small enough to read here, with the orientation taken from the format's
rule alone.

Format (Debevec's PFM, as the netpbm documentation describes it)::

    "PF" (three channels, RGB) or "Pf" (one channel, grey)     whitespace
    width                                                     whitespace
    height                                                    whitespace
    scale                                                     ONE whitespace character
    width x height x channels IEEE-754 float32 samples, channels interleaved, each row left to
    right, the rows from the BOTTOM of the image to the top.

* width and height are decimal whole numbers; scale is a decimal number whose sign gives the byte
  order of every sample (negative: little endian, positive: big endian). Its magnitude is a
  "scale factor" that readers ignore (OpenImageIO and netpbm do too); it is kept in
  :attr:`PfmHeader.scale`.
* Whitespace is any of space, tab, CR, LF, VT and FF, in any amount between the fields (one line
  per field, or all on one line). A ``#`` before a field starts a comment running to the end of
  the line, as in the other netpbm headers (some writers copy that habit).
* After the scale exactly one whitespace character separates the header from the samples. A
  header written with CR LF line ends is read too: when the byte after the scale is CR, the next
  is LF and the file is exactly one byte longer than one-byte separation would need, both are
  skipped.
* Bytes after the last sample are ignored (as OpenImageIO ignores them); fewer bytes than the
  samples need is an :class:`~cubebake.errors.InputError`, and so is any broken header.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

MAGICS = {b"PF": 3, b"Pf": 1}
"""The identifiers and their channel counts."""

WHITESPACE = b" \t\r\n\v\f"
HEADER_LIMIT = 4096
"""Header bytes looked at, at most: a longer header (long comments) is refused as broken."""

_FIX = "export or download the file again"
_HEADER_FIX = f"{_FIX} (a PFM starts with 'PF' or 'Pf', the width, the height and the scale)"


@dataclass(frozen=True)
class PfmHeader:
    """A parsed PFM header: size, ``channels`` (1 or 3), byte order, the scale's value and the
    offset of the first sample in the file."""

    width: int
    height: int
    channels: int
    little_endian: bool
    scale: float
    data_offset: int

    @property
    def data_bytes(self) -> int:
        return self.width * self.height * self.channels * 4


def is_pfm(head: bytes) -> bool:
    """Whether a file starting with ``head`` (its first 3 or more bytes) is a PFM."""
    return head[:2] in MAGICS and len(head) >= 3 and head[2] in WHITESPACE


def _broken(path: str, what: str) -> InputError:
    return InputError(f"PFM header is broken: {what}", path=path, fix=_HEADER_FIX)


def read_header(fh, path: str) -> PfmHeader:
    """Parse the header of the open binary file ``fh`` (any position; read from the start).

    Raises InputError naming ``path`` for a wrong identifier, a header that ends early, a width,
    height or scale that is not a number, or a scale of 0 (no byte order).
    """
    fh.seek(0)
    head = fh.read(HEADER_LIMIT)
    size = os.fstat(fh.fileno()).st_size
    if not is_pfm(head):
        raise _broken(path, "it does not start with 'PF' or 'Pf' and a whitespace character")
    channels = MAGICS[head[:2]]
    pos = 2
    fields = []
    for name in ("width", "height", "scale"):
        pos = _skip_blanks(head, pos)
        start = pos
        while pos < len(head) and head[pos] not in WHITESPACE and head[pos] != ord("#"):
            pos += 1
        if pos >= len(head):  # the field runs into the end of what was read
            if len(head) >= HEADER_LIMIT:
                raise _broken(path, f"no complete header in the first {HEADER_LIMIT} bytes")
            if start == pos:
                raise _broken(path, f"the file ends before the {name} (truncated after {len(head)} bytes)")
            raise _broken(
                path, f"the file ends within the {name} (truncated after {len(head)} bytes, before any pixel data)"
            )
        fields.append(head[start:pos].decode("ascii", errors="replace"))
    width_text, height_text, scale_text = fields
    for name, text in (("width", width_text), ("height", height_text)):
        if not text or not text.isdigit() or not text.isascii():
            raise _broken(path, f"the {name} {text!r} is not a whole number")
    try:
        scale = float(scale_text)
    except ValueError:
        raise _broken(path, f"the scale {scale_text!r} is not a number") from None
    if scale == 0.0 or not math.isfinite(scale):
        raise _broken(
            path,
            f"the scale is {scale_text!r}; its sign must give the byte order "
            "(negative: little endian, positive: big endian)",
        )
    if head[pos] not in WHITESPACE:  # a '#' right after the scale
        raise _broken(path, "the scale must be followed by one whitespace character, then the pixel data")
    width, height = int(width_text), int(height_text)
    offset = pos + 1
    if head[pos : pos + 2] == b"\r\n" and size - (pos + 2) == width * height * channels * 4:
        offset = pos + 2  # a CR LF line end
    return PfmHeader(width, height, channels, scale < 0.0, scale, offset)


def _skip_blanks(head: bytes, pos: int) -> int:
    """The position of the next byte that is neither whitespace nor in a ``#`` comment."""
    while pos < len(head):
        if head[pos] in WHITESPACE:
            pos += 1
        elif head[pos] == ord("#"):
            end = head.find(b"\n", pos)
            pos = len(head) if end < 0 else end + 1
        else:
            break
    return pos


def read_pixels(fh, header: PfmHeader, path: str) -> np.ndarray:
    """The samples as ndarray (height, width, channels) float32 in native byte order, the TOP row
    first (the file stores the bottom row first). InputError when the file is too short."""
    size = os.fstat(fh.fileno()).st_size
    available = max(size - header.data_offset, 0)
    if available < header.data_bytes:
        raise InputError(
            f"PFM pixel data is truncated: {available} bytes after the header, where "
            f"{header.width} x {header.height} texels of {header.channels} float32 channel(s) "
            f"need {header.data_bytes}",
            path=path,
            fix=_FIX,
        )
    fh.seek(header.data_offset)
    count = header.width * header.height * header.channels
    samples = np.frombuffer(fh.read(header.data_bytes), dtype="<f4" if header.little_endian else ">f4", count=count)
    rows = samples.reshape(header.height, header.width, header.channels)[::-1]
    return np.array(rows, dtype=np.float32, order="C")  # a writeable copy in native order
