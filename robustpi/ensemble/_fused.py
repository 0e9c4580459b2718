"""A compiled (numba) right-hand side fused over a whole loop, from its block functions.

Every right-hand-side call of the numpy plan (:mod:`._plan`) is Python: it calls each
block's numpy functions on arrays of N samples, and at small N the cost is the calls
themselves. For a loop whose continuous part is made only of traceable blocks (every
block of the package, and user callables written with numpy ufuncs), this module turns
the whole call into data, a *tape* that one compiled interpreter runs
(:func:`._tape.evaluate`, compiled once per install), with no Python per call:

1. **trace** (:mod:`._trace`): each block function the "rhs" plan calls (outputs, joint
   output-and-update, updates) is called once with symbolic state, input, time and
   params; the float params are symbols, so the tape reads the params from an array
   and one tape serves every parameter value (``params=`` at simulation time, samples);
2. **build the tape** (:class:`_Builder`): the plan's walk (gathers, evaluation order,
   held outputs of discrete blocks, linear blocks, zero rows of discrete states, joint
   output-and-update calls) writes instructions over the traced values, equal ones
   merged and constant ones folded; the values get registers, reused once a value's
   last reader is past, so a tape needs few;
3. **verify** against the numpy plan at random points (states, inputs, times, params
   from the bound values and perturbed ones, both layouts): any disagreement beyond
   :data:`RTOL` makes the engine keep the numpy path.

Nothing compiles per loop: a loop costs its trace and its tape build (milliseconds), and
the interpreter comes from numba's disk cache. The verified tapes are kept with the system
object (``StackedSystem._shared``, reused by a new StackedSystem of the same object while
:func:`._fingerprint.structure` is unchanged), so simulating a loop again costs neither.
Whatever fails (a block that does not trace, numba missing, verification) leaves the
numpy plan in place; :func:`prepare` records why (:class:`FusedReport`, shown by
:meth:`StackedSystem.compiled_report`) and logs it at debug level. A loop runs on a tape
as a whole, or, when its untraceable blocks are observers (outputs no state derivative
reads), its "derivatives" calls alone (the pruned plan); any other mixed loop keeps the
numpy path for all its blocks.
Discrete blocks' sample functions stay numpy; their held outputs are inputs of the tape.

From :data:`LARGE` samples on, the engine times one call of the tape and of the numpy
plan and keeps the faster: per sample the tape calls the scalar libm functions, and
numpy's vectorised ones can win at large N.

Switch: on by default; ``ROBUSTPI_FUSED=0`` turns the fused right-hand side off (see
:func:`enabled`); ``ROBUSTPI_COMPILED=0`` turns off every use of numba.
"""

from __future__ import annotations

import copy
import hashlib
import heapq
import importlib.util
import logging
import os
import time
from dataclasses import dataclass, field
from threading import get_ident
from typing import Any

import numpy as np

from ..blockinfo import info
from . import _plan, _tape
from ._trace import Node, TraceError, as_elements, trace_call

__all__ = ["FusedReport", "RTOL", "enabled", "listing", "prepare", "report", "wrap"]

log = logging.getLogger(__name__)

NUMBA = importlib.util.find_spec("numba") is not None
"""Whether numba is installed (imported on first use only)."""

RTOL = 1e-12
"""Relative agreement the tape must reach with the numpy plan (on each row, relative to
the larger of the value and 1e-3 of the row's largest magnitude)."""


def enabled() -> bool:
    """Whether the engine uses fused right-hand sides: numba installed, ``ROBUSTPI_FUSED``
    not 0 and ``ROBUSTPI_COMPILED`` not 0.

    Returns
    -------
    bool
        Whether :meth:`StackedSystem.function` may give a tape's function.

    Examples
    --------
    >>> import os
    >>> enabled() == (NUMBA and os.environ.get("ROBUSTPI_FUSED", "") != "0"
    ...               and os.environ.get("ROBUSTPI_COMPILED", "") != "0")
    True
    """
    return (NUMBA and os.environ.get("ROBUSTPI_FUSED", "").strip() != "0"
            and os.environ.get("ROBUSTPI_COMPILED", "").strip() != "0")


@dataclass
class FusedReport:
    """Whether a bound system runs on a tape, and why not when it does not.

    ``compiled``: the engine uses the tape for its "rhs" and "derivatives" calls;
    ``derivatives_only``: for the "derivatives" calls only (the tape of the blocks the
    derivatives read: ``reason`` then says why the whole loop does not compile);
    ``reason``: why not (empty when compiled); ``note``: at N >= :data:`LARGE`, the timing
    of one call both ways (and whether the numpy plan is kept, being faster); ``blocks``:
    per block name "traced", "linear", "held", "state" or why it does not trace;
    ``compile_seconds``: the trace and tape build of this loop in this process (0 when
    another bound copy of it, or an earlier StackedSystem of the same unchanged system
    object, had made them; nothing is compiled per loop);
    ``max_error``: the largest disagreement with the numpy plan found by the verification
    (in units of :data:`RTOL`); ``digest``: the digest of the tape; ``source``: its
    listing (:func:`listing`).
    """

    compiled: bool = False
    reason: str = ""
    derivatives_only: bool = False
    note: str = ""
    blocks: dict[str, str] = field(default_factory=dict)
    compile_seconds: float = 0.0
    max_error: float = float("nan")
    digest: str = ""
    source: str = field(default="", repr=False)


