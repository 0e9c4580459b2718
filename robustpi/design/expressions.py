"""Arithmetic expressions of specs, in a sandbox with size, depth and range limits.

An expression such as ``"a*sin(t/4) + b*sin(y)"`` is parsed with :mod:`ast`
and accepted only if every node is a number, a known name, one of
``+ - * / ** %``, or a call of a function in :data:`FUNCTIONS` without
keyword arguments. Nothing else gets through: no attributes, subscripts,
lambdas, comprehensions, strings, f-strings or walrus; evaluation sees no
builtins. The limits (:data:`LIMITS`) keep a hostile spec from exhausting the
parser or the machine: the text length, the number of nodes, the nesting
depth and the magnitude of every literal are bounded; integer literals become
floats, so ``9**9**9`` overflows at once instead of computing a huge integer.
Evaluation is numpy's (scalars are numpy floats), so an overflow gives inf,
which the simulation reports as a non-finite derivative, instead of an
exception in the middle of a solver step.
"""

from __future__ import annotations

import ast
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import SpecError

__all__ = ["CONSTANTS", "FUNCTIONS", "LIMITS", "Expression", "compile_expression"]

FUNCTIONS: dict[str, Callable[..., Any]] = {
    "abs": np.abs,
    "sqrt": np.sqrt,
    "exp": np.exp,
    "log": np.log,
    "sin": np.sin,
    "cos": np.cos,
    "tan": np.tan,
    "arctan": np.arctan,
    "atan": np.arctan,
    "arcsin": np.arcsin,
    "arccos": np.arccos,
    "sinh": np.sinh,
    "cosh": np.cosh,
    "tanh": np.tanh,
    "sign": np.sign,
    "minimum": np.minimum,
    "maximum": np.maximum,
}
"""Functions an expression may call (element-wise numpy functions)."""

CONSTANTS: dict[str, float] = {"pi": math.pi, "e": math.e}
"""Named constants an expression may use."""

LIMITS: dict[str, float] = {
    "length": 1000,
    "nodes": 400,
    "depth": 40,
    "literal": 1e12,
}
"""Size limits of an expression: characters, AST nodes, AST depth, and the
largest magnitude of a numeric literal."""

_BINOPS = (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow, ast.Mod)
_UNARY = (ast.UAdd, ast.USub)


@dataclass(frozen=True)
class Expression:
    """A validated arithmetic expression of a spec, e.g. ``"a*sin(t/4)"``.

    Calling it with keyword arguments for its names evaluates it with numpy,
    so it broadcasts over arrays as every block function must. Build it with
    :func:`compile_expression`; it pickles by its text.

    Attributes
    ----------
    text : str
        The expression as written.
    names : frozenset of str
        The names it uses (states, ``t``, parameters).
    allowed : frozenset of str
        The names it was allowed to use.
    key : str
        The spec key it came from (for error messages).

    Examples
    --------
    >>> f = compile_expression("a*cos(t)", {"a", "t"}, "plant.rho")
    >>> float(f(a=2.0, t=0.0))
    2.0
    """

    text: str
    names: frozenset[str]
    allowed: frozenset[str] = field(repr=False)
    key: str = field(repr=False)
    code: Any = field(repr=False, compare=False)

    def __call__(self, **values: Any) -> Any:
        """Evaluate with numpy; floats overflow to inf instead of raising."""
        scope: dict[str, Any] = {"__builtins__": {}}
        scope.update(FUNCTIONS)
        scope.update(CONSTANTS)
        for name, value in values.items():
            scope[name] = np.float64(value) if isinstance(value, (int, float)) else value
        with np.errstate(all="ignore"):
            return eval(self.code, scope)  # noqa: S307 - AST validated in compile_expression

    def __reduce__(self) -> tuple:
        return (compile_expression, (self.text, set(self.allowed), self.key))

    def __str__(self) -> str:
        return self.text


def _depth(tree: ast.AST) -> int:
    """Depth of the AST, iteratively (no recursion to exhaust)."""
    deepest = 0
    stack = [(tree, 1)]
    while stack:
        node, d = stack.pop()
        deepest = max(deepest, d)
        stack.extend((child, d + 1) for child in ast.iter_child_nodes(node))
    return deepest


