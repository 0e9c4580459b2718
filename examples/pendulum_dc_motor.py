"""Example 2 of the paper (Sec. 3.3, Figure 2): pendulum on a DC motor.

Run ``python examples/pendulum_dc_motor.py --out DIR``; the reproduction
itself lives in :mod:`robustpi.paper.example2`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from robustpi.paper import example2


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out"), help="output directory")
    args = parser.parse_args()
    result = example2.run(args.out)
    print(result.report)
    print()
    print("paper vs toolbox:")
    for c in result.comparisons:
        verdict = "OK  " if c.passed else "DIFF"
        value = f"{c.value:.4g}" if isinstance(c.value, float) else str(c.value)
        print(f"  {verdict} {c.quantity}: paper {c.paper!r}, toolbox {value} ({c.criterion})")
    for path in result.figures:
        print(f"figure: {path}")


if __name__ == "__main__":
    main()
