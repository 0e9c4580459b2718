"""The robust PI controller (32) of the fourth-order cascade (30), Sec. 3.2."""

from __future__ import annotations

from typing import Any

import control as ct

from .._validation import check_shape, real_array
from ..gains import RobustPIGains
from ._chain_pi import CHAIN_FORMS, chain_pi

__all__ = ["cascade_pi", "CASCADE_FORMS"]

CASCADE_FORMS = CHAIN_FORMS
"""The two forms of (32) :func:`cascade_pi` builds (those of :func:`chain_pi`)."""

def cascade_pi(
    gains: RobustPIGains,
    lams: Any,
    rho_l: Any,
    *,
    form: str = "cancel",
    reference: bool = False,
    name: str = "ctrl",
    u_limits: Any = None,
) -> ct.NonlinearIOSystem:
    """Robust PI controller (32) on sigma = x4 + lam1*x1 + lam2*x2 + lam3*x3.

    The n = 4 case of :func:`~robustpi.controllers.chain_pi` (same block,
    same params ``lam1..lam3``, ``rho0``, ``rho1``), for plant (30).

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
    form : {"cancel", "printed"}, default "cancel"
        Which controller (Notes): with the K_lam x cancellation (the
        reduction (31)) or (32) as printed.
    reference : bool, default False
        Track r(t): inputs ``r``, ``dr``, ``ddr``, ``d3r``, ``d4r`` after
        the states, e_i = x_i - r^(i-1), r^(4) fed forward (as
        :func:`~robustpi.controllers.chain_pi`).
    name : str, default "ctrl"
        Block name and params namespace.
    u_limits : float or (low, high), optional
        Actuator limits (U means (-U, U)): u is clipped to them and the
        integral z gets the anti-windup of
        :func:`robustpi.laws.conditional_integration`; ``sys.info.u_limits``.

    Returns
    -------
    control.NonlinearIOSystem
        Inputs ``x1``..``x4`` (then ``r``..``d4r`` when tracking), output
        ``u``, state ``z``.

    Raises
    ------
    ValueError
        If lams is not three finite Hurwitz slopes (naming the Routh-Hurwitz
        condition, e.g. lam3*lam2 > lam1), ``form`` is unknown, ``gains`` is
        not a RobustPIGains or rho_l is invalid (rho0 <= 0, rho1 < 0, or a
        callable with rho_l(0) not > 0).

    See Also
    --------
    chain_pi : The chain controller of any order.
    robustpi.tuning.cascade_rho : The rho_l of (31)-(32) and its r_bar.
    robustpi.tuning.design_lambdas : Surface slopes with the largest (35) margin.

    Notes
    -----
    ``form="cancel"`` (default)::

        u     = -K_lam x + rho_l(x)*(-kp*S_M1[gamma(L*sigma)] + S_M2[z])
        dz/dt = -kd*rho_l(x)*S_M1[gamma(L*sigma)],
        K_lam x = lam1*x2 + lam2*x3 + lam3*x4.

    From (30) of [1]_, sigma_dot = u + d2 + lam1 x2 + lam2 (x3 + f + d1) + lam3 x4
    (paper note 6), so cancelling the known K_lam x leaves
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

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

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
    lam = check_shape("lams", real_array("lams", lams), (3,))
    return chain_pi(gains, lam, rho_l, form=form, reference=reference, name=name,
                    u_limits=u_limits)
