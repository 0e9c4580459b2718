"""Controller blocks (``control.NonlinearIOSystem`` factories).

The controlled variables they act on are defined once in
:mod:`robustpi.controllers.surfaces`.
"""

from . import surfaces
from .baselines import (
    boundary_layer_smc,
    check_super_twisting,
    check_twisting,
    linear_pi,
    sign_smc,
    super_twisting,
    super_twisting_gains,
    twisting,
    twisting_gains,
)
from .cascade_pi import cascade_pi
from .chain_pi import chain_pi
from .robust_pi import robust_pi
from .sliding_pi import example_rho_l, sliding_pi

__all__ = [
    "surfaces",
    "boundary_layer_smc",
    "check_super_twisting",
    "check_twisting",
    "linear_pi",
    "sign_smc",
    "super_twisting",
    "super_twisting_gains",
    "twisting",
    "twisting_gains",
    "cascade_pi",
    "chain_pi",
    "example_rho_l",
    "robust_pi",
    "sliding_pi",
]
