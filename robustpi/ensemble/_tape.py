"""The tape VM: one numba interpreter that evaluates a loop's traced right-hand side from data.

A loop's fused right-hand side (:mod:`._fused`) is not compiled code of its own: it is a
*tape*, a table of instructions ``code`` (int64, shape (ninstr, 5): ``op, dst, a, b, c``)
and a table of constants ``consts`` (float64), and :func:`evaluate` is the one function
that runs every tape. It is compiled once per install (numba's on-disk cache), so a loop
costs its trace and its tape build, never a compile.

The registers are the rows of a scratch array ``R`` (nreg, N) the caller supplies, one
column per sample. The outer loop of :func:`evaluate` walks the instructions, the inner
loop the columns, so at large N each instruction is a tight loop over a row (no
temporaries), and at N = 1 an instruction costs its dispatch, a few nanoseconds. The
samples go :data:`CHUNK` columns at a time, so the registers stay in cache at any N.

Instructions (``R[d]`` the register ``dst``, ``R[a]``, ``R[b]``, ``R[c]`` the operands):

=====================  ======================================================================
op                     effect (per column k)
=====================  ======================================================================
``LDT``                ``R[d] = T[k]`` (T with N entries) or ``t0`` (T empty)
``LDX``                ``R[d] = X[a, k]``
``LDE, LDH, LDP``      ``R[d] = E[a, ke]`` (``ke = k`` for N columns, 0 for one), H, P alike;
                       an ``LDP`` with ``c = 1`` reads ``P[a, 0]`` (:func:`constant_rows`)
``LDC``                ``R[d] = consts[a]``
``STY, STDX``          ``Y[d, k] = R[a]``, ``dX[d, k] = R[a]``
``ZDX``                ``dX[d, k] = 0.0``
``MOV``                ``R[d] = R[a]``
``SCALE``              ``R[d] = consts[b] * R[a]``
``ADDC``               ``R[d] = R[a] + consts[b]``
``AXPY``               ``R[d] = R[a] + consts[c] * R[b]``
``WHERE``              ``R[d] = R[b] if R[a] != 0 else R[c]``
binary ufuncs          ``R[d] = f(R[a], R[b])`` (:data:`BINARY`)
unary ufuncs           ``R[d] = f(R[a])`` (:data:`UNARY`)
=====================  ======================================================================

An instruction that writes a register may carry the mark :data:`UNIFORM` (a value that
reads no state). :func:`evaluate` does not need it: it knows, per pass, which registers
hold one value in every column (a constant, the time when T is empty, a load of E, H or P
of one column, a load of a param row :func:`constant_rows` marked, an instruction on such
registers only) and computes an instruction on them once, then copies it across
(``sin(t)`` of a reference is one sine, not N, and so is the arithmetic on params that
are the same for every sample).

A power whose exponent holds one value in every column of the pass is numpy's loop for
an array and a scalar exponent where it differs from pow: ``x ** 0.5`` is ``sqrt(x)`` (so
``-0.0`` and ``-inf`` give ``-0.0`` and NaN, and the last bit is sqrt's, as ``base ** kappa``
in numpy with a float kappa, and ten times faster than pow), at every N, one sample
included, so a sample's numbers never depend on its stack mates or chunk size (a single run
on the numpy plan, whose elements are numpy scalars, takes pow there: the last bit may
differ); any other exponent is pow.

The ufuncs have numpy's semantics on every value (NaN propagation of maximum and
minimum, sign of NaN, 0/0, infinities, a negative base to a fractional power, signed
zeros); booleans are the floats 0.0 and 1.0 (comparisons, logical operations and the
``is*`` predicates give them; logical operations read any nonzero value as true). The
transcendental functions are the C library's, which may differ from numpy's vectorised
ones in the last bit.

numba is imported on first use, not with the package: :func:`load` makes the functions
below numba's (``njit(cache=True, nogil=True, error_model="numpy")`` through
:mod:`._numba`), and :func:`warm` compiles :func:`evaluate` for its one signature (or loads
it from numba's disk cache). Compiled code that calls :func:`evaluate` refers to it after
:func:`warm` (as ``_tape.evaluate``), with C-contiguous arrays.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import _numba

__all__ = ["BINARY", "CHUNK", "OPS", "UNARY", "UNIFORM", "Tape", "constant_rows", "evaluate",
           "load", "warm"]

CHUNK = 256
"""Columns per pass over the instructions: the registers of one pass (nreg rows of CHUNK
columns) stay in the processor's cache however large N is."""

