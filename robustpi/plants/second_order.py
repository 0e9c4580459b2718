"""The uncertain second-order plant (21): dx1/dt = x2, dx2/dt = rho(x, t) + b*u.

Sec. 3.1 of the paper asks |rho(x, t)| <= k_b + k_a*||x|| (22) and
0 < b_low <= b <= b_high. The block below takes rho as a function and b as a
number or an :class:`~robustpi.uncertainty.UncertainReal`; the pendulum of
Sec. 3.3 (:func:`robustpi.plants.pendulum_dc_motor`) is built on the same
private builder with its input gain named ``inv_J``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import control as ct

from .._params import local, namespaced, stack
from .._validation import finite
from ..uncertainty import UncertainReal, split_uncertain

__all__ = ["second_order"]

Rho2 = Callable[[Any, Any, float, Mapping[str, Any]], Any]
"""rho(x1, x2, t, p): the perturbation of (21), broadcasting over samples."""


def _input_gain(key: str, value: Any) -> float | UncertainReal:
    """Validate the input gain b of (21): every admissible value must be > 0."""
    if isinstance(value, UncertainReal):
        if not value.low > 0:
            raise ValueError(
                f"parameter '{key}' must satisfy 0 < b_low of (21), got b_low = {value.low:g} "
                f"({value!r})"
            )
        return value
    b = finite(key, value)
    if not b > 0:
        raise ValueError(f"parameter '{key}' must satisfy 0 < b_low of (21), got {b:g}")
    return b


def _build(
    rho: Rho2,
    gain_key: str,
    gain: Any,
    params: Mapping[str, Any] | None,
    name: str,
) -> ct.NonlinearIOSystem:
    """Block dx1 = x2, dx2 = rho(x1, x2, t, p) + p[gain_key]*u (shared builder)."""
    if not callable(rho):
        raise ValueError(f"parameter 'rho' must be callable rho(x1, x2, t, p), got {rho!r}")
    extra = dict(params or {})
    if gain_key in extra:
        raise ValueError(f"parameter 'params' must not contain '{gain_key}' (given separately)")
    for key, value in extra.items():
        if not isinstance(value, UncertainReal):
            extra[key] = finite(f"params['{key}']", value)
    values = {gain_key: _input_gain(gain_key, gain)} | extra
    nominal, uncertain = split_uncertain(name, values)
    keys = tuple(nominal)

    def updfcn(t, x, u, params):
        p = local(params, name, keys)
        return stack(x[1], rho(x[0], x[1], t, p) + p[gain_key] * u[0])

    def outfcn(t, x, u, params):
        return stack(x[0], x[1])

    sys = ct.NonlinearIOSystem(
        updfcn,
        outfcn,
        inputs=["u"],
        outputs=["x1", "x2"],
        states=["x1", "x2"],
        params=namespaced(name, nominal),
        name=name,
    )
    sys.uncertainty = uncertain
    return sys


def second_order(
    rho: Rho2,
    b: float | UncertainReal,
    *,
    params: Mapping[str, Any] | None = None,
    name: str = "plant",
) -> ct.NonlinearIOSystem:
    """The uncertain second-order plant (21).

    ::

        dx1/dt = x2
        dx2/dt = rho(x, t) + b*u,   |rho| <= k_b + k_a*||x|| (22),  0 < b_low <= b <= b_high

    Parameters
    ----------
    rho : callable ``rho(x1, x2, t, p) -> array``
        The perturbation. ``x1``, ``x2`` are scalars or (N,) arrays, ``t`` a
        float and ``p`` the block's params without namespace (``p["b"]`` and
        the keys of ``params``). It must broadcast over (N,) states and
        parameter arrays (the ensemble simulator stacks samples). Whether it
        obeys (22) is the caller's statement; the block does not check it.
    b : float or UncertainReal
        Input gain, stored as param ``"<name>.b"``; every admissible value
        must be positive (``b_low > 0``).
    params : mapping, optional
        Parameters of ``rho``. Values may be :class:`UncertainReal`; the
        block's ``params`` then hold the nominal value and
        ``block.uncertainty`` the set (keys ``"<name>.<key>"``), so a sweep
        overrides them by name.
    name : str, default "plant"
        Block name and params namespace.

    Returns
    -------
    control.NonlinearIOSystem
        Input ``u``; outputs and states ``x1``, ``x2``; attribute
        ``uncertainty`` (an :class:`~robustpi.UncertainSet`).

    Raises
    ------
    ValueError
        If ``b`` (or its lower limit) is not > 0, a param is NaN/inf, or
        ``rho`` is not callable.

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> plant = rp.plants.second_order(
    ...     lambda x1, x2, t, p: p["a"] * np.sin(x1) + 0.3 * np.cos(t),
    ...     rp.UncertainReal(1.0, plusminus=0.5), params={"a": 0.5})
    >>> plant.params
    {'plant.b': 1.0, 'plant.a': 0.5}
    >>> plant.uncertainty.names
    ['plant.b']
    """
    return _build(rho, "b", b, params, name)
