"""The gain set of the robust PI controller (13)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ._validation import positive
from .nonlinearities import Gamma

__all__ = ["RobustPIGains", "GAIN_KEYS"]

GAIN_KEYS = ("kp", "kd", "L", "M1", "M2", "beta0", "beta1", "kappa")
"""Parameter keys that every robust PI block exposes in ``params``."""


@dataclass(frozen=True)
class RobustPIGains:
    """Gains of u = -kp*S_M1[gamma(L*y)] + S_M2[z], dz/dt = -kd*S_M1[gamma(L*y)].

    The gain set of (3)/(13); with the perturbation bound r_bar it determines
    the conditions (14) and the bounds (15) and (16).

    Parameters
    ----------
    kp : float
        Proportional gain, > 0.
    kd : float
        Integral gain, > 0 (the paper calls it kd).
    L : float
        Argument scaling of gamma, > 0; larger L steepens the controller
        towards sliding mode.
    M1 : float
        Saturation level of the proportional channel, > 0.
    M2 : float
        Saturation level of the integral state, > 0.
    gamma : Gamma
        The shaping function of (4).

    Raises
    ------
    ValueError
        If a gain is not a positive finite real number (the message names it),
        or ``gamma`` is not a :class:`~robustpi.Gamma`.

    Notes
    -----
    The law is (3) of [1]_ with the integral of (13) (Proposition 1): the
    conditions (14) are :func:`robustpi.tuning.check_conditions`, the coarse
    bound (15) :func:`robustpi.tuning.coarse_bound` and the ultimate bound
    (16) :func:`robustpi.tuning.ultimate_bound`.

    References
    ----------
    .. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
           "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
           87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

    Examples
    --------
    The gains of Example 1 of the paper (kp = 3, kd = 1, L = 50, M1 = 3,
    M2 = 2, gamma(y) = sqrt(1 + y^2)*arctan(y)):

    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(kp=3, kd=1, L=50, M1=3, M2=2,
    ...                      gamma=rp.Gamma(rp.ARCTAN, 1.0, 1.0, 0.5))
    >>> round(g.k, 4), g.as_params()["beta1"]
    (0.3333, 1.0)
    >>> rp.RobustPIGains(kp=0, kd=1, L=50, M1=3, M2=2, gamma=g.gamma)
    Traceback (most recent call last):
    ...
    ValueError: parameter 'kp' must be positive, got 0.0
    """

    kp: float
    kd: float
    L: float
    M1: float
    M2: float
    gamma: Gamma

    def __post_init__(self) -> None:
        for key in ("kp", "kd", "L", "M1", "M2"):
            object.__setattr__(self, key, positive(key, getattr(self, key)))
        if not isinstance(self.gamma, Gamma):
            raise ValueError(f"parameter 'gamma' must be a Gamma, got {self.gamma!r}")

    @property
    def k(self) -> float:
        """k = kd/kp, the ratio in (8) and (14) for b = 1.

        With an input gain b >= b_low the conditions use kd/(b_low*kp)
        (:func:`robustpi.tuning.effective_k`); the repr prints kd/kp and says so.
        """
        return self.kd / self.kp

    def replace(self, **changes: Any) -> RobustPIGains:
        """Return a copy with some gains changed (validated again).

        Parameters
        ----------
        **changes : float or Gamma
            New values by name: ``kp``, ``kd``, ``L``, ``M1``, ``M2`` (floats)
            or ``gamma`` (a :class:`~robustpi.Gamma`).

        Returns
        -------
        RobustPIGains
            The copy.

        Raises
        ------
        ValueError
            If a new value is not valid (as the constructor).
        TypeError
            For a name that is not a gain.

        Examples
        --------
        >>> import robustpi as rp
        >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1.0, 1.0, 0.5))
        >>> g.replace(kd=1.5).k
        0.5
        """
        return dataclasses.replace(self, **changes)

    def as_params(self) -> dict[str, float]:
        """Un-namespaced block parameters: the five gains and gamma's betas/kappa."""
        return {
            "kp": self.kp,
            "kd": self.kd,
            "L": self.L,
            "M1": self.M1,
            "M2": self.M2,
            "beta0": self.gamma.beta0,
            "beta1": self.gamma.beta1,
            "kappa": self.gamma.kappa,
        }

    def to_dict(self) -> dict[str, Any]:
        """Plain data (floats, a sigmoid name) for TOML, JSON and saved designs.

        Returns
        -------
        dict
            ``kp``, ``kd``, ``L``, ``M1``, ``M2`` and ``gamma`` (see
            :meth:`robustpi.Gamma.to_dict`). Floats are kept exactly: they
            round-trip bit for bit through :meth:`from_dict`, TOML and JSON.

        Examples
        --------
        >>> from robustpi import ARCTAN, Gamma
        >>> g = RobustPIGains(3, 1, 50, 3, 2, Gamma(ARCTAN, 1, 1, 0.5))
        >>> RobustPIGains.from_dict(g.to_dict()) == g
        True
        """
        return {"kp": self.kp, "kd": self.kd, "L": self.L, "M1": self.M1, "M2": self.M2,
                "gamma": self.gamma.to_dict()}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RobustPIGains:
        """The inverse of :meth:`to_dict`; validates every value again.

        Parameters
        ----------
        data : mapping
            ``kp``, ``kd``, ``L``, ``M1``, ``M2`` and ``gamma`` (a mapping
            for :meth:`robustpi.Gamma.from_dict`).

        Returns
        -------
        RobustPIGains

        Raises
        ------
        ValueError
            For a missing or unknown key or a bad value; the message names it.

        Examples
        --------
        >>> RobustPIGains.from_dict({"kp": 3, "kd": 1, "L": 50, "M1": 3, "M2": 2,
        ...                          "gamma": {"alpha": "arctan", "beta0": 1}}).k
        0.3333333333333333
        """
        if not isinstance(data, Mapping):
            raise ValueError(f"parameter 'gains' must be a mapping, got {data!r}")
        keys = ("kp", "kd", "L", "M1", "M2", "gamma")
        unknown = sorted(set(data) - set(keys))
        if unknown:
            raise ValueError(f"parameter '{unknown[0]}' is not a gain; known: {', '.join(keys)}")
        missing = [k for k in keys if k not in data]
        if missing:
            raise ValueError(f"parameter '{missing[0]}' is required")
        gamma = data["gamma"]
        if not isinstance(gamma, Gamma):
            gamma = Gamma.from_dict(gamma)
        return cls(data["kp"], data["kd"], data["L"], data["M1"], data["M2"], gamma)

    def __repr__(self) -> str:
        return (
            f"RobustPIGains(kp={self.kp:g}, kd={self.kd:g}, L={self.L:g}, "
            f"M1={self.M1:g}, M2={self.M2:g}, gamma={self.gamma!r}; k=kd/kp={self.k:.4g})"
        )

    def _repr_html_(self) -> str:
        rows = "".join(
            f"<tr><td>{k}</td><td>{v:.6g}</td></tr>" for k, v in self.as_params().items()
        )
        return (
            "<table><caption>RobustPIGains "
            f"(alpha = {self.gamma.alpha.name}, k = kd/kp = {self.k:.4g})</caption>"
            f"<tr><th>gain</th><th>value</th></tr>{rows}</table>"
        )
