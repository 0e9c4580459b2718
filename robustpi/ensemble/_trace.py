"""Tracing of block functions: symbolic scalars that record what numpy computes on them.

The fused right-hand side (:mod:`._fused`) is generated from the block functions
themselves, so that every formula stays defined once, in the block that computes it
(user callables such as a plant's ``rho(y, t, p)`` included). A block function is called
once with symbolic arguments (:func:`trace_call`): its state and input vectors are
:class:`SymArray` (object arrays of :class:`Sym`), the time and its float params are
:class:`Sym`. Every numpy ufunc (``__array_ufunc__``), the non-ufuncs the package's
blocks use (``__array_function__``: ``np.where``, ``np.clip``, ``np.stack``,
``np.broadcast_arrays``, ...) and the Python operators on them add a node to a
:class:`Graph`, a DAG in single static assignment form with common subexpressions
merged and constant operands folded.

What cannot be traced raises :class:`TraceError`, never a wrong trace: a Python branch on
a traced value (``__bool__``), ``float()``, ``int()``, an index or a ``dtype=float``
coercion, a ufunc or function the tracer does not know, ``out=`` arguments, complex
values. The caller then keeps the block on the numpy path.

The trace models one sample in python-control's layout (x of shape (n,), scalar
params); a block that broadcasts over a trailing sample axis, as the engine requires,
computes the same thing per sample. :mod:`._fused` verifies the tape made from the
trace against the numpy plan before using it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = ["Graph", "Node", "Sym", "SymArray", "TraceError", "trace_call", "UFUNCS"]


class TraceError(TypeError):
    """The block function did something a trace cannot record (the block stays numpy)."""


#: The ufuncs the tracer records: name -> (arity, result kind): "f" float, "b" bool.
UFUNCS: dict[str, tuple[int, str]] = {
    **{n: (2, "f") for n in (
        "add", "subtract", "multiply", "divide", "true_divide", "power", "float_power",
        "maximum", "minimum", "fmax", "fmin", "arctan2", "hypot", "copysign", "remainder",
        "fmod", "floor_divide")},
    **{n: (1, "f") for n in (
        "negative", "positive", "absolute", "fabs", "sqrt", "square", "reciprocal", "sin",
        "cos", "tan", "arcsin", "arccos", "arctan", "sinh", "cosh", "tanh", "arcsinh",
        "arccosh", "arctanh", "exp", "expm1", "exp2", "log", "log1p", "log2", "log10",
        "sign", "floor", "ceil", "trunc", "rint", "cbrt", "deg2rad", "rad2deg", "radians",
        "degrees")},
    **{n: (2, "b") for n in (
        "less", "less_equal", "greater", "greater_equal", "equal", "not_equal",
        "logical_and", "logical_or", "logical_xor", "bitwise_and", "bitwise_or",
        "bitwise_xor")},
    **{n: (1, "b") for n in ("logical_not", "invert", "isnan", "isfinite", "isinf",
                             "signbit")},
}
_ALIASES = {"divide": "true_divide", "fabs": "absolute", "radians": "deg2rad",
            "degrees": "rad2deg", "abs": "absolute"}
_BOOL_ONLY = {"bitwise_and", "bitwise_or", "bitwise_xor", "invert"}
_ARITH = {n for n, (_, k) in UFUNCS.items() if k == "f"}


class Node:
    """One operation of a trace: ``op`` applied to ``args`` (nodes or constants).

    ``op`` is a ufunc name of :data:`UFUNCS`, ``"where"``, ``"leaf"`` (an argument of the
    traced call, ``args`` = (name,)) or ``"float"`` (a bool as 0.0/1.0); ``kind`` is "f"
    (float) or "b" (bool); ``id`` its position in the graph (operands come first).
    """

    __slots__ = ("op", "args", "kind", "id")

    def __init__(self, op: str, args: tuple, kind: str, id: int) -> None:
        self.op, self.args, self.kind, self.id = op, args, kind, id


class Graph:
    """The DAG of one traced call: nodes in creation order, equal nodes merged."""

    def __init__(self) -> None:
        self.nodes: list[Node] = []
        self._index: dict[tuple, Sym] = {}

    def leaf(self, name: Any) -> Sym:
        """A named argument of the traced call (a float)."""
        return self._make("leaf", (name,), "f")

    def _make(self, op: str, args: tuple, kind: str) -> Sym:
        key = (op,) + tuple(a.id if isinstance(a, Node) else ("c", type(a).__name__, repr(a))
                            for a in args)
        hit = self._index.get(key)
        if hit is not None:
            return hit
        node = Node(op, args, kind, len(self.nodes))
        self.nodes.append(node)
        sym = self._index[key] = Sym(self, node)
        return sym

    def apply(self, op: str, args: Sequence[Any]) -> Any:
        """``op`` on scalar operands (Sym or numbers): a Sym, or a number when all are numbers."""
        op = _ALIASES.get(op, op)
        if op not in UFUNCS:
            raise TraceError(f"np.{op} is not traced")
        arity, kind = UFUNCS[op]
        if len(args) != arity:
            raise TraceError(f"np.{op} with {len(args)} operands is not traced")
        vals = [_operand(a) for a in args]
        if not any(isinstance(v, Node) for v in vals):
            return getattr(np, op)(*vals)
        kinds = [v.kind if isinstance(v, Node) else ("b" if isinstance(v, bool) else "f")
                 for v in vals]
        if op in _BOOL_ONLY:
            if any(k != "b" for k in kinds):
                raise TraceError(f"np.{op} of non-boolean values is not traced")
        elif op in _ARITH or op in ("less", "less_equal", "greater", "greater_equal",
                                    "equal", "not_equal"):
            if op in _ARITH and all(k == "b" for k in kinds):
                raise TraceError(f"np.{op} of booleans is not traced")
            vals = [self._float(v) for v in vals]
        if op in ("logical_and", "logical_or", "logical_xor", "logical_not"):
            vals = [self._bool(v) for v in vals]
        return self._make(op, tuple(vals), kind)

    def where(self, cond: Any, a: Any, b: Any) -> Any:
        """np.where on scalar operands."""
        c, x, y = _operand(cond), _operand(a), _operand(b)
        if not isinstance(c, Node):
            return a if bool(c) else b
        c = self._bool(c)
        kx = x.kind if isinstance(x, Node) else ("b" if isinstance(x, bool) else "f")
        ky = y.kind if isinstance(y, Node) else ("b" if isinstance(y, bool) else "f")
        if kx == ky == "b":
            return self._make("where", (c, x, y), "b")
        return self._make("where", (c, self._float(x), self._float(y)), "f")

    def _float(self, v: Any) -> Any:
        if isinstance(v, Node):
            return self._make("float", (v,), "f").node if v.kind == "b" else v
        return float(v)

    def _bool(self, v: Any) -> Any:
        if isinstance(v, Node):
            return v if v.kind == "b" else self._make("not_equal", (v, 0.0), "b").node
        return bool(v)


def _operand(a: Any) -> Any:
    """A Node or a Python number (bool, int or float) for an operand of an operation."""
    if isinstance(a, Sym):
        return a.node
    if isinstance(a, np.ndarray):
        if a.ndim == 0:
            return _operand(a[()])
        raise TraceError("an array operand where a scalar is needed")
    if isinstance(a, (bool, np.bool_)):
        return bool(a)
    if isinstance(a, (int, np.integer)):
        return int(a)
    if isinstance(a, (float, np.floating)):
        return float(a)
    raise TraceError(f"an operand of type {type(a).__name__} is not traced")


def _plain(a: Any) -> Any:
    """Operands for numpy's own object-array machinery: Sym in a 0-d object array,
    SymArray as a plain object array (so that no override dispatches back here)."""
    if isinstance(a, Sym):
        box = np.empty((), dtype=object)
        box[()] = a
        return box
    if isinstance(a, SymArray):
        return a.view(np.ndarray)
    if isinstance(a, (list, tuple)):
        return np.array([_plain(v)[()] if isinstance(v, Sym) else v for v in a], dtype=object)
    return a


def _wrap(r: Any) -> Any:
    """A result of numpy's object machinery: a SymArray for arrays, the element for 0-d."""
    if isinstance(r, np.ndarray) and r.dtype == object:
        return r[()] if r.ndim == 0 else r.view(SymArray)
    return r


