"""numpydoc validation of the public API: every public function and class is fully documented.

The idea is python-control's ``control/tests/docstrings_test.py``: walk every public object
and fail where its docstring does not document it. Here the walk is the reference manual's
(docs/reference.py: every name of every public ``__all__``, each object once), and the checks
are numpydoc's own validator plus the team's standard:

* functions: a Parameters section that documents every parameter with a description and no
  parameter that the signature lacks (numpydoc PR01, PR02, PR07), Returns (RT01, when the
  function returns something), Raises, and Examples with at least one ``>>>`` line;
* classes: the same for the constructor's parameters, Raises and Examples (exception and
  warning classes: their parameters only);
* public methods of public classes: every parameter documented (PR01, PR02, PR07);
* constants: a ``#:`` description where they are defined.

A failure prints one line per missing item, ``<name>: <what is missing>``. The Examples run as
doctests (``--doctest-modules`` in pyproject.toml's pytest options).

The layout follows numpy's and scipy's docstrings: a one-line summary of what the object
returns or does, at most a short extended summary of what it does (not why) before the first
section, the derivation in Notes and the sources in References (``.. [1]``), which the text
cites as ``[1]_``. :func:`test_docstring_layout` holds every public function, class, method
and property to it.
"""

from __future__ import annotations

import importlib.util
import inspect
import re
import sys
from pathlib import Path

import pytest
from numpydoc.docscrape import NumpyDocString
from numpydoc.validate import validate

ROOT = Path(__file__).resolve().parents[1]

_spec = importlib.util.spec_from_file_location("_docs_reference", ROOT / "docs" / "reference.py")
reference = importlib.util.module_from_spec(_spec)
sys.modules["_docs_reference"] = reference
_spec.loader.exec_module(reference)

#: numpydoc codes that make a docstring incomplete.
PARAM_CODES = {"GL08", "PR01", "PR02", "PR07"}
FUNCTION_CODES = PARAM_CODES | {"RT01", "EX01"}
CLASS_CODES = PARAM_CODES | {"EX01"}

#: Public objects exempt from a check, with the reason. Keep this to a few entries.
EXEMPT: dict[tuple[str, str], str] = {
    # the paper's result records are built by the reproductions, never validated input
    ("robustpi.records.PaperComparison", "Raises"):
        "a plain record; its fields are computed by the reproductions, not user input",
    ("robustpi.records.ExampleResult", "Raises"):
        "a plain record; its fields are computed by the reproductions, not user input",
}

# PENDING: public objects, in modules the docs branch does not own, whose docstrings are
# incomplete today. Each entry xfails strictly: completing a docstring makes its test pass
# unexpectedly (XPASS), which fails, so the entry must then be removed from this set. The
# lead fills these in before landing; the xfail reason lists what is missing.
PENDING: set[str] = set()


def public_entries() -> list[reference.Entry]:
    """Every public object once, under the name the reference manual documents it by."""
    return [e for page in reference.reference_pages() for g in page.groups for e in g.entries]


def _resolve(qualname: str) -> object:
    module, _, name = qualname.rpartition(".")
    return getattr(importlib.import_module(module), name)


def _has_parameters(obj: object) -> bool:
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return False
    return any(p.name not in ("self", "cls") for p in sig.parameters.values())


def _numpydoc_problems(qualname: str, codes: set[str]) -> list[str]:
    return [f"{code} {msg}" for code, msg in validate(qualname)["errors"] if code in codes]


def _own_methods(cls: type) -> list[tuple[str, object]]:
    """Public methods defined by ``cls`` itself (not inherited, not properties)."""
    found = []
    for name, member in vars(cls).items():
        if name.startswith("_"):
            continue
        func = member.__func__ if isinstance(member, (classmethod, staticmethod)) else member
        if inspect.isfunction(func):
            found.append((name, func))
    return found


