"""BDF with a clock per sample: every sample of a stack takes its own steps (compiled by numba).

scipy's BDF on the stacked system advances all N samples with one step
size. With every sample held to its own error test (the per-sample norm of
:mod:`robustpi.ensemble._norm`), the hardest sample at each time sets the
step of all of them, and one sample's Newton failure or rejected step
shrinks every sample's step: on the benchmark's first-order loop a stack of
1000 takes 1734 steps where its hardest sample alone takes 274.

Here each sample runs scipy's BDF algorithm (``scipy.integrate.BDF``: the
same variable-order NDF formulas of orders 1 to 5, constants, quasi-constant
step-size and order control, Newton iteration, error test and dense output,
after Shampine and Reichelt, "The MATLAB ODE suite", SIAM J. Sci. Comput.
18, 1997) on its own clock: its time, step, order, difference array, Jacobian
block and Newton matrix are its own. All samples advance together in rounds;
in a round each running sample makes one attempt at its next step (a Newton
solve, then the error test) and every right-hand-side call evaluates all
samples at their own times, so the right-hand side gets ``t`` as an (N,)
array. The number of rounds is about the number of attempts of the hardest
sample, not the union of every sample's hard stretches.

The bookkeeping between two right-hand-side calls (the predictor, the Newton
matrix and its inverse, one Newton iteration, the error test, the step and
order control, the differences and their rescaling, the dense output) is
written as loops over the samples, which numba compiles
(``pip install 'robustpi[fast]'``); the right-hand side and the Jacobian stay
the engine's numpy calls on all samples at once. Every sample is computed
by the same loops whatever the stack holds, so a sample's result does not
depend on the chunk size or on its stack mates, bit for bit. Without numba
(or with ``ROBUSTPI_COMPILED=0``) the driver integrates the stack in lock
step instead (scipy's BDF on the whole stack, one step for all).

The method's constants (:data:`MAX_ORDER`, :data:`NEWTON_MAXITER`,
:data:`MIN_FACTOR`, :data:`MAX_FACTOR`, the orders' kappa, gamma, alpha and
error constants) are defined here once and passed to the kernels as
arguments, so numba's on-disk cache never holds a stale copy of them; the
cache is also keyed on the text of this module and of
:mod:`robustpi.ensemble._linalg`, whose kernel the compiled code calls.

A sample integrated here follows the steps scipy's BDF takes on that sample
alone, up to rounding (a batched inverse against scipy's LU, another
summation order), so its results agree with a single-sample run to
round-off while the step sequences agree, and always within the error
tolerance.
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from . import _linalg, _numba
from .engine import FD_EPS

__all__ = ["available", "solve", "warm", "Budget", "StepFailure", "Diverged", "NonFinite"]

MAX_ORDER = 5
"""Highest order of the NDF formulas (scipy's BDF)."""
NEWTON_MAXITER = 4
"""Newton iterations per attempt."""
MIN_FACTOR = 0.2
"""Smallest step factor after a rejected step."""
MAX_FACTOR = 10.0
"""Largest step factor at a change of order and step."""
KAPPA = (0.0, -0.1850, -1 / 9, -0.0823, -0.0415, 0.0)
"""The NDF modification of each order (index 1..MAX_ORDER; Shampine and Reichelt's kappa)."""
EPS = float(np.finfo(float).eps)


def _order_constants() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """gamma, alpha, the error constants of each order, U = scipy's ``compute_R(MAX_ORDER, 1)``.

    Computed from the module's constants at every call of :func:`solve`
    (microseconds), so that changing one of them changes the result.
    """
    kappa = np.asarray(KAPPA, dtype=float)
    gamma = np.hstack((0, np.cumsum(1 / np.arange(1, MAX_ORDER + 1))))
    alpha = (1 - kappa) * gamma
    error_const = kappa * gamma + 1 / np.arange(1, MAX_ORDER + 2)
    i = np.arange(1.0, MAX_ORDER + 1)[:, None]
    j = np.arange(0.0, MAX_ORDER + 1)[None, :]
    R = np.ones((MAX_ORDER + 1, MAX_ORDER + 1))
    R[1:] = (i - 1) / i - (j / i) * 1.0
    U = np.ascontiguousarray(np.cumprod(R, axis=0))
    return gamma, alpha, error_const, U


class StepFailure(RuntimeError):
    """A sample's step fell below the spacing of floating-point numbers at its time."""

    def __init__(self, samples: list[int], time: float) -> None:
        super().__init__("Required step size is less than spacing between numbers.")
        self.samples, self.time = samples, time


class Diverged(RuntimeError):
    """An accepted state left the divergence bound (or became non-finite)."""

    def __init__(self, samples: list[int], time: float, finite: bool) -> None:
        super().__init__("diverged" if finite else "became non-finite")
        self.samples, self.time, self.finite = samples, time, finite


class NonFinite(RuntimeError):
    """A sample's right-hand side (or its Jacobian) is not finite where it must go on.

    At the initial state, or at the point of a fresh Jacobian on which the
    Newton iteration failed: from there the sample can only halve its step
    until it collapses (scipy's BDF alone does the same), so the run stops at
    once. ``time`` is where the right-hand side was evaluated, ``since`` the
    sample's last accepted time.
    """

    def __init__(self, samples: list[int], time: float, since: float) -> None:
        super().__init__("the right-hand side is not finite")
        self.samples, self.time, self.since = samples, time, since


DONE, DIVERGED, NONFINITE, BUDGET, STEP_FAILURE = 0, 1, 2, 3, 5
"""The statuses of the compiled round loop (:mod:`._compiled_bdf`): 0 finished or the asked
output times passed, 1 and 2 those of :func:`_finish`, 3 over the budget, 5 a collapsed step."""


class Budget(RuntimeError):
    """The compiled loop's right-hand-side calls exceeded the budget; ``time`` the earliest
    sample's time at the call that exceeded it."""

    def __init__(self, time: float) -> None:
        super().__init__("over the budget of right-hand-side calls")
        self.time = time


NUMBA = importlib.util.find_spec("numba") is not None
"""Whether numba is installed (it is imported, and the kernels compiled, on first use)."""


def available() -> bool:
    """Whether the per-sample BDF may run: numba is installed and ``ROBUSTPI_COMPILED`` is not 0."""
    return NUMBA and os.environ.get("ROBUSTPI_COMPILED", "").strip() != "0"


_invert = _linalg.invert
"""The small inverse of :mod:`._linalg` (compiled with the kernels below)."""

_KERNELS = ("_invert", "_change_d", "_prepare", "_newton_iteration", "_finish", "_perturb",
            "_difference")
"""The functions numba compiles, callees first (a kernel calls the compiled callees)."""

_SIGNATURES = {
    "_invert": "f2 f2",
    "_change_d": "f2 i f f2 f2 f2 f2",
    "_prepare": "f1 f1 i1 i1 f3 f3 f3 b1 b1 b1 b1 f1 b1 f2 f2 f2 f2 f1 f f f f f2 f1 f1 b1 f2 f2 "
                "b1 b1",
    "_newton_iteration": "i f2 f2 f2 f1 b1 b1 i1 f3 f1 f2 f2 f i",
    "_finish": "f1 f1 i1 i1 f3 b1 b1 b1 b1 f1 b1 f2 f2 f2 b1 i1 i1 f1 f3 f f f f f2 f1 b1 f2 f2 "
               "i1 f3 i f f",
    "_perturb": "i b1 f2 f2 f1 f",
    "_difference": "i b1 f2 f2 f1 f3",
}
"""Each kernel's one signature, the argument types :func:`solve` passes: ``f``, ``i``, ``b``
float64, int64 and bool, a digit the dimensions of a C-contiguous array (``f2``: a 2-d one)."""

_SOURCES = (Path(__file__), Path(_linalg.__file__))
"""The files whose text the compiled kernels depend on (this one and the linear algebra)."""

_compiled = False


def _signature(spec: str) -> tuple:
    """The numba argument types of a :data:`_SIGNATURES` entry."""
    from numba import types

    scalars = {"f": types.float64, "i": types.int64, "b": types.boolean}
    return tuple(scalars[a[0]] if len(a) == 1 else types.Array(scalars[a[0]], int(a[1:]), "C")
                 for a in spec.split())


def _source_digest() -> str | None:
    """A digest of the text of :data:`_SOURCES`: part of every kernel's cache stamp.

    None when a source cannot be read (then no disk cache is used).
    """
    return _numba.source_digest(_SOURCES)


def _jit(fn: Callable, digest: str | None) -> Any:
    """numba's (lazy) dispatcher of ``fn`` with the kernels' options, its on-disk cache keyed
    on ``digest`` too (:func:`robustpi.ensemble._numba.jit`): the kernels here and the
    compiled loops that call them (:mod:`._compiled_bdf`, :mod:`._compiled_fixed`)."""
    return _numba.jit(fn, digest, nogil=True, error_model="numpy")


def _compile() -> None:
    """Replace the kernels by their numba-compiled versions (once per process).

    numba is imported here, not with the package, so that ``import robustpi``
    does not pay for it. Each kernel is compiled for its one signature
    (:data:`_SIGNATURES`) or loaded from numba's disk cache, keyed on the text
    of :data:`_SOURCES` (:mod:`._numba`); only the first run after installing
    (or after a change of the sources) compiles, some 6 s of CPU, and says so
    on stderr once, unless ``robustpi warmup`` did it before.
    """
    global _compiled
    if _compiled:
        return
    digest = _source_digest()
    module = globals()
    kernels = []
    for name in _KERNELS:
        kernel = module[name]
        if not hasattr(kernel, "py_func"):  # the callers' globals name the dispatchers
            module[name] = kernel = _jit(kernel, digest)
        kernels.append((kernel, _signature(_SIGNATURES[name])))
    _numba.compile_kernels(kernels)
    _compiled = True


def warm() -> None:
    """Compile the per-sample BDF's kernels, or load them from numba's disk cache.

    What the first ensemble of a process does (:func:`solve`), done ahead:
    ``robustpi warmup`` calls it (:func:`robustpi._warm.warm_all`). Nothing
    happens without numba or with ``ROBUSTPI_COMPILED=0``.

    Examples
    --------
    >>> warm()  # doctest: +SKIP
    """
    if available():
        _compile()


def _change_d(Dk: np.ndarray, order: int, factor: float, U: np.ndarray, R: np.ndarray,
              RU: np.ndarray, tmp: np.ndarray) -> None:  # pragma: no cover - compiled
    """scipy's ``change_D`` on one sample's differences ``Dk`` (MAX_ORDER + 3, n).

    ``D[:m] = (R U)^T D[:m]`` (m = order + 1), evaluated as U^T (R^T D[:m]):
    two products of m*m*n instead of R U's m^3. ``RU`` is scratch for R^T D.
    """
    m = order + 1
    n = Dk.shape[1]
    for j in range(m):
        R[0, j] = 1.0
    for i in range(1, m):
        inv_i = 1.0 / i
        for j in range(m):
            R[i, j] = R[i - 1, j] * ((i - 1 - factor * j) * inv_i)
    for q in range(m):  # RU[q] = (R^T D)[q] = sum_i R[i, q] D[i]
        for c in range(n):
            s = 0.0
            for i in range(m):
                s += R[i, q] * Dk[i, c]
            RU[q, c] = s
    for j in range(m):  # D[j] = sum_q U[q, j] (R^T D)[q], U upper triangular
        for c in range(n):
            s = 0.0
            for q in range(j + 1):
                s += U[q, j] * RU[q, c]
            tmp[j, c] = s
    for i in range(m):
        for c in range(n):
            Dk[i, c] = tmp[i, c]


def _prepare(t: np.ndarray, h_abs: np.ndarray, order: np.ndarray, n_equal: np.ndarray,
             D: np.ndarray, J: np.ndarray, LU: np.ndarray, lu_ok: np.ndarray,
             current_jac: np.ndarray, step_start: np.ndarray, same_t: np.ndarray,
             t_new: np.ndarray, running: np.ndarray, y: np.ndarray, y_predict: np.ndarray,
             scale: np.ndarray, psi: np.ndarray, c: np.ndarray, tb: float, max_step: float,
             rtol: float, atol: float, U: np.ndarray, gamma: np.ndarray,
             alpha: np.ndarray, waiting: np.ndarray, y_new: np.ndarray, d: np.ndarray,
             iterating: np.ndarray, converged: np.ndarray
             ) -> tuple[int, bool, bool]:  # pragma: no cover - compiled
    """Start each running sample's next attempt: step clamps, prediction, Newton matrix.

    A sample ``waiting`` for its Jacobian is left as it is (its prediction
    is the point of the Jacobian). Then the round's Newton iterates start:
    ``y_new`` the predictions, ``d`` zero, ``iterating`` the running samples
    that are not waiting, ``converged`` False. Returns the first sample whose
    step fell below the floating-point spacing at its time (or -1), whether a
    sample waits for its Jacobian and whether one iterates.
    """
    N = t.shape[0]
    n = y.shape[0]
    K = U.shape[0]
    R = np.empty((K, K))
    RU = np.empty((K, n))
    tmp = np.empty((K, n))
    M = np.empty((n, n))
    inv = np.empty((n, n))
    for k in range(N):
        if waiting[k]:
            continue
        if not running[k]:
            for i in range(n):
                y_predict[i, k] = y[i, k]
                psi[i, k] = 0.0
                scale[i, k] = 1.0
            c[k] = 0.0
            t_new[k] = t[k]
            continue
        o = order[k]
        min_step = 10.0 * abs(np.nextafter(t[k], np.inf) - t[k])
        if step_start[k]:
            if h_abs[k] > max_step:
                _change_d(D[k], o, max_step / h_abs[k], U, R, RU, tmp)
                h_abs[k] = max_step
                n_equal[k] = 0
            elif h_abs[k] < min_step:
                _change_d(D[k], o, min_step / h_abs[k], U, R, RU, tmp)
                h_abs[k] = min_step
                n_equal[k] = 0
            current_jac[k] = False
            step_start[k] = False
        if not h_abs[k] >= min_step:  # NaN too: a step that is not a number
            return k, False, False
        if not same_t[k]:
            t_new[k] = t[k] + h_abs[k]
            if t_new[k] > tb:
                t_new[k] = tb
                _change_d(D[k], o, abs(tb - t[k]) / h_abs[k], U, R, RU, tmp)
                n_equal[k] = 0
                lu_ok[k] = False
        h = t_new[k] - t[k]
        h_abs[k] = abs(h)
        a = alpha[o]
        for i in range(n):
            s = 0.0
            for r in range(o + 1):
                s += D[k, r, i]
            y_predict[i, k] = s
            scale[i, k] = atol + rtol * abs(s)
            p = 0.0
            for r in range(1, o + 1):
                p += D[k, r, i] * gamma[r]
            psi[i, k] = p / a
        c[k] = h / a
        if not lu_ok[k]:
            for i in range(n):
                for j in range(n):
                    M[i, j] = (1.0 if i == j else 0.0) - c[k] * J[i, j, k]
            _invert(M, inv)
            for i in range(n):
                for j in range(n):
                    LU[i, j, k] = inv[i, j]
            lu_ok[k] = True
    any_waiting = False
    any_iterating = False
    for k in range(N):
        for i in range(n):
            y_new[i, k] = y_predict[i, k]
            d[i, k] = 0.0
        iterating[k] = running[k] and not waiting[k]
        converged[k] = False
        any_waiting = any_waiting or waiting[k]
        any_iterating = any_iterating or iterating[k]
    return -1, any_waiting, any_iterating


def _newton_iteration(k_iter: int, f: np.ndarray, y: np.ndarray, d: np.ndarray,
                      dy_norm_old: np.ndarray, iterating: np.ndarray, converged: np.ndarray,
                      n_iter: np.ndarray, LU: np.ndarray, c: np.ndarray, psi: np.ndarray,
                      scale: np.ndarray, tol: float,
                      maxiter: int) -> bool:  # pragma: no cover - compiled
    """One iteration of scipy's ``solve_bdf_system`` for every iterating sample.

    ``f`` is the right-hand side at ``y``; ``maxiter`` is NEWTON_MAXITER.
    Returns whether a sample still iterates.
    """
    n, N = y.shape
    b = np.empty(n)
    dy = np.empty(n)
    more = False
    for k in range(N):
        if not iterating[k]:
            continue
        for i in range(n):
            b[i] = c[k] * f[i, k] - psi[i, k] - d[i, k]
        s = 0.0
        for i in range(n):
            v = 0.0
            for j in range(n):
                v += LU[i, j, k] * b[j]
            dy[i] = v
            w = v / scale[i, k]
            s += w * w
        dy_norm = np.sqrt(s / n)
        if not np.isfinite(dy_norm):
            iterating[k] = False
            continue
        rate = 0.0
        if k_iter > 0:
            rate = dy_norm / dy_norm_old[k]
            if rate >= 1 or rate ** (maxiter - k_iter) / (1 - rate) * dy_norm > tol:
                iterating[k] = False
                continue
        for i in range(n):
            y[i, k] += dy[i]
            d[i, k] += dy[i]
        if dy_norm == 0 or (k_iter > 0 and rate / (1 - rate) * dy_norm < tol):
            converged[k] = True
            n_iter[k] = k_iter + 1
            iterating[k] = False
            continue
        dy_norm_old[k] = dy_norm
        more = True
    return more


def _finish(t: np.ndarray, h_abs: np.ndarray, order: np.ndarray, n_equal: np.ndarray,
            D: np.ndarray, lu_ok: np.ndarray, current_jac: np.ndarray, step_start: np.ndarray,
            same_t: np.ndarray, t_new: np.ndarray, running: np.ndarray,
            y: np.ndarray, y_new: np.ndarray, d: np.ndarray, converged: np.ndarray,
            n_iter: np.ndarray, nxt: np.ndarray, t_eval: np.ndarray, out: np.ndarray,
            tb: float, rtol: float, atol: float, blowup: float, U: np.ndarray,
            error_const: np.ndarray, waiting: np.ndarray, f0: np.ndarray,
            f_base: np.ndarray, accepted: np.ndarray, J: np.ndarray, maxiter: int,
            min_factor: float, max_factor: float
            ) -> tuple[int, int, int, bool]:  # pragma: no cover - compiled
    """End each running sample's attempt: Jacobian request, step halving, error test,
    acceptance, differences, order and step selection, dense output.

    A sample that was ``waiting`` has its fresh Jacobian now and retries
    its step next round. A sample whose Newton iteration failed with an old
    Jacobian starts waiting (``f0``, the right-hand side at its prediction,
    is kept in ``f_base`` for the differences). Returns (0, -1, j, alive):
    every sample has passed the output times before j, and whether a sample
    still runs; or the first sample that stops the run: (1, k, ...) when its
    accepted state left the bound, (2, k, ...) when its Newton iteration
    failed on a fresh Jacobian that is not finite (from there it could only
    halve its step until it collapses).
    """
    N = t.shape[0]
    n = y.shape[0]
    K = U.shape[0]
    R = np.empty((K, K))
    RU = np.empty((K, n))
    tmp = np.empty((K, n))
    nt = t_eval.shape[0]
    max_order = K - 1
    inv_int = np.empty(K + 1)
    for m in range(1, K + 1):
        inv_int[m] = 1.0 / m
    for k in range(N):
        if not running[k]:
            continue
        if waiting[k]:  # its Jacobian was computed this round: retry the same step
            waiting[k] = False
            same_t[k] = True
            lu_ok[k] = False
            continue
        o = order[k]
        if not converged[k]:
            if not current_jac[k]:  # retry the same step with a fresh Jacobian
                waiting[k] = True
                for i in range(n):
                    f_base[i, k] = f0[i, k]
                current_jac[k] = True
            else:
                for i in range(n):
                    for j in range(n):
                        if not np.isfinite(J[i, j, k]):
                            return 2, k, 0, True
                h_abs[k] *= 0.5
                _change_d(D[k], o, 0.5, U, R, RU, tmp)
                n_equal[k] = 0
                lu_ok[k] = False
                same_t[k] = False
            continue
        same_t[k] = False
        safety = 0.9 * (2 * maxiter + 1) / (2 * maxiter + n_iter[k])
        s = 0.0
        for i in range(n):
            w = error_const[o] * d[i, k] / (atol + rtol * abs(y_new[i, k]))
            s += w * w
        error_norm = np.sqrt(s / n)
        if not error_norm <= 1:  # NaN too
            factor = safety * error_norm ** (-1.0 / (o + 1))
            if not factor > min_factor:
                factor = min_factor
            h_abs[k] *= factor
            _change_d(D[k], o, factor, U, R, RU, tmp)
            n_equal[k] = 0
            continue
        for i in range(n):
            if not abs(y_new[i, k]) < blowup:
                return 1, k, 0, True
        n_equal[k] += 1
        accepted[k] += 1
        t[k] = t_new[k]
        for i in range(n):
            y[i, k] = y_new[i, k]
        step_start[k] = True
        Dk = D[k]
        for i in range(n):
            Dk[o + 2, i] = d[i, k] - Dk[o + 1, i]
            Dk[o + 1, i] = d[i, k]
        for r in range(o, -1, -1):
            for i in range(n):
                Dk[r, i] += Dk[r + 1, i]
        if n_equal[k] >= o + 1:
            em = np.inf
            ep = np.inf
            if o > 1:
                s = 0.0
                for i in range(n):
                    w = error_const[o - 1] * Dk[o, i] / (atol + rtol * abs(y_new[i, k]))
                    s += w * w
                em = np.sqrt(s / n)
            if o < max_order:
                s = 0.0
                for i in range(n):
                    w = error_const[o + 1] * Dk[o + 2, i] / (atol + rtol * abs(y_new[i, k]))
                    s += w * w
                ep = np.sqrt(s / n)
            best = -1
            fbest = -1.0
            for q in range(3):
                nq = em if q == 0 else (error_norm if q == 1 else ep)
                fq = nq ** (-1.0 / (o + q))
                if fq > fbest or best < 0:
                    best, fbest = q, fq
            o = o + best - 1
            order[k] = o
            factor = safety * fbest
            if factor > max_factor:
                factor = max_factor
            h_abs[k] *= factor
            _change_d(Dk, o, factor, U, R, RU, tmp)
            n_equal[k] = 0
            lu_ok[k] = False
        # scipy's dense output of the step at the output times it passed
        # (BdfDenseOutput: p_m = prod_{l<=m} (t - (t_k - l h)) / ((l + 1) h), with the
        # divisions as products by 1/h and 1/(l + 1))
        h = h_abs[k]
        inv_h = 1.0 / h
        while nxt[k] < nt and t_eval[nxt[k]] <= t[k]:
            j = nxt[k]
            x = (t_eval[j] - t[k]) * inv_h  # (t - t_k)/h
            for i in range(n):
                out[i, k, j] = Dk[0, i]
            p = 1.0
            for m in range(o):
                p *= (x + m) * inv_int[m + 1]
                for i in range(n):
                    out[i, k, j] += Dk[m + 1, i] * p
            nxt[k] += 1
        if t[k] >= tb:
            running[k] = False
    passed = nt
    alive = False
    for k in range(N):
        passed = min(passed, nxt[k])
        alive = alive or running[k]
    return 0, -1, passed, alive


def _perturb(q: int, waiting: np.ndarray, y_predict: np.ndarray, Y: np.ndarray,
             step: np.ndarray, fd_eps: float) -> None:  # pragma: no cover - compiled
    """Put the finite-difference point of state q into the columns of the waiting samples.

    The step is :func:`~robustpi.ensemble.engine.finite_difference_step`,
    ``fd_eps``*max(1, |x_q|) with ``fd_eps`` the engine's FD_EPS.
    """
    n, N = Y.shape
    for k in range(N):
        if waiting[k]:
            h = fd_eps * max(1.0, abs(y_predict[q, k]))
            for i in range(n):
                Y[i, k] = y_predict[i, k]
            Y[q, k] = y_predict[q, k] + h
            step[k] = h


def _difference(q: int, waiting: np.ndarray, f: np.ndarray, f_base: np.ndarray,
                step: np.ndarray, J: np.ndarray) -> None:  # pragma: no cover - compiled
    """Column q of each waiting sample's Jacobian: (f(x + h e_q) - f(x)) / h."""
    n, N = f.shape
    for k in range(N):
        if waiting[k]:
            for i in range(n):
                J[i, q, k] = (f[i, k] - f_base[i, k]) / step[k]


def _rms(v: np.ndarray) -> np.ndarray:
    """Each column's RMS norm (scipy's ``norm`` of one sample), (N,).

    The squares are summed row by row, in the same order for every column
    whatever N is (``einsum`` reorders the sum of a single column, which made
    a sample's first step depend on its being alone in its chunk).
    """
    s = v[0] * v[0]
    for row in v[1:]:
        s = s + row * row
    return np.sqrt(s / v.shape[0])


def _initial_step(fun: Callable, t0: np.ndarray, y0: np.ndarray, f0: np.ndarray,
                  length: float, max_step: float, rtol: float, atol: float) -> np.ndarray:
    """scipy's ``select_initial_step`` (order 1, as BDF asks) for each sample, (N,).

    A non-finite right-hand side at scipy's trial point is ignored as scipy's
    ``max(d1, d2)`` ignores it (``np.fmax``).
    """
    scale = atol + np.abs(y0) * rtol
    d0, d1 = _rms(y0 / scale), _rms(f0 / scale)
    with np.errstate(divide="ignore", invalid="ignore"):
        h0 = np.where((d0 < 1e-5) | (d1 < 1e-5), 1e-6, 0.01 * d0 / d1)
        h0 = np.minimum(h0, length)
        f1 = fun(t0 + h0, y0 + h0 * f0)
        d2 = _rms((f1 - f0) / scale) / h0
        h1 = np.where((d1 <= 1e-15) & (d2 <= 1e-15), np.maximum(1e-6, h0 * 1e-3),
                      (0.01 / np.fmax(d1, d2)) ** 0.5)
    return np.minimum(np.minimum(100 * h0, h1), min(length, max_step))


def solve(fun: Callable, jac: Callable, t_eval: np.ndarray, y0: np.ndarray, *, rtol: float,
          atol: float, max_step: float, blowup: float,
          steps: np.ndarray | None = None,
          record: Callable[[np.ndarray, int], None] | None = None,
          tape: Any = None) -> np.ndarray:
    """Integrate every sample with its own BDF steps; the states at ``t_eval``.

    Parameters
    ----------
    fun : callable
        ``fun(t, Y) -> dY``: ``t`` (N,) (each sample's time), ``Y`` and
        ``dY`` (n, N).
    jac : callable
        ``jac(t, Y, F) -> J``, (n, n, N), J[row, col, k] the Jacobian of
        sample k at its time and state (``F`` is ``fun(t, Y)``, already
        evaluated).
    t_eval : ndarray, shape (nt,)
        Increasing output times, the first the initial time.
    y0 : ndarray, shape (n, N)
        Initial states.
    rtol, atol : float
        Each sample's tolerances (scipy's RMS error test of one sample).
    max_step : float
        Largest step (inf for none).
    blowup : float
        An accepted state with a component of magnitude ``blowup`` or more
        (or not finite) stops the run.
    steps : ndarray of int, shape (N,), optional
        Receives each sample's number of accepted steps.
    record : callable, optional
        ``record(states, j)`` after each round: every sample has passed the
        output times ``t_eval[:j]``, whose states ``states[..., :j]`` (the
        array returned at the end, being filled) are final. The driver
        evaluates the outputs there as the run goes.
    tape : robustpi.ensemble._compiled_bdf.TapeRHS, optional
        ``fun`` as a tape (the same numbers): the rounds then run in one compiled
        loop (``tape.rounds``, :mod:`._compiled_bdf`) that evaluates it, counts its
        calls against the budget and returns to call ``record`` every ``tape.batch``
        output times;
        ``fun`` still makes the initial calls.

    Returns
    -------
    ndarray, shape (n, N, nt)
        The states at ``t_eval`` (scipy's dense output of each step).

    Raises
    ------
    StepFailure
        When a sample's step collapses (scipy's "Required step size is less
        than spacing between numbers").
    Budget
        When the compiled loop's calls exceed ``tape.budget.limit`` (its ``count`` holds
        the count, the exception the time of the earliest sample).
    Diverged
        When an accepted state leaves the bound.
    NonFinite
        When a sample's right-hand side is not finite at its initial state,
        or its Newton iteration fails on a fresh Jacobian that is not finite.
    """
    if NUMBA:
        _compile()
    gamma, alpha, error_const, U = _order_constants()
    n, N = y0.shape
    nt = t_eval.size
    tb = float(t_eval[-1])
    rtol = max(float(rtol), 100 * EPS)
    newton_tol = max(10 * EPS / rtol, min(0.03, rtol ** 0.5))
    t = np.full(N, float(t_eval[0]))
    if not np.any(t < tb):
        return np.repeat(np.array(y0, dtype=float)[:, :, None], nt, axis=2)
    out = np.empty((n, N, nt))  # the layout of the result: no copy at the end
    out[:, :, 0] = y0
    y = np.array(y0, dtype=float)
    f = fun(t, y)
    bad = np.flatnonzero(~np.all(np.isfinite(f), axis=0))
    if bad.size:
        raise NonFinite(bad.tolist(), float(t[0]), float(t[0]))
    h_abs = _initial_step(fun, t, y, f, tb - float(t_eval[0]), max_step, rtol, atol)
    D = np.zeros((N, MAX_ORDER + 3, n))
    D[:, 0, :], D[:, 1, :] = y.T, (f * h_abs).T
    order = np.ones(N, dtype=np.int64)
    n_equal = np.zeros(N, dtype=np.int64)
    J = np.ascontiguousarray(jac(t, y, f))
    LU = np.empty((n, n, N))
    lu_ok, current_jac, same_t = (np.zeros(N, dtype=bool) for _ in range(3))
    converged, iterating, waiting = (np.zeros(N, dtype=bool) for _ in range(3))
    step_start = np.ones(N, dtype=bool)
    running = t < tb
    t_new = t.copy()
    nxt = np.ones(N, dtype=np.int64)
    y_predict, scale, psi = np.empty((n, N)), np.empty((n, N)), np.empty((n, N))
    c = np.empty(N)
    n_iter = np.zeros(N, dtype=np.int64)
    dy_norm_old = np.zeros(N)
    f_base = np.empty((n, N))
    accepted = np.zeros(N, dtype=np.int64)
    fd_step = np.empty(N)
    maxiter = int(NEWTON_MAXITER)
    min_factor, max_factor = float(MIN_FACTOR), float(MAX_FACTOR)
    y_new, d = np.empty((n, N)), np.empty((n, N))
    recorded = 1
    if tape is not None:
        state = (t, h_abs, order, n_equal, D, J, LU, lu_ok, current_jac, step_start, same_t,
                 t_new, running, y, y_predict, scale, psi, c, tb, float(max_step), rtol,
                 float(atol), U, gamma, alpha, waiting, y_new, d, iterating, converged, n_iter,
                 dy_norm_old, f_base, fd_step, nxt, t_eval, out, float(blowup), error_const,
                 accepted, maxiter, min_factor, max_factor, newton_tol, float(FD_EPS))
        return _compiled_rounds(tape, record, steps, state)
    # the right-hand side's trial points need not be finite (the error test rejects them)
    with np.errstate(all="ignore"):
        while True:
            bad, any_waiting, more = _prepare(
                t, h_abs, order, n_equal, D, J, LU, lu_ok, current_jac, step_start, same_t,
                t_new, running, y, y_predict, scale, psi, c, tb, max_step, rtol, atol, U, gamma,
                alpha, waiting, y_new, d, iterating, converged)
            if bad >= 0:
                raise StepFailure([int(bad)], float(t[bad]))
            # The samples waiting for a Jacobian are idle this round: their columns of the
            # Newton calls carry the finite-difference points (state q in call q), so the
            # Jacobians cost no call of their own unless the Newton iteration stops early.
            fd = n if any_waiting else 0
            f0 = None
            q = 0
            while (more and q < maxiter) or q < fd:
                if q < fd:
                    _perturb(q, waiting, y_predict, y_new, fd_step, FD_EPS)
                f = np.ascontiguousarray(fun(t_new, y_new))
                if f0 is None:
                    f0 = f
                if q < fd:
                    _difference(q, waiting, f, f_base, fd_step, J)
                if more and q < maxiter:
                    more = _newton_iteration(q, f, y_new, d, dy_norm_old, iterating, converged,
                                             n_iter, LU, c, psi, scale, newton_tol, maxiter)
                q += 1
            code, bad, passed, alive = _finish(
                t, h_abs, order, n_equal, D, lu_ok, current_jac, step_start, same_t, t_new,
                running, y, y_new, d, converged, n_iter, nxt, t_eval, out, tb, rtol, atol,
                blowup, U, error_const, waiting, f0, f_base, accepted, J, maxiter, min_factor,
                max_factor)
            _raise_for(code, bad, t, t_new, y_new)
            if record is not None and passed > recorded:
                record(out, passed)
                recorded = passed
            if not alive:
                if steps is not None:
                    steps[:] = accepted
                return out


def _raise_for(status: int, bad: int, t: np.ndarray, t_new: np.ndarray,
               y_new: np.ndarray) -> None:
    """Raise the exception of a round's :data:`DIVERGED` or :data:`NONFINITE` status (the
    codes :func:`_finish` returns) for local sample ``bad``; any other status returns."""
    if status == DIVERGED:
        col = y_new[:, bad]
        raise Diverged([int(bad)], float(t_new[bad]), bool(np.isfinite(col).all()))
    if status == NONFINITE:
        raise NonFinite([int(bad)], float(t_new[bad]), float(t[bad]))


def _compiled_rounds(tape: Any, record: Callable | None, steps: np.ndarray | None,
                     state: tuple) -> np.ndarray:
    """:func:`solve`'s rounds in the compiled loop (:mod:`._compiled_bdf`) from the state
    :func:`solve` set up (its arrays, in the order of the loop's arguments); the exceptions
    of :func:`solve`."""
    rounds = tape.rounds
    t, t_new, y_new, out, accepted = state[0], state[11], state[26], state[36], state[39]
    n, N, nt = out.shape
    f0, f1 = np.empty((n, N)), np.empty((n, N))
    budget = tape.budget
    recorded = 1
    with np.errstate(all="ignore"):
        while True:
            until = nt if record is None else recorded + max(1, int(tape.batch))
            status, bad, passed, budget.count, alive = rounds(
                tape.code, tape.consts, tape.H, tape.P, tape.times, tape.inputs, tape.R,
                tape.Y, int(budget.count), float(budget.limit), int(budget.per_call), until,
                *state, f0, f1)
            if status == STEP_FAILURE:
                raise StepFailure([int(bad)], float(t[bad]))
            _raise_for(status, bad, t, t_new, y_new)
            if status == BUDGET:
                raise Budget(float(t_new.min()))
            if record is not None and passed > recorded:
                record(out, passed)
                recorded = passed
            if not alive:
                if steps is not None:
                    steps[:] = accepted
                return out
