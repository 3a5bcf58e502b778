"""cubebake inspect: every container read back, decoded with the right R, clean errors for broken files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import shared_envmap

from cubebake import encode as E
from cubebake.cli import main
from cubebake.cubemap import solid_angle_weighted_mean
from cubebake.errors import FormatError, InputError
from cubebake.inspect import format_report, inspect_file
from cubebake.io.dds import write_dds
from cubebake.io.ktx2 import cubebake_metadata, write_ktx2


def _chain(rng, n=8, count=4, scale=3.0):
    levels = []
    for m in range(count):
        size = max(n >> m, 1)
        x = (rng.random((6, size, size, 4)) * scale).astype(np.float32)
        x[..., 3] = m / (count - 1)
        levels.append(x)
    return levels


@pytest.fixture
def baked(rng, tmp_path):
    """A small bake-like folder: env.dds (rgba8) + env.json sidecar, env.ktx2, env_miplevel.dds."""
    chain = _chain(rng)
    enc = E.encode_chain(chain, "rgba8")
    r = enc.range_info.range
    write_dds(tmp_path / "env.dds", enc.levels, "rgba8")
    write_ktx2(tmp_path / "env.ktx2", enc.levels, "rgba8", {"cubebake": cubebake_metadata("rgba8", r, 4)})
    rgbm = E.encode_chain(chain, "rgbm")
    write_dds(tmp_path / "env_miplevel.dds", rgbm.miplevel, "r8")
    sidecar = {
        "cubebake": "0.1.0",
        "outputs": [{"path": "env.dds", "container": "dds", "encoding": "rgba8", "range": r}],
    }
    (tmp_path / "env.json").write_text(json.dumps(sidecar))
    return tmp_path, chain, enc


@pytest.mark.parametrize("name", ["env.dds", "env.ktx2"])
def test_scaled_outputs_are_decoded_with_their_range(baked, name):
    folder, chain, enc = baked
    info = inspect_file(folder / name)
    assert info["values"] == "decoded" and info["range"] == enc.range_info.range
    assert info["range_source"] == ("sidecar env.json" if name == "env.dds" else "KTX2 'cubebake' key")
    assert (info["face_size"], info["mip_count"], info["encoding"]) == (8, 4, "rgba8")
    assert info["alpha"] == "MIP level m / (M - 1)"
    for row, level, encoded in zip(info["levels"], chain, enc.levels, strict=True):
        decoded = E.decode_level(encoded, "rgba8", enc.range_info.range).astype(np.float64)
        assert row["mean_weighting"] == "solid-angle"
        np.testing.assert_allclose(row["mean"], solid_angle_weighted_mean(decoded))
        np.testing.assert_allclose(row["max"], decoded.reshape(-1, 4).max(axis=0))
        assert row["max"][3] == pytest.approx(level[0, 0, 0, 3], abs=0.5 / 255)


def test_dds_without_sidecar_reports_raw_values(baked):
    folder, _, enc = baked
    (folder / "env.json").unlink()
    info = inspect_file(folder / "env.dds")
    assert info["values"] == "raw" and info["range"] is None
    assert any("raw stored values" in note for note in info["notes"])
    raw = enc.levels[0].reshape(-1, 4).astype(np.float64) / 255
    np.testing.assert_allclose(info["levels"][0]["max"], raw.max(axis=0), rtol=1e-6)
    assert "raw stored values" in format_report(info)


def test_miplevel_cube(baked):
    info = inspect_file(baked[0] / "env_miplevel.dds")
    assert info["encoding"] == "r8" and info["channels"] == ["R"]
    assert [row["mean"][0] for row in info["levels"]] == pytest.approx([0, 1 / 3, 2 / 3, 1], abs=0.5 / 255)


def test_float_encodings_need_no_range(rng, tmp_path):
    chain = _chain(rng, n=4, count=3)
    enc = E.encode_chain(chain, "rgb9e5")
    write_ktx2(tmp_path / "e.ktx2", enc.levels, "rgb9e5")
    info = inspect_file(tmp_path / "e.ktx2")
    assert info["values"] == "decoded" and info["range"] == 1.0 and info["alpha"].startswith("none")
    assert info["levels"][0]["max"][:3] == pytest.approx(chain[0][..., :3].reshape(-1, 3).max(axis=0), rel=2**-9)


def test_exr_cube_every_level(tmp_path):
    path = shared_envmap("openexr_KernerEnvCube.exr")
    info = inspect_file(path)
    assert info["container"] == "exr" and info["is_cube"] and info["face_size"] == 256
    assert [row["width"] for row in info["levels"]] == [256 >> m for m in range(9)]
    assert all(row["height"] == 6 * row["width"] for row in info["levels"])
    # per-level statistics differ: every level was really read, not level 0 again
    assert len({row["max"][0] for row in info["levels"]}) == len(info["levels"])


def test_exr_written_here(tmp_path):
    oiio = pytest.importorskip("OpenImageIO")
    pixels = np.linspace(0, 2, 4 * 4 * 3, dtype=np.float32).reshape(4, 4, 3)
    out = oiio.ImageOutput.create(str(tmp_path / "flat.exr"))
    assert out.open(str(tmp_path / "flat.exr"), oiio.ImageSpec(4, 4, 3, "half"))
    assert out.write_image(pixels)
    out.close()
    info = inspect_file(tmp_path / "flat.exr")
    assert not info["is_cube"] and info["mip_count"] == 1 and info["alpha"] == "none"
    assert info["levels"][0]["max"] == pytest.approx([pixels[..., c].max() for c in range(3)], rel=1e-3)


def test_cli_prints_report_and_json(baked):
    runner = CliRunner()
    result = runner.invoke(main, ["inspect", str(baked[0] / "env.ktx2")])
    assert result.exit_code == 0, result.output
    assert "KTX2 cube map" in result.output and "range R =" in result.output
    result = runner.invoke(main, ["inspect", "--json", str(baked[0] / "env.dds")])
    assert result.exit_code == 0
    info = json.loads(result.output)
    assert info["container"] == "dds" and len(info["levels"]) == 4


@pytest.mark.parametrize(
    "name,content,message",
    [
        ("cut.dds", "truncate", "truncated"),
        ("cut.ktx2", "truncate", "truncated"),
        ("junk.dds", b"hello world, not an image", "not a DDS, KTX2 or EXR"),
        ("empty.ktx2", b"", "not a DDS, KTX2 or EXR"),
    ],
)
def test_cli_broken_files_exit_1_with_one_line(baked, name, content, message):
    folder = baked[0]
    if content == "truncate":
        source = folder / ("env.dds" if name.endswith(".dds") else "env.ktx2")
        content = source.read_bytes()[:200]
    (folder / name).write_bytes(content)
    with pytest.raises(FormatError):
        inspect_file(folder / name)
    result = CliRunner().invoke(main, ["inspect", str(folder / name)])
    assert result.exit_code == 1
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cubebake: error: ") and message in lines[0] and name in lines[0]


def test_cli_missing_file(tmp_path):
    with pytest.raises(InputError):
        inspect_file(tmp_path / "absent.dds")
    result = CliRunner().invoke(main, ["inspect", str(tmp_path / "absent.dds")])
    assert result.exit_code == 1 and "not found" in result.output


@pytest.mark.parametrize("keep", [100, 3000])
def test_truncated_exr_is_a_clean_error(tmp_path, keep):
    source = shared_envmap("openexr_KernerEnvCube.exr")
    path = tmp_path / "cut.exr"
    path.write_bytes(source.read_bytes()[:keep])
    with pytest.raises(FormatError, match="cut.exr"):
        inspect_file(path)
    result = CliRunner().invoke(main, ["inspect", str(path)])
    assert result.exit_code == 1 and len(result.output.strip().splitlines()) == 1


# -- The sidecar beside a DDS: every field checked ---------------------------------------------


def _sidecar_text(folder, **changes) -> str:
    """env.json of the ``baked`` fixture with the env.dds entry's fields changed (None deletes)."""
    data = json.loads((folder / "env.json").read_text())
    entry = data["outputs"][0]
    for key, value in changes.items():
        if value is None:
            del entry[key]
        else:
            entry[key] = value
    return json.dumps(data)


