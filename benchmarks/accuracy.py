"""Accuracy of the ensemble engine per shipped loop: how far its paths are from each other.

For every loop of ``tests/shipped_loops.py`` (the paper's, the comparison's continuous and
digital ones, the CLI's spec kinds), N samples (the loop's uncertainty box, seeded, or else
initial states spread by +-20 %) over [0, T_END] at ``NT`` output times:

* smooth continuous loops (the per-sample BDF, rtol 1e-6, atol 1e-9):
  (a) the per-sample BDF against scipy's ``solve_ivp(method="BDF")`` on each sample alone
  (the engine's right-hand side, scipy's own Jacobian);
  (b) the numba kernel against the lock-step fallback (``ROBUSTPI_COMPILED=0``: scipy's BDF
  on the whole stack, one step for all, each sample's error held to the tolerance);
  (c) the ensemble against single runs of ``rp.simulate(..., method="BDF")``;
* fixed-step loops (sign-based and sampled-data, RK4): (c) only.

Each figure is the largest state difference over time of one sample, max and median over
the samples. Round-off (below 1e-10) where the step sequences agree; tolerance level where
step decisions differ. tests/test_accuracy.py holds these figures. Run:
``python benchmarks/accuracy.py [--n 8]``; writes ``benchmarks/results/accuracy.json``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

import robustpi as rp
from robustpi.ensemble import StackedSystem
from robustpi.simulation import is_discontinuous

sys.path.insert(0, str(Path(__file__).parents[1] / "tests"))
from shipped_loops import shipped_loops  # noqa: E402

RTOL, ATOL, T_END, NT = 1e-6, 1e-9, 10.0, 201
STEP = 1e-3
"""The fixed step of the sign-based continuous loops."""


@contextlib.contextmanager
def lock_step() -> Iterator[None]:
    """Ensembles in lock step (the fallback without numba) inside the block."""
    old = os.environ.get("ROBUSTPI_COMPILED")
    os.environ["ROBUSTPI_COMPILED"] = "0"
    try:
        yield
    finally:
        if old is None:
            del os.environ["ROBUSTPI_COMPILED"]
        else:
            os.environ["ROBUSTPI_COMPILED"] = old


def setup(sys_: Any, x0: np.ndarray, n: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """N initial states (n_states, N) and parameter samples of a loop."""
    unc = getattr(sys_, "uncertainty", None)
    if unc is not None:
        return np.repeat(x0[:, None], n, axis=1), dict(unc.sample(n, rng=0))
    spread = 1.0 + 0.2 * np.linspace(-1.0, 1.0, n)
    return x0[:, None] * spread[None, :], {}


def kind(sys_: Any) -> str:
    """"bdf" for a smooth continuous loop, "fixed" for a sign-based or sampled-data one."""
    eng = StackedSystem(sys_)
    return "fixed" if eng.hybrid or is_discontinuous(eng) else "bdf"


def per_sample(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Each sample's largest state difference over states and times, (N,)."""
    return np.max(np.abs(a - b), axis=(0, 2))


def measure(name: str, sys_: Any, x0: np.ndarray, n: int,
            t: np.ndarray | None = None) -> dict[str, Any]:
    """The three comparisons of one loop (``t`` the output times, default [0, T_END])."""
    t = np.linspace(0.0, T_END, NT) if t is None else t
    X0, samples = setup(sys_, x0, n)
    how = kind(sys_)
    opts: dict[str, Any] = ({"rtol": RTOL, "atol": ATOL} if how == "bdf" else
                            {"method": "RK4", "step": STEP} if not StackedSystem(sys_).hybrid
                            else {})
    ens = rp.simulate(sys_, t, initial_state=X0, samples=samples or None, progress=False,
                      **opts).states
    row: dict[str, Any] = {"loop": name, "kind": how, "n": n}
    single = np.empty_like(ens)
    for k in range(n):
        pk = {key: float(v[k]) for key, v in samples.items()}
        single[:, k, :] = rp.simulate(sys_, t, initial_state=X0[:, k], params=pk,
                                      **({"method": "BDF"} | opts if how == "bdf" else opts)
                                      ).states
    row["vs single"] = per_sample(ens, single)
    if how == "bdf":
        with lock_step():
            lock = rp.simulate(sys_, t, initial_state=X0, samples=samples or None,
                               progress=False, **opts).states
        row["vs lock step"] = per_sample(ens, lock)
        alone = np.empty_like(ens)
        for k in range(n):
            pk = {key: float(v[k]) for key, v in samples.items()}
            eng = StackedSystem(sys_).bind(pk, 1)
            sol = solve_ivp(lambda s, x, eng=eng: eng.derivatives(s, x), (t[0], t[-1]),
                            X0[:, k], method="BDF", t_eval=t, rtol=RTOL, atol=ATOL)
            alone[:, k, :] = sol.y
        row["vs scipy BDF"] = per_sample(ens, alone)
    return row


