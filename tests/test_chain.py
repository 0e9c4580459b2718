"""The chain of order n (issue 13): plant, surface, controller, lumping (31), reproductions."""

import functools

import control as ct
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp
from robustpi.hurwitz import is_hurwitz, routh_column
from robustpi.paper import cascade, chain6, example2
from robustpi.plants import default_d1, default_d2, default_f

tn = rp.tuning
G = rp.RobustPIGains(2.0, 0.4, 50.0, 2.0, 1.2, rp.Gamma(rp.ARCTAN, 1.0, 1.0, 0.5))


@st.composite
def hurwitz_poly(draw, m_min=1, m_max=7):
    """Hurwitz lams of a random order m from random poles (pairs and one real pole)."""
    m = draw(st.integers(m_min, m_max))
    v = [draw(st.floats(-1.5, 1.0)) for _ in range(m)]
    return tn.lams_from_poles(np.array(v), m)


def _random_terms(n, rng, levels_f, levels_d):
    """Admissible f_i (|f_i| <= kappa_i ||x||) and d_i (|d_i| <= d_bar_i) at given levels."""
    kappa, d_bar, f, d = np.zeros(n), np.zeros(n), {}, {}
    for i in levels_f:
        k = rng.uniform(0.0, 0.05)
        w = rng.normal(size=n)
        w /= np.linalg.norm(w)
        kappa[i - 1] = k
        f[i] = lambda x, p, k=k, w=w: k * np.sin(np.tensordot(w, x, axes=1))
    for i in levels_d:
        a = rng.uniform(0.0, 0.3)
        om = rng.uniform(0.1, 3.0)
        d_bar[i - 1] = a
        d[i] = lambda t, p, a=a, om=om: a * np.cos(om * t)
    return kappa, d_bar, f, d


# -- the plant ------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 3, 6])
def test_chain_plant_equations_and_broadcasting(n):
    rng = np.random.default_rng(n)
    _, _, f, d = _random_terms(n, rng, range(1, n + 1), range(1, n + 1))
    plant = rp.plants.chain(n, f=f, d=d, b=rp.UncertainReal(1.0, range=(0.8, 1.2)))
    names = ["y"] if n == 1 else [f"x{i}" for i in range(1, n + 1)]
    assert plant.state_labels == plant.output_labels == names
    assert plant.input_labels == ["u"] and plant.info.order == n
    assert plant.params == {"plant.b": 1.0} and plant.info.input_gain == (0.8, 1.2)
    assert plant.info.param_domains == {"plant.b": "positive"}
    N = 200
    x, u = rng.normal(size=(n, N)), rng.normal(size=(1, N))
    b = rng.uniform(0.8, 1.2, N)
    dx = plant.updfcn(0.9, x, u, {"plant.b": b})
    assert dx.shape == (n, N)
    for i in range(n):
        head = x[i + 1] if i < n - 1 else b * u[0]
        np.testing.assert_allclose(dx[i], head + f[i + 1](x, {}) + d[i + 1](0.9, {}), rtol=1e-14)
    np.testing.assert_array_equal(plant.outfcn(0.0, x[:, 0], u[:, 0], plant.params), x[:, 0])


def test_n4_is_cascade_30_and_n1_is_plant_1():
    """n = 4 with f_2, d_2, d_4 is (30) exactly; n = 1 is (1)."""
    cascade4_params = rp.plants.cascade4().params
    p = dict(cascade4_params)
    c4 = rp.plants.cascade4()
    ch = rp.plants.chain(4, f={2: default_f}, d={2: default_d1, 4: default_d2}, b=None,
                         params={k.split(".", 1)[1]: v for k, v in cascade4_params.items()})
    rng = np.random.default_rng(0)
    x, u = rng.normal(size=(4, 50)), rng.normal(size=(1, 50))
    np.testing.assert_array_equal(ch.updfcn(1.1, x, u, p), c4.updfcn(1.1, x, u, p))
    assert ch.params == c4.params
    rho = lambda y, t, p: 0.5 * np.sin(t / 4) + np.sin(y)  # noqa: E731
    fo = rp.plants.first_order(rho)
    c1 = rp.plants.chain(1, f={1: lambda x, p: np.sin(x[0])},
                         d={1: lambda t, p: 0.5 * np.sin(t / 4)}, b=None)
    y, v = rng.normal(size=(1, 50)), rng.normal(size=(1, 50))
    np.testing.assert_allclose(c1.updfcn(2.0, y, v, {}), fo.updfcn(2.0, y, v, {}), rtol=1e-14,
                               atol=1e-15)


