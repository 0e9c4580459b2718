"""robustpi.tuning.sampling_check: the exact sampled-data check and the sampled band.

* The counterexample of the approximate chain formula (kp = 1, L = 20, lam = (200, 30), b = 1)
  is a FAIL at 50 ms, with Ts_max within 0.5 % of 40.4 ms.
* Over 400 random designs of orders 2-8 (both chain forms, the three sampled laws, delays 0,
  1/2 and 1 sample, lam_(n-1)*Ts up to 3), Ts_max agrees to 0.5 % with an independent
  computation: the Jacobian of the one-sample map built from the real discrete block
  (finite differences of ``discretize(...)``'s output and update) and the chain's exact
  propagation by its Taylor polynomials, with the delay as a split of the sample interval.
* The sampled band (A1-A3 of the module docstring) is an upper bound within 3x of the
  simulated worst case over the box: Example 2 at 10 ms (implicit, with and without the
  estimate, undelayed and compensated for one sample of delay) and a DC-motor speed loop at
  100 Hz.
* ``lumped=`` (a bound on sup|rho/b|) is r_bar/b_low given directly, and certifies the DC
  motor's band where r_bar/b_low does not.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp
from robustpi.digital import discretize
from robustpi.paper.example2 import GAINS
from robustpi.tuning import (
    explicit_slope,
    max_explicit_period,
    max_sample_period,
    sampled_radius,
    sampling_check,
)

SIGMOIDS = (rp.ARCTAN, rp.TANH, rp.ALGEBRAIC)
COUNTER = rp.RobustPIGains(1, 0.01, 20, 2, 1, rp.Gamma(rp.ARCTAN, 1, 0, 0.5))


def test_example2_numbers():
    """slope = kp*L*sqrt(beta0) = 5*60*sqrt(60); Ts_max of the explicit form is 2/(slope*b_high)
    up to the integral path's O(Ts*kd/kp) (Jury: a < 2 + e/2)."""
    assert explicit_slope(GAINS) == pytest.approx(5 * 60 * np.sqrt(60), rel=1e-12)
    rep = sampling_check(GAINS, 0.01, (0.6, 1.0))
    assert not rep.ok and rep["recommended method"] == "implicit"
    quick = 2 / (5 * 60 * np.sqrt(60))
    assert rep["Ts_max (explicit, approximate formula) [s]"] == pytest.approx(quick, rel=1e-12)
    assert rep["Ts_max (explicit) [s]"] == pytest.approx(quick, rel=1e-3)
    assert rep["Ts_max (explicit) [s]"] > quick  # the integral path widens it (e > 0)
    assert rep["worst b (explicit)"] == 1.0
    assert "implicit" in str(rep) and "FAIL" in str(rep)
    assert "<table>" in rep._repr_html_() and "b_hat" in rep._repr_html_()
    fast = sampling_check(GAINS, 5e-4, (0.6, 1.0))
    assert fast.ok and fast["recommended method"] == "explicit"


def test_the_counterexample_fails_at_50_ms():
    """kp = 1, L = 20, lam = (200, 30), b = 1: FAIL at 50 ms, Ts_max = 40.4 ms (to 0.5 %),
    where the approximate formula passed 50 ms and recommended the explicit form."""
    rep = sampling_check(COUNTER, 0.05, lams=[200.0, 30.0])
    assert not rep.checks[0].ok and rep.checks[0].name.startswith("explicit")
    assert rep["Ts_max (explicit) [s]"] == pytest.approx(0.0404, rel=5e-3)
    assert rep["Ts_max (explicit, approximate formula) [s]"] > 0.05  # the old formula passes
    assert rep["recommended method"] != "explicit"
    assert "approximate formula" in str(rep) and "unstable above 0.0404" in str(rep)
    assert sampled_radius(COUNTER, 0.05, lams=[200.0, 30.0]) > 1.25
    only = sampling_check(COUNTER, 0.05, lams=[200.0, 30.0], method="explicit")
    assert not only.ok and len(only.checks) == 1
    assert sampling_check(COUNTER, 0.04, lams=[200.0, 30.0], method="explicit").ok


def _tail(gains, Ts, b, method="explicit", K=400):
    d = discretize(rp.controllers.robust_pi(gains), Ts, method, b_hat=b)
    s, x = 1e-3, np.zeros(1)
    out = []
    for k in range(K):
        u = d.outfcn(k * Ts, x, np.array([s]), d.params)[0]
        x = np.asarray(d.updfcn(k * Ts, x, np.array([s]), d.params)).reshape(1)
        s = s + Ts * b * u
        out.append(s)
    # the chattering amplitude: the sample-to-sample change of s over the last 100 samples
    return np.max(np.abs(np.diff(out[-101:])))


