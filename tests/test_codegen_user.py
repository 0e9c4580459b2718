"""The C export of a user's own callables: traced from the numpy code, or refused with the reason.

* A gain written with numpy ufuncs (sliding_pi's rho_l(e1, e2, p) with a param of its own,
  chain_pi's rho_l(x), robust_pi's rho_u(y) of (19), a baseline's gain) and a user Sigmoid
  exports; the double C equals the Python discrete block to 1e-12 relative on 10^4 random
  input sequences, the float C within the float tolerance of tests/test_codegen.py.
* Random rho_l built from the traced ufuncs (hypothesis) export and agree likewise.
* A rho_l that does not trace (a Python branch on a value, Python math, float()) is refused
  with a ValueError naming the callable and the tracer's reason.
"""

from __future__ import annotations

import math
import tempfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_codegen import build, random_inputs, run_c, run_python

import robustpi as rp
import robustpi.codegen as cg
from robustpi import controllers as C
from robustpi.paper.example2 import GAINS


def my_rho(e1, e2, p):
    """A user's rho_l: smooth in e1, e2, with its own param ``w``."""
    return 1.0 + 0.5 * np.sqrt(e1 * e1 + p["w"] * e2 * e2) + np.tanh(np.abs(e2)) ** 2


def chain_rho(x):
    """A user's rho_l(x) of the chain: x of shape (n,) or (n, N)."""
    return 1.0 + 0.2 * np.linalg.norm(x, axis=0) + 0.1 * np.maximum(np.abs(x[0]), np.abs(x[1]))


SOFT = rp.Sigmoid("soft", lambda x: x / (1.0 + np.abs(x)), lambda v: v / (1.0 - np.abs(v)),
                  lambda x: 1.0 / (1.0 + np.abs(x)) ** 2, 1.0)
"""A user sigmoid (not registered): alpha(x) = x/(1 + |x|)."""


def agree(d, tmp_path, name: str, real: str = "double", N: int = 10_000) -> float:
    """The largest relative difference of the exported C and the Python block."""
    lib = build(d, tmp_path, name, real=real)
    U = random_inputs(np.random.default_rng(zlib.crc32(name.encode())), N, 6, d.ninputs)
    got, status = run_c(lib, name, U, d.noutputs, real=real)
    want = run_python(d, U)
    assert np.all(status == 0)
    return float(np.max(np.abs(got - want) / np.maximum(np.abs(want), 1e-2)))


def user_blocks():
    return {
        "rho_e": C.sliding_pi(GAINS, 1.0, my_rho, form="paper23", reference=True,
                              params={"w": 2.0}),
        "rho_x": C.chain_pi(rp.RobustPIGains(2, 0.4, 50, 2, 1.2, rp.Gamma(rp.TANH, 1, 0.5, 0.5)),
                            [2.0, 3.0], chain_rho),
        "soft": C.robust_pi(GAINS.replace(gamma=rp.Gamma(SOFT, 1.0, 0.2, 0.75)), reference=True),
        "rho_u": C.robust_pi(GAINS, rho_u=lambda y: 1.0 + np.abs(y) + 0.5 * y ** 2),
    }


@pytest.mark.parametrize("key", ["rho_e", "rho_x", "soft", "rho_u"])
@pytest.mark.parametrize("method", ["explicit", "implicit"])
def test_user_callable_exports_and_agrees(tmp_path, key, method):
    d = rp.digital.discretize(user_blocks()[key], 0.01, method, b_hat=0.8, u_limits=20.0)
    assert agree(d, tmp_path, f"u_{key}_{method[:3]}") <= 1e-12
    text = (tmp_path / f"u_{key}_{method[:3]}.c").read_text()
    if key == "rho_e":  # the user's param is a field, set from the block's params
        assert "p->w" in text and "2.0 /* w */" in text
    if key == "soft":  # kappa = 0.75 is not compiled in: a field, and pow
        assert "p->kappa" in text and "pow(" in text


def _gain(sig, p):
    """A baseline's state-dependent gain g(signals, p)."""
    return 1.0 + 0.5 * np.hypot(sig["x1"], sig["x2"]) + np.abs(sig["x2"]) ** 1.5


