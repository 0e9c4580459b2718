"""Tests of the ``robustpi`` command line (issue 7): reproduce, design, specs, reports."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import robustpi as rp
from robustpi.cli import discover_examples, main
from robustpi.cli.design import run_design
from robustpi.design import DesignSpec, SpecError
from robustpi.records import Section, write_report

ROOT = Path(__file__).resolve().parents[1]
SPECS = ROOT / "examples" / "specs"

# A short first-order design: fast enough for the test budget, with two
# uncertain coefficients (4 corners) and a reference to track.
SMALL = """
title = "small first-order design"

[plant]
kind = "first_order"
rho = "a*sin(t) + b*sin(y)"
y0 = 0.3

[plant.params]
a = [0.3, 0.5]
b = {nominal = 0.5, plusminus = 0.2}

[reference]
kind = "sinusoid"
amplitude = 0.5
omega = 0.5

[requirements]
rbar = 1.2
ybar = 0.02

[design]
kp = 3.0

[verify]
t_final = 4.0
after = 2.0
n_points = 401
"""


def write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run(
        [sys.executable, "-m", "robustpi.cli", *args], capture_output=True, text=True,
        cwd=cwd, env=env, timeout=120,
    )


# --- help -------------------------------------------------------------------------------


@pytest.mark.parametrize("argv", [["--help"], ["reproduce", "--help"], ["design", "--help"]])
def test_every_command_has_help(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: robustpi")
    if argv[0] == "design":
        assert "SPEC.toml" in out and "--out" in out
    if argv[0] == "reproduce":
        assert "--out" in out and "--only" in out


def test_console_script_is_installed():
    script = Path(sys.executable).with_name("robustpi")
    assert script.exists(), "pip install -e . should create the robustpi console script"
    proc = subprocess.run([str(script), "--version"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0
    assert proc.stdout.strip() == f"robustpi {rp.__version__}"


def test_no_command_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        main([])
    assert exc.value.code == 2


# --- bad specs: exit code 2, the key named, no traceback ---------------------------------

BAD_SPECS = {
    "unknown top-level key": ("colour = 'red'\n" + SMALL, "colour"),
    "unknown key in a table": (SMALL.replace("kp = 3.0", "kp = 3.0\nkq = 1.0"), "design.kq"),
    "unknown plant kind": (SMALL.replace('kind = "first_order"', 'kind = "third_order"'),
                           "plant.kind"),
    "range low > high": (SMALL.replace("a = [0.3, 0.5]", "a = [0.5, 0.3]"), "plant.params.a"),
    "range not containing nominal": (
        SMALL.replace("a = [0.3, 0.5]", "a = {nominal = 1.0, range = [0.3, 0.5]}"),
        "plant.params.a.range",
    ),
    "range of three": (SMALL.replace("a = [0.3, 0.5]", "a = [0.3, 0.4, 0.5]"),
                       "plant.params.a"),
    "negative design gain": (SMALL.replace("kp = 3.0", "kp = -3.0"), "design.kp"),
    "negative fixed gain": (
        SMALL + "\n[gains]\nkp = 3.0\nkd = -1.0\nL = 50.0\nM1 = 3.0\nM2 = 2.0\n", "gains.kd"
    ),
    "missing fixed gain": (SMALL + "\n[gains]\nkp = 3.0\nkd = 1.0\nL = 50.0\nM1 = 3.0\n",
                           "gains.M2"),
    "zero rbar": (SMALL.replace("rbar = 1.2", "rbar = 0.0"), "requirements.rbar"),
    "text where a number belongs": (SMALL.replace("ybar = 0.02", 'ybar = "small"'),
                                    "requirements.ybar"),
    "missing requirement": (SMALL.replace("ybar = 0.02", ""), "requirements.ybar"),
    "unknown name in rho": (SMALL.replace("a*sin(t)", "c*sin(t)"), "plant.rho"),
    "attribute access in rho": (SMALL.replace("a*sin(t)", "a.__class__"), "plant.rho"),
    "unknown function in rho": (SMALL.replace("a*sin(t)", "__import__(a)"), "plant.rho"),
    "after beyond the horizon": (SMALL.replace("after = 2.0", "after = 9.0"), "verify.after"),
    "negative sample count": (SMALL.replace("n_points = 401", "samples = -2"),
                              "verify.samples"),
    "bad sigmoid": (SMALL.replace("kp = 3.0", 'alpha = "relu"'), "design.alpha"),
    "invalid TOML": (SMALL.replace("[plant]", "[plant"), "<file>"),
}


@pytest.mark.parametrize("case", sorted(BAD_SPECS))
def test_bad_spec_exits_2_naming_the_key(case, tmp_path, capsys):
    text, key = BAD_SPECS[case]
    path = write(tmp_path, text)
    with pytest.raises(SpecError) as err:
        DesignSpec.from_toml(path)
    assert err.value.key == key
    code = main(["design", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    captured = capsys.readouterr()
    assert code == 2
    # a key is named as a key, the file (unreadable, not TOML) as a file
    assert (f"file '{path}'" if key == "<file>" else f"'{key}'") in captured.err
    assert "Traceback" not in captured.err + captured.out
    assert not (tmp_path / "out").exists(), "nothing may be written for a bad spec"


def test_bad_spec_through_the_real_process(tmp_path):
    path = write(tmp_path, SMALL.replace("kp = 3.0", "kp = -1.0"))
    proc = run_cli("design", str(path), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2
    assert "key 'design.kp'" in proc.stderr and "must be positive" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_missing_spec_file_exits_2(tmp_path, capsys):
    assert main(["design", str(tmp_path / "nope.toml")]) == 2
    assert f"file '{tmp_path / 'nope.toml'}' cannot be read" in capsys.readouterr().err


_TABLES = ["", "plant", "plant.params", "reference", "requirements", "design", "verify"]


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(table=st.sampled_from(_TABLES),
       name=st.from_regex(r"[a-z][a-z_]{2,10}", fullmatch=True))
def test_any_unknown_key_is_named(table, name):
    import tomllib

    data = tomllib.loads(SMALL)
    node = data
    for part in filter(None, table.split(".")):
        node = node[part]
    if name in node or (table == "plant.params"):
        # a new name in plant.params is a new parameter, not an unknown key
        return
    node[name] = 1.0
    with pytest.raises(SpecError) as err:
        DesignSpec.from_dict(data)
    assert err.value.key == (f"{table}.{name}" if table else name)


@settings(max_examples=20, deadline=None)
@given(low=st.floats(-10, 10), width=st.floats(0.001, 5))
def test_ranges_become_uncertain_parameters(low, width):
    import tomllib

    data = tomllib.loads(SMALL)
    data["plant"]["params"]["a"] = [low, low + width]
    spec = DesignSpec.from_dict(data)
    a = spec.plant.params["a"]
    assert isinstance(a, rp.UncertainReal)
    assert a.low == low and a.high == low + width
    assert a.nominal() == pytest.approx(low + width / 2)
    data["plant"]["params"]["a"] = [low + width, low]
    with pytest.raises(SpecError, match="low > high"):
        DesignSpec.from_dict(data)


def test_expression_evaluates_with_numpy_broadcasting(tmp_path):
    spec = DesignSpec.from_toml(write(tmp_path, SMALL))
    y = np.linspace(-1, 1, 5)
    got = spec.plant.expressions["rho"](y=y, t=2.0, a=0.4, b=np.full(5, 0.5))
    np.testing.assert_allclose(got, 0.4 * np.sin(2.0) + 0.5 * np.sin(y))


# --- design --------------------------------------------------------------------------


def test_design_small_spec_passes_and_writes_the_report(tmp_path, capsys):
    path = write(tmp_path, SMALL, "small.toml")
    out = tmp_path / "out"
    code = main(["design", str(path), "--out", str(out), "--quiet"])
    stdout = capsys.readouterr().out
    assert code == 0, stdout
    assert "Conditions (14)" in stdout and "overall: PASS" in stdout
    md = (out / "small.md").read_text()
    page = (out / "small.html").read_text()
    assert (out / "small.png").stat().st_size > 10_000
    assert "![small.png](small.png)" in md
    assert "**FAIL**" not in md and "| (14a) kp*M1 > M2 + r_bar + delta |" in md
    assert "data:image/png;base64," in page and "&#10004; pass" in page
    assert "&#10008; fail" not in page
    # the saved design beside the report: the same gains, the version, the check results
    import robustpi.design as rd

    saved = rd.load(out / "design.toml")
    assert repr(saved.gains) in stdout and f"design: {out / 'design.toml'}" in stdout
    text = (out / "design.toml").read_text()
    assert f'version = "{rp.__version__}"' in text and "[[checks.conditions]]" in text


def test_design_meets_the_target_on_every_corner(tmp_path):
    spec = DesignSpec.from_toml(write(tmp_path, SMALL))
    outcome = run_design(spec, tmp_path, show_progress=False)
    assert outcome.ok
    gains = outcome.gains
    # the design solves (16) for the target and satisfies (14)
    assert rp.tuning.ultimate_bound(gains, spec.rbar) == pytest.approx(spec.ybar, rel=1e-9)
    assert rp.tuning.check_conditions(gains, spec.rbar).ok
    assert outcome.verification["plants simulated"] == "1 nominal, 4 corner"
    # the stacked ensemble run of one corner against python-control's own simulation
    import control as ct

    plant = rp.plants.first_order(lambda y, t, p: p["a"] * np.sin(t) + p["b"] * np.sin(y),
                                  params={"a": 0.5, "b": 0.3})
    loop = ct.interconnect(
        [rp.reference.sinusoid(0.5, 0.5), plant, rp.controllers.robust_pi(gains, reference=True)],
        inplist=[], outlist=["plant.y", "ref.r"], outputs=["y", "r"],
    )
    t = np.linspace(0, 4, 401)
    resp = rp.simulation.simulate(loop, t, initial_state=[0.3, 0.0])
    e = resp.outputs[0] - resp.outputs[1]
    (run,) = [r for r in outcome.runs if r["params"] == {"plant.a": 0.5, "plant.b": 0.3}]
    np.testing.assert_allclose(run["s"], e, atol=1e-5)
    assert np.max(np.abs(e[t >= 2.0])) <= spec.ybar


def test_design_with_understated_rbar_fails_verification(tmp_path, capsys):
    # rho reaches 2 but the spec claims r_bar = 1.2: the check on rho along the
    # trajectories must catch it, and the exit code must say so
    text = SMALL.replace('rho = "a*sin(t) + b*sin(y)"', 'rho = "4*a*sin(t) + b*sin(y)"')
    path = write(tmp_path, text, "under.toml")
    code = main(["design", str(path), "--out", str(tmp_path), "--quiet"])
    out = capsys.readouterr().out
    assert code == 1
    assert re.search(r"max \|rho\| along the trajectories <= r_bar .* FAIL", out)
    assert "**FAIL**" in (tmp_path / "under.md").read_text()


def test_fixed_gains_are_checked_not_designed(tmp_path):
    text = SMALL + "\n[gains]\nkp = 3.0\nkd = 1.0\nL = 50.0\nM1 = 3.0\nM2 = 2.0\n"
    spec = DesignSpec.from_toml(write(tmp_path, text))
    outcome = run_design(spec, tmp_path, show_progress=False)
    g = outcome.gains
    assert (g.kp, g.kd, g.L, g.M1, g.M2) == (3.0, 1.0, 50.0, 3.0, 2.0)
    assert outcome.conditions.ok


def test_infeasible_design_exits_1_without_traceback(tmp_path, capsys):
    # tanh with beta1 = 0 is bounded by beta0^kappa = 1 < r_bar/kp = 1.2/1
    text = SMALL.replace("kp = 3.0", 'kp = 1.0\nalpha = "tanh"\nbeta1 = 0.0')
    code = main(["design", str(write(tmp_path, text)), "--out", str(tmp_path), "--quiet"])
    err = capsys.readouterr().err
    assert code == 1
    assert "infeasible" in err and "Traceback" not in err


SECOND = """
title = "small second-order design"

