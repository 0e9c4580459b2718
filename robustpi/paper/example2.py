"""Example 2 of the paper (Sec. 3.3, Figure 2): the pendulum on a DC motor.

The uncertain pendulum tracks x_r(t) = sin(t) from rest at x(0) = (0.5, 0)
(our choices: the paper gives neither) under the controller printed in
Sec. 3.3 with L = 60, kp = 5, kd = 1, M1 = 3, M2 = 2.78, for the nominal plant
and the four corners of the uncertainty box.

Plant (:func:`robustpi.plants.pendulum_dc_motor`)::

    dx1/dt = x2,  dx2/dt = (1/J)*u - (MgL/(2J))*sin(x1) + rho(t)
    1/J = 0.8 +- 0.2,  MgL/(2J) = 1 +- 0.25,  rho(t) = 1 + 0.1*sin(t/5)

Controller: the Sec. 3.3 variant of (23) exactly as printed
(:func:`robustpi.controllers.sliding_pi` with ``form="example"``),
sigma = e1 + e2, rho_l = 1 + |e2|, S_M2[z] not multiplied by rho_l and the
reference's second derivative fed forward. Gains (paper note 1):
L = 60, kp = 5, kd = 1 (k = 0.2), M1 = 3, M2 = 2.78 and
gamma(s) = sqrt(L + s^2/L^2)*arctan(s), i.e. Gamma(ARCTAN, beta0=L,
beta1=1/L^2, kappa=1/2), applied as gamma(L*sigma); r_bar = 2.7 as stated.

Choices the paper leaves open (it gives neither):

* **Reference** x_r(t) = sin(t) rad (:data:`REFERENCE`): smooth, with the
  second derivative the controller feeds forward, a swing of +-1 rad in
  which sin(x1) is far from linear, and a period (2*pi s) much shorter than
  the integral state's time constant 1/k = 5 s, so the integral cannot
  simply follow the perturbation.
* **Initial state** x(0) = (0.5, 0), z(0) = 0 (:data:`X0`): the pendulum at
  rest 0.5 rad away from x_r(0) = 0, so e1(0) = 0.5, e2(0) = -1. The offset
  makes the transient visible: sigma reaches its band within a few
  hundredths of a second, after which e1 decays like exp(-lam*t) on the
  sliding surface (lam = 1), reaching 10 % of e1(0) after ln(10) = 2.3 s,
  our reading of the paper's "close enough to the origin in about 2.25 s".
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import control as ct
import numpy as np

from .. import controllers, plants, reference, simulation, tuning
from ..gains import RobustPIGains
from ..metrics import reaching_time
from ..nonlinearities import ARCTAN, Gamma
from ..records import ExampleResult, PaperComparison
from ._output import output_dir, save_figure

__all__ = [
    "GAINS",
    "LAM",
    "RBAR",
    "B_LOW",
    "X0",
    "T_END",
    "REFERENCE",
    "system",
    "plant_cases",
    "simulate",
    "metrics",
    "figure",
    "run",
]

_RUN_SECONDS = 4
"""Usual CPU seconds of :func:`run`; ``robustpi reproduce -j N`` starts the longest first."""

_L = 60.0
GAINS = RobustPIGains(
    kp=5.0, kd=1.0, L=_L, M1=3.0, M2=2.78, gamma=Gamma(ARCTAN, beta0=_L, beta1=1 / _L**2, kappa=0.5)
)
"""The gains of Example 2 (L = 60 is not printed; paper note 1)."""

LAM = 1.0
"""sigma = e1 + e2."""

RBAR = 2.7
"""The paper's r_bar (stated, not derived; paper note 3)."""

B_LOW = 0.6
"""Lower bound of the input gain b = 1/J = 0.8 +- 0.2: in (25) the ratio of
(14b) is kd/(b*kp) (:func:`robustpi.tuning.effective_k`)."""

X0 = (0.5, 0.0)
"""Initial pendulum state (angle [rad], velocity [rad/s]); z(0) = 0."""

REFERENCE = {"amplitude": 1.0, "omega": 1.0}
"""x_r(t) = sin(t)."""

