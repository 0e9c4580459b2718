"""The reference manual's pages, generated from the package's public namespace.

The public namespace is ``robustpi.__all__`` and, recursively, the ``__all__`` of every module
it lists. Each public module gets one page, ``docs/reference/<module>.rst``; every public
function and class of the module gets its own page (autosummary, ``reference/generated/``),
and its constants are described on the module page. Nothing is listed by hand: a module added
to a public ``__all__`` gets its page at the next build, and a name removed from ``__all__``
leaves the manual.

The entries of a page are grouped by task, as python-control's function reference is: a
package such as :mod:`robustpi.tuning` re-exports names from small modules that each have one
purpose (``tuning/bounds.py``, ``tuning/lyapunov.py``, ...), so the names are grouped by the
module that defines them, under that module's summary line. Each object is documented once,
under the name users type (``robustpi.tuning.check_conditions``); where two public modules
export the same object (``robustpi.UncertainReal`` and ``robustpi.uncertainty.UncertainReal``)
it is documented in the public module nearest to its definition and the other page links there.

``conf.py`` calls :func:`write_reference` when Sphinx starts (before it looks for source files),
and ``tests/test_public_api.py`` checks the pages against the namespace.
"""

from __future__ import annotations

import importlib
import inspect
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType

__all__ = [
    "Entry",
    "Group",
    "Page",
    "attribute_doc",
    "defining_module",
    "escape_bars",
    "kind_of",
    "public_modules",
    "reference_pages",
    "write_reference",
]

ROOT = "robustpi"

# Module pages open with what a user calls first: the groups of these packages come in this
# order (by the defining module's last name, a leading underscore ignored); groups not named
# here follow in the order of the package's ``__all__``.
READING_ORDER: dict[str, tuple[str, ...]] = {
    "robustpi.tuning": ("conditions", "bounds", "design", "second_order", "chain", "lyapunov",
                        "sampling", "baseline"),
    "robustpi.digital": ("discretization", "implicit", "sensing", "differentiator"),
    "robustpi.controllers": ("robust_pi", "sliding_pi", "chain_pi", "cascade_pi", "baselines",
                             "surfaces"),
    "robustpi.plants": ("first_order", "second_order", "pendulum", "chain", "cascade4",
                        "input_gain"),
    "robustpi.ensemble": ("simulate", "response", "verify", "engine"),
    "robustpi.design": ("spec", "result", "errors"),
}


def _reading_rank(package: str, source: str) -> int:
    order = READING_ORDER.get(package, ())
    last = source.rsplit(".", 1)[-1].lstrip("_")
    return order.index(last) if last in order else len(order)


@dataclass
class Entry:
    """One public name of a module page: ``name`` in module ``module`` (``kind`` as below)."""

    module: str
    name: str
    kind: str  # "function", "class", "data" or "module"
    home: str  # the public module whose page documents the object

    @property
    def qualname(self) -> str:
        return f"{self.module}.{self.name}"

    @property
    def documented_here(self) -> bool:
        return self.home == self.module


@dataclass
class Group:
    """Entries defined in one module, under that module's summary line."""

    title: str
    source: str
    entries: list[Entry] = field(default_factory=list)


@dataclass
class Page:
    """The page of one public module."""

    module: str
    groups: list[Group]
    submodules: list[str]
    elsewhere: list[Entry]  # public here, documented on another public module's page


_LITERAL = re.compile(r"(``.*?``)")


def escape_bars(line: str) -> str:
    """Escape ``|`` outside inline literals: docstrings write abs(x) as |x|, not substitutions."""
    parts = _LITERAL.split(line)
    return "".join(p if p.startswith("``") else re.sub(r"(?<!\\)\|", r"\\|", p)
                   for p in parts)


def public_modules(root: str = ROOT) -> list[ModuleType]:
    """Every public module: ``root`` and the modules its ``__all__`` lists, recursively."""
    found: list[ModuleType] = []

    def walk(module: ModuleType) -> None:
        if module in found:
            return
        found.append(module)
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name, None)
            if inspect.ismodule(obj) and obj.__name__ == f"{module.__name__}.{name}":
                walk(obj)

    walk(importlib.import_module(root))
    return found


def kind_of(obj: object) -> str:
    """``"module"``, ``"class"``, ``"function"`` (a callable, not a class) or ``"data"``."""
    if inspect.ismodule(obj):
        return "module"
    if inspect.isclass(obj):
        return "class"
    if inspect.isroutine(obj) or (callable(obj) and hasattr(obj, "__wrapped__")):
        return "function"
    return "data"


def _subtree(package: ModuleType) -> list[str]:
    """Names of the modules already imported under ``package`` (itself first)."""
    import sys

    prefix = package.__name__ + "."
    return [package.__name__] + sorted(n for n in sys.modules if n.startswith(prefix))


def attribute_doc(module: str, name: str) -> str | None:
    """The ``#:`` comment or docstring of the module-level assignment ``name`` in ``module``."""
    from sphinx.pycode import ModuleAnalyzer, PycodeError

    try:
        docs = ModuleAnalyzer.for_module(module).find_attr_docs()
    except PycodeError:
        return None
    lines = docs.get(("", name))
    return "\n".join(lines).strip() if lines else None