def _graph_of(values: Sequence[Any]) -> Graph:
    for v in values:
        if isinstance(v, Sym):
            return v.graph
        if isinstance(v, np.ndarray) and v.dtype == object:
            for e in v.flat:
                if isinstance(e, Sym):
                    return e.graph
        if isinstance(v, (list, tuple)):
            try:
                return _graph_of(v)
            except TraceError:
                pass
    raise TraceError("no traced operand")


def _ufunc(ufunc: np.ufunc, method: str, inputs: tuple, kwargs: dict) -> Any:
    """``__array_ufunc__`` of Sym and SymArray: elementwise over broadcast operands."""
    if method != "__call__" or kwargs:
        raise TraceError(f"np.{ufunc.__name__}.{method} with {sorted(kwargs)} is not traced")
    if ufunc is np.matmul:
        return _wrap(np.matmul(*[_plain(a) for a in inputs]))
    if ufunc.nout != 1:
        raise TraceError(f"np.{ufunc.__name__} (several outputs) is not traced")
    graph = _graph_of(inputs)
    plain = [_plain(a) for a in inputs]
    if all(np.ndim(p) == 0 for p in plain):
        return graph.apply(ufunc.__name__, [p[()] if isinstance(p, np.ndarray) else p
                                            for p in plain])
    name = ufunc.__name__
    loop = np.frompyfunc(lambda *a: graph.apply(name, a), len(plain), 1)
    return _wrap(loop(*[np.asarray(p, dtype=object) if isinstance(p, np.ndarray) else p
                        for p in plain]))