def _symbolic(key: str, value: Any, user: Any = ()) -> bool:
    """Whether a param value is traced as a symbol: float scalars, and the (N,) float
    arrays of the user's params (``user``, the bound ones: per-sample values); other
    values (ints, bools, strings, a block's own vectors and matrices) are constants."""
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, (float, np.floating)):
        return True
    return isinstance(value, np.ndarray) and value.dtype.kind == "f" and (
        value.ndim == 0 or (value.ndim == 1 and key in user))


# -- the tape ------------------------------------------------------------------------------------

def _loads() -> set[int]:
    """The opcodes that load a row or a constant into a register."""
    return {_tape.LDT, _tape.LDX, _tape.LDE, _tape.LDH, _tape.LDP, _tape.LDC}


def _key(v: float) -> tuple:
    """A constant's identity: its bits (so 0.0 and -0.0 differ, every NaN is one)."""
    return ("nan",) if v != v else (float(v).hex(),)


_LOGICAL = {"bitwise_and": "logical_and", "bitwise_or": "logical_or",
            "bitwise_xor": "logical_xor", "invert": "logical_not"}


class _Builder:
    """The tape of a bound system's plan (``kind`` "rhs" or "derivatives").

    The same walk of the plan as the numpy emitter (:func:`._plan.emit`): gathers,
    evaluation order, held outputs of discrete blocks, linear blocks, zero rows of
    discrete states, joint output-and-update calls. It writes instructions in single
    static assignment form over value numbers (operands are value numbers or Python
    floats, the constants), merging equal instructions and folding constant ones; then
    :meth:`tape` drops what no store reads and gives the values registers, a register
    reused once its value's last reader is past.
    """

    def __init__(self, eng: Any, kind: str = "rhs") -> None:
        self.eng, self.kind = eng, kind
        self.plan = _plan.build(eng, kind, False)
        self.written: list[int] = []  # the rows of Y the tape writes
        self.rows: dict[tuple[int, str], int] = {}  # (block, key) -> row of P
        self.held: list[tuple[int, int]] = []  # (block, first row of H)
        self.nheld = 0
        self.blocks: dict[str, str] = {}
        # instructions: (op, dst value or -1, operand values, immediates)
        self.ins: list[tuple[int, int, tuple[int, ...], tuple[int, ...]]] = []
        self.memo: dict[tuple, int] = {}
        self.consts: list[float] = []
        self.cindex: dict[tuple, int] = {}
        self.y: dict[int, Any] = {}  # row of Y -> its operand

    # values
    def const(self, v: float) -> int:
        """The index of constant ``v`` in the tape's constants."""
        key = _key(v)
        if key not in self.cindex:
            self.cindex[key] = len(self.consts)
            self.consts.append(float(v))
        return self.cindex[key]

    def value(self, op: int, args: tuple[int, ...] = (), imm: tuple[int, ...] = ()) -> int:
        """The value of ``op`` on the values ``args`` (one instruction per distinct value)."""
        key = (op, args, imm)
        hit = self.memo.get(key)
        if hit is None:
            hit = self.memo[key] = len(self.memo)
            self.ins.append((op, hit, args, imm))
        return hit

    def reg(self, v: Any) -> int:
        """Operand ``v`` as a value (a constant is loaded)."""
        if isinstance(v, int):
            return v
        return self.value(_tape.LDC, (), (self.const(float(v)),))

    def store(self, op: int, row: int, v: Any) -> None:
        self.ins.append((op, -1, () if op == _tape.ZDX else (self.reg(v),), (row,)))

    def load(self, op: int, row: int = 0) -> int:
        return self.value(op, (), (row,))

    def apply(self, name: str, args: list[Any]) -> Any:
        """ufunc ``name`` (or "where") on operands: a value, or a float when all are floats."""
        if all(isinstance(a, float) for a in args):
            with np.errstate(all="ignore"):
                if name == "where":
                    return args[1] if args[0] else args[2]
                name = _LOGICAL.get(name, name)  # booleans are the floats 0 and 1 here
                return float(getattr(np, name)(*[np.float64(a) for a in args]))
        if name == "where":
            return self.value(_tape.WHERE, tuple(self.reg(a) for a in args))
        if name == "power" or name == "float_power":
            if isinstance(args[1], float) and args[1] == 2.0:  # x * x, exactly pow(x, 2)
                return self.value(_tape.SQUARE, (self.reg(args[0]),))
        elif name == "multiply" or name == "add" or name == "subtract":
            # a constant operand as an immediate: c * x, x + c and x - c = x + (-c), c - x =
            # (-x) + c are the same IEEE operations; 1 * x is x
            i = 0 if isinstance(args[0], float) else 1 if isinstance(args[1], float) else -1
            if i >= 0:
                c, x = args[i], args[1 - i]
                if name == "multiply":
                    return x if c == 1.0 else self.value(_tape.SCALE, (x,), (self.const(c),))
                if name == "subtract":
                    c = -c if i == 1 else c
                    x = x if i == 1 else self.value(_tape.NEG, (x,))
                return self.value(_tape.ADDC, (x,), (self.const(c),))
        if name in _tape.BINARY:
            return self.value(_tape.BINARY[name], (self.reg(args[0]), self.reg(args[1])))
        if name in _tape.UNARY:
            return self.value(_tape.UNARY[name], (self.reg(args[0]),))
        raise TraceError(f"np.{name} has no instruction")

    def combination(self, terms: list[tuple[float, Any]]) -> Any:
        """sum(c * v) over the terms (c float, v an operand), in order, zero coefficients
        dropped: the linear maps of gathers and of linear blocks."""
        acc: Any = None
        for c, v in terms:
            c = float(c)
            if c == 0.0:
                continue
            if isinstance(v, float):
                term = c * v
                acc = term if acc is None else (
                    acc + term if isinstance(acc, float) else self.apply("add", [acc, term]))
                continue
            if acc is None:
                acc = v if c == 1.0 else self.value(_tape.NEG, (v,)) if c == -1.0 else \
                    self.value(_tape.SCALE, (v,), (self.const(c),))
            elif c == 1.0:
                acc = self.apply("add", [acc, v])
            elif c == -1.0:
                acc = self.apply("subtract", [acc, v])
            else:
                acc = self.value(_tape.AXPY, (self.reg(acc), v), (self.const(c),))
        return 0.0 if acc is None else acc

    # the plan
    def gather(self, g: _plan.Gather | None, b: Any) -> list[Any]:
        eng = self.eng
        if g is None or g.kind == "none":
            return []
        if g.kind == "zeros":
            return [0.0] * g.size
        if g.kind == "own":
            start = eng.leaves[g.block].ys.start
            return [self.y[start + r] for r in range(g.start, g.stop)]
        if g.kind == "rows":
            return [self.y[r] for r in range(g.start, g.stop)]
        if g.kind == "index":
            return [self.y[int(r)] for r in g.index]
        connect, external = g.maps
        return [self.combination(
            [(c, self.y[r]) for r, c in enumerate(connect[j]) if c != 0.0]
            + [(c, self.load(_tape.LDE, r)) for r, c in enumerate(external[j]) if c != 0.0])
            for j in range(connect.shape[0])]

    def call(self, fn: Any, b: Any, sizes: tuple[int, ...], u: list[Any], what: str) -> list[Any]:
        """Trace ``fn`` of block ``b`` and write its instructions: the operands of its results."""
        if getattr(b.sys, "traceable", True) is False:
            raise TraceError("the block declares traceable = False")
        graph, result, _ = trace_call(fn, b.nstates, b.ninputs,
                                      dict(self.eng._local_of[b.index]),
                                      lambda k, v: _symbolic(k, v, self.eng.params))
        parts = result if len(sizes) > 1 else (result,)
        if len(sizes) > 1 and (not isinstance(result, tuple) or len(result) != len(sizes)):
            raise TraceError(f"its {what} function did not return {len(sizes)} results")
        outs: list[Any] = []
        for part, n in zip(parts, sizes, strict=True):
            outs += as_elements(part, n)
        reach: set[int] = set()
        stack = [o for o in outs if isinstance(o, Node)]
        while stack:
            node = stack.pop()
            if node.id not in reach:
                reach.add(node.id)
                stack.extend(a for a in node.args if isinstance(a, Node))
        val: dict[int, Any] = {}
        for i in sorted(reach):
            node = graph.nodes[i]
            if node.op == "leaf":
                leaf = node.args[0]
                if leaf[0] == "t":
                    val[i] = self.load(_tape.LDT)
                elif leaf[0] == "x":
                    val[i] = self.load(_tape.LDX, b.xs.start + leaf[1])
                elif leaf[0] == "u":
                    val[i] = u[leaf[1]]
                else:
                    key = (b.index, leaf[1])
                    if key not in self.rows:
                        self.rows[key] = len(self.rows)
                    val[i] = self.load(_tape.LDP, self.rows[key])
                continue
            args = [val[a.id] if isinstance(a, Node) else float(a) for a in node.args]
            if node.op in ("positive", "float"):
                val[i] = args[0]
            else:
                val[i] = self.apply(node.op, args)
        return [val[o.id] if isinstance(o, Node) else float(o) for o in outs]

    def linear(self, mats: tuple[np.ndarray, np.ndarray], b: Any, u: list[Any],
               with_u: bool) -> list[Any]:
        first, second = mats
        xs = [self.load(_tape.LDX, b.xs.start + j) for j in range(b.nstates)]
        return [self.combination(list(zip(first[r], xs, strict=True))
                                 + (list(zip(second[r], u, strict=True)) if with_u else []))
                for r in range(first.shape[0])]

    def build(self) -> None:
        """Walk the plan: every instruction of the call."""
        eng, plan = self.eng, self.plan
        joint: dict[int, list[Any]] = {}
        inputs: dict[int, list[Any]] = {}
        for o in plan.outputs:
            b = eng.leaves[o.block]
            rows = range(b.ys.start, b.ys.stop)
            if o.mode == "held":
                self.held.append((o.block, self.nheld))
                vals = [self.load(_tape.LDH, self.nheld + j) for j in range(b.noutputs)]
                self.nheld += b.noutputs
                self.blocks[b.name] = "held"
            elif o.mode == "state":
                vals = [self.load(_tape.LDX, b.xs.start + j) for j in range(b.noutputs)]
                self.blocks[b.name] = "state"
            else:
                u = inputs[o.block] = self.gather(o.gather, b)
                if o.mode == "linear":
                    _, _, C, D = b.linear
                    vals = self.linear((C, D), b, u, b.feedthrough)
                    self.blocks[b.name] = "linear"
                else:
                    try:
                        if o.mode == "joint":
                            res = self.call(info(b.sys).output_and_update, b,
                                            (b.noutputs, b.nstates), u, "joint")
                            vals, joint[o.block] = res[:b.noutputs], res[b.noutputs:]
                        else:
                            vals = self.call(b.outfcn, b, (b.noutputs,), u, "output")
                    except TraceError as err:
                        self.blocks[b.name] = str(err)
                        raise TraceError(f"block '{b.name}' ({o.mode} output): {err}") from None
                    self.blocks[b.name] = "traced"
            for r, v in zip(rows, vals, strict=True):
                self.written.append(r)
                self.y[r] = v
                self.store(_tape.STY, r, v)
        for a, z in plan.zero_rows:
            for r in range(a, z):
                self.store(_tape.ZDX, r, 0.0)
        for up in plan.updates:
            b = eng.leaves[up.block]
            u = inputs.get(up.block) if up.gather is None else self.gather(up.gather, b)
            if up.mode == "joint":
                vals = joint[up.block]
            elif up.mode == "linear":
                A, B, _, _ = b.linear
                vals = self.linear((A, B), b, u, True)
                self.blocks.setdefault(b.name, "linear")
            else:
                try:
                    vals = self.call(b.updfcn, b, (b.nstates,), u, "update")
                except TraceError as err:
                    self.blocks[b.name] = str(err)
                    raise TraceError(f"block '{b.name}' (update): {err}") from None
                self.blocks[b.name] = "traced"
            for j, v in enumerate(vals):
                self.store(_tape.STDX, b.xs.start + j, v)

    def tape(self) -> _tape.Tape:
        """The instructions with registers: dead values dropped, registers reused."""
        live: set[int] = set()
        kept = []
        for ins in reversed(self.ins):  # what the stores read
            op, dst, args, _ = ins
            if dst < 0 or dst in live:
                kept.append(ins)
                live.update(args)
        kept.reverse()
        # loads (no operands) just before their first reader: a register is taken late
        loads = _loads()
        first: dict[int, int] = {}
        for i, (_, _, args, _) in enumerate(kept):
            for a in args:
                first.setdefault(a, i)
        sunk: dict[int, list] = {}
        for ins in kept:
            if ins[0] in loads:
                sunk.setdefault(first[ins[1]], []).append(ins)
        order = []
        for i, ins in enumerate(kept):
            order += sunk.get(i, [])
            if ins[0] not in loads:
                order.append(ins)
        kept = order
        last: dict[int, int] = {}
        for i, (_, _, args, _) in enumerate(kept):
            for a in args:
                last[a] = i
        where: dict[int, int] = {}
        free: list[int] = []
        nreg = 0
        code = np.zeros((len(kept), 5), dtype=np.int64)
        # what each value reads: time 1, inputs 2, held outputs 4, params 8, states 16
        reads = {_tape.LDT: 1, _tape.LDE: 2, _tape.LDH: 4, _tape.LDP: 8, _tape.LDX: 16,
                 _tape.LDC: 0}
        mask: dict[int, int] = {}
        for i, (op, dst, args, imm) in enumerate(kept):
            regs = [where[a] for a in args]
            for a in set(args):  # an operand read for the last time frees its register
                if last[a] == i:  # (every instruction reads a column before writing it)
                    heapq.heappush(free, where.pop(a))
            if dst >= 0:
                bits = reads[op] if op in loads else 0
                for a in args:
                    bits |= mask[a]
                mask[dst] = bits
                if free:
                    r = heapq.heappop(free)
                else:
                    r, nreg = nreg, nreg + 1
                where[dst] = r
            if op in loads:
                row = [op, where[dst], imm[0], 0, 0]
            elif dst < 0:  # a store: (op, row, value)
                row = [op, imm[0], regs[0] if regs else 0, 0, 0]
            elif op == _tape.SCALE or op == _tape.ADDC:
                row = [op, where[dst], regs[0], imm[0], 0]
            elif op == _tape.AXPY:
                row = [op, where[dst], regs[0], regs[1], imm[0]]
            else:
                row = [op, where[dst]] + regs + [0] * (3 - len(regs))
            if dst >= 0 and op not in loads and not mask[dst] & 16:
                row[0] += _tape.UNIFORM * (1 + mask[dst])  # reads no state
            code[i] = row
        eng = self.eng
        return _tape.Tape(code, np.array(self.consts), nreg, eng.nstates, eng._ny,
                          eng.ninputs, self.nheld, len(self.rows))


