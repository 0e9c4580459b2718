"""Reference tracking by the chain controllers of any order, in Python and in C.

* ``chain_pi(..., reference=True)`` (and ``cascade_pi``) take r, dr, ..., r^(n) after the states;
  with zero references the block is bit-identical to the regulation block (outputs and rates on
  random states), and the regulation block is unchanged by the new argument.
* The order-6 chain of examples/specs/chain6.toml tracks r = 0.2 sin(0.5 t) (the reference of
  ``rp.reference.sinusoid(..., order=6)``): |x1 - r| and |sigma| small after the transient, in
  continuous time.
* The exported C of the tracking block equals the Python discrete block on 10^4 random input
  sequences (orders 3 and 6, both forms, explicit, implicit and estimating) and flies the same
  closed loop on the sinusoid as the Python block does.
"""

from __future__ import annotations

import ctypes
import zlib
from pathlib import Path

import numpy as np
import pytest
from test_codegen import build, random_inputs, run_c, run_python

import robustpi as rp
from robustpi.controllers.surfaces import reference_names
from robustpi.design import DesignSpec, design

SPEC = Path(__file__).parents[1] / "examples" / "specs" / "chain6.toml"
G = rp.RobustPIGains(2, 0.4, 50, 2, 1.2, rp.Gamma(rp.TANH, 1, 0.5, 0.5))


def lams(n: int) -> np.ndarray:
    return np.real(np.poly(-np.arange(1.0, n)))[1:][::-1].copy()


@pytest.fixture(scope="module")
def chain6():
    spec = DesignSpec.from_toml(SPEC)
    return spec, design(spec)


def test_reference_names_of_the_generator_and_the_controller():
    ref = rp.reference.sinusoid(0.2, 0.5, order=6)
    ctrl = rp.controllers.chain_pi(G, lams(6), (1.0, 0.2), reference=True)
    assert tuple(ref.output_labels) == reference_names(6)
    assert ctrl.input_labels == [f"x{i}" for i in range(1, 7)] + list(reference_names(6))
    casc = rp.controllers.cascade_pi(G, [0.84, 1.91, 1.61], (1.0, 0.1), reference=True)
    assert casc.input_labels[4:] == ["r", "dr", "ddr", "d3r", "d4r"]
    # the generator's derivatives are the derivatives (finite differences of the one below)
    t, h = 1.3, 1e-5
    y = [np.asarray(ref.output(tt, [], []), dtype=float) for tt in (t - h, t, t + h)]
    assert np.allclose((y[2][:-1] - y[0][:-1]) / (2 * h), y[1][1:], rtol=1e-6, atol=1e-9)
    with pytest.raises(ValueError, match="'reference'"):
        rp.controllers.chain_pi(G, lams(3), (1.0, 0.2), reference="yes")
    with pytest.raises(ValueError, match="'order'"):
        rp.reference.sinusoid(order=-1)


@pytest.mark.parametrize("form", ["cancel", "printed"])
@pytest.mark.parametrize("n", [2, 4, 6])
def test_zero_reference_is_bit_identical_to_regulation(n, form):
    reg = rp.controllers.chain_pi(G, lams(n), (1.0, 0.2), form=form)
    trk = rp.controllers.chain_pi(G, lams(n), (1.0, 0.2), form=form, reference=True)
    rng = np.random.default_rng(n)
    x = rng.normal(size=(n, 500))
    z = rng.normal(size=(1, 500))
    u_reg = np.vstack([x])
    u_trk = np.vstack([x, np.zeros((n + 1, 500))])
    assert np.array_equal(reg.outfcn(0.0, z, u_reg, reg.params),
                          trk.outfcn(0.0, z, u_trk, trk.params))
    assert np.array_equal(reg.updfcn(0.0, z, u_reg, reg.params),
                          trk.updfcn(0.0, z, u_trk, trk.params))


def _tracking_loop(spec, d, form: str = "cancel"):
    g = d.gains
    ctrl = rp.controllers.chain_pi(g, d.controller.info.lams,
                                   (d.controller.params["ctrl.rho0"],
                                    d.controller.params["ctrl.rho1"]),
                                   form=form, reference=True)
    return ctrl


