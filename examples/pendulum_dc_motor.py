"""Example 2 of the paper (Sec. 3.3, Figure 2): pendulum on a DC motor.

Run ``python examples/pendulum_dc_motor.py --out DIR``; the reproduction
itself lives in :mod:`robustpi.paper.example2`.
"""

from robustpi.paper import example2
from robustpi.paper._script import script_main

if __name__ == "__main__":
    raise SystemExit(script_main(example2.run, __doc__.splitlines()[0]))
