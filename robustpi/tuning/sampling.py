r"""Sampled-data design check: is the digital robust PI stable at Ts, and how wide is its band?

**Stability: the exact linearised sampled loop.** Near the sliding surface the
robust PI is a high-gain linear law, S_M1[gamma(L*s)] = L*gamma'(0)*s + O(s^3),
so its proportional path has the slope k = kp*rho*L*gamma'(0) [1/s] (rho the
proportional-path gain, rho_l of (23)/(32) or 1 in (13)). The plant the sampled
law sees is the chain of order n (n = 1: (1); n = 2: (21); n = 4: (30); any n:
:func:`robustpi.plants.chain`) with s = sigma = x_n + lam.q and the input gain
b. :func:`sampled_radius` builds the loop's exact one-sample map: the
zero-order-hold discretisation of the chain (a matrix exponential) with the
computation delay (the u computed from the samples at t_k is applied at
t_k + delay*Ts), closed by the linearisation of the discrete law (explicit;
implicit (I1)-(I3) with the nominal b_hat; implicit with the disturbance
estimate (I1'), :mod:`robustpi.digital.implicit`; with a delay of at most one sample the
implicit laws are by default the delay-compensated (D1)-(D2) and (D1')-(D2') that
``discretize`` builds then, ``compensate=False`` the undelayed law run with the delay), for
the chain forms
"cancel" (-K_lam x fed forward and held) and "printed" (as (32) is printed);
the private module ``robustpi.tuning._sampled_loop`` has the construction. The loop is stable at
Ts when the spectral radius of that map is < 1 for every b in [b_low, b_high]:
checked at both ends and on a grid of 33 values (the radius is continuous in b;
no monotonicity is assumed). :func:`max_sample_period` finds the first Ts where
it reaches 1 by a geometric scan (factor 2) from Ts -> 0 (where the sampled loop
tends to the continuous one, which is stable) and bisection; inf when the loop is
stable at every period scanned. The implicit form on the first-order plant has no
limit from its proportional path for 0 < b < 2*b_hat, but its integral z is
integrated explicitly and sets one near Ts = kp/kd (the determinant of the
(s, z) map reaches 1 there).

**The quick explanation** (kept in the report as "approximate formula"): for
the explicit law on ds/dt = b*u the map of s is s_(k+1) = (1 - Ts*b*k)*s_k, so
Ts*k*b < 2 (Jury; the discretised relay of Galias & Yu, IEEE TCAS-II 53(8),
2006); the chain's held -K_lam x adds about a factor 1 + b*lam_(n-1)*Ts/2. That
formula is only right for lam_(n-1)*Ts << 1: beyond lam_(n-1)*Ts of about 0.3 it
overstates Ts_max, by up to 4 times over random chains of orders 2-8
(examples/sampling_check.py), which is why the check is the exact radius.

**The band of the sampled loop.** With ``rbar`` the report states a bound on
|s| for each stable method, from the equilibria of the sampled loop. Write the
loop over one sample as s_(k+1) = s_k + Ts*b*rho*(-kp*P(v_k) + Delta_k), with
P = S_M1[gamma(L*.)], v_k the value the law evaluates P at (s_k, or the root q_k
of (I1)) and Delta the part of the perturbation that the integral has not
cancelled ((rho_z/rho)*S_M2[z] + p of (31), averaged over the sample), and assume

A1. |Delta| <= r_bar/b_low in the band (the assumption of (16) in the
    continuous design: the integral cancels the slowly varying part);
A2. Delta is quasi-static: it changes little over the settling time of the
    sampled loop (a few samples), so s tracks the loop's equilibrium for the
    current Delta;
A3. those equilibria are attracting: the linearised loop is stable with the
    slope P'(s) of every point of the band, not only P'(0) (checked: the
    spectral radius with k = kp*rho*L*gamma'(L*s) on a grid of |s| <= sigma_bar).

With a constant Delta the equilibria are (sigma_Delta the root of
kp*P(sigma) = |Delta|, <= sigma_bar of (16) by A1):

* explicit: kp*P(s*) = Delta, s* = sigma_Delta: the band is sigma_bar;
* implicit (I1)-(I3): the root q* of (I1) satisfies kp*P(q*) = Delta and the
  measured s* = q* + Ts*b_hat*kp*rho*P(q*) = sigma_Delta + Ts*b_hat*rho*Delta:
  the band is sigma_bar + Ts*b_hat*rho*r_bar/b_low, the continuous band plus
  the prediction's offset (the floor of every memoryless sampled law);
* implicit with the estimate (I1'): w_hat = the perturbation of the previous
  sample, s* = q* = sigma_Delta: the band is sigma_bar again.
* delay-compensated implicit (D1)-(D2) with delay d: the prediction adds the held
  proportional part once more, s* = sigma_Delta + (1 + d)*Ts*b_hat*rho*Delta: the band is
  sigma_bar + (1 + d)*Ts*b_hat*rho*r_bar/b_low; with the estimate (D1')-(D2') w_hat = w at
  rest and the band is sigma_bar.

``lumped=`` replaces r_bar/b_low by a bound on sup|rho/b| known directly (as in the
tuning functions, :mod:`robustpi.tuning.bounds`).

Those are bounds under A1-A3, not estimates (A1 is the continuous design's
worst case): for Example 2 at 10 ms over the pendulum's box the simulated
worst cases are 1.9 times (implicit) and 1.8 times (with the estimate) smaller (1.9 and
1.3 times with one sample of delay, compensated),
2.1 times for a DC-motor speed loop at 100 Hz, 3.5 and 4.1 times for the chain
of order 6 at 1 kHz (explicit) and 200 Hz (implicit) (tests/test_sampling_check.py,
tests/test_codegen_chain.py).
A2 fails for a perturbation that changes at the sample rate; where A3 fails
the bound is inf, and ``robustpi export-c`` then verifies the sampled loop by
simulation over the uncertainty box instead (and says so).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._validation import choice, flag, nonnegative, positive, real_array
from ..gains import RobustPIGains
from ..records import Check, Report
from ._sampled_loop import LawContext, lifted_map, radius
from .bounds import _lumped, ultimate_bound

__all__ = ["sampling_check", "sampled_radius", "max_sample_period", "explicit_slope",
           "max_explicit_period", "SAMPLED_METHODS"]

SAMPLED_METHODS = ("explicit", "implicit", "implicit + estimate")
"""The sampled laws the check covers (the last: ``discretize(..., 'implicit',
estimate_disturbance=True)``)."""

_LAW_KEYS = {"explicit": "explicit", "implicit": "implicit",
             "implicit + estimate": "implicit+estimate"}
_B_GRID = 33
_MAX_DELAY = 20.0
_BAND_RTOL = 1e-9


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
    """Ts_max = 2/(slope*b_high): the quick formula for the explicit form on ds/dt = b*u.

    Exact for the first-order plant without delay when the integral path is
    slow (Ts*kd*rho_z << kp); :func:`max_sample_period` is the exact limit for
    every plant, form, method and delay (module docstring).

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


