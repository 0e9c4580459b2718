"""The lumping (31) for the chain of any order: rho_l, p and r_bar, and a full design.

Along the chain (:func:`robustpi.plants.chain`), with sigma = x_n + lam.q and
K_lam x = lam_1 x_2 + ... + lam_(n-1) x_n::

    sigma' = b u + K_lam x + sum_(i<n) lam_i (f_i + d_i) + f_n + d_n

(for n = 4 with f_2 = f, d_2 = d1, d_4 = d2 this is paper note 6's
corrected sigma' = u + d2 + lam1 x2 + lam2 (x3 + f + d1) + lam3 x4). The
controller :func:`robustpi.controllers.chain_pi` sends u = ff + rho_l u_PI:

* ``form="cancel"``: ff = -K_lam x, so sigma' = b rho_l (u_PI + p) with
  p = ((1 - b) K_lam x + sum_(i<n) lam_i (f_i + d_i) + f_n + d_n)/(b rho_l);
* ``form="printed"``: no ff, p = (K_lam x + sum_(i<n) lam_i (f_i + d_i) +
  f_n + d_n)/(b rho_l).

With |f_i| <= kappa_i ||x||, |d_i| <= d_bar_i, |K_lam x| <= ||lam|| ||x||, the
numerator is at most D + K1 ||x||::

    D  = d_bar_n + sum_(i<n) lam_i d_bar_i
    K1 = kappa_n + sum_(i<n) lam_i kappa_i + c_b ||lam||,
    c_b = max |1 - b| over [b_low, b_high]  (cancel),   c_b = 1  (printed),

and rho_l(x) = rho0 + rho1 ||x|| with rho0 = D/r_bar, rho1 = K1/r_bar
bounds the perturbation of the time-scaled loop sigma' = rho_l (b u_PI + rho),
|rho| = |numerator|/rho_l <= r_bar: the r_bar of the package's one
convention (:mod:`robustpi.tuning.bounds`). The lumped term p = rho/b is then
bounded by r_bar/b_low for every admissible b, the r_bar of (14) (the
paper's 1/k; by default r_bar = 0.5*b_low, so that r_bar/b_low = 0.5), with
k = kd/(b_low kp) in (14b) (:func:`~robustpi.tuning.effective_k`). This is
how b_low enters the general chain; b_high enters only through c_b (and, for
sampled or implicit loops, by the rule of :mod:`robustpi.plants.input_gain`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validation import (
    callback,
    chain_level,
    choice,
    finite,
    mapping,
    nonnegative,
    positive,
    real_array,
)
from ..controllers._chain_pi import CHAIN_FORMS
from ..gains import RobustPIGains
from ..hurwitz import hurwitz_check
from ..plants.input_gain import gain_bounds
from ..records import Report
from .bounds import guaranteed_bound, ultimate_bound
from .conditions import check_conditions
from .design import design_first_order
from .lyapunov import design_lambdas, lyapunov_check, reduced_ultimate_bound

__all__ = [
    "ChainRho",
    "CascadeRho",
    "chain_rho",
    "cascade_rho",
    "level_bounds",
    "ChainDesign",
    "design_chain",
]


@dataclass(frozen=True)
class ChainRho:
    """rho_l(x) = rho0 + rho1*||x|| and the lumped bound r_bar of (31).

    Calling the object evaluates rho_l on x of shape (n,) or (n, N).

    Parameters
    ----------
    rho0 : float
        rho_l(0) = D/r_bar > 0, D = d_bar_n + sum_(i<n) lam_i d_bar_i.
    rho1 : float
        Growth rate of rho_l, K1/r_bar (>= 0).
    rbar : float
        The bound r_bar on the perturbation |numerator|/rho_l that this rho_l
        guarantees; with ``b_low`` the r_bar to use in (14).
    form : {"cancel", "printed"}, default "cancel"
        The controller form of :func:`robustpi.controllers.chain_pi` it was built for.
    b_low : float, default 1
        Lower bound of the input gain b; pass it to (14) as ``b_low``.

    Raises
    ------
    ValueError
        Naming the field, unless ``rho0``, ``rbar`` and ``b_low`` are finite and
        > 0, ``rho1`` is finite and >= 0 and ``form`` is "cancel" or "printed"
        (a string, a bool or None is refused, not converted).
    dataclasses.FrozenInstanceError
        On assignment to a field (the record is frozen). :func:`chain_rho` and
        :func:`cascade_rho` compute the fields from the plant's bounds.

    Notes
    -----
    With this rho_l, the perturbation of the time-scaled loop is bounded by
    r_bar, |numerator|/rho_l <= r_bar, and the lumped p = rho/b of (31) of
    [1]_ by :attr:`lumped` = r_bar/b_low for every admissible input gain
    b >= b_low, so the conditions (14) are checked with this r_bar and
    ``b_low`` (:func:`robustpi.tuning.check_conditions`).

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> import numpy as np
    >>> from robustpi.tuning import ChainRho
    >>> rho = ChainRho(rho0=1.0, rho1=0.5, rbar=0.4, b_low=0.8)
    >>> rho(np.array([3.0, 4.0])), rho.lumped
    (np.float64(3.5), 0.5)
    >>> rho(np.array([[3.0, 0.0], [4.0, 0.0]]))
    array([3.5, 1. ])
    """

    rho0: float
    rho1: float
    rbar: float
    form: str = "cancel"
    b_low: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "rho0", positive("rho0", self.rho0))
        object.__setattr__(self, "rho1", nonnegative("rho1", self.rho1))
        object.__setattr__(self, "rbar", positive("rbar", self.rbar))
        object.__setattr__(self, "form", choice("form", self.form, CHAIN_FORMS))
        object.__setattr__(self, "b_low", positive("b_low", self.b_low))

    @property
    def lumped(self) -> float:
        """r_bar/b_low, the bound on the lumped p of (31): the r_bar of (14)."""
        return self.rbar / self.b_low

    def __call__(self, x: Any) -> np.ndarray:
        """rho_l(x) = rho0 + rho1*||x||, along axis 0."""
        x = np.asarray(x, dtype=float)
        return self.rho0 + self.rho1 * np.sqrt(np.sum(x * x, axis=0))


class CascadeRho(ChainRho):
    """The :class:`ChainRho` of the fourth-order cascade (30) (:func:`cascade_rho`).

    rho_l(x) = rho0 + rho1*||x|| of (31)-(32), with the corrected sums of paper note 6.

    Parameters
    ----------
    rho0 : float
        rho_l(0) = D/r_bar > 0, D = d_bar_n + sum_(i<n) lam_i d_bar_i.
    rho1 : float
        Growth rate of rho_l, K1/r_bar (>= 0).
    rbar : float
        The bound r_bar on the perturbation |numerator|/rho_l that this rho_l
        guarantees; with ``b_low`` the r_bar to use in (14).
    form : {"cancel", "printed"}, default "cancel"
        The controller form of :func:`robustpi.controllers.chain_pi` it was built for.
    b_low : float, default 1
        Lower bound of the input gain b; pass it to (14) as ``b_low``.

    Raises
    ------
    ValueError
        Naming the field, unless ``rho0``, ``rbar`` and ``b_low`` are finite and
        > 0, ``rho1`` is finite and >= 0 and ``form`` is "cancel" or "printed"
        (a string, a bool or None is refused, not converted).
    dataclasses.FrozenInstanceError
        On assignment to a field (the record is frozen). :func:`chain_rho` and
        :func:`cascade_rho` compute the fields from the plant's bounds.

    Examples
    --------
    >>> from robustpi.tuning import CascadeRho, cascade_rho
    >>> rho = cascade_rho([1.0, 3.0, 3.0], 0.02, 0.02, 0.5)
    >>> isinstance(rho, CascadeRho), round(float(rho([0.0, 0.0, 0.0, 0.0])), 6)
    (True, 1.12)
    """


def level_bounds(name: str, value: Any, n: int) -> np.ndarray:
    """Per-level bounds (1..n) from a mapping {level: bound}, a length-n sequence or None.

    Raises
    ------
    ValueError
        Naming ``name`` for a negative or non-finite bound, a level outside
        1..n, or a sequence of the wrong length.

    Examples
    --------
    >>> level_bounds("kappa", {2: 0.02}, 4)
    array([0.  , 0.02, 0.  , 0.  ])
    """
    out = np.zeros(n)
    if value is None:
        return out
    if isinstance(value, dict):
        for level, bound in value.items():
            out[chain_level(name, level, n) - 1] = nonnegative(f"{name}[{level}]", bound)
        return out
    arr = real_array(name, value)
    if arr.shape != (n,):
        raise ValueError(
            f"parameter '{name}' must give one bound per level 1..{n} (or a mapping "
            f"{{level: bound}}), got shape {arr.shape}"
        )
    if np.any(arr < 0):
        raise ValueError(f"parameter '{name}' must be nonnegative, got {arr}")
    return arr.astype(float)


def chain_rho(
    lams: Any,
    kappa: Any,
    d_bar: Any,
    *,
    b: Any = 1.0,
    rbar: float | None = None,
    form: str = "cancel",
    rho0_min: float = 0.0,
) -> ChainRho:
    """The gain rho_l(x) of (31) for the chain of order n = len(lams) + 1, and its r_bar.

    See the module docstring for the derivation: rho0 = D/r_bar,
    rho1 = K1/r_bar, and |p| <= r_bar/b_low.

    Parameters
    ----------
    lams : array_like (n - 1,)
        Hurwitz slopes of sigma.
    kappa, d_bar : mapping {level: bound} or array_like (n,)
        Growth bounds kappa_i of f_i and bounds d_bar_i of d_i at every level
        1..n (level n is the matched one); missing levels are 0.
    b : float, UncertainReal or StateGain, default 1
        The plant's input gain; its bounds (b_low, b_high) enter as the module docstring derives.
        ``form="cancel"`` with b != 1 needs a finite b_high.
    rbar : float, optional
        The bound r_bar on |numerator|/rho_l (the perturbation of the
        time-scaled loop); default 0.5*b_low, so that the lumped bound
        r_bar/b_low of (14) is 0.5 (the paper's 1/k, k > 1).
    form : {"cancel", "printed"}
        That of :func:`robustpi.controllers.chain_pi`.
    rho0_min : float, default 0
        Lower limit on rho0 = rho_l(0); needed when every d_bar_i is 0.

    Returns
    -------
    ChainRho

    Raises
    ------
    ValueError
        If lams is not Hurwitz, a bound has the wrong length or sign, b has a
        non-positive lower bound (or no upper bound where one is needed), or
        rho_l(0) would be 0.

    Examples
    --------
    >>> rho = chain_rho([1.0, 3.0, 3.0], {2: 0.02}, {2: 0.02, 4: 0.5}, rbar=0.5)
    >>> round(rho.rho0, 6), round(rho.rho1, 6)
    (1.12, 0.12)
    >>> import robustpi as rp
    >>> rho_b = chain_rho([1.0, 3.0, 3.0], {2: 0.02}, {2: 0.02, 4: 0.5},
    ...                   b=rp.UncertainReal(1.0, range=(0.8, 1.2)))
    >>> rho_b.rbar, rho_b.lumped
    (0.4, 0.5)
    """
    lam = hurwitz_check(lams, "lams")
    n = lam.size + 1
    kap = level_bounds("kappa", kappa, n)
    dis = level_bounds("d_bar", d_bar, n)
    rho0_min = nonnegative("rho0_min", rho0_min)
    if form not in CHAIN_FORMS:
        raise ValueError(f"parameter 'form' must be one of {CHAIN_FORMS}, got {form!r}")
    b_low, b_high = gain_bounds(b)
    rbar = 0.5 * b_low if rbar is None else positive("rbar", rbar)
    if form == "printed":
        c_b = 1.0
    else:
        c_b = max(abs(1.0 - b_low), abs(1.0 - b_high))
        if not np.isfinite(c_b):
            raise ValueError(
                "parameter 'b' needs a finite upper bound for form='cancel': the residual "
                "(1 - b)*K_lam x of the cancellation grows with b_high"
            )
    # sums in the order of (31) for n = 4: d2_bar + lam2*d1_bar, lam2*kappa
    D = dis[n - 1]
    for i in range(n - 1):
        D = D + lam[i] * dis[i]
    K1 = kap[n - 1]
    for i in range(n - 1):
        K1 = K1 + lam[i] * kap[i]
    scale = rbar
    rho0 = max(D / scale, rho0_min)
    if rho0 <= 0:
        raise ValueError(
            "rho_l(0) = (d_bar_n + sum lam_i d_bar_i)/r_bar = 0: give rho0_min > 0 so "
            "that rho_l stays positive"
        )
    rho1 = K1 / scale + c_b * float(np.linalg.norm(lam)) / scale
    cls = CascadeRho if n == 4 else ChainRho
    return cls(finite("rho0", rho0), finite("rho1", rho1), rbar, form, b_low)


def cascade_rho(
    lams: Any,
    kappa: float,
    d1_bar: float,
    d2_bar: float,
    *,
    rbar: float = 0.5,
    form: str = "cancel",
    rho0_min: float = 0.0,
) -> CascadeRho:
    """The gain rho_l(x) of (31)-(32) for plant (30), and its r_bar.

    The n = 4 case of :func:`chain_rho` with kappa_2 = kappa, d_bar_2 =
    d1_bar, d_bar_4 = d2_bar and b = 1; ``form`` says whether the controller
    cancels the known term K_lam x (Notes).

    Parameters
    ----------
    lams : array_like (3,)
        The slopes lam1, lam2, lam3 of sigma = x4 + lam1*x1 + lam2*x2 + lam3*x3
        (Sec. 3.2); A_lam of (34) must be Hurwitz.
    kappa, d1_bar, d2_bar : float
        Bounds of (30), >= 0.
    rbar : float, default 0.5
        The r_bar to use in (14) (the paper's 1/k, k > 1).
    form : {"cancel", "printed"}
        With or without the cancellation of K_lam x (see Notes).
    rho0_min : float, default 0
        Lower limit on rho0 = rho_l(0); needed when d1_bar = d2_bar = 0.

    Returns
    -------
    CascadeRho

    Raises
    ------
    ValueError
        If rho_l(0) would be 0 (the time scaling of (31) degenerates at the
        origin), or a parameter is invalid.

    Notes
    -----
    From (30) of [1]_, sigma_dot = u + d2 + lam1 x2 + lam2 (x3 + f + d1) + lam3 x4
    (paper note 6). Write K_lam x = lam1 x2 + lam2 x3 + lam3 x4.

    ``form="cancel"``: the controller adds -K_lam x, so
    sigma_dot = u' + lam2 f + lam2 d1 + d2 with
    |lam2 f + lam2 d1 + d2| <= (d2_bar + lam2 d1_bar) + lam2 kappa ||x||.
    Choosing::

        rho_l(x) = (d2_bar + lam2*d1_bar + lam2*kappa*||x||) / r_bar

    gives sigma_dot = rho_l (u'/rho_l + p) with |p| <= r_bar: the paper's
    rho_l = k(...), r_bar = 1/k with k = 1/r_bar, corrected (d0 = d2 +
    lam2 d1 and lam2*kappa; the printed "d1_bar + lam2 d2_bar" and
    "lam2 kappa1 + kappa2" are typos).

    ``form="printed"``: (32) as printed, without the cancellation. Then
    K_lam x is part of the perturbation and |K_lam x| <= ||lam|| ||x||, so
    rho1 gains ||lam||/r_bar: rho_l dominates K_lam x, as (23) dominates
    lam*x2 with lam*|x2|.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> rho = cascade_rho([1.0, 3.0, 3.0], 0.02, 0.02, 0.5)
    >>> round(rho.rho0, 6), round(rho.rho1, 6), rho.rbar
    (1.12, 0.12, 0.5)
    """
    lam = real_array("lams", lams)
    if lam.shape != (3,):
        raise ValueError(f"parameter 'lams' must have shape (3,), got {lam.shape}")
    kappa = nonnegative("kappa", kappa)
    d1_bar = nonnegative("d1_bar", d1_bar)
    d2_bar = nonnegative("d2_bar", d2_bar)
    rbar = positive("rbar", rbar)
    rho = chain_rho(lam, {2: kappa}, {2: d1_bar, 4: d2_bar}, rbar=rbar, form=form,
                    rho0_min=rho0_min)
    assert isinstance(rho, CascadeRho)
    return rho


@dataclass(frozen=True)
class ChainDesign:
    """A complete design for the chain of order n (:func:`design_chain`).

    Parameters
    ----------
    n : int
        Order of the chain.
    lams : ndarray (n - 1,)
        Slopes of sigma = x_n + lam.q, A_lam Hurwitz.
    rho : ChainRho
        rho_l and the lumped bound r_bar of (31).
    gains : RobustPIGains
        The PI gains.
    lyapunov : Report
        (35)/(35') of :func:`robustpi.tuning.lyapunov_check`.
    conditions : Report
        (14) at r_bar = rho.rbar and b_low (the lumped rho.lumped).
    sigma_bar : float
        Root of (16) (holds when p settles, Proposition 1's P1 class).
    sigma_guaranteed : float
        :func:`robustpi.tuning.guaranteed_bound`, for any |p| <= r_bar.
    q_bar : float
        Ultimate bound on ||q|| with sigma_guaranteed in c0.
    x_bar : float
        sqrt(1 + ||lam||^2)*q_bar + sigma_guaranteed, the x_bar of Prop. 4.
    kappa, d_bar : ndarray (n,)
        The per-level bounds designed for.

    Raises
    ------
    dataclasses.FrozenInstanceError
        On assignment to a field (the record is frozen). The constructor does not
        check its arguments; :func:`design_chain` builds validated designs.

    Examples
    --------
    >>> from robustpi.tuning import design_chain
    >>> des = design_chain(3, {1: 0.02}, {1: 0.01, 3: 0.3}, sigma_bar=0.002)
    >>> des.n, des.lams.shape, bool(des.x_bar > des.sigma_guaranteed > 0)
    (3, (2,), True)
    """

    n: int
    lams: np.ndarray
    rho: ChainRho
    gains: RobustPIGains
    lyapunov: Report
    conditions: Report
    sigma_bar: float
    sigma_guaranteed: float
    q_bar: float
    x_bar: float
    kappa: np.ndarray
    d_bar: np.ndarray


def design_chain(
    n: int,
    kappa: Any,
    d_bar: Any,
    *,
    b: Any = 1.0,
    rbar: float | None = None,
    sigma_bar: float | None = None,
    gains: RobustPIGains | None = None,
    lams: Any = None,
    form: str = "cancel",
    rho0_min: float = 0.0,
    lam_max: float | None = None,
    gain_options: Mapping[str, Any] | None = None,
    check: Callable[[], None] | None = None,
) -> ChainDesign:
    """Design lam, rho_l and the PI gains for the chain of order n >= 2, with every bound.

    Designs the surface, then rho_l and r_bar, then the PI gains, and reports
    the bounds (Notes).

    Parameters
    ----------
    n : int
        Order, >= 2.
    kappa, d_bar : mapping {level: bound} or array_like (n,)
        Per-level bounds (as for :func:`chain_rho`).
    b : float, UncertainReal or StateGain, default 1
        The plant's input gain, or its bounds (b_low, b_high) as an uncertain gain.
    rbar : float, optional
        The bound r_bar on the time-scaled perturbation (:func:`chain_rho`);
        default 0.5*b_low, so that the lumped r_bar/b_low of (14) is 0.5.
    sigma_bar : float, optional
        Requested (16) bound on sigma (needed unless ``gains`` is given).
    gains : RobustPIGains, optional
        Use these gains instead of designing them (then ``sigma_bar`` is not needed).
    lams : array_like (n - 1,), optional
        Hurwitz slopes of sigma; by default designed by
        :func:`~robustpi.tuning.design_lambdas`.
    form : {"cancel", "printed"}
        The controller form (:func:`chain_rho`).
    rho0_min : float
        Lower limit on rho0 = rho_l(0) (:func:`chain_rho`).
    lam_max : float, optional
        Upper limit on the designed slopes, passed to
        :func:`~robustpi.tuning.design_lambdas` (which needs it for n = 2,
        where the margin grows without bound with lam_1).
    gain_options : mapping, optional
        Keyword arguments of :func:`~robustpi.tuning.design_first_order`
        (its ``kappa``, gamma's exponent, is not this function's ``kappa``).
    check : callable, optional
        Passed to :func:`~robustpi.tuning.design_lambdas` when the slopes are
        designed: called before every evaluation of its objective, so that a
        wall-clock budget can stop the search.

    Returns
    -------
    ChainDesign
        The design with all its checks and bounds.

    Raises
    ------
    ValueError
        For bad input (naming the parameter), or an infeasible (35) or (14).

    Notes
    -----
    The steps:

    1. lam: :func:`~robustpi.tuning.design_lambdas` with the mismatched
       growth bounds kappa_1..kappa_(n-1) (largest (35') margin), unless given.
    2. rho_l, r_bar: :func:`chain_rho` (b_low and b_high of ``b``).
    3. gains: :func:`~robustpi.tuning.design_first_order` for r_bar and the
       requested ``sigma_bar`` with k = kd/(b_low kp) (its ``b_low``), unless
       ``gains`` is given; (14) is checked with r_bar and b_low.
    4. the bounds sigma_bar (16), the guaranteed sigma bound, and the
       q bound of :func:`~robustpi.tuning.reduced_ultimate_bound`.

    The equation numbers are those of [1]_; the generalisation to order n is
    derived in ``docs/notes.rst``, "Chains of any order".

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> des = design_chain(3, {1: 0.02}, {1: 0.01, 3: 0.3}, sigma_bar=0.002)
    >>> des.conditions.ok, des.lyapunov.ok
    (True, True)
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise ValueError(f"parameter 'n' must be an integer >= 2, got {n!r}")
    kap = level_bounds("kappa", kappa, int(n))
    dis = level_bounds("d_bar", d_bar, int(n))
    mis_kappa = kap[: n - 1]
    check = callback("check", check)
    if lams is None:
        lam = design_lambdas(mis_kappa, n=int(n), lam_max=lam_max, check=check)
    else:
        lam = hurwitz_check(lams, "lams")
        if lam.size != n - 1:
            raise ValueError(f"parameter 'lams' must have n - 1 = {n - 1} entries, got {lam.size}")
    rho = chain_rho(lam, kap, dis, b=b, rbar=rbar, form=form, rho0_min=rho0_min)
    if gains is None:
        if sigma_bar is None:
            raise ValueError("give 'sigma_bar' (the requested (16) bound) or 'gains'")
        gains = design_first_order(rho.rbar, sigma_bar, b_low=rho.b_low,
                                   **mapping("gain_options", gain_options))
    elif not isinstance(gains, RobustPIGains):
        raise ValueError(f"parameter 'gains' must be a RobustPIGains, got {gains!r}")
    lyap = lyapunov_check(lam, mis_kappa)
    cond = check_conditions(gains, rho.rbar, b_low=rho.b_low)
    s_bar = ultimate_bound(gains, rho.rbar, b_low=rho.b_low)
    s_g = guaranteed_bound(gains, rho.rbar, b_low=rho.b_low)
    q_bar = reduced_ultimate_bound(lam, mis_kappa, dis[: n - 1], s_g)
    x_bar = float(np.sqrt(1.0 + lam @ lam)) * q_bar + s_g
    return ChainDesign(int(n), lam, rho, gains, lyap, cond, s_bar, s_g, q_bar, x_bar, kap, dis)
