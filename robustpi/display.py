"""Rich summaries of blocks and interconnections for Jupyter and the terminal.

``describe(sys)`` returns a :class:`BlockSummary`: its ``str`` is a plain-text
table and its ``_repr_html_`` an HTML table, so a notebook cell ending in
``rp.display.describe(loop)`` shows the block's signals, states, parameters
(with the uncertain ones' ranges), the gains of a robust PI block and, for an
interconnection, one row per subsystem.
"""

from __future__ import annotations

import html
from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np

from .blockinfo import info
from .uncertainty import uncertain_parameters

__all__ = ["BlockSummary", "describe"]


def _fmt(value: Any) -> str:
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.6g}"
    if isinstance(value, np.ndarray):
        return np.array2string(value, precision=4, threshold=8)
    return repr(value) if not isinstance(value, str) else value


@dataclass(frozen=True)
class BlockSummary:
    """A readable summary of a ``control.NonlinearIOSystem`` (see :func:`describe`).

    A record that :func:`describe` fills in; the constructor stores its
    values as given. ``str()`` gives a text summary, Jupyter an HTML table.

    Parameters
    ----------
    name : str
        System name.
    kind : str
        Python class name of the system (``"NonlinearIOSystem"``,
        ``"InterconnectedSystem"``, ...).
    inputs : list of str
        Input labels.
    outputs : list of str
        Output labels.
    states : list of str
        State labels.
    params : dict, default {}
        Parameter values (namespaced keys), as python-control stores them.
    uncertain : dict of str to (low, high), default {}
        Ranges of the uncertain parameters.
    gains : RobustPIGains, optional
        The :class:`~robustpi.RobustPIGains` of a robust PI block.
    subsystems : list of BlockSummary, default []
        For an interconnection, one summary per subsystem.

    Raises
    ------
    TypeError
        When ``name``, ``kind``, ``inputs``, ``outputs`` or ``states`` is
        missing (the dataclass constructor; values are not checked).

    Examples
    --------
    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> s = rp.display.describe(rp.controllers.robust_pi(g))
    >>> s.name, s.inputs, s.outputs, s.states, s.params["ctrl.kp"]
    ('ctrl', ['y'], ['u'], ['z'], 3.0)
    >>> print(rp.display.BlockSummary("p", "NonlinearIOSystem", ["u"], ["y"], ["y"]))
    NonlinearIOSystem 'p'
      inputs:  u
      outputs: y
      states:  y
    """

    name: str
    kind: str
    inputs: list[str]
    outputs: list[str]
    states: list[str]
    params: dict[str, Any] = field(default_factory=dict)
    uncertain: dict[str, tuple[float, float]] = field(default_factory=dict)
    gains: Any = None
    subsystems: list[BlockSummary] = field(default_factory=list)

    def _param_rows(self) -> list[tuple[str, str, str]]:
        rows = []
        for key, value in self.params.items():
            span = self.uncertain.get(key)
            rng = f"[{span[0]:.6g}, {span[1]:.6g}]" if span else ""
            rows.append((key, _fmt(value), rng))
        return rows

    def __str__(self) -> str:
        lines = [f"{self.kind} '{self.name}'"]
        lines.append(f"  inputs:  {', '.join(self.inputs) or '(none)'}")
        lines.append(f"  outputs: {', '.join(self.outputs) or '(none)'}")
        lines.append(f"  states:  {', '.join(self.states) or '(none)'}")
        if self.gains is not None:
            lines.append(f"  gains:   {self.gains!r}")
        for sub in self.subsystems:
            lines.append(
                f"  block {sub.name}: {', '.join(sub.inputs) or '-'} -> "
                f"{', '.join(sub.outputs) or '-'} (states {', '.join(sub.states) or '-'})"
            )
        rows = self._param_rows()
        if rows:
            width = max(len(r[0]) for r in rows)
            lines.append("  params:")
            for key, value, rng in rows:
                lines.append(f"    {key:<{width}}  {value}" + (f"  uncertain in {rng}" if rng
                                                                else ""))
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        esc = html.escape
        out = [f"<table><caption><b>{esc(self.kind)} '{esc(self.name)}'</b></caption>"]
        for label, items in (("inputs", self.inputs), ("outputs", self.outputs),
                             ("states", self.states)):
            out.append(f"<tr><th>{label}</th><td colspan='2'>"
                       f"{esc(', '.join(items) or '(none)')}</td></tr>")
        if self.gains is not None:
            out.append(f"<tr><th>gains</th><td colspan='2'>{esc(repr(self.gains))}</td></tr>")
        for sub in self.subsystems:
            out.append(
                f"<tr><th>block {esc(sub.name)}</th><td colspan='2'>"
                f"{esc(', '.join(sub.inputs) or '-')} &rarr; {esc(', '.join(sub.outputs) or '-')}"
                f" (states {esc(', '.join(sub.states) or '-')})</td></tr>"
            )
        rows = self._param_rows()
        if rows:
            out.append("<tr><th>parameter</th><th>value</th><th>uncertain range</th></tr>")
            out += [f"<tr><td>{esc(k)}</td><td>{esc(v)}</td><td>{esc(r)}</td></tr>"
                    for k, v, r in rows]
        out.append("</table>")
        return "".join(out)

    def __repr__(self) -> str:
        return f"<BlockSummary {self.kind} '{self.name}'>"


def describe(sys: ct.InputOutputSystem | Any) -> BlockSummary:
    """Summarise a block or an interconnection: signals, states, params, gains.

    Parameters
    ----------
    sys : control.InputOutputSystem or robustpi.design.Design
        A robustpi block, any python-control system, an interconnection, or a
        design (its closed loop ``design.loop`` is summarised).

    Returns
    -------
    BlockSummary
        Renders as text (``str``) and as an HTML table in Jupyter.

    Raises
    ------
    ValueError
        If ``sys`` is not a python-control input/output system.

    Examples
    --------
    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> print(rp.display.describe(rp.controllers.robust_pi(g)).inputs)
    ['y']
    """
    if not isinstance(sys, ct.InputOutputSystem) and hasattr(sys, "spec") and isinstance(
        getattr(sys, "loop", None), ct.InputOutputSystem
    ):
        sys = sys.loop  # a robustpi.design.Design
    if not isinstance(sys, ct.InputOutputSystem):
        raise ValueError(
            f"parameter 'sys' must be a control.InputOutputSystem, got {type(sys).__name__}"
        )
    box = uncertain_parameters(sys)
    uncertain = {name: (box[name].low, box[name].high) for name in box.names}
    subs = [describe(s) for s in getattr(sys, "syslist", [])]
    return BlockSummary(
        name=str(sys.name),
        kind=type(sys).__name__,
        inputs=list(sys.input_labels),
        outputs=list(sys.output_labels),
        states=list(getattr(sys, "state_labels", []) or []),
        params=dict(getattr(sys, "params", {}) or {}),
        uncertain=uncertain,
        gains=info(sys).gains,
        subsystems=subs,
    )
