"""The plant kinds a design spec may name, and what each one accepts.

A :class:`PlantKind` says which states a kind has (the names its
expressions see and whose initial values ``plant.<state>0`` give), which
expressions its ``[plant]`` table holds, whether it takes an input gain
``plant.b`` and a ``[controller]`` table, and its default r_bar. Adding a
kind is adding an entry to :data:`PLANT_KINDS`, a loop builder to
:data:`robustpi.design.loop.LOOP_BUILDERS`, a branch of
:func:`robustpi.design.loop.perturbation` (the plant factory's signature of
rho) and the per-run traces to :data:`robustpi.design.verification.TRACES`;
the spec reader, the checks, the figure and saving need no change.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["MAX_CHAIN_ORDER", "MIN_CHAIN_ORDER", "PLANT_KINDS", "PlantKind"]


@dataclass(frozen=True)
class PlantKind:
    """What a plant kind of a spec accepts.

    Parameters
    ----------
    name : str
        The ``plant.kind`` value.
    states : callable
        ``states(n)``: the state names for the order ``n`` (``None`` unless
        ``order`` is True).
    expressions : dict of str to str
        ``{key: "states" | "t" | "states+t"}``: the expression keys of the
        ``[plant]`` table and the names each one may use (besides the
        parameters).
    input_gain : {"required", "optional", "none"}
        Whether ``plant.b`` (the input gain, b_low > 0) is given.
    controller : bool
        Whether a ``[controller]`` table (lam, k_b, k_a of (23)) is read.
    tracking : bool
        Whether a ``[reference]`` may be tracked (else regulation to 0).
    order : bool
        Whether ``plant.n`` (the order of a chain of integrators) is read.
        Such a kind's expressions are tables keyed by level 1..n
        (``[plant.f] 2 = "..."``), each optional.
    rbar_default : callable or None
        ``rbar_default(b_low)``: r_bar (the bound on |rho|, whose lumped r_bar/b_low
        the conditions use) when ``requirements.rbar`` is absent.
    reference_order : int
        How many derivatives of the reference the controller feeds forward.
    variable : str
        The name of the controlled variable in reports (``"e"``, ``"sigma"``).
    variable_label : str
        Its definition, for the figure's axis (``"|e| = |y - r|"``).
    perturbation : str
        The perturbation the conditions bound, for reports (``"|rho|"``).

    Examples
    --------
    >>> PLANT_KINDS["second_order"].states(None)
    ('x1', 'x2')
    """

    name: str
    states: Callable[[int | None], tuple[str, ...]]
    expressions: dict[str, str]
    input_gain: str = "none"
    controller: bool = False
    tracking: bool = True
    order: bool = False
    rbar_default: Callable[[float], float] | None = None
    reference_order: int = 1
    variable: str = "e"
    variable_label: str = "|e| = |y - r|"
    perturbation: str = "|rho|"

    def names(self, key: str, n: int | None, params: Any) -> set[str]:
        """The names the expression ``key`` may use."""
        which = self.expressions[key]
        names = set(params)
        if "states" in which:
            names |= set(self.states(n))
        if "t" in which.split("+"):
            names.add("t")
        return names


def _chain_states(n: int | None) -> tuple[str, ...]:
    return tuple(f"x{i}" for i in range(1, (n or 0) + 1))


def _fixed(*names: str) -> Callable[[int | None], tuple[str, ...]]:
    def states(n: int | None) -> tuple[str, ...]:
        return names

    return states


PLANT_KINDS: dict[str, PlantKind] = {
    "first_order": PlantKind(
        "first_order", _fixed("y"), {"rho": "states+t"}, reference_order=1, variable="e",
        input_gain="optional",
    ),
    "second_order": PlantKind(
        "second_order", _fixed("x1", "x2"), {"rho": "states+t"}, input_gain="required",
        controller=True, rbar_default=lambda b_low: 1.0, reference_order=2,
        variable="sigma", variable_label="|sigma| = |lam*e1 + e2|", perturbation="|p| of (25)",
    ),
    "cascade": PlantKind(
        "cascade", _fixed("x1", "x2", "x3", "x4"), {"f": "states", "d1": "t", "d2": "t"},
        tracking=False, rbar_default=lambda b_low: 0.5, variable="sigma",
        variable_label="|sigma| = |x4 + lam.(x1, x2, x3)|", perturbation="|p| of (31)",
    ),
    "chain": PlantKind(
        "chain", _chain_states, {"f": "states", "d": "t"}, input_gain="optional",
        tracking=False, order=True, rbar_default=lambda b_low: 0.5 * b_low, variable="sigma",
        variable_label="|sigma| = |x_n + lam.(x1, ..., x_(n-1))|", perturbation="|p| of (31)",
    ),
}
"""The plant kinds: ``first_order`` (1) with the robust PI (13); ``second_order``
(21) with (23) on sigma = lam*e1 + e2; ``cascade`` (30) with (32) and (35);
``chain``, the chain of integrators of order n = 2..20
(:func:`robustpi.plants.chain`) with :func:`robustpi.controllers.chain_pi`,
designed by :func:`robustpi.tuning.design_chain`."""

MIN_CHAIN_ORDER = 2
"""The smallest ``plant.n`` of a chain spec (n = 1 is the ``first_order`` kind)."""

MAX_CHAIN_ORDER = 20
"""The largest ``plant.n`` of a chain spec (the Lyapunov certificate falls about
4.4x per order, docs/notes.rst, so larger chains cannot be certified anyway)."""
