"""Files written atomically: a reader never sees half a file, an interrupted run leaves none.

Every writer of robustpi (reports, figures, ``design.toml``, ``comparison.md``, the C files)
goes through this module. A file is written to a temporary file in the target's own folder
(created with ``O_EXCL``, so nothing that already exists is opened, and never through a
symlink), flushed and fsynced, then moved over the target with :func:`os.replace`, which is
atomic on POSIX and Windows within one file system. A symlink at the target is replaced by
the new file; the file it pointed to is never written. When the write fails or is
interrupted (an exception, Ctrl-C, SIGTERM turned into an exception), the temporary file is
removed and the target is left as it was.

The temporary files are named ``.<name>.<pid>.<random>.tmp<suffix>`` (hidden, with the
target's suffix, so matplotlib picks the format from it), so that a process that has killed
its workers can remove what they left (:func:`remove_temporaries`).

This module is at the bottom layer: it imports nothing of robustpi.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import shutil
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

__all__ = ["atomic_path", "write_text", "write_bytes", "save_figure", "remove_temporaries"]


def _umask() -> int:
    """The process's umask, read without changing it where the platform allows."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _temporary_name(target: Path) -> str:
    # the name is cut so that a target whose own name is near the file system's limit
    # (255 bytes) still has a temporary name that fits; the suffix is kept (whole if short)
    suffix = target.suffix if len(target.suffix) <= 16 else ""
    return f".{target.name[:100]}.{os.getpid()}.{secrets.token_hex(4)}.tmp{suffix}"


_TEMPORARY = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)\.[0-9a-f]{8}\.tmp(\.[^.]*)?$")


