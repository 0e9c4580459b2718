"""Lyapunov tuning of the sliding surface of a chain of any order (Sec. 3.2, Prop. 4).

The chain of order n (:func:`robustpi.plants.chain`) is::

    x_i' = x_(i+1) + f_i(x) + d_i   (i < n),   x_n' = b u + f_n(x) + d_n,
    |f_i(x)| <= kappa_i*||x||,  |d_i(t)| <= d_bar_i,

and the controller (:func:`robustpi.controllers.chain_pi`) drives
sigma = x_n + lam.q, q = (x_1, ..., x_(n-1)), into |sigma| <= sigma_bar. Then
x_n = sigma - lam.q, and the first n - 1 equations become (33)-(34)::

    dq/dt = A_lam q + B(q, t),   A_lam = companion(lam)   ((n-1) x (n-1)),
    B = (f_1 + d_1, ..., f_(n-2) + d_(n-2), f_(n-1) + d_(n-1) + sigma).

Only the *mismatched* levels 1..n-1 enter B (f_n, d_n are dominated by rho_l
of (31), :mod:`robustpi.tuning.chain`). The paper's cascade (30) is n = 4
with f_2 = f, d_2 = d1: B = (0, f + d1, sigma). (The printed B = (0, beta,
delta) bounds beta in ||x|| with the factor (1 + lam_bar); the derivation
below bounds it in ||q|| instead.)

**Perturbation gain of the general chain.** With ||x|| <=
sqrt(1 + ||lam||^2)*||q|| + sigma_bar (x = (q, -lam.q) + (0, sigma); tight
for q parallel to lam), ||B|| <= c0 + c1*||q|| with::

    c1 = ||kappa|| * sqrt(1 + ||lam||^2),     kappa = (kappa_1, ..., kappa_(n-1))
    c0 = ||d_bar|| + (1 + ||kappa||) * sigma_bar,   d_bar = (d_bar_1, ..., d_bar_(n-1))

(Euclidean norms over the mismatched levels; a scalar kappa or d_bar is that
norm). (35') c1 < lambda_min(Q)/(2 lambda_max(P)) is what the Lyapunov
argument needs (:func:`reduced_ultimate_bound`); the printed (35) puts
(1 + lam_bar) where sqrt(1 + ||lam||^2) belongs. The printed step is valid
exactly when ||lam||^2 <= 2 lam_bar + lam_bar^2, which every lam of order
n - 1 satisfies when lam_bar <= 2/(n - 2) (``docs/notes.rst``, "Chains of
any order").

Note that kappa here is the growth bound of f, not the exponent kappa of
gamma in (4) (paper note 7).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.linalg
import scipy.optimize

from .._validation import callback, count, nonnegative, positive, real_array, slopes
from ..hurwitz import hurwitz_check, is_hurwitz
from ..records import Check, Report

__all__ = [
    "companion",
    "solve_lyapunov",
    "lyapunov_check",
    "design_lambdas",
    "lams_from_poles",
    "perturbation_bounds",
    "reduced_ultimate_bound",
    "level_norm",
]


def companion(lams: Any) -> np.ndarray:
    """A_lam of (34): the companion matrix of s^m + lam_m s^(m-1) + ... + lam_1, m = n - 1.

    Parameters
    ----------
    lams : array_like, shape (m,)
        (lam_1, ..., lam_m), the coefficients of sigma = x_n + lam_1 x_1 +
        ... + lam_m x_m (m = n - 1 >= 1).

    Returns
    -------
    ndarray, shape (m, m)
        Ones on the superdiagonal, last row -lam.

    Raises
    ------
    ValueError
        If lams is not a non-empty 1-d array of finite numbers.

    Examples
    --------
    >>> companion([1.0, 3.0, 3.0])
    array([[ 0.,  1.,  0.],
           [ 0.,  0.,  1.],
           [-1., -3., -3.]])
    >>> companion([2.0])
    array([[-2.]])
    """
    lam = slopes("lams", lams)
    m = lam.size
    a = np.zeros((m, m))
    a[:-1, 1:] = np.eye(m - 1)
    a[-1] = -lam
    return a


def _q_matrix(Q: Any, m: int) -> np.ndarray:
    if Q is None:
        return np.eye(m)
    q = real_array("Q", Q)
    if q.shape != (m, m):
        raise ValueError(f"parameter 'Q' must have shape {(m, m)}, got {q.shape}")
    if not np.allclose(q, q.T, rtol=1e-12, atol=1e-14 * max(1.0, np.abs(q).max())):
        raise ValueError("parameter 'Q' must be symmetric")
    q = 0.5 * (q + q.T)
    low = float(np.linalg.eigvalsh(q)[0])
    if low <= 0:
        raise ValueError(f"parameter 'Q' must be positive definite (lambda_min(Q) = {low:.6g})")
    return q


def solve_lyapunov(lams: Any, Q: Any = None) -> np.ndarray:
    """The solution P of (36), P*A_lam + A_lam^T*P = -Q (Q = I by default), any order.

    Parameters
    ----------
    lams : array_like, shape (m,)
        (lam_1, ..., lam_m), the coefficients of sigma = x_n + lam_1 x_1 + ... + lam_m x_m
        (m = n - 1 >= 1; Sec. 3.2), i.e. of A_lam of (34).
    Q : array_like, shape (m, m), optional
        Symmetric positive definite right-hand side of (36); the identity by default.

    Returns
    -------
    ndarray, shape (m, m)
        The symmetric positive definite P of (36).

    Raises
    ------
    ValueError
        If lams is not Hurwitz (then (36) has no positive definite solution),
        Q is not symmetric positive definite of size n - 1, or the solve is
        inaccurate (relative residual ||PA + A'P + Q|| / (2||A|| ||P|| + ||Q||)
        above 1e-9: poles too close to the imaginary axis).

    Notes
    -----
    Uses :func:`scipy.linalg.solve_continuous_lyapunov` (the Bartels-Stewart
    algorithm [2]_; no slycot), which solves a X + X a^H = q, here with
    a = A_lam^T, q = -Q, for the equation (36) of [1]_.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.
    .. [2] R. H. Bartels and G. W. Stewart, "Solution of the matrix equation AX + XB = C",
           *Commun. ACM* 15(9), 820-826, 1972.

    Examples
    --------
    >>> solve_lyapunov([2.0])          # P = 1/(2 lam1)
    array([[0.25]])
    """
    lam = hurwitz_check(lams)
    a = companion(lam)
    q = _q_matrix(Q, lam.size)
    p = _lyap(a, q)
    if p is None:
        raise ValueError(
            "(36) is numerically singular for lams = "
            f"{np.array2string(lam, precision=6)}: A_lam has "
            "eigenvalues too close to the imaginary axis (or to -each other)"
        )
    return p


def _lyap(a: np.ndarray, q: np.ndarray) -> np.ndarray | None:
    """P with P a + a^T P = -q, or None if the solve is inaccurate or P is not > 0."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        p = scipy.linalg.solve_continuous_lyapunov(a.T, -q)
    p = 0.5 * (p + p.T)
    if not np.all(np.isfinite(p)):
        return None
    if _residual(p, a, q) > 1e-9 or np.linalg.eigvalsh(p)[0] <= 0:
        return None
    return p


