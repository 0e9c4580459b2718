"""``robustpi design``: design gains for a spec, check them, verify by simulation.

The steps, for the first-order plant (1) and, on sigma = lam*e1 + e2, for the
second-order plant (21) (Proposition 3: the controller (23) makes sigma obey
the first-order loop with the lumped perturbation p of (25), |p| <= r_bar):

1. gains: :func:`robustpi.tuning.design_first_order` with the spec's design
   options (or the spec's fixed ``[gains]``);
2. conditions (14) and the bounds (15), (16), the z bound and the bound that
   holds for any bounded rho (:func:`robustpi.tuning.guaranteed_bound`);
3. simulation of the closed loop at the nominal plant, at every corner of the
   uncertainty box (:meth:`robustpi.UncertainSet.vertices`) and at
   ``verify.samples`` random plants, all in one stacked integration by
   :func:`robustpi.ensemble.simulate`, with the tracking error held to the
   target bound after ``verify.after``; the perturbation (rho of (1), p of
   (25)) is evaluated along every trajectory to confirm the spec's r_bar
   really bounds it;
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
from ..metrics import reaching_time
from ..nonlinearities import Gamma
from ..paper import PaperComparison
from ..tuning import Check, Report
from ..uncertainty import UncertainReal, uncertain_parameters
from .report import Section, write_report
from .spec import Spec

__all__ = ["DesignError", "DesignOutcome", "run_design", "design_gains", "spec_loop"]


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
        gains = RobustPIGains(gamma=gamma, **spec.gains)
        try:
            tuning.ultimate_bound(gains, spec.rbar)
        except ValueError as err:
            raise DesignError(
                f"the [gains] table cannot meet r_bar = {spec.rbar:g}: {err}"
            ) from None
        return gains
    try:
        return tuning.design_first_order(spec.rbar, spec.ybar, **d.options(),
                                         b_low=_b_low(spec))
    except ValueError as err:
        raise DesignError(
            f"no design for r_bar = {spec.rbar:g}, y_bar = {spec.ybar:g}: {err}"
        ) from None


def _b_low(spec: Spec) -> float:
    """Lower bound of the input gain b of (21); 1 for the first-order plant and the cascade."""
    if spec.b is None:
        return 1.0
    return spec.b.low if isinstance(spec.b, UncertainReal) else float(spec.b)


def _nominal(spec: Spec) -> dict[str, Any]:
    """The plant's params at their nominal values, unprefixed (``b`` included)."""
    values = dict(spec.params)
    if spec.b is not None:
        values["b"] = spec.b
    return {k: (v.nominal() if isinstance(v, UncertainReal) else v) for k, v in values.items()}


def _rho(spec: Spec) -> Callable[..., Any]:
    """rho(y, t, p) of (1) or rho(x1, x2, t, p) of (21), from the spec's expression."""
    expr = spec.rho
    if spec.kind == "second_order":
        def rho2(x1: Any, x2: Any, t: float, p: dict[str, Any]) -> Any:
            return expr(x1=x1, x2=x2, t=t, **p)

        rho2.__doc__ = f"rho(x1, x2, t) = {expr.text}"
        return rho2

    def rho(y: Any, t: float, p: dict[str, Any]) -> Any:
        return expr(y=y, t=t, **p)

    rho.__doc__ = f"rho(y, t) = {expr.text}"
    return rho


def cascade_parts(spec: Spec) -> dict[str, Any]:
    """Sliding surface and gain of the cascade (30): lams, (35) report, rho_l of (31).

    lams maximise the (35) margin (:func:`robustpi.tuning.design_lambdas`);
    rho_l = rho0 + rho1*||x|| dominates lam2*f + lam2*d1 + d2 once the known
    term K_lam x is cancelled (:func:`robustpi.tuning.cascade_rho`).

    Raises
    ------
    DesignError
        If no lams satisfy (35) for the spec's kappa.
    """
    g = spec.growth
    try:
        lams = tuning.design_lambdas(g["kappa"])
    except ValueError as err:
        raise DesignError(f"no sliding surface: {err}") from None
    lyap = tuning.lyapunov_check(lams, g["kappa"])
    if not lyap.ok:
        raise DesignError(
            f"no sliding surface: (35) fails for kappa = {g['kappa']:g} even at the lams with "
            f"the largest margin ({lyap['kappa_max']:.4g} certified); reduce the growth bound"
        )
    rho_l = tuning.cascade_rho(lams, g["kappa"], g["d1_bar"], g["d2_bar"], rbar=spec.rbar)
    return {"lams": lams, "lyapunov": lyap, "rho_l": rho_l}


