"""The input gain b of every plant: a number, an UncertainReal, or a function of the state.

Every plant of the package is affine in u with an input gain b on the last
integrator: dy/dt = b u + rho (1), dx2/dt = b u + rho (21), and
x_n' = b(x) u + f_n + d_n for the chain (:func:`robustpi.plants.chain`). The
paper asks 0 < b_low <= b <= b_high ((21)-(22)).

**How the lower bound enters the design** (Sec. 3.1, (25)-(26)). With the
controller's z equation free of b, dsigma/dt = b*rho_l*(-kp*S + S_M2[z] + p)
and dz/dt = -kd*rho_l*S are the first-order loop (13) in the time scale
b*rho_l, with integral gain kd/b and the lumped perturbation p = (...)/(b*rho_l).
So every check uses b_low: |p| <= r_bar needs rho_l to dominate the numerator
divided by b_low (r_bar scaled by b_low: (26) r_bar = 1/b_low,
:func:`robustpi.tuning.chain_rho`), and (14b), the z bound and the guaranteed
bound use k = kd/(b_low*kp) (:func:`robustpi.tuning.effective_k`).

**The rule for the upper bound b_high** (stated here once; the other modules
cite it). In continuous time b_high does not enter any condition: a larger b
only speeds up the sigma loop. It matters where the loop is discretised:

* *Sampled data* (zero-order hold, period Ts; :mod:`robustpi.sampled`,
  ``robustpi.tuning.sampling``). Near sigma = 0 the law is linear with slope
  kp*L*gamma'(0)*rho_l (gamma'(0) = alpha'(0)*beta0^kappa), and one sample
  multiplies sigma by about 1 - Ts*b*slope. The sampled loop stays in the
  band only if ``Ts * slope * b_high < 2`` (slope with the largest rho_l on
  the region), for every admissible b, hence with b_high.
* *Implicit discretisation* (the controller solves its sample update with a
  model gain b_hat): in the linear region sigma_(k+1) = (1 - b/b_hat)*sigma_k,
  which contracts for every admissible b if and only if
  ``0 < b_low`` and ``b_high < 2*b_hat``, i.e. b/b_hat in (0, 2).

:func:`gain_bounds` returns (b_low, b_high) for any of the accepted forms.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from .._validation import finite, real_or_infinite
from ..uncertainty import UncertainReal

__all__ = ["StateGain", "gain_bounds", "check_input_gain", "GainLike"]


class StateGain:
    """An input gain b(x, p) that depends on the state, with declared bounds.

    Parameters
    ----------
    fn : callable ``fn(x, p) -> array``
        b as a function of the plant state x (shape (n,) or (n, N)) and the
        block's params ``p`` (unprefixed); it must broadcast over samples.
    low : float
        Declared lower bound b_low > 0 of fn over the operating region. The
        block cannot check it everywhere; it checks fn at the origin.
    high : float, optional
        Declared upper bound (only sampled and implicit discretisations use
        it, see the module docstring); default inf.

    Raises
    ------
    ValueError
        If ``fn`` is not callable, ``low`` is not a finite number > 0, or
        ``high`` is not a real number (NaN, a string, a bool, complex) or is
        < ``low`` (messages name the parameter ``b``); ``high = inf`` is the
        default, no upper bound.

    Examples
    --------
    >>> import numpy as np
    >>> b = StateGain(lambda x, p: 1.0 + 0.2 * np.sin(x[0]), low=0.8, high=1.2)
    >>> gain_bounds(b)
    (0.8, 1.2)
    """

    __slots__ = ("fn", "low", "high")

    def __init__(self, fn: Callable[[Any, Mapping[str, Any]], Any], *, low: float,
                 high: float | None = None) -> None:
        if not callable(fn):
            raise ValueError(f"parameter 'b' (StateGain fn) must be callable fn(x, p), got {fn!r}")
        lo = finite("b: low", low)
        if not lo > 0:
            raise ValueError(f"parameter 'b' must have a positive lower bound b_low, got {lo:g}")
        hi = np.inf if high is None else real_or_infinite("b: high", high)
        if not hi >= lo or np.isnan(hi):
            raise ValueError(f"parameter 'b': high = {high!r} must be >= low = {lo:g}")
        self.fn, self.low, self.high = fn, lo, hi

    def __call__(self, x: Any, p: Mapping[str, Any]) -> Any:
        """b(x, p)."""
        return self.fn(x, p)

    def __repr__(self) -> str:
        label = getattr(self.fn, "__name__", "fn")
        return f"StateGain({label}, low={self.low:g}, high={self.high:g})"


GainLike = float | UncertainReal | StateGain
"""What a plant accepts as its input gain b."""


def check_input_gain(key: str, value: Any) -> float | UncertainReal | StateGain:
    """Validate an input gain: every admissible value must be > 0 (b_low > 0 of (21)).

    Parameters
    ----------
    key : str
        Parameter name for error messages (``"b"``, ``"inv_J"``).
    value : float, UncertainReal or StateGain

    Returns
    -------
    float, UncertainReal or StateGain
        The gain, a number as a float.

    Raises
    ------
    ValueError
        Naming ``key`` if b, its lower limit or its declared lower bound is
        not > 0, or b is not a number, UncertainReal or StateGain.

    Examples
    --------
    >>> check_input_gain("b", 2)
    2.0
    """
    if isinstance(value, StateGain):
        return value
    if isinstance(value, UncertainReal):
        if not value.low > 0:
            raise ValueError(
                f"parameter '{key}' must satisfy 0 < b_low of (21), got b_low = {value.low:g} "
                f"({value!r})"
            )
        return value
    if callable(value):
        raise ValueError(
            f"parameter '{key}' must be a number, an UncertainReal or a StateGain(fn, low=...) "
            f"(a function of the state needs its declared lower bound), got {value!r}"
        )
    b = finite(key, value)
    if not b > 0:
        raise ValueError(f"parameter '{key}' must satisfy 0 < b_low of (21), got {b:g}")
    return b


def gain_bounds(b: Any, name: str = "b") -> tuple[float, float]:
    """(b_low, b_high) of an input gain given as a number, UncertainReal or StateGain.

    Parameters
    ----------
    b : float, UncertainReal or StateGain
        The input gain: a number (b_low = b_high = b), an
        :class:`~robustpi.uncertainty.UncertainReal` (its range) or a
        :class:`StateGain` (its declared ``low`` and ``high``).
    name : str, default "b"
        Parameter name for error messages.

    Returns
    -------
    (b_low, b_high) : tuple of float
        The lower and upper bounds of b (b_high may be inf for a StateGain).

    Raises
    ------
    ValueError
        If the lower bound is not > 0, or ``b`` is not finite or is neither a
        number, an UncertainReal nor a StateGain (naming ``name``).

    Notes
    -----
    The bounds 0 < b_low <= b <= b_high of (21)-(22) of [1]_: b_low enters the
    design through (26) and k = kd/(b_low*kp); b_high only sampled and
    implicit discretisations (module docstring).

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    >>> from robustpi import UncertainReal
    >>> gain_bounds(UncertainReal(1.0, range=(0.8, 1.2)))
    (0.8, 1.2)
    >>> gain_bounds(2.0)
    (2.0, 2.0)
    """
    value = check_input_gain(name, b)
    if isinstance(value, (UncertainReal, StateGain)):
        return float(value.low), float(value.high)
    return float(value), float(value)
