"""cubebake makes no BLAS calls (see cubebake.cubemap.luminance for why).

After a large matrix product numpy's OpenBLAS leaves its threads busy-waiting on every core for a
while, and the bake's own kernel threads then share the CPU with them: one ``faces @ weights`` in
the prefilter made a 256-face chain on 2 threads 0.14 s instead of 0.10 s. BLAS kernels also
round differently on different CPUs, which output bytes must not depend on. So the package spells
out its small dot products elementwise; this test reads its source for the numpy calls that reach
BLAS (the ``@`` operator, dot-like functions, LAPACK solvers).
"""

from __future__ import annotations

import ast
import pathlib

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parent.parent / "cubebake"

BLAS_CALLS = {
    "dot",
    "vdot",
    "inner",
    "matmul",
    "tensordot",
    "solve",
    "lstsq",
    "inv",
    "pinv",
    "eig",
    "eigh",
    "svd",
    "cholesky",
    "qr",
    "multi_dot",
    "matrix_power",
}


def _blas_uses(path: pathlib.Path) -> list[str]:
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, (ast.BinOp, ast.AugAssign)) and isinstance(node.op, ast.MatMult):
            found.append(f"{path.name}:{node.lineno}: the @ operator")
        elif isinstance(node, ast.Call):
            name = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", "")
            if name in BLAS_CALLS:
                found.append(f"{path.name}:{node.lineno}: {name}()")
            elif name == "einsum" and any(k.arg == "optimize" for k in node.keywords):
                found.append(f"{path.name}:{node.lineno}: einsum(optimize=...) (tensordot, BLAS)")
    return sorted(found, key=lambda use: int(use.split(":")[1]))


def test_the_scan_finds_blas_calls(tmp_path):
    sample = tmp_path / "sample.py"
    sample.write_text(
        "import numpy as np\ny = a @ w\nz = np.dot(a, b)\nb @= c\nq = np.einsum('ij,j', a, b, optimize=True)\n"
        "r = np.einsum('ij,j', a, b)\n"
    )
    assert [use.split(": ", 1)[1] for use in _blas_uses(sample)] == [
        "the @ operator",
        "dot()",
        "the @ operator",
        "einsum(optimize=...) (tensordot, BLAS)",
    ]


@pytest.mark.parametrize("path", sorted(PACKAGE.rglob("*.py")), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_package_makes_no_blas_calls(path):
    assert _blas_uses(path) == [], "use elementwise sums (cubebake.cubemap.luminance) instead of BLAS"
