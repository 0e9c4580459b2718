"""Gain rules of the baselines: the linear PI tuned to a robust PI design, and sliding modes.

The comparison of :mod:`robustpi.paper.comparison` tunes the linear PI
u = -kp*s + z, dz/dt = -ki*s (:func:`robustpi.controllers.linear_pi`) so that
its design bound on |s| equals the robust PI's ultimate bound s_bar of (16):
for ds/dt = u + rho with |rho| <= r_bar, the proportional part alone keeps
|s| <= r_bar/kp, hence kp = r_bar/s_bar, and ki = (kp/(2*zeta))^2 gives the
s dynamics s'' + kp*s' + ki*s = drho/dt the damping ratio zeta (zeta = 1:
critically damped, ki = kp^2/4, the comparison's choice). Near s = 0 the
robust PI is a high-gain law of slope kp*L*gamma'(0), which this kp matches
for the same bound (README, "Findings").

The sliding-mode baselines of :mod:`robustpi.controllers` (super-twisting,
twisting, the sign law (2)) get their sufficient gain conditions and gain
rules here too: :func:`check_super_twisting`, :func:`super_twisting_gains`,
:func:`check_twisting`, :func:`twisting_gains` and
:func:`sign_smc_reaching_time`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validation import nonnegative, positive
from ..gains import RobustPIGains
from ..records import Check, Report
from .bounds import ultimate_bound

__all__ = [
    "LinearPIGains",
    "check_super_twisting",
    "check_twisting",
    "linear_pi_gains",
    "sign_smc_reaching_time",
    "super_twisting_gains",
    "twisting_gains",
]


@dataclass(frozen=True)
class LinearPIGains:
    """Gains of the linear PI u = -kp*s + z, dz/dt = -ki*s, and the bound they were tuned to.

    Built by :func:`linear_pi_gains`, which validates its inputs; this frozen record
    itself stores what it is given.

    Parameters
    ----------
    kp, ki : float
        Proportional and integral gains.
    bound : float
        The bound on |s| (r_bar/kp), by default the robust PI's y_bar of (16).
    rbar : float
        The perturbation bound the tuning used.

    Raises
    ------
    dataclasses.FrozenInstanceError
        On assignment to a field (the record is frozen). The constructor does not
        check its arguments; use :func:`linear_pi_gains` for validated gains.

    Examples
    --------
    >>> from robustpi.tuning import LinearPIGains
    >>> lin = LinearPIGains(kp=150.0, ki=5625.0, bound=0.01, rbar=1.5)
    >>> lin.as_kwargs()
    {'kp': 150.0, 'ki': 5625.0}
    """

    kp: float
    ki: float
    bound: float
    rbar: float

    def as_kwargs(self) -> dict[str, float]:
        """``{"kp": .., "ki": ..}`` for :func:`robustpi.controllers.linear_pi`."""
        return {"kp": self.kp, "ki": self.ki}


def linear_pi_gains(
    gains: RobustPIGains | None = None,
    rbar: float | None = None,
    *,
    bound: float | None = None,
    zeta: float = 1.0,
    b_low: float = 1.0,
) -> LinearPIGains:
    """Tune the linear PI baseline to the bound of a robust PI design (or to ``bound``).

    kp = r_bar/(b_low*bound) and ki = (kp/(2*zeta))^2; ``bound`` is by default
    the robust PI's ultimate bound s_bar of (16).

    Parameters
    ----------
    gains : RobustPIGains, optional
        The robust PI design whose bound the baseline must match.
    rbar : float
        Bound on |rho| (> 0).
    bound : float, optional
        The bound on |s| to tune to, instead of the robust PI's (16).
    zeta : float, default 1
        Damping ratio of the s dynamics (1: critically damped).
    b_low : float, default 1
        Lower bound of the input gain.

    Returns
    -------
    LinearPIGains
        Pass ``.as_kwargs()`` to :func:`robustpi.controllers.linear_pi`.

    Raises
    ------
    ValueError
        For a missing or non-positive argument, or when neither ``gains``
        nor ``bound`` is given (the message names the parameter).

    Notes
    -----
    The default ``bound`` is :func:`robustpi.tuning.ultimate_bound`
    ``(gains, rbar)``, the root of (16) of [1]_. With an input gain b >= b_low
    (the second-order loop (25)), the proportional bound is r_bar/(b_low*kp).
    ki = (kp/(2*zeta))^2 places the poles of s^2 + kp*s + ki with damping
    ratio ``zeta``.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    Example 1's gains at r_bar = 1.5 (s_bar = 0.009666):

    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> lin = linear_pi_gains(g, 1.5)
    >>> round(lin.kp, 1), round(lin.ki, 0), round(lin.bound, 6)
    (155.2, 6021.0, 0.009666)
    >>> ctrl = rp.controllers.linear_pi(**lin.as_kwargs(), reference=True)
    """
    if rbar is None:
        raise ValueError("parameter 'rbar' is required")
    rbar = positive("rbar", rbar)
    zeta = positive("zeta", zeta)
    b_low = positive("b_low", b_low)
    if bound is None:
        if not isinstance(gains, RobustPIGains):
            raise ValueError(
                f"parameter 'gains' must be RobustPIGains (or give 'bound'), got {gains!r}"
            )
        bound = ultimate_bound(gains, rbar)
    else:
        bound = positive("bound", bound)
    kp = rbar / (b_low * bound)
    return LinearPIGains(kp=kp, ki=(kp / (2.0 * zeta)) ** 2, bound=float(bound), rbar=rbar)


# --- sliding-mode baselines: gain conditions and rules --------------------------------------


def sign_smc_reaching_time(s0: float, k: float, rbar: float) -> float:
    """Upper bound |s0|/(k - r_bar) on the reaching time of (2).

    From d|s|/dt = -k + sign(s)*rho <= -(k - r_bar) while s != 0.

    Raises
    ------
    ValueError
        If k <= r_bar (then (2) does not dominate the perturbation).
    """
    k = positive("k", k)
    rbar = nonnegative("rbar", rbar)
    if k <= rbar:
        raise ValueError(f"(2) needs k > r_bar: k = {k:g} <= r_bar = {rbar:g}")
    return abs(float(s0)) / (k - rbar)


def check_super_twisting(k1: float, k2: float, C: float) -> Report:
    """Sufficient conditions for the super-twisting algorithm with |drho/dt| <= C.

    Checks k2 > C and k1^2 >= 4*C*(k2 + C)/(k2 - C), under which s = ds/dt = 0
    is reached in finite time.

    Parameters
    ----------
    k1, k2 : float
        The gains of :func:`robustpi.controllers.super_twisting`, > 0.
    C : float
        Bound on |drho/dt|, >= 0 (C = 0 allowed: then any k1, k2 > 0 converge).

    Returns
    -------
    Report
        The checks ``k2 > C`` and, when that holds, ``k1^2 >= 4C(k2 + C)/(k2 - C)``
        with their margins; truthy when all hold.

    Raises
    ------
    ValueError
        If ``k1`` or ``k2`` is not a finite real number > 0, or ``C`` is not
        finite or is < 0 (each named). Failing conditions do not raise: they
        are reported (``Report.raise_if_failed`` raises on them).

    Notes
    -----
    The conditions are Levant's [1]_, in this form [2]_ (the same algorithm
    written for the differentiation error), also [3]_, Sec. 4.3::

        k2 > C,        k1^2 >= 4*C*(k2 + C)/(k2 - C)

    (The often quoted practical choice k1 = 1.5*sqrt(C), k2 = 1.1*C does **not**
    satisfy these sufficient conditions; it is an empirical recommendation.)

    References
    ----------
    .. [1] A. Levant, "Sliding order and sliding accuracy in sliding mode control", *Int.
           J. Control* 58(6), 1247-1263, 1993.
    .. [2] A. Levant, "Robust exact differentiation via sliding mode technique",
           *Automatica* 34(3), 379-384, 1998.
    .. [3] Y. Shtessel, C. Edwards, L. Fridman and A. Levant, *Sliding Mode Control and
           Observation*, Birkhauser, 2014.

    Examples
    --------
    >>> import robustpi as rp
    >>> rp.tuning.check_super_twisting(4.0, 2.0, 1.0).ok
    True
    >>> rp.tuning.check_super_twisting(1.5, 1.1, 1.0).ok   # the empirical choice
    False
    """
    k1 = positive("k1", k1)
    k2 = positive("k2", k2)
    C = nonnegative("C", C)
    checks = [Check("k2 > C", k2, C)]
    if k2 > C:
        bound = 4 * C * (k2 + C) / (k2 - C)
        checks.append(Check("k1^2 >= 4C(k2 + C)/(k2 - C)", k1**2, bound, ">="))
    return Report(
        "Super-twisting conditions (Levant 1993/1998; Shtessel et al. 2014, Sec. 4.3)",
        checks,
        {"C = bound on |drho/dt|": C},
    )


def super_twisting_gains(
    C: float, *, k2_ratio: float = 2.0, margin: float = 1.1
) -> tuple[float, float]:
    """Super-twisting gains from a bound C on the perturbation's derivative.

    k2 = k2_ratio*C and k1 = margin*sqrt(4*C*(k2 + C)/(k2 - C)), so both
    conditions of :func:`check_super_twisting` hold (the second with factor
    margin^2). With the default k2 = 2C, k1 = 1.1*sqrt(12*C) = 3.81*sqrt(C).

    Parameters
    ----------
    C : float
        Bound on |drho/dt|, > 0.
    k2_ratio : float, default 2
        k2/C, > 1.
    margin : float, default 1.1
        Factor >= 1 on the k1 bound.

    Returns
    -------
    (k1, k2) : tuple of float
        Gains for :func:`robustpi.controllers.super_twisting` that pass
        :func:`check_super_twisting`.

    Raises
    ------
    ValueError
        If ``C``, ``k2_ratio`` or ``margin`` is not a finite real number > 0,
        ``k2_ratio <= 1`` or ``margin < 1`` (each named).

    Examples
    --------
    >>> from robustpi.tuning import super_twisting_gains
    >>> k1, k2 = super_twisting_gains(1.0)
    >>> round(k1, 4), k2
    (3.8105, 2.0)
    """
    C = positive("C", C)
    k2_ratio = positive("k2_ratio", k2_ratio)
    margin = positive("margin", margin)
    if k2_ratio <= 1:
        raise ValueError(f"parameter 'k2_ratio' must exceed 1 (k2 > C), got {k2_ratio:g}")
    if margin < 1:
        raise ValueError(f"parameter 'margin' must be >= 1, got {margin:g}")
    k2 = k2_ratio * C
    # (1 + 1e-12) keeps k1^2 >= bound true in floating point when margin = 1
    k1 = margin * float(np.sqrt(4 * C * (k2 + C) / (k2 - C))) * (1 + 1e-12)
    return k1, k2


def check_twisting(r1: float, r2: float, C: float, Km: float = 1.0, KM: float = 1.0) -> Report:
    """Sufficient conditions of the twisting algorithm for d2s/dt2 = phi + g*u.

    Parameters
    ----------
    r1, r2 : float
        The gains of :func:`robustpi.controllers.twisting`, > 0.
    C : float
        Bound on |phi|, >= 0.
    Km, KM : float, default 1
        Bounds 0 < Km <= g <= KM of the input gain (for plant (21), b_low and
        b_high of (22)).

    Returns
    -------
    Report
        The three checks with their margins; truthy when all hold.

    Raises
    ------
    ValueError
        If ``r1``, ``r2``, ``Km`` or ``KM`` is not a finite real number > 0,
        ``KM < Km``, or ``C`` is not finite or is < 0 (each named). Failing
        conditions are reported, not raised.

    Notes
    -----
    With |phi| <= C and 0 < Km <= g <= KM ([1]_; [2]_, Sec. 4.2)::

        r1 > r2 > 0,
        (r1 - r2)*Km > C,
        (r1 + r2)*Km - C > (r1 - r2)*KM + C.

    References
    ----------
    .. [1] A. Levant, "Sliding order and sliding accuracy in sliding mode control", *Int.
           J. Control* 58(6), 1247-1263, 1993.
    .. [2] Y. Shtessel, C. Edwards, L. Fridman and A. Levant, *Sliding Mode Control and
           Observation*, Birkhauser, 2014.

    Examples
    --------
    >>> import robustpi as rp
    >>> rp.tuning.check_twisting(2.4, 1.2, 1.0).ok
    True
    >>> [c.name for c in rp.tuning.check_twisting(2.0, 1.5, 1.0).failed]
    ['(r1 - r2)*Km > C']
    """
    r1 = positive("r1", r1)
    r2 = positive("r2", r2)
    Km = positive("Km", Km)
    KM = positive("KM", KM)
    if KM < Km:
        raise ValueError(f"parameter 'KM' must be >= Km, got KM = {KM:g} < Km = {Km:g}")
    C = nonnegative("C", C)
    return Report(
        "Twisting conditions (Levant 1993; Shtessel et al. 2014, Sec. 4.2)",
        [
            Check("r1 > r2", r1, r2),
            Check("(r1 - r2)*Km > C", (r1 - r2) * Km, C),
            Check("(r1 + r2)*Km - C > (r1 - r2)*KM + C", (r1 + r2) * Km - C, (r1 - r2) * KM + C),
        ],
        {"C": C, "Km": Km, "KM": KM},
    )


def twisting_gains(
    C: float, Km: float = 1.0, KM: float = 1.0, *, margin: float = 1.2
) -> tuple[float, float]:
    """Twisting gains meeting :func:`check_twisting` with a margin.

    r1 - r2 = margin*C/Km and r2 = margin*(2C + (r1 - r2)*(KM - Km))/(2*Km).

    Parameters
    ----------
    C : float
        Bound on |phi| of d2s/dt2 = phi + g*u, > 0.
    Km, KM : float, default 1
        Bounds 0 < Km <= g <= KM of the input gain.
    margin : float, default 1.2
        Factor > 1 by which the conditions of :func:`check_twisting` are met.

    Returns
    -------
    (r1, r2) : tuple of float
        Gains for :func:`robustpi.controllers.twisting` with r1 > r2 > 0.

    Raises
    ------
    ValueError
        If ``C``, ``Km``, ``KM`` or ``margin`` is not a finite real number
        > 0, or ``margin <= 1`` (each named).

    Examples
    --------
    >>> import robustpi as rp
    >>> r1, r2 = rp.tuning.twisting_gains(1.0)
    >>> round(r1, 12), round(r2, 12), rp.tuning.check_twisting(r1, r2, 1.0).ok
    (2.4, 1.2, True)
    """
    C = positive("C", C)
    Km = positive("Km", Km)
    KM = positive("KM", KM)
    margin = positive("margin", margin)
    if margin <= 1:
        raise ValueError(f"parameter 'margin' must exceed 1, got {margin:g}")
    a = margin * C / Km
    r2 = margin * (2 * C + a * (KM - Km)) / (2 * Km)
    return r2 + a, r2
