"""The fused right-hand side (robustpi/ensemble/_fused.py: a loop's tape, run by the one
compiled interpreter of robustpi/ensemble/_tape.py) against the numpy plan.

Four measurements, on the two cases of benchmarks/peers.py (the first-order plant under the
robust PI (13), and the pendulum of Sec. 3.3 under its sliding PI) and the cascade of
Sec. 4 (per call only):

* **per call**: one ``derivatives`` call of the bound system at N = 1 (python-control's
  layout), 10, 100, 1000, 10^4 samples, numpy plan against the tape, in one process,
  interleaved (wall-clock medians of ``timeit`` batches, microseconds per call);
* **ensemble**: ``rp.simulate(..., samples=N)`` on [0, 10] s at rtol 1e-6, atol 1e-9 (the
  per-sample BDF) with ``ROBUSTPI_FUSED`` 0 and 1 (from N = 200 on, the engine times one
  call both ways and keeps the faster), N = 10, 100, 1000: CPU seconds
  (``time.process_time``), medians of interleaved repeats, and the largest state difference;
* **per op**: where one call of the tape goes at N = 10^4, by instruction kind (the
  cumulative time of the tape's prefixes, best of interleaved runs, microseconds);
* **build**: each case's trace, tape build and verification (what a loop costs; nothing is
  compiled per loop), in a fresh process with the interpreter warm;
* **compile**: the interpreter itself, compiled cold (an empty numba cache folder) and
  loaded warm from numba's disk cache, in fresh processes: once per install.

Run: ``python benchmarks/fused.py [--n 10,100,1000] [--repeat 3]``. Writes
``benchmarks/results/fused.json``; ``python benchmarks/tables.py`` renders its tables.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent


def _peers() -> Any:
    spec = importlib.util.spec_from_file_location("_bench_peers", HERE / "peers.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def _cascade() -> Any:
    from robustpi.paper import cascade

    return cascade.system(cascade.design())


def _bound(peers: Any, case: str, n: int) -> tuple[Any, np.ndarray]:
    from robustpi.ensemble import StackedSystem

    if case == "cascade":
        eng = StackedSystem(_cascade())
        x0 = np.full(eng.nstates, 0.1)
        params: dict[str, Any] = {}
    else:
        c = peers.CASES[case]
        eng = StackedSystem(c["loop"]())
        x0 = np.array(c["x0"], dtype=float)
        params = peers.samples(case, n) if n > 1 else {}
    if n == 1:
        return eng.bind({}, 1), x0
    return eng.bind(params, n), x0[:, None] * np.linspace(0.5, 1.5, n)


def per_call(peers: Any, case: str, n: int) -> dict[str, float]:
    """Microseconds per derivatives call, numpy plan and tape, interleaved batches."""
    from robustpi.ensemble import _fused

    fns = {}
    _fused.LARGE, large = 10**9, _fused.LARGE  # the tape itself, whichever is faster
    try:
        for flag in ("0", "1"):
            os.environ["ROBUSTPI_FUSED"] = flag
            eng, X = _bound(peers, case, n)
            fn = eng.function("derivatives", X.ndim)
            assert getattr(fn, "fused", False) == (flag == "1"), eng.compiled_report().reason
            fn(0.3, X, None, None)
            fns["numpy" if flag == "0" else "fused"] = (fn, X)
    finally:
        _fused.LARGE = large
        os.environ.pop("ROBUSTPI_FUSED", None)
    timers = {k: timeit.Timer(lambda fn=fn, X=X: fn(0.3, X, None, None))
              for k, (fn, X) in fns.items()}
    number = {k: max(1, int(0.02 / max(t.timeit(5) / 5, 1e-9))) for k, t in timers.items()}
    runs: dict[str, list[float]] = {k: [] for k in timers}
    for _ in range(7):
        for k, t in timers.items():
            runs[k].append(t.timeit(number[k]) / number[k])
    return {k: 1e6 * statistics.median(v) for k, v in runs.items()}


def per_op(peers: Any, case: str, n: int = 10_000) -> dict[str, float]:
    """Microseconds of one tape call at N samples by instruction kind: the tape's prefixes
    (the first k instructions) timed interleaved, best of 3 rounds of 9; the differences."""
    from robustpi.ensemble import _fused, _tape

    _tape.warm()
    eng, X = _bound(peers, case, n)
    fz = _fused.prepare(eng)
    names = {v: k for d in (_tape.BINARY, _tape.UNARY, _tape.OPS) for k, v in d.items()}
    X = np.ascontiguousarray(X)
    dX, Y, R = np.empty_like(X), np.empty((fz.ny, n)), fz.tape.scratch(n)
    E, H, T = np.zeros((fz.ne, 1)), np.zeros((0, 1)), np.zeros(0)
    prefixes = [np.ascontiguousarray(fz.code[:k]) for k in range(len(fz.code) + 1)]
    best = [np.inf] * len(prefixes)
    for _ in range(3):
        for k, code in enumerate(prefixes):
            for _ in range(9):
                t0 = time.perf_counter()
                _tape.evaluate(code, fz.consts, 0.3, T, X, E, H, fz.P, dX, Y, R)
                best[k] = min(best[k], time.perf_counter() - t0)
    out: dict[str, float] = {"total": 1e6 * best[-1]}
    for k in range(1, len(prefixes)):
        op = int(fz.code[k - 1, 0]) & (_tape.UNIFORM - 1)
        name = names.get(op, str(op))
        out[name] = out.get(name, 0.0) + 1e6 * (best[k] - best[k - 1])
    return out


def ensemble(peers: Any, case: str, n: int, repeat: int) -> dict[str, Any]:
    """CPU seconds of rp.simulate with N samples, numpy and fused, and the state difference."""
    params = peers.samples(case, n)
    states, times = {}, {"0": [], "1": []}
    for flag in ("0", "1"):  # warm up (and compile)
        os.environ["ROBUSTPI_FUSED"] = flag
        states[flag] = peers.run_robustpi(case, params)
    for _ in range(repeat):
        for flag in ("0", "1"):
            os.environ["ROBUSTPI_FUSED"] = flag
            t0 = time.process_time()
            peers.run_robustpi(case, params)
            times[flag].append(time.process_time() - t0)
    return {"numpy_s": statistics.median(times["0"]), "fused_s": statistics.median(times["1"]),
            "max_state_diff": float(np.max(np.abs(states["1"] - states["0"])))}


_BUILD = """
import sys, time
sys.path.insert(0, {here!r})
import importlib.util
from robustpi.ensemble import _tape
_tape.warm()
spec = importlib.util.spec_from_file_location("_bench_fused", {path!r})
mod = importlib.util.module_from_spec(spec); sys.modules[spec.name] = mod
spec.loader.exec_module(mod)
peers = mod._peers()
eng, X = mod._bound(peers, {case!r}, 1)
t0 = time.perf_counter()
rep = eng.compiled_report()
print(rep.compiled, time.perf_counter() - t0, rep.compile_seconds, len(rep.source.splitlines()) - 1)
"""

_VM = """
import time
t0 = time.perf_counter()
import numba  # noqa: F401
t_numba = time.perf_counter() - t0
from robustpi.ensemble import _tape
t0, c0 = time.perf_counter(), time.process_time()
_tape.warm()
print(time.perf_counter() - t0, time.process_time() - c0, t_numba)
"""


def build_times(case: str) -> dict[str, float]:
    """A loop's cost in a fresh process (interpreter warm): trace and tape build, and the
    whole of it with the verification against the numpy plan."""
    code = _BUILD.format(here=str(HERE), path=str(Path(__file__).resolve()), case=case)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    ok, total, build, ninstr = res.stdout.split()[-4:]
    assert ok == "True", res.stdout
    return {"build_s": float(build), "prepare_s": float(total), "instructions": int(ninstr)}


def compile_times() -> dict[str, float]:
    """The interpreter compiled cold (empty numba cache) and loaded warm (fresh processes)."""
    with tempfile.TemporaryDirectory() as folder:
        env = dict(os.environ, NUMBA_CACHE_DIR=folder)
        out = {}
        for label in ("cold", "warm"):
            res = subprocess.run([sys.executable, "-c", _VM], env=env, capture_output=True,
                                 text=True, check=True)
            seconds, cpu, numba_s = res.stdout.split()[-3:]
            out[f"{label}_s"] = float(seconds)
            out[f"{label}_cpu_s"] = float(cpu)
            out["numba_import_s"] = float(numba_s)
    return out


def tables(results: dict[str, Any]) -> None:
    """Print the tables of a results file (benchmarks/tables.py puts them in the README)."""
    print("One derivatives call (microseconds, wall-clock medians), numpy plan and tape; "
          "in brackets numpy over tape")
    ns = sorted({r["n"] for r in results["per_call"]})
    print("| case | " + " | ".join(f"N = {n}" for n in ns) + " |")
    print("|---|" + "---|" * len(ns))
    for case in dict.fromkeys(r["case"] for r in results["per_call"]):
        cells = []
        for n in ns:
            r = next(r for r in results["per_call"] if r["case"] == case and r["n"] == n)
            cells.append(f"{r['numpy']:.1f} / {r['fused']:.1f} ({r['numpy'] / r['fused']:.1f}x)")
        print(f"| {case} | " + " | ".join(cells) + " |")
    print()
    for case, ops in results.get("per_op", {}).items():
        parts = sorted(((v, k) for k, v in ops.items() if k != "total"), reverse=True)
        print(f"{case}, one tape call at N = 10^4: {ops['total']:.0f} us; by kind: "
              + ", ".join(f"{k} {v:.0f}" for v, k in parts if v >= 1.0))
    print()
    print(f"rp.simulate with N samples (CPU seconds, medians of {results['repeat']} interleaved "
          "repeats), numpy plan and tape")
    print("| case | N | numpy | fused | numpy / fused | max state diff |")
    print("|---|---|---|---|---|---|")
    for r in results["ensemble"]:
        print(f"| {r['case']} | {r['n']} | {r['numpy_s']:.3f} s | {r['fused_s']:.3f} s | "
              f"{r['numpy_s'] / r['fused_s']:.2f} | {r['max_state_diff']:.1e} |")
    print()
    print("A loop's cost (fresh process, interpreter warm): trace and tape build, and with "
          "the verification against the numpy plan, milliseconds")
    print("| case | instructions | trace + build | with verification |")
    print("|---|---|---|---|")
    for case, c in results["build"].items():
        print(f"| {case} | {c['instructions']} | {1e3 * c['build_s']:.1f} | "
              f"{1e3 * c['prepare_s']:.1f} |")
    print()
    c = results["compile"]
    print(f"The interpreter (once per install): compiled cold {c['cold_s']:.1f} s "
          f"({c.get('cold_cpu_s', float('nan')):.1f} s of CPU), loaded warm from numba's cache "
          f"{c['warm_s']:.2f} s (numba's own import {c['numba_import_s']:.2f} s apart)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", default="10,100,1000", help="comma-separated ensemble sizes")
    ap.add_argument("--calls", default="1,10,100,1000,10000", help="per-call sample counts")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    peers = _peers()
    results: dict[str, Any] = {"machine": platform.platform(), "repeat": args.repeat,
                               "per_call": [], "per_op": {}, "ensemble": [], "build": {},
                               "compile": compile_times()}
    print("compile", results["compile"], flush=True)
    for case in [*peers.CASES, "cascade"]:
        results["per_op"][case] = per_op(peers, case)
        print(case, "per op", results["per_op"][case], flush=True)
        results["build"][case] = build_times(case)
        print(case, "build", results["build"][case], flush=True)
        for n in (int(v) for v in args.calls.split(",")):
            results["per_call"].append({"case": case, "n": n} | per_call(peers, case, n))
            print(case, "call", results["per_call"][-1], flush=True)
        if case not in peers.CASES:
            continue
        for n in (int(v) for v in args.n.split(",")):
            results["ensemble"].append({"case": case, "n": n}
                                       | ensemble(peers, case, n, args.repeat))
            print(case, "ensemble", results["ensemble"][-1], flush=True)
    tables(results)
    path = HERE / "results" / "fused.json"
    path.write_text(json.dumps(results, indent=2) + "\n")
    print(f"written {path}")


if __name__ == "__main__":
    main()
