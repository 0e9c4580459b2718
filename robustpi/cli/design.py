"""``robustpi design``: a thin shell over :mod:`robustpi.design`.

The command reads the spec (:meth:`robustpi.design.DesignSpec.from_toml`),
designs (:func:`robustpi.design.design`), verifies and writes the report and
the saved design (:meth:`robustpi.design.Design.report`).
"""

from __future__ import annotations

from pathlib import Path

from ..design import DesignReport, DesignSpec, design

__all__ = ["run_design"]


def run_design(spec: DesignSpec, out_dir: Path | str, *, show_progress: bool = True,
               time_limit: float | None = None) -> DesignReport:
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
        Wall-clock budget of the simulation; default ``spec.verify.time_limit``.

    Returns
    -------
    DesignReport

    Raises
    ------
    DesignError
        When no gains satisfy the spec or the simulation fails.

    Examples
    --------
    >>> import tempfile, robustpi.design as rd
    >>> spec = rd.DesignSpec(plant={"kind": "first_order", "rho": "0.5*sin(t)"},
    ...                      requirements={"rbar": 0.5, "ybar": 0.01},
    ...                      verify={"t_final": 4.0, "n_points": 201})
    >>> run_design(spec, tempfile.mkdtemp(), show_progress=False).ok
    True
    """
    d = design(spec)
    verification = d.verify(progress=None if show_progress else False, time_limit=time_limit)
    return d.report(out_dir, verification=verification)
