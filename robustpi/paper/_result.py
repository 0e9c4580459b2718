"""Result types for the reproductions of the paper's examples."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["PaperComparison", "ExampleResult", "output_dir", "save_figure"]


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
    criterion : str
        How agreement is judged, e.g. ``"rel. error < 1%"``.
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
        """Compare ``value`` with ``expected`` to relative tolerance ``rel``."""
        ok = math.isfinite(value) and abs(value - expected) <= rel * abs(expected)
        return cls(quantity, paper, value, ok, f"|rel. error| <= {rel:g}")


@dataclass
class ExampleResult:
    """What one reproduction produced: figures, a text report, comparisons."""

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
        """The report, each comparison with PASS/FAIL, and the files written."""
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


def output_dir(out_dir: Path | str) -> Path:
    """The folder a reproduction writes to, created if needed."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return out


def save_figure(fig: Any, path: Path, dpi: int = 130) -> Path:
    """Save ``fig`` as PNG and close it (reproductions make many figures)."""
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
