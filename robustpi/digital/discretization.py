"""Discrete-time (sampled) forms of the controller blocks: ``discretize``.

``discretize(ctrl, Ts)`` returns a ``control.NonlinearIOSystem`` with
``dt = Ts`` and python-control's discrete-time semantics,
x[k+1] = updfcn(t_k, x[k], u[k]), y[k] = outfcn(t_k, x[k], u[k]), the same
input, output and state names as ``ctrl`` and the same namespaced params
(with their declared domains). It runs alone under
``control.input_output_response`` and, beside a continuous plant, in a
sampled-data loop with a zero-order hold (the output is held on
[t_k, t_k+1)).

* ``method="explicit"`` is the digital implementation every controller
  gets by default: u[k] = outfcn(t_k, x[k], u[k]) of the continuous block
  and forward Euler of its state, x[k+1] = x[k] + Ts*f(t_k, x[k], u[k]).
  For every block of the package f does not depend on x, so with the input
  held this is also the exact ZOH discretisation of the controller state.
  It chatters when Ts*b*kp*rho*L*gamma'(0) > 2
  (:func:`robustpi.tuning.sampling_check`).
* ``method="implicit"`` evaluates the proportional path at the value of the
  controlled variable predicted one sample ahead by the nominal model
  (input gain ``b_hat``), in the sense of Acary & Brogliato (2010); the
  derivation, the limit Ts -> 0 and the stability range 0 < b < 2*b_hat are
  in :mod:`robustpi.digital.implicit`.

Measurement (noise, quantisation) and actuator limits are options of the
discrete block (:mod:`robustpi.digital.sensing`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import control as ct
import numpy as np

from .._params import BoundParams, local, stack
from .._validation import positive
from ..blockinfo import info
from ..nonlinearities import _saturate
from ._structure import Anatomy, Discretization, anatomy
from .differentiator import discrete_differentiator
from .implicit import IMPLICIT_KINDS, MAX_ITER, implicit_shape
from .sensing import actuator_limits, measurement

__all__ = ["discretize", "Discretization", "METHODS", "PROPORTIONAL_GAIN", "ESTIMATOR_STATES"]

METHODS = ("explicit", "implicit")
"""The discretisation methods."""

PROPORTIONAL_GAIN = {"robust_pi": "kp", "sign_smc": "k", "boundary_layer_smc": "k",
                     "linear_pi": "kp"}
"""The param K of each implicit kind in c = Ts*b_hat*K*rho."""

ESTIMATOR_STATES = ("s_prev", "u_prev", "w_ready")
"""States added by ``estimate_disturbance=True``: s_{k-1}, the applied u_PI,{k-1}, and 1 once
both hold a sample (0 in the initial state)."""

_NO_IMPLICIT = {
    "super_twisting": "its implicit form couples the state v and s in a set-valued problem "
    "(Brogliato, Polyakov & Efimov, IEEE TAC 65(8), 2020) that is not implemented",
    "twisting": "it acts on e1 of relative degree two; its implicit form needs a two-dimensional "
    "set-valued solve (Huber, Acary, Brogliato & Plestan, CDC 2014) that is not implemented",
}


def _check_common(Ts: Any, method: Any, b_hat: Any) -> tuple[float, str, float]:
    Ts = positive("Ts", Ts)
    if method not in METHODS:
        raise ValueError(f"parameter 'method' must be one of {METHODS}, got {method!r}")
    b_hat = 1.0 if b_hat is None else positive("b_hat", b_hat)
    return Ts, method, b_hat


def discretize(
    ctrl: ct.NonlinearIOSystem,
    Ts: float,
    method: str = "explicit",
    b_hat: float | None = None,
    *,
    u_limits: float | tuple[float, float] | None = None,
    noise: float | Mapping[str, float] | None = None,
    quantization: float | Mapping[str, float] | None = None,
    rng: int | np.random.Generator = 0,
    max_iter: int = MAX_ITER,
    estimate_disturbance: bool = False,
) -> ct.NonlinearIOSystem:
    """The discrete-time form of a controller block at sample period ``Ts``.

    Parameters
    ----------
    ctrl : control.NonlinearIOSystem
        A continuous-time block of :mod:`robustpi.controllers` (robust_pi,
        sliding_pi, cascade_pi, chain_pi of any order, a baseline) or a
        :func:`~robustpi.digital.levant_differentiator`. For the chain the
        implicit prediction is that of sigma, whose input gain is the
        plant's b (:mod:`robustpi.tuning.sampling`), so ``b_hat`` is the
        nominal b.
    Ts : float
        Sample period [s], > 0.
    method : {"explicit", "implicit"}, default "explicit"
        Forward Euler with the output at the measured value, or the implicit
        form of :mod:`robustpi.digital.implicit`.
    b_hat : float, optional
        Nominal input gain b_hat of the plant (ds/dt = b*u + ...), > 0,
        used by the implicit prediction; default 1 (plant (1)). For the
        pendulum of Sec. 3.3, 1/J = 0.8. Stability of the implicit loop
        needs 0 < b < 2*b_hat for every true gain b.
    u_limits : float or (low, high), optional
        Actuator limits applied to u (a single U means (-U, U)).
    noise, quantization : float or mapping, optional
        Measurement noise (std. dev.) and quantisation step of the measured
        inputs (:mod:`robustpi.digital.sensing`).
    rng : int or numpy.random.Generator, default 0
        The measurement noise's randomness (a seed, or a generator that draws one).
    max_iter : int, default MAX_ITER
        Iteration bound of the implicit root solve.
    estimate_disturbance : bool, default False
        Robust PI family, ``method="implicit"`` only: predict s_{k+1} with the
        integral term and a one-step estimate of the perturbation, (I1') of
        :mod:`robustpi.digital.implicit` (after Acary, Brogliato & Orlov
        2012). It removes the band growth Ts*b_hat*|S_M2[z] + p| of the plain
        implicit form, needs 0 < b < (4/3)*b_hat, and adds the states
        :data:`ESTIMATOR_STATES` after the controller's own.

    Returns
    -------
    control.NonlinearIOSystem
        ``dt = Ts``; the inputs, outputs, states and params of ``ctrl``;
        ``sys.info`` as declared by ``ctrl``; ``sys.discretization``
        a :class:`Discretization`.

    Raises
    ------
    ValueError
        If ``Ts`` or ``b_hat`` is not positive and finite, ``method`` is
        unknown, ``ctrl`` is not a continuous-time robustpi controller block,
        or ``method="implicit"`` is asked of a block without an implicit
        form (the message says why).

    Examples
    --------
    >>> import control as ct, numpy as np, robustpi as rp
    >>> g = rp.RobustPIGains(kp=3, kd=1, L=50, M1=3, M2=2,
    ...                      gamma=rp.Gamma(rp.ARCTAN, 1.0, 1.0, 0.5))
    >>> d = rp.digital.discretize(rp.controllers.robust_pi(g), 0.01, "implicit")
    >>> d.dt, d.input_labels, d.state_labels, d.discretization.method
    (0.01, ['y'], ['z'], 'implicit')
    >>> r = ct.input_output_response(d, np.arange(5) * 0.01, np.full((1, 5), 0.1))
    >>> bool(np.all(np.abs(r.outputs) <= 3 * 3 + 2))
    True
    """
    if info(ctrl).kind == "levant_differentiator":
        Ts, method, b_hat = _check_common(Ts, method, b_hat)
        return discrete_differentiator(ctrl, Ts, method)
    an = anatomy(ctrl, "ctrl")
    Ts, method, b_hat = _check_common(Ts, method, b_hat)
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise ValueError(f"parameter 'max_iter' must be a positive integer, got {max_iter!r}")
    if not isinstance(estimate_disturbance, bool):
        raise ValueError(
            f"parameter 'estimate_disturbance' must be True or False, got {estimate_disturbance!r}"
        )
    if estimate_disturbance and (method != "implicit" or an.kind != "robust_pi"):
        raise ValueError(
            "parameter 'estimate_disturbance' needs method='implicit' and a robust PI block "
            f"(robust_pi, sliding_pi, cascade_pi, chain_pi); got method={method!r}, a {an.kind} "
            f"block"
        )
    if method == "implicit" and an.kind not in IMPLICIT_KINDS:
        raise ValueError(
            f"method='implicit' is not available for a {an.kind} block: {_NO_IMPLICIT[an.kind]}; "
            f"use method='explicit'"
        )
    limits = actuator_limits(u_limits)
    meas = measurement(an.inputs, noise=noise, quantization=quantization, rng=rng)
    record = Discretization(method, Ts, b_hat, int(max_iter), estimate_disturbance, limits,
                            meas, ctrl)
    states = list(ctrl.state_labels)
    if method == "explicit":
        outfcn, updfcn = _explicit(ctrl, record)
    elif estimate_disturbance:
        outfcn, updfcn = _implicit_estimating(an, record)
        states += list(ESTIMATOR_STATES)
    else:
        outfcn, updfcn = _implicit(an, record)
    kwargs: dict[str, Any] = {"states": states} if states else {}
    sys = ct.NonlinearIOSystem(
        updfcn if states else None, outfcn, inputs=list(ctrl.input_labels),
        outputs=list(ctrl.output_labels), params=dict(ctrl.params), name=ctrl.name, dt=Ts,
        **kwargs,
    )
    sys.info = replace(info(ctrl), output_and_update=None, anatomy=an)
    sys.discretization = record
    return sys


def _advance(x: Any, Ts: float, dx: Any) -> np.ndarray:
    """x + Ts*dx, broadcasting an (n,) state against an (n, N) rate."""
    x = np.asarray(x, dtype=float)
    dx = np.asarray(dx, dtype=float)
    if x.ndim == 1 and dx.ndim == 2:
        x = x[:, None]
    return x + Ts * dx


def _instant_key(t: Any, params: Any, p: dict[str, Any], *arrays: np.ndarray) -> tuple:
    """The memo key of one sample instant's shared pieces (output and update).

    The time, the input arrays and the block's params. The engine's params
    (a :class:`~robustpi._params.BoundParams`, fixed for a run) are the same
    ``p`` object at every call and enter by identity (the memo keeps ``p``
    alive, so the identity cannot be reused); any other params by value.
    """
    head = (float(t),) + tuple((a.shape, a.tobytes()) for a in arrays)
    if type(params) is BoundParams:
        return head + (id(p),)
    return head + tuple(np.asarray(v, dtype=float).tobytes() for v in p.values())


def _clip(out: Any, limits: tuple[float, float] | None) -> Any:
    return out if limits is None else np.clip(out, limits[0], limits[1])


def _explicit(ctrl: ct.NonlinearIOSystem, d: Discretization) -> tuple[Any, Any]:
    """u[k] = the continuous output, x[k+1] = x[k] + Ts*f (forward Euler)."""
    Ts, meas, limits = d.Ts, d.measurement, d.u_limits

    def outfcn(t, x, u, params):
        um = meas.apply(t, Ts, np.asarray(u, dtype=float))
        return _clip(ctrl.outfcn(t, x, um, params), limits)

    def updfcn(t, x, u, params):
        um = meas.apply(t, Ts, np.asarray(u, dtype=float))
        return _advance(x, Ts, ctrl.updfcn(t, x, um, params))

    return outfcn, updfcn


def _implicit(an: Anatomy, d: Discretization) -> tuple[Any, Any]:
    """(I1)-(I3) of :mod:`robustpi.digital.implicit` for the block's kind."""
    Ts, meas, limits, b_hat = d.Ts, d.measurement, d.u_limits, d.b_hat
    K = PROPORTIONAL_GAIN[an.kind]

    memo: dict[str, Any] = {}

    def pieces(t, u, params):
        um = meas.apply(t, Ts, np.asarray(u, dtype=float))
        p = local(params, an.name, an.keys)
        # the output and the update at one instant share the root: a one-entry memo on
        # the exact arguments (the functions stay pure)
        key = _instant_key(t, params, p, um)
        entry = memo.get("entry")  # one (key, p, value) tuple: thread-safe
        if entry is not None and entry[0] == key and entry[1] is p:
            return entry[2]
        sig = an.signals(um)
        rho, _ = an.path_gains(sig, p)
        c = Ts * b_hat * p[K] * rho
        v = implicit_shape(an.kind, an.surface(sig, p), c, p, an.alpha, d.max_iter)
        memo["entry"] = (key, p, (sig, p, v))
        return sig, p, v

    def outfcn(t, x, u, params):
        sig, p, v = pieces(t, u, params)
        if an.kind == "sign_smc":
            out = -p["k"] * v
        else:
            out = an.law(v, x[0] if an.state is not None else None, sig, p)
        if an.gain is not None:
            out = an.gain(sig, p) * out
        if an.feedforward is not None:
            out = out + an.feedforward(sig, p)
        return _clip(stack(out), limits)

    def updfcn(t, x, u, params):
        sig, p, v = pieces(t, u, params)
        dx = an.rate(v, sig, p)
        if an.gain is not None:
            dx = an.gain(sig, p) * dx
        return _advance(x, Ts, stack(dx))

    return outfcn, updfcn


def _implicit_estimating(an: Anatomy, d: Discretization) -> tuple[Any, Any]:
    """(I1') of :mod:`robustpi.digital.implicit`: the prediction with the disturbance estimate.

    State x = (z, s_prev, u_prev, w_ready); u_prev is the applied u - ff.
    """
    Ts, meas, limits, b_hat = d.Ts, d.measurement, d.u_limits, d.b_hat
    memo: dict[str, Any] = {}

    def pieces(t, x, u, params):
        x = np.asarray(x, dtype=float)
        um = meas.apply(t, Ts, np.asarray(u, dtype=float))
        p = local(params, an.name, an.keys)
        key = _instant_key(t, params, p, um, x)
        entry = memo.get("entry")  # one (key, p, value) tuple: thread-safe
        if entry is not None and entry[0] == key and entry[1] is p:
            return entry[2]
        sig = an.signals(um)
        rho_p, rho_z = an.path_gains(sig, p)
        s = an.surface(sig, p)
        z, s_prev, u_prev, ready = x[0], x[1], x[2], x[3]
        w_hat = ready * ((s - s_prev) / (Ts * b_hat) - u_prev)
        predicted = s + Ts * b_hat * (rho_z * _saturate(z, p["M2"]) + w_hat)
        c = Ts * b_hat * p["kp"] * rho_p
        q = implicit_shape(an.kind, predicted, c, p, an.alpha, d.max_iter)
        ff = an.feedforward(sig, p) if an.feedforward is not None else 0.0
        out = _clip(an.law(q, z, sig, p) + ff, limits)
        value = (sig, p, q, s, out, ff)
        memo["entry"] = (key, p, value)
        return value

    def outfcn(t, x, u, params):
        return stack(pieces(t, x, u, params)[4])

    def updfcn(t, x, u, params):
        sig, p, q, s, out, ff = pieces(t, x, u, params)
        x = np.asarray(x, dtype=float)
        z_next = x[0] + Ts * an.rate(q, sig, p)
        return stack(z_next, s, out - ff, 1.0 + 0.0 * x[3])

    return outfcn, updfcn