@settings(max_examples=10, deadline=None)
@given(kp=st.floats(1, 10), L=st.floats(10, 100), beta0=st.floats(0.5, 4), b=st.floats(0.5, 2))
def test_ts_max_is_the_stability_boundary(kp, L, beta0, b):
    """First-order plant: at 0.8*Ts_max the sampled loop converges, at 1.25*Ts_max it chatters,
    and the implicit form converges at 10*Ts_max (random designs)."""
    g = rp.RobustPIGains(kp=kp, kd=0.1 * kp, L=L, M1=3, M2=1,
                         gamma=rp.Gamma(rp.ARCTAN, beta0, 0.0, 0.5))
    ts_max = max_sample_period(g, b)
    assert ts_max == pytest.approx(max_explicit_period(g, b), rel=0.05)
    assert sampling_check(g, 0.8 * ts_max, (b, b), method="explicit").ok
    assert not sampling_check(g, 1.25 * ts_max, (b, b), method="explicit").ok
    assert _tail(g, 0.8 * ts_max, b) < 1e-4 * 1e-3
    assert _tail(g, 1.25 * ts_max, b) > 1e-1 * 1e-3
    assert sampling_check(g, 10 * ts_max, (b, b), b_hat=b, method="implicit").ok
    assert _tail(g, 10 * ts_max, b, "implicit") < 1e-4 * 1e-3  # the recommendation works


# --- an independent computation of the linearised sampled loop ---------------------------

def _propagate(x: np.ndarray, u: float, b: float, tau: float) -> np.ndarray:
    """The chain x_i' = x_(i+1), x_n' = b*u over tau with u constant: its Taylor polynomials."""
    n = x.size
    out = np.empty(n)
    for i in range(n):
        out[i] = sum(x[i + j] * tau**j / math.factorial(j) for j in range(n - i))
        out[i] += b * u * tau ** (n - i) / math.factorial(n - i)
    return out


def independent_radius(block, n: int, b: float, delay: float) -> float:
    """Spectral radius of the Jacobian at 0 of the one-sample map of the real sampled loop.

    State (x, the block's states without the estimator's ready flag, u_(k-1)); the block's
    output and update evaluated at perturbed states (central differences); the plant
    propagated over [t_k, t_k + delay*Ts) with u_(k-1) and over the rest with u_k
    (delay in [0, 1]).
    """
    Ts = block.dt
    nc = block.nstates
    free = [i for i, s in enumerate(block.state_labels) if s != "w_ready"]
    base = np.zeros(nc)
    if "w_ready" in block.state_labels:
        base[block.state_labels.index("w_ready")] = 1.0

    def step(X):
        x, xc_free, up = X[:n], X[n:n + len(free)], X[-1]
        xc = base.copy()
        xc[free] = xc_free
        u = float(np.ravel(block.outfcn(0.0, xc, x, block.params))[0])
        xc_next = np.ravel(block.updfcn(0.0, xc, x, block.params))
        x_next = _propagate(_propagate(x, up, b, delay * Ts), u, b, (1.0 - delay) * Ts)
        return np.r_[x_next, xc_next[free], u]

    N = n + len(free) + 1
    h = 1e-6
    J = np.empty((N, N))
    for j in range(N):
        e = np.zeros(N)
        e[j] = h
        J[:, j] = (step(e) - step(-e)) / (2 * h)
    return float(np.max(np.abs(np.linalg.eigvals(J))))


def _random_design(data, n):
    """A chain design whose approximate Ts_max makes lam_(n-1)*Ts range over [0.01, 30] (the
    exact Ts_max then gives lam_(n-1)*Ts from 0.01 to about 2/b <= 4)."""
    poles = data.draw(st.lists(st.floats(0.3, 3.0), min_size=n - 1, max_size=n - 1))
    lams = np.real(np.poly(-np.array(poles)))[1:][::-1].copy()
    q = 10 ** data.draw(st.floats(-2, math.log10(30.0)), label="approximate lam_(n-1)*Ts")
    kp, rho0, b = data.draw(st.floats(0.5, 3)), data.draw(st.floats(0.5, 2)), data.draw(
        st.floats(0.5, 1.5))
    gamma = rp.Gamma(data.draw(st.sampled_from(SIGMOIDS)), data.draw(st.floats(0.5, 2)),
                     data.draw(st.floats(0, 1)), 0.5)
    slope0 = float(gamma.derivative(0.0))
    L = 2 * lams[-1] / (q * kp * rho0 * slope0 * b)
    kd = kp * 10 ** data.draw(st.floats(-2, -0.5))
    g = rp.RobustPIGains(kp=kp, kd=kd, L=L, M1=2.0, M2=1.0, gamma=gamma)
    return g, lams, rho0, b


