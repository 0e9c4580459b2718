"""The robust PI against the controllers it would replace, continuous and sampled.

The paper's claim (Sec. 1-2): the robust PI (3) "approximately emulates a
sliding mode controller" without chattering and without "dominating [the
perturbation] by a high-gain controller". This module checks it side by side
on the three plants of the paper, each with the robust PI of its example:

* ``first_order``: plant (1) of Example 1 tracking sin(t/2)
  (:mod:`robustpi.paper.example1`: r_bar = 1.5, y_bar = 9.67e-3);
* ``pendulum``: the pendulum on a DC motor of Sec. 3.3 tracking sin(t)
  (:mod:`robustpi.paper.example2`: L = 60, sigma_bar = 1.16e-3);
* ``cascade``: the fourth-order cascade (30) with controller (32)
  (:mod:`robustpi.paper.cascade`: r_bar = 0.5, sigma_bar = 4.95e-3).

**Comparable ultimate bounds.** Every baseline acts on the same controlled
variable s (e, sigma of (24), sigma of Sec. 3.2) through the same
state-dependent gain rho_l as the robust PI (1; 1 + |e2|; rho0 + rho1*||x||)
and is tuned from the same perturbation bound r of that loop, so that its
*design* ultimate bound on |s| in continuous time is at most the robust PI's
root of (16), s_bar:

* sign SMC (2): k = 1.5*r (the textbook k > r with 50 % margin): bound 0;
* boundary layer: the same k and phi = s_bar*k/r, so its bound phi*r/k = s_bar;
* super-twisting: gains from :func:`robustpi.tuning.super_twisting_gains`
  for C = twice the bound of |dp/dt| on the sliding set (stated per plant):
  bound 0;
* twisting (pendulum only; it needs relative degree two, so it acts on e1 with
  ds/dt = e2): :func:`robustpi.tuning.twisting_gains` for the bound C
  of the e1 dynamics and 0.6 <= 1/J <= 1: bound 0;
* linear PI: kp = r/s_bar (the proportional bound r/kp equals s_bar) and
  ki = kp^2/4 (critically damped s dynamics).

For the pendulum, r is the bound that makes the baselines dominate the whole
uncertainty box: b_low*k*(1 + |e2|) > |e2| + 2.35 + 0.4*max|ddx_r| gives
r = 2.75/0.6 = 4.58 (the robust PI keeps the paper's r_bar = 2.7, paper
note 3).

**Settings.** "continuous": LSODA (rtol 1e-8) for the smooth controllers,
fixed-step forward Euler with h = 1e-4 s (2e-4 s for the cascade) for the
sign-based ones (:mod:`robustpi.discontinuous`); "1 kHz", "100 Hz" and
"20 Hz": the explicit discrete block of :func:`robustpi.digital.discretize`
(the controller's law at the sample, forward Euler of its state) behind a
zero-order hold; "implicit 1 kHz", "implicit 100 Hz", "implicit 20 Hz": its
implicit form (Acary & Brogliato's implicit discretisation,
:mod:`robustpi.digital.implicit`) with b_hat the nominal input gain (0.8 for
the pendulum, 1 otherwise); "implicit+estimate 100 Hz" (robust PI only): the
implicit form whose prediction also carries a one-step disturbance estimate,
which keeps the continuous band (``estimate_disturbance=True``). The sampled loops run through
:func:`robustpi.simulate` (the plant by RK4 with h = 1 ms between the
instants). The 20 Hz and implicit settings are run for the robust PI and the
sign SMC, the smooth and the discontinuous law whose implicit forms are the
point of the comparison (boundary layer and linear PI have implicit forms
too, :func:`robustpi.digital.discretize`, but are left out to keep the
reproduction fast; super-twisting and twisting have none). All metrics are
computed on a 1 kHz output grid, so total variations compare.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import control as ct
import numpy as np

from .. import controllers, metrics, plants, reference, simulation, tuning
from .._files import write_text
from .._pool import process_pool
from ..blockinfo import info
from ..digital import discretize
from ..discontinuous import closed_loop
from ..gains import RobustPIGains
from ..records import ExampleResult, PaperComparison
from . import cascade as cascade_example
from . import example1, example2
from ._output import output_dir, save_figure
from ._progress import report

__all__ = ["SETTINGS", "DIGITAL_SETTINGS", "DIGITAL_LABELS", "Case", "cases", "settings_of",
           "simulate_case", "table", "run"]

_RUN_SECONDS = 40
"""Usual CPU seconds of :func:`run`; ``robustpi reproduce -j N`` starts the longest first."""

SETTINGS = ("continuous", "1 kHz", "100 Hz")
"""Implementations compared for every controller."""

DIGITAL_SETTINGS = ("20 Hz", "implicit 1 kHz", "implicit 100 Hz", "implicit 20 Hz")
"""Further implementations for the controllers of :data:`DIGITAL_LABELS`."""

DIGITAL_LABELS = ("robust PI", "sign SMC (2)")
"""Controllers (label prefixes) that are also run at 20 Hz and in implicit form."""

ESTIMATE_SETTINGS = ("implicit+estimate 100 Hz",)
"""The robust PI's implicit form with the one-step disturbance estimate
(``estimate_disturbance=True`` of :func:`robustpi.digital.discretize`)."""

_TS = {"1 kHz": 1e-3, "100 Hz": 1e-2, "20 Hz": 5e-2}
RELAY_MARGIN = 1.5
"""k = RELAY_MARGIN * r for the relay-based baselines."""
HF_CUTOFF = 10.0
"""Cutoff [Hz] of the high-frequency power share (below 100 Hz's Nyquist 50 Hz)."""
DIVERGED = 1e6
"""|s| beyond which a run counts as diverged."""


@dataclass
class Case:
    """One plant with its robust PI and baselines.

    Attributes
    ----------
    key, title : str
    plant, ref : callables returning blocks (ref may return None)
    x0 : tuple
        Initial plant state (controller states start at 0).
    controllers : dict of label -> (factory, design note)
    surface : callable(resp) -> s(t)
    error : callable(resp) -> tracking/regulation error whose IAE is reported
    s_bar : float
        The robust PI's root of (16), the design bound matched.
    gains : RobustPIGains
        The robust PI's gains.
    r : float
        Perturbation bound the baselines are designed for.
    t_end, settle, step : float
        Horizon, start of the steady-state window, continuous fixed step.
    notes : list of str
    """

    key: str
    title: str
    plant: Callable[[], ct.NonlinearIOSystem]
    ref: Callable[[], ct.NonlinearIOSystem | None]
    x0: tuple
    controllers: dict[str, tuple[Callable[[], ct.NonlinearIOSystem], str]]
    surface: Callable[[Any], np.ndarray]
    error: Callable[[Any], np.ndarray]
    s_bar: float
    t_end: float
    settle: float
    step: float
    notes: list[str]
    gains: RobustPIGains | None = None
    r: float = 0.0
    b_hat: float = 1.0


def _baselines(
    r: float, s_bar: float, C: float, kw: dict[str, Any], gain_note: str = "",
    twisting: dict[str, tuple[Callable[[], ct.NonlinearIOSystem], str]] | None = None,
) -> dict[str, tuple[Callable[[], ct.NonlinearIOSystem], str]]:
    """The baselines of a case, tuned from its r and s_bar as the module docstring says.

    Sign SMC and boundary layer with k = RELAY_MARGIN*r (phi = s_bar*k/r), super-twisting
    for the bound ``C`` of |dp/dt|, ``twisting`` (where the case has one) and the linear PI
    with kp = r/s_bar, ki = kp^2/4: each a (factory, design note), the factory called with
    the case's controlled variable and gain ``kw``, the relay's note ending in ``gain_note``.
    """
    k = RELAY_MARGIN * r
    k1, k2 = tuning.super_twisting_gains(C)
    kp = r / s_bar
    return {
        "sign SMC (2)": (lambda: controllers.sign_smc(k, **kw), f"k = {k:.3g}{gain_note}"),
        "boundary layer": (lambda: controllers.boundary_layer_smc(k, s_bar * k / r, **kw),
                           f"k = {k:.3g}, phi = {s_bar * k / r:.3g}"),
        "super-twisting": (lambda: controllers.super_twisting(k1, k2, **kw),
                           f"C = {C:.3g}: k1 = {k1:.3g}, k2 = {k2:.3g}"),
        **(twisting or {}),
        "linear PI": (lambda: controllers.linear_pi(kp, kp**2 / 4, **kw),
                      f"kp = {kp:.4g}, ki = {kp**2 / 4:.4g}"),
    }


def _first_order() -> Case:
    g: RobustPIGains = example1.GAINS
    r = example1.RBAR
    s_bar = tuning.ultimate_bound(g, r)
    C = 2 * (0.125 + 0.5)  # d/dt(0.5 sin(t/4) + sin y) on e = 0, where dy/dt = dr/dt
    ctrls = {
        "robust PI (13)": (lambda: controllers.robust_pi(g, reference=True),
                           f"Example 1 gains; y_bar = {s_bar:.3g}"),
        **_baselines(r, s_bar, C, {"reference": True}),
    }
    return Case(
        "first_order", "first-order plant (1), Example 1",
        lambda: plants.first_order(example1.rho, params={"a": 0.5}),
        lambda: reference.sinusoid(1.0, 0.5), (example1.Y0,), ctrls,
        lambda resp: _sig(resp, "y") - _sig(resp, "r"),
        lambda resp: _sig(resp, "y") - _sig(resp, "r"),
        s_bar, 10.0, 5.0, 1e-4,
        [f"r = r_bar = {r} (reference derivative fed forward); twisting: n/a "
         "(e has relative degree one and de/dt is not measured)"],
        g, r,
    )


def _pendulum() -> Case:
    g = example2.GAINS
    lam = example2.LAM
    s_bar = tuning.ultimate_bound(g, example2.RBAR)
    b_low, b_high = 0.6, 1.0
    r = (2.35 + (b_high - b_low)) / b_low  # max over e2 of (|e2| + 2.75)/(0.6 (1 + |e2|))
    C = 2 * (1.25 + 0.02 + (b_high - b_low)) / b_low  # |dp/dt| on sigma = 0 near x = x_r
    C_tw = 2.35 + (b_high - b_low)  # |phi| in d2e1/dt2 = phi + b*u
    r1, r2 = tuning.twisting_gains(C_tw, b_low, b_high)

    def rho_l(sig, p):
        return 1.0 + np.abs(sig["x2"] - sig["dr"])

    kw = {"variable": "sigma", "lam": lam, "reference": True, "gain": rho_l}
    ctrls = {
        "robust PI (Sec. 3.3)": (
            lambda: controllers.sliding_pi(g, lam, controllers.example_rho_l, form="example",
                                           reference=True),
            f"Example 2 gains (L = 60); sigma_bar = {s_bar:.3g}"),
        **_baselines(r, s_bar, C, kw, ", gain 1 + |e2|", twisting={
            "twisting": (lambda: controllers.twisting(r1, r2, reference=True),
                         f"C = {C_tw:.3g}, 0.6 <= b <= 1: r1 = {r1:.3g}, r2 = {r2:.3g}")}),
    }

    slope = g.kp * g.L * float(g.gamma(1e-9) / 1e-9) * 0.8  # nominal b = 1/J = 0.8
    e2_lim = 2 / (1e-3 * slope) - 1

    def sigma(resp):
        return lam * (_sig(resp, "x1") - _sig(resp, "r")) + _sig(resp, "x2") - _sig(resp, "dr")

    return Case(
        "pendulum", "pendulum on a DC motor (Sec. 3.3), Example 2",
        lambda: plants.pendulum_dc_motor(),
        lambda: reference.sinusoid(1.0, 1.0, order=2), example2.X0, ctrls,
        sigma, lambda resp: _sig(resp, "x1") - _sig(resp, "r"),
        s_bar, 6.0, 3.0, 1e-4,
        [f"nominal plant (1/J = 0.8, MgL/2J = 1); r = 2.75/0.6 = {r:.3g} for the baselines "
         "(whole uncertainty box), the robust PI keeps the paper's r_bar = 2.7",
         f"robust PI at 1 kHz: Ts*kp*L*gamma'(0)*b*rho_l = {1e-3 * slope:.3g}*(1 + |e2|) "
         f"exceeds 2 while |e2| > {e2_lim:.3g}, so its transient chatters until e2 has "
         "decayed (compare its int u^2 with the continuous run)"],
        g, r, 0.8,
    )


def _cascade() -> Case:
    des = cascade_example.design()
    g, lams, rho = des.gains, des.lams, des.rho
    r = rho.rbar
    s_bar = des.sigma_bar
    # |dp/dt|, p = (lam2 f + lam2 d1 + d2)/rho_l: d2' <= 0.06, lam2 d1' <= 0.019,
    # lam2 f' and p*rho_l'/rho_l small near the origin; doubled
    C = 2 * (0.06 + 0.019 + 0.12) / rho.rho0 + 0.3

    def rho_l(sig, p, r0=rho.rho0, r1=rho.rho1):
        return r0 + r1 * np.sqrt(sig["x1"] ** 2 + sig["x2"] ** 2 + sig["x3"] ** 2 + sig["x4"] ** 2)

    kw = {"variable": "cascade", "lam": lams, "gain": rho_l}
    ctrls = {
        "robust PI (32)": (lambda: controllers.cascade_pi(g, lams, rho),
                           f"Sec. 3.2 example gains; sigma_bar = {s_bar:.3g}"),
        **_baselines(r, s_bar, C, kw, ", gain rho_l"),
    }

    def sigma(resp):
        x = np.stack([_sig(resp, n) for n in ("x1", "x2", "x3", "x4")])
        return cascade_example.sigma_of(lams, x)

    return Case(
        "cascade", "fourth-order cascade (30), Sec. 3.2",
        lambda: plants.cascade4(params={"kappa": cascade_example.KAPPA,
                                        "d1_amp": cascade_example.D1_BAR,
                                        "d2_amp": cascade_example.D2_BAR}),
        lambda: None, cascade_example.X0, ctrls,
        sigma, lambda resp: _sig(resp, "x1"),
        s_bar, 20.0, 10.0, 2e-4,
        [f"r = r_bar = {r} of (31); twisting: n/a (sigma has relative degree one)"],
        g, r,
    )


def _pi_slope(case: Case) -> float:
    """Small-signal gain of the robust PI's proportional path, kp*L*gamma'(0)."""
    g = case.gains
    eps = 1e-9
    return float(g.kp * g.L * g.gamma(eps) / eps)


def _sig(resp: ct.TimeResponseData, name: str) -> np.ndarray:
    return resp.y[list(resp.output_labels).index(name)]


def settings_of(label: str) -> tuple[str, ...]:
    """The settings a controller is run in (:data:`SETTINGS`, and more for the digital ones)."""
    if label.startswith("robust PI"):
        return SETTINGS + DIGITAL_SETTINGS + ESTIMATE_SETTINGS
    if label.startswith(DIGITAL_LABELS):
        return SETTINGS + DIGITAL_SETTINGS
    return SETTINGS


def cases() -> dict[str, Case]:
    """The three plants (module docstring)."""
    return {c.key: c for c in (_first_order(), _pendulum(), _cascade())}


def simulate_case(case: Case, label: str, setting: str) -> ct.TimeResponseData | None:
    """One run; None if it diverged (|s| > :data:`DIVERGED` or non-finite)."""
    factory, _ = case.controllers[label]
    ctrl = factory()
    plant, ref = case.plant(), case.ref()
    t = np.round(np.arange(0.0, case.t_end + 5e-4, 1e-3), 12)  # the 1 kHz output grid
    with np.errstate(all="ignore"):
        try:
            if setting == "continuous":
                loop = closed_loop(plant, ctrl, ref)
                x0 = list(case.x0) + [0.0] * ctrl.nstates
                if info(loop).discontinuous:
                    resp = simulation.simulate(loop, t, initial_state=x0, method="Euler",
                                               step=case.step)
                else:
                    resp = simulation.simulate(loop, t, initial_state=x0)
            else:
                form, _, rate = setting.partition(" ")
                if form not in ("implicit", "implicit+estimate"):
                    form, rate = "explicit", setting
                digital = discretize(ctrl, _TS[rate], form.partition("+")[0], b_hat=case.b_hat,
                                     estimate_disturbance=form == "implicit+estimate")
                loop = closed_loop(plant, digital, ref)
                x0 = list(case.x0) + [0.0] * digital.nstates
                resp = simulation.simulate(loop, t, initial_state=x0, method="RK4", step=1e-3)
        except RuntimeError:
            return None
    s = case.surface(resp)
    if not np.all(np.isfinite(s)) or np.max(np.abs(s)) > DIVERGED:
        return None
    return resp


_WORKER_CASES: dict[str, Case] = {}
"""The cases of a pool worker, inherited from the parent at fork (:func:`_adopt_cases`)."""


def _adopt_cases(all_cases: dict[str, Case]) -> None:
    """Pool initializer: keep the parent's cases (forked, so nothing is pickled or rebuilt)."""
    _WORKER_CASES.update(all_cases)


def _simulate_key(key: str, label: str, setting: str) -> ct.TimeResponseData | None:
    """:func:`simulate_case` by names, for a worker process (cases hold closures)."""
    return simulate_case(_WORKER_CASES[key] if key in _WORKER_CASES else cases()[key],
                         label, setting)


def _cost(case: Case, label: str, setting: str) -> float:
    """Rough run time of one (controller, setting), in plant steps of 1 ms.

    Only its order matters: the runs start longest first, so that the pool's
    workers finish together. Measured per step: a forward Euler step of a
    sign-based loop costs about 0.4 of an RK4 step of the sampled loop, one
    sample of the explicit law about 0.8, one of the implicit law (a root
    solve) about 1.3; an adaptive smooth run costs a few hundred steps.
    """
    if setting == "continuous":
        if simulation.is_discontinuous(case.controllers[label][0]()):
            return 0.4 * case.t_end / case.step
        return 300.0
    form, _, rate = setting.partition(" ")
    implicit = form in ("implicit", "implicit+estimate")
    Ts = _TS[rate if implicit else setting]
    return case.t_end / 1e-3 + (1.3 if implicit else 0.8) * case.t_end / Ts


def _jobs(all_cases: dict[str, Case]) -> list[tuple[str, str, str]]:
    """Every (plant, controller, setting) run: case by case, the costliest case first,
    and within a case the longest run first (:func:`_cost`)."""
    per_case = {key: sorted(((key, lab, st) for lab in case.controllers
                             for st in settings_of(lab)),
                            key=lambda job, c=case: -_cost(c, job[1], job[2]))
                for key, case in all_cases.items()}
    total = {key: sum(_cost(all_cases[key], lab, st) for _, lab, st in jobs)
             for key, jobs in per_case.items()}
    return [job for key in sorted(per_case, key=lambda k: -total[k]) for job in per_case[key]]


def _simulate_all(
    all_cases: dict[str, Case],
) -> Iterator[tuple[str, dict[tuple[str, str], ct.TimeResponseData | None]]]:
    """Every (plant, controller, setting) run; yields ``(case key, runs)`` per finished case.

    The runs are independent, so they go to a pool of ``os.cpu_count()`` (at most 4)
    worker processes, forked, so that the blocks' closures need no pickling and the
    workers start with the parent's imports and cases. Cases are queued one after
    another (:func:`_jobs`), so the caller turns a finished case into its tables and
    figures while the workers simulate the next. Where a pool cannot be made (no fork,
    or already inside a daemonic worker) the runs are made here, one after another.
    Each finished run is reported to :func:`robustpi.paper._progress.report`.
    """
    import multiprocessing as mp
    import os
    from concurrent.futures import as_completed

    jobs = _jobs(all_cases)
    left = {key: sum(1 for job in jobs if job[0] == key) for key in all_cases}
    runs: dict[str, dict[tuple[str, str], Any]] = {key: {} for key in all_cases}

    def finished(i: int, job: tuple[str, str, str], resp: Any) -> str | None:
        key, label, setting = job
        runs[key][(label, setting)] = resp
        left[key] -= 1
        report(i, len(jobs), f"runs ({key}: {label}, {setting})")
        return key if left[key] == 0 else None

    workers = min(os.cpu_count() or 1, 4)
    if workers > 1 and "fork" in mp.get_all_start_methods() \
            and not mp.current_process().daemon:
        # process_pool: an interrupt kills the workers at once (not after the runs left)
        with process_pool(workers, mp_context=mp.get_context("fork"),
                          initializer=_adopt_cases, initargs=(all_cases,)) as pool:
            futures = {pool.submit(_simulate_key, *job): job for job in jobs}
            for i, fut in enumerate(as_completed(futures), 1):
                key = finished(i, futures[fut], fut.result())
                if key is not None:
                    yield key, runs[key]
    else:
        for i, job in enumerate(jobs, 1):
            key = finished(i, job, simulate_case(all_cases[job[0]], job[1], job[2]))
            if key is not None:
                yield key, runs[key]


def _metrics(case: Case, resp: ct.TimeResponseData | None) -> dict[str, float]:
    if resp is None:
        return {}
    t = resp.time
    s = case.surface(resp)
    u = _sig(resp, "u")
    return {
        "bound": metrics.observed_bound(t, s, after=case.settle),
        "reach": metrics.reaching_time(t, s, band=2 * case.s_bar),
        "tv": metrics.chattering(t, u, after=case.settle),
        "hf": metrics.high_frequency_share(t, u, HF_CUTOFF, after=case.settle),
        "effort": metrics.control_effort(t, u),
        "iae": metrics.iae(t, case.error(resp)),
        "umax": float(np.max(np.abs(u))),
    }


def table(case: Case, results: dict[tuple[str, str], dict[str, float]]) -> str:
    """Markdown table of one case's metrics."""
    lines = [
        f"| controller | setting | max abs(s), t >= {case.settle:g} s | reaching 2 s_bar [s] "
        f"| TV(u) [1/s] | power > {HF_CUTOFF:g} Hz | int u^2 | IAE(e) | max abs(u) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for label in case.controllers:
        for setting in settings_of(label):
            m = results[(label, setting)]
            if not m:
                lines.append(f"| {label} | {setting} | diverged | | | | | | |")
                continue
            reach = "never" if m["reach"] > case.settle else f"{m['reach']:.3g}"
            lines.append(
                f"| {label} | {setting} | {m['bound']:.3g} | {reach} | {m['tv']:.3g} "
                f"| {m['hf']:.2%} | {m['effort']:.4g} | {m['iae']:.3g} | {m['umax']:.3g} |"
            )
    return "\n".join(lines)


def _fixed_margins(fig: Any, height: float, *, left: float, top: float, wspace: float) -> None:
    """Margins in inches (``left``, ``top``) for a grid of shared axes, and the gap between
    columns as a fraction of an axes' width (a constrained layout would cost a second draw
    of every axes, about a third of the figure's time)."""
    width = fig.get_figwidth()
    fig.subplots_adjust(left=left / width, right=1 - 0.2 / width, bottom=0.5 / height,
                        top=1 - top / height, wspace=wspace, hspace=0.12)


def _figure(case: Case, runs: dict[tuple[str, str], ct.TimeResponseData | None], window: float):
    import matplotlib.pyplot as plt

    labels = list(case.controllers)
    height = 1.9 * len(labels) + 0.8
    fig, axes = plt.subplots(len(labels), len(SETTINGS), figsize=(12, height),
                             sharex=True, sharey="row", squeeze=False)
    _fixed_margins(fig, height, left=1.0, top=0.7, wspace=0.06)
    t0, t1 = case.settle, case.settle + window
    for i, label in enumerate(labels):
        for j, setting in enumerate(SETTINGS):
            ax = axes[i, j]
            resp = runs[(label, setting)]
            if resp is None:
                ax.text(0.5, 0.5, "diverged", ha="center", va="center", transform=ax.transAxes,
                        color="C3", fontsize=12)
            else:
                keep = (resp.time >= t0) & (resp.time <= t1)
                u = _sig(resp, "u")[keep]
                ax.plot(resp.time[keep], u, color=f"C{i}", lw=0.8,
                        drawstyle="steps-post" if setting != "continuous" else "default")
                # the table's TV: per second over every t >= settle, not just this window
                tv = metrics.chattering(resp.time, _sig(resp, "u"), after=case.settle)
                ax.text(0.99, 0.95, f"TV {tv:.3g}/s", ha="right", va="top",
                        transform=ax.transAxes, fontsize=8,
                        bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})
            if i == 0:
                ax.set_title(setting)
            if j == 0:
                ax.set_ylabel(label, fontsize=8)
            ax.grid(True, alpha=0.3)
    _headroom(axes)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(f"u(t) in steady state, {case.title} (TV: per second over t >= "
                 f"{case.settle:g} s, as in the table)", fontsize=11)
    return fig


def _headroom(axes: Any, share: float = 0.4) -> None:
    """Raise each row's upper y-limit so the labels in the top corner clear the traces."""
    for row in axes:
        lo, hi = row[0].get_ylim()
        row[0].set_ylim(lo, hi + share * (hi - lo))


def _digital_figure(case: Case, runs: dict[tuple[str, str], ct.TimeResponseData | None],
                    window: float):
    """u(t), explicit beside implicit, at 1 kHz, 100 Hz and 20 Hz (:data:`DIGITAL_LABELS`)."""
    import matplotlib.pyplot as plt

    labels = [lab for lab in case.controllers if lab.startswith(DIGITAL_LABELS)]
    rates = ("1 kHz", "100 Hz", "20 Hz")
    height = 2.3 * len(labels) + 0.9
    fig, axes = plt.subplots(len(labels), 2 * len(rates), figsize=(15, height),
                             sharex=True, sharey="row", squeeze=False)
    _fixed_margins(fig, height, left=0.9, top=0.6, wspace=0.25)
    t0, t1 = case.settle, case.settle + window
    for i, label in enumerate(labels):
        for j, rate in enumerate(rates):
            for m, setting in enumerate((rate, f"implicit {rate}")):
                ax = axes[i, 2 * j + m]
                resp = runs[(label, setting)]
                if resp is None:
                    ax.text(0.5, 0.5, "diverged", ha="center", va="center",
                            transform=ax.transAxes, color="C3", fontsize=12)
                else:
                    keep = (resp.time >= t0) & (resp.time <= t1)
                    u = _sig(resp, "u")[keep]
                    ax.plot(resp.time[keep], u, color="C3" if m == 0 else "C0", lw=0.8,
                            drawstyle="steps-post")
                    tv = metrics.chattering(resp.time, _sig(resp, "u"), after=case.settle)
                    s = metrics.observed_bound(resp.time, case.surface(resp), after=case.settle)
                    ax.text(0.99, 0.95, f"TV {tv:.3g}/s\nmax|s| {s:.2g}", ha="right", va="top",
                            transform=ax.transAxes, fontsize=7,
                            bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})
                if i == 0:
                    ax.set_title(f"{'explicit' if m == 0 else 'implicit'} {rate}", fontsize=9)
                if 2 * j + m == 0:
                    ax.set_ylabel(label, fontsize=8)
                ax.grid(True, alpha=0.3)
    _headroom(axes, 0.6)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(f"u(t), explicit vs implicit discretisation, {case.title} (TV and max|s| "
                 f"over t >= {case.settle:g} s, as in the table)", fontsize=11)
    return fig


