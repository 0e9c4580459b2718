"""The fused right-hand side (robustpi/ensemble/_fused.py): each loop's block functions
traced into a tape that one compiled interpreter runs (robustpi/ensemble/_tape.py, tested in
tests/test_tape.py), used only after it agrees with the numpy plan.

Claims: every shipped loop compiles and agrees with the numpy plan and with the plan's
interpreter at random points to 1e-12 (both layouts, sampled params, held outputs);
random gains reach one kernel through params; a block with a Python branch on its input
falls back and gives the numpy result; ``params=`` overrides reach the kernel; NaN
propagates and the engine's non-finite checks still fire; the switches are honoured.
"""

from __future__ import annotations

import control as ct
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp
from robustpi.ensemble import EnsembleSimulationError, StackedSystem, _plan
from robustpi.ensemble._trace import TraceError, trace_call

pytest.importorskip("numba")

QUICK = {"example1", "comparison pendulum robust PI (Sec. 3.3)"}  # the others: slow
DERIVATIVES_ONLY: set[str] = set()  # loops whose observers do not trace (none today)


@pytest.fixture(autouse=True)
def fused_on(monkeypatch):  # the default: on
    monkeypatch.delenv("ROBUSTPI_FUSED", raising=False)
    monkeypatch.delenv("ROBUSTPI_COMPILED", raising=False)


def _loops():
    from shipped_loops import shipped_loops

    return shipped_loops()


_SHIPPED = None


def _shipped():
    global _SHIPPED
    if _SHIPPED is None:
        _SHIPPED = _loops()
    return _SHIPPED


def _names():
    from shipped_loops import SPECS

    # the names without building the loops at collection: the paper's and the specs'
    paper = ["example1", "example2", "example2 paper23", "cascade", "chain6"]
    from robustpi.paper import comparison

    for key, case in comparison.cases().items():
        for label in case.controllers:
            paper.append(f"comparison {key} {label}")
            if label.startswith(("robust PI", "sign SMC")):
                paper += [f"comparison {key} {label} {f}" for f in ("explicit", "implicit")]
    return paper + [f"spec {p.stem}" for p in sorted(SPECS.glob("*.toml"))]


def _agree(a, b, what):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, what
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * max(1.0, np.nanmax(
        np.abs(np.where(np.isfinite(b), b, 0.0)), initial=0.0)), err_msg=what)


def _points(base, x0, N, rng):
    """N random states around x0, (N,) params perturbed from the nominal ones."""
    params = {}
    for key in sorted(base.known_params):
        value = next(b.base_params[key] for b in base.leaves if key in b.base_params)
        if isinstance(value, float) and value != 0.0:
            params[key] = value * (1.0 + 0.05 * rng.standard_normal(N))
    X = x0[:, None] * (1 + 0.3 * rng.standard_normal((x0.size, N))) \
        + 0.05 * rng.standard_normal((x0.size, N))
    return params, X


@pytest.mark.parametrize("name", [
    pytest.param(n, marks=() if n in QUICK else pytest.mark.slow) for n in _names()])
def test_every_shipped_loop_compiles_and_agrees_with_the_numpy_plan(name):
    sys, x0 = _shipped()[name]
    base = StackedSystem(sys)
    rng = np.random.default_rng(11)
    for N in (1, 5):
        params, X = _points(base, x0, N, rng)
        if N == 1:
            params = {k: float(v[0]) for k, v in params.items()}
            X = X[:, 0]
        eng = base.bind(params, N)
        report = eng.compiled_report()
        assert report.compiled, report.reason
        assert report.derivatives_only == (name in DERIVATIVES_ONLY), report.reason
        assert report.max_error <= 1.0
        e = rng.uniform(-1, 1, (base.ninputs, 1)) if base.ninputs else None
        t = float(rng.uniform(0.0, 5.0))
        if base.hybrid:  # the held outputs of the discrete blocks, from an instant
            eng.sample(t, X, e)
        for kind in ("rhs", "derivatives"):
            fused = eng.function(kind, X.ndim)
            if kind == "rhs" and name in DERIVATIVES_ONLY:
                assert not getattr(fused, "fused", False)
                continue
            assert getattr(fused, "fused", False), (name, kind)
            plan = eng.plan(kind, X.ndim)
            got = fused(t, X, e, None)
            ref = _plan.emit(plan, eng)(t, X, e, None)
            interp = _plan.interpret(plan, eng, t, X, e)
            got, ref, interp = ((r,) if kind == "derivatives" else r
                                for r in (got, ref, interp))
            for g, r, i in zip(got, ref, interp, strict=True):
                _agree(g, r, f"{name} {kind} N={N}")
                _agree(g, i, f"{name} {kind} N={N} (interpreter)")


