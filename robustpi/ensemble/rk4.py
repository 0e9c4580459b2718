"""Fixed-step classical Runge-Kutta (RK4) for discontinuous controllers.

Adaptive implicit solvers (BDF, Radau) report success with wrong results on
sign()-type discontinuities; a fixed step that resolves the fastest loop
dynamics gives the chattering solution a sliding-mode or saturated controller
really produces. The step must satisfy the RK4 stability limit, roughly
``step * loop_gain < 2.78``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["rk4"]


def rk4(
    fun: Callable[[float, np.ndarray], np.ndarray],
    timepts: np.ndarray,
    y0: np.ndarray,
    step: float,
) -> np.ndarray:
    """Integrate dy/dt = fun(t, y) with fixed RK4 steps, sampled at ``timepts``.

    Each interval [t_i, t_{i+1}] is split into ceil((t_{i+1} - t_i) / step)
    equal steps, so the output times are hit exactly.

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

    Returns
    -------
    ndarray, shape y0.shape + (ntimes,)
        The solution at ``timepts``.

    Raises
    ------
    ValueError
        If ``step`` is not positive or ``timepts`` is not increasing.
    """
    if not np.isfinite(step) or step <= 0:
        raise ValueError(f"parameter 'step' must be positive and finite, got {step!r}")
    t = np.asarray(timepts, dtype=float)
    if t.ndim != 1 or np.any(np.diff(t) <= 0):
        raise ValueError("parameter 'timepts' must be a strictly increasing 1-D array")
    y = np.array(y0, dtype=float)
    out = np.empty(y.shape + (t.size,))
    out[..., 0] = y
    for i in range(t.size - 1):
        nsub = max(1, int(np.ceil((t[i + 1] - t[i]) / step - 1e-9)))
        h = (t[i + 1] - t[i]) / nsub
        tk = t[i]
        for j in range(nsub):
            tk = t[i] + j * h
            k1 = fun(tk, y)
            k2 = fun(tk + h / 2, y + h / 2 * k1)
            k3 = fun(tk + h / 2, y + h / 2 * k2)
            k4 = fun(tk + h, y + h * k3)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[..., i + 1] = y
    return out
