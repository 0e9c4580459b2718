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

import math
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import control as ct
import numpy as np

from .._params import BoundParams, local, stack
from .._validation import flag, fraction, positive
from ..blockinfo import info
from ..laws import _output_and_rate, conditional_integration
from ..nonlinearities import _saturate
from ._structure import Anatomy, Discretization, anatomy
from .differentiator import discrete_differentiator
from .implicit import ESTIMATE_FILTER, IMPLICIT_KINDS, MAX_ITER, implicit_shape
from .sensing import actuator_limits, measurement

__all__ = ["discretize", "Discretization", "METHODS", "PROPORTIONAL_GAIN", "ESTIMATOR_STATES",
           "DELAY_STATES", "DELAY_ESTIMATOR_STATES"]

METHODS = ("explicit", "implicit")
"""The discretisation methods."""

PROPORTIONAL_GAIN = {"robust_pi": "kp", "sign_smc": "k", "boundary_layer_smc": "k",
                     "linear_pi": "kp"}
"""The param K of each implicit kind in c = Ts*b_hat*K*rho."""

ESTIMATOR_STATES = ("s_prev", "u_prev", "w_ready")
"""States added by ``estimate_disturbance=True``: s_{k-1}, the applied u_PI,{k-1}, and 1 once
both hold a sample (0 in the initial state)."""

DELAY_STATES = ("p_prev",)
"""State added by the delay-compensated implicit form (:func:`discretize` with ``delay > 0``):
the proportional part of the u applied from t_k + delay*Ts (0 in the initial state, as the
actuator before the first output)."""

