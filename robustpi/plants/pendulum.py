"""The pendulum attached to a DC motor of the paper's numerical example (Sec. 3.3).

::

    dx1/dt = x2
    dx2/dt = (1/J)*u - (M*g*L/(2J))*sin(x1) + rho(t)

x1 is the pendulum angle [rad], x2 its angular velocity, u the motor torque.
The paper assumes 1/J = 0.8 +- 0.2, MgL/(2J) = 1 +- 0.25 and
rho(t) = 1 + 0.1*sin(t/5). It is plant (21) with b = 1/J and
rho(x, t) = -(MgL/(2J))*sin(x1) + rho(t), which obeys (22) with
k_b = 1.25 + 1.1 = 2.35 and k_a = 0.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import control as ct
import numpy as np

from .._validation import mapping
from ..uncertainty import UncertainReal
from ._second_order import _build

__all__ = ["pendulum_dc_motor", "PAPER_DISTURBANCE"]

Disturbance = Callable[[float, Mapping[str, Any]], Any]

PAPER_DISTURBANCE = {"rho_mean": 1.0, "rho_amp": 0.1, "rho_freq": 0.2}
"""Params of the default disturbance rho(t) = rho_mean + rho_amp*sin(rho_freq*t)
(the paper's 1 + 0.1*sin(t/5))."""


def _paper_rho(t: float, p: Mapping[str, Any]) -> Any:
    return p["rho_mean"] + p["rho_amp"] * np.sin(p["rho_freq"] * t)


def pendulum_dc_motor(
    *,
    inv_J: float | UncertainReal | None = None,
    mgl_2j: float | UncertainReal | None = None,
    rho: Disturbance | None = None,
    params: Mapping[str, Any] | None = None,
    name: str = "plant",
) -> ct.NonlinearIOSystem:
    """The uncertain pendulum on a DC motor of Sec. 3.3.

    Parameters
    ----------
    inv_J : float or UncertainReal, optional
        1/J, the input gain b of (21). Default ``UncertainReal(0.8,
        plusminus=0.2)`` as in the paper. Must be > 0 (also its lower limit).
    mgl_2j : float or UncertainReal, optional
        MgL/(2J). Default ``UncertainReal(1.0, plusminus=0.25)``.
    rho : callable ``rho(t, p) -> array``, optional
        The bounded disturbance; ``p`` holds the block's params without
        namespace. Default: the paper's rho(t) = 1 + 0.1*sin(t/5), written as
        ``rho_mean + rho_amp*sin(rho_freq*t)`` with those three keys in the
        block's params (:data:`PAPER_DISTURBANCE`), so they can be overridden.
    params : mapping, optional
        Extra params for a custom ``rho`` (may hold UncertainReal), or
        overrides of :data:`PAPER_DISTURBANCE` for the default one.
    name : str, default "plant"
        Block name and params namespace.

    Returns
    -------
    control.NonlinearIOSystem
        Input ``u``; outputs and states ``x1`` (angle) and ``x2`` (velocity);
        params ``"<name>.inv_J"``, ``"<name>.mgl_2j"`` at their nominal values
        plus the disturbance params; ``uncertainty`` holds the uncertain ones
        (by default the paper's box with four corners).

    Raises
    ------
    ValueError
        If ``rho`` is given but not callable; ``params`` contains ``mgl_2j``
        or ``inv_J`` (given separately); a param value is not finite (or an
        UncertainReal); ``inv_J`` or its lower limit is not > 0 (b_low > 0 of
        (21)); or ``name`` is not a nonempty string.

    Examples
    --------
    >>> import robustpi as rp
    >>> plant = rp.plants.pendulum_dc_motor()
    >>> plant.params["plant.inv_J"], plant.params["plant.mgl_2j"]
    (0.8, 1.0)
    >>> corners = plant.uncertainty.vertices()
    >>> [round(float(v), 12) for v in corners["plant.inv_J"]]
    [0.6, 0.6, 1.0, 1.0]
    """
    inv_J = UncertainReal(0.8, plusminus=0.2) if inv_J is None else inv_J
    mgl_2j = UncertainReal(1.0, plusminus=0.25) if mgl_2j is None else mgl_2j
    if rho is None:
        rho = _paper_rho
        extra: dict[str, Any] = dict(PAPER_DISTURBANCE) | mapping("params", params)
    elif callable(rho):
        extra = mapping("params", params)
    else:
        raise ValueError(f"parameter 'rho' must be callable rho(t, p), got {rho!r}")
    if "mgl_2j" in extra:
        raise ValueError("parameter 'params' must not contain 'mgl_2j' (given separately)")
    disturbance = rho

    def total(x1: Any, x2: Any, t: float, p: Mapping[str, Any]) -> Any:
        return -p["mgl_2j"] * np.sin(x1) + disturbance(t, p)

    return _build(total, "inv_J", inv_J, {"mgl_2j": mgl_2j} | extra, name)
