"""Benchmark of the one simulation front door, :func:`robustpi.simulate`, side by side.

Measured in one run (medians of ``--repeat`` repeats, default 3, and of as many as fill one
second, up to 25, for runs shorter than that), on the same equations:

1. **One adaptive run** (LSODA, rtol 1e-6, atol 1e-9, 10 s, 2001 output times) of Example 1
   (Sec. 2), Example 2 (the pendulum of Sec. 3.3) and the cascade of Sec. 3.2:
   (a) ``control.input_output_response``, (b) a hand-written scipy LSODA right-hand side in
   plain numpy (the same formulas, written inline with scalar math, outputs vectorised over
   time), (c) ``robustpi.simulate``.
2. **One fixed-step run** (h = 1e-4, 10 s, a record at every step) of the double integrator
   x'' = u + 0.5 under OpenSMC's classical SMC (s = c*e + de, u = c*de + k*s + eta*sign(s))
   and its super-twisting law, both discretised as OpenSMC does (u computed once per step
   and held through the RK4 step): (a) OpenSMC 2.0.0's ``Simulator`` (``pip install
   robustpi[bench]``; skipped if absent), (b) a hand-written numpy RK4 loop, (c)
   ``robustpi.simulate`` on ``robustpi.interconnect([plant, controller with dt = h])``.
3. **Ensembles of 1000 samples** with the input gain b and the perturbation amplitude
   uncertain, at the default per-sample error norm: a first-order loop (b in [0.5, 1.5],
   amplitude in [-1, 1]) and a second-order loop (b in [0.6, 1], amplitude in [0, 0.5]);
   per-sample times of ``control.input_output_response`` in a loop (a few samples) and of
   one ``robustpi.simulate(..., samples=...)``, two ways: the engine's default (BDF with a
   clock per sample, compiled by numba when ``robustpi[fast]`` is installed) and the
   lock-step stack (one step size for all samples: the engine's path without numba, with
   ``ROBUSTPI_COMPILED=0``, or for blocks that cannot take one time per sample), with the
   largest state difference from python-control's runs.
4. **Memory** of chunked runs that keep only metrics, as N grows (tracemalloc peak), and of
   runs that keep their traces, against the result they return.
5. **Peers** (``--sections peers``, optional contenders): the two cases of
   ``benchmarks/peers.py`` (a user's first-order plant under the robust PI, the pendulum under
   the sliding PI) at N = 10 to 10^4 against numbalsoda (LSODA from an njit loop, the
   hand-compiled limit) and diffrax (``jit(vmap())`` of Tsit5 and Kvaerno5), CPU time,
   interleaved repeats, medians (one repeat at 10^4), with the machine's load before and
   after; a contender that is not installed is skipped with a line. Run it in a venv that has
   them (``pip install numbalsoda diffrax jax``); it writes ``benchmarks/results/peers.json``.

It prints tables with ratios and writes ``benchmarks/results/simulate.json``. The README's
table is copied from its output. Run: ``python benchmarks/simulate.py [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import control as ct
import numpy as np
import scipy
from scipy.integrate import solve_ivp

import robustpi as rp
from robustpi.paper import cascade as cascade_paper
from robustpi.paper import example1, example2

RTOL, ATOL = 1e-6, 1e-9
T_END = 10.0
NT = 2001


def median_time(fn: Callable[[], Any], repeat: int, min_total: float = 1.0,
                max_repeat: int = 25) -> tuple[float, Any]:
    """Median wall time of ``fn()`` over at least ``repeat`` runs.

    Short runs are repeated until they took ``min_total`` seconds in all (at
    most ``max_repeat`` runs), so that a median of tens of milliseconds is not
    one scheduler hiccup on a busy machine.
    """
    times, out = [], None
    while len(times) < repeat or (sum(times) < min_total and len(times) < max_repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


# -- 1. adaptive single runs ------------------------------------------------------------
def _sat(x: Any, m: float) -> Any:
    """Scalar saturation in the right-hand side, numpy's over arrays for the outputs."""
    return np.clip(x, -m, m) if isinstance(x, np.ndarray) else min(max(x, -m), m)


