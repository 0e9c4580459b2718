"""The spec format of ``robustpi design``: see :mod:`robustpi.design.spec`.

The command line reads specs with :meth:`robustpi.design.DesignSpec.from_toml`;
this module keeps the names of robustpi 0.1 (``load_spec``, ``parse_spec``).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..design import DesignSpec

__all__ = ["load_spec", "parse_spec"]


def load_spec(path: str | Path) -> DesignSpec:
    """Read and validate a TOML spec file (:meth:`DesignSpec.from_toml`).

    Parameters
    ----------
    path : path
        The spec file.

    Returns
    -------
    DesignSpec

    Raises
    ------
    SpecError
        Naming the offending key (or the file, for an unreadable file: key ``"<file>"``).

    Examples
    --------
    >>> load_spec("/nonexistent.toml")
    Traceback (most recent call last):
    ...
    robustpi.design.errors.SpecError: file '/nonexistent.toml' cannot be read: No such file or directory
    """  # noqa: E501
    return DesignSpec.from_toml(path)


def parse_spec(data: Mapping[str, Any], source: Path | None = None) -> DesignSpec:
    """Validate a spec already read into a dict (:meth:`DesignSpec.from_dict`).

    Parameters
    ----------
    data : mapping
        The spec's tables.
    source : Path, optional
        Where it came from.

    Returns
    -------
    DesignSpec

    Raises
    ------
    SpecError
        Naming the offending key.

    Examples
    --------
    >>> parse_spec({"plant": {"kind": "first_order", "rho": "sin(t)"},
    ...             "requirements": {"rbar": 1, "ybar": 0.01}}).rbar
    1.0
    """
    return DesignSpec.from_dict(data, source=source)
