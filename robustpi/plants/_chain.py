"""The chain of integrators of order n, the one definition behind every plant of the paper.

::

    x_i' = x_(i+1) + f_i(x) + d_i(t)      (i < n)
    x_n' = b(x) u + f_n(x) + d_n(t)
    |f_i(x)| <= kappa_i ||x||,  |d_i(t)| <= d_bar_i,  0 < b_low <= b <= b_high

Any subset of the f_i and d_i may be nonzero. n = 1 is plant (1)
(dy/dt = b u + rho, :func:`~robustpi.plants.first_order`), n = 2 is (21)
(:func:`~robustpi.plants.second_order`), and n = 4 with only f_2, d_2 and d_4
nonzero is the cascade (30) (:func:`~robustpi.plants.cascade4`, f_2 = f,
d_2 = d1, d_4 = d2). The terms f_i, d_i at levels i < n are *mismatched* (not
in the range of u): the sliding variable cannot reject them, and the reduced
dynamics (34) of :mod:`robustpi.tuning.lyapunov` must absorb them. f_n, d_n
are matched: rho_l of (31) dominates them.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import control as ct
import numpy as np

from .._params import floats, local, namespaced, stack
from .._validation import chain_level, declare_domains
from ..blockinfo import declare
from ..uncertainty import UncertainReal, split_uncertain
from .input_gain import StateGain, check_input_gain, gain_bounds

__all__ = ["chain", "MAX_ORDER", "StateFn", "TimeFn"]

StateFn = Callable[[np.ndarray, Mapping[str, Any]], Any]
"""f_i(x, p): x of shape (n,) or (n, N), p the block's params unprefixed."""

TimeFn = Callable[[float, Mapping[str, Any]], Any]
"""d_i(t, p): a bounded perturbation."""

TermFn = Callable[[np.ndarray, float, Mapping[str, Any]], Any]
"""g_i(x, t, p): a general known-structure term (used by plant (1) and (21))."""


def _levels(name: str, value: Any, n: int) -> dict[int, Any]:
    """{level: callable} from a mapping {level: fn} or a sequence of n entries (None = 0)."""
    if value is None:
        return {}
    if callable(value):
        raise ValueError(
            f"parameter '{name}' must map levels 1..{n} to callables (or be a sequence of "
            f"{n} callables or None), got a single callable; use {{{n}: fn}} for level {n}"
        )
    if isinstance(value, Mapping):
        items = dict(value)
    elif isinstance(value, Sequence) and not isinstance(value, (str, bytes)):
        if len(value) != n:
            raise ValueError(
                f"parameter '{name}' must have n = {n} entries (levels 1..{n}), got {len(value)}"
            )
        items = {i + 1: fn for i, fn in enumerate(value) if fn is not None}
    else:
        raise ValueError(f"parameter '{name}' must be a mapping or a sequence, got {value!r}")
    out: dict[int, Any] = {}
    for key, fn in items.items():
        level = chain_level(name, key, n)
        if fn is None:
            continue
        if not callable(fn):
            raise ValueError(f"parameter '{name}[{level}]' must be callable, got {fn!r}")
        out[level] = fn
    return out


MAX_ORDER = 64
"""Largest chain order a block is built for (a larger n is a typo, and would take minutes)."""


def _order(n: Any) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= MAX_ORDER:
        raise ValueError(
            f"parameter 'n' must be an integer from 1 to {MAX_ORDER} (the chain's order), "
            f"got {n!r}"
        )
    return int(n)