def listing(tape: _tape.Tape) -> str:
    """A tape as text, one instruction a line (what :attr:`FusedReport.source` shows)."""
    lines = [f"# {len(tape.code)} instructions, {tape.nreg} registers, "
             f"{len(tape.consts)} constants"]
    consts = tape.consts.tolist()
    names = {v: k for k, v in {**_tape.OPS, **_tape.BINARY, **_tape.UNARY}.items()}
    for op, d, a, b, c in tape.code.tolist():
        mark = "  # no state" if op >= _tape.UNIFORM else ""
        op &= _tape.UNIFORM - 1
        name = names.get(op, str(op))
        if op in _loads():
            src = f"const {consts[a]!r}" if op == _tape.LDC else f"row {a}"
            lines.append(f"r{d} = {name} {src}")
        elif op in (_tape.STY, _tape.STDX):
            lines.append(f"{name} row {d} = r{a}")
        elif op == _tape.ZDX:
            lines.append(f"{name} row {d}")
        elif op == _tape.SCALE:
            lines.append(f"r{d} = {consts[b]!r} * r{a}")
        elif op == _tape.ADDC:
            lines.append(f"r{d} = r{a} + {consts[b]!r}")
        elif op == _tape.AXPY:
            lines.append(f"r{d} = r{a} + {consts[c]!r} * r{b}")
        elif op == _tape.WHERE:
            lines.append(f"r{d} = where(r{a}, r{b}, r{c})")
        elif op in _tape.BINARY.values():
            lines.append(f"r{d} = {name}(r{a}, r{b})")
        else:
            lines.append(f"r{d} = {name}(r{a})")
        lines[-1] += mark
    return "\n".join(lines) + "\n"


