"""Plant (21), controller (23), the bounds (26)-(27) and Proposition 3 (issue 3)."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp

L = 60.0
GAINS = rp.RobustPIGains(
    kp=5.0, kd=2.5, L=L, M1=3.0, M2=2.5, gamma=rp.Gamma(rp.ARCTAN, L, 1 / L**2, 0.5)
)
"""Test design: r_bar = 1/b_low = 2 satisfies (14). kd/kp = 0.5 and k_b = 2 give
the integral state the rate k*k_b = 1 1/s, so its transient is over by t = 8 s."""
B_LOW, B_HIGH = 0.5, 2.0
K_B, K_A, LAM = 2.0, 0.5, 1.0
T_CHECK, T_END = 8.0, 12.0


def _rho(x1, x2, t, p):
    """|rho| <= k_b*(|t0| + |t1|) + k_a*(|t2||x1| + |t3||x2|) <= k_b + k_a*||x|| (22)."""
    return K_B * (p["t0"] + p["t1"] * np.sin(p["w"] * t + p["ph"])) + K_A * (
        p["t2"] * np.sin(x1) + p["t3"] * x2
    )


def _switching(x1, x2, t, p):
    """A smoothed square wave of amplitude k_b and period 8 s: admissible under (22)."""
    return K_B * np.tanh(20.0 * np.sin(2 * np.pi * t / 8.0))


def _loop(rho, b, params=None, form="paper23"):
    plant = rp.plants.second_order(rho, b, params=params)
    ctrl = rp.controllers.sliding_pi(GAINS, LAM, (K_B, K_A), form=form)
    return ct.interconnect(
        [plant, ctrl], inplist=[], outlist=["plant.x1", "plant.x2", "ctrl.u"],
        outputs=["x1", "x2", "u"],
    )


def _sigma(sys, x0, t_end=T_END):
    t = np.linspace(0.0, t_end, int(200 * t_end) + 1)
    resp = rp.simulation.simulate(sys, t, initial_state=[x0[0], x0[1], 0.0])
    return t, LAM * resp.outputs[0] + resp.outputs[1]


# --- blocks -------------------------------------------------------------------------


def test_plant_block_signals_params_and_formula():
    plant = rp.plants.second_order(
        lambda x1, x2, t, p: p["a"] * np.sin(x1) + 0.3 * x2 * np.cos(t),
        rp.UncertainReal(1.0, plusminus=0.5),
        params={"a": rp.UncertainReal(0.5, range=(0.2, 0.6))},
    )
    assert plant.input_labels == ["u"]
    assert plant.output_labels == ["x1", "x2"]
    assert plant.state_labels == ["x1", "x2"]
    assert plant.params == {"plant.b": 1.0, "plant.a": 0.5}
    assert plant.uncertainty.names == ["plant.b", "plant.a"]
    # broadcasting over a trailing sample axis, params as (N,) arrays
    x = np.array([[0.1, -0.7, 2.0], [1.0, 0.5, -0.2]])
    u = np.array([[0.3, -1.0, 2.0]])
    p = {"plant.b": np.array([0.5, 1.0, 1.5]), "plant.a": np.array([0.2, 0.4, 0.6])}
    dx = plant.updfcn(1.3, x, u, p)
    expected = p["plant.a"] * np.sin(x[0]) + 0.3 * x[1] * np.cos(1.3) + p["plant.b"] * u[0]
    np.testing.assert_allclose(dx, np.stack([x[1], expected]))
    np.testing.assert_allclose(plant.outfcn(0.0, x, u, p), x)


@pytest.mark.parametrize("form", ["paper23", "example"])
def test_sliding_pi_law_matches_23_and_the_printed_variant(form):
    rho_l = lambda e1, e2, p: 1.0 + np.abs(e2) + 0.1 * np.abs(e1)  # noqa: E731
    ctrl = rp.controllers.sliding_pi(GAINS, 2.0, rho_l, form=form, reference=True)
    assert ctrl.input_labels == ["x1", "x2", "r", "dr", "ddr"]
    assert ctrl.output_labels == ["u"] and ctrl.state_labels == ["z"]
    rng = np.random.default_rng(3)
    sig = rng.uniform(-1e-2, 1e-2, (5, 7)) + np.array([[0.3], [0.1], [0.3], [0.1], [-0.4]])
    z = rng.uniform(-4, 4, (1, 7))
    e1, e2 = sig[0] - sig[2], sig[1] - sig[3]
    s = 2.0 * e1 + e2
    rl = rho_l(e1, e2, None)
    sat1 = np.clip(GAINS.gamma(L * s), -GAINS.M1, GAINS.M1)
    u = ctrl.outfcn(0.0, z, sig, ctrl.params)[0]
    dz = ctrl.updfcn(0.0, z, sig, ctrl.params)[0]
    integral = np.clip(z[0], -GAINS.M2, GAINS.M2) * (rl if form == "paper23" else 1.0)
    np.testing.assert_allclose(u, -GAINS.kp * rl * sat1 + integral + sig[4], rtol=1e-12)
    np.testing.assert_allclose(dz, -GAINS.kd * rl * sat1, rtol=1e-12)


def test_sliding_pi_pair_is_the_rho_l_of_23():
    ctrl = rp.controllers.sliding_pi(GAINS, 1.5, (0.7, 0.2))
    x = np.array([[0.3, -2.0], [-0.4, 1.0]])
    z = np.array([[0.5, 0.5]])
    rl = 0.7 + 1.5 * np.abs(x[1]) + 0.2 * np.hypot(x[0], x[1])
    s = 1.5 * x[0] + x[1]
    sat1 = np.clip(GAINS.gamma(L * s), -GAINS.M1, GAINS.M1)
    np.testing.assert_allclose(
        ctrl.outfcn(0.0, z, x, ctrl.params)[0], rl * (-GAINS.kp * sat1 + 0.5), rtol=1e-12
    )
    assert ctrl.params["ctrl.k_b"] == 0.7 and ctrl.params["ctrl.lam"] == 1.5


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: rp.plants.second_order(lambda *a: 0.0, 0.0), "b"),
        (lambda: rp.plants.second_order(lambda *a: 0.0, -1.0), "b_low"),
        (lambda: rp.plants.second_order(lambda *a: 0.0, float("nan")), "b"),
        (lambda: rp.plants.second_order(lambda *a: 0.0, rp.UncertainReal(0.5, plusminus=0.6)),
         "b_low"),
        (lambda: rp.plants.second_order(lambda *a: 0.0, 1.0, params={"a": float("nan")}), "a"),
        (lambda: rp.plants.second_order("rho", 1.0), "rho"),
        (lambda: rp.controllers.sliding_pi(GAINS, 0.0, (1.0, 0.0)), "lam"),
        (lambda: rp.controllers.sliding_pi(GAINS, -1.0, (1.0, 0.0)), "lam"),
        (lambda: rp.controllers.sliding_pi(GAINS, float("nan"), (1.0, 0.0)), "lam"),
        (lambda: rp.controllers.sliding_pi(GAINS, 1.0, (0.0, 1.0)), "k_b"),
        (lambda: rp.controllers.sliding_pi(GAINS, 1.0, (1.0, float("nan"))), "k_a"),
        (lambda: rp.controllers.sliding_pi(GAINS, 1.0, lambda e1, e2, p: e2), "rho_l"),
        (lambda: rp.controllers.sliding_pi(GAINS, 1.0, (1.0, 0.0), form="eq23"), "form"),
        (lambda: rp.tuning.lumped_bound(0.0), "b_low"),
        (lambda: rp.tuning.lumped_bound(float("nan")), "b_low"),
    ],
)
def test_bad_input_raises_a_clear_value_error(make, match):
    with pytest.raises(ValueError, match=match):
        make()


# --- bounds (26), (27) ----------------------------------------------------------------


def test_lumped_bound_26_is_sharp_for_rho_l_of_23():
    """sup |p| = 1/b_low: estimate_rbar finds it and never exceeds it."""
    assert rp.tuning.lumped_bound(0.5) == 2.0
    assert rp.tuning.lumped_bound(rp.UncertainReal(0.8, plusminus=0.2)) == pytest.approx(1 / 0.6)
    plant = rp.plants.second_order(
        _rho, rp.UncertainReal(1.25, range=(B_LOW, B_HIGH)),
        params={"t0": rp.UncertainReal(0.0, plusminus=0.5),
                "t1": rp.UncertainReal(0.0, plusminus=0.5),
                "t2": rp.UncertainReal(0.0, plusminus=0.5),
                "t3": rp.UncertainReal(0.0, plusminus=0.5), "w": 1.0, "ph": 0.0},
    )
    rbar = rp.tuning.lumped_bound(B_LOW)
    est = rp.tuning.estimate_rbar(
        plant, LAM, (K_B, K_A), {"x1": (0, 2), "x2": (-2, 0)}, times=(0, 2 * np.pi),
        rbar=rbar, nsamples=4000, ntimes=16,
    )
    assert est.ok
    assert 0.9 * rbar <= est["r_bar estimate"] <= rbar * (1 + 1e-12)


def test_estimate_rbar_rejects_a_plant_not_affine_in_u():
    sys = ct.NonlinearIOSystem(
        lambda t, x, u, p: np.stack([x[1], u[0] ** 3 + 0 * x[0]]),
        lambda t, x, u, p: x, inputs=["u"], outputs=["x1", "x2"], states=["x1", "x2"],
    )
    sys.uncertainty = rp.UncertainSet()
    with pytest.raises(ValueError, match="affine"):
        rp.tuning.estimate_rbar(sys, 1.0, (1.0, 0.0), {"x1": (-1, 1), "x2": (-1, 1)})


def test_sliding_bounds_report_27_and_16():
    rep = rp.tuning.sliding_bounds(GAINS, 2.0, lam=LAM)
    assert rep.ok
    sigma_bar = rep["sigma_bar (16), Prop. 3"]
    assert GAINS.kp * GAINS.gamma(L * sigma_bar) == pytest.approx(2.0, rel=1e-12)
    assert rep["sigma_M (27), paper formula"] == pytest.approx(
        np.tan(GAINS.M1 / np.sqrt(L)) / L, rel=1e-12
    )
    assert sigma_bar < rep["sigma bound for any admissible p(t)"] < rep[
        "sigma_M, exact gamma^-1(M1)/L"
    ]


# --- Proposition 3 --------------------------------------------------------------------


def test_test_design_satisfies_14():
    assert rp.tuning.check_conditions(GAINS, rp.tuning.lumped_bound(B_LOW)).ok


@settings(max_examples=20, deadline=None)
@given(
    theta=st.tuples(*[st.floats(-1, 1)] * 4),
    b=st.floats(B_LOW, B_HIGH),
    w=st.floats(0.0, 3.0),
    ph=st.floats(0.0, 2 * np.pi),
    x0=st.tuples(st.floats(-1, 1), st.floats(-1, 1)),
)
def test_prop3_sigma_ends_below_sigma_bar(theta, b, w, ph, x0):
    """Prop. 3 for rho = k_b*(t0 + t1*sin(w*t + ph)) + k_a*(t2*sin(x1) + t3*x2), (22).

    The class for which sigma_bar is reached: p of (25) is a constant plus a
    sinusoid (any frequency), which the integral state, a first-order high-pass
    of corner k*rho_l on p, attenuates to less than r_bar. Tolerance 1% on
    t in [8, 12] s covers the neglected fast-mode lag and the e^{-8} remainder of
    the integral transient (measured margin: worst case 0.95*sigma_bar at w = 3).
    """
    s0 = max(1.0, abs(theta[0]) + abs(theta[1]))
    s1 = max(1.0, abs(theta[2]) + abs(theta[3]))
    params = {"t0": theta[0] / s0, "t1": theta[1] / s0, "t2": theta[2] / s1,
              "t3": theta[3] / s1, "w": w, "ph": ph}
    sigma_bar = rp.tuning.ultimate_bound(GAINS, rp.tuning.lumped_bound(B_LOW))
    t, sigma = _sigma(_loop(_rho, b, params), x0)
    assert np.max(np.abs(sigma[t >= T_CHECK])) <= 1.01 * sigma_bar


@settings(max_examples=5, deadline=None)
@given(c=st.floats(1.0, 10.0), b=st.floats(B_LOW, B_HIGH), slack=st.floats(0.3, 0.95))
def test_prop3_holds_for_slowly_varying_switching(c, b, slack):
    """rho = k_b*tanh(c*sin(w*t)) with |dp/dt| <= c*w*r_bar < a*r_bar, a = k*k_b = 1 1/s:
    the slow-variation class of the module docstring of robustpi.tuning.second_order."""
    a = GAINS.k * K_B
    w = slack * a / c
    rho = lambda x1, x2, t, p: K_B * np.tanh(c * np.sin(w * t))  # noqa: E731
    sigma_bar = rp.tuning.ultimate_bound(GAINS, rp.tuning.lumped_bound(B_LOW))
    t, sigma = _sigma(_loop(rho, b), (0.0, 0.0), t_end=20.0)
    assert np.max(np.abs(sigma[t >= T_CHECK])) <= 1.01 * sigma_bar


def test_prop3_fails_for_a_switching_perturbation_but_the_guaranteed_bound_holds():
    """An admissible rho (|rho| <= k_b) that switches sign after the integral state has
    converged: S_M2[z] + p reaches about 2*r_bar and |sigma| leaves the sigma_bar band of
    Prop. 3 (by ~70%), staying within the bound that holds for any admissible p(t)."""
    rbar = rp.tuning.lumped_bound(B_LOW)
    sigma_bar = rp.tuning.ultimate_bound(GAINS, rbar)
    guaranteed = rp.tuning.guaranteed_bound(GAINS, rbar)
    t, sigma = _sigma(_loop(_switching, B_LOW), (0.0, 0.0))
    peak = np.max(np.abs(sigma[t >= T_CHECK - 4.0]))
    assert peak > 1.3 * sigma_bar
    assert peak <= guaranteed
