"""The fourth-order cascade (30) of Sec. 3.2, a case of the chain (:mod:`robustpi.plants.chain`).

dx1 = x2,  dx2 = x3 + f(x) + d1(t),  dx3 = x4,  dx4 = u + d2(t),
with |f(x)| <= kappa*||x|| and |d_i(t)| <= d_i_bar.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import control as ct
import numpy as np

from .._validation import mapping
from ..uncertainty import UncertainReal
from ._chain import chain_block
from .input_gain import StateGain

__all__ = [
    "cascade4",
    "default_f",
    "default_d1",
    "default_d2",
    "CASCADE4_PARAMS",
    "CASCADE4_F_WEIGHTS",
]

StateFn = Callable[[np.ndarray, Mapping[str, Any]], Any]
TimeFn = Callable[[float, Mapping[str, Any]], Any]

CASCADE4_F_WEIGHTS = (0.6, 0.8)
"""Weights (w1, w3) of the default f; w1^2 + w3^2 = 1."""

CASCADE4_PARAMS: dict[str, dict[str, float]] = {
    "f": {"kappa": 0.02},
    "d1": {"d1_amp": 0.02, "d1_omega": 0.5},
    "d2": {"d2_amp": 0.5, "d2_omega": 0.3},
}
"""Parameters of the default f, d1 and d2, by function."""


def default_f(x: np.ndarray, p: Mapping[str, Any]) -> Any:
    """The default mismatched term of (30): f(x) = kappa*(0.6*sin(x1) + 0.8*sin(x3)).

    It meets the growth bound |f| <= kappa*||x|| of (30) with the param ``kappa``.

    Parameters
    ----------
    x : ndarray, shape (4,) or (4, N)
        The plant's state (x1, x2, x3, x4), samples on the trailing axis.
    p : mapping
        The block's params without namespace; uses ``p["kappa"]`` (a float
        or an (N,) array).

    Returns
    -------
    float or ndarray, shape (N,)
        f(x), one value per sample.

    Raises
    ------
    KeyError
        If ``p`` has no ``"kappa"``.

    Notes
    -----
    |f| <= kappa*(0.6|x1| + 0.8|x3|) <= kappa*||(x1, x3)|| <= kappa*||x||
    (|sin s| <= |s| and Cauchy-Schwarz with 0.6^2 + 0.8^2 = 1), so it meets
    the growth bound of (30) of [1]_. Near the origin
    f ~ kappa*(0.6 x1 + 0.8 x3), which pushes x2 away from the origin
    (destabilising through x1).

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> float(rp.plants.default_f(np.array([np.pi / 2, 0.0, 0.0, 0.0]), {"kappa": 0.02}))
    0.012
    """
    w1, w3 = CASCADE4_F_WEIGHTS
    return p["kappa"] * (w1 * np.sin(x[0]) + w3 * np.sin(x[2]))


def default_d1(t: float, p: Mapping[str, Any]) -> Any:
    """The default matched-to-x2 disturbance of (30): d1(t) = d1_amp*sin(d1_omega*t).

    |d1| <= d1_amp.

    Parameters
    ----------
    t : float
        Time.
    p : mapping
        The block's params without namespace; uses ``p["d1_amp"]`` and
        ``p["d1_omega"]`` (floats or (N,) arrays).

    Returns
    -------
    float or ndarray, shape (N,)
        d1(t), one value per sample.

    Raises
    ------
    KeyError
        If ``p`` lacks one of the two params.

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> float(rp.plants.default_d1(np.pi, {"d1_amp": 0.02, "d1_omega": 0.5}))
    0.02
    """
    return p["d1_amp"] * np.sin(p["d1_omega"] * t)


def default_d2(t: float, p: Mapping[str, Any]) -> Any:
    """The default input-channel disturbance of (30): d2(t) = d2_amp*(0.6 + 0.4*cos(d2_omega*t)).

    |d2| <= d2_amp (a biased load).

    Parameters
    ----------
    t : float
        Time.
    p : mapping
        The block's params without namespace; uses ``p["d2_amp"]`` and
        ``p["d2_omega"]`` (floats or (N,) arrays).

    Returns
    -------
    float or ndarray, shape (N,)
        d2(t), one value per sample.

    Raises
    ------
    KeyError
        If ``p`` lacks one of the two params.

    Examples
    --------
    >>> import robustpi as rp
    >>> float(rp.plants.default_d2(0.0, {"d2_amp": 0.5, "d2_omega": 0.3}))
    0.5
    """
    return p["d2_amp"] * (0.6 + 0.4 * np.cos(p["d2_omega"] * t))


def cascade4(
    f: StateFn | None = None,
    d1: TimeFn | None = None,
    d2: TimeFn | None = None,
    *,
    b: float | UncertainReal | StateGain | None = None,
    params: Mapping[str, Any] | None = None,
    name: str = "plant",
) -> ct.NonlinearIOSystem:
    """The uncertain fourth-order cascade (30).

    The chain of order 4 (:func:`robustpi.plants.chain`) with f_2 = f, d_2 = d1,
    d_4 = d2 (b = 1 in the paper).

    Parameters
    ----------
    f : callable ``f(x, p)``, optional
        The unknown nonlinearity; ``x`` has shape (4,) or (4, N) (rows x1..x4)
        and ``p`` holds the block's params without namespace. It must
        broadcast over the sample axis. Default :func:`default_f`,
        kappa*(0.6 sin x1 + 0.8 sin x3), with ``p["kappa"]``.
    d1, d2 : callable ``d(t, p)``, optional
        Bounded perturbations. Defaults :func:`default_d1`
        (d1_amp*sin(d1_omega t)) and :func:`default_d2`
        (d2_amp*(0.6 + 0.4 cos(d2_omega t))).
    b : float, UncertainReal or StateGain, optional
        Input gain of the last integrator. None (default) is the paper's
        b = 1, not stored; otherwise as for :func:`robustpi.plants.chain`
        (param ``"<name>.b"``, domain "positive").
    params : mapping, optional
        Parameters of f, d1, d2; merged over :data:`CASCADE4_PARAMS` of the
        default functions in use. A value may be an
        :class:`~robustpi.uncertainty.UncertainReal` (then ``params`` holds
        its nominal value and ``sys.uncertainty`` the set), e.g.
        ``{"kappa": UncertainReal(0.02, range=(0, 0.02))}``.
    name : str, default "plant"
        Block name and params namespace.

    Returns
    -------
    control.NonlinearIOSystem
        Input ``u``; outputs and states ``x1``, ``x2``, ``x3``, ``x4``;
        attribute ``uncertainty`` and ``info.input_gain``.

    Raises
    ------
    ValueError
        If f, d1 or d2 is not callable, ``params`` is not a mapping with string
        keys, or b has a non-positive lower bound.

    Notes
    -----
    The plant of Sec. 3.2 of [1]_::

        dx1 = x2,  dx2 = x3 + f(x) + d1(t),  dx3 = x4,  dx4 = b*u + d2(t),

    with |f(x)| <= kappa*||x|| and |d_i(t)| <= d_i_bar.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> import robustpi as rp
    >>> plant = rp.plants.cascade4()
    >>> plant.input_labels, plant.output_labels
    (['u'], ['x1', 'x2', 'x3', 'x4'])
    >>> sorted(plant.params)[:2]
    ['plant.d1_amp', 'plant.d1_omega']
    """
    values: dict[str, Any] = {}
    for key, fn in (("f", f), ("d1", d1), ("d2", d2)):
        if fn is None:
            values.update(CASCADE4_PARAMS[key])
        elif not callable(fn):
            raise ValueError(f"parameter '{key}' must be callable, got {fn!r}")
    values.update(mapping("params", params))
    f = f or default_f
    d1 = d1 or default_d1
    d2 = d2 or default_d2
    return chain_block(
        4, f={2: f}, d={2: d1, 4: d2}, gain=b, values=values, name=name
    )