DELAY_ESTIMATOR_STATES = ESTIMATOR_STATES + ("u_prev2", "w_hat")
"""States of the delay-compensated form with the disturbance estimate: those of
:data:`ESTIMATOR_STATES`, u_PI,{k-2} and the filtered estimate w_hat."""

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
    delay: float = 0.0,
    compensate: bool | None = None,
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
        Actuator limits applied to u (a single U means (-U, U)); by default
        the controller's own (``ctrl.info.u_limits``; giving a different one is an
        error). The robust PI family's integral then gets the anti-windup of
        :func:`robustpi.laws.conditional_integration` in every form.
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
        :mod:`robustpi.digital.implicit` (after [3]_). It removes the band
        growth Ts*b_hat*|S_M2[z] + p| of the plain implicit form, needs
        0 < b < (4/3)*b_hat, and adds the states :data:`ESTIMATOR_STATES`
        after the controller's own.
    delay : float, default 0
        Computation delay d in samples, in [0, 1] (1 is the usual case: the
        step runs after the conversion and its output goes out at the next
        instant). The output computed from the samples taken at t_k is
        applied at t_k + d*Ts: :func:`robustpi.simulate` applies it (from
        ``sys.discretization.delay``); the block itself does not add it, so
        the same block runs on a processor whose output stage adds it.
    compensate : bool, optional
        Predict over the delay (robust PI family, ``method="implicit"``): the
        delay-compensated implicit form of :mod:`robustpi.digital.implicit`,
        which keeps the band and the no-chattering property of the
        undelayed form. Default: True where that form exists and ``delay > 0``.
        It adds the states :data:`DELAY_STATES` (or, with
        ``estimate_disturbance``, :data:`DELAY_ESTIMATOR_STATES` in place of
        :data:`ESTIMATOR_STATES`).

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
        form (the message says why); ``delay`` is not in [0, 1];
        ``compensate=True`` for a form without the compensated version.

    Notes
    -----
    ``method="explicit"`` steps the integral by forward Euler and evaluates the
    law at the measured value; ``method="implicit"`` evaluates the proportional
    path at the next value of the controlled variable predicted by the nominal
    model, after [2]_, which removes the numerical chattering of the explicit
    form at any sample period (:mod:`robustpi.digital.implicit` derives it for
    the robust PI family, (13), (23) and (32) of [1]_). The stable
    sample periods of each form are those of
    :func:`robustpi.tuning.sampling_check`.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.
    .. [2] V. Acary and B. Brogliato, "Implicit Euler numerical scheme and chattering-free
           implementation of sliding mode systems", *Systems & Control Letters* 59(5),
           284-293, 2010, doi:10.1016/j.sysconle.2010.03.002.
    .. [3] V. Acary, B. Brogliato and Y. Orlov, "Chattering-free digital sliding-mode
           control with state observer and disturbance rejection", *IEEE Trans. Autom.
           Control* 57(5), 1087-1101, 2012.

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
    delay = fraction("delay", delay)
    available = method == "implicit" and an.kind == "robust_pi"
    if compensate is None:
        compensated = available and delay > 0
    else:
        compensated = flag("compensate", compensate) and delay > 0
        if compensate and not available:
            raise ValueError(
                "parameter 'compensate' needs method='implicit' and a robust PI block (the "
                f"delay-compensated implicit form); got method={method!r}, a {an.kind} block"
            )
    limits = actuator_limits(u_limits)
    own = info(ctrl).u_limits
    if own is not None:
        if limits is not None and limits != own:
            raise ValueError(
                f"parameter 'u_limits' is {limits} but the controller block has u_limits={own} "
                "(one limit per controller: give it once)"
            )
        limits = own
    meas = measurement(an.inputs, noise=noise, quantization=quantization, rng=rng)
    record = Discretization(method, Ts, b_hat, int(max_iter), estimate_disturbance, limits,
                            meas, ctrl, delay, compensated)
    states = list(ctrl.state_labels)
    if method == "explicit":
        step = _explicit(ctrl, an, record)
    elif estimate_disturbance and compensated:
        step = _implicit_estimating_delayed(an, record)
        states += list(DELAY_ESTIMATOR_STATES)
    elif estimate_disturbance:
        step = _implicit_estimating(an, record)
        states += list(ESTIMATOR_STATES)
    elif compensated:
        step = _implicit_delayed(an, record)
        states += list(DELAY_STATES)
    else:
        step = _implicit(an, record)
    outfcn, updfcn = _instant(step, an.name, an.keys, bool(states))
    kwargs: dict[str, Any] = {"states": states} if states else {}
    sys = ct.NonlinearIOSystem(
        updfcn if states else None, outfcn, inputs=list(ctrl.input_labels),
        outputs=list(ctrl.output_labels), params=dict(ctrl.params), name=ctrl.name, dt=Ts,
        **kwargs,
    )
    sys.info = replace(info(ctrl), output_and_update=None, anatomy=an, u_limits=limits)
    sys.discretization = record
    return sys


def _instant(step: Any, name: str, keys: tuple[str, ...], stateful: bool) -> tuple[Any, Any]:
    """The block's output and update functions from one ``step(t, x, u, params) -> (y, x_next)``.

    The one prologue of every discrete form. The output and the update at one sample instant
    share their work (the implicit root, the law), so the step runs once per instant: a
    one-entry memo on the exact arguments, the time, ``x``, ``u`` and the block's params
    (the functions stay pure; see :func:`_instant_key`). Only finite inputs reach the step:
    a sample with a non-finite input or result (u or the next state) keeps its state and
    outputs NaN (the C step's status 2 or 3: neither u nor the state written). Non-finite
    inputs are replaced by 0 before the step (so the root solve never sees them) and the
    affected samples masked after it; finite inputs give the step's own numbers.
    ``x_next`` is None for a stateless block (``stateful`` False).
    """
    memo: dict[str, Any] = {}

    def run(t, x, u, params):
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        p = local(params, name, keys)
        key = _instant_key(t, params, p, u, x)
        entry = memo.get("entry")  # one (key, p, value) tuple: thread-safe
        if entry is not None and entry[0] == key:
            return entry[2]
        ok = _finite(u)
        if ok:
            bad = None
        else:
            fin = np.isfinite(u)
            u, bad = np.where(fin, u, 0.0), ~fin.all(axis=0)
        y, xn = step(t, x, u, params)
        y = np.asarray(y, dtype=float)
        check = stateful and x.size
        if check:
            xn = np.asarray(xn, dtype=float)
        if not (ok and _finite(y) and (not check or _finite(xn))):  # the per-sample test
            worse = ~np.isfinite(y).all(axis=0)
            if check:
                worse = worse | ~np.isfinite(xn).all(axis=0)
            bad = worse if bad is None else bad | worse
            if np.any(bad):
                y = np.where(bad, np.nan, y)
                if check:
                    xn = np.where(bad, np.broadcast_to(x[:, None], xn.shape)
                                  if x.ndim == 1 and xn.ndim == 2 else x, xn)
        memo["entry"] = (key, p, (y, xn))
        return y, xn

    def outfcn(t, x, u, params):
        return run(t, x, u, params)[0]

    def updfcn(t, x, u, params):
        return run(t, x, u, params)[1]

    return outfcn, updfcn