_NO_T = np.zeros(0)
_EMPTY = np.zeros((0, 1))


@dataclass
class _Layout:
    """What the builder made of a loop's structure: shared by every bound copy of it."""

    tape: Any  # the _tape.Tape
    digest: str
    rows: list[tuple[int, str]]  # (block, key) of each row of P
    held: list[tuple[int, int]]
    nheld: int
    written: list[int]
    blocks: dict[str, str]
    seconds: float  # the trace and tape build
    verified: float | None = None  # the full verification's error, once made
    checked: dict[str, float] = field(default_factory=dict)  # check()'s error by P's digest
    source: str = ""  # the listing, once made


class _Fused:
    """A bound system's tape with its param array and its tables.

    ``tape`` (:class:`._tape.Tape`), ``P`` the traced params (one column, or one per
    sample), ``held`` the (block, first row of H) of the held outputs, read from
    ``held_values`` (the bound system's dict of them) by :meth:`held_array`.
    """

    def __init__(self, layout: _Layout, eng: Any) -> None:
        self.P = self.params(layout, eng)
        self.tape = _tape.constant_rows(layout.tape, self.P)  # for this P: its one-value rows
        self.code, self.consts = self.tape.code, self.tape.consts
        self.width = max(self.tape.nreg, 1)
        self.held = list(layout.held)
        self.nheld = layout.nheld
        self.n, self.ny, self.ne = eng.nstates, eng._ny, eng.ninputs
        self.free = self.P.shape[1] == 1  # every param one value: any number of columns
        self.held_values = eng._held  # the dict the sample function fills (not eng: no cycle)
        self.sizes = {i: eng.leaves[i].noutputs for i, _ in layout.held}
        self._scratch: dict[int, np.ndarray] = {}  # R by thread (evaluate releases the GIL)

    @staticmethod
    def params(layout: _Layout, eng: Any) -> np.ndarray:
        """P (nparams, N or 1): the traced params' values, one column per sample."""
        values = [eng._local_of[b][key] for (b, key) in layout.rows]
        lengths = {np.shape(v)[0] for v in values if np.ndim(v) == 1}
        if len(lengths) > 1:
            raise TraceError("params of different lengths")
        P = np.empty((len(values), max(lengths, default=1)))
        for r, v in enumerate(values):
            P[r] = v
        return P

    def run(self, t: Any, X2: np.ndarray, e: Any, held: dict, dX2: np.ndarray,
            Y2: np.ndarray) -> bool:
        """Evaluate into dX2, Y2 (both (., N)); False when the call's shapes are not the
        tape's (the caller then takes the numpy path)."""
        N = X2.shape[1]
        if (not self.free and self.P.shape[1] != N) or X2.dtype.char != "d" \
                or dX2.dtype.char != "d":
            return False
        if type(t) is float or type(t) is np.float64 or type(t) is int:
            t0, T = float(t), _NO_T
        else:
            T = np.asarray(t, dtype=float).reshape(-1)
            if T.size == 1:
                t0, T = float(T[0]), _NO_T
            elif T.size != N:
                return False
            else:
                t0, T = 0.0, _c(T)
        if e is None or not self.ne:
            E = _EMPTY
        else:
            E = np.asarray(e, dtype=float).reshape(self.ne, -1)
            if E.shape[1] not in (1, N):
                return False
            E = _c(E)
        if self.nheld:
            parts = [np.asarray(held[i], dtype=float).reshape(self.sizes[i], -1)
                     for i, _ in self.held]
            cols = {p.shape[1] for p in parts}
            if not cols <= {1, N} or len(cols) > 1:
                return False
            H = np.concatenate(parts) if len(parts) > 1 else np.array(parts[0])
        else:
            H = _EMPTY
        # the interpreter is compiled for C-contiguous, writeable float64 arrays only
        dX3 = dX2 if dX2.flags.c_contiguous else np.empty(dX2.shape)
        Y3 = Y2 if Y2.flags.c_contiguous else np.empty(Y2.shape)
        R = self._scratch.get(get_ident())
        if R is None:
            R = self._scratch[get_ident()] = np.empty((self.width, _tape.CHUNK))
        _tape.evaluate(self.code, self.consts, t0, T, _c(X2), E, H, self.P, dX3, Y3, R)
        if dX3 is not dX2:
            dX2[...] = dX3
        if Y3 is not Y2:
            Y2[...] = Y3
        return True