[plant]
kind = "second_order"
rho = "-c*sin(x1) + 0.5"
b = [0.8, 1.2]
x10 = 0.3

[plant.params]
c = [0.5, 1.0]

[controller]
lam = 2.0
k_b = 1.5

[requirements]
ybar = 0.005

[verify]
t_final = 3.0
after = 1.5
n_points = 301
"""


def test_second_order_design_passes_and_matches_python_control(tmp_path):
    spec = DesignSpec.from_toml(write(tmp_path, SECOND))
    # rbar bounds |rho| = |b*p| (1 by default: rho_l dominates (22)); the lumped bound on
    # p = rho/b is r_bar/b_low = 1/b_low, (26)
    assert spec.rbar == 1.0 and spec.lumped_rbar == pytest.approx(1 / 0.8)
    outcome = run_design(spec, tmp_path, show_progress=False)
    assert outcome.ok, str(outcome.verification)
    assert rp.tuning.ultimate_bound(outcome.gains, spec.rbar, b_low=0.8) == pytest.approx(0.005)
    assert rp.tuning.ultimate_bound(outcome.gains, lumped=1 / 0.8) == pytest.approx(0.005)
    # corner b = 0.8, c = 1.0 re-simulated by python-control with the same blocks
    import control as ct

    point = {"plant.b": 0.8, "plant.c": 1.0}
    plant = rp.plants.second_order(lambda x1, x2, t, p: -p["c"] * np.sin(x1) + 0.5,
                                   0.8, params={"c": 1.0})
    ctrl = rp.controllers.sliding_pi(outcome.gains, 2.0, (1.5, 0.0))
    loop = ct.interconnect([plant, ctrl], inplist=[], outlist=["plant.x1", "plant.x2"],
                           outputs=["x1", "x2"])
    t = np.linspace(0, 3, 301)
    resp = rp.simulation.simulate(loop, t, initial_state=[0.3, 0.0, 0.0])
    sigma = 2.0 * resp.outputs[0] + resp.outputs[1]
    (run,) = [r for r in outcome.runs if r["params"] == point]
    np.testing.assert_allclose(run["s"], sigma, atol=1e-5)
    # the lumped term p of (25) really stays below r_bar/b_low = 1/b_low along the trajectory
    assert run["perturbation"] <= spec.lumped_rbar


@pytest.mark.parametrize(("edit", "key"), [
    (("b = [0.8, 1.2]", "b = [-0.1, 1.2]"), "plant.b"),
    (("k_b = 1.5", "k_b = -1.5"), "controller.k_b"),
    (("k_b = 1.5", "k_b = 1.5\nk_c = 1.5"), "controller.k_c"),
    (("lam = 2.0", "lam = 0.0"), "controller.lam"),
    (("rho = \"-c*sin(x1) + 0.5\"", "rho = \"-c*sin(y)\""), "plant.rho"),
])
def test_second_order_bad_specs(edit, key, tmp_path, capsys):
    path = write(tmp_path, SECOND.replace(*edit))
    assert main(["design", str(path), "--out", str(tmp_path / "o"), "-q"]) == 2
    assert f"'{key}'" in capsys.readouterr().err


def test_controller_table_is_rejected_for_first_order(tmp_path):
    with pytest.raises(SpecError) as err:
        DesignSpec.from_toml(write(tmp_path, SMALL + "\n[controller]\nlam = 1.0\n"))
    assert err.value.key == "controller"


def _short_cascade(tmp_path: Path, *edits: tuple[str, str]) -> Path:
    text = (SPECS / "cascade.toml").read_text()
    text = text.replace("t_final = 60.0", "t_final = 24.0").replace("after = 40.0", "after = 16.0")
    text = text.replace("samples = 40", "samples = 0").replace("n_points = 3001", "n_points = 481")
    for old, new in edits:
        assert old in text
        text = text.replace(old, new)
    return write(tmp_path, text, "cascade.toml")


def test_cascade_design_checks_35_and_the_q_bound(tmp_path):
    spec = DesignSpec.from_toml(_short_cascade(tmp_path))
    outcome = run_design(spec, tmp_path, show_progress=False)
    assert outcome.ok, str(outcome.verification)
    names = [c.name for c in outcome.conditions.checks]
    assert any("(35)" in n for n in names) and any("(14a)" in n for n in names)
    names = [c.name for c in outcome.verification.checks]
    assert any("q bound" in n for n in names) and any("kappa" in n for n in names)
    # sigma really is x4 + lam.(x1, x2, x3) of the designed lams, and it ends in the band
    lams = rp.tuning.design_lambdas(spec.requirements.kappa)
    run = outcome.runs[0]
    assert np.max(np.abs(run["s"][run["t"] >= spec.verify.after])) <= spec.ybar
    assert rp.tuning.lyapunov_check(lams, spec.requirements.kappa).ok


def test_cascade_understated_growth_is_caught(tmp_path, capsys):
    # f grows like 0.05*||x|| but the spec claims kappa = 0.02
    path = _short_cascade(tmp_path, ('a = [0.0, 0.02]', 'a = [0.0, 0.05]'))
    assert main(["design", str(path), "--out", str(tmp_path), "-q"]) == 1
    assert re.search(r"max \|f\|/\|\|x\|\| along the trajectories <= kappa .* FAIL",
                     capsys.readouterr().out)


def test_cascade_without_a_surface_exits_1(tmp_path, capsys):
    path = _short_cascade(tmp_path, ("kappa = 0.02 ", "kappa = 0.5 "))
    assert main(["design", str(path), "--out", str(tmp_path), "-q"]) == 1
    err = capsys.readouterr().err
    assert "no sliding surface" in err and "(35)" in err and "Traceback" not in err


@pytest.mark.parametrize(("edit", "key"), [
    (('f = "a*(0.6*sin(x1) + 0.8*sin(x3))"', 'f = "a*sin(t)"'), "plant.f"),
    (('d1 = "0.02*sin(t/2)"', 'd1 = "0.02*sin(x1)"'), "plant.d1"),
    (("kappa = 0.02 ", "kappa = -0.02 "), "requirements.kappa"),
    (("[requirements]", "[reference]\namplitude = 1.0\n\n[requirements]"), "reference"),
])
def test_cascade_bad_specs(edit, key, tmp_path, capsys):
    path = _short_cascade(tmp_path, edit)
    assert main(["design", str(path), "--out", str(tmp_path / "o"), "-q"]) == 2
    assert f"'{key}'" in capsys.readouterr().err


def test_spec_without_uncertainty_simulates_the_nominal_plant(tmp_path):
    text = """