@pytest.mark.slow
@settings(max_examples=400, deadline=None, derandomize=True)
@given(data=st.data(), n=st.integers(2, 8), form=st.sampled_from(["cancel", "printed"]),
       law=st.sampled_from(["explicit", "implicit", "implicit + estimate"]),
       delay=st.sampled_from([0.0, 0.5, 1.0]))
def test_ts_max_agrees_with_an_independent_computation(data, n, form, law, delay):
    """The check's Ts_max is where the real sampled loop's linearisation loses stability, to
    0.5 %: below 0.995*Ts_max the independent radius is < 1, at 1.005*Ts_max it is > 1."""
    g, lams, rho0, b = _random_design(data, n)
    method, estimate = ("implicit", True) if law == "implicit + estimate" else (law, False)
    b_hat = b * data.draw(st.floats(0.8, 1.25), label="b_hat/b")
    kw = dict(method=method, estimate_disturbance=estimate, b_hat=b_hat, delay=delay,
              rho=rho0, lams=lams, form=form)
    ts = max_sample_period(g, (b, b), **kw)
    ctrl = rp.controllers.chain_pi(g, lams, (rho0, 0.0), form=form)

    def radius(Ts):  # the block discretize builds for the delay (compensated if implicit)
        block = discretize(ctrl, Ts, method, b_hat=b_hat, estimate_disturbance=estimate,
                           delay=delay)
        return independent_radius(block, n, b, delay)

    scale = 1.0 / (g.kp * rho0 * g.L * float(g.gamma.derivative(0.0)) * b)
    if ts == 0:  # unstable already as Ts -> 0 (form "printed" with a weak rho_l*kp)
        assert radius(min(1e-3 * scale, 1e-3 / lams[-1])) > 1.0
        return
    if math.isinf(ts):  # stable at every period scanned: so is the real loop at large ones
        assert radius(100.0 * scale) < 1.0
        return
    assert radius(0.995 * ts) < 1.0
    assert radius(1.005 * ts) > 1.0


@pytest.mark.parametrize(("law", "delay", "compensate"), [
    (law, delay, comp) for law in ("explicit", "implicit", "implicit + estimate")
    for delay, comp in ((0.0, None), (1.0, False), (1.0, None), (0.5, None))
    if not (law == "explicit" and comp is False)])  # the explicit form has no compensation
@pytest.mark.parametrize("block", ["robust_pi", "sliding_pi example"])
def test_ts_max_of_robust_pi_and_sliding_pi(block, law, delay, compensate):
    """The first-order robust_pi (n = 1) and the Sec. 3.3 sliding_pi (n = 2, form "printed",
    S_M2[z] not multiplied by rho_l: rho_z = 1) against the same independent computation, with
    the delay uncompensated and compensated (the default of discretize and of the check)."""
    method, estimate = ("implicit", True) if law == "implicit + estimate" else (law, False)
    g = rp.RobustPIGains(kp=2.0, kd=0.5, L=30.0, M1=3.0, M2=1.0,
                         gamma=rp.Gamma(rp.ARCTAN, 1.0, 0.5, 0.5))
    b, b_hat = 1.2, 1.0
    if block == "robust_pi":
        ctrl, n, kw = rp.controllers.robust_pi(g), 1, {}
    else:
        ctrl = rp.controllers.sliding_pi(g, 2.0, rp.controllers.example_rho_l, form="example")
        n, kw = 2, {"lams": [2.0], "form": "printed", "rho_z": 1.0}
    ts = max_sample_period(g, b, method=method, estimate_disturbance=estimate, b_hat=b_hat,
                           delay=delay, compensate=compensate, **kw)
    if math.isinf(ts):
        ts = 1.0  # stable at every period scanned: check a long one
        block_at = discretize(ctrl, ts, method, b_hat=b_hat, estimate_disturbance=estimate,
                              delay=delay, compensate=compensate)
        assert independent_radius(block_at, n, b, delay) < 1.0
        return
    for factor, stable in ((0.995, True), (1.005, False)):
        d = discretize(ctrl, factor * ts, method, b_hat=b_hat, estimate_disturbance=estimate,
                       delay=delay, compensate=compensate)
        assert (independent_radius(d, n, b, delay) < 1.0) == stable


