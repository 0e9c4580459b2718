"""Result types for the reproductions of the paper's examples: a paper-versus-toolbox
comparison and what one reproduction produced."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["ExampleResult", "PaperComparison"]


@dataclass(frozen=True)
class PaperComparison:
    """One figure of the paper set beside the toolbox's value.

    Parameters
    ----------
    quantity : str
        What is compared, e.g. ``"y_bar (16) at r_bar = 1.5"``.
    paper : str
        The paper's statement, as printed (e.g. ``"68e-4"``, ``"about 2.25 s"``).
    value : float or str
        The toolbox's value.
    passed : bool
        Whether the toolbox agrees, under ``criterion``.
    criterion : str, default ""
        How agreement is judged, e.g. ``"rel. error < 1%"``.

    See Also
    --------
    ExampleResult : holds the comparisons of one reproduction.

    Examples
    --------
    >>> from robustpi.paper import PaperComparison
    >>> c = PaperComparison.close("sigma_bar (16)", "about 1.1e-3", 1.1e-3, 1.164e-3, rel=0.1)
    >>> c.passed, c.criterion
    (True, '|rel. error| <= 0.1')
    >>> PaperComparison("t_reach", "about 2.25 s", 2.29, True, "within ln 10 of 2.25").passed
    True
    """

    quantity: str
    paper: str
    value: Any
    passed: bool
    criterion: str = ""

    @classmethod
    def close(
        cls, quantity: str, paper: str, expected: float, value: float, rel: float
    ) -> PaperComparison:
        """Compare ``value`` with ``expected`` to relative tolerance ``rel``.

        Parameters
        ----------
        quantity : str
            What is compared.
        paper : str
            The paper's statement, as printed.
        expected : float
            The paper's number.
        value : float
            The toolbox's number; NaN or infinite never passes.
        rel : float
            Relative tolerance: passes when ``|value - expected| <= rel * |expected|``.

        Returns
        -------
        PaperComparison
            With ``passed`` set and the criterion written out.

        Examples
        --------
        >>> from robustpi.paper import PaperComparison
        >>> PaperComparison.close("sigma_M (27)", "68e-4", 6.8e-3, 6.80e-3, rel=0.01).passed
        True
        >>> PaperComparison.close("x", "1", 1.0, float("nan"), rel=0.5).passed
        False
        """
        ok = math.isfinite(value) and abs(value - expected) <= rel * abs(expected)
        return cls(quantity, paper, value, ok, f"|rel. error| <= {rel:g}")


@dataclass
class ExampleResult:
    """What one reproduction produced: figures, a text report, comparisons.

    Every ``run(out_dir)`` of :mod:`robustpi.paper`'s reproductions returns one; ``robustpi
    reproduce`` turns it into a section of its report.

    Parameters
    ----------
    title : str
        The example's title.
    figures : list of pathlib.Path, optional
        The PNG figures written.
    report : str, optional
        The design checks and findings, as plain text.
    comparisons : list of PaperComparison, optional
        The paper's figures beside the toolbox's values.
    data : dict, optional
        Anything else worth keeping (arrays, other files written).

    See Also
    --------
    PaperComparison : one comparison with the paper.

    Examples
    --------
    >>> from robustpi.paper import ExampleResult, PaperComparison
    >>> res = ExampleResult("Example 1", report="(14) holds",
    ...                     comparisons=[PaperComparison("y_bar", "-", 0.0097, True)])
    >>> res.passed
    True
    >>> print(res.summary())
    (14) holds
    <BLANKLINE>
    Paper vs toolbox:
      [PASS] y_bar: paper '-', toolbox 0.0097 ()
    """

    title: str
    figures: list[Path] = field(default_factory=list)
    report: str = ""
    comparisons: list[PaperComparison] = field(default_factory=list)
    data: dict[str, Any] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """True when every comparison with the paper passes."""
        return all(c.passed for c in self.comparisons)

    def summary(self) -> str:
        """The report, each comparison with PASS/FAIL, and the files written.

        Returns
        -------
        str
            Plain text, one comparison per line.
        """
        lines = [self.report, "", "Paper vs toolbox:"]
        for c in self.comparisons:
            value = f"{c.value:.6g}" if isinstance(c.value, float) else str(c.value)
            lines.append(
                f"  [{'PASS' if c.passed else 'FAIL'}] {c.quantity}: paper {c.paper!r}, "
                f"toolbox {value} ({c.criterion})"
            )
        lines += [f"figure: {path}" for path in self.figures]
        lines += [f"file: {v}" for v in self.data.values() if isinstance(v, Path)]
        return "\n".join(lines)
