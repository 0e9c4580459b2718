"""The reports of ``robustpi reproduce`` and ``robustpi design``.

The writer lives in :mod:`robustpi.design.document` (designs write reports
from Python too); this module gives the command line its names.
"""

from ..design.document import PAPER_CAPTIONS, Section, paper_caption, write_report

__all__ = ["PAPER_CAPTIONS", "Section", "paper_caption", "write_report"]
