"""One meaning of rbar: the bound on |rho| itself, everywhere a user passes it, b_low apart.

The same physical bounds (|rho| <= r_bar, b in [b_low, b_high]) go through every public
function that takes them: the conditions, the bounds (16), the z and guaranteed bounds, the
second-order report, the design function, the spec workflow and the chain's rho_l. They
all use the lumped bound r_bar/b_low on |rho/b| and k = kd/(b_low*kp), so they give one
verdict, on both sides of the r_bar where (14) stops holding.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp
import robustpi.design as rd
from robustpi import tuning as tn


def _verdicts(g: rp.RobustPIGains, rbar: float, b_low: float, b_high: float) -> dict[str, bool]:
    """(14) holds or not, asked of every public function that takes the physical bounds."""
    b = rp.UncertainReal((b_low + b_high) / 2, range=(b_low, b_high))
    out = {
        "check_conditions": tn.check_conditions(g, rbar, b_low=b_low).ok,
        "check_conditions(b=UncertainReal)": tn.check_conditions(g, rbar, b_low=b).ok,
        "check_conditions(lumped=)": tn.check_conditions(g, b_low=b_low,
                                                         lumped=rbar / b_low).ok,
        "sliding_bounds": tn.sliding_bounds(g, rbar, b_low=b_low).ok,
    }
    spec = rd.DesignSpec(plant={"kind": "first_order", "rho": f"{rbar}*sin(t)",
                                "b": [b_low, b_high]},
                         requirements={"rbar": rbar, "ybar": 0.01},
                         gains={k: getattr(g, k) for k in ("kp", "kd", "L", "M1", "M2")})
    out["spec (fixed gains)"] = rd.Design(spec, g).check().ok
    return out


@settings(max_examples=20, deadline=None)
@given(rbar=st.floats(0.1, 5.0), b_low=st.floats(0.2, 3.0), spread=st.floats(1.0, 2.0),
       ybar=st.floats(1e-3, 0.05))
def test_the_same_physical_bounds_give_one_verdict_everywhere(rbar, b_low, spread, ybar):
    b_high = b_low * spread
    g = tn.design_first_order(rbar, ybar, b_low=b_low)
    assert g == tn.design_first_order(rbar, ybar, b=rp.UncertainReal(
        b_low * (1 + spread) / 2, range=(b_low, b_high)))
    # the design's bound (16) is met, read through every function with the same arguments
    assert tn.ultimate_bound(g, rbar, b_low=b_low) == pytest.approx(ybar, rel=1e-9)
    assert float(tn.g_function(g, rbar, b_low=b_low)(ybar)) == pytest.approx(0.0, abs=1e-9)
    assert tn.z_bound(g, rbar, b_low=b_low) > 0
    assert tn.guaranteed_bound(g, rbar, b_low=b_low) >= ybar
    # one verdict: all pass at r_bar, all fail where the lumped bound is 30 % larger
    assert set(_verdicts(g, rbar, b_low, b_high).values()) == {True}
    assert set(_verdicts(g, 1.3 * rbar, b_low, b_high).values()) == {False}
    # the same |rho| bound with a smaller b_low is a larger lumped bound: fails too
    assert set(_verdicts(g, rbar, b_low / 1.3, b_high).values()) == {False}


def test_the_spec_and_the_design_function_agree_on_the_lumped_bound():
    spec = rd.DesignSpec(plant={"kind": "first_order", "rho": "0.3*sin(3*t) + 0.2*y",
                                "b": [0.8, 1.2]},
                         requirements={"rbar": 0.5, "ybar": 0.005})
    assert (spec.rbar, spec.lumped_rbar) == (0.5, 0.5 / 0.8)
    assert rd.design(spec).gains == tn.design_first_order(0.5, 0.005, b_low=0.8)
    rep = rd.design(spec).check()
    assert rep["r_bar"] == 0.5 and rep["b_low"] == 0.8 and rep["r_bar/b_low"] == 0.625
    assert "r_bar/b_low" in rep.checks[0].name


def test_the_chain_takes_rbar_with_b_low_apart():
    b = rp.UncertainReal(1.0, range=(0.8, 1.2))
    des = tn.design_chain(3, {1: 0.02}, {1: 0.01, 3: 0.3}, b=b, sigma_bar=0.002)
    rho = des.rho
    assert rho.rbar == pytest.approx(0.4) and rho.lumped == pytest.approx(0.5)  # the default
    assert des.conditions.ok == tn.check_conditions(des.gains, rho.rbar, b_low=b).ok
    assert des.gains == tn.design_first_order(rho.rbar, 0.002, b_low=0.8)
    assert des.sigma_bar == tn.ultimate_bound(des.gains, rho.rbar, b_low=0.8)
    # rho_l = (D + K1 ||x||)/r_bar: halving r_bar doubles rho_l
    half = tn.chain_rho(des.lams, {1: 0.02}, {1: 0.01, 3: 0.3}, b=b, rbar=0.2)
    assert half.rho0 == pytest.approx(2 * rho.rho0) and half.lumped == pytest.approx(0.25)


def test_a_lumped_bound_above_rbar_over_b_low_is_refused():
    g = tn.design_first_order(1.0, 0.01)
    with pytest.raises(ValueError, match=r"parameter 'lumped' = 2 exceeds r_bar/b_low = 1\.25"):
        tn.check_conditions(g, 1.0, b_low=0.8, lumped=2.0)
    with pytest.raises(ValueError, match="give 'rbar'"):
        tn.ultimate_bound(g)
    # a tighter bound on |rho/b| (shared parameters) is accepted and named
    rep = tn.check_conditions(g, 1.0, b_low=0.8, lumped=0.9)
    assert rep["sup|rho/b|"] == 0.9 and "sup|rho/b|" in rep.title
    assert np.isclose(tn.ultimate_bound(g, lumped=1.0), 0.01)


def test_a_chain_design_saved_in_format_1_reads_its_lumped_rbar():
    """Format 1 stored the chain's lumped bound as surface.rho_l.rbar; format 2 stores the
    bound on |rho| (rbar/b_low is the lumped one): an old file loads to the same surface."""
    d = rd.design({"plant": {"kind": "chain", "n": 3, "b": [0.8, 1.2], "d": {3: "0.2*sin(t)"}},
                   "requirements": {"ybar": 0.005, "d_bar": {3: 0.2}},
                   "controller": {"lams": [1.0, 2.0]}})
    data = d.to_dict()
    assert data["robustpi"]["format"] == 2 and data["surface"]["rho_l"]["rbar"] == 0.4
    old = {**data, "robustpi": {**data["robustpi"], "format": 1},
           "surface": {**data["surface"], "rho_l": {**data["surface"]["rho_l"], "rbar": 0.5}}}
    back = rd.Design.from_dict(old, strict=True)
    assert back.surface.rho_l.rbar == pytest.approx(0.4) and back.surface.rho_l.lumped == 0.5
