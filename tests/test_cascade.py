"""The cascade (30) with controller (32): blocks, the sigma reduction (31), Prop. 4 simulated."""

import functools

import control as ct
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp
from robustpi.paper import cascade
from robustpi.plants import default_d1

T_SIM = 50.0
WINDOW = 35.0


@functools.lru_cache(maxsize=2)
def _design(form="cancel"):
    return cascade.design(form=form)


def _late(resp, des, start=WINDOW):
    x = resp.outputs[:4]
    late = resp.time >= start
    sig = cascade.sigma_of(des.lams, x)
    return (
        float(np.max(np.abs(sig[late]))),
        float(np.max(np.linalg.norm(x[:3, late], axis=0))),
    )


def test_plant_block_and_default_bounds():
    plant = rp.plants.cascade4()
    assert plant.input_labels == ["u"]
    assert plant.output_labels == plant.state_labels == ["x1", "x2", "x3", "x4"]
    p = plant.params
    rng = np.random.default_rng(1)
    x = rng.normal(scale=3.0, size=(4, 1000))
    u = rng.normal(size=(1, 1000))
    dx = plant.updfcn(0.7, x, u, p)
    assert dx.shape == (4, 1000)
    np.testing.assert_allclose(dx[0], x[1])
    np.testing.assert_allclose(dx[2], x[3])
    f = dx[1] - x[2] - default_d1(0.7, {"d1_amp": p["plant.d1_amp"],
                                        "d1_omega": p["plant.d1_omega"]})
    assert np.all(np.abs(f) <= p["plant.kappa"] * np.linalg.norm(x, axis=0) + 1e-15)
    t = np.linspace(0, 100, 2001)
    d2 = np.array([plant.updfcn(ti, np.zeros(4), np.zeros(1), p)[3] for ti in t])
    assert np.max(np.abs(d2)) <= p["plant.d2_amp"] + 1e-15
    assert plant.outfcn(0.0, x[:, 0], u[:, 0], p).shape == (4,)
    # uncertain parameters, and (N,) parameter arrays broadcast
    unc = rp.plants.cascade4(params={"kappa": rp.UncertainReal(0.01, range=(0.0, 0.02))})
    assert unc.params["plant.kappa"] == 0.01 and unc.uncertainty.names == ["plant.kappa"]
    p_n = dict(p) | {"plant.kappa": np.linspace(0, 0.02, 1000)}
    assert plant.updfcn(0.0, x, u, p_n).shape == (4, 1000)


def test_plant_and_controller_bad_input():
    with pytest.raises(ValueError, match="'f'"):
        rp.plants.cascade4(f=3.0)
    des = _design()
    g = des.gains
    with pytest.raises(ValueError, match="lams"):
        rp.controllers.cascade_pi(g, [1.0, 2.0], des.rho)
    with pytest.raises(ValueError, match="lams"):
        rp.controllers.cascade_pi(g, [1.0, np.inf, 2.0], des.rho)
    with pytest.raises(ValueError, match="form"):
        rp.controllers.cascade_pi(g, des.lams, des.rho, form="paper")
    with pytest.raises(ValueError, match="rho_l"):
        rp.controllers.cascade_pi(g, des.lams, "big")
    with pytest.raises(ValueError, match="rho0"):
        rp.controllers.cascade_pi(g, des.lams, (0.0, 1.0))
    with pytest.raises(ValueError, match="gains"):
        rp.controllers.cascade_pi(None, des.lams, des.rho)


@pytest.mark.parametrize("form", ["cancel", "printed"])
def test_sigma_dot_is_the_reduction_31(form):
    """sigma_dot = rho_l*(-kp S + S_M2[z]) + lam2 f + lam2 d1 + d2 (+ K_lam x if printed)."""
    des = _design(form)
    plant = rp.plants.cascade4()
    ctrl = rp.controllers.cascade_pi(des.gains, des.lams, des.rho, form=form)
    rng = np.random.default_rng(2)
    n = 400
    x = rng.normal(scale=2.0, size=(4, n))
    z = rng.normal(scale=0.5, size=(1, n))
    params = plant.params | ctrl.params
    u = ctrl.outfcn(1.3, z, x, params)
    dx = plant.updfcn(1.3, x, u, params)
    lam = des.lams
    sigma = x[3] + lam @ x[:3]
    sigma_dot = dx[3] + lam @ dx[:3]
    g = des.gains
    S = rp.sat(g.gamma(g.L * sigma), g.M1)
    rho = des.rho(x)
    pp = plant.params
    f = pp["plant.kappa"] * (0.6 * np.sin(x[0]) + 0.8 * np.sin(x[2]))
    d1 = pp["plant.d1_amp"] * np.sin(pp["plant.d1_omega"] * 1.3)
    d2 = pp["plant.d2_amp"] * (0.6 + 0.4 * np.cos(pp["plant.d2_omega"] * 1.3))
    expected = rho * (-g.kp * S + rp.sat(z[0], g.M2)) + lam[1] * (f + d1) + d2
    if form == "printed":
        expected = expected + lam[0] * x[1] + lam[1] * x[2] + lam[2] * x[3]
    np.testing.assert_allclose(sigma_dot, expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ctrl.updfcn(1.3, z, x, params)[0], -g.kd * rho * S, rtol=1e-12)


