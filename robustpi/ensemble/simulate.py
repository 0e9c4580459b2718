"""Ensemble simulation: N parameter samples of one system in one stacked integration.

The stacked system (:mod:`robustpi.ensemble.engine`) is integrated by
:func:`scipy.integrate.solve_ivp` (BDF and Radau exploiting the block-diagonal
Jacobian, LSODA with the equivalent band) or by the fixed-step
:func:`robustpi.integrators.rk4`. Large ensembles run in chunks, serially
or on any :class:`concurrent.futures.Executor`, keeping full traces,
decimated traces or only per-sample metrics.
"""

from __future__ import annotations

import pickle
from collections.abc import Callable, Mapping
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.integrate

from ..integrators import rk4
from . import _norm
from ._block import BlockBDF, BlockRadau
from .engine import EnsembleSimulationError, StackedSystem
from .response import EnsembleResponse

__all__ = ["simulate", "Metrics"]

Metrics = Callable[[EnsembleResponse], Mapping[str, np.ndarray]]
"""Per-sample metrics of a (chunk) response: ``{name: array of shape (N,)}``."""

_SPARSE_METHODS = ("BDF", "Radau")
_NORM_METHODS = ("BDF", "Radau", "RK45", "RK23")
_METHODS = _NORM_METHODS + ("LSODA", "DOP853", "RK4")


@dataclass
class _Solver:
    method: str
    rtol: float
    atol: float
    max_step: float | None
    step: float | None
    error_norm: str
    jacobian: str = "engine"


@dataclass
class _Chunk:
    """One chunk of the ensemble: everything needed to integrate it anywhere."""

    engine: StackedSystem
    timepts: np.ndarray
    x0: np.ndarray
    samples: dict[str, np.ndarray]
    params: dict[str, Any]
    inputs: np.ndarray
    solver: _Solver
    keep: str | int
    metrics: Metrics | None
    offset: int

    def run(self) -> EnsembleResponse:
        n = self.x0.shape[1]
        eng = self.engine.bind(self.params | self.samples, n)
        t = self.timepts
        ufun = _input_function(t, self.inputs) if eng.ninputs else (lambda s: None)
        try:
            states = _integrate(eng, t, self.x0, ufun, self.solver)
        except EnsembleSimulationError as err:
            raise self._globalise(err) from None
        outputs = np.empty((eng.noutputs, n, t.size))
        for j, tj in enumerate(t):
            outputs[:, :, j] = eng.outputs(tj, states[:, :, j], ufun(tj))
        full = EnsembleResponse(
            t, outputs, states, self.inputs, dict(self.samples), dict(self.params),
            eng.output_labels, eng.state_labels, eng.input_labels, eng.name, nsamples=n,
        )
        if self.metrics is not None:
            full.metrics = {k: np.asarray(v, dtype=float) for k, v in self.metrics(full).items()}
            for k, v in full.metrics.items():
                if v.shape != (n,):
                    raise ValueError(f"metric {k!r} has shape {v.shape}, expected ({n},)")
        if self.keep == "metrics":
            full.outputs = full.states = None
        elif isinstance(self.keep, int) and self.keep > 1:
            d = self.keep
            full.time, full.inputs = t[::d], self.inputs[:, ::d]
            full.outputs, full.states = outputs[:, :, ::d].copy(), states[:, :, ::d].copy()
        return full

    def _globalise(self, err: EnsembleSimulationError) -> EnsembleSimulationError:
        idx = [self.offset + k for k in err.samples]
        params = [
            {key: float(v[k]) for key, v in self.samples.items()} for k in err.samples
        ]
        msg = f"{err} (ensemble sample(s) {idx}, params {params})"
        return EnsembleSimulationError(msg, idx, err.time, params)


def _run_chunk(chunk: _Chunk | bytes) -> EnsembleResponse:
    if isinstance(chunk, bytes):
        chunk = pickle.loads(chunk)
    return chunk.run()


def _input_function(t: np.ndarray, U: np.ndarray) -> Callable[[float], np.ndarray]:
    """Linear interpolation of U (ninputs, ntimes) as python-control's ``ufun``."""

    def ufun(s: float) -> np.ndarray:
        idx = int(np.clip(np.searchsorted(t, s, side="left"), 1, len(t) - 1))
        dt = (s - t[idx - 1]) / (t[idx] - t[idx - 1])
        return (U[:, idx - 1] * (1.0 - dt) + U[:, idx] * dt)[:, None]

    return ufun


