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
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np
import scipy.sparse as sp

from ..simulation import check_distinct_params
from ._feedthrough import reads_input
from ._flatten import flatten

__all__ = ["StackedSystem", "EnsembleSimulationError"]


class EnsembleSimulationError(RuntimeError):
    """Integration of an ensemble failed; names the failing sample(s).

    Attributes
    ----------
    samples : list of int
        Indices (in the whole ensemble) of the samples that failed.
    time : float
        Time of the failure.
    params : list of dict
        The sampled parameter values of each failing sample.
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


def _is_linear(sys: Any) -> bool:
    return isinstance(sys, ct.StateSpace)


def _leaf(sys: Any, name: str, index: int, offsets: tuple[int, int, int], base: dict) -> _Leaf:
    xo, uo, yo = offsets
    if ct.isdtime(sys, strict=True):
        raise TypeError(f"block '{name}' is discrete time; the ensemble engine is continuous time")
    if _is_linear(sys):
        mats = tuple(np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
        feed = bool(np.any(mats[3])) and sys.ninputs > 0
    elif isinstance(sys, ct.NonlinearIOSystem):
        mats = None
        declared = getattr(sys, "direct_feedthrough", None)
        feed = sys.ninputs > 0 and sys.noutputs > 0 and (
            reads_input(sys.outfcn) if declared is None else bool(declared)
        )
    else:
        raise TypeError(f"block '{name}' of type {type(sys).__name__} is not an I/O system")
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
    )


def _order(leaves: list[_Leaf], connect_map: np.ndarray) -> list[_Leaf]:
    """Blocks without feedthrough first, then feedthrough blocks topologically sorted."""
    first = [b for b in leaves if not b.feedthrough]
    pending = [b for b in leaves if b.feedthrough]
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

    Raises
    ------
    ValueError
        If the blocks with direct feedthrough form an algebraic loop.
    TypeError
        If the system or one of its blocks is discrete time.

    Notes
    -----
    A nonlinear block counts as direct feedthrough unless its output function
    provably never reads ``u`` (:func:`robustpi.ensemble._feedthrough.reads_input`)
    or the block has an attribute ``direct_feedthrough = False``; a linear
    block when its D matrix is nonzero. python-control needs no such
    knowledge because it iterates ``len(syslist) + 1`` passes per call. Blocks
    without feedthrough are evaluated first and their output functions get
    zeros for ``u`` (which they do not read).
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
        self.nstates = int(sys.nstates)
        self.ninputs = int(sys.ninputs)
        self.noutputs = int(sys.noutputs)
        self._nu = self.connect_map.shape[0]
        self._ny = self.connect_map.shape[1]
        self._plans = [self._plan(b.us) for b in leaves]
        self._plan_all = self._plan(slice(0, self._nu))
        self.known_params = set().union(*(b.base_params for b in leaves))
        self.state_labels = list(sys.state_labels)
        self.output_labels = list(sys.output_labels)
        self.input_labels = list(sys.input_labels)
        self.name = sys.name
        self.nsamples = 1
        self.params: dict[str, Any] = {}
        self._local_of = [dict(b.base_params) for b in leaves]
        self._csc_index: tuple[np.ndarray, np.ndarray] | None = None

    def _plan(self, rows: slice) -> tuple:
        """How to form the inputs ``rows``: a row selection if every row copies one output."""
        cm, im = self.connect_map[rows], self.input_map[rows]
        single = np.count_nonzero(cm, axis=1) == 1
        if cm.shape[0] and np.all(single) and np.all(cm[cm != 0] == 1) and not np.any(im):
            return ("take", np.argmax(cm != 0, axis=1))
        return ("mat", cm, im)

    # -- parameters -----------------------------------------------------------
    def bind(self, params: Mapping[str, Any], nsamples: int) -> StackedSystem:
        """A copy bound to user params (scalars or (N,) arrays) and N samples.

        Every block gets ``block.params | interconnection.params | params``,
        as python-control's ``InterconnectedSystem._update_params`` does. The
        compiled structure is shared; ``self`` is not changed, so bound
        copies can run in parallel threads.

        Raises
        ------
        ValueError
            If a key is no block's parameter, or an array is not of shape (N,).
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
        bound._local_of = [b.base_params | clean for b in self.leaves]
        bound._csc_index = None
        return bound

    # -- evaluation -----------------------------------------------------------
    def _fit(self, value: Any, n: int, leaf: _Leaf, what: str) -> np.ndarray:
        """A block result as an array that broadcasts to (n, N) ((n, N) or (n, 1))."""
        arr = value if isinstance(value, np.ndarray) else np.asarray(value, dtype=float)
        N = self.nsamples
        if arr.ndim == 2 and arr.shape[0] == n and arr.shape[1] in (N, 1):
            return arr
        if arr.ndim <= 1 and arr.size == n:
            return arr.reshape(n, 1)
        if n == 1 and arr.shape == (N,):
            return arr.reshape(1, N)
        raise ValueError(
            f"block '{leaf.name}': {what} has shape {arr.shape}, expected ({n}, {N}) or ({n},); "
            "its functions must broadcast over a trailing sample axis"
        )

    def _output(self, b: _Leaf, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        if b.linear is not None:
            _, _, C, D = b.linear
            return C @ x + D @ u if b.feedthrough else C @ x
        if b.sys.outfcn is None:
            return x[: b.noutputs]
        return self._fit(b.sys.outfcn(t, x, u, self._local_of[b.index]), b.noutputs, b, "output")

    def _update(self, b: _Leaf, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        if b.linear is not None:
            A, B, _, _ = b.linear
            return A @ x + B @ u
        return self._fit(b.sys.updfcn(t, x, u, self._local_of[b.index]), b.nstates, b, "update")

    def signals(
        self, t: float, X: np.ndarray, e: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Block outputs Y (ny, N) and block inputs U (nu, N), each output evaluated once.

        Parameters
        ----------
        t : float
            Time.
        X : ndarray, shape (nstates, N)
            Stacked state.
        e : ndarray, shape (ninputs, N) or (ninputs, 1), or None
            External inputs of the system.
        """
        N = X.shape[1]
        Y = np.zeros((self._ny, N))
        U = np.zeros((self._nu, N))
        ext = self.ninputs > 0 and e is not None
        for b in self.order:
            if b.feedthrough:
                U[b.us] = self._gather(self._plans[b.index], Y, e if ext else None)
            if b.noutputs:
                Y[b.ys] = self._output(b, t, X[b.xs], U[b.us])
        U = self._gather(self._plan_all, Y, e if ext else None)
        return Y, U

    @staticmethod
    def _gather(plan: tuple, Y: np.ndarray, e: np.ndarray | None) -> np.ndarray:
        """Block inputs ``connect_map @ Y + input_map @ e`` (a row copy when the maps select)."""
        if plan[0] == "take":
            return Y[plan[1]]
        out = plan[1] @ Y
        if e is not None:
            out += plan[2] @ e
        return out

    def derivatives(
        self, t: float, X: np.ndarray, e: np.ndarray | None = None, out: np.ndarray | None = None
    ) -> np.ndarray:
        """dX/dt, shape (nstates, N), written into ``out`` if given."""
        Y, U = self.signals(t, X, e)
        dX = np.empty(X.shape) if out is None else out
        for b in self.leaves:
            if b.nstates:
                dX[b.xs] = self._update(b, t, X[b.xs], U[b.us])
        return dX

    def flat_rhs(self, t: float, z: np.ndarray, e: np.ndarray | None = None) -> np.ndarray:
        """Right-hand side on the flat sample-major state, for solve_ivp."""
        flat = np.empty(self.nsamples * self.nstates)
        self.derivatives(t, self.unflatten(z), e, out=flat.reshape(self.nsamples, -1).T)
        return flat

    def outputs(self, t: float, X: np.ndarray, e: np.ndarray | None = None) -> np.ndarray:
        """System outputs (noutputs, N), python-control's ``output_map @ [Y; U]`` composed
        down to the leaves."""
        Y, _ = self.signals(t, X, e)
        y = self._out_y @ Y
        if self.ninputs and e is not None:
            y = y + self._out_e @ e
        return y

    # -- stacked layout -------------------------------------------------------
    def unflatten(self, z: np.ndarray) -> np.ndarray:
        """Flat sample-major state (N*nstates,) -> (nstates, N) view."""
        return z.reshape(self.nsamples, self.nstates).T

    def flatten(self, X: np.ndarray) -> np.ndarray:
        """(nstates, N) -> flat sample-major state (N*nstates,)."""
        return np.ascontiguousarray(X.T).reshape(-1)

    def jacobian(self, t: float, z: np.ndarray, e: np.ndarray | None = None) -> sp.csc_matrix:
        """Block-diagonal finite-difference Jacobian of :meth:`flat_rhs` (csc).

        State i of every sample is perturbed at once, so the whole Jacobian
        costs nstates + 1 right-hand-side calls, the minimum for n-by-n
        blocks (the column grouping scipy's ``num_jac`` finds from
        :meth:`jac_sparsity`, without its sparse bookkeeping). Forward
        differences with step sqrt(eps)*max(1, |x|): accurate enough for the
        Newton iterations of BDF and Radau, which only need an approximation.
        """
        n, N = self.nstates, self.nsamples
        X = self.unflatten(z)
        f0 = self.derivatives(t, X, e)
        blocks = np.empty((N, n, n))  # blocks[k, col, row]
        for i in range(n):
            h = np.sqrt(np.finfo(float).eps) * np.maximum(1.0, np.abs(X[i]))
            Xp = X.copy()
            Xp[i] += h
            blocks[:, i, :] = ((self.derivatives(t, Xp, e) - f0) / h).T
        if self._csc_index is None or self._csc_index[0].size != N * n * n:
            rows = (np.arange(N)[:, None, None] * n + np.arange(n)[None, None, :])
            indices = np.broadcast_to(rows, (N, n, n)).reshape(-1)
            indptr = np.arange(0, N * n * n + 1, n)
            self._csc_index = (indices, indptr)
        indices, indptr = self._csc_index
        return sp.csc_matrix((blocks.reshape(-1), indices, indptr), shape=(N * n, N * n))

    def jac_sparsity(self) -> sp.csr_matrix:
        """Block-diagonal Jacobian sparsity of the flat state, one full block per sample."""
        n = self.nstates
        return sp.kron(sp.eye(self.nsamples, format="csr"), np.ones((n, n)), format="csr")

    def __repr__(self) -> str:
        order = " -> ".join(b.name for b in self.order)
        return f"<StackedSystem {self.name}: {self.nstates} states, order {order}>"
