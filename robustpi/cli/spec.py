"""Design specifications in TOML for ``robustpi design``.

A spec describes the plant (its kind, its perturbation and the ranges of its
uncertain parameters), the bound r_bar on the perturbation, the target
ultimate bound, optional design choices or fixed gains, and how to verify the
design by simulation. Every key is validated; a mistake raises
:class:`SpecError`, whose message names the offending key by its dotted path
(``"plant.params.a"``), and which the command line turns into exit code 2.

An example, for the first-order plant (1) of the paper::

    title = "Example 1 of the paper"

    [plant]
    kind = "first_order"
    rho = "a*sin(t/4) + b*sin(y)"       # rho(y, t), a numpy expression
    y0 = 0.2

    [plant.params]
    a = 0.5                             # a number: known
    b = [0.8, 1.0]                      # [low, high]: uncertain, nominal = midpoint
    # b = {nominal = 1.0, plusminus = 0.1}   (or range = [..], percent = ..)

    [reference]
    kind = "sinusoid"                   # or "none"
    amplitude = 1.0
    omega = 0.5

    [requirements]
    rbar = 1.5                          # bound on |rho|
    ybar = 0.01                         # target ultimate bound (16)

    [design]                            # options of design_first_order
    alpha = "arctan"
    kp = 3.0

    [verify]
    t_final = 20.0
    after = 5.0                         # |e| must stay in the band after this time
    samples = 64                        # random plants besides the corners

For the second-order plant (21), ``kind = "second_order"``, ``rho`` is an
expression in ``x1``, ``x2`` and ``t``, the plant table also holds the input
gain ``b`` (a number or a range, b_low > 0) and ``x10``, ``x20``, a
``[controller]`` table gives ``lam``, ``k_b`` and ``k_a`` of (23)
(sigma = lam*e1 + e2, rho_l = k_b + lam*|e2| + k_a*||x||), ``rbar`` defaults
to 1/b_low of (26), and ``ybar`` is the target bound on sigma; see
examples/specs/pendulum.toml.

For the cascade (30), ``kind = "cascade"``, the plant table holds ``f`` (an
expression in ``x1`` .. ``x4``), ``d1`` and ``d2`` (expressions in ``t``) and
``x10`` .. ``x40``; ``[requirements]`` adds ``kappa``, ``d1_bar`` and
``d2_bar`` (|f| <= kappa*||x||, |d_i| <= d_i_bar), ``rbar`` (default 0.5, the
paper's 1/k) and ``ybar``, the target bound on sigma; see
examples/specs/cascade.toml.

Expressions (``plant.rho``) may use the state names of the plant kind, ``t``,
the names in ``plant.params``, ``pi``, ``e`` and the numpy functions listed in
:data:`FUNCTIONS`; anything else is rejected when the spec is read.
"""

from __future__ import annotations

import ast
import math
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..nonlinearities import ALGEBRAIC, ARCTAN, TANH, Sigmoid
from ..uncertainty import UncertainReal

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "FUNCTIONS",
    "PLANT_KINDS",
    "SIGMOIDS",
    "DesignSpec",
    "Expression",
    "Spec",
    "SpecError",
    "load_spec",
    "parse_spec",
]

SIGMOIDS: dict[str, Sigmoid] = {"arctan": ARCTAN, "tanh": TANH, "algebraic": ALGEBRAIC}
"""Sigmoid names accepted by ``design.alpha``."""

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

PLANT_KINDS: dict[str, tuple[str, ...]] = {
    "first_order": ("y",),
    "second_order": ("x1", "x2"),
    "cascade": ("x1", "x2", "x3", "x4"),
}
"""Plant kinds a spec may name, with the state names their expressions see."""

_BINOPS = (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow, ast.Mod)
_UNARY = (ast.UAdd, ast.USub)


