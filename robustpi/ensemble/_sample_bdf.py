"""BDF with a clock per sample: every sample of a stack takes its own steps.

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

A sample integrated here follows the steps scipy's BDF takes on that sample
alone, up to rounding (the stacked arithmetic sums in another order), so its
results agree with a single-sample run to round-off while the step
sequences agree, and always within the error tolerance.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ._block import _inverse
from .engine import finite_difference_step

__all__ = ["solve", "StepFailure", "Diverged"]

MAX_ORDER = 5
NEWTON_MAXITER = 4
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0
EPS = float(np.finfo(float).eps)

_KAPPA = np.array([0, -0.1850, -1 / 9, -0.0823, -0.0415, 0])
_GAMMA = np.hstack((0, np.cumsum(1 / np.arange(1, MAX_ORDER + 1))))
_ALPHA = (1 - _KAPPA) * _GAMMA
_ERROR_CONST = _KAPPA * _GAMMA + 1 / np.arange(1, MAX_ORDER + 2)
_ROWS = np.arange(MAX_ORDER + 1)  # rows 0..MAX_ORDER of the difference array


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


def _rms(v: np.ndarray) -> np.ndarray:
    """Each column's RMS norm (scipy's ``norm`` of one sample), (N,)."""
    return np.sqrt(np.einsum("ij,ij->j", v, v) / v.shape[0])


def _apply(inv: np.ndarray, B: np.ndarray) -> np.ndarray:
    """inv_k @ B[:, k] for every sample k; ``inv`` (n, n, N), ``B`` (n, N)."""
    n = inv.shape[0]
    if n == 1:
        return inv[0] * B
    if n == 2:
        return np.stack([inv[0, 0] * B[0] + inv[0, 1] * B[1],
                         inv[1, 0] * B[0] + inv[1, 1] * B[1]])
    return np.einsum("ijk,jk->ik", inv, B)


_I = np.arange(1.0, MAX_ORDER + 1)[:, None]
_J = np.arange(1.0, MAX_ORDER + 1)[None, :]
_R_CONST = np.broadcast_to((_I - 1) / _I, (MAX_ORDER, MAX_ORDER)).reshape(-1, 1)
_R_SLOPE = (_J / _I).reshape(-1, 1)


def _r_matrices(factor: np.ndarray) -> np.ndarray:
    """scipy's ``compute_R(MAX_ORDER, f)`` for each factor, layout (K, K, m), K = MAX_ORDER + 1.

    ``compute_R(order, f)`` is the leading (order + 1)-square block of each.
    """
    K, m = MAX_ORDER + 1, factor.size
    M = np.empty((K, K, m))
    M[0] = 1.0
    M[1:, 0] = _R_CONST.reshape(MAX_ORDER, MAX_ORDER)[:, :1]  # (i - 1)/i at j = 0
    M[1:, 1:] = (_R_CONST - _R_SLOPE * factor).reshape(MAX_ORDER, MAX_ORDER, m)
    for i in range(1, K):  # the cumulative product down the rows
        M[i] *= M[i - 1]
    return M


_U_T = np.ascontiguousarray(_r_matrices(np.ones(1))[:, :, 0].T)


def _change_d(D: np.ndarray, order: np.ndarray, factor: np.ndarray, which: np.ndarray) -> None:
    """scipy's ``change_D`` for the samples in ``which`` (bool (N,)), in place.

    ``D`` is (MAX_ORDER + 3, n, N); sample k's rows 0..order[k] are rescaled
    from step h to factor[k]*h (``D[:o+1] = (R U)^T D[:o+1]`` with scipy's
    ``R = compute_R(o, f)`` and ``U = compute_R(o, 1)``), its other rows are
    left as they are. U is upper triangular, so rows 0..o of U^T (R^T D)
    need only D's rows 0..o: those of the full (MAX_ORDER + 1)-square R and
    U with the rows beyond o of D set to zero.
    """
    K = MAX_ORDER + 1
    idx = np.flatnonzero(which)
    if idx.size == 0:
        return
    sub = D[:K, :, idx]
    keep = (_ROWS[:, None] <= order[idx])[:, None, :]
    T = np.einsum("ikm,ism->ksm", _r_matrices(np.broadcast_to(factor, which.shape)[idx]),
                  np.where(keep, sub, 0.0))
    D[:K, :, idx] = np.where(keep, np.tensordot(_U_T, T, axes=1), sub)


def _initial_step(fun: Callable, t0: np.ndarray, y0: np.ndarray, f0: np.ndarray,
                  length: float, max_step: float, rtol: float, atol: float) -> np.ndarray:
    """scipy's ``select_initial_step`` (order 1, as BDF asks) for each sample, (N,)."""
    scale = atol + np.abs(y0) * rtol
    d0, d1 = _rms(y0 / scale), _rms(f0 / scale)
    with np.errstate(divide="ignore", invalid="ignore"):
        h0 = np.where((d0 < 1e-5) | (d1 < 1e-5), 1e-6, 0.01 * d0 / d1)
    h0 = np.minimum(h0, length)
    f1 = fun(t0 + h0, y0 + h0 * f0)
    d2 = _rms((f1 - f0) / scale) / h0
    with np.errstate(divide="ignore"):
        h1 = np.where((d1 <= 1e-15) & (d2 <= 1e-15), np.maximum(1e-6, h0 * 1e-3),
                      (0.01 / np.maximum(d1, d2)) ** 0.5)
    return np.minimum(np.minimum(100 * h0, h1), min(length, max_step))


