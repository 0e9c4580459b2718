"""Reference generators for tracking, with their derivatives for feedforward.

A reference block has no state and outputs ``r`` and its derivatives
``dr`` (and ``ddr``). Controllers built with ``reference=True`` take those
inputs, so ``control.interconnect`` connects them by name. Feeding the
derivative forward is what makes the tracking error obey the regulation
dynamics the paper analyses (paper notes 2 and 5).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import control as ct
import numpy as np

from ._params import local, namespaced, stack
from ._validation import callables, finite, mapping, positive
from .uncertainty import split_uncertain

__all__ = ["reference", "sinusoid", "step", "ramp", "REFERENCE_SIGNALS"]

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
        r(t), then dr/dt(t), d2r/dt2(t), ...: one or more functions (the
        chain controllers of order n track with r and its first n
        derivatives). ``p`` holds the block's params without namespace.
    params : mapping, optional
        Parameters of the signals, stored as ``"<name>.<key>"``.
    name : str, default "ref"
        Block name and params namespace.

    Returns
    -------
    control.NonlinearIOSystem
        No inputs, no states, outputs ``r`` (``dr``, ``ddr``, ``d3r``, ...),
        as many as ``signals``; the names are :data:`REFERENCE_SIGNALS`, then
        ``d3r``, ``d4r``, ... (those of
        :func:`robustpi.controllers.surfaces.reference_names`), the inputs of
        the controllers built with ``reference=True``.

    Raises
    ------
    ValueError
        If ``signals`` is not a sequence, holds no entry, or an entry is not
        callable; if ``params`` is not a mapping with
        string keys, or holds a string, bool, complex, None, NaN or inf value, or
        an UncertainReal (each named).

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> ref = rp.reference.reference([lambda t, p: p["a"] * t**2,
    ...                               lambda t, p: 2 * p["a"] * t], params={"a": 0.5})
    >>> ref.output_labels, ref.params
    (['r', 'dr'], {'ref.a': 0.5})
    >>> [float(v) for v in ref.output(2.0, [], [])]
    [2.0, 2.0]
    """
    signals = callables("signals", signals, minimum=1)
    values, uncertain = split_uncertain(name, mapping("params", params))
    if len(uncertain):
        raise ValueError(
            f"parameter 'params': a reference's params cannot be uncertain, got "
            f"{', '.join(uncertain.names)}"
        )
    return _block(lambda t, p: tuple(f(t, p) for f in signals), len(signals), values, name)


