"""The static nonlinearities of the paper: saturation, sigmoids and gamma (4).

Notation section and eq. (4) of Aguilar-Ibañez et al. (2014):

* ``sat(x, M)`` is the linear saturation S_M[x] = x if ``|x| < M`` else
  ``M*sign(x)``;
* a sigmoid alpha is smooth, odd-signed (``x*alpha(x) >= 0``), bounded by its
  supremum alpha_bar, and ``alpha(L*x) -> alpha_bar*sign(x)`` as ``L`` grows;
* gamma(s) = alpha(s) * (beta0 + beta1*s**2)**kappa, eq. (4) (the printed
  "alpha(y)alpha(y)" is a typo, see the paper notes).

Every function here accepts scalars or arrays of any shape, and the gamma
parameters may themselves be arrays that broadcast against the argument, so
the same code serves one simulation and an ensemble of N plants.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ._validation import nonnegative, positive, positive_values, real_values

__all__ = [
    "sat",
    "Sigmoid",
    "ARCTAN",
    "TANH",
    "ALGEBRAIC",
    "SIGMOIDS",
    "Gamma",
    "gamma_value",
    "gamma_derivative",
    "sigmoid",
]


_SCALARS = (float, np.float64)
_INF = float("inf")


def sat(x: ArrayLike, M: ArrayLike) -> np.ndarray:
    """Linear saturation S_M[x] (paper, Notation).

    Parameters
    ----------
    x : array_like
        Argument, any shape.
    M : array_like
        Saturation level, positive; broadcasts against ``x``.

    Returns
    -------
    ndarray
        ``x`` clipped to ``[-M, M]`` (a NaN ``x`` stays NaN).

    Raises
    ------
    ValueError
        Naming ``M`` unless every entry of ``M`` is finite and > 0 (``sat(1, -1)``
        would be -1); naming ``x`` if ``x`` is not real (complex, bool, string,
        None or objects); or when ``x`` and ``M`` do not broadcast. NaN and inf
        in ``x`` propagate elementwise (``sat(inf, M) = M``).

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> rp.sat(np.array([-5.0, 0.5, 5.0]), 3.0)
    array([-3. ,  0.5,  3. ])
    >>> rp.sat(np.ones((2, 3)) * 4.0, np.array([1.0, 2.0, 3.0]))
    array([[1., 2., 3.],
           [1., 2., 3.]])
    """
    if not (type(M) in _SCALARS and 0.0 < M < _INF):  # the usual case: a validated gain
        M = positive_values("M", M)
    if type(x) not in _SCALARS and (type(x) is not np.ndarray or x.dtype.char != "d"):
        x = real_values("x", x)
    return _saturate(x, M)


def _saturate(x: Any, M: Any) -> Any:
    """S_M[x] without argument checks, for the block functions.

    Their M is a gain the constructors and the simulation front door have
    already checked (per sample, against the param's declared domain), so the
    right-hand side evaluated thousands of times does not check it again;
    :func:`sat` is the checked public form.
    """
    if type(x) in _SCALARS and type(M) in _SCALARS:  # one sample: no ufunc overhead
        return np.float64(min(max(x, -M), M)) if x == x else np.float64(x)
    return np.minimum(np.maximum(x, -M), M)  # np.clip's own overhead is 2x this


@dataclass(frozen=True, eq=False)
class Sigmoid:
    """A sigmoid alpha of the paper's Notation section.

    The constructor stores its values as given (it checks nothing); a
    sigmoid that :data:`SIGMOIDS` registers pickles, saves and loads by name.

    Parameters
    ----------
    name : str
        Short name used in reprs and reports.
    function, inverse_function, derivative_function : callable
        Vectorised ``alpha``, ``alpha^-1`` and ``alpha'``.
    sup : float
        The supremum alpha_bar of ``|alpha|``.

    Raises
    ------
    ValueError
        From :meth:`inverse`, unless ``-sup < v < sup``; from :meth:`to_dict`,
        for a sigmoid not registered in :data:`SIGMOIDS`.

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> a = rp.ARCTAN
    >>> float(a(1.0)), float(a.inverse(np.pi / 4)), float(a.derivative(1.0)), a.sup
    (0.7853981633974483, 1.0, 0.5, 1.5707963267948966)
    >>> soft = rp.Sigmoid("soft", lambda x: x / (1 + np.abs(x)),
    ...                   lambda v: v / (1 - np.abs(v)), lambda x: 1 / (1 + np.abs(x))**2, 1.0)
    >>> float(soft(1.0)), float(soft.inverse(0.5))
    (0.5, 1.0)
    >>> a.inverse(2.0)
    Traceback (most recent call last):
    ...
    ValueError: arctan.inverse(v) needs -1.5708 < v < 1.5708 (the sigmoid's supremum alpha_bar); got v = 2
    """  # noqa: E501

    name: str
    function: Callable[[np.ndarray], np.ndarray] = field(repr=False)
    inverse_function: Callable[[np.ndarray], np.ndarray] = field(repr=False)
    derivative_function: Callable[[np.ndarray], np.ndarray] = field(repr=False)
    sup: float

    def __call__(self, x: ArrayLike) -> np.ndarray:
        """alpha(x); ValueError naming ``x`` unless x is real (NaN and inf propagate)."""
        return self.function(real_values("x", x))

    def __reduce__(self) -> tuple:
        """Pickle a registered sigmoid by name, so gains travel to processes and Dask.

        A sigmoid of :data:`SIGMOIDS` pickles as its name (and unpickles to
        the same object); any other pickles its fields, which must then be
        picklable functions.
        """
        if SIGMOIDS.get(self.name) is self:
            return (sigmoid, (self.name,))
        return (Sigmoid, (self.name, self.function, self.inverse_function,
                          self.derivative_function, self.sup))

    def to_dict(self) -> str:
        """The name of a registered sigmoid (its serial form in saved designs).

        Raises
        ------
        ValueError
            For a sigmoid that is not in :data:`SIGMOIDS` (it has no name to
            be loaded by).

        Examples
        --------
        >>> ARCTAN.to_dict()
        'arctan'
        >>> sigmoid("arctan") is ARCTAN
        True
        """
        if SIGMOIDS.get(self.name) is not self:
            raise ValueError(
                f"sigmoid {self.name!r} is not registered in SIGMOIDS "
                f"({', '.join(SIGMOIDS)}); it cannot be saved by name"
            )
        return self.name

    @classmethod
    def from_dict(cls, data: str) -> Sigmoid:
        """The inverse of :meth:`to_dict`: the registered sigmoid of that name.

        Parameters
        ----------
        data : str
            A key of :data:`SIGMOIDS`.

        Returns
        -------
        Sigmoid

        Raises
        ------
        ValueError
            For an unknown name.

        Examples
        --------
        >>> Sigmoid.from_dict(TANH.to_dict()) is TANH
        True
        """
        return sigmoid(data)

    def inverse(self, v: ArrayLike) -> np.ndarray:
        """alpha^-1(v); raises ValueError unless ``-sup < v < sup``.

        Parameters
        ----------
        v : array_like
            Values of alpha, any shape, each in (-sup, sup).

        Returns
        -------
        ndarray
            The x with alpha(x) = v.

        Raises
        ------
        ValueError
            If some ``|v| >= sup`` or is NaN (the message gives the first), or
            ``v`` is not real (complex, bool, string, None: named ``v``).

        Examples
        --------
        >>> import robustpi as rp
        >>> float(rp.TANH.inverse(rp.TANH(0.3)))
        0.3
        """
        v = real_values("v", v)
        if not np.all(np.abs(v) < self.sup):
            bad = v[~(np.abs(v) < self.sup)] if v.ndim else v
            raise ValueError(
                f"{self.name}.inverse(v) needs -{self.sup:.6g} < v < {self.sup:.6g} "
                f"(the sigmoid's supremum alpha_bar); got v = {np.ravel(bad)[0]:.6g}"
            )
        return self.inverse_function(v)

    def derivative(self, x: ArrayLike) -> np.ndarray:
        """alpha'(x).

        Parameters
        ----------
        x : array_like
            Argument, any shape.

        Returns
        -------
        ndarray
            The derivative of alpha at ``x``.

        Examples
        --------
        >>> import robustpi as rp
        >>> float(rp.ARCTAN.derivative(0.0)), float(rp.ALGEBRAIC.derivative(0.0))
        (1.0, 1.0)
        """
        return self.derivative_function(real_values("x", x))

    def __repr__(self) -> str:
        return f"Sigmoid({self.name}, sup={self.sup:.6g})"

    def _repr_html_(self) -> str:
        """Jupyter display: name, supremum and sample values."""
        x = np.array([0.5, 1.0, 2.0, 10.0])
        vals = ", ".join(f"alpha({v:g}) = {a:.4g}" for v, a in zip(x, self(x), strict=True))
        return (
            f"<table><caption><b>Sigmoid {self.name}</b></caption>"
            f"<tr><th>supremum alpha_bar</th><td>{self.sup:.6g}</td></tr>"
            f"<tr><th>values</th><td>{vals}</td></tr></table>"
        )


def _arctan_derivative(x: np.ndarray) -> np.ndarray:
    """d/dx arctan(x) = 1/(1 + x^2)."""
    return 1.0 / (1.0 + x * x)


ARCTAN = Sigmoid("arctan", np.arctan, np.tan, _arctan_derivative, np.pi / 2)
"""alpha(x) = arctan(x), alpha_bar = pi/2."""


def _sech2(x: np.ndarray) -> np.ndarray:
    """sech(x)^2 = 4 e^{-2|x|} / (1 + e^{-2|x|})^2, without overflow."""
    e = np.exp(-2.0 * np.abs(x))
    return 4.0 * e / (1.0 + e) ** 2


TANH = Sigmoid("tanh", np.tanh, np.arctanh, _sech2, 1.0)
"""alpha(x) = tanh(x), alpha_bar = 1."""

def _algebraic(x: np.ndarray) -> np.ndarray:
    """x / sqrt(1 + x^2)."""
    return x / np.sqrt(1.0 + x * x)


def _algebraic_inverse(v: np.ndarray) -> np.ndarray:
    """v / sqrt(1 - v^2), the inverse of :func:`_algebraic` on (-1, 1)."""
    return v / np.sqrt(1.0 - v * v)


def _algebraic_derivative(x: np.ndarray) -> np.ndarray:
    """(1 + x^2)^(-3/2)."""
    return (1.0 + x * x) ** -1.5


ALGEBRAIC = Sigmoid("algebraic", _algebraic, _algebraic_inverse, _algebraic_derivative, 1.0)
"""alpha(x) = x / sqrt(1 + x^2), alpha_bar = 1."""

SIGMOIDS: dict[str, Sigmoid] = {"arctan": ARCTAN, "tanh": TANH, "algebraic": ALGEBRAIC}
"""The registered sigmoids by name: specs, saved designs and pickles name them."""


def sigmoid(name: str) -> Sigmoid:
    """The registered sigmoid called ``name`` (a key of :data:`SIGMOIDS`).

    Parameters
    ----------
    name : str
        ``"arctan"``, ``"tanh"`` or ``"algebraic"``.

    Returns
    -------
    Sigmoid

    Raises
    ------
    ValueError
        For an unknown name; the message lists the known ones.

    Examples
    --------
    >>> sigmoid("tanh").sup
    1.0
    """
    if not isinstance(name, str) or name not in SIGMOIDS:
        raise ValueError(
            f"parameter 'alpha' must name a sigmoid ({', '.join(SIGMOIDS)}), got {name!r}"
        )
    return SIGMOIDS[name]


def gamma_value(
    alpha: Sigmoid, s: ArrayLike, beta0: ArrayLike, beta1: ArrayLike, kappa: ArrayLike
) -> np.ndarray:
    """gamma(s) = alpha(s) * (beta0 + beta1*s^2)^kappa, eq. (4).

    The one definition of (4) in the package: :class:`Gamma` and every
    controller block call it, so parameter arrays of shape (N,) broadcast.

    Parameters
    ----------
    alpha : Sigmoid
        The sigmoid of (4).
    s : array_like
        Argument, any shape; NaN and inf propagate elementwise.
    beta0, beta1, kappa : float or array_like
        The coefficients of (4) (validated by :class:`Gamma` and by the
        blocks' declared param domains); they broadcast against ``s``.

    Returns
    -------
    ndarray
        gamma(s).

    Raises
    ------
    ValueError
        Naming ``s`` if ``s`` is not real (complex, bool, string, None or objects).

    Examples
    --------
    >>> import numpy as np
    >>> float(gamma_value(ARCTAN, 1.0, 1.0, 1.0, 0.5))   # arctan(1)*sqrt(2)
    1.1107207345395915
    """
    if type(s) is not np.float64 and (type(s) is not np.ndarray or s.dtype.char != "d"):
        s = real_values("s", s)  # one sample (np.float64) skips the conversion: the same numbers
    return alpha.function(s) * (beta0 + beta1 * s * s) ** kappa


def gamma_derivative(
    alpha: Sigmoid, s: ArrayLike, beta0: ArrayLike, beta1: ArrayLike, kappa: ArrayLike
) -> np.ndarray:
    """d gamma / ds for eq. (4), by the product rule.

    Parameters
    ----------
    alpha : Sigmoid
        The sigmoid of (4).
    s : array_like
        Argument, any shape; NaN and inf propagate elementwise.
    beta0, beta1, kappa : float or array_like
        The coefficients of (4); they broadcast against ``s``.

    Returns
    -------
    ndarray
        gamma'(s).

    Raises
    ------
    ValueError
        Naming ``s`` if ``s`` is not real (complex, bool, string, None or objects).

    Examples
    --------
    >>> float(gamma_derivative(ARCTAN, 0.0, 4.0, 1.0, 0.5))   # alpha'(0)*beta0^kappa
    2.0
    """
    if type(s) is not np.float64 and (type(s) is not np.ndarray or s.dtype.char != "d"):
        s = real_values("s", s)
    base = beta0 + beta1 * s * s
    return alpha.derivative_function(s) * base**kappa + alpha.function(
        s
    ) * kappa * base ** (kappa - 1.0) * 2.0 * beta1 * s


@dataclass(frozen=True, eq=True)
class Gamma:
    """The shaping function gamma of eq. (4).

    gamma(s) = alpha(s) * beta(s), beta(s) = (beta0 + beta1*s^2)^kappa; the
    controller applies it as gamma(L*y).

    Parameters
    ----------
    alpha : Sigmoid
        The sigmoid, e.g. :data:`ARCTAN`.
    beta0 : float
        Positive offset of beta.
    beta1 : float, default 0
        Nonnegative quadratic coefficient of beta. With ``beta1 > 0`` gamma is
        unbounded.
    kappa : float, default 1
        Positive exponent of beta (not the growth bound kappa of (35), see
        paper note 7).

    Raises
    ------
    ValueError
        If ``alpha`` is not a :class:`Sigmoid`, ``beta0`` or ``kappa`` is not a
        positive finite real number, or ``beta1`` is negative or not finite
        (the message names the parameter).

    Notes
    -----
    Eq. (4) of [1]_ requires beta0 > 0, beta1 >= 0, kappa > 0 (the text's
    "alpha(y)alpha(y)" is a typo for alpha(y)beta(y)). gamma is odd and
    strictly increasing, so it has an exact inverse on (-sup, sup). The
    exponent kappa is not the growth bound kappa of (35) (paper note 7).

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    Example 1 of the paper, gamma(y) = sqrt(1 + y^2) * arctan(y):

    >>> g = Gamma(ARCTAN, beta0=1.0, beta1=1.0, kappa=0.5)
    >>> float(g.inverse(g(2.0)))
    2.0
    """

    alpha: Sigmoid
    beta0: float
    beta1: float = 0.0
    kappa: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.alpha, Sigmoid):
            raise ValueError(
                f"parameter 'alpha' must be a Sigmoid (ARCTAN, TANH, ALGEBRAIC), "
                f"got {self.alpha!r}"
            )
        object.__setattr__(self, "beta0", positive("beta0", self.beta0))
        object.__setattr__(self, "beta1", nonnegative("beta1", self.beta1))
        object.__setattr__(self, "kappa", positive("kappa", self.kappa))

    @property
    def sup(self) -> float:
        """Supremum of ``|gamma|``: alpha_bar*beta0^kappa if beta1 = 0, else inf."""
        if self.beta1 > 0:
            return float("inf")
        return self.alpha.sup * self.beta0**self.kappa

    def __call__(self, s: ArrayLike) -> np.ndarray:
        """gamma(s), eq. (4)."""
        return gamma_value(self.alpha, s, self.beta0, self.beta1, self.kappa)

    def derivative(self, s: ArrayLike) -> np.ndarray:
        """gamma'(s), by the product rule on (4).

        Parameters
        ----------
        s : array_like
            Argument, any shape.

        Returns
        -------
        ndarray
            d gamma / ds at ``s``; gamma'(0) = alpha'(0)*beta0^kappa.

        Examples
        --------
        >>> import robustpi as rp
        >>> float(rp.Gamma(rp.ARCTAN, beta0=4.0, beta1=1.0, kappa=0.5).derivative(0.0))
        2.0
        """
        return gamma_derivative(self.alpha, s, self.beta0, self.beta1, self.kappa)

    def inverse(self, v: ArrayLike) -> np.ndarray:
        """Exact gamma^-1(v), vectorised over ``v`` of any shape.

        Parameters
        ----------
        v : array_like
            Values of gamma, any shape; finite and ``|v| < sup``.

        Returns
        -------
        ndarray
            The s with gamma(s) = v, same shape as ``v``.

        Raises
        ------
        ValueError
            If some ``|v| >= sup`` (gamma bounded and ``v`` out of its range),
            ``v`` is not finite or not real (complex, bool, string, None: named
            ``v``), or ``|v|`` is beyond what gamma reaches in double precision.

        Notes
        -----
        gamma is odd and strictly increasing, so the inverse is the unique
        root of gamma(s) = v. It is found by a safeguarded Newton iteration
        inside a bracket that always contains the root, to full double
        precision. The coarse bound y_M of (7)/(15) of [1]_ is gamma^-1(M1)/L
        (paper note 4).

        References
        ----------
        .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J.
               Davila, "A nonlinear robust PI controller for an uncertain system", *Int.
               J. Control* 87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

        Examples
        --------
        The exact coarse bound gamma^-1(M1)/L of paper note 4 for
        Example 1 (M1 = 3, L = 50):

        >>> import robustpi as rp
        >>> g = rp.Gamma(rp.ARCTAN, beta0=1.0, beta1=1.0, kappa=0.5)
        >>> s = float(g.inverse(3.0))
        >>> round(s / 50, 5), round(float(g(s)), 12)
        (0.04722, 3.0)
        """
        v = real_values("v", v)
        if not np.all(np.isfinite(v)):
            raise ValueError("Gamma.inverse(v) needs a finite v")
        if not np.all(np.abs(v) < self.sup):
            raise ValueError(
                f"Gamma.inverse(v) needs |v| < sup gamma = {self.sup:.6g} "
                f"(alpha_bar*beta0^kappa, since beta1 = 0); got "
                f"|v| = {np.max(np.abs(v)):.6g}"
            )
        target = np.abs(v)
        lo = np.zeros_like(target)
        hi = np.ones_like(target)
        # Grow the upper end of the bracket until gamma(hi) >= target.
        with np.errstate(over="ignore", invalid="ignore"):
            top = self(np.finfo(float).max ** 0.5 / max(1.0, self.beta1) ** 0.5)
        if np.any(target > top):
            raise ValueError(
                f"Gamma.inverse(v): |v| = {np.max(target):.6g} is beyond what gamma reaches "
                f"in double precision ({top:.6g})"
            )
        for _ in range(2100):
            short = self(hi) < target
            if not np.any(short):
                break
            lo = np.where(short, hi, lo)
            hi = np.where(short, 2.0 * hi, hi)
        # Start from the linearisation at 0 (exact for small |v|), kept in the bracket.
        slope0 = self.derivative(0.0)
        with np.errstate(over="ignore", divide="ignore"):
            s = np.clip(target / slope0, lo, hi)
        s = np.where((s > lo) & (s < hi), s, 0.5 * (lo + hi))
        # Bisection halves the bracket at worst, so 2200 steps reach any double from
        # [0, 2^1024]; Newton makes it quadratic near the root (a few steps in practice).
        for _ in range(2200):
            f = self(s) - target
            lo = np.where(f < 0, s, lo)
            hi = np.where(f > 0, s, hi)
            with np.errstate(divide="ignore", invalid="ignore"):
                newton = s - f / self.derivative(s)
            inside = (newton > lo) & (newton < hi) & np.isfinite(newton)
            s_new = np.where(inside, newton, 0.5 * (lo + hi))
            s_new = np.where(f == 0, s, s_new)
            if np.all(np.abs(s_new - s) <= 4 * np.finfo(float).eps * s_new):
                s = s_new
                break
            s = s_new
        else:
            raise ValueError(
                f"Gamma.inverse(v): no convergence for v = {np.ravel(v)[0]:.6g} "
                f"({self!r}); the root is not resolved in double precision"
            )
        return np.sign(v) * s

    def to_dict(self) -> dict[str, Any]:
        """``{"alpha": name, "beta0", "beta1", "kappa"}``: plain data for TOML and JSON.

        Examples
        --------
        >>> g = Gamma(ARCTAN, beta0=1.0, beta1=1.0, kappa=0.5)
        >>> g.to_dict()
        {'alpha': 'arctan', 'beta0': 1.0, 'beta1': 1.0, 'kappa': 0.5}
        >>> Gamma.from_dict(g.to_dict()) == g
        True
        """
        return {"alpha": self.alpha.to_dict(), "beta0": self.beta0, "beta1": self.beta1,
                "kappa": self.kappa}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Gamma:
        """The inverse of :meth:`to_dict`.

        Parameters
        ----------
        data : mapping
            ``alpha`` (a sigmoid name), ``beta0``, and optionally ``beta1``,
            ``kappa``.

        Returns
        -------
        Gamma

        Raises
        ------
        ValueError
            For a missing or unknown key, an unknown sigmoid or a bad value
            (the message names the key).

        Examples
        --------
        >>> Gamma.from_dict({"alpha": "tanh", "beta0": 2.0})
        Gamma(tanh, beta0=2, beta1=0, kappa=1)
        """
        if not isinstance(data, Mapping):
            raise ValueError(f"parameter 'gamma' must be a mapping, got {data!r}")
        known = {"alpha", "beta0", "beta1", "kappa"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"parameter 'gamma.{unknown[0]}' is unknown; known: "
                             f"{', '.join(sorted(known))}")
        for key in ("alpha", "beta0"):
            if key not in data:
                raise ValueError(f"parameter 'gamma.{key}' is required")
        return cls(sigmoid(data["alpha"]), data["beta0"], data.get("beta1", 0.0),
                   data.get("kappa", 1.0))

    def __repr__(self) -> str:
        return (
            f"Gamma({self.alpha.name}, beta0={self.beta0:g}, beta1={self.beta1:g}, "
            f"kappa={self.kappa:g})"
        )

    def _repr_html_(self) -> str:
        """Jupyter display: the formula (4) with its coefficients, sup and slope at 0."""
        formula = (
            f"gamma(s) = {self.alpha.name}(s) &middot; ({self.beta0:g} + {self.beta1:g} s&sup2;)"
            f"<sup>{self.kappa:g}</sup>"
        )
        return (
            f"<table><caption><b>Gamma, eq. (4)</b></caption>"
            f"<tr><th>formula</th><td>{formula}</td></tr>"
            f"<tr><th>sup |gamma|</th><td>{self.sup:.6g}</td></tr>"
            f"<tr><th>gamma'(0)</th><td>{float(self.derivative(0.0)):.6g}</td></tr></table>"
        )
