"""Lyapunov tuning of Sec. 3.2: A_lam (34), (36), (35), design_lambdas, the q bound."""

import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp

tn = rp.tuning

positive = st.floats(0.05, 20.0)


@st.composite
def hurwitz_lams(draw):
    """(lam1, lam2, lam3) from poles: a real pole and a pair (complex or real)."""
    a = draw(st.floats(0.1, 5.0))
    zeta = draw(st.floats(0.1, 3.0))
    w = draw(st.floats(0.1, 5.0))
    return np.array([a * w * w, w * w + 2 * zeta * w * a, a + 2 * zeta * w])


@st.composite
def spd(draw):
    """A random symmetric positive definite 3x3 matrix, condition number <= 1e3."""
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    u, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    eig = 10.0 ** rng.uniform(-1.5, 1.5, 3)
    return u @ np.diag(eig) @ u.T


def kron_lyapunov(A, Q):
    """Independent solution of P A + A^T P = -Q by vectorisation (column-major vec)."""
    n = A.shape[0]
    eye = np.eye(n)
    # vec(P A) = (A^T kron I) vec(P), vec(A^T P) = (I kron A^T) vec(P)
    M = np.kron(A.T, eye) + np.kron(eye, A.T)
    p = np.linalg.solve(M, -Q.reshape(-1, order="F"))
    return p.reshape(n, n, order="F")


@settings(max_examples=30, deadline=None)
@given(st.tuples(positive, positive, positive))
def test_companion_eigenvalues_are_polynomial_roots(lams):
    lam1, lam2, lam3 = lams
    eig = np.sort_complex(np.linalg.eigvals(tn.companion(lams)))
    roots = np.sort_complex(np.roots([1.0, lam3, lam2, lam1]))
    np.testing.assert_allclose(eig, roots, rtol=1e-6, atol=1e-8)
    # and each eigenvalue is a root of s^3 + lam3 s^2 + lam2 s + lam1
    res = eig**3 + lam3 * eig**2 + lam2 * eig + lam1
    assert np.all(np.abs(res) <= 1e-8 * (1 + np.abs(eig) ** 3 + lam3 * np.abs(eig) ** 2 + lam1))


@settings(max_examples=25, deadline=None)
@given(hurwitz_lams(), st.one_of(st.none(), spd()))
def test_P_solves_36_and_matches_kronecker(lams, Q):
    q = np.eye(3) if Q is None else Q
    P = tn.solve_lyapunov(lams, Q)
    A = tn.companion(lams)
    residual = np.linalg.norm(P @ A + A.T @ P + q) / np.linalg.norm(q)
    assert residual < 1e-10
    np.testing.assert_allclose(P, P.T, rtol=0, atol=0)
    assert np.linalg.eigvalsh(P)[0] > 0
    P_kron = kron_lyapunov(A, q)
    np.testing.assert_allclose(P, P_kron, rtol=1e-7, atol=1e-9 * np.abs(P_kron).max())
    rep = tn.lyapunov_check(lams, 0.0, Q)
    assert rep["residual (36)"] < 1e-10
    np.testing.assert_allclose(rep["eig(P)"], np.linalg.eigvalsh(P_kron), rtol=1e-7)


@settings(max_examples=25, deadline=None)
@given(hurwitz_lams(), st.one_of(st.none(), spd()), st.floats(0.0, 0.05))
def test_kappa_max_matches_independent_computation(lams, Q, kappa):
    q = np.eye(3) if Q is None else Q
    P = kron_lyapunov(tn.companion(lams), q)
    ratio = np.linalg.eigvalsh(q)[0] / (2 * np.linalg.eigvalsh(P)[-1])
    expected = ratio / (1 + max(lams))
    rep = tn.lyapunov_check(lams, kappa, Q)
    assert rep["kappa_max"] == pytest.approx(expected, rel=1e-7)
    assert rep["kappa_max (35')"] == pytest.approx(ratio / np.sqrt(1 + lams @ lams), rel=1e-7)
    assert rep.checks[0].ok == (kappa <= expected)
    assert rep.ok == (kappa <= expected and kappa * np.sqrt(1 + lams @ lams) < ratio)
    assert rep["margin"] == pytest.approx(
        min(expected, ratio / np.sqrt(1 + lams @ lams)) - kappa, rel=1e-6, abs=1e-12
    )


