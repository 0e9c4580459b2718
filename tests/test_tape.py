"""The tape VM (robustpi/ensemble/_tape.py): one compiled interpreter for every loop.

Claims: every instruction computes what numpy computes, on hostile values too (NaN,
infinities, signed zeros, subnormals, huge and tiny magnitudes; the C library's
transcendental functions within a few units in the last place of numpy's, with the same
NaNs, infinities and zero signs); loads broadcast one column of E, H, P over the samples
and T gives a time per sample; any N works, across the CHUNK boundaries, with a scratch
of min(N, CHUNK) columns; a too-narrow scratch and an unknown opcode raise; the builder
gives each loop as few registers as its values need (the most values live at once); and
a loop is data: building and running loops compiles nothing after the interpreter.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("numba")

from robustpi.ensemble import _tape as tp  # noqa: E402

tp.load()  # the interpreter's functions, numba's

HOSTILE = np.array([0.0, -0.0, 1.0, -1.0, 0.5, -0.5, 1.5, -2.5, 2.0, 3.0, -3.0, 1e-310, -1e-310,
                    5e-324, 1e308, -1e308, np.inf, -np.inf, np.nan, 0.7, -0.3, 1e-20, 3.5,
                    0.49999999999999994, 4.5, -7.25, 1e16, 2.0**52 + 1, 710.0, -745.5, 1e-8])

TRANSCENDENTAL = {"sin", "cos", "tan", "arcsin", "arccos", "arctan", "sinh", "cosh", "tanh",
                  "arcsinh", "arccosh", "arctanh", "exp", "expm1", "exp2", "log", "log1p",
                  "log2", "log10", "cbrt", "arctan2", "hypot", "power", "float_power"}
Z = np.zeros((0, 1))


def _run(op: int, a: np.ndarray, b: np.ndarray | None = None) -> np.ndarray:
    """One instruction on the rows a (and b) as X, through loads and a store."""
    X = np.vstack([a, a if b is None else b])
    N = X.shape[1]
    code = [[tp.LDX, 0, 0, 0, 0], [tp.LDX, 1, 1, 0, 0], [op, 2, 0, 1, 0], [tp.STY, 0, 2, 0, 0]]
    Y = np.full((1, N), 42.0)
    tape = tp.Tape(np.array(code), np.zeros(0), 3, n=2, ny=1)
    tp.evaluate(tape.code, tape.consts, 0.0, np.zeros(0), X, Z, Z, Z, np.empty((2, N)), Y,
                tape.scratch(N))
    return Y[0]


def _numpy(name: str, a: np.ndarray, b: np.ndarray | None = None) -> np.ndarray:
    """numpy's result, booleans as 0.0/1.0 (the bitwise ufuncs on booleans)."""
    with np.errstate(all="ignore"):
        if name in ("bitwise_and", "bitwise_or", "bitwise_xor"):
            return getattr(np, name)(a != 0, b != 0).astype(float)
        if name == "invert":
            return (~(a != 0)).astype(float)
        args = (a,) if b is None else (a, b)
        return np.asarray(getattr(np, name)(*args), dtype=float)


