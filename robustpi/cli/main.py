"""The ``robustpi`` command: ``reproduce``, ``design SPEC.toml``, ``export-c`` and ``warmup``.

Exit codes: 0 when everything passes, 1 when a comparison with the paper or a
design check fails, an example could not run, or the design or its simulation
failed; 2 for a usage error or an invalid spec (the message names the
offending key, or the file), before any work is done; 130 / 143 when SIGINT /
SIGTERM stopped the command (its worker processes killed, no half-written file:
:mod:`robustpi._pool`, :mod:`robustpi._files`). Every failure is one line on
stderr, never a traceback (``--debug`` adds it; the exit code is the same).
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import pkgutil
import re
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import as_completed
from pathlib import Path
from typing import Any

from .._files import remove_temporaries
from .._pool import process_pool
from .._signals import exit_code, raising_signals, signal_name
from .._version import __version__
from ..records import Section, paper_caption, write_report

__all__ = ["main", "discover_examples", "build_parser", "reproduce"]

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2

_BEAT_SECONDS = 5.0
"""Interval of ``robustpi reproduce``'s progress lines (the heartbeat)."""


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


class _Heartbeat:
    """Prints, every ``every`` seconds, the time since the start and the examples not done yet,
    each with the last progress it reported (:mod:`robustpi.paper._progress`)."""

    def __init__(self, quiet: bool, every: float | None = None) -> None:
        import threading

        self.quiet, self.every = quiet, _BEAT_SECONDS if every is None else every
        self.running: list[str] = []
        self.progress: dict[str, str] = {}
        self._t0 = time.perf_counter()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, daemon=True)

    def start(self, name: str) -> None:
        with self._lock:
            if name not in self.running:
                self.running.append(name)

    def stop(self, name: str) -> None:
        with self._lock:
            if name in self.running:
                self.running.remove(name)
            self.progress.pop(name, None)

    def advance(self, name: str, done: int, total: int, what: str = "") -> None:
        """Record that example ``name`` has finished ``done`` of ``total`` items (``what``)."""
        with self._lock:
            self.progress[name] = f"{done}/{total}" + (f" {what}" if what else "")

    def line(self) -> str:
        """What the next beat prints: the examples running, with their progress ("" if none)."""
        with self._lock:
            busy = "; ".join(f"{n}: {self.progress[n]}" if n in self.progress else n
                             for n in self.running)
        return f"      {time.perf_counter() - self._t0:.0f} s: waiting for {busy}" if busy else ""

    def _beat(self) -> None:
        while not self._stop.wait(self.every):
            text = self.line()
            if text:
                _say(self.quiet, text)

    def __enter__(self) -> _Heartbeat:
        if not self.quiet:
            self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()


_PROGRESS_QUEUE: Any = None
"""In a worker of ``reproduce -j N``: where its example's progress goes (:func:`_worker_init`)."""


def _worker_init(queue: Any) -> None:
    """Pool initializer: send this worker's start and progress messages to ``queue``."""
    global _PROGRESS_QUEUE
    _PROGRESS_QUEUE = queue


def _timed(name: str, out: Path) -> tuple[Section | None, float]:
    """Run one example, timed; in a pool worker, its start and progress go to the parent."""
    from ..paper._progress import listening

    queue = _PROGRESS_QUEUE
    start = time.perf_counter()
    if queue is None:
        return _run_example(name, out), time.perf_counter() - start
    queue.put(("start", name))
    with listening(lambda done, total, what: queue.put(("progress", name, done, total, what))):
        section = _run_example(name, out)
    return section, time.perf_counter() - start


def _expected_seconds(name: str) -> float:
    """The module's ``_RUN_SECONDS`` (its usual CPU seconds), 0 when absent or not importable.

    Importing here, in the parent, before the pool forks, also means the workers start with
    the examples imported (once, not once per worker).
    """
    try:
        module = importlib.import_module(f"robustpi.paper.{name}")
    except Exception:  # noqa: BLE001 - the worker imports it again and reports the failure
        return 0.0
    value = getattr(module, "_RUN_SECONDS", 0.0)
    return float(value) if isinstance(value, (int, float)) else 0.0


