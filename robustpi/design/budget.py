"""Budgets that bound a design's verification: memory before it starts, wall clock during.

:func:`check_memory` compares the memory the ensemble will hold (its traces:
plants x output points x signals x 8 bytes, twice for the solver's copy)
with :func:`memory_budget`, half the memory the system reports available,
so the sample budget follows the machine, not a fixed count. A
:class:`Deadline` is checked every time a spec expression is evaluated (the
right-hand side of every simulation step evaluates one), so a simulation
that would crawl (a perturbation singular along the run, a horizon the
solver needs billions of steps for) stops with a
:class:`~robustpi.design.DesignTimeout` within its time limit.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterator

from .errors import DesignTimeout, SpecError

__all__ = ["Deadline", "check_memory", "memory_budget", "trace_bytes"]

_FALLBACK_BYTES = 2 * 1024**3


def memory_budget() -> int:
    """Bytes a verification may hold: half of the available memory (2 GB if unknown).

    Examples
    --------
    >>> memory_budget() > 0
    True
    """
    avail = None
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError, IndexError):
        avail = None
    if avail is None:
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            avail = _FALLBACK_BYTES * 2
    return max(int(avail) // 2, 64 * 1024**2)


def trace_bytes(plants: int, n_points: int, signals: int) -> int:
    """Bytes of the traces of ``plants`` simulations (states and outputs, with copies)."""
    return 2 * 8 * int(plants) * int(n_points) * (int(signals) + 4)


def check_memory(plants: int, n_points: int, signals: int, key: str = "verify.samples") -> None:
    """Raise unless the traces of the verification fit in :func:`memory_budget`.

    Parameters
    ----------
    plants : int
        Simulations (nominal, corners and random samples).
    n_points : int
        Output points of each.
    signals : int
        States plus outputs of the loop.
    key : str
        The spec key the error names.

    Raises
    ------
    SpecError
        Saying how much is needed and how much is available.

    Examples
    --------
    >>> check_memory(10, 100, 5)
    >>> check_memory(10**7, 10**6, 5)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    robustpi.design.errors.SpecError: key 'verify.samples': ...
    """
    need = trace_bytes(plants, n_points, signals)
    budget = memory_budget()
    if need > budget:
        raise SpecError(key, f"{plants} plants x {n_points} points need {need / 1e9:.3g} GB "
                        f"of traces, more than the budget of {budget / 1e9:.3g} GB (half the "
                        "available memory); reduce verify.samples or verify.n_points")


class Deadline:
    """A wall-clock budget checked from inside the simulation's right-hand side.

    Examples
    --------
    >>> d = Deadline()
    >>> with d.armed(60.0, "verify.time_limit"):
    ...     d.check(0.0)
    >>> d.check(0.0)  # not armed: no-op
    """

    def __init__(self) -> None:
        self.expires: float | None = None
        self.limit = 0.0
        self.key = ""

    @contextlib.contextmanager
    def armed(self, seconds: float, key: str) -> Iterator[Deadline]:
        """Arm the deadline ``seconds`` from now for the duration of the block."""
        self.expires, self.limit, self.key = time.monotonic() + seconds, seconds, key
        try:
            yield self
        finally:
            self.expires = None

    def check(self, t: float) -> None:
        """Raise :class:`DesignTimeout` if the deadline has passed (``t``: simulated time)."""
        if self.expires is not None and time.monotonic() > self.expires:
            self.expires = None
            raise DesignTimeout(
                f"the simulation exceeded its time limit of {self.limit:g} s ({self.key}) "
                f"at simulated t = {float(t):.6g}; the perturbation may be singular along "
                "the run, or the horizon too long for the solver"
            )

    def __getstate__(self) -> dict:
        return {"expires": None, "limit": self.limit, "key": self.key}