def _residual(p: np.ndarray, a: np.ndarray, q: np.ndarray) -> float:
    """Relative residual (backward error) of (36): ||PA + A'P + Q|| / (2||A|| ||P|| + ||Q||).

    Frobenius norms. Bartels-Stewart is backward stable, so this is of the order of the
    machine epsilon whatever the size of P; a residual divided by ||Q|| alone grows with
    ||P||, which is large for slow poles of high order.
    """
    scale = 2.0 * np.linalg.norm(a) * np.linalg.norm(p) + np.linalg.norm(q)
    return float(np.linalg.norm(p @ a + a.T @ p + q) / max(scale, np.finfo(float).tiny))


def _ratio(P: np.ndarray, q: np.ndarray) -> tuple[float, np.ndarray]:
    eig_p = np.linalg.eigvalsh(P)
    return float(np.linalg.eigvalsh(q)[0] / (2.0 * eig_p[-1])), eig_p


def level_norm(name: str, value: Any, m: int) -> tuple[float, bool]:
    """(||value||_2, several) for a scalar bound or one bound per mismatched level 1..m.

    ``several`` is True when more than one level has a nonzero bound.

    Parameters
    ----------
    name : str
        Parameter name for error messages.
    value : float or array_like (m,)
    m : int
        Number of mismatched levels, n - 1.

    Returns
    -------
    (float, bool)

    Raises
    ------
    ValueError
        Naming ``name`` if a bound is negative or not finite, or a vector does
        not have m = n - 1 entries.

    Notes
    -----
    With more than one nonzero level the printed (35) of [1]_, derived for the
    single f of (30), does not apply, and only (35') is checked. A vector with
    one nonzero level is the paper's case at that level.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> level_norm("kappa", [0.0, 0.003, 0.0, 0.004], 4)
    (0.005, True)
    """
    arr = real_array(name, value)
    if arr.ndim == 0:
        return nonnegative(name, float(arr)), False
    if arr.shape != (m,):
        raise ValueError(
            f"parameter '{name}' must be a scalar or have one entry per mismatched level "
            f"1..{m} (n - 1 = {m}), got shape {arr.shape}"
        )
    if np.any(arr < 0):
        raise ValueError(f"parameter '{name}' must be nonnegative, got {arr}")
    return float(np.linalg.norm(arr)), int(np.count_nonzero(arr)) > 1


