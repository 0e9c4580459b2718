"""Sixth-order chain with mismatched f at two levels, designed and verified.

Run:  python examples/chain6.py --out out
Writes out/chain6.png and prints the (35') and (14) reports, the bounds on
sigma and q, and the robust verification over the uncertainty set
(b in [0.8, 1.2], the growth of f at levels 2 and 4, the matched load).
"""

from robustpi.paper import chain6
from robustpi.paper._script import script_main

if __name__ == "__main__":
    raise SystemExit(script_main(chain6.run, __doc__.splitlines()[0]))