# -- opcodes (module constants: numba folds them into the compiled dispatch) -------------------
LDT, LDX, LDE, LDH, LDP, LDC, STY, STDX, ZDX, MOV, SCALE, AXPY, WHERE, ADDC = range(14)
ADD, SUB, MUL, DIV, POW, MAX, MIN, FMAX, FMIN, ATAN2, HYPOT, COPYSIGN, REM, FMOD, FDIV = \
    range(20, 35)
LT, LE, GT, GE, EQ, NE, AND, OR, XOR = range(40, 49)
NEG, ABS, SQRT, SQUARE, RECIP, SIN, COS, TAN, ASIN, ACOS, ATAN, SINH, COSH, TANH, ASINH, \
    ACOSH, ATANH, EXP, EXPM1, EXP2, LOG, LOG1P, LOG2, LOG10, SIGN, FLOOR, CEIL, TRUNC, RINT, \
    CBRT, DEG2RAD, RAD2DEG, NOT, ISNAN, ISFINITE, ISINF, SIGNBIT = range(60, 97)

UNIFORM = 256
"""An instruction's opcode plus ``UNIFORM * (1 + mask)`` marks a value that reads no state:
only the time (``mask`` bit 1), external inputs (2), held outputs (4) and params (8). When
every input it reads has one column for all samples (T empty, E, H or P of one column),
:func:`evaluate` computes it once per pass and copies it across (``sin(t)`` of a reference
is one sine, not N)."""

BINARY: dict[str, int] = {
    "add": ADD, "subtract": SUB, "multiply": MUL, "true_divide": DIV, "power": POW,
    "float_power": POW, "maximum": MAX, "minimum": MIN, "fmax": FMAX, "fmin": FMIN,
    "arctan2": ATAN2, "hypot": HYPOT, "copysign": COPYSIGN, "remainder": REM, "fmod": FMOD,
    "floor_divide": FDIV, "less": LT, "less_equal": LE, "greater": GT, "greater_equal": GE,
    "equal": EQ, "not_equal": NE, "logical_and": AND, "logical_or": OR, "logical_xor": XOR,
    "bitwise_and": AND, "bitwise_or": OR, "bitwise_xor": XOR,
}
"""The two-operand ufuncs of :data:`._trace.UFUNCS` by name: their opcodes."""

UNARY: dict[str, int] = {
    "negative": NEG, "absolute": ABS, "sqrt": SQRT, "square": SQUARE,
    "reciprocal": RECIP, "sin": SIN, "cos": COS, "tan": TAN, "arcsin": ASIN, "arccos": ACOS,
    "arctan": ATAN, "sinh": SINH, "cosh": COSH, "tanh": TANH, "arcsinh": ASINH,
    "arccosh": ACOSH, "arctanh": ATANH, "exp": EXP, "expm1": EXPM1, "exp2": EXP2, "log": LOG,
    "log1p": LOG1P, "log2": LOG2, "log10": LOG10, "sign": SIGN, "floor": FLOOR, "ceil": CEIL,
    "trunc": TRUNC, "rint": RINT, "cbrt": CBRT, "deg2rad": DEG2RAD, "rad2deg": RAD2DEG,
    "logical_not": NOT, "invert": NOT, "isnan": ISNAN, "isfinite": ISFINITE, "isinf": ISINF,
    "signbit": SIGNBIT,
}
"""The one-operand ufuncs of :data:`._trace.UFUNCS` by name (``positive`` is a move)."""

OPS: dict[str, int] = {
    "LDT": LDT, "LDX": LDX, "LDE": LDE, "LDH": LDH, "LDP": LDP, "LDC": LDC, "STY": STY,
    "STDX": STDX, "ZDX": ZDX, "MOV": MOV, "SCALE": SCALE, "AXPY": AXPY, "WHERE": WHERE,
    "ADDC": ADDC,
}
"""The opcodes that are not ufuncs, by name."""


