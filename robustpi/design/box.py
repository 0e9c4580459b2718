"""Bounds over the box of a spec's uncertain parameters: b_low, b_high, r_bar, sup |rho/b|.

A spec may give the input gain and the perturbation bound as expressions in
the plant's parameters (``b = "K/J"``, ``rbar = "(B*101 + T_max)/J"``); the
parameters are shared, so the lumped term the conditions use is bounded as
one function, sup |rbar(p)/b(p)| over the box, not as r_bar/b_low with the
two extremes taken at different corners. For the DC motor of the examples
(J*dw/dt = K*u - B*w - T_load) J cancels: sup |rho/b| = 0.31 against
17.6/37.5 = 0.47.

**How the sup is taken** (:func:`box_extremes`). Each expression is evaluated
at the 2^m corners of the box and at :data:`BOX_SAMPLES` random points inside
it (rng 0). For an expression that is monotone in each parameter (products,
quotients and sums of positive parameters, as physical gains and bounds are)
the extremes are at corners and the corner values are exact. When a random
point goes beyond the corners' range, the expression has an interior
extreme: the extreme found is widened by :data:`INTERIOR_MARGIN` (sup up,
inf down), and the returned note says so. Either way the method is stated
in the design report.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..uncertainty import UncertainReal
from .errors import SpecError
from .expressions import Expression

__all__ = ["BOX_SAMPLES", "INTERIOR_MARGIN", "BoxRange", "box_extremes", "box_points"]

BOX_SAMPLES = 4096
"""Random points of the box, besides its corners, at which bounds are evaluated."""

INTERIOR_MARGIN = 0.05
"""Relative widening of an extreme found inside the box (not at a corner)."""


@dataclass(frozen=True)
class BoxRange:
    """The range of an expression over the parameter box, and how it was found.

    Attributes
    ----------
    low, high : float
        The inf and sup (widened by :data:`INTERIOR_MARGIN` where an interior
        extreme was found).
    nominal : float
        The value at the nominal parameters.
    method : str
        How: ``"exact (constant)"``, ``"corners (monotone: exact)"`` or
        ``"corners and samples, interior extreme widened by 5 %"``.
    """

    low: float
    high: float
    nominal: float
    method: str


def box_points(params: Mapping[str, Any], nsamples: int = BOX_SAMPLES,
               rng: Any = 0) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The corners and ``nsamples`` random points of the box of ``params``.

    Known parameters (numbers) keep their value; uncertain ones
    (:class:`~robustpi.UncertainReal`) span their range; ``rng`` (a seed or a
    ``numpy.random.Generator``) draws the points.

    Returns
    -------
    (corners, inside) : tuple of dict of str to ndarray
        Parameter values, one array per name.

    Examples
    --------
    >>> from robustpi import UncertainReal
    >>> corners, inside = box_points({"a": 2.0, "J": UncertainReal(1, range=(0.5, 1.5))}, 8)
    >>> corners["J"].tolist(), corners["a"].tolist(), inside["J"].shape
    ([0.5, 1.5], [2.0, 2.0], (8,))
    """
    unc = {k: v for k, v in params.items() if isinstance(v, UncertainReal)}
    grid = list(itertools.product((0, 1), repeat=len(unc)))
    corners: dict[str, np.ndarray] = {}
    inside: dict[str, np.ndarray] = {}
    rng = np.random.default_rng(rng)
    for i, (name, p) in enumerate(unc.items()):
        corners[name] = np.array([p.high if g[i] else p.low for g in grid], dtype=float)
        inside[name] = p.low + (p.high - p.low) * rng.uniform(size=nsamples)
    for name, v in params.items():
        if name not in unc:
            corners[name] = np.full(len(grid), float(v))
            inside[name] = np.full(nsamples if unc else 0, float(v))
    return corners, inside


def _evaluate(expr: Expression, values: dict[str, np.ndarray], size: int) -> np.ndarray:
    out = np.asarray(expr(**{k: v for k, v in values.items() if k in expr.names}), dtype=float)
    return np.broadcast_to(out, (size,))


def box_extremes(expr: Expression, params: Mapping[str, Any], *,
                 divide_by: Expression | None = None, absolute: bool = False) -> BoxRange:
    """The inf and sup of ``expr`` (or ``|expr/divide_by|``) over the parameter box.

    Parameters
    ----------
    expr : Expression
        An expression in the parameters only (no state, no t).
    params : mapping
        The spec's plant parameters: numbers or UncertainReal.
    divide_by : Expression, optional
        Evaluate ``expr/divide_by`` at the same points (the lumped rho/b).
    absolute : bool, default False
        Take the absolute value.

    Returns
    -------
    BoxRange

    Raises
    ------
    SpecError
        Naming the expression's key when a value is not finite, or the divisor
        is not positive, somewhere on the box.

    Examples
    --------
    >>> from robustpi import UncertainReal
    >>> from robustpi.design.expressions import compile_expression
    >>> p = {"K": UncertainReal(0.05, range=(0.045, 0.055)),
    ...      "J": UncertainReal(1e-3, range=(0.8e-3, 1.2e-3))}
    >>> b = compile_expression("K/J", set(p), "plant.b")
    >>> r = compile_expression("0.0141/J", set(p), "requirements.rbar")
    >>> box_extremes(b, p).low, round(box_extremes(r, p, divide_by=b).high, 4)
    (37.5, 0.3133)
    """
    corners, inside = box_points(params)
    n_c = len(next(iter(corners.values()))) if corners else 1
    n_i = len(next(iter(inside.values()))) if inside else 0
    nominal = {k: np.array([v.nominal() if isinstance(v, UncertainReal) else float(v)])
               for k, v in params.items()}
    vals = []
    for values, size in ((corners, n_c), (inside, n_i), (nominal, 1)):
        with np.errstate(all="ignore"):
            v = _evaluate(expr, values, size)
            if divide_by is not None:
                d = _evaluate(divide_by, values, size)
                if size and not np.all(d > 0):
                    raise SpecError(divide_by.key, f"{divide_by.text!r} must be positive on "
                                    "the whole parameter box")
                v = v / d
        if absolute:
            v = np.abs(v)
        if size and not np.all(np.isfinite(v)):
            raise SpecError(expr.key, f"{expr.text!r} is not finite somewhere on the "
                            "parameter box")
        vals.append(v)
    c, i, nom = vals
    low, high = float(np.min(c)), float(np.max(c))
    if not (set(expr.names) | set(divide_by.names if divide_by else ())) & {
            k for k, v in params.items() if isinstance(v, UncertainReal)}:
        return BoxRange(low, high, float(nom[0]), "exact (no uncertain parameter)")
    method = "corners (monotone in each parameter: exact)"
    if i.size and (np.min(i) < low or np.max(i) > high):
        widen = INTERIOR_MARGIN * max(abs(high), abs(low))
        if np.max(i) > high:
            high = float(np.max(i)) + widen
        if np.min(i) < low:
            low = float(np.min(i)) - widen
        method = (f"corners and {i.size} samples; an interior extreme, widened by "
                  f"{100 * INTERIOR_MARGIN:g} %")
    return BoxRange(low, high, float(nom[0]), method)
