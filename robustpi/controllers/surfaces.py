"""The controlled variables of the paper, defined once for every controller.

Every controller in :mod:`robustpi.controllers` (the robust PI family and
the baselines it is compared with) acts on one scalar s computed from its
inputs, and may add a known feedforward to u:

* :func:`output_error`: plant (1), s = y (regulation) or s = y - r with dr
  fed forward (tracking, paper note 5);
* :func:`sliding_variable`: plant (21), s = sigma = lam*e1 + e2 of (24), with
  e = (x1 - r, x2 - dr) and ddr fed forward when tracking;
* :func:`cascade_variable`: plant (30), s = sigma = x4 + lam1*x1 + lam2*x2 +
  lam3*x3 (Sec. 3.2), optionally with the known K_lam*x = lam1*x2 +
  lam2*x3 + lam3*x4 cancelled in u (paper note 6);
* :func:`chain_variable`: the chain of any order n >= 2
  (:func:`robustpi.plants.chain`), sigma = e_n + lam.(e_1, ..., e_(n-1)), of
  which the two above are the cases n = 2 and n = 4.

Each returns a :class:`Surface`: the block's input names, s(signals, p), the
feedforward and the params the surface needs (``lam`` or ``lam1..lam3``,
namespaced by the block like its gains).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._validation import check_shape, flag, positive, real_array, slopes

__all__ = [
    "Surface",
    "output_error",
    "sliding_variable",
    "cascade_variable",
    "chain_variable",
    "chain_states",
    "reference_names",
    "tracking_errors",
    "state_norm",
    "CASCADE_STATES",
]

SignalFn = Callable[[Mapping[str, Any], Mapping[str, Any]], Any]
"""f(signals, p): block inputs by name (scalars or (N,) arrays), block params."""

#: State (and controller input) names of the fourth-order cascade (30), Sec. 3.2:
#: ``("x1", "x2", "x3", "x4")``, i.e. ``chain_states(4)``.
CASCADE_STATES = ("x1", "x2", "x3", "x4")


@dataclass(frozen=True)
class Surface:
    """A controlled variable: inputs, s(signals, p), feedforward, params.

    The scalar s that a controller of :mod:`robustpi.controllers` acts on
    (Notes); usually built by the functions of this module.

    Parameters
    ----------
    inputs : tuple of str
        Names of the controller block's inputs, in order (e.g. ``("y",)`` or
        ``("x1", "x2", "r", "dr", "ddr")``).
    value : callable ``value(signals, p)``
        The controlled variable s. ``signals`` maps each input name to a scalar
        or an (N,) array, ``p`` holds the block's params without namespace;
        it must broadcast over the sample axis.
    feedforward : callable ``feedforward(signals, p)`` or None, default None
        Known term added to the control u (a reference derivative, -K_lam e of
        paper note 6); None adds nothing.
    params : dict of str to float, default {}
        Params the surface needs (``lam`` or ``lam1..lam{n-1}``), unprefixed;
        the controller block stores them as ``"<name>.<key>"``.

    Raises
    ------
    TypeError
        If ``inputs`` or ``value`` is missing or an unknown field is given (the
        dataclass constructor checks nothing else: the factories above
        validate their arguments).
    dataclasses.FrozenInstanceError
        On assignment to a field of an existing Surface (it is frozen).

    Notes
    -----
    The variables are y or y - r for plant (1) of [1]_ (:func:`output_error`),
    sigma of (24) for plant (21) (:func:`sliding_variable`), sigma of Sec. 3.2
    for plant (30) (:func:`cascade_variable`) or of any chain
    (:func:`chain_variable`).

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> from robustpi.controllers.surfaces import Surface
    >>> s = Surface(("y", "r"), lambda sig, p: sig["y"] - sig["r"])
    >>> s.inputs, s.value({"y": 1.5, "r": 1.0}, s.params), s.feedforward
    (('y', 'r'), 0.5, None)
    """

    inputs: tuple[str, ...]
    value: SignalFn
    feedforward: SignalFn | None = None
    params: dict[str, float] = field(default_factory=dict)


def output_error(reference: bool = False) -> Surface:
    """s = y, or s = y - r with dr fed forward (plant (1), controller (13)).

    Parameters
    ----------
    reference : bool, default False
        Track a reference: inputs ``y``, ``r``, ``dr`` instead of ``y`` alone.

    Returns
    -------
    Surface
        Inputs ``("y",)`` or ``("y", "r", "dr")``, s, feedforward None or dr,
        no params.

    Raises
    ------
    ValueError
        If ``reference`` is not True or False (None, a string or a number is
        refused, not tested for truth).
    KeyError
        Not when building: the returned ``value`` and ``feedforward`` raise it
        when called with signals lacking ``y`` (or ``r``, ``dr``).

    Notes
    -----
    Regulation uses s = y directly. Tracking a reference r(t) uses
    s = y - r and feeds dr forward, so that ds/dt = u_PI + rho obeys (1) of
    [1]_ again (paper note 5).

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> from robustpi.controllers.surfaces import output_error
    >>> s = output_error(reference=True)
    >>> sig = {"y": 1.25, "r": 1.0, "dr": 0.5}
    >>> s.inputs, s.value(sig, s.params), s.feedforward(sig, s.params)
    (('y', 'r', 'dr'), 0.25, 0.5)
    """
    if flag("reference", reference):
        return Surface(
            ("y", "r", "dr"), lambda sig, p: sig["y"] - sig["r"], lambda sig, p: sig["dr"]
        )
    return Surface(("y",), lambda sig, p: sig["y"])


def tracking_errors(sig: Mapping[str, Any], reference: bool) -> tuple[Any, Any]:
    """(e1, e2) = (x1 - r, x2 - dr) when tracking, else (x1, x2).

    The errors of plant (21) from which sigma = lam*e1 + e2 of (24) and the
    rho_l of (23) are computed.

    Parameters
    ----------
    sig : mapping of str to float or array
        Block inputs by name: ``x1``, ``x2`` (and ``r``, ``dr`` when tracking),
        scalars or (N,) arrays.
    reference : bool
        Whether the block tracks a reference r(t).

    Returns
    -------
    (e1, e2) : tuple
        The position and velocity errors, of the inputs' shape.

    Raises
    ------
    KeyError
        If ``sig`` lacks ``x1`` or ``x2`` (or ``r``, ``dr`` when tracking).

    Examples
    --------
    >>> from robustpi.controllers.surfaces import tracking_errors
    >>> tracking_errors({"x1": 1.0, "x2": 2.0, "r": 0.5, "dr": 1.5}, True)
    (0.5, 0.5)
    >>> tracking_errors({"x1": 1.0, "x2": 2.0}, False)
    (1.0, 2.0)
    """
    if reference:
        return sig["x1"] - sig["r"], sig["x2"] - sig["dr"]
    return sig["x1"], sig["x2"]


def reference_names(n: int) -> tuple[str, ...]:
    """Names of r and its first ``n`` derivatives: ``r``, ``dr``, ``ddr``, ``d3r``, ...

    :func:`robustpi.reference.reference` outputs the first three.

    Parameters
    ----------
    n : int
        Highest derivative order; ``n + 1`` names are returned (none when
        ``n < 0``). The chain controller of order n tracks with
        ``reference_names(n)`` and feeds the last one, r^(n), forward.

    Returns
    -------
    tuple of str
        ``("r", "dr", "ddr", "d3r", ..., "d{n}r")``, truncated to ``n + 1``.

    Raises
    ------
    ValueError
        If ``n`` is a string that :class:`int` cannot parse.
    TypeError
        If ``n`` is not a number or a string (e.g. None).

    Examples
    --------
    >>> from robustpi.controllers.surfaces import reference_names
    >>> reference_names(3)
    ('r', 'dr', 'ddr', 'd3r')
    """
    base = ("r", "dr", "ddr")
    return tuple(base[k] if k < 3 else f"d{k}r" for k in range(int(n) + 1))


def chain_states(n: int) -> tuple[str, ...]:
    """State (and input) names ``x1..xn`` of the chain of integrators of order n >= 2.

    The names of :func:`robustpi.plants.chain`'s states and of the chain
    controllers' inputs; :data:`CASCADE_STATES` is ``chain_states(4)``.

    Parameters
    ----------
    n : int
        Order of the chain. It is converted with :class:`int` and not
        range-checked here (n < 1 gives an empty tuple); the plant and
        controller factories check it.

    Returns
    -------
    tuple of str
        ``("x1", ..., "x{n}")``.

    Raises
    ------
    ValueError
        If ``n`` is a string that :class:`int` cannot parse.
    TypeError
        If ``n`` is not a number or a string (e.g. None).

    Examples
    --------
    >>> from robustpi.controllers.surfaces import chain_states
    >>> chain_states(3)
    ('x1', 'x2', 'x3')
    """
    return tuple(f"x{i}" for i in range(1, int(n) + 1))


def chain_variable(
    lams: Any,
    *,
    cancel: bool = True,
    reference: bool = False,
    keys: tuple[str, ...] | None = None,
) -> Surface:
    """sigma = e_n + lam_1 e_1 + ... + lam_(n-1) e_(n-1) of the chain of order n = len(lams) + 1.

    The sliding variable of Sec. 3.1 ((24), n = 2) and Sec. 3.2 (n = 4) for any
    n >= 2, regulating (e = x) or tracking r (r^(n) fed forward); ``cancel``
    chooses whether the feedforward cancels the known term K_lam e (Notes).

    Parameters
    ----------
    lams : array_like, shape (n - 1,)
        lam_i > 0 (necessary for A_lam of (34) to be Hurwitz; the full
        Routh-Hurwitz test is :func:`robustpi.hurwitz.is_hurwitz`, declared as a constraint
        by the controllers).
    cancel : bool, default True
        Feed -K_lam e forward.
    reference : bool, default False
        Add inputs r, dr, ... (:func:`reference_names`) and track r.
    keys : tuple of str, optional
        Param names of the lam_i; default ``lam1``, ..., ``lam{n-1}``.

    Returns
    -------
    Surface
        Inputs x1..xn (then the reference names), sigma, feedforward, params.

    Raises
    ------
    ValueError
        If lams is empty, not 1-d, not finite, or a lam_i is not > 0; or if
        ``cancel`` or ``reference`` is not True or False.

    Notes
    -----
    When tracking, e_i = x_i - r^(i-1). Along the chain
    x_i' = x_(i+1) + f_i + d_i (i < n), x_n' = b u + f_n + d_n
    (:func:`robustpi.plants.chain`)::

        sigma' = b u + K_lam e + sum_(i<n) lam_i (f_i + d_i) + f_n + d_n - r^(n),
        K_lam e = lam_1 e_2 + lam_2 e_3 + ... + lam_(n-1) e_n.

    With ``cancel=True`` the feedforward is -K_lam e (paper note 6), so
    that only the unknown terms remain for rho_l to dominate; with
    ``cancel=False`` K_lam e is left in sigma' (as (23) and the printed (32)
    of [1]_ do) and rho_l must dominate it.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> s = chain_variable([2.0, 3.0])
    >>> s.inputs, s.value({"x1": 1.0, "x2": 1.0, "x3": 1.0}, s.params)
    (('x1', 'x2', 'x3'), 6.0)
    >>> s.feedforward({"x1": 1.0, "x2": 1.0, "x3": 1.0}, s.params)   # -K_lam x
    -5.0
    """
    lam = slopes("lams", lams)
    m = lam.size
    cancel, reference = flag("cancel", cancel), flag("reference", reference)
    keys = tuple(f"lam{i}" for i in range(1, m + 1)) if keys is None else tuple(keys)
    if len(keys) != m:
        raise ValueError(f"parameter 'keys' must name {m} slopes, got {keys!r}")
    params = {key: positive(key, v) for key, v in zip(keys, lam, strict=True)}
    states = chain_states(m + 1)
    refs = reference_names(m + 1) if reference else ()

    def errors(sig: Mapping[str, Any]) -> list[Any]:
        if reference:
            return [sig[x] - sig[r] for x, r in zip(states, refs, strict=False)]
        return [sig[x] for x in states]

    def value(sig, p):
        e = errors(sig)
        out = e[m]
        for i, key in enumerate(keys):
            out = out + p[key] * e[i]
        return out

    def minus_k_lam_e(sig, p):
        e = errors(sig)
        k_e = p[keys[0]] * e[1]
        for i in range(1, m):
            k_e = k_e + p[keys[i]] * e[i + 1]
        return -k_e

    feedforward: SignalFn | None
    if cancel and reference:
        def feedforward(sig, p):
            return sig[refs[-1]] + minus_k_lam_e(sig, p)
    elif cancel:
        feedforward = minus_k_lam_e
    elif reference:
        def feedforward(sig, p):
            return sig[refs[-1]]
    else:
        feedforward = None
    return Surface(states + refs, value, feedforward, params)


def sliding_variable(lam: float, reference: bool = False) -> Surface:
    """sigma = lam*e1 + e2 of (24), param ``lam`` > 0; ddr fed forward when tracking.

    The n = 2 case of :func:`chain_variable`, without the cancellation of
    K_lam e = lam*e2 (which rho_l of (23) dominates instead).

    Parameters
    ----------
    lam : float
        Slope lam > 0 of (24); stored as the param ``"lam"``.
    reference : bool, default False
        Track x_r(t): inputs ``x1``, ``x2``, ``r``, ``dr``, ``ddr``, errors
        e = (x1 - r, x2 - dr) and ddr fed forward (paper note 2).

    Returns
    -------
    Surface
        Inputs ``x1``, ``x2`` (then ``r``, ``dr``, ``ddr``), sigma, the
        feedforward (None in regulation, ddr when tracking), params
        ``{"lam": lam}``.

    Raises
    ------
    ValueError
        If ``lam`` is not a finite real number > 0 (naming ``lam``).

    Examples
    --------
    >>> from robustpi.controllers.surfaces import sliding_variable
    >>> s = sliding_variable(2.0)
    >>> s.inputs, s.value({"x1": 1.0, "x2": -0.5}, s.params), s.feedforward
    (('x1', 'x2'), 1.5, None)
    """
    lam = positive("lam", lam)
    return chain_variable([lam], cancel=False, reference=flag("reference", reference),
                          keys=("lam",))


def cascade_variable(lams: Any, cancel: bool = True) -> Surface:
    """sigma = x4 + lam1*x1 + lam2*x2 + lam3*x3 (Sec. 3.2), params ``lam1..lam3`` > 0.

    The n = 4 case of :func:`chain_variable`.

    Parameters
    ----------
    lams : array_like, shape (3,)
        (lam1, lam2, lam3), each > 0; stored as params ``"lam1"`` to
        ``"lam3"``. The full Hurwitz test (also lam3*lam2 > lam1) is
        :func:`robustpi.hurwitz.hurwitz_check`, applied by :func:`robustpi.controllers.cascade_pi`.
    cancel : bool, default True
        Feed -K_lam*x forward (the reduction (31)); False leaves K_lam*x in
        dsigma/dt, as printed (32) does.

    Returns
    -------
    Surface
        Inputs ``x1``..``x4``, sigma, the feedforward (-K_lam*x or None) and
        params ``lam1``, ``lam2``, ``lam3``.

    Raises
    ------
    ValueError
        If ``lams`` is not three finite real numbers, or a lam_i is not > 0
        (naming the parameter).

    Notes
    -----
    With ``cancel=True`` the feedforward is -K_lam*x, K_lam*x = lam1*x2 +
    lam2*x3 + lam3*x4, which (32) of [1]_ needs to reduce to (31) (paper
    note 6). lam_i > 0 is necessary for A_lam of (34) to be Hurwitz.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> from robustpi.controllers.surfaces import cascade_variable
    >>> s = cascade_variable([1.0, 2.0, 3.0])
    >>> x = {"x1": 1.0, "x2": 1.0, "x3": 1.0, "x4": 1.0}
    >>> s.value(x, s.params), s.feedforward(x, s.params)   # sigma, -K_lam*x
    (7.0, -6.0)
    """
    lam = check_shape("lams", real_array("lams", lams, domain="positive"), (3,))
    return chain_variable(lam, cancel=flag("cancel", cancel))


def state_norm(sig: Mapping[str, Any], names: tuple[str, ...]) -> Any:
    """Euclidean norm of the named inputs, broadcasting over samples.

    The ||x|| in rho_l of (23) (k_a*||x||) and of (31)-(32) (rho1*||x||).

    Parameters
    ----------
    sig : mapping of str to float or array
        Block inputs by name, scalars or (N,) arrays.
    names : tuple of str
        The inputs whose norm is taken, e.g. :data:`CASCADE_STATES`.

    Returns
    -------
    numpy.ndarray
        sqrt(sum of squares), a 0-d array or shape (N,).

    Raises
    ------
    KeyError
        If a name is not in ``sig``.

    Examples
    --------
    >>> from robustpi.controllers.surfaces import state_norm
    >>> float(state_norm({"x1": 3.0, "x2": 4.0}, ("x1", "x2")))
    5.0
    """
    total: Any = 0  # the sum of np.asarray(v)**2 over the names, left to right: the same bits
    for n in names:
        v = sig[n]
        total = total + v * v
    return np.sqrt(total)
