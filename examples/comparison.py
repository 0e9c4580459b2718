"""Compare the robust PI with sign SMC, boundary layer, super-twisting, twisting and linear PI.

Run:  python examples/comparison.py --out out
For the first-order plant (1), the pendulum of Sec. 3.3 and the cascade (30),
simulates every controller continuous, sampled at 1 kHz and at 100 Hz (ZOH),
writes out/comparison.md (the metrics tables) and out/comparison_u_<plant>.png
(u(t) in steady state), and prints the checks of the paper's claims.
"""

from __future__ import annotations

import argparse

from robustpi.paper import comparison


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out", help="output folder (default: out)")
    args = parser.parse_args(argv)
    result = comparison.run(args.out)
    print(result.report)
    print()
    print("Paper vs toolbox:")
    for c in result.comparisons:
        print(f"  [{'PASS' if c.passed else 'FAIL'}] {c.quantity}: paper {c.paper!r}, "
              f"toolbox {c.value!r} ({c.criterion})")
    for path in result.figures:
        print(f"figure: {path}")
    print(f"table: {result.data['markdown']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
