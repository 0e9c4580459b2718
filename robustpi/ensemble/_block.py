"""BDF and Radau with batched linear algebra for block-diagonal Jacobians.

The stacked ensemble's Jacobian is block diagonal, one n-by-n block per
sample (sample-major state layout). scipy's BDF and Radau factor the Newton
matrix ``I - c*J`` of the whole stack with a general sparse LU (SuperLU) and
solve with it at every Newton iteration. Here the same matrix is split into
its N blocks, inverted at once, and every solve is one batched
matrix-vector product (:mod:`robustpi.ensemble._linalg`). Everything else
(step size and order control, error estimate, Newton iteration) is scipy's
own: the subclasses only replace the two linear-algebra callables the scipy
solvers keep as ``self.lu`` and ``self.solve_lu``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.integrate import BDF, Radau

from ._linalg import inverse, solve

__all__ = ["BlockBDF", "BlockRadau", "block_inverse"]


_PATTERNS: dict[tuple[int, int], np.ndarray] = {}
"""Row indices of a csc matrix with full diagonal blocks, by (N, n)."""


def _blocks(A: Any, nblocks: int, size: int) -> np.ndarray:
    """The diagonal blocks of a block-diagonal sparse matrix, layout (N, n, n).

    A csc matrix with exactly the block pattern (what the engine's Jacobian,
    and scipy's ``I - c*J`` of it, are) is read off its data array; anything
    else goes through COO.

    Raises
    ------
    ValueError
        If ``A`` has entries outside its diagonal blocks.
    """
    if sp.issparse(A) and A.format == "csc" and A.nnz == nblocks * size * size \
            and A.has_sorted_indices:
        key = (nblocks, size)
        expect = _PATTERNS.get(key)
        if expect is None:
            rows = np.arange(nblocks)[:, None, None] * size + np.arange(size)[None, None, :]
            expect = _PATTERNS[key] = np.broadcast_to(rows, (nblocks, size, size)).reshape(-1)
        if np.array_equal(A.indices, expect):  # [k, col, row] order
            return A.data.reshape(nblocks, size, size).transpose(0, 2, 1)
    coo = sp.coo_matrix(A)
    k = coo.row // size
    if np.any(coo.col // size != k):
        raise ValueError("matrix is not block diagonal with the given block size")
    blocks = np.zeros((nblocks, size, size), dtype=coo.dtype)
    blocks[k, coo.row % size, coo.col % size] = coo.data
    return blocks


def _inverse_t(blocks: np.ndarray) -> np.ndarray:
    """Inverses of (N, n, n) blocks, in the layout (n, n, N)."""
    return inverse(np.ascontiguousarray(blocks.transpose(1, 2, 0)))


def block_inverse(A: Any, nblocks: int, size: int) -> np.ndarray:
    """Inverses of the diagonal blocks of a block-diagonal matrix, shape (N, n, n).

    Parameters
    ----------
    A : sparse matrix, shape (N*n, N*n)
        Block diagonal with n-by-n blocks.
    nblocks, size : int
        N and n.

    Returns
    -------
    ndarray, shape (N, n, n)

    Raises
    ------
    ValueError
        If ``A`` has entries outside its diagonal blocks.

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> from robustpi.ensemble._block import block_inverse
    >>> A = sp.block_diag([np.array([[2.0, 1.0], [0.0, 4.0]])] * 3, format="csc")
    >>> bool(np.allclose(block_inverse(A, 3, 2)[0], [[0.5, -0.125], [0.0, 0.25]]))
    True
    """
    return np.ascontiguousarray(_inverse_t(_blocks(A, nblocks, size)).transpose(2, 0, 1))


class _Blocks:
    """A block-diagonal matrix held as its blocks, layout (n, n, N): B[row, col, k].

    Supports exactly the arithmetic scipy's BDF and Radau do with their
    Jacobian ``J`` and identity ``I`` (``c * J``, ``s * I - J``,
    ``I - c * J``), so the Newton matrices never become sparse matrices.
    """

    __slots__ = ("b",)
    __array_ufunc__ = None  # numpy scalars defer to __rmul__

    def __init__(self, b: np.ndarray) -> None:
        self.b = b

    def __mul__(self, c: Any) -> _Blocks:
        return _Blocks(c * self.b)

    __rmul__ = __mul__

    @property
    def shape(self) -> tuple[int, int]:
        n, _, N = self.b.shape
        return (N * n, N * n)


class _Eye:
    """``s`` times the identity, for :class:`_Blocks` arithmetic."""

    __slots__ = ("s", "n")
    __array_ufunc__ = None

    def __init__(self, s: Any, n: int) -> None:
        self.s, self.n = s, n

    def __mul__(self, c: Any) -> _Eye:
        return _Eye(c * self.s, self.n)

    __rmul__ = __mul__

    def __sub__(self, other: _Blocks) -> _Blocks:
        out = np.negative(other.b, dtype=np.result_type(other.b.dtype, self.s))
        d = np.arange(self.n)
        out[d, d] += self.s
        return _Blocks(out)


def _install(solver: Any, nblocks: int, size: int, block_jac: Any = None) -> None:
    if not (hasattr(solver, "lu") and hasattr(solver, "solve_lu")):  # pragma: no cover
        return  # a scipy without these hooks: keep its sparse LU

    if block_jac is not None and hasattr(solver, "jac") and hasattr(solver, "J") \
            and hasattr(solver, "I"):
        # The Jacobian as blocks: c*J and I - c*J stay (n, n, N) arrays.
        def jac(t: float, y: np.ndarray, *_: Any) -> _Blocks:
            solver.njev += 1
            return _Blocks(block_jac(t, y))

        solver.jac = jac
        solver.J = _Blocks(block_jac(solver.t, solver.y))
        solver.I = _Eye(1.0, size)

    def lu(A: Any) -> np.ndarray:
        solver.nlu += 1
        if isinstance(A, _Blocks):
            return inverse(A.b)
        return inverse(np.ascontiguousarray(_blocks(A, nblocks, size).transpose(1, 2, 0)))

    solver.lu, solver.solve_lu = lu, solve


class BlockBDF(BDF):
    """scipy's BDF with batched block-diagonal linear algebra.

    Extra parameters ``block_size`` (n): the Jacobian must be block diagonal
    with n-by-n blocks; pass a callable ``jac`` returning it; and optionally
    ``block_jac(t, y)`` returning the blocks themselves, (n, n, N) with
    B[row, col, k] (then the Newton matrices are formed block by block,
    never as sparse matrices).
    """

    def __init__(self, fun: Any, t0: float, y0: np.ndarray, t_bound: float, *,
                 block_size: int, block_jac: Any = None, **options: Any) -> None:
        super().__init__(fun, t0, y0, t_bound, **options)
        _install(self, y0.size // block_size, block_size, block_jac)


class BlockRadau(Radau):
    """scipy's Radau IIA with batched block-diagonal linear algebra (see :class:`BlockBDF`)."""

    def __init__(self, fun: Any, t0: float, y0: np.ndarray, t_bound: float, *,
                 block_size: int, block_jac: Any = None, **options: Any) -> None:
        super().__init__(fun, t0, y0, t_bound, **options)
        _install(self, y0.size // block_size, block_size, block_jac)
