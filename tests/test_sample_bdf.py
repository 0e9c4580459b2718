"""The ensemble's BDF with a clock per sample (robustpi/ensemble/_sample_bdf.py).

Claims checked: every sample of a stack is integrated as scipy's BDF
integrates it alone (same steps, same numbers up to round-off); the stack
takes about as many right-hand-side calls as its hardest sample, not the
union of every sample's hard stretches; a sample's result does not depend on
the chunk size or its stack mates, bit for bit; the method's constants are
the ones defined once in the module (changing one moves the result, also
through numba's disk cache); blocks that cannot take one time per sample,
and runs without numba, fall back to the lock-step stack; failures and
right-hand sides that are not finite name the sample and the time, at once.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import control as ct
import loops
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp
from robustpi.ensemble import EnsembleSimulationError, _linalg, _sample_bdf, driver
from robustpi.paper import example1, example2

G1 = example1.GAINS
G2 = example2.GAINS
T = np.linspace(0.0, 10.0, 201)
TOL = {"rtol": 1e-6, "atol": 1e-9}
compiled = pytest.mark.skipif(not _sample_bdf.NUMBA, reason="numba is not installed")


@pytest.fixture(autouse=True)
def _compiled_path(monkeypatch):
    """The per-sample BDF runs (whatever the environment says), unless a test turns it off."""
    monkeypatch.delenv("ROBUSTPI_COMPILED", raising=False)


def first_order_loop(counter: list[int] | None = None) -> ct.InterconnectedSystem:
    """dy/dt = b*u + a*sin(t) + 0.3*sin(y) under the robust PI (13); b, a uncertain."""
    def rho(y, t, p):
        if counter is not None:
            counter[0] += 1
        return loops.sine_rho(y, t, p)

    loop = loops.first_order_loop(rho, params={"a": 0.5}, b=1.0, name="loop1")
    if counter is not None:  # its calls are counted: never a tape (which calls no block)
        next(s for s in loop.syslist if s.name == "plant").traceable = False
    return loop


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
@compiled
def test_each_sample_is_integrated_as_scipy_integrates_it_alone(case):
    factory, x0, bounds = CASES[case]
    sys, samples = factory(), draw(bounds, 24, 1)
    ens = rp.simulate(sys, T, initial_state=x0, samples=samples, method="BDF", progress=False,
                      **TOL)
    assert_close(ens.states, one_by_one(sys, x0, samples, **TOL), median=1e-9)


@compiled
@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 12), case=st.sampled_from(sorted(CASES)),
       rtol=st.sampled_from([1e-4, 1e-6, 1e-8]))
def test_random_stacks_agree_with_scipy_on_each_sample(seed, n, case, rtol):
    factory, x0, bounds = CASES[case]
    sys, samples = factory(), draw(bounds, n, seed)
    kw = {"rtol": rtol, "atol": rtol * 1e-3}
    ens = rp.simulate(sys, T, initial_state=x0, samples=samples, method="BDF", progress=False,
                      **kw)
    assert_close(ens.states, one_by_one(sys, x0, samples, **kw))


@compiled
def test_the_stack_costs_about_its_hardest_sample():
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


@compiled
def test_blocks_that_need_a_scalar_time_run_in_lock_step():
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


@compiled
def test_external_inputs_take_each_samples_time():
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


@compiled
def test_max_step_is_each_samples_limit():
    samples = draw(CASES["first_order"][2], 5, 4)
    sys = first_order_loop()
    kw = {"max_step": 0.01, **TOL}
    ens = rp.simulate(sys, T, initial_state=[0.3, 0.0], samples=samples, method="BDF",
                      progress=False, **kw)
    assert_close(ens.states, one_by_one(sys, [0.3, 0.0], samples, **kw))


@compiled
def test_each_sample_takes_scipys_steps():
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
        out = _sample_bdf.solve(fun, jac, T, y0, rtol=1e-6, atol=1e-9, max_step=max_step,
                                blowup=1e12, steps=steps)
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


@compiled
def test_a_sample_that_escapes_is_named():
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


@compiled
def test_a_collapsed_step_is_reported():
    """Sample 1's right-hand side jumps to 1e300 at t = 0.5 (finite, every step over it is
    rejected): its step collapses there, and the failure names it (not a silent result)."""
    def fun(t, Y):
        return np.where((np.arange(Y.shape[1]) == 1) & (t > 0.5), 1e300, -Y)

    def jac(t, Y, F=None):
        return np.broadcast_to(-np.eye(1)[:, :, None], (1, 1, Y.shape[1])).copy()

    with pytest.raises(_sample_bdf.StepFailure) as err:
        _sample_bdf.solve(fun, jac, T, np.ones((1, 3)), rtol=1e-6, atol=1e-9, max_step=np.inf,
                          blowup=1e12)
    assert err.value.samples == [1] and abs(err.value.time - 0.5) < 1e-12


def test_solvers_return_the_initial_state_on_a_zero_interval():
    def fun(t, Y):
        return -Y

    def jac(t, Y, F=None):
        return -np.ones((1, 1, Y.shape[1]))

    y0 = np.array([[1.0, 2.0]])
    out = _sample_bdf.solve(fun, jac, np.array([0.0]), y0, rtol=1e-6, atol=1e-9,
                            max_step=np.inf, blowup=1e12)
    assert out.shape == (1, 2, 1) and np.array_equal(out[:, :, 0], y0)


@compiled
def test_change_of_step_matches_scipy():
    """The compiled change_D equals scipy's on every order and factor."""
    from scipy.integrate._ivp.bdf import change_D

    _sample_bdf._compile()
    U = _sample_bdf._order_constants()[3]
    rng = np.random.default_rng(5)
    n, K = 3, _sample_bdf.MAX_ORDER + 1
    R, RU, tmp = np.empty((K, K)), np.empty((K, n)), np.empty((K, n))
    for _ in range(50):
        D = rng.normal(size=(K + 2, n))
        order, factor = int(rng.integers(1, 6)), float(rng.uniform(0.2, 10))
        got = D.copy()
        _sample_bdf._change_d(got, order, factor, U, R, RU, tmp)
        change_D(D, order, factor)
        np.testing.assert_allclose(got, D, rtol=1e-12, atol=1e-12 * np.abs(D).max())



