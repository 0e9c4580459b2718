"""Sphinx configuration of the robustpi documentation (build with docs/build.sh).

At build time the gallery is made by running the paper's reproductions
(``robustpi reproduce``) and one ``robustpi design`` into docs/out/ (ignored by
git), and writing docs/out/gallery.rst, which docs/gallery.rst includes.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import robustpi  # noqa: E402

project = "robustpi"
author = "the robustpi developers"
copyright = "2026, the robustpi developers"  # noqa: A001
release = robustpi.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.intersphinx",
    "sphinx.ext.viewcode",
    "numpydoc",
]

exclude_patterns = ["build", "out", "Thumbs.db", ".DS_Store"]
templates_path: list[str] = []
html_theme = "pydata_sphinx_theme"
html_title = f"robustpi {release}"
html_theme_options = {"navigation_depth": 2, "show_toc_level": 2}
html_static_path: list[str] = []

autosummary_generate = False
autodoc_default_options = {"members": True, "show-inheritance": False}
autodoc_typehints = "none"  # numpydoc shows the types from the docstrings
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

intersphinx_mapping: dict[str, tuple[str, str | None]] = {}
if os.environ.get("ROBUSTPI_DOCS_INTERSPHINX"):  # off by default: CI has no network
    intersphinx_mapping = {
        "python": ("https://docs.python.org/3", None),
        "numpy": ("https://numpy.org/doc/stable", None),
        "control": ("https://python-control.readthedocs.io/en/latest", None),
    }


def _make_gallery(app) -> None:  # noqa: ANN001 - sphinx application
    from gallery import build_api, build_gallery

    build_gallery(HERE, HERE / "out")
    build_api(HERE / "out")


_LITERAL = re.compile(r"(``.*?``)")


def _escape_bars(line: str) -> str:
    """Escape ``|`` outside inline literals: docstrings write abs(x) as |x|."""
    parts = _LITERAL.split(line)
    return "".join(p if p.startswith("``") else re.sub(r"(?<!\\)\|", r"\\|", p)
                   for p in parts)


def _plain_bars(app, what, name, obj, options, lines) -> None:  # noqa: ANN001
    """autodoc hook: keep |x| (absolute values) from being read as substitutions.

    Lines inside literal blocks (after a line ending in ``::``, or doctest
    blocks) are left alone; numpydoc's own table syntax is not used here.
    """
    literal_indent: int | None = None
    for i, line in enumerate(lines):
        stripped = line.strip()
        indent = len(line) - len(line.lstrip())
        if literal_indent is not None:
            if stripped and indent <= literal_indent:
                literal_indent = None
            else:
                continue
        if stripped.startswith(">>>") or stripped.startswith("..."):
            continue
        lines[i] = _escape_bars(line)
        if stripped.endswith("::"):
            literal_indent = indent


def setup(app):  # noqa: ANN001, ANN201
    app.connect("builder-inited", _make_gallery)
    app.connect("autodoc-process-docstring", _plain_bars, priority=900)
    return {"parallel_read_safe": True}
