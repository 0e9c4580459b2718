"""Write the tables of benchmarks/README.md (and docs/guide/engine.md) from benchmarks/results/.

Run: ``python benchmarks/tables.py`` after a benchmark run (``--check`` only says whether the
README is up to date; ``tests/test_benchmark_tables.py`` runs that). Each table sits between
``<!-- table: NAME -->`` and ``<!-- end table -->`` in the README, and is rendered from
``results/NAME.json`` by the benchmark script's own printing code, so the README's figures are
those of the last full run, never retyped.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import json
import re
import sys
from pathlib import Path
from types import ModuleType

HERE = Path(__file__).resolve().parent
README = HERE / "README.md"
DOCS = HERE.parent / "docs" / "guide" / "engine.md"
FILES = (README, DOCS)
"""The files with table blocks: the benchmarks' README and the engine guide (accuracy)."""
BLOCK = re.compile(r"(<!-- table: (\w+) -->\n)(.*?)(<!-- end table -->)", re.DOTALL)


def _script(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"_bench_{name}", HERE / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def render(name: str) -> str:
    """The markdown of ``results/<name>.json``, printed by ``<name>.py``'s ``tables()``."""
    results = json.loads((HERE / "results" / f"{name}.json").read_text())
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        _script(name).tables(results)
    lines: list[str] = []
    for line in buf.getvalue().strip("\n").splitlines():
        if lines and line and lines[-1] and line.startswith("|") != lines[-1].startswith("|"):
            lines.append("")  # markdown wants a table apart from its caption
        lines.append(line)
    return "\n".join(lines) + "\n"


def rewrite(text: str) -> str:
    """``text`` with every table block re-rendered from its results file."""
    return BLOCK.sub(lambda m: m.group(1) + render(m.group(2)) + m.group(4), text)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the README is stale")
    args = ap.parse_args()
    stale = 0
    for path in FILES:
        old = path.read_text(encoding="utf-8")
        new = rewrite(old)
        if args.check:
            print(f"{path.name}: " + ("up to date" if new == old else
                                      "stale: run python benchmarks/tables.py"))
            stale |= new != old
        elif new != old:
            path.write_text(new, encoding="utf-8")
            print(f"written {path}")
    return int(stale)


if __name__ == "__main__":
    raise SystemExit(main())
