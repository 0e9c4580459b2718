"""The closed loop of a spec: plant, controller and reference blocks from their kinds.

``first_order``: plant (1) and the robust PI (13)
(:func:`robustpi.controllers.robust_pi`); outputs ``y``, ``u`` (and ``r``).
``second_order``: plant (21) and controller (23)
(:func:`robustpi.controllers.sliding_pi`, ``form="paper23"``,
rho_l = k_b + lam*|e2| + k_a*||x||); outputs ``x1``, ``x2``, ``u`` (and
``r``, ``dr``, ``ddr``). ``cascade``: plant (30) and controller (32) with
K_lam x cancelled (:func:`robustpi.controllers.cascade_pi`); outputs
``x1`` .. ``x4``, ``u``. The plant's uncertain parameters are namespaced
``"plant.<name>"``. Every spec expression is wrapped so that it checks the
design's :class:`~robustpi.design.budget.Deadline` when evaluated.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import control as ct
import numpy as np

from .. import controllers, plants, reference, tuning
from ..gains import RobustPIGains
from .budget import Deadline
from .errors import DesignError
from .expressions import Expression
from .kinds import PLANT_KINDS
from .spec import DesignSpec, ReferenceSpec

__all__ = [
    "LOOP_BUILDERS", "Loop", "Surface", "build_loop", "cascade_surface", "perturbation",
    "reference_block",
]


@dataclass(frozen=True)
class Surface:
    """The cascade's sliding surface and gain: lams, the (35) report and rho_l of (31)."""

    lams: np.ndarray
    lyapunov: Any
    rho_l: tuning.CascadeRho

    def to_dict(self) -> dict[str, Any]:
        """Plain data for saved designs."""
        r = self.rho_l
        return {"lams": [float(v) for v in self.lams],
                "rho_l": {"rho0": r.rho0, "rho1": r.rho1, "rbar": r.rbar, "form": r.form}}


def cascade_surface(spec: DesignSpec, saved: dict[str, Any] | None = None) -> Surface:
    """lams of largest (35) margin and rho_l of (31) (or the ``saved`` ones).

    Raises
    ------
    DesignError
        If no lams satisfy (35) for the spec's kappa.
    """
    kappa = spec.requirements.kappa
    if saved is not None:
        lams = np.asarray(saved["lams"], dtype=float)
        rho = saved["rho_l"]
        rho_l = tuning.CascadeRho(float(rho["rho0"]), float(rho["rho1"]), float(rho["rbar"]),
                                  str(rho.get("form", "cancel")))
        return Surface(lams, tuning.lyapunov_check(lams, kappa), rho_l)
    try:
        lams = tuning.design_lambdas(kappa)
    except ValueError as err:
        raise DesignError(f"no sliding surface: {err}") from None
    lyap = tuning.lyapunov_check(lams, kappa)
    if not lyap.ok:
        raise DesignError(
            f"no sliding surface: (35) fails for kappa = {kappa:g} even at the lams with "
            f"the largest margin ({lyap['kappa_max']:.4g} certified); reduce the growth bound"
        )
    rho_l = tuning.cascade_rho(lams, kappa, spec.requirements.d1_bar, spec.requirements.d2_bar,
                               rbar=spec.rbar)
    return Surface(lams, lyap, rho_l)


@dataclass
class Loop:
    """The blocks of a spec's closed loop and the interconnection."""

    system: ct.InterconnectedSystem
    plant: ct.NonlinearIOSystem
    controller: ct.NonlinearIOSystem
    reference: ct.NonlinearIOSystem | None


def _guard(expr: Expression, deadline: Deadline) -> Callable[..., Any]:
    def evaluate(t: Any, **values: Any) -> Any:
        deadline.check(t if np.ndim(t) == 0 else np.ravel(t)[-1])
        return expr(t=t, **values) if "t" in expr.allowed else expr(**values)

    return evaluate


