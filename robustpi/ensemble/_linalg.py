"""Small batched linear algebra of the engine: N independent n-by-n systems, n small.

The stacked ensemble's Newton matrices are block diagonal, one n-by-n block
``I - c*J_k`` per sample. Every implicit method of the engine inverts those
blocks and multiplies by the inverses, and this module is the one place that
does it:

* :func:`inverse` and :func:`solve` for the numpy callers (scipy's BDF and
  Radau on the stack, :mod:`robustpi.ensemble._block`): whole-array
  operations over the sample axis, closed forms for n <= 3 and batched LAPACK
  above;
* :func:`invert`, one matrix at a time as plain loops, the kernel the
  compiled per-sample BDF (:mod:`robustpi.ensemble._sample_bdf`) calls from
  numba code for each sample in turn.

The two agree with ``numpy.linalg.inv`` / ``numpy.linalg.solve`` to
round-off (tests/test_sample_bdf.py); they are different algorithms
(closed forms against Gauss-Jordan elimination), each the fast one for its
caller, so their last bits differ.
"""

from __future__ import annotations

import numpy as np

__all__ = ["inverse", "solve", "invert"]


def _inverse_3(M: np.ndarray) -> np.ndarray:
    """Inverses of (3, 3, N) matrices by the adjugate (7x faster than batched LAPACK)."""
    a, b, c = M[0]
    d, e, f = M[1]
    g, h, i = M[2]
    c00, c01, c02 = e * i - f * h, c * h - b * i, b * f - c * e
    det = a * c00 + d * c01 + g * c02
    out = np.empty_like(M)
    out[0, 0], out[0, 1], out[0, 2] = c00, c01, c02
    out[1, 0], out[1, 1], out[1, 2] = f * g - d * i, a * i - c * g, c * d - a * f
    out[2, 0], out[2, 1], out[2, 2] = d * h - e * g, b * g - a * h, a * e - b * d
    out /= det
    return out


def inverse(M: np.ndarray) -> np.ndarray:
    """Inverses of N small matrices held in the layout (n, n, N).

    Parameters
    ----------
    M : ndarray, shape (n, n, N)
        ``M[:, :, k]`` is the k-th matrix (entries contiguous over samples);
        real or complex.

    Returns
    -------
    ndarray, shape (n, n, N)
        The inverses, same layout. A singular matrix gives non-finite
        entries (n <= 3) or raises (n > 3, LAPACK).

    Raises
    ------
    numpy.linalg.LinAlgError
        For n > 3 when a matrix is singular.

    Examples
    --------
    >>> import numpy as np
    >>> M = np.array([[4.0, 2.0], [2.0, 2.0]])[:, :, None].repeat(3, axis=2)
    >>> inverse(M)[:, :, 0].tolist()
    [[0.5, -0.5], [-0.5, 1.0]]
    """
    n = M.shape[0]
    if n == 1:
        return 1.0 / M
    if n == 2:
        det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
        return np.stack([np.stack([M[1, 1], -M[0, 1]]), np.stack([-M[1, 0], M[0, 0]])]) / det
    if n == 3:
        return _inverse_3(M)
    return np.ascontiguousarray(np.linalg.inv(M.transpose(2, 0, 1)).transpose(1, 2, 0))


def solve(inv: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x_k = inv_k @ b_k for every sample k, with ``b`` flat and sample-major.

    Parameters
    ----------
    inv : ndarray, shape (n, n, N)
        The inverses (:func:`inverse`).
    b : ndarray, shape (N*n,) or (N*n, m)
        Right-hand sides, sample k's in rows k*n .. k*n + n - 1 (the stacked
        state layout of scipy's solvers on the ensemble).

    Returns
    -------
    ndarray, same shape as ``b``

    Examples
    --------
    >>> import numpy as np
    >>> inv = inverse(np.array([[4.0, 2.0], [2.0, 2.0]])[:, :, None].repeat(2, axis=2))
    >>> solve(inv, np.array([2.0, 2.0, 4.0, 2.0])).tolist()
    [0.0, 1.0, 1.0, 0.0]
    """
    n = inv.shape[0]
    if n == 1:
        return inv[0, 0] * b
    B = b.reshape(-1, n)  # [k, i]
    out = np.empty(B.shape, dtype=np.result_type(inv, b))
    if n == 2:
        b0, b1 = B[:, 0], B[:, 1]
        out[:, 0] = inv[0, 0] * b0 + inv[0, 1] * b1
        out[:, 1] = inv[1, 0] * b0 + inv[1, 1] * b1
    elif n == 3:
        b0, b1, b2 = B[:, 0], B[:, 1], B[:, 2]
        for i in range(3):
            out[:, i] = inv[i, 0] * b0 + inv[i, 1] * b1 + inv[i, 2] * b2
    else:
        np.einsum("ijk,kj->ki", inv, B, out=out)
    return out.reshape(b.shape)


def invert(M: np.ndarray, out: np.ndarray) -> None:
    """``out`` = the inverse of one small matrix ``M`` (Gauss-Jordan, partial pivoting).

    The kernel of the compiled per-sample BDF (numba compiles it with the
    BDF's kernels; called from plain Python it runs as it reads). ``M`` is
    destroyed.

    Parameters
    ----------
    M : ndarray, shape (n, n)
        The matrix (overwritten).
    out : ndarray, shape (n, n)
        Receives the inverse. A singular ``M`` gives non-finite entries (the
        Newton iteration then fails, as with scipy's LU of a singular
        matrix).

    Examples
    --------
    >>> import numpy as np
    >>> out = np.empty((2, 2))
    >>> invert(np.array([[4.0, 2.0], [2.0, 2.0]]), out)
    >>> out.tolist()
    [[0.5, -0.5], [-0.5, 1.0]]
    """
    n = M.shape[0]
    for i in range(n):
        for j in range(n):
            out[i, j] = 1.0 if i == j else 0.0
    for col in range(n):
        p = col
        big = abs(M[col, col])
        for r in range(col + 1, n):
            if abs(M[r, col]) > big:
                big, p = abs(M[r, col]), r
        if p != col:
            for j in range(n):
                M[col, j], M[p, j] = M[p, j], M[col, j]
                out[col, j], out[p, j] = out[p, j], out[col, j]
        piv = M[col, col]
        for j in range(n):
            M[col, j] /= piv
            out[col, j] /= piv
        for r in range(n):
            if r != col:
                f = M[r, col]
                if f != 0.0:
                    for j in range(n):
                        M[r, j] -= f * M[col, j]
                        out[r, j] -= f * out[col, j]
