"""A design as an object: :func:`design` makes it, :func:`load` reads it back.

A :class:`Design` holds the spec, the gains (and for the cascade and the chain the sliding
surface), builds the closed loop on demand, and runs the workflow's steps:
:meth:`~Design.check` (the conditions (14), and (35) for the cascade and the chain),
:meth:`~Design.verify` (the ensemble verification) and
:meth:`~Design.report` (the figure and the Markdown/HTML report). It renders
as HTML in Jupyter, pickles (the loop is rebuilt on demand), and saves to
TOML with :meth:`~Design.save`.

**The saved file** records the package version, the spec, the gains (exact
floats), the lams and rho_l of the cascade or the chain, and the results of the checks (and of
the last verification, if one ran). :func:`load` uses the saved gains as
they are (it does not design again) and recomputes the conditions: when a
check that passed no longer passes, or the saved design already failed,
it warns with :class:`~robustpi.design.DesignCheckWarning` (``strict=True``
raises :class:`~robustpi.design.DesignError` instead). A warning, not an
error, by default: the file stays loadable so that one can inspect what
changed; code that must not run a failing design passes ``strict=True`` or
tests ``design.check().ok``.
"""

from __future__ import annotations

import html
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import tuning
from .._files import write_text
from .._version import __version__
from ..gains import RobustPIGains
from ..records import PaperComparison, Section, write_report
from ..tuning import Report
from ..uncertainty import UncertainReal
from .budget import Deadline, _Expired
from .errors import DesignCheckWarning, DesignError, SpecError
from .expressions import Expression
from .figure import verification_figure
from .loop import Loop, Surface, build_loop, cascade_surface, chain_surface
from .numbers import Table, number
from .spec import DesignSpec
from .tomlio import dumps, read_toml
from .verification import DesignVerification, _check_dict, run_verification

__all__ = ["FORMAT", "Design", "DesignReport", "design", "load"]

FORMAT = 2
"""Version of the saved-design format (2: a chain's ``surface.rho_l.rbar`` bounds |rho|,
the lumped bound is rbar/b_low; format 1 stored the lumped bound there)."""


def _version() -> str:
    return __version__


@dataclass
class DesignReport:
    """What :meth:`Design.report` wrote: the checks, the verification and the files.

    A plain record made by :meth:`Design.report`; its fields are stored as
    given (not validated). ``gains``, ``runs`` and ``ok`` are read from them.

    Parameters
    ----------
    design : Design
        The design that was reported.
    conditions : robustpi.tuning.Report
        The conditions (14) (and (35) for the cascade), as :meth:`Design.check`.
    verification : DesignVerification
        The verification by simulation the report shows.
    figures : list of Path, default []
        The figure files written (``<stem>.png``).
    markdown : Path, optional
        The Markdown report ``<stem>.md``.
    html : Path, optional
        The HTML report ``<stem>.html``.
    saved : Path, optional
        The saved design (``design.toml``), if written.

    Raises
    ------
    TypeError
        When ``design``, ``conditions`` or ``verification`` is missing (the
        dataclass constructor; the values themselves are not checked).

    Examples
    --------
    >>> import tempfile, robustpi.design as rd
    >>> d = rd.design({"plant": {"kind": "first_order", "rho": "0.5*sin(t)"},
    ...                "requirements": {"rbar": 0.5, "ybar": 0.01},
    ...                "verify": {"t_final": 4.0, "n_points": 201}})
    >>> r = d.report(tempfile.mkdtemp(), progress=False)
    >>> r.ok, r.markdown.name, r.html.name, r.saved.name, [f.name for f in r.figures]
    (True, 'design.md', 'design.html', 'design.toml', ['design.png'])
    """

    design: Design
    conditions: Report
    verification: DesignVerification
    figures: list[Path] = field(default_factory=list)
    markdown: Path | None = None
    html: Path | None = None
    saved: Path | None = None

    @property
    def gains(self) -> RobustPIGains:
        """The design's gains."""
        return self.design.gains

    @property
    def runs(self) -> list[dict[str, Any]]:
        """The simulated runs of the verification."""
        return self.verification.runs

    @property
    def ok(self) -> bool:
        """True when the conditions hold and every simulated plant meets the target."""
        return self.conditions.ok and self.verification.ok