def test_the_shipped_loops_that_compile_are_all_of_them():
    """The claim of the docs: every loop of tests/shipped_loops.py compiles as a whole (the
    parametrized test above checks each; here, that it covers them all)."""
    names = set(_names())
    assert names == set(_shipped())
    assert DERIVATIVES_ONLY <= names


def test_a_loop_whose_only_untraceable_block_is_an_observer_compiles_its_derivatives():
    g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    plant = rp.plants.first_order(lambda y, t, p: 0.4 * np.sin(t) + 0.0 * y)
    mon = ct.NonlinearIOSystem(None, lambda t, x, u, p: 2.0 * np.asarray(u, dtype=float),
                               inputs=["y"], outputs=["m"], name="mon")
    loop = rp.interconnect([plant, rp.controllers.robust_pi(g), mon], inplist=[],
                           outlist=["plant.y", "ctrl.u", "mon.m"], outputs=["y", "u", "m"],
                           name="observed")
    eng = StackedSystem(loop).bind({"ctrl.kp": np.array([2.0, 3.0])}, 2)
    report = eng.compiled_report()
    assert report.compiled and report.derivatives_only and "'mon'" in report.reason
    assert not getattr(eng.function("rhs"), "fused", False)
    fused = eng.function("derivatives")
    assert getattr(fused, "fused", False)
    X = np.array([[0.3, -0.1], [0.2, 0.0]])
    _agree(fused(1.0, X, None, None),
           _plan.emit(eng.plan("derivatives"), eng)(1.0, X, None, None), "observed")


def _example1(**kw):
    from robustpi.paper import example1

    return example1.system(**kw)


@settings(max_examples=15, deadline=None)
@given(kp=st.floats(0.5, 10), kd=st.floats(0.1, 5), L=st.floats(1, 200),
       M1=st.floats(0.5, 5), M2=st.floats(1.6, 5), y=st.floats(-2, 2), z=st.floats(-3, 3),
       t=st.floats(0, 50), N=st.integers(1, 4))
def test_random_gains_reach_one_kernel_through_params(kp, kd, L, M1, M2, y, z, t, N):
    base = StackedSystem(_example1())
    spread = np.linspace(1.0, 1.3, N)
    params = {"ctrl.kp": kp * spread, "ctrl.kd": kd * spread, "ctrl.L": L * spread,
              "ctrl.M1": M1 * spread, "ctrl.M2": M2 * spread}
    eng = base.bind(params, N)
    X = np.array([y, z])[:, None] * np.linspace(1.0, -1.0, N)
    fused = eng.function("rhs")
    assert getattr(fused, "fused", False)
    first = StackedSystem(_example1()).bind({}, 1).compiled_report().digest
    assert eng.compiled_report().digest == first  # one kernel for every value
    ref = _plan.emit(eng.plan("rhs"), eng)(t, X, None, None)
    for g, r in zip(fused(t, X, None, None), ref, strict=True):
        _agree(g, r, "random gains")


def _branching_loop():
    def rho(y, t, p):
        if y > 0:  # a Python branch on the state: cannot be traced
            return 0.3 * np.sin(t)
        return -0.3 * np.cos(t)

    g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    plant = rp.plants.first_order(rho)
    return rp.interconnect([plant, rp.controllers.robust_pi(g)], inplist=[],
                           outlist=["plant.y", "ctrl.u"], outputs=["y", "u"], name="branchy")


def test_a_block_with_a_python_branch_falls_back_and_gives_the_numpy_result(monkeypatch):
    loop = _branching_loop()
    eng = StackedSystem(loop).bind({}, 1)
    report = eng.compiled_report()
    assert not report.compiled
    assert "plant" in report.reason and "bool()" in report.reason
    assert report.blocks["ctrl"] == "traced" or "ctrl" not in report.blocks
    assert not getattr(eng.function("rhs", 1), "fused", False)
    t = np.linspace(0, 2, 201)
    fused = rp.simulate(loop, t, initial_state=[0.2, 0.0])
    monkeypatch.setenv("ROBUSTPI_FUSED", "0")
    plain = rp.simulate(loop, t, initial_state=[0.2, 0.0])
    np.testing.assert_array_equal(fused.states, plain.states)


