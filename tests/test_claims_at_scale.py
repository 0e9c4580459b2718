"""The paper's claims checked on >= 1,000 random admissible designs each (issue 12, item 5).

Each test draws seeded random designs (gains that satisfy (14) for their own r_bar, as
confirmed by ``rp.tuning.check_conditions``; :mod:`claims_designs`) with random admissible
perturbations and initial states, stacks them as the (N,) samples of ONE ensemble run per
sigmoid (arctan, tanh, algebraic; for the chain of any order, one run per order n = 2..8),
and checks the precise statement the toolbox makes for
that class, per design, with 0 violations allowed. The number of designs checked per
proposition is printed at the end of the session (tests/conftest_claims.py) and issued as
a ``ClaimsChecked`` warning, so that it shows in CI's output.

What is checked, and why with these tolerances (README "findings"):

* Prop. 1, y_bar of (16), holds when the integral state can cancel rho: constant rho and
  rho slow against the integral rate k = kd/kp. On the quasi-steady manifold
  kp*gamma(L*y) = w, the mismatch w = S_M2[z] + rho obeys dw/dt = -k*w + drho/dt, so for
  rho = c + a*sin(omega*t + ph) + b*sin(y), |c| + |a| + |b| = r_bar and omega <= k,
  ultimately |w| <= |c|*0 + |a|*omega/sqrt(omega^2 + k^2) + |b|*|y| < r_bar. It is NOT
  guaranteed for fast switching rho (the README: 1.65*y_bar), where only
  ``guaranteed_bound`` is claimed, and that is what the switching test checks.
* The transient: the initial state is drawn so that the reaching phase and the integral's
  unwinding are over by TW = 3 s (``claims_designs.initial_state_bound``); what is left of
  the integral transient at the check time is at most
  (M2 + 2 r_bar)*exp(-k*(t - TW)) (``transient_slack``), and every bound is evaluated at
  r_bar + that slack. With k = kd/kp >= 2 (the designs' range) and checks from t = 8 s
  that slack is <= 5e-5*(M2 + 2 r_bar): the tolerances are derived, not tuned.
* Solver: BDF at rtol 1e-6, atol 1e-9 per sample, in chunks of 170 designs; peaks are
  read on a 0.01 s grid.
* P1/(17)/Lemma 1 (y -> 0, z -> -r or 0): the end values are compared with the same
  exponential estimate at t_end, plus 1e-6 for the solver's absolute error.
* Prop. 2 (unbounded rho, controller (19)): in the time scale d tau = rho_u(y) dt, (19)
  is (13) with the bounded perturbation rho/rho_u, so Prop. 1's statements carry over (and
  hold earlier in t, as rho_u >= 1); moreover |y| <= max(|y0|, y_M) for all t, since
  outside y_M the saturated controller dominates.

Every property has a hypothesis layer: the same check, on one design drawn by hypothesis
from the same unit-cube map, so that a failure shrinks to a minimal design. A violation in
a big run reports the failing designs' unit vectors, which reproduce them exactly
(``claims_designs.design_of``).
"""

from __future__ import annotations

import claims_designs as cd  # noqa: I001  (tests/ is on sys.path: rootdir-relative import)
import numpy as np
import pytest
from claims_designs import record
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import robustpi as rp
from robustpi import tuning

pytest_plugins = ["conftest_claims"]

pytestmark = pytest.mark.filterwarnings("default::claims_designs.ClaimsChecked")

ALPHAS = (rp.ARCTAN, rp.TANH, rp.ALGEBRAIC)
PER_ALPHA = 340
"""Designs per sigmoid: 3 x 340 = 1,020 per proposition."""

SOLVER = {"method": "BDF", "rtol": 1e-6, "atol": 1e-9, "chunk_size": 170}
GRID = 0.01
REL = 1e-6
"""Relative round-off allowance on every comparison (the bounds are exact inverses)."""

