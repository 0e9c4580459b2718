"""The pendulum on a DC motor and Example 2 (Sec. 3.3, Figure 2; issue 3)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

import robustpi as rp
from robustpi.paper import example2

L = 60.0
GAINS = rp.RobustPIGains(
    kp=5, kd=1, L=L, M1=3, M2=2.78, gamma=rp.Gamma(rp.ARCTAN, beta0=L, beta1=1 / L**2, kappa=0.5)
)


def test_default_pendulum_is_the_papers():
    plant = rp.plants.pendulum_dc_motor()
    assert plant.input_labels == ["u"]
    assert plant.output_labels == ["x1", "x2"] and plant.state_labels == ["x1", "x2"]
    assert plant.params["plant.inv_J"] == 0.8 and plant.params["plant.mgl_2j"] == 1.0
    unc = plant.uncertainty
    assert unc.names == ["plant.inv_J", "plant.mgl_2j"]
    assert (unc["plant.inv_J"].low, unc["plant.inv_J"].high) == pytest.approx((0.6, 1.0))
    assert (unc["plant.mgl_2j"].low, unc["plant.mgl_2j"].high) == pytest.approx((0.75, 1.25))
    assert len(unc.vertices()["plant.inv_J"]) == 4
    # dx2 = (1/J) u - MgL/(2J) sin(x1) + 1 + 0.1 sin(t/5), broadcast over samples
    x = np.array([[0.3, -1.2], [0.5, 2.0]])
    u = np.array([[1.5, -0.5]])
    p = plant.params | {"plant.inv_J": np.array([0.6, 1.0]), "plant.mgl_2j": np.array([1.25, 0.75])}
    t = 7.0
    dx2 = p["plant.inv_J"] * u[0] - p["plant.mgl_2j"] * np.sin(x[0]) + 1 + 0.1 * np.sin(t / 5)
    np.testing.assert_allclose(plant.updfcn(t, x, u, p), np.stack([x[1], dx2]))


def test_pendulum_overrides():
    plant = rp.plants.pendulum_dc_motor(inv_J=0.9, mgl_2j=rp.UncertainReal(2.0, plusminus=0.1),
                                        params={"rho_amp": 0.0})
    assert plant.uncertainty.names == ["plant.mgl_2j"]
    assert plant.updfcn(3.0, np.zeros(2), np.array([1.0]), plant.params)[1] == pytest.approx(1.9)
    custom = rp.plants.pendulum_dc_motor(rho=lambda t, p: p["c"] * t, params={"c": 2.0}, name="p")
    assert set(custom.params) == {"p.inv_J", "p.mgl_2j", "p.c"}
    assert custom.updfcn(0.5, np.zeros(2), np.zeros(1), custom.params)[1] == pytest.approx(1.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"inv_J": 0.0}, "inv_J"),
        ({"inv_J": rp.UncertainReal(0.1, plusminus=0.2)}, "inv_J"),
        ({"inv_J": float("nan")}, "inv_J"),
        ({"mgl_2j": float("inf")}, "mgl_2j"),
        ({"rho": 1.0}, "rho"),
    ],
)
def test_pendulum_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        rp.plants.pendulum_dc_motor(**kwargs)


def test_example2_figures_from_the_public_api():
    """sigma_M = 6.80e-3 (printed 68e-4), sigma_bar = 1.164e-3 (about 1.1e-3), (14) holds."""
    assert example2.GAINS == GAINS
    sigma_m = rp.tuning.coarse_bound(GAINS, "paper")
    assert sigma_m == pytest.approx(np.tan(3 / np.sqrt(L)) / L, rel=1e-12)
    assert round(sigma_m, 5) == 6.80e-3
    sigma_bar = rp.tuning.ultimate_bound(GAINS, 2.7)
    root = brentq(lambda s: 5 * np.sqrt(L + s**2 / L**2) * np.arctan(s) - 2.7, 0.0, 10.0,
                  xtol=1e-15) / L
    assert sigma_bar == pytest.approx(root, rel=1e-10)
    assert round(sigma_bar, 6) == 1.164e-3
    report = rp.tuning.check_conditions(GAINS, 2.7)
    assert report.ok
    assert report.checks[1].margin == pytest.approx(2.78 - 2.7 - 2 * 0.2 * sigma_m - 1e-3)


@pytest.fixture(scope="module")
def corner_runs():
    cases = example2.plant_cases()
    assert len(cases) == 5
    return {label: example2.simulate(p, t_end=8.0, ntimes=3201) for label, p in cases.items()}


def test_pendulum_loop_keeps_sigma_in_band_at_all_corners(corner_runs):
    sigma_bar = rp.tuning.ultimate_bound(GAINS, example2.RBAR)
    for label, resp in corner_runs.items():
        m = example2.metrics(resp, sigma_bar)
        assert m["t_sigma"] < 0.5, label  # the transient is short: sigma(0) = -0.5
        t = resp.time
        sigma = resp.outputs[0] - resp.outputs[2] + resp.outputs[1] - resp.outputs[3]
        assert np.max(np.abs(sigma[t >= 0.5])) <= sigma_bar, label
        # on the sliding surface e1 decays like exp(-t): 10% of e1(0) after ~ln(10) s
        assert m["t_e1_settle"] == pytest.approx(np.log(10), abs=0.1), label


def test_pendulum_loop_is_converged_in_the_solver_tolerance(corner_runs):
    nominal = corner_runs["nominal"]
    tight = example2.simulate({}, t_end=8.0, ntimes=3201, rtol=1e-10, atol=1e-12)
    sig = lambda r: r.outputs[0] - r.outputs[2] + r.outputs[1] - r.outputs[3]  # noqa: E731
    sigma_bar = rp.tuning.ultimate_bound(GAINS, example2.RBAR)
    assert np.max(np.abs(sig(tight) - sig(nominal))) < 1e-3 * sigma_bar


def test_paper_rbar_is_not_a_bound_of_the_lumped_term():
    """paper note 3: over the sliding region of x_r = sin(t) and the uncertainty box,
    sup |q| exceeds the stated r_bar = 2.7 (and (14b) fails for it)."""
    region = {"x1": (-1.0, 1.0), "x2": (-1.0, 1.0), "e1": (0.0, 0.0), "e2": (0.0, 0.0),
              "ddr": (-1.0, 1.0)}
    rep = rp.tuning.estimate_rbar(rp.plants.pendulum_dc_motor(), 1.0,
                                  rp.controllers.example_rho_l, region, form="example",
                                  times=(0.0, 10 * np.pi), rbar=2.7, nsamples=2000, ntimes=32)
    assert not rep.ok
    # worst case by hand: (1.25*sin(1) + 1.1 + 0.4*1)/0.6
    assert rep["r_bar estimate"] == pytest.approx((1.25 * np.sin(1) + 1.1 + 0.4) / 0.6, rel=1e-3)
    assert not rp.tuning.check_conditions(GAINS, rep["r_bar estimate"]).ok


@pytest.mark.slow
def test_example2_run_reproduces_figure2(tmp_path):
    result = example2.run(tmp_path)
    assert result.passed, [c for c in result.comparisons if not c.passed]
    assert len(result.figures) == 1 and result.figures[0].stat().st_size > 50_000
    assert len(result.comparisons) == 3 + 3 * 5 + 2  # + the two r_bar estimates
    assert result.data["convergence"] < 1e-3 * result.data["sigma_bar"]
    assert "t_sigma" in result.report
    # the embedded FAIL block (the estimate of the lumped bound) says it is a finding about
    # the paper, so it does not read as a failure inside a passing report
    verdicts = [line for line in result.report.splitlines() if line.startswith("overall:")]
    assert any("FAIL" in v for v in verdicts)
    assert all("finding about the paper" in v for v in verdicts if "FAIL" in v), verdicts
