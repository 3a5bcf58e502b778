"""bake --preview: the preview's three files are outputs of the bake like any other (staged,
published with the rest, listed in the sidecar with their sha256, removed by a later bake that
does not write them), and the setting goes through BakeSettings (API, config, manifests)."""

from __future__ import annotations

import hashlib
import json
import pathlib

import pytest

import cubebake
from cubebake.preview import write_preview

SAMPLE = pathlib.Path(__file__).resolve().parent.parent / "sample_envmaps" / "sun_sky.hdr"
PREVIEW_FILES = ("sun_sky_preview.png", "sun_sky_preview_levels.png", "sun_sky_preview_levels.json")


@pytest.mark.slow
def test_the_preview_is_published_and_listed_with_the_bake(tmp_path):
    cubebake.bake(SAMPLE, tmp_path, size=16, irradiance_size=0, preview=True)
    sidecar = json.loads((tmp_path / "sun_sky.json").read_text())
    listed = {entry["path"]: entry for entry in sidecar["outputs"]}
    for name in PREVIEW_FILES:
        assert listed[name]["sha256"] == hashlib.sha256((tmp_path / name).read_bytes()).hexdigest()
    assert listed["sun_sky_preview.png"]["role"] == "preview" and sidecar["settings"]["preview"] is True
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging folder left
    again = tmp_path / "check" / "again.png"
    again.parent.mkdir()
    write_preview(tmp_path / "sun_sky.json", again)  # the published files give the same picture
    assert again.read_bytes() == (tmp_path / "sun_sky_preview.png").read_bytes()
    cubebake.bake(SAMPLE, tmp_path, size=16, irradiance_size=0)  # no preview: the old one goes with its bake
    assert not [name for name in PREVIEW_FILES if (tmp_path / name).exists()]
    assert "preview" not in json.loads((tmp_path / "sun_sky.json").read_text())["settings"]


def test_preview_with_an_octahedral_chain_is_refused():
    with pytest.raises(cubebake.SettingsError, match="--preview renders cube chains"):
        cubebake.BakeSettings(size=16, shape="octahedral", preview=True)