def _integrate(
    eng: StackedSystem, t: np.ndarray, x0: np.ndarray, ufun: Callable, solver: _Solver
) -> np.ndarray:
    """Integrate the bound engine; states (nstates, N, ntimes)."""
    n, N = eng.nstates, eng.nsamples
    last = {"t": float(t[0])}

    def check(s: float, dX: np.ndarray) -> None:
        if not np.all(np.isfinite(dX)):
            bad = np.flatnonzero(~np.all(np.isfinite(dX), axis=0)).tolist()
            raise EnsembleSimulationError(
                f"non-finite derivative at t = {s:.6g} in local sample(s) {bad}", bad, s, []
            )

    if solver.method == "RK4":
        if solver.step is None:
            raise ValueError("method='RK4' needs parameter 'step' (the fixed step size)")

        def fun_rk(s: float, X: np.ndarray) -> np.ndarray:
            dX = eng.derivatives(s, X, ufun(s))
            check(s, dX)
            return dX

        X = rk4(fun_rk, t, x0, solver.step)
        if not np.all(np.isfinite(X)):
            bad = np.flatnonzero(~np.all(np.isfinite(X), axis=(0, 2))).tolist()
            raise EnsembleSimulationError("RK4 solution became non-finite", bad, t[-1], [])
        return X

    def fun(s: float, z: np.ndarray) -> np.ndarray:
        last["t"] = s
        dz = eng.flat_rhs(s, z, ufun(s))
        check(s, dz.reshape(N, n).T)
        return dz

    rtol, atol = solver.rtol, solver.atol
    per_sample = solver.error_norm == "sample" and N > 1
    if per_sample and (solver.method not in _NORM_METHODS or not _norm.available()):
        # The solver's own RMS norm over all N*n components: sqrt(N) tighter
        # tolerances bound every single sample's RMS error by the requested one.
        rtol, atol = rtol / np.sqrt(N), atol / np.sqrt(N)
        per_sample = False
    kwargs: dict[str, Any] = {"rtol": rtol, "atol": atol, "t_eval": t}
    if solver.max_step is not None:
        kwargs["max_step"] = solver.max_step
    method: Any = solver.method
    if solver.method in _SPARSE_METHODS and solver.jacobian == "engine":
        kwargs["jac"] = lambda s, z: eng.jacobian(s, z, ufun(s))
        kwargs["block_size"] = n
        method = BlockBDF if solver.method == "BDF" else BlockRadau
    elif solver.method in _SPARSE_METHODS and N > 1:
        kwargs["jac_sparsity"] = eng.jac_sparsity()
    elif solver.method == "LSODA" and N > 1:
        kwargs["lband"] = kwargs["uband"] = n - 1
    tracker = _norm.NormTracker(N, n)
    if per_sample:
        with _norm.per_sample_norm(tracker):
            sol = scipy.integrate.solve_ivp(fun, (t[0], t[-1]), eng.flatten(x0),
                                            method=method, **kwargs)
    else:
        sol = scipy.integrate.solve_ivp(fun, (t[0], t[-1]), eng.flatten(x0),
                                        method=method, **kwargs)
    if sol.status != 0 or sol.y.shape[1] != t.size:
        worst = tracker.worst()
        bad = [] if worst is None else [worst]
        raise EnsembleSimulationError(
            f"solve_ivp ({solver.method}) failed near t = {last['t']:.6g}: {sol.message}; "
            f"largest error estimate in local sample(s) {bad}",
            bad, last["t"], [],
        )
    return sol.y.reshape(N, n, t.size).transpose(1, 0, 2)