def test_report_renders():
    rep = tn.lyapunov_check([1.0, 3.0, 3.0], 0.01)
    text, page = str(rep), rep._repr_html_()
    assert "(35)" in text and "kappa_max" in text and "PASS" in text
    assert "<table>" in page and "(35)" in page
    # lam = (1, 3, 3): printed (35) passes at kappa = 0.024, the derived (35') does not
    rep = tn.lyapunov_check([1.0, 3.0, 3.0], 0.024)
    assert rep.checks[0].ok and not rep.checks[1].ok and not rep.ok


@pytest.mark.parametrize("kappa", [0.0, 0.005, 0.02, 0.03])
def test_design_lambdas_passes_35(kappa):
    lams = tn.design_lambdas(kappa)
    rep = tn.lyapunov_check(lams, kappa)
    assert rep.ok, str(rep)
    assert rep["margin"] > 0
    assert np.all(np.real(np.linalg.eigvals(tn.companion(lams))) < 0)


def test_design_lambdas_reaches_the_supremum_and_respects_lam_max():
    best = tn.lyapunov_check(tn.design_lambdas(0.0), 0.0)
    certified = min(best["kappa_max"], best["kappa_max (35')"])
    assert 0.032 < certified < 0.034
    # no point of a dense grid of pole locations certifies more
    grid = np.exp(np.linspace(np.log(0.1), np.log(4.0), 18))
    for a in grid:
        for zeta in (0.2, 0.35, 0.45, 0.6, 0.8, 1.0, 1.5):
            for w in grid:
                lams = np.array([a * w * w, w * w + 2 * zeta * w * a, a + 2 * zeta * w])
                rep = tn.lyapunov_check(lams, 0.0)
                assert min(rep["kappa_max"], rep["kappa_max (35')"]) <= certified * (1 + 1e-6)
    capped = tn.design_lambdas(0.01, lam_max=1.0, n_starts=3)
    assert capped.max() <= 1.0 and tn.lyapunov_check(capped, 0.01).ok
    with pytest.raises(ValueError, match="cannot be met"):
        tn.design_lambdas(0.04)
    with pytest.raises(ValueError, match="cannot be met"):
        tn.design_lambdas(0.02, lam_max=0.1, n_starts=3)


@settings(max_examples=20, deadline=None)
@given(hurwitz_lams(), spd())
def test_identity_Q_maximises_the_ratio(lams, Q):
    ratio = tn.lyapunov_check(lams, 0.0, Q)["lambda_min(Q)/(2 lambda_max(P))"]
    ratio_I = tn.lyapunov_check(lams, 0.0)["lambda_min(Q)/(2 lambda_max(P))"]
    assert ratio <= ratio_I * (1 + 1e-9)


@functools.lru_cache(maxsize=1)
def _best_lams():
    return tn.design_lambdas(0.0)


@settings(max_examples=20, deadline=None)
@given(st.floats(0.0, 1.0), st.integers(0, 2**31 - 1))
def test_35_makes_every_linear_f_stable(frac, seed):
    """f = kappa w.x, ||w|| = 1, kappa <= certified kappa_max: q-dynamics Hurwitz."""
    lams = _best_lams()
    rep = tn.lyapunov_check(lams, 0.0)
    kappa = frac * min(rep["kappa_max"], rep["kappa_max (35')"])
    w = np.random.default_rng(seed).normal(size=4)
    w /= np.linalg.norm(w)
    # x = (q, -lam.q) when sigma = 0
    embed = np.vstack([np.eye(3), -lams])
    A = tn.companion(lams) + kappa * np.outer([0.0, 1.0, 0.0], w @ embed)
    assert np.max(np.real(np.linalg.eigvals(A))) < 0


def test_routh_hurwitz_errors_name_the_condition():
    with pytest.raises(ValueError, match=r"lam1 > 0 fails .*by 1"):
        tn.lyapunov_check([-1.0, 2.0, 3.0], 0.01)
    with pytest.raises(ValueError, match=r"lam2 > 0"):
        tn.solve_lyapunov([1.0, 0.0, 3.0])
    with pytest.raises(ValueError, match=r"lam3\*lam2 > lam1 fails by 0\.5"):
        tn.lyapunov_check([2.5, 1.0, 2.0], 0.01)
    with pytest.raises(ValueError, match="lams"):
        tn.companion([[1.0, 2.0]])  # companion takes any length (issue 13), not a 2-d array
    with pytest.raises(ValueError, match="lams"):
        tn.lyapunov_check([1.0, np.nan, 2.0], 0.01)
    with pytest.raises(ValueError, match="kappa"):
        tn.lyapunov_check([1.0, 3.0, 3.0], -0.1)
    with pytest.raises(ValueError, match="Q"):
        tn.lyapunov_check([1.0, 3.0, 3.0], 0.01, Q=np.diag([1.0, -1.0, 1.0]))
    with pytest.raises(ValueError, match="Q"):
        tn.lyapunov_check([1.0, 3.0, 3.0], 0.01, Q=np.triu(np.ones((3, 3))))
    with pytest.raises(ValueError, match="Q"):
        tn.lyapunov_check([1.0, 3.0, 3.0], 0.01, Q=np.eye(2))
    with pytest.raises(ValueError, match="kappa"):
        tn.design_lambdas(float("inf"))


