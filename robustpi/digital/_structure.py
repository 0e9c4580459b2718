"""The anatomy of a controller block (what :func:`discretize` and the C export need),
and the :class:`Discretization` record a discrete block carries.

Every controller block of the package is assembled by
:func:`robustpi.controllers._block.controller_block` from a surface (the
controlled variable s and a feedforward), a law, a rate and an optional gain;
the robust PI family (:func:`robustpi.controllers._pi_block.pi_block`) puts its
proportional-path and integral-path gains rho_p, rho_z inside the law. The
block keeps those pieces in the closures of its update and output functions;
:func:`anatomy` reads them back (and refuses anything that was not built
that way), so the discrete forms call the very functions the continuous
block calls.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import control as ct

from ..blockinfo import info
from ..nonlinearities import Sigmoid
from .sensing import Measurement

__all__ = ["Anatomy", "Discretization", "anatomy", "KINDS"]

KINDS = ("robust_pi", "sign_smc", "boundary_layer_smc", "super_twisting", "twisting", "linear_pi")
"""The controller kinds (``sys.info.kind``) of the package."""


@dataclass(frozen=True)
class Anatomy:
    """The pieces a controller block is made of (see the module docstring).

    Attributes
    ----------
    name, kind : str
        Block name (the params namespace) and ``sys.info.kind``.
    inputs : tuple of str
        Input names, in order.
    keys : tuple of str
        Unprefixed param keys.
    state : str or None
        State name.
    surface : callable ``s(signals, p)``
    feedforward : callable ``ff(signals, p)`` or None
    law : callable ``law(s, x, signals, p)``
    rate : callable ``rate(s, signals, p)`` or None
    gain : callable ``gain(signals, p)`` or None
        The outer multiplier of law and rate (baselines).
    rho_p, rho_z : callable ``(signals, p)`` or None
        Proportional- and integral-path gains of the robust PI family.
    alpha : Sigmoid or None
        The sigmoid of gamma (robust PI family).
    """

    name: str
    kind: str
    inputs: tuple[str, ...]
    keys: tuple[str, ...]
    state: str | None
    surface: Callable[..., Any]
    feedforward: Callable[..., Any] | None
    law: Callable[..., Any]
    rate: Callable[..., Any] | None
    gain: Callable[..., Any] | None
    rho_p: Callable[..., Any] | None
    rho_z: Callable[..., Any] | None
    alpha: Sigmoid | None

    def signals(self, u: Any) -> dict[str, Any]:
        """The inputs by name: ``u`` has shape (m,) or (m, N)."""
        return {n: u[i] for i, n in enumerate(self.inputs)}

    def path_gains(self, sig: Any, p: Any) -> tuple[Any, Any]:
        """(rho_p, rho_z) of the robust PI family, or (gain, gain) of a baseline (1 if None)."""
        if self.kind == "robust_pi":
            return (_call(self.rho_p, sig, p), _call(self.rho_z, sig, p))
        g = _call(self.gain, sig, p)
        return g, g


def _call(fn: Callable[..., Any] | None, sig: Any, p: Any) -> Any:
    return 1.0 if fn is None else fn(sig, p)


def _nonlocals(fn: Any) -> dict[str, Any]:
    return dict(inspect.getclosurevars(fn).nonlocals) if callable(fn) else {}


def anatomy(ctrl: Any, what: str = "ctrl") -> Anatomy:
    """Read the pieces of a controller block built by ``controller_block``.

    Parameters
    ----------
    ctrl : control.NonlinearIOSystem
        A continuous-time controller block of :mod:`robustpi.controllers`.
    what : str
        Parameter name used in error messages.

    Returns
    -------
    Anatomy

    Raises
    ------
    ValueError
        If ``ctrl`` is not a continuous-time controller block of the package.
    """
    if not isinstance(ctrl, ct.NonlinearIOSystem):
        raise ValueError(f"parameter '{what}' must be a robustpi controller block, got {ctrl!r}")
    if getattr(ctrl, "discretization", None) is not None or not ctrl.isctime(strict=True):
        raise ValueError(
            f"parameter '{what}' must be a continuous-time block; {ctrl.name} is already "
            f"discrete (dt = {ctrl.dt})"
        )
    kind = info(ctrl).kind
    out = getattr(ctrl, "outfcn", None)
    if kind not in KINDS or getattr(out, "__qualname__", "") != "controller_block.<locals>.outfcn":
        raise ValueError(
            f"parameter '{what}' must be a controller block of robustpi.controllers "
            f"(robust_pi, sliding_pi, cascade_pi, chain_pi or a baseline), got {ctrl!r}"
        )
    env = _nonlocals(out)
    upd = _nonlocals(ctrl.updfcn)
    law = env["law"]
    rho_p = rho_z = None
    alpha = None
    if kind == "robust_pi":
        inner = _nonlocals(law)
        alpha = inner["alpha"]
        rho_p = _nonlocals(inner["gp"]).get("rho_p")
        rho_z = _nonlocals(inner["gz"]).get("rho_z")
    return Anatomy(
        name=env["name"],
        kind=kind,
        inputs=tuple(ctrl.input_labels),
        keys=tuple(env["keys"]),
        state=env["state"],
        surface=env["s_of"],
        feedforward=env["ff"],
        law=law,
        rate=upd.get("rate"),
        gain=env["gain"],
        rho_p=rho_p,
        rho_z=rho_z,
        alpha=alpha,
    )


@dataclass(frozen=True)
class Discretization:
    """How a discrete block was made (``sys.discretization``).

    A record that :func:`robustpi.digital.discretize` attaches to the block it returns, after
    checking every value; the constructor stores its values as given.

    Parameters
    ----------
    method : {"explicit", "implicit"}
        The discretisation method (:data:`METHODS`).
    Ts : float
        Sample period [s].
    b_hat : float
        Nominal input gain of the implicit prediction (1 if not given).
    max_iter : int
        Iteration bound of the implicit root solve.
    estimate_disturbance : bool
        Whether the implicit prediction includes the one-step disturbance estimate.
    u_limits : (float, float) or None
        Actuator limits (low, high), None for none.
    measurement : Measurement
        Noise and quantisation of the measured inputs.
    source : control.NonlinearIOSystem
        The continuous-time block.

    Raises
    ------
    TypeError
        When a field is missing (every field is required; the values are not
        checked here but by :func:`robustpi.digital.discretize`, which raises ValueError).

    Examples
    --------
    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(kp=3, kd=1, L=50, M1=3, M2=2,
    ...                      gamma=rp.Gamma(rp.ARCTAN, 1.0, 1.0, 0.5))
    >>> d = rp.digital.discretize(rp.controllers.robust_pi(g), 0.01, u_limits=4)
    >>> rec = d.discretization
    >>> rec.method, rec.Ts, rec.b_hat, rec.u_limits, bool(rec.measurement)
    ('explicit', 0.01, 1.0, (-4.0, 4.0), False)
    """

    method: str
    Ts: float
    b_hat: float
    max_iter: int
    estimate_disturbance: bool
    u_limits: tuple[float, float] | None
    measurement: Measurement
    source: Any
