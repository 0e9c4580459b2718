"""Level tables of chain specs: the order n, level keys 1..n, and per-level values.

A chain spec (``plant.kind = "chain"``) states its terms and their bounds by
level: ``[plant.f] 2 = "..."``, ``[requirements.kappa] 2 = 1e-3``. TOML keys
are strings (``"2"``), Python's may be ints; both are read here, checked to be
levels of the chain, and every error names the dotted key
(``plant.f.7``), as :class:`~robustpi.design.SpecError`.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

import numpy as np

from .errors import SpecError
from .kinds import MAX_CHAIN_ORDER, MIN_CHAIN_ORDER
from .numbers import number

__all__ = ["chain_order", "level_bounds", "level_expressions", "level_of"]

_INTEGER = re.compile(r"-?[1-9][0-9]*|0")
"""A level written as an integer: ASCII digits, no sign but minus, no leading zeros."""


def chain_order(n: Any) -> int:
    """``plant.n`` of a chain spec: an integer from 2 to 20.

    n = 1 is refused, not mapped: it is the ``first_order`` kind, plant (1),
    with the robust PI (13) on e = y (no sliding surface, no lams), and its
    spec has ``rho``, not level tables.

    Raises
    ------
    SpecError
        Naming ``plant.n``.

    Examples
    --------
    >>> chain_order(6)
    6
    >>> chain_order(1)
    Traceback (most recent call last):
    ...
    robustpi.design.errors.SpecError: key 'plant.n': n = 1 is the first-order plant (1): use plant.kind = "first_order" (with rho) instead of a chain
    """  # noqa: E501
    if n is None:
        raise SpecError("plant.n", "is required (the order of the chain, 2..20)")
    real = isinstance(n, (int, float, np.integer, np.floating)) and not isinstance(
        n, (bool, np.bool_))
    if real and n == n and n != 1 and not MIN_CHAIN_ORDER <= n <= MAX_CHAIN_ORDER:
        # 1e300 or 400 digits: the range of n, not the range of every number in a spec
        shown = _shown(n) if isinstance(n, (int, np.integer)) else f"{n:g}"
        raise SpecError("plant.n", f"must be an integer from {MIN_CHAIN_ORDER} to "
                        f"{MAX_CHAIN_ORDER}, got {shown}")
    n = number("plant.n", n, integer=True)
    if n == 1:
        raise SpecError("plant.n", 'n = 1 is the first-order plant (1): use plant.kind = '
                        '"first_order" (with rho) instead of a chain')
    if not MIN_CHAIN_ORDER <= n <= MAX_CHAIN_ORDER:
        raise SpecError("plant.n", f"must be an integer from {MIN_CHAIN_ORDER} to "
                        f"{MAX_CHAIN_ORDER}, got {n}")
    return n


def _shown(level: Any) -> str:
    """A level key as an error message shows it (a 400-digit key is cut to 20 characters)."""
    if isinstance(level, (int, np.integer)) and not -(10**20) < level < 10**20:
        return ("-" if level < 0 else "") + "9" * 3 + "..."  # str() of a huge int may raise
    text = str(level)
    return text if len(text) <= 20 else text[:17] + "..."


def level_of(key: str, level: Any, n: int | None) -> int:
    """A level key of a chain table (``"2"`` in TOML, 2 in Python), checked to be in 1..n.

    ``n = None``: the order is not known where the table is read, every level
    >= 1 passes and the range 1..n is checked where n is known.

    Raises
    ------
    SpecError
        Naming ``key.level``.

    Notes
    -----
    A string level is an integer written as TOML and Python write one: ASCII
    digits with an optional minus sign, no leading zeros, ``+`` or blanks (so
    ``"02"``, ``"²"`` and ``" 2"`` are refused, and ``"-1"`` is the level -1,
    outside 1..n as the Python key -1 is). The order is not known for the
    requirements table; :class:`DesignSpec` checks the range with the same
    message.

    Examples
    --------
    >>> level_of("plant.f", "2", 6)
    2
    >>> level_of("plant.d", 7, 6)
    Traceback (most recent call last):
    ...
    robustpi.design.errors.SpecError: key 'plant.d.7': level 7 is outside 1..6 (the chain's levels)
    >>> level_of("plant.d", "02", 6)
    Traceback (most recent call last):
    ...
    robustpi.design.errors.SpecError: key 'plant.d.02': a level must be an integer in 1..6, got '02'
    """
    levels = "1..n" if n is None else f"1..{n}"
    if isinstance(level, (int, np.integer)) and not isinstance(level, (bool, np.bool_)):
        value = int(level)
    elif isinstance(level, str) and _INTEGER.fullmatch(level):
        value = int(level) if len(level) <= 20 else 10**21  # int() of 5000 digits raises
    else:
        shown = _shown(level)
        raise SpecError(f"{key}.{shown}", f"a level must be an integer in {levels}, got "
                        f"{shown!r}")
    if value < 1 or (n is not None and value > n) or value > 10**20:
        shown = _shown(value if value <= 10**20 else level)
        raise SpecError(f"{key}.{shown}", f"level {shown} is outside {levels} (the chain's "
                        "levels)")
    return value


def _add(out: dict[Any, Any], key: str, level: int, value: Any, where: Any) -> None:
    """``out[where] = value``, refusing a level that the table gives twice ("2" and 2)."""
    if where in out:
        raise SpecError(f"{key}.{level}", f"level {level} is given twice (as the keys "
                        f"\"{level}\" and {level}, or as a table and a dotted key)")
    out[where] = value


def level_expressions(exprs: dict[str, Any], info: Any, n: int) -> dict[str, Any]:
    """{"f": {level: text}, "d": {...}} (or already flat "f.2" keys) as flat "f.<level>"."""
    flat: dict[str, Any] = {}
    for key, value in exprs.items():
        head = str(key).split(".")[0]
        if head not in info.expressions:
            raise SpecError(f"plant.{key}", f"is not an expression table of a {info.name!r} "
                            f"plant (it has {', '.join(info.expressions)})")
        if "." in str(key):
            level = level_of(f"plant.{head}", str(key).split(".", 1)[1], n)
            _add(flat, f"plant.{head}", level, value, f"{head}.{level}")
            continue
        if value is None:
            continue
        if not isinstance(value, Mapping):
            raise SpecError(f"plant.{key}", f"must be a table {{level: expression}} with "
                            f"levels 1..{n}, got {value!r}"[:200])
        for level, text in value.items():
            i = level_of(f"plant.{key}", level, n)
            _add(flat, f"plant.{key}", i, text, f"{key}.{i}")
    order = list(info.expressions)  # f before d, then by level
    return dict(sorted(flat.items(), key=lambda kv: (order.index(kv[0].split(".")[0]),
                                                      int(kv[0].split(".")[1]))))


def level_bounds(key: str, value: Any) -> dict[int, float] | tuple[float, ...]:
    """{level: bound} from a table, or a tuple from a list of one bound per level 1..n."""
    if isinstance(value, (list, tuple)):
        if len(value) > MAX_CHAIN_ORDER:
            raise SpecError(key, f"gives {len(value)} levels; a chain has at most "
                            f"{MAX_CHAIN_ORDER}")
        return tuple(number(f"{key}[{i}]", v, nonnegative=True) for i, v in enumerate(value))
    if not isinstance(value, Mapping):
        raise SpecError(key, f"must be a table {{level: bound}} (or a list of one bound per "
                        f"level), got {value!r}"[:200])
    out = {}
    for level, bound in value.items():
        i = level_of(key, level, None)
        _add(out, key, i, number(f"{key}.{i}", bound, nonnegative=True), i)
    return dict(sorted(out.items()))
