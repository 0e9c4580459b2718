"""What a loop's traced tape bakes in, as a comparable value: the key of the engine's cache.

:class:`~robustpi.ensemble.engine.StackedSystem` keeps what does not depend on a call
(the verified tapes of :mod:`._fused`, in ``_shared``) with the python-control system it
was made from, weakly (:data:`robustpi.ensemble.engine._SHARED`), and reuses it for a new
``StackedSystem`` of the same system object only when :func:`structure` gives an equal
value: the signal structure (the flattened maps, the blocks' sizes, order, sample
times, linear matrices) and every function a block calls, with what the function reads
when it is traced: its code, its defaults, its closure cells' contents and the module
globals its code names (numbers by value, arrays by their bytes, functions likewise,
other objects by identity and attributes, to a bounded depth). The params are not in
it: the tape's own key (``_fused._signature``) has the constant params' values, and the
float params are symbols of the tape.

A value it cannot see into (an object deeper than :data:`DEPTH`, a C function) counts
by identity: the cache may then miss, never hit wrongly on a changed function or
constant, short of a change hidden deeper than :data:`DEPTH` levels of objects.
"""

from __future__ import annotations

import functools
import hashlib
import types
from typing import Any

import numpy as np

from ..blockinfo import info

__all__ = ["DEPTH", "function", "structure", "value"]

DEPTH = 4
"""How many levels of closures, globals, containers and attributes are looked into."""

_ATOMS = (type(None), bool, int, str, bytes, complex)


def value(v: Any, depth: int = DEPTH, seen: frozenset[int] = frozenset(),
          memo: dict | None = None) -> Any:
    """A comparable stand-in for ``v``: equal when a trace would read the same thing.

    Holds no reference to ``v`` (only to atoms and code objects), so a cache keyed
    weakly on a system does not keep its objects alive.
    """
    if isinstance(v, _ATOMS):
        return (type(v).__name__, v)
    if isinstance(v, float):
        return ("float", v.hex())
    if isinstance(v, np.generic):
        return ("np", v.dtype.str, v.tobytes())
    if isinstance(v, np.ndarray):
        return ("array", v.dtype.str, v.shape, hashlib.sha1(
            np.ascontiguousarray(v).tobytes()).hexdigest() if v.dtype != object else id(v))
    if isinstance(v, types.ModuleType):
        return ("module", v.__name__)
    if id(v) in seen or depth <= 0:
        return ("id", type(v).__qualname__, id(v))
    seen = seen | {id(v)}
    if isinstance(v, (types.FunctionType, types.MethodType, functools.partial)):
        return function(v, depth, seen, memo)
    if isinstance(v, (tuple, list, set, frozenset)):
        items = sorted(v, key=repr) if isinstance(v, (set, frozenset)) else v
        return (type(v).__name__, tuple(value(x, depth - 1, seen, memo) for x in items))
    if isinstance(v, dict):
        return ("dict", tuple((value(k, 1), value(x, depth - 1, seen, memo)) for k, x in v.items()))
    if isinstance(v, type) or callable(v) and not hasattr(v, "__dict__"):
        return ("id", type(v).__qualname__, id(v))  # classes, ufuncs, builtins
    attrs = getattr(v, "__dict__", None)
    if attrs is None:  # __slots__ or a C object
        slots = [s for c in type(v).__mro__ for s in getattr(c, "__slots__", ())]
        if not slots:
            return ("id", type(v).__qualname__, id(v))
        attrs = {s: getattr(v, s) for s in slots if hasattr(v, s)}
    return ("obj", type(v).__qualname__, id(v), value(dict(attrs), depth - 1, seen, memo))


def function(fn: Any, depth: int = DEPTH, seen: frozenset[int] = frozenset(),
             memo: dict | None = None) -> Any:
    """:func:`value` of a callable: its identity, code, defaults, closure and globals."""
    if fn is None:
        return None
    key = (id(fn), depth)
    if memo is not None and key in memo:  # a function read by several blocks: once
        return memo[key]
    out = _function(fn, depth, seen, memo)
    if memo is not None:
        memo[key] = out
    return out


def _function(fn: Any, depth: int, seen: frozenset[int], memo: dict | None) -> Any:
    if isinstance(fn, functools.partial):
        return ("partial", value(fn.func, depth, seen, memo), value(fn.args, depth, seen, memo),
                value(fn.keywords, depth, seen, memo))
    if isinstance(fn, types.MethodType):
        return ("method", function(fn.__func__, depth, seen, memo),
                value(fn.__self__, depth, seen, memo))
    code = getattr(fn, "__code__", None)
    if not isinstance(code, types.CodeType):
        return value(fn, depth, seen, memo) if not callable(fn) or hasattr(fn, "__dict__") else (
            "id", type(fn).__qualname__, id(fn))
    cells = []
    for cell in fn.__closure__ or ():
        try:
            cells.append(value(cell.cell_contents, depth - 1, seen, memo))
        except ValueError:  # an empty cell
            cells.append(("empty",))
    glob = fn.__globals__
    names = tuple((name, value(glob[name], depth - 1, seen, memo))
                  for name in code.co_names if name in glob)
    return ("function", id(fn), code, value(fn.__defaults__, depth - 1, seen, memo),
            value(fn.__kwdefaults__, depth - 1, seen, memo), tuple(cells), names)


def structure(eng: Any) -> tuple:
    """The fingerprint of a new (unbound) StackedSystem: what its tapes bake in."""
    leaves = []
    memo: dict = {}
    for b in eng.leaves:
        meta = info(b.sys)
        leaves.append((
            b.name, type(b.sys).__qualname__, b.nstates, b.ninputs, b.noutputs,
            b.feedthrough, b.reads_u_at_instant, b.discrete, b.Ts,
            None if b.linear is None else tuple(value(m) for m in b.linear),
            function(b.updfcn, memo=memo), function(b.outfcn, memo=memo),
            function(meta.output_and_update, memo=memo),
            getattr(b.sys, "traceable", True) is False, meta.discontinuous,
            tuple(sorted(b.base_params)),
        ))
    return (value(eng.connect_map), value(eng.input_map), value(eng._out_y),
            value(eng._out_e), tuple(b.index for b in eng.order),
            tuple(b.index for b in eng.order_at_instant), tuple(eng.state_labels),
            tuple(eng.output_labels), tuple(eng.input_labels), eng.name, tuple(leaves))
