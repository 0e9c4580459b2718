"""The ``robustpi`` command: ``robustpi reproduce`` and ``robustpi design SPEC.toml``.

Exit codes: 0 when everything passes, 1 when a comparison with the paper or a
design check fails (or an example could not run), 2 for a usage error or an
invalid spec (the message names the offending key; no traceback).
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import re
import sys
import time
import traceback
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from .. import __version__
from .report import Section, paper_caption, write_report

__all__ = ["main", "discover_examples", "build_parser", "reproduce"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


def discover_examples() -> list[str]:
    """Names of the modules of :mod:`robustpi.paper` (the reproductions), in paper order.

    Every public module of the package is listed (``example1``, ``example2``,
    then the others alphabetically); :func:`reproduce` runs each one that has a
    ``run(out_dir)`` function. Nothing is registered by hand: a reproduction
    added to ``robustpi/paper`` is picked up.
    """
    from .. import paper

    names = [m.name for m in pkgutil.iter_modules(paper.__path__) if not m.name.startswith("_")]
    return sorted(names, key=lambda n: (not n.startswith("example"), n))


def _first_paragraph(doc: str | None) -> str:
    """The first two paragraphs of a docstring as plain prose (roles, ``::`` removed)."""
    text = (doc or "").strip().split("\n\n")
    prose = " ".join(" ".join(p.split()) for p in text[:2])
    prose = re.sub(r":\w+:`~?([^`]+)`", r"\1", prose).replace("``", "")
    return re.sub(r"::$", ".", prose.replace(":: ", ": "))


def _say(quiet: bool, message: str) -> None:
    if not quiet:
        print(message, file=sys.stderr, flush=True)


def _run_example(name: str, out: Path) -> Section | None:
    """Run one module's ``run(out/name)``; None when the module has no ``run``."""
    try:
        module = importlib.import_module(f"robustpi.paper.{name}")
    except Exception as err:  # an example that does not import is a failure, not a skip
        return Section(f"robustpi.paper.{name}", error=f"import failed: {err!r}",
                       details=traceback.format_exc())
    run = getattr(module, "run", None)
    if not callable(run):
        return None
    try:
        result = run(out / name)
    except Exception as err:
        return Section(f"robustpi.paper.{name}", paper=_first_paragraph(module.__doc__),
                       error=f"run() raised {err!r}", details=traceback.format_exc())
    caption = paper_caption(result.title, module.__doc__ or "")
    paper = " ".join(p for p in (caption, _first_paragraph(module.__doc__)) if p)
    section = Section(
        result.title, paper=paper, figures=[Path(f) for f in result.figures],
        comparisons=list(result.comparisons), details=result.report,
        files=[Path(v) for v in result.data.values() if isinstance(v, Path)],
    )
    return section


def _timed(name: str, out: Path) -> tuple[Section | None, float]:
    start = time.perf_counter()
    section = _run_example(name, out)
    return section, time.perf_counter() - start


def reproduce(out_dir: Path | str = "out", only: Sequence[str] | None = None,
              quiet: bool = False, jobs: int = 1) -> tuple[list[Section], Path, Path]:
    """Run the paper's reproductions and write ``report.md`` / ``report.html``.

    Parameters
    ----------
    out_dir : path
        Output folder; each example writes its figures into ``out_dir/<name>/``.
    only : sequence of str, optional
        Run only these modules of :mod:`robustpi.paper`.
    quiet : bool
        Suppress the progress lines on stderr.
    jobs : int, default 1
        Run this many examples at once, in separate processes.

    Returns
    -------
    (sections, markdown path, html path)
        The sections are in paper order, whatever order the runs finish in.
    """
    out = Path(out_dir)
    names = discover_examples()
    if only:
        unknown = [n for n in only if n not in names]
        if unknown:
            raise ValueError(
                f"unknown example(s) {', '.join(unknown)}; available: {', '.join(names)}"
            )
        names = [n for n in names if n in only]
    if int(jobs) != jobs or jobs < 1:
        raise ValueError(f"jobs must be a positive integer, got {jobs!r}")
    total = len(names)
    results: dict[str, Section | None] = {}

    def done(i: int, name: str, section: Section | None, seconds: float) -> None:
        results[name] = section
        if section is None:
            _say(quiet, f"[{i}/{total}] {name}: not a reproduction (no run()), skipped")
            return
        verdict = "PASS" if section.passed else "FAIL"
        _say(quiet, f"[{i}/{total}] {name}: {verdict} in {seconds:.1f} s"
             + (f" ({section.error})" if section.error else ""))

    if jobs > 1 and total > 1:
        with ProcessPoolExecutor(max_workers=int(jobs)) as pool:
            futures = {pool.submit(_timed, name, out): name for name in names}
            _say(quiet, f"running {total} examples, {int(jobs)} at a time: {', '.join(names)}")
            for i, fut in enumerate(as_completed(futures), 1):
                name = futures[fut]
                try:
                    section, seconds = fut.result()
                except Exception as err:  # a worker that died
                    section, seconds = Section(f"robustpi.paper.{name}",
                                               error=f"worker failed: {err!r}"), 0.0
                done(i, name, section, seconds)
    else:
        for i, name in enumerate(names, 1):
            _say(quiet, f"[{i}/{total}] {name}: running")
            done(i, name, *_timed(name, out))
    sections = [results[n] for n in names if results[n] is not None]
    md, page = write_report("robustpi reproduce: the paper's examples", sections, out)
    return sections, md, page


