"""Baseline controllers the robust PI is meant to replace: sliding modes and a linear PI.

The paper motivates (3) as a smooth stand-in for the discontinuous law (2),
u = -k*sign(y), "without chattering and without high gain". These blocks are
the controllers it is compared with (``examples/comparison.py``):

* :func:`sign_smc` -- first-order sliding mode, eq. (2) of [1]_ (see [2]_);
* :func:`boundary_layer_smc` -- (2) with sign replaced by sat(s/phi)
  ([3]_, Sec. 7.3);
* :func:`super_twisting` -- Levant's continuous second-order sliding
  mode [4]_, u = -k1*|s|^(1/2)*sign(s) + v, dv/dt = -k2*sign(s);
* :func:`twisting` -- Levant's twisting algorithm for relative degree
  two [4]_, u = -r1*sign(s) - r2*sign(ds/dt);
* :func:`linear_pi` -- u = -kp*s + z, dz/dt = -ki*s.

Every block takes the controlled variable through the same inputs as the
robust PI family (``variable``):

``"y"``
    Plant (1), like :func:`robustpi.controllers.robust_pi`: input ``y``
    (with ``reference=True`` also ``r``, ``dr``; s = y - r and dr fed
    forward).
``"sigma"``
    Plant (21), like :func:`robustpi.controllers.sliding_pi`: inputs ``x1``,
    ``x2`` (with ``reference=True`` also ``r``, ``dr``, ``ddr``);
    s = lam*e1 + e2, (24), with e = x - (r, dr) and ddr fed forward; param
    ``"lam"``.
``"cascade"``
    Plant (30), like :func:`robustpi.controllers.cascade_pi` (form
    ``"cancel"``): inputs ``x1``..``x4``; s = x4 + lam1*x1 + lam2*x2 + lam3*x3
    and the known K_lam*x = lam1*x2 + lam2*x3 + lam3*x4 cancelled in u
    (paper note 6); params ``"lam1"``, ``"lam2"``, ``"lam3"``.
``"chain"``
    The chain of order n = len(lam) + 1 (:func:`robustpi.plants.chain`), like
    :func:`robustpi.controllers.chain_pi` (form ``"cancel"``): inputs
    ``x1`` to ``xn``; s = x_n + lam.(x_1, ..., x_(n-1)) with K_lam x cancelled;
    params ``"lam1"`` to ``"lam{n-1}"``.

An optional ``gain(signals, p)`` multiplies the whole law (the rho_l(x) of
(23)/(32) or rho_u(y) of (19)), so a baseline can dominate a state-dependent
perturbation bound exactly as the robust PI does.

All gains live in the block's ``params`` as ``"<name>.<key>"`` and may be
overridden at simulation time; update and output functions are pure and
broadcast over a trailing sample axis. Blocks whose right-hand side contains
sign() carry ``sys.info.discontinuous = True``: simulate them with
:func:`robustpi.simulate` with ``method="RK4", step=h`` or sampled through
:func:`robustpi.digital.discretize`, never with BDF/Radau
(:func:`robustpi.simulation.simulate` refuses those).

References
----------
.. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
       "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
       87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.
.. [2] V. I. Utkin, *Sliding Modes in Control and Optimization*, Springer, 1992.
.. [3] J.-J. E. Slotine and W. Li, *Applied Nonlinear Control*, Prentice Hall, 1991.
.. [4] A. Levant, "Sliding order and sliding accuracy in sliding mode control", *Int.
       J. Control* 58(6), 1247-1263, 1993.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import control as ct
import numpy as np

from .._validation import positive
from ..hurwitz import hurwitz_check
from ._block import controller_block
from .surfaces import (
    Surface,
    cascade_variable,
    chain_variable,
    output_error,
    sliding_variable,
    tracking_errors,
)

__all__ = [
    "VARIABLES",
    "sign_smc",
    "boundary_layer_smc",
    "super_twisting",
    "twisting",
    "linear_pi",
]

VARIABLES = ("y", "sigma", "cascade", "chain")
"""The controlled-variable conventions a baseline block accepts."""

Gain = Callable[[Mapping[str, Any], Mapping[str, Any]], Any]
"""gain(signals, p): state-dependent multiplier; signals are the inputs by name."""

def _variable(variable: str, reference: bool, lam: Any) -> Surface:
    """The controlled variable of a convention (:mod:`robustpi.controllers.surfaces`)."""
    if variable == "y":
        if lam is not None:
            raise ValueError(
                "parameter 'lam' is only used with variable='sigma', 'cascade' or 'chain'"
            )
        return output_error(reference)
    if variable == "sigma":
        if lam is None:
            raise ValueError("parameter 'lam' is required with variable='sigma' (s = lam*e1 + e2)")
        return sliding_variable(lam, reference)
    if variable == "cascade":
        if reference:
            raise ValueError("reference=True is not supported with variable='cascade'")
        if lam is None:
            raise ValueError(
                "parameter 'lam' (lam1, lam2, lam3) is required with variable='cascade'"
            )
        return cascade_variable(hurwitz_check(lam, "lam"), cancel=True)
    if variable == "chain":
        if reference:
            raise ValueError("reference=True is not supported with variable='chain'")
        if lam is None:
            raise ValueError(
                "parameter 'lam' (lam1, ..., lam_(n-1)) is required with variable='chain'"
            )
        return chain_variable(hurwitz_check(lam, "lam"), cancel=True)
    raise ValueError(f"parameter 'variable' must be one of {VARIABLES}, got {variable!r}")


def sign_smc(
    k: float,
    *,
    variable: str = "y",
    lam: Any = None,
    reference: bool = False,
    gain: Gain | None = None,
    name: str = "ctrl",
) -> ct.NonlinearIOSystem:
    """First-order sliding-mode controller u = -k*sign(s), eq. (2).

    Parameters
    ----------
    k : float
        Relay amplitude, > 0 (stored as ``"<name>.k"``).
    variable : {"y", "sigma", "cascade", "chain"}, default "y"
        Controlled variable and input names (module docstring).
    lam : float or array_like (3,), optional
        Sliding-variable slope(s) for ``"sigma"`` / ``"cascade"``.
    reference : bool, default False
        Track a reference (inputs r, dr[, ddr]), feeding its derivative forward.
    gain : callable ``gain(signals, p)``, optional
        State-dependent multiplier of the law (e.g. rho_l of (23)).
    name : str, default "ctrl"
        Block name and params namespace.

    Returns
    -------
    control.NonlinearIOSystem
        Stateless; output ``u``; ``sys.info.discontinuous`` is True.

    Raises
    ------
    ValueError
        If ``k`` is not a finite real number > 0 (bools and strings included); ``variable`` is not
        one of :data:`VARIABLES`; ``lam`` is missing for ``"sigma"``, ``"cascade"`` or ``"chain"``,
        given with ``"y"``, or not valid slopes (finite, > 0; Hurwitz for ``"cascade"``, three of
        them, and ``"chain"``); ``reference=True`` with ``"cascade"`` or ``"chain"``; ``gain`` is
        not callable; or ``name`` is not a nonempty string.

    Notes
    -----
    For ds/dt = u + rho with |rho| <= r_bar < k, s reaches 0 in finite time
    no later than |s(0)|/(k - r_bar) (:func:`sign_smc_reaching_time`) and
    stays there ([1]_, below (2); [2]_). Its control switches at an
    unbounded rate in the sliding mode: the chattering the paper avoids.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.
    .. [2] V. I. Utkin, *Sliding Modes in Control and Optimization*, Springer, 1992.

    Examples
    --------
    >>> import robustpi as rp
    >>> c = rp.controllers.sign_smc(2.0)
    >>> c.input_labels, c.output_labels, c.params, c.info.discontinuous
    (['y'], ['u'], {'ctrl.k': 2.0}, True)
    """
    surface = _variable(variable, reference, lam)
    return controller_block(
        name=name, surface=surface, gain=gain,
        law=lambda s, x, sig, p: -p["k"] * np.sign(s), rate=None, state=None,
        values={"k": positive("k", k)}, discontinuous=True, kind="sign_smc",
    )


def boundary_layer_smc(
    k: float,
    phi: float,
    *,
    variable: str = "y",
    lam: Any = None,
    reference: bool = False,
    gain: Gain | None = None,
    name: str = "ctrl",
) -> ct.NonlinearIOSystem:
    """Boundary-layer sliding mode u = -k*S_1[s/phi] (Slotine & Li 1991, Sec. 7.3).

    Parameters
    ----------
    k : float
        Amplitude, > 0 (``"<name>.k"``).
    phi : float
        Layer half-width, > 0 (``"<name>.phi"``).
    variable, lam, reference, gain, name
        As for :func:`sign_smc`.

    Returns
    -------
    control.NonlinearIOSystem
        Stateless, continuous (``sys.info.discontinuous`` is False).

    Raises
    ------
    ValueError
        If ``k`` or ``phi`` is not a finite real number > 0, or ``variable``, ``lam``,
        ``reference``, ``gain`` or ``name`` is refused as by :func:`sign_smc`.

    Notes
    -----
    The boundary layer of [2]_, Sec. 7.3. Outside the layer |s| > phi this is
    (2) of [1]_; inside it is the proportional law -(k/phi)*s. For
    ds/dt = u + rho, |rho| <= r_bar < k, |s| enters the layer in finite time
    and then stays below phi*r_bar/k: the price of a continuous u is a nonzero
    ultimate bound, as for the robust PI.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.
    .. [2] J.-J. E. Slotine and W. Li, *Applied Nonlinear Control*, Prentice Hall, 1991.

    Examples
    --------
    >>> import robustpi as rp
    >>> c = rp.controllers.boundary_layer_smc(2.0, 0.1)
    >>> c.params, c.info.discontinuous
    ({'ctrl.k': 2.0, 'ctrl.phi': 0.1}, False)
    >>> float(c.output(0.0, [], [0.05])[0])         # inside the layer: -(k/phi)*s
    -1.0
    """
    surface = _variable(variable, reference, lam)
    values = {"k": positive("k", k), "phi": positive("phi", phi)}
    return controller_block(
        name=name, surface=surface, gain=gain,
        law=lambda s, x, sig, p: -p["k"] * np.clip(s / p["phi"], -1.0, 1.0),
        rate=None, state=None, values=values, discontinuous=False, kind="boundary_layer_smc",
    )


def super_twisting(
    k1: float,
    k2: float,
    *,
    variable: str = "y",
    lam: Any = None,
    reference: bool = False,
    gain: Gain | None = None,
    name: str = "ctrl",
) -> ct.NonlinearIOSystem:
    """Super-twisting controller u = -k1*|s|^(1/2)*sign(s) + v, dv/dt = -k2*sign(s).

    Levant's continuous second-order sliding mode [1]_: u is continuous; the
    discontinuity sits in dv/dt, so the loop still needs a fixed-step or sampled
    simulation.

    Parameters
    ----------
    k1, k2 : float
        Gains, > 0 (``"<name>.k1"``, ``"<name>.k2"``); see
        :func:`robustpi.tuning.super_twisting_gains`.
    variable, lam, reference, gain, name
        As for :func:`sign_smc`.

    Returns
    -------
    control.NonlinearIOSystem
        State ``v``, output ``u``; ``sys.info.discontinuous`` is True.

    Raises
    ------
    ValueError
        If ``k1`` or ``k2`` is not a finite real number > 0, or ``variable``, ``lam``,
        ``reference``, ``gain`` or ``name`` is refused as by :func:`sign_smc`.

    Notes
    -----
    The law::

        u     = -k1*|s|^(1/2)*sign(s) + v
        dv/dt = -k2*sign(s)

    For ds/dt = u + rho(t) with |drho/dt| <= C the substitution w = v + rho
    gives ds/dt = -k1|s|^(1/2) sign(s) + w, dw/dt = -k2 sign(s) + drho/dt,
    which reaches s = ds/dt = 0 in finite time under the conditions of
    :func:`robustpi.tuning.check_super_twisting` ([1]_, [2]_).

    References
    ----------
    .. [1] A. Levant, "Sliding order and sliding accuracy in sliding mode control", *Int.
           J. Control* 58(6), 1247-1263, 1993.
    .. [2] Y. Shtessel, C. Edwards, L. Fridman and A. Levant, *Sliding Mode Control and
           Observation*, Birkhauser, 2014.

    Examples
    --------
    >>> import robustpi as rp
    >>> k1, k2 = rp.tuning.super_twisting_gains(1.0)
    >>> c = rp.controllers.super_twisting(k1, k2, variable="sigma", lam=2.0)
    >>> c.input_labels, c.state_labels, c.info.discontinuous
    (['x1', 'x2'], ['v'], True)
    """
    surface = _variable(variable, reference, lam)
    values = {"k1": positive("k1", k1), "k2": positive("k2", k2)}
    return controller_block(
        name=name, surface=surface, gain=gain,
        law=lambda s, v, sig, p: _super_twisting_terms(s, v, p)[0],
        rate=lambda s, sig, p: _super_twisting_terms(s, 0.0, p)[1],
        joint=lambda s, v, sig, p: _super_twisting_terms(s, v, p),
        state="v", values=values, discontinuous=True, kind="super_twisting",
    )


def _super_twisting_terms(s: Any, v: Any, p: Mapping[str, Any]) -> tuple[Any, Any]:
    """(u, dv/dt) of the super-twisting law: -k1*sqrt|s|*sign(s) + v and -k2*sign(s)."""
    sg = np.sign(s)
    return -p["k1"] * np.sqrt(np.abs(s)) * sg + v, -p["k2"] * sg


def twisting(
    r1: float,
    r2: float,
    *,
    reference: bool = False,
    gain: Gain | None = None,
    name: str = "ctrl",
) -> ct.NonlinearIOSystem:
    """Twisting controller u = -r1*sign(e1) - r2*sign(e2) for relative degree two.

    Levant's twisting algorithm [1]_ on the plant (21), with r1 > r2 > 0. It needs
    ds/dt, so it has no first-order or cascade-sigma form (sigma there has
    relative degree one).

    Parameters
    ----------
    r1, r2 : float
        Gains, r1 > r2 > 0 (``"<name>.r1"``, ``"<name>.r2"``).
    reference : bool, default False
        Inputs ``x1``, ``x2`` (and ``r``, ``dr``, ``ddr``, ddr fed forward).
    gain : callable ``gain(signals, p)``, optional
        State-dependent multiplier of the law.
    name : str, default "ctrl"
        Block name and params namespace.

    Returns
    -------
    control.NonlinearIOSystem
        Stateless; ``sys.info.discontinuous`` is True.

    Raises
    ------
    ValueError
        If ``r1`` or ``r2`` is not a finite real number > 0, ``r1 <= r2``,
        ``gain`` is not callable or ``name`` is not a nonempty string.

    Notes
    -----
    The law::

        u = -r1*sign(e1) - r2*sign(e2),   r1 > r2 > 0

    acts on s = e1 = x1 (- r), which has relative degree two, with
    ds/dt = e2 = x2 (- dr). For d2s/dt2 = phi + g*u with |phi| <= C and
    0 < Km <= g <= KM, e1 and e2 reach 0 in finite time under the conditions
    of :func:`robustpi.tuning.check_twisting` ([1]_; [2]_, Sec. 4.2).

    References
    ----------
    .. [1] A. Levant, "Sliding order and sliding accuracy in sliding mode control", *Int.
           J. Control* 58(6), 1247-1263, 1993.
    .. [2] Y. Shtessel, C. Edwards, L. Fridman and A. Levant, *Sliding Mode Control and
           Observation*, Birkhauser, 2014.

    Examples
    --------
    >>> import robustpi as rp
    >>> r1, r2 = rp.tuning.twisting_gains(1.0)
    >>> c = rp.controllers.twisting(r1, r2)
    >>> c.input_labels, c.output_labels, c.info.discontinuous
    (['x1', 'x2'], ['u'], True)
    >>> float(c.output(0.0, [], [0.5, -0.5])[0])      # -r1*sign(e1) - r2*sign(e2)
    -1.2
    """
    r1 = positive("r1", r1)
    r2 = positive("r2", r2)
    if not r1 > r2:
        raise ValueError(f"twisting needs r1 > r2 > 0: r1 = {r1:g} <= r2 = {r2:g}")
    # s = e1 (relative degree two); the inputs and the ddr feedforward are (24)'s
    inputs = sliding_variable(1.0, reference)
    surface = Surface(inputs.inputs, lambda sig, p: tracking_errors(sig, reference)[0],
                      inputs.feedforward)

    def law(s, x, sig, p):
        e1, e2 = tracking_errors(sig, reference)
        return -p["r1"] * np.sign(e1) - p["r2"] * np.sign(e2)

    return controller_block(
        name=name, surface=surface, gain=gain,
        law=law, rate=None, state=None, values={"r1": r1, "r2": r2},
        discontinuous=True, kind="twisting",
    )


def linear_pi(
    kp: float,
    ki: float,
    *,
    variable: str = "y",
    lam: Any = None,
    reference: bool = False,
    gain: Gain | None = None,
    name: str = "ctrl",
) -> ct.NonlinearIOSystem:
    """Linear PI controller u = -kp*s + z, dz/dt = -ki*s.

    The robust PI (3) without gamma and the saturations: the baseline whose
    bound on s shrinks only with high gain.

    Parameters
    ----------
    kp, ki : float
        Gains, > 0 (``"<name>.kp"``, ``"<name>.ki"``).
    variable, lam, reference, gain, name
        As for :func:`sign_smc`.

    Returns
    -------
    control.NonlinearIOSystem
        State ``z``, output ``u``; ``sys.info.discontinuous`` is False.

    Raises
    ------
    ValueError
        If ``kp`` or ``ki`` is not a finite real number > 0, or ``variable``, ``lam``,
        ``reference``, ``gain`` or ``name`` is refused as by :func:`sign_smc`.

    Notes
    -----
    On ds/dt = u + rho it gives s'' + kp*s' + ki*s = drho/dt: a constant rho is
    rejected; a bounded one is reduced by the gains only, |s| <= r_bar/kp for
    the proportional part alone, so small bounds need high gain (the point of
    [1]_, Sec. 1).

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> import robustpi as rp
    >>> c = rp.controllers.linear_pi(3.0, 1.0, variable="sigma", lam=2.0)
    >>> c.input_labels, c.state_labels, c.params
    (['x1', 'x2'], ['z'], {'ctrl.kp': 3.0, 'ctrl.ki': 1.0, 'ctrl.lam': 2.0})
    """
    surface = _variable(variable, reference, lam)
    values = {"kp": positive("kp", kp), "ki": positive("ki", ki)}
    return controller_block(
        name=name, surface=surface, gain=gain,
        law=lambda s, z, sig, p: -p["kp"] * s + z,
        rate=lambda s, sig, p: -p["ki"] * s,
        state="z", values=values, discontinuous=False, kind="linear_pi",
    )