def _block(
    joint: Callable[[Any, dict], tuple], count: int, values: dict, name: str
) -> ct.NonlinearIOSystem:
    """The stateless block whose outputs are the ``count`` signals ``joint(t, p)`` returns.

    ``joint`` evaluates r and its derivatives together, so terms they share (sin and cos of
    one argument, the smoothed step) are computed once per call.
    """
    keys = tuple(values)

    def outfcn(t, x, u, params):
        return stack(*joint(t, local(params, name, keys))[:count])

    return ct.NonlinearIOSystem(
        None,
        outfcn,
        inputs=0,
        outputs=[REFERENCE_SIGNALS[k] if k < 3 else f"d{k}r" for k in range(count)],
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
    order : int from 0 to 64, default 1
        Highest derivative output: ``r`` only, ``r`` and ``dr``, or ``r``,
        ``dr`` and ``ddr`` (``order=2`` for the second-order controllers,
        which feed ddr forward), and so on (``order=n`` for the chain
        controllers of order n, outputs ``d3r``, ..., ``d{n}r``).
    name : str, default "ref"
        Block name and params namespace.

    Returns
    -------
    control.NonlinearIOSystem
        No inputs, no states, outputs ``r`` (``dr``, ``ddr``); params
        ``"<name>.amplitude"``, ``"<name>.omega"``, ``"<name>.phase"``,
        ``"<name>.offset"``.

    Raises
    ------
    ValueError
        If ``amplitude``, ``phase`` or ``offset`` is not a finite real number,
        ``omega`` is not finite and > 0, or ``order`` is not an integer
        from 0 to 64 (each named).

    Examples
    --------
    >>> import robustpi as rp
    >>> ref = rp.reference.sinusoid(1.0, 0.5, order=2)       # Example 1's sin(t/2)
    >>> ref.output_labels
    ['r', 'dr', 'ddr']
    >>> [round(float(v), 6) for v in ref.output(1.0, [], [])]   # sin, cos/2, -sin/4 at t/2
    [0.479426, 0.438791, -0.119856]
    """
    order = _order(order)
    values = {
        "amplitude": finite("amplitude", amplitude),
        "omega": positive("omega", omega),
        "phase": finite("phase", phase),
        "offset": finite("offset", offset),
    }

    def joint(t, p):
        arg = p["omega"] * t + p["phase"]
        sin = np.sin(arg)
        r = p["offset"] + p["amplitude"] * sin
        if order == 0:
            return (r,)
        cos = np.cos(arg)
        dr = p["amplitude"] * p["omega"] * cos
        if order <= 2:
            return r, dr, -p["amplitude"] * p["omega"] ** 2 * sin
        # d^k/dt^k of A*sin(arg) = A*w^k*(sin, cos, -sin, -cos)[k mod 4](arg)
        cycle = (sin, cos, -sin, -cos)
        return (r, dr, -p["amplitude"] * p["omega"] ** 2 * sin) + tuple(
            p["amplitude"] * p["omega"] ** k * cycle[k % 4] for k in range(3, order + 1))

    return _block(joint, order + 1, values, name)


_MAX_DERIVATIVE = 64
"""The highest derivative a sinusoid reference outputs: that of the chain of the highest order
(:data:`robustpi.plants.MAX_ORDER`)."""


def _order(order: Any, highest: int = _MAX_DERIVATIVE) -> int:
    ok = isinstance(order, (int, np.integer)) and not isinstance(order, bool)
    if not ok or not 0 <= order <= highest:
        allowed = "0, 1 or 2" if highest == 2 else f"an integer from 0 to {highest}"
        raise ValueError(f"parameter 'order' must be {allowed}, got {order!r}")
    return int(order)


def _smoothstep(t: Any, t0: Any, rise: Any) -> tuple[Any, Any, Any, Any]:
    """tau, s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 and its t-derivatives, tau = (t - t0)/rise.

    s rises from 0 to 1 on [t0, t0 + rise] with s' and s'' zero at both ends
    (the minimum-jerk profile), so r, dr/dt and d2r/dt2 are continuous.
    """
    tau = np.clip((t - t0) / rise, 0.0, 1.0)
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    ds = 30.0 * tau**2 * (1.0 - tau) ** 2 / rise
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / rise**2
    return tau, s, ds, dds


def step(
    amplitude: float = 1.0,
    *,
    t0: float = 0.0,
    rise: float = 1.0,
    offset: float = 0.0,
    order: int = 1,
    name: str = "ref",
) -> ct.NonlinearIOSystem:
    """A smoothed step: r rises from ``offset`` to ``offset + amplitude`` over ``rise`` seconds.

    r, dr/dt and d2r/dt2 are continuous, so the feedforward of the controllers
    never sees an impulse.

    Parameters
    ----------
    amplitude : float, default 1
        Height of the step.
    t0 : float, default 0
        Start of the rise.
    rise : float, default 1
        Duration of the rise, > 0.
    offset : float, default 0
        Value before the step.
    order : {0, 1, 2}, default 1
        Highest derivative output.
    name : str, default "ref"
        Block name and params namespace.

    Returns
    -------
    control.NonlinearIOSystem
        No inputs, no states, outputs ``r`` (``dr``, ``ddr``).

    Raises
    ------
    ValueError
        For a non-finite value, ``rise <= 0`` or a bad ``order`` (named).

    Notes
    -----
    r(t) = offset + amplitude*s((t - t0)/rise) with the quintic
    s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 on [0, 1] (0 before, 1 after), so
    r, dr/dt and d2r/dt2 are continuous and the feedforward of the
    controllers (paper notes 2 and 5) never sees an impulse. The peak
    slope is 1.875*amplitude/rise.

    Examples
    --------
    >>> ref = step(2.0, t0=1.0, rise=0.5)
    >>> [float(ref.output(t, [], [])[0]) for t in (0.0, 1.25, 2.0)]
    [0.0, 1.0, 2.0]
    """
    order = _order(order, 2)
    values = {
        "amplitude": finite("amplitude", amplitude),
        "t0": finite("t0", t0),
        "rise": positive("rise", rise),
        "offset": finite("offset", offset),
    }

    def joint(t, p):
        _, smooth, dsmooth, ddsmooth = _smoothstep(t, p["t0"], p["rise"])
        return (p["offset"] + p["amplitude"] * smooth, p["amplitude"] * dsmooth,
                p["amplitude"] * ddsmooth)

    return _block(joint, order + 1, values, name)


def ramp(
    slope: float = 1.0,
    *,
    t0: float = 0.0,
    rise: float = 1.0,
    offset: float = 0.0,
    order: int = 1,
    name: str = "ref",
) -> ct.NonlinearIOSystem:
    """A ramp whose slope rises smoothly from 0 to ``slope`` over ``rise`` seconds from ``t0``.

    r, dr/dt and d2r/dt2 are continuous (a sharp ramp would put an impulse into
    d2r/dt2).

    Parameters
    ----------
    slope : float, default 1
        Final slope of r.
    t0 : float, default 0
        Start of the ramp.
    rise : float, default 1
        Time over which the slope builds up, > 0.
    offset : float, default 0
        Value before the ramp.
    order : {0, 1, 2}, default 1
        Highest derivative output.
    name : str, default "ref"
        Block name and params namespace.

    Returns
    -------
    control.NonlinearIOSystem
        No inputs, no states, outputs ``r`` (``dr``, ``ddr``).

    Raises
    ------
    ValueError
        For a non-finite value, ``rise <= 0`` or a bad ``order`` (named).

    Notes
    -----
    dr/dt = slope*s((t - t0)/rise), the smoothed step of :func:`step`, so
    r(t) = offset + slope*rise*(5/2 tau^4 - 3 tau^5 + tau^6) on the rise and
    offset + slope*(t - t0 - rise/2) after it.

    Examples
    --------
    >>> ref = ramp(2.0, rise=1.0, order=1)
    >>> [round(float(v), 6) for v in ref.output(3.0, [], [])]
    [5.0, 2.0]
    """
    order = _order(order, 2)
    values = {
        "slope": finite("slope", slope),
        "t0": finite("t0", t0),
        "rise": positive("rise", rise),
        "offset": finite("offset", offset),
    }

    def joint(t, p):
        tau, smooth, dsmooth, _ = _smoothstep(t, p["t0"], p["rise"])
        during = p["rise"] * tau**4 * (2.5 - 3.0 * tau + tau**2)
        after = np.maximum(t - p["t0"] - p["rise"], 0.0)
        r = p["offset"] + p["slope"] * (during + after)
        return r, p["slope"] * smooth, p["slope"] * dsmooth

    return _block(joint, order + 1, values, name)
