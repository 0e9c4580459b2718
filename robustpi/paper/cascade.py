"""The fourth-order cascade of Sec. 3.2 (Proposition 4), simulated.

The paper gives no numerical example for this section: no f, d_i, lam or
gains, and no figure. This module makes one and checks the section's claims:

* plant (30) with f(x) = kappa*(0.6 sin x1 + 0.8 sin x3), kappa = 0.02
  (so |f| <= kappa*||x||), d1 = 0.02 sin(t/2) and d2 = 0.5(0.6 + 0.4 cos(0.3 t));
* lam from :func:`robustpi.tuning.design_lambdas`, the largest (35) margin;
* rho_l and r_bar = 0.5 from :func:`robustpi.tuning.cascade_rho` (cancelling
  K_lam x, paper note 6), gains meeting (14) with that r_bar;
* the bounds: sigma_bar (16), the guaranteed sigma bound (any admissible
  disturbance), and the q bound of :func:`robustpi.tuning.reduced_ultimate_bound`.

(35) certifies only small growth bounds: with Q = I no lam gives
kappa_max above about 0.0328, hence kappa = 0.02 here.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import control as ct
import numpy as np

from .. import controllers, plants, simulation, tuning
from ..gains import RobustPIGains
from ..nonlinearities import ARCTAN, Gamma
from ..records import ExampleResult, PaperComparison
from ..tuning.chain import CascadeRho
from ._output import output_dir, save_figure, sigma_bands

__all__ = [
    "KAPPA",
    "D1_BAR",
    "D2_BAR",
    "RBAR",
    "GAINS",
    "X0",
    "T_END",
    "CascadeDesign",
    "design",
    "system",
    "simulate",
    "sigma_of",
    "figure",
    "switching_d2_case",
    "constant_d1_case",
    "claims_figure",
    "run",
]

_RUN_SECONDS = 4
"""Usual CPU seconds of :func:`run`; ``robustpi reproduce -j N`` starts the longest first."""

KAPPA = 0.02
"""Growth bound of the example f (default of :func:`robustpi.plants.cascade4`)."""

D1_BAR = 0.02
"""Bound on |d1| (d1 = 0.02 sin(t/2))."""

D2_BAR = 0.5
"""Bound on |d2| (d2 = 0.5(0.6 + 0.4 cos(0.3 t)))."""

RBAR = 0.5
"""The lumped bound r_bar of (31) (the paper's 1/k with k = 2)."""

GAINS = RobustPIGains(kp=2.0, kd=0.4, L=50.0, M1=2.0, M2=1.2, gamma=Gamma(ARCTAN, 1.0, 1.0, 0.5))
"""Robust PI gains; (14) holds with r_bar = 0.5 (margins +2.30 and +0.69)."""

X0 = (3.0, -1.0, -2.0, 1.0)
"""Initial state x(0); ||q(0)|| = 3.74 lies outside the q bound."""

T_END = 60.0
"""Horizon [s]: the slowest pole of the designed A_lam is about -0.48."""

SETTLE = 40.0
"""Start of the window in which the ultimate bounds are checked [s]."""


@dataclass(frozen=True)
class CascadeDesign:
    """The designed sliding surface, gain rho_l and the bounds of Sec. 3.2.

    Made by :func:`design`; a plain record of its results.

    Parameters
    ----------
    lams : numpy.ndarray
        lambda = (lam1, lam2, lam3) of sigma = x4 + lam1 x1 + lam2 x2 + lam3 x3, shape (3,).
    rho : robustpi.tuning.CascadeRho
        rho_l = rho0 + rho1*||x|| of (31), and the r_bar it gives.
    gains : RobustPIGains
        The robust PI gains.
    lyapunov : Report
        (35)/(35') of :func:`robustpi.tuning.lyapunov_check`.
    conditions : Report
        (14) at r_bar = rho.rbar.
    sigma_bar : float
        Root of (16) (holds when p settles, Proposition 1's P1 class).
    sigma_guaranteed : float
        :func:`robustpi.tuning.guaranteed_bound`, for any |p| <= r_bar.
    q_bar : float
        Ultimate bound on ||q|| with sigma_guaranteed in c0.
    x_bar : float
        sqrt(1 + ||lam||^2)*q_bar + sigma_guaranteed, the x_bar of Prop. 4.

    Raises
    ------
    dataclasses.FrozenInstanceError
        On assignment to a field (the record is frozen).

    Examples
    --------
    >>> from robustpi.paper import cascade
    >>> des = cascade.design()
    >>> bool(des.lyapunov), bool(des.conditions)
    (True, True)
    >>> print(f"sigma_bar = {des.sigma_bar:.3e}, q_bar = {des.q_bar:.3f}")
    sigma_bar = 4.951e-03, q_bar = 2.497
    """

    lams: np.ndarray
    rho: CascadeRho
    gains: RobustPIGains
    lyapunov: tuning.Report
    conditions: tuning.Report
    sigma_bar: float
    sigma_guaranteed: float
    q_bar: float
    x_bar: float


def _lambdas(kappa: Any) -> np.ndarray:
    """:func:`robustpi.tuning.design_lambdas` of ``kappa``, searched once per kappa.

    The search (a few thousand Lyapunov solves) depends on kappa only, and the
    reproduction designs with the same kappa six times; each call gets its own copy.
    Anything but a plain number goes straight to ``design_lambdas`` (and its checks).
    """
    if isinstance(kappa, bool) or not isinstance(kappa, (int, float)):
        return tuning.design_lambdas(kappa)
    return _searched_lambdas(float(kappa)).copy()


@lru_cache(maxsize=8)
def _searched_lambdas(kappa: float) -> np.ndarray:
    return tuning.design_lambdas(kappa)


def design(
    kappa: float = KAPPA,
    d1_bar: float = D1_BAR,
    d2_bar: float = D2_BAR,
    gains: RobustPIGains = GAINS,
    rbar: float = RBAR,
    form: str = "cancel",
) -> CascadeDesign:
    """Design lam ((35), largest margin), rho_l ((31)) and compute the bounds.

    Parameters
    ----------
    kappa : float, default KAPPA
        Growth bound of f, ``|f(x)| <= kappa*||x||``.
    d1_bar : float, default D1_BAR
        Bound on ``|d1|``.
    d2_bar : float, default D2_BAR
        Bound on ``|d2|``.
    gains : RobustPIGains, default GAINS
        The robust PI gains.
    rbar : float, default RBAR
        The lumped bound r_bar of (31).
    form : {"cancel", "printed"}, default "cancel"
        rho_l for the controller that cancels K_lam x (paper note 6), or for (32) as
        printed.

    Returns
    -------
    CascadeDesign
        lambda, rho_l, the reports of (35) and (14), and the bounds.

    Raises
    ------
    ValueError
        If a bound is negative or not finite, or ``form`` is unknown.

    Examples
    --------
    >>> import numpy as np
    >>> from robustpi.paper import cascade
    >>> des = cascade.design()
    >>> print(np.round(des.lams, 3))
    [0.844 1.91  1.613]
    >>> print(f"rho_l = {des.rho.rho0:.4f} + {des.rho.rho1:.4f}*||x||")
    rho_l = 1.0764 + 0.0764*||x||
    """
    lams = _lambdas(kappa)
    rho = tuning.cascade_rho(lams, kappa, d1_bar, d2_bar, rbar=rbar, form=form)
    lyap = tuning.lyapunov_check(lams, kappa)
    cond = tuning.check_conditions(gains, rho.rbar)
    sigma_bar = tuning.ultimate_bound(gains, rho.rbar)
    sigma_g = tuning.guaranteed_bound(gains, rho.rbar)
    q_bar = tuning.reduced_ultimate_bound(lams, kappa, d1_bar, sigma_g)
    x_bar = float(np.sqrt(1.0 + lams @ lams)) * q_bar + sigma_g
    return CascadeDesign(lams, rho, gains, lyap, cond, sigma_bar, sigma_g, q_bar, x_bar)


def system(
    des: CascadeDesign,
    *,
    f: Any = None,
    d1: Any = None,
    d2: Any = None,
    params: dict[str, Any] | None = None,
    form: str = "cancel",
) -> ct.InterconnectedSystem:
    """Closed loop of plant (30) and controller (32) (``form``, see cascade_pi).

    Parameters
    ----------
    des : CascadeDesign
        The design (:func:`design`).
    f : callable, optional
        f(x, p) of (30); default the example f of :func:`robustpi.plants.cascade4`.
    d1 : callable, optional
        d1(t, p); default 0.02 sin(t/2).
    d2 : callable, optional
        d2(t, p); default 0.5(0.6 + 0.4 cos(0.3 t)).
    params : dict, optional
        Overrides of the plant params (``kappa``, ``d1_amp``, ``d2_amp``).
    form : {"cancel", "printed"}, default "cancel"
        The controller, as in :func:`robustpi.controllers.cascade_pi`.

    Returns
    -------
    control.InterconnectedSystem
        No inputs; outputs ``x1``..``x4`` and ``u``; states ``plant_x1``..``plant_x4``,
        ``ctrl_z``.

    Raises
    ------
    ValueError
        If ``form`` is unknown or a param is invalid.

    Examples
    --------
    >>> from robustpi.paper import cascade
    >>> loop = cascade.system(cascade.design())
    >>> loop.output_labels
    ['x1', 'x2', 'x3', 'x4', 'u']
    """
    values = {"kappa": KAPPA, "d1_amp": D1_BAR, "d2_amp": D2_BAR} | dict(params or {})
    plant = plants.cascade4(f, d1, d2, params=values)
    ctrl = controllers.cascade_pi(des.gains, des.lams, des.rho, form=form)
    names = ["x1", "x2", "x3", "x4"]
    return ct.interconnect(
        [plant, ctrl],
        inplist=[],
        outlist=[f"plant.{n}" for n in names] + ["ctrl.u"],
        outputs=names + ["u"],
        name="cascade",
    )


def simulate(
    sys: ct.InterconnectedSystem,
    x0: Any = X0,
    t_end: float = T_END,
    ntimes: int = 6001,
    **solver: Any,
) -> ct.TimeResponseData:
    """Simulate from x(0) = ``x0``, z(0) = 0 (LSODA, rtol 1e-8 by default).

    The sigma loop gain near sigma = 0 is kp*L*gamma'(0)*rho_l(x), 100/s and
    more: stiff, so :func:`robustpi.simulation.simulate` with LSODA.

    Parameters
    ----------
    sys : control.InterconnectedSystem
        A loop of :func:`system`.
    x0 : sequence of float, default X0
        The plant's initial state (x1, x2, x3, x4).
    t_end : float, default T_END
        Horizon [s].
    ntimes : int, default 6001
        Number of time points.
    **solver
        Overrides of the solver options, passed to :func:`robustpi.simulation.simulate`.

    Returns
    -------
    control.TimeResponseData
        Outputs ``x1``..``x4``, ``u`` at ``ntimes`` points.

    Raises
    ------
    ValueError
        If the time grid, ``x0`` or a solver option is invalid.
    RuntimeError
        If the integration fails.

    Examples
    --------
    >>> from robustpi.paper import cascade
    >>> resp = cascade.simulate(cascade.system(cascade.design()), t_end=2.0, ntimes=201)
    >>> resp.outputs.shape
    (5, 201)
    """
    return simulation.simulate(
        sys, np.linspace(0.0, t_end, ntimes), initial_state=list(x0) + [0.0], **solver
    )


def sigma_of(lams: Any, x: np.ndarray) -> np.ndarray:
    """sigma = x4 + lam1 x1 + lam2 x2 + lam3 x3 for x of shape (4, N).

    Parameters
    ----------
    lams : array_like
        lambda, shape (3,).
    x : numpy.ndarray
        States, shape (4, N) (or (4,)).

    Returns
    -------
    numpy.ndarray
        sigma, shape (N,) (or a scalar array).

    Raises
    ------
    IndexError
        If ``x`` has fewer than four rows.

    Examples
    --------
    >>> import numpy as np
    >>> from robustpi.paper import cascade
    >>> cascade.sigma_of([1.0, 2.0, 3.0], np.array([[1.0, 0.0], [1.0, 0.0], [1.0, 0.0],
    ...                                             [1.0, 2.0]]))
    array([7., 2.])
    """
    return x[3] + np.asarray(lams) @ x[:3]


def figure(resp: ct.TimeResponseData, des: CascadeDesign):
    """x1..x4; sigma with ±sigma_bar; u; ||q|| against the q bound (log scale).

    Parameters
    ----------
    resp : control.TimeResponseData
        A response of :func:`simulate`.
    des : CascadeDesign
        The design the loop used (for lambda and the bounds).

    Returns
    -------
    fig : matplotlib.figure.Figure
        The figure.
    ax : numpy.ndarray of matplotlib.axes.Axes
        Its four axes, top to bottom.

    Raises
    ------
    ValueError
        If ``resp`` has fewer than five outputs.

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> from robustpi.paper import cascade
    >>> des = cascade.design()
    >>> resp = cascade.simulate(cascade.system(des), t_end=2.0, ntimes=201)
    >>> fig, ax = cascade.figure(resp, des)
    >>> len(ax)
    4
    >>> plt.close(fig)
    """
    import matplotlib.pyplot as plt

    t = resp.time
    x = resp.outputs[:4]
    u = resp.outputs[4]
    sig = sigma_of(des.lams, x)
    qn = np.linalg.norm(x[:3], axis=0)
    fig, ax = plt.subplots(4, 1, figsize=(8.5, 10.5), sharex=True, constrained_layout=True)
    for i in range(4):
        ax[0].plot(t, x[i], lw=1.3, label=f"$x_{i + 1}$")
    ax[0].set_ylabel("state $x$")
    ax[0].legend(loc="upper right", ncol=4)
    lam_txt = ", ".join(f"{v:.3g}" for v in des.lams)
    ax[0].set_title(
        "Cascade (30) with controller (32) + $K_\\lambda x$ cancellation; "
        f"$\\kappa$ = {KAPPA:g}, $\\lambda$ = ({lam_txt})\n"
        f"$k_p$={des.gains.kp:g}, $k_d$={des.gains.kd:g}, $L$={des.gains.L:g}, "
        f"$M_1$={des.gains.M1:g}, $M_2$={des.gains.M2:g}, "
        f"$\\bar r$={des.rho.rbar:g}, $\\rho_l$ = {des.rho.rho0:.3g} + "
        f"{des.rho.rho1:.3g}$\\|x\\|$, $x(0)$ = {tuple(float(v) for v in x[:, 0])}",
        fontsize=9.5,
    )
    sb, sg = des.sigma_bar, des.sigma_guaranteed
    sigma_bands(ax[1], sb, sg)
    ax[1].plot(t, sig, "C0", lw=1.0, label=r"$\sigma$")
    ax[1].set_ylim(-1.6 * sg, 2.5 * sg)
    ax[1].set_ylabel(r"$\sigma$ (zoom)")
    ax[1].legend(loc="upper right", ncol=3, fontsize=8.5,
                 title=rf"$\sigma(0)$ = {sig[0]:.2f}, off scale", title_fontsize=8.5)
    ax[2].plot(t, u, "C3", lw=1.2)
    ax[2].set_ylabel("control $u$")
    ax[3].semilogy(t, qn, "C0", lw=1.3, label=r"$\|q\|$, $q = (x_1, x_2, x_3)$")
    ax[3].axhline(des.q_bar, color="C3", ls="--", lw=1.2,
                  label=f"ultimate bound {des.q_bar:.3g} (Lyapunov, Q = I)")
    ax[3].axvspan(SETTLE, t[-1], color="gray", alpha=0.1, label="window checked")
    ax[3].set_ylabel(r"$\|q\|$")
    ax[3].set_xlabel("time [s]")
    ax[3].legend(loc="center right", fontsize=8.5)
    for a in ax:
        a.grid(True, alpha=0.3, which="both")
    return fig, ax

SWITCH_SHARPNESS = 20.0
"""d2 = d2_bar*tanh(20 sin(t/4)) in :func:`switching_d2_case`: a 0.2 s switch
every 4*pi s."""


def switching_d2_case(
    t_end: float = T_END, ntimes: int = 6001
) -> tuple[CascadeDesign, ct.TimeResponseData]:
    """d1 = 0 and d2 switching between -d2_bar and +d2_bar (admissible: |d2| <= d2_bar).

    Between switches z converges to -p; right after a switch S_M2[z] + p is
    about 2*r_bar, so sigma leaves the (16) band until z catches up (a few
    1/(kd*rho_l) seconds) while staying inside the guaranteed bound.

    Parameters
    ----------
    t_end : float, default T_END
        Horizon [s], from x(0) = (0.5, 0, 0, 0).
    ntimes : int, default 6001
        Number of time points.

    Returns
    -------
    des : CascadeDesign
        The design, for d1_bar = 0.
    resp : control.TimeResponseData
        The response.

    Raises
    ------
    ValueError
        If the time grid is invalid.
    RuntimeError
        If the integration fails.

    Examples
    --------
    >>> from robustpi.paper import cascade
    >>> des, resp = cascade.switching_d2_case(t_end=2.0, ntimes=201)
    >>> resp.outputs.shape
    (5, 201)
    """
    des = design(d1_bar=0.0)
    sys = system(
        des,
        d1=lambda t, p: 0.0,
        d2=lambda t, p: p["d2_amp"] * np.tanh(SWITCH_SHARPNESS * np.sin(0.25 * t)),
        params={"d1_amp": 0.0},
    )
    return des, simulate(sys, x0=(0.5, 0.0, 0.0, 0.0), t_end=t_end, ntimes=ntimes)


def constant_d1_case(
    L: float, d1: float, t_end: float = T_END, ntimes: int = 3001
) -> tuple[CascadeDesign, ct.TimeResponseData]:
    """Constant d1 = ``d1`` (d2 the default), gains :data:`GAINS` with this L.

    At any equilibrium of (30), x2 = x4 = 0 and x3 = -(f(x) + d1), so
    ||x|| >= |x3| >= d1 - kappa*||x||: ||x|| >= d1/(1 + kappa) whatever lam
    and L. Prop. 4's "x_bar as small as needed" therefore needs d1 = 0 (the
    perturbation matched with u); then the bounds scale with sigma_bar ~ 1/L.

    Parameters
    ----------
    L : float
        The gain L of gamma(L*sigma).
    d1 : float
        The constant d1.
    t_end : float, default T_END
        Horizon [s], from x(0) = X0.
    ntimes : int, default 3001
        Number of time points.

    Returns
    -------
    des : CascadeDesign
        The design for these L and d1.
    resp : control.TimeResponseData
        The response.

    Raises
    ------
    ValueError
        If ``L`` is not positive or ``d1`` is negative.
    RuntimeError
        If the integration fails.

    Examples
    --------
    >>> from robustpi.paper import cascade
    >>> des, resp = cascade.constant_d1_case(50.0, 0.02, t_end=2.0, ntimes=201)
    >>> des.gains.L
    50.0
    """
    des = design(gains=GAINS.replace(L=L), d1_bar=d1)
    sys = system(des, d1=lambda t, p: p["d1_amp"], params={"d1_amp": d1})
    return des, simulate(sys, t_end=t_end, ntimes=ntimes)


def claims_figure(switching, floors):
    """Where Prop. 4's wording needs care: switching d2, and constant d1.

    Parameters
    ----------
    switching : tuple of (CascadeDesign, control.TimeResponseData)
        The result of :func:`switching_d2_case`.
    floors : dict
        Maps (L, d1) to a :func:`constant_d1_case` result.

    Returns
    -------
    fig : matplotlib.figure.Figure
        The figure.
    ax : numpy.ndarray of matplotlib.axes.Axes
        Its two axes: sigma under switching d2, and ``||x||`` under constant d1.

    Raises
    ------
    ValueError
        If ``switching`` is not a (design, response) pair.

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> from robustpi.paper import cascade
    >>> switching = cascade.switching_d2_case(t_end=6.0, ntimes=301)
    >>> floors = {(50.0, 0.02): cascade.constant_d1_case(50.0, 0.02, t_end=6.0, ntimes=301)}
    >>> fig, ax = cascade.claims_figure(switching, floors)
    >>> len(ax)
    2
    >>> plt.close(fig)
    """
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(8.5, 7.5), constrained_layout=True)
    des, resp = switching
    t = resp.time
    sig = sigma_of(des.lams, resp.outputs[:4])
    sb, sg = des.sigma_bar, des.sigma_guaranteed
    sigma_bands(ax[0], sb, sg)
    ax[0].plot(t, sig, "C0", lw=1.0, label=r"$\sigma$")
    d2 = np.tanh(SWITCH_SHARPNESS * np.sin(0.25 * t))
    ax[0].plot(t, 0.5 * sb * d2, "k:", lw=0.9, label=r"$d_2/\bar d_2$ (scaled)")
    ax[0].set_ylim(-1.35 * sg, 1.35 * sg)
    ax[0].set_xlim(5, t[-1])
    ax[0].set_ylabel(r"$\sigma$")
    ax[0].set_title(
        r"$d_1 = 0$, $d_2 = \bar d_2\tanh(20\sin(t/4))$: (16) is exceeded after each switch",
        fontsize=10,
    )
    ax[0].legend(loc="upper left", ncol=2, fontsize=8.5)
    styles = {0: "-", 1: "--"}
    for k, ((L, d1), (_, r)) in enumerate(sorted(floors.items(), key=lambda kv: kv[0])):
        xn = np.linalg.norm(r.outputs[:4], axis=0)
        ax[1].semilogy(r.time, xn, color=f"C{k}", ls=styles[int(d1 == 0)],
                       lw=3.0 if (L < 100 and d1 > 0) else 1.3,
                       label=f"L = {L:g}, $d_1$ = {d1:g}")
    d1s = [d1 for (_, d1) in floors if d1 > 0]
    if d1s:
        floor = max(d1s) / (1.0 + KAPPA)
        ax[1].axhline(floor, color="k", lw=1.0, ls=":",
                      label=rf"$d_1/(1+\kappa)$ = {floor:.3g}: floor for any $\lambda$, $L$")
    ax[1].set_ylim(bottom=3e-5)
    ax[1].set_xlabel("time [s]")
    ax[1].set_ylabel(r"$\|x\|$")
    ax[1].set_title(r"constant $d_1$: $\|x\|$ cannot be made small by $L$ (nor $\lambda$); "
                    r"the two $d_1 = 0.02$ curves coincide", fontsize=10)
    ax[1].legend(loc="upper right", fontsize=8.5)
    for a in ax:
        a.grid(True, alpha=0.3, which="both")
    return fig, ax


