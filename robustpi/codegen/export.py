"""``export_c``: C99 source of a discrete controller block (NAME.h, NAME.c).

The generated code uses only ``<math.h>`` and ``<stddef.h>``, allocates
nothing, has no mutable globals and no recursion: the caller owns a
``NAME_state`` and a ``NAME_params`` (initialise the latter from
``NAME_default_params``, the exported design; its fields are the block's
params and can be changed without regenerating, then checked once with
``NAME_check_params``). Every number is a ``NAME_real``: ``double``, or
``float`` with ``real="float"``, where every operation, argument, constant
and test is single precision (``sqrtf``, no ``double`` anywhere, so a
Cortex-M4F build pulls in no software double routines). Each call of
``NAME_step`` is one sample of the Python block
(``robustpi.digital.discretize``): it reads the inputs in the block's input
order, writes the outputs, advances the state and returns a status
(:data:`STATUS`). Its formulas (s, the feedforward, the path gains, the law and its rate with
the anti-windup, S_M, gamma (4), gamma' and P) are written from a trace of the numpy functions
the block calls (:mod:`robustpi.codegen._model`, :mod:`robustpi.codegen._cexpr`), a user's own
rho_l, rho_u, gain or sigmoid included. Every form of ``discretize`` is generated, the
delay-compensated implicit law (D1)-(D2) and (D1')-(D2') of
:mod:`robustpi.digital.implicit` included (``discretize(..., delay=d)``): its
step predicts s over the delay with the nominal model and the input already on
its way, in the Python block's operation order, and does not add the delay
itself (the caller's output stage applies u d*Ts after its samples). NAME.h
states what the step computes and the layout of ``NAME_state``:

* ``NAME_STATUS_OK`` (0): u and the state are written and finite;
* ``NAME_STATUS_NO_CONVERGENCE`` (1, implicit robust PI only): the root
  solve did not meet its tolerance within ``NAME_MAX_ITER`` iterations (the
  Python block raises ``ImplicitSolveError`` there); u and the state are
  computed from the last bracketed iterate (finite);
* ``NAME_STATUS_NONFINITE_INPUT`` (2): an input is NaN or infinite;
* ``NAME_STATUS_NONFINITE_RESULT`` (3): the inputs are finite but u or the
  next state would not be (inputs near the overflow threshold, or params
  that ``NAME_check_params`` refuses).

With status 2 or 3 nothing is written: u and the state keep their values.
So a status of 0 or 1 always comes with a finite u and a finite state.
``NAME_check_params(p)`` returns 0 when every field of ``*p`` is in the
domain its Python block declares (``sys.param_domains``: finite, and > 0 or
>= 0 where declared) and the slopes of a chain make A_lam Hurwitz; else
k >= 1: field k - 1 (in struct order) is out of its domain, or
``NAME_NUM_PARAMS + 1`` for the Hurwitz condition. The step assumes checked
params.

The sample period Ts, the nominal gain b_hat, the actuator limits and an
exponent kappa = 1/2 or 1 of (4) are compile-time constants (``NAME_TS``,
``NAME_B_HAT``, ``NAME_U_MIN``, ``NAME_U_MAX``); the header declares only
what the form uses. Measurement noise and quantisation are models of the
sensor, not of the controller, and are not exported.

The files are written safely: a temporary file in the same folder renamed
onto the target, never through a symbolic link, and an existing file is
replaced only with ``overwrite=True``.
"""

from __future__ import annotations

import re
import textwrap
from pathlib import Path
from typing import Any

import control as ct

from .._files import write_text
from ..blockinfo import info
from ..digital.implicit import ESTIMATE_FILTER, MAX_ITER
from ._cexpr import C_KEYWORDS, KAPPA_FORMS, CMath, helper_functions, used_helpers
from ._model import expressions, self_check

__all__ = ["export_c", "STATUS", "MAX_NAME_LENGTH"]

STATUS = {"OK": 0, "NO_CONVERGENCE": 1, "NONFINITE_INPUT": 2, "NONFINITE_RESULT": 3}
"""The return codes of NAME_step (module docstring)."""

MAX_NAME_LENGTH = 24
"""Longest ``name``: every external identifier the C defines (``NAME_default_params``,
``NAME_check_params``, ``NAME_state_size``, ``NAME_step``, ``NAME_init``) then differs from
the others within the 31 significant characters C99 guarantees for external names."""

_IDENT = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")

_C_HEADERS = frozenset(
    "assert complex ctype errno fenv float inttypes iso646 limits locale math setjmp signal "
    "stdalign stdarg stdatomic stdbool stddef stdint stdio stdlib stdnoreturn string tgmath "
    "threads time uchar wchar wctype unistd fcntl".split()
)
"""The standard C headers (C99/C11, and two POSIX ones): NAME.h must not shadow one of them."""


