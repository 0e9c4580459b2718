"""The compiled drivers against the Python ones on the same tape: the same numbers bit for
bit, the same errors.

With the tape (the loop's traced right-hand side as data) a fixed-step run advances each
segment between sample instants in one compiled call (robustpi/ensemble/_compiled_fixed.py)
and the per-sample BDF runs its rounds in one compiled loop (_compiled_bdf.py);
``driver.COMPILED_DRIVERS = False`` makes the same run step from Python, calling the same
tape. The two do the same floating-point operations in the same order, so every state,
output and error must be identical.
"""

from __future__ import annotations

import re
from typing import Any

import control as ct
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from loops import first_order_loop

import robustpi as rp
from robustpi.ensemble import EnsembleSimulationError, StackedSystem, _fused, _sample_bdf, driver
from robustpi.paper import comparison

pytestmark = pytest.mark.skipif(not _fused.enabled(), reason="the tape needs numba and "
                                "ROBUSTPI_FUSED not 0")


def _both(monkeypatch: pytest.MonkeyPatch, call: Any) -> tuple[Any, Any]:
    """``call()`` stepped from Python and in the compiled drivers (which must have run)."""
    prepared = []
    original = driver._Fixed._prepare

    def spy(self: Any) -> None:
        prepared.append(1)
        original(self)

    rounds = _sample_bdf._compiled_rounds

    def spy_rounds(*args: Any) -> Any:
        prepared.append(2)
        return rounds(*args)

    monkeypatch.setattr(driver._Fixed, "_prepare", spy)
    monkeypatch.setattr(_sample_bdf, "_compiled_rounds", spy_rounds)
    monkeypatch.setattr(driver, "COMPILED_DRIVERS", False)
    python = _outcome(call)
    assert not prepared
    monkeypatch.setattr(driver, "COMPILED_DRIVERS", True)
    compiled = _outcome(call)
    assert prepared, "the compiled drivers did not run (the loop has no tape?)"
    return python, compiled


def _outcome(call: Any) -> Any:
    try:
        return call()
    except EnsembleSimulationError as err:
        return err


def _same(a: Any, b: Any) -> None:
    if isinstance(a, Exception) or isinstance(b, Exception):
        assert type(a) is type(b) and str(a) == str(b), (a, b)
        return
    assert np.array_equal(a.states, b.states)
    assert np.array_equal(a.outputs, b.outputs)
    assert np.array_equal(np.asarray(a.time), np.asarray(b.time))


def _pendulum(setting: str, label: str) -> Any:
    case = comparison.cases()["pendulum"]
    return lambda: comparison.simulate_case(case, label, setting)


@pytest.mark.parametrize(("label", "setting"), [
    ("sign SMC (2)", "continuous"),  # Euler at the case's step, a discontinuous law
    ("super-twisting", "1 kHz"),  # sampled data, RK4 between the instants
    ("robust PI (Sec. 3.3)", "implicit 100 Hz"),  # held outputs of an implicit form
])
def test_comparison_runs_are_bit_for_bit(monkeypatch: pytest.MonkeyPatch, label: str,
                                         setting: str) -> None:
    python, compiled = _both(monkeypatch, _pendulum(setting, label))
    assert python is not None
    _same(python, compiled)


def _input_loop() -> ct.NonlinearIOSystem:
    """dx/dt = -x*|x| + u0*sin(t) + u1, y = (x, x^2): two external inputs, a time term."""
    return ct.nlsys(lambda t, x, u, p: -x * np.abs(x) + u[0] * np.sin(t) + u[1],
                    lambda t, x, u, p: np.array([x[0], x[0] ** 2]), inputs=["a", "b"],
                    outputs=["y", "y2"], states=["x"], name="inputs")


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(step=st.floats(1e-3, 0.2), ends=st.lists(st.floats(0.01, 0.5), min_size=1, max_size=6),
       method=st.sampled_from(["RK4", "Euler"]), inputs=st.booleans(),
       nsamples=st.sampled_from([0, 1, 3]))