def summing_loop() -> ct.InterconnectedSystem:
    """The robust PI tracking an external input w (a summing junction, an input per time)."""
    plant = rp.plants.first_order(lambda y, t, p: p["a"] * np.sin(y) + 0 * t, b=1.0,
                                  params={"a": 0.3})
    return ct.interconnect([plant, rp.controllers.robust_pi(G1)], inplist=["ctrl.y"],
                           inputs=["w"], connections=[["plant.u", "ctrl.u"], ["ctrl.y", "plant.y"]],
                           outlist=["plant.y", "ctrl.u"], outputs=["y", "u"], name="summing")


def cascade_loop() -> ct.InterconnectedSystem:
    """The paper's cascade (five states, a chain of blocks)."""
    from robustpi.paper import cascade

    return cascade.system(cascade.design())


CHUNK_CASES = {
    "first_order": (first_order_loop, [0.3, 0.0], CASES["first_order"][2], None),
    "second_order": (second_order_loop, [0.5, 0.0, 0.0], CASES["second_order"][2], None),
    "summing": (summing_loop, [0.3, 0.0], {"plant.b": (0.5, 1.5), "plant.a": (-0.5, 0.5)},
                0.2 * np.sin(1.3 * T[:61])),
    "cascade": (cascade_loop, 0.2, {}, None),
}