def test_order6_chain_tracks_a_sinusoid(chain6):
    """Continuous time: e1 = x1 - r and sigma go to a small band on r = 0.2 sin(0.5 t)."""
    spec, d = chain6
    ctrl = _tracking_loop(spec, d)
    ref = rp.reference.sinusoid(0.2, 0.5, order=6)
    states = list(spec.plant.states)
    loop = rp.interconnect([d.plant, ctrl, ref], inplist=[],
                           outlist=[f"plant.{s}" for s in states] + ["ref.r"],
                           outputs=states + ["r"])
    t = np.linspace(0.0, 30.0, 3001)
    x0 = [spec.plant.initial[s] for s in states]
    res = rp.simulate(loop, t, initial_state=[*x0, 0.0])
    x, r = res.outputs[:6], res.outputs[6]
    rs = np.array([np.asarray(ref.output(tt, [], []), dtype=float) for tt in t]).T
    e = x - rs[:6]
    sigma = e[5] + sum(lam * e[i] for i, lam in enumerate(ctrl.info.lams))
    late = t >= 20.0
    print(f"order-6 tracking: max |e1| = {np.max(np.abs(e[0, late])):.3g}, "
          f"max |sigma| = {np.max(np.abs(sigma[late])):.3g} after 20 s")
    assert np.max(np.abs(e[0, late])) < 0.02 * 0.2 * 10  # within 20 % of the amplitude...
    assert np.max(np.abs(e[0, late])) < 0.1 * np.max(np.abs(r[late]))  # ...and of |r|
    assert np.max(np.abs(sigma[late])) < 0.02


CASES = [(n, form, method) for n in (3, 6) for form in ("cancel", "printed")
         for method in ("explicit", "implicit", "estimate")]


@pytest.mark.parametrize(("n", "form", "method"), CASES)
def test_tracking_c_agrees_with_python(tmp_path, n, form, method):
    ctrl = rp.controllers.chain_pi(G, lams(n), (1.0, 0.2), form=form, reference=True)
    d = rp.digital.discretize(ctrl, 0.01, "explicit" if method == "explicit" else "implicit",
                              b_hat=0.8, u_limits=20.0, estimate_disturbance=method == "estimate")
    name = f"trk{n}_{form}_{method}"
    lib = build(d, tmp_path, name)
    seed = zlib.crc32(name.encode())
    U = random_inputs(np.random.default_rng(seed), 2000, 5, d.ninputs)
    got, status = run_c(lib, name, U, 1)
    want = run_python(d, U)
    assert np.all(status == 0)
    rel = np.abs(got - want) / np.maximum(np.abs(want), 1e-2)
    assert np.max(rel) <= 1e-12, np.max(rel)
    assert "p->lam1 * (i_x1 - i_r)" in (tmp_path / f"{name}.c").read_text()  # sigma on e


@pytest.mark.slow
def test_tracking_c_flies_the_closed_loop(tmp_path, chain6):
    """The compiled tracking controller (implicit, 200 Hz) on the order-6 chain and the Python
    block give the same trajectory (plant by RK4 between samples, u held)."""
    spec, dd = chain6
    ctrl = _tracking_loop(spec, dd)
    d = rp.digital.discretize(ctrl, 0.005, "implicit", b_hat=1.0)
    lib = build(d, tmp_path, "trkloop")
    ref = rp.reference.sinusoid(0.2, 0.5, order=6)
    plant, P = dd.plant, dict(dd.plant.params)
    state = (ctypes.c_double * 1)(0.0)
    params = ctypes.c_void_p.in_dll(lib, "trkloop_default_params")
    uc = (ctypes.c_double * 1)()

    def c_step(k, inp):
        arr = (ctypes.c_double * inp.size)(*inp)
        assert lib.trkloop_step(state, ctypes.byref(params), arr, uc) == 0
        return uc[0]

    z = np.zeros(1)

    def py_step(k, inp):
        nonlocal z
        u = float(d.outfcn(0.0, z, inp, d.params)[0])
        z = np.asarray(d.updfcn(0.0, z, inp, d.params)).reshape(1)
        return u

    def fly(step, K=1200, Ts=0.005, sub=4):
        x = np.array([spec.plant.initial[s] for s in spec.plant.states], dtype=float)
        out = []
        for k in range(K):
            t = k * Ts
            r = np.asarray(ref.output(t, [], []), dtype=float)
            u = step(k, np.r_[x, r])
            out.append(np.r_[t, x, u])
            h = Ts / sub
            for j in range(sub):
                tj = t + j * h
                f = plant.updfcn
                k1 = f(tj, x, [u], P)
                k2 = f(tj + h / 2, x + h / 2 * k1, [u], P)
                k3 = f(tj + h / 2, x + h / 2 * k2, [u], P)
                k4 = f(tj + h, x + h * k3, [u], P)
                x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return np.array(out)

    a, b = fly(c_step), fly(py_step)
    assert np.max(np.abs(a - b)) <= 1e-9 * (1 + np.max(np.abs(b)))
    t = a[:, 0]
    rs = np.array([np.asarray(ref.output(tt, [], []), dtype=float) for tt in t])
    e = a[:, 1:7] - rs[:, :6]
    sigma = e[:, 5] + e[:, :5] @ np.asarray(ctrl.info.lams)
    assert np.max(np.abs(sigma[t >= 3.0])) < 0.05  # on the tracking surface