@settings(max_examples=20, deadline=None)
@given(hurwitz_lams(), st.floats(0.0, 1.0), st.floats(0.0, 0.1), st.floats(0.0, 0.05))
def test_reduced_ultimate_bound_formula(lams, frac, d1_bar, sigma_bar):
    ratio = tn.lyapunov_check(lams, 0.0)["lambda_min(Q)/(2 lambda_max(P))"]
    growth = np.sqrt(1 + lams @ lams)
    kappa = 0.999 * frac * ratio / growth
    c0, c1 = tn.perturbation_bounds(lams, kappa, d1_bar, sigma_bar)
    assert c0 == pytest.approx(d1_bar + (1 + kappa) * sigma_bar)
    assert c1 == pytest.approx(kappa * growth)
    eig = np.linalg.eigvalsh(kron_lyapunov(tn.companion(lams), np.eye(3)))
    expected = 2 * eig[-1] * c0 * np.sqrt(eig[-1] / eig[0]) / (1 - 2 * eig[-1] * c1)
    b = tn.reduced_ultimate_bound(lams, kappa, d1_bar, sigma_bar)
    assert b == pytest.approx(expected, rel=1e-7, abs=1e-300)
    assert tn.reduced_ultimate_bound(lams, kappa, d1_bar, sigma_bar, theta=0.5) == pytest.approx(
        2 * b, rel=1e-12, abs=1e-300
    )


def test_reduced_ultimate_bound_refuses_large_kappa():
    lams = np.array([1.0, 3.0, 3.0])
    with pytest.raises(ValueError, match=r"c1 = kappa\*sqrt\(1\+\|lam\|\^2\).*fails by"):
        tn.reduced_ultimate_bound(lams, 0.05, 0.01, 0.001)
    with pytest.raises(ValueError, match="theta"):
        tn.reduced_ultimate_bound(lams, 0.01, 0.01, 0.001, theta=1.5)
    with pytest.raises(ValueError, match="d1_bar"):
        tn.reduced_ultimate_bound(lams, 0.01, -0.01, 0.001)


@settings(max_examples=20, deadline=None)
@given(hurwitz_lams(), st.floats(0.0, 0.05), st.floats(0.0, 0.2), st.floats(0.01, 1.0),
       st.sampled_from(["cancel", "printed"]), st.integers(0, 2**31 - 1))
def test_cascade_rho_dominates_the_lumped_perturbation(lams, kappa, d1_bar, d2_bar, form, seed):
    rho = tn.cascade_rho(lams, kappa, d1_bar, d2_bar, rbar=0.4, form=form)
    rng = np.random.default_rng(seed)
    x = rng.normal(scale=10.0 ** rng.uniform(-3, 2), size=(4, 500))
    norm = np.linalg.norm(x, axis=0)
    f = kappa * norm * rng.uniform(-1, 1, 500)  # any |f| <= kappa ||x||
    d1 = d1_bar * rng.uniform(-1, 1, 500)
    d2 = d2_bar * rng.uniform(-1, 1, 500)
    lumped = lams[1] * f + lams[1] * d1 + d2
    if form == "printed":
        lumped = lumped + lams[0] * x[1] + lams[1] * x[2] + lams[2] * x[3]
    assert np.all(np.abs(lumped) <= rho.rbar * rho(x) * (1 + 1e-12))
    assert rho(np.zeros(4)) == pytest.approx(rho.rho0)


def test_cascade_rho_bad_input():
    with pytest.raises(ValueError, match="rho0_min"):
        tn.cascade_rho([1.0, 3.0, 3.0], 0.01, 0.0, 0.0)
    assert tn.cascade_rho([1.0, 3.0, 3.0], 0.01, 0.0, 0.0, rho0_min=0.5).rho0 == 0.5
    with pytest.raises(ValueError, match="form"):
        tn.cascade_rho([1.0, 3.0, 3.0], 0.01, 0.1, 0.1, form="other")
    with pytest.raises(ValueError, match="rbar"):
        tn.cascade_rho([1.0, 3.0, 3.0], 0.01, 0.1, 0.1, rbar=0.0)


