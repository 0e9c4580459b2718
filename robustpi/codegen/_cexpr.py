"""A small C expression emitter for the nonlinearities of :mod:`robustpi.nonlinearities`.

Each sigmoid of the package has one C form of alpha and alpha' below,
written from its definition there; gamma (4), its derivative and the
saturation S_M are emitted from the same formulas as
:func:`~robustpi.nonlinearities.gamma_value`,
:func:`~robustpi.nonlinearities.gamma_derivative` and
:func:`~robustpi.nonlinearities.sat` (same operations, same order, so the C
values agree with numpy's to rounding). :class:`CMath` maps the math
functions and literals to ``double`` or ``float``.

Expressions are written in a tiny common syntax, ``P.key`` for a param and
plain names for locals, so that :func:`py_eval` can evaluate the very same
string with numpy: the export checks every emitted expression against the
Python block before it writes any file.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np

from ..nonlinearities import ALGEBRAIC, ARCTAN, TANH, Sigmoid

__all__ = ["CMath", "KAPPA_FORMS", "SIGMOIDS", "sigmoid_forms", "to_c", "py_eval",
           "helper_functions", "used_helpers"]

SIGMOIDS: dict[int, tuple[str, str, str]] = {
    id(ARCTAN): ("arctan", "atan(x)", "1.0 / (1.0 + x * x)"),
    id(TANH): ("tanh", "tanh(x)", "4.0 * exp(-2.0 * fabs(x)) / "
               "((1.0 + exp(-2.0 * fabs(x))) * (1.0 + exp(-2.0 * fabs(x))))"),
    id(ALGEBRAIC): ("algebraic", "x / sqrt(1.0 + x * x)",
                    "1.0 / ((1.0 + x * x) * sqrt(1.0 + x * x))"),
}
"""alpha(x) and alpha'(x) of each sigmoid, in the common syntax."""

_FUNCS = ("atan", "tanh", "exp", "sqrt", "pow", "fabs", "hypot")

_PY = {"atan": np.arctan, "tanh": np.tanh, "exp": np.exp, "sqrt": np.sqrt, "pow": np.power,
       "fabs": np.abs, "hypot": np.hypot}


@dataclass(frozen=True)
class CMath:
    """The C scalar type: ``real`` is "double" or "float"."""

    real: str = "double"

    def __post_init__(self) -> None:
        if self.real not in ("double", "float"):
            raise ValueError(f"parameter 'real' must be 'double' or 'float', got {self.real!r}")

    @property
    def suffix(self) -> str:
        """The suffix of math functions and literals ("" or "f")."""
        return "" if self.real == "double" else "f"

    def literal(self, value: float) -> str:
        """A C literal that round-trips ``value``."""
        text = repr(float(value))
        if text in ("inf", "-inf", "nan"):
            raise ValueError(f"cannot write the non-finite constant {value} to C")
        if self.real == "float" and abs(float(value)) > float(np.finfo(np.float32).max):
            raise ValueError(f"cannot write the constant {value!r} as a float: it exceeds FLT_MAX; "
                             f"export with real='double'")
        if "." not in text and "e" not in text:
            text += ".0"
        return text + self.suffix

    @property
    def eps(self) -> str:
        """4*machine epsilon of the type, the convergence tolerance."""
        return self.literal(4 * float(np.finfo(np.float64 if self.real == "double"
                                                else np.float32).eps))


_NUM = re.compile(r"(?<![\w.])(\d+\.\d*(?:[eE][-+]?\d+)?)(?![\w.])")


def to_c(expr: str, m: CMath) -> str:
    """The common-syntax ``expr`` as C: ``P.key`` -> ``p->key``, typed functions/literals."""
    out = re.sub(r"\bP\.(\w+)", r"p->\1", expr)
    if m.suffix:
        out = re.sub(r"\b(" + "|".join(_FUNCS) + r")\(", lambda g: g.group(1) + "f(", out)
        out = _NUM.sub(lambda g: g.group(1) + "f", out)
    return out


def py_eval(expr: str, params: dict[str, Any], local: dict[str, Any]) -> Any:
    """Evaluate a common-syntax expression with numpy (the export's self-check)."""
    env = dict(_PY) | dict(local) | {"P": SimpleNamespace(**params)}
    return eval(expr, {"__builtins__": {}}, env)  # noqa: S307 - our own generated strings


