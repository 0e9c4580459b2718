"""Fixed-step integrators (classical RK4, forward Euler) for discontinuous loops.

The one fixed-step integrator of the package: the ensemble engine
(``method="RK4"``), :func:`robustpi.discontinuous.simulate_fixed_step` and
the plant integration of :func:`robustpi.sampled.simulate_sampled` all use it.

Adaptive implicit solvers (BDF, Radau) report success with wrong results on
sign()-type discontinuities; a fixed step that resolves the fastest loop
dynamics gives the chattering solution a sliding-mode or saturated controller
really produces. The step must satisfy the RK4 stability limit, roughly
``step * loop_gain < 2.78``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["fixed_step", "rk4"]


def fixed_step(
    fun: Callable[[float, np.ndarray], np.ndarray],
    timepts: np.ndarray,
    y0: np.ndarray,
    step: float,
    method: str = "rk4",
) -> np.ndarray:
    """Integrate dy/dt = fun(t, y) with fixed steps, sampled at ``timepts``.

    Each interval [t_i, t_{i+1}] is split into ceil((t_{i+1} - t_i) / step)
    equal steps, so the output times are hit exactly. Integration stops at
    the first output time where the state is not finite; the remaining
    columns are NaN, so callers can report where it diverged.

    Parameters
    ----------
    fun : callable ``fun(t, y) -> dy``
        Right-hand side on arrays of any shape (that of ``y0``).
    timepts : ndarray, shape (ntimes,)
        Increasing output times; the first is the initial time.
    y0 : ndarray
        Initial state.
    step : float
        Largest step, > 0.
    method : {"rk4", "euler"}
        Classical fourth-order Runge-Kutta, or forward Euler.

    Returns
    -------
    ndarray, shape y0.shape + (ntimes,)
        The solution at ``timepts``.

    Raises
    ------
    ValueError
        If ``step`` is not positive, ``timepts`` is not increasing or
        ``method`` is unknown.
    """
    if method not in ("rk4", "euler"):
        raise ValueError(f"parameter 'method' must be 'rk4' or 'euler', got {method!r}")
    if not np.isfinite(step) or step <= 0:
        raise ValueError(f"parameter 'step' must be positive and finite, got {step!r}")
    t = np.asarray(timepts, dtype=float)
    if t.ndim != 1 or np.any(np.diff(t) <= 0):
        raise ValueError("parameter 'timepts' must be a strictly increasing 1-D array")
    y = np.array(y0, dtype=float)
    out = np.full(y.shape + (t.size,), np.nan)
    out[..., 0] = y
    for i in range(t.size - 1):
        nsub = max(1, int(np.ceil((t[i + 1] - t[i]) / step - 1e-9)))
        h = (t[i + 1] - t[i]) / nsub
        for j in range(nsub):
            tk = t[i] + j * h
            k1 = fun(tk, y)
            if method == "euler":
                y = y + h * k1
                continue
            k2 = fun(tk + h / 2, y + h / 2 * k1)
            k3 = fun(tk + h / 2, y + h / 2 * k2)
            k4 = fun(tk + h, y + h * k3)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[..., i + 1] = y
        if not np.all(np.isfinite(y)):
            break
    return out


def rk4(
    fun: Callable[[float, np.ndarray], np.ndarray],
    timepts: np.ndarray,
    y0: np.ndarray,
    step: float,
) -> np.ndarray:
    """Classical RK4 with fixed steps: :func:`fixed_step` with ``method="rk4"``."""
    return fixed_step(fun, timepts, y0, step, "rk4")
