"""Bounds of Section 2 of the paper: y_M (7)/(15), y_bar (16), the z bound, (17).

**One meaning of r_bar.** Every function here takes ``rbar``, the bound on
|rho| itself (the paper's r_bar of (1)), and the lower bound ``b_low`` of
the input gain as a separate argument (default 1, the paper's plant). Every
loop of the package reads as dy/dt = b*(u + rho/b) in its own time scale, so
the conditions use the *lumped* bound on |rho/b|: r_bar/b_low, unless a
tighter bound on |rho/b| is known directly (the perturbation and b share
uncertain parameters, or the loop's lumped term is bounded as a whole, p of
(25) and (31)); then pass it as ``lumped=`` (with or without ``rbar``; with
it, ``lumped`` must not exceed r_bar/b_low). Reports name the quantity they
use: "r_bar" (b_low = 1), "r_bar/b_low" or "sup|rho/b|".

All bounds are computed from the exact inverse of gamma
(:meth:`robustpi.Gamma.inverse`), so no bracketing or plotting is needed for
Remark 1's root of g(y): y_bar = gamma^-1(r_bar/kp)/L exactly.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .._validation import choice, count, finite, positive
from ..gains import RobustPIGains
from ..nonlinearities import sat
from ..plants.input_gain import StateGain, gain_bounds
from ..records import Check, Report
from ..uncertainty import UncertainReal

__all__ = [
    "DEFAULT_DELTA",
    "effective_k",
    "lower_gain",
    "g_function",
    "coarse_bound",
    "ultimate_bound",
    "z_bound",
    "guaranteed_bound",
    "check_vanishing",
]

_MAX_GRID_POINTS = 10**6
"""Size budget of :func:`check_vanishing`'s grid (about ten float arrays of this size)."""

DEFAULT_DELTA = 1e-3
"""Default strictness margin delta of (14) and of the z bound.

The paper only asks delta > 0; 1e-3 is small against the gains of both
examples (their tightest margin, (14b) of Example 1 at r_bar = 2, is -0.03)
yet keeps every inequality strict.
"""


def _lumped(rbar: Any, b_low: Any = 1.0, lumped: Any = None) -> tuple[float, str]:
    """The bound on |rho/b| that the conditions use, and its name in reports.

    ``rbar`` bounds |rho| (b_low separately); ``lumped`` bounds |rho/b| itself.

    Raises
    ------
    ValueError
        Naming ``rbar``, ``b_low`` or ``lumped``: neither given, a value not
        positive, or ``lumped`` above r_bar/b_low (sup|rho/b| <= sup|rho|/inf b).

    Examples
    --------
    >>> _lumped(17.625, 37.5), _lumped(None, 37.5, 0.3133)
    ((0.47, 'r_bar/b_low'), (0.3133, 'sup|rho/b|'))
    """
    low = lower_gain(b_low)
    if lumped is None:
        if rbar is None:
            raise ValueError("give 'rbar' (the bound on |rho|, with b_low) or 'lumped' "
                             "(a bound on |rho/b|)")
        value = positive("rbar", rbar) / low
        return value, ("r_bar" if low == 1.0 else "r_bar/b_low")
    value = positive("lumped", lumped)
    if rbar is not None:
        ratio = positive("rbar", rbar) / low
        if value > ratio * (1 + 1e-12):
            raise ValueError(
                f"parameter 'lumped' = {value:.6g} exceeds r_bar/b_low = {ratio:.6g} by "
                f"{value - ratio:.4g}: a bound on |rho/b| is never above sup|rho|/b_low"
            )
    return value, "sup|rho/b|"


def _gains(gains: Any) -> RobustPIGains:
    if not isinstance(gains, RobustPIGains):
        raise ValueError(f"parameter 'gains' must be a RobustPIGains, got {gains!r}")
    return gains


