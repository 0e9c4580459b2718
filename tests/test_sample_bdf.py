"""The ensemble's BDF with a clock per sample (robustpi/ensemble/_sample_bdf*.py).

Claims checked: every sample of a stack is integrated as scipy's BDF
integrates it alone (same steps, same numbers up to round-off), by the numpy
reference and by the numba-compiled bookkeeping alike; the stack takes about
as many right-hand-side calls as its hardest sample, not the union of every
sample's hard stretches; blocks that cannot take one time per sample fall
back to the lock-step stack; failures name the sample.
"""

from __future__ import annotations

import control as ct
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp
from robustpi.ensemble import EnsembleSimulationError, _sample_bdf, _sample_bdf_compiled, driver

G1 = rp.RobustPIGains(kp=3, kd=1, L=50, M1=3, M2=2, gamma=rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
G2 = rp.RobustPIGains(kp=5, kd=1, L=60, M1=3, M2=2.78,
                      gamma=rp.Gamma(rp.ARCTAN, 60, 1 / 60**2, 0.5))
T = np.linspace(0.0, 10.0, 201)
TOL = {"rtol": 1e-6, "atol": 1e-9}
PATHS = ["numpy"] + (["compiled"] if _sample_bdf_compiled.NUMBA else [])


def first_order_loop(counter: list[int] | None = None) -> ct.InterconnectedSystem:
    """dy/dt = b*u + a*sin(t) + 0.3*sin(y) under the robust PI (13); b, a uncertain."""
    def rho(y, t, p):
        if counter is not None:
            counter[0] += 1
        return p["a"] * np.sin(t) + 0.3 * np.sin(y)

    plant = rp.plants.first_order(rho, b=1.0, params={"a": 0.5})
    return ct.interconnect([plant, rp.controllers.robust_pi(G1)], inplist=[],
                           outlist=["plant.y", "ctrl.u"], outputs=["y", "u"], name="loop1")


def second_order_loop() -> ct.InterconnectedSystem:
    """Plant (21), a damped pendulum with a disturbance, under the sliding PI (23)."""
    def f(x1, x2, t, p):
        return -np.sin(x1) - 0.1 * x2 + p["amp"] * np.cos(1.5 * t)

    loop = [rp.plants.second_order(f, b=0.8, params={"amp": 0.25}),
            rp.controllers.sliding_pi(G2, 1.5, (2.0, 0.1))]
    return ct.interconnect(loop, inplist=[], outlist=["plant.x1", "ctrl.u"], name="loop2")


CASES = {
    "first_order": (first_order_loop, [0.3, 0.0], {"plant.b": (0.5, 1.5), "plant.a": (-1, 1)}),
    "second_order": (second_order_loop, [0.5, 0.0, 0.0],
                     {"plant.b": (0.6, 1.0), "plant.amp": (0.0, 0.5)}),
}


@pytest.fixture(params=PATHS)
def path(request, monkeypatch):
    """Run the ensemble through the numpy reference or the compiled bookkeeping."""
    monkeypatch.setenv("ROBUSTPI_COMPILED", "0" if request.param == "numpy" else "1")
    return request.param


def draw(bounds: dict, n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {k: rng.uniform(lo, hi, n) for k, (lo, hi) in bounds.items()}


def assert_close(got: np.ndarray, want: np.ndarray, median: float = 1e-8) -> None:
    """Runs of the same method and steps: far inside the accuracy for every sample.

    The two sides differ only in their linear algebra (a batched inverse
    against scipy's LU) and summation order, which move each Newton
    iterate, and so the error estimates, by round-off times the Newton
    tolerance; once in a while that flips a step decision, and that sample
    then differs at the level of its accuracy (rtol = 1e-6: about 1e-6 over
    the run). So every sample is held to 1e-5 of the scale and the median
    sample to ``median``.
    """
    scale = float(np.max(np.abs(want)))
    per_sample = np.max(np.abs(np.asarray(got) - want), axis=(0, 2)) / scale
    assert per_sample.max() <= 1e-5, per_sample.max()
    assert np.median(per_sample) <= median, np.median(per_sample)


def one_by_one(sys, x0, samples, **kw) -> np.ndarray:
    """scipy's BDF on each sample alone (the engine's N = 1 route), states (n, N, nt)."""
    n = len(next(iter(samples.values())))
    runs = [rp.simulate(sys, T, initial_state=x0, method="BDF",
                        params={k: float(v[j]) for k, v in samples.items()}, **kw)
            for j in range(n)]
    return np.stack([r.states for r in runs], axis=1)


@pytest.mark.parametrize("case", sorted(CASES))
def test_each_sample_is_integrated_as_scipy_integrates_it_alone(case, path):
    factory, x0, bounds = CASES[case]
    sys, samples = factory(), draw(bounds, 24, 1)
    ens = rp.simulate(sys, T, initial_state=x0, samples=samples, method="BDF", progress=False,
                      **TOL)
    assert_close(ens.states, one_by_one(sys, x0, samples, **TOL), median=1e-9)


@pytest.mark.skipif(len(PATHS) < 2, reason="numba is not installed")
@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 40), case=st.sampled_from(sorted(CASES)),
       rtol=st.sampled_from([1e-4, 1e-6, 1e-8]))