def _c(a: np.ndarray) -> np.ndarray:
    """``a`` as a C-contiguous, writeable array (itself when it is one)."""
    f = a.flags
    return a if f.c_contiguous and f.writeable else np.array(a, order="C")


def _wrap_rhs(fz: _Fused, numpy_fn: Any, derivatives: bool, single: bool) -> Any:
    n, ny, held = fz.n, fz.ny, fz.held_values

    if single:
        def rhs(t, X, e, out):
            if X.ndim != 1:
                return numpy_fn(t, X, e, out)
            into = out is not None and out.flags.c_contiguous  # a view of out, else a copy
            dX2 = out.reshape(n, 1) if into else np.empty((n, 1))
            Y2 = np.empty((ny, 1))
            if not fz.run(t, X.reshape(n, 1), e, held, dX2, Y2):
                return numpy_fn(t, X, e, out)
            if out is not None and not into:
                out[...] = dX2[:, 0]
            dX = out if out is not None else dX2[:, 0]
            return dX if derivatives else (dX, Y2[:, 0])
    else:
        def rhs(t, X, e, out):
            if X.ndim != 2:
                return numpy_fn(t, X, e, out)
            dX = np.empty(X.shape) if out is None else out
            Y = np.empty((ny, X.shape[1]))
            if not fz.run(t, X, e, held, dX, Y):
                return numpy_fn(t, X, e, out)
            return dX if derivatives else (dX, Y)
    rhs.fused = True
    rhs.tape = fz.tape  # for compiled callers (the drivers): the tape and its arrays
    rhs.fz = fz
    return rhs