def _top(**changes) -> str:
    data = {"cubebake": "0.1.0", "outputs": []}
    data.update(changes)
    return json.dumps(data)


SIDECAR_CASES = [
    (_top(outputs=None), r"sidecar's 'outputs' is null; it must be a list"),
    (_top(outputs=5), r"sidecar's 'outputs' is 5; it must be a list"),
    (_top(outputs="env.dds"), r"sidecar's 'outputs' is 'env.dds'; it must be a list"),
    (_top(outputs={"path": "env.dds"}), r"sidecar's 'outputs' is an object; it must be a list"),
    (_top(outputs=[5]), r"sidecar outputs\[0\] is 5, not an object"),
    (_top(cubebake=5), r"sidecar's 'cubebake' is a number \(5\)"),
    ("encoding", ["rgba8"], r"outputs\[0\]'s 'encoding' is a list"),
    ("encoding", "rgba9", r"outputs\[0\]'s 'encoding' is 'rgba9'"),
    ("encoding", None, r"outputs\[0\]'s 'encoding' is missing"),
    ("range", "4", r"outputs\[0\]'s 'range' is a string"),
    ("range", -1, r"outputs\[0\]'s 'range' is -1; it must be a finite number in \(0, "),
    ("range", 0, r"outputs\[0\]'s 'range' is 0;"),
    ("range", 1e300, r"outputs\[0\]'s 'range' is 1e\+300;"),
    ("range", True, r"outputs\[0\]'s 'range' is a boolean"),
    ("range", None, r"outputs\[0\]'s 'range' is missing"),
    ("range", "1e999", r"sidecar is not valid JSON \(number 1e999 is out of range\)"),
    ("range", "Infinity", r"sidecar is not valid JSON \(Infinity is not a JSON number\)"),
    ("range", "NaN", r"sidecar is not valid JSON \(NaN is not a JSON number\)"),
    ("path", None, r"outputs\[0\]'s 'path' is missing"),
    ("path", 7, r"outputs\[0\]'s 'path' is a number \(7\)"),
    ("container", "tga", r"outputs\[0\]'s 'container' is 'tga'"),
    ("levels", 2.5, r"outputs\[0\]'s 'levels' is 2.5"),
    ("levels", 3, r"says env.dds has 3 levels, the file has 4"),
    (
        "encoding",
        "rgb9e5",
        r"says env.dds is rgb9e5 \(DXGI_FORMAT_R9G9B9E5_SHAREDEXP\), the file is "
        r"DXGI_FORMAT_R8G8B8A8_UNORM",
    ),
    ("container", "ktx2", r"says env.dds is a ktx2 file"),
]