def run(out_dir: Path | str = "out") -> ExampleResult:
    """Design, simulate, plot and check the Sec. 3.2 cascade (Proposition 4).

    Parameters
    ----------
    out_dir : pathlib.Path or str, default "out"
        Folder for ``cascade_prop4.png`` and ``cascade_claims.png`` (created if needed).

    Returns
    -------
    ExampleResult
        The design reports, the figures and the checks of the section's claims.

    Raises
    ------
    OSError
        If ``out_dir`` cannot be created or written.

    Examples
    --------
    The whole reproduction runs several 60 s simulations (about 12 s), so it is not run
    here (``robustpi reproduce --only cascade`` and the tests run it)::

        result = cascade.run("out")        # out/cascade_prop4.png, out/cascade_claims.png
        print(result.summary())

    Its design step alone:

    >>> from robustpi.paper import cascade
    >>> print(f"(35) margin: {cascade.design().lyapunov['margin']:+.4f}")
    (35) margin: +0.0128
    """
    out = output_dir(out_dir)
    des = design()
    sys = system(des)
    resp = simulate(sys)
    tight = simulate(sys, rtol=1e-11, atol=1e-13)
    path = out / "cascade_prop4.png"
    save_figure(figure(resp, des)[0], path, dpi=130)
    switching = switching_d2_case()
    floors = {(L, d1): constant_d1_case(L, d1) for L in (50.0, 500.0) for d1 in (D1_BAR, 0.0)}
    path2 = out / "cascade_claims.png"
    save_figure(claims_figure(switching, floors)[0], path2, dpi=130)
    found = _measure(des, resp, tight, switching, floors)
    return ExampleResult(
        "Sec. 3.2: fourth-order cascade, Proposition 4",
        [path, path2],
        _report_text(found),
        _comparisons(found),
        _values(found),
    )


