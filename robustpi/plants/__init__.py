"""Uncertain plant blocks (``control.NonlinearIOSystem`` factories)."""

from .first_order import first_order

__all__ = ["first_order"]