def _pool_context() -> Any:
    """fork where the platform has it (workers inherit the imports), else spawn."""
    import multiprocessing as mp

    return mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")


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

    try:
        with _Heartbeat(quiet) as beat:
            if jobs > 1 and total > 1:
                _pooled(names, out, int(jobs), beat, done, quiet)
            else:
                from ..paper._progress import listening

                for i, name in enumerate(names, 1):
                    _say(quiet, f"[{i}/{total}] {name}: running")
                    beat.start(name)
                    with listening(lambda d, n, what, name=name: beat.advance(name, d, n, what)):
                        result = _timed(name, out)
                    beat.stop(name)
                    done(i, name, *result)
    except BaseException:
        # interrupted (Ctrl-C, SIGTERM) or failed: the pools have killed their workers; a
        # worker killed in the middle of a write left a temporary file, never a half file
        remove_temporaries(out)
        raise
    sections = [results[n] for n in names if results[n] is not None]
    md, page = write_report("robustpi reproduce: the paper's examples", sections, out)
    return sections, md, page


def _pooled(names: list[str], out: Path, jobs: int, beat: _Heartbeat,
            done: Callable[[int, str, Section | None, float], None], quiet: bool) -> None:
    """Run the examples ``jobs`` at a time, the longest first (each module's ``_RUN_SECONDS``).

    The workers send their start and progress through a queue, which a thread of this
    process hands to the heartbeat; ``done`` is called as each example finishes.
    """
    import threading

    order = sorted(names, key=lambda n: -_expected_seconds(n))  # stable: paper order on ties
    ctx = _pool_context()
    queue = ctx.SimpleQueue()

    def listen() -> None:
        for message in iter(queue.get, None):
            if message[0] == "start":
                beat.start(message[1])
            else:
                beat.advance(*message[1:])

    listener = threading.Thread(target=listen, daemon=True)
    finished = False
    try:
        # a failure or a signal kills the workers and their children at once (_pool)
        with process_pool(jobs, mp_context=ctx, initializer=_worker_init,
                          initargs=(queue,)) as pool:
            futures = {pool.submit(_timed, name, out): name for name in order}
            listener.start()  # after the workers are forked (no thread of ours inside a read)
            _say(quiet, f"running {len(names)} examples, {jobs} at a time, the longest first: "
                 f"{', '.join(order)}")
            for i, fut in enumerate(as_completed(futures), 1):
                name = futures[fut]
                beat.stop(name)
                try:
                    section, seconds = fut.result()
                except Exception as err:  # a worker that died
                    section, seconds = Section(f"robustpi.paper.{name}",
                                               error=f"worker failed: {err!r}"), 0.0
                done(i, name, section, seconds)
        finished = True
    finally:
        # after a kill a dead worker may hold the queue's lock: then the (daemon) listener
        # is left as it is, never waited for
        if finished and listener.is_alive():
            queue.put(None)
            listener.join(timeout=5)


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


def _check_out(out: Path) -> None:
    """Refuse an output folder that is a file or cannot be written (a usage error)."""
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".robustpi-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        raise UsageError(f"--out {out}: cannot write there ({err.strerror or err})") from None


def _verdict(prog: str, failed: list[Any], what: str, force: bool) -> str:
    """The one sentence on stderr for failed checks: the first one, how many, what was written."""
    first = failed[0].describe()
    more = f" (and {len(failed) - 1} more check(s))" if len(failed) > 1 else ""
    done = (f"{what} written anyway (--force)" if force
            else f"{what} not written (--force writes it)")
    return f"{prog}: FAIL: {first}{more}; {done}"[:600]


