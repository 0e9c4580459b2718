"""Level tables of chain specs: the order n, level keys 1..n, and per-level values.

A chain spec (``plant.kind = "chain"``) states its terms and their bounds by
level: ``[plant.f] 2 = "..."``, ``[requirements.kappa] 2 = 1e-3``. TOML keys
are strings (``"2"``), Python's may be ints; both are read here, checked to be
levels of the chain, and every error names the dotted key
(``plant.f.7``), as :class:`~robustpi.design.SpecError`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .errors import SpecError
from .kinds import MAX_CHAIN_ORDER, MIN_CHAIN_ORDER
from .numbers import number

__all__ = ["chain_order", "level_bounds", "level_expressions", "level_of"]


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
    n = number("plant.n", n, integer=True)
    if n == 1:
        raise SpecError("plant.n", 'n = 1 is the first-order plant (1): use plant.kind = '
                        '"first_order" (with rho) instead of a chain')
    if not MIN_CHAIN_ORDER <= n <= MAX_CHAIN_ORDER:
        raise SpecError("plant.n", f"must be an integer from {MIN_CHAIN_ORDER} to "
                        f"{MAX_CHAIN_ORDER}, got {n}")
    return n


def level_of(key: str, level: Any, n: int) -> int:
    """A level key of a chain table (``"2"`` in TOML, 2 in Python), checked to be in 1..n.

    Raises
    ------
    SpecError
        Naming ``key.level``.

    Examples
    --------
    >>> level_of("plant.f", "2", 6)
    2
    >>> level_of("plant.d", 7, 6)
    Traceback (most recent call last):
    ...
    robustpi.design.errors.SpecError: key 'plant.d.7': level 7 is outside 1..6 (the chain's levels)
    """
    if isinstance(level, (bool, np.bool_)):
        raise SpecError(f"{key}.{level}", f"a level must be an integer in 1..{n}")
    if isinstance(level, (int, np.integer)):
        value = int(level)
    elif isinstance(level, str) and level.strip().isdigit():
        value = int(level.strip())
    else:
        raise SpecError(f"{key}.{str(level)[:20]}", f"a level must be an integer in 1..{n}")
    if not 1 <= value <= n:
        raise SpecError(f"{key}.{value}", f"level {value} is outside 1..{n} (the chain's levels)")
    return value


def level_expressions(exprs: dict[str, Any], info: Any, n: int) -> dict[str, Any]:
    """{"f": {level: text}, "d": {...}} (or already flat "f.2" keys) as flat "f.<level>"."""
    flat: dict[str, Any] = {}
    for key, value in exprs.items():
        head = str(key).split(".")[0]
        if head not in info.expressions:
            raise SpecError(f"plant.{key}", f"is not an expression table of a {info.name!r} "
                            f"plant (it has {', '.join(info.expressions)})")
        if "." in str(key):
            flat[f"{head}.{level_of(f'plant.{head}', str(key).split('.', 1)[1], n)}"] = value
            continue
        if value is None:
            continue
        if not isinstance(value, Mapping):
            raise SpecError(f"plant.{key}", f"must be a table {{level: expression}} with "
                            f"levels 1..{n}, got {value!r}"[:200])
        for level, text in value.items():
            flat[f"{key}.{level_of(f'plant.{key}', level, n)}"] = text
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
        i = level_of(key, level, MAX_CHAIN_ORDER)
        out[i] = number(f"{key}.{i}", bound, nonnegative=True)
    return dict(sorted(out.items()))