def _shaped(s: float, p: dict, name: str = "ctrl") -> float:
    """S_M1[gamma(L*s)] with gamma = arctan(.)*(beta0 + beta1 .^2)^kappa, written inline."""
    v = p[f"{name}.L"] * s
    g = np.arctan(v) * (p[f"{name}.beta0"] + p[f"{name}.beta1"] * v * v) ** p[f"{name}.kappa"]
    return _sat(g, p[f"{name}.M1"])


def hand_example1(sys: Any) -> tuple[Callable, Callable]:
    p = dict(sys.params)
    kp, kd, m2, a = p["ctrl.kp"], p["ctrl.kd"], p["ctrl.M2"], p["plant.a"]
    amp, om = p["ref.amplitude"], p["ref.omega"]

    def parts(t: float, x: np.ndarray) -> tuple[float, float, float]:
        y, z = x
        r, dr = amp * np.sin(om * t), amp * om * np.cos(om * t)
        s = _shaped(y - r, p)
        u = -kp * s + _sat(z, m2) + dr
        return u, s, r

    def rhs(t: float, x: np.ndarray) -> list[float]:
        u, s, _ = parts(t, x)
        return [u + a * np.sin(t / 4) + np.sin(x[0]), -kd * s]

    def outputs(t: np.ndarray, X: np.ndarray) -> np.ndarray:
        u, _, r = parts(t, X)
        return np.array([X[0], r, u])

    return rhs, outputs


def hand_example2(sys: Any) -> tuple[Callable, Callable]:
    p = dict(sys.params)
    kp, kd, m2, lam = p["ctrl.kp"], p["ctrl.kd"], p["ctrl.M2"], p["ctrl.lam"]
    b, mgl = p["plant.inv_J"], p["plant.mgl_2j"]
    rm, ra, rf = p["plant.rho_mean"], p["plant.rho_amp"], p["plant.rho_freq"]
    amp, om = p["ref.amplitude"], p["ref.omega"]

    def parts(t: float, x: np.ndarray) -> tuple[float, float, float, float]:
        x1, x2, z = x
        r, dr, ddr = amp * np.sin(om * t), amp * om * np.cos(om * t), -amp * om**2 * np.sin(om * t)
        e1, e2 = x1 - r, x2 - dr
        rho_l = 1.0 + np.abs(e2)
        s = _shaped(lam * e1 + e2, p)
        u = -kp * s * rho_l + _sat(z, m2) + ddr
        return u, s * rho_l, r, dr

    def rhs(t: float, x: np.ndarray) -> list[float]:
        u, srho, _, _ = parts(t, x)
        return [x[1], b * u - mgl * np.sin(x[0]) + rm + ra * np.sin(rf * t), -kd * srho]

    def outputs(t: np.ndarray, X: np.ndarray) -> np.ndarray:
        u, _, r, dr = parts(t, X)
        return np.array([X[0], X[1], r, dr, u])

    return rhs, outputs


def hand_cascade(sys: Any) -> tuple[Callable, Callable]:
    p = dict(sys.params)
    kp, kd, m2 = p["ctrl.kp"], p["ctrl.kd"], p["ctrl.M2"]
    l1, l2, l3 = p["ctrl.lam1"], p["ctrl.lam2"], p["ctrl.lam3"]
    r0, r1 = p["ctrl.rho0"], p["ctrl.rho1"]
    kap, a1, w1, a2, w2 = (p[f"plant.{k}"] for k in ("kappa", "d1_amp", "d1_omega", "d2_amp",
                                                      "d2_omega"))

    def control(x: np.ndarray) -> tuple[float, float]:
        x1, x2, x3, x4, z = x
        s = _shaped(x4 + l1 * x1 + l2 * x2 + l3 * x3, p)
        rho = r0 + r1 * np.sqrt(x1 * x1 + x2 * x2 + x3 * x3 + x4 * x4)
        u = -(l1 * x2 + l2 * x3 + l3 * x4) + rho * (-kp * s + _sat(z, m2))
        return u, rho * s

    def rhs(t: float, x: np.ndarray) -> list[float]:
        u, rs = control(x)
        f = kap * (0.6 * np.sin(x[0]) + 0.8 * np.sin(x[2]))
        return [x[1], x[2] + f + a1 * np.sin(w1 * t), x[3], u + a2 * (0.6 + 0.4 * np.cos(w2 * t)),
                -kd * rs]

    def outputs(t: np.ndarray, X: np.ndarray) -> np.ndarray:
        return np.array([*X[:4], control(X)[0]])

    return rhs, outputs