BASELINES = {
    "smc": lambda: C.sign_smc(2.0, variable="sigma", lam=1.0, gain=_gain),
    "bl": lambda: C.boundary_layer_smc(2.0, 0.1, variable="sigma", lam=1.0, gain=_gain),
    "lpi": lambda: C.linear_pi(2.0, 1.0, variable="sigma", lam=1.0, gain=_gain),
    "st": lambda: C.super_twisting(2.0, 1.5, variable="sigma", lam=1.0, gain=_gain),
    "tw": lambda: C.twisting(3.0, 1.0, gain=_gain),
}


@pytest.mark.parametrize(("key", "method"), [(k, m) for k in BASELINES
                                             for m in ("explicit", "implicit")
                                             if not (k in ("st", "tw") and m == "implicit")])
def test_baseline_with_a_gain_exports_and_agrees(tmp_path, key, method):
    """A baseline's law, rate and gain callable are traced: u = g*law + ff, dx = g*rate."""
    d = rp.digital.discretize(BASELINES[key](), 0.01, method, b_hat=0.8, u_limits=20.0)
    assert agree(d, tmp_path, f"g_{key}_{method[:3]}") <= 1e-12
    assert "_real g = 1.0 + 0.5 * hypot(i_x1, i_x2) + " in (
        tmp_path / f"g_{key}_{method[:3]}.c").read_text()


def test_user_callable_float(tmp_path):
    """real='float': the user's rho_l in single precision, within the float tolerance."""
    d = rp.digital.discretize(user_blocks()["rho_e"], 0.01, "implicit", b_hat=0.8)
    lib = build(d, tmp_path, "u_f", real="float")
    U = random_inputs(np.random.default_rng(7), 2000, 5, 5)
    got, status = run_c(lib, "u_f", U, 1, real="float")
    want = run_python(d, U)
    assert np.all(status == 0)
    rho_max = float(np.max(my_rho(U[..., 0] - U[..., 2], U[..., 1] - U[..., 3], {"w": 2.0})))
    # as test_codegen's float test, on the scale kp*M1 of u, times the gain rho_l
    assert np.max(np.abs(got - want)) < 1e-5 * GAINS.kp * GAINS.M1 * rho_max
    assert "double" not in (tmp_path / "u_f.c").read_text()


UNARY = {"abs": np.abs, "tanh": np.tanh, "atan": np.arctan, "bump": lambda v: np.exp(-v * v),
         "root": lambda v: np.sqrt(1.0 + v * v), "cube": lambda v: np.abs(v) ** 1.5,
         "sq": np.square, "inv": lambda v: 1.0 / (1.0 + v ** 2),
         "clip": lambda v: np.clip(v, -0.5, 0.5), "step": lambda v: np.where(v > 0.1, v, 0.1)}
BINARY = {"hypot": np.hypot, "max": np.maximum, "min": np.minimum, "atan2": np.arctan2,
          "mul": np.multiply, "where": lambda a, b: np.where(a < b, b - a, a * b)}