def lower_gain(b_low: Any) -> float:
    """b_low as a float: a number (> 0), or the lower bound of an UncertainReal or StateGain.

    Raises
    ------
    ValueError
        Naming ``b_low`` if the lower bound is not > 0.

    Examples
    --------
    >>> from robustpi import UncertainReal
    >>> lower_gain(UncertainReal(1.0, range=(0.8, 1.2))), lower_gain(0.6)
    (0.8, 0.6)
    """
    if isinstance(b_low, (UncertainReal, StateGain)):
        return gain_bounds(b_low, "b_low")[0]
    return positive("b_low", b_low)


def effective_k(gains: RobustPIGains, b_low: Any = 1.0) -> float:
    """The ratio k of (8) and (14): kd/kp for plant (1) with b = 1, kd/(b_low*kp) otherwise.

    ``b_low`` may be a number or the UncertainReal/StateGain itself.

    Parameters
    ----------
    gains : RobustPIGains
        The controller's gains kp, kd, L, M1, M2 and its gamma (4).
    b_low : float, UncertainReal or StateGain, default 1
        Lower bound of the input gain b (> 0), or the gain itself (its lower bound is used).

    Returns
    -------
    float
        k = kd/(b_low*kp).

    Raises
    ------
    ValueError
        If ``gains`` is not a RobustPIGains, or the lower bound ``b_low`` is not > 0.

    Notes
    -----
    In every loop with an input gain b (plant (1) with b, (25) of [1]_, the
    chain) the sigma equation carries the factor b and the z equation does
    not, so in the time scale b*rho_l the integral gain is kd/b; the worst
    case over 0 < b_low <= b is k/b_low (:mod:`robustpi.plants.input_gain`;
    ``docs/notes.rst``, "The second-order loop's integral ratio is kd/(b kp)").

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> round(effective_k(g, rp.UncertainReal(1, range=(0.8, 1.2))), 6)
    0.416667
    """
    return _gains(gains).k / lower_gain(b_low)


def g_function(gains: RobustPIGains, rbar: float | None = None, *, b_low: Any = 1.0,
               lumped: float | None = None) -> Callable[[Any], np.ndarray]:
    """g(y) = kp*gamma(L*|y|) - r_bar of (12)/(16), vectorised (Remark 1).

    With an input gain, r_bar is the lumped bound r_bar/b_low (module docstring).

    Parameters
    ----------
    gains : RobustPIGains
        The controller's gains kp, kd, L, M1, M2 and its gamma (4).
    rbar : float
        Bound r_bar on |rho| (> 0).
    b_low : float, UncertainReal or StateGain, default 1
        Lower bound of the input gain b (or the gain itself).
    lumped : float, optional
        A bound on |rho/b| itself, used instead of r_bar/b_low.

    Returns
    -------
    callable
        g(y) for a number or an array y; its positive root is y_bar of (16)
        (:func:`ultimate_bound`).

    Raises
    ------
    ValueError
        If ``gains`` is not a RobustPIGains, ``rbar``, ``b_low`` or ``lumped`` is not a
        positive finite number, neither ``rbar`` nor ``lumped`` is given, or ``lumped``
        exceeds r_bar/b_low.

    Notes
    -----
    The function of (12)/(16) and Remark 1 of [1]_, whose single positive root
    is the ultimate bound y_bar (:func:`ultimate_bound`).

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> g_of = rp.tuning.g_function(g, 1.5)
    >>> abs(float(g_of(rp.tuning.ultimate_bound(g, 1.5)))) < 1e-12
    True
    """
    gains = _gains(gains)
    r, _ = _lumped(rbar, b_low, lumped)
    return lambda y: gains.kp * gains.gamma(gains.L * np.abs(np.asarray(y, dtype=float))) - r


