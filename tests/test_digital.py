"""robustpi.digital: discrete blocks (explicit/implicit), measurement, differentiator."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp
from robustpi import controllers as C
from robustpi.digital import (
    ImplicitSolveError,
    discretize,
    levant_differentiator,
    solve_implicit,
)
from robustpi.laws import proportional_term
from robustpi.paper import example1
from robustpi.paper.example2 import GAINS

G1 = example1.GAINS


def pend_ctrl():
    return C.sliding_pi(GAINS, 1.0, C.example_rho_l, form="example", reference=True)


# --- the block ---------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["explicit", "implicit"])
def test_discrete_block_keeps_names_params_domains(method):
    ctrl = pend_ctrl()
    d = discretize(ctrl, 0.01, method, b_hat=0.8)
    assert isinstance(d, ct.NonlinearIOSystem) and d.dt == 0.01
    assert (d.input_labels, d.output_labels, d.state_labels) == (
        ctrl.input_labels, ctrl.output_labels, ctrl.state_labels)
    assert d.params == ctrl.params and d.params is not ctrl.params
    assert d.info.param_domains == ctrl.info.param_domains
    rec = d.discretization
    assert (rec.method, rec.Ts, rec.b_hat) == (method, 0.01, 0.8)


def test_explicit_is_forward_euler_with_held_output():
    """u[k] = the continuous law at x[k]; z[k+1] = z[k] + Ts*f: today's ZOH behaviour."""
    ctrl = C.robust_pi(G1)
    d = discretize(ctrl, 0.02)
    t = np.arange(30) * 0.02
    y = 0.05 * np.cos(3 * t)
    r = ct.input_output_response(d, t, y[None, :])
    z = 0.0
    for k, tk in enumerate(t):
        u = ctrl.outfcn(tk, np.array([z]), np.array([y[k]]), ctrl.params)[0]
        assert r.outputs[k] == pytest.approx(u, rel=1e-14, abs=1e-15)
        assert r.states[0, k] == pytest.approx(z, rel=1e-14, abs=1e-15)
        z = z + 0.02 * ctrl.updfcn(tk, np.array([z]), np.array([y[k]]), ctrl.params)[0]


def test_broadcasts_over_samples():
    d = discretize(pend_ctrl(), 0.01, "implicit", b_hat=0.8)
    N = 7
    rng = np.random.default_rng(0)
    u = rng.uniform(-0.3, 0.3, size=(5, N))
    x = rng.uniform(-1, 1, size=(1, N))
    params = dict(d.params) | {"ctrl.kp": np.linspace(4, 6, N)}
    out = d.outfcn(0.0, x, u, params)
    nxt = d.updfcn(0.0, x, u, params)
    assert out.shape == (1, N) and nxt.shape == (1, N)
    for j in range(N):
        pj = dict(d.params) | {"ctrl.kp": params["ctrl.kp"][j]}
        assert out[0, j] == pytest.approx(d.outfcn(0.0, x[:, j], u[:, j], pj)[0], rel=1e-13)
        assert nxt[0, j] == pytest.approx(d.updfcn(0.0, x[:, j], u[:, j], pj)[0], rel=1e-13)


def test_bad_input_names_the_parameter():
    ctrl = pend_ctrl()
    for Ts in (0.0, -0.01, float("nan"), float("inf"), "0.01", True):
        with pytest.raises(ValueError, match="'Ts'"):
            discretize(ctrl, Ts)
    for b_hat in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="'b_hat'"):
            discretize(ctrl, 0.01, "implicit", b_hat=b_hat)
    for bad in (rp.plants.pendulum_dc_motor(), ct.ss([[-1]], [[1]], [[1]], [[0]]), "ctrl", None):
        with pytest.raises(ValueError, match="'ctrl'"):
            discretize(bad, 0.01)
    with pytest.raises(ValueError, match="'ctrl'.*continuous"):
        discretize(discretize(ctrl, 0.01), 0.01)
    with pytest.raises(ValueError, match="'method'"):
        discretize(ctrl, 0.01, "tustin")
    with pytest.raises(ValueError, match="'u_limits'"):
        discretize(ctrl, 0.01, u_limits=(2, 1))
    with pytest.raises(ValueError, match="super_twisting.*set-valued"):
        discretize(C.super_twisting(2.0, 1.5), 0.01, "implicit")
    with pytest.raises(ValueError, match="twisting.*relative degree two"):
        discretize(C.twisting(3.0, 1.0), 0.01, "implicit")


