"""The chain controller of any order: C export, the sampled-data check, ``robustpi export-c``.

* The C of ``chain_pi`` (orders 2, 3, 6, 8 and 20, forms "cancel" and "printed", explicit and
  implicit, and the implicit form with the disturbance estimate), compiled with the strict
  flags, equals the Python discrete block on 10^4 random input sequences to 1e-12 relative
  (as tests/test_codegen.py does for the other blocks).
* ``tuning.sampling_check`` with the chain's slopes: the exact linearised sampled loop of order
  n + 1 (zero-order hold of the whole chain) loses stability within 1 % of the Ts_max it reports.
* The sampled-data loop of examples/specs/chain6.toml at 1 kHz (explicit) and 200 Hz (implicit)
  keeps |sigma| within the bound that sampling_check reports, over the 16 corners of the
  uncertainty box and random plants.
* ``robustpi export-c examples/specs/chain6.toml --Ts 0.001`` exits 0 and writes C that compiles.
"""

from __future__ import annotations

import shutil
import subprocess
import zlib
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sl
from hypothesis import assume, given
from hypothesis import strategies as st
from test_codegen import CFLAGS, build, random_inputs, run_c, run_python

import robustpi as rp
from robustpi.cli.main import main
from robustpi.design import DesignSpec, design

SPEC = Path(__file__).parents[1] / "examples" / "specs" / "chain6.toml"
SIGMOIDS = (rp.ARCTAN, rp.TANH, rp.ALGEBRAIC)


def lams_from_poles(poles: np.ndarray) -> np.ndarray:
    """(lam_1, ..., lam_(n-1)) of s^(n-1) + lam_(n-1) s^(n-2) + ... + lam_1 with these roots."""
    return np.real(np.poly(poles))[1:][::-1].copy()


def random_chain(n: int, form: str, seed: int):
    """A chain_pi block of order n: random real poles of A_lam, rho_l, gains and sigmoid."""
    rng = np.random.default_rng(seed)
    lo, hi = (0.5, 1.5) if n > 10 else (0.3, 2.5)
    lams = lams_from_poles(-rng.uniform(lo, hi, n - 1))
    gains = rp.RobustPIGains(kp=rng.uniform(0.5, 3), kd=rng.uniform(0.05, 0.5),
                             L=rng.uniform(50, 300), M1=rng.uniform(1, 3), M2=rng.uniform(0.3, 1),
                             gamma=rp.Gamma(SIGMOIDS[seed % 3], 1.0, rng.uniform(0, 1), 0.5))
    rho_l = (rng.uniform(0.5, 2), rng.uniform(0, 3))
    return rp.controllers.chain_pi(gains, lams, rho_l, form=form)


CASES = [(n, form, method) for n in (2, 3, 6, 8) for form in ("cancel", "printed")
         for method in ("explicit", "implicit")]
CASES += [(20, "cancel", "implicit"), (6, "printed", "implicit+estimate")]


@pytest.mark.parametrize(("n", "form", "method"), CASES)
def test_chain_c_agrees_with_python(tmp_path, n, form, method):
    """10^4 random input sequences: the C step (double) equals the discrete block to 1e-12."""
    seed = zlib.crc32(f"chain-{n}-{form}-{method}".encode())
    d = rp.digital.discretize(random_chain(n, form, seed), 0.01, method.removesuffix("+estimate"),
                              b_hat=0.8, u_limits=20.0,
                              estimate_disturbance=method.endswith("+estimate"))
    name = f"chain{n}_{form}_{method.replace('implicit+estimate', 'estimate')}"
    lib = build(d, tmp_path, name)
    U = random_inputs(np.random.default_rng(seed), 10_000, 6, n)
    got, status = run_c(lib, name, U, 1)
    want = run_python(d, U)
    assert np.all(status == 0)
    # as in test_codegen: |u| floored at 1e-2 (u is a sum of O(1) terms that can cancel)
    rel = np.abs(got - want) / np.maximum(np.abs(want), 1e-2)
    assert np.max(rel) <= 1e-12, (np.max(rel), np.unravel_index(np.argmax(rel), rel.shape))
    text = (tmp_path / f"{name}.c").read_text()
    assert f"i_x{n} + p->lam1 * i_x1" in text  # sigma of the chain of order n
    assert ("-(p->lam1 * i_x2" in text) == (form == "cancel")  # -K_lam x fed forward or not


