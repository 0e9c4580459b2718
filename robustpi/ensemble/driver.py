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
* fixed step: classical RK4 or forward Euler (one kernel, :func:`_fixed_run`),
  for discontinuous (sign-based) loops;
* sampled data: when the system contains discrete-time blocks, the
  continuous part is integrated between sample instants with either of the
  above, and at each instant the discrete blocks run once
  (:meth:`StackedSystem.sample`), all N samples sharing the instants.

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

from . import _norm, _sample_bdf
from ._block import BlockBDF, BlockRadau
from .engine import EnsembleSimulationError, StackedSystem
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
    """Integrate the bound engine; (states, outputs), each (n, N, ntimes) or (n, ntimes)."""
    guard = _Guard(eng, x0, solver, t)
    if solver.method in FIXED_METHODS:
        return _fixed_run(eng, t, x0, ufun, solver, guard)
    if not eng.hybrid:
        states = _segment(eng, t, x0, ufun, solver, guard)
        return states, outputs_along(eng, t, states, ufun)
    return _hybrid(eng, t, x0, ufun, solver, guard)


def outputs_along(
    eng: StackedSystem, t: np.ndarray, states: np.ndarray, ufun: Callable
) -> np.ndarray:
    """System outputs at every output time, (noutputs, [N,] ntimes).

    The output functions are evaluated once for all times, with time as one
    more trailing sample axis (``t`` an array, the params repeated per time),
    when the blocks broadcast over it; three times are checked against the
    per-time evaluation. A block that cannot take an array ``t`` (it branches
    on it, say) makes this fall back to one evaluation per time.
    """
    nt = t.size
    single = states.ndim == 2
    N = 1 if single else states.shape[1]

    def per_time() -> np.ndarray:
        out = np.empty((eng.noutputs,) + states.shape[1:-1] + (nt,))
        for j in range(nt):
            out[..., j] = eng.outputs(t[j], states[..., j], ufun(t[j]))
        return out

    if nt < 4 or eng.hybrid:
        return per_time()
    X = states.reshape(eng.nstates, N * nt)  # sample-major: column k*nt + j
    tt = np.tile(t, N)
    params = {k: (np.repeat(v, nt) if np.ndim(v) == 1 else v) for k, v in eng.params.items()}
    E = None
    if eng.ninputs:
        E = np.tile(np.concatenate([ufun(tj) for tj in t], axis=1), (1, N))
    try:
        with np.errstate(all="ignore"):
            veng = eng.bind(params, N * nt)
            Y = np.asarray(veng.outputs(tt, X, E), dtype=float)
        if Y.shape != (eng.noutputs, N * nt):
            return per_time()
        Y = Y.reshape(eng.noutputs, N, nt)
        for j in (0, nt // 2, nt - 1):
            ref = eng.outputs(t[j], states[..., j], ufun(t[j]))
            got = Y[:, 0, j] if single else Y[:, :, j]
            if not np.allclose(got, ref, rtol=1e-12, atol=1e-300, equal_nan=False):
                return per_time()
    except Exception:  # noqa: BLE001 - any block that cannot take an array t
        return per_time()
    return Y[:, 0, :] if single else Y


def _event_grid(t: np.ndarray, Ts: float | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Output times merged with the sample instants t0 + k*Ts.

    Returns the grid, the instant number at each grid point (-1 if none) and
    the output index at each grid point (-1 if none). An instant within
    1e-9*Ts of an output time is that output time.
    """
    if Ts is None:
        return t, np.full(t.size, -1), np.arange(t.size)
    t0, tf = float(t[0]), float(t[-1])
    K = int(np.floor((tf - t0) / Ts + 1e-9))
    inst = t0 + Ts * np.arange(K + 1)
    tol = 1e-9 * Ts
    pos = np.searchsorted(t, inst - tol)
    near = (pos < t.size) & (np.abs(t[np.minimum(pos, t.size - 1)] - inst) <= tol)
    grid = np.union1d(t, inst[~near])
    instant = np.full(grid.size, -1)
    instant[np.searchsorted(grid, np.where(near, t[np.minimum(pos, t.size - 1)], inst))] = \
        np.arange(K + 1)
    output = np.full(grid.size, -1)
    output[np.searchsorted(grid, t)] = np.arange(t.size)
    return grid, instant, output


def _fixed_run(
    eng: StackedSystem, t: np.ndarray, x0: np.ndarray, ufun: Callable, solver: Solver,
    guard: _Guard,
) -> tuple[np.ndarray, np.ndarray]:
    """Fixed-step RK4 or Euler over the output times (and the sample instants).

    Each interval between grid points is split into equal steps no longer
    than ``solver.step``. Outputs are read off the first stage of each step
    (the block outputs the derivative evaluation computes anyway; at a
    sample instant where every discrete block runs, the block outputs of the
    instant, which are the same numbers). The inner stages evaluate only the
    block outputs the derivatives read. At a sample instant the discrete
    blocks run (:meth:`StackedSystem.sample`) before the step; their new
    states take effect at the next instant.
    """
    grid, instant, output = _event_grid(t, eng.Ts)
    shape = x0.shape
    # records in time-major buffers (one contiguous row per time), moved to the end axis below
    states_t = np.empty((t.size,) + shape)
    signals_t = np.empty((t.size, eng._ny) + shape[1:])
    X = np.array(x0, dtype=float)
    disc = eng._discrete_slices
    pending = np.array(X) if disc else None
    started = False
    rk4 = solver.method == "RK4"
    h_max = solver.step
    scale = guard.scale
    calls_per_step = 4 if rk4 else 1
    per_call = guard.per_call * calls_per_step
    has_e = eng.ninputs > 0
    E_t = np.zeros((t.size, eng.ninputs) + shape[1:]) if has_e else None
    single = X.ndim == 1

    def check(at: float, h: float) -> None:
        if not np.all(np.abs(X) < scale):  # NaN fails this test too
            cols = X.reshape(X.shape[0], -1)
            bad = np.flatnonzero(~np.all(np.abs(cols) < scale, axis=0)).tolist()
            what = "became non-finite" if not np.all(np.isfinite(X)) else \
                f"diverged: |x| exceeded {scale:.3g}"
            raise EnsembleSimulationError(
                f"simulation {what} at t = {at:.6g} ({solver.method}, step {h:.3g}) in local "
                f"sample(s) {bad}", bad, at, [],
            )

    rhs = eng.compiled_rhs(X.ndim)
    stage = eng.compiled_rhs(X.ndim, derivatives_only=True)
    sample = eng.compiled_sample(X.ndim) if eng.hybrid else None
    all_run = eng._all_run_at
    uniform = all(m == 1 for m in eng._every.values())  # every discrete block at every instant
    last = grid.size - 1
    grid_l, instant_l, output_l = grid.tolist(), instant.tolist(), output.tolist()
    no_inputs = not has_e
    e = e2 = e4 = None
    for g in range(grid.size):
        tg = grid_l[g]
        k_inst = instant_l[g]
        Y_inst = None
        if k_inst >= 0:
            if started:
                for xs in disc:
                    X[xs] = pending[xs]
            started = True
            Y_inst = sample(tg, X, None if no_inputs else ufun(tg), k_inst, pending)
            if not (uniform or all_run(k_inst)):
                Y_inst = None
        i_out = output_l[g]
        if g == last:
            if i_out >= 0:
                e = None if no_inputs else ufun(tg)
                Y, _ = eng.signals(tg, X, e)
                states_t[i_out] = X
                signals_t[i_out] = Y
                if has_e:
                    E_t[i_out] = e.reshape(-1) if single else e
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
                if Y_inst is None:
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
            check(grid_l[g + 1], h)
    check(grid_l[-1], h_max)
    states = np.ascontiguousarray(np.moveaxis(states_t, 0, -1))
    signals = np.moveaxis(signals_t, 0, -1)
    outputs = np.einsum("ij,j...->i...", eng._out_y, signals)
    if has_e:
        outputs += np.einsum("ij,j...->i...", eng._out_e, np.moveaxis(E_t, 0, -1))
    return states, outputs


def _hybrid(
    eng: StackedSystem, t: np.ndarray, x0: np.ndarray, ufun: Callable, solver: Solver,
    guard: _Guard,
) -> tuple[np.ndarray, np.ndarray]:
    """Sampled-data integration with an adaptive method between the sample instants.

    The same event grid (:func:`_event_grid`) and the same generated sample
    function (:meth:`StackedSystem.compiled_sample`) as :func:`_fixed_run`:
    at each instant t_k the discrete blocks run and hold their outputs y_k
    on [t_k, t_k+1) (zero-order hold) while the continuous states are
    integrated over the grid points of the interval; at t_k+1 the discrete
    states take x_k+1 and the blocks run again. Only the stepping between
    instants differs (one :func:`_segment` per interval).
    """
    grid, instant, output = _event_grid(t, eng.Ts)
    states = np.empty(x0.shape + (t.size,))
    outputs = np.empty((eng.noutputs,) + x0.shape[1:] + (t.size,))
    X = np.array(x0, dtype=float)
    pending = np.array(X)
    disc = eng._discrete_slices
    sample = eng.compiled_sample(X.ndim)
    no_inputs = eng.ninputs == 0
    starts = np.flatnonzero(instant >= 0).tolist()  # grid index of every instant
    ends = starts[1:] + [grid.size - 1]
    last = grid.size - 1

    def record(g: int, Xg: np.ndarray) -> None:
        i = int(output[g])
        if i >= 0:
            states[..., i] = Xg
            outputs[..., i] = eng.outputs(float(grid[g]), Xg, ufun(float(grid[g])))

    for a, b in zip(starts, ends, strict=True):
        ta = float(grid[a])
        if a > starts[0]:
            for xs in disc:
                X[xs] = pending[xs]
        sample(ta, X, None if no_inputs else ufun(ta), int(instant[a]), pending)
        if b == a:  # the final time is an instant: nothing to integrate
            record(a, X)
            break
        path = _segment(eng, grid[a:b + 1], X, ufun, solver, guard)
        for g in range(a, b + 1 if b == last else b):
            record(g, path[..., g - a])
        X = path[..., -1].copy()
        if not np.all(np.isfinite(X)):
            raise EnsembleSimulationError(
                f"sampled-data simulation became non-finite at t = {float(grid[b]):.6g} "
                f"(Ts = {float(eng.Ts):g})", [], float(grid[b]), [],
            )
    return states, outputs


def _segment(
    eng: StackedSystem, t: np.ndarray, x0: np.ndarray, ufun: Callable, solver: Solver,
    guard: _Guard,
) -> np.ndarray:
    """Integrate the continuous states over the output times ``t``; states (n, [N,] nt).

    ``x0`` (n, N) is a stack (of one sample, too: the per-sample BDF then runs
    it as it runs any chunk); (n,) a single run. Right-hand sides that are not
    finite are caught per sample (:class:`_Watch`): at the initial state, at a
    fresh Jacobian (from which BDF and Radau can only collapse their step),
    and named when the solver fails.
    """
    n, N = eng.nstates, eng.nsamples
    if x0.ndim == 2 and solver.per_sample_bdf() \
            and _own_clocks(eng, float(t[0]), float(t[-1]), x0, ufun):
        return _sample_steps(eng, t, x0, ufun, solver, guard)
    if x0.ndim == 2 and N == 1:  # a stack of one in lock step: the single-sample route
        return _segment(eng, t, x0[:, 0], ufun, solver, guard)[:, None, :]
    watch = _Watch(N, n, solver.method)
    first = watch.first
    if N == 1:
        rhs = eng.compiled_rhs(1, derivatives_only=True)
        count = guard.count_only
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
    if per_sample:
        with _norm.per_sample_norm(tracker):
            y, message = _steps(method, fun, t, z0, kwargs, scale, watch.accepted)
    else:
        y, message = _steps(method, fun, t, z0, kwargs, scale, watch.accepted)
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
    if N == 1:
        return y
    return y.reshape(N, n, t.size).transpose(1, 0, 2)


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
    guard: _Guard,
) -> np.ndarray:
    """BDF with a step size per sample (:mod:`._sample_bdf`); states (n, N, nt)."""
    rhs = eng.compiled_rhs(2, True)
    count = guard.count_only

    def fun(s: np.ndarray, X: np.ndarray) -> np.ndarray:
        count(float(s.min()))
        return rhs(s, X, ufun(s), None)

    def jac(s: np.ndarray, X: np.ndarray, F: np.ndarray) -> np.ndarray:
        count(float(s.min()), eng.nstates)
        return eng.state_jacobian(s, X, ufun(s), F)

    max_step = np.inf if solver.max_step is None else float(solver.max_step)
    try:
        return _sample_bdf.solve(fun, jac, t, np.array(x0, dtype=float), rtol=solver.rtol,
                                 atol=solver.atol, max_step=max_step, blowup=guard.scale)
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


def _steps(
    method: Any, fun: Callable, t: np.ndarray, z0: np.ndarray, options: dict[str, Any],
    scale: float, accepted: Callable[[], None] | None = None,
) -> tuple[np.ndarray, str | float | None]:
    """Step a scipy ``OdeSolver`` over ``t`` as ``solve_ivp(..., t_eval=t)`` does.

    The states at the output times come from the solver's dense output of
    each step that contains them, as in ``solve_ivp``. Every accepted step is
    checked against the divergence bound (|x| < ``scale``, which NaN fails):
    one comparison per step instead of ``solve_ivp``'s event machinery;
    ``accepted()``, if given, is called after each accepted step.

    Returns
    -------
    (ndarray, message)
        The states (size, nt), and None on success, the solver's failure
        message, or the time (float) of the accepted step at which the
        state left the bound (then the array is that state).
    """
    solver = method(fun, float(t[0]), z0, float(t[-1]), vectorized=False, **options)
    try:
        ys = np.empty((z0.size, t.size))
        ys[:, 0] = z0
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
                ys[:, i:j] = solver.dense_output()(t[i:j]).reshape(z0.size, j - i)
                i = j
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
    tqdm's rate and ETA.
    """
    bar = _progress(N, progress, desc)
    try:
        parts = []
        if executor is None:
            for c in chunks:
                parts.append(c.execute())
                bar.update(c.x0.shape[1])
        else:
            futures = [executor.submit(_execute, _serialise(c, executor)) for c in chunks]
            for c, f in zip(chunks, futures, strict=True):
                parts.append(f.result())
                bar.update(c.x0.shape[1])
    finally:
        bar.close()
    return _combine(parts, samples, fixed, N)


def _combine(
    parts: list[EnsembleResponse], samples: dict[str, np.ndarray], fixed: dict, N: int
) -> EnsembleResponse:
    first = parts[0]
    if len(parts) == 1:
        first.samples = samples
        return first
    metrics = {k: np.concatenate([p.metrics[k] for p in parts]) for k in first.metrics}
    if not first.kept_traces:
        return EnsembleResponse(
            first.time, None, None, None, samples, fixed, first.output_labels,
            first.state_labels, first.input_labels, first.sysname, metrics=metrics, nsamples=N,
        )
    return EnsembleResponse(
        first.time,
        np.concatenate([p.y for p in parts], axis=1),
        np.concatenate([p.x for p in parts], axis=1),
        None if first.u is None else first.u[:, 0, :],
        samples, fixed, first.output_labels, first.state_labels,
        first.input_labels, first.sysname, metrics=metrics, nsamples=N,
    )