_RESERVED_PREFIX = re.compile(r"^(is|to|str|mem|wcs)[a-z]")
"""Prefixes the C library reserves for external names (C99 7.26.2, 7.26.11)."""


def check_name(name: Any) -> str:
    """Return ``name`` unless it cannot prefix the C identifiers and name the files.

    Parameters
    ----------
    name : str
        The ``name`` of :func:`export_c` (NAME.h, NAME.c, ``NAME_step``, ...).

    Returns
    -------
    str
        ``name``, unchanged.

    Raises
    ------
    ValueError
        If ``name`` is not a C identifier starting with a letter, is longer than
        :data:`MAX_NAME_LENGTH`, is a C keyword or a standard header's name (NAME.h would
        shadow it under ``-I``), or starts with a prefix the C library reserves.

    Examples
    --------
    >>> check_name("pendulum")
    'pendulum'
    >>> check_name("math")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: parameter 'name' must not be a standard C header's name: math.h would shadow ...
    """
    if not isinstance(name, str) or not _IDENT.match(name):
        raise ValueError(f"parameter 'name' must be a C identifier starting with a letter "
                         f"(letters, digits, '_'), got {str(name)[:80]!r}")
    if len(name) > MAX_NAME_LENGTH:
        raise ValueError(f"parameter 'name' must be at most {MAX_NAME_LENGTH} characters (so "
                         f"that NAME_default_params and the other external names stay distinct "
                         f"within C99's 31 significant characters), got {len(name)}")
    low = name.lower()
    if low in _C_HEADERS:
        raise ValueError(f"parameter 'name' must not be a standard C header's name: {name}.h "
                         f"would shadow <{low}.h>")
    if name in C_KEYWORDS:
        raise ValueError(f"parameter 'name' must not be a C keyword, got {name!r}")
    if _RESERVED_PREFIX.match(name):
        raise ValueError(f"parameter 'name' must not start with a prefix the C library reserves "
                         f"(is, to, str, mem, wcs followed by a lowercase letter), got {name!r}")
    return name


_COMPENSATED_STEP = {
    False: ("\n * Delay-compensated implicit step (D1)-(D2) of robustpi.digital.implicit:"
            "\n * the u of this step is applied {N}_DELAY*Ts after its samples (by the caller's"
            "\n * output stage; the step does not delay it), so it predicts s there with the"
            "\n * nominal model and the input still on its way,"
            "\n * s_hat = s + {N}_DELAY*Ts*b_hat*p_prev, solves q + c*S_M1[gamma(L*q)] = s_hat"
            "\n * (c = Ts*b_hat*kp*rho_p) and evaluates the law at q."),
    True: ("\n * Delay-compensated implicit step with the filtered disturbance estimate (D1')-(D2')"
           "\n * of robustpi.digital.implicit: the u of this step is applied {N}_DELAY*Ts after its"
           "\n * samples (by the caller's output stage; the step does not delay it). With"
           "\n * acted = {N}_DELAY*u_prev2 + (1 - {N}_DELAY)*u_prev (the input on the last period),"
           "\n * w_hat += {N}_ESTIMATE_FILTER*((s - s_prev)/(Ts*b_hat) - acted - w_hat),"
           "\n * s_hat = s + {N}_DELAY*Ts*b_hat*(u_prev + w_hat), it solves"
           "\n * q + c*S_M1[gamma(L*q)] = s_hat + Ts*b_hat*(rho_z*S_M2[z] + w_hat)"
           "\n * (c = Ts*b_hat*kp*rho_p) and evaluates the law at q."),
}
"""The header's description of the delay-compensated steps."""

_STATE_MEANING = {
    "z": "the integral state",
    "v": "the integral state of the super-twisting law",
    "z0": "the estimate of f", "z1": "the estimate of df/dt",
    "s_prev": "s of the previous sample",
    "u_prev": "u - ff of the previous sample, after the limits",
    "w_ready": "0 after init, 1 once a sample has been taken",
    "u_prev2": "u - ff of the sample before that",
    "w_hat": "the filtered disturbance estimate",
    "p_prev": "the proportional part u - ff - rho_z*S_M2[z] of the previous u, after the limits",
}
"""What each state of a discrete block holds (the header's state layout)."""


def _uses(code: str, macro: str) -> bool:
    return re.search(rf"\b{macro}\b", code) is not None