def test_the_random_designs_reach_lam_ts_of_3():
    """The strategy of the 400-design test covers lam_(n-1)*Ts_max from below 0.1 to above 3:
    a weak proportional path (q = 30) with the held -K_lam x of form "cancel" and b = 0.6
    (Ts*b*lam_(n-1) < 2 is then the limit)."""
    lam_ts = []
    for q, b in ((0.01, 1.0), (30.0, 0.6)):
        lams = np.array([3.0])
        g = rp.RobustPIGains(kp=1.0, kd=0.01, L=2 * lams[-1] / (q * b), M1=2.0, M2=1.0,
                             gamma=rp.Gamma(rp.ARCTAN, 1.0, 0.0, 0.5))
        lam_ts.append(lams[-1] * max_sample_period(g, b, lams=lams))
    assert lam_ts[0] < 0.1 and lam_ts[-1] > 3.0


def test_delay_shrinks_ts_max_and_first_order_implicit_is_stable_at_any_ts():
    """One sample of delay: the explicit Ts_max of the first-order loop drops from 2/k to about
    (1/k) (the delayed map's characteristic polynomial l^2 - l + Ts*k has |l| = 1 at Ts*k = 1);
    the undelayed implicit form is stable at every Ts for b < 2*b_hat, the delayed one is not."""
    g = rp.RobustPIGains(kp=2.0, kd=0.02, L=50.0, M1=3.0, M2=1.0,
                         gamma=rp.Gamma(rp.ARCTAN, 1.0, 0.0, 0.5))
    k = explicit_slope(g)
    assert max_sample_period(g) == pytest.approx(2 / k, rel=2e-2)
    assert max_sample_period(g, delay=1.0) == pytest.approx(1 / k, rel=2e-2)
    assert max_sample_period(g, (0.5, 1.9), method="implicit", b_hat=1.0, rho_z=1.0) > 10.0
    assert max_sample_period(g, (0.5, 1.9), method="implicit", b_hat=1.0, delay=1.0,
                             compensate=False) < 1.0
    assert max_sample_period(g, (0.5, 2.1), method="implicit", b_hat=1.0) < 1.0


@pytest.mark.parametrize("r", [1.25, 1.5, 1.9])
def test_delayed_implicit_limit_is_r_beta_over_1_plus_beta(r):
    """With one sample of delay the implicit first-order loop needs r*beta/(1 + beta) < 1,
    r = b/b_hat, beta = Ts*b_hat*k (its map s_(k+1) = s_k - r*beta/(1 + beta)*s_(k-1) has
    |lambda|^2 = r*beta/(1 + beta)): Ts_max = 1/((r - 1)*b_hat*k) with a slow integral."""
    g = rp.RobustPIGains(kp=2.0, kd=1e-4, L=50.0, M1=3.0, M2=1.0,
                         gamma=rp.Gamma(rp.ARCTAN, 1.0, 0.0, 0.5))
    k, b_hat = explicit_slope(g), 1.0
    ts = max_sample_period(g, r * b_hat, method="implicit", b_hat=b_hat, delay=1.0,
                           compensate=False)
    assert ts == pytest.approx(1 / ((r - 1) * b_hat * k), rel=1e-3)


def test_the_radius_is_the_worst_over_the_b_range():
    """The reported radius is the worst over b (both ends and a grid): at least the radius at
    each of 9 values of b in the range, and the worst b reported lies in the range."""
    rep = sampling_check(GAINS, 0.01, (0.6, 1.0), b_hat=0.8, method="implicit",
                         estimate_disturbance=True)
    assert 0.6 <= rep["worst b (implicit + estimate)"] <= 1.0
    r_grid = [sampled_radius(GAINS, 0.01, b, method="implicit", estimate_disturbance=True,
                             b_hat=0.8) for b in np.linspace(0.6, 1.0, 9)]
    assert rep["spectral radius (implicit + estimate)"] >= max(r_grid) - 1e-12


# --- the sampled band ----------------------------------------------------------------------

def _example2_peak(Ts: float, estimate: bool, delay: float = 0.0) -> float:
    """max |sigma| for t >= 10 s of Example 2 under the sampled implicit law over the box
    (the 4 corners and 4 random plants); with ``delay`` the compensated law, run with it."""
    from robustpi.paper import example2 as ex

    plant = rp.plants.pendulum_dc_motor()
    ctrl = rp.controllers.sliding_pi(ex.GAINS, ex.LAM, rp.controllers.example_rho_l,
                                     form="example", reference=True)
    d = discretize(ctrl, Ts, "implicit", b_hat=0.8, estimate_disturbance=estimate,
                   delay=delay)
    ref = rp.reference.sinusoid(1.0, 1.0, order=2)
    loop = rp.interconnect([ref, plant, d], inplist=[],
                           outlist=["plant.x1", "plant.x2", "ref.r", "ref.dr"],
                           outputs=["x1", "x2", "r", "dr"])
    unc = plant.uncertainty
    corners, rand = unc.vertices(), unc.sample(4, rng=1)
    samples = {k: np.r_[corners[k], rand[k]] for k in corners}
    t = np.arange(0.0, 14.0 + 1e-9, Ts / 4)
    res = rp.simulate(loop, t, initial_state=[0.5, 0.0] + [0.0] * (loop.nstates - 2),
                      samples=samples)
    y = res.outputs
    sigma = (y[0] - y[2]) + (y[1] - y[3])
    return float(np.max(np.abs(sigma[:, t >= 10.0])))


