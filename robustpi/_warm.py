"""The warm-up: compile every numba kernel of the package once, ahead of the first run.

numba compiles the engine's kernels on their first call and keeps them in its
on-disk cache, so only the first run after installing (or after a change of
the sources) pays for the compile: about 6 s of CPU for the per-sample BDF of
ensembles. ``robustpi warmup`` (:func:`warm_all`) does it ahead, once, for
every module of :mod:`robustpi.ensemble` that has kernels: each such module
exposes ``warm() -> None``, which compiles (or loads from the cache) its
kernels for the signatures the package uses. A later process loads them from
the cache and compiles nothing.

Without the warm-up the first run compiles what it needs and says so on
stderr once (:data:`robustpi.ensemble._numba.NOTICE`). With
``ROBUSTPI_COMPILED=0``, or without numba, there is nothing to compile and
:func:`warm_all` does nothing.
"""

from __future__ import annotations

import importlib
import pkgutil
import time
from collections.abc import Callable
from dataclasses import dataclass

from . import ensemble
from .ensemble import _numba

__all__ = ["Warmed", "modules", "warm_all", "estimate"]

_FIRST = ("_tape", "_sample_bdf")
"""Modules warmed before the others: the tape VM, which the compiled drivers compile in."""


@dataclass(frozen=True)
class Warmed:
    """One module's warm-up.

    Attributes
    ----------
    module : str
        The module's name.
    seconds : float
        Wall-clock time of its ``warm()``.
    cpu_seconds : float
        CPU time of this process in it (numba compiles in this thread).
    compiled : int
        How many functions numba compiled (0: every kernel loaded from the cache).
    """

    module: str
    seconds: float
    cpu_seconds: float
    compiled: int

    def line(self) -> str:
        """The progress line of ``robustpi warmup``.

        Returns
        -------
        str

        Examples
        --------
        >>> Warmed("robustpi.ensemble._sample_bdf", 5.12, 5.0, 9).line()
        'robustpi.ensemble._sample_bdf: 5.1 s (9 functions compiled)'
        >>> Warmed("robustpi.ensemble._sample_bdf", 0.3, 0.3, 0).line()
        'robustpi.ensemble._sample_bdf: 0.3 s (loaded from the cache)'
        """
        what = f"{self.compiled} functions compiled" if self.compiled else "loaded from the cache"
        return f"{self.module}: {self.seconds:.1f} s ({what})"


def modules() -> list[str]:
    """The modules of :mod:`robustpi.ensemble` that have kernels (a ``warm`` function).

    Every module of the package is looked at (nothing is registered by hand);
    the tape VM and the per-sample BDF come first, then the others by name.
    Without numba, or with ``ROBUSTPI_COMPILED=0``, none.

    Returns
    -------
    list of str

    Examples
    --------
    >>> "robustpi.ensemble._sample_bdf" in modules() or not _numba.enabled()
    True
    """
    if not _numba.enabled():
        return []
    names = sorted((m.name for m in pkgutil.iter_modules(ensemble.__path__)),
                   key=lambda n: (_FIRST.index(n) if n in _FIRST else len(_FIRST), n))
    found = []
    for name in names:
        module = importlib.import_module(f"{ensemble.__name__}.{name}")
        if callable(getattr(module, "warm", None)):
            found.append(module.__name__)
    return found


def estimate() -> float:
    """About how long :func:`warm_all` takes with a cold cache, CPU seconds.

    Returns
    -------
    float
        The sum of :data:`robustpi.ensemble._numba.COLD_SECONDS` over :func:`modules`
        (0 when there is nothing to compile).

    Examples
    --------
    >>> estimate() >= 0
    True
    """
    names = modules()
    return _numba.cold_seconds(names) if names else 0.0


def warm_all(progress: Callable[[Warmed], None] | None = None) -> list[Warmed]:
    """Compile (or load from numba's disk cache) every kernel of the package.

    Calls each module's ``warm()`` (:func:`modules`), in order, without the
    compile notice on stderr (this is the compile it announces).

    Parameters
    ----------
    progress : callable, optional
        ``progress(warmed)`` after each module (``robustpi warmup`` prints
        ``warmed.line()``).

    Returns
    -------
    list of Warmed
        One per module; empty without numba or with ``ROBUSTPI_COMPILED=0``.

    Examples
    --------
    >>> done = warm_all()  # doctest: +SKIP
    >>> [w.module for w in done]  # doctest: +SKIP
    ['robustpi.ensemble._sample_bdf']
    """
    names = modules()
    if not names:
        return []
    _numba.listen()
    done = []
    with _numba.quiet():
        for name in names:
            start, cpu, before = time.perf_counter(), time.process_time(), _numba.compiles()
            importlib.import_module(name).warm()
            warmed = Warmed(name, time.perf_counter() - start, time.process_time() - cpu,
                            _numba.compiles() - before)
            done.append(warmed)
            if progress is not None:
                progress(warmed)
    return done
