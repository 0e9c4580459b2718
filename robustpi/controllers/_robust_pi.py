"""The first-order robust PI controller, (13), and its unbounded variant (19)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import control as ct
import numpy as np

from ..gains import RobustPIGains
from ._pi_block import pi_block
from .surfaces import output_error

__all__ = ["robust_pi"]


def robust_pi(
    gains: RobustPIGains,
    *,
    rho_u: Callable[[Any], Any] | None = None,
    reference: bool = False,
    name: str = "ctrl",
    u_limits: Any = None,
) -> ct.NonlinearIOSystem:
    """Robust PI controller block for the first-order plant (1).

    Implements (13), or (19) when ``rho_u`` is given; with ``reference=True`` it
    tracks r(t) with the reference derivative fed forward.

    Parameters
    ----------
    gains : RobustPIGains
        kp, kd, L, M1, M2 and gamma.
    rho_u : callable, optional
        Strictly positive gain function rho_u(y) of (18)-(19); must broadcast
        over arrays.
    reference : bool, default False
        Add inputs ``r`` and ``dr`` and track r.
    name : str, default "ctrl"
        Block name, and namespace of its params.
    u_limits : float or (low, high), optional
        Actuator limits (U means (-U, U)): u is clipped to them and the
        integral z gets the anti-windup of
        :func:`robustpi.laws.conditional_integration`; ``sys.info.u_limits``.

    Returns
    -------
    control.NonlinearIOSystem
        Inputs ``y`` (and ``r``, ``dr``), output ``u``, state ``z``.
        ``params`` holds ``"<name>.kp"``, ``"<name>.kd"``, ``"<name>.L"``,
        ``"<name>.M1"``, ``"<name>.M2"``, ``"<name>.beta0"``,
        ``"<name>.beta1"`` and ``"<name>.kappa"``, any of which may be
        overridden at simulation time (scalars, or (N,) arrays in an
        ensemble). The sigmoid alpha is structural and cannot be overridden.

    Raises
    ------
    ValueError
        If ``gains`` is not a :class:`~robustpi.RobustPIGains`, ``rho_u`` is
        given but not callable, rho_u(0) is not finite and > 0 (18),
        ``name`` is not a nonempty string, or ``u_limits`` is not U > 0 or
        (low, high) with low < high.

    See Also
    --------
    robustpi.tuning.design_first_order : Gains that satisfy (14) for a bound y_bar.
    robustpi.tuning.check_conditions : The conditions (14) of Proposition 1.
    robustpi.digital.discretize : The block's discrete-time forms.

    Notes
    -----
    The law (13) of [1]_ (Proposition 1)::

        u     = -kp*S_M1[gamma(L*e)] + S_M2[z]
        dz/dt = -kd*S_M1[gamma(L*e)]

    and, when ``rho_u`` is given, (19) (Proposition 2), for perturbations
    bounded by r_bar*rho_u(y) as in (18)::

        u     = rho_u(y)*(-kp*S_M1[gamma(L*e)] + S_M2[z])
        dz/dt = -kd*rho_u(y)*S_M1[gamma(L*e)]

    Here e = y for regulation. With ``reference=True`` the block tracks a
    reference r(t): e = y - r and the reference derivative dr is fed
    forward, u <- u + dr, so that the error obeys de/dt = u_PI + rho exactly
    as (1) does (the reading of Example 1 that gives r_bar = 1.5 and
    satisfies (14), paper note 5). Compose it with
    :func:`robustpi.reference.reference`.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(kp=3, kd=1, L=50, M1=3, M2=2,
    ...                      gamma=rp.Gamma(rp.ARCTAN, 1.0, 1.0, 0.5))
    >>> ctrl = rp.controllers.robust_pi(g)
    >>> ctrl.input_labels, ctrl.output_labels, ctrl.state_labels
    (['y'], ['u'], ['z'])
    """
    if rho_u is not None and not callable(rho_u):
        raise ValueError(f"parameter 'rho_u' must be callable, got {rho_u!r}")
    if rho_u is not None:
        at_zero = np.asarray(rho_u(np.array(0.0)), dtype=float)
        if not (np.all(np.isfinite(at_zero)) and np.all(at_zero > 0)):
            raise ValueError(
                f"parameter 'rho_u' must be strictly positive (18); rho_u(0) = {at_zero}"
            )
    gain = None if rho_u is None else (lambda sig, p: rho_u(sig["y"]))
    return pi_block(gains, name=name, surface=output_error(reference), rho_p=gain, rho_z=gain,
                    u_limits=u_limits)