def test_chain_bad_input_names_the_parameter():
    f = lambda x, p: 0.0  # noqa: E731
    for bad in (0, -2, 1.5, True, "3"):
        with pytest.raises(ValueError, match="'n'"):
            rp.plants.chain(bad)
    with pytest.raises(ValueError, match="'f' must have n = 3 entries"):
        rp.plants.chain(3, f=[f, None])
    with pytest.raises(ValueError, match=r"'d': level 5 must be an integer in 1\.\.4"):
        rp.plants.chain(4, d={5: lambda t, p: 0.0})
    with pytest.raises(ValueError, match=r"'f\[2\]' must be callable"):
        rp.plants.chain(3, f={2: 0.3})
    with pytest.raises(ValueError, match="'f'"):
        rp.plants.chain(3, f=f)
    with pytest.raises(ValueError, match="'b'"):
        rp.plants.chain(3, b=0.0)
    with pytest.raises(ValueError, match="'b'"):
        rp.plants.chain(3, b=rp.UncertainReal(0.5, range=(-0.1, 1.0)))
    with pytest.raises(ValueError, match="'b'"):
        rp.plants.chain(3, b=lambda x, p: 1.0)
    with pytest.raises(ValueError, match="'params' must not contain 'b'"):
        rp.plants.chain(3, b=1.0, params={"b": 2.0})


# -- the surface, the Hurwitz constraint and the controller ---------------------


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 8), st.integers(0, 2**31 - 1))
def test_routh_hurwitz_matches_the_roots_vectorised(m, seed):
    rng = np.random.default_rng(seed)
    lams = rng.uniform(0.01, 6.0, size=(m, 64))
    expected = np.array([np.max(np.roots(np.r_[1.0, lam[::-1]]).real) < 0 for lam in lams.T])
    near = np.array([abs(np.max(np.roots(np.r_[1.0, lam[::-1]]).real)) < 1e-9 for lam in lams.T])
    got = is_hurwitz(lams)
    assert got.shape == (64,)
    assert np.array_equal(got[~near], expected[~near])
    assert routh_column(lams).shape == (m + 1, 64)


def test_chain_pi_declares_the_hurwitz_constraint_for_samples():
    lams = tn.lams_from_poles(np.zeros(5), 5)  # (s + 1)^5
    ctrl = rp.controllers.chain_pi(G, lams, (1.0, 0.1))
    assert ctrl.info.order == 6 and list(ctrl.info.lams) == list(lams)
    (keys, test, text), = ctrl.info.param_constraints
    assert keys == tuple(f"ctrl.lam{i}" for i in range(1, 6)) and "Hurwitz" in text
    rng = np.random.default_rng(4)
    samples = {k: lams[i] * rng.uniform(0.3, 3.0, 500) for i, k in enumerate(keys)}
    ok = test(samples)
    stacked = np.stack([samples[k] for k in keys])
    truth = np.array([np.max(np.roots(np.r_[1.0, lam[::-1]]).real) < 0 for lam in stacked.T])
    assert ok.shape == (500,) and np.array_equal(ok, truth) and 0 < ok.sum() < 500
    assert test({k: float(v) for k, v in zip(keys, lams, strict=True)}) is True


def test_chain_pi_bad_input():
    with pytest.raises(ValueError, match="lams is not Hurwitz"):
        rp.controllers.chain_pi(G, [2.5, 1.0, 2.0], (1.0, 0.1))
    with pytest.raises(ValueError, match="lams is not Hurwitz.*Routh"):
        rp.controllers.chain_pi(G, [1.0, 1.0, 1.0, 1.0, 1.0], (1.0, 0.1))
    with pytest.raises(ValueError, match="'lams'"):
        rp.controllers.chain_pi(G, [], (1.0, 0.1))
    with pytest.raises(ValueError, match="'form'"):
        rp.controllers.chain_pi(G, [1.0, 2.0], (1.0, 0.1), form="other")
    with pytest.raises(ValueError, match="rho0"):
        rp.controllers.chain_pi(G, [1.0, 2.0], (0.0, 0.1))
    with pytest.raises(ValueError, match="gains"):
        rp.controllers.chain_pi(None, [1.0, 2.0], (1.0, 0.1))


