"""Checked reading of spec values: numbers with range limits, strings, tables.

Every reader raises :class:`~robustpi.design.SpecError` naming the dotted key.
Numbers are refused when they are not finite real numbers (bools and strings
are not numbers), when they exceed :data:`NUMBER_LIMIT` in magnitude (a
400-digit integer would overflow later, far from its key), or when they
break the key's own domain.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..uncertainty import UncertainReal
from .errors import SpecError

__all__ = ["NUMBER_LIMIT", "Table", "number", "uncertain", "uncertain_to_dict"]

NUMBER_LIMIT = 1e12
"""The largest magnitude of any number in a spec."""

_REQUIRED = object()


def number(
    key: str, value: Any, *, positive: bool = False, nonnegative: bool = False,
    integer: bool = False, limit: float = NUMBER_LIMIT,
) -> Any:
    """``value`` as a float (or int), checked; the error names ``key``.

    Examples
    --------
    >>> number("design.kp", 3)
    3.0
    >>> number("design.kp", -3, positive=True)
    Traceback (most recent call last):
    ...
    robustpi.design.errors.SpecError: key 'design.kp': must be positive, got -3
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(
        value, (int, float, np.integer, np.floating)
    ):
        text = repr(value)
        raise SpecError(key, f"must be a number, got {text if len(text) < 60 else text[:57]}")
    if isinstance(value, (int, np.integer)) and abs(int(value)) > limit:
        digits = len(str(abs(int(value))))
        raise SpecError(key, f"is out of range: a {digits}-digit integer (|value| <= {limit:g})")
    x = float(value)
    if not math.isfinite(x):
        raise SpecError(key, f"must be finite, got {x}")
    if abs(x) > limit:
        raise SpecError(key, f"is out of range: {x:g} (|value| <= {limit:g})")
    if positive and x <= 0:
        raise SpecError(key, f"must be positive, got {x:g}")
    if nonnegative and x < 0:
        raise SpecError(key, f"must be nonnegative, got {x:g}")
    if integer:
        if x != int(x):
            raise SpecError(key, f"must be an integer, got {x:g}")
        return int(x)
    return x


def uncertain(key: str, value: Any) -> float | UncertainReal:
    """A number or an :class:`UncertainReal` from its spec form.

    The spec form is a number, ``[low, high]``, an :class:`UncertainReal`, or
    ``{nominal, range|plusminus|percent}``.

    Raises
    ------
    SpecError
        For a bad range (low > high, nominal outside it, wrong length) or a
        non-numeric value.

    Examples
    --------
    >>> uncertain("plant.params.a", [0.4, 0.5]).nominal()
    0.45
    """  # noqa: E501
    if isinstance(value, UncertainReal):
        value = uncertain_to_dict(value)
    if isinstance(value, (list, tuple)):
        if len(value) != 2:
            raise SpecError(key, f"a range must be [low, high], got {value!r}"[:200])
        low, high = (number(f"{key}[{i}]", v) for i, v in enumerate(value))
        if low > high:
            raise SpecError(key, f"bad range [{low:g}, {high:g}]: low > high")
        return UncertainReal((low + high) / 2, range=(low, high), name=key)
    if isinstance(value, Mapping):
        t = Table(value, key)
        nominal = t.number("nominal")
        options = [n for n in ("range", "plusminus", "percent") if t.has(n)]
        if len(options) != 1:
            raise SpecError(key, "give exactly one of 'range', 'plusminus' or 'percent'")
        which = options[0]
        raw = t.raw(which)
        if which == "range":
            if not isinstance(raw, (list, tuple)) or len(raw) != 2:
                raise SpecError(f"{key}.range", f"must be [low, high], got {raw!r}"[:200])
            low, high = (number(f"{key}.range[{i}]", v) for i, v in enumerate(raw))
            if low > high:
                raise SpecError(f"{key}.range", f"bad range [{low:g}, {high:g}]: low > high")
            if not low <= nominal <= high:
                raise SpecError(f"{key}.range", f"bad range [{low:g}, {high:g}]: does not "
                                f"contain nominal {nominal:g}")
            arg: dict[str, Any] = {"range": (low, high)}
        else:
            dev = number(f"{key}.{which}", raw, nonnegative=True)
            arg = {which: dev}
        t.finish()
        try:
            result = UncertainReal(nominal, name=key, **arg)
        except ValueError as err:
            raise SpecError(key, str(err)) from None
        if not (math.isfinite(result.low) and math.isfinite(result.high)) or max(
            abs(result.low), abs(result.high)
        ) > NUMBER_LIMIT:
            raise SpecError(key, f"is out of range: [{result.low:g}, {result.high:g}] "
                            f"(|value| <= {NUMBER_LIMIT:g})")
        return result
    return number(key, value)


