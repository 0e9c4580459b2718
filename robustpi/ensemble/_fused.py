"""A compiled (numba) right-hand side fused over a whole loop, generated from its block functions.

Every right-hand-side call of the numpy plan (:mod:`._plan`) is Python: it calls each
block's numpy functions on arrays of N samples, and at small N the cost is the calls
themselves. For a loop whose continuous part is made only of traceable blocks (every
block of the package, and user callables written with numpy ufuncs), this module writes
one function that loops over the N samples and computes every block of the loop per
sample in compiled code, with no Python per call:

1. **trace** (:mod:`._trace`): each block function the "rhs" plan calls (outputs, joint
   output-and-update, updates) is called once with symbolic state, input, time and
   params; the float params are symbols, so the kernel takes the params as an array
   and one kernel serves every parameter value (``params=`` at simulation time, samples);
2. **emit**: a scalar numba function per traced block function, then one fused kernel
   ``kernel(t0, T, X, E, H, P, dX, Y)`` that follows the plan (gathers, evaluation
   order, held outputs of discrete blocks, linear blocks, zero rows of discrete
   states) for each sample column ``k``;
3. **compile** with ``numba.njit(cache=True)``: the source is written to a file named
   by the digest of its text (:func:`cache_dir`), so numba's on-disk cache is keyed on
   the generated text and never stale; equal loops share one kernel in a process;
4. **verify** against the numpy plan at random points (states, inputs, times, params
   from the bound values and perturbed ones, both layouts): any disagreement beyond
   :data:`RTOL` makes the engine keep the numpy path.

Whatever fails (a block that does not trace, numba missing or refusing the code,
verification) leaves the numpy plan in place; :func:`prepare` records why
(:class:`FusedReport`, shown by :meth:`StackedSystem.compiled_report`) and logs it at
debug level. A loop compiles as a whole, or, when its untraceable blocks are observers
(outputs no state derivative reads), its "derivatives" calls alone (the pruned plan);
any other mixed loop keeps the numpy path for all its blocks. Discrete blocks' sample
functions stay numpy; their held outputs are inputs of the kernel.

From :data:`LARGE` samples on, the engine times one call of the kernel and of the numpy
plan and keeps the faster: per sample the kernel calls the scalar libm functions, and
numpy's vectorised ones can win at large N.

Switch: ``ROBUSTPI_FUSED=1`` turns the fused right-hand side on, ``0`` off
(default: off, see :func:`enabled`); ``ROBUSTPI_COMPILED=0`` turns off every use of numba.
"""

from __future__ import annotations

import copy
import hashlib
import importlib.util
import logging
import os
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..blockinfo import info
from . import _plan
from ._trace import Node, TraceError, as_elements, trace_call

__all__ = ["FusedReport", "RTOL", "cache_dir", "enabled", "prepare", "report", "wrap"]

log = logging.getLogger(__name__)

NUMBA = importlib.util.find_spec("numba") is not None
"""Whether numba is installed (imported on first use only)."""

RTOL = 1e-12
"""Relative agreement the compiled kernel must reach with the numpy plan (on each row,
relative to the larger of the value and 1e-3 of the row's largest magnitude)."""

_KERNELS: dict[str, Any] = {}
"""Compiled kernels by the digest of their source (one per distinct loop and process)."""
_LOCK = threading.Lock()


def enabled() -> bool:
    """Whether the engine uses fused kernels: ``ROBUSTPI_FUSED=1``, numba installed, and
    ``ROBUSTPI_COMPILED`` not 0.

    Examples
    --------
    >>> import os
    >>> enabled() == (NUMBA and os.environ.get("ROBUSTPI_FUSED", "") == "1"
    ...               and os.environ.get("ROBUSTPI_COMPILED", "") != "0")
    True
    """
    return (NUMBA and os.environ.get("ROBUSTPI_FUSED", "").strip() == "1"
            and os.environ.get("ROBUSTPI_COMPILED", "").strip() != "0")