@st.composite
def growth_bounded_f(draw):
    """f(x) = kappa*(a*w.x + b*||x||*sin(c*x1 + phi)), ||w|| = 1, |a| + |b| <= 1."""
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    w = rng.normal(size=4)
    w /= np.linalg.norm(w)
    a = draw(st.floats(-1.0, 1.0))
    b = (1.0 - abs(a)) * draw(st.floats(-1.0, 1.0))
    c = draw(st.floats(0.1, 5.0))
    phi = draw(st.floats(0.0, 2 * np.pi))

    def f(x, p):
        norm = np.sqrt(np.sum(np.asarray(x) ** 2, axis=0))
        return p["kappa"] * (a * (w @ x) + b * norm * np.sin(c * x[0] + phi))

    return f


@settings(max_examples=8, deadline=None)
@given(growth_bounded_f(), st.floats(0.0, 1.0), st.integers(0, 2**31 - 1))
def test_prop4_random_f_ends_inside_the_bounds(f, kappa_frac, seed):
    """Prop. 4: |sigma| <= sigma_bar (16) and ||q|| <= q bound, any |f| <= kappa ||x||."""
    des = _design()
    kappa = cascade.KAPPA * kappa_frac
    rng = np.random.default_rng(seed)
    x0 = rng.uniform(-3.0, 3.0, 4)
    sys = cascade.system(des, f=f, params={"kappa": kappa})
    resp = cascade.simulate(sys, x0=x0, t_end=T_SIM, ntimes=2001)
    sig_late, q_late = _late(resp, des)
    assert sig_late <= des.sigma_bar
    assert q_late <= des.q_bar
    # the bound is not vacuous for these data: the q floor is set by d1
    assert q_late > 1e-3


def test_printed_form_with_dominating_rho_meets_the_bounds():
    des = _design("printed")
    assert des.rho.rho1 > _design().rho.rho1
    resp = cascade.simulate(cascade.system(des, form="printed"), t_end=T_SIM, ntimes=2001)
    sig_late, q_late = _late(resp, des)
    assert sig_late <= des.sigma_bar and q_late <= des.q_bar


def test_sigma_bar_16_fails_for_switching_d2_but_guaranteed_bound_holds():
    """(16) is not guaranteed for arbitrary bounded d2 (nor for Prop. 1's rho).

    d2 switches between -d2_bar and +d2_bar in about 0.2 s every 4*pi s; the
    integral state, adapted to the old sign, then adds to the new one, so
    |S_M2[z] + p| reaches about 2*r_bar and sigma leaves the sigma_bar band
    until z catches up. The guaranteed bound (z bounded, any |p| <= r_bar)
    holds throughout.
    """
    kappa, d2_bar = cascade.KAPPA, cascade.D2_BAR
    lams = rp.tuning.design_lambdas(kappa)
    rho = rp.tuning.cascade_rho(lams, kappa, 0.0, d2_bar, rbar=cascade.RBAR)
    g = cascade.GAINS
    sigma_bar = rp.tuning.ultimate_bound(g, rho.rbar)
    sigma_g = rp.tuning.guaranteed_bound(g, rho.rbar)
    plant = rp.plants.cascade4(
        d1=lambda t, p: 0.0,
        d2=lambda t, p: p["amp"] * np.tanh(20.0 * np.sin(0.25 * t)),
        params={"kappa": kappa, "amp": d2_bar},
    )
    ctrl = rp.controllers.cascade_pi(g, lams, rho)
    sys = ct.interconnect([plant, ctrl], inplist=[],
                          outlist=["plant.x1", "plant.x2", "plant.x3", "plant.x4", "ctrl.u"])
    resp = rp.simulation.simulate(sys, np.linspace(0, 60, 6001), initial_state=[0.5, 0, 0, 0, 0])
    x = resp.outputs[:4]
    sig = np.abs(x[3] + lams @ x[:3])[resp.time >= 10.0]
    assert sig.max() > 1.5 * sigma_bar
    assert sig.max() <= sigma_g