def _mismatch(name: str, got: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Where got is not numpy's: same NaNs, same signs; equal, or for the transcendental
    functions within 4 units in the last place."""
    nan = np.isnan(ref)
    bad = nan != np.isnan(got)
    num = ~nan & ~np.isnan(got)
    bad |= num & (np.signbit(got) != np.signbit(ref))
    with np.errstate(all="ignore"):
        diff = np.abs(got - ref)
        tol = 4 * np.spacing(np.abs(ref)) if name in TRANSCENDENTAL else 0.0
        bad |= num & ~(got == ref) & ~(np.isfinite(ref) & (diff <= tol))
    return bad


def _check(name: str, op: int, a: np.ndarray, b: np.ndarray | None) -> None:
    got, ref = _run(op, a, b), _numpy(name, a, b)
    bad = _mismatch(name, got, ref)
    assert not bad.any(), (name, list(zip(a[bad][:5], (a if b is None else b)[bad][:5],
                                          got[bad][:5], ref[bad][:5], strict=True)))


@pytest.mark.parametrize("name", sorted(tp.BINARY))
def test_every_binary_op_is_numpys_on_every_pair_of_hostile_values(name):
    a, b = (g.ravel() for g in np.meshgrid(HOSTILE, HOSTILE))
    _check(name, tp.BINARY[name], a, b)


@pytest.mark.parametrize("name", sorted(tp.UNARY))
def test_every_unary_op_is_numpys_on_hostile_values(name):
    _check(name, tp.UNARY[name], HOSTILE, None)


_FLOATS = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True, width=64)


@settings(max_examples=60, deadline=None)
@given(a=st.lists(_FLOATS, min_size=1, max_size=300), b=st.lists(_FLOATS, min_size=300,
                                                                  max_size=300))
def test_random_values_agree_with_numpy_on_every_op(a, b):
    a = np.array(a)
    b = np.array(b[:a.size])
    for name, op in tp.BINARY.items():
        _check(name, op, a, b)
    for name, op in tp.UNARY.items():
        _check(name, op, a, None)


@pytest.mark.parametrize("N", [1, 3, tp.CHUNK, tp.CHUNK + 1, 3 * tp.CHUNK + 7])
@pytest.mark.parametrize("cols", [1, "N"])
@pytest.mark.parametrize("per_sample_t", [False, True])
def test_loads_broadcast_and_chunks_cover_every_sample(N, cols, per_sample_t):
    """Y0 = X0 * P0 + E0 - H0 + t, Y1 = consts + 2 X1 X0 / (X0 - 1), dX = where(X0 > 0, ...)."""
    rng = np.random.default_rng(N)
    c = N if cols == "N" else 1
    X = rng.standard_normal((2, N))
    E, H, P = (np.ascontiguousarray(rng.standard_normal((1, c))) for _ in range(3))
    T = rng.uniform(0, 5, N) if per_sample_t else np.zeros(0)
    t0 = 0.0 if per_sample_t else 1.25
    L = tp
    code = np.array([
        [L.LDX, 0, 0, 0, 0], [L.LDP, 1, 0, 0, 0], [L.MUL, 2, 0, 1, 0], [L.LDE, 1, 0, 0, 0],
        [L.ADD, 2, 2, 1, 0], [L.LDH, 1, 0, 0, 0], [L.SUB, 2, 2, 1, 0], [L.LDT, 1, 0, 0, 0],
        [L.ADD, 2, 2, 1, 0], [L.STY, 0, 2, 0, 0],
        [L.LDX, 1, 1, 0, 0], [L.MUL, 2, 1, 0, 0], [L.SCALE, 2, 2, 1, 0], [L.ADDC, 3, 0, 2, 0],
        [L.DIV, 2, 2, 3, 0], [L.LDC, 3, 0, 0, 0], [L.ADD, 2, 3, 2, 0], [L.STY, 1, 2, 0, 0],
        [L.LDC, 3, 3, 0, 0], [L.GT, 3, 0, 3, 0], [L.AXPY, 2, 1, 0, 1], [L.WHERE, 3, 3, 2, 1],
        [L.STDX, 1, 3, 0, 0], [L.ZDX, 0, 0, 0, 0]])
    consts = np.array([0.25, 2.0, -1.0, 0.0])
    tape = tp.Tape(code, consts, 4, n=2, ny=2, ne=1, nheld=1, nparams=1)
    dX, Y = np.full((2, N), np.nan), np.full((2, N), np.nan)
    tp.evaluate(tape.code, tape.consts, t0, T, X, E, H, P, dX, Y, tape.scratch(N))
    t = T if per_sample_t else t0
    x0, x1 = X
    np.testing.assert_array_equal(Y[0], x0 * P[0] + E[0] - H[0] + t)
    np.testing.assert_array_equal(Y[1], 0.25 + (2.0 * (x1 * x0)) / (x0 - 1.0))
    np.testing.assert_array_equal(dX[1], np.where(x0 > 0, x1 + 2.0 * x0, x1))
    np.testing.assert_array_equal(dX[0], 0.0)


@pytest.mark.parametrize("N", [1, 2, tp.CHUNK + 3])
def test_a_value_that_reads_no_state_is_computed_once_and_is_the_same(N):
    """sin(t) * p + e - h marked UNIFORM (mask: time, inputs, held, params) equals the
    unmarked instruction's result whether T, E, H, P have one column or one per sample."""
    rng = np.random.default_rng(7)
    X = rng.standard_normal((1, N))
    body = [[tp.LDT, 0, 0, 0, 0], [tp.SIN, 0, 0, 0, 0], [tp.LDP, 1, 0, 0, 0],
            [tp.MUL, 0, 0, 1, 0], [tp.LDE, 1, 0, 0, 0], [tp.ADD, 0, 0, 1, 0],
            [tp.LDH, 1, 0, 0, 0], [tp.SUB, 0, 0, 1, 0], [tp.LDX, 1, 0, 0, 0],
            [tp.ADD, 1, 1, 0, 0], [tp.STY, 0, 0, 0, 0], [tp.STDX, 0, 1, 0, 0]]
    marked = [list(r) for r in body]
    for r, mask in ((1, 1), (3, 9), (5, 11), (7, 15)):
        marked[r][0] += tp.UNIFORM * (1 + mask)
    for cols in ((1, 1, 1, 1), (N, 1, 1, 1), (1, N, 1, 1), (1, 1, N, 1), (1, 1, 1, N)):
        T = rng.uniform(0, 5, N) if cols[0] == N and N > 1 else np.zeros(0)
        E, H, P = (rng.standard_normal((1, c)) for c in cols[1:])
        out = []
        for code in (body, marked):
            dX, Y = np.empty((1, N)), np.empty((1, N))
            tp.evaluate(np.array(code), np.zeros(0), 0.7, T, X, E, H, P, dX, Y,
                        np.empty((2, min(N, tp.CHUNK))))
            out.append((dX, Y))
        t = T if T.size else 0.7
        np.testing.assert_array_equal(out[0][1][0], np.broadcast_to(
            np.sin(t) * P[0] + E[0] - H[0], (N,)))
        for a, b in zip(out[0], out[1], strict=True):
            np.testing.assert_array_equal(a, b)


def test_a_narrow_scratch_and_an_unknown_opcode_raise():
    X = np.ones((1, 5))
    with pytest.raises(ValueError, match="fewer columns"):
        tp.evaluate(np.zeros((0, 5), dtype=np.int64), np.zeros(0), 0.0, np.zeros(0), X, Z, Z,
                    Z, np.empty((1, 5)), Z, np.empty((1, 4)))
    with pytest.raises(ValueError, match="unknown opcode"):
        tp.evaluate(np.array([[999, 0, 0, 0, 0]]), np.zeros(0), 0.0, np.zeros(0), X, Z, Z,
                    Z, np.empty((1, 5)), Z, np.empty((1, 5)))


def _reads_writes(row: list[int]) -> tuple[list[int], list[int]]:
    """The registers an instruction reads and writes (the VM's table, independently)."""
    op, d, a, b, c = row
    op &= tp.UNIFORM - 1  # without the mark of a value that reads no state
    if op in (tp.LDT, tp.LDX, tp.LDE, tp.LDH, tp.LDP, tp.LDC):
        return [], [d]
    if op in (tp.STY, tp.STDX):
        return [a], []
    if op == tp.ZDX:
        return [], []
    if op in (tp.SCALE, tp.ADDC, tp.MOV) or op in tp.UNARY.values():
        return [a], [d]
    if op == tp.WHERE:
        return [a, b, c], [d]
    return [a, b], [d]  # AXPY and the binary ufuncs


def _max_live(code: np.ndarray) -> int:
    """The most registers holding a value still to be read, after any instruction: a
    register is live after i when a later instruction reads it before any rewrites it."""
    rw = [_reads_writes(r) for r in code.tolist()]
    regs = {r for reads, writes in rw for r in reads + writes}
    best = 0
    for i in range(len(rw)):
        live = 0
        for r in regs:
            for reads, writes in rw[i + 1:]:
                if r in reads:  # an instruction reads its operands before it writes
                    live += 1
                    break
                if r in writes:
                    break
        best = max(best, live)
    return best


@pytest.mark.parametrize("name", ["example1", "cascade",
                                  "comparison pendulum robust PI (Sec. 3.3)"])
def test_the_builder_gives_a_loop_as_few_registers_as_its_values_need(name):
    from shipped_loops import shipped_loops

    from robustpi.ensemble import StackedSystem

    loops = shipped_loops()
    eng = StackedSystem(loops[name][0]).bind({}, 1)
    fn = eng.function("derivatives", 1)
    assert getattr(fn, "fused", False), eng.compiled_report().reason
    tape = fn.tape
    assert tape.nreg == _max_live(tape.code)
    values = sum(1 for r in tape.code.tolist() if _reads_writes(r)[1])
    assert tape.nreg < values  # registers are reused


@pytest.mark.slow  # the interpreter compiled cold, in a fresh cache
def test_building_and_running_loops_compiles_nothing_after_the_interpreter(tmp_path):
    """In a fresh process with the interpreter in numba's cache: three loops (two layouts,
    per-sample times, held outputs) run on tapes, and the interpreter has one compiled
    signature, loaded from the cache, none compiled."""
    code = """
import numpy as np, robustpi as rp
from robustpi.ensemble import StackedSystem, _tape
import shipped_loops
loops = shipped_loops.shipped_loops()
for name in ("example1", "cascade", "comparison pendulum robust PI (Sec. 3.3) implicit"):
    sys_, x0 = loops[name]
    for N in (1, 3):
        eng = StackedSystem(sys_).bind({}, N)
        x = np.asarray(x0, float) if N == 1 else np.asarray(x0, float)[:, None] * np.ones(N)
        if eng.hybrid:
            eng.sample(0.0, x, None)
        for kind in ("rhs", "derivatives"):
            fn = eng.function(kind, x.ndim)
            assert getattr(fn, "fused", False), (name, eng.compiled_report().reason)
            fn(0.5, x, None, None)
            if N > 1:
                fn(np.linspace(0, 1, N), x, None, None)
st = _tape.evaluate.stats
print(len(_tape.evaluate.signatures), sum(st.cache_misses.values()), sum(st.cache_hits.values()))
"""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path), "PYTHONPATH": ":".join(sys.path)}
    subprocess.run([sys.executable, "-c", "from robustpi.ensemble import _tape; _tape.warm()"],
                   env=env, check=True, timeout=600)
    out = subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=600,
                         capture_output=True, text=True).stdout.split()
    assert out == ["1", "0", "1"], out