@dataclass(frozen=True)
class _Findings:
    """What :func:`run` measured: the main loop, the switching d2 and the constant d1 cases."""

    des: CascadeDesign
    sig_late: float
    q_late: float
    x_late: float
    u_max: float
    deviation: float
    sup_kappa: float
    switching: CascadeDesign
    s_peak: float
    floor_late: dict[tuple[float, float], float]
    peak_late: dict[tuple[float, float], float]


def _measure(
    des: CascadeDesign,
    resp: ct.TimeResponseData,
    tight: ct.TimeResponseData,
    switching: tuple[CascadeDesign, ct.TimeResponseData],
    floors: dict[tuple[float, float], tuple[CascadeDesign, ct.TimeResponseData]],
) -> _Findings:
    """The numbers :func:`run` checks and reports, from its responses."""
    deviation = float(np.max(np.abs(resp.states - tight.states)))
    x = resp.outputs[:4]
    late = resp.time >= SETTLE
    sig = sigma_of(des.lams, x)
    qn = np.linalg.norm(x[:3], axis=0)
    sup = tuning.lyapunov_check(_lambdas(0.0), 0.0)
    s_des, s_resp = switching
    s_sig = np.abs(sigma_of(s_des.lams, s_resp.outputs[:4]))[s_resp.time >= 10.0]
    norms = {key: np.linalg.norm(r.outputs[:4, r.time >= SETTLE], axis=0)
             for key, (_, r) in floors.items()}
    return _Findings(
        des=des,
        sig_late=float(np.max(np.abs(sig[late]))),
        q_late=float(np.max(qn[late])),
        x_late=float(np.max(np.linalg.norm(x[:, late], axis=0))),
        u_max=float(np.max(np.abs(resp.outputs[4]))),
        deviation=deviation,
        sup_kappa=min(sup["kappa_max"], sup["kappa_max (35')"]),
        switching=s_des,
        s_peak=float(np.max(s_sig)),
        floor_late={key: float(np.min(v)) for key, v in norms.items()},
        peak_late={key: float(np.max(v)) for key, v in norms.items()},
    )


