"""The loops many test files build, in one place (the paper's gains from robustpi.paper).

* :func:`first_order_loop`: plant (1), dy/dt = b*u + rho(y, t), under the robust PI (13) or
  (19), with Example 1's gains unless told otherwise;
* :func:`example1_tracking`: Example 1 (Sec. 2) tracking sin(t/2) with an uncertain amplitude
  a of its rho = a*sin(t/4) + sin(y), output e = y - r.

Loops a single test file needs stay in that file; :mod:`shipped_loops` holds every loop the
package ships.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import control as ct
import numpy as np

import robustpi as rp
from robustpi.paper import example1


def sine_rho(y: Any, t: Any, p: Mapping[str, Any]) -> Any:
    """rho = a*sin(t) + 0.3*sin(y): bounded, state- and time-dependent (a = 0.5 by default)."""
    return p["a"] * np.sin(t) + 0.3 * np.sin(y)


def first_order_loop(
    rho: Callable[..., Any] = sine_rho,
    *,
    gains: rp.RobustPIGains = example1.GAINS,
    params: Mapping[str, Any] | None = None,
    b: Any = None,
    rho_u: Any = None,
    outputs: Sequence[str] | None = ("y", "u"),
    name: str | None = None,
) -> ct.InterconnectedSystem:
    """Plant (1) with ``rho`` under the robust PI (13) (or (19) with ``rho_u``); no inputs.

    Outputs ``plant.y`` and ``ctrl.u``, named ``outputs`` (python-control's labels with
    ``outputs=None``); states ``plant_y``, ``ctrl_z``. With the default ``rho`` the plant's
    params default to ``{"a": 0.5}``.
    """
    if params is None and rho is sine_rho:
        params = {"a": 0.5}
    plant_kw: dict[str, Any] = {"params": params}
    if b is not None:
        plant_kw["b"] = b
    plant = rp.plants.first_order(rho, **plant_kw)
    ctrl = rp.controllers.robust_pi(gains, rho_u=rho_u)
    return ct.interconnect([plant, ctrl], inplist=[], outlist=["plant.y", "ctrl.u"],
                           outputs=None if outputs is None else list(outputs), name=name)


def example1_tracking(
    a: rp.UncertainReal, outputs: Sequence[str] = ("e", "y", "u")
) -> ct.InterconnectedSystem:
    """Example 1 tracking sin(t/2), rho = a*sin(t/4) + sin(y) with the uncertain ``a``.

    Outputs among ``e`` (= y - r), ``y`` and ``u``, in the order of ``outputs``; states
    ``plant_y``, ``ctrl_z``; the loop is named ``example1``.
    """
    plant = rp.plants.first_order(lambda y, t, p: p["a"] * np.sin(t / 4) + np.sin(y),
                                  params={"a": a})
    ctrl = rp.controllers.robust_pi(example1.GAINS, reference=True)
    ref = rp.reference.sinusoid(1.0, 0.5)
    signals = {"e": ["plant.y", "-ref.r"], "y": "plant.y", "u": "ctrl.u"}
    return ct.interconnect([plant, ctrl, ref], inplist=[],
                           outlist=[signals[o] for o in outputs], outputs=list(outputs),
                           name="example1")