# --- the implicit root solve -------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    s=st.floats(-2.0, 2.0), logc=st.floats(-6, 1), kp=st.floats(0.5, 10), L=st.floats(1, 100),
    M1=st.floats(0.5, 5), beta0=st.floats(0.1, 60), beta1=st.floats(0, 2),
    kappa=st.floats(0.1, 1.5), alpha=st.sampled_from([rp.ARCTAN, rp.TANH, rp.ALGEBRAIC]),
)
def test_root_solves_I1(s, logc, kp, L, M1, beta0, beta1, kappa, alpha):
    """q solves q + c*S_M1[gamma(Lq)] = s to rounding, inside its bracket, within the bound."""
    g = {"L": L, "M1": M1, "beta0": beta0, "beta1": beta1, "kappa": kappa}
    c = 10.0**logc
    q, its = solve_implicit(np.array([s]), c, g, alpha, return_iterations=True)
    resid = q + c * proportional_term(q, g, alpha) - s
    assert abs(resid[0]) <= 1e-13 * (abs(s) + c * M1) + 1e-300
    assert np.sign(q[0]) == np.sign(s) or q[0] == 0
    assert max(0.0, abs(s) - c * M1) - 1e-15 <= abs(q[0]) <= abs(s)
    assert its <= rp.digital.MAX_ITER


def test_root_solve_flags_non_convergence():
    g = {"L": 50.0, "M1": 3.0, "beta0": 1.0, "beta1": 1.0, "kappa": 0.5}
    with pytest.raises(ImplicitSolveError, match="did not converge within 2 iterations"):
        solve_implicit(np.array([3e-3]), 0.01, g, rp.ARCTAN, max_iter=2)
    with pytest.raises(ImplicitSolveError):
        solve_implicit(np.array([np.nan]), 0.01, g, rp.ARCTAN)


def test_implicit_tends_to_continuous_law_as_Ts_to_0():
    """|u_implicit - u_continuous| = O(Ts): the ratio to Ts stays bounded as Ts -> 0."""
    ctrl = pend_ctrl()
    rng = np.random.default_rng(3)
    u_in = rng.uniform(-0.01, 0.01, size=(5, 200))
    x = rng.uniform(-1, 1, size=(1, 200))
    cont = ctrl.outfcn(0.0, x, u_in, ctrl.params)
    steps = np.array([1e-5, 1e-6, 1e-7, 1e-8])
    errs = []
    for Ts in steps:
        d = discretize(ctrl, Ts, "implicit", b_hat=0.8)
        errs.append(np.max(np.abs(d.outfcn(0.0, x, u_in, d.params) - cont)))
    errs = np.array(errs)
    # |q - s| <= c*M1 and P is Lipschitz: |du| <= kp*rho*slope*(Ts*b_hat*kp*rho*M1)
    rho = 1 + np.max(np.abs(u_in[1] - u_in[3]))
    bound = GAINS.kp * rho * rp.tuning.explicit_slope(GAINS) * 0.8 * GAINS.kp * rho * GAINS.M1
    assert np.all(errs <= bound * steps)
    ratios = errs / steps
    assert abs(ratios[-1] / ratios[-2] - 1) < 0.01 and errs[-1] < 1e-3


