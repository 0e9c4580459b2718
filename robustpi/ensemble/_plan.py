"""Evaluation plans of the stacked system, the code emitted from them, and their interpreter.

One call of the engine evaluates the block output functions in dependency
order, forms each block's input from the block outputs ``Y`` (and the
external inputs), and calls the update functions. :func:`build` writes what
one call does as a :class:`Plan`, a plain record: the blocks in evaluation
order, how each one's input is gathered (:class:`Gather`), which update
functions run, and the variant of the call:

==========================  ==========================================  ==================
kind                        what the call computes                      signature
==========================  ==========================================  ==================
``"rhs"``                   dX/dt and the block outputs                 f(t, X, e, out)
``"derivatives"``           dX/dt alone, only the outputs it reads      f(t, X, e, out)
``"signals"``               block outputs Y and block inputs U          f(t, X, e, out)
``"instant signals"``       the same at a sample instant                f(t, X, e, out)
``"sample"``                the discrete blocks at instant k            f(t, X, e, k, Xn)
==========================  ==========================================  ==================

each in two layouts (``single``: one sample as (n,); otherwise (n, N)).
:func:`emit` turns a plan into straight-line Python (one small emitter per
variant, so a call pays for the block functions and a few slice operations,
not for interpreting the plan) and registers the source with
:mod:`linecache` so that tracebacks and debuggers show the generated lines.
:func:`interpret` evaluates the same plan step by step, with the same numpy
operations: the reference the generated functions are tested against.
"""

from __future__ import annotations

import hashlib
import linecache
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..blockinfo import info

__all__ = ["KINDS", "Gather", "Output", "Plan", "Update", "build", "emit", "fit", "interpret"]

KINDS = ("rhs", "derivatives", "signals", "instant signals", "sample")
"""The variants of a call (module docstring)."""

_F8 = np.dtype(float)


@dataclass(frozen=True, eq=False)
class Gather:
    """How one block's input vector is formed.

    ``kind`` is ``"own"`` (rows ``start:stop`` of block ``block``'s own
    output array, all of it when ``whole``), ``"rows"`` (rows ``start:stop``
    of Y), ``"index"`` (the rows ``index`` of Y), ``"matrix"``
    (``connect @ Y + external @ e``, ``maps`` = (connect, external)),
    ``"zeros"`` (``size`` zeros: an output function that does not read its
    input) or ``"none"`` (a block without inputs).
    """

    kind: str
    block: int = -1
    start: int = 0
    stop: int = 0
    whole: bool = False
    index: np.ndarray | None = None
    maps: tuple[np.ndarray, np.ndarray] | None = None
    size: int = 0

    @property
    def reads_y(self) -> bool:
        """Whether the gather reads the block-output buffer Y."""
        return self.kind in ("rows", "index", "matrix")


@dataclass(frozen=True, eq=False)
class Output:
    """One block's output evaluation: ``mode`` is "held" (a discrete block between
    instants), "state" (its first states), "call", "joint" (output and update in
    one call) or "linear" (C x + D u); ``gather`` its input (None for held/state)."""

    block: int
    mode: str
    gather: Gather | None


@dataclass(frozen=True, eq=False)
class Update:
    """One block's update: ``mode`` "call", "linear", "joint" (the derivative the
    output call returned) or "none" (a discrete block without states); ``gather``
    its input, None when the input formed for its output is reused. In a sample
    plan the block runs when k % ``every`` == 0 and, with ``hold``, keeps its
    outputs until the next instant."""

    block: int
    mode: str
    gather: Gather | None
    every: int = 1
    hold: bool = False


@dataclass(frozen=True, eq=False)
class Plan:
    """What one call of a variant (:data:`KINDS`) of the stacked system does.

    ``y_buffer`` is how the block-output buffer Y is allocated ("empty",
    "zeros", or None when nothing reads it); ``inputs`` is the gather of
    every block input (the "signals" kinds); ``zero_rows`` are the state rows
    of discrete blocks, whose derivative is 0.
    """

    kind: str
    name: str
    single: bool
    outputs: tuple[Output, ...]
    updates: tuple[Update, ...]
    y_buffer: str | None
    ny: int
    external: bool
    inputs: Gather | None = None
    zero_rows: tuple[tuple[int, int], ...] = ()


