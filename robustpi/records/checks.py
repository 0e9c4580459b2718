"""Report objects shared by every design check of the toolbox.

A :class:`Check` is one inequality ``lhs > rhs`` (or ``>=``, ``<``, ``<=``)
with its margin; a :class:`Report` collects checks and computed values and
renders as plain text (``str``) and as an HTML table in Jupyter
(``_repr_html_``).
"""

from __future__ import annotations

import html
import operator
import re
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any

from .._validation import name_string, real_or_infinite

__all__ = ["Check", "Report"]

_OPS = {">": operator.gt, ">=": operator.ge, "<": operator.lt, "<=": operator.le}


@dataclass(frozen=True)
class Check:
    """One inequality of a design condition.

    Parameters
    ----------
    name : str
        What it is, e.g. ``"(14a) kp*M1 > M2 + r_bar + delta"``.
    lhs, rhs : float
        Its two sides, evaluated (real numbers; inf allowed).
    relation : {">", ">=", "<", "<="}
        The relation that must hold.

    Raises
    ------
    ValueError
        If ``name`` is not a nonempty string, ``lhs`` or ``rhs`` is not a real number
        (NaN, strings and bools are refused), or ``relation`` is not one of the four.

    Examples
    --------
    >>> from robustpi.tuning import Check
    >>> c = Check("(14a) kp*M1 > M2 + r_bar + delta", 9.0, 3.501)
    >>> c.ok, round(c.margin, 3)
    (True, 5.499)
    >>> print(c.describe())
    (14a) kp*M1 > M2 + r_bar + delta: 9 > 3.501 (margin +5.499) PASS
    """

    name: str
    lhs: float
    rhs: float
    relation: str = ">"

    def __post_init__(self) -> None:
        name_string("name", self.name)
        # the sides are compared and formatted: real numbers only (inf compares fine, NaN
        # makes every relation false, a string or a bool would be a silent mistake)
        object.__setattr__(self, "lhs", real_or_infinite("lhs", self.lhs))
        object.__setattr__(self, "rhs", real_or_infinite("rhs", self.rhs))
        if not isinstance(self.relation, str) or self.relation not in _OPS:
            raise ValueError(
                f"parameter 'relation' must be one of {sorted(_OPS)}, got {self.relation!r}"
            )

    @property
    def margin(self) -> float:
        """How far the inequality holds (positive) or fails (negative)."""
        if self.relation in (">", ">="):
            return self.lhs - self.rhs
        return self.rhs - self.lhs

    @property
    def ok(self) -> bool:
        """Whether the inequality holds."""
        return bool(_OPS[self.relation](self.lhs, self.rhs))

    def describe(self) -> str:
        """One line: ``name: lhs rel rhs (margin m) PASS/FAIL``."""
        verdict = "PASS" if self.ok else "FAIL"
        return (
            f"{self.name}: {self.lhs:.6g} {self.relation} {self.rhs:.6g} "
            f"(margin {self.margin:+.4g}) {verdict}"
        )


