"""The design workflow as a library (issue 14 item 1): robustpi.design."""

from __future__ import annotations

import textwrap
import warnings

import control as ct
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp
import robustpi.design as rd
from robustpi.cli import main
from robustpi.design.tomlio import dumps
from robustpi.paper import example1

FIRST = {
    "title": "first",
    "plant": {"kind": "first_order", "rho": "a*sin(t) + b*sin(y)", "y0": 0.3,
              "params": {"a": [0.3, 0.5], "b": {"nominal": 0.5, "plusminus": 0.2}}},
    "reference": {"kind": "sinusoid", "amplitude": 0.5, "omega": 0.5},
    "requirements": {"rbar": 1.2, "ybar": 0.02},
    "verify": {"t_final": 4.0, "after": 2.0, "n_points": 201},
}
SECOND = {
    "plant": {"kind": "second_order", "rho": "-c*sin(x1) + 0.5", "b": [0.8, 1.2], "x10": 0.3,
              "params": {"c": [0.5, 1.0]}},
    "controller": {"lam": 2.0, "k_b": 1.5},
    "requirements": {"ybar": 0.005},
    "design": {"kp": 2.5, "margin": 0.2},
    "verify": {"t_final": 3.0, "after": 1.5, "n_points": 151},
}
CASCADE = {
    "plant": {"kind": "cascade", "f": "a*sin(x1)", "d1": "0.01*sin(t)", "d2": "0.2",
              "x10": 1.0, "params": {"a": [0.0, 0.02]}},
    "requirements": {"kappa": 0.02, "d1_bar": 0.01, "d2_bar": 0.2, "ybar": 0.005},
    "verify": {"t_final": 3.0, "n_points": 61},
}


@pytest.mark.parametrize("data", [FIRST, SECOND, CASCADE], ids=["first", "second", "cascade"])
def test_same_gains_from_cli_python_and_the_design_function(data, tmp_path, capsys):
    path = tmp_path / "spec.toml"
    path.write_text(dumps(data))
    main(["design", str(path), "--out", str(tmp_path / "out"), "-q", "--force"])
    capsys.readouterr()
    with warnings.catch_warnings():  # the short cascade run need not pass its verification
        warnings.simplefilter("ignore", rd.DesignCheckWarning)
        from_cli = rd.load(tmp_path / "out" / "design.toml").gains
    spec = rd.DesignSpec.from_dict(data)
    from_python = rd.design(spec).gains
    opts = dict(data.get("design", {}))
    from_function = rp.tuning.design_first_order(spec.rbar, spec.ybar, **opts,
                                                 b_low=spec.plant.b_low)
    assert from_cli == from_python == from_function
    # one set of defaults: the design function's own (k = r_bar/4.5, kp = 2*r_bar)
    if "kp" not in opts:
        assert from_python.kp == pytest.approx(2 * spec.lumped_rbar)
    # the ratio of (14b), kd/(b_low*kp), is r_bar/b_low/4.5 (rbar bounds |rho|; b_low apart)
    assert from_python.kd / (spec.plant.b_low * from_python.kp) == pytest.approx(
        spec.lumped_rbar / 4.5)


def test_keyword_construction_equals_from_dict_and_toml(tmp_path):
    by_kw = rd.DesignSpec(
        title="first",
        plant=rd.PlantSpec("first_order", {"rho": "a*sin(t) + b*sin(y)"},
                           {"a": [0.3, 0.5], "b": rp.UncertainReal(0.5, plusminus=0.2)},
                           {"y": 0.3}),
        reference=rd.ReferenceSpec("sinusoid", {"amplitude": 0.5, "omega": 0.5}),
        requirements=rd.Requirements(ybar=0.02, rbar=1.2),
        verify=rd.VerifySpec(t_final=4.0, after=2.0, n_points=201),
    )
    assert by_kw == rd.DesignSpec.from_dict(FIRST)
    path = tmp_path / "s.toml"
    path.write_text(by_kw.to_toml())
    assert rd.DesignSpec.from_toml(path) == by_kw


