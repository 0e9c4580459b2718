"""The figure of a design's verification: |s| on a log scale, u, and ||q|| (cascade, chain)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .._files import save_figure
from .kinds import PLANT_KINDS
from .spec import DesignSpec

__all__ = ["MAX_PLOTTED", "verification_figure"]

MAX_PLOTTED = 300
"""At most this many runs are drawn (the nominal plant, then corners, then samples)."""

MAX_POINTS = 4000
"""Each trace is drawn with at most about this many points (peaks kept, see :func:`_thin`)."""


def _thin(t: np.ndarray, y: np.ndarray, peak: bool) -> tuple[np.ndarray, np.ndarray]:
    """At most ~MAX_POINTS points: per bin the max of ``y`` (``peak``) or its first value."""
    stride = -(-t.size // MAX_POINTS)
    if stride <= 1:
        return t, y
    n = t.size // stride * stride
    tt = t[:n:stride]
    yy = y[:n].reshape(-1, stride)
    return tt, (yy.max(axis=1) if peak else yy[:, 0])



def verification_figure(spec: DesignSpec, runs: list[dict[str, Any]], labels: list[str],
                        bands: dict[str, float], path: Path) -> Path:
    """Draw the runs against their bands and save a PNG at ``path``.

    Returns
    -------
    Path
        ``path``.
    """
    import matplotlib.pyplot as plt

    has_q = "q" in runs[0]
    bands = dict(bands)
    q_bound = bands.pop("q bound", None)
    fig, ax = plt.subplots(3 if has_q else 2, 1, figsize=(8, 9 if has_q else 6.5), sharex=True,
                           constrained_layout=True)
    style = {"nominal": ("k", 1.6, 1.0), "corner": ("C0", 1.0, 0.8), "sample": ("0.6", 0.6, 0.5)}
    shown: set[str] = set()
    rank = ["nominal", "corner", "sample"]
    chosen = sorted(range(len(runs)), key=lambda i: (rank.index(labels[i]), i))[:MAX_PLOTTED]
    order = sorted(chosen, key=lambda i: -rank.index(labels[i]))
    for i in order:
        run, lab = runs[i], labels[i]
        color, lw, a = style[lab]
        legend = None if lab in shown else lab
        shown.add(lab)
        ax[0].semilogy(*_thin(run["t"], np.maximum(np.abs(run["s"]), 1e-12), True),
                       color=color, lw=lw, alpha=a, label=legend)
        ax[1].plot(*_thin(run["t"], run["u"], False), color=color, lw=lw, alpha=a)
        if has_q:
            ax[2].semilogy(*_thin(run["t"], np.maximum(run["q"], 1e-12), True),
                           color=color, lw=lw, alpha=a)
    after = spec.verify.after
    for (name, value), ls in zip(bands.items(), ("-", "--", ":"), strict=False):
        ax[0].axhline(value, color="C3", ls=ls, lw=1.0, label=f"{name} = {value:.3g}")
    ax[0].axvline(after, color="0.3", lw=0.8, ls="-.", label=f"t = {after:g} s")
    ax[0].set_ylim(min(bands.values()) * 1e-3, None)
    ax[0].set_ylabel(PLANT_KINDS[spec.kind].variable_label)
    ax[0].legend(loc="upper right", fontsize=8, ncol=2)
    if spec.kind == "chain":
        what = f"chain of order {spec.plant.n}"
        text = "; ".join(f"{k.replace('.', '_')} = {e.text}"
                         for k, e in spec.plant.expressions.items()) or "no perturbation"
    else:
        what = "f" if spec.kind == "cascade" else "rho"
        text = spec.plant.expressions[what].text
    text = text if len(text) <= 70 else text[:67] + "..."
    drawn = f"{len(chosen)} of {len(runs)}" if len(chosen) < len(runs) else f"{len(runs)}"
    plural = "plant" if len(runs) == 1 else "plants"
    sep = ": " if spec.kind == "chain" else " = "
    ax[0].set_title(f"{spec.title}\n{what}{sep}{text}; {drawn} {plural}", fontsize=10)
    ax[1].set_ylabel("control u")
    if has_q:
        if q_bound is not None:
            ax[2].axhline(q_bound, color="C3", ls="--", lw=1.0,
                          label=f"q bound (Note 1, Lyapunov) = {q_bound:.3g}")
        ax[2].axvline(after, color="0.3", lw=0.8, ls="-.")
        last = spec.plant.n - 1 if spec.kind == "chain" else 3
        ax[2].set_ylabel(f"||q||, q = (x1, ..., x{last})" if last > 3 else
                         "||q||, q = (" + ", ".join(f"x{i}" for i in range(1, last + 1)) + ")")
        ax[2].legend(loc="upper right", fontsize=8)
    ax[-1].set_xlabel("time [s]")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
    save_figure(fig, path, dpi=120)  # atomically
    plt.close(fig)
    return path
