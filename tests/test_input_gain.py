"""Input gains b for every plant, and every design check that uses b_low (issue 13)."""

import control as ct
import numpy as np
import pytest

import robustpi as rp

tn = rp.tuning
B = rp.UncertainReal(1.0, range=(0.8, 1.2))


def _rho1(y, t, p):
    return 0.3 * np.sin(3 * t) + 0.2 * y


def test_every_plant_factory_takes_b():
    rng = np.random.default_rng(0)
    gain = rp.plants.StateGain(lambda x, p: 1.0 + 0.2 * np.sin(x[0]), low=0.8, high=1.2)
    plants = {
        "first_order": (rp.plants.first_order(_rho1, b=B), 1),
        "first_order_state": (rp.plants.first_order(_rho1, b=gain), 1),
        "second_order": (rp.plants.second_order(lambda x1, x2, t, p: 0.0 * x1, gain), 2),
        "cascade4": (rp.plants.cascade4(b=B), 4),
        "chain": (rp.plants.chain(5, b=2.0), 5),
        "pendulum": (rp.plants.pendulum_dc_motor(inv_J=B), 2),
    }
    for label, (plant, n) in plants.items():
        key = "plant.inv_J" if label == "pendulum" else "plant.b"
        x, u = rng.normal(size=(n, 30)), rng.normal(size=(1, 30))
        du = plant.updfcn(0.3, x, u + 1.0, plant.params) - plant.updfcn(0.3, x, u, plant.params)
        if key in plant.params:
            assert plant.info.param_domains[key] == "positive", label
            np.testing.assert_allclose(du[n - 1], plant.params[key], rtol=1e-12, err_msg=label)
            assert plant.info.input_gain[0] > 0
        else:  # a StateGain is evaluated on the state
            np.testing.assert_allclose(du[n - 1], 1.0 + 0.2 * np.sin(x[0]), rtol=1e-12)
            assert plant.info.input_gain == (0.8, 1.2)
        np.testing.assert_allclose(du[: n - 1], 0.0, atol=1e-15)
    assert rp.plants.first_order(_rho1, b=B).uncertainty.names == ["plant.b"]
    # the paper's plants without b keep their params (b = 1 is not stored)
    assert rp.plants.first_order(_rho1).params == {}
    assert "plant.b" not in rp.plants.cascade4().params


@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan, "1", rp.UncertainReal(0.5, range=(0.0, 1.0)),
                                 lambda x, p: 1.0])
def test_bad_input_gain_names_b(bad):
    for make in (lambda b: rp.plants.first_order(_rho1, b=b),
                 lambda b: rp.plants.second_order(lambda *a: 0.0, b),
                 lambda b: rp.plants.cascade4(b=b),
                 lambda b: rp.plants.chain(3, b=b)):
        with pytest.raises(ValueError, match="'b"):
            make(bad)
    with pytest.raises(ValueError, match="'b'"):
        rp.plants.StateGain(lambda x, p: 1.0, low=0.0)
    with pytest.raises(ValueError, match="'b'"):
        rp.plants.StateGain(lambda x, p: 1.0, low=1.0, high=0.5)
    with pytest.raises(ValueError, match="'params' must not contain 'b'"):
        rp.plants.first_order(_rho1, b=1.0, params={"b": 1.0})


def test_design_checks_use_b_low():
    g = tn.design_first_order(0.4, 0.005, b=B)
    # rbar bounds |rho| everywhere; rho/b is bounded by r_bar/b_low, and (14b) uses
    # kd/(b_low kp)
    assert tn.ultimate_bound(g, 0.4, b_low=B) == pytest.approx(0.005, rel=1e-9)
    assert tn.ultimate_bound(g, lumped=0.4 / 0.8) == pytest.approx(0.005, rel=1e-9)
    assert tn.effective_k(g, B) == pytest.approx(g.kd / (0.8 * g.kp))
    assert tn.check_conditions(g, 0.4, b_low=B).ok
    assert tn.check_conditions(g, 0.4, b_low=0.8).checks[1].lhs == pytest.approx(g.M2)
    assert tn.check_conditions(g, b_low=0.8, lumped=0.5).ok
    same = tn.design_first_order(0.4, 0.005, b_low=0.8)
    assert same == g == tn.design_first_order(None, 0.005, b_low=0.8, lumped=0.5)
    with pytest.raises(ValueError, match="not both"):
        tn.design_first_order(0.4, 0.005, b=B, b_low=0.8)
    with pytest.raises(ValueError, match="'b"):
        tn.design_first_order(0.4, 0.005, b=rp.UncertainReal(0.5, range=(-0.5, 1.0)))
    assert rp.plants.gain_bounds(rp.plants.StateGain(lambda x, p: 2.0, low=1.5)) == (1.5, np.inf)