@pytest.mark.parametrize("edit, key", [
    (("design", {"kp": -3}), "design.kp"),
    (("requirements", {"rbar": 1.2}), "requirements.ybar"),
    (("verify", {"t_final": 1e300}), "verify.t_final"),
    (("verify", {"samples": -1}), "verify.samples"),
    (("reference", {"kind": "step", "rise": 0.0}), "reference.rise"),
    (("reference", {"kind": "expression"}), "reference.r"),
    (("reference", {"kind": "expression", "r": "sin(y)"}), "reference.r"),
    (("controller", {"lam": 1.0, "k_b": 1.0}), "controller"),
    (("gains", {"kp": 1, "kd": 1, "L": 1, "M1": 1}), "gains.M2"),
])
def test_spec_errors_are_value_errors_naming_the_key(edit, key):
    data = dict(FIRST)
    data[edit[0]] = edit[1]
    with pytest.raises(ValueError, match=f"key '{key}'") as err:
        rd.DesignSpec.from_dict(data)
    assert isinstance(err.value, rd.SpecError) and err.value.key == key


def test_the_design_object_runs_the_workflow(tmp_path):
    d = rd.design(FIRST)
    assert isinstance(d.loop, ct.InterconnectedSystem)
    assert d.plant.name == "plant" and d.controller.name == "ctrl"
    assert d.check().ok and "Conditions (14)" in d.check().title
    ver = d.verify(nsamples=3, progress=False)
    assert ver.ok and ver["plants simulated"] == "1 nominal, 4 corner, 3 sample"
    assert len(ver.runs) == 8 and d.verification is ver
    # one run against python-control's own simulation of the loop the design built
    corner = ver.runs[1]
    resp = rp.simulation.simulate(d.loop, corner["t"], initial_state=d.initial_state,
                                  params=corner["params"])
    y = resp.outputs[list(resp.output_labels).index("y")]
    r = resp.outputs[list(resp.output_labels).index("r")]
    np.testing.assert_allclose(corner["s"], y - r, atol=2e-5)
    html = d._repr_html_()
    assert "RobustPIGains" in html and "Conditions (14)" in html and "Verification" in html
    out = d.report(tmp_path / "out")
    assert out.ok and out.markdown.exists() and out.html.exists() and out.saved.exists()
    assert out.figures[0].stat().st_size > 10_000
    assert "&#10004; pass" in out.html.read_text()


def test_verify_refuses_more_than_memory_allows(monkeypatch):
    from robustpi.design import budget

    monkeypatch.setattr(budget, "memory_budget", lambda: 10_000_000)
    with pytest.raises(rd.SpecError, match="verify.samples.*GB") as err:
        rd.design(FIRST).verify(nsamples=100_000, progress=False)
    assert isinstance(err.value, ValueError)


def test_a_hang_becomes_a_timeout_within_its_limit():
    """A verification that crawls stops at its limit (the run's own budget is the guard: the
    test asserts no wall-clock time, tests/test_design_time_limit.py checks the promptness on
    an injected clock)."""
    data = dict(FIRST, plant=dict(FIRST["plant"], rho="sin(1e9*t)"))
    d = rd.design(data)
    with pytest.raises(rd.DesignTimeout, match=r"wall-clock time limit of 1 s \(time_limit=\)"):
        d.verify(progress=False, time_limit=1.0)
    assert d._deadline.expires is None  # disarmed: the design stays usable


def test_singular_perturbation_is_a_design_error():
    data = dict(FIRST, plant=dict(FIRST["plant"], rho="log(y)", y0=0.3))
    with pytest.raises(rd.DesignError, match="non-finite|diverged|simulation failed"):
        rd.design(data).verify(progress=False)