def problems(entry: reference.Entry) -> list[str]:
    """What the docstring of ``entry`` lacks, one item per line (empty when complete)."""
    name = entry.qualname
    obj = _resolve(name)
    if entry.kind == "data":
        source = reference.defining_module(importlib.import_module(entry.module), entry.name)
        if reference.attribute_doc(source, entry.name):
            return []
        return [f"{name}: no '#:' description where it is assigned ({source})"]
    doc = inspect.getdoc(obj) or ""
    if not doc:
        return [f"{name}: no docstring"]
    found = []
    # an exception or warning class documents its parameters; it is what others raise
    exception = entry.kind == "class" and issubclass(obj, BaseException)
    codes = (PARAM_CODES if exception else CLASS_CODES) if entry.kind == "class" \
        else FUNCTION_CODES
    found += [f"{name}: {p}" for p in _numpydoc_problems(name, codes)]
    sections = NumpyDocString(doc)
    target = obj.__init__ if entry.kind == "class" else obj
    if (not sections["Raises"] and _has_parameters(target) and not exception
            and (name, "Raises") not in EXEMPT):
        found.append(f"{name}: no Raises section")
    if sections["Examples"] and not any(">>>" in line for line in sections["Examples"]):
        found.append(f"{name}: the Examples section has no '>>>' line to run")
    if entry.kind == "class":
        for meth_name, _ in _own_methods(obj):
            qual = f"{name}.{meth_name}"
            found += [f"{qual}: {p}" for p in _numpydoc_problems(qual, PARAM_CODES)]
    return found


#: The most lines a docstring may have before its first section: the one-line summary, a
#: blank line, an extended summary of at most three lines and a blank line.
MAX_HEAD_LINES = 6
#: The longest one-line summary (numpy's docstrings keep it within a line of code).
MAX_SUMMARY_CHARS = 92
_SECTION_NAMES = {"Parameters", "Returns", "Yields", "Receives", "Other Parameters", "Raises",
                  "Warns", "Warnings", "See Also", "Notes", "References", "Examples",
                  "Attributes", "Methods"}
_CITATION = re.compile(r"\[(\w+)\]_")
_REFERENCE = re.compile(r"^\.\. \[(\w+)\]", re.M)


def _section_starts(lines: list[str]) -> dict[str, int]:
    """{section name: index of its header line} of a numpydoc docstring."""
    return {lines[i].strip(): i for i in range(len(lines) - 1)
            if lines[i].strip() in _SECTION_NAMES and lines[i + 1].strip()
            and set(lines[i + 1].strip()) == {"-"}}


def layout_problems(name: str, doc: str) -> list[str]:
    """What breaks the layout rule in the docstring ``doc`` of ``name`` (empty when none).

    The summary is one line that ends with a period, at most MAX_SUMMARY_CHARS long; the text
    before the first section is at most MAX_HEAD_LINES lines; every ``[k]_`` cited has its
    ``.. [k]`` in a References section, and every reference listed is cited.
    """
    lines = doc.strip("\n").splitlines()
    if not lines:
        return [f"{name}: no docstring"]
    found = []
    summary = lines[0].strip()
    if len(lines) > 1 and lines[1].strip():
        found.append(f"{name}: the summary runs over more than one line")
    if not summary.endswith("."):
        found.append(f"{name}: the summary does not end with a period")
    if len(summary) > MAX_SUMMARY_CHARS:
        found.append(f"{name}: the summary has {len(summary)} characters "
                     f"(> {MAX_SUMMARY_CHARS})")
    starts = _section_starts(lines)
    head = min(starts.values(), default=len(lines))
    if head > MAX_HEAD_LINES:
        found.append(f"{name}: {head} lines before the first section (> {MAX_HEAD_LINES}); "
                     "move the derivation to Notes")
    return found + citation_problems(name, doc)


def citation_problems(name: str, doc: str) -> list[str]:
    """Every ``[k]_`` that ``doc`` cites is listed in its References, and only those."""
    found = []
    lines = doc.strip("\n").splitlines()
    cited = set(_CITATION.findall(doc))
    refs = _section_starts(lines).get("References")
    listed = set(_REFERENCE.findall("\n".join(lines[refs:]))) if refs is not None else set()
    if cited and refs is None:
        found.append(f"{name}: cites {sorted(cited)} but has no References section")
    elif cited - listed:
        found.append(f"{name}: cites {sorted(cited - listed)}, which References does not list")
    if listed - cited:
        found.append(f"{name}: References lists {sorted(listed - cited)}, which the text "
                     "does not cite")
    paper = re.search(r"^\.\. \[(\w+)\] .*Aguilar-Iba", "\n".join(lines), re.M)
    if paper and paper.group(1) != "1":
        found.append(f"{name}: the paper is [{paper.group(1)}]; it is [1] wherever it is cited")
    return found


