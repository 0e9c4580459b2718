"""What the C export reads from a discrete block: signals, expressions and the law.

The controlled variable, feedforward and path gains of a block are
recognised from the functions its continuous block was built from
(:func:`robustpi.digital._structure.anatomy`) and written in the common
expression syntax of :mod:`robustpi.codegen._cexpr`; every expression is
evaluated with numpy against the block's own Python functions at random
points before it is used (:func:`self_check`), so an unrecognised or
custom callable is refused rather than exported wrongly.

The chain of any order n >= 2 (:func:`robustpi.controllers.chain_pi`,
both forms, regulating or tracking, and the baselines with
``variable="chain"``; the cascade is n = 4): inputs x1..xn (then r, dr,
..., r^(n) when tracking, with e_i = x_i - r^(i-1) below), slopes
``lam1..lam{n-1}``, and
sigma = x_n + lam_1 x_1 + ... + lam_(n-1) x_(n-1), -K_lam x =
-(lam_1 x_2 + ... + lam_(n-1) x_n) and rho_l = rho0 + rho1*||x|| written in
the operation order of :func:`robustpi.controllers.surfaces.chain_variable`
and :func:`~robustpi.controllers.surfaces.state_norm` (so C and numpy round
alike). A callable rho_l has no C form and is refused.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..controllers import example_rho_l
from ..controllers.surfaces import chain_states, reference_names
from ..digital._structure import Anatomy
from ._cexpr import py_eval

__all__ = ["Expressions", "expressions", "self_check"]

_SIGMA = ("x1", "x2")
_SIGMA_REF = ("x1", "x2", "r", "dr", "ddr")


@dataclass(frozen=True)
class Expressions:
    """Common-syntax expressions of a controller block (``i_<input>`` are its inputs)."""

    locals: tuple[tuple[str, str], ...]
    s: str
    ff: str | None
    rho_p: str
    rho_z: str


def _nonlocals(fn: Any) -> dict[str, Any]:
    return dict(inspect.getclosurevars(fn).nonlocals)


def _refuse(what: str) -> ValueError:
    return ValueError(f"cannot export this block to C: {what}")


def _rho(fn: Any, an: Anatomy) -> str:
    if fn is None:
        return "1.0"
    qual = getattr(fn, "__qualname__", "")
    if qual == "sliding_pi.<locals>.gain":
        env = _nonlocals(fn)
        if "user_gain" in env:
            if env["user_gain"] is example_rho_l:
                return "1.0 + fabs(e2)"
            raise _refuse(f"rho_l is the Python callable {env['user_gain']!r}; export supports "
                          f"example_rho_l and the (k_b, k_a) form")
        return "P.k_b + P.lam * fabs(e2) + P.k_a * hypot(i_x1, i_x2)"
    if qual in ("cascade_pi.<locals>.gain", "_chain_gain.<locals>.gain"):
        env = _nonlocals(fn)
        if "rho_l" in env:
            raise _refuse("rho_l is a Python callable; export supports the (rho0, rho1) form")
        states = env.get("states", ("x1", "x2", "x3", "x4"))
        norm = " + ".join(f"i_{x} * i_{x}" for x in states)
        return f"P.rho0 + P.rho1 * sqrt({norm})"
    if qual == "_chain_gain.<locals>.call":
        raise _refuse(f"rho_l is the Python callable {_nonlocals(fn).get('rho_l')!r}; export "
                      f"supports a ChainRho or the (rho0, rho1) form rho0 + rho1*||x||")
    raise _refuse(f"the gain function {qual or fn!r} has no C form (rho_u, custom gains)")


def _chain(an: Anatomy) -> tuple[list[tuple[str, str]], str, str | None] | None:
    """(locals, sigma, feedforward) of a chain block of order n, or None.

    A chain block has the inputs x1..xn, optionally followed by the
    reference r, dr, ..., r^(n) (tracking), and the slope params
    lam1..lam{n-1}; whether it feeds -K_lam e forward (form "cancel") is
    read from the block (``an.feedforward``), and :func:`self_check`
    confirms every expression against the block's own functions. The
    expressions repeat the operation order of
    :func:`robustpi.controllers.surfaces.chain_variable`: e_i = x_i - r^(i-1),
    sigma = e_n + lam_1 e_1 + ..., ff = r^(n) + (-(lam_1 e_2 + ...)).
    """
    inputs = an.inputs
    n = next((k for k in range(2, len(inputs) + 1) if inputs[:k] == chain_states(k)
              and inputs[k:] in ((), reference_names(k))), 0)
    if n < 2 or an.kind == "twisting":
        return None
    if not {f"lam{i}" for i in range(1, n)} <= set(an.keys):
        return None
    refs = inputs[n:]
    lams = [f"P.lam{i}" for i in range(1, n)]
    loc: list[tuple[str, str]] = []
    if refs:
        loc = [(f"e{i}", f"i_x{i} - i_{r}") for i, r in enumerate(refs[:n], start=1)]
        x = [f"e{i}" for i in range(1, n + 1)]
    else:
        x = [f"i_x{i}" for i in range(1, n + 1)]
    s = " + ".join([x[-1]] + [f"{lam} * {xi}" for lam, xi in zip(lams, x, strict=False)])
    ff = None
    if an.feedforward is not None:
        k_e = " + ".join(f"{lam} * {xi}" for lam, xi in zip(lams, x[1:], strict=True))
        if not refs:
            ff = f"-({k_e})"
        elif "minus_k_lam_e" in _nonlocals(an.feedforward):  # form "cancel", tracking
            ff = f"i_{refs[-1]} + (-({k_e}))"
        else:
            ff = f"i_{refs[-1]}"
    return loc, s, ff


def expressions(an: Anatomy) -> Expressions:
    """The block's s, ff, rho_p and rho_z as common-syntax expressions.

    Raises
    ------
    ValueError
        If the block uses a callable (rho_u, a custom rho_l or gain) that has
        no C form.
    """
    inputs = an.inputs
    loc: list[tuple[str, str]] = []
    ff = None
    if inputs == ("y",):
        s = "i_y"
    elif inputs == ("y", "r", "dr"):
        s, ff = "i_y - i_r", "i_dr"
    elif inputs in (_SIGMA, _SIGMA_REF) and ("lam" in an.keys or an.kind == "twisting"):
        ref = inputs == _SIGMA_REF
        loc = [("e1", "i_x1 - i_r" if ref else "i_x1"), ("e2", "i_x2 - i_dr" if ref else "i_x2")]
        s = "e1" if an.kind == "twisting" else "P.lam * e1 + e2"
        ff = "i_ddr" if ref else None
    elif (chain := _chain(an)) is not None:
        loc, s, ff = chain
    else:
        raise _refuse(f"unknown input set {inputs}")
    if an.kind == "robust_pi":
        rho_p, rho_z = _rho(an.rho_p, an), _rho(an.rho_z, an)
    else:
        if an.gain is not None:
            raise _refuse("the baseline has a custom gain callable, which has no C form")
        rho_p = rho_z = "1.0"
    return Expressions(tuple(loc), s, ff, rho_p, rho_z)


def self_check(an: Anatomy, ex: Expressions, params: dict[str, Any], trials: int = 64) -> None:
    """Compare the expressions with the block's Python functions at random points.

    Raises
    ------
    ValueError
        If an expression differs from the Python function by more than 1e-13
        relative (the export would be wrong).
    """
    rng = np.random.default_rng(12345)
    p = {k: params[f"{an.name}.{k}"] for k in an.keys}
    u = rng.uniform(-1.5, 1.5, size=(len(an.inputs), trials))
    sig = an.signals(u)
    local = {f"i_{n}": sig[n] for n in an.inputs}
    for name, expr in ex.locals:
        local[name] = py_eval(expr, p, local)
    rho_p, rho_z = an.path_gains(sig, p)
    pairs = [("s", ex.s, an.surface(sig, p)), ("rho_p", ex.rho_p, rho_p),
             ("rho_z", ex.rho_z, rho_z)]
    if an.feedforward is not None or ex.ff is not None:
        if an.feedforward is None or ex.ff is None:
            raise _refuse("the feedforward was not recognised")
        pairs.append(("ff", ex.ff, an.feedforward(sig, p)))
    for what, expr, want in pairs:
        got = np.broadcast_to(py_eval(expr, p, local), np.shape(u[0]))
        want = np.broadcast_to(np.asarray(want, dtype=float), np.shape(u[0]))
        if not np.allclose(got, want, rtol=1e-13, atol=1e-13):
            raise _refuse(f"its {what} was not recognised (the C form {expr!r} differs from the "
                          f"Python block)")
