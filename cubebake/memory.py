"""How much memory a bake needs, estimated before its pixels are read, and the check against what
the machine has.

The estimate
------------
A bake's peak resident memory is the largest of four moments, each the process's own memory (the
imported modules and numba's loaded kernels, ``base``) plus the arrays alive then. With P the
texels of the input's pixel array (W x H, or 6 N^2 for a cube layout), P_read the texels decoded
from the file(s) (W x H; a cross holds 12 face cells of which 6 are kept), C the file's channels,
K the texels with solid angle (P, or pi / 4 P for a probe), T = sum over levels of 6 n_m^2 the
chain's texels, n_0 the face size, n_i the irradiance cube's:

    read      P_read (4 C + 16)                  the decoded file, its RGB float32 copy and the
                                                 reader's own buffers
              + 12 P for a cube layout           the faces sliced out of the image
    input     17 P + 4 K                         pixels float32 RGB 12, luminance float32 4, each
                                                 texel's face uint8 1; the located order int32 4 K
    blocks    sum over block sets 6 (2B)^2 32 8  the raw moment sums of every set's quarters
                                                 (float64, 32 fields; B = 89 for e = 2048; a
                                                 GGX chain's sets as its planner gives them,
                                                 prefilter.mixture_block_sets)
    taps      152 K                              point taps (float32 x 32 = 128 B) and their cell
                                                 index and rank (int64), when a level is filtered
                                                 from the texels (--exact, or a coarse input)
              + sum over sets 6 B^2 4 128        block taps (at most the four quarters of a block)
    filter    28 T + 16 6 n_0^2                  every level's RGB (12) and RGBA (16) copy at the
                                                 end of the chain, the largest level's sums
    finish    16 T                               the RGBA chain
              + 16 T with EXR                    OpenImageIO's copy of every level, written
                                                 while the irradiance is computed
              + 152 6 n_i^2                      the irradiance cube and its SH reconstruction
                                                 (float64 directions, sums, comparison)
    encode    16 T + 2 b T + 128 n_0^2           with DDS / KTX2: the encoded chain (b bytes per
                                                 texel), one container's bytes, one face's
                                                 float64 work arrays

    peak = max(base_import + read,
               base + input + blocks + taps + filter,
               base + input + blocks + finish,
               base + input + blocks + encode)

``base`` is BASE_BYTES, what a cubebake process holds with everything loaded (numpy,
OpenImageIO, numba, the kernels), or the process's resident memory now when that is larger (plus
HEADROOM_BYTES).

Calibration
-----------
The terms' factors were fitted to measured peaks of whole warm ``cubebake bake`` processes, from 8
to 4096 faces and 1k to 8k inputs, with and without --exact, DDS and KTX2: the estimate is 1.00 to
1.23 times the measured peak (the table and the command that prints it, ``python
bench/bench_memory.py``: docs/accuracy-and-speed.md, "Memory").

The check
---------
A bake is refused before its pixels are read (:func:`check`) when SAFETY x the estimate is more
than ``--max-memory`` (``BakeSettings.max_memory``), or when the memory it still needs (SAFETY x
the estimate minus what the process holds now) is more than the machine's available memory
(``MemAvailable`` of /proc/meminfo; elsewhere ``os.sysconf``'s available pages; with neither,
only --max-memory is checked). The error says the estimate, the limit, what dominates and what to
lower. A MemoryError during a bake becomes the same kind of one-line error
(:class:`~cubebake.errors.MemoryLimitError`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from .errors import MemoryLimitError

BASE_BYTES = 240 << 20
"""A cubebake process's own memory once everything is loaded: numpy, OpenImageIO, numba and the
kernels it loads from its cache (measured: 192 MiB after the imports, about 230 MiB with the
kernels). A process that already holds more (an application embedding cubebake, a test runner)
counts what it holds (:func:`estimate`)."""

HEADROOM_BYTES = 16 << 20
"""Added to a larger resident memory of the process itself (the kernels it may still load)."""

SAFETY = 1.1
"""The check compares SAFETY x the estimate with the limits, a margin for what the calibration did
not cover (other inputs, allocator and library versions); the estimate was never below the
measured peak there."""

CUBE_LAYOUTS_SLICED = ("hcross", "vcross", "hstrip", "vstrip", "exrcube", "dds")


@dataclass(frozen=True)
class MemoryEstimate:
    """A bake's estimated peak resident memory, in bytes.

    peak : the largest of ``moments``; moments : {"read", "filter", "finish", "encode": bytes};
    terms : {name: bytes} of the arrays (module docstring), for the message that says what to
    lower; base : the process's own memory counted in every moment.
    """

    peak: int
    moments: dict
    terms: dict
    base: int

    def largest_term(self) -> str:
        return max(self.terms, key=self.terms.get)


def process_rss() -> int | None:
    """This process's resident memory in bytes (VmRSS of /proc/self/status), or None."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def available_memory() -> int | None:
    """Bytes the machine can give without swapping: MemAvailable of /proc/meminfo, else the
    available physical pages of ``os.sysconf``, else None (the check then skips this limit)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, OSError, ValueError):
        return None


def _block_sets(texels: int, exponents: list[float], exact: bool) -> tuple[list[int], bool]:
    """(the block sets B of the chain, whether some level is filtered from point taps), as
    prefilter.plan_chain decides them (with the larger minimum of wide and normal lobes, which
    the bright split decides)."""
    from .prefilter import MIN_BLOCKS, MIN_BLOCKS_WIDE, block_plan

    sets, points = set(), False
    for e in exponents:
        b = block_plan(texels, e, exact, max(MIN_BLOCKS, MIN_BLOCKS_WIDE))
        if b == 0:
            points = True
        else:
            sets.add(b)
    return sorted(sets), points


def estimate(extent, settings, base: int | None = None) -> MemoryEstimate:
    """The :class:`MemoryEstimate` of baking an input of ``extent`` (layouts.InputExtent) with
    ``settings`` (BakeSettings). base : the process's own memory (default: its resident memory
    now plus KERNEL_BYTES, or BASE_BYTES)."""
    from .lobes import settings_exponents
    from .settings import level_sizes

    if base is None:
        rss = process_rss()
        base = BASE_BYTES if rss is None else max(BASE_BYTES, rss + HEADROOM_BYTES)
    p, k = extent.texels, extent.texels
    if extent.kind == "probe":
        k = math.ceil(math.pi / 4.0 * p)
    sizes = level_sizes(settings.size, settings.mip_count)
    chain = sum(6 * n * n for n in sizes)
    n0 = sizes[0]
    if settings.lobe == "ggx":  # the GGX levels' components as the planner sets them (level 0 is the mirror)
        from .lobes import settings_ggx_levels
        from .prefilter import mixture_block_sets

        mixtures = [(exponents, coefficients) for exponents, coefficients, _ in settings_ggx_levels(settings)]
        sets, points = mixture_block_sets(k, mixtures, sizes[1:], settings.exact)
    else:
        exponents = list(settings_exponents(settings))
        if settings.keep_base:
            exponents = exponents[1:]
        sets, points = _block_sets(k, exponents, settings.exact)

    read = extent.image_texels * (4 * extent.channels + 16) + (12 * p if extent.layout in CUBE_LAYOUTS_SLICED else 0)
    terms = {
        "input": 17 * p + 4 * k,
        "blocks": sum(6 * (2 * b) ** 2 * 32 * 8 for b in sets),
        "taps": (152 * k if points else 0) + sum(6 * b * b * 4 * 128 for b in sets),
        "chain": 28 * chain + 16 * 6 * n0 * n0,
        "irradiance": 152 * 6 * settings.irradiance_size**2,
    }
    exr = 16 * chain if "exr" in settings.formats else 0
    finish = 16 * chain + exr + terms["irradiance"]
    encode = 0
    if {"dds", "ktx2"} & set(settings.formats):
        from .encode import ALL_SPECS

        per_texel = ALL_SPECS[settings.encoding].bytes_per_texel
        encode = 16 * chain + 2 * per_texel * chain + 128 * n0 * n0
        terms["encoded"] = 2 * per_texel * chain
    if exr:
        terms["exr"] = exr
    kept = base + terms["input"] + terms["blocks"]
    moments = {
        "read": base + read,
        "filter": kept + terms["taps"] + terms["chain"],
        "finish": kept + finish,
        "encode": kept + encode,
    }
    return MemoryEstimate(peak=max(moments.values()), moments=moments, terms=terms, base=base)


def estimate_memory(input_path: str, settings) -> MemoryEstimate | None:
    """The :class:`MemoryEstimate` of baking ``input_path`` with ``settings`` (BakeSettings), from
    the input's headers only, or None when they do not tell its size (see layouts.input_extent)."""
    from .layouts import input_extent

    extent = input_extent(input_path, settings.layout)
    return None if extent is None else estimate(extent, settings)


