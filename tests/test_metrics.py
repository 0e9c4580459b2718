"""robustpi.metrics on signals with known answers (issue 6)."""

import control as ct
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp
from robustpi import metrics as m


def square_wave(freq, amp, t):
    """+-amp square wave switching at multiples of 1/(2*freq)."""
    return np.where(np.floor(2 * freq * t) % 2 == 0, amp, -amp)


def test_square_wave_10hz_gives_chattering_40_per_second():
    # window [0.025, 10.025]: exactly 200 switchings of size 2 in 10 s
    t = np.linspace(0.025, 10.025, 200_001)
    u = square_wave(10.0, 1.0, t)
    assert m.chattering(t, u) == pytest.approx(40.0, rel=1e-12)


@settings(max_examples=8, deadline=None)
@given(st.floats(0.5, 20.0), st.floats(0.1, 5.0))
def test_chattering_of_square_wave_is_4_amp_freq(freq, amp):
    t = np.linspace(0.0, 50.0, 400_001)
    got = m.chattering(t, square_wave(freq, amp, t))
    # at most one switching of 2*amp is cut off at either end of the window
    assert abs(got - 4 * amp * freq) <= 2 * (2 * amp) / 50.0 + 1e-9


def test_chattering_of_smooth_signal_is_mean_abs_slope():
    t = np.linspace(0.0, 1.0, 10_001)
    assert m.chattering(t, np.sin(2 * np.pi * t)) == pytest.approx(4.0, rel=1e-6)
    assert m.chattering(t, 3.0 * t, after=0.5) == pytest.approx(3.0)


def test_exp_enters_band_at_ln_100():
    t = np.linspace(0.0, 10.0, 10_001)
    assert m.reaching_time(t, np.exp(-t), 0.01) == pytest.approx(np.log(100.0), abs=1e-5)
    assert m.reaching_time(t, -np.exp(-t), 0.01) == pytest.approx(np.log(100.0), abs=1e-5)


def test_reaching_time_edge_cases():
    t = np.linspace(0.0, 1.0, 101)
    assert m.reaching_time(t, 0.001 * np.ones_like(t), 0.01) == 0.0
    assert m.reaching_time(t, t, 0.5) == np.inf
    # a late excursion resets the reaching time
    s = np.exp(-10 * t)
    s[80] = 1.0
    assert m.reaching_time(t, s, 0.01) > 0.8


def test_effort_of_constant_2_on_0_3_is_12():
    t = np.linspace(0.0, 3.0, 31)
    assert m.control_effort(t, 2.0 * np.ones_like(t)) == pytest.approx(12.0, rel=1e-14)


def test_ise_iae_observed_bound():
    t = np.linspace(0.0, 2 * np.pi, 20_001)
    e = np.sin(t)
    assert m.iae(t, e) == pytest.approx(4.0, rel=1e-6)
    assert m.ise(t, e) == pytest.approx(np.pi, rel=1e-6)
    assert m.observed_bound(t, np.exp(-t), after=1.0) == pytest.approx(np.exp(-1.0), rel=1e-3)


def test_high_frequency_share_of_two_tones():
    t = np.arange(0.0, 10.0, 1e-3)
    u = np.sin(2 * np.pi * 5 * t) + np.sin(2 * np.pi * 50 * t)
    assert m.high_frequency_share(t, u, 20.0) == pytest.approx(0.5, abs=1e-3)
    assert m.high_frequency_share(t, np.sin(2 * np.pi * 5 * t), 20.0) < 1e-6
    assert m.high_frequency_share(t, square_wave(100.0, 1.0, t), 20.0) > 0.99
    with pytest.raises(ValueError, match="Nyquist"):
        m.high_frequency_share(t, u, 600.0)


def test_time_response_data_and_ensemble_forms():
    t = np.linspace(0.025, 10.025, 200_001)
    u = square_wave(10.0, 1.0, t)
    resp = ct.TimeResponseData(
        t, np.vstack([np.exp(-t), u]), output_labels=["s", "u"], issiso=False
    )
    assert m.chattering(resp, "u") == pytest.approx(40.0)
    assert m.control_effort(resp, "u") == pytest.approx(10.0, rel=1e-4)
    with pytest.raises(ValueError, match="not among"):
        m.chattering(resp, "w")
    with pytest.raises(ValueError, match="signal name"):
        m.chattering(resp, u)

    # arrays with a sample axis, either side of time
    amps = np.array([1.0, 2.0, 0.5])
    traces = amps[:, None] * u[None, :]
    np.testing.assert_allclose(m.chattering(t, traces), 40 * amps)
    np.testing.assert_allclose(m.chattering(t, traces.T), 40 * amps)
    np.testing.assert_allclose(m.observed_bound(t, traces, after=1.0), amps)

    ens = rp.ensemble.EnsembleResponse(
        time=t, outputs=traces[None], states=np.zeros((0, 3, t.size)), inputs=np.zeros((0, t.size)),
        samples={"a": amps}, params={}, output_labels=["u"], state_labels=[], input_labels=[],
    )
    np.testing.assert_allclose(m.chattering(ens, "u"), 40 * amps)


def test_bad_inputs_raise():
    t = np.linspace(0.0, 1.0, 5)
    with pytest.raises(ValueError, match="time axis"):
        m.chattering(t, np.zeros((5, 5)))
    with pytest.raises(ValueError, match="'t'"):
        m.chattering(t[::-1], np.zeros(5))
    with pytest.raises(ValueError, match="band"):
        m.reaching_time(t, np.zeros(5), -1.0)
    with pytest.raises(ValueError, match="after"):
        m.control_effort(t, np.zeros(5), after=2.0)
