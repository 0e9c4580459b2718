"""Design specifications: plain validated dataclasses, read from dicts or TOML.

A :class:`DesignSpec` describes the plant (its kind, its perturbation and the
ranges of its uncertain parameters), an optional reference, the bound r_bar
on the perturbation and the target ultimate bound, the design options or
fixed gains, and how to verify the design by simulation. It is built by
keyword arguments (each table as a dataclass or a dict),
:meth:`DesignSpec.from_dict` or :meth:`DesignSpec.from_toml`; every value is
validated when it is built, and a mistake raises
:class:`~robustpi.design.SpecError` (a ValueError) whose message names the
offending key by its dotted path (``"plant.params.a"``). :meth:`~DesignSpec.to_dict`
and :meth:`~DesignSpec.to_toml` give it back as data; the round trip is exact.

The TOML form, for the first-order plant (1) of the paper::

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
    kind = "sinusoid"                   # or "step", "ramp", "expression", "none"
    amplitude = 1.0
    omega = 0.5

    [requirements]
    rbar = 1.5                          # bound on |rho|
    ybar = 0.01                         # target ultimate bound (16)

    [design]                            # options of design_first_order
    kp = 3.0

    [verify]
    t_final = 20.0
    after = 5.0                         # |e| must stay in the band after this time
    samples = 64                        # random plants besides the corners

**Defaults.** Every option of ``[design]`` that a spec leaves out takes the
default of :func:`robustpi.tuning.design_first_order`, read from its
signature (so there is one set of defaults, documented there): kp = 2*r_bar,
k = kd/kp = r_bar/4.5, margin 0.1, gamma of Example 1. ``[verify]``
defaults are :data:`VERIFY_DEFAULTS`.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from ..hurwitz import hurwitz_check
from ..nonlinearities import SIGMOIDS, Gamma, sigmoid
from ..plants import StateGain
from ..tuning import design_first_order
from ..uncertainty import UncertainReal
from ._levels import chain_order, level_bounds, level_expressions, level_of
from .box import BoxRange, box_extremes
from .errors import SpecError
from .expressions import CONSTANTS, FUNCTIONS, Expression, compile_expression
from .kinds import MAX_CHAIN_ORDER, PLANT_KINDS
from .numbers import Table, number, uncertain, uncertain_to_dict
from .tomlio import dumps, read_toml

__all__ = [
    "DESIGN_DEFAULTS",
    "LIMITS",
    "REFERENCE_KINDS",
    "VERIFY_DEFAULTS",
    "CHAIN_FORMS",
    "ChainControllerSpec",
    "ControllerSpec",
    "DesignOptions",
    "DesignSpec",
    "PlantSpec",
    "ReferenceSpec",
    "Requirements",
    "VerifySpec",
]

DESIGN_DEFAULTS: dict[str, Any] = {
    name: p.default for name, p in inspect.signature(design_first_order).parameters.items()
    if p.default is not inspect.Parameter.empty and name not in ("b_low", "lumped")
}
"""The defaults of :func:`robustpi.tuning.design_first_order` (read from its
signature): a spec's ``[design]`` table and :class:`DesignOptions` leave out
what they do not set, and the design function's default applies. ``kp`` and
``k`` default to None there, meaning 2*r_bar and r_bar/4.5."""

VERIFY_DEFAULTS: dict[str, Any] = {
    "t_final": 20.0, "after": None, "n_points": 2001, "samples": 0, "seed": 0,
    "cpu_limit": 120.0, "time_limit": None,
}
"""Defaults of ``[verify]``: after = t_final/2; cpu_limit, the budget of work in
CPU seconds of the process for the ensemble simulation (in ``robustpi design``,
the design step before it too), which a machine loaded by other programs does
not use up; time_limit, a wall-clock limit, none unless the spec sets one."""

LIMITS: dict[str, float] = {
    "t_final": 1e6,
    "periods": 1e4,
    "n_points": 1e6,
    "samples": 1e7,
    "uncertain": 12,
    "time_limit": 86400.0,
    "cpu_limit": 86400.0,
}
"""Range limits of a spec: the horizon, the number of reference periods in it
(the solver resolves each), output points, random samples (the memory budget
usually binds first, see :func:`robustpi.design.budget.check_memory`), uncertain
parameters (2^12 corners) and the time limit."""

REFERENCE_KINDS: dict[str, dict[str, float | None]] = {
    "none": {},
    "sinusoid": {"amplitude": 1.0, "omega": 1.0, "phase": 0.0, "offset": 0.0},
    "step": {"amplitude": 1.0, "t0": 0.0, "rise": 1.0, "offset": 0.0},
    "ramp": {"slope": 1.0, "t0": 0.0, "rise": 1.0, "offset": 0.0},
    "expression": {},
}
"""Reference kinds and their numeric keys with defaults (see
:mod:`robustpi.reference`); ``"expression"`` takes ``r`` and optionally
``dr``, ``ddr`` as expressions in ``t``."""

_GAIN_NAMES = ("kp", "kd", "L", "M1", "M2")
_REF_EXPR = ("r", "dr", "ddr")


def _table(value: Any, path: str) -> Table:
    return Table(value, path)


# --- plant ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PlantSpec:
    """The ``[plant]`` table: kind, perturbation expressions, params, initial state.

    Parameters
    ----------
    kind : str
        A key of :data:`robustpi.design.kinds.PLANT_KINDS`: ``"first_order"``
        (1), ``"second_order"`` (21), ``"cascade"`` (30) or ``"chain"``
        (:func:`robustpi.plants.chain`, order ``n``).
    expressions : dict of str to str or Expression
        ``{"rho": ...}`` (rho(y, t) of (1), rho(x1, x2, t) of (21)), for
        the cascade ``{"f": ..., "d1": ..., "d2": ...}``, and for the chain
        the level tables ``{"f": {level: f_i(x)}, "d": {level: d_i(t)}}``
        (levels 1..n, each optional; missing levels are 0), stored flat as
        ``{"f.2": ..., "d.6": ...}``.
    params : dict of str to number, [low, high], mapping or UncertainReal
        Parameters of the expressions; uncertain ones give corners and samples.
    initial : dict of str to float
        Initial state by state name (``{"y": 0.2}``); missing states start at 0.
    b : number, [low, high], UncertainReal or str, optional
        Input gain (required for ``second_order``; b_low > 0), or an
        expression in the parameters (``"K/J"``): the parameters are shared
        with the perturbation, b_low and b_high are its extremes over the box
        (:mod:`robustpi.design.box`) and the plant's gain is that function.
    n : int, optional
        Order of a chain of integrators, 2..20 (required for ``"chain"``,
        refused otherwise; n = 1 is refused with a pointer to ``"first_order"``).

    Raises
    ------
    SpecError
        Naming the offending key (``plant.rho``, ``plant.params.a``, ...).

    Examples
    --------
    >>> p = PlantSpec("first_order", {"rho": "a*sin(y)"}, {"a": [0.5, 1.0]}, {"y": 0.2})
    >>> p.params["a"].nominal(), p.initial
    (0.75, {'y': 0.2})
    """

    kind: str
    expressions: dict[str, Any]
    params: dict[str, Any] = field(default_factory=dict)
    initial: dict[str, float] = field(default_factory=dict)
    b: Any = None
    n: int | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str) or self.kind not in PLANT_KINDS:
            raise SpecError("plant.kind", f"must be one of {', '.join(map(repr, PLANT_KINDS))}, "
                            f"got {self.kind!r}"[:200])
        info = PLANT_KINDS[self.kind]
        n = None
        if info.order:
            n = chain_order(self.n)
        elif self.n is not None:
            raise SpecError("plant.n", f"is only for chain plants, not {self.kind!r}")
        states = info.states(n)
        params: dict[str, Any] = {}
        for name, value in dict(self.params).items():
            key = f"plant.params.{name}"
            if not isinstance(name, str) or not name.isidentifier() or name in FUNCTIONS or (
                name in CONSTANTS or name in (*states, "t") or name.startswith("_")
            ):
                raise SpecError(key, "is not a valid parameter name (an identifier other "
                                "than a state, t, pi, e or a function)")
            if name == "b" and (info.input_gain == "required" or self.b is not None
                                or info.order):
                raise SpecError(key, "the input gain is plant.b, not a parameter of rho")
            params[name] = uncertain(key, value)
        n_unc = sum(isinstance(v, UncertainReal) for v in params.values())
        if n_unc > LIMITS["uncertain"]:
            raise SpecError("plant.params", f"{n_unc} uncertain parameters have 2^{n_unc} "
                            f"corners; at most {LIMITS['uncertain']:g}")
        exprs = dict(self.expressions)
        if info.order:
            exprs = level_expressions(exprs, info, n)
        for key in exprs:
            if key not in info.expressions and not (info.order and "." in str(key)):
                raise SpecError(f"plant.{key}", f"is not an expression of a {self.kind!r} "
                                f"plant (it has {', '.join(info.expressions)})")
        compiled: dict[str, Expression] = {}
        for key in (exprs if info.order else info.expressions):
            if key not in exprs or exprs[key] is None:
                raise SpecError(f"plant.{key}", "is required")
            text = exprs[key].text if isinstance(exprs[key], Expression) else exprs[key]
            names = info.names(key.split(".")[0], n, params)
            compiled[key] = compile_expression(text, names, f"plant.{key}")
        initial = {}
        for s, v in dict(self.initial).items():
            if s not in states:
                raise SpecError(f"plant.{s}0", f"is not a state of a {self.kind!r} plant "
                                f"({', '.join(states)})")
            initial[s] = number(f"plant.{s}0", v)
        initial = {s: initial.get(s, 0.0) for s in states}
        b = self.b
        if info.input_gain == "required" and b is None:
            raise SpecError("plant.b", "is required")
        if info.input_gain == "none" and b is not None:
            raise SpecError("plant.b", f"a {self.kind!r} plant has no input gain here")
        b_range = None
        if isinstance(b, (str, Expression)):
            text = b.text if isinstance(b, Expression) else b
            b = compile_expression(text, set(params), "plant.b")
            if not b.names:
                raise SpecError("plant.b", f"the expression {text[:60]!r} uses no parameter: "
                                "give the number itself (b = 2.0), a range, or an expression "
                                "of the plant's parameters")
            b_range = box_extremes(b, params)
            if b_range.low <= 0:
                raise SpecError("plant.b", f"input gain must be positive on the whole "
                                f"parameter box (b_low > 0), got b_low = {b_range.low:g}")
        elif b is not None:
            b = uncertain("plant.b", b)
            b_low = b.low if isinstance(b, UncertainReal) else b
            if b_low <= 0:
                raise SpecError("plant.b", f"input gain must be positive (b_low > 0), "
                                f"got b_low = {b_low:g}")
        object.__setattr__(self, "_b_range", b_range)
        object.__setattr__(self, "expressions", compiled)
        object.__setattr__(self, "params", params)
        object.__setattr__(self, "initial", initial)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "n", n)
        self._trial()

    def levels(self, which: str) -> dict[int, Expression]:
        """A chain's expressions of one table by level: ``levels("f")`` is {2: f_2, ...}.

        Parameters
        ----------
        which : {"f", "d"}
            The table.

        Returns
        -------
        dict of int to Expression
            The expressions by level, in level order (empty for other kinds).

        Examples
        --------
        >>> p = PlantSpec("chain", {"f": {2: "0.01*sin(x1)"}}, n=3)
        >>> p.levels("f"), p.levels("d")
        ({2: Expression(text='0.01*sin(x1)', names=frozenset({'x1'}))}, {})
        """
        out = {int(k.split(".")[1]): e for k, e in self.expressions.items()
               if k.split(".")[0] == which and "." in k}
        return dict(sorted(out.items()))

    @property
    def states(self) -> tuple[str, ...]:
        """The state names of the plant."""
        return PLANT_KINDS[self.kind].states(self.n)

    @property
    def b_low(self) -> float:
        """The lower bound of the input gain (1 when there is none).

        For an expression, the bound over the box of its parameters.
        """
        if self.b is None:
            return 1.0
        if self._b_range is not None:
            return self._b_range.low
        return self.b.low if isinstance(self.b, UncertainReal) else float(self.b)

    @property
    def b_high(self) -> float:
        """The upper bound of the input gain (1 when there is none)."""
        if self.b is None:
            return 1.0
        if self._b_range is not None:
            return self._b_range.high
        return self.b.high if isinstance(self.b, UncertainReal) else float(self.b)

    @property
    def b_nominal(self) -> float:
        """The input gain at the nominal parameters (1 when there is none)."""
        if self.b is None:
            return 1.0
        if self._b_range is not None:
            return self._b_range.nominal
        return self.b.nominal() if isinstance(self.b, UncertainReal) else float(self.b)

    @property
    def b_method(self) -> str | None:
        """How b_low and b_high were found for an expression b (None otherwise)."""
        return None if self._b_range is None else self._b_range.method

    def gain_at(self, p: dict[str, Any]) -> Any:
        """The input gain at parameter values ``p``: ``p["b"]``, or b(p) for an expression.

        Parameters
        ----------
        p : dict
            Unprefixed parameter values (numbers or arrays), as the plant's functions see them.

        Returns
        -------
        float or ndarray
            b (1 when the plant has no input gain).

        Examples
        --------
        >>> plant = PlantSpec("first_order", {"rho": "0"}, {"K": 0.05, "J": [0.8e-3, 1.2e-3]},
        ...                   b="K/J")
        >>> float(plant.gain_at({"K": 0.05, "J": 1e-3})), (plant.b_low, plant.b_high)
        (50.0, (41.66666666666667, 62.5))
        """
        if self.b is None:
            return 1.0
        if isinstance(self.b, Expression):
            return self.b(**{k: p[k] for k in self.b.names})
        return p["b"]

    def input_gain(self) -> Any:
        """The gain for the plant factories (:func:`robustpi.plants.first_order` ...).

        Returns
        -------
        float, UncertainReal, StateGain or None
            ``plant.b`` as given, or for an expression a
            :class:`~robustpi.plants.StateGain` of the parameters with the box's bounds
            (b_low, b_high), so that the plant evaluates b(p) for each sampled plant.

        Examples
        --------
        >>> plant = PlantSpec("first_order", {"rho": "0"}, {"K": 0.05, "J": [0.8e-3, 1.2e-3]},
        ...                   b="K/J")
        >>> plant.input_gain().low == plant.b_low
        True
        """
        if not isinstance(self.b, Expression):
            return self.b
        expr = self.b

        def gain(x: Any, p: dict[str, Any]) -> Any:
            return expr(**{k: p[k] for k in expr.names})

        gain.__doc__ = f"b = {expr.text}"
        return StateGain(gain, low=self.b_low, high=self.b_high)

    def nominal(self) -> dict[str, float]:
        """The params (and ``b``) at their nominal values, unprefixed."""
        values = dict(self.params)
        if self.b is not None and not isinstance(self.b, Expression):
            values["b"] = self.b
        return {k: (v.nominal() if isinstance(v, UncertainReal) else v)
                for k, v in values.items()}

    def _trial(self) -> None:
        """Evaluate each expression once at a nominal point; a failure is the spec's error."""
        point = {s: 0.1 for s in self.states} | {"t": 0.5} | self.nominal()
        for expr in self.expressions.values():
            _trial(expr, {k: v for k, v in point.items() if k in expr.names})

    @classmethod
    def from_dict(cls, data: Any) -> PlantSpec:
        """Build from the ``[plant]`` table (``y0``, ``x10``, ... for the initial state).

        Parameters
        ----------
        data : mapping
            The ``[plant]`` table: ``kind``, the kind's expressions (``rho``, or
            ``f``, ``d1``, ``d2``), ``params``, ``b``, ``n`` and ``<state>0``.

        Returns
        -------
        PlantSpec
            The validated plant.

        Raises
        ------
        SpecError
            For a table that is not a mapping, an unknown or missing key, or any
            value the constructor refuses (named by its dotted key).

        Examples
        --------
        >>> PlantSpec.from_dict({"kind": "first_order", "rho": "sin(t)", "y0": 1}).initial
        {'y': 1.0}
        """
        t = _table(data, "plant")
        kind = t.string("kind", choices=tuple(PLANT_KINDS))
        info = PLANT_KINDS[kind]
        n = t.raw("n", None) if info.order else None
        if not info.order and t.has("n"):
            raise SpecError("plant.n", f"is only for chain plants, not {kind!r}")
        if info.order:
            n = chain_order(n)
        states = info.states(n)
        exprs = {key: (t.raw(key, None) if info.order else t.raw(key))
                 for key in info.expressions}
        exprs = {k: v for k, v in exprs.items() if v is not None}
        initial = {s: t.raw(f"{s}0") for s in states if t.has(f"{s}0")}
        params = t.raw("params", {})
        if not isinstance(params, Mapping):
            raise SpecError("plant.params", f"must be a table, got {params!r}"[:200])
        b = t.raw("b", None) if info.input_gain != "none" else None
        t.finish()
        return cls(kind, exprs, dict(params), initial, b, n)

    def to_dict(self) -> dict[str, Any]:
        """The ``[plant]`` table (exact inverse of :meth:`from_dict`)."""
        out: dict[str, Any] = {"kind": self.kind}
        if self.n is not None:
            out["n"] = self.n
        if self.n is not None:  # the level tables, keyed "1".."n" as TOML keys are
            for which in PLANT_KINDS[self.kind].expressions:
                levels = self.levels(which)
                if levels:
                    out[which] = {str(i): e.text for i, e in levels.items()}
        else:
            out |= {k: e.text for k, e in self.expressions.items()}
        if isinstance(self.b, Expression):
            out["b"] = self.b.text
        elif self.b is not None:
            out["b"] = uncertain_to_dict(self.b)
        out |= {f"{s}0": v for s, v in self.initial.items()}
        if self.params:
            out["params"] = {k: uncertain_to_dict(v) for k, v in self.params.items()}
        return out


