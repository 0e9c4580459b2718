"""Computation delay of digital blocks: applied by the engine, compensated by the implicit law."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp
from robustpi import controllers as C
from robustpi.discontinuous import closed_loop
from robustpi.paper import example1
from robustpi.paper.example2 import GAINS, X0

G1 = example1.GAINS
TS = 0.01


def _first_order_loop(delay, method="explicit", **kw):
    plant = rp.plants.first_order(lambda y, t, p: 0.5 * np.sin(t))
    d = rp.digital.discretize(C.robust_pi(G1), TS, method, delay=delay, **kw)
    return d, rp.interconnect([plant, d], inplist=[], outlist=["y", "u"])


@pytest.mark.parametrize("method", ["RK4", "RK45"])
@pytest.mark.parametrize("delay", [1.0, 0.5])
def test_engine_applies_the_delay(delay, method):
    """u on [t_k + d*Ts, t_k+1 + d*Ts) is the block's output computed at t_k; 0 before."""
    d, loop = _first_order_loop(delay)
    t = np.round(np.arange(0, 0.5 + 1e-9, 1e-3), 12)
    kw = {"step": 1e-3} if method == "RK4" else {}
    r = rp.simulate(loop, t, initial_state=[0.3, 0.0], method=method, **kw)
    y, u = r.y
    z = r.x[[i for i, n in enumerate(r.state_labels) if n.endswith("z")][0]]
    k = np.flatnonzero(np.isclose(t / TS, np.round(t / TS), atol=1e-9))  # the instants
    computed = np.array([d.outfcn(t[j], [z[j]], [y[j]], d.params)[0] for j in k])
    shift = int(round(delay * TS / 1e-3))
    applied = u[k[:-2] + shift]  # the value just after each switch t_k + d*Ts
    np.testing.assert_allclose(applied, computed[:-2], rtol=1e-12, atol=1e-15)
    before = u[k[1:-1] + shift - 1]  # the value just before the next switch: still u_k
    np.testing.assert_allclose(before, computed[:-2], rtol=1e-12, atol=1e-15)
    assert np.all(u[:shift] == 0.0)
    undelayed = rp.simulate(_first_order_loop(0.0)[1], t, initial_state=[0.3, 0.0],
                            method=method, **kw)
    assert not np.allclose(undelayed.y[1], u)


def test_delay_in_ensembles_equals_single_runs():
    """Sample k of an ensemble with a delayed block is the single run with its params."""
    _, loop = _first_order_loop(1.0, "implicit")
    t = np.round(np.arange(0, 0.3 + 1e-9, 1e-3), 12)
    kp = np.array([2.0, 3.0, 4.0])
    ens = rp.simulate(loop, t, initial_state=[0.3, 0.0, 0.0], method="RK4", step=1e-3,
                      samples={"ctrl.kp": kp})
    for j, v in enumerate(kp):
        one = rp.simulate(loop, t, initial_state=[0.3, 0.0, 0.0], method="RK4", step=1e-3,
                          params={"ctrl.kp": v})
        np.testing.assert_allclose(ens.y[:, j], one.y, rtol=1e-12, atol=1e-14)


def test_delay_and_compensate_bad_input():
    ctrl = C.robust_pi(G1)
    for bad in (-0.1, 1.5, np.nan, "1"):
        with pytest.raises(ValueError, match="delay"):
            rp.digital.discretize(ctrl, TS, delay=bad)
    with pytest.raises(ValueError, match="compensate"):
        rp.digital.discretize(ctrl, TS, "explicit", delay=1, compensate=True)
    with pytest.raises(ValueError, match="compensate"):
        rp.digital.discretize(ctrl, TS, "implicit", delay=1, compensate="yes")
    rec = rp.digital.discretize(ctrl, TS, "implicit", delay=1).discretization
    assert (rec.delay, rec.compensated) == (1.0, True)
    rec = rp.digital.discretize(ctrl, TS, "explicit", delay=1).discretization
    assert (rec.delay, rec.compensated) == (1.0, False)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.05, 3.0), st.floats(0.05, 1e3))
