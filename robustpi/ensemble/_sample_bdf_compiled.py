"""The per-sample BDF of :mod:`._sample_bdf` with its bookkeeping compiled by numba (optional).

:func:`robustpi.ensemble._sample_bdf.solve` is the reference: numpy operations
over all samples at once, each a masked array operation. Between two
right-hand-side calls it runs about a hundred of them, and at N = 1000 that
bookkeeping, not the model, takes most of the time. Here the same algorithm
(scipy's BDF for each sample: the predictor, the Newton matrix, one Newton
iteration, the error test, the step and order control, the differences and
their rescaling, the dense output) is written as loops over the samples,
which numba compiles (``pip install 'robustpi[fast]'``; ``ROBUSTPI_COMPILED=0``
runs the numpy path instead). The right-hand side
and the Jacobian stay the engine's numpy calls on all samples at once. The
compiled and the numpy paths agree to round-off (the tests compare them);
without numba the numpy path runs.
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Callable

import numpy as np

from . import _sample_bdf as ref

__all__ = ["available", "solve"]

K = ref.MAX_ORDER + 1
NEWTON_MAXITER = ref.NEWTON_MAXITER
MIN_FACTOR = ref.MIN_FACTOR
MAX_FACTOR = ref.MAX_FACTOR
NUMBA = importlib.util.find_spec("numba") is not None
"""Whether numba is installed (it is imported, and the kernels compiled, on first use)."""

_KERNELS = ("_change_d", "_invert", "_prepare", "_newton_iteration", "_finish", "_perturb",
            "_difference")
"""The functions numba compiles, callees first (a kernel calls the compiled callees)."""


def available() -> bool:
    """Whether the compiled path may run: numba is installed and ``ROBUSTPI_COMPILED`` is not 0."""
    return NUMBA and os.environ.get("ROBUSTPI_COMPILED", "").strip() != "0"


_compiled = False


def _compile() -> None:
    """Replace the kernels by their numba-compiled versions (once per process).

    numba is imported here, not with the package, so that ``import robustpi``
    does not pay for it; the compiled code is cached on disk (``cache=True``),
    so only the first run after installing compiles (a few seconds).
    """
    global _compiled
    if _compiled:
        return
    import numba

    jit = numba.njit(cache=True, nogil=True, error_model="numpy")
    module = globals()
    for name in _KERNELS:
        module[name] = jit(module[name])
    _compiled = True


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


def _invert(M: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """out = inverse of the small matrix M (Gauss-Jordan, partial pivoting; M destroyed).

    A singular M gives non-finite entries (the Newton iteration then fails,
    as with scipy's LU of a singular matrix).
    """
    n = M.shape[0]
    for i in range(n):
        for j in range(n):
            out[i, j] = 1.0 if i == j else 0.0
    for col in range(n):
        p = col
        big = abs(M[col, col])
        for r in range(col + 1, n):
            if abs(M[r, col]) > big:
                big, p = abs(M[r, col]), r
        if p != col:
            for j in range(n):
                M[col, j], M[p, j] = M[p, j], M[col, j]
                out[col, j], out[p, j] = out[p, j], out[col, j]
        piv = M[col, col]
        for j in range(n):
            M[col, j] /= piv
            out[col, j] /= piv
        for r in range(n):
            if r != col:
                f = M[r, col]
                if f != 0.0:
                    for j in range(n):
                        M[r, j] -= f * M[col, j]
                        out[r, j] -= f * out[col, j]


def _prepare(t: np.ndarray, h_abs: np.ndarray, order: np.ndarray, n_equal: np.ndarray,
             D: np.ndarray, J: np.ndarray, LU: np.ndarray, lu_ok: np.ndarray,
             current_jac: np.ndarray, step_start: np.ndarray, same_t: np.ndarray,
             t_new: np.ndarray, running: np.ndarray, y: np.ndarray, y_predict: np.ndarray,
             scale: np.ndarray, psi: np.ndarray, c: np.ndarray, tb: float, max_step: float,
             rtol: float, atol: float, U: np.ndarray, gamma: np.ndarray,
             alpha: np.ndarray, waiting: np.ndarray) -> int:  # pragma: no cover - compiled
    """Start each running sample's next attempt: step clamps, prediction, Newton matrix.

    A sample ``waiting`` for its Jacobian is left as it is (its prediction
    is the point of the Jacobian). Returns the first sample whose step fell
    below the floating-point spacing at its time, or -1.
    """
    N = t.shape[0]
    n = y.shape[0]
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
            return k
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
    return -1


def _newton_iteration(k_iter: int, f: np.ndarray, y: np.ndarray, d: np.ndarray,
                      dy_norm_old: np.ndarray, iterating: np.ndarray, converged: np.ndarray,
                      n_iter: np.ndarray, LU: np.ndarray, c: np.ndarray, psi: np.ndarray,
                      scale: np.ndarray, tol: float) -> bool:  # pragma: no cover - compiled
    """One iteration of scipy's ``solve_bdf_system`` for every iterating sample.

    ``f`` is the right-hand side at ``y``. Returns whether a sample still iterates.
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
            if rate >= 1 or rate ** (NEWTON_MAXITER - k_iter) / (1 - rate) * dy_norm > tol:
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
            f_base: np.ndarray, accepted: np.ndarray) -> int:  # pragma: no cover - compiled
    """End each running sample's attempt: Jacobian request, step halving, error test,
    acceptance, differences, order and step selection, dense output.

    A sample that was ``waiting`` has its fresh Jacobian now and retries
    its step next round. A sample whose Newton iteration failed with an old
    Jacobian starts waiting (``f0``, the right-hand side at its prediction,
    is kept in ``f_base`` for the differences). Returns the first sample
    whose accepted state left the bound, or -1.
    """
    N = t.shape[0]
    n = y.shape[0]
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
                h_abs[k] *= 0.5
                _change_d(D[k], o, 0.5, U, R, RU, tmp)
                n_equal[k] = 0
                lu_ok[k] = False
                same_t[k] = False
            continue
        same_t[k] = False
        safety = 0.9 * (2 * NEWTON_MAXITER + 1) / (2 * NEWTON_MAXITER + n_iter[k])
        s = 0.0
        for i in range(n):
            w = error_const[o] * d[i, k] / (atol + rtol * abs(y_new[i, k]))
            s += w * w
        error_norm = np.sqrt(s / n)
        if not error_norm <= 1:  # NaN too
            factor = safety * error_norm ** (-1.0 / (o + 1))
            if not factor > MIN_FACTOR:
                factor = MIN_FACTOR
            h_abs[k] *= factor
            _change_d(D[k], o, factor, U, R, RU, tmp)
            n_equal[k] = 0
            continue
        for i in range(n):
            if not abs(y_new[i, k]) < blowup:
                return k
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
            if factor > MAX_FACTOR:
                factor = MAX_FACTOR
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
                out[k, j, i] = Dk[0, i]
            p = 1.0
            for m in range(o):
                p *= (x + m) * inv_int[m + 1]
                for i in range(n):
                    out[k, j, i] += Dk[m + 1, i] * p
            nxt[k] += 1
        if t[k] >= tb:
            running[k] = False
    return -1