def test_cascade_pi_and_sliding_pi_are_cases_of_the_chain_controller():
    lams = [0.844, 1.91, 1.613]
    rng = np.random.default_rng(5)
    z, x = rng.normal(size=(1, 40)), rng.normal(size=(4, 40))
    for form in ("cancel", "printed"):
        a = rp.controllers.cascade_pi(G, lams, (1.1, 0.2), form=form)
        b = rp.controllers.chain_pi(G, lams, (1.1, 0.2), form=form)
        assert a.params == b.params
        np.testing.assert_array_equal(a.outfcn(0, z, x, a.params), b.outfcn(0, z, x, b.params))
        np.testing.assert_array_equal(a.updfcn(0, z, x, a.params), b.updfcn(0, z, x, b.params))
    # (23) with a rho_l of the state is the n = 2 printed form with the same rho_l
    s = rp.controllers.sliding_pi(G, 1.7, lambda e1, e2, p: 1.0 + 0.3 * np.hypot(e1, e2))
    c = rp.controllers.chain_pi(G, [1.7], lambda x: 1.0 + 0.3 * np.linalg.norm(x, axis=0),
                                form="printed")
    np.testing.assert_allclose(s.outfcn(0, z, x[:2], s.params), c.outfcn(0, z, x[:2], c.params),
                               rtol=1e-14)
    np.testing.assert_allclose(s.updfcn(0, z, x[:2], s.params), c.updfcn(0, z, x[:2], c.params),
                               rtol=1e-14)
    assert s.info.order == c.info.order == 2


@settings(max_examples=25, deadline=None)
@given(hurwitz_poly(1, 6), st.sampled_from(["cancel", "printed"]), st.integers(0, 2**31 - 1))
def test_sigma_dot_is_the_general_reduction_31(lams, form, seed):
    """sigma' = b rho_l (u_PI) + [(1-b) or 1]*K_lam x + sum lam_i (f_i + d_i) + f_n + d_n."""
    n = lams.size + 1
    rng = np.random.default_rng(seed)
    kappa, d_bar, f, d = _random_terms(n, rng, range(1, n + 1), range(1, n + 1))
    plant = rp.plants.chain(n, f=f, d=d, b=rp.UncertainReal(1.0, range=(0.7, 1.4)))
    rho = tn.chain_rho(lams, kappa, d_bar, b=rp.UncertainReal(1.0, range=(0.7, 1.4)),
                       rbar=0.4, form=form, rho0_min=0.1)
    ctrl = rp.controllers.chain_pi(G, lams, rho, form=form)
    N = 300
    x = rng.normal(scale=10.0 ** rng.uniform(-2, 1), size=(n, N))
    z = rng.normal(size=(1, N))
    b = rng.uniform(0.7, 1.4, N)
    params = plant.params | ctrl.params | {"plant.b": b}
    u = ctrl.outfcn(0.4, z, x, params)
    dx = plant.updfcn(0.4, x, u, params)
    sigma_dot = dx[n - 1] + lams @ dx[: n - 1]
    S = rp.sat(G.gamma(G.L * (x[n - 1] + lams @ x[: n - 1])), G.M1)
    k_lam_x = lams @ x[1:]
    unknown = sum(lams[i] * (f[i + 1](x, {}) + d[i + 1](0.4, {})) for i in range(n - 1))
    unknown = unknown + f[n](x, {}) + d[n](0.4, {})
    resid = (1.0 - b) * k_lam_x if form == "cancel" else k_lam_x
    expected = b * rho(x) * (-G.kp * S + rp.sat(z[0], G.M2)) + resid + unknown
    np.testing.assert_allclose(sigma_dot, expected, rtol=1e-10, atol=1e-10)
    # and the lumped p of (31) is within r_bar/b_low: rho_l dominates for every b in
    # [b_low, b_high] (rbar bounds the time-scaled |numerator|/rho_l, b_low apart)
    p = (resid + unknown) / (b * rho(x))
    assert np.all(np.abs(p) <= rho.lumped * (1 + 1e-12))
    assert np.all(np.abs(resid + unknown) / rho(x) <= rho.rbar * (1 + 1e-12))