def test_compiled_and_numpy_paths_agree(seed, n, case, rtol):
    factory, x0, bounds = CASES[case]
    sys, samples = factory(), draw(bounds, n, seed)
    kw = {"initial_state": x0, "samples": samples, "method": "BDF", "rtol": rtol,
          "atol": rtol * 1e-3, "progress": False}
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("ROBUSTPI_COMPILED", "1")
        compiled = rp.simulate(sys, T, **kw).states
        mp.setenv("ROBUSTPI_COMPILED", "0")
        reference = rp.simulate(sys, T, **kw).states
    assert_close(compiled, reference)


def test_the_stack_costs_about_its_hardest_sample(path):
    """Right-hand-side calls of a stack of 60 against each of its samples alone.

    In lock step (one step size for all) the stack took 5-7x the calls of its
    hardest sample; with a clock per sample it takes the hardest sample's
    attempts plus the rounds its Jacobian requests wait.
    """
    calls = [0]
    sys = first_order_loop(calls)
    samples = draw(CASES["first_order"][2], 60, 2)
    rp.simulate(sys, T, initial_state=[0.3, 0.0], samples=samples, method="BDF",
                progress=False, **TOL)
    stack = calls[0]
    alone = []
    for j in range(60):
        calls[0] = 0
        rp.simulate(sys, T, initial_state=[0.3, 0.0], method="BDF",
                    params={k: float(v[j]) for k, v in samples.items()}, **TOL)
        alone.append(calls[0])
    assert stack <= 1.7 * max(alone), (stack, max(alone))
    with pytest.MonkeyPatch.context() as mp:  # the lock-step stack, for contrast
        mp.setattr(driver, "_own_clocks", lambda *a: False)
        calls[0] = 0
        rp.simulate(sys, T, initial_state=[0.3, 0.0], samples=samples, method="BDF",
                    progress=False, **TOL)
    assert calls[0] > 2 * stack


def test_blocks_that_need_a_scalar_time_run_in_lock_step(path):
    """A block calling float(t) cannot take one time per sample: the lock-step stack runs."""
    def rho(y, t, p):
        return p["a"] * np.sin(float(t)) + 0.3 * np.sin(y)

    plant = rp.plants.first_order(rho, b=1.0, params={"a": 0.5})
    sys = ct.interconnect([plant, rp.controllers.robust_pi(G1)], inplist=[],
                          outlist=["plant.y", "ctrl.u"], outputs=["y", "u"], name="scalar_t")
    samples = draw(CASES["first_order"][2], 6, 3)
    used = []
    real = driver._sample_steps

    def spy(*a, **k):
        used.append(True)
        return real(*a, **k)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(driver, "_sample_steps", spy)
        ens = rp.simulate(sys, T, initial_state=[0.3, 0.0], samples=samples, method="BDF",
                          progress=False, **TOL)
    assert not used
    alone = one_by_one(sys, [0.3, 0.0], samples, **TOL)
    assert np.max(np.abs(ens.states - alone)) < 1e-4  # lock step: within the tolerance


