"""Build the documentation's gallery: run the reproductions and the designs, write rst.

Called by conf.py when Sphinx starts. Everything it writes goes to docs/out/
(ignored by git): the figures, report.md/report.html of ``robustpi reproduce``,
the design reports of examples/specs/*.toml, and gallery.rst, which
docs/gallery.rst includes. The guide pages show the same PNGs (they do not run the
simulations again).

The designs run in a worker process while the reproductions run: ``robustpi reproduce``
keeps one core busy with its longest example long after the others are done.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from robustpi.cli import reproduce
from robustpi.cli.design import run_design
from robustpi.design import DesignSpec
from robustpi.records import Section

_RST_SPECIAL = str.maketrans({c: "\\" + c for c in "\\*`|_"})


def _escape(text: str) -> str:
    """Plain text for rst: inline markup escaped, no literal blocks, no list markers.

    A leading "(14)", "-" or "3." would start an enumerated or bullet list in a
    table cell; an escaped space before it (which renders as nothing) stops that.
    """
    out = str(text).replace("::", ":").translate(_RST_SPECIAL)
    if out and (out[0] in "(-+*#" or out[0].isdigit()):
        out = "\\ " + out
    return out


def _value(value: object) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def _section_rst(section: Section, src: Path, level: str = "-") -> list[str]:
    lines = [section.title, level * len(section.title), ""]
    verdict = "**PASS**" if section.passed else "**FAIL**"
    lines += [f"Result: {verdict}", ""]
    if section.error:
        lines += [f"Error: ``{section.error}``", ""]
    if section.paper:
        lines += [f"*The paper:* {_escape(section.paper)}", ""]
    for fig in section.figures:
        rel = Path(fig).resolve().relative_to(src).as_posix()
        lines += [f".. figure:: /{rel}", "   :width: 100%", "",
                  f"   The toolbox's figure ({Path(fig).name}).", ""]
    if section.comparisons:
        lines += [".. list-table::", "   :header-rows: 1", "   :widths: 34 22 16 18 10", "",
                  "   * - quantity", "     - paper", "     - toolbox", "     - criterion",
                  "     - result"]
        for c in section.comparisons:
            lines += [f"   * - {_escape(c.quantity)}", f"     - {_escape(c.paper)}",
                      f"     - {_escape(_value(c.value))}", f"     - {_escape(c.criterion)}",
                      f"     - {'pass' if c.passed else '**FAIL**'}"]
        lines.append("")
    if section.details:
        lines += [".. code-block:: text", ""]
        lines += [f"   {line}" if line else "" for line in section.details.rstrip().splitlines()]
        lines.append("")
    return lines


DESIGN_SPECS = ("first_order", "pendulum", "cascade", "chain6", "dc_motor")

GALLERY_TIME_LIMIT = 900.0
"""Work budget (CPU s) of each gallery design's verification, in place of the spec's."""


def run_designs(src: Path, out: Path) -> list[tuple[str, Section]]:
    """Design, check and verify each spec of :data:`DESIGN_SPECS` into ``out``, in turn."""
    designs = []
    for name in DESIGN_SPECS:
        spec = DesignSpec.from_toml(src.parent / "examples" / "specs" / f"{name}.toml")
        # the docs build is not a speed test: a loaded machine must not fail it
        spec = dataclasses.replace(spec, verify=dataclasses.replace(
            spec.verify, cpu_limit=GALLERY_TIME_LIMIT))
        outcome = run_design(spec, out, show_progress=False)
        # the design workflow's report holds the Design (robustpi.design); older ones the gains
        gains = outcome.design.gains if hasattr(outcome, "design") else outcome.gains
        designs.append((name, Section(
            spec.title, figures=[str(f) for f in outcome.figures],
            details=f"{gains!r}\n\n{outcome.conditions}\n\n{outcome.verification}",
        )))
    designs.append(("dc_motor.py", _motor_at_100_hz(src, out / "dc_motor_100hz")))
    return designs


def _motor_at_100_hz(src: Path, out: Path) -> Section:
    """examples/dc_motor.py: the motor's 100 Hz controller against the nominal and corner
    plants, its limit and its C code (the figure and the script's printout)."""
    import contextlib
    import importlib.util
    import io

    spec = importlib.util.spec_from_file_location("dc_motor_example",
                                                  src.parent / "examples" / "dc_motor.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        module.main(out)
    return Section("DC motor: the 100 Hz controller and its limit (examples/dc_motor.py)",
                   figures=[str(out / "dc_motor_100hz.png")], details=text.getvalue())


def build_gallery(src: Path, out: Path) -> Path:
    """Run ``robustpi reproduce`` and the designs into ``out``; write ``out/gallery.rst``."""
    start = time.perf_counter()
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    jobs = max(1, min(4, os.cpu_count() or 1))
    with ProcessPoolExecutor(max_workers=1) as pool:
        pending = pool.submit(run_designs, src, out / "design")
        sections, _, _ = reproduce(out / "reproduce", quiet=False, jobs=jobs)
        designs = pending.result()
    lines = [
        f"*Generated by the documentation build in {time.perf_counter() - start:.0f} s, "
        f"with robustpi's own code: the same as* ``robustpi reproduce`` *and*",
        "``robustpi design examples/specs/*.toml``.",
        "",
        "The paper's examples",
        "====================",
        "",
    ]
    for section in sections:
        lines += _section_rst(section, src)
    lines += ["Designs from TOML specs", "=======================", ""]
    for name, section in designs:
        lines += _section_rst(section, src)
        if name.endswith(".py"):
            lines += [f"The script, ``examples/{name}``:", "",
                      f".. literalinclude:: ../examples/{name}", "   :language: python", ""]
            continue
        lines += [f"The spec, ``examples/specs/{name}.toml``:", "",
                  f".. literalinclude:: ../examples/specs/{name}.toml", "   :language: toml", ""]
    path = out / "gallery.rst"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
