"""Simulation with deliberately chosen solver settings.

``control.input_output_response`` defaults to scipy's RK45 with rtol 1e-3,
which gives visibly wrong trajectories for the steep gamma(L*y) of these
controllers (the loop gain near the origin is kp*L*gamma'(0), 150 in
Example 1 and about 2300 in Example 2). LSODA switches between a non-stiff
Adams and a stiff BDF method by itself and is accurate for the smooth
robust PI loops at rtol 1e-8. Discontinuous controllers (sign()) need a
fixed-step or event-aware method instead; scipy's BDF and Radau report
success with wrong results on them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import control as ct
import numpy as np

from .discontinuous import check_solver

__all__ = ["SOLVER_DEFAULTS", "simulate"]

SOLVER_DEFAULTS: dict[str, Any] = {"method": "LSODA", "rtol": 1e-8, "atol": 1e-10}
"""Solver settings used by :func:`simulate` and the examples."""


def simulate(
    sys: ct.NonlinearIOSystem,
    timepts: Any,
    initial_state: Any = 0.0,
    *,
    inputs: Any = 0.0,
    params: Mapping[str, Any] | None = None,
    method: str = SOLVER_DEFAULTS["method"],
    rtol: float = SOLVER_DEFAULTS["rtol"],
    atol: float = SOLVER_DEFAULTS["atol"],
    max_step: float | None = None,
) -> ct.TimeResponseData:
    """Simulate ``sys`` with ``control.input_output_response`` and check the result.

    Parameters
    ----------
    sys : control.NonlinearIOSystem
        A block or an interconnection.
    timepts : array_like
        Output times (also the integration span).
    initial_state : array_like, default 0
        Initial state (python-control's ``initial_state``).
    inputs : array_like, default 0
        External inputs, as in python-control.
    params : mapping, optional
        Parameter overrides (namespaced keys such as ``"ctrl.kp"``).
    method, rtol, atol : solver settings
        Passed to :func:`scipy.integrate.solve_ivp`; LSODA, 1e-8 and 1e-10 by
        default (module docstring).
    max_step : float, optional
        Largest step; by default unlimited except by the tolerances.

    Returns
    -------
    control.TimeResponseData

    Raises
    ------
    RuntimeError
        If the integration fails or returns non-finite values.
    ValueError
        If ``sys`` contains a block marked ``discontinuous`` (sign-based
        baselines) and ``method`` is BDF, Radau or LSODA
        (:func:`robustpi.discontinuous.check_solver`; other methods warn).
    """
    check_solver(sys, method)  # refuses BDF/Radau/LSODA on sign() loops
    kwargs: dict[str, Any] = {"rtol": rtol, "atol": atol}
    if max_step is not None:
        kwargs["max_step"] = max_step
    resp = ct.input_output_response(
        sys,
        timepts,
        inputs,
        initial_state,
        params=params,
        solve_ivp_method=method,
        solve_ivp_kwargs=kwargs,
    )
    if not (np.all(np.isfinite(resp.states)) and np.all(np.isfinite(resp.outputs))):
        raise RuntimeError(
            f"simulation of {sys.name} returned non-finite values (method={method})"
        )
    return resp