class Design:
    """A robust PI design: spec, gains, loop, checks, verification, report.

    Build it with :func:`design` (or :func:`load`); the constructor takes the
    parts as they are, without designing.

    Parameters
    ----------
    spec : DesignSpec
        The specification.
    gains : RobustPIGains
        The gains.
    surface : Surface, optional
        The sliding surface of the cascade or the chain (lams, rho_l); made from the spec
        when left out.
    provenance : dict, optional
        Where a loaded design came from (``version``, ``path``); default
        the running robustpi version.

    Raises
    ------
    ValueError
        When ``spec`` is not a :class:`DesignSpec` or ``gains`` is not a
        :class:`~robustpi.RobustPIGains` (the parameter named).

    Examples
    --------
    >>> import robustpi.design as rd
    >>> d = rd.design({"plant": {"kind": "first_order", "rho": "0.5*sin(t)"},
    ...                "requirements": {"rbar": 0.5, "ybar": 0.01}})
    >>> d.check().ok, round(d.gains.kp, 6)
    (True, 1.0)
    """

    def __init__(self, spec: DesignSpec, gains: RobustPIGains, surface: Surface | None = None,
                 *, provenance: dict[str, Any] | None = None) -> None:
        if not isinstance(spec, DesignSpec):
            raise ValueError(f"parameter 'spec' must be a DesignSpec, got {spec!r}"[:200])
        if not isinstance(gains, RobustPIGains):
            raise ValueError(f"parameter 'gains' must be RobustPIGains, got {gains!r}"[:200])
        self.spec = spec
        self.gains = gains
        if surface is None and spec.kind == "cascade":
            surface = cascade_surface(spec)
        elif surface is None and spec.kind == "chain":
            surface = chain_surface(spec, gains)
        self.surface = surface
        self.provenance = dict(provenance or {"version": _version()})
        self.verification: DesignVerification | None = None
        self._deadline = Deadline()
        self._loop: Loop | None = None
        self._conditions: Report | None = None

    # -- the loop ---------------------------------------------------------------------

    def _built(self) -> Loop:
        if self._loop is None:
            self._loop = build_loop(self.spec, self.gains, self.surface, self._deadline)
        return self._loop

    @property
    def loop(self):
        """The closed loop, a ``control.InterconnectedSystem`` (built on first use)."""
        return self._built().system

    @property
    def plant(self):
        """The plant block (``control.NonlinearIOSystem``, params ``plant.<name>``)."""
        return self._built().plant

    @property
    def controller(self):
        """The controller block (``control.NonlinearIOSystem``, params ``ctrl.<name>``)."""
        return self._built().controller

    @property
    def initial_state(self) -> list[float]:
        """The loop's initial state: the spec's plant state, 0 for the controller."""
        return [self.spec.plant.initial[s[len("plant_"):]] if s.startswith("plant_") else 0.0
                for s in self.loop.state_labels]

    # -- the steps --------------------------------------------------------------------

    def check(self) -> Report:
        """The conditions (14) at the spec's r_bar (with (35) for the cascade).

        Returns
        -------
        Report
            Renders as text and as HTML; ``.ok`` when every inequality holds.

        Examples
        --------
        >>> import robustpi.design as rd
        >>> d = rd.design({"plant": {"kind": "first_order", "rho": "0.5*sin(t)"},
        ...                "requirements": {"rbar": 0.5, "ybar": 0.01}})
        >>> [c.ok for c in d.check().checks]
        [True, True]
        """
        if self._conditions is None:
            spec = self.spec
            delta = spec.design.options().get("delta", tuning.DEFAULT_DELTA)
            rep = tuning.check_conditions(self.gains, delta=delta, **spec.bound_args())
            if self.surface is not None:
                lyap = self.surface.lyapunov
                rep = Report(rep.title + "; Lyapunov inequality (35)",
                             [*rep.checks, *lyap.checks],
                             rep.values | {"lams": repr(self.surface.lams),
                                           "rho_l": repr(self.surface.rho_l)},
                             [*rep.notes, *lyap.notes])
            if spec.u_limits is not None:
                rep = _with_limit(rep, self.gains, spec, self.surface)
            self._conditions = rep
        return self._conditions

    def verify(self, nsamples: int | None = None, *, rng: Any = None,
               progress: bool | None = None, time_limit: float | None = None,
               ) -> DesignVerification:
        """Simulate the nominal plant, every corner and ``nsamples`` random plants; check them.

        Parameters
        ----------
        nsamples : int, optional
            Random plants besides the corners; default ``spec.verify.samples``.
        rng : int or numpy.random.Generator, optional
            Their randomness (a seed or a generator); default the seed
            ``spec.verify.seed``.
        progress : bool, optional
            tqdm progress bar (default: none; the plants run in one stack).
        time_limit : float, optional
            A wall-clock time limit of the simulation in seconds (named ``time_limit=`` in a
            timeout's message), on top of the work budget ``spec.verify.cpu_limit``
            (CPU seconds of the process) and the spec's ``verify.time_limit`` if it
            sets one; when budgets are armed on this design (``robustpi design``'s
            over design and verification), those.

        Returns
        -------
        DesignVerification
            A :class:`~robustpi.records.Report` with the runs behind it; also
            kept as ``design.verification``.

        Raises
        ------
        SpecError
            A ValueError, for a bad ``nsamples``, ``rng`` or ``time_limit`` or when the
            traces would not fit in memory.
        DesignError
            When the simulation fails or exceeds the time limit
            (:class:`~robustpi.design.DesignTimeout`).

        Examples
        --------
        >>> import robustpi.design as rd
        >>> d = rd.design({"plant": {"kind": "first_order", "rho": "0.5*sin(t)"},
        ...                "requirements": {"rbar": 0.5, "ybar": 0.01},
        ...                "verify": {"t_final": 4.0, "n_points": 201}})
        >>> d.verify(progress=False).ok
        True
        """
        ver = self.spec.verify
        nsamples = ver.samples if nsamples is None else number(
            "nsamples", nsamples, integer=True, nonnegative=True, limit=1e7)
        if rng is None:
            rng = ver.seed
        elif not isinstance(rng, np.random.Generator):
            rng = number("rng", rng, integer=True, nonnegative=True, limit=2**63 - 1)
        if time_limit is not None:
            time_limit = number("time_limit", time_limit, positive=True, limit=86400)
        self.verification = run_verification(
            self.spec, self.gains, self._built(), self.surface, self._deadline,
            nsamples=nsamples, rng=rng, progress=progress, time_limit=time_limit,
        )
        return self.verification

    @property
    def ok(self) -> bool:
        """True when the conditions hold and the last verification (if any) passed."""
        return self.check().ok and (self.verification is None or self.verification.ok)

    def report(self, out_dir: str | os.PathLike[str], *, verification: DesignVerification | None
               = None, progress: bool | None = None, save: bool = True) -> DesignReport:
        """Write the figure, ``<stem>.md``, ``<stem>.html`` (and ``design.toml``) into ``out_dir``.

        Parameters
        ----------
        out_dir : path
            Output folder (created).
        verification : DesignVerification, optional
            Default: the last :meth:`verify`, or a new one with the spec's samples.
        progress : bool, optional
            Progress bar of a new verification.
        save : bool, default True
            Also write the saved design as ``out_dir/design.toml``.

        Returns
        -------
        DesignReport

        Raises
        ------
        OSError
            When ``out_dir`` cannot be created or written.
        DesignError, SpecError
            As :meth:`verify`.
        """
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        if verification is None:
            verification = self.verification or self.verify(progress=progress)
        conditions = self.check()
        stem = self.spec.stem
        fig = verification_figure(self.spec, verification.runs, verification.labels,
                                  verification.bands, out / f"{stem}.png")
        comparisons = [
            _comparison(c) for r in (conditions, verification) for c in r.checks
        ]
        section = Section(
            title=self.spec.title,
            paper=describe(self.spec),
            figures=[fig],
            comparisons=comparisons,
            details=f"{self.gains!r}\n\n{conditions}\n\n{verification}",
            details_html=self.gains._repr_html_() + conditions._repr_html_()
            + verification._repr_html_(),
        )
        md, page = write_report(f"robustpi design: {self.spec.title}", [section], out, stem,
                                source="the spec")
        saved = self.save(out / "design.toml") if save else None
        return DesignReport(self, conditions, verification, [fig], md, page, saved)

    # -- saving -----------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The design as plain data: version, spec, gains, surface, check results.

        Examples
        --------
        >>> import robustpi.design as rd
        >>> d = rd.design({"plant": {"kind": "first_order", "rho": "0.5*sin(t)"},
        ...                "requirements": {"rbar": 0.5, "ybar": 0.01}})
        >>> sorted(d.to_dict())
        ['checks', 'gains', 'robustpi', 'spec']
        >>> rd.Design.from_dict(d.to_dict()).gains == d.gains
        True
        """
        out: dict[str, Any] = {
            "robustpi": {"version": _version(), "format": FORMAT},
            "gains": self.gains.to_dict(),
        }
        if self.surface is not None:
            out["surface"] = self.surface.to_dict()
        cond = self.check()
        out["checks"] = {"ok": cond.ok, "conditions": [_check_dict(c) for c in cond.checks]}
        if self.verification is not None:
            out["checks"]["verification"] = self.verification.summary()
        out["spec"] = self.spec.to_dict()
        return out

    @classmethod
    def from_dict(cls, data: Any, *, strict: bool = False, path: str | None = None) -> Design:
        """The inverse of :meth:`to_dict`; re-checks the conditions (see :func:`load`).

        Parameters
        ----------
        data : mapping
            The design as :meth:`to_dict` gives it: tables ``robustpi``
            (``version``, ``format``), ``spec``, ``gains``, ``surface`` (the
            cascade and the chain) and ``checks`` (the results when it was saved).
        strict : bool, default False
            Raise :class:`~robustpi.design.DesignError` instead of warning
            (:class:`~robustpi.design.DesignCheckWarning`) when a condition
            that passed when saved fails now, or the saved design had failed.
        path : str, optional
            Where the data was read from, for the messages and ``provenance``.

        Returns
        -------
        Design
            The design with the saved gains, as they are.

        Raises
        ------
        SpecError
            For a malformed saved design (the key named).
        DesignError
            With ``strict=True``, when the checks no longer pass.

        Examples
        --------
        >>> import robustpi.design as rd
        >>> d = rd.design({"plant": {"kind": "first_order", "rho": "0.5*sin(t)"},
        ...                "requirements": {"rbar": 0.5, "ybar": 0.01}})
        >>> rd.Design.from_dict(d.to_dict(), path="d.toml").provenance["path"]
        'd.toml'
        """
        t = Table(data, "")
        meta = Table(t.raw("robustpi"), "robustpi")
        version = meta.string("version")
        fmt = meta.number("format", FORMAT, integer=True)
        meta.finish()
        if fmt > FORMAT:
            raise SpecError("robustpi.format", f"saved with format {fmt}, newer than this "
                            f"robustpi ({_version()}, format {FORMAT}) reads")
        for name in ("spec", "gains"):  # tables, so that a wrong shape names its key
            Table(t.raw(name), name)
        spec = DesignSpec.from_dict(t.raw("spec"))  # its errors name the spec's own keys
        try:
            gains = RobustPIGains.from_dict(t.raw("gains"))
        except ValueError as err:
            raise SpecError("gains", str(err)) from None
        surface_data = t.raw("surface", None)
        if fmt < 2 and isinstance(surface_data, dict) and isinstance(
                surface_data.get("rho_l"), dict) and "b_low" in surface_data["rho_l"]:
            rho_l = dict(surface_data["rho_l"])  # format 1: rbar was the lumped bound
            try:
                rho_l["rbar"] = float(rho_l["rbar"]) * float(rho_l["b_low"])
            except (KeyError, TypeError, ValueError):
                pass  # the surface reader names the malformed key
            surface_data = dict(surface_data) | {"rho_l": rho_l}
        surface = None
        if spec.kind in ("cascade", "chain"):
            if surface_data is None:
                raise SpecError("surface", f"is required for a {spec.kind} design")
            try:
                surface = (cascade_surface(spec, surface_data) if spec.kind == "cascade" else
                           chain_surface(spec, gains, surface_data))
            except (DesignError, SpecError):
                raise
            except (KeyError, TypeError, ValueError) as err:
                raise SpecError("surface", f"malformed: {err}") from None
        saved = _saved_checks(t.raw("checks", {}))
        t.finish()
        result = cls(spec, gains, surface, provenance={"version": version, "path": path})
        result._compare(saved, strict)
        return result

    def _compare(self, saved: _SavedChecks, strict: bool) -> None:
        now = self.check()
        was = saved.conditions
        problems = []
        for c in now.checks:
            if c.name in was and was[c.name] and not c.ok:
                problems.append(f"{c.name} passed when saved and fails now "
                                f"(margin {c.margin:+.4g})")
            elif not c.ok:
                problems.append(f"{c.name} fails (margin {c.margin:+.4g})")
        if saved.verification_ok is False:
            problems.append("the verification by simulation failed when the design was saved")
        if problems:
            version = self.provenance.get("version")
            where = self.provenance.get("path") or "the saved design"
            msg = (f"{where} (saved by robustpi {version}, loaded by {_version()}): "
                   + "; ".join(problems))
            if strict:
                raise DesignError(msg)
            warnings.warn(msg, DesignCheckWarning, stacklevel=4)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the design as TOML (:func:`load` reads it back).

        Parameters
        ----------
        path : str or os.PathLike
            The file to write (UTF-8; replaced atomically if it exists, a symlink there
            replaced, not followed). Its folder must exist.

        Returns
        -------
        Path
            ``path``.

        Raises
        ------
        OSError
            When the file cannot be written.

        Examples
        --------
        >>> import pathlib, tempfile, robustpi.design as rd
        >>> d = rd.design({"plant": {"kind": "first_order", "rho": "0.5*sin(t)"},
        ...                "requirements": {"rbar": 0.5, "ybar": 0.01}})
        >>> path = d.save(pathlib.Path(tempfile.mkdtemp()) / "design.toml")
        >>> rd.load(path).gains == d.gains
        True
        """
        path = Path(path)
        header = (f"A robust PI design saved by robustpi {_version()}: "
                  "robustpi.design.load(path) reads it.\n"
                  "Aguilar-Ibanez et al., Int. J. Control 87(5), 2014.")
        write_text(path, dumps(self.to_dict(), header=header))  # atomically
        return path

    # -- pickling and display ---------------------------------------------------------

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_loop"] = None  # closures: rebuilt on demand
        state["_deadline"] = Deadline()
        return state

    def __repr__(self) -> str:
        b_low = self.spec.plant.b_low
        ratio = ("" if b_low == 1.0 else
                 f", k = kd/(b_low*kp) = {tuning.effective_k(self.gains, b_low):.4g}")
        return (f"Design({self.spec.title!r}, kind={self.spec.kind!r}, {self.gains!r}{ratio}, "
                f"conditions {'PASS' if self.check().ok else 'FAIL'}"
                + ("" if self.verification is None else
                   f", verification {'PASS' if self.verification.ok else 'FAIL'}") + ")")

    def _repr_html_(self) -> str:
        esc = html.escape
        parts = [f"<h4>Design: {esc(self.spec.title)}</h4>",
                 f"<p>{esc(describe(self.spec))}</p>",
                 self.gains._repr_html_(), self.check()._repr_html_()]
        if self.verification is not None:
            parts.append(self.verification._repr_html_())
        else:
            parts.append("<p><i>Not verified yet: call <code>.verify()</code>.</i></p>")
        return "".join(parts)