def test_coercions_and_branches_raise_trace_errors_never_a_wrong_trace():
    for fn in (lambda t, x, u, p: float(x[0]),
               lambda t, x, u, p: np.asarray(x, dtype=float),
               lambda t, x, u, p: x[0] if x[0] > 0 else -x[0],
               lambda t, x, u, p: np.interp(x[0], [0.0, 1.0], [0.0, 1.0]),
               lambda t, x, u, p: range(int(p["n"]))):
        with pytest.raises(TraceError):
            trace_call(fn, 1, 0, {"n": 2.0}, lambda k, v: isinstance(v, float))


def test_params_overrides_reach_the_compiled_kernel(monkeypatch):
    loop = _example1()
    t = np.linspace(0, 3, 301)
    runs = {}
    for flag in ("1", "0"):
        monkeypatch.setenv("ROBUSTPI_FUSED", flag)
        runs[flag] = [rp.simulate(loop, t, initial_state=[0.5, 0.0], params=p).states
                      for p in ({}, {"ctrl.kp": 6.0, "plant.a": 0.9})]
    # LSODA at rtol 1e-8: the tape's base ** kappa is sqrt's last bit, the numpy plan's single
    # run (numpy scalars) pow's, so the two runs agree to the solver's tolerance, not bit for bit
    np.testing.assert_allclose(runs["1"][1], runs["0"][1], rtol=1e-7, atol=1e-10)
    np.testing.assert_allclose(runs["1"][0], runs["0"][0], rtol=1e-7, atol=1e-10)
    assert np.max(np.abs(runs["1"][1] - runs["1"][0])) > 1e-3  # the override took effect


def test_an_ensemble_with_sampled_params_runs_on_the_kernel_and_agrees(monkeypatch):
    plant = rp.plants.pendulum_dc_motor()
    loop = _pendulum_loop(plant)
    t = np.linspace(0, 4, 81)
    samples = plant.uncertainty.sample(6, rng=1)
    out = {}
    for flag in ("1", "0"):
        monkeypatch.setenv("ROBUSTPI_FUSED", flag)
        out[flag] = rp.simulate(loop, t, initial_state=[0.3, 0.0, 0.0], samples=samples).states
    np.testing.assert_allclose(out["1"], out["0"], rtol=1e-7, atol=1e-9)


def _pendulum_loop(plant):
    from robustpi.paper import comparison

    case = comparison.cases()["pendulum"]
    factory = case.controllers["robust PI (Sec. 3.3)"][0]
    return rp.discontinuous.closed_loop(plant, factory(), case.ref())


def test_nan_propagates_and_the_engines_checks_still_fire():
    eng = StackedSystem(_example1()).bind({}, 2)
    fused = eng.function("derivatives")
    assert getattr(fused, "fused", False)
    X = np.array([[np.nan, 0.1], [0.0, 0.0]])
    dX = fused(0.0, X, None, None)
    ref = _plan.emit(eng.plan("derivatives"), eng)(0.0, X, None, None)
    np.testing.assert_array_equal(np.isnan(dX), np.isnan(ref))
    assert np.isnan(dX[:, 0]).all() and np.isfinite(dX[:, 1]).all()

    # a plant that stops being finite: the run stops with the engine's error
    g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    plant = rp.plants.first_order(lambda y, t, p: np.sqrt(1.0 - t) + 0.0 * y)
    loop = rp.interconnect([plant, rp.controllers.robust_pi(g)], inplist=[],
                           outlist=["plant.y", "ctrl.u"], outputs=["y", "u"], name="sqrtloop")
    assert StackedSystem(loop).bind({}, 1).compiled_report().compiled
    with pytest.raises(EnsembleSimulationError):
        rp.simulate(loop, np.linspace(0, 2, 21), initial_state=[0.1, 0.0])