@pytest.mark.slow
@pytest.mark.parametrize("estimate", [False, True])
def test_example2_band_is_within_3x_of_the_simulated_worst_case(estimate):
    """Example 2 at 10 ms (r_bar = 2.7, b in [0.6, 1], b_hat = 0.8): the bound is above the
    simulated max |sigma| over the box and less than 3 times it."""
    rep = sampling_check(GAINS, 0.01, (0.6, 1.0), b_hat=0.8, rbar=2.7 * 0.6, rho_z=1.0,
                         method="implicit", estimate_disturbance=estimate)
    name = "implicit + estimate" if estimate else "implicit"
    bound = rep[f"sampled |s| bound ({name})"]
    peak = _example2_peak(0.01, estimate)
    print(f"Example 2 at 10 ms, {name}: measured {peak:.3g}, bound {bound:.3g}")
    assert rep.ok
    assert peak <= bound <= 3 * peak


@pytest.mark.slow
@pytest.mark.parametrize("estimate", [False, True])
def test_compensated_band_is_a_bound_with_one_sample_of_delay(estimate):
    """Example 2 at 10 ms with one sample of computation delay, the compensated implicit law
    run with the delay: the bound (sigma_bar + 2*Ts*b_hat*rho*r_bar/b_low without the estimate,
    sigma_bar with it) is above the simulated max |sigma| over the box and within 3 times it."""
    rep = sampling_check(GAINS, 0.01, (0.6, 1.0), b_hat=0.8, rbar=2.7 * 0.6, rho_z=1.0,
                         method="implicit", estimate_disturbance=estimate, delay=1.0)
    name = "implicit + estimate" if estimate else "implicit"
    bound = rep[f"sampled |s| bound ({name})"]
    peak = _example2_peak(0.01, estimate, delay=1.0)
    print(f"Example 2 at 10 ms, delay 1 compensated, {name}: measured {peak:.3g}, "
          f"bound {bound:.3g}")
    assert rep.ok and rep["delay compensated (implicit)"]
    assert peak <= bound <= 3 * peak


MOTOR = {"b": (37.5, 68.75), "rbar": 17.6, "band": 0.5, "Ts": 0.01}


def _motor_gains():
    """A first-order design for the motor's speed loop: (16) at a continuous band of 0.2 rad/s
    with r_bar/b_low = 17.6/37.5 (design_first_order with the input gain's range)."""
    b_low, b_high = MOTOR["b"]
    b = rp.UncertainReal(0.5 * (b_low + b_high), range=(b_low, b_high))
    return rp.tuning.design_first_order(MOTOR["rbar"], 0.2, b=b)


@pytest.mark.slow
def test_motor_band_at_100_hz_is_certified_and_within_3x():
    """The DC-motor speed loop (b = K/J in [37.5, 68.75], |rho| <= 17.6, band 0.5 rad/s) at
    100 Hz, implicit with b_hat the nominal b: the bound meets the band (so export-c passes it),
    is above the simulated worst case over the box and within 3 times it."""
    g = _motor_gains()
    b_low, b_high = MOTOR["b"]
    b_hat = 0.5 * (b_low + b_high)
    rep = sampling_check(g, MOTOR["Ts"], MOTOR["b"], b_hat=b_hat, rbar=MOTOR["rbar"],
                         method="implicit", band=MOTOR["band"])
    bound = rep["sampled |s| bound (implicit)"]
    assert rep.ok, str(rep)
    K = rp.UncertainReal(b_hat, range=(b_low, b_high))
    # the load: a torque varying at 2 rad/s (quasi-static over a sample, A2; faster than the
    # integral's cancellation) that reaches the bound |rho| <= 17.6
    plant = rp.plants.first_order(lambda y, t, p: p["c"] * np.sin(2.0 * t), b=K,
                                  params={"c": rp.UncertainReal(15.0, range=(12.0, 17.6))})
    d = discretize(rp.controllers.robust_pi(g), MOTOR["Ts"], "implicit", b_hat=b_hat)
    loop = rp.interconnect([plant, d], inplist=[], outlist=["plant.y"], outputs=["y"])
    unc = plant.uncertainty
    corners, rand = unc.vertices(), unc.sample(4, rng=2)
    samples = {k: np.r_[corners[k], rand[k]] for k in corners}
    t = np.arange(0.0, 16.0 + 1e-9, MOTOR["Ts"] / 4)
    res = rp.simulate(loop, t, initial_state=[0.0, 0.0], samples=samples)
    peak = float(np.max(np.abs(res.outputs[0][:, t >= 3.0])))
    print(f"motor at 100 Hz, implicit: measured {peak:.3g}, bound {bound:.3g}, band 0.5")
    assert peak <= bound <= 3 * peak