def _with_limit(rep: Report, g: RobustPIGains, spec: DesignSpec,
                surface: Surface | None) -> Report:
    """``rep`` with the actuator check |u| <= rho*(kp*M1 + M2) <= the limit.

    The bound of the law (13)/(23)/(32): |S_M1| <= M1 and |S_M2| <= M2, with the
    path gain rho = 1 for (13), and rho_l at the origin (k_b, rho0) for (23) and the
    chain, whose rho_l grows with the state (the verification's runs clip where it
    is exceeded).
    """
    lo, hi = spec.u_limits
    U = min(-lo, hi) if lo < 0 < hi else 0.0
    if spec.kind == "first_order":
        rho, where = 1.0, "kp*M1 + M2"
    elif spec.kind == "second_order":
        rho, where = spec.controller.k_b, "k_b*(kp*M1 + M2), rho_l at the origin"
    else:
        rho, where = float(surface.rho_l.rho0), "rho0*(kp*M1 + M2), rho_l at the origin"
    bound = rho * (g.kp * g.M1 + g.M2)
    check = tuning.Check(f"actuator limit: |u| <= {where} <= u_max", bound, U, "<=")
    notes = [f"actuator limits u_limits = ({lo:g}, {hi:g}): u is clipped and z has the "
             "anti-windup of robustpi.laws.conditional_integration"]
    if spec.reference is not None:
        notes.append("the bound leaves out the reference feedforward")
    return Report(rep.title + "; actuator limit", [*rep.checks, check],
                  rep.values | {"|u| bound": bound}, [*rep.notes, *notes])


