"""Where the reproductions of the paper's examples write their files; what their figures share."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .. import _files

__all__ = ["output_dir", "save_figure", "sigma_bands"]


def output_dir(out_dir: Path | str) -> Path:
    """The folder a reproduction writes to, created if needed.

    Parameters
    ----------
    out_dir : pathlib.Path or str
        The folder.

    Returns
    -------
    pathlib.Path
        ``out_dir`` as a path; it exists.

    Raises
    ------
    OSError
        If the folder cannot be created (a file of that name exists, no permission).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from robustpi.paper._output import output_dir
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     output_dir(Path(tmp) / "a" / "b").is_dir()
    True
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return out


def save_figure(fig: Any, path: Path, dpi: int = 130) -> Path:
    """Save ``fig`` as PNG and close it (reproductions make many figures).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : pathlib.Path
        Where to write it.
    dpi : int, default 130
        Resolution.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    OSError
        If the file cannot be written.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> from robustpi.paper._output import save_figure
    >>> fig, ax = plt.subplots()
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     save_figure(fig, Path(tmp) / "f.png").stat().st_size > 0
    True
    """
    import matplotlib.pyplot as plt

    _files.save_figure(fig, path, dpi=dpi)  # atomically: never half a PNG
    plt.close(fig)
    return path


def sigma_bands(ax: Any, sigma_bar: float, sigma_guaranteed: float,
                guaranteed: str = "guaranteed bound") -> None:
    """Draw a sigma panel's bands on ``ax``: ±sigma_bar of (16) shaded, ±sigma_guaranteed
    (:func:`robustpi.tuning.guaranteed_bound`) dashed, named ``guaranteed`` in the legend."""
    sb, sg = sigma_bar, sigma_guaranteed
    ax.axhspan(-sb, sb, color="C2", alpha=0.25, label=rf"$\pm\bar\sigma$ (16) = ±{sb:.3g}")
    ax.axhline(sg, color="C3", ls="--", lw=1.0, label=f"{guaranteed} ±{sg:.3g}")
    ax.axhline(-sg, color="C3", ls="--", lw=1.0)
