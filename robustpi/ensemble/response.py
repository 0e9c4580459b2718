"""The result of an ensemble simulation."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np

__all__ = ["EnsembleResponse"]


@dataclass(repr=False)
class EnsembleResponse:
    """Time responses of N samples of one system.

    Attributes
    ----------
    time : ndarray, shape (ntimes,)
        Output times (decimated when the simulation kept decimated traces).
    outputs : ndarray, shape (noutputs, N, ntimes), or None
        System outputs; None when only metrics were kept.
    states : ndarray, shape (nstates, N, ntimes), or None
        States; None when only metrics were kept.
    inputs : ndarray, shape (ninputs, ntimes)
        External inputs (the same for every sample).
    samples : dict of str to ndarray (N,)
        The sampled parameter values.
    params : dict
        Fixed parameter overrides common to every sample.
    metrics : dict of str to ndarray (N,)
        Per-sample values computed by the ``metrics`` callable, if any.
    output_labels, state_labels, input_labels : list of str
        Signal names.
    sysname : str
        Name of the simulated system.
    """

    time: np.ndarray
    outputs: np.ndarray | None
    states: np.ndarray | None
    inputs: np.ndarray
    samples: dict[str, np.ndarray]
    params: dict[str, Any]
    output_labels: list[str]
    state_labels: list[str]
    input_labels: list[str]
    sysname: str = ""
    metrics: dict[str, np.ndarray] = field(default_factory=dict)
    nsamples: int = 0

    def __post_init__(self) -> None:
        if not self.nsamples:
            if self.outputs is not None:
                self.nsamples = self.outputs.shape[1]
            elif self.samples:
                self.nsamples = len(next(iter(self.samples.values())))

    def __len__(self) -> int:
        return self.nsamples

    def __repr__(self) -> str:
        kept = "metrics only" if self.outputs is None else f"{self.time.size} times"
        return (
            f"<EnsembleResponse {self.sysname}: {self.nsamples} samples, {kept}, "
            f"outputs {self.output_labels}, sampled {list(self.samples)}, "
            f"metrics {list(self.metrics)}>"
        )

    def sample_params(self, k: int) -> dict[str, Any]:
        """The parameters of sample ``k``: fixed params and its sampled values."""
        self._check_index(k)
        return dict(self.params) | {key: float(v[k]) for key, v in self.samples.items()}

    def _check_index(self, k: int) -> None:
        if not -self.nsamples <= k < self.nsamples:
            raise IndexError(f"sample index {k} out of range for {self.nsamples} samples")

    def signal(self, name: str) -> np.ndarray:
        """The (N, ntimes) trace of an output or, failing that, a state, by name."""
        self._require_traces()
        if name in self.output_labels:
            return self.outputs[self.output_labels.index(name)]
        if name in self.state_labels:
            return self.states[self.state_labels.index(name)]
        raise ValueError(
            f"signal {name!r} is neither an output {self.output_labels} "
            f"nor a state {self.state_labels}"
        )

    def _require_traces(self) -> None:
        if self.outputs is None:
            raise ValueError("traces were not kept (keep='metrics'); simulate with keep='all'")

    def response(self, k: int) -> ct.TimeResponseData:
        """Sample ``k`` as a :class:`control.TimeResponseData`, like input_output_response's."""
        self._require_traces()
        self._check_index(k)
        return ct.TimeResponseData(
            self.time,
            self.outputs[:, k, :],
            self.states[:, k, :],
            self.inputs,
            params=self.sample_params(k),
            output_labels=self.output_labels,
            state_labels=self.state_labels,
            input_labels=self.input_labels,
            sysname=self.sysname,
            title=f"Ensemble sample {k} of {self.sysname}",
            issiso=len(self.output_labels) == 1 and len(self.input_labels) == 1,
            plot_inputs=len(self.input_labels) > 0,
        )

    def plot(
        self,
        signals: Sequence[str] | str | None = None,
        *,
        band: str = "quantile",
        quantiles: tuple[float, float] = (0.05, 0.95),
        traces: int = 0,
        highlight: int | None = None,
        ax: Any = None,
    ) -> tuple[Any, np.ndarray]:
        """Plot the median and a band over the samples for each signal.

        Parameters
        ----------
        signals : str or sequence of str, optional
            Output or state names; all outputs by default.
        band : {"quantile", "envelope"}, default "quantile"
            Shade between the given quantiles, or between min and max.
        quantiles : (float, float), default (0.05, 0.95)
            Band limits for ``band="quantile"``.
        traces : int, default 0
            Also draw this many individual sample traces (thin lines).
        highlight : int, optional
            Draw this sample's trace in bold (e.g. the worst sample).
        ax : matplotlib Axes or array of Axes, optional
            Axes to draw into, one per signal.

        Returns
        -------
        (matplotlib.figure.Figure, ndarray of Axes)
        """
        import matplotlib.pyplot as plt

        self._require_traces()
        if band not in ("quantile", "envelope"):
            raise ValueError(f"parameter 'band' must be 'quantile' or 'envelope', got {band!r}")
        lo_q, hi_q = quantiles
        if not 0 <= lo_q < hi_q <= 1:
            raise ValueError(
                f"parameter 'quantiles' must satisfy 0 <= lo < hi <= 1, got {quantiles}"
            )
        names = [signals] if isinstance(signals, str) else list(signals or self.output_labels)
        if ax is not None and np.atleast_1d(ax).size != len(names):
            raise ValueError(f"parameter 'ax' must hold {len(names)} axes, one per signal")
        if ax is None:
            fig, axes = plt.subplots(len(names), 1, sharex=True, squeeze=False,
                                     figsize=(7, 2.2 * len(names) + 0.6))
            axes = axes[:, 0]
        else:
            axes = np.atleast_1d(ax)
            fig = axes[0].figure
        for a, name in zip(axes, names, strict=True):
            data = self.signal(name)
            if band == "envelope":
                lo, hi, label = data.min(axis=0), data.max(axis=0), "envelope (min-max)"
            else:
                lo, hi = np.quantile(data, [lo_q, hi_q], axis=0)
                label = f"{100 * lo_q:g}-{100 * hi_q:g} % band"
            a.fill_between(self.time, lo, hi, alpha=0.3, label=label, color="C0")
            for k in range(min(traces, self.nsamples)):
                a.plot(self.time, data[k], lw=0.5, color="0.5", alpha=0.6)
            a.plot(self.time, np.median(data, axis=0), color="C0", lw=1.5, label="median")
            if highlight is not None:
                a.plot(self.time, data[highlight], color="C3", lw=1.2, label=f"sample {highlight}")
            a.set_ylabel(name)
            a.grid(True, alpha=0.3)
        axes[0].legend(loc="best", fontsize="small")
        axes[0].set_title(f"{self.sysname}: {self.nsamples} samples")
        axes[-1].set_xlabel("time")
        return fig, axes
