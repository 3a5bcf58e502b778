"""The sidecar writer: deterministic JSON, no NaN, broken files named."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cubebake.errors import FormatError
from cubebake.io.sidecar import dumps, read_sidecar, write_sidecar


def test_dumps_is_sorted_and_plain():
    text = dumps({"b": np.float32(0.5), "a": np.arange(3), "cubebake": "0.1.0", "t": (1, 2.5)})
    assert (
        text
        == '{\n  "a": [\n    0,\n    1,\n    2\n  ],\n  "b": 0.5,\n  "cubebake": "0.1.0",\n  "t": [\n    1,\n    2.5\n  ]\n}\n'
    )


def test_nan_is_refused():
    with pytest.raises(ValueError):
        dumps({"x": float("nan")})


def test_round_trip_and_broken(tmp_path):
    path = tmp_path / "a.json"
    write_sidecar(path, {"cubebake": "0.1.0", "levels": [{"level": 0}]})
    assert read_sidecar(path) == {"cubebake": "0.1.0", "levels": [{"level": 0}]}
    path.write_text("{ nope")
    with pytest.raises(FormatError, match="a.json: sidecar is not valid JSON"):
        read_sidecar(path)
    path.write_text("[]")
    with pytest.raises(FormatError, match="not a cubebake sidecar"):
        read_sidecar(path)


# -- The strict reader and the lookup beside an output ------------------------------------------


def _good_sidecar() -> dict:
    return {
        "cubebake": "0.1.0",
        "outputs": [
            {
                "path": "env.dds",
                "container": "dds",
                "role": "specular",
                "encoding": "rgba8",
                "levels": 3,
                "range": 4.0,
                "transfer": "gamma2.2",
                "format": "DXGI_FORMAT_R8G8B8A8_UNORM",
                "mip_level_in": "alpha",
                "clipped_texel_fraction": 0.0,
                "clipped_energy_fraction": 0.0,
                "decode": {"math": "..."},
            },
            {
                "path": "env_miplevel.dds",
                "container": "dds",
                "role": "miplevel",
                "encoding": "r8",
                "levels": 3,
                "range": None,
                "mip_level_in": None,
            },
            {
                "path": "env_irradiance.dds",
                "container": "dds",
                "role": "irradiance",
                "encoding": "rgba8",
                "levels": 1,
                "range": 2.0,
            },
            {"path": "env.hlsl", "container": "hlsl", "role": "shader", "encoding": "rgba8", "levels": 3},
        ],
    }


def test_find_output_entry_looks_beside_the_file(tmp_path):
    from cubebake.io.sidecar import find_output_entry

    write_sidecar(tmp_path / "env.json", _good_sidecar())
    for name, range_ in (("env.dds", 4.0), ("env_irradiance.dds", 2.0), ("env_miplevel.dds", None)):
        entry, sidecar, notes = find_output_entry(tmp_path / name)
        assert (entry["path"], entry["range"], sidecar, notes) == (name, range_, tmp_path / "env.json", [])
    assert find_output_entry(tmp_path / "other.dds") == (None, None, [])
    (tmp_path / "other.json").write_text("not json")
    entry, sidecar, notes = find_output_entry(tmp_path / "other.dds")
    assert entry is None and notes == [
        "other.json beside it is ignored: sidecar is not valid JSON (Expecting value: line 1 column 1 (char 0))"
    ]


@pytest.mark.parametrize(
    "change,message",
    [
        ({"outputs": None}, r"sidecar's 'outputs' is null"),
        ({"cubebake": ""}, r"sidecar's 'cubebake' is an empty string"),
        ({0: {"range": float("inf")}}, r"outputs\[0\]'s 'range' is inf"),
        ({0: {"clipped_energy_fraction": 2}}, r"outputs\[0\]'s 'clipped_energy_fraction' is 2; .* \[0, 1\]"),
        ({0: {"decode": ["x"]}}, r"outputs\[0\]'s 'decode' is a list"),
        ({0: {"transfer": "srgb"}}, r"outputs\[0\]'s 'transfer' is 'srgb', rgba8 in dds is 'gamma2.2'"),
        ({0: {"role": "diffuse"}}, r"outputs\[0\]'s 'role' is 'diffuse'"),
        ({0: {"levels": 0}}, r"outputs\[0\]'s 'levels' is 0; it must be an integer in 1 .. 17"),
        ({0: {"levels": True}}, r"outputs\[0\]'s 'levels' is a boolean"),
        ({0: {"mip_level_in": ["x"]}}, r"outputs\[0\]'s 'mip_level_in' is a list"),
        ({0: {"format": None}}, r"outputs\[0\]'s 'format' is null"),
        ({1: {"path": "env.dds"}}, r"outputs\[1\] describes 'env.dds' a second time"),
        ({2: {"range": None}}, r"outputs\[2\]'s 'range' is null; rgba8 needs a number"),
    ],
)
def test_read_sidecar_checks_what_readers_use(tmp_path, change, message):
    data = _good_sidecar()
    for key, value in change.items():
        if isinstance(key, int):
            data["outputs"][key].update(value)
        else:
            data[key] = value
    path = tmp_path / "env.json"
    path.write_text(json.dumps(data))  # Python's json writes inf as Infinity: refused as JSON
    with pytest.raises(FormatError, match=message if "inf" not in message else "Infinity is not a JSON number"):
        read_sidecar(path)


def test_input_dds_beside_a_sidecar(rng, tmp_path):
    """A DDS given to bake: the sidecar beside it is read strictly too (it refuses scaled outputs)."""
    from chains import encoded_chain

    from cubebake.errors import InputError
    from cubebake.io.dds import write_dds
    from cubebake.layouts import load_envmap

    write_dds(tmp_path / "env.dds", encoded_chain(rng, "rgba16f", n=4, count=1), "rgba16f")
    (tmp_path / "env.json").write_text("[" * 100000 + "]" * 100000)  # not a sidecar: ignored
    assert load_envmap(tmp_path / "env.dds").pixels.shape == (6, 4, 4, 3)
    bad = {"cubebake": "0.1.0", "outputs": [{"path": "env.dds", "encoding": ["rgbm"], "range": 1.0}]}
    (tmp_path / "env.json").write_text(json.dumps(bad))
    with pytest.raises(InputError, match=r"env.json: sidecar outputs\[0\]'s 'encoding' is a list"):
        load_envmap(tmp_path / "env.dds")
