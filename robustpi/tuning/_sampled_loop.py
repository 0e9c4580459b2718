r"""The linearised sampled-data loop: zero-order hold, computation delay, one function per law.

The plant is the chain of order n seen by the sampled law (n = 1 for the
first-order plant (1), n = 2 for (21), n = 4 for (30)), linearised at the
origin with the perturbation left out::

    x' = A x + b*e_n*u,    A the shift matrix (x_i' = x_(i+1)),
    s  = C x,              C = (lam_1, ..., lam_(n-1), 1)  (C = 1 for n = 1).

The controller is sampled at t_k = k*Ts and its output computed from the
samples taken at t_k is applied at t_k + d*Ts (d >= 0 the computation delay in
samples), held until the next output is applied. With d = m + f (m an integer,
0 <= f < 1), over [t_k, t_(k+1)) the plant sees u_(k-m-1) on [t_k, t_k + f*Ts)
and u_(k-m) on [t_k + f*Ts, t_(k+1)), so the exact (ZOH) map is::

    x_(k+1) = Phi x_k + b*Gam_b u_(k-m) + b*Gam_a u_(k-m-1),
    Phi   = e^(A Ts),
    Gam_b = int_0^((1-f) Ts) e^(A s) ds e_n,
    Gam_a = e^(A (1-f) Ts) int_0^(f Ts) e^(A s) ds e_n

(Astrom & Wittenmark, *Computer-Controlled Systems*, 3rd ed., Sec. 2.3,
"systems with time delay"), each integral taken from the matrix exponential of
the augmented matrix [[A, e_n], [0, 0]] (Van Loan, IEEE TAC 23(3), 1978); for the
chain that matrix is nilpotent and its exponential is the finite Taylor series, exact
(scipy.linalg.expm for any other A). The
state of the lifted map is (x_k, the law's state, u_(k-1), ..., u_(k-m-1)).

A law is one function (:data:`LINEAR_LAWS`) that returns its linearisation
as a discrete linear system from the sampled plant state to u::

    xc_(k+1) = Ac xc_k + Bc x_k,    u_k = Cc xc_k + Dc x_k,

given a :class:`LawContext` (the slope of the proportional path, the integral
gain, the feedforward row, Ts, b_hat). Adding a form or a method is adding one
such function.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sl

__all__ = ["LawContext", "LinearLaw", "LINEAR_LAWS", "ESTIMATE_FILTER", "lifted_map", "radius"]


ESTIMATE_FILTER = 0.5
"""mu of the delay-compensated estimate (D1'), that of robustpi.digital.implicit (the layers
keep tuning below digital; tests/test_sampling_check.py checks that the two are equal)."""


@dataclass(frozen=True)
class LawContext:
    """What a law's linearisation needs (all at the operating point s = 0, z = -w).

    Attributes
    ----------
    C : ndarray, shape (1, n)
        s = C x.
    K : ndarray, shape (1, n)
        The feedforward row: u = ... + K x (-K_lam of form "cancel", else 0).
    k : float
        kp*rho*P'(s): the proportional path's slope [1/s] (P'(0) = L*gamma'(0)).
    kz : float
        kd*rho*P'(s): dz/dt = -kz*s.
    rho_z : float
        Gain of the integral path in u (u = ... + rho_z*z; S_M2 unsaturated).
    Ts, b_hat : float
        Sample period and nominal input gain of the implicit prediction.
    delay : float, default 0
        The computation delay d in [0, 1] samples the delay-compensated laws predict over.
    """

    C: np.ndarray
    K: np.ndarray
    k: float
    kz: float
    rho_z: float
    Ts: float
    b_hat: float
    delay: float = 0.0


@dataclass(frozen=True)
class LinearLaw:
    """xc_(k+1) = Ac xc_k + Bc x_k, u_k = Cc xc_k + Dc x_k (module docstring)."""

    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray


def _explicit(c: LawContext) -> LinearLaw:
    """u_k = -k s_k + rho_z z_k + K x_k, z_(k+1) = z_k - Ts*kz*s_k (forward Euler)."""
    return LinearLaw(np.ones((1, 1)), -c.Ts * c.kz * c.C, np.array([[c.rho_z]]),
                     -c.k * c.C + c.K)


def _implicit(c: LawContext) -> LinearLaw:
    """(I1)-(I3): q = s_k/(1 + Ts*b_hat*k), u_k = -k q + rho_z z_k + K x_k."""
    g = 1.0 / (1.0 + c.Ts * c.b_hat * c.k)
    return LinearLaw(np.ones((1, 1)), -c.Ts * c.kz * g * c.C, np.array([[c.rho_z]]),
                     -c.k * g * c.C + c.K)


def _implicit_estimate(c: LawContext) -> LinearLaw:
    """(I1'): state (z, s_(k-1), u_PI,(k-1)); the estimator's flag is 1 (after one sample).

    w_hat = (s_k - s_(k-1))/(Ts*b_hat) - u_PI,(k-1); the prediction
    s_k + Ts*b_hat*(rho_z*z_k + w_hat) = 2 s_k - s_(k-1) + Ts*b_hat*(rho_z z_k - u_PI,(k-1));
    q = prediction/(1 + Ts*b_hat*k); u_PI,k = -k q + rho_z z_k; u_k = u_PI,k + K x_k.
    """
    Ts, bh = c.Ts, c.b_hat
    g = 1.0 / (1.0 + Ts * bh * c.k)
    # q = g*(2 C x - s_prev + Ts*bh*rho_z*z - Ts*bh*u_prev) = qx x + qc xc
    qx = 2.0 * g * c.C
    qc = g * np.array([[Ts * bh * c.rho_z, -1.0, -Ts * bh]])
    upi_x, upi_c = -c.k * qx, -c.k * qc + np.array([[c.rho_z, 0.0, 0.0]])
    Ac = np.vstack([np.array([[1.0, 0.0, 0.0]]) - Ts * c.kz * qc, np.zeros((1, 3)), upi_c])
    Bc = np.vstack([-Ts * c.kz * qx, c.C, upi_x])
    return LinearLaw(Ac, Bc, upi_c, upi_x + c.K)


def _implicit_delay(c: LawContext) -> LinearLaw:
    """(D1)-(D2): state (z, p_(k-1)), p the proportional part of u_PI (-k q).

    s_hat = s_k + d*Ts*b_hat*p_(k-1); q = s_hat/(1 + Ts*b_hat*k); p_k = -k q;
    z_(k+1) = z_k - Ts*kz*q; u_k = -k q + rho_z z_k + K x_k.
    """
    Ts, bh, d = c.Ts, c.b_hat, c.delay
    g = 1.0 / (1.0 + Ts * bh * c.k)
    qx, qc = g * c.C, g * np.array([[0.0, d * Ts * bh]])
    Ac = np.vstack([np.array([[1.0, 0.0]]) - Ts * c.kz * qc, -c.k * qc])
    Bc = np.vstack([-Ts * c.kz * qx, -c.k * qx])
    return LinearLaw(Ac, Bc, np.array([[c.rho_z, 0.0]]) - c.k * qc, -c.k * qx + c.K)


def _implicit_estimate_delay(c: LawContext) -> LinearLaw:
    """(D1')-(D2'): state (z, s_(k-1), u_PI,(k-1), u_PI,(k-2), w_hat_(k-1)); the flag is 1.

    w_raw = (s_k - s_(k-1))/(Ts*b_hat) - (d*u_PI,(k-2) + (1 - d)*u_PI,(k-1));
    w_hat = w_hat_(k-1) + mu*(w_raw - w_hat_(k-1)); s_hat = s_k + d*Ts*b_hat*(u_PI,(k-1) + w_hat);
    q = (s_hat + Ts*b_hat*(rho_z z_k + w_hat))/(1 + Ts*b_hat*k); u_PI,k = -k q + rho_z z_k.
    """
    Ts, bh, d, mu = c.Ts, c.b_hat, c.delay, ESTIMATE_FILTER
    g = 1.0 / (1.0 + Ts * bh * c.k)
    n = c.C.shape[1]
    # rows over (x, z, s_prev, u_prev, u_prev2, w_prev)
    s = np.r_[c.C[0], np.zeros(5)]
    z, s_prev, u_prev, u_prev2, w_prev = (np.eye(n + 5)[n + i] for i in range(5))
    w_raw = (s - s_prev) / (Ts * bh) - (d * u_prev2 + (1.0 - d) * u_prev)
    w = w_prev + mu * (w_raw - w_prev)
    q = g * (s + d * Ts * bh * (u_prev + w) + Ts * bh * (c.rho_z * z + w))
    upi = -c.k * q + c.rho_z * z
    rows = np.vstack([z - Ts * c.kz * q, s, upi, u_prev, w])
    return LinearLaw(rows[:, n:], rows[:, :n], upi[None, n:], upi[None, :n] + c.K)


LINEAR_LAWS: dict[str, Callable[[LawContext], LinearLaw]] = {
    "explicit": _explicit,
    "implicit": _implicit,
    "implicit+estimate": _implicit_estimate,
    "implicit+delay": _implicit_delay,
    "implicit+estimate+delay": _implicit_estimate_delay,
}
"""The linearisation of each sampled law, by name (``"implicit+estimate"``: the implicit form
with the one-step disturbance estimate; ``"+delay"``: the delay-compensated forms (D1)-(D2) and
(D1')-(D2') of :mod:`robustpi.digital.implicit`, predicting over ``LawContext.delay``)."""


def _hold_integrals(A: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """(e^(A tau), int_0^tau e^(A s) ds e_n) from one matrix exponential (Van Loan)."""
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A
    M[n - 1, n] = 1.0
    E = _expm(M * tau)
    return E[:n, :n], E[:n, n:]


def _expm(M: np.ndarray) -> np.ndarray:
    """e^M: the finite Taylor series when M is strictly upper triangular (nilpotent, so the
    series is exact: the chain's augmented matrix), else scipy.linalg.expm."""
    if np.any(np.tril(M)):
        return sl.expm(M)
    E = term = np.eye(M.shape[0])
    for j in range(1, M.shape[0]):
        term = term @ M / j
        E = E + term
    return E


def lifted_map(law: str, Ts: float, n: int, ctx: LawContext,
               delay: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(M0, M1) with the lifted one-sample map M0 + b*M1 of the linearised loop.

    Parameters
    ----------
    law : str
        A key of :data:`LINEAR_LAWS`.
    Ts : float
        Sample period [s].
    n : int
        Order of the chain (1 for the first-order plant).
    ctx : LawContext
        The law's linearisation data.
    delay : float
        Computation delay d >= 0 in samples.

    Returns
    -------
    (ndarray, ndarray)
        Square matrices of the order n + (law states) + floor(d) + 1.
    """
    A = np.diag(np.ones(n - 1), 1) if n > 1 else np.zeros((1, 1))
    m = int(np.floor(delay))
    f = float(delay) - m
    Phi, Gam_b = _hold_integrals(A, (1.0 - f) * Ts)
    if f > 0:
        Ef, Gf = _hold_integrals(A, f * Ts)
        Gam_a = Phi @ Gf
        Phi = Phi @ Ef
    else:
        Gam_a = np.zeros((n, 1))
    lin = LINEAR_LAWS[law](ctx)
    nc = lin.Ac.shape[0]
    nb = m + 1  # u_(k-1), ..., u_(k-m-1)
    N = n + nc + nb
    M0, M1 = np.zeros((N, N)), np.zeros((N, N))
    ix, ic, ib = slice(0, n), slice(n, n + nc), n + nc
    U = np.zeros((1, N))  # u_k as a row of the lifted state
    U[0, ix], U[0, ic] = lin.Dc[0], lin.Cc[0]
    now = U if m == 0 else _unit(N, ib + m - 1)  # u_(k-m)
    before = _unit(N, ib + m)  # u_(k-m-1)
    M0[ix, ix] = Phi
    M1[ix, :] = Gam_b @ now + Gam_a @ before
    M0[ic, ix], M0[ic, ic] = lin.Bc, lin.Ac
    M0[ib, :] = U[0]
    for j in range(1, nb):
        M0[ib + j, ib + j - 1] = 1.0
    return M0, M1


def _unit(N: int, i: int) -> np.ndarray:
    e = np.zeros((1, N))
    e[0, i] = 1.0
    return e


def radius(M0: np.ndarray, M1: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Spectral radius of M0 + b*M1 for each b (a 1-d array)."""
    stack = M0[None] + np.asarray(b, dtype=float)[:, None, None] * M1[None]
    return np.max(np.abs(np.linalg.eigvals(stack)), axis=1)
