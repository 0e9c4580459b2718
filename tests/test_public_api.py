"""The public namespace is exactly what the reference manual lists, and it is clean.

The public namespace is ``robustpi.__all__`` and, recursively, the ``__all__`` of every module
it lists. These tests walk it on their own (not with the docs' code), then

* generate the reference manual's pages (docs/reference.py, as the docs build does) and read
  the names they document back from the rst: every public name is on a page, and every name on
  a page, or documented by an ``auto*`` directive on a hand-written page, is public;
* check that no ``__all__`` lists typing names (``Any``, ``Callable``, ``annotations``, ...)
  and that no public module exports another module's internals as its own;
* check that no public name of a package hides one of its submodules (``rp.sampled``, a
  function, hides the module ``robustpi.sampled``).

Known violations in modules the docs branch does not own are listed in the ``PENDING_*``
dicts below with their reasons; each xfails strictly, so fixing one fails the test until its
entry is removed.
"""

from __future__ import annotations
import __future__

import collections.abc
import importlib
import importlib.util
import inspect
import pkgutil
import re
import sys
import typing
from pathlib import Path

import pytest

import robustpi

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"

_spec = importlib.util.spec_from_file_location("_docs_reference", DOCS / "reference.py")
reference = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("_docs_reference", reference)
_spec.loader.exec_module(reference)

# PENDING: a name that hides a submodule of its package, "<package>.<name>": reason.
PENDING_HIDING: dict[str, str] = {
}

# PENDING: a public name that is another module's internal, "<module>.<name>": reason.
PENDING_FOREIGN: dict[str, str] = {
}

# PENDING: hand-written pages that document non-public objects with auto* directives.
PENDING_PAGES: dict[str, str] = {
}

#: The objects of typing, collections.abc and __future__ (a module's own type alias, such as
#: ``Metrics = Callable[...]``, is not one of them and may be public).
_TYPING_OBJECTS = {id(v) for mod in (typing, collections.abc, __future__)
                   for k, v in vars(mod).items() if not k.startswith("__")}

TYPING_NAMES = {"annotations", "Any", "Callable", "Optional", "Union", "TYPE_CHECKING",
                "Iterable", "Iterator", "Mapping", "Sequence", "Literal", "Protocol",
                "TypeVar", "cast", "overload"}


# --- the public namespace, walked independently of docs/reference.py ---------------------

def _public_modules() -> dict[str, object]:
    found: dict[str, object] = {}
    todo = [robustpi]
    while todo:
        mod = todo.pop(0)
        if mod.__name__ in found:
            continue
        found[mod.__name__] = mod
        for name in mod.__all__:
            obj = getattr(mod, name)
            if inspect.ismodule(obj) and obj.__name__ == f"{mod.__name__}.{name}":
                todo.append(obj)
    return found


PUBLIC_MODULES = _public_modules()
PUBLIC_NAMES = {f"{m}.{n}" for m, mod in PUBLIC_MODULES.items() for n in mod.__all__
                if not inspect.ismodule(getattr(mod, n))}


def _all_modules() -> list:
    mods = [robustpi]
    for info in pkgutil.walk_packages(robustpi.__path__, "robustpi."):
        if info.name.endswith("__main__"):
            continue
        mods.append(importlib.import_module(info.name))
    return mods


# --- reading documented names back from rst ------------------------------------------------

_DIRECTIVE = re.compile(r"^\s*\.\. (auto\w+|py:\w+|currentmodule|autosummary)::\s*(\S*)")