@dataclass(frozen=True, eq=False)
class Tape:
    """A loop's right-hand side as data: what :func:`evaluate` runs.

    ``code`` int64 (ninstr, 5) the instructions, ``consts`` float64 the constants,
    ``nreg`` the number of registers (rows of the scratch ``R``), ``n``, ``ny`` the rows
    of dX and Y, ``ne``, ``nheld``, ``nparams`` the rows of E, H and P it reads.
    """

    code: np.ndarray
    consts: np.ndarray
    nreg: int
    n: int = 0
    ny: int = 0
    ne: int = 0
    nheld: int = 0
    nparams: int = 0

    def __post_init__(self) -> None:
        code = np.ascontiguousarray(self.code, dtype=np.int64).reshape(-1, 5)
        consts = np.ascontiguousarray(self.consts, dtype=np.float64).reshape(-1)
        object.__setattr__(self, "code", code)
        object.__setattr__(self, "consts", consts)

    def scratch(self, N: int) -> np.ndarray:
        """Scratch registers for N samples (allocate once, reuse for every call)."""
        return np.empty((max(self.nreg, 1), max(min(N, CHUNK), 1)))


def constant_rows(tape: Tape, P: np.ndarray) -> Tape:
    """The tape for the params P: its loads of the rows of P that are one value marked.

    An ``LDP`` of a row whose N columns hold the same bits gets ``c = 1``: :func:`evaluate`
    reads its column 0 (no pass over N values; the instructions on it run once per pass).
    The result is only for this P (a row that varies must not be marked).

    Parameters
    ----------
    tape : Tape
        The tape (not modified).
    P : ndarray of float64, shape (nparams, 1 or N)
        The params :func:`evaluate` will read with it.

    Returns
    -------
    Tape
        ``tape`` itself when no load changes, else a copy with the marked loads.

    Examples
    --------
    >>> P = np.array([[1.0, 2.0], [3.0, 3.0]])
    >>> code = np.array([[LDP, 0, 0, 0, 0], [LDP, 1, 1, 0, 0], [STDX, 0, 1, 0, 0]])
    >>> constant_rows(Tape(code, np.zeros(0), 2, n=1), P).code[:, 4].tolist()
    [0, 1, 0]
    """
    code = tape.code
    if P.ndim != 2 or P.shape[1] < 2:
        return tape
    bits = np.ascontiguousarray(P, dtype=np.float64).view(np.int64)
    one = (bits == bits[:, :1]).all(axis=1)
    loads = ((code[:, 0] & (UNIFORM - 1)) == LDP) & (code[:, 2] < len(one))
    new = code.copy()
    new[loads, 4] = one[code[loads, 2]]
    if np.array_equal(new, code):
        return tape
    return dataclasses.replace(tape, code=new)


# -- the scalar functions numpy defines differently from C or numba ---------------------------

def _mx(a: float, b: float) -> float:  # pragma: no cover - compiled
    if a > b or a != a:  # np.maximum: NaN propagates, the second on ties (signed zeros)
        return a
    return b


def _mn(a: float, b: float) -> float:  # pragma: no cover - compiled
    if a < b or a != a:  # np.minimum
        return a
    return b


def _fmod(a: float, b: float) -> float:  # pragma: no cover - compiled
    """np.fmod: NaN for a zero divisor, an infinite dividend or a NaN."""
    if b == 0.0 or math.isinf(a) or a != a or b != b:
        return np.nan
    return np.fmod(a, b)


def _divmod(a: float, b: float) -> tuple[float, float]:  # pragma: no cover - compiled
    """numpy's ``npy_divmod``: (floor_divide, remainder) of floats."""
    mod = _fmod(a, b)
    if b == 0.0:
        return a / b, mod
    div = (a - mod) / b
    if mod != 0.0:
        if (b < 0.0) != (mod < 0.0):
            mod += b
            div -= 1.0
    else:
        mod = math.copysign(0.0, b)
    if div != 0.0:
        floordiv = np.floor(div)
        if div - floordiv > 0.5:
            floordiv += 1.0
    else:
        floordiv = math.copysign(0.0, a / b)
    return floordiv, mod


def _binary(op: int, x: float, y: float) -> float:  # pragma: no cover - compiled
    """The two-operand ufuncs without a loop of their own in :func:`_chunk`, on scalars."""
    if op == POW:
        return x ** y
    if op == LT:
        return 1.0 if x < y else 0.0
    if op == GT:
        return 1.0 if x > y else 0.0
    if op == LE:
        return 1.0 if x <= y else 0.0
    if op == GE:
        return 1.0 if x >= y else 0.0
    if op == EQ:
        return 1.0 if x == y else 0.0
    if op == NE:
        return 1.0 if x != y else 0.0
    if op == AND:
        return 1.0 if (x != 0.0 and y != 0.0) else 0.0
    if op == OR:
        return 1.0 if (x != 0.0 or y != 0.0) else 0.0
    if op == XOR:
        return 1.0 if ((x != 0.0) != (y != 0.0)) else 0.0
    if op == ATAN2:
        return math.atan2(x, y)
    if op == HYPOT:
        return math.hypot(x, y)
    if op == FMAX:  # np.fmax: NaN only when both are, the second on ties
        return x if (x > y or y != y) else y
    if op == FMIN:
        return x if (x < y or y != y) else y
    if op == COPYSIGN:
        return math.copysign(x, y)
    if op == REM:
        return _divmod(x, y)[1]
    if op == FDIV:
        return _divmod(x, y)[0]
    if op == FMOD:
        return _fmod(x, y)
    raise ValueError("evaluate: an unknown opcode")