def test_chain_rho_n4_is_cascade_rho_exactly():
    lams = tn.design_lambdas(0.02)
    for form in ("cancel", "printed"):
        a = tn.cascade_rho(lams, 0.02, 0.02, 0.5, rbar=0.5, form=form)
        b = tn.chain_rho(lams, {2: 0.02}, {2: 0.02, 4: 0.5}, rbar=0.5, form=form)
        assert (a.rho0, a.rho1, a.rbar, a.form) == (b.rho0, b.rho1, b.rbar, b.form)
        assert a.rho0 == (0.5 + lams[1] * 0.02) / 0.5
    with pytest.raises(ValueError, match="'kappa' must give one bound per level 1..4"):
        tn.chain_rho(lams, [0.0, 0.02], {})
    with pytest.raises(ValueError, match="finite upper bound"):
        tn.chain_rho(lams, {2: 0.02}, {4: 0.5}, b=rp.plants.StateGain(lambda x, p: 1, low=0.5))
    with pytest.raises(ValueError, match="lams is not Hurwitz"):
        tn.chain_rho([2.5, 1.0, 2.0], {2: 0.02}, {4: 0.5})


def test_baselines_take_variable_chain():
    lams = tn.lams_from_poles(np.zeros(4), 4)
    blk = rp.controllers.boundary_layer_smc(2.0, 0.1, variable="chain", lam=lams)
    assert blk.input_labels == [f"x{i}" for i in range(1, 6)]
    ref = rp.controllers.chain_pi(G, lams, (1.0, 0.0))
    rng = np.random.default_rng(2)
    x = rng.normal(size=(5, 30))
    sigma = x[4] + lams @ x[:4]
    k_x = lams @ x[1:]
    np.testing.assert_allclose(blk.outfcn(0, [], x, blk.params)[0],
                               -k_x - 2.0 * np.clip(sigma / 0.1, -1, 1), rtol=1e-13)
    assert "ctrl.lam4" in ref.params


# -- reproductions: n = 4 is Sec. 3.2 exactly, n = 2 is Example 2 ---------------


@functools.lru_cache(maxsize=1)
def _cascade_design():
    return cascade.design()


def test_n4_design_reproduces_sec_32_exactly():
    des = _cascade_design()
    ch = tn.design_chain(4, {2: cascade.KAPPA}, {2: cascade.D1_BAR, 4: cascade.D2_BAR},
                         rbar=cascade.RBAR, gains=cascade.GAINS)
    np.testing.assert_array_equal(ch.lams, des.lams)
    assert (ch.rho.rho0, ch.rho.rho1, ch.rho.rbar) == (des.rho.rho0, des.rho.rho1, des.rho.rbar)
    for key in ("sigma_bar", "sigma_guaranteed", "q_bar", "x_bar"):
        assert getattr(ch, key) == getattr(des, key)
    assert ch.lyapunov["margin"] == des.lyapunov["margin"]
    # the same trajectories: chain(4) + chain_pi against cascade4 + cascade_pi
    values = {"kappa": cascade.KAPPA, "d1_amp": cascade.D1_BAR, "d2_amp": cascade.D2_BAR,
              "d1_omega": 0.5, "d2_omega": 0.3}
    plant = rp.plants.chain(4, f={2: default_f}, d={2: default_d1, 4: default_d2}, b=None,
                            params=values)
    ctrl = rp.controllers.chain_pi(ch.gains, ch.lams, ch.rho)
    names = ["x1", "x2", "x3", "x4"]
    loop = ct.interconnect([plant, ctrl], inplist=[], outlist=[f"plant.{k}" for k in names]
                           + ["ctrl.u"], outputs=names + ["u"])
    ref = cascade.simulate(cascade.system(des), t_end=20.0, ntimes=801)
    got = cascade.simulate(loop, t_end=20.0, ntimes=801)
    np.testing.assert_allclose(got.outputs, ref.outputs, rtol=0, atol=1e-9)