def _check_node(node: ast.AST, text: str, allowed: set[str], key: str, used: set[str]) -> None:
    if isinstance(node, (ast.Expression, ast.Load)) or isinstance(node, _BINOPS + _UNARY):
        return
    if isinstance(node, ast.BinOp) and isinstance(node.op, _BINOPS):
        return
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, _UNARY):
        return
    if isinstance(node, ast.Constant) and type(node.value) in (int, float):
        value = node.value
        try:
            big = not abs(float(value)) <= LIMITS["literal"]
        except OverflowError:
            big = True
        if big:
            shown = f"{value:.6g}" if isinstance(value, float) else f"{str(value)[:12]}..."
            raise SpecError(key, f"expression {text[:60]!r}: the literal {shown} is out of "
                            f"range (|literal| <= {LIMITS['literal']:g})")
        return
    if isinstance(node, ast.Call):
        if not (isinstance(node.func, ast.Name) and node.func.id in FUNCTIONS):
            raise SpecError(key, f"expression {text[:60]!r} calls an unknown function; "
                            f"allowed: {', '.join(sorted(FUNCTIONS))}")
        if node.keywords:
            raise SpecError(key, f"expression {text[:60]!r}: keyword arguments are not allowed")
        return
    if isinstance(node, ast.Name):
        if node.id in FUNCTIONS:
            return
        if node.id not in allowed and node.id not in CONSTANTS:
            raise SpecError(key, f"expression {text[:60]!r} uses unknown name '{node.id}'; "
                            f"known: {', '.join(sorted(allowed | set(CONSTANTS)))}")
        used.add(node.id)
        return
    raise SpecError(
        key, f"expression {text[:60]!r} uses a construct that is not allowed "
        f"({type(node).__name__}); only numbers, names, + - * / ** % and function calls"
    )


def compile_expression(text: Any, allowed: set[str] | frozenset[str], key: str) -> Expression:
    """Parse ``text`` and accept only arithmetic on ``allowed`` names.

    Parameters
    ----------
    text : str
        The expression.
    allowed : set of str
        Names it may use besides :data:`CONSTANTS` and :data:`FUNCTIONS`.
    key : str
        The spec key it comes from, named by every error.

    Returns
    -------
    Expression

    Raises
    ------
    SpecError
        If ``text`` is not a string, is longer, deeper or bigger than
        :data:`LIMITS` allow, does not parse, or uses an operation, a name,
        a literal or a function outside the whitelist.

    Examples
    --------
    >>> compile_expression("x1**2", {"x1"}, "plant.rho").names
    frozenset({'x1'})
    >>> compile_expression("__import__('os')", set(), "plant.rho")
    Traceback (most recent call last):
    ...
    robustpi.design.errors.SpecError: key 'plant.rho': expression "__import__('os')" calls an unknown function; allowed: abs, arccos, arcsin, arctan, atan, cos, cosh, exp, log, maximum, minimum, sign, sin, sinh, sqrt, tan, tanh
    """  # noqa: E501
    if not isinstance(text, str):
        raise SpecError(key, f"must be an expression string, got {_short(text)}")
    if len(text) > LIMITS["length"]:
        raise SpecError(key, f"expression is {len(text)} characters long; at most "
                        f"{LIMITS['length']:g}")
    if not text.strip():
        raise SpecError(key, "expression is empty")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SyntaxWarning)  # e.g. "1in": the error says it
            tree = ast.parse(text, mode="eval")
    except SyntaxError as err:
        raise SpecError(key, f"cannot parse expression {text[:60]!r}: {err.msg}") from None
    except (RecursionError, MemoryError, ValueError):
        raise SpecError(key, f"expression {text[:60]!r} is nested too deeply to parse") from None
    nodes = list(ast.walk(tree))
    if len(nodes) > LIMITS["nodes"]:
        raise SpecError(key, f"expression has {len(nodes)} syntax nodes; at most "
                        f"{LIMITS['nodes']:g}")
    depth = _depth(tree)
    if depth > LIMITS["depth"]:
        raise SpecError(key, f"expression is nested {depth} levels deep; at most "
                        f"{LIMITS['depth']:g}")
    used: set[str] = set()
    allowed = set(allowed)
    for node in nodes:
        _check_node(node, text, allowed, key, used)
    for node in nodes:
        if isinstance(node, ast.Constant) and type(node.value) is int:
            node.value = float(node.value)
    try:
        code = compile(tree, f"<{key}>", "eval")
    except (RecursionError, MemoryError, ValueError):  # pragma: no cover - depth checked
        raise SpecError(key, f"expression {text[:60]!r} cannot be compiled") from None
    return Expression(text, frozenset(used), frozenset(allowed), key, code)


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
