"""What the C export reads from a controller block: its formulas, traced from its own functions.

The controlled variable s, the feedforward, the path gains rho_p, rho_z and the law of a
controller block are the numpy functions it was built from
(:func:`robustpi.digital._structure.anatomy`: the surface of
:mod:`robustpi.controllers.surfaces`, the rho_l of the controller or a user's own callable,
the law of :mod:`robustpi.laws` or of the baseline). :func:`expressions` calls each of them
once on symbolic inputs ``i_<input>`` and params ``p-><key>``
(:mod:`robustpi.ensemble._trace`), all into one graph so that what they share (the tracking
errors e_i = x_i - r^(i-1), say) is computed once, and
:mod:`robustpi.codegen._cexpr` writes the graph as C in numpy's operation order. Whatever
traces exports; a callable that does not (a Python branch on a value, ``float()``, Python
math) is refused with the tracer's reason and the function where it stopped.

:func:`self_check` evaluates the traced graph with numpy against the block's own functions at
random points before anything is written, so a function whose trace is not what it computes
on arrays is refused rather than exported wrongly.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..digital._structure import Anatomy
from ..ensemble._trace import Graph, Node, Sym
from ..laws import _output_and_rate, conditional_integration, proportional_term
from ..nonlinearities import _saturate
from ._cexpr import C_KEYWORDS, CMath, CText, Traced, emit, evaluate, trace

__all__ = ["Expressions", "expressions", "self_check"]

def _refuse(what: str) -> ValueError:
    return ValueError(f"cannot export this block to C: {what}")


@dataclass(frozen=True)
class Expressions:
    """The traced formulas of a controller block: outputs ``s``, ``ff`` (if any) and, for the
    robust PI family, the path gains ``rho_p``, ``rho_z``, the law ``u_law`` at ``q`` (state
    ``s-><state>``) and ``z_rate``; for a baseline its ``law`` at ``q``, ``rate`` (if it has a
    state) and ``gain`` (if it has one). ``calls`` are the nodes written as helper calls."""

    traced: Traced
    calls: dict[str, tuple[Any, str]]

    def c(self, m: CMath, name: str) -> tuple[list[str], list[str], dict[str, CText]]:
        """(declarations of the locals before q, those after q, C expression of each output).

        The locals that depend on ``q`` (or the state) of a baseline's law go after the step
        has declared q."""
        r = f"{name}_real"

        def leaf(key: Any) -> str:
            if key[0] in ("U_MIN", "U_MAX"):
                return f"{name.upper()}_{key[0]}"
            return {"i": "i_", "p": "p->"}[key[0]] + key[1] if len(key) == 2 else key[0]

        calls = {node.id: f"{name}_{h}({args})" for h, (node, args) in self.calls.items()
                 if isinstance(node, Node)}
        lets, out = emit(self.traced, m, leaf, name, late=lambda key: len(key) == 1,
                         calls=calls)
        decl = [(f"    const {r if k == 'real' else 'int'} {v} = {e};", late)
                for k, v, e, late in lets]
        return [d for d, late in decl if not late], [d for d, late in decl if late], out


def expressions(an: Anatomy, fixed: dict[str, float] | None = None,
                u_limits: tuple[float, float] | None = None) -> Expressions:
    """Trace the block's s, ff, path gains and law (:class:`Expressions`) into one graph.

    Parameters
    ----------
    an : Anatomy
        The block's pieces.
    fixed : dict, optional
        Params compiled in as constants (kappa of (4) in ``KAPPA_FORMS``); the others are
        the fields ``p-><key>``.
    u_limits : (float, float), optional
        The discrete block's actuator limits (the anti-windup of the robust PI law).

    Raises
    ------
    ValueError
        If a function does not trace (the message names it, where it stopped and why), or a
        param key is not a C identifier.
    """
    fixed = dict(fixed or {})
    for k in an.keys:
        if not re.fullmatch(r"[A-Za-z_]\w*", k) or k in C_KEYWORDS:
            raise _refuse(f"the param {k!r} is not a C identifier (a field of NAME_params)")
    g = Graph()
    sig = {n: g.leaf(("i", n)) for n in an.inputs}
    p = {k: fixed[k] if k in fixed else g.leaf(("p", k)) for k in an.keys}
    roots: dict[str, Any] = {"s": trace(g, "the controlled variable s", an.surface, sig, p)}
    if an.feedforward is not None:
        roots["ff"] = trace(g, "the feedforward", an.feedforward, sig, p)
    calls: dict[str, tuple[Any, str]] = {}
    if an.kind == "robust_pi":
        for key, fn in (("rho_p", an.rho_p), ("rho_z", an.rho_z)):
            roots[key] = 1.0 if fn is None else trace(g, f"the path gain {key} (rho_l, rho_u)",
                                                       fn, sig, p)
        _pi_law(g, an, p, roots, calls, u_limits)
    else:  # a baseline: its law at q (the controlled variable, or the implicit form's root)
        state = None if an.state is None else g.leaf((f"s->{an.state}",))
        roots["law"] = trace(g, f"the {an.kind} law", an.law, g.leaf(("q",)), state, sig, p)
        if an.rate is not None:
            roots["rate"] = trace(g, f"the {an.kind} rate", an.rate, g.leaf(("q",)), sig, p)
        if an.gain is not None:
            roots["gain"] = trace(g, "the gain", an.gain, sig, p)
    return Expressions(Traced(g, roots), calls)


def _pi_law(g: Graph, an: Anatomy, p: dict[str, Any], roots: dict[str, Any],
            calls: dict[str, tuple[Any, str]], u_limits: tuple[float, float] | None) -> None:
    """The robust PI law at ``q`` (s, or the implicit root): roots ``u_law`` (u before the
    limits) and ``z_rate`` (dz/dt, with the anti-windup when limited).

    The functions the discrete block calls: :func:`robustpi.laws._output_and_rate` plus the
    feedforward, :func:`robustpi.laws.conditional_integration`. P(q) = S_M1[gamma(L*q)] and
    S_M2[z] are the helpers ``NAME_prop`` and ``NAME_sat`` (the same nodes, traced first).
    """
    q, z = g.leaf(("q",)), g.leaf((f"s->{an.state}",))
    calls["prop"] = (trace(g, f"P(s) = S_M1[gamma(L*s)] with {an.alpha!r}", proportional_term,
                           q, p, an.alpha), "q, p")
    calls["sat"] = (trace(g, "S_M2[z]", _saturate, z, p["M2"]), f"s->{an.state}, p->M2")
    def sym(v: Any) -> Any:  # a traced output as an operand of further numpy code
        return Sym(g, v) if isinstance(v, Node) else v

    rho_p, rho_z, ff = (sym(v) for v in (roots["rho_p"], roots["rho_z"], roots.get("ff", 0.0)))
    roots["u_law"] = trace(g, "the robust PI law", lambda: _output_and_rate(
        q, z, p, an.alpha, rho_p, rho_z)[0] + ff)
    dz = trace(g, "the robust PI rate", lambda: _output_and_rate(q, z, p, an.alpha, rho_p,
                                                                 rho_z)[1])
    if u_limits is not None:
        limits = (g.leaf(("U_MIN",)), g.leaf(("U_MAX",)))
        dz = trace(g, "the anti-windup", conditional_integration, sym(dz), z,
                   sym(roots["u_law"]), p["M2"], rho_z, limits)
    roots["z_rate"] = dz


def self_check(an: Anatomy, ex: Expressions, params: dict[str, Any],
               u_limits: tuple[float, float] | None = None, trials: int = 64) -> None:
    """Compare the traced graph (evaluated by numpy) with the block's functions at random points.

    Raises
    ------
    ValueError
        If an output differs from the Python function by more than 1e-13 relative (the
        function computes something other than its trace on arrays).
    """
    rng = np.random.default_rng(12345)
    p = {k: params[f"{an.name}.{k}"] for k in an.keys}
    u = rng.uniform(-1.5, 1.5, size=(len(an.inputs), trials))
    sig = an.signals(u)
    values = {("i", n): sig[n] for n in an.inputs} | {("p", k): p[k] for k in an.keys}
    want = {"s": an.surface(sig, p)}
    x = rng.uniform(-1.5, 1.5, size=trials)
    values |= {("q",): want["s"], (f"s->{an.state}",): x}
    if u_limits is not None:
        values |= {("U_MIN",): u_limits[0], ("U_MAX",): u_limits[1]}
    got = evaluate(ex.traced, values)
    if an.kind == "robust_pi":
        want["rho_p"], want["rho_z"] = rho_p, rho_z = an.path_gains(sig, p)
        ff = an.feedforward(sig, p) if an.feedforward is not None else 0.0
        law, dz = _output_and_rate(want["s"], x, p, an.alpha, rho_p, rho_z)
        want["u_law"] = law + ff
        want["z_rate"] = dz if u_limits is None else conditional_integration(
            dz, x, want["u_law"], p["M2"], rho_z, u_limits)
    else:
        want["law"] = an.law(want["s"], None if an.state is None else x, sig, p)
        if an.rate is not None:
            want["rate"] = an.rate(want["s"], sig, p)
        if an.gain is not None:
            want["gain"] = an.gain(sig, p)
    if an.feedforward is not None:
        want["ff"] = an.feedforward(sig, p)
    for what, value in want.items():
        a = np.broadcast_to(np.asarray(got[what], dtype=float), u[0].shape)
        b = np.broadcast_to(np.asarray(value, dtype=float), u[0].shape)
        if not np.allclose(a, b, rtol=1e-13, atol=1e-13, equal_nan=True):
            raise _refuse(f"its {what} computes something other than its trace on arrays "
                          f"(max difference {np.max(np.abs(a - b)):.3g})")