def _header(name: str, d: Any, sys: ct.NonlinearIOSystem, keys: tuple[str, ...],
            states: list[str], m: CMath, summary: str, source: str,
            fixed: dict[str, float]) -> str:
    N = name.upper()
    lo, hi = d.u_limits if d.u_limits is not None else (None, None)
    fields = "\n".join(f"    {name}_real {k};" for k in keys)
    sfields = "\n".join(f"    {name}_real {s};" for s in states) or \
        "    unsigned char unused; /* stateless law: C99 has no empty struct */"
    ins = ", ".join(sys.input_labels)
    outs = ", ".join(sys.output_labels)
    solver = _uses(source, f"{N}_MAX_ITER")
    comp = bool(getattr(d, "compensated", False))
    estimator = ((", with the filtered disturbance estimate (D1')" if comp
                  else ", with the one-step disturbance estimate (I1')")
                 if d.estimate_disturbance else "")
    if comp:
        estimator += f", delay {float(d.delay)!r} sample(s) compensated"
    defines = [f"#define {N}_NUM_INPUTS {sys.ninputs}",
               f"#define {N}_NUM_OUTPUTS {sys.noutputs}",
               f"#define {N}_NUM_PARAMS {len(keys)}",
               f"#define {N}_TS {m.literal(d.Ts)}"]
    if _uses(source, f"{N}_B_HAT"):
        defines.append(f"#define {N}_B_HAT {m.literal(d.b_hat)}")
    if _uses(source, f"{N}_DELAY"):
        defines.append(f"#define {N}_DELAY {m.literal(d.delay)}")
    if _uses(source, f"{N}_ESTIMATE_FILTER"):
        defines.append(f"#define {N}_ESTIMATE_FILTER {m.literal(ESTIMATE_FILTER)}")
    if solver:
        defines.append(f"#define {N}_MAX_ITER {d.max_iter}")
    if lo is not None:
        defines += [f"#define {N}_U_MIN {m.literal(lo)}", f"#define {N}_U_MAX {m.literal(hi)}"]
    defines.append(f"#define {N}_STATUS_OK 0")
    if solver:
        defines.append(f"#define {N}_STATUS_NO_CONVERGENCE 1")
    defines += [f"#define {N}_STATUS_NONFINITE_INPUT 2", f"#define {N}_STATUS_NONFINITE_RESULT 3"]
    nl = "\n"
    status = f" * Status: {N}_STATUS_OK (0), u and s written (finite);"
    if solver:
        status += (f"\n * {N}_STATUS_NO_CONVERGENCE (1), the implicit root solve did not converge"
                   f"\n * within {N}_MAX_ITER iterations (u and s written from the last bracketed"
                   f"\n * iterate, finite). Each iteration is one safeguarded Newton or bisection"
                   f"\n * step (one gamma and one gamma' evaluation); {N}_MAX_ITER is the"
                   f"\n * worst case;")
    status += (f"\n * {N}_STATUS_NONFINITE_INPUT (2), an input is NaN or infinite;"
               f"\n * {N}_STATUS_NONFINITE_RESULT (3), u or the next state would not be finite."
               f"\n * With 2 or 3 nothing is written: u and s keep their values.")
    compiled = "".join(f"\n * Compiled in: {k} = {v!r} (not a field of {name}_params)."
                       for k, v in fixed.items())
    b_hat = f", b_hat = {d.b_hat!r}" if _uses(source, f"{N}_B_HAT") else ""
    delay = float(getattr(d, "delay", 0.0))
    if delay and not _uses(source, f"{N}_DELAY"):
        compiled += (f"\n * Computation delay {delay!r} sample(s), not compensated: the step is the"
                     f"\n * undelayed law (the caller's output stage applies u {delay!r}*Ts late).")
    layout = "; ".join(f"{x} ({_STATE_MEANING[x]})" if x in _STATE_MEANING else x
                       for x in states) or "none (a stateless law)"
    layout = "\n * ".join(_wrap(f"State {name}_state, in this order: {layout}.", 88))
    return f"""/* {name}.h: generated by robustpi.codegen.export_c; do not edit.
 *
 * {summary}
 * Sample period Ts = {d.Ts!r} s, method "{d.method}"{b_hat}{estimator}, arithmetic {m.real}.
 * Inputs (in[i], in this order): {ins}.  Outputs (u[i]): {outs}.{compiled}
 * {layout}
 *
 * Usage:  {name}_params p = {name}_default_params;  {name}_state s;
 *         if ({name}_check_params(&p) != 0) refuse p;   (the step assumes checked params)
 *         {name}_init(&s);  every Ts:  status = {name}_step(&s, &p, in, u);
{status}
 * {name}_check_params returns 0, or k >= 1: field k - 1 of {name}_params is out
 * of its domain ({N}_NUM_PARAMS + 1: the slopes do not make A_lam Hurwitz).
 * No heap, no mutable globals, no recursion.
 */
#ifndef {N}_H
#define {N}_H

#include <stddef.h>

{nl.join(defines)}

typedef {m.real} {name}_real;

/* gains, changeable without regenerating (then call {name}_check_params) */
typedef struct {{
{fields}
}} {name}_params;

/* controller state */
typedef struct {{
{sfields}
}} {name}_state;

/* the exported design */
extern const {name}_params {name}_default_params;

size_t {name}_state_size(void);
void {name}_init({name}_state *s);
int {name}_check_params(const {name}_params *p);
int {name}_step({name}_state *s, const {name}_params *p, const {name}_real *in, {name}_real *u);

#endif /* {N}_H */
"""