def _trial(expr: Expression, values: dict[str, Any]) -> None:
    try:
        out = np.asarray(expr(**values), dtype=float)
    except Exception as err:  # noqa: BLE001 - any failure of the user's expression
        raise SpecError(expr.key, f"expression {expr.text[:60]!r} fails at a nominal point "
                        f"{values}: {type(err).__name__}: {err}"[:300]) from None
    if out.ndim > 1 or not np.all(np.isfinite(out)):
        raise SpecError(expr.key, f"expression {expr.text[:60]!r} is not finite at a nominal "
                        f"point {values}")


# --- the other tables ----------------------------------------------------------------


@dataclass(frozen=True)
class ReferenceSpec:
    """The ``[reference]`` table: what the controlled output tracks.

    Parameters
    ----------
    kind : str
        A key of :data:`REFERENCE_KINDS`: ``"sinusoid"``, ``"step"`` (a
        smoothed step), ``"ramp"`` (a ramp whose slope rises smoothly),
        ``"expression"`` or ``"none"``.
    options : dict
        The kind's keys (:data:`REFERENCE_KINDS`); for ``"expression"``,
        ``r`` and optionally ``dr``, ``ddr`` as expressions in ``t`` (when
        left out, derivatives are taken by central differences).

    Raises
    ------
    SpecError
        For an unknown kind, an unknown key in ``options``, a non-finite or
        non-numeric value, ``omega`` or ``rise`` not positive, or an
        expression that does not compile or is not finite at t = 0.5.

    Examples
    --------
    >>> ReferenceSpec("step", {"amplitude": 2.0}).options
    {'amplitude': 2.0, 't0': 0.0, 'rise': 1.0, 'offset': 0.0}
    """

    kind: str = "sinusoid"
    options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str) or self.kind not in REFERENCE_KINDS:
            raise SpecError("reference.kind", f"must be one of "
                            f"{', '.join(map(repr, REFERENCE_KINDS))}, got {self.kind!r}"[:200])
        t = _table(self.options, "reference")
        opts: dict[str, Any] = {}
        if self.kind == "expression":
            for name in _REF_EXPR:
                if name == "r" or t.has(name):
                    text = t.raw(name)
                    text = text.text if isinstance(text, Expression) else text
                    opts[name] = compile_expression(text, {"t"}, f"reference.{name}")
                    _trial(opts[name], {"t": 0.5} if "t" in opts[name].names else {})
        else:
            for name, default in REFERENCE_KINDS[self.kind].items():
                opts[name] = t.number(name, default, positive=name in ("omega", "rise"))
        t.finish()
        object.__setattr__(self, "options", opts)

    @classmethod
    def from_dict(cls, data: Any) -> ReferenceSpec:
        """Build from the ``[reference]`` table (``kind`` defaults to ``"sinusoid"``).

        Parameters
        ----------
        data : mapping
            The ``[reference]`` table: ``kind`` and the kind's keys.

        Returns
        -------
        ReferenceSpec
            The validated reference.

        Raises
        ------
        SpecError
            For a table that is not a mapping, a bad kind or any value the
            constructor refuses.

        Examples
        --------
        >>> ReferenceSpec.from_dict({"omega": 0.5}).options["omega"]
        0.5
        """
        t = _table(data, "reference")
        kind = t.string("kind", "sinusoid", choices=tuple(REFERENCE_KINDS))
        return cls(kind, {k: v for k, v in t.data.items() if k != "kind"})

    def to_dict(self) -> dict[str, Any]:
        """The ``[reference]`` table."""
        return {"kind": self.kind} | {
            k: (v.text if isinstance(v, Expression) else v) for k, v in self.options.items()
        }


