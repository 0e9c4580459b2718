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

__all__ = ["proportional_term", "pi_output", "pi_rate"]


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
    return -g["kp"] * rho_p * proportional_term(s, g, alpha) + rho_z * sat(z, g["M2"]) + ff


def pi_rate(s: Any, g: Mapping[str, Any], alpha: Sigmoid, rho_p: Any = 1.0) -> np.ndarray:
    """dz/dt = -kd*rho_p*S_M1[gamma(L*s)] ((13), (19), (23), (32))."""
    return -g["kd"] * rho_p * proportional_term(s, g, alpha)