def _comparison(c: Any) -> Any:
    return PaperComparison(c.name, f"{c.relation} {c.rhs:.6g}", c.lhs, c.ok,
                           f"margin {c.margin:+.4g}")


def describe(spec: DesignSpec) -> str:
    """One paragraph: the plant, the parameters, the reference, the requirements."""
    ex = spec.plant.expressions
    req = spec.requirements
    if spec.kind == "chain":
        n = spec.plant.n
        b_text = "b = 1" if spec.plant.b is None else _gain_text(spec)
        terms = "; ".join(f"{k.replace('.', '_')} = {e.text}" for k, e in ex.items()) or (
            "no perturbation terms")
        kap, dis = req.levels("kappa", n), req.levels("d_bar", n)
        bounds = ", ".join([f"|f_{i + 1}| <= {v:g}*||x||" for i, v in enumerate(kap) if v]
                           + [f"|d_{i + 1}| <= {v:g}" for i, v in enumerate(dis) if v])
        lams = ("lams given" if spec.controller is not None and spec.controller.lams
                is not None else "lams of largest (35') margin (design_lambdas)")
        form = spec.controller.form if spec.controller is not None else "cancel"
        parts = [f"Chain of order {n}: dx_i = x_(i+1) + f_i(x) + d_i(t) (i < {n}), "
                 f"dx_{n} = b*u + f_{n}(x) + d_{n}(t), {b_text}, with {terms}"
                 + (f"; {bounds}." if bounds else ".")
                 + f" Controller chain_pi on sigma = x_{n} + lam.(x1..x_{n - 1}) "
                 + ("with K_lam x cancelled" if form == "cancel" else "as (32) is printed")
                 + f", {lams}, rho_l of (31) (robustpi.tuning.design_chain)."]
        what, pert = "sigma", "|p| of (31)"
    elif spec.kind == "cascade":
        parts = [f"Cascade (30): dx1 = x2, dx2 = x3 + f(x) + d1, dx3 = x4, dx4 = u + d2 with "
                 f"f = {ex['f'].text}, d1 = {ex['d1'].text}, d2 = {ex['d2'].text}; "
                 f"|f| <= {req.kappa:g}*||x||, |d1| <= {req.d1_bar:g}, |d2| <= {req.d2_bar:g}. "
                 "Controller (32) with K_lam x cancelled, lams of largest (35) margin."]
        what, pert = "sigma", "|p| of (31)"
    elif spec.kind == "second_order":
        c = spec.controller
        b_text = _gain_text(spec)
        parts = [f"Plant (21): dx1/dt = x2, dx2/dt = rho(x, t) + b*u, rho = {ex['rho'].text}, "
                 f"{b_text}. Controller (23) on sigma = {c.lam:g}*e1 + e2 with rho_l = "
                 f"{c.k_b:g} + {c.lam:g}*|e2| + {c.k_a:g}*||x||."]
        what, pert = "sigma", "|p| of (25)"
    else:
        if spec.plant.b is None:
            parts = [f"Plant (1): dy/dt = u + rho(y, t), rho = {ex['rho'].text}."]
        else:
            parts = [f"Plant (1) with an input gain: dy/dt = b*u + rho(y, t), rho = "
                     f"{ex['rho'].text}, {_gain_text(spec)}."]
        what, pert = "e = y - r", "|rho|"
    if spec.plant.params:
        parts.append("Parameters: " + "; ".join(
            f"{k} = {v.nominal():g} in [{v.low:g}, {v.high:g}]" if isinstance(v, UncertainReal)
            else f"{k} = {v:g}" for k, v in spec.plant.params.items()
        ) + ".")
    if spec.reference is not None:
        r = spec.reference
        o = r.options
        if r.kind == "sinusoid":
            text = (f"r(t) = {o['offset']:g} + {o['amplitude']:g}*sin({o['omega']:g}*t + "
                    f"{o['phase']:g})")
        elif r.kind == "step":
            text = (f"a smoothed step from {o['offset']:g} by {o['amplitude']:g} over "
                    f"[{o['t0']:g}, {o['t0'] + o['rise']:g}] s")
        elif r.kind == "ramp":
            text = (f"a ramp of slope {o['slope']:g} from t = {o['t0']:g} s (slope rising "
                    f"over {o['rise']:g} s), offset {o['offset']:g}")
        else:
            text = f"r(t) = {o['r'].text}"
        parts.append(f"Reference {text}, derivatives fed forward.")
    req_text = (f" (the expression {spec.requirements.rbar}, bounded over the parameter box)"
                if isinstance(spec.requirements.rbar, str) else "")
    parts.append(f"Requirements: {pert} <= r_bar = {spec.rbar:g}{req_text}, ultimate bound on "
                 f"{what} {spec.ybar:g} after t = {spec.verify.after:g} s.")
    if spec.plant.b is not None or spec.lumped_rbar != spec.rbar:
        name = "sup|rho/b|" if "lumped" in spec.bound_args() else "r_bar/b_low"
        parts.append(f"The conditions use the lumped bound {name} = {spec.lumped_rbar:.6g} on "
                     f"|rho/b| and k = kd/(b_low*kp), b_low = {spec.plant.b_low:g} "
                     f"({spec.bounds_method}).")
    parts.append("Gains: " + ("fixed by the spec." if spec.gains else "designed by "
                 "robustpi.tuning.design_first_order"
                 + (" (with b_low, as design_chain does)." if spec.kind == "chain" else ".")))
    return " ".join(parts)