def coarse_bound(gains: RobustPIGains, method: str = "exact") -> float:
    """Coarse ultimate bound y_M of (7)/(15) (sigma_M of (27)).

    Parameters
    ----------
    gains : RobustPIGains
        The controller's gains kp, kd, L, M1, M2 and its gamma (4).
    method : {"exact", "paper"}
        ``"paper"`` is the printed formula y_M = alpha^-1(M1/beta0^kappa)/L,
        which exists only when M1/beta0^kappa < alpha_bar. ``"exact"`` is
        gamma^-1(M1)/L, the smallest y with gamma(L*y) = M1, which is what
        (6) actually implies (gamma(s) >= alpha(s)*beta0^kappa, so the exact
        bound is never larger; paper note 4).

    Returns
    -------
    float
        y_M > 0: once |y| <= y_M, S_M1[gamma(L*y)] is in its linear region.

    Raises
    ------
    ValueError
        If ``gains`` is not a RobustPIGains or ``method`` is neither "exact" nor
        "paper"; for ``"paper"`` when alpha^-1(M1/beta0^kappa) does not exist; for
        ``"exact"`` when gamma is bounded below M1.

    Notes
    -----
    The printed formula (7)/(15) of [1]_, y_M = (1/L)*alpha^-1(M1/beta0^kappa),
    exists only when M1/beta0^kappa < alpha_bar (paper note 4); the exact
    coarse bound gamma^-1(M1)/L exists whenever gamma is unbounded or M1 is
    below its supremum.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    Example 1 (alpha = arctan, M1 = 3 > pi/2): only the exact bound exists.

    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> round(rp.tuning.coarse_bound(g), 6)
    0.047216
    >>> rp.tuning.coarse_bound(g, "paper")
    Traceback (most recent call last):
    ...
    ValueError: the paper's y_M = alpha^-1(M1/beta0^kappa)/L of (15) does not exist: ...
    """
    gains = _gains(gains)
    method = choice("method", method, ("exact", "paper"))
    gam = gains.gamma
    if method == "paper":
        arg = gains.M1 / gam.beta0**gam.kappa
        if arg >= gam.alpha.sup:
            raise ValueError(
                f"the paper's y_M = alpha^-1(M1/beta0^kappa)/L of (15) does not exist: "
                f"M1/beta0^kappa = {arg:.6g} >= alpha_bar = {gam.alpha.sup:.6g} "
                f"(sup of {gam.alpha.name}); use method='exact' (gamma^-1(M1)/L)"
            )
        return float(gam.alpha.inverse(arg) / gains.L)
    if gains.M1 >= gam.sup:
        raise ValueError(
            f"gamma^-1(M1) does not exist: M1 = {gains.M1:.6g} >= sup gamma = "
            f"{gam.sup:.6g}, so S_M1[gamma] never saturates"
        )
    return float(gam.inverse(gains.M1) / gains.L)


def ultimate_bound(gains: RobustPIGains, rbar: float | None = None, *, b_low: Any = 1.0,
                   lumped: float | None = None) -> float:
    """y_bar, the single positive root of g(y) = kp*gamma(L*|y|) - r_bar, (16).

    With an input gain, r_bar is the lumped r_bar/b_low (or ``lumped``).

    Parameters
    ----------
    gains : RobustPIGains
        The controller's gains kp, kd, L, M1, M2 and its gamma (4).
    rbar : float
        Bound r_bar on |rho| (> 0).
    b_low : float, UncertainReal or StateGain, default 1
        Lower bound of the input gain b (or the gain itself).
    lumped : float, optional
        A bound on |rho/b| itself (shared parameters, p of (25) or (31)),
        used instead of r_bar/b_low.

    Returns
    -------
    float
        y_bar > 0.

    Raises
    ------
    ValueError
        If ``gains`` is not a RobustPIGains, ``rbar``, ``b_low`` or ``lumped`` is not
        positive (or neither is given, or ``lumped`` exceeds r_bar/b_low), or
        kp*M1 <= r_bar (the saturated controller cannot dominate r_bar, so
        g has no root inside the linear region of S_M1).

    Notes
    -----
    Remark 1 of [1]_ finds the root by plotting g; here it is computed exactly
    as gamma^-1(r_bar/kp)/L (:meth:`robustpi.Gamma.inverse`). The bound is
    reached when the integral state cancels the perturbation, which holds for
    constant or slowly varying rho; :func:`guaranteed_bound` holds for every
    abs(rho) <= r_bar.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> round(rp.tuning.ultimate_bound(g, 1.5), 6)
    0.009666
    >>> rp.tuning.ultimate_bound(g, 1.5, b_low=0.5) == rp.tuning.ultimate_bound(g, 3.0)
    True
    """
    gains = _gains(gains)
    r, name = _lumped(rbar, b_low, lumped)
    if gains.kp * gains.M1 <= r:
        raise ValueError(
            f"(16) has no root in the linear region of S_M1: kp*M1 = "
            f"{gains.kp * gains.M1:.6g} <= {name} = {r:.6g}"
        )
    return float(gains.gamma.inverse(r / gains.kp) / gains.L)


