"""Measurement and actuator models of a sampled loop, as pure functions of the sample.

A digital controller reads quantised, noisy measurements and drives an
actuator with limits. These options belong to the discrete block
(:func:`robustpi.digital.discretize` takes them), so every simulation of the
sampled loop (single runs, ensembles, verification) sees the same sensor:

* **noise**: additive Gaussian noise of standard deviation ``noise`` on a
  measured input. It is a pure function of (seed, sample index k, input
  index): ``numpy.random.default_rng([seed, k, j]).standard_normal()`` with
  k = round(t/Ts), so an output function called several times at one
  instant sees the same value, and a run is reproducible. In an ensemble all
  samples see the same noise sequence.
* **quantization**: the measurement is rounded to the grid q*round(y/q)
  (after the noise), as by an encoder or an ADC of resolution q.
* **u_limits**: the control is clipped to [low, high] before it is held.

Reference inputs (``r``, ``dr``, ``ddr``) are computed, not measured: a
scalar noise or quantization level applies to every other input.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._validation import actuator_limits, positive  # actuator_limits: re-exported

__all__ = ["Measurement", "measurement", "actuator_limits", "REFERENCE_INPUTS"]

REFERENCE_INPUTS = ("r", "dr", "ddr")
"""Inputs that are references, never measured."""


@dataclass(frozen=True)
class Measurement:
    """Noise and quantization of each measured input (by input index).

    A record: the constructor stores its values as given; build it with
    :func:`measurement`. It is falsy when it has neither noise nor quantization.

    Parameters
    ----------
    noise : dict of int to float, default {}
        Standard deviation of the additive Gaussian noise per input index.
    quantization : dict of int to float, default {}
        Quantisation step q per input index (the measurement is q*round(y/q),
        after the noise).
    seed : int, default 0
        Seed of the noise; the value at sample k on input j is drawn from
        ``numpy.random.default_rng([seed, k, j])``.

    Raises
    ------
    IndexError
        From :meth:`apply`, when an index of ``noise`` or ``quantization`` is
        beyond the inputs it is given (the constructor checks nothing).
    ZeroDivisionError
        From :meth:`apply`, when it is not empty and ``Ts`` is 0.

    Notes
    -----
    :func:`measurement` (or :func:`~robustpi.digital.discretize`, which calls
    it) checks the levels and the seed and maps input names to indices.

    Examples
    --------
    >>> import numpy as np
    >>> from robustpi.digital import Measurement
    >>> m = Measurement(quantization={0: 0.25})
    >>> bool(m), m.apply(0.0, 0.01, np.array([0.3, 0.3]))
    (True, array([0.25, 0.3 ]))
    >>> bool(Measurement())
    False
    """

    noise: dict[int, float] = field(default_factory=dict)
    quantization: dict[int, float] = field(default_factory=dict)
    seed: int = 0

    def __bool__(self) -> bool:
        return bool(self.noise or self.quantization)

    def apply(self, t: float, Ts: float, u: np.ndarray) -> np.ndarray:
        """The measured inputs at time t: u (m,) or (m, N) with noise, then quantised.

        Parameters
        ----------
        t : float
            Time of the sample [s]; the sample index is k = round(t/Ts).
        Ts : float
            Sample period [s], > 0.
        u : ndarray
            The block's inputs, shape (m,) or (m, N) (one column per sample
            of an ensemble; all columns see the same noise).

        Returns
        -------
        ndarray
            A copy of ``u`` with the noise added and then quantised on the
            inputs this measurement names; ``u`` itself when it names none.

        Raises
        ------
        IndexError
            When an input index of the measurement is beyond ``u``'s first axis.
        ZeroDivisionError
            When ``Ts`` is 0 (a Python number) and the measurement is not empty.

        Examples
        --------
        >>> import numpy as np
        >>> m = Measurement(noise={0: 0.1}, quantization={0: 0.5}, seed=3)
        >>> a = m.apply(0.02, 0.01, np.array([1.0]))
        >>> bool(np.all(a == m.apply(0.02, 0.01, np.array([1.0])))), float(a[0] % 0.5)
        (True, 0.0)
        """
        if not self:
            return u
        out = np.array(u, dtype=float, copy=True)
        k = max(0, int(round(float(t) / Ts)))
        for j, std in self.noise.items():
            out[j] = out[j] + std * np.random.default_rng([self.seed, k, j]).standard_normal()
        for j, q in self.quantization.items():
            out[j] = q * np.round(out[j] / q)
        return out


def _levels(name: str, value: Any, inputs: tuple[str, ...]) -> dict[int, float]:
    if value is None:
        return {}
    if isinstance(value, Mapping):
        out = {}
        for key, v in value.items():
            if key not in inputs:
                raise ValueError(
                    f"parameter '{name}' names '{key}', which is not an input {inputs}"
                )
            out[inputs.index(key)] = positive(f"{name}['{key}']", v)
        return out
    level = positive(name, value)
    return {j: level for j, n in enumerate(inputs) if n not in REFERENCE_INPUTS}


def measurement(
    inputs: tuple[str, ...],
    *,
    noise: float | Mapping[str, float] | None = None,
    quantization: float | Mapping[str, float] | None = None,
    rng: int | np.random.Generator = 0,
) -> Measurement:
    """Build the :class:`Measurement` of a block with these inputs.

    Parameters
    ----------
    inputs : tuple of str
        The block's input names.
    noise, quantization : float or mapping, optional
        One level for every measured input (all but r, dr, ddr), or a level
        per input name; each > 0.
    rng : int or numpy.random.Generator, default 0
        The noise's randomness: a nonnegative integer seed, or a generator
        that draws one (the noise is a pure function of the seed, the sample
        index and the input, so one seed is what the record keeps).

    Returns
    -------
    Measurement

    Raises
    ------
    ValueError
        If a level is not positive and finite, a name is not an input, or
        ``rng`` is neither a nonnegative integer nor a numpy Generator.

    Examples
    --------
    >>> measurement(("x1", "x2", "r"), quantization=1e-3).quantization
    {0: 0.001, 1: 0.001}
    """
    if isinstance(rng, np.random.Generator):
        seed = int(rng.integers(2**63))
    elif isinstance(rng, bool) or not isinstance(rng, (int, np.integer)) or rng < 0:
        raise ValueError(f"parameter 'rng' must be a nonnegative integer seed or a numpy "
                         f"Generator, got {rng!r}")
    else:
        seed = int(rng)
    return Measurement(
        _levels("noise", noise, inputs), _levels("quantization", quantization, inputs), int(seed)
    )