def test_importing_the_package_and_building_an_engine_does_not_import_numba():
    """numba (and the interpreter) are imported on the first right-hand side, not before."""
    code = ("import sys, robustpi as rp\n"
            "from robustpi.ensemble import StackedSystem\n"
            "from robustpi.paper import example1\n"
            "eng = StackedSystem(example1.system()).bind({}, 1)\n"
            "print('numba' in sys.modules)\n"
            "eng.function('rhs', 1)\n"
            "print('numba' in sys.modules)\n")
    env = {**os.environ, "PYTHONPATH": ":".join(sys.path)}
    out = subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=600,
                         capture_output=True, text=True).stdout.split()
    assert out == ["False", "True"], out


# -- one value in every column: computed once, the same bits -------------------------------

def _params_tape(nrows: int) -> tp.Tape:
    """Y[r] = 1 / (P[r] * |P[r]|) + X[0]: per row, arithmetic on a param, then a state."""
    code = [[tp.LDX, 0, 0, 0, 0]]
    for r in range(nrows):
        code += [[tp.LDP, 1, r, 0, 0], [tp.ABS, 2, 1, 0, 0], [tp.MUL, 2, 1, 2, 0],
                 [tp.RECIP, 2, 2, 0, 0], [tp.ADD, 2, 2, 0, 0], [tp.STY, r, 2, 0, 0]]
    return tp.Tape(np.array(code), np.zeros(0), 3, n=1, ny=nrows, nparams=nrows)