def wrap(eng: Any, kind: str, single: bool, numpy_fn: Any) -> Any:
    """The fused function of variant ``kind`` ("rhs" or "derivatives") of the bound system
    ``eng``, or ``numpy_fn`` when the system has no verified tape (:func:`prepare`).

    Parameters
    ----------
    eng : StackedSystem
        The bound system.
    kind : {"rhs", "derivatives"}
        The variant.
    single : bool
        python-control's layout (n,) instead of (n, N).
    numpy_fn : callable
        The numpy plan's function of the same variant: the fallback (also for a call
        whose shapes the tape was not made for).

    Returns
    -------
    callable
        ``f(t, X, e, out)`` as the numpy plan's function.
    """
    fz = prepare(eng)
    if fz is None and kind == "derivatives":
        fz = prepare(eng, "derivatives")  # the blocks the derivatives read may all trace
    if fz is None:
        return numpy_fn
    fused = _wrap_rhs(fz, numpy_fn, kind == "derivatives", single)
    if single or eng.nsamples < LARGE or fz.nheld:
        return fused
    return fused if _faster(eng, fused, numpy_fn) else numpy_fn


LARGE = 200
"""From this many samples on, :func:`wrap` times the tape against the numpy plan and
keeps the faster (numpy's vectorised transcendental functions can win at large N)."""


def _faster(eng: Any, fused: Any, numpy_fn: Any) -> bool:
    """Whether ``fused`` is not slower than ``numpy_fn`` on the bound system (best of 3)."""
    X = np.full((eng.nstates, eng.nsamples), 0.1)
    e = np.zeros((eng.ninputs, 1)) if eng.ninputs else None
    best = {}
    with np.errstate(all="ignore"):
        for name, fn in (("fused", fused), ("numpy", numpy_fn)):
            fn(0.5, X, e, None)
            times = []
            for _ in range(3):
                start = time.perf_counter()
                fn(0.5, X, e, None)
                times.append(time.perf_counter() - start)
            best[name] = min(times)
    note = (f"at N = {eng.nsamples} one call takes {1e6 * best['fused']:.0f} us compiled, "
            f"{1e6 * best['numpy']:.0f} us numpy")
    keep = best["fused"] <= 1.1 * best["numpy"]
    for slot in ("fused report", "fused derivatives report"):
        if slot in eng._plan_cache:
            eng._plan_cache[slot].note = note + ("" if keep else ": the numpy plan is used")
    return keep


def prepare(eng: Any, kind: str = "rhs") -> _Fused | None:
    """The bound system's verified tape of plan ``kind`` (made once per bound system), or None.

    ``kind`` "rhs" is the tape of every block (dX and Y); "derivatives" the tape of
    the blocks the derivatives read (the pruned plan), tried when the former fails (a
    loop whose untraceable blocks are observers). The report (:class:`FusedReport`) is
    kept with the system's generated functions (``eng._plan_cache["fused report"]``,
    and ``"fused derivatives report"``).
    """
    cache = eng._plan_cache
    slot = "fused" if kind == "rhs" else "fused derivatives"
    if slot in cache:
        return cache[slot]
    report = FusedReport()
    fz = None
    try:
        fz = _build(eng, report, kind)
    except TraceError as err:
        report.reason = f"not traceable: {err}"
    except Exception as err:  # noqa: BLE001 - numba refusing the code, or anything else
        report.reason = f"{type(err).__name__}: {err}"
    report.compiled = fz is not None
    if fz is None:
        log.debug("robustpi: loop '%s' keeps the numpy right-hand side: %s", eng.name,
                  report.reason)
    cache[slot], cache[slot + " report"] = fz, report
    return fz


