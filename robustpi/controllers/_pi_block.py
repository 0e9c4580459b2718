"""Builder shared by every robust PI controller block.

Each public controller factory (``robust_pi``, and the second-order and
cascade controllers) differs only in how it computes the controlled variable
``s`` from its inputs, its state-dependent gains and its feedforward. This
module turns those three choices into a :class:`control.NonlinearIOSystem`
whose update and output functions are pure and broadcast over a trailing
sample axis.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import control as ct
import numpy as np

from .._params import local, namespaced, stack
from ..gains import GAIN_KEYS, RobustPIGains
from ..laws import pi_output, pi_rate

__all__ = ["pi_block", "Signals"]

Signals = Mapping[str, Any]
"""Block inputs by name (each a scalar or an (N,) array) plus local params."""

SignalFn = Callable[[Signals, Mapping[str, Any]], Any]


def pi_block(
    gains: RobustPIGains,
    *,
    name: str,
    inputs: Sequence[str],
    surface: SignalFn,
    rho_p: SignalFn | None = None,
    rho_z: SignalFn | None = None,
    feedforward: SignalFn | None = None,
    extra_params: Mapping[str, Any] | None = None,
    state: str = "z",
    output: str = "u",
) -> ct.NonlinearIOSystem:
    """Build a robust PI block around the law of :mod:`robustpi.laws`.

    Parameters
    ----------
    gains : RobustPIGains
        Nominal gains; stored in ``params`` as ``"<name>.kp"`` etc.
    name : str
        Block name, also the params namespace.
    inputs : sequence of str
        Input signal names.
    surface, rho_p, rho_z, feedforward : callable ``(signals, p) -> array``
        Controlled variable s, proportional-path gain, integral-path gain and
        feedforward. ``signals`` maps input names to values; ``p`` holds the
        block's params without namespace. ``None`` means 1 (gains) or 0
        (feedforward).
    extra_params : mapping, optional
        Additional block params (namespaced like the gains).
    """
    if not isinstance(gains, RobustPIGains):
        raise ValueError(f"parameter 'gains' must be a RobustPIGains, got {gains!r}")
    alpha = gains.gamma.alpha
    extra = dict(extra_params or {})
    keys = tuple(GAIN_KEYS) + tuple(extra)
    inputs = list(inputs)
    one = lambda sig, p: 1.0  # noqa: E731
    zero = lambda sig, p: 0.0  # noqa: E731
    rho_p = rho_p or one
    rho_z = rho_z or one
    feedforward = feedforward or zero

    def signals(u: np.ndarray) -> dict[str, Any]:
        return {n: u[i] for i, n in enumerate(inputs)}

    def updfcn(t: float, x: np.ndarray, u: np.ndarray, params: Mapping[str, Any]) -> np.ndarray:
        p = local(params, name, keys)
        sig = signals(u)
        return stack(pi_rate(surface(sig, p), p, alpha, rho_p(sig, p)))

    def outfcn(t: float, x: np.ndarray, u: np.ndarray, params: Mapping[str, Any]) -> np.ndarray:
        p = local(params, name, keys)
        sig = signals(u)
        return stack(
            pi_output(
                surface(sig, p), x[0], p, alpha, rho_p(sig, p), rho_z(sig, p), feedforward(sig, p)
            )
        )

    sys = ct.NonlinearIOSystem(
        updfcn,
        outfcn,
        inputs=inputs,
        outputs=[output],
        states=[state],
        params=namespaced(name, gains.as_params() | extra),
        name=name,
    )
    sys.gains = gains
    return sys
