"""The controlled variables of the paper, defined once for every controller.

Every controller in :mod:`robustpi.controllers` (the robust PI family and
the baselines it is compared with) acts on one scalar s computed from its
inputs, and may add a known feedforward to u:

* :func:`output_error`: plant (1), s = y (regulation) or s = y - r with dr
  fed forward (tracking, NOTES.md item 5);
* :func:`sliding_variable`: plant (21), s = sigma = lam*e1 + e2 of (24), with
  e = (x1 - r, x2 - dr) and ddr fed forward when tracking;
* :func:`cascade_variable`: plant (30), s = sigma = x4 + lam1*x1 + lam2*x2 +
  lam3*x3 (Sec. 3.2), optionally with the known K_lam*x = lam1*x2 +
  lam2*x3 + lam3*x4 cancelled in u (NOTES.md item 6).

Each returns a :class:`Surface`: the block's input names, s(signals, p), the
feedforward and the params the surface needs (``lam`` or ``lam1..lam3``,
namespaced by the block like its gains).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._validation import check_shape, positive, real_array

__all__ = [
    "Surface",
    "output_error",
    "sliding_variable",
    "cascade_variable",
    "tracking_errors",
    "state_norm",
    "CASCADE_STATES",
]

SignalFn = Callable[[Mapping[str, Any], Mapping[str, Any]], Any]
"""f(signals, p): block inputs by name (scalars or (N,) arrays), block params."""

CASCADE_STATES = ("x1", "x2", "x3", "x4")


@dataclass(frozen=True)
class Surface:
    """A controlled variable: inputs, s(signals, p), feedforward, params."""

    inputs: tuple[str, ...]
    value: SignalFn
    feedforward: SignalFn | None = None
    params: dict[str, float] = field(default_factory=dict)


def output_error(reference: bool = False) -> Surface:
    """s = y, or s = y - r with dr fed forward (plant (1), controller (13))."""
    if reference:
        return Surface(
            ("y", "r", "dr"), lambda sig, p: sig["y"] - sig["r"], lambda sig, p: sig["dr"]
        )
    return Surface(("y",), lambda sig, p: sig["y"])


def tracking_errors(sig: Mapping[str, Any], reference: bool) -> tuple[Any, Any]:
    """(e1, e2) = (x1 - r, x2 - dr) when tracking, else (x1, x2)."""
    if reference:
        return sig["x1"] - sig["r"], sig["x2"] - sig["dr"]
    return sig["x1"], sig["x2"]


def sliding_variable(lam: float, reference: bool = False) -> Surface:
    """sigma = lam*e1 + e2 of (24), param ``lam`` > 0; ddr fed forward when tracking."""
    lam = positive("lam", lam)

    def value(sig, p):
        e1, e2 = tracking_errors(sig, reference)
        return p["lam"] * e1 + e2

    if reference:
        return Surface(("x1", "x2", "r", "dr", "ddr"), value, lambda sig, p: sig["ddr"],
                       {"lam": lam})
    return Surface(("x1", "x2"), value, None, {"lam": lam})


def cascade_variable(lams: Any, cancel: bool = True) -> Surface:
    """sigma = x4 + lam1*x1 + lam2*x2 + lam3*x3 (Sec. 3.2), params ``lam1..lam3`` > 0.

    With ``cancel=True`` the feedforward is -K_lam*x, K_lam*x = lam1*x2 +
    lam2*x3 + lam3*x4, which (32) needs to reduce to (31) (NOTES.md item 6).
    lam_i > 0 is necessary for A_lam of (34) to be Hurwitz.
    """
    lam = check_shape("lams", real_array("lams", lams), (3,))
    params = {f"lam{i}": positive(f"lam{i}", v) for i, v in enumerate(lam, 1)}

    def value(sig, p):
        return sig["x4"] + p["lam1"] * sig["x1"] + p["lam2"] * sig["x2"] + p["lam3"] * sig["x3"]

    def minus_k_lam_x(sig, p):
        return -(p["lam1"] * sig["x2"] + p["lam2"] * sig["x3"] + p["lam3"] * sig["x4"])

    return Surface(CASCADE_STATES, value, minus_k_lam_x if cancel else None, params)


def state_norm(sig: Mapping[str, Any], names: tuple[str, ...]) -> Any:
    """Euclidean norm of the named inputs, broadcasting over samples."""
    return np.sqrt(sum(np.asarray(sig[n]) ** 2 for n in names))
