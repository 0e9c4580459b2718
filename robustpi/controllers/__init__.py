"""Controller blocks (``control.NonlinearIOSystem`` factories).

The controlled variables they act on are defined once in
:mod:`robustpi.controllers.surfaces`.
"""

from . import surfaces
from ._cascade_pi import CASCADE_FORMS, cascade_pi
from ._chain_pi import CHAIN_FORMS, chain_pi
from ._robust_pi import robust_pi
from ._sliding_pi import SLIDING_FORMS, example_rho_l, sliding_pi
from .baselines import (
    boundary_layer_smc,
    linear_pi,
    sign_smc,
    super_twisting,
    twisting,
)

__all__ = [
    "surfaces",
    "boundary_layer_smc",
    "linear_pi",
    "sign_smc",
    "super_twisting",
    "twisting",
    "cascade_pi",
    "CASCADE_FORMS",
    "chain_pi",
    "CHAIN_FORMS",
    "example_rho_l",
    "robust_pi",
    "sliding_pi",
    "SLIDING_FORMS",
]
