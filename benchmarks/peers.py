"""Ensembles against the peers a user would pick: numbalsoda (LSODA from an njit loop) and diffrax.

Two cases written outside the toolbox's own examples, N uncertain plants each:

* **first order**: dy/dt = b*u + a*sin(y) + 0.3*sin(t) + 0.2*y^2, a in U(-1, 1), b in U(0.5, 1.5),
  closed by the robust PI (13) with Example 1's gains, y(0) = 0.2;
* **pendulum**: the pendulum on a DC motor of Sec. 3.3 (1/J and MgL/2J uncertain) under the
  sliding PI of the example, tracking sin t, x(0) = (0.5, 0).

Each contender integrates the same equations on [0, 10] s at rtol 1e-6, atol 1e-9 and returns
the states at the same 201 times: robustpi through ``rp.simulate(..., samples=...)`` (the
per-sample BDF), numbalsoda with the right-hand side written by hand as a numba cfunc and LSODA
called sample by sample from an njit loop (the hand-compiled limit), diffrax with ``jit(vmap())``
of Tsit5 and of Kvaerno5. Times are CPU seconds (``time.process_time``, all threads), repeats
interleaved, medians per sample; the largest state difference from robustpi says that the
contenders solved the same problem.

Run: ``python benchmarks/peers.py [--n 10,100,1000,10000] [--repeat 3]``. numbalsoda and diffrax
are optional (``pip install numbalsoda diffrax jax``; numbalsoda builds with a Fortran compiler):
a contender that is not installed is skipped with a line. Writes
``benchmarks/results/peers.json``.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import robustpi as rp
from robustpi.paper import example1, example2

RTOL, ATOL, T_END, NT = 1e-6, 1e-9, 10.0, 201
T = np.linspace(0.0, T_END, NT)


# -- the two cases in robustpi ------------------------------------------------------------

def first_order_loop() -> Any:
    """The user's first-order plant under the robust PI (13) with Example 1's gains."""
    plant = rp.plants.first_order(
        lambda y, t, p: p["a"] * np.sin(y) + 0.3 * np.sin(t) + 0.2 * y**2,
        b=rp.UncertainReal(1.0, plusminus=0.5), params={"a": rp.UncertainReal(0.0, plusminus=1.0)})
    loop = rp.interconnect([plant, rp.controllers.robust_pi(example1.GAINS)], inplist=[],
                           outlist=["plant.y", "ctrl.u"], outputs=["y", "u"], name="first_order")
    loop.uncertainty = plant.uncertainty
    return loop


CASES: dict[str, dict[str, Any]] = {
    "first order": {"loop": first_order_loop, "x0": [0.2, 0.0],
                    "keys": ("plant.a", "plant.b")},
    "pendulum": {"loop": example2.system, "x0": [0.5, 0.0, 0.0],
                 "keys": ("plant.inv_J", "plant.mgl_2j")},
}


def samples(case: str, n: int) -> dict[str, np.ndarray]:
    """N parameter samples of the case's uncertainty box (seeded)."""
    return CASES[case]["loop"]().uncertainty.sample(n, rng=0)


_LOOPS: dict[str, Any] = {}


def loop_of(case: str) -> Any:
    """The case's loop, built once: every run simulates the same object, as a user tuning
    in a notebook does (the engine keeps its verified tape with the object)."""
    if case not in _LOOPS:
        _LOOPS[case] = CASES[case]["loop"]()
    return _LOOPS[case]


def run_robustpi(case: str, params: dict[str, np.ndarray]) -> np.ndarray:
    """States (n_states, N, NT) by the toolbox's front door (per-sample BDF) on the case's
    loop (:func:`loop_of`)."""
    c = CASES[case]
    resp = rp.simulate(loop_of(case), T, initial_state=c["x0"], samples=params, rtol=RTOL,
                       atol=ATOL, progress=False)
    return np.asarray(resp.states)


def run_variant(case: str, params: dict[str, np.ndarray], variant: str) -> np.ndarray:
    """:func:`run_robustpi` on another path of the engine, for the before/after columns:
    "rounds in Python" (the tape, the per-sample BDF's rounds from Python: the driver before
    its rounds were compiled) or "numpy" (``ROBUSTPI_FUSED=0``: the numpy right-hand side)."""
    import os

    from robustpi.ensemble import driver

    saved = driver.COMPILED_DRIVERS, os.environ.get("ROBUSTPI_FUSED")
    driver.COMPILED_DRIVERS = False
    if variant == "numpy":
        os.environ["ROBUSTPI_FUSED"] = "0"
    try:
        return run_robustpi(case, params)
    finally:
        driver.COMPILED_DRIVERS = saved[0]
        if saved[1] is None:
            os.environ.pop("ROBUSTPI_FUSED", None)
        else:
            os.environ["ROBUSTPI_FUSED"] = saved[1]


