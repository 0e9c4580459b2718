"""Argument checks shared by every public constructor and design function.

Each check raises :class:`ValueError` with a message that names the offending
parameter, so that a user who mistypes a gain learns which one.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from .blockinfo import declare, info

__all__ = [
    "DOMAINS",
    "actuator_limits",
    "callback",
    "callables",
    "check_shape",
    "chain_level",
    "choice",
    "count",
    "flag",
    "fraction",
    "mapping",
    "name_string",
    "real_or_infinite",
    "declare_constraint",
    "declare_domains",
    "finite",
    "nonnegative",
    "param_value",
    "positive",
    "positive_values",
    "real_array",
    "real_values",
    "slopes",
    "time_grid",
]


_NOT_REAL = (bool, np.bool_, str, bytes, complex, np.complexfloating)


def _as_float(name: str, value: Any) -> float:
    if value is None or isinstance(value, _NOT_REAL):
        raise ValueError(f"parameter '{name}' must be a real number, got {value!r}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"parameter '{name}' must be a real number, got {value!r}"
        ) from None
    if arr.ndim != 0:
        raise ValueError(
            f"parameter '{name}' must be a scalar, got an array of shape {arr.shape}"
        )
    return float(arr)


def finite(name: str, value: Any) -> float:
    """Return ``value`` as a float, or raise if it is not a finite real scalar."""
    x = _as_float(name, value)
    if not np.isfinite(x):
        raise ValueError(f"parameter '{name}' must be finite, got {x}")
    return x


def positive(name: str, value: Any) -> float:
    """Return ``value`` as a float, or raise unless it is finite and > 0."""
    x = finite(name, value)
    if x <= 0:
        raise ValueError(f"parameter '{name}' must be positive, got {x}")
    return x


def nonnegative(name: str, value: Any) -> float:
    """Return ``value`` as a float, or raise unless it is finite and >= 0."""
    x = finite(name, value)
    if x < 0:
        raise ValueError(f"parameter '{name}' must be nonnegative, got {x}")
    return x


def real_or_infinite(name: str, value: Any) -> float:
    """Return ``value`` as a float, or raise unless it is a real scalar (+-inf allowed, NaN not)."""
    x = _as_float(name, value)
    if np.isnan(x):
        raise ValueError(f"parameter '{name}' must be a real number, got nan")
    return x


def count(
    name: str,
    value: Any,
    *,
    minimum: int = 1,
    maximum: int | None = None,
    budget: str = "memory",
) -> int:
    """Return ``value`` as an int, or raise unless it is an integer in [minimum, maximum].

    Refuses bools, strings, complex values, NaN, inf and non-integral floats (2.5 is not
    silently truncated to 2). ``maximum`` is a size budget: the message says so, and
    ``budget`` says what it protects ("memory", or "work" for a count of repeated runs).
    """
    if value is None or isinstance(value, _NOT_REAL):
        raise ValueError(f"parameter '{name}' must be an integer, got {value!r}")
    if isinstance(value, (int, np.integer)):
        n = int(value)
    else:
        x = _as_float(name, value)
        if not np.isfinite(x) or x != int(x):
            raise ValueError(f"parameter '{name}' must be an integer, got {value!r}")
        n = int(x)
    if n < minimum:
        raise ValueError(f"parameter '{name}' must be >= {minimum}, got {n}")
    if maximum is not None and n > maximum:
        raise ValueError(
            f"parameter '{name}' = {n} exceeds the size budget of {maximum} ({budget})"
        )
    return n


def chain_level(name: str, level: Any, n: int) -> int:
    """Return a level key of a per-level table as an int, or raise unless it is in 1..n.

    Levels are the chain's integrators x_1..x_n; a bool or a float is not a level.
    """
    if isinstance(level, bool) or not isinstance(level, (int, np.integer)) or not 1 <= level <= n:
        raise ValueError(f"parameter '{name}': level {level!r} must be an integer in 1..{n}")
    return int(level)


def name_string(name: str, value: Any) -> str:
    """Return ``value`` unless it is not a nonempty string (a label or block name)."""
    if not isinstance(value, str) or not value:
        raise ValueError(f"parameter '{name}' must be a nonempty string, got {value!r}")
    return value


def real_array(name: str, value: Any, *, domain: str = "finite") -> np.ndarray:
    """Return ``value`` as a float array, or raise if it holds NaN or inf.

    Complex, boolean, string and object arrays are refused, not converted (a complex
    value would lose its imaginary part). ``domain`` "positive" or "nonnegative" also
    checks every entry (the message gives the first bad one, as ``name[i]``).
    """
    if value is None:
        raise ValueError(f"parameter '{name}' must be an array of real numbers, got None")
    try:
        raw = np.asarray(value) if not isinstance(value, np.ndarray) else value
    except ValueError:  # a ragged nested sequence
        raise ValueError(
            f"parameter '{name}' must be an array of real numbers, got a ragged sequence "
            "(its rows differ in length)"
        ) from None
    kind = raw.dtype.kind
    if kind in "cbUSV" or (kind == "O" and any(isinstance(v, _NOT_REAL) for v in raw.ravel())):
        raise ValueError(
            f"parameter '{name}' must be an array of real numbers, got dtype {raw.dtype}"
        )
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"parameter '{name}' must be an array of real numbers"
        ) from None
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"parameter '{name}' must be finite (contains NaN or inf)")
    if domain != "finite":
        _check_entries(name, arr, domain)
    return arr


def slopes(name: str, value: Any) -> np.ndarray:
    """Return the slopes lam_1..lam_(n-1) of a chain's sliding variable as a 1-d float array.

    Only the shape is checked here (finite reals, 1-d, at least one); whether they are
    Hurwitz is :func:`robustpi.hurwitz.hurwitz_check`'s question.
    """
    lam = real_array(name, value)
    if lam.ndim != 1 or lam.size < 1:
        raise ValueError(
            f"parameter '{name}' must be a 1-d array of n - 1 >= 1 slopes, got shape {lam.shape}"
        )
    return lam


def _check_entries(name: str, arr: np.ndarray, domain: str) -> None:
    """Raise unless every entry of the finite array ``arr`` is in ``domain``."""
    if domain == "positive":
        bad = ~(arr > 0)
    elif domain == "nonnegative":
        bad = ~(arr >= 0)
    else:
        raise ValueError(f"unknown domain {domain!r} for parameter '{name}'")
    if np.any(bad):
        idx = np.unravel_index(int(np.flatnonzero(bad)[0]), arr.shape) if arr.ndim else ()
        where = f"{name}[{', '.join(str(int(i)) for i in idx)}]" if idx else name
        raise ValueError(
            f"parameter '{name}' must be {domain}: {where} = {float(arr[idx]):g}"
        )


def real_values(name: str, value: Any) -> np.ndarray:
    """Return ``value`` as a float array of any shape; NaN and inf are kept.

    For the broadcasting block functions (:func:`robustpi.sat`, the sigmoids, gamma of
    (4)): NaN and inf propagate elementwise as in numpy, but a complex value (which a
    float conversion would silently truncate to its real part), a bool, a string, None
    or an object is refused. A float array is returned as it is (no copy), so the check
    costs one dtype test on the hot path of a simulation.

    Parameters
    ----------
    name : str
        The parameter's name, for the message.
    value : array_like
        Real numbers, any shape.

    Returns
    -------
    ndarray
        ``value`` as a float64 array.

    Raises
    ------
    ValueError
        Naming ``name``, unless ``value`` holds integers or floats.

    Examples
    --------
    >>> real_values("x", [1, 2])
    array([1., 2.])
    >>> real_values("x", 1j)
    Traceback (most recent call last):
    ...
    ValueError: parameter 'x' must be real numbers, got 1j (dtype complex128)
    """
    arr = value if type(value) is np.ndarray else np.asarray(value)
    if arr.dtype.char == "d":
        return arr
    if getattr(value, "_robustpi_traced", False):  # a traced value (robustpi.ensemble._trace)
        return value
    if arr.dtype.kind in "iuf":
        return arr.astype(float)
    shown = repr(value) if len(repr(value)) < 40 else repr(value)[:37] + "..."
    raise ValueError(f"parameter '{name}' must be real numbers, got {shown} (dtype {arr.dtype})")


_INF = float("inf")


def positive_values(name: str, value: Any) -> Any:
    """Return ``value`` (a float, or a float array of any shape) unless an entry is not > 0.

    The positive counterpart of :func:`real_values`, for a level that broadcasts against
    the argument of a block function (M of :func:`robustpi.sat`, one per sample): every
    entry must be finite and > 0. A Python float is returned unchanged (the fast path of
    a single simulation).

    Parameters
    ----------
    name : str
        The parameter's name, for the message.
    value : float or array_like
        Positive finite real numbers.

    Returns
    -------
    float or ndarray

    Raises
    ------
    ValueError
        Naming ``name`` and the first bad entry, for an entry that is NaN, infinite,
        zero or negative, or a value that is not real (:func:`real_values`).

    Examples
    --------
    >>> positive_values("M", 3.0)
    3.0
    >>> positive_values("M", [1.0, -1.0])
    Traceback (most recent call last):
    ...
    ValueError: parameter 'M' must be positive and finite, got -1 (sample 1; 1 of 2 samples)
    """
    if type(value) is float:
        if 0.0 < value < _INF:
            return value
        arr = np.asarray(value)
    else:
        arr = real_values(name, value)
    ok = (arr > 0) & (arr < _INF)
    if not ok.all():
        vals = arr.ravel()
        raise ValueError(
            f"parameter '{name}' must be positive and finite, got {_worst(vals, ~ok.ravel())}"
        )
    return arr


def choice(name: str, value: Any, options: tuple[str, ...]) -> str:
    """Return ``value`` unless it is not one of the strings ``options``.

    Examples
    --------
    >>> choice("method", "exact", ("exact", "paper"))
    'exact'
    >>> choice("y_bound", "no", ("exact", "paper"))
    Traceback (most recent call last):
    ...
    ValueError: parameter 'y_bound' must be one of 'exact', 'paper', got 'no'
    """
    if not isinstance(value, str) or value not in options:
        raise ValueError(
            f"parameter '{name}' must be one of {', '.join(map(repr, options))}, got {value!r}"
        )
    return value


def flag(name: str, value: Any) -> bool:
    """Return ``value`` as a bool unless it is not True or False (a numpy bool is fine).

    ``None``, strings and numbers are refused rather than tested for truth (``"no"``
    would be true).

    Examples
    --------
    >>> flag("reference", np.True_)
    True
    >>> flag("reference", "yes")
    Traceback (most recent call last):
    ...
    ValueError: parameter 'reference' must be True or False, got 'yes'
    """
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"parameter '{name}' must be True or False, got {value!r}")
    return bool(value)


def fraction(name: str, value: Any) -> float:
    """Return ``value`` as a float unless it is not a real number in [0, 1].

    Examples
    --------
    >>> fraction("required_share", 1)
    1.0
    """
    x = finite(name, value)
    if not 0.0 <= x <= 1.0:
        raise ValueError(f"parameter '{name}' must be in [0, 1], got {x:g}")
    return x


def mapping(name: str, value: Any) -> dict[str, Any]:
    """Return a copy of ``value`` as a dict, or ``{}`` for None.

    Raises unless ``value`` is a mapping with string keys.

    Examples
    --------
    >>> mapping("params", {"a": 1.0}), mapping("params", None)
    ({'a': 1.0}, {})
    """
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ValueError(
            f"parameter '{name}' must be a mapping of parameter names to values, got {value!r}"
        )
    bad = [k for k in value if not isinstance(k, str)]
    if bad:
        raise ValueError(f"parameter '{name}' must have string keys, got the key {bad[0]!r}")
    return dict(value)


def callback(name: str, value: Any) -> Any:
    """Return ``value``, None or a callable (an optional hook), else raise naming ``name``.

    Examples
    --------
    >>> callback("check", None) is None, callback("check", print) is print
    (True, True)
    >>> callback("check", 1.0)
    Traceback (most recent call last):
    ...
    ValueError: parameter 'check' must be callable or None, got 1.0
    """
    if value is not None and not callable(value):
        raise ValueError(f"parameter '{name}' must be callable or None, got {value!r}"[:200])
    return value


def callables(
    name: str, value: Any, *, minimum: int = 1, maximum: int | None = None
) -> list[Any]:
    """Return ``value`` as a list of callables.

    Raises unless it is a sequence of ``minimum``..``maximum`` callables.

    Examples
    --------
    >>> len(callables("signals", [np.sin, np.cos], maximum=3))
    2
    >>> callables("signals", 1.0)
    Traceback (most recent call last):
    ...
    ValueError: parameter 'signals' must be a sequence of callables, got 1.0
    """
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Iterable):
        raise ValueError(f"parameter '{name}' must be a sequence of callables, got {value!r}")
    items = list(value)
    top = "" if maximum is None else f" to {maximum}"
    if len(items) < minimum or (maximum is not None and len(items) > maximum):
        raise ValueError(
            f"parameter '{name}' must hold {minimum}{top} callables, got {len(items)}"
        )
    for i, item in enumerate(items):
        if not callable(item):
            raise ValueError(f"parameter '{name}' must hold callables: {name}[{i}] = {item!r}")
    return items


def time_grid(name: str, value: Any) -> np.ndarray:
    """Return ``value`` as a float array of times; raise unless it is a valid time grid.

    A valid grid is a finite, strictly increasing 1-D array of at least two times.

    Examples
    --------
    >>> time_grid("timepts", [0, 0.5, 1])
    array([0. , 0.5, 1. ])
    >>> time_grid("timepts", [1.0, 0.0])
    Traceback (most recent call last):
    ...
    ValueError: parameter 'timepts' must be strictly increasing: timepts[1] = 0 <= timepts[0] = 1
    """
    t = real_array(name, value)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(
            f"parameter '{name}' must be a 1-D array of at least 2 times, got shape {t.shape}"
        )
    step = np.diff(t)
    if np.any(step <= 0):
        i = int(np.flatnonzero(step <= 0)[0]) + 1
        raise ValueError(
            f"parameter '{name}' must be strictly increasing: {name}[{i}] = {t[i]:g} <= "
            f"{name}[{i - 1}] = {t[i - 1]:g}"
        )
    return t


def check_shape(name: str, arr: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """Raise unless ``arr`` has exactly ``shape``."""
    if arr.shape != shape:
        raise ValueError(
            f"parameter '{name}' must have shape {shape}, got {arr.shape}"
        )
    return arr


# -- parameter domains --------------------------------------------------------
#
# Every block declares, for each of its (namespaced) params, the set of values
# it accepts. The simulation front door checks user overrides and ensemble
# samples against these declarations before it integrates anything, so a
# negative gain given as ``params={"ctrl.kp": -1}`` is refused exactly as
# ``RobustPIGains(kp=-1, ...)`` is.

DOMAINS = ("positive", "nonnegative", "finite", "any")
"""Named parameter domains: > 0, >= 0, any finite real, or unchecked (callables, objects)."""


def declare_domains(sys: Any, domains: dict[str, str]) -> None:
    """Record the domain of some params of block ``sys`` (keys namespaced).

    Parameters
    ----------
    sys : control.NonlinearIOSystem
        The block; the declarations are stored as ``sys.info.param_domains``.
    domains : dict of str to str
        ``{"ctrl.kp": "positive", ...}``; each value one of :data:`DOMAINS`.
    """
    for key, dom in domains.items():
        if dom not in DOMAINS:
            raise ValueError(f"domain of parameter '{key}' must be one of {DOMAINS}, got {dom!r}")
    declare(sys, param_domains=dict(info(sys).param_domains) | dict(domains))


def declare_constraint(sys: Any, keys: tuple[str, ...], test: Any, description: str) -> None:
    """Record a joint condition on several params of ``sys`` (e.g. a Hurwitz tuple).

    ``test(values)`` gets ``{key: scalar or (N,) array}`` and returns a bool
    (or a bool array over samples) that is True where the condition holds.
    """
    declare(sys, param_constraints=(*info(sys).param_constraints,
                                    (tuple(keys), test, str(description))))


def param_value(key: str, value: Any, domain: str, nsamples: int | None = None) -> Any:
    """Check one override or sampled column against its domain; return it as float(s).

    A scalar comes back as a float, a sample column as a float array of
    shape (N,). Strings, bools, complex values and None are refused (a numpy
    bool or a numeric string is not silently converted).

    Raises
    ------
    ValueError
        Naming ``params['key']`` and what it must be.
    """
    name = f"params['{key}']"
    if domain == "any":
        return value
    if callable(value):
        raise ValueError(f"parameter {name} must be a real number, got the callable {value!r}")
    arr = np.asarray(value) if not isinstance(value, (str, bytes)) else None
    if arr is None or arr.dtype.kind not in "iuf" or arr.dtype == object:
        raise ValueError(f"parameter {name} must be a real number, got {value!r}")
    if arr.ndim == 0:
        out: Any = float(arr)
        vals = np.array([out])
    elif arr.ndim == 1 and (nsamples is None or arr.size == nsamples):
        out = arr.astype(float)
        vals = out
    else:
        want = "a scalar" + ("" if nsamples is None else f" or shape ({nsamples},)")
        raise ValueError(f"parameter {name} must be {want}, got shape {arr.shape}")
    if not np.all(np.isfinite(vals)):
        raise ValueError(f"parameter {name} must be finite, got {_worst(vals, ~np.isfinite(vals))}")
    if domain == "positive" and np.any(vals <= 0):
        raise ValueError(f"parameter {name} must be positive, got {_worst(vals, vals <= 0)}")
    if domain == "nonnegative" and np.any(vals < 0):
        raise ValueError(f"parameter {name} must be nonnegative, got {_worst(vals, vals < 0)}")
    return out


def _worst(vals: np.ndarray, bad: np.ndarray) -> str:
    idx = np.flatnonzero(bad)
    if vals.size == 1:
        return f"{float(vals[0]):g}"
    return f"{float(vals[idx[0]]):g} (sample {int(idx[0])}; {idx.size} of {vals.size} samples)"


def actuator_limits(u_limits: Any, name: str = "u_limits") -> tuple[float, float] | None:
    """(low, high) from None, U (meaning (-U, U)) or a pair.

    Parameters
    ----------
    u_limits : None, float or (float, float)
        No limits, a symmetric limit U > 0, or the pair (low, high).
    name : str, default "u_limits"
        The parameter's name in the error message.

    Returns
    -------
    (float, float) or None
        The limits, or None for none.

    Raises
    ------
    ValueError
        If U <= 0, a limit is not finite, or low >= high.

    Examples
    --------
    >>> actuator_limits(5)
    (-5.0, 5.0)
    """
    if u_limits is None:
        return None
    if isinstance(u_limits, str) or np.ndim(u_limits) > 1:
        raise ValueError(f"parameter '{name}' must be U or (low, high), got {u_limits!r}")
    if np.ndim(u_limits) == 0:
        U = positive(name, u_limits)
        return (-U, U)
    if len(u_limits) != 2:
        raise ValueError(f"parameter '{name}' must be U or (low, high), got {u_limits!r}")
    lo, hi = (finite(name, v) for v in u_limits)
    if not lo < hi:
        raise ValueError(f"parameter '{name}' must be (low, high) with low < high, got {u_limits}")
    return (lo, hi)
