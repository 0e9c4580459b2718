"""Correctness of the engine's fast paths (not their timings).

Each fast path is checked against a plain computation of the same numbers:
the derivative-only right-hand side against the full one, the generated
sample-instant function against the block functions called directly, the
block linear algebra of BlockBDF/BlockRadau against scipy's own solvers,
the driver's step loop against ``solve_ivp(t_eval=...)``, the fixed-step
sampled-data loop against a hand-written RK4 loop, and the per-sample error
norm against its definition.
"""

from __future__ import annotations

import control as ct
import numpy as np
import pytest
import scipy.integrate
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp
from robustpi.ensemble import StackedSystem, _norm
from robustpi.ensemble._block import BlockBDF, BlockRadau, _Blocks, _Eye
from robustpi.ensemble._linalg import solve as _solve
from robustpi.ensemble.driver import _steps
from robustpi.paper import cascade as cascade_paper
from robustpi.paper import example1, example2

G1 = example1.GAINS


def _summing_loop() -> ct.InterconnectedSystem:
    """A loop with an external input and a summing junction (a matrix gather)."""
    plant = rp.plants.first_order(lambda y, t, p: 0.3 * np.sin(y) + 0 * t)
    ctrl = rp.controllers.robust_pi(G1)
    return ct.interconnect([plant, ctrl], inplist=["ctrl.y"], inputs=["w"],
                           connections=[["plant.u", "ctrl.u"], ["ctrl.y", "plant.y"]],
                           outlist=["plant.y", "ctrl.u"], outputs=["y", "u"], name="summing")


SYSTEMS = {
    "example1": (example1.system, 2),
    "example2": (example2.system, 3),
    "cascade": (lambda: cascade_paper.system(cascade_paper.design()), 5),
    "summing": (_summing_loop, 2),
}


@pytest.mark.parametrize("name", sorted(SYSTEMS))
@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), N=st.sampled_from([1, 4]))
def test_derivative_only_rhs_equals_full_rhs(name, seed, N):
    factory, n = SYSTEMS[name]
    eng = StackedSystem(factory()).bind({}, N)
    rng = np.random.default_rng(seed)
    X = rng.uniform(-2, 2, (n,) if N == 1 else (n, N))
    e = rng.uniform(-1, 1, (eng.ninputs, 1)) if eng.ninputs else None
    t = float(rng.uniform(0, 10))
    dX, Y = eng.compiled_rhs(X.ndim)(t, X, e, None)
    fast = eng.compiled_rhs(X.ndim, derivatives_only=True)(t, X, e, None)
    np.testing.assert_array_equal(fast, dX)
    Ys, _ = eng.signals(t, X, e)
    np.testing.assert_array_equal(Ys, Y)
    # the flat right-hand side and the Jacobian use the derivative-only function
    z = eng.flatten(X)
    np.testing.assert_array_equal(eng.unflatten(eng.flat_rhs(t, z, e)), dX)


def _sta_loop(h: float) -> tuple[ct.InterconnectedSystem, ct.NonlinearIOSystem,
                                 ct.NonlinearIOSystem]:
    plant = ct.nlsys(lambda t, x, u, p: np.array([x[1], u[0] + 0.5]), lambda t, x, u, p: x,
                     inputs=["u"], outputs=["x1", "x2"], states=["x1", "x2"], name="plant")

    def out(t, x, u, p):
        s = -10.0 * u[0] - u[1]
        return np.atleast_1d(-10.0 * u[1] + 15.0 * np.sqrt(np.abs(s)) * np.sign(s) - x[0])

    def upd(t, x, u, p):
        s = -10.0 * u[0] - u[1]
        return np.atleast_1d(x[0] - 10.0 * np.sign(s) * h)

    ctrl = ct.nlsys(upd, out, inputs=["x1", "x2"], outputs=["u"], states=["z"], name="ctrl",
                    dt=h)
    loop = rp.interconnect([plant, ctrl], inplist=[], outlist=["plant.x1", "plant.x2", "ctrl.u"])
    return loop, plant, ctrl


