"""C expressions written from a trace of the package's numpy functions.

The formulas the C export needs (the controlled variable s, the feedforward, the path gains,
the laws, S_M, gamma (4) and gamma', the saturated shaped error P(s) = S_M1[gamma(L*s)]) are
defined once, as the numpy functions the Python blocks call. Each is called once on symbolic values
(:mod:`robustpi.ensemble._trace`), which records what it computes as a DAG of ufuncs;
:func:`emit` writes that DAG as straight-line C, one operation per node in numpy's order and
grouping (so the double C agrees with numpy to rounding), a ``const`` local for every node
used more than once (so the C is not exponential in the depth of the formula).

What C cannot do the way numpy does is refused (:class:`ValueError` naming the operation).
The C forms of the operations that are not one C99 function:

* ``np.maximum``/``np.minimum`` are conditionals that propagate a NaN as numpy does;
* ``np.sign`` is ``NAME_sign`` (+1, -1, or the argument itself: 0 or NaN);
* ``x ** c`` with a constant c = k/2, |c| <= 4, is written with products and one ``sqrt``
  (numpy's own ``x ** 0.5`` is its sqrt, ``x ** 2`` its square; the others are within 2 ulp
  of ``pow``), any other exponent calls ``pow``;
* ``x * 1.0`` and ``x ** 0.0`` fold (exact for every x), as does ``0.0 + y`` where y cannot
  be -0 (a square, an absolute value).

:class:`CMath` maps the functions and literals to ``double`` or ``float``.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..ensemble._trace import Graph, Node, TraceError, as_elements
from ..laws import proportional_term
from ..nonlinearities import Sigmoid, _saturate, gamma_derivative, gamma_value

__all__ = ["C_KEYWORDS", "CMath", "CText", "KAPPA_FORMS", "Traced", "trace", "emit", "evaluate",
           "helper_functions", "used_helpers"]


C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if "
    "inline int long register restrict return short signed sizeof static struct switch "
    "typedef union unsigned void volatile while".split()
)
"""The C99 keywords: no name the export writes (NAME, a params field) may be one."""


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

    def fn(self, name: str) -> str:
        """The math.h function ``name`` of this type (``sqrt`` -> ``sqrtf``)."""
        return name + self.suffix

    @property
    def eps(self) -> str:
        """4*machine epsilon of the type, the convergence tolerance."""
        return self.literal(4 * float(np.finfo(np.float64 if self.real == "double"
                                                else np.float32).eps))


# ---------------------------------------------------------------------------- tracing

@dataclass(frozen=True)
class Traced:
    """Functions traced into one graph: ``roots`` maps each output to a node or a float."""

    graph: Graph
    roots: dict[str, Any]


def _innermost(tb: Any) -> str:
    """``name (file:line)`` of the innermost frame of ``tb`` outside the tracer, this module
    and numpy: the function whose operation could not be traced."""
    where = ""
    while tb is not None:
        code = tb.tb_frame.f_code
        if not re.search(r"(ensemble[/\\]_trace\.py|codegen[/\\]_cexpr\.py|[/\\]numpy[/\\])",
                         code.co_filename):
            name = getattr(code, "co_qualname", code.co_name)
            where = f"{name} ({code.co_filename.rsplit('/', 1)[-1]}:{tb.tb_lineno})"
        tb = tb.tb_next
    return where


def trace(graph: Graph, what: str, fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)`` on the symbolic values of ``graph``: its result as a node or a float.

    Raises
    ------
    ValueError
        If the call does not trace (a Python branch on a value, ``float()``, Python math, an
        operation the tracer does not record) or does not give one real number: the message
        names ``what``, the function where it stopped and the tracer's reason.
    """
    try:
        with np.errstate(all="ignore"):
            result = fn(*args)
        (value,) = as_elements(result, 1)
    except Exception as err:  # noqa: BLE001 - any failure of the symbolic call refuses it
        reason = str(err) if isinstance(err, TraceError) else f"{type(err).__name__}: {err}"
        at = _innermost(err.__traceback__)
        raise ValueError(f"cannot export this block to C: {what} does not trace to numpy "
                         f"operations{f' in {at}' if at else ''}: {reason}") from None
    if isinstance(value, Node) and value.kind != "f":
        raise ValueError(f"cannot export this block to C: {what} gives a boolean, not a number")
    return value


