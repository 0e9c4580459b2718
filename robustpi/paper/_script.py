"""The command-line wrapper shared by the scripts in examples/."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from ._result import ExampleResult

__all__ = ["script_main"]


def script_main(
    run: Callable[[Path], ExampleResult], description: str, argv: list[str] | None = None
) -> int:
    """Parse ``--out DIR`` (default ``out``), call ``run``, print its summary.

    Returns 0 when every comparison with the paper passes, else 1.
    """
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument(
        "--out", type=Path, default=Path("out"), help="output folder (default: out)"
    )
    args = parser.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")  # the scripts write PNGs; they never open a window
    result = run(args.out)
    print(result.summary())
    return 0 if result.passed else 1