class SpecError(ValueError):
    """A spec is invalid; ``key`` is the dotted path of the offending key."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(f"key '{key}': {message}")
        self.key = key


@dataclass(frozen=True)
class Expression:
    """A validated arithmetic expression of a spec, e.g. ``"a*sin(t/4)"``.

    Calling it with keyword arguments for its names evaluates it with numpy,
    so it broadcasts over arrays as every block function must.
    """

    text: str
    names: frozenset[str]
    code: Any = field(repr=False, compare=False)

    def __call__(self, **values: Any) -> Any:
        scope: dict[str, Any] = {"__builtins__": {}}
        scope.update(FUNCTIONS)
        scope.update(CONSTANTS)
        scope.update(values)
        return eval(self.code, scope)  # noqa: S307 - AST validated in compile_expression


def compile_expression(text: Any, allowed: set[str], key: str) -> Expression:
    """Parse ``text`` and accept only arithmetic on ``allowed`` names.

    Raises
    ------
    SpecError
        If ``text`` is not a string, does not parse, or uses an operation, a
        name or a function outside the whitelist.
    """
    if not isinstance(text, str):
        raise SpecError(key, f"must be an expression string, got {text!r}")
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as err:
        raise SpecError(key, f"cannot parse expression {text!r}: {err.msg}") from None
    used: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Expression, ast.Load)) or isinstance(node, _BINOPS + _UNARY):
            continue
        if isinstance(node, ast.BinOp) and isinstance(node.op, _BINOPS):
            continue
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, _UNARY):
            continue
        if isinstance(node, ast.Constant) and type(node.value) in (int, float):
            continue
        if isinstance(node, ast.Call):
            if not (isinstance(node.func, ast.Name) and node.func.id in FUNCTIONS):
                raise SpecError(
                    key,
                    f"expression {text!r} calls an unknown function; allowed: "
                    f"{', '.join(sorted(FUNCTIONS))}",
                )
            if node.keywords:
                raise SpecError(key, f"expression {text!r}: keyword arguments are not allowed")
            continue
        if isinstance(node, ast.Name):
            if node.id in FUNCTIONS:
                continue
            if node.id not in allowed and node.id not in CONSTANTS:
                raise SpecError(
                    key,
                    f"expression {text!r} uses unknown name '{node.id}'; known: "
                    f"{', '.join(sorted(allowed | set(CONSTANTS)))}",
                )
            used.add(node.id)
            continue
        raise SpecError(
            key, f"expression {text!r} uses a construct that is not allowed "
            f"({type(node).__name__}); only numbers, names, + - * / ** % and function calls"
        )
    # integer literals become floats, so 9**9**9**9 overflows at once instead of
    # computing a huge integer
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and type(node.value) is int:
            node.value = float(node.value)
    return Expression(text, frozenset(used), compile(tree, f"<{key}>", "eval"))


def _trial(expr: Expression, key: str, values: dict[str, Any]) -> None:
    """Evaluate ``expr`` once at a nominal point; a failure is the spec's error."""
    try:
        with np.errstate(divide="raise", invalid="raise", over="raise"):
            out = np.asarray(expr(**values), dtype=float)
    except Exception as err:  # noqa: BLE001 - any failure of the user's expression
        raise SpecError(key, f"expression {expr.text!r} fails at a nominal point "
                        f"{values}: {type(err).__name__}: {err}") from None
    if not np.all(np.isfinite(out)):
        raise SpecError(key, f"expression {expr.text!r} is not finite at a nominal point {values}")


_REQUIRED = object()


class _Table:
    """A TOML table being read: take() keys, then finish() rejects the rest."""

    def __init__(self, data: Any, path: str) -> None:
        if not isinstance(data, Mapping):
            raise SpecError(path, f"must be a table, got {data!r}")
        self.data = dict(data)
        self.path = path
        self.seen: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def has(self, name: str) -> bool:
        return name in self.data

    def raw(self, name: str, default: Any = _REQUIRED) -> Any:
        self.seen.add(name)
        if name not in self.data:
            if default is _REQUIRED:
                raise SpecError(self.key(name), "is required")
            return default
        return self.data[name]

    def string(self, name: str, default: Any = _REQUIRED, choices: Any = None) -> Any:
        value = self.raw(name, default)
        if value is default and default is not _REQUIRED:
            return value
        if not isinstance(value, str):
            raise SpecError(self.key(name), f"must be a string, got {value!r}")
        if choices is not None and value not in choices:
            raise SpecError(
                self.key(name), f"must be one of {', '.join(map(repr, choices))}, got {value!r}"
            )
        return value

    def number(
        self, name: str, default: Any = _REQUIRED, *, positive: bool = False,
        nonnegative: bool = False, integer: bool = False,
    ) -> Any:
        value = self.raw(name, default)
        if value is default and default is not _REQUIRED:
            return value
        return _number(self.key(name), value, positive=positive, nonnegative=nonnegative,
                       integer=integer)

    def table(self, name: str, required: bool = False) -> _Table | None:
        if name not in self.data:
            if required:
                raise SpecError(self.key(name), "table is required")
            self.seen.add(name)
            return None
        return _Table(self.raw(name), self.key(name))

    def finish(self) -> None:
        unknown = [k for k in self.data if k not in self.seen]
        if unknown:
            known = ", ".join(sorted(self.seen)) or "none"
            raise SpecError(self.key(unknown[0]), f"unknown key (known keys here: {known})")


