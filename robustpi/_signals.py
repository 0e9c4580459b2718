"""SIGINT and SIGTERM as an exception, so that a command cleans up before it exits.

By default SIGTERM kills a Python process at once (its worker processes are left running,
a file being written is left half) and SIGINT raises KeyboardInterrupt. Inside
:func:`raising_signals` both raise :class:`Signalled` (a KeyboardInterrupt) in the main
thread: the process pools kill their workers (:mod:`robustpi._pool`), files being written
are removed (:mod:`robustpi._files`), and the command exits ``128 + signum`` (130 for
SIGINT, 143 for SIGTERM). A second signal during that cleanup exits at once.

This module is at the bottom layer: it imports nothing of robustpi.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Iterator

__all__ = ["Signalled", "exit_code", "raising_signals", "signal_name"]


class Signalled(KeyboardInterrupt):
    """SIGINT or SIGTERM, raised in the main thread (see :func:`raising_signals`).

    Parameters
    ----------
    signum : int
        The signal.

    Examples
    --------
    >>> import signal
    >>> from robustpi._signals import Signalled, exit_code
    >>> exit_code(Signalled(signal.SIGTERM))
    143
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)


def exit_code(err: KeyboardInterrupt) -> int:
    """The exit code of a command stopped by ``err``: 128 + the signal (130 for Ctrl-C).

    Parameters
    ----------
    err : KeyboardInterrupt
        A :class:`Signalled`, or a plain KeyboardInterrupt (SIGINT).

    Returns
    -------
    int
        ``128 + signum``.

    Raises
    ------
    ValueError
        Never: any KeyboardInterrupt maps to a code.

    Examples
    --------
    >>> from robustpi._signals import exit_code
    >>> exit_code(KeyboardInterrupt())
    130
    """
    return 128 + int(getattr(err, "signum", signal.SIGINT))


def signal_name(err: KeyboardInterrupt) -> str:
    """``"SIGINT"`` or ``"SIGTERM"``: the signal that stopped the command."""
    return signal.Signals(int(getattr(err, "signum", signal.SIGINT))).name


@contextlib.contextmanager
def raising_signals() -> Iterator[None]:
    """While the block runs, SIGINT and SIGTERM raise :class:`Signalled` in the main thread.

    Outside the main thread (where Python cannot install handlers) the block runs with
    the handlers as they are. The previous handlers are restored afterwards. A second
    signal, while the first one's exception unwinds, exits the process at once
    (``os._exit(128 + signum)``).

    Yields
    ------
    None

    Raises
    ------
    Signalled
        From inside the block, when a signal arrives.

    Examples
    --------
    >>> import os, signal
    >>> from robustpi._signals import Signalled, raising_signals
    >>> try:
    ...     with raising_signals():
    ...         os.kill(os.getpid(), signal.SIGTERM)
    ...         signal.pause() if hasattr(signal, "pause") else None
    ... except Signalled as err:
    ...     print(err.signum == signal.SIGTERM)
    True
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = [s for s in (signal.SIGINT, getattr(signal, "SIGTERM", None)) if s is not None]

    def first(signum: int, frame: object) -> None:
        for s in caught:
            signal.signal(s, second)
        raise Signalled(signum)

    def second(signum: int, frame: object) -> None:  # pragma: no cover - a second signal
        sys.stderr.flush()
        os._exit(128 + signum)

    old = {s: signal.signal(s, first) for s in caught}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
