"""Controller blocks (``control.NonlinearIOSystem`` factories)."""

from .cascade_pi import cascade_pi
from .robust_pi import robust_pi
from .sliding_pi import example_rho_l, sliding_pi

__all__ = ["cascade_pi", "example_rho_l", "robust_pi", "sliding_pi"]
