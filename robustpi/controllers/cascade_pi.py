"""The robust PI controller (32) of the fourth-order cascade (30), Sec. 3.2."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import control as ct
import numpy as np

from .._params import stack
from .._validation import declare_constraint, nonnegative
from ..gains import RobustPIGains
from ._pi_block import pi_block
from .surfaces import CASCADE_STATES, cascade_variable, state_norm

__all__ = ["cascade_pi", "CASCADE_FORMS"]

CASCADE_FORMS = ("cancel", "printed")
"""The two forms of (32) :func:`cascade_pi` builds."""



def cascade_pi(
    gains: RobustPIGains,
    lams: Any,
    rho_l: Any,
    *,
    form: str = "cancel",
    name: str = "ctrl",
) -> ct.NonlinearIOSystem:
    """Robust PI controller (32) on sigma = x4 + lam1*x1 + lam2*x2 + lam3*x3.

    ``form="cancel"`` (default)::

        u     = -K_lam x + rho_l(x)*(-kp*S_M1[gamma(L*sigma)] + S_M2[z])
        dz/dt = -kd*rho_l(x)*S_M1[gamma(L*sigma)],
        K_lam x = lam1*x2 + lam2*x3 + lam3*x4.

    From (30), sigma_dot = u + d2 + lam1 x2 + lam2 (x3 + f + d1) + lam3 x4
    (NOTES.md item 6), so cancelling the known K_lam x leaves
    sigma_dot = rho_l (u_PI + p), p = (lam2 f + lam2 d1 + d2)/rho_l: the
    reduction (31) and the closed loop (25) of Proposition 3 on which the
    paper's argument rests. Printed (32) omits the cancellation.

    ``form="printed"``: (32) exactly as printed, u = rho_l(x)*(-kp S + S_M2[z]).
    It reduces to (31) only if rho_l also dominates K_lam x (|p| <= r_bar
    with p = (K_lam x + lam2 f + lam2 d1 + d2)/rho_l), which the printed
    rho_l does not; :func:`robustpi.tuning.cascade_rho` with
    ``form="printed"`` gives one that does. With a rho_l that bounds only
    lam2 f + lam2 d1 + d2, the printed form converges from small initial
    states but diverges from x(0) = (10, -5, -8, 4) in the Sec. 3.2 example
    (tests/test_cascade.py), where the cancelling form converges.

    Multiplying both the sigma and the z equation by rho_l(x) >= rho_l(0) > 0
    is a time scaling, tau = int rho_l dt, under which (31)-(32) is exactly
    the first-order loop (1)+(13) with the perturbation p(t(tau)); every
    bound of Sec. 2 for |rho| <= r_bar then holds for sigma.

    Parameters
    ----------
    gains : RobustPIGains
        kp, kd, L, M1, M2, gamma; (14) must hold with the r_bar of rho_l.
    lams : array_like, shape (3,)
        (lam1, lam2, lam3); stored in params as ``"<name>.lam1"`` etc.
    rho_l : CascadeRho, (rho0, rho1) or callable
        The gain of (31)-(32). A :class:`robustpi.tuning.CascadeRho` or a
        pair (rho0, rho1) means rho_l(x) = rho0 + rho1*||x||, with rho0, rho1
        stored in params (``"<name>.rho0"``, ``"<name>.rho1"``, overridable);
        a callable ``rho_l(x)`` takes x of shape (4,) or (4, N) and must return
        positive values.
    form : {"cancel", "printed"}
    name : str, default "ctrl"

    Returns
    -------
    control.NonlinearIOSystem
        Inputs ``x1``..``x4``, output ``u``, state ``z``.

    Examples
    --------
    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(2, 0.4, 50, 2, 1.2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> ctrl = rp.controllers.cascade_pi(g, [0.84, 1.91, 1.61], (1.0, 0.1))
    >>> ctrl.input_labels, ctrl.output_labels, ctrl.state_labels
    (['x1', 'x2', 'x3', 'x4'], ['u'], ['z'])
    """
    if form not in CASCADE_FORMS:
        raise ValueError(f"parameter 'form' must be one of {CASCADE_FORMS}, got {form!r}")
    surface = cascade_variable(lams, cancel=form == "cancel")
    extra: dict[str, Any] = {}

    gain: Callable[[Any, Any], Any]
    if hasattr(rho_l, "rho0") and hasattr(rho_l, "rho1"):
        pair = (rho_l.rho0, rho_l.rho1)
    elif callable(rho_l):
        pair = None
    elif np.ndim(rho_l) == 1 and len(rho_l) == 2:
        pair = tuple(rho_l)
    else:
        raise ValueError(
            f"parameter 'rho_l' must be a CascadeRho, a pair (rho0, rho1) or a callable "
            f"rho_l(x), got {rho_l!r}"
        )
    if pair is not None:
        rho0 = nonnegative("rho_l: rho0", pair[0])
        rho1 = nonnegative("rho_l: rho1", pair[1])
        if rho0 <= 0:
            raise ValueError("parameter 'rho_l: rho0' must be positive (rho_l(0) > 0)")
        extra |= {"rho0": rho0, "rho1": rho1}

        def gain(sig, p):
            return p["rho0"] + p["rho1"] * state_norm(sig, CASCADE_STATES)
    else:
        at_zero = np.asarray(rho_l(np.zeros(4)), dtype=float)
        if not (np.all(np.isfinite(at_zero)) and np.all(at_zero > 0)):
            raise ValueError(f"parameter 'rho_l' must be > 0; rho_l(0) = {at_zero}")

        def gain(sig, p):
            return rho_l(stack(*(sig[k] for k in CASCADE_STATES)))

    sys = pi_block(
        gains, name=name, surface=surface, rho_p=gain, rho_z=gain, extra_params=extra,
        domains={"rho1": "nonnegative"},
    )
    keys = tuple(f"{name}.lam{i}" for i in (1, 2, 3))
    declare_constraint(
        sys, keys, lambda v: v[keys[1]] * v[keys[2]] > v[keys[0]],
        "lam2*lam3 > lam1 (A_lam of (33)-(34) Hurwitz)",
    )
    sys.lams = np.array([surface.params[f"lam{i}"] for i in (1, 2, 3)])
    sys.form = form
    return sys