@compiled
@pytest.mark.parametrize("case", sorted(CHUNK_CASES))
def test_results_do_not_depend_on_chunks_or_stack_mates(case):
    """Each sample takes its own steps: no chunk size, and no stack mate, changes a bit.

    N = 15 with chunk sizes 1 (every chunk of one sample), 2 and 7 (the last
    chunk of one: 15 mod 2 = 15 mod 7 = 1) and 14 (N - 1).
    """
    factory, x0, bounds, w = CHUNK_CASES[case]
    sys, N = factory(), 15
    samples = draw(bounds, N, 6) if bounds else None
    if not samples:  # an ensemble over initial states
        x0 = np.zeros((sys.nstates, N))
        x0[0] = np.linspace(0.05, 0.5, N)
    kw = {"initial_state": x0, "method": "BDF", "progress": False}
    tw = (T[:61],) if w is None else (T[:61], w)  # 3 s: the input's kinks make BDF step short
    whole = rp.simulate(sys, *tw, samples=samples, **kw)
    for size in (1, 2, 7, N - 1):
        part = rp.simulate(sys, *tw, samples=samples, chunk_size=size, **kw)
        assert np.array_equal(part.states, whole.states), size
        assert np.array_equal(part.outputs, whole.outputs), size
    assert whole.time[-1] == 3.0
    pick = [13, 2]
    if samples:
        pair = rp.simulate(sys, *tw, samples={k: v[pick] for k, v in samples.items()}, **kw)
    else:
        pair = rp.simulate(sys, *tw, **(kw | {"initial_state": x0[:, pick]}))
    assert np.array_equal(pair.states, whole.states[:, pick])


def test_the_path_is_chosen_once_per_run(monkeypatch):
    """Every chunk of an ensemble takes the per-sample BDF, chunks of one sample too; a single
    run takes scipy's BDF; ROBUSTPI_COMPILED=0 (or no numba) the lock-step stack."""
    used = []
    real = driver._sample_bdf.solve

    def spy(*a, **k):
        used.append(a[3].shape[1])
        return real(*a, **k)

    monkeypatch.setattr(driver._sample_bdf, "solve", spy)
    sys = first_order_loop()
    samples = draw(CASES["first_order"][2], 25, 7)
    rp.simulate(sys, T[:41], initial_state=[0.3, 0.0], samples=samples, chunk_size=10,
                progress=False)
    assert used == ([10, 10, 5] if _sample_bdf.NUMBA else [])
    used.clear()
    rp.simulate(sys, T[:41], initial_state=[0.3, 0.0], samples=samples, chunk_size=24,
                progress=False)
    assert used == ([24, 1] if _sample_bdf.NUMBA else [])
    used.clear()
    rp.simulate(sys, T[:41], initial_state=[0.3, 0.0], method="BDF")
    assert used == []
    monkeypatch.setenv("ROBUSTPI_COMPILED", "0")
    rp.simulate(sys, T[:41], initial_state=[0.3, 0.0], samples=samples, chunk_size=24,
                progress=False)
    assert used == []


def test_without_numba_the_stack_runs_in_lock_step_within_tolerance(monkeypatch):
    """The fallback: scipy's BDF on the whole stack, every sample held to its own error test."""
    monkeypatch.setattr(_sample_bdf, "NUMBA", False)
    sys = first_order_loop()
    samples = draw(CASES["first_order"][2], 8, 8)
    ens = rp.simulate(sys, T, initial_state=[0.3, 0.0], samples=samples, method="BDF",
                      progress=False, **TOL)
    alone = one_by_one(sys, [0.3, 0.0], samples, **TOL)
    assert np.max(np.abs(ens.states - alone)) < 1e-4
    one = rp.simulate(sys, T, initial_state=[0.3, 0.0], method="BDF", chunk_size=1,
                      samples={k: v[:1] for k, v in samples.items()}, progress=False, **TOL)
    assert np.array_equal(one.states[:, 0], alone[:, 0])  # a stack of one: the single route


@compiled
@pytest.mark.parametrize("name,value", [("MAX_FACTOR", 1.5), ("MIN_FACTOR", 0.5),
                                        ("NEWTON_MAXITER", 3),
                                        ("KAPPA", (0.0, -0.1, -0.1, -0.05, -0.02, 0.0))])