def _running(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (a zombie writes nothing more)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, owned by someone else
        return True
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as fh:
            return fh.read().rpartition(")")[2].split()[0] not in ("Z", "X")
    except (OSError, IndexError):
        return True


def _fsync_folder(folder: Path) -> None:
    """Make the rename durable (best effort: not every platform opens folders)."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(
    path: str | os.PathLike[str], *, mode: int | None = None, overwrite: bool = True
) -> Iterator[Path]:
    """A temporary path to write instead of ``path``; moved over ``path`` on success.

    Parameters
    ----------
    path : str or os.PathLike
        The file to (re)place. Its folder must exist.
    mode : int, optional
        Permission bits of the new file; default ``0o666`` less the umask (what
        ``open(path, "w")`` would give a new file).
    overwrite : bool, default True
        Replace an existing ``path``. With False the finished file is hard-linked into
        place, which fails on an existing name even in a race (``FileExistsError``), so
        nothing is ever replaced.

    Yields
    ------
    Path
        An empty file in the same folder, created exclusively, to be written (by name
        or by opening it again). When the block ends normally, it is fsynced and
        replaces ``path``; when the block raises (any exception, KeyboardInterrupt
        included), it is removed and ``path`` is untouched.

    Raises
    ------
    FileExistsError
        With ``overwrite=False``, when ``path`` exists (a symlink included).
    OSError
        When the folder does not exist or cannot be written, or ``path`` is a folder.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from robustpi._files import atomic_path
    >>> target = Path(tempfile.mkdtemp()) / "data.txt"
    >>> with atomic_path(target) as tmp:
    ...     _ = tmp.write_text("complete")
    >>> target.read_text()
    'complete'
    """
    target = Path(path)
    folder = target.parent
    if target.is_dir() and not target.is_symlink():
        raise IsADirectoryError(21, "Is a directory", str(target))
    bits = (0o666 & ~_umask()) if mode is None else mode
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
    while True:
        tmp = folder / _temporary_name(target)
        try:
            fd = os.open(tmp, flags, bits)
        except FileExistsError:  # pragma: no cover - 32 random bits collided
            continue
        break
    os.close(fd)
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        if overwrite:
            os.replace(tmp, target)
        else:
            _link_new(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_folder(folder)


def _link_new(tmp: Path, target: Path) -> None:
    """Put the finished ``tmp`` at ``target`` only if no file of that name exists."""
    try:
        os.link(tmp, target)
    except FileExistsError:
        raise
    except OSError:  # a file system without hard links: exclusive create, then copy
        with open(target, "xb") as out, open(tmp, "rb") as src:
            shutil.copyfileobj(src, out)
            out.flush()
            os.fsync(out.fileno())
    os.unlink(tmp)


def write_bytes(
    path: str | os.PathLike[str], data: bytes, *, overwrite: bool = True
) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_path`).

    Parameters
    ----------
    path : str or os.PathLike
        The file; replaced if it exists (a symlink there is replaced, not followed).
    data : bytes
        The content.
    overwrite : bool, default True
        Replace an existing file; with False an existing one raises ``FileExistsError``.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OSError
        When the file cannot be written; ``path`` is then unchanged.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from robustpi._files import write_bytes
    >>> write_bytes(Path(tempfile.mkdtemp()) / "b.bin", b"\\x00\\x01").read_bytes()
    b'\\x00\\x01'
    """
    target = Path(path)
    with atomic_path(target, overwrite=overwrite) as tmp:
        fd = os.open(tmp, os.O_WRONLY | os.O_TRUNC | getattr(os, "O_NOFOLLOW", 0))
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
    return target


def write_text(
    path: str | os.PathLike[str], text: str, encoding: str = "utf-8", *, overwrite: bool = True
) -> Path:
    """Write ``text`` to ``path`` atomically (:func:`atomic_path`).

    Parameters
    ----------
    path : str or os.PathLike
        The file; replaced if it exists (a symlink there is replaced, not followed).
    text : str
        The content.
    encoding : str, default "utf-8"
        Its encoding.
    overwrite : bool, default True
        Replace an existing file; with False an existing one raises ``FileExistsError``.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OSError
        When the file cannot be written; ``path`` is then unchanged.
    UnicodeEncodeError
        When ``text`` cannot be encoded; ``path`` is then unchanged.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from robustpi._files import write_text
    >>> write_text(Path(tempfile.mkdtemp()) / "a.md", "# title\\n").read_text()
    '# title\\n'
    """
    return write_bytes(path, text.encode(encoding), overwrite=overwrite)


def save_figure(fig: Any, path: str | os.PathLike[str], **savefig: Any) -> Path:
    """``fig.savefig(path, **savefig)``, atomically (:func:`atomic_path`).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure (not closed here).
    path : str or os.PathLike
        The image file; its suffix gives the format unless ``format=`` does.
    **savefig
        Passed to :meth:`matplotlib.figure.Figure.savefig` (``dpi``, ``bbox_inches``, ...).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OSError
        When the file cannot be written; ``path`` is then unchanged.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> from robustpi._files import save_figure
    >>> fig, ax = plt.subplots()
    >>> save_figure(fig, Path(tempfile.mkdtemp()) / "f.png", dpi=50).stat().st_size > 0
    True
    >>> plt.close(fig)
    """
    target = Path(path)
    if "format" not in savefig and target.suffix:
        savefig["format"] = target.suffix[1:].lower()
    with atomic_path(target) as tmp:
        fig.savefig(tmp, **savefig)
    return target


def remove_temporaries(folder: str | os.PathLike[str],
                       pids: Iterable[int] | None = None) -> list[Path]:
    """Remove the temporary files that :func:`atomic_path` left under ``folder``.

    Only a process killed in the middle of a write leaves one (an exception removes
    its own). A parent that has killed its workers calls this afterwards.

    Parameters
    ----------
    folder : str or os.PathLike
        Searched recursively (symlinked folders are not followed).
    pids : iterable of int, optional
        Remove only the files of these processes. Default: the files of every process
        that no longer runs (a write still in progress elsewhere is left alone).

    Returns
    -------
    list of Path
        The files removed.

    Raises
    ------
    OSError
        Never for a file that vanished meanwhile; only when ``folder`` cannot be listed.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from robustpi._files import remove_temporaries
    >>> folder = Path(tempfile.mkdtemp())
    >>> _ = (folder / ".r.md.123.0badcafe.tmp.md").write_text("half")
    >>> [p.name for p in remove_temporaries(folder, pids=[123])]
    ['.r.md.123.0badcafe.tmp.md']
    """
    wanted = None if pids is None else {int(p) for p in pids}
    removed: list[Path] = []
    root = Path(folder)
    if not root.is_dir():
        return removed
    for dirpath, _dirs, files in os.walk(root):
        for name in files:
            match = _TEMPORARY.match(name)
            if match is None:
                continue
            pid = int(match["pid"])
            if (pid not in wanted) if wanted is not None else _running(pid):
                continue
            p = Path(dirpath) / name
            with contextlib.suppress(FileNotFoundError):
                p.unlink()
                removed.append(p)
    return removed