HYPO = settings(max_examples=3, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
units = st.lists(st.floats(0.0, 1.0), min_size=cd.DESIGN_UNITS, max_size=cd.DESIGN_UNITS)


# -- running one stacked ensemble of first-order designs ------------------------------------
def _metrics(after: float):
    def metrics(resp):
        y, z = resp.signal("y"), resp.states[1]
        late = resp.time >= after
        return {
            "y_late": np.abs(y[:, late]).max(axis=1),
            "z_late": np.abs(z[:, late]).max(axis=1),
            "y_sup": np.abs(y).max(axis=1),
            "y_end": np.abs(y[:, -1]),
            "z_end": z[:, -1],
        }

    return metrics


def run_first_order(designs, pert: dict, y0: np.ndarray, t_end: float, after: float,
                    rho_u=None, scale_rho=False):
    """One ensemble run: every design with its perturbation; returns the metrics dict."""
    sys = cd.first_order_loop(designs.alpha, rho_u=rho_u, scale_rho=scale_rho)
    samples = designs.samples() | {f"plant.{k}": np.asarray(v, float) for k, v in pert.items()}
    t = np.linspace(0.0, t_end, int(round(t_end / GRID)) + 1)
    x0 = np.vstack([y0, np.zeros_like(y0)])
    resp = rp.simulate(sys, t, samples=samples, initial_state=x0, keep="metrics",
                       metrics=_metrics(after), progress=False, **SOLVER)
    return resp.metrics


def _split(rng, n, parts):
    """Random nonnegative weights per design, summing to 1 over ``parts`` components."""
    w = rng.uniform(size=(n, parts)) ** 2
    return w / w.sum(axis=1, keepdims=True)


def _per_chunk(rng, n, lo, hi):
    """One random value per solver chunk, repeated over the chunk's designs.

    A switching perturbation forces small steps at each switch; in a stacked chunk every
    sample's switch costs the whole chunk, so the designs of one chunk share the switching
    times (one square wave per chunk, amplitude and sign per design)."""
    size = SOLVER["chunk_size"]
    vals = rng.uniform(lo, hi, -(-n // size))
    return np.repeat(vals, size)[:n]


def _y0(rng, designs, cap):
    pairs = zip(designs.gains, designs.rbar, strict=True)
    lim = np.array([cd.initial_state_bound(g, r, cap) for g, r in pairs])
    return lim * rng.uniform(-1.0, 1.0, len(designs))


def _violations(ok: np.ndarray, designs, what: str) -> list[str]:
    bad = np.flatnonzero(~ok)
    return [f"{what}: design {designs.design(k)} units {designs.values['units'][k].tolist()}"
            for k in bad[:3]]


def _check_at_scale(request, name: str, prop, draws) -> list:
    """``prop(designs, rng)`` on every (designs, rng) that ``draws`` yields, in turn; records
    the count under ``name``, asserts >= 1,000 designs and 0 violations, and returns the
    designs (for a claim's own statistics, which ``prop`` leaves in their values)."""
    checked, bad, drawn = 0, [], []
    for designs, rng in draws:
        n, viol = prop(designs, rng)
        checked += n
        bad += viol
        drawn.append(designs)
    record(request, name, checked, len(bad))
    assert checked >= 1000
    assert not bad, "\n".join(bad)
    return drawn


def _check_one(designs, prop, seed: int) -> None:
    """The hypothesis layer: ``prop`` on the one design drawn (inadmissible ones assumed away)."""
    assume(designs is not None)
    n, bad = prop(designs, np.random.default_rng(seed))
    assert n == 1 and not bad, "\n".join(bad)


# -- the properties: each returns (designs checked, list of violations) ---------------------
def prop1_constant(designs, rng):
    """Prop. 1 with constant rho = c, |c| <= r_bar, and P1 (y -> 0, z -> -c)."""
    n, rbar = len(designs), designs.rbar
    c = rbar * rng.uniform(-1.0, 1.0, n)
    t_end, after = 12.0, 8.0
    m = run_first_order(designs, {"c": c}, _y0(rng, designs, 0.5), t_end, after)
    end = designs.slack(t_end)
    ybar = designs.bound_at(tuning.ultimate_bound, designs.slack(after))
    y_end = np.array([float(g.gamma.inverse(min(e / g.kp, 0.5 * g.M1))) / g.L for g, e in
                      zip(designs.gains, end, strict=True)])
    ok_bar = m["y_late"] <= ybar * (1 + REL)
    ok_p1 = (m["y_end"] <= y_end + 1e-6) & (np.abs(m["z_end"] + c) <= end + 1e-6)
    return n, _violations(ok_bar, designs, "y_bar (16)") + _violations(ok_p1, designs, "P1")


def prop1_slow(designs, rng):
    """Prop. 1, y_bar (16) and the z bound, for rho = c + a sin(w t + ph) + b sin(y),
    |c| + |a| + |b| = r_bar, w <= k (slow against the integral rate)."""
    n, rbar = len(designs), designs.rbar
    w = _split(rng, n, 3) * rbar[:, None]
    sign = rng.choice([-1.0, 1.0], size=(n, 2))
    k = np.array([g.k for g in designs.gains])
    pert = {"c": sign[:, 0] * w[:, 0], "a": sign[:, 1] * w[:, 1], "b": w[:, 2],
            "w": k * rng.uniform(0.0, 1.0, n), "ph": rng.uniform(0, 2 * np.pi, n)}
    after = 8.0
    m = run_first_order(designs, pert, _y0(rng, designs, 0.5), 12.0, after)
    slack = designs.slack(after)
    ybar = designs.bound_at(tuning.ultimate_bound, slack)
    zb = designs.bound_at(tuning.z_bound, slack)
    ok = (m["y_late"] <= ybar * (1 + REL)) & (m["z_late"] <= zb * (1 + REL))
    return n, _violations(ok, designs, "y_bar (16) / z bound, slow rho")


def prop1_switching(designs, rng):
    """Prop. 1 for ANY bounded rho (fast switching included): |y| <= guaranteed_bound and
    |z| <= z_bound, eventually. rho = s*tanh(sharp*sin(ws*t)) + a*sin(w*t + ph) + c with
    |s| + |a| + |c| = r_bar, sharp in [1, 20], ws in [0.2, 2], w in [0, 5]: switches far
    faster than the integral rate k (the README's 1.65*y_bar case is sharp = 20, ws = 0.3)."""
    n, rbar = len(designs), designs.rbar
    w = _split(rng, n, 3) * rbar[:, None]
    sign = rng.choice([-1.0, 1.0], size=(n, 3))
    pert = {"s": sign[:, 0] * w[:, 0], "sharp": _per_chunk(rng, n, 1.0, 20.0),
            "ws": _per_chunk(rng, n, 0.2, 2.0), "a": sign[:, 1] * w[:, 1],
            "w": rng.uniform(0.0, 5.0, n), "ph": rng.uniform(0, 2 * np.pi, n),
            "c": sign[:, 2] * w[:, 2]}
    after = 8.0
    m = run_first_order(designs, pert, _y0(rng, designs, 0.5), 12.0, after)
    slack = designs.slack(after)
    yg = designs.bound_at(tuning.guaranteed_bound, slack)
    zb = designs.bound_at(tuning.z_bound, slack)
    ok = (m["y_late"] <= yg * (1 + REL)) & (m["z_late"] <= zb * (1 + REL))
    # the README's finding, at scale: y_bar alone is not guaranteed for this class
    designs.values["above_ybar"] = int(np.sum(m["y_late"] > designs.bound(tuning.ultimate_bound)))
    return n, _violations(ok, designs, "guaranteed_bound / z bound, switching rho")


def rho_u(y):
    """rho_u of (18)-(19): >= 1, unbounded (the plant's rho grows like y^2), smooth (a
    sqrt(|y|) term, not differentiable where y settles, would only slow the solver)."""
    return 1.0 + y**2


def prop2_ultimate(designs, rng):
    """Prop. 2: |rho| <= r_bar*rho_u(y) with controller (19): y_bar (16) and the z bound for
    rho = rho_u(y)*(c + a sin(w t + ph)), |c| + |a| = r_bar, w <= k."""
    n, rbar = len(designs), designs.rbar
    w = _split(rng, n, 2) * rbar[:, None]
    sign = rng.choice([-1.0, 1.0], size=(n, 2))
    k = np.array([g.k for g in designs.gains])
    pert = {"c": sign[:, 0] * w[:, 0], "a": sign[:, 1] * w[:, 1],
            "w": k * rng.uniform(0.0, 1.0, n), "ph": rng.uniform(0, 2 * np.pi, n)}
    after = 8.0
    m = run_first_order(designs, pert, _y0(rng, designs, 3.0), 12.0, after,
                        rho_u=rho_u, scale_rho=True)
    slack = designs.slack(after)
    ybar = designs.bound_at(tuning.ultimate_bound, slack)
    zb = designs.bound_at(tuning.z_bound, slack)
    ok = (m["y_late"] <= ybar * (1 + REL)) & (m["z_late"] <= zb * (1 + REL))
    return n, _violations(ok, designs, "Prop. 2 y_bar / z bound")


def prop2_bounded(designs, rng):
    """Prop. 2 from far away: |y0| up to 3 (rho up to 10 r_bar): never an escape, and
    |y(t)| <= max(|y0|, y_M) for all t, for rho = rho_u(y)*(c + a sin(w t + ph)),
    |c| + |a| = r_bar, w in [0, 5]."""
    n, rbar = len(designs), designs.rbar
    w = _split(rng, n, 2) * rbar[:, None]
    sign = rng.choice([-1.0, 1.0], size=(n, 2))
    pert = {"c": sign[:, 0] * w[:, 0], "a": sign[:, 1] * w[:, 1],
            "w": rng.uniform(0.0, 5.0, n), "ph": rng.uniform(0, 2 * np.pi, n)}
    y0 = rng.uniform(-3.0, 3.0, n)
    m = run_first_order(designs, pert, y0, 2.0, 1.0, rho_u=rho_u, scale_rho=True)
    y_m = np.array([tuning.coarse_bound(g) for g in designs.gains])
    ok = np.isfinite(m["y_sup"]) & (m["y_sup"] <= np.maximum(np.abs(y0), y_m) * (1 + REL))
    return n, _violations(ok, designs, "Prop. 2 |y| <= max(|y0|, y_M)")


def _vanishing(designs, rng, share):
    """rho_b(y) = m*|sin(q*y)| with m = share*r_bar and q drawn so that (17) holds, as
    ``rp.tuning.check_vanishing`` confirms per design (designs where it fails are redrawn
    with a smaller q)."""
    n = len(designs)
    m = share * designs.rbar
    q = np.empty(n)
    for j, g in enumerate(designs.gains):
        slope = g.kp * g.L * float(g.gamma.derivative(0.0))
        qj = rng.uniform(0.2, 0.5) * slope / m[j]
        for _ in range(20):
            rep = tuning.check_vanishing(g, lambda y, qj=qj, mj=m[j]: mj * np.abs(np.sin(qj * y)),
                                         2.0 * tuning.coarse_bound(g), rbar_b=m[j], npoints=401)
            if rep.ok:
                break
            qj /= 2
        assert rep.ok, f"(17) cannot be met for design {designs.design(j)}"
        q[j] = qj
    return m, q


def p2_vanishing(designs, rng):
    """P2 / (17): rho = m sin(q y) cos(wv t + phv) with (17) checked: y -> 0, z -> 0.

    Near y = 0 the perturbation changes the linear damping kp*L*gamma'(0) by at most
    m*q <= half of it, so the integral mode decays at least at k/2 (rate_factor 0.5)."""
    n = len(designs)
    m, q = _vanishing(designs, rng, rng.uniform(0.05, 1.0, n))
    pert = {"m": m, "q": q, "wv": rng.uniform(0.0, 5.0, n), "phv": rng.uniform(0, 2 * np.pi, n)}
    t_end = 16.0
    res = run_first_order(designs, pert, _y0(rng, designs, 0.5), t_end, 8.0)
    end = designs.slack(t_end, rate_factor=0.5)
    y_end = np.array([float(g.gamma.inverse(min(2 * e / g.kp, 0.5 * g.M1))) / g.L
                      for g, e in zip(designs.gains, end, strict=True)])
    ok = (res["y_end"] <= y_end + 1e-6) & (np.abs(res["z_end"]) <= end + 1e-6)
    return n, _violations(ok, designs, "P2: y, z -> 0")


def lemma1(designs, rng):
    """Lemma 1: rho = r0 + m sin(q y) cos(wv t + phv), |r0| + m <= r_bar, (17) for the
    vanishing part: y -> 0, z -> -r0; and the z bound of Sec. 2.1 (tuning.z_bound)."""
    n, rbar = len(designs), designs.rbar
    share = rng.uniform(0.05, 0.95, n)
    m, q = _vanishing(designs, rng, share)
    r0 = (1 - share) * rbar * rng.uniform(-1.0, 1.0, n)
    pert = {"c": r0, "m": m, "q": q, "wv": rng.uniform(0.0, 5.0, n),
            "phv": rng.uniform(0, 2 * np.pi, n)}
    t_end, after = 16.0, 8.0
    res = run_first_order(designs, pert, _y0(rng, designs, 0.5), t_end, after)
    end = designs.slack(t_end, rate_factor=0.5)
    y_end = np.array([float(g.gamma.inverse(min(2 * e / g.kp, 0.5 * g.M1))) / g.L
                      for g, e in zip(designs.gains, end, strict=True)])
    zb = designs.bound_at(tuning.z_bound, designs.slack(after, rate_factor=0.5))
    ok = ((res["y_end"] <= y_end + 1e-6) & (np.abs(res["z_end"] + r0) <= end + 1e-6)
          & (res["z_late"] <= zb * (1 + REL)))
    return n, _violations(ok, designs, "Lemma 1: y -> 0, z -> -r0, |z| <= z bound")


FIRST_ORDER = {
    "Prop. 1: y_bar (16) for constant rho, and P1 (y -> 0, z -> -r)": (prop1_constant, 101),
    "Prop. 1: y_bar (16) and z bound for slow rho": (prop1_slow, 102),
    "Prop. 1: guaranteed_bound and z bound for any bounded rho (fast switching)":
        (prop1_switching, 103),
    "Prop. 2: y_bar (16) and z bound with unbounded rho and (19)": (prop2_ultimate, 104),
    "Prop. 2: |y| <= max(|y0|, y_M), no escape, |y0| <= 3": (prop2_bounded, 105),
    "(17)/P2: vanishing rho, y -> 0 and z -> 0": (p2_vanishing, 106),
    "Lemma 1: constant + vanishing rho, y -> 0, z -> -r0, z bound": (lemma1, 107),
}


@pytest.mark.parametrize("name", list(FIRST_ORDER))
def test_first_order_claims_at_scale(name, request):
    """>= 1,000 random admissible designs per claim (340 per sigmoid), 0 violations."""
    prop, seed = FIRST_ORDER[name]
    draws = ((cd.draw_first_order(PER_ALPHA, seed * 10 + i, alpha),
              np.random.default_rng(seed * 100 + i)) for i, alpha in enumerate(ALPHAS))
    drawn = _check_at_scale(request, name, prop, draws)
    above = sum(designs.values.get("above_ybar", 0) for designs in drawn)
    if prop is prop1_switching:  # 26 of the 1,020 seeded designs, up to 1.29*y_bar
        assert above > 0, "no switching design left y_bar: the class is not fast enough"


@pytest.mark.parametrize("name", list(FIRST_ORDER))
@HYPO
@given(u=units, alpha=st.sampled_from(ALPHAS), seed=st.integers(0, 2**16))
def test_first_order_claims_shrink(name, u, alpha, seed):
    """The hypothesis layer: the same check on one design that hypothesis draws (and, on a
    failure, shrinks to a minimal unit vector, i.e. a minimal design)."""
    _check_one(cd.design_of(u, alpha), FIRST_ORDER[name][0], seed)


# -- Prop. 3: second-order plant (21), controller (23) ----------------------------------------
def prop3_sigma_bar(designs, rng):
    """Prop. 3: |sigma| <= sigma_bar = y_bar(g, r_bar = 1/b_low) of (16) and (27), eventually.

    rho = k_b*(t0 + t1 sin(w t + ph)) + k_a*(t2 sin(x1) + t3 x2), admissible under (22);
    w <= kd/(b*kp) (slow against the integral rate). In the time scale d tau = b*rho_l dt
    (>= dt by construction), (25) is Prop. 1's loop with k' = kd/(b*kp) >= 1 and the
    lumped p of (25), |p| <= 1/b <= r_bar; p -> const + sinusoid as x1 decays like
    exp(-lam*t) on the sliding surface, so the high-pass argument of
    robustpi.tuning.second_order applies, with the same transient slack as Prop. 1 plus
    k_a*|x|/(b*rho_l) <= k_a*0.5*exp(-lam*(t - TW)) for the decaying state terms."""
    n, rbar, v = len(designs), designs.rbar, designs.values
    th = rng.uniform(-1, 1, size=(n, 4))
    s0 = np.maximum(1.0, np.abs(th[:, 0]) + np.abs(th[:, 1]))
    s1 = np.maximum(1.0, np.abs(th[:, 2]) + np.abs(th[:, 3]))
    kprime = np.array([g.kd / (g.kp * b) for g, b in zip(designs.gains, v["b"], strict=True)])
    ka = rng.uniform(0.0, 1.0, n)
    samples = designs.samples() | {
        "plant.b": v["b"], "ctrl.lam": v["lam"], "ctrl.k_b": v["k_b"], "ctrl.k_a": ka,
        "plant.kb": v["k_b"], "plant.ka": ka, "plant.t0": th[:, 0] / s0,
        "plant.t1": th[:, 1] / s0, "plant.t2": th[:, 2] / s1, "plant.t3": th[:, 3] / s1,
        "plant.w": kprime * rng.uniform(0.0, 1.0, n), "plant.ph": rng.uniform(0, 2 * np.pi, n),
    }
    # initial sigma within initial_state_bound (reaching + unwinding by TW in tau >= t)
    lim = np.array([cd.initial_state_bound(g, r, 0.5)
                    for g, r in zip(designs.gains, rbar, strict=True)])
    x1 = rng.uniform(-0.5, 0.5, n)
    sigma0 = lim * rng.uniform(-1, 1, n)
    x0 = np.vstack([x1, sigma0 - v["lam"] * x1, np.zeros(n)])
    t_end, after = 12.0, 8.0
    t = np.linspace(0.0, t_end, int(round(t_end / GRID)) + 1)

    def metrics(resp):
        sig = v_lam_chunk(resp) * resp.signal("x1") + resp.signal("x2")
        return {"s_late": np.abs(sig[:, resp.time >= after]).max(axis=1)}

    def v_lam_chunk(resp):
        return resp.samples["ctrl.lam"][:, None]

    resp = rp.simulate(cd.second_order_loop(designs.alpha), t, samples=samples,
                       initial_state=x0, keep="metrics", metrics=metrics,
                       progress=False, **SOLVER)
    decay = np.exp(-kprime * (after - cd.TW))
    slack = np.array([(g.M2 + 2 * r) for g, r in zip(designs.gains, rbar, strict=True)]) * decay
    slack += ka * 0.5 * np.exp(-v["lam"] * (after - cd.TW))
    sbar = designs.bound_at(tuning.ultimate_bound, slack)
    ok = resp.metrics["s_late"] <= sbar * (1 + REL)
    return n, _violations(ok, designs, "Prop. 3: |sigma| <= sigma_bar")


def test_prop3_at_scale(request):
    """Prop. 3 on 1,020 random admissible second-order designs, 0 violations."""
    draws = ((cd.draw_second_order(PER_ALPHA, 301 + i, alpha), np.random.default_rng(3100 + i))
             for i, alpha in enumerate(ALPHAS))
    name = "Prop. 3: sigma_bar of (16)/(27), second-order plant (21) with (23)"
    _check_at_scale(request, name, prop3_sigma_bar, draws)


@HYPO
@given(u=st.lists(st.floats(0.0, 1.0), min_size=cd.SECOND_UNITS, max_size=cd.SECOND_UNITS),
       alpha=st.sampled_from(ALPHAS), seed=st.integers(0, 2**16))
def test_prop3_shrink(u, alpha, seed):
    """Hypothesis layer of Prop. 3: one design, shrunk to a minimal one on failure."""
    _check_one(cd.second_design_of(u, alpha), prop3_sigma_bar, seed)


# -- Prop. 4: fourth-order cascade (30), controller (32), Lyapunov tuning (35)-(36) -----------
def prop4_cascade(designs, rng):
    """Prop. 4: |sigma| <= sigma_bar (16) and ||q|| <= reduced_ultimate_bound, eventually.

    The plant's default f = kappa*(0.6 sin x1 + 0.8 sin x3) (|f| <= kappa*||x||), d1 =
    d1_bar*sin(w1 t), d2 = d2_bar*(0.6 + 0.4 cos(w2 t)) with w2 <= k*rho0 (slow against the
    integral rate in the time scale rho_l >= rho0 >= 1). sigma is checked with Prop. 1's
    transient slack at rate k; q with the bound of Note 1 built on the guaranteed sigma
    bound (``rp.tuning.reduced_ultimate_bound(lams, kappa, d1_bar, sigma_g)``), which
    holds for every admissible d2."""
    n, rbar, v = len(designs), designs.rbar, designs.values
    k = np.array([g.k for g in designs.gains])
    lams = v["lams"]
    samples = designs.samples() | {
        "ctrl.lam1": lams[:, 0], "ctrl.lam2": lams[:, 1], "ctrl.lam3": lams[:, 2],
        "ctrl.rho0": v["rho0"], "ctrl.rho1": v["rho1"], "plant.kappa": v["kappa"],
        "plant.d1_amp": v["d1_bar"], "plant.d1_omega": rng.uniform(0.1, 2.0, n),
        "plant.d2_amp": v["d2_bar"], "plant.d2_omega": k * v["rho0"] * v["w2"],
    }
    q0 = rng.uniform(-0.3, 0.3, size=(3, n))
    lim = np.array([cd.initial_state_bound(g, r, 0.5)
                    for g, r in zip(designs.gains, rbar, strict=True)])
    sigma0 = lim * rng.uniform(-1, 1, n)
    x4 = sigma0 - np.sum(lams.T * q0, axis=0)
    x0 = np.vstack([q0, x4, np.zeros(n)])
    t_end, after, after_q = 16.0, 8.0, 12.0
    t = np.linspace(0.0, t_end, int(round(t_end / GRID)) + 1)

    def metrics(resp):
        s = resp.samples
        x = [resp.signal(f"x{i}") for i in (1, 2, 3, 4)]
        sig = x[3] + s["ctrl.lam1"][:, None] * x[0] + s["ctrl.lam2"][:, None] * x[1] \
            + s["ctrl.lam3"][:, None] * x[2]
        q = np.sqrt(x[0] ** 2 + x[1] ** 2 + x[2] ** 2)
        return {"s_late": np.abs(sig[:, resp.time >= after]).max(axis=1),
                "q_late": q[:, resp.time >= after_q].max(axis=1)}

    resp = rp.simulate(cd.cascade_loop(designs.alpha), t, samples=samples, initial_state=x0,
                       keep="metrics", metrics=metrics, progress=False, **SOLVER)
    slack = designs.slack(after)
    sbar = designs.bound_at(tuning.ultimate_bound, slack)
    sg = designs.bound_at(tuning.guaranteed_bound, slack)
    qbar = np.array([tuning.reduced_ultimate_bound(lams[j], v["kappa"][j], v["d1_bar"][j],
                                                   sg[j]) for j in range(n)])
    ok = (resp.metrics["s_late"] <= sbar * (1 + REL)) & (resp.metrics["q_late"] <= qbar)
    return n, _violations(ok, designs, "Prop. 4: |sigma| <= sigma_bar, ||q|| <= q bound")


def test_prop4_at_scale(request):
    """Prop. 4 on 1,020 random admissible cascade designs (random Hurwitz lams certified
    by lyapunov_check, kappa, d1, d2, gains), 0 violations."""
    draws = ((cd.draw_cascade(PER_ALPHA, 401 + i, alpha), np.random.default_rng(4100 + i))
             for i, alpha in enumerate(ALPHAS))
    name = "Prop. 4: sigma_bar and the q bound, cascade (30) with (32), lyapunov_check"
    _check_at_scale(request, name, prop4_cascade, draws)


@HYPO
@given(u=st.lists(st.floats(0.0, 1.0), min_size=cd.CASCADE_UNITS, max_size=cd.CASCADE_UNITS),
       alpha=st.sampled_from(ALPHAS), seed=st.integers(0, 2**16))
def test_prop4_shrink(u, alpha, seed):
    """Hypothesis layer of Prop. 4: one design, shrunk to a minimal one on failure."""
    _check_one(cd.cascade_design_of(u, alpha), prop4_cascade, seed)


# -- the chain of any order (issue 13): plants.chain, chain_pi, tuning.design_chain ---------
PER_ORDER = 143
"""Chain designs per order: 7 orders (n = 2..8) x 143 = 1,001."""

THETA = 0.5
"""The theta of Note 1's bound (robustpi.tuning.reduced_ultimate_bound) used for the
finite-time envelope of ||q||."""


def q_envelope(lams, kappa, d_bar, sigma_band, q_start, dt):
    """The Lyapunov envelope of ||q(t)||, t = t0 + dt, once |sigma| <= sigma_band from t0 on.

    With V = q^T P q, P of (36) for Q = I, and ||B|| <= c0 + c1 ||q||
    (``tuning.perturbation_bounds``), a = 1 - 2 lambda_max(P) c1 > 0 ((35')): for
    ||q|| >= mu = 2 lambda_max(P) c0/(theta a), dV/dt <= -(1 - theta) a ||q||^2 <=
    -(1 - theta) a V/lambda_max(P). So V(t) <= max(V(t0) e^{-r dt}, lambda_max(P) mu^2) with
    r = (1 - theta) a/lambda_max(P), and, from lambda_min(P) ||q||^2 <= V <= lambda_max(P)
    ||q||^2::

        ||q(t)|| <= sqrt(lambda_max/lambda_min) * max(||q(t0)|| e^{-r dt/2}, mu),

    whose limit is ``tuning.reduced_ultimate_bound(..., theta=THETA)`` (checked)."""
    P = tuning.solve_lyapunov(lams)
    ev = np.linalg.eigvalsh(P)
    c0, c1 = tuning.perturbation_bounds(lams, kappa, d_bar, sigma_band)
    a = 1.0 - 2.0 * ev[-1] * c1
    assert a > 0, "(35') fails: the design is not admissible"
    mu = 2.0 * ev[-1] * c0 / (THETA * a)
    rate = (1.0 - THETA) * a / ev[-1]
    cond = np.sqrt(ev[-1] / ev[0])
    limit = cond * mu
    assert limit == pytest.approx(tuning.reduced_ultimate_bound(lams, kappa, d_bar, sigma_band,
                                                                theta=THETA), rel=1e-9)
    return cond * np.maximum(q_start * np.exp(-0.5 * rate * dt), mu), limit


def prop_chain(designs, rng):
    """The chain of order n: |sigma| <= guaranteed bound and ||q|| within its Lyapunov
    envelope (Note 1 for order n), after the reaching time.

    Random admissible perturbations at every level: f_i = kf_i (ca_i sin x_i + cb_i sin
    x_(i+1)), |kf_i| <= kappa_i, ca_i^2 + cb_i^2 <= 1, so |f_i| <= kappa_i ||x||; d_i = dc_i
    + da_i sin(wd_i t + ph_i), |dc_i| + |da_i| = d_bar_i, wd_i in [0.1, 2] (not slow: only
    the guaranteed sigma bound is claimed); b uniform in [b_low, b_high]. The gain rho_l of
    ``chain_rho`` makes |p| <= r_bar for all of them, so in the time scale b*rho_l dt (>= dt)
    the loop is Prop. 1's with any bounded perturbation: |sigma| <= ``guaranteed_bound`` at
    r_bar + the transient slack at rate k from t = 8 s. From there, ||q|| stays within
    :func:`q_envelope` (started at ||q(8)||) and within the q bound that design_chain
    reports, ``reduced_ultimate_bound`` with theta = 1 (both checked on a 0.1 s grid to
    t = 16 s)."""
    n, N, v = designs.values["order"], len(designs), designs.values
    m = n - 1
    lams, kappa, d_bar = v["lams"], v["kappa"], v["d_bar"]
    b = v["b_low"] + (v["b_high"] - v["b_low"]) * rng.uniform(size=N)
    samples = designs.samples() | {f"ctrl.lam{i + 1}": lams[:, i] for i in range(m)} | {
        "ctrl.rho0": v["rho0"], "ctrl.rho1": v["rho1"], "plant.b": b}
    for i in range(1, n + 1):
        r, th = rng.uniform(0.5, 1.0, N), rng.uniform(0, 2 * np.pi, N)
        w = rng.uniform(size=N)
        sign = rng.choice([-1.0, 1.0], size=(N, 3))
        samples |= {
            f"plant.kf{i}": sign[:, 0] * kappa[:, i - 1] * rng.uniform(0.5, 1.0, N),
            f"plant.ca{i}": r * np.cos(th), f"plant.cb{i}": r * np.sin(th),
            f"plant.dc{i}": sign[:, 1] * w * d_bar[:, i - 1],
            f"plant.da{i}": sign[:, 2] * (1 - w) * d_bar[:, i - 1],
            f"plant.wd{i}": rng.uniform(0.1, 2.0, N), f"plant.ph{i}": rng.uniform(0, 2 * np.pi, N),
        }
    q0 = rng.uniform(-0.3, 0.3, size=(m, N))
    lim = np.array([cd.initial_state_bound(g, r, 0.5)
                    for g, r in zip(designs.gains, designs.rbar, strict=True)])
    sigma0 = lim * rng.uniform(-1, 1, N)
    x0 = np.vstack([q0, sigma0 - np.sum(lams.T * q0, axis=0), np.zeros(N)])
    t_end, after = 16.0, 8.0
    t = np.linspace(0.0, t_end, int(round(t_end / GRID)) + 1)
    coarse = np.flatnonzero((t >= after) & (np.arange(t.size) % 10 == 0))

    def metrics(resp):
        x = np.stack([resp.signal(f"x{i}") for i in range(1, n + 1)])
        lam = np.stack([resp.samples[f"ctrl.lam{i + 1}"] for i in range(m)])
        sig = x[n - 1] + np.einsum("ik,ikt->kt", lam, x[:m])
        q = np.sqrt(np.sum(x[:m] ** 2, axis=0))
        out = {"s_late": np.abs(sig[:, resp.time >= after]).max(axis=1)}
        return out | {f"q{c}": q[:, k] for c, k in enumerate(coarse)}  # metrics are (N,)

    resp = rp.simulate(cd.chain_loop(n, designs.alpha), t, samples=samples, initial_state=x0,
                                keep="metrics", metrics=metrics, progress=False, **SOLVER)
    slack = designs.slack(after)
    rows = zip(designs.gains, designs.rbar, slack, v["b_low"], strict=True)
    sg = np.array([tuning.guaranteed_bound(g, b_low=bl, lumped=r + s) for g, r, s, bl in rows])
    ok_s = resp.metrics["s_late"] <= sg * (1 + REL)
    ok_q = np.empty(N, dtype=bool)
    ratio = np.empty(N)
    for j in range(N):
        assert tuning.lyapunov_check(lams[j], kappa[j, :m]).ok
        q = np.array([resp.metrics[f"q{c}"][j] for c in range(coarse.size)])
        env, _ = q_envelope(lams[j], kappa[j, :m], d_bar[j, :m], sg[j], q[0], t[coarse] - after)
        q_bar = tuning.reduced_ultimate_bound(lams[j], kappa[j, :m], d_bar[j, :m], sg[j])
        ok_q[j] = bool(np.all(q <= env * (1 + REL)) and q.max() <= q_bar * (1 + REL))
        ratio[j] = q.max() / q_bar
    designs.values["q_ratio"] = ratio
    designs.values["s_ratio"] = resp.metrics["s_late"] / sg
    return N, (_violations(ok_s, designs, f"chain n = {n}: |sigma| <= guaranteed bound")
               + _violations(ok_q, designs, f"chain n = {n}: ||q|| <= Lyapunov envelope and "
                             "q bound"))


def test_chain_at_scale(request):
    """The chain of any order on 1,001 random admissible designs (n = 2..8, 143 each: random
    Hurwitz lams from random poles, (35') certified kappa at up to two mismatched levels,
    mismatched and matched d, uncertain b, gains satisfying (14)), 0 violations."""
    draws = ((cd.draw_chain(PER_ORDER, 500 + n, n, ALPHAS[n % 3]), np.random.default_rng(5100 + n))
             for n in cd.CHAIN_ORDERS)
    name = "Chain of any order (n = 2..8): guaranteed sigma bound and the q bound of Note 1"
    drawn = _check_at_scale(request, name, prop_chain, draws)
    s_worst = max(0.0, *(float(designs.values["s_ratio"].max()) for designs in drawn))
    q_worst = max(0.0, *(float(designs.values["q_ratio"].max()) for designs in drawn))
    # not vacuous: sigma and q use a good part of their bounds on some designs (measured:
    # 0.20 of the guaranteed sigma bound, 0.83 of the q bound, both at n = 2..8)
    assert s_worst > 0.1, f"max |sigma|/bound = {s_worst:.3g}: the class is too gentle"
    assert q_worst > 0.1, f"max ||q||/q bound = {q_worst:.3g}: the class is too gentle"
    request.node.user_properties.append(("chain_worst_ratios", (s_worst, q_worst)))


@HYPO
@given(u=st.lists(st.floats(0.0, 1.0), min_size=cd.CHAIN_UNITS, max_size=cd.CHAIN_UNITS),
       alpha=st.sampled_from(ALPHAS), seed=st.integers(0, 2**16))
def test_chain_shrink(u, alpha, seed):
    """Hypothesis layer of the chain: one design of any order 2..8 (from the unit vector),
    shrunk to a minimal one on failure."""
    _check_one(cd.chain_design_of(u, alpha), prop_chain, seed)
