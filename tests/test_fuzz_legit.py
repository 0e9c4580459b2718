"""Values the fuzz once called bad, that are legitimate design inputs (issue 12, item 6).

tests/fuzz_registry.py takes each of these out of its parameter's bad family, with the
reason; here each is checked to work and to give the right answer, against a closed form
computed independently or against the dynamics it describes:

* kappa = 0 (no mismatched nonlinearity) in lyapunov_check, design_lambdas,
  perturbation_bounds, reduced_ultimate_bound and cascade_rho;
* sigma_bar = 0 (an ideal sliding mode) in perturbation_bounds and reduced_ultimate_bound;
* C = 0 (no perturbation) in check_super_twisting and check_twisting;
* order = 0 (r alone) in reference.sinusoid, step and ramp;
* companion(lams) of a non-Hurwitz lams (the matrix that shows why it is not Hurwitz);
* mgl_2j <= 0 in plants.pendulum_dc_motor (no gravity load, or the inverted pendulum);
* high = inf in plants.StateGain (no upper bound, as high=None).

And the fixes of the fuzz's known failures whose right answer is not just "raises": the
boundary y_range = (0, Y) of check_vanishing, and Gamma.inverse on an extreme gamma.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp
from robustpi.paper import example1

tn = rp.tuning
LAMS = np.array([0.844, 1.910, 1.613])  # design_lambdas(0.02), Sec. 3.2


def _lyapunov(lams: np.ndarray) -> np.ndarray:
    """P of (36) with Q = I, by vectorisation (independent of the library's solver)."""
    a = np.zeros((lams.size, lams.size))
    a[:-1, 1:] = np.eye(lams.size - 1)
    a[-1] = -lams
    eye = np.eye(lams.size)
    m = np.kron(a.T, eye) + np.kron(eye, a.T)
    return np.linalg.solve(m, -eye.reshape(-1, order="F")).reshape(lams.size, lams.size,
                                                                     order="F")


@st.composite
def hurwitz3(draw):
    """(lam1, lam2, lam3) of (s + a)(s^2 + 2 zeta w s + w^2): Hurwitz by construction."""
    a, zeta, w = draw(st.floats(0.2, 4.0)), draw(st.floats(0.2, 2.0)), draw(st.floats(0.2, 4.0))
    return np.array([a * w * w, w * w + 2 * zeta * w * a, a + 2 * zeta * w])


# -- kappa = 0, sigma_bar = 0 ------------------------------------------------------------------
@settings(max_examples=15, deadline=None)
@given(hurwitz3())
def test_kappa_zero_passes_35_with_the_full_margin(lams):
    """kappa = 0: (35) and (35') hold, with margin min(kappa_max, kappa_max') of the closed form."""
    rep = tn.lyapunov_check(lams, 0.0)
    P = _lyapunov(lams)
    ratio = 1.0 / (2.0 * np.linalg.eigvalsh(P)[-1])
    kappa_max = ratio / (1.0 + lams.max())
    kappa_max_derived = ratio / np.sqrt(1.0 + lams @ lams)
    assert rep.ok
    assert rep["kappa_max"] == pytest.approx(kappa_max, rel=1e-9)
    assert rep["margin"] == pytest.approx(min(kappa_max, kappa_max_derived), rel=1e-9)
    # kappa_max does not depend on kappa: the same as for a small positive kappa
    assert rep["kappa_max"] == pytest.approx(tn.lyapunov_check(lams, 1e-4)["kappa_max"], rel=1e-12)


def test_design_lambdas_for_kappa_zero_is_the_kappa_free_optimum():
    """The search maximises kappa_cert(lam), which does not involve kappa: same lams."""
    np.testing.assert_allclose(tn.design_lambdas(0.0), tn.design_lambdas(0.02), rtol=1e-12)


@settings(max_examples=15, deadline=None)
@given(hurwitz3(), st.floats(0.0, 0.1), st.floats(0.0, 0.1), st.floats(0.0, 0.05))
def test_perturbation_bounds_with_zero_bounds(lams, kappa, d_bar, sigma_bar):
    """c0 = d_bar + (1 + kappa) sigma_bar, c1 = kappa sqrt(1 + |lam|^2), zeros included."""
    for k, s in ((0.0, sigma_bar), (kappa, 0.0), (0.0, 0.0)):
        c0, c1 = tn.perturbation_bounds(lams, k, d_bar, s)
        assert c0 == pytest.approx(d_bar + (1.0 + k) * s, rel=1e-12, abs=1e-300)
        assert c1 == pytest.approx(k * np.sqrt(1.0 + lams @ lams), rel=1e-12, abs=1e-300)


def _worst_linear_response(lams: np.ndarray, d_bar: float, rng: np.random.Generator) -> float:
    """max over directions c of sup_t c.q(t) for q' = A q + e2 d(t), |d| <= d_bar.

    For a unit c, the bang-bang d(t) = d_bar sign(c.e^{A s} e2) gives c.q =
    d_bar int_0^inf |c.e^{A s} e2| ds, which ||q|| can reach; the q bound must exceed it.
    """
    P = _lyapunov(lams)
    a = np.zeros((3, 3))
    a[:-1, 1:] = np.eye(2)
    a[-1] = -lams
    slow = np.min(-np.real(np.linalg.eigvals(a)))
    s = np.linspace(0.0, 40.0 / slow, 8001)
    step = scipy.linalg.expm(a * (s[1] - s[0]))
    imp = np.empty((s.size, 3))
    imp[0] = [0.0, 1.0, 0.0]  # B = (0, d1, 0) for (30): d1 enters at level 2
    for i in range(1, s.size):
        imp[i] = step @ imp[i - 1]
    dirs = rng.normal(size=(200, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    proj = np.abs(imp @ dirs.T)
    integral = np.sum(0.5 * (proj[1:] + proj[:-1]), axis=0) * (s[1] - s[0])
    assert np.all(np.isfinite(P))
    return d_bar * float(integral.max())


@pytest.mark.parametrize("lams", [LAMS, np.array([1.0, 3.0, 3.0]), np.array([6.0, 11.0, 6.0])])
def test_q_bound_for_kappa_and_sigma_bar_zero_holds_for_the_linear_chain(lams):
    """kappa = sigma_bar = 0: the closed form of the q bound, and it dominates the worst |q|."""
    d_bar = 0.02
    b = tn.reduced_ultimate_bound(lams, 0.0, d_bar, 0.0)
    eig = np.linalg.eigvalsh(_lyapunov(lams))
    # c0 = d_bar, c1 = 0, a = lambda_min(Q) = 1: b = 2 lambda_max(P) d_bar sqrt(cond(P))
    assert b == pytest.approx(2.0 * eig[-1] * d_bar * np.sqrt(eig[-1] / eig[0]), rel=1e-9)
    worst = _worst_linear_response(lams, d_bar, np.random.default_rng(0))
    assert 0.0 < worst <= b
    # continuity: kappa -> 0 and sigma_bar -> 0 give the zero case
    assert tn.reduced_ultimate_bound(lams, 1e-9, d_bar, 1e-12) == pytest.approx(b, rel=1e-6)


def test_cascade_rho_for_kappa_zero():
    """kappa = 0: rho1 is the cancellation residual only (0 for b = 1), rho0 as for any kappa."""
    d1, d2, rbar = 0.02, 0.5, 0.5
    rho = tn.cascade_rho(LAMS, 0.0, d1, d2, rbar=rbar)
    assert rho.rho1 == 0.0
    assert rho.rho0 == pytest.approx((d2 + LAMS[1] * d1) / rbar, rel=1e-12)
    printed = tn.cascade_rho(LAMS, 0.0, d1, d2, rbar=rbar, form="printed")
    assert printed.rho1 == pytest.approx(np.linalg.norm(LAMS) / rbar, rel=1e-12)


# -- C = 0 -------------------------------------------------------------------------------------
@settings(max_examples=25, deadline=None)
@given(st.floats(0.01, 50.0), st.floats(0.01, 50.0))
def test_super_twisting_without_perturbation_converges_for_any_gains(k1, k2):
    """C = 0: k2 > 0 and k1^2 >= 0 hold for every positive gain pair."""
    rep = rp.tuning.check_super_twisting(k1, k2, 0.0)
    assert rep.ok
    assert [c.rhs for c in rep.checks] == [0.0, 0.0]


@settings(max_examples=25, deadline=None)
@given(st.floats(0.01, 50.0), st.floats(0.01, 50.0), st.floats(0.1, 2.0), st.floats(1.0, 3.0))
def test_twisting_without_perturbation(r1, r2, km, ratio):
    """C = 0: the conditions are r1 > r2 and (r1 + r2) Km > (r1 - r2) KM, as printed."""
    KM = km * ratio
    rep = rp.tuning.check_twisting(r1, r2, 0.0, Km=km, KM=KM)
    expected = r1 > r2 and (r1 - r2) * km > 0 and (r1 + r2) * km > (r1 - r2) * KM
    assert rep.ok == expected


# -- order = 0, companion of any lams ---------------------------------------------------------
def test_sinusoid_of_order_zero_outputs_r_alone():
    ref = rp.reference.sinusoid(2.0, 0.5, phase=0.3, offset=1.0, order=0)
    assert ref.output_labels == ["r"]
    for t in (0.0, 1.7, 10.0):
        out = np.ravel(ref.output(t, [], []))
        assert out.tolist() == pytest.approx([1.0 + 2.0 * np.sin(0.5 * t + 0.3)], rel=1e-14)


@pytest.mark.parametrize("t", [0.0, 1.5, 1.75, 4.0])
def test_step_and_ramp_of_order_zero_output_r_alone(t):
    """order = 0 gives r only, equal to r of the order-2 block (smoothstep rise on [1, 2])."""
    for factory, first in ((rp.reference.step, 2.0), (rp.reference.ramp, 0.5)):
        alone = factory(first, t0=1.0, rise=1.0, offset=0.25, order=0)
        full = factory(first, t0=1.0, rise=1.0, offset=0.25, order=2)
        assert alone.output_labels == ["r"]
        assert float(np.ravel(alone.output(t, [], []))[0]) == float(full.output(t, [], [])[0])
    assert float(np.ravel(rp.reference.step(2.0, t0=1.0, offset=0.25, order=0)
                          .output(4.0, [], []))[0]) == pytest.approx(2.25)


@pytest.mark.parametrize("mgl_2j", [0.0, -1.0])
def test_pendulum_without_or_with_inverted_gravity_term(mgl_2j):
    """dx2 = inv_J u - mgl_2j sin x1 + rho(t): mgl_2j = 0 is the bare motor, < 0 inverted."""
    plant = rp.plants.pendulum_dc_motor(inv_J=0.8, mgl_2j=mgl_2j, rho=lambda t, p: 0.0 * t)
    x, u = np.array([0.5, 0.1]), np.array([2.0])
    dx = plant.dynamics(0.0, x, u)
    np.testing.assert_allclose(dx, [0.1, 0.8 * 2.0 - mgl_2j * np.sin(0.5)], rtol=1e-14)


def test_state_gain_with_infinite_upper_bound_is_the_unbounded_default():
    def fn(x, p):
        return 1.0 + 0.0 * x[0]

    explicit = rp.plants.StateGain(fn, low=0.5, high=np.inf)
    default = rp.plants.StateGain(fn, low=0.5)
    assert (explicit.low, explicit.high) == (default.low, default.high) == (0.5, np.inf)
    with pytest.raises(ValueError, match="high"):
        rp.plants.StateGain(fn, low=0.5, high="3")


@pytest.mark.parametrize("lams", [(-1.0, 3.0, 3.0), (0.0, 3.0, 3.0), (1.0, -2.0)])
def test_companion_of_a_non_hurwitz_polynomial(lams):
    """The matrix exists; its eigenvalues are the roots, and some has Re >= 0."""
    a = tn.companion(lams)
    coeffs = np.r_[1.0, np.asarray(lams)[::-1]]
    np.testing.assert_allclose(np.poly(a), coeffs, atol=1e-12)
    assert np.max(np.real(np.linalg.eigvals(a))) >= -1e-12
    with pytest.raises(ValueError, match="lams is not Hurwitz"):
        tn.hurwitz_check(lams)
    with pytest.raises(ValueError, match="lams is not Hurwitz"):
        tn.perturbation_bounds(lams, 0.0, 0.02, 0.0)


# -- the fixes whose answer is a value ---------------------------------------------------------
G1 = example1.GAINS


def test_check_vanishing_one_sided_range_is_the_symmetric_check_for_even_rho():
    """y_range = (0, Y) is the boundary case of "contains 0": for an even rho_b it gives the
    worst ratio of (-Y, Y); a range that misses 0 is refused, naming y_range."""
    def rho(y):
        return 2.5 * np.abs(np.sin(y))

    full = tn.check_vanishing(G1, rho, 1.0, npoints=2001)
    half = tn.check_vanishing(G1, rho, (0.0, 1.0), npoints=2001)
    assert half.checks[0].lhs == pytest.approx(full.checks[0].lhs, rel=1e-12)
    assert abs(half["worst y"]) == pytest.approx(abs(full["worst y"]), rel=1e-12)
    with pytest.raises(ValueError, match="y_range.*low <= 0 <= high"):
        tn.check_vanishing(G1, rho, (1.0, 2.0))


@pytest.mark.parametrize(
    ("alpha", "beta0", "beta1", "kappa"),
    [(rp.ALGEBRAIC, 1e-300, 1e300, 1.0), (rp.TANH, 1e-10, 1e10, 3.0), (rp.ARCTAN, 1e3, 1e-3, 2.0)],
)
def test_gamma_inverse_converges_on_extreme_gammas(alpha, beta0, beta1, kappa):
    """The issue's Gamma(ALGEBRAIC, 1e-300, 1e300, 1).inverse(0.5) gave gamma = 2e193."""
    g = rp.Gamma(alpha, beta0, beta1, kappa)
    v = np.array([1e-200, 1e-5, 0.5, 3.0])
    v = v[v < g.sup]
    s = g.inverse(v)
    np.testing.assert_allclose(g(s), v, rtol=1e-12)


def test_sat_refuses_a_nonpositive_level_and_keeps_elementwise_nan():
    with pytest.raises(ValueError, match="'M' must be positive"):
        rp.sat(1.0, -1.0)
    with pytest.raises(ValueError, match=r"'M'.*sample 1"):
        rp.sat(np.ones(2), np.array([1.0, 0.0]))
    out = rp.sat(np.array([np.nan, np.inf, -np.inf, 0.5]), 1.0)
    np.testing.assert_array_equal(out, [np.nan, 1.0, -1.0, 0.5])
