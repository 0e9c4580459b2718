"""The robust PI controller on the sliding variable of a chain of any order n >= 2.

One definition for (23) (n = 2, Sec. 3.1), (32) (n = 4, Sec. 3.2) and the
chain of order n of :func:`robustpi.plants.chain`::

    sigma = e_n + lam_1 e_1 + ... + lam_(n-1) e_(n-1)
    u     = ff + rho_p(x)*(-kp*S_M1[gamma(L*sigma)]) + rho_z(x)*S_M2[z]
    dz/dt = -kd*rho_p(x)*S_M1[gamma(L*sigma)]

with ff = -K_lam e (the known-term cancellation of paper note 6) or
nothing, and rho_z = rho_p = rho_l (the paper's form) or rho_z = 1 (the
Sec. 3.3 variant). :func:`~robustpi.controllers.sliding_pi` and
:func:`~robustpi.controllers.cascade_pi` are built by :func:`chain_block`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import control as ct
import numpy as np

from .._params import stack
from .._validation import declare_constraint, flag, nonnegative, slopes
from ..blockinfo import declare
from ..gains import RobustPIGains
from ..hurwitz import hurwitz_check, is_hurwitz
from ._pi_block import pi_block
from .surfaces import (
    SignalFn,
    chain_states,
    chain_variable,
    state_norm,
)

__all__ = ["chain_pi", "CHAIN_FORMS"]

CHAIN_FORMS = ("cancel", "printed")
"""The two forms of the chain controller: with the -K_lam e feedforward, or as (32) is printed."""


def hurwitz_constraint(sys: ct.NonlinearIOSystem, keys: tuple[str, ...]) -> None:
    """Declare on ``sys`` that the lam params ``keys`` (namespaced) make A_lam Hurwitz.

    The test is the Routh-Hurwitz criterion of any order
    (:func:`~robustpi.hurwitz.is_hurwitz`), vectorised over
    (N,) sample arrays, so the simulation front door can refuse a sampled
    or overridden lam that is not Hurwitz.

    Parameters
    ----------
    sys : control.NonlinearIOSystem
        The controller block (``sys.info.param_constraints`` gets one entry).
    keys : tuple of str
        Namespaced param names of lam_1, ..., lam_(n-1), in order.

    Examples
    --------
    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(2, 0.4, 50, 2, 1.2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> ctrl = rp.controllers.chain_pi(g, [1.0, 3.0, 3.0], (1.0, 0.1))
    >>> keys, test, text = ctrl.info.param_constraints[0]
    >>> test({"ctrl.lam1": np.array([1.0, 2.5]), "ctrl.lam2": np.array([3.0, 1.0]),
    ...       "ctrl.lam3": np.array([3.0, 2.0])})
    array([ True, False])
    """
    m = len(keys)
    if m == 1:
        text = f"{keys[0]} > 0 (A_lam Hurwitz)"
    elif m == 2:
        text = f"{keys[0]}, {keys[1]} > 0 (A_lam Hurwitz)"
    elif m == 3:
        text = f"{keys[1]}*{keys[2]} > {keys[0]} (A_lam of (33)-(34) Hurwitz)"
    else:
        text = (f"s^{m} + {keys[-1]} s^{m - 1} + ... + {keys[0]} Hurwitz (Routh-Hurwitz, "
                f"A_lam of (34))")

    def test(values: Mapping[str, Any]) -> Any:
        cols = np.broadcast_arrays(*(np.asarray(values[k], dtype=float) for k in keys))
        return is_hurwitz(np.stack(cols))

    declare_constraint(sys, keys, test, text)


def chain_block(
    gains: RobustPIGains,
    lams: Any,
    gain: SignalFn,
    *,
    cancel: bool,
    reference: bool = False,
    integral_gain: bool = True,
    keys: tuple[str, ...] | None = None,
    extra_params: Mapping[str, Any] | None = None,
    domains: Mapping[str, str] | None = None,
    name: str = "ctrl",
    u_limits: Any = None,
) -> ct.NonlinearIOSystem:
    """The one builder of the robust PI on a chain's sliding variable (module docstring).

    Parameters
    ----------
    gains : RobustPIGains
    lams : array_like, shape (n - 1,)
        Slopes of sigma; lam_i > 0 is checked here, the Routh-Hurwitz
        condition is declared as a param constraint.
    gain : callable ``gain(signals, p)``
        rho_l, evaluated on the block's inputs by name.
    cancel : bool
        Feed -K_lam e forward.
    reference : bool
        Track r (inputs r, dr, ..., r^(n); r^(n) fed forward).
    integral_gain : bool, default True
        Multiply S_M2[z] by rho_l ((23), (32)); False is the Sec. 3.3 variant.
    keys : tuple of str, optional
        Param names of the slopes (default ``lam1..lam{n-1}``).
    extra_params, domains : mapping, optional
        Further params of ``gain`` and their domains (as for
        :func:`~robustpi.controllers._pi_block.pi_block`).
    name : str
        Block name and params namespace.
    u_limits : float or (low, high), optional
        Actuator limits (U means (-U, U)): u is clipped to them and the
        integral z gets the anti-windup of
        :func:`robustpi.laws.conditional_integration`; ``sys.info.u_limits``.

    Returns
    -------
    control.NonlinearIOSystem
        Inputs x1..xn (and the reference names), output ``u``, state ``z``;
        attributes ``lams`` and ``order``.

    Raises
    ------
    ValueError
        If ``gains`` is not a RobustPIGains or a lam_i is not > 0.
    """
    if not isinstance(gains, RobustPIGains):
        raise ValueError(f"parameter 'gains' must be a RobustPIGains, got {gains!r}")
    surface = chain_variable(lams, cancel=cancel, reference=reference, keys=keys)
    sys = pi_block(
        gains,
        name=name,
        surface=surface,
        rho_p=gain,
        rho_z=gain if integral_gain else None,
        extra_params=extra_params,  # the surface adds the lam params after these
        domains=domains,
        u_limits=u_limits,
    )
    lam_keys = tuple(surface.params)
    hurwitz_constraint(sys, tuple(f"{name}.{k}" for k in lam_keys))
    declare(sys, lams=tuple(float(surface.params[k]) for k in lam_keys), order=len(lam_keys) + 1)
    return sys


def _chain_gain(rho_l: Any, n: int) -> tuple[SignalFn, dict[str, float]]:
    """gain(signals, p) and its params from a ChainRho, a pair (rho0, rho1) or a callable."""
    states = chain_states(n)
    if hasattr(rho_l, "rho0") and hasattr(rho_l, "rho1"):
        pair: tuple[Any, Any] | None = (rho_l.rho0, rho_l.rho1)
    elif callable(rho_l):
        pair = None
    elif np.ndim(rho_l) == 1 and len(rho_l) == 2:
        pair = (rho_l[0], rho_l[1])
    else:
        raise ValueError(
            f"parameter 'rho_l' must be a ChainRho, a pair (rho0, rho1) or a callable "
            f"rho_l(x), got {rho_l!r}"
        )
    if pair is not None:
        rho0 = nonnegative("rho_l: rho0", pair[0])
        rho1 = nonnegative("rho_l: rho1", pair[1])
        if rho0 <= 0:
            raise ValueError("parameter 'rho_l: rho0' must be positive (rho_l(0) > 0)")

        def gain(sig, p):
            return p["rho0"] + p["rho1"] * state_norm(sig, states)

        return gain, {"rho0": rho0, "rho1": rho1}
    at_zero = np.asarray(rho_l(np.zeros(n)), dtype=float)
    if not (np.all(np.isfinite(at_zero)) and np.all(at_zero > 0)):
        raise ValueError(f"parameter 'rho_l' must be > 0; rho_l(0) = {at_zero}")

    def call(sig, p):
        return rho_l(stack(*(sig[k] for k in states)))

    return call, {}


def chain_pi(
    gains: RobustPIGains,
    lams: Any,
    rho_l: Any,
    *,
    form: str = "cancel",
    reference: bool = False,
    name: str = "ctrl",
    u_limits: Any = None,
) -> ct.NonlinearIOSystem:
    """Robust PI controller for the chain of order n = len(lams) + 1 >= 2.

    On sigma = x_n + lam.q, q = (x_1, ..., x_(n-1)), for the plant
    :func:`robustpi.plants.chain`; the generalisation of (32), with the
    cancellation of the known term K_lam x (``form="cancel"``) or as printed.

    Parameters
    ----------
    gains : RobustPIGains
        kp, kd, L, M1, M2, gamma; (14) must hold with the r_bar of rho_l.
    lams : array_like, shape (n - 1,)
        (lam_1, ..., lam_(n-1)), stored as params ``"<name>.lam1"`` etc.
        s^(n-1) + lam_(n-1) s^(n-2) + ... + lam_1 must be Hurwitz.
    rho_l : ChainRho, (rho0, rho1) or callable
        A :class:`robustpi.tuning.ChainRho` or a pair means
        rho_l(x) = rho0 + rho1*||x|| with params ``"<name>.rho0"``,
        ``"<name>.rho1"``; a callable ``rho_l(x)`` takes x of shape (n,) or
        (n, N) and must return positive values.
    form : {"cancel", "printed"}
    reference : bool, default False
        Track a reference x_r(t) = r(t) instead of regulating to 0: inputs
        ``r``, ``dr``, ``ddr``, ``d3r``, ..., r^(n)
        (:func:`~robustpi.controllers.surfaces.reference_names`) after the
        states, the errors e_i = x_i - r^(i-1) in sigma and in K_lam e, and
        r^(n) fed forward, so that sigma obeys the regulation dynamics
        (paper notes 2 and 5); rho_l stays a function of the state x.
        As ``sliding_pi(..., reference=True)`` for n = 2. Without it the block
        is exactly the regulation block.
    name : str, default "ctrl"
        Block name and params namespace (keys are ``"<name>.<key>"``).
    u_limits : float or (low, high), optional
        Actuator limits (U means (-U, U)): u is clipped to them and the
        integral z gets the anti-windup of
        :func:`robustpi.laws.conditional_integration`; ``sys.info.u_limits``.

    Returns
    -------
    control.NonlinearIOSystem
        Inputs ``x1``..``xn`` (then the reference names), output ``u``, state
        ``z``; attributes ``lams``, ``order`` (n) and ``form``. The
        Routh-Hurwitz condition on the lam params is declared
        (``param_constraints``).

    Raises
    ------
    ValueError
        If lams is empty or not Hurwitz (naming the Routh-Hurwitz condition
        that fails), ``form`` is unknown, ``reference`` is not a bool or
        rho_l is invalid.

    See Also
    --------
    cascade_pi : The case n = 4, plant (30).
    robustpi.tuning.chain_rho : A rho_l with abs(p) <= r_bar.
    robustpi.tuning.design_chain : lam, rho_l and the gains, with every bound.

    Notes
    -----
    The plant is x_i' = x_(i+1) + f_i(x) + d_i (i < n), x_n' = b u + f_n(x) + d_n.
    ``form="cancel"`` (default)::

        u     = -K_lam x + rho_l(x)*(-kp*S_M1[gamma(L*sigma)] + S_M2[z])
        dz/dt = -kd*rho_l(x)*S_M1[gamma(L*sigma)],
        K_lam x = lam_1 x_2 + ... + lam_(n-1) x_n,

    the generalisation of (32) of [1]_ with the cancellation of paper note 6.
    Then sigma' = b rho_l (u_PI + p) with the lumped term
    p = ((1 - b) K_lam x + sum_(i<n) lam_i (f_i + d_i) + f_n + d_n)/(b rho_l)
    of (31); :func:`robustpi.tuning.chain_rho` gives a rho_l with
    |p| <= r_bar. ``form="printed"`` omits -K_lam x, as (32) is printed;
    then rho_l must also dominate K_lam x (``chain_rho(..., form="printed")``).
    n = 4 is :func:`~robustpi.controllers.cascade_pi`; n = 2 without the
    cancellation and with rho_l = k_b + lam*|e2| + k_a*||x|| is (23),
    :func:`~robustpi.controllers.sliding_pi`.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(2, 0.4, 50, 2, 1.2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> ctrl = rp.controllers.chain_pi(g, [1.0, 4.0, 6.0, 4.0], (1.0, 0.1))  # (s + 1)^4
    >>> ctrl.input_labels, ctrl.info.order
    (['x1', 'x2', 'x3', 'x4', 'x5'], 5)
    >>> rp.controllers.chain_pi(g, [2.0, 3.0], (1.0, 0.1), reference=True).input_labels
    ['x1', 'x2', 'x3', 'r', 'dr', 'ddr', 'd3r']
    """
    if form not in CHAIN_FORMS:
        raise ValueError(f"parameter 'form' must be one of {CHAIN_FORMS}, got {form!r}")
    lam = slopes("lams", lams)
    hurwitz_check(lam)
    gain, extra = _chain_gain(rho_l, lam.size + 1)
    sys = chain_block(
        gains, lam, gain, cancel=form == "cancel", reference=flag("reference", reference),
        extra_params=extra, domains={"rho1": "nonnegative"}, name=name, u_limits=u_limits,
    )
    declare(sys, form=form)
    return sys