def _gain_text(spec: DesignSpec) -> str:
    """The input gain as the spec gives it: ``b = K/J in [37.5, 68.75]``, a range or a number."""
    b = spec.plant.b
    if isinstance(b, Expression):
        return (f"b = {b.text} in [{spec.plant.b_low:g}, {spec.plant.b_high:g}] over the "
                f"parameter box (nominal {spec.plant.b_nominal:g})")
    if isinstance(b, UncertainReal):
        return f"b = {b.nominal():g} in [{b.low:g}, {b.high:g}]"
    return f"b = {b:g}"


def _fixed_gains(spec: DesignSpec) -> RobustPIGains | None:
    """The spec's fixed ``[gains]`` table as gains (None when the gains are designed)."""
    if spec.gains is None:
        return None
    gains = RobustPIGains(gamma=spec.design.gamma(), **spec.gains)
    try:
        tuning.ultimate_bound(gains, **spec.bound_args())
    except ValueError as err:
        raise DesignError(f"the [gains] table cannot meet r_bar = {spec.rbar:g}: {err}"
                          ) from None
    return gains


def _gains(spec: DesignSpec) -> RobustPIGains:
    """The gains of the spec: designed, or the fixed ``[gains]`` table."""
    if spec.gains is not None:
        return _fixed_gains(spec)
    args = spec.bound_args()
    try:  # rbar bounds |rho|; the design is made for the lumped bound on |rho/b|
        return tuning.design_first_order(args.pop("rbar"), spec.ybar, **spec.design.options(),
                                         **args)
    except ValueError as err:
        raise DesignError(f"no design for r_bar = {spec.rbar:g} (lumped "
                          f"{spec.lumped_rbar:g}), y_bar = {spec.ybar:g}: {err}") from None