def _cmd_design(args: argparse.Namespace) -> int:
    from ..design import DesignSpec
    from .design import run_design

    spec = DesignSpec.from_toml(args.spec)
    _check_out(args.out)
    # one budget of work (--cpu-limit, verify.cpu_limit) over design and verification, and a
    # wall-clock limit only when asked for (--time-limit, verify.time_limit)
    outcome = run_design(spec, args.out, show_progress=not args.quiet,
                         time_limit=args.time_limit, cpu_limit=args.cpu_limit,
                         save_failed=args.force)
    print(repr(outcome.gains))
    print()
    print(outcome.conditions)
    print()
    print(outcome.verification)
    print(f"\nreport: {outcome.markdown}\n        {outcome.html}")
    if outcome.saved is not None:
        print(f"design: {outcome.saved}")
    if not outcome.ok:
        failed = [c for r in (outcome.conditions, outcome.verification) for c in r.failed]
        print(_verdict("robustpi design", failed or [_NotOk("the design")], "design.toml",
                       args.force), file=sys.stderr)
    return EXIT_OK if outcome.ok else EXIT_FAILED


class _NotOk:
    """A failed verdict without a failing check (describe() for :func:`_verdict`)."""

    def __init__(self, what: str) -> None:
        self.what = what

    def describe(self) -> str:
        return f"{self.what} does not pass"


_SAMPLED_FORMS = {"explicit": ("explicit", False), "implicit": ("implicit", False),
                  "implicit + estimate": ("implicit", True)}


def _simulated_band(d: Any, dctrl: Any, quiet: bool = True) -> tuple[Any, str]:
    """The sampled loop of design ``d`` with the discrete block ``dctrl``, simulated over the
    spec's plants (nominal, corners, ``verify.samples`` random ones): the band check, where
    :func:`robustpi.tuning.sampling_check` derives no bound (its assumption A3 fails).

    Returns the check "max |s| for t >= after <= target" and the plants simulated.
    """
    import numpy as np

    from ..design.budget import Deadline
    from ..design.loop import Loop
    from ..design.verification import run_verification
    from ..interconnection import interconnect
    from ..tuning import Check

    sys = d.loop
    names = [f"{b.name}.{o}" for b in sys.syslist for o in b.output_labels]
    outlist = [names[int(np.flatnonzero(row)[0])] for row in np.asarray(sys.output_map)]
    blocks = [dctrl if b.name == d.controller.name else b for b in sys.syslist]
    sampled = interconnect(blocks, inplist=[], outlist=outlist,
                           outputs=list(sys.output_labels), name="sampled")
    ver = run_verification(d.spec, d.gains, Loop(sampled, d.plant, dctrl, None), d.surface,
                           Deadline(), progress=None if not quiet else False)
    (band,) = [c for c in ver.checks if c.name.endswith("plants <= target")]
    return (Check(f"sampled loop simulated: {band.name}", band.lhs, band.rhs, band.relation),
            ver["plants simulated"])


def _cmd_warmup(args: argparse.Namespace) -> int:
    """Compile every numba kernel of the package into numba's disk cache (robustpi._warm)."""
    from .. import _warm

    start = time.perf_counter()
    names = _warm.modules()
    if names:
        _say(args.quiet, f"robustpi warmup: {len(names)} module(s) with numba kernels "
             f"(about {_warm.estimate():.0f} s to compile into an empty cache)")
    done = _warm.warm_all(lambda w: _say(args.quiet, f"robustpi warmup: {w.line()}"))
    if not done:
        _say(args.quiet, "robustpi warmup: nothing to compile (numba is not installed, or "
             "ROBUSTPI_COMPILED=0)")
    else:
        _say(args.quiet, f"robustpi warmup: done in {time.perf_counter() - start:.1f} s; "
             "later runs load the kernels from numba's cache")
    return EXIT_OK