def _scalar_loop(d, b: float, s0: float, K: int, w: float = 0.0) -> np.ndarray:
    """The sampled loop ds/dt = b*(u + w) (ZOH, exact) under a first-order discrete block."""
    s, x, out = s0, np.zeros(d.nstates), []
    for k in range(K):
        u = d.outfcn(k * d.dt, x, np.array([s]), d.params)[0]
        x = np.asarray(d.updfcn(k * d.dt, x, np.array([s]), d.params)).reshape(-1)
        s = s + d.dt * b * (u + w)
        out.append(s)
    return np.array(out)


@pytest.mark.parametrize("ratio", [0.3, 1.0, 1.6, 1.95])
def test_implicit_stable_for_b_below_2_b_hat(ratio):
    """b/b_hat < 2: |s| -> 0 at a Ts 60x beyond the explicit limit; the explicit form chatters."""
    Ts = 60 * rp.tuning.max_explicit_period(G1, 1.0)
    b_hat = 1.0
    s = _scalar_loop(discretize(C.robust_pi(G1), Ts, "implicit", b_hat), ratio * b_hat, 0.3, 400)
    assert np.max(np.abs(s[-50:])) < 1e-6
    e = _scalar_loop(discretize(C.robust_pi(G1), Ts, "explicit"), ratio * b_hat, 0.3, 400)
    assert np.max(np.abs(e[-50:])) > 1e-3


def test_implicit_unstable_beyond_local_bound():
    """b/b_hat > 2 + 2/(c*L*gamma'(0)) (the linear bound): s does not converge."""
    Ts, b_hat = 0.05, 1.0
    c_slope = Ts * b_hat * rp.tuning.explicit_slope(G1)
    ratio = 1.2 * (2 + 2 / c_slope)
    s = _scalar_loop(discretize(C.robust_pi(G1), Ts, "implicit", b_hat), ratio * b_hat, 0.05, 400)
    assert np.max(np.abs(s[-50:])) > 1e-3


@pytest.mark.parametrize(("ratio", "stable"), [(0.5, True), (1.0, True), (1.25, True),
                                             (1.45, False)])
def test_disturbance_estimate_stable_for_b_below_four_thirds_b_hat(ratio, stable):
    """(I1'): the Jury range 0 < b/b_hat < 4/3 of the dead-beat limit, with a constant w."""
    Ts = 60 * rp.tuning.max_explicit_period(G1, 1.0)
    d = discretize(C.robust_pi(G1), Ts, "implicit", 1.0, estimate_disturbance=True)
    assert d.state_labels == ["z", "s_prev", "u_prev", "w_ready"]
    with np.errstate(all="ignore"):
        try:
            s = _scalar_loop(d, ratio, 0.3, 300, w=0.8)
        except rp.digital.ImplicitSolveError:  # diverged to inf/nan
            s = np.array([np.inf])
    tail = np.max(np.abs(s[-50:]))
    assert (tail < 1e-6) == stable, tail


def test_disturbance_estimate_bad_use():
    with pytest.raises(ValueError, match="'estimate_disturbance' needs method='implicit'"):
        discretize(pend_ctrl(), 0.01, "explicit", estimate_disturbance=True)
    with pytest.raises(ValueError, match="sign_smc"):
        discretize(C.sign_smc(2.0), 0.01, "implicit", estimate_disturbance=True)
    with pytest.raises(ValueError, match="True or False"):
        discretize(pend_ctrl(), 0.01, "implicit", estimate_disturbance=1)


def _relay_loop(method: str, Ts: float = 0.01, w: float = 0.7, K: int = 300):
    d = discretize(C.sign_smc(2.0), Ts, method)
    s, us = 0.4, []
    for k in range(K):
        u = d.outfcn(k * Ts, np.zeros(0), np.array([s]), d.params)[0]
        s = s + Ts * (u + w)
        us.append(u)
    return np.array(us)


