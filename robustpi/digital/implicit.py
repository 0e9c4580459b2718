r"""Implicit (backward-Euler) evaluation of the proportional path, after Acary & Brogliato.

V. Acary and B. Brogliato, "Implicit Euler numerical scheme and
chattering-free implementation of sliding mode systems", *Systems & Control
Letters* 59(5), 284-293, 2010 (doi:10.1016/j.sysconle.2010.03.002), and
V. Acary, B. Brogliato and Y. Orlov, "Chattering-free digital sliding-mode
control with state observer and disturbance rejection", *IEEE TAC* 57(5),
1087-1101, 2012: evaluate the (set-valued) switching term of a sliding-mode
law at the *next* value of the sliding variable predicted by the nominal
model, instead of at the measured one. Then the discrete loop reaches
s = 0 in finite steps and stays there, without numerical chattering, at
any sample period.

**Derivation for the robust PI family.** All controllers of the paper close
a loop ds/dt = b*(u_PI + w) with u_PI = -kp*rho*P(s) + rho_z*S_M2[z] and
P(s) = S_M1[gamma(L*s)] (:func:`robustpi.laws.proportional_term`), rho the
block's proportional-path gain (rho_l of (23) and (32), 1 in (13)), b the
input gain and w the perturbation that the integral state cancels
(S_M2[z] + w -> 0 in the band; Prop. 1-3). Over one sample, with u held and
the cancelled terms left out, the nominal model (b = b_hat) predicts
s_{k+1} = s_k - Ts*b_hat*kp*rho*P(.); the implicit law evaluates P at that
predicted value q = s_{k+1}::

    q + c*P(q) = s_k,        c = Ts*b_hat*kp*rho_k > 0,                  (I1)
    u_k     = -kp*rho_k*P(q) + rho_z*S_M2[z_k] + ff_k,                   (I2)
    z_{k+1} = z_k - Ts*kd*rho_k*P(q).                                     (I3)

P is continuous, odd and nondecreasing, so the left side of (I1) is
continuous and strictly increasing in q, from -inf to +inf: (I1) has
exactly one root, with the sign of s_k and max(0, |s_k| - c*M1) <= |q| <=
|s_k| (the bracket the solver starts from).

**The limit Ts -> 0.** From (I1), |q - s_k| = c*|P(q)| <= c*M1 =
Ts*b_hat*kp*rho*M1 -> 0, and P is Lipschitz (constant L*max gamma'), so
P(q) = P(s_k) + O(Ts): (I2)-(I3) tend to the continuous law (13)/(23)/(32)
and its forward-Euler integral; the implicit and explicit forms differ by
O(Ts) per step.

**Which true gains b are stable.** Take the loop on the band, where the
integral has cancelled w, and the true input gain b = r*b_hat. The sampled
plant gives s_{k+1} = s_k - Ts*b*kp*rho*P(q) = s_k - r*c*P(q) = s_k - r*(s_k - q)
by (I1). With theta = q/s_k in (0, 1]::

    s_{k+1} = (1 - r*(1 - theta))*s_k.

Hence |s| decreases monotonically (without sign changes) for 0 < r <= 1,
decreases with alternating sign for 1 < r < 2, and this holds for every
theta, i.e. for every Ts and every |s|: the implicit loop is stable for
**0 < b < 2*b_hat at any Ts**. Near s = 0, theta = 1/(1 + c*L*gamma'(0)) and
the linear condition is the wider b/b_hat < 2 + 2/(Ts*b_hat*kp*rho*L*gamma'(0)).
The explicit form (P evaluated at s_k) needs Ts*b*kp*rho*L*gamma'(0) < 2
instead (:func:`robustpi.tuning.sampling_check`).

For b = b_hat the loop lands exactly on the prediction, s_{k+1} = q_k: near
s = 0 that is a contraction by 1/(1 + c*L*gamma'(0)) per sample (not the
sign-alternating relay of the explicit form), so the band that remains is
set by the perturbation's change over a sample and the integral's
slowness, not by the relay amplitude Ts*b*kp*rho*M1 of the explicit form.

**With a disturbance estimate (I1').** The band of (I1)-(I3) is not sigma_bar:
in the band the proportional path carries Delta = rho_z*S_M2[z] + w, the part
of the perturbation the (slow) integral has not cancelled; (I1) then settles at
q = the continuous band value, and the sampled s = q + c*P(q) = q + Ts*b_hat*Delta
sits above it, a band that grows linearly with Ts (any memoryless sampled law
has this floor: its small-signal gain must stay below 2/(Ts*b) for stability).
``estimate_disturbance=True`` removes it, after Acary, Brogliato & Orlov (2012),
who predict with the nominal model *and* a one-step estimate of the
perturbation: with u_PI = u - ff and, from the previous sample,
w_hat_k = (s_k - s_{k-1})/(Ts*b_hat) - u_PI,{k-1}::

    q + c*P(q) = s_k + Ts*b_hat*(rho_z*S_M2[z_k] + w_hat_k),              (I1')

and (I2)-(I3) as before. For b = b_hat and a perturbation that is constant over
two samples the loop is dead-beat, s_{k+1} = q_k. Stability for b = r*b_hat:
linearising in the dead-beat limit (c*L*gamma'(0) >> 1, so c*P(q) ~ the whole
right side), with v_k = Ts*b_hat*u_PI,k the map is
s_{k+1} = s_k + r*v_k, v_k = -(2*s_k - s_{k-1} - v_{k-1}), whose characteristic
polynomial is lambda*(lambda^2 + 2*(r - 1)*lambda + (1 - r)). Jury's test gives
**0 < b < (4/3)*b_hat** (for smaller c*L*gamma'(0) the range widens towards
0 < r < 2). The estimator needs three more states (s_{k-1}, u_PI,{k-1} and a flag
that is 0 until the first sample has been taken), and differentiates s: noise of
amplitude eps on s enters u as about eps/(Ts*b_hat).

**With a computation delay (D1)-(D2).** When the output computed from the
samples at t_k is applied at t_k + d*Ts (d in [0, 1]; d = 1 when the step runs
after the conversion and its output goes out at the next instant), the input
on [t_k, t_k + d*Ts) is still u_{k-1}. In the band (linearised, the integral
frozen; a = beta/(1 + beta), beta = Ts*b_hat*kp*rho*L*gamma'(0), v_k =
Ts*b_hat times the proportional part of u_k, r = b/b_hat) the sampled plant is
s_{k+1} = s_k + r*(d*v_{k-1} + (1 - d)*v_k). The uncompensated (I1) keeps
v_k = -a*s_k; for d = 1, s_{k+1} = s_k - r*a*s_{k-1}, characteristic polynomial
lambda^2 - lambda + r*a, so it is stable only if **r*beta/(1 + beta) < 1**: in
the large-gain limit only for b < b_hat, and the relay chatter comes back.
The compensation is the predictor of sampled sliding modes with delay (a Smith
predictor, O. J. M. Smith, *Chem. Eng. Prog.* 53, 1957, on the nominal model;
as in the delay-compensated discrete sliding modes of W.-C. Su, S. V. Drakunov
and U. Ozguner, "An O(T^2) boundary layer in sliding mode for sampled-data
systems", *IEEE TAC* 45(3), 482-485, 2000): predict s where u_k starts to act
with the input already on its way, and take the implicit step from there::

    s_hat = s_k + d*Ts*b_hat*p_{k-1},                                     (D1)
    q + c*P(q) = s_hat, then (I2)-(I3),                                   (D2)

p_{k-1} = u_{k-1} - ff_{k-1} - rho_z*S_M2[z_{k-1}] the proportional part of the
u applied (after the limits), one more state (:data:`~robustpi.digital.
discretization.DELAY_STATES`). Linearised, v_k = -a*(s_k + d*v_{k-1}); for d = 1
the map (s_k, v_{k-1}) has the matrix [[1, r], [-a, -a]], polynomial
lambda^2 - (1 - a)*lambda + a*(r - 1), and Jury's test gives
**0 < b/b_hat < 2 + 1/beta**: the range 0 < b < 2*b_hat of the undelayed form
(in the large-gain limit), for every Ts. Its band is the continuous band plus
2*Ts*b_hat*|Delta| (the prediction leaves Delta out once more).

With the estimate (D1')-(D2'), the estimate uses the input that acted on
[t_{k-1}, t_k), d*u_PI,{k-2} + (1 - d)*u_PI,{k-1}, and is filtered::

    w_raw = (s_k - s_{k-1})/(Ts*b_hat) - (d*u_PI,{k-2} + (1 - d)*u_PI,{k-1}),
    w_hat_k = w_hat_{k-1} + mu*(w_raw - w_hat_{k-1}),    mu = ESTIMATE_FILTER,
    s_hat = s_k + d*Ts*b_hat*(u_PI,{k-1} + w_hat_k),                      (D1')
    q + c*P(q) = s_hat + Ts*b_hat*(rho_z*S_M2[z_k] + w_hat_k), (I2)-(I3). (D2')

At rest (w constant) w_hat = w exactly and q = the continuous band value: no
floor Ts*b_hat*|Delta|. Without the filter (mu = 1) the dead-beat loop with d = 1
has the polynomial z^3 + 3*e*z - 2*e (e = r - 1) and is stable only for
0.8 < b/b_hat < 1.25, which excludes the pendulum's box at b_hat = 0.8
(b/b_hat in [0.75, 1.25]); mu = 1/2 widens it to about 0.58 < b/b_hat < 1.44
(large-gain limit; 0.53..1.47 at beta = 18.6, Example 2 at 100 Hz with rho = 1)
at the cost of a lag of one sample in the estimate. :func:`band_matrix` is the
linearisation of every form, for a spectral-radius check at any d, r, beta.

**The root solve** (:func:`solve_implicit`) is a safeguarded Newton iteration
on |q| inside the bracket above, with bisection whenever a Newton step
leaves the bracket; its iteration bound :data:`MAX_ITER` is fixed, so the
cost per sample is bounded (the generated C code runs the same algorithm).
If the bracket test at the lower end finds P saturated there, the root is
that end point exactly (one evaluation). Non-convergence within the bound
(only possible with non-finite inputs, or a smaller bound than the default)
raises :class:`ImplicitSolveError` in Python; the C step returns status 1.

**The baselines.** sign_smc: (I1) with P = Sign (set-valued) has the
closed-form solution P(q) = S_1[s_k/c], so u_k = -k*rho*S_1[s_k/(Ts*b_hat*k*rho)]:
Acary & Brogliato's implicit relay, which reaches s = 0 in one step for
b = b_hat and does not chatter. boundary_layer_smc: P(q) = S_1[q/phi] gives
q = s/(1 + c/phi) inside the layer, s - c*sign(s) outside. linear_pi:
P(q) = q gives q = s/(1 + c). super_twisting and twisting are refused: their
implicit forms couple both states in a set-valued problem (Brogliato,
Polyakov & Efimov, IEEE TAC 65(8), 2020; Huber et al., CDC 2014) that is
not implemented here.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .._validation import flag, fraction, positive
from ..laws import proportional_term
from ..nonlinearities import Sigmoid, gamma_derivative

__all__ = [
    "MAX_ITER",
    "IMPLICIT_KINDS",
    "ImplicitSolveError",
    "solve_implicit",
    "implicit_shape",
    "band_matrix",
]

MAX_ITER = 60
"""Iteration bound of the safeguarded Newton/bisection solve of (I1), in Python and C."""

ESTIMATE_FILTER = 0.5
"""Gain mu of the first-order filter on the one-step disturbance estimate of the
delay-compensated form (D1'): w_hat_k = w_hat_{k-1} + mu*(raw_k - w_hat_{k-1})."""

_INF = float("inf")

REL_TOL = 4 * np.finfo(float).eps
"""Convergence when a step changes |q| by at most REL_TOL*|q| (or the bracket is that narrow)."""

IMPLICIT_KINDS = ("robust_pi", "sign_smc", "boundary_layer_smc", "linear_pi")
"""Controller kinds that have an implicit form."""


class ImplicitSolveError(RuntimeError):
    """The root solve of (I1) did not converge within its iteration bound."""


def _pi_terms(r: Any, g: Mapping[str, Any], alpha: Sigmoid) -> tuple[Any, Any]:
    """P(r) and P'(r) for r >= 0 (P' = 0 where S_M1 saturates)."""
    P = proportional_term(r, g, alpha)
    Lr = g["L"] * r
    dgam = g["L"] * gamma_derivative(alpha, Lr, g["beta0"], g["beta1"], g["kappa"])
    if type(P) is np.float64:  # one sample
        return P, dgam if abs(P) < g["M1"] else 0.0
    return P, np.where(np.abs(P) < g["M1"], dgam, 0.0)


def solve_implicit(
    s: Any,
    c: Any,
    g: Mapping[str, Any],
    alpha: Sigmoid,
    *,
    max_iter: int = MAX_ITER,
    return_iterations: bool = False,
) -> Any:
    """The unique root q of q + c*S_M1[gamma(L*q)] = s, (I1), vectorised.

    Parameters
    ----------
    s : array_like
        Controlled variable(s), any shape.
    c : array_like
        c = Ts*b_hat*kp*rho > 0, broadcasting against ``s``.
    g : mapping
        The gains ``L``, ``M1``, ``beta0``, ``beta1``, ``kappa`` (scalars or
        arrays broadcasting against ``s``).
    alpha : Sigmoid
        gamma's sigmoid.
    max_iter : int, default MAX_ITER
        Iteration bound.
    return_iterations : bool, default False
        Also return the largest number of iterations used.

    Returns
    -------
    ndarray
        q, the shape of ``s`` broadcast with ``c`` (and the iteration count).

    Raises
    ------
    ImplicitSolveError
        If some root did not converge within ``max_iter`` iterations (e.g. a
        NaN input).

    Notes
    -----
    (I1) is the implicit evaluation of the module docstring: the proportional
    path is evaluated at the root q, the next value of the controlled variable
    that the nominal model predicts, after [1]_. P = S_M1[gamma(L*.)] is
    continuous, odd and nondecreasing and c > 0, so the left side is continuous
    and strictly increasing in q: the root is unique, with the sign of s and
    max(0, |s| - c*M1) <= |q| <= |s|, the bracket the solver starts from.

    References
    ----------
    .. [1] V. Acary and B. Brogliato, "Implicit Euler numerical scheme and chattering-free
           implementation of sliding mode systems", *Systems & Control Letters* 59(5),
           284-293, 2010, doi:10.1016/j.sysconle.2010.03.002.

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> g = {"L": 60.0, "M1": 3.0, "beta0": 60.0, "beta1": 1 / 3600, "kappa": 0.5}
    >>> q = solve_implicit(np.array([1e-3, 0.5]), 0.04, g, rp.ARCTAN)
    >>> bool(np.allclose(q + 0.04 * rp.laws.proportional_term(q, g, rp.ARCTAN), [1e-3, 0.5]))
    True
    """
    s = np.asarray(s, dtype=float)
    c = np.asarray(c, dtype=float)
    if s.ndim == 0 and c.ndim == 0 and all(type(g[k]) in _SCALARS for k in _GAINS):
        one = _solve_one(s[()], c[()], g, alpha, max_iter)
        if one is not None:
            return one if return_iterations else one[0]
    if s.shape != c.shape:
        s, c = np.broadcast_arrays(s, c)
    target = np.abs(s)
    hi = target.copy()
    lo = np.maximum(0.0, target - c * g["M1"])
    with np.errstate(invalid="ignore", over="ignore"):
        # the saturated branch: P(lo) = M1 makes lo the root
        P_lo, _ = _pi_terms(lo, g, alpha)
        done = (target == 0) | ((lo > 0) & (P_lo >= g["M1"]))
        r = np.where(done, lo, 0.0)
        slope0 = g["L"] * gamma_derivative(alpha, 0.0, g["beta0"], g["beta1"], g["kappa"])
        start = target / (1.0 + c * slope0)
        r = np.where(done, r, np.where((start > lo) & (start < hi), start, 0.5 * (lo + hi)))
        iterations = 0
        for it in range(1, max_iter + 1):
            if done.all():
                break
            iterations = it
            P, dP = _pi_terms(r, g, alpha)
            f = r + c * P - target
            lo = np.where(f < 0, r, lo)
            hi = np.where(f > 0, r, hi)
            newton = r - f / (1.0 + c * dP)
            inside = (newton > lo) & (newton < hi)
            r_new = np.where(inside, newton, 0.5 * (lo + hi))
            conv = (f == 0) | (np.abs(r_new - r) <= REL_TOL * r_new) | (hi - lo <= REL_TOL * hi)
            r = np.where(done, r, np.where(f == 0, r, r_new))
            done = done | conv
    if not done.all():
        bad = np.flatnonzero(~np.ravel(done))
        raise ImplicitSolveError(
            f"implicit root solve of q + c*S_M1[gamma(L*q)] = s did not converge within "
            f"{max_iter} iterations for {bad.size} of {done.size} samples "
            f"(first: s = {np.ravel(s)[bad[0]]!r}, c = {np.ravel(c)[bad[0]]!r})"
        )
    q = np.sign(s) * r
    return (q, iterations) if return_iterations else q


_SCALARS = (float, np.float64)
_GAINS = ("L", "M1", "beta0", "beta1", "kappa")


def _solve_one(s: np.float64, c: np.float64, g: Mapping[str, Any], alpha: Sigmoid,
               max_iter: int) -> tuple[np.float64, int] | None:
    """:func:`solve_implicit` for one sample (``s``, ``c`` and the gains scalars): the same
    iterates, operation for operation, with branches in place of the masks.

    None when ``s`` or ``c`` is not finite or the iteration bound is reached: the caller's
    vectorised solve then gives the answer (or raises with its message).
    """
    if not (abs(s) < _INF and 0.0 < c < _INF):
        return None
    M1 = g["M1"]
    with np.errstate(invalid="ignore", over="ignore"):
        target = abs(s)
        hi = target
        lo = target - c * M1
        if not lo > 0.0:
            lo = 0.0
        P_lo, _ = _pi_terms(lo, g, alpha)
        if target == 0 or (lo > 0 and P_lo >= M1):  # the saturated branch
            return np.sign(s) * lo, 0
        slope0 = g["L"] * gamma_derivative(alpha, 0.0, g["beta0"], g["beta1"], g["kappa"])
        start = target / (1.0 + c * slope0)
        r = start if lo < start < hi else 0.5 * (lo + hi)
        for it in range(1, max_iter + 1):
            P, dP = _pi_terms(r, g, alpha)
            f = r + c * P - target
            if f < 0:
                lo = r
            elif f > 0:
                hi = r
            elif f == 0:
                return np.sign(s) * r, it
            else:  # NaN
                return None
            newton = r - f / (1.0 + c * dP)
            r_new = newton if lo < newton < hi else 0.5 * (lo + hi)
            if abs(r_new - r) <= REL_TOL * r_new or hi - lo <= REL_TOL * hi:
                return np.sign(s) * r_new, it
            r = r_new
    return None


def implicit_shape(kind: str, s: Any, c: Any, p: Mapping[str, Any], alpha: Sigmoid | None,
                   max_iter: int = MAX_ITER) -> Any:
    """The value at which the block's law is evaluated in the implicit form.

    For ``robust_pi``, ``boundary_layer_smc`` and ``linear_pi`` this is the
    root q of (I1) (the law is then evaluated at q). For ``sign_smc`` it is
    the selection S_1[s/c] of Sign(q) itself (the law uses it in place of
    sign(s)).

    Parameters
    ----------
    kind : str
        One of :data:`IMPLICIT_KINDS`.
    s, c : array_like
        The controlled variable and c = Ts*b_hat*K*rho (K the proportional gain).
    p : mapping
        The block's unprefixed params.
    alpha : Sigmoid or None
        gamma's sigmoid (robust PI family).
    max_iter : int
        Iteration bound of the robust PI root solve.

    Returns
    -------
    ndarray

    Raises
    ------
    ValueError
        If ``kind`` has no implicit form.

    Examples
    --------
    The implicit relay: the selection of Sign(q) is S_1[s/c].

    >>> implicit_shape("sign_smc", [0.005, 0.3], 0.01, {}, None)
    array([0.5, 1. ])
    """
    s = np.asarray(s, dtype=float)
    if kind == "robust_pi":
        return solve_implicit(s, c, p, alpha, max_iter=max_iter)
    if kind == "sign_smc":
        return np.clip(s / c, -1.0, 1.0)
    if kind == "boundary_layer_smc":
        phi = p["phi"]
        inner = np.abs(s) <= phi + c
        return np.where(inner, s / (1.0 + c / phi), s - c * np.sign(s))
    if kind == "linear_pi":
        return s / (1.0 + c)
    raise ValueError(f"no implicit form for controller kind {kind!r}")


def band_matrix(r: float, beta: float, delay: float = 0.0, *, estimate: bool = False,
                compensated: bool = True) -> np.ndarray:
    """The linearised band dynamics of the implicit loop, x_{k+1} = A*x_k.

    The loop is locally stable iff the spectral radius of A is < 1.

    Parameters
    ----------
    r : float
        b/b_hat, the true input gain over the nominal one, > 0.
    beta : float
        Ts*b_hat*kp*rho*L*gamma'(0), the small-signal gain of the proportional
        path over one sample, > 0.
    delay : float, default 0
        Computation delay in samples, in [0, 1].
    estimate : bool, default False
        The form with the disturbance estimate ((I1') or (D1')-(D2')).
    compensated : bool, default True
        With ``delay > 0``: the delay-compensated form ((D1)-(D2) or
        (D1')-(D2')); False for the undelayed form run with the delay.

    Returns
    -------
    ndarray, shape (5, 5)

    Raises
    ------
    ValueError
        If ``r`` or ``beta`` is not positive and finite, ``delay`` is not in [0, 1],
        or a flag is not True or False.

    Notes
    -----
    The loop of :mod:`robustpi.digital.implicit` linearised at s = 0 with the
    integral frozen: the state x_k = (s_k, s_{k-1}, v_{k-1}, v_{k-2}, w_{k-1})
    (v = Ts*b_hat*u_PI, w = Ts*b_hat*w_hat; the components a form does not use
    give zero eigenvalues). The implicit evaluation is that of [1]_, with the
    disturbance estimate of [2]_.

    References
    ----------
    .. [1] V. Acary and B. Brogliato, "Implicit Euler numerical scheme and chattering-free
           implementation of sliding mode systems", *Systems & Control Letters* 59(5),
           284-293, 2010, doi:10.1016/j.sysconle.2010.03.002.
    .. [2] V. Acary, B. Brogliato and Y. Orlov, "Chattering-free digital sliding-mode
           control with state observer and disturbance rejection", *IEEE Trans. Autom.
           Control* 57(5), 1087-1101, 2012.

    Examples
    --------
    With a one-sample delay the uncompensated loop needs r*beta/(1 + beta) < 1,
    the compensated one r < 2 + 1/beta:

    >>> import numpy as np
    >>> rad = lambda A: float(max(abs(np.linalg.eigvals(A))))
    >>> rad(band_matrix(1.25, 18.6, 1.0, compensated=False)) > 1
    True
    >>> rad(band_matrix(1.25, 18.6, 1.0)) < 1
    True
    """
    r, beta = positive("r", r), positive("beta", beta)
    d = fraction("delay", delay)
    estimate, compensated = flag("estimate", estimate), flag("compensated", compensated)
    a = beta / (1.0 + beta)
    mu = ESTIMATE_FILTER
    comp = compensated and d > 0

    def step(x: np.ndarray) -> np.ndarray:
        s, s1, v1, v2, w1 = x
        if estimate and comp:
            w = w1 + mu * ((s - s1 - (d * v2 + (1 - d) * v1)) - w1)
            v = -a * (s + d * (v1 + w) + w)
        elif estimate:
            w = s - s1 - v1
            v = -a * (s + w)
        else:
            w = 0.0
            v = -a * (s + d * v1) if comp else -a * s
        return np.array([s + r * (d * v1 + (1 - d) * v), s, v, v1, w])

    return np.column_stack([step(e) for e in np.eye(5)])
