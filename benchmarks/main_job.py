"""Where the main job's time goes: ``robustpi reproduce -j 2``, its examples, the comparison's runs.

Three measurements, each optional:

* ``--reproduce``: the main job itself (the README's first command) in a fresh process,
  ``--repeat`` times: its wall time and CPU time (its own and its workers'), with the load
  average before each run (the machine may be shared);
* ``--examples``: each example of :mod:`robustpi.paper` (``run(out)``) alone in a fresh
  process: CPU seconds, its workers' included (the comparison runs a pool of its own);
* ``--runs``: the comparison's single runs (:func:`robustpi.paper.comparison.simulate_case`
  for every plant, controller and setting) in this process, each timed in CPU seconds, the
  repeats interleaved (every run once, then every run again), medians per run; the table sums
  them by (plant, setting). With ``--variants`` every run is also timed, interleaved, on the
  engine's earlier paths (:data:`VARIANTS`: the drivers stepping from Python on the tape,
  and the numpy right-hand side), kept as ``runs_before`` and ``runs_numpy``.

Run: ``python benchmarks/main_job.py [--reproduce] [--examples] [--runs] [--repeat 3]`` (no
flag: all three). It prints the tables and writes ``benchmarks/results/main_job.json`` (or
``--out FILE``; a measurement not asked for keeps its previous figures). Give ``--tree DIR``
to measure another checkout (``git clone`` of a branch) with the same script. The figures of
an earlier tree measured beside it (at the same time, so under the same load) may be kept in
the results file as ``runs_before`` and ``reproduce_before`` (each with a ``note``): the
tables show them beside.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "main_job.json"

_EXAMPLE = r"""
import importlib, json, resource, sys, tempfile, time
t0 = time.perf_counter()
mod = importlib.import_module("robustpi.paper." + sys.argv[1])
import matplotlib
matplotlib.use("Agg")
c0 = time.process_time()
w0 = time.perf_counter()
with tempfile.TemporaryDirectory() as tmp:
    mod.run(tmp)
own = time.process_time() - c0
kids = resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps({"cpu": own + kids.ru_utime + kids.ru_stime, "wall": time.perf_counter() - w0,
                  "import": w0 - t0}))
"""


def _env(tree: Path) -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=str(tree), MPLBACKEND="Agg")


def load() -> float:
    """The 1-minute load average (what else the machine is running)."""
    return os.getloadavg()[0]


def reproduce_once(tree: Path, jobs: int) -> dict[str, float]:
    """One ``robustpi reproduce -j jobs --quiet`` in a fresh process: wall and CPU seconds."""
    before = load()
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-m", "robustpi.cli", "reproduce", "-j",
                                 str(jobs), "--quiet", "--out", tmp], env=_env(tree), cwd=tmp,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
    # the workers are the command's children; their CPU is in its rusage once it reaped them
    return {"wall": wall, "cpu": usage.ru_utime + usage.ru_stime, "load_before": before,
            "exit": proc.returncode}


def example_once(tree: Path, name: str) -> dict[str, float]:
    """One example's ``run(out)`` in a fresh process: CPU (its workers' too), wall, import."""
    done = subprocess.run([sys.executable, "-c", _EXAMPLE, name], env=_env(tree), cwd=tree,
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


VARIANTS = {
    "compiled": "the tape, the compiled fixed-step segments and BDF rounds (today's default)",
    "python drivers": "the tape, the drivers stepping from Python (driver.COMPILED_DRIVERS "
                      "False)",
    "numpy": "the numpy right-hand side, the drivers stepping from Python (ROBUSTPI_FUSED=0)",
}
"""The engine's paths ``--variants`` measures beside each other, in one process."""


def _variant(name: str) -> Any:
    """A context that runs the engine on path ``name`` of :data:`VARIANTS`."""
    import contextlib

    from robustpi.ensemble import driver

    @contextlib.contextmanager
    def ctx() -> Any:
        saved = driver.COMPILED_DRIVERS, os.environ.get("ROBUSTPI_FUSED")
        driver.COMPILED_DRIVERS = name == "compiled"
        if name == "numpy":
            os.environ["ROBUSTPI_FUSED"] = "0"
        try:
            yield
        finally:
            driver.COMPILED_DRIVERS = saved[0]
            if saved[1] is None:
                os.environ.pop("ROBUSTPI_FUSED", None)
            else:
                os.environ["ROBUSTPI_FUSED"] = saved[1]

    return ctx()


def comparison_runs(repeat: int, variants: tuple[str, ...] = ("compiled",)
                    ) -> dict[str, dict[str, Any]]:
    """Every single run of the comparison, CPU seconds, ``repeat`` interleaved rounds, on
    each of the engine's paths ``variants`` (interleaved too: each run on every path in
    turn); {variant: runs}."""
    from robustpi.paper import comparison

    cases = comparison.cases()
    jobs = comparison._jobs(cases)
    times: dict[str, dict[tuple[str, str, str], list[float]]] = {
        v: defaultdict(list) for v in variants}
    for _ in range(repeat):
        for key, label, setting in jobs:
            for v in variants:
                with _variant(v):
                    t0 = time.process_time()
                    comparison.simulate_case(cases[key], label, setting)
                    times[v][(key, label, setting)].append(time.process_time() - t0)
    out = {}
    for v in variants:
        runs = [{"plant": k, "controller": lab, "setting": st, "cpu": statistics.median(t)}
                for (k, lab, st), t in times[v].items()]
        out[v] = {"repeat": repeat, "runs": runs, "total": sum(r["cpu"] for r in runs),
                  "note": VARIANTS[v]}
    return out


