"""The uncertain first-order plant (1): dy/dt = u + rho(y, t)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import control as ct

from .._params import local, namespaced, stack
from ..uncertainty import split_uncertain

__all__ = ["first_order"]

Rho = Callable[[Any, float, Mapping[str, Any]], Any]


def first_order(
    rho: Rho,
    *,
    params: Mapping[str, Any] | None = None,
    name: str = "plant",
) -> ct.NonlinearIOSystem:
    """The scalar uncertain plant (1), dy/dt = u + rho(y, t), |rho| <= r_bar.

    Parameters
    ----------
    rho : callable ``rho(y, t, p) -> array``
        The perturbation. ``y`` is a scalar or an (N,) array, ``t`` a float
        and ``p`` the block's params without namespace (``p["a"]`` for
        ``params={"a": ...}``). It must broadcast over ``y`` and over (N,)
        parameter arrays, so the ensemble simulator can evaluate it.
    params : mapping, optional
        Parameters of ``rho``. A value may be an
        :class:`~robustpi.uncertainty.UncertainReal`: the block's ``params``
        then hold its nominal value and ``block.uncertainty`` the set.
    name : str, default "plant"
        Block name and params namespace (keys are ``"<name>.<key>"``).

    Returns
    -------
    control.NonlinearIOSystem
        Input ``u``, output ``y``, state ``y``; attribute ``uncertainty``.

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> plant = rp.plants.first_order(lambda y, t, p: p["a"] * np.sin(t),
    ...                               params={"a": rp.UncertainReal(1.0, plusminus=0.5)})
    >>> plant.params
    {'plant.a': 1.0}
    """
    if not callable(rho):
        raise ValueError(f"parameter 'rho' must be callable rho(y, t, p), got {rho!r}")
    nominal, uncertain = split_uncertain(name, params)
    keys = tuple(nominal)

    def updfcn(t, x, u, params):
        y = x[0]
        return stack(u[0] + rho(y, t, local(params, name, keys)))

    def outfcn(t, x, u, params):
        return x[0:1]

    sys = ct.NonlinearIOSystem(
        updfcn,
        outfcn,
        inputs=["u"],
        outputs=["y"],
        states=["y"],
        params=namespaced(name, nominal),
        name=name,
    )
    sys.uncertainty = uncertain
    return sys