def _finite(a: np.ndarray) -> bool:
    """Whether every entry of the float array ``a`` is finite (one sample's few values in
    Python, an ensemble's by numpy)."""
    if a.ndim == 1:
        return all(map(math.isfinite, a.tolist()))
    return bool(np.isfinite(a).all())


def _advance(x: Any, Ts: float, dx: Any) -> np.ndarray:
    """x + Ts*dx, broadcasting an (n,) state against an (n, N) rate."""
    x = np.asarray(x, dtype=float)
    dx = np.asarray(dx, dtype=float)
    if x.ndim == 1 and dx.ndim == 2:
        x = x[:, None]
    return x + Ts * dx


def _instant_key(t: Any, params: Any, p: dict[str, Any], u: np.ndarray, x: np.ndarray) -> tuple:
    """The memo key of one sample instant (its output and update).

    The time, the inputs, the state and the block's params. The engine's params
    (a :class:`~robustpi._params.BoundParams`, fixed for a run) are the same
    ``p`` object at every call and enter by identity (the memo keeps ``p``
    alive, so the identity cannot be reused); any other params by value.
    """
    head = (float(t), u.shape, u.tobytes(), x.shape, x.tobytes())
    if type(params) is BoundParams:
        return head + (id(p),)
    return head + tuple(np.asarray(v, dtype=float).tobytes() for v in p.values())


def _gains(an: Anatomy, sig: Any, p: Any) -> tuple[Any, Any]:
    """:meth:`Anatomy.path_gains`, a shared gain (rho_z = rho_p, as in (32)) evaluated once."""
    if an.kind == "robust_pi" and an.rho_z is an.rho_p and an.rho_p is not None:
        rho = an.rho_p(sig, p)
        return rho, rho
    return an.path_gains(sig, p)


def _measured(an: Anatomy, d: Discretization, t: Any, u: Any,
              params: Any) -> tuple[Any, Any, tuple[Any, Any]]:
    """The sample's signals (through the sensor model), the block's params and path gains."""
    um = d.measurement.apply(t, d.Ts, u)
    p = local(params, an.name, an.keys)
    sig = an.signals(um)
    return sig, p, _gains(an, sig, p)


def _law_rate(an: Anatomy, v: Any, z: Any, sig: Any, p: Any, gains: tuple[Any, Any],
              rate: bool = True) -> tuple[Any, Any]:
    """The block's law and (if ``rate``) its state's rate at ``v``.

    For the robust PI family the law and rate of :func:`~robustpi.controllers._pi_block.pi_block`
    (:func:`robustpi.laws.pi_output`, :func:`robustpi.laws.pi_rate`, their numbers) with the
    path gains ``gains`` and S_M1[gamma(L*v)] evaluated once for the instant; otherwise the
    block's own law and rate.
    """
    if an.kind == "robust_pi":
        return _output_and_rate(v, z, p, an.alpha, gains[0], gains[1])
    return an.law(v, z, sig, p), (an.rate(v, sig, p) if rate else None)