def design(spec: DesignSpec | dict[str, Any] | str | os.PathLike[str], *,
           time_limit: float | None = None) -> Design:
    """Design the gains of a spec: the first step of the workflow.

    The gains come from the spec's ``[design]`` options or its fixed ``[gains]``;
    the cascade and the chain also get their sliding surface and rho_l (Notes).

    Parameters
    ----------
    spec : DesignSpec, mapping or path
        The spec, as an object, a dict (:meth:`DesignSpec.from_dict`) or a
        TOML file (:meth:`DesignSpec.from_toml`).
    time_limit : float, optional
        Wall-clock limit of this design step in seconds (at most 86400),
        checked at every objective evaluation of the sliding-surface search
        (which takes seconds for a chain of order 15 to 20 and milliseconds
        otherwise). Default: none. The verification has its own budget
        (:meth:`Design.verify`, ``verify.cpu_limit``); ``robustpi design``
        runs both under one (``--cpu-limit``, and ``--time-limit`` if given).

    Returns
    -------
    Design

    Raises
    ------
    SpecError
        A ValueError naming the key, for an invalid spec, or naming
        ``time_limit`` for a bad ``time_limit``.
    DesignError
        When no gains satisfy the spec (e.g. (14) cannot hold).
    DesignTimeout
        A DesignError, when the design step exceeds ``time_limit`` (the message
        names ``time_limit=``).

    Notes
    -----
    The first-order design is :func:`robustpi.tuning.design_first_order` with
    the spec's ``[design]`` options (its own defaults for the rest); the
    cascade also gets its sliding surface (:func:`robustpi.tuning.design_lambdas`,
    :func:`robustpi.tuning.cascade_rho`), and the chain its lams, rho_l and
    bounds from :func:`robustpi.tuning.design_chain`.

    Examples
    --------
    >>> import robustpi.design as rd, robustpi as rp
    >>> d = rd.design({"plant": {"kind": "first_order", "rho": "1.5*sin(t)"},
    ...                "requirements": {"rbar": 1.5, "ybar": 0.01}, "design": {"kp": 3.0}},
    ...               time_limit=60)
    >>> d.gains == rp.tuning.design_first_order(1.5, 0.01, kp=3.0)
    True
    """
    seconds = None if time_limit is None else number("time_limit", time_limit, positive=True,
                                                     limit=86400)
    spec = _as_spec(spec)
    deadline = Deadline()
    if seconds is None:
        return _design_within(spec, deadline)
    with deadline.armed(seconds, "time_limit="):
        return _design_within(spec, deadline)