@settings(max_examples=12, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(f=st.sampled_from(sorted(UNARY)), g=st.sampled_from(sorted(UNARY)),
       h=st.sampled_from(sorted(BINARY)), a=st.floats(0.1, 3.0), b=st.floats(0.0, 2.0),
       c=st.floats(0.0, 1.0))
def test_random_rho_exports_and_agrees(tmp_path, f, g, h, a, b, c):
    """rho_l = a + b*|f(e1)| + c*|h(g(e2), e1)|: exports, and the double C agrees to 1e-12."""
    F, G, H = UNARY[f], UNARY[g], BINARY[h]

    def rho(e1, e2, p):
        return a + b * np.abs(F(e1)) + c * np.abs(H(G(e2), e1))

    ctrl = C.sliding_pi(GAINS, 1.0, rho, form="paper23")
    d = rp.digital.discretize(ctrl, 0.01, "implicit", b_hat=0.8, u_limits=20.0)
    name = f"r_{f}_{g}_{h}"
    assert agree(d, Path(tempfile.mkdtemp(dir=tmp_path)), name, N=2000) <= 1e-12


def branchy_rho(e1, e2, p):
    if e2 > 0:  # a Python branch on a value: no trace
        return 1.0 + e2
    return 1.0 - e2


def math_rho(e1, e2, p):
    return 1.0 + math.fabs(e2)  # Python math: float() of the value


@pytest.mark.parametrize(("rho", "reason"), [
    (branchy_rho, r"branchy_rho \(test_codegen_user.py:\d+\): bool\(\) of a traced value"),
    (math_rho, r"math_rho \(test_codegen_user.py:\d+\): float\(\) of a traced value"),
    (lambda e1, e2, p: 1.0 + float(np.abs(e2)), r"<lambda> .*float\(\)"),
])
def test_untraceable_rho_is_refused(tmp_path, rho, reason):
    ctrl = C.sliding_pi(GAINS, 1.0, rho, form="example", reference=True)
    d = rp.digital.discretize(ctrl, 0.01, "implicit")
    with pytest.raises(ValueError, match=r"cannot export this block to C: the path gain rho_p "
                                         r"\(rho_l, rho_u\) does not trace to numpy operations in "
                                         + reason):
        cg.export_c(d, tmp_path)
    assert not list(tmp_path.iterdir())  # nothing written


def test_untraceable_chain_rho_is_refused(tmp_path):
    g = rp.RobustPIGains(2, 0.4, 50, 2, 1.2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    ctrl = C.chain_pi(g, [2.0, 3.0], lambda x: 1.0 + np.asarray(x, dtype=float)[0] ** 2)
    with pytest.raises(ValueError, match=r"rho_p \(rho_l, rho_u\) does not trace .*<lambda>"):
        cg.export_c(rp.digital.discretize(ctrl, 0.01), tmp_path)


def test_untraceable_sigmoid_is_refused(tmp_path):
    odd = rp.Sigmoid("odd", lambda x: np.vectorize(math.atan)(x), np.tan,
                     lambda x: 1.0 / (1.0 + x * x), np.pi / 2)
    ctrl = C.robust_pi(GAINS.replace(gamma=rp.Gamma(odd, 1.0, 0.0, 1.0)))
    with pytest.raises(ValueError, match=r"S_M1\[gamma\(L\*s\)\] with Sigmoid\(odd.*does not "
                                         r"trace .*<lambda> .*float\(\) of a traced value"):
        cg.export_c(rp.digital.discretize(ctrl, 0.01), tmp_path)


def test_a_sigmoid_without_a_traceable_derivative_exports_explicit(tmp_path):
    """alpha' is only needed by the implicit root solve: the explicit form exports without it."""
    half = rp.Sigmoid("half", np.arctan, np.tan, lambda x: 1.0 / (1.0 + math.fabs(x) ** 2),
                      np.pi / 2)
    ctrl = C.robust_pi(GAINS.replace(gamma=rp.Gamma(half, 1.0, 0.0, 1.0)))
    assert agree(rp.digital.discretize(ctrl, 0.01, u_limits=20.0), tmp_path, "half") <= 1e-12
    with pytest.raises(ValueError, match=r"gamma_derivative of Sigmoid\(half.*float\(\)"):
        cg.export_c(rp.digital.discretize(ctrl, 0.01, "implicit"), tmp_path / "imp")


def test_an_operation_without_a_c_form_is_refused(tmp_path):
    """np.remainder traces (Python's modulo) but has no C99 form: refused, naming the output."""
    ctrl = C.sliding_pi(GAINS, 1.0, lambda e1, e2, p: 1.0 + np.remainder(e1, 2.0),
                        form="example")
    with pytest.raises(ValueError, match=r"np.remainder has no C form \(in rho_p, "):
        cg.export_c(rp.digital.discretize(ctrl, 0.01), tmp_path)


def test_a_param_that_is_not_a_c_identifier_is_refused(tmp_path):
    """A user param becomes a field of NAME_params: a C keyword cannot be one."""
    ctrl = C.sliding_pi(GAINS, 1.0, lambda e1, e2, p: 1.0 + p["double"] * np.abs(e2),
                        params={"double": 0.5})
    with pytest.raises(ValueError, match=r"the param 'double' is not a C identifier"):
        cg.export_c(rp.digital.discretize(ctrl, 0.01), tmp_path)
