"""Robust verification of a bound over an uncertainty set, by ensemble simulation.

For samples and vertices of an :class:`~robustpi.uncertainty.UncertainSet`,
:func:`verify` simulates the system (the front door :func:`robustpi.simulate`,
in chunks that keep only per-sample metrics) and checks that a signal stays
inside a band ``|signal| <= bound`` after a given time, e.g. the ultimate
bound (16) or the z bound of Sec. 2.1 of the paper.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Mapping
from concurrent.futures import Executor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._validation import count, finite, flag, fraction, name_string, positive, time_grid
from .ensemble.engine import StackedSystem
from .ensemble.response import EnsembleResponse
from .metrics import reaching_time
from .records import Check, Report
from .simulation import simulate
from .uncertainty import UncertainSet, uncertain_parameters

__all__ = ["verify", "VerificationReport", "BandMetrics", "WorstParams"]


@dataclass(frozen=True)
class BandMetrics:
    """Per-sample band metrics of one signal (picklable, for process executors).

    The metric :func:`verify` computes on every chunk; it can be passed to
    :func:`robustpi.simulate` as ``metrics=`` too.

    Parameters
    ----------
    signal : str
        Output or state name of the response (a nonempty string).
    bound : float
        Half-width of the band |signal| <= bound, finite and > 0.
    after : float
        Start of the window of ``peak``, finite.

    Raises
    ------
    ValueError
        Naming the field, if ``signal`` is not a nonempty string, ``bound`` is
        not a finite positive real number or ``after`` not a finite real number;
        when called, if ``signal`` is not a signal of the response.

    Notes
    -----
    Called on an :class:`EnsembleResponse` it returns ``peak``, max |signal|
    for t >= after, and ``entry``, the first grid time after which |signal|
    stays <= bound (inf if it is outside at the end), each of shape (N,).

    Examples
    --------
    >>> import numpy as np, control as ct, robustpi as rp
    >>> sys = ct.nlsys(lambda t, x, u, p: -p["a"] * x, None, states=["x"], outputs=["x"],
    ...                inputs=[], params={"a": 1.0}, name="sys")
    >>> resp = rp.simulate(sys, np.linspace(0, 5, 51), initial_state=[1.0],
    ...                    samples={"a": np.array([1.0, 2.0])})
    >>> m = rp.verification.BandMetrics("x", 0.05, 4.0)(resp)
    >>> np.round(m["entry"], 1)
    array([3. , 1.5])
    """

    signal: str
    bound: float
    after: float

    def __post_init__(self) -> None:
        name_string("signal", self.signal)
        object.__setattr__(self, "bound", positive("bound", self.bound))
        object.__setattr__(self, "after", finite("after", self.after))

    def __call__(self, resp: EnsembleResponse) -> dict[str, np.ndarray]:
        a = np.abs(resp.signal(self.signal))
        t = resp.time
        late = t >= self.after
        peak = a[:, late].max(axis=1)
        entry = np.atleast_1d(reaching_time(t, a, self.bound, axis=-1, interpolate=False))
        return {"peak": peak, "entry": entry}


@dataclass(frozen=True, repr=False)
class VerificationReport(Report):
    """A :class:`~robustpi.records.Report` with the per-sample data behind it.

    What :func:`verify` returns; truthiness and ``ok`` are True when every check
    passes.

    Parameters
    ----------
    title : str
        Nonempty title of the report.
    checks : sequence of Check, default ()
        The inequalities checked (:class:`~robustpi.records.Check`).
    values : dict, default {}
        Computed values shown with the checks (``report["worst sample"]``).
    notes : sequence of str, default ()
        Remarks printed below the checks.
    finding : str, default ""
        As :class:`~robustpi.tuning.Report`: what a failure is a finding about, if it is one.
    samples : dict of str to ndarray (N,), default {}
        The simulated parameter points (random samples, then vertices).
    peak : ndarray (N,), default empty
        max |signal| for t >= after, per sample.
    entry_time : ndarray (N,), default empty
        First time after which |signal| stays within the bound (inf: never).
    worst : int, default -1
        Index of the sample with the largest ``peak``.

    Attributes
    ----------
    worst_params : dict of str to float
        The parameters of the worst sample (a property, like ``worst``).

    Raises
    ------
    ValueError
        If ``title`` is not a nonempty string, ``checks`` is not a sequence
        of :class:`~robustpi.records.Check`, or ``values`` is not a dict (the
        per-sample arrays are stored as given).

    Notes
    -----
    The checks are the share of samples inside the band ``|signal| <= bound``
    (e.g. the ultimate bound (16) of [1]_) and the worst peak against the
    bound.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> import numpy as np
    >>> from robustpi.verification import VerificationReport
    >>> from robustpi.tuning import Check
    >>> r = VerificationReport(title="band", checks=[Check("worst max |y|", 0.004, 0.01, "<=")],
    ...                        samples={"plant.a": np.array([0.4, 0.6])},
    ...                        peak=np.array([0.004, 0.003]),
    ...                        entry_time=np.array([1.5, 1.2]), worst=0)
    >>> r.ok, r.worst_params
    (True, {'plant.a': 0.4})
    >>> VerificationReport(title="band", checks=[0.004])
    Traceback (most recent call last):
    ...
    ValueError: parameter 'checks' holds 0.004, not a Check
    """

    samples: dict[str, np.ndarray] = field(default_factory=dict, compare=False)
    peak: np.ndarray = field(default_factory=lambda: np.zeros(0), compare=False)
    entry_time: np.ndarray = field(default_factory=lambda: np.zeros(0), compare=False)
    worst: int = -1

    @property
    def worst_params(self) -> WorstParams:
        """The parameters of the worst sample, ``{name: value}``.

        A property, as ``worst`` is. Calling it, ``report.worst_params()``
        (the form of robustpi 0.1), still works and returns the same dict,
        with a DeprecationWarning.
        """
        return WorstParams({k: float(v[self.worst]) for k, v in self.samples.items()})


class WorstParams(dict):
    """A dict of the worst sample's parameters; calling it (the 0.1 API) returns a copy.

    What :attr:`VerificationReport.worst_params` holds: ``{name: value}`` for
    every sampled parameter of the worst sample. It is built as :class:`dict` is.

    Raises
    ------
    TypeError
        As :class:`dict` does, for arguments it cannot take.

    Examples
    --------
    >>> import robustpi as rp
    >>> w = rp.verification.WorstParams({"plant.b": 0.8})
    >>> w["plant.b"]
    0.8
    """

    def __call__(self) -> dict[str, float]:
        warnings.warn("VerificationReport.worst_params is a property now; drop the ()",
                      DeprecationWarning, stacklevel=2)
        return dict(self)


def _points(
    uset: UncertainSet, nsamples: int, include_vertices: bool, rng: Any
) -> dict[str, np.ndarray]:
    if not len(uset):
        raise ValueError("parameter 'uncertain_set' is empty: nothing to verify over")
    rand = uset.sample(nsamples, rng) if nsamples else {k: np.zeros(0) for k in uset.names}
    if include_vertices:
        vert = uset.vertices()
        return {k: np.concatenate([rand[k], vert[k]]) for k in uset.names}
    return rand



def _loop_name(eng: Any) -> str:
    """The loop's name for a title; python-control's generic ``sys[9]`` is replaced by what
    the loop is (its blocks, or its outputs).

    Examples
    --------
    >>> import robustpi as rp
    >>> plant = rp.plants.first_order(lambda y, t, p: 0 * y)
    >>> _loop_name(rp.ensemble.engine.StackedSystem(plant))
    'plant'
    """
    name = str(eng.name)
    if not re.fullmatch(r"sys\[\d+\]", name):
        return name
    sys = getattr(eng, "sys", None)
    blocks = [s.name for s in getattr(sys, "syslist", ()) if not re.fullmatch(
        r"sys\[\d+\]", str(s.name))]
    if blocks:
        return "the loop of " + ", ".join(blocks)
    outputs = list(getattr(sys, "output_labels", ()) or ())
    return "the loop with outputs " + ", ".join(outputs) if outputs else "the loop"

def verify(
    sys: Any,
    uncertain_set: UncertainSet | None = None,
    *,
    bound: float,
    signal: str,
    after: float,
    nsamples: int,
    timepts: Any = None,
    initial_state: Any = 0.0,
    include_vertices: bool = True,
    required_share: float = 1.0,
    rng: Any = 0,
    params: Mapping[str, Any] | None = None,
    chunk_size: int = 2000,
    executor: Executor | None = None,
    progress: bool | None = None,
    **solver: Any,
) -> VerificationReport:
    """Check ``|signal(t)| <= bound`` for t >= ``after`` over an uncertainty set.

    Parameters
    ----------
    sys : control.InterconnectedSystem or control.NonlinearIOSystem
        The closed loop.
    uncertain_set : UncertainSet, optional
        The uncertainty; by default that of the system's blocks
        (:func:`robustpi.uncertainty.uncertain_parameters`).
    bound : float
        Band half-width, > 0 (e.g. the ultimate bound (16)).
    signal : str
        Output (or state) name of ``sys``.
    after : float
        Time from which the signal must stay in the band.
    nsamples : int
        Number of uniform random samples (>= 0).
    timepts : array_like, optional
        Simulation output times; the band entry time is resolved to this
        grid. Default: 1001 points on [0, 2*after] (on [0, 1] when
        ``after`` is 0), so the band is checked for as long as the transient
        it allows.
    initial_state : array_like
        As in :func:`robustpi.simulate`.
    include_vertices : bool, default True
        Also simulate all 2^p corners of the set.
    required_share : float, default 1.0
        Share of samples that must stay inside for the report to pass.
    rng : seed or numpy Generator, default 0
        Random samples (fixed seed: reproducible reports).
    params : mapping, optional
        Fixed parameter overrides.
    chunk_size : int, default 2000
        Samples per integration; only metrics are kept, so memory is bounded
        by one chunk's traces (about chunk_size * ntimes * (nstates + noutputs)
        * 8 bytes). Larger chunks amortise the solver's per-step overhead.
    executor : concurrent.futures.Executor, optional
        Spread chunks (see :func:`robustpi.simulate`).
    progress : bool, optional
        tqdm progress bar; by default when there is more than one chunk.
    **solver
        ``method``, ``rtol``, ``atol``, ``max_step``, ``step``, ``error_norm``
        of :func:`robustpi.simulate`.

    Returns
    -------
    VerificationReport
        Checks: the share inside versus ``required_share``, and the worst
        peak versus ``bound``; values: the worst sample and its params, the
        worst-case and median time to enter the band.

    Raises
    ------
    ValueError
        For a bad bound, sample count, share, time span or signal (named).

    Examples
    --------
    >>> import control as ct, robustpi as rp
    >>> gains = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> plant = rp.plants.first_order(lambda y, t, p: p["a"] * np.sin(t),
    ...                               params={"a": rp.UncertainReal(0.5, plusminus=0.1)})
    >>> loop = ct.interconnect([plant, rp.controllers.robust_pi(gains)], inplist=[],
    ...                        outlist=["plant.y"], outputs=["y"])
    >>> report = rp.verification.verify(loop, bound=0.01, signal="y", after=5.0, nsamples=4,
    ...                                 initial_state=[0.2, 0.0], progress=False)
    >>> report.ok, sorted(report.worst_params)
    (True, ['plant.a'])
    """
    bound = positive("bound", bound)
    after = finite("after", after)
    nsamples = count("nsamples", nsamples, minimum=0)
    required_share = fraction("required_share", required_share)
    if timepts is None:
        if after < 0:
            raise ValueError(f"parameter 'after' must be >= 0, got {after:g}")
        timepts = np.linspace(0.0, 2.0 * after if after > 0 else 1.0, 1001)
    t = time_grid("timepts", timepts)
    if not t[0] <= after <= t[-1]:
        raise ValueError(
            f"parameter 'after' = {after:g} must lie within the simulated time span "
            f"[{t[0]:g}, {t[-1]:g}] of 'timepts'"
        )
    eng = sys if isinstance(sys, StackedSystem) else StackedSystem(sys)
    if signal not in eng.output_labels and signal not in eng.state_labels:
        raise ValueError(
            f"parameter 'signal' = {signal!r} is neither an output {eng.output_labels} "
            f"nor a state {eng.state_labels}"
        )
    uset = uncertain_parameters(sys) if uncertain_set is None else uncertain_set
    points = _points(uset, nsamples, flag("include_vertices", include_vertices), rng)
    metric = BandMetrics(signal, float(bound), float(after))
    resp = simulate(
        eng, t, 0.0, initial_state, samples=points, params=params, keep="metrics",
        metrics=metric, chunk_size=chunk_size, executor=executor, progress=progress, **solver,
    )
    peak, entry = resp.metrics["peak"], resp.metrics["entry"]
    N = peak.size
    inside = peak <= bound
    share = float(inside.mean())
    worst = int(np.argmax(peak))
    nvert = N - int(nsamples)
    worst_kind = "vertex" if worst >= int(nsamples) else "random sample"
    values: dict[str, Any] = {
        "samples": f"{int(nsamples)} random + {nvert} vertices = {N}",
        "inside": f"{int(inside.sum())} of {N}",
        "worst sample": f"#{worst} ({worst_kind}), max |{signal}| = {peak[worst]:.6g}",
        "worst params": ", ".join(f"{k} = {v[worst]:.6g}" for k, v in points.items()),
        "worst-case entry time": float(entry.max()),
        "median entry time": float(np.median(entry)),
        "time grid step": float(np.max(np.diff(t))),
    }
    sig = f"|{signal}| <= {bound:.4g} for t >= {after:g}"
    checks = [
        Check(f"share of samples with {sig}", share, float(required_share), ">="),
        Check(f"worst max |{signal}| for t >= {after:g}", float(peak[worst]), float(bound), "<="),
    ]
    notes = [
        "entry time: first time-grid point after which |signal| stays within the bound "
        "(inf: outside at the end)",
        f"uncertain parameters: {', '.join(repr(p) for p in uset)}",
    ]
    return VerificationReport(
        title=f"Robust verification of {_loop_name(eng)}: {sig}",
        checks=checks,
        values=values,
        notes=notes,
        samples=points,
        peak=peak,
        entry_time=entry,
        worst=worst,
    )
