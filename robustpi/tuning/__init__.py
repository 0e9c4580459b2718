"""Design checks and bounds: conditions (14), bounds (15)-(17), design helpers,
and the gain rules of the baselines the robust PI is compared with."""

from ..hurwitz import hurwitz_check
from ..records import Check, Report
from .baseline import (
    LinearPIGains,
    check_super_twisting,
    check_twisting,
    linear_pi_gains,
    super_twisting_gains,
    twisting_gains,
)
from .bounds import (
    DEFAULT_DELTA,
    check_vanishing,
    coarse_bound,
    effective_k,
    g_function,
    guaranteed_bound,
    ultimate_bound,
    z_bound,
)
from .chain import (
    CascadeRho,
    ChainDesign,
    ChainRho,
    cascade_rho,
    chain_rho,
    design_chain,
)
from .conditions import check_conditions
from .design import design_first_order
from .lyapunov import (
    companion,
    design_lambdas,
    lams_from_poles,
    lyapunov_check,
    perturbation_bounds,
    reduced_ultimate_bound,
    solve_lyapunov,
)
from .sampling import (
    SAMPLED_METHODS,
    explicit_slope,
    max_explicit_period,
    max_sample_period,
    sampled_radius,
    sampling_check,
)
from .second_order import estimate_rbar, lumped_bound, sliding_bounds

__all__ = [
    "CascadeRho",
    "LinearPIGains",
    "linear_pi_gains",
    "check_super_twisting",
    "check_twisting",
    "super_twisting_gains",
    "twisting_gains",
    "cascade_rho",
    "ChainDesign",
    "ChainRho",
    "chain_rho",
    "design_chain",
    "lams_from_poles",
    "companion",
    "design_lambdas",
    "hurwitz_check",
    "lyapunov_check",
    "perturbation_bounds",
    "reduced_ultimate_bound",
    "solve_lyapunov",
    "DEFAULT_DELTA",
    "Check",
    "Report",
    "check_conditions",
    "check_vanishing",
    "coarse_bound",
    "effective_k",
    "design_first_order",
    "estimate_rbar",
    "g_function",
    "guaranteed_bound",
    "lumped_bound",
    "sliding_bounds",
    "ultimate_bound",
    "z_bound",
    "explicit_slope",
    "max_explicit_period",
    "max_sample_period",
    "sampled_radius",
    "sampling_check",
    "SAMPLED_METHODS",
]
