"""Per-call cost of the engine's right-hand side, before and after a change, side by side.

For Example 1 (Sec. 2), Example 2 (the pendulum of Sec. 3.3) and the cascade of Sec. 3.2,
one sample in python-control's layout (N = 1) and a stack of N = 64, it measures the median
time of one call of (a) the generated derivative-only right-hand side
(``StackedSystem.compiled_rhs(ndim, derivatives_only=True)``, what every integrator step
calls) and (b) the plain interpreter of the same plan (``robustpi.ensemble._plan.interpret``,
the reference the generated functions are tested against); and for the sampled loops of the
paper's comparison (:mod:`robustpi.paper.comparison`: the robust PI of Example 1 explicit at
1 kHz, of the cascade explicit and implicit at 1 kHz, the cascade's sign SMC implicit at
1 kHz) (c) one call of the generated instant function ``compiled_sample(1)`` (the discrete
block's output and update at a sample instant, a new instant at every call) and (d) one
derivative-only right-hand side between instants (the plant and the held output). Each tree is
measured in its own
process (``PYTHONPATH=tree``), the trees alternating, ``--repeat`` rounds each (medians over
rounds of the best of 5 timings of 2000 calls). Give ``--before TREE`` (a checkout of the
code before the change, e.g. ``git worktree add /tmp/before main``) to get ratios.

It prints a table and writes ``benchmarks/results/engine_call.json``.
Run: ``python benchmarks/engine_call.py [--before TREE] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
TREE = HERE.parent
CALLS = 2000
SAMPLES = 1000

_PROBE = r"""
import json, sys, timeit
import numpy as np
from robustpi.ensemble import StackedSystem
from robustpi.paper import cascade, example1, example2
try:
    from robustpi.ensemble import _plan
except ImportError:  # a tree before the plan existed
    _plan = None
systems = {"example1": example1.system(), "example2": example2.system(),
           "cascade": cascade.system(cascade.design())}
out = {}
for name, sys_ in systems.items():
    for N in (1, 64):
        eng = StackedSystem(sys_).bind({}, N)
        n = eng.nstates
        X = np.full((n,) if N == 1 else (n, N), 0.1)
        fn = eng.compiled_rhs(X.ndim, derivatives_only=True)
        row = {"generated": min(timeit.repeat(lambda: fn(0.3, X, None, None),
                                              number=CALLS, repeat=5)) / CALLS}
        if _plan is not None:
            plan = eng.plan("derivatives", X.ndim)
            row["interpreted"] = min(timeit.repeat(
                lambda: _plan.interpret(plan, eng, 0.3, X, None, None),
                number=CALLS, repeat=5)) / CALLS
        out[f"{name} N={N}"] = row
from robustpi.discontinuous import closed_loop
from robustpi.digital import discretize
from robustpi.paper import comparison
cmp = comparison.cases()
for key, label, method in (("first_order", "robust PI (13)", "explicit"),
                           ("cascade", "robust PI (32)", "explicit"),
                           ("cascade", "robust PI (32)", "implicit"),
                           ("cascade", "sign SMC (2)", "implicit")):
    case = cmp[key]
    d = discretize(case.controllers[label][0](), 1e-3, method, b_hat=case.b_hat)
    loop = closed_loop(case.plant(), d, case.ref())
    eng = StackedSystem(loop).bind({}, 1)
    X = np.array(list(case.x0) + [0.0] * d.nstates, dtype=float)
    sample, stage = eng.compiled_sample(1), eng.compiled_rhs(1, derivatives_only=True)
    ts = [k * 1e-3 for k in range(SAMPLES)]
    def instants():
        Xn = X.copy()
        for k, t in enumerate(ts):
            sample(t, X, None, k, Xn)
    sample(0.0, X, None, 0, X.copy())
    row = {"sample": min(timeit.repeat(instants, number=1, repeat=5)) / SAMPLES,
           "between": min(timeit.repeat(lambda: stage(0.3, X, None, None),
                                        number=CALLS, repeat=5)) / CALLS}
    out[f"{key} {label} {method} 1 kHz"] = row
print(json.dumps(out))
""".replace("CALLS", str(CALLS)).replace("SAMPLES", str(SAMPLES))


def probe(tree: Path) -> dict[str, dict[str, float]]:
    """One round of timings in a fresh process with ``tree`` first on the path."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    done = subprocess.run([sys.executable, "-c", _PROBE], env=env, cwd=tree, capture_output=True,
                          text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def median(values: list[float]) -> float:
    v = sorted(values)
    return v[len(v) // 2] if len(v) % 2 else 0.5 * (v[len(v) // 2 - 1] + v[len(v) // 2])


WHATS = ("generated", "interpreted", "sample", "between")
"""The figures of a probe row: continuous right-hand sides, sampled-loop instants."""


def tables(result: dict[str, Any]) -> None:
    """Print the tables of a results file: the continuous right-hand sides, the sampled loops."""
    for kind in ("generated", "sample"):
        rows = [r for r in result["rows"] if any(k.startswith(kind) for k in r)]
        if not rows:
            continue
        keys = list(dict.fromkeys(k for r in rows for k in r))
        print("| " + " | ".join(keys) + " |")
        print("|" + "---|" * len(keys))
        for row in rows:
            print("| " + " | ".join(str(row.get(k, "")) for k in keys) + " |")
        print()


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", type=Path, default=None, help="tree of the code before")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    trees = {"after": TREE} | ({"before": args.before.resolve()} if args.before else {})
    rounds: dict[str, list[dict[str, dict[str, float]]]] = {k: [] for k in trees}
    for _ in range(args.repeat):
        for label, tree in trees.items():
            rounds[label].append(probe(tree))
    rows = []
    for case in rounds["after"][0]:
        row: dict[str, Any] = {"case": case}
        for label in trees:
            for what in WHATS:
                vals = [r[case][what] for r in rounds[label] if what in r[case]]
                if vals:
                    row[f"{what} {label} [us]"] = round(1e6 * median(vals), 3)
        main_what = "generated" if "generated after [us]" in row else "sample"
        if f"{main_what} before [us]" in row:
            row["before / after"] = round(row[f"{main_what} before [us]"]
                                          / row[f"{main_what} after [us]"], 3)
        if "interpreted after [us]" in row:
            row["interpreted / generated"] = round(row["interpreted after [us]"]
                                                   / row["generated after [us]"], 3)
        rows.append(row)
    result = {"machine": platform.machine(), "python": platform.python_version(),
              "cpus": os.cpu_count(), "repeat": args.repeat, "calls": CALLS,
              "before": str(args.before) if args.before else None, "rows": rows}
    tables(result)
    out = HERE / "results" / "engine_call.json"
    out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {out}")
    return result


if __name__ == "__main__":
    main()
