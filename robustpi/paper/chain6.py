"""A sixth-order chain with mismatched terms at two levels (the paper's promised generalisation).

The paper ends: "a generalisation for systems of higher order can be
obtained". This module builds one for n = 6 (a two-link flexible chain is of
this order) and checks it over its whole uncertainty set:

* plant (:func:`robustpi.plants.chain`, n = 6)::

      x_i' = x_(i+1) + f_i(x) + d_i(t)  (i < 6),   x_6' = b u + f_6(x) + d_6(t)
      f_2 = k2*(0.6 sin x1 + 0.8 sin x3),  f_4 = k4*sin(x2 + x5)   (mismatched, two levels)
      d_3 = 0.002 sin(0.4 t)                                          (mismatched)
      f_6 = 0.05 sin x1,  d_6 = a6*(0.6 + 0.4 cos 0.3 t)              (matched)
      b in [0.8, 1.2],  |k2|, |k4| <= 1e-3,  a6 in [0, 0.3]

  so abs(f_2) <= kappa_2*norm(x), abs(f_4) <= kappa_4*norm(x) with kappa_2 = kappa_4 = 1e-3;
* lam from :func:`robustpi.tuning.design_lambdas` with the per-level
  kappa (largest (35') margin; n = 6 certifies ||kappa|| up to 1.9e-3 only);
* rho_l, r_bar/b_low = 0.5 from :func:`robustpi.tuning.chain_rho` (b_low, b_high
  and the residual (1 - b) K_lam x of the cancellation), gains from
  :func:`robustpi.tuning.design_first_order` with b_low = 0.8
  (:func:`robustpi.tuning.design_chain`);
* :func:`robustpi.verification.verify` over the box (b, k2, k4, a6): its 16
  corners and random samples, for |sigma| <= the guaranteed bound and
  ||q|| <= the Lyapunov bound of :func:`robustpi.tuning.reduced_ultimate_bound`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import control as ct
import numpy as np

from .. import controllers, plants, tuning
from .._params import floats
from ..records import ExampleResult, PaperComparison
from ..simulation import simulate
from ..uncertainty import UncertainReal
from ..verification import verify
from ._output import output_dir, save_figure, sigma_bands

__all__ = [
    "N",
    "KAPPA",
    "D_BAR",
    "B",
    "PARAMS",
    "RBAR",
    "SIGMA_TARGET",
    "X0",
    "T_END",
    "SETTLE",
    "design",
    "plant",
    "system",
    "run",
]

_RUN_SECONDS = 6
"""Usual CPU seconds of :func:`run`; ``robustpi reproduce -j N`` starts the longest first."""

N = 6
"""Order of the chain."""

KAPPA = {2: 1e-3, 4: 1e-3, 6: 0.05}
"""Growth bounds kappa_i of the f_i by level (2 and 4 mismatched, 6 matched)."""

D_BAR = {3: 0.002, 6: 0.3}
"""Bounds d_bar_i of the d_i by level (3 mismatched, 6 matched)."""

B = UncertainReal(1.0, range=(0.8, 1.2))
"""Input gain b."""

PARAMS = {
    "k2": UncertainReal(1e-3, range=(-1e-3, 1e-3)),
    "k4": UncertainReal(1e-3, range=(-1e-3, 1e-3)),
    "a6": UncertainReal(0.3, range=(0.0, 0.3)),
}
"""Uncertain params of the f_i, d_i (|k2| <= kappa_2, |k4| <= kappa_4, 0 <= a6 <= d_bar_6)."""

RBAR = 0.4
"""The r_bar on the time-scaled perturbation |numerator|/rho_l of (31); with b_low = 0.8
the lumped r_bar/b_low = 0.5 of (14) (the paper's 1/k)."""

SIGMA_TARGET = 0.002
"""The (16) bound on sigma the gains are designed for."""

X0 = (0.5, -0.3, 0.2, 0.1, -0.1, 0.0)
"""Initial state; ||q(0)|| = 0.63."""

T_END = 80.0
"""Horizon [s]: the slowest poles of the designed A_lam are near -0.2."""

SETTLE = 60.0
"""Start of the window in which the ultimate bounds are checked [s]."""


def _f2(x: np.ndarray, p: dict[str, Any]) -> Any:
    return p["k2"] * (0.6 * np.sin(x[0]) + 0.8 * np.sin(x[2]))


def _f4(x: np.ndarray, p: dict[str, Any]) -> Any:
    # |sin(x2 + x5)| <= |x2| + |x5| <= sqrt(2)*||x||: scaled by 1/sqrt(2)
    return p["k4"] * np.sin(x[1] + x[4]) / np.sqrt(2.0)


def _f6(x: np.ndarray, p: dict[str, Any]) -> Any:
    return 0.05 * np.sin(x[0])


def _d3(t: float, p: dict[str, Any]) -> Any:
    return 0.002 * np.sin(0.4 * t)


def _d6(t: float, p: dict[str, Any]) -> Any:
    return p["a6"] * (0.6 + 0.4 * np.cos(0.3 * t))


def design() -> tuning.ChainDesign:
    """lam ((35'), per-level kappa), rho_l ((31) with b), gains ((14), b_low) and the bounds."""
    return tuning.design_chain(
        N, KAPPA, D_BAR, b=B, rbar=RBAR, sigma_bar=SIGMA_TARGET,
    )


def plant() -> ct.NonlinearIOSystem:
    """The uncertain chain of order 6 (module docstring)."""
    return plants.chain(N, f={2: _f2, 4: _f4, 6: _f6}, d={3: _d3, 6: _d6}, b=B, params=PARAMS)


def _monitor(des: tuning.ChainDesign) -> ct.NonlinearIOSystem:
    """Static block: sigma = x6 + lam.q, ||q|| and band = max(|sigma|/sigma_g, ||q||/q_bar).

    ``band <= 1`` is both claims at once (sigma within the guaranteed bound,
    q within the Lyapunov bound), so one :func:`robustpi.verification.verify`
    run checks both. Broadcasts over samples.
    """
    names = [f"x{i}" for i in range(1, N + 1)]
    lams, s_g, q_bar = des.lams, des.sigma_guaranteed, des.q_bar

    def outfcn(t, x, u, params):
        u = floats(u)  # a traced u as it is (the fused right-hand side)
        sigma = u[N - 1] + np.tensordot(lams, u[: N - 1], axes=1)
        qnorm = np.sqrt(np.sum(u[: N - 1] ** 2, axis=0))
        return np.stack([sigma, qnorm, np.maximum(np.abs(sigma) / s_g, qnorm / q_bar)])

    return ct.NonlinearIOSystem(None, outfcn, inputs=names,
                                outputs=["sigma", "qnorm", "band"], name="monitor")


def system(des: tuning.ChainDesign) -> ct.InterconnectedSystem:
    """Plant, :func:`robustpi.controllers.chain_pi` (cancelling K_lam x) and a monitor.

    Outputs ``x1``..``x6``, ``u``, ``sigma``, ``qnorm`` and ``band``
    (:func:`_monitor`); ``uncertainty`` is the plant's box.
    """
    pl = plant()
    ctrl = controllers.chain_pi(des.gains, des.lams, des.rho)
    names = [f"x{i}" for i in range(1, N + 1)]
    sys = ct.interconnect(
        [pl, ctrl, _monitor(des)],
        inplist=[],
        outlist=[f"plant.{n}" for n in names]
        + ["ctrl.u", "monitor.sigma", "monitor.qnorm", "monitor.band"],
        outputs=names + ["u", "sigma", "qnorm", "band"],
        name="chain6",
    )
    sys.uncertainty = pl.uncertainty
    return sys


def figure(resp: Any, des: tuning.ChainDesign, labels: list[str]):
    """x1..x6 (nominal), sigma with its bands, ||q|| against its bound, and u, every case.

    Returns
    -------
    (matplotlib.figure.Figure, ndarray of Axes)
    """
    import matplotlib.pyplot as plt

    t = resp.time
    out = resp.outputs  # (nout, ncases, nt)
    idx = {name: i for i, name in enumerate(resp.output_labels)}
    fig, ax = plt.subplots(4, 1, figsize=(8.5, 11.0), sharex=True, constrained_layout=True)
    for i in range(N):
        ax[0].plot(t, out[i, 0], lw=1.3, label=f"$x_{i + 1}$")
    ax[0].set_ylabel("state $x$ (nominal)")
    ax[0].legend(loc="upper right", ncol=6, fontsize=8.5)
    lam_txt = ", ".join(f"{v:.3g}" for v in des.lams)
    g = des.gains
    ax[0].set_title(
        f"Chain of order 6, $f$ at levels 2 and 4, $b\\in[0.8, 1.2]$; $\\lambda$ = ({lam_txt}) "
        "from design_lambdas\n"
        f"$k_p$={g.kp:.3g}, $k_d$={g.kd:.3g}, $L$={g.L:.4g}, $M_1$={g.M1:.3g}, "
        f"$M_2$={g.M2:.3g}, $\\bar r/b_{{low}}$={des.rho.lumped:g}, "
        f"$\\rho_l$ = {des.rho.rho0:.3g} + {des.rho.rho1:.3g}$\\|x\\|$; nominal, 16 corners",
        fontsize=9.5,
    )
    sb, sg = des.sigma_bar, des.sigma_guaranteed
    sigma_bands(ax[1], sb, sg, "guaranteed")
    for k in range(out.shape[1]):
        ax[1].plot(t, out[idx["sigma"], k], color="k" if k == 0 else "C0",
                   lw=1.4 if k == 0 else 0.6, alpha=1.0 if k == 0 else 0.5)
    ax[1].set_ylim(-1.5 * sg, 1.5 * sg)
    ax[1].set_ylabel(r"$\sigma = x_6 + \lambda\cdot q$ (zoom)")
    ax[1].legend(loc="upper right", ncol=2, fontsize=8.5,
                 title=rf"$\sigma(0)$ = {out[idx['sigma'], 0, 0]:.2f}, off scale",
                 title_fontsize=8.5)
    for k in range(out.shape[1]):
        ax[2].semilogy(t, out[idx["qnorm"], k], color="k" if k == 0 else "C0",
                       lw=1.4 if k == 0 else 0.6, alpha=1.0 if k == 0 else 0.5,
                       label=labels[0] if k == 0 else (labels[1] if k == 1 else None))
    ax[2].axhline(des.q_bar, color="C3", ls="--", lw=1.2,
                  label=f"ultimate bound {des.q_bar:.3g} (Lyapunov, Q = I)")
    ax[2].axvspan(SETTLE, t[-1], color="gray", alpha=0.1, label="window checked")
    ax[2].set_ylabel(r"$\|q\|$, $q = (x_1..x_5)$")
    ax[2].legend(loc="center right", fontsize=8.5)
    for k in range(out.shape[1]):
        ax[3].plot(t, out[idx["u"], k], color="k" if k == 0 else "C3",
                   lw=1.4 if k == 0 else 0.6, alpha=1.0 if k == 0 else 0.5)
    ax[3].set_ylabel("control $u$")
    ax[3].set_xlabel("time [s]")
    for a in ax:
        a.grid(True, alpha=0.3, which="both")
    return fig, ax


def run(out_dir: Path | str = "out", nsamples: int = 24) -> ExampleResult:
    """Design, verify over the uncertainty set, plot and check the sixth-order chain."""
    out = output_dir(out_dir)
    des = design()
    sys = system(des)
    unc = sys.uncertainty
    timepts = np.linspace(0.0, T_END, 1601)
    x0 = list(X0) + [0.0]
    solver = {"method": "BDF", "rtol": 1e-7, "atol": 1e-10}
    ver = verify(
        sys, unc, bound=1.0, signal="band", after=SETTLE, nsamples=nsamples,
        timepts=timepts, initial_state=x0, progress=False, **solver,
    )
    corners = unc.vertices()
    nominal = unc.nominal()
    cases = {k: np.concatenate([[nominal[k]], corners[k]]) for k in unc.names}
    resp = simulate(sys, timepts, samples=cases, initial_state=x0, **solver)
    fig, _ = figure(resp, des, ["nominal", "corners of (b, k2, k4, a6)"])
    path = out / "chain6.png"
    save_figure(fig, path, dpi=120)

    late = timepts >= SETTLE
    idx = {name: i for i, name in enumerate(resp.output_labels)}
    sig_late = float(np.max(np.abs(resp.outputs[idx["sigma"]][:, late])))
    q_late = float(np.max(resp.outputs[idx["qnorm"]][:, late]))
    # the largest kappa (35') certifies for n = 6 at Q = I: that of the lams of largest margin,
    # which are the designed ones (design_lambdas' objective does not depend on the per-level
    # kappa, which it only checks at the end), so the search is not run a second time
    sup = tuning.lyapunov_check(des.lams, np.zeros(N - 1))
    kappa_sup = float(sup["kappa_max (35')"])
    kappa_mis = np.array([KAPPA.get(i, 0.0) for i in range(1, N)])
    comparisons = [
        PaperComparison("(35') margin for the designed lam, ||kappa|| of levels 2 and 4",
                        "no example of order > 4 in the paper", des.lyapunov["margin"],
                        des.lyapunov.ok and des.lyapunov["margin"] > 0, "> 0"),
        PaperComparison("(14) with r_bar of (31) and b_low = 0.8", "-", des.conditions.ok,
                        des.conditions.ok, "both inequalities pass"),
        PaperComparison(f"verify: |sigma| <= guaranteed bound and ||q|| <= q_bar, "
                        f"t >= {SETTLE:g} s", "ultimately bounded (Props. 3 and 4 generalised)",
                        ver.values["inside"], ver.ok, "every sample (corners and random)"),
        PaperComparison(f"nominal + corners: max |sigma| for t >= {SETTLE:g} s",
                        "|sigma| <= sigma_bar, root of (16)", sig_late,
                        sig_late <= des.sigma_bar, f"<= sigma_bar = {des.sigma_bar:.4g}"),
    ]
    text = "\n".join([
        "Chain of order 6 with mismatched f at levels 2 and 4 (generalisation of Sec. 3.2)",
        "The paper has no example of this order; the data are the toolbox's own.",
        "",
        str(des.lyapunov),
        "",
        str(des.conditions),
        "",
        f"rho_l(x) = {des.rho.rho0:.6g} + {des.rho.rho1:.6g}*||x||, r_bar = {des.rho.rbar:g}, "
        f"b_low = {des.rho.b_low:g}, r_bar/b_low = {des.rho.lumped:g}",
        f"sigma_bar (16) = {des.sigma_bar:.6g}; guaranteed sigma bound = "
        f"{des.sigma_guaranteed:.6g}",
        f"q bound = {des.q_bar:.6g}; x bound = {des.x_bar:.6g}",
        f"||kappa|| of the mismatched levels = {np.linalg.norm(kappa_mis):.4g}; largest "
        f"certified for n = 6 (Q = I): {kappa_sup:.4g}",
        "",
        "band = max(|sigma|/sigma_guaranteed, ||q||/q_bar) <= 1:",
        str(ver),
        "",
        f"nominal + 16 corners, t >= {SETTLE:g} s: max|sigma| = {sig_late:.4g}, "
        f"max||q|| = {q_late:.4g}",
    ])
    return ExampleResult(
        "Chain of order 6: mismatched f at two levels, verified over the uncertainty set",
        [path],
        text,
        comparisons,
        {
            "lams": des.lams,
            "q_bar": des.q_bar,
            "sigma_bar": des.sigma_bar,
            "sigma_guaranteed": des.sigma_guaranteed,
            "sigma_late": sig_late,
            "q_late": q_late,
            "verify_band_worst": float(ver.peak.max()),
            "verify_samples": int(ver.peak.size),
            "verify_ok": bool(ver.ok),
            "kappa_sup": kappa_sup,
        },
    )