def _as_spec(spec: Any) -> DesignSpec:
    if isinstance(spec, (str, os.PathLike)):
        return DesignSpec.from_toml(spec)
    if not isinstance(spec, DesignSpec):
        return DesignSpec.from_dict(spec)
    return spec


_SEARCH = "the search of the sliding surface (robustpi.tuning.design_lambdas)"


def _design_within(spec: DesignSpec, deadline: Deadline) -> Design:
    """:func:`design` under ``deadline`` (armed by the caller, or not); the design keeps it.

    The deadline is checked at every objective evaluation of the sliding-surface
    search; the returned design's loop and verification use the same deadline,
    so that a caller that arms it around design and :meth:`Design.verify`
    (``robustpi design``) gets one budget over both.

    Raises
    ------
    DesignTimeout
        When the deadline expires during the design step (the message names
        the deadline's source key).
    SpecError, DesignError
        As :func:`design`.
    """
    hint = ("give the slopes as controller.lams in the spec (no search)"
            if spec.kind == "chain" else "")

    def check() -> None:
        deadline.check_step(_SEARCH, hint)

    try:
        if spec.kind == "chain":  # lams, rho_l and gains together: tuning.design_chain
            surface = chain_surface(spec, _fixed_gains(spec), check=check)
            result = Design(spec, surface.chain.gains, surface)
        else:
            surface = cascade_surface(spec, check=check) if spec.kind == "cascade" else None
            result = Design(spec, _gains(spec), surface)
    except _Expired as err:
        raise err.timeout() from None
    result._deadline = deadline
    return result