def test_run_writes_figure_and_passes(tmp_path):
    result = cascade.run(tmp_path)
    assert result.passed, [c for c in result.comparisons if not c.passed]
    assert result.figures[0].exists() and result.figures[0].stat().st_size > 20000
    assert "no numerical example" in result.report
    # LSODA at rtol 1e-8 agrees with rtol 1e-11
    assert result.data["deviation"] < 1e-5
    assert result.data["sigma_late"] <= result.data["sigma_bar"]
    assert result.data["q_late"] <= result.data["q_bar"]
    assert 0.032 < result.data["kappa_sup"] < 0.034
    assert len(result.figures) == 2 and result.figures[1].exists()
    assert (result.data["switching_sigma_bar"] < result.data["switching_peak"]
            <= result.data["switching_sigma_guaranteed"])


def test_constant_d1_sets_a_floor_that_L_cannot_remove():
    """Prop. 4's 'x_bar as small as needed' needs d1 = 0.

    At an equilibrium of (30), x3 = -(f(x) + d1), so ||x|| >= d1/(1 + kappa)
    for every lam and L; with d1 = 0 the state shrinks with 1/L.
    """
    d1 = cascade.D1_BAR
    floor = d1 / (1 + cascade.KAPPA)
    _, resp = cascade.constant_d1_case(500.0, d1, t_end=50.0, ntimes=1001)
    x = resp.outputs[:4, resp.time >= WINDOW]
    assert np.min(np.linalg.norm(x, axis=0)) >= floor
    np.testing.assert_allclose(x[2], -d1, rtol=0.05)  # x3 -> -(f + d1), f small
    peaks = []
    for L in (50.0, 500.0):
        des, resp = cascade.constant_d1_case(L, 0.0, t_end=50.0, ntimes=1001)
        x = resp.outputs[:4, resp.time >= WINDOW]
        peaks.append(np.max(np.linalg.norm(x, axis=0)))
        assert peaks[-1] <= des.x_bar
    assert peaks[1] < 0.2 * peaks[0] and peaks[1] < 0.05 * floor


def test_printed_32_without_dominating_rho_diverges_from_large_x0():
    """paper note 6: (32) as printed needs K_lam x cancelled or dominated by rho_l.

    With the rho_l of the cancelling design (which bounds only lam2 f + lam2 d1
    + d2), the printed controller loses the loop from x(0) = (10, -5, -8, 4);
    the cancelling form and the printed form with a dominating rho_l converge.
    """
    x0 = (10.0, -5.0, -8.0, 4.0)
    des, des_p = _design(), _design("printed")
    for d, form, bounded in ((des, "cancel", True), (des_p, "printed", True),
                             (des, "printed", False)):
        resp = cascade.simulate(cascade.system(d, form=form), x0=x0, t_end=30.0, ntimes=1501)
        sig_late, q_late = _late(resp, d, start=20.0)
        if bounded:
            assert sig_late <= d.sigma_bar and q_late <= d.q_bar
        else:
            assert sig_late > 1e3 and q_late > 1e3


def test_callable_rho_l_equals_the_pair_form():
    des = _design()
    g = des.gains
    pair = rp.controllers.cascade_pi(g, des.lams, (des.rho.rho0, des.rho.rho1))
    call = rp.controllers.cascade_pi(g, des.lams, des.rho.__call__)
    assert "ctrl.rho0" in pair.params and "ctrl.rho0" not in call.params
    rng = np.random.default_rng(3)
    x, z = rng.normal(size=(4, 50)), rng.normal(size=(1, 50))
    np.testing.assert_allclose(call.outfcn(0.0, z, x, call.params),
                               pair.outfcn(0.0, z, x, pair.params), rtol=1e-13)
    np.testing.assert_allclose(call.updfcn(0.0, z, x, call.params),
                               pair.updfcn(0.0, z, x, pair.params), rtol=1e-13)