def _where(graph: Graph, cond: Any, a: Any, b: Any) -> Any:
    c, x, y = (np.asarray(_plain(v), dtype=object) for v in (cond, a, b))
    loop = np.frompyfunc(graph.where, 3, 1)
    return _wrap(loop(c, x, y))


def _clip(graph: Graph, a: Any, lo: Any, hi: Any) -> Any:
    out = a
    if lo is not None:
        out = np.maximum(out, lo)
    if hi is not None:
        out = np.minimum(out, hi)
    return out


def _reduce(op: str) -> Callable:
    def reduce(graph: Graph, a: Any, axis: Any = None, **kwargs: Any) -> Any:
        arr = np.asarray(_plain(a), dtype=object)
        # axis 0 of a vector is all of it (a block's reduction over its rows, written for
        # the stacked layout (n, N), meets the traced layout (n,))
        if kwargs or not (axis is None or (axis == 0 and arr.ndim <= 1)):
            raise TraceError(f"np.{op} reduction with axis or keywords is not traced")
        flat = list(arr.reshape(-1))
        if not flat:
            raise TraceError(f"np.{op} of an empty array is not traced")
        acc = flat[0]
        for v in flat[1:]:
            acc = graph.apply(op, (acc, v))
        return acc
    return reduce


def _norm(graph: Graph, x: Any, ord: Any = None, axis: Any = None, **kwargs: Any) -> Any:
    """np.linalg.norm of a vector (the 2-norm): the square root of the sum of squares."""
    if ord is not None or kwargs:
        raise TraceError("np.linalg.norm with ord or keywords is not traced")
    arr = np.asarray(_plain(x), dtype=object)
    squares = _wrap(np.frompyfunc(lambda v: graph.apply("multiply", (v, v)), 1, 1)(arr))
    return np.sqrt(_reduce("add")(graph, squares, axis))