def adaptive(repeat: int) -> list[dict[str, Any]]:
    des = cascade_paper.design()
    cases = [
        ("Example 1 (Sec. 2)", example1.system(), [example1.Y0, 0.0], hand_example1),
        ("Example 2 (Sec. 3.3)", example2.system(), [0.5, 0.0, 0.0], hand_example2),
        ("cascade (Sec. 3.2)", cascade_paper.system(des), [*cascade_paper.X0, 0.0],
         hand_cascade),
    ]
    t = np.linspace(0.0, T_END, NT)
    rows = []
    for label, sys, x0, hand in cases:
        rhs, outs = hand(sys)

        def by_hand(rhs=rhs, outs=outs, x0=x0):
            sol = solve_ivp(rhs, (0, T_END), x0, method="LSODA", t_eval=t, rtol=RTOL, atol=ATOL)
            return sol.y, outs(t, sol.y)

        t_ct, r_ct = median_time(lambda sys=sys, x0=x0: ct.input_output_response(
            sys, t, 0, x0, solve_ivp_method="LSODA",
            solve_ivp_kwargs={"rtol": RTOL, "atol": ATOL}), repeat)
        t_hand, (x_hand, y_hand) = median_time(by_hand, repeat)
        t_rp, r_rp = median_time(lambda sys=sys, x0=x0: rp.simulate(
            sys, t, initial_state=x0, method="LSODA", rtol=RTOL, atol=ATOL), repeat)
        os.environ["ROBUSTPI_FUSED"] = "0"  # the numpy right-hand side, for the before column
        try:
            t_np, _ = median_time(lambda sys=sys, x0=x0: rp.simulate(
                sys, t, initial_state=x0, method="LSODA", rtol=RTOL, atol=ATOL), repeat)
        finally:
            os.environ.pop("ROBUSTPI_FUSED")
        rows.append({
            "case": label, "python_control_s": t_ct, "hand_s": t_hand, "robustpi_s": t_rp,
            "robustpi_numpy_s": t_np,
            "robustpi_over_hand": t_rp / t_hand, "python_control_over_robustpi": t_ct / t_rp,
            "max_state_diff_vs_python_control": float(np.max(np.abs(r_rp.states - r_ct.states))),
            "max_output_diff_vs_hand": float(np.max(np.abs(r_rp.outputs - y_hand))),
        })
    return rows


# -- 2. fixed-step runs against OpenSMC ---------------------------------------------------
C, K, ETA, K1, K2, D = 10.0, 10.0, 1.1, 15.0, 10.0, 0.5
H = 1e-4


def _plant() -> ct.NonlinearIOSystem:
    return ct.nlsys(lambda t, x, u, p: np.array([x[1], u[0] + D]),
                    lambda t, x, u, p: x, inputs=["u"], outputs=["x1", "x2"],
                    states=["x1", "x2"], name="plant")


def _smc(h: float) -> ct.NonlinearIOSystem:
    def out(t, x, u, p):
        e, de = -u[0], -u[1]
        s = C * e + de
        return np.atleast_1d(C * de + K * s + ETA * np.sign(s))

    return ct.nlsys(None, out, inputs=["x1", "x2"], outputs=["u"], name="ctrl", dt=h)


def _sta(h: float) -> ct.NonlinearIOSystem:
    def surface(u):
        return C * -u[0] - u[1]

    def out(t, x, u, p):
        s = surface(u)
        return np.atleast_1d(C * -u[1] - (-K1 * np.sqrt(np.abs(s)) * np.sign(s) + x[0]))

    def upd(t, x, u, p):
        return np.atleast_1d(x[0] - K2 * np.sign(surface(u)) * h)

    return ct.nlsys(upd, out, inputs=["x1", "x2"], outputs=["u"], states=["z"], name="ctrl",
                    dt=h)


