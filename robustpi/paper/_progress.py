"""Progress of a running reproduction, for ``robustpi reproduce`` to show.

A reproduction calls :func:`report` as its work advances (``report(12, 75, "runs")``);
whoever runs it listens with :func:`listening`. Nobody listening (a script, a test)
costs one empty loop per call.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

__all__ = ["report", "listening"]

Sink = Callable[[int, int, str], None]

_SINKS: list[Sink] = []


def report(done: int, total: int, what: str = "") -> None:
    """Tell every listener that ``done`` of ``total`` items (``what``) are finished.

    Parameters
    ----------
    done : int
        Items finished so far.
    total : int
        Items in all.
    what : str, default ""
        What the items are, e.g. ``"runs (cascade: sign SMC (2), 1 kHz)"``.

    Returns
    -------
    None

    Raises
    ------
    Exception
        Whatever a listener raises (listeners should not).

    Examples
    --------
    >>> from robustpi.paper._progress import listening, report
    >>> report(1, 3, "runs")  # nobody listens: nothing happens
    >>> seen = []
    >>> with listening(lambda done, total, what: seen.append((done, total, what))):
    ...     report(2, 3, "runs")
    >>> seen
    [(2, 3, 'runs')]
    """
    for sink in _SINKS:
        sink(done, total, what)


@contextmanager
def listening(sink: Sink) -> Iterator[Sink]:
    """Send every :func:`report` made inside the ``with`` block to ``sink``.

    Parameters
    ----------
    sink : callable
        ``sink(done, total, what)``.

    Yields
    ------
    callable
        ``sink``.

    Raises
    ------
    TypeError
        If ``sink`` is not callable.

    Examples
    --------
    >>> from robustpi.paper._progress import listening, report
    >>> with listening(print):
    ...     report(5, 75, "runs")
    5 75 runs
    >>> report(6, 75, "runs")  # no longer listening
    """
    if not callable(sink):
        raise TypeError(f"sink must be callable, got {type(sink).__name__}")
    _SINKS.append(sink)
    try:
        yield sink
    finally:
        _SINKS.remove(sink)
