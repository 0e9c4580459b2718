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
"""

from __future__ import annotations

import importlib.util
import inspect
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
