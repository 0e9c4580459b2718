"""robustpi: design toolbox for the nonlinear robust PI controller.

Aguilar-Ibañez, Mendoza-Mendoza, Suarez-Castanon & Davila, "A nonlinear
robust PI controller for an uncertain system", Int. J. Control 87(5), 2014.
"""

from . import (
    controllers,
    discontinuous,
    display,
    ensemble,
    metrics,
    paper,
    plants,
    reference,
    simulation,
    tuning,
    uncertainty,
)
from .gains import RobustPIGains
from .interconnection import interconnect
from .nonlinearities import ALGEBRAIC, ARCTAN, TANH, Gamma, Sigmoid, sat
from .sampled import SampledController, sampled, simulate_sampled
from .simulation import simulate
from .uncertainty import UncertainReal, UncertainSet

__version__ = "0.1.0"

__all__ = [
    "ALGEBRAIC",
    "ARCTAN",
    "TANH",
    "Gamma",
    "RobustPIGains",
    "SampledController",
    "Sigmoid",
    "UncertainReal",
    "UncertainSet",
    "controllers",
    "discontinuous",
    "display",
    "ensemble",
    "interconnect",
    "metrics",
    "paper",
    "plants",
    "reference",
    "sampled",
    "sat",
    "simulate",
    "simulate_sampled",
    "simulation",
    "tuning",
    "uncertainty",
]