# -- the loop's description -----------------------------------------------------------------

def _b_range(b_range: Any) -> tuple[float, float]:
    if np.ndim(b_range) == 0:
        b = positive("b_range", b_range)
        return b, b
    if len(b_range) != 2:
        raise ValueError(f"parameter 'b_range' must be (b_low, b_high), got {b_range!r}")
    b_low, b_high = positive("b_low", b_range[0]), positive("b_high", b_range[1])
    if b_low > b_high:
        raise ValueError(f"parameter 'b_range' needs b_low <= b_high, got {b_low:g} > {b_high:g}")
    return b_low, b_high


def _chain(lams: Any, form: str) -> tuple[np.ndarray, bool]:
    """(lam as a 1-d array, possibly empty; whether -K_lam x is fed forward)."""
    form = choice("form", form, ("cancel", "printed"))
    if lams is None:
        return np.zeros(0), False
    lam = real_array("lams", lams)
    if lam.ndim != 1 or lam.size < 1 or not np.all(lam > 0):
        raise ValueError(
            f"parameter 'lams' must be a nonempty 1-d array of lam_i > 0, got {lams!r}"
        )
    return lam, form == "cancel"


def _method(method: Any, estimate_disturbance: Any) -> str:
    """The name in SAMPLED_METHODS of (method, estimate_disturbance)."""
    method = choice("method", method, ("explicit", "implicit"))
    if flag("estimate_disturbance", estimate_disturbance):
        if method != "implicit":
            raise ValueError("parameter 'estimate_disturbance' needs method='implicit'")
        return "implicit + estimate"
    return method


