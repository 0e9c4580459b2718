"""``robustpi export-c ... --pil``: run the exported controller on an emulated Cortex-M4F.

After ``export-c`` has written the C, ``--pil`` cross-compiles the same discrete block with
``real="float"`` and runs it under QEMU in closed loop with the spec's plant (and reference)
from the spec's initial state, with the block's computation delay
(:func:`robustpi.codegen.pil.processor_in_the_loop`), prints the comparison with the Python
block, the sizes, the stack and the instructions per step, and makes the exit code 1 when the
run does not pass.
"""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``--pil`` options of ``export-c``."""
    parser.add_argument("--pil", action="store_true",
                        help="also run the controller (float C, Cortex-M4F, -Os) under QEMU "
                        "mps2-an386 against the spec's plant and compare it with the Python "
                        "block (needs gcc-arm-none-eabi, libnewlib-arm-none-eabi, "
                        "qemu-system-arm); exit 1 if it does not agree")
    parser.add_argument("--pil-steps", type=int, default=1000, metavar="K",
                        help="samples of the PIL run (default: 1000)")


def run(args: argparse.Namespace, design: Any, dctrl: Any) -> bool:
    """Run PIL for ``export-c --pil`` and print its report; True when it passes."""
    from ..codegen.pil import processor_in_the_loop

    x0 = [v for s, v in zip(design.loop.state_labels, design.initial_state, strict=True)
          if s.startswith("plant_")]
    # the spec's reference (a block without inputs or states in the loop), for tracking designs
    refs = [b for b in design.loop.syslist
            if b is not design.plant and b.name != design.controller.name and b.ninputs == 0
            and b.nstates == 0]
    res = processor_in_the_loop(dctrl, design.plant, x0, steps=args.pil_steps,
                                reference=refs[0] if refs else None,
                                name=f"{args.name[:20]}_pil", timeout=120)
    print(f"\n{res}")
    return res.ok