def _documented_objects() -> list[tuple[str, object]]:
    """Every public function and class once, with its own public methods and properties."""
    found, seen = [], set()
    for entry in public_entries():
        if entry.kind not in ("function", "class") or not entry.documented_here:
            continue
        obj = _resolve(entry.qualname)
        if id(obj) in seen:
            continue
        seen.add(id(obj))
        found.append((entry.qualname, obj))
        if entry.kind == "class":
            found += [(f"{entry.qualname}.{n}", f) for n, f in _own_methods(obj)]
            found += [(f"{entry.qualname}.{n}", m.fget) for n, m in vars(obj).items()
                      if isinstance(m, property) and not n.startswith("_") and m.fget.__doc__]
    return found


def test_docstring_layout() -> None:
    """One-line summaries, short extended summaries, and References for what is cited."""
    objects = _documented_objects()
    assert len(objects) > 200, "the walk found too few public objects"
    missing = [p for name, obj in objects for p in layout_problems(name, inspect.getdoc(obj))]
    # module docstrings may be long (they carry the derivations the functions cite), but
    # what they cite they list
    missing += [p for module in reference.public_modules()
                for p in citation_problems(module.__name__, inspect.getdoc(module) or "")]
    assert not missing, "docstring layout:\n" + "\n".join(missing)


def test_the_layout_check_catches_each_break() -> None:
    """layout_problems fails each broken layout (so test_docstring_layout can fail)."""
    good = ("Add two numbers.\n\nParameters\n----------\na : float\n\n"
            "Notes\n-----\nAs in [1]_.\n\nReferences\n----------\n.. [1] A book.\n")
    assert layout_problems("f", good) == []
    long_head = "Add two numbers.\n\n" + "Why.\n" * MAX_HEAD_LINES + "\nReturns\n-------\nx\n"
    cases = {
        "more than one line": "Add two\nnumbers.\n",
        "period": "Add two numbers\n",
        "characters": "Add " + "two " * 30 + "numbers.\n",
        "before the first section": long_head,
        "no References section": "Add two numbers.\n\nNotes\n-----\nAs in [1]_.\n",
        "does not list": good.replace(".. [1]", ".. [2]").replace("[1]_", "[1]_ and [2]_"),
        "does not cite": good.replace("As in [1]_.", "As in a book."),
        "it is [1] wherever": good.replace("[1]_", "[1]_, [2]_").replace(
            "A book.", "A book.\n.. [2] C. Aguilar-Ibañez et al., 2014."),
    }
    for words, doc in cases.items():
        assert any(words in p for p in layout_problems("f", doc)), (words, doc)


def _params() -> list:
    out = []
    for entry in public_entries():
        marks = []
        if entry.qualname in PENDING:
            missing = problems(entry)
            reason = "PENDING (not the docs branch's module): " + (
                "; ".join(p.replace(entry.qualname + ".", "").removeprefix(entry.qualname + ": ")
                          for p in missing) if missing else "complete now")
            marks = [pytest.mark.xfail(strict=True, reason=reason)]
        out.append(pytest.param(entry, id=entry.qualname, marks=marks))
    return out


@pytest.mark.parametrize("entry", _params())
def test_docstring_is_complete(entry: reference.Entry) -> None:
    missing = problems(entry)
    if missing:
        print("\n".join(missing))
    assert not missing, "incomplete docstring:\n" + "\n".join(missing)


def test_pending_and_exempt_names_are_public() -> None:
    """A stale PENDING or EXEMPT entry (a renamed or removed object) is an error."""
    names = {e.qualname for e in public_entries()}
    assert not PENDING - names, f"not public (remove from PENDING): {sorted(PENDING - names)}"
    stale = {n for n, _ in EXEMPT} - names
    assert not stale, f"not public (remove from EXEMPT): {sorted(stale)}"
    assert len(EXEMPT) <= 4, "the exemptions list must stay a few entries long"


def test_the_checks_catch_an_incomplete_docstring(monkeypatch: pytest.MonkeyPatch) -> None:
    """The checks fail on a docstring that lacks each item (so the test above can fail)."""
    import types

    mod = types.ModuleType("robustpi_fake_docs")

    def half_documented(a: float, b: float) -> float:
        """Add two numbers.

        Parameters
        ----------
        a : float
            First.
        """
        return a + b

    half_documented.__module__ = mod.__name__
    mod.half_documented = half_documented
    monkeypatch.setitem(sys.modules, mod.__name__, mod)
    entry = reference.Entry(mod.__name__, "half_documented", "function", mod.__name__)
    text = "\n".join(problems(entry))
    assert "PR01" in text and "b" in text
    assert "RT01" in text
    assert "EX01" in text
    assert "no Raises section" in text