@dataclass(frozen=True)
class Requirements:
    """The ``[requirements]`` table.

    Parameters
    ----------
    ybar : float
        Target ultimate bound on the controlled variable (e = y - r, or sigma).
    rbar : float or str, optional
        Bound r_bar on |rho|, the perturbation next to b*u (rho of (1); for
        (21) and the chain, the perturbation of the loop in the time scale
        rho_l, whose lumped term p of (25) or (31) is rho/b), as a number or
        an expression in the plant's parameters (``"(B*101 + T_max)/J"``,
        bounded over the box). The conditions use the lumped bound on |rho/b|:
        r_bar/b_low, or sup |r_bar(p)/b(p)| over the box when b or r_bar is an
        expression of shared parameters (:mod:`robustpi.design.box`). Default:
        1 for ``second_order`` (rho_l dominates (22), so r_bar/b_low is (26)),
        0.5 for the cascade, 0.5*b_low for the chain (lumped 0.5).
    kappa : float or mapping {level: float}, optional
        The cascade's growth bound |f| <= kappa*||x|| of (30) (the kappa of
        (35), not the exponent of (4)); for the chain, the bounds
        |f_i| <= kappa_i*||x|| by level (a table ``{level: kappa_i}`` or a
        list of n numbers, stored as the table; missing levels are 0).
    d1_bar, d2_bar : float, optional
        The cascade's bounds |d_i| <= d_i_bar.
    d_bar : mapping {level: float}, optional
        The chain's bounds |d_i| <= d_bar_i by level (as ``kappa``).

    Raises
    ------
    SpecError
        When ``ybar`` or ``rbar`` is not a positive finite number, or a bound
        is negative or not a finite number, or a level is not a positive integer
        (the chain's range 1..n is checked by :class:`DesignSpec`).

    Examples
    --------
    >>> Requirements(ybar=0.01, rbar=1.5)
    Requirements(ybar=0.01, rbar=1.5, kappa=None, d1_bar=None, d2_bar=None, d_bar=None)
    >>> Requirements(ybar=0.002, kappa={"2": 1e-3}, d_bar=[0, 0, 0.3]).kappa
    {2: 0.001}
    """

    ybar: float
    rbar: float | None = None
    kappa: Any = None
    d1_bar: float | None = None
    d2_bar: float | None = None
    d_bar: Any = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "ybar", number("requirements.ybar", self.ybar, positive=True))
        if isinstance(self.rbar, Expression):
            object.__setattr__(self, "rbar", self.rbar.text)
        if isinstance(self.rbar, str):
            if not self.rbar.strip():
                raise SpecError("requirements.rbar", "must be a number or an expression in "
                                "the plant's parameters, got an empty string")
        elif self.rbar is not None:
            object.__setattr__(self, "rbar", number("requirements.rbar", self.rbar,
                                                    positive=True))
        for name in ("kappa", "d1_bar", "d2_bar", "d_bar"):
            value = getattr(self, name)
            key = f"requirements.{name}"
            if value is None:
                continue
            if name in ("kappa", "d_bar") and (isinstance(value, (Mapping, list, tuple))
                                               or name == "d_bar"):
                object.__setattr__(self, name, level_bounds(key, value))
            else:
                object.__setattr__(self, name, number(key, value, nonnegative=True))

    def levels(self, name: str, n: int) -> np.ndarray:
        """The chain's per-level bounds ``kappa`` or ``d_bar`` as an (n,) array (0 if absent).

        Parameters
        ----------
        name : {"kappa", "d_bar"}
            The requirement.
        n : int
            The chain's order.

        Returns
        -------
        ndarray, shape (n,)
            The bound of level i at index i - 1.

        Examples
        --------
        >>> Requirements(ybar=0.01, kappa={2: 0.02}).levels("kappa", 3)
        array([0.  , 0.02, 0.  ])
        """
        out = np.zeros(n)
        value = getattr(self, name)
        key = f"requirements.{name}"
        if isinstance(value, Mapping):
            for level, bound in value.items():
                out[level_of(key, level, n) - 1] = bound
        elif isinstance(value, tuple):
            if len(value) != n:
                raise SpecError(key, f"must give one bound per level 1..{n} (n = {n}), got "
                                f"{len(value)}")
            out[:] = value
        return out

    @classmethod
    def from_dict(cls, data: Any) -> Requirements:
        """Build from the ``[requirements]`` table.

        Parameters
        ----------
        data : mapping
            The ``[requirements]`` table, its keys the constructor's parameters.

        Returns
        -------
        Requirements
            The validated table.

        Raises
        ------
        SpecError
            For a table that is not a mapping, an unknown key, a missing
            required key or a value the constructor refuses.

        Examples
        --------
        >>> Requirements.from_dict({"ybar": 0.01}).rbar is None
        True
        """
        return _from_table(cls, data, "requirements")

    def to_dict(self) -> dict[str, Any]:
        """The ``[requirements]`` table (level tables keyed ``"1".."n"``, as in TOML)."""
        return {k: ({str(i): b for i, b in v.items()} if isinstance(v, Mapping) else
                    list(v) if isinstance(v, tuple) else v)
                for k, v in _as_table(self).items()}