VARIANTS = ("robustpi, rounds in Python", "robustpi, numpy")
"""The engine's earlier paths, measured beside it (:func:`run_variant`)."""


# -- numbalsoda: the right-hand sides by hand, LSODA from an njit loop ---------------------

def _gains(case: str) -> tuple[float, ...]:
    """kp, kd, L, M1, M2, beta0, beta1 as floats (both cases use arctan with kappa = 1/2)."""
    g = example1.GAINS if case == "first order" else example2.GAINS
    assert g.gamma.kappa == 0.5 and g.gamma.alpha is rp.ARCTAN
    return tuple(float(v) for v in (g.kp, g.kd, g.L, g.M1, g.M2, g.gamma.beta0,
                                    g.gamma.beta1))


def _numbalsoda_runner(case: str) -> Callable[[dict[str, np.ndarray]], np.ndarray] | None:
    try:
        import numba as nb
        from numbalsoda import lsoda, lsoda_sig
    except ImportError:
        return None
    kp, kd, L, M1, M2, beta0, beta1 = _gains(case)
    if case == "first order":

        @nb.cfunc(lsoda_sig)
        def rhs(t, x, dx, data):
            a, b = data[0], data[1]
            y, z = x[0], x[1]
            s = L * y
            shaped = min(max(np.sqrt(beta0 + beta1 * s * s) * np.arctan(s), -M1), M1)
            u = -kp * shaped + min(max(z, -M2), M2)
            dx[0] = b * u + a * np.sin(y) + 0.3 * np.sin(t) + 0.2 * y * y
            dx[1] = -kd * shaped
    else:
        lam = float(example2.LAM)

        @nb.cfunc(lsoda_sig)
        def rhs(t, x, dx, data):
            inv_j, mgl = data[0], data[1]
            x1, x2, z = x[0], x[1], x[2]
            e1, e2 = x1 - np.sin(t), x2 - np.cos(t)
            s = L * (lam * e1 + e2)
            shaped = (1.0 + abs(e2)) * min(max(np.sqrt(beta0 + beta1 * s * s) * np.arctan(s),
                                               -M1), M1)
            u = -kp * shaped + min(max(z, -M2), M2) - np.sin(t)
            dx[0] = x2
            dx[1] = inv_j * u - mgl * np.sin(x1) + 1.0 + 0.1 * np.sin(0.2 * t)
            dx[2] = -kd * shaped

    address = rhs.address
    x0 = np.array(CASES[case]["x0"], dtype=float)

    @nb.njit
    def loop(data: np.ndarray) -> np.ndarray:
        out = np.empty((data.shape[0], NT, x0.size))
        for k in range(data.shape[0]):
            sol, ok = lsoda(address, x0, T, data=data[k].copy(), rtol=RTOL, atol=ATOL)
            if not ok:
                raise RuntimeError("lsoda failed")
            out[k] = sol
        return out

    def run(params: dict[str, np.ndarray]) -> np.ndarray:
        data = np.column_stack([params[k] for k in CASES[case]["keys"]])
        return loop(data).transpose(2, 0, 1)

    return run


# -- diffrax: jit(vmap()) over the samples ------------------------------------------------

def _diffrax_runner(case: str, solver_name: str) -> Callable | None:
    try:
        import diffrax
        import jax
        import jax.numpy as jnp
    except ImportError:
        return None
    jax.config.update("jax_enable_x64", True)
    kp, kd, L, M1, M2, beta0, beta1 = _gains(case)
    if case == "first order":

        def field(t, x, p):
            a, b = p
            y, z = x[0], x[1]
            s = L * y
            shaped = jnp.clip(jnp.sqrt(beta0 + beta1 * s * s) * jnp.arctan(s), -M1, M1)
            u = -kp * shaped + jnp.clip(z, -M2, M2)
            return jnp.stack([b * u + a * jnp.sin(y) + 0.3 * jnp.sin(t) + 0.2 * y * y,
                              -kd * shaped])
    else:
        lam = float(example2.LAM)

        def field(t, x, p):
            inv_j, mgl = p
            x1, x2, z = x[0], x[1], x[2]
            e1, e2 = x1 - jnp.sin(t), x2 - jnp.cos(t)
            s = L * (lam * e1 + e2)
            shaped = (1.0 + jnp.abs(e2)) * jnp.clip(
                jnp.sqrt(beta0 + beta1 * s * s) * jnp.arctan(s), -M1, M1)
            u = -kp * shaped + jnp.clip(z, -M2, M2) - jnp.sin(t)
            return jnp.stack([x2, inv_j * u - mgl * jnp.sin(x1) + 1.0 + 0.1 * jnp.sin(0.2 * t),
                              -kd * shaped])

    solver = getattr(diffrax, solver_name)()
    x0 = jnp.array(CASES[case]["x0"])
    term = diffrax.ODETerm(field)
    control = diffrax.PIDController(rtol=RTOL, atol=ATOL)

    def one(p):
        sol = diffrax.diffeqsolve(term, solver, 0.0, T_END, None, x0, args=p,
                                  saveat=diffrax.SaveAt(ts=jnp.asarray(T)),
                                  stepsize_controller=control, max_steps=2_000_000)
        return sol.ys

    batched = jax.jit(jax.vmap(one))

    def run(params: dict[str, np.ndarray]) -> np.ndarray:
        p = tuple(jnp.asarray(params[k]) for k in CASES[case]["keys"])
        return np.asarray(batched(p)).transpose(2, 0, 1)

    return run


