"""Budgets that bound a design: memory before the verification, wall clock during all of it.

:func:`check_memory` compares the memory the ensemble will hold (its traces:
plants x output points x signals x 8 bytes, twice for the solver's copy)
with :func:`memory_budget`, half the memory the system reports available,
so the sample budget follows the machine, not a fixed count.

A :class:`Deadline` is a wall-clock budget with the name of where it came
from (``--time-limit``, ``time_limit=``, ``verify.time_limit``), which every
:class:`~robustpi.design.DesignTimeout` message repeats. It is checked every
time a spec expression is evaluated (the right-hand side of every simulation
step evaluates one), so a simulation that would crawl (a perturbation
singular along the run, a horizon the solver needs billions of steps for)
stops within its time limit; and before every objective evaluation of the
sliding-surface search (the ``check`` hook of
:func:`robustpi.tuning.design_lambdas`), the design step that takes seconds
for a chain of high order. Budgets nest: an inner one (the
verification's) cannot outlast the enclosing one (``robustpi design``'s,
over design and verification), and the earlier expiry names itself.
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


class _Expired(Exception):  # noqa: N818 - a signal, not an error of the caller's
    """Raised by :meth:`Deadline.check_step`: the budget ran out in a design step.

    Not a :class:`ValueError`, so that it passes through the design functions'
    ``except ValueError`` (which turn bad input into a
    :class:`~robustpi.design.DesignError`) unchanged; the design layer turns
    it into a :class:`~robustpi.design.DesignTimeout` with the same message
    (:meth:`timeout`).

    Examples
    --------
    >>> _Expired("no time").timeout()
    DesignTimeout('no time')
    """

    def timeout(self) -> DesignTimeout:
        """The :class:`~robustpi.design.DesignTimeout` to raise instead."""
        return DesignTimeout(str(self))


class Deadline:
    """A wall-clock budget, checked in the simulation's right-hand side and in design steps.

    :meth:`armed` arms it for a block with the source it names; blocks nest
    and the earlier expiry holds (restored when the inner block ends).

    Examples
    --------
    >>> d = Deadline()
    >>> with d.armed(60.0, "verify.time_limit"):
    ...     d.check(0.0)
    ...     with d.armed(120.0, "time_limit="):  # cannot extend the enclosing budget
    ...         d.key
    'verify.time_limit'
    >>> d.check(0.0)  # not armed: no-op
    >>> d.expires is None
    True
    """

    def __init__(self) -> None:
        self.expires: float | None = None
        self.limit = 0.0
        self.key = ""
        self.started = 0.0
        self.t_seen = 0.0

    @property
    def active(self) -> bool:
        """True inside an :meth:`armed` block (until the budget has fired)."""
        return self.expires is not None

    @contextlib.contextmanager
    def armed(self, seconds: float, key: str) -> Iterator[Deadline]:
        """Arm the deadline ``seconds`` from now for the block, named ``key`` in messages.

        Inside an armed block, the earlier of the two expiries holds and names
        its own key; the enclosing budget is restored when the block ends.
        """
        saved = (self.expires, self.limit, self.key, self.started, self.t_seen)
        now = time.monotonic()
        if self.expires is None or now + seconds < self.expires:
            self.expires, self.limit, self.key, self.started = now + seconds, seconds, key, now
            self.t_seen = 0.0
        try:
            yield self
        finally:
            self.expires, self.limit, self.key, self.started, self.t_seen = saved

    def _expired(self) -> bool:
        if self.expires is not None and time.monotonic() > self.expires:
            self.expires = None  # fire once: the code unwinding the run does not raise again
            return True
        return False

    def _spent(self) -> str:
        return f"{time.monotonic() - self.started:.2f} s"

    def check(self, t: float) -> None:
        """Raise :class:`DesignTimeout` if the deadline has passed (``t``: simulated time).

        The message gives the latest simulated time seen while armed (a state-only
        term, such as a chain's f_i(x), is evaluated with t = 0).
        """
        if self.expires is None:
            return
        t = float(t)
        if t > self.t_seen:
            self.t_seen = t
        if self._expired():
            raise DesignTimeout(
                f"the simulation exceeded its time limit of {self.limit:g} s ({self.key}) "
                f"at simulated t = {self.t_seen:.6g}, after {self._spent()}; the perturbation "
                "may be singular along the run, or the horizon too long for the solver"
            )

    def check_step(self, step: str, hint: str = "") -> None:
        """Raise :class:`_Expired` if the deadline has passed during the design step ``step``.

        Parameters
        ----------
        step : str
            What was running (``"the search of the sliding surface (...)"``).
        hint : str, optional
            What the user can do, appended to the message.

        Raises
        ------
        _Expired
            Naming the limit, its source and the step; not a ValueError (the
            design layer raises it as a DesignTimeout).
        """
        if self._expired():
            raise _Expired(f"the design exceeded its time limit of {self.limit:g} s "
                          f"({self.key}) in {step}, after {self._spent()}"
                          + (f"; {hint}" if hint else ""))

    def __getstate__(self) -> dict:
        return {"expires": None, "limit": self.limit, "key": self.key, "started": 0.0,
                "t_seen": 0.0}
