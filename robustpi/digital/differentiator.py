"""Levant's robust exact differentiator (first order), continuous and discrete.

After Levant [1]_, [2]_. For a measured signal f whose derivative has Lipschitz
constant ``lip`` (|f''| <= lip)::

    dz0/dt = -lam1*lip^(1/2)*|z0 - f|^(1/2)*sign(z0 - f) + z1
    dz1/dt = -lam0*lip*sign(z0 - f)

z0 -> f and z1 -> df/dt in finite time, exactly without noise; with noise
of amplitude eps the errors are O(eps) and O(lip^(1/2)*eps^(1/2)) ([2]_,
Theorem 5). The standard gains are lam1 = 1.5, lam0 = 1.1 ([2]_, Sec. 6;
the error e0 = z0 - f then obeys the super-twisting algorithm with
k1 = lam1*lip^(1/2), k2 = lam0*lip and C = lip, see
:func:`robustpi.tuning.check_super_twisting` for the conservative
sufficient condition of [1]_). So the sliding variable
sigma = lam*e1 + e2 can be formed from a measured position x1 alone: feed
the differentiator's derivative estimate to the controller's ``x2`` input.

Discrete forms at sample period Ts, both reading f_k and returning the
updated estimates (direct feedthrough, no extra delay):

* ``"explicit"``: forward Euler of the equations above with e = z0_k - f_k
  ([2]_: the accuracies become O(lip*Ts^2) and O(lip*Ts));
* ``"implicit"``: backward Euler in w = z0_{k+1} - f_k (in the sense of
  [3]_; for differentiators see [4]_):
  with a = z0_k - f_k + Ts*z1_k the step solves
  w + Ts*k1*|w|^(1/2)*sign(w) + Ts^2*k2*Sign(w) = a in closed form: w = 0
  and Sign(w) = a/(Ts^2*k2) if |a| <= Ts^2*k2, else |w| = y^2 with
  y = (-Ts*k1 + sqrt(Ts^2*k1^2 + 4*(|a| - Ts^2*k2)))/2; then
  z1_{k+1} = z1_k - Ts*k2*Sign(w), z0_{k+1} = f_k + w. Its estimate does not
  chatter at the sampling rate.

References
----------
.. [1] A. Levant, "Robust exact differentiation via sliding mode technique",
       *Automatica* 34(3), 379-384, 1998.
.. [2] A. Levant, "Higher-order sliding modes, differentiation and output-feedback
       control", *Int. J. Control* 76(9-10), 924-941, 2003.
.. [3] V. Acary and B. Brogliato, "Implicit Euler numerical scheme and chattering-free
       implementation of sliding mode systems", *Systems & Control Letters* 59(5),
       284-293, 2010, doi:10.1016/j.sysconle.2010.03.002.
.. [4] Carvajal-Rubio et al., "On the discretization of a class of homogeneous
       differentiators", 2019.
"""

from __future__ import annotations

from typing import Any

import control as ct
import numpy as np

from .._params import local, stack
from .._validation import declare_domains, positive
from ..blockinfo import declare, info
from ._structure import Discretization
from .sensing import Measurement

__all__ = ["LEVANT_2003", "levant_differentiator", "discrete_differentiator",
           "differentiator_step"]

LEVANT_2003 = (1.5, 1.1)
"""(lam1, lam0) of the first-order differentiator (Levant 2003)."""

_KEYS = ("lip", "lam1", "lam0")


