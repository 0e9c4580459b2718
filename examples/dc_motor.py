"""A DC-motor speed loop, a plant that is not in the paper: from physical parameters to C.

    J*dw/dt = K*u - B*w - T_load(t),    |e| = |w - 100| <= 0.5 rad/s,   |u| <= 24 V

with J in [0.8e-3, 1.2e-3] kg m^2 and K = 0.05 N m/V +- 10 %. As the first-order plant
(1) with an input gain, y = w and dy/dt = b*u + rho with b = K/J and
rho = -(B*w + T_load)/J. The two share J and K, so the design bounds the lumped term
rho/b = -(B*w + T_load)/K, in which J cancels, over the box of (J, K): 0.313, against
sup|rho|/inf b = 17.625/37.5 = 0.47 when b and rho are bounded separately.

The steps: the spec from the physical constants (the same as
examples/specs/dc_motor.toml), the design (robustpi.design), its verification over the
nominal plant, the 4 corners and 195 random plants, the limit |u| <= kp*M1 + M2 < 24 V,
the 100 Hz controller (robustpi.digital.discretize) simulated against the nominal and
corner plants, and its C code (robustpi.codegen.export_c).

    python examples/dc_motor.py --out out        # default: a temporary folder
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import robustpi as rp  # noqa: E402
import robustpi.design as rd  # noqa: E402
from robustpi import codegen, digital  # noqa: E402

# --- the motor: physical parameters -------------------------------------------------------
J = (0.8e-3, 1.2e-3)  # inertia [kg m^2], with the load
K = 0.05  # torque constant [N m/V], +- 10 %
B = 1e-4  # viscous friction [N m s/rad]
T_MAX = 4e-3  # largest load torque [N m]; T_load(t) = T_MAX*(0.5 + 0.5*sin(2t))
W_REF = 100.0  # speed set-point [rad/s]
BAND = 0.5  # |e| <= BAND [rad/s]
U_MAX = 24.0  # armature voltage limit [V]
TS = 0.01  # the controller's sample period [s]: 100 Hz
SETTLE = 1.0  # the band must hold after this time [s]

SPEC = {
    "title": "DC-motor speed loop at 100 rad/s",
    "plant": {
        "kind": "first_order",
        "rho": "-(B*y + T_max*(0.5 + 0.5*sin(2*t)))/J",
        "b": "K/J",
        "y0": 90.0,
        "params": {"J": list(J), "K": {"nominal": K, "percent": 10}, "B": B, "T_max": T_MAX},
    },
    "reference": {"kind": "expression", "r": "100 + 0*t", "dr": "0*t"},
    # |rho| <= (B*w + T_max)/J while w <= 101 rad/s (the verification checks it); the
    # design bounds rho/b over the box with J and K shared
    "requirements": {"rbar": "(B*101 + T_max)/J", "ybar": 0.2},
    "controller": {"u_max": U_MAX},  # the report checks kp*M1 + M2 against it
    "verify": {"t_final": 3.0, "after": SETTLE, "n_points": 601, "samples": 195},
}


def design() -> rd.Design:
    """The design of :data:`SPEC`: the gains for the lumped bound sup|rho/b| over the box."""
    return rd.design(SPEC)


def sampled_loop(d: rd.Design, Ts: float = TS):
    """The motor with the explicit controller at ``Ts`` (u held between samples)."""
    dctrl = digital.discretize(d.controller, Ts, "explicit")
    ref = d._built().reference
    loop = rp.interconnect([ref, d.plant, dctrl], inplist=[],
                           outlist=["plant.y", "ref.r", "ctrl.u"], outputs=["y", "r", "u"])
    return loop, dctrl


def run_sampled(d: rd.Design, Ts: float = TS, t_final: float = 3.0):
    """Nominal and corner plants under the 100 Hz controller: an ensemble response."""
    loop, _ = sampled_loop(d, Ts)
    box = rp.uncertainty.uncertain_parameters(loop)
    corners = box.vertices()
    samples = {k: np.concatenate([[box.nominal()[k]], v]) for k, v in corners.items()}
    t = np.round(np.arange(0.0, t_final + 1e-9, 1e-3), 12)
    x0 = [SPEC["plant"]["y0"] if s.startswith("plant_") else 0.0 for s in loop.state_labels]
    return rp.simulate(loop, t, 0.0, x0, samples=samples, method="BDF", rtol=1e-8, atol=1e-10)


def main(out_dir: str | Path | None = None) -> dict[str, float]:
    """Design, verify, discretise, simulate at 100 Hz and export C; return the figures."""
    out = Path(out_dir) if out_dir is not None else Path(tempfile.mkdtemp(prefix="dc_motor_"))
    out.mkdir(parents=True, exist_ok=True)
    spec = rd.DesignSpec.from_dict(SPEC)
    print(f"b = K/J in [{spec.plant.b_low:.4g}, {spec.plant.b_high:.4g}], "
          f"sup|rho| = r_bar = {spec.rbar:.5g}")
    print(f"lumped bound on |rho/b| over the box: {spec.lumped_rbar:.4f} "
          f"(r_bar/b_low would be {spec.rbar / spec.plant.b_low:.4f})")
    d = design()
    g = d.gains
    print(g)
    print(d.check())
    ver = d.verify(progress=False)
    print(ver)
    u_bound = g.kp * g.M1 + g.M2  # |u| <= kp*M1 + M2 for the robust PI (13)
    u_seen = max(float(np.max(np.abs(r["u"]))) for r in ver.runs)
    print(f"|u| <= kp*M1 + M2 = {u_bound:.4g} V < {U_MAX:g} V; largest |u| simulated "
          f"{u_seen:.4g} V")

    # the box's sup|rho/b| as the lumped bound (tighter than r_bar/b_low: rho and b share J)
    check = rp.tuning.sampling_check(g, TS, (spec.plant.b_low, spec.plant.b_high),
                                     lumped=spec.lumped_rbar)
    print(check)
    resp = run_sampled(d)
    e = resp.signal("y") - resp.signal("r")
    late = resp.time >= SETTLE
    band_100hz = float(np.max(np.abs(e[:, late])))
    u_100hz = float(np.max(np.abs(resp.signal("u"))))
    print(f"100 Hz, nominal + 4 corners: max |e| for t >= {SETTLE:g} s = {band_100hz:.4g} "
          f"rad/s (band {BAND:g}), max |u| = {u_100hz:.4g} V")
    _, dctrl = sampled_loop(d)
    header, source = codegen.export_c(dctrl, out, name="dc_motor_ctrl")
    print(f"C: {header}\n   {source}")

    fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True, constrained_layout=True)
    for run in ver.runs[:5]:
        axes[0].plot(run["t"], run["s"], color="0.6", lw=0.8)
        axes[1].plot(run["t"], run["u"], color="0.6", lw=0.8)
    for k in range(e.shape[0]):
        axes[0].plot(resp.time, e[k], color="C0", lw=0.8, drawstyle="steps-post",
                     label="100 Hz controller" if k == 0 else None)
        axes[1].plot(resp.time, resp.signal("u")[k], color="C0", lw=0.8,
                     drawstyle="steps-post")
    axes[0].plot([], [], color="0.6", lw=0.8, label="continuous controller")
    for sign in (1, -1):
        axes[0].axhline(sign * BAND, color="k", ls=":", lw=0.8)
    axes[0].set_ylim(-2 * BAND, 2 * BAND)
    axes[0].set_ylabel("e = w - 100 [rad/s]")
    axes[0].legend(fontsize=8, loc="lower right")
    axes[0].set_title(f"DC motor, J and K uncertain (nominal + corners): band |e| <= {BAND:g} "
                      f"rad/s after {SETTLE:g} s", fontsize=10)
    axes[1].axhline(u_bound, color="C3", ls="--", lw=0.8, label="kp*M1 + M2")
    axes[1].set_ylabel("u [V]")
    axes[1].set_xlabel("time [s]")
    axes[1].legend(fontsize=8, loc="upper right")
    fig.savefig(out / "dc_motor_100hz.png", dpi=110)
    plt.close(fig)
    print(f"figure: {out / 'dc_motor_100hz.png'}")
    return {"lumped": spec.lumped_rbar, "u_bound": u_bound, "u_seen": u_seen,
            "band_100hz": band_100hz, "u_100hz": u_100hz, "ok": float(d.check().ok and ver.ok)}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="folder for the figure and the C files")
    main(ap.parse_args().out)
