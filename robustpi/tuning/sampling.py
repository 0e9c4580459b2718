r"""Sampled-data design check: is the explicit digital robust PI stable at Ts?

**The condition.** Near the sliding surface the robust PI is a high-gain
linear law: S_M1[gamma(L*s)] = L*gamma'(0)*s + O(s^3), so the proportional
path has the slope kp*rho*L*gamma'(0) [1/s] (rho the proportional-path gain,
rho_l of (23)/(32) or 1 in (13)). Under a zero-order hold the loop
ds/dt = b*(u + w) gives exactly s_{k+1} = s_k + Ts*b*(u_k + w_k) over a
sample (relative degree one), and the explicit law u_k = -slope*s_k +
S_M2[z_k] makes the linearised map, in (s, z),

    s_{k+1} = (1 - Ts*b*slope)*s_k + Ts*b*rho_z*z_k,
    z_{k+1} = z_k - Ts*kd*rho*L*gamma'(0)*s_k.

Jury's criterion (Astrom & Wittenmark, *Computer-Controlled Systems*,
3rd ed., Sec. 3.3) for its characteristic polynomial
lambda^2 - (2 - a)*lambda + (1 - a + e), a = Ts*b*slope,
e = Ts^2*b*rho_z*kd*rho*L*gamma'(0), gives the exact conditions
a < 2 + e/2 and e < a (i.e. Ts*kd*rho_z < kp). Since e = O(Ts^2) is
negligible when a is near 2 (e/a = Ts*kd*rho_z/kp), the design condition is
the one of the discretised relay (Galias & Yu, IEEE TCAS-II 53(8), 2006;
Wang, Yu & Chen, Automatica 45(1), 2009, for ZOH sliding modes)::

    Ts * slope * b < 2   for every b in [b_low, b_high],
    i.e.  Ts < Ts_max = 2 / (kp*rho*L*gamma'(0)*b_high).

Beyond Ts_max the origin of the sampled loop is unstable and the state
settles on a relay-like cycle of amplitude up to Ts*b*kp*rho*M1: numerical
chattering. The implicit form (:mod:`robustpi.digital.implicit`) is stable
for every Ts if 0 < b < 2*b_hat, so the check recommends it, with b_hat in
(b_high/2, ...], e.g. the nominal gain when b_high < 2*b_nominal.

**The chain of order n** (:func:`robustpi.controllers.chain_pi` on
:func:`robustpi.plants.chain`). The sampled PI acts on
sigma = x_n + lam.q, q = (x_1, ..., x_(n-1)). Along the chain
q' = A_lam q + e_(n-1)*sigma and
sigma' = b*u + K_lam x + sum_(i<n) lam_i (f_i + d_i) + f_n + d_n with
K_lam x = lam.q' = lam.A_lam q + lam_(n-1)*sigma: sigma has relative degree
one and u enters it only through the last row, with the input gain b.
Form "cancel" (u = -K_lam x + rho_l*u_PI) makes sigma' = b*rho_l*(u_PI + p)
with the lumped p of (31) (|p| <= r_bar); form "printed" leaves K_lam x in p.
So the loop of the condition above is ds/dt = b*rho*(u_PI + w): **the
effective input gain is b**, the proportional-path gain rho = rho_l
(rho_l(0) = rho0 at the linearisation point, larger away from it). Over one
sample the held parts of the chain move the condition by O(lam_(n-1)*Ts):

* "printed": sigma' = -b*rho*kp*L*gamma'(0)*sigma_k + lam_(n-1)*sigma + ...,
  whose sign-alternating mode crosses -1 at
  a = lam_(n-1)*Ts*coth(lam_(n-1)*Ts/2) = 2 + (lam_(n-1)*Ts)^2/6 + ...:
  the hold gain 1 + lam_(n-1)*Ts/2 of the chain's last rows and the
  feedback lam_(n-1)*sigma cancel to first order, and a < 2 stands;
* "cancel": the held -b*K_lam x_k against K_lam x(t) leaves
  lam_(n-1)*(sigma(t) - sigma_k) - (b - 1)*lam_(n-1)*sigma_k + ..., so the
  condition becomes a*(1 + b*lam_(n-1)*Ts/2) < 2 (``form="cancel"``).

What remains (the q-coupling through lam.A_lam q, lam_(n-2)*Ts^2 terms and
the integral path's e) is of second order: over 400 random designs of
orders 2-8 (real poles of A_lam), both forms, b in [0.5, 1.5], with
lam_(n-1)*Ts_max < 0.1 and Ts_max*kd/kp < 0.01 (e small), the
spectral radius of the exact linearised sampled loop of order n + 1
(zero-order hold of the whole chain) crosses 1 within 0.7 % of the Ts_max
reported here; tests/test_codegen_chain.py checks 1 % on random designs.

**The sampled band.** With ``rbar`` (the r_bar of (14) that the design
used) the report adds a bound on |sigma| of the sampled loop, by the
emulation argument that treats the hold as a bounded measurement error:
between instants |sigma(t) - sigma_k| <= Ts*max|sigma'| <= delta, with::

    delta = Ts*b_high*rho*(kp*M1 + M2 + r_bar)

(|S_M1| <= M1, |S_M2| <= M2, |p| <= r_bar, rho_z = rho). The proportional
path sees sigma_k (explicit) or the implicit root q_k, which has the sign
of sigma_k and |sigma_k| - c*M1 <= |q_k| <= |sigma_k|, c = Ts*b_hat*kp*rho.
Wherever |sigma(t)| > sigma_bar + delta (+ c*M1 for the implicit form), the
argument of the proportional path has the sign of sigma(t) and lies beyond
the sigma_bar of (16), where kp*gamma(L*|.|) >= r_bar dominates
|S_M2[z] + p| once the integral has cancelled the slowly varying p (the
assumption of (16) in the continuous design;
:func:`robustpi.tuning.guaranteed_bound` is the worst case). So the bound of
the continuous design becomes::

    explicit (when its check passes): sigma_bar + delta,
    implicit:                         sigma_bar + delta + Ts*b_hat*kp*rho*M1.

It also assumes that r_bar bounds the lumped term along the sampled
trajectory (in form "cancel" the held -K_lam x_k differs from -K_lam x(t) by
O(Ts), which the margin of r_bar must absorb), and it does not cover the
one-step disturbance estimate (whose prediction moves by a further
Ts*b_hat*(M2 + |w_hat|)). It is a bound, not an estimate: for the chain of
order 6 (examples/specs/chain6.toml, 16 corners and 4 random plants) the
measured bands are 14 (1 kHz, explicit) and 24 (200 Hz, implicit) times
smaller (tests/test_codegen_chain.py).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._validation import positive, real_array
from ..gains import RobustPIGains
from ..records import Check, Report
from .bounds import ultimate_bound

__all__ = ["sampling_check", "explicit_slope", "max_explicit_period"]


def explicit_slope(gains: RobustPIGains, rho: float = 1.0) -> float:
    """kp*rho*L*gamma'(0), the slope of the proportional path at s = 0 [1/s].

    Parameters
    ----------
    gains : RobustPIGains
        The controller's gains kp, L and its gamma (4).
    rho : float, default 1
        Gain of the proportional path (> 0): rho_l of (23)/(32) at the operating point,
        or 1 for (13).

    Returns
    -------
    float
        The slope kp*rho*L*gamma'(0).

    Raises
    ------
    ValueError
        If ``gains`` is not a RobustPIGains or ``rho`` is not a positive finite number.

    Examples
    --------
    >>> from robustpi.paper.example2 import GAINS
    >>> round(explicit_slope(GAINS), 1)
    2323.8
    """
    if not isinstance(gains, RobustPIGains):
        raise ValueError(f"parameter 'gains' must be a RobustPIGains, got {gains!r}")
    rho = positive("rho", rho)
    return gains.kp * rho * gains.L * float(gains.gamma.derivative(0.0))


def max_explicit_period(gains: RobustPIGains, b_high: float, rho: float = 1.0) -> float:
    """Ts_max = 2/(slope*b_high): the explicit form is stable for Ts < Ts_max.

    See the module docstring (Jury's criterion for the linearised sampled loop).

    Parameters
    ----------
    gains : RobustPIGains
        The controller's gains kp, L and its gamma (4).
    b_high : float
        Upper bound of the plant's input gain b (> 0).
    rho : float, default 1
        Gain of the proportional path (> 0), as for :func:`explicit_slope`.

    Returns
    -------
    float
        Ts_max [s].

    Raises
    ------
    ValueError
        If ``gains`` is not a RobustPIGains, or ``rho`` or ``b_high`` is not a positive
        finite number.

    Examples
    --------
    >>> from robustpi.paper.example2 import GAINS
    >>> round(max_explicit_period(GAINS, 1.0) * 1e3, 4)
    0.8607
    """
    return 2.0 / (explicit_slope(gains, rho) * positive("b_high", b_high))


def _last_slope(lams: Any, form: str) -> float:
    """lam_(n-1) of a chain in form "cancel" (the hold correction's slope), else 0."""
    if lams is None:
        return 0.0
    lam = real_array("lams", lams)
    if lam.ndim != 1 or lam.size < 1 or not np.all(lam > 0):
        raise ValueError(
            f"parameter 'lams' must be a nonempty 1-d array of lam_i > 0, got {lams!r}"
        )
    if form not in ("cancel", "printed"):
        raise ValueError(f"parameter 'form' must be 'cancel' or 'printed', got {form!r}")
    return float(lam[-1]) if form == "cancel" else 0.0


def sampling_check(
    gains: RobustPIGains,
    Ts: float,
    b_range: tuple[float, float] = (1.0, 1.0),
    *,
    rho: float = 1.0,
    b_hat: float | None = None,
    lams: Any = None,
    form: str = "cancel",
    rbar: float | None = None,
) -> Report:
    """Whether the explicit sampled robust PI is stable at Ts over b in [b_low, b_high].

    Parameters
    ----------
    gains : RobustPIGains
        The design.
    Ts : float
        Sample period [s], > 0.
    b_range : (float, float), default (1, 1)
        Range [b_low, b_high] of the plant's input gain (1/J for the
        pendulum), 0 < b_low <= b_high.
    rho : float, default 1
        The proportional-path gain near the surface (rho_l = 1 + |e2| -> 1
        on the surface of Example 2); use its largest value in the band.
        For the chain, rho_l = rho0 + rho1*||x||: rho0 at the origin, larger
        on the way into the band.
    b_hat : float, optional
        Nominal gain for the implicit form; default (b_low + b_high)/2.
    lams : array_like, optional
        The chain's slopes (lam_1, ..., lam_(n-1)) for the chain controller
        (module docstring); None: a plant of relative degree one in s.
    form : {"cancel", "printed"}, default "cancel"
        The chain controller's form (with ``lams``): "cancel" checks
        a*(1 + b_high*lam_(n-1)*Ts/2) < 2, "printed" a < 2.
    rbar : float, optional
        The r_bar of (14) of the design: adds sigma_bar of (16) and the
        sampled bounds on |sigma| (module docstring).

    Returns
    -------
    Report
        Checks ``Ts*slope*b_high < 2`` (the explicit form) and
        ``2*b_hat > b_high`` (the implicit form); values: the slope, Ts_max,
        Ts*slope*b at both ends, the exact Jury bound, a recommendation and,
        with ``rbar``, sigma_bar and the sampled bounds of both forms
        (``rep["sampled |s| bound (explicit)"]``, ``(implicit)``).

    Raises
    ------
    ValueError
        If a gain, Ts, rho, b or r_bar is not positive and finite, b_low > b_high,
        ``lams`` is not a 1-d array of positive slopes, or kp*M1 <= r_bar.

    Examples
    --------
    >>> from robustpi.paper.example2 import GAINS
    >>> rep = sampling_check(GAINS, 0.01, (0.6, 1.0))
    >>> rep.ok, rep["recommended method"]
    (False, 'implicit')

    A chain of order 3 at 1 kHz, with the sampled bound on |sigma|:

    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(1, 0.09, 240, 1.2, 0.6, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> rep = sampling_check(g, 1e-3, (0.8, 1.2), rho=0.8, lams=[1.0, 2.0], rbar=0.5)
    >>> rep.ok, round(rep["sampled |s| bound (explicit)"], 5)
    (True, 0.00422)
    """
    Ts = positive("Ts", Ts)
    if len(b_range) != 2:
        raise ValueError(f"parameter 'b_range' must be (b_low, b_high), got {b_range!r}")
    b_low, b_high = positive("b_low", b_range[0]), positive("b_high", b_range[1])
    if b_low > b_high:
        raise ValueError(f"parameter 'b_range' needs b_low <= b_high, got {b_low:g} > {b_high:g}")
    b_hat = 0.5 * (b_low + b_high) if b_hat is None else positive("b_hat", b_hat)
    lam_last = _last_slope(lams, form)
    slope = explicit_slope(gains, rho)
    hold = 1.0 + b_high * lam_last * Ts / 2
    # Ts_max solves Ts*slope*b_high*(1 + b_high*lam_last*Ts/2) = 2 (the positive root)
    sb = slope * b_high
    ts_max = (2.0 / sb if lam_last == 0 else
              4.0 / (sb * (1.0 + np.sqrt(1.0 + 4.0 * b_high * lam_last / sb))))
    a = Ts * sb * hold
    e = Ts * Ts * b_high * gains.kd * rho * gains.L * float(gains.gamma.derivative(0.0))
    label = "Ts*kp*rho*L*gamma'(0)*b_high" + ("*(1 + b_high*lam_(n-1)*Ts/2)" if lam_last else "")
    explicit = Check(f"explicit: {label} < 2", a, 2.0, "<")
    implicit = Check("implicit: b_high < 2*b_hat", b_high, 2.0 * b_hat, "<")
    recommended = "explicit" if explicit.ok else "implicit"
    notes: list[Any] = []
    if not explicit.ok:
        notes.append(
            f"the explicit form chatters at Ts = {Ts:g} s (needs Ts < {ts_max:.4g} s, "
            f"{1 / ts_max:.4g} Hz); use robustpi.digital.discretize(ctrl, Ts, 'implicit', "
            f"b_hat={b_hat:g}), stable for b < 2*b_hat = {2 * b_hat:g} at any Ts"
        )
    values: dict[str, Any] = {
        "slope kp*rho*L*gamma'(0) [1/s]": slope,
        "Ts_max (explicit) [s]": ts_max,
        "Ts*slope*b_low": Ts * slope * b_low,
        "Ts*slope*b_high": a,
        "Jury bound 2 + e/2 (exact, linearised)": 2.0 + e / 2,
        "b_hat (implicit)": b_hat,
        "recommended method": recommended,
    }
    if lams is not None:
        values[f"chain ({form}): 1 + b_high*lam_(n-1)*Ts/2 factor"] = hold
    if rbar is not None:
        rbar = positive("rbar", rbar)
        sigma_bar = ultimate_bound(gains, rbar)
        delta = Ts * b_high * rho * (gains.kp * gains.M1 + gains.M2 + rbar)
        values["(16) bound on |s|, continuous"] = sigma_bar
        values["sampled |s| bound (explicit)"] = (sigma_bar + delta if explicit.ok
                                                      else float("inf"))
        values["sampled |s| bound (implicit)"] = (
            sigma_bar + delta + Ts * b_hat * gains.kp * rho * gains.M1)
    return Report(
        f"Sampled-data check at Ts = {Ts:g} s, b in [{b_low:g}, {b_high:g}]",
        [explicit, implicit],
        values,
        notes,
    )