@dataclass(frozen=True)
class Report:
    """A titled set of checks and computed values.

    Truthiness and :attr:`ok` are True when every check passes.

    Parameters
    ----------
    title : str
        The heading, e.g. ``"Conditions (14) of Proposition 1, r_bar = 1.5"``.
    checks : sequence of Check, default ()
        The inequalities.
    values : dict, default {}
        Computed values to show beside the checks (e.g. the bounds (15), (16)),
        ``{label: value}``; read as ``report[label]`` or as an attribute
        (``names``: the label up to its first " (", " [", " = " or ", ",
        with every run of other characters than letters, digits and ``_``
        made one ``_``; ``rep.y_bar`` is ``rep["y_bar (16)"]``).
    notes : sequence of str, default ()
        Remarks printed under the table.
    finding : str, default ""
        When the checks are a finding about the paper (a reproduction expects
        them to fail), what it is: a failing report then says so in its
        verdict ("overall: FAIL (a finding about the paper: ...)"), so that it
        does not read as a failure inside a report that passes.

    Raises
    ------
    ValueError
        If ``title`` is not a nonempty string, ``checks`` is not a sequence of
        :class:`Check`, or ``values`` is not a dict.

    Examples
    --------
    >>> from robustpi.tuning import Check, Report
    >>> rep = Report("demo", [Check("a > b", 1.0, 2.0)], {"y_bar": 0.01})
    >>> rep.ok, rep["y_bar"], rep.y_bar, [c.name for c in rep.failed]
    (False, 0.01, 0.01, ['a > b'])
    >>> rep.raise_if_failed()
    Traceback (most recent call last):
    ...
    ValueError: demo: a > b fails by 1 (1 > 2 is false)
    >>> str(Report("demo", [Check("a > b", 1.0, 2.0)], finding="b is larger")).splitlines()[-1]
    'overall: FAIL (a finding about the paper, expected: b is larger)'
    """

    title: str
    checks: Sequence[Check] = ()
    values: dict[str, Any] = field(default_factory=dict)
    notes: Sequence[str] = ()
    finding: str = ""

    def __post_init__(self) -> None:
        name_string("title", self.title)
        if not isinstance(self.finding, str):
            raise ValueError(f"parameter 'finding' must be a string, got {self.finding!r}")
        if isinstance(self.checks, (str, bytes)) or not isinstance(self.checks, Sequence):
            raise ValueError(
                f"parameter 'checks' must be a sequence of Check, got {self.checks!r}"
            )
        bad = [c for c in self.checks if not isinstance(c, Check)]
        if bad:
            raise ValueError(f"parameter 'checks' holds {bad[0]!r}, not a Check")
        if not isinstance(self.values, dict):
            raise ValueError(f"parameter 'values' must be a dict, got {self.values!r}")

    @property
    def ok(self) -> bool:
        """True when every check passes."""
        return all(c.ok for c in self.checks)

    def __bool__(self) -> bool:
        return self.ok

    @property
    def failed(self) -> list[Check]:
        """The checks that fail."""
        return [c for c in self.checks if not c.ok]

    def __getitem__(self, key: str) -> Any:
        return self.values[key]

    @property
    def names(self) -> dict[str, str]:
        """``{attribute: label}`` of the values readable as attributes.

        Notes
        -----
        A label that is an identifier is its own attribute; another label is
        read up to its first " (", " [", " = " or ", " and every run of other
        characters than letters, digits and ``_`` becomes one ``_``
        (``"y_bar (16)"`` -> ``y_bar``, ``"worst-case entry time"`` ->
        ``worst_case_entry_time``). A name two labels share is left out
        (item access reads both), unless one of them is the name itself, and
        so is a name the report has already (``ok``, ``title``, ...).
        """
        groups: dict[str, list[str]] = {}
        taken = set(dir(type(self))) | {f.name for f in fields(self)}
        for label in object.__getattribute__(self, "values"):
            name = _attribute(label)
            if name and not name.startswith("_") and name not in taken:
                groups.setdefault(name, []).append(label)
        return {name: name if name in labels else labels[0] for name, labels in groups.items()
                if name in labels or len(labels) == 1}

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        labels = self.names
        if name in labels:
            return object.__getattribute__(self, "values")[labels[name]]
        raise AttributeError(
            f"{type(self).__name__} has no attribute or value {name!r}; its values are "
            f"{sorted(labels)} (by label: {list(object.__getattribute__(self, 'values'))})"
        )

    def __dir__(self) -> list[str]:
        return sorted(set(super().__dir__()) | set(self.names))

    def raise_if_failed(self) -> None:
        """Raise ValueError naming each failing inequality and by how much."""
        if not self.ok:
            detail = "; ".join(
                f"{c.name} fails by {-c.margin:.4g} ({c.lhs:.6g} {c.relation} {c.rhs:.6g} is false)"
                for c in self.failed
            )
            raise ValueError(f"{self.title}: {detail}")

    def __str__(self) -> str:
        width = max([len(c.name) for c in self.checks] + [len(k) for k in self.values] + [10])
        lines = [self.title, "=" * len(self.title)]
        if self.checks:
            lines.append(
                f"{'condition':<{width}}  {'lhs':>12}    {'rhs':>12}  {'margin':>11}  result"
            )
            for c in self.checks:
                lines.append(
                    f"{c.name:<{width}}  {c.lhs:>12.6g} {c.relation:>2} {c.rhs:>12.6g}  "
                    f"{c.margin:>+11.4g}  {'PASS' if c.ok else 'FAIL'}"
                )
        for key, value in self.values.items():
            lines.append(f"{key:<{width}}  {_fmt(value)}")
        lines.extend(f"note: {n}" for n in self.notes)
        if self.checks:
            lines.append(f"overall: {'PASS' if self.ok else 'FAIL'}" + (
                f" (a finding about the paper, expected: {self.finding})"
                if self.finding and not self.ok else ""))
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        esc = html.escape
        out = [f"<table><caption><b>{esc(self.title)}</b></caption>"]
        if self.checks:
            out.append(
                "<tr><th>condition</th><th>lhs</th><th></th><th>rhs</th>"
                "<th>margin</th><th>result</th></tr>"
            )
            for c in self.checks:
                mark = (
                    '<span style="color:green">&#10004; pass</span>'
                    if c.ok
                    else '<span style="color:red">&#10008; fail</span>'
                )
                out.append(
                    f"<tr><td>{esc(c.name)}</td><td>{c.lhs:.6g}</td>"
                    f"<td>{esc(c.relation)}</td><td>{c.rhs:.6g}</td>"
                    f"<td>{c.margin:+.4g}</td><td>{mark}</td></tr>"
                )
        for key, value in self.values.items():
            out.append(f"<tr><td>{esc(key)}</td><td colspan='5'>{esc(_fmt(value))}</td></tr>")
        for n in self.notes:
            out.append(f"<tr><td colspan='6'><i>{esc(n)}</i></td></tr>")
        out.append("</table>")
        return "".join(out)

    def __repr__(self) -> str:
        verdict = "PASS" if self.ok else "FAIL"
        return f"<Report {self.title!r}: {verdict}, {len(self.checks)} checks>"


def _attribute(label: str) -> str:
    """The attribute name of a value label (:attr:`Report.names`)."""
    if label.isidentifier():
        return label
    head = re.split(r" \(| \[| = |, ", label, maxsplit=1)[0]
    name = re.sub(r"\W+", "_", head).strip("_")
    return name if name.isidentifier() else ""


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)