def _comparisons(f: _Findings) -> list[PaperComparison]:
    """The section's claims against what :func:`run` measured."""
    des, s_des = f.des, f.switching
    floor = D1_BAR / (1.0 + KAPPA)
    floor_ok = all(f.floor_late[(L, D1_BAR)] >= floor for L in (50.0, 500.0))
    scale = f.peak_late[(50.0, 0.0)] / f.peak_late[(500.0, 0.0)]
    margin = des.lyapunov["margin"]
    return [
        PaperComparison("(35) margin kappa_max - kappa for the designed lam",
                        "must hold; no numbers given for this example", margin, margin > 0,
                        "> 0 (both (35) and (35'))"),
        PaperComparison("(14) with r_bar of (31)", "must hold; no numbers given",
                        des.conditions.ok, des.conditions.ok, "both inequalities pass"),
        PaperComparison("max |sigma| for t >= 40 s", "|sigma| <= sigma_bar, root of (16)",
                        f.sig_late, f.sig_late <= des.sigma_bar,
                        f"<= sigma_bar = {des.sigma_bar:.4g}"),
        PaperComparison("max ||q|| for t >= 40 s", "'as small as needed' (bound omitted, Note 1)",
                        f.q_late, f.q_late <= des.q_bar, f"<= q_bar = {des.q_bar:.4g}"),
        PaperComparison("max ||x|| for t >= 40 s", "ultimately bounded (Prop. 4), no number",
                        f.x_late, f.x_late <= des.x_bar, f"<= x_bar = {des.x_bar:.4g}"),
        PaperComparison("switching d2: max |sigma| for t >= 10 s", "|sigma| <= sigma_bar (16)",
                        f.s_peak,
                        f.s_peak > s_des.sigma_bar and f.s_peak <= s_des.sigma_guaranteed,
                        f"exceeds sigma_bar = {s_des.sigma_bar:.4g} (claim fails), within the "
                        f"guaranteed {s_des.sigma_guaranteed:.4g}"),
        PaperComparison("constant d1 = 0.02: min ||x|| for t >= 40 s, L = 50 and 500",
                        "'x_bar as small as needed' by lam_bar and L",
                        (f.floor_late[(50.0, D1_BAR)], f.floor_late[(500.0, D1_BAR)]), floor_ok,
                        f">= d1/(1+kappa) = {floor:.4g} for any lam, L (claim needs d1 = 0)"),
        PaperComparison("d1 = 0: max ||x|| for t >= 40 s, ratio L = 50 to L = 500",
                        "'x_bar as small as needed' by L", scale, scale > 5.0,
                        "shrinks about like 1/L (claim holds for d1 = 0)"),
        PaperComparison("LSODA rtol 1e-8 against rtol 1e-11, max state difference", "-",
                        f.deviation, f.deviation < 1e-5, "< 1e-5"),
    ]