def cache_dir() -> Path | None:
    """Where the generated sources and numba's cache of them live (None: no disk cache).

    ``ROBUSTPI_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/robustpi/fused`` or
    ``~/.cache/robustpi/fused``, else a folder in the temporary directory.
    """
    env = os.environ.get("ROBUSTPI_CACHE_DIR", "").strip()
    candidates = [Path(env)] if env else []
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    candidates.append((Path(xdg) if xdg else Path.home() / ".cache") / "robustpi" / "fused")
    user = getattr(os, "getuid", int)()  # 0 where there are no user ids
    candidates.append(Path(tempfile.gettempdir()) / f"robustpi-fused-{user}")
    for path in candidates:
        try:
            path.mkdir(parents=True, exist_ok=True)
            if os.access(path, os.W_OK):
                return path
        except OSError:
            continue
    return None


@dataclass
class FusedReport:
    """Whether a bound system runs on a fused kernel, and why not when it does not.

    ``compiled``: the engine uses the kernel for its "rhs" and "derivatives" calls;
    ``derivatives_only``: for the "derivatives" calls only (the kernel of the blocks the
    derivatives read: ``reason`` then says why the whole loop does not compile);
    ``reason``: why not (empty when compiled); ``note``: at N >= :data:`LARGE`, the timing
    of one call both ways (and whether the numpy plan is kept, being faster); ``blocks``:
    per block name "traced", "linear", "held", "state" or why it does not trace;
    ``compile_seconds``: the numba compile (or cache load) of this loop's kernel in this
    process (0 when another system had made it); ``max_error``: the largest disagreement
    with the numpy plan found by the verification (in units of :data:`RTOL`);
    ``digest``: the digest of the generated source; ``source``: its text.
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


# -- code generation -------------------------------------------------------------------------

_BINARY = {"add": "+", "subtract": "-", "multiply": "*", "true_divide": "/", "power": "**",
           "float_power": "**", "less": "<", "less_equal": "<=", "greater": ">",
           "greater_equal": ">=", "equal": "==", "not_equal": "!=", "logical_xor": "!=",
           "bitwise_xor": "!="}
_CALLS = {"maximum": "_mx", "minimum": "_mn", "sign": "_sg", "absolute": "abs"}

_HELPERS = '''
@njit(inline="always", **_OPT)
def _mx(a, b):  # np.maximum: NaN propagates, the second on ties
    if a > b or a != a:
        return a
    return b


@njit(inline="always", **_OPT)
def _mn(a, b):  # np.minimum
    if a < b or a != a:
        return a
    return b


@njit(inline="always", **_OPT)
def _sg(a):  # np.sign
    if a > 0.0:
        return 1.0
    if a < 0.0:
        return -1.0
    if a != a:
        return a
    return 0.0
'''

_SIGNATURE = ("void(float64, float64[:], float64[:, :], float64[:, :], float64[:, :], "
              "float64[:, :], float64[:, :], float64[:, :])")


def _literal(v: Any) -> str:
    if isinstance(v, bool):
        return repr(v)
    v = float(v)
    if v != v:
        return "np.nan"
    if v in (np.inf, -np.inf):
        return "np.inf" if v > 0 else "(-np.inf)"
    return repr(v) if v >= 0 and not (v == 0 and np.signbit(v)) else f"({v!r})"


def _expr(node: Node) -> str:
    a = [f"v{x.id}" if isinstance(x, Node) else _literal(x) for x in node.args]
    op = node.op
    if op in _BINARY:
        return f"{a[0]} {_BINARY[op]} {a[1]}"
    if op in _CALLS:
        return f"{_CALLS[op]}({', '.join(a)})"
    if op == "negative":
        return f"-{a[0]}"
    if op == "positive":
        return a[0]
    if op == "square":
        return f"{a[0]} * {a[0]}"
    if op == "reciprocal":
        return f"1.0 / {a[0]}"
    if op == "where":
        return f"{a[1]} if {a[0]} else {a[2]}"
    if op == "float":
        return f"1.0 if {a[0]} else 0.0"
    if op in ("logical_and", "bitwise_and"):
        return f"{a[0]} and {a[1]}"
    if op in ("logical_or", "bitwise_or"):
        return f"{a[0]} or {a[1]}"
    if op in ("logical_not", "invert"):
        return f"not {a[0]}"
    return f"np.{op}({', '.join(a)})"


_LEAF_ORDER = {"t": 0, "x": 1, "u": 2, "p": 3}


def _function(fname: str, outs: list[Any], graph: Any) -> tuple[list[str], list[tuple]]:
    """The source of one traced block function and the names of its arguments (leaves)."""
    reach: set[int] = set()
    stack = [o for o in outs if isinstance(o, Node)]
    while stack:
        n = stack.pop()
        if n.id not in reach:
            reach.add(n.id)
            stack.extend(a for a in n.args if isinstance(a, Node))
    nodes = [graph.nodes[i] for i in sorted(reach)]
    leaves = sorted((n for n in nodes if n.op == "leaf"),
                    key=lambda n: (_LEAF_ORDER[n.args[0][0]], n.id))
    lines = ["", "", "@njit(inline=\"always\", **_OPT)",
             f"def {fname}({', '.join(f'v{n.id}' for n in leaves)}):"]
    lines += [f"    v{n.id} = {_expr(n)}" for n in nodes if n.op != "leaf"]
    rets = []
    for o in outs:
        if isinstance(o, Node):
            rets.append(f"v{o.id}" if o.kind == "f" else f"(1.0 if v{o.id} else 0.0)")
        else:
            rets.append(_literal(float(o)))
    lines.append(f"    return {rets[0]}" if len(rets) == 1 else
                 f"    return ({', '.join(rets)},)")
    return lines, [n.args[0] for n in leaves]


def _terms(coefs: np.ndarray, names: list[str]) -> str:
    parts = []
    for c, name in zip(coefs, names, strict=True):
        if c == 0.0:
            continue
        parts.append(name if c == 1.0 else f"-{name}" if c == -1.0 else f"{_literal(c)} * {name}")
    return " + ".join(parts)


def _sum(*groups: str) -> str:
    live = [g for g in groups if g]
    if not live:
        return "0.0"
    return live[0] if len(live) == 1 else " + ".join(f"({g})" for g in live)


class _Emitter:
    """The fused kernel of a bound system's "rhs" plan."""

    def __init__(self, eng: Any, kind: str = "rhs") -> None:
        self.eng, self.kind = eng, kind
        self.plan = _plan.build(eng, kind, False)
        self.written: list[int] = []  # the rows of Y the kernel writes
        self.rows: dict[tuple[int, str], int] = {}  # (block, key) -> row of P
        self.values: list[Any] = []
        self.held: list[tuple[int, int]] = []  # (block, first row of H)
        self.nheld = 0
        self.funcs: list[str] = []
        self.body: list[str] = []
        self.blocks: dict[str, str] = {}

    def y(self, row: int) -> str:
        return f"y{row}"

    def gather(self, g: _plan.Gather | None, b: Any) -> list[str]:
        eng = self.eng
        if g is None or g.kind == "none":
            return []
        if g.kind == "zeros":
            return ["0.0"] * g.size
        if g.kind == "own":
            start = eng.leaves[g.block].ys.start
            return [self.y(start + r) for r in range(g.start, g.stop)]
        if g.kind == "rows":
            return [self.y(r) for r in range(g.start, g.stop)]
        if g.kind == "index":
            return [self.y(int(r)) for r in g.index]
        connect, external = g.maps
        ynames = [self.y(r) for r in range(connect.shape[1])]
        enames = [f"E[{c}, ke]" for c in range(external.shape[1])]
        return [_sum(_terms(connect[j], ynames), _terms(external[j], enames))
                for j in range(connect.shape[0])]

    def call(self, fname: str, fn: Any, b: Any, sizes: tuple[int, ...], u: list[str],
             what: str) -> list[str]:
        """Trace ``fn`` of block ``b``, emit its function; the kernel names of its results."""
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
        lines, leaves = _function(fname, outs, graph)
        lines.insert(2, f"# block '{b.name}': its {what} function, traced")
        self.funcs += lines
        args = []
        for leaf in leaves:
            if leaf[0] == "t":
                args.append("t")
            elif leaf[0] == "x":
                args.append(f"X[{b.xs.start + leaf[1]}, k]")
            elif leaf[0] == "u":
                args.append(u[leaf[1]])
            else:
                key = (b.index, leaf[1])
                if key not in self.rows:
                    self.rows[key] = len(self.values)
                    self.values.append(self.eng._local_of[b.index][leaf[1]])
                args.append(f"P[{self.rows[key]}, kp]")
        names = [f"r{fname}_{j}" for j in range(len(outs))]
        self.body.append(f"        {', '.join(names)} = "
                         f"{fname}({', '.join(args)})")
        return names

    def linear(self, mats: tuple[np.ndarray, np.ndarray], b: Any, u: list[str],
               with_u: bool) -> list[str]:
        first, second = mats
        xn = [f"X[{b.xs.start + j}, k]" for j in range(b.nstates)]
        return [_sum(_terms(first[r], xn), _terms(second[r], u) if with_u else "")
                for r in range(first.shape[0])]

    def source(self) -> str:
        eng, plan = self.eng, self.plan
        joint: dict[int, list[str]] = {}
        inputs: dict[int, list[str]] = {}
        for o in plan.outputs:
            b = eng.leaves[o.block]
            rows = range(b.ys.start, b.ys.stop)
            if o.mode == "held":
                self.held.append((o.block, self.nheld))
                exprs = [f"H[{self.nheld + j}, kh]" for j in range(b.noutputs)]
                self.nheld += b.noutputs
                self.blocks[b.name] = "held"
            elif o.mode == "state":
                exprs = [f"X[{b.xs.start + j}, k]" for j in range(b.noutputs)]
                self.blocks[b.name] = "state"
            else:
                u = inputs[o.block] = self.gather(o.gather, b)
                if o.mode == "linear":
                    _, _, C, D = b.linear
                    exprs = self.linear((C, D), b, u, b.feedthrough)
                    self.blocks[b.name] = "linear"
                else:
                    try:
                        if o.mode == "joint":
                            names = self.call(f"f{o.block}j", info(b.sys).output_and_update,
                                              b, (b.noutputs, b.nstates), u, "joint")
                            exprs, joint[o.block] = names[:b.noutputs], names[b.noutputs:]
                        else:
                            exprs = self.call(f"f{o.block}o", b.outfcn, b, (b.noutputs,), u,
                                              "output")
                    except TraceError as err:
                        self.blocks[b.name] = str(err)
                        raise TraceError(f"block '{b.name}' ({o.mode} output): {err}") from None
                    self.blocks[b.name] = "traced"
            for r, e in zip(rows, exprs, strict=True):
                self.written.append(r)
                self.body.append(f"        {self.y(r)} = {e}")
                self.body.append(f"        Y[{r}, k] = {self.y(r)}")
        for a, z in plan.zero_rows:
            self.body += [f"        dX[{r}, k] = 0.0" for r in range(a, z)]
        for up in plan.updates:
            b = eng.leaves[up.block]
            u = inputs.get(up.block) if up.gather is None else self.gather(up.gather, b)
            if up.mode == "joint":
                exprs = joint[up.block]
            elif up.mode == "linear":
                A, B, _, _ = b.linear
                exprs = self.linear((A, B), b, u, True)
                self.blocks.setdefault(b.name, "linear")
            else:
                try:
                    exprs = self.call(f"f{up.block}u", b.updfcn, b, (b.nstates,), u, "update")
                except TraceError as err:
                    self.blocks[b.name] = str(err)
                    raise TraceError(f"block '{b.name}' (update): {err}") from None
                self.blocks[b.name] = "traced"
            for j, e in enumerate(exprs):
                self.body.append(f"        dX[{b.xs.start + j}, k] = {e}")
        head = [
            f"# generated by robustpi.ensemble._fused from the block functions of '{eng.name}'",
            "import numpy as np",
            "from numba import njit",
            "",
            '_OPT = {"cache": CACHE, "nogil": True, "error_model": "numpy"}',
        ]
        kernel = ["", "", f'@njit("{_SIGNATURE}", **_OPT)',
                  "def kernel(t0, T, X, E, H, P, dX, Y):",
                  "    nt = T.shape[0]",
                  "    ce = E.shape[1] > 1",
                  "    ch = H.shape[1] > 1",
                  "    cp = P.shape[1] > 1",
                  "    for k in range(X.shape[1]):",
                  "        t = T[k] if nt > 0 else t0",
                  "        ke = k if ce else 0",
                  "        kh = k if ch else 0",
                  "        kp = k if cp else 0"]
        return "\n".join(head) + "\n" + _HELPERS + "\n".join(self.funcs + kernel + self.body) \
            + "\n"


