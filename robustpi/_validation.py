"""Argument checks shared by every public constructor and design function.

Each check raises :class:`ValueError` with a message that names the offending
parameter, so that a user who mistypes a gain learns which one.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["positive", "nonnegative", "finite", "real_array", "check_shape"]


def _as_float(name: str, value: Any) -> float:
    if isinstance(value, bool):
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
