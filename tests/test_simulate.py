"""The one front door, robustpi.simulate: python-control's conventions, checks, budgets."""

from __future__ import annotations

import control as ct
import loops
import numpy as np
import pytest

import robustpi as rp
from robustpi.ensemble import EnsembleResponse, EnsembleSimulationError
from robustpi.paper import example1

G = example1.GAINS
TIGHT = {"rtol": 1e-10, "atol": 1e-12}


def first_order_loop(with_input: bool = False) -> ct.InterconnectedSystem:
    """Plant (1) with rho = a*sin(t) + 0.3*sin(y), robust PI (13); optionally an input d."""
    if with_input:
        plant = ct.nlsys(
            lambda t, x, u, p: np.array([u[0] + u[1] + p["plant.a"] * np.sin(t)]).reshape(
                x.shape),
            lambda t, x, u, p: x, inputs=["u", "d"], outputs=["y"], states=["y"],
            params={"plant.a": 0.5}, name="plant")
        return ct.interconnect([plant, rp.controllers.robust_pi(G)], inplist=["plant.d"],
                               inputs=["d"], outlist=["plant.y", "ctrl.u"],
                               outputs=["y", "u"])
    return loops.first_order_loop()


def test_python_control_argument_order_and_aliases():
    sys = first_order_loop(with_input=True)
    t = np.linspace(0, 0.5, 51)  # python-control's reference is slow: a short horizon
    d = 0.2 * np.cos(3 * t)
    ref = ct.input_output_response(sys, t, d, [0.3, 0.0], solve_ivp_method="LSODA",
                                   solve_ivp_kwargs=TIGHT)
    for resp in (rp.simulate(sys, t, d, [0.3, 0.0], **TIGHT),
                 rp.simulate(sys, t, U=d, X0=[0.3, 0.0], **TIGHT)):
        assert isinstance(resp, ct.TimeResponseData) and not isinstance(resp, EnsembleResponse)
        np.testing.assert_allclose(resp.states, ref.states, atol=1e-7)
        np.testing.assert_allclose(resp.outputs, ref.outputs, atol=1e-7)
        assert resp.input_labels == ["d"] and resp.output_labels == ["y", "u"]
    with pytest.raises(ValueError, match="alias"):
        rp.simulate(sys, t, d, [0.3, 0.0], X0=[0.1, 0.0])


@pytest.mark.parametrize("x0, inputs, match", [
    ([0.2], 0.0, "initial_state"),           # too short: python-control pads with a warning
    ([0.2, 0.0, 0.0], 0.0, "initial_state"),
    ([0.2, 0.0], np.zeros(7), "inputs"),
    ([0.2, 0.0], np.zeros((2, 201)), "inputs"),
    ([np.nan, 0.0], 0.0, "initial_state"),
    ("0.2", 0.0, "initial_state"),
    ([0.2 + 1j, 0.0], 0.0, "initial_state"),
])
def test_wrong_shapes_and_values_raise_naming_the_argument(x0, inputs, match):
    sys = first_order_loop(with_input=True)
    with pytest.raises(ValueError, match=match):
        rp.simulate(sys, np.linspace(0, 2, 201), inputs, x0)


def test_timepts_checked():
    sys = first_order_loop()
    for bad in ([0.0], [0, 1, 1, 2], [0, np.inf], [[0, 1], [2, 3]], [2.0, 1.0]):
        with pytest.raises(ValueError, match="timepts"):
            rp.simulate(sys, bad, initial_state=[0.2, 0.0])


