"""Budgets that bound a design: memory before the verification, work (and wall clock) during it.

:func:`check_memory` compares the memory the ensemble will hold (its traces:
plants x output points x signals x 8 bytes, twice for the solver's copy)
with :func:`memory_budget`, half the memory the system reports available,
so the sample budget follows the machine, not a fixed count.

A :class:`Deadline` holds budgets with the name of where each came from
(``verify.cpu_limit``, ``--cpu-limit``, ``--time-limit``, ``time_limit=``,
``verify.time_limit``), which every :class:`~robustpi.design.DesignTimeout`
message repeats. The default budget counts work, the CPU seconds of the
process, so a machine loaded by other programs does not trip it; a wall-clock
limit is armed only when the user asks for one. Budgets are checked every
time a spec expression is evaluated (the right-hand side of every simulation
step evaluates one), so a simulation that would crawl stops within its
budget, and the message says what ran, how far it got and how to raise the
limit; and before every objective evaluation of the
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
    """Budgets of work (CPU seconds) and of wall clock, checked in the simulation and design.

    :meth:`armed` arms one for a block with the source it names; the first budget
    to expire names itself.

    Notes
    -----
    A budget counts one of two clocks: ``"cpu"``, the CPU seconds of this
    process (:func:`time.process_time`), which measures the work done and
    which other programs loading the machine do not advance (the default
    budget of the design path, ``verify.cpu_limit``); or ``"wall"``, the wall
    clock, armed only when the user asks for one (``--time-limit``,
    ``time_limit=``, ``verify.time_limit``). Budgets of the same clock nest and
    the earlier expiry holds (restored when the inner block ends); budgets of
    the two clocks are independent.

    Examples
    --------
    >>> d = Deadline()
    >>> with d.armed(60.0, "verify.time_limit"):
    ...     d.check(0.0)
    ...     with d.armed(120.0, "time_limit="):  # cannot extend the enclosing budget
    ...         d.key
    'verify.time_limit'
    >>> with d.armed(60.0, "verify.cpu_limit", clock="cpu"):
    ...     d.key, d.clock
    ('verify.cpu_limit', 'cpu')
    >>> d.check(0.0)  # not armed: no-op
    >>> d.expires is None
    True
    """

    _CLOCKS = {"wall": time.monotonic, "cpu": time.process_time}

    def __init__(self) -> None:
        self._slots: dict[str, tuple[float, float, str, float] | None] = {
            "wall": None, "cpu": None}
        self.t_seen = 0.0
        self.what = "the simulation"
        self.horizon: float | None = None

    def _first(self) -> tuple[str, tuple[float, float, str, float]] | None:
        for clock in ("wall", "cpu"):
            slot = self._slots[clock]
            if slot is not None:
                return clock, slot
        return None

    @property
    def active(self) -> bool:
        """True inside an :meth:`armed` block (until a budget has fired)."""
        return self._first() is not None

    @property
    def expires(self) -> float | None:
        """When the first armed budget expires, on its own clock (None when not armed)."""
        first = self._first()
        return None if first is None else first[1][0]

    @property
    def limit(self) -> float:
        """The first armed budget's limit in seconds (0 when not armed)."""
        first = self._first()
        return 0.0 if first is None else first[1][1]

    @property
    def key(self) -> str:
        """Where the first armed budget came from (``"--time-limit"``, ...)."""
        first = self._first()
        return "" if first is None else first[1][2]

    @property
    def clock(self) -> str:
        """The first armed budget's clock, ``"wall"`` or ``"cpu"`` (``""`` when not armed)."""
        first = self._first()
        return "" if first is None else first[0]

    @contextlib.contextmanager
    def armed(self, seconds: float, key: str, clock: str = "wall") -> Iterator[Deadline]:
        """Arm a budget of ``seconds`` on ``clock`` for the block, named ``key`` in messages.

        Inside an armed block of the same clock, the earlier of the two expiries
        holds and names its own key; the enclosing budget is restored when the
        block ends.
        """
        if clock not in self._CLOCKS:
            raise ValueError(f"parameter 'clock' must be 'wall' or 'cpu', got {clock!r}")
        saved = (dict(self._slots), self.t_seen)
        now = self._CLOCKS[clock]()
        slot = self._slots[clock]
        if slot is None or now + seconds < slot[0]:
            self._slots[clock] = (now + seconds, seconds, key, now)
            self.t_seen = 0.0
        try:
            yield self
        finally:
            self._slots, self.t_seen = saved

    def _expired(self) -> tuple[str, tuple[float, float, str, float]] | None:
        for clock, slot in self._slots.items():
            if slot is not None and self._CLOCKS[clock]() > slot[0]:
                # fire once: the code unwinding the run does not raise again
                self._slots = {c: None for c in self._slots}
                return clock, slot
        return None

    @staticmethod
    def _describe(clock: str, slot: tuple[float, float, str, float]) -> str:
        kind = "CPU-time budget" if clock == "cpu" else "wall-clock time limit"
        spent = Deadline._CLOCKS[clock]() - slot[3]
        unit = "CPU s" if clock == "cpu" else "s"
        return f"its {kind} of {slot[1]:g} {unit} ({slot[2]}), after {spent:.2f} {unit}"

    @staticmethod
    def _raise_hint(key: str) -> str:
        return (f"to let it finish, raise {key}" if key else "to let it finish, raise the limit")

    def check(self, t: float) -> None:
        """Raise :class:`DesignTimeout` if a budget has run out (``t``: simulated time).

        The message says what was running (:attr:`what`), how far it got (the
        latest simulated time seen while armed, of :attr:`horizon`) and how to
        raise the limit; it guesses no cause. A state-only term, such as a
        chain's f_i(x), is evaluated with t = 0.
        """
        if not self._slots["wall"] and not self._slots["cpu"]:
            return
        t = float(t)
        if t > self.t_seen:
            self.t_seen = t
        fired = self._expired()
        if fired is not None:
            clock, slot = fired
            of = f" of t_final = {self.horizon:g} s" if self.horizon else ""
            raise DesignTimeout(
                f"{self.what} reached {self._describe(clock, slot)}, at simulated "
                f"t = {self.t_seen:.6g} s{of}; {self._raise_hint(slot[2])}"
            )

    def check_step(self, step: str, hint: str = "") -> None:
        """Raise :class:`_Expired` if a budget has run out during the design step ``step``.

        Parameters
        ----------
        step : str
            What was running (``"the search of the sliding surface (...)"``).
        hint : str, optional
            What else the user can do, appended to the message.

        Raises
        ------
        _Expired
            Naming the limit, its source and the step; not a ValueError (the
            design layer raises it as a DesignTimeout).
        """
        fired = self._expired()
        if fired is not None:
            clock, slot = fired
            raise _Expired(f"the design reached {self._describe(clock, slot)} in {step}; "
                           f"{self._raise_hint(slot[2])}" + (f", or {hint}" if hint else ""))

    def __getstate__(self) -> dict:
        return {"_slots": {"wall": None, "cpu": None}, "t_seen": 0.0, "what": self.what,
                "horizon": self.horizon}
