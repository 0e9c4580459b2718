"""Reproduce Example 1 of the paper (Figure 1): robust PI tracking of sin(t/2).

Run:  python examples/first_order.py --out out
Writes out/example1_first_order.png and prints the design report of (14)
and the comparison with the paper's figures.
"""

from __future__ import annotations

import argparse

from robustpi.paper import example1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out", help="output folder (default: out)")
    args = parser.parse_args(argv)
    result = example1.run(args.out)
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
