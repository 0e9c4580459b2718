"""Reference generators for tracking, with their derivatives for feedforward.

A reference block has no state and outputs ``r`` and its derivatives
``dr`` (and ``ddr``). Controllers built with ``reference=True`` take those
inputs, so ``control.interconnect`` connects them by name. Feeding the
derivative forward is what makes the tracking error obey the regulation
dynamics the paper analyses (NOTES.md items 2 and 5).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import control as ct
import numpy as np

from ._params import local, namespaced, stack
from ._validation import finite, positive

__all__ = ["reference", "sinusoid", "REFERENCE_SIGNALS"]

REFERENCE_SIGNALS = ("r", "dr", "ddr")
"""Output names of a reference block: r, dr/dt, d2r/dt2."""

Signal = Callable[[float, Mapping[str, Any]], Any]


def reference(
    signals: Sequence[Signal],
    *,
    params: Mapping[str, Any] | None = None,
    name: str = "ref",
) -> ct.NonlinearIOSystem:
    """A stateless block that outputs a reference and its derivatives.

    Parameters
    ----------
    signals : sequence of callables ``f(t, p)``
        r(t), then dr/dt(t), then optionally d2r/dt2(t): one to three
        functions. ``p`` holds the block's params without namespace.
    params : mapping, optional
        Parameters of the signals, stored as ``"<name>.<key>"``.
    name : str, default "ref"
        Block name and params namespace.

    Returns
    -------
    control.NonlinearIOSystem
        No inputs, no states, outputs ``r`` (``dr``, ``ddr``).
    """
    signals = list(signals)
    if not 1 <= len(signals) <= 3 or not all(callable(f) for f in signals):
        raise ValueError("parameter 'signals' must be 1 to 3 callables f(t, p)")
    values = dict(params or {})
    keys = tuple(values)

    def outfcn(t, x, u, params):
        p = local(params, name, keys)
        return stack(*(f(t, p) for f in signals))

    return ct.NonlinearIOSystem(
        None,
        outfcn,
        inputs=0,
        outputs=list(REFERENCE_SIGNALS[: len(signals)]),
        params=namespaced(name, values),
        name=name,
    )


def sinusoid(
    amplitude: float = 1.0,
    omega: float = 1.0,
    *,
    phase: float = 0.0,
    offset: float = 0.0,
    order: int = 1,
    name: str = "ref",
) -> ct.NonlinearIOSystem:
    """Reference r(t) = offset + amplitude*sin(omega*t + phase) and derivatives.

    Example 1 of the paper tracks ``sinusoid(1.0, 0.5)``, i.e. sin(t/2).

    Parameters
    ----------
    amplitude, omega, phase, offset : float
        The sinusoid; ``omega`` > 0. Stored in params, so they can be
        overridden at simulation time.
    order : {0, 1, 2}, default 1
        Highest derivative output.
    name : str, default "ref"
        Block name.
    """
    if order not in (0, 1, 2):
        raise ValueError(f"parameter 'order' must be 0, 1 or 2, got {order!r}")
    values = {
        "amplitude": finite("amplitude", amplitude),
        "omega": positive("omega", omega),
        "phase": finite("phase", phase),
        "offset": finite("offset", offset),
    }

    def r(t, p):
        return p["offset"] + p["amplitude"] * np.sin(p["omega"] * t + p["phase"])

    def dr(t, p):
        return p["amplitude"] * p["omega"] * np.cos(p["omega"] * t + p["phase"])

    def ddr(t, p):
        return -p["amplitude"] * p["omega"] ** 2 * np.sin(p["omega"] * t + p["phase"])

    return reference([r, dr, ddr][: order + 1], params=values, name=name)
