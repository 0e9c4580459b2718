"""The README is a front door whose promises hold: its quick start is the example script's,
it stays short, and it names no tracker numbers."""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _readme_quick_start() -> str:
    section = README.split("## Quick start", 1)[1]
    return section.split("```python\n", 1)[1].split("```", 1)[0]


def _script_quick_start() -> str:
    text = (ROOT / "examples" / "quick_start.py").read_text(encoding="utf-8")
    body = text.split("# README quick start: begin\n", 1)[1]
    body = body.split("# README quick start: end", 1)[0]
    return textwrap.dedent(body.rstrip(" "))


def test_quick_start_equals_the_example_script():
    assert _readme_quick_start() == _script_quick_start()


def test_readme_is_a_front_door():
    lines = README.count("\n")
    assert lines <= 160, f"README.md has {lines} lines; keep it a front door (<= 160)"
    for cmd in ("bash .ci/run", "robustpi reproduce"):
        assert cmd in README


def test_no_tracker_numbers_in_shipped_files():
    pattern = re.compile(r"\bissues? #?\d+", re.IGNORECASE)
    hits = []
    for folder in ("robustpi", "examples", "docs"):
        for path in (ROOT / folder).rglob("*"):
            if path.suffix not in {".py", ".rst", ".md", ".toml", ".ipynb", ".txt"}:
                continue
            if "build" in path.parts or "out" in path.parts:
                continue
            for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
                if pattern.search(line):
                    hits.append(f"{path.relative_to(ROOT)}:{i}: {line.strip()[:80]}")
    hits += [f"README.md: {m.group(0)}" for m in pattern.finditer(README)]
    assert not hits, "\n".join(hits)


def test_readme_links_resolve():
    for target in re.findall(r"\]\(((?!https?:)[^)#]+)\)", README):
        assert (ROOT / target).exists(), f"README links to a missing file: {target}"
