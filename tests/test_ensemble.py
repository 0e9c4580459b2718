"""Tests of robustpi.simulate over samples (issue 5): exactness against python-control,
per-sample error control, failure reporting, chunking and executors."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import control as ct
import loops
import matplotlib.pyplot as plt
import numpy as np
import pytest
import scipy.sparse
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp
from robustpi import simulate
from robustpi.ensemble import EnsembleSimulationError, StackedSystem
from robustpi.paper import cascade as paper_cascade
from robustpi.paper import example1, example2

TIGHT = {"rtol": 1e-10, "atol": 1e-12}

EX1_GAINS = example1.GAINS
"""Example 1 of the paper."""


def reference_run(sys, timepts, x0, params, inputs=0.0):
    """python-control's own answer for one sample (LSODA, tight tolerances)."""
    return ct.input_output_response(
        sys, timepts, inputs, x0, params=params, solve_ivp_method="LSODA",
        solve_ivp_kwargs=TIGHT,
    )


# -- the paper's systems ---------------------------------------------------------------------
def example1_system():
    """Example 1 (Sec. 2): plant (1), rho = a*sin(t/4) + sin(y), robust PI (13), sin(t/2)."""
    return loops.example1_tracking(rp.UncertainReal(0.5, plusminus=0.25))


PENDULUM_GAINS = example2.GAINS


def pendulum_system():
    """Sec. 3.3: pendulum on a DC motor with the printed controller, tracking 0.5*sin(t/2)."""
    plant = rp.plants.pendulum_dc_motor()
    ctrl = rp.controllers.sliding_pi(
        PENDULUM_GAINS, 1.0, rp.controllers.example_rho_l, form="example", reference=True
    )
    ref = rp.reference.sinusoid(0.5, 0.5, order=2)
    return ct.interconnect(
        [plant, ctrl, ref], inplist=[], outlist=["plant.x1", "plant.x2", "ctrl.u"],
        outputs=["x1", "x2", "u"], name="pendulum",
    )


def cascade_system():
    """Sec. 3.2: the fourth-order cascade (30) with controller (32), kappa uncertain."""
    des = paper_cascade.design()
    return ct.interconnect(
        [rp.plants.cascade4(params={"kappa": rp.UncertainReal(0.01, range=(0.0, 0.02))}),
         rp.controllers.cascade_pi(des.gains, des.lams, des.rho)],
        inplist=[], outlist=["plant.x1", "plant.x4", "ctrl.u"], outputs=["x1", "x4", "u"],
        name="cascade",
    )


PAPER_SYSTEMS = {
    "example1": (example1_system, [0.2, 0.0], 6.0),
    "pendulum": (pendulum_system, [0.3, 0.0, 0.0], 4.0),
    "cascade": (cascade_system, [0.5, -0.2, -0.3, 0.1, 0.0], 6.0),
}


@pytest.mark.parametrize("name", list(PAPER_SYSTEMS))
def test_sample_k_matches_input_output_response(name):
    """Sample k of the ensemble equals python-control's run with that sample's params."""
    build, x0, t_end = PAPER_SYSTEMS[name]
    sys = build()
    uset = rp.uncertainty.uncertain_parameters(sys)
    samples = uset.sample(40, rng=3)
    t = np.linspace(0.0, t_end, 301)
    resp = simulate(sys, t, samples=samples, initial_state=x0, rtol=1e-9, atol=1e-11)
    assert resp.outputs.shape == (sys.noutputs, 40, t.size)
    assert resp.states.shape == (sys.nstates, 40, t.size)
    assert resp.output_labels == sys.output_labels and resp.state_labels == sys.state_labels
    scale = np.abs(resp.states).max(axis=(1, 2))[:, None] + 1e-3
    for k in (0, 17):
        ref = reference_run(sys, t, x0, resp.sample_params(k))
        err = np.abs(resp.states[:, k] - ref.states) / scale
        assert err.max() < 2e-6, f"{name} sample {k}: relative state error {err.max():.3g}"
        one = resp.response(k)
        assert isinstance(one, ct.TimeResponseData)
        np.testing.assert_allclose(one.outputs, ref.outputs, atol=2e-4 * np.abs(ref.outputs).max())