def test_ensemble_is_a_multi_trace_time_response():
    sys = first_order_loop()
    t = np.linspace(0, 2, 101)
    ens = rp.simulate(sys, t, initial_state=[0.2, 0.0], samples={"plant.a": [0.2, 0.5, 0.9]},
                      **TIGHT)
    assert isinstance(ens, ct.TimeResponseData) and ens.ntraces == 3
    assert ens.outputs.shape == (2, 3, 101) and ens.states.shape == (2, 3, 101)
    assert ens.trace_labels == ["plant.a=0.2", "plant.a=0.5", "plant.a=0.9"]
    for k, a in enumerate((0.2, 0.5, 0.9)):
        one = rp.simulate(sys, t, initial_state=[0.2, 0.0], params={"plant.a": a}, **TIGHT)
        np.testing.assert_allclose(ens.outputs[:, k], one.outputs, atol=1e-7)
        np.testing.assert_allclose(ens.response(k).outputs, one.outputs, atol=1e-7)
    cplt = ct.time_response_plot(ens)
    assert isinstance(cplt, ct.ControlPlot) and cplt.axes[-1, 0].get_xlabel().startswith("Time")
    assert isinstance(ens.plot(), ct.ControlPlot)
    both = ct.combine_time_responses([ens.response(0), ens.response(2)])
    assert both.ntraces == 2
    import matplotlib.pyplot as plt

    plt.close("all")


def test_parameter_domains_are_checked_for_overrides_and_samples():
    sys = first_order_loop()
    t = np.linspace(0, 1, 11)
    cases = [("ctrl.kp", -1.0, "positive"), ("ctrl.kp", 0.0, "positive"),
             ("ctrl.kd", -1.0, "positive"), ("ctrl.L", -50.0, "positive"),
             ("ctrl.M1", -3.0, "positive"), ("ctrl.M2", 0.0, "positive"),
             ("ctrl.kappa", -0.5, "positive"), ("ctrl.beta1", -1.0, "nonnegative"),
             ("ctrl.kp", "3", "real number"), ("ctrl.kp", True, "real number"),
             ("ctrl.kp", np.bool_(True), "real number"), ("ctrl.kp", 3 + 0j, "real number"),
             ("ctrl.kp", None, "real number"), ("ctrl.kp", np.nan, "finite"),
             ("plant.a", np.inf, "finite"), ("plant.a", "x", "real number")]
    for key, value, match in cases:
        with pytest.raises(ValueError, match=match) as err:
            rp.simulate(sys, t, initial_state=[0.2, 0.0], params={key: value})
        assert key in str(err.value)
    with pytest.raises(ValueError, match=r"ctrl.kp.*positive.*sample 0"):
        rp.simulate(sys, t, initial_state=[0.2, 0.0], samples={"ctrl.kp": [-1.0, 3.0]})
    for bad in ({"kp": 100.0}, {"ctrl.foo": 1.0}):
        with pytest.raises(ValueError, match="not a parameter"):
            rp.simulate(sys, t, initial_state=[0.2, 0.0], params=bad)
        with pytest.raises(ValueError, match="not a parameter"):
            rp.simulate(sys, t, initial_state=[0.2, 0.0], params=bad, method="RK4", step=1e-2)
    with pytest.raises(ValueError, match="both"):
        rp.simulate(sys, t, initial_state=[0.2, 0.0], params={"plant.a": 1.0},
                    samples={"plant.a": [1.0]})