def _case_report(case: Case, runs: dict[tuple[str, str], ct.TimeResponseData | None],
                 out: Path) -> tuple[list[str], list[Path], list[PaperComparison], dict[str, Any]]:
    """One case's section of comparison.md, its two figures, comparisons and data."""
    runs = {(lab, st): runs[(lab, st)] for lab in case.controllers for st in settings_of(lab)}
    sections: list[str] = []
    figures: list[Path] = []
    comparisons: list[PaperComparison] = []
    data: dict[str, Any] = {}
    results = {key: _metrics(case, resp) for key, resp in runs.items()}
    data[case.key] = results
    sections += [f"## {case.title}", "", f"s_bar = {case.s_bar:.4g}.", ""]
    sections += [f"- {lab}: {note}" for lab, (_, note) in case.controllers.items()]
    sections += [f"- {n}" for n in case.notes] + ["", table(case, results), ""]
    fig = _figure(case, runs, window=0.5)
    path = out / f"comparison_u_{case.key}.png"
    save_figure(fig, path, dpi=110)
    figures.append(path)
    sections += [f"![u(t), {case.title}]({path.name})", ""]
    fig = _digital_figure(case, runs, window=1.0)
    path = out / f"comparison_implicit_{case.key}.png"
    save_figure(fig, path, dpi=100)
    figures.append(path)
    sections += [f"![u(t), explicit vs implicit, {case.title}]({path.name})", ""]

    pi_label = next(iter(case.controllers))
    pi = results[(pi_label, "continuous")]
    relay = results[("sign SMC (2)", "continuous")]
    if pi and relay:
        comparisons.append(PaperComparison(
            f"{case.key}: TV(u) robust PI / sign SMC, continuous",
            "robust PI 'without chattering' (Sec. 1)", pi["tv"] / relay["tv"],
            pi["tv"] / relay["tv"] < 1e-2, "< 1 %"))
    slope = _pi_slope(case)
    kp_lin = case.r / case.s_bar
    lin = results[("linear PI", "continuous")]
    if pi and lin:
        comparisons.append(PaperComparison(
            f"{case.key}: peak |u|, robust PI / linear PI of equal design bound",
            "'without needing to dominate it by a high-gain controller' (Sec. 1)",
            pi["umax"] / lin["umax"], pi["umax"] < lin["umax"], "< 1"))
    if pi:
        comparisons.append(PaperComparison(
            f"{case.key}: robust PI max |s| after {case.settle:g} s, continuous",
            f"|s| <= s_bar = {case.s_bar:.3g} (16)", pi["bound"],
            pi["bound"] <= case.s_bar, "<= s_bar"))
    for rate in ("100 Hz", "20 Hz"):
        exp, imp = results[(pi_label, rate)], results[(pi_label, f"implicit {rate}")]
        if imp:
            comparisons.append(PaperComparison(
                f"{case.key}: robust PI TV(u), implicit {rate}",
                "no chattering when sampled (implicit form, robustpi.digital)", imp["tv"],
                imp["tv"] < 1.0, "< 1 /s"))
        if exp and imp:
            ratio = imp["tv"] / exp["tv"]
            if _TS[rate] * slope * case.b_hat < 2:  # the explicit form is stable here
                comparisons.append(PaperComparison(
                    f"{case.key}: robust PI TV(u) implicit / explicit, {rate}",
                    "Ts*slope*b < 2: both forms stable, they agree to O(Ts)", ratio,
                    abs(ratio - 1) < 0.05, "within 5 %"))
            else:
                comparisons.append(PaperComparison(
                    f"{case.key}: robust PI TV(u) implicit / explicit, {rate}",
                    "Ts*slope*b >= 2: the implicit form removes the numerical chattering "
                    "(Acary & Brogliato 2010)", ratio, ratio < 0.01, "< 1 %"))
    est = results[(pi_label, "implicit+estimate 100 Hz")]
    if est:
        comparisons.append(PaperComparison(
            f"{case.key}: robust PI max |s| after {case.settle:g} s, implicit+estimate 100 Hz",
            f"|s| <= 2 s_bar = {2 * case.s_bar:.3g} when sampled", est["bound"],
            est["bound"] <= 2 * case.s_bar, "<= 2 s_bar"))
    relay_i = results[("sign SMC (2)", "implicit 100 Hz")]
    relay_e = results[("sign SMC (2)", "100 Hz")]
    if relay_i and relay_e:
        comparisons.append(PaperComparison(
            f"{case.key}: sign SMC TV(u) implicit / explicit, 100 Hz",
            "the implicit relay does not chatter (Acary & Brogliato 2010)",
            relay_i["tv"] / relay_e["tv"], relay_i["tv"] < 0.05 * relay_e["tv"], "< 5 %"))
    sampled_bounds = ", ".join(
        f"{st}: {results[(pi_label, st)]['bound']:.3g}" if results[(pi_label, st)]
        else f"{st}: diverged" for st in settings_of(pi_label)[1:])
    sections += [
        f"Robust PI small-signal slope kp*L*gamma'(0) = {slope:.4g} 1/s against the "
        f"linear PI's kp = r/s_bar = {kp_lin:.4g} for the same design bound: the robust "
        "PI is bounded in amplitude (|u| <= kp*M1 + M2, times rho_l), but near s = 0 its "
        "slope is of the same order as that of the high-gain linear law, so sampled at Ts "
        "it needs about Ts*slope*b < 2 (necessary, not sufficient) to stay in its linear "
        f"region. Its max |s| when sampled: {sampled_bounds} (s_bar = {case.s_bar:.3g}). "
        "The implicit form evaluates S_M1[gamma(L*s)] at the value s_{k+1} predicted by "
        "the nominal model (robustpi.digital.implicit): it is stable for b < 2*b_hat at "
        "any Ts and its u does not chatter, but s still moves by about Ts*b*|S_M2[z] + p| "
        "over a sample, so its band grows linearly with Ts; with the one-step disturbance "
        "estimate (implicit+estimate) the band is back near the continuous one.",
        "",
    ]
    data[case.key + ".slope"] = slope
    return sections, figures, comparisons, data


