"""The ``robustpi`` command line: ``robustpi reproduce`` and ``robustpi design SPEC.toml``.

See :mod:`robustpi.cli.main` for the commands, :mod:`robustpi.cli.spec` for the
TOML spec format and :mod:`robustpi.cli.report` for the reports they write.
"""

from .main import build_parser, discover_examples, main, reproduce

__all__ = ["build_parser", "discover_examples", "main", "reproduce"]