def _unary(op: int, x: float) -> float:  # pragma: no cover - compiled
    """The one-operand ufuncs without a loop of their own in :func:`_chunk`, on scalars."""
    if op == SIN:
        return math.sin(x)
    if op == COS:
        return math.cos(x)
    if op == TANH:
        return math.tanh(x)
    if op == ATAN:
        return math.atan(x)
    if op == EXP:
        return math.exp(x)
    if op == LOG:
        return math.log(x)
    if op == SQRT:
        return math.sqrt(x)
    if op == SIGN:  # np.sign: NaN stays, +0.0 for either zero
        if x > 0.0:
            return 1.0
        if x < 0.0:
            return -1.0
        return x if x != x else 0.0
    if op == RECIP:
        return 1.0 / x
    if op == TAN:
        return math.tan(x)
    if op == ASIN:
        return math.asin(x) if abs(x) <= 1.0 else np.nan
    if op == ACOS:
        return math.acos(x) if abs(x) <= 1.0 else np.nan
    if op == SINH:
        return math.sinh(x)
    if op == COSH:
        return math.cosh(x)
    if op == ASINH:
        return math.asinh(x)
    if op == ACOSH:
        return math.acosh(x) if x >= 1.0 else (x if x != x else np.nan)
    if op == ATANH:
        if abs(x) < 1.0:
            return math.atanh(x)
        if x == 1.0:
            return np.inf
        if x == -1.0:
            return -np.inf
        return np.nan
    if op == EXPM1:
        return math.expm1(x)
    if op == EXP2:
        return 2.0 ** x
    if op == LOG1P:
        return math.log1p(x)
    if op == LOG2:
        return math.log2(x)
    if op == LOG10:
        return math.log10(x)
    if op == FLOOR:
        return np.floor(x)
    if op == CEIL:
        return np.ceil(x)
    if op == TRUNC:
        return np.trunc(x)
    if op == RINT:
        return np.rint(x)
    if op == CBRT:
        return np.cbrt(x)
    if op == DEG2RAD:
        return x * (math.pi / 180.0)
    if op == RAD2DEG:
        return x * (180.0 / math.pi)
    if op == NOT:
        return 1.0 if x == 0.0 else 0.0
    if op == ISNAN:
        return 1.0 if x != x else 0.0
    if op == ISFINITE:
        return 1.0 if abs(x) < np.inf else 0.0
    if op == ISINF:
        return 1.0 if abs(x) == np.inf else 0.0
    if op == SIGNBIT:
        return 1.0 if math.copysign(1.0, x) < 0.0 else 0.0
    raise ValueError("evaluate: an unknown opcode")


def evaluate(code: np.ndarray, consts: np.ndarray, t0: float, T: np.ndarray, X: np.ndarray,
             E: np.ndarray, H: np.ndarray, P: np.ndarray, dX: np.ndarray, Y: np.ndarray,
             R: np.ndarray) -> None:  # pragma: no cover - compiled
    """Run the tape ``code``/``consts`` on the N samples of X: write dX and Y.

    Parameters
    ----------
    code : ndarray of int64, shape (ninstr, 5)
        The instructions (module docstring).
    consts : ndarray of float64, shape (nconst,)
        The constants ``LDC``, ``SCALE``, ``ADDC`` and ``AXPY`` read.
    t0 : float
        The time of every sample when T is empty.
    T : ndarray, shape (0,) or (N,)
        The time per sample.
    X : ndarray, shape (n, N)
        The states.
    E, H, P : ndarray, shape (ne, 1 or N), (nheld, 1 or N), (nparams, 1 or N)
        External inputs, held outputs of discrete blocks, traced params: one column for
        every sample, or one per sample.
    dX : ndarray, shape (n, N)
        Written: the derivatives the tape stores.
    Y : ndarray, shape (ny, N)
        Written: the block outputs the tape stores.
    R : ndarray, shape (nreg, M), M >= min(N, CHUNK)
        Scratch registers: the samples are evaluated CHUNK columns at a time.

    Raises
    ------
    ValueError
        If R has fewer than min(N, CHUNK) columns.
    """
    N = X.shape[1]
    if R.shape[1] < min(N, CHUNK):
        raise ValueError("evaluate: R has fewer columns than min(N, CHUNK)")
    nt = T.shape[0]
    ce = E.shape[1] > 1
    ch = H.shape[1] > 1
    cp = P.shape[1] > 1
    U = np.zeros(R.shape[0], dtype=np.bool_)
    for c0 in range(0, N, CHUNK):
        m = min(CHUNK, N - c0)
        _chunk(code, consts, t0, T, X, E, H, P, dX, Y, R, U, c0, m, nt, ce, ch, cp)


