"""Uncertain plant blocks (``control.NonlinearIOSystem`` factories)."""

from .cascade4 import cascade4
from .first_order import first_order
from .pendulum import pendulum_dc_motor
from .second_order import second_order

__all__ = ["cascade4", "first_order", "pendulum_dc_motor", "second_order"]
