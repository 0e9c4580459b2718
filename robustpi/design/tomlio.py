"""Reading specs and saved designs from TOML, and a small TOML writer.

The writer (:func:`dumps`) covers what specs and saved designs hold: tables,
strings, booleans, integers, floats (``repr``, so every float round-trips
bit for bit; ``inf`` and ``nan`` as TOML spells them), arrays of those and
arrays of tables. It is 80 lines, so robustpi does not depend on a TOML
writing package; :mod:`tomllib` (``tomli`` on Python 3.10) reads.

:func:`read_toml` refuses anything but a regular file of at most
:data:`MAX_FILE_BYTES` (a FIFO or a device would block, a huge file would
exhaust memory), non-UTF-8 text and invalid or too deeply nested TOML, each
with a :class:`~robustpi.design.SpecError` for the key ``"<file>"``.
"""

from __future__ import annotations

import math
import os
import re
import stat
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .errors import SpecError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["MAX_FILE_BYTES", "dumps", "loads", "read_toml"]

MAX_FILE_BYTES = 1_000_000
"""The largest spec or saved design read (1 MB)."""

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(key: Any) -> str:
    key = str(key)
    return key if _BARE.match(key) else _string(key)


def _string(text: str) -> str:
    out = ['"']
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{_key(k)} = {_value(v)}" for k, v in value.items()
                               if v is not None) + "}"
    if hasattr(value, "item"):  # numpy scalars
        return _value(value.item())
    raise TypeError(f"cannot write {type(value).__name__} {value!r} as TOML")


def _is_table_array(value: Any) -> bool:
    return (isinstance(value, (list, tuple)) and len(value) > 0
            and all(isinstance(v, Mapping) for v in value))


def _inline(value: Any, path: list[str]) -> bool:
    """A flat, short table inside a table is written inline: ``a = {nominal = 1.0, ...}``."""
    return (bool(path) and isinstance(value, Mapping)
            and not any(isinstance(v, Mapping) or _is_table_array(v) for v in value.values())
            and len(_value(value)) <= 72)


def _table(data: Mapping[str, Any], path: list[str], out: list[str]) -> None:
    subs = []
    for key, value in data.items():
        if value is None:
            continue
        if (isinstance(value, Mapping) and not _inline(value, path)) or _is_table_array(value):
            subs.append((key, value))
        else:
            out.append(f"{_key(key)} = {_value(value)}")
    for key, value in subs:
        name = ".".join(_key(p) for p in [*path, key])
        if isinstance(value, Mapping):
            out += ["", f"[{name}]"]
            _table(value, [*path, key], out)
        else:
            for item in value:
                out += ["", f"[[{name}]]"]
                _table(item, [*path, key], out)


def dumps(data: Mapping[str, Any], header: str = "") -> str:
    """Write a mapping as TOML text (``None`` values are left out).

    Parameters
    ----------
    data : mapping
        Nested mappings of strings, bools, ints, floats and lists.
    header : str, optional
        Comment lines put first (each prefixed with ``#``).

    Returns
    -------
    str

    Raises
    ------
    TypeError
        For a value TOML cannot hold.

    Examples
    --------
    >>> text = dumps({"title": "x", "gains": {"kp": 3.0, "gamma": {"alpha": "arctan"}}})
    >>> print(text)
    title = "x"
    <BLANKLINE>
    [gains]
    kp = 3.0
    gamma = {alpha = "arctan"}
    <BLANKLINE>
    >>> loads(text)["gains"]["kp"]
    3.0
    """
    out = [f"# {line}".rstrip() for line in header.splitlines()]
    _table(data, [], out)
    while out and out[0] == "":
        out.pop(0)
    return "\n".join(out) + "\n"


def loads(text: str, what: str = "<string>") -> dict[str, Any]:
    """Parse TOML text.

    Parameters
    ----------
    text : str
        The TOML document.
    what : str
        Where it comes from, for the error message.

    Returns
    -------
    dict

    Raises
    ------
    SpecError
        For invalid TOML (key ``"<file>"``), including nesting too deep for
        the parser.

    Examples
    --------
    >>> loads("a = 1")
    {'a': 1}
    """
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SpecError("<file>", f"{what} is not valid TOML: {err}") from None
    except (RecursionError, MemoryError):
        raise SpecError("<file>", f"{what} is nested too deeply to read as TOML") from None
    except ValueError:  # an integer longer than Python converts (sys.get_int_max_str_digits)
        limit = getattr(sys, "get_int_max_str_digits", lambda: 4300)() or 4300
        long = re.search(rf"[0-9_]{{{limit + 1},}}", text)
        line = f" (line {text.count(chr(10), 0, long.start()) + 1})" if long else ""
        raise SpecError("<file>", f"{what} holds an integer of more than {limit} digits"
                        f"{line}; a number that large cannot be a gain, a bound or a "
                        "count") from None


def read_toml(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a TOML file that must be a regular file of at most :data:`MAX_FILE_BYTES`.

    Parameters
    ----------
    path : path-like
        The file.

    Returns
    -------
    dict

    Raises
    ------
    SpecError
        For a missing, unreadable, special (FIFO, device, directory), too
        large or non-UTF-8 file, or invalid TOML; the key is ``"<file>"``.

    Examples
    --------
    >>> read_toml("/nonexistent.toml")
    Traceback (most recent call last):
    ...
    robustpi.design.errors.SpecError: file '/nonexistent.toml' cannot be read: No such file or directory
    """  # noqa: E501
    path = Path(path)
    try:
        info = os.stat(path)
    except OSError as err:
        raise SpecError("<file>", f"file '{path}' cannot be read: {err.strerror}") from None
    if not stat.S_ISREG(info.st_mode):
        raise SpecError("<file>", f"file '{path}' is not a regular file")
    if info.st_size > MAX_FILE_BYTES:
        raise SpecError("<file>", f"file '{path}' has {info.st_size} bytes; at most "
                        f"{MAX_FILE_BYTES} are read")
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except OSError as err:
        raise SpecError("<file>", f"file '{path}' cannot be read: {err.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise SpecError("<file>", f"file '{path}' is not UTF-8 text: {err.reason}") from None
    return loads(text, f"file '{path}'")