def format_bytes(count: float) -> str:
    """``count`` bytes as "1.2 GiB" / "340 MiB" / "12 KiB"."""
    for unit, shift in (("GiB", 30), ("MiB", 20), ("KiB", 10)):
        if count >= 1 << shift:
            value = count / (1 << shift)
            return f"{value:.3g} {unit}" if value < 100 else f"{value:.0f} {unit}"
    return f"{int(count)} B"


_ADVICE = {
    "input": "downsample the input first (e.g. oiiotool IN --resize 50% -o OUT)",
    "blocks": "lower --alpha-max (the sharpest level's blocks), or downsample the input",
    "taps": "drop --exact (it filters every texel of the input as a tap)",
    "chain": "lower --size",
    "exr": "lower --size",
    "encoded": "lower --size",
    "irradiance": "lower --irradiance-size (32 is plenty for diffuse light)",
}


def _advice(estimate_: MemoryEstimate, settings, extent, fits) -> str:
    """What to lower: the largest term's setting, with the largest --size that fits when the size
    is what to lower."""
    term = estimate_.largest_term()
    if estimate_.terms[term] < estimate_.base:
        return ""  # cubebake's own memory dominates: nothing to lower
    advice = _ADVICE[term]
    if advice == "lower --size":
        size = settings.size
        while size > 1:
            size //= 2
            smaller = estimate(extent, settings.replace(size=size, mips=None), base=estimate_.base)
            if fits(smaller.peak):
                return f"lower --size (--size {size} needs about {format_bytes(SAFETY * smaller.peak)})"
    return advice


