"""Verification of a design by simulation: nominal plant, corners and random plants.

All plants run in one stacked integration (:func:`robustpi.simulate`,
BDF with the engine's block-diagonal Jacobian at rtol 1e-8, atol 1e-10 per
sample). For each plant the controlled variable ``s`` (e = y - r, or
sigma = lam*e1 + e2, or sigma = x4 + lam.(x1, x2, x3), or sigma = x_n + lam.q
for the chain) and the perturbation that the conditions bound (|rho| of (1),
|p| of (25) or (31)) are evaluated along the trajectory, and the report
checks: the bound (16) against the target, the worst |s| after
``verify.after`` against the target and against
:func:`robustpi.tuning.guaranteed_bound`, the perturbation against r_bar,
and for the cascade and the chain the q bound of Note 1 and the growth and
disturbance bounds of every level.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import tuning
from ..ensemble import EnsembleSimulationError
from ..gains import RobustPIGains
from ..metrics import reaching_time
from ..simulation import simulate
from ..tuning import Check, Report
from ..uncertainty import uncertain_parameters
from .budget import Deadline, check_memory
from .errors import DesignError
from .kinds import PLANT_KINDS
from .loop import Loop, Surface, perturbation
from .spec import DesignSpec

__all__ = ["TRACES", "DesignVerification", "plant_points", "run_verification"]



@dataclass(frozen=True, repr=False)
class DesignVerification(Report):
    """The verification report of a design, with the simulated runs behind it.

    Attributes
    ----------
    runs : list of dict
        Per plant: time ``t``, controlled variable ``s``, control ``u``, max
        abs(perturbation) ``perturbation``, ``params`` (and ``q``, ``e1``).
    labels : list of str
        ``"nominal"``, ``"corner"`` or ``"sample"`` per run.
    bands : dict of str to float
        The bounds drawn in the figure.
    """

    runs: list[dict[str, Any]] = field(default_factory=list, compare=False)
    labels: list[str] = field(default_factory=list, compare=False)
    bands: dict[str, float] = field(default_factory=dict, compare=False)

    def summary(self) -> dict[str, Any]:
        """Plain data for saved designs: ok, the checks and the values."""
        return {"ok": self.ok, "title": self.title,
                "checks": [_check_dict(c) for c in self.checks],
                "values": {k: (float(v) if isinstance(v, (int, float, np.floating)) else str(v))
                           for k, v in self.values.items()}}


def _check_dict(c: Check) -> dict[str, Any]:
    return {"name": c.name, "lhs": float(c.lhs), "rhs": float(c.rhs), "relation": c.relation,
            "ok": c.ok}


def plant_points(loop: Any, nsamples: int, rng: Any) -> tuple[list[dict[str, float]], list[str]]:
    """Parameter overrides to simulate: nominal, corners, then ``nsamples`` random plants.

    ``rng`` is a seed or a ``numpy.random.Generator``.
    """
    box = uncertain_parameters(loop)
    points: list[dict[str, float]] = [box.nominal()]
    labels = ["nominal"]
    if len(box):
        corners = box.vertices()
        for i in range(len(next(iter(corners.values())))):
            points.append({k: float(v[i]) for k, v in corners.items()})
            labels.append("corner")
        if nsamples:
            drawn = box.sample(nsamples, rng)
            for i in range(nsamples):
                points.append({k: float(v[i]) for k, v in drawn.items()})
                labels.append("sample")
    return points, labels


def _simulate(spec: DesignSpec, loop: Loop, points: list[dict[str, float]],
              progress: bool | None, surface: Surface | None, deadline: Deadline,
              ) -> list[dict[str, Any]]:
    sys = loop.system
    v = spec.verify
    timepts = np.linspace(0.0, v.t_final, v.n_points)
    initial = [spec.plant.initial[s[len("plant_"):]] if s.startswith("plant_") else 0.0
               for s in sys.state_labels]
    samples = {k: np.array([p[k] for p in points]) for k in points[0]} or None
    if samples is None:  # one plant: an ensemble of one, as (nstates, 1)
        initial = np.asarray(initial, dtype=float)[:, None]
    n = len(points)
    show = False if progress is None else bool(progress)
    try:  # one stack (the engine's default): small chunks cost ~9x for a motor-sized box
        resp = simulate(
            sys, timepts, 0.0, initial, samples=samples, method="BDF", rtol=1e-8, atol=1e-10,
            progress=show,
        )
    except EnsembleSimulationError as err:
        raise DesignError(f"the simulation failed: {_short(str(err))}") from None
    # the budget covers the evaluation along the runs too
    deadline.what = f"the evaluation of the perturbation along the {n} simulated runs"
    fns = perturbation(spec, deadline)
    nominal = spec.plant.nominal()
    t = resp.time

    def sig(name: str) -> np.ndarray:
        return resp.signal(name) if name in resp.output_labels else np.zeros((n, t.size))

    traces = TRACES[spec.kind]
    u_all = resp.signal("u")
    runs = []
    for k, point in enumerate(points):
        p = nominal | {key.split(".", 1)[1]: val for key, val in point.items()}
        s, lumped, extra = traces(spec, surface, fns, lambda name, k=k: sig(name)[k], t, p)
        pert = float(np.max(np.abs(np.broadcast_to(lumped, t.shape))))
        runs.append({"t": t, "s": s, "u": u_all[k], "perturbation": pert, "params": point,
                     **extra})
    return runs


def _first_order_traces(spec: DesignSpec, surface: Surface | None, fns: dict[str, Callable],
                        sig: Callable[[str], np.ndarray], t: np.ndarray, p: dict[str, Any],
                        ) -> tuple[Any, Any, dict[str, Any]]:
    """e = y - r and rho(y, t) of (1); and max |rho/b| for this run's b."""
    y = sig("y")
    rho = fns["rho"](y, t, p)
    b = spec.plant.gain_at(p)
    return y - sig("r"), rho, {"lumped": float(np.max(np.abs(np.broadcast_to(rho / b, t.shape))))}


