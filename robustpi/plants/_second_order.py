"""The uncertain second-order plant (21): dx1/dt = x2, dx2/dt = rho(x, t) + b*u.

Sec. 3.1 of the paper asks |rho(x, t)| <= k_b + k_a*||x|| (22) and
0 < b_low <= b <= b_high. The block below takes rho as a function and b as a
number, an :class:`~robustpi.uncertainty.UncertainReal` or a
:class:`~robustpi.plants.StateGain`; it is the chain of order 2
(:func:`robustpi.plants.chain`). The pendulum of
Sec. 3.3 (:func:`robustpi.plants.pendulum_dc_motor`) is built on the same
private builder with its input gain named ``inv_J``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import control as ct

from .._validation import finite, mapping
from ..uncertainty import UncertainReal
from ._chain import chain_block
from .input_gain import StateGain

__all__ = ["second_order"]

Rho2 = Callable[[Any, Any, float, Mapping[str, Any]], Any]
"""rho(x1, x2, t, p): the perturbation of (21), broadcasting over samples."""


def _build(
    rho: Rho2,
    gain_key: str,
    gain: Any,
    params: Mapping[str, Any] | None,
    name: str,
) -> ct.NonlinearIOSystem:
    """Block dx1 = x2, dx2 = p[gain_key]*u + rho(x1, x2, t, p): the chain of order 2."""
    if not callable(rho):
        raise ValueError(f"parameter 'rho' must be callable rho(x1, x2, t, p), got {rho!r}")
    extra = mapping("params", params)
    if gain_key in extra:
        raise ValueError(f"parameter 'params' must not contain '{gain_key}' (given separately)")
    for key, value in extra.items():
        if not isinstance(value, UncertainReal):
            extra[key] = finite(f"params['{key}']", value)

    def term(x, t, p):
        return rho(x[0], x[1], t, p)

    return chain_block(2, g={2: term}, gain_key=gain_key, gain=gain, values=extra, name=name)


def second_order(
    rho: Rho2,
    b: float | UncertainReal | StateGain,
    *,
    params: Mapping[str, Any] | None = None,
    name: str = "plant",
) -> ct.NonlinearIOSystem:
    """The uncertain second-order plant (21).

    Parameters
    ----------
    rho : callable ``rho(x1, x2, t, p) -> array``
        The perturbation. ``x1``, ``x2`` are scalars or (N,) arrays, ``t`` a
        float and ``p`` the block's params without namespace (``p["b"]`` and
        the keys of ``params``). It must broadcast over (N,) states and
        parameter arrays (the ensemble simulator stacks samples). Whether it
        obeys (22) is the caller's statement; the block does not check it.
    b : float, UncertainReal or StateGain
        Input gain, stored as param ``"<name>.b"`` (domain "positive") when
        a number or UncertainReal; every admissible value must be positive
        (``b_low > 0``). A :class:`~robustpi.plants.StateGain` b(x, p) is
        evaluated on the state ``x`` (shape (2,) or (2, N)).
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

    Notes
    -----
    The plant of Sec. 3.1 of [1]_, with the bound (22)::

        dx1/dt = x2
        dx2/dt = rho(x, t) + b*u,   |rho| <= k_b + k_a*||x|| (22),  0 < b_low <= b <= b_high

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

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
