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

from ._validation import finite, positive, real_array
from .discontinuous import check_solver

__all__ = ["SOLVER_DEFAULTS", "simulate"]

SOLVER_DEFAULTS: dict[str, Any] = {"method": "LSODA", "rtol": 1e-8, "atol": 1e-10}

BLOWUP = 1e12
"""A state component beyond BLOWUP*max(1, |x0|) stops the run as diverged."""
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
        If the integration fails, the state diverges (exceeds
        :data:`BLOWUP` times max(1, |x0|), caught by a terminal event so that
        a finite escape cannot stall the solver) or returns non-finite values.
    ValueError
        For an unknown or non-finite params override, two blocks that share a
        params key (:func:`check_distinct_params`), a non-finite initial state
        or non-increasing ``timepts``.
    ValueError
        If ``sys`` contains a block marked ``discontinuous`` (sign-based
        baselines) and ``method`` is BDF, Radau or LSODA
        (:func:`robustpi.discontinuous.check_solver`; other methods warn).
    """
    check_solver(sys, method)  # refuses BDF/Radau/LSODA on sign() loops
    check_distinct_params(sys)
    params = check_overrides(sys, params)
    t = real_array("timepts", timepts)
    if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0):
        raise ValueError("parameter 'timepts' must be a strictly increasing 1-D array")
    x0 = real_array("initial_state", initial_state)
    for name, value in (("rtol", rtol), ("atol", atol)):
        positive(name, value)
    kwargs: dict[str, Any] = {"rtol": rtol, "atol": atol}
    if max_step is not None:
        kwargs["max_step"] = positive("max_step", max_step)
    scale = BLOWUP * max(1.0, float(np.max(np.abs(x0), initial=0.0)))

    def blowup(t: float, x: np.ndarray) -> float:
        return scale - float(np.max(np.abs(x)))

    blowup.terminal = True  # type: ignore[attr-defined]
    kwargs["events"] = blowup
    try:
        resp = ct.input_output_response(
            sys, t, inputs, x0, params=params, solve_ivp_method=method, solve_ivp_kwargs=kwargs
        )
    except RuntimeError as err:
        # python-control reports NaN signals as "algebraic loop detected"
        raise RuntimeError(
            f"simulation of {sys.name} failed (method={method}): the state diverged or a "
            f"signal became NaN ({err})"
        ) from err
    if resp.time[-1] < t[-1] - 1e-12 * max(1.0, abs(t[-1])):
        raise RuntimeError(
            f"simulation of {sys.name} diverged: |x| exceeded {scale:.3g} at "
            f"t = {resp.time[-1]:.6g} (method={method})"
        )
    if not (np.all(np.isfinite(resp.states)) and np.all(np.isfinite(resp.outputs))):
        raise RuntimeError(
            f"simulation of {sys.name} returned non-finite values (method={method})"
        )
    resp.plot_inputs = sys.ninputs > 0  # a closed loop with no inputs plots its outputs
    return resp


def check_distinct_params(sys: ct.NonlinearIOSystem) -> None:
    """Raise if two blocks of an interconnection define the same params key.

    ``control.interconnect`` merges every block's params into one dict, so
    two blocks created with the same name (e.g. two default ``"ctrl"``
    controllers) would silently share every value.
    """
    owner: dict[str, str] = {}
    for leaf in _leaves(sys):
        for key in getattr(leaf, "params", None) or {}:
            if key in owner:
                raise ValueError(
                    f"blocks '{owner[key]}' and '{leaf.name}' both define parameter '{key}': "
                    "give each block its own name (name=...) so their params stay apart"
                )
            owner[key] = leaf.name


def check_overrides(sys: ct.NonlinearIOSystem, params: Mapping[str, Any] | None) -> dict:
    """Validate simulation-time params: known keys, finite values."""
    params = dict(params or {})
    known = set(sys.params)
    for leaf in _leaves(sys):
        known |= set(getattr(leaf, "params", None) or {})
    for key, value in params.items():
        if key not in known:
            raise ValueError(
                f"parameter override '{key}' is not a parameter of {sys.name}; known: "
                f"{sorted(known)}"
            )
        if np.ndim(value) == 0 and not callable(value):
            finite(f"params['{key}']", value)
    return params


def _leaves(sys: Any):
    for sub in getattr(sys, "syslist", None) or [sys]:
        if sub is sys:
            yield sub
        else:
            yield from _leaves(sub)
