"""Actuator limits and anti-windup, one u_limits per controller; non-finite digital steps."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import robustpi as rp
from robustpi import controllers as C
from robustpi.discontinuous import closed_loop
from robustpi.paper import example1
from robustpi.paper.example2 import GAINS as GAINS2

G1 = example1.GAINS


def test_limits_clip_and_stop_the_integral():
    """u is clipped; z stops where the clipped u or a saturated S_M2 would wind it up."""
    ctrl = C.robust_pi(G1, u_limits=(-4.0, 6.0))
    assert ctrl.info.u_limits == (-4.0, 6.0)
    y = np.array([-1.0, -1.0, 1.0, -1e-3, 1e-3])
    z = np.array([0.0, 5.0, 0.0, 2.5, -2.5])
    p = ctrl.params
    u = ctrl.outfcn(0.0, z[None, :], y[None, :], p)[0]
    free = C.robust_pi(G1)
    u_free = free.outfcn(0.0, z[None, :], y[None, :], p)[0]
    np.testing.assert_array_equal(u, np.clip(u_free, -4.0, 6.0))
    dz = ctrl.updfcn(0.0, z[None, :], y[None, :], p)[0]
    dz_free = free.updfcn(0.0, z[None, :], y[None, :], p)[0]
    # y = -1: u_free = 9 + S[z] > 6 and dz > 0 pushes u up: stopped; y = 1: u = -9 + 0 < -4,
    # dz < 0: stopped; |z| = 2.5 >= M2 with dz pushing it out: stopped
    assert np.all(dz_free != 0)
    np.testing.assert_array_equal(dz, np.zeros(5))
    # inside the limits and |z| < M2 the law is the paper's
    y2, z2 = np.array([[1e-3, -2e-3]]), np.array([[0.5, -0.2]])
    np.testing.assert_array_equal(ctrl.updfcn(0.0, z2, y2, p), free.updfcn(0.0, z2, y2, p))
    np.testing.assert_array_equal(ctrl.outfcn(0.0, z2, y2, p), free.outfcn(0.0, z2, y2, p))


def test_one_limit_per_controller():
    ctrl = C.sliding_pi(G1, 1.0, C.example_rho_l, form="example", u_limits=5.0)
    assert ctrl.info.u_limits == (-5.0, 5.0)
    for method in ("explicit", "implicit"):
        d = rp.digital.discretize(ctrl, 0.01, method)
        assert d.info.u_limits == d.discretization.u_limits == (-5.0, 5.0)
        assert rp.digital.discretize(ctrl, 0.01, method, u_limits=5.0).info.u_limits == (-5.0, 5.0)
    with pytest.raises(ValueError, match="u_limits"):
        rp.digital.discretize(ctrl, 0.01, u_limits=4.0)
    for bad in (0.0, -1.0, np.nan, (2.0, 1.0), (0.0, np.inf), (1.0, 2.0, 3.0), "5"):
        with pytest.raises(ValueError, match="u_limits"):
            C.robust_pi(G1, u_limits=bad)
    chain = C.chain_pi(G1, [1.0, 2.0], (1.0, 0.1), u_limits=(-1.0, 3.0))
    assert chain.info.u_limits == (-1.0, 3.0)
    casc = C.cascade_pi(G1, [0.84, 1.91, 1.61], (1.0, 0.1), u_limits=2.0)
    assert casc.info.u_limits == (-2.0, 2.0)


# The DC-motor speed loop from rest: b = K/J in [37.5, 68.75], |rho| <= 17.6 (viscous friction
# and load), set-point 100 rad/s, band 0.5 rad/s, |u| <= 24 V. Designed for |rho| <= 17.6 in
# the units of u (b bounded by 1 from below: a conservative design whose |u| <= kp*M1 + M2 =
# 84.6 V asks for more than the 24 V the actuator gives).
MOTOR = rp.tuning.design_first_order(17.6, 0.5)
U_MAX = 24.0


def _saturating_actuator(plant, limit: float):
    """The plant behind the physical actuator: its input clipped to +-limit (the loop of a
    controller that knows nothing of the limit, so it has no anti-windup)."""
    import control as ct

    def updfcn(t, x, u, p):
        return plant.updfcn(t, x, np.clip(u, -limit, limit), p)

    return ct.NonlinearIOSystem(updfcn, plant.outfcn, inputs=list(plant.input_labels),
                                outputs=list(plant.output_labels),
                                states=list(plant.state_labels), params=dict(plant.params),
                                name=plant.name)


def _motor(u_limits, digital, b, actuator=None):
    """(t, e, u) of the run-up; u is the controller's output (the actuator may clip it)."""
    def rho(y, t, p):
        return -(1e-4 * y + 4e-3 * (0.5 + 0.5 * np.sin(2 * t))) * p["b"] / 0.05

    ctrl = C.robust_pi(MOTOR, reference=True, u_limits=u_limits)
    if digital:
        ctrl = rp.digital.discretize(ctrl, 0.01, "implicit", b_hat=50.0)
    plant = rp.plants.first_order(rho, b=b)
    if actuator is not None:
        plant = _saturating_actuator(plant, actuator)
    loop = closed_loop(plant, ctrl, rp.reference.step(100.0, t0=-1.0, rise=0.5))
    t = np.round(np.arange(0, 2 + 5e-4, 1e-3), 12)
    kw = {"method": "RK4", "step": 1e-3} if digital else {}
    r = rp.simulate(loop, t, initial_state=[0.0] + [0.0] * ctrl.nstates, **kw)
    y = {n: r.y[i] for i, n in enumerate(r.output_labels)}
    return t, y["y"] - y["r"], y["u"]


