"""Example 1 of the paper (Sec. 2, Figure 1): tracking with the first-order plant.

The plant (1) is dy/dt = u + rho(y, t) with rho = 0.5*sin(t/4) + sin(y),
the reference is y_r = sin(t/2), y(0) = 0.2, gamma(s) = sqrt(1 + s^2)*arctan(s),
L = 50, kp = 3, kd = 1, M1 = 3, M2 = 2.

The reference derivative is fed forward (paper note 5): the error
e = y - y_r then obeys de/dt = u_PI + rho(y, t) exactly as (1) does, with
|rho| <= r_bar = 1.5, and both conditions (14) hold. Lumping dy_r/dt into
rho instead would give r_bar = 2, for which (14b) fails by about 0.03.
"""

from __future__ import annotations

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

__all__ = ["GAINS", "RBAR", "Y0", "system", "simulate", "figure", "run", "rho"]

_RUN_SECONDS = 2
"""Usual CPU seconds of :func:`run`; ``robustpi reproduce -j N`` starts the longest first."""

GAINS = RobustPIGains(kp=3.0, kd=1.0, L=50.0, M1=3.0, M2=2.0, gamma=Gamma(ARCTAN, 1.0, 1.0, 0.5))
"""The gains of Example 1."""

RBAR = 1.5
"""|0.5*sin(t/4) + sin(y)| <= 1.5 (reference derivative fed forward)."""

Y0 = 0.2
"""Initial condition y(0) = 0.2 rad."""

T_END = 40.0
"""Simulated horizon [s] (the paper does not state it; 40 s covers more than
one period of the slowest perturbation term sin(t/4))."""


def rho(y: Any, t: float, p: dict[str, Any]) -> Any:
    """rho(y, t) = a*sin(t/4) + sin(y), a = 0.5 in the paper.

    Parameters
    ----------
    y : float or array_like
        The plant output, scalar or shape (N,).
    t : float
        Time [s].
    p : dict
        The plant's params; ``p["a"]`` is the amplitude (0.5 in the paper).

    Returns
    -------
    float or numpy.ndarray
        rho(y, t), the shape of ``y`` broadcast with ``p["a"]``.

    Raises
    ------
    KeyError
        If ``p`` has no ``"a"``.

    Examples
    --------
    >>> import numpy as np
    >>> from robustpi.paper import example1
    >>> print(round(example1.rho(np.pi / 2, 2 * np.pi, {"a": 0.5}), 12))
    1.5

    With both terms at their peaks, rho reaches r_bar = 1.5.
    """
    return p["a"] * np.sin(t / 4.0) + np.sin(y)


def system(gains: RobustPIGains = GAINS) -> ct.InterconnectedSystem:
    """The closed loop: reference sin(t/2), plant (1), robust PI (13) tracking.

    Parameters
    ----------
    gains : RobustPIGains, default GAINS
        The controller's gains (the paper's by default).

    Returns
    -------
    control.InterconnectedSystem
        No inputs; outputs ``y``, ``r``, ``u``; states ``plant_y``, ``ctrl_z``. The plant's
        amplitude is the param ``"plant.a"`` (0.5).

    Raises
    ------
    ValueError
        If ``gains`` is not a :class:`~robustpi.RobustPIGains`.

    Examples
    --------
    >>> from robustpi.paper import example1
    >>> loop = example1.system()
    >>> loop.output_labels, loop.state_labels
    (['y', 'r', 'u'], ['plant_y', 'ctrl_z'])
    """
    plant = plants.first_order(rho, params={"a": 0.5})
    ctrl = controllers.robust_pi(gains, reference=True)
    ref = reference.sinusoid(1.0, 0.5)
    return ct.interconnect(
        [ref, plant, ctrl], inplist=[], outlist=["plant.y", "ref.r", "ctrl.u"],
        outputs=["y", "r", "u"], name="example1",
    )