def perturbation(spec: DesignSpec, deadline: Deadline | None = None) -> dict[str, Callable]:
    """The plant's functions from the spec's expressions, in the plant factories' signatures.

    ``rho(y, t, p)`` of (1), ``rho(x1, x2, t, p)`` of (21), or ``f(x, p)``,
    ``d1(t, p)``, ``d2(t, p)`` of (30).
    """
    deadline = deadline or Deadline()
    ex = spec.plant.expressions
    if spec.kind == "cascade":
        f_e, d1_e, d2_e = (_guard(ex[k], deadline) for k in ("f", "d1", "d2"))

        def f(x: Any, p: dict[str, Any]) -> Any:
            return f_e(0.0, x1=x[0], x2=x[1], x3=x[2], x4=x[3], **p)

        def d1(t: Any, p: dict[str, Any]) -> Any:
            return d1_e(t, **p)

        def d2(t: Any, p: dict[str, Any]) -> Any:
            return d2_e(t, **p)

        f.__doc__ = f"f(x) = {ex['f'].text}"
        return {"f": f, "d1": d1, "d2": d2}
    rho_e = _guard(ex["rho"], deadline)
    if spec.kind == "second_order":
        def rho2(x1: Any, x2: Any, t: Any, p: dict[str, Any]) -> Any:
            return rho_e(t, x1=x1, x2=x2, **p)

        rho2.__doc__ = f"rho(x1, x2, t) = {ex['rho'].text}"
        return {"rho": rho2}

    def rho(y: Any, t: Any, p: dict[str, Any]) -> Any:
        return rho_e(t, y=y, **p)

    rho.__doc__ = f"rho(y, t) = {ex['rho'].text}"
    return {"rho": rho}


def _central(expr: Expression, deadline: Deadline, h: float) -> Callable[[Any, Any], Any]:
    """dr/dt of an expression reference by central differences (step h)."""
    g = _guard(expr, deadline)

    def d(t: Any, p: Any) -> Any:
        return (g(t + h) - g(t - h)) / (2 * h)

    return d


def reference_block(ref: ReferenceSpec, order: int, deadline: Deadline) -> ct.NonlinearIOSystem:
    """The reference block of a ``[reference]`` table, with ``order`` derivatives.

    ``"expression"`` references use the given ``dr``/``ddr`` or, when they are
    left out, central differences of r (step 1e-5 for dr, 1e-4 for ddr:
    errors near 1e-10 and 1e-8 for a smooth r of unit scale).
    """
    o = ref.options
    if ref.kind == "sinusoid":
        return reference.sinusoid(o["amplitude"], o["omega"], phase=o["phase"],
                                  offset=o["offset"], order=order)
    if ref.kind == "step":
        return reference.step(o["amplitude"], t0=o["t0"], rise=o["rise"], offset=o["offset"],
                              order=order)
    if ref.kind == "ramp":
        return reference.ramp(o["slope"], t0=o["t0"], rise=o["rise"], offset=o["offset"],
                              order=order)
    r_g = _guard(o["r"], deadline)
    signals: list[Callable] = [lambda t, p: r_g(t)]
    if "dr" in o:
        dr_g = _guard(o["dr"], deadline)
        signals.append(lambda t, p: dr_g(t))
    else:
        signals.append(_central(o["r"], deadline, 1e-5))
    if "ddr" in o:
        ddr_g = _guard(o["ddr"], deadline)
        signals.append(lambda t, p: ddr_g(t))
    else:
        h = 1e-4
        signals.append(lambda t, p: (r_g(t + h) - 2 * r_g(t) + r_g(t - h)) / (h * h))
    return reference.reference(signals[: order + 1])


def _cascade_loop(spec: DesignSpec, gains: RobustPIGains, surface: Surface | None,
                  fns: dict[str, Callable], deadline: Deadline) -> Loop:
    """Plant (30) and controller (32) with K_lam x cancelled; regulation to 0."""
    surface = surface or cascade_surface(spec)
    plant = plants.cascade4(fns["f"], fns["d1"], fns["d2"], params=dict(spec.plant.params))
    ctrl = controllers.cascade_pi(gains, surface.lams, surface.rho_l)
    names = list(spec.plant.states)
    system = ct.interconnect([plant, ctrl], inplist=[],
                             outlist=[f"plant.{n}" for n in names] + ["ctrl.u"],
                             outputs=names + ["u"], name="design")
    return Loop(system, plant, ctrl, None)


