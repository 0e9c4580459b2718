"""The exceptions and warnings of the design workflow.

:class:`SpecError` is a :class:`ValueError` for a spec that is wrong (the
command line exits 2); :class:`DesignError` is raised when a valid spec has
no design or its simulation fails (exit 1). :class:`DesignTimeout` is the
:class:`DesignError` of a simulation that ran out of its time budget.
"""

from __future__ import annotations

__all__ = ["DesignCheckWarning", "DesignError", "DesignTimeout", "SpecError"]


class SpecError(ValueError):
    """A spec is invalid; ``key`` is the dotted path of the offending key.

    Parameters
    ----------
    key : str
        Dotted path of the key (``"plant.params.a"``, ``"design.kp"``), or
        ``"<file>"`` for a file that cannot be read as TOML.
    message : str
        What is wrong with it.

    Examples
    --------
    >>> str(SpecError("design.kp", "must be positive, got -3"))
    "key 'design.kp': must be positive, got -3"
    >>> str(SpecError("<file>", "file 'x.toml' cannot be read: No such file or directory"))
    "file 'x.toml' cannot be read: No such file or directory"
    """

    def __init__(self, key: str, message: str) -> None:
        # a file's error is not a key's: its message names the file itself
        super().__init__(message if key == "<file>" else f"key '{key}': {message}")
        self.key = key

    def __reduce__(self) -> tuple:
        return (_spec_error, (self.key, str(self)))


def _spec_error(key: str, text: str) -> SpecError:
    err = SpecError(key, "")
    err.args = (text,)
    return err


class DesignError(ValueError, RuntimeError):
    """No design exists for a valid spec, or its verification cannot run.

    A :class:`ValueError` (an infeasible design is bad input) and a
    :class:`RuntimeError`; catch :class:`SpecError` first when both matter.

    Notes
    -----
    It is a ValueError as bad input is everywhere in the package, and, as
    before, a RuntimeError. The CLI tells it from :class:`SpecError` (exit 1,
    not 2).

    Examples
    --------
    >>> isinstance(DesignTimeout("too slow"), DesignError)
    True
    >>> isinstance(DesignError("no gains satisfy (14)"), ValueError)
    True
    """


class DesignTimeout(DesignError):
    """The design step or its simulation exceeded its wall-clock budget.

    The message names the source of the limit: ``--time-limit``,
    ``time_limit=`` or ``verify.time_limit``.
    """


class DesignCheckWarning(UserWarning):
    """A loaded design's checks no longer pass (or differ from the saved results)."""
