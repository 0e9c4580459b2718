"""Sphinx extension: code on the guide pages that the documentation build runs.

``.. executed::`` holds an interactive session in doctest form::

    .. executed::

       >>> import robustpi as rp
       >>> rp.tuning.ultimate_bound(gains, 1.5)
       0.00966...

When Sphinx reads the page, the session runs (with :mod:`doctest`, ``ELLIPSIS`` and
``NORMALIZE_WHITESPACE``); the page shows the code and the output it printed. Every
``executed`` block of a page shares one namespace, in page order, so a page reads as one
session. An output that differs from the page, or an exception, is a build warning with the
doctest report, and ``docs/build.sh`` builds with ``-W``: a broken example breaks the build.

Keep the sessions fast (design checks, bounds, one short simulation at most); the figures of
the long simulations come from the gallery, which has run them already.
"""

from __future__ import annotations

import doctest
import io
import time

from docutils import nodes
from docutils.parsers.rst import Directive
from sphinx.util import logging

__all__ = ["ExecutedDirective", "setup"]

logger = logging.getLogger(__name__)

_FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


class ExecutedDirective(Directive):
    """Run a doctest-form session while the page is read; show it as a doctest block."""

    has_content = True

    def run(self) -> list[nodes.Node]:
        env = self.state.document.settings.env
        globs = env.temp_data.setdefault("executed_globs", {"__name__": "__executed__"})
        text = "\n".join(self.content) + "\n"
        source, line = self.state_machine.get_source_and_line(self.lineno)
        test = doctest.DocTestParser().get_doctest(
            text, globs, f"{env.docname}:{line}", source, line)
        report = io.StringIO()
        runner = doctest.DocTestRunner(optionflags=_FLAGS, verbose=False)
        start = time.perf_counter()
        runner.run(test, out=report.write, clear_globs=False)
        logger.info("executed code on %s:%s ran in %.1f s", env.docname, line,
                    time.perf_counter() - start)
        globs.update(test.globs)  # DocTest ran on a copy: keep its names for the next block
        if runner.failures:
            logger.warning("executed code on %s failed:\n%s", env.docname, report.getvalue(),
                           location=(env.docname, line))
        block = nodes.doctest_block(text, text.rstrip("\n"))
        block["language"] = "pycon"
        return [block]


def setup(app):  # noqa: ANN001, ANN201
    """Register the ``executed`` directive."""
    app.add_directive("executed", ExecutedDirective)
    return {"parallel_read_safe": True, "parallel_write_safe": True, "version": "1"}