def _perturb(q: int, waiting: np.ndarray, y_predict: np.ndarray, Y: np.ndarray,
             step: np.ndarray) -> None:  # pragma: no cover - compiled
    """Put the finite-difference point of state q into the columns of the waiting samples.

    The step is :func:`~robustpi.ensemble.engine.finite_difference_step`,
    sqrt(eps)*max(1, |x_q|), written out for numba.
    """
    n, N = Y.shape
    eps = np.sqrt(np.finfo(np.float64).eps)
    for k in range(N):
        if waiting[k]:
            h = eps * max(1.0, abs(y_predict[q, k]))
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


def solve(fun: Callable, jac: Callable, t_eval: np.ndarray, y0: np.ndarray, *, rtol: float,
          atol: float, max_step: float, blowup: float,
          steps: np.ndarray | None = None) -> np.ndarray:
    """:func:`robustpi.ensemble._sample_bdf.solve`, with the bookkeeping compiled.

    Same parameters, result and exceptions. Without numba the same loops run
    as plain Python (slowly; the driver then uses the numpy path instead).
    """
    if NUMBA:
        _compile()
    n, N = y0.shape
    nt = t_eval.size
    tb = float(t_eval[-1])
    rtol = max(float(rtol), 100 * ref.EPS)
    newton_tol = max(10 * ref.EPS / rtol, min(0.03, rtol ** 0.5))
    t = np.full(N, float(t_eval[0]))
    if not np.any(t < tb):
        return np.repeat(np.array(y0, dtype=float)[:, :, None], nt, axis=2)
    out = np.empty((N, nt, n))  # sample-major: each sample's records follow one another
    out[:, 0, :] = y0.T
    y = np.array(y0, dtype=float)
    f = fun(t, y)
    h_abs = ref._initial_step(fun, t, y, f, tb - float(t_eval[0]), max_step, rtol, atol)
    D = np.zeros((N, ref.MAX_ORDER + 3, n))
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
    U = np.ascontiguousarray(ref._U_T.T)
    f_base = np.empty((n, N))
    accepted = np.zeros(N, dtype=np.int64)
    fd_step = np.empty(N)
    while True:
        bad = _prepare(t, h_abs, order, n_equal, D, J, LU, lu_ok, current_jac, step_start,
                       same_t, t_new, running, y, y_predict, scale, psi, c, tb, max_step,
                       rtol, atol, U, ref._GAMMA, ref._ALPHA, waiting)
        if bad >= 0:
            raise ref.StepFailure([int(bad)], float(t[bad]))
        y_new = y_predict.copy()
        d = np.zeros((n, N))
        np.copyto(iterating, running & ~waiting)
        converged[:] = False
        # The samples waiting for a Jacobian are idle this round: their columns of the
        # Newton calls carry the finite-difference points (state q in call q), so the
        # Jacobians cost no call of their own unless the Newton iteration stops early.
        fd = n if waiting.any() else 0
        more = bool(iterating.any())
        f0 = None
        q = 0
        with np.errstate(all="ignore"):
            while (more and q < NEWTON_MAXITER) or q < fd:
                if q < fd:
                    _perturb(q, waiting, y_predict, y_new, fd_step)
                f = np.ascontiguousarray(fun(t_new, y_new))
                if f0 is None:
                    f0 = f
                if q < fd:
                    _difference(q, waiting, f, f_base, fd_step, J)
                if more and q < NEWTON_MAXITER:
                    more = _newton_iteration(q, f, y_new, d, dy_norm_old, iterating, converged,
                                             n_iter, LU, c, psi, scale, newton_tol)
                q += 1
        bad = _finish(t, h_abs, order, n_equal, D, lu_ok, current_jac, step_start, same_t,
                      t_new, running, y, y_new, d, converged, n_iter, nxt, t_eval, out,
                      tb, rtol, atol, blowup, U, ref._ERROR_CONST, waiting, f0, f_base,
                      accepted)
        if bad >= 0:
            col = y_new[:, bad]
            raise ref.Diverged([int(bad)], float(t_new[bad]), bool(np.isfinite(col).all()))
        if not running.any():
            if steps is not None:
                steps[:] = accepted
            return np.ascontiguousarray(out.transpose(2, 0, 1))