def z_bound(
    gains: RobustPIGains,
    rbar: float | None = None,
    delta: float = DEFAULT_DELTA,
    method: str = "derived",
    y_bound: str = "exact",
    *,
    b_low: Any = 1.0,
    lumped: float | None = None,
) -> float:
    """Ultimate bound on the integral state z (Sec. 2.1).

    ``method="derived"`` is the bound the paper's argument gives,
    ``method="paper"`` the printed one, which drops a term (Notes).

    Parameters
    ----------
    gains : RobustPIGains
        The controller's gains kp, kd, L, M1, M2 and its gamma (4).
    rbar : float
        Bound on |rho| (> 0).
    delta : float
        The margin delta > 0.
    method : {"derived", "paper"}
        The derived bound above, or the paper's printed one.
    y_bound : {"exact", "paper"}
        Which y_M to use (see :func:`coarse_bound`).
    b_low : float, UncertainReal or StateGain, default 1
        Lower bound of the input gain b. In every loop with b (plant (1) with
        b, (25), the chain) dsigma/dt = b*(...) and dz/dt = -kd*(...), so in
        the time scale b the integral gain is kd/b and k becomes kd/(b*kp);
        the worst case is k/b_low.
    lumped : float, optional
        A bound on |rho/b| itself, used instead of r_bar/b_low.

    Returns
    -------
    float
        The bound on |z| after finite time.

    Raises
    ------
    ValueError
        If M2 <= r_bar: the argument needs S_M2 to dominate rho, and z then
        has no ultimate bound (it drifts for a constant rho = r_bar); also if
        ``gains`` is not a RobustPIGains, ``rbar``, ``delta`` or ``b_low`` is not
        positive, ``method`` or ``y_bound`` is unknown (each named), or y_M does not
        exist (:func:`coarse_bound`).

    See Also
    --------
    guaranteed_bound : The bound on abs(y) that uses this one.

    Notes
    -----
    With w = y - z/k, (8) of [1]_ gives dw/dt = S_M2[k(y - w)] + rho, and once
    |y| <= y_M, dV_w/dt < 0 for |w| > y_M + r_bar/k + delta (needs
    M2 > r_bar). Then |z| = k|y - w| <= k(|y| + |w|), so::

        |z| <= r_bar + 2*k*y_M + k*delta            (method="derived")

    The paper prints |z| <= r_bar + k*y_M + delta (``method="paper"``): its
    last step drops one k*y_M (``docs/notes.rst``, "The z bound of Sec. 2.1
    drops a term"). The derived bound is the one that (14b),
    M2 > r_bar + 2*k*y_M + delta, is built to keep inside the linear region
    of S_M2, and it is the one the tests check against simulation. With an
    input gain, r_bar is the lumped r_bar/b_low (or ``lumped``) and k is
    kd/(b_low*kp).

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> round(rp.tuning.z_bound(g, 1.5), 4)
    1.5318
    """
    gains = _gains(gains)
    rbar, name = _lumped(rbar, b_low, lumped)
    delta = positive("delta", delta)
    method = choice("method", method, ("derived", "paper"))
    y_bound = choice("y_bound", y_bound, ("exact", "paper"))
    k = effective_k(gains, b_low)
    if gains.M2 <= rbar:
        raise ValueError(
            f"z has no ultimate bound: M2 = {gains.M2:.6g} must exceed {name} = {rbar:.6g} "
            f"(by {rbar - gains.M2:.4g} it does not)"
        )
    y_m = coarse_bound(gains, y_bound)
    if method == "derived":
        return rbar + 2 * k * y_m + k * delta
    return rbar + k * y_m + delta