def chain_block(
    n: int,
    *,
    f: Mapping[int, StateFn] | None = None,
    d: Mapping[int, TimeFn] | None = None,
    g: Mapping[int, TermFn] | None = None,
    gain_key: str = "b",
    gain: Any = None,
    values: Mapping[str, Any] | None = None,
    states: Sequence[str] | None = None,
    name: str = "plant",
) -> ct.NonlinearIOSystem:
    """Build the chain block (the builder every plant factory of the package calls).

    x_i' = x_(i+1) [+ f_i(x, p)] [+ d_i(t, p)] [+ g_i(x, t, p)] for i < n and
    x_n' = b u [+ ...] likewise, each term added only when given (so the
    floating-point sums are those of the paper's formulas).

    Parameters
    ----------
    n : int
        Order, >= 1.
    f, d, g : mapping of level (1..n) to callable, optional
        Terms f_i(x, p), d_i(t, p) and g_i(x, t, p).
    gain_key : str, default "b"
        Param name of the input gain.
    gain : float, UncertainReal, StateGain or None
        The input gain; None is the unit gain of (1) and (30), not stored.
    values : mapping, optional
        The block's other params (UncertainReal allowed), unprefixed.
    states : sequence of str, optional
        State and output names; default ``y`` for n = 1, ``x1..xn`` otherwise.
    name : str
        Block name and params namespace.

    Returns
    -------
    control.NonlinearIOSystem
        As :func:`chain`.

    Raises
    ------
    ValueError
        If n < 1, the gain is invalid or ``values`` contains ``gain_key``.
    """
    n = _order(n)
    f, d, g = dict(f or {}), dict(d or {}), dict(g or {})
    states = (["y"] if n == 1 else [f"x{i}" for i in range(1, n + 1)]) if states is None \
        else list(states)
    if values is not None and not isinstance(values, Mapping):
        raise ValueError(
            f"parameter 'params' must be a mapping of parameter names to values, got {values!r}"
        )
    extra = dict(values or {})
    state_gain: StateGain | None = None
    if gain is not None:
        if gain_key in extra:
            raise ValueError(
                f"parameter 'params' must not contain '{gain_key}' (the input gain is given "
                "separately)"
            )
        gain = check_input_gain(gain_key, gain)
        if isinstance(gain, StateGain):
            state_gain = gain
        else:
            extra = {gain_key: gain} | extra
    nominal, uncertain = split_uncertain(name, extra)
    keys = tuple(nominal)
    stored_gain = gain is not None and state_gain is None
    levels = [
        (f.get(i), d.get(i), g.get(i)) for i in range(1, n + 1)
    ]

    def updfcn(t, x, u, params):
        p = local(params, name, keys)
        if state_gain is not None:
            head = state_gain(x, p) * u[0]
        elif stored_gain:
            head = p[gain_key] * u[0]
        else:
            head = u[0]
        rows = []
        for i, (fi, di, gi) in enumerate(levels):
            out = x[i + 1] if i < n - 1 else head
            if fi is not None:
                out = out + fi(x, p)
            if di is not None:
                out = out + di(t, p)
            if gi is not None:
                out = out + gi(x, t, p)
            rows.append(out)
        return stack(*rows)

    def outfcn(t, x, u, params):
        return floats(x)[0:n]

    sys = ct.NonlinearIOSystem(
        updfcn,
        outfcn,
        inputs=["u"],
        outputs=states,
        states=states,
        params=namespaced(name, nominal),
        name=name,
    )
    sys.uncertainty = uncertain
    declare(sys, order=n, input_gain=(1.0, 1.0) if gain is None else gain_bounds(gain, gain_key),
            levels={"f": sorted(f), "d": sorted(d)})
    if stored_gain:
        declare_domains(sys, {f"{name}.{gain_key}": "positive"})
    return sys


def chain(
    n: int,
    f: Mapping[int, StateFn] | Sequence[StateFn | None] | None = None,
    d: Mapping[int, TimeFn] | Sequence[TimeFn | None] | None = None,
    b: float | UncertainReal | StateGain = 1.0,
    *,
    params: Mapping[str, Any] | None = None,
    name: str = "plant",
) -> ct.NonlinearIOSystem:
    """The uncertain chain of integrators of order n (module docstring).

    Parameters
    ----------
    n : int
        Order, >= 1. n = 1 is plant (1), n = 2 is (21), n = 4 with f_2, d_2,
        d_4 is (30).
    f : mapping {level: f_i(x, p)} or sequence of n callables or None, optional
        The state-dependent terms; x has shape (n,) or (n, N) (rows
        x1..xn) and p the block's params unprefixed. Each must broadcast
        over samples; |f_i| <= kappa_i*||x|| is the caller's statement (the
        tuning functions take the kappa_i). Missing levels are zero.
    d : mapping {level: d_i(t, p)} or sequence of n callables or None, optional
        The bounded perturbations |d_i| <= d_bar_i. Missing levels are zero.
    b : float, UncertainReal or StateGain, default 1
        Input gain; a number or UncertainReal is stored as param
        ``"<name>.b"`` (domain "positive"); a
        :class:`~robustpi.plants.StateGain` b(x, p) is evaluated on the
        state and its declared bounds are kept. ``sys.info.input_gain`` is
        (b_low, b_high) (:mod:`robustpi.plants.input_gain` says where each
        bound enters).
    params : mapping, optional
        Params of the f_i, d_i (UncertainReal allowed: ``sys.uncertainty``).
    name : str, default "plant"
        Block name and params namespace.

    Returns
    -------
    control.NonlinearIOSystem
        Input ``u``; states and outputs ``x1..xn`` (``y`` when n = 1);
        attribute ``uncertainty``; ``info.order``, ``info.input_gain``, ``info.levels``.

    Raises
    ------
    ValueError
        If n < 1 or not an integer, f or d has the wrong length or a level
        outside 1..n or a non-callable entry, b has a non-positive lower
        bound, or params contains ``b``.

    Notes
    -----
    The generalisation of (21) and (30) of [1]_ to any order n::

        x_i' = x_(i+1) + f_i(x) + d_i(t)   (i < n),   x_n' = b u + f_n(x) + d_n(t)

    The conditions the generalisation needs are in ``docs/notes.rst``,
    "Chains of any order and input gains".

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> plant = rp.plants.chain(3, f={2: lambda x, p: p["k"] * np.sin(x[0])},
    ...                         d={3: lambda t, p: 0.1 * np.cos(t)},
    ...                         b=rp.UncertainReal(1.0, range=(0.8, 1.2)), params={"k": 0.05})
    >>> plant.state_labels, plant.params, plant.info.input_gain
    (['x1', 'x2', 'x3'], {'plant.b': 1.0, 'plant.k': 0.05}, (0.8, 1.2))
    """
    n = _order(n)
    return chain_block(
        n, f=_levels("f", f, n), d=_levels("d", d, n), gain=b, values=params, name=name
    )