# -- any order (issue 13) --------------------------------------------------------

import control as ct  # noqa: E402
import scipy.linalg  # noqa: E402

from robustpi.hurwitz import is_hurwitz  # noqa: E402


@st.composite
def hurwitz_of_order(draw, m_min=2, m_max=8):
    """Hurwitz lams of order m in [m_min, m_max] from random poles (tn.lams_from_poles)."""
    m = draw(st.integers(m_min, m_max))
    v = [draw(st.floats(-1.5, 1.0)) for _ in range(m)]
    return tn.lams_from_poles(np.array(v), m)


def scipy_kappa_max(lams, Q=None):
    """(35) and (35') kappa_max with P from scipy's LU solve of the Kronecker form of (36)."""
    A = tn.companion(lams)
    m = A.shape[0]
    q = np.eye(m) if Q is None else Q
    eye = np.eye(m)
    M = np.kron(A.T, eye) + np.kron(eye, A.T)
    P = scipy.linalg.solve(M, -q.reshape(-1, order="F")).reshape(m, m, order="F")
    P = 0.5 * (P + P.T)
    ratio = scipy.linalg.eigvalsh(q)[0] / (2 * scipy.linalg.eigvalsh(P)[-1])
    return P, ratio / (1 + lams.max()), ratio / np.sqrt(1 + lams @ lams)


@settings(max_examples=40, deadline=None)
@given(hurwitz_of_order())
def test_any_order_P_solves_36_and_kappa_max_matches_scipy(lams):
    m = lams.size
    P = tn.solve_lyapunov(lams)
    A = tn.companion(lams)
    assert A.shape == (m, m)
    # characteristic polynomial s^m + lam_m s^(m-1) + ... + lam_1 (roots may be multiple)
    np.testing.assert_allclose(np.poly(A), np.r_[1.0, lams[::-1]], rtol=1e-8,
                               atol=1e-10 * (1 + np.abs(lams).max()))
    # P solves (36) to 1e-10, relative to the size of its terms (the backward error)
    scale = 2 * np.linalg.norm(A) * np.linalg.norm(P) + np.linalg.norm(np.eye(m))
    assert np.linalg.norm(P @ A + A.T @ P + np.eye(m)) / scale < 1e-10
    P_ref, k35, k35d = scipy_kappa_max(lams)
    rep = tn.lyapunov_check(lams, 0.0)
    assert rep["residual (36)"] < 1e-10 and rep["order n"] == m + 1
    assert rep["kappa_max"] == pytest.approx(k35, rel=1e-9)
    assert rep["kappa_max (35')"] == pytest.approx(k35d, rel=1e-9)
    np.testing.assert_allclose(P, P_ref, rtol=1e-8, atol=1e-10 * np.abs(P_ref).max())


def test_certified_kappa_by_order_and_design_optimality():
    """The supremum of (35)/(35') over lam (Q = I) falls by about 4.4 per order, and
    design_lambdas finds a local maximum (its speed is measured in benchmarks/tuning.py)."""
    sups = []
    rng = np.random.default_rng(7)
    for m in range(2, 9):
        lams = tn.design_lambdas(0.0, n=m + 1)
        rep = tn.lyapunov_check(lams, 0.0)
        best = min(rep["kappa_max"], rep["kappa_max (35')"])
        sups.append(best)
        # no nearby lam certifies more (a local maximum)
        for _ in range(20):
            other = lams * np.exp(rng.normal(0.0, 0.01, m))
            if is_hurwitz(other):
                r = tn.lyapunov_check(other, 0.0)
                assert min(r["kappa_max"], r["kappa_max (35')"]) <= best * (1 + 1e-9)
    ratios = np.array(sups[:-1]) / np.array(sups[1:])
    assert np.all(ratios > 3.5) and np.all(ratios < 5.5), ratios
    assert sups[1] == pytest.approx(0.0328, abs=1e-4)  # n = 4, Sec. 3.2
    # n = 2: lam/(1 + lam) has no maximiser; lam_max is the answer
    assert tn.design_lambdas(0.3, n=2, lam_max=2.0)[0] == 2.0
    with pytest.raises(ValueError, match="lam_max"):
        tn.design_lambdas(0.3, n=2)


