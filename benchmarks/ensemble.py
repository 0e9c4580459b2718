"""Benchmark of robustpi.ensemble (issue 5) against python-control and a hand-written stack.

For the first-order loop of Example 1 (Sec. 2; a in rho = a*sin(t/4) + sin(y) uncertain)
and the pendulum on a DC motor of Sec. 3.3 (1/J and MgL/(2J) uncertain), over 10 s with
rtol 1e-6 and atol 1e-9 everywhere, it times in one run:

(a) ``control.input_output_response`` in a loop over a few samples (LSODA);
(b) ``robustpi.ensemble.simulate`` at N = 1000 (BDF, default settings);
(c) the same N samples stacked by hand into one numpy right-hand side, integrated by
    scipy's BDF with the block-diagonal ``jac_sparsity``, outputs computed vectorised;
(d) one sample through the engine (BDF, and LSODA), the same samples as (a), compared
    sample by sample (the median of the per-sample time ratios),

and the peak traced memory of chunked runs (keep="metrics") as N grows. It prints a table
of median per-sample times and ratios and writes it to ``benchmarks/results/ensemble.json``.

Run: ``python benchmarks/ensemble.py [--n-loop 5] [--n-ensemble 1000] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import control as ct
import numpy as np
import scipy
import scipy.sparse as sps
from scipy.integrate import solve_ivp

import robustpi as rp
from robustpi.ensemble import simulate

RTOL, ATOL = 1e-6, 1e-9
T_END = 10.0
NT = 201
EX1 = rp.RobustPIGains(kp=3, kd=1, L=50, M1=3, M2=2, gamma=rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
PEND = rp.RobustPIGains(kp=5, kd=1, L=60, M1=3, M2=2.78,
                        gamma=rp.Gamma(rp.ARCTAN, 60, 1 / 60**2, 0.5))


# -- the systems, built from the toolbox's blocks ------------------------------------------
def first_order_system() -> ct.InterconnectedSystem:
    """Example 1: plant (1), robust PI (13) tracking sin(t/2), a in [0.25, 0.75]."""
    plant = rp.plants.first_order(lambda y, t, p: p["a"] * np.sin(t / 4) + np.sin(y),
                                  params={"a": rp.UncertainReal(0.5, plusminus=0.25)})
    ctrl = rp.controllers.robust_pi(EX1, reference=True)
    ref = rp.reference.sinusoid(1.0, 0.5)
    return ct.interconnect([plant, ctrl, ref], inplist=[], outlist=["plant.y", "ctrl.u"],
                           outputs=["y", "u"], name="first_order")


def pendulum_system() -> ct.InterconnectedSystem:
    """Sec. 3.3: pendulum on a DC motor, printed controller, tracking 0.5*sin(t/2)."""
    plant = rp.plants.pendulum_dc_motor()
    ctrl = rp.controllers.sliding_pi(PEND, 1.0, rp.controllers.example_rho_l,
                                     form="example", reference=True)
    ref = rp.reference.sinusoid(0.5, 0.5, order=2)
    return ct.interconnect([plant, ctrl, ref], inplist=[],
                           outlist=["plant.x1", "plant.x2", "ctrl.u"],
                           outputs=["x1", "x2", "u"], name="pendulum")


# -- (c): the same loops written by hand in numpy -----------------------------------------
def _gamma(s: np.ndarray, g: rp.RobustPIGains) -> np.ndarray:
    c = g.gamma
    return np.arctan(s) * (c.beta0 + c.beta1 * s * s) ** c.kappa


def hand_first_order(samples: dict[str, np.ndarray]) -> tuple[Callable, Callable, int]:
    a = samples["plant.a"]
    N, g = a.size, EX1

    def shaped(y, t):
        return np.clip(_gamma(g.L * (y - np.sin(0.5 * t)), g), -g.M1, g.M1)

    def rhs(t, flat):
        Z = flat.reshape(N, 2)
        y, z = Z[:, 0], Z[:, 1]
        s = shaped(y, t)
        u = -g.kp * s + np.clip(z, -g.M2, g.M2) + 0.5 * np.cos(0.5 * t)
        out = np.empty((N, 2))
        out[:, 0] = u + a * np.sin(t / 4) + np.sin(y)
        out[:, 1] = -g.kd * s
        return out.ravel()

    def outputs(t, Y):  # Y (N, 2, nt) -> outputs (2, N, nt)
        y, z = Y[:, 0], Y[:, 1]
        u = -g.kp * shaped(y, t) + np.clip(z, -g.M2, g.M2) + 0.5 * np.cos(0.5 * t)
        return np.stack([y, u])

    return rhs, outputs, 2


def hand_pendulum(samples: dict[str, np.ndarray]) -> tuple[Callable, Callable, int]:
    b, c = samples["plant.inv_J"], samples["plant.mgl_2j"]
    N, g = b.size, PEND

    def control(x1, x2, z, t):
        r, dr, ddr = 0.5 * np.sin(0.5 * t), 0.25 * np.cos(0.5 * t), -0.125 * np.sin(0.5 * t)
        e2 = x2 - dr
        sigma = (x1 - r) + e2
        s = np.clip(_gamma(g.L * sigma, g), -g.M1, g.M1) * (1.0 + np.abs(e2))
        return -g.kp * s + np.clip(z, -g.M2, g.M2) + ddr, -g.kd * s

    def rhs(t, flat):
        Z = flat.reshape(N, 3)
        x1, x2, z = Z[:, 0], Z[:, 1], Z[:, 2]
        u, dz = control(x1, x2, z, t)
        out = np.empty((N, 3))
        out[:, 0] = x2
        out[:, 1] = b * u - c * np.sin(x1) + 1.0 + 0.1 * np.sin(0.2 * t)
        out[:, 2] = dz
        return out.ravel()

    def outputs(t, Y):
        x1, x2, z = Y[:, 0], Y[:, 1], Y[:, 2]
        return np.stack([x1, x2, control(x1, x2, z, t)[0]])

    return rhs, outputs, 3


def hand_stacked(hand: Callable, samples: dict, x0: list[float], t: np.ndarray) -> np.ndarray:
    """(c): hand-written stacked BDF with block-diagonal jac_sparsity; outputs (nout, N, nt)."""
    rhs, outputs, n = hand(samples)
    N = next(iter(samples.values())).size
    sparsity = sps.kron(sps.eye(N), np.ones((n, n)), format="csr")
    sol = solve_ivp(rhs, (t[0], t[-1]), np.tile(x0, N), method="BDF", t_eval=t,
                    rtol=RTOL, atol=ATOL, jac_sparsity=sparsity)
    if not sol.success:
        raise RuntimeError(sol.message)
    return outputs(t, sol.y.reshape(N, n, t.size))


# -- timing ------------------------------------------------------------------------------
def timed(fn: Callable[[], Any], repeat: int) -> tuple[list[float], Any]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return times, out


def bench_system(name: str, build: Callable, hand: Callable, x0: list[float],
                 n_loop: int, n_ens: int, repeat: int) -> dict[str, Any]:
    sys = build()
    uset = rp.uncertainty.uncertain_parameters(sys)
    samples = uset.sample(n_ens, rng=2024)
    t = np.linspace(0.0, T_END, NT)
    x0_full = list(x0) + [0.0]

    def one(k: int) -> dict[str, np.ndarray]:
        return {key: v[k % n_loop:k % n_loop + 1] for key, v in samples.items()}

    def loop(k: int) -> Any:
        params = {key: float(v[k]) for key, v in samples.items()}
        return ct.input_output_response(sys, t, 0.0, x0_full, params=params,
                                        solve_ivp_method="LSODA",
                                        solve_ivp_kwargs={"rtol": RTOL, "atol": ATOL})

    # every alternative once per round, so that load from other processes on this shared
    # machine hits all of them alike
    runs: dict[str, Callable[[int], Any]] = {
        "a": loop,
        "b": lambda k: simulate(sys, t, samples, initial_state=x0_full, rtol=RTOL, atol=ATOL),
        "b_stacked": lambda k: simulate(sys, t, samples, initial_state=x0_full, rtol=RTOL,
                                        atol=ATOL, error_norm="stacked"),
        "c": lambda k: hand_stacked(hand, samples, x0_full, t),
        "d_bdf": lambda k: simulate(sys, t, one(k), initial_state=x0_full, rtol=RTOL,
                                    atol=ATOL),
        "d_lsoda": lambda k: simulate(sys, t, one(k), initial_state=x0_full, method="LSODA",
                                      rtol=RTOL, atol=ATOL),
    }
    got: dict[str, list[float]] = {key: [] for key in runs}
    loop_out: dict[int, np.ndarray] = {}
    last: dict[str, Any] = {}
    for r in range(max(repeat, n_loop)):
        for key, fn in runs.items():
            per_sample = key in ("a", "d_bdf", "d_lsoda")  # sample r, n_loop rounds
            if r >= (n_loop if per_sample else repeat):
                continue
            dt, last[key] = timed(lambda fn=fn, r=r: fn(r), 1)
            got[key] += dt
            if key == "a":
                loop_out[r] = last[key].outputs
    ens, hand_out = last["b"], last["c"]
    loop_times, ens_times, stacked_times = got["a"], got["b"], got["b_stacked"]
    hand_times, one_times, one_lsoda = got["c"], got["d_bdf"], got["d_lsoda"]

    a = float(np.median(loop_times))
    b = float(np.median(ens_times)) / n_ens
    c = float(np.median(hand_times)) / n_ens
    scale = np.abs(ens.outputs).max(axis=(1, 2))[:, None]
    dev_a = max(float((np.abs(ens.outputs[:, k] - loop_out[k]) / scale).max())
                for k in range(n_loop))
    dev_c = float((np.abs(ens.outputs - hand_out) / scale[:, None]).max())
    return {
        "system": name, "nstates": sys.nstates, "ntimes": NT, "t_end": T_END,
        "uncertain": uset.names, "n_loop": n_loop, "n_ensemble": n_ens, "repeat": repeat,
        "a_pycontrol_lsoda_s_per_sample": a,
        "b_engine_s_per_sample": b,
        "c_hand_stacked_bdf_s_per_sample": c,
        "b_stacked_norm_s_per_sample": float(np.median(stacked_times)) / n_ens,
        "ratio_b_stacked_norm_over_c": float(np.median(stacked_times)) / n_ens / c,
        "d_engine_one_sample_bdf_s": float(np.median(one_times)),
        "d_engine_one_sample_lsoda_s": float(np.median(one_lsoda)),
        "speedup_a_over_b": a / b,
        "ratio_b_over_c": b / c,
        "ratio_one_sample_bdf_over_a": float(np.median(np.divide(one_times, loop_times))),
        "ratio_one_sample_lsoda_over_a": float(np.median(np.divide(one_lsoda, loop_times))),
        "max_rel_output_dev_b_vs_a": dev_a,
        "max_rel_output_dev_b_vs_c": dev_c,
        "raw_times_s": {"a": loop_times, "b": ens_times, "b_stacked": stacked_times,
                        "c": hand_times,
                        "d_bdf": one_times, "d_lsoda": one_lsoda},
    }


def bench_memory(sizes: list[int], chunk: int) -> list[dict[str, Any]]:
    """Peak traced memory of chunked runs that keep only a metric, and of unchunked runs."""
    sys = first_order_system()
    uset = rp.uncertainty.uncertain_parameters(sys)
    t = np.linspace(0.0, 2.0, 201)
    peak = lambda r: {"peak": np.abs(r.signal("y")).max(axis=1)}  # noqa: E731
    rows = []
    for n in sizes:
        samples = uset.sample(n, rng=1)
        out = {"N": n, "chunk_size": chunk}
        for label, kw in (("chunked_metrics", {"chunk_size": chunk, "keep": "metrics",
                                               "metrics": peak}),
                          ("unchunked_all", {})):
            tracemalloc.start()
            t0 = time.perf_counter()
            simulate(sys, t, samples, initial_state=[0.2, 0.0], progress=False, **kw)
            out[f"{label}_s"] = time.perf_counter() - t0
            out[f"{label}_peak_MB"] = tracemalloc.get_traced_memory()[1] / 2**20
            tracemalloc.stop()
        rows.append(out)
    return rows


def save_figures(prefix: Path) -> None:
    """Envelope and quantile bands of 1000 samples of each system (EnsembleResponse.plot)."""
    import matplotlib

    matplotlib.use("Agg")
    t = np.linspace(0.0, T_END, 501)
    for name, build, x0, band in (("first_order", first_order_system, [0.2, 0.0], "envelope"),
                                  ("pendulum", pendulum_system, [0.3, 0.0, 0.0], "quantile")):
        sys = build()
        samples = rp.uncertainty.uncertain_parameters(sys).sample(1000, rng=7)
        resp = simulate(sys, t, samples, initial_state=x0, rtol=RTOL, atol=ATOL)
        fig, _ = resp.plot(band=band, quantiles=(0.05, 0.95), traces=20, highlight=0)
        path = prefix.with_name(f"{prefix.name}{name}.png")
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110, bbox_inches="tight")
        print(f"saved {path}")


def table(rows: list[dict[str, Any]]) -> str:
    head = ("| system | (a) python-control LSODA | (b) engine N=1000 | (c) hand-stacked BDF "
            "| a/b | b/c | b/c, stacked norm | 1 sample, engine BDF / LSODA | dev b-a "
            "| dev b-c |")
    lines = [head, "|" + "---|" * 10]
    for r in rows:
        lines.append(
            f"| {r['system']} ({r['nstates']} states) "
            f"| {1e3 * r['a_pycontrol_lsoda_s_per_sample']:.1f} ms "
            f"| {1e3 * r['b_engine_s_per_sample']:.3f} ms "
            f"| {1e3 * r['c_hand_stacked_bdf_s_per_sample']:.3f} ms "
            f"| {r['speedup_a_over_b']:.0f}x | {r['ratio_b_over_c']:.2f} "
            f"| {r['ratio_b_stacked_norm_over_c']:.2f} "
            f"| {1e3 * r['d_engine_one_sample_bdf_s']:.1f} / "
            f"{1e3 * r['d_engine_one_sample_lsoda_s']:.1f} ms "
            f"| {r['max_rel_output_dev_b_vs_a']:.1e} | {r['max_rel_output_dev_b_vs_c']:.1e} |"
        )
    return "\n".join(lines)


def memory_table(rows: list[dict[str, Any]]) -> str:
    lines = ["| N | chunked keep='metrics': peak MB | time s | unchunked keep='all': peak MB "
             "| time s |", "|---|---|---|---|---|"]
    lines.insert(0, "memory: first-order loop, 2 s, 201 output times (times under tracemalloc)\n")
    for r in rows:
        lines.append(f"| {r['N']} | {r['chunked_metrics_peak_MB']:.1f} "
                     f"| {r['chunked_metrics_s']:.2f} | {r['unchunked_all_peak_MB']:.1f} "
                     f"| {r['unchunked_all_s']:.2f} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-loop", type=int, default=5, help="python-control runs (a)")
    ap.add_argument("--n-ensemble", type=int, default=1000, help="N of (b) and (c)")
    ap.add_argument("--repeat", type=int, default=5, help="repeats of (b), (c) and (d)")
    ap.add_argument("--memory-sizes", type=int, nargs="*", default=[1000, 4000, 16000])
    ap.add_argument("--chunk", type=int, default=1000)
    ap.add_argument("--figure", type=Path, default=None,
                    help="also save ensemble band plots (PNG) with this path prefix")
    ap.add_argument("--out", type=Path,
                    default=Path(__file__).resolve().parent / "results" / "ensemble.json")
    args = ap.parse_args()
    rows = [
        bench_system("first_order", first_order_system, hand_first_order, [0.2],
                     args.n_loop, args.n_ensemble, args.repeat),
        bench_system("pendulum", pendulum_system, hand_pendulum, [0.3, 0.0],
                     args.n_loop, args.n_ensemble, args.repeat),
    ]
    mem = bench_memory(args.memory_sizes, args.chunk)
    if args.figure is not None:
        save_figures(args.figure)
    print(f"per-sample medians, {T_END:g} s, {NT} output times, rtol {RTOL:g}, atol {ATOL:g}")
    print(table(rows))
    print()
    print(memory_table(mem))
    targets = []
    for r in rows:
        targets.append(f"{r['system']}: a/b = {r['speedup_a_over_b']:.0f} (target >= 200) "
                       f"{'met' if r['speedup_a_over_b'] >= 200 else 'MISSED'}; "
                       f"b/c = {r['ratio_b_over_c']:.2f} (target <= 1.5) "
                       f"{'met' if r['ratio_b_over_c'] <= 1.5 else 'MISSED'}; one sample "
                       f"{r['ratio_one_sample_bdf_over_a']:.2f} x python-control (target <= 1) "
                       f"{'met' if r['ratio_one_sample_bdf_over_a'] <= 1 else 'MISSED'}")
    print("\n".join(targets))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({
        "settings": {"rtol": RTOL, "atol": ATOL, "t_end": T_END, "ntimes": NT},
        "machine": {"python": platform.python_version(), "numpy": np.__version__,
                    "scipy": scipy.__version__, "control": ct.__version__,
                    "processor": platform.processor() or platform.machine()},
        "timing": rows, "memory": mem, "targets": targets,
        "table_markdown": table(rows), "memory_markdown": memory_table(mem),
    }, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
