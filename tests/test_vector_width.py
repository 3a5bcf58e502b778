"""cubebake.prefer_wide_vectors asks numba for 512-bit vectors on AVX-512 hosts (the command line
calls it first; cubebake/kernels/__init__.py) and leaves every explicit user setting alone;
importing cubebake sets nothing."""

import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

PROBE = """
import os, sys
import llvmlite.binding as ll
avx512 = bool(ll.get_host_cpu_features().get("avx512f", False))
import numba.core.config as config
import cubebake.kernels, cubebake.prefilter, cubebake.pipeline
assert "NUMBA_CPU_FEATURES" not in os.environ or os.environ["NUMBA_CPU_FEATURES"] == sys.argv[1], "set by an import"
cubebake.prefer_wide_vectors()  # after numba's import: its config re-read
print(int(avx512), os.environ.get("NUMBA_CPU_FEATURES", "<unset>"), repr(config.CPU_FEATURES))
"""


def _probe(**env):
    clean = {
        k: v
        for k, v in os.environ.items()
        if k not in ("NUMBA_CPU_FEATURES", "NUMBA_CPU_NAME", "CUBEBAKE_PREFER_256_BIT")
    }
    clean.update(env)
    clean["PYTHONPATH"] = ROOT + os.pathsep + clean.get("PYTHONPATH", "")
    out = subprocess.run(
        [sys.executable, "-c", PROBE, env.get("NUMBA_CPU_FEATURES", "")],
        env=clean,
        capture_output=True,
        text=True,
        check=True,
    )
    avx512, from_env, in_config = out.stdout.split()
    return avx512 == "1", from_env, in_config


def test_512_bit_vectors_where_the_host_has_avx512():
    avx512, from_env, in_config = _probe()
    if not avx512:
        assert from_env == "<unset>" and in_config == "None"
        pytest.skip("this host has no AVX-512: numba's default is kept (checked)")
    assert from_env.endswith(",-prefer-256-bit") and "+avx512f" in from_env
    assert in_config == repr(from_env)


@pytest.mark.slow
def test_user_settings_win():
    assert _probe(CUBEBAKE_PREFER_256_BIT="1")[1:] == ("<unset>", "None")
    assert _probe(NUMBA_CPU_FEATURES="+sse2")[1:] == ("+sse2", "'+sse2'")
    assert _probe(NUMBA_CPU_NAME="generic")[1] == "<unset>"