class _Loop:
    """The linearised sampled loop of one design (module docstring): radius(Ts, slope scale)."""

    def __init__(self, gains: RobustPIGains, b_range: Any, *, rho: Any, rho_z: Any,
                 lams: Any, form: Any, b_hat: Any, delay: Any, compensate: Any = None) -> None:
        if not isinstance(gains, RobustPIGains):
            raise ValueError(f"parameter 'gains' must be a RobustPIGains, got {gains!r}")
        self.gains = gains
        self.b_low, self.b_high = _b_range(b_range)
        self.rho = positive("rho", rho)
        self.rho_z = self.rho if rho_z is None else positive("rho_z", rho_z)
        self.lam, self.cancel = _chain(lams, form)
        self.b_hat = (0.5 * (self.b_low + self.b_high) if b_hat is None
                      else positive("b_hat", b_hat))
        self.delay = nonnegative("delay", delay)
        if self.delay > _MAX_DELAY:
            raise ValueError(f"parameter 'delay' must be at most {_MAX_DELAY:g} samples, "
                             f"got {self.delay:g}")
        if compensate is None:
            self.compensated = 0 < self.delay <= 1
        else:
            self.compensated = flag("compensate", compensate) and self.delay > 0
            if self.compensated and self.delay > 1:
                raise ValueError(f"parameter 'compensate' needs a delay of at most 1 sample (the "
                                 f"compensated implicit form), got delay = {self.delay:g}")
        self.n = self.lam.size + 1
        self.C = np.r_[self.lam, 1.0][None, :]
        self.K = -np.r_[0.0, self.lam][None, :] if self.cancel else np.zeros((1, self.n))
        self.grid = np.unique(np.r_[self.b_low, self.b_high,
                                    np.linspace(self.b_low, self.b_high, _B_GRID)])
        self.slope0 = gains.L * float(gains.gamma.derivative(0.0))

    def key(self, law: str) -> str:
        """The LINEAR_LAWS key of ``law`` (an implicit law predicts over a compensated delay)."""
        key = _LAW_KEYS[law]
        return key + "+delay" if self.compensated and law != "explicit" else key

    def worst(self, law: str, Ts: float, slope: float | None = None) -> tuple[float, float]:
        """(max spectral radius over the b grid, the b where it is) at Ts and P' = slope."""
        P1 = self.slope0 if slope is None else slope
        g = self.gains
        ctx = LawContext(C=self.C, K=self.K, k=g.kp * self.rho * P1, kz=g.kd * self.rho * P1,
                         rho_z=self.rho_z, Ts=Ts, b_hat=self.b_hat, delay=self.delay)
        M0, M1 = lifted_map(self.key(law), Ts, self.n, ctx, self.delay)
        with np.errstate(all="ignore"):
            r = radius(M0, M1, self.grid)
        if not np.all(np.isfinite(r)):
            return float("inf"), float(self.grid[np.argmax(~np.isfinite(r))])
        i = int(np.argmax(r))
        return float(r[i]), float(self.grid[i])

    def ts_max(self, law: str, rtol: float = 1e-7) -> float:
        """The first Ts where the radius reaches 1 (scan from Ts -> 0, then bisection)."""
        scale = 1.0 / (self.gains.kp * self.rho * self.slope0 * self.b_high)
        if self.lam.size:
            scale = min(scale, 1.0 / float(np.max(self.lam)))
        lo = 1e-4 * scale
        if self.worst(law, lo)[0] >= 1.0:
            return 0.0
        hi = lo
        while True:
            hi *= 2.0
            if hi > 1e4 * scale:
                return float("inf")
            if self.worst(law, hi)[0] >= 1.0:
                break
            lo = hi
        while hi - lo > rtol * hi:
            mid = 0.5 * (lo + hi)
            if self.worst(law, mid)[0] >= 1.0:
                hi = mid
            else:
                lo = mid
        return 0.5 * (lo + hi)

    def band_slopes(self, sigma: float) -> list[float]:
        """P'(s) = L*gamma'(L*s) on a grid of s in [0, sigma] (the band's equilibria, A3)."""
        g = self.gains
        s = np.linspace(0.0, sigma, 9)
        return [float(v) for v in g.L * np.asarray(g.gamma.derivative(g.L * s), dtype=float)]


