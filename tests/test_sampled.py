"""Sampled-data simulation with a zero-order hold (issue 6)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp
from robustpi import metrics
from robustpi.discontinuous import closed_loop


def smooth_setup():
    """First-order plant of Example 1 tracking sin(t/2), robust PI with a mild L = 5."""
    plant = rp.plants.first_order(
        lambda y, t, p: p["a"] * np.sin(t / 4) + np.sin(y), params={"a": 0.5}
    )
    ref = rp.reference.sinusoid(1.0, 0.5)
    gains = rp.RobustPIGains(3, 1, 5, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    return plant, rp.controllers.robust_pi(gains, reference=True), ref


def test_sampled_converges_to_continuous_as_Ts_shrinks_first_order():
    plant, ctrl, ref = smooth_setup()
    t = np.linspace(0.0, 4.0, 4001)
    cont = rp.simulation.simulate(closed_loop(plant, ctrl, ref), t, initial_state=[0.2, 0.0])
    errors = []
    steps = (0.02, 0.01, 0.005, 0.0025)
    for Ts in steps:
        r = rp.simulate_sampled(plant, rp.sampled(ctrl, Ts), 4.0, 0.2, reference=ref)
        errors.append(np.max(np.abs(np.interp(t, r.time, r.outputs[0]) - cont.outputs[0])))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    # zero-order hold: error O(Ts), each halving of Ts halves it
    assert np.all((ratios > 1.7) & (ratios < 2.5)), (errors, ratios)
    assert errors[-1] < 5e-3


def test_between_samples_the_plant_is_integrated_exactly():
    # y' = u, linear PI: the sampled loop is exactly y[k+1] = y[k] + Ts*u[k],
    # u[k] = -kp*y[k] + z[k], z[k+1] = z[k] - Ts*ki*y[k]; y is linear in t between samples
    kp, ki, Ts = 2.0, 1.5, 0.05
    plant = rp.plants.first_order(lambda y, t, p: 0.0 * y)
    r = rp.simulate_sampled(plant, rp.sampled(rp.controllers.linear_pi(kp, ki), Ts),
                            2.0, 1.0, max_step=0.01)
    y, z = 1.0, 0.0
    ys = []
    for _ in range(41):
        ys.append(y)
        u = -kp * y + z
        y, z = y + Ts * u, z - Ts * ki * y
    on_samples = r.outputs[0][::5]
    np.testing.assert_allclose(on_samples, ys, rtol=0, atol=1e-13)
    mid = r.outputs[0][2::5]  # t_k + 2/5 Ts, k = 0..39
    np.testing.assert_allclose(mid, np.array(ys[:-1]) + 0.4 * np.diff(ys), atol=1e-13)
    # u is the held staircase
    assert np.all(r.outputs[1][:5] == r.outputs[1][0])


def test_lsoda_and_rk4_between_samples_agree():
    plant, ctrl, ref = smooth_setup()
    a = rp.simulate_sampled(plant, rp.sampled(ctrl, 0.01), 2.0, 0.2, reference=ref)
    b = rp.simulate_sampled(plant, rp.sampled(ctrl, 0.01), 2.0, 0.2, reference=ref,
                            plant_method="lsoda")
    np.testing.assert_allclose(a.states, b.states, atol=1e-8)


def test_sampled_sign_smc_chatters_within_k_plus_rbar_times_Ts():
    k, rbar = 2.0, 0.8
    plant = rp.plants.first_order(lambda y, t, p: rbar * np.sin(2 * t) + 0 * y)
    bounds = []
    for Ts in (1e-2, 1e-3):
        r = rp.simulate_sampled(plant, rp.sampled(rp.controllers.sign_smc(k), Ts), 3.0, 1.0)
        observed = metrics.observed_bound(r, "y", after=1.0 / (k - rbar) + Ts)
        assert observed <= (k + rbar) * Ts
        bounds.append(observed)
        # u switches at the sampling rate in the sliding mode
        assert metrics.chattering(r, "u", after=1.5) > 0.3 * 2 * k / Ts
    assert bounds[1] < bounds[0] / 5


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), std=st.floats(1e-3, 0.1))
def test_noise_is_seeded_and_quantisation_and_limits_apply(seed, std):
    plant = rp.plants.first_order(lambda y, t, p: 0.3 + 0 * y)
    ctrl = rp.controllers.linear_pi(5.0, 2.0)
    run = lambda s: rp.simulate_sampled(  # noqa: E731
        plant, rp.sampled(ctrl, 0.01, noise=std, seed=s), 1.0, 1.0)
    a, b, c = run(seed), run(seed), run(seed + 1)
    np.testing.assert_array_equal(a.outputs, b.outputs)
    assert np.max(np.abs(a.outputs - c.outputs)) > 0
    quiet = rp.simulate_sampled(plant, rp.sampled(ctrl, 0.01), 1.0, 1.0)
    assert 0 < np.max(np.abs(a.outputs[0] - quiet.outputs[0])) < 1.0

    # quantised measurement: a pure P law (tiny ki) outputs multiples of kp*q
    q = 0.05
    p_only = rp.controllers.linear_pi(4.0, 1e-12)
    r = rp.simulate_sampled(plant, rp.sampled(p_only, 0.01, quantization=q), 1.0, 0.73)
    steps = r.outputs[1] / (4.0 * q)
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)

    r = rp.simulate_sampled(plant, rp.sampled(ctrl, 0.01, u_limits=1.5), 1.0, 1.0)
    assert np.max(np.abs(r.outputs[1])) == pytest.approx(1.5)


def test_second_order_and_cascade_plants_connect_by_name():
    g = rp.RobustPIGains(5, 1, 60, 3, 2.78, rp.Gamma(rp.ARCTAN, 60, 1 / 60**2, 0.5))
    plant = rp.plants.pendulum_dc_motor()
    ctrl = rp.controllers.sliding_pi(g, 1.0, rp.controllers.example_rho_l, form="example",
                                     reference=True)
    ref = rp.reference.sinusoid(1.0, 1.0, order=2)
    r = rp.simulate_sampled(plant, rp.sampled(ctrl, 1e-3), 3.0, [0.5, 0.0], reference=ref)
    assert r.output_labels == ["x1", "x2", "r", "dr", "ddr", "u"]
    assert r.state_labels == ["plant_x1", "plant_x2", "ctrl_z"]
    e1 = r.outputs[0] - r.outputs[2]
    assert metrics.observed_bound(r.time, e1, after=2.5) < 0.1
    cas = rp.plants.cascade4()
    st_ctrl = rp.controllers.super_twisting(2.0, 1.0, variable="cascade", lam=[1, 2, 3])
    r = rp.simulate_sampled(cas, rp.sampled(st_ctrl, 1e-2), 0.5, [0.1, 0, 0, 0])
    assert r.state_labels[-1] == "ctrl_v"


def test_bad_arguments():
    plant, ctrl, ref = smooth_setup()
    with pytest.raises(ValueError, match="'r'"):
        rp.simulate_sampled(plant, rp.sampled(ctrl, 0.01), 1.0, 0.0)  # no reference
    with pytest.raises(ValueError, match="'Ts'"):
        rp.sampled(ctrl, 0.0)
    with pytest.raises(ValueError, match="'Ts' is required"):
        rp.simulate_sampled(plant, ctrl, 1.0, 0.0, reference=ref)
    with pytest.raises(ValueError, match="u_limits"):
        rp.sampled(ctrl, 0.01, u_limits=(2.0, 1.0))
    with pytest.raises(ValueError, match="noise"):
        rp.sampled(ctrl, 0.01, noise=-1.0)
    with pytest.raises(ValueError, match="shorter than one sample"):
        rp.simulate_sampled(plant, rp.sampled(ctrl, 0.1), 0.05, 0.0, reference=ref)


def test_sampled_robust_pi_needs_Ts_times_its_slope_below_about_2():
    # Example 1 gains: slope kp*L*gamma'(0) = 150 1/s. At Ts = 10 ms (Ts*slope = 1.5) the
    # sampled loop keeps |e| within y_bar of (16); at 20 ms (3.0) it chatters like a relay.
    # (Ts*slope < 2 is necessary for the linearised loop, not sufficient: it already
    # chatters at 12.5 ms, Ts*slope = 1.875.)
    plant = rp.plants.first_order(
        lambda y, t, p: p["a"] * np.sin(t / 4) + np.sin(y), params={"a": 0.5}
    )
    ref = rp.reference.sinusoid(1.0, 0.5)
    gains = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    ctrl = rp.controllers.robust_pi(gains, reference=True)
    ybar = rp.tuning.ultimate_bound(gains, 1.5)
    out = {}
    for Ts in (0.01, 0.02):
        r = rp.simulate_sampled(plant, rp.sampled(ctrl, Ts), 6.0, 0.2, reference=ref,
                                max_step=Ts / 2)
        e = r.outputs[0] - r.outputs[1]
        out[Ts] = (metrics.observed_bound(r.time, e, after=3.0),
                   metrics.chattering(r, "u", after=3.0))
    assert out[0.01][0] <= ybar and out[0.01][1] < 1.0
    assert out[0.02][0] > ybar and out[0.02][1] > 100.0


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("plant_method", ["rk4", "lsoda"])
def test_finite_escape_raises_instead_of_stalling(plant_method):
    """y' = u + y^2 from y = 5 escapes in finite time; both plant integrators must raise."""
    gains = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    plant = rp.plants.first_order(lambda y, t, p: p["c"] * y**2, params={"c": 1.0})
    ctrl = rp.controllers.robust_pi(gains)
    with pytest.raises(RuntimeError, match="diverged"):
        rp.simulate_sampled(plant, rp.sampled(ctrl, 0.01), 3.0, 5.0, plant_method=plant_method)
