"""Python side of the independent-reader tests: find node, Chromium, glslangValidator and the npm
packages of tests/js, run the node scripts, and skip or fail when a tool is missing.

A missing tool skips the test with the reason on a developer machine, but FAILS it in CI
(environment variable CI=true): there ``tests/js/setup.sh`` must have installed everything, and a
silent skip would hide that the engine-ready outputs were never checked by an outside reader.
"""

from __future__ import annotations

import json
import os
import pathlib
import shutil
import signal
import subprocess

import pytest

JS_DIR = pathlib.Path(__file__).resolve().parent
CHROMIUM = pathlib.Path(os.environ.get("CUBEBAKE_CHROMIUM", "/usr/bin/chromium"))
SETUP_HINT = (
    "run tests/js/setup.sh as root (installs chromium, glslang-tools, spirv-cross, openexr and the npm packages)"
)


def in_ci() -> bool:
    """True when the environment says this is a CI run (CI=true or CI=1)."""
    return os.environ.get("CI", "").strip().lower() in ("true", "1", "yes")


def _missing(tool: str) -> str | None:
    """A one-line reason why ``tool`` is unusable, or None when it is there."""
    if tool == "node":
        return None if shutil.which("node") else "node is not on PATH"
    if tool == "chromium":
        return None if CHROMIUM.is_file() and os.access(CHROMIUM, os.X_OK) else f"{CHROMIUM} is absent"
    if tool == "glslang":
        return None if shutil.which("glslangValidator") else "glslangValidator (Debian glslang-tools) is not on PATH"
    if tool == "spirv-cross":
        return None if shutil.which("spirv-cross") else "spirv-cross (Debian spirv-cross) is not on PATH"
    if tool == "exrenvmap":
        return None if shutil.which("exrenvmap") else "exrenvmap (Debian openexr) is not on PATH"
    if tool == "node_modules":
        for package in ("ktx-parse", "playwright-core"):
            if not (JS_DIR / "node_modules" / package / "package.json").is_file():
                return f"{JS_DIR / 'node_modules' / package} is absent (npm ci in tests/js)"
        return None
    raise ValueError(f"unknown tool {tool!r}")


def require(*tools: str) -> None:
    """Skip the calling test when one of ``tools`` is missing; fail it instead when in CI.

    tools : names among "node", "chromium", "glslang", "spirv-cross", "exrenvmap", "node_modules".
    """
    reasons = [r for r in (_missing(t) for t in tools) if r]
    if not reasons:
        return
    message = f"{'; '.join(reasons)}: {SETUP_HINT}"
    if in_ci():
        pytest.fail(f"CI=true but an independent reader is missing: {message}", pytrace=False)
    pytest.skip(message)


def run_node(script: str, *args: str | os.PathLike, timeout: float = 120.0) -> subprocess.CompletedProcess:
    """Run ``node tests/js/<script> args...``; fail the test with node's stderr on a non-zero exit.

    node runs in its own process group; on a time-out that group (node and the browser it
    started) is killed, so no Chromium outlives the test.
    """
    cmd = ["node", str(JS_DIR / script), *map(str, args)]
    proc = subprocess.Popen(
        cmd, cwd=JS_DIR, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    try:
        stdout, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail(f"{' '.join(cmd)} did not finish within {timeout:g} s", pytrace=False)
    if proc.returncode != 0:
        pytest.fail(f"{' '.join(cmd)} exited {proc.returncode}:\n{stderr[-4000:]}", pytrace=False)
    return subprocess.CompletedProcess(cmd, proc.returncode, stdout, stderr)


def run_node_json(script: str, *args: str | os.PathLike, timeout: float = 120.0):
    """Run a node script that prints one JSON document on stdout and return it parsed."""
    return json.loads(run_node(script, *args, timeout=timeout).stdout)


def available(*tools: str) -> bool:
    """True when every tool is there (no skip, no failure: for optional extra work)."""
    return not any(_missing(t) for t in tools)


def hlsl_to_essl(source: str, folder: pathlib.Path, name: str) -> str:
    """Compile an HLSL pixel shader (entry ``main``) to SPIR-V with glslangValidator and translate
    it to GLSL ES 3.00 with spirv-cross (--flatten-ubo: cbuffers become vec4 arrays), for WebGL2.

    spirv-cross declares ``precision mediump float`` by default; it is raised to highp so that the
    GPU evaluates the HLSL in float32 as D3D does.
    """
    hlsl, spv = folder / f"{name}.hlsl", folder / f"{name}.spv"
    hlsl.write_text(source)
    for cmd in (
        ["glslangValidator", "-D", "-V", "-e", "main", "-S", "frag", str(hlsl), "-o", str(spv)],
        ["spirv-cross", str(spv), "--es", "--version", "300", "--flatten-ubo"],
    ):
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
        if proc.returncode != 0:
            pytest.fail(f"{' '.join(cmd)} failed:\n{proc.stdout}{proc.stderr}", pytrace=False)
    return proc.stdout.replace("precision mediump float;", "precision highp float;")