def run(out_dir: Path | str = "out") -> ExampleResult:
    """Simulate every case, controller and setting; write figures and out/comparison.md."""
    out = output_dir(out_dir)
    sections = [
        "# Robust PI versus sliding-mode and linear baselines",
        "",
        "Generated by `examples/comparison.py` (`robustpi.paper.comparison`). s is the "
        "controlled variable (e, sigma of (24), sigma of Sec. 3.2); s_bar is the robust PI's "
        "root of (16), the design ultimate bound every baseline is tuned to match or beat "
        "(module docstring: relays k = 1.5 r; boundary layer phi = s_bar k / r; linear PI "
        "kp = r / s_bar, ki = kp^2/4; super-twisting/twisting from their sufficient "
        "conditions). TV(u) is the total variation of u per second and the power share is "
        "that of u above 10 Hz, both over the steady-state window; the continuous "
        "sign-based runs use fixed-step Euler (h = 1e-4 s, cascade 2e-4 s), so their TV "
        "is ~2k/h and grows without bound as h -> 0.",
        "",
    ]
    all_cases = cases()
    parts = {key: _case_report(all_cases[key], runs, out)
             for key, runs in _simulate_all(all_cases)}
    figures: list[Path] = []
    data: dict[str, Any] = {}
    comparisons: list[PaperComparison] = []
    for key in all_cases:  # the report in case order, whatever order the cases finish in
        text, figs, comps, values = parts[key]
        sections += text
        figures += figs
        comparisons += comps
        data |= values
    text = "\n".join(sections)
    md = out / "comparison.md"
    write_text(md, text + "\n")  # atomically
    return ExampleResult(
        "Robust PI vs sign SMC, boundary layer, super-twisting, twisting and linear PI",
        figures, text, comparisons, data | {"markdown": md},
    )