@dataclass(frozen=True)
class DesignOptions:
    """The ``[design]`` table: options of :func:`robustpi.tuning.design_first_order`.

    Every option left as None takes the design function's default
    (:data:`DESIGN_DEFAULTS`).

    Parameters
    ----------
    alpha : str, optional
        Sigmoid name (``"arctan"``, ``"tanh"``, ``"algebraic"``).
    beta0, beta1, kappa : float, optional
        The shaping function gamma of (4).
    kp, k, margin, delta : float, optional
        Proportional gain, ratio kd/kp, slack on (14), delta of (14).

    Raises
    ------
    SpecError
        For an ``alpha`` that is not a sigmoid name, a ``beta1`` that is
        negative, or any other option that is not a positive finite number.

    Examples
    --------
    >>> DesignOptions(kp=3.0).options()
    {'kp': 3.0}
    >>> DesignOptions().gamma()
    Gamma(arctan, beta0=1, beta1=1, kappa=0.5)
    """

    alpha: str | None = None
    beta0: float | None = None
    beta1: float | None = None
    kappa: float | None = None
    kp: float | None = None
    k: float | None = None
    margin: float | None = None
    delta: float | None = None

    def __post_init__(self) -> None:
        if self.alpha is not None:
            name = self.alpha.name if hasattr(self.alpha, "name") else self.alpha
            if not isinstance(name, str) or name not in SIGMOIDS:
                raise SpecError("design.alpha", f"must be one of "
                                f"{', '.join(map(repr, SIGMOIDS))}, got {name!r}"[:200])
            object.__setattr__(self, "alpha", name)
        for f in fields(self):
            if f.name == "alpha" or getattr(self, f.name) is None:
                continue
            checks = {"nonnegative": True} if f.name == "beta1" else {"positive": True}
            object.__setattr__(self, f.name, number(f"design.{f.name}", getattr(self, f.name),
                                                    **checks))

    def options(self) -> dict[str, Any]:
        """Keyword arguments for the design function: only the options that are set."""
        out = {f.name: getattr(self, f.name) for f in fields(self)
               if getattr(self, f.name) is not None}
        if "alpha" in out:
            out["alpha"] = sigmoid(out["alpha"])
        return out

    def gamma(self) -> Gamma:
        """The shaping function gamma of (4) these options give."""
        opts = DESIGN_DEFAULTS | self.options()
        return Gamma(opts["alpha"], opts["beta0"], opts["beta1"], opts["kappa"])

    @classmethod
    def from_dict(cls, data: Any) -> DesignOptions:
        """Build from the ``[design]`` table.

        Parameters
        ----------
        data : mapping
            The ``[design]`` table, its keys the constructor's parameters.

        Returns
        -------
        DesignOptions
            The validated table.

        Raises
        ------
        SpecError
            For a table that is not a mapping, an unknown key, a missing
            required key or a value the constructor refuses.

        Examples
        --------
        >>> DesignOptions.from_dict({"kp": 3, "alpha": "tanh"}).to_dict()
        {'alpha': 'tanh', 'kp': 3.0}
        """
        return _from_table(cls, data, "design")

    def to_dict(self) -> dict[str, Any]:
        """The ``[design]`` table (only the options that are set)."""
        return _as_table(self)