def test_chain_export_takes_a_callable_rho_l(tmp_path):
    """A numpy rho_l(x) is traced into the C (no rho0, rho1 fields) and agrees with Python."""
    g = rp.RobustPIGains(2, 0.4, 50, 2, 1.2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    ctrl = rp.controllers.chain_pi(g, [2.0, 3.0], lambda x: 1.5 + 0.5 * np.sum(x * x, axis=0))
    d = rp.digital.discretize(ctrl, 0.01, "implicit", u_limits=20.0)
    lib = build(d, tmp_path, "chain_rho")
    U = random_inputs(np.random.default_rng(3), 2000, 4, 3)
    got, status = run_c(lib, "chain_rho", U, 1)
    want = run_python(d, U)
    assert np.all(status == 0)
    assert np.max(np.abs(got - want) / np.maximum(np.abs(want), 1e-2)) <= 1e-12
    text = (tmp_path / "chain_rho.c").read_text()
    assert "rho0" not in text and "1.5 + 0.5 * " in text


def sampled_radius(Ts: float, lams: np.ndarray, gains, rho0: float, b: float,
                   cancel: bool) -> float:
    """Spectral radius of the explicit sampled chain loop linearised at x = 0, z = 0.

    The chain x' = A x + b e_n u with u held over [kTs, (k+1)Ts) (exact ZOH: expm of the
    augmented matrix) and the explicit law u_k = -cancel*K_lam x_k + rho0*(-kp*L*gamma'(0)*
    sigma_k + z_k), z_(k+1) = z_k - Ts*kd*rho0*L*gamma'(0)*sigma_k (rho_l = rho0 at x = 0).
    """
    n = lams.size + 1
    A = np.diag(np.ones(n - 1), 1)
    B = np.zeros((n, 1))
    B[-1, 0] = b
    M = sl.expm(np.block([[A, B], [np.zeros((1, n + 1))]]) * Ts)
    Phi, Gam = M[:n, :n], M[:n, n:]
    slope0 = gains.L * float(gains.gamma.derivative(0.0))
    C = np.r_[lams, 1.0][None, :]
    K = np.r_[0.0, lams][None, :]
    Fx = -rho0 * gains.kp * slope0 * C - (K if cancel else 0.0 * K)
    closed = np.block([[Phi + Gam @ Fx, rho0 * Gam],
                       [-Ts * gains.kd * rho0 * slope0 * C, np.ones((1, 1))]])
    return float(np.max(np.abs(np.linalg.eigvals(closed))))


@given(n=st.integers(2, 8), cancel=st.booleans(), seed=st.integers(0, 2**32 - 1),
       b=st.floats(0.5, 1.5), rho0=st.floats(0.5, 2.0), kp=st.floats(0.5, 3.0),
       L=st.floats(50.0, 500.0), kd=st.floats(0.01, 0.5))
def test_sampling_check_predicts_the_sampled_chain(n, cancel, seed, b, rho0, kp, L, kd):
    """Ts_max of sampling_check(lams=, form=) is where the exact sampled chain loop loses
    stability, to 1 %, for lam_(n-1)*Ts_max < 0.1 and Ts_max*kd/kp < 0.01 (module docstring of
    robustpi.tuning.sampling: the effective input gain of sigma is b; the corrections are
    second order there). Real poles of A_lam in [-3, -0.3]."""
    lams = lams_from_poles(-np.random.default_rng(seed).uniform(0.3, 3.0, n - 1))
    g = rp.RobustPIGains(kp=kp, kd=kd, L=L, M1=2.0, M2=1.0,
                         gamma=rp.Gamma(rp.ARCTAN, 1.0, 1.0, 0.5))
    form = "cancel" if cancel else "printed"
    rep = rp.tuning.sampling_check(g, 1e-3, (b, b), rho=rho0, lams=lams, form=form)
    ts_max = rep["Ts_max (explicit) [s]"]
    # ts_max = 0: the loop is not stable at any Ts (the exact check says so); nothing to bracket
    assume(0 < ts_max and lams[-1] * ts_max < 0.1 and ts_max * kd / kp < 0.01)
    assert sampled_radius(0.99 * ts_max, lams, g, rho0, b, cancel) < 1.0
    assert sampled_radius(1.01 * ts_max, lams, g, rho0, b, cancel) > 1.0
    # and the check itself flips there
    assert rp.tuning.sampling_check(g, 0.99 * ts_max, (b, b), rho=rho0, lams=lams,
                                    form=form).checks[0].ok
    assert not rp.tuning.sampling_check(g, 1.01 * ts_max, (b, b), rho=rho0, lams=lams,
                                        form=form).checks[0].ok


def test_sampling_check_chain_bad_input():
    g = rp.RobustPIGains(1, 0.09, 240, 1.2, 0.6, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    with pytest.raises(ValueError, match="'lams'"):
        rp.tuning.sampling_check(g, 1e-3, lams=[1.0, -2.0])
    with pytest.raises(ValueError, match="'form'"):
        rp.tuning.sampling_check(g, 1e-3, lams=[1.0, 2.0], form="paper")
    with pytest.raises(ValueError, match="rbar"):
        rp.tuning.sampling_check(g, 1e-3, rbar=float("nan"))


@pytest.fixture(scope="module")
def chain6():
    spec = DesignSpec.from_toml(SPEC)
    return spec, design(spec)


@pytest.mark.parametrize(("Ts", "method"), [(1e-3, "explicit"), (5e-3, "implicit")])
def test_chain6_sampled_loop_keeps_the_reported_bound(chain6, Ts, method):
    """chain6.toml with the discrete controller over the 16 corners and 4 random plants:
    max |sigma| over t in [3, 6] s is within the sampled bound of sampling_check (with rho_l at
    the initial state, as export-c takes it), and sampling_check picks the method used."""
    spec, d = chain6
    ctrl = d.controller
    x0 = [spec.plant.initial[s] for s in spec.plant.states]
    rho = ctrl.params["ctrl.rho0"] + ctrl.params["ctrl.rho1"] * float(np.linalg.norm(x0))
    b = spec.plant.b
    rep = rp.tuning.sampling_check(d.gains, Ts, (b.low, b.high), rho=rho, b_hat=1.0,
                                   lams=ctrl.info.lams, form=ctrl.info.form,
                                   rbar=spec.lumped_rbar * b.low)
    assert rep["recommended method"] == method
    bound = rep[f"sampled |s| bound ({method})"]
    dctrl = rp.digital.discretize(ctrl, Ts, method, b_hat=1.0)
    states = list(spec.plant.states)
    loop = rp.interconnect([d.plant, dctrl], inplist=[], outlist=[f"plant.{s}" for s in states],
                           outputs=states)
    unc = d.plant.uncertainty
    corners, rand = unc.vertices(), unc.sample(4, rng=1)
    samples = {k: np.r_[corners[k], rand[k]] for k in corners}
    t = np.linspace(0.0, 6.0, 1201)
    res = rp.simulate(loop, t, initial_state=[*x0, 0.0], samples=samples)
    x = res.outputs  # (n, N, nt)
    sigma = x[-1] + sum(lam * x[i] for i, lam in enumerate(ctrl.info.lams))
    peak = np.max(np.abs(sigma[:, t >= 3.0]), axis=1)
    print(f"chain6 at Ts = {Ts:g} s ({method}): max |sigma| = {peak.max():.3g} "
          f"(bound {bound:.3g}, sigma_bar {rep['(16) bound on |s|, continuous']:.3g})")
    assert np.all(np.isfinite(peak)) and peak.size == 20
    assert np.max(peak) <= bound


def test_export_c_verb_on_the_chain6_spec(tmp_path, capsys):
    """robustpi export-c chain6.toml --Ts 0.001: exit 0, the explicit form, C that compiles."""
    assert main(["export-c", str(SPEC), "--Ts", "0.001", "--out", str(tmp_path),
                 "--name", "chain6"]) == 0
    out = capsys.readouterr().out
    assert "explicit controller at Ts = 0.001 s" in out
    assert "bound on |s| of the sampled loop (s = sigma)" in out
    c_file = tmp_path / "chain6.c"
    assert c_file.exists() and (tmp_path / "chain6.h").exists()
    assert "#define CHAIN6_NUM_INPUTS 6" in (tmp_path / "chain6.h").read_text()
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc, "a C compiler is needed to check the generated code"
    flags = [f for f in CFLAGS if f not in ("-shared", "-fPIC")]
    subprocess.run([cc, *flags, "-c", str(c_file), "-o", str(tmp_path / "chain6.o")],
                   check=True, timeout=60)
