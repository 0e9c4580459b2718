"""numba's compile of the engine's kernels and its on-disk cache, in one place.

Every module of the engine with numba kernels (the per-sample BDF of
:mod:`robustpi.ensemble._sample_bdf` today) compiles them through this
module, which gives four things:

* **a cache keyed on every source** (:func:`jit`): numba invalidates a
  cached function when the file that defines it changes, not when a function
  it calls (compiled into it) changes in another file; the digest of every
  source a kernel depends on (:func:`source_digest`) is added to the stamp of
  its cache index, so a cache never holds stale code;
* **explicit signatures** (:func:`compile_kernels`): each kernel is compiled (or
  loaded from the cache) once, for the one signature the package calls it
  with, when first needed, never a second specialization by accident;
* **a lock** (:func:`lock`): two processes never compile the same cache at
  once; the second waits, then loads what the first wrote (every compile of
  a kernel made by :func:`jit`, eager or lazy, that its cache cannot serve);
* **one line on stderr** (:data:`NOTICE`, :func:`listen`): the first kernel
  of the package that numba compiles in a process (the cache cold: just
  installed, or the sources changed) says so, once; a warm cache prints
  nothing, and ``robustpi warmup`` (:func:`robustpi._warm.warm_all`) prints
  its own progress instead.

numba is imported by the functions here, never with the package, and
its callers compile nothing with ``ROBUSTPI_COMPILED=0`` (:func:`enabled`).
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no lock (numba's cache writes are atomic)
    fcntl = None

__all__ = ["NOTICE", "enabled", "source_digest", "jit", "cached", "compile_kernels", "lock",
           "listen", "quiet", "cold_seconds", "compiles", "COLD_SECONDS"]

NUMBA = importlib.util.find_spec("numba") is not None
"""Whether numba is installed (imported on first use only)."""

NOTICE = "robustpi: compiling the numba kernels once after installing (about {seconds:.0f} s)..."
"""The line on stderr when a kernel of the package compiles (ASCII: any terminal prints it)."""

LOCK_TIMEOUT = 600.0
"""Longest wait, in seconds, for another process's compile (then this one compiles too)."""

COLD_SECONDS = {
    "robustpi.ensemble._tape": 17.0,
    "robustpi.ensemble._sample_bdf": 6.0,
    "robustpi.ensemble._compiled_bdf": 7.0,
    "robustpi.ensemble._compiled_fixed": 5.0,
}
"""The cold compile of each module's kernels, CPU seconds with an empty ``NUMBA_CACHE_DIR``
(``python benchmarks/cold_start.py``): the estimate the notice and ``robustpi warmup`` give,
summed over the modules installed."""
_DEFAULT_SECONDS = 5.0
"""The estimate for a module with kernels missing from :data:`COLD_SECONDS`."""

_HELD: dict[str, int] = {}
"""The cache directories whose lock this process holds, and how deeply (:func:`lock`)."""

_state = {"noticed": False, "quiet": 0, "listening": False, "compiles": 0}


def enabled() -> bool:
    """Whether the package may compile numba code: numba installed, ``ROBUSTPI_COMPILED`` not 0.

    Returns
    -------
    bool

    Examples
    --------
    >>> import os
    >>> enabled() == (NUMBA and os.environ.get("ROBUSTPI_COMPILED", "").strip() != "0")
    True
    """
    return NUMBA and os.environ.get("ROBUSTPI_COMPILED", "").strip() != "0"


def cold_seconds(modules: Sequence[str] | None = None) -> float:
    """About how long the kernels of ``modules`` take to compile with a cold cache, seconds.

    Parameters
    ----------
    modules : sequence of str, optional
        Module names (default: those of :data:`COLD_SECONDS` that are installed).

    Returns
    -------
    float

    Examples
    --------
    >>> cold_seconds(["robustpi.ensemble._sample_bdf", "robustpi.ensemble._new"])
    11.0
    """
    if modules is None:
        modules = [m for m in COLD_SECONDS if importlib.util.find_spec(m) is not None]
    return float(sum(COLD_SECONDS.get(m, _DEFAULT_SECONDS) for m in modules))


