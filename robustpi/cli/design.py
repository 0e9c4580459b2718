"""``robustpi design``: a thin shell over :mod:`robustpi.design`.

The command reads the spec (:meth:`robustpi.design.DesignSpec.from_toml`),
designs (:func:`robustpi.design.design`), verifies and writes the report and
the saved design (:meth:`robustpi.design.Design.report`). One budget of work
covers the design and the verification (``--cpu-limit``, or the spec's
``verify.cpu_limit``: CPU seconds of the process, which a loaded machine does
not use up), and a wall-clock limit when one is asked for (``--time-limit``,
or the spec's ``verify.time_limit``); a timeout's message names which.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

from ..design import DesignReport, DesignSpec
from ..design.budget import Deadline
from ..design.numbers import number
from ..design.result import _design_within

__all__ = ["run_design"]


def run_design(spec: DesignSpec, out_dir: Path | str, *, show_progress: bool = True,
               time_limit: float | None = None, cpu_limit: float | None = None,
               save_failed: bool = True) -> DesignReport:
    """Design, check and verify ``spec``; write figure, report and ``design.toml``.

    Parameters
    ----------
    spec : DesignSpec
        The spec.
    out_dir : path
        Output folder.
    show_progress : bool, default True
        Progress bar of the ensemble simulation.
    time_limit : float, optional
        Wall-clock limit in seconds of the design and the verification together
        (the sliding-surface search and the ensemble simulation check it); default
        the spec's ``verify.time_limit``, none unless the spec sets one. A
        timeout's message calls it ``--time-limit`` (this is the command's option)
        or ``verify.time_limit``. Writing the report is not counted.
    cpu_limit : float, optional
        Budget of work in CPU seconds of the process over the same steps
        (``--cpu-limit``); default the spec's ``verify.cpu_limit``. Other
        programs loading the machine do not use it up.
    save_failed : bool, default True
        Write ``design.toml`` also when a check fails (``robustpi design`` passes its
        ``--force``: without it a failed design is reported but not saved).

    Returns
    -------
    DesignReport

    Raises
    ------
    SpecError
        A ValueError naming ``time_limit``, when it is not a number in (0, 86400].
    DesignError
        When no gains satisfy the spec or the simulation fails.
    DesignTimeout
        A DesignError, when the budget runs out (the message names its source).

    Examples
    --------
    >>> import tempfile, robustpi.design as rd
    >>> spec = rd.DesignSpec(plant={"kind": "first_order", "rho": "0.5*sin(t)"},
    ...                      requirements={"rbar": 0.5, "ybar": 0.01},
    ...                      verify={"t_final": 4.0, "n_points": 201})
    >>> run_design(spec, tempfile.mkdtemp(), show_progress=False).ok
    True
    """
    if time_limit is None:
        seconds, key = spec.verify.time_limit, "verify.time_limit"
    else:
        seconds = number("time_limit", time_limit, positive=True, limit=86400)
        key = "--time-limit"
    if cpu_limit is None:
        cpu, cpu_key = spec.verify.cpu_limit, "verify.cpu_limit"
    else:
        cpu = number("cpu_limit", cpu_limit, positive=True, limit=86400)
        cpu_key = "--cpu-limit"
    deadline = Deadline()
    with contextlib.ExitStack() as stack:
        stack.enter_context(deadline.armed(cpu, cpu_key, clock="cpu"))
        if seconds is not None:
            stack.enter_context(deadline.armed(seconds, key))
        d = _design_within(spec, deadline)
        verification = d.verify(progress=None if show_progress else False)
    save = bool(save_failed) or (d.check().ok and verification.ok)
    return d.report(out_dir, verification=verification, save=save)