# ---------------------------------------------------------------------------- emitting C

_ATOM, _UNARY, _MUL, _ADD, _CMP, _EQ, _AND, _OR, _COND = 100, 90, 80, 70, 60, 55, 40, 35, 20

_FUNCS = {
    "absolute": "fabs", "sqrt": "sqrt", "exp": "exp", "expm1": "expm1", "exp2": "exp2",
    "log": "log", "log1p": "log1p", "log2": "log2", "log10": "log10", "sin": "sin",
    "cos": "cos", "tan": "tan", "arcsin": "asin", "arccos": "acos", "arctan": "atan",
    "sinh": "sinh", "cosh": "cosh", "tanh": "tanh", "arcsinh": "asinh", "arccosh": "acosh",
    "arctanh": "atanh", "floor": "floor", "ceil": "ceil", "trunc": "trunc", "rint": "rint",
    "cbrt": "cbrt", "hypot": "hypot", "arctan2": "atan2", "copysign": "copysign",
    "fmod": "fmod", "fmax": "fmax", "fmin": "fmin", "float_power": "pow",
}
"""numpy ufuncs that are one math.h function (of the same IEEE semantics)."""

_INFIX = {"add": ("+", _ADD), "subtract": ("-", _ADD), "multiply": ("*", _MUL),
          "true_divide": ("/", _MUL), "less": ("<", _CMP), "less_equal": ("<=", _CMP),
          "greater": (">", _CMP), "greater_equal": (">=", _CMP), "equal": ("==", _EQ),
          "not_equal": ("!=", _EQ), "logical_and": ("&&", _AND), "bitwise_and": ("&&", _AND),
          "logical_or": ("||", _OR), "bitwise_or": ("||", _OR),
          "logical_xor": ("!=", _EQ), "bitwise_xor": ("!=", _EQ)}
_PREDICATES = {"isnan": "isnan", "isfinite": "isfinite", "isinf": "isinf"}


def _paren(text: str, prec: int, need: int) -> str:
    return f"({text})" if prec < need else text


class CText(str):
    """A C expression that knows the precedence of its outermost operator."""

    prec: int

    def __new__(cls, text: str, prec: int) -> CText:
        out = super().__new__(cls, text)
        out.prec = prec
        return out

    def operand(self) -> str:
        """The expression as an operand of any operator (parenthesised unless an atom)."""
        return _paren(self, self.prec, _ATOM)


def _const(v: Any) -> float | None:
    return None if isinstance(v, Node) else float(v)


def _half_power(c: float | None) -> int | None:
    """2c for a constant exponent c = k/2 with |c| <= 4 written without pow, else None."""
    if c is None or not (abs(c) <= 4 and float(2 * c).is_integer()):
        return None
    return int(2 * c)


def _never_minus_zero(v: Any) -> bool:
    return isinstance(v, Node) and (v.op in ("absolute", "hypot", "exp") or (
        v.op == "multiply" and v.args[0] is v.args[1]))


def _nan_free(v: Any) -> bool:
    """A finite constant or a checked param (NAME_check_params): never NaN."""
    if not isinstance(v, Node):
        return bool(np.isfinite(v))
    return (v.op == "leaf" and v.args[0][0] == "p") or (
        v.op in ("negative", "absolute") and _nan_free(v.args[0]))


