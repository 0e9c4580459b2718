"""Performance and chattering metrics of simulated responses.

Every metric takes ``(t, x)`` in one of three forms:

* arrays: ``t`` of shape (T,), ``x`` of shape (T,), or with extra axes, one
  of which has length T (the time axis; found automatically, or given as
  ``axis``); an ensemble's (N, T) traces give N values;
* a :class:`control.TimeResponseData` and a signal name, ``metric(resp, "u")``
  (outputs first, then states, then inputs; multi-trace responses give one
  value per trace);
* an ensemble result (:class:`robustpi.ensemble.EnsembleResponse`, or any
  object with ``time`` and ``signal(name)`` returning (N, T) traces) and a
  signal name.

Integrals use the trapezoidal rule on the given samples, so they are exact
for piecewise-linear signals; a zero-order-hold staircase sampled only at its
hold instants is integrated to O(Ts).
"""

from __future__ import annotations

from typing import Any

import control as ct
import numpy as np

from ._validation import positive, real_array, real_or_infinite

__all__ = [
    "signal",
    "chattering",
    "high_frequency_share",
    "reaching_time",
    "control_effort",
    "observed_bound",
    "ise",
    "iae",
]


def signal(t: Any, x: Any = None, *, axis: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Normalise ``(t, x)`` to a time vector and an array with time on the last axis.

    Parameters
    ----------
    t : array_like, TimeResponseData or ensemble result
        Times, or a response holding them.
    x : array_like or str
        The samples, or the signal's name when ``t`` is a response.
    axis : int, optional
        Time axis of an array ``x``; by default the one axis of length
        len(t) (an error if there are several).

    Returns
    -------
    t : ndarray, shape (T,)
        The times.
    x : ndarray, shape (..., T)
        The samples, time on the last axis.

    Raises
    ------
    ValueError
        If ``t`` is not a finite, nondecreasing real 1-D array of >= 2 times, or ``x``
        holds NaN, inf, complex or non-numeric values, or has no time axis.

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> t, x = rp.metrics.signal(np.linspace(0, 1, 3), np.zeros((3, 2)))
    >>> x.shape
    (2, 3)
    """
    return _series(t, x, axis, "x")


def _series(t: Any, x: Any, axis: int | None, name: str) -> tuple[np.ndarray, np.ndarray]:
    """:func:`signal`, with the metric's own name for ``x`` in the messages."""
    if isinstance(t, ct.TimeResponseData):
        if not isinstance(x, str):
            raise ValueError(
                f"with a TimeResponseData give the signal name as second argument, got {x!r}"
            )
        values = _from_response(t, x)
        return np.asarray(t.time, dtype=float), values
    if hasattr(t, "time") and hasattr(t, "signal"):
        if not isinstance(x, str):
            raise ValueError(f"with an ensemble result give the signal name, got {x!r}")
        return np.asarray(t.time, dtype=float), np.asarray(t.signal(x), dtype=float)
    tt = real_array("t", t) if not isinstance(t, np.ndarray) or t.dtype.kind != "f" else t
    if tt.ndim != 1 or tt.size < 2:
        raise ValueError(f"parameter 't' must be a 1-D array of >= 2 times, got shape {tt.shape}")
    if not (np.all(np.isfinite(tt)) and np.all(np.diff(tt) >= 0)):
        raise ValueError("parameter 't' must be finite and nondecreasing")
    try:
        xx = real_array("x", x)
    except ValueError as err:  # name the metric's own argument too (u, s or e)
        raise ValueError(f"parameter '{name}': {err}" if name != "x" else str(err)) from None
    if axis is None:
        hits = [i for i, n in enumerate(xx.shape) if n == tt.size]
        if len(hits) != 1:
            raise ValueError(
                f"cannot tell the time axis of parameter '{name}' with shape {xx.shape} for "
                f"{tt.size} times; "
                "give axis="
            )
        axis = hits[0]
    elif not -xx.ndim <= axis < xx.ndim:
        raise ValueError(f"parameter 'axis' = {axis} is out of range for x of shape {xx.shape}")
    elif xx.shape[axis] != tt.size:
        raise ValueError(
            f"parameter '{name}' has {xx.shape[axis]} samples on axis {axis}, t has {tt.size}"
        )
    return tt, np.moveaxis(xx, axis, -1)


def _from_response(resp: ct.TimeResponseData, name: str) -> np.ndarray:
    for labels, data in (
        (resp.output_labels, resp.y),
        (resp.state_labels, resp.x),
        (resp.input_labels, resp.u),
    ):
        if labels and name in labels and data is not None:
            arr = np.asarray(data, dtype=float)
            # python-control arrays are (n, T) or (n, ntraces, T)
            return arr[list(labels).index(name)]
    raise ValueError(
        f"signal {name!r} is not among the outputs {resp.output_labels}, states "
        f"{resp.state_labels} or inputs {resp.input_labels}"
    )


def _window(t: np.ndarray, x: np.ndarray, after: float | None) -> tuple[np.ndarray, np.ndarray]:
    if after is None:
        return t, x
    after = real_or_infinite("after", after)
    keep = t >= after
    if keep.sum() < 2:
        raise ValueError(f"fewer than two samples at or after t = {after:g} (t ends at {t[-1]:g})")
    return t[keep], x[..., keep]


def _scalar(v: np.ndarray) -> Any:
    return float(v) if np.ndim(v) == 0 else v


def chattering(
    t: Any, u: Any = None, *, after: float | None = None, axis: int | None = None
) -> Any:
    """Total variation of u per second, sum |u[i+1] - u[i]| / (t[-1] - t[0]).

    Parameters
    ----------
    t : array_like, TimeResponseData or ensemble result
        Times, shape (T,), or a response holding them (see the module docstring).
    u : array_like or str, optional
        The control signal.
        Shape (T,), or with a time axis of length T (an (N, T) ensemble gives N
        values); or the signal's name when ``t`` is a response.
    after : float, optional
        Use only the samples with t >= ``after`` (e.g. after the transient); at least two
        must remain.
    axis : int, optional
        Time axis of an array ``u``; by default the one axis of length T.

    Returns
    -------
    float or ndarray
        Total variation per second, one value per trace.

    Raises
    ------
    ValueError
        If ``t`` is not a finite, nondecreasing real 1-D array of >= 2 times, ``u`` holds
        NaN, inf, complex or non-numeric values or has no (or an ambiguous) time axis, a
        response has no signal of that name, or the time window has zero length.

    Notes
    -----
    A square wave of frequency f and amplitude A (values +-A) scores 4*A*f;
    a smooth u scores the mean |du/dt|. For a relay in sliding mode the
    value grows without bound as the time step shrinks (each step may switch
    by 2k).

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> t = np.linspace(0, 1, 5)
    >>> rp.metrics.chattering(t, np.array([1.0, -1, 1, -1, 1]))
    8.0
    """
    t, u = _window(*_series(t, u, axis, "u"), after)
    span = t[-1] - t[0]
    if span <= 0:
        raise ValueError("the time window has zero length")
    return _scalar(np.sum(np.abs(np.diff(u, axis=-1)), axis=-1) / span)


def high_frequency_share(
    t: Any,
    u: Any = None,
    cutoff: float = 10.0,
    *,
    after: float | None = None,
    axis: int | None = None,
) -> Any:
    """Share of u's power at frequencies above ``cutoff`` [Hz], in [0, 1].

    ``cutoff`` must lie below the Nyquist frequency of the resampled grid (Notes).

    Parameters
    ----------
    t : array_like, TimeResponseData or ensemble result
        Times, shape (T,), or a response holding them (see the module docstring).
    u : array_like or str, optional
        The control signal.
        Shape (T,), or with a time axis of length T (an (N, T) ensemble gives N
        values); or the signal's name when ``t`` is a response.
    cutoff : float, default 10.0
        Frequency [Hz] above which power counts as high-frequency; positive and below the
        Nyquist frequency of the resampling grid.
    after : float, optional
        Use only the samples with t >= ``after`` (e.g. after the transient); at least two
        must remain.
    axis : int, optional
        Time axis of an array ``u``; by default the one axis of length T.

    Returns
    -------
    float or ndarray
        The share, one value per trace; 0 for u identically zero.

    Raises
    ------
    ValueError
        If ``t`` is not a finite, nondecreasing real 1-D array of >= 2 times, ``u`` holds
        NaN, inf, complex or non-numeric values or has no (or an ambiguous) time axis, a
        response has no signal of that name, ``cutoff`` is not positive or not below the Nyquist
        frequency, or the time samples are not increasing.

    Notes
    -----
    u is resampled linearly on a uniform grid with the window's median step
    (exact for the uniform grids of the simulators), multiplied by a Hann
    window (so that a smooth but non-periodic u does not leak power into high
    frequencies through the window's edges), and its periodogram is summed
    above and over all frequencies (the mean, at 0 Hz, counts in the total).

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> t = np.linspace(0, 10, 2001)
    >>> slow = rp.metrics.high_frequency_share(t, np.sin(2 * np.pi * 0.5 * t), cutoff=10.0)
    >>> fast = rp.metrics.high_frequency_share(t, np.sin(2 * np.pi * 50 * t), cutoff=10.0)
    >>> bool(slow < 0.01 and fast > 0.99)
    True
    """
    cutoff = positive("cutoff", cutoff)
    t, u = _window(*_series(t, u, axis, "u"), after)
    dt = float(np.median(np.diff(t)))
    if dt <= 0:
        raise ValueError("the time samples must be increasing")
    n = int(round((t[-1] - t[0]) / dt)) + 1
    grid = t[0] + dt * np.arange(n)
    flat = u.reshape(-1, u.shape[-1])
    res = np.stack([np.interp(grid, t, row) for row in flat])
    nyquist = 0.5 / dt
    if cutoff >= nyquist:
        raise ValueError(f"cutoff {cutoff:g} Hz must be below the Nyquist frequency {nyquist:g} Hz")
    power = np.abs(np.fft.rfft(res * np.hanning(n), axis=-1)) ** 2
    freq = np.fft.rfftfreq(n, dt)
    total = power.sum(axis=-1)
    high = power[:, freq > cutoff].sum(axis=-1)
    share = np.divide(high, total, out=np.zeros_like(total), where=total > 0)
    return _scalar(share.reshape(u.shape[:-1]))


def reaching_time(
    t: Any,
    s: Any = None,
    band: float = 1e-2,
    *,
    axis: int | None = None,
    interpolate: bool = True,
) -> Any:
    """First time after which |s| stays within ``band``.

    Returns t[0] if |s| is within the band throughout and inf if it ends
    outside. Vectorised over leading (sample) axes.

    Parameters
    ----------
    t : array_like, TimeResponseData or ensemble result
        Times, shape (T,), or a response holding them (see the module docstring).
    s : array_like or str, optional
        The signal, e.g. the sliding variable (24).
        Shape (T,), or with a time axis of length T (an (N, T) ensemble gives N
        values); or the signal's name when ``t`` is a response.
    band : float, default 1e-2
        Half-width of the band around 0; positive.
    axis : int, optional
        Time axis of an array ``s``; by default the one axis of length T.
    interpolate : bool, default True
        Locate the crossing by linear interpolation (True) or return the next grid time.

    Returns
    -------
    float or ndarray
        The reaching time, one value per trace: t[0] if inside throughout, inf if it
        ends outside.

    Raises
    ------
    ValueError
        If ``t`` is not a finite, nondecreasing real 1-D array of >= 2 times, ``s`` holds
        NaN, inf, complex or non-numeric values or has no (or an ambiguous) time axis, a
        response has no signal of that name, or ``band`` is not positive.

    Notes
    -----
    With ``interpolate=True`` the crossing between the last sample outside
    the band and the next one is located by linear interpolation of |s| (so
    exp(-t) with band 0.01 on a fine grid gives ln(100) to grid accuracy);
    with ``interpolate=False`` it is the first grid time after the last
    sample outside.

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> t = np.linspace(0, 10, 10001)
    >>> round(rp.metrics.reaching_time(t, np.exp(-t), band=0.01), 3)
    4.605
    """
    band = positive("band", band)
    t, s = _series(t, s, axis, "s")
    mag = np.abs(s)
    outside = mag > band
    rev = outside[..., ::-1]
    any_out = rev.any(axis=-1)
    last = t.size - 1 - np.argmax(rev, axis=-1)  # index of the last sample outside
    nxt = np.minimum(last + 1, t.size - 1)
    if interpolate:
        a = np.take_along_axis(mag, last[..., None], -1)[..., 0]
        b = np.take_along_axis(mag, nxt[..., None], -1)[..., 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = np.where(a != b, (a - band) / (a - b), 1.0)
        entry = t[last] + frac * (t[nxt] - t[last])
    else:
        entry = t[nxt]
    entry = np.where(any_out, entry, t[0])
    entry = np.where(any_out & (last == t.size - 1), np.inf, entry)
    return _scalar(np.asarray(entry, dtype=float))


_trapezoid = np.trapezoid if hasattr(np, "trapezoid") else np.trapz  # noqa: NPY201 (numpy < 2)


def _integral(t: np.ndarray, v: np.ndarray) -> Any:
    return _scalar(_trapezoid(v, t, axis=-1))


def control_effort(
    t: Any, u: Any = None, *, after: float | None = None, axis: int | None = None
) -> Any:
    """Integral of u(t)^2 dt (trapezoidal rule). u = 2 on [0, 3] gives 12.

    Parameters
    ----------
    t : array_like, TimeResponseData or ensemble result
        Times, shape (T,), or a response holding them (see the module docstring).
    u : array_like or str, optional
        The control signal.
        Shape (T,), or with a time axis of length T (an (N, T) ensemble gives N
        values); or the signal's name when ``t`` is a response.
    after : float, optional
        Use only the samples with t >= ``after`` (e.g. after the transient); at least two
        must remain.
    axis : int, optional
        Time axis of an array ``u``; by default the one axis of length T.

    Returns
    -------
    float or ndarray
        The integral, one value per trace.

    Raises
    ------
    ValueError
        If ``t`` is not a finite, nondecreasing real 1-D array of >= 2 times, ``u`` holds
        NaN, inf, complex or non-numeric values or has no (or an ambiguous) time axis, a
        response has no signal of that name.

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> rp.metrics.control_effort(np.array([0.0, 3.0]), np.array([2.0, 2.0]))
    12.0
    """
    t, u = _window(*_series(t, u, axis, "u"), after)
    return _integral(t, u**2)


def observed_bound(t: Any, s: Any = None, after: float = 0.0, *, axis: int | None = None) -> Any:
    """max |s(t)| over t >= ``after``: the ultimate bound a simulation shows.

    Compare it with the guaranteed bounds, e.g. y_bar of (16) or sigma_M of (27).

    Parameters
    ----------
    t : array_like, TimeResponseData or ensemble result
        Times, shape (T,), or a response holding them (see the module docstring).
    s : array_like or str, optional
        The signal, e.g. the output y or the sliding variable.
        Shape (T,), or with a time axis of length T (an (N, T) ensemble gives N
        values); or the signal's name when ``t`` is a response.
    after : float, default 0.0
        Use only the samples with t >= ``after``; at least two must remain.
    axis : int, optional
        Time axis of an array ``s``; by default the one axis of length T.

    Returns
    -------
    float or ndarray
        The maximum of |s|, one value per trace.

    Raises
    ------
    ValueError
        If ``t`` is not a finite, nondecreasing real 1-D array of >= 2 times, ``s`` holds
        NaN, inf, complex or non-numeric values or has no (or an ambiguous) time axis, a
        response has no signal of that name.

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> t = np.linspace(0, 10, 101)
    >>> bool(rp.metrics.observed_bound(t, np.exp(-t), after=5.0) == np.exp(-5.0))
    True
    """
    t, s = _window(*_series(t, s, axis, "s"), after)
    return _scalar(np.max(np.abs(s), axis=-1))


def ise(t: Any, e: Any = None, *, after: float | None = None, axis: int | None = None) -> Any:
    """Integral of squared error, int e^2 dt (trapezoidal rule).

    Parameters
    ----------
    t : array_like, TimeResponseData or ensemble result
        Times, shape (T,), or a response holding them (see the module docstring).
    e : array_like or str, optional
        The error signal.
        Shape (T,), or with a time axis of length T (an (N, T) ensemble gives N
        values); or the signal's name when ``t`` is a response.
    after : float, optional
        Use only the samples with t >= ``after`` (e.g. after the transient); at least two
        must remain.
    axis : int, optional
        Time axis of an array ``e``; by default the one axis of length T.

    Returns
    -------
    float or ndarray
        The integral, one value per trace.

    Raises
    ------
    ValueError
        If ``t`` is not a finite, nondecreasing real 1-D array of >= 2 times, ``e`` holds
        NaN, inf, complex or non-numeric values or has no (or an ambiguous) time axis, a
        response has no signal of that name.

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> rp.metrics.ise(np.array([0.0, 1.0, 2.0]), np.array([-1.0, -1.0, -1.0]))
    2.0
    """
    t, e = _window(*_series(t, e, axis, "e"), after)
    return _integral(t, e**2)


def iae(t: Any, e: Any = None, *, after: float | None = None, axis: int | None = None) -> Any:
    """Integral of absolute error, int |e| dt (trapezoidal rule).

    Parameters
    ----------
    t : array_like, TimeResponseData or ensemble result
        Times, shape (T,), or a response holding them (see the module docstring).
    e : array_like or str, optional
        The error signal.
        Shape (T,), or with a time axis of length T (an (N, T) ensemble gives N
        values); or the signal's name when ``t`` is a response.
    after : float, optional
        Use only the samples with t >= ``after`` (e.g. after the transient); at least two
        must remain.
    axis : int, optional
        Time axis of an array ``e``; by default the one axis of length T.

    Returns
    -------
    float or ndarray
        The integral, one value per trace.

    Raises
    ------
    ValueError
        If ``t`` is not a finite, nondecreasing real 1-D array of >= 2 times, ``e`` holds
        NaN, inf, complex or non-numeric values or has no (or an ambiguous) time axis, a
        response has no signal of that name.

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> rp.metrics.iae(np.array([0.0, 1.0, 2.0]), np.array([-2.0, -2.0, -2.0]))
    4.0
    """
    t, e = _window(*_series(t, e, axis, "e"), after)
    return _integral(t, np.abs(e))