def lyapunov_check(lams: Any, kappa: Any, Q: Any = None) -> Report:
    """Check the tuning inequality (35) for the chain's sliding surface (any order).

    Solves the Lyapunov equation (36) for the surface's companion matrix and
    checks both the printed (35) and the (35') that the Lyapunov argument needs.

    Parameters
    ----------
    lams : array_like, shape (n - 1,)
        (lam_1, ..., lam_(n-1)); must be Hurwitz.
    kappa : float or array_like (n - 1,)
        Growth bound of the mismatched terms: one number bounds
        ||(f_1, ..., f_(n-1))|| <= kappa*||x|| (for (30), |f| <= kappa ||x||),
        or one kappa_i per level 1..n-1 (then their Euclidean norm enters).
        Not the exponent of gamma (paper note 7).
    Q : array_like (n-1, n-1), optional
        Symmetric positive definite right-hand side of (36); default I, which
        maximises lambda_min(Q)/lambda_max(P) (see :func:`design_lambdas`).

    Returns
    -------
    Report
        Checks (35) and (35'); values ``"P"``, ``"eig(P)"``, ``"lam_bar"``,
        ``"kappa_max"`` (35), ``"kappa_max (35')"``, ``"margin"`` (the
        smaller margin kappa_max - kappa of the checks), ``"residual (36)"``
        (relative: ||PA + A'P + Q|| / (2||A|| ||P|| + ||Q||)), ``"order n"``.

    Raises
    ------
    ValueError
        If lams is not Hurwitz (naming the Routh-Hurwitz condition), kappa is
        negative, not finite or of the wrong length, or Q is not symmetric
        positive definite of size n - 1.

    See Also
    --------
    design_lambdas : Slopes with the largest margin of these checks.
    reduced_ultimate_bound : The bound on q that (35') makes possible.

    Notes
    -----
    The Lyapunov equation (36) of [1]_ is P*A_lam + A_lam^T*P = -Q. The two
    checks are

    * (35'): c1 = kappa*sqrt(1 + ||lam||^2) < lambda_min(Q)/(2*lambda_max(P)),
    * (35): kappa <= kappa_max = lambda_min(Q)/(2*lambda_max(P)*(1 + lam_bar)),

    with lam_bar = max(lam_i). (35') is the condition the Lyapunov argument
    actually needs (see :func:`reduced_ultimate_bound`: c1 is the ||q||-gain
    of the perturbation B of (34); module docstring). (35) is as printed,
    checked when kappa is one number or only one level has kappa_i > 0 (the
    paper's single f); with f at several levels only (35') is checked.

    The two differ by the factor (1 + lam_bar) against sqrt(1 + ||lam||^2).
    The printed factor is the larger (more conservative) one when
    ||lam||^2 <= 2 lam_bar + lam_bar^2 (always for lam_bar <= 2/(n - 2)), and
    can be the smaller one otherwise (e.g. lam = (1, 3, 3): 4 against
    sqrt(20) = 4.47), so both are checked and ``.ok`` needs both
    (``docs/notes.rst``, "Chains of any order").

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> rep = lyapunov_check([0.84, 1.91, 1.61], kappa=0.02)
    >>> rep.ok, round(rep["kappa_max"], 4)
    (True, 0.0328)
    """
    lam = hurwitz_check(lams)
    m = lam.size
    kappa_n, per_level = level_norm("kappa", kappa, m)
    q = _q_matrix(Q, m)
    P = solve_lyapunov(lam, q)
    a = companion(lam)
    ratio, eig_p = _ratio(P, q)
    lam_bar = float(lam.max())
    kappa_max = ratio / (1.0 + lam_bar)
    growth = float(np.sqrt(1.0 + lam @ lam))
    kappa_max_derived = ratio / growth
    residual = _residual(P, a, q)
    label = "||kappa||" if per_level else "kappa"
    checks = []
    if not per_level:
        checks.append(Check(
            "(35) kappa <= lambda_min(Q)/(2 lambda_max(P)(1+lam_bar))", kappa_n, kappa_max, "<="
        ))
    checks.append(Check(
        f"(35') {label}*sqrt(1+|lam|^2) < lambda_min(Q)/(2 lambda_max(P))",
        kappa_n * growth,
        ratio,
        "<",
    ))
    values: dict[str, Any] = {
        "order n": m + 1,
        "lams": lam,
        f"{label} (growth of f)": kappa if per_level else kappa_n,
        "lam_bar": lam_bar,
        "P": P,
        "eig(P)": eig_p,
        "lambda_min(Q)": float(np.linalg.eigvalsh(q)[0]),
        "lambda_min(Q)/(2 lambda_max(P))": ratio,
        "kappa_max": kappa_max,
        "kappa_max (35')": kappa_max_derived,
        "margin": (kappa_max_derived if per_level else min(kappa_max, kappa_max_derived))
        - kappa_n,
        "residual (36)": residual,
        "poles of A_lam": np.linalg.eigvals(a),
    }
    notes = [
        "kappa is the growth bound |f| <= kappa*||x|| of the chain, not gamma's exponent.",
        "(35') is what the Lyapunov argument with ||B|| <= c0 + c1*||q|| needs.",
    ]
    if per_level:
        notes.append("f at several levels: ||kappa||_2 enters c1; (35) as printed has one f.")
    return Report(
        f"Tuning inequality (35) for lams = {np.array2string(lam, precision=4)} (n = {m + 1})",
        checks, values, notes,
    )