@pytest.mark.parametrize("env", [{"ROBUSTPI_FUSED": "0"}, {"ROBUSTPI_COMPILED": "0"}])
def test_the_switches_keep_the_numpy_plan(monkeypatch, env):
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    eng = StackedSystem(_example1()).bind({}, 1)
    assert not getattr(eng.function("rhs", 1), "fused", False)
    report = eng.compiled_report()
    assert not report.compiled and "ROBUSTPI_FUSED" in report.reason


def test_a_call_of_other_shapes_than_the_kernels_takes_the_numpy_path():
    eng = StackedSystem(_example1()).bind({"ctrl.kp": np.array([2.0, 3.0, 4.0])}, 3)
    fused = eng.function("derivatives")
    assert getattr(fused, "fused", False)
    with pytest.raises(ValueError):  # numpy's own broadcast error: 2 columns, 3 params
        fused(0.0, np.zeros((2, 2)) + 0.1, None, None)
    ints = np.ones((2, 3), dtype=int)  # not the kernel's float64: the numpy plan's answer
    np.testing.assert_array_equal(fused(0.0, ints, None, None),
                                  _plan.emit(eng.plan("derivatives"), eng)(0.0, ints, None, None))
    ts = np.array([0.0, 1.0, 2.0])  # one time per sample: elementwise
    X = np.full((2, 3), 0.1)
    got = fused(ts, X, None, None)
    for k in range(3):
        np.testing.assert_allclose(got[:, k], fused(float(ts[k]), X, None, None)[:, k],
                                   rtol=1e-14)


def test_a_user_block_of_many_numpy_functions_traces_and_agrees_nan_included():
    def rho(y, t, p):
        a = np.where(y > 0.1, np.tanh(y), np.exp(-y * y))
        b = np.clip(y * p["a"], -0.5, 0.5) + np.hypot(y, t) * 1e-2
        c = np.sign(y) * np.sqrt(np.abs(y)) + np.arctan2(y, 1.0 + t) + np.log1p(y * y)
        d = np.maximum(np.minimum(y, 1.0), -1.0) ** 2 + ((y > 0) & (t < 5)) * 0.1
        return a + b + c + d + np.sin(t) * np.cos(y) - (~(y < -1.0)) * y / 3

    g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.TANH, 1, 0.5, 0.7))
    plant = rp.plants.first_order(rho, params={"a": 0.7})
    loop = rp.interconnect([plant, rp.controllers.robust_pi(g, u_limits=(-4.0, 3.0))],
                           inplist=[], outlist=["plant.y", "ctrl.u"], outputs=["y", "u"],
                           name="many")
    rng = np.random.default_rng(3)
    N = 40
    eng = StackedSystem(loop).bind({"plant.a": rng.uniform(0.1, 2.0, N)}, N)
    fused = eng.function("rhs")
    assert getattr(fused, "fused", False), eng.compiled_report().reason
    X = rng.standard_normal((2, N)) * 2.0
    X[0, :3] = [np.nan, 0.0, -0.0]
    X[1, 3] = np.inf
    for t in (0.5, 7.0):
        got = fused(t, X, None, None)
        ref = _plan.emit(eng.plan("rhs"), eng)(t, X, None, None)
        for g_, r_ in zip(got, ref, strict=True):
            _agree(g_, r_, f"t = {t}")


def test_at_large_n_the_faster_of_kernel_and_numpy_is_kept_and_both_agree():
    from robustpi.ensemble import _fused

    N = _fused.LARGE
    eng = StackedSystem(_example1()).bind({"ctrl.kp": np.linspace(2.0, 4.0, N)}, N)
    fn = eng.function("derivatives")
    note = eng.compiled_report().note
    assert f"at N = {N} one call takes" in note
    assert getattr(fn, "fused", False) == ("numpy plan is used" not in note)
    X = np.full((2, N), 0.3)
    _agree(fn(1.0, X, None, None), _plan.emit(eng.plan("derivatives"), eng)(1.0, X, None, None),
           "large N")


