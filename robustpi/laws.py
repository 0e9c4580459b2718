"""The robust PI law itself, defined once for every controller block.

All controllers of the paper share one structure,

    u    = -kp * rho_p * S_M1[gamma(L*s)] + rho_z * S_M2[z] + ff,
    dz/dt = -kd * rho_p * S_M1[gamma(L*s)],

where ``s`` is the controlled variable (y in (13), sigma in (23) and (32)),
``rho_p``/``rho_z`` are state-dependent gains (1 in (13); rho_u in (19);
rho_l in (23) and (32); rho_l and 1 in the Sec. 3.3 variant) and ``ff`` is a
known feedforward (a reference derivative, or the K_lambda*x cancellation of
paper note 6). The functions below broadcast over a trailing sample axis:
``s``, ``z`` and every gain may be scalars or arrays of shape (N,).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ._params import floats
from .nonlinearities import Sigmoid, _saturate, gamma_value

__all__ = ["conditional_integration", "pi_output", "pi_output_and_rate", "pi_rate",
           "proportional_term"]


def proportional_term(s: Any, g: Mapping[str, Any], alpha: Sigmoid) -> np.ndarray:
    """S_M1[gamma(L*s)], the saturated shaped error of (13).

    Parameters
    ----------
    s : float or array_like
        The controlled variable (y in (13), sigma in (23) and (32)), scalar or shape (N,).
    g : Mapping
        The gains, with keys ``"L"``, ``"M1"``, ``"beta0"``, ``"beta1"``, ``"kappa"`` (as in a
        controller block's params, without the block prefix); each a scalar or an (N,) array.
    alpha : Sigmoid
        The sigmoid of gamma (4), e.g. :data:`robustpi.ARCTAN`.

    Returns
    -------
    numpy.ndarray
        S_M1[gamma(L*s)], the broadcast shape of ``s`` and the gains; within [-M1, M1].

    Raises
    ------
    KeyError
        If ``g`` lacks one of the keys above.

    See Also
    --------
    pi_output, pi_rate : the control and the integral's rate built from it.

    Examples
    --------
    >>> import numpy as np
    >>> from robustpi import ARCTAN
    >>> from robustpi.laws import proportional_term
    >>> g = dict(L=50.0, M1=3.0, beta0=1.0, beta1=1.0, kappa=0.5)
    >>> print(np.round(proportional_term(np.array([-0.01, 0.0, 1.0]), g, ARCTAN), 4))
    [-0.5184  0.      3.    ]
    """
    Ls = g["L"] * (s if type(s) is np.float64 else np.asarray(s))
    shaped = gamma_value(alpha, Ls, g["beta0"], g["beta1"], g["kappa"])
    return _saturate(shaped, g["M1"])


def pi_output(
    s: Any,
    z: Any,
    g: Mapping[str, Any],
    alpha: Sigmoid,
    rho_p: Any = 1.0,
    rho_z: Any = 1.0,
    ff: Any = 0.0,
) -> np.ndarray:
    """u = -kp*rho_p*S_M1[gamma(L*s)] + rho_z*S_M2[z] + ff ((13), (19), (23), (32)).

    Parameters
    ----------
    s : float or array_like
        The controlled variable, scalar or shape (N,).
    z : float or array_like
        The integral state, scalar or shape (N,).
    g : Mapping
        The gains: the keys of :func:`proportional_term` and ``"kp"``, ``"kd"``, ``"M2"``
        (``"kd"`` too: u and dz/dt are evaluated together, :func:`pi_output_and_rate`).
    alpha : Sigmoid
        The sigmoid of gamma (4).
    rho_p : float or array_like, default 1.0
        Gain of the proportional part: 1 in (13), rho_u in (19), rho_l in (23) and (32).
    rho_z : float or array_like, default 1.0
        Gain of S_M2[z]: 1, or rho_l in (23) and (32) (1 in the Sec. 3.3 variant).
    ff : float or array_like, default 0.0
        Known feedforward: a reference derivative, or the K_lambda*x cancellation of the
        cascade (paper note 6).

    Returns
    -------
    numpy.ndarray
        The control u, the broadcast shape of the arguments.

    Raises
    ------
    KeyError
        If ``g`` lacks a gain.

    Examples
    --------
    >>> import numpy as np
    >>> from robustpi import ARCTAN
    >>> from robustpi.laws import pi_output
    >>> g = dict(kp=3.0, kd=1.0, L=50.0, M1=3.0, M2=2.0, beta0=1.0, beta1=1.0, kappa=0.5)
    >>> print(np.round(pi_output(np.array([0.01, 0.02]), np.array([0.5, 3.0]), g, ARCTAN), 4))
    [-1.0551 -1.3322]

    The second sample's z = 3 is saturated at M2 = 2.
    """
    return pi_output_and_rate(s, z, g, alpha, rho_p, rho_z, ff)[0]


def pi_rate(s: Any, g: Mapping[str, Any], alpha: Sigmoid, rho_p: Any = 1.0) -> np.ndarray:
    """dz/dt = -kd*rho_p*S_M1[gamma(L*s)] ((13), (19), (23), (32)).

    Parameters
    ----------
    s : float or array_like
        The controlled variable, scalar or shape (N,).
    g : Mapping
        The gains: the keys of :func:`proportional_term` and ``"kd"``.
    alpha : Sigmoid
        The sigmoid of gamma (4).
    rho_p : float or array_like, default 1.0
        The same gain as in :func:`pi_output`.

    Returns
    -------
    numpy.ndarray
        dz/dt, the broadcast shape of the arguments.

    Raises
    ------
    KeyError
        If ``g`` lacks a gain.

    Examples
    --------
    >>> import numpy as np
    >>> from robustpi import ARCTAN
    >>> from robustpi.laws import pi_rate
    >>> g = dict(kd=1.0, L=50.0, M1=3.0, beta0=1.0, beta1=1.0, kappa=0.5)
    >>> print(np.round(pi_rate(0.01, g, ARCTAN, rho_p=np.array([1.0, 2.0])), 4))
    [-0.5184 -1.0367]
    """
    return -g["kd"] * rho_p * proportional_term(s, g, alpha)


def pi_output_and_rate(s: Any, z: Any, g: Mapping[str, Any], alpha: Sigmoid, rho_p: Any = 1.0,
                       rho_z: Any = 1.0, ff: Any = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(:func:`pi_output`, :func:`pi_rate`) with S_M1[gamma(L*s)] evaluated once.

    Parameters
    ----------
    s, z : array_like
        Controlled variable and integral state (scalars or (N,) arrays).
    g : mapping
        The gains ``kp``, ``kd``, ``L``, ``M1``, ``M2``, ``beta0``, ``beta1``,
        ``kappa`` (block params without namespace).
    alpha : Sigmoid
        The sigmoid of gamma (4).
    rho_p, rho_z, ff : array_like
        Proportional- and integral-path gains and feedforward.

    Returns
    -------
    u : numpy.ndarray
        The control of (13)/(19)/(23)/(32).
    dz : numpy.ndarray
        dz/dt.

    Raises
    ------
    KeyError
        If ``g`` lacks a gain.

    Examples
    --------
    >>> import robustpi as rp
    >>> from robustpi.laws import pi_output, pi_output_and_rate, pi_rate
    >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5)).as_params()
    >>> u, dz = pi_output_and_rate(0.01, 0.5, g, rp.ARCTAN)
    >>> bool(u == pi_output(0.01, 0.5, g, rp.ARCTAN) and dz == pi_rate(0.01, g, rp.ARCTAN))
    True
    """
    shaped = rho_p * proportional_term(s, g, alpha)
    return -g["kp"] * shaped + rho_z * _saturate(z, g["M2"]) + ff, -g["kd"] * shaped


def _output_and_rate(s: Any, z: Any, g: Mapping[str, Any], alpha: Sigmoid, rho_p: Any,
                     rho_z: Any) -> tuple[Any, Any]:
    """(:func:`pi_output`, :func:`pi_rate`) with S_M1[gamma(L*s)] evaluated once, operation for
    operation the numbers of the two (the rate's product as :func:`pi_rate` groups it, which
    :func:`pi_output_and_rate` does not); the discrete forms' step calls it once an instant."""
    P = proportional_term(s, g, alpha)
    return (-g["kp"] * (rho_p * P) + rho_z * _saturate(z, g["M2"]) + 0.0,
            -g["kd"] * rho_p * P)


def conditional_integration(dz: Any, z: Any, u: Any, M2: Any, rho_z: Any,
                            u_limits: tuple[float, float]) -> np.ndarray:
    r"""The integral's rate with anti-windup: dz/dt = 0 where integrating would wind up.

    Conditional integration (clamping [1]_, [2]_): the integral stops while its
    path to the plant is saturated and its rate drives it further in, at S_M2[z]
    or at the actuator limits (Notes).

    Parameters
    ----------
    dz : array_like
        dz/dt of the law (:func:`pi_rate`), scalar or (N,).
    z : array_like
        The integral state.
    u : array_like
        The control before the actuator limits.
    M2 : array_like
        The integral's saturation level.
    rho_z : array_like
        Gain of S_M2[z] in u.
    u_limits : (float, float)
        Actuator limits (low, high).

    Returns
    -------
    numpy.ndarray
        dz/dt, 0 where the integration is stopped.

    Raises
    ------
    ValueError
        If ``u_limits`` is not a pair.

    Notes
    -----
    Conditional integration is clamping in the sense of [1]_, Sec. 3.5, and
    [2]_, Ch. 3. The robust PI's integral reaches u through two saturations in
    series, S_M2[z] and the actuator limits, so z stops

    * where \|z\| >= M2 and z*dz > 0 (S_M2 is saturated: z has no effect on u), or
    * where the unlimited u is at or beyond a limit and rho_z*dz pushes it
      further out (the actuator is saturated).

    Chosen over back-calculation because it needs no tracking time constant
    and leaves the law exactly the paper's wherever neither saturation is
    active: in the band of Prop. 1-3 of [3]_ \|S_M2[z]\| <= r_bar < M2 by
    (14b), and a design whose \|u\| <= kp*rho*M1 + M2 lies within the limits
    never clips, so the ultimate bound (16) is unchanged. Where the limit does
    clip (a design that asks for more than the actuator gives), z holds its
    value instead of integrating the error of the clipped run-up, so after it
    the loop does not wait while z unwinds. Freezing z whenever the
    proportional path saturates (the other classical variant) was measured and
    rejected: on the DC-motor loop it slows the run-up, which the integral
    helps drive.

    References
    ----------
    .. [1] K. J. Astrom and T. Hagglund, *Advanced PID Control*, ISA, 2006.
    .. [2] A. Visioli, *Practical PID Control*, Springer, 2006.
    .. [3] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> import numpy as np
    >>> from robustpi.laws import conditional_integration
    >>> conditional_integration(np.array([1.0, 1.0, 1.0]), np.array([0.0, 3.0, 0.0]),
    ...                         np.array([0.0, 0.0, 30.0]), 2.0, 1.0, (-24.0, 24.0))
    array([1., 0., 0.])
    """
    lo, hi = u_limits
    dz = floats(dz)
    push = rho_z * dz
    stop = ((np.abs(z) >= M2) & (z * dz > 0)) | ((u >= hi) & (push > 0)) | (
        (u <= lo) & (push < 0))
    return np.where(stop, 0.0, dz)
