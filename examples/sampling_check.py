"""The exact sampled-data check against the approximate formula, in one figure.

Run:  python examples/sampling_check.py --out out
Writes out/sampling_check.png. Left: the spectral radius of the linearised sampled loop of the
chain of order 3 with lam = (200, 30) (kp = 1, L = 20, b = 1; form "cancel") against Ts, for the
explicit, implicit and estimating laws, without and with a one-sample computation delay; the
approximate formula Ts*k*b*(1 + b*lam_2*Ts/2) < 2 passes up to 54.9 ms, the exact explicit loop
is unstable above 40.4 ms. Right: the approximate formula's Ts_max over the exact one for 300
random chains of orders 2-8 (form "cancel"), against lam_(n-1)*Ts_max.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import robustpi as rp  # noqa: E402
from robustpi.tuning import max_sample_period, sampled_radius, sampling_check  # noqa: E402

LAWS = (("explicit", "explicit", False), ("implicit", "implicit", False),
        ("implicit + estimate", "implicit", True))


def counterexample_panel(ax) -> None:
    g = rp.RobustPIGains(1, 0.01, 20, 2, 1, rp.Gamma(rp.ARCTAN, 1, 0, 0.5))
    lams = [200.0, 30.0]
    ts = np.linspace(2e-3, 0.07, 200)
    for (label, method, est), color in zip(LAWS, ("C0", "C1", "C2"), strict=True):
        for delay, style in ((0.0, "-"), (1.0, "--")):
            r = [sampled_radius(g, T, method=method, estimate_disturbance=est, b_hat=1.0,
                                delay=delay, lams=lams) for T in ts]
            ax.plot(ts * 1e3, r, style, color=color,
                    label=f"{label}" + (", 1-sample delay" if delay else ""))
    rep = sampling_check(g, 0.05, lams=lams, method="explicit")
    ax.axvline(rep["Ts_max (explicit) [s]"] * 1e3, color="C0", lw=0.8)
    ax.axvline(rep["Ts_max (explicit, approximate formula) [s]"] * 1e3, color="k", lw=0.8,
               ls=":", label="approximate formula's Ts_max")
    ax.axhline(1.0, color="gray", lw=0.6)
    ax.set_ylim(0.95, 2.0)
    ax.set_xlabel("Ts [ms]   (a stable loop sits just below 1: its slow integral mode)")
    ax.set_ylabel("spectral radius, worst b")
    ax.set_title("chain of order 3, lam = (200, 30), kp = 1, L = 20")
    ax.legend(fontsize=7, loc="upper left")


def random_panel(ax, n_designs: int = 300, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    x, y, orders = [], [], []
    for _ in range(n_designs):
        n = int(rng.integers(2, 9))
        lams = np.real(np.poly(-rng.uniform(0.3, 3.0, n - 1)))[1:][::-1].copy()
        q = 10 ** rng.uniform(-2, np.log10(30.0))
        b = rng.uniform(0.5, 1.5)
        L = 2 * lams[-1] / (q * b)
        g = rp.RobustPIGains(kp=1.0, kd=0.01, L=L, M1=2.0, M2=1.0,
                             gamma=rp.Gamma(rp.ARCTAN, 1.0, 0.0, 0.5))
        rep = sampling_check(g, 1e-3, (b, b), lams=lams, method="explicit")
        exact = max_sample_period(g, (b, b), lams=lams)
        x.append(lams[-1] * exact)
        y.append(rep["Ts_max (explicit, approximate formula) [s]"] / exact)
        orders.append(n)
    sc = ax.scatter(x, y, c=orders, s=8, cmap="viridis")
    ax.figure.colorbar(sc, ax=ax, label="order n")
    ax.axhline(1.0, color="gray", lw=0.6)
    ax.set_xscale("log")
    ax.set_xlabel("lam_(n-1) * Ts_max (exact)")
    ax.set_ylabel("Ts_max: approximate formula / exact")
    ax.set_title(f"{n_designs} random chains, form \"cancel\", explicit law")


def run(out_dir: Path | str = "out", n_designs: int = 300) -> Path:
    """Make the figure (``n_designs`` random chains on the right); returns its path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), layout="constrained")
    counterexample_panel(axes[0])
    random_panel(axes[1], n_designs)
    path = out / "sampling_check.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out", type=Path)
    print(run(parser.parse_args().out))