def sampled_radius(
    gains: RobustPIGains,
    Ts: float,
    b_range: Any = (1.0, 1.0),
    *,
    method: str = "explicit",
    estimate_disturbance: bool = False,
    b_hat: float | None = None,
    delay: float = 0.0,
    compensate: bool | None = None,
    rho: float = 1.0,
    rho_z: float | None = None,
    lams: Any = None,
    form: str = "cancel",
) -> float:
    """Spectral radius of the exact linearised sampled loop, worst over b (module docstring).

    Parameters
    ----------
    gains : RobustPIGains
        The design.
    Ts : float
        Sample period [s], > 0.
    b_range : float or (float, float), default (1, 1)
        The plant's input gain b or its range [b_low, b_high] (worst case over both ends
        and a grid).
    method : {"explicit", "implicit"}, default "explicit"
        The discrete law (:func:`robustpi.digital.discretize`).
    estimate_disturbance : bool, default False
        The implicit form with the one-step disturbance estimate (I1').
    b_hat : float, optional
        Nominal input gain of the implicit prediction; default (b_low + b_high)/2.
    delay : float, default 0
        Computation delay in samples (>= 0; 0 and 1 the usual cases): u computed from the
        samples at t_k is applied at t_k + delay*Ts.
    compensate : bool, optional
        The implicit laws predict over the delay ((D1)-(D2), (D1')-(D2') of
        :mod:`robustpi.digital.implicit`). Default: as ``discretize``, compensated when
        0 < delay <= 1; False checks the undelayed law run with the delay.
    rho : float, default 1
        The proportional-path gain near the surface (rho_l at the operating point).
    rho_z : float, optional
        The integral-path gain in u (default ``rho``; 1 for the Sec. 3.3 variant).
    lams : array_like, optional
        The chain's slopes (lam_1, ..., lam_(n-1)); None: the first-order plant (1).
    form : {"cancel", "printed"}, default "cancel"
        The chain controller's form (with ``lams``).

    Returns
    -------
    float
        max over b of the spectral radius; the loop is stable at Ts when it is < 1.

    Raises
    ------
    ValueError
        If a gain, Ts, rho, rho_z, b_hat or b is not positive and finite, b_low > b_high,
        ``delay`` is negative or above 20 samples (above 1 with ``compensate=True``), ``lams``
        is not a 1-d array of positive slopes, or ``method``/``form`` is unknown.

    Examples
    --------
    The chain of order 3 with lam = (200, 30) at 50 ms is unstable (explicit, form
    "cancel"), stable at 40 ms:

    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(1, 0.01, 20, 2, 1, rp.Gamma(rp.ARCTAN, 1, 0, 0.5))
    >>> round(sampled_radius(g, 0.05, lams=[200, 30]), 3)
    1.736
    >>> sampled_radius(g, 0.04, lams=[200, 30]) < 1
    True
    """
    loop = _Loop(gains, b_range, rho=rho, rho_z=rho_z, lams=lams, form=form, b_hat=b_hat,
                 delay=delay, compensate=compensate)
    return loop.worst(_method(method, estimate_disturbance), positive("Ts", Ts))[0]


def max_sample_period(
    gains: RobustPIGains,
    b_range: Any = (1.0, 1.0),
    *,
    method: str = "explicit",
    estimate_disturbance: bool = False,
    b_hat: float | None = None,
    delay: float = 0.0,
    compensate: bool | None = None,
    rho: float = 1.0,
    rho_z: float | None = None,
    lams: Any = None,
    form: str = "cancel",
) -> float:
    """Ts_max: the first sample period where the sampled loop's radius reaches 1, worst over b.

    By bisection on :func:`sampled_radius` after a geometric scan up from Ts -> 0
    (module docstring), to a relative 1e-7.

    Parameters
    ----------
    gains : RobustPIGains
        The design.
    b_range : float or (float, float), default (1, 1)
        The plant's input gain or its range.
    method, estimate_disturbance, b_hat, delay, compensate, rho, rho_z, lams, form
        As for :func:`sampled_radius`.

    Returns
    -------
    float
        Ts_max [s]; inf when the loop is stable at every period scanned (up to 10^4 times
        1/(kp*rho*L*gamma'(0)*b_high)), 0 when it is unstable already at the smallest.

    Raises
    ------
    ValueError
        As :func:`sampled_radius`.

    Examples
    --------
    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(1, 0.01, 20, 2, 1, rp.Gamma(rp.ARCTAN, 1, 0, 0.5))
    >>> round(max_sample_period(g, lams=[200, 30]) * 1e3, 1)
    40.4

    The implicit form on the first-order plant: no limit from the proportional path for
    b < 2*b_hat; its integral, integrated explicitly, sets one near Ts = kp/kd:

    >>> round(max_sample_period(g, (0.8, 1.2), method="implicit", b_hat=1.0), 3)
    100.0
    """
    loop = _Loop(gains, b_range, rho=rho, rho_z=rho_z, lams=lams, form=form, b_hat=b_hat,
                 delay=delay, compensate=compensate)
    return loop.ts_max(_method(method, estimate_disturbance))