def _chunk(code: np.ndarray, consts: np.ndarray, t0: float, T: np.ndarray, X: np.ndarray,
           E: np.ndarray, H: np.ndarray, P: np.ndarray, dX: np.ndarray, Y: np.ndarray,
           R: np.ndarray, U: np.ndarray, c0: int, m: int, nt: int, ce: bool, ch: bool,
           cp: bool) -> None:  # pragma: no cover - compiled
    """The instructions on columns c0 .. c0 + m of the samples (columns 0 .. m of R).

    The frequent instructions have loops of their own (tight, vectorisable); the others
    go through :func:`_unary` and :func:`_binary` per element (a call beside a libm one).
    """
    for i in range(code.shape[0]):
        op = code[i, 0] & 255  # without the mark: uniformity is tracked per register below
        d = code[i, 1]
        a = code[i, 2]
        b = code[i, 3]
        c = code[i, 4]
        mm = m
        if op >= MOV:  # writes R[d] from registers: once when they are the same in every column
            if U[a] and (op < ADD and op != AXPY and op != WHERE or op >= NEG or U[b]) and \
                    (op != WHERE or U[c]):
                mm = 1
            U[d] = mm == 1
        elif op <= LDC:  # a load: U[d] set where it reads
            U[d] = False
        if op == MUL:
            for j in range(mm):
                R[d, j] = R[a, j] * R[b, j]
        elif op == ADD:
            for j in range(mm):
                R[d, j] = R[a, j] + R[b, j]
        elif op == SUB:
            for j in range(mm):
                R[d, j] = R[a, j] - R[b, j]
        elif op == LDX:
            for j in range(m):
                R[d, j] = X[a, c0 + j]
        elif op == LDP:
            if cp and c == 0:
                for j in range(m):
                    R[d, j] = P[a, c0 + j]
            else:
                v = P[a, 0]
                for j in range(m):
                    R[d, j] = v
                U[d] = True
        elif op == LDC:
            v = consts[a]
            for j in range(m):
                R[d, j] = v
            U[d] = True
        elif op == STY:
            for j in range(m):
                Y[d, c0 + j] = R[a, j]
        elif op == STDX:
            for j in range(m):
                dX[d, c0 + j] = R[a, j]
        elif op == SCALE:
            v = consts[b]
            for j in range(mm):
                R[d, j] = v * R[a, j]
        elif op == ADDC:
            v = consts[b]
            for j in range(mm):
                R[d, j] = R[a, j] + v
        elif op == AXPY:
            v = consts[c]
            for j in range(mm):
                R[d, j] = R[a, j] + v * R[b, j]
        elif op == NEG:
            for j in range(mm):
                R[d, j] = -R[a, j]
        elif op == MAX:
            for j in range(mm):
                R[d, j] = _mx(R[a, j], R[b, j])
        elif op == MIN:
            for j in range(mm):
                R[d, j] = _mn(R[a, j], R[b, j])
        elif op == DIV:
            for j in range(mm):
                R[d, j] = R[a, j] / R[b, j]
        elif op == SQUARE:
            for j in range(mm):
                R[d, j] = R[a, j] * R[a, j]
        elif op == ABS:
            for j in range(mm):
                R[d, j] = abs(R[a, j])
        elif op == WHERE:
            for j in range(mm):
                R[d, j] = R[b, j] if R[a, j] != 0.0 else R[c, j]
        elif op == LDE:
            if ce:
                for j in range(m):
                    R[d, j] = E[a, c0 + j]
            else:
                v = E[a, 0]
                for j in range(m):
                    R[d, j] = v
                U[d] = True
        elif op == LDH:
            if ch:
                for j in range(m):
                    R[d, j] = H[a, c0 + j]
            else:
                v = H[a, 0]
                for j in range(m):
                    R[d, j] = v
                U[d] = True
        elif op == LDT:
            if nt > 0:
                for j in range(m):
                    R[d, j] = T[c0 + j]
            else:
                for j in range(m):
                    R[d, j] = t0
                U[d] = True
        elif op == ZDX:
            for j in range(m):
                dX[d, c0 + j] = 0.0
        elif op == MOV:
            for j in range(mm):
                R[d, j] = R[a, j]
        elif op == SIN:
            for j in range(mm):
                R[d, j] = math.sin(R[a, j])
        elif op == COS:
            for j in range(mm):
                R[d, j] = math.cos(R[a, j])
        elif op == ATAN:
            for j in range(mm):
                R[d, j] = math.atan(R[a, j])
        elif op == TANH:
            for j in range(mm):
                R[d, j] = math.tanh(R[a, j])
        elif op == POW:  # an exponent of one value: numpy's loop for a scalar exponent
            y = R[b, 0]
            if U[b] and y == 0.5:
                for j in range(mm):
                    R[d, j] = math.sqrt(R[a, j])
            else:
                for j in range(mm):
                    R[d, j] = R[a, j] ** R[b, j]
        elif op == SQRT:
            for j in range(mm):
                R[d, j] = math.sqrt(R[a, j])
        elif op >= NEG:
            for j in range(mm):
                R[d, j] = _unary(op, R[a, j])
        elif op >= ADD:
            for j in range(mm):
                R[d, j] = _binary(op, R[a, j], R[b, j])
        else:
            raise ValueError("evaluate: an unknown opcode")
        if mm < m:
            v = R[d, 0]
            for j in range(1, m):
                R[d, j] = v


