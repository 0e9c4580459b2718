"""Closed-loop claims of Sec. 2 for plant (1) with controller (13)/(19).

Numerical tolerance: bounds are checked to 2 % (relative) after the stated
time; solver LSODA at rtol 1e-8, atol 1e-10 (robustpi.simulation).
"""

import control as ct
import loops
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp
from robustpi import tuning
from robustpi.paper import example1

TOL = 0.02
EX1 = example1.GAINS


def loop(gains, rho, params=None, rho_u=None):
    return loops.first_order_loop(rho, gains=gains, params=params, rho_u=rho_u, outputs=None)


def run(sys, t_end, x0, n=4001, **kw):
    t = np.linspace(0, t_end, n)
    resp = rp.simulation.simulate(sys, t, initial_state=x0, **kw)
    return resp.time, resp.states[0], resp.states[1]


# --- Proposition 1 ----------------------------------------------------------------

designs = st.fixed_dictionaries(
    {
        "rbar": st.floats(0.3, 2.0),
        "ybar": st.floats(0.005, 0.05),
        "k": st.floats(0.2, 1.0),
        "alpha": st.sampled_from([rp.ARCTAN, rp.TANH, rp.ALGEBRAIC]),
    }
)


@settings(max_examples=8)
@given(
    design=designs,
    weights=st.lists(st.floats(0.05, 1.0), min_size=4, max_size=4),
    omegas=st.lists(st.floats(0.05, 2.0), min_size=2, max_size=2),
    phases=st.lists(st.floats(0, 2 * np.pi), min_size=2, max_size=2),
    sign=st.sampled_from([-1.0, 1.0]),
    y0=st.floats(-1.0, 1.0),
)
def test_prop1_paper_bound_for_slowly_varying_rho(design, weights, omegas, phases, sign, y0):
    """Prop. 1: |y| <= y_bar (16) and |z| <= z bound after a finite time.

    rho = c + a1 sin(w1 t + p1) + a2 sin(w2 t + p2) + b sin(y) with
    |c| + a1 + a2 + b = r_bar: the integral state can cancel the constant and
    filter the slow sinusoids, which is the class where y_bar is attained
    (see test_y_bar_is_not_guaranteed_for_switching_rho for the other case).
    """
    rbar = design["rbar"]
    g = tuning.design_first_order(rbar, design["ybar"], alpha=design["alpha"], k=design["k"])
    w = np.array(weights) / np.sum(weights) * rbar
    c, a1, a2, b = sign * w[0], w[1], w[2], w[3]

    def rho(y, t, p):
        return c + a1 * np.sin(omegas[0] * t + phases[0]) + a2 * np.sin(
            omegas[1] * t + phases[1]) + b * np.sin(y)

    t_end = 8.0 / g.k + 10.0  # the integral state settles on the time scale 1/k
    t, y, z = run(loop(g, rho), t_end, [y0, 0.0], n=6001)
    late = t >= t_end / 2
    ybar = tuning.ultimate_bound(g, rbar)
    assert np.max(np.abs(y[late])) <= ybar * (1 + TOL)
    assert np.max(np.abs(z[late])) <= tuning.z_bound(g, rbar) * (1 + TOL)
    assert np.all(np.abs(z) <= g.M2 * 1.5 + rbar)  # no wind-up excursions at all


