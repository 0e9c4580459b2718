"""Simulate the fourth-order cascade of Sec. 3.2 (Proposition 4) with robust PI (32).

Run:  python examples/cascade.py --out out
Writes out/cascade_prop4.png and prints the (35) and (14) reports, the bounds
on sigma and q, and the checks of Proposition 4 (the paper gives no numbers
for this example).
"""

from __future__ import annotations

import argparse

from robustpi.paper import cascade


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out", help="output folder (default: out)")
    args = parser.parse_args(argv)
    result = cascade.run(args.out)
    print(result.report)
    print()
    print("Paper vs toolbox:")
    for c in result.comparisons:
        print(f"  [{'PASS' if c.passed else 'FAIL'}] {c.quantity}: paper {c.paper!r}, "
              f"toolbox {c.value!r} ({c.criterion})")
    for path in result.figures:
        print(f"figure: {path}")
    return 0 if result.passed else 1


if __name__ == "__main__":
    raise SystemExit(main())
