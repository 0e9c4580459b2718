"""Sampled-data simulation: a continuous-time controller run digitally at period Ts.

python-control's ``interconnect`` rejects systems with different timebases,
so a digital implementation of a continuous-time controller block against a
continuous plant is simulated here, sample by sample:

1. at t_k = k*Ts the plant outputs (and a reference block's outputs) are
   read; measured plant signals may get seeded Gaussian noise and then be
   quantised, q*round(y/q);
2. the controller's output function gives u_k, clipped to the actuator
   limits, and held (zero-order hold) on [t_k, t_k + Ts);
3. the controller state is advanced by **forward Euler of its update
   function at Ts**, x_c[k+1] = x_c[k] + Ts*f_c(t_k, x_c[k], y_k). For every
   controller of this toolbox (the robust PI family, super-twisting,
   linear PI) f_c does not depend on x_c, so with the input held this *is*
   the exact zero-order-hold discretisation of the controller state;
4. the plant is integrated from t_k to t_k + Ts with u_k held: classical
   RK4 on ``substeps`` equal steps (local error O((Ts/substeps)^5), i.e.
   exact to rounding for these smooth plants at the default step <= 1 ms),
   or scipy's LSODA at rtol 1e-10 per interval (``plant_method="lsoda"``).

The result is a :class:`control.TimeResponseData` on the integration grid
(every substep point), so between samples it shows the true continuous
plant motion under the held input, and u(t) as the staircase it is.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np
from scipy.integrate import solve_ivp

from ._validation import finite, positive
from .discontinuous import connect_by_name
from .ensemble.driver import BLOWUP
from .integrators import fixed_step

__all__ = ["SampledController", "sampled", "simulate_sampled"]


def _per_signal(name: str, value: Any) -> dict[str, float] | float | None:
    if value is None:
        return None
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            out[str(k)] = positive(f"{name}['{k}']", v)
        return out
    return positive(name, value)


@dataclass(frozen=True)
class SampledController:
    """A continuous-time controller block with its digital implementation.

    Build it with :func:`sampled`; simulate with :func:`simulate_sampled`.

    Attributes
    ----------
    controller : control.NonlinearIOSystem
    Ts : float
        Sample period [s].
    noise : float, dict or None
        Standard deviation of the measurement noise added to the plant
        signals the controller reads (one value for all, or per signal name).
    seed : int or None
        Seed of the noise generator (``numpy.random.default_rng``).
    quantization : float, dict or None
        Quantisation step of the measured plant signals.
    u_limits : (float, float) or None
        Actuator limits (low, high) applied to u before the hold.
    """

    controller: ct.NonlinearIOSystem
    Ts: float
    noise: dict[str, float] | float | None = None
    seed: int | None = None
    quantization: dict[str, float] | float | None = None
    u_limits: tuple[float, float] | None = field(default=None)

    def _level(self, table: Any, signal: str) -> float:
        if table is None:
            return 0.0
        if isinstance(table, dict):
            return table.get(signal, 0.0)
        return float(table)


def sampled(
    controller: ct.NonlinearIOSystem,
    Ts: float,
    *,
    noise: float | Mapping[str, float] | None = None,
    seed: int | None = None,
    quantization: float | Mapping[str, float] | None = None,
    u_limits: float | tuple[float, float] | None = None,
) -> SampledController:
    """Run ``controller`` at sample time ``Ts`` with a zero-order hold.

    Parameters
    ----------
    controller : control.NonlinearIOSystem
        A continuous-time controller block (e.g. ``robust_pi``, a baseline).
    Ts : float
        Sample period, > 0.
    noise : float or mapping, optional
        Std. dev. of additive Gaussian noise on each measured plant signal
        (or per signal name, e.g. ``{"x1": 1e-3}``). Reference signals are
        not perturbed.
    seed : int, optional
        Seed, so noisy runs are reproducible.
    quantization : float or mapping, optional
        Quantisation step of the measured plant signals (after the noise).
    u_limits : float or (low, high), optional
        Actuator limits; a single U means (-U, U).

    Returns
    -------
    SampledController

    Examples
    --------
    >>> import robustpi as rp
    >>> d = rp.sampled(rp.controllers.sign_smc(2.0), 1e-3, u_limits=5.0)
    >>> d.Ts, d.u_limits
    (0.001, (-5.0, 5.0))
    """
    if not isinstance(controller, ct.NonlinearIOSystem):
        raise ValueError(f"parameter 'controller' must be a NonlinearIOSystem, got {controller!r}")
    if not controller.isctime():
        raise ValueError(f"controller {controller.name} must be continuous-time")
    Ts = positive("Ts", Ts)
    if u_limits is not None:
        if np.ndim(u_limits) == 0:
            U = positive("u_limits", u_limits)
            u_limits = (-U, U)
        else:
            lo, hi = (finite("u_limits", v) for v in u_limits)
            if not lo < hi:
                raise ValueError(
                    f"parameter 'u_limits' must be (low, high), low < high, got {u_limits}"
                )
            u_limits = (lo, hi)
    if seed is not None and not isinstance(seed, (int, np.integer)):
        raise ValueError(f"parameter 'seed' must be an integer, got {seed!r}")
    return SampledController(
        controller,
        Ts,
        _per_signal("noise", noise),
        None if seed is None else int(seed),
        _per_signal("quantization", quantization),
        u_limits,
    )


def simulate_sampled(
    plant: ct.NonlinearIOSystem,
    controller: SampledController | ct.NonlinearIOSystem,
    t_end: float,
    x0: Any = 0.0,
    *,
    Ts: float | None = None,
    reference: ct.NonlinearIOSystem | None = None,
    controller_state: Any = 0.0,
    params: Mapping[str, Any] | None = None,
    max_step: float = 1e-3,
    plant_method: str = "rk4",
) -> ct.TimeResponseData:
    """Simulate a continuous plant under a sampled controller (module docstring).

    Signals are connected by name: every controller input must be a plant
    output or a reference output, and every plant input a controller output.

    Parameters
    ----------
    plant : control.NonlinearIOSystem
        Continuous-time plant block.
    controller : SampledController or control.NonlinearIOSystem
        From :func:`sampled`; a bare block needs ``Ts``.
    t_end : float
        Final time; it is rounded down to a whole number of samples.
    x0 : array_like
        Initial plant state.
    Ts : float, optional
        Sample period for a bare controller block.
    reference : control.NonlinearIOSystem, optional
        Stateless reference block (:mod:`robustpi.reference`), sampled with
        the measurements (without noise).
    controller_state : array_like, default 0
        Initial controller state.
    params : mapping, optional
        Namespaced parameter overrides for any of the blocks.
    max_step : float, default 1e-3
        Largest RK4 step of the plant within a sample (substeps =
        ceil(Ts/max_step)); also the output spacing.
    plant_method : {"rk4", "lsoda"}
        Plant integration between samples.

    Returns
    -------
    control.TimeResponseData
        Outputs: the plant outputs, the reference outputs, then ``u`` (the
        held, limited control); states ``<plant>_<state>`` and
        ``<ctrl>_<state>`` (the controller state held between samples).
    """
    if isinstance(controller, ct.NonlinearIOSystem):
        if Ts is None:
            raise ValueError("parameter 'Ts' is required with a bare controller block")
        controller = sampled(controller, Ts)
    elif not isinstance(controller, SampledController):
        raise ValueError(f"parameter 'controller' must be a SampledController, got {controller!r}")
    elif Ts is not None and Ts != controller.Ts:
        raise ValueError(
            f"Ts = {Ts:g} conflicts with the SampledController's Ts = {controller.Ts:g}"
        )
    if plant_method not in ("rk4", "lsoda"):
        raise ValueError(f"parameter 'plant_method' must be 'rk4' or 'lsoda', got {plant_method!r}")
    if not plant.isctime():
        raise ValueError(f"plant {plant.name} must be continuous-time")
    ctrl = controller.controller
    Ts = controller.Ts
    t_end = positive("t_end", t_end)
    max_step = positive("max_step", max_step)
    K = int(np.floor(t_end / Ts + 1e-9))
    if K < 1:
        raise ValueError(f"t_end = {t_end:g} is shorter than one sample Ts = {Ts:g}")
    sub = max(1, int(np.ceil(Ts / max_step - 1e-9)))
    h = Ts / sub

    blocks = [plant, ctrl] + ([reference] if reference is not None else [])
    P: dict[str, Any] = {}
    for b in blocks:
        P |= b.params
    P |= dict(params or {})

    u_index = connect_by_name(plant, ctrl, reference)
    ref_labels = list(reference.output_labels) if reference is not None else []
    plant_out = list(plant.output_labels)

    n, nc = plant.nstates, ctrl.nstates
    x = np.broadcast_to(np.asarray(x0, dtype=float), (n,)).astype(float).copy()
    xc = np.broadcast_to(np.asarray(controller_state, dtype=float), (nc,)).astype(float).copy()
    rng = np.random.default_rng(controller.seed)
    lo, hi = controller.u_limits if controller.u_limits is not None else (-np.inf, np.inf)
    empty = np.zeros(0)

    def f(t, xs, up):
        return np.asarray(plant.updfcn(t, xs, up, P), dtype=float).reshape(-1)

    def plant_outputs(t, xs, up):
        return np.asarray(plant.outfcn(t, xs, up, P), dtype=float).reshape(-1)

    def ref_outputs(t):
        if reference is None:
            return {}
        vals = np.asarray(reference.outfcn(t, empty, empty, P), dtype=float).reshape(-1)
        return dict(zip(ref_labels, vals, strict=True))

    def control(t, xs, xc_k, u_prev):
        ys = dict(zip(plant_out, plant_outputs(t, xs, u_prev), strict=True))
        rv = ref_outputs(t)
        meas = []
        for name in ctrl.input_labels:
            if name in ys:
                v = ys[name]
                std = controller._level(controller.noise, name)
                if std:
                    v = v + rng.normal(0.0, std)
                q = controller._level(controller.quantization, name)
                if q:
                    v = q * np.round(v / q)
            else:
                v = rv[name]
            meas.append(v)
        meas = np.asarray(meas, dtype=float)
        uc = np.asarray(ctrl.outfcn(t, xc_k, meas, P), dtype=float).reshape(-1)
        uc = np.clip(uc, lo, hi)
        rate = (
            np.asarray(ctrl.updfcn(t, xc_k, meas, P), dtype=float).reshape(-1) if nc else empty
        )
        return uc, rate

    npts = K * sub + 1
    time = np.arange(npts) * h
    time[-1] = K * Ts
    X = np.empty((n, npts))
    XC = np.empty((nc, npts))
    Y = np.empty((len(plant_out), npts))
    R = np.empty((len(ref_labels), npts))
    U = np.empty((ctrl.noutputs, npts))

    def record(i, t, xs, uc, xcv):
        up = uc[u_index]
        X[:, i] = xs
        XC[:, i] = xcv
        Y[:, i] = plant_outputs(t, xs, up)
        rv = ref_outputs(t)
        R[:, i] = [rv[k] for k in ref_labels]
        U[:, i] = uc

    scale = BLOWUP * max(1.0, float(np.max(np.abs(x), initial=0.0)))

    def blowup(t: float, xs: np.ndarray) -> float:
        """Terminal event: a finite escape stops LSODA instead of stalling it."""
        return scale - float(np.max(np.abs(xs)))

    blowup.terminal = True  # type: ignore[attr-defined]

    uc = np.zeros(ctrl.noutputs)
    for k in range(K + 1):
        tk = k * Ts
        uc, rate = control(tk, x, xc, uc[u_index])
        i0 = k * sub
        record(i0, tk, x, uc, xc)
        if k == K:
            break
        up = uc[u_index]
        if plant_method == "rk4":
            grid = tk + h * np.arange(sub + 1)
            xs = fixed_step(lambda t, xs, up=up: f(t, xs, up), grid, x, h)
            for j in range(1, sub):
                record(i0 + j, grid[j], xs[:, j], uc, xc)
            x = xs[:, -1]
        else:
            sol = solve_ivp(
                lambda t, xs, up=up: f(t, xs, up), (tk, tk + Ts), x, method="LSODA",
                t_eval=tk + h * np.arange(1, sub + 1), rtol=1e-10, atol=1e-12,
                events=blowup,
            )
            if not sol.success or sol.status == 1:
                reason = "the state diverged" if sol.status == 1 else sol.message
                raise RuntimeError(f"plant integration failed on [{tk:g}, {tk + Ts:g}]: {reason}")
            for j in range(1, sub):
                record(i0 + j, tk + j * h, sol.y[:, j - 1], uc, xc)
            x = sol.y[:, -1].copy()
        if nc:
            xc = xc + Ts * rate
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(xc))):
            raise RuntimeError(f"sampled simulation diverged at t = {tk + Ts:g} (Ts = {Ts:g})")

    outputs = np.vstack([Y, R, U])
    labels = plant_out + ref_labels + list(ctrl.output_labels)
    state_labels = [f"{plant.name}_{s}" for s in plant.state_labels] + [
        f"{ctrl.name}_{s}" for s in ctrl.state_labels
    ]
    return ct.TimeResponseData(
        time,
        outputs,
        np.vstack([X, XC]),
        None,
        output_labels=labels,
        state_labels=state_labels,
        sysname=f"{plant.name}+{ctrl.name}@Ts={Ts:g}",
        params=dict(params or {}),
        title=f"Sampled-data response, Ts = {Ts:g} s (ZOH), {plant.name} / {ctrl.name}",
        issiso=False,
    )
