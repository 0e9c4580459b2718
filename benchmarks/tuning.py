"""How long the Lyapunov tuning takes by order: design_lambdas and lyapunov_check, n = 3..9.

Run: ``python benchmarks/tuning.py [--repeat 5]``. Prints CPU-time medians per order and writes
``benchmarks/results/tuning.json``. A benchmark, not a test: no test asserts these times.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import robustpi as rp


def cpu_median(fn, repeat: int) -> float:
    """Median CPU seconds of ``fn()`` over ``repeat`` calls."""
    times = []
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return statistics.median(times)


def tables(results: dict) -> None:
    """Print the table of a results file (benchmarks/tables.py puts it in the README)."""
    print(f"CPU-time medians of {results['repeat']} runs")
    print("| order n | design_lambdas | lyapunov_check |\n|---|---|---|")
    for r in results["rows"]:
        print(f"| {r['order']} | {r['design_lambdas_s']:.3f} s | "
              f"{r['lyapunov_check_s'] * 1e3:.2f} ms |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    repeat = ap.parse_args().repeat
    rows = []
    for n in range(3, 10):
        lams = rp.tuning.design_lambdas(0.0, n=n)
        t_design = cpu_median(lambda n=n: rp.tuning.design_lambdas(0.0, n=n), repeat)
        t_check = cpu_median(lambda lams=lams: rp.tuning.lyapunov_check(lams, 0.0), 20 * repeat)
        rows.append({"order": n, "design_lambdas_s": t_design, "lyapunov_check_s": t_check})
    results = {"repeat": repeat, "rows": rows}
    tables(results)
    path = Path(__file__).with_name("results") / "tuning.json"
    path.write_text(json.dumps(results, indent=2) + "\n")
    print(f"written: {path}")


if __name__ == "__main__":
    main()
