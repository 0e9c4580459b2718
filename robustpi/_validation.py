"""Argument checks shared by every public constructor and design function.

Each check raises :class:`ValueError` with a message that names the offending
parameter, so that a user who mistypes a gain learns which one.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = [
    "DOMAINS",
    "check_shape",
    "declare_constraint",
    "declare_domains",
    "finite",
    "nonnegative",
    "param_value",
    "positive",
    "real_array",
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


def real_array(name: str, value: Any) -> np.ndarray:
    """Return ``value`` as a float array, or raise if it holds NaN or inf."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"parameter '{name}' must be an array of real numbers"
        ) from None
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"parameter '{name}' must be finite (contains NaN or inf)")
    return arr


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
        The block; the declarations are stored as ``sys.param_domains``.
    domains : dict of str to str
        ``{"ctrl.kp": "positive", ...}``; each value one of :data:`DOMAINS`.
    """
    for key, dom in domains.items():
        if dom not in DOMAINS:
            raise ValueError(f"domain of parameter '{key}' must be one of {DOMAINS}, got {dom!r}")
    sys.param_domains = dict(getattr(sys, "param_domains", None) or {}) | dict(domains)


def declare_constraint(sys: Any, keys: tuple[str, ...], test: Any, description: str) -> None:
    """Record a joint condition on several params of ``sys`` (e.g. a Hurwitz tuple).

    ``test(values)`` gets ``{key: scalar or (N,) array}`` and returns a bool
    (or a bool array over samples) that is True where the condition holds.
    """
    cons = list(getattr(sys, "param_constraints", None) or [])
    cons.append((tuple(keys), test, str(description)))
    sys.param_constraints = cons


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
