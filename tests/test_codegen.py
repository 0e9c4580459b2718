"""Generated C (robustpi.codegen.export_c): compiles warning-free, agrees with the Python block."""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import zlib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import robustpi as rp
import robustpi.codegen as cg
from robustpi import controllers as C
from robustpi.digital import discretize, levant_differentiator
from robustpi.paper.example2 import GAINS

CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", "-shared", "-fPIC"]
G1 = rp.RobustPIGains(kp=3, kd=1, L=50, M1=3, M2=2, gamma=rp.Gamma(rp.TANH, 1.0, 1.0, 0.5))
G_ALG = G1.replace(gamma=rp.Gamma(rp.ALGEBRAIC, 1.0, 0.0, 1.0))


def blocks() -> dict[str, object]:
    """One block of each family and surface (built fresh: blocks are mutable objects)."""
    return {
        "pend": C.sliding_pi(GAINS, 1.0, C.example_rho_l, form="example", reference=True),
        "p23": C.sliding_pi(GAINS, 1.0, (2.0, 0.5), form="paper23"),
        "rpi": C.robust_pi(G1, reference=True),
        "casc": C.cascade_pi(G_ALG, [0.84, 1.91, 1.61], (1.0, 0.1)),
        "smc": C.sign_smc(2.0),
        "bl": C.boundary_layer_smc(2.0, 0.1, variable="sigma", lam=1.0),
        "lpi": C.linear_pi(2.0, 1.0),
        "st": C.super_twisting(2.0, 1.5),
        "tw": C.twisting(3.0, 1.0, reference=True),
        "diff": levant_differentiator(5.0),
    }


def compiler() -> str:
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        pytest.fail("no C compiler (cc, gcc or clang) on PATH: the generated C cannot be checked")
    return cc


DRIVER = """
#include "{name}.h"
void {name}_run(int N, int K, const {name}_real *in, {name}_real *out, int *status)
{{
    int n, k;
    for (n = 0; n < N; ++n) {{
        {name}_state s;
        const {name}_params p = {name}_default_params;
        {name}_init(&s);
        for (k = 0; k < K; ++k) {{
            const size_t i = (size_t)n * (size_t)K + (size_t)k;
            status[i] = {name}_step(&s, &p, in + i * {name_u}_NUM_INPUTS,
                                    out + i * {name_u}_NUM_OUTPUTS);
        }}
    }}
}}
"""