def _newton(fun: Callable, t_new: np.ndarray, y_predict: np.ndarray, c: np.ndarray,
            psi: np.ndarray, LU: np.ndarray, scale: np.ndarray, tol: float,
            active: np.ndarray, waiting: np.ndarray, J: np.ndarray, f_base: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """scipy's ``solve_bdf_system`` for every active sample at once.

    The samples ``waiting`` for a Jacobian do not iterate: call q carries
    their finite-difference point of state q in their columns (the step of
    :func:`~robustpi.ensemble.engine.finite_difference_step`), and column q
    of their J is written from it, f_base being the
    right-hand side at their prediction. So their Jacobians cost no call of
    their own unless the iteration stops before n calls.

    Returns (converged, n_iter, y, d, f0): the first two (N,), f0 the
    right-hand side of the first call (at the prediction, for the samples
    that iterate). A sample stops iterating where scipy's loop would break
    or converge; one whose update is not finite (scipy tests the right-hand
    side) stops unconverged.
    """
    n = y_predict.shape[0]
    y = y_predict.copy()
    d = np.zeros_like(y)
    iterating = active.copy()
    converged = np.zeros(active.shape, dtype=bool)
    n_iter = np.zeros(active.shape, dtype=int)
    dy_norm_old = None
    f0 = None
    fd = n if waiting.any() else 0
    more = bool(iterating.any())
    k = 0
    while (more and k < NEWTON_MAXITER) or k < fd:
        Y = y
        if k < fd:  # the waiting columns of y hold their prediction: move state k
            h = finite_difference_step(y_predict[k])
            Y = y.copy()
            Y[k] = np.where(waiting, y_predict[k] + h, y[k])
        f = fun(t_new, Y)
        if f0 is None:
            f0 = f
        if k < fd:
            J[:, k, :] = np.where(waiting, (f - f_base) / h, J[:, k, :])
        if more and k < NEWTON_MAXITER:
            dy = _apply(LU, c * f - psi - d)
            dy_norm = _rms(dy / scale)
            ok = iterating & np.isfinite(dy_norm)
            if dy_norm_old is None:
                move = ok
                done = ok & (dy_norm == 0)
            else:
                rate = dy_norm / dy_norm_old
                move = ok & (rate < 1) & ~(rate ** (NEWTON_MAXITER - k) / (1 - rate) * dy_norm
                                           > tol)
                done = move & ((dy_norm == 0) | (rate / (1 - rate) * dy_norm < tol))
            step = np.where(move, dy, 0.0)
            y += step
            d += step
            converged |= done
            n_iter[done] = k + 1
            iterating = move & ~done
            more = bool(iterating.any())
            dy_norm_old = dy_norm
        k += 1
    return converged, n_iter, y, d, f0


def _update_differences(D: np.ndarray, d: np.ndarray, order: np.ndarray,
                        which: np.ndarray) -> None:
    """scipy's update of the differences after an accepted step, for the samples in ``which``.

    For a sample of order o with Newton correction d: D[o+2] = d - D[o+1],
    D[o+1] = d, then D[i] += D[i+1] for i = o, ..., 0 (in place).
    """
    idx = np.flatnonzero(which)
    o = order[idx]
    top = D[o + 1, :, idx]  # (m, n)
    dk = d[:, idx].T
    D[o + 2, :, idx] = dk - top
    D[o + 1, :, idx] = dk
    for i in range(MAX_ORDER, -1, -1):
        m = which & (i <= order)
        if m.any():
            np.add(D[i], D[i + 1], out=D[i], where=m)


def _dense(t_out: np.ndarray, t: np.ndarray, h: np.ndarray, order: np.ndarray,
           D: np.ndarray) -> np.ndarray:
    """scipy's ``BdfDenseOutput`` of each pair's sample at its time, (n, P).

    ``t``, ``h``, ``order`` (P,) and ``D`` (MAX_ORDER + 1, n, P) are the
    pair's sample's step end, step size, order and differences.
    """
    m = np.arange(MAX_ORDER)[:, None]
    x = (t_out - (t - h * m)) / (h * (1 + m))  # (MAX_ORDER, P)
    p = np.where(m < order, np.cumprod(x, axis=0), 0.0)
    return D[0] + np.einsum("mip,mp->ip", D[1:], p)


def solve(fun: Callable, jac: Callable, t_eval: np.ndarray, y0: np.ndarray, *, rtol: float,
          atol: float, max_step: float, blowup: float,
          steps: np.ndarray | None = None) -> np.ndarray:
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

    Returns
    -------
    ndarray, shape (n, N, nt)
        The states at ``t_eval`` (scipy's dense output of each step).

    Raises
    ------
    StepFailure
        When a sample's step collapses (scipy's "Required step size is less
        than spacing between numbers").
    Diverged
        When an accepted state leaves the bound.
    """
    n, N = y0.shape
    nt = t_eval.size
    tb = float(t_eval[-1])
    rtol = max(float(rtol), 100 * EPS)
    newton_tol = max(10 * EPS / rtol, min(0.03, rtol ** 0.5))
    out = np.empty((n, N, nt))
    out[:, :, 0] = y0
    t = np.full(N, float(t_eval[0]))
    running = t < tb
    if not running.any():
        out[:] = y0[:, :, None]
        return out
    y = np.array(y0, dtype=float)
    f = fun(t, y)
    h_abs = _initial_step(fun, t, y, f, tb - float(t_eval[0]), max_step, rtol, atol)
    D = np.zeros((MAX_ORDER + 3, n, N))
    D[0], D[1] = y, f * h_abs
    order = np.ones(N, dtype=int)
    n_equal = np.zeros(N, dtype=int)
    J = jac(t, y, f)
    LU = np.empty((n, n, N))
    lu_ok = np.zeros(N, dtype=bool)
    current_jac = np.zeros(N, dtype=bool)
    step_start = np.ones(N, dtype=bool)  # the next attempt begins a new step
    same_t = np.zeros(N, dtype=bool)  # retrying the same step with a fresh Jacobian
    waiting = np.zeros(N, dtype=bool)  # idle this round: its Jacobian is being computed
    f_base = np.empty((n, N))
    t_new = t.copy()
    y_predict = y.copy()
    nxt = np.ones(N, dtype=int)  # each sample's next output index
    accepted = np.zeros(N, dtype=int)
    diag = np.arange(n)
    gamma_rows = _GAMMA[1:, None]
    while True:
        act = running & ~waiting  # the samples that attempt a step this round
        start = act & step_start
        min_step = 10 * np.abs(np.nextafter(t, np.inf) - t)
        if start.any():
            big = start & (h_abs > max_step)
            small = start & ~big & (h_abs < min_step)
            if big.any() or small.any():
                target = np.where(big, max_step, min_step)
                _change_d(D, order, target / h_abs, big | small)
                h_abs = np.where(big | small, target, h_abs)
                n_equal[big | small] = 0
            current_jac[start] = False
            step_start[start] = False
        tiny = act & ~(h_abs >= min_step)  # NaN too: a step that is not a number
        if tiny.any():
            bad = np.flatnonzero(tiny).tolist()
            raise StepFailure(bad, float(t[bad[0]]))
        fresh = act & ~same_t
        t_new = np.where(fresh, t + h_abs, np.where(act | waiting, t_new, t))
        over = fresh & (t_new > tb)
        if over.any():
            t_new[over] = tb
            _change_d(D, order, np.abs(tb - t) / h_abs, over)
            n_equal[over] = 0
            lu_ok[over] = False
        h = t_new - t
        h_abs = np.where(act, np.abs(h), h_abs)
        w = _ROWS[:, None] <= order  # (K, N): rows 0..order of each sample
        Dk = D[: MAX_ORDER + 1]
        predicted = np.where(w[:, None, :], Dk, 0.0).sum(axis=0)
        # a waiting sample keeps its prediction: the point of its Jacobian
        y_predict = np.where(waiting, y_predict, predicted) if waiting.any() else predicted
        scale = atol + rtol * np.abs(y_predict)
        a = _ALPHA[order]
        psi = np.einsum("kin,kn->in", Dk[1:], np.where(w[1:], gamma_rows, 0.0)) / a
        c = h / a
        need = act & ~lu_ok
        if need.any():
            idx = np.flatnonzero(need)
            M = -c[idx] * J[:, :, idx]
            M[diag, diag] += 1.0
            LU[:, :, idx] = _inverse(M)
            lu_ok |= need
        with np.errstate(all="ignore"):
            converged, n_iter, y_new, d, f0 = _newton(fun, t_new, y_predict, c, psi, LU, scale,
                                                      newton_tol, act, waiting, J, f_base)
        failed = act & ~converged
        rejac = failed & ~current_jac  # scipy's retry with a fresh Jacobian: wait a round for it
        halve = failed & current_jac  # scipy's Newton failure with a fresh Jacobian
        same_t = waiting  # their Jacobian is fresh: retry the same step
        lu_ok &= ~waiting
        waiting = rejac
        if rejac.any():
            np.copyto(f_base, f0, where=rejac)
            current_jac |= rejac
        conv = act & converged
        safety = 0.9 * (2 * NEWTON_MAXITER + 1) / (2 * NEWTON_MAXITER + n_iter)
        scale = atol + rtol * np.abs(y_new)
        with np.errstate(all="ignore"):
            error_norm = _rms(_ERROR_CONST[order] * d / scale)
        error_norm = np.where(np.isfinite(error_norm), error_norm, np.inf)
        acc = conv & (error_norm <= 1)
        reject = conv & ~acc
        # each sample's change of step this round, applied at once below (scipy's change_D):
        # 0.5 after a failed Newton iteration, the error-based factor after a rejected step,
        # the order and step selection after some equal steps
        factor = np.ones(N)
        factor[halve] = 0.5
        if reject.any():
            with np.errstate(divide="ignore"):
                factor = np.where(reject, np.maximum(
                    MIN_FACTOR, safety * error_norm ** (-1 / (order + 1))), factor)
        ia = np.flatnonzero(acc)
        choose = np.zeros(N, dtype=bool)
        if ia.size:
            if not np.all(np.abs(y_new[:, ia]) < blowup):  # NaN fails this test too
                bad = ia[~np.all(np.abs(y_new[:, ia]) < blowup, axis=0)].tolist()
                raise Diverged(bad, float(t_new[bad[0]]), bool(np.isfinite(y_new[:, bad]).all()))
            n_equal[ia] += 1
            accepted[ia] += 1
            t[ia] = t_new[ia]
            np.copyto(y, y_new, where=acc)
            step_start |= acc
            _update_differences(D, d, order, acc)
            choose = acc & (n_equal >= order + 1)
            if choose.any():
                ic = np.flatnonzero(choose)
                oc = order[ic]
                sc = scale[:, ic]
                with np.errstate(all="ignore"):
                    em = np.where(oc > 1, _rms(_ERROR_CONST[oc - 1] * D[oc, :, ic].T / sc), np.inf)
                    ep = np.where(oc < MAX_ORDER, _rms(
                        _ERROR_CONST[np.minimum(oc + 1, MAX_ORDER)]
                        * D[np.minimum(oc + 2, MAX_ORDER + 2), :, ic].T / sc), np.inf)
                    norms = np.stack([em, error_norm[ic], ep])
                    factors = norms ** (-1.0 / (oc + np.arange(3)[:, None]))
                order[ic] = oc + np.argmax(factors, axis=0) - 1
                factor[ic] = np.minimum(MAX_FACTOR, safety[ic] * np.max(factors, axis=0))
                n_equal[ic] = 0
                lu_ok[ic] = False
        changed = halve | reject | choose
        if changed.any():
            h_abs = h_abs * factor
            _change_d(D, order, factor, changed)
            n_equal[halve | reject] = 0
            lu_ok[halve] = False
        if ia.size:
            # dense output of the accepted steps at the output times they passed
            j = np.searchsorted(t_eval, t[ia], side="right")
            cnt = j - nxt[ia]
            has = cnt > 0
            if has.any():
                ks = np.repeat(ia[has], cnt[has])
                first = np.repeat(nxt[ia][has], cnt[has])
                run = np.arange(ks.size) - np.repeat(np.cumsum(cnt[has]) - cnt[has], cnt[has])
                io = first + run
                out[:, ks, io] = _dense(t_eval[io], t[ks], h_abs[ks], order[ks],
                                        D[: MAX_ORDER + 1, :, ks])
                nxt[ia] = j
            running = t < tb
            if not running.any():
                break
    if steps is not None:
        steps[:] = accepted
    return out