def _entry(t, e, band):
    """The time from which |e| <= band to the end."""
    out = np.flatnonzero(np.abs(e) > band)
    return t[out[-1] + 1] if out.size else t[0]


@pytest.mark.parametrize("digital", [False, True], ids=["continuous", "100Hz-implicit"])
@pytest.mark.parametrize("b", [37.5, 68.75])
def test_motor_run_up_without_plateau(b, digital):
    """Like for like on the same 24 V actuator: the design limited to u_max = 24 V with the
    anti-windup enters the 0.5 band no later than the same gains without u_max (no
    anti-windup) whose u the actuator clips, in continuous time and at 100 Hz implicit, at both
    corners of b; the unlimited loop winds up (its controller asks for far more than 24 V) and
    plateaus, entering the 0.1 band later by a clear margin."""
    t, e, u = _motor(U_MAX, digital, b)
    _, e0, u0 = _motor(None, digital, b, actuator=U_MAX)
    assert np.max(np.abs(u)) <= U_MAX < 2 * U_MAX < np.max(np.abs(u0))  # u0 winds up
    assert _entry(t, e, 0.5) <= _entry(t, e0, 0.5)
    assert _entry(t, e, 0.1) + 0.2 < _entry(t, e0, 0.1)  # the wound-up loop's plateau
    if not digital:
        assert _entry(t, e, 0.1) - _entry(t, e, 0.5) < 0.05  # into the fine band at once


@pytest.mark.parametrize(("method", "estimate"),
                         [("explicit", False), ("implicit", False), ("implicit", True)])
@pytest.mark.parametrize("delay", [0.0, 1.0])
def test_non_finite_sample_keeps_the_state(method, estimate, delay):
    """A NaN input gives u = NaN and leaves the state as it was, in every form; the
    next finite sample goes on from there (no NaN latched into the state)."""
    d = rp.digital.discretize(C.robust_pi(G1), 0.01, method, estimate_disturbance=estimate,
                              delay=delay)
    x = np.zeros(d.nstates)
    ys = [0.5, 0.4, np.nan, 0.3, np.inf, 0.2]
    us, xs = [], []
    for y in ys:
        us.append(d.outfcn(0.0, x, np.array([y]), d.params)[0])
        x_next = d.updfcn(0.0, x, np.array([y]), d.params)
        xs.append(x_next)
        x = x_next
    assert np.isnan(us[2]) and np.isnan(us[4])
    np.testing.assert_array_equal(xs[2], xs[1])
    np.testing.assert_array_equal(xs[4], xs[3])
    assert np.all(np.isfinite(us[:2] + us[3:4] + us[5:]))
    assert np.all(np.isfinite(np.array(xs)))
    # a batch: only the bad sample is masked
    X = np.zeros((d.nstates, 3))
    Y = np.array([[0.5, np.nan, 0.2]])
    U = d.outfcn(0.0, X, Y, d.params)
    Xn = d.updfcn(0.0, X, Y, d.params)
    assert np.isnan(U[0, 1]) and np.all(np.isfinite(U[0, [0, 2]]))
    np.testing.assert_array_equal(Xn[:, 1], X[:, 1])
    np.testing.assert_array_equal(Xn[:, 0], d.updfcn(0.0, X[:, 0], Y[:, 0], d.params))


