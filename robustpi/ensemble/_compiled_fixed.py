"""Fixed-step RK4 and Euler segments in one compiled call over the tape VM.

:class:`robustpi.ensemble.driver._Fixed` steps a segment of grid points
``[a, b)`` (every interval and its equal substeps, no longer than the solver's
step) with four right-hand-side calls per RK4 step from Python. When the
loop's right-hand side is a tape (:mod:`robustpi.ensemble._tape`, the traced
block functions as data), :func:`kernel` does the same steps in one numba
call: each stage is ``_tape.evaluate`` on the stage's state, the same
operations in the same order as the Python stepping
(``k2 += k3; k2 *= 2; k1 += k2; k1 += k4; k1 *= h/6; X = X + k1``), so the
results agree with it bit for bit. States, block outputs and inputs are
recorded at the output indices from the first stage of a step, as the
Python stepping records them; the divergence test runs at the same grid
points and the kernel returns where it failed, so the driver raises the
same error. The inputs at every stage time of the segment come in one array
(the input function evaluated once, vectorised, on all of them).

The kernel is compiled once per install (numba's on-disk cache): a loop is
data (the tape's code and constants, its params and held outputs), never a
compile.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np

from . import _numba, _sample_bdf, _tape

__all__ = ["kernel", "stage_times", "substeps", "warm"]

_SOURCES = (Path(__file__), Path(_tape.__file__))
"""The files whose text the compiled kernel depends on (this one and the VM)."""

_KERNEL: list[Any] = []


def kernel() -> Any:
    """The compiled segment kernel (:func:`_segment`), made once per process.

    numba's disk cache keeps it across processes, stamped with the text of this module and
    of the VM (:func:`robustpi.ensemble._sample_bdf._jit`), so a change of either compiles
    it again, and nothing else ever does.

    Returns
    -------
    numba dispatcher
        ``kernel()(code, consts, grid, outidx, nsub, m, a, b, rk4, X, E, H, P, Y_inst,
        use_inst, states_t, signals_t, E_t, has_e, scale, R) -> int``.

    Examples
    --------
    >>> kernel() is kernel()
    True
    """
    if not _KERNEL:
        _tape.load()  # the VM's evaluate, numba's, which the kernel calls (compiled into it)
        h = hashlib.sha256()
        try:
            for path in _SOURCES:
                h.update(path.read_bytes())
            digest: str | None = h.hexdigest()
        except OSError:  # pragma: no cover - a package without its sources
            digest = None
        _KERNEL.append(_sample_bdf._jit(_segment, digest))
    return _KERNEL[0]


def _segment(code, consts, grid, outidx, nsub, m, a, b, rk4, X, E, H, P, Y_inst, use_inst,
            states_t, signals_t, E_t, has_e, scale, R):  # pragma: no cover - compiled
    """Advance X (n, N) in place over the grid intervals [a, b); -1, or the interval whose
    end state failed the divergence test (|x| < scale, tested where the Python stepping
    tests it: every 64th interval and every interval of several steps).

    ``nsub[g]`` is the number of steps of interval g, ``E[m]`` the inputs (ne, 1) at the
    first stage time of the segment (:func:`stage_times` order), ``E[0]`` of shape (0, 1)
    when the loop has none (``has_e`` False)."""
    n, N = X.shape
    ny = signals_t.shape[1]
    ne = E.shape[1]
    T = np.empty(0)
    k1 = np.empty((n, N))
    k2 = np.empty((n, N))
    k3 = np.empty((n, N))
    k4 = np.empty((n, N))
    Xs = np.empty((n, N))
    Y = np.empty((ny, N))
    for g in range(a, b):
        tg = grid[g]
        i_out = outidx[g]
        ns = nsub[g]
        h = (grid[g + 1] - tg) / ns
        h2 = h / 2
        h6 = h / 6
        for j in range(ns):
            s = tg + j * h
            e1 = E[m] if has_e else E[0]
            if j == 0 and i_out >= 0:
                if g == a and use_inst:
                    _tape.evaluate(code, consts, s, T, X, e1, H, P, k1, Y, R)
                    for r in range(ny):
                        for k in range(N):
                            signals_t[i_out, r, k] = Y_inst[r, k]
                else:
                    _tape.evaluate(code, consts, s, T, X, e1, H, P, k1, Y, R)
                    for r in range(ny):
                        for k in range(N):
                            signals_t[i_out, r, k] = Y[r, k]
                for r in range(n):
                    for k in range(N):
                        states_t[i_out, r, k] = X[r, k]
                if has_e:
                    for r in range(ne):
                        for k in range(N):
                            E_t[i_out, r, k] = e1[r, 0]
            else:
                _tape.evaluate(code, consts, s, T, X, e1, H, P, k1, Y, R)
            if rk4:
                e2 = E[m + 1] if has_e else E[0]
                e4 = E[m + 2] if has_e else E[0]
                for r in range(n):
                    for k in range(N):
                        Xs[r, k] = X[r, k] + h2 * k1[r, k]
                _tape.evaluate(code, consts, s + h2, T, Xs, e2, H, P, k2, Y, R)
                for r in range(n):
                    for k in range(N):
                        Xs[r, k] = X[r, k] + h2 * k2[r, k]
                _tape.evaluate(code, consts, s + h2, T, Xs, e2, H, P, k3, Y, R)
                for r in range(n):
                    for k in range(N):
                        Xs[r, k] = X[r, k] + h * k3[r, k]
                _tape.evaluate(code, consts, s + h, T, Xs, e4, H, P, k4, Y, R)
                for r in range(n):
                    for k in range(N):
                        X[r, k] = X[r, k] + ((k1[r, k] + (k2[r, k] + k3[r, k]) * 2.0)
                                             + k4[r, k]) * h6
                m += 3
            else:
                for r in range(n):
                    for k in range(N):
                        X[r, k] = X[r, k] + h * k1[r, k]
                m += 1
        if g % 64 == 0 or ns > 1:
            for r in range(n):
                for k in range(N):
                    if not abs(X[r, k]) < scale:
                        return g
    return -1


def stage_times(grid: np.ndarray, nsub: np.ndarray, rk4: bool) -> np.ndarray:
    """The stage times of the steps on the grid, in the kernel's order: (s, s + h/2, s + h)
    per RK4 step, s per Euler step, computed with the Python stepping's operations.

    Parameters
    ----------
    grid : ndarray
        The grid points.
    nsub : ndarray
        The number of steps of each interval (``grid.size - 1`` of them).
    rk4 : bool
        RK4 (three distinct stage times per step) or Euler (one).

    Returns
    -------
    ndarray
        The times, (3*steps,) or (steps,).

    Examples
    --------
    >>> import numpy as np
    >>> stage_times(np.array([0.0, 1.0]), np.array([2]), True).tolist()
    [0.0, 0.25, 0.5, 0.5, 0.75, 1.0]
    """
    tg = grid[:-1]
    h = (grid[1:] - tg) / nsub
    steps = np.repeat(np.arange(nsub.size), nsub)
    first = np.cumsum(nsub) - nsub
    j = (np.arange(steps.size) - first[steps]).astype(float)
    s = tg[steps] + j * h[steps]
    if not rk4:
        return s
    hs = h[steps]
    return np.stack([s, s + hs / 2, s + hs], axis=1).reshape(-1)


def substeps(grid: np.ndarray, step: float) -> np.ndarray:
    """The number of equal steps no longer than ``step`` of each grid interval (int64), as the
    Python stepping counts them (``ceil(span/step - 1e-9)``, 1 for a span within ``step``).

    Parameters
    ----------
    grid : ndarray
        The grid points.
    step : float
        The longest step.

    Returns
    -------
    ndarray
        ``grid.size - 1`` counts.

    Examples
    --------
    >>> import numpy as np
    >>> substeps(np.array([0.0, 0.1, 0.35]), 0.1).tolist()
    [1, 3]
    """
    spans = np.diff(grid)
    return np.where(spans <= step, 1, np.maximum(1, np.ceil(spans / step - 1e-9))).astype(
        np.int64)


def warm() -> None:
    """Compile (or load from numba's cache) the kernel for the signatures the driver uses.

    Examples
    --------
    >>> warm()
    """
    if not _numba.enabled():
        return
    tape = _tape.Tape(np.array([[_tape.LDX, 0, 0, 0, 0], [_tape.STDX, 0, 0, 0, 0]]),
                      np.zeros(0), 1, n=1)
    z = np.zeros((0, 1))
    for rk4 in (True, False):
        kernel()(tape.code, tape.consts, np.array([0.0, 1.0]), np.array([0, 1]), np.array([1]),
                 0, 0, 1, rk4, np.zeros((1, 1)), np.zeros((1, 0, 1)), z, z, z, False,
                 np.zeros((2, 1, 1)), np.zeros((2, 0, 1)), np.zeros((2, 0, 1)), False, 1e12,
                 tape.scratch(1))