def _wrap(text: str, width: int) -> list[str]:
    return textwrap.wrap(text, width, break_long_words=False, break_on_hyphens=False)


def _solver(name: str, m: CMath) -> str:
    """The safeguarded Newton/bisection of robustpi.digital.implicit.solve_implicit."""
    N, r = name.upper(), f"{name}_real"
    zero, half, one = m.literal(0.0), m.literal(0.5), m.literal(1.0)
    fabs = f"fabs{m.suffix}"
    return f"""
/* root q of q + c*S_M1[gamma(L*q)] = s, (I1) of robustpi.digital.implicit */
static int {name}_solve({r} s, {r} c, const {name}_params *p, {r} *q)
{{
    const {r} target = {fabs}(s);
    {r} hi = target, lo = target - c * p->M1, r, start, slope0;
    int it;
    if (lo < {zero}) lo = {zero};
    if (target == {zero}) {{ *q = {zero}; return {N}_STATUS_OK; }}
    if (lo > {zero} && {name}_prop(lo, p) >= p->M1) {{
        *q = s > {zero} ? lo : -lo;
        return {N}_STATUS_OK;
    }}
    slope0 = p->L * {name}_dgamma({zero}, p);
    start = target / ({one} + c * slope0);
    r = (start > lo && start < hi) ? start : {half} * (lo + hi);
    for (it = 0; it < {N}_MAX_ITER; ++it) {{
        const {r} P = {name}_prop(r, p);
        const {r} dP = {fabs}(P) < p->M1 ? p->L * {name}_dgamma(p->L * r, p) : {zero};
        const {r} f = r + c * P - target;
        {r} newton, rn;
        int conv;
        if (f == {zero}) {{ *q = s > {zero} ? r : -r; return {N}_STATUS_OK; }}
        if (f < {zero}) lo = r; else hi = r;
        newton = r - f / ({one} + c * dP);
        rn = (newton > lo && newton < hi) ? newton : {half} * (lo + hi);
        conv = {fabs}(rn - r) <= {m.eps} * rn || hi - lo <= {m.eps} * hi;
        r = rn;
        if (conv) {{ *q = s > {zero} ? r : -r; return {N}_STATUS_OK; }}
    }}
    *q = s > {zero} ? r : -r;
    return {N}_STATUS_NO_CONVERGENCE;
}}
"""


def _drop_unused(lines: list[str], names: tuple[str, ...]) -> list[str]:
    """``lines`` without the declarations of ``names`` that no later line reads (the traced law
    reads the values they hold directly)."""
    out = list(lines)
    for n in names:
        decl = [i for i, line in enumerate(out) if re.match(rf"\s*const \w+ {n} = ", line)]
        if decl and not any(re.search(rf"\b{n}\b", line) for line in out[decl[0] + 1:]):
            del out[decl[0]]
    return out


