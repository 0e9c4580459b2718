"""Sphinx configuration of the robustpi documentation (build with docs/build.sh).

When this file is read, docs/reference.py writes the reference manual's pages from the
package's public namespace into docs/reference/ (one page per public module; autosummary
then writes one page per function and class into docs/reference/generated/). When Sphinx
starts, the gallery is made by running the paper's reproductions (``robustpi reproduce``) and
the example specs' designs into docs/out/, and writing docs/out/gallery.rst, which
docs/gallery.rst includes; the guide pages show the same figures. Both directories are
generated and ignored by git.

Intersphinx reads the small inventories in docs/inventories/ (made by
docs/make_inventories.py): the build needs no network.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from make_inventories import INVENTORIES  # noqa: E402
from reference import escape_bars, reference_pages, write_reference  # noqa: E402

import robustpi  # noqa: E402

# before Sphinx looks for source files, so that autosummary sees the pages
write_reference(HERE / "reference")


def _public_class_aliases() -> dict[str, str]:
    """``RobustPIGains`` -> ``robustpi.RobustPIGains``: our classes as docstrings spell them.

    A type written without its module resolves only on the page of that module; numpydoc's
    aliases make it a link everywhere. Names that two public classes share are left alone.
    """
    homes: dict[str, set[str]] = {}
    for page in reference_pages():
        for group in page.groups:
            for entry in group.entries:
                if entry.kind == "class":
                    homes.setdefault(entry.name, set()).add(entry.qualname)
    return {name: next(iter(q)) for name, q in homes.items() if len(q) == 1}


project = "robustpi"
author = "the robustpi developers"
copyright = "2026, the robustpi developers"  # noqa: A001
release = robustpi.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",  # ships MathJax into _static/: the maths renders offline
    "myst_parser",  # the Markdown pages (results.md, guide/engine.md)
    "sphinx.ext.intersphinx",
    "sphinx.ext.viewcode",
    "numpydoc",
    "executed",
]

exclude_patterns = ["build", "out", "Thumbs.db", ".DS_Store"]
templates_path = ["_templates"]
html_theme = "pydata_sphinx_theme"
html_title = f"robustpi {release}"
html_theme_options = {"navigation_depth": 2, "show_toc_level": 2}
html_static_path = ["_static"]
html_css_files = ["robustpi.css"]

autosummary_generate = True
autosummary_generate_overwrite = True
autosummary_imported_members = False
autodoc_default_options = {"members": True, "show-inheritance": False}
autodoc_typehints = "none"  # numpydoc shows the types from the docstrings
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = True
numpydoc_xref_aliases = {
    **_public_class_aliases(),
    # how our docstrings spell other projects' types, and the objects they mean
    "ct.NonlinearIOSystem": "control.NonlinearIOSystem",
    "NonlinearIOSystem": "control.NonlinearIOSystem",
    "ct.InputOutputSystem": "control.InputOutputSystem",
    "InputOutputSystem": "control.InputOutputSystem",
    "ct.InterconnectedSystem": "control.InterconnectedSystem",
    "InterconnectedSystem": "control.InterconnectedSystem",
    "ct.StateSpace": "control.StateSpace",
    "ct.TimeResponseData": "control.TimeResponseData",
    "TimeResponseData": "control.TimeResponseData",
    "ct.ControlPlot": "control.ControlPlot",
    "ControlPlot": "control.ControlPlot",
    "np.ndarray": "numpy.ndarray",
    "ndarray": "numpy.ndarray",
    "array": "numpy.ndarray",
    "np.random.Generator": "numpy.random.Generator",
    "Generator": "numpy.random.Generator",
    "Figure": "matplotlib.figure.Figure",
    "plt.Figure": "matplotlib.figure.Figure",
    "Axes": "matplotlib.axes.Axes",
    "Path": "pathlib.Path",
    "Callable": "collections.abc.Callable",
    "Mapping": "collections.abc.Mapping",
    "Sequence": "collections.abc.Sequence",
    "Executor": "concurrent.futures.Executor",
    "concurrent.futures.Executor": "concurrent.futures.Executor",
    "callable": "collections.abc.Callable",
}
# words of type descriptions that are not objects
numpydoc_xref_ignore = {
    "optional", "default", "of", "or", "and", "shape", "the", "a", "an", "to", "in", "for",
    "same", "as", "with", "each", "one", "per", "any", "keyword", "only", "if", "is", "by",
    "array_like", "array-like", "like", "scalar", "positive", "nonnegative", "finite",
    "sequence", "mapping", "pair", "iterable", "name", "names", "key", "keys", "value",
    "values", "number", "numbers", "signal", "signals", "from", "on", "at", "N", "n", "nt",
    "str-like", "path-like", "PathLike", "instance", "object", "function", "functions",
    "nstates", "ninputs", "noutputs", "ntimes", "ntraces", "nsamples",
}

# A reference to another project's object that the inventories lack is an error (-W): add the
# object to docs/make_inventories.py. Unresolved references to anything else stay silent.
nitpicky = True
nitpick_ignore_regex = [
    (r"py:.*", r"(?!(control|numpy|scipy|matplotlib)\.).*"),
    (r"(?!py:).*", r".*"),
]

intersphinx_mapping = {
    name: (project.url, str(HERE / "inventories" / f"{name}.inv"))
    for name, project in INVENTORIES.items()
}


def _make_gallery(app) -> None:  # noqa: ANN001 - sphinx application
    """Run the reproductions and designs into docs/out/ (see docs/gallery.py).

    ``ROBUSTPI_DOCS_REUSE_GALLERY=1`` keeps an existing docs/out/ (for editing the docs
    locally; CI builds from a fresh clone, where it does not exist).
    """
    from gallery import build_gallery

    if os.environ.get("ROBUSTPI_DOCS_REUSE_GALLERY") and (HERE / "out" / "gallery.rst").exists():
        return
    build_gallery(HERE, HERE / "out")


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
        lines[i] = escape_bars(line)
        if stripped.endswith("::"):
            literal_indent = indent


def _drop_object_base(app, name, obj, options, bases) -> None:  # noqa: ANN001
    """autodoc hook: no "Bases: object" line under every plain class."""
    bases[:] = [b for b in bases if b is not object]


def _drop_empty_bases(app, doctree) -> None:  # noqa: ANN001
    """Remove the "Bases:" paragraph that autodoc leaves when no base is left."""
    from docutils import nodes

    for para in list(doctree.findall(nodes.paragraph)):
        if para.astext().strip() == "Bases:":
            para.parent.remove(para)


def setup(app):  # noqa: ANN001, ANN201
    app.connect("builder-inited", _make_gallery)
    app.connect("autodoc-process-bases", _drop_object_base)
    app.connect("doctree-read", _drop_empty_bases)
    app.connect("autodoc-process-docstring", _plain_bars, priority=900)
    return {"parallel_read_safe": True}
