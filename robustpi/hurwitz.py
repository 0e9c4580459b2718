"""The Routh-Hurwitz test of the surface polynomial, shared by the blocks and the theory.

The sliding surface sigma = x_n + lam_1 x_1 + ... + lam_m x_m of the chain
(Sec. 3.2) is asymptotically stable when the companion matrix A_lam of (34)
is Hurwitz, i.e. when s^m + lam_m s^(m-1) + ... + lam_1 is. The controllers
(:mod:`robustpi.controllers`) declare it as a constraint on their params and
the tuning (:mod:`robustpi.tuning`) checks it before every bound, so the test
lives here, below both.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._validation import real_array

__all__ = ["hurwitz_check", "is_hurwitz", "routh_column"]


def routh_column(lams: Any) -> np.ndarray:
    """First column of the Routh array of s^m + lam_m s^(m-1) + ... + lam_2 s + lam_1.

    Vectorised: ``lams`` has shape (m,) or (m, N) (lam_1 first, a trailing
    sample axis); the result has shape (m + 1,) or (m + 1, N).

    Parameters
    ----------
    lams : array_like, shape (m,) or (m, N)
        The coefficients lam_1, ..., lam_m (lam_1 the constant term), with an
        optional trailing sample axis. Not checked for finiteness: NaN or inf
        propagate into the column (:func:`is_hurwitz` handles them).

    Returns
    -------
    numpy.ndarray, shape (m + 1,) or (m + 1, N)
        The first column of the Routh array, row 0 (the leading 1) first.
        Where a pivot is zero the following rows are not meaningful; the
        polynomial is then not Hurwitz anyway.

    Raises
    ------
    ValueError
        If ``lams`` is not 1-d or 2-d or has no coefficient (naming
        ``lams`` and the shape), or cannot be converted to floats.

    Notes
    -----
    The polynomial is Hurwitz if and only if every entry is > 0 (the
    Routh-Hurwitz criterion [2]_, [3]_; for strict stability a zero entry
    already means "not Hurwitz", so no epsilon rule is needed). This is the
    characteristic polynomial of the companion matrix A_lam of (34) of [1]_
    (:func:`robustpi.tuning.companion`).

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.
    .. [2] E. J. Routh, *A Treatise on the Stability of a Given State of Motion*,
           Macmillan, 1877.
    .. [3] F. R. Gantmacher, *The Theory of Matrices*, vol. 2, Chelsea, 1959, Ch. XV.

    Examples
    --------
    >>> from robustpi.hurwitz import routh_column
    >>> routh_column([1.0, 3.0, 3.0])          # (s + 1)^3: 1, 3, 8/3, 1
    array([1.        , 3.        , 2.66666667, 1.        ])
    """
    lam = np.asarray(lams, dtype=float)
    if lam.ndim not in (1, 2) or lam.shape[0] < 1:
        raise ValueError(f"parameter 'lams' must have shape (m,) or (m, N), got {lam.shape}")
    m = lam.shape[0]
    rest = lam.shape[1:]
    # coefficients a_0 = 1, a_1 = lam_m, ..., a_m = lam_1 of the monic polynomial
    a = np.concatenate([np.ones((1,) + rest), lam[::-1]], axis=0)
    width = m // 2 + 1
    rows = np.zeros((m + 1, width) + rest)
    rows[0, : len(a[0::2])] = a[0::2]
    rows[1, : len(a[1::2])] = a[1::2]
    for i in range(2, m + 1):
        pivot = rows[i - 1, 0]
        safe = np.where(pivot == 0, 1.0, pivot)
        rows[i, :-1] = (pivot * rows[i - 2, 1:] - rows[i - 2, 0] * rows[i - 1, 1:]) / safe
    return rows[:, 0]


def is_hurwitz(lams: Any) -> Any:
    """Whether A_lam of (34) is Hurwitz; a bool, or a bool array over (N,) samples.

    ``lams`` has shape (m,) or (m, N); non-finite values count as not Hurwitz.
    The test is Routh-Hurwitz on :func:`routh_column`: every entry > 0.

    Parameters
    ----------
    lams : array_like, shape (m,) or (m, N)
        lam_1, ..., lam_m of s^m + lam_m s^(m-1) + ... + lam_1 (for the cascade
        (30), m = 3: (lam1, lam2, lam3)), with an optional sample axis.

    Returns
    -------
    bool or numpy.ndarray of bool, shape (N,)
        True where the polynomial is Hurwitz (A_lam of (34) stable).

    Raises
    ------
    ValueError
        If ``lams`` is not 1-d or 2-d, is empty, or cannot be converted to
        floats (from :func:`routh_column`). Unstable or non-finite
        coefficients do not raise: they give False.

    Examples
    --------
    >>> from robustpi.hurwitz import is_hurwitz
    >>> bool(is_hurwitz([1.0, 3.0, 3.0])), bool(is_hurwitz([2.5, 1.0, 2.0]))
    (True, False)
    """
    lam = np.asarray(lams, dtype=float)
    with np.errstate(all="ignore"):
        col = routh_column(np.where(np.isfinite(lam), lam, -1.0))
    ok = np.all(col > 0, axis=0) & np.all(np.isfinite(lam), axis=0)
    return bool(ok) if np.ndim(ok) == 0 else ok


def hurwitz_check(lams: Any, name: str = "lams") -> np.ndarray:
    """Return lams as a 1-d array, or raise unless A_lam of (34) is Hurwitz.

    For m = 3 the condition is lam1, lam2, lam3 > 0 and lam3*lam2 > lam1.

    Parameters
    ----------
    lams : array_like, shape (m,)
        lam_1, ..., lam_m (for the cascade (30), (lam1, lam2, lam3)).
    name : str, default "lams"
        Parameter name used in the error messages.

    Returns
    -------
    numpy.ndarray, shape (m,)
        ``lams`` as a float array, when A_lam of (34) is Hurwitz.

    Raises
    ------
    ValueError
        If ``lams`` holds NaN, inf or non-numbers, or is not a nonempty 1-d
        array; otherwise naming ``name`` and the first Routh-Hurwitz condition
        that fails and by how much: lam_i > 0 first (necessary), then
        lam3*lam2 > lam1 for m = 3, or the Routh-array row for other orders.

    Notes
    -----
    s^m + lam_m s^(m-1) + ... + lam_1 is Hurwitz if and only if every entry
    of the first column of its Routh array is positive (:func:`routh_column`;
    the Routh-Hurwitz criterion [2]_). A_lam is the companion matrix of (34)
    of [1]_.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.
    .. [2] F. R. Gantmacher, *The Theory of Matrices*, vol. 2, Chelsea, 1959, Ch. XV.

    Examples
    --------
    >>> from robustpi.hurwitz import hurwitz_check
    >>> hurwitz_check([0.84, 1.91, 1.61])
    array([0.84, 1.91, 1.61])
    >>> hurwitz_check([2.5, 1.0, 2.0])
    Traceback (most recent call last):
    ...
    ValueError: lams is not Hurwitz: Routh-Hurwitz condition lam3*lam2 > lam1 fails by 0.5 \
