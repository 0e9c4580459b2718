"""The stacked right-hand side of an interconnection over N parameter samples.

:class:`StackedSystem` compiles a python-control system once: its leaf
blocks, python-control's own ``connect_map``, ``input_map`` and
``output_map``, and an evaluation order in which every block whose output
depends on its inputs (direct feedthrough) comes after the blocks that feed
it. One call then evaluates each block's output function once and each
block's update function once, with arrays whose trailing axis runs over the
N samples, instead of python-control's ``len(syslist) + 1`` fixed-point
passes per call.

Parameters follow python-control exactly: block ``b`` of interconnection
``ic`` sees ``b.params | ic.params | user params``
(``InterconnectedSystem._update_params``), where the sampled keys hold
arrays of shape (N,).

State layout: the flat state vector is sample-major, ``z[k*n + i]`` is
state ``i`` of sample ``k``, so the Jacobian is block diagonal with one
n-by-n block per sample.
"""

from __future__ import annotations

import copy
import weakref
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np
import scipy.sparse as sp

from .._params import BoundParams
from ..blockinfo import info
from . import _fingerprint, _fused, _plan
from ._feedthrough import reads_input
from ._flatten import flatten

__all__ = ["EnsembleSimulationError", "StackedSystem", "check_distinct_params", "discrete_part"]


def check_distinct_params(sys: Any) -> None:
    """Raise if two blocks of an interconnection define the same params key.

    ``control.interconnect`` merges every block's params into one dict, so
    two blocks created with the same name (e.g. two default ``"ctrl"``
    controllers) would silently share every value.

    Parameters
    ----------
    sys : python-control I/O system

    Raises
    ------
    ValueError
        Naming the two blocks and the shared key.
    """
    owner: dict[str, str] = {}
    for leaf in _leaves(sys):
        for key in getattr(leaf, "params", None) or {}:
            if key in owner:
                raise ValueError(
                    f"blocks '{owner[key]}' and '{leaf.name}' both define parameter '{key}': "
                    "give each block its own name (name=...) so their params stay apart"
                )
            owner[key] = leaf.name


def _leaves(sys: Any):
    subs = getattr(sys, "syslist", None)
    if not subs or isinstance(sys, ct.StateSpace):
        yield sys
        return
    for sub in subs:
        yield from _leaves(sub)


FD_EPS = float(np.sqrt(np.finfo(float).eps))


def finite_difference_step(x: np.ndarray) -> np.ndarray:
    """The forward-difference step of the engine's Jacobians for state values ``x``.

    sqrt(eps)*max(1, |x|), elementwise (:meth:`StackedSystem.state_jacobian`,
    and the per-sample BDF's Jacobians on idle columns; its compiled
    bookkeeping writes the same formula in its loop).

    Examples
    --------
    >>> import numpy as np
    >>> bool(np.allclose(finite_difference_step(np.array([0.5, -4.0])), [1.49e-8, 5.96e-8],
    ...                  rtol=1e-2))
    True
    """
    return FD_EPS * np.maximum(1.0, np.abs(x))


class EnsembleSimulationError(RuntimeError):
    """Integration of an ensemble failed; names the failing sample(s).

    Raised by :func:`robustpi.simulate` when the solver fails, a state or
    derivative stops being finite, the state diverges or the evaluation budget
    is used up; the arguments are kept as attributes of the same names.

    Parameters
    ----------
    message : str
        What failed (the error's text).
    samples : list of int
        Indices (in the whole ensemble) of the samples that failed.
    time : float
        Time of the failure [s].
    params : list of dict
        The sampled parameter values of each failing sample.

    Notes
    -----
    ``samples`` may be empty when no sample is to blame.

    Examples
    --------
    >>> from robustpi.ensemble import EnsembleSimulationError
    >>> err = EnsembleSimulationError("state not finite", [3], 1.25, [{"plant.a": 2.0}])
    >>> str(err), err.samples, err.time, err.params
    ('state not finite', [3], 1.25, [{'plant.a': 2.0}])
    """

    def __init__(self, message: str, samples: list[int], time: float, params: list[dict]):
        super().__init__(message)
        self.samples = list(samples)
        self.time = float(time)
        self.params = list(params)


@dataclass
class _Leaf:
    """One block of the interconnection and its slices of the signal vectors."""

    sys: Any
    name: str
    xs: slice
    us: slice
    ys: slice
    nstates: int
    ninputs: int
    noutputs: int
    feedthrough: bool
    index: int
    base_params: dict[str, Any] = field(default_factory=dict)
    linear: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
    discrete: bool = False
    Ts: float = 0.0
    updfcn: Any = None
    outfcn: Any = None
    reads_u_at_instant: bool = False


def _is_linear(sys: Any) -> bool:
    return isinstance(sys, ct.StateSpace)


