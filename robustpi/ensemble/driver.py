"""The integration driver of the one engine: chunks, methods, sample instants, budgets.

:func:`robustpi.simulation.simulate` (the front door) checks the user's
arguments and hands a :class:`Run` to :func:`run`, which integrates the
stacked system (:mod:`robustpi.ensemble.engine`) chunk by chunk, serially or
on an executor. Methods are strategies inside one loop:

* adaptive: scipy's solvers (BDF and Radau with the engine's
  block-diagonal Jacobian and batched linear algebra, LSODA with the
  equivalent band, the explicit Runge-Kutta pairs), stepped as
  ``solve_ivp(..., t_eval=t)`` steps them (:func:`_steps`), with every sample
  held to its own error tolerance;
* fixed step: classical RK4 or forward Euler (:class:`_Fixed`),
  for discontinuous (sign-based) loops;
* sampled data: when the system contains discrete-time blocks, one
  sample-instant loop (:func:`_instants`) integrates the continuous part
  between sample instants with either of the above, and at each instant the
  discrete blocks run once (:meth:`StackedSystem.sample`), all N samples
  sharing the instants; a block's output is applied after its computation
  delay (``sys.discretization.delay``).

Every run has a budget: the number of sample evaluations of the right-hand
side (checked before a fixed-step run starts, and counted during an adaptive
one) and the memory of the kept traces.
"""

from __future__ import annotations

import math
import pickle
from collections.abc import Callable, Mapping
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import scipy.integrate

from . import _compiled_bdf, _compiled_fixed, _norm, _sample_bdf, _tape
from ._block import BlockBDF, BlockRadau
from .engine import EnsembleSimulationError, StackedSystem, discrete_part
from .response import EnsembleResponse

__all__ = ["ADAPTIVE_METHODS", "FIXED_METHODS", "METHODS", "Run", "Solver", "run"]

Metrics = Callable[[EnsembleResponse], Mapping[str, np.ndarray]]

SPARSE_METHODS = ("BDF", "Radau")
NORM_METHODS = ("BDF", "Radau", "RK45", "RK23")
ADAPTIVE_METHODS = NORM_METHODS + ("LSODA", "DOP853")
FIXED_METHODS = ("RK4", "Euler")
METHODS = ADAPTIVE_METHODS + FIXED_METHODS

BLOWUP = 1e12
"""A state beyond BLOWUP*max(1, |x0|) stops the run as diverged (a finite escape)."""

STEP_FLOOR = 1e-15
"""An adaptive step of at most STEP_FLOOR times the time span, :data:`SMALL_STEPS` times
in a row, stops the run: the step has collapsed to a few ulps of the time (covering the span
at that step would take 1e15 steps). Low enough that a finite escape (steps shrinking with
1/|x|) reaches the divergence bound first."""

SMALL_STEPS = 100

COMPILED_DRIVERS = True
"""Whether a loop whose right-hand side is a tape runs its fixed-step segments
(:mod:`._compiled_fixed`) and its per-sample BDF rounds (:mod:`._compiled_bdf`) in compiled
loops; False steps from Python on the same tape (the same numbers; the tests compare them)."""


@dataclass
class Solver:
    """Integration settings of one run (already checked by the front door)."""

    method: str
    rtol: float
    atol: float
    max_step: float | None
    step: float | None
    error_norm: str = "sample"
    jacobian: str = "engine"
    max_evaluations: float = 2e8
    """Budget of the whole run in sample evaluations (:class:`_Guard`)."""
    share: float = 1.0
    """This chunk's fraction of the run's samples, and so of its budget."""
    compiled: bool = False
    """The ensemble's BDF is the compiled per-sample BDF (:mod:`._sample_bdf`; numba there,
    ``ROBUSTPI_COMPILED`` not 0, an ensemble run), chosen once per run by the front door so
    that every chunk, of one sample or many, takes the same path."""

    def per_sample_bdf(self) -> bool:
        """Whether the run's BDF steps each sample on its own clock (:mod:`._sample_bdf`)."""
        return self.compiled and self.method == "BDF" and self.error_norm == "sample" \
            and self.jacobian == "engine"


@dataclass
class Run:
    """One chunk of a run: everything needed to integrate it anywhere."""

    engine: StackedSystem
    timepts: np.ndarray
    x0: np.ndarray
    samples: dict[str, np.ndarray]
    params: dict[str, Any]
    inputs: np.ndarray
    solver: Solver
    keep: str | int
    metrics: Metrics | None
    offset: int
    total: int | None = None
    """Samples of the whole run (None: this chunk is the whole run)."""

    def execute(self) -> EnsembleResponse:
        """Integrate the chunk; an EnsembleResponse of its samples."""
        n = self.x0.shape[1]
        eng = self.engine.bind(self.params | self.samples, n)
        t = self.timepts
        ufun = _input_function(t, self.inputs) if eng.ninputs else (lambda s: None)
        solver = self.solver
        if self.total is not None and self.total > n:  # the chunk's share of the run's budget
            solver = replace(solver, share=n / self.total)
        # a chunk of one sample stays a stack of one where the per-sample BDF runs: it then
        # takes the same path, and gives the same numbers, as in a chunk of any size
        stacked = n > 1 or solver.per_sample_bdf()
        try:
            states, outputs = integrate(eng, t, self.x0 if stacked else self.x0[:, 0], ufun,
                                        solver)
        except EnsembleSimulationError as err:
            raise self._globalise(err) from None
        if not stacked:
            states, outputs = states[:, None, :], outputs[:, None, :]
        full = EnsembleResponse(
            t, outputs, states, self.inputs if eng.ninputs else None, dict(self.samples),
            dict(self.params), eng.output_labels, eng.state_labels, eng.input_labels,
            eng.name, nsamples=n,
        )
        if self.metrics is not None:
            values = {k: np.asarray(v, dtype=float) for k, v in self.metrics(full).items()}
            for k, v in values.items():
                if v.shape != (n,):
                    raise ValueError(f"metric {k!r} has shape {v.shape}, expected ({n},)")
            full.metrics = values
        if self.keep == "metrics":
            return EnsembleResponse(
                t, None, None, None, dict(self.samples), dict(self.params),
                eng.output_labels, eng.state_labels, eng.input_labels, eng.name,
                metrics=full.metrics, nsamples=n,
            )
        if isinstance(self.keep, int) and self.keep > 1:
            d = self.keep
            return EnsembleResponse(
                t[::d], outputs[:, :, ::d].copy(), states[:, :, ::d].copy(),
                self.inputs[:, ::d] if eng.ninputs else None, dict(self.samples),
                dict(self.params), eng.output_labels, eng.state_labels, eng.input_labels,
                eng.name, metrics=full.metrics, nsamples=n,
            )
        return full

    def _globalise(self, err: EnsembleSimulationError) -> EnsembleSimulationError:
        idx = [self.offset + k for k in err.samples]
        params = [
            {key: float(v[k]) for key, v in self.samples.items()} for k in err.samples
        ]
        where = (f" (ensemble sample(s) {idx}, params {params})"
                 if self.samples and idx else "")
        return EnsembleSimulationError(f"{err}{where}", idx, err.time, params)