def _cmd_export_c(args: argparse.Namespace) -> int:
    """Design from the spec, discretise at --Ts, check the sampled design and write C.

    The sampled-data check (:func:`robustpi.tuning.sampling_check`) takes the
    proportional-path gain rho of the controller: k_b for the second-order
    plant (rho_l at the surface's origin), rho_l(x0) = rho0 + rho1*||x0|| at
    the spec's initial state for the cascade and the chain (the largest value
    the design expects on its way into the band; rho0 if x0 = 0), with the
    chain's slopes and form, the computation delay (the implicit law
    compensates it, as :func:`robustpi.digital.discretize` does), the design's
    bound on |rho/b| (``lumped``) and the spec's band ``requirements.ybar``.
    Without ``--method`` the first of explicit, implicit, implicit with the
    disturbance estimate that is stable at Ts and meets the band is used. The
    verdict: exit 1 when the design conditions or the sampled check of the
    method used fail (one line on stderr); the C is then written only with
    ``--force``.
    """
    import inspect

    import numpy as np

    from .. import codegen, digital, tuning
    from ..design import DesignSpec, design
    from ..design.kinds import PLANT_KINDS

    try:
        codegen.check_name(args.name)
    except ValueError as err:
        raise UsageError(f"--name: {err}") from None
    if args.pil and args.pil_steps < 1:
        raise UsageError(f"--pil-steps must be a positive integer, got {args.pil_steps}")
    spec = DesignSpec.from_toml(args.spec)
    _check_out(args.out)
    if args.delay and "delay" not in inspect.signature(digital.discretize).parameters:
        raise UsageError("--delay: this version of robustpi.digital.discretize has no delay")
    d = design(spec)
    b_low, b_high = spec.plant.b_low, spec.plant.b_high  # over the box for b = "K/J"
    b_hat = args.b_hat if args.b_hat is not None else spec.plant.b_nominal
    ctrl = d.controller
    rho, lams, form = 1.0, None, "cancel"
    if spec.kind == "second_order":
        rho = float(spec.controller.k_b) if spec.controller is not None else 1.0
        lams, form = [float(ctrl.info.lams[0])], "printed"
    elif spec.kind in ("cascade", "chain"):
        lams, form = ctrl.info.lams, ctrl.info.form
        x0 = np.array([v for s, v in zip(d.loop.state_labels, d.initial_state, strict=True)
                       if s.startswith("plant_")])
        rho = float(ctrl.params["ctrl.rho0"] + ctrl.params["ctrl.rho1"] * np.linalg.norm(x0))
    # the design's bound on |rho/b| (r_bar/b_low, or tighter with shared parameters)
    common: dict[str, Any] = dict(rho=rho, b_hat=b_hat, lams=lams, form=form,
                                  lumped=spec.lumped_rbar, delay=args.delay, band=spec.ybar)
    overview = tuning.sampling_check(d.gains, args.Ts, (b_low, b_high), **common)
    if args.method is not None:
        method, estimate = args.method, args.estimate_disturbance
    elif args.estimate_disturbance:
        method, estimate = "implicit", True
    else:
        method, estimate = _SAMPLED_FORMS.get(overview["recommended method"],
                                              ("implicit", False))
    check = tuning.sampling_check(d.gains, args.Ts, (b_low, b_high), method=method,
                                  estimate_disturbance=estimate, **common)
    conditions = d.check()
    name = "implicit + estimate" if estimate else method
    # with a delay the implicit law is the delay-compensated one (discretize's default, and
    # the law sampling_check models by default); the explicit law is run with the delay
    extra = {"delay": args.delay} if args.delay else {}
    dctrl = digital.discretize(ctrl, args.Ts, method, b_hat=b_hat,
                               estimate_disturbance=estimate, **extra)
    bound = check[f"sampled |s| bound ({name})"]
    simulated = None
    if check.checks[0].ok and not np.isfinite(bound):
        # no bound derived (A3 of robustpi.tuning.sampling): the sampled loop is verified by
        # simulation over the box instead, and its band check replaces the bound's
        simulated, plants = _simulated_band(d, dctrl)
        check = tuning.Report(
            check.title, [c for c in check.checks if not c.name.endswith("bound <= band")]
            + [simulated], check.values,
            [*check.notes, f"the band is verified by simulating the sampled loop ({plants})"])
    print(conditions)
    print()
    print(check)
    print("Ts_max: " + ", ".join(f"{m} {overview[f'Ts_max ({m}) [s]']:.4g} s"
                                 for m in tuning.SAMPLED_METHODS)
          + f"; recommended at Ts = {args.Ts:g} s: {overview['recommended method']}")
    failed = [c for r in (conditions, check) for c in r.checks if not c.ok]
    variable = PLANT_KINDS[spec.kind].variable
    print(f"\n{method} controller at Ts = {args.Ts:g} s (b_hat = {b_hat:g}, rho = {rho:.4g}"
          + (", with the disturbance estimate" if estimate else "")
          + (f", delay {args.delay:g} sample(s)"
             + (" compensated" if dctrl.discretization.compensated else "")
             if args.delay else "") + ")")
    measured = (f"simulated max |s| of the sampled loop (s = {variable}): {simulated.lhs:.4g} "
                f"(no bound derived)" if simulated
                else f"bound on |s| of the sampled loop (s = {variable}): {bound:.4g}")
    print(f"{measured}, continuous (16): {check['(16) bound on |s|, continuous']:.4g}, "
          f"required: {spec.ybar:g}")
    limits = dctrl.info.u_limits
    if limits is not None:
        print(f"actuator limits ({limits[0]:g}, {limits[1]:g}) with anti-windup "
              "(the spec's [controller] u_max or u_limits)")
    if failed and not args.force:
        print(_verdict("robustpi export-c", failed, "C", False), file=sys.stderr)
        return EXIT_FAILED
    header, source = codegen.export_c(dctrl, args.out, name=args.name, real=args.real,
                                      overwrite=args.force)
    print(f"C: {header}\n   {source}")
    pil_ok = True
    if args.pil:
        from . import pil

        pil_ok = pil.run(args, d, dctrl)
    if failed:
        print(_verdict("robustpi export-c", failed, "C", True), file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK if pil_ok else EXIT_FAILED


class UsageError(ValueError):
    """The command line is wrong (exit code 2)."""


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split()) or type(err).__name__
    return text if len(text) <= 600 else text[:597] + "..."


