"""Structural test for direct feedthrough of a block's output function.

python-control evaluates an interconnection by fixed-point passes, so it
never needs to know which block outputs depend on block inputs. An engine
that evaluates the interconnection once, in dependency order, does: a block
whose output depends on its input must wait for the blocks that feed it,
and a plant-controller loop in which both blocks were assumed to feed
through would be an algebraic loop that python-control does not see.

The test is structural and conservative: an output function written in
Python that never reads its ``u`` argument cannot depend on the block's
inputs. Anything that cannot be inspected (builtins, ``functools.partial``,
callable objects, functions that hand ``u`` to a nested closure or call
``locals()``, ``vars()``, ``eval`` or ``exec``) counts as feedthrough.
"""

from __future__ import annotations

import dis
import functools
import types
from collections.abc import Callable
from typing import Any

__all__ = ["reads_input"]

_LOCAL_OPS = ("FAST", "DEREF", "CLOSURE")
"""Any opcode on a local or cell variable (LOAD_FAST, LOAD_FAST_CHECK, LOAD_FAST_LOAD_FAST,
LOAD_FAST_BORROW, STORE_FAST_LOAD_FAST, LOAD_DEREF, ... across Python versions) that names
``u`` counts as a read; stores count too, which only makes the test more conservative."""


def reads_input(fn: Callable[..., Any] | None) -> bool:
    """Whether ``fn(t, x, u, params)`` may read its third argument ``u``.

    Parameters
    ----------
    fn : callable or None
        A block's ``outfcn``; ``None`` (python-control's "output = state")
        does not read ``u``.

    Returns
    -------
    bool
        False only if the function's bytecode provably never loads ``u``.
    """
    if fn is None:
        return False
    code = getattr(fn, "__code__", None)
    if code is None or code.co_argcount < 3:
        return True
    return _reads(code)


@functools.lru_cache(maxsize=1024)
def _reads(code: types.CodeType) -> bool:
    """:func:`reads_input` of a function's code (its only input: once per code object)."""
    name = code.co_varnames[2]
    if name in code.co_cellvars or {"locals", "vars", "eval", "exec"} & set(code.co_names):
        return True
    for ins in dis.get_instructions(code):
        if any(tag in ins.opname for tag in _LOCAL_OPS):
            arg = ins.argval
            if arg == name or (isinstance(arg, tuple) and name in arg):
                return True
    return False