@pytest.mark.parametrize(("method", "estimate", "delay"),
                         [("explicit", False, 0), ("implicit", False, 0), ("implicit", True, 0),
                          ("implicit", False, 1), ("implicit", True, 1)])
def test_c_has_the_limit_and_the_anti_windup(tmp_path, method, estimate, delay):
    """The exported C clips u and stops z as the Python block does (limits that bind), the
    delay-compensated forms included (their prediction uses the clipped u)."""
    if shutil.which("cc") is None:
        pytest.skip("no C compiler")
    from test_codegen import build, random_inputs, run_c, run_python

    ctrl = C.sliding_pi(GAINS2, 1.0, C.example_rho_l, form="example", reference=True,
                        u_limits=(-2.0, 3.0))
    d = rp.digital.discretize(ctrl, 0.01, method, b_hat=0.8, estimate_disturbance=estimate,
                              delay=delay)
    assert d.discretization.compensated == bool(delay)
    name = f"aw_{method}_{int(estimate)}_{delay}"
    lib = build(d, tmp_path, name)
    U = random_inputs(np.random.default_rng(3), 4000, 30, d.ninputs)
    got, status = run_c(lib, name, U, 1)
    want = run_python(d, U)
    assert np.all(status == 0)
    assert np.mean(np.isclose(np.abs(want - 0.5), 2.5)) > 0.05  # the limits bind
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


LIMITED_SPEC = """
title = "first-order, limited"
[plant]
kind = "first_order"
rho = "0.3*sin(3*t) + 0.2*y"
b = [0.8, 1.2]
[requirements]
rbar = 0.5
ybar = 0.005
[controller]
u_max = {u_max}
[verify]
samples = 4
"""


def test_spec_limit_reaches_design_report_and_c(tmp_path):
    """[controller] u_max: the design's controller is limited, the report checks
    |u| <= kp*M1 + M2 against it (and fails a limit it cannot respect), export-c writes it."""
    import robustpi.design as rd
    from robustpi.cli.main import main

    path = tmp_path / "lim.toml"
    path.write_text(LIMITED_SPEC.format(u_max=24.0))
    d = rd.design(path)
    assert d.spec.u_limits == d.controller.info.u_limits == (-24.0, 24.0)
    check = d.check().checks[-1]
    assert check.name.startswith("actuator limit") and check.ok
    assert np.isclose(check.lhs, d.gains.kp * d.gains.M1 + d.gains.M2)
    assert rd.DesignSpec.from_dict(d.spec.to_dict()) == d.spec
    tight = rd.design(d.spec.replace(u_limits=(-1.0, 1.0)))
    assert not tight.check().ok and not tight.check().checks[-1].ok
    for bad in ({"u_max": -1}, {"u_max": 2, "u_limits": [-1, 1]}, {"u_limits": [1, -1]}):
        with pytest.raises(rd.SpecError, match="controller.u_"):
            rd.DesignSpec.from_dict(d.spec.to_dict() | {"controller": bad})
    assert main(["export-c", str(path), "--Ts", "0.01", "--method", "implicit",
                 "--out", str(tmp_path / "c"), "--name", "lim", "--force"]) in (0, 1)
    assert "#define LIM_U_MAX 24.0" in (tmp_path / "c" / "lim.h").read_text()
    # with a computation delay the C is the block the check models: the implicit law
    # compensated for the delay (discretize's default), with the limit
    assert main(["export-c", str(path), "--Ts", "0.01", "--method", "implicit", "--delay", "1",
                 "--out", str(tmp_path / "d"), "--name", "lim", "--force"]) in (0, 1)
    header = (tmp_path / "d" / "lim.h").read_text()
    assert "#define LIM_U_MAX 24.0" in header and "#define LIM_DELAY 1.0" in header
    assert "(D1)-(D2)" in header and "p_prev" in header
