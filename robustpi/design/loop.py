"""The closed loop of a spec: plant, controller and reference blocks from their kinds.

``first_order``: plant (1) and the robust PI (13)
(:func:`robustpi.controllers.robust_pi`); outputs ``y``, ``u`` (and ``r``).
``second_order``: plant (21) and controller (23)
(:func:`robustpi.controllers.sliding_pi`, ``form="paper23"``,
rho_l = k_b + lam*|e2| + k_a*||x||); outputs ``x1``, ``x2``, ``u`` (and
``r``, ``dr``, ``ddr``). ``cascade``: plant (30) and controller (32) with
K_lam x cancelled (:func:`robustpi.controllers.cascade_pi`); outputs
``x1`` .. ``x4``, ``u``. ``chain``: the chain of order n
(:func:`robustpi.plants.chain`) and :func:`robustpi.controllers.chain_pi`,
lams, rho_l and the gains from :func:`robustpi.tuning.design_chain`; outputs
``x1`` .. ``xn``, ``u``. The plant's uncertain parameters are namespaced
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
from .errors import DesignError, SpecError
from .expressions import Expression
from .kinds import PLANT_KINDS
from .numbers import Table, number
from .spec import CHAIN_FORMS, DesignSpec, ReferenceSpec

__all__ = [
    "LOOP_BUILDERS", "Loop", "Surface", "build_loop", "cascade_surface", "chain_inputs",
    "chain_surface", "perturbation",
    "reference_block",
]


@dataclass(frozen=True)
class Surface:
    """The sliding surface and gain of the cascade or the chain: lams, (35), rho_l of (31).

    ``chain`` is the chain's :class:`robustpi.tuning.ChainDesign` (its bounds
    sigma_bar, the guaranteed sigma bound, q_bar and x_bar), None for the cascade.
    """

    lams: np.ndarray
    lyapunov: Any
    rho_l: tuning.ChainRho
    chain: tuning.ChainDesign | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain data for saved designs."""
        r = self.rho_l
        rho = {"rho0": r.rho0, "rho1": r.rho1, "rbar": r.rbar, "form": r.form}
        if self.chain is not None:
            rho["b_low"] = r.b_low
        return {"lams": [float(v) for v in self.lams], "rho_l": rho}


def chain_inputs(spec: DesignSpec) -> dict[str, Any]:
    """The arguments of :func:`robustpi.tuning.design_chain` that a chain spec gives.

    The ``[design]`` options go to :func:`robustpi.tuning.design_first_order`
    separately (:func:`chain_surface`).

    Notes
    -----
    The arguments are ``n``, the per-level ``kappa`` and ``d_bar`` as (n,)
    arrays, ``b`` (1 when the spec has none), ``rbar``, ``sigma_bar``
    (``requirements.ybar``), ``lams`` (None: designed), ``form`` and
    ``rho0_min``. design_chain's own ``kappa`` is the growth bounds, not the
    exponent of (4) (paper note 7).

    Examples
    --------
    >>> import robustpi.design as rd
    >>> spec = rd.DesignSpec(plant={"kind": "chain", "n": 3, "d": {3: "0.1*sin(t)"}},
    ...                      requirements={"ybar": 0.005, "d_bar": {3: 0.1}})
    >>> args = chain_inputs(spec)
    >>> args["n"], args["d_bar"], args["rbar"], args["lams"]
    (3, array([0. , 0. , 0.1]), 0.5, None)
    """
    n = spec.plant.n
    ctrl = spec.controller
    return {
        "n": n,
        "kappa": spec.requirements.levels("kappa", n),
        "d_bar": spec.requirements.levels("d_bar", n),
        "b": spec.plant.input_gain() if spec.plant.b is not None else 1.0,
        "rbar": spec.rbar,
        "sigma_bar": spec.ybar,
        "lams": None if ctrl is None or ctrl.lams is None else list(ctrl.lams),
        "form": ctrl.form if ctrl is not None else "cancel",
        "rho0_min": ctrl.rho0_min if ctrl is not None else 0.0,
    }