def _cascade_fns(spec: Spec) -> tuple[Callable[..., Any], ...]:
    f_expr, d1_expr, d2_expr = spec.rho, spec.disturbances["d1"], spec.disturbances["d2"]

    def f(x: Any, p: dict[str, Any]) -> Any:
        return f_expr(x1=x[0], x2=x[1], x3=x[2], x4=x[3], **p)

    def d1(t: float, p: dict[str, Any]) -> Any:
        return d1_expr(t=t, **p)

    def d2(t: float, p: dict[str, Any]) -> Any:
        return d2_expr(t=t, **p)

    return f, d1, d2


def spec_loop(
    spec: Spec, gains: RobustPIGains, parts: dict[str, Any] | None = None
) -> ct.InterconnectedSystem:
    """The closed loop of the spec, with an optional sinusoidal reference.

    ``first_order``: plant (1) and robust PI (13) (:func:`robustpi.controllers.robust_pi`);
    outputs ``y``, ``u`` (and ``r``). ``second_order``: plant (21) and controller (23)
    (:func:`robustpi.controllers.sliding_pi`, ``form="paper23"``, rho_l = k_b + lam*|e2| +
    k_a*||x||); outputs ``x1``, ``x2``, ``u`` (and ``r``, ``dr``, ``ddr``). ``cascade``:
    plant (30) and controller (32) with K_lam x cancelled
    (:func:`robustpi.controllers.cascade_pi`; ``parts`` from :func:`cascade_parts`);
    outputs ``x1`` .. ``x4``, ``u``. The plant's uncertain parameters are namespaced
    ``"plant.<name>"``.
    """
    tracking = spec.reference is not None
    if spec.kind == "cascade":
        parts = parts or cascade_parts(spec)
        f, d1, d2 = _cascade_fns(spec)
        plant = plants.cascade4(f, d1, d2, params=dict(spec.params))
        ctrl = controllers.cascade_pi(gains, parts["lams"], parts["rho_l"])
        names = ["x1", "x2", "x3", "x4"]
        return ct.interconnect([plant, ctrl], inplist=[],
                               outlist=[f"plant.{n}" for n in names] + ["ctrl.u"],
                               outputs=names + ["u"], name="design")
    if spec.kind == "second_order":
        plant = plants.second_order(_rho(spec), spec.b, params=dict(spec.params))
        c = spec.controller
        ctrl = controllers.sliding_pi(gains, c["lam"], (c["k_b"], c["k_a"]), form="paper23",
                                      reference=tracking)
        signals = ["x1", "x2"]
        ref_signals = ["r", "dr", "ddr"]
        order = 2
    else:
        plant = plants.first_order(_rho(spec), params=dict(spec.params))
        ctrl = controllers.robust_pi(gains, reference=tracking)
        signals = ["y"]
        ref_signals = ["r"]
        order = 1
    blocks = [plant, ctrl]
    outlist = [f"plant.{n}" for n in signals]
    outputs = list(signals)
    if tracking:
        blocks.insert(0, reference.sinusoid(**spec.reference, order=order))
        outlist += [f"ref.{n}" for n in ref_signals]
        outputs += ref_signals
    return ct.interconnect(blocks, inplist=[], outlist=outlist + ["ctrl.u"],
                           outputs=outputs + ["u"], name="design")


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