_STRUCTURAL = {
    "stack", "concatenate", "hstack", "vstack", "column_stack", "broadcast_arrays",
    "broadcast_to", "ravel", "reshape", "atleast_1d", "atleast_2d", "squeeze", "copy",
    "transpose", "expand_dims", "ndim", "shape", "size", "zeros_like", "ones_like",
    "full_like", "empty_like", "append", "flip", "take", "dot", "tensordot", "outer",
    "asanyarray", "array_equal",
}
_SPECIAL: dict[str, Callable] = {
    "where": _where, "clip": _clip, "sum": _reduce("add"), "prod": _reduce("multiply"),
    "max": _reduce("maximum"), "amax": _reduce("maximum"), "min": _reduce("minimum"),
    "amin": _reduce("minimum"), "norm": _norm,
}


def _function(func: Callable, args: tuple, kwargs: dict) -> Any:
    """``__array_function__`` of Sym and SymArray."""
    name = func.__name__
    if name in _SPECIAL:
        return _SPECIAL[name](_graph_of(list(args) + list(kwargs.values())), *args, **kwargs)
    if name == "sign":  # not a ufunc in some numpy versions' dispatch
        return np.sign(args[0])
    if name in _STRUCTURAL:
        if name == "array_equal":
            raise TraceError("np.array_equal of traced values is not traced")
        conv = [[_plain(v) for v in a] if isinstance(a, (list, tuple)) else _plain(a)
                for a in args]
        res = func(*conv, **{k: _plain(v) for k, v in kwargs.items()})
        if isinstance(res, (list, tuple)):
            return type(res)(_wrap(r) for r in res)
        return _wrap(res)
    raise TraceError(f"np.{name} is not traced")


def _refuse(what: str) -> Callable:
    def refuse(self: Any, *args: Any) -> Any:
        raise TraceError(f"{what} of a traced value (a Python branch or coercion on it)")
    return refuse


def _method(name: str) -> Callable:
    """The method numpy's object loops call for ufunc ``name`` on an element."""
    def method(self: Sym, *args: Any) -> Any:
        return self.graph.apply(name, (self,) + args)
    method.__name__ = name
    return method


class Sym(np.lib.mixins.NDArrayOperatorsMixin):
    """A traced float (or bool) scalar: operations on it add nodes to its :class:`Graph`.

    Operators, numpy ufuncs and the functions of ``__array_function__`` return Syms
    (or numbers, when every operand is a number). Truth tests, ``float()``, ``int()``
    and indexing with it raise :class:`TraceError`.
    """

    __slots__ = ("graph", "node")
    _robustpi_traced = True  # the marker that the package's coercions let through
    __array_priority__ = 1000
    shape = ()
    ndim = 0
    size = 1

    def __init__(self, graph: Graph, node: Node) -> None:
        self.graph, self.node = graph, node

    @property
    def dtype(self) -> np.dtype:
        return np.dtype(bool) if self.node.kind == "b" else np.dtype(float)

    def __array_ufunc__(self, ufunc: np.ufunc, method: str, *inputs: Any, **kwargs: Any) -> Any:
        return _ufunc(ufunc, method, inputs, kwargs)

    def __array_function__(self, func: Callable, types: Any, args: tuple, kwargs: dict) -> Any:
        return _function(func, args, kwargs)

    def __repr__(self) -> str:
        return f"<Sym {self.node.op}#{self.node.id}>"

    __hash__ = object.__hash__
    __bool__ = _refuse("bool()")
    __float__ = _refuse("float()")
    __int__ = _refuse("int()")
    __index__ = _refuse("an index")
    __complex__ = _refuse("complex()")
    __len__ = _refuse("len()")
    __iter__ = _refuse("iteration")

    def __abs__(self) -> Any:
        return self.graph.apply("absolute", (self,))

    def item(self) -> Sym:
        return self

    def conjugate(self) -> Sym:
        return self

    def __round__(self, *args: Any) -> Any:
        raise TraceError("round() of a traced value")