@settings(max_examples=6)
@given(
    design=designs,
    sharp=st.floats(1.0, 30.0),
    omega=st.floats(0.1, 3.0),
    mix=st.floats(0.0, 1.0),
    y0=st.floats(-2.0, 2.0),
)
def test_prop1_guaranteed_bounds_for_any_bounded_rho(design, sharp, omega, mix, y0):
    """For every |rho| <= r_bar: |z| <= z_bound and |y| <= guaranteed_bound, eventually."""
    rbar = design["rbar"]
    g = tuning.design_first_order(rbar, design["ybar"], alpha=design["alpha"], k=design["k"])

    def rho(y, t, p):
        square = np.tanh(sharp * np.sin(omega * t))  # up to a near square wave
        return rbar * ((1 - mix) * square + mix * np.sin(3 * omega * t + y))

    t, y, z = run(loop(g, rho), 30.0, [y0, 0.0], n=6001, max_step=0.05)
    late = t >= 10.0
    assert np.max(np.abs(z[late])) <= tuning.z_bound(g, rbar) * (1 + TOL)
    assert np.max(np.abs(y[late])) <= tuning.guaranteed_bound(g, rbar) * (1 + TOL)
    assert np.max(np.abs(y[late])) <= tuning.coarse_bound(g)


def test_y_bar_is_not_guaranteed_for_switching_rho():
    """A finding: (16) fails for a bounded rho that switches faster than z can follow.

    After rho jumps from -r_bar to +r_bar the integral state still holds about
    +r_bar, the sum S_M2[z] + rho reaches 2 r_bar and y leaves the y_bar band,
    again after every switch. The guaranteed bound still holds.
    """
    rbar = 1.5
    t, y, z = run(loop(EX1, lambda y, t, p: rbar * np.tanh(20 * np.sin(0.3 * t))), 40.0,
                  [0.5, 0.0], n=8001, max_step=0.05)
    peak = np.max(np.abs(y[t >= 10]))
    assert peak > 1.5 * tuning.ultimate_bound(EX1, rbar)
    assert peak <= tuning.guaranteed_bound(EX1, rbar)


# --- P1, P2, Lemma 1, Comment 1 ---------------------------------------------------------


@pytest.mark.parametrize("r", [1.2, -0.7, 0.0])
def test_p1_constant_rho(r):
    t, y, z = run(loop(EX1, lambda y, t, p: p["r"] + 0 * y, params={"r": r}), 60.0, [0.3, 0.0])
    assert abs(y[-1]) < 1e-6
    assert abs(z[-1] + r) < 1e-5


def test_p2_vanishing_rho():
    g = rp.RobustPIGains(kp=2, kd=1, L=5, M1=2, M2=1, gamma=rp.Gamma(rp.ARCTAN, 1.0, 1.0, 0.5))
    rep = tuning.check_vanishing(g, lambda y: 0.8 * np.abs(np.sin(y)), 100.0, rbar_b=0.8)
    assert rep.ok
    t, y, z = run(loop(g, lambda y, t, p: 0.8 * np.sin(y) * np.cos(t)), 60.0, [2.0, 0.5])
    assert abs(y[-1]) < 1e-4 and abs(z[-1]) < 1e-4


@pytest.mark.parametrize("i", [1, 2, 3])
def test_comment1_sin_power(i):
    # L = 2, kp = 1, saturation level 2, delta = 0.1 (paper note 8); M2 < kp*M1 - 1 - delta
    g = rp.RobustPIGains(kp=1, kd=1, L=2, M1=2, M2=0.5, gamma=rp.Gamma(rp.ARCTAN, 1.0, 1.0, 0.5))
    assert tuning.check_vanishing(g, lambda y: np.abs(np.sin(y)) ** i, 100.0, rbar_b=1.0,
                                  delta=0.1).ok
    t, y, z = run(loop(g, lambda y, t, p: np.sin(y) ** i), 80.0, [1.0, 0.0])
    assert abs(y[-1]) < 1e-3 and abs(z[-1]) < 1e-3


def test_lemma1_constant_plus_vanishing():
    r0 = 0.6
    t, y, z = run(loop(EX1, lambda y, t, p: r0 + 0.5 * np.sin(y) * np.cos(2 * t)), 60.0,
                  [-0.4, 0.0])
    assert abs(y[-1]) < 1e-5
    assert abs(z[-1] + r0) < 1e-4


# --- Proposition 2 --------------------------------------------------------------------