T_END = 20.0
"""Horizon [s]: about three periods of x_r."""

E1_SETTLE = 0.1
"""Fraction of |e1(0)| used for the settling time compared with "about 2.25 s"."""


def system(gains: RobustPIGains = GAINS, form: str = "example") -> ct.InterconnectedSystem:
    """The closed loop: reference sin(t), pendulum, sliding_pi of Sec. 3.3.

    Parameters
    ----------
    gains : RobustPIGains, default GAINS
        The controller's gains.
    form : {"example", "paper23"}, default "example"
        The controller of Sec. 3.3 as printed, or (23).

    Returns
    -------
    control.InterconnectedSystem
        No inputs; outputs ``x1``, ``x2``, ``r``, ``dr``, ``u``; states ``plant_x1``,
        ``plant_x2``, ``ctrl_z``; its ``uncertainty`` is the pendulum's.

    Raises
    ------
    ValueError
        If ``gains`` is not a :class:`~robustpi.RobustPIGains` or ``form`` is unknown.

    Examples
    --------
    >>> from robustpi.paper import example2
    >>> loop = example2.system()
    >>> loop.output_labels
    ['x1', 'x2', 'r', 'dr', 'u']
    >>> sorted(loop.uncertainty.vertices())
    ['plant.inv_J', 'plant.mgl_2j']
    """
    plant = plants.pendulum_dc_motor()
    ctrl = controllers.sliding_pi(
        gains, LAM, controllers.example_rho_l, form=form, reference=True
    )
    ref = reference.sinusoid(REFERENCE["amplitude"], REFERENCE["omega"], order=2)
    sys = ct.interconnect(
        [ref, plant, ctrl],
        inplist=[],
        outlist=["plant.x1", "plant.x2", "ref.r", "ref.dr", "ctrl.u"],
        outputs=["x1", "x2", "r", "dr", "u"],
        name="example2",
    )
    sys.uncertainty = plant.uncertainty
    return sys


def lumped_along(resp: ct.TimeResponseData, params: dict[str, float]) -> np.ndarray:
    """The lumped term q = (lam*e2 + f(x, t) + (b - 1)*ddx_r)/b along a simulated run.

    q is what the integral state of the Sec. 3.3 controller has to cancel
    (:func:`robustpi.tuning.estimate_rbar`, ``form="example"``); along a run,
    x1 and ddx_r = -x_r are evaluated jointly, unlike a box of operating points.

    Parameters
    ----------
    resp : control.TimeResponseData
        A response of :func:`simulate`.
    params : dict
        The plant params the run used (overrides of the nominal ones, as in
        :func:`plant_cases`).

    Returns
    -------
    numpy.ndarray
        q at each time point of ``resp``.

    Raises
    ------
    ValueError
        If ``resp`` lacks the outputs ``x1``, ``x2`` or ``dr``.

    Examples
    --------
    >>> import numpy as np
    >>> from robustpi.paper import example2
    >>> resp = example2.simulate(t_end=1.0, ntimes=201)
    >>> q = example2.lumped_along(resp, {})
    >>> q.shape, bool(np.abs(q).max() < example2.RBAR)
    ((201,), True)
    """
    plant = plants.pendulum_dc_motor()
    p = dict(plant.params) | {k: v for k, v in params.items() if k in plant.params}
    x1, x2, dr = (resp.outputs[resp.output_labels.index(s)] for s in ("x1", "x2", "dr"))
    t = resp.time
    ref = reference.sinusoid(**REFERENCE, order=2)
    ddr = np.array([ref.outfcn(tk, [], [], ref.params)[2] for tk in t])
    x = np.stack([x1, x2])
    f = np.array([plant.updfcn(tk, x[:, k], [0.0], p)[1] for k, tk in enumerate(t)])
    b = np.array([plant.updfcn(tk, x[:, k], [1.0], p)[1] for k, tk in enumerate(t)]) - f
    return (LAM * (x2 - dr) + f + (b - 1.0) * ddr) / b