def test_first_order_design_with_uncertain_b_verified_over_the_set():
    """Issue 13: b in [0.8, 1.2], rho = 0.3 sin 3t + 0.2 y, target |y| <= 0.005.

    rho is bounded by 0.3 + 0.2*|y| <= 0.4 on |y| <= 0.5, which contains the
    whole run from y(0) = 0.2; the design takes b, so it works with the
    lumped rho/b <= 0.4/0.8 and k = kd/(0.8 kp).
    """
    target = 0.005
    gains = tn.design_first_order(0.4, target, b=B)
    plant = rp.plants.first_order(_rho1, b=B)
    ctrl = rp.controllers.robust_pi(gains)
    loop = ct.interconnect([plant, ctrl], inplist=[], outlist=["plant.y", "ctrl.u"],
                           outputs=["y", "u"])
    rep = rp.verification.verify(loop, bound=target, signal="y", after=3.0, nsamples=40,
                                 timepts=np.linspace(0.0, 10.0, 1001), initial_state=[0.2, 0.0],
                                 progress=False, rtol=1e-7, atol=1e-10)
    assert rep.ok, str(rep)
    assert rep.peak.size == 42 and np.all(rep.peak <= target)
    assert rep.samples["plant.b"].min() == 0.8 and rep.samples["plant.b"].max() == 1.2
    # the same gains designed as if b = 1 (r_bar not scaled, k = kd/kp) give a larger bound
    naive = tn.design_first_order(0.4, target)
    assert tn.ultimate_bound(naive, 0.4 / 0.8) > target


def test_state_dependent_b_loop():
    """b(y) = 1 + 0.2 sin(5 y) with declared bounds [0.8, 1.2]: the design with b_low holds."""
    gain = rp.plants.StateGain(lambda x, p: 1.0 + 0.2 * np.sin(5 * x[0]), low=0.8, high=1.2)
    gains = tn.design_first_order(0.4, 0.005, b=gain)
    plant = rp.plants.first_order(_rho1, b=gain)
    loop = ct.interconnect([plant, rp.controllers.robust_pi(gains)], inplist=[],
                           outlist=["plant.y"])
    resp = rp.simulation.simulate(loop, np.linspace(0, 10, 2001), initial_state=[0.2, 0.0])
    assert np.max(np.abs(np.asarray(resp.outputs).reshape(-1)[resp.time >= 3.0])) <= 0.005


def test_chain_rho_scales_with_b_low_and_the_cancellation_residual():
    lams = np.array([1.0, 3.0, 3.0])
    one = tn.chain_rho(lams, {2: 0.02}, {4: 0.5})
    unc = tn.chain_rho(lams, {2: 0.02}, {4: 0.5}, b=B)
    assert unc.b_low == 0.8
    assert unc.rho0 == pytest.approx(one.rho0 / 0.8)
    # the cancellation leaves (1 - b) K_lam x: max|1 - b| = 0.2 times ||lam||
    assert unc.rho1 == pytest.approx((3.0 * 0.02 + 0.2 * np.linalg.norm(lams)) / (0.8 * 0.5))


def test_state_dependent_b_identity():
    """docs/notes.rst: w = y/b - z/k obeys w' = S_M2[z] + rho/b + y*(1/b)' for b = b(y)."""
    gain = rp.plants.StateGain(lambda x, p: 1.0 + 0.2 * np.sin(5 * x[0]), low=0.8, high=1.2)
    gains = tn.design_first_order(0.4, 0.005, b=gain)
    plant = rp.plants.first_order(_rho1, b=gain)
    ctrl = rp.controllers.robust_pi(gains)
    rng = np.random.default_rng(3)
    y, z, t = rng.normal(scale=0.3, size=(1, 200)), rng.normal(size=(1, 200)), 0.7
    u = ctrl.outfcn(t, z, y, ctrl.params)
    dy = plant.updfcn(t, y, u, plant.params)[0]
    dz = ctrl.updfcn(t, z, y, ctrl.params)[0]
    b = 1.0 + 0.2 * np.sin(5 * y[0])
    db = 1.0 * 5 * 0.2 * np.cos(5 * y[0]) * dy
    k = gains.kd / gains.kp
    dw = dy / b - y[0] * db / b**2 - dz / k
    rhs = rp.sat(z[0], gains.M2) + _rho1(y[0], t, {}) / b + y[0] * (-db / b**2)
    np.testing.assert_allclose(dw, rhs, rtol=1e-10, atol=1e-12)
