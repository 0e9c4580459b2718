"""The README's quick start: design checks, one run, one ensemble, the figure saved.

Run: ``python examples/quick_start.py --out out`` (writes ``out/quick_start.png``). The body of
:func:`main` between its two marker comments is the README's quick start, line for line
(``tests/test_readme.py`` checks it).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")


def main(out: Path) -> Path:
    """Run the quick start and save ``out/quick_start.png``; return that path."""
    # README quick start: begin
    import numpy as np

    import robustpi as rp

    gains = rp.RobustPIGains(kp=3, kd=1, L=50, M1=3, M2=2,
                             gamma=rp.Gamma(rp.ARCTAN, beta0=1, beta1=1, kappa=0.5))
    print(rp.tuning.check_conditions(gains, rbar=1.5))             # conditions (14): PASS
    plant = rp.plants.first_order(lambda y, t, p: p["a"] * np.sin(t / 4) + np.sin(y),
                                  params={"a": rp.UncertainReal(0.5, plusminus=0.1)})
    ctrl = rp.controllers.robust_pi(gains)                         # input y, output u, state z
    loop = rp.interconnect([plant, ctrl], inplist=[], outlist=["plant.y", "ctrl.u"],
                           outputs=["y", "u"], name="loop")
    t = np.linspace(0, 20, 2001)
    resp = rp.simulate(loop, t, initial_state=[0.2, 0.0])          # a control.TimeResponseData
    print(f"y_bar of (16) = {rp.tuning.ultimate_bound(gains, 1.5):.6f}, "
          f"max |y| after 5 s = {np.max(np.abs(resp.outputs[0, t >= 5])):.6f}")
    ens = rp.simulate(loop, t, initial_state=[0.2, 0.0],           # 100 plants in one stacked run
                      samples=plant.uncertainty.sample(100, rng=0))
    cplt = ens.plot_band(["y", "u"], band="envelope", traces=5)    # a control.ControlPlot
    cplt.figure.suptitle("robust PI (13) on plant (1): 100 values of a in [0.4, 0.6]")
    out.mkdir(parents=True, exist_ok=True)
    cplt.figure.savefig(out / "quick_start.png", dpi=110, bbox_inches="tight")
    # README quick start: end
    return out / "quick_start.png"


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out"))
    print(f"figure: {main(ap.parse_args().out)}")