def test_sample_instant_function_equals_block_functions():
    loop, _, ctrl = _sta_loop(1e-3)
    eng = StackedSystem(loop).bind({}, 3)
    rng = np.random.default_rng(1)
    X = rng.uniform(-1, 1, (3, 3))
    Xn = eng.sample(0.25, X, None, 0)
    Y, U = eng.signals(0.25, X, None, instant=True)
    ctrl_leaf = next(b for b in eng.leaves if b.discrete)
    ref = ctrl.updfcn(0.25, X[ctrl_leaf.xs], U[ctrl_leaf.us], {})
    np.testing.assert_array_equal(Xn[ctrl_leaf.xs], np.reshape(ref, (1, 3)))
    np.testing.assert_array_equal(Xn[:2], X[:2])
    # the held output is the instant's, and the rhs block outputs then equal the instant's
    dX, Yr = eng.compiled_rhs(2)(0.25, X, None, None)
    np.testing.assert_array_equal(Yr, Y)
    assert np.all(dX[2] == 0.0)


def test_fixed_step_sampled_loop_equals_hand_written_rk4():
    h, T = 1e-3, 0.5
    loop, plant, ctrl = _sta_loop(h)
    n = int(round(T / h))
    t = np.arange(n + 1) * h
    resp = rp.simulate(loop, t, initial_state=[1.0, 0.0, 0.0], method="RK4", step=h)
    x, z = np.array([1.0, 0.0]), np.array([0.0])
    X = np.empty((n + 1, 3))
    U = np.empty(n + 1)
    for i in range(n + 1):
        X[i] = [*x, z[0]]
        u = ctrl.outfcn(t[i], z, x, {})
        U[i] = u[0]
        z = ctrl.updfcn(t[i], z, x, {})
        if i < n:
            def f(xx, u=u):
                return plant.updfcn(0.0, xx, u, {})
            k1 = f(x)
            k2 = f(x + h / 2 * k1)
            k3 = f(x + h / 2 * k2)
            k4 = f(x + h * k3)
            x = x + h / 6 * (k1 + 2 * (k2 + k3) + k4)
    np.testing.assert_allclose(resp.states.T, X, rtol=0, atol=1e-12)
    np.testing.assert_allclose(resp.outputs[2], U, rtol=0, atol=1e-12)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_block_solve_and_identity_arithmetic(n):
    rng = np.random.default_rng(n)
    N = 7
    J = rng.normal(size=(n, n, N))
    c = np.float64(0.3)
    scaled = c * _Blocks(J)  # a numpy scalar times the blocks, as scipy's BDF does
    assert isinstance(scaled, _Blocks)
    A = _Eye(1.0, n) - scaled
    dense = [np.eye(n) - c * J[:, :, k] for k in range(N)]
    for k in range(N):
        np.testing.assert_allclose(A.b[:, :, k], dense[k], rtol=1e-15, atol=1e-15)
    mu = 2.5 + 1.5j
    Ac = mu * _Eye(1.0, n) - _Blocks(J)
    assert Ac.b.dtype.kind == "c"
    np.testing.assert_allclose(Ac.b[:, :, 0], mu * np.eye(n) - J[:, :, 0])
    b = rng.normal(size=N * n)
    inv = np.stack([np.linalg.inv(d) for d in dense], axis=-1)
    x = _solve(inv, b)
    ref = np.concatenate([np.linalg.solve(dense[k], b[k * n:(k + 1) * n]) for k in range(N)])
    np.testing.assert_allclose(x, ref, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("method,block", [("BDF", BlockBDF), ("Radau", BlockRadau)])
def test_block_solvers_with_block_jacobian_equal_scipy(method, block):
    """A stiff block-diagonal ODE: the block path takes scipy's steps to rounding."""
    rng = np.random.default_rng(3)
    n, N = 2, 5
    A = np.stack([np.array([[-50.0 * (k + 1), 1.0], [0.5, -1.0 - k]]) for k in range(N)], -1)
    A += 0.1 * rng.normal(size=A.shape)

    def fun(t, z):
        Z = z.reshape(N, n).T
        return np.einsum("ijk,jk->ik", A, Z).T.reshape(-1) + np.sin(t)

    blocks = A.copy()
    dense = np.zeros((N * n, N * n))
    for k in range(N):
        dense[k * n:(k + 1) * n, k * n:(k + 1) * n] = A[:, :, k]
    z0 = rng.uniform(-1, 1, N * n)
    t = np.linspace(0, 2, 11)
    ref = scipy.integrate.solve_ivp(fun, (0, 2), z0, method=method, t_eval=t, rtol=1e-8,
                                    atol=1e-10, jac=lambda t, z: dense)
    got = scipy.integrate.solve_ivp(
        fun, (0, 2), z0, method=block, t_eval=t, rtol=1e-8, atol=1e-10,
        jac=lambda t, z: sp.csc_matrix(dense), block_size=n,
        block_jac=lambda t, z: blocks)
    assert got.nfev == ref.nfev
    np.testing.assert_allclose(got.y, ref.y, rtol=1e-9, atol=1e-12)


def test_step_loop_equals_solve_ivp_and_stops_on_divergence():
    def fun(t, z):
        return np.array([z[1], -np.sin(z[0]) + 0.3 * np.cos(t)])

    t = np.linspace(0, 5, 51)
    z0 = np.array([0.4, 0.0])
    ref = scipy.integrate.solve_ivp(fun, (0, 5), z0, method="LSODA", t_eval=t, rtol=1e-8,
                                    atol=1e-10)
    y, msg = _steps(scipy.integrate.LSODA, fun, t, z0, {"rtol": 1e-8, "atol": 1e-10}, 1e12)
    assert msg is None
    np.testing.assert_array_equal(y[:, 1:], ref.y[:, 1:])
    np.testing.assert_array_equal(y[:, 0], z0)
    y, at = _steps(scipy.integrate.LSODA, lambda t, z: z * z, np.linspace(0, 2, 5),
                   np.array([2.0]), {"rtol": 1e-6, "atol": 1e-9}, 1e6)
    assert isinstance(at, float) and 0.4 < at < 0.51  # y = 2/(1-2t) escapes at t = 0.5
    assert not np.abs(y).max() < 1e6


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.sampled_from([1, 2, 3]), cplx=st.booleans())
def test_per_sample_norm_is_max_of_sample_rms(seed, n, cplx):
    rng = np.random.default_rng(seed)
    N = 6
    x = rng.normal(size=N * n) * 10.0 ** rng.uniform(-3, 3, N * n)
    if cplx:
        x = x + 1j * rng.normal(size=N * n)
    tracker = _norm.NormTracker(N, n)
    want = max(np.sqrt(np.mean(np.abs(x[k * n:(k + 1) * n]) ** 2)) for k in range(N))
    np.testing.assert_allclose(tracker(x), want, rtol=1e-14)
    k_bad = int(rng.integers(N))
    x[k_bad * n] = np.nan
    assert tracker(x) == np.inf
    x[k_bad * n] = 1e3 * np.max(np.abs(np.nan_to_num(x))) + 1.0
    tracker(x)
    assert tracker.worst() == k_bad


def test_bound_engine_is_freed_without_the_cyclic_gc():
    """Chunked runs stay flat in memory: a bound engine and its params go with their last
    reference (its generated functions form no reference cycle with it)."""
    import gc
    import weakref

    loop, _, _ = _sta_loop(1e-2)
    base = StackedSystem(example1.system())
    gc.disable()
    try:
        for sys_eng in (base, StackedSystem(loop)):
            eng = sys_eng.bind({}, 3)
            X = np.zeros((sys_eng.nstates, 3))
            if eng.hybrid:
                eng.sample(0.0, X)  # the held outputs the right-hand side reads
            eng.compiled_rhs(2)(0.0, X, None, None)
            eng.compiled_rhs(2, derivatives_only=True)(0.0, X, None, None)
            eng.signals(0.0, X, None)
            ref = weakref.ref(eng)
            del eng
            assert ref() is None
    finally:
        gc.enable()
