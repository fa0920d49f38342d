"""No file in flock/ is too big to find one's way in, and no function too long to read at once.

The numba kernels are exempt from the function limit: a kernel's body is the loop over worlds and
members that numba compiles as one function (a call out of it per member would cost what the kernel
saves), so its length is its loop body.
"""

from __future__ import annotations

import ast
from pathlib import Path

from support.paths import ROOT

MAX_FILE_LINES = 500
MAX_FUNCTION_LINES = 80


def _is_kernel(node: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    for d in node.decorator_list:
        target = d.func if isinstance(d, ast.Call) else d
        name = target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", "")
        if name in ("njit", "jit", "vectorize", "guvectorize"):
            return True
    return False


def oversized(package: Path) -> list[str]:
    """Every file over :data:`MAX_FILE_LINES` and function over :data:`MAX_FUNCTION_LINES` under ``package``."""
    found = []
    for path in sorted(package.rglob("*.py")):
        text = path.read_text()
        rel = path.relative_to(package.parent)
        if (n := len(text.splitlines())) > MAX_FILE_LINES:
            found.append(f"{rel}: {n} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not _is_kernel(node):
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    found.append(f"{rel}:{node.lineno}: {node.name} is {length} lines")
    return found


def test_no_big_file_or_long_function_in_flock() -> None:
    found = oversized(ROOT / "flock")
    assert not found, "\n".join(found)


def test_the_check_sees_a_long_function_and_a_big_file(tmp_path: Path) -> None:
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES))
    (pkg / "long.py").write_text(f"def long():\n{body}\n")
    (pkg / "big.py").write_text("\n".join(f"y{i} = {i}" for i in range(MAX_FILE_LINES + 1)) + "\n")
    (pkg / "kernel.py").write_text(f"from numba import njit\n\n\n@njit(cache=True)\ndef kernel():\n{body}\n")
    assert oversized(pkg) == ["pkg/big.py: 501 lines", "pkg/long.py:1: long is 81 lines"]