def plant_cases() -> dict[str, dict[str, float]]:
    """Params overrides for the nominal plant and the four corners of the box.

    Returns
    -------
    dict
        ``{label: params}``: ``"nominal"`` (no override) and one entry per corner of
        1/J = 0.8 +- 0.2 and MgL/2J = 1 +- 0.25.

    Examples
    --------
    >>> from robustpi.paper import example2
    >>> cases = example2.plant_cases()
    >>> list(cases)[:2]
    ['nominal', '1/J=0.6, MgL/2J=0.75']
    >>> len(cases)
    5
    """
    unc = plants.pendulum_dc_motor().uncertainty
    cases: dict[str, dict[str, float]] = {"nominal": {}}
    corners = unc.vertices()
    for i in range(len(next(iter(corners.values())))):
        point = {k: float(v[i]) for k, v in corners.items()}
        label = f"1/J={point['plant.inv_J']:.2g}, MgL/2J={point['plant.mgl_2j']:.3g}"
        cases[label] = point
    return cases


def simulate(
    params: dict[str, float] | None = None,
    *,
    t_end: float = T_END,
    ntimes: int = 8001,
    form: str = "example",
    **solver: Any,
) -> ct.TimeResponseData:
    """Simulate the loop (LSODA, rtol 1e-8 unless ``solver`` says otherwise).

    The loop gain near sigma = 0 is b*kp*L*gamma'(0)*rho_l = 0.8*5*60*sqrt(60)
    ~ 1900 1/s (2300 at 1/J = 1), so RK45 defaults are useless here.

    Parameters
    ----------
    params : dict, optional
        Overrides of the loop's params (e.g. one of :func:`plant_cases`).
    t_end : float, default T_END
        Horizon [s], from x(0) = X0 and z(0) = 0.
    ntimes : int, default 8001
        Number of time points.
    form : {"example", "paper23"}, default "example"
        The controller, as in :func:`system`.
    **solver
        Overrides of the solver options, passed to :func:`robustpi.simulation.simulate`.

    Returns
    -------
    control.TimeResponseData
        Outputs ``x1``, ``x2``, ``r``, ``dr``, ``u`` at ``ntimes`` points.

    Raises
    ------
    ValueError
        If the time grid, a param override or a solver option is invalid.
    RuntimeError
        If the integration fails.

    Examples
    --------
    >>> from robustpi.paper import example2
    >>> resp = example2.simulate({"plant.inv_J": 0.6}, t_end=1.0, ntimes=201)
    >>> resp.outputs.shape
    (5, 201)
    """
    timepts = np.linspace(0.0, t_end, ntimes)
    return simulation.simulate(
        system(form=form), timepts, initial_state=[X0[0], X0[1], 0.0], params=params or {}, **solver
    )


def metrics(resp: ct.TimeResponseData, sigma_bar: float) -> dict[str, float]:
    """Transient figures of one response.

    Parameters
    ----------
    resp : control.TimeResponseData
        A response of :func:`simulate`.
    sigma_bar : float
        The bound on sigma, (16).

    Returns
    -------
    dict of str to float
        ``t_sigma``: time after which |sigma| <= sigma_bar; ``max_e1_after``:
        largest |e1| after it; ``t_e1_settle``: time after which
        |e1| <= E1_SETTLE*|e1(0)|; ``t_e1_band``: time after which
        |e1| <= sigma_bar/lam; ``max_sigma_tail`` and ``max_e1_tail``: max
        |sigma| and max |e1| over the second half of the horizon. A time is
        ``inf`` when the signal never stays inside.

    Raises
    ------
    ValueError
        If ``sigma_bar`` is not positive.

    Examples
    --------
    >>> from robustpi.paper import example2
    >>> m = example2.metrics(example2.simulate(t_end=1.0, ntimes=201), 1.1638e-3)
    >>> m["t_sigma"]          # sigma enters its band after 25 ms
    0.025
    >>> m["t_e1_settle"]      # e1 has not decayed to 10 % within 1 s
    inf
    """
    t = resp.time
    x1, x2, r, dr, _ = resp.outputs
    e1, e2 = x1 - r, x2 - dr
    sigma = LAM * e1 + e2
    t_sigma = reaching_time(t, sigma, sigma_bar, interpolate=False)
    after = t >= t_sigma
    return {
        "t_sigma": t_sigma,
        "max_e1_after": float(np.max(np.abs(e1[after]))) if after.any() else float("nan"),
        "t_e1_settle": reaching_time(t, e1, E1_SETTLE * abs(e1[0]), interpolate=False),
        "t_e1_band": reaching_time(t, e1, sigma_bar / LAM, interpolate=False),
        "max_sigma_tail": float(np.max(np.abs(sigma[t >= t[-1] / 2]))),
        "max_e1_tail": float(np.max(np.abs(e1[t >= t[-1] / 2]))),
    }