# -- compiling -------------------------------------------------------------------------------

def _load(text: str, digest: str) -> Any:
    """The kernel of ``text``: from the process's table, numba's disk cache or a compile."""
    with _LOCK:
        kernel = _KERNELS.get(digest)
        if isinstance(kernel, Exception):  # numba refused this text before: not again
            raise kernel
        if kernel is not None:
            return kernel
        try:
            kernel = _compile(text, digest)
        except Exception as err:  # noqa: BLE001 - kept, so a refused text is not recompiled
            _KERNELS[digest] = err
            raise
        _KERNELS[digest] = kernel
        return kernel


def _compile(text: str, digest: str) -> Any:
    """Import the kernel of ``text`` from its file (numba's disk cache) or compile it."""
    folder = cache_dir()
    name = f"robustpi_fused_{digest}"
    if folder is not None:
        text = text.replace("CACHE", "True", 1)
        path = folder / f"{name}.py"
        if not path.exists() or path.read_text() != text:
            tmp = folder / f".{name}.{os.getpid()}.tmp"
            tmp.write_text(text)
            os.replace(tmp, path)
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # numba's cache refers to the functions by module
        spec.loader.exec_module(module)
        kernel = module.kernel
    else:  # pragma: no cover - no writable folder: compile in memory, no disk cache
        text = text.replace("CACHE", "False", 1)
        ns: dict[str, Any] = {"__name__": name}
        exec(compile(text, f"<{name}>", "exec"), ns)  # noqa: S102 - generated text
        kernel = ns["kernel"]
    return kernel