def guaranteed_bound(
    gains: RobustPIGains, rbar: float | None = None, delta: float = DEFAULT_DELTA, *,
    b_low: Any = 1.0, lumped: float | None = None,
) -> float:
    """An ultimate bound on |y| that holds for every |rho| <= r_bar.

    Unlike the y_bar of (16), which needs the integral state to cancel the
    perturbation, this bound holds for every bounded time-varying rho (Notes).

    Parameters
    ----------
    gains : RobustPIGains
        The controller's gains kp, kd, L, M1, M2 and its gamma (4).
    rbar : float
        Bound r_bar on |rho| (> 0).
    delta : float, default :data:`~robustpi.tuning.DEFAULT_DELTA`
        The margin delta > 0 of the z bound.
    b_low : float, UncertainReal or StateGain, default 1
        Lower bound of the input gain b (see :func:`z_bound`).
    lumped : float, optional
        A bound on |rho/b| itself, used instead of r_bar/b_low.

    Returns
    -------
    float
        The bound on |y|.

    Raises
    ------
    ValueError
        If min(z_b, M2) + r_bar >= kp*M1, i.e. (14a) fails; also for an invalid
        ``gains``, ``rbar``, ``delta``, ``b_low`` or ``lumped``.

    See Also
    --------
    ultimate_bound : The y_bar of (16), for constant or slowly varying rho.
    z_bound : The bound on the integral state used here.

    Notes
    -----
    The paper's y_bar of (16) of [1]_ is reached when the integral state
    cancels the perturbation, |S_M2[z] + rho| <= r_bar, which holds for
    constant rho (P1) and for rho that changes slowly against the integral
    rate k. For an arbitrary bounded rho it does not: while rho = -r_bar the
    integral state settles at z = +r_bar; when rho jumps to +r_bar the sum
    S_M2[z] + rho is 2*r_bar, and y leaves the y_bar band until z catches up
    (see the test ``test_y_bar_is_not_guaranteed_for_switching_rho`` and
    ``docs/notes.rst``, "Proposition 1's y_bar is not guaranteed"). What does
    hold, with z bounded as in :func:`z_bound` (z_b) and the controller
    dominating kp*S_M1[gamma(L*|y|)] > |S_M2[z] + rho| outside the bound, is::

        |y| <= gamma^-1(min(z_b, M2) + r_bar) / kp) / L

    (z_b = M2 when M2 <= r_bar, where z has no bound of its own; with an input
    gain r_bar is the lumped r_bar/b_low and ``b_low`` enters k as in
    :func:`z_bound`).

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> round(rp.tuning.guaranteed_bound(g, 1.5), 5)
    0.0184
    """
    gains = _gains(gains)
    rbar, name = _lumped(rbar, b_low, lumped)
    # |S_M2[z]| <= M2 always; the z bound sharpens it when it exists (M2 > r_bar)
    z_b = gains.M2 if gains.M2 <= rbar else min(
        z_bound(gains, delta=delta, b_low=b_low, lumped=rbar), gains.M2)
    level = (z_b + rbar) / gains.kp
    if level >= gains.M1:
        raise ValueError(
            f"no guaranteed bound: kp*M1 = {gains.kp * gains.M1:.6g} must exceed "
            f"min(z bound, M2) + {name} = {z_b + rbar:.6g} ((14a) fails)"
        )
    return float(gains.gamma.inverse(level) / gains.L)