def figure(responses: dict[str, ct.TimeResponseData], sigma_bar: float):
    """Figure 2 with the bounds: e1, e2, sigma (zoom with +-sigma_bar) and u.

    Parameters
    ----------
    responses : dict of str to control.TimeResponseData
        One response per plant, by label (the nominal one labelled ``"nominal"``).
    sigma_bar : float
        The bound on sigma, (16), drawn as a band.

    Returns
    -------
    fig : matplotlib.figure.Figure
        The figure.
    ax : numpy.ndarray of matplotlib.axes.Axes
        Its four axes, top to bottom.

    Raises
    ------
    ValueError
        If ``responses`` is empty.

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> from robustpi.paper import example2
    >>> fig, ax = example2.figure({"nominal": example2.simulate(t_end=1.0, ntimes=201)}, 1.1638e-3)
    >>> len(ax)
    4
    >>> plt.close(fig)
    """
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(4, 1, figsize=(8.5, 10.5), sharex=True, constrained_layout=True)
    styles = ["k-", "C0--", "C1--", "C2-.", "C3:"]
    for (label, resp), style in zip(responses.items(), styles, strict=False):
        t = resp.time
        x1, x2, r, dr, u = resp.outputs
        e1, e2 = x1 - r, x2 - dr
        lw = 1.8 if label == "nominal" else 1.2
        ax[0].plot(t, e1, style, lw=lw, label=label)
        ax[1].plot(t, e2, style, lw=lw)
        ax[2].plot(t, LAM * e1 + e2, style, lw=lw)
        ax[3].plot(t, u, style, lw=lw)
    ax[0].set_ylabel(r"$e_1 = x_1 - x_r$ [rad]")
    ax[0].legend(loc="upper right", fontsize=8, title="plant")
    ax[0].set_title(
        "Example 2 (Fig. 2): pendulum on a DC motor, $x_r=\\sin t$, $x(0)=(0.5, 0)$, $z(0)=0$\n"
        r"controller of Sec. 3.3: $L=60,\ k_p=5,\ k_d=1,\ M_1=3,\ M_2=2.78,\ "
        r"\sigma=e_1+e_2,\ \rho_l=1+|e_2|$",
        fontsize=10,
    )
    inset = ax[0].inset_axes([0.35, 0.12, 0.38, 0.5])
    for resp, style in zip(responses.values(), styles, strict=False):
        t = resp.time
        e1 = resp.outputs[0] - resp.outputs[2]
        keep = t >= 8.0
        inset.plot(t[keep], e1[keep], style, lw=1.0)
    inset.axhspan(-sigma_bar / LAM, sigma_bar / LAM, color="C2", alpha=0.15)
    inset.set_ylim(-1.6 * sigma_bar, 1.6 * sigma_bar)
    inset.set_title(r"zoom, $t \geq 8$ s; band $\pm\bar\sigma/\lambda$", fontsize=8)
    inset.tick_params(labelsize=7)
    ax[1].set_ylabel(r"$e_2 = x_2 - \dot x_r$ [rad/s]")
    ax[1].text(0.99, 0.08, "the five plants overlap in e1 and e2: once sigma ~ 0, "
               r"$\dot e_1 = -\lambda e_1 + \sigma$ does not depend on the plant",
               transform=ax[1].transAxes, ha="right", va="bottom", fontsize=8)
    ax[2].axhspan(-sigma_bar, sigma_bar, color="C2", alpha=0.2,
                  label=rf"$\pm\bar\sigma$ = ±{sigma_bar:.4g} (16)")
    ax[2].set_ylim(-1.6 * sigma_bar, 1.6 * sigma_bar)
    ax[2].set_ylabel(r"$\sigma = e_1 + e_2$ (zoom)")
    ax[2].legend(loc="upper right", fontsize=8, title=r"$\sigma(0) = -0.5$, off scale")
    peak = max(float(np.max(np.abs(r.outputs[4]))) for r in responses.values())
    ax[3].set_ylim(-3.0, 1.0)
    ax[3].text(0.99, 0.95, f"initial peak |u| = {peak:.3g} (off scale)", transform=ax[3].transAxes,
               ha="right", va="top", fontsize=8)
    ax[3].set_ylabel("torque $u$")
    ax[3].set_xlabel("time [s]")
    for a in ax:
        a.grid(True, alpha=0.3)
    return fig, ax


