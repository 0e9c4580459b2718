"""Uncertain real parameters and sets of them (like MATLAB's ``ureal``).

A plant block accepts an :class:`UncertainReal` wherever it accepts a number.
The block's ``params`` then hold the nominal value (so python-control
simulates the nominal plant), and the block's ``uncertainty`` attribute holds
an :class:`UncertainSet` keyed by the namespaced params names. The set yields
its corners, random samples and grids as ``{param name: array}``, which is
exactly the ``params`` override that python-control, a loop of simulations or
the ensemble simulator takes.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Iterator, Mapping
from typing import Any

import numpy as np

from ._validation import count, finite, name_string, real_array

__all__ = [
    "MAX_POINTS",
    "UncertainReal",
    "UncertainSet",
    "split_uncertain",
    "uncertain_parameters",
]

MAX_POINTS = 2**22
"""Size budget of :meth:`UncertainSet.sample`, ``grid`` and ``vertices``: at most this many
points (4,194,304; 32 MiB per parameter). ``grid(1000)`` of 6 parameters (1e18 points) or
``vertices()`` of 40 parameters (1.1e12 corners) are refused up front instead of exhausting
memory."""


class UncertainReal:
    """A real parameter known to lie in an interval around a nominal value.

    Give exactly one of ``plusminus``, ``range`` or ``percent``. The plants take one wherever
    they take a number, e.g. the pendulum's 1/J = 0.8 +- 0.2 and MgL/(2J) = 1 +- 0.25 of
    Sec. 3.3, or the bounds 0 < b_low <= b <= b_high of (22).

    Parameters
    ----------
    nominal : float
        Nominal value.
    plusminus : float or (float, float), optional
        Symmetric deviation d (range nominal +- d), or (down, up); nonnegative.
    range : (float, float), optional
        Lower and upper limits; must contain ``nominal``.
    percent : float, optional
        Symmetric deviation in percent of ``|nominal|``; nonnegative.
    name : str, optional
        Label used in reports and error messages (a nonempty string).

    Raises
    ------
    ValueError
        If ``nominal`` or a limit is not a finite real number, not exactly one of
        ``plusminus``, ``range`` and ``percent`` is given, a deviation is negative,
        ``range`` is not a pair, the limits overflow, or the range does not contain
        ``nominal``.

    Examples
    --------
    >>> from robustpi.uncertainty import UncertainReal
    >>> inv_J = UncertainReal(0.8, plusminus=0.2)
    >>> inv_J.vertices()
    array([0.6, 1. ])
    >>> UncertainReal(2.0, percent=10).grid(3)
    array([1.8, 2. , 2.2])
    """

    __slots__ = ("_nominal", "_low", "_high", "name")

    def __init__(
        self,
        nominal: float,
        *,
        plusminus: float | tuple[float, float] | None = None,
        range: tuple[float, float] | None = None,  # noqa: A002 - mirrors ureal's 'Range'
        percent: float | None = None,
        name: str | None = None,
    ) -> None:
        if name is not None:
            name_string("name", name)
        label = name or "uncertain parameter"
        nom = finite(f"{label}: nominal", nominal)
        given = [v is not None for v in (plusminus, range, percent)]
        if sum(given) != 1:
            raise ValueError(
                f"{label}: give exactly one of 'plusminus', 'range' or 'percent'"
            )
        if plusminus is not None:
            if np.ndim(plusminus) == 0:
                down = up = finite(f"{label}: plusminus", plusminus)
            else:
                down, up = (finite(f"{label}: plusminus", v) for v in plusminus)
            if down < 0 or up < 0:
                raise ValueError(f"{label}: 'plusminus' must be nonnegative")
            low, high = nom - down, nom + up
        elif range is not None:
            if np.ndim(range) != 1 or len(range) != 2:
                raise ValueError(f"{label}: 'range' must be a pair (low, high)")
            low, high = (finite(f"{label}: range", v) for v in range)
        else:
            pct = finite(f"{label}: percent", percent)
            if pct < 0:
                raise ValueError(f"{label}: 'percent' must be nonnegative")
            low, high = nom - abs(nom) * pct / 100, nom + abs(nom) * pct / 100
        if not (np.isfinite(low) and np.isfinite(high)):
            which = "plusminus" if plusminus is not None else (
                "range" if range is not None else "percent")
            raise ValueError(
                f"{label}: parameter '{which}' gives a range [{low:g}, {high:g}] that "
                "overflows the floating-point range"
            )
        if not low <= nom <= high:
            raise ValueError(
                f"{label}: range [{low:g}, {high:g}] must contain the nominal value {nom:g}"
            )
        self._nominal, self._low, self._high, self.name = nom, low, high, name

    @property
    def low(self) -> float:
        """Lower limit."""
        return self._low

    @property
    def high(self) -> float:
        """Upper limit."""
        return self._high

    def nominal(self) -> float:
        """The nominal value."""
        return self._nominal

    def vertices(self) -> np.ndarray:
        """The two end points (one if the interval is degenerate)."""
        if self._low == self._high:
            return np.array([self._low])
        return np.array([self._low, self._high])

    def sample(self, nsamples: int, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """``nsamples`` values drawn uniformly from the interval.

        Parameters
        ----------
        nsamples : int
            Number of values, an integer in [0, :data:`MAX_POINTS`] (2.5 is refused, not
            truncated).
        rng : numpy.random.Generator or int, optional
            Random generator or seed (``numpy.random.default_rng``'s argument).

        Returns
        -------
        ndarray, shape (nsamples,)
            The values.

        Raises
        ------
        ValueError
            If ``nsamples`` is not an integer in [0, MAX_POINTS].
        """
        nsamples = count("nsamples", nsamples, minimum=0, maximum=MAX_POINTS)
        return np.random.default_rng(rng).uniform(self._low, self._high, nsamples)

    def grid(self, npoints: int) -> np.ndarray:
        """``npoints`` >= 2 equally spaced values from low to high (both included).

        Parameters
        ----------
        npoints : int
            Number of values, an integer in [2, :data:`MAX_POINTS`].

        Returns
        -------
        ndarray, shape (npoints,)
            The values.

        Raises
        ------
        ValueError
            If ``npoints`` is not an integer in [2, MAX_POINTS].
        """
        npoints = count("npoints", npoints, minimum=2, maximum=MAX_POINTS)
        return np.linspace(self._low, self._high, npoints)

    def renamed(self, name: str) -> UncertainReal:
        """A copy labelled ``name``.

        Parameters
        ----------
        name : str
            The new label.

        Returns
        -------
        UncertainReal
            Same nominal value and limits, labelled ``name``.
        """
        return UncertainReal(self._nominal, range=(self._low, self._high), name=name)

    def __repr__(self) -> str:
        label = f"{self.name}: " if self.name else ""
        return f"UncertainReal({label}{self._nominal:g} in [{self._low:g}, {self._high:g}])"


class UncertainSet:
    """A box of independent uncertain real parameters, keyed by params name.

    Parameters
    ----------
    params : mapping of str to UncertainReal, or iterable of named UncertainReal
        The uncertain parameters. Keys are the (namespaced) params names of
        the blocks they belong to, e.g. ``"plant.inv_J"``.

    Raises
    ------
    ValueError
        If ``params`` is neither a mapping nor an iterable (a string is refused), a key is
        not a nonempty string, a value is not an :class:`UncertainReal`, or an item of an
        iterable has no name.

    Examples
    --------
    >>> from robustpi.uncertainty import UncertainReal, UncertainSet
    >>> box = UncertainSet({"plant.inv_J": UncertainReal(0.8, plusminus=0.2),
    ...                     "plant.c": UncertainReal(1.0, plusminus=0.25)})
    >>> box.vertices()["plant.c"]
    array([0.75, 1.25, 0.75, 1.25])
    >>> box.contains({"plant.inv_J": [0.7, 1.1], "plant.c": 1.0})
    array([ True, False])
    """

    def __init__(self, params: Mapping[str, UncertainReal] | Iterable[UncertainReal] = ()) -> None:
        if isinstance(params, Mapping):
            for k, v in params.items():
                name_string("params key", k)
                if not isinstance(v, UncertainReal):
                    raise ValueError(
                        f"UncertainSet: parameter 'params'['{k}'] is not an UncertainReal, "
                        f"got {v!r}"
                    )
            items = {k: v.renamed(k) for k, v in params.items()}
        else:
            if isinstance(params, (str, bytes)) or not isinstance(params, Iterable):
                raise ValueError(
                    "UncertainSet: parameter 'params' must be a mapping or an iterable of "
                    f"named UncertainReal, got {params!r}"
                )
            items = {}
            for v in params:
                if not isinstance(v, UncertainReal):
                    raise ValueError(
                        f"UncertainSet: parameter 'params' holds {v!r}, not an UncertainReal"
                    )
                if not v.name:
                    raise ValueError(
                        "UncertainSet: every UncertainReal of parameter 'params' needs a name"
                    )
                items[v.name] = v
        for k, v in items.items():
            if not isinstance(v, UncertainReal):
                raise ValueError(f"UncertainSet: '{k}' is not an UncertainReal")
        self._params: dict[str, UncertainReal] = items

    @property
    def names(self) -> list[str]:
        """Parameter names, in order."""
        return list(self._params)

    def __len__(self) -> int:
        return len(self._params)

    def __iter__(self) -> Iterator[UncertainReal]:
        return iter(self._params.values())

    def __getitem__(self, name: str) -> UncertainReal:
        return self._params[name]

    def __or__(self, other: UncertainSet) -> UncertainSet:
        clash = set(self.names) & set(other.names)
        if clash:
            raise ValueError(f"UncertainSet: parameter(s) {sorted(clash)} appear twice")
        return UncertainSet(self._params | other._params)

    def nominal(self) -> dict[str, float]:
        """The nominal point, ``{name: value}``."""
        return {k: v.nominal() for k, v in self._params.items()}

    def _budget(self, points: int, what: str, arg: str) -> None:
        if points > MAX_POINTS:
            raise ValueError(
                f"UncertainSet.{what}: {points:.4g} points for {len(self)} parameters exceed "
                f"the size budget of {MAX_POINTS} points (robustpi.uncertainty.MAX_POINTS); "
                f"reduce parameter '{arg}'" if arg else
                f"UncertainSet.{what}: {points:.4g} corners of {len(self)} parameters exceed "
                f"the size budget of {MAX_POINTS} points (robustpi.uncertainty.MAX_POINTS); "
                "use sample(nsamples) instead"
            )

    def vertices(self) -> dict[str, np.ndarray]:
        """All 2^n corners of the box, ``{name: array of 2^n values}``.

        Raises
        ------
        ValueError
            If there are more than :data:`MAX_POINTS` corners (more than 22 parameters).
        """
        self._budget(int(np.prod([len(v.vertices()) for v in self], dtype=float)),
                     "vertices", "")
        names = self.names
        corners = list(itertools.product(*(self._params[k].vertices() for k in names)))
        return {k: np.array([c[i] for c in corners]) for i, k in enumerate(names)}

    def sample(
        self, nsamples: int, rng: np.random.Generator | int | None = None
    ) -> dict[str, np.ndarray]:
        """``nsamples`` independent uniform samples of the box.

        Parameters
        ----------
        nsamples : int
            Number of samples, an integer in [0, :data:`MAX_POINTS`].
        rng : numpy.random.Generator or int, optional
            Random generator or seed (``numpy.random.default_rng``'s argument).

        Returns
        -------
        dict of str to ndarray
            ``{name: (nsamples,) array}``, a ``params`` override for the ensemble simulator.

        Raises
        ------
        ValueError
            If ``nsamples`` is not an integer in [0, MAX_POINTS].
        """
        nsamples = count("nsamples", nsamples, minimum=0, maximum=MAX_POINTS)
        rng = np.random.default_rng(rng)
        return {k: v.sample(nsamples, rng) for k, v in self._params.items()}

    def grid(self, npoints: int) -> dict[str, np.ndarray]:
        """A full tensor grid with ``npoints`` >= 2 points per parameter (npoints^len points).

        Parameters
        ----------
        npoints : int
            Points per parameter, an integer >= 2.

        Returns
        -------
        dict of str to ndarray
            ``{name: array of npoints^len values}``.

        Raises
        ------
        ValueError
            If ``npoints`` is not an integer >= 2, or npoints^len exceeds :data:`MAX_POINTS`.
        """
        npoints = count("npoints", npoints, minimum=2, maximum=MAX_POINTS)
        self._budget(int(float(npoints) ** len(self)) if len(self) else 1, "grid", "npoints")
        names = self.names
        points = list(itertools.product(*(self._params[k].grid(npoints) for k in names)))
        return {k: np.array([p[i] for p in points]) for i, k in enumerate(names)}

    def contains(self, values: Mapping[str, Any]) -> np.ndarray:
        """Boolean array: which points of ``values`` lie in the box.

        Parameters
        ----------
        values : mapping of str to float or array_like
            Maps every parameter name to a number or an array of real numbers (arrays
            broadcast against each other).

        Returns
        -------
        ndarray of bool
            True where every parameter lies within its limits.

        Raises
        ------
        ValueError
            If ``values`` is not a mapping, lacks a parameter, or holds non-real values.
        """
        if not isinstance(values, Mapping):
            raise ValueError(f"parameter 'values' must be a mapping {{name: value}}, "
                             f"got {values!r}")
        missing = [k for k in self._params if k not in values]
        if missing:
            raise ValueError(f"parameter 'values' lacks the parameter(s) {missing}")
        ok = np.array(True)
        for k, v in self._params.items():
            x = real_array(f"values['{k}']", values[k])
            ok = ok & (x >= v.low) & (x <= v.high)
        return ok

    def __repr__(self) -> str:
        inner = ", ".join(repr(v) for v in self._params.values())
        return f"UncertainSet({inner})"


def split_uncertain(
    name: str, values: Mapping[str, Any] | None
) -> tuple[dict[str, Any], UncertainSet]:
    """Split a block's params into nominal values and an uncertain set.

    Parameters
    ----------
    name : str
        The block's name; the uncertain set's keys are ``"<name>.<key>"``.
    values : mapping of str to object, or None
        The block's params, unprefixed; values may be numbers, arrays,
        :class:`UncertainReal` or other objects (e.g. callables).

    Returns
    -------
    nominal : dict
        The unprefixed params, each :class:`UncertainReal` replaced by its nominal value.
    uncertain : UncertainSet
        The uncertain ones, keyed ``"<name>.<key>"``.

    Raises
    ------
    ValueError
        If ``name`` is not a nonempty string, ``values`` is not a mapping, or a value
        is a string, bool, complex, None, NaN or inf (numbers must be finite reals;
        arrays finite and real; other objects, e.g. callables, pass unchanged).

    Examples
    --------
    >>> from robustpi.uncertainty import UncertainReal, split_uncertain
    >>> nominal, box = split_uncertain("plant", {"b": UncertainReal(0.8, plusminus=0.2), "c": 1.0})
    >>> nominal
    {'b': 0.8, 'c': 1.0}
    >>> box.names
    ['plant.b']
    """
    name_string("name", name)
    if values is not None and not isinstance(values, Mapping):
        raise ValueError(f"parameter 'values' (the block's params) must be a mapping, "
                         f"got {values!r}")
    nominal: dict[str, Any] = {}
    uncertain: dict[str, UncertainReal] = {}
    for key, value in (values or {}).items():
        name_string("params key", key)
        if isinstance(value, UncertainReal):
            nominal[key] = value.nominal()
            uncertain[f"{name}.{key}"] = value
        elif value is None or isinstance(value, (str, bytes, bool, complex, np.bool_,
                                                 np.number, int, float)):
            nominal[key] = finite(f"params['{key}']", value)
        elif isinstance(value, (np.ndarray, list, tuple)):
            nominal[key] = real_array(f"params['{key}']", value)
        else:
            nominal[key] = value
    return nominal, UncertainSet(uncertain)


def uncertain_parameters(*systems: Any) -> UncertainSet:
    """Collect the uncertain parameters of blocks, or of interconnections of them.

    Parameters
    ----------
    *systems : control.InputOutputSystem
        Blocks (their ``uncertainty`` attribute is read) or interconnections (their
        ``syslist`` blocks are read); blocks without uncertainty contribute nothing.

    Returns
    -------
    UncertainSet
        The union of the blocks' uncertain sets.

    Raises
    ------
    ValueError
        If two blocks declare the same params name.

    Examples
    --------
    >>> import robustpi as rp
    >>> from robustpi.uncertainty import UncertainReal, UncertainSet, uncertain_parameters
    >>> import control as ct
    >>> blk = ct.nlsys(lambda t, x, u, p: -x, None, inputs=1, states=1, name="blk")
    >>> blk.uncertainty = UncertainSet({"blk.a": UncertainReal(1.0, plusminus=0.5)})
    >>> uncertain_parameters(blk).names
    ['blk.a']
    """
    result = UncertainSet()
    for sys in systems:
        for sub in getattr(sys, "syslist", [sys]):
            found = getattr(sub, "uncertainty", None)
            if isinstance(found, UncertainSet):
                result = result | found
    return result