def _controller_body(name: str, sys: Any, m: CMath) -> tuple[str, str, str]:
    """(helpers, body, summary) of a controller block's step."""
    an, d = info(sys).anatomy, sys.discretization
    kappa = dict(sys.params).get(f"{sys.name}.kappa") if an.kind == "robust_pi" else None
    kappa = kappa if kappa in KAPPA_FORMS else None
    ex = expressions(an, {} if kappa is None else {"kappa": float(kappa)}, d.u_limits)
    self_check(an, ex, dict(sys.params), d.u_limits)
    local, late, expr = ex.c(m, name)
    N, r = name.upper(), f"{name}_real"
    helpers = ""
    lines = [f"    const {r} i_{n} = in[{i}];" for i, n in enumerate(an.inputs)]
    lines += local
    lines.append(f"    const {r} sv = {expr['s']};")
    lines.append(f"    const {r} ff = {expr.get('ff', m.literal(0.0))};")
    one = m.literal(1.0)
    impl = d.method == "implicit"
    kind = an.kind
    if kind == "robust_pi":
        helpers = _solver(name, m) if impl else ""
        lines.append(f"    const {r} rho_p = {expr['rho_p']};")
        lines.append(f"    const {r} rho_z = {expr['rho_z']};")
        target = "sv"
        compensated = impl and bool(getattr(d, "compensated", False))
        if compensated and d.estimate_disturbance:
            # (D1')-(D2') in the operation order of discretization._implicit_estimating_delayed
            target = "spred"
            lines += [f"    const {r} acted = {N}_DELAY * s->u_prev2 + ({one} - {N}_DELAY) * "
                      "s->u_prev;",
                      f"    const {r} w_raw = (sv - s->s_prev) / ({N}_TS * {N}_B_HAT) - acted;",
                      f"    const {r} w_hat = s->w_ready * (s->w_hat + {N}_ESTIMATE_FILTER * "
                      "(w_raw - s->w_hat));",
                      f"    const {r} shat = sv + {N}_DELAY * {N}_TS * {N}_B_HAT * "
                      "(s->u_prev + w_hat);",
                      f"    const {r} spred = shat + {N}_TS * {N}_B_HAT * "
                      f"(rho_z * {name}_sat(s->z, p->M2) + w_hat);"]
        elif compensated:
            # (D1)-(D2) in the operation order of discretization._implicit_delayed
            target = "spred"
            lines.append(f"    const {r} spred = sv + {N}_DELAY * {N}_TS * {N}_B_HAT * s->p_prev;")
        elif impl and d.estimate_disturbance:
            target = "spred"
            lines += [f"    const {r} w_hat = s->w_ready * ((sv - s->s_prev) / ({N}_TS * {N}_B_HAT)"
                      " - s->u_prev);",
                      f"    const {r} spred = sv + {N}_TS * {N}_B_HAT * "
                      f"(rho_z * {name}_sat(s->z, p->M2) + w_hat);"]
        if impl:
            lines += [f"    const {r} c = {N}_TS * {N}_B_HAT * p->kp * rho_p;",
                      f"    {r} q;",
                      f"    const int status = {name}_solve({target}, c, p, &q);"]
        else:
            lines += [f"    const int status = {N}_STATUS_OK;",
                      f"    const {r} q = sv;"]
        # the law and the rate traced from robustpi.laws (_output_and_rate, then
        # conditional_integration on the unclipped u when limited) at q
        lines += late
        lines += [f"    {r} out = {expr['u_law']};",
                  f"    next->z = s->z + {N}_TS * {expr['z_rate'].operand()};"]
        summary = ("Robust PI (13)/(23)/(32): u = -kp*rho_p*S_M1[gamma(L*s)] + rho_z*S_M2[z] + ff, "
                   "dz/dt = -kd*rho_p*S_M1[gamma(L*s)].")
        if compensated:
            summary += _COMPENSATED_STEP[bool(d.estimate_disturbance)].format(N=N)
    else:  # a baseline: its traced law and rate at q (s, or the implicit form's root)
        lines.append(f"    const int status = {N}_STATUS_OK;")
        gain = "gain" in expr
        if gain:
            lines.append(f"    const {r} g = {expr['gain']};")
        c = f"{N}_TS * {N}_B_HAT * p->{{K}} * {'g' if gain else one}"
        law = expr["law"]
        if impl and kind == "sign_smc":  # (I2): u = -k*S_1[s/c], the limit of the law
            lines.append(f"    const {r} c = {c.format(K='k')};")
            law = f"-p->k * {name}_sat(sv / c, {one})"
        elif impl and kind == "boundary_layer_smc":
            lines += [f"    const {r} c = {c.format(K='k')};",
                      f"    const {r} q = fabs{m.suffix}(sv) <= p->phi + c ? "
                      f"sv / ({one} + c / p->phi) : sv - c * {name}_sign(sv);"]
        elif impl and kind == "linear_pi":
            lines += [f"    const {r} c = {c.format(K='kp')};",
                      f"    const {r} q = sv / ({one} + c);"]
        else:
            lines.append(f"    const {r} q = sv;")
        rate = expr.get("rate")
        lines += late
        if not re.search(r"\bq\b", law + (rate or "") + "".join(late)) and not (
                impl and kind == "sign_smc"):
            lines.append("    (void)q; /* the law does not act on s */")
        lines.append(f"    const {r} u_law = {law};")
        lines.append(f"    {r} out = {'g * ' if gain else ''}u_law + ff;")
        if rate is not None:
            x = an.state
            lines += [f"    const {r} x_rate = {rate};",
                      f"    next->{x} = s->{x} + {N}_TS * {'(g * x_rate)' if gain else 'x_rate'};"]
        summary = {
            "sign_smc": "First-order sliding mode u = -k*sign(s), eq. (2).",
            "boundary_layer_smc": "Boundary-layer sliding mode u = -k*S_1[s/phi].",
            "linear_pi": "Linear PI u = -kp*s + z, dz/dt = -ki*s.",
            "super_twisting": "Super-twisting u = -k1*|s|^(1/2)*sign(s) + v, dv/dt = -k2*sign(s).",
            "twisting": "Twisting u = -r1*sign(e1) - r2*sign(e2).",
        }[kind]
        if gain:
            summary += " The law and the rate are multiplied by the block's gain g."
    if not sys.nstates:
        lines.append("    (void)s; (void)next; /* stateless law */")
    if d.u_limits is not None:
        lines.append(f"    out = out < {N}_U_MIN ? {N}_U_MIN : "
                     f"(out > {N}_U_MAX ? {N}_U_MAX : out);")
    if d.estimate_disturbance:
        lines += ["    next->s_prev = sv;", "    next->u_prev = out - ff;",
                  f"    next->w_ready = {one};"]
        if kind == "robust_pi" and impl and getattr(d, "compensated", False):
            lines += ["    next->u_prev2 = s->u_prev;", "    next->w_hat = w_hat;"]
    elif kind == "robust_pi" and impl and getattr(d, "compensated", False):
        lines.append(f"    next->p_prev = out - ff - rho_z * {name}_sat(s->z, p->M2);")
    lines += ["    res[0] = out;", "    return status;"]
    body = "\n".join(_drop_unused(lines, ("ff", "rho_p", "rho_z")))
    table = helper_functions(name, an.alpha, m, kappa)
    return used_helpers(table, helpers + body) + helpers, body, summary


