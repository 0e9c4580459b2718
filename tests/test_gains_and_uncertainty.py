"""RobustPIGains validation and the uncertainty module."""

import numpy as np
import pytest

import robustpi as rp

GAMMA = rp.Gamma(rp.ARCTAN, 1.0, 1.0, 0.5)
BASE = {"kp": 3.0, "kd": 1.0, "L": 50.0, "M1": 3.0, "M2": 2.0, "gamma": GAMMA}


def test_gains_are_immutable_and_have_k():
    g = rp.RobustPIGains(**BASE)
    assert g.k == pytest.approx(1 / 3)
    with pytest.raises(AttributeError):
        g.kp = 4.0
    g2 = g.replace(kp=4.0)
    assert g2.kp == 4.0 and g.kp == 3.0
    assert "k=kd/kp=0.3333" in repr(g)
    assert "<table>" in g._repr_html_()


@pytest.mark.parametrize("key", ["kp", "kd", "L", "M1", "M2"])
@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan, np.inf, -np.inf, [1.0, 2.0], "x", True])
def test_gains_reject_bad_values(key, bad):
    with pytest.raises(ValueError, match=f"'{key}'"):
        rp.RobustPIGains(**(BASE | {key: bad}))


def test_gains_reject_non_gamma():
    with pytest.raises(ValueError, match="gamma"):
        rp.RobustPIGains(**(BASE | {"gamma": np.arctan}))


def test_uncertain_real_forms():
    a = rp.UncertainReal(0.8, plusminus=0.2)
    assert (a.low, a.nominal(), a.high) == pytest.approx((0.6, 0.8, 1.0))
    b = rp.UncertainReal(1.0, range=(0.5, 2.0))
    np.testing.assert_allclose(b.vertices(), [0.5, 2.0])
    c = rp.UncertainReal(2.0, percent=10)
    np.testing.assert_allclose(c.vertices(), [1.8, 2.2])
    d = rp.UncertainReal(1.0, plusminus=(0.1, 0.3))
    np.testing.assert_allclose(d.vertices(), [0.9, 1.3])
    s = a.sample(1000, rng=1)
    assert s.shape == (1000,) and s.min() >= 0.6 and s.max() <= 1.0
    np.testing.assert_allclose(a.grid(3), [0.6, 0.8, 1.0])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({}, "exactly one"),
        ({"plusminus": 0.1, "percent": 5}, "exactly one"),
        ({"plusminus": -0.1}, "nonnegative"),
        ({"range": (2.0, 3.0)}, "contain the nominal"),
        ({"range": (0.0, np.nan)}, "finite"),
        ({"percent": -1}, "nonnegative"),
    ],
)
def test_uncertain_real_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        rp.UncertainReal(1.0, **kwargs)


def test_uncertain_set_corners_samples_grid():
    u = rp.UncertainSet(
        {
            "plant.a": rp.UncertainReal(0.8, plusminus=0.2),
            "plant.b": rp.UncertainReal(1, plusminus=0.25),
        }
    )
    v = u.vertices()
    assert set(v) == {"plant.a", "plant.b"}
    corners = sorted(zip(np.round(v["plant.a"], 12), np.round(v["plant.b"], 12), strict=True))
    assert corners == [(0.6, 0.75), (0.6, 1.25), (1.0, 0.75), (1.0, 1.25)]
    s = u.sample(500, rng=0)
    assert s["plant.a"].shape == (500,) and np.all(u.contains(s))
    assert u.grid(3)["plant.a"].shape == (9,)
    assert u.nominal() == {"plant.a": 0.8, "plant.b": 1.0}
    with pytest.raises(ValueError, match="twice"):
        _ = u | u


def test_plant_exposes_uncertain_params_at_nominal():
    plant = rp.plants.first_order(
        lambda y, t, p: p["a"] * np.sin(t), params={"a": rp.UncertainReal(1.0, plusminus=0.5)}
    )
    assert plant.params == {"plant.a": 1.0}
    found = rp.uncertainty.uncertain_parameters(plant)
    np.testing.assert_allclose(found.vertices()["plant.a"], [0.5, 1.5])