def levant_differentiator(
    lipschitz: float,
    *,
    signal: str = "y",
    outputs: tuple[str, str] | None = None,
    lambdas: tuple[float, float] = LEVANT_2003,
    name: str = "diff",
) -> ct.NonlinearIOSystem:
    """Continuous-time first-order robust exact differentiator (module docstring).

    Parameters
    ----------
    lipschitz : float
        Lipschitz constant of df/dt (a bound on |f''|), > 0; param
        ``"<name>.lip"``.
    signal : str, default "y"
        The input name.
    outputs : (str, str), optional
        Names of the estimates of f and df/dt; default
        ``(signal + "_hat", "d" + signal + "_hat")``.
    lambdas : (float, float), default LEVANT_2003
        (lam1, lam0), both > 0; params ``"<name>.lam1"``, ``"<name>.lam0"``.
    name : str, default "diff"
        Block name and params namespace.

    Returns
    -------
    control.NonlinearIOSystem
        Input ``signal``; outputs the two estimates; states ``z0``, ``z1``;
        ``sys.info.kind == "levant_differentiator"``, ``sys.info.discontinuous`` True.
        :func:`robustpi.digital.discretize` gives its discrete forms.

    Raises
    ------
    ValueError
        If ``lipschitz`` or a lambda is not positive and finite.

    Notes
    -----
    The differentiator of [1]_, [2]_ for a signal f with |f''| <= lip::

        dz0/dt = -lam1*lip^(1/2)*|z0 - f|^(1/2)*sign(z0 - f) + z1
        dz1/dt = -lam0*lip*sign(z0 - f)

    z0 -> f and z1 -> df/dt in finite time; :data:`LEVANT_2003` are the
    standard gains of [2]_, Sec. 6.

    References
    ----------
    .. [1] A. Levant, "Robust exact differentiation via sliding mode technique",
           *Automatica* 34(3), 379-384, 1998.
    .. [2] A. Levant, "Higher-order sliding modes, differentiation and output-feedback
           control", *Int. J. Control* 76(9-10), 924-941, 2003.

    Examples
    --------
    >>> d = levant_differentiator(10.0, signal="x1")
    >>> d.input_labels, d.output_labels, d.params["diff.lip"]
    (['x1'], ['x1_hat', 'dx1_hat'], 10.0)
    """
    lip = positive("lipschitz", lipschitz)
    if np.ndim(lambdas) != 1 or len(lambdas) != 2:
        raise ValueError(f"parameter 'lambdas' must be (lam1, lam0), got {lambdas!r}")
    lam1, lam0 = (positive(f"lambdas[{i}]", v) for i, v in enumerate(lambdas))
    if not isinstance(signal, str) or not signal:
        raise ValueError(f"parameter 'signal' must be a non-empty string, got {signal!r}")
    names = list(outputs) if outputs is not None else [f"{signal}_hat", f"d{signal}_hat"]
    if len(names) != 2:
        raise ValueError(f"parameter 'outputs' must be two names, got {outputs!r}")
    values = {"lip": lip, "lam1": lam1, "lam0": lam0}

    def updfcn(t, x, u, params):
        p = local(params, name, _KEYS)
        e = x[0] - u[0]
        k1 = p["lam1"] * np.sqrt(p["lip"])
        return stack(-k1 * np.sqrt(np.abs(e)) * np.sign(e) + x[1],
                     -p["lam0"] * p["lip"] * np.sign(e))

    def outfcn(t, x, u, params):
        return stack(x[0], x[1])

    sys = ct.NonlinearIOSystem(
        updfcn, outfcn, inputs=[signal], outputs=names, states=["z0", "z1"],
        params={f"{name}.{k}": v for k, v in values.items()}, name=name,
    )
    declare(sys, kind="levant_differentiator", discontinuous=True)
    declare_domains(sys, {f"{name}.{k}": "positive" for k in _KEYS})
    return sys