def discrete_part(sys: Any) -> Any | None:
    """The discrete-time block behind ``sys``, or None for a continuous block.

    A block is discrete if it has ``dt > 0`` itself, or if it is the
    continuous-time shell that :func:`robustpi.interconnect` puts in place of
    a discrete block (``sys.info.sampled_block``) so that python-control
    accepts the mixed-timebase interconnection.
    """
    inner = info(sys).sampled_block
    if inner is not None:
        return inner
    if ct.isdtime(sys, strict=True):
        return sys
    return None


def _leaf(sys: Any, name: str, index: int, offsets: tuple[int, int, int], base: dict) -> _Leaf:
    xo, uo, yo = offsets
    disc = discrete_part(sys)
    Ts = 0.0
    if disc is not None:
        if disc.dt is True or not (isinstance(disc.dt, (int, float)) and disc.dt > 0):
            raise ValueError(
                f"block '{name}' is discrete time with an unspecified sample time (dt=True); "
                "give it dt = Ts > 0"
            )
        if _is_linear(disc) or not isinstance(disc, ct.NonlinearIOSystem):
            raise TypeError(f"discrete block '{name}' must be a NonlinearIOSystem")
        Ts = float(disc.dt)
    if _is_linear(sys):
        mats = tuple(np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
        feed = bool(np.any(mats[3])) and sys.ninputs > 0
        reads = feed
    elif isinstance(sys, ct.NonlinearIOSystem):
        mats = None
        fn = (disc if disc is not None else sys).outfcn
        declared = getattr(sys, "direct_feedthrough", None)
        reads = sys.ninputs > 0 and sys.noutputs > 0 and (
            reads_input(fn) if declared is None else bool(declared)
        )
        feed = reads and disc is None  # a discrete block's output is held between instants
    else:
        raise TypeError(f"block '{name}' of type {type(sys).__name__} is not an I/O system")
    src = disc if disc is not None else sys
    return _Leaf(
        sys=sys,
        name=name,
        xs=slice(xo, xo + sys.nstates),
        us=slice(uo, uo + sys.ninputs),
        ys=slice(yo, yo + sys.noutputs),
        nstates=sys.nstates,
        ninputs=sys.ninputs,
        noutputs=sys.noutputs,
        feedthrough=feed,
        index=index,
        base_params=base,
        linear=mats,
        discrete=disc is not None,
        Ts=Ts,
        updfcn=None if mats is not None else src.updfcn,
        outfcn=None if mats is not None else src.outfcn,
        reads_u_at_instant=reads,
    )


def _order(leaves: list[_Leaf], connect_map: np.ndarray, instant: bool = False) -> list[_Leaf]:
    """Blocks without feedthrough first, then feedthrough blocks topologically sorted.

    At a sample instant (``instant=True``) discrete blocks whose output reads
    their input count as feedthrough; between instants they hold their output.
    """
    def feeds_through(b: _Leaf) -> bool:
        return b.reads_u_at_instant if (instant and b.discrete) else b.feedthrough

    first = [b for b in leaves if not feeds_through(b)]
    pending = [b for b in leaves if feeds_through(b)]
    feeds = {
        id(b): [a for a in pending if np.any(connect_map[b.us, a.ys])] for b in pending
    }
    done: set[int] = set()
    ordered: list[_Leaf] = []
    while pending:
        ready = [b for b in pending if all(id(a) in done for a in feeds[id(b)])]
        if not ready:
            names = ", ".join(b.name for b in pending)
            raise ValueError(
                f"algebraic loop detected among blocks with direct feedthrough: {names} "
                "(their outputs depend on their inputs and they feed each other); if a block's "
                "output does not depend on its inputs, set block.direct_feedthrough = False"
            )
        for b in ready:
            done.add(id(b))
            ordered.append(b)
        pending = [b for b in pending if id(b) not in done]
    return first + ordered


_SHARED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""By python-control system (weakly: it lives as long as the system): the fingerprint
(:func:`._fingerprint.structure`) of its last StackedSystem and that system's ``_shared``
dict (the verified tapes of :mod:`._fused`, which hold no reference to the system)."""


def _shared_of(sys: Any, fingerprint: tuple) -> dict[Any, Any]:
    """The ``_shared`` dict of a new StackedSystem of ``sys``: the previous one's when
    ``sys`` is the same object with the same fingerprint (its tapes then bake in the same
    functions, constants and structure: they are reused, verified), else a new one."""
    try:
        hit = _SHARED.get(sys)
    except TypeError:  # a system that cannot be weakly referenced or hashed: no cache
        return {}
    if hit is not None and hit[0] == fingerprint:
        return hit[1]
    shared: dict[Any, Any] = {}
    _SHARED[sys] = (fingerprint, shared)
    return shared


class StackedSystem:
    """A python-control system compiled for evaluation over N samples at once.

    Parameters
    ----------
    sys : control.InterconnectedSystem, control.NonlinearIOSystem or control.StateSpace
        The system. Nonlinear blocks must broadcast over a trailing sample
        axis: ``updfcn(t, x, u, params)`` with x of shape (nstates, N), u of
        shape (ninputs, N) and (N,)-array parameter values, returning
        (nstates, N); outputs may come back as (noutputs,) when they do not
        depend on the samples (reference blocks), and are broadcast.

        Discrete-time blocks (``dt = Ts > 0``, e.g. from
        :func:`robustpi.digital.discretize`) make a sampled-data loop: their
        outputs are held between sample instants (:meth:`sample`).

    Raises
    ------
    ValueError
        If the blocks with direct feedthrough form an algebraic loop, two
        blocks define the same params key, a discrete block has ``dt=True``
        (no sample time), or the sample times of the discrete blocks are not
        multiples of the shortest.
    TypeError
        If ``sys`` or one of its blocks is not a python-control I/O system,
        or a discrete block is linear (not a ``NonlinearIOSystem``).

    Notes
    -----
    A nonlinear block counts as direct feedthrough unless its output function
    provably never reads ``u`` (:func:`robustpi.ensemble._feedthrough.reads_input`)
    or the block has an attribute ``direct_feedthrough = False``; a linear
    block when its D matrix is nonzero. python-control needs no such
    knowledge because it iterates ``len(syslist) + 1`` passes per call. Blocks
    without feedthrough are evaluated first and their output functions get
    zeros for ``u`` (which they do not read).

    Examples
    --------
    The loop of (1) and (13) with Example 1's gains, three samples of kp:

    >>> import numpy as np, robustpi as rp
    >>> from robustpi.ensemble import StackedSystem
    >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> plant = rp.plants.first_order(lambda y, t, p: 0.5 * np.sin(t))
    >>> eng = StackedSystem(rp.discontinuous.closed_loop(plant, rp.controllers.robust_pi(g)))
    >>> eng.state_labels, eng.output_labels, eng.hybrid
    (['plant_y', 'ctrl_z'], ['y', 'u'], False)
    >>> b = eng.bind({"ctrl.kp": np.array([1.0, 2.0, 3.0])}, 3)
    >>> X = np.array([[0.2, 0.2, 0.2], [0.0, 0.0, 0.0]])   # y = 0.2, z = 0
    >>> b.derivatives(0.0, X)     # dy = -kp*S_M1[gamma(L*y)], dz = -kd*S_M1[...]
    array([[-3., -6., -9.],
           [-3., -3., -3.]])
    """

    def __init__(self, sys: Any) -> None:
        if not isinstance(sys, (ct.NonlinearIOSystem, ct.StateSpace)):
            raise TypeError(f"parameter 'sys' must be a python-control I/O system, got {sys!r}")
        check_distinct_params(sys)  # same-named blocks would share their params
        self.sys = sys
        flat = flatten(sys)
        self.connect_map, self.input_map = flat.A, flat.B
        self._out_y, self._out_e = flat.C, flat.D
        leaves = []
        offs = [0, 0, 0]
        for i, (sub, name, base) in enumerate(flat.leaves):
            leaves.append(_leaf(sub, name, i, tuple(offs), base))
            offs = [offs[0] + sub.nstates, offs[1] + sub.ninputs, offs[2] + sub.noutputs]
        self.leaves = leaves
        self.order = _order(leaves, self.connect_map)
        self.discrete_leaves = [b for b in leaves if b.discrete]
        periods = sorted({b.Ts for b in self.discrete_leaves})
        if len(periods) > 1 and any(
            abs(T / periods[0] - round(T / periods[0])) > 1e-9 for T in periods
        ):
            raise ValueError(
                f"discrete blocks with sample times {periods} that are not multiples of the "
                "shortest: one base period is needed"
            )
        self.Ts: float | None = periods[0] if periods else None
        """Base sample period of the discrete blocks (None for a continuous system)."""
        self._every = {b.index: int(round(b.Ts / self.Ts)) for b in self.discrete_leaves}
        self.order_at_instant = _order(leaves, self.connect_map, instant=True)
        self.nstates = int(sys.nstates)
        self.ninputs = int(sys.ninputs)
        self.noutputs = int(sys.noutputs)
        self._nu = self.connect_map.shape[0]
        self._ny = self.connect_map.shape[1]
        self._plans = [self._input_plan(b.us) for b in leaves]
        self._plan_all = self._input_plan(slice(0, self._nu))
        self.known_params = set().union(*(b.base_params for b in leaves))
        self.state_labels = list(sys.state_labels)
        self.output_labels = list(sys.output_labels)
        self.input_labels = list(sys.input_labels)
        self.name = sys.name
        self.nsamples = 1
        self.params: dict[str, Any] = {}
        self._local_of = [BoundParams(b.base_params) for b in leaves]
        self._csc_index: tuple[np.ndarray, np.ndarray] | None = None
        self._held: dict[int, np.ndarray] = {}
        self._plan_cache: dict[Any, Any] = {}  # generated functions by (kind, single)
        self._shared = _shared_of(sys, _fingerprint.structure(self))  # the verified tapes
        self._stateful = [b for b in leaves if b.nstates and not b.discrete]
        self.discrete_states = np.zeros(self.nstates, dtype=bool)
        for b in self.discrete_leaves:
            self.discrete_states[b.xs] = True
        self._discrete_slices = [b.xs for b in self.discrete_leaves if b.nstates]

    @property
    def hybrid(self) -> bool:
        """True when the system contains discrete-time blocks (a sampled-data loop)."""
        return self.Ts is not None

    def _input_plan(self, rows: slice) -> tuple:
        """How to form the inputs ``rows``: a row selection if every row copies one output."""
        cm, im = self.connect_map[rows], self.input_map[rows]
        single = np.count_nonzero(cm, axis=1) == 1
        if cm.shape[0] and np.all(single) and np.all(cm[cm != 0] == 1) and not np.any(im):
            return ("take", np.argmax(cm != 0, axis=1))
        return ("mat", cm, im)

    # -- parameters -----------------------------------------------------------
    def bind(self, params: Mapping[str, Any], nsamples: int) -> StackedSystem:
        """A copy bound to user params (scalars or (N,) arrays) and N samples.

        ``self`` is not changed, so bound copies can run in parallel threads.

        Parameters
        ----------
        params : mapping of str to float or ndarray
            Namespaced block params (``"ctrl.kp"``, ``"plant.a"``), each a
            scalar or an (N,) array of per-sample values.
        nsamples : int
            The number of samples N.

        Returns
        -------
        StackedSystem
            The bound copy (``nsamples`` N, ``params`` the given values).

        Raises
        ------
        ValueError
            If a key is no block's parameter, or an array is not of shape (N,).

        Notes
        -----
        Every block gets ``block.params | interconnection.params | params``, as
        python-control's ``InterconnectedSystem._update_params`` does. The
        compiled structure is shared. The values are assumed checked
        (:func:`robustpi.simulation.simulate` checks them against each block's
        declared domains).

        Examples
        --------
        >>> import numpy as np, robustpi as rp
        >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
        >>> eng = rp.ensemble.StackedSystem(rp.controllers.robust_pi(g))
        >>> eng.bind({"ctrl.kp": np.array([2.0, 3.0])}, 2).nsamples, eng.nsamples
        (2, 1)
        >>> eng.bind({"ctrl.kq": 1.0}, 2)
        Traceback (most recent call last):
        ...
        ValueError: parameter(s) ['ctrl.kq'] are not parameters of any block of 'ctrl' ...
        """
        unknown = sorted(set(params) - self.known_params)
        if unknown:
            raise ValueError(
                f"parameter(s) {unknown} are not parameters of any block of '{self.name}' "
                f"(known: {sorted(self.known_params)})"
            )
        clean: dict[str, Any] = {}
        for key, value in params.items():
            arr = np.asarray(value)
            if arr.ndim == 0:
                clean[key] = value
            elif arr.shape == (nsamples,):
                clean[key] = arr.astype(float)
            else:
                raise ValueError(
                    f"parameter '{key}' must be a scalar or have shape ({nsamples},), "
                    f"got shape {arr.shape}"
                )
        bound = copy.copy(self)
        bound.nsamples = int(nsamples)
        bound.params = clean
        bound._local_of = [BoundParams(b.base_params | clean) for b in self.leaves]
        bound._csc_index = None
        bound._held = {}
        bound._plan_cache = {}  # generated functions hold the bound params
        return bound

    # -- evaluation -----------------------------------------------------------
    def _steps(self, instant: bool, joint: bool = True) -> list[tuple]:
        """The evaluation plan: per block in order, what to gather and what to call.

        With ``joint``, blocks that compute output and update together
        (``output_and_update``) are called so (for a right-hand side).
        """
        steps = []
        for b in (self.order_at_instant if instant else self.order):
            gather = self._plans[b.index] if (
                b.feedthrough or (instant and b.reads_u_at_instant)) else None
            if not b.noutputs:
                mode = "none"
            elif b.discrete and not instant:
                mode = "held"
            elif b.linear is not None:
                mode = "linear"
            elif b.outfcn is None:
                mode = "state"
            elif (joint and not instant and b.feedthrough and b.nstates and not b.discrete
                  and info(b.sys).output_and_update is not None):
                mode = "joint"
            else:
                mode = "call"
            steps.append((b, gather, mode))
        return steps

    def signals(
        self, t: float, X: np.ndarray, e: np.ndarray | None, instant: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Block outputs Y (ny, N) and block inputs U (nu, N), each output evaluated once.

        Parameters
        ----------
        t : float
            Time.
        X : ndarray, shape (nstates,) or (nstates, N)
            Stacked state.
        e : ndarray, shape (ninputs,) or (ninputs, 1), or None
            External inputs of the system.
        instant : bool, default False
            At a sample instant, discrete blocks compute their outputs from
            their inputs (and keep them until the next instant, see
            :meth:`sample`); otherwise they give the held value.

        Returns
        -------
        (ndarray, ndarray)
            Y and U, evaluated by the generated function of its plan (:meth:`plan`).
        """
        return self.function("instant signals" if instant else "signals", X.ndim)(t, X, e, None)

    def sample(self, t: float, X: np.ndarray, e: np.ndarray | None = None,
               k: int = 0) -> np.ndarray:
        """Run the discrete blocks at sample instant ``t`` (instant number ``k``).

        Blocks whose period is m base periods run when k % m == 0.

        Parameters
        ----------
        t : float
            Time of the instant, t_k = t0 + k*Ts.
        X : ndarray, shape (nstates,) or (nstates, N)
            Stacked state: one column per sample (the rows follow
            ``state_labels``), or one sample in python-control's layout.
        e : ndarray, shape (ninputs,) or (ninputs, 1), optional
            External inputs of the system at ``t`` (None when it has none).
        k : int, default 0
            Number of the instant (base periods since the start).

        Returns
        -------
        ndarray
            The state after the instant, same shape as ``X``.

        Notes
        -----
        The outputs y_k = outfcn(t, x_k, u_k) are held until the next instant,
        and the returned state holds x_{k+1} = updfcn(t, x_k, u_k) in the rows of
        the discrete blocks (the continuous rows are those of ``X``).

        Examples
        --------
        >>> import numpy as np, robustpi as rp
        >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
        >>> plant = rp.plants.first_order(lambda y, t, p: 0.5 * np.sin(t))
        >>> ctrl = rp.digital.discretize(rp.controllers.robust_pi(g), 0.01)
        >>> loop = rp.interconnect([plant, ctrl], inplist=[], outlist=["y", "u"])
        >>> eng = rp.ensemble.StackedSystem(loop).bind({}, 2)
        >>> eng.Ts, eng.hybrid
        (0.01, True)
        >>> eng.sample(0.0, np.array([[0.2, -0.2], [0.0, 0.0]]))  # z1 = z0 - Ts*kd*S_M1[...]
        array([[ 0.2 , -0.2 ],
               [-0.03,  0.03]])
        """
        Xn = X.copy()
        self.compiled_sample(X.ndim)(t, X, e, k, Xn)
        return Xn

    def compiled_sample(self, ndim: int = 2) -> Any:
        """The generated ``sample(t, X, e, k, Xn) -> Y`` behind :meth:`sample`.

        Parameters
        ----------
        ndim : {1, 2}, default 2
            Dimensions of the states it will get ((n,) or (n, N)).

        Returns
        -------
        callable
            ``sample(t, X, e, k, Xn)``: runs the discrete blocks due at
            instant ``k`` (their outputs held until the next instant, their
            new states written into the rows of ``Xn``) and returns the block
            outputs Y at the instant, which equal the block outputs of the
            right-hand side at ``(t, X)`` once every discrete block has run.

        Examples
        --------
        >>> import numpy as np, robustpi as rp
        >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
        >>> plant = rp.plants.first_order(lambda y, t, p: 0.5 * np.sin(t))
        >>> ctrl = rp.digital.discretize(rp.controllers.robust_pi(g), 0.01)
        >>> loop = rp.interconnect([plant, ctrl], inplist=[], outlist=["y", "u"])
        >>> eng = rp.ensemble.StackedSystem(loop).bind({}, 1)
        >>> X = np.array([0.2, 0.0])
        >>> Xn = X.copy()
        >>> Y = eng.compiled_sample(1)(0.0, X, None, 0, Xn)
        >>> bool(np.array_equal(Xn, eng.sample(0.0, X)))
        True
        """
        return self.function("sample", ndim)

    def _all_run_at(self, k: int) -> bool:
        """Whether every discrete block runs at instant ``k`` (k a multiple of each period)."""
        return all(k % m == 0 for m in self._every.values())

    def _needed(self) -> set[int]:
        """Blocks whose outputs the state derivatives need (directly or through feedthrough).

        The rates of the continuous states read the inputs of their blocks;
        those inputs read block outputs, and a feedthrough block's output
        reads its own inputs in turn. Blocks outside this set (pure
        observers, outputs only for the response) are skipped by the
        derivative-only right-hand side.
        """
        rows = np.zeros(self._nu, dtype=bool)
        for b in self._stateful:
            rows[b.us] = True
        needed: set[int] = set()
        while True:
            cols = np.any(self.connect_map[rows] != 0, axis=0)
            new = {b.index for b in self.leaves if b.noutputs and np.any(cols[b.ys])} - needed
            if not new:
                return needed
            needed |= new
            for b in self.leaves:
                if b.index in new and b.feedthrough:
                    rows[b.us] = True

    def plan(self, kind: str, ndim: int = 2) -> _plan.Plan:
        """The evaluation plan of one call of variant ``kind`` (:data:`._plan.KINDS`).

        Parameters
        ----------
        kind : {"rhs", "derivatives", "signals", "instant signals", "sample"}
            The variant: :meth:`compiled_rhs` (full, or ``derivatives_only``),
            :meth:`signals` (between or at sample instants), :meth:`compiled_sample`.
        ndim : {1, 2}, default 2
            1 for one sample in python-control's layout (n,), 2 for (n, N).

        Returns
        -------
        robustpi.ensemble._plan.Plan
            The blocks in evaluation order, their input gathers and update calls.

        Examples
        --------
        >>> import numpy as np, robustpi as rp
        >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
        >>> plant = rp.plants.first_order(lambda y, t, p: 0.5 * np.sin(t))
        >>> eng = rp.ensemble.StackedSystem(rp.discontinuous.closed_loop(
        ...     plant, rp.controllers.robust_pi(g)))
        >>> [(eng.leaves[o.block].name, o.mode) for o in eng.plan("rhs").outputs]
        [('plant', 'call'), ('ctrl', 'joint')]
        """
        return _plan.build(self, kind, ndim == 1)

    def function(self, kind: str, ndim: int = 2) -> Any:
        """The generated function of :meth:`plan` (``kind``, ``ndim``), made once and cached.

        Its source is registered with :mod:`linecache`: tracebacks and debuggers
        show the generated lines.

        Parameters
        ----------
        kind : {"rhs", "derivatives", "signals", "instant signals", "sample"}
            The variant (:meth:`plan`).
        ndim : {1, 2}, default 2
            Dimensions of the states it will get ((n,) or (n, N)).

        Returns
        -------
        callable
            ``f(t, X, e, out)``, or ``f(t, X, e, k, Xn)`` for "sample".

        Examples
        --------
        >>> import numpy as np, robustpi as rp
        >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
        >>> eng = rp.ensemble.StackedSystem(rp.controllers.robust_pi(g))
        >>> dX, Y = eng.function("rhs", 1)(0.0, np.array([0.0]), np.array([0.2]), None)
        >>> dX, Y
        (array([-3.]), array([-9.]))
        """
        key = (kind, ndim == 1)
        fn = self._plan_cache.get(key)
        if fn is None:
            fn = _plan.emit(self.plan(kind, ndim), self)
            if kind in ("rhs", "derivatives") and _fused.enabled():
                fn = _fused.wrap(self, kind, ndim == 1, fn)  # the tape, if verified
            self._plan_cache[key] = fn
        return fn

    def compiled_report(self) -> _fused.FusedReport:
        """Whether the right-hand side runs on a tape (compiled), and why not if it does not.

        The tape is used (numba installed, unless ``ROBUSTPI_FUSED=0`` or
        ``ROBUSTPI_COMPILED=0``) when every block of the loop traces.

        Returns
        -------
        robustpi.ensemble._fused.FusedReport
            ``compiled``, ``reason`` (why not), ``blocks`` (per block: "traced",
            "linear", "held", "state" or why it does not trace), ``compile_seconds``
            (the trace and tape build: nothing compiles per loop), ``max_error`` (in
            units of 1e-12 relative), ``digest`` and ``source`` (the tape's listing).

        Notes
        -----
        With numba installed (and neither ``ROBUSTPI_FUSED=0`` nor
        ``ROBUSTPI_COMPILED=0``), the "rhs" and "derivatives" functions of a loop whose
        blocks all trace run on a tape made from the block functions
        (:mod:`robustpi.ensemble._fused`), which one compiled interpreter evaluates
        (:mod:`robustpi.ensemble._tape`), verified against the numpy plan before it is
        used; otherwise they are the numpy plan's.

        Examples
        --------
        >>> import numpy as np, robustpi as rp
        >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
        >>> eng = rp.ensemble.StackedSystem(rp.controllers.robust_pi(g))
        >>> rep = eng.compiled_report()
        >>> rep.compiled or bool(rep.reason)
        True
        """
        return _fused.report(self)

    def derivatives(
        self, t: float, X: np.ndarray, e: np.ndarray | None = None, out: np.ndarray | None = None
    ) -> np.ndarray:
        """dX/dt, shape of ``X``, written into ``out`` if given (0 for discrete states).

        Parameters
        ----------
        t : float
            Time.
        X : ndarray, shape (nstates,) or (nstates, N)
            Stacked state: one column per sample (the rows follow
            ``state_labels``), or one sample in python-control's layout.
        e : ndarray, shape (ninputs,) or (ninputs, 1), optional
            External inputs of the system at ``t`` (None when it has none).
        out : ndarray, optional
            Array of the shape of ``X`` to write dX/dt into (a view of the
            solver's flat buffer); a new array when None.

        Returns
        -------
        ndarray
            dX/dt, the shape of ``X`` (``out`` when given).

        Raises
        ------
        ValueError
            If a block's function returns an array of the wrong shape (it
            does not broadcast over the sample axis).

        Examples
        --------
        See the class's example.

        >>> import numpy as np, robustpi as rp
        >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
        >>> eng = rp.ensemble.StackedSystem(rp.controllers.robust_pi(g))
        >>> eng.derivatives(0.0, np.array([0.0]), np.array([0.2]))   # dz = -kd*S_M1[...]
        array([-3.])
        """
        return self.compiled_rhs(X.ndim, derivatives_only=True)(t, X, e, out)

    def compiled_rhs(self, ndim: int = 2, derivatives_only: bool = False) -> Any:
        """The generated ``rhs(t, X, e, out) -> (dX, Y)`` of :meth:`derivatives`.

        Parameters
        ----------
        ndim : {1, 2}, default 2
            The number of dimensions of the states it will get: 1 for one
            sample in python-control's own layout (n,), 2 for (n, N).
        derivatives_only : bool, default False
            Return ``rhs(t, X, e, out) -> dX`` that evaluates only the block
            outputs the derivatives read (what an integrator's inner stages
            need); the same dX as the full function.

        Returns
        -------
        callable
            ``rhs(t, X, e, out)`` returning dX/dt and the block outputs Y
            (ny, ...), or dX/dt alone; generated once per variant and cached.

        Examples
        --------
        >>> import numpy as np, robustpi as rp
        >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
        >>> plant = rp.plants.first_order(lambda y, t, p: 0.5 * np.sin(t))
        >>> loop = rp.discontinuous.closed_loop(plant, rp.controllers.robust_pi(g))
        >>> eng = rp.ensemble.StackedSystem(loop)
        >>> x = np.array([0.2, 0.0])
        >>> dX, Y = eng.compiled_rhs(1)(0.0, x, None, None)
        >>> bool(np.array_equal(eng.compiled_rhs(1, derivatives_only=True)(0.0, x, None, None), dX))
        True
        """
        return self.function("derivatives" if derivatives_only else "rhs", ndim)

    def flat_rhs(self, t: float, z: np.ndarray, e: np.ndarray | None = None) -> np.ndarray:
        """Right-hand side on the flat sample-major state, for solve_ivp.

        Parameters
        ----------
        t : float
            Time.
        z : ndarray, shape (N*nstates,)
            Flat sample-major state (:meth:`flatten`).
        e : ndarray, shape (ninputs,) or (ninputs, 1), optional
            External inputs of the system at ``t`` (None when it has none).

        Returns
        -------
        ndarray, shape (N*nstates,)
            dz/dt in the same layout.
        """
        if self.nsamples == 1:
            return self.compiled_rhs(1, True)(t, z, e, None)
        flat = np.empty(self.nsamples * self.nstates)
        self.compiled_rhs(2, True)(t, self.unflatten(z), e, flat.reshape(self.nsamples, -1).T)
        return flat

    def outputs(self, t: float, X: np.ndarray, e: np.ndarray | None = None) -> np.ndarray:
        """System outputs (noutputs, N): ``output_map @ [Y; U]`` composed down to the leaves.

        Parameters
        ----------
        t : float
            Time.
        X : ndarray, shape (nstates,) or (nstates, N)
            Stacked state: one column per sample (the rows follow
            ``state_labels``), or one sample in python-control's layout.
        e : ndarray, shape (ninputs,) or (ninputs, 1), optional
            External inputs of the system at ``t`` (None when it has none).

        Returns
        -------
        ndarray
            The outputs, (noutputs, N), or (noutputs,) for a 1-D ``X``.
        """
        Y, _ = self.signals(t, X, e)
        y = self._out_y @ Y
        if self.ninputs and e is not None:
            y = y + self._out_e @ (e.reshape(-1) if X.ndim == 1 else e)
        return y

    # -- stacked layout -------------------------------------------------------
    def unflatten(self, z: np.ndarray) -> np.ndarray:
        """Flat sample-major state (N*nstates,) -> (nstates, N) view ((nstates,) if N = 1).

        Parameters
        ----------
        z : ndarray, shape (N*nstates,)
            Flat sample-major state (:meth:`flatten`).

        Returns
        -------
        ndarray
            A view of ``z``, (nstates, N), or ``z`` itself when N = 1.
        """
        if self.nsamples == 1:
            return z
        return z.reshape(self.nsamples, self.nstates).T

    def flatten(self, X: np.ndarray) -> np.ndarray:
        """(nstates, N) or (nstates,) -> flat sample-major state (N*nstates,).

        Parameters
        ----------
        X : ndarray, shape (nstates,) or (nstates, N)
            Stacked state: one column per sample (the rows follow
            ``state_labels``), or one sample in python-control's layout.

        Returns
        -------
        ndarray, shape (N*nstates,)
            A new array: sample 0's states, then sample 1's, ...

        Examples
        --------
        >>> import numpy as np, robustpi as rp
        >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
        >>> plant = rp.plants.first_order(lambda y, t, p: 0.5 * np.sin(t))
        >>> loop = rp.discontinuous.closed_loop(plant, rp.controllers.robust_pi(g))
        >>> eng = rp.ensemble.StackedSystem(loop).bind({}, 2)
        >>> z = eng.flatten(np.array([[1.0, 2.0], [10.0, 20.0]]))
        >>> z, eng.unflatten(z)
        (array([ 1., 10.,  2., 20.]), array([[ 1.,  2.],
               [10., 20.]]))
        """
        if X.ndim == 1:
            return np.array(X, dtype=float)
        return np.ascontiguousarray(X.T).reshape(-1)

    def jacobian(self, t: float, z: np.ndarray, e: np.ndarray | None = None) -> sp.csc_matrix:
        """Block-diagonal finite-difference Jacobian of :meth:`flat_rhs` (csc).

        State i of every sample is perturbed at once, so the whole Jacobian costs
        nstates + 1 right-hand-side calls.

        Parameters
        ----------
        t : float
            Time.
        z : ndarray, shape (N*nstates,)
            Flat sample-major state (:meth:`flatten`).
        e : ndarray, shape (ninputs,) or (ninputs, 1), optional
            External inputs of the system at ``t`` (None when it has none).

        Returns
        -------
        scipy.sparse.csc_matrix, shape (N*nstates, N*nstates)
            The block-diagonal Jacobian, one nstates-by-nstates block per sample.

        Notes
        -----
        nstates + 1 calls is the minimum for n-by-n blocks (the column grouping
        scipy's ``num_jac`` finds from :meth:`jac_sparsity`, without its sparse
        bookkeeping). Forward differences with step sqrt(eps)*max(1, |x|):
        accurate enough for the Newton iterations of BDF [1]_ and Radau, which
        only need an approximation.

        References
        ----------
        .. [1] L. F. Shampine and M. W. Reichelt, "The MATLAB ODE suite", *SIAM J. Sci.
               Comput.* 18(1), 1-22, 1997.

        """
        n, N = self.nstates, self.nsamples
        blocks = self.jacobian_blocks(t, z, e).transpose(2, 1, 0)  # [k, col, row]
        if self._csc_index is None or self._csc_index[0].size != N * n * n:
            rows = (np.arange(N)[:, None, None] * n + np.arange(n)[None, None, :])
            indices = np.broadcast_to(rows, (N, n, n)).reshape(-1)
            indptr = np.arange(0, N * n * n + 1, n)
            self._csc_index = (indices, indptr)
        indices, indptr = self._csc_index
        return sp.csc_matrix((np.ascontiguousarray(blocks).reshape(-1), indices, indptr),
                             shape=(N * n, N * n))

    def jacobian_blocks(self, t: float, z: np.ndarray, e: np.ndarray | None = None
                        ) -> np.ndarray:
        """The per-sample Jacobians of :meth:`flat_rhs`, layout (n, n, N): J[row, col, k].

        Forward differences, state i of every sample perturbed at once
        (nstates + 1 stacked calls); see :meth:`jacobian`.

        Parameters
        ----------
        t : float
            Time.
        z : ndarray, shape (N*nstates,)
            Flat sample-major state (:meth:`flatten`).
        e : ndarray, shape (ninputs,) or (ninputs, 1), optional
            External inputs of the system at ``t`` (None when it has none).

        Returns
        -------
        ndarray, shape (nstates, nstates, N)
            J[row, col, k] = d(dX[row, k]/dt) / dX[col, k].
        """
        return self.state_jacobian(t, z.reshape(self.nsamples, self.nstates).T, e)

    def state_jacobian(self, t: float | np.ndarray, X: np.ndarray,
                       e: np.ndarray | None = None, f0: np.ndarray | None = None
                       ) -> np.ndarray:
        """The per-sample Jacobians at states in the stacked layout, (n, n, N).

        The finite differences of :meth:`jacobian_blocks` (which calls this),
        for states (n, N) and a time that may be one per sample.

        Parameters
        ----------
        t : float or ndarray, shape (N,)
            Time, or each sample's time (when the blocks broadcast over it).
        X : ndarray, shape (nstates, N)
            Stacked states, one column per sample.
        e : ndarray, shape (ninputs, 1) or (ninputs, N), optional
            External inputs (None when the system has none).
        f0 : ndarray, shape (nstates, N), optional
            The right-hand side at (t, X), when the caller has it (saves a call).

        Returns
        -------
        ndarray, shape (nstates, nstates, N)
            J[row, col, k] = d(dX[row, k]/dt) / dX[col, k].
        """
        n, N = X.shape
        rhs = self.compiled_rhs(2, True)
        if f0 is None:
            f0 = rhs(t, X, e, None)
        J = np.empty((n, n, N))
        for i in range(n):
            h = finite_difference_step(X[i])
            Xp = X.copy()
            Xp[i] += h
            J[:, i, :] = (rhs(t, Xp, e, None) - f0) / h
        return J

    def jac_sparsity(self) -> sp.csr_matrix:
        """Block-diagonal Jacobian sparsity of the flat state, one full block per sample."""
        n = self.nstates
        return sp.kron(sp.eye(self.nsamples, format="csr"), np.ones((n, n)), format="csr")

    def __repr__(self) -> str:
        order = " -> ".join(b.name for b in self.order)
        return f"<StackedSystem {self.name}: {self.nstates} states, order {order}>"