def rho_u(y):
    return 1 + np.sqrt(np.abs(y)) + y**2


def test_prop2_unbounded_rho_stays_bounded():
    rbar = 1.0
    g = tuning.design_first_order(rbar, 0.01)

    def rho(y, t, p):
        return rbar * rho_u(y) * (0.5 + 0.4 * np.sin(0.5 * t))

    t, y, z = run(loop(g, rho, rho_u=rho_u), 40.0, [5.0, 0.0], n=8001)
    assert np.all(np.isfinite(y)) and np.max(np.abs(y)) <= 5.0 + 1e-9
    late = t >= 20
    assert np.max(np.abs(y[late])) <= tuning.ultimate_bound(g, rbar) * (1 + TOL)
    assert np.max(np.abs(z[late])) <= tuning.z_bound(g, rbar) * (1 + TOL)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the escape overflows, on purpose
def test_prop2_without_rho_u_the_loop_escapes_and_the_failure_raises():
    rbar = 1.0
    g = tuning.design_first_order(rbar, 0.01)
    sys = loop(g, lambda y, t, p: rbar * rho_u(y) * 0.9)
    with pytest.raises(RuntimeError):
        run(sys, 5.0, [5.0, 0.0])


# --- blocks and interconnection -------------------------------------------------------


def test_misspelled_signal_is_an_error():
    plant = rp.plants.first_order(lambda y, t, p: 0 * y)
    ctrl = rp.controllers.robust_pi(EX1)
    # the y -> ctrl.y connection is forgotten (e.g. a typo in the list): pyproject's
    # filterwarnings turns python-control's "Unused input(s)" warning into an error
    with pytest.raises(UserWarning, match="Unused input"):
        ct.interconnect([plant, ctrl], connections=[["plant.u", "ctrl.u"]],
                        inplist=[], outlist=["plant.y"])


def test_block_functions_broadcast_over_samples():
    rng = np.random.default_rng(0)
    N = 7
    ctrl = rp.controllers.robust_pi(EX1, rho_u=rho_u, reference=True)
    plant = rp.plants.first_order(lambda y, t, p: p["a"] * np.sin(y + t), params={"a": 1.0})
    X = rng.normal(size=(1, N))
    U = rng.normal(size=(3, N))
    P = dict(ctrl.params) | {"ctrl.kp": rng.uniform(1, 4, N), "ctrl.L": rng.uniform(10, 60, N)}
    Pp = {"plant.a": rng.uniform(0, 2, N)}
    for sys, params, u in ((ctrl, P, U), (plant, Pp, U[:1])):
        dx = sys.updfcn(0.3, X, u, params)
        out = sys.outfcn(0.3, X, u, params)
        assert dx.shape == (1, N) and out.shape == (1, N)
        for j in range(N):
            pj = {k: (v[j] if np.ndim(v) else v) for k, v in params.items()}
            np.testing.assert_allclose(sys.updfcn(0.3, X[:, j], u[:, j], pj), dx[:, j])
            np.testing.assert_allclose(sys.outfcn(0.3, X[:, j], u[:, j], pj), out[:, j])


def test_params_are_namespaced_and_overridable():
    sys = loop(EX1, lambda y, t, p: p["r"] + 0 * y, params={"r": 1.0})
    assert {"ctrl.kp", "ctrl.M2", "plant.r"} <= set(sys.params)
    t, y, z = run(sys, 60.0, [0.0, 0.0])
    t2, y2, z2 = run(sys, 60.0, [0.0, 0.0], params={"plant.r": -0.5})
    assert z[-1] == pytest.approx(-1.0, abs=1e-4) and z2[-1] == pytest.approx(0.5, abs=1e-4)


