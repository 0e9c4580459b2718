"""The design workflow: spec -> gains -> loop -> check -> verify -> report, and saving.

The steps of ``robustpi design SPEC.toml``, from Python or Jupyter:

>>> import robustpi.design as rd
>>> spec = rd.DesignSpec(plant={"kind": "first_order", "rho": "0.5*sin(t)"},
...                      requirements={"rbar": 0.5, "ybar": 0.01},
...                      verify={"t_final": 4.0, "n_points": 201})
>>> d = rd.design(spec)                   # gains: robustpi.tuning.design_first_order
>>> d.check().ok                          # conditions (14)
True
>>> d.verify(nsamples=0, progress=False).ok      # ensemble simulation of the loop
True

``d.report(out_dir)`` writes the figure and the Markdown/HTML report,
``d.save(path)`` a TOML file that :func:`load` reads back; in Jupyter ``d``
renders as HTML. A spec error is a :class:`SpecError` (a ValueError naming
the key), a design that cannot be made or simulated a :class:`DesignError`.
"""

from .errors import DesignCheckWarning, DesignError, DesignTimeout, SpecError
from .result import Design, DesignReport, design, load
from .spec import (
    ChainControllerSpec,
    ControllerSpec,
    DesignOptions,
    DesignSpec,
    PlantSpec,
    ReferenceSpec,
    Requirements,
    VerifySpec,
)

__all__ = [
    "ChainControllerSpec",
    "ControllerSpec",
    "Design",
    "DesignReport",
    "DesignCheckWarning",
    "DesignError",
    "DesignOptions",
    "DesignSpec",
    "DesignTimeout",
    "PlantSpec",
    "ReferenceSpec",
    "Requirements",
    "SpecError",
    "VerifySpec",
    "design",
    "load",
]