def test_external_inputs_take_each_samples_time(path):
    """A time-varying input is interpolated at each sample's own time.

    The input is piecewise linear (a kink at every output time), which
    makes BDF's step decisions sensitive: the ensemble is held to the
    accuracy of the run against a tight LSODA reference, as the single run is.
    """
    plant = rp.plants.first_order(lambda y, t, p: 0.3 * np.sin(y) + 0 * t, b=1.0)
    ctrl = rp.controllers.robust_pi(G1)
    sys = ct.interconnect([plant, ctrl], inplist=["ctrl.y"], inputs=["w"],
                          connections=[["plant.u", "ctrl.u"], ["ctrl.y", "plant.y"]],
                          outlist=["plant.y"], outputs=["y"], name="with_input")
    w = 0.2 * np.sin(1.3 * T)
    samples = {"plant.b": np.array([0.5, 1.0, 1.5])}
    ens = rp.simulate(sys, T, w, [0.3, 0.0], samples=samples, method="BDF", progress=False,
                      **TOL)
    for j, b in enumerate(samples["plant.b"]):
        params = {"plant.b": float(b)}
        tight = rp.simulate(sys, T, w, [0.3, 0.0], params=params, method="LSODA", rtol=1e-10,
                            atol=1e-12).states
        one = rp.simulate(sys, T, w, [0.3, 0.0], params=params, method="BDF", **TOL).states
        err_ens = np.max(np.abs(ens.states[:, j, :] - tight))
        assert err_ens <= 1e-5 and err_ens <= 10 * np.max(np.abs(one - tight))


def test_max_step_is_each_samples_limit(path):
    samples = draw(CASES["first_order"][2], 5, 4)
    sys = first_order_loop()
    kw = {"max_step": 0.01, **TOL}
    ens = rp.simulate(sys, T, initial_state=[0.3, 0.0], samples=samples, method="BDF",
                      progress=False, **kw)
    assert_close(ens.states, one_by_one(sys, [0.3, 0.0], samples, **kw))


@pytest.mark.parametrize("solve", [_sample_bdf.solve, _sample_bdf_compiled.solve][:len(PATHS)],
                         ids=PATHS)
def test_each_sample_takes_scipys_steps(solve):
    """On a stiff linear system per sample, the accepted steps are scipy's, sample by sample.

    dx/dt = -a (x - cos t) + 0.3 v, dv/dt = -v + sin(3 t), with the
    stiffness a from 1 to 1e4 across the samples; scipy's BDF runs each
    sample alone with the same Jacobian. Some of scipy's decisions are
    ulp-sensitive (with max_step, whether |(t + h) - t| rounds above
    max_step decides whether the order may change), so round-off may flip
    one now and then: at least 80 % of the samples take exactly scipy's
    number of steps, and none differs by more than 5 %.
    """
    from scipy.integrate import BDF

    a = np.geomspace(1.0, 1e4, 16)

    def fun(t, Y):
        return np.stack([-a * (Y[0] - np.cos(t)) + 0.3 * Y[1], -Y[1] + np.sin(3 * t)])

    def jac(t, Y, F=None):
        J = np.zeros((2, 2, a.size))
        J[0, 0], J[0, 1], J[1, 1] = -a, 0.3, -1.0
        return J

    y0 = np.tile([[0.3], [0.1]], (1, a.size))
    same = []
    for max_step in (np.inf, 0.05):
        steps = np.zeros(a.size, dtype=int)
        out = solve(fun, jac, T, y0, rtol=1e-6, atol=1e-9, max_step=max_step, blowup=1e12,
                    steps=steps)
        for k, ak in enumerate(a):
            def f1(t, y, ak=ak):
                return np.array([-ak * (y[0] - np.cos(t)) + 0.3 * y[1], -y[1] + np.sin(3 * t)])

            s = BDF(f1, 0.0, y0[:, k], 10.0, rtol=1e-6, atol=1e-9, max_step=max_step,
                    jac=lambda t, y, ak=ak: np.array([[-ak, 0.3], [0.0, -1.0]]))
            count = 0
            while s.status == "running":
                s.step()
                count += 1
            same.append(steps[k] == count)
            assert abs(steps[k] - count) <= 0.05 * count, (ak, steps[k], count)
            assert np.allclose(out[:, k, -1], s.y, rtol=1e-5, atol=1e-8)
    assert np.mean(same) >= 0.8, same


def test_a_sample_that_escapes_is_named(path):
    """dy/dt = a*y^2 + u escapes in finite time for the large a only."""
    plant = rp.plants.first_order(lambda y, t, p: p["a"] * y * y + 0 * t, b=1.0,
                                  params={"a": 0.0})
    sys = ct.interconnect([plant, rp.controllers.robust_pi(G1)], inplist=[],
                          outlist=["plant.y"], outputs=["y"], name="escape")
    samples = {"plant.a": np.array([0.0, 0.1, 50.0, 0.2])}
    with pytest.raises(EnsembleSimulationError, match=r"sample\(s\) \[2\]") as err:
        rp.simulate(sys, T, initial_state=[3.0, 0.0], samples=samples, method="BDF",
                    progress=False, **TOL)
    assert err.value.samples == [2]


