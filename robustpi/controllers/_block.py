"""The one builder behind every controller block of the package.

A controller block computes a controlled variable s from its inputs (a
:class:`~robustpi.controllers.surfaces.Surface`), then::

    u     = gain * law(s, x, signals, p) + feedforward(signals, p)
    dx/dt = gain * rate(s, signals, p)            (if the block has a state)

with ``gain(signals, p)`` an optional state-dependent multiplier. The update
and output functions are pure and broadcast over a trailing sample axis; the
params are namespaced ``"<name>.<key>"``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import control as ct

from .._params import local, namespaced, stack
from .._validation import declare_domains
from ..blockinfo import declare
from .surfaces import SignalFn, Surface

__all__ = ["controller_block"]

Law = Callable[[Any, Any, Mapping[str, Any], Mapping[str, Any]], Any]
"""law(s, x, signals, p): the control before gain and feedforward."""

Rate = Callable[[Any, Mapping[str, Any], Mapping[str, Any]], Any]
"""rate(s, signals, p): the state derivative before gain."""


def controller_block(
    *,
    name: str,
    surface: Surface,
    law: Law,
    rate: Rate | None,
    state: str | None,
    values: Mapping[str, Any],
    gain: SignalFn | None = None,
    discontinuous: bool = False,
    kind: str = "",
    domains: Mapping[str, str] | None = None,
    joint: Callable[..., tuple[Any, Any]] | None = None,
) -> ct.NonlinearIOSystem:
    """Assemble u = gain*law(s, x, sig, p) + ff, dx/dt = gain*rate(s, sig, p).

    Parameters
    ----------
    name : str
        Block name and params namespace.
    surface : Surface
        Inputs, s(signals, p) and feedforward; its params are added to
        ``values``.
    law, rate : callable
        The control law and the state's rate (``rate=None`` for a static law).
    state : str or None
        State name (None for a static law).
    values : mapping
        The block's params (unprefixed).
    gain : callable ``gain(signals, p)``, optional
        Multiplier of law and rate.
    discontinuous : bool
        Whether the right-hand side contains sign(); stored as
        ``sys.info.discontinuous`` for :func:`robustpi.simulation.simulate`.
    kind : str
        Short label stored as ``sys.info.kind``.
    domains : mapping of str to str, optional
        Domains (:data:`robustpi._validation.DOMAINS`) of some unprefixed
        params; every other param is a gain and must be ``"positive"``. The
        simulation front door checks overrides and samples against them.
    joint : callable ``joint(s, x, signals, p) -> (law, rate)``, optional
        Both ``law`` and ``rate`` from one evaluation of their common terms
        (the saturated shaped error of the PI law). The block then also gets
        ``sys.info.output_and_update(t, x, u, params) -> (y, dx)``, which the
        engine calls instead of the output and update functions separately.
        It must equal ``(outfcn(...), updfcn(...))``; python-control itself
        keeps using the two functions.
    """
    if gain is not None and not callable(gain):
        raise ValueError(f"parameter 'gain' must be callable gain(signals, p), got {gain!r}")
    if not isinstance(name, str) or not name:
        raise ValueError(f"parameter 'name' must be a non-empty string, got {name!r}")
    inputs = list(surface.inputs)
    params = dict(values) | surface.params
    keys = tuple(params)
    s_of, ff = surface.value, surface.feedforward

    def signals(u):
        return {n: u[i] for i, n in enumerate(inputs)}

    def outfcn(t, x, u, params):
        p = local(params, name, keys)
        sig = signals(u)
        out = law(s_of(sig, p), x[0] if state is not None else None, sig, p)
        if gain is not None:
            out = gain(sig, p) * out
        if ff is not None:
            out = out + ff(sig, p)
        return stack(out)

    updfcn = None
    if rate is not None:
        def updfcn(t, x, u, params):
            p = local(params, name, keys)
            sig = signals(u)
            dx = rate(s_of(sig, p), sig, p)
            return stack(dx if gain is None else gain(sig, p) * dx)

    output_and_update = None
    if joint is not None and rate is not None:
        def output_and_update(t, x, u, params):
            p = local(params, name, keys)
            sig = signals(u)
            out, dx = joint(s_of(sig, p), x[0], sig, p)
            if gain is not None:
                g = gain(sig, p)
                out, dx = g * out, g * dx
            if ff is not None:
                out = out + ff(sig, p)
            return stack(out), stack(dx)

    kwargs: dict[str, Any] = {"states": [state]} if state is not None else {}
    sys = ct.NonlinearIOSystem(
        updfcn, outfcn, inputs=inputs, outputs=["u"], params=namespaced(name, params),
        name=name, **kwargs,
    )
    declare(sys, kind=kind, discontinuous=discontinuous, output_and_update=output_and_update)
    doms = {key: "positive" for key in keys} | dict(domains or {})
    declare_domains(sys, {f"{name}.{key}": dom for key, dom in doms.items()})
    return sys