def test_band_values_and_notes():
    """The bounds of the three laws: sigma_bar (explicit, estimate) and sigma_bar +
    Ts*b_hat*rho*r_bar/b_low (implicit); inf for an unstable law; the band check and the
    recommendation follow them."""
    rep = sampling_check(GAINS, 0.01, (0.6, 1.0), b_hat=0.8, rbar=2.7 * 0.6)
    sigma_bar = rp.tuning.ultimate_bound(GAINS, 2.7)
    assert rep["r_bar/b_low"] == pytest.approx(2.7)
    assert rep["(16) bound on |s|, continuous"] == pytest.approx(sigma_bar)
    assert rep["sampled |s| bound (explicit)"] == math.inf
    assert rep["sampled |s| bound (implicit)"] == pytest.approx(sigma_bar + 0.01 * 0.8 * 2.7)
    assert rep["sampled |s| bound (implicit + estimate)"] == pytest.approx(sigma_bar)
    banded = sampling_check(GAINS, 0.01, (0.6, 1.0), b_hat=0.8, rbar=2.7 * 0.6, band=0.005)
    assert banded["recommended method"] == "implicit + estimate"
    assert [c.ok for c in banded.checks] == [False, True, True, False, False, True]
    none = sampling_check(GAINS, 0.01, (0.6, 1.0), b_hat=0.8, rbar=2.7 * 0.6, band=1e-4)
    assert none["recommended method"] == "none" and "sample faster" in str(none)


@settings(max_examples=15, deadline=None)
@given(r=st.floats(0.05, 2.0), b_low=st.floats(0.2, 1.0), spread=st.floats(1.0, 2.0),
       delay=st.sampled_from([0.0, 1.0]), band=st.floats(1e-3, 0.1))
def test_lumped_is_rbar_over_b_low(r, b_low, spread, delay, band):
    """lumped = r/b_low gives the verdict and every value that rbar = r gives with b_low (the
    bound is named "sup|rho/b|" instead of "r_bar/b_low")."""
    b_range = (b_low, b_low * spread)
    common = dict(b_hat=b_low * (1 + spread) / 2, delay=delay, band=band)
    a = sampling_check(GAINS, 0.01, b_range, rbar=r, **common)
    b = sampling_check(GAINS, 0.01, b_range, lumped=r / b_low, **common)
    assert [(c.name, c.ok) for c in a.checks] == [(c.name, c.ok) for c in b.checks]
    va, vb = dict(a.values), dict(b.values)
    assert va.pop("r_bar/b_low") == pytest.approx(vb.pop("sup|rho/b|"), rel=1e-12)
    assert va.keys() == vb.keys()
    for k in va:
        assert va[k] == (pytest.approx(vb[k], rel=1e-12) if isinstance(va[k], float)
                         else vb[k]), k


def test_lumped_bound_of_the_motor_is_tighter():
    """The DC-motor spec: rho and b = K/J share J, so sup|rho/b| = 0.313 < r_bar/b_low = 0.47.
    At 100 Hz (implicit, b_hat the nominal b) the band 0.5 rad/s of the motor's requirement is
    met with the lumped bound and missed with r_bar/b_low."""
    from robustpi.design import DesignSpec, design

    spec = DesignSpec.from_toml(Path(__file__).parents[1] / "examples" / "specs" /
                                "dc_motor.toml")
    d = design(spec)
    assert spec.lumped_rbar < 0.7 * spec.rbar / spec.plant.b_low
    box = (spec.plant.b_low, spec.plant.b_high)
    common = dict(b_hat=spec.plant.b_nominal, method="implicit", band=0.5)
    tight = sampling_check(d.gains, 0.01, box, lumped=spec.lumped_rbar, **common)
    loose = sampling_check(d.gains, 0.01, box, rbar=spec.rbar, **common)
    assert tight["sampled |s| bound (implicit)"] < 0.5 < loose["sampled |s| bound (implicit)"]
    assert tight.ok and not loose.ok
    assert tight["sup|rho/b|"] == spec.lumped_rbar and "sup|rho/b|" in str(tight)
    with pytest.raises(ValueError, match="'rbar' and 'lumped' are exclusive"):
        sampling_check(d.gains, 0.01, box, rbar=spec.rbar, lumped=spec.lumped_rbar)
    with pytest.raises(ValueError, match="'band' needs 'rbar'.*or 'lumped'"):
        sampling_check(d.gains, 0.01, box, band=0.5)
    with pytest.raises(ValueError, match="'lumped'"):
        sampling_check(d.gains, 0.01, box, lumped=-1.0)


