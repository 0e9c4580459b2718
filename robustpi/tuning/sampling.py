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
"""

from __future__ import annotations

from typing import Any

from .._validation import positive
from ..gains import RobustPIGains
from .report import Check, Report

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


def sampling_check(
    gains: RobustPIGains,
    Ts: float,
    b_range: tuple[float, float] = (1.0, 1.0),
    *,
    rho: float = 1.0,
    b_hat: float | None = None,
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
    b_hat : float, optional
        Nominal gain for the implicit form; default (b_low + b_high)/2.

    Returns
    -------
    Report
        Checks ``Ts*slope*b_high < 2`` (the explicit form) and
        ``2*b_hat > b_high`` (the implicit form); values: the slope, Ts_max,
        Ts*slope*b at both ends, the exact Jury bound and a recommendation.

    Raises
    ------
    ValueError
        If a gain, Ts, rho or b is not positive and finite, or b_low > b_high.

    Examples
    --------
    >>> from robustpi.paper.example2 import GAINS
    >>> rep = sampling_check(GAINS, 0.01, (0.6, 1.0))
    >>> rep.ok, rep["recommended method"]
    (False, 'implicit')
    """
    Ts = positive("Ts", Ts)
    if len(b_range) != 2:
        raise ValueError(f"parameter 'b_range' must be (b_low, b_high), got {b_range!r}")
    b_low, b_high = positive("b_low", b_range[0]), positive("b_high", b_range[1])
    if b_low > b_high:
        raise ValueError(f"parameter 'b_range' needs b_low <= b_high, got {b_low:g} > {b_high:g}")
    b_hat = 0.5 * (b_low + b_high) if b_hat is None else positive("b_hat", b_hat)
    slope = explicit_slope(gains, rho)
    ts_max = 2.0 / (slope * b_high)
    a = Ts * slope * b_high
    e = Ts * Ts * b_high * gains.kd * rho * gains.L * float(gains.gamma.derivative(0.0))
    explicit = Check("explicit: Ts*kp*rho*L*gamma'(0)*b_high < 2", a, 2.0, "<")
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
    return Report(
        f"Sampled-data check at Ts = {Ts:g} s, b in [{b_low:g}, {b_high:g}]",
        [explicit, implicit],
        values,
        notes,
    )