def _execute(chunk: Run | bytes) -> EnsembleResponse:
    if isinstance(chunk, bytes):
        chunk = pickle.loads(chunk)
    return chunk.execute()


def _input_function(t: np.ndarray, U: np.ndarray) -> Callable[[Any], np.ndarray]:
    """Linear interpolation of U (ninputs, ntimes) as python-control's ``ufun``.

    ``ufun(s)`` is (ninputs, 1) for a time ``s``, shared by all samples, and
    (ninputs, N) for an array of N times, one per sample.
    """
    last = len(t) - 1

    def ufun(s: Any) -> np.ndarray:
        idx = np.clip(np.searchsorted(t, s, side="left"), 1, last)
        dt = (s - t[idx - 1]) / (t[idx] - t[idx - 1])
        u = U[:, idx - 1] * (1.0 - dt) + U[:, idx] * dt
        return u[:, None] if u.ndim == 1 else u

    ufun.table = (np.ascontiguousarray(t, dtype=float), np.ascontiguousarray(U, dtype=float))
    return ufun


CALL_COST = 256
"""A right-hand-side call counts as at least this many sample evaluations against the budget.

A call's fixed cost (the solver's step logic, the block layer, the generated
function) is about that of the arithmetic of 256 samples on this engine, so a
budget of sample evaluations bounds the work of single runs and of large
ensembles alike.
"""


class _Guard:
    """The run's budget of right-hand-side evaluations, and its divergence scale.

    Evaluations are counted per call (adaptive methods) or per step
    (fixed-step methods), each call as max(samples, :data:`CALL_COST`), and
    raise once over this chunk's share of :attr:`Solver.max_evaluations`
    (the budget of the whole run, split over its chunks by their samples, so
    that chunks and executors never multiply it). An adaptive solver
    evaluates trial points (Newton iterates, rejected stages) that need not
    be finite; scipy rejects those steps itself, so divergence is checked on
    accepted states only (each accepted step of :func:`_steps`, or the
    fixed-step kernel's own check), never on trial points.
    """

    def __init__(self, eng: StackedSystem, x0: np.ndarray, solver: Solver,
                 t: np.ndarray | None = None) -> None:
        self.scale = BLOWUP * max(1.0, float(np.max(np.abs(x0), initial=0.0)))
        self.per_call = max(eng.nsamples, CALL_COST)
        self.nsamples = eng.nsamples
        self.budget = solver.max_evaluations
        self.share = solver.share
        self.limit = solver.max_evaluations * solver.share
        self.count = 0
        self.method = solver.method
        self.span = (0.0, 0.0) if t is None else (float(t[0]), float(t[-1]))
        self.last_t = self.span[0]

    def count_only(self, s: float, calls: int = 1) -> None:
        """Count ``calls`` right-hand-side calls at time ``s`` against the budget."""
        self.last_t = s
        self.count += self.per_call * calls
        if self.count > self.limit:
            raise self.exhausted(s)

    def exhausted(self, s: float) -> EnsembleSimulationError:
        """The budget error at time ``s``: what ran, how far it got, how to allow more."""
        t0, tf = self.span
        done = f" ({100 * (s - t0) / (tf - t0):.3g} % of the time span)" if tf > t0 else ""
        share = "" if self.share >= 1.0 else (
            f", this chunk's share ({self.nsamples} samples, {100 * self.share:.3g} % of the "
            f"run's) of the run's budget of {self.budget:.3g}")
        return EnsembleSimulationError(
            f"{self.method} stopped at t = {s:.6g} of [{t0:.6g}, {tf:.6g}]{done}: it used "
            f"{self.count:.3g} sample evaluations of the right-hand side "
            f"({self.count / self.per_call:.3g} calls of {self.nsamples} sample(s), each "
            f"counted as {self.per_call}), over its budget of "
            f"{self.limit:.3g}{share}; pass max_evaluations= above {self.budget:.3g} to let "
            "the run go on",
            [], s, [],
        )


