"""The ensemble engine: N parameter samples of an interconnection as one stacked system.

:class:`StackedSystem` evaluates every block once per right-hand-side call,
in dependency order, over a trailing sample axis; the drivers integrate it
(adaptive BDF/Radau per sample or stacked, fixed-step RK4/Euler, the sample
instants of digital blocks) and return an :class:`EnsembleResponse`. Users
reach it through the front door :func:`robustpi.simulate`;
:func:`robustpi.verification.verify` checks a bound over an uncertainty set
with it.
"""

from .engine import EnsembleSimulationError, StackedSystem
from .response import EnsembleResponse

__all__ = [
    "EnsembleResponse",
    "EnsembleSimulationError",
    "StackedSystem",
]