def _approximate_ts_max(loop: _Loop) -> float:
    """The quick formula: Ts*k*b_high*(1 + b_high*lam_(n-1)*Ts/2) = 2 (module docstring)."""
    sb = loop.gains.kp * loop.rho * loop.slope0 * loop.b_high
    lam_last = float(loop.lam[-1]) if loop.cancel else 0.0
    if lam_last == 0:
        return 2.0 / sb
    return 4.0 / (sb * (1.0 + np.sqrt(1.0 + 4.0 * loop.b_high * lam_last / sb)))


def _band(loop: _Loop, law: str, Ts: float, sigma_bar: float, r_lumped: float) -> float:
    """The bound on |s| of the sampled loop under A1-A3 (module docstring); inf where A3 fails."""
    for slope in loop.band_slopes(sigma_bar):
        if slope <= 0 or loop.worst(law, Ts, slope)[0] >= 1.0:
            return float("inf")
    if law == "implicit":  # the prediction's offset, (1 + d) times with the compensated delay
        ahead = 1.0 + loop.delay if loop.compensated else 1.0
        return sigma_bar + ahead * Ts * loop.b_hat * loop.rho * r_lumped
    return sigma_bar


def sampling_check(
    gains: RobustPIGains,
    Ts: float,
    b_range: tuple[float, float] = (1.0, 1.0),
    *,
    rho: float = 1.0,
    rho_z: float | None = None,
    b_hat: float | None = None,
    lams: Any = None,
    form: str = "cancel",
    rbar: float | None = None,
    lumped: float | None = None,
    delay: float = 0.0,
    compensate: bool | None = None,
    method: str | None = None,
    estimate_disturbance: bool = False,
    band: float | None = None,
) -> Report:
    """Whether the sampled robust PI is stable at Ts over b in [b_low, b_high], and its band.

    Checks one method or all of :data:`SAMPLED_METHODS`, with Ts_max of each, and
    with ``rbar`` the bound on |s| of the sampled loop.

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
    rho_z : float, optional
        The integral-path gain in u; default ``rho`` ((23), (32)); 1 for the
        Sec. 3.3 variant and for (13).
    b_hat : float, optional
        Nominal gain of the implicit forms; default (b_low + b_high)/2.
    lams : array_like, optional
        The chain's slopes (lam_1, ..., lam_(n-1)) for the chain controller;
        None: the first-order plant (1).
    form : {"cancel", "printed"}, default "cancel"
        The chain controller's form (with ``lams``).
    rbar : float, optional
        The bound r_bar on |rho| itself (the paper's r_bar; the lumped bound is
        r_bar/b_low, shown as "r_bar/b_low"): adds sigma_bar of (16) and the
        sampled bounds on |s|.
    lumped : float, optional
        Instead of ``rbar``: a bound on sup|rho/b| itself, as the tuning functions take
        it (:mod:`robustpi.tuning.bounds`; shown as "sup|rho/b|"), for a loop whose
        perturbation and input gain share parameters (then it is below r_bar/b_low).
        With ``rbar`` too, ``lumped`` is used and must not exceed r_bar/b_low.
    delay : float, default 0
        Computation delay in samples (u computed at t_k is applied at t_k + delay*Ts).
    compensate : bool, optional
        The implicit forms predict over the delay, as :func:`robustpi.digital.discretize`
        does by default for 0 < delay <= 1 ((D1)-(D2), (D1')-(D2')); False checks the
        undelayed implicit law run with the delay.
    method : {"explicit", "implicit"}, optional
        Check this method only (with ``estimate_disturbance``); default: all three.
    estimate_disturbance : bool, default False
        With ``method="implicit"``: the form with the disturbance estimate.
    band : float, optional
        The required bound on |s| (needs ``rbar`` or ``lumped``): adds the check
        "sampled |s| bound <= band" for each method checked.

    Returns
    -------
    Report
        One check per method, "spectral radius < 1" (and the band check with
        ``band``); values: the slope, the spectral radius, its worst b and
        Ts_max of each method, the approximate formula's Ts_max, the
        recommended method ("explicit", "implicit", "implicit + estimate" or
        "none": the first that is stable and, with ``band``, meets it) and,
        with ``rbar``, sigma_bar and ``rep["sampled |s| bound (implicit)"]``
        etc. (inf where no bound is derived: the notes say to verify by
        simulation).

    Raises
    ------
    ValueError
        If a gain, Ts, rho, b, r_bar or band is not positive and finite, b_low > b_high,
        ``delay`` is negative or above 20 (above 1 with ``compensate=True``), ``lams`` is not
        a 1-d array of positive slopes, ``method``/``form`` is unknown, ``band`` is given
        without ``rbar`` or ``lumped``, ``lumped`` exceeds r_bar/b_low, or kp*M1 <=
        the bound on |rho/b|.

    Notes
    -----
    The check is the exact one of the module docstring: the spectral radius of
    the linearised zero-order-hold loop with the computation delay [1]_, for
    every b of the range; the band rests on the assumptions A1-A3 stated
    there. The implicit methods are those of [2]_ and, with the disturbance
    estimate, [3]_.

    References
    ----------
    .. [1] K. J. Astrom and B. Wittenmark, *Computer-Controlled Systems*, 3rd ed.,
           Prentice Hall, 1997.
    .. [2] V. Acary and B. Brogliato, "Implicit Euler numerical scheme and chattering-free
           implementation of sliding mode systems", *Systems & Control Letters* 59(5),
           284-293, 2010, doi:10.1016/j.sysconle.2010.03.002.
    .. [3] V. Acary, B. Brogliato and Y. Orlov, "Chattering-free digital sliding-mode
           control with state observer and disturbance rejection", *IEEE Trans. Autom.
           Control* 57(5), 1087-1101, 2012.

    Examples
    --------
    >>> from robustpi.paper.example2 import GAINS
    >>> rep = sampling_check(GAINS, 0.01, (0.6, 1.0))
    >>> rep.ok, rep["recommended method"]
    (False, 'implicit')

    The chain of order 3 with lam = (200, 30) at 50 ms: the explicit form is
    unstable (the approximate formula would pass it), Ts_max = 40.4 ms:

    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(1, 0.01, 20, 2, 1, rp.Gamma(rp.ARCTAN, 1, 0, 0.5))
    >>> rep = sampling_check(g, 0.05, lams=[200, 30], method="explicit")
    >>> rep.ok, round(rep["Ts_max (explicit) [s]"] * 1e3, 1)
    (False, 40.4)

    A bound on |rho/b| known directly (``lumped``) gives the band that ``rbar`` gives with
    r_bar = lumped*b_low:

    >>> a = sampling_check(GAINS, 0.01, (0.6, 1.0), rbar=0.6, method="implicit")
    >>> b = sampling_check(GAINS, 0.01, (0.6, 1.0), lumped=1.0, method="implicit")
    >>> a["sampled |s| bound (implicit)"] == b["sampled |s| bound (implicit)"]
    True
    """
    loop = _Loop(gains, b_range, rho=rho, rho_z=rho_z, lams=lams, form=form, b_hat=b_hat,
                 delay=delay, compensate=compensate)
    Ts = positive("Ts", Ts)
    lumped = None if lumped is None else positive("lumped", lumped)
    if rbar is not None and lumped is not None:
        _lumped(rbar, loop.b_low, lumped)  # both: lumped <= r_bar/b_low, as the tuning functions
    if method is None and flag("estimate_disturbance", estimate_disturbance):
        raise ValueError("parameter 'estimate_disturbance' needs method='implicit' (without "
                         "a method every form is checked, the estimating one included)")
    methods = (SAMPLED_METHODS if method is None
               else (_method(method, estimate_disturbance),))
    if band is not None:
        band = positive("band", band)
        if rbar is None and lumped is None:
            raise ValueError("parameter 'band' needs 'rbar' (the bound on |rho|) or 'lumped' "
                             "(the bound on |rho/b|)")
    values: dict[str, Any] = {"slope kp*rho*L*gamma'(0) [1/s]": loop.gains.kp * loop.rho
                              * loop.slope0}
    if loop.delay:
        values["delay [samples]"] = loop.delay
        if any(m != "explicit" for m in methods):
            values["delay compensated (implicit)"] = loop.compensated
    if any(m != "explicit" for m in methods):
        values["b_hat (implicit)"] = loop.b_hat
    checks: list[Check] = []
    notes: list[Any] = []
    stable: dict[str, bool] = {}
    for m in methods:
        r, b_worst = loop.worst(m, Ts)
        ts_max = loop.ts_max(m)
        stable[m] = r < 1.0
        checks.append(Check(f"{m}: spectral radius of the sampled loop < 1", r, 1.0, "<"))
        values[f"spectral radius ({m})"] = r
        values[f"worst b ({m})"] = b_worst
        values[f"Ts_max ({m}) [s]"] = ts_max
    if "explicit" in methods:
        approx = _approximate_ts_max(loop)
        values["Ts_max (explicit, approximate formula) [s]"] = approx
        if loop.lam.size:
            values["lam_(n-1)*Ts"] = float(loop.lam[-1]) * Ts
        if Ts < approx and not stable["explicit"]:
            hold = "*(1 + b_high*lam_(n-1)*Ts/2)" if loop.cancel else ""
            notes.append(
                f"the approximate formula Ts*k*b_high{hold} < 2 "
                f"would pass Ts = {Ts:g} s (it holds for lam_(n-1)*Ts << 1 only); the exact "
                f"sampled loop is unstable above {values['Ts_max (explicit) [s]']:.4g} s"
            )
    bounds: dict[str, float] = {}
    if rbar is not None or lumped is not None:
        if lumped is None:
            r_lumped, r_name = positive("rbar", rbar) / loop.b_low, "r_bar/b_low"
        else:
            r_lumped, r_name = lumped, "sup|rho/b|"
        sigma_bar = ultimate_bound(loop.gains, r_lumped)
        values[r_name] = r_lumped
        values["(16) bound on |s|, continuous"] = sigma_bar
        for m in methods:
            bounds[m] = (_band(loop, m, Ts, sigma_bar, r_lumped) if stable[m]
                         else float("inf"))
            values[f"sampled |s| bound ({m})"] = bounds[m]
            if band is not None:
                # a design that solves (16) for the band exactly meets it up to rounding
                checks.append(Check(f"{m}: sampled |s| bound <= band", bounds[m],
                                    band * (1.0 + _BAND_RTOL), "<="))
            if stable[m] and not np.isfinite(bounds[m]):
                notes.append(
                    f"{m}: no bound on |s| derived (the band's equilibria are not all "
                    f"attracting at Ts = {Ts:g} s); verify the sampled loop by simulation "
                    f"over the uncertainty box (robustpi.verification.verify)"
                )
    if method is None:
        ok = [m for m in methods
              if stable[m] and (band is None or bounds[m] <= band * (1.0 + _BAND_RTOL))]
        values["recommended method"] = ok[0] if ok else "none"
        if not stable["explicit"] and ok:
            notes.append(
                f"the explicit form is unstable at Ts = {Ts:g} s (needs Ts < "
                f"{values['Ts_max (explicit) [s]']:.4g} s); use "
                f"robustpi.digital.discretize(ctrl, {Ts:g}, 'implicit', b_hat={loop.b_hat:g}"
                f"{', estimate_disturbance=True' if ok[0] == 'implicit + estimate' else ''})"
            )
        if not ok:
            notes.append(f"no sampled form is stable{' within the band' if band else ''} "
                         f"at Ts = {Ts:g} s; sample faster")
    delay_text = f", delay {loop.delay:g} sample(s)" if loop.delay else ""
    return Report(
        f"Sampled-data check at Ts = {Ts:g} s, b in [{loop.b_low:g}, {loop.b_high:g}]"
        f"{delay_text}",
        checks, values, notes,
    )