def integrate(
    eng: StackedSystem, t: np.ndarray, x0: np.ndarray, ufun: Callable, solver: Solver
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the bound engine; (states, outputs), each (n, N, ntimes) or (n, ntimes).

    The outputs are recorded as the solve goes (:class:`_Outputs`): at the
    sample instants' and fixed steps' own evaluations (:func:`_instants`), or
    at the output times as soon as every sample has passed them.
    """
    guard = _Guard(eng, x0, solver, t)
    if solver.method in FIXED_METHODS or eng.hybrid:
        return _instants(eng, t, x0, ufun, solver, guard)
    record = _Outputs(eng, t, ufun, x0.ndim == 1)
    states = _segment(eng, t, x0, ufun, solver, guard, record)
    return states, record.finish(states)


OUTPUT_COLUMNS = 2048
"""The outputs at the output times are evaluated in calls of about this many columns
(samples times output times): wide enough that a call's fixed cost is paid once per
thousands of samples, narrow enough that the blocks' temporaries stay in the cache."""


class _Outputs:
    """The system outputs at the output times, evaluated while the solver produces the states.

    The solver fills the states at the output times as its steps pass them
    (scipy's dense output, or each sample's own in the per-sample BDF) and
    calls :meth:`advance` with the number of output times every sample has
    passed; the outputs of those times are then evaluated, m times per call
    (m*N about :data:`OUTPUT_COLUMNS`), with time as one more trailing
    sample axis (``t`` an array, the params repeated per time) on an engine
    bound once for that width. The first such call is checked against the
    per-time evaluation ``eng.outputs(t_j, X_j, e_j)`` at three columns; a
    block that cannot take an array ``t`` (it branches on it), or treats it
    other than elementwise, makes the recorder evaluate one time per call
    instead (with the run's own engine, scalar ``t``), as it always does
    when N alone fills a call. No second pass over the whole trajectory and
    no temporaries of its size: the result is the outputs array itself.
    """

    def __init__(self, eng: StackedSystem, t: np.ndarray, ufun: Callable, single: bool) -> None:
        self.eng, self.t, self.ufun, self.single = eng, t, ufun, single
        self.N = 1 if single else eng.nsamples
        nt = t.size
        self.out = np.empty((eng.noutputs,) + (() if single else (self.N,)) + (nt,))
        blocks = max(1, math.ceil(nt * self.N / OUTPUT_COLUMNS))
        self.m = 1 if blocks >= nt else math.ceil(nt / blocks)  # times per call
        self.done = 0
        self.wide: StackedSystem | None = None

    def _bind(self) -> StackedSystem:
        m, N = self.m, self.N
        params = {k: (np.repeat(v, m) if np.ndim(v) == 1 else v)
                  for k, v in self.eng.params.items()}
        return self.eng.bind(params, N * m)

    def _one(self, states: np.ndarray, j: int) -> None:
        tj = float(self.t[j])
        with np.errstate(all="ignore"):
            self.out[..., j] = self.eng.outputs(tj, states[..., j], self.ufun(tj))

    def _block(self, states: np.ndarray, j0: int) -> bool:
        """Outputs of the m times from ``j0`` in one call (padded at the end); False if the
        blocks cannot take an array ``t``."""
        eng, m, N, nt = self.eng, self.m, self.N, self.t.size
        idx = np.minimum(np.arange(j0, j0 + m), nt - 1)  # the last block repeats its end
        tb = self.t[idx]
        X = states[..., idx].reshape(eng.nstates, N * m)  # sample-major: column k*m + i
        E = None
        if eng.ninputs:
            E = np.tile(np.concatenate([self.ufun(float(s)) for s in tb], axis=1), (1, N))
        try:
            if self.wide is None:
                self.wide = self._bind()
            with np.errstate(all="ignore"):
                Y = np.asarray(self.wide.outputs(np.tile(tb, N), X, E), dtype=float)
            if Y.shape != (eng.noutputs, N * m):
                return False
        except Exception:  # noqa: BLE001 - any block that cannot take an array t
            return False
        Y = Y.reshape(eng.noutputs, N, m)
        if j0 == 0:  # the first call is checked against the per-time evaluation
            for i in sorted({0, m // 2, m - 1}):
                j = int(idx[i])
                with np.errstate(all="ignore"):
                    ref = eng.outputs(float(self.t[j]), states[..., j], self.ufun(float(self.t[j])))
                got = Y[:, 0, i] if self.single else Y[:, :, i]
                if not np.allclose(got, ref, rtol=1e-12, atol=1e-300, equal_nan=True):
                    return False
        count = min(m, nt - j0)
        if self.single:
            self.out[:, j0:j0 + count] = Y[:, 0, :count]
        else:
            self.out[:, :, j0:j0 + count] = Y[:, :, :count]
        return True

    def advance(self, states: np.ndarray, upto: int) -> None:
        """Evaluate the outputs of the output times before ``upto`` (final in ``states``)."""
        nt = self.t.size
        while self.done < upto:
            if self.m > 1 and (upto - self.done >= self.m or upto == nt):
                if self._block(states, self.done):
                    self.done = min(self.done + self.m, nt)
                    continue
                self.m = 1  # the blocks cannot take an array t: one time per call
            if self.m > 1:
                return  # wait for a whole block
            self._one(states, self.done)
            self.done += 1

    def finish(self, states: np.ndarray) -> np.ndarray:
        """The outputs, (noutputs, [N,] ntimes), once ``states`` holds every output time."""
        self.advance(states, self.t.size)
        return self.out


def _delays(eng: StackedSystem) -> dict[int, float]:
    """The computation delay of each discrete block with outputs, in base periods (> 0 only).

    Read from ``sys.discretization.delay`` (in the block's own samples, see
    :func:`robustpi.digital.discretize`); blocks without the record have none.
    """
    out = {}
    for b in eng.discrete_leaves:
        record = getattr(discrete_part(b.sys), "discretization", None)
        d = float(getattr(record, "delay", 0.0) or 0.0)
        if d > 0 and b.noutputs:
            out[b.index] = d * eng._every[b.index]
    return out


def _event_grid(
    t: np.ndarray, Ts: float | None, shifts: tuple[float, ...] = (),
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Output times merged with the sample instants t0 + k*Ts and the switch times.

    Returns the grid, the instant number at each grid point (-1 if none), the
    output index at each grid point (-1 if none) and whether a delayed output
    may switch there (at t0 + (k + f)*Ts for each fractional part f of
    ``shifts``, the delays in base periods). A time within 1e-9*Ts of an
    output time is that output time.
    """
    if Ts is None:
        return t, np.full(t.size, -1), np.arange(t.size), np.zeros(t.size, dtype=bool)
    t0, tf = float(t[0]), float(t[-1])
    K = int(np.floor((tf - t0) / Ts + 1e-9))
    inst = t0 + Ts * np.arange(K + 1)
    tol = 1e-9 * Ts

    def snap(times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pos = np.searchsorted(t, times - tol)
        near = (pos < t.size) & (np.abs(t[np.minimum(pos, t.size - 1)] - times) <= tol)
        return np.where(near, t[np.minimum(pos, t.size - 1)], times), near

    inst, near = snap(inst)
    fractions = sorted({f for f in (s - math.floor(s + 1e-9) for s in shifts) if f > 1e-9})
    moves = [snap(m[m <= tf + tol])[0] for m in (inst + f * Ts for f in fractions)]
    grid = np.union1d(t, np.concatenate([inst[~near]] + moves))
    instant = np.full(grid.size, -1)
    instant[np.searchsorted(grid, inst)] = np.arange(K + 1)
    output = np.full(grid.size, -1)
    output[np.searchsorted(grid, t)] = np.arange(t.size)
    switch = np.zeros(grid.size, dtype=bool)
    for m in moves:
        switch[np.searchsorted(grid, m)] = True
    return grid, instant, output, switch


class _Record:
    """The kept trajectory of one run: states and outputs at the output times."""

    def __init__(self, eng: StackedSystem, nt: int, shape: tuple[int, ...]) -> None:
        self.states = np.empty(shape + (nt,))
        self.outputs = np.empty((eng.noutputs,) + shape[1:] + (nt,))


class _Fixed:
    """Fixed-step RK4 or Euler between grid points (:func:`_instants`' fixed stepper).

    Each interval between grid points is split into equal steps no longer
    than ``solver.step``. Outputs are read off the first stage of each step
    (the block outputs the derivative evaluation computes anyway; at a
    sample instant where every discrete block runs, the block outputs of the
    instant, which are the same numbers). The inner stages evaluate only the
    block outputs the derivatives read.

    When the loop's right-hand side is a tape (:mod:`._tape`), a segment is
    one compiled call (:func:`._compiled_fixed.kernel`: the same steps, the
    same numbers, no Python per step); otherwise the steps call the numpy
    right-hand side from Python.
    """

    def __init__(self, eng: StackedSystem, t: np.ndarray, x0: np.ndarray, ufun: Callable,
                 solver: Solver, guard: _Guard, grid: np.ndarray, output: np.ndarray) -> None:
        shape = x0.shape
        self.eng, self.ufun, self.solver, self.guard = eng, ufun, solver, guard
        # records in time-major buffers (one contiguous row per time), moved to the end axis
        self.states_t = np.empty((t.size,) + shape)
        self.signals_t = np.empty((t.size, eng._ny) + shape[1:])
        self.has_e = eng.ninputs > 0
        self.E_t = np.zeros((t.size, eng.ninputs) + shape[1:]) if self.has_e else None
        self.single = len(shape) == 1
        self.rhs = eng.compiled_rhs(len(shape))
        self.stage = eng.compiled_rhs(len(shape), derivatives_only=True)
        self.grid_l, self.output_l = grid.tolist(), output.tolist()
        self.grid, self.output = np.asarray(grid, dtype=float), np.asarray(output, np.int64)
        self.last = grid.size - 1
        self.tape = _tape_of(eng, self.rhs, self.stage) if COMPILED_DRIVERS else None
        self.views: tuple | None = None  # the compiled path's tables (:meth:`_prepare`)

    def check(self, X: np.ndarray, at: float, h: float) -> None:
        """Raise if a state left the divergence bound (NaN fails the test too)."""
        scale = self.guard.scale
        if not np.all(np.abs(X) < scale):
            cols = X.reshape(X.shape[0], -1)
            bad = np.flatnonzero(~np.all(np.abs(cols) < scale, axis=0)).tolist()
            what = "became non-finite" if not np.all(np.isfinite(X)) else \
                f"diverged: |x| exceeded {scale:.3g}"
            raise EnsembleSimulationError(
                f"simulation {what} at t = {at:.6g} ({self.solver.method}, step {h:.3g}) in "
                f"local sample(s) {bad}", bad, at, [],
            )

    def _final(self, X: np.ndarray) -> None:
        """Record the last grid point (if an output time) and test its state."""
        tg = self.grid_l[-1]
        i_out = self.output_l[-1]
        if i_out >= 0:
            e = None if not self.has_e else self.ufun(tg)
            Y, _ = self.eng.signals(tg, X, e)
            self.states_t[i_out] = X
            self.signals_t[i_out] = Y
            if self.has_e:
                self.E_t[i_out] = e.reshape(-1) if self.single else e
        self.check(X, tg, self.solver.step)

    def _prepare(self) -> None:
        """The compiled path's tables of the whole grid (once per run): the steps of each
        interval, the budget counted up to each grid point, the first stage of each
        interval, the inputs at every stage time (one vectorised call of the input
        function), the recording buffers as (time, rows, samples) views."""
        self.compiled = _compiled_fixed.kernel()
        rk4 = self.solver.method == "RK4"
        nsub = _compiled_fixed.substeps(self.grid, self.solver.step)
        self.nsub = nsub
        self.counts_l = [0] + np.cumsum(
            nsub * (self.guard.per_call * (4 if rk4 else 1))).tolist()
        self.first_l = [0] + np.cumsum(nsub * (3 if rk4 else 1)).tolist()
        self.E = _NO_INPUTS
        if self.has_e:
            times = _compiled_fixed.stage_times(self.grid, nsub, rk4)
            self.E = np.ascontiguousarray(
                np.asarray(self.ufun(times), dtype=float).T)[:, :, None]
        nt = self.states_t.shape[0]
        n, N = self.eng.nstates, (1 if self.single else self.eng.nsamples)
        self.N = N
        ny = self.signals_t.shape[1]
        self.views = (self.states_t.reshape(nt, n, N), self.signals_t.reshape(nt, ny, N),
                      self.E_t.reshape(nt, -1, N) if self.has_e else _NO_RECORD)
        self.R = self.tape[0].scratch(N)
        self.rk4 = rk4

    def _compiled(self, a: int, b: int, X: np.ndarray, Y_inst: np.ndarray | None,
                  H: np.ndarray) -> np.ndarray:
        """:meth:`__call__` in one call of the compiled segment over the tape (H the held
        outputs)."""
        if self.views is None:
            self._prepare()
        guard, (tape, fz) = self.guard, self.tape
        last = self.last
        end = b if b < last else last  # the intervals [a, end); the last grid point after
        X = np.array(X, dtype=float)
        if end > a:
            counts, limit = self.counts_l, guard.limit
            base = guard.count - counts[a]
            stop = end
            if base + counts[end] > limit:  # the budget, checked before the steps
                stop = next(g for g in range(a, end) if base + counts[g + 1] > limit)
            N = self.N
            inst = _NO_Y if Y_inst is None else np.ascontiguousarray(
                Y_inst, dtype=float).reshape(-1, N)
            states, signals, inputs = self.views
            # the kernel raises no floating-point warnings (error_model "numpy"): no errstate
            g = self.compiled(
                tape.code, tape.consts, self.grid, self.output, self.nsub, self.first_l[a], a,
                stop, self.rk4, X.reshape(-1, N), self.E, H, fz.P, inst,
                Y_inst is not None, states, signals, inputs, self.has_e, guard.scale, self.R)
            if g >= 0:
                h = (self.grid_l[g + 1] - self.grid_l[g]) / int(self.nsub[g])
                self.check(X, self.grid_l[g + 1], h)
            guard.count = base + counts[stop + 1 if stop < end else end]
            if stop < end:
                guard.count_only(self.grid_l[stop], 0)
        if b >= last:
            self._final(X)
        return X

    def __call__(self, a: int, b: int, X: np.ndarray, Y_inst: np.ndarray | None) -> np.ndarray:
        """Advance X from grid point ``a`` to ``b``, recording the outputs on [a, b)."""
        if self.tape is not None:
            H = _held(self.tape[1], X.shape[-1] if X.ndim == 2 else 1)
            if H is not None:
                return self._compiled(a, b, X, Y_inst, H)
        ufun, guard = self.ufun, self.guard
        states_t, signals_t, E_t, has_e, single = (self.states_t, self.signals_t, self.E_t,
                                                   self.has_e, self.single)
        rhs, stage = self.rhs, self.stage
        grid_l, output_l, last = self.grid_l, self.output_l, self.last
        rk4 = self.solver.method == "RK4"
        h_max = self.solver.step
        per_call = guard.per_call * (4 if rk4 else 1)
        no_inputs = not has_e
        e = e2 = e4 = None
        for g in range(a, b if b < last else last + 1):
            tg = grid_l[g]
            i_out = output_l[g]
            if g == last:
                self._final(X)
                break
            span = grid_l[g + 1] - tg
            nsub = 1 if span <= h_max else max(1, math.ceil(span / h_max - 1e-9))
            h = span / nsub
            h2, h6 = h / 2, h / 6
            guard.count += per_call * nsub
            if guard.count > guard.limit:
                guard.count_only(tg, 0)
            for j in range(nsub):
                s = tg + j * h
                if not no_inputs:
                    e, e2, e4 = ufun(s), ufun(s + h2), ufun(s + h)
                if j == 0 and i_out >= 0:
                    if g != a or Y_inst is None:
                        k1, Y = rhs(s, X, e, None)
                    else:
                        k1, Y = stage(s, X, e, None), Y_inst
                    states_t[i_out] = X
                    signals_t[i_out] = Y
                    if has_e:
                        E_t[i_out] = e.reshape(-1) if single else e
                else:
                    k1 = stage(s, X, e, None)
                if rk4:
                    k2 = stage(s + h2, X + h2 * k1, e2, None)
                    k3 = stage(s + h2, X + h2 * k2, e2, None)
                    k4 = stage(s + h, X + h * k3, e4, None)
                    k2 += k3
                    k2 *= 2.0
                    k1 += k2
                    k1 += k4
                    k1 *= h6
                    X = X + k1
                else:
                    X = X + h * k1
            if g % 64 == 0 or nsub > 1:
                self.check(X, grid_l[g + 1], h)
        return X

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        """(states, outputs), each (n, [N,] ntimes)."""
        eng = self.eng
        states = np.ascontiguousarray(np.moveaxis(self.states_t, 0, -1))
        signals = np.moveaxis(self.signals_t, 0, -1)
        outputs = np.einsum("ij,j...->i...", eng._out_y, signals)
        if self.has_e:
            outputs += np.einsum("ij,j...->i...", eng._out_e, np.moveaxis(self.E_t, 0, -1))
        return states, outputs


_NO_INPUTS = np.zeros((1, 0, 1))
_NO_Y = np.zeros((0, 1))
_NO_RECORD = np.zeros((1, 0, 1))


def _tape_of(eng: StackedSystem, rhs: Callable, stage: Callable) -> tuple[Any, Any] | None:
    """(tape, fused) when the full and the derivatives-only right-hand side of the bound
    system are one tape (:mod:`._tape`), else None (the numpy plan)."""
    fz = getattr(rhs, "fz", None)
    if fz is None or getattr(stage, "fz", None) is not fz:
        return None
    if not fz.free and fz.P.shape[1] != eng.nsamples:
        return None
    return fz.tape, fz


def _held(fz: Any, N: int) -> np.ndarray | None:
    """The held outputs the tape reads, H (nheld, 1 or N), as the fused call builds them;
    None where the fused call takes the numpy plan instead (held outputs of one column
    beside outputs of N), so that the compiled drivers give its numbers."""
    if not fz.nheld:
        return _NO_Y
    if len(fz.held) == 1:  # one discrete block: its held output, (size, 1 or N)
        i = fz.held[0][0]
        return np.ascontiguousarray(fz.held_values[i], dtype=float).reshape(fz.sizes[i], -1)
    parts = [np.asarray(fz.held_values[i], dtype=float).reshape(fz.sizes[i], -1)
             for i, _ in fz.held]
    if len({p.shape[1] for p in parts}) > 1:  # one value for all samples beside one each
        return None
    return np.ascontiguousarray(np.concatenate(parts))


class _Adaptive:
    """An adaptive method between instants (:func:`_instants`' adaptive stepper).

    One :func:`_segment` per interval between instants (or delayed-output
    switches), with the solver's dense output at the grid points inside.
    """

    def __init__(self, eng: StackedSystem, t: np.ndarray, x0: np.ndarray, ufun: Callable,
                 solver: Solver, guard: _Guard, grid: np.ndarray, output: np.ndarray) -> None:
        self.eng, self.ufun, self.solver, self.guard = eng, ufun, solver, guard
        self.grid, self.output = grid, output
        self.last = grid.size - 1
        self.states = np.empty(x0.shape + (t.size,))
        self.outputs = np.empty((eng.noutputs,) + x0.shape[1:] + (t.size,))

    def record(self, g: int, Xg: np.ndarray) -> None:
        i = int(self.output[g])
        if i >= 0:
            tg = float(self.grid[g])
            self.states[..., i] = Xg
            self.outputs[..., i] = self.eng.outputs(tg, Xg, self.ufun(tg))

    def __call__(self, a: int, b: int, X: np.ndarray, Y_inst: np.ndarray | None) -> np.ndarray:
        """Advance X from grid point ``a`` to ``b``, recording the outputs on [a, b)."""
        if b == a:  # the final time: nothing to integrate
            self.record(a, X)
            return X
        path = _segment(self.eng, self.grid[a:b + 1], X, self.ufun, self.solver, self.guard)
        for g in range(a, b + 1 if b == self.last else b):
            self.record(g, path[..., g - a])
        X = path[..., -1].copy()
        if not np.all(np.isfinite(X)):
            at = float(self.grid[b])
            raise EnsembleSimulationError(
                f"sampled-data simulation became non-finite at t = {at:.6g} "
                f"(Ts = {float(self.eng.Ts):g})", [], at, [],
            )
        return X

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        """(states, outputs), each (n, [N,] ntimes)."""
        return self.states, self.outputs


class _Holds:
    """The zero-order holds of the discrete blocks with a computation delay.

    At an instant a delayed block computes y_k, but the loop keeps applying
    the value it held; y_k is applied from t_k + d*T on (d its delay, T its
    period), and the block's held value before its first output is zero.
    """

    def __init__(self, eng: StackedSystem, delays: dict[int, float]) -> None:
        self.held = eng._held  # the dict the generated functions read (mutated, never rebound)
        self.delays = delays
        self.every = eng._every
        self.Ts = float(eng.Ts) if eng.Ts is not None else 0.0
        self.queue: dict[int, tuple[float, np.ndarray]] = {}
        self.tol = 3e-9 * self.Ts

    def before(self, tg: float, k: int) -> dict[int, np.ndarray | None]:
        """Apply the outputs due by ``tg``; the values held before instant ``k`` runs."""
        for i in [i for i, (when, _) in self.queue.items() if when <= tg + self.tol]:
            self.held[i] = self.queue.pop(i)[1]
        if k < 0:
            return {}
        return {i: self.held.get(i) for i in self.delays if k % self.every[i] == 0}

    def after(self, tg: float, previous: dict[int, np.ndarray | None]) -> None:
        """Hold back the outputs just computed until t_k + d*T."""
        for i, old in previous.items():
            when = tg + self.delays[i] * self.Ts
            if when > tg + self.tol:
                new = self.held[i]
                self.held[i] = np.zeros_like(new) if old is None else old
                self.queue[i] = (when, new)


def _instants(
    eng: StackedSystem, t: np.ndarray, x0: np.ndarray, ufun: Callable, solver: Solver,
    guard: _Guard,
) -> tuple[np.ndarray, np.ndarray]:
    """The one sample-instant loop: fixed-step or adaptive stepping between instants.

    At each instant t_k (:func:`_event_grid`) the discrete states take the
    x_k computed at the previous instant, the discrete blocks run
    (:meth:`StackedSystem.sample`) and hold their outputs (zero-order hold,
    delayed by their computation delay, :class:`_Holds`), and the stepper
    integrates the continuous states to the next instant (or delayed-output
    switch), recording the outputs at the output times on the way: RK4 or
    Euler (:class:`_Fixed`, also for a fixed-step run without discrete
    blocks) or scipy's adaptive methods (:class:`_Adaptive`).
    """
    delays = _delays(eng) if eng.hybrid else {}
    grid, instant, output, switch = _event_grid(t, eng.Ts, tuple(delays.values()))
    kind = _Fixed if solver.method in FIXED_METHODS else _Adaptive
    stepper = kind(eng, t, x0, ufun, solver, guard, grid, output)
    X = np.array(x0, dtype=float)
    last = grid.size - 1
    bounds = [0]
    if eng.hybrid:
        disc = eng._discrete_slices
        pending = np.array(X)
        sample = eng.compiled_sample(X.ndim)
        holds = _Holds(eng, delays)
        uniform = all(m == 1 for m in eng._every.values())  # every block at every instant
        no_inputs = eng.ninputs == 0
        bounds = np.flatnonzero((instant >= 0) | switch).tolist()
    ends = bounds[1:] + [last]
    for a, b in zip(bounds, ends, strict=True):
        Y_inst = None
        if eng.hybrid:
            ta = float(grid[a])
            k = int(instant[a])
            previous = holds.before(ta, k) if delays else {}
            if k >= 0:
                if a > 0:
                    for xs in disc:
                        X[xs] = pending[xs]
                Y_inst = sample(ta, X, None if no_inputs else ufun(ta), k, pending)
                if delays:  # the instant's outputs are not the applied ones
                    holds.after(ta, previous)
                    Y_inst = None
                elif not (uniform or eng._all_run_at(k)):
                    Y_inst = None
        X = stepper(a, b, X, Y_inst)
    return stepper.result()


def _segment(
    eng: StackedSystem, t: np.ndarray, x0: np.ndarray, ufun: Callable, solver: Solver,
    guard: _Guard, record: _Outputs | None = None,
) -> np.ndarray:
    """Integrate the continuous states over the output times ``t``; states (n, [N,] nt).

    ``record``, if given, is advanced as the states at the output times become
    final (the outputs are evaluated there as the run goes).

    ``x0`` (n, N) is a stack (of one sample, too: the per-sample BDF then runs
    it as it runs any chunk); (n,) a single run. Right-hand sides that are not
    finite are caught per sample (:class:`_Watch`): at the initial state, at a
    fresh Jacobian (from which BDF and Radau can only collapse their step),
    and named when the solver fails.
    """
    n, N = eng.nstates, eng.nsamples
    if x0.ndim == 2 and solver.per_sample_bdf() \
            and _own_clocks(eng, float(t[0]), float(t[-1]), x0, ufun):
        return _sample_steps(eng, t, x0, ufun, solver, guard, record)
    if x0.ndim == 2 and N == 1:  # a stack of one in lock step: the single-sample route
        states = _segment(eng, t, x0[:, 0], ufun, solver, guard)[:, None, :]
        if record is not None:
            record.advance(states, t.size)
        return states
    watch = _Watch(N, n, solver.method)
    first = watch.first
    if N == 1:
        rhs = eng.compiled_rhs(1, derivatives_only=True)
        count = guard.count_only
        direct = _tape_fun(eng, rhs, count, watch) if COMPILED_DRIVERS else None
        if eng.ninputs:
            def fun(s: float, z: np.ndarray) -> np.ndarray:
                count(s)
                F = rhs(s, z, ufun(s), None)
                if first:
                    watch.initial(s, F)
                return F
        else:
            def fun(s: float, z: np.ndarray) -> np.ndarray:
                count(s)
                F = rhs(s, z, None, None)
                if first:
                    watch.initial(s, F)
                return F
        fun = direct or fun
    else:
        def fun(s: float, z: np.ndarray) -> np.ndarray:
            guard.count_only(s)
            F = eng.flat_rhs(s, z, ufun(s))
            if first:
                watch.initial(s, F)
            elif not np.isfinite(F).all():
                watch.note(s, F)
            return F

    scale = guard.scale
    rtol, atol = solver.rtol, solver.atol
    per_sample = solver.error_norm == "sample" and N > 1
    if per_sample and (solver.method not in NORM_METHODS or not _norm.available()):
        # The solver's own RMS norm over all N*n components: sqrt(N) tighter
        # tolerances bound every single sample's RMS error by the requested one.
        rtol, atol = rtol / np.sqrt(N), atol / np.sqrt(N)
        per_sample = False
    kwargs: dict[str, Any] = {"rtol": rtol, "atol": atol}
    if solver.max_step is not None:
        kwargs["max_step"] = solver.max_step
    method: Any = getattr(scipy.integrate, solver.method)  # the OdeSolver class of that name
    if solver.method in SPARSE_METHODS and solver.jacobian == "engine":
        kwargs["jac"] = lambda s, z: eng.jacobian(s, z, ufun(s))
        kwargs["block_jac"] = lambda s, z: watch.jacobian(s, eng.jacobian_blocks(s, z, ufun(s)))
        kwargs["block_size"] = n
        method = BlockBDF if solver.method == "BDF" else BlockRadau
    elif solver.method in SPARSE_METHODS and N > 1:
        kwargs["jac_sparsity"] = eng.jac_sparsity()
    elif solver.method == "LSODA" and N > 1:
        kwargs["lband"] = kwargs["uband"] = n - 1
    tracker = _norm.NormTracker(N, n)
    z0 = eng.flatten(x0)
    states = np.empty(x0.shape + (t.size,))  # written in place: no reshaped copy at the end
    advance = None if record is None else (lambda j: record.advance(states, j))
    if per_sample:
        with _norm.per_sample_norm(tracker):
            y, message = _steps(method, fun, t, z0, kwargs, scale, watch.accepted, states,
                                advance)
    else:
        y, message = _steps(method, fun, t, z0, kwargs, scale, watch.accepted, states, advance)
    if isinstance(message, float):  # the state left the divergence bound at an accepted step
        zf = y.reshape(N, n)
        finite = np.all(np.isfinite(zf), axis=1)
        bad = np.flatnonzero(~finite).tolist() if not np.all(finite) else \
            [int(np.argmax(np.max(np.abs(zf), axis=1)))]
        raise _diverged(solver.method, scale, message, bad, bool(np.all(finite)))
    if message is not None:
        if watch.samples:
            bad = watch.samples
            which = (f"; the right-hand side became non-finite in local sample(s) {bad} "
                     f"(last at t = {watch.time:.6g})")
        else:
            worst = tracker.worst()
            bad = [] if worst is None else [worst]
            which = "" if N == 1 else (
                f"; largest error estimate in local sample(s) {bad}" if bad else
                "; the failing sample is not known (no per-sample error estimate yet)")
        raise EnsembleSimulationError(
            f"solve_ivp ({solver.method}) failed near t = {guard.last_t:.6g}: {message}{which}",
            bad, guard.last_t, [],
        )
    return states


class _Watch:
    """Right-hand sides and Jacobians of a scipy run that are not finite, by sample.

    ``initial`` checks the first call (scipy's solvers evaluate the initial
    state first): a sample whose right-hand side is not finite there cannot
    start, and scipy would step on a step size that is not a number until the
    budget ran out. ``jacobian`` checks every Jacobian after the initial one:
    BDF and Radau compute one only after a failed Newton iteration and keep it
    for the rest of the step, so a sample whose fresh Jacobian is not finite
    can only halve the step of the whole stack until it collapses; the run
    stops there at once. ``note`` records the samples of any other call (a
    trial point may be outside the right-hand side's domain, and scipy
    rejects it), cleared at each accepted step, to name them if the solver
    then fails.
    """

    def __init__(self, nsamples: int, nstates: int, method: str) -> None:
        self.nsamples, self.nstates, self.method = nsamples, nstates, method
        self.first = [True]  # truthy until the first call has been checked
        self.jacobians = 0
        self.samples: list[int] = []
        self.time = 0.0

    def _bad(self, F: np.ndarray) -> list[int]:
        rows = np.reshape(F, (self.nsamples, -1))
        return np.flatnonzero(~np.all(np.isfinite(rows), axis=1)).tolist()

    def initial(self, s: float, F: np.ndarray) -> None:
        """Check the first call (the initial state)."""
        self.first.clear()
        if not np.isfinite(F).all():
            raise _nonfinite(self.method, s, self._bad(F), None)

    def note(self, s: float, F: np.ndarray) -> None:
        """Record a later call whose result is not finite somewhere."""
        self.samples, self.time = self._bad(F), s

    def accepted(self) -> None:
        """An accepted step: the recorded trial points did not stop the solver."""
        self.samples = []

    def jacobian(self, s: float, B: np.ndarray) -> np.ndarray:
        """Pass the Jacobian blocks (n, n, N) on; raise if a fresh one is not finite."""
        self.jacobians += 1
        if self.jacobians > 1 and not np.isfinite(B).all():
            bad = np.flatnonzero(~np.all(np.isfinite(B), axis=(0, 1))).tolist()
            raise _nonfinite(self.method, s, bad, np.nan)
        return B


def _nonfinite(method: str, at: float, bad: list[int],
               since: float | None) -> EnsembleSimulationError:
    """The error of a run whose right-hand side became non-finite in samples ``bad``.

    ``since`` is None at the initial state; else the sample's last accepted
    time (NaN when not known, in lock step): the right-hand side's Jacobian
    at a trial point at ``at`` is not finite, from which the step can only
    collapse.
    """
    if since is None:
        where = f"at the initial state, t = {at:.6g} (method={method})"
    else:
        last = "" if since != since else f", the sample's last accepted time {since:.6g}"
        where = (f"near t = {at:.6g} (method={method}: its Jacobian there is not finite, "
                 f"from which the step can only collapse{last})")
    return EnsembleSimulationError(
        f"the right-hand side became non-finite {where} in local sample(s) {bad}", bad, at, [])


def _diverged(method: str, scale: float, at: float, bad: list[int],
              finite: bool) -> EnsembleSimulationError:
    """The error of a run whose accepted state left the divergence bound at ``at``."""
    if not finite:
        return EnsembleSimulationError(
            f"simulation became non-finite at t = {at:.6g} (method={method}) in "
            f"local sample(s) {bad}", bad, at, [],
        )
    return EnsembleSimulationError(
        f"simulation diverged: |x| exceeded {scale:.3g} at t = {at:.6g} "
        f"(method={method}) in local sample(s) {bad}", bad, at, [],
    )


def _own_clocks(eng: StackedSystem, t0: float, tf: float, x0: np.ndarray,
                ufun: Callable) -> bool:
    """Whether the blocks take one time per sample (``t`` an (N,) array), elementwise.

    The right-hand side at N distinct times spread over [t0, tf] is compared
    with its evaluation at each of four of those times given alone; a block
    that cannot take an array ``t`` (it branches on it, or calls
    ``float(t)``) or treats it other than elementwise fails the test. The
    answer is kept with the bound engine.
    """
    cache = eng._plan_cache
    if "own_clocks" not in cache:
        N = eng.nsamples
        ts = t0 + (tf - t0) * np.linspace(0.0, 1.0, N)
        rhs = eng.compiled_rhs(2, True)
        try:
            with np.errstate(all="ignore"):
                F = np.asarray(rhs(ts, x0, ufun(ts), None))
                ok = F.shape == x0.shape
                for k in sorted({0, N // 3, (2 * N) // 3, N - 1}) if ok else ():
                    ref = rhs(float(ts[k]), x0, ufun(float(ts[k])), None)[:, k]
                    ok = ok and bool(np.allclose(F[:, k], ref, rtol=1e-12, atol=1e-300))
        except Exception:  # noqa: BLE001 - any block that cannot take an array t
            ok = False
        cache["own_clocks"] = ok
    return cache["own_clocks"]


def _sample_steps(
    eng: StackedSystem, t: np.ndarray, x0: np.ndarray, ufun: Callable, solver: Solver,
    guard: _Guard, record: _Outputs | None = None,
) -> np.ndarray:
    """BDF with a step size per sample (:mod:`._sample_bdf`); states (n, N, nt)."""
    rhs = eng.compiled_rhs(2, True)
    per_call = guard.per_call

    def fun(s: np.ndarray, X: np.ndarray) -> np.ndarray:
        guard.count += per_call
        if guard.count > guard.limit:  # the earliest sample's time names where it stopped
            guard.count_only(float(s.min()), 0)
        return rhs(s, X, ufun(s), None)

    def jac(s: np.ndarray, X: np.ndarray, F: np.ndarray) -> np.ndarray:
        guard.count_only(float(s.min()), eng.nstates)
        return eng.state_jacobian(s, X, ufun(s), F)

    max_step = np.inf if solver.max_step is None else float(solver.max_step)
    tape = _bdf_tape(eng, rhs, ufun, guard, record) if COMPILED_DRIVERS else None
    try:
        return _sample_bdf.solve(fun, jac, t, np.array(x0, dtype=float), rtol=solver.rtol,
                                 atol=solver.atol, max_step=max_step, blowup=guard.scale,
                                 record=None if record is None else record.advance, tape=tape)
    except _sample_bdf.Budget as err:
        raise guard.exhausted(err.time) from None
    except _sample_bdf.Diverged as err:
        raise _diverged(solver.method, guard.scale, err.time, err.samples, err.finite) from None
    except _sample_bdf.NonFinite as err:
        raise _nonfinite(solver.method, err.time, err.samples,
                         None if err.time == err.since else err.since) from None
    except _sample_bdf.StepFailure as err:
        raise EnsembleSimulationError(
            f"solve_ivp ({solver.method}) failed near t = {err.time:.6g}: {err}; the step "
            f"collapsed in local sample(s) {err.samples}", err.samples, err.time, [],
        ) from None


def _bdf_tape(eng: StackedSystem, rhs: Callable, ufun: Callable, guard: _Guard,
              record: _Outputs | None) -> Any:
    """The per-sample BDF's right-hand side as a tape (:class:`._compiled_bdf.TapeRHS`), or
    None when it is the numpy plan (or the inputs are not the driver's interpolation)."""
    fz = getattr(rhs, "fz", None)
    N = eng.nsamples
    if fz is None or (not fz.free and fz.P.shape[1] != N):
        return None
    tape = fz.tape
    if eng.ninputs:
        table = getattr(ufun, "table", None)
        if table is None:
            return None
        times, inputs = table
    else:
        times, inputs = np.zeros(2), np.zeros((0, 2))
    H = _held(fz, N)
    if H is None:
        return None
    return _compiled_bdf.TapeRHS(
        tape.code, tape.consts, H, fz.P, times, inputs, tape.scratch(N), np.empty((tape.ny, N)),
        guard, 1 if record is None else record.m, _compiled_bdf.kernel())


def _tape_fun(eng: StackedSystem, rhs: Callable, count: Callable[[float], None],
              watch: _Watch) -> Callable | None:
    """A single run's right-hand side ``fun(s, z)`` for scipy's solvers that calls the tape's
    VM directly (what the fused wrapper does, without its checks of shapes and layouts on
    every call), or None when ``rhs`` is not a tape or the loop has external inputs."""
    fz = getattr(rhs, "fz", None)
    if fz is None or eng.ninputs or fz.P.shape[1] != 1:
        return None
    _tape.load()
    evaluate = _tape.evaluate
    tape, n, H = fz.tape, eng.nstates, _held(fz, 1)
    if H is None:
        return None
    code, consts, P = tape.code, tape.consts, fz.P
    R, Y, E = tape.scratch(1), np.empty((tape.ny, 1)), _NO_Y
    first = watch.first

    def fun(s: float, z: np.ndarray) -> np.ndarray:
        count(s)
        if not (z.flags.c_contiguous and z.flags.writeable and z.dtype.char == "d"):
            F = rhs(s, z, None, None)
        else:
            F = np.empty(n)
            evaluate(code, consts, float(s), _NO_T, z.reshape(n, 1), E, H, P, F.reshape(n, 1),
                     Y, R)
        if first:
            watch.initial(s, F)
        return F

    return fun


_NO_T = np.zeros(0)


def _steps(
    method: Any, fun: Callable, t: np.ndarray, z0: np.ndarray, options: dict[str, Any],
    scale: float, accepted: Callable[[], None] | None = None, out: np.ndarray | None = None,
    advance: Callable[[int], None] | None = None,
) -> tuple[np.ndarray, str | float | None]:
    """Step a scipy ``OdeSolver`` over ``t`` as ``solve_ivp(..., t_eval=t)`` does.

    The states at the output times come from the solver's dense output of
    each step that contains them, as in ``solve_ivp``. Every accepted step is
    checked against the divergence bound (|x| < ``scale``, which NaN fails):
    one comparison per step instead of ``solve_ivp``'s event machinery;
    ``accepted()``, if given, is called after each accepted step.

    ``out``, if given, receives the states: (size, nt), or (n, N, nt) for the
    flat sample-major state of N samples of n states (size = N*n);
    ``advance(j)``, if given, is called when the states of the first j output
    times are in it.

    Returns
    -------
    (ndarray, message)
        The states (``out``, or a new (size, nt) array), and None on success,
        the solver's failure message, or the time (float) of the accepted
        step at which the state left the bound (then the array is that
        state, flat).
    """
    solver = method(fun, float(t[0]), z0, float(t[-1]), vectorized=False, **options)
    try:
        ys = np.empty((z0.size, t.size)) if out is None else out
        stacked = ys.ndim == 3
        ys[..., 0] = z0.reshape(ys.shape[1], ys.shape[0]).T if stacked else z0
        i = 1
        nt = t.size
        step, searchsorted = solver.step, np.searchsorted
        floor = STEP_FLOOR * (float(t[-1]) - float(t[0]))
        small, t_prev = 0, solver.t
        while solver.status == "running":
            message = step()
            if solver.status == "failed":
                return ys, message or "step failed"
            if solver.t - t_prev <= floor and solver.status == "running":
                small += 1
                if small >= SMALL_STEPS:
                    return ys, (
                        f"the step size fell to {solver.t - t_prev:.3g} at t = {solver.t:.6g} "
                        f"of [{t[0]:.6g}, {t[-1]:.6g}], at or below the floor of {floor:.3g} "
                        f"({STEP_FLOOR:g} of the time span), {SMALL_STEPS} steps in a row, with "
                        f"max |x| = {np.abs(solver.y).max():.3g} (at the start "
                        f"{np.abs(z0).max(initial=0.0):.3g})")
            else:
                small = 0
            t_prev = solver.t
            y = solver.y
            if not np.abs(y).max() < scale:
                return y, float(solver.t)
            if accepted is not None:
                accepted()
            j = int(searchsorted(t, solver.t, side="right"))
            if j > i:
                dense = solver.dense_output()(t[i:j]).reshape(z0.size, j - i)
                if stacked:  # rows k*n + r -> [r, k]
                    ys[:, :, i:j] = dense.reshape(ys.shape[1], ys.shape[0], j - i).transpose(
                        1, 0, 2)
                else:
                    ys[:, i:j] = dense
                i = j
                if advance is not None:
                    advance(j)
        if i < nt:
            return ys, f"integration stopped at t = {solver.t:.6g} before the last output time"
        return ys, None
    finally:
        # scipy's solvers are reference cycles (their wrapped fun refers back to them), freed
        # only by the cyclic GC; drop what they hold now, so memory stays flat chunk by chunk.
        solver.__dict__.clear()


def _serialise(chunk: Run, executor: Executor | None) -> Run | bytes:
    """Chunks for other processes travel as cloudpickle bytes (blocks are closures)."""
    if executor is None or isinstance(executor, ThreadPoolExecutor):
        return chunk
    try:
        import cloudpickle
    except ImportError:
        try:
            return pickle.dumps(chunk)
        except (pickle.PicklingError, AttributeError, TypeError) as err:
            raise TypeError(
                f"cannot send the system to {type(executor).__name__}: {err}. Blocks built "
                "by factory functions are closures, which need cloudpickle (pip install "
                "'robustpi[dask]' brings it), or use a ThreadPoolExecutor"
            ) from err
    return cloudpickle.dumps(chunk)


def _progress(total: int, show: bool | None, desc: str) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, disable=not (show if show is not None else total > 200),
                desc=desc, unit="sample", leave=False, mininterval=0.5)


def run(
    chunks: list[Run], executor: Executor | None, progress: bool | None, desc: str,
    samples: dict[str, np.ndarray], fixed: dict[str, Any], N: int,
) -> EnsembleResponse:
    """Integrate the chunks (serially or on ``executor``) and join them.

    The progress bar counts samples (each chunk advances it by its size), with
    tqdm's rate and ETA. Each chunk's traces are copied into the joined
    arrays as it arrives and then dropped (:class:`_Join`).
    """
    bar = _progress(N, progress, desc)
    join = _Join(len(chunks), samples, fixed, N)
    try:
        if executor is None:
            for c in chunks:
                join.add(c.offset, c.execute())
                bar.update(c.x0.shape[1])
        else:
            futures = [executor.submit(_execute, _serialise(c, executor)) for c in chunks]
            for k, c in enumerate(chunks):
                part = futures[k].result()
                futures[k] = None  # a future holds its result: drop it once joined
                join.add(c.offset, part)
                bar.update(c.x0.shape[1])
    finally:
        bar.close()
    return join.result()


class _Join:
    """The chunks' responses joined into one, their traces written into arrays of the whole run.

    A run of one chunk is that chunk's response. Otherwise the joined arrays
    are allocated when the first chunk arrives and each chunk's traces are
    copied into their columns (no concatenation of all chunks at the end), so
    a run's peak memory is its result and one chunk.
    """

    def __init__(self, nchunks: int, samples: dict[str, np.ndarray], fixed: dict, N: int
                 ) -> None:
        self.nchunks, self.samples, self.fixed, self.N = nchunks, samples, fixed, N
        self.first: EnsembleResponse | None = None
        self.y = self.x = None
        self.metrics: dict[str, list[np.ndarray]] = {}

    def add(self, offset: int, part: EnsembleResponse) -> None:
        """Take the response of the chunk whose first sample is ``offset``."""
        for k, v in part.metrics.items():
            self.metrics.setdefault(k, []).append(v)
        if self.first is None:
            self.first = part
            if self.nchunks == 1 or not part.kept_traces:
                return
            self.y = np.empty(part.y.shape[:1] + (self.N,) + part.y.shape[2:])
            self.x = np.empty(part.x.shape[:1] + (self.N,) + part.x.shape[2:])
        if part.kept_traces and self.y is not None:
            n = part.nsamples
            self.y[:, offset:offset + n] = part.y
            self.x[:, offset:offset + n] = part.x
            if part is self.first:  # keep only what the joined response needs of it
                part.y = part.x = None

    def result(self) -> EnsembleResponse:
        """The joined response."""
        first = self.first
        assert first is not None
        if self.nchunks == 1:
            first.samples = self.samples
            return first
        metrics = {k: np.concatenate(v) for k, v in self.metrics.items()}
        if not first.kept_traces:
            return EnsembleResponse(
                first.time, None, None, None, self.samples, self.fixed, first.output_labels,
                first.state_labels, first.input_labels, first.sysname, metrics=metrics,
                nsamples=self.N,
            )
        return EnsembleResponse(
            first.time, self.y, self.x, None if first.u is None else first.u[:, 0, :],
            self.samples, self.fixed, first.output_labels, first.state_labels,
            first.input_labels, first.sysname, metrics=metrics, nsamples=self.N,
        )