def _parse_samples(samples: Mapping[str, Any] | None) -> tuple[dict[str, np.ndarray], int | None]:
    out: dict[str, np.ndarray] = {}
    size = None
    for key, value in (samples or {}).items():
        arr = np.asarray(value, dtype=float)
        if arr.ndim != 1:
            raise ValueError(
                f"samples[{key!r}] must be a 1-D array of N values, got shape {arr.shape}"
            )
        if size is not None and arr.size != size:
            raise ValueError(f"samples[{key!r}] has {arr.size} values, the others {size}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"samples[{key!r}] contains non-finite values")
        size = arr.size
        out[key] = arr
    return out, size


def _parse_x0(x0: Any, nstates: int, N: int | None) -> np.ndarray:
    arr = np.asarray(x0, dtype=float)
    if arr.ndim == 0:
        arr = np.full(nstates, float(arr))
    if arr.ndim == 1:
        if arr.size != nstates:
            raise ValueError(
                f"parameter 'initial_state' has {arr.size} values, the system {nstates} states"
            )
        return np.repeat(arr[:, None], N or 1, axis=1)
    if arr.ndim == 2 and arr.shape[0] == nstates and (N is None or arr.shape[1] == N):
        return arr.copy()
    raise ValueError(
        f"parameter 'initial_state' must have shape ({nstates},) or ({nstates}, N={N}), "
        f"got {arr.shape}"
    )


def _parse_inputs(u: Any, ninputs: int, ntimes: int) -> np.ndarray:
    arr = np.asarray(u, dtype=float)
    if arr.ndim == 0:
        return np.full((ninputs, ntimes), float(arr))
    if arr.shape == (ninputs,):
        return np.repeat(arr[:, None], ntimes, axis=1)
    if arr.shape == (ninputs, ntimes):
        return arr
    if ninputs == 1 and arr.shape == (ntimes,):
        return arr[None, :]
    raise ValueError(
        f"parameter 'inputs' must be a scalar, shape ({ninputs},) or ({ninputs}, {ntimes}); "
        f"got {arr.shape}"
    )


def _serialise(chunk: _Chunk, executor: Executor | None) -> _Chunk | bytes:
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

    return tqdm(total=total, disable=not (show if show is not None else total > 1),
                desc=desc, unit="chunk", leave=False)


def simulate(
    sys: Any,
    timepts: Any,
    samples: Mapping[str, Any] | None = None,
    *,
    initial_state: Any = 0.0,
    inputs: Any = 0.0,
    params: Mapping[str, Any] | None = None,
    method: str = "BDF",
    rtol: float = 1e-6,
    atol: float = 1e-9,
    max_step: float | None = None,
    step: float | None = None,
    error_norm: str = "sample",
    jacobian: str = "engine",
    chunk_size: int | None = None,
    keep: str | int = "all",
    metrics: Metrics | None = None,
    executor: Executor | None = None,
    progress: bool | None = None,
) -> EnsembleResponse:
    """Simulate N parameter samples of a system in one stacked integration.

    Sample k equals ``control.input_output_response(sys, timepts, inputs,
    initial_state[:, k], params=params | {key: samples[key][k]})`` within the
    integration tolerance.

    Parameters
    ----------
    sys : control.InterconnectedSystem, control.NonlinearIOSystem or StackedSystem
        Built from blocks whose functions broadcast over a trailing sample
        axis (all robustpi blocks do).
    timepts : array_like
        Increasing output times; the first is the initial time.
    samples : mapping of str to array (N,), optional
        Sampled parameter values, e.g. ``UncertainSet.sample(1000)``,
        ``.vertices()`` or ``.grid(n)``. Keys are params names
        (``"plant.a"``).
    initial_state : array_like, shape (nstates,) or (nstates, N)
        One initial state for every sample, or one per sample.
    inputs : array_like
        External inputs (scalar, (ninputs,) or (ninputs, ntimes)), the same
        for every sample and interpolated linearly as python-control does.
    params : mapping, optional
        Fixed parameter overrides for every sample.
    method : {"BDF", "Radau", "LSODA", "RK45", "RK23", "DOP853", "RK4"}, default "BDF"
        Integration method. BDF and Radau get the block-diagonal
        ``jac_sparsity``, LSODA the equivalent band. "RK4" is the fixed-step
        :func:`~robustpi.integrators.rk4` (needs ``step``), for
        discontinuous or sampled controllers.
    rtol, atol : float, default 1e-6 and 1e-9
        Tolerances, per sample (see ``error_norm``).
    max_step : float, optional
        Largest step of the adaptive methods.
    step : float, optional
        Fixed step of ``method="RK4"``.
    error_norm : {"sample", "stacked"}, default "sample"
        "sample" holds every sample to the error test a single-sample
        integration would apply (the max over samples of each sample's RMS
        error; for LSODA and DOP853, whose norm cannot be replaced, rtol and
        atol are divided by sqrt(N) instead). "stacked" is scipy's RMS over
        all components, under which one outlier sample counts 1/sqrt(N).
    jacobian : {"engine", "sparsity"}, default "engine"
        For BDF and Radau: the engine's block-diagonal finite-difference
        Jacobian (nstates + 1 stacked calls, :meth:`StackedSystem.jacobian`)
        with batched per-sample linear algebra (:mod:`robustpi.ensemble._block`),
        or scipy's own ``num_jac`` and sparse LU with the block-diagonal
        ``jac_sparsity``.
    chunk_size : int, optional
        Integrate at most this many samples at a time (default: all at once).
        Each chunk has its own step sequence, so the results agree with the
        unchunked run within tolerance and exactly with any other run with
        the same chunk size, serial or parallel.
    keep : "all", "metrics" or int, default "all"
        Keep full traces, only ``metrics`` (bounded memory), or traces
        decimated by this integer stride.
    metrics : callable, optional
        ``metrics(response) -> {name: (N,) array}``, computed per chunk on
        full-resolution traces; results in ``response.metrics``.
    executor : concurrent.futures.Executor, optional
        Runs the chunks (ThreadPoolExecutor, ProcessPoolExecutor or
        ``dask.distributed.Client.get_executor()``). Chunks are shipped with
        cloudpickle when it is installed (the ``dask`` extra brings it).
    progress : bool, optional
        Show a tqdm progress bar over chunks; by default when there is more
        than one chunk.

    Returns
    -------
    EnsembleResponse

    Raises
    ------
    EnsembleSimulationError
        If the integration fails; names the failing sample(s) and their params.
    ValueError
        On malformed samples, initial states, inputs or options (named).
    """
    eng = sys if isinstance(sys, StackedSystem) else StackedSystem(sys)
    t = np.asarray(timepts, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ValueError("parameter 'timepts' must be a finite, strictly increasing 1-D array")
    if method not in _METHODS:
        raise ValueError(f"parameter 'method' must be one of {_METHODS}, got {method!r}")
    if error_norm not in ("sample", "stacked"):
        raise ValueError(
            f"parameter 'error_norm' must be 'sample' or 'stacked', got {error_norm!r}"
        )
    for name, val in (("rtol", rtol), ("atol", atol)):
        if not (np.isfinite(val) and val > 0):
            raise ValueError(f"parameter '{name}' must be positive, got {val!r}")
    if not (keep in ("all", "metrics") or (isinstance(keep, int) and keep >= 1)):
        raise ValueError(f"parameter 'keep' must be 'all', 'metrics' or an int >= 1, got {keep!r}")
    if keep == "metrics" and metrics is None:
        raise ValueError("keep='metrics' needs parameter 'metrics'")
    samp, size = _parse_samples(samples)
    x0 = _parse_x0(initial_state, eng.nstates, size)
    N = x0.shape[1]
    fixed = dict(params or {})
    eng.bind(fixed | samp, N)  # validates the parameter names once, up front
    U = _parse_inputs(inputs, eng.ninputs, t.size)
    if jacobian not in ("engine", "sparsity"):
        raise ValueError(f"parameter 'jacobian' must be 'engine' or 'sparsity', got {jacobian!r}")
    solver = _Solver(method, float(rtol), float(atol), max_step, step, error_norm, jacobian)
    size_c = N if chunk_size is None else int(chunk_size)
    if size_c < 1:
        raise ValueError(f"parameter 'chunk_size' must be >= 1, got {chunk_size!r}")
    bounds = [(a, min(a + size_c, N)) for a in range(0, N, size_c)]
    chunks = [
        _Chunk(eng, t, x0[:, a:b], {k: v[a:b] for k, v in samp.items()}, fixed, U, solver,
               keep, metrics, a)
        for a, b in bounds
    ]
    bar = _progress(len(chunks), progress, f"ensemble {eng.name}")
    try:
        if executor is None:
            parts = []
            for c in chunks:
                parts.append(c.run())
                bar.update()
        else:
            futures = [executor.submit(_run_chunk, _serialise(c, executor)) for c in chunks]
            parts = []
            for f in futures:
                parts.append(f.result())
                bar.update()
    finally:
        bar.close()
    return _combine(parts, samp, fixed, N)


def _combine(
    parts: list[EnsembleResponse], samp: dict[str, np.ndarray], fixed: dict, N: int
) -> EnsembleResponse:
    first = parts[0]
    if len(parts) == 1:
        first.samples, first.nsamples = samp, N
        return first
    traces = first.outputs is not None
    metrics = {k: np.concatenate([p.metrics[k] for p in parts]) for k in first.metrics}
    return EnsembleResponse(
        first.time,
        np.concatenate([p.outputs for p in parts], axis=1) if traces else None,
        np.concatenate([p.states for p in parts], axis=1) if traces else None,
        first.inputs, samp, fixed, first.output_labels, first.state_labels,
        first.input_labels, first.sysname, metrics=metrics, nsamples=N,
    )
