"""Bounds for the second-order loop of Sec. 3.1: (26), (27), (16) on sigma, r_bar.

The controller (23) turns plant (21) into (25),

    dsigma/dt = b*rho_l*(-kp*S_M1[gamma(L*sigma)] + S_M2[z] + p),
    dz/dt     = -kd*rho_l*S_M1[gamma(L*sigma)],

which is the first-order loop (13) in the time scale b*rho_l, with the lumped
perturbation p = (lam*x2 + rho(x, t))/(b*rho_l) of (25) and the integral gain
kd/b (the z equation carries no b; the paper's (28) has the matching b/kd).
In the time scale rho_l it reads dsigma/dt = b*(u_PI + p) with u_PI the
first-order law: the perturbation next to b*u_PI is rho = b*p =
(lam*x2 + rho(x, t))/rho_l, bounded by r_bar = 1 when rho_l dominates (22),
and p = rho/b is the lumped term, bounded by r_bar/b_low = 1/b_low: the
paper's (26). As everywhere in the package (:mod:`robustpi.tuning.bounds`),
``rbar`` bounds |rho| and ``b_low`` is given separately; a bound on |p| itself
(the paper's stated 2.7 of Example 2, or :func:`estimate_rbar`'s sup |p|)
is passed as ``lumped=``. The conditions then use r_bar/b_low (or
``lumped``) and k = kd/(b_low*kp) in place of kd/kp
(:func:`robustpi.tuning.check_conditions`, :func:`~robustpi.tuning.z_bound`,
:func:`~robustpi.tuning.guaranteed_bound`; :func:`sliding_bounds` does).

Proposition 3 and time-varying perturbations. The derivative of (28) along
(25) is dV/dt = -b*rho_l*gamma*(kp*gamma - p): z cancels out, so V decreases
outside the strip |sigma| <= sigma_bar, but V also contains z, and that alone
does not put sigma inside the strip. What does: on the quasi-steady manifold
kp*gamma(L*sigma) = w, w = S_M2[z] + p, the integral state obeys
dw/dt = -k*rho_l*w + dp/dt (k = kd/kp), i.e. w is p through a first-order
high-pass filter of corner a = k*rho_l, and |sigma| <= sigma_bar exactly when
|w| <= r_bar. Hence (checked by simulation in tests/test_second_order.py):

* p = p0 + p1*sin(omega*t + phi) with |p0| + |p1| <= r_bar:
  ultimately |w| <= |p1|*omega/sqrt(omega^2 + a^2) < r_bar, so sigma_bar holds
  after the integral transient (about exp(-a*t); before it, a few per cent of
  overshoot are possible) -- approximately: the quasi-steady argument ignores
  the fast mode, and near omega0 = sqrt(kd*L*gamma'(0)) (linearised, the
  transfer from p to sigma peaks at exactly 1/(kp*L*gamma'(0)) there) a
  sinusoid of amplitude r_bar overshoots sigma_bar by up to about 0.5 %;
* p slowly varying, |dp/dt| < a*r_bar: |w| <= r_bar is invariant;
* p switching between -r_bar and +r_bar after z has converged (admissible
  under (22)): w reaches about 2*r_bar and sigma leaves the sigma_bar strip by
  up to gamma^-1(2*r_bar/kp)/L; only
  :func:`~robustpi.tuning.guaranteed_bound` holds for every admissible p(t).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import control as ct
import numpy as np

from .._validation import finite, nonnegative, positive
from ..controllers._sliding_pi import SLIDING_FORMS
from ..plants.input_gain import StateGain
from ..records import Check, Report
from ..uncertainty import UncertainReal, UncertainSet
from .bounds import (
    DEFAULT_DELTA,
    _gains,
    _lumped,
    coarse_bound,
    guaranteed_bound,
    ultimate_bound,
)
from .conditions import check_conditions

__all__ = ["lumped_bound", "sliding_bounds", "estimate_rbar"]


def lumped_bound(b_low: float | UncertainReal | StateGain) -> float:
    """1/b_low, the bound (26) on the lumped perturbation p of (25) (r_bar/b_low at r_bar = 1).

    Parameters
    ----------
    b_low : float, UncertainReal or StateGain
        Lower bound of the input gain b (> 0); for an UncertainReal or a
        :class:`~robustpi.plants.StateGain` its lower bound is used (the
        rule for b_high, which (26) does not need, is in
        :mod:`robustpi.plants.input_gain`).

    Returns
    -------
    float
        r_bar = 1/b_low.

    Raises
    ------
    ValueError
        If b_low <= 0 (then (21) is not controllable for every admissible b).
        Also if ``b_low`` (or its lower bound) is not a finite number.

    Notes
    -----
    The bound holds when rho_l dominates the numerator of p,
    |lam*x2 + rho(x, t)| <= rho_l(x), which (22) of [1]_ guarantees for
    rho_l = k_b + lam*|x2| + k_a*||x|| of (23): then
    |p| <= rho_l/(b*rho_l) <= 1/b_low. Example 2 states r_bar = 2.7 instead
    (paper note 3).

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    Example 2's 1/J = 0.8 +- 0.2 gives b_low = 0.6:

    >>> import robustpi as rp
    >>> round(rp.tuning.lumped_bound(rp.UncertainReal(0.8, plusminus=0.2)), 6)
    1.666667
    """
    value = b_low.low if isinstance(b_low, (UncertainReal, StateGain)) else b_low
    b = finite("b_low", value)
    if b <= 0:
        raise ValueError(f"parameter 'b_low' must be > 0 for (26) r_bar = 1/b_low, got {b:g}")
    return 1.0 / b


def sliding_bounds(
    gains: Any,
    rbar: float | None = None,
    lam: float = 1.0,
    delta: float = DEFAULT_DELTA,
    *,
    b_low: Any = 1.0,
    lumped: float | None = None,
) -> Report:
    """The bounds of Sec. 3.1 on sigma, and conditions (14), in one report.

    Values: sigma_M of (27) (printed and exact), sigma_bar (16), the guaranteed
    bound, and the bounds on e1 and e2 that the sliding dynamics give.

    Parameters
    ----------
    gains : RobustPIGains
        The controller's gains kp, kd, L, M1, M2 and its gamma (4).
    rbar : float, optional
        Bound on |rho| = |b*p| = |lam*x2 + rho(x, t)|/rho_l (1 when rho_l
        dominates (22)); required unless ``lumped`` is given.
    lam : float, default 1
        Slope of sigma = lam*e1 + e2 (24).
    delta : float
        Margin delta of (14).
    b_low : float, UncertainReal or StateGain, default 1
        Lower bound of the control gain b of (21): the lumped bound is
        r_bar/b_low ((26) at r_bar = 1), and the ratio k of (14b) and of the
        z bound is kd/(b_low*kp) (:func:`effective_k`).
    lumped : float, optional
        A bound on |p| itself (the paper's 2.7 of Example 2, or
        :func:`estimate_rbar`), used instead of r_bar/b_low.

    Returns
    -------
    Report
        The checks of (14) and the values above; ``.ok`` when (14) holds.

    Raises
    ------
    ValueError
        If ``gains`` is not a RobustPIGains; ``rbar``, ``lumped``, ``lam``, ``delta`` or
        ``b_low`` is not positive (or neither ``rbar`` nor ``lumped`` is given); the
        exact sigma_M does not exist (gamma bounded below M1); or
        kp*M1 <= r_bar, so that (16) has no root. A failing (14) is reported, not raised.

    Notes
    -----
    sigma_M of (27) of [1]_ is computed by the printed formula
    (``coarse_bound(gains, "paper")``, when it exists) and exactly
    (gamma^-1(M1)/L, paper note 4); sigma_bar is the root of (16)
    (Proposition 3); the guaranteed bound holds for every admissible
    time-varying p (:func:`~robustpi.tuning.guaranteed_bound`). On
    |sigma| <= sigma_bar the sliding dynamics de1/dt = -lam*e1 + sigma give
    |e1| -> sigma_bar/lam and |e2| -> 2*sigma_bar.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    Example 2 (L = 60) with the paper's r_bar = 2.7:

    >>> import robustpi as rp
    >>> from robustpi.paper.example2 import GAINS
    >>> rep = rp.tuning.sliding_bounds(GAINS, 2.7)
    >>> rep.ok, round(rep["sigma_bar (16), Prop. 3"], 6)
    (True, 0.001164)
    """
    gains = _gains(gains)
    r, name = _lumped(rbar, b_low, lumped)
    lam = positive("lam", lam)
    cond = check_conditions(gains, rbar, delta, b_low=b_low, lumped=lumped)
    sigma_bar = ultimate_bound(gains, lumped=r)
    values: dict[str, Any] = {k: v for k, v in cond.values.items()
                              if k in ("r_bar", "b_low", name)} | {"lam": lam}
    try:
        values["sigma_M (27), paper formula"] = coarse_bound(gains, "paper")
    except ValueError as err:
        values["sigma_M (27), paper formula"] = f"none: {err}"
    values["sigma_M, exact gamma^-1(M1)/L"] = coarse_bound(gains, "exact")
    values["sigma_bar (16), Prop. 3"] = sigma_bar
    try:
        values["sigma bound for any admissible p(t)"] = guaranteed_bound(
            gains, delta=delta, b_low=b_low, lumped=r
        )
    except ValueError as err:
        values["sigma bound for any admissible p(t)"] = f"none: {err}"
    values["|e1| ultimate bound sigma_bar/lam"] = sigma_bar / lam
    values["|e2| ultimate bound 2*sigma_bar"] = 2.0 * sigma_bar
    notes = [
        "sigma_bar (16) is reached when the integral state cancels p, |S_M2[z] + p| <= r_bar: "
        "p constant plus one sinusoid (to within ~0.5 %) or slowly varying, |dp/dt| < "
        "k*min(rho_l)*r_bar; for p switching between -r_bar and +r_bar only the "
        "'any admissible p(t)' bound holds (module docstring, tests/test_second_order.py).",
    ]
    return Report(
        f"Second-order loop (25): conditions (14) and bounds on sigma, {name} = {r:g}",
        list(cond.checks),
        values,
        notes,
    )


def _box(region: Mapping[str, Sequence[float]], key: str) -> tuple[float, float]:
    lo, hi = (float(v) for v in region[key])
    if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
        raise ValueError(f"parameter 'region[{key!r}]' must be (low, high), low <= high")
    return lo, hi


def estimate_rbar(
    plant: ct.NonlinearIOSystem,
    lam: float,
    rho_l: Any,
    region: Mapping[str, Sequence[float]],
    *,
    form: str = "paper23",
    times: Sequence[float] = (0.0, 10.0),
    uncertainty: UncertainSet | None = None,
    rbar: float | None = None,
    nsamples: int = 20000,
    ntimes: int = 64,
    rng: Any = 0,
) -> Report:
    """Estimate r_bar = sup |p| for a plant block over an operating region.

    Evaluates the lumped term p of (25) (or q of the Sec. 3.3 controller) on the
    corners and ``nsamples`` random points of the box of region, time window and
    uncertain parameters; the report states the worst point and the assumptions.

    Parameters
    ----------
    plant : control.NonlinearIOSystem
        A second-order plant block, e.g. :func:`robustpi.plants.second_order`
        or :func:`robustpi.plants.pendulum_dc_motor`.
    lam : float
        Slope of sigma (24), > 0.
    rho_l : callable ``rho_l(e1, e2, p)`` or (k_b, k_a)
        The gain of the controller (as for :func:`~robustpi.controllers.sliding_pi`;
        the pair means k_b + lam*|e2| + k_a*||x||). ``p`` holds ``lam``.
    region : mapping
        ``{"x1": (lo, hi), "x2": (lo, hi)}``, optionally ``"e1"``, ``"e2"``
        (default: e = x, regulation) and ``"ddr"`` (default 0).
    form : {"paper23", "example"}
        Which lumped term (Notes).
    times : (t0, t1)
        Time window for f(x, t).
    uncertainty : UncertainSet, optional
        Parameter box; default ``plant.uncertainty``.
    rbar : float, optional
        A claimed bound (e.g. the paper's 2.7) to check the estimate against.
    nsamples, ntimes : int
        Random sample size, number of time points.
    rng : int or numpy.random.Generator, default 0
        The randomness of the samples (a seed or a generator).

    Returns
    -------
    Report
        Values ``"r_bar estimate"`` (sup |p|, a bound on the lumped term: pass it
        to the conditions as ``lumped=``), the worst point, and the assumptions as
        notes; with ``rbar`` given, the check sup |p| <= rbar.

    Raises
    ------
    ValueError
        If ``lam`` is not positive; ``form`` is unknown; ``plant`` is not a NonlinearIOSystem
        with two states; ``region`` lacks ``"x1"`` or ``"x2"`` or a range is not (low, high)
        with low <= high; ``times`` is not (t0, t1) with t0 <= t1; ``ntimes`` < 1 or
        ``nsamples`` < 0; rho_l is not > 0 on the region (or k_b <= 0, k_a < 0); the
        plant is not affine in u or its input gain is not > 0; the lumped term is not
        finite; or ``rbar`` is given and not positive.

    Notes
    -----
    For plant (21) of [1]_ under the controller
    :func:`robustpi.controllers.sliding_pi` with reference feedforward,
    sigma = lam*e1 + e2 obeys::

        paper23: dsigma/dt = b*rho_l*(-kp*S_M1[.] + S_M2[z] + p),
                 p = (lam*e2 + f(x, t) + (b - 1)*ddx_r) / (b*rho_l)     (25)
        example: dsigma/dt = b*(-kp*rho_l*S_M1[.] + S_M2[z] + q),
                 q = (lam*e2 + f(x, t) + (b - 1)*ddx_r) / b

    where dx2/dt = f(x, t) + b*u is read off the plant block itself. The
    uniform random points are drawn from the same box as the corners.

    Assumptions (stated in the returned report):

    1. The plant block has states (x1, x2) with dx1/dt = x2 and is affine in
       u: f and b are obtained from its update function at u = 0 and u = 1,
       and affinity is checked at u = 2 (raises otherwise).
    2. The closed loop stays in ``region`` (x1, x2, e1, e2, ddr ranges): the
       estimate says nothing about states outside it.
    3. The sup is taken over a finite sample, so the result is a lower bound
       of the true sup; it is exact when |p| is extremal at corners of the box
       (e.g. affine in each parameter), otherwise add a margin.
    4. Time enters only through f(x, t); the window ``times`` must cover its
       variation (e.g. one period of a periodic disturbance).
    5. For ``form="example"``, q is the perturbation the integral state has to
       cancel in the first-order reading of (13) with proportional gain
       kp*rho_l >= kp (Proposition 3's Lyapunov argument (28)-(29) does not
       apply as printed, since S_M2[z] is not multiplied by rho_l).

    Example 2's stated r_bar = 2.7 is not derived in [1]_ (paper note 3); this
    function estimates the lumped bound instead.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    The pendulum of Example 2 (Sec. 3.3) regulated near the origin:

    >>> import robustpi as rp
    >>> rep = rp.tuning.estimate_rbar(rp.plants.pendulum_dc_motor(), 1.0, (1.0, 1.0),
    ...                               {"x1": (-1, 1), "x2": (-1, 1)}, nsamples=200, ntimes=8)
    >>> 0 < rep["r_bar estimate"] < 2
    True
    """
    lam = positive("lam", lam)
    if form not in SLIDING_FORMS:
        raise ValueError(f"parameter 'form' must be one of {SLIDING_FORMS}, got {form!r}")
    if not isinstance(plant, ct.NonlinearIOSystem) or plant.nstates != 2:
        raise ValueError("parameter 'plant' must be a second-order NonlinearIOSystem block")
    for key in ("x1", "x2"):
        if key not in region:
            raise ValueError(f"parameter 'region' must give a range for '{key}'")
    unc = plant.uncertainty if uncertainty is None else uncertainty
    dims = {k: _box(region, k) for k in ("x1", "x2", "e1", "e2", "ddr") if k in region}
    for param in unc:
        dims[param.name] = (param.low, param.high)
    t0, t1 = (float(v) for v in times)
    if not t0 <= t1:
        raise ValueError("parameter 'times' must be (t0, t1) with t0 <= t1")
    names = list(dims)
    lows = np.array([dims[k][0] for k in names])
    highs = np.array([dims[k][1] for k in names])
    corners = np.array(np.meshgrid(*[[0.0, 1.0]] * len(names), indexing="ij")).reshape(
        len(names), -1
    )
    rng = np.random.default_rng(rng)
    unit = np.concatenate([corners, rng.uniform(size=(len(names), int(nsamples)))], axis=1)
    pts = {k: lows[i] + (highs[i] - lows[i]) * unit[i] for i, k in enumerate(names)}
    n = unit.shape[1]
    x = np.stack([pts["x1"], pts["x2"]])
    e1 = pts.get("e1", pts["x1"])
    e2 = pts.get("e2", pts["x2"])
    ddr = pts.get("ddr", np.zeros(n))
    params = dict(plant.params) | {k: pts[k] for k in unc.names}
    ones = np.ones((1, n))
    if int(ntimes) < 1 or int(nsamples) < 0:
        raise ValueError(
            f"parameters 'ntimes' >= 1 and 'nsamples' >= 0 needed, got {ntimes}, {nsamples}"
        )
    if callable(rho_l):
        gain = np.broadcast_to(np.asarray(rho_l(e1, e2, {"lam": lam}), dtype=float), (n,))
    else:
        k_b, k_a = positive("rho_l: k_b", rho_l[0]), nonnegative("rho_l: k_a", rho_l[1])
        gain = k_b + lam * np.abs(e2) + k_a * np.hypot(x[0], x[1])
    if not np.all(np.isfinite(gain)) or np.any(gain <= 0):
        raise ValueError("rho_l must be > 0 on the region")
    worst_val, worst_at = -np.inf, None
    for t in np.linspace(t0, t1, int(ntimes)):
        f = np.asarray(plant.updfcn(t, x, 0.0 * ones, params))[1]
        b = np.asarray(plant.updfcn(t, x, ones, params))[1] - f
        f_two = np.asarray(plant.updfcn(t, x, 2.0 * ones, params))[1]
        if not np.allclose(f_two, f + 2.0 * b, rtol=1e-9, atol=1e-12):
            raise ValueError("the plant is not affine in u (assumption 1 of estimate_rbar)")
        if np.any(b <= 0):
            raise ValueError("the plant's input gain b must be > 0 on the region")
        num = lam * e2 + f + (b - 1.0) * ddr
        val = np.abs(num / (b * gain) if form == "paper23" else num / b)
        i = int(np.argmax(val))
        if val[i] > worst_val:
            worst_val = float(val[i])
            worst_at = {"t": float(t)} | {k: float(pts[k][i]) for k in names}
    if worst_at is None or not np.isfinite(worst_val):
        raise ValueError(f"the lumped term is not finite on the region (got {worst_val})")
    what = "p of (25)" if form == "paper23" else "q (S_M2[z] not scaled by rho_l)"
    notes = [
        "assumption: the plant is affine in u, dx2/dt = f(x, t) + b*u (checked)",
        "assumption: the closed loop stays inside the region " + repr(dict(dims)),
        f"assumption: time window [{t0:g}, {t1:g}] covers the variation of f in t",
        f"sampled sup over {n} points x {int(ntimes)} times: a lower bound of the true sup; "
        "add a margin unless |p| is extremal at the corners",
    ]
    return Report(
        f"Estimated r_bar = sup |{what}| over the operating region",
        [] if rbar is None else [Check(f"sampled sup |{what}| <= r_bar", worst_val,
                                       positive("rbar", rbar), "<=")],
        {"r_bar estimate": worst_val, "worst point": worst_at, "form": form},
        notes,
    )