_NO_T = np.zeros(0)
_EMPTY = np.zeros((0, 1))


@dataclass
class _Layout:
    """What an emitter found for a loop's structure: shared by every bound copy of it."""

    text: str
    digest: str
    rows: list[tuple[int, str]]  # (block, key) of each row of P
    held: list[tuple[int, int]]
    nheld: int
    written: list[int]
    blocks: dict[str, str]
    verified: float | None = None  # the full verification's error, once made


class _Fused:
    """A bound system's kernel with its param array and its tables."""

    def __init__(self, kernel: Any, layout: _Layout, eng: Any) -> None:
        self.kernel = kernel
        self.held = list(layout.held)
        self.nheld = layout.nheld
        self.n, self.ny, self.ne = eng.nstates, eng._ny, eng.ninputs
        self.P = self.params(layout, eng)
        self.free = self.P.shape[1] == 1  # every param one value: any number of columns
        self.held_values = eng._held  # the dict the sample function fills (not eng: no cycle)
        self.sizes = {i: eng.leaves[i].noutputs for i, _ in layout.held}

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
        kernel's (the caller then takes the numpy path)."""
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
                t0 = 0.0
                if not T.flags.writeable:
                    T = T.copy()
        if e is None or not self.ne:
            E = _EMPTY
        else:
            E = np.asarray(e, dtype=float).reshape(self.ne, -1)
            if E.shape[1] not in (1, N):
                return False
            if not E.flags.writeable:
                E = E.copy()
        if self.nheld:
            parts = [np.asarray(held[i], dtype=float).reshape(self.sizes[i], -1)
                     for i, _ in self.held]
            cols = {p.shape[1] for p in parts}
            if not cols <= {1, N} or len(cols) > 1:
                return False
            H = np.concatenate(parts) if len(parts) > 1 else np.array(parts[0])
        else:
            H = _EMPTY
        if not X2.flags.writeable:
            X2 = X2.copy()
        self.kernel(t0, T, X2, E, H, self.P, dX2, Y2)
        return True