def documented_names(text: str) -> set[str]:
    """Fully qualified names an rst page documents (autosummary, auto*, py:* directives)."""
    names: set[str] = set()
    current = ""
    in_summary = None
    for line in text.splitlines():
        m = _DIRECTIVE.match(line)
        if m:
            kind, target = m.groups()
            in_summary = None
            if kind in ("currentmodule", "py:currentmodule"):
                current = target
            elif kind == "autosummary":
                in_summary = len(line) - len(line.lstrip())
            elif kind in ("automodule", "py:module"):
                names.add(target)
            elif target:
                names.add(target if "." in target or not current else f"{current}.{target}")
            continue
        if in_summary is not None:
            stripped = line.strip()
            indent = len(line) - len(line.lstrip())
            if stripped and indent <= in_summary:
                in_summary = None
            elif stripped and not stripped.startswith(":"):
                name = stripped.lstrip("~")
                names.add(name if name.startswith("robustpi") else f"{current}.{name}")
    return names


def _listed_elsewhere(text: str) -> set[str]:
    """Names a page lists under "Also exported here" (documented on another page)."""
    return set(re.findall(r"^\* ``(robustpi[\w.]*)``: :\w+:`", text, flags=re.M))


@pytest.fixture(scope="module")
def pages(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    out = tmp_path_factory.mktemp("reference")
    paths = reference.write_reference(out)
    return {p.stem: p.read_text(encoding="utf-8") for p in paths} | {
        "modules.inc": (out / "modules.inc").read_text(encoding="utf-8")}


def test_one_page_per_public_module(pages: dict[str, str]) -> None:
    module_pages = set(pages) - {"modules.inc"}
    assert module_pages == set(PUBLIC_MODULES)
    toc = pages["modules.inc"]
    for name in PUBLIC_MODULES:
        assert f"reference/{name}" in toc, f"{name} is not in the reference's toctree"


def test_every_public_name_is_documented_once(pages: dict[str, str]) -> None:
    documented: dict[str, list[str]] = {}
    for page, text in pages.items():
        if page == "modules.inc":
            continue
        for name in documented_names(text) | _listed_elsewhere(text):
            documented.setdefault(name, []).append(page)
    missing = sorted(PUBLIC_NAMES - set(documented))
    assert not missing, "public but not in the reference manual:\n" + "\n".join(missing)
    extra = sorted(set(documented) - PUBLIC_NAMES - set(PUBLIC_MODULES))
    assert not extra, "in the reference manual but not public:\n" + "\n".join(extra)
    twice = {n: p for n, p in documented.items() if len(p) > 1}
    assert not twice, f"listed on several pages: {twice}"
    # each object is documented (autosummary or py:data) under exactly one public name
    seen: dict[int, str] = {}
    for text in pages.values():
        for name in documented_names(text) - set(PUBLIC_MODULES):
            module, _, attr = name.rpartition(".")
            obj = getattr(importlib.import_module(module), attr)
            if inspect.isclass(obj) or inspect.isroutine(obj):
                assert id(obj) not in seen, f"{name} is documented twice (also {seen[id(obj)]})"
                seen[id(obj)] = name


def _hand_written_pages() -> list[Path]:
    skip = {DOCS / "reference", DOCS / "out", DOCS / "build", DOCS / "_templates"}
    return sorted(p for p in DOCS.rglob("*.rst") if not any(s in p.parents for s in skip))


def _page_param(path: Path) -> object:
    rel = path.relative_to(DOCS).as_posix()
    marks = ([pytest.mark.xfail(strict=True, reason="PENDING: " + PENDING_PAGES[rel])]
             if rel in PENDING_PAGES else [])
    return pytest.param(path, id=rel, marks=marks)


@pytest.mark.parametrize("path", [_page_param(p) for p in _hand_written_pages()])
def test_hand_written_pages_document_only_public_names(path: Path) -> None:
    names = documented_names(path.read_text(encoding="utf-8"))
    private = sorted(n for n in names if n not in PUBLIC_NAMES and n not in PUBLIC_MODULES)
    assert not private, f"{path.name} documents names that are not public: {private}"


def test_generated_pages_are_read_back() -> None:
    """The rst reader finds what a page documents (so the tests above can fail)."""
    text = (".. currentmodule:: robustpi.x\n\n"
            ".. autosummary::\n   :toctree: generated/\n\n   f\n   ~robustpi.y.g\n\n"
            ".. py:data:: C\n\n.. autofunction:: robustpi.z.h\n")
    assert documented_names(text) == {"robustpi.x.f", "robustpi.y.g", "robustpi.x.C",
                                      "robustpi.z.h"}


# --- a clean face ----------------------------------------------------------------------------

@pytest.mark.parametrize("module", _all_modules(), ids=lambda m: m.__name__)
def test_all_lists_no_typing_names(module: object) -> None:
    assert hasattr(module, "__all__"), f"{module.__name__} has no __all__"
    bad = []
    for name in module.__all__:
        assert hasattr(module, name), f"{module.__name__}.__all__ lists {name!r}, not defined"
        obj = getattr(module, name)
        if name in TYPING_NAMES or id(obj) in _TYPING_OBJECTS:
            bad.append(name)
    assert not bad, f"{module.__name__}.__all__ re-exports typing names: {bad}"


def _export_params() -> list:
    out = []
    for mod_name, mod in PUBLIC_MODULES.items():
        for name in mod.__all__:
            qual = f"{mod_name}.{name}"
            marks = ([pytest.mark.xfail(strict=True, reason="PENDING: " + PENDING_FOREIGN[qual])]
                     if qual in PENDING_FOREIGN else [])
            out.append(pytest.param(mod_name, name, id=qual, marks=marks))
    return out


@pytest.mark.parametrize(("module_name", "name"), _export_params())
def test_public_names_are_the_modules_own(module_name: str, name: str) -> None:
    """A public name is defined in its module (or a module under it), or is public elsewhere."""
    obj = getattr(PUBLIC_MODULES[module_name], name)
    if inspect.ismodule(obj):
        assert obj.__name__ == f"{module_name}.{name}", f"{name} is not a submodule"
        return
    home = getattr(obj, "__module__", None) if (inspect.isclass(obj)
                                                or inspect.isroutine(obj)) else None
    if home is None:  # data: a constant defined somewhere under the package
        return
    own = home == module_name or home.startswith(module_name + ".")
    public_elsewhere = any(getattr(m, n, None) is obj for mn, m in PUBLIC_MODULES.items()
                           for n in m.__all__ if home == mn or home.startswith(mn + "."))
    assert own or public_elsewhere, (
        f"{module_name}.{name} is {home}.{obj.__name__}, an internal of another module")


def _hiding_params() -> list:
    out = []
    for mod_name, mod in PUBLIC_MODULES.items():
        if not hasattr(mod, "__path__"):
            continue
        for info in pkgutil.iter_modules(mod.__path__):
            qual = f"{mod_name}.{info.name}"
            marks = ([pytest.mark.xfail(strict=True, reason="PENDING: " + PENDING_HIDING[qual])]
                     if qual in PENDING_HIDING else [])
            out.append(pytest.param(mod_name, info.name, id=qual, marks=marks))
    return out


@pytest.mark.parametrize(("package", "sub"), _hiding_params())
def test_no_public_name_hides_a_submodule(package: str, sub: str) -> None:
    module = importlib.import_module(f"{package}.{sub}")
    pkg = PUBLIC_MODULES[package]
    attr = getattr(pkg, sub, None)
    assert attr is None or attr is module, (
        f"{package}.{sub} is {type(attr).__name__} {attr!r}, hiding the module {module.__name__}")


def test_pending_entries_are_not_stale() -> None:
    hiding = {p.id for p in _hiding_params()}
    assert set(PENDING_HIDING) <= hiding, sorted(set(PENDING_HIDING) - hiding)
    exports = {p.id for p in _export_params()}
    assert set(PENDING_FOREIGN) <= exports, sorted(set(PENDING_FOREIGN) - exports)
    pages = {p.relative_to(DOCS).as_posix() for p in _hand_written_pages()}
    assert set(PENDING_PAGES) <= pages, sorted(set(PENDING_PAGES) - pages)
