"""Process pools that stop at once: no worker outlives the block that made it.

:class:`concurrent.futures.ProcessPoolExecutor` used as a context manager waits, on the way
out, for every running and queued job, so Ctrl-C takes as long as the work left, and a
SIGTERM that kills the parent leaves its workers running, reparented. :func:`process_pool`
is the pool of ``robustpi reproduce -j N`` and of the paper's comparison: when its block
raises (KeyboardInterrupt, a signal the command line turned into one, any error), it kills
its workers and every process they started, cancels what is queued and re-raises at once.

Each worker of a top-level pool leads a process group of its own, so that the processes it
starts (a nested pool, in the comparison run by a worker of ``reproduce -j N``) are killed
with it even after they are reparented; a terminal's Ctrl-C reaches the parent only, which
then kills the groups. A pool made inside such a worker keeps the worker's group.

This module is at the bottom layer: it imports nothing of robustpi.
"""

from __future__ import annotations

import contextlib
import os
import signal
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from typing import Any

__all__ = ["process_pool", "kill_workers"]

_GROUPED = False
"""True in a worker that leads its own process group (and in what it forks)."""

_KILL_WAIT = 1.0
"""Seconds to wait for killed processes to be gone (they die at once; this bounds it)."""


def _initialise(grouped: bool, initializer: Callable[..., Any] | None,
                initargs: tuple[Any, ...]) -> None:
    """Worker start: own process group (top-level pools), default signal actions, then the
    caller's initializer."""
    global _GROUPED
    if grouped and hasattr(os, "setpgid"):
        with contextlib.suppress(OSError):
            os.setpgid(0, 0)
            _GROUPED = True
        if hasattr(signal, "SIGTTOU"):  # a background group may still print to the terminal
            signal.signal(signal.SIGTTOU, signal.SIG_IGN)  # (under `stty tostop` too)
    # a handler the parent installed (the command line's SIGTERM -> exception) is inherited
    # by fork; a worker is killed by its parent, it handles no signal itself
    if hasattr(signal, "SIGTERM"):
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    if initializer is not None:
        initializer(*initargs)


def _group_gone(pgid: int) -> bool:
    """Whether process group ``pgid`` has no live member (zombies, which a container's init
    may never reap, do not count)."""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return True
    except OSError:
        return False
    proc = "/proc"
    if not os.path.isdir(proc):
        return False
    for entry in os.listdir(proc):
        if not entry.isdigit():
            continue
        try:
            with open(f"{proc}/{entry}/stat", encoding="ascii", errors="replace") as fh:
                fields = fh.read().rpartition(")")[2].split()
        except OSError:
            continue
        if len(fields) > 2 and int(fields[2]) == pgid and fields[0] not in ("Z", "X"):
            return False
    return True


def kill_workers(pool: ProcessPoolExecutor) -> list[int]:
    """Kill ``pool``'s workers (and their process groups) and cancel its queued work.

    Parameters
    ----------
    pool : concurrent.futures.ProcessPoolExecutor
        A pool made by :func:`process_pool` (any pool works; only the workers of
        :func:`process_pool` lead process groups).

    Returns
    -------
    list of int
        The process ids killed (the workers).

    Raises
    ------
    OSError
        Never for a process that has already exited.

    Examples
    --------
    >>> from robustpi._pool import kill_workers, process_pool
    >>> with process_pool(1) as pool:
    ...     pool.submit(abs, -1).result()
    ...     killed = kill_workers(pool)
    1
    >>> len(killed)
    1
    """
    procs = list(getattr(pool, "_processes", None) or {})
    handles = dict(getattr(pool, "_processes", None) or {})
    grouped = getattr(pool, "_robustpi_grouped", False) and hasattr(os, "killpg")
    for _ in range(2):  # twice: a worker that made its group between the two is caught
        for pid in procs:
            if grouped:
                with contextlib.suppress(OSError):
                    os.killpg(pid, signal.SIGKILL)
            with contextlib.suppress(OSError, ValueError, AttributeError):
                handles[pid].kill()
        deadline = time.monotonic() + _KILL_WAIT
        for pid in procs:
            with contextlib.suppress(OSError, ValueError, AttributeError, AssertionError):
                handles[pid].join(max(0.0, deadline - time.monotonic()))
    if grouped:  # the workers' children are reparented; wait until their groups are empty
        deadline = time.monotonic() + _KILL_WAIT
        while time.monotonic() < deadline and not all(_group_gone(p) for p in procs):
            time.sleep(0.01)
    with contextlib.suppress(Exception):
        pool.shutdown(wait=False, cancel_futures=True)
    return procs


@contextlib.contextmanager
def process_pool(max_workers: int, *, mp_context: Any = None,
                 initializer: Callable[..., Any] | None = None,
                 initargs: tuple[Any, ...] = ()) -> Iterator[ProcessPoolExecutor]:
    """A :class:`~concurrent.futures.ProcessPoolExecutor` whose workers die with the block.

    Parameters
    ----------
    max_workers : int
        Number of worker processes.
    mp_context : multiprocessing context, optional
        As for ProcessPoolExecutor (``fork`` where the callers need inherited closures).
    initializer : callable, optional
        Called in each worker, after its process group and signal actions are set.
    initargs : tuple
        Arguments of ``initializer``.

    Yields
    ------
    concurrent.futures.ProcessPoolExecutor
        The pool. A block that ends normally waits for its jobs (as the executor's own
        context manager does); a block that raises kills the workers and their
        processes (:func:`kill_workers`), cancels the queued jobs and re-raises at once.

    Raises
    ------
    ValueError
        From ProcessPoolExecutor, when ``max_workers`` is not positive.

    Examples
    --------
    >>> from robustpi._pool import process_pool
    >>> with process_pool(2) as pool:
    ...     sorted(pool.map(abs, [-2, 1]))
    [1, 2]
    """
    grouped = not _GROUPED
    pool = ProcessPoolExecutor(max_workers, mp_context=mp_context, initializer=_initialise,
                               initargs=(grouped, initializer, tuple(initargs)))
    pool._robustpi_grouped = grouped  # type: ignore[attr-defined]
    try:
        yield pool
    except BaseException:
        kill_workers(pool)
        raise
    pool.shutdown(wait=True)