# -- block results ---------------------------------------------------------------------------

def _linear_output(b: Any, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """y = C x (+ D u) of a linear block."""
    _, _, C, D = b.linear
    return C @ x + D @ u if b.feedthrough else C @ x


def _linear_update(b: Any, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """dx/dt = A x + B u of a linear block."""
    A, B, _, _ = b.linear
    return A @ x + B @ u


def _complex_result(leaf: Any, what: str, n: int, arr: np.ndarray) -> str:
    """The message for a block function that returned complex values."""
    labels = list(getattr(leaf.sys, "state_labels" if what == "update" else "output_labels",
                          None) or [])
    row = 0
    if arr.ndim >= 1 and arr.shape[0] == n:
        rows = np.flatnonzero(np.any(arr.imag.reshape(n, -1) != 0, axis=1))
        row = int(rows[0]) if rows.size else 0
    signal = labels[row] if row < len(labels) else f"row {row}"
    kind = "state derivative" if what == "update" else "output"
    return (f"block '{leaf.name}': its {what} function returned complex values ({kind} "
            f"'{signal}', dtype {arr.dtype}); block functions must return real numbers (the "
            "imaginary part would be dropped)")


def fit(value: Any, n: int, leaf: Any, what: str, X: np.ndarray) -> np.ndarray:
    """A block result as an array of the state's layout ((n,) or (n, N)).

    Parameters
    ----------
    value : array_like
        What the block function of ``leaf`` returned.
    n : int
        Its rows (outputs or states of the block).
    leaf : engine._Leaf
        The block.
    what : {"output", "update"}
        Which function returned it.
    X : ndarray
        The state the call got ((nstates,) or (nstates, N)).

    Returns
    -------
    ndarray
        ``value`` as (n,) or (n, N) (or (n, 1) for a sample-free source).

    Raises
    ------
    ValueError
        If the result is complex (it would be truncated to its real part)
        or does not have the layout.
    """
    if isinstance(value, np.ndarray):
        arr = value
    else:
        try:
            arr = np.asarray(value)
        except ValueError:
            arr = np.asarray(value, dtype=float)  # ragged: numpy's own message
        if arr.dtype.kind != "c":
            arr = np.asarray(value, dtype=float)
    if arr.dtype.kind == "c":
        raise ValueError(_complex_result(leaf, what, n, arr))
    if X.ndim == 1:  # one sample, python-control's own layout
        if arr.shape == (n,):
            return arr
        if arr.size == n:
            return arr.reshape(n)
    else:
        N = X.shape[1]
        if arr.shape == (n, N):
            return arr
        if n == 1 and arr.shape == (N,):
            return arr.reshape(1, N)
        if arr.ndim <= 1 and arr.size == n and (what == "output" and not leaf.nstates):
            return arr.reshape(n, 1)  # a stateless source (a reference) is sample-free
        if arr.ndim == 2 and arr.shape == (n, 1) and N > 1 and what == "output" \
                and not leaf.nstates:
            return arr
    expect = f"({n},)" if X.ndim == 1 else f"({n}, {X.shape[1]})"
    raise ValueError(
        f"block '{leaf.name}': its {what} function returned shape {arr.shape} where "
        f"{expect} is needed. Block functions must broadcast over a trailing sample axis: "
        f"with x of shape (nstates, N) and (N,)-array params they must return "
        f"(n, N), one column per sample (np.stack of per-component arrays does this)"
    )


# -- building a plan -------------------------------------------------------------------------

def _resolver(eng: Any, done: set[int]):
    """``resolve(plan)``: the Gather of an input plan ("take"/"mat", see
    :meth:`StackedSystem._input_plan`), reading a source block's own output array when that
    block is evaluated before (``done``) and the rows are all of its."""
    owner = np.full(eng._ny, -1)
    for b in eng.leaves:
        owner[b.ys] = b.index

    def resolve(plan: tuple) -> Gather:
        if plan[0] != "take":
            return Gather("matrix", maps=(plan[1], plan[2]))
        idx = plan[1]
        if not (idx.size and np.all(np.diff(idx) == 1)):
            return Gather("index", index=idx)
        a, z = int(idx[0]), int(idx[-1]) + 1
        j = int(owner[a])
        if j >= 0 and j in done and np.all(owner[a:z] == j):
            ys = eng.leaves[j].ys
            return Gather("own", block=j, start=a - ys.start, stop=z - ys.start,
                          whole=(a, z) == (ys.start, ys.stop))
        return Gather("rows", start=a, stop=z)

    return resolve


def build(eng: Any, kind: str, single: bool) -> Plan:
    """The plan of one call of variant ``kind`` (:data:`KINDS`) of the bound system ``eng``.

    Parameters
    ----------
    eng : StackedSystem
        The (bound) system.
    kind : str
        One of :data:`KINDS`.
    single : bool
        One sample in python-control's layout (n,) instead of (n, N).

    Returns
    -------
    Plan

    Raises
    ------
    ValueError
        For an unknown ``kind``.
    """
    if kind not in KINDS:
        raise ValueError(f"parameter 'kind' must be one of {KINDS}, got {kind!r}")
    instant = kind in ("instant signals", "sample")
    rates = kind in ("rhs", "derivatives")
    prune = kind == "derivatives"
    needed = eng._needed() if prune else {b.index for b in eng.leaves}
    steps = [s for s in eng._steps(instant, joint=rates) if s[0].index in needed]
    done: set[int] = set()
    resolve = _resolver(eng, done)
    outputs, have_u, joint = [], set(), set()
    for b, plan, mode in steps:
        i = b.index
        if mode == "none":
            continue
        gather = None
        if mode not in ("held", "state"):
            if plan is not None:
                gather = resolve(eng._plans[i])
                have_u.add(i)
            else:  # no feedthrough: the output function does not read u (zeros)
                gather = Gather("zeros", size=b.ninputs)
            if mode == "joint":
                joint.add(i)
        outputs.append(Output(i, mode, gather))
        done.add(i)

    def input_of(b: Any) -> Gather | None:
        if b.index in have_u:
            return None
        return resolve(eng._plans[b.index]) if b.ninputs else Gather("none")

    updates: list[Update] = []
    inputs = None
    if kind == "sample":
        for b in eng.discrete_leaves:
            if b.noutputs or b.nstates:
                updates.append(Update(b.index, "call" if b.nstates else "none",
                                      input_of(b) if b.nstates else None,
                                      eng._every[b.index], bool(b.noutputs)))
    elif not rates:
        inputs = resolve(eng._plan_all)
    else:
        for b in eng._stateful:
            mode = "joint" if b.index in joint else "linear" if b.linear is not None else "call"
            updates.append(Update(b.index, mode, input_of(b)))
    gathers = [o.gather for o in outputs] + [u.gather for u in updates] + [inputs]
    y_buffer = None
    if not prune or any(g is not None and g.reads_y for g in gathers):
        mats = any(p is not None and p[0] == "mat" for _, p, _ in steps) or (
            eng._plan_all[0] == "mat")
        y_buffer = "zeros" if prune and mats else "empty"  # unread rows meet 0 in a matmul
    return Plan(kind, eng.name, single, tuple(outputs), tuple(updates), y_buffer, eng._ny,
                eng.ninputs > 0, inputs,
                tuple((s.start, s.stop) for s in eng._discrete_slices) if rates else ())


# -- emitting code ---------------------------------------------------------------------------

_SOURCES: OrderedDict[str, Any] = OrderedDict()  # filename -> (source, its code object)
_MAX_SOURCES = 512


def _register(source: str, kind: str, name: str) -> str:
    """Put ``source`` in :mod:`linecache` under a name of its text; the name.

    Equal sources share one entry (the text holds no parameter values), and
    at most the newest :data:`_MAX_SOURCES` entries are kept.
    """
    digest = hashlib.sha1(source.encode()).hexdigest()[:12]
    filename = f"<robustpi {kind} of {name} {digest}>"
    lines = source.splitlines(keepends=True)
    linecache.cache[filename] = (len(source), None, lines, filename)
    if filename not in _SOURCES or _SOURCES[filename][0] != source:
        _SOURCES[filename] = (source, None)
    _SOURCES.move_to_end(filename)
    while len(_SOURCES) > _MAX_SOURCES:
        linecache.cache.pop(_SOURCES.popitem(last=False)[0], None)
    return filename


class _Emitter:
    """Lines of Python for one plan, and the namespace they run in."""

    def __init__(self, plan: Plan, eng: Any) -> None:
        self.plan, self.eng = plan, eng
        self.tail = "()" if plan.single else "tail"
        self.ns: dict[str, Any] = {
            "np": np, "_nd": np.ndarray, "_f8": _F8, "_held": eng._held,
            "_fit": fit, "_out": _linear_output, "_upd": _linear_update,
            "_bc": np.broadcast_to}
        for b in eng.leaves:
            self.ns[f"_b{b.index}"], self.ns[f"_p{b.index}"] = b, eng._local_of[b.index]

    @staticmethod
    def sl(s: slice) -> str:
        return f"{s.start}:{s.stop}"

    def shape(self, n: int) -> str:
        return f"({n},)" if self.plan.single else f"({n},) + tail"

    def gather(self, g: Gather, tag: str, i: int = -1) -> str:
        if g.kind == "own":
            return f"y{g.block}" if g.whole else f"y{g.block}[{g.start}:{g.stop}]"
        if g.kind == "rows":
            return f"Y[{g.start}:{g.stop}]"
        if g.kind == "index":
            self.ns[f"_i{tag}"] = g.index
            return f"Y[_i{tag}]"
        if g.kind == "matrix":
            self.ns[f"_c{tag}"], self.ns[f"_m{tag}"] = g.maps
            return f"(_c{tag} @ Y + (_m{tag} @ ext if ext is not None else 0.0))"
        if g.kind == "zeros":
            if self.plan.single:  # one read-only zero vector, made once
                zero = np.zeros(g.size)
                zero.flags.writeable = False
                self.ns[f"_zu{i}"] = zero
                return f"_zu{i}"
            return f"np.zeros(({g.size},) + {self.tail})"
        return f"np.zeros((0,) + {self.tail})"

    def checked(self, i: int, n: int, what: str, ind: str = "    ") -> list[str]:
        shape = self.shape(n)
        fix = [f"{ind}if type(r) is not _nd or r.shape != {shape} or r.dtype is not _f8:",
               f"{ind}    r = _fit(r, {n}, _b{i}, '{what}', X)"]
        if not self.plan.single and what == "output":  # a sample-free source: full shape
            fix.append(f"{ind}    r = _bc(r, {shape})")
        return fix

    def head(self) -> list[str]:
        p = self.plan
        lines = ["def _rhs(t, X, e, k, Xn):" if p.kind == "sample" else "def _rhs(t, X, e, out):"]
        if not p.single:
            lines.append("    tail = X.shape[1:]")
        if p.y_buffer:
            lines.append(f"    Y = np.{p.y_buffer}(({p.ny},) + {self.tail})")
        if p.external:
            lines.append("    ext = None if e is None else "
                         + ("e.reshape(-1)" if p.single else
                            "(e.reshape(-1) if X.ndim == 1 else e)"))
        else:
            lines.append("    ext = None")
        return lines

    def outputs(self) -> list[str]:
        lines: list[str] = []
        write = self.plan.y_buffer is not None
        for o in self.plan.outputs:
            i, b = o.block, self.eng.leaves[o.block]
            if o.mode in ("held", "state"):
                lines.append(f"    y{i} = _held[{i}]" if o.mode == "held" else
                             f"    y{i} = X[{b.xs.start}:{b.xs.start + b.noutputs}]")
                if write:
                    lines.append(f"    Y[{self.sl(b.ys)}] = y{i}")
                continue
            lines.append(f"    u{i} = {self.gather(o.gather, str(i), i)}")
            if o.mode == "joint":
                self.ns[f"_j{i}"] = info(b.sys).output_and_update
                lines.append(f"    r, d{i} = _j{i}(t, X[{self.sl(b.xs)}], u{i}, _p{i})")
                lines += self.checked(i, b.noutputs, "output")
            elif o.mode == "call":
                self.ns[f"_f{i}"] = b.outfcn
                lines.append(f"    r = _f{i}(t, X[{self.sl(b.xs)}], u{i}, _p{i})")
                lines += self.checked(i, b.noutputs, "output")
            else:  # linear
                lines.append(f"    r = _out(_b{i}, X[{self.sl(b.xs)}], u{i})")
                if not self.plan.single:
                    lines.append(f"    r = _bc(r, {self.shape(b.noutputs)})")
            lines.append(f"    y{i} = r")
            if write:
                lines.append(f"    Y[{self.sl(b.ys)}] = r")
        return lines

    def rhs_tail(self) -> list[str]:
        p = self.plan
        if p.zero_rows:
            lines = ["    if out is None:", "        dX = np.zeros(X.shape)", "    else:",
                     "        dX = out"]
            lines += [f"        dX[{a}:{z}] = 0.0" for a, z in p.zero_rows]
        else:
            lines = ["    dX = np.empty(X.shape) if out is None else out"]
        for u in p.updates:
            i, b = u.block, self.eng.leaves[u.block]
            if u.gather is not None:
                lines.append(f"    u{i} = {self.gather(u.gather, str(i), i)}")
            if u.mode == "joint":
                lines.append(f"    r = d{i}")
            elif u.mode == "linear":
                lines.append(f"    r = _upd(_b{i}, X[{self.sl(b.xs)}], u{i})")
            else:
                self.ns[f"_g{i}"] = b.updfcn
                lines.append(f"    r = _g{i}(t, X[{self.sl(b.xs)}], u{i}, _p{i})")
            lines += self.checked(i, b.nstates, "update")
            lines.append(f"    dX[{self.sl(b.xs)}] = r")
        lines.append("    return dX" if p.kind == "derivatives" else "    return dX, Y")
        return lines

    def signals_tail(self) -> list[str]:
        return [f"    U = {self.gather(self.plan.inputs, 'all')}", "    return Y, U"]

    def sample_tail(self) -> list[str]:
        lines: list[str] = []
        for u in self.plan.updates:
            i, b = u.block, self.eng.leaves[u.block]
            ind = "    "
            if u.every > 1:
                lines.append(f"    if k % {u.every} == 0:")
                ind = "        "
            if u.hold:
                lines.append(f"{ind}_held[{i}] = Y[{self.sl(b.ys)}].copy()")
            if u.mode != "none":
                self.ns[f"_g{i}"] = b.updfcn
                if u.gather is not None:
                    lines.append(f"{ind}u{i} = {self.gather(u.gather, str(i), i)}")
                lines.append(f"{ind}r = _g{i}(t, X[{self.sl(b.xs)}], u{i}, _p{i})")
                lines += self.checked(i, b.nstates, "update", ind)
                lines.append(f"{ind}Xn[{self.sl(b.xs)}] = r")
            if u.every > 1 and u.hold:
                lines += [f"    elif {i} not in _held:",
                          f"        _held[{i}] = Y[{self.sl(b.ys)}].copy()"]
        lines.append("    return Y")
        return lines


def source(plan: Plan, eng: Any) -> tuple[str, dict[str, Any]]:
    """The Python source of a plan's function and the namespace it runs in."""
    em = _Emitter(plan, eng)
    tails = {"rhs": em.rhs_tail, "derivatives": em.rhs_tail, "signals": em.signals_tail,
             "instant signals": em.signals_tail, "sample": em.sample_tail}
    lines = em.head() + em.outputs() + tails[plan.kind]()
    return "\n".join(lines) + "\n", em.ns


def emit(plan: Plan, eng: Any) -> Any:
    """The generated function of ``plan`` (its source registered with :mod:`linecache`).

    Parameters
    ----------
    plan : Plan
        From :func:`build`.
    eng : StackedSystem
        The bound system the plan was built for (its blocks and params).

    Returns
    -------
    callable
        ``f(t, X, e, out)``, or ``f(t, X, e, k, Xn)`` for a sample plan.
    """
    text, ns = source(plan, eng)
    filename = _register(text, plan.kind, plan.name)
    code = _SOURCES[filename][1]
    if code is None:  # compiled once per source text (the text holds no param values)
        code = compile(text, filename, "exec")
        _SOURCES[filename] = (text, code)
    exec(code, ns)  # noqa: S102 - generated from the plan, no user text
    return ns.pop("_rhs")  # not kept in its own globals: no reference cycle


# -- the interpreter -------------------------------------------------------------------------

def interpret(plan: Plan, eng: Any, t: Any, X: np.ndarray, e: np.ndarray | None,
              *rest: Any) -> Any:
    """Evaluate ``plan`` step by step: what its generated function returns, for tests.

    Parameters
    ----------
    plan : Plan
        From :func:`build`.
    eng : StackedSystem
        The bound system.
    t, X, e
        As for the generated function.
    *rest
        ``out`` (None or an array), or ``k, Xn`` for a sample plan.

    Returns
    -------
    Any
        The generated function's result, computed with the same numpy operations.
    """
    single = plan.single
    tail = () if single else X.shape[1:]
    Y = None if plan.y_buffer is None else getattr(np, plan.y_buffer)((plan.ny,) + tail)
    ext = None
    if plan.external and e is not None:
        ext = e.reshape(-1) if single or X.ndim == 1 else e
    y: dict[int, np.ndarray] = {}
    u: dict[int, np.ndarray] = {}
    d: dict[int, Any] = {}

    def gathered(g: Gather) -> np.ndarray:
        if g.kind == "own":
            return y[g.block] if g.whole else y[g.block][g.start:g.stop]
        if g.kind == "rows":
            return Y[g.start:g.stop]
        if g.kind == "index":
            return Y[g.index]
        if g.kind == "matrix":
            return g.maps[0] @ Y + (g.maps[1] @ ext if ext is not None else 0.0)
        return np.zeros(((g.size if g.kind == "zeros" else 0),) + tail)

    def fitted(r: Any, b: Any, n: int, what: str) -> np.ndarray:
        shape = (n,) + tail
        if type(r) is not np.ndarray or r.shape != shape or r.dtype is not _F8:
            r = fit(r, n, b, what, X)
            if not single and what == "output":
                r = np.broadcast_to(r, shape)
        return r

    for o in plan.outputs:
        b = eng.leaves[o.block]
        if o.mode == "held":
            r = eng._held[o.block]
        elif o.mode == "state":
            r = X[b.xs.start:b.xs.start + b.noutputs]
        else:
            u[o.block] = gathered(o.gather)
            args = (t, X[b.xs], u[o.block], eng._local_of[o.block])
            if o.mode == "linear":
                r = _linear_output(b, X[b.xs], u[o.block])
                if not single:
                    r = np.broadcast_to(r, (b.noutputs,) + tail)
            elif o.mode == "joint":
                r, d[o.block] = info(b.sys).output_and_update(*args)
                r = fitted(r, b, b.noutputs, "output")
            else:
                r = fitted(b.outfcn(*args), b, b.noutputs, "output")
        y[o.block] = r
        if Y is not None:
            Y[b.ys] = r
    if plan.kind in ("signals", "instant signals"):
        return Y, gathered(plan.inputs)
    if plan.kind == "sample":
        k, Xn = rest
        for up in plan.updates:
            b = eng.leaves[up.block]
            if up.every > 1 and k % up.every != 0:
                if up.hold and up.block not in eng._held:
                    eng._held[up.block] = Y[b.ys].copy()
                continue
            if up.hold:
                eng._held[up.block] = Y[b.ys].copy()
            if up.mode != "none":
                ub = u[up.block] if up.gather is None else gathered(up.gather)
                r = b.updfcn(t, X[b.xs], ub, eng._local_of[up.block])
                Xn[b.xs] = fitted(r, b, b.nstates, "update")
        return Y
    out = rest[0] if rest else None
    if plan.zero_rows:
        dX = np.zeros(X.shape) if out is None else out
        if out is not None:
            for a, z in plan.zero_rows:
                dX[a:z] = 0.0
    else:
        dX = np.empty(X.shape) if out is None else out
    for up in plan.updates:
        b = eng.leaves[up.block]
        ub = u.get(up.block) if up.gather is None else gathered(up.gather)
        if up.mode == "joint":
            r = d[up.block]
        elif up.mode == "linear":
            r = _linear_update(b, X[b.xs], ub)
        else:
            r = b.updfcn(t, X[b.xs], ub, eng._local_of[up.block])
        dX[b.xs] = fitted(r, b, b.nstates, "update")
    return dX if plan.kind == "derivatives" else (dX, Y)
