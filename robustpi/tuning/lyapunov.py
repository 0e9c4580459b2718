"""Lyapunov tuning of the sliding surface of the fourth-order cascade (Sec. 3.2).

Plant (30) is::

    dx1 = x2,  dx2 = x3 + f(x) + d1,  dx3 = x4,  dx4 = u + d2,
    |f(x)| <= kappa*||x||,  |d_i(t)| <= d_i_bar,

and the controller (32) drives sigma = x4 + lam1*x1 + lam2*x2 + lam3*x3 into
|sigma| <= sigma_bar. Then x4 = -lam.q + sigma with q = (x1, x2, x3), and the
first three equations of (30) become (33)-(34)::

    dq/dt = A_lam q + B(q, t),   A_lam = [[0, 1, 0], [0, 0, 1], [-lam1, -lam2, -lam3]],
    B(q, t) = (0, f(x) + d1, sigma).

(The printed B = (0, beta, delta) puts sigma in the third row correctly but
its bound on beta is stated in ||x|| with the factor (1 + lam_bar); the
derivation below bounds it in ||q|| instead.)

This module solves the Lyapunov equation (36), checks the tuning inequality
(35), designs lam for the largest margin, gives the ultimate bound on q that
Note 1 of the paper omits (NOTES.md item 9), and the lumping rho_l, r_bar of
(31) that the conditions (14) are checked with.

Note that the kappa of (35) is the growth bound of f, not the exponent kappa
of gamma in (4) (NOTES.md item 7).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
import scipy.optimize

from .._validation import check_shape, finite, nonnegative, positive, real_array
from ..controllers.cascade_pi import CASCADE_FORMS
from .report import Check, Report

__all__ = [
    "companion",
    "hurwitz_check",
    "solve_lyapunov",
    "lyapunov_check",
    "design_lambdas",
    "perturbation_bounds",
    "reduced_ultimate_bound",
    "CascadeRho",
    "cascade_rho",
]


def _lams(lams: Any) -> np.ndarray:
    return check_shape("lams", real_array("lams", lams), (3,))


def companion(lams: Any) -> np.ndarray:
    """A_lam of (34), the companion matrix of s^3 + lam3*s^2 + lam2*s + lam1.

    Parameters
    ----------
    lams : array_like, shape (3,)
        (lam1, lam2, lam3), the coefficients of sigma = x4 + lam1*x1 +
        lam2*x2 + lam3*x3.

    Returns
    -------
    ndarray, shape (3, 3)
        [[0, 1, 0], [0, 0, 1], [-lam1, -lam2, -lam3]].

    Examples
    --------
    >>> companion([1.0, 3.0, 3.0])
    array([[ 0.,  1.,  0.],
           [ 0.,  0.,  1.],
           [-1., -3., -3.]])
    """
    lam = _lams(lams)
    return np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-lam[0], -lam[1], -lam[2]]])


def hurwitz_check(lams: Any) -> np.ndarray:
    """Return lams as an array, or raise unless A_lam is Hurwitz.

    By the Routh-Hurwitz criterion, s^3 + lam3*s^2 + lam2*s + lam1 is
    Hurwitz if and only if lam1, lam2, lam3 > 0 and lam3*lam2 > lam1.

    Raises
    ------
    ValueError
        Naming the first Routh-Hurwitz condition that fails and by how much.
    """
    lam = _lams(lams)
    for i, value in enumerate(lam, start=1):
        if value <= 0:
            raise ValueError(
                f"lams is not Hurwitz: Routh-Hurwitz condition lam{i} > 0 fails "
                f"(lam{i} = {value:.6g}, by {-value:.4g})"
            )
    if lam[2] * lam[1] <= lam[0]:
        raise ValueError(
            f"lams is not Hurwitz: Routh-Hurwitz condition lam3*lam2 > lam1 fails by "
            f"{lam[0] - lam[2] * lam[1]:.4g} (lam3*lam2 = {lam[2] * lam[1]:.6g}, "
            f"lam1 = {lam[0]:.6g})"
        )
    return lam


def _q_matrix(Q: Any) -> np.ndarray:
    if Q is None:
        return np.eye(3)
    q = check_shape("Q", real_array("Q", Q), (3, 3))
    if not np.allclose(q, q.T, rtol=1e-12, atol=1e-14 * max(1.0, np.abs(q).max())):
        raise ValueError("parameter 'Q' must be symmetric")
    q = 0.5 * (q + q.T)
    low = float(np.linalg.eigvalsh(q)[0])
    if low <= 0:
        raise ValueError(f"parameter 'Q' must be positive definite (lambda_min(Q) = {low:.6g})")
    return q


def solve_lyapunov(lams: Any, Q: Any = None) -> np.ndarray:
    """The solution P of (36), P*A_lam + A_lam^T*P = -Q (Q = I by default).

    Uses :func:`scipy.linalg.solve_continuous_lyapunov` (Bartels-Stewart; no
    slycot), which solves a X + X a^H = q, here with a = A_lam^T, q = -Q.

    Raises
    ------
    ValueError
        If lams is not Hurwitz (then (36) has no positive definite solution),
        Q is not symmetric positive definite, or the solve is inaccurate
        (relative residual above 1e-9: poles too close to the imaginary axis).
    """
    a = companion(hurwitz_check(lams))
    q = _q_matrix(Q)
    p = _lyap(a, q)
    if p is None:
        raise ValueError(
            "(36) is numerically singular for lams = "
            f"{np.array2string(np.asarray(lams, dtype=float), precision=6)}: A_lam has "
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
    residual = np.linalg.norm(p @ a + a.T @ p + q) / np.linalg.norm(q)
    if residual > 1e-9 or np.linalg.eigvalsh(p)[0] <= 0:
        return None
    return p


def _ratio(P: np.ndarray, q: np.ndarray) -> tuple[float, np.ndarray]:
    eig_p = np.linalg.eigvalsh(P)
    return float(np.linalg.eigvalsh(q)[0] / (2.0 * eig_p[-1])), eig_p


def lyapunov_check(lams: Any, kappa: float, Q: Any = None) -> Report:
    """Check the tuning inequality (35) for the cascade's sliding surface.

    Solves (36), P*A_lam + A_lam^T*P = -Q, and checks

    (35)  kappa <= kappa_max = lambda_min(Q) / (2*lambda_max(P)*(1 + lam_bar)),
          lam_bar = max(lam_i), as printed;

    (35') c1 = kappa*sqrt(1 + ||lam||^2) < lambda_min(Q) / (2*lambda_max(P)),
          the condition the Lyapunov argument actually needs (see
          :func:`reduced_ultimate_bound`: c1 is the ||q||-gain of the
          perturbation B of (34)).

    The two differ by the factor (1 + lam_bar) against sqrt(1 + ||lam||^2).
    The printed factor is the larger (more conservative) one when lam_bar
    <= 1, and can be the smaller one when lam_bar > 1 (e.g. lam = (1, 3, 3):
    4 against sqrt(20) = 4.47), so both are checked and ``.ok`` needs both.

    Parameters
    ----------
    lams : array_like, shape (3,)
        (lam1, lam2, lam3); must be Hurwitz.
    kappa : float
        Growth bound of f in (30), |f(x)| <= kappa*||x|| (>= 0). Not the
        exponent of gamma (NOTES.md item 7).
    Q : array_like (3, 3), optional
        Symmetric positive definite right-hand side of (36); default I, which
        maximises lambda_min(Q)/lambda_max(P) (see :func:`design_lambdas`).

    Returns
    -------
    Report
        Checks (35) and (35'); values ``"P"``, ``"eig(P)"``, ``"lam_bar"``,
        ``"kappa_max"`` (35), ``"kappa_max (35')"``, ``"margin"`` (the
        smaller margin kappa_max - kappa of the two), ``"residual (36)"``
        (relative).

    Raises
    ------
    ValueError
        If lams is not Hurwitz (naming the Routh-Hurwitz condition), kappa is
        negative or not finite, or Q is not symmetric positive definite.

    Examples
    --------
    >>> rep = lyapunov_check([0.84, 1.91, 1.61], kappa=0.02)
    >>> rep.ok, round(rep["kappa_max"], 4)
    (True, 0.0328)
    """
    lam = hurwitz_check(lams)
    kappa = nonnegative("kappa", kappa)
    q = _q_matrix(Q)
    P = solve_lyapunov(lam, q)
    a = companion(lam)
    ratio, eig_p = _ratio(P, q)
    lam_bar = float(lam.max())
    kappa_max = ratio / (1.0 + lam_bar)
    growth = float(np.sqrt(1.0 + lam @ lam))
    kappa_max_derived = ratio / growth
    residual = float(
        np.linalg.norm(P @ a + a.T @ P + q) / max(np.linalg.norm(q), np.finfo(float).tiny)
    )
    checks = [
        Check(
            "(35) kappa <= lambda_min(Q)/(2 lambda_max(P)(1+lam_bar))", kappa, kappa_max, "<="
        ),
        Check(
            "(35') kappa*sqrt(1+|lam|^2) < lambda_min(Q)/(2 lambda_max(P))",
            kappa * growth,
            ratio,
            "<",
        ),
    ]
    values: dict[str, Any] = {
        "lams": lam,
        "kappa (growth of f)": kappa,
        "lam_bar": lam_bar,
        "P": P,
        "eig(P)": eig_p,
        "lambda_min(Q)": float(np.linalg.eigvalsh(q)[0]),
        "lambda_min(Q)/(2 lambda_max(P))": ratio,
        "kappa_max": kappa_max,
        "kappa_max (35')": kappa_max_derived,
        "margin": min(kappa_max, kappa_max_derived) - kappa,
        "residual (36)": residual,
        "poles of A_lam": np.linalg.eigvals(a),
    }
    notes = [
        "kappa is the growth bound |f| <= kappa*||x|| of (30), not gamma's exponent.",
        "(35') is what the Lyapunov argument with ||B|| <= c0 + c1*||q|| needs.",
    ]
    return Report(f"Tuning inequality (35) for lams = {np.array2string(lam, precision=4)}",
                  checks, values, notes)


def _lams_from_factors(v: np.ndarray) -> np.ndarray:
    """lams of (s + a)(s^2 + 2*zeta*w*s + w^2) for v = log(a, zeta, w)."""
    a, zeta, w = np.exp(v)
    return np.array([a * w * w, w * w + 2.0 * zeta * w * a, a + 2.0 * zeta * w])


def _certified_kappa(lam: np.ndarray, q: np.ndarray) -> float:
    """min of the kappa_max of (35) and (35') for a Hurwitz lam (else 0)."""
    if not (np.all(lam > 0) and lam[2] * lam[1] > lam[0]) or not np.all(np.isfinite(lam)):
        return 0.0
    p = _lyap(companion(lam), q)
    if p is None:
        return 0.0
    ratio, _ = _ratio(p, q)
    return ratio / max(1.0 + lam.max(), float(np.sqrt(1.0 + lam @ lam)))


def design_lambdas(
    kappa: float,
    *,
    Q: Any = None,
    lam_max: float | None = None,
    n_starts: int = 12,
    seed: int = 0,
) -> np.ndarray:
    """Hurwitz lams with the largest (35) margin kappa_max(lams) - kappa.

    *Objective.* Maximise the certified growth bound

        kappa_cert(lam) = lambda_min(Q) / (2*lambda_max(P(lam)) * max(1 + lam_bar,
                          sqrt(1 + ||lam||^2)))

    i.e. the smaller of the kappa_max of (35) and of (35')
    (:func:`lyapunov_check`), so the result passes both. The search runs over
    all Hurwitz cubics, parametrised by their factorisation
    s^3 + lam3 s^2 + lam2 s + lam1 = (s + a)(s^2 + 2 zeta w s + w^2) with
    a, zeta, w > 0 (every Hurwitz cubic has one real root -a; the quadratic
    factor covers a complex pair, zeta < 1, or two real roots, zeta >= 1).
    Nelder-Mead in log(a, zeta, w) from ``n_starts`` seeded starts. The
    objective has a finite maximiser: slow poles make P large, fast poles make
    lam_bar large. For Q = I the supremum is about 0.0328, at lam close to
    (0.84, 1.91, 1.61) (poles -0.66 and -0.48 +- 1.03j): (35) certifies no
    kappa above that, for any lam and any Q.

    *Why Q = I.* kappa_max scales with lambda_min(Q)/lambda_max(P(Q)), which is invariant
    to scaling Q and is largest at Q = I: with P_I the solution for Q = I,
    linearity of (36) and Q >= lambda_min(Q)*I give P(Q) >= lambda_min(Q)*P_I,
    so lambda_max(P(Q)) >= lambda_min(Q)*lambda_max(P_I), i.e.
    lambda_min(Q)/lambda_max(P(Q)) <= 1/lambda_max(P_I). Other Q only
    shrink the certified kappa (tested with random Q).

    Parameters
    ----------
    kappa : float
        Growth bound of f, >= 0.
    Q : array_like (3, 3), optional
        Right-hand side of (36); default I.
    lam_max : float, optional
        Upper limit on every lam_i (actuator and noise considerations); the
        search then penalises larger coefficients.
    n_starts : int, default 12
        Number of Nelder-Mead starts.
    seed : int, default 0
        Seed of the start points (the result is deterministic).

    Returns
    -------
    ndarray, shape (3,)
        (lam1, lam2, lam3).

    Raises
    ------
    ValueError
        If no lams found satisfies (35) and (35') for ``kappa``; the message
        gives the largest certified kappa found.
    """
    kappa = nonnegative("kappa", kappa)
    q = _q_matrix(Q)
    cap = None if lam_max is None else positive("lam_max", lam_max)
    if int(n_starts) < 1:
        raise ValueError(f"parameter 'n_starts' must be >= 1, got {n_starts!r}")

    def objective(v: np.ndarray) -> float:
        lam = _lams_from_factors(v)
        if cap is not None and lam.max() > cap:
            return float(lam.max() - cap)  # infeasible: worse than any feasible lam
        return -_certified_kappa(lam, q)

    rng = np.random.default_rng(seed)
    starts = np.vstack([np.log([0.6, 0.45, 1.1]), rng.normal(0.0, 1.0, (int(n_starts) - 1, 3))])
    best_v, best_f = starts[0], np.inf
    for start in starts:
        res = scipy.optimize.minimize(
            objective, start, method="Nelder-Mead",
            options={"xatol": 1e-9, "fatol": 1e-13, "maxiter": 4000},
        )
        if res.fun < best_f:
            best_v, best_f = res.x, res.fun
    lam = _lams_from_factors(best_v)
    achieved = _certified_kappa(lam, q)
    feasible = cap is None or lam.max() <= cap
    if not feasible or achieved <= kappa:
        raise ValueError(
            f"(35) cannot be met: kappa = {kappa:.6g} exceeds the largest certified "
            f"kappa_max = {achieved:.6g} found (lam = {np.array2string(lam, precision=4)}"
            + (f", lam_max = {cap:g}" if cap is not None else "")
            + ")"
        )
    return lam


def perturbation_bounds(
    lams: Any, kappa: float, d1_bar: float, sigma_bar: float
) -> tuple[float, float]:
    """(c0, c1) with ||B(q, t)|| <= c0 + c1*||q|| for the reduced system (34).

    With |sigma| <= sigma_bar, x4 = sigma - lam.q, so
    x = (q, -lam.q) + (0, sigma) and ||x|| <= sqrt(1 + ||lam||^2)*||q|| +
    sigma_bar. B = (0, f(x) + d1, sigma) gives
    ||B|| <= |f + d1| + |sigma| <= kappa*||x|| + d1_bar + sigma_bar, hence::

        c0 = d1_bar + (1 + kappa)*sigma_bar      (d1, sigma, and f's share of sigma)
        c1 = kappa*sqrt(1 + ||lam||^2)           (f's share of q, through x4 too)

    Returns
    -------
    (c0, c1) : tuple of float
    """
    lam = _lams(lams)
    kappa = nonnegative("kappa", kappa)
    d1_bar = nonnegative("d1_bar", d1_bar)
    sigma_bar = nonnegative("sigma_bar", sigma_bar)
    c0 = d1_bar + (1.0 + kappa) * sigma_bar
    c1 = kappa * float(np.sqrt(1.0 + lam @ lam))
    return c0, c1


def reduced_ultimate_bound(
    lams: Any,
    kappa: float,
    d1_bar: float,
    sigma_bar: float,
    *,
    Q: Any = None,
    theta: float = 1.0,
) -> float:
    """Ultimate bound on ||q||, q = (x1, x2, x3), once |sigma| <= sigma_bar.

    The bound that Note 1 of the paper omits (NOTES.md item 9), by the
    nonvanishing-perturbation argument (Khalil, Nonlinear Systems, 3rd ed.,
    Lemma 9.2).

    *Derivation.* Take V = q^T P q with P from (36). Along (34), dq = A_lam q + B with
    ||B|| <= c0 + c1*||q|| (:func:`perturbation_bounds`)::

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

    Parameters
    ----------
    lams : array_like, shape (3,)
        Hurwitz (lam1, lam2, lam3).
    kappa : float
        Growth bound of f.
    d1_bar : float
        Bound on |d1|.
    sigma_bar : float
        Ultimate bound on |sigma| (e.g. :func:`~robustpi.tuning.guaranteed_bound`
        for any admissible disturbance, or the (16) root for slowly varying
        ones, see :func:`robustpi.paper.cascade.run`).
    Q : array_like (3, 3), optional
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
    """
    lam = hurwitz_check(lams)
    theta = positive("theta", theta)
    if theta > 1:
        raise ValueError(f"parameter 'theta' must be in (0, 1], got {theta:g}")
    c0, c1 = perturbation_bounds(lam, kappa, d1_bar, sigma_bar)
    q = _q_matrix(Q)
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


@dataclass(frozen=True)
class CascadeRho:
    """rho_l(x) = rho0 + rho1*||x|| and the lumped bound r_bar of (31).

    With this rho_l, the lumped perturbation p of (31) satisfies
    |p| <= r_bar, so the conditions (14) are checked with this r_bar
    (:func:`robustpi.tuning.check_conditions`). Calling the object evaluates
    rho_l on x of shape (4,) or (4, N).
    """

    rho0: float
    rho1: float
    rbar: float
    form: str = "cancel"

    def __call__(self, x: Any) -> np.ndarray:
        """rho_l(x) = rho0 + rho1*||x||, along axis 0."""
        x = np.asarray(x, dtype=float)
        return self.rho0 + self.rho1 * np.sqrt(np.sum(x * x, axis=0))


def cascade_rho(
    lams: Any,
    kappa: float,
    d1_bar: float,
    d2_bar: float,
    *,
    rbar: float = 0.5,
    form: str = "cancel",
    rho0_min: float = 0.0,
) -> CascadeRho:
    """The gain rho_l(x) of (31)-(32) for plant (30), and its r_bar.

    From (30), sigma_dot = u + d2 + lam1 x2 + lam2 (x3 + f + d1) + lam3 x4
    (NOTES.md item 6). Write K_lam x = lam1 x2 + lam2 x3 + lam3 x4.

    ``form="cancel"``: the controller adds -K_lam x, so
    sigma_dot = u' + lam2 f + lam2 d1 + d2 with
    |lam2 f + lam2 d1 + d2| <= (d2_bar + lam2 d1_bar) + lam2 kappa ||x||.
    Choosing::

        rho_l(x) = (d2_bar + lam2*d1_bar + lam2*kappa*||x||) / r_bar

    gives sigma_dot = rho_l (u'/rho_l + p) with |p| <= r_bar: the paper's
    rho_l = k(...), r_bar = 1/k with k = 1/r_bar, corrected (d0 = d2 +
    lam2 d1 and lam2*kappa; the printed "d1_bar + lam2 d2_bar" and
    "lam2 kappa1 + kappa2" are typos).

    ``form="printed"``: (32) as printed, without the cancellation. Then
    K_lam x is part of the perturbation and |K_lam x| <= ||lam|| ||x||, so
    rho1 gains ||lam||/r_bar: rho_l dominates K_lam x, as (23) dominates
    lam*x2 with lam*|x2|.

    Parameters
    ----------
    lams : array_like (3,)
    kappa, d1_bar, d2_bar : float
        Bounds of (30), >= 0.
    rbar : float, default 0.5
        The r_bar to use in (14) (the paper's 1/k, k > 1).
    form : {"cancel", "printed"}
    rho0_min : float, default 0
        Lower limit on rho0 = rho_l(0); needed when d1_bar = d2_bar = 0.

    Raises
    ------
    ValueError
        If rho_l(0) would be 0 (the time scaling of (31) degenerates at the
        origin), or a parameter is invalid.
    """
    lam = _lams(lams)
    kappa = nonnegative("kappa", kappa)
    d1_bar = nonnegative("d1_bar", d1_bar)
    d2_bar = nonnegative("d2_bar", d2_bar)
    rbar = positive("rbar", rbar)
    rho0_min = nonnegative("rho0_min", rho0_min)
    if form not in CASCADE_FORMS:
        raise ValueError(f"parameter 'form' must be one of {CASCADE_FORMS}, got {form!r}")
    rho0 = max((d2_bar + lam[1] * d1_bar) / rbar, rho0_min)
    if rho0 <= 0:
        raise ValueError(
            "rho_l(0) = (d2_bar + lam2*d1_bar)/r_bar = 0: give rho0_min > 0 so that "
            "rho_l stays positive"
        )
    rho1 = lam[1] * kappa / rbar
    if form == "printed":
        rho1 += float(np.linalg.norm(lam)) / rbar
    return CascadeRho(finite("rho0", rho0), finite("rho1", rho1), rbar, form)