[plant]
kind = "first_order"
rho = "0.5*sin(t) + 0.3"
[requirements]
rbar = 0.8
ybar = 0.01
[verify]
t_final = 4.0
after = 2.0
samples = 10
"""
    outcome = run_design(DesignSpec.from_toml(write(tmp_path, text)), tmp_path, show_progress=False)
    assert outcome.ok and len(outcome.runs) == 1
    assert outcome.verification["plants simulated"] == "1 nominal"


def test_shipped_first_order_spec_passes_end_to_end(tmp_path):
    proc = run_cli("design", str(SPECS / "first_order.toml"), "--out", str(tmp_path), "-q")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "1 nominal, 4 corner, 200 sample" in proc.stdout
    assert (tmp_path / "first_order.html").exists()


def test_shipped_specs_are_valid():
    specs = sorted(SPECS.glob("*.toml"))
    assert specs, "examples/specs/ must hold example specs"
    for path in specs:
        spec = DesignSpec.from_toml(path)
        assert spec.source == path


# --- reproduce -----------------------------------------------------------------------


def test_discovery_lists_every_reproduction_module():
    paper_dir = Path(rp.paper.__file__).parent
    on_disk = {p.stem for p in paper_dir.glob("*.py") if not p.stem.startswith("_")}
    found = discover_examples()
    assert set(found) == on_disk
    assert "example1" in found and found[0] == "example1"


FAKE_OK = '''
"""A fake reproduction (Figure 1)."""
from pathlib import Path
from robustpi.paper import ExampleResult, PaperComparison

def run(out_dir):
    out = Path(out_dir); out.mkdir(parents=True, exist_ok=True)
    import matplotlib; matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(); ax.plot([0, 1], [0, 1]); path = out / "fake.png"
    fig.savefig(path); plt.close(fig)
    table = out / "table.md"; table.write_text("| a |")
    return ExampleResult("fake example", [path], "text report",
                         [PaperComparison.close("x", "1.0", 1.0, {value}, 1e-3)],
                         {{"table": table}})
'''


def test_reproduce_runs_discovered_modules_and_reports_failures(tmp_path, fake_paper, capsys):
    fake_paper("zz_fake_pass", FAKE_OK.format(value=1.0))
    fake_paper("zz_fake_fail", FAKE_OK.format(value=2.0))
    fake_paper("zz_fake_broken", "raise ImportError('needs a module that has not landed')\n")
    fake_paper("zz_helpers", "X = 1\n")
    out = tmp_path / "out"
    names = discover_examples()
    assert {"zz_fake_pass", "zz_fake_fail", "zz_fake_broken", "zz_helpers"} <= set(names)
    code = main(["reproduce", "--out", str(out), "--only", "zz_fake_pass", "zz_fake_fail",
                 "zz_fake_broken", "zz_helpers"])
    captured = capsys.readouterr()
    assert code == 1
    assert "PASS  fake example" in captured.out
    assert "FAIL  fake example" in captured.out
    assert "import failed" in captured.out
    assert "zz_helpers: not a reproduction" in captured.err
    md = (out / "report.md").read_text()
    assert md.count("## ") == 3
    assert "![fake.png](zz_fake_pass/fake.png)" in md
    assert "Files: [table.md](zz_fake_pass/table.md)" in md
    assert '<a href="zz_fake_pass/table.md">' in (out / "report.html").read_text()
    assert "Figure 1 of the paper" in md
    assert (out / "zz_fake_pass" / "fake.png").exists()


def test_reproduce_passing_subset_exits_0(tmp_path, fake_paper):
    fake_paper("zz_fake_pass2", FAKE_OK.format(value=1.0))
    assert main(["reproduce", "--out", str(tmp_path), "--only", "zz_fake_pass2", "-q"]) == 0
    assert "data:image/png;base64," in (tmp_path / "report.html").read_text()


def test_reproduce_in_parallel_keeps_paper_order(tmp_path, fake_paper, capsys):
    fake_paper("zz_par_a", FAKE_OK.format(value=1.0).replace("fake example", "A"))
    fake_paper("zz_par_b", FAKE_OK.format(value=2.0).replace("fake example", "B"))
    fake_paper("zz_par_c", FAKE_OK.format(value=1.0).replace("fake example", "C"))
    code = main(["reproduce", "--out", str(tmp_path), "-j", "2", "--only", "zz_par_c",
                 "zz_par_a", "zz_par_b"])
    out = capsys.readouterr().out
    assert code == 1
    assert out.index("PASS  A") < out.index("FAIL  B") < out.index("PASS  C")
    md = (tmp_path / "report.md").read_text()
    assert md.index("## A") < md.index("## B") < md.index("## C")


def test_reproduce_bad_jobs_is_a_usage_error(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "-j", "0"]) == 2
    assert "jobs must be a positive integer" in capsys.readouterr().err


def test_reproduce_unknown_example_is_a_usage_error(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--only", "example99"]) == 2
    assert "unknown example(s) example99" in capsys.readouterr().err


def test_reproduce_heartbeat_names_the_examples_still_running(capsys):
    import time

    from robustpi.cli.main import _Heartbeat

    with _Heartbeat(quiet=False, every=0.05) as beat:
        beat.start("example2")
        time.sleep(0.3)
        beat.stop("example2")
        time.sleep(0.1)
        captured = capsys.readouterr().err
    assert "0 s: waiting for example2" in captured
    with _Heartbeat(quiet=True, every=0.05) as beat:
        beat.start("x")
        time.sleep(0.15)
    assert capsys.readouterr().err == ""


def test_reproduce_list(capsys):
    assert main(["reproduce", "--list"]) == 0
    assert capsys.readouterr().out.split() == discover_examples()


def test_reproduce_example1_end_to_end(tmp_path):
    proc = run_cli("reproduce", "--out", str(tmp_path), "--only", "example1")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "[1/1] example1: PASS" in proc.stderr
    md = (tmp_path / "report.md").read_text()
    assert "Figure 1 of the paper" in md
    assert "Close-loop response of the uncertain first-order system." in md
    assert "| y_bar (16) at r_bar = 1.5 |" in md
    pngs = list((tmp_path / "example1").glob("*.png"))
    assert pngs and all(p.stat().st_size > 10_000 for p in pngs)


# --- report writer -------------------------------------------------------------------


def test_report_marks_failures_and_escapes_html(tmp_path):
    good = rp.paper.PaperComparison("a < b", "1", 1.0, True, "exact")
    bad = rp.paper.PaperComparison("<script>", "2", 3.0, False, "exact")
    sections = [Section("ok part", "paper text", [], [good]),
                Section("bad part", "x | y", [tmp_path / "missing.png"], [bad], "details")]
    md, page = write_report("T", sections, tmp_path)
    text = md.read_text()
    assert "Overall: **FAIL**" in text and "| ok part | PASS |" in text
    assert "x \\| y" in text  # pipes escaped in Markdown tables
    html = page.read_text()
    assert "<script>" not in html and "&lt;script&gt;" in html
    assert "missing figure" in html


@pytest.mark.parametrize(
    "expression, message",
    [
        ('"sin(t, y, y)"', "fails at a nominal point"),
        ('"a/0"', "not finite"),
        ('"9**9**9**9"', "OverflowError"),
    ],
)
def test_spec_expressions_that_cannot_be_evaluated_exit_2(tmp_path, expression, message):
    spec = (SPECS / "first_order.toml").read_text(encoding="utf-8")
    spec = "\n".join(
        f"rho = {expression}" if line.startswith("rho =") else line for line in spec.splitlines()
    )
    path = tmp_path / "bad.toml"
    path.write_text(spec, encoding="utf-8")
    proc = subprocess.run([sys.executable, "-m", "robustpi.cli", "design", str(path), "--out",
                           str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "plant.rho" in proc.stderr and message in proc.stderr
    assert "Traceback" not in proc.stderr


def test_non_utf8_spec_exits_2(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_bytes(b"\xff\xfe")
    proc = subprocess.run([sys.executable, "-m", "robustpi.cli", "design", str(path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "UTF-8" in proc.stderr and "Traceback" not in proc.stderr


def test_export_c_verb_writes_c_that_compiles(tmp_path, capsys):
    """robustpi export-c SPEC --Ts: checks the sampled design, picks the implicit form at 100 Hz
    for the pendulum (the explicit one needs Ts < 0.9 ms) and writes compilable C."""
    import shutil
    import subprocess
    from pathlib import Path

    from robustpi.cli.main import main as cli_main

    spec = Path(__file__).parents[1] / "examples" / "specs" / "pendulum.toml"
    assert cli_main(["export-c", str(spec), "--Ts", "0.01", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "implicit controller at Ts = 0.01 s" in out
    c_file = tmp_path / "robustpi_ctrl.c"
    assert c_file.exists() and (tmp_path / "robustpi_ctrl.h").exists()
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc, "a C compiler is needed to check the generated code"
    subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", "-c",
                    str(c_file), "-o", str(tmp_path / "ctrl.o")], check=True, timeout=60)
    with pytest.raises(SystemExit) as exit_info:  # argparse: a usage error
        cli_main(["export-c", str(spec), "--Ts", "-1", "--out", str(tmp_path)])
    assert exit_info.value.code == 2