def _hand_fixed(law: str, n: int) -> np.ndarray:
    """Plain numpy RK4 with u held through each step, recording every step."""
    x, z = np.array([1.0, 0.0]), 0.0
    X = np.empty((n + 1, 2))

    def f(x, u):
        return np.array([x[1], u + D])

    for i in range(n + 1):
        X[i] = x
        e, de = -x[0], -x[1]
        s = C * e + de
        if law == "smc":
            u = C * de + K * s + ETA * np.sign(s)
        else:
            u = C * de - (-K1 * np.sqrt(abs(s)) * np.sign(s) + z)
            z -= K2 * np.sign(s) * H
        if i < n:
            k1 = f(x, u)
            k2 = f(x + H / 2 * k1, u)
            k3 = f(x + H / 2 * k2, u)
            k4 = f(x + H * k3, u)
            x = x + H / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return X


def _opensmc(law: str) -> np.ndarray | None:
    try:
        from opensmc.controllers.classical import ClassicalSMC
        from opensmc.plants.double_integrator import DoubleIntegrator
        from opensmc.reaching import SuperTwisting
        from opensmc.simulator import Simulator
    except ImportError:
        return None
    if law == "smc":
        ctrl = ClassicalSMC(c=C, k=K, eta=ETA, J=1.0)
    else:
        ctrl = ClassicalSMC(reaching=SuperTwisting(k1=K1, k2=K2, dt=H), c=C, J=1.0)
        ctrl.surface = None  # keep u_eq = c*de, as the classical law
    sim = Simulator(dt=H, T=T_END, method="rk4")
    res = sim.run(ctrl, DoubleIntegrator(J=1.0), dist_fn=lambda t: np.array([0.0, D]),
                  x0=np.array([1.0, 0.0]))
    return res["x"]


def fixed(repeat: int) -> list[dict[str, Any]]:
    n = int(round(T_END / H))
    t = np.arange(n + 1) * H
    rows = []
    for law, factory, label in (("smc", _smc, "sign SMC"), ("sta", _sta, "super-twisting")):
        loop = rp.interconnect([_plant(), factory(H)], inplist=[],
                               outlist=["plant.x1", "plant.x2", "ctrl.u"])
        x0 = [1.0, 0.0] + ([0.0] if law == "sta" else [])
        t_rp, r_rp = median_time(lambda loop=loop, x0=x0: rp.simulate(
            loop, t, initial_state=x0, method="RK4", step=H), repeat)
        t_hand, x_hand = median_time(lambda law=law: _hand_fixed(law, n), repeat)
        t_smc, x_smc = median_time(lambda law=law: _opensmc(law), repeat)
        row = {"case": f"double integrator, {label}", "hand_s": t_hand, "robustpi_s": t_rp,
               "robustpi_over_hand": t_rp / t_hand,
               "max_diff_vs_hand": float(np.max(np.abs(r_rp.states[:2].T - x_hand)))}
        if x_smc is not None:
            row |= {"opensmc_s": t_smc, "robustpi_over_opensmc": t_rp / t_smc,
                    "max_diff_vs_opensmc": float(np.max(np.abs(r_rp.states[:2].T - x_smc)))}
        rows.append(row)
    return rows


