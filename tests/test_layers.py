"""The package's layers, read from its source (every import, at module level or inside a function):

* no import cycle between cubebake's modules;
* ``cubebake/io/`` only serializes: it imports io, errors and settings, and of ``encode`` only the
  table of encodings (what the bytes are), never resampling, filtering or encoding itself;
* the numba kernels (``cubebake/kernels/``) import nothing of cubebake but each other, and each
  kernel module's functions are reached through its one wrapper module (``cubebake.kernels.sh``
  from ``cubebake.sh``, ...); its constants (record layouts) may be read by any module above io,
  and the thread helpers (``kernels._threads``) by any module above io;
* no module uses another module's private names (``_name``), by import or by attribute.
"""

from __future__ import annotations

import ast
import pathlib

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parent.parent / "cubebake"

ENCODING_TABLE = {"ALL_SPECS", "EncodingSpec", "encoding_spec"}
"""What io/ may take from cubebake.encode: the description of each encoding's bytes."""

IO_MAY_IMPORT = ("cubebake.io", "cubebake.errors", "cubebake.settings")


def _module_name(path: pathlib.Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, pathlib.Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py")) if "__pycache__" not in p.parts}


MODULES = _modules()


def _imports(name: str) -> list[tuple[str, str, int]]:
    """(module imported, name taken or "*", line) for every cubebake import of module ``name``;
    ``from .pkg import sub`` counts as an import of the submodule when ``sub`` is one."""
    path = MODULES[name]
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "cubebake":
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                found.append((sub, "*", node.lineno) if sub in MODULES else (target, alias.name, node.lineno))
        elif isinstance(node, ast.Import):
            found += [(a.name, "*", node.lineno) for a in node.names if a.name.split(".")[0] == "cubebake"]
    return found


GRAPH = {name: _imports(name) for name in MODULES}


def test_the_source_is_read():
    assert {"cubebake.io.exr", "cubebake.kernels.prefilter", "cubebake.prefilter", "cubebake.cli"} <= set(MODULES)
    assert ("cubebake.kernels.prefilter", "*") in {(t, n) for t, n, _ in GRAPH["cubebake.prefilter"]}


def test_no_import_cycle():
    edges = {name: sorted({t for t, _, _ in imports if t in MODULES and t != name}) for name, imports in GRAPH.items()}
    state, stack, cycles = {}, [], []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in edges[node]:
            if state.get(nxt) == "open":
                cycles.append(" -> ".join(stack[stack.index(nxt) :] + [nxt]))
            elif nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = "done"

    for node in sorted(edges):
        if node not in state:
            visit(node)
    assert cycles == []


def test_io_only_serializes():
    wrong = []
    for name, imports in GRAPH.items():
        if not name.startswith("cubebake.io"):
            continue
        for target, taken, line in imports:
            if target.startswith(IO_MAY_IMPORT) or (target == "cubebake" and taken == "__version__"):
                continue
            if target == "cubebake.encode" and taken in ENCODING_TABLE:
                continue
            wrong.append(f"{name}:{line} imports {taken} from {target}")
    assert wrong == []


def _is_constant(taken: str) -> bool:
    return taken.isupper() or (taken[:1].isupper() and taken.replace("_", "").isupper())


def test_kernels_are_reached_through_their_wrapper_module():
    wrong = []
    for name, imports in GRAPH.items():
        for target, taken, line in imports:
            if name.startswith("cubebake.kernels"):
                if not target.startswith("cubebake.kernels"):
                    wrong.append(f"{name}:{line}: a kernel imports {target}")
                continue
            if not target.startswith("cubebake.kernels"):
                continue
            if name.startswith("cubebake.io"):
                wrong.append(f"{name}:{line}: io reaches the kernel module {target}")
                continue
            if target == "cubebake.kernels":  # the package: its process-wide choice, for the CLI and the API
                # cubebake.cluster: a Dask worker makes the client's choice before it loads a kernel
                if taken != "prefer_wide_vectors" or name not in ("cubebake.cli", "cubebake.cluster"):
                    wrong.append(f"{name}:{line} imports {taken} from cubebake.kernels")
                continue
            module = target.split(".")[2]
            if module.startswith("_") or _is_constant(taken):
                continue  # the thread helpers and the kernels' record layouts
            if name != f"cubebake.{module}":
                wrong.append(f"{name}:{line} reaches {target} ({taken}) outside cubebake.{module}")
    assert wrong == []


def test_no_module_uses_another_modules_private_names():
    wrong = []
    for name, path in MODULES.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        bound = {}  # local names bound to cubebake modules
        for target, taken, line in GRAPH[name]:
            if taken.startswith("_") and not taken.startswith("__") and target != name:
                wrong.append(f"{name}:{line} imports {taken} from {target}")
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level:
                for alias in node.names:
                    bound[alias.asname or alias.name] = alias.name
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name.startswith("cubebake"):
                        bound[alias.asname or alias.name.split(".")[0]] = alias.name
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id in bound
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
            ):
                wrong.append(f"{name}:{node.lineno} uses {node.value.id}.{node.attr}")
    assert wrong == []


@pytest.mark.parametrize(
    "rule",
    [
        test_io_only_serializes,
        test_kernels_are_reached_through_their_wrapper_module,
        test_no_module_uses_another_modules_private_names,
        test_no_import_cycle,
    ],
)
def test_each_rule_catches_what_it_forbids(rule, monkeypatch):
    """The rules fail on a module that breaks them (so that they are not passing vacuously)."""
    broken = {
        "test_io_only_serializes": ("cubebake.io.sidecar", [("cubebake.resample", "to_cube", 1)]),
        "test_kernels_are_reached_through_their_wrapper_module": (
            "cubebake.convert",
            [("cubebake.kernels.resample", "latlong_overlap", 1)],
        ),
        "test_no_module_uses_another_modules_private_names": (
            "cubebake.convert",
            [("cubebake.resample", "_private", 1)],
        ),
        "test_no_import_cycle": ("cubebake.cubemap", [("cubebake.pipeline", "*", 1)]),
    }[rule.__name__]
    monkeypatch.setitem(GRAPH, broken[0], GRAPH[broken[0]] + broken[1])
    with pytest.raises(AssertionError):
        rule()
