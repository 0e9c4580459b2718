"""Generated C that never lies: the step under hostile inputs and params, with sanitizers.

For every exported form (each controller family and surface, explicit, implicit, the
disturbance-estimating implicit form and the delay-compensated implicit forms, the chain of
order 6 and the Levant differentiator) a
standalone driver compiled with ``-fsanitize=address,undefined`` calls ``NAME_step`` 10^4
times with extreme finite inputs (up to +-DBL_MAX, denormals), NaN and infinities, and with
params that are NaN, infinite, zero, negative or huge. It must hold that:

* a status of 0 (or 1, the implicit solve's iteration bound) comes with a finite u and a finite
  state; a status of 2 or 3 leaves u and the state exactly as they were;
* a non-finite input gives status 2;
* ``NAME_check_params`` is nonzero exactly when the Python block's declared domains (and the
  Hurwitz condition of the slopes) refuse the params;
* with checked params and finite inputs, the C's outcome equals the Python discrete block's
  evaluated from the same state: status 3 exactly where Python's u or next state is not
  finite, and the same u otherwise.
"""

from __future__ import annotations

import shutil
import subprocess
import warnings
import zlib
from pathlib import Path

import numpy as np
import pytest
from test_codegen import blocks

import robustpi as rp
import robustpi.codegen as cg
from robustpi._validation import param_value
from robustpi.digital import discretize

SANITIZE = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O1", "-g",
            "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
            "-fno-omit-frame-pointer"]

DRIVER = r"""
#include <stdio.h>
#include <string.h>
#include "{name}.h"

/* stdin: int32 N, K, nstates; then per sequence NUM_PARAMS reals and K*NUM_INPUTS reals.
   stdout: per sequence int32 check_params; per step int32 status, NUM_OUTPUTS reals of u
   (as held by the caller), nstates reals of the state. */
int main(void)
{{
    int hdr[3], n, k;
    if (fread(hdr, sizeof hdr, 1, stdin) != 1) return 10;
    for (n = 0; n < hdr[0]; ++n) {{
        {name}_params p;
        {name}_state s;
        {name}_real in[{N}_NUM_INPUTS], u[{N}_NUM_OUTPUTS], vals[{N}_NUM_PARAMS + 1];
        int chk, i;
        if ({N}_NUM_PARAMS > 0 &&
            fread(vals, sizeof({name}_real), {N}_NUM_PARAMS, stdin) != {N}_NUM_PARAMS) return 11;
        p = {name}_default_params;
        if ({N}_NUM_PARAMS > 0) memcpy(&p, vals, sizeof p);
        chk = {name}_check_params(&p);
        fwrite(&chk, sizeof chk, 1, stdout);
        {name}_init(&s);
        for (i = 0; i < {N}_NUM_OUTPUTS; ++i) u[i] = ({name}_real)12345;
        for (k = 0; k < hdr[1]; ++k) {{
            int status;
            if (fread(in, sizeof in, 1, stdin) != 1) return 12;
            status = {name}_step(&s, &p, in, u);
            fwrite(&status, sizeof status, 1, stdout);
            fwrite(u, sizeof u, 1, stdout);
            if (hdr[2] > 0) fwrite(&s, sizeof({name}_real), (size_t)hdr[2], stdout);
        }}
    }}
    return 0;
}}
"""


def compiler() -> str:
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        pytest.fail("no C compiler on PATH: the generated C cannot be checked")
    return cc