def _second_order_traces(spec: DesignSpec, surface: Surface | None, fns: dict[str, Callable],
                         sig: Callable[[str], np.ndarray], t: np.ndarray, p: dict[str, Any],
                         ) -> tuple[Any, Any, dict[str, Any]]:
    """sigma = lam*e1 + e2 and the lumped p of (25), (lam*e2 + rho + (b - 1)*ddr)/(b*rho_l)."""
    c = spec.controller
    x1, x2 = sig("x1"), sig("x2")
    e1, e2 = x1 - sig("r"), x2 - sig("dr")
    gain = c.k_b + c.lam * np.abs(e2) + c.k_a * np.hypot(x1, x2)
    b = spec.plant.gain_at(p)
    lumped = (c.lam * e2 + fns["rho"](x1, x2, t, p) + (b - 1.0) * sig("ddr")) / (b * gain)
    return c.lam * e1 + e2, lumped, {"e1": e1}


def _cascade_traces(spec: DesignSpec, surface: Surface | None, fns: dict[str, Callable],
                    sig: Callable[[str], np.ndarray], t: np.ndarray, p: dict[str, Any],
                    ) -> tuple[Any, Any, dict[str, Any]]:
    """sigma = x4 + lam.(x1, x2, x3), p of (31), ||q||, the growth |f|/||x||, max |d_i|."""
    lams, rho_l = surface.lams, surface.rho_l
    x = np.stack([sig(name) for name in ("x1", "x2", "x3", "x4")])
    f_t = np.broadcast_to(fns["f"](x, p), t.shape)
    d1_t = np.broadcast_to(fns["d1"](t, p), t.shape)
    d2_t = np.broadcast_to(fns["d2"](t, p), t.shape)
    lumped = (lams[1] * f_t + lams[1] * d1_t + d2_t) / rho_l(x)
    norm_x = np.linalg.norm(x, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        growth = np.where(norm_x > 0, np.abs(f_t) / norm_x, 0.0)
    extra = {"q": np.linalg.norm(x[:3], axis=0), "f_growth": float(np.max(growth)),
             "d1_max": float(np.max(np.abs(d1_t))), "d2_max": float(np.max(np.abs(d2_t)))}
    return x[3] + lams @ x[:3], lumped, extra


def _chain_traces(spec: DesignSpec, surface: Surface | None, fns: dict[str, Callable],
                  sig: Callable[[str], np.ndarray], t: np.ndarray, p: dict[str, Any],
                  ) -> tuple[Any, Any, dict[str, Any]]:
    """sigma = x_n + lam.q, p of (31), ||q||, the growth |f_i|/||x|| and max |d_i| per level.

    p = (c K_lam x + sum_(i<n) lam_i (f_i + d_i) + f_n + d_n)/(b rho_l) with
    c = 1 - b (``form="cancel"``) or 1 (``"printed"``), as in
    :mod:`robustpi.tuning.chain`, for this run's b.
    """
    lams, rho_l = surface.lams, surface.rho_l
    n = spec.plant.n
    x = np.stack([sig(name) for name in spec.plant.states])
    b = float(spec.plant.gain_at(p))
    weights = np.append(lams, 1.0)  # level i < n enters sigma' with lam_i, level n with 1
    total = np.zeros(t.shape)
    norm_x = np.linalg.norm(x, axis=0)
    extra: dict[str, Any] = {"q": np.linalg.norm(x[: n - 1], axis=0), "f_growth": {},
                             "d_max": {}}
    for key, fn in fns.items():
        level = int(key[2:])
        term = np.broadcast_to(fn(x, p) if key[0] == "f" else fn(t, p), t.shape)
        total = total + weights[level - 1] * term
        if key[0] == "f":
            with np.errstate(divide="ignore", invalid="ignore"):
                growth = np.where(norm_x > 0, np.abs(term) / norm_x, 0.0)
            extra["f_growth"][level] = float(np.max(growth))
        else:
            extra["d_max"][level] = float(np.max(np.abs(term)))
    k_lam = lams @ x[1:]
    c = (1.0 - b) if rho_l.form == "cancel" else 1.0
    lumped = (c * k_lam + total) / (b * rho_l(x))
    return x[n - 1] + lams @ x[: n - 1], lumped, extra


TRACES: dict[str, Any] = {
    "first_order": _first_order_traces,
    "second_order": _second_order_traces,
    "cascade": _cascade_traces,
    "chain": _chain_traces,
}
"""Per plant kind: ``traces(spec, surface, fns, sig, t, p) -> (s, lumped, extra)``, the
controlled variable, the perturbation the conditions bound (evaluated along the run) and
extra per-run data, from one run's signals ``sig(name)``. A new kind registers here."""


def _chain_checks(spec: DesignSpec, surface: Surface, runs: list[dict[str, Any]],
                  after: float, guaranteed: float) -> tuple[list[Check], float]:
    """The chain's q bound (Note 1 for order n) and its growth and disturbance bounds.

    The q bound is :func:`robustpi.tuning.reduced_ultimate_bound` with the
    mismatched kappa_i, d_bar_i (levels 1..n-1) and the guaranteed sigma
    bound, as :func:`robustpi.tuning.design_chain` computes it.
    """
    n = spec.plant.n
    req = spec.requirements
    kap, dis = req.levels("kappa", n), req.levels("d_bar", n)
    q_bar = tuning.reduced_ultimate_bound(surface.lams, kap[: n - 1], dis[: n - 1], guaranteed)
    q_peak = max(float(np.max(r["q"][r["t"] >= after])) for r in runs)
    checks = [Check(f"max ||q|| for t >= {after:g} s <= q bound (Note 1, order {n})", q_peak,
                    q_bar, "<=")]
    for level in sorted(runs[0]["f_growth"]):
        checks.append(Check(f"max |f_{level}|/||x|| along the trajectories <= kappa_{level}",
                            max(r["f_growth"][level] for r in runs), kap[level - 1], "<="))
    for level in sorted(runs[0]["d_max"]):
        checks.append(Check(f"max |d_{level}| <= d_bar_{level}",
                            max(r["d_max"][level] for r in runs), dis[level - 1], "<="))
    return checks, q_bar


def _short(text: str, n: int = 400) -> str:
    text = " ".join(text.split())
    return text if len(text) <= n else text[: n - 3] + "..."


def run_verification(
    spec: DesignSpec, gains: RobustPIGains, loop: Loop, surface: Surface | None,
    deadline: Deadline, *, nsamples: int | None = None, rng: Any = None,
    progress: bool | None = None, time_limit: float | None = None,
) -> DesignVerification:
    """Simulate the nominal plant, every corner and ``nsamples`` random plants; check them.

    ``rng`` (a seed or a ``numpy.random.Generator``) draws them; by default the
    spec's ``verify.seed``. The run is held to the budgets of Notes.

    Raises
    ------
    SpecError
        When the traces would not fit in memory (names ``verify.samples``).
    DesignError
        When the simulation fails (a non-finite derivative, the solver gives
        up) or exceeds its time limit (:class:`~robustpi.design.DesignTimeout`).

    Notes
    -----
    The budgets (:class:`~robustpi.design.budget.Deadline`): when ``deadline``
    is already armed by an enclosing budget (``robustpi design`` arms them over
    design and verification), those; else the spec's work budget
    ``verify.cpu_limit`` (CPU seconds of the process) and, if the spec sets
    one, its wall-clock ``verify.time_limit``. A ``time_limit`` given here is a
    wall-clock limit (named ``time_limit=`` in the
    :class:`~robustpi.design.DesignTimeout` message) on top, which cannot
    outlast an enclosing one (:meth:`~robustpi.design.budget.Deadline.armed`).
    """
    v = spec.verify
    nsamples = v.samples if nsamples is None else nsamples
    rng = v.seed if rng is None else rng
    budget = contextlib.ExitStack()
    if not deadline.active:
        budget.enter_context(deadline.armed(v.cpu_limit, "verify.cpu_limit", clock="cpu"))
        if v.time_limit is not None and time_limit is None:
            budget.enter_context(deadline.armed(v.time_limit, "verify.time_limit"))
    if time_limit is not None:
        budget.enter_context(deadline.armed(time_limit, "time_limit="))
    sys = loop.system
    n_unc = len(uncertain_parameters(sys))
    n_plants = 1 + (2**n_unc + nsamples if n_unc else 0)
    check_memory(n_plants, v.n_points, sys.nstates + sys.noutputs)
    points, labels = plant_points(sys, nsamples if n_unc else 0, rng)
    saved = deadline.what, deadline.horizon
    deadline.what = f"the verification by simulation of {len(points)} plants"
    deadline.horizon = v.t_final
    try:
        with budget:
            runs = _simulate(spec, loop, points, progress, surface, deadline)
    finally:
        deadline.what, deadline.horizon = saved
    return _report(spec, gains, runs, labels, surface)


def _report(spec: DesignSpec, gains: RobustPIGains, runs: list[dict[str, Any]],
            labels: list[str], surface: Surface | None) -> DesignVerification:
    after, ybar, rbar = spec.verify.after, spec.ybar, spec.rbar
    ybar16 = tuning.ultimate_bound(gains, **spec.bound_args())
    delta = spec.design.options().get("delta", tuning.DEFAULT_DELTA)
    try:
        guaranteed = tuning.guaranteed_bound(gains, delta=delta, **spec.bound_args())
    except ValueError:
        guaranteed = float("nan")
    kind = PLANT_KINDS[spec.kind]
    name = kind.variable
    peaks = [float(np.max(np.abs(r["s"][r["t"] >= after]))) for r in runs]
    worst = int(np.argmax(peaks))
    enter = [float(reaching_time(r["t"], r["s"], ybar, interpolate=False)) for r in runs]
    max_p = max(r["perturbation"] for r in runs)
    n = len(runs)
    checks = [
        Check(f"{name}_bar (16) <= target", ybar16, ybar * (1 + 1e-9), "<="),
        Check(f"max |{name}| for t >= {after:g} s, {n} plants <= target", peaks[worst], ybar,
              "<="),
    ]
    lumped_name = ("r_bar" if spec.plant.b_low == 1.0 and spec.lumped_rbar == rbar else
                   "sup|rho/b|" if "lumped" in spec.bound_args() else "r_bar/b_low")
    if spec.kind == "first_order":
        checks.append(Check(f"max {kind.perturbation} along the trajectories <= r_bar", max_p,
                            rbar, "<="))
        if lumped_name != "r_bar":
            checks.append(Check(f"max |rho/b| along the trajectories <= {lumped_name}",
                                max(r["lumped"] for r in runs), spec.lumped_rbar, "<="))
    else:
        checks.append(Check(f"max {kind.perturbation} along the trajectories <= {lumped_name}",
                            max_p, spec.lumped_rbar, "<="))
    if np.isfinite(guaranteed):
        checks.insert(2, Check(f"max |{name}| for t >= {after:g} s <= guaranteed bound",
                               peaks[worst], guaranteed, "<="))
    q_bar = None
    if spec.kind == "cascade" and np.isfinite(guaranteed):
        req = spec.requirements
        q_bar = tuning.reduced_ultimate_bound(surface.lams, req.kappa, req.d1_bar, guaranteed)
        q_peak = max(float(np.max(r["q"][r["t"] >= after])) for r in runs)
        checks += [
            Check(f"max ||q|| for t >= {after:g} s <= q bound (Note 1)", q_peak, q_bar, "<="),
            Check("max |f|/||x|| along the trajectories <= kappa",
                  max(r["f_growth"] for r in runs), req.kappa, "<="),
            Check("max |d1| <= d1_bar", max(r["d1_max"] for r in runs), req.d1_bar, "<="),
            Check("max |d2| <= d2_bar", max(r["d2_max"] for r in runs), req.d2_bar, "<="),
        ]
    if spec.kind == "chain" and np.isfinite(guaranteed):
        chain_checks, q_bar = _chain_checks(spec, surface, runs, after, guaranteed)
        checks += chain_checks
    counts = {lab: labels.count(lab) for lab in ("nominal", "corner", "sample")}
    values: dict[str, Any] = {
        "plants simulated": ", ".join(f"{v} {k}" for k, v in counts.items() if v),
        f"{name}_bar (16)": ybar16,
        "guaranteed bound (any bounded perturbation)": guaranteed,
        "worst plant": labels[worst] + " " + ", ".join(
            f"{k} = {v:.6g}" for k, v in runs[worst]["params"].items()
        ),
        f"latest entry into |{name}| <= target": max(enter),
        "max |u| along the trajectories": max(float(np.max(np.abs(r["u"]))) for r in runs),
    }
    if spec.kind == "second_order":
        lam = spec.controller.lam
        values["max |e1| over the last quarter"] = max(
            float(np.max(np.abs(r["e1"][r["t"] >= 0.75 * spec.verify.t_final]))) for r in runs)
        values["|e1| ultimate bound sigma_bar/lam"] = ybar16 / lam
    notes = [
        "The bound of (16) is reached when the integral state cancels the perturbation; for a "
        "time-varying perturbation it is not guaranteed (robustpi.tuning.guaranteed_bound), "
        "the guaranteed bound is.",
    ]
    bands = {f"target bound on |{name}|": ybar}
    if np.isfinite(guaranteed):
        bands["guaranteed bound"] = guaranteed
    if q_bar is not None:
        bands["q bound"] = q_bar
    return DesignVerification(f"Verification by simulation: {spec.title}", checks, values,
                              notes, runs=runs, labels=labels, bands=bands)
