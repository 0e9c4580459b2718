"""Builder shared by every robust PI controller block.

The controllers of the paper (``robust_pi``, and ``chain_pi`` with its cases
``sliding_pi`` and ``cascade_pi``) differ only in their controlled variable (a
:class:`~robustpi.controllers.surfaces.Surface`) and in the state-dependent
gains of the proportional and integral paths; the law itself is
:mod:`robustpi.laws`, and the block is assembled by
:func:`~robustpi.controllers._block.controller_block`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import control as ct

from ..blockinfo import declare
from ..gains import RobustPIGains
from ..laws import pi_output, pi_output_and_rate, pi_rate
from ._block import controller_block
from .surfaces import SignalFn, Surface

__all__ = ["pi_block"]


def pi_block(
    gains: RobustPIGains,
    *,
    name: str,
    surface: Surface,
    rho_p: SignalFn | None = None,
    rho_z: SignalFn | None = None,
    extra_params: Mapping[str, Any] | None = None,
    domains: Mapping[str, str] | None = None,
) -> ct.NonlinearIOSystem:
    """Build a robust PI block: u = -kp*rho_p*S_M1[gamma(L*s)] + rho_z*S_M2[z] + ff.

    Parameters
    ----------
    gains : RobustPIGains
        Nominal gains; stored in ``params`` as ``"<name>.kp"`` etc.
    name : str
        Block name, also the params namespace.
    surface : Surface
        The controlled variable s, the inputs and the feedforward ff.
    rho_p, rho_z : callable ``(signals, p) -> array``, optional
        Proportional-path and integral-path gains (1 if None); dz/dt =
        -kd*rho_p*S_M1[gamma(L*s)].
    extra_params : mapping, optional
        Additional block params (namespaced like the gains).
    domains : mapping of str to str, optional
        Domains of the extra params that are not positive gains (see
        :func:`~robustpi.controllers._block.controller_block`); gamma's
        ``beta1`` is nonnegative, every other gain positive.
    """
    if not isinstance(gains, RobustPIGains):
        raise ValueError(f"parameter 'gains' must be a RobustPIGains, got {gains!r}")
    alpha = gains.gamma.alpha

    def gp(sig, p):
        return 1.0 if rho_p is None else rho_p(sig, p)

    def gz(sig, p):
        return 1.0 if rho_z is None else rho_z(sig, p)

    def joint(s, z, sig, p):
        g = gp(sig, p)
        return pi_output_and_rate(s, z, p, alpha, g, g if rho_z is rho_p else gz(sig, p))

    sys = controller_block(
        name=name,
        surface=surface,
        law=lambda s, z, sig, p: pi_output(s, z, p, alpha, gp(sig, p), gz(sig, p)),
        rate=lambda s, sig, p: pi_rate(s, p, alpha, gp(sig, p)),
        state="z",
        values=gains.as_params() | dict(extra_params or {}),
        kind="robust_pi",
        domains={"beta1": "nonnegative"} | dict(domains or {}),
        joint=joint,
    )
    declare(sys, gains=gains)
    return sys
