"""The result of a simulation over N parameter samples: python-control's multi-trace response."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import control as ct
import numpy as np

__all__ = ["EnsembleResponse"]


class EnsembleResponse(ct.TimeResponseData):
    """Time responses of N samples of one system, as a multi-trace ``TimeResponseData``.

    Adds to python-control's multi-trace response what an ensemble needs: the
    samples, per-sample metrics and :meth:`response`.

    Parameters
    ----------
    time : ndarray, shape (ntimes,)
        Output times (empty when only metrics were kept).
    outputs, states : ndarray, shape (n, N, ntimes)
        Outputs and states.
    inputs : ndarray, shape (ninputs, N, ntimes) or (ninputs, ntimes)
        External inputs (the same for every sample).
    samples : dict of str to ndarray (N,)
        The sampled parameter values.
    params : dict
        Fixed parameter overrides common to every sample.
    output_labels, state_labels, input_labels : list of str
        Signal names.
    sysname : str
        Name of the simulated system.
    metrics : dict of str to ndarray (N,), optional
        Per-sample values computed by the ``metrics`` callable of the run.
    nsamples : int, optional
        N (needed only when no traces were kept).
    title : str, optional
        Plot title.

    Attributes
    ----------
    samples, metrics, nsamples : as above
    kept_traces : bool
        False when the run kept only metrics (``keep="metrics"``).

    Raises
    ------
    ValueError
        From ``control.TimeResponseData``, when the arrays do not match the
        time vector or each other (``"Output vector does not match time
        vector"``), or a list of labels has the wrong length.

    Notes
    -----
    The layout is python-control's for multi-trace responses: ``outputs`` has
    shape (noutputs, N, ntimes), ``states`` (nstates, N, ntimes), ``inputs``
    (ninputs, N, ntimes), ``ntraces = N``, and the trace labels name each
    sample's parameter values. ``control.time_response_plot``, ``.plot()``,
    ``.to_pandas()`` and ``control.combine_time_responses`` therefore work
    unchanged.

    Examples
    --------
    >>> import numpy as np, robustpi as rp
    >>> g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ARCTAN, 1, 1, 0.5))
    >>> plant = rp.plants.first_order(lambda y, t, p: p["a"] + 0 * y, params={"a": 1.0})
    >>> loop = rp.interconnect([plant, rp.controllers.robust_pi(g)], inplist=[],
    ...                        outlist=["plant.y", "ctrl.u"])
    >>> ens = rp.simulate(loop, np.linspace(0, 1, 11), initial_state=[0.2, 0.0],
    ...                   samples={"plant.a": [0.5, 1.0, 1.5]})
    >>> ens.outputs.shape, ens.ntraces
    ((2, 3, 11), 3)
    """

    def __init__(
        self,
        time: np.ndarray,
        outputs: np.ndarray | None,
        states: np.ndarray | None,
        inputs: np.ndarray | None,
        samples: dict[str, np.ndarray],
        params: dict[str, Any],
        output_labels: list[str],
        state_labels: list[str],
        input_labels: list[str],
        sysname: str = "",
        *,
        metrics: dict[str, np.ndarray] | None = None,
        nsamples: int = 0,
        title: str | None = None,
    ) -> None:
        n = nsamples or (outputs.shape[1] if outputs is not None else
                         len(next(iter(samples.values()))) if samples else 1)
        self.kept_traces = outputs is not None
        if outputs is None:
            time = np.zeros(0)
            outputs = np.zeros((len(output_labels), n, 0))
            states = np.zeros((len(state_labels), n, 0))
            inputs = None if not input_labels else np.zeros((len(input_labels), n, 0))
        elif inputs is not None and np.ndim(inputs) == 2:
            inputs = np.broadcast_to(np.asarray(inputs)[:, None, :],
                                     (len(input_labels), n, np.shape(inputs)[-1]))
        inputs = inputs if input_labels else None
        arrays = [time, outputs, states, inputs]
        # python-control's constructor copies every array (np.array): it checks and labels
        # empty slices of them here, and the response then keeps the arrays it was given
        # (an ensemble's traces are most of a run's memory; a copy would double its peak)
        light = all(a is None or (isinstance(a, np.ndarray) and a.dtype == float)
                    for a in arrays) and all(
                        a is None or a.shape[-1:] == time.shape for a in arrays[1:]) \
            and time.ndim == 1
        args = [a[..., :0] if light and a is not None else a for a in arrays]
        super().__init__(
            *args,
            issiso=False, output_labels=output_labels, state_labels=state_labels,
            input_labels=input_labels or None, title=title or f"Ensemble of {sysname}",
            multi_trace=True, trace_labels=_trace_labels(samples, n), squeeze=False,
            plot_inputs=bool(input_labels), sysname=sysname, params=dict(params),
        )
        if light:
            self.t, self.y, self.x, self.u = arrays
        self.samples = {k: np.asarray(v, dtype=float) for k, v in samples.items()}
        self.metrics = dict(metrics or {})
        self.nsamples = n

    # python-control's attribute name for the time vector is ``time`` (``t``)
    def __len__(self) -> int:
        return self.nsamples

    def __repr__(self) -> str:
        kept = "metrics only" if not self.kept_traces else f"{self.time.size} times"
        return (
            f"<EnsembleResponse {self.sysname}: {self.nsamples} samples, {kept}, "
            f"outputs {self.output_labels}, sampled {list(self.samples)}, "
            f"metrics {list(self.metrics)}>"
        )

    def sample_params(self, k: int) -> dict[str, Any]:
        """The parameters of sample ``k``: the fixed params and its sampled values.

        Parameters
        ----------
        k : int
            Sample index (negative counts from the end).

        Returns
        -------
        dict

        Raises
        ------
        IndexError
            If ``k`` is out of range.
        """
        self._check_index(k)
        return dict(self.params) | {key: float(v[k]) for key, v in self.samples.items()}

    def _check_index(self, k: int) -> None:
        if not isinstance(k, (int, np.integer)) or isinstance(k, bool):
            raise TypeError(f"sample index must be an integer, got {k!r}")
        if not -self.nsamples <= k < self.nsamples:
            raise IndexError(f"sample index {k} out of range for {self.nsamples} samples")

    def signal(self, name: str) -> np.ndarray:
        """The (N, ntimes) traces of an output or, failing that, a state, by name.

        The layout is that of ``outputs[i]``: one row per sample (trace), time
        along the last axis, as in every python-control multi-trace response.

        Parameters
        ----------
        name : str
            An output or state label.

        Returns
        -------
        ndarray, shape (N, ntimes)

        Raises
        ------
        ValueError
            If no output or state has that name, or no traces were kept.
        """
        self._require_traces()
        if name in self.output_labels:
            return self.y[self.output_labels.index(name)]
        if name in self.state_labels:
            return self.x[self.state_labels.index(name)]
        raise ValueError(
            f"signal {name!r} is neither an output {self.output_labels} "
            f"nor a state {self.state_labels}"
        )

    def _require_traces(self) -> None:
        if not self.kept_traces:
            raise ValueError("traces were not kept (keep='metrics'); simulate with keep='all'")

    def response(self, k: int) -> ct.TimeResponseData:
        """Sample ``k`` as a single-trace :class:`control.TimeResponseData`.

        Parameters
        ----------
        k : int
            Sample index.

        Returns
        -------
        control.TimeResponseData
            As ``control.input_output_response`` would return for that sample.

        Raises
        ------
        IndexError
            If ``k`` is out of range.
        ValueError
            If no traces were kept.
        """
        self._require_traces()
        self._check_index(k)
        return ct.TimeResponseData(
            self.time,
            self.y[:, k, :],
            self.x[:, k, :],
            None if self.u is None else self.u[:, k, :],
            params=self.sample_params(k),
            output_labels=self.output_labels,
            state_labels=self.state_labels,
            input_labels=self.input_labels if self.ninputs else None,
            sysname=self.sysname,
            title=f"Sample {k} of {self.sysname}",
            issiso=False,
            plot_inputs=self.ninputs > 0,
        )

    def plot_band(
        self,
        signals: Sequence[str] | str | None = None,
        *,
        band: str = "quantile",
        quantiles: tuple[float, float] = (0.05, 0.95),
        traces: int = 0,
        highlight: int | None = None,
        ax: Any = None,
    ) -> ct.ControlPlot:
        """Plot the median and a band over the samples for each signal.

        ``.plot()`` draws every trace (python-control's
        ``time_response_plot``); for large ensembles this summary is easier
        to read.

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
        control.ControlPlot
            ``.figure``, ``.axes`` (one row per signal) and ``.lines``.

        Raises
        ------
        ValueError
            For an unknown band, bad quantiles, a wrong number of axes or an
            unknown signal.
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
        lines = np.empty((len(names), 1), dtype=object)
        for i, (a, name) in enumerate(zip(axes, names, strict=True)):
            data = self.signal(name)
            if band == "envelope":
                lo, hi, label = data.min(axis=0), data.max(axis=0), "envelope (min-max)"
            else:
                lo, hi = np.quantile(data, [lo_q, hi_q], axis=0)
                label = f"{100 * lo_q:g}-{100 * hi_q:g} % band"
            a.fill_between(self.time, lo, hi, alpha=0.3, label=label, color="C0")
            drawn = []
            for k in range(min(traces, self.nsamples)):
                drawn += a.plot(self.time, data[k], lw=0.5, color="0.5", alpha=0.6)
            drawn += a.plot(self.time, np.median(data, axis=0), color="C0", lw=1.5,
                            label="median")
            if highlight is not None:
                drawn += a.plot(self.time, data[highlight], color="C3", lw=1.2,
                                label=f"sample {highlight}")
            a.set_ylabel(name)
            a.grid(True, alpha=0.3)
            lines[i, 0] = drawn
        legend = axes[0].legend(loc="best", fontsize="small")
        axes[0].set_title(f"{self.sysname}: {self.nsamples} samples")
        axes[-1].set_xlabel("time [s]")
        return ct.ControlPlot(lines, np.asarray(axes).reshape(-1, 1), fig, legend=legend)


def _trace_labels(samples: dict[str, Any], n: int) -> list[str]:
    """One label per sample naming its sampled values (at most three keys shown)."""
    if not samples:
        return [f"sample {k}" for k in range(n)]
    keys = list(samples)[:3]
    more = ", ..." if len(samples) > 3 else ""
    cols = [np.asarray(samples[key], dtype=float) for key in keys]
    return [
        ", ".join(f"{key}={col[k]:.4g}" for key, col in zip(keys, cols, strict=True)) + more
        for k in range(n)
    ]
