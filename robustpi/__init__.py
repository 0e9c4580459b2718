"""robustpi: design toolbox for the nonlinear robust PI controller.

Aguilar-Ibañez, Mendoza-Mendoza, Suarez-Castanon & Davila, "A nonlinear
robust PI controller for an uncertain system", Int. J. Control 87(5), 2014.
"""

from . import (
    controllers,
    display,
    ensemble,
    paper,
    plants,
    reference,
    simulation,
    tuning,
    uncertainty,
)
from .gains import RobustPIGains
from .nonlinearities import ALGEBRAIC, ARCTAN, TANH, Gamma, Sigmoid, sat
from .uncertainty import UncertainReal, UncertainSet

__version__ = "0.1.0"

__all__ = [
    "ALGEBRAIC",
    "ARCTAN",
    "TANH",
    "Gamma",
    "RobustPIGains",
    "Sigmoid",
    "UncertainReal",
    "UncertainSet",
    "controllers",
    "display",
    "ensemble",
    "paper",
    "plants",
    "reference",
    "sat",
    "simulation",
    "tuning",
    "uncertainty",
]
