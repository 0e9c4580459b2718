"""C code export of discrete controller blocks (:func:`export_c`) and processor in the loop.

The C is generated from the definitions the Python blocks use: the controlled
variable, feedforward and path gains (:mod:`robustpi.codegen._model`) and the
nonlinearities S_M, gamma (4), gamma' (:mod:`robustpi.codegen._cexpr`) are the
block's own numpy functions traced into a graph of operations and written as C
in numpy's order, then checked against the functions numerically before
anything is written; a user's callable exports if it traces.
:mod:`robustpi.codegen.pil` runs the float C on an emulated Cortex-M4F (QEMU)
in closed loop and compares it with the Python block.
"""

from . import pil
from .export import MAX_NAME_LENGTH, STATUS, check_name, export_c

__all__ = ["STATUS", "MAX_NAME_LENGTH", "check_name", "export_c", "pil"]