def test_infeasible_design_is_a_design_error():
    data = dict(FIRST, design={"kp": 1.0, "alpha": "tanh", "beta1": 0.0})
    with pytest.raises(rd.DesignError, match="infeasible"):
        rd.design(data)


@pytest.mark.parametrize("factory, args", [
    (rp.reference.step, {"amplitude": 2.0, "t0": 1.0, "rise": 0.5, "offset": -1.0}),
    (rp.reference.ramp, {"slope": 2.0, "t0": 1.0, "rise": 0.5, "offset": 1.0}),
])
def test_step_and_ramp_are_smooth_with_consistent_derivatives(factory, args):
    ref = factory(**args, order=2)
    t = np.linspace(0, 3, 6001)
    r, dr, ddr = np.array([ref.output(s, [], []) for s in t]).T
    h = t[1] - t[0]
    np.testing.assert_allclose(np.gradient(r, h), dr, atol=5e-3 * max(1, np.abs(dr).max()))
    np.testing.assert_allclose(np.gradient(dr, h), ddr, atol=0.05 * np.abs(ddr).max())
    assert np.max(np.abs(np.diff(ddr))) < 0.02 * np.abs(ddr).max() * 10  # no jumps
    before, after = t <= args["t0"], t >= args["t0"] + args["rise"]
    assert np.all(r[before] == args["offset"]) and np.all(dr[before] == 0)
    if factory is rp.reference.step:
        np.testing.assert_allclose(r[after], args["offset"] + args["amplitude"])
        assert np.all(ddr[after] == 0)
    else:
        np.testing.assert_allclose(dr[after], args["slope"])
        np.testing.assert_allclose(
            r[after], args["offset"] + args["slope"] * (t[after] - args["t0"] - args["rise"] / 2))


def test_references_refuse_bad_arguments():
    with pytest.raises(ValueError, match="'rise'"):
        rp.reference.step(rise=0.0)
    with pytest.raises(ValueError, match="'slope'"):
        rp.reference.ramp(slope=float("nan"))
    with pytest.raises(ValueError, match="'order'"):
        rp.reference.step(order=3)


def test_expression_reference_tracks_with_numerical_derivatives():
    data = dict(FIRST, reference={"kind": "expression", "r": "0.5*sin(0.5*t)"})
    with_expr = rd.design(data).verify(progress=False)
    with_sine = rd.design(FIRST).verify(progress=False)
    np.testing.assert_allclose(with_expr.runs[0]["s"], with_sine.runs[0]["s"], atol=1e-6)
    given = dict(FIRST, reference={"kind": "expression", "r": "0.5*sin(0.5*t)",
                                   "dr": "0.25*cos(0.5*t)"})
    np.testing.assert_allclose(rd.design(given).verify(progress=False).runs[0]["s"],
                               with_sine.runs[0]["s"], atol=1e-6)


def test_linear_pi_baseline_is_tuned_to_the_same_bound():
    g = example1.GAINS
    lin = rp.tuning.linear_pi_gains(g, 1.5)
    s_bar = rp.tuning.ultimate_bound(g, 1.5)
    assert lin.bound == s_bar and lin.kp * s_bar == pytest.approx(1.5)
    assert lin.ki == pytest.approx(lin.kp**2 / 4)
    # the tuned linear PI keeps |y| within s_bar under |rho| <= r_bar (slow rho)
    plant = rp.plants.first_order(lambda y, t, p: 1.5 * np.sin(0.5 * t))
    loop = ct.interconnect([plant, rp.controllers.linear_pi(**lin.as_kwargs())], inplist=[],
                           outlist=["plant.y"], outputs=["y"])
    t = np.linspace(0, 10, 2001)
    y = np.ravel(rp.simulation.simulate(loop, t, initial_state=[0.2, 0.0]).outputs)
    assert np.max(np.abs(y[t >= 2])) <= s_bar
    with pytest.raises(ValueError, match="'gains'"):
        rp.tuning.linear_pi_gains(None, 1.5)
    assert rp.tuning.linear_pi_gains(rbar=2.0, bound=0.1, zeta=0.5).ki == pytest.approx(400)