def test_each_block_output_evaluated_once_per_call():
    """One right-hand-side call evaluates each output and update function exactly once."""
    sys = example1_system()
    calls = {}
    for sub in sys.syslist:
        for attr in ("updfcn", "outfcn"):
            fn = getattr(sub, attr)

            def counted(t, x, u, p, fn=fn, key=(sub.name, attr)):
                calls[key] = calls.get(key, 0) + 1
                return fn(t, x, u, p)

            setattr(sub, attr, counted)
    # the wrapper reads u, so declare what the plant's own output function shows
    sys.syslist[0].direct_feedthrough = False
    for sub in sys.syslist:  # counted calls: the numpy plan's, never a fused kernel's
        sub.traceable = False
    eng = StackedSystem(sys).bind({"plant.a": np.linspace(0.3, 0.7, 5)}, 5)
    calls.clear()
    eng.derivatives(0.1, np.full((2, 5), 0.1))
    assert calls[("plant", "updfcn")] == 1 and calls[("ref", "outfcn")] == 1
    assert calls.get(("plant", "outfcn"), 0) == 1
    # the controller computes output and update together, once (output_and_update)
    assert calls.get(("ctrl", "outfcn"), 0) == calls.get(("ctrl", "updfcn"), 0) == 0


def test_output_and_update_equals_the_two_python_control_functions():
    """The engine's joint evaluation of a PI block equals python-control's outfcn and updfcn."""
    g = example2.GAINS
    ctrl = rp.controllers.sliding_pi(g, 1.0, rp.controllers.example_rho_l, form="example",
                                     reference=True)
    rng = np.random.default_rng(3)
    u = rng.normal(size=(5, 40))
    x = rng.normal(size=(1, 40))
    p = dict(ctrl.params) | {"ctrl.kp": rng.uniform(1, 5, 40)}
    y, dx = ctrl.info.output_and_update(0.3, x, u, p)
    np.testing.assert_allclose(y, ctrl.outfcn(0.3, x, u, p), rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(dx, ctrl.updfcn(0.3, x, u, p), rtol=1e-15, atol=1e-15)


def test_evaluation_order_and_feedthrough():
    """Stateless reference and state-output plant come first; the controller after them."""
    eng = StackedSystem(example1_system())
    feed = {b.name: b.feedthrough for b in eng.leaves}
    assert feed == {"plant": False, "ctrl": True, "ref": False}
    assert eng.order[-1].name == "ctrl"


def test_feedthrough_inspection_is_conservative():
    """Only a Python function that never touches u is taken as free of feedthrough."""
    import functools

    from robustpi.ensemble._feedthrough import reads_input

    assert not reads_input(lambda t, x, u, p: x[0:1])
    assert not reads_input(None)
    assert reads_input(lambda t, x, u, p: x[0] + u[0])
    assert reads_input(lambda t, x, u, p: (lambda: u)())  # captured by a closure
    assert reads_input(lambda t, x, u, p: locals()["u"])
    assert reads_input(functools.partial(lambda t, x, u, p: x, p=None))
    assert reads_input(np.add)


def test_block_inverse_and_engine_jacobian():
    """The batched block inverse inverts each block; the engine's finite-difference Jacobian
    is block diagonal and agrees with scipy's num_jac on the same stacked system."""
    from scipy.integrate._ivp.common import num_jac

    from robustpi.ensemble._block import block_inverse

    rng = np.random.default_rng(0)
    blocks = rng.normal(size=(5, 3, 3)) + 3 * np.eye(3)
    A = scipy.sparse.block_diag(list(blocks), format="csc")
    np.testing.assert_allclose(block_inverse(A, 5, 3), np.linalg.inv(blocks), rtol=1e-12)
    with pytest.raises(ValueError, match="block diagonal"):
        block_inverse(A + scipy.sparse.eye(15, k=3), 5, 3)
    eng = StackedSystem(example1_system()).bind({"plant.a": np.linspace(0.3, 0.7, 4)}, 4)
    z = np.tile([0.21, 0.3], 4) + 1e-3 * np.arange(8)
    J = eng.jacobian(1.0, z).toarray()
    f = lambda t, Z: np.stack([eng.flat_rhs(t, Z[:, i]) for i in range(Z.shape[1])], 1)  # noqa: E731
    J_ref, _ = num_jac(f, 1.0, z, eng.flat_rhs(1.0, z), 1e-9, None)
    np.testing.assert_allclose(J, J_ref, rtol=1e-4, atol=1e-4 * np.abs(J_ref).max())
    assert np.all(J[eng.jac_sparsity().toarray() == 0] == 0)


def test_algebraic_loop_raises():
    """Two static blocks with feedthrough feeding each other form an algebraic loop."""
    a = ct.nlsys(None, lambda t, x, u, p: 0.5 * u, inputs=["u"], outputs=["y"], name="a")
    b = ct.nlsys(None, lambda t, x, u, p: u + 1.0, inputs=["y"], outputs=["u"], name="b")
    integ = ct.nlsys(lambda t, x, u, p: -x + u, None, inputs=["y"], outputs=["w"],
                     states=["w"], name="i")
    sys = ct.interconnect([a, b, integ], inplist=[], outlist=["i.w"], outputs=["w"],
                          connections=[["a.u", "b.u"], ["b.y", "a.y"], ["i.y", "a.y"]])
    with pytest.raises(ValueError, match="algebraic loop.*a, b|algebraic loop.*b, a"):
        StackedSystem(sys)


def test_linear_block_params_precedence_and_external_input():
    """StateSpace blocks, interconnection params overriding block params, and a time-varying
    external input are all reproduced as python-control does."""
    plant = ct.ss([[0, 1], [-2, -0.5]], [[0], [1]], [[1, 0]], [[0]], inputs=["u"],
                  outputs=["y"], states=["p1", "p2"], name="plant")
    ctrl = rp.controllers.robust_pi(EX1_GAINS)
    sumblk = ct.summing_junction(["yp", "d"], "y", name="sum")
    sys = ct.interconnect(
        [plant, ctrl, sumblk], inplist=["sum.d"], inputs=["d"], outlist=["plant.y", "ctrl.u"],
        outputs=["y", "u"], connections=[["sum.yp", "plant.y"], ["ctrl.y", "sum.y"],
                                         ["plant.u", "ctrl.u"]],
        params={"ctrl.kp": 2.0}, name="lin",
    )
    t = np.linspace(0, 3, 121)
    d = 0.1 * np.sin(3 * t)
    samples = {"ctrl.kd": np.array([0.5, 1.0, 2.0])}
    x0 = np.array([[0.3, -0.1, 0.2], [0.0, 0.0, 0.1], [0.0, 0.0, 0.0]])
    resp = simulate(sys, t, samples=samples, initial_state=x0, inputs=d, rtol=1e-9, atol=1e-11)
    for k in (0, 2):
        ref = reference_run(sys, t, x0[:, k], {"ctrl.kd": samples["ctrl.kd"][k]}, inputs=d)
        np.testing.assert_allclose(resp.states[:, k], ref.states, atol=2e-6)
        np.testing.assert_allclose(resp.outputs[0, k], ref.outputs[0], atol=2e-6)


def test_nested_interconnection_matches_python_control():
    """A loop nested in an outer interconnection, with params at both levels and an inner
    output that is a subsystem input (a pure gain path), is reproduced exactly."""
    plant = rp.plants.first_order(lambda y, t, p: p["a"] * np.sin(t / 4) + np.sin(y),
                                  params={"a": 0.5})
    ctrl = rp.controllers.robust_pi(EX1_GAINS, reference=True)
    loop = ct.interconnect([plant, ctrl], inplist=["ctrl.r", "ctrl.dr"], inputs=["r", "dr"],
                           outlist=["plant.y", "ctrl.r"], outputs=["y", "r_seen"],
                           params={"ctrl.kd": 1.5}, name="loop")
    ref = rp.reference.sinusoid(1.0, 0.5)
    err = ct.summing_junction(["y", "-rs"], "e", name="err")
    sys = ct.interconnect(
        [loop, ref, err], inplist=[], outlist=["err.e", "loop.y"], outputs=["e", "y"],
        connections=[["loop.r", "ref.r"], ["loop.dr", "ref.dr"], ["err.y", "loop.y"],
                     ["err.rs", "loop.r_seen"]],
        params={"ctrl.kp": 2.5}, name="outer",
    )
    eng = StackedSystem(sys)
    assert [b.name for b in eng.leaves] == ["loop.plant", "loop.ctrl", "ref", "err"]
    t = np.linspace(0, 3, 61)
    samples = {"plant.a": np.array([0.3, 0.7])}
    resp = simulate(sys, t, samples=samples, initial_state=[0.2, 0.0], rtol=1e-9, atol=1e-11)
    for k in range(2):
        ref_run = reference_run(sys, t, [0.2, 0.0], {"plant.a": samples["plant.a"][k]})
        np.testing.assert_allclose(resp.states[:, k], ref_run.states, atol=1e-6)
        np.testing.assert_allclose(resp.outputs[:, k], ref_run.outputs, atol=1e-6)


def _oscillators(n_easy: int, w_out: float):
    """Harmonic oscillators x'' = -w^2 x: many slow (easy) ones and one fast outlier."""

    def upd(t, x, u, p):
        return rp._params.stack(x[1], -p["osc.w"] ** 2 * x[0])

    sys = ct.nlsys(upd, None, states=["q", "v"], outputs=["q", "v"], inputs=0,
                   params={"osc.w": 1.0}, name="osc")
    w = np.full(n_easy + 1, 0.2)
    w[n_easy // 2] = w_out
    return sys, {"osc.w": w}, n_easy // 2


@pytest.mark.parametrize("method", ["BDF", "Radau", "LSODA", "RK45"])
def test_outlier_is_not_hidden_by_stacked_error_control(method):
    """One fast oscillator among 400 slow ones is resolved as well as when integrated alone;
    scipy's stacked RMS norm would let its error grow about sqrt(N) times."""
    sys, samples, k = _oscillators(400, 6.0)
    t = np.linspace(0, 8, 81)
    tol = {"rtol": 1e-5, "atol": 1e-8}
    exact = np.cos(6.0 * t)
    alone = simulate(sys, t, samples={"osc.w": samples["osc.w"][k:k + 1]}, initial_state=[1.0, 0.0],
                     method=method, **tol)
    err_alone = np.abs(alone.states[0, 0] - exact).max()
    ens = simulate(sys, t, samples=samples, initial_state=[1.0, 0.0], method=method, **tol)
    err_ens = np.abs(ens.states[0, k] - exact).max()
    assert err_ens <= 1.5 * err_alone, (err_ens, err_alone)
    if method in ("BDF", "RK45"):  # the failure mode this guards against is real
        stacked = simulate(sys, t, samples=samples, initial_state=[1.0, 0.0], method=method,
                           error_norm="stacked", **tol)
        err_stacked = np.abs(stacked.states[0, k] - exact).max()
        assert err_stacked > 2 * err_alone, (err_stacked, err_alone)


def test_failed_sample_is_named():
    """Finite-time blow-up of one sample (dy/dt = a*y^2) raises with that sample and its a."""
    plant = rp.plants.first_order(lambda y, t, p: p["a"] * y**2, params={"a": 0.0})
    sys = ct.interconnect([plant], inplist=["plant.u"], inputs=["u"], outlist=["plant.y"],
                          outputs=["y"], name="blowup")
    a = np.full(30, 0.01)
    a[11] = 2.0  # y = 1/(1 - 2t) blows up at t = 0.5
    with pytest.raises(EnsembleSimulationError) as info:
        simulate(sys, np.linspace(0, 1, 11), samples={"plant.a": a}, initial_state=[1.0])
    assert info.value.samples == [11]
    assert info.value.params == [{"plant.a": 2.0}]
    assert "11" in str(info.value) and info.value.time <= 0.5 + 1e-9


def test_chunks_and_executors_equal_serial_run():
    """Chunked runs equal the serial chunked run exactly, on threads and processes, and the
    unchunked run within tolerance; keep='metrics' and decimation keep what they say."""
    sys = example1_system()
    samples = rp.uncertainty.uncertain_parameters(sys).sample(24, rng=5)
    t = np.linspace(0, 4, 201)
    opts = {"initial_state": [0.2, 0.0], "rtol": 1e-7, "atol": 1e-10}
    full = simulate(sys, t, samples=samples, **opts)
    serial = simulate(sys, t, samples=samples, chunk_size=7, **opts)
    with ThreadPoolExecutor(2) as pool:
        threaded = simulate(sys, t, samples=samples, chunk_size=7, executor=pool, **opts)
    np.testing.assert_array_equal(threaded.states, serial.states)
    np.testing.assert_array_equal(threaded.outputs, serial.outputs)
    np.testing.assert_allclose(serial.states, full.states, atol=1e-5)
    peak = lambda r: {"peak": np.abs(r.signal("e")).max(axis=1)}  # noqa: E731
    met = simulate(sys, t, samples=samples, chunk_size=10, keep="metrics", metrics=peak, **opts)
    assert not met.kept_traces and met.outputs.shape[-1] == 0 and len(met) == 24
    np.testing.assert_allclose(met.metrics["peak"], np.abs(full.signal("e")).max(axis=1),
                               rtol=1e-4)
    dec = simulate(sys, t, samples=samples, keep=5, **opts)
    np.testing.assert_array_equal(dec.time, t[::5])
    np.testing.assert_array_equal(dec.states, full.states[:, :, ::5])


def test_process_pool_equals_serial():
    """A ProcessPoolExecutor (chunks shipped with cloudpickle) gives the serial result."""
    pytest.importorskip("cloudpickle")
    from concurrent.futures import ProcessPoolExecutor

    sys = example1_system()
    samples = rp.uncertainty.uncertain_parameters(sys).sample(8, rng=2)
    t = np.linspace(0, 2, 51)
    serial = simulate(sys, t, samples=samples, initial_state=[0.2, 0.0], chunk_size=4)
    with ProcessPoolExecutor(2) as pool:
        par = simulate(sys, t, samples=samples, initial_state=[0.2, 0.0], chunk_size=4,
                       executor=pool)
    np.testing.assert_array_equal(par.states, serial.states)


def test_rk4_matches_adaptive():
    """The fixed-step RK4 agrees with BDF on a smooth loop at a step well inside stability."""
    sys = example1_system()
    samples = {"plant.a": np.array([0.3, 0.7])}
    t = np.linspace(0, 3, 31)
    a = simulate(sys, t, samples=samples, initial_state=[0.2, 0.0], rtol=1e-9, atol=1e-11)
    b = simulate(sys, t, samples=samples, initial_state=[0.2, 0.0], method="RK4", step=2e-3)
    np.testing.assert_allclose(b.states, a.states, atol=1e-6)
    with pytest.raises(ValueError, match="step"):
        simulate(sys, t, samples=samples, initial_state=[0.2, 0.0], method="RK4")


@settings(max_examples=5, deadline=None)
@given(x0=st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3),
       z0=st.floats(-1.0, 1.0), kp=st.floats(2.0, 6.0))
def test_per_sample_initial_states_and_random_gains(x0, z0, kp):
    """Per-sample initial states and a sampled gain reproduce python-control sample by sample."""
    sys = example1_system()
    t = np.linspace(0, 1.5, 31)
    X0 = np.array([x0, [z0, 0.0, -z0]])
    samples = {"ctrl.kp": np.array([kp, 3.0, 4.0])}
    resp = simulate(sys, t, samples=samples, initial_state=X0, rtol=1e-9, atol=1e-11)
    k = 0
    ref = reference_run(sys, t, X0[:, k], {"ctrl.kp": kp})
    np.testing.assert_allclose(resp.states[:, k], ref.states, atol=1e-5)


def test_bad_arguments_raise_named_errors():
    sys = example1_system()
    t = np.linspace(0, 1, 11)
    with pytest.raises(ValueError, match="plant.b"):
        simulate(sys, t, samples={"plant.b": [1.0, 2.0]}, initial_state=[0.2, 0])
    with pytest.raises(ValueError, match="initial_state"):
        simulate(sys, t, samples={"plant.a": [1.0, 2.0]}, initial_state=[0.2, 0, 0])
    with pytest.raises(ValueError, match="initial_state"):
        simulate(sys, t, samples={"plant.a": [1.0, 2.0]}, initial_state=np.zeros((2, 3)))
    with pytest.raises(ValueError, match="plant.a"):
        simulate(sys, t, samples={"plant.a": [1.0, np.nan]}, initial_state=[0.2, 0])
    with pytest.raises(ValueError, match="timepts"):
        simulate(sys, t[::-1], samples={"plant.a": [1.0]}, initial_state=[0.2, 0])
    with pytest.raises(ValueError, match="keep"):
        simulate(sys, t, samples={"plant.a": [1.0]}, initial_state=[0.2, 0], keep="metrics")
    with pytest.raises(TypeError, match="discrete"):
        StackedSystem(ct.ss([[0.5]], [[1]], [[1]], [[0]], dt=0.1))


def test_plot_band_and_response():
    sys = example1_system()
    # six traces: python-control's multi-trace plot draws one column of axes per trace
    samples = rp.uncertainty.uncertain_parameters(sys).sample(6, rng=1)
    t = np.linspace(0, 3, 61)
    resp = simulate(sys, t, samples=samples, initial_state=[0.2, 0.0])
    cplt = resp.plot_band(["e", "u"], band="envelope", traces=3, highlight=4)
    axes = cplt.axes[:, 0]
    assert len(axes) == 2 and axes[0].get_ylabel() == "e"
    assert axes[-1].get_xlabel() == "time [s]"
    band = axes[0].collections[0].get_paths()[0].vertices[:, 1]
    e = resp.signal("e")
    assert band.max() == pytest.approx(e.max()) and band.min() == pytest.approx(e.min())
    cplt2 = resp.plot_band("y", band="quantile", quantiles=(0.1, 0.9))
    # python-control's own plot of every trace, and its multi-trace layout
    cplt3 = resp.plot()
    assert isinstance(cplt3, ct.ControlPlot) and resp.ntraces == 6
    assert ct.time_response_plot(resp).figure is not None
    for c in (cplt, cplt2, cplt3):
        plt.close(c.figure)
    one = resp.response(4)
    assert one.params["plant.a"] == samples["plant.a"][4]
    with pytest.raises(IndexError):
        resp.response(6)


def test_per_sample_norm_rejects_non_finite_errors():
    """A NaN error would pass scipy's `error_norm > 1` test; the tracker reports inf instead."""
    from robustpi.ensemble._norm import NormTracker

    tracker = NormTracker(nsamples=3, nstates=2)
    assert tracker(np.array([0.1, 0.2, 0.0, 0.0, 0.3, 0.1])) == pytest.approx(
        np.sqrt((0.3**2 + 0.1**2) / 2))
    err = np.array([0.1, 0.2, np.nan, 0.0, 0.3, 0.1])
    assert tracker(err) == np.inf
    assert tracker.worst() == 1


# --- the plan, its generated functions and its interpreter ----------------------------------

@pytest.fixture(scope="module")
def shipped():
    from shipped_loops import shipped_loops

    return shipped_loops()


def _compare(a, b, where):
    if isinstance(a, tuple):
        assert isinstance(b, tuple) and len(a) == len(b), where
        for x, y in zip(a, b, strict=True):
            _compare(x, y, where)
    else:
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=where)


