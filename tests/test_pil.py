"""Processor in the loop: the exported float C on an emulated Cortex-M4F (QEMU), in CI.

For the explicit, implicit and disturbance-estimating forms of Example 2 (pendulum, tracking
sin t; and the delay-tolerant form, the estimate compensated for one sample of computation
delay, run with that delay) and of the order-6 chain (examples/specs/chain6.toml; and the
implicit chain tracking 0.2 sin(0.5 t) with its six derivatives), the C is cross-compiled for a
Cortex-M4 with hard float, newlib-nano and -Os, run under ``qemu-system-arm -M mps2-an386`` in
closed loop with the plant simulated on the host, and its u compared at every step with the
Python discrete block at the same inputs and state: |du| within the float tolerance from the
condition of the step (robustpi.codegen.pil), every status 0. A user's own numpy rho_l, traced
into the C, runs there the same way. Each run has a time budget of 45 s
(QEMU is killed and the test fails past it). .ci/run installs the toolchain with apt; where apt
is unavailable the test skips and says so.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

import robustpi as rp
from robustpi.codegen.pil import PILUnavailable, processor_in_the_loop, toolchain
from robustpi.paper.example2 import GAINS

CASES = [("example2", "explicit", 0.001), ("example2", "implicit", 0.01),
         ("example2", "estimate", 0.01), ("chain6", "explicit", 0.001),
         ("chain6", "implicit", 0.005), ("chain6", "estimate", 0.005),
         ("chain6-tracking", "implicit", 0.005), ("example2", "delay", 0.01)]
"""(plant, form, Ts); form "delay": the delay-tolerant controller, implicit with the estimate,
compensated for a computation delay of one sample (D1')-(D2'), run with that delay."""


@pytest.fixture(scope="module")
def tools():
    try:
        return toolchain()
    except PILUnavailable as err:
        if shutil.which("apt-get") is None:
            pytest.skip(f"skipped: {err} (apt-get is unavailable on this machine)")
        pytest.fail(f"{err}; .ci/run installs them (apt-get install ...)")


@pytest.fixture(scope="module")
def chain6():
    from pathlib import Path

    from robustpi.design import DesignSpec, design

    spec = DesignSpec.from_toml(Path(__file__).parents[1] / "examples" / "specs" / "chain6.toml")
    return design(spec)


@pytest.mark.parametrize(("plant", "form", "Ts"), CASES)
def test_pil_agrees_with_python(tools, chain6, plant, form, Ts):
    method = "explicit" if form == "explicit" else "implicit"
    if plant == "example2":
        ctrl = rp.controllers.sliding_pi(GAINS, 1.0, rp.controllers.example_rho_l,
                                         form="example", reference=True)
        d = rp.digital.discretize(ctrl, Ts, method, b_hat=0.8, u_limits=20.0,
                                  estimate_disturbance=form in ("estimate", "delay"),
                                  delay=1 if form == "delay" else 0)
        assert d.discretization.compensated == (form == "delay")
        kw = {"plant": rp.plants.pendulum_dc_motor(), "initial_state": [0.5, 0.0],
              "reference": rp.reference.sinusoid(1.0, 1.0, order=2), "steps": 600}
    else:
        ctrl, ref = chain6.controller, None
        if plant == "chain6-tracking":  # r = 0.2 sin(0.5 t) and its six derivatives
            p = ctrl.params
            ctrl = rp.controllers.chain_pi(chain6.gains, ctrl.info.lams, (p["ctrl.rho0"],
                                           p["ctrl.rho1"]), reference=True)
            ref = rp.reference.sinusoid(0.2, 0.5, order=6)
        d = rp.digital.discretize(ctrl, Ts, method, b_hat=1.0,
                                  estimate_disturbance=form == "estimate")
        kw = {"plant": chain6.plant, "initial_state": chain6.initial_state[:6], "steps": 400,
              "substeps": 4, "reference": ref}
    res = processor_in_the_loop(d, name=f"{plant[:8]}_{form}".replace("-", "_"), timeout=45, **kw)
    print(res)
    assert np.all(res.status == 0)
    assert res.ok, (res.worst, int(np.argmax(res.du / res.tol)))
    assert np.all(np.isfinite(res.outputs)) and np.max(np.abs(res.outputs)) < 10
    text, data, bss = res.sizes["controller object"]
    assert 0 < text < 2500 and data == 0 and bss == 0  # no mutable globals
    assert 0 < res.stack <= 256
    assert 50 < res.instructions_per_step < 5000
    if form == "delay":  # the host applied u one sample late, and the loop tracks
        assert res.delay == 1.0 and "delay 1 sample(s)" in str(res)
        sigma = (res.outputs[:, 0] - np.sin(res.t)) + (res.outputs[:, 1] - np.cos(res.t))
        assert np.max(np.abs(sigma[res.t >= 3])) < 0.02


def test_pil_refuses_bad_arguments(tools):
    ctrl = rp.controllers.sliding_pi(GAINS, 1.0, rp.controllers.example_rho_l, form="example",
                                     reference=True)
    d = rp.digital.discretize(ctrl, 0.01, "implicit", b_hat=0.8)
    plant = rp.plants.pendulum_dc_motor()
    with pytest.raises(ValueError, match=r"\['r', 'dr', 'ddr'\] are neither"):
        processor_in_the_loop(d, plant, [0.5, 0.0])
    with pytest.raises(ValueError, match="'steps'"):
        processor_in_the_loop(d, plant, [0.5, 0.0], steps=0)
    with pytest.raises(ValueError, match="'initial_state'"):
        processor_in_the_loop(d, plant, [0.5])
    with pytest.raises(ValueError, match="'discrete_ctrl'"):
        processor_in_the_loop(ctrl, plant, [0.5, 0.0])


def test_cli_export_c_pil(tools, tmp_path, capsys):
    """robustpi export-c chain6.toml --Ts 0.001 --pil: exit 0, PASS printed."""
    from pathlib import Path

    from robustpi.cli.main import main

    spec = Path(__file__).parents[1] / "examples" / "specs" / "chain6.toml"
    args = ["export-c", str(spec), "--Ts", "0.001", "--out", str(tmp_path), "--name", "c6",
            "--pil", "--pil-steps", "200"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "PIL c6_pil: explicit at Ts = 0.001 s, 200 steps" in out and ": PASS" in out
    assert "instructions per step" in out and "controller object: text" in out
    assert main([*args[:-1], "0", "--force"]) == 2  # --pil-steps 0 is a usage error


def test_cli_export_c_pil_tracking_with_delay(tools, tmp_path, capsys):
    """robustpi export-c pendulum.toml --Ts 0.01 --delay 1 --pil: a tracking spec (the reference
    goes to the emulated controller too), the delay-compensated implicit block with the
    estimate exported and run one sample late: exit 0, PASS."""
    from pathlib import Path

    from robustpi.cli.main import main

    spec = Path(__file__).parents[1] / "examples" / "specs" / "pendulum.toml"
    assert main(["export-c", str(spec), "--Ts", "0.01", "--delay", "1", "--out", str(tmp_path),
                 "--name", "pend", "--pil", "--pil-steps", "200"]) == 0
    out = capsys.readouterr().out
    assert "delay 1 sample(s) compensated" in out
    assert "PIL pend_pil: implicit at Ts = 0.01 s, delay 1 sample(s), 200 steps" in out
    assert ": PASS" in out
    assert "#define PEND_DELAY 1.0" in (tmp_path / "pend.h").read_text()


def test_pil_user_rho_on_the_m4(tools):
    """A user's own rho_l (numpy, a param of its own) is traced into the float C and runs on the
    emulated Cortex-M4F within the float tolerance, tracking Example 2's reference."""
    def rho(e1, e2, p):
        return 1.0 + 0.5 * np.sqrt(e1 * e1 + p["w"] * e2 * e2) + np.tanh(np.abs(e2)) ** 2

    ctrl = rp.controllers.sliding_pi(GAINS, 1.0, rho, form="example", reference=True,
                                     params={"w": 2.0})
    d = rp.digital.discretize(ctrl, 0.01, "implicit", b_hat=0.8, u_limits=20.0)
    res = processor_in_the_loop(d, rp.plants.pendulum_dc_motor(), [0.5, 0.0], steps=400,
                                reference=rp.reference.sinusoid(1.0, 1.0, order=2),
                                name="user_rho", timeout=45)
    print(res)
    assert np.all(res.status == 0) and res.ok, (res.worst, int(np.argmax(res.du / res.tol)))
    assert 50 < res.instructions_per_step < 5000