def _tracking_loop(spec: DesignSpec, plant: ct.NonlinearIOSystem, ctrl: ct.NonlinearIOSystem,
                   ref_signals: list[str], deadline: Deadline) -> Loop:
    """Plant, controller and (when the spec tracks) the reference block, connected by name."""
    signals = list(spec.plant.states)
    blocks = [plant, ctrl]
    outlist = [f"plant.{n}" for n in signals]
    outputs = list(signals)
    ref = None
    if spec.reference is not None:
        order = PLANT_KINDS[spec.kind].reference_order
        ref = reference_block(spec.reference, order, deadline)
        blocks.insert(0, ref)
        outlist += [f"ref.{n}" for n in ref_signals]
        outputs += ref_signals
    system = ct.interconnect(blocks, inplist=[], outlist=outlist + ["ctrl.u"],
                             outputs=outputs + ["u"], name="design")
    return Loop(system, plant, ctrl, ref)


def _second_order_loop(spec: DesignSpec, gains: RobustPIGains, surface: Surface | None,
                       fns: dict[str, Callable], deadline: Deadline) -> Loop:
    """Plant (21) and controller (23) on sigma = lam*e1 + e2."""
    plant = plants.second_order(fns["rho"], spec.plant.b, params=dict(spec.plant.params))
    c = spec.controller
    ctrl = controllers.sliding_pi(gains, c.lam, (c.k_b, c.k_a), form="paper23",
                                  reference=spec.reference is not None)
    return _tracking_loop(spec, plant, ctrl, ["r", "dr", "ddr"], deadline)


def _first_order_loop(spec: DesignSpec, gains: RobustPIGains, surface: Surface | None,
                      fns: dict[str, Callable], deadline: Deadline) -> Loop:
    """Plant (1) and the robust PI (13)."""
    plant = plants.first_order(fns["rho"], b=spec.plant.b, params=dict(spec.plant.params))
    ctrl = controllers.robust_pi(gains, reference=spec.reference is not None)
    return _tracking_loop(spec, plant, ctrl, ["r"], deadline)


LOOP_BUILDERS: dict[str, Callable[..., Loop]] = {
    "first_order": _first_order_loop,
    "second_order": _second_order_loop,
    "cascade": _cascade_loop,
}
"""Per plant kind: ``builder(spec, gains, surface, fns, deadline) -> Loop``, where ``fns``
are the plant's functions from :func:`perturbation`. A new kind registers its builder
here (and its entry in :data:`robustpi.design.kinds.PLANT_KINDS`)."""


def build_loop(spec: DesignSpec, gains: RobustPIGains, surface: Surface | None = None,
               deadline: Deadline | None = None) -> Loop:
    """The closed loop of ``spec`` with ``gains`` (see the module docstring).

    Parameters
    ----------
    spec : DesignSpec
        The spec.
    gains : RobustPIGains
        The gains.
    surface : Surface, optional
        The cascade's lams and rho_l (:func:`cascade_surface`).
    deadline : Deadline, optional
        Checked by every evaluation of a spec expression.

    Returns
    -------
    Loop
        The interconnection and its blocks.

    Raises
    ------
    DesignError
        For the cascade, when no sliding surface satisfies (35).

    Examples
    --------
    >>> import robustpi as rp, robustpi.design as rd
    >>> spec = rd.DesignSpec(plant={"kind": "first_order", "rho": "0.5*sin(t)"},
    ...                      requirements={"rbar": 0.5, "ybar": 0.01})
    >>> build_loop(spec, rp.tuning.design_first_order(0.5, 0.01)).system.output_labels
    ['y', 'u']
    """
    deadline = deadline or Deadline()
    return LOOP_BUILDERS[spec.kind](spec, gains, surface, perturbation(spec, deadline), deadline)