def test_generated_functions_equal_the_plan_interpreter_on_every_shipped_loop(shipped):
    """Every variant, both layouts, the paper's loops, the comparison's and the CLI's kinds:
    bit-identical to the plain step-by-step evaluation of the same plan."""
    from robustpi.ensemble import _plan

    assert len(shipped) > 30 and any(StackedSystem(s).hybrid for s, _ in shipped.values())
    rng = np.random.default_rng(7)
    for name, (sys, x0) in shipped.items():
        base = StackedSystem(sys)
        for N in (1, 3):
            X = x0[:, None] * (1 + 0.3 * rng.standard_normal((x0.size, N)))
            X = X[:, 0] if N == 1 else X
            e = rng.uniform(-1, 1, (base.ninputs, 1)) if base.ninputs else None
            t = float(rng.uniform(0.0, 5.0))
            gen, ref = base.bind({}, N), base.bind({}, N)
            kinds = [k for k in _plan.KINDS if k != "sample" or base.hybrid]
            if base.hybrid:  # the instant first: the held outputs the others read
                kinds.remove("sample")
                kinds.insert(0, "sample")
            for kind in kinds:
                where = f"{name}, {kind}, N = {N}"
                plan = gen.plan(kind, X.ndim)
                if kind == "sample":
                    Xg, Xr = X.copy(), X.copy()
                    _compare(gen.function(kind, X.ndim)(t, X, e, 0, Xg),
                             _plan.interpret(plan, ref, t, X, e, 0, Xr), where)
                    _compare(Xg, Xr, where)
                    assert sorted(gen._held) == sorted(ref._held)
                    for i in gen._held:
                        _compare(gen._held[i], ref._held[i], where)
                    continue
                _compare(gen.function(kind, X.ndim)(t, X, e, None),
                         _plan.interpret(plan, ref, t, X, e, None), where)
                if kind in ("rhs", "derivatives"):  # into a caller's buffer
                    og, orf = np.full(X.shape, np.nan), np.full(X.shape, np.nan)
                    gen.function(kind, X.ndim)(t, X, e, og)
                    _plan.interpret(plan, ref, t, X, e, orf)
                    _compare(og, orf, where)


