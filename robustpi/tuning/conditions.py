"""The design conditions (14) of Proposition 1."""

from __future__ import annotations

from typing import Any

from .._validation import choice, positive
from ..gains import RobustPIGains
from ..records import Check, Report
from .bounds import (
    DEFAULT_DELTA,
    _gains,
    coarse_bound,
    effective_k,
    lower_gain,
    ultimate_bound,
    z_bound,
)

__all__ = ["check_conditions"]


def check_conditions(
    gains: RobustPIGains,
    rbar: float,
    delta: float = DEFAULT_DELTA,
    *,
    bound: str = "exact",
    b_low: Any = 1.0,
) -> Report:
    """Check the inequalities (14) of Proposition 1 and report the bounds.

    (14a)  kp*M1 > M2 + r_bar + delta
    (14b)  M2 > r_bar + 2*k*y_M + delta,   k = kd/kp,  y_M of (15)

    For a loop with an input gain b ((25), plant (1) with b, the chain) pass
    ``b_low``, the lower bound of b: k is then kd/(b_low*kp)
    (:func:`effective_k`), and ``rbar`` must bound the lumped term p, which
    carries 1/b_low ((26); :mod:`robustpi.plants.input_gain`).

    Parameters
    ----------
    gains : RobustPIGains
        The controller's gains kp, kd, L, M1, M2 and its gamma (4).
    rbar : float
        Bound r_bar on |rho| (the lumped bound (26) for second-order plants).
    delta : float, default :data:`~robustpi.tuning.DEFAULT_DELTA`
        The strictness margin delta > 0.
    bound : {"exact", "paper"}
        Which coarse bound y_M to use (:func:`coarse_bound`). ``"paper"``
        raises when the printed formula does not exist.
    b_low : float, UncertainReal or StateGain, default 1
        Lower bound of the control gain b (or the gain itself, whose lower
        bound is used).

    Returns
    -------
    Report
        Two checks and the values y_M, k, y_bar (16) and the z bound.
        ``.ok`` is True when (14) holds.

    Raises
    ------
    ValueError
        If ``gains`` is not a RobustPIGains, ``rbar`` or ``delta`` is not a positive
        finite number, the lower bound ``b_low`` is not > 0, or y_M does not exist
        (:func:`coarse_bound`; e.g. ``bound="paper"`` with M1/beta0^kappa >= alpha_bar).
        A failing inequality (14) does not raise: it is reported (``.raise_if_failed()``).

    Examples
    --------
    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> rp.tuning.check_conditions(g, 1.5).ok, rp.tuning.check_conditions(g, 2.0).ok
    (True, False)
    """
    gains = _gains(gains)
    rbar = positive("rbar", rbar)
    delta = positive("delta", delta)
    b_low = lower_gain(b_low)
    y_m = coarse_bound(gains, choice("bound", bound, ("exact", "paper")))
    k = effective_k(gains, b_low)
    checks = [
        Check("(14a) kp*M1 > M2 + r_bar + delta", gains.kp * gains.M1, gains.M2 + rbar + delta),
        Check("(14b) M2 > r_bar + 2*k*y_M + delta", gains.M2, rbar + 2 * k * y_m + delta),
    ]
    label = "k = kd/kp" if b_low == 1.0 else f"k = kd/(b_low*kp), b_low = {b_low:g}"
    values: dict[str, object] = {"r_bar": rbar, "delta": delta, label: k}
    values[f"y_M (15), {bound}"] = y_m
    try:
        values["y_bar (16)"] = ultimate_bound(gains, rbar)
    except ValueError as err:
        values["y_bar (16)"] = f"none: {err}"
    try:
        values["|z| bound (Sec. 2.1)"] = z_bound(gains, rbar, delta, y_bound=bound, b_low=b_low)
    except ValueError as err:
        values["|z| bound (Sec. 2.1)"] = f"none: {err}"
    values["gains"] = repr(gains)
    return Report(f"Conditions (14) of Proposition 1, r_bar = {rbar:g}", checks, values)