def check(estimate_: MemoryEstimate, settings, extent, path: str) -> None:
    """MemoryLimitError (one line: the estimate, the limit, what to lower) when SAFETY x the
    estimate exceeds ``settings.max_memory``, or the part of it this process does not hold yet
    exceeds the machine's available memory (module docstring)."""
    need = SAFETY * estimate_.peak
    held = process_rss() or 0
    available = available_memory()

    def fits(peak: float) -> bool:
        return (settings.max_memory is None or SAFETY * peak <= settings.max_memory) and (
            available is None or SAFETY * peak - held <= available
        )

    if fits(estimate_.peak):
        return
    if settings.max_memory is not None and need > settings.max_memory:
        what, more = f"the --max-memory limit of {format_bytes(settings.max_memory)}", "raise --max-memory"
    else:
        what, more = (
            f"the {format_bytes(available)} this machine has available (MemAvailable)",
            "free memory (close other programs)",
        )
    advice = _advice(estimate_, settings, extent, fits)
    raise MemoryLimitError(
        f"this bake needs about {format_bytes(need)} of memory (cubebake's estimate for a "
        f"{_describe(extent)} input at --size {settings.size}), more than {what}",
        path=path,
        fix=f"{advice}, or {more}" if advice else more,
    )


def _describe(extent) -> str:
    what = {
        "cube": f"{extent.face_size}-texel cube",
        "latlong": "lat-long",
        "probe": "probe",
        "octahedral": "octahedral map",
    }[extent.kind]
    if extent.layout == "faces":
        return f"{what} of six {extent.width} x {extent.height} files"
    return f"{extent.width} x {extent.height} {what}"
