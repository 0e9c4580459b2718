"""The per-sample BDF's round loop in one compiled call over the tape VM.

:func:`robustpi.ensemble._sample_bdf.solve` runs its rounds (each running sample's
prediction and Newton matrix, the Newton calls whose spare columns carry the
finite-difference Jacobian, the error test and the step control) from Python, calling
numba kernels for the bookkeeping and the engine's right-hand side between them. When the
right-hand side is a tape (:mod:`._tape`), :func:`kernel` runs the same rounds with the
same kernels and ``_tape.evaluate`` in place of the Python calls (each sample at its own
time, the external inputs interpolated in the kernel as the driver's input function
interpolates them), so the numbers are those of the Python rounds on the same tape, bit for
bit. The budget of right-hand-side calls is counted in the kernel; the kernel returns to
Python when the run ends, fails (a status the solver turns into its exceptions) or when
the samples have passed the output times the caller asked to record.

Compiled once per install (numba's disk cache, stamped with the text of this module, the
per-sample BDF, its linear algebra and the VM): a loop is data, never a compile.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from . import _linalg, _numba, _sample_bdf, _tape
from ._sample_bdf import BUDGET, DONE, STEP_FAILURE

__all__ = ["TapeRHS", "kernel", "warm"]

_SOURCES = (Path(__file__), Path(_sample_bdf.__file__), Path(_linalg.__file__),
            Path(_tape.__file__))
"""The files whose text the compiled loop depends on."""

_KERNEL: list[Any] = []



@dataclass
class TapeRHS:
    """The right-hand side of a per-sample BDF run as the tape the round loop evaluates.

    ``code``, ``consts``: the tape; ``H`` (nheld, 1 or N), ``P`` (nparams, 1 or N): the held
    outputs and params it reads; ``times`` (nt,), ``inputs`` (ne, nt): the external inputs,
    interpolated linearly at each sample's time (ne = 0: none); ``R`` the VM's scratch;
    ``Y`` (ny, N) receives the block outputs a full tape stores (unused); ``budget``: an
    object with ``count``, ``limit`` and ``per_call``, the budget in sample evaluations
    (each call counts ``per_call``; the run adds its calls to ``count``: the driver's
    guard); ``batch``: how many output times the samples pass before the loop returns to
    record them; ``rounds``: the compiled loop (:func:`kernel`).
    """

    code: np.ndarray
    consts: np.ndarray
    H: np.ndarray
    P: np.ndarray
    times: np.ndarray
    inputs: np.ndarray
    R: np.ndarray
    Y: np.ndarray
    budget: Any
    batch: int = 1
    rounds: Any = None


def kernel() -> Any:
    """The compiled round loop (:func:`_rounds`), made once per process.

    Returns
    -------
    numba dispatcher
        The kernel :func:`robustpi.ensemble._sample_bdf.solve` calls.

    Examples
    --------
    >>> kernel() is kernel()
    True
    """
    global _inputs
    if not _KERNEL:
        _tape.load()  # the VM's evaluate, numba's
        _sample_bdf._compile()  # the bookkeeping kernels the loop calls, compiled first
        h = hashlib.sha256()
        try:
            for path in _SOURCES:
                h.update(path.read_bytes())
            digest: str | None = h.hexdigest()
        except OSError:  # pragma: no cover - a package without its sources
            digest = None
        _inputs = _sample_bdf._jit(_inputs, digest)
        _KERNEL.append(_sample_bdf._jit(_rounds, digest))
    return _KERNEL[0]


def _inputs(times, inputs, s, E):  # pragma: no cover - compiled
    """E[:, k] = the inputs at s[k], linear between the output times (the driver's
    ``_input_function``, the same operations)."""
    last = times.shape[0] - 1
    for k in range(s.shape[0]):
        idx = np.searchsorted(times, s[k])
        idx = min(max(idx, 1), last)
        dt = (s[k] - times[idx - 1]) / (times[idx] - times[idx - 1])
        for r in range(inputs.shape[0]):
            E[r, k] = inputs[r, idx - 1] * (1.0 - dt) + inputs[r, idx] * dt


def _rounds(tcode, consts, H, P, times, inputs, R, Y, count, limit, per_call, until,
            t, h_abs, order, n_equal, D, J, LU, lu_ok, current_jac, step_start, same_t, t_new,
            running, y, y_predict, scale, psi, c, tb, max_step, rtol, atol, U, gamma, alpha,
            waiting, y_new, d, iterating, converged, n_iter, dy_norm_old, f_base, fd_step, nxt,
            t_eval, out, blowup, error_const, accepted, maxiter, min_factor, max_factor,
            newton_tol, fd_eps, f0, f1):  # pragma: no cover - compiled
    """The rounds of :func:`robustpi.ensemble._sample_bdf.solve` until the run ends, fails,
    or every sample has passed ``until`` output times: (status, sample, passed, count,
    alive)."""
    n, N = y.shape
    ne = inputs.shape[0]
    E = np.empty((ne, N)) if ne else np.empty((0, 1))
    passed = 0
    while True:
        bad, any_waiting, more = _sample_bdf._prepare(
            t, h_abs, order, n_equal, D, J, LU, lu_ok, current_jac, step_start, same_t,
            t_new, running, y, y_predict, scale, psi, c, tb, max_step, rtol, atol, U, gamma,
            alpha, waiting, y_new, d, iterating, converged)
        if bad >= 0:
            return STEP_FAILURE, bad, passed, count, True
        fd = n if any_waiting else 0
        q = 0
        while (more and q < maxiter) or q < fd:
            if q < fd:
                _sample_bdf._perturb(q, waiting, y_predict, y_new, fd_step, fd_eps)
            count += per_call
            if count > limit:
                return BUDGET, -1, passed, count, True
            if ne:
                _inputs(times, inputs, t_new, E)
            f = f0 if q == 0 else f1
            _tape.evaluate(tcode, consts, 0.0, t_new, y_new, E, H, P, f, Y, R)
            if q < fd:
                _sample_bdf._difference(q, waiting, f, f_base, fd_step, J)
            if more and q < maxiter:
                more = _sample_bdf._newton_iteration(q, f, y_new, d, dy_norm_old, iterating,
                                                     converged, n_iter, LU, c, psi, scale,
                                                     newton_tol, maxiter)
            q += 1
        status, bad, passed, alive = _sample_bdf._finish(
            t, h_abs, order, n_equal, D, lu_ok, current_jac, step_start, same_t, t_new,
            running, y, y_new, d, converged, n_iter, nxt, t_eval, out, tb, rtol, atol,
            blowup, U, error_const, waiting, f0, f_base, accepted, J, maxiter, min_factor,
            max_factor)
        if status != 0:
            return status, bad, passed, count, alive
        if not alive or passed >= until:
            return DONE, -1, passed, count, alive


def warm() -> None:
    """Compile (or load from numba's cache) the round loop for the arrays the solver uses.

    Examples
    --------
    >>> warm()
    """
    if not _numba.enabled():
        return
    tape = _tape.Tape(np.array([[_tape.LDX, 0, 0, 0, 0], [_tape.SCALE, 0, 0, 0, 0],
                                [_tape.STDX, 0, 0, 0, 0]]), np.array([-1.0]), 1, n=1)
    budget = SimpleNamespace(count=0, limit=1e9, per_call=256)
    rhs = TapeRHS(tape.code, tape.consts, np.zeros((0, 1)), np.zeros((0, 1)),
                  np.array([0.0, 1.0]), np.zeros((0, 2)), tape.scratch(1), np.zeros((0, 1)),
                  budget, rounds=kernel())
    _sample_bdf.solve(lambda t, y: -y, lambda t, y, f: -np.ones((1, 1, y.shape[1])),
                      np.array([0.0, 1.0]), np.ones((1, 1)), rtol=1e-3, atol=1e-6,
                      max_step=np.inf, blowup=1e12, tape=rhs)
