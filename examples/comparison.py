"""Compare the robust PI with sign SMC, boundary layer, super-twisting, twisting and linear PI.

Run:  python examples/comparison.py --out out
For the first-order plant (1), the pendulum of Sec. 3.3 and the cascade (30),
simulates every controller continuous, sampled at 1 kHz and at 100 Hz (ZOH), and the
robust PI and sign SMC also at 20 Hz and in implicit form (1 kHz, 100 Hz, 20 Hz),
writes out/comparison.md (the metrics tables) and out/comparison_u_<plant>.png
(u(t) in steady state), out/comparison_implicit_<plant>.png (u(t), explicit beside
implicit), and prints the checks of the paper's claims.
"""

from robustpi.paper import comparison
from robustpi.paper._script import script_main

if __name__ == "__main__":
    raise SystemExit(script_main(comparison.run, __doc__.splitlines()[0]))