def simulate(
    gains: RobustPIGains = GAINS, t_end: float = T_END, ntimes: int = 8001, **solver: Any
) -> ct.TimeResponseData:
    """Simulate Example 1 with ``control.input_output_response``.

    LSODA at rtol 1e-8, atol 1e-10 (:data:`robustpi.simulation.SOLVER_DEFAULTS`):
    the loop gain near e = 0 is kp*L*gamma'(0) = 150 1/s, stiff enough that
    RK45 at its default rtol 1e-3 is visibly wrong, and LSODA's automatic
    stiffness switching keeps it fast.

    Parameters
    ----------
    gains : RobustPIGains, default GAINS
        The controller's gains.
    t_end : float, default T_END
        Horizon [s], from y(0) = 0.2 and z(0) = 0.
    ntimes : int, default 8001
        Number of time points.
    **solver
        Overrides of the solver options, passed to :func:`robustpi.simulation.simulate`.

    Returns
    -------
    control.TimeResponseData
        Outputs ``y``, ``r``, ``u`` and states ``plant_y``, ``ctrl_z`` at ``ntimes`` points.

    Raises
    ------
    ValueError
        If ``t_end`` or ``ntimes`` give no increasing time grid, or a solver option is invalid.
    RuntimeError
        If the integration fails.

    Examples
    --------
    >>> import numpy as np
    >>> from robustpi.paper import example1
    >>> resp = example1.simulate(t_end=2.0, ntimes=201)
    >>> resp.outputs.shape
    (3, 201)
    >>> e = resp.outputs[0] - resp.outputs[1]
    >>> bool(np.abs(e[resp.time >= 1.0]).max() < 0.009666)   # inside y_bar (16)
    True
    """
    timepts = np.linspace(0.0, t_end, ntimes)
    return simulation.simulate(system(gains), timepts, initial_state=[Y0, 0.0], **solver)


def figure(resp: ct.TimeResponseData, gains: RobustPIGains = GAINS, rbar: float = RBAR):
    """Figure 1 of the paper, with the bounds: y and y_r, e with ±y_bar, u, z.

    Parameters
    ----------
    resp : control.TimeResponseData
        A response of :func:`simulate`.
    gains : RobustPIGains, default GAINS
        The gains, for y_bar (16) and the z bound.
    rbar : float, default RBAR
        The bound r_bar on rho.

    Returns
    -------
    fig : matplotlib.figure.Figure
        The figure.
    ax : numpy.ndarray of matplotlib.axes.Axes
        Its four axes, top to bottom.

    Raises
    ------
    ValueError
        If ``rbar`` is not positive and finite.

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> from robustpi.paper import example1
    >>> fig, ax = example1.figure(example1.simulate(t_end=1.0, ntimes=101))
    >>> len(ax)
    4
    >>> plt.close(fig)
    """
    import matplotlib.pyplot as plt

    t = resp.time
    y, r, u = resp.outputs
    z = resp.states[1]
    e = y - r
    ybar = tuning.ultimate_bound(gains, rbar)
    zb = tuning.z_bound(gains, rbar)
    fig, ax = plt.subplots(4, 1, figsize=(8, 9.5), sharex=True, constrained_layout=True)
    ax[0].plot(t, r, "k--", lw=1.2, label=r"reference $y_r=\sin(t/2)$")
    ax[0].plot(t, y, "C0", lw=1.5, label="output $y$")
    ax[0].set_ylabel("$y$, $y_r$")
    ax[0].set_ylim(-1.25, 1.6)
    ax[0].legend(loc="upper center", ncol=2)
    ax[0].set_title(
        r"Example 1: $\dot y = u + 0.5\sin(t/4) + \sin(y)$, $y(0)=0.2$; "
        r"$L=50,\ k_p=3,\ k_d=1,\ M_1=3,\ M_2=2$",
        fontsize=10,
    )
    ax[1].axhspan(-ybar, ybar, color="C2", alpha=0.2, label=rf"$\pm\bar y$ = ±{ybar:.4g} (16)")
    ax[1].plot(t, e, "C0", lw=1.2, label="$e = y - y_r$")
    ax[1].set_ylim(-2.0 * ybar, 2.0 * ybar)
    ax[1].set_ylabel("error $e$ (zoom)")
    ax[1].legend(loc="upper right", title=f"e(0) = {e[0]:.2f}, off scale")
    ax[2].plot(t, u, "C3", lw=1.2)
    ax[2].set_ylabel("control $u$")
    p = {"a": 0.5}
    ax[3].plot(t, -rho(y, t, p), "k--", lw=1.0, label=r"$-\rho(y,t)$")
    ax[3].plot(t, z, "C1", lw=1.5, label="integral state $z$")
    ax[3].axhline(zb, color="gray", lw=0.8, ls=":", label=f"|z| bound {zb:.3g}")
    ax[3].axhline(-zb, color="gray", lw=0.8, ls=":")
    ax[3].set_ylabel("$z$")
    ax[3].set_xlabel("time [s]")
    ax[3].legend(loc="upper right")
    for a in ax:
        a.grid(True, alpha=0.3)
    return fig, ax