def build_driver(d, tmp: Path, name: str, real: str) -> Path:
    h, c = cg.export_c(d, tmp, name=name, real=real)
    drv = tmp / f"{name}_drv.c"
    drv.write_text(DRIVER.format(name=name, N=name.upper()))
    exe = tmp / f"{name}_drv"
    res = subprocess.run([compiler(), *SANITIZE, f"-I{tmp}", str(c), str(drv), "-o", str(exe),
                          "-lm"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    return exe


def c_fields(d) -> list[str]:
    """The params struct's fields, in order (the header's typedef)."""
    keys = (["lip", "lam1", "lam0"] if d.info.kind == "levant_differentiator"
            else list(d.info.anatomy.keys))
    if "kappa" in keys and d.params[f"{d.name}.kappa"] in (0.5, 1.0):
        keys.remove("kappa")  # compiled in
    return keys


def hostile_inputs(rng, shape, real: str) -> np.ndarray:
    """Ordinary, large, extreme finite (to +-max), denormal, zero, NaN and +-inf values."""
    big = float(np.finfo(np.float64 if real == "double" else np.float32).max)
    tiny = float(np.finfo(np.float64 if real == "double" else np.float32).smallest_subnormal)
    kind = rng.choice(7, size=shape, p=[0.35, 0.15, 0.2, 0.05, 0.05, 0.1, 0.1])
    sign = rng.choice([-1.0, 1.0], size=shape)
    mag = np.select(
        [kind == 0, kind == 1, kind == 2, kind == 3, kind == 4, kind == 5],
        [10.0 ** rng.uniform(-4, 0, shape), 10.0 ** rng.uniform(1, np.log10(big) / 2, shape),
         big * rng.uniform(1e-3, 1.0, shape), np.full(shape, tiny), np.zeros(shape),
         np.full(shape, np.nan)],
        default=np.inf)
    return sign * mag


def bad_params(rng, defaults: np.ndarray, nseq: int) -> np.ndarray:
    """Per sequence: the defaults (half), or one to three fields NaN, inf, 0, < 0 or huge."""
    P = np.tile(defaults, (nseq, 1))
    choices = np.array([np.nan, np.inf, -np.inf, 0.0, -1.0, -1e-3, 1e300, 1e-300, -1e300])
    for i in range(nseq // 2, nseq):
        idx = rng.choice(defaults.size, size=min(defaults.size, rng.integers(1, 4)),
                         replace=False)
        P[i, idx] = rng.choice(choices, size=idx.size)
    return P


def python_refuses(d, fields: list[str], values: np.ndarray) -> bool:
    """What simulate's param check says: a declared domain or a joint constraint fails."""
    domains = dict(d.info.param_domains or {})
    named = {f"{d.name}.{k}": float(v) for k, v in zip(fields, values, strict=True)}
    try:
        for key, v in named.items():
            param_value(key, v, domains.get(key, "finite"))
    except ValueError:
        return True
    for keys, test, _ in d.info.param_constraints or ():
        vals = {k: named.get(k, d.params[k]) for k in keys}
        if not bool(np.all(test(vals))):
            return True
    return False


def run_driver(exe: Path, P: np.ndarray, U: np.ndarray, nout: int, nx: int, real: str):
    dt = np.float64 if real == "double" else np.float32
    nseq, K, m = U.shape
    blob = [np.array([nseq, K, nx], dtype=np.int32).tobytes()]
    with np.errstate(over="ignore"):  # 1e300 params are inf as floats: refused, as intended
        for i in range(nseq):
            blob += [P[i].astype(dt).tobytes(), U[i].astype(dt).tobytes()]
    res = subprocess.run([str(exe)], input=b"".join(blob), capture_output=True, timeout=120)
    assert res.returncode == 0, res.stderr.decode()[-3000:]
    rec = np.dtype([("status", np.int32), ("u", dt, (nout,)), ("x", dt, (nx,))])
    out = np.frombuffer(res.stdout, dtype=np.uint8)
    chk = np.empty(nseq, dtype=np.int32)
    steps = np.empty((nseq, K), dtype=rec)
    pos, size = 0, rec.itemsize * K
    for i in range(nseq):
        chk[i] = out[pos:pos + 4].view(np.int32)[0]
        steps[i] = out[pos + 4:pos + 4 + size].view(rec)
        pos += 4 + size
    assert pos == out.size
    return chk, steps


def forms():
    out = []
    for key in blocks():
        for method in ("explicit", "implicit", "estimate"):
            if method != "explicit" and key in ("st", "tw"):
                continue
            if method == "estimate" and key not in ("pend", "p23", "rpi", "casc"):
                continue
            out.append((key, method))
    # the delay-compensated implicit law (D1)-(D2) and with the estimate (D1')-(D2')
    out += [(k, "delay") for k in ("pend", "rpi", "casc")]
    out += [(k, "delay_est") for k in ("pend", "p23")]
    return out + [("chain6", "explicit"), ("chain6", "implicit"), ("chain6", "estimate"),
                  ("chain6", "delay_est")]


def make(key: str, method: str):
    if key == "chain6":
        g = rp.RobustPIGains(2, 0.4, 50, 2, 1.2, rp.Gamma(rp.TANH, 1, 0.5, 0.5))
        ctrl = rp.controllers.chain_pi(g, np.real(np.poly(-np.arange(1.0, 6.0)))[1:][::-1],
                                       (1.0, 0.2))
    else:
        ctrl = blocks()[key]
    delay = {"delay": 1.0, "delay_est": 1.0}.get(method, 0.0)
    if key == "rpi" and method == "delay":
        delay = 0.5  # a fractional delay
    return discretize(ctrl, 0.01, "explicit" if method == "explicit" else "implicit",
                      b_hat=0.8, u_limits=None if key in ("diff", "lpi") else 20.0,
                      estimate_disturbance=method in ("estimate", "delay_est"), delay=delay)


def _python_step(d, x: np.ndarray, u: np.ndarray):
    """Python u, next state and "raised ImplicitSolveError" per column (NaN where it raised)."""
    n = u.shape[1]
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        try:
            y = np.asarray(d.outfcn(0.0, x, u, d.params), dtype=float).reshape(d.noutputs, -1)
            xn = (np.asarray(d.updfcn(0.0, x, u, d.params), dtype=float).reshape(d.nstates, -1)
                  if d.nstates else np.zeros((0, n)))
            return y, xn, np.zeros(n, dtype=bool)
        except rp.digital.ImplicitSolveError:
            if n == 1:
                return (np.full((d.noutputs, 1), np.nan), np.full((d.nstates, 1), np.nan),
                        np.ones(1, dtype=bool))
    parts = [_python_step(d, x[:, i:i + 1], u[:, i:i + 1]) for i in range(n)]
    return tuple(np.hstack([p[j] for p in parts]) for j in range(3))


QUICK = {("pend", "implicit", "double"), ("chain6", "estimate", "double"),
         ("lpi", "explicit", "double"), ("pend", "estimate", "float"),
         ("pend", "delay_est", "double"), ("rpi", "delay", "float")}
"""Run in the quick subset; every other form and type (about 8 s each) is marked slow."""


def cases():
    return [pytest.param(k, m, r, marks=() if (k, m, r) in QUICK else pytest.mark.slow)
            for k, m in forms() for r in ("double", "float")]


@pytest.mark.parametrize(("key", "method", "real"), cases())
def test_step_never_lies(tmp_path, key, method, real):
    """10^4 hostile calls of one form's step: the invariants of the module docstring."""
    d = make(key, method)
    name = f"r_{key}_{method}"
    exe = build_driver(d, tmp_path, name, real)
    fields = c_fields(d)
    defaults = np.array([d.params[f"{d.name}.{k}"] for k in fields])
    rng = np.random.default_rng(zlib.crc32(f"{key}-{method}-{real}".encode()))
    nseq, K = 2000, 5  # 10^4 calls
    P = bad_params(rng, defaults, nseq)
    U = hostile_inputs(rng, (nseq, K, d.ninputs), real)
    U[: nseq // 4] = np.clip(U[: nseq // 4], -10, 10)  # a quarter that stays mostly ordinary
    chk, steps = run_driver(exe, P, U, d.noutputs, d.nstates, real)
    status, u, x = steps["status"], steps["u"], steps["x"]

    # check_params agrees with the Python block's declared domains and constraints
    if real == "double":
        want = np.array([python_refuses(d, fields, P[i]) for i in range(nseq)])
        assert np.array_equal(chk != 0, want), np.flatnonzero((chk != 0) != want)[:5]
    assert np.all(chk[: nseq // 2] == 0)  # the exported defaults pass
    # the statuses the header documents, and 1 only where there is a root solve
    allowed = {0, 2, 3} | ({1} if d.info.kind == "robust_pi" and method != "explicit" else set())
    assert set(np.unique(status)) <= allowed
    ok = (status == 0) | (status == 1)
    finite = np.all(np.isfinite(u), axis=-1) & np.all(np.isfinite(x), axis=-1)
    assert np.all(finite[ok]), "status 0/1 with a non-finite u or state"
    # non-finite input -> 2; status 2 or 3 leaves u and the state as they were
    bad_in = ~np.all(np.isfinite(U), axis=-1)
    assert np.all(status[bad_in] == 2) and np.all(status[~bad_in] != 2)
    x0 = np.zeros((nseq, 1, d.nstates), dtype=x.dtype)
    u0 = np.full((nseq, 1, d.noutputs), 12345, dtype=u.dtype)
    x_prev = np.concatenate([x0, x[:, :-1]], axis=1)
    u_prev = np.concatenate([u0, u[:, :-1]], axis=1)
    kept = (status == 2) | (status == 3)
    assert np.array_equal(x[kept], x_prev[kept]) and np.array_equal(u[kept], u_prev[kept])
    assert np.any(status == 3) or key == "diff", "the families should reach status 3"

    if real == "float":
        return
    # outcome against the Python block from the same state (checked params, finite inputs)
    for k in range(K):
        sel = (chk == 0) & ~bad_in[:, k]
        sel &= np.all(P == defaults, axis=1)  # the Python block holds the default params
        if not np.any(sel):
            continue
        xs = x_prev[sel, k].T if d.nstates else np.zeros((0, int(sel.sum())))
        y_py, xn_py, raised = _python_step(d, xs, U[sel, k].T)
        py_ok = np.all(np.isfinite(y_py), axis=0) & np.all(np.isfinite(xn_py), axis=0)
        c_st = status[sel, k]
        # 0 exactly where Python gives a finite u and state; 1 (the iteration bound, a finite
        # u written) only where Python raises ImplicitSolveError; 3 where Python raises or
        # gives a non-finite u or state (a non-finite c or target stops the Python solve)
        py_ok &= ~raised
        agree = py_ok == (c_st == 0)
        assert np.all(agree), (k, np.flatnonzero(~agree)[:5], U[sel, k][~agree][:3])
        assert np.all(raised[c_st == 1])
        both = py_ok & (c_st == 0)
        got, want = u[sel, k][both].T, y_py[:, both]
        scale = np.maximum(np.abs(want), 1e-2)
        assert np.all(np.abs(got - want) <= 1e-9 * scale)
