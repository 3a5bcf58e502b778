"""The seed corpus: real cubebake outputs of a tiny map, made at test time.

Each bake writes a folder ``<label>/`` of files named ``tiny.*`` (the specular chain, the
MIP-level and irradiance cubes, EXR files, the sidecar ``tiny.json``). Between them they cover
every encoding, both DDS headers (DX10 and legacy), KTX2 files with the ``cubebake`` key, tiled
MIP-mapped EXR cubes (half and float) and single-level EXR irradiance cubes.
"""

from __future__ import annotations

import pathlib
import warnings
from dataclasses import dataclass

import numpy as np

NAME = "tiny"
SIDECAR = f"{NAME}.json"

BAKES = (
    ("float", dict(encoding="rgba16f", formats=("exr", "dds", "ktx2"), emit_shader=("hlsl",))),
    ("float32", dict(encoding="rgba32f", formats=("exr", "dds", "ktx2"), mips=2)),
    ("rgbm", dict(encoding="rgbm", formats=("dds", "ktx2"))),
    ("rgba8-legacy", dict(encoding="rgba8", formats=("dds", "ktx2"), dds_legacy=True)),
    ("rgba8-srgb", dict(encoding="rgba8-srgb", formats=("dds", "ktx2"), irradiance_size=0)),
    ("rgb10a2", dict(encoding="rgb10a2", formats=("dds", "ktx2"), mips=3)),
    ("rgb9e5", dict(encoding="rgb9e5", formats=("dds", "ktx2"))),
)
"""(label, settings) of the bakes; every bake has size 8 and a 4-texel irradiance cube unless it says."""


@dataclass(frozen=True)
class Seed:
    """One file of the corpus: its bake's label, file name, container and bytes."""

    label: str
    name: str
    kind: str  # "dds", "ktx2" or "exr"
    data: bytes


@dataclass(frozen=True)
class Corpus:
    """seeds : every DDS, KTX2 and EXR file; sidecars : label -> the bake's tiny.json bytes."""

    seeds: tuple
    sidecars: dict

    def of_kind(self, kind: str) -> list:
        return [seed for seed in self.seeds if seed.kind == kind]


def write_input(path: pathlib.Path) -> None:
    """A 16 x 8 lat-long EXR: smooth sky, a bright texel (the sun), values in the thousands."""
    from cubebake.io.exr import write_exr

    v, u = np.mgrid[0:8, 0:16]
    image = np.stack([1 + u / 16, 1 + v / 8, np.full(u.shape, 0.5)], axis=-1).astype(np.float32)
    image[2, 5] = 4000.0
    write_exr(path, image, half=False)


def bake_corpus(folder: str | pathlib.Path) -> pathlib.Path:
    """Bake every configuration of BAKES into ``folder/<label>/``; returns ``folder``."""
    import cubebake

    folder = pathlib.Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    source = folder / f"{NAME}.exr"
    write_input(source)
    for label, overrides in BAKES:
        settings = {"size": 8, "irradiance_size": 4, **overrides}
        with warnings.catch_warnings():  # 8-bit encodings of a tiny HDR map lose precision, as they should
            warnings.simplefilter("ignore", cubebake.EncodingLossWarning)
            cubebake.bake(source, folder / label, cubebake.BakeSettings(**settings))
    return folder


def load_corpus(folder: str | pathlib.Path) -> Corpus:
    """The corpus of a folder written by :func:`bake_corpus`."""
    folder = pathlib.Path(folder)
    seeds, sidecars = [], {}
    for label, _ in BAKES:
        for path in sorted((folder / label).iterdir()):
            kind = path.suffix[1:]
            if kind in ("dds", "ktx2", "exr"):
                seeds.append(Seed(label, path.name, kind, path.read_bytes()))
        sidecars[label] = (folder / label / SIDECAR).read_bytes()
    return Corpus(tuple(seeds), sidecars)