for _name in UFUNCS:
    if not hasattr(Sym, _name):
        setattr(Sym, _name, _method(_name))
del _name


class SymArray(np.ndarray):
    """An object array of :class:`Sym` (and numbers): a traced state or input vector.

    Indexing gives its elements; ufuncs and the traced numpy functions apply
    elementwise (with broadcasting) and give SymArrays.
    """

    _robustpi_traced = True

    def __array_ufunc__(self, ufunc: np.ufunc, method: str, *inputs: Any, **kwargs: Any) -> Any:
        return _ufunc(ufunc, method, inputs, kwargs)

    def __array_function__(self, func: Callable, types: Any, args: tuple, kwargs: dict) -> Any:
        return _function(func, args, kwargs)

    __bool__ = _refuse("bool()")
    __float__ = _refuse("float()")
    __int__ = _refuse("int()")
    __index__ = _refuse("an index")

    def astype(self, dtype: Any, *args: Any, **kwargs: Any) -> Any:
        raise TraceError("astype of a traced array")


def symarray(values: Sequence[Any]) -> SymArray:
    """A 1-d SymArray of ``values``."""
    arr = np.empty(len(values), dtype=object)
    for i, v in enumerate(values):
        arr[i] = v
    return arr.view(SymArray)


def as_elements(value: Any, n: int) -> list[Any]:
    """A traced block result as n scalars (Sym or float), python-control's (n,) layout.

    Raises
    ------
    TraceError
        If it has not n elements, or holds something other than numbers and Syms.
    """
    if isinstance(value, Sym):
        items = [value]
    else:
        if isinstance(value, SymArray):
            value = value.view(np.ndarray)
        elif isinstance(value, (list, tuple)):
            value = _plain(value) if value else np.zeros(0)
        arr = np.asarray(value) if not isinstance(value, np.ndarray) else value
        if arr.dtype.kind == "c":
            raise TraceError("a complex result")
        if arr.size != n:
            raise TraceError(f"a result of shape {arr.shape} where ({n},) is needed")
        items = list(arr.reshape(-1))
    out = []
    for v in items:
        v = _operand(v)
        out.append(v if isinstance(v, Node) else float(v))
    return out


def trace_call(fn: Callable, nx: int, nu: int, params: dict[str, Any],
               symbolic: Callable[[str, Any], bool]) -> tuple[Graph, Any, dict]:
    """Call ``fn(t, x, u, params)`` with symbolic t, x (nx,), u (nu,) and params.

    Parameters
    ----------
    fn : callable
        A block's update, output or joint function.
    nx, nu : int
        Its numbers of states and inputs.
    params : dict
        The block's (namespaced) params; the values ``symbolic`` accepts become
        symbols named ``("p", key)``, the others are passed as they are.
    symbolic : callable
        ``symbolic(key, value)``: whether a param value is traced as a symbol.

    Returns
    -------
    (Graph, result, dict)
        The graph, what ``fn`` returned, and the param symbols by key.

    Raises
    ------
    TraceError
        If the call cannot be traced (also for any other exception it raises).
    """
    graph = Graph()
    t = graph.leaf(("t",))
    x = symarray([graph.leaf(("x", i)) for i in range(nx)])
    u = symarray([graph.leaf(("u", j)) for j in range(nu)])
    syms: dict[str, Sym] = {}
    p: dict[str, Any] = {}
    for key, value in params.items():
        if symbolic(key, value):
            syms[key] = p[key] = graph.leaf(("p", key))
        else:
            p[key] = value
    try:
        with np.errstate(all="ignore"):
            result = fn(t, x, u, p)
    except TraceError:
        raise
    except Exception as err:  # noqa: BLE001 - any failure of a symbolic call: not traceable
        raise TraceError(f"{type(err).__name__}: {err}") from err
    return graph, result, syms
