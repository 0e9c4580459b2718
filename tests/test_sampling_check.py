"""robustpi.tuning.sampling_check: the explicit form's Ts*slope*b < 2 condition."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp
from robustpi.digital import discretize
from robustpi.paper.example2 import GAINS
from robustpi.tuning import explicit_slope, max_explicit_period, sampling_check


def test_example2_numbers():
    """slope = kp*L*sqrt(beta0) = 5*60*sqrt(60) for gamma = sqrt(L + s^2/L^2)*arctan(s)."""
    assert explicit_slope(GAINS) == pytest.approx(5 * 60 * np.sqrt(60), rel=1e-12)
    rep = sampling_check(GAINS, 0.01, (0.6, 1.0))
    assert not rep.ok and rep["recommended method"] == "implicit"
    assert rep["Ts_max (explicit) [s]"] == pytest.approx(2 / (5 * 60 * np.sqrt(60)), rel=1e-12)
    assert "implicit" in str(rep) and "FAIL" in str(rep)
    assert "<table>" in rep._repr_html_() and "b_hat" in rep._repr_html_()
    fast = sampling_check(GAINS, 5e-4, (0.6, 1.0))
    assert fast.ok and fast["recommended method"] == "explicit"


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
    """At 0.8*Ts_max the sampled loop converges, at 1.25*Ts_max it chatters (random designs)."""
    g = rp.RobustPIGains(kp=kp, kd=0.1 * kp, L=L, M1=3, M2=1,
                         gamma=rp.Gamma(rp.ARCTAN, beta0, 0.0, 0.5))
    ts_max = max_explicit_period(g, b)
    assert sampling_check(g, 0.8 * ts_max, (b, b)).ok
    assert not sampling_check(g, 1.25 * ts_max, (b, b)).ok
    assert _tail(g, 0.8 * ts_max, b) < 1e-4 * 1e-3
    assert _tail(g, 1.25 * ts_max, b) > 1e-1 * 1e-3
    assert _tail(g, 10 * ts_max, b, "implicit") < 1e-4 * 1e-3  # the recommendation works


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