def _clip(out: Any, limits: tuple[float, float] | None) -> Any:
    return out if limits is None else np.clip(out, limits[0], limits[1])


def _windup(an: Anatomy, limits: tuple[float, float] | None, dz: Any, z: Any, raw: Any,
            sig: Any, p: Any, rho_z: Any = None) -> Any:
    """The integral's rate with the anti-windup (robust PI family with limits); ``rho_z``
    the integral path's gain if already evaluated."""
    if limits is None or an.kind != "robust_pi":
        return dz
    if rho_z is None:
        rho_z = an.path_gains(sig, p)[1]
    return conditional_integration(dz, z, raw, p["M2"], rho_z, limits)


def _explicit(ctrl: ct.NonlinearIOSystem, an: Anatomy, d: Discretization) -> Any:
    """u[k] = the continuous output, x[k+1] = x[k] + Ts*f (forward Euler).

    The robust PI family's step is built from the block's pieces (:func:`_implicit` with the
    law at the measured s), which gives the numbers of its output and update functions with
    the instant's shared terms computed once; the other blocks call their own functions.
    """
    if an.kind == "robust_pi":
        return _implicit(an, d, explicit=True)
    Ts, meas, limits = d.Ts, d.measurement, d.u_limits
    # a block with its own limits clips and has the anti-windup already
    windup = limits is not None and an.kind == "robust_pi" and info(ctrl).u_limits is None
    stateful = ctrl.nstates > 0

    def step(t, x, u, params):
        um = meas.apply(t, Ts, u)
        raw = ctrl.outfcn(t, x, um, params)
        y = _clip(raw, limits)
        if not stateful:
            return y, None
        dx = ctrl.updfcn(t, x, um, params)
        if windup:
            p = local(params, an.name, an.keys)
            sig = an.signals(um)
            dx = stack(_windup(an, limits, np.asarray(dx, dtype=float)[0], x[0],
                               np.asarray(raw, dtype=float)[0], sig, p))
        return y, _advance(x, Ts, dx)

    return step


def _implicit(an: Anatomy, d: Discretization, explicit: bool = False) -> Any:
    """(I1)-(I3) of :mod:`robustpi.digital.implicit` for the block's kind (with ``explicit``,
    the law at the measured s: the explicit form of the robust PI family)."""
    Ts, limits, b_hat = d.Ts, d.u_limits, d.b_hat
    K = PROPORTIONAL_GAIN.get(an.kind)
    stateful = an.state is not None

    def step(t, x, u, params):
        sig, p, gains = _measured(an, d, t, u, params)
        if explicit:
            v = an.surface(sig, p)
        else:
            c = Ts * b_hat * p[K] * gains[0]
            v = implicit_shape(an.kind, an.surface(sig, p), c, p, an.alpha, d.max_iter)
        if an.kind == "sign_smc":
            raw, dx = -p["k"] * v, None
        else:
            raw, dx = _law_rate(an, v, x[0] if stateful else None, sig, p, gains, stateful)
        outer = None
        if an.gain is not None:  # the outer gain (a baseline's: its path gains are (gain, gain))
            outer = gains[0] if an.kind != "robust_pi" else an.gain(sig, p)
            raw = outer * raw
        if an.feedforward is not None:
            raw = raw + an.feedforward(sig, p)
        y = _clip(stack(raw), limits)
        if not stateful:
            return y, None
        if outer is not None:
            dx = outer * dx
        if limits is not None and an.kind == "robust_pi":
            dx = _windup(an, limits, dx, x[0], raw, sig, p, gains[1])
        return y, _advance(x, Ts, stack(dx))

    return step