def _fold(v: Any, memo: dict[int, Any]) -> Any:
    """What an exact identity reduces ``v`` to (x*1, x**0, x**1, 0 + y), or ``v`` itself."""
    if not isinstance(v, Node):
        return v
    hit = memo.get(v.id, memo)
    if hit is not memo:
        return hit
    out: Any = v
    if v.op in ("multiply", "add", "power"):
        a, b = (_fold(x, memo) for x in v.args)
        if v.op == "multiply" and _const(b) == 1.0:
            out = a
        elif v.op == "multiply" and _const(a) == 1.0:
            out = b
        elif v.op == "power" and _const(b) == 0.0:
            out = 1.0
        elif v.op == "power" and _const(b) == 1.0:
            out = a
        elif v.op == "add" and _const(a) == 0.0 and _never_minus_zero(b):
            out = b
        elif v.op == "add" and _const(b) == 0.0 and _never_minus_zero(a):
            out = a
    memo[v.id] = out
    return out


def _operands(node: Node, memo: dict[int, Any]) -> list[tuple[Any, int]]:
    """(operand, how often the C form of ``node`` writes it) for each (folded) operand."""
    op = node.op
    if op == "leaf":
        return []
    a = [_fold(x, memo) for x in node.args]
    if op == "power":
        k = _half_power(_const(a[1]))
        if k is not None:
            return [(a[0], max(1, abs(k) // 2 + (abs(k) % 2)))]
    if op in ("maximum", "minimum"):
        if _nan_free(a[1]) or _nan_free(a[0]):
            return [(a[0], 2), (a[1], 2)]
        return [(a[0], 3), (a[1], 2)]
    if op == "square":
        return [(a[0], 2)]
    return [(v, 1) for v in a]


class _Writer:
    """Renders the nodes of one graph as C; a node written more than once becomes a local."""

    def __init__(self, m: CMath, leaves: Callable[[Any], str], helper: str,
                 prefix: str, calls: dict[int, str]) -> None:
        self.m, self.leaves, self.helper, self.prefix = m, leaves, helper, prefix
        self.calls = calls
        self.done: dict[int, tuple[str, int]] = {}
        self.memo: dict[int, Any] = {}
        self.lets: list[tuple[str, str, str, bool]] = []

    def text(self, v: Any) -> tuple[str, int]:
        if not isinstance(v, Node):
            lit = self.m.literal(v)
            return lit, _UNARY if lit.startswith("-") else _ATOM
        return self.done[v.id]

    def write(self, node: Node, uses: int, late: bool) -> None:
        expr = self._render(node)
        if uses > 1 and node.op != "leaf":
            name = f"{self.prefix}{len(self.lets) + 1}"
            kind = "int" if node.kind == "b" else "real"
            self.lets.append((kind, name, expr[0], late))
            expr = (name, _ATOM)
        self.done[node.id] = expr

    def _render(self, node: Node) -> tuple[str, int]:
        m, op = self.m, node.op
        if node.id in self.calls:
            return self.calls[node.id], _ATOM
        if op == "leaf":
            return self.leaves(node.args[0]), _ATOM
        args = [_fold(a, self.memo) for a in node.args]
        t = [self.text(a) for a in args]
        if op in _INFIX:
            sym, prec = _INFIX[op]
            left = _paren(t[0][0], t[0][1], prec)
            right = _paren(t[1][0], t[1][1], prec + 1)
            # && within || and a comparison within == or != in parentheses (-Wparentheses)
            clash = {_OR: _AND, _EQ: _CMP}.get(prec)
            left = f"({left})" if t[0][1] == clash else left
            right = f"({right})" if t[1][1] == clash else right
            return f"{left} {sym} {right}", prec
        if op == "negative":
            inner = _paren(t[0][0], t[0][1], _ATOM if t[0][0].startswith("-") else _UNARY)
            return f"-{inner}", _UNARY
        if op == "positive":
            return t[0]
        if op == "logical_not" or op == "invert":
            return f"!{_paren(t[0][0], t[0][1], _UNARY)}", _UNARY
        if op == "float":
            return f"({m.real}){_paren(t[0][0], t[0][1], _ATOM)}", _UNARY
        if op in _FUNCS:
            return f"{m.fn(_FUNCS[op])}({', '.join(x for x, _ in t)})", _ATOM
        if op in _PREDICATES:
            return f"{_PREDICATES[op]}({t[0][0]})", _ATOM
        if op == "signbit":
            return f"(signbit({t[0][0]}) != 0)", _ATOM
        if op == "sign":
            return f"{self.helper}_sign({t[0][0]})", _ATOM
        if op == "square":
            x = _paren(t[0][0], t[0][1], _MUL + 1)
            return f"{x} * {x}", _MUL
        if op == "reciprocal":
            return f"{m.literal(1.0)} / {_paren(t[0][0], t[0][1], _MUL + 1)}", _MUL
        if op == "where":
            c, a, b = t
            return (f"{_paren(c[0], c[1], _COND + 1)} ? {_paren(a[0], a[1], _COND + 1)} : "
                    f"{_paren(b[0], b[1], _COND)}", _COND)
        if op in ("maximum", "minimum"):
            return self._extremum(op, args, t)
        if op == "power":
            return self._power(args, t)
        raise ValueError(f"cannot export this block to C: np.{op} has no C form")

    def _extremum(self, op: str, args: list[Any], t: list[tuple[str, int]]) -> tuple[str, int]:
        """np.maximum/np.minimum: the larger/smaller, NaN where an operand is NaN."""
        cmp = "<" if op == "maximum" else ">"
        a, b = (_paren(x, p, _CMP + 1) for x, p in t)
        if _nan_free(args[1]):  # a NaN a fails the test and is kept
            return f"{a} {cmp} {b} ? {b} : {a}", _COND
        if _nan_free(args[0]):
            return f"{b} {cmp} {a} ? {a} : {b}", _COND
        keep = ">=" if op == "maximum" else "<="
        return f"{a} != {a} || {a} {keep} {b} ? {a} : {b}", _COND

    def _power(self, args: list[Any], t: list[tuple[str, int]]) -> tuple[str, int]:
        k = _half_power(_const(args[1]))
        if k is None:
            return f"{self.m.fn('pow')}({t[0][0]}, {t[1][0]})", _ATOM
        x = _paren(t[0][0], t[0][1], _MUL + 1)
        factors = [x] * (abs(k) // 2) + ([f"{self.m.fn('sqrt')}({t[0][0]})"] if k % 2 else [])
        prod = " * ".join(factors) if factors else self.m.literal(1.0)
        if k >= 0:
            return prod, _MUL if len(factors) > 1 else _ATOM
        den = _paren(prod, _MUL if len(factors) > 1 else _ATOM, _MUL + 1)
        return f"{self.m.literal(1.0)} / {den}", _MUL


def emit(traced: Traced, m: CMath, leaves: Callable[[Any], str], helper: str,
         prefix: str = "t", late: Callable[[Any], bool] | None = None,
         calls: Mapping[int, str] | None = None,
         ) -> tuple[list[tuple[str, str, str, bool]], dict[str, CText]]:
    """The C of ``traced``: (locals, outputs).

    Parameters
    ----------
    traced : Traced
        The graph and its outputs.
    m : CMath
        The C type.
    leaves : callable
        The C name of a leaf (``Graph.leaf``'s name, e.g. ``("p", "kp")`` -> ``p->kp``).
    helper : str
        The prefix of the helper functions (``NAME_sign``).
    prefix : str, default "t"
        The prefix of the locals (``t1``, ``t2``, ...).
    late : callable, optional
        ``late(name)``: whether a leaf is declared later than the others by the caller; a
        local that depends on one is marked late.
    calls : mapping, optional
        C text (a helper call) by node id, written instead of the node's operations.

    Returns
    -------
    (list of (kind, name, expr, late), dict of str to CText)
        The locals in order (kind "real" or "int"; each uses only earlier ones and leaves, and
        an early one only early ones) and the C expression of each output.

    Raises
    ------
    ValueError
        If an operation has no C form, or a constant is not finite (or exceeds FLT_MAX for
        ``float``).
    """
    w = _Writer(m, leaves, helper, prefix, dict(calls or {}))
    roots = {k: _fold(v, w.memo) for k, v in traced.roots.items()}
    uses: dict[int, int] = {}
    live: dict[int, Node] = {}
    stack = [v for v in roots.values() if isinstance(v, Node)]
    for v in stack:
        uses[v.id] = uses.get(v.id, 0) + 1
    while stack:
        node = stack.pop()
        if node.id in live:
            continue
        live[node.id] = node
        if node.id in w.calls:
            continue
        for a, n in _operands(node, w.memo):
            if isinstance(a, Node):
                uses[a.id] = uses.get(a.id, 0) + n
                stack.append(a)
    is_late: dict[int, bool] = {}
    for i in sorted(live):
        node = live[i]
        if i in w.calls:  # its operands are not written: look through them to the leaves
            is_late[i] = late is not None and any(
                late(v.args[0]) for v in _subgraph(node) if v.op == "leaf")
        elif node.op == "leaf":
            is_late[i] = late is not None and late(node.args[0])
        else:
            is_late[i] = any(is_late.get(a.id, False) for a, _ in _operands(node, w.memo)
                             if isinstance(a, Node))
        try:
            w.write(node, uses[i], is_late[i])
        except ValueError as err:
            users = [k for k, v in roots.items() if isinstance(v, Node) and _reaches(v, node)]
            raise ValueError(f"{err} (in {', '.join(users)})") from None
    return w.lets, {k: CText(*w.text(v)) for k, v in roots.items()}


def _subgraph(root: Node) -> list[Node]:
    """``root`` and its operands, recursively (each once)."""
    seen: dict[int, Node] = {}
    stack = [root]
    while stack:
        v = stack.pop()
        if v.id not in seen:
            seen[v.id] = v
            stack.extend(a for a in v.args if isinstance(a, Node))
    return list(seen.values())


def _reaches(root: Node, node: Node) -> bool:
    """Whether ``node`` is ``root`` or one of its operands, recursively."""
    return any(v is node for v in _subgraph(root))


def evaluate(traced: Traced, values: Mapping[Any, Any]) -> dict[str, Any]:
    """The outputs of ``traced`` computed by numpy (``values`` by leaf name), node by node."""
    nodes = traced.graph.nodes
    val: dict[int, Any] = {}

    def arg(a: Any) -> Any:
        return val[a.id] if isinstance(a, Node) else a

    with np.errstate(all="ignore"):
        for node in nodes:
            a = [arg(x) for x in node.args] if node.op != "leaf" else []
            if node.op == "leaf":
                val[node.id] = np.asarray(values[node.args[0]], dtype=float)
            elif node.op == "where":
                val[node.id] = np.where(*a)
            elif node.op == "float":
                val[node.id] = np.asarray(a[0], dtype=float)
            else:
                val[node.id] = getattr(np, node.op)(*a)
    return {k: arg(v) for k, v in traced.roots.items()}


# ---------------------------------------------------------------------------- the helpers

KAPPA_FORMS = (0.5, 1.0)
"""Exponents kappa of (4) compiled in: with one of these the C has no ``kappa`` param and its
gamma calls no ``pow`` (beta^(1/2) is a sqrt, beta^1 the base itself)."""

_GAMMA_KEYS = ("L", "M1", "beta0", "beta1", "kappa")


def _helper_c(name: str, m: CMath, key: str, traced: Traced, args: str, comment: str) -> str:
    """The static C function ``NAME_key(args)`` returning the output ``key`` of ``traced``."""
    r = f"{name}_real"

    def leaf(key: Any) -> str:  # ("p", "M") is the argument M of NAME_sat, a checked param
        return key[0] if len(key) == 1 else key[1] if key == ("p", "M") else f"p->{key[1]}"

    lets, out = emit(traced, m, leaf, name)
    body = "".join(f"    const {r if k == 'real' else 'int'} {v} = {e};\n" for k, v, e, _ in lets)
    return f"""
/* {comment} */
static {r} {name}_{key}({args})
{{
{body}    return {out[key]};
}}
"""


def _traced_helpers(alpha: Sigmoid | None, kappa: float | None) -> dict[str, Traced | ValueError]:
    """S_M, and for a sigmoid gamma (4), gamma' and P(s), traced from their definitions (or
    the ValueError that refuses one)."""
    g = Graph()
    out = {"sat": Traced(g, {"sat": trace(g, "S_M", _saturate, g.leaf(("x",)),
                                          g.leaf(("p", "M")))})}
    if alpha is None:
        return out
    for key, fn in (("gamma", gamma_value), ("dgamma", gamma_derivative), ("prop", None)):
        g = Graph()
        p = {k: kappa if k == "kappa" and kappa is not None else g.leaf(("p", k))
             for k in _GAMMA_KEYS}
        try:
            if fn is None:
                value = trace(g, f"P(s) = S_M1[gamma(L*s)] with {alpha!r}", proportional_term,
                              g.leaf(("s",)), p, alpha)
            else:
                value = trace(g, f"{fn.__name__} of {alpha!r}", fn, alpha, g.leaf(("x",)),
                              p["beta0"], p["beta1"], p["kappa"])
        except ValueError as err:
            out[key] = err
            continue
        out[key] = Traced(g, {key: value})
    return out


def helper_functions(name: str, alpha: Sigmoid | None, m: CMath,
                     kappa: float | None = None) -> dict[str, str | ValueError]:
    """The static C helper functions by name, for :func:`used_helpers` to pick from.

    ``NAME_sign`` (the C form of ``np.sign``), ``NAME_sat`` (S_M, traced from the definition
    :func:`robustpi.sat` and the blocks use) and, for a sigmoid ``alpha``, ``NAME_gamma``
    (4), ``NAME_dgamma`` (traced from :func:`~robustpi.nonlinearities.gamma_value` and
    :func:`~robustpi.nonlinearities.gamma_derivative`, so from ``alpha``'s own functions) and
    ``NAME_prop``, P(s) = S_M1[gamma(L*s)] (:func:`robustpi.laws.proportional_term`).
    ``kappa`` in :data:`KAPPA_FORMS` is compiled in; any other value (or None) reads
    ``p->kappa``.

    A helper that does not trace (``alpha``'s functions use Python math, say) is the
    ValueError that refuses it, raised by :func:`used_helpers` if the step calls it.
    """
    r = f"{name}_real"
    zero, one = m.literal(0.0), m.literal(1.0)
    out = {f"{name}_sign": f"""
/* np.sign: +1, -1, or x itself (0, or NaN) */
static {r} {name}_sign({r} x) {{ return x > {zero} ? {one} : (x < {zero} ? -{one} : x); }}
"""}
    params = f"const {name}_params *p"
    specs = {"sat": (f"{r} x, {r} M", "S_M[x], the linear saturation (robustpi.sat)"),
             "gamma": (f"{r} x, {params}", "gamma(x) = alpha(x)*(beta0 + beta1*x^2)^kappa, "
                       "eq. (4), robustpi.nonlinearities.gamma_value"),
             "dgamma": (f"{r} x, {params}", "gamma'(x), robustpi.nonlinearities."
                        "gamma_derivative"),
             "prop": (f"{r} s, {params}", "P(s) = S_M1[gamma(L*s)], robustpi.laws."
                      "proportional_term")}
    for key, tr in _traced_helpers(alpha, kappa).items():
        try:
            if isinstance(tr, ValueError):
                raise tr
            out[f"{name}_{key}"] = _helper_c(name, m, key, tr, *specs[key])
        except ValueError as err:  # refused only if the step calls it (used_helpers)
            out[f"{name}_{key}"] = err
    return out


def used_helpers(helpers: dict[str, str | ValueError], code: str) -> str:
    """The helpers ``code`` calls, directly or through other helpers, in definition order.

    Raises
    ------
    ValueError
        If ``code`` calls a helper that was refused (:func:`helper_functions`).
    """
    used: set[str] = set()
    frontier = code
    while True:
        new = {h for h in helpers if h not in used and re.search(rf"\b{h}\(", frontier)}
        if not new:
            break
        for h in new:
            if isinstance(helpers[h], ValueError):
                raise helpers[h]
        used |= new
        frontier = "".join(str(helpers[h]) for h in new)
    return "".join(src for h, src in helpers.items() if h in used)

