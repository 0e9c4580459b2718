"""Design checks and bounds: conditions (14), bounds (15)-(17), design helpers."""

from .bounds import (
    DEFAULT_DELTA,
    check_vanishing,
    coarse_bound,
    g_function,
    guaranteed_bound,
    ultimate_bound,
    z_bound,
)
from .conditions import check_conditions
from .design import design_first_order
from .report import Check, Report

__all__ = [
    "DEFAULT_DELTA",
    "Check",
    "Report",
    "check_conditions",
    "check_vanishing",
    "coarse_bound",
    "design_first_order",
    "g_function",
    "guaranteed_bound",
    "ultimate_bound",
    "z_bound",
]