@dataclass(frozen=True)
class _SavedChecks:
    """The ``[checks]`` table of a saved design, validated: what passed when it was saved."""

    conditions: dict[str, bool]
    verification_ok: bool | None


def _saved_checks(raw: Any) -> _SavedChecks:
    """Read a saved design's ``[checks]`` table; a SpecError names any malformed key.

    The table is what :meth:`Design.to_dict` writes: ``ok``, ``conditions`` (an array of
    tables with ``name``, ``lhs``, ``rhs``, ``relation`` and ``ok``) and, after a
    verification, ``verification`` (a table with ``ok``, ``title``, ``checks`` and
    ``values``). A hand-edited or corrupted file gets a SpecError naming the key, never an
    AttributeError or a TypeError.
    """
    def boolean(key: str, value: Any) -> bool:
        if not isinstance(value, bool):
            raise SpecError(key, f"must be true or false, got {value!r}"[:200])
        return value

    def tables(key: str, value: Any) -> list[Any]:
        if not isinstance(value, list):
            raise SpecError(key, f"must be an array of tables, got {value!r}"[:200])
        return value

    def checks(key: str, value: Any) -> dict[str, bool]:
        """An array of checks as :func:`~robustpi.design.verification._check_dict` writes."""
        out: dict[str, bool] = {}
        for i, entry in enumerate(tables(key, value)):
            c = Table(entry, f"{key}[{i}]")
            name = c.string("name")
            out[name] = boolean(c.key("ok"), c.raw("ok"))
            for side in ("lhs", "rhs"):  # informational; +-inf and nan are fair values here
                value = c.raw(side, 0.0)
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise SpecError(c.key(side), f"must be a number, got {value!r}"[:200])
            c.string("relation", None)
            c.finish()
        return out

    t = Table(raw, "checks")
    if t.has("ok"):
        boolean("checks.ok", t.raw("ok"))
    t.seen.add("ok")
    conditions = checks("checks.conditions", t.raw("conditions", []))
    verification_ok = None
    if t.has("verification"):
        v = Table(t.raw("verification"), "checks.verification")
        if v.has("ok"):
            verification_ok = boolean("checks.verification.ok", v.raw("ok"))
        v.seen.add("ok")
        v.string("title", None)
        checks("checks.verification.checks", v.raw("checks", []))
        Table(v.raw("values", {}), "checks.verification.values")
        v.finish()
    t.seen.add("verification")
    t.finish()
    return _SavedChecks(conditions, verification_ok)


def load(path: str | os.PathLike[str], *, strict: bool = False) -> Design:
    """Read a design saved by :meth:`Design.save` (or ``robustpi design --out``).

    The saved gains are used as they are; the conditions are checked again, and a
    :class:`~robustpi.design.DesignCheckWarning` (``strict=True``: a
    :class:`~robustpi.design.DesignError`) says when one fails (Notes).

    Parameters
    ----------
    path : path
        The TOML file.
    strict : bool, default False
        Raise instead of warning when the checks do not pass.

    Returns
    -------
    Design
        ``design.provenance`` holds the version that saved it.

    Raises
    ------
    SpecError
        For an unreadable or malformed file (the key named).
    DesignError
        With ``strict=True``, when the checks do not pass.

    Notes
    -----
    The warning (or error) is given when a condition that passed when the design
    was saved fails now, or when the saved design had failed.

    Examples
    --------
    >>> import pathlib, tempfile, robustpi.design as rd
    >>> d = rd.design({"plant": {"kind": "first_order", "rho": "0.5*sin(t)"},
    ...                "requirements": {"rbar": 0.5, "ybar": 0.01}})
    >>> rd.load(d.save(pathlib.Path(tempfile.mkdtemp()) / "d.toml")).check().ok
    True
    """
    return Design.from_dict(read_toml(path), strict=strict, path=str(path))