def differentiator_step(method: str, Ts: float, z0: Any, z1: Any, f: Any,
                        p: dict[str, Any]) -> tuple[Any, Any]:
    """One discrete step (z0_{k+1}, z1_{k+1}) from (z0_k, z1_k) and f_k (module docstring).

    The update function of the discrete differentiator block: a pure function
    that broadcasts over a trailing sample axis and does not check its arguments.

    Parameters
    ----------
    method : {"explicit", "implicit"}
        Forward Euler (``"explicit"``) or backward Euler in w = z0_{k+1} - f_k
        solved in closed form (any other value is taken as ``"implicit"``).
    Ts : float
        Sample period [s], > 0.
    z0, z1, f : array_like
        Estimates of f and df/dt and the measurement f_k at sample k (scalars
        or (N,) arrays).
    p : dict
        ``lip`` (the Lipschitz constant of df/dt, |f''| <= lip), ``lam1`` and
        ``lam0`` (the gains, :data:`LEVANT_2003` by default), scalars or (N,)
        arrays.

    Returns
    -------
    (ndarray, ndarray)
        The updated estimates z0_{k+1} of f and z1_{k+1} of df/dt.

    Raises
    ------
    KeyError
        When ``p`` lacks ``lip``, ``lam1`` or ``lam0``.
    ZeroDivisionError
        ``method="implicit"`` with plain float arguments and ``Ts*Ts*lam0*lip``
        equal to 0 (numpy arrays give inf or nan with a RuntimeWarning instead).

    Notes
    -----
    The block made by :func:`~robustpi.digital.discretize` validates ``Ts`` and
    the declared domains of ``lip``, ``lam1``, ``lam0``. The explicit step is
    the forward Euler step of the differentiator of [1]_, [2]_; the implicit
    one is the backward Euler step in the sense of [3]_, solved in closed form
    (module docstring).

    References
    ----------
    .. [1] A. Levant, "Robust exact differentiation via sliding mode technique",
           *Automatica* 34(3), 379-384, 1998.
    .. [2] A. Levant, "Higher-order sliding modes, differentiation and output-feedback
           control", *Int. J. Control* 76(9-10), 924-941, 2003.
    .. [3] V. Acary and B. Brogliato, "Implicit Euler numerical scheme and chattering-free
           implementation of sliding mode systems", *Systems & Control Letters* 59(5),
           284-293, 2010, doi:10.1016/j.sysconle.2010.03.002.

    Examples
    --------
    >>> import numpy as np
    >>> from robustpi.digital import differentiator_step
    >>> p = {"lip": 1.0, "lam1": 1.5, "lam0": 1.1}
    >>> z0, z1 = differentiator_step("explicit", 0.01, np.zeros(2), np.ones(2),
    ...                              np.array([0.0, 0.01]), p)
    >>> z0.shape, z1.shape
    ((2,), (2,))
    >>> z0, z1 = differentiator_step("implicit", 0.01, 0.0, 1.0, 0.01, {"lip": 1.0,
    ...                              "lam1": 1.5, "lam0": 1.1})
    >>> float(z0), float(z1)
    (0.01, 1.0)
    """
    k1 = p["lam1"] * np.sqrt(p["lip"])
    k2 = p["lam0"] * p["lip"]
    if method == "explicit":
        e = z0 - f
        return (z0 + Ts * (-k1 * np.sqrt(np.abs(e)) * np.sign(e) + z1),
                z1 - Ts * k2 * np.sign(e))
    a = z0 - f + Ts * z1
    band = Ts * Ts * k2
    inside = np.abs(a) <= band
    y = 0.5 * (-Ts * k1 + np.sqrt(Ts * Ts * k1 * k1 + 4.0 * np.maximum(np.abs(a) - band, 0.0)))
    w = np.where(inside, 0.0, np.sign(a) * y * y)
    sel = np.where(inside, a / band, np.sign(a))
    return f + w, z1 - Ts * k2 * sel


def discrete_differentiator(diff: ct.NonlinearIOSystem, Ts: float,
                            method: str = "implicit") -> ct.NonlinearIOSystem:
    """The discrete form of a :func:`levant_differentiator` block (use ``discretize``).

    Parameters
    ----------
    diff : control.NonlinearIOSystem
        A continuous differentiator block.
    Ts : float
        Sample period, > 0.
    method : {"explicit", "implicit"}
        Forward or backward Euler (module docstring).

    Returns
    -------
    control.NonlinearIOSystem
        ``dt = Ts``, the names and params of ``diff``; its outputs are the
        updated estimates (z0_{k+1}, z1_{k+1}), computed from f_k.

    Examples
    --------
    >>> import control as ct, numpy as np
    >>> from robustpi.digital import discretize
    >>> d = discretize(levant_differentiator(1.0), 0.01, "implicit")
    >>> t = np.arange(2001) * 0.01
    >>> r = ct.input_output_response(d, t, np.sin(t))
    >>> bool(abs(r.outputs[1, -1] - np.cos(t[-1])) < 0.01)
    True
    """
    Ts = positive("Ts", Ts)
    name = diff.name

    def nxt(t, x, u, params):
        p = local(params, name, _KEYS)
        return differentiator_step(method, Ts, x[0], x[1], u[0], p)

    def updfcn(t, x, u, params):
        return stack(*nxt(t, x, u, params))

    def outfcn(t, x, u, params):
        return stack(*nxt(t, x, u, params))

    sys = ct.NonlinearIOSystem(
        updfcn, outfcn, inputs=list(diff.input_labels), outputs=list(diff.output_labels),
        states=list(diff.state_labels), params=dict(diff.params), name=name, dt=Ts,
    )
    declare(sys, kind=info(diff).kind, discontinuous=True,
            param_domains=dict(info(diff).param_domains))
    sys.discretization = Discretization(method, Ts, 1.0, 1, False, None, Measurement(), diff)
    return sys