@dataclass(frozen=True)
class ControllerSpec:
    """The ``[controller]`` table of ``second_order``: (23) on sigma = lam*e1 + e2.

    Parameters
    ----------
    k_b : float
        Constant part of rho_l = k_b + lam*|e2| + k_a*||x||, > 0.
    lam : float, default 1
        Slope of the sliding surface, > 0.
    k_a : float, default 0
        State-proportional part of rho_l, >= 0.

    Raises
    ------
    SpecError
        When ``k_b`` or ``lam`` is not a positive finite number, or ``k_a``
        is negative or not a finite number.

    Examples
    --------
    >>> ControllerSpec(k_b=2.75).lam
    1.0
    """

    k_b: float
    lam: float = 1.0
    k_a: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "k_b", number("controller.k_b", self.k_b, positive=True))
        object.__setattr__(self, "lam", number("controller.lam", self.lam, positive=True))
        object.__setattr__(self, "k_a", number("controller.k_a", self.k_a, nonnegative=True))

    @classmethod
    def from_dict(cls, data: Any) -> ControllerSpec:
        """Build from the ``[controller]`` table.

        Parameters
        ----------
        data : mapping
            The ``[controller]`` table, its keys the constructor's parameters.

        Returns
        -------
        ControllerSpec
            The validated table.

        Raises
        ------
        SpecError
            For a table that is not a mapping, an unknown key, a missing
            required key or a value the constructor refuses.

        Examples
        --------
        >>> ControllerSpec.from_dict({"k_b": 2.75, "lam": 2}).to_dict()
        {'k_b': 2.75, 'lam': 2.0, 'k_a': 0.0}
        """
        return _from_table(cls, data, "controller")

    def to_dict(self) -> dict[str, Any]:
        """The ``[controller]`` table."""
        return _as_table(self)


CHAIN_FORMS = ("cancel", "printed")
"""The chain controller's forms (:func:`robustpi.controllers.chain_pi`)."""


@dataclass(frozen=True)
class ChainControllerSpec:
    """The optional ``[controller]`` table of ``chain``: the sliding surface and rho_l.

    Parameters
    ----------
    lams : list of float, optional
        (lam_1, ..., lam_(n-1)) of sigma = x_n + lam.q; A_lam of (34) must be
        Hurwitz. Left out, they are designed by
        :func:`robustpi.tuning.design_lambdas` (largest (35') margin for the
        mismatched kappa_i), inside :func:`robustpi.tuning.design_chain`.
    form : {"cancel", "printed"}, default "cancel"
        With the -K_lam x feedforward (paper note 6) or (32) as printed.
    rho0_min : float, default 0
        Lower limit on rho_l(0) (needed when every d_bar_i is 0).

    Raises
    ------
    SpecError
        For lams that are not finite numbers or not Hurwitz (the Routh-Hurwitz
        condition that fails, by how much), an unknown form or a negative rho0_min.
        Their number, n - 1, is checked by :class:`DesignSpec`.

    Examples
    --------
    >>> ChainControllerSpec(lams=[1, 3, 3]).lams
    (1.0, 3.0, 3.0)
    >>> ChainControllerSpec(lams=[4, 1, 1])
    Traceback (most recent call last):
    ...
    robustpi.design.errors.SpecError: key 'controller.lams': A_lam of (34): lams is not Hurwitz: Routh-Hurwitz condition lam3*lam2 > lam1 fails by 3 (lam3*lam2 = 1, lam1 = 4)
    """  # noqa: E501

    lams: Any = None
    form: str = "cancel"
    rho0_min: float = 0.0

    def __post_init__(self) -> None:
        if self.lams is not None:
            if not isinstance(self.lams, (list, tuple, np.ndarray)) or not len(self.lams):
                raise SpecError("controller.lams", f"must be a list of n - 1 numbers, got "
                                f"{self.lams!r}"[:200])
            if len(self.lams) > MAX_CHAIN_ORDER:
                raise SpecError("controller.lams", f"{len(self.lams)} slopes; a chain has at "
                                f"most {MAX_CHAIN_ORDER - 1}")
            lams = tuple(number(f"controller.lams[{i}]", v) for i, v in enumerate(self.lams))
            try:
                hurwitz_check(lams)
            except ValueError as err:
                # the message names the Routh-Hurwitz condition that fails and by how much
                raise SpecError("controller.lams", f"A_lam of (34): {err}") from None
            object.__setattr__(self, "lams", lams)
        if not isinstance(self.form, str) or self.form not in CHAIN_FORMS:
            raise SpecError("controller.form", f"must be one of "
                            f"{', '.join(map(repr, CHAIN_FORMS))}, got {self.form!r}"[:200])
        object.__setattr__(self, "rho0_min", number("controller.rho0_min", self.rho0_min,
                                                    nonnegative=True))

    @classmethod
    def from_dict(cls, data: Any) -> ChainControllerSpec:
        """Build from the ``[controller]`` table of a chain spec.

        Parameters
        ----------
        data : mapping
            The table: ``lams``, ``form``, ``rho0_min`` (each optional).

        Returns
        -------
        ChainControllerSpec
            The validated table.

        Raises
        ------
        SpecError
            For a table that is not a mapping, an unknown key or a value the
            constructor refuses.

        Examples
        --------
        >>> ChainControllerSpec.from_dict({"form": "printed"}).to_dict()
        {'form': 'printed', 'rho0_min': 0.0}
        """
        return _from_table(cls, data, "controller")

    def to_dict(self) -> dict[str, Any]:
        """The ``[controller]`` table."""
        out = _as_table(self)
        if "lams" in out:
            out["lams"] = list(out["lams"])
        return out


