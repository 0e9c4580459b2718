"""Reproduce Example 1 of the paper (Figure 1): robust PI tracking of sin(t/2).

Run:  python examples/first_order.py --out out
Writes out/example1_first_order.png and prints the design report of (14)
and the comparison with the paper's figures.
"""

from robustpi.paper import example1
from robustpi.paper._script import script_main

if __name__ == "__main__":
    raise SystemExit(script_main(example1.run, __doc__.splitlines()[0]))
