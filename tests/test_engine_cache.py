"""The engine's cache of a system's verified tapes: reused for the same object, rebuilt on
every change a tape bakes in (a block's function, its closure or globals, a constant param,
the system itself), never keeping a system alive."""

import gc
import weakref

import control as ct
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp
from robustpi.ensemble import StackedSystem, _fused

pytestmark = pytest.mark.skipif(not _fused.enabled(), reason="the tape needs numba")

T = np.linspace(0.0, 2.0, 41)
RATE = 1.0  # read by _global_rate as a module global, so the tape bakes it in


def _global_rate(t, x, u, p):
    return -RATE * x + p["c"]


def _block(updfcn, **params):
    return ct.nlsys(updfcn, lambda t, x, u, p: x, states=1, inputs=0, outputs=1,
                    params={"c": 0.5, **params}, name="blk")


def _run(sys, **kw):
    """States of a 3-sample ensemble (the per-sample BDF on the tape)."""
    resp = rp.simulate(sys, T, initial_state=1.0, samples={"c": [0.1, 0.2, 0.3]},
                       progress=False, **kw)
    return np.asarray(resp.states)


def _compile_seconds(sys):
    """The tape build of a new StackedSystem of ``sys`` (0 when the cache gave its tape)."""
    rep = StackedSystem(sys).bind({"c": np.array([0.1, 0.2, 0.3])}, 3).compiled_report()
    assert rep.compiled, rep.reason
    return rep.compile_seconds


def test_the_same_object_reuses_its_tape():
    sys = _block(lambda t, x, u, p: -2.0 * x + p["c"])
    first = _run(sys)
    assert _compile_seconds(sys) == 0.0  # the tape of the first run, not rebuilt
    np.testing.assert_array_equal(_run(sys), first)


def test_a_rebuilt_system_rebuilds():
    _run(_block(lambda t, x, u, p: -2.0 * x + p["c"]))
    assert _compile_seconds(_block(lambda t, x, u, p: -2.0 * x + p["c"])) > 0.0


def test_a_new_update_function_is_followed():
    sys = _block(lambda t, x, u, p: -2.0 * x + p["c"])
    before = _run(sys)
    sys.updfcn = lambda t, x, u, p: -5.0 * x + p["c"]
    after = _run(sys)
    fresh = _run(_block(lambda t, x, u, p: -5.0 * x + p["c"]))
    assert not np.allclose(after, before)
    np.testing.assert_allclose(after, fresh, rtol=1e-12, atol=1e-15)


def test_a_changed_closure_cell_is_followed():
    rate = [2.0]
    sys = _block(lambda t, x, u, p: -rate[0] * x + p["c"])
    before = _run(sys)
    rate[0] = 5.0
    after = _run(sys)
    fresh = _run(_block(lambda t, x, u, p: -5.0 * x + p["c"]))
    assert not np.allclose(after, before)
    np.testing.assert_allclose(after, fresh, rtol=1e-12, atol=1e-15)


def test_a_changed_global_is_followed():
    global RATE
    sys = _block(_global_rate)
    try:
        RATE = 2.0
        before = _run(sys)
        RATE = 5.0
        after = _run(sys)
    finally:
        RATE = 1.0
    fresh = _run(_block(lambda t, x, u, p: -5.0 * x + p["c"]))
    assert not np.allclose(after, before)
    np.testing.assert_allclose(after, fresh, rtol=1e-12, atol=1e-15)


def test_a_changed_int_param_is_followed():
    # an int param is a constant of the tape (a float one is a symbol: no rebuild)
    sys = _block(lambda t, x, u, p: -p["k"] * x + p["c"], k=2)
    before = _run(sys)
    sys.params["k"] = 5
    after = _run(sys)
    fresh = _run(_block(lambda t, x, u, p: -p["k"] * x + p["c"], k=5))
    assert not np.allclose(after, before)
    np.testing.assert_allclose(after, fresh, rtol=1e-12, atol=1e-15)


def test_a_changed_float_param_needs_no_rebuild():
    sys = _block(lambda t, x, u, p: -p["k"] * x + p["c"], k=2.0)
    _run(sys)
    after = _run(sys, params={"k": 5.0})
    assert _compile_seconds(sys) == 0.0
    fresh = _run(_block(lambda t, x, u, p: -5.0 * x + p["c"]))
    np.testing.assert_allclose(after, fresh, rtol=1e-12, atol=1e-15)


def test_a_changed_block_inside_an_interconnection_is_followed():
    g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))

    def loop_of(amplitude):
        plant = rp.plants.first_order(lambda y, t, p: amplitude * np.sin(t))
        return plant, rp.interconnect([plant, rp.controllers.robust_pi(g)], inplist=[],
                                      outlist=["plant.y", "ctrl.u"])

    plant, loop = loop_of(0.5)
    kw = dict(initial_state=[0.2, 0.0], samples={"ctrl.kp": [3.0, 4.0]}, progress=False)
    before = np.asarray(rp.simulate(loop, T, **kw).states)
    other, _ = loop_of(1.5)
    plant.updfcn = other.updfcn  # the same block object, a new function
    after = np.asarray(rp.simulate(loop, T, **kw).states)
    fresh = np.asarray(rp.simulate(loop_of(1.5)[1], T, **kw).states)
    assert not np.allclose(after, before)
    np.testing.assert_allclose(after, fresh, rtol=1e-12, atol=1e-15)


def test_the_cache_keeps_no_system_alive():
    sys = _block(lambda t, x, u, p: -2.0 * x + p["c"])
    _run(sys)
    ref = weakref.ref(sys)
    del sys
    gc.collect()
    assert ref() is None


def test_an_untraceable_system_is_cached_without_keeping_it():
    def update(t, x, u, p):
        return -float(np.max(x)) * x + p["c"]  # float(): does not trace

    sys = _block(update)
    first = _run(sys)
    np.testing.assert_array_equal(_run(sys), first)
    ref = weakref.ref(sys)
    del sys
    gc.collect()
    assert ref() is None


@settings(max_examples=8)
@given(a=st.floats(0.5, 4.0), b=st.floats(0.5, 4.0), k=st.integers(1, 4))
def test_every_change_is_followed(a, b, k):
    """A random first design, then a change of its rate (closure) and of an int param:
    each run equals the run of a freshly built system of the same design."""
    rate = [a]
    sys = _block(lambda t, x, u, p: -rate[0] * p["k"] * x + p["c"], k=k)
    for rate[0], sys.params["k"] in ((a, k), (b, k), (b, k + 1)):
        got = _run(sys)
        r, kk = rate[0], sys.params["k"]
        fresh = _run(_block(lambda t, x, u, p, r=r: -r * p["k"] * x + p["c"], k=kk))
        np.testing.assert_allclose(got, fresh, rtol=1e-12, atol=1e-15)