def test_the_constants_are_the_modules(monkeypatch, name, value):
    """A constant changed in the module moves the result (no copy in the compiled code)."""
    sys = second_order_loop()
    samples = draw(CASES["second_order"][2], 4, 9)
    kw = {"initial_state": [0.5, 0.0, 0.0], "samples": samples, "method": "BDF",
          "progress": False, **TOL}
    before = rp.simulate(sys, T, **kw).states
    monkeypatch.setattr(_sample_bdf, name, value)
    moved = rp.simulate(sys, T, **kw).states
    assert not np.array_equal(moved, before)
    assert np.max(np.abs(moved - before)) < 1e-4  # still BDF, within its accuracy
    monkeypatch.undo()
    assert np.array_equal(rp.simulate(sys, T, **kw).states, before)


_CACHE_SCRIPT = """
import numpy as np, robustpi.ensemble._sample_bdf as m
assert m.__file__.startswith({root!r}), m.__file__
a = np.geomspace(1.0, 1e3, 4)
fun = lambda t, Y: np.stack([-a * (Y[0] - np.cos(t)) + 0.3 * Y[1], -Y[1] + np.sin(3 * t)])
def jac(t, Y, F):
    J = np.zeros((2, 2, a.size)); J[0, 0], J[0, 1], J[1, 1] = -a, 0.3, -1.0
    return J
out = m.solve(fun, jac, np.linspace(0, 2, 5), np.tile([[0.3], [0.1]], (1, 4)), rtol=1e-6,
              atol=1e-9, max_step=np.inf, blowup=1e12)
print(repr(out[:, :, -1].tolist()))
"""


