"""Depfiles: Make rules of targets and their prerequisites, the format make, ninja (``deps =
gcc``) and CMake's ``DEPFILE`` read."""

from __future__ import annotations

import os
from collections.abc import Sequence

from .atomic import write_bytes_atomic


def escape(path: str) -> str:
    """A path as a word of a Make rule: spaces and ``#`` escaped with a backslash, ``$`` doubled."""
    return path.replace("$", "$$").replace("#", "\\#").replace(" ", "\\ ")


def format_depfile(rules: Sequence[tuple[Sequence[str], Sequence[str]]]) -> str:
    """``target ...: prerequisite ...`` per rule, one prerequisite per continued line."""
    lines = []
    for targets, prerequisites in rules:
        head = " ".join(escape(t) for t in targets) + ":"
        lines.append(" \\\n  ".join([head, *(escape(p) for p in prerequisites)]) + "\n")
    return "".join(lines)


def write_depfile(path: str | os.PathLike, rules: Sequence[tuple[Sequence[str], Sequence[str]]]) -> None:
    """Write the rules to ``path`` atomically."""
    write_bytes_atomic(path, format_depfile(rules).encode("utf-8"))