def source_digest(paths: Sequence[Path]) -> str | None:
    """A digest of the text of ``paths``: part of the cache stamp of the kernels using them.

    Parameters
    ----------
    paths : sequence of Path
        Every source file whose code a kernel compiles in (its own and its
        callees').

    Returns
    -------
    str or None
        The hex digest; None when a source cannot be read (then
        :func:`jit` uses no disk cache).

    Examples
    --------
    >>> len(source_digest([Path(__file__)]))
    64
    >>> source_digest([Path("/nonexistent/x.py")]) is None
    True
    """
    h = hashlib.sha256()
    try:
        for path in paths:
            h.update(Path(path).read_bytes())
    except OSError:
        return None
    return h.hexdigest()


def jit(fn: Callable, digest: str | None, **options: Any) -> Any:
    """numba's (lazy) dispatcher of ``fn``, its on-disk cache keyed on ``digest`` too.

    Nothing is compiled here (:func:`compile_kernels` does it). Should the digest be
    None, or numba's cache object not have the attribute this relies on, the
    kernel is compiled without a disk cache (slower to start, never stale).

    Parameters
    ----------
    fn : callable
        The Python function.
    digest : str or None
        :func:`source_digest` of every source ``fn`` compiles in.
    **options
        numba's ``njit`` options (``cache`` is set here).

    Returns
    -------
    numba dispatcher

    Raises
    ------
    ImportError
        When numba is not installed.

    Examples
    --------
    >>> def twice(x):
    ...     return 2.0 * x
    >>> jit(twice, None)(1.5) if NUMBA else 3.0  # compiled at the first call
    3.0
    """
    import numba

    listen()
    if digest is None:
        return numba.njit(cache=False, **options)(fn)
    kernel = numba.njit(cache=True, **options)(fn)
    index = getattr(getattr(kernel, "_cache", None), "_cache_file", None)
    if index is None or not hasattr(index, "_source_stamp"):  # pragma: no cover - other numba
        return numba.njit(cache=False, **options)(fn)
    index._source_stamp = (index._source_stamp, digest)
    _lock_compiles(kernel)
    return kernel


def _lock_compiles(kernel: Any) -> None:
    """Make every compile of ``kernel`` that its disk cache cannot serve hold :func:`lock`.

    numba's dispatcher compiles through ``kernel.compile(sig)`` whether it is
    called from Python or typed in another kernel's compile; the wrapper checks
    the cache first (:func:`cached`: a load needs no lock), else takes the lock
    and lets numba look again: what another process compiled meanwhile is
    loaded, not compiled twice.
    """
    compile_ = kernel.compile

    def compile(sig: Any) -> Any:  # noqa: A001 - the dispatcher's own method name
        if not kernel._can_compile or cached(kernel, sig):
            return compile_(sig)
        with lock(_cache_path(kernel)):
            return compile_(sig)

    kernel.compile = compile


def cached(kernel: Any, signature: tuple) -> bool:
    """Whether ``kernel`` holds ``signature`` in memory or in its (fresh) disk cache.

    Parameters
    ----------
    kernel : numba dispatcher
        From :func:`jit`.
    signature : tuple of numba types
        The argument types.

    Returns
    -------
    bool
        False also when numba's cache cannot say (then the caller compiles
        under :func:`lock`, which is never wrong).

    Examples
    --------
    >>> cached(object(), ())
    False
    """
    try:
        from numba.core import sigutils

        args, _ = sigutils.normalize_signature(signature)
        if tuple(args) in kernel.overloads:
            return True
        cache = kernel._cache
        key = cache._index_key(signature, kernel.targetctx.codegen())
        return key in cache._cache_file._load_index()
    except Exception:  # noqa: BLE001 - no disk cache, another numba: not known to be cached
        return False


def _cache_path(kernel: Any) -> Path | None:
    """The directory of ``kernel``'s numba cache (None without one)."""
    path = getattr(getattr(kernel, "_cache", None), "_cache_path", None)
    return Path(path) if path else None