def test_step_failure_is_reported(monkeypatch):
    """A collapsed step raises, naming the sample (the solver's floor, not a silent result)."""
    def fun(t, Y):
        return np.where(np.arange(Y.shape[1]) == 1, np.nan, -Y)

    def jac(t, Y, F=None):
        return np.broadcast_to(-np.eye(1)[:, :, None], (1, 1, Y.shape[1])).copy()

    y0 = np.ones((1, 3))
    solvers = [_sample_bdf.solve] + ([_sample_bdf_compiled.solve] if len(PATHS) == 2 else [])
    for solve in solvers:
        with pytest.raises(_sample_bdf.StepFailure) as err:
            solve(fun, jac, T, y0, rtol=1e-6, atol=1e-9, max_step=np.inf, blowup=1e12)
        assert err.value.samples == [1]


def test_solvers_return_the_initial_state_on_a_zero_interval():
    def fun(t, Y):
        return -Y

    def jac(t, Y, F=None):
        return -np.ones((1, 1, Y.shape[1]))

    y0 = np.array([[1.0, 2.0]])
    for solve in (_sample_bdf.solve, _sample_bdf_compiled.solve):
        out = solve(fun, jac, np.array([0.0]), y0, rtol=1e-6, atol=1e-9, max_step=np.inf,
                    blowup=1e12)
        assert out.shape == (1, 2, 1) and np.array_equal(out[:, :, 0], y0)


def test_change_of_step_matches_scipy():
    """The batched change_D equals scipy's on every order and factor."""
    from scipy.integrate._ivp.bdf import change_D

    rng = np.random.default_rng(5)
    N, n = 50, 3
    D = rng.normal(size=(8, n, N))
    order = rng.integers(1, 6, N)
    factor = rng.uniform(0.2, 10, N)
    which = rng.random(N) < 0.8
    got = D.copy()
    _sample_bdf._change_d(got, order, factor, which)
    for k in range(N):
        col = D[:, :, k].copy()
        if which[k]:
            change_D(col, int(order[k]), float(factor[k]))
        np.testing.assert_allclose(got[:, :, k], col, rtol=1e-12, atol=1e-12 * np.abs(col).max())


def test_results_do_not_depend_on_chunks_or_stack_mates(path):
    """Each sample takes its own steps: chunking, or other samples in the stack, change nothing."""
    sys = first_order_loop()
    samples = draw(CASES["first_order"][2], 30, 6)
    kw = {"initial_state": [0.3, 0.0], "method": "BDF", "progress": False, **TOL}
    whole = rp.simulate(sys, T, samples=samples, **kw).states
    chunked = rp.simulate(sys, T, samples=samples, chunk_size=7, **kw).states
    assert np.array_equal(whole, chunked)
    pair = rp.simulate(sys, T, samples={k: v[[13, 2]] for k, v in samples.items()}, **kw).states
    assert np.array_equal(pair[:, 0], whole[:, 13])



def test_the_path_is_chosen_once_per_run(monkeypatch):
    """Every chunk of a run takes the same path; ROBUSTPI_COMPILED=0 selects the numpy one."""
    from robustpi.ensemble import driver as drv

    used = []
    real = drv._sample_bdf_compiled.solve

    def spy(*a, **k):
        used.append(a[3].shape[1])
        return real(*a, **k)

    monkeypatch.setattr(drv._sample_bdf_compiled, "solve", spy)
    sys = first_order_loop()
    samples = draw(CASES["first_order"][2], 25, 7)
    monkeypatch.delenv("ROBUSTPI_COMPILED", raising=False)
    rp.simulate(sys, T[:41], initial_state=[0.3, 0.0], samples=samples, chunk_size=10,
                progress=False)
    assert used == ([10, 10, 5] if _sample_bdf_compiled.NUMBA else [])
    monkeypatch.setenv("ROBUSTPI_COMPILED", "0")
    used.clear()
    rp.simulate(sys, T[:41], initial_state=[0.3, 0.0], samples=samples, progress=False)
    assert used == []