def check_vanishing(
    gains: RobustPIGains,
    rho_b: Callable[[np.ndarray], Any],
    y_range: tuple[float, float] | float,
    *,
    rbar_b: float | None = None,
    delta: float = DEFAULT_DELTA,
    npoints: int = 20001,
) -> Report:
    """Check (17) of P2: kp*|S_M1[gamma(L*|y|)]| > rho_b(y) for y != 0.

    Evaluates the inequality on a grid of ``y_range`` and reports the worst ratio
    and where it occurs; with ``rbar_b``, P2's second requirement as well.

    Parameters
    ----------
    gains : RobustPIGains
        The controller's gains kp, kd, L, M1, M2 and its gamma (4).
    rho_b : callable
        The vanishing bound rho_b(y) of P2, rho_b(0) = 0, called with an array of y.
    y_range : float or (float, float)
        The interval of y to check: Y > 0 for (-Y, Y), or (low, high) with
        low <= 0 <= high, low < high (an interval around the equilibrium y = 0,
        the neighbourhood P2 is about).
    rbar_b : float, optional
        A bound on rho_b over the range (> 0); when given, P2's second inequality is checked.
    delta : float, default :data:`~robustpi.tuning.DEFAULT_DELTA`
        The margin delta > 0 of that inequality.
    npoints : int, default 20001
        Number of grid points, 4 to 10**6 (a size budget).

    Returns
    -------
    Report
        ``.ok`` when (17) holds on the whole grid (and P2's second inequality, if checked).

    Raises
    ------
    ValueError
        If ``gains`` is not a RobustPIGains, ``rho_b`` is not callable, ``delta`` or
        ``rbar_b`` is not positive, ``npoints`` is not an integer from 4 to
        10**6 (a size budget), or ``y_range`` is not Y > 0 or a finite pair with
        low <= 0 <= high, low < high.

    Notes
    -----
    The grid has ``npoints`` points of ``y_range`` (symmetric ``(-Y, Y)`` if a
    single number), geometrically refined near 0 where both sides vanish; the
    ratio reported is rho_b(y) / (kp*S_M1[gamma(L*|y|)]). When ``rbar_b`` (a
    bound on rho_b) is given, P2's second requirement
    kp*M1 > M2 + rbar_b + delta is checked as well (the printed
    "M1 > M2 + r_b + delta" of [1]_ lacks the kp that (14a) has).

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> rep = rp.tuning.check_vanishing(g, lambda y: 0.5 * np.abs(np.sin(y)), 1.0, rbar_b=0.5)
    >>> rep.ok
    True
    """
    gains = _gains(gains)
    if not callable(rho_b):
        raise ValueError(f"parameter 'rho_b' must be callable rho_b(y), got {rho_b!r}")
    delta = positive("delta", delta)
    npoints = count("npoints", npoints, minimum=4, maximum=_MAX_GRID_POINTS)
    if np.ndim(y_range) == 0:
        hi = positive("y_range", y_range)
        lo = -hi
    else:
        if np.shape(y_range) != (2,):
            raise ValueError(f"parameter 'y_range' must be Y or (low, high), got {y_range!r}")
        lo, hi = (finite(f"y_range[{i}]", v) for i, v in enumerate(y_range))
        if not lo <= 0.0 <= hi or lo == hi:
            raise ValueError(
                f"parameter 'y_range' must be (low, high) with low <= 0 <= high and low < high "
                f"(P2 is about the y near the equilibrium y = 0), got {y_range!r}"
            )
    span = max(abs(lo), abs(hi))
    # geometric grid near zero plus a uniform grid, both sides of 0
    mags = np.unique(
        np.concatenate([np.geomspace(span * 1e-9, span, npoints // 2),
                        np.linspace(0, span, npoints // 2)[1:]])
    )
    y = np.concatenate([-mags[::-1], mags])
    y = y[(y >= lo) & (y <= hi)]
    control = gains.kp * np.abs(sat(gains.gamma(gains.L * np.abs(y)), gains.M1))
    pert = np.abs(np.broadcast_to(np.asarray(rho_b(y), dtype=float), y.shape))
    ratio = pert / control
    worst = int(np.argmax(ratio))
    checks = [
        Check(
            f"(17) max rho_b(y)/(kp*S_M1[gamma(L|y|)]) on [{lo:g}, {hi:g}]",
            float(ratio[worst]),
            1.0,
            "<",
        )
    ]
    if rbar_b is not None:
        rbar_b = positive("rbar_b", rbar_b)
        checks.append(
            Check("P2: kp*M1 > M2 + rbar_b + delta", gains.kp * gains.M1, gains.M2 + rbar_b + delta)
        )
    return Report(
        "Vanishing perturbation condition (17), property P2",
        checks,
        {"worst y": float(y[worst]), "grid points": int(y.size)},
        ["(17) is checked on a grid; it is a necessary check, not a proof between grid points."],
    )
