"""Baseline controllers meet their textbook guarantees; sign() loops simulate safely (issue 6)."""


import control as ct
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp
from robustpi import metrics
from robustpi.controllers import baselines as bl
from robustpi.discontinuous import closed_loop


def first_order_loop(ctrl, rho):
    plant = rp.plants.first_order(rho)
    return closed_loop(plant, ctrl)


@settings(max_examples=3, deadline=None)
@given(
    k=st.floats(1.5, 4.0),
    frac=st.floats(0.2, 0.8),
    y0=st.floats(0.3, 1.5),
    omega=st.floats(1.0, 8.0),
)
def test_sign_smc_reaches_zero_before_s0_over_k_minus_rbar(k, frac, y0, omega):
    rbar = frac * k
    loop = first_order_loop(rp.controllers.sign_smc(k), lambda y, t, p: rbar * np.sin(omega * t))
    h = 1e-4
    bound = rp.tuning.baseline.sign_smc_reaching_time(y0, k, rbar)
    t = np.arange(0.0, bound + 0.5, h)
    resp = rp.simulate(loop, t, initial_state=[y0], method="Euler", step=h)
    # in the discretised sliding mode |y| <= (k + rbar)*h
    t_reach = metrics.reaching_time(resp, "y", band=(k + rbar) * h * 1.01)
    assert t_reach <= bound + 2 * h
    # ... and it is finite-time, not asymptotic: y hits the band, not just approaches it
    assert metrics.observed_bound(resp, "y", after=bound + 2 * h) <= (k + rbar) * h * 1.01


def test_sign_smc_reaching_time_needs_k_above_rbar():
    with pytest.raises(ValueError, match="k > r_bar"):
        rp.tuning.baseline.sign_smc_reaching_time(1.0, 1.0, 1.5)


def test_boundary_layer_ultimate_bound_phi_rbar_over_k():
    k, phi, rbar = 2.0, 0.05, 1.2
    ctrl = rp.controllers.boundary_layer_smc(k, phi)
    loop = first_order_loop(ctrl, lambda y, t, p: rbar * np.sin(0.5 * t) * np.ones_like(y))
    t = np.linspace(0.0, 20.0, 4001)
    resp = rp.simulation.simulate(loop, t, initial_state=[1.0])  # continuous: LSODA is allowed
    observed = metrics.observed_bound(resp, "y", after=2.0)
    assert observed <= phi * rbar / k * (1 + 1e-6)
    assert observed >= 0.9 * phi * rbar / k  # the bound is attained (rho reaches +-rbar)
    assert not ctrl.info.discontinuous


def test_super_twisting_converges_in_finite_time_with_continuous_u():
    C = 1.0  # |d/dt (0.3 + 0.5 sin 2t)| <= 1
    k1, k2 = rp.tuning.super_twisting_gains(C)
    assert rp.tuning.check_super_twisting(k1, k2, C).ok
    rho = lambda y, t, p: 0.3 + 0.5 * np.sin(2 * t) + 0 * y  # noqa: E731
    st_loop = first_order_loop(rp.controllers.super_twisting(k1, k2), rho)
    h = 1e-4
    t = np.arange(0.0, 5.0 + h / 2, h)
    resp = rp.simulate(st_loop, t, initial_state=[1.0, 0.0], method="Euler", step=h)
    y, u = resp.outputs[0], resp.outputs[1]
    # second-order sliding: |s| = O(h^2) after finite time, u estimates -rho
    assert metrics.observed_bound(t, y, after=4.0) < 1e-6
    assert np.max(np.abs(u + rho(0, t, {}))[t >= 4.0]) < 1e-2
    # the super-twisting u is continuous; the relay of (2) on the same loop is not
    relay = rp.simulate(first_order_loop(rp.controllers.sign_smc(2.0), rho),
                        t[t <= 2.0], initial_state=[1.0], method="Euler", step=h)
    # (TV of the relay ~ 2k/h; of the super-twisting u, |drho/dt| plus O(1) discretisation)
    assert metrics.chattering(resp, "u", after=4.0) < 10.0
    assert metrics.chattering(relay, "u", after=1.0) > 1e4


def test_super_twisting_conditions_fail_when_k2_below_C():
    rep = rp.tuning.check_super_twisting(5.0, 0.5, 1.0)
    assert not rep.ok
    with pytest.raises(ValueError, match="k2 > C"):
        rep.raise_if_failed()


@settings(max_examples=10, deadline=None)
@given(C=st.floats(1e-3, 1e3), ratio=st.floats(1.01, 10.0), margin=st.floats(1.0, 3.0))
def test_super_twisting_gain_helper_meets_its_conditions(C, ratio, margin):
    k1, k2 = rp.tuning.super_twisting_gains(C, k2_ratio=ratio, margin=margin)
    assert rp.tuning.check_super_twisting(k1, k2, C).ok
    assert k2 == pytest.approx(ratio * C)