def test_implicit_relay_does_not_chatter():
    """Acary & Brogliato's anchor: implicit sign_smc settles on u = -w; explicit switches."""
    ui, ue = _relay_loop("implicit"), _relay_loop("explicit")
    tail = slice(200, None)
    assert np.sum(np.abs(np.diff(ui[tail]))) < 1e-9
    assert ui[-1] == pytest.approx(-0.7, rel=1e-9)
    assert np.sum(np.abs(np.diff(ue[tail]))) > 50 * 2.0


def _pendulum_loop(method: str, Ts: float, T: float = 14.0, sub: int = 4, **kw):
    """Example 2 (nominal plant) under the discrete block; RK4 of the plant with u held."""
    plant = rp.plants.pendulum_dc_motor()
    P = dict(plant.params)
    d = discretize(pend_ctrl(), Ts, method, b_hat=0.8, **kw)
    x, z = np.array([0.5, 0.0]), np.zeros(d.nstates)
    h = Ts / sub
    f = plant.updfcn
    t_, s_, u_ = [], [], []
    for k in range(int(round(T / Ts))):
        t = k * Ts
        inp = np.array([x[0], x[1], np.sin(t), np.cos(t), -np.sin(t)])
        u = d.outfcn(t, z, inp, d.params)[0]
        z = np.asarray(d.updfcn(t, z, inp, d.params)).reshape(-1)
        t_.append(t), s_.append(inp[0] - inp[2] + inp[1] - inp[3]), u_.append(u)
        for j in range(sub):
            tt = t + j * h
            k1 = f(tt, x, [u], P)
            k2 = f(tt + h / 2, x + h / 2 * k1, [u], P)
            k3 = f(tt + h / 2, x + h / 2 * k2, [u], P)
            k4 = f(tt + h, x + h * k3, [u], P)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.array(t_), np.array(s_), np.array(u_)


def test_example2_at_100hz_implicit_does_not_chatter():
    """At Ts = 10 ms the implicit form's u varies by < 1 per second; the explicit one chatters."""
    out = {}
    for method in ("implicit", "explicit"):
        t, s, u = _pendulum_loop(method, 0.01)
        tail = t >= 10
        tv = np.sum(np.abs(np.diff(u[tail]))) / (t[tail][-1] - t[tail][0])
        out[method] = (np.max(np.abs(s[tail])), tv)
    assert out["implicit"][1] < 1.0
    assert out["explicit"][1] > 1e3
    assert out["implicit"][0] < out["explicit"][0] / 5


def test_example2_disturbance_estimate_keeps_two_sigma_bar():
    """(I1') at 10 ms and 50 ms: max |sigma| for t >= 10 s within 2*sigma_bar, u smooth."""
    sigma_bar = rp.tuning.ultimate_bound(GAINS, 2.7)
    for Ts in (0.01, 0.05):
        t, s, u = _pendulum_loop("implicit", Ts, estimate_disturbance=True)
        tail = t >= 10
        assert np.max(np.abs(s[tail])) < 2 * sigma_bar
        assert np.sum(np.abs(np.diff(u[tail]))) / (t[tail][-1] - t[tail][0]) < 1.0


# --- measurement -------------------------------------------------------------------------


