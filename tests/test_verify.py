"""Tests of robustpi.verification.verify (issue 5): robust verification of the paper's
ultimate bounds over the uncertainty sets, and the report it returns."""

from __future__ import annotations

import control as ct
import loops
import numpy as np
import pytest

import robustpi as rp
from robustpi import simulate
from robustpi.paper.example1 import GAINS as EX1_GAINS
from robustpi.paper.example2 import GAINS as PENDULUM_GAINS
from robustpi.verification import VerificationReport, verify


def example1(a_range=(0.25, 0.75)):
    """Example 1 with a uncertain; output e = y - r."""
    lo, hi = a_range
    return loops.example1_tracking(rp.UncertainReal((lo + hi) / 2, range=(lo, hi)),
                                   outputs=("e", "u"))


def pendulum():
    """Sec. 3.3 with the paper's uncertainty box; output sigma = e1 + e2."""
    plant = rp.plants.pendulum_dc_motor()
    ctrl = rp.controllers.sliding_pi(PENDULUM_GAINS, 1.0, rp.controllers.example_rho_l,
                                     form="example", reference=True)
    ref = rp.reference.sinusoid(0.5, 0.5, order=2)
    return ct.interconnect(
        [plant, ctrl, ref], inplist=[],
        outlist=[["plant.x1", "-ref.r", "plant.x2", "-ref.dr"]], outputs=["sigma"],
        name="pendulum",
    )


T1 = np.linspace(0.0, 12.0, 1201)


def test_example1_stays_in_ultimate_bound_over_the_set():
    """Proposition 1: with |rho| <= r_bar = a_max + 1, e is ultimately bounded by y_bar of
    (16) for every a in the set (random samples and both vertices)."""
    bound = rp.tuning.ultimate_bound(EX1_GAINS, 1.75)
    rep = verify(example1(), bound=bound, signal="e", after=4.0, nsamples=30, timepts=T1,
                 initial_state=[0.2, 0.0], progress=False)
    assert isinstance(rep, VerificationReport) and rep.ok
    assert rep.checks[0].lhs == 1.0
    assert len(rep.peak) == 32 and np.all(rep.peak <= bound)
    assert np.all(rep.entry_time < 4.0)


def test_example1_integral_state_in_z_bound():
    """Sec. 2.1: |z| <= r_bar + k*y_M + delta after a finite time (a state as the signal)."""
    bound = rp.tuning.z_bound(EX1_GAINS, 1.75)
    rep = verify(example1(), bound=bound, signal="ctrl_z", after=4.0, nsamples=10, timepts=T1,
                 initial_state=[0.2, 0.0], progress=False)
    assert rep.ok, str(rep)
    assert rep.peak.max() > 0.5 * 0.25  # z really moves: it cancels rho, |a| >= 0.25


def test_pendulum_sigma_in_ultimate_bound_over_the_box():
    """Sec. 3.3 (paper note 1): sigma ends inside sigma_bar = 1.164e-3 of (16) with
    r_bar = 2.7, at all four corners of the 1/J, MgL/(2J) box and random points."""
    bound = rp.tuning.ultimate_bound(PENDULUM_GAINS, 2.7)
    assert bound == pytest.approx(1.164e-3, rel=1e-3)
    rep = verify(pendulum(), bound=bound, signal="sigma", after=2.25, nsamples=16,
                 timepts=np.linspace(0.0, 6.0, 1201), initial_state=[1.0, 0.0, 0.0],
                 progress=False)
    assert rep.ok, str(rep)
    assert set(rep.samples) == {"plant.inv_J", "plant.mgl_2j"} and len(rep.peak) == 20
    assert 0 < rep.values["worst-case entry time"] < 2.25


def test_report_matches_a_full_simulation_and_fails_when_too_tight():
    """Share, worst sample, its params and entry times agree with traces of the same points;
    a bound below the worst peak fails and names that sample."""
    sys = example1()
    loose = verify(sys, bound=1.0, signal="e", after=4.0, nsamples=12, timepts=T1,
                   initial_state=[0.2, 0.0], progress=False, chunk_size=5)
    tight_bound = 0.8 * float(loose.peak.max())
    rep = verify(sys, bound=tight_bound, signal="e", after=4.0, nsamples=12, timepts=T1,
                 initial_state=[0.2, 0.0], progress=False, chunk_size=5)
    assert not rep.ok and rep.checks[0].lhs < 1.0
    full = simulate(sys, T1, samples=rep.samples, initial_state=[0.2, 0.0])
    e = np.abs(full.signal("e"))
    peak = e[:, T1 >= 4.0].max(axis=1)
    np.testing.assert_allclose(rep.peak, peak, rtol=1e-4)
    assert rep.worst == int(np.argmax(peak))
    assert rep.worst_params == {"plant.a": rep.samples["plant.a"][rep.worst]}
    with pytest.warns(DeprecationWarning):
        assert rep.worst_params() == rep.worst_params
    assert rep.checks[0].lhs == pytest.approx(np.mean(peak <= tight_bound))
    for k in range(len(peak)):
        out = np.flatnonzero(e[k] > tight_bound)
        expected = np.inf if out[-1] == T1.size - 1 else T1[out[-1] + 1]
        assert rep.entry_time[k] == expected
    text, html = str(rep), rep._repr_html_()
    for needle in ("share of samples", "worst params", "worst-case entry time", "fail"):
        assert needle in text.lower() and needle in html.lower()
    with pytest.raises(ValueError, match="share of samples"):
        rep.raise_if_failed()


def test_vertices_optional_and_progress_bar(capsys):
    sys = example1()
    rep = verify(sys, bound=1.0, signal="e", after=1.0, nsamples=6, include_vertices=False,
                 timepts=np.linspace(0, 2, 101), initial_state=[0.2, 0.0], chunk_size=2,
                 progress=True)
    assert len(rep.peak) == 6
    assert "sample" in capsys.readouterr().err


def test_dask_executor_equals_serial():
    """The dask extra: a distributed Client's executor gives the serial result."""
    distributed = pytest.importorskip("distributed")
    sys = example1()
    kw = {"bound": 0.05, "signal": "e", "after": 1.0, "nsamples": 6, "chunk_size": 4,
          "timepts": np.linspace(0, 2, 101), "initial_state": [0.2, 0.0], "progress": False}
    serial = verify(sys, **kw)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        par = verify(sys, executor=client.get_executor(), **kw)
    np.testing.assert_array_equal(par.peak, serial.peak)
    np.testing.assert_array_equal(par.entry_time, serial.entry_time)


def test_bad_arguments():
    sys = example1()
    kw = {"nsamples": 2, "timepts": np.linspace(0, 2, 21), "initial_state": [0.2, 0.0]}
    with pytest.raises(ValueError, match="bound"):
        verify(sys, bound=0.0, signal="e", after=1.0, **kw)
    with pytest.raises(ValueError, match="after"):
        verify(sys, bound=1.0, signal="e", after=5.0, **kw)
    with pytest.raises(ValueError, match="signal"):
        verify(sys, bound=1.0, signal="w", after=1.0, **kw)
    with pytest.raises(ValueError, match="empty"):
        verify(sys, rp.UncertainSet(), bound=1.0, signal="e", after=1.0, **kw)