def _eval_params(tape: tp.Tape, P: np.ndarray, x: np.ndarray) -> np.ndarray:
    N = P.shape[1]
    Y = np.full((tape.ny, N), 42.0)
    tp.evaluate(tape.code, tape.consts, 0.0, np.zeros(0), x[None, :].copy(), Z, Z,
                np.ascontiguousarray(P), np.empty((1, N)), Y, tape.scratch(N))
    return Y


@settings(max_examples=40, deadline=None)
@given(N=st.sampled_from([2, 5, tp.CHUNK, tp.CHUNK + 1, 2 * tp.CHUNK + 3]),
       rows=st.lists(st.sampled_from(["one", "zeros", "signed zeros", "nan", "varies",
                                      "one chunk"]), min_size=1, max_size=5),
       seed=st.integers(0, 2**16))
def test_rows_of_one_value_marked_or_not_give_numpys_bits(N, rows, seed):
    """Params rows of one value (also +0.0, NaN), of zeros of both signs, varying, or of one
    value in the first pass only: evaluate with and without constant_rows's marks gives
    the bits numpy gives column by column, and only the rows of one bit pattern are
    marked."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-2, 2, N)
    P = np.empty((len(rows), N))
    for r, kind in enumerate(rows):
        v = float(rng.uniform(-3, 3))
        P[r] = {"one": v, "zeros": 0.0, "nan": np.nan}.get(kind, v)
        if kind == "signed zeros":
            P[r] = np.where(rng.random(N) < 0.5, 0.0, -0.0)
            P[r, 0], P[r, -1] = 0.0, -0.0
        elif kind == "varies":
            P[r] = rng.uniform(-3, 3, N)
        elif kind == "one chunk":
            P[r, min(tp.CHUNK, N - 1):] = v + 1.0
    tape = _params_tape(len(rows))
    marked = tp.constant_rows(tape, P)
    with np.errstate(all="ignore"):
        ref = 1.0 / (P * np.abs(P)) + x
    for t in (tape, marked):
        np.testing.assert_array_equal(_eval_params(t, P, x), ref)
        np.testing.assert_array_equal(np.signbit(_eval_params(t, P, x)), np.signbit(ref))
    loads = marked.code[marked.code[:, 0] == tp.LDP]
    expect = [kind in ("one", "zeros", "nan") for kind in rows]
    assert loads[:, 4].tolist() == [int(e) for e in expect]
    assert tp.constant_rows(tape, P[:, :1]) is tape  # one column: nothing to mark


def test_a_marked_tape_is_only_for_its_params():
    """constant_rows of another P unmarks a row that now varies (the mark is a claim on P)."""
    tape = _params_tape(2)
    one = np.array([[1.5, 1.5, 1.5], [0.5, 0.7, 0.9]])
    marked = tp.constant_rows(tape, one)
    varies = one[::-1].copy()
    again = tp.constant_rows(marked, varies)
    assert again.code[again.code[:, 0] == tp.LDP][:, 4].tolist() == [0, 1]
    x = np.array([0.1, 0.2, 0.3])
    np.testing.assert_array_equal(_eval_params(again, varies, x),
                                  1.0 / (varies * np.abs(varies)) + x)


@pytest.mark.parametrize("y", [0.5, 2.0, -1.0, 1.0, 3.0, 0.3])
@pytest.mark.parametrize("one", [True, False])
@pytest.mark.parametrize("single", [False, True])
def test_a_power_is_numpys_loop_for_a_scalar_or_an_array_exponent(y, one, single):
    """x ** y with y one value in every column (LDC, one column of P) is numpy's ``x ** y``
    for an array x and a float y (0.5 a square root: -0.0 and -inf give -0.0 and NaN); with
    y a row of per-sample values (not all one), numpy's power of two arrays (pow); with one
    sample the same as with many (a (1, 1) array in numpy), so no sample's numbers depend on
    its stack mates."""
    if single:
        for x in HOSTILE:
            Y = np.full((1, 1), 42.0)
            code = np.array([[tp.LDX, 0, 0, 0, 0], [tp.LDC, 1, 0, 0, 0], [tp.POW, 2, 0, 1, 0],
                             [tp.STY, 0, 2, 0, 0]])
            tp.evaluate(code, np.array([y]), 0.0, np.zeros(0), np.array([[x]]), Z, Z, Z,
                        np.empty((1, 1)), Y, np.empty((3, 1)))
            with np.errstate(all="ignore"):
                ref = np.array([[x]]) ** y
            assert not _mismatch("power", Y[0], ref[0]).any(), (x, y, Y[0], ref)
        return
    a = np.tile(HOSTILE, 3)
    N = a.size
    yy = np.full(N, y) if one else np.where(np.arange(N) % 2 == 0, y, y + 0.25)
    code = [[tp.LDX, 0, 0, 0, 0], [tp.LDP, 1, 0, 0, 0], [tp.POW, 2, 0, 1, 0],
            [tp.STY, 0, 2, 0, 0]]
    tape = tp.Tape(np.array(code), np.zeros(0), 3, n=1, ny=1, nparams=1)
    Y = np.full((1, N), 42.0)
    P = yy[None, :1].copy() if one else yy[None, :].copy()
    tp.evaluate(tape.code, tape.consts, 0.0, np.zeros(0), a[None, :].copy(), Z, Z, P,
                np.empty((1, N)), Y, tape.scratch(N))
    with np.errstate(all="ignore"):
        ref = a ** y if one else np.power(a, yy)
    assert not _mismatch("power", Y[0], ref).any()
    if one and y == 0.5:
        assert np.signbit(Y[0][a == 0.0]).tolist() == np.signbit(a[a == 0.0]).tolist()
        assert np.isnan(Y[0][a == -np.inf]).all()