def summary(row: dict[str, Any]) -> dict[str, Any]:
    """Max and median over the samples of each comparison."""
    out = {k: v for k, v in row.items() if not isinstance(v, np.ndarray)}
    for key, v in row.items():
        if isinstance(v, np.ndarray):
            out[key] = {"max": float(v.max()), "median": float(np.median(v))}
    return out


ROUND_OFF = 1e-9
"""A loop whose every figure is below this agrees to round-off (amplified by the loop's
stiffness); above, step decisions differ and the paths agree to the tolerance."""


CLASSED = ("vs scipy BDF", "vs single")
"""The comparisons that a loop's class is read from: (b), the lock-step stack, holds all
samples to one step sequence and so agrees only to the tolerance, by construction."""


def level(row: dict[str, Any]) -> str:
    """"round-off" or "tolerance": the class of a loop's largest figure of (a) and (c)."""
    worst = max(row[k]["max"] for k in CLASSED if k in row)
    return "round-off" if worst < ROUND_OFF else "tolerance"


def tables(results: dict[str, Any]) -> None:
    """Print the table of a results file (benchmarks/tables.py puts it in the README)."""
    print(f"Largest state difference of a sample, max (median) over {results['n']} samples, "
          f"rtol {results['rtol']:g}, atol {results['atol']:g}, [0, {results['t_end']:g}] s, "
          f"{results['nt']} output times")
    print(table(results["rows"]))


def table(rows: list[dict[str, Any]]) -> str:
    """The Markdown table of the results (docs/guide/engine.md holds a copy)."""
    def cell(r: dict, key: str) -> str:
        if key not in r:
            return "n/a"
        v = r[key]
        return f"{v['max']:.1e} ({v['median']:.1e})"

    lines = ["| loop | path | (a) vs scipy BDF alone | (b) vs lock step | (c) vs single runs "
             "| agreement |", "|---|---|---|---|---|---|"]
    for r in rows:
        path = "per-sample BDF" if r["kind"] == "bdf" else "fixed-step RK4"
        lines.append(f"| {r['loop']} | {path} | {cell(r, 'vs scipy BDF')} | "
                     f"{cell(r, 'vs lock step')} | {cell(r, 'vs single')} | {level(r)} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=8, help="samples per loop")
    ap.add_argument("--loops", default="", help="comma-separated names (default: all)")
    args = ap.parse_args()
    loops = shipped_loops()
    names = [s for s in args.loops.split(",") if s] or list(loops)
    rows = []
    for name in names:
        sys_, x0 = loops[name]
        rows.append(summary(measure(name, sys_, x0, args.n)))
        print(table(rows[-1:]).splitlines()[-1], flush=True)
    print(table(rows))
    results = {"machine": platform.platform(), "n": args.n, "rtol": RTOL, "atol": ATOL,
               "t_end": T_END, "nt": NT, "rows": rows}
    path = Path(__file__).with_name("results") / "accuracy.json"
    path.write_text(json.dumps(results, indent=2) + "\n")
    print(f"written {path}")


if __name__ == "__main__":
    main()
