"""The cold start: what numba compiles on the first run after installing, and for how long.

Every measurement runs in a fresh process with an empty ``NUMBA_CACHE_DIR`` (a cold cache,
as just after installing) and, for comparison, again with the cache that process filled:

* **per function**: each function numba compiles, its own compile CPU time (``numba:compile``
  events, callees' compiles subtracted from their callers') and its specializations, during
  ``robustpi._warm.warm_all()`` (the module list and each module's CPU time with it);
* **first runs**: what a user waits for in a script (``import control``, ``import robustpi``,
  then the first ``robustpi.simulate``) for an ensemble (N = 100, the per-sample BDF) and a
  single run, cold and warm, wall-clock and CPU.

Run: ``python benchmarks/cold_start.py``. Writes ``benchmarks/results/cold_start.json`` and
prints the tables. CPU times are the ones to read on a shared machine.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent

_WARM = r"""
import json, time
from numba.core import event
stack, own, sigs = [], {}, {}
class L(event.Listener):
    def on_start(self, ev):
        stack.append([time.process_time(), 0.0])
    def on_end(self, ev):
        start, child = stack.pop()
        d = time.process_time() - start
        fn = ev.data["dispatcher"].py_func
        name = fn.__module__ + "." + fn.__qualname__
        own[name] = own.get(name, 0.0) + d - child
        sigs[name] = sigs.get(name, 0) + 1
        if stack:
            stack[-1][1] += d
event.register("numba:compile", L())
from robustpi import _warm
done = _warm.warm_all()
print(json.dumps({"modules": [[w.module, w.seconds, w.cpu_seconds, w.compiled] for w in done],
                  "functions": {k: [own[k], sigs[k]] for k in own}}))
"""

_FIRST = r"""
import json, os, sys, time
t0, c0 = time.perf_counter(), time.process_time()
import numpy as np
import control as ct
t1, c1 = time.perf_counter(), time.process_time()
import robustpi as rp
from robustpi.paper import example1
t2, c2 = time.perf_counter(), time.process_time()
loop = ct.interconnect([rp.plants.first_order(lambda y, t, p: p["a"] * np.sin(y) + 0 * t, b=1.0,
                                              params={"a": 0.3}),
                        rp.controllers.robust_pi(example1.GAINS)], inplist=[],
                       outlist=["plant.y"], outputs=["y"], name="loop")
kw = {"samples": {"plant.a": np.linspace(-1.0, 1.0, 100)}} if sys.argv[1] == "ensemble" else {}
rp.simulate(loop, np.linspace(0.0, 10.0, 201), initial_state=[0.3, 0.0], progress=False, **kw)
t3, c3 = time.perf_counter(), time.process_time()
print(json.dumps({"import_control": [t1 - t0, c1 - c0], "import_robustpi": [t2 - t1, c2 - c1],
                  "first_simulate": [t3 - t2, c3 - c2], "total": [t3 - t0, c3 - c0]}))
"""


def _run(script: str, cache: Path, *args: str) -> tuple[dict[str, Any], str]:
    env = os.environ | {"NUMBA_CACHE_DIR": str(cache), "PYTHONPATH": str(HERE.parent)}
    env.pop("ROBUSTPI_COMPILED", None)
    done = subprocess.run([sys.executable, "-c", script, *args], env=env, capture_output=True,
                          text=True, timeout=1800, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1]), done.stderr


def main() -> None:
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        out["warmup_cold"], _ = _run(_WARM, Path(tmp) / "w")
        out["warmup_warm"], _ = _run(_WARM, Path(tmp) / "w")
        for case in ("ensemble", "single"):
            cache = Path(tmp) / case
            cold, err = _run(_FIRST, cache, case)
            warm, _ = _run(_FIRST, cache, case)
            out[case] = {"cold": cold, "warm": warm, "notice": err.strip()}
    (HERE / "results" / "cold_start.json").write_text(json.dumps(out, indent=1) + "\n")
    print("| function | own compile CPU s | specializations |\n|---|---|---|")
    for name, (cpu, n) in sorted(out["warmup_cold"]["functions"].items(), key=lambda kv: -kv[1][0]):
        print(f"| {name} | {cpu:.2f} | {n} |")
    print("\n| module | cold: wall s / CPU s / functions compiled | warm: wall s / CPU s |\n"
          "|---|---|---|")
    for (m, s, c, k), (_, s2, c2, _) in zip(out["warmup_cold"]["modules"],
                                            out["warmup_warm"]["modules"], strict=True):
        print(f"| {m} | {s:.2f} / {c:.2f} / {k} | {s2:.2f} / {c2:.2f} |")
    print("\n| first run | cache | import control | import robustpi | first simulate | total |\n"
          "|---|---|---|---|---|---|")
    for case in ("ensemble", "single"):
        for state in ("cold", "warm"):
            r = out[case][state]
            cells = " | ".join(f"{r[k][0]:.2f} s ({r[k][1]:.2f} CPU)" for k in
                               ("import_control", "import_robustpi", "first_simulate", "total"))
            print(f"| {case} | {state} | {cells} |")
        print(f"notice ({case}, cold): {out[case]['notice'] or '(none)'}")


if __name__ == "__main__":
    main()
