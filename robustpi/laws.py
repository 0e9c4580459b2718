"""The robust PI law itself, defined once for every controller block.

All controllers of the paper share one structure,

    u    = -kp * rho_p * S_M1[gamma(L*s)] + rho_z * S_M2[z] + ff,
    dz/dt = -kd * rho_p * S_M1[gamma(L*s)],

where ``s`` is the controlled variable (y in (13), sigma in (23) and (32)),
``rho_p``/``rho_z`` are state-dependent gains (1 in (13); rho_u in (19);
rho_l in (23) and (32); rho_l and 1 in the Sec. 3.3 variant) and ``ff`` is a
known feedforward (a reference derivative, or the K_lambda*x cancellation of
NOTES.md item 6). The functions below broadcast over a trailing sample axis:
``s``, ``z`` and every gain may be scalars or arrays of shape (N,).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .nonlinearities import Sigmoid, gamma_value, sat

__all__ = ["pi_output", "pi_output_and_rate", "pi_rate", "proportional_term"]


def proportional_term(s: Any, g: Mapping[str, Any], alpha: Sigmoid) -> np.ndarray:
    """S_M1[gamma(L*s)], the saturated shaped error of (13)."""
    shaped = gamma_value(alpha, g["L"] * np.asarray(s), g["beta0"], g["beta1"], g["kappa"])
    return sat(shaped, g["M1"])


def pi_output(
    s: Any,
    z: Any,
    g: Mapping[str, Any],
    alpha: Sigmoid,
    rho_p: Any = 1.0,
    rho_z: Any = 1.0,
    ff: Any = 0.0,
) -> np.ndarray:
    """u = -kp*rho_p*S_M1[gamma(L*s)] + rho_z*S_M2[z] + ff ((13), (19), (23), (32))."""
    return pi_output_and_rate(s, z, g, alpha, rho_p, rho_z, ff)[0]


def pi_rate(s: Any, g: Mapping[str, Any], alpha: Sigmoid, rho_p: Any = 1.0) -> np.ndarray:
    """dz/dt = -kd*rho_p*S_M1[gamma(L*s)] ((13), (19), (23), (32))."""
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
    (ndarray, ndarray)
        u of (13)/(19)/(23)/(32) and dz/dt.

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
    return -g["kp"] * shaped + rho_z * sat(z, g["M2"]) + ff, -g["kd"] * shaped