def _constant(value: Any) -> Any:
    """A hashable stand-in for a param value the trace takes as a constant."""
    if isinstance(value, np.ndarray):
        return (value.dtype.str, value.shape, hashlib.sha1(value.tobytes()).hexdigest())
    try:
        hash(value)
    except TypeError:
        return ("id", id(value))
    return (type(value).__name__, value)


def _signature(eng: Any, kind: str) -> tuple:
    """What the tape depends on besides the structure: which params are
    symbols and the values of the others (the structure is the unbound system's)."""
    return (kind,) + tuple(
        tuple((key, "sym" if _symbolic(key, v, eng.params) else _constant(v))
              for key, v in local.items())
        for local in eng._local_of)


def _layout(eng: Any, kind: str) -> _Layout:
    """The layout of ``eng``'s structure and param signature, traced once per unbound system."""
    shared = eng._shared
    key = ("fused", _signature(eng, kind))
    hit = shared.get(key)
    if isinstance(hit, TraceError):  # a fresh error each time: a raised one keeps frames
        err = TraceError(str(hit))
        err.blocks = hit.blocks
        raise err
    if hit is not None:
        return hit
    start = time.perf_counter()
    bd = _Builder(eng, kind)
    try:
        bd.build()
    except TraceError as err:
        err.blocks = dict(bd.blocks)
        kept = TraceError(str(err))  # no traceback: its frames would hold the system
        kept.blocks = err.blocks
        shared[key] = kept
        raise
    tape = bd.tape()
    digest = hashlib.sha256(tape.code.tobytes() + tape.consts.tobytes()).hexdigest()[:20]
    layout = _Layout(tape, digest, list(bd.rows), bd.held, bd.nheld, bd.written,
                     dict(bd.blocks), time.perf_counter() - start)
    shared[key] = layout
    return layout


def _build(eng: Any, report: FusedReport, kind: str) -> _Fused | None:
    if not NUMBA:
        report.reason = "numba is not installed"
        return None
    _tape.warm()
    fresh = ("fused", _signature(eng, kind)) not in eng._shared
    try:
        layout = _layout(eng, kind)
    except TraceError as err:
        report.blocks = dict(getattr(err, "blocks", {}))
        raise
    report.blocks, report.digest = dict(layout.blocks), layout.digest
    if not layout.source:
        layout.source = listing(layout.tape)
    report.source = layout.source
    report.compile_seconds = layout.seconds if fresh else 0.0
    fz = _Fused(layout, eng)
    if layout.verified is None:  # the full verification, once per layout
        layout.verified = verify(eng, fz, layout)
    key = hashlib.sha1(fz.P.tobytes() + repr(fz.P.shape).encode()).hexdigest()
    if key not in layout.checked:  # and at this system's own values (once per values)
        if len(layout.checked) > 64:
            layout.checked.clear()
        layout.checked[key] = check(eng, fz, layout)
    err = max(layout.verified, layout.checked[key])
    report.max_error = err
    if not err <= 1.0:
        report.reason = (f"the tape disagrees with the numpy plan: error "
                         f"{err * RTOL:.3g} relative (limit {RTOL:g})")
        return None
    return fz


# -- verification ----------------------------------------------------------------------------

def _points(eng: Any, layout: _Layout, M: int, rng: np.random.Generator,
            perturb: bool = True) -> dict[str, Any]:
    """Param values of M verification samples: the bound ones, then perturbed ones."""
    vp: dict[str, Any] = {}
    keys = {key for _, key in layout.rows} | set(eng.params)
    for key in sorted(keys):
        owner = next((b for (b, k) in layout.rows if k == key), None)
        value = eng._local_of[owner][key] if owner is not None else eng.params[key]
        if not _symbolic(key, value, eng.params):
            if key in eng.params:  # a block's own constants come with its params
                vp[key] = value
            continue
        base = np.broadcast_to(np.asarray(value, dtype=float), (max(np.size(value), 1),))
        cols = base[rng.integers(0, base.size, M)].copy()
        if perturb:
            cols[min(2, M):] *= 1.0 + 0.05 * rng.standard_normal(M - min(2, M))
        vp[key] = cols
    return vp


def _error(c: np.ndarray, r: np.ndarray) -> float:
    """The largest disagreement in units of :data:`RTOL` (row-relative, NaN = NaN)."""
    c2, r2 = c.reshape(c.shape[0], -1), r.reshape(r.shape[0], -1)
    if c2.shape != r2.shape:
        return np.inf
    same = (c2 == r2) | (np.isnan(c2) & np.isnan(r2))
    with np.errstate(all="ignore"):
        fin = np.where(np.isfinite(r2), np.abs(r2), 0.0)
        scale = np.maximum(np.abs(r2), 1e-3 * fin.max(axis=1, keepdims=True))
        scale = np.maximum(scale, 1e-300)
        err = np.where(same, 0.0, np.abs(c2 - r2) / scale / RTOL)
    err = np.where(np.isnan(err), np.inf, err)
    return float(err.max(initial=0.0))