def test_n2_reproduces_example2():
    """The pendulum as a chain of order 2 under Example 2's controller: Figure 2's numbers."""
    pend = rp.plants.pendulum_dc_motor()
    mgl = pend.params["plant.mgl_2j"]
    ch = rp.plants.chain(2, f={2: lambda x, p: -p["mgl_2j"] * np.sin(x[0])},
                         d={2: lambda t, p: 1.0 + 0.1 * np.sin(0.2 * t)}, b=0.8,
                         params={"mgl_2j": mgl})
    ctrl = rp.controllers.sliding_pi(example2.GAINS, example2.LAM, rp.controllers.example_rho_l,
                                     form="example", reference=True)
    ref = rp.reference.sinusoid(1.0, 1.0, order=2)
    loop = ct.interconnect([ref, ch, ctrl], inplist=[],
                           outlist=["plant.x1", "plant.x2", "ref.r", "ref.dr", "ctrl.u"],
                           outputs=["x1", "x2", "r", "dr", "u"])
    t = np.linspace(0.0, 4.0, 1601)
    got = rp.simulation.simulate(loop, t, initial_state=[0.5, 0.0, 0.0])
    want = example2.simulate(t_end=4.0, ntimes=1601)
    # states to the integration tolerance; u carries the loop gain (~1900 1/s) on top
    np.testing.assert_allclose(got.outputs[:4], want.outputs[:4], rtol=0, atol=1e-7)
    np.testing.assert_allclose(got.outputs[4], want.outputs[4], rtol=0, atol=1e-4)
    sig_bar = tn.ultimate_bound(example2.GAINS, example2.RBAR)
    assert tn.coarse_bound(example2.GAINS, "paper") == pytest.approx(6.80e-3, rel=1e-3)
    assert sig_bar == pytest.approx(1.164e-3, rel=1e-3)
    m = example2.metrics(got, sig_bar)
    assert m["t_sigma"] <= 2.25 and abs(m["t_e1_settle"] - 2.29) < 0.05


# -- what the paper leaves open (docs/notes.rst, "Chains of any order") ---------


@settings(max_examples=30, deadline=None)
@given(hurwitz_poly(1, 7), st.integers(0, 2**31 - 1))
def test_perturbation_gain_of_several_levels_bounds_B(lams, seed):
    """||B|| <= c0 + c1 ||q|| with f, d at every mismatched level and |sigma| <= sigma_bar."""
    m = lams.size
    n = m + 1
    rng = np.random.default_rng(seed)
    kappa, d_bar, f, d = _random_terms(n, rng, range(1, n), range(1, n))
    sigma_bar = rng.uniform(0, 0.01)
    c0, c1 = tn.perturbation_bounds(lams, kappa[:m], d_bar[:m], sigma_bar)
    N = 2000
    q = rng.normal(scale=10.0 ** rng.uniform(-3, 1), size=(m, N))
    sigma = sigma_bar * rng.uniform(-1, 1, N)
    x = np.vstack([q, sigma - lams @ q])
    t = rng.uniform(0, 100)
    B = np.stack([f[i](x, {}) + d[i](t, {}) for i in range(1, n)])
    B[-1] += sigma
    assert np.all(np.linalg.norm(B, axis=0) <= c0 + c1 * np.linalg.norm(q, axis=0) + 1e-15)


def test_constant_mismatched_d_sets_a_floor():
    """At an equilibrium x_(j+1) = -(f_j + d_j): ||x|| >= d_j/(1 + kappa_j) for any lam, L."""
    d1 = 0.05
    des = tn.design_chain(3, {1: 0.02}, {1: d1, 3: 0.2}, rbar=0.5, sigma_bar=0.001)
    plant = rp.plants.chain(3, f={1: lambda x, p: 0.02 * np.sin(x[0])},
                            d={1: lambda t, p: d1, 3: lambda t, p: 0.2 * np.cos(t)})
    ctrl = rp.controllers.chain_pi(des.gains, des.lams, des.rho)
    loop = ct.interconnect([plant, ctrl], inplist=[], outlist=["plant.x1", "plant.x2",
                                                               "plant.x3"])
    resp = rp.simulation.simulate(loop, np.linspace(0, 60, 601),
                                  initial_state=[0.3, 0.0, 0.0, 0.0])
    late = resp.outputs[:, resp.time >= 40]
    assert np.min(np.linalg.norm(late, axis=0)) >= d1 / 1.02
    np.testing.assert_allclose(late[1], -d1, rtol=0.05)  # x2 -> -(f_1 + d_1)
    assert np.max(np.linalg.norm(late[:2], axis=0)) <= des.q_bar