def test_joint_constraint_non_hurwitz_lambda_refused():
    g = rp.RobustPIGains(2, 0.4, 50, 2, 1.2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    ctrl = rp.controllers.cascade_pi(g, [0.84, 1.91, 1.61], (1.0, 0.1))
    loop = ct.interconnect([rp.plants.cascade4(), ctrl], inplist=[],
                           outlist=["plant.x1", "ctrl.u"])
    with pytest.raises(ValueError, match="Hurwitz"):
        rp.simulate(loop, np.linspace(0, 1, 11), initial_state=0.1,
                    samples={"ctrl.lam1": [0.84, 10.0]})


def test_a_block_that_does_not_broadcast_is_refused_with_an_explanation():
    def upd(t, x, u, p):
        return np.array([-x[0, 0] + u[0, 0]]) if np.ndim(x) == 2 else -x + u  # (1,) for (1, N)

    bad = ct.nlsys(upd, lambda t, x, u, p: x, inputs=["u"], outputs=["y"], states=["y"],
                   params={"plant.a": 1.0}, name="plant")
    loop = ct.interconnect([bad, rp.controllers.robust_pi(G)], inplist=[],
                           outlist=["plant.y"])
    with pytest.raises(ValueError, match="broadcast over a trailing sample axis"):
        rp.simulate(loop, np.linspace(0, 1, 11), initial_state=[0.2, 0.0],
                    samples={"plant.a": [1.0, 2.0]})


def test_budgets_refuse_runs_before_they_start_and_stop_runaway_ones():
    sys = first_order_loop()
    t = np.linspace(0, 1e3, 11)
    with pytest.raises(ValueError, match="max_evaluations"):
        rp.simulate(sys, t, initial_state=[0.2, 0.0], method="RK4", step=1e-9)
    with pytest.raises(ValueError, match="max_memory"):
        rp.simulate(sys, np.linspace(0, 1, 10001), initial_state=[0.2, 0.0],
                    samples={"plant.a": np.full(100, 0.5)}, max_memory=1e6)
    with pytest.raises(EnsembleSimulationError, match="budget"):
        rp.simulate(sys, t, initial_state=[0.2, 0.0], max_evaluations=500)


def test_outputs_over_all_times_fall_back_for_blocks_that_branch_on_time():
    """A reference that branches on t cannot take an array t; outputs are still right."""
    def step_ref(t, x, u, p):
        return np.array([1.0 if t >= 0.5 else 0.0])

    ref = ct.nlsys(None, step_ref, inputs=0, outputs=["r"], name="ref")
    plant = rp.plants.first_order(lambda y, t, p: 0 * y)
    ctrl = rp.controllers.robust_pi(G, reference=False)
    loop = ct.interconnect([ref, plant, ctrl], inplist=[], outlist=["ref.r", "plant.y"],
                           outputs=["r", "y"])
    resp = rp.simulate(loop, np.linspace(0, 1, 11), initial_state=[0.2, 0.0])
    np.testing.assert_array_equal(resp.outputs[0], (np.linspace(0, 1, 11) >= 0.5) * 1.0)


def test_sampled_data_loop_matches_python_control_discrete_semantics():
    """A discrete PI against a continuous integrator plant equals the exact ZOH recursion."""
    Ts, kp, ki = 0.05, 2.0, 4.0
    ctrl = ct.nlsys(lambda t, x, u, p: x - Ts * p["ctrl.ki"] * u[0:1],
                    lambda t, x, u, p: -p["ctrl.kp"] * u[0:1] + x[0:1],
                    inputs=["y"], outputs=["u"], states=["z"], name="ctrl", dt=Ts,
                    params={"ctrl.kp": kp, "ctrl.ki": ki})
    plant = rp.plants.first_order(lambda y, t, p: 0 * y)
    loop = rp.interconnect([plant, ctrl], inplist=[], outlist=["plant.y", "ctrl.u"])
    n = 40
    t = Ts * np.arange(n + 1)
    resp = rp.simulate(loop, t, initial_state=[1.0, 0.0])
    y, z = 1.0, 0.0
    ys = []
    for _ in range(n + 1):
        ys.append(y)
        u = -kp * y + z
        z, y = z - Ts * ki * y, y + Ts * u  # the plant is an integrator: exact under ZOH
    np.testing.assert_allclose(resp.outputs[0], ys, rtol=1e-12, atol=1e-14)
    # an ensemble of sampled-data loops shares the instants; each sample equals its single run
    ens = rp.simulate(loop, t, initial_state=[1.0, 0.0], samples={"ctrl.kp": [1.0, 2.0, 3.0]})
    for k, g in enumerate((1.0, 2.0, 3.0)):
        one = rp.simulate(loop, t, initial_state=[1.0, 0.0], params={"ctrl.kp": g})
        np.testing.assert_allclose(ens.outputs[:, k], one.outputs, rtol=1e-12, atol=1e-14)
    # python-control refuses to integrate the mixed loop itself
    with pytest.raises(TypeError, match="robustpi.simulate"):
        ct.input_output_response(loop, t, 0, [1.0, 0.0])


def test_discrete_block_alone_equals_input_output_response():
    Ts = 0.1
    blk = ct.nlsys(lambda t, x, u, p: 0.5 * x + u, lambda t, x, u, p: x + 2 * u,
                   inputs=["u"], outputs=["y"], states=["x"], name="blk", dt=Ts)
    t = Ts * np.arange(12)
    u = np.sin(t)
    ref = ct.input_output_response(blk, t, u, [1.0])
    resp = rp.simulate(blk, t, u, [1.0])
    np.testing.assert_allclose(resp.outputs, ref.outputs, rtol=1e-14)
    np.testing.assert_allclose(resp.states, ref.states, rtol=1e-14)


def test_finite_escape_raises():
    plant = rp.plants.first_order(lambda y, t, p: y * y + 0 * t)
    # LSODA's steps shrink to about 5e-14 near the escape at t = 0.5: the divergence bound,
    # not the step floor (1e-15 of the span), stops it
    with pytest.raises(EnsembleSimulationError, match="diverged|non-finite"):
        rp.simulate(plant, np.linspace(0, 2, 21), initial_state=[2.0])
    with pytest.raises(EnsembleSimulationError, match="diverged|non-finite"):
        rp.simulate(plant, np.linspace(0, 2, 21), initial_state=[2.0], method="RK45")
    with pytest.raises(EnsembleSimulationError, match="diverged|non-finite"):
        rp.simulate(plant, np.linspace(0, 2, 21), initial_state=[2.0], method="RK4", step=1e-3)


def test_readme_quick_start_script_runs_and_saves_its_figure(tmp_path):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).parents[1] / "examples" / "quick_start.py"
    spec = importlib.util.spec_from_file_location("quick_start", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    png = mod.main(tmp_path)
    assert png.exists() and png.stat().st_size > 10_000


# --- budgets that bound time ---------------------------------------------------------------

def counting_loop(rho=None):
    """first_order_loop with a plant that records the samples of every call it gets."""
    calls: list[int] = []
    rho = rho or (lambda y, t, p: 0.5 * np.sin(t) + 0 * y)

    def upd(t, x, u, p):
        calls.append(1 if np.ndim(x) == 1 else x.shape[-1])
        return (rho(x[0], t, p) + u[0])[None] if np.ndim(x) == 2 else \
            np.array([rho(x[0], t, p) + u[0]])

    plant = ct.nlsys(upd, lambda t, x, u, p: x, inputs=["u"], outputs=["y"], states=["y"],
                     name="plant")
    plant.traceable = False  # its calls are counted: never a tape (which calls no block)
    loop = ct.interconnect([plant, rp.controllers.robust_pi(G)], inplist=[],
                           outlist=["plant.y", "ctrl.u"], outputs=["y", "u"])
    return loop, calls


def evaluations(calls: list[int]) -> float:
    """The budget's count: every call as max(samples, 256)."""
    from robustpi.ensemble.driver import CALL_COST

    return float(sum(max(n, CALL_COST) for n in calls))


@pytest.mark.parametrize("timepts, params", [
    ([0.0, 1e-300], None),                        # a span LSODA cannot step into
    ([0.0, 1.0], {"ctrl.kp": 1e300}),             # a loop gain that collapses the step
    ([0.0, 1e300], None),                         # a horizon no step can cross
])
def test_collapsed_steps_stop_at_once_with_the_default_budget(timepts, params):
    """The step floor (1e-15 of the span, 100 steps in a row) names what it saw."""
    loop, calls = counting_loop()
    with pytest.raises(EnsembleSimulationError, match=r"step size fell to .* at t = .* of \["
                       r".*floor .*1e-15 of the time span\), 100 steps in a row"):
        rp.simulate(loop, timepts, initial_state=[0.2, 0.0], params=params)
    assert len(calls) < 10_000  # it stopped on the floor, not on the budget


@pytest.mark.parametrize("method, samples", [
    ("LSODA", None), ("RK45", None), ("BDF", {"ctrl.kp": [2.0, 3.0, 4.0]}),
    ("RK45", {"ctrl.kp": [2.0, 3.0]}),
])
def test_a_long_horizon_stops_on_the_budget_and_says_how_far_it_got(method, samples):
    loop, calls = counting_loop()
    budget = 3e5
    with pytest.raises(EnsembleSimulationError) as err:
        rp.simulate(loop, [0.0, 1e7], initial_state=[0.2, 0.0], method=method,
                    samples=samples, max_evaluations=budget)
    msg = str(err.value)
    assert f"{method} stopped at t = " in msg and "of [0, 1e+07]" in msg, msg
    assert "% of the time span" in msg and "pass max_evaluations= above 3e+05" in msg, msg
    assert "collapsed" not in msg and "too long" not in msg  # no guessed cause
    assert 0.0 < err.value.time < 1e7
    # the calls the run made (a few uncounted probes of the per-sample BDF aside) are in it
    assert budget - 2 * 256 * 3 < evaluations(calls) <= budget + 8 * 256


def test_stiff_loop_with_an_explicit_method_stops_on_the_budget():
    loop, calls = counting_loop(lambda y, t, p: -1e8 * (y - np.sin(t)))
    with pytest.raises(EnsembleSimulationError, match="RK45 stopped at t = .* over its budget"):
        rp.simulate(loop, np.linspace(0, 1, 11), initial_state=[0.2, 0.0], method="RK45",
                    max_evaluations=2e5)
    assert evaluations(calls) <= 2e5


@pytest.mark.parametrize("chunk_size, threads", [(None, False), (1, False), (2, True)])
def test_the_budget_is_the_whole_runs_across_chunks_and_executors(chunk_size, threads):
    """Chunks split the budget by their samples: chunking never multiplies it."""
    from concurrent.futures import ThreadPoolExecutor

    loop, calls = counting_loop()
    N, budget = 8, 8 * 256 * 400.0  # 400 calls per sample: far too few for [0, 1e4]
    with ThreadPoolExecutor(2) if threads else _null() as executor:
        with pytest.raises(EnsembleSimulationError, match="over its budget") as err:
            rp.simulate(loop, [0.0, 1e4], initial_state=[0.2, 0.0], method="RK45",
                        samples={"ctrl.kp": np.linspace(2, 4, N)}, chunk_size=chunk_size,
                        executor=executor, max_evaluations=budget)
    if chunk_size is not None:
        assert "this chunk's share" in str(err.value)
    assert evaluations(calls) <= budget + 8 * 256


def _null():
    import contextlib

    return contextlib.nullcontext()


def test_the_fixed_step_budget_counts_each_call_as_at_least_256_samples():
    sys = first_order_loop()
    t = np.linspace(0, 1, 11)
    kw = {"initial_state": [0.2, 0.0], "method": "Euler", "step": 1e-3,
          "samples": {"plant.a": np.linspace(0.1, 0.5, 512)}}
    # 1000 steps of 512 samples in one chunk: 5.1e5 evaluations; in chunks of one 1000*512*256
    rp.simulate(sys, t, max_evaluations=6e5, **kw)
    with pytest.raises(ValueError, match=r"about 1.31e\+08 sample evaluations .*at least 256"):
        rp.simulate(sys, t, max_evaluations=6e5, chunk_size=1, **kw)


# --- inputs refused with their names -------------------------------------------------------

def test_a_block_returning_complex_values_is_refused_naming_block_and_signal():
    plant = ct.nlsys(lambda t, x, u, p: (-x + u[0:1]) * (1 + 0j), lambda t, x, u, p: x,
                     inputs=["u"], outputs=["y"], states=["y"], name="plant")
    loop = ct.interconnect([plant, rp.controllers.robust_pi(G)], inplist=[],
                           outlist=["plant.y"])
    match = r"block 'plant': its update function returned complex values \(state derivative 'y'"
    with pytest.raises(ValueError, match=match):
        rp.simulate(loop, [0.0, 1.0], initial_state=[0.2, 0.0])
    with pytest.raises(ValueError, match=match):
        rp.simulate(loop, [0.0, 1.0], initial_state=[0.2, 0.0], samples={"ctrl.kp": [2., 3.]})
    with pytest.raises(ValueError, match=match):
        rp.simulate(loop, [0.0, 1.0], initial_state=[0.2, 0.0], method="RK4", step=0.1)
    out = ct.nlsys(lambda t, x, u, p: -x, lambda t, x, u, p: x + 1j, inputs=0, outputs=["y"],
                   states=["y"], name="src")
    with pytest.raises(ValueError, match=r"block 'src': its output function returned complex"):
        rp.simulate(out, [0.0, 1.0], initial_state=[1.0])


@pytest.mark.parametrize("kwargs, match", [
    ({"initial_state": np.zeros((2, 0))}, r"'initial_state' .* \(2, N\) with N >= 1"),
    ({"timepts": [[0.0, 1.0], [2.0]]}, "'timepts' must be an array of real numbers, got a "
                                       "ragged"),
    ({"metrics": 5, "samples": {"ctrl.kp": [2.0, 3.0]}}, "'metrics' must be callable"),
    ({"rtol": 1e3}, r"'rtol' must be in \(0, 1\)"),
    ({"rtol": 1.0}, r"'rtol' must be in \(0, 1\)"),
    ({"rtol": 0.0}, "'rtol' must be positive"),
    ({"atol": -1e-9}, "'atol' must be positive"),
    ({"atol": 0.0}, "'atol' must be positive"),  # a zero error weight at x = 0: LSODA refuses
    ({"atol": np.nan}, "'atol' must be finite"),
    ({"timepts": [0.0, 5e-324, 1e-323]}, "'timepts' has a spacing of 4.94e-324, below the "
                                          "smallest normal float"),
    ({"timepts": [0.0, 5e-324, 1e-323], "samples": {"ctrl.kd": [1.0, 2.0]}}, "spacing"),
    ({"progress": "yes"}, "'progress' must be True or False"),
    ({"progress": 1}, "'progress' must be True or False"),
    ({"step": 1e-3, "method": "RK4", "max_evaluations": -1.0}, "'max_evaluations' must be "
                                                                "positive"),
])
def test_bad_arguments_are_refused_naming_them(kwargs, match):
    kwargs = {"timepts": [0.0, 1.0], "initial_state": [0.2, 0.0]} | kwargs
    with pytest.raises(ValueError, match=match):
        rp.simulate(first_order_loop(), **kwargs)


def test_a_false_progress_and_numpy_bools_are_accepted():
    resp = rp.simulate(first_order_loop(), [0.0, 0.5], initial_state=[0.2, 0.0],
                       progress=np.False_, rtol=0.5)
    assert np.all(np.isfinite(resp.states))


def test_a_sample_time_below_the_default_step_runs_or_is_refused_by_the_budget():
    """Ts = 1e-12: the default step is Ts itself (not Ts/0)."""
    plant = rp.plants.first_order(lambda y, t, p: 0 * y)
    loop = rp.interconnect([plant, rp.digital.discretize(rp.controllers.robust_pi(G), 1e-12)],
                           inplist=[], outlist=["plant.y", "ctrl.u"])
    resp = rp.simulate(loop, [0.0, 1e-10], initial_state=[0.2, 0.0])
    assert np.all(np.isfinite(resp.states))
    with pytest.raises(ValueError, match=r"step = 1e-12 .* over the budget max_evaluations"):
        rp.simulate(loop, [0.0, 1.0], initial_state=[0.2, 0.0])