def _write_case(folder, case):
    if len(case) == 2:
        data = json.loads(case[0])
        if data["outputs"] == []:  # keep the real entry where the case does not replace outputs
            data["outputs"] = json.loads((folder / "env.json").read_text())["outputs"]
        text = json.dumps(data)
    else:
        key, value = case[0], case[1]
        if isinstance(value, str) and value in ("1e999", "Infinity", "NaN"):
            text = _sidecar_text(folder, range=123456.5).replace("123456.5", value)
        else:
            text = _sidecar_text(folder, **{key: value})
    (folder / "env.json").write_text(text)
    return case[-1]


@pytest.mark.parametrize("case", SIDECAR_CASES, ids=lambda case: " ".join(str(c)[:24] for c in case[:-1]))
def test_sidecar_fields_are_checked(baked, case):
    folder = baked[0]
    message = _write_case(folder, case)
    with pytest.raises(FormatError, match=message) as info:
        inspect_file(folder / "env.dds")
    assert str(info.value).startswith(f"{folder / 'env.json'}: ") and "bake again" in str(info.value)
    result = CliRunner().invoke(main, ["inspect", str(folder / "env.dds")])
    lines = result.output.strip().splitlines()
    assert result.exit_code == 1 and len(lines) == 1 and lines[0].startswith("cubebake: error: ")