def compile_kernels(kernels: Sequence[tuple[Any, tuple]]) -> None:
    """Compile (or load from numba's disk cache) each kernel for its one signature.

    A compile the cache cannot serve holds :func:`lock` on the cache
    directory (every kernel of :func:`jit` does), so a second process waits
    and then loads what the first compiled. A kernel already holding its
    signature costs nothing. Then each
    kernel's compile is closed: a call with other argument types (a literal
    ``0`` from compiled code, a Python int or float from Python) converts to
    the one signature instead of compiling a second specialization, and a call
    that cannot convert raises ``TypeError`` (numba's "No matching
    definition"), never compiles silently.

    Parameters
    ----------
    kernels : sequence of (dispatcher, signature)
        Callees first (a kernel calling another compiles it anyway).

    Examples
    --------
    >>> compile_kernels([])
    """
    for k, s in kernels:
        if tuple(s) not in k.overloads:
            k.compile(tuple(s))  # under the lock when the cache lacks it (:func:`jit`)
    for k, _ in kernels:
        k.disable_compile()


@contextlib.contextmanager
def lock(directory: Path | None, timeout: float = LOCK_TIMEOUT) -> Iterator[bool]:
    """Hold an exclusive lock on the numba cache in ``directory`` (between processes).

    A file lock (``fcntl.flock``) on ``directory/.robustpi-compile.lock``:
    released when the holder ends, even killed. Without ``fcntl`` (Windows),
    or when the lock file cannot be made, nothing is locked (numba's cache
    writes are atomic; two processes would both compile, as without the
    lock). Nothing hangs: after ``timeout`` seconds this process goes on
    without the lock. Re-entrant within a process (a kernel's compile
    compiles its callees, each of which asks for the lock too).

    Parameters
    ----------
    directory : Path or None
        The cache directory (None: no lock).
    timeout : float
        Longest wait for the lock, seconds.

    Yields
    ------
    bool
        Whether the lock is held.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d, lock(Path(d)) as held:
    ...     print(held)
    True
    """
    if fcntl is None or directory is None:
        yield False
        return
    key = str(directory)
    if _HELD.get(key):  # this process holds it already (a kernel compiling its callees)
        _HELD[key] += 1
        try:
            yield True
        finally:
            _HELD[key] -= 1
        return
    try:
        directory.mkdir(parents=True, exist_ok=True)
        fd = os.open(directory / ".robustpi-compile.lock", os.O_RDWR | os.O_CREAT, 0o666)
    except OSError:
        yield False
        return
    held = False
    try:
        deadline = time.monotonic() + timeout
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                held = True
                _HELD[key] = 1
                break
            except OSError:
                if time.monotonic() >= deadline:
                    break
                time.sleep(0.05)
        yield held
    finally:
        if held:
            _HELD.pop(key, None)
            fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """No :data:`NOTICE` while inside (the warm-up prints its own progress).

    Examples
    --------
    >>> with quiet():
    ...     pass
    """
    _state["quiet"] += 1
    try:
        yield
    finally:
        _state["quiet"] -= 1


def _notice() -> None:
    """Print :data:`NOTICE` once per process (not inside :func:`quiet`)."""
    if _state["noticed"] or _state["quiet"]:
        return
    _state["noticed"] = True
    print(NOTICE.format(seconds=max(1.0, cold_seconds())), file=sys.stderr, flush=True)


def listen() -> None:
    """Print :data:`NOTICE` when numba starts compiling a function of the package (once).

    numba raises its ``numba:compile`` event only for a compile, not for a
    load from its disk cache, so a warm cache prints nothing. Idempotent;
    imports numba.

    Raises
    ------
    ImportError
        When numba is not installed.

    Examples
    --------
    >>> listen() if NUMBA else None
    """
    if _state["listening"]:
        return
    from numba.core import event

    class _Listener(event.Listener):
        def on_start(self, ev: Any) -> None:
            fn = getattr(ev.data.get("dispatcher"), "py_func", None)
            module = getattr(fn, "__module__", "") or ""
            if module.split(".")[0] == "robustpi":
                _state["compiles"] += 1
                _notice()

        def on_end(self, ev: Any) -> None:
            pass

    event.register("numba:compile", _Listener())
    _state["listening"] = True


def compiles() -> int:
    """How many functions of the package numba has compiled in this process (since :func:`listen`).

    Loads from numba's disk cache are not counted.

    Returns
    -------
    int

    Examples
    --------
    >>> compiles() >= 0
    True
    """
    return _state["compiles"]
