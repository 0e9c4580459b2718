"""benchmarks/README.md's tables are generated from benchmarks/results/, never retyped."""

from __future__ import annotations

import importlib.util
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def test_benchmark_readme_tables_match_the_results_files():
    spec = importlib.util.spec_from_file_location("_bench_tables", BENCH / "tables.py")
    tables = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tables)
    text = tables.README.read_text(encoding="utf-8")
    assert text.count("<!-- table: ") >= 2
    assert tables.rewrite(text) == text, "stale tables: run python benchmarks/tables.py"