def test_compensated_delay_band_and_defaults():
    """With one sample of delay the implicit laws are the compensated ones by default (as
    discretize builds them): the band sigma_bar + 2*Ts*b_hat*rho*r_bar/b_low without the
    estimate, sigma_bar with it; compensate=False checks the undelayed law, whose band
    equilibrium is that of the undelayed loop; compensate=True needs a delay <= 1; the filter
    gain of the check's linearisation is that of the discrete block."""
    from robustpi.tuning import _sampled_loop

    assert _sampled_loop.ESTIMATE_FILTER == rp.digital.implicit.ESTIMATE_FILTER
    kw = dict(b_hat=0.8, rbar=2.7 * 0.6, delay=1.0)
    rep = sampling_check(GAINS, 0.01, (0.6, 1.0), **kw)
    sigma_bar = rp.tuning.ultimate_bound(GAINS, 2.7)
    assert rep["delay compensated (implicit)"] is True
    assert rep["sampled |s| bound (implicit)"] == pytest.approx(sigma_bar + 2 * 0.01 * 0.8 * 2.7)
    assert rep["sampled |s| bound (implicit + estimate)"] == pytest.approx(sigma_bar)
    plain = sampling_check(GAINS, 0.01, (0.6, 1.0), compensate=False, **kw)
    assert plain["delay compensated (implicit)"] is False
    # uncompensated, b up to b_hat*1.25 is beyond r*beta/(1 + beta) < 1: unstable
    assert not plain.checks[1].ok and rep.checks[1].ok
    with pytest.raises(ValueError, match="'compensate' needs a delay of at most 1"):
        max_sample_period(GAINS, delay=2.0, compensate=True)
    with pytest.raises(ValueError, match="'compensate'"):
        sampled_radius(GAINS, 0.01, compensate="yes", delay=1.0)
    # at delay 2 the default is the uncompensated law (discretize has no compensation there)
    assert sampled_radius(GAINS, 1e-4, delay=2.0, method="implicit") < 1


def test_bad_input():
    with pytest.raises(ValueError, match="'Ts'"):
        sampling_check(GAINS, 0.0)
    with pytest.raises(ValueError, match="b_low <= b_high"):
        sampling_check(GAINS, 0.01, (1.0, 0.5))
    with pytest.raises(ValueError, match="'b_low'"):
        sampling_check(GAINS, 0.01, (-1.0, 0.5))
    with pytest.raises(ValueError, match="'rho'"):
        sampling_check(GAINS, 0.01, rho=float("nan"))
    with pytest.raises(ValueError, match="'gains'"):
        explicit_slope("gains")
    with pytest.raises(ValueError, match="'delay'"):
        sampling_check(GAINS, 0.01, delay=-1)
    with pytest.raises(ValueError, match="'delay'"):
        max_sample_period(GAINS, delay=21)
    with pytest.raises(ValueError, match="'method'"):
        sampled_radius(GAINS, 0.01, method="trapezoid")
    with pytest.raises(ValueError, match="'estimate_disturbance'"):
        sampled_radius(GAINS, 0.01, estimate_disturbance=True)
    with pytest.raises(ValueError, match="'band' needs 'rbar'"):
        sampling_check(GAINS, 0.01, band=0.1)
    with pytest.raises(ValueError, match="'form'"):
        sampling_check(GAINS, 0.01, lams=[1.0], form="paper")


# --- the verdict of robustpi export-c and robustpi design -------------------------------------

PENDULUM = Path(__file__).parents[1] / "examples" / "specs" / "pendulum.toml"


def _c_files(out: Path) -> list[str]:
    return sorted(p.name for p in out.glob("robustpi_ctrl.*"))