def _differentiator_body(name: str, sys: Any, m: CMath) -> tuple[str, str, str]:
    N, r, sfx = name.upper(), f"{name}_real", m.suffix
    impl = sys.discretization.method == "implicit"
    zero, half = m.literal(0.0), m.literal(0.5)
    four = m.literal(4.0)
    lines = [f"    const {r} f = in[0];",
             f"    const {r} k1 = p->lam1 * sqrt{sfx}(p->lip);",
             f"    const {r} k2 = p->lam0 * p->lip;",
             f"    {r} z0, z1;"]
    if impl:
        lines += [f"    const {r} a = s->z0 - f + {N}_TS * s->z1;",
                  f"    const {r} band = {N}_TS * {N}_TS * k2;",
                  f"    const {r} excess = fabs{sfx}(a) - band > {zero} ? "
                  f"fabs{sfx}(a) - band : {zero};",
                  f"    const {r} y = {half} * (-{N}_TS * k1 + sqrt{sfx}({N}_TS * {N}_TS * k1 * k1 "
                  f"+ {four} * excess));",
                  f"    const int inside = fabs{sfx}(a) <= band;",
                  f"    const {r} w = inside ? {zero} : {name}_sign(a) * y * y;",
                  f"    const {r} sel = inside ? a / band : {name}_sign(a);",
                  "    z0 = f + w;",
                  f"    z1 = s->z1 - {N}_TS * k2 * sel;"]
    else:
        lines += [f"    const {r} e = s->z0 - f;",
                  f"    z0 = s->z0 + {N}_TS * (-k1 * sqrt{sfx}(fabs{sfx}(e)) * {name}_sign(e) "
                  f"+ s->z1);",
                  f"    z1 = s->z1 - {N}_TS * k2 * {name}_sign(e);"]
    lines += ["    next->z0 = z0;", "    next->z1 = z1;",
              "    res[0] = z0;", "    res[1] = z1;",
              f"    return {N}_STATUS_OK;"]
    body = "\n".join(lines)
    helpers = used_helpers(helper_functions(name, None, m), body)
    return helpers, body, ("Levant's first-order robust exact differentiator "
                                        "(Levant 1998, 2003); outputs the updated estimates.")