def _wrap_rhs(fz: _Fused, numpy_fn: Any, derivatives: bool, single: bool) -> Any:
    n, ny, held = fz.n, fz.ny, fz.held_values

    if single:
        def rhs(t, X, e, out):
            dX = np.empty(n) if out is None else out
            Y = np.empty(ny)
            if X.ndim != 1 or not fz.run(t, X.reshape(n, 1), e, held,
                                         dX.reshape(n, 1), Y.reshape(ny, 1)):
                return numpy_fn(t, X, e, out)
            return dX if derivatives else (dX, Y)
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
    return rhs


def wrap(eng: Any, kind: str, single: bool, numpy_fn: Any) -> Any:
    """The fused function of variant ``kind`` ("rhs" or "derivatives") of the bound system
    ``eng``, or ``numpy_fn`` when the system has no verified kernel (:func:`prepare`).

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
        whose shapes the kernel was not made for).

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
"""From this many samples on, :func:`wrap` times the kernel against the numpy plan and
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
    """The bound system's verified kernel of plan ``kind`` (made once per bound system), or None.

    ``kind`` "rhs" is the kernel of every block (dX and Y); "derivatives" the kernel of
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
    """What the generated source depends on besides the structure: which params are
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
    if isinstance(hit, TraceError):
        raise hit
    if hit is not None:
        return hit
    em = _Emitter(eng, kind)
    try:
        text = em.source()
    except TraceError as err:
        err.blocks = dict(em.blocks)
        shared[key] = err
        raise
    layout = _Layout(text, hashlib.sha256(text.encode()).hexdigest()[:20], list(em.rows),
                     em.held, em.nheld, em.written, dict(em.blocks))
    shared[key] = layout
    return layout