@pytest.mark.parametrize(
    "text,why",
    [
        ("{ nope", "sidecar is not valid JSON"),
        ("[" * 100000 + "]" * 100000, "nested too deeply"),
        ('{"outputs": null}', "not a cubebake sidecar"),
        ("[1, 2]", "not a cubebake sidecar"),
    ],
)
def test_json_that_is_no_sidecar_is_ignored_with_a_note(baked, text, why):
    folder = baked[0]
    (folder / "env.json").write_text(text)
    info = inspect_file(folder / "env.dds")
    assert info["values"] == "raw" and info["range"] is None
    assert any(note.startswith("env.json beside it is ignored: ") and why in note for note in info["notes"])


# -- --json is strict JSON ----------------------------------------------------------------------


def _strict_json(text: str):
    def refuse(name):
        raise ValueError(f"{name} is not JSON")

    return json.loads(text, parse_constant=refuse)


def test_json_output_is_strict_with_non_finite_texels(tmp_path):
    """A float file holding NaN and infinities: min / mean / max are not finite, and --json says
    so with the strings "NaN", "Infinity" and "-Infinity" (JSON has no such numbers)."""
    level = np.ones((6, 2, 2, 4), np.float16)
    level[0, 0, 0, 0] = np.inf
    level[1, 0, 0, 1] = -np.inf
    level[2, 0, 0, 2] = np.nan
    write_dds(tmp_path / "odd.dds", [level.view(np.uint8).reshape(6, 2, 2, 8)], "rgba16f")
    result = CliRunner().invoke(main, ["inspect", "--json", str(tmp_path / "odd.dds")])
    assert result.exit_code == 0, result.output
    info = _strict_json(result.output)
    row = info["levels"][0]
    assert row["max"][:3] == ["Infinity", 1.0, "NaN"] and row["min"][:3] == [1.0, "-Infinity", "NaN"]
    assert row["mean"][3] == 1.0 and row["mean"][0] == "Infinity"
    # the library's dict keeps floats; the text report prints them as Python does
    assert np.isnan(inspect_file(tmp_path / "odd.dds")["levels"][0]["max"][2])
    assert "inf" in format_report(inspect_file(tmp_path / "odd.dds"))


def test_json_output_of_a_normal_file_is_unchanged(baked):
    from cubebake.inspect import to_json

    info = inspect_file(baked[0] / "env.ktx2")
    assert to_json(info) == json.dumps(info, sort_keys=True, indent=2)
    assert _strict_json(to_json(info)) == json.loads(json.dumps(info))


def test_exr_header_text_that_is_not_utf8_is_printable(tmp_path):
    """OpenImageIO hands out header strings that are not UTF-8 with lone surrogates, which stdout
    cannot encode: inspect prints U+FFFD for them."""
    from cubebake.io.exr import write_exr

    write_exr(tmp_path / "a.exr", np.ones((2, 2, 4), np.float32))
    data = (tmp_path / "a.exr").read_bytes()
    at = data.index(b"A\0", data.index(b"channels\0chlist\0"))
    (tmp_path / "b.exr").write_bytes(data[:at] + b"\xb3" + data[at + 1 :])
    info = inspect_file(tmp_path / "b.exr")
    assert info["channels"] == ["R", "G", "B", "\ufffd"]
    format_report(info).encode("utf-8")  # strict: no lone surrogate left