def _run(args: argparse.Namespace) -> int:
    """Run a command; every failure becomes one line on stderr and an exit code.

    2: the spec or the command line is wrong (SpecError, UsageError); 1: the
    design or its simulation failed (DesignError, a numerical error, running
    out of memory, an OSError while writing). ``--debug`` prints the traceback
    first; the exit code is the same with or without it.
    """
    import contextlib
    import warnings

    from ..design import DesignError, SpecError
    from ..ensemble import _numba

    prog = f"robustpi {args.command}"
    # --quiet: no progress lines, the numba compile notice of a cold cache among them
    hushed = _numba.quiet() if getattr(args, "quiet", False) else contextlib.nullcontext()
    try:
        with raising_signals(), warnings.catch_warnings(), hushed:
            if not getattr(args, "debug", False):
                # overflow and invalid-value warnings of a failing simulation: its error
                # message says what happened, in one line
                warnings.simplefilter("ignore", RuntimeWarning)
            return args.func(args)
    except KeyboardInterrupt as err:  # Ctrl-C or SIGTERM (robustpi._signals), cleaned up
        args.signalled = True
        print(f"{prog}: interrupted ({signal_name(err)})", file=sys.stderr)
        return exit_code(err)
    except Exception as err:  # noqa: BLE001 - the command line shows no traceback, ever
        debug = getattr(args, "debug", False)
        if debug:  # the traceback, then the same line and exit code as without --debug
            traceback.print_exc(file=sys.stderr)
        hint = "" if debug else " (run with --debug for the traceback)"
        if isinstance(err, SpecError):
            # a file's own error names the file; a key's names the key, in the file
            where = (f" in {args.spec}" if getattr(args, "spec", None)
                     and err.key != "<file>" else "")
            print(f"{prog}: error{where}: {_one_line(err)}", file=sys.stderr)
            return EXIT_USAGE
        if isinstance(err, UsageError):
            print(f"{prog}: error: {_one_line(err)}", file=sys.stderr)
            return EXIT_USAGE
        if isinstance(err, DesignError):
            print(f"{prog}: {_one_line(err)}", file=sys.stderr)
            return EXIT_FAILED
        if isinstance(err, MemoryError):
            print(f"{prog}: out of memory{hint}", file=sys.stderr)
            return EXIT_FAILED
        if isinstance(err, OSError):
            print(f"{prog}: cannot write the output: {_one_line(err)}{hint}", file=sys.stderr)
            return EXIT_FAILED
        print(f"{prog}: failed: {type(err).__name__}: {_one_line(err)}{hint}", file=sys.stderr)
        return EXIT_FAILED


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``robustpi`` command."""
    from ..codegen import MAX_NAME_LENGTH

    parser = argparse.ArgumentParser(
        prog="robustpi",
        description="Nonlinear robust PI controller toolbox (Aguilar-Ibanez et al., "
        "Int. J. Control 87(5), 2014): reproduce the paper, design gains, export C.",
        epilog="Exit codes: 0 all pass, 1 a check fails or the design/simulation failed "
        "(design and export-c then write design.toml / the C only with --force), 2 usage "
        "error or invalid spec (before any work is done), 130/143 stopped by SIGINT/SIGTERM. "
        "Failures are one line; --debug also shows the traceback (the exit code is the same).",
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
        "and the Lyapunov tuning (35); chain, the chain of integrators of order n = 2..20 "
        "with the controller chain_pi, designed by robustpi.tuning.design_chain. Also "
        "writes DIR/design.toml, the saved design (robustpi.design.load reads it). See "
        "examples/specs/ and robustpi.design.spec for the format. Exit 0 when every check "
        "passes; 1 when a check fails (the first failing line on stderr; the report is "
        "written, design.toml only with --force); 2 for a usage error or an invalid spec.",
    )
    des.add_argument("spec", type=Path, metavar="SPEC.toml", help="the design spec")
    des.add_argument("--out", default="out", type=Path, metavar="DIR",
                     help="output folder (default: out)")
    des.add_argument("-q", "--quiet", action="store_true", help="no progress display")
    des.add_argument("--time-limit", type=_seconds, default=None, metavar="SECONDS",
                     help="wall-clock time limit of the design and its verification together "
                     "(default: the spec's verify.time_limit, none unless it says)")
    des.add_argument("--cpu-limit", type=_seconds, default=None, metavar="SECONDS",
                     help="budget of work, in CPU seconds of this process, of the design and "
                     "its verification (default: the spec's verify.cpu_limit, 120 s unless "
                     "it says); a loaded machine does not use it up")
    des.add_argument("--force", action="store_true",
                     help="write design.toml even when a check fails (the exit code is "
                     "still 1)")
    des.set_defaults(func=_cmd_design)

    exp = sub.add_parser(
        "export-c", help="design from a spec, discretise at Ts and write the controller as C",
        description="Design the gains for SPEC.toml (as robustpi design does), check the "
        "sampled loop at --Ts exactly (spectral radius of the linearised zero-order-hold loop "
        "with the computation delay, worst over the plant's input-gain range, and the bound "
        "on |s| of the sampled loop against the spec's requirements.ybar: "
        "robustpi.tuning.sampling_check), discretise (the first of explicit, implicit, "
        "implicit with the disturbance estimate that is stable and meets the band, unless "
        "--method says) and write NAME.h and NAME.c (C99, math.h only, no heap): "
        "robustpi.codegen.export_c. Exit 0 when every printed check passes; 1 when one "
        "fails (the design conditions, stability at Ts, the band), with the failing line on "
        "stderr, and then the C is written only with --force (still exit 1); 2 for a usage "
        "error or an invalid spec.",
    )
    exp.add_argument("spec", type=Path, metavar="SPEC.toml", help="the design spec")
    exp.add_argument("--Ts", type=_seconds, required=True, metavar="SECONDS",
                     help="sample period")
    exp.add_argument("--out", default="out", type=Path, metavar="DIR",
                     help="output folder (default: out)")
    exp.add_argument("--method", choices=("explicit", "implicit"), default=None,
                     help="discretisation (default: the first form whose check passes)")
    exp.add_argument("--b-hat", dest="b_hat", type=_gain, default=None, metavar="B",
                     help="nominal input gain of the implicit prediction, a positive number "
                     "(default: the spec's nominal b, or 1)")
    exp.add_argument("--delay", type=_samples, default=0.0, metavar="SAMPLES",
                     help="computation delay in samples: u computed from the samples at t_k "
                     "is applied at t_k + delay*Ts (default: 0)")
    exp.add_argument("--force", action="store_true",
                     help="write the C even when a check fails (the exit code is still 1), "
                     "replacing existing NAME.h and NAME.c (refused otherwise)")
    exp.add_argument("--estimate-disturbance", action="store_true",
                     help="implicit form with the one-step disturbance estimate")
    exp.add_argument("--real", choices=("double", "float"), default="double",
                     help="C floating type (default: double)")
    exp.add_argument("--name", default="robustpi_ctrl", type=_c_name,
                     help="C identifier prefix and file name (a C identifier starting with a "
                     f"letter, at most {MAX_NAME_LENGTH} characters, not a C keyword or a "
                     "standard header's name; checked before any work)")
    from . import pil

    pil.add_arguments(exp)
    exp.set_defaults(func=_cmd_export_c)
    warm = sub.add_parser(
        "warmup", help="compile the numba kernels once (after installing)",
        description="Compile every numba kernel of the package (the per-sample BDF of "
        "ensembles, and every other module of robustpi.ensemble with kernels) into numba's "
        "on-disk cache, one progress line per module with its time, so that the first "
        "simulation does not wait for the compile. Later processes load the kernels from the "
        "cache (NUMBA_CACHE_DIR if set). Nothing to do without numba or with "
        "ROBUSTPI_COMPILED=0. Exit 0.",
    )
    warm.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    warm.set_defaults(func=_cmd_warmup)
    for p in (rep, des, exp, warm):
        p.add_argument("--debug", action="store_true",
                       help="show the traceback of a failure (default: one line)")
    return parser


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0 < value <= 86400:
        raise argparse.ArgumentTypeError(f"must be in (0, 86400] seconds, got {text}")
    return value


def _gain(text: str) -> float:
    """A positive finite number (an input gain: no unit, no upper limit)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text}")
    return value


def _samples(text: str) -> float:
    """A computation delay in samples: a finite number in [0, 20]."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0 <= value <= 20:
        raise argparse.ArgumentTypeError(f"must be in [0, 20] samples, got {text}")
    return value


def _c_name(text: str) -> str:
    """--name, checked before any work, by export_c's own rule (robustpi.codegen.check_name)."""
    from ..codegen import check_name

    try:
        return check_name(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err).replace("parameter 'name' ", "", 1)) from None


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``robustpi`` console script; returns the exit code."""
    import matplotlib

    matplotlib.use("Agg")  # the command writes files; it never opens a window
    args = build_parser().parse_args(argv)
    code = _run(args)
    if argv is None and getattr(args, "signalled", False):
        # the command (not a call from Python) was stopped by a signal and has cleaned up
        # (workers killed, no half file): exit now, not after the interpreter's teardown of
        # every imported module, which takes seconds on a loaded machine
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