def _simulate_all(spec: Spec, loop: Any, points: list[dict[str, float]], show: bool,
                  parts: dict[str, Any] | None = None):
    """Simulate every point in one stacked integration (:func:`robustpi.ensemble.simulate`).

    BDF with the engine's block-diagonal Jacobian at rtol 1e-8, atol 1e-10 per
    sample (the default per-sample error norm, so no plant hides behind the
    others); the chunks give the progress display. For each plant the
    controlled variable ``s`` (e = y - r, or sigma = lam*e1 + e2) and the
    perturbation the conditions bound (|rho| of (1), or |p| of (25)) are
    evaluated along the trajectory.
    """
    timepts = np.linspace(0.0, spec.t_final, spec.n_points)
    initial = [spec.initial[s[len("plant_"):]] if s.startswith("plant_") else 0.0
               for s in loop.state_labels]
    samples = {k: np.array([p[k] for p in points]) for k in points[0]} or None
    n = len(points)
    chunk = max(8, -(-n // 20))
    resp = ensemble.simulate(
        loop, timepts, samples, initial_state=initial, method="BDF", rtol=1e-8, atol=1e-10,
        chunk_size=chunk, progress=show and n > chunk,
    )
    rho = _rho(spec)
    nominal = _nominal(spec)
    t = resp.time

    def sig(name: str) -> np.ndarray:
        return resp.signal(name) if name in resp.output_labels else np.zeros((n, t.size))

    u_all = resp.signal("u")
    runs = []
    for k, point in enumerate(points):
        p = nominal | {key.split(".", 1)[1]: v for key, v in point.items()}
        if spec.kind == "cascade":
            lams, rho_l = parts["lams"], parts["rho_l"]
            x = np.stack([sig(n)[k] for n in ("x1", "x2", "x3", "x4")])
            f_fn, d1_fn, d2_fn = _cascade_fns(spec)
            f_t = np.broadcast_to(f_fn(x, p), t.shape)
            d1_t = np.broadcast_to(d1_fn(t, p), t.shape)
            d2_t = np.broadcast_to(d2_fn(t, p), t.shape)
            s = x[3] + lams @ x[:3]
            lumped = (lams[1] * f_t + lams[1] * d1_t + d2_t) / rho_l(x)
            norm_x = np.linalg.norm(x, axis=0)
            with np.errstate(divide="ignore", invalid="ignore"):
                growth = np.where(norm_x > 0, np.abs(f_t) / norm_x, 0.0)
            extra = {"q": np.linalg.norm(x[:3], axis=0), "f_growth": float(np.max(growth)),
                     "d1_max": float(np.max(np.abs(d1_t))),
                     "d2_max": float(np.max(np.abs(d2_t)))}
        elif spec.kind == "second_order":
            c = spec.controller
            x1, x2 = sig("x1")[k], sig("x2")[k]
            e1, e2 = x1 - sig("r")[k], x2 - sig("dr")[k]
            s = c["lam"] * e1 + e2
            rho_l = c["k_b"] + c["lam"] * np.abs(e2) + c["k_a"] * np.hypot(x1, x2)
            lumped = (c["lam"] * e2 + rho(x1, x2, t, p) + (p["b"] - 1.0) * sig("ddr")[k]) / (
                p["b"] * rho_l)
            extra = {"e1": e1}
        else:
            y = sig("y")[k]
            s = y - sig("r")[k]
            lumped = rho(y, t, p)
            extra = {}
        pert = float(np.max(np.abs(np.broadcast_to(lumped, t.shape))))
        runs.append({"t": t, "s": s, "u": u_all[k], "perturbation": pert, "params": point,
                     **extra})
    return runs


def _figure(spec: Spec, runs: list[dict[str, Any]], labels: list[str], bands: dict[str, float],
            path: Path) -> Path:
    import matplotlib.pyplot as plt

    has_q = "q" in runs[0]
    bands = dict(bands)
    q_bound = bands.pop("q bound", None)
    fig, ax = plt.subplots(3 if has_q else 2, 1, figsize=(8, 9 if has_q else 6.5), sharex=True,
                           constrained_layout=True)
    style = {"nominal": ("k", 1.6, 1.0), "corner": ("C0", 1.0, 0.8), "sample": ("0.6", 0.6, 0.5)}
    shown: set[str] = set()
    order = sorted(range(len(runs)), key=lambda i: ["sample", "corner", "nominal"].index(labels[i]))
    for i in order:
        run, lab = runs[i], labels[i]
        color, lw, a = style[lab]
        legend = None if lab in shown else lab
        shown.add(lab)
        ax[0].semilogy(run["t"], np.maximum(np.abs(run["s"]), 1e-12), color=color, lw=lw,
                       alpha=a, label=legend)
        ax[1].plot(run["t"], run["u"], color=color, lw=lw, alpha=a)
        if has_q:
            ax[2].semilogy(run["t"], run["q"], color=color, lw=lw, alpha=a)
    for (name, value), ls in zip(bands.items(), ("-", "--", ":"), strict=False):
        ax[0].axhline(value, color="C3", ls=ls, lw=1.0, label=f"{name} = {value:.3g}")
    ax[0].axvline(spec.after, color="0.3", lw=0.8, ls="-.", label=f"t = {spec.after:g} s")
    floor = min(bands.values()) * 1e-3
    ax[0].set_ylim(floor, None)
    ax[0].set_ylabel(_S_LABEL[spec.kind])
    ax[0].legend(loc="upper right", fontsize=8, ncol=2)
    what = "f" if spec.kind == "cascade" else "rho"
    ax[0].set_title(f"{spec.title}\n{what} = {spec.rho.text}; {len(runs)} plants", fontsize=10)
    ax[1].set_ylabel("control u")
    if has_q:
        if q_bound is not None:
            ax[2].axhline(q_bound, color="C3", ls="--", lw=1.0,
                          label=f"q bound (Note 1, Lyapunov) = {q_bound:.3g}")
        ax[2].axvline(spec.after, color="0.3", lw=0.8, ls="-.")
        ax[2].set_ylabel("||q||, q = (x1, x2, x3)")
        ax[2].legend(loc="upper right", fontsize=8)
    ax[-1].set_xlabel("time [s]")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


_S_LABEL = {"first_order": "|e| = |y - r|", "second_order": "|sigma| = |lam*e1 + e2|",
            "cascade": "|sigma| = |x4 + lam.(x1, x2, x3)|"}
_S_NAME = {"first_order": "e", "second_order": "sigma", "cascade": "sigma"}
_P_NAME = {"first_order": "|rho|", "second_order": "|p| of (25)", "cascade": "|p| of (31)"}


def _verify(spec: Spec, gains: RobustPIGains, runs: list[dict[str, Any]],
            labels: list[str], parts: dict[str, Any] | None = None,
            ) -> tuple[Report, dict[str, float]]:
    ybar16 = tuning.ultimate_bound(gains, spec.rbar)
    delta = spec.design.delta
    try:
        guaranteed = tuning.guaranteed_bound(gains, spec.rbar, delta, b_low=_b_low(spec))
    except ValueError:
        guaranteed = float("nan")
    name = _S_NAME[spec.kind]
    peaks = []
    for run in runs:
        after = run["t"] >= spec.after
        peaks.append(float(np.max(np.abs(run["s"][after]))))
    worst = int(np.argmax(peaks))
    enter = [float(reaching_time(run["t"], run["s"], spec.ybar, interpolate=False))
             for run in runs]
    max_p = max(run["perturbation"] for run in runs)
    n = len(runs)
    checks = [
        Check(f"{name}_bar (16) <= target", ybar16, spec.ybar * (1 + 1e-9), "<="),
        Check(f"max |{name}| for t >= {spec.after:g} s, {n} plants <= target", peaks[worst],
              spec.ybar, "<="),
        Check(f"max {_P_NAME[spec.kind]} along the trajectories <= r_bar", max_p, spec.rbar,
              "<="),
    ]
    if np.isfinite(guaranteed):
        checks.insert(2, Check(f"max |{name}| for t >= {spec.after:g} s <= guaranteed bound",
                               peaks[worst], guaranteed, "<="))
    if spec.kind == "cascade" and np.isfinite(guaranteed):
        g = spec.growth
        q_bar = tuning.reduced_ultimate_bound(parts["lams"], g["kappa"], g["d1_bar"], guaranteed)
        q_peak = max(float(np.max(r["q"][r["t"] >= spec.after])) for r in runs)
        checks += [
            Check(f"max ||q|| for t >= {spec.after:g} s <= q bound (Note 1)", q_peak, q_bar,
                  "<="),
            Check("max |f|/||x|| along the trajectories <= kappa",
                  max(r["f_growth"] for r in runs), g["kappa"], "<="),
            Check("max |d1| <= d1_bar", max(r["d1_max"] for r in runs), g["d1_bar"], "<="),
            Check("max |d2| <= d2_bar", max(r["d2_max"] for r in runs), g["d2_bar"], "<="),
        ]
    counts = {lab: labels.count(lab) for lab in ("nominal", "corner", "sample")}
    values: dict[str, Any] = {
        "plants simulated": ", ".join(f"{v} {k}" for k, v in counts.items() if v),
        f"{name}_bar (16)": ybar16,
        "guaranteed bound (any bounded perturbation)": guaranteed,
        "worst plant": labels[worst] + " " + ", ".join(
            f"{k} = {v:.6g}" for k, v in runs[worst]["params"].items()
        ),
        f"latest entry into |{name}| <= target": max(enter),
    }
    if spec.kind == "second_order":
        lam = spec.controller["lam"]
        values["max |e1| over the last quarter"] = max(
            float(np.max(np.abs(r["e1"][r["t"] >= 0.75 * spec.t_final]))) for r in runs)
        values["|e1| ultimate bound sigma_bar/lam"] = ybar16 / lam
    notes = [
        "The bound of (16) is reached when the integral state cancels the perturbation; for a "
        "time-varying perturbation it is not guaranteed (robustpi.tuning.guaranteed_bound), "
        "the guaranteed bound is.",
    ]
    bands = {f"target bound on |{name}|": spec.ybar}
    if np.isfinite(guaranteed):
        bands["guaranteed bound"] = guaranteed
    if spec.kind == "cascade" and np.isfinite(guaranteed):
        bands["q bound"] = q_bar
    report = Report(f"Verification by simulation: {spec.title}", checks, values, notes)
    return report, bands


def _describe(spec: Spec) -> str:
    if spec.kind == "cascade":
        g = spec.growth
        parts = [f"Cascade (30): dx1 = x2, dx2 = x3 + f(x) + d1, dx3 = x4, dx4 = u + d2 with "
                 f"f = {spec.rho.text}, d1 = {spec.disturbances['d1'].text}, "
                 f"d2 = {spec.disturbances['d2'].text}; |f| <= {g['kappa']:g}*||x||, "
                 f"|d1| <= {g['d1_bar']:g}, |d2| <= {g['d2_bar']:g}. Controller (32) with "
                 "K_lam x cancelled, lams of largest (35) margin."]
        what, pert = "sigma", "|p| of (31)"
    elif spec.kind == "second_order":
        c = spec.controller
        b = spec.b
        b_text = (f"b = {b.nominal():g} in [{b.low:g}, {b.high:g}]" if isinstance(b, UncertainReal)
                  else f"b = {b:g}")
        parts = [f"Plant (21): dx1/dt = x2, dx2/dt = rho(x, t) + b*u, rho = {spec.rho.text}, "
                 f"{b_text}. Controller (23) on sigma = {c['lam']:g}*e1 + e2 with rho_l = "
                 f"{c['k_b']:g} + {c['lam']:g}*|e2| + {c['k_a']:g}*||x||."]
        what, pert = "sigma", "|p| of (25)"
    else:
        parts = [f"Plant (1): dy/dt = u + rho(y, t), rho = {spec.rho.text}."]
        what, pert = "e = y - r", "|rho|"
    if spec.params:
        parts.append("Parameters: " + "; ".join(
            f"{k} = {v.nominal():g} in [{v.low:g}, {v.high:g}]" if isinstance(v, UncertainReal)
            else f"{k} = {v:g}" for k, v in spec.params.items()
        ) + ".")
    if spec.reference:
        r = spec.reference
        parts.append(f"Reference r(t) = {r['offset']:g} + {r['amplitude']:g}*sin("
                     f"{r['omega']:g}*t + {r['phase']:g}), derivatives fed forward.")
    parts.append(f"Requirements: {pert} <= r_bar = {spec.rbar:g}, ultimate bound on {what} "
                 f"{spec.ybar:g} after t = {spec.after:g} s.")
    parts.append("Gains: " + ("fixed by the spec." if spec.gains else "designed by "
                 "robustpi.tuning.design_first_order."))
    return " ".join(parts)


def _as_comparisons(*reports: Report) -> list[PaperComparison]:
    return [
        PaperComparison(c.name, f"{c.relation} {c.rhs:.6g}", c.lhs, c.ok,
                        f"margin {c.margin:+.4g}")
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
    parts = cascade_parts(spec) if spec.kind == "cascade" else None
    gains = design_gains(spec)
    conditions = tuning.check_conditions(gains, spec.rbar, spec.design.delta, b_low=_b_low(spec))
    if parts is not None:
        lyap = parts["lyapunov"]
        conditions = Report(conditions.title + "; Lyapunov inequality (35)",
                            [*conditions.checks, *lyap.checks],
                            conditions.values | {"lams": repr(parts["lams"]),
                                                 "rho_l": repr(parts["rho_l"])},
                            [*conditions.notes, *lyap.notes])
    loop = spec_loop(spec, gains, parts)
    points, labels = _points(loop, spec)
    runs = _simulate_all(spec, loop, points, show_progress, parts)
    verification, bands = _verify(spec, gains, runs, labels, parts)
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
    md, page = write_report(f"robustpi design: {spec.title}", [section], out, stem,
                            source="the spec")
    return DesignOutcome(spec, gains, conditions, verification, [fig], md, page, runs)
