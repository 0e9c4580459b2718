"""Registry of the public API for tests/test_fuzz_api.py (issue 12, item 6).

Every public callable of robustpi (found by walking ``robustpi.__all__`` and the
``__all__`` of every public module) must have an entry here, or test_fuzz_api fails.

An entry is a :class:`Fuzz` (a valid baseline call plus the domain of each argument to
fuzz) or an :class:`Exempt` (a reason why the callable is not fuzzed here). For a
:class:`Fuzz`, each argument listed in ``domains`` is replaced, one at a time, by every
bad value of its domain's families (test_fuzz_api.FAMILIES); the call must raise
ValueError or TypeError naming the argument. Two escape hatches, each with its reason:

* ``allowed[(arg, family)]``: the call may return normally with that bad value;
* ``known[arg]``: the library is wrong there today, and the file's owner must fix it; the
  test for that argument is ``xfail(strict=True)``, so the fix turns it into a pass that
  must be recorded by deleting the line.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import loops
import numpy as np

import robustpi as rp
from robustpi.paper import example1, example2

__all__ = ["Exempt", "FAMILIES", "Fuzz", "REGISTRY", "resolve"]


@dataclass(frozen=True)
class Fuzz:
    """A valid baseline call ``target(**kwargs())`` and the domains of its arguments."""

    kwargs: Callable[[], dict[str, Any]]
    domains: dict[str, str]
    target: Callable[[], Callable] | None = None
    """For methods: a factory of the bound method; by default the registry key resolved."""
    known: dict[str, str] = field(default_factory=dict)
    allowed: dict[tuple[str, str], str] = field(default_factory=dict)
    names: dict[str, tuple[str, ...]] = field(default_factory=dict)
    """Other names by which a message may name an argument (e.g. a plant's ``params``)."""


@dataclass(frozen=True)
class Exempt:
    """Not fuzzed here, with the reason."""

    reason: str


def resolve(path: str) -> Any:
    """The object at a dotted path such as ``"robustpi.tuning.z_bound"``: attributes first,
    modules where an attribute is not there yet (a submodule not imported by its package)."""
    import importlib

    parts = path.split(".")
    obj = importlib.import_module(parts[0])
    for i, attr in enumerate(parts[1:], start=1):
        try:
            obj = getattr(obj, attr)
        except AttributeError:
            obj = importlib.import_module(".".join(parts[: i + 1]))
    return obj


def FAMILIES(base: dict[str, dict[str, Any]]) -> dict[str, dict[str, object]]:  # noqa: N802
    """Families of bad values added by the second audit, built on test_fuzz_api's ``base``.

    * ``rtol``: a relative tolerance, in (0, 1): the positive family, plus 1 and 1e3 (no
      correct digit asked for, which the engine used to accept);
    * ``optional bool``: a switch whose None means "decide for me" (``progress``): strings
      and numbers are refused, not tested for truth (``"yes"``, ``1``, ``0``).
    """
    return {
        "rtol": {**base["positive"], "one": 1.0, "huge": 1e3},
        "optional bool": {"string": "yes", "empty string": "", "one": 1, "zero": 0,
                          "float": 2.0},
    }


# -- baseline objects -------------------------------------------------------------------------
def gains() -> rp.RobustPIGains:
    """Example 1 of the paper."""
    return example1.GAINS


def first_order_loop():
    return loops.first_order_loop(lambda y, t, p: p["a"] + 0 * y, params={"a": 0.5},
                                  outputs=None)


def uset() -> rp.UncertainSet:
    return rp.UncertainSet([rp.UncertainReal(1.0, plusminus=0.5, name="a"),
                            rp.UncertainReal(2.0, range=(1.0, 3.0), name="b")])


T = np.linspace(0.0, 1.0, 11)
U = np.sin(10 * T)
CASCADE_LAMS = (1.0, 3.0, 3.0)

POS, NONNEG, FIN = "positive", "nonnegative", "finite"
_NO_LUMPED = "lumped=None is the documented default: the lumped bound is r_bar/b_low"
COUNT, ARRAY, TIMES = "count", "array", "times"
CALL, GAINS, CHOICE = "callable", "gains", "choice"

LEAD = "lead (simulation front door: simulation.py, ensemble, discontinuous, sampled)"
ELEMENTWISE = ("a broadcasting block function: NaN and inf propagate elementwise as in numpy "
               "(sat(inf, M) = M is the right answer), and checking every call inside a "
               "right-hand side would cost every simulation")


def _elementwise(arg: str) -> dict[tuple[str, str], str]:
    return {(arg, fam): ELEMENTWISE for fam in ("NaN", "+inf", "-inf")}


_BASELINE = {"lam": POS, "reference": "bool", "gain": CALL, "name": "name"}
"""The arguments every baseline controller of robustpi.controllers.baselines shares."""
_ORDER_ZERO = ("order = 0 is documented: the reference r alone, for a loop that feeds no "
               "derivative forward (tests/test_fuzz_legit.py)")

REGISTRY: dict[str, Fuzz | Exempt] = {
    # -- nonlinearities, gains ----------------------------------------------------------------
    "robustpi.sat": Fuzz(lambda: {"x": np.array([0.5, -2.0]), "M": 1.0},
                         {"x": ARRAY, "M": POS},
                         allowed=_elementwise("x") | {
                             ("M", "wrong shape"): "M broadcasts against x (per-sample M1)"}),
    "robustpi.Gamma": Fuzz(lambda: {"alpha": rp.ARCTAN, "beta0": 1.0, "beta1": 1.0,
                                    "kappa": 0.5},
                           {"beta0": POS, "beta1": NONNEG, "kappa": POS}),
    "robustpi.Gamma.inverse": Fuzz(lambda: {"v": 0.5}, {"v": ARRAY},
                                   target=lambda: rp.Gamma(rp.ARCTAN, 1, 1, 0.5).inverse),
    "robustpi.Sigmoid": Exempt("a data class of four functions: the built-in ARCTAN, TANH and "
                               "ALGEBRAIC are the supported sigmoids (test_nonlinearities)"),
    "robustpi.ARCTAN": Fuzz(lambda: {"x": np.array([0.1, 2.0])}, {"x": ARRAY},
                            target=lambda: rp.ARCTAN,
        allowed=_elementwise("x")),
    "robustpi.TANH": Fuzz(lambda: {"x": np.array([0.1, 2.0])}, {"x": ARRAY},
                          target=lambda: rp.TANH,
        allowed=_elementwise("x")),
    "robustpi.ALGEBRAIC": Fuzz(lambda: {"x": np.array([0.1, 2.0])}, {"x": ARRAY},
                               target=lambda: rp.ALGEBRAIC,
        allowed=_elementwise("x")),
    "robustpi.nonlinearities.gamma_value": Fuzz(
        lambda: {"alpha": rp.ARCTAN, "s": np.array([0.1, 1.0]), "beta0": 1.0, "beta1": 1.0,
                 "kappa": 0.5},
        {"s": ARRAY},
        allowed=_elementwise("s"),
    ),
    "robustpi.nonlinearities.gamma_derivative": Fuzz(
        lambda: {"alpha": rp.ARCTAN, "s": np.array([0.1, 1.0]), "beta0": 1.0, "beta1": 1.0,
                 "kappa": 0.5},
        {"s": ARRAY},
        allowed=_elementwise("s"),
    ),
    "robustpi.RobustPIGains": Fuzz(
        lambda: {"kp": 3.0, "kd": 1.0, "L": 50.0, "M1": 3.0, "M2": 2.0,
                 "gamma": rp.Gamma(rp.ARCTAN, 1, 1, 0.5)},
        {"kp": POS, "kd": POS, "L": POS, "M1": POS, "M2": POS, "gamma": GAINS},
    ),
    # -- uncertainty (owned here) ---------------------------------------------------------------
    "robustpi.UncertainReal": Fuzz(lambda: {"nominal": 1.0, "plusminus": 0.5},
                                   {"nominal": FIN, "plusminus": NONNEG, "name": "label"}),
    "robustpi.UncertainReal.sample": Fuzz(lambda: {"nsamples": 5, "rng": 0}, {"nsamples": COUNT},
                                          target=lambda: rp.UncertainReal(1, plusminus=1).sample),
    "robustpi.UncertainReal.grid": Fuzz(lambda: {"npoints": 5}, {"npoints": COUNT},
                                        target=lambda: rp.UncertainReal(1, plusminus=1).grid),
    "robustpi.UncertainSet": Fuzz(lambda: {"params": list(uset())}, {"params": "uset"}),
    "robustpi.UncertainSet.sample": Fuzz(lambda: {"nsamples": 5, "rng": 0}, {"nsamples": COUNT},
                                         target=lambda: uset().sample),
    "robustpi.UncertainSet.grid": Fuzz(lambda: {"npoints": 3}, {"npoints": COUNT},
                                       target=lambda: uset().grid),
    "robustpi.UncertainSet.contains": Fuzz(lambda: {"values": {"a": 1.0, "b": 2.0}},
                                           {"values": "mapping"}, target=lambda: uset().contains),
    "robustpi.uncertainty.split_uncertain": Fuzz(
        lambda: {"name": "plant", "values": {"a": rp.UncertainReal(1, plusminus=1)}},
        {"name": "name", "values": "mapping"},
    ),
    "robustpi.uncertainty.uncertain_parameters": Exempt(
        "variadic over systems; a non-system argument is covered by test_gains_and_uncertainty"),
    # -- metrics (owned here) --------------------------------------------------------------------
    "robustpi.metrics.signal": Fuzz(lambda: {"t": T, "x": U}, {"t": TIMES, "x": ARRAY}),
    "robustpi.metrics.chattering": Fuzz(lambda: {"t": T, "u": U, "after": 0.2},
                                        {"t": TIMES, "u": ARRAY, "after": FIN}),
    "robustpi.metrics.high_frequency_share": Fuzz(
        lambda: {"t": T, "u": U, "cutoff": 1.0}, {"t": TIMES, "u": ARRAY, "cutoff": POS}),
    "robustpi.metrics.reaching_time": Fuzz(lambda: {"t": T, "s": U, "band": 0.5},
                                           {"t": TIMES, "s": ARRAY, "band": POS}),
    "robustpi.metrics.control_effort": Fuzz(lambda: {"t": T, "u": U, "after": 0.2},
                                            {"t": TIMES, "u": ARRAY, "after": FIN}),
    "robustpi.metrics.observed_bound": Fuzz(lambda: {"t": T, "s": U, "after": 0.2},
                                            {"t": TIMES, "s": ARRAY, "after": FIN}),
    "robustpi.metrics.ise": Fuzz(lambda: {"t": T, "e": U, "after": 0.2},
                                 {"t": TIMES, "e": ARRAY, "after": FIN}),
    "robustpi.metrics.iae": Fuzz(lambda: {"t": T, "e": U, "after": 0.2},
                                 {"t": TIMES, "e": ARRAY, "after": FIN}),
    # -- tuning ----------------------------------------------------------------------------------
    "robustpi.tuning.check_conditions": Fuzz(
        lambda: {"gains": gains(), "rbar": 1.5, "delta": 1e-3, "b_low": 1.0},
        {"gains": GAINS, "rbar": POS, "delta": POS, "b_low": POS, "bound": CHOICE,
         "lumped": POS}, allowed={("lumped", "None"): _NO_LUMPED}),
    "robustpi.tuning.coarse_bound": Fuzz(lambda: {"gains": gains(), "method": "exact"},
                                         {"gains": GAINS, "method": CHOICE}),
    "robustpi.tuning.effective_k": Fuzz(lambda: {"gains": gains(), "b_low": 1.0},
                                        {"gains": GAINS, "b_low": POS}),
    "robustpi.tuning.g_function": Fuzz(lambda: {"gains": gains(), "rbar": 1.5},
                                       {"gains": GAINS, "rbar": POS, "b_low": POS,
                                        "lumped": POS}, allowed={("lumped", "None"): _NO_LUMPED}),
    "robustpi.tuning.ultimate_bound": Fuzz(lambda: {"gains": gains(), "rbar": 1.5},
                                           {"gains": GAINS, "rbar": POS, "b_low": POS,
                                            "lumped": POS},
                                           allowed={("lumped", "None"): _NO_LUMPED}),
    "robustpi.tuning.z_bound": Fuzz(
        lambda: {"gains": gains(), "rbar": 1.5, "delta": 1e-3, "method": "derived",
                 "y_bound": "exact", "b_low": 1.0},
        {"gains": GAINS, "rbar": POS, "delta": POS, "method": CHOICE, "y_bound": CHOICE,
         "b_low": POS, "lumped": POS}, allowed={("lumped", "None"): _NO_LUMPED}),
    "robustpi.tuning.guaranteed_bound": Fuzz(
        lambda: {"gains": gains(), "rbar": 1.5, "delta": 1e-3, "b_low": 1.0},
        {"gains": GAINS, "rbar": POS, "delta": POS, "b_low": POS, "lumped": POS},
        allowed={("lumped", "None"): _NO_LUMPED}),
    "robustpi.tuning.check_vanishing": Fuzz(
        lambda: {"gains": gains(), "rho_b": lambda y: 0.1 * np.abs(np.sin(y)), "y_range": 10.0,
                 "rbar_b": 0.1, "delta": 1e-3, "npoints": 401},
        {"gains": GAINS, "rho_b": CALL, "y_range": POS, "rbar_b": POS, "delta": POS,
         "npoints": COUNT}),
    "robustpi.tuning.design_first_order": Fuzz(
        lambda: {"rbar": 1.5, "ybar": 0.01},
        {"rbar": POS, "ybar": POS, "alpha": GAINS, "beta0": POS, "beta1": NONNEG, "kappa": POS,
         "kp": POS, "k": POS, "margin": POS, "delta": POS, "b_low": POS, "lumped": POS},
        allowed={("lumped", "None"): _NO_LUMPED,
                 ("b_low", "None"): "b_low=None is the documented default (b_low = 1)"}),
    "robustpi.tuning.lumped_bound": Fuzz(lambda: {"b_low": 0.5}, {"b_low": POS}),
    "robustpi.tuning.sliding_bounds": Fuzz(
        lambda: {"gains": gains(), "rbar": 1.5, "lam": 1.0, "delta": 1e-3},
        {"gains": GAINS, "rbar": POS, "lam": POS, "delta": POS, "b_low": POS, "lumped": POS},
        allowed={("lumped", "None"): _NO_LUMPED}),
    "robustpi.tuning.estimate_rbar": Exempt(
        "samples a plant over a region with uncertainty; its arguments are validated in "
        "test_second_order (bad plant, region, form)"),
    "robustpi.tuning.companion": Fuzz(lambda: {"lams": CASCADE_LAMS}, {"lams": "vector3"}),
    "robustpi.tuning.hurwitz_check": Fuzz(lambda: {"lams": CASCADE_LAMS}, {"lams": "vector3"}),
    "robustpi.tuning.solve_lyapunov": Fuzz(lambda: {"lams": CASCADE_LAMS},
                                           {"lams": "vector3", "Q": ARRAY}),
    # kappa (the growth bound |f| <= kappa*||x|| of (30)/(35)) and sigma_bar (the bound on
    # |sigma|) are NONNEG, not POS: kappa = 0 is a chain without mismatched nonlinearity
    # (f = 0; the Lyapunov argument then needs only A_lam Hurwitz), and sigma_bar = 0 an
    # ideal sliding mode (sigma = 0 reached, as by the sign-based baselines); both give
    # finite, non-vacuous bounds, checked against closed forms and simulation in
    # tests/test_fuzz_legit.py. Zero is accepted exactly as d_bar = 0 always was.
    "robustpi.tuning.lyapunov_check": Fuzz(lambda: {"lams": CASCADE_LAMS, "kappa": 0.02},
                                           {"lams": "vector3", "kappa": NONNEG, "Q": ARRAY}),
    "robustpi.tuning.design_lambdas": Fuzz(lambda: {"kappa": 0.02, "n_starts": 1},
                                           {"kappa": NONNEG, "n_starts": COUNT, "n": "order",
                                            "lam_max": POS}),
    "robustpi.tuning.perturbation_bounds": Fuzz(
        lambda: {"lams": CASCADE_LAMS, "kappa": 0.02, "d_bar": 0.02, "sigma_bar": 0.005},
        {"lams": "vector3", "kappa": NONNEG, "d_bar": NONNEG, "sigma_bar": NONNEG}),
    "robustpi.tuning.reduced_ultimate_bound": Fuzz(
        lambda: {"lams": CASCADE_LAMS, "kappa": 0.02, "d_bar": 0.02, "sigma_bar": 0.005},
        {"lams": "vector3", "kappa": NONNEG, "d_bar": NONNEG, "sigma_bar": NONNEG,
         "theta": POS}),
    "robustpi.tuning.cascade_rho": Fuzz(
        lambda: {"lams": CASCADE_LAMS, "kappa": 0.02, "d1_bar": 0.02, "d2_bar": 0.5},
        {"lams": "vector3", "kappa": NONNEG, "d1_bar": NONNEG, "d2_bar": NONNEG, "rbar": POS,
         "form": CHOICE, "rho0_min": NONNEG}),
    "robustpi.tuning.CascadeRho": Fuzz(lambda: {"rho0": 1.0, "rho1": 0.1, "rbar": 0.5},
                                       {"rho0": POS, "rho1": NONNEG, "rbar": POS,
                                        "form": CHOICE, "b_low": POS}),
    # -- reports (owned here) --------------------------------------------------------------------
    "robustpi.tuning.Check": Fuzz(lambda: {"name": "x > y", "lhs": 2.0, "rhs": 1.0,
                                           "relation": ">"},
                                  {"lhs": FIN, "rhs": FIN, "relation": CHOICE, "name": "label"}),
    "robustpi.tuning.Report": Fuzz(lambda: {"title": "r", "checks": ()},
                                   {"title": "label", "checks": "checks"}),
    # -- controllers -----------------------------------------------------------------------------
    "robustpi.controllers.robust_pi": Fuzz(lambda: {"gains": gains()},
                                           {"gains": GAINS, "rho_u": CALL, "reference": "bool",
                                            "name": "name"}),
    "robustpi.controllers.sliding_pi": Fuzz(
        lambda: {"gains": gains(), "lam": 1.0, "rho_l": (2.0, 0.5)},
        {"gains": GAINS, "lam": POS, "form": CHOICE, "reference": "bool", "name": "name",
         "params": "mapping"}),
    "robustpi.controllers.cascade_pi": Fuzz(
        lambda: {"gains": gains(), "lams": CASCADE_LAMS,
                 "rho_l": rp.tuning.cascade_rho(CASCADE_LAMS, 0.02, 0.02, 0.5)},
        {"gains": GAINS, "lams": "vector3", "form": CHOICE, "name": "name"}),
    "robustpi.controllers.sign_smc": Fuzz(lambda: {"k": 2.0},
                                          {"k": POS, "variable": CHOICE, **_BASELINE}),
    "robustpi.controllers.boundary_layer_smc": Fuzz(lambda: {"k": 2.0, "phi": 0.01},
                                                    {"k": POS, "phi": POS, "variable": CHOICE,
                                                     **_BASELINE}),
    "robustpi.controllers.super_twisting": Fuzz(lambda: {"k1": 2.0, "k2": 1.5},
                                                {"k1": POS, "k2": POS, "variable": CHOICE,
                                                 **_BASELINE}),
    "robustpi.controllers.twisting": Fuzz(lambda: {"r1": 2.0, "r2": 1.0},
                                          {"r1": POS, "r2": POS, "reference": "bool",
                                           "gain": CALL, "name": "name"}),
    "robustpi.controllers.linear_pi": Fuzz(lambda: {"kp": 2.0, "ki": 1.0},
                                           {"kp": POS, "ki": NONNEG, "variable": CHOICE,
                                            **_BASELINE}),
    "robustpi.tuning.super_twisting_gains": Fuzz(lambda: {"C": 1.0},
                                                      {"C": POS, "k2_ratio": POS,
                                                       "margin": POS}),
    "robustpi.tuning.twisting_gains": Fuzz(lambda: {"C": 1.0},
                                                {"C": POS, "Km": POS, "KM": POS, "margin": POS}),
    # C (the bound on |drho/dt| or |phi|) is NONNEG: C = 0 is the documented unperturbed
    # case (then any positive gains converge), tested in tests/test_fuzz_legit.py
    "robustpi.tuning.check_super_twisting": Fuzz(lambda: {"k1": 2.0, "k2": 1.5, "C": 1.0},
                                                      {"k1": POS, "k2": POS, "C": NONNEG}),
    "robustpi.tuning.check_twisting": Fuzz(lambda: {"r1": 2.0, "r2": 1.0, "C": 0.1},
                                                {"r1": POS, "r2": POS, "C": NONNEG, "Km": POS,
                                                 "KM": POS}),
    "robustpi.tuning.baseline.sign_smc_reaching_time": Exempt(
        "a closed-form helper of the baseline comparison; see test_baselines"),
    "robustpi.controllers.example_rho_l": Exempt(
        "a broadcasting block function rho_l(e1, e2, p) called inside simulations; it "
        "computes on arrays as numpy does"),
    "robustpi.controllers.surfaces.Surface": Exempt(
        "the record the surface factories below build; not constructed by users"),
    "robustpi.controllers.surfaces.output_error": Fuzz(lambda: {"reference": False},
                                                       {"reference": "bool"}),
    "robustpi.controllers.surfaces.sliding_variable": Fuzz(lambda: {"lam": 1.0},
                                                           {"lam": POS, "reference": "bool"}),
    "robustpi.controllers.surfaces.cascade_variable": Fuzz(lambda: {"lams": CASCADE_LAMS},
                                                           {"lams": "vector3", "cancel": "bool"}),
    "robustpi.controllers.surfaces.state_norm": Exempt(
        "a broadcasting block function (the norm of the state signals)"),
    "robustpi.controllers.surfaces.tracking_errors": Exempt(
        "a broadcasting block function (errors from signals)"),
    # -- plants, references ----------------------------------------------------------------------
    "robustpi.plants.first_order": Fuzz(lambda: {"rho": lambda y, t, p: 0 * y, "params": {}},
                                        {"rho": CALL, "params": "mapping", "name": "name",
                                         "b": POS}),
    "robustpi.plants.second_order": Fuzz(lambda: {"rho": lambda x1, x2, t, p: 0 * x1, "b": 1.0},
                                         {"rho": CALL, "b": POS, "params": "mapping",
                                          "name": "name"}),
    "robustpi.plants.cascade4": Fuzz(lambda: {"params": {"kappa": 0.02}},
                                     {"params": "mapping", "name": "name", "b": POS,
                                      "f": CALL, "d1": CALL, "d2": CALL}),
    # mgl_2j = MgL/2J enters rho, not the input gain: any finite value is a plant (0: no
    # gravity load; < 0: the pendulum mounted inverted), so its domain is FIN
    "robustpi.plants.pendulum_dc_motor": Fuzz(lambda: {"inv_J": 0.8},
                                              {"inv_J": POS, "mgl_2j": FIN, "rho": CALL,
                                               "params": "mapping", "name": "name"}),
    "robustpi.reference.sinusoid": Fuzz(lambda: {"amplitude": 1.0, "omega": 0.5, "order": 1},
                                        {"amplitude": FIN, "omega": POS, "order": "order",
                                         "phase": FIN, "offset": FIN, "name": "name"}),
    "robustpi.reference.reference": Fuzz(lambda: {"signals": [lambda t, p: np.sin(t)]},
                                         {"signals": "signals", "params": "mapping",
                                          "name": "name"}),
    "robustpi.plants.default_f": Exempt("a broadcasting block function (f of (30))"),
    "robustpi.plants.default_d1": Exempt("a broadcasting block function (d1 of (30))"),
    "robustpi.plants.default_d2": Exempt("a broadcasting block function (d2 of (30))"),
    "robustpi.laws.pi_output": Exempt("the law itself, a broadcasting block function called "
                                      "inside simulations with validated params"),
    "robustpi.laws.pi_rate": Exempt("the law itself, a broadcasting block function"),
    "robustpi.laws.pi_output_and_rate": Exempt("the law itself, a broadcasting block function"),
    "robustpi.laws.conditional_integration": Exempt("the anti-windup of the law, a "
                                                    "broadcasting block function"),
    "robustpi.interconnect": Fuzz(
        lambda: {"syslist": [rp.plants.first_order(lambda y, t, p: 0 * y),
                             rp.controllers.robust_pi(gains())],
                 "inplist": [], "outlist": ["plant.y", "ctrl.u"]},
        {"syslist": "syslist"}),
    "robustpi.ensemble.driver.Run": Exempt("the engine's run record, built by the front door "
                                           "(robustpi.simulate) after validation"),
    "robustpi.ensemble.driver.Solver": Exempt("the engine's solver record, built by the front "
                                              "door after validation"),
    "robustpi.ensemble.driver.run": Exempt("the engine's driver, called by robustpi.simulate "
                                           "after validation (fuzzed through the front door)"),
    "robustpi.ensemble.engine.check_distinct_params": Exempt(
        "an engine helper called by the front door on systems it has already checked"),
    "robustpi.ensemble.engine.discrete_part": Exempt(
        "an engine helper called by the front door on systems it has already checked"),
    "robustpi.laws.proportional_term": Exempt("the law itself, a broadcasting block function"),
    # -- simulation doors ---------------------------------------------------------------------
    "robustpi.simulation.simulate": Fuzz(
        lambda: {"sys": first_order_loop(), "timepts": T, "initial_state": [0.1, 0.0],
                 "params": {"ctrl.kp": 3.0}, "rtol": 1e-6, "atol": 1e-9},
        {"sys": "system", "timepts": TIMES, "initial_state": "state2", "params": "overrides",
         "rtol": "rtol", "atol": POS, "method": CHOICE, "max_step": POS,
         "progress": "optional bool",
         "metrics": "callable", "max_evaluations": POS}),
    "robustpi.simulate": Fuzz(  # the front door over samples (chunks, keep)
        lambda: {"sys": first_order_loop(), "timepts": T, "samples": {"plant.a": [0.1, 0.2]},
                 "initial_state": [0.1, 0.0], "rtol": 1e-6, "atol": 1e-9},
        {"sys": "system", "timepts": TIMES, "samples": "samples", "initial_state": "state2",
         "params": "overrides", "rtol": "rtol", "atol": POS, "method": CHOICE,
         "chunk_size": COUNT, "keep": CHOICE, "max_step": POS, "progress": "optional bool"}),
    "robustpi.verification.verify": Fuzz(
        lambda: {"sys": first_order_loop(), "uncertain_set": rp.UncertainSet(
            [rp.UncertainReal(0.5, plusminus=0.1, name="plant.a")]), "bound": 0.5,
                 "signal": "plant_y", "after": 0.5, "nsamples": 2, "timepts": T,
                 "initial_state": [0.1, 0.0], "progress": False},
        {"sys": "system", "bound": POS, "signal": "name", "after": FIN, "nsamples": COUNT,
         "timepts": TIMES, "initial_state": "state2", "chunk_size": COUNT,
         "required_share": "share", "include_vertices": "bool",
         "progress": "optional bool"}),
    "robustpi.ensemble.StackedSystem": Fuzz(lambda: {"sys": first_order_loop()},
                                            {"sys": "system"}),
    "robustpi.discontinuous.check_solver": Fuzz(
        lambda: {"sys": first_order_loop(), "method": "LSODA"}, {"method": CHOICE}),
    "robustpi.discontinuous.closed_loop": Fuzz(
        lambda: {"plant": rp.plants.first_order(lambda y, t, p: 0 * y),
                 "controller": rp.controllers.robust_pi(gains())},
        {"plant": "system", "controller": "system", "name": "name"}),
    "robustpi.discontinuous.connect_by_name": Fuzz(
        lambda: {"plant": rp.plants.first_order(lambda y, t, p: 0 * y),
                 "controller": rp.controllers.robust_pi(gains())},
        {"plant": "system", "controller": "system"}),
    "robustpi.discontinuous.is_discontinuous": Exempt(
        "a predicate: it answers False for anything that is not a discontinuous block, "
        "which is its contract"),
    "robustpi.ensemble.EnsembleResponse": Exempt("the result type the engine constructs"),
    "robustpi.verification.VerificationReport": Exempt("the result type verify constructs"),
    "robustpi.ensemble.EnsembleSimulationError": Exempt("an exception class"),
    "robustpi.verification.BandMetrics": Fuzz(
        lambda: {"signal": "y", "bound": 0.5, "after": 0.0},
        {"bound": POS, "after": FIN}),
    "robustpi.display.describe": Fuzz(lambda: {"sys": first_order_loop()}, {"sys": "system"}),
    "robustpi.display.BlockSummary": Exempt("the result type describe constructs"),
}

_PAPER = ("a reproduction of a fixed example of the paper, run by `robustpi reproduce` and "
          "checked against the paper's numbers by its own tests; its inputs are the paper's")
_CLI = ("part of the command line, fuzzed through `robustpi design` with malformed specs by "
        "the CLI fuzz (issue 12 item 6, CLI half)")
_RECORD = "a plain result record (dataclass) built by the code above it"
_EXC = "an exception class"

for _name in ("ExampleResult", "PaperComparison", "cascade.CascadeDesign", "comparison.Case"):
    REGISTRY[f"robustpi.paper.{_name}"] = Exempt(_RECORD)
for _mod, _names in {
    "cascade": ("claims_figure", "constant_d1_case", "design", "figure", "run", "sigma_of",
                "simulate", "switching_d2_case", "system"),
    "comparison": ("cases", "run", "simulate_case", "table"),
    "example1": ("figure", "rho", "run", "simulate", "system"),
    "example2": ("figure", "metrics", "plant_cases", "run", "simulate", "system"),
}.items():
    for _name in _names:
        REGISTRY[f"robustpi.paper.{_mod}.{_name}"] = Exempt(_PAPER)
def _cli_exists(name: str) -> bool:
    """The CLI is a thin shell over robustpi.design; only its existing names are registered."""
    import importlib

    mod, _, attr = f"robustpi.cli.{name}".rpartition(".")
    try:
        return hasattr(importlib.import_module(mod), attr)
    except ImportError:
        return False


for _name in ("build_parser", "discover_examples", "main", "reproduce",
              "design.run_design", "report.paper_caption", "report.write_report", "spec.load_spec",
              "spec.parse_spec"):
    if _cli_exists(_name):
        REGISTRY[f"robustpi.cli.{_name}"] = Exempt(_CLI)
REGISTRY["robustpi.records.Section"] = Exempt(_RECORD)
REGISTRY["robustpi.blockinfo.BlockInfo"] = Exempt("the frozen record the factories attach")
REGISTRY["robustpi.blockinfo.info"] = Exempt(
    "a lookup: any object gives its declared record or the empty one, which is its contract")
REGISTRY["robustpi.blockinfo.declare"] = Exempt(
    "the factories' setter; an unknown field raises TypeError (dataclasses.replace)")
REGISTRY["robustpi.records.paper_caption"] = Exempt(
    "a lookup of the paper's caption in given texts: any string is valid")
REGISTRY["robustpi.records.write_report"] = Exempt(
    "writes the reports of `robustpi reproduce` and `robustpi design`; fuzzed through them")
for _name in ("design.DesignOutcome", "report.Section", "spec.DesignSpec", "spec.Spec"):
    if _cli_exists(_name):
        REGISTRY[f"robustpi.cli.{_name}"] = Exempt(_RECORD)
for _name in ("design.DesignError", "spec.SpecError"):
    if _cli_exists(_name):
        REGISTRY[f"robustpi.cli.{_name}"] = Exempt(_EXC)

# -- what the library gets wrong today (xfail strict, with the owner who must fix it) ---------
KNOWN: dict[tuple[str, str], str] = {
}

# -- bad-looking values that are right to accept ------------------------------------------------
_COMPANION = ("companion(lams) is the companion matrix of s^m + lam_m s^(m-1) + ... + lam_1, "
              "defined for every real polynomial; it is how one sees why lams is not Hurwitz "
              "(its eigenvalues). Every design function that needs a Hurwitz lams checks it "
              "(tests/test_fuzz_legit.py)")
ALLOWED: dict[tuple[str, str, str], str] = {
    ("robustpi.tuning.companion", "lams", "negative"): _COMPANION,
    ("robustpi.tuning.companion", "lams", "zero"): _COMPANION,
    ("robustpi.reference.sinusoid", "order", "zero"): _ORDER_ZERO,
    ("robustpi.plants.second_order", "b", "None"):
        "b=None is the documented default: the paper's b = 1 (issue 13, input gains everywhere)",
    ("robustpi.UncertainReal", "plusminus", "wrong shape"):
        "a pair is the documented asymmetric deviation (down, up)",
    ("robustpi.UncertainReal.sample", "nsamples", "zero"):
        "an empty sample is valid (verify uses nsamples = 0 to check only the vertices)",
    ("robustpi.UncertainSet.sample", "nsamples", "zero"):
        "an empty sample is valid (verify uses nsamples = 0 to check only the vertices)",
    ("robustpi.verification.verify", "nsamples", "zero"):
        "documented: nsamples = 0 checks the vertices only",
    ("robustpi.uncertainty.split_uncertain", "name", "dotted"):
        "a dotted block name still namespaces uniquely (keys are '<name>.<key>')",
    ("robustpi.tuning.Check", "lhs", "+inf"): "an infinite side compares correctly",
    ("robustpi.tuning.Check", "lhs", "-inf"): "an infinite side compares correctly",
    ("robustpi.tuning.Check", "rhs", "+inf"): "an infinite side compares correctly",
    ("robustpi.tuning.Check", "rhs", "-inf"): "an infinite side compares correctly",
    ("robustpi.simulate", "rtol", "None"): "None selects the front door's default",
    ("robustpi.simulate", "atol", "None"): "None selects the front door's default",
    ("robustpi.simulate", "max_step", "None"): "None: no step limit (the default)",
    ("robustpi.simulate", "method", "None"): "None selects the front door's default",
    ("robustpi.simulate", "chunk_size", "None"): "None: one chunk (the default)",
    ("robustpi.simulate", "chunk_size", "huge"):
        "a chunk larger than the ensemble is the whole ensemble (the budget is on samples)",
    ("robustpi.verification.verify", "chunk_size", "None"): "None: one chunk",
    ("robustpi.verification.verify", "chunk_size", "huge"):
        "a chunk larger than the ensemble is the whole ensemble",
    ("robustpi.metrics.observed_bound", "after", "None"):
        "None means the whole record, as for every other metric",
}
for _m in ("chattering", "control_effort", "observed_bound", "ise", "iae"):
    ALLOWED[(f"robustpi.metrics.{_m}", "after", "-inf")] = "after = -inf is the whole record"

for (_path, _arg), _why in KNOWN.items():
    REGISTRY[_path].known[_arg] = _why
for (_path, _arg, _fam), _why in ALLOWED.items():
    REGISTRY[_path].allowed[(_arg, _fam)] = _why
REGISTRY["robustpi.uncertainty.split_uncertain"].names["values"] = ("params",)


# -- issues 11, 13, 14: digital implementation, chains of any order, design objects -----------
def _pendulum_ctrl():
    g = example2.GAINS
    return rp.controllers.sliding_pi(g, 1.0, rp.controllers.example_rho_l, form="example")


REGISTRY.update({
    "robustpi.discretize": Fuzz(
        lambda: {"ctrl": rp.controllers.robust_pi(gains()), "Ts": 1e-2, "method": "implicit",
                 "b_hat": 1.0},
        {"ctrl": "system", "Ts": POS, "method": CHOICE, "b_hat": POS, "delay": NONNEG,
         "compensate": "bool"},
        allowed={("compensate", "None"): "None is the documented default (compensate where "
                 "the form exists)"}),
    "robustpi.digital.band_matrix": Fuzz(
        lambda: {"r": 1.0, "beta": 10.0, "delay": 1.0, "estimate": True},
        {"r": POS, "beta": POS, "delay": NONNEG, "estimate": "bool", "compensated": "bool"}),
    "robustpi.tuning.sampling_check": Fuzz(
        lambda: {"gains": gains(), "Ts": 1e-2, "b_range": (0.5, 1.5), "rbar": 0.5,
                 "band": 0.1},
        {"gains": GAINS, "Ts": POS, "rho": POS, "rho_z": POS, "b_hat": POS, "rbar": POS,
         "lumped": POS, "band": POS, "delay": NONNEG, "form": CHOICE,
         "estimate_disturbance": "bool", "compensate": "bool"},
        allowed={("lumped", "None"): "None is the documented default (rbar gives the bound)",
                 ("compensate", "None"): "None is the documented default (as discretize)"}),
    "robustpi.tuning.sampled_radius": Fuzz(
        lambda: {"gains": gains(), "Ts": 1e-2, "b_range": (0.5, 1.5), "lams": [2.0, 3.0]},
        {"gains": GAINS, "Ts": POS, "rho": POS, "rho_z": POS, "b_hat": POS, "delay": NONNEG,
         "method": CHOICE, "form": CHOICE, "estimate_disturbance": "bool", "compensate": "bool"},
        allowed={("compensate", "None"): "None is the documented default (as discretize)"}),
    "robustpi.tuning.max_sample_period": Fuzz(
        lambda: {"gains": gains(), "b_range": (0.5, 1.5), "method": "implicit"},
        {"gains": GAINS, "rho": POS, "rho_z": POS, "b_hat": POS, "delay": NONNEG,
         "method": CHOICE, "form": CHOICE, "estimate_disturbance": "bool", "compensate": "bool"},
        allowed={("compensate", "None"): "None is the documented default (as discretize)"}),
    "robustpi.tuning.explicit_slope": Fuzz(lambda: {"gains": gains()},
                                           {"gains": GAINS, "rho": POS}),
    "robustpi.tuning.max_explicit_period": Fuzz(lambda: {"gains": gains(), "b_high": 1.0},
                                                {"gains": GAINS, "b_high": POS, "rho": POS}),
    "robustpi.digital.levant_differentiator": Fuzz(lambda: {"lipschitz": 2.0},
                                                   {"lipschitz": POS}),
    "robustpi.plants.chain": Fuzz(lambda: {"n": 3, "b": 1.0},
                                  {"n": "order", "b": POS, "params": "mapping", "name": "name"},
                                  allowed={("b", "None"): "b=None is the documented b = 1"}),
    "robustpi.controllers.chain_pi": Fuzz(
        lambda: {"gains": gains(), "lams": (1.0, 2.0), "rho_l": (1.0, 0.1)},
        {"gains": GAINS, "form": CHOICE, "name": "name"}),
    "robustpi.tuning.chain_rho": Fuzz(
        lambda: {"lams": CASCADE_LAMS, "kappa": {2: 0.02}, "d_bar": {2: 0.02, 4: 0.5}},
        {"rbar": POS, "b": POS, "form": CHOICE, "rho0_min": NONNEG},
        allowed={("rbar", "None"): "rbar=None is the documented default 0.5*b_low"}),
    "robustpi.tuning.lams_from_poles": Exempt(
        "maps an optimiser's unconstrained vector to Hurwitz lambdas; every real vector is valid"),
    "robustpi.tuning.linear_pi_gains": Fuzz(lambda: {"gains": gains(), "rbar": 1.5},
                                            {"gains": GAINS, "rbar": POS, "bound": POS,
                                             "zeta": POS, "b_low": POS}),
    "robustpi.reference.step": Fuzz(lambda: {}, {"amplitude": FIN, "t0": FIN, "rise": POS,
                                                 "offset": FIN, "order": "order",
                                                 "name": "name"},
                                    allowed={("order", "zero"): _ORDER_ZERO}),
    "robustpi.reference.ramp": Fuzz(lambda: {}, {"slope": FIN, "t0": FIN, "rise": POS,
                                                 "offset": FIN, "order": "order",
                                                 "name": "name"},
                                    allowed={("order", "zero"): _ORDER_ZERO}),
    "robustpi.plants.StateGain": Fuzz(lambda: {"fn": lambda x: 1.0 + 0 * x[0], "low": 0.5},
                                      {"fn": CALL, "low": POS, "high": POS},
                                      allowed={("high", "+inf"): "high = inf is the default "
                                               "(no upper bound), the same as high=None"}),
})
_ISSUE_13 = ("chains of any order (issue 13): validated through chain_pi, chain and design_chain, "
             "whose bad inputs tests/test_chain.py and test_input_gain.py check")
_DESIGN = ("the design workflow: its inputs are spec tables, fuzzed as 400 malformed specs by "
           "tests/test_cli_fuzz.py (exit 2 naming the key, the same ValueError from Python)")
_DIGITAL = ("digital implementation (issue 11): reached through discretize and export_c; "
            "tests/test_digital.py and test_codegen.py check their bad inputs")
for _path, _why in {
    "robustpi.codegen.export_c": "writes files; needs a discrete block: test_codegen checks "
                                 "bad blocks, names and reals, test_codegen_float the files",
    "robustpi.codegen.pil.processor_in_the_loop": "needs the ARM toolchain and QEMU; "
                                                  "tests/test_pil.py checks its bad arguments",
    "robustpi.codegen.pil.toolchain": "no arguments: finds the PIL tools (tests/test_pil.py)",
    "robustpi.codegen.pil.PILResult": "the record processor_in_the_loop returns",
    "robustpi.codegen.pil.PILUnavailable": "an exception class",
    "robustpi.cli.pil.add_arguments": "argparse wiring of export-c --pil (tests/test_pil.py)",
    "robustpi.cli.pil.run": "export-c --pil's runner: tests/test_pil.py runs the command",
    "robustpi.codegen.check_name": "export_c's name rule: test_codegen_float checks each "
                                   "refusal (keywords, headers, reserved prefixes, length)",
    "robustpi.controllers.surfaces.chain_states": _ISSUE_13,
    "robustpi.controllers.surfaces.chain_variable": _ISSUE_13,
    "robustpi.hurwitz.is_hurwitz": _ISSUE_13,
    "robustpi.controllers.surfaces.reference_names": _ISSUE_13,
    "robustpi.hurwitz.routh_column": _ISSUE_13,
    "robustpi.plants.gain_bounds": _ISSUE_13,
    "robustpi.plants.input_gain.check_input_gain": _ISSUE_13,
    "robustpi.tuning.ChainDesign": "the record design_chain returns",
    "robustpi.tuning.ChainRho": "the record chain_rho returns",
    "robustpi.tuning.LinearPIGains": "the record linear_pi_gains returns",
    "robustpi.tuning.bounds.lower_gain": _ISSUE_13,
    "robustpi.tuning.chain.level_bounds": _ISSUE_13,
    "robustpi.tuning.design_chain": _ISSUE_13,
    "robustpi.tuning.lyapunov.level_norm": _ISSUE_13,
    "robustpi.digital.Discretization": "the record discretize attaches",
    "robustpi.digital.ImplicitSolveError": "an exception class",
    "robustpi.digital.Measurement": "the record measurement builds",
    "robustpi.digital.differentiator.discrete_differentiator": _DIGITAL,
    "robustpi.digital.differentiator_step": _DIGITAL,
    "robustpi.digital.discretize": "the same function as robustpi.discretize, fuzzed there",
    "robustpi.digital.implicit.implicit_shape": _DIGITAL,
    "robustpi.digital.measurement": _DIGITAL,
    "robustpi.digital.sensing.actuator_limits": _DIGITAL,
    "robustpi.digital.solve_implicit": _DIGITAL,
    "robustpi.verification.WorstParams": "the record VerificationReport.worst_params returns",
    "robustpi.nonlinearities.sigmoid": "a lookup by name: an unknown name raises ValueError "
                                       "naming it (tests/test_serialization.py)",
    "robustpi.paper.chain6.design": _PAPER, "robustpi.paper.chain6.plant": _PAPER,
    "robustpi.paper.chain6.run": _PAPER, "robustpi.paper.chain6.system": _PAPER,
    "robustpi.paper.comparison.settings_of": _PAPER,
}.items():
    REGISTRY[_path] = Exempt(_why)
for _name in ("ControllerSpec", "Design", "DesignOptions", "DesignReport", "DesignSpec",
              "PlantSpec",
              "ReferenceSpec", "Requirements", "VerifySpec", "design",
              "budget.Deadline", "budget.check_memory", "budget.memory_budget",
              "budget.trace_bytes", "box.BoxRange", "box.box_extremes", "box.box_points",
              "expressions.Expression", "expressions.compile_expression",
              "figure.verification_figure", "kinds.PlantKind", "loop.Loop", "loop.Surface",
              "loop.build_loop", "loop.cascade_surface", "loop.chain_inputs", "loop.chain_surface",
              "spec.ChainControllerSpec", "loop.perturbation",
              "loop.reference_block", "numbers.Table", "numbers.number", "numbers.uncertain",
              "numbers.uncertain_to_dict", "tomlio.dumps", "tomlio.loads", "tomlio.read_toml",
              "verification.DesignVerification", "verification.plant_points",
              "verification.run_verification"):
    REGISTRY[f"robustpi.design.{_name}"] = Exempt(_DESIGN)
REGISTRY["robustpi.design.load"] = Exempt(
    "reads a saved design: every malformed shape of every table of a tampered design.toml "
    "(string, number, array, boolean, table where another belongs) raises SpecError naming "
    "the key, through from_dict and through a file on disk (tests/test_cli_load.py)")
for _name in ("DesignCheckWarning", "DesignError", "DesignTimeout", "SpecError"):
    REGISTRY[f"robustpi.design.{_name}"] = Exempt("an exception or warning class")
