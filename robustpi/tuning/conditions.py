"""The design conditions (14) of Proposition 1."""

from __future__ import annotations

from typing import Any

from .._validation import choice, positive
from ..gains import RobustPIGains
from ..records import Check, Report
from .bounds import (
    DEFAULT_DELTA,
    _gains,
    _lumped,
    coarse_bound,
    effective_k,
    lower_gain,
    ultimate_bound,
    z_bound,
)

__all__ = ["check_conditions"]


def check_conditions(
    gains: RobustPIGains,
    rbar: float | None = None,
    delta: float = DEFAULT_DELTA,
    *,
    bound: str = "exact",
    b_low: Any = 1.0,
    lumped: float | None = None,
) -> Report:
    """Check the inequalities (14) of Proposition 1 and report the bounds.

    ``rbar`` is the bound on |rho| itself; a loop with an input gain passes its
    lower bound ``b_low`` or a tighter bound on |rho/b| as ``lumped``. The report
    names the quantity it used.

    Parameters
    ----------
    gains : RobustPIGains
        The controller's gains kp, kd, L, M1, M2 and its gamma (4).
    rbar : float, optional
        Bound r_bar on |rho| (required unless ``lumped`` is given).
    delta : float, default :data:`~robustpi.tuning.DEFAULT_DELTA`
        The strictness margin delta > 0.
    bound : {"exact", "paper"}
        Which coarse bound y_M to use (:func:`coarse_bound`). ``"paper"``
        raises when the printed formula does not exist.
    b_low : float, UncertainReal or StateGain, default 1
        Lower bound of the input gain b (or the gain itself, whose lower
        bound is used).
    lumped : float, optional
        A bound on |rho/b| itself, used instead of r_bar/b_low (with ``rbar``
        too, it must not exceed r_bar/b_low).

    Returns
    -------
    Report
        Two checks and the values y_M, k, y_bar (16) and the z bound.
        ``.ok`` is True when (14) holds.

    Raises
    ------
    ValueError
        If ``gains`` is not a RobustPIGains, ``rbar``, ``lumped`` or ``delta`` is not a
        positive finite number (or neither ``rbar`` nor ``lumped`` is given, or
        ``lumped`` exceeds r_bar/b_low), the lower bound ``b_low`` is not > 0, or y_M
        does not exist (:func:`coarse_bound`; e.g. ``bound="paper"`` with
        M1/beta0^kappa >= alpha_bar). A failing inequality (14) does not raise: it is
        reported (``.raise_if_failed()``).

    See Also
    --------
    design_first_order : Gains that satisfy (14).
    effective_k : The ratio k = kd/(b_low*kp).
    ultimate_bound : The y_bar of (16).

    Notes
    -----
    The inequalities (14) of [1]_::

        (14a)  kp*M1 > M2 + r_bar + delta
        (14b)  M2 > r_bar + 2*k*y_M + delta,   k = kd/kp,  y_M of (15)

    For a loop with an input gain b (plant (1) with b, (25), the chain) the
    loop reads dy/dt = b*(u + rho/b), so r_bar in (14) is the lumped bound
    r_bar/b_low on |rho/b| and k is kd/(b_low*kp) (:func:`effective_k`;
    ``docs/notes.rst``, "The second-order loop's integral ratio is kd/(b kp)").
    When a tighter bound on |rho/b| is known directly (the perturbation and b
    share parameters; the p of (25) or (31)), pass it as ``lumped``.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> rp.tuning.check_conditions(g, 1.5).ok, rp.tuning.check_conditions(g, 2.0).ok
    (True, False)

    The same physical bound |rho| <= 1.5 with an input gain b >= 0.75 uses
    r_bar/b_low = 2, and fails (14b):

    >>> rep = rp.tuning.check_conditions(g, 1.5, b_low=0.75)
    >>> rep.ok, rep["r_bar/b_low"]
    (False, 2.0)
    """
    gains = _gains(gains)
    low = lower_gain(b_low)
    r, name = _lumped(rbar, low, lumped)
    delta = positive("delta", delta)
    y_m = coarse_bound(gains, choice("bound", bound, ("exact", "paper")))
    k = effective_k(gains, low)
    checks = [
        Check(f"(14a) kp*M1 > M2 + {name} + delta", gains.kp * gains.M1, gains.M2 + r + delta),
        Check(f"(14b) M2 > {name} + 2*k*y_M + delta", gains.M2, r + 2 * k * y_m + delta),
    ]
    label = "k = kd/kp" if low == 1.0 else f"k = kd/(b_low*kp), b_low = {low:g}"
    values: dict[str, object] = {}
    if rbar is not None:
        values["r_bar"] = float(rbar)
    if low != 1.0:
        values["b_low"] = low
    if name != "r_bar":
        values[name] = r
    values |= {"delta": delta, label: k}
    values[f"y_M (15), {bound}"] = y_m
    try:
        values["y_bar (16)"] = ultimate_bound(gains, lumped=r)
    except ValueError as err:
        values["y_bar (16)"] = f"none: {err}"
    try:
        values["|z| bound (Sec. 2.1)"] = z_bound(gains, delta=delta, y_bound=bound, b_low=low,
                                                lumped=r)
    except ValueError as err:
        values["|z| bound (Sec. 2.1)"] = f"none: {err}"
    values["gains"] = repr(gains)
    title = f"Conditions (14) of Proposition 1, {name} = {r:g}"
    if name == "r_bar/b_low":
        title += f" (r_bar = {float(rbar):g}, b_low = {low:g})"
    return Report(title, checks, values)