def _check_params(name: str, sys: Any, keys: tuple[str, ...], m: CMath) -> str:
    """NAME_check_params: the declared domains of the fields, then Routh-Hurwitz on the slopes."""
    N, r = name.upper(), f"{name}_real"
    zero, one = m.literal(0.0), m.literal(1.0)
    domains = dict(info(sys).param_domains or {})
    lines = []
    for i, k in enumerate(keys):
        dom = domains.get(f"{sys.name}.{k}", "finite")
        test = {"positive": f" && p->{k} > {zero}", "nonnegative": f" && p->{k} >= {zero}"}
        lines.append(f"    if (!(isfinite(p->{k}){test.get(dom, '')})) return {i + 1}; "
                     f"/* {k}: {dom} */")
    lams = [f"lam{i}" for i in range(1, len(keys) + 1) if f"lam{i}" in keys]
    mdeg = len(lams)
    if mdeg >= 3:  # m <= 2: Hurwitz iff every lam_i > 0, checked above
        W = mdeg // 2 + 1
        a = [one] + [f"p->lam{mdeg + 1 - k}" for k in range(1, mdeg + 1)]  # a_0 = 1, a_k
        row0 = a[0::2] + [zero] * (W - len(a[0::2]))
        row1 = a[1::2] + [zero] * (W - len(a[1::2]))
        init = "\n".join(f"        r0[{j}] = {v}; r1[{j}] = {w};"
                         for j, (v, w) in enumerate(zip(row0, row1, strict=True)))
        lines.append(f"""    {{
        /* Routh-Hurwitz on s^{mdeg} + lam{mdeg} s^{mdeg - 1} + ... + lam1, as
           robustpi.hurwitz.routh_column: every pivot > 0 */
        {r} r0[{W}], r1[{W}], r2[{W}];
        int i, j;
{init}
        for (i = 2; i <= {mdeg}; ++i) {{
            for (j = 0; j < {W - 1}; ++j) r2[j] = (r1[0] * r0[j + 1] - r0[0] * r1[j + 1]) / r1[0];
            r2[{W - 1}] = {zero};
            if (!(r2[0] > {zero})) return {N}_NUM_PARAMS + 1;
            for (j = 0; j < {W}; ++j) {{ r0[j] = r1[j]; r1[j] = r2[j]; }}
        }}
    }}""")
    body = "\n".join(lines) if lines else "    (void)p;"
    return f"""
int {name}_check_params(const {name}_params *p)
{{
{body}
    return 0;
}}
"""


def _write(path: Path, text: str, overwrite: bool) -> None:
    """Write ``text`` to ``path`` atomically (:func:`robustpi._files.write_text`): through a
    temporary file in the same folder, renamed onto the target with ``overwrite``, else
    hard-linked into place, which never replaces an existing name even in a race."""
    try:
        write_text(path, text, overwrite=overwrite)
    except FileExistsError:
        raise FileExistsError(f"{path} exists; pass overwrite=True (robustpi export-c "
                              f"--force) to replace it") from None


def _targets(out: Path, name: str, overwrite: bool) -> tuple[Path, Path]:
    out.mkdir(parents=True, exist_ok=True)
    paths = (out / f"{name}.h", out / f"{name}.c")
    for p in paths:
        if p.is_symlink():
            raise ValueError(f"parameter 'out_dir': {p} is a symbolic link; export_c does not "
                             f"write through links (remove it first)")
        if p.exists() and not p.is_file():
            raise ValueError(f"parameter 'out_dir': {p} exists and is not a regular file")
        if p.exists() and not overwrite:
            raise FileExistsError(f"{p} exists; pass overwrite=True (robustpi export-c --force) "
                                  f"to replace it")
    return paths