def defining_module(module: ModuleType, name: str) -> str:
    """The module that defines ``module.name``.

    Functions and classes say so (``__module__``); for data, the module under ``module``'s
    package (or under ``robustpi``) whose source documents the assignment of ``name``.
    """
    obj = getattr(module, name)
    if kind_of(obj) in ("function", "class"):
        return getattr(obj, "__module__", None) or module.__name__
    import sys

    candidates = [module.__name__] + [n for n in _subtree(sys.modules[ROOT])
                                      if n != module.__name__]
    for cand in candidates:
        mod = sys.modules.get(cand)
        if mod is not None and getattr(mod, name, None) is obj and attribute_doc(cand, name):
            return cand
    return module.__name__


def _summary(module_name: str) -> str:
    import sys

    doc = inspect.getdoc(sys.modules[module_name]) or module_name
    first = doc.strip().split("\n\n")[0].replace("\n", " ").strip()
    return first[:-1] if first.endswith(".") else first


def reference_pages(root: str = ROOT) -> list[Page]:
    """The pages of the reference manual, one per public module, in namespace order."""
    modules = public_modules(root)
    public_names = {m.__name__: set(getattr(m, "__all__", ())) for m in modules}

    def home_of(obj: object, defined_in: str) -> str:
        listing = [m.__name__ for m in modules
                   if any(getattr(m, n, None) is obj for n in public_names[m.__name__])]
        # the public module nearest to the definition: the longest prefix of defined_in
        inside = [m for m in listing if defined_in == m or defined_in.startswith(m + ".")]
        return max(inside, key=len) if inside else listing[0]

    pages = []
    for module in modules:
        groups: dict[str, Group] = {}
        submodules, elsewhere = [], []
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name)
            kind = kind_of(obj)
            if kind == "module":
                submodules.append(obj.__name__)
                continue
            source = defining_module(module, name)
            entry = Entry(module.__name__, name, kind,
                          home_of(obj, source) if kind != "data" else module.__name__)
            if not entry.documented_here:
                elsewhere.append(entry)
                continue
            if source not in groups:
                title = (_summary(source) if source != module.__name__
                         else "Defined in this module")
                groups[source] = Group(title, source)
            groups[source].entries.append(entry)
        ordered = sorted(groups.values(), key=lambda g: (g.source != module.__name__,
                                                         _reading_rank(module.__name__, g.source)))
        pages.append(Page(module.__name__, ordered, submodules, elsewhere))
    return pages


def _heading(text: str, char: str) -> list[str]:
    return [text, char * len(text), ""]


def _page_rst(page: Page) -> str:
    lines = [f".. _ref-{page.module}:", ""]
    lines += _heading(f"``{page.module}``", "=")
    lines += [f".. automodule:: {page.module}", "   :no-members:", "",
              f".. currentmodule:: {page.module}", ""]
    if page.submodules:
        lines += ["Modules: " + ", ".join(f":mod:`{m}`" for m in page.submodules) + ".", ""]
    for group in page.groups:
        title = group.title if group.source != page.module else _kind_title(group)
        lines += _heading(title, "-")
        if group.source != page.module:
            lines += [f"*Defined in* ``{group.source}``.", ""]
        routines = [e for e in group.entries if e.kind in ("class", "function")]
        data = [e for e in group.entries if e.kind == "data"]
        if routines:
            lines += [".. autosummary::", "   :toctree: generated/", "   :nosignatures:", ""]
            lines += [f"   {e.name}" for e in routines]
            lines.append("")
        for e in data:
            doc = attribute_doc(group.source, e.name) or ""
            lines += [f".. py:data:: {e.name}", ""]
            if doc:
                lines += [f"   {escape_bars(line)}" if line else "" for line in doc.splitlines()]
                lines.append("")
            lines += [f"   Value: ``{_short_repr(e)}``", ""]
    if page.elsewhere:
        lines += _heading("Also exported here", "-")
        lines += ["These names are documented on the page of the module that defines them:", ""]
        for e in page.elsewhere:
            role = "class" if e.kind == "class" else "func"
            lines.append(f"* ``{e.qualname}``: :{role}:`{e.home}.{e.name}`")
        lines.append("")
    return "\n".join(lines)


def _kind_title(group: Group) -> str:
    kinds = {e.kind for e in group.entries}
    names = [("class", "Classes"), ("function", "Functions"), ("data", "Constants")]
    return " and ".join(label for kind, label in names if kind in kinds) or "Contents"


def _short_repr(entry: Entry) -> str:
    obj = getattr(importlib.import_module(entry.module), entry.name)
    text = repr(obj).replace("`", "'")
    return text if len(text) <= 90 else text[:87] + "..."


def write_reference(out: Path, root: str = ROOT) -> list[Path]:
    """Write one page per public module into ``out`` (emptied first) and ``out/modules.inc``.

    ``modules.inc`` holds the table of modules and the toctree that ``docs/api.rst`` includes.
    Returns the paths of the module pages.
    """
    if out.exists():
        shutil.rmtree(out)  # generated: stale pages of removed names must not survive
    out.mkdir(parents=True)
    pages = reference_pages(root)
    paths = []
    for page in pages:
        path = out / f"{page.module}.rst"
        path.write_text(_page_rst(page) + "\n", encoding="utf-8")
        paths.append(path)
    toc = [".. autosummary::", "   :nosignatures:", ""]
    toc += [f"   {page.module}" for page in pages]
    toc += ["", ".. toctree::", "   :hidden:", "   :maxdepth: 1", ""]
    toc += [f"   reference/{page.module}" for page in pages]
    (out / "modules.inc").write_text("\n".join(toc) + "\n", encoding="utf-8")
    return paths
