"""Design conditions (14), bounds (15)-(17) and design_first_order, through the public API."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import robustpi as rp
from robustpi import tuning
from robustpi.paper import example1

EX1 = example1.GAINS


def test_example1_conditions_hold_at_rbar_1_5_and_fail_at_2():
    ok = tuning.check_conditions(EX1, 1.5)
    assert ok.ok and bool(ok)
    bad = tuning.check_conditions(EX1, 2.0)
    assert not bad.ok
    (failed,) = bad.failed
    assert failed.name.startswith("(14b)")
    assert failed.margin == pytest.approx(-0.0325, abs=5e-4)  # paper note 5: about 0.03
    with pytest.raises(ValueError, match=r"\(14b\).*fails by 0.03"):
        bad.raise_if_failed()


def test_example1_bounds():
    assert tuning.coarse_bound(EX1) == pytest.approx(0.04722, abs=5e-6)
    assert tuning.ultimate_bound(EX1, 1.5) == pytest.approx(0.009666, abs=5e-7)
    with pytest.raises(ValueError, match=r"does not exist.*alpha_bar"):
        tuning.coarse_bound(EX1, method="paper")


def test_remark1_root_of_g():
    g = tuning.g_function(EX1, 1.5)
    ybar = tuning.ultimate_bound(EX1, 1.5)
    assert abs(g(ybar)) < 1e-12
    assert g(0.5 * ybar) < 0 < g(2 * ybar)
    ys = np.linspace(1e-6, 0.05, 5000)
    crossing = ys[np.argmax(g(ys) > 0)]  # Remark 1: detect the sign change on a plot
    assert crossing == pytest.approx(ybar, abs=1e-5)


def test_paper_coarse_bound_when_it_exists():
    L = 60.0
    g = rp.RobustPIGains(5, 1, L, 3, 2.78, rp.Gamma(rp.ARCTAN, L, 1 / L**2, 0.5))
    assert tuning.coarse_bound(g, "paper") == pytest.approx(np.tan(3 / np.sqrt(L)) / L)
    # gamma(s) >= alpha(s)*beta0^kappa: the exact bound is never larger
    assert tuning.coarse_bound(g, "exact") <= tuning.coarse_bound(g, "paper")


def test_z_bounds():
    derived = tuning.z_bound(EX1, 1.5, 1e-3)
    paper = tuning.z_bound(EX1, 1.5, 1e-3, method="paper")
    y_m = tuning.coarse_bound(EX1)
    assert derived == pytest.approx(1.5 + 2 * EX1.k * y_m + EX1.k * 1e-3)
    assert paper == pytest.approx(1.5 + EX1.k * y_m + 1e-3)


def test_report_renders_text_and_html():
    rep = tuning.check_conditions(EX1, 2.0)
    text = str(rep)
    assert "(14a)" in text and "FAIL" in text and "PASS" in text and "y_bar (16)" in text
    html = rep._repr_html_()
    assert html.count("<tr>") >= 3 and "fail" in html and "pass" in html


def test_check_vanishing_comment1():
    # Comment 1 (paper note 8): gamma = sqrt(1+y^2) arctan(y), L = 2, kp = 1, level 2
    g = rp.RobustPIGains(kp=1, kd=1, L=2, M1=2, M2=0.5, gamma=rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    for i in (1, 2, 3, 5):
        rep = tuning.check_vanishing(g, lambda y, i=i: np.abs(np.sin(y)) ** i, 50.0,
                                     rbar_b=1.0, delta=0.1)
        assert rep.ok, str(rep)
    # a perturbation that grows faster than the controller near 0 fails (17)
    rep = tuning.check_vanishing(g, lambda y: 3 * np.abs(y), (-1, 1))
    assert not rep.ok
    assert abs(rep["worst y"]) < 1e-3


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: tuning.check_conditions(EX1, np.nan), "rbar"),
        (lambda: tuning.check_conditions(EX1, -1.0), "rbar"),
        (lambda: tuning.check_conditions(EX1, 1.5, delta=0.0), "delta"),
        (lambda: tuning.check_conditions("gains", 1.5), "gains"),
        (lambda: tuning.ultimate_bound(EX1, 10.0), r"kp\*M1"),
        (lambda: tuning.ultimate_bound(EX1, np.inf), "rbar"),
        (lambda: tuning.coarse_bound(EX1, "other"), "method"),
        (lambda: tuning.check_vanishing(EX1, np.abs, (1.0, -1.0)), "y_range"),
        (lambda: tuning.design_first_order(1.5, 0.0), "ybar"),
        (lambda: tuning.design_first_order(-1.0, 0.01), "rbar"),
        (lambda: tuning.design_first_order(1.5, 0.01, k=np.nan), "'k'"),
        (lambda: tuning.design_first_order(1.5, 0.01, alpha=rp.TANH, beta1=0.0, kp=1.0),
         "infeasible"),
        (lambda: tuning.design_first_order(1.5, 0.01, alpha=rp.TANH, beta1=0.0), "infeasible"),
    ],
)
def test_bad_input_raises_clear_errors(call, match):
    with pytest.raises(ValueError, match=match):
        call()


@given(
    rbar=st.floats(0.1, 10),
    ybar=st.floats(1e-4, 0.2),
    k=st.floats(0.05, 2),
    margin=st.floats(0.01, 1),
    alpha=st.sampled_from([rp.ARCTAN, rp.TANH, rp.ALGEBRAIC]),
    kappa=st.floats(0.25, 1.5),
)
def test_design_first_order_meets_14_and_requested_bound(rbar, ybar, k, margin, alpha, kappa):
    try:
        g = tuning.design_first_order(rbar, ybar, alpha=alpha, kappa=kappa, k=k, margin=margin)
    except ValueError as err:
        # then no M1 meets (14) with this margin: check independently on a grid
        assert "infeasible" in str(err)
        gam = rp.Gamma(alpha, 1.0, 1.0, kappa)
        kp, delta = 2 * rbar, tuning.DEFAULT_DELTA
        L = gam.inverse(rbar / kp) / ybar
        m1 = np.geomspace(1e-3, 1e8, 4000)
        m2 = (1 + margin) * (rbar + 2 * k * gam.inverse(m1) / L + delta)
        assert np.all(kp * m1 < (1 + margin) * (m2 + rbar + delta))
        return
    rep = tuning.check_conditions(g, rbar)
    assert rep.ok
    assert min(c.margin / c.rhs for c in rep.checks) >= margin * (1 - 1e-6)
    assert tuning.ultimate_bound(g, rbar) == pytest.approx(ybar, rel=1e-9)
    assert g.k == pytest.approx(k)
    assert tuning.coarse_bound(g) > ybar


def test_design_reproduces_example1_L():
    g = tuning.design_first_order(1.5, 0.009666)
    assert (g.kp, g.kd) == (3.0, 1.0)
    assert g.L == pytest.approx(50.0, rel=1e-3)


def test_z_bound_needs_m2_above_rbar_and_guaranteed_bound_falls_back_to_m2():
    g = EX1.replace(M2=1.0)
    with pytest.raises(ValueError, match="M2 = 1 must exceed r_bar = 1.5"):
        tuning.z_bound(g, 1.5)
    # |S_M2[z]| <= M2 always, so the y bound still exists
    expected = g.gamma.inverse((1.0 + 1.5) / g.kp) / g.L
    assert tuning.guaranteed_bound(g, 1.5) == pytest.approx(expected)


def test_second_order_ratio_k_is_scaled_by_b_low():
    """In (25) the z equation has no b: the (14b) ratio is kd/(b_low*kp)."""
    L = 60.0
    g = rp.RobustPIGains(5, 1, L, 3, 2.78, rp.Gamma(rp.ARCTAN, L, 1 / L**2, 0.5))
    plain = tuning.check_conditions(g, 2.7)
    scaled = tuning.check_conditions(g, b_low=0.6, lumped=2.7)  # the paper's 2.7 bounds p
    y_m = tuning.coarse_bound(g)
    extra = 2 * g.k * y_m * (1 / 0.6 - 1)
    assert scaled.checks[1].rhs - plain.checks[1].rhs == pytest.approx(extra)
    assert scaled.checks[1].margin == pytest.approx(0.0745, abs=5e-4)
    assert tuning.effective_k(g, 0.6) == pytest.approx(0.2 / 0.6)
    d = tuning.design_first_order(None, 0.01, k=1 / 3, b_low=0.5, lumped=1.0)
    assert d.kd == pytest.approx(d.kp * (1 / 3) * 0.5)
    assert tuning.check_conditions(d, b_low=0.5, lumped=1.0).ok
    assert d == tuning.design_first_order(0.5, 0.01, k=1 / 3, b_low=0.5)  # r_bar/b_low = 1


def test_more_bad_inputs():
    with pytest.raises(ValueError, match="beyond what gamma reaches"):
        EX1.gamma.inverse(1e300)
    with pytest.raises(ValueError, match="rho_b"):
        tuning.check_vanishing(EX1, 3.0, 1.0)
    with pytest.raises(ValueError, match="delta"):
        tuning.check_vanishing(EX1, np.abs, 1.0, delta=-1.0)
    with pytest.raises(ValueError, match="'npoints'"):
        tuning.check_vanishing(EX1, np.abs, 1.0, npoints=1)
    with pytest.raises(ValueError, match="y_range"):
        tuning.check_vanishing(EX1, np.abs, (1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match="not an UncertainReal"):
        rp.UncertainSet({"a": 1.0})
    with pytest.raises(ValueError, match="'name'"):
        rp.plants.first_order(lambda y, t, p: 0 * y, name="")
    with pytest.raises(ValueError, match="rho_u"):
        rp.controllers.robust_pi(EX1, rho_u=lambda y: -1 + 0 * y)
    t = np.linspace(0, 1, 11)
    x = np.exp(-t)
    x[-1] = np.nan
    with pytest.raises(ValueError, match="'x'"):
        rp.metrics.reaching_time(t, x, 0.01)


@pytest.mark.parametrize("rbar", [1e-3, 1.5, 1e3])
def test_default_k_scales_with_rbar_so_small_and_large_designs_exist(rbar):
    g = tuning.design_first_order(rbar, 0.01, delta=1e-6 * rbar)
    assert g.k == pytest.approx(rbar / 4.5)
    assert tuning.check_conditions(g, rbar, 1e-6 * rbar).ok
