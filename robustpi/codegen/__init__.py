"""C code export of discrete controller blocks (:func:`export_c`) and processor in the loop.

The C is generated from the definitions the Python blocks use: the
nonlinearities by a small expression emitter (:mod:`robustpi.codegen._cexpr`),
the controlled variables and path gains recognised from the block's own
functions and checked against them numerically before anything is written.
:mod:`robustpi.codegen.pil` runs the float C on an emulated Cortex-M4F (QEMU)
in closed loop and compares it with the Python block.
"""

from . import pil
from .export import MAX_NAME_LENGTH, STATUS, check_name, export_c

__all__ = ["STATUS", "MAX_NAME_LENGTH", "check_name", "export_c", "pil"]
