"""Every kind of loop the package ships, for tests that must cover all of them.

The paper's loops (:mod:`robustpi.paper`: Example 1, the pendulum in both controller forms,
the cascade, the chain of order 6, every controller of the comparison continuous and
digital, explicit and implicit), and the CLI's kinds (the loops of ``examples/specs``).
Each entry is ``name -> (system, initial state)``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

SPECS = Path(__file__).parents[1] / "examples" / "specs"


def paper_loops() -> dict[str, tuple[Any, np.ndarray]]:
    from robustpi.digital import discretize
    from robustpi.discontinuous import closed_loop
    from robustpi.paper import cascade, chain6, comparison, example1, example2

    out: dict[str, tuple[Any, np.ndarray]] = {}

    def add(name: str, sys: Any, x0: Any = None) -> None:
        x = np.full(sys.nstates, 0.1) if x0 is None else np.asarray(x0, dtype=float)
        out[name] = (sys, x)

    add("example1", example1.system(), [example1.Y0, 0.0])
    add("example2", example2.system())
    add("example2 paper23", example2.system(form="paper23"))
    add("cascade", cascade.system(cascade.design()))
    add("chain6", chain6.system(chain6.design()))
    for key, case in comparison.cases().items():
        for label, (factory, _) in case.controllers.items():
            ctrl = factory()
            loop = closed_loop(case.plant(), ctrl, case.ref())
            add(f"comparison {key} {label}", loop, list(case.x0) + [0.1] * ctrl.nstates)
            if label.startswith(("robust PI", "sign SMC")):
                for form in ("explicit", "implicit"):
                    digital = discretize(factory(), 1e-2, form, b_hat=case.b_hat)
                    loop = closed_loop(case.plant(), digital, case.ref())
                    add(f"comparison {key} {label} {form}", loop,
                        list(case.x0) + [0.0] * digital.nstates)
    return out


def spec_loops() -> dict[str, tuple[Any, np.ndarray]]:
    import robustpi.design as rd

    out = {}
    for path in sorted(SPECS.glob("*.toml")):
        loop = rd.design(path).loop
        out[f"spec {path.stem}"] = (loop, np.full(loop.nstates, 0.1))
    return out


def shipped_loops() -> dict[str, tuple[Any, np.ndarray]]:
    return paper_loops() | spec_loops()