def _group(setting: str) -> str:
    return setting if setting == "continuous" else setting.replace("+estimate", "")


def tables(results: dict[str, Any]) -> None:
    """Print the tables of a results file (benchmarks/tables.py puts them in the README)."""
    rep = results.get("reproduce")
    if rep:
        loads = ", ".join(f"{r['load_before']:.2f}" for r in rep["rounds"])
        print(f"`robustpi reproduce -j {rep['jobs']}`, {len(rep['rounds'])} runs "
              f"(load average before each: {loads})")
        print("| run | wall [s] | CPU [s] |\n|---|---|---|")
        for i, r in enumerate(rep["rounds"], 1):
            print(f"| {i} | {r['wall']:.1f} | {r['cpu']:.1f} |")
        print(f"| median | {rep['wall']:.1f} | {rep['cpu']:.1f} |")
        for r in results.get("reproduce_before", []):
            print(f"| before: {r['note']} | {r['wall']:.1f} | {r['cpu']:.1f} |")
    ex = results.get("examples")
    if ex:
        print(f"\nEach example alone, CPU seconds (its workers' included), medians of "
              f"{ex['repeat']}")
        print("| example | CPU [s] |\n|---|---|")
        for name, cpu in sorted(ex["cpu"].items(), key=lambda kv: -kv[1]):
            print(f"| {name} | {cpu:.1f} |")
        print(f"| total | {sum(ex['cpu'].values()):.1f} |")
    runs = results.get("runs")
    if runs:
        before = results.get("runs_before")
        numpy_runs = results.get("runs_numpy")
        by, was = _by_group(runs), _by_group(before) if before else {}
        old = _by_group(numpy_runs) if numpy_runs else {}
        worst = max(runs["runs"], key=lambda r: r["cpu"])
        print(f"\nThe comparison's {len(runs['runs'])} runs in one process, CPU seconds by "
              f"(plant, setting), medians of {runs['repeat']}: {runs['total']:.1f} s in all"
              + (f" ({before['total']:.1f} s before: {before['note']})" if before else "")
              + f"; the longest run {worst['plant']}, {worst['controller']}, "
              f"{worst['setting']}: {worst['cpu']:.2f} s")
        if numpy_runs:
            print(f"(before: {before['note']}, {before['total']:.1f} s; numpy: "
                  f"{numpy_runs['note']}, {numpy_runs['total']:.1f} s)")
        if before:
            print("| plant | setting | runs | CPU [s] | before [s] |" + (
                " numpy [s] |" if numpy_runs else "") + "\n|---|---|---|---|---|" + (
                "---|" if numpy_runs else ""))
        else:
            print("| plant | setting | runs | CPU [s] |\n|---|---|---|---|")
        for key, v in sorted(by.items(), key=lambda kv: -sum(kv[1])):
            tail = f" {sum(was[key]):.2f} |" if before else ""
            tail += f" {sum(old[key]):.2f} |" if numpy_runs else ""
            print(f"| {key[0]} | {key[1]} | {len(v)} | {sum(v):.2f} |{tail}")


def _by_group(runs: dict[str, Any]) -> dict[tuple[str, str], list[float]]:
    by: dict[tuple[str, str], list[float]] = defaultdict(list)
    for r in runs["runs"]:
        by[(r["plant"], _group(r["setting"]))].append(r["cpu"])
    return by


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reproduce", action="store_true", help="time the main job itself")
    ap.add_argument("--examples", action="store_true", help="time each example alone")
    ap.add_argument("--runs", action="store_true", help="time the comparison's runs")
    ap.add_argument("--variants", action="store_true",
                    help="with --runs: time every run on each of the engine's paths too")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=2, help="reproduce -j (default 2)")
    ap.add_argument("--tree", type=Path, default=HERE.parent, help="the checkout to measure")
    ap.add_argument("--out", type=Path, default=RESULTS, help="the results file")
    args = ap.parse_args(argv)
    every = not (args.reproduce or args.examples or args.runs)
    tree = args.tree.resolve()
    results: dict[str, Any] = json.loads(args.out.read_text()) if args.out.exists() else {}
    results |= {"machine": platform.machine(), "python": platform.python_version(),
                "cpus": os.cpu_count()}
    if every or args.reproduce:
        rounds = [reproduce_once(tree, args.jobs) for _ in range(args.repeat)]
        results["reproduce"] = {"jobs": args.jobs, "rounds": rounds,
                                "wall": statistics.median(r["wall"] for r in rounds),
                                "cpu": statistics.median(r["cpu"] for r in rounds)}
    if every or args.examples:
        sys.path.insert(0, str(tree))
        from robustpi.cli import discover_examples

        names = discover_examples()
        got: dict[str, list[float]] = defaultdict(list)
        for _ in range(args.repeat):  # interleaved: every example, then every example again
            for name in names:
                got[name].append(example_once(tree, name)["cpu"])
        results["examples"] = {"repeat": args.repeat,
                               "cpu": {n: statistics.median(v) for n, v in got.items()}}
    if every or args.runs:
        sys.path.insert(0, str(tree))
        variants = tuple(VARIANTS) if args.variants else ("compiled",)
        got_runs = comparison_runs(args.repeat, variants)
        results["runs"] = got_runs["compiled"]
        if args.variants:  # the earlier paths measured beside it, in the same process
            results["runs_before"] = got_runs["python drivers"]
            results["runs_numpy"] = got_runs["numpy"]
    results["load_after"] = load()
    tables(results)
    args.out.write_text(json.dumps(results, indent=1) + "\n")
    print(f"wrote {args.out}")
    return results


if __name__ == "__main__":
    main()