@settings(max_examples=60, deadline=None)
@given(hurwitz_of_order(1, 8))
def test_printed_1_plus_lam_bar_step_holds_iff_small_norm(lams):
    """(1 + lam_bar) >= sqrt(1 + ||lam||^2) iff ||lam||^2 <= 2 lam_bar + lam_bar^2,
    which lam_bar <= 2/(n - 2) guarantees (n = m + 1 >= 3)."""
    m = lams.size
    lb = lams.max()
    step = 1 + lb >= np.sqrt(1 + lams @ lams)
    assert step == (lams @ lams <= 2 * lb + lb * lb + 1e-12 * (1 + lb * lb))
    if m == 1 or lb <= 2.0 / (m - 1):
        assert step
    rep = tn.lyapunov_check(lams, 0.0)
    assert (rep["kappa_max"] <= rep["kappa_max (35')"] * (1 + 1e-12)) == step or np.isclose(
        rep["kappa_max"], rep["kappa_max (35')"], rtol=1e-12)


def test_printed_step_fails_for_n3_example():
    lams = np.array([3.0, 3.0])  # lam_bar = 3 > 2: 4 < sqrt(19)
    rep = tn.lyapunov_check(lams, 0.0)
    assert rep["kappa_max"] > rep["kappa_max (35')"]


def _reduced_block(lams):
    """q' = A_lam q + c*kappa*||x||*phi(w.x/||x||) with x = (q, -lam.q): admissible f of the chain.

    Params (sampled): kappa, c1..cm (unit level weights), w1..w(m+1) (unit), s (shape: 0 is
    the linear f = kappa*c*(w.x), 1 is kappa*c*||x||*tanh(3 w.x/||x||)).
    """
    m = lams.size
    A = tn.companion(lams)
    keys = [f"c{i}" for i in range(m)] + [f"w{i}" for i in range(m + 1)] + ["kappa", "s"]

    def upd(t, q, u, p):
        q = np.asarray(q, dtype=float)
        x = np.concatenate([q, -(lams @ q)[None]], axis=0)
        norm = np.sqrt(np.sum(x * x, axis=0))
        wx = sum(p[f"w{i}"] * x[i] for i in range(m + 1))
        shape = (1 - p["s"]) * wx + p["s"] * norm * np.tanh(3 * wx / np.maximum(norm, 1e-300))
        f = p["kappa"] * shape
        return np.tensordot(A, q, axes=1) + np.stack([p[f"c{i}"] * f for i in range(m)])

    return ct.NonlinearIOSystem(upd, None, states=m, inputs=0, outputs=m,
                                params={k: 0.0 for k in keys}, name="reduced")


def _admissible_samples(m, N, rng):
    c = rng.normal(size=(m, N))
    c /= np.linalg.norm(c, axis=0)
    w = rng.normal(size=(m + 1, N))
    w /= np.linalg.norm(w, axis=0)
    out = {f"c{i}": c[i] for i in range(m)} | {f"w{i}": w[i] for i in range(m + 1)}
    out["s"] = (rng.uniform(size=N) < 0.5).astype(float)
    return out


@settings(max_examples=10, deadline=None)
@given(hurwitz_of_order(2, 8), st.integers(0, 2**31 - 1))
def test_certified_kappa_never_exceeds_the_simulated_one(lams, seed):
    """At kappa = kappa_cert every admissible f (here 32 random, at any mix of levels, linear
    or saturating) keeps V = q'Pq nonincreasing, hence ||q(t)|| <= sqrt(cond P)*||q(0)||, so
    the certified kappa is never above the largest kappa for which the simulated q stays
    bounded (all 32 f run at once through rp.simulate)."""
    m = lams.size
    rng = np.random.default_rng(seed)
    rep = tn.lyapunov_check(lams, 0.0)
    kappa_cert = rep["kappa_max (35')"]  # f at several levels: (35') only
    eig = rep["eig(P)"]
    slow = np.min(np.abs(np.real(np.linalg.eigvals(tn.companion(lams)))))
    T = min(6.0 / slow, 100.0)
    N = 32
    samples = _admissible_samples(m, N, rng)
    q0 = rng.normal(size=(m, N))
    q0 /= np.linalg.norm(q0, axis=0)
    t = np.linspace(0, T, 200)
    cap = np.sqrt(eig[-1] / eig[0]) * (1 + 1e-6)
    resp = rp.simulate(_reduced_block(lams), t,
                       samples=samples | {"kappa": np.full(N, kappa_cert)},
                       initial_state=q0, method="RK45", rtol=1e-8, atol=1e-11)
    qn = np.linalg.norm(np.asarray(resp.states), axis=0)
    assert np.all(qn <= cap), float(qn.max() / cap)