@dataclass(frozen=True)
class VerifySpec:
    """The ``[verify]`` table: how the design is simulated (:data:`VERIFY_DEFAULTS`).

    Parameters
    ----------
    t_final : float, default 20
        Simulated horizon [s].
    after : float, optional
        Time after which the band must hold; default t_final/2.
    n_points : int, default 2001
        Output points of each simulation.
    samples : int, default 0
        Random plants drawn from the uncertainty box besides its corners.
    seed : int, default 0
        Seed of the random plants.
    cpu_limit : float, default 120
        Budget of work of the ensemble simulation, in CPU seconds of the
        process (in ``robustpi design``, the design step before it too):
        other programs loading the machine do not use it up. Beyond it the
        verification stops with :class:`~robustpi.design.DesignTimeout`.
    time_limit : float, optional
        A wall-clock limit [s] on the same work; none by default.

    Raises
    ------
    SpecError
        For a value that is not a finite number, out of its range
        (:data:`LIMITS`) or of the wrong sign, a non-integer ``n_points``,
        ``samples`` or ``seed``, ``after >= t_final`` or ``n_points < 10``.

    Examples
    --------
    >>> VerifySpec(t_final=4.0).after
    2.0
    """

    t_final: float = VERIFY_DEFAULTS["t_final"]
    after: float | None = None
    n_points: int = VERIFY_DEFAULTS["n_points"]
    samples: int = VERIFY_DEFAULTS["samples"]
    seed: int = VERIFY_DEFAULTS["seed"]
    cpu_limit: float = VERIFY_DEFAULTS["cpu_limit"]
    time_limit: float | None = VERIFY_DEFAULTS["time_limit"]

    def __post_init__(self) -> None:
        t_final = number("verify.t_final", self.t_final, positive=True, limit=LIMITS["t_final"])
        after = t_final / 2 if self.after is None else number("verify.after", self.after,
                                                              nonnegative=True)
        if after >= t_final:
            raise SpecError("verify.after", f"must be below verify.t_final = {t_final:g}, "
                            f"got {after:g}")
        n_points = number("verify.n_points", self.n_points, integer=True, positive=True,
                          limit=LIMITS["n_points"])
        if n_points < 10:
            raise SpecError("verify.n_points", f"must be at least 10, got {n_points}")
        samples = number("verify.samples", self.samples, integer=True, nonnegative=True,
                         limit=LIMITS["samples"])
        seed = number("verify.seed", self.seed, integer=True, nonnegative=True,
                      limit=2**63 - 1)
        limit = None if self.time_limit is None else number(
            "verify.time_limit", self.time_limit, positive=True, limit=LIMITS["time_limit"])
        cpu = number("verify.cpu_limit", self.cpu_limit, positive=True,
                     limit=LIMITS["cpu_limit"])
        for name, value in (("t_final", t_final), ("after", after), ("n_points", n_points),
                            ("samples", samples), ("seed", seed), ("cpu_limit", cpu),
                            ("time_limit", limit)):
            object.__setattr__(self, name, value)

    @classmethod
    def from_dict(cls, data: Any) -> VerifySpec:
        """Build from the ``[verify]`` table.

        Parameters
        ----------
        data : mapping
            The ``[verify]`` table, its keys the constructor's parameters.

        Returns
        -------
        VerifySpec
            The validated table.

        Raises
        ------
        SpecError
            For a table that is not a mapping, an unknown key, a missing
            required key or a value the constructor refuses.

        Examples
        --------
        >>> VerifySpec.from_dict({"t_final": 10}).after
        5.0
        """
        return _from_table(cls, data, "verify")

    def to_dict(self) -> dict[str, Any]:
        """The ``[verify]`` table."""
        return _as_table(self)


def _check_chain(plant: PlantSpec, req: Requirements, ctrl: ChainControllerSpec | None,
                 ) -> None:
    """The chain's joint conditions: levels in 1..n, a bound for every term, n - 1 lams."""
    n = plant.n
    if n == 2 and (ctrl is None or ctrl.lams is None):
        raise SpecError("controller.lams", "is required for n = 2: the certified kappa "
                        "lam/(1 + lam) of (35') grows without bound in lam, so "
                        "design_lambdas has no optimum to choose; give lams = [lam_1] > 0")
    for name in ("d1_bar", "d2_bar"):
        if getattr(req, name) is not None:
            raise SpecError(f"requirements.{name}", "is only for the cascade; the chain's "
                            "bounds are the level table requirements.d_bar")
    for name, table in (("kappa", "f"), ("d_bar", "d")):
        key = f"requirements.{name}"
        value = getattr(req, name)
        if isinstance(value, float):
            raise SpecError(key, f"must be a table {{level: bound}} for the chain (levels "
                            f"1..{n}), got {value:g}")
        if isinstance(value, tuple) and len(value) != n:
            raise SpecError(key, f"must give one bound per level 1..{n} (n = {n}), got "
                            f"{len(value)}")
        if isinstance(value, Mapping):
            for level in value:
                level_of(key, level, n)  # levels above n: the message of every level table
        for level in plant.levels(table):
            stated = isinstance(value, tuple) or (isinstance(value, Mapping) and level in value)
            if not stated:
                what = "|f_i| <= kappa_i*||x||" if table == "f" else "|d_i| <= d_bar_i"
                raise SpecError(f"{key}.{level}", f"is required: plant.{table}.{level} is given "
                                f"and its bound ({what}) enters rho_l of (31) and (35)")
    if ctrl is not None and ctrl.lams is not None and len(ctrl.lams) != n - 1:
        raise SpecError("controller.lams", f"must have n - 1 = {n - 1} entries (lam_1.."
                        f"lam_{n - 1}), got {len(ctrl.lams)}")


def _box_bounds(plant: PlantSpec, req: Requirements) -> dict[str, Any]:
    """r_bar, the lumped bound on |rho/b| and how they were found (see :mod:`.box`)."""
    b_expr = plant.b if isinstance(plant.b, Expression) else None
    methods = []
    if b_expr is not None:
        methods.append(f"b_low = {plant.b_low:.6g}, b_high = {plant.b_high:.6g}: extremes of "
                       f"b = {b_expr.text} over the parameter box, {plant.b_method}")
    if isinstance(req.rbar, str):
        expr = compile_expression(req.rbar, set(plant.params), "requirements.rbar")
        if not expr.names:
            raise SpecError("requirements.rbar", f"the expression {req.rbar[:60]!r} uses no "
                            "parameter: give the number itself (rbar = 1.5) or an expression "
                            "of the plant's parameters")
        top = box_extremes(expr, plant.params, absolute=True)
        rbar = top.high
        methods.append(f"r_bar = {rbar:.6g}: sup of |{expr.text}| over the parameter box, "
                       f"{top.method}")
        if b_expr is not None:
            both: BoxRange = box_extremes(expr, plant.params, divide_by=b_expr, absolute=True)
            lumped = min(both.high, rbar / plant.b_low)
            methods.append(f"sup|rho/b| = {lumped:.6g}: sup of |({expr.text})/({b_expr.text})| "
                           f"over the box (parameters shared), {both.method}; r_bar/b_low "
                           f"would be {rbar / plant.b_low:.6g}")
            return {"rbar": rbar, "lumped": lumped, "method": "; ".join(methods)}
    elif req.rbar is not None:
        rbar = req.rbar
    else:
        rbar = float(PLANT_KINDS[plant.kind].rbar_default(plant.b_low))
    lumped = rbar / plant.b_low
    methods.append("r_bar" if plant.b_low == 1.0 else
                   f"r_bar/b_low = {rbar:.6g}/{plant.b_low:.6g} = {lumped:.6g}")
    return {"rbar": rbar, "lumped": lumped, "method": "; ".join(methods)}


