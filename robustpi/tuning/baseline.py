"""Tuning the linear PI baseline to the same bound as a robust PI design.

The comparison of :mod:`robustpi.paper.comparison` tunes the linear PI
u = -kp*s + z, dz/dt = -ki*s (:func:`robustpi.controllers.linear_pi`) so that
its design bound on |s| equals the robust PI's ultimate bound s_bar of (16):
for ds/dt = u + rho with |rho| <= r_bar, the proportional part alone keeps
|s| <= r_bar/kp, hence kp = r_bar/s_bar, and ki = (kp/(2*zeta))^2 gives the
s dynamics s'' + kp*s' + ki*s = drho/dt the damping ratio zeta (zeta = 1:
critically damped, ki = kp^2/4, the comparison's choice). Near s = 0 the
robust PI is a high-gain law of slope kp*L*gamma'(0), which this kp matches
for the same bound (README, "Findings").
"""

from __future__ import annotations

from dataclasses import dataclass

from .._validation import positive
from ..gains import RobustPIGains
from .bounds import ultimate_bound

__all__ = ["LinearPIGains", "linear_pi_gains"]


@dataclass(frozen=True)
class LinearPIGains:
    """Gains of the linear PI u = -kp*s + z, dz/dt = -ki*s, and the bound they were tuned to.

    Built by :func:`linear_pi_gains`, which validates its inputs; this frozen record
    itself stores what it is given.

    Parameters
    ----------
    kp, ki : float
        Proportional and integral gains.
    bound : float
        The bound on |s| (r_bar/kp), by default the robust PI's y_bar of (16).
    rbar : float
        The perturbation bound the tuning used.

    Raises
    ------
    dataclasses.FrozenInstanceError
        On assignment to a field (the record is frozen). The constructor does not
        check its arguments; use :func:`linear_pi_gains` for validated gains.

    Examples
    --------
    >>> from robustpi.tuning import LinearPIGains
    >>> lin = LinearPIGains(kp=150.0, ki=5625.0, bound=0.01, rbar=1.5)
    >>> lin.as_kwargs()
    {'kp': 150.0, 'ki': 5625.0}
    """

    kp: float
    ki: float
    bound: float
    rbar: float

    def as_kwargs(self) -> dict[str, float]:
        """``{"kp": .., "ki": ..}`` for :func:`robustpi.controllers.linear_pi`."""
        return {"kp": self.kp, "ki": self.ki}


def linear_pi_gains(
    gains: RobustPIGains | None = None,
    rbar: float | None = None,
    *,
    bound: float | None = None,
    zeta: float = 1.0,
    b_low: float = 1.0,
) -> LinearPIGains:
    """Tune the linear PI baseline to the bound of a robust PI design (or to ``bound``).

    kp = r_bar/(b_low*bound) and ki = (kp/(2*zeta))^2, where ``bound`` is by
    default the robust PI's ultimate bound s_bar of (16),
    :func:`robustpi.tuning.ultimate_bound` ``(gains, rbar)``. With an input
    gain b >= b_low (the second-order loop (25)), the proportional bound is
    r_bar/(b_low*kp).

    Parameters
    ----------
    gains : RobustPIGains, optional
        The robust PI design whose bound the baseline must match.
    rbar : float
        Bound on |rho| (> 0).
    bound : float, optional
        The bound on |s| to tune to, instead of the robust PI's (16).
    zeta : float, default 1
        Damping ratio of the s dynamics (1: critically damped).
    b_low : float, default 1
        Lower bound of the input gain.

    Returns
    -------
    LinearPIGains
        Pass ``.as_kwargs()`` to :func:`robustpi.controllers.linear_pi`.

    Raises
    ------
    ValueError
        For a missing or non-positive argument, or when neither ``gains``
        nor ``bound`` is given (the message names the parameter).

    Examples
    --------
    Example 1's gains at r_bar = 1.5 (s_bar = 0.009666):

    >>> import robustpi as rp
    >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> lin = linear_pi_gains(g, 1.5)
    >>> round(lin.kp, 1), round(lin.ki, 0), round(lin.bound, 6)
    (155.2, 6021.0, 0.009666)
    >>> ctrl = rp.controllers.linear_pi(**lin.as_kwargs(), reference=True)
    """
    if rbar is None:
        raise ValueError("parameter 'rbar' is required")
    rbar = positive("rbar", rbar)
    zeta = positive("zeta", zeta)
    b_low = positive("b_low", b_low)
    if bound is None:
        if not isinstance(gains, RobustPIGains):
            raise ValueError(
                f"parameter 'gains' must be RobustPIGains (or give 'bound'), got {gains!r}"
            )
        bound = ultimate_bound(gains, rbar)
    else:
        bound = positive("bound", bound)
    kp = rbar / (b_low * bound)
    return LinearPIGains(kp=kp, ki=(kp / (2.0 * zeta)) ** 2, bound=float(bound), rbar=rbar)
