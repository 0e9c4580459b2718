"""BDF and Radau with batched linear algebra for block-diagonal Jacobians.

The stacked ensemble's Jacobian is block diagonal, one n-by-n block per
sample (sample-major state layout). scipy's BDF and Radau factor the Newton
matrix ``I - c*J`` of the whole stack with a general sparse LU (SuperLU) and
solve with it at every Newton iteration. Here the same matrix is split into
its N blocks, inverted in one batched LAPACK call, and every solve is one
batched matrix-vector product. Everything else (step size and order control,
error estimate, Newton iteration) is scipy's own: the subclasses only replace
the two linear-algebra callables the scipy solvers keep as ``self.lu`` and
``self.solve_lu``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.integrate import BDF, Radau

__all__ = ["BlockBDF", "BlockRadau", "block_inverse"]


def block_inverse(A: Any, nblocks: int, size: int) -> np.ndarray:
    """Inverses of the diagonal blocks of a block-diagonal matrix, shape (N, n, n).

    Raises
    ------
    ValueError
        If ``A`` has entries outside its diagonal blocks.
    """
    coo = sp.coo_matrix(A)
    k = coo.row // size
    if np.any(coo.col // size != k):
        raise ValueError("matrix is not block diagonal with the given block size")
    blocks = np.zeros((nblocks, size, size), dtype=coo.dtype)
    blocks[k, coo.row % size, coo.col % size] = coo.data
    return np.linalg.inv(blocks)


def _install(solver: Any, nblocks: int, size: int) -> None:
    if not (hasattr(solver, "lu") and hasattr(solver, "solve_lu")):  # pragma: no cover
        return  # a scipy without these hooks: keep its sparse LU

    def lu(A: Any) -> np.ndarray:
        solver.nlu += 1
        return block_inverse(A, nblocks, size)

    def solve_lu(inv: np.ndarray, b: np.ndarray) -> np.ndarray:
        x = np.einsum("kij,kj->ki", inv, b.reshape(nblocks, size))
        return x.reshape(b.shape)

    solver.lu, solver.solve_lu = lu, solve_lu


class BlockBDF(BDF):
    """scipy's BDF with batched block-diagonal linear algebra.

    Extra parameter ``block_size`` (n): the Jacobian must be block diagonal
    with n-by-n blocks; pass a callable ``jac`` returning it.
    """

    def __init__(self, fun: Any, t0: float, y0: np.ndarray, t_bound: float, *,
                 block_size: int, **options: Any) -> None:
        super().__init__(fun, t0, y0, t_bound, **options)
        _install(self, y0.size // block_size, block_size)


class BlockRadau(Radau):
    """scipy's Radau IIA with batched block-diagonal linear algebra (see :class:`BlockBDF`)."""

    def __init__(self, fun: Any, t0: float, y0: np.ndarray, t_bound: float, *,
                 block_size: int, **options: Any) -> None:
        super().__init__(fun, t0, y0, t_bound, **options)
        _install(self, y0.size // block_size, block_size)