def lams_from_poles(v: Any, m: int) -> np.ndarray:
    """lams of prod_j (s^2 + 2 zeta_j w_j s + w_j^2) * (s + a) for v = log(zeta_j, w_j, [a]).

    The parametrisation :func:`design_lambdas` searches: m // 2 quadratic
    factors and, for odd m, one real pole -a.

    Parameters
    ----------
    v : array_like
        m real numbers: log(zeta_1), log(w_1), log(zeta_2), log(w_2), ..., and, when
        m is odd, log(a), which is read from the last entry.
    m : int
        Degree of the polynomial, m = n - 1 (>= 0).

    Returns
    -------
    ndarray, shape (m,)
        (lam_1, ..., lam_m), the coefficients of s^m + lam_m s^(m-1) + ... + lam_1
        (lowest power first); A_lam of (34) is Hurwitz for every finite v.

    Raises
    ------
    IndexError
        If ``v`` has fewer than m entries (the function does not check its input;
        it is the inner map of :func:`design_lambdas`).
    ValueError
        If ``v`` holds non-numeric values.
    TypeError
        If ``m`` is not an integer.

    Notes
    -----
    zeta > 0; zeta < 1 is a complex pair, zeta >= 1 two real poles. Every
    Hurwitz polynomial of degree m has such a factorisation, and every v gives
    a Hurwitz polynomial, so the search over v is unconstrained.

    Examples
    --------
    >>> lams_from_poles([0.0, 0.0, 0.0], 3)     # (s^2 + 2 s + 1)(s + 1) = (s + 1)^3
    array([1., 3., 3.])
    """
    e = np.exp(np.asarray(v, dtype=float))
    poly = np.array([1.0])
    for j in range(m // 2):
        zeta, w = e[2 * j], e[2 * j + 1]
        poly = np.convolve(poly, [1.0, 2.0 * zeta * w, w * w])
    if m % 2:
        poly = np.convolve(poly, [1.0, e[-1]])
    return poly[1:][::-1].copy()


def _pattern(sigma: float, omega: float, m: int) -> np.ndarray:
    """log-parameters of poles -sigma +- i*omega*(j + 1/2)/k (and -sigma for odd m)."""
    k = m // 2
    v: list[float] = []
    for j in range(k):
        w = float(np.hypot(sigma, omega * (j + 0.5) / k))
        v += [np.log(sigma / w), np.log(w)]
    if m % 2:
        v.append(np.log(sigma))
    return np.array(v)


def _certified(lam: np.ndarray, q: np.ndarray, printed: bool) -> float:
    """The kappa that (35') (and (35) if ``printed``) certify for lam (0 if not Hurwitz)."""
    if not np.all(np.isfinite(lam)) or not is_hurwitz(lam):
        return 0.0
    p = _lyap(companion(lam), q)
    if p is None:
        return 0.0
    ratio, _ = _ratio(p, q)
    growth = float(np.sqrt(1.0 + lam @ lam))
    return ratio / (max(1.0 + lam.max(), growth) if printed else growth)


def design_lambdas(
    kappa: Any,
    *,
    n: int = 4,
    Q: Any = None,
    lam_max: float | None = None,
    n_starts: int = 2,
    check: Callable[[], None] | None = None,
) -> np.ndarray:
    """Hurwitz lams of order n - 1 with the largest (35) margin kappa_max(lams) - kappa.

    Maximises the growth bound that :func:`lyapunov_check` certifies, so the
    result passes every check of :func:`lyapunov_check`.

    Parameters
    ----------
    kappa : float or array_like (n - 1,)
        Growth bound of the mismatched f (as for :func:`lyapunov_check`).
    n : int, default 4
        Order of the chain, 2 to 24 (a work budget: the search costs about
        m^3 per evaluation and certifies kappa ~ 0.14/4.4^(n-3), below 1e-16
        beyond n = 24); lams has n - 1 entries. 4 is Sec. 3.2.
    Q : array_like (n-1, n-1), optional
        Right-hand side of (36); default I.
    lam_max : float, optional
        Upper limit on every lam_i (actuator and noise considerations); the
        search then penalises larger coefficients.
    n_starts : int, default 2
        Number of chained Nelder-Mead runs, 1 to 100 (a work budget: each run
        takes up to 0.2 s).
    check : callable, optional
        Called with no arguments before every evaluation of the objective (some
        600*(n - 1) per run, 0.4 ms each at n = 20); whatever it raises stops the
        search and propagates unchanged, so that a wall-clock budget can end it
        (:mod:`robustpi.design` passes its deadline, through
        :func:`~robustpi.tuning.design_chain` for chains).

    Returns
    -------
    ndarray, shape (n - 1,)
        (lam_1, ..., lam_(n-1)).

    Raises
    ------
    ValueError
        If n is not an integer in 2..24, kappa is invalid, ``n_starts`` is not an
        integer in 1..100, ``check`` is not callable, or
        no lams found satisfies the checks for ``kappa``; the message gives the
        largest certified kappa found.

    See Also
    --------
    lyapunov_check : The checks the result passes.
    lams_from_poles : The parametrisation searched.

    Notes
    -----
    *Objective.* Maximise the certified growth bound of (35)-(36) of [1]_::

        kappa_cert(lam) = lambda_min(Q) / (2*lambda_max(P(lam)) * g(lam)),
        g = max(1 + lam_bar, sqrt(1 + ||lam||^2))  (one f: (35) and (35'))
        g = sqrt(1 + ||lam||^2)                    (f at several levels: (35'))

    *Search: poles, then Nelder-Mead.* The polynomial is parametrised by its
    factors (:func:`lams_from_poles`: log(zeta_j, w_j) of m // 2 quadratics,
    log(a) of a real pole for odd m; m = n - 1 parameters, unconstrained,
    every point Hurwitz). A search over polynomial coefficients would have to
    stay inside the Hurwitz region, which for m >= 4 is not convex and thin;
    the pole parametrisation covers it exactly. The start is the best of a
    10 x 10 scan of pole patterns -sigma +- i*omega*(j + 1/2)/k (the optima
    found have nearly equal real parts and spread imaginary parts); from it,
    ``n_starts`` Nelder-Mead runs (scipy's adaptive simplex [2]_, each restarted
    from the previous result, which re-expands a collapsed simplex). Nelder-
    Mead, not a gradient method, because kappa_cert is not differentiable
    where lambda_max(P) is a double eigenvalue or where the two factors of g
    cross, which is where optima tend to sit. Measured: 0.04 s (n = 3) to
    0.4 s (n = 9), with the same optimum as 6 random restarts.

    The objective has a finite maximiser for n >= 3: slow poles make P large,
    fast poles make lam large. For Q = I the supremum is about 0.140, 0.0328,
    0.0081, 0.0019, 4.2e-4, 9.1e-5, 2.0e-5 for n = 3..9 (a factor of about
    4.4 per order; ``docs/notes.rst``); for n = 4 at lam = (0.844, 1.910,
    1.613). For n = 2, kappa_cert = lam/(1 + lam) grows without bound in lam:
    ``lam_max`` is required and is the answer.

    *Why Q = I.* kappa_max scales with lambda_min(Q)/lambda_max(P(Q)), which
    is invariant to scaling Q and is largest at Q = I: with P_I the solution
    for Q = I, linearity of (36) and Q >= lambda_min(Q)*I give
    P(Q) >= lambda_min(Q)*P_I, so lambda_min(Q)/lambda_max(P(Q)) <=
    1/lambda_max(P_I). Other Q only shrink the certified kappa.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.
    .. [2] J. C. Lagarias, J. A. Reeds, M. H. Wright and P. E. Wright, "Convergence
           properties of the Nelder-Mead simplex method in low dimensions", *SIAM J.
           Optim.* 9(1), 112-147, 1998.

    Examples
    --------
    >>> lams = design_lambdas(0.02)
    >>> np.round(lams, 3)
    array([0.844, 1.91 , 1.613])
    >>> design_lambdas(0.001, n=6).shape
    (5,)
    """
    m = count("n", n, minimum=2, maximum=_MAX_ORDER, budget="work") - 1
    kappa_n, per_level = level_norm("kappa", kappa, m)
    q = _q_matrix(Q, m)
    cap = None if lam_max is None else positive("lam_max", lam_max)
    n_starts = count("n_starts", n_starts, minimum=1, maximum=_MAX_STARTS, budget="work")
    check = callback("check", check)
    printed = not per_level
    if m == 1:
        if cap is None:
            raise ValueError(
                "for n = 2 the certified kappa lam/(1 + lam) grows without bound in lam: give "
                "'lam_max'"
            )
        lam = np.array([cap])
    else:
        lam = _search(q, m, printed, cap, n_starts, check)
    achieved = _certified(lam, q, printed)
    feasible = cap is None or lam.max() <= cap
    if not feasible or achieved <= kappa_n:
        raise ValueError(
            f"(35) cannot be met: kappa = {kappa_n:.6g} exceeds the largest certified "
            f"kappa_max = {achieved:.6g} found for n = {m + 1} (lam = "
            f"{np.array2string(lam, precision=4)}"
            + (f", lam_max = {cap:g}" if cap is not None else "")
            + ")"
        )
    return lam


_MAX_STARTS = 100
"""Work budget of :func:`design_lambdas`: chained Nelder-Mead runs."""

_MAX_ORDER = 24
"""Largest chain order :func:`design_lambdas` searches (kappa_cert < 1e-16 beyond)."""

def _search(q: np.ndarray, m: int, printed: bool, cap: float | None, runs: int,
            check: Callable[[], None] | None = None) -> np.ndarray:
    """Pattern scan, then chained Nelder-Mead in the pole parametrisation (``check()`` first
    at every evaluation)."""

    q_low = float(np.linalg.eigvalsh(q)[0])
    mq = -q

    def objective(v: np.ndarray) -> float:
        # every v is Hurwitz by construction, so the Routh test and the residual
        # check of _certified are left to the final candidate
        if check is not None:
            check()
        lam = lams_from_poles(v, m)
        if cap is not None and lam.max() > cap:
            return float(lam.max() - cap)  # infeasible: worse than any feasible lam
        a = companion(lam)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            p = scipy.linalg.solve_continuous_lyapunov(a.T, mq)
        top = float(np.linalg.eigvalsh(0.5 * (p + p.T))[-1])
        if not np.isfinite(top) or top <= 0:
            return 0.0
        growth = float(np.sqrt(1.0 + lam @ lam))
        g = max(1.0 + float(lam.max()), growth) if printed else growth
        return -q_low / (2.0 * top * g)

    best_v, best_f = None, np.inf
    for sigma in np.geomspace(0.05, 2.0, 10):
        for omega in np.geomspace(0.2, 6.0, 10):
            v = _pattern(float(sigma), float(omega), m)
            val = objective(v)
            if val < best_f:
                best_v, best_f = v, val
    assert best_v is not None
    v = best_v
    for _ in range(runs):
        res = scipy.optimize.minimize(
            objective, v, method="Nelder-Mead",
            options={"xatol": 1e-10, "fatol": 1e-17, "maxfev": 600 * m, "adaptive": True},
        )
        if res.fun <= best_f:
            v, best_f = res.x, res.fun
    return lams_from_poles(v, m)


def perturbation_bounds(
    lams: Any, kappa: Any, d_bar: Any, sigma_bar: float
) -> tuple[float, float]:
    """(c0, c1) with ||B(q, t)|| <= c0 + c1*||q|| for the reduced system (34), any order.

    Parameters
    ----------
    lams : array_like (n - 1,)
        Hurwitz slopes of sigma = x_n + lam.q (A_lam of (34)): the reduced system
        (34) that the bound serves exists only on a Hurwitz surface.
    kappa : float or array_like (n - 1,)
        Growth bound(s) of the mismatched f_1..f_(n-1).
    d_bar : float or array_like (n - 1,)
        Bound(s) of the mismatched d_1..d_(n-1) (for (30): d1_bar).
    sigma_bar : float
        Bound on |sigma|.

    Returns
    -------
    (c0, c1) : tuple of float
        The constant and the growth rate of the bound on ||B||.

    Raises
    ------
    ValueError
        If ``lams`` is not Hurwitz (naming the Routh-Hurwitz condition that fails)
        or not a non-empty 1-d array of finite numbers, a bound in ``kappa`` or
        ``d_bar`` is negative or not finite or a vector of them does not have n - 1
        entries, or ``sigma_bar`` is negative or not finite. Zero bounds are valid:
        kappa = 0 is a chain without mismatched nonlinearity, sigma_bar = 0 an
        ideal sliding mode.

    Notes
    -----
    With |sigma| <= sigma_bar, x_n = sigma - lam.q, so
    x = (q, -lam.q) + (0, sigma) and ||x|| <= sqrt(1 + ||lam||^2)*||q|| +
    sigma_bar. B = (f_1 + d_1, ..., f_(n-1) + d_(n-1) + sigma) gives
    ||B|| <= ||f|| + ||d|| + |sigma| <= ||kappa||*||x|| + ||d_bar|| + sigma_bar,
    hence::

        c0 = ||d_bar|| + (1 + ||kappa||)*sigma_bar   (d, sigma, and f's share of sigma)
        c1 = ||kappa||*sqrt(1 + ||lam||^2)           (f's share of q, through x_n too)

    For (30) of [1]_ (n = 4, f and d1 at level 2), ||d_bar|| = d1_bar and
    ||kappa|| = kappa.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> c0, c1 = perturbation_bounds([1.0, 3.0, 3.0], 0.01, 0.02, 0.001)
    >>> round(c0, 8), round(c1, 8)                 # c1 = 0.01*sqrt(20)
    (0.02101, 0.04472136)
    """
    lam = hurwitz_check(lams)
    m = lam.size
    kappa_n, _ = level_norm("kappa", kappa, m)
    d_n, _ = level_norm("d_bar (d1_bar of (30))", d_bar, m)
    sigma_bar = nonnegative("sigma_bar", sigma_bar)
    c0 = d_n + (1.0 + kappa_n) * sigma_bar
    c1 = kappa_n * float(np.sqrt(1.0 + lam @ lam))
    return c0, c1


def reduced_ultimate_bound(
    lams: Any,
    kappa: Any,
    d_bar: Any,
    sigma_bar: float,
    *,
    Q: Any = None,
    theta: float = 1.0,
) -> float:
    """Ultimate bound on ||q||, q = (x_1, ..., x_(n-1)), once |sigma| <= sigma_bar.

    The bound that Note 1 of the paper omits (paper note 9), for a chain of any order.

    Parameters
    ----------
    lams : array_like, shape (n - 1,)
        Hurwitz (lam_1, ..., lam_(n-1)).
    kappa : float or array_like (n - 1,)
        Growth bound(s) of the mismatched f.
    d_bar : float or array_like (n - 1,)
        Bound(s) of the mismatched d (for (30): d1_bar).
    sigma_bar : float
        Ultimate bound on |sigma| (e.g. :func:`~robustpi.tuning.guaranteed_bound`
        for any admissible disturbance, or the (16) root for slowly varying
        ones, see :func:`robustpi.paper.cascade.run`).
    Q : array_like (n-1, n-1), optional
        Right-hand side of (36), default I.
    theta : float, default 1
        In (0, 1].

    Returns
    -------
    float
        b(theta).

    Raises
    ------
    ValueError
        If c1 >= lambda_min(Q)/(2 lambda_max(P)) (no bound from this
        argument), naming the inequality and by how much.

    See Also
    --------
    perturbation_bounds : The (c0, c1) of the bound on B.
    lyapunov_check : The condition (35') the bound needs.

    Notes
    -----
    The bound is the nonvanishing-perturbation argument of [2]_ (Lemma 9.2)
    applied to the reduced system (34) of [1]_. Take V = q^T P q with P from
    (36). Along (34), dq = A_lam q + B with ||B|| <= c0 + c1*||q||
    (:func:`perturbation_bounds`)::

        dV/dt = -q^T Q q + 2 q^T P B
              <= -lambda_min(Q) ||q||^2 + 2 lambda_max(P) ||q|| (c0 + c1 ||q||)
              =  -(lambda_min(Q) - 2 lambda_max(P) c1) ||q||^2 + 2 lambda_max(P) c0 ||q||.

    If c1 < lambda_min(Q)/(2 lambda_max(P)) (condition (35') of
    :func:`lyapunov_check`), let a = lambda_min(Q) - 2 lambda_max(P) c1 > 0.
    For 0 < theta < 1, dV/dt <= -(1 - theta) a ||q||^2 whenever
    ||q|| >= mu = 2 lambda_max(P) c0 / (theta a). Since
    lambda_min(P) ||q||^2 <= V <= lambda_max(P) ||q||^2, every trajectory
    enters the sublevel set {V <= lambda_max(P) mu^2} in finite time and
    stays, so ultimately::

        ||q|| <= b(theta) = mu * sqrt(lambda_max(P) / lambda_min(P))
               = 2 lambda_max(P) c0 sqrt(lambda_max(P)/lambda_min(P)) / (theta a).

    ``theta = 1`` gives the infimum over theta, a bound on
    limsup ||q(t)||; any theta < 1 gives a bound reached in finite time.
    Then ||x|| <= sqrt(1 + ||lam||^2) b + sigma_bar (the x_bar of Prop. 4).

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.
    .. [2] H. K. Khalil, *Nonlinear Systems*, 3rd ed., Prentice Hall, 2002.

    Examples
    --------
    >>> round(reduced_ultimate_bound([0.844, 1.910, 1.613], 0.02, 0.02, 0.005), 3)
    2.09
    """
    lam = hurwitz_check(lams)
    theta = positive("theta", theta)
    if theta > 1:
        raise ValueError(f"parameter 'theta' must be in (0, 1], got {theta:g}")
    c0, c1 = perturbation_bounds(lam, kappa, d_bar, sigma_bar)
    q = _q_matrix(Q, lam.size)
    P = solve_lyapunov(lam, q)
    eig_p = np.linalg.eigvalsh(P)
    lq = float(np.linalg.eigvalsh(q)[0])
    a = lq - 2.0 * eig_p[-1] * c1
    if a <= 0:
        raise ValueError(
            f"no ultimate bound on q: c1 = kappa*sqrt(1+|lam|^2) = {c1:.6g} must be < "
            f"lambda_min(Q)/(2 lambda_max(P)) = {lq / (2 * eig_p[-1]):.6g} "
            f"(fails by {-a / (2 * eig_p[-1]):.4g})"
        )
    return float(2.0 * eig_p[-1] * c0 * np.sqrt(eig_p[-1] / eig_p[0]) / (theta * a))
