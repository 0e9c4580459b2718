"""Per-sample error control for scipy's solvers on a stacked system.

scipy's ``solve_ivp`` measures local errors with the RMS norm over all
components. Over N stacked samples, one sample's error then counts only
1/sqrt(N) as much as it would alone, so an outlier among easy samples can be
under-resolved while the stack reports success. scipy offers no norm
argument, so this module replaces the module-level ``norm`` that scipy's
BDF, Radau and Runge-Kutta solvers call by a dispatcher. The dispatcher is
scipy's own RMS norm unless the calling thread has entered
:func:`per_sample_norm`; there it is the maximum over samples of each
sample's own RMS norm, i.e. every sample is held to exactly the error test
a single-sample integration would apply to it. Other code, other threads
and other processes see scipy unchanged.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
from scipy.integrate._ivp import bdf, common, radau, rk

__all__ = ["per_sample_norm", "NormTracker", "available"]

_rms = common.norm
_state = threading.local()


class NormTracker:
    """The per-sample norms of the last error test (to name a failing sample)."""

    def __init__(self, nsamples: int, nstates: int) -> None:
        self.nsamples, self.nstates = nsamples, nstates
        self.last: np.ndarray | None = None

    def __call__(self, x: np.ndarray) -> float:
        if x.size != self.nsamples * self.nstates:
            return _rms(x)
        if self.nstates == 1:
            sq = x.real * x.real if x.dtype.kind != "c" else (x * x.conj()).real
        else:
            r = x.reshape(self.nsamples, self.nstates)
            sq = np.einsum("ij,ij->i", r, r.conj()).real if r.dtype.kind == "c" else \
                np.einsum("ij,ij->i", r, r)
        self.last = sq  # squared per-sample norms times nstates; worst() needs the order only
        worst = float(sq.max())
        # A non-finite error (a trial step that overflowed) must fail the test:
        # NaN > 1 is False, so scipy would accept the step. inf makes it
        # shrink the step instead (max() propagates NaN, and NaN != NaN).
        if worst != worst or worst == float("inf"):
            return float("inf")
        return math.sqrt(worst / self.nstates)

    def worst(self) -> int | None:
        """Index of the sample with the largest norm in the last test, if any."""
        if self.last is None or not np.any(np.isfinite(self.last)):
            return None
        return int(np.nanargmax(np.where(np.isfinite(self.last), self.last, np.inf)))


def _dispatch(x: np.ndarray) -> float:
    f = getattr(_state, "norm", None)
    return _rms(x) if f is None else f(x)


_MODULES = (bdf, radau, rk)


def available() -> bool:
    """Whether scipy's solvers expose the module-level norm this relies on."""
    return all(getattr(m, "norm", None) in (_rms, _dispatch) for m in _MODULES)


def _install() -> None:
    for m in _MODULES:
        if m.norm is _rms:
            m.norm = _dispatch


@contextmanager
def per_sample_norm(tracker: NormTracker) -> Iterator[NormTracker]:
    """Within the block, scipy's BDF/Radau/RK error tests use ``tracker`` (this thread only)."""
    _install()
    previous = getattr(_state, "norm", None)
    _state.norm = tracker
    try:
        yield tracker
    finally:
        _state.norm = previous
