"""``robustpi.ensemble.simulate``: the front door with the ensemble's historic argument order."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .engine import StackedSystem
from .response import EnsembleResponse

__all__ = ["simulate"]


def simulate(
    sys: Any,
    timepts: Any,
    samples: Mapping[str, Any] | None = None,
    *,
    initial_state: Any = 0.0,
    inputs: Any = 0.0,
    **options: Any,
) -> EnsembleResponse:
    """:func:`robustpi.simulate` with ``samples`` third; always an :class:`EnsembleResponse`.

    ``simulate(sys, t, samples, initial_state=x0, **options)`` is
    ``robustpi.simulate(sys, t, inputs, x0, samples=samples, **options)``,
    returned as an ensemble even for one sample (N = 1), so code that
    indexes samples works for any N. Every option of :func:`robustpi.simulate`
    applies.

    Parameters
    ----------
    sys : python-control I/O system or StackedSystem
        The system.
    timepts : array_like
        Output times.
    samples : mapping of str to array (N,), optional
        Sampled parameter values.
    initial_state, inputs : array_like
        As in :func:`robustpi.simulate`.
    **options
        Any keyword of :func:`robustpi.simulate`.

    Returns
    -------
    EnsembleResponse

    Raises
    ------
    ValueError, robustpi.ensemble.EnsembleSimulationError
        As :func:`robustpi.simulate`.

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> plant = rp.plants.first_order(lambda y, t, p: -p["a"] * y, params={"a": 1.0})
    >>> ens = rp.ensemble.simulate(plant, np.linspace(0, 1, 5), {"plant.a": [1.0, 2.0]},
    ...                            initial_state=[1.0])
    >>> ens.outputs.shape
    (1, 2, 5)
    """
    from ..simulation import simulate as front_door

    eng = sys if isinstance(sys, StackedSystem) else StackedSystem(sys)
    x0 = initial_state
    if samples is None and np.ndim(x0) < 2:
        arr = np.asarray(x0)
        if arr.ndim == 0 and arr.dtype.kind in "iuf":
            x0 = np.full((eng.nstates, 1), float(arr))
        elif arr.ndim == 1 and arr.dtype.kind in "iuf" and arr.size == eng.nstates:
            x0 = arr.astype(float)[:, None]
    return front_door(eng, timepts, inputs, x0, samples=samples, **options)
