"""Simulating loops with a discontinuous (sign-based) right-hand side.

A sign() controller makes the closed-loop vector field discontinuous on
s = 0. Adaptive implicit solvers assume a smooth field: scipy's BDF and Radau
either report success with wrong results (a sign() loop has been seen ending
at position -125 instead of 1) or abort with "required step size is less
than spacing between numbers", and LSODA, which switches to BDF, grinds
through ever smaller steps (a 10 s first-order sign loop did not finish in
minutes). The explicit adaptive methods (RK45, RK23, DOP853) shrink their step
to the tolerance at every crossing and are slow and of unclear accuracy.

What is correct and predictable is a **fixed step**: with step h the sliding
motion is approximated by switching at most every step, |s| stays O(h) (sign
SMC: within k*h plus the perturbation's share) and trajectories converge to
the Filippov solution as h -> 0 (first order in h: the field is
discontinuous, so RK4 is not fourth order here; it is kept because the plant
part is smooth). :func:`simulate_fixed_step` does this for any python-control
system; :func:`robustpi.sampled.simulate_sampled` simulates the digital
implementation instead.

:func:`check_solver` is the guard used by :func:`robustpi.simulation.simulate`:
blocks marked ``sys.discontinuous = True`` (the sign-based baselines of
:mod:`robustpi.controllers.baselines`) are refused with BDF, Radau and LSODA
and draw a warning with the explicit adaptive methods.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any

import control as ct
import numpy as np

from .integrators import fixed_step

__all__ = [
    "REFUSED_METHODS",
    "DiscontinuityWarning",
    "is_discontinuous",
    "check_solver",
    "simulate_fixed_step",
    "closed_loop",
    "connect_by_name",
]

REFUSED_METHODS = ("BDF", "Radau", "LSODA")
"""Adaptive solvers that give wrong results, fail or stall on a sign() loop."""


class DiscontinuityWarning(RuntimeWarning):
    """An adaptive solver is used on a loop with a discontinuous block."""


def is_discontinuous(sys: Any) -> bool:
    """True if ``sys`` or any block inside it has ``discontinuous = True``."""
    if getattr(sys, "discontinuous", False):
        return True
    return any(is_discontinuous(sub) for sub in getattr(sys, "syslist", ()) or ())


def _discontinuous_names(sys: Any) -> list[str]:
    names = [sys.name] if getattr(sys, "discontinuous", False) else []
    for sub in getattr(sys, "syslist", ()) or ():
        names += _discontinuous_names(sub)
    return names


def check_solver(sys: Any, method: str) -> None:
    """Refuse or warn about an adaptive ``method`` on a discontinuous loop.

    Raises
    ------
    ValueError
        For BDF, Radau and LSODA (:data:`REFUSED_METHODS`).

    Warns
    -----
    DiscontinuityWarning
        For any other adaptive method.
    """
    if not is_discontinuous(sys):
        return
    blocks = ", ".join(_discontinuous_names(sys))
    advice = (
        "use robustpi.discontinuous.simulate_fixed_step (fixed-step RK4/Euler) or "
        "robustpi.sampled.simulate_sampled"
    )
    if method in REFUSED_METHODS:
        raise ValueError(
            f"method={method!r} on a loop with discontinuous block(s) {blocks}: scipy's BDF and "
            f"Radau report success with wrong results or fail on sign(), LSODA stalls; {advice}"
        )
    warnings.warn(
        f"adaptive method {method!r} on a loop with discontinuous block(s) {blocks}: the step "
        f"collapses at every switching and accuracy is not controlled; {advice}",
        DiscontinuityWarning,
        stacklevel=3,
    )


def simulate_fixed_step(
    sys: ct.NonlinearIOSystem,
    timepts: Any,
    initial_state: Any = 0.0,
    *,
    inputs: Any = 0.0,
    params: Mapping[str, Any] | None = None,
    dt: float | None = None,
    method: str = "rk4",
) -> ct.TimeResponseData:
    """Integrate a continuous-time system with a fixed step (RK4 or forward Euler).

    Parameters
    ----------
    sys : control.NonlinearIOSystem
        A block or interconnection (continuous time).
    timepts : array_like
        Increasing output times; integration starts at timepts[0].
    initial_state : array_like
        Initial state (a scalar is broadcast).
    inputs : array_like, default 0
        External inputs: a scalar, an (m,) constant or an (m, len(timepts))
        array interpolated linearly.
    params : mapping, optional
        Parameter overrides.
    dt : float, optional
        Largest step; each output interval is split into equal steps no
        longer than ``dt``. Default: the smallest output interval.
    method : {"rk4", "euler"}
        Classical RK4 or forward Euler.

    Returns
    -------
    control.TimeResponseData

    Raises
    ------
    ValueError
        For bad arguments; RuntimeError if the state becomes non-finite.
    """
    if method not in ("rk4", "euler"):
        raise ValueError(f"parameter 'method' must be 'rk4' or 'euler', got {method!r}")
    t_out = np.asarray(timepts, dtype=float)
    if t_out.ndim != 1 or t_out.size < 2 or not np.all(np.diff(t_out) > 0):
        raise ValueError("parameter 'timepts' must be an increasing 1-D array of >= 2 times")
    if not sys.isctime():
        raise ValueError(f"system {sys.name} is not continuous-time")
    h_max = float(np.min(np.diff(t_out))) if dt is None else float(dt)
    if not (np.isfinite(h_max) and h_max > 0):
        raise ValueError(f"parameter 'dt' must be positive and finite, got {dt!r}")
    n, m = sys.nstates, sys.ninputs
    x = np.broadcast_to(np.asarray(initial_state, dtype=float), (n,)).astype(float).copy()
    u_arr = np.asarray(inputs, dtype=float)
    if u_arr.ndim == 2:
        if u_arr.shape != (m, t_out.size):
            raise ValueError(f"parameter 'inputs' must have shape ({m}, {t_out.size})")

        def ufun(t):
            return np.array([np.interp(t, t_out, row) for row in u_arr])
    else:
        const = np.broadcast_to(u_arr, (m,)).astype(float)

        def ufun(t):
            return const

    sys._update_params(dict(params or {}))
    rhs, out = sys._rhs, sys._out

    states = fixed_step(lambda t, xs: rhs(t, xs, ufun(t)), t_out, x, h_max, method)
    bad = np.flatnonzero(~np.all(np.isfinite(states), axis=0))
    if bad.size:
        raise RuntimeError(
            f"fixed-step simulation of {sys.name} diverged at t = {t_out[bad[0]]:g}"
        )
    uu = np.stack([ufun(t) for t in t_out], axis=-1).reshape(m, t_out.size)
    outputs = np.stack(
        [out(t, states[:, i], uu[:, i]) for i, t in enumerate(t_out)], axis=-1
    ).reshape(sys.noutputs, t_out.size)
    return ct.TimeResponseData(
        t_out,
        outputs,
        states,
        uu,
        output_labels=sys.output_labels,
        state_labels=sys.state_labels,
        input_labels=sys.input_labels,
        sysname=sys.name,
        params=dict(params or {}),
        title=f"Fixed-step ({method}, h <= {h_max:g}) response of {sys.name}",
        issiso=sys.issiso(),
        plot_inputs=m > 0,
    )


def connect_by_name(
    plant: ct.NonlinearIOSystem,
    controller: ct.NonlinearIOSystem,
    reference: ct.NonlinearIOSystem | None = None,
) -> list[int]:
    """Check the name-based wiring of a loop; return the controller outputs feeding the plant.

    Every controller input must be a plant output or a reference output, and
    every plant input a controller output; the reference must be stateless.

    Raises
    ------
    ValueError
        Naming the signal that has no source.
    """
    ref_labels = list(reference.output_labels) if reference is not None else []
    if reference is not None and reference.nstates:
        raise ValueError("parameter 'reference' must be a stateless block")
    for name in controller.input_labels:
        if name not in plant.output_labels and name not in ref_labels:
            raise ValueError(
                f"controller input {name!r} is neither a plant output {plant.output_labels} "
                f"nor a reference output {ref_labels}"
            )
    for name in plant.input_labels:
        if name not in controller.output_labels:
            raise ValueError(
                f"plant input {name!r} is not a controller output {controller.output_labels}"
            )
    return [controller.output_labels.index(n) for n in plant.input_labels]


def closed_loop(
    plant: ct.NonlinearIOSystem,
    controller: ct.NonlinearIOSystem,
    reference: ct.NonlinearIOSystem | None = None,
    *,
    name: str = "loop",
) -> ct.NonlinearIOSystem:
    """The feedback loop of a strictly proper plant and a controller, as one block.

    Equivalent to ``control.interconnect([reference, plant, controller],
    inplist=[])`` with signals connected by name (:func:`connect_by_name`),
    but evaluated directly: reference outputs, plant outputs (which must not
    depend on u), controller output, then both update functions, once per
    right-hand-side call. That makes fixed-step simulation of sign() loops
    (:func:`simulate_fixed_step`) about ten times faster than through
    ``interconnect``, whose static-I/O iteration evaluates every output
    function several times per call.

    Returns
    -------
    control.NonlinearIOSystem
        No inputs; states ``<plant>_<state>`` then ``<ctrl>_<state>``;
        outputs the plant outputs, the reference outputs and the controller
        outputs; ``discontinuous`` copied from the controller; params of all
        blocks merged (namespaced keys).
    """
    u_index = connect_by_name(plant, controller, reference)
    n, nc = plant.nstates, controller.nstates
    ref_labels = list(reference.output_labels) if reference is not None else []
    plant_out = list(plant.output_labels)
    blocks = [plant, controller] + ([reference] if reference is not None else [])
    merged: dict[str, Any] = {}
    for b in blocks:
        merged |= b.params
    probe = np.zeros(n)
    y0 = np.asarray(plant.outfcn(0.0, probe, np.zeros(plant.ninputs), merged), dtype=float)
    y1 = np.asarray(plant.outfcn(0.0, probe, np.ones(plant.ninputs), merged), dtype=float)
    if not np.array_equal(y0, y1):
        raise ValueError(f"plant {plant.name} has direct feedthrough (its outputs depend on u)")
    sources = []
    for label in controller.input_labels:
        sources.append(("y", plant_out.index(label)) if label in plant_out
                       else ("r", ref_labels.index(label)))
    empty = np.zeros(0)

    def signals(t, x, params):
        xp = x[:n]
        yp = np.asarray(plant.outfcn(t, xp, empty, params), dtype=float)
        rv = (np.asarray(reference.outfcn(t, empty, empty, params), dtype=float)
              if reference is not None else empty)
        uc_in = np.stack([yp[i] if kind == "y" else rv[i] for kind, i in sources])
        xc = x[n:]
        uc = np.asarray(controller.outfcn(t, xc, uc_in, params), dtype=float)
        return xp, xc, yp, rv, uc_in, uc

    def updfcn(t, x, u, params):
        xp, xc, yp, rv, uc_in, uc = signals(t, x, params)
        dxp = np.asarray(plant.updfcn(t, xp, uc[u_index], params), dtype=float)
        if not nc:
            return dxp
        dxc = np.asarray(controller.updfcn(t, xc, uc_in, params), dtype=float)
        return np.concatenate([dxp, dxc])

    def outfcn(t, x, u, params):
        xp, xc, yp, rv, uc_in, uc = signals(t, x, params)
        return np.concatenate([yp, rv, uc])

    sys = ct.NonlinearIOSystem(
        updfcn,
        outfcn,
        inputs=0,
        outputs=plant_out + ref_labels + list(controller.output_labels),
        states=[f"{plant.name}_{s}" for s in plant.state_labels]
        + [f"{controller.name}_{s}" for s in controller.state_labels],
        params=merged,
        name=name,
    )
    sys.discontinuous = bool(getattr(controller, "discontinuous", False))
    return sys