def _predicted_law(an: Anatomy, d: Discretization, target: Any, z: Any, sig: Any, p: Any,
                   gains: tuple[Any, Any]) -> tuple[Any, Any, Any]:
    """(I1)-(I3) at a predicted surface value ``target``, shared by the predicting forms.

    Returns the applied (limited) u, the feedforward in it, and z at the next instant
    (with the anti-windup).
    """
    rho_p, rho_z = gains
    c = d.Ts * d.b_hat * p["kp"] * rho_p
    q = implicit_shape(an.kind, target, c, p, an.alpha, d.max_iter)
    ff = an.feedforward(sig, p) if an.feedforward is not None else 0.0
    law, rate = _law_rate(an, q, z, sig, p, gains)
    raw = law + ff
    out = _clip(raw, d.u_limits)
    z_next = z + d.Ts * _windup(an, d.u_limits, rate, z, raw, sig, p, rho_z)
    return out, ff, z_next


def _implicit_estimating(an: Anatomy, d: Discretization) -> Any:
    """(I1') of :mod:`robustpi.digital.implicit`: the prediction with the disturbance estimate.

    State x = (z, s_prev, u_prev, w_ready); u_prev is the applied u - ff.
    """
    Ts, b_hat = d.Ts, d.b_hat

    def step(t, x, u, params):
        sig, p, gains = _measured(an, d, t, u, params)
        rho_z = gains[1]
        s = an.surface(sig, p)
        z, s_prev, u_prev, ready = x[0], x[1], x[2], x[3]
        w_hat = ready * ((s - s_prev) / (Ts * b_hat) - u_prev)
        predicted = s + Ts * b_hat * (rho_z * _saturate(z, p["M2"]) + w_hat)
        out, ff, z_next = _predicted_law(an, d, predicted, z, sig, p, gains)
        return stack(out), stack(z_next, s, out - ff, 1.0 + 0.0 * ready)

    return step


def _implicit_delayed(an: Anatomy, d: Discretization) -> Any:
    """(D1)-(D2) of :mod:`robustpi.digital.implicit`: (I1)-(I3) from the predicted s.

    State x = (z, p_prev); p_prev is the proportional part of the applied u (after the
    limits), u - ff - rho_z*S_M2[z].
    """
    Ts, b_hat, delay = d.Ts, d.b_hat, d.delay

    def step(t, x, u, params):
        sig, p, gains = _measured(an, d, t, u, params)
        rho_z = gains[1]
        z, p_prev = x[0], x[1]
        predicted = an.surface(sig, p) + delay * Ts * b_hat * p_prev  # (D1)
        out, ff, z_next = _predicted_law(an, d, predicted, z, sig, p, gains)
        applied = out - ff - rho_z * _saturate(z, p["M2"])
        return stack(out), stack(z_next, applied)

    return step


def _implicit_estimating_delayed(an: Anatomy, d: Discretization) -> Any:
    """(D1')-(D2') of :mod:`robustpi.digital.implicit`: the estimate, predicted over the delay.

    State x = (z, s_prev, u_prev, w_ready, u_prev2, w_hat); u_prev and u_prev2 are the
    applied u - ff of the two previous samples, w_hat the filtered estimate.
    """
    Ts, b_hat, delay = d.Ts, d.b_hat, d.delay
    mu = ESTIMATE_FILTER

    def step(t, x, u, params):
        sig, p, gains = _measured(an, d, t, u, params)
        rho_z = gains[1]
        s = an.surface(sig, p)
        z, s_prev, u_prev, ready, u_prev2, w_prev = x[0], x[1], x[2], x[3], x[4], x[5]
        # the input that acted on [t_{k-1}, t_k): u_{k-2} until t_{k-1} + delay*Ts, then u_{k-1}
        acted = delay * u_prev2 + (1.0 - delay) * u_prev
        raw = (s - s_prev) / (Ts * b_hat) - acted
        w_hat = ready * (w_prev + mu * (raw - w_prev))
        predicted = s + delay * Ts * b_hat * (u_prev + w_hat)  # s at t_k + delay*Ts
        target = predicted + Ts * b_hat * (rho_z * _saturate(z, p["M2"]) + w_hat)
        out, ff, z_next = _predicted_law(an, d, target, z, sig, p, gains)
        return stack(out), stack(z_next, s, out - ff, 1.0 + 0.0 * ready, u_prev, w_hat)

    return step