def run(out_dir: Path | str = "out") -> ExampleResult:
    """Reproduce Example 2: bounds, five simulations, Figure 2, comparisons.

    Parameters
    ----------
    out_dir : pathlib.Path or str, default "out"
        Folder for ``example2_pendulum_dc_motor.png`` (created if needed).

    Returns
    -------
    ExampleResult
        The bounds of Sec. 3.1 on sigma, the transient figures at the nominal plant and the
        four corners, the figure, and the comparisons with the paper.

    Raises
    ------
    OSError
        If ``out_dir`` cannot be created or written.

    Examples
    --------
    The whole reproduction simulates five plants over 20 s (about 15 s), so it is not run
    here (``robustpi reproduce --only example2`` and the tests run it)::

        result = example2.run("out")       # out/example2_pendulum_dc_motor.png
        print(result.summary())

    The bounds it reports come first, and take no simulation:

    >>> from robustpi import tuning
    >>> from robustpi.paper import example2
    >>> print(f"{tuning.ultimate_bound(example2.GAINS, example2.RBAR):.4e}")
    1.1638e-03
    """
    out = output_dir(out_dir)
    bounds = tuning.sliding_bounds(GAINS, lam=LAM, b_low=B_LOW, lumped=RBAR)
    sigma_m = tuning.coarse_bound(GAINS, "paper")
    sigma_bar = tuning.ultimate_bound(GAINS, lumped=RBAR)
    responses = {label: simulate(p) for label, p in plant_cases().items()}
    figs = {label: metrics(resp, sigma_bar) for label, resp in responses.items()}
    tight = simulate({}, rtol=1e-10, atol=1e-12)
    sig = lambda r: LAM * (r.outputs[0] - r.outputs[2]) + r.outputs[1] - r.outputs[3]  # noqa: E731
    conv = float(np.max(np.abs(sig(tight) - sig(responses["nominal"]))))
    eq23 = metrics(simulate({}, form="paper23"), sigma_bar)
    region = {
        "x1": (-1.0 - 2 * sigma_bar, 1.0 + 2 * sigma_bar),
        "x2": (-1.0 - 2 * sigma_bar, 1.0 + 2 * sigma_bar),
        "e1": (-sigma_bar, sigma_bar),
        "e2": (-2 * sigma_bar, 2 * sigma_bar),
        "ddr": (-1.0, 1.0),
    }
    rbar_est = tuning.estimate_rbar(
        plants.pendulum_dc_motor(), LAM, controllers.example_rho_l, region,
        form="example", times=(0.0, 10 * np.pi), rbar=RBAR,
    )
    est = rbar_est["r_bar estimate"]
    cond_est = tuning.check_conditions(GAINS, b_low=B_LOW, lumped=est)

    fig, _ = figure(responses, sigma_bar)
    path = out / "example2_pendulum_dc_motor.png"
    save_figure(fig, path, dpi=120)

    comparisons = [
        PaperComparison.close("sigma_M (27), paper formula", "68e-4", 6.8e-3, sigma_m, 0.01),
        PaperComparison.close("sigma_bar, root of (16) at r_bar = 2.7", "about 1.1e-3",
                              1.1e-3, sigma_bar, 0.1),
        PaperComparison("(14) at r_bar = 2.7", "holds", bounds.ok, bounds.ok,
                        "both inequalities pass"),
    ]
    for label, m in figs.items():
        comparisons.append(PaperComparison(
            f"[{label}] time after which |sigma| <= sigma_bar", "about 2.25 s",
            m["t_sigma"], m["t_sigma"] <= 2.25, "<= 2.25 s"))
        comparisons.append(PaperComparison(
            f"[{label}] time after which |e1| <= 10% of |e1(0)|", "about 2.25 s",
            m["t_e1_settle"], abs(m["t_e1_settle"] - 2.25) <= 0.25 * 2.25,
            "within 25% of 2.25 s (our reading of 'close enough')"))
        comparisons.append(PaperComparison(
            f"[{label}] max |e1| for t >= {T_END / 2:g} s", "|e1| <= sigma_bar",
            m["max_e1_tail"], m["max_e1_tail"] <= sigma_bar / LAM, "<= sigma_bar/lam"))
    comparisons.append(PaperComparison(
        "(14b) with r_bar = sup|q| over an independent box of (x1, x2, ddx_r)",
        "not derived (2.7 stated)",
        f"r_bar ~ {est:.3g}, (14b) margin {cond_est.checks[1].margin:+.3g}", not cond_est.ok,
        "fails (an overestimate: on the trajectory x1 and ddx_r are not independent)"))
    q_peak = max(float(np.max(np.abs(lumped_along(responses[label], prm))))
                 for label, prm in plant_cases().items())
    cond_run = tuning.check_conditions(GAINS, b_low=B_LOW, lumped=q_peak)
    comparisons.append(PaperComparison(
        "(14b) with r_bar = max |q| along the five simulated runs", "not derived (2.7 stated)",
        f"r_bar ~ {q_peak:.3g}, (14b) margin {cond_run.checks[1].margin:+.3g}",
        q_peak > RBAR, "> 2.7: the stated r_bar does not bound the lumped term (paper note 3)"))
    rows = [
        f"{label:<26} {m['t_sigma']:>8.3f} {m['max_e1_after']:>12.4g} {m['t_e1_settle']:>9.3f} "
        f"{m['t_e1_band']:>9.3f} {m['max_sigma_tail']:>12.4g}"
        for label, m in figs.items()
    ]
    text = "\n".join(
        [
            "Example 2 (Sec. 3.3, Figure 2): pendulum on a DC motor",
            f"reference x_r = sin(t), x(0) = {X0}, z(0) = 0, horizon {T_END:g} s",
            "",
            str(bounds),
            "",
            f"{'plant':<26} {'t_sigma':>8} {'max|e1| aft':>12} {'t_e1 10%':>9} "
            f"{'t_e1 band':>9} {'max|s| tail':>12}",
            *rows,
            "",
            f"convergence: max |sigma(rtol 1e-8) - sigma(rtol 1e-10)| = {conv:.2e} "
            f"({conv / sigma_bar:.1e} sigma_bar), nominal plant",
            f"form (23) instead (S_M2[z] multiplied by rho_l), nominal plant: t_sigma = "
            f"{eq23['t_sigma']:.3f} s, max |sigma| tail = {eq23['max_sigma_tail']:.4g} (the "
            "forms differ only while e2 != 0, i.e. in the reaching phase)",
            "",
            str(dataclasses.replace(rbar_est, finding=(
                "the stated r_bar = 2.7 is below the sampled sup of the lumped term over the "
                "box, paper note 3; the comparisons above record it"))),
        ]
    )
    return ExampleResult(
        "Example 2: pendulum on a DC motor tracking sin(t) (Figure 2)",
        [path],
        text,
        comparisons,
        {"metrics": figs, "sigma_bar": sigma_bar, "sigma_M": sigma_m,
         "convergence": conv, "rbar_estimate": est, "metrics_form23": eq23},
    )