def export_c(
    discrete_ctrl: ct.NonlinearIOSystem,
    out_dir: str | Path,
    name: str = "robustpi_ctrl",
    real: str = "double",
    *,
    overwrite: bool = False,
) -> tuple[Path, Path]:
    """Write NAME.h and NAME.c for a discrete block (module docstring).

    Parameters
    ----------
    discrete_ctrl : control.NonlinearIOSystem
        From :func:`robustpi.digital.discretize` (a controller block, the
        chain controller of any order included, or a Levant differentiator),
        explicit or implicit, with or without the disturbance estimate, undelayed or
        delay-compensated.
    out_dir : str or Path
        Directory (created if missing).
    name : str, default "robustpi_ctrl"
        C identifier prefix and file name (:func:`check_name`: a letter first,
        at most :data:`MAX_NAME_LENGTH` characters, not a keyword, a standard
        header's name or a reserved prefix).
    real : {"double", "float"}
        The arithmetic and interface type ``NAME_real``: every operation,
        argument, constant and test in that precision.
    overwrite : bool, default False
        Replace existing NAME.h / NAME.c (the CLI's ``--force``).

    Returns
    -------
    (Path, Path)
        The header and the source.

    Raises
    ------
    ValueError
        If ``discrete_ctrl`` is not a discrete block of ``discretize``,
        ``name`` is refused (above), ``real`` is unknown, a constant does not
        fit a float, a target is a symbolic link or not a regular file, or the
        block uses a function that does not trace to numpy operations with a C form (a
        rho_l, rho_u or sigmoid with a Python branch on a value, Python math or
        ``float()``: the message names the function and the reason) or a baseline with a
        gain callable.
    FileExistsError
        If NAME.h or NAME.c exists and ``overwrite`` is False (nothing is
        written then).

    Examples
    --------
    >>> import tempfile, robustpi as rp
    >>> from robustpi.paper.example2 import GAINS
    >>> ctrl = rp.controllers.sliding_pi(GAINS, 1.0, rp.controllers.example_rho_l,
    ...                                  form="example", reference=True)
    >>> d = rp.digital.discretize(ctrl, 0.01, "implicit", b_hat=0.8)
    >>> h, c = export_c(d, tempfile.mkdtemp(), name="pendulum", real="float")
    >>> h.name, "int pendulum_step(" in h.read_text()
    ('pendulum.h', True)
    >>> "typedef float pendulum_real;" in h.read_text(), "pow" in c.read_text()
    (True, False)
    """
    d = getattr(discrete_ctrl, "discretization", None)
    if d is None or not isinstance(discrete_ctrl, ct.NonlinearIOSystem):
        raise ValueError(
            f"parameter 'discrete_ctrl' must be a block from robustpi.digital.discretize, "
            f"got {discrete_ctrl!r}"
        )
    name = check_name(name)
    if not isinstance(overwrite, bool):
        raise ValueError(f"parameter 'overwrite' must be True or False, got {overwrite!r}")
    m = CMath(real)
    sys = discrete_ctrl
    if sys.discretization.max_iter > 10 * MAX_ITER:
        raise ValueError(f"parameter 'discrete_ctrl' has max_iter = {d.max_iter}, too large")
    fixed: dict[str, float] = {}
    if info(sys).kind == "levant_differentiator":
        keys: tuple[str, ...] = ("lip", "lam1", "lam0")
        helpers, body, summary = _differentiator_body(name, sys, m)
    else:
        keys = info(sys).anatomy.keys
        helpers, body, summary = _controller_body(name, sys, m)
        kappa = sys.params.get(f"{sys.name}.kappa")
        if info(sys).anatomy.kind == "robust_pi" and kappa in KAPPA_FORMS:
            fixed["kappa"] = float(kappa)
            keys = tuple(k for k in keys if k != "kappa")
    prefix = sys.name + "."
    defaults = ",\n".join(f"    {m.literal(sys.params[prefix + k])} /* {k} */" for k in keys)
    states = list(sys.state_labels)
    init = "\n".join(f"    s->{x} = {m.literal(0.0)};" for x in states) or "    s->unused = 0;"
    N, r = name.upper(), f"{name}_real"
    finite_state = " && ".join(f"isfinite(next.{x})" for x in states)
    state_check = (f"    if (!({finite_state})) return {N}_STATUS_NONFINITE_RESULT;\n"
                   if states else "")
    source = f"""/* {name}.c: generated by robustpi.codegen.export_c; do not edit. See {name}.h. */
#include <math.h>
#include <stddef.h>

#include "{name}.h"

const {name}_params {name}_default_params = {{
{defaults}
}};
{helpers}
size_t {name}_state_size(void)
{{
    return sizeof({name}_state);
}}

void {name}_init({name}_state *s)
{{
{init}
}}
{_check_params(name, sys, keys, m)}
/* one sample: res (the outputs) and *next from *s and in (nothing is stored through s) */
static int {name}_update(const {name}_state *s, const {name}_params *p, const {r} *in,
                         {r} *res, {name}_state *next)
{{
{body}
}}

int {name}_step({name}_state *s, const {name}_params *p, const {r} *in, {r} *u)
{{
    {name}_state next = *s;
    {r} y[{N}_NUM_OUTPUTS];
    size_t i;
    int status;
    for (i = 0; i < {N}_NUM_INPUTS; ++i) {{
        if (!isfinite(in[i])) return {N}_STATUS_NONFINITE_INPUT;
    }}
    status = {name}_update(s, p, in, y, &next);
    for (i = 0; i < {N}_NUM_OUTPUTS; ++i) {{
        if (!isfinite(y[i])) return {N}_STATUS_NONFINITE_RESULT;
    }}
{state_check}    *s = next;
    for (i = 0; i < {N}_NUM_OUTPUTS; ++i) u[i] = y[i];
    return status;
}}
"""
    header = _header(name, d, sys, keys, states, m, summary, source, fixed)
    h, c = _targets(Path(out_dir), name, overwrite)
    _write(h, header, overwrite)
    try:
        _write(c, source, overwrite)
    except BaseException:
        if not overwrite:  # keep the pair consistent: the header just written goes too
            h.unlink(missing_ok=True)
        raise
    return h, c
