"""The README's Python example of bake_many runs, from a copy of the project's folder layout, and
prints what its comments say."""

from __future__ import annotations

import contextlib
import io
import re

import pytest

from tests.conftest import ROOT


def readme_example(marker: str) -> str:
    """The first ```python block after ``marker`` in README.md."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    after = text[text.index(marker) :]
    return re.search(r"```python\n(.*?)```", after, re.S)[1]


@pytest.mark.slow
def test_the_bake_many_example_runs_and_prints_its_comments(tmp_path, monkeypatch):
    code = readme_example("From a pipeline script")
    (tmp_path / "sample_envmaps").symlink_to(ROOT / "sample_envmaps")
    (tmp_path / "pyproject.toml").write_text("[project]\nname = 'x'\n")  # no config file above is read
    monkeypatch.chdir(tmp_path)
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(code, "README.md", "exec"), {})
    expected = [line[2:] for line in code.splitlines() if line.startswith("# ")]
    assert printed.getvalue().splitlines() == expected
    assert (tmp_path / "baked" / "sun_sky" / "sun_sky.exr").is_file()
