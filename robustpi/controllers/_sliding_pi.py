"""The robust PI controller on a sliding variable, (23)-(24), and its Sec. 3.3 variant."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import control as ct
import numpy as np

from .._validation import finite, mapping, nonnegative, positive
from ..blockinfo import declare
from ..gains import RobustPIGains
from ._chain_pi import chain_block
from .surfaces import tracking_errors

__all__ = ["sliding_pi", "SLIDING_FORMS", "example_rho_l"]

SLIDING_FORMS = ("paper23", "example")
"""The two controller forms :func:`sliding_pi` builds."""

RhoL = Callable[[Any, Any, Mapping[str, Any]], Any]
"""rho_l(e1, e2, p): the state-dependent gain, broadcasting over samples."""


def example_rho_l(e1: Any, e2: Any, p: Mapping[str, Any]) -> Any:
    """rho_l(e1, e2) = 1 + |e2| of the numerical example (Sec. 3.3), as printed.

    Pass it as ``rho_l`` to :func:`sliding_pi` with ``form="example"``.

    Parameters
    ----------
    e1 : float or array_like
        Position error x1 - x_r (unused; part of the ``rho_l(e1, e2, p)``
        signature).
    e2 : float or array_like
        Velocity error x2 - dx_r/dt, a scalar or an (N,) array.
    p : mapping
        The block's params without namespace (unused).

    Returns
    -------
    float or numpy.ndarray
        1 + |e2|, of the shape of ``e2``; always >= 1.

    Raises
    ------
    TypeError
        If ``e2`` is not numeric (from :func:`numpy.abs`).

    Notes
    -----
    The gain the paper's Example 2 (pendulum on a DC motor) uses in place of
    the rho_l = k_b + lam*|x2| + k_a*||x|| of (23) of [1]_ (paper note 2).

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> import numpy as np
    >>> from robustpi.controllers import example_rho_l
    >>> float(example_rho_l(0.3, -0.5, {}))
    1.5
    >>> example_rho_l(0.0, np.array([0.0, 2.0]), {})
    array([1., 3.])
    """
    return 1.0 + np.abs(e2)


def sliding_pi(
    gains: RobustPIGains,
    lam: float,
    rho_l: RhoL | tuple[float, float],
    *,
    form: str = "paper23",
    reference: bool = False,
    params: Mapping[str, Any] | None = None,
    name: str = "ctrl",
    u_limits: Any = None,
) -> ct.NonlinearIOSystem:
    """Robust PI controller for the second-order plant (21) on sigma = lam*e1 + e2.

    The n = 2 case of :func:`~robustpi.controllers.chain_pi`'s block, without the
    cancellation of lam*e2, which rho_l dominates instead. ``form`` picks (23) or
    the controller printed in Sec. 3.3; ``reference=True`` tracks x_r(t).

    Parameters
    ----------
    gains : RobustPIGains
        kp, kd, L, M1, M2 and gamma.
    lam : float
        Slope lam > 0 of the sliding variable (24); stored as param ``"lam"``.
    rho_l : callable ``rho_l(e1, e2, p)`` or (k_b, k_a)
        The gain rho_l. A callable gets the errors (scalars or (N,) arrays)
        and the block's params ``p`` without namespace (the gains, ``lam``
        and the keys of ``params``); it must be > 0 and broadcast. A pair
        (k_b, k_a), k_b > 0, k_a >= 0, builds (23)'s
        rho_l = k_b + lam*|e2| + k_a*||x|| (x the plant state; in regulation
        e = x) with params ``"k_b"`` and ``"k_a"``. k_b > 0 keeps rho_l > 0,
        so that p of (25) is defined at the origin.
    form : {"paper23", "example"}, default "paper23"
        Which controller (Notes).
    reference : bool, default False
        Add the inputs ``r``, ``dr`` and ``ddr`` (of a
        :mod:`robustpi.reference` block with ``order=2``) and track r.
    params : mapping, optional
        Extra params for a custom ``rho_l`` (namespaced like the gains).
    name : str, default "ctrl"
        Block name and params namespace.
    u_limits : float or (low, high), optional
        Actuator limits (U means (-U, U)): u is clipped to them and the
        integral z gets the anti-windup of
        :func:`robustpi.laws.conditional_integration`; ``sys.info.u_limits``.

    Returns
    -------
    control.NonlinearIOSystem
        Inputs ``x1``, ``x2`` (and ``r``, ``dr``, ``ddr``), output ``u``,
        state ``z``. Params ``"<name>.kp"``, ..., ``"<name>.lam"`` (and
        ``k_b``, ``k_a``) can be overridden at simulation time.

    Raises
    ------
    ValueError
        If ``lam <= 0`` or is not finite, ``form`` is unknown, ``rho_l`` is
        neither callable nor a valid (k_b, k_a), or rho_l(0, 0) <= 0.

    See Also
    --------
    chain_pi : The chain controller of any order (this block at n = 2).
    robustpi.tuning.estimate_rbar : The lumped bound r_bar of (25) over a region.
    robustpi.tuning.sliding_bounds : The bounds of Sec. 3.1 on sigma.

    Notes
    -----
    With ``reference=False``, e1 = x1 and e2 = x2 and sigma is (24) of [1]_.
    With ``reference=True`` the block tracks x_r(t): e1 = x1 - x_r,
    e2 = x2 - dx_r/dt, sigma = lam*e1 + e2, and d^2x_r/dt^2 is fed forward.

    ``form="paper23"`` is (23) (Proposition 3)::

        u     = rho_l*(-kp*S_M1[gamma(L*sigma)] + S_M2[z]) + ddx_r
        dz/dt = -kd*rho_l*S_M1[gamma(L*sigma)]

    so that dsigma/dt = b*rho_l*(-kp*S_M1[.] + S_M2[z] + p), with the lumped
    term p = (lam*e2 + rho(x, t) + (b - 1)*ddx_r)/(b*rho_l) of (25)-(26)
    (ddx_r = 0 in regulation, where p is exactly the paper's).

    ``form="example"`` is the controller printed in Sec. 3.3 (paper notes
    1-2), exactly::

        u     = -kp*S_M1[gamma(L*sigma)]*rho_l + S_M2[z] + ddx_r
        dz/dt = -kd*S_M1[gamma(L*sigma)]*rho_l,    rho_l = 1 + |e2|

    It differs from (23) in one place: the integral term S_M2[z] is **not**
    multiplied by rho_l. Then dsigma/dt = b*(-kp*rho_l*S_M1[.] + S_M2[z] + q)
    with q = (lam*e2 + rho + (b - 1)*ddx_r)/b: the loop is the first-order
    loop (13) with a state-dependent proportional gain kp*rho_l >= kp, and
    the integral state has to cancel q itself (not q/rho_l). Use
    ``lam=1`` and ``rho_l=example_rho_l`` for the paper's sigma = e1 + e2 and
    rho_l = 1 + |e2|.

    The feedforward of ddx_r is added unscaled, as printed in Sec. 3.3; with
    b != 1 the residual (b - 1)*ddx_r is part of the lumped perturbation.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(kp=5, kd=1, L=60, M1=3, M2=2.78,
    ...                      gamma=rp.Gamma(rp.ARCTAN, 60, 1 / 60**2, 0.5))
    >>> ctrl = rp.controllers.sliding_pi(g, 1.0, rp.controllers.example_rho_l,
    ...                                  form="example", reference=True)
    >>> ctrl.input_labels
    ['x1', 'x2', 'r', 'dr', 'ddr']
    """
    if not isinstance(gains, RobustPIGains):
        raise ValueError(f"parameter 'gains' must be a RobustPIGains, got {gains!r}")
    lam = positive("lam", lam)
    if form not in SLIDING_FORMS:
        raise ValueError(f"parameter 'form' must be one of {SLIDING_FORMS}, got {form!r}")
    extra: dict[str, Any] = {"lam": lam}
    for key, value in mapping("params", params).items():
        if key in extra or key in gains.as_params():
            raise ValueError(f"parameter 'params' must not redefine '{key}'")
        extra[key] = finite(f"params['{key}']", value)

    if callable(rho_l):
        user_gain = rho_l

        def gain(sig, p):
            e1, e2 = tracking_errors(sig, reference)
            return user_gain(e1, e2, p)
    else:
        if np.ndim(rho_l) != 1 or len(rho_l) != 2:
            raise ValueError(
                f"parameter 'rho_l' must be callable rho_l(e1, e2, p) or a pair (k_b, k_a), "
                f"got {rho_l!r}"
            )
        extra["k_b"] = positive("rho_l: k_b", rho_l[0])
        extra["k_a"] = nonnegative("rho_l: k_a", rho_l[1])

        def gain(sig, p):
            e1, e2 = tracking_errors(sig, reference)
            return p["k_b"] + p["lam"] * np.abs(e2) + p["k_a"] * np.hypot(sig["x1"], sig["x2"])

    probe = {"x1": 0.0, "x2": 0.0, "r": 0.0, "dr": 0.0, "ddr": 0.0}
    rho0 = np.asarray(gain(probe, gains.as_params() | extra), dtype=float)
    if not (np.all(np.isfinite(rho0)) and np.all(rho0 > 0)):
        raise ValueError(f"parameter 'rho_l' must be > 0; rho_l(0, 0) = {rho0}")

    # (23) is the n = 2 chain controller without the K_lam e cancellation:
    # its rho_l dominates lam*e2 instead (lam*|e2| in rho_l).
    sys = chain_block(
        gains,
        [lam],
        gain,
        cancel=False,
        reference=reference,
        integral_gain=form == "paper23",
        keys=("lam",),
        extra_params=extra,
        domains={key: "finite" for key in (params or {})} | {"k_a": "nonnegative"},
        name=name,
        u_limits=u_limits,
    )
    declare(sys, form=form)
    return sys