# -- measuring ------------------------------------------------------------------------------

def cpu(fn: Callable[[], Any]) -> tuple[float, Any]:
    t0 = time.process_time()
    out = fn()
    return time.process_time() - t0, out


def measure(case: str, n: int, repeat: int, skip: tuple[str, ...] = ()) -> dict[str, Any]:
    """Per-sample CPU medians of every installed contender on N samples, interleaved
    (the contenders named in ``skip`` are left out, as if not installed)."""
    params = samples(case, n)
    runners: dict[str, Callable | None] = {
        "robustpi": lambda p: run_robustpi(case, p),
        "robustpi, rounds in Python": lambda p: run_variant(case, p, "python"),
        "robustpi, numpy": lambda p: run_variant(case, p, "numpy"),
        "numbalsoda": _numbalsoda_runner(case),
        "diffrax Tsit5": _diffrax_runner(case, "Tsit5"),
        "diffrax Kvaerno5": _diffrax_runner(case, "Kvaerno5"),
    }
    live = {k: f for k, f in runners.items() if f is not None and k not in skip}
    for name in sorted(set(runners) - set(live)):
        print(f"  {name}: " + ("left out" if name in skip else "not installed, skipped"))
    reference = None
    diffs: dict[str, float] = {}
    for name, run in live.items():  # warm up: compile, and check the answers agree
        states = run(params)
        if reference is None:
            reference = states
        diffs[name] = float(np.max(np.abs(states - reference)))
    times: dict[str, list[float]] = {k: [] for k in live}
    for _ in range(repeat):
        for name, run in live.items():
            times[name].append(cpu(lambda run=run: run(params))[0])
    row: dict[str, Any] = {"case": case, "n": n}
    for name in live:
        row[name] = {"per_sample_s": statistics.median(times[name]) / n,
                     "max_state_diff_vs_robustpi": diffs[name]}
    return row


def tables(results: dict[str, Any]) -> None:
    """Print the table of a results file (benchmarks/tables.py puts it in the README)."""
    names = ["robustpi", *VARIANTS, "numbalsoda", "diffrax Tsit5", "diffrax Kvaerno5"]
    load = results.get("load")
    where = "" if load is None else (
        f" (a shared machine: {results.get('cpus', '?')} CPUs, load average {load[0]:.1f} to "
        f"{load[1]:.1f} during the run; read the ratios)")
    print(f"CPU time per sample, medians of {results['repeat']} interleaved repeats (one at "
          f"N = 10^4); in brackets the contender's time over robustpi's{where}")
    print("| case | N | " + " | ".join(names) + " | max state diff vs robustpi |")
    print("|---|---|" + "---|" * len(names) + "---|")
    for row in results["rows"]:
        base = row["robustpi"]["per_sample_s"]
        cells = []
        for name in names:
            if name not in row:
                cells.append("n/a")
                continue
            t = row[name]["per_sample_s"]
            cells.append(f"{1e3 * t:.3f} ms" + ("" if name == "robustpi" else f" ({t / base:.2f})"))
        worst = max(row[k]["max_state_diff_vs_robustpi"] for k in names if k in row)
        print(f"| {row['case']} | {row['n']} | " + " | ".join(cells) + f" | {worst:.1e} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", default="10,100,1000,10000", help="comma-separated sample counts")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--skip", default="", help="comma-separated contenders to leave out")
    args = ap.parse_args()
    skip = tuple(v for v in args.skip.split(",") if v)
    rows = []
    for case in args.cases.split(","):
        for n in (int(v) for v in args.n.split(",")):
            print(f"{case}, N = {n}")
            rows.append(measure(case, n, args.repeat if n < 10_000 else 1, skip))
    results = {"machine": platform.platform(), "repeat": args.repeat, "rows": rows}
    tables(results)
    path = Path(__file__).with_name("results") / "peers.json"
    path.write_text(json.dumps(results, indent=2) + "\n")
    print(f"written {path}")


if __name__ == "__main__":
    main()