def _number(
    key: str, value: Any, *, positive: bool = False, nonnegative: bool = False,
    integer: bool = False,
) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpecError(key, f"must be a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise SpecError(key, f"must be finite, got {x}")
    if positive and x <= 0:
        raise SpecError(key, f"must be positive, got {x:g}")
    if nonnegative and x < 0:
        raise SpecError(key, f"must be nonnegative, got {x:g}")
    if integer:
        if x != int(x):
            raise SpecError(key, f"must be an integer, got {x:g}")
        return int(x)
    return x


def parse_uncertain(key: str, value: Any) -> float | UncertainReal:
    """A number, ``[low, high]``, or ``{nominal, range|plusminus|percent}``.

    Raises
    ------
    SpecError
        For a bad range (low > high, nominal outside it, wrong length) or a
        non-numeric value.
    """
    if isinstance(value, (list, tuple)):
        if len(value) != 2:
            raise SpecError(key, f"a range must be [low, high], got {value!r}")
        low, high = (_number(f"{key}[{i}]", v) for i, v in enumerate(value))
        if low > high:
            raise SpecError(key, f"bad range [{low:g}, {high:g}]: low > high")
        return UncertainReal((low + high) / 2, range=(low, high), name=key)
    if isinstance(value, Mapping):
        t = _Table(value, key)
        nominal = t.number("nominal")
        options = [n for n in ("range", "plusminus", "percent") if t.has(n)]
        if len(options) != 1:
            raise SpecError(key, "give exactly one of 'range', 'plusminus' or 'percent'")
        which = options[0]
        raw = t.raw(which)
        if which == "range":
            if not isinstance(raw, (list, tuple)) or len(raw) != 2:
                raise SpecError(f"{key}.range", f"must be [low, high], got {raw!r}")
            low, high = (_number(f"{key}.range[{i}]", v) for i, v in enumerate(raw))
            if low > high:
                raise SpecError(f"{key}.range", f"bad range [{low:g}, {high:g}]: low > high")
            if not low <= nominal <= high:
                raise SpecError(
                    f"{key}.range",
                    f"bad range [{low:g}, {high:g}]: does not contain nominal {nominal:g}",
                )
            arg: dict[str, Any] = {"range": (low, high)}
        else:
            dev = _number(f"{key}.{which}", raw, nonnegative=True)
            arg = {which: dev}
        t.finish()
        return UncertainReal(nominal, name=key, **arg)
    return _number(key, value)


@dataclass(frozen=True)
class DesignSpec:
    """Options for the gain design (:func:`robustpi.tuning.design_first_order`)."""

    alpha: Sigmoid = ARCTAN
    beta0: float = 1.0
    beta1: float = 1.0
    kappa: float = 0.5
    kp: float | None = None
    k: float = 1.0 / 3.0
    margin: float = 0.1
    delta: float = 1e-3

    def options(self) -> dict[str, Any]:
        """Keyword arguments of the design function."""
        return {
            "alpha": self.alpha, "beta0": self.beta0, "beta1": self.beta1,
            "kappa": self.kappa, "kp": self.kp, "k": self.k, "margin": self.margin,
            "delta": self.delta,
        }


@dataclass(frozen=True)
class Spec:
    """A validated design specification.

    Attributes
    ----------
    title : str
    kind : str
        Plant kind, a key of :data:`PLANT_KINDS`: ``"first_order"`` (1) or
        ``"second_order"`` (21).
    rho : Expression
        The perturbation rho(state, t; params): rho(y, t) of (1) or
        rho(x1, x2, t) of (21).
    params : dict of str to float or UncertainReal
        The parameters of ``rho`` (uncertain ones become corners/samples).
    initial : dict of str to float
        Initial plant state (e.g. ``{"y": 0.2}``).
    reference : dict or None
        ``{"amplitude", "omega", "phase", "offset"}`` of a sinusoid, or None
        for regulation to 0.
    rbar, ybar : float
        Bound on the perturbation and target ultimate bound of the controlled
        variable: |rho| and e = y - r for the first-order plant; the lumped
        p of (25) (default (26), 1/b_low) and sigma = lam*e1 + e2 for the
        second-order plant.
    design : DesignSpec
    gains : dict or None
        Fixed gains ``kp, kd, L, M1, M2`` to check instead of designing.
    t_final, after : float
        Simulated horizon, and the time after which the band must hold.
    n_points : int
        Output samples of each simulation.
    samples : int
        Random plants drawn from the uncertainty box besides its corners.
    seed : int
    source : Path or None
        The file the spec was read from.
    b : float or UncertainReal or None
        Input gain b of (21) (second-order plant only).
    controller : dict
        ``lam``, ``k_b``, ``k_a`` of the second-order controller (23):
        sigma = lam*e1 + e2, rho_l = k_b + lam*|e2| + k_a*||x||.
    disturbances : dict of str to Expression
        ``d1``, ``d2`` of the cascade (30), expressions in ``t`` (for the
        cascade, ``rho`` is f(x)).
    growth : dict
        ``kappa``, ``d1_bar``, ``d2_bar`` of the cascade: |f| <= kappa*||x||,
        |d_i| <= d_i_bar.
    """

    title: str
    kind: str
    rho: Expression
    params: dict[str, Any]
    initial: dict[str, float]
    reference: dict[str, float] | None
    rbar: float
    ybar: float
    design: DesignSpec
    gains: dict[str, float] | None
    t_final: float
    after: float
    n_points: int
    samples: int
    seed: int
    source: Path | None = None
    b: float | UncertainReal | None = None
    controller: dict[str, float] = field(default_factory=dict)
    disturbances: dict[str, Expression] = field(default_factory=dict)
    growth: dict[str, float] = field(default_factory=dict)


_GAIN_NAMES = ("kp", "kd", "L", "M1", "M2")


def _parse_design(t: _Table | None) -> DesignSpec:
    if t is None:
        return DesignSpec()
    base = DesignSpec()
    alpha = SIGMOIDS[t.string("alpha", "arctan", choices=tuple(SIGMOIDS))]
    spec = DesignSpec(
        alpha=alpha,
        beta0=t.number("beta0", base.beta0, positive=True),
        beta1=t.number("beta1", base.beta1, nonnegative=True),
        kappa=t.number("kappa", base.kappa, positive=True),
        kp=t.number("kp", None, positive=True),
        k=t.number("k", base.k, positive=True),
        margin=t.number("margin", base.margin, positive=True),
        delta=t.number("delta", base.delta, positive=True),
    )
    t.finish()
    return spec


def parse_spec(data: Mapping[str, Any], source: Path | None = None) -> Spec:
    """Validate a spec already read from TOML into a dict.

    Raises
    ------
    SpecError
        Naming the first offending key.
    """
    top = _Table(data, "")
    title = top.string("title", "robustpi design")

    plant = top.table("plant", required=True)
    kind = plant.string("kind", choices=tuple(PLANT_KINDS))
    states = PLANT_KINDS[kind]
    params_t = plant.table("params")
    params: dict[str, Any] = {}
    if params_t is not None:
        for name in list(params_t.data):
            if not name.isidentifier() or name in FUNCTIONS or name in CONSTANTS or name in (
                *states, "t",
            ):
                raise SpecError(params_t.key(name), "is not a valid parameter name "
                                "(an identifier other than a state, t, pi, e or a function)")
            params[name] = parse_uncertain(params_t.key(name), params_t.raw(name))
        params_t.finish()
    disturbances: dict[str, Expression] = {}
    if kind == "cascade":
        rho = compile_expression(plant.raw("f"), {*states, *params}, plant.key("f"))
        disturbances = {d: compile_expression(plant.raw(d), {"t", *params}, plant.key(d))
                        for d in ("d1", "d2")}
    else:
        rho = compile_expression(plant.raw("rho"), {*states, "t", *params}, plant.key("rho"))
    initial = {s: plant.number(f"{s}0", 0.0) for s in states}
    nominal = {k: (v.nominal() if isinstance(v, UncertainReal) else v) for k, v in params.items()}
    point = {s: 0.1 for s in states} | {"t": 0.5} | nominal
    if kind == "cascade":
        _trial(rho, plant.key("f"), {k: v for k, v in point.items() if k in rho.names})
        for d, expr in disturbances.items():
            _trial(expr, plant.key(d), {k: v for k, v in point.items() if k in expr.names})
    else:
        _trial(rho, plant.key("rho"), {k: v for k, v in point.items() if k in rho.names})
    b = None
    if kind == "second_order":
        if "b" in params:
            raise SpecError(params_t.key("b"), "the input gain is plant.b, not a parameter of rho")
        b = parse_uncertain(plant.key("b"), plant.raw("b"))
        b_low = b.low if isinstance(b, UncertainReal) else b
        if b_low <= 0:
            raise SpecError(plant.key("b"), f"input gain must be positive (b_low > 0), "
                            f"got b_low = {b_low:g}")
    plant.finish()

    ctrl_t = top.table("controller")
    controller: dict[str, float] = {}
    if kind == "second_order":
        ctrl_t = ctrl_t or _Table({}, "controller")
        controller = {
            "lam": ctrl_t.number("lam", 1.0, positive=True),
            "k_b": ctrl_t.number("k_b", positive=True),
            "k_a": ctrl_t.number("k_a", 0.0, nonnegative=True),
        }
        ctrl_t.finish()
    elif ctrl_t is not None:
        raise SpecError("controller", f"table is only for plant.kind = 'second_order' "
                        f"(sigma = lam*e1 + e2, rho_l of (23)), not {kind!r}")

    ref_t = top.table("reference")
    reference = None
    if ref_t is not None and kind == "cascade" and ref_t.data.get("kind") != "none":
        raise SpecError("reference", "the cascade (30) is designed for regulation to 0; "
                        "tracking is not supported (omit the table)")
    if ref_t is not None:
        rkind = ref_t.string("kind", "sinusoid", choices=("sinusoid", "none"))
        if rkind == "sinusoid":
            reference = {
                "amplitude": ref_t.number("amplitude", 1.0),
                "omega": ref_t.number("omega", 1.0, positive=True),
                "phase": ref_t.number("phase", 0.0),
                "offset": ref_t.number("offset", 0.0),
            }
        ref_t.finish()

    req = top.table("requirements", required=True)
    growth: dict[str, float] = {}
    if kind == "second_order":
        b_low = b.low if isinstance(b, UncertainReal) else b
        rbar = req.number("rbar", 1.0 / b_low, positive=True)  # (26)
    elif kind == "cascade":
        growth = {k: req.number(k, nonnegative=True) for k in ("kappa", "d1_bar", "d2_bar")}
        rbar = req.number("rbar", 0.5, positive=True)  # the paper's 1/k of (31)
    else:
        rbar = req.number("rbar", positive=True)
    ybar = req.number("ybar", positive=True)
    req.finish()

    design = _parse_design(top.table("design"))

    gains_t = top.table("gains")
    gains = None
    if gains_t is not None:
        gains = {n: gains_t.number(n, positive=True) for n in _GAIN_NAMES}
        gains_t.finish()

    ver = top.table("verify")
    if ver is None:
        ver = _Table({}, "verify")
    t_final = ver.number("t_final", 20.0, positive=True)
    after = ver.number("after", t_final / 2, nonnegative=True)
    if after >= t_final:
        raise SpecError(ver.key("after"), f"must be below verify.t_final = {t_final:g}, "
                        f"got {after:g}")
    n_points = ver.number("n_points", 2001, integer=True, positive=True)
    if n_points < 10:
        raise SpecError(ver.key("n_points"), f"must be at least 10, got {n_points}")
    samples = ver.number("samples", 0, integer=True, nonnegative=True)
    if samples > 100_000:
        raise SpecError(ver.key("samples"), f"at most 100000 random plants, got {samples:g}")
    seed = ver.number("seed", 0, integer=True, nonnegative=True)
    ver.finish()
    top.finish()
    return Spec(
        title=title, kind=kind, rho=rho, params=params, initial=initial,
        reference=reference, rbar=rbar, ybar=ybar, design=design, gains=gains,
        t_final=t_final, after=after, n_points=n_points, samples=samples, seed=seed,
        source=source, b=b, controller=controller, disturbances=disturbances, growth=growth,
    )


def load_spec(path: str | Path) -> Spec:
    """Read and validate a TOML spec file.

    Raises
    ------
    SpecError
        For an unreadable file, invalid TOML (key ``"<file>"``) or an invalid
        spec (the offending key).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise SpecError("<file>", f"cannot read {path}: {err.strerror}") from None
    except UnicodeDecodeError as err:
        raise SpecError("<file>", f"{path} is not UTF-8 text: {err.reason}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SpecError("<file>", f"{path} is not valid TOML: {err}") from None
    return parse_spec(data, source=path)