def test_chain6_run_verifies_and_writes_figure(tmp_path):
    result = chain6.run(tmp_path, nsamples=8)
    assert result.passed, [c for c in result.comparisons if not c.passed]
    assert result.figures[0].exists() and result.figures[0].stat().st_size > 20000
    assert result.data["verify_ok"] and result.data["verify_samples"] == 8 + 16
    assert result.data["verify_band_worst"] < 1.0
    assert result.data["sigma_late"] <= result.data["sigma_bar"]
    kappa = np.array([chain6.KAPPA.get(i, 0.0) for i in range(1, 6)])
    assert np.linalg.norm(kappa) < result.data["kappa_sup"]
    rep = tn.lyapunov_check(result.data["lams"], kappa)
    assert rep.ok and len(rep.checks) == 1  # f at two levels: (35') only


def test_tuning_bad_input_names_the_parameter():
    lams = tn.lams_from_poles(np.zeros(4), 4)
    with pytest.raises(ValueError, match="'kappa' must be a scalar or have one entry per"):
        tn.lyapunov_check(lams, [0.01, 0.01])
    with pytest.raises(ValueError, match="'kappa' must be nonnegative"):
        tn.lyapunov_check(lams, [0.01, -0.01, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"'Q' must have shape \(4, 4\)"):
        tn.lyapunov_check(lams, 0.001, Q=np.eye(3))
    for bad in (1, 0, 2.5, True):
        with pytest.raises(ValueError, match="'n'"):
            tn.design_lambdas(0.001, n=bad)
    with pytest.raises(ValueError, match="'kappa'"):
        tn.design_lambdas([0.001, 0.001], n=6)
    with pytest.raises(ValueError, match="cannot be met.*n = 6"):
        tn.design_lambdas(0.01, n=6)
    with pytest.raises(ValueError, match="'lams' must have n - 1 = 4 entries"):
        tn.design_chain(5, {2: 0.001}, {5: 0.1}, lams=[1.0, 3.0, 3.0], sigma_bar=0.01)
    with pytest.raises(ValueError, match="'n'"):
        tn.design_chain(1, {}, {1: 0.1}, sigma_bar=0.01)
    with pytest.raises(ValueError, match="'d_bar': level 6"):
        tn.design_chain(5, {2: 0.001}, {6: 0.1}, sigma_bar=0.01)
    with pytest.raises(ValueError, match="lams is not Hurwitz"):
        tn.reduced_ultimate_bound([1.0, 1.0, 1.0, 1.0], 0.001, 0.0, 0.01)
    with pytest.raises(ValueError, match="'b_low'"):
        tn.check_conditions(G, 0.5, b_low=rp.UncertainReal(0.5, range=(0.0, 1.0)))


def test_design_chain_passes_lam_max_and_gain_options():
    """n = 2 needs lam_max (the margin grows with lam_1); design_first_order's own kappa
    (gamma's exponent) travels in gain_options, not as the chain's kappa."""
    des = tn.design_chain(2, {1: 0.1}, {2: 0.2}, sigma_bar=0.01, lam_max=5.0)
    assert des.lams.shape == (1,) and 0 < des.lams[0] <= 5.0 + 1e-12 and des.lyapunov.ok
    steep = tn.design_chain(3, {1: 0.02}, {3: 0.3}, sigma_bar=0.01, gain_options={"kappa": 0.25})
    assert steep.gains.gamma.kappa == 0.25
    assert steep.gains == tn.design_first_order(steep.rho.rbar, 0.01, b_low=steep.rho.b_low,
                                                kappa=0.25)
    with pytest.raises(ValueError, match="gain_options"):
        tn.design_chain(3, {1: 0.02}, {3: 0.3}, sigma_bar=0.01, gain_options=3)
