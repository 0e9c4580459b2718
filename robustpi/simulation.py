"""The one simulation front door: :func:`simulate`, with python-control's argument order.

Every simulation of the package goes through :func:`simulate`: a single run
or N parameter samples, continuous loops with an adaptive method,
discontinuous (sign-based) loops with a fixed step, and sampled-data loops
(continuous plants with discrete-time controller blocks, connected by
:func:`robustpi.interconnect`). It checks every argument in one place (this
module), then integrates with the one stacked engine
(:mod:`robustpi.ensemble.engine`, :mod:`robustpi.ensemble.driver`).

Solver defaults, chosen deliberately (:data:`SOLVER_DEFAULTS`):

============================  ============================================  =====================
system                        method                                        tolerances
============================  ============================================  =====================
smooth, one run               LSODA (switches Adams/BDF itself)             rtol 1e-8, atol 1e-10
smooth, N samples             BDF, a step size per sample (below)           rtol 1e-6, atol 1e-9
discontinuous (sign())        fixed-step RK4; ``step`` required             --
sampled data (dt = Ts)        RK4 between instants, step Ts/ceil(Ts/1 ms)   --
============================  ============================================  =====================

``control.input_output_response`` defaults to RK45 at rtol 1e-3, which gives
visibly wrong trajectories for the steep gamma(L*y) of these controllers (the
loop gain near the origin is kp*L*gamma'(0): 150 in Example 1, about 2300 in
Example 2). scipy's BDF and Radau report success with wrong results on a
sign() discontinuity, LSODA stalls, and the explicit adaptive pairs collapse
their step at every switching, so adaptive methods are refused on loops with
a block marked ``discontinuous``.

With N samples, BDF runs scipy's BDF algorithm on every sample with its own
step size, order and Jacobian (:mod:`robustpi.ensemble._sample_bdf`): all
samples advance together in rounds, one stacked right-hand-side call per
Newton iteration, with ``t`` an (N,) array of each sample's time. Each
sample then takes the steps it would take alone, so a stack costs about as
many rounds as its hardest sample, and results do not depend on the chunk
size or on which samples share a stack. Blocks whose functions cannot take
an array ``t`` elementwise (they call ``float(t)`` or branch on it) are
detected once per run and integrated in lock step instead (scipy's BDF on
the whole stack, one step size for all, every sample held to its own error
test). The per-sample BDF's bookkeeping is compiled by numba
(``robustpi[fast]``); without numba, or with ``ROBUSTPI_COMPILED=0``, the
ensemble's BDF runs in lock step.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from concurrent.futures import Executor
from typing import Any

import control as ct
import numpy as np

from ._validation import callback, count, flag, param_value, positive, real_array
from .blockinfo import info
from .ensemble import _sample_bdf
from .ensemble.driver import (
    ADAPTIVE_METHODS,
    CALL_COST,
    FIXED_METHODS,
    METHODS,
    Metrics,
    Run,
    Solver,
    run,
)
from .ensemble.engine import StackedSystem
from .ensemble.response import EnsembleResponse

__all__ = ["SOLVER_DEFAULTS", "check_solver", "is_discontinuous", "simulate"]

SOLVER_DEFAULTS: dict[str, dict[str, Any]] = {
    "single": {"method": "LSODA", "rtol": 1e-8, "atol": 1e-10},
    "ensemble": {"method": "BDF", "rtol": 1e-6, "atol": 1e-9},
    "sampled": {"method": "RK4", "max_step": 1e-3},
}
"""Default solver settings by kind of run (module docstring)."""

MAX_EVALUATIONS = 2e8
"""Default budget of a run: sample evaluations of the right-hand side.