@compiled
@pytest.mark.slow
def test_numbas_cache_follows_the_linear_algebra_it_compiles_in(tmp_path):
    """A change to _linalg.py (whose kernel numba compiles into the BDF's) is not hidden by
    the disk cache: numba alone keys a kernel's cache on its own file only."""
    root = tmp_path / "pkg"
    shutil.copytree(Path(rp.__file__).parent, root / "robustpi",
                    ignore=shutil.ignore_patterns("__pycache__"))
    env = os.environ | {"PYTHONPATH": str(root), "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("ROBUSTPI_COMPILED", None)
    script = _CACHE_SCRIPT.format(root=str(root))

    def run() -> str:
        done = subprocess.run([sys.executable, "-c", script], env=env, cwd=tmp_path,
                              capture_output=True,
                              text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        return done.stdout.strip()

    first = run()
    assert run() == first  # from the cache
    linalg = root / "robustpi" / "ensemble" / "_linalg.py"
    text = linalg.read_text()
    assert text.count("piv = M[col, col]") == 1
    linalg.write_text(text.replace("piv = M[col, col]", "piv = M[col, col] * (1.0 + 1e-3)"))
    assert run() != first


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 6), N=st.integers(1, 9))
def test_batched_linear_algebra_equals_numpy_linalg(seed, n, N):
    """inverse/solve (numpy callers) and invert (the BDF's kernel, compiled if numba is
    there) against numpy.linalg on random well-conditioned matrices."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(N, n, n)) + 3.0 * np.eye(n)
    want = np.linalg.inv(A)
    got = _linalg.inverse(np.ascontiguousarray(A.transpose(1, 2, 0)))
    np.testing.assert_allclose(got.transpose(2, 0, 1), want, rtol=1e-10, atol=1e-12)
    b = rng.normal(size=N * n)
    x = _linalg.solve(got, b)
    ref = np.linalg.solve(A, b.reshape(N, n)[:, :, None])[:, :, 0].reshape(-1)
    np.testing.assert_allclose(x, ref, rtol=1e-9, atol=1e-11)
    if _sample_bdf.NUMBA:
        _sample_bdf._compile()
    out = np.empty((n, n))
    for k in range(N):
        _sample_bdf._invert(A[k].copy(), out)
        np.testing.assert_allclose(out, want[k], rtol=1e-10, atol=1e-12)
    singular = np.zeros((n, n))
    _sample_bdf._invert(singular, out)
    assert not np.all(np.isfinite(out))  # the Newton iteration then fails, as with scipy's LU


def nan_loop(kind: str, counter: list[int] | None = None) -> ct.InterconnectedSystem:
    """rho = sqrt(a) sin t + 0.3 sin y, NaN for a < 0: from t = 0, or only for t > 1."""
    def rho(y, t, p):
        if counter is not None:
            counter[0] += 1
        root = np.sqrt(p["a"] + 0 * t)
        if kind == "t1":
            root = np.where(t > 1.0, root, 1.0)
        return root * np.sin(t) + 0.3 * np.sin(y)

    plant = rp.plants.first_order(rho, b=1.0, params={"a": 0.5})
    if counter is not None:  # its calls are counted: never a tape (which calls no block)
        plant.traceable = False
    return ct.interconnect([plant, rp.controllers.robust_pi(G1)], inplist=[],
                           outlist=["plant.y"], outputs=["y"], name=f"nan_{kind}")


PATHS = {
    "per_sample": {},
    "lock_step": {"own_clocks": False},
    "RK45": {"method": "RK45"},
    "Radau": {"method": "Radau"},
    "LSODA": {"method": "LSODA"},
}


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")
@pytest.mark.parametrize("kind", ["t0", "t1"])
@pytest.mark.parametrize("path", sorted(PATHS))
def test_a_non_finite_right_hand_side_is_named_at_once(monkeypatch, path, kind):
    """Sample 3's right-hand side is NaN (from t = 0, or for t > 1): the run stops with the
    sample, its parameters and the time, within a few thousand right-hand-side calls (before,
    the lock-step stack stepped on a step size that was not a number until the budget)."""
    opts = PATHS[path]
    if path == "per_sample" and not _sample_bdf.NUMBA:
        pytest.skip("numba is not installed")
    if opts.get("own_clocks") is False:
        monkeypatch.setattr(driver, "_own_clocks", lambda *a: False)
    calls = [0]
    a = np.full(6, 0.5)
    a[3] = -1.0
    kw = {"initial_state": [0.3, 0.0], "method": opts.get("method", "BDF"), "progress": False}
    t = T[T <= 3.0]  # past the NaN's onset at t = 1
    rp.simulate(nan_loop(kind, calls), t, samples={"plant.a": a[:3]}, **kw)
    clean = calls[0]  # the first chunk, which runs to the end
    calls[0] = 0
    with pytest.raises(EnsembleSimulationError, match="became non-finite") as err:
        rp.simulate(nan_loop(kind, calls), t, samples={"plant.a": a}, chunk_size=3, **kw)
    assert err.value.samples == [3]
    assert err.value.params == [{"plant.a": -1.0}]
    assert "plant.a': -1.0" in str(err.value)
    if kind == "t0":
        assert err.value.time == 0.0
    else:
        assert 0.8 <= err.value.time <= 1.1, err.value.time
    assert calls[0] - clean < 5000, (calls[0], clean)  # the budget: 2e9 / 6 calls


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")
def test_a_single_run_with_a_non_finite_right_hand_side_stops_at_once():
    """scipy's BDF alone would step on a step size that is not a number until the budget."""
    with pytest.raises(EnsembleSimulationError, match="initial state, t = 0"):
        rp.simulate(nan_loop("t0"), T, initial_state=[0.3, 0.0], params={"plant.a": -1.0},
                    method="BDF", max_evaluations=1e6)
    with pytest.raises(EnsembleSimulationError, match="became non-finite near t = 1"):
        rp.simulate(nan_loop("t1"), T, initial_state=[0.3, 0.0], params={"plant.a": -1.0},
                    method="BDF", max_evaluations=1e6)