def _from_table(cls: Any, data: Any, path: str) -> Any:
    t = _table(data, path)
    values = {f.name: t.raw(f.name, None) for f in fields(cls)}
    t.finish()
    for f in fields(cls):
        if f.default is MISSING and f.default_factory is MISSING and values[f.name] is None:
            raise SpecError(f"{path}.{f.name}", "is required")
    return cls(**{k: v for k, v in values.items() if v is not None})


def _as_table(obj: Any) -> dict[str, Any]:
    return {f.name: getattr(obj, f.name) for f in fields(obj) if getattr(obj, f.name) is not None}


def _split_limits(controller: Any, u_limits: Any) -> tuple[Any, tuple[float, float] | None]:
    """The ``[controller]`` table without ``u_max``/``u_limits``, and the limits (low, high)."""
    limits = None
    if u_limits is not None:
        if not isinstance(u_limits, (list, tuple)) or len(u_limits) != 2:
            raise SpecError("controller.u_limits", f"must be [low, high], got {u_limits!r}")
        limits = tuple(number(f"controller.u_limits[{i}]", v) for i, v in enumerate(u_limits))
    if isinstance(controller, Mapping) and ("u_max" in controller or "u_limits" in controller):
        table = dict(controller)
        u_max, pair = table.pop("u_max", None), table.pop("u_limits", None)
        if limits is not None or (u_max is not None and pair is not None):
            raise SpecError("controller.u_limits", "give the limit once: u_max or u_limits")
        if u_max is not None:
            U = number("controller.u_max", u_max, positive=True)
            limits = (-U, U)
        elif pair is not None:
            return _split_limits(table or None, pair)
        controller = table or None
    if limits is not None and not limits[0] < limits[1]:
        raise SpecError("controller.u_limits", f"must be [low, high] with low < high, got "
                        f"{list(limits)}")
    return controller, limits


def _sub(value: Any, cls: Any, path: str) -> Any:
    if value is None or isinstance(value, cls):
        return value
    if isinstance(value, Mapping):
        return cls.from_dict(value)
    raise SpecError(path, f"must be a table or a {cls.__name__}, got {value!r}"[:200])


# --- the spec ------------------------------------------------------------------------