def chain_surface(spec: DesignSpec, gains: RobustPIGains | None = None,
                  saved: dict[str, Any] | None = None, *,
                  check: Callable[[], None] | None = None) -> Surface:
    """The chain's design: :func:`robustpi.tuning.design_chain` on the spec's data.

    lams, gains and rho_l are the spec's (or a saved design's) where it gives
    them, else designed (Notes).

    Raises
    ------
    DesignError
        When no design exists ((35') or (14) infeasible, rho_l(0) = 0).

    Notes
    -----
    lams are the spec's ``controller.lams`` or, left out, those of
    :func:`robustpi.tuning.design_lambdas` (largest (35') margin). The gains
    are ``gains`` (fixed ``[gains]``, or a saved design's), else
    :func:`robustpi.tuning.design_first_order` for r_bar, sigma_bar and b_low
    with the ``[design]`` options, which is what design_chain does by itself
    (a test checks that the two agree). With ``saved`` (a saved design's
    ``surface`` table) its lams and rho_l are used as they are. ``check``
    goes to the lams search (:func:`robustpi.tuning.design_chain`).
    """
    args = chain_inputs(spec)
    saved_rho = None
    if saved is not None:
        args["lams"], saved_rho = _saved_chain_surface(saved, spec.plant.n)
    designed = args["lams"] is None
    try:
        if gains is None:
            gains = tuning.design_first_order(spec.rbar, spec.ybar, b_low=spec.plant.b_low,
                                              **spec.design.options())
        des = tuning.design_chain(args.pop("n"), args.pop("kappa"), args.pop("d_bar"),
                                  gains=gains, check=check, **args)
    except ValueError as err:
        raise DesignError(f"no chain design for n = {spec.plant.n}, r_bar = {spec.rbar:g}, "
                          f"sigma_bar = {spec.ybar:g}: {err}") from None
    rho_l = des.rho if saved_rho is None else saved_rho
    if designed and not des.lyapunov.ok:  # given lams: (35') shows as a failed check
        raise DesignError(
            f"no sliding surface: (35') fails for the chain of order {spec.plant.n} even at "
            f"the lams of largest margin (margin {des.lyapunov['margin']:.4g}); reduce the "
            "growth bounds kappa_i of the mismatched levels"
        )
    return Surface(des.lams, des.lyapunov, rho_l, des)


def _saved_chain_surface(saved: Any, n: int) -> tuple[list[float], tuning.ChainRho]:
    """lams and rho_l of a saved chain design's ``surface`` table, each value checked.

    A saved design is used as it is (its rho_l is not recomputed), so a file
    edited by hand must not bring in NaN, a non-positive rho_l(0), a form
    that chain_pi does not have, or n - 1 slopes of the wrong number.

    Raises
    ------
    SpecError
        Naming ``surface.lams``, ``surface.rho_l.<key>``.
    """
    t = Table(saved, "surface")
    lams = t.raw("lams")
    if not isinstance(lams, (list, tuple)) or len(lams) != n - 1:
        raise SpecError("surface.lams", f"must be a list of n - 1 = {n - 1} numbers, got "
                        f"{lams!r}"[:200])
    lams = [number(f"surface.lams[{i}]", v) for i, v in enumerate(lams)]
    r = Table(t.raw("rho_l"), "surface.rho_l")
    rho0 = r.number("rho0", positive=True)
    rho1 = r.number("rho1", nonnegative=True)
    rbar = r.number("rbar", positive=True)
    form = r.string("form", "cancel", choices=CHAIN_FORMS)
    b_low = r.number("b_low", 1.0, positive=True)
    r.finish()
    t.finish()
    return lams, tuning.ChainRho(rho0, rho1, rbar, form, b_low)