def test_random_grids_are_bit_for_bit(monkeypatch: pytest.MonkeyPatch, step: float,
                                      ends: list[float], method: str, inputs: bool,
                                      nsamples: int) -> None:
    """Irregular output times (intervals shorter and longer than the step), both methods,
    with and without external inputs, a single run and ensembles."""
    t = np.concatenate([[0.0], np.cumsum(ends)])
    if inputs:
        sys = _input_loop()
        U = np.vstack([np.cos(3 * t), 0.1 * t])
        x0: Any = [0.4] if nsamples == 0 else np.linspace(0.1, 0.9, nsamples)[None, :]
        kw: dict[str, Any] = {"inputs": U} if nsamples == 0 else {"U": U, "X0": x0}
        if nsamples == 0:
            kw["initial_state"] = x0
    else:
        sys = first_order_loop()
        kw = {"initial_state": [0.3, 0.0]}
        if nsamples:
            kw = {"X0": np.vstack([np.linspace(0.1, 0.5, nsamples), np.zeros(nsamples)])}
    python, compiled = _both(monkeypatch, lambda: rp.simulate(sys, t, method=method,
                                                               step=step, **kw))
    _same(python, compiled)


def test_ensemble_of_params_is_bit_for_bit(monkeypatch: pytest.MonkeyPatch) -> None:
    """One param per sample (P with N columns)."""
    sys = first_order_loop()
    t = np.linspace(0.0, 2.0, 41)
    samples = {"plant.a": np.linspace(-1.0, 1.0, 7)}
    python, compiled = _both(monkeypatch, lambda: rp.simulate(
        sys, t, initial_state=[0.3, 0.0], samples=samples, method="RK4", step=0.01))
    _same(python, compiled)


def test_budget_stops_both_at_the_same_step(monkeypatch: pytest.MonkeyPatch) -> None:
    """The in-run budget (the front door refuses a fixed-step run it knows is over budget,
    so the driver is called directly): the same step, the same message."""
    eng = StackedSystem(first_order_loop()).bind({}, 3)
    t = np.linspace(0.0, 2.0, 21)
    x0 = np.vstack([np.full(3, 0.3), np.zeros(3)])
    solver = driver.Solver("RK4", 1e-8, 1e-10, None, 1e-3, max_evaluations=3e5)
    python, compiled = _both(monkeypatch, lambda: driver.integrate(
        eng, t, x0, lambda s: None, solver))
    assert isinstance(python, EnsembleSimulationError)
    assert "max_evaluations" in str(python)
    _same(python, compiled)


@pytest.mark.parametrize("kind", ["escape", "nan"])
def test_divergence_is_reported_alike(monkeypatch: pytest.MonkeyPatch, kind: str) -> None:
    """A finite escape (dx/dt = x^2 from 2) and a state that becomes NaN (dx/dt = log x
    from 0.5): the same message, time and samples from both."""
    f = (lambda t, x, u, p: x * x) if kind == "escape" else (lambda t, x, u, p: np.log(x))
    sys = ct.nlsys(f, lambda t, x, u, p: x, inputs=0, outputs=["y"], states=["x"],
                   name=kind)
    t = np.linspace(0.0, 2.0, 201)
    X0 = np.array([[0.1, 2.0, 0.2]]) if kind == "escape" else np.array([[2.0, 0.5, 3.0]])
    python, compiled = _both(monkeypatch, lambda: rp.simulate(sys, t, X0=X0, method="RK4",
                                                               step=0.01))
    assert isinstance(python, EnsembleSimulationError)
    assert re.search(r"local sample\(s\) \[1\]", str(python)), str(python)
    _same(python, compiled)


# -- the per-sample BDF ---------------------------------------------------------------------

T = np.linspace(0.0, 10.0, 101)


@pytest.mark.parametrize("N", [1, 7])
def test_per_sample_bdf_is_bit_for_bit(monkeypatch: pytest.MonkeyPatch, N: int) -> None:
    sys = first_order_loop()
    samples = {"plant.a": np.linspace(-1.0, 1.0, N)}
    python, compiled = _both(monkeypatch, lambda: rp.simulate(
        sys, T, initial_state=[0.3, 0.0], samples=samples, method="BDF", rtol=1e-6,
        atol=1e-9, progress=False))
    _same(python, compiled)