def test_tracking_feedforward_gives_regulation_dynamics():
    """With dr fed forward, the error of the tracking loop equals the regulation loop."""
    rho = lambda y, t, p: 0.7 + 0 * y  # noqa: E731
    ref = rp.reference.sinusoid(2.0, 1.5)
    track = ct.interconnect(
        [ref, rp.plants.first_order(rho), rp.controllers.robust_pi(EX1, reference=True)],
        inplist=[], outlist=["plant.y", "ref.r"])
    t = np.linspace(0, 10, 2001)
    tr = rp.simulation.simulate(track, t, initial_state=[0.3, 0.0])
    reg = rp.simulation.simulate(loop(EX1, rho), t, initial_state=[0.3, 0.0])
    np.testing.assert_allclose(tr.outputs[0] - tr.outputs[1], reg.states[0], atol=1e-6)


def test_bad_block_arguments():
    with pytest.raises(ValueError, match="rho"):
        rp.plants.first_order(1.0)
    with pytest.raises(ValueError, match="rho_u"):
        rp.controllers.robust_pi(EX1, rho_u=2.0)
    with pytest.raises(ValueError, match="gains"):
        rp.controllers.robust_pi({"kp": 1})
    with pytest.raises(ValueError, match="omega"):
        rp.reference.sinusoid(1.0, -1.0)


def test_same_named_blocks_would_share_params_and_are_refused():
    """interconnect merges params by key: two default-named controllers would share kp."""
    p1 = rp.plants.first_order(lambda y, t, p: 0 * y, name="p1")
    p2 = rp.plants.first_order(lambda y, t, p: 0 * y, name="p2")
    c1, c2 = rp.controllers.robust_pi(EX1), rp.controllers.robust_pi(EX1.replace(kp=6.0))
    with pytest.warns(UserWarning, match="duplicate name"):
        sys = ct.interconnect(
            [p1, c1, p2, c2], connections=[[(0, 0), (1, 0)], [(1, 0), (0, 0)],
                                           [(2, 0), (3, 0)], [(3, 0), (2, 0)]],
            inplist=[], outlist=[(1, 0), (3, 0)])
    with pytest.raises(ValueError, match="both define parameter 'ctrl.kp'"):
        rp.simulation.simulate(sys, np.linspace(0, 1, 11), initial_state=[1, 0, 1, 0])
    with pytest.raises(ValueError, match="both define parameter"):
        rp.simulate(sys, np.linspace(0, 1, 11), initial_state=[1, 0, 1, 0],
                    samples={"ctrl.kp": [1.0, 2.0]})


def test_simulation_overrides_are_checked():
    sys = loop(EX1, lambda y, t, p: p["r"] + 0 * y, params={"r": 1.0})
    t = np.linspace(0, 1, 11)
    with pytest.raises(ValueError, match="'ctrl.KP' is not a parameter"):
        rp.simulation.simulate(sys, t, initial_state=[0, 0], params={"ctrl.KP": 1.0})
    with pytest.raises(ValueError, match=r"params\['plant.r'\]"):
        rp.simulation.simulate(sys, t, initial_state=[0, 0], params={"plant.r": np.nan})
    with pytest.raises(ValueError, match="initial_state"):
        rp.simulation.simulate(sys, t, initial_state=[np.nan, 0])
    with pytest.raises(ValueError, match="timepts"):
        rp.simulation.simulate(sys, t[::-1], initial_state=[0, 0])


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_finite_escape_stops_with_a_clear_error():
    """y' = y^2 escapes in finite time: the blow-up event stops LSODA instead of stalling."""
    sys = loop(EX1, lambda y, t, p: y**2)
    with pytest.raises(RuntimeError, match="diverged"):
        rp.simulation.simulate(sys, np.linspace(0, 3, 31), initial_state=[5.0, 0.0])


def test_closed_loop_response_plots_without_arguments():
    resp = rp.simulation.simulate(loop(EX1, lambda y, t, p: 0.5 + 0 * y), np.linspace(0, 1, 51),
                                  initial_state=[0.1, 0.0])
    cplt = resp.plot()
    assert cplt.lines.size >= 2
