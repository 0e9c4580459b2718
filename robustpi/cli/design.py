"""``robustpi design``: design gains for a spec, check them, verify by simulation.

The steps, for the first-order plant (1):

1. gains: :func:`robustpi.tuning.design_first_order` with the spec's design
   options (or the spec's fixed ``[gains]``);
2. conditions (14) and the bounds (15), (16), the z bound and the bound that
   holds for any bounded rho (:func:`robustpi.tuning.guaranteed_bound`);
3. simulation of the closed loop at the nominal plant, at every corner of the
   uncertainty box (:meth:`robustpi.UncertainSet.vertices`) and at
   ``verify.samples`` random plants, all in one stacked integration by
   :func:`robustpi.ensemble.simulate`, with the tracking error held to the
   target bound after ``verify.after``; the perturbation is evaluated along
   every trajectory to confirm the spec's r_bar really bounds it;
4. a figure and a Markdown/HTML report.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import control as ct
import numpy as np

from .. import controllers, ensemble, plants, reference, tuning
from ..gains import RobustPIGains
from ..nonlinearities import Gamma
from ..paper import PaperComparison
from ..tuning import Check, Report
from ..uncertainty import UncertainReal, uncertain_parameters
from .report import Section, write_report
from .spec import Spec

__all__ = ["DesignError", "DesignOutcome", "run_design", "design_gains", "closed_loop"]


class DesignError(RuntimeError):
    """No design exists for the spec (e.g. the inequalities (14) cannot hold)."""


@dataclass
class DesignOutcome:
    """Everything ``robustpi design`` produced."""

    spec: Spec
    gains: RobustPIGains
    conditions: Report
    verification: Report
    figures: list[Path] = field(default_factory=list)
    markdown: Path | None = None
    html: Path | None = None
    runs: list[dict[str, Any]] = field(default_factory=list)
    """Per plant: time ``t``, error ``e``, control ``u``, max abs(rho), ``params``."""

    @property
    def ok(self) -> bool:
        """True when (14) holds and every simulated plant meets the target."""
        return self.conditions.ok and self.verification.ok


def design_gains(spec: Spec) -> RobustPIGains:
    """The gains of the spec: designed, or the fixed ``[gains]`` table.

    Raises
    ------
    DesignError
        When :func:`~robustpi.tuning.design_first_order` finds no design.
    """
    d = spec.design
    if spec.gains is not None:
        gamma = Gamma(d.alpha, d.beta0, d.beta1, d.kappa)
        return RobustPIGains(gamma=gamma, **spec.gains)
    try:
        return tuning.design_first_order(spec.rbar, spec.ybar, **d.options())
    except ValueError as err:
        raise DesignError(
            f"no design for r_bar = {spec.rbar:g}, y_bar = {spec.ybar:g}: {err}"
        ) from None


def _rho(spec: Spec) -> Callable[[Any, float, dict[str, Any]], Any]:
    expr = spec.rho

    def rho(y: Any, t: float, p: dict[str, Any]) -> Any:
        return expr(y=y, t=t, **p)

    rho.__doc__ = f"rho(y, t) = {expr.text}"
    return rho


def closed_loop(spec: Spec, gains: RobustPIGains) -> ct.InterconnectedSystem:
    """The closed loop of the spec: plant (1), robust PI (13), optional reference.

    Outputs ``y``, ``r`` (0 without a reference) and ``u``; the plant's
    uncertain parameters are namespaced ``"plant.<name>"``.
    """
    plant = plants.first_order(_rho(spec), params=dict(spec.params))
    tracking = spec.reference is not None
    ctrl = controllers.robust_pi(gains, reference=tracking)
    if tracking:
        ref = reference.sinusoid(**spec.reference)
        return ct.interconnect(
            [ref, plant, ctrl], inplist=[], outlist=["plant.y", "ref.r", "ctrl.u"],
            outputs=["y", "r", "u"], name="design",
        )
    return ct.interconnect(
        [plant, ctrl], inplist=[], outlist=["plant.y", "ctrl.u"], outputs=["y", "u"],
        name="design",
    )


def _points(loop: Any, spec: Spec) -> tuple[list[dict[str, float]], list[str]]:
    """Parameter overrides to simulate: nominal, corners, random samples."""
    box = uncertain_parameters(loop)
    points: list[dict[str, float]] = [box.nominal()]
    labels = ["nominal"]
    if len(box):
        corners = box.vertices()
        for i in range(len(next(iter(corners.values())))):
            points.append({k: float(v[i]) for k, v in corners.items()})
            labels.append("corner")
        if spec.samples:
            drawn = box.sample(spec.samples, spec.seed)
            for i in range(spec.samples):
                points.append({k: float(v[i]) for k, v in drawn.items()})
                labels.append("sample")
    return points, labels


def _enter_time(t: np.ndarray, e: np.ndarray, band: float) -> float:
    outside = np.nonzero(np.abs(e) > band)[0]
    if outside.size == 0:
        return 0.0
    if outside[-1] == e.size - 1:
        return float("inf")
    return float(t[outside[-1] + 1])


def _simulate_all(spec: Spec, loop: Any, points: list[dict[str, float]], show: bool):
    """Simulate every point in one stacked integration (:func:`robustpi.ensemble.simulate`).

    BDF with the engine's block-diagonal Jacobian at rtol 1e-8, atol 1e-10 per
    sample (the default per-sample error norm, so no plant hides behind the
    others); the chunks give the progress display.
    """
    timepts = np.linspace(0.0, spec.t_final, spec.n_points)
    x0 = {"plant_y": spec.initial["y"], "ctrl_z": 0.0}
    initial = [x0[s] for s in loop.state_labels]
    samples = {k: np.array([p[k] for p in points]) for k in points[0]} or None
    n = len(points)
    chunk = max(8, -(-n // 20))
    resp = ensemble.simulate(
        loop, timepts, samples, initial_state=initial, method="BDF", rtol=1e-8, atol=1e-10,
        chunk_size=chunk, progress=show and n > chunk,
    )
    rho = _rho(spec)
    nominal = {k: (v.nominal() if isinstance(v, UncertainReal) else v)
               for k, v in spec.params.items()}
    y_all = resp.signal("y")
    r_all = resp.signal("r") if "r" in resp.output_labels else np.zeros_like(y_all)
    u_all = resp.signal("u")
    runs = []
    for k, point in enumerate(points):
        p = nominal | {key.split(".", 1)[1]: v for key, v in point.items()}
        rho_t = np.broadcast_to(rho(y_all[k], resp.time, p), resp.time.shape)
        runs.append({"t": resp.time, "e": y_all[k] - r_all[k], "u": u_all[k],
                     "rho": float(np.max(np.abs(rho_t))), "params": point})
    return runs


def _figure(spec: Spec, runs: list[dict[str, Any]], labels: list[str], bands: dict[str, float],
            path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True, constrained_layout=True)
    style = {"nominal": ("k", 1.6, 1.0), "corner": ("C0", 1.0, 0.8), "sample": ("0.6", 0.6, 0.5)}
    shown: set[str] = set()
    order = sorted(range(len(runs)), key=lambda i: ["sample", "corner", "nominal"].index(labels[i]))
    for i in order:
        run, lab = runs[i], labels[i]
        color, lw, a = style[lab]
        legend = None if lab in shown else lab
        shown.add(lab)
        ax[0].semilogy(run["t"], np.maximum(np.abs(run["e"]), 1e-12), color=color, lw=lw,
                       alpha=a, label=legend)
        ax[1].plot(run["t"], run["u"], color=color, lw=lw, alpha=a)
    for (name, value), ls in zip(bands.items(), ("-", "--", ":"), strict=False):
        ax[0].axhline(value, color="C3", ls=ls, lw=1.0, label=f"{name} = {value:.3g}")
    ax[0].axvline(spec.after, color="0.3", lw=0.8, ls="-.", label=f"t = {spec.after:g} s")
    floor = min(bands.values()) * 1e-3
    ax[0].set_ylim(floor, None)
    ax[0].set_ylabel("|e| = |y - r|")
    ax[0].legend(loc="upper right", fontsize=8, ncol=2)
    ax[0].set_title(f"{spec.title}\nrho = {spec.rho.text}; {len(runs)} plants", fontsize=10)
    ax[1].set_ylabel("control u")
    ax[1].set_xlabel("time [s]")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _verify(spec: Spec, gains: RobustPIGains, runs: list[dict[str, Any]],
            labels: list[str]) -> tuple[Report, dict[str, float]]:
    ybar16 = tuning.ultimate_bound(gains, spec.rbar)
    delta = spec.design.delta
    try:
        guaranteed = tuning.guaranteed_bound(gains, spec.rbar, delta)
    except ValueError:
        guaranteed = float("nan")
    peaks = []
    for run in runs:
        after = run["t"] >= spec.after
        peaks.append(float(np.max(np.abs(run["e"][after]))))
    worst = int(np.argmax(peaks))
    enter = [_enter_time(run["t"], run["e"], spec.ybar) for run in runs]
    max_rho = max(run["rho"] for run in runs)
    n = len(runs)
    checks = [
        Check("y_bar (16) <= target y_bar", ybar16, spec.ybar * (1 + 1e-9), "<="),
        Check(f"max |e| for t >= {spec.after:g} s, {n} plants <= target y_bar", peaks[worst],
              spec.ybar, "<="),
        Check("max |rho| along the trajectories <= r_bar", max_rho, spec.rbar, "<="),
    ]
    if np.isfinite(guaranteed):
        checks.insert(2, Check(f"max |e| for t >= {spec.after:g} s <= guaranteed bound",
                               peaks[worst], guaranteed, "<="))
    counts = {lab: labels.count(lab) for lab in ("nominal", "corner", "sample")}
    values: dict[str, Any] = {
        "plants simulated": ", ".join(f"{v} {k}" for k, v in counts.items() if v),
        "y_bar (16)": ybar16,
        "guaranteed bound (any bounded rho)": guaranteed,
        "worst plant": labels[worst] + " " + ", ".join(
            f"{k} = {v:.6g}" for k, v in runs[worst]["params"].items()
        ),
        "latest entry into |e| <= target": max(enter),
    }
    notes = [
        "y_bar of (16) is reached when the integral state cancels rho; for a time-varying "
        "rho it is not guaranteed (see robustpi.tuning.guaranteed_bound), the guaranteed "
        "bound is.",
    ]
    bands = {"target y_bar": spec.ybar}
    if np.isfinite(guaranteed):
        bands["guaranteed bound"] = guaranteed
    report = Report(f"Verification by simulation: {spec.title}", checks, values, notes)
    return report, bands


def _describe(spec: Spec) -> str:
    parts = [f"Plant (1): dy/dt = u + rho(y, t), rho = {spec.rho.text}."]
    if spec.params:
        parts.append("Parameters: " + "; ".join(
            f"{k} = {v.nominal():g} in [{v.low:g}, {v.high:g}]" if isinstance(v, UncertainReal)
            else f"{k} = {v:g}" for k, v in spec.params.items()
        ) + ".")
    if spec.reference:
        r = spec.reference
        parts.append(f"Reference r(t) = {r['offset']:g} + {r['amplitude']:g}*sin("
                     f"{r['omega']:g}*t + {r['phase']:g}), derivative fed forward.")
    parts.append(f"Requirements: |rho| <= r_bar = {spec.rbar:g}, ultimate bound "
                 f"y_bar = {spec.ybar:g} after t = {spec.after:g} s.")
    parts.append("Gains: " + ("fixed by the spec." if spec.gains else "designed by "
                 "robustpi.tuning.design_first_order."))
    return " ".join(parts)


def _as_comparisons(*reports: Report) -> list[PaperComparison]:
    return [
        PaperComparison(c.name, "required", c.lhs, c.ok, f"{c.relation} {c.rhs:.6g}")
        for r in reports for c in r.checks
    ]


def run_design(spec: Spec, out_dir: Path | str, *, show_progress: bool = True) -> DesignOutcome:
    """Design, check and verify ``spec``; write figure and report into ``out_dir``.

    Returns
    -------
    DesignOutcome

    Raises
    ------
    DesignError
        When no gains satisfy the spec.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    gains = design_gains(spec)
    conditions = tuning.check_conditions(gains, spec.rbar, spec.design.delta)
    loop = closed_loop(spec, gains)
    points, labels = _points(loop, spec)
    runs = _simulate_all(spec, loop, points, show_progress)
    verification, bands = _verify(spec, gains, runs, labels)
    stem = spec.source.stem if spec.source else "design"
    fig = _figure(spec, runs, labels, bands, out / f"{stem}.png")
    section = Section(
        title=spec.title,
        paper=_describe(spec),
        figures=[fig],
        comparisons=_as_comparisons(conditions, verification),
        details=f"{gains!r}\n\n{conditions}\n\n{verification}",
        details_html=gains._repr_html_() + conditions._repr_html_()
        + verification._repr_html_(),
    )
    md, page = write_report(f"robustpi design: {spec.title}", [section], out, stem)
    return DesignOutcome(spec, gains, conditions, verification, [fig], md, page, runs)