def sigmoid_forms(alpha: Sigmoid) -> tuple[str, str]:
    """(alpha(x), alpha'(x)) in the common syntax; ValueError for a sigmoid without a C form."""
    try:
        return SIGMOIDS[id(alpha)][1:]
    except KeyError:
        raise ValueError(
            f"cannot export the sigmoid {alpha!r} to C: only ARCTAN, TANH and ALGEBRAIC have "
            f"a C form"
        ) from None


KAPPA_FORMS = (0.5, 1.0)
"""Exponents kappa of (4) compiled in (sqrt, identity) instead of a pow call: with one of these
the C has no ``kappa`` param and calls no ``pow``."""


def helper_functions(name: str, alpha: Sigmoid | None, m: CMath,
                     kappa: float | None = None) -> dict[str, str]:
    """The static C helper functions by name, for :func:`used_helpers` to pick from.

    sign, S_M, and for a sigmoid alpha, alpha', gamma (4), gamma' and
    P(s) = S_M1[gamma(L*s)]. :func:`used_helpers` keeps the ones a body calls.

    ``kappa`` in :data:`KAPPA_FORMS` is compiled in: beta(x)^(1/2) is ``sqrt`` (numpy's
    ``base ** 0.5`` is its sqrt too) and beta^1 the base itself; any other value (or None) reads
    ``p->kappa`` and calls ``pow``."""
    r = f"{name}_real"
    out = {
        f"{name}_sign": f"static {r} {name}_sign({r} x) {{ return ({r})((x > 0) - (x < 0)); }}\n",
        f"{name}_sat": f"""
/* S_M[x], the linear saturation */
static {r} {name}_sat({r} x, {r} M)
{{
    return x < -M ? -M : (x > M ? M : x);
}}
""",
    }
    if alpha is None:
        return out
    a, da = (to_c(e, m) for e in sigmoid_forms(alpha))
    pw, one, two = f"pow{m.suffix}", m.literal(1.0), m.literal(2.0)
    sq = f"sqrt{m.suffix}"
    # beta^kappa and kappa*beta^(kappa - 1) of gamma and gamma', in the order of
    # robustpi.nonlinearities.gamma_value and gamma_derivative
    if kappa == 0.5:
        beta, dbeta = f"{sq}(base)", f"{m.literal(0.5)} * ({one} / {sq}(base))"
    elif kappa == 1.0:
        beta, dbeta = "base", one
    else:
        beta, dbeta = f"{pw}(base, p->kappa)", f"p->kappa * {pw}(base, p->kappa - {one})"
    out |= {
        f"{name}_alpha": f"\nstatic {r} {name}_alpha({r} x) {{ return {a}; }}\n",
        f"{name}_dalpha": f"\nstatic {r} {name}_dalpha({r} x) {{ return {da}; }}\n",
        f"{name}_gamma": f"""
/* gamma(x) = alpha(x)*(beta0 + beta1*x^2)^kappa, eq. (4) */
static {r} {name}_gamma({r} x, const {name}_params *p)
{{
    const {r} base = p->beta0 + p->beta1 * x * x;
    return {name}_alpha(x) * {beta};
}}
""",
        f"{name}_dgamma": f"""
static {r} {name}_dgamma({r} x, const {name}_params *p)
{{
    const {r} base = p->beta0 + p->beta1 * x * x;
    return {name}_dalpha(x) * {beta}
        + {name}_alpha(x) * {dbeta} * {two} * p->beta1 * x;
}}
""",
        f"{name}_prop": f"""
/* P(s) = S_M1[gamma(L*s)], robustpi.laws.proportional_term */
static {r} {name}_prop({r} s, const {name}_params *p)
{{
    return {name}_sat({name}_gamma(p->L * s, p), p->M1);
}}
""",
    }
    return out


def used_helpers(helpers: dict[str, str], code: str) -> str:
    """The helpers ``code`` calls, directly or through other helpers, in definition order."""
    used: set[str] = set()
    frontier = code
    while True:
        new = {h for h in helpers if h not in used and re.search(rf"\b{h}\(", frontier)}
        if not new:
            break
        used |= new
        frontier = "".join(helpers[h] for h in new)
    return "".join(src for h, src in helpers.items() if h in used)
