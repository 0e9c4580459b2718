"""House rules of the package's code that no linter checks: the length of a function.

A function of robustpi/ has at most :data:`MAX_LINES` lines of code: the lines from its
``def`` to its end that are neither blank nor only a comment, its docstring excluded (nested
functions count in the function that holds them). The few exceptions are listed in
:data:`EXCEPTIONS`, each with its reason.
"""

from __future__ import annotations

import ast
from functools import lru_cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "robustpi"

MAX_LINES = 120
"""Lines of code per function, docstring, blank lines and comments excluded."""

EXCEPTIONS = {
    "robustpi/ensemble/_sample_bdf.py::_finish": (
        "a numba-compiled kernel: one pass over the samples that ends each one's BDF step "
        "as scipy's BdfSolver does, statement for statement; split, the per-sample state "
        "would travel through a dozen more compiled calls per round"
    ),
    "robustpi/ensemble/_tape.py::_chunk": (
        "a numba-compiled interpreter: one branch per frequent instruction; split, every "
        "instruction pays a compiled call with the arrays as arguments (the loads and stores "
        "apart: a pendulum call 1.7 -> 5.2 us, even inlined)"
    ),
}
"""``path::name`` -> why the function may be longer than :data:`MAX_LINES`."""


def _docstring_lines(node: ast.AST) -> range:
    body = getattr(node, "body", [])
    first = body[0] if body else None
    if (isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
            and isinstance(first.value.value, str)):
        return range(first.lineno, first.end_lineno + 1)
    return range(0)


def code_lines(source: str) -> dict[str, int]:
    """Lines of code of every function and method of ``source``, by qualified name."""
    lines = source.splitlines()
    counts: dict[str, int] = {}

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = prefix + child.name
                doc = _docstring_lines(child)
                counts[name] = sum(
                    1 for number in range(child.lineno, child.end_lineno + 1)
                    if number not in doc
                    and (text := lines[number - 1].strip()) and not text.startswith("#")
                )
                visit(child, name + ".")
            elif isinstance(child, ast.ClassDef):
                visit(child, prefix + child.name + ".")
            else:
                visit(child, prefix)

    visit(ast.parse(source), "")
    return counts


@lru_cache(maxsize=1)
def _package_counts() -> dict[str, int]:
    """``path::name`` -> lines of code, for every function of the package (read once)."""
    counts = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        for name, n in code_lines(path.read_text(encoding="utf-8")).items():
            counts[f"{rel}::{name}"] = n
    return counts


def test_the_line_count_skips_docstring_blank_lines_and_comments():
    source = '''
def f(x):
    """Doc.

    More doc.
    """
    # a comment

    y = x + 1
    return y


class C:
    def m(self):
        def inner():
            return 1
        return inner()
'''
    assert code_lines(source) == {"f": 3, "C.m": 4, "C.m.inner": 2}


def test_no_function_is_longer_than_the_limit():
    long = {name: n for name, n in _package_counts().items()
            if n > MAX_LINES and name not in EXCEPTIONS}
    assert not long, (f"functions over {MAX_LINES} lines of code (split them into named "
                      f"steps, or list them in EXCEPTIONS with the reason): {long}")


@pytest.mark.parametrize("name", sorted(EXCEPTIONS))
def test_every_exception_names_a_function_of_the_package(name):
    assert name in _package_counts(), f"{name} is listed in EXCEPTIONS but does not exist"