def _cmd_reproduce(args: argparse.Namespace) -> int:
    if args.list:
        for name in discover_examples():
            print(name)
        return EXIT_OK
    try:
        sections, md, page = reproduce(args.out, args.only, args.quiet, args.jobs)
    except ValueError as err:
        print(f"robustpi reproduce: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    for s in sections:
        print(f"{'PASS' if s.passed else 'FAIL'}  {s.title}")
        for c in s.comparisons:
            if not c.passed:
                print(f"      failed: {c.quantity}: {c.value!r} ({c.criterion})")
        if s.error:
            print(f"      error: {s.error}")
    print(f"report: {md}\n        {page}")
    return EXIT_OK if sections and all(s.passed for s in sections) else EXIT_FAILED


def _cmd_design(args: argparse.Namespace) -> int:
    from .design import DesignError, run_design
    from .spec import SpecError, load_spec

    try:
        spec = load_spec(args.spec)
    except SpecError as err:
        print(f"robustpi design: error in {args.spec}: {err}", file=sys.stderr)
        return EXIT_USAGE
    try:
        outcome = run_design(spec, args.out, show_progress=not args.quiet)
    except DesignError as err:
        print(f"robustpi design: {err}", file=sys.stderr)
        return EXIT_FAILED
    print(repr(outcome.gains))
    print()
    print(outcome.conditions)
    print()
    print(outcome.verification)
    print(f"\nreport: {outcome.markdown}\n        {outcome.html}")
    return EXIT_OK if outcome.ok else EXIT_FAILED


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``robustpi`` command."""
    parser = argparse.ArgumentParser(
        prog="robustpi",
        description="Nonlinear robust PI controller toolbox (Aguilar-Ibanez et al., "
        "Int. J. Control 87(5), 2014): reproduce the paper, design gains.",
        epilog="Exit codes: 0 all pass, 1 a check fails, 2 usage error or invalid spec.",
    )
    parser.add_argument("--version", action="version", version=f"robustpi {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    rep = sub.add_parser(
        "reproduce", help="run the paper's examples and write a report",
        description="Run every reproduction in robustpi.paper (Example 1, the pendulum on a "
        "DC motor, the cascade, ...), save their figures and write report.md and "
        "report.html, which set the paper's figures beside the toolbox's with pass/fail.",
    )
    rep.add_argument("--out", default="out", type=Path, metavar="DIR",
                     help="output folder (default: out)")
    rep.add_argument("--only", nargs="+", metavar="NAME",
                     help="run only these examples (see --list)")
    rep.add_argument("--list", action="store_true", help="list the examples and exit")
    rep.add_argument("-j", "--jobs", type=int, default=1, metavar="N",
                     help="run N examples at once, in separate processes (default: 1)")
    rep.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    rep.set_defaults(func=_cmd_reproduce)

    des = sub.add_parser(
        "design", help="design and verify gains for a plant described in a TOML spec",
        description="Design robust PI gains for the plant in SPEC.toml, check conditions "
        "(14), simulate the nominal plant, every corner of the uncertainty box and random "
        "plants, and write SPEC.md / SPEC.html / SPEC.png. Plant kinds: first_order (1); "
        "second_order (21) with controller (23) on sigma; cascade (30) with controller (32) "
        "and the Lyapunov tuning (35). See examples/specs/ and robustpi.cli.spec for the "
        "format.",
    )
    des.add_argument("spec", type=Path, metavar="SPEC.toml", help="the design spec")
    des.add_argument("--out", default="out", type=Path, metavar="DIR",
                     help="output folder (default: out)")
    des.add_argument("-q", "--quiet", action="store_true", help="no progress display")
    des.set_defaults(func=_cmd_design)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``robustpi`` console script; returns the exit code."""
    import matplotlib

    matplotlib.use("Agg")  # the command writes files; it never opens a window
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