def _build(eng: Any, report: FusedReport, kind: str) -> _Fused | None:
    try:
        layout = _layout(eng, kind)
    except TraceError as err:
        report.blocks = dict(getattr(err, "blocks", {}))
        raise
    report.blocks, report.digest = dict(layout.blocks), layout.digest
    report.source = layout.text.replace("CACHE", str(cache_dir() is not None), 1)
    if not NUMBA:
        report.reason = "numba is not installed"
        return None
    fresh = layout.digest not in _KERNELS
    start = time.perf_counter()
    kernel = _load(layout.text, layout.digest)
    report.compile_seconds = time.perf_counter() - start if fresh else 0.0
    fz = _Fused(kernel, layout, eng)
    if layout.verified is None:  # the full verification, once per layout
        layout.verified = verify(eng, fz, layout)
    err = max(layout.verified, check(eng, fz, layout))  # and at this system's own values
    report.max_error = err
    if not err <= 1.0:
        report.reason = (f"the compiled kernel disagrees with the numpy plan: error "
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
    """The largest disagreement (in units of :data:`RTOL`) of the kernel with the numpy plan.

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
    vz = _Fused(fz.kernel, layout, vb)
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
        z1 = _Fused(fz.kernel, layout, b1)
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
        if not _Fused(fz.kernel, layout, vb).run(t, X, e, vb._held, dX, Y):
            return np.inf
        return max(_error(dX, dX_r), _error(Y[rows], Y_r[rows]))


def report(eng: Any) -> FusedReport:
    """The :class:`FusedReport` of the kernel the bound system ``eng`` uses (made if needed).

    With the fused right-hand side off (:func:`enabled`), a report that says so.
    """
    if not enabled():
        return FusedReport(reason="the fused right-hand side is off (ROBUSTPI_FUSED=1 turns it "
                                  "on; it needs numba, and ROBUSTPI_COMPILED not 0)")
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
