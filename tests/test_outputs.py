"""The DDS / KTX2 outputs of a bake: file set, sidecar entries, decodable read-back."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cubebake import encode as E
from cubebake.errors import SettingsError
from cubebake.io.texture import read_texture
from cubebake.outputs import write_texture_outputs


def _chain(rng, n=8, count=4):
    out = []
    for m in range(count):
        size = max(n >> m, 1)
        x = (rng.random((6, size, size, 4)) * 3).astype(np.float32)
        x[..., 3] = m / (count - 1)
        out.append(x)
    return out


def test_rgbm_writes_chain_miplevel_and_irradiance_in_both_containers(rng, tmp_path):
    chain = _chain(rng)
    irradiance = (rng.random((6, 4, 4, 3)) + 0.5).astype(np.float32)
    written = write_texture_outputs(tmp_path, "sky", chain, irradiance, "rgbm", ("exr", "dds", "ktx2"))
    names = [o.path.name for o in written]
    assert names == [
        "sky.dds",
        "sky_miplevel.dds",
        "sky_irradiance.dds",
        "sky.ktx2",
        "sky_miplevel.ktx2",
        "sky_irradiance.ktx2",
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names)
    entries = {o.path.name: o.entry() for o in written}
    spec = entries["sky.ktx2"]
    assert spec["role"] == "specular" and spec["mip_level_in"] == "sky_miplevel.ktx2" and spec["levels"] == 4
    assert set(spec["decode"]) == {"math", "hlsl", "glsl"}
    json.dumps([o.entry() for o in written], allow_nan=False)  # JSON-ready
    r = spec["range"]
    tex = read_texture(tmp_path / "sky.ktx2")
    assert tex.encoding == "rgbm" and json.loads(tex.key_values["cubebake"])["range"] == r
    for level, want in zip(tex.levels, chain, strict=True):
        got = E.decode_level(level, "rgbm", r)[..., :3]
        assert np.abs(got - np.minimum(want[..., :3], r)).max() <= 0.5 * r / 255 + 1e-6
    level_cube = read_texture(tmp_path / "sky_miplevel.dds")
    assert [int(lv[0, 0, 0, 0]) for lv in level_cube.levels] == [0, 85, 170, 255]
    irr = read_texture(tmp_path / "sky_irradiance.dds")
    assert irr.mip_count == 1
    ir = entries["sky_irradiance.dds"]["range"]
    assert np.abs(E.decode_level(irr.levels[0], "rgbm", ir)[..., :3] - np.minimum(irradiance, ir)).max() <= ir / 255


def test_level_alpha_encodings_write_no_miplevel_cube(rng, tmp_path):
    written = write_texture_outputs(tmp_path, "a", _chain(rng), None, "rgba16f", ("ktx2",))
    assert [o.path.name for o in written] == ["a.ktx2"]
    assert written[0].mip_level_in == "alpha" and written[0].range == 1.0
    assert write_texture_outputs(tmp_path, "b", _chain(rng), None, "rgba8", ("exr",)) == []


def test_legacy_refusal_happens_before_any_file(rng, tmp_path):
    with pytest.raises(SettingsError, match="legacy"):
        write_texture_outputs(tmp_path, "c", _chain(rng), None, "rgb10a2", ("ktx2", "dds"), legacy=True)
    assert not list(tmp_path.iterdir())
    written = write_texture_outputs(tmp_path, "d", _chain(rng), None, "rgba8", ("dds",), legacy=True)
    assert read_texture(written[0].path).legacy
