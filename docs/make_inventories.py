"""Write the small intersphinx inventories in docs/inventories/ (run by hand, committed).

The documentation build has no network (CI has none), so intersphinx cannot download the
``objects.inv`` of python-control, numpy, scipy, matplotlib and Python. This script writes a
small one for each project instead, with Sphinx's own inventory writer
(:meth:`sphinx.util.inventory.InventoryFile.dump`), listing the objects our docstrings and
guide pages refer to and the page of each on the project's site. ``docs/conf.py`` points
``intersphinx_mapping`` at these files, so ``control.NonlinearIOSystem`` in a docstring is a
link to python-control's page for it.

Add an object here when a docstring starts to refer to it, then run::

    python docs/make_inventories.py

The docs build (``nitpicky`` in conf.py, with ``-W``) fails on a reference to a
``control.*``, ``numpy.*``, ``scipy.*`` or ``matplotlib.*`` object that these inventories lack,
and names it.

The script reads every inventory back with :meth:`InventoryFile.load` and checks that each
entry resolves to the URL written here.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

from sphinx.util.inventory import InventoryFile

__all__ = ["INVENTORIES", "Project", "main", "write_inventory"]

HERE = Path(__file__).resolve().parent
OUT = HERE / "inventories"


@dataclass(frozen=True)
class Project:
    """One external project: its site, its version and the objects we link to.

    ``objects`` maps ``(name, role)`` (role as in ``py:class``) to the page of the object
    relative to ``url``; the anchor is the object's name (``module-<name>`` for a module), as
    Sphinx writes it.
    """

    name: str
    version: str
    url: str
    objects: dict[tuple[str, str], str]
    #: Where a class really lives (``control.timeresp.TimeResponseData``), which is what
    #: autodoc writes for a base class, mapped to its public name (``control.TimeResponseData``).
    canonical: dict[str, str] = field(default_factory=dict)


def _gen(prefix: str, role: str, names: list[str]) -> dict[tuple[str, str], str]:
    """Objects that each have their own autosummary page ``<prefix><name>.html``."""
    return {(n, role): f"{prefix}{n}.html" for n in names}


CONTROL = Project(
    "python-control", "0.10.1", "https://python-control.readthedocs.io/en/0.10.1/",
    {
        **_gen("generated/", "py:class", [
            "control.NonlinearIOSystem", "control.InputOutputSystem",
            "control.InterconnectedSystem", "control.StateSpace", "control.TransferFunction",
            "control.TimeResponseData", "control.TimeResponseList", "control.ControlPlot",
        ]),
        **_gen("generated/", "py:function", [
            "control.interconnect", "control.input_output_response", "control.nlsys",
            "control.ss", "control.tf", "control.time_response_plot", "control.feedback",
            "control.linearize", "control.summing_junction", "control.find_eqpt",
            "control.forced_response", "control.step_response",
        ]),
    },
    canonical={
        f"control.{module}.{name}": f"control.{name}" for module, name in [
            ("nlsys", "NonlinearIOSystem"), ("iosys", "InputOutputSystem"),
            ("nlsys", "InterconnectedSystem"), ("statesp", "StateSpace"),
            ("xferfcn", "TransferFunction"), ("timeresp", "TimeResponseData"),
            ("timeresp", "TimeResponseList"), ("ctrlplot", "ControlPlot"),
        ]
    },
)

NUMPY = Project(
    "NumPy", "2.4", "https://numpy.org/doc/stable/",
    {
        **_gen("reference/generated/", "py:class", ["numpy.ndarray", "numpy.dtype"]),
        **_gen("reference/generated/", "py:function", [
            "numpy.asarray", "numpy.linspace", "numpy.broadcast_to", "numpy.interp",
            "numpy.clip", "numpy.tanh", "numpy.arctan", "numpy.sign", "numpy.abs",
        ]),
        ("numpy.random.Generator", "py:class"): "reference/random/generator.html",
        ("numpy.random.default_rng", "py:function"): "reference/random/generator.html",
        ("numpy.typing.ArrayLike", "py:data"): "reference/typing.html",
        ("numpy.typing.NDArray", "py:data"): "reference/typing.html",
        ("numpy.inf", "py:data"): "reference/constants.html",
        # numpydoc's type aliases: array_like -> :term:`numpy:array_like`
        ("array_like", "std:term"): "glossary.html",
        ("numpy.nan", "py:data"): "reference/constants.html",
    },
)

SCIPY = Project(
    "SciPy", "1.17", "https://docs.scipy.org/doc/scipy/",
    {
        **_gen("reference/generated/", "py:function", [
            "scipy.integrate.solve_ivp", "scipy.linalg.solve_continuous_lyapunov",
            "scipy.optimize.brentq", "scipy.optimize.minimize", "scipy.stats.qmc.scale",
        ]),
        **_gen("reference/generated/", "py:class", [
            "scipy.integrate.OdeSolver", "scipy.integrate.LSODA", "scipy.integrate.RK45",
            "scipy.integrate.BDF", "scipy.integrate.Radau", "scipy.stats.qmc.LatinHypercube",
            "scipy.stats.qmc.Sobol", "scipy.sparse.csc_matrix", "scipy.sparse.csr_matrix",
        ]),
        ("scipy.integrate", "py:module"): "reference/integrate.html",
        ("scipy.optimize.OptimizeResult", "py:class"):
            "reference/generated/scipy.optimize.OptimizeResult.html",
    },
)

MATPLOTLIB = Project(
    "Matplotlib", "3.11", "https://matplotlib.org/stable/",
    {
        **_gen("api/_as_gen/", "py:class", [
            "matplotlib.figure.Figure", "matplotlib.axes.Axes", "matplotlib.lines.Line2D",
        ]),
        **_gen("api/_as_gen/", "py:function", [
            "matplotlib.pyplot.subplots", "matplotlib.pyplot.figure", "matplotlib.pyplot.close",
            "matplotlib.pyplot.savefig", "matplotlib.pyplot.show",
        ]),
        ("matplotlib.pyplot", "py:module"): "api/pyplot_summary.html",
    },
)

_LIB = "library/"
PYTHON = Project(
    "Python", "3.11", "https://docs.python.org/3/",
    {
        **{(n, "py:class"): f"{_LIB}functions.html" for n in
           ("float", "int", "bool", "complex", "object", "type", "range")},
        **{(n, "py:class"): f"{_LIB}stdtypes.html" for n in
           ("str", "dict", "list", "tuple", "set", "frozenset", "bytes")},
        **{(n, "py:function"): f"{_LIB}functions.html" for n in
           ("callable", "print", "repr", "isinstance", "len")},
        **{(n, "py:exception"): f"{_LIB}exceptions.html" for n in
           ("ValueError", "TypeError", "RuntimeError", "KeyError", "FileNotFoundError",
            "OSError", "ImportError", "ArithmeticError", "NotImplementedError",
            "UserWarning", "RuntimeWarning", "Warning", "Exception")},
        **{(n, "py:data"): f"{_LIB}constants.html" for n in ("None", "True", "False")},
        ("pathlib.Path", "py:class"): f"{_LIB}pathlib.html",
        ("os.PathLike", "py:class"): f"{_LIB}os.html",
        ("collections.abc.Callable", "py:class"): f"{_LIB}collections.abc.html",
        ("collections.abc.Mapping", "py:class"): f"{_LIB}collections.abc.html",
        ("collections.abc.Sequence", "py:class"): f"{_LIB}collections.abc.html",
        ("collections.abc.Iterable", "py:class"): f"{_LIB}collections.abc.html",
        ("collections.abc.Iterator", "py:class"): f"{_LIB}collections.abc.html",
        ("concurrent.futures.Executor", "py:class"): f"{_LIB}concurrent.futures.html",
        ("concurrent.futures.ProcessPoolExecutor", "py:class"):
            f"{_LIB}concurrent.futures.html",
        ("concurrent.futures.ThreadPoolExecutor", "py:class"):
            f"{_LIB}concurrent.futures.html",
        ("dataclasses.dataclass", "py:function"): f"{_LIB}dataclasses.html",
        ("argparse.ArgumentParser", "py:class"): f"{_LIB}argparse.html",
        ("argparse.Namespace", "py:class"): f"{_LIB}argparse.html",
        ("pickle", "py:module"): f"{_LIB}pickle.html",
        # numpydoc's type aliases: sequence, iterable (terms) and bool (a label)
        ("sequence", "std:term"): "glossary.html",
        ("iterable", "std:term"): "glossary.html",
        ("mapping", "std:term"): "glossary.html",
        ("callable", "std:term"): "glossary.html",
        ("bltin-boolean-values", "std:label"): f"{_LIB}stdtypes.html",
        ("tomllib", "py:module"): f"{_LIB}tomllib.html",
    },
)

#: Titles of the labels (what a :ref: without an explicit title shows).
_TITLES = {"bltin-boolean-values": "Boolean Type - bool"}

INVENTORIES = {"control": CONTROL, "numpy": NUMPY, "scipy": SCIPY,
               "matplotlib": MATPLOTLIB, "python": PYTHON}


class _Domain:
    """What :meth:`InventoryFile.dump` reads from a Sphinx domain: a name and its objects."""

    def __init__(self, name: str, objects: list[tuple[str, str, str, str, str, int]]) -> None:
        self.name = name
        self._objects = objects

    def get_objects(self) -> list[tuple[str, str, str, str, str, int]]:
        return self._objects


def write_inventory(project: Project, path: Path) -> Path:
    """Write ``project``'s objects to ``path`` with Sphinx's inventory writer.

    Sphinx's writer takes a build environment and a builder; it uses only the project name
    and version, the domains' ``get_objects()`` and ``builder.get_target_uri(docname)``, so
    this hands it exactly those. A docname here is the page's path (``generated/x.html``).
    """
    domains: dict[str, list[tuple[str, str, str, str, str, int]]] = {}
    for (name, role), page in project.objects.items():
        domain, objtype = role.split(":")
        # (fullname, dispname, type, docname, anchor, priority), anchored as Sphinx does
        display = _TITLES.get(name, name)
        domains.setdefault(domain, []).append(
            (name, display, objtype, page, _anchor(name, role), 1))
    for real, public in project.canonical.items():
        page = project.objects[(public, "py:class")]
        domains["py"].append((real, public, "class", page, public, 1))
    env = SimpleNamespace(
        config=SimpleNamespace(project=project.name, version=project.version),
        domains=SimpleNamespace(sorted=lambda: [_Domain(d, o) for d, o in sorted(domains.items())]),
    )
    builder = SimpleNamespace(get_target_uri=lambda docname: docname)
    path.parent.mkdir(parents=True, exist_ok=True)
    InventoryFile.dump(path, env, builder)  # type: ignore[arg-type]
    _check(project, path)
    return path


def _anchor(name: str, role: str) -> str:
    """The HTML anchor Sphinx gives an object: its name, ``module-<name>``, ``term-<name>``."""
    if role == "py:module":
        return f"module-{name}"
    if role == "std:term":
        return f"term-{name}"
    return name


def _check(project: Project, path: Path) -> None:
    """Read the inventory back and check every object resolves to the intended URL."""
    inv = InventoryFile.load(io.BytesIO(path.read_bytes()), project.url,
                             lambda base, rel: base + rel)
    for (name, role), page in project.objects.items():
        item = inv[role][name]
        uri = item.uri if hasattr(item, "uri") else item[2]
        expected = f"{project.url}{page}#{_anchor(name, role)}"
        if uri != expected:
            raise RuntimeError(f"{path.name}: {name} resolves to {uri}, not {expected}")
    for real, public in project.canonical.items():
        if inv["py:class"][real].uri != inv["py:class"][public].uri:
            raise RuntimeError(f"{path.name}: {real} does not resolve to {public}'s page")


def main() -> None:
    """Write every inventory of :data:`INVENTORIES` to docs/inventories/<key>.inv."""
    for key, project in INVENTORIES.items():
        path = write_inventory(project, OUT / f"{key}.inv")
        print(f"{path.relative_to(HERE.parent)}: {len(project.objects)} objects "
              f"({project.name} {project.version}, {project.url})")


if __name__ == "__main__":
    main()