def uncertain_to_dict(value: float | UncertainReal) -> Any:
    """The spec form of a number or an :class:`UncertainReal` (exact round trip).

    Examples
    --------
    >>> uncertain_to_dict(UncertainReal(1.0, range=(0.8, 1.0)))
    {'nominal': 1.0, 'range': [0.8, 1.0]}
    """
    if isinstance(value, UncertainReal):
        return {"nominal": value.nominal(), "range": [value.low, value.high]}
    return float(value)


class Table:
    """A spec table being read: take keys, then :meth:`finish` rejects the rest.

    Parameters
    ----------
    data : mapping
        The table.
    path : str
        Its dotted key (``""`` for the top level).

    Raises
    ------
    SpecError
        If ``data`` is not a mapping.

    Examples
    --------
    >>> t = Table({"kp": 3.0, "kpp": 1.0}, "design")
    >>> t.number("kp")
    3.0
    >>> t.finish()
    Traceback (most recent call last):
    ...
    robustpi.design.errors.SpecError: key 'design.kpp': unknown key; did you mean 'kp'? (known keys here: kp)
    """  # noqa: E501

    def __init__(self, data: Any, path: str) -> None:
        if not isinstance(data, Mapping):
            text = repr(data)
            raise SpecError(path or "<spec>", f"must be a table, got {text[:60]}")
        self.data = dict(data)
        self.path = path
        self.seen: set[str] = set()

    def key(self, name: str) -> str:
        """The dotted key of ``name`` in this table."""
        return f"{self.path}.{name}" if self.path else name

    def has(self, name: str) -> bool:
        """Whether the table holds ``name``."""
        return name in self.data and self.data[name] is not None

    def raw(self, name: str, default: Any = _REQUIRED) -> Any:
        """The value of ``name`` (``None`` counts as absent), or ``default``.

        A required key that is missing while an unknown key close to it is present
        (a typo: ``rh0`` for ``rho``) is reported as that unknown key.
        """
        self.seen.add(name)
        if not self.has(name):
            if default is _REQUIRED:
                typo = difflib.get_close_matches(
                    name, [str(k) for k in self.data if k not in self.seen], n=1, cutoff=0.6)
                if typo:
                    raise SpecError(self.key(typo[0]), f"unknown key; did you mean {name!r}? "
                                    f"({self.key(name)!r} is required)")
                raise SpecError(self.key(name), "is required")
            return default
        return self.data[name]

    def string(self, name: str, default: Any = _REQUIRED, choices: Any = None) -> Any:
        """A string value, optionally one of ``choices``."""
        if not self.has(name) and default is not _REQUIRED:
            self.seen.add(name)
            return default
        value = self.raw(name)
        if not isinstance(value, str):
            raise SpecError(self.key(name), f"must be a string, got {value!r}"[:200])
        if choices is not None and value not in choices:
            raise SpecError(self.key(name), f"must be one of {', '.join(map(repr, choices))}, "
                            f"got {value[:40]!r}")
        return value

    def number(self, name: str, default: Any = _REQUIRED, **checks: Any) -> Any:
        """A number (see :func:`number`), or ``default`` when absent."""
        if not self.has(name) and default is not _REQUIRED:
            self.seen.add(name)
            return default
        return number(self.key(name), self.raw(name), **checks)

    def finish(self) -> None:
        """Raise for the first key that was not read."""
        unknown = [k for k in self.data if k not in self.seen]
        if unknown:
            known = ", ".join(sorted(self.seen)) or "none"
            close = difflib.get_close_matches(str(unknown[0]), sorted(self.seen), n=1,
                                              cutoff=0.6)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise SpecError(self.key(str(unknown[0])),
                            f"unknown key{hint} (known keys here: {known})")
