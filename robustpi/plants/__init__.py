"""Uncertain plant blocks (``control.NonlinearIOSystem`` factories).

Every plant is a case of the chain of integrators of :func:`chain`; its
input gain b is a number, an :class:`~robustpi.uncertainty.UncertainReal` or
a :class:`StateGain` (:mod:`robustpi.plants.input_gain` states how b_low and
b_high enter the design).
"""

from .cascade4 import cascade4
from .chain import chain
from .first_order import first_order
from .input_gain import StateGain, gain_bounds
from .pendulum import pendulum_dc_motor
from .second_order import second_order

__all__ = [
    "cascade4",
    "chain",
    "first_order",
    "gain_bounds",
    "pendulum_dc_motor",
    "second_order",
    "StateGain",
]