def test_measurement_options_are_pure_and_seeded():
    ctrl = pend_ctrl()
    d = discretize(ctrl, 0.01, noise={"x1": 1e-3}, quantization=1e-3, rng=5, u_limits=1.0)
    u = np.array([0.1, 0.2, 0.05, 0.3, 0.0])
    x = np.zeros(1)
    a, b = d.outfcn(0.03, x, u, d.params), d.outfcn(0.03, x, u, d.params)
    assert a == b and abs(a[0]) <= 1.0
    meas = d.discretization.measurement
    m1, m2 = meas.apply(0.03, 0.01, u), meas.apply(0.04, 0.01, u)
    assert m1[0] != m2[0] and m1[1] == m2[1]
    assert np.allclose(m1[:2] / 1e-3, np.round(m1[:2] / 1e-3), atol=1e-9)
    assert np.all(m1[2:] == u[2:])  # references are not measured
    other = discretize(ctrl, 0.01, noise={"x1": 1e-3}, rng=6).discretization.measurement
    assert other.apply(0.03, 0.01, u)[0] != discretize(
        ctrl, 0.01, noise={"x1": 1e-3}, rng=5).discretization.measurement.apply(0.03, 0.01, u)[0]
    with pytest.raises(ValueError, match="'noise'.*not an input"):
        discretize(ctrl, 0.01, noise={"x9": 1e-3})
    with pytest.raises(ValueError, match="'quantization'"):
        discretize(ctrl, 0.01, quantization=-1.0)
    with pytest.raises(ValueError, match="'rng'"):
        discretize(ctrl, 0.01, rng=-1)
    # a Generator draws the one seed the record keeps (reproducible from the same generator)
    a = discretize(ctrl, 0.01, noise={"x1": 1e-3}, rng=np.random.default_rng(7))
    b = discretize(ctrl, 0.01, noise={"x1": 1e-3}, rng=np.random.default_rng(7))
    assert a.discretization.measurement.seed == b.discretization.measurement.seed


# --- differentiator ----------------------------------------------------------------------


def test_differentiator_bad_input():
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="'lipschitz'"):
            levant_differentiator(bad)
    with pytest.raises(ValueError, match="lambdas"):
        levant_differentiator(1.0, lambdas=(1.5, -1.0))


@pytest.mark.parametrize("method", ["explicit", "implicit"])
def test_discrete_differentiator_estimates_derivative(method):
    """f = sin(2t), |f''| <= 4: z1 -> f' within the O(lip*Ts) accuracy of Levant (2003)."""
    Ts = 1e-3
    d = discretize(levant_differentiator(4.0, signal="x1"), Ts, method)
    assert d.dt == Ts and d.output_labels == ["x1_hat", "dx1_hat"]
    t = np.arange(8001) * Ts
    r = ct.input_output_response(d, t, np.sin(2 * t)[None, :])
    tail = t >= 3
    err = np.abs(r.outputs[1, tail] - 2 * np.cos(2 * t[tail]))
    assert np.max(err) < 20 * 4.0 * Ts * 1.1 + 0.02


def test_implicit_differentiator_chatters_less():
    Ts = 0.01
    t = np.arange(1001) * Ts
    tv = {}
    for method in ("explicit", "implicit"):
        d = discretize(levant_differentiator(4.0), Ts, method)
        r = ct.input_output_response(d, t, np.sin(2 * t)[None, :])
        tail = t >= 4
        tv[method] = np.sum(np.abs(np.diff(r.outputs[1, tail] - 2 * np.cos(2 * t[tail]))))
    assert tv["implicit"] < tv["explicit"] / 3


def test_sigma_from_measured_position_only():
    """Example 2 at 100 Hz with x2 from the implicit differentiator (x1 measured only) tracks."""
    Ts = 0.01
    plant = rp.plants.pendulum_dc_motor()
    P = dict(plant.params)
    ctrl = discretize(pend_ctrl(), Ts, "implicit", b_hat=0.8)
    diff = discretize(levant_differentiator(12.0, signal="x1"), Ts, "implicit")
    x, z, zd = np.array([0.5, 0.0]), np.zeros(1), np.array([0.5, 0.0])
    e1 = []
    for k in range(1200):
        t = k * Ts
        est = diff.outfcn(t, zd, np.array([x[0]]), diff.params)
        zd = diff.updfcn(t, zd, np.array([x[0]]), diff.params)
        inp = np.array([x[0], est[1], np.sin(t), np.cos(t), -np.sin(t)])
        u = ctrl.outfcn(t, z, inp, ctrl.params)[0]
        z = np.asarray(ctrl.updfcn(t, z, inp, ctrl.params)).reshape(1)
        for j in range(4):
            x = x + Ts / 4 * plant.updfcn(t + j * Ts / 4, x, [u], P)
        e1.append(x[0] - np.sin(t + Ts))
    assert np.max(np.abs(e1[-300:])) < 0.05
