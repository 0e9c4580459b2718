"""The ``robustpi`` command line: ``robustpi reproduce`` and ``robustpi design SPEC.toml``.

See :mod:`robustpi.cli.main` for the commands. ``robustpi design`` is a thin
shell over :mod:`robustpi.design` (the spec format is
:mod:`robustpi.design.spec`, the reports :mod:`robustpi.records.document`).
"""

from .main import build_parser, discover_examples, main, reproduce

__all__ = ["build_parser", "discover_examples", "main", "reproduce"]
