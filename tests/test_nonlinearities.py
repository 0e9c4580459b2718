"""Saturation, sigmoids and gamma (4): values, inverses, derivatives, validation."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import robustpi as rp

SIGMOIDS = [rp.ARCTAN, rp.TANH, rp.ALGEBRAIC]


def test_sat_is_clip_and_broadcasts():
    x = np.array([-3.0, -0.5, 0.0, 0.5, 3.0])
    np.testing.assert_array_equal(rp.sat(x, 1.0), [-1, -0.5, 0, 0.5, 1])
    assert rp.sat(2.0, 3.0) == 2.0
    M = np.array([[1.0], [2.0]])
    assert rp.sat(np.ones((2, 3)) * 1.5, M).tolist() == [[1, 1, 1], [1.5, 1.5, 1.5]]


@pytest.mark.parametrize("alpha", SIGMOIDS, ids=lambda a: a.name)
def test_sigmoid_properties(alpha):
    x = np.linspace(-50, 50, 2001)
    a = alpha(x)
    assert alpha(0.0) == 0.0
    assert np.all(x * a >= 0)
    assert np.all(np.abs(a) <= alpha.sup)
    # alpha(L x) -> alpha_bar sign(x) as L grows
    assert abs(alpha(1e8) - alpha.sup) < 1e-6
    v = np.linspace(-0.99, 0.99, 101) * alpha.sup
    np.testing.assert_allclose(alpha(alpha.inverse(v)), v, rtol=1e-12, atol=1e-12)
    h = 1e-6
    xs = np.linspace(-5, 5, 41)
    numeric = (alpha(xs + h) - alpha(xs - h)) / (2 * h)
    np.testing.assert_allclose(alpha.derivative(xs), numeric, rtol=1e-6, atol=1e-9)
    assert alpha.inverse(np.zeros((2, 3))).shape == (2, 3)


@pytest.mark.parametrize("alpha", SIGMOIDS, ids=lambda a: a.name)
def test_sigmoid_inverse_outside_range_raises(alpha):
    with pytest.raises(ValueError, match="supremum"):
        alpha.inverse(alpha.sup)
    with pytest.raises(ValueError, match="supremum"):
        alpha.inverse([0.0, -2 * alpha.sup])


@given(
    alpha=st.sampled_from(SIGMOIDS),
    beta0=st.floats(0.1, 100),
    beta1=st.floats(0, 10),
    kappa=st.floats(0.1, 2),
    s=st.floats(-1e3, 1e3),
)
def test_gamma_inverse_is_exact(alpha, beta0, beta1, kappa, s):
    g = rp.Gamma(alpha, beta0, beta1, kappa)
    v = g(s)
    if not abs(v) < g.sup:  # bounded gamma saturates numerically far out
        return
    s_back = g.inverse(v)
    assert g(s_back) == pytest.approx(v, rel=1e-12, abs=1e-300)
    # the argument is recovered up to the conditioning of gamma: a rounding of v by a few
    # ulps moves s by ulps/gamma'(s) (5*tanh saturates at s = 10.5: gamma' = 1.5e-8)
    slope = g.derivative(s)
    if slope > 1e-8:
        tol = 1e-9 * abs(s) + 1e-12 + 8 * np.spacing(abs(v)) / slope
        assert abs(s_back - s) <= tol


def test_gamma_matches_example_formulas():
    g1 = rp.Gamma(rp.ARCTAN, 1.0, 1.0, 0.5)  # Example 1: sqrt(1+y^2) arctan(y)
    y = np.linspace(-3, 3, 13)
    np.testing.assert_allclose(g1(y), np.sqrt(1 + y**2) * np.arctan(y))
    L = 60.0  # Example 2: sqrt(L + s^2/L^2) arctan(s)
    g2 = rp.Gamma(rp.ARCTAN, L, 1 / L**2, 0.5)
    np.testing.assert_allclose(g2(y), np.sqrt(L + y**2 / L**2) * np.arctan(y))
    assert g1.sup == np.inf
    assert rp.Gamma(rp.TANH, 4.0, 0.0, 0.5).sup == pytest.approx(2.0)


def test_gamma_derivative_and_vectorised_inverse():
    g = rp.Gamma(rp.ALGEBRAIC, 2.0, 0.5, 0.75)
    s = np.linspace(-4, 4, 81).reshape(9, 9)
    h = 1e-6
    np.testing.assert_allclose(g.derivative(s), (g(s + h) - g(s - h)) / (2 * h), rtol=1e-6)
    v = g(s)
    back = g.inverse(v)
    assert back.shape == (9, 9)
    np.testing.assert_allclose(back, s, rtol=1e-12, atol=1e-14)


def test_gamma_broadcasts_parameter_arrays():
    beta0 = np.array([1.0, 2.0, 3.0])
    out = rp.nonlinearities.gamma_value(rp.ARCTAN, np.array([0.5, 0.5, 0.5]), beta0, 1.0, 0.5)
    expected = [rp.Gamma(rp.ARCTAN, b, 1.0, 0.5)(0.5) for b in beta0]
    np.testing.assert_allclose(out, expected)


def test_gamma_inverse_out_of_range():
    g = rp.Gamma(rp.TANH, 1.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="sup gamma"):
        g.inverse(1.0)
    with pytest.raises(ValueError, match="finite"):
        g.inverse(np.nan)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"beta0": 0.0}, "beta0"),
        ({"beta0": -1.0}, "beta0"),
        ({"beta0": np.nan}, "beta0"),
        ({"beta1": -0.1}, "beta1"),
        ({"beta1": np.inf}, "beta1"),
        ({"kappa": 0.0}, "kappa"),
        ({"beta0": [1.0, 2.0]}, "beta0"),
    ],
)
def test_gamma_validation(kwargs, match):
    args = {"alpha": rp.ARCTAN, "beta0": 1.0, "beta1": 1.0, "kappa": 0.5} | kwargs
    with pytest.raises(ValueError, match=match):
        rp.Gamma(**args)


def test_gamma_needs_a_sigmoid():
    with pytest.raises(ValueError, match="alpha"):
        rp.Gamma(np.arctan, 1.0)
