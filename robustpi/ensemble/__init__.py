"""Fast ensemble simulation over parameter samples, and robust verification.

:func:`simulate` integrates N samples of an interconnection as one stacked
system (each right-hand-side call evaluates every block once, in dependency
order); :func:`verify` checks a bound on a signal over samples and vertices
of an uncertainty set and reports the share inside, the worst sample and the
worst-case time to enter the band.
"""

from ._simulate import simulate
from ._verify import BandMetrics, VerificationReport, WorstParams, verify
from .engine import EnsembleSimulationError, StackedSystem
from .response import EnsembleResponse

__all__ = [
    "BandMetrics",
    "WorstParams",
    "EnsembleResponse",
    "EnsembleSimulationError",
    "StackedSystem",
    "VerificationReport",
    "simulate",
    "verify",
]
