"""The command-line wrapper shared by the scripts in examples/."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

from .._signals import exit_code, raising_signals, signal_name
from ..records import ExampleResult

__all__ = ["script_main"]


def script_main(
    run: Callable[[Path], ExampleResult], description: str, argv: list[str] | None = None
) -> int:
    """Parse ``--out DIR`` (default ``out``), call ``run``, print its summary.

    Parameters
    ----------
    run : callable
        A reproduction's ``run(out_dir)``, returning an :class:`~robustpi.records.ExampleResult`.
    description : str
        The script's ``--help`` text.
    argv : list of str, optional
        The arguments (default: the command line's).

    Returns
    -------
    int
        The exit code: 0 when every comparison with the paper passes, else 1; 130 or 143
        when SIGINT or SIGTERM stopped the run (its pools' workers killed, no half file).

    Raises
    ------
    SystemExit
        On ``--help`` or a bad argument (argparse's exit code 2).

    Examples
    --------
    >>> import tempfile
    >>> from robustpi.paper import ExampleResult, PaperComparison
    >>> from robustpi.paper._script import script_main
    >>> def run(out):
    ...     return ExampleResult("demo", comparisons=[PaperComparison("x", "1", 1.0, True)])
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     code = script_main(run, "A demo.", ["--out", tmp])
    <BLANKLINE>
    <BLANKLINE>
    Paper vs toolbox:
      [PASS] x: paper '1', toolbox 1 ()
    >>> code
    0
    """
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument(
        "--out", type=Path, default=Path("out"), help="output folder (default: out)"
    )
    args = parser.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")  # the scripts write PNGs; they never open a window
    try:
        with raising_signals():
            result = run(args.out)
    except KeyboardInterrupt as err:  # Ctrl-C or SIGTERM: the pools have killed their workers
        print(f"interrupted ({signal_name(err)})", file=sys.stderr)
        return exit_code(err)
    print(result.summary())
    return 0 if result.passed else 1
