"""Uncertain plant blocks (``control.NonlinearIOSystem`` factories).

Every plant is a case of the chain of integrators of :func:`chain`; its
input gain b is a number, an :class:`~robustpi.uncertainty.UncertainReal` or
a :class:`StateGain` (:mod:`robustpi.plants.input_gain` states how b_low and
b_high enter the design).
"""

from ._cascade4 import (
    CASCADE4_F_WEIGHTS,
    CASCADE4_PARAMS,
    cascade4,
    default_d1,
    default_d2,
    default_f,
)
from ._chain import MAX_ORDER, StateFn, TimeFn, chain
from ._first_order import first_order
from ._second_order import second_order
from .input_gain import StateGain, gain_bounds
from .pendulum import pendulum_dc_motor

__all__ = [
    "cascade4",
    "CASCADE4_F_WEIGHTS",
    "CASCADE4_PARAMS",
    "default_d1",
    "default_d2",
    "default_f",
    "chain",
    "MAX_ORDER",
    "StateFn",
    "TimeFn",
    "first_order",
    "gain_bounds",
    "pendulum_dc_motor",
    "second_order",
    "StateGain",
]