Each call counts as max(samples in the call, :data:`~robustpi.ensemble.driver.CALL_COST`),
over the whole run (all chunks, on any executor). On the 2-core reference
machine, under load, one call of a single run costs about 36 us and one
sample of a large ensemble about 0.14 us, so the default stops a run after
about half a minute of integration work (about 8e5 calls of a single run),
whatever its horizon, tolerances or stiffness.
"""


def _default_memory() -> float:
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        total = 8 * 2**30
    return min(4 * 2**30, total / 4)


def simulate(
    sys: Any,
    timepts: Any,
    inputs: Any = 0.0,
    initial_state: Any = 0.0,
    *,
    params: Mapping[str, Any] | None = None,
    samples: Mapping[str, Any] | None = None,
    method: str | None = None,
    rtol: float | None = None,
    atol: float | None = None,
    max_step: float | None = None,
    step: float | None = None,
    error_norm: str = "sample",
    jacobian: str = "engine",
    chunk_size: int | None = None,
    keep: str | int = "all",
    metrics: Metrics | None = None,
    executor: Executor | None = None,
    progress: bool | None = None,
    max_evaluations: float | None = None,
    max_memory: float | None = None,
    U: Any = None,
    X0: Any = None,
) -> ct.TimeResponseData | EnsembleResponse:
    """Simulate a system, once or over N parameter samples, with the one engine.

    The argument order and names are those of
    ``control.input_output_response(sys, timepts, inputs, initial_state,
    params=...)``, with python-control's aliases ``U`` and ``X0``.

    Parameters
    ----------
    sys : control.NonlinearIOSystem, control.InterconnectedSystem or StackedSystem
        A block or an interconnection (from :func:`control.interconnect`, or
        :func:`robustpi.interconnect` when it contains discrete-time blocks).
        Nonlinear blocks must broadcast over a trailing sample axis when
        ``samples`` are given (all robustpi blocks do).
    timepts : array_like
        Strictly increasing, finite output times; the first is the initial
        time.
    inputs : array_like, default 0
        External inputs: a scalar, shape (ninputs,) or (ninputs, ntimes)
        (or (ntimes,) for one input), interpolated linearly between output
        times as python-control does. Any other shape raises.
    initial_state : array_like, default 0
        A scalar (every state), shape (nstates,), or (nstates, N) for one
        initial state per sample.
    params : mapping, optional
        Parameter overrides for every sample (namespaced keys, such as
        ``"ctrl.kp"``). Checked against the domain each block declares.
    samples : mapping of str to array (N,), optional
        Sampled parameter values (``UncertainSet.sample``, ``.vertices()``,
        ``.grid()``); with them the result is an :class:`EnsembleResponse`.
    method : str, optional
        ``"LSODA"``, ``"BDF"``, ``"Radau"``, ``"RK45"``, ``"RK23"``,
        ``"DOP853"`` (adaptive) or ``"RK4"``, ``"Euler"`` (fixed step).
        Default: :data:`SOLVER_DEFAULTS` for the kind of system.
    rtol, atol : float, optional
        Tolerances of the adaptive methods, per sample (``error_norm``):
        rtol in (0, 1), atol > 0.
    max_step : float, optional
        Largest step of an adaptive method.
    step : float, optional
        Step of the fixed-step methods (each output interval, and each
        sampling interval, is split into equal steps no longer than this).
    error_norm : {"sample", "stacked"}, default "sample"
        "sample" holds every sample to the error test a single run would
        apply (the max over samples of each sample's RMS error); "stacked"
        is scipy's RMS over all components, under which one outlier sample
        counts 1/sqrt(N).
    jacobian : {"engine", "sparsity"}, default "engine"
        For BDF and Radau: the engine's block-diagonal Jacobian with batched
        per-sample linear algebra, or scipy's ``num_jac`` with sparse LU.
    chunk_size : int, optional
        Integrate at most this many samples at a time. With BDF's step per
        sample (the default for ensembles) results do not depend on it;
        with the other methods each chunk has its own step sequence, so
        results agree exactly with any other run with the same chunk size,
        serial or parallel.
    keep : "all", "metrics" or int, default "all"
        Keep full traces, only ``metrics`` (bounded memory), or traces
        decimated by this stride.
    metrics : callable, optional
        ``metrics(response) -> {name: (N,) array}``, computed per chunk on
        full traces; results in ``response.metrics``.
    executor : concurrent.futures.Executor, optional
        Runs the chunks (threads, processes or
        ``dask.distributed.Client.get_executor()``).
    progress : bool, optional
        A tqdm progress bar counting samples, with rate and ETA; by default
        (None) for more than 200 samples. True or False, nothing else.
    max_evaluations : float, optional
        Budget of the whole run in sample evaluations of the right-hand
        side (default :data:`MAX_EVALUATIONS`, about half a minute of work):
        every call counts as max(samples in the call, 256), summed over all
        chunks (each chunk gets its share by its samples, so chunks and
        executors do not multiply it). Checked before a fixed-step run
        starts and counted during an adaptive one; an exhausted budget
        raises, saying how far the run got.
    max_memory : float, optional
        Largest memory of the kept traces in bytes (default: a quarter of
        the machine's memory, at most 4 GiB).
    U, X0 : array_like, optional
        python-control's aliases of ``inputs`` and ``initial_state``.

    Returns
    -------
    control.TimeResponseData or EnsembleResponse
        A single-trace ``TimeResponseData`` for one run; with ``samples`` (or
        an (nstates, N) initial state) an :class:`EnsembleResponse`, a
        multi-trace ``TimeResponseData`` with outputs (noutputs, N, ntimes).

    Raises
    ------
    ValueError
        For a malformed argument (named), an unknown or out-of-domain
        parameter or sample (a negative gain, a non-Hurwitz tuple), an
        adaptive method on a discontinuous loop, or a run over budget.
    robustpi.ensemble.EnsembleSimulationError
        (a RuntimeError) if the integration fails, diverges or exhausts its
        budget; it names the failing sample(s) and their parameters.

    Notes
    -----
    Sample k of an ensemble equals the single run with
    ``params | {key: samples[key][k]}`` within the integration tolerance.

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> plant = rp.plants.first_order(lambda y, t, p: 1.5 * np.sin(t) + 0 * y)
    >>> loop = rp.interconnect([plant, rp.controllers.robust_pi(g)], inplist=[],
    ...                        outlist=["plant.y", "ctrl.u"])
    >>> resp = rp.simulate(loop, np.linspace(0, 5, 501), initial_state=[0.2, 0.0])
    >>> bool(abs(resp.outputs[0, -1]) < rp.tuning.ultimate_bound(g, 1.5))
    True
    >>> ens = rp.simulate(loop, np.linspace(0, 5, 501), 0, [0.2, 0.0],
    ...                   params={"ctrl.kp": 4.0}, samples={"ctrl.L": [40.0, 60.0]})
    >>> ens.outputs.shape
    (2, 2, 501)
    """
    inputs = _alias("inputs", inputs, 0.0, "U", U)
    initial_state = _alias("initial_state", initial_state, 0.0, "X0", X0)
    eng = sys if isinstance(sys, StackedSystem) else _engine(sys)
    t = _timepts(timepts)
    samp, N_samp = _samples(samples)
    x0 = _initial_state(initial_state, eng.nstates, N_samp)
    single = samples is None and x0.ndim == 1
    N = 1 if x0.ndim == 1 else x0.shape[1]
    x0 = x0.reshape(eng.nstates, N)
    fixed = check_params(eng, params, samp, N)
    U_arr = _inputs(inputs, eng.ninputs, t.size)
    solver = _solver(eng, method, rtol, atol, max_step, step, error_norm, jacobian,
                     single, max_evaluations)
    solver.compiled = not single and _sample_bdf.available()  # once per run: every chunk alike
    size_c = N if chunk_size is None else _integer("chunk_size", chunk_size)
    metrics = callback("metrics", metrics)
    if progress is not None:
        progress = flag("progress", progress)
    keep = _keep(keep, metrics)
    _check_budget(eng, t, N, size_c, solver, keep, max_memory)
    if executor is not None and not isinstance(executor, Executor):
        raise ValueError(
            f"parameter 'executor' must be a concurrent.futures.Executor, got {executor!r}"
        )
    bounds = [(a, min(a + size_c, N)) for a in range(0, N, size_c)]
    chunks = [
        Run(eng, t, x0[:, a:b], {k: v[a:b] for k, v in samp.items()}, fixed, U_arr, solver,
            keep, metrics, a, N)
        for a, b in bounds
    ]
    resp = run(chunks, executor, progress, f"simulate {eng.name}", samp, fixed, N)
    if single:
        return _single(resp, eng)
    return resp


def _single(resp: EnsembleResponse, eng: StackedSystem) -> ct.TimeResponseData:
    """The one trace of an N = 1 run as python-control's ``TimeResponseData``."""
    if not resp.kept_traces:
        return resp
    return ct.TimeResponseData(
        resp.time, resp.y[:, 0, :], resp.x[:, 0, :],
        None if resp.u is None else resp.u[:, 0, :],
        output_labels=eng.output_labels, state_labels=eng.state_labels,
        input_labels=eng.input_labels if eng.ninputs else None,
        sysname=eng.name, params=dict(resp.params), issiso=eng.ninputs == 1 == eng.noutputs,
        title=f"Response of {eng.name}", plot_inputs=eng.ninputs > 0,
    )


# -- argument checks (the validation layer of every simulation) ----------------

def _alias(name: str, value: Any, default: Any, alias: str, alias_value: Any) -> Any:
    if alias_value is None:
        return value
    if value is not default:
        raise ValueError(f"give either '{name}' or its alias '{alias}', not both")
    return alias_value


def _engine(sys: Any) -> StackedSystem:
    if not isinstance(sys, (ct.NonlinearIOSystem, ct.StateSpace)):
        raise ValueError(f"parameter 'sys' must be a python-control I/O system, got {sys!r}")
    return StackedSystem(sys)


def _timepts(timepts: Any) -> np.ndarray:
    t = real_array("timepts", timepts)
    if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0):
        raise ValueError(
            "parameter 'timepts' must be a finite, strictly increasing 1-D array of at least "
            f"2 times, got shape {t.shape}"
        )
    gap = float(np.min(np.diff(t)))
    if gap < np.finfo(float).tiny:  # subnormal: no solver can step (or interpolate) on it
        raise ValueError(
            f"parameter 'timepts' has a spacing of {gap:.3g}, below the smallest normal float "
            f"({np.finfo(float).tiny:.3g}): no step of an integrator resolves it"
        )
    return t


def _samples(samples: Mapping[str, Any] | None) -> tuple[dict[str, np.ndarray], int | None]:
    if samples is None:
        return {}, None
    if not isinstance(samples, Mapping):
        raise ValueError(f"parameter 'samples' must be a mapping of str to arrays, got "
                         f"{type(samples).__name__}")
    out: dict[str, np.ndarray] = {}
    size = None
    for key, value in samples.items():
        arr = real_array(f"samples['{key}']", value)
        if arr.ndim != 1 or arr.size < 1:
            raise ValueError(
                f"parameter samples['{key}'] must be a 1-D array of N >= 1 values, got shape "
                f"{arr.shape}"
            )
        if size is not None and arr.size != size:
            raise ValueError(f"parameter samples['{key}'] has {arr.size} values, the others "
                             f"{size}")
        size = arr.size
        out[key] = arr
    if not out:
        raise ValueError("parameter 'samples' is empty; give at least one sampled parameter")
    return out, size


def _initial_state(x0: Any, nstates: int, N: int | None) -> np.ndarray:
    arr = real_array("initial_state", x0)
    if arr.ndim == 0:
        arr = np.full(nstates, float(arr))
    if arr.ndim == 1 and arr.size == nstates:
        return np.repeat(arr[:, None], N, axis=1) if N is not None else arr
    if arr.ndim == 2 and arr.shape[0] == nstates and arr.shape[1] >= 1 and (
            N is None or arr.shape[1] == N):
        return arr.copy()
    want = f"({nstates},)" + (f" or ({nstates}, N) with N >= 1" if N is None else
                             f" or ({nstates}, {N})")
    raise ValueError(
        f"parameter 'initial_state' must be a scalar or have shape {want} (the system has "
        f"{nstates} states), got shape {arr.shape}"
    )


def _inputs(u: Any, ninputs: int, ntimes: int) -> np.ndarray:
    arr = real_array("inputs", u)
    if arr.ndim == 0:
        return np.full((ninputs, ntimes), float(arr))
    if arr.shape == (ninputs,):
        return np.repeat(arr[:, None], ntimes, axis=1)
    if arr.shape == (ninputs, ntimes):
        return arr
    if ninputs == 1 and arr.shape == (ntimes,):
        return arr[None, :]
    raise ValueError(
        f"parameter 'inputs' must be a scalar or have shape ({ninputs},) or ({ninputs}, "
        f"{ntimes}) (the system has {ninputs} inputs), got shape {arr.shape}"
    )


def _integer(name: str, value: Any) -> int:
    """An int >= 1 (:func:`robustpi._validation.count`), and an int already: 1.0 is refused."""
    if not isinstance(value, (int, np.integer)):
        raise ValueError(f"parameter '{name}' must be an integer >= 1, got {value!r}")
    return count(name, value)


def _keep(keep: Any, metrics: Any) -> str | int:
    if keep in ("all", "metrics"):
        if keep == "metrics" and metrics is None:
            raise ValueError("keep='metrics' needs parameter 'metrics'")
        return keep
    return _integer("keep", keep)


def _positive(name: str, value: Any) -> float:
    return positive(name, value)


def _tolerances(rtol: Any, atol: Any) -> tuple[float, float]:
    """rtol in (0, 1) and atol > 0, finite real scalars.

    atol = 0 is refused too: a state that is exactly 0 (every initial integral
    state) then has a zero error weight, which LSODA rejects as illegal input
    and the Runge-Kutta pairs divide by.
    """
    r = positive("rtol", rtol)
    if r >= 1.0:
        raise ValueError(f"parameter 'rtol' must be in (0, 1) (a relative error), got {r:g}")
    return r, positive("atol", atol)


def check_params(
    eng: StackedSystem, params: Mapping[str, Any] | None, samples: dict[str, np.ndarray],
    N: int,
) -> dict[str, Any]:
    """Check overrides and samples against the domains the blocks declare.

    Every key must be a parameter of some block; domains and joint conditions
    are checked on the merged values of every sample (Notes).

    Parameters
    ----------
    eng : StackedSystem
        The compiled system.
    params : mapping or None
        Overrides common to every sample.
    samples : dict of str to ndarray (N,)
        Sampled values.
    N : int
        Number of samples.

    Returns
    -------
    dict
        The overrides, as floats.

    Raises
    ------
    ValueError
        Naming the parameter (and sample) that is out of its domain, or the
        joint condition that fails.

    Notes
    -----
    A block's declared domain (``block.info.param_domains``: "positive",
    "nonnegative", "finite", "any") applies; an undeclared numeric parameter
    must stay finite and real. Joint conditions
    (``block.info.param_constraints``, e.g. a Hurwitz tuple) are evaluated on
    the merged values of every sample.
    """
    if params is not None and not isinstance(params, Mapping):
        raise ValueError(f"parameter 'params' must be a mapping, got {type(params).__name__}")
    params = dict(params or {})
    known: dict[str, Any] = {}
    domains: dict[str, str] = {}
    constraints: list[tuple[tuple[str, ...], Any, str]] = []
    for b in eng.leaves:
        known |= b.base_params
        domains |= info(b.sys).param_domains
        constraints += info(b.sys).param_constraints
    for where, keys in (("params", list(params)), ("samples", list(samples))):
        for key in keys:
            if key not in known:
                raise ValueError(
                    f"parameter {where}[{key!r}]: '{key}' is not a parameter of {eng.name}; "
                    f"known: {sorted(known)}"
                )
    both = sorted(set(params) & set(samples))
    if both:
        raise ValueError(f"parameter(s) {both} are given both in 'params' and in 'samples'")

    def domain(key: str) -> str:
        if key in domains:
            return domains[key]
        base = known[key]
        numeric = isinstance(base, (int, float, np.integer, np.floating)) and not isinstance(
            base, (bool, np.bool_))
        return "finite" if numeric else "any"

    fixed = {key: param_value(key, value, domain(key)) for key, value in params.items()}
    for key, value in samples.items():
        dom = domain(key)
        if dom == "any":
            raise ValueError(f"parameter '{key}' is not numeric and cannot be sampled")
        param_value(key, value, dom, N)
    for keys, test, description in constraints:
        if not any(k in params or k in samples for k in keys):
            continue
        values = {k: samples.get(k, fixed.get(k, known.get(k))) for k in keys}
        ok = np.broadcast_to(np.asarray(test(values), dtype=bool), (N,))
        if not np.all(ok):
            k = int(np.flatnonzero(~ok)[0])
            at = {key: float(np.broadcast_to(v, (N,))[k]) for key, v in values.items()}
            raise ValueError(
                f"parameters {list(keys)} violate {description}: {at}"
                + (f" (sample {k}; {int(np.sum(~ok))} of {N} samples)" if N > 1 else "")
            )
    return fixed


def is_discontinuous(sys: Any) -> bool:
    """True if ``sys`` or any block inside it has ``discontinuous = True``.

    The sign-based baselines of :mod:`robustpi.controllers.baselines` carry the
    marker; the robust PI blocks do not. An interconnection is searched through
    its ``syslist``, recursively.

    Parameters
    ----------
    sys : python-control I/O system or StackedSystem
        A block, an interconnection, or the flattened loop of the ensemble
        engine (:class:`robustpi.ensemble.StackedSystem`).

    Returns
    -------
    bool
        Whether some block is marked discontinuous (an object without the
        marker counts as continuous).

    Raises
    ------
    TypeError
        If ``sys`` (or a block inside it) has a ``syslist`` that is not
        iterable; any other object is accepted.

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> rp.simulation.is_discontinuous(rp.controllers.sign_smc(2.0))
    True
    >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> plant = rp.plants.first_order(lambda y, t, p: 0.5 * np.sin(t))
    >>> rp.simulation.is_discontinuous(
    ...     rp.discontinuous.closed_loop(plant, rp.controllers.robust_pi(g)))
    False
    >>> rp.simulation.is_discontinuous(
    ...     rp.discontinuous.closed_loop(plant, rp.controllers.sign_smc(2.0)))
    True
    """
    if isinstance(sys, StackedSystem):
        return any(info(b.sys).discontinuous for b in sys.leaves)
    if info(sys).discontinuous:
        return True
    return any(is_discontinuous(sub) for sub in getattr(sys, "syslist", ()) or ())


def check_solver(sys: Any, method: str) -> None:
    """Refuse an adaptive ``method`` on a loop with a discontinuous (sign()) block.

    The guard of :func:`robustpi.simulate`; it returns None when the method
    is allowed.

    Parameters
    ----------
    sys : python-control I/O system or StackedSystem
        The system to simulate: a block, an interconnection, or the
        flattened loop of the ensemble engine; searched by
        :func:`is_discontinuous`.
    method : str
        The solver: an adaptive one (``"RK45"``, ``"RK23"``, ``"BDF"``,
        ``"Radau"``, ``"LSODA"``, ``"DOP853"``) or a fixed-step one (``"RK4"``,
        ``"Euler"``), which is always allowed. Other names pass unchecked
        here (:func:`robustpi.simulate` refuses them).

    Raises
    ------
    ValueError
        For an unknown method, and for every adaptive method on such a loop: scipy's BDF and Radau
        report success with wrong results on sign(), LSODA stalls, and the
        explicit pairs collapse their step at every switching (an ensemble
        of them hangs). Use ``method="RK4", step=h``.

    Examples
    --------
    >>> import robustpi as rp
    >>> rp.simulation.check_solver(rp.controllers.sign_smc(2.0), "RK4")
    >>> rp.simulation.check_solver(rp.controllers.sign_smc(2.0), "BDF")
    Traceback (most recent call last):
    ...
    ValueError: method='BDF' on a loop with discontinuous block(s) ['ctrl']: ...
    """
    if method not in METHODS:
        raise ValueError(f"parameter 'method' must be one of {METHODS}, got {method!r}")
    if method in ADAPTIVE_METHODS and is_discontinuous(sys):
        leaves = sys.leaves if isinstance(sys, StackedSystem) else []
        names = [b.name for b in leaves if info(b.sys).discontinuous]
        raise ValueError(
            f"method={method!r} on a loop with discontinuous block(s) {names or [sys.name]}: "
            "adaptive solvers give wrong results (BDF, Radau), stall (LSODA) or collapse their "
            "step at every switching (RK45, RK23, DOP853); use method='RK4' (or 'Euler') with "
            "a fixed step=h"
        )


def _solver(
    eng: StackedSystem, method: str | None, rtol: Any, atol: Any, max_step: Any, step: Any,
    error_norm: str, jacobian: str, single: bool, max_evaluations: Any,
) -> Solver:
    disc = is_discontinuous(eng)
    if method is None:
        if step is not None or disc or eng.hybrid:
            method = "RK4"
        else:
            method = SOLVER_DEFAULTS["single" if single else "ensemble"]["method"]
    if method not in METHODS:
        raise ValueError(f"parameter 'method' must be one of {METHODS}, got {method!r}")
    check_solver(eng, method)
    defaults = SOLVER_DEFAULTS["single" if single else "ensemble"]
    rtol, atol = _tolerances(defaults["rtol"] if rtol is None else rtol,
                             defaults["atol"] if atol is None else atol)
    if max_step is not None:
        max_step = _positive("max_step", max_step)
    if method in FIXED_METHODS:
        if step is None:
            if not eng.hybrid:
                raise ValueError(
                    f"method={method!r} needs parameter 'step' (the fixed step size)"
                    + (" : this loop has a discontinuous block" if disc else "")
                )
            Ts = float(eng.Ts)
            step = Ts / max(1.0, np.ceil(Ts / SOLVER_DEFAULTS["sampled"]["max_step"] - 1e-9))
        step = _positive("step", step)
    elif step is not None:
        raise ValueError(f"parameter 'step' is for the fixed-step methods {FIXED_METHODS}, "
                         f"not method={method!r}")
    if error_norm not in ("sample", "stacked"):
        raise ValueError(
            f"parameter 'error_norm' must be 'sample' or 'stacked', got {error_norm!r}"
        )
    if jacobian not in ("engine", "sparsity"):
        raise ValueError(f"parameter 'jacobian' must be 'engine' or 'sparsity', got {jacobian!r}")
    budget = MAX_EVALUATIONS if max_evaluations is None else _positive(
        "max_evaluations", max_evaluations)
    return Solver(method, rtol, atol, max_step, step, error_norm, jacobian, budget)


def _check_budget(
    eng: StackedSystem, t: np.ndarray, N: int, chunk: int, solver: Solver, keep: str | int,
    max_memory: Any,
) -> None:
    """Refuse a run whose work or kept traces exceed the budget, before it starts."""
    if solver.method in FIXED_METHODS:
        steps = float(np.sum(np.ceil(np.diff(t) / solver.step - 1e-9)))
        if eng.hybrid:
            steps += (t[-1] - t[0]) / float(eng.Ts)
        sizes = [min(chunk, N - a) for a in range(0, N, chunk)]
        per_call = float(sum(max(n, CALL_COST) for n in sizes))
        evals = steps * (4 if solver.method == "RK4" else 1) * per_call
        if evals > solver.max_evaluations:
            raise ValueError(
                f"the run needs about {evals:.3g} sample evaluations ({steps:.3g} steps of "
                f"step = {solver.step:g} over [{t[0]:g}, {t[-1]:g}] x {N} samples, each call "
                f"counted as at least {CALL_COST} samples), over the budget max_evaluations = "
                f"{solver.max_evaluations:.3g}: use a larger 'step', a shorter time span, "
                "fewer samples, or raise 'max_evaluations'"
            )
    limit = _default_memory() if max_memory is None else _positive("max_memory", max_memory)
    width = eng.noutputs + eng.nstates + eng.ninputs
    stride = keep if isinstance(keep, int) else 1
    kept = 0 if keep == "metrics" else N
    nbytes = 8.0 * width * t.size * (kept / stride + (chunk if keep != "all" else 0))
    if nbytes > limit:
        raise ValueError(
            f"the kept traces need {nbytes / 2**20:.4g} MiB ({N} samples x {t.size} times x "
            f"{width} signals), over max_memory = {limit / 2**20:.4g} MiB: use keep='metrics' "
            "with chunk_size, a decimation stride keep=k, fewer output times, or raise "
            "'max_memory'"
        )
