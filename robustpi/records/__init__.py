"""Shared records at the bottom of the package's layers.

:class:`Check` and :class:`Report` (the result of every design check),
:class:`PaperComparison` and :class:`ExampleResult` (paper-versus-toolbox
figures of a reproduction) and the report writer (:func:`write_report` with
its :class:`Section`) are used by the theory (:mod:`robustpi.tuning`), the
verification, the design workflow and the command line alike, so they import
nothing of the toolbox above :mod:`robustpi._validation`.
"""

from .checks import Check, Report
from .comparison import ExampleResult, PaperComparison
from .document import PAPER_CAPTIONS, Section, paper_caption, write_report

__all__ = [
    "PAPER_CAPTIONS",
    "Check",
    "ExampleResult",
    "PaperComparison",
    "Report",
    "Section",
    "paper_caption",
    "write_report",
]
