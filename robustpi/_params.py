"""Namespacing of block parameters.

``control.interconnect`` merges the ``params`` of every block into one flat
dict, so two blocks that both used the key ``"kp"`` would silently share one
value. Every robustpi block therefore stores its parameters under
``"<block name>.<key>"`` (for example ``"ctrl.kp"`` or ``"plant.inv_J"``), and
reads them back through :func:`local` inside its update and output functions.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

__all__ = ["BoundParams", "floats", "local", "namespaced", "stack"]


def namespaced(name: str, values: Mapping[str, Any]) -> dict[str, Any]:
    """Return ``values`` with every key prefixed by ``name + "."``.

    Raises
    ------
    ValueError
        If ``name`` is not a non-empty string (it is the block's namespace).
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"parameter 'name' must be a non-empty string, got {name!r}")
    return {f"{name}.{key}": value for key, value in values.items()}


class BoundParams(dict):
    """A params dict that the simulation engine does not change during a run.

    :func:`local` caches each block's un-namespaced view of it, so the block
    functions do not rebuild a dict at every right-hand-side call.
    """

    __slots__ = ("views", "last")

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.views: dict[tuple[str, tuple[str, ...]], dict[str, Any]] = {}
        self.last: dict[str, tuple[Any, dict[str, Any]]] = {}
        """Per block name, the keys object of its latest call and its view (held, so the
        identity test below never meets a reused id)."""


def local(params: Mapping[str, Any], name: str, keys: Iterable[str]) -> dict[str, Any]:
    """Read the block's own ``keys`` from a (merged) params dict, unprefixed."""
    if type(params) is BoundParams:
        hit = params.last.get(name)
        if hit is not None and hit[0] is keys:  # a block passes the same keys tuple every call
            return hit[1]
        key = (name, keys if isinstance(keys, tuple) else tuple(keys))
        view = params.views.get(key)
        if view is None:
            prefix = name + "."
            view = params.views[key] = {k: params[prefix + k] for k in key[1]}
        if type(keys) is tuple:  # immutable: its identity stands for its contents
            params.last[name] = (keys, view)
        return view
    prefix = name + "."
    return {key: params[prefix + key] for key in keys}


def stack(*components: Any) -> np.ndarray:
    """Stack scalar or (N,) components into an (n,) or (n, N) array.

    Components broadcast against one another, so a block may return a
    constant component beside a sampled one.
    """
    try:  # the common case: equal shapes (scalars, or (N,) arrays alike)
        return np.array(components, dtype=float)
    except ValueError:  # inhomogeneous: a constant component beside a sampled one
        return np.stack(np.broadcast_arrays(*[np.asarray(c, dtype=float) for c in components]))
    except TypeError:  # traced values (robustpi.ensemble._trace) refuse float(): keep them
        if any(getattr(c, "_robustpi_traced", False) for c in components):
            return np.stack(np.broadcast_arrays(*components))
        raise


def floats(value: Any) -> Any:
    """``np.asarray(value, dtype=float)``; a traced value (robustpi.ensemble._trace) as it is."""
    if type(value) is not np.ndarray and getattr(value, "_robustpi_traced", False):
        return value
    return np.asarray(value, dtype=float)