def test_the_plan_of_a_loop_names_its_order_gathers_and_variants():

    eng = StackedSystem(rp.interconnect(
        [rp.plants.first_order(lambda y, t, p: 0 * y),
         rp.digital.discretize(rp.controllers.robust_pi(EX1_GAINS), 0.01)],
        inplist=[], outlist=["plant.y", "ctrl.u"])).bind({}, 2)
    names = {b.index: b.name for b in eng.leaves}
    rhs = eng.plan("rhs")
    assert [(names[o.block], o.mode, o.gather and o.gather.kind) for o in rhs.outputs] == [
        ("plant", "call", "zeros"), ("ctrl", "held", None)]  # the plant's y does not read u
    assert [(names[u.block], u.mode, u.gather.kind) for u in rhs.updates] == [
        ("plant", "call", "own")]  # the plant reads the controller's own held output
    assert rhs.zero_rows == ((1, 2),)  # the discrete state's rows have dX = 0
    sample = eng.plan("sample")
    assert [(names[o.block], o.mode) for o in sample.outputs] == [("plant", "call"),
                                                                  ("ctrl", "call")]
    assert [(names[u.block], u.every, u.hold) for u in sample.updates] == [("ctrl", 1, True)]
    assert eng.plan("derivatives").kind == "derivatives"
    with pytest.raises(ValueError, match="kind"):
        eng.plan("outputs")


def test_an_exception_inside_a_block_shows_the_generated_line():
    """The generated source is in linecache: tracebacks (and pdb) show its lines."""
    import traceback

    def failing(t, x, u, p):
        raise ZeroDivisionError("inside the block")

    plant = ct.nlsys(lambda t, x, u, p: -x + u[0:1], failing, inputs=["u"], outputs=["y"],
                     states=["y"], name="plant")
    plant.direct_feedthrough = False
    loop = ct.interconnect([plant, rp.controllers.robust_pi(EX1_GAINS)], inplist=[],
                           outlist=["plant.y"])
    for samples in (None, {"ctrl.kp": [2.0, 3.0]}):
        with pytest.raises(ZeroDivisionError) as err:
            rp.simulate(loop, [0.0, 1.0], initial_state=[0.2, 0.0], samples=samples)
        frames = [f for f in traceback.extract_tb(err.value.__traceback__)
                  if f.filename.startswith("<robustpi")]
        assert frames, traceback.format_exception(err.value)
        assert frames[-1].line.startswith("r = _f0(t, X[0:1], u0, _p0)"), frames[-1].line
        assert "r = _f0(t, X[0:1], u0, _p0)" in "".join(traceback.format_exception(err.value))