(lam3*lam2 = 2, lam1 = 2.5)
    """
    lam = real_array(name, lams)
    if lam.ndim != 1 or lam.size < 1:
        raise ValueError(f"parameter '{name}' must be a 1-d array of slopes, got shape {lam.shape}")
    for i, value in enumerate(lam, start=1):
        if value <= 0:
            raise ValueError(
                f"{name} is not Hurwitz: Routh-Hurwitz condition lam{i} > 0 fails "
                f"(lam{i} = {value:.6g}, by {-value:.4g})"
            )
    if lam.size == 3 and lam[2] * lam[1] <= lam[0]:
        raise ValueError(
            f"{name} is not Hurwitz: Routh-Hurwitz condition lam3*lam2 > lam1 fails by "
            f"{lam[0] - lam[2] * lam[1]:.4g} (lam3*lam2 = {lam[2] * lam[1]:.6g}, "
            f"lam1 = {lam[0]:.6g})"
        )
    col = routh_column(lam)
    bad = np.flatnonzero(~(col > 0))
    if bad.size:
        row = int(bad[0])
        raise ValueError(
            f"{name} is not Hurwitz: Routh-Hurwitz condition (first column of the Routh array "
            f"of s^{lam.size} + lam{lam.size} s^{lam.size - 1} + ... + lam1, row {row}) > 0 "
            f"fails (entry = {col[row]:.6g}); poles "
            f"{np.array2string(np.roots(np.r_[1.0, lam[::-1]]), precision=4)}"
        )
    return lam
