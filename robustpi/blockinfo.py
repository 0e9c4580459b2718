"""The declared metadata of a robustpi block: one frozen record, ``sys.info``.

Every factory of the package (plants, controllers, the discrete forms, the
differentiator, :func:`robustpi.interconnect`) attaches one :class:`BlockInfo`
to the ``control.NonlinearIOSystem`` it returns; the engine, the digital
forms and the C export read it through :func:`info`, which gives the empty
record for a block built elsewhere (a plain python-control system). The two
records users read directly stay attributes of their own: ``sys.uncertainty``
(an :class:`~robustpi.uncertainty.UncertainSet`) and ``sys.discretization``
(a :class:`~robustpi.digital.Discretization`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["BlockInfo", "declare", "info"]

Constraint = tuple[tuple[str, ...], Callable[[Mapping[str, Any]], Any], str]
"""(keys, test, description): a joint condition on several params (e.g. a Hurwitz tuple)."""


@dataclass(frozen=True)
class BlockInfo:
    """What a robustpi block declares about itself (``sys.info``).

    Parameters
    ----------
    kind : str, optional
        The controller kind ("robust_pi", "sign_smc", ..., "levant_differentiator");
        None for plants and references.
    discontinuous : bool, default False
        The right-hand side contains sign(): adaptive solvers are refused.
    gains : RobustPIGains, optional
        The gains of a robust PI block.
    form : str, optional
        The form of a sliding or chain controller ("cancel", "printed").
    lams : tuple of float, optional
        The surface slopes lam_1, ..., lam_m of a chain controller.
    order : int, optional
        The chain order n of a chain plant or controller.
    input_gain : (float, float), optional
        (b_low, b_high) of a plant's input gain b.
    levels : mapping, optional
        The chain levels of a plant's perturbations f and d.
    param_domains : mapping of str to str
        ``{"ctrl.kp": "positive", ...}``, checked on every override and sample.
    param_constraints : tuple of (keys, test, description)
        Joint conditions on several params, checked likewise.
    output_and_update : callable, optional
        ``f(t, x, u, params) -> (y, dx)``: output and state rate from one
        evaluation of their shared terms (the engine's joint evaluation).
    anatomy : Anatomy, optional
        The pieces of a controller a discrete block was built from.
    sampled_block : control.NonlinearIOSystem, optional
        The discrete block a continuous-time shell of :func:`robustpi.interconnect`
        stands for.
    sample_time : float, optional
        The shortest sample period of the discrete blocks of an interconnection.

    Raises
    ------
    TypeError
        For an unknown field.

    Examples
    --------
    >>> import robustpi as rp
    >>> ctrl = rp.controllers.sign_smc(2.0)
    >>> ctrl.info.kind, ctrl.info.discontinuous, ctrl.info.param_domains
    ('sign_smc', True, {'ctrl.k': 'positive'})
    """

    kind: str | None = None
    discontinuous: bool = False
    gains: Any = None
    form: str | None = None
    lams: tuple[float, ...] | None = None
    order: int | None = None
    input_gain: tuple[float, float] | None = None
    levels: Mapping[str, Any] | None = None
    param_domains: Mapping[str, str] = field(default_factory=dict)
    param_constraints: tuple[Constraint, ...] = ()
    output_and_update: Callable[..., Any] | None = None
    anatomy: Any = None
    sampled_block: Any = None
    sample_time: float | None = None


_EMPTY = BlockInfo()


def info(sys: Any) -> BlockInfo:
    """The :class:`BlockInfo` of ``sys``; the empty record if it declares none.

    Parameters
    ----------
    sys : control.InputOutputSystem or any object
        A block or interconnection.

    Returns
    -------
    BlockInfo
        ``sys.info``, or ``BlockInfo()`` for a system not built by robustpi.

    Raises
    ------
    AttributeError
        Never for a missing record (that gives the empty one); only if reading
        ``sys.info`` itself raises.

    Examples
    --------
    >>> import control as ct, robustpi as rp
    >>> rp.blockinfo.info(ct.nlsys(None, lambda t, x, u, p: u, inputs=1, outputs=1)).kind is None
    True
    """
    rec = getattr(sys, "info", None)
    return rec if isinstance(rec, BlockInfo) else _EMPTY


def declare(sys: Any, **fields: Any) -> BlockInfo:
    """Attach ``sys.info`` with ``fields`` changed (the factories' one way to declare).

    Parameters
    ----------
    sys : control.InputOutputSystem
        The block.
    **fields
        Fields of :class:`BlockInfo`.

    Returns
    -------
    BlockInfo
        The new record (also ``sys.info``).

    Raises
    ------
    TypeError
        For a name that is not a field of :class:`BlockInfo`.

    Examples
    --------
    >>> import control as ct, robustpi as rp
    >>> sys = ct.nlsys(None, lambda t, x, u, p: u, inputs=1, outputs=1)
    >>> rp.blockinfo.declare(sys, discontinuous=True).discontinuous, sys.info.discontinuous
    (True, True)
    """
    rec = dataclasses.replace(info(sys), **fields)
    sys.info = rec
    return rec