def cascade_surface(spec: DesignSpec, saved: dict[str, Any] | None = None, *,
                    check: Callable[[], None] | None = None) -> Surface:
    """lams of largest (35) margin and rho_l of (31) (or the ``saved`` ones).

    ``check`` goes to the lams search (:func:`robustpi.tuning.design_lambdas`).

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
        lams = tuning.design_lambdas(kappa, check=check)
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
    if spec.kind == "chain":
        return _chain_terms(spec, deadline)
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


def _chain_terms(spec: DesignSpec, deadline: Deadline) -> dict[str, Callable]:
    """{"f.<i>": f_i(x, p), "d.<i>": d_i(t, p)} of :func:`robustpi.plants.chain`."""
    states = spec.plant.states
    out: dict[str, Callable] = {}
    for key, expr in spec.plant.expressions.items():
        g = _guard(expr, deadline)
        if key.startswith("f."):
            def f(x: Any, p: dict[str, Any], g: Callable = g) -> Any:
                return g(0.0, **{s: x[i] for i, s in enumerate(states)}, **p)

            f.__doc__ = f"f_{key[2:]}(x) = {expr.text}"
            out[key] = f
        else:
            def d(t: Any, p: dict[str, Any], g: Callable = g) -> Any:
                return g(t, **p)

            d.__doc__ = f"d_{key[2:]}(t) = {expr.text}"
            out[key] = d
    return out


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


def _regulation_loop(spec: DesignSpec, plant: ct.NonlinearIOSystem,
                     ctrl: ct.NonlinearIOSystem) -> Loop:
    """Plant and controller connected by name, no inputs; outputs the states and u."""
    names = list(spec.plant.states)
    system = ct.interconnect([plant, ctrl], inplist=[],
                             outlist=[f"plant.{n}" for n in names] + ["ctrl.u"],
                             outputs=names + ["u"], name="design")
    return Loop(system, plant, ctrl, None)


def _cascade_loop(spec: DesignSpec, gains: RobustPIGains, surface: Surface | None,
                  fns: dict[str, Callable], deadline: Deadline) -> Loop:
    """Plant (30) and controller (32) with K_lam x cancelled; regulation to 0."""
    surface = surface or cascade_surface(spec)
    plant = plants.cascade4(fns["f"], fns["d1"], fns["d2"], params=dict(spec.plant.params))
    ctrl = controllers.cascade_pi(gains, surface.lams, surface.rho_l, u_limits=spec.u_limits)
    return _regulation_loop(spec, plant, ctrl)


def _chain_loop(spec: DesignSpec, gains: RobustPIGains, surface: Surface | None,
                fns: dict[str, Callable], deadline: Deadline) -> Loop:
    """The chain of order n and :func:`robustpi.controllers.chain_pi`; regulation to 0."""
    surface = surface or chain_surface(spec, gains)
    levels = {w: {int(k[2:]): fn for k, fn in fns.items() if k[0] == w} for w in "fd"}
    b = spec.plant.input_gain() if spec.plant.b is not None else 1.0
    plant = plants.chain(spec.plant.n, f=levels["f"], d=levels["d"], b=b,
                         params=dict(spec.plant.params))
    form = spec.controller.form if spec.controller is not None else "cancel"
    ctrl = controllers.chain_pi(gains, surface.lams, surface.rho_l, form=form,
                                u_limits=spec.u_limits)
    return _regulation_loop(spec, plant, ctrl)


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
    plant = plants.second_order(fns["rho"], spec.plant.input_gain(), params=dict(spec.plant.params))
    c = spec.controller
    ctrl = controllers.sliding_pi(gains, c.lam, (c.k_b, c.k_a), form="paper23",
                                  reference=spec.reference is not None, u_limits=spec.u_limits)
    return _tracking_loop(spec, plant, ctrl, ["r", "dr", "ddr"], deadline)


def _first_order_loop(spec: DesignSpec, gains: RobustPIGains, surface: Surface | None,
                      fns: dict[str, Callable], deadline: Deadline) -> Loop:
    """Plant (1) and the robust PI (13)."""
    plant = plants.first_order(fns["rho"], b=spec.plant.input_gain(),
                               params=dict(spec.plant.params))
    ctrl = controllers.robust_pi(gains, reference=spec.reference is not None,
                                 u_limits=spec.u_limits)
    return _tracking_loop(spec, plant, ctrl, ["r"], deadline)


LOOP_BUILDERS: dict[str, Callable[..., Loop]] = {
    "first_order": _first_order_loop,
    "second_order": _second_order_loop,
    "cascade": _cascade_loop,
    "chain": _chain_loop,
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
