"""Interconnections that may mix continuous plants and discrete-time controllers.

``control.interconnect`` refuses blocks with different timebases, yet a
sampled-data loop (a continuous plant, a controller running at period Ts
behind a zero-order hold) is what every real controller is.
:func:`interconnect` accepts them: each discrete block (``dt = Ts > 0``) is
put into the interconnection as a continuous-time *shell* with the same
name, signals, states and params, which carries the discrete block as
``shell.info.sampled_block``. python-control then connects signals by name as
usual, and the one engine (:func:`robustpi.simulate`) runs the discrete
blocks at their sample instants and holds their outputs in between. The
shell's own functions refuse to be called, so a mixed loop cannot be
integrated by mistake as if its discrete update were a derivative.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import control as ct

from .blockinfo import declare, info

__all__ = ["interconnect"]

_COPIED = ("discretization", "uncertainty")


def _refuse(*args: Any) -> Any:
    raise TypeError(
        "this block is a discrete-time block inside a mixed-timebase interconnection; "
        "python-control cannot integrate it: simulate the loop with robustpi.simulate"
    )


def _shell(block: ct.NonlinearIOSystem) -> ct.NonlinearIOSystem:
    """The continuous-time stand-in of a discrete block (module docstring)."""
    if not isinstance(block, ct.NonlinearIOSystem) or isinstance(block, ct.StateSpace):
        raise ValueError(
            f"discrete block {getattr(block, 'name', block)!r} must be a NonlinearIOSystem "
            "(a linear discrete system can be given as ct.nlsys(sys))"
        )
    if block.dt is True:
        raise ValueError(
            f"discrete block '{block.name}' has an unspecified sample time (dt=True); "
            "give it dt = Ts > 0"
        )
    states = {"states": list(block.state_labels)} if block.nstates else {}
    shell = ct.NonlinearIOSystem(
        _refuse if block.nstates else None, _refuse,
        inputs=list(block.input_labels), outputs=list(block.output_labels),
        params=dict(block.params), name=block.name, dt=0, **states,
    )
    rec = info(block)
    declare(shell, kind=rec.kind, discontinuous=rec.discontinuous, gains=rec.gains,
            param_domains=rec.param_domains, param_constraints=rec.param_constraints,
            sampled_block=block)
    for attr in _COPIED:
        if hasattr(block, attr):
            setattr(shell, attr, getattr(block, attr))
    return shell


def interconnect(
    syslist: Sequence[Any],
    connections: Any = None,
    inplist: Any = None,
    outlist: Any = None,
    **kwargs: Any,
) -> ct.InterconnectedSystem:
    """``control.interconnect`` that also accepts discrete-time blocks (sampled-data loops).

    Parameters
    ----------
    syslist : sequence of python-control I/O systems
        Continuous blocks and discrete ones (``NonlinearIOSystem`` with
        ``dt = Ts > 0``, e.g. from :func:`robustpi.digital.discretize`).
    connections, inplist, outlist : optional
        As in :func:`control.interconnect` (signals connected by name when
        ``connections`` is None).
    **kwargs
        Any other keyword of :func:`control.interconnect` (``outputs``,
        ``name``, ``params``, ...).

    Returns
    -------
    control.InterconnectedSystem
        Continuous time; the discrete blocks are shells (module docstring)
        with ``sys.info.sampled_block``, and ``sys.info.sample_time`` is the shortest
        discrete period (None if there is none). Simulate it with
        :func:`robustpi.simulate`.

    Raises
    ------
    ValueError
        If a discrete block is not a NonlinearIOSystem or has ``dt=True``,
        or python-control refuses the interconnection.

    Examples
    --------
    >>> import control as ct, numpy as np, robustpi as rp
    >>> plant = rp.plants.first_order(lambda y, t, p: 0 * y)
    >>> ctrl = ct.nlsys(None, lambda t, x, u, p: -2.0 * u, inputs=["y"], outputs=["u"],
    ...                 name="ctrl", dt=0.1)
    >>> loop = rp.interconnect([plant, ctrl], inplist=[], outlist=["plant.y", "ctrl.u"])
    >>> loop.info.sample_time
    0.1
    >>> resp = rp.simulate(loop, np.linspace(0, 1, 11), initial_state=[1.0])
    >>> float(resp.outputs[0, 1])  # y(0.1) = 1 - 0.1 * 2: u held at -2 on [0, 0.1)
    0.8
    """
    if isinstance(syslist, (str, bytes)) or not isinstance(syslist, Sequence):
        raise ValueError(f"parameter 'syslist' must be a list of I/O systems, got {syslist!r}")
    blocks = []
    periods = []
    for i, sys in enumerate(syslist):
        if not isinstance(sys, ct.InputOutputSystem):
            raise ValueError(f"parameter 'syslist' must hold I/O systems; item {i} is {sys!r}")
        if isinstance(sys, ct.InputOutputSystem) and ct.isdtime(sys, strict=True):
            periods.append(True if sys.dt is True else float(sys.dt))
            blocks.append(_shell(sys))
        elif isinstance(sys, ct.InputOutputSystem) and ct.isdtime(sys) and sys.dt is True:
            raise ValueError(f"block '{sys.name}' has an unspecified timebase (dt=True)")
        else:
            blocks.append(sys)
    if connections is not None:
        kwargs["connections"] = connections
    if inplist is not None:
        kwargs["inplist"] = inplist
    if outlist is not None:
        kwargs["outlist"] = outlist
    try:
        out = ct.interconnect(blocks, **kwargs)
    except (TypeError, ValueError) as err:
        raise ValueError(f"interconnect: {err}") from err
    inner = [info(s).sample_time for s in syslist]
    periods += [p for p in inner if p is not None]
    declare(out, sample_time=min(periods) if periods else None)
    return out