def test_per_sample_bdf_with_inputs_at_each_samples_time(monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    """The input interpolated in the kernel at each sample's own time, as the driver's input
    function interpolates it; max_step too."""
    plant = rp.plants.first_order(lambda y, t, p: 0.3 * np.sin(y) + 0 * t, b=1.0)
    ctrl = rp.controllers.robust_pi(rp.paper.example1.GAINS)
    sys = ct.interconnect([plant, ctrl], inplist=["ctrl.y"], inputs=["w"],
                          connections=[["plant.u", "ctrl.u"], ["ctrl.y", "plant.y"]],
                          outlist=["plant.y"], outputs=["y"], name="with_input")
    w = 0.2 * np.sin(1.3 * T)
    samples = {"plant.b": np.array([0.5, 1.0, 1.5])}
    python, compiled = _both(monkeypatch, lambda: rp.simulate(
        sys, T, w, [0.3, 0.0], samples=samples, method="BDF", max_step=0.05, progress=False))
    _same(python, compiled)


def test_per_sample_bdf_names_the_sample_that_escapes(monkeypatch: pytest.MonkeyPatch
                                                      ) -> None:
    plant = rp.plants.first_order(lambda y, t, p: p["a"] * y * y + 0 * t, b=1.0,
                                  params={"a": 0.0})
    sys = ct.interconnect([plant, rp.controllers.robust_pi(rp.paper.example1.GAINS)],
                          inplist=[], outlist=["plant.y"], outputs=["y"], name="escape")
    samples = {"plant.a": np.array([0.0, 0.1, 50.0, 0.2])}
    python, compiled = _both(monkeypatch, lambda: rp.simulate(
        sys, T, initial_state=[3.0, 0.0], samples=samples, method="BDF", progress=False))
    assert isinstance(python, EnsembleSimulationError) and python.samples == [2]
    _same(python, compiled)


def test_per_sample_bdf_budget_is_counted_in_the_kernel(monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    eng = StackedSystem(first_order_loop()).bind({"plant.a": np.linspace(-1, 1, 4)}, 4)
    x0 = np.vstack([np.full(4, 0.3), np.zeros(4)])
    solver = driver.Solver("BDF", 1e-8, 1e-10, None, None, max_evaluations=1e5,
                           compiled=True)
    python, compiled = _both(monkeypatch, lambda: driver.integrate(
        eng, T, x0, lambda s: None, solver))
    assert isinstance(python, EnsembleSimulationError)
    assert "max_evaluations" in str(python)
    _same(python, compiled)


def test_no_compile_per_loop() -> None:
    """The compiled drivers are compiled once (warm), then a new loop, fixed-step or per-sample
    BDF, with or without inputs, adds no signature: a loop is data."""
    from robustpi.ensemble import _compiled_bdf, _compiled_fixed

    _compiled_fixed.warm()
    _compiled_bdf.warm()
    before = (len(_compiled_fixed.kernel().signatures), len(_compiled_bdf.kernel().signatures))
    t = np.linspace(0.0, 1.0, 11)
    rp.simulate(_input_loop(), t, np.vstack([np.cos(t), t]), [0.2], method="RK4", step=0.01)
    rp.simulate(first_order_loop(), t, initial_state=[0.3, 0.0], method="Euler", step=0.01,
                samples={"plant.a": np.linspace(0, 1, 3)})
    plant = rp.plants.first_order(lambda y, t, p: 0.3 * np.sin(y) + 0 * t, b=1.0)
    sys = ct.interconnect([plant, rp.controllers.robust_pi(rp.paper.example1.GAINS)],
                          inplist=["ctrl.y"], inputs=["w"],
                          connections=[["plant.u", "ctrl.u"], ["ctrl.y", "plant.y"]],
                          outlist=["plant.y"], outputs=["y"], name="with_input")
    rp.simulate(sys, t, 0.1 * t, [0.3, 0.0], samples={"plant.b": np.array([0.5, 1.5])},
                method="BDF", progress=False)
    after = (len(_compiled_fixed.kernel().signatures), len(_compiled_bdf.kernel().signatures))
    assert after == before


@pytest.mark.parametrize("method", ["LSODA", "RK45", "BDF"])
def test_single_adaptive_run_calls_the_tape_directly_with_the_same_numbers(
        monkeypatch: pytest.MonkeyPatch, method: str) -> None:
    """A single run's right-hand side for scipy calls the VM directly (no wrapper checks per
    call): the same numbers as through the fused wrapper."""
    sys = first_order_loop()
    t = np.linspace(0.0, 5.0, 51)
    made = []
    original = driver._tape_fun

    def spy(*args: Any) -> Any:
        fun = original(*args)
        made.append(fun is not None)
        return fun

    monkeypatch.setattr(driver, "_tape_fun", spy)
    runs = []
    for flag in (False, True):
        monkeypatch.setattr(driver, "COMPILED_DRIVERS", flag)
        runs.append(rp.simulate(sys, t, initial_state=[0.3, 0.0], method=method))
    assert made == [True]
    _same(*runs)