def build(d, tmp: Path, name: str, real: str = "double") -> ctypes.CDLL:
    """export_c, compile with the strict flags (the generated file alone, then with a driver)."""
    cc = compiler()
    h, c = cg.export_c(d, tmp, name=name, real=real)
    alone = subprocess.run([cc, *CFLAGS, str(c), "-o", str(tmp / f"{name}_alone.so"), "-lm"],
                           capture_output=True, text=True)
    assert alone.returncode == 0, alone.stderr
    drv = tmp / f"{name}_driver.c"
    drv.write_text(DRIVER.format(name=name, name_u=name.upper()))
    res = subprocess.run([cc, *CFLAGS, f"-I{tmp}", str(c), str(drv), "-o", str(tmp / f"{name}.so"),
                          "-lm"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    return ctypes.CDLL(str(tmp / f"{name}.so"))


def run_c(lib, name, U: np.ndarray, nout: int,
          real: str = "double") -> tuple[np.ndarray, np.ndarray]:
    """U (N, K, m) -> outputs (N, K, nout) and statuses (N, K) (NAME_real = ``real``)."""
    N, K, _ = U.shape
    dtype, ctype = (np.float64, ctypes.c_double) if real == "double" else (np.float32,
                                                                            ctypes.c_float)
    U = np.ascontiguousarray(U, dtype=dtype)
    out = np.zeros((N, K, nout), dtype=dtype)
    status = np.zeros((N, K), dtype=np.intc)
    dp = ctypes.POINTER(ctype)
    getattr(lib, f"{name}_run")(ctypes.c_int(N), ctypes.c_int(K), U.ctypes.data_as(dp),
                                out.ctypes.data_as(dp),
                                status.ctypes.data_as(ctypes.POINTER(ctypes.c_int)))
    return out, status


def run_python(d, U: np.ndarray) -> np.ndarray:
    """The discrete block on N sequences at once (broadcasting over the sample axis)."""
    N, K, _ = U.shape
    x = np.zeros((d.nstates, N))
    out = np.zeros((N, K, d.noutputs))
    for k in range(K):
        t = k * d.dt
        u = U[:, k, :].T
        out[:, k, :] = np.asarray(d.outfcn(t, x, u, d.params)).reshape(d.noutputs, N).T
        if d.nstates:
            x = np.asarray(d.updfcn(t, x, u, d.params)).reshape(d.nstates, N)
    return out


def random_inputs(rng, N: int, K: int, m: int) -> np.ndarray:
    """Magnitudes log-uniform in [1e-4, 1], random signs."""
    return rng.choice([-1.0, 1.0], size=(N, K, m)) * 10.0 ** rng.uniform(-4, 0, size=(N, K, m))


CASES = [(k, m) for k in blocks() for m in ("explicit", "implicit")
         if not (k in ("st", "tw") and m == "implicit")]
CASES += [(k, "implicit+estimate") for k in ("pend", "p23", "rpi", "casc")]
# the delay-compensated implicit law, (D1)-(D2) and with the estimate (D1')-(D2')
CASES += [(k, f"implicit+{f}") for k in ("pend", "p23", "rpi", "casc")
          for f in ("delay", "estimate+delay")]


@pytest.mark.parametrize(("key", "method"), CASES)
def test_c_agrees_with_python(tmp_path, key, method):
    """>= 10^4 random input sequences: C (double) equals the Python block to 1e-12 relative."""
    est = "+estimate" in method
    delay = (0.5 if key == "rpi" else 1.0) if method.endswith("+delay") else 0.0
    d = discretize(blocks()[key], 0.01, method.split("+")[0], b_hat=0.8,
                   u_limits=None if key == "diff" else 20.0, estimate_disturbance=est,
                   delay=delay)
    assert d.discretization.compensated == (delay > 0)
    method = method.replace("+", "_").replace("estimate", "e").replace("delay", "d")
    name = f"c_{key}_{method}"
    lib = build(d, tmp_path, name)
    rng = np.random.default_rng(zlib.crc32(f"{key}-{method}".encode()))
    U = random_inputs(rng, 10_000, 6, d.ninputs)
    got, status = run_c(lib, name, U, d.noutputs)
    want = run_python(d, U)
    assert np.all(status == 0)
    # relative error, |u| floored at 1e-2: u is a sum of O(1) terms (-kp*rho*P, S_M2[z], ff)
    # that cancel to ~1e-5 in some random samples, where both sides differ by an ulp of them
    scale = np.maximum(np.abs(want), 1e-2)
    rel = np.abs(got - want) / scale
    assert np.max(rel) <= 1e-12, (np.max(rel), np.unravel_index(np.argmax(rel), rel.shape))


def test_float_variant_compiles_and_agrees(tmp_path):
    """real='float': compiles warning-free and agrees to float precision."""
    d = discretize(blocks()["pend"], 0.01, "implicit", b_hat=0.8)
    lib = build(d, tmp_path, "pend_f", real="float")
    U = random_inputs(np.random.default_rng(1), 2000, 5, 5)
    got, status = run_c(lib, "pend_f", U, 1, real="float")
    want = run_python(d, U)
    assert np.all(status == 0)
    # float carries ~7 digits, and the proportional path amplifies input rounding by
    # kp*L*gamma'(0) ~ 2300 over |s| ~ 1e-4: compare with the scale kp*M1 of u
    assert np.max(np.abs(got - want)) < 1e-5 * GAINS.kp * GAINS.M1
    assert "typedef float pend_f_real;" in (tmp_path / "pend_f.h").read_text()


def test_header_interface_and_includes(tmp_path):
    """Only <math.h> and <stddef.h>; no heap; the interface of the issue; no mutable globals."""
    d = discretize(blocks()["pend"], 0.01, "implicit", b_hat=0.8)
    h, c = cg.export_c(d, tmp_path, name="ctl")
    text = h.read_text() + c.read_text()
    includes = {line.split()[1] for line in text.splitlines() if line.startswith("#include")}
    assert includes == {"<math.h>", "<stddef.h>", '"ctl.h"'}
    for banned in ("malloc", "calloc", "free(", "static double", "static float"):
        assert banned not in text
    for decl in ("} ctl_params;", "} ctl_state;", "extern const ctl_params ctl_default_params;",
                 "size_t ctl_state_size(void);", "void ctl_init(ctl_state *s);",
                 "int ctl_check_params(const ctl_params *p);",
                 "int ctl_step(ctl_state *s, const ctl_params *p, const ctl_real *in, "
                 "ctl_real *u);"):
        assert decl in text


def test_status_codes(tmp_path):
    """Non-finite input -> status 2; a too-small iteration bound -> status 1 (Python raises)."""
    d = discretize(blocks()["rpi"], 0.01, "implicit", max_iter=1)
    lib = build(d, tmp_path, "bound1")
    U = np.array([[[0.003, 0.0, 0.0]]])
    _, status = run_c(lib, "bound1", U, 1)
    assert status[0, 0] == cg.STATUS["NO_CONVERGENCE"]
    with pytest.raises(rp.digital.ImplicitSolveError, match="did not converge within 1"):
        d.outfcn(0.0, np.zeros(1), U[0, 0], d.params)
    _, status = run_c(lib, "bound1", np.array([[[np.nan, 0.0, 0.0]]]), 1)
    assert status[0, 0] == cg.STATUS["NONFINITE_INPUT"]


def test_refuses_what_has_no_c_form(tmp_path):
    """Custom callables are refused with a ValueError that says why; bad names too."""
    custom = C.sliding_pi(GAINS, 1.0, lambda e1, e2, p: 2.0 if e1 > 0 else 1.0, reference=True)
    d = discretize(custom, 0.01, "implicit")
    with pytest.raises(ValueError, match=r"rho_p \(rho_l, rho_u\) does not trace .*<lambda> "
                                         r"\(test_codegen.py:\d+\): bool\(\)"):
        cg.export_c(d, tmp_path)
    ok = discretize(blocks()["pend"], 0.01)
    with pytest.raises(ValueError, match="'name' must be a C identifier"):
        cg.export_c(ok, tmp_path, name="1bad")
    with pytest.raises(ValueError, match="'real'"):
        cg.export_c(ok, tmp_path, real="long double")
    with pytest.raises(ValueError, match="'discrete_ctrl'"):
        cg.export_c(blocks()["pend"], tmp_path)


def _closed_loop(step, T: float = 6.0, Ts: float = 0.01) -> np.ndarray:
    """Example 2's pendulum (nominal) under a sampled controller step(k, inputs) -> u.

    The plant is integrated by scipy (LSODA) between samples with u held.
    """
    plant = rp.plants.pendulum_dc_motor()
    P = dict(plant.params)
    x = np.array([0.5, 0.0])
    traj = []
    for k in range(int(round(T / Ts))):
        t = k * Ts
        u = step(k, np.array([x[0], x[1], np.sin(t), np.cos(t), -np.sin(t)]))
        traj.append([t, x[0], x[1], u])
        sol = solve_ivp(lambda tt, xx, u=u: plant.updfcn(tt, xx, [u], P), (t, t + Ts), x,
                        method="LSODA", rtol=1e-10, atol=1e-12)
        assert sol.success
        x = sol.y[:, -1]
    return np.array(traj)


@pytest.mark.parametrize("method", ["implicit", "explicit"])
def test_closed_loop_example2_at_100hz(tmp_path, method):
    """The compiled controller flies Example 2 at 100 Hz exactly as the Python block does."""
    d = discretize(blocks()["pend"], 0.01, method, b_hat=0.8)
    lib = build(d, tmp_path, "loop")
    lib.loop_step.restype = ctypes.c_int
    state = (ctypes.c_double * 1)(0.0)
    params = ctypes.c_void_p.in_dll(lib, "loop_default_params")
    uc = (ctypes.c_double * 1)()

    def c_step(k, inp):
        arr = (ctypes.c_double * 5)(*inp)
        assert lib.loop_step(state, ctypes.byref(params), arr, uc) == 0
        return uc[0]

    z = np.zeros(1)

    def py_step(k, inp):
        nonlocal z
        u = float(d.outfcn(k * 0.01, z, inp, d.params)[0])
        z = np.asarray(d.updfcn(k * 0.01, z, inp, d.params)).reshape(1)
        return u

    # the explicit loop amplifies a rounding difference ~17x per sample (Ts*slope*b ~ 18.6 >> 2),
    # so it agrees only because the C repeats the operation order of robustpi.laws
    T = 6.0 if method == "implicit" else 0.5
    a, b = _closed_loop(c_step, T), _closed_loop(py_step, T)
    assert np.max(np.abs(a - b)) <= 1e-9 * (1 + np.max(np.abs(b)))
    if method == "implicit":
        sigma = (a[:, 1] - np.sin(a[:, 0])) + (a[:, 2] - np.cos(a[:, 0]))
        assert np.max(np.abs(sigma[a[:, 0] >= 3])) < 0.02
