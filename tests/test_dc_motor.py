"""The DC-motor speed loop (examples/specs/dc_motor.toml, examples/dc_motor.py), end to end.

J*dw/dt = K*u - B*w - T_load(t) with J and K uncertain: b = K/J and the bound on |rho| are
expressions of the shared parameters, so the lumped bound on |rho/b| = (B*w + T_load)/K is
taken over the box as one function (J cancels): about 0.313, not sup|rho|/inf b = 0.47.
The spec goes through ``robustpi design``, ``robustpi export-c`` and ``rp.design``: the same
gains, |u| <= kp*M1 + M2 < 24 V stated and checked on every run, every plant in the band.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import numpy as np
import pytest

import robustpi as rp
import robustpi.design as rd
from robustpi.cli.main import main
from robustpi.design.tomlio import read_toml

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "examples" / "specs" / "dc_motor.toml"
U_MAX = 24.0


def _example():
    spec = importlib.util.spec_from_file_location("dc_motor_example", ROOT / "examples" /
                                                  "dc_motor.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_lumped_bound_comes_from_the_shared_parameters():
    spec = rd.DesignSpec.from_toml(SPEC)
    K_low, J_low, J_high, K_high = 0.045, 0.8e-3, 1.2e-3, 0.055
    assert (spec.plant.b_low, spec.plant.b_high) == pytest.approx((K_low / J_high,
                                                                   K_high / J_low))
    sup_rho = (1e-4 * 101 + 4e-3) / J_low
    assert spec.rbar == pytest.approx(sup_rho) == pytest.approx(17.625)
    # rho/b = -(B*w + T_load)/K: J cancels, the sup is at K_low
    assert spec.lumped_rbar == pytest.approx((1e-4 * 101 + 4e-3) / K_low, rel=1e-12)
    assert spec.lumped_rbar == pytest.approx(0.313, abs=5e-4)
    assert spec.rbar / spec.plant.b_low == pytest.approx(0.47)
    assert "parameters shared" in spec.bounds_method and "corners" in spec.bounds_method
    # the design is made for it: (16) and (14) at the lumped bound, not at 0.47
    d = rd.design(spec)
    assert rp.tuning.ultimate_bound(d.gains, lumped=spec.lumped_rbar) == pytest.approx(
        spec.ybar, rel=1e-9)
    assert rp.tuning.ultimate_bound(d.gains, spec.rbar, b_low=spec.plant.b_low) > spec.ybar
    assert d.check().ok and "sup|rho/b|" in d.check().title
    # the design prints the ratio the conditions use; the gains say which ratio they print
    k_eff = d.gains.kd / (spec.plant.b_low * d.gains.kp)
    assert f"k = kd/(b_low*kp) = {k_eff:.4g}" in repr(d) and "k=kd/kp=" in repr(d.gains)
    # the example builds the same spec from the physical constants
    assert rd.DesignSpec.from_dict(_example().SPEC).to_dict() == {
        **spec.to_dict(), "title": spec.title}


@pytest.mark.slow
def test_the_motor_spec_through_design_export_c_and_python(tmp_path, capsys):
    out = tmp_path / "design"
    assert main(["design", str(SPEC), "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "sup|rho/b| = 0.313333" in text and "overall: FAIL" not in text
    # the spec's [controller] u_max = 24 is stated and checked in the report
    assert re.search(r"actuator limit: \|u\| <= kp\*M1 \+ M2 <= u_max +[\d.]+ <= +24 .*PASS",
                     text), text
    from_cli = rd.load(out / "design.toml", strict=True)
    from_python = rd.design(SPEC)
    assert from_cli.gains == from_python.gains
    g = from_python.gains
    # the limit: the robust PI's output is bounded by kp*M1 + M2, below 24 V ...
    assert g.kp * g.M1 + g.M2 < U_MAX
    # ... and every simulated plant (nominal, 4 corners, 195 samples) stays inside the band
    saved = read_toml(out / "design.toml")["checks"]["verification"]
    assert saved["ok"] and saved["values"]["plants simulated"] == "1 nominal, 4 corner, 195 sample"
    assert saved["values"]["max |u| along the trajectories"] <= g.kp * g.M1 + g.M2 + 1e-9
    ver = from_python.verify(progress=False)
    assert ver.ok and len(ver.runs) == 200
    assert max(float(np.max(np.abs(r["u"]))) for r in ver.runs) <= g.kp * g.M1 + g.M2 + 1e-9
    report = (out / "dc_motor.md").read_text(encoding="utf-8")
    assert "dy/dt = b*u + rho(y, t)" in report and "b = K/J" in report

    c_out = tmp_path / "c"
    assert main(["export-c", str(SPEC), "--Ts", "0.01", "--out", str(c_out)]) == 0
    text = capsys.readouterr().out
    assert "b in [37.5, 68.75]" in text and "explicit controller at Ts = 0.01 s" in text
    source = (c_out / "robustpi_ctrl.c").read_text(encoding="utf-8")
    for name, value in (("kp", g.kp), ("M1", g.M1), ("M2", g.M2)):
        assert re.search(rf"\b{name}\b", source), name
        assert repr(value) in source or f"{value:.17g}" in source, (name, value)


def test_the_100_hz_controller_keeps_the_band_and_the_limit(tmp_path):
    figures = _example().main(tmp_path)
    assert figures["ok"] == 1.0
    assert figures["lumped"] == pytest.approx(0.313, abs=5e-4)
    assert figures["band_100hz"] <= 0.5 and figures["u_100hz"] <= U_MAX
    assert (tmp_path / "dc_motor_100hz.png").stat().st_size > 10_000
    assert (tmp_path / "dc_motor_ctrl.c").exists()
