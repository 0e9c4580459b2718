"""Gain design for the first-order robust PI controller (Proposition 1)."""

from __future__ import annotations

from typing import Any

import numpy as np

from .._validation import positive
from ..gains import RobustPIGains
from ..nonlinearities import ARCTAN, Gamma, Sigmoid
from .bounds import DEFAULT_DELTA, _lumped, coarse_bound, lower_gain, ultimate_bound
from .conditions import check_conditions

__all__ = ["design_first_order"]


def design_first_order(
    rbar: float | None,
    ybar: float,
    *,
    alpha: Sigmoid = ARCTAN,
    beta0: float = 1.0,
    beta1: float = 1.0,
    kappa: float = 0.5,
    kp: float | None = None,
    k: float | None = None,
    margin: float = 0.1,
    delta: float = DEFAULT_DELTA,
    b_low: Any = None,
    b: Any = None,
    lumped: float | None = None,
) -> RobustPIGains:
    """Design gains that satisfy (14) and give the ultimate bound y_bar of (16).

    For the caller's gamma, L solves (16) for the requested bound; kp, kd and
    the saturation levels M1, M2 follow the rules of Notes, with the relative
    slack ``margin`` in (14).

    Parameters
    ----------
    rbar : float or None
        Bound on |rho| (> 0); None when ``lumped`` is given alone.
    ybar : float
        Requested ultimate bound y_bar of (16) (> 0).
    alpha, beta0, beta1, kappa
        The shaping function gamma of (4).
    kp : float, optional
        Proportional gain; default 2*r_bar.
    k : float, optional
        Ratio kd/kp; default r_bar/4.5.
    margin : float, default 0.1
        Relative slack on both inequalities of (14).
    delta : float
        The delta of (14).
    b_low : float, optional
        The lower bound of the input gain b (default 1), as a number; ``b``
        gives the same as the gain itself. Every loop with an input gain reads
        dy/dt = b*(u + rho/b) (plant (1) with b, (25), the chain), so the
        design is made for the lumped bound r_bar/b_low on |rho/b| (or
        ``lumped``) with the ratio k = kd/(b_low*kp) of (14b)
        (:func:`~robustpi.tuning.effective_k`): ``k`` is that effective
        ratio and kd = k*b_low*kp.
    b : float, UncertainReal or StateGain, optional
        The input gain b itself (its lower bound is used as ``b_low``). Give
        ``b`` or ``b_low``, not both; b_high does not enter the
        continuous-time design (it matters only for sampled loops,
        :mod:`robustpi.plants.input_gain`).
    lumped : float, optional
        A bound on |rho/b| itself, used instead of r_bar/b_low: the sup of
        rho/b over a box where rho and b share parameters, or the p of (25)
        and (31) (:func:`~robustpi.tuning.lumped_bound`,
        :func:`~robustpi.tuning.chain_rho`).

    Returns
    -------
    RobustPIGains
        Gains for which ``check_conditions(gains, rbar, b_low=b_low)`` passes
        and ``ultimate_bound(gains, rbar, b_low=b_low) == ybar`` (with
        ``lumped=`` in both when it was given).

    Raises
    ------
    ValueError
        For a non-positive argument, b with a non-positive lower bound, both
        ``b`` and ``b_low`` given, neither ``rbar`` nor ``lumped`` given,
        ``lumped`` above r_bar/b_low, or when no design exists (gamma bounded
        below the M1 or r_bar/kp it needs); the message names the cause.

    See Also
    --------
    check_conditions : The conditions (14) the design meets.
    ultimate_bound : The y_bar of (16) the design sets.

    Notes
    -----
    The choices, in order (equation numbers of [1]_):

    1. **gamma** is fixed by the caller (default: Example 1's
       sqrt(1 + s^2)*arctan(s), i.e. ARCTAN, beta0 = 1, beta1 = 1,
       kappa = 1/2; beta1 > 0 makes gamma unbounded, so M1 is never limited
       by sup gamma).
    2. **kp** defaults to 2*r_bar (Example 1 has kp = 3 for r_bar = 1.5).
       Then gamma(L*y_bar) = r_bar/kp = 1/2: at the bound the sigmoid still
       works near its linear part, so y_bar is set by L alone and is not
       sensitive to small errors in r_bar.
    3. **L** solves (16) exactly for the requested bound:
       kp*gamma(L*y_bar) = r_bar  =>  L = gamma^-1(r_bar/kp) / y_bar.
    4. **kd = k*kp**, with the ratio k of (8) given, by default
       k = r_bar/4.5 (1/3 at Example 1's r_bar = 1.5). k has units of 1/s:
       under a change of time scale t -> t/c the design maps onto itself
       when r_bar, kp and k scale with c (kd with c^2), so k is chosen in
       proportion to r_bar; a fixed k would make small-r_bar designs
       infeasible through the 2*k*y_M term of (14b). A larger k makes the
       integral state follow a varying perturbation faster (which is what
       keeps |S_M2[z] + rho| small, see
       :func:`~robustpi.tuning.guaranteed_bound`) but raises the M2 that
       (14b) demands through 2*k*y_M.
    5. **M2 and M1** meet (14) with a relative slack ``margin``::

           M2 = (1 + margin) * (r_bar + 2*k*y_M + delta)          (14b)
           M1 = (1 + margin) * (M2 + r_bar + delta) / kp          (14a)

       where y_M = gamma^-1(M1)/L depends on M1; the two are iterated to a
       fixed point (a contraction, since 2*k*y_M is small against r_bar).

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> import robustpi as rp
    >>> b = rp.UncertainReal(1.0, range=(0.8, 1.2))
    >>> g = rp.tuning.design_first_order(0.4, 0.005, b=b)
    >>> rp.tuning.check_conditions(g, 0.4, b_low=b).ok
    True
    >>> round(rp.tuning.ultimate_bound(g, 0.4, b_low=b), 9)
    0.005
    >>> g == rp.tuning.design_first_order(0.4, 0.005, b_low=0.8)
    True
    """
    ybar = positive("ybar", ybar)
    if b is not None:
        if b_low is not None:
            raise ValueError("give either 'b' (the input gain) or 'b_low' (its lower bound), "
                             "not both")
        b_low = lower_gain(b)
    b_low = 1.0 if b_low is None else positive("b_low", b_low)
    rbar, _ = _lumped(rbar, b_low, lumped)
    k = rbar / 4.5 if k is None else positive("k", k)
    margin = positive("margin", margin)
    delta = positive("delta", delta)
    kp = 2.0 * rbar if kp is None else positive("kp", kp)
    gamma = Gamma(alpha, beta0, beta1, kappa)
    level = rbar / kp
    if level >= gamma.sup:
        raise ValueError(
            f"infeasible: (16) needs gamma(L*y_bar) = r_bar/kp = {level:.6g} < sup gamma = "
            f"{gamma.sup:.6g}; increase kp or use beta1 > 0"
        )
    L = float(gamma.inverse(level)) / ybar

    def m1_after(m1: float) -> tuple[float, float]:
        """One pass of (14b) then (14a): the M1 and M2 that the current M1 demands."""
        y_m = float(gamma.inverse(m1)) / L if m1 > 0 else 0.0
        m2 = (1 + margin) * (rbar + 2 * k * y_m + delta)
        return (1 + margin) * (m2 + rbar + delta) / kp, m2

    # The map M1 -> m1_after(M1) is increasing, so iterating from below
    # climbs monotonically to its smallest fixed point, or diverges when
    # (14) cannot be met with this margin.
    M1, M2 = m1_after(0.0)
    for _ in range(2000):
        if M1 >= gamma.sup or M1 > 1e9 * (rbar / kp + 1):
            raise ValueError(
                f"infeasible: (14a) and (14b) cannot both hold with margin {margin:g} "
                f"(M1 grows without bound: the 2*k*y_M term of (14b) outgrows kp*M1); "
                f"reduce k = {k:g} or margin, or increase kp = {kp:g}"
                + (f" (gamma is bounded by {gamma.sup:.6g}; use beta1 > 0)"
                   if np.isfinite(gamma.sup) else "")
            )
        new, M2 = m1_after(M1)
        converged = new - M1 <= 1e-13 * M1
        M1 = new
        if converged:
            break
    else:
        raise ValueError(f"design did not converge for margin {margin:g}; reduce k or margin")
    M2 = m1_after(M1)[1]
    M1 = (1 + margin) * (M2 + rbar + delta) / kp
    gains = RobustPIGains(kp=kp, kd=k * b_low * kp, L=L, M1=M1, M2=M2, gamma=gamma)
    check_conditions(gains, delta=delta, b_low=b_low, lumped=rbar).raise_if_failed()
    achieved = ultimate_bound(gains, lumped=rbar)
    if not abs(achieved - ybar) <= 1e-9 * ybar or not coarse_bound(gains) > ybar:
        raise RuntimeError(  # an internal error, not a user input error
            f"design_first_order: y_bar = {achieved:.6g} for requested {ybar:.6g}"
        )
    return gains
