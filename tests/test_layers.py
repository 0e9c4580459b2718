"""The layers the imports obey ([tool.importlinter] in pyproject.toml).

Bottom to top: core -> blocks -> theory (tuning) -> engine (ensemble) -> front door
(simulation) -> verification -> digital -> codegen -> workflow (design) -> applications
(paper, cli). The contract is checked by import-linter; these tests also check that every
module of the package is in a layer and that no function imports the toolbox lazily (an
import inside a function is how a cycle or an upward import hides from the contract).
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "robustpi"

#: Function-level imports allowed: optional or heavy third-party/stdlib modules only.
OPTIONAL = {"numba", "cloudpickle", "tqdm", "matplotlib", "multiprocessing", "concurrent",
            "os", "threading", "warnings"}


def _contracts() -> list[dict]:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    return config["tool"]["importlinter"]["contracts"]


def _layer_modules() -> list[set[str]]:
    (layers,) = [c["layers"] for c in _contracts() if c["type"] == "layers"]
    return [{m.strip() for part in layer.split("|") for m in part.split(":")} for layer in layers]


def test_every_module_of_the_package_is_in_exactly_one_layer():
    children = {f"robustpi.{p.stem if p.suffix == '.py' else p.name}"
                for p in PACKAGE.iterdir()
                if (p.suffix == ".py" and p.name != "__init__.py")
                or (p.is_dir() and (p / "__init__.py").exists())}
    named = [m for layer in _layer_modules() for m in layer]
    assert sorted(set(named)) == sorted(named), "a module is named in two layers"
    assert set(named) == children


def test_the_import_contracts_are_kept(capsys):
    from importlinter.application.use_cases import lint_imports
    from importlinter.configuration import configure

    configure()
    kept = lint_imports(config_filename=str(ROOT / "pyproject.toml"), cache_dir=None,
                        no_logo=True)
    assert kept, capsys.readouterr().out


def _function_imports(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every import inside a function of ``path``."""
    found = []

    class Visitor(ast.NodeVisitor):
        depth = 0

        def visit_FunctionDef(self, node):
            self.depth += 1
            self.generic_visit(node)
            self.depth -= 1

        visit_AsyncFunctionDef = visit_FunctionDef

        def visit_Import(self, node):
            if self.depth:
                found.extend((node.lineno, a.name) for a in node.names)

        def visit_ImportFrom(self, node):
            if self.depth:
                found.append((node.lineno, "." * node.level + (node.module or "")))

    Visitor().visit(ast.parse(path.read_text(), str(path)))
    return found


def test_no_function_imports_the_toolbox():
    """Inside robustpi/, a function may import only an optional or heavy dependency
    (numba, cloudpickle, tqdm, matplotlib, process pools); the command line (the top
    layer) may import the toolbox per command."""
    bad = [f"{path.relative_to(ROOT)}:{line}: {name}"
           for path in sorted(PACKAGE.rglob("*.py")) if "cli" not in path.relative_to(PACKAGE).parts
           for line, name in _function_imports(path)
           if name.split(".")[0] not in OPTIONAL]
    assert not bad, "imports inside functions:\n" + "\n".join(bad)
