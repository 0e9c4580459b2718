"""The uncertain first-order plant (1): dy/dt = b*u + rho(y, t) (b = 1 in the paper).

The n = 1 case of the chain (:func:`robustpi.plants.chain`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import control as ct

from ..uncertainty import UncertainReal
from ._chain import chain_block
from .input_gain import StateGain

__all__ = ["first_order"]

Rho = Callable[[Any, float, Mapping[str, Any]], Any]


def first_order(
    rho: Rho,
    *,
    b: float | UncertainReal | StateGain | None = None,
    params: Mapping[str, Any] | None = None,
    name: str = "plant",
) -> ct.NonlinearIOSystem:
    """The scalar uncertain plant (1), dy/dt = b*u + rho(y, t), |rho| <= r_bar.

    Parameters
    ----------
    rho : callable ``rho(y, t, p) -> array``
        The perturbation. ``y`` is a scalar or an (N,) array, ``t`` a float
        and ``p`` the block's params without namespace (``p["a"]`` for
        ``params={"a": ...}``). It must broadcast over ``y`` and over (N,)
        parameter arrays, so the ensemble simulator can evaluate it.
    b : float, UncertainReal or StateGain, optional
        Input gain (default 1, the paper's plant). A number or
        :class:`~robustpi.uncertainty.UncertainReal` is stored as param
        ``"<name>.b"`` (domain "positive"); every admissible value must be
        positive (``b_low > 0``). A :class:`~robustpi.plants.StateGain`
        b(y, p) is evaluated on the state.
    params : mapping, optional
        Parameters of ``rho``. A value may be an
        :class:`~robustpi.uncertainty.UncertainReal`: the block's ``params``
        then hold its nominal value and ``block.uncertainty`` the set.
    name : str, default "plant"
        Block name and params namespace (keys are ``"<name>.<key>"``).

    Returns
    -------
    control.NonlinearIOSystem
        Input ``u``, output ``y``, state ``y``; attributes ``uncertainty``
        and ``info.input_gain`` (b_low, b_high).

    Raises
    ------
    ValueError
        If ``rho`` is not callable, b has a non-positive lower bound, or
        ``params`` contains ``b`` while ``b`` is given.

    Notes
    -----
    The plant of [1]_ has b = 1. With an input gain 0 < b_low <= b, the
    design uses b_low: (14) and (16) with r_bar/b_low and k = kd/(b_low*kp)
    (:func:`robustpi.tuning.design_first_order` with ``b``;
    :mod:`robustpi.plants.input_gain` states where b_high matters).

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> plant = rp.plants.first_order(lambda y, t, p: p["a"] * np.sin(t),
    ...                               params={"a": rp.UncertainReal(1.0, plusminus=0.5)})
    >>> plant.params
    {'plant.a': 1.0}
    >>> rp.plants.first_order(lambda y, t, p: 0.3 * np.sin(3 * t),
    ...                       b=rp.UncertainReal(1, range=(0.8, 1.2))).info.input_gain
    (0.8, 1.2)
    """
    if not callable(rho):
        raise ValueError(f"parameter 'rho' must be callable rho(y, t, p), got {rho!r}")

    def term(x, t, p):
        return rho(x[0], t, p)

    return chain_block(1, g={1: term}, gain=b, values=params, name=name)