def test_export_c_exit_codes(tmp_path, capsys):
    """0: every check passes, C written; 1: a check fails, the failing line on stderr, no C
    unless --force (then C and still 1); 2: usage errors (--b-hat is a gain, --delay samples)."""
    from robustpi.cli.main import main

    ok = tmp_path / "ok"
    assert main(["export-c", str(PENDULUM), "--Ts", "0.01", "--out", str(ok)]) == 0
    out = capsys.readouterr().out
    assert "implicit controller at Ts = 0.01 s" in out and "overall: FAIL" not in out
    assert _c_files(ok) == ["robustpi_ctrl.c", "robustpi_ctrl.h"]

    bad = tmp_path / "bad"
    code = main(["export-c", str(PENDULUM), "--Ts", "0.01", "--method", "explicit",
                 "--out", str(bad)])
    captured = capsys.readouterr()
    assert code == 1 and "overall: FAIL" in captured.out
    (line,) = captured.err.strip().splitlines()
    assert line.startswith("robustpi export-c: FAIL: explicit: spectral radius")
    assert "C not written (--force writes it)" in line
    assert _c_files(bad) == []

    forced = tmp_path / "forced"
    code = main(["export-c", str(PENDULUM), "--Ts", "0.01", "--method", "explicit", "--force",
                 "--out", str(forced)])
    assert code == 1 and "C written anyway (--force)" in capsys.readouterr().err
    assert _c_files(forced) == ["robustpi_ctrl.c", "robustpi_ctrl.h"]

    # --b-hat is an input gain: 1e5 is a valid (if poor) choice, checked and failed (exit 1)
    assert main(["export-c", str(PENDULUM), "--Ts", "0.01", "--b-hat", "1e5",
                 "--out", str(tmp_path / "big")]) == 1
    assert "implicit: spectral radius" in capsys.readouterr().err
    for argv in (["--b-hat", "-1"], ["--b-hat", "nan"], ["--b-hat", "inf"], ["--delay", "-1"],
                 ["--delay", "x"]):
        with pytest.raises(SystemExit) as info:
            main(["export-c", str(PENDULUM), "--Ts", "0.01", *argv, "--out", str(tmp_path)])
        assert info.value.code == 2
        assert argv[0] in capsys.readouterr().err


def test_export_c_and_design_help_state_the_exit_codes(capsys):
    from robustpi.cli.main import main

    for command in ("export-c", "design"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert "--force" in text and "Exit 0" in text and "1 when" in text and "2 for" in text


@pytest.mark.slow
def test_design_exit_1_writes_design_toml_only_with_force(tmp_path, capsys):
    """A design that fails its verification exits 1 with the failing line; design.toml is
    written only with --force (the report always)."""
    from test_cli import SMALL, write

    from robustpi.cli.main import main

    text = SMALL.replace('rho = "a*sin(t) + b*sin(y)"', 'rho = "4*a*sin(t) + b*sin(y)"')
    path = write(tmp_path, text, "under.toml")
    plain, forced = tmp_path / "plain", tmp_path / "forced"
    assert main(["design", str(path), "--out", str(plain), "--quiet"]) == 1
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("robustpi design: FAIL: ") and "design.toml not written" in line
    assert (plain / "under.md").exists() and not (plain / "design.toml").exists()
    assert main(["design", str(path), "--out", str(forced), "--quiet", "--force"]) == 1
    assert "design.toml written anyway (--force)" in capsys.readouterr().err
    assert (forced / "design.toml").exists()


@pytest.mark.slow
def test_export_c_falls_back_to_a_simulated_verification(tmp_path, capsys, monkeypatch):
    """Where no bound is derived (A3 fails: forced here), export-c simulates the sampled loop
    over the spec's plants and takes the band from the simulation, and says so."""
    from test_cli import SMALL, write

    import robustpi.tuning.sampling as sampling
    from robustpi.cli.main import main

    path = write(tmp_path, SMALL + "samples = 4\n", "small.toml")
    monkeypatch.setattr(sampling, "_band", lambda *args: math.inf)
    code = main(["export-c", str(path), "--Ts", "0.01", "--method", "implicit",
                 "--out", str(tmp_path / "c")])
    out = capsys.readouterr().out
    assert "no bound on |s| derived" in out and "simulated max |s|" in out
    (line,) = [x for x in out.splitlines() if x.startswith("sampled loop simulated:")]
    assert "max |e| for t >= 2 s, 9 plants <= target" in line and line.endswith("PASS")
    assert "the band is verified by simulating the sampled loop (1 nominal, 4 corner" in out
    assert code == 0 and "overall: FAIL" not in out


def test_the_example_script_draws_its_figure(tmp_path):
    """examples/sampling_check.py (with 10 random chains) writes its figure."""
    import importlib.util

    path = Path(__file__).parents[1] / "examples" / "sampling_check.py"
    spec = importlib.util.spec_from_file_location("sampling_check_example", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    png = module.run(tmp_path, n_designs=10)
    assert png.exists() and png.stat().st_size > 10_000
