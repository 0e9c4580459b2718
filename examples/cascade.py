"""Simulate the fourth-order cascade of Sec. 3.2 (Proposition 4) with robust PI (32).

Run:  python examples/cascade.py --out out
Writes out/cascade_prop4.png and prints the (35) and (14) reports, the bounds
on sigma and q, and the checks of Proposition 4 (the paper gives no numbers
for this example).
"""

from robustpi.paper import cascade
from robustpi.paper._script import script_main

if __name__ == "__main__":
    raise SystemExit(script_main(cascade.run, __doc__.splitlines()[0]))