_KERNELS = ("_mx", "_mn", "_fmod", "_divmod", "_binary", "_unary", "_chunk", "evaluate")
"""The functions numba compiles (each calls the others as compiled code)."""

_LOCK = threading.Lock()
_loaded = False


def _signature() -> tuple:
    """The one signature :func:`evaluate` is compiled for: the engine's C-contiguous arrays."""
    from numba import types

    f1, f2 = types.float64[::1], types.float64[:, ::1]
    return (types.int64[:, ::1], f1, types.float64, f1, f2, f2, f2, f2, f2, f2, f2)


def load() -> None:
    """Make the interpreter's functions numba's (once per process; numba imported here).

    Through :func:`robustpi.ensemble._numba.jit` (the disk cache keyed on this file, the
    compile lock, the one line on stderr when a compile happens): they compile on their
    first call, or load from numba's disk cache, so a process pays the compile once per
    install and the load once.

    Examples
    --------
    >>> from robustpi.ensemble import _tape
    >>> _tape.load()
    >>> hasattr(_tape.evaluate, "signatures")  # a numba dispatcher now
    True
    """
    global _loaded
    if _loaded:
        return
    with _LOCK:
        if _loaded:
            return
        digest = _numba.source_digest([Path(__file__)])
        module = globals()
        for name in _KERNELS:
            module[name] = _numba.jit(module[name], digest, nogil=True, error_model="numpy")
        _loaded = True


def warm() -> None:
    """Compile :func:`evaluate` (or load it from numba's disk cache) for the package's arrays.

    Its one signature, the C-contiguous arrays the engine passes (:mod:`._fused`); then
    its compile is closed (:func:`robustpi.ensemble._numba.compile_kernels`: other arrays
    raise ``TypeError``, never compile a second copy). numba's cache keeps the compiled
    code, so this is slow once per install (about 5 s of CPU). Nothing happens without
    numba or with ``ROBUSTPI_COMPILED=0``.

    Examples
    --------
    >>> from robustpi.ensemble import _tape
    >>> _tape.warm()
    >>> tape = Tape(np.array([[LDX, 0, 0, 0, 0], [STDX, 0, 0, 0, 0]]), np.zeros(0), 1, n=1)
    >>> X, dX = np.array([[2.0]]), np.empty((1, 1))
    >>> _tape.evaluate(tape.code, tape.consts, 0.0, np.zeros(0), X, np.zeros((0, 1)),
    ...          np.zeros((0, 1)), np.zeros((0, 1)), dX, np.zeros((0, 1)), tape.scratch(1))
    >>> float(dX[0, 0])
    2.0
    """
    if not _numba.enabled():
        return
    load()
    _numba.compile_kernels([(evaluate, _signature())])
