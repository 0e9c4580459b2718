"""Digital implementation: discrete-time controller blocks, implicit forms, measurement.

* :func:`discretize`: the discrete-time block (``dt = Ts``) of any controller
  block, explicit (forward Euler, the ZOH behaviour) or implicit (Acary &
  Brogliato's implicit discretisation [1]_, :mod:`robustpi.digital.implicit`);
* :func:`levant_differentiator`: the robust exact differentiator, so sigma can
  be formed from a measured position;
* measurement noise, quantisation and actuator limits of the sampled loop
  (:mod:`robustpi.digital.sensing`), options of :func:`discretize`.

References
----------
.. [1] V. Acary and B. Brogliato, "Implicit Euler numerical scheme and chattering-free
       implementation of sliding mode systems", *Systems & Control Letters* 59(5),
       284-293, 2010, doi:10.1016/j.sysconle.2010.03.002.
"""

from .differentiator import LEVANT_2003, differentiator_step, levant_differentiator
from .discretization import METHODS, Discretization, discretize
from .implicit import (
    IMPLICIT_KINDS,
    MAX_ITER,
    ImplicitSolveError,
    band_matrix,
    solve_implicit,
)
from .sensing import Measurement, measurement

__all__ = [
    "IMPLICIT_KINDS",
    "LEVANT_2003",
    "MAX_ITER",
    "METHODS",
    "Discretization",
    "ImplicitSolveError",
    "Measurement",
    "band_matrix",
    "differentiator_step",
    "discretize",
    "levant_differentiator",
    "measurement",
    "solve_implicit",
]
