"""``python -m cubebake`` runs :func:`cubebake.cli.run`, which ends the process with ``os._exit``
once the command is done: exit codes, messages and files must be exactly those of ``main``."""

from __future__ import annotations

import json
import subprocess
import sys

from tests.conftest import SAMPLES, child_env


def cubebake(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cubebake", *args], env=child_env(), capture_output=True, text=True, timeout=300
    )


def test_exit_codes_and_messages():
    version = cubebake("--version")
    assert version.returncode == 0 and "version" in version.stdout
    missing = cubebake("bake", "no-such-file.hdr", "-o", "unused")
    assert missing.returncode == 1
    assert missing.stderr.startswith("cubebake: error: ") and "no-such-file.hdr" in missing.stderr
    bad = cubebake("bake", "--no-such-option")
    assert bad.returncode == 2 and "no such option" in bad.stderr


def test_a_bake_flushes_its_output_and_leaves_complete_files(tmp_path):
    done = cubebake(
        "bake", str(SAMPLES / "sun_sky.hdr"), "-o", str(tmp_path), "--size", "8", "--irradiance-size", "4", "--json"
    )
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)  # the whole JSON reached stdout before the process ended
    sidecar = json.loads((tmp_path / "sun_sky.json").read_text())
    assert report["face_size"] == sidecar["face_size"] == 8
    for entry in sidecar["outputs"]:
        assert (tmp_path / entry["path"]).stat().st_size > 0
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging folder left