def test_twisting_drives_double_integrator_to_origin_in_finite_time():
    C, Km, KM = 0.5, 0.8, 1.0
    r1, r2 = rp.tuning.twisting_gains(C, Km, KM)
    assert rp.tuning.check_twisting(r1, r2, C, Km, KM).ok
    plant = rp.plants.second_order(
        lambda x1, x2, t, p: C * np.sin(3 * t) + 0 * x1, b=rp.UncertainReal(0.9, range=(Km, KM))
    )
    loop = closed_loop(plant, rp.controllers.twisting(r1, r2))
    h = 1e-4
    t = np.arange(0.0, 8.0 + h / 2, h)
    for b in (Km, KM):
        resp = rp.simulate(loop, t, initial_state=[1.0, 0.0], params={"plant.b": b},
                           method="Euler", step=h)
        assert metrics.observed_bound(resp, "x1", after=6.0) < 1e-4
        assert metrics.observed_bound(resp, "x2", after=6.0) < 1e-2


def test_linear_pi_rejects_constant_perturbation():
    ctrl = rp.controllers.linear_pi(4.0, 4.0)
    loop = first_order_loop(ctrl, lambda y, t, p: 0.7 + 0 * y)
    resp = rp.simulation.simulate(loop, np.linspace(0, 15, 1501), initial_state=[1.0, 0.0])
    assert abs(resp.outputs[0][-1]) < 1e-5
    assert resp.states[1][-1] == pytest.approx(-0.7, abs=1e-5)