def run(out_dir: Path | str = "out") -> ExampleResult:
    """Reproduce Example 1: design report, simulation, Figure 1, comparisons.

    Parameters
    ----------
    out_dir : pathlib.Path or str, default "out"
        Folder for ``example1_first_order.png`` (created if needed).

    Returns
    -------
    ExampleResult
        The report of conditions (14), the figure and the comparisons with the paper.

    Raises
    ------
    OSError
        If ``out_dir`` cannot be created or written.

    Examples
    --------
    >>> import tempfile
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> from robustpi.paper import example1
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     result = example1.run(tmp)
    >>> result.passed, [p.name for p in result.figures]
    (True, ['example1_first_order.png'])
    """
    out = output_dir(out_dir)
    report = tuning.check_conditions(GAINS, RBAR)
    lumped = tuning.check_conditions(GAINS, 2.0)
    resp = simulate()
    t = resp.time
    e = resp.outputs[0] - resp.outputs[1]
    ybar = tuning.ultimate_bound(GAINS, RBAR)
    t_reach = float(reaching_time(t, e, ybar))
    after = t >= 5.0
    peak_after = float(np.max(np.abs(e[after])))
    fig, _ = figure(resp)
    path = out / "example1_first_order.png"
    save_figure(fig, path, dpi=130)

    try:
        tuning.coarse_bound(GAINS, "paper")
        paper_raises = False
    except ValueError:
        paper_raises = True
    comparisons = [
        PaperComparison("(14) at r_bar = 1.5 (derivative fed forward)", "holds", report.ok,
                        report.ok, "both inequalities pass"),
        PaperComparison("(14) at r_bar = 2 (derivative lumped into rho)", "not stated",
                        f"(14b) margin {lumped.checks[1].margin:+.4f}", not lumped.ok,
                        "fails (paper note 5)"),
        PaperComparison("y_M, paper formula (15)", "alpha^-1(3) of arctan",
                        "does not exist", paper_raises, "raises: M1 = 3 > pi/2"),
        PaperComparison.close("y_M, exact gamma^-1(M1)/L", "-", 0.04722,
                              tuning.coarse_bound(GAINS), 1e-4),
        PaperComparison.close("y_bar (16) at r_bar = 1.5", "-", 0.009666, ybar, 1e-4),
        PaperComparison("max |e| for t >= 5 s", "follows the reference 'in a very short time'",
                        peak_after, peak_after <= ybar, "<= y_bar"),
        PaperComparison("time after which |e| <= y_bar", "'a very short period of time'",
                        t_reach, t_reach < 5.0, "< 5 s"),
    ]
    text = "\n".join(
        [
            "Example 1 (Sec. 2, Figure 1)",
            "",
            str(report),
            "",
            f"time after which |e| <= y_bar: {t_reach:.3f} s",
            f"max |e| for t >= 5 s: {peak_after:.4g} (y_bar = {ybar:.4g})",
        ]
    )
    return ExampleResult(
        "Example 1: first-order plant tracking sin(t/2) (Figure 1)",
        [path],
        text,
        comparisons,
        {"t_reach": t_reach, "peak_after": peak_after, "ybar": ybar},
    )
