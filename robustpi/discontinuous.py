"""Simulating loops with a discontinuous (sign-based) right-hand side.

A sign() controller makes the closed-loop vector field discontinuous on
s = 0. Adaptive implicit solvers assume a smooth field: scipy's BDF and Radau
either report success with wrong results (a sign() loop has been seen ending
at position -125 instead of 1) or abort with "required step size is less
than spacing between numbers", and LSODA, which switches to BDF, grinds
through ever smaller steps (a 10 s first-order sign loop did not finish in
minutes). The explicit adaptive methods (RK45, RK23, DOP853) shrink their step
to the tolerance at every crossing and are slow and of unclear accuracy.

What is correct and predictable is a **fixed step**: with step h the sliding
motion is approximated by switching at most every step, |s| stays O(h) (sign
SMC: within k*h plus the perturbation's share) and trajectories converge to
the Filippov solution as h -> 0 (first order in h: the field is
discontinuous, so RK4 is not fourth order here; it is kept because the plant
part is smooth). :func:`robustpi.simulate` with ``method="RK4"`` (or
``"Euler"``) and ``step=h`` does this for any python-control system;
:func:`robustpi.digital.discretize` gives the digital implementation instead.

:func:`robustpi.simulation.check_solver` is the guard used by
:func:`robustpi.simulate`: loops with a block marked ``sys.info.discontinuous =
True`` (the sign-based baselines of :mod:`robustpi.controllers.baselines`) are
refused with every adaptive method.
"""

from __future__ import annotations

import control as ct

from .blockinfo import declare, info
from .interconnection import interconnect
from .simulation import check_solver, is_discontinuous

__all__ = ["check_solver", "closed_loop", "connect_by_name", "is_discontinuous"]


def connect_by_name(
    plant: ct.NonlinearIOSystem,
    controller: ct.NonlinearIOSystem,
    reference: ct.NonlinearIOSystem | None = None,
) -> list[int]:
    """Check the name-based wiring of a loop; return the controller outputs feeding the plant.

    Every controller input must be a plant output or a reference output, and
    every plant input a controller output; the reference must be stateless.
    :func:`closed_loop` calls it before it interconnects the blocks.

    Parameters
    ----------
    plant : control.NonlinearIOSystem
        The plant block (e.g. :func:`robustpi.plants.first_order`, input ``u``,
        output ``y``).
    controller : control.NonlinearIOSystem
        The controller block; its inputs are read from the plant's and the
        reference's outputs by name.
    reference : control.NonlinearIOSystem, optional
        A stateless block whose outputs (``r``, ``dr``, ...) the controller
        may read (:mod:`robustpi.reference`); None when there is none.

    Returns
    -------
    list of int
        For each plant input, in order, the index of the controller output
        of the same name that drives it.

    Raises
    ------
    ValueError
        If ``reference`` has states, or naming the signal that has no source:
        a controller input that is neither a plant nor a reference output, or
        a plant input that is not a controller output.
    AttributeError
        If a block is not a python-control I/O system (it has no labels).

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> from robustpi.discontinuous import connect_by_name
    >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> plant = rp.plants.first_order(lambda y, t, p: 0.5 * np.sin(t))
    >>> connect_by_name(plant, rp.controllers.robust_pi(g))
    [0]
    >>> tracking = rp.controllers.robust_pi(g, reference=True)   # inputs y, r, dr
    >>> connect_by_name(plant, tracking, rp.reference.sinusoid(1.0, 0.5))
    [0]
    >>> connect_by_name(plant, tracking)
    Traceback (most recent call last):
    ...
    ValueError: controller input 'r' is neither a plant output ['y'] nor a reference output []
    """
    for label, blk in (("plant", plant), ("controller", controller)):
        if not isinstance(blk, ct.NonlinearIOSystem):
            raise ValueError(f"parameter '{label}' must be a control.NonlinearIOSystem, got "
                             f"{blk!r}")
    if reference is not None and not isinstance(reference, ct.NonlinearIOSystem):
        raise ValueError(f"parameter 'reference' must be a NonlinearIOSystem, got {reference!r}")
    ref_labels = list(reference.output_labels) if reference is not None else []
    if reference is not None and reference.nstates:
        raise ValueError("parameter 'reference' must be a stateless block")
    for name in controller.input_labels:
        if name not in plant.output_labels and name not in ref_labels:
            raise ValueError(
                f"controller input {name!r} is neither a plant output {plant.output_labels} "
                f"nor a reference output {ref_labels}"
            )
    for name in plant.input_labels:
        if name not in controller.output_labels:
            raise ValueError(
                f"plant input {name!r} is not a controller output {controller.output_labels}"
            )
    return [controller.output_labels.index(n) for n in plant.input_labels]


def closed_loop(
    plant: ct.NonlinearIOSystem,
    controller: ct.NonlinearIOSystem,
    reference: ct.NonlinearIOSystem | None = None,
    *,
    name: str = "loop",
) -> ct.InterconnectedSystem:
    """The feedback loop of a plant and a controller, connected by signal name.

    ``control.interconnect([reference, plant, controller], inplist=[])`` with
    the wiring checked first (:func:`connect_by_name`); the one engine
    evaluates it as fast as a hand-built right-hand side.

    Parameters
    ----------
    plant, controller : control.NonlinearIOSystem
        The blocks; every controller input must be a plant or reference
        output, every plant input a controller output.
    reference : control.NonlinearIOSystem, optional
        A stateless reference block.
    name : str, default "loop"
        Name of the interconnection.

    Returns
    -------
    control.InterconnectedSystem
        No inputs; outputs the plant outputs, the reference outputs and the
        controller outputs; ``discontinuous`` copied from the controller.

    Raises
    ------
    ValueError
        Naming a signal without a source.

    Examples
    --------
    >>> import robustpi as rp
    >>> plant = rp.plants.first_order(lambda y, t, p: 0 * y)
    >>> loop = rp.discontinuous.closed_loop(plant, rp.controllers.sign_smc(1.0))
    >>> loop.output_labels
    ['y', 'u']
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"parameter 'name' must be a non-empty string, got {name!r}")
    connect_by_name(plant, controller, reference)
    blocks = [plant, controller] + ([reference] if reference is not None else [])
    outlist = [f"{plant.name}.{s}" for s in plant.output_labels]
    outputs = list(plant.output_labels)
    if reference is not None:
        outlist += [f"{reference.name}.{s}" for s in reference.output_labels]
        outputs += list(reference.output_labels)
    outlist += [f"{controller.name}.{s}" for s in controller.output_labels]
    outputs += list(controller.output_labels)
    sys = interconnect(blocks, inplist=[], outlist=outlist, outputs=outputs, name=name)
    declare(sys, discontinuous=info(controller).discontinuous)
    return sys