@dataclass(frozen=True, eq=False, kw_only=True)
class DesignSpec:
    """A validated design specification (the whole TOML spec).

    Parameters
    ----------
    plant : PlantSpec or mapping
        The ``[plant]`` table.
    requirements : Requirements or mapping
        The ``[requirements]`` table.
    title : str, default "robustpi design"
        Report title.
    reference : ReferenceSpec or mapping, optional
        What to track; None (or kind ``"none"``) regulates to 0.
    design : DesignOptions or mapping, optional
        Options of the gain design.
    controller : ControllerSpec or mapping, optional
        (23)'s lam, k_b, k_a; required for ``second_order``, refused otherwise.
    gains : mapping, optional
        Fixed ``kp, kd, L, M1, M2`` to check and verify instead of designing
        (gamma from ``design``).
    verify : VerifySpec or mapping, optional
        How to verify by simulation.
    source : Path, optional
        The file the spec was read from (not part of the spec's data).
    u_limits : (float, float), optional
        Actuator limits of the controller; in a spec file the ``[controller]``
        keys ``u_max = U`` (meaning (-U, U)) or ``u_limits = [low, high]``,
        for every plant kind. The controller clips u and has the anti-windup
        of :func:`robustpi.laws.conditional_integration`; the design report
        checks |u| <= kp*rho*M1 + M2 against the limit.

    Raises
    ------
    SpecError
        A ValueError naming the first offending key.

    Examples
    --------
    >>> spec = DesignSpec(plant={"kind": "first_order", "rho": "0.5*sin(t)"},
    ...                   requirements={"rbar": 0.5, "ybar": 0.01})
    >>> spec.rbar, spec.verify.t_final
    (0.5, 20.0)
    >>> DesignSpec.from_dict(spec.to_dict()).to_dict() == spec.to_dict()
    True
    >>> DesignSpec.from_dict({"plant": {"kind": "first_order", "rho": "0"},
    ...                       "requirements": {"rbar": 1, "ybar": -1}})
    Traceback (most recent call last):
    ...
    robustpi.design.errors.SpecError: key 'requirements.ybar': must be positive, got -1
    """

    plant: PlantSpec
    requirements: Requirements
    title: str = "robustpi design"
    reference: ReferenceSpec | None = None
    design: DesignOptions = field(default_factory=DesignOptions)
    controller: ControllerSpec | None = None
    gains: dict[str, float] | None = None
    verify: VerifySpec = field(default_factory=VerifySpec)
    source: Path | None = None
    u_limits: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.title, str) or len(self.title) > 200:
            raise SpecError("title", f"must be a string of at most 200 characters, "
                            f"got {self.title!r}"[:200])
        plant = _sub(self.plant, PlantSpec, "plant")
        info = PLANT_KINDS[plant.kind]
        req = _sub(self.requirements, Requirements, "requirements")
        ref = _sub(self.reference, ReferenceSpec, "reference")
        if ref is not None and ref.kind == "none":
            ref = None
        if ref is not None and not info.tracking:
            raise SpecError("reference", f"the {plant.kind} plant is designed for regulation "
                            "to 0; tracking is not supported (omit the table)")
        chain = plant.kind == "chain"
        controller, limits = _split_limits(self.controller, self.u_limits)
        if not (info.controller or chain) and controller is not None:
            raise SpecError("controller", "table is only for plant.kind = 'second_order' "
                            f"(sigma = lam*e1 + e2, rho_l of (23)) or 'chain' (lams), not "
                            f"{plant.kind!r}")
        ctrl = _sub(controller, ChainControllerSpec if chain else ControllerSpec,
                    "controller")
        if info.controller and ctrl is None:
            raise SpecError("controller.k_b", "is required")
        if req.rbar is None and info.rbar_default is None:
            raise SpecError("requirements.rbar", "is required")
        if plant.kind == "cascade":
            for name in ("kappa", "d1_bar", "d2_bar"):
                if getattr(req, name) is None:
                    raise SpecError(f"requirements.{name}", "is required")
            if not isinstance(req.kappa, float):
                raise SpecError("requirements.kappa", "the cascade's kappa is one number "
                                "(|f| <= kappa*||x||), not a table of levels")
            if req.d_bar is not None:
                raise SpecError("requirements.d_bar", "is only for the chain; the cascade "
                                "has d1_bar and d2_bar")
        elif chain:
            _check_chain(plant, req, ctrl)
        else:
            for name in ("kappa", "d1_bar", "d2_bar", "d_bar"):
                if getattr(req, name) is not None:
                    raise SpecError(f"requirements.{name}", f"is only for the cascade or the "
                                    f"chain, not {plant.kind!r}")
        design = _sub(self.design, DesignOptions, "design") or DesignOptions()
        gains = self.gains
        if gains is not None:
            t = _table(gains, "gains")
            gains = {n: t.number(n, positive=True) for n in _GAIN_NAMES}
            t.finish()
        ver = _sub(self.verify, VerifySpec, "verify") or VerifySpec()
        if ref is not None and ref.kind == "sinusoid":
            periods = ref.options["omega"] * ver.t_final / (2 * math.pi)
            if periods > LIMITS["periods"]:
                raise SpecError("reference.omega", f"{ref.options['omega']:g} rad/s over "
                                f"verify.t_final = {ver.t_final:g} s is {periods:.3g} periods; "
                                f"at most {LIMITS['periods']:g} (the solver resolves each)")
        for name, value in (("plant", plant), ("requirements", req), ("reference", ref),
                            ("controller", ctrl), ("design", design), ("gains", gains),
                            ("verify", ver), ("u_limits", limits)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "_bounds", _box_bounds(plant, req))
        if self.source is not None:
            object.__setattr__(self, "source", Path(self.source))

    # -- derived values ---------------------------------------------------------------

    @property
    def kind(self) -> str:
        """The plant kind."""
        return self.plant.kind

    @property
    def rbar(self) -> float:
        """r_bar, the bound on |rho|: ``requirements.rbar`` or the kind's default.

        For an expression, its sup over the box; the default is 1 for (21), 0.5 for
        the cascade (30) and 0.5*b_low for the chain.
        """
        return self._bounds["rbar"]

    @property
    def lumped_rbar(self) -> float:
        """The bound on the lumped term |rho/b| that (14)-(16) take.

        r_bar/b_low, or, when the input gain or r_bar is an expression of the
        plant's (shared) parameters, sup |r_bar(p)/b(p)| over the box, which
        is never larger (for the second-order loop this is the bound on p of
        (25), (26) by default; for the chain, on p of (31)).
        """
        return self._bounds["lumped"]

    def bound_args(self) -> dict[str, Any]:
        """Keyword arguments of the :mod:`robustpi.tuning` functions for this spec's bounds.

        ``rbar`` and ``b_low``, and ``lumped`` when the box gives a tighter bound
        on |rho/b| than r_bar/b_low (shared parameters).

        Examples
        --------
        >>> spec = DesignSpec(plant={"kind": "first_order", "rho": "0.5*sin(t)", "b": [0.8, 1]},
        ...                   requirements={"rbar": 0.5, "ybar": 0.01})
        >>> spec.bound_args()
        {'rbar': 0.5, 'b_low': 0.8}
        """
        out: dict[str, Any] = {"rbar": self.rbar, "b_low": self.plant.b_low}
        if self.lumped_rbar < self.rbar / self.plant.b_low:
            out["lumped"] = self.lumped_rbar
        return out

    @property
    def bounds_method(self) -> str:
        """How b_low, r_bar and the lumped bound were found (for reports)."""
        return self._bounds["method"]

    @property
    def ybar(self) -> float:
        """The target ultimate bound."""
        return self.requirements.ybar

    @property
    def stem(self) -> str:
        """File stem of the report: the spec file's name, or ``"design"``."""
        return self.source.stem if self.source else "design"

    # -- conversions ------------------------------------------------------------------

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str | Path | None = None) -> DesignSpec:
        """Validate a spec given as a dict (as read from TOML).

        Parameters
        ----------
        data : mapping
            The tables ``plant``, ``requirements`` and optionally ``title``,
            ``reference``, ``design``, ``controller``, ``gains``, ``verify``.
        source : path, optional
            Where it was read from.

        Returns
        -------
        DesignSpec

        Raises
        ------
        SpecError
            Naming the first offending key.

        Examples
        --------
        >>> DesignSpec.from_dict({"colour": "red"})
        Traceback (most recent call last):
        ...
        robustpi.design.errors.SpecError: key 'colour': unknown key (known keys here: controller, design, gains, plant, reference, requirements, title, verify)
        """  # noqa: E501
        t = _table(data, "")
        names = ("title", "plant", "requirements", "reference", "design", "controller",
                 "gains", "verify")
        values = {n: t.raw(n, None) for n in names}
        t.finish()
        for name in ("plant", "requirements"):
            if values[name] is None:
                raise SpecError(name, "table is required")
        values["title"] = values["title"] if values["title"] is not None else "robustpi design"
        values = {k: v for k, v in values.items() if v is not None}
        return cls(**values, source=Path(source) if source is not None else None)

    @classmethod
    def from_toml(cls, path: str | Path) -> DesignSpec:
        """Read and validate a TOML spec file.

        Parameters
        ----------
        path : path
            The spec file (a regular UTF-8 file of at most 1 MB).

        Returns
        -------
        DesignSpec

        Raises
        ------
        SpecError
            For an unreadable file, invalid TOML (key ``"<file>"``) or an
            invalid spec (the offending key).

        Examples
        --------
        >>> import pathlib, tempfile
        >>> path = pathlib.Path(tempfile.mkdtemp()) / "s.toml"
        >>> _ = path.write_text('[plant]\\nkind = "first_order"\\nrho = "sin(t)"\\n'
        ...                     '[requirements]\\nrbar = 1\\nybar = 0.01\\n')
        >>> DesignSpec.from_toml(path).stem
        's'
        """
        return cls.from_dict(read_toml(path), source=path)

    def to_dict(self) -> dict[str, Any]:
        """The spec as plain data (the inverse of :meth:`from_dict`; ``source`` left out)."""
        out: dict[str, Any] = {"title": self.title, "plant": self.plant.to_dict()}
        if self.reference is not None:
            out["reference"] = self.reference.to_dict()
        out["requirements"] = self.requirements.to_dict()
        design = self.design.to_dict()
        if design:
            out["design"] = design
        if self.controller is not None:
            out["controller"] = self.controller.to_dict()
        if self.u_limits is not None:
            out.setdefault("controller", {})["u_limits"] = list(self.u_limits)
        if self.gains is not None:
            out["gains"] = dict(self.gains)
        out["verify"] = self.verify.to_dict()
        return out

    def to_toml(self) -> str:
        """The spec as TOML text (:meth:`from_toml` reads it back exactly)."""
        return dumps(self.to_dict())

    def replace(self, **changes: Any) -> DesignSpec:
        """A copy with some tables replaced (validated again).

        Parameters
        ----------
        **changes : object
            New values by field name (``plant``, ``requirements``, ``title``,
            ``reference``, ``design``, ``controller``, ``gains``, ``verify``,
            ``source``), each a dataclass or a mapping as in the constructor.

        Returns
        -------
        DesignSpec
            The new, validated spec.

        Raises
        ------
        SpecError
            When the changed spec is invalid (naming the offending key).
        TypeError
            For a name that is not a field of the spec.

        Examples
        --------
        >>> spec = DesignSpec(plant={"kind": "first_order", "rho": "0.5*sin(t)"},
        ...                   requirements={"rbar": 0.5, "ybar": 0.01})
        >>> spec.replace(verify={"samples": 10}).verify.samples
        10
        """
        values = {f.name: getattr(self, f.name) for f in fields(self)} | changes
        return DesignSpec(**values)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DesignSpec):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(self.title)

    def __repr__(self) -> str:
        return (f"DesignSpec(title={self.title!r}, kind={self.kind!r}, rbar={self.rbar:g}, "
                f"ybar={self.ybar:g})")