def test_readme_verify_call_runs_without_timepts():
    g = example1.GAINS
    plant = rp.plants.first_order(lambda y, t, p: p["a"] * np.sin(t / 4) + np.sin(y),
                                  params={"a": rp.UncertainReal(0.5, plusminus=0.1)})
    loop = ct.interconnect([plant, rp.controllers.robust_pi(g)], inplist=[],
                           outlist=["plant.y"], outputs=["y"])
    uset = rp.uncertainty.uncertain_parameters(loop)
    rep = rp.verification.verify(loop, uset, bound=rp.tuning.ultimate_bound(g, 1.5), signal="y",
                                 after=2.0, nsamples=4, initial_state=[0.2, 0.0], progress=False)
    assert rep.ok
    assert rep.values["time grid step"] == pytest.approx(4.0 / 1000)
    assert set(rep.worst_params) == {"plant.a"}
    assert rep.worst_params["plant.a"] == rep.samples["plant.a"][rep.worst]


def test_spec_text_in_the_docs_example_is_valid():
    text = textwrap.dedent(rd.spec.__doc__.split("::", 1)[1].split("**Defaults", 1)[0])
    data = __import__("tomllib").loads(text)
    assert rd.DesignSpec.from_dict(data).rbar == 1.5


@settings(max_examples=40, deadline=None)
@given(rbar=st.floats(0.05, 20), ratio=st.floats(1e-3, 0.2), kp_factor=st.floats(1.0, 4.0),
       alpha=st.sampled_from(["arctan", "tanh", "algebraic"]), b_low=st.floats(0.2, 2.0))
def test_random_specs_give_the_design_functions_gains(rbar, ratio, kp_factor, alpha, b_low):
    """For random admissible specs, design() is design_first_order with the spec's options."""
    data = {"plant": {"kind": "second_order", "rho": "0.1*sin(t)", "b": [b_low, 2 * b_low]},
            "controller": {"k_b": 1.0}, "requirements": {"rbar": rbar, "ybar": ratio * rbar},
            "design": {"alpha": alpha, "kp": kp_factor * rbar}}
    spec = rd.DesignSpec.from_dict(data)
    try:
        want = rp.tuning.design_first_order(
            rbar, ratio * rbar, alpha=rp.nonlinearities.sigmoid(alpha), kp=kp_factor * rbar,
            b_low=b_low)
    except ValueError:
        with pytest.raises(rd.DesignError):
            rd.design(spec)
        return
    d = rd.design(spec)
    assert d.gains == want and d.check().ok
    assert rd.Design.from_dict(d.to_dict()).gains == want


def test_first_order_with_uncertain_input_gain_cli_python_and_design_function_agree(tmp_path):
    """Issue 13: b in [0.8, 1.2], rho = 0.3 sin 3t + 0.2 y, |y| <= 0.005 for every plant."""
    import subprocess
    import sys
    from pathlib import Path

    spec_path = Path(__file__).parents[1] / "examples" / "specs" / "first_order_input_gain.toml"
    d = rd.design(spec_path)
    b = rp.UncertainReal(1.0, range=(0.8, 1.2))
    direct = rp.tuning.design_first_order(0.5, 0.005, b=b)
    assert d.gains == direct
    rep = d.verify(nsamples=60, rng=3, progress=False)
    assert rep.ok, str(rep)
    # the spec's 30 s wall-clock limit is for users; a loaded CI machine gets 280 s
    out = subprocess.run([sys.executable, "-m", "robustpi.cli", "design", str(spec_path), "--out",
                          str(tmp_path), "--time-limit", "280"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    saved = rd.load(tmp_path / "design.toml")
    assert saved.gains == direct