def test_input_conventions_match_the_robust_pi_family():
    g = rp.RobustPIGains(2, 0.4, 50, 2, 1.2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    pairs = [
        (rp.controllers.robust_pi(g), {}),
        (rp.controllers.robust_pi(g, reference=True), {"reference": True}),
        (rp.controllers.sliding_pi(g, 1.0, (1.0, 0.0)), {"variable": "sigma", "lam": 1.0}),
        (rp.controllers.sliding_pi(g, 1.0, (1.0, 0.0), reference=True),
         {"variable": "sigma", "lam": 1.0, "reference": True}),
        (rp.controllers.cascade_pi(g, [1, 2, 3], (1.0, 0.1)),
         {"variable": "cascade", "lam": [1, 2, 3]}),
    ]
    for ref, kw in pairs:
        for c in (
            bl.sign_smc(1.0, **kw),
            bl.boundary_layer_smc(1.0, 0.1, **kw),
            bl.super_twisting(1.0, 1.0, **kw),
            bl.linear_pi(1.0, 1.0, **kw),
        ):
            assert c.input_labels == ref.input_labels
            assert c.output_labels == ["u"]
    assert bl.twisting(2.0, 1.0).input_labels == ["x1", "x2"]


def test_sigma_and_cascade_surfaces_and_broadcasting():
    c = bl.sign_smc(2.0, variable="sigma", lam=3.0)
    u = c.outfcn(0.0, np.zeros(0), np.array([[1.0, -1.0, 0.1], [-2.0, 4.0, -0.2]]), c.params)
    np.testing.assert_allclose(u, [[-2.0, -2.0, -2.0]])  # sigma = 3*x1 + x2 = [1, 1, 0.1]
    u = c.outfcn(0.0, np.zeros(0), np.array([[1.0, -1.0], [-4.0, 4.0]]), c.params)
    np.testing.assert_allclose(u, [[2.0, -2.0]])  # sigma = [-1, 1]
    c = bl.linear_pi(1.0, 0.5, variable="cascade", lam=[1.0, 2.0, 3.0])
    x = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
    # sigma = x4 + x1 + 2 x2 + 3 x3; u = -sigma + z - (x2 + 2 x3 + 3 x4)
    np.testing.assert_allclose(c.outfcn(0, np.array([[0.5, 0.5]]), x, c.params), [[-0.5, -2.5]])
    np.testing.assert_allclose(c.updfcn(0, np.array([[0.5, 0.5]]), x, c.params), [[-0.5, -1.0]])
    # params are namespaced and can be overridden, also by (N,) arrays
    c = bl.super_twisting(1.0, 2.0, name="st")
    assert set(c.params) == {"st.k1", "st.k2"}
    out = c.outfcn(0, np.zeros((1, 2)), np.array([[4.0, 4.0]]), {"st.k1": np.array([1.0, 2.0]),
                                                                 "st.k2": 1.0})
    np.testing.assert_allclose(out, [[-2.0, -4.0]])


def test_bad_arguments_name_the_parameter():
    with pytest.raises(ValueError, match="'k'"):
        bl.sign_smc(-1.0)
    with pytest.raises(ValueError, match="'phi'"):
        bl.boundary_layer_smc(1.0, 0.0)
    with pytest.raises(ValueError, match="'lam'"):
        bl.sign_smc(1.0, variable="sigma")
    with pytest.raises(ValueError, match="'variable'"):
        bl.sign_smc(1.0, variable="x")
    with pytest.raises(ValueError, match="r1 > r2"):
        bl.twisting(1.0, 2.0)
    with pytest.raises(ValueError, match="'k1'"):
        bl.super_twisting(np.nan, 1.0)
    with pytest.raises(ValueError, match="'gain'"):
        bl.sign_smc(1.0, gain=3.0)


def test_every_adaptive_method_is_refused_on_sign_loops_single_and_ensemble():
    plant = rp.plants.first_order(lambda y, t, p: 0.5 * np.sin(t) + 0 * y)
    ctrl = rp.controllers.sign_smc(2.0)
    assert ctrl.info.discontinuous
    loops = [
        closed_loop(plant, ctrl),
        ct.interconnect([plant, ctrl], inplist=[], outlist=["plant.y"], outputs=["y"]),
    ]
    t = np.linspace(0.0, 1.0, 11)
    for loop in loops:
        for method in ("BDF", "Radau", "LSODA", "RK45", "RK23", "DOP853"):
            with pytest.raises(ValueError, match="discontinuous"):
                rp.simulate(loop, t, initial_state=[1.0], method=method)
            with pytest.raises(ValueError, match="discontinuous"):
                rp.simulate(loop, t, initial_state=[1.0], method=method,
                            samples={"ctrl.k": [1.0, 2.0]})
        with pytest.raises(ValueError, match="step"):
            rp.simulate(loop, t, initial_state=[1.0])  # a sign loop needs a fixed step
    # smooth controllers are not affected
    loop = closed_loop(plant, rp.controllers.boundary_layer_smc(2.0, 0.1))
    rp.simulate(loop, t, initial_state=[1.0], method="BDF")


def test_fixed_step_matches_lsoda_on_smooth_loop_and_converges_on_sign_loop():
    g = rp.RobustPIGains(3, 1, 5, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    plant = rp.plants.first_order(lambda y, t, p: 0.5 * np.sin(t) + 0.3 * np.sin(y))
    loop = closed_loop(plant, rp.controllers.robust_pi(g))
    t = np.linspace(0.0, 3.0, 301)
    ref = rp.simulation.simulate(loop, t, initial_state=[1.0, 0.0])
    errs = [np.max(np.abs(rp.simulate(loop, t, initial_state=[1.0, 0.0], method="RK4",
                                      step=h).states - ref.states))
            for h in (1e-2, 5e-3)]
    # (not fourth order: S_M1[gamma] has a kink where gamma(L*y) = M1)
    assert errs[1] < errs[0] / 2 and errs[1] < 1e-4
    # sign loop: the fixed-step solution converges to the Filippov one, y = 0 after 1/(2 - 0.5)
    sloop = closed_loop(rp.plants.first_order(lambda y, t, p: 0.5 + 0 * y),
                        rp.controllers.sign_smc(2.0))
    errs = []
    for h in (1e-2, 1e-3, 1e-4):
        r = rp.simulate(sloop, np.linspace(0, 1.0, 11), initial_state=[1.0], method="Euler",
                        step=h)
        exact = np.maximum(1.0 - 1.5 * r.time, 0.0)
        errs.append(np.max(np.abs(r.outputs[0] - exact)))
    assert errs[0] > errs[1] > errs[2] and errs[2] < 5e-4


def test_super_twisting_joint_evaluation_equals_outfcn_and_updfcn():
    """The engine's joint (u, dv/dt) of the super-twisting block equals python-control's two
    functions, at s = 0 too (sign(0) = 0) and over a sample axis with per-sample gains."""
    ctrl = rp.controllers.super_twisting(3.0, 2.0, variable="sigma", lam=2.0)
    rng = np.random.default_rng(5)
    u = rng.normal(size=(2, 40))
    u[:, 0] = 0.0
    x = rng.normal(size=(1, 40))
    p = dict(ctrl.params) | {"ctrl.k1": rng.uniform(1, 5, 40)}
    y, dx = ctrl.info.output_and_update(0.1, x, u, p)
    np.testing.assert_array_equal(y, ctrl.outfcn(0.1, x, u, p))
    np.testing.assert_array_equal(dx, ctrl.updfcn(0.1, x, u, p))
    assert dx[0, 0] == 0.0