def test_band_matrix_one_sample_delay_polynomials(r, beta):
    """d = 1: the characteristic polynomials of the derivation in robustpi.digital.implicit."""
    a = beta / (1 + beta)
    rad = lambda A: max(abs(np.linalg.eigvals(A)))  # noqa: E731
    unc = rp.digital.band_matrix(r, beta, 1.0, compensated=False)
    assert np.isclose(rad(unc), max(abs(np.roots([1, -1, r * a]))), rtol=1e-7, atol=1e-9)
    comp = rp.digital.band_matrix(r, beta, 1.0)
    assert np.isclose(rad(comp), max(abs(np.roots([1, -(1 - a), a * (r - 1)]))),
                      rtol=1e-7, atol=1e-9)
    assert (rad(unc) < 1) == (r * a < 1) or abs(r * a - 1) < 1e-6
    assert (rad(comp) < 1) == (r < 2 + 1 / beta) or abs(r - 2 - 1 / beta) < 1e-6


def _pendulum_box(compensate, n, rng):
    ctrl = C.sliding_pi(GAINS, 1.0, C.example_rho_l, form="example", reference=True)
    d = rp.digital.discretize(ctrl, TS, "implicit", b_hat=0.8, estimate_disturbance=True,
                              delay=1, compensate=compensate)
    loop = closed_loop(rp.plants.pendulum_dc_motor(), d, rp.reference.sinusoid(1.0, 1.0, order=2))
    corners = np.array([[0.6, 0.75], [0.6, 1.25], [1.0, 0.75], [1.0, 1.25]])
    P = np.vstack([corners, np.column_stack([rng.uniform(0.6, 1.0, n),
                                             rng.uniform(0.75, 1.25, n)])])
    t = np.round(np.arange(0, 12 + 5e-4, 1e-3), 12)
    with np.errstate(all="ignore"):
        r = rp.simulate(loop, t, initial_state=list(X0) + [0.0] * d.nstates, method="RK4",
                        step=1e-3, samples={"plant.inv_J": P[:, 0], "plant.mgl_2j": P[:, 1]},
                        progress=False)
    y = {name: r.y[i] for i, name in enumerate(r.output_labels)}
    sigma = y["x1"] - y["r"] + y["x2"] - y["dr"]  # lam = 1
    tail = t >= 10
    band = np.max(np.abs(sigma[:, tail]), axis=1)
    tv = np.sum(np.abs(np.diff(y["u"][:, tail], axis=1)), axis=1) / (t[tail][-1] - t[tail][0])
    return P, band, tv


@pytest.mark.slow
def test_example2_one_sample_delay_over_the_box():
    """Delay 1 at 100 Hz: the compensated estimating form keeps 2*sigma_bar and TV(u) < 1/s over
    the corners and 1000 random plants; the uncompensated one chatters at the b = 1.0 corners."""
    sigma_bar = rp.tuning.ultimate_bound(GAINS, 2.7)
    P, band, tv = _pendulum_box(True, 1000, np.random.default_rng(7))
    assert band.max() <= 2 * sigma_bar, (band.max() / sigma_bar, P[band.argmax()])
    assert tv.max() < 1.0
    _, band_u, tv_u = _pendulum_box(False, 0, np.random.default_rng(0))
    high = P[:4, 0] == 1.0
    assert np.all(band_u[high] > 20 * sigma_bar) and np.all(tv_u[high] > 100)


def test_verify_applies_the_delay():
    """robustpi.verify runs the delayed loop: at the b = 1.0 corners of Example 2 at 100 Hz the
    uncompensated implicit form leaves a band that the compensated one keeps."""
    sigma_bar = rp.tuning.ultimate_bound(GAINS, 2.7)
    reports = {}
    for compensate in (False, True):
        ctrl = C.sliding_pi(GAINS, 1.0, C.example_rho_l, form="example", reference=True)
        d = rp.digital.discretize(ctrl, TS, "implicit", b_hat=0.8, estimate_disturbance=True,
                                  delay=1, compensate=compensate)
        plant = rp.plants.pendulum_dc_motor(inv_J=1.0)
        loop = rp.interconnect([rp.reference.sinusoid(1.0, 1.0, order=2), plant, d], inplist=[],
                               outlist=[["plant.x1", "-ref.r", "plant.x2", "-ref.dr"], "ctrl.u"],
                               outputs=["sigma", "u"])
        t = np.round(np.arange(0, 6 + 5e-3, 1e-2), 12)
        reports[compensate] = rp.verification.verify(
            loop, plant.uncertainty, bound=2 * sigma_bar, signal="sigma", after=4.0, nsamples=2,
            timepts=t, initial_state=list(X0) + [0.0] * d.nstates, progress=False)
    assert reports[True].ok and not reports[False].ok