def _report_text(f: _Findings) -> str:
    """The report of :func:`run`: the design, the bounds, the simulation and the claims."""
    des, s_des = f.des, f.switching
    floor = D1_BAR / (1.0 + KAPPA)
    c0, c1 = tuning.perturbation_bounds(des.lams, KAPPA, D1_BAR, des.sigma_guaranteed)
    return "\n".join(
        [
            "Fourth-order cascade (Sec. 3.2, Proposition 4)",
            "The paper gives no numerical example for Sec. 3.2; the data below are the "
            "toolbox's own.",
            "",
            str(des.lyapunov),
            "",
            str(des.conditions),
            "",
            f"rho_l(x) = {des.rho.rho0:.6g} + {des.rho.rho1:.6g}*||x||, r_bar = {des.rho.rbar:g}",
            f"sigma_bar (16) = {des.sigma_bar:.6g}; guaranteed sigma bound = "
            f"{des.sigma_guaranteed:.6g}",
            f"||B|| <= c0 + c1*||q||: c0 = {c0:.6g}, c1 = {c1:.6g}",
            f"q bound = {des.q_bar:.6g}; x bound = {des.x_bar:.6g}",
            f"largest kappa (35) certifies for any lam (Q = I): {f.sup_kappa:.6g}",
            "",
            f"simulated, t >= {SETTLE:g} s: max|sigma| = {f.sig_late:.4g}, "
            f"max||q|| = {f.q_late:.4g}, max||x|| = {f.x_late:.4g}; max|u| = {f.u_max:.4g}",
            f"rtol 1e-8 vs 1e-11: max state difference {f.deviation:.3g}",
            "",
            "Where Prop. 4 needs care (second figure):",
            f"* d1 = 0, d2 = {D2_BAR:g}*tanh(20 sin(t/4)): max|sigma| (t >= 10 s) = "
            f"{f.s_peak:.4g} > sigma_bar (16) = {s_des.sigma_bar:.4g}, <= guaranteed "
            f"{s_des.sigma_guaranteed:.4g}. (16) holds when p settles to a constant (P1) and "
            "was observed for slowly varying p; for arbitrary |p| <= r_bar only the "
            "guaranteed bound holds.",
            f"* constant d1 = {D1_BAR:g}: min||x|| (t >= 40 s) = "
            f"{f.floor_late[(50.0, D1_BAR)]:.4g} (L = 50), {f.floor_late[(500.0, D1_BAR)]:.4g} "
            f"(L = 500) >= d1/(1+kappa) = {floor:.4g}: x3 -> -(f + d1) at equilibrium, for any "
            "lam and L. 'As small as needed' holds only for d1 = 0:",
            f"  d1 = 0: max||x|| (t >= 40 s) = {f.peak_late[(50.0, 0.0)]:.3g} (L = 50), "
            f"{f.peak_late[(500.0, 0.0)]:.3g} (L = 500).",
        ]
    )


def _values(f: _Findings) -> dict[str, Any]:
    """The numbers of :func:`run`'s result, by name (the tests and the reproduction read them)."""
    des, s_des = f.des, f.switching
    return {
        "lams": des.lams,
        "sigma_late": f.sig_late,
        "q_late": f.q_late,
        "x_late": f.x_late,
        "q_bar": des.q_bar,
        "sigma_bar": des.sigma_bar,
        "sigma_guaranteed": des.sigma_guaranteed,
        "kappa_sup": f.sup_kappa,
        "deviation": f.deviation,
        "switching_peak": f.s_peak,
        "switching_sigma_bar": s_des.sigma_bar,
        "switching_sigma_guaranteed": s_des.sigma_guaranteed,
        "floor_late": f.floor_late,
        "peak_late": f.peak_late,
    }