def verify(eng: Any, fz: _Fused, layout: _Layout, M: int = 12, seed: int = 20140514,
           full: bool = True) -> float:
    """The largest disagreement (in units of :data:`RTOL`) of the tape with the numpy plan.

    At M random points of a copy of ``eng`` bound to the bound param values and to
    perturbed ones: states of three scales, random external inputs, held outputs and
    times, in the stacked layout, with one time per sample, and in the single layout
    (``full=False``: the stacked layout at the bound values only).
    """
    rng = np.random.default_rng(seed)
    vp = _points(eng, layout, M, rng, perturb=full)
    vb = eng.bind(vp, M)
    n, ny = eng.nstates, eng._ny
    scales = np.repeat([1.0, 0.1, 5.0], -(-M // 3))[:M]
    X = rng.standard_normal((n, M)) * scales
    e = rng.standard_normal((eng.ninputs, 1)) if eng.ninputs else None
    for i, _ in fz.held:
        vb._held[i] = rng.standard_normal((eng.leaves[i].noutputs, M))
    vz = _Fused(layout, vb)
    ref = _plan.emit(_plan.build(vb, "rhs", False), vb)
    rows = np.array(layout.written, dtype=int)
    worst = 0.0
    with np.errstate(all="ignore"):
        for t in (float(rng.uniform(0, 10)), float(rng.uniform(0, 100)))[:2 if full else 1]:
            dX_r, Y_r = ref(t, X, e, None)
            dX, Y = np.empty((n, M)), np.empty((ny, M))
            if not vz.run(t, X, e, vb._held, dX, Y):
                return np.inf
            worst = max(worst, _error(dX, dX_r), _error(Y[rows], Y_r[rows]))
        if not full:
            return worst
        ts = rng.uniform(0, 10, M)
        try:
            dX_r, Y_r = ref(ts, X, e, None)
        except Exception:  # noqa: BLE001 - a block that takes a float time only
            dX_r = None
        if dX_r is not None and np.shape(dX_r) == (n, M):
            dX, Y = np.empty((n, M)), np.empty((ny, M))
            if not vz.run(ts, X, e, vb._held, dX, Y):
                return np.inf
            worst = max(worst, _error(dX, dX_r))
        # the single layout, python-control's own: scalar params
        v1 = {k: (v[0] if isinstance(v, np.ndarray) and v.ndim == 1 else v)
              for k, v in vp.items()}
        b1 = eng.bind(v1, 1)
        for i, _ in fz.held:
            b1._held[i] = vb._held[i][:, 0].copy()
        ref1 = _plan.emit(_plan.build(b1, "rhs", True), b1)
        z1 = _Fused(layout, b1)
        one = _wrap_rhs(z1, None, False, True)
        x = X[:, 0].copy()
        t = float(rng.uniform(0, 10))
        e1 = None if e is None else e.reshape(-1)
        dx_r, y_r = ref1(t, x, e1, None)
        dx, y = one(t, x, e1, None)
        worst = max(worst, _error(dx[:, None], np.asarray(dx_r)[:, None]),
                    _error(y[rows, None], np.asarray(y_r)[rows, None]))
    return worst


def check(eng: Any, fz: _Fused, layout: _Layout, seed: int = 19) -> float:
    """:func:`verify` at the bound system's own param values (each bound copy, cheaply).

    Random states of three scales and inputs in the stacked layout with the system's own
    samples, against the plan's interpreter (:func:`._plan.interpret`).
    """
    rng = np.random.default_rng(seed)
    M = fz.P.shape[1] if not fz.free else 3
    n, ny = eng.nstates, eng._ny
    X = rng.standard_normal((n, M)) * np.repeat([1.0, 0.1, 5.0], -(-M // 3))[:M]
    e = rng.standard_normal((eng.ninputs, 1)) if eng.ninputs else None
    vb = copy.copy(eng)  # the same params; its own held outputs
    vb._held = {i: rng.standard_normal((eng.leaves[i].noutputs, M)) for i, _ in fz.held}
    t = float(rng.uniform(0, 10))
    rows = np.array(layout.written, dtype=int)
    with np.errstate(all="ignore"):
        dX_r, Y_r = _plan.interpret(_plan.build(vb, "rhs", False), vb, t, X, e)
        dX, Y = np.empty((n, M)), np.empty((ny, M))
        if not _Fused(layout, vb).run(t, X, e, vb._held, dX, Y):
            return np.inf
        return max(_error(dX, dX_r), _error(Y[rows], Y_r[rows]))


def report(eng: Any) -> FusedReport:
    """The :class:`FusedReport` of the tape the bound system ``eng`` uses (made if needed).

    With the fused right-hand side off (:func:`enabled`), a report that says so.
    """
    if not enabled():
        return FusedReport(reason="the fused right-hand side is off (ROBUSTPI_FUSED=0 or "
                                  "ROBUSTPI_COMPILED=0, or numba is not installed)")
    if prepare(eng) is not None:
        return eng._plan_cache["fused report"]
    whole = eng._plan_cache["fused report"]
    if prepare(eng, "derivatives") is None:
        return whole
    part = eng._plan_cache["fused derivatives report"]
    return FusedReport(compiled=True, reason=whole.reason, derivatives_only=True,
                       note=part.note, blocks=whole.blocks | part.blocks,
                       compile_seconds=part.compile_seconds, max_error=part.max_error,
                       digest=part.digest, source=part.source)