# -- 3. ensembles ---------------------------------------------------------------------------
G1 = rp.RobustPIGains(kp=3, kd=1, L=50, M1=3, M2=2, gamma=rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
G2 = rp.RobustPIGains(kp=5, kd=1, L=60, M1=3, M2=2.78,
                      gamma=rp.Gamma(rp.ARCTAN, 60, 1 / 60**2, 0.5))


def first_order_loop() -> ct.InterconnectedSystem:
    """dy/dt = b*u + a*sin(t) + 0.3*sin(y), b in [0.5, 1.5], a in [-1, 1]."""
    def upd(t, x, u, p):
        return np.atleast_2d(p["plant.b"] * u[0] + p["plant.a"] * np.sin(t) + 0.3 * np.sin(x[0])
                             ).reshape(x.shape)

    plant = ct.nlsys(upd, lambda t, x, u, p: x, inputs=["u"], outputs=["y"], states=["y"],
                     params={"plant.b": 1.0, "plant.a": 0.5}, name="plant")
    return ct.interconnect([plant, rp.controllers.robust_pi(G1)], inplist=[],
                           outlist=["plant.y", "ctrl.u"], outputs=["y", "u"],
                           name="first_order")


def second_order_loop() -> ct.InterconnectedSystem:
    """Plant (21) with b in [0.6, 1] and a disturbance amplitude in [0, 0.5]; sliding PI (23)."""
    plant = rp.plants.second_order(
        lambda x1, x2, t, p: -np.sin(x1) + p["amp"] * np.sin(2 * t), b=0.8,
        params={"amp": 0.25})
    ctrl = rp.controllers.sliding_pi(G2, 1.0, (2.0, 0.0))
    return ct.interconnect([plant, ctrl], inplist=[], outlist=["plant.x1", "plant.x2", "ctrl.u"],
                           name="second_order")


def ensembles(repeat: int, n_ens: int, n_loop: int) -> list[dict[str, Any]]:
    from robustpi.ensemble import _sample_bdf

    rng = np.random.default_rng(0)
    t = np.linspace(0.0, T_END, 201)
    cases = [
        ("first-order, b and amplitude uncertain", first_order_loop(), [0.3, 0.0],
         {"plant.b": rng.uniform(0.5, 1.5, n_ens), "plant.a": rng.uniform(-1, 1, n_ens)}),
        ("second-order, b and amplitude uncertain", second_order_loop(), [0.5, 0.0, 0.0],
         {"plant.b": rng.uniform(0.6, 1.0, n_ens), "plant.amp": rng.uniform(0, 0.5, n_ens)}),
    ]
    variants = ("compiled", "lock_step")  # a clock per sample (numba), one for all
    rows = []
    for label, sys, x0, samples in cases:
        def loop(sys=sys, x0=x0, samples=samples) -> list[np.ndarray]:
            return [ct.input_output_response(
                sys, t, 0, x0, params={key: float(v[k]) for key, v in samples.items()},
                solve_ivp_method="LSODA", solve_ivp_kwargs={"rtol": RTOL, "atol": ATOL}).states
                for k in range(n_loop)]

        t_loop, loop_states = median_time(loop, repeat)
        per_loop = t_loop / n_loop
        row: dict[str, Any] = {"case": label, "n": n_ens, "python_control_per_sample_s": per_loop}
        for name in variants:
            compiled = name == "compiled"
            if compiled and not _sample_bdf.available():
                continue
            os.environ["ROBUSTPI_COMPILED"] = "1" if compiled else "0"
            try:
                run = (lambda sys=sys, x0=x0, samples=samples: rp.simulate(
                    sys, t, initial_state=x0, samples=samples, rtol=RTOL, atol=ATOL,
                    progress=False))
                run()  # warm-up: numba loads its compiled functions once per process
                t_ens, ens = median_time(run, repeat)
            finally:
                os.environ.pop("ROBUSTPI_COMPILED", None)
            diff = max(float(np.max(np.abs(ens.states[:, k, :] - x))) for k, x in
                       enumerate(loop_states))
            row |= {f"{name}_per_sample_s": t_ens / n_ens, f"{name}_speedup": per_loop * n_ens
                    / t_ens, f"{name}_max_diff_vs_python_control": diff}
        best = "compiled" if "compiled_speedup" in row else "lock_step"
        row |= {"robustpi_per_sample_s": row[f"{best}_per_sample_s"],
                "speedup": row[f"{best}_speedup"], "default": best}
        rows.append(row)
    return rows


def memory_traces(n: int = 10_000, nt: int = 1001) -> list[dict[str, Any]]:
    """Peak memory (tracemalloc) of ensembles that keep their traces, over their result."""
    rows = []
    for case in ("first order", "pendulum"):
        spec = _peers().CASES[case]
        loop = spec["loop"]()
        samples = loop.uncertainty.sample(n, rng=0)
        t = np.linspace(0.0, T_END, nt)
        rp.simulate(loop, t[:11], initial_state=spec["x0"], samples=loop.uncertainty.sample(
            3, rng=1), progress=False)  # compiled kernels and generated code loaded first
        tracemalloc.start()
        resp = rp.simulate(loop, t, initial_state=spec["x0"], samples=samples, progress=False)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        result = resp.y.nbytes + resp.x.nbytes
        rows.append({"case": case, "n": n, "nt": nt, "peak_MB": peak / 1e6,
                     "result_MB": result / 1e6, "ratio": peak / result})
        del resp
    return rows


def _peers() -> Any:
    """benchmarks/peers.py, the peers' cases and runners."""
    import importlib.util
    import sys

    if "_bench_peers" not in sys.modules:
        spec = importlib.util.spec_from_file_location("_bench_peers",
                                                      Path(__file__).with_name("peers.py"))
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod
        spec.loader.exec_module(mod)
    return sys.modules["_bench_peers"]


def peers(repeat: int, ns: list[int], cases: list[str] | None = None,
          skip: tuple[str, ...] = ()) -> dict[str, Any]:
    """The peers' table: every installed contender (but ``skip``) on both cases, N in ``ns``."""
    mod = _peers()
    load = [os.getloadavg()[0]]
    rows = []
    for case in cases or list(mod.CASES):
        for n in ns:
            print(f"peers: {case}, N = {n}", flush=True)
            rows.append(mod.measure(case, n, repeat if n < 10_000 else 1, skip))
            load.append(os.getloadavg()[0])
    return {"machine": platform.platform(), "repeat": repeat, "cpus": os.cpu_count(),
            "load": [min(load), max(load)], "rows": rows}


def memory() -> list[dict[str, Any]]:
    sys = first_order_loop()
    t = np.linspace(0.0, T_END, 201)
    rows = []
    for n in (1000, 4000, 16000):
        rng = np.random.default_rng(1)
        samples = {"plant.b": rng.uniform(0.5, 1.5, n), "plant.a": rng.uniform(-1, 1, n)}
        tracemalloc.start()
        rp.simulate(sys, t, initial_state=[0.3, 0.0], samples=samples, chunk_size=1000,
                    keep="metrics", progress=False,
                    metrics=lambda r: {"peak": np.max(np.abs(r.signal("y")), axis=1)})
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        rows.append({"n": n, "peak_MB": peak / 1e6})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--n-ensemble", type=int, default=1000)
    ap.add_argument("--n-loop", type=int, default=5)
    ap.add_argument("--sections", default="adaptive,fixed,ensembles,memory",
                    help="comma-separated subset of adaptive,fixed,ensembles,memory,peers")
    ap.add_argument("--peers-n", default="10,100,1000,10000",
                    help="sample counts of the peers section")
    ap.add_argument("--peers-cases", default="", help="cases of the peers section (all)")
    ap.add_argument("--peers-skip", default="", help="contenders to leave out (a long one)")
    args = ap.parse_args()
    which = set(args.sections.split(","))
    out: dict[str, Any] = {"machine": platform.platform(), "python": platform.python_version(),
                           "numpy": np.__version__, "scipy": scipy.__version__,
                           "control": ct.__version__, "repeat": args.repeat}
    if "adaptive" in which:
        out["adaptive"] = adaptive(args.repeat)
        print_adaptive(out)
    if "fixed" in which:
        out["fixed"] = fixed(args.repeat)
        print_fixed(out)
    if "ensembles" in which:
        out["ensembles"] = ensembles(args.repeat, args.n_ensemble, args.n_loop)
        print_ensembles(out)
    if "memory" in which:
        out["memory"] = memory()
        out["memory_traces"] = memory_traces()
        print_memory(out)
    if "peers" in which:  # its own results file (a table of its own in the README)
        res = peers(args.repeat, [int(v) for v in args.peers_n.split(",")],
                    [c for c in args.peers_cases.split(",") if c] or None,
                    tuple(c for c in args.peers_skip.split(",") if c))
        _peers().tables(res)
        path = Path(__file__).with_name("results") / "peers.json"
        if args.peers_cases and path.exists():  # one case at a time: merge with the other's
            old = json.loads(path.read_text())
            new = {(x["case"], x["n"]) for x in res["rows"]}
            keep = [r for r in old["rows"] if (r["case"], r["n"]) not in new]
            order = {c: i for i, c in enumerate(_peers().CASES)}
            res["rows"] = sorted(keep + res["rows"], key=lambda r: (order[r["case"]], r["n"]))
            res["repeat"] = max(res["repeat"], old["repeat"])
            res["load"] = [min(res["load"][0], old["load"][0]),
                           max(res["load"][1], old["load"][1])]
        path.write_text(json.dumps(res, indent=2) + "\n")
        print(f"written {path}")
        which.discard("peers")
        if not which:
            return
    # a full run is the record the README quotes; a subset never overwrites it
    full = which >= {"adaptive", "fixed", "ensembles", "memory"}
    stem = "simulate" if full else "simulate-" + "-".join(sorted(which))
    path = Path(__file__).with_name("results") / f"{stem}.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(out, indent=2))
    print(f"\nwritten {path}")


def tables(out: dict[str, Any]) -> None:
    """Print every table of a results file (benchmarks/tables.py puts them in the README)."""
    for key, show in (("adaptive", print_adaptive), ("fixed", print_fixed),
                      ("ensembles", print_ensembles), ("memory", print_memory)):
        if key in out:
            show(out)


def print_adaptive(out: dict[str, Any]) -> None:
    print(f"\n1. One adaptive run (LSODA, rtol {RTOL:g}, {T_END:g} s, {NT} times); medians")
    print("| case | python-control | hand-written scipy | robustpi | robustpi / hand "
          "| robustpi, numpy right-hand side "
          "| python-control / robustpi | max diff vs python-control |")
    print("|---|---|---|---|---|---|---|---|")
    for r in out["adaptive"]:
        numpy_s = r.get("robustpi_numpy_s")
        was = "n/a" if numpy_s is None else f"{1e3 * numpy_s:.1f} ms"
        print(f"| {r['case']} | {1e3 * r['python_control_s']:.1f} ms | {1e3 * r['hand_s']:.1f} ms "
              f"| {1e3 * r['robustpi_s']:.1f} ms | {r['robustpi_over_hand']:.2f} | {was} "
              f"| {r['python_control_over_robustpi']:.1f} "
              f"| {r['max_state_diff_vs_python_control']:.1e} |")


def print_fixed(out: dict[str, Any]) -> None:
    print(f"\n2. One fixed-step run (RK4, h = {H:g}, {T_END:g} s, a record per step); medians")
    print("| case | OpenSMC | hand-written numpy | robustpi | robustpi / OpenSMC "
          "| robustpi / hand | max diff vs OpenSMC |")
    print("|---|---|---|---|---|---|---|")
    for r in out["fixed"]:
        smc = f"{r['opensmc_s']:.2f} s" if "opensmc_s" in r else "n/a"
        ratio = f"{r['robustpi_over_opensmc']:.2f}" if "opensmc_s" in r else "n/a"
        diff = f"{r['max_diff_vs_opensmc']:.1e}" if "opensmc_s" in r else "n/a"
        print(f"| {r['case']} | {smc} | {r['hand_s']:.2f} s | {r['robustpi_s']:.2f} s "
              f"| {ratio} | {r['robustpi_over_hand']:.2f} | {diff} |")


def print_ensembles(out: dict[str, Any]) -> None:
    print(f"\n3. Ensembles (BDF, per-sample norm, rtol {RTOL:g}); per-sample medians, and the "
          "speed-up over python-control's loop")
    print("| case | N | python-control loop | robustpi, a clock per sample (numba) "
          "| lock-step stack | max diff vs python-control |")
    print("|---|---|---|---|---|---|")
    for r in out["ensembles"]:
        cells = []
        for name in ("compiled", "lock_step"):
            key = f"{name}_per_sample_s"
            cells.append(f"{1e3 * r[key]:.3f} ms ({r[f'{name}_speedup']:.0f}x)" if key in r
                         else "n/a")
        diff = r.get("compiled_max_diff_vs_python_control",
                     r.get("lock_step_max_diff_vs_python_control"))
        print(f"| {r['case']} | {r['n']} | {1e3 * r['python_control_per_sample_s']:.1f} ms | "
              + " | ".join(cells) + f" | {diff:.1e} |")


def print_memory(out: dict[str, Any]) -> None:
    print("\n4. Chunked runs keeping metrics only (chunk 1000): tracemalloc peak")
    print("| N | peak |")
    print("|---|---|")
    for r in out["memory"]:
        print(f"| {r['n']} | {r['peak_MB']:.1f} MB |")
    if "memory_traces" in out:
        print("\nKept traces: tracemalloc peak against the result returned")
        print("| case | N | output times | peak | result | peak / result |")
        print("|---|---|---|---|---|---|")
        for r in out["memory_traces"]:
            print(f"| {r['case']} | {r['n']} | {r['nt']} | {r['peak_MB']:.0f} MB "
                  f"| {r['result_MB']:.0f} MB | {r['ratio']:.2f} |")


if __name__ == "__main__":
    main()