def test_a_blocks_own_vector_param_is_a_constant_of_the_kernel():
    """A block's vector param (not a per-sample value) is baked in; the kernel agrees."""
    def upd(t, x, u, p):
        w = p["blk.w"]
        return np.stack([w[0] * x[0] + w[1] * u[0] - p["blk.k"] * np.tanh(x[1]), -x[1] + u[0]])

    def out(t, x, u, p):
        return np.stack([x[0] + 0.1 * x[1]])

    blk = ct.NonlinearIOSystem(upd, out, inputs=["u"], outputs=["y"], states=["a", "b"],
                                  name="blk", params={"blk.w": np.array([-1.0, 2.0]),
                                                      "blk.k": 0.5})
    g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    loop = rp.interconnect([blk, rp.controllers.robust_pi(g)], inplist=[],
                           outlist=["blk.y"], outputs=["y"], name="vec")
    eng = StackedSystem(loop).bind({"blk.k": np.array([0.2, 0.5, 0.9])}, 3)
    fused = eng.function("rhs")
    assert getattr(fused, "fused", False), eng.compiled_report().reason
    X = np.array([[0.1, -0.2, 0.3], [0.5, 0.0, -1.0], [0.0, 1.0, 2.0]])
    for g_, r_ in zip(fused(0.0, X, None, None),
                      _plan.emit(eng.plan("rhs"), eng)(0.0, X, None, None), strict=True):
        _agree(g_, r_, "vector param")


def test_a_block_that_declares_traceable_false_keeps_the_numpy_plan():
    """A block with side effects (a call counter) opts out: its calls stay Python calls."""
    loop = _example1()
    plant = next(s for s in loop.syslist if s.name == "plant")
    plant.traceable = False
    eng = StackedSystem(loop).bind({}, 1)
    report = eng.compiled_report()
    assert not report.compiled and "traceable = False" in report.reason
    assert not getattr(eng.function("derivatives", 1), "fused", False)


def test_a_bound_engine_on_a_kernel_is_freed_without_the_cyclic_gc():
    import gc
    import weakref

    base = StackedSystem(_example1())
    gc.disable()
    try:
        eng = base.bind({"ctrl.kp": np.array([2.0, 3.0, 4.0])}, 3)
        fn = eng.compiled_rhs(2)
        assert getattr(fn, "fused", False)
        fn(0.0, np.full((2, 3), 0.1), None, None)
        del fn
        ref = weakref.ref(eng)
        del eng
        assert ref() is None
    finally:
        gc.enable()


_UNARY = ["np.sin({})", "np.cos({})", "np.tanh({})", "np.arctan({})", "np.exp(-np.abs({}))",
          "np.sqrt(np.abs({}))", "np.abs({})", "np.sign({})", "(-{})", "({}) ** 2"]
_BINARY = ["({} + {})", "({} - {})", "({} * {})", "np.maximum({}, {})", "np.minimum({}, {})",
           "np.hypot({}, {})", "np.where({0} > {1}, {0}, 0.5 * {1})", "np.clip({}, -1.0, {})"]


def _expressions():
    leaves = st.sampled_from(["y", "t", 'p["a"]', "0.7", "2.5"])
    return st.recursive(leaves, lambda inner: st.one_of(
        st.tuples(st.sampled_from(_UNARY), inner).map(lambda a: a[0].format(a[1])),
        st.tuples(st.sampled_from(_BINARY), inner, inner).map(lambda a: a[0].format(a[1], a[2]))),
        max_leaves=6)


@settings(max_examples=25, deadline=None)  # a tape each: no compile
@given(expr=_expressions())
def test_random_user_expressions_compile_and_agree_with_numpy(expr):
    rho = eval(f"lambda y, t, p: {expr} + 0.0 * y")  # noqa: S307 - the test's own grammar
    g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    plant = rp.plants.first_order(rho, params={"a": 0.3})
    loop = rp.interconnect([plant, rp.controllers.robust_pi(g)], inplist=[],
                           outlist=["plant.y", "ctrl.u"], outputs=["y", "u"], name="expr")
    rng = np.random.default_rng(5)
    eng = StackedSystem(loop).bind({"plant.a": rng.uniform(-2, 2, 7)}, 7)
    fused = eng.function("rhs")
    assert getattr(fused, "fused", False), (expr, eng.compiled_report().reason)
    X = rng.standard_normal((2, 7)) * 3.0
    for t in (0.0, 2.7):
        for g_, r_ in zip(fused(t, X, None, None),
                          _plan.emit(eng.plan("rhs"), eng)(t, X, None, None), strict=True):
            _agree(g_, r_, expr)
