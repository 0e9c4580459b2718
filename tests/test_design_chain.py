"""The chain of any order in the design workflow: spec, TOML, CLI and Python (issue 13).

``plant.kind = "chain"`` with ``plant.n`` goes through the same spec reader, design,
verification, report and save/load as the other kinds; the design itself is
``robustpi.tuning.design_chain``. These tests check that the three doors (the CLI, the
Python ``robustpi.design.design`` and ``tuning.design_chain`` called by hand) give the
same design, that the verification's traces are those of the general chain (sigma,
the lumped p of (31), ||q|| against Note 1's bound, the per-level bounds), and that
bad specs are refused with the key named, from Python and from the CLI alike.
"""

from __future__ import annotations

import copy
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp
import robustpi.design as rd
from robustpi.cli import main
from robustpi.design.tomlio import dumps, read_toml
from robustpi.paper import chain6

SPECS = Path(__file__).resolve().parents[1] / "examples" / "specs"

SHORT = {
    "title": "short chain",
    "plant": {"kind": "chain", "n": 3, "b": [0.8, 1.2], "x10": 0.5, "x20": -0.2,
              "f": {"2": "a*sin(x1)"}, "d": {"3": "0.2 + 0.1*sin(t)"},
              "params": {"a": [0.0, 0.02]}},
    "requirements": {"ybar": 0.005, "kappa": {"2": 0.02}, "d_bar": {"3": 0.3}},
    "verify": {"t_final": 16.0, "after": 10.0, "n_points": 321, "samples": 2},
}
"""A third-order chain with a mismatched f_2 and a matched d_3 (a 1.3 s verification)."""


def _edit(data: dict, path: tuple, value) -> dict:
    out = copy.deepcopy(data)
    table = out
    for key in path[:-1]:
        table = table.setdefault(key, {})
    if value is None:
        table.pop(path[-1], None)
    else:
        table[path[-1]] = value
    return out


# -- the n = 6 example: one design through every door, every sample inside -------------------
def test_chain6_spec_is_the_paper_example():
    """examples/specs/chain6.toml states the case of robustpi.paper.chain6, number for number."""
    spec = rd.DesignSpec.from_toml(SPECS / "chain6.toml")
    n = chain6.N
    assert spec.plant.n == n
    assert spec.requirements.kappa == chain6.KAPPA
    assert spec.requirements.d_bar == chain6.D_BAR
    assert (spec.plant.b.low, spec.plant.b.high) == (chain6.B.low, chain6.B.high)
    for name, value in chain6.PARAMS.items():
        assert (spec.plant.params[name].low, spec.plant.params[name].high) == (value.low,
                                                                               value.high)
    assert tuple(spec.plant.initial.values()) == chain6.X0
    assert (spec.rbar, spec.ybar) == (chain6.RBAR, chain6.SIGMA_TARGET)
    assert sorted(spec.plant.levels("f")) == [2, 4, 6]
    assert sorted(spec.plant.levels("d")) == [3, 6]
    # the spec's expressions are the paper module's functions, at random states and times
    fns = rd.loop.perturbation(spec)
    rng = np.random.default_rng(0)
    x, t = rng.normal(size=(n, 50)), rng.uniform(0, 80, 50)
    p = {"k2": 7e-4, "k4": -3e-4, "a6": 0.2}
    pairs = [("f.2", chain6._f2), ("f.4", chain6._f4), ("f.6", chain6._f6)]
    for key, fn in pairs:
        np.testing.assert_allclose(fns[key](x, p), fn(x, p), rtol=1e-14, atol=0)
    for key, fn in (("d.3", chain6._d3), ("d.6", chain6._d6)):
        np.testing.assert_allclose(fns[key](t, p), fn(t, p), rtol=1e-14, atol=0)


def test_chain6_same_design_from_cli_python_and_design_chain(tmp_path, capsys):
    """`robustpi design chain6.toml`, rd.design and tuning.design_chain give the same gains,
    lams and rho_l; the CLI's verification (nominal, 16 corners, 24 samples) keeps every
    plant inside: |sigma| within the target and the guaranteed bound, ||q|| within its
    certified bound, every level's f and d within its stated bound."""
    out = tmp_path / "out"
    code = main(["design", str(SPECS / "chain6.toml"), "--out", str(out), "-q"])
    printed = capsys.readouterr().out
    assert code == 0, printed
    from_cli = rd.load(out / "design.toml", strict=True)
    from_python = rd.design(SPECS / "chain6.toml")
    by_hand = rp.tuning.design_chain(chain6.N, chain6.KAPPA, chain6.D_BAR, b=chain6.B,
                                     rbar=chain6.RBAR, sigma_bar=chain6.SIGMA_TARGET)
    assert from_cli.gains == from_python.gains == by_hand.gains == chain6.design().gains
    np.testing.assert_array_equal(from_cli.surface.lams, by_hand.lams)
    np.testing.assert_array_equal(from_python.surface.lams, by_hand.lams)
    assert from_cli.surface.rho_l == from_python.surface.rho_l == by_hand.rho
    saved = read_toml(out / "design.toml")["checks"]["verification"]
    assert saved["ok"] is True
    assert saved["values"]["plants simulated"] == "1 nominal, 16 corner, 24 sample"
    names = [c["name"] for c in saved["checks"]]
    assert all(c["ok"] for c in saved["checks"]), [c for c in saved["checks"] if not c["ok"]]
    for expected in ("q bound (Note 1, order 6)", "kappa_2", "kappa_4", "kappa_6", "d_bar_3",
                     "d_bar_6", "guaranteed bound", "<= target"):
        assert any(expected in n for n in names), (expected, names)
    q_check = next(c for c in saved["checks"] if "q bound" in c["name"])
    assert q_check["rhs"] == pytest.approx(by_hand.q_bar, rel=1e-12)
    assert (out / "chain6.png").is_file() and (out / "chain6.md").is_file()
    assert "Chain of order 6" in (out / "chain6.md").read_text()


# -- the traces of the general chain -----------------------------------------------------------
def test_short_chain_traces_are_those_of_the_chain():
    """sigma = x_n + lam.q of the designed lams, and the lumped p of (31) stays within r_bar
    (the bound is tight here: d_3 reaches d_bar_3, so a wrong b or lam weight shows)."""
    d = rd.design(SHORT)
    assert d.check().ok
    assert isinstance(d.surface.rho_l, rp.tuning.ChainRho) and d.surface.chain.n == 3
    ver = d.verify(progress=False)
    assert ver.ok, str(ver)
    resp = rp.simulate(d.loop, ver.runs[0]["t"], initial_state=d.initial_state)
    x = np.stack([resp.outputs[i] for i in range(3)])
    sigma = x[2] + d.surface.lams @ x[:2]
    np.testing.assert_allclose(ver.runs[0]["s"], sigma, atol=1e-6)
    np.testing.assert_allclose(ver.runs[0]["q"], np.linalg.norm(x[:2], axis=0), atol=1e-6)
    p_max = max(r["perturbation"] for r in ver.runs)
    assert 0.95 * d.spec.lumped_rbar < p_max <= d.spec.lumped_rbar


def test_understated_growth_bound_is_caught(tmp_path, capsys):
    """f_2 grows like 0.05*||x|| but the spec claims kappa_2 = 0.02: the CLI exits 1."""
    data = _edit(SHORT, ("plant", "params", "a"), [0.0, 0.05])
    path = tmp_path / "spec.toml"
    path.write_text(dumps(data))
    assert main(["design", str(path), "--out", str(tmp_path / "o"), "-q"]) == 1
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if "max |f_2|/||x||" in ln)
    assert line.rstrip().endswith("FAIL")


def test_given_lams_and_fixed_gains_are_checked_not_designed():
    lams = [2.0, 3.0]  # (s + 1)(s + 2)
    fixed = {"kp": 1.0, "kd": 0.1, "L": 100.0, "M1": 1.2, "M2": 0.6}
    d = rd.design(_edit(_edit(SHORT, ("controller",), {"lams": lams}), ("gains",), fixed))
    np.testing.assert_array_equal(d.surface.lams, lams)
    assert d.gains.as_params()["kp"] == 1.0 and d.gains.L == 100.0
    by_hand = rp.tuning.design_chain(3, {2: 0.02}, {3: 0.3}, b=rp.UncertainReal(1.0, range=(
        0.8, 1.2)), gains=d.gains, lams=lams)
    assert d.surface.rho_l == by_hand.rho
    assert d.check().ok == (by_hand.conditions.ok and by_hand.lyapunov.ok)


def test_save_load_round_trip(tmp_path):
    d = rd.design(SHORT)
    again = rd.load(d.save(tmp_path / "design.toml"), strict=True)
    assert again.gains == d.gains
    np.testing.assert_array_equal(again.surface.lams, d.surface.lams)
    assert again.surface.rho_l == d.surface.rho_l
    assert again.spec == d.spec and again.to_dict() == d.to_dict()
    assert [c.ok for c in again.check().checks] == [c.ok for c in d.check().checks]
    # the saved lams and rho_l are used as they are, not designed again (as the gains)
    data = read_toml(tmp_path / "design.toml")
    data["surface"]["rho_l"]["rho0"] = 1e-3
    data["surface"]["lams"] = [2.0, 3.0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # (14) and (35') still hold: no DesignCheckWarning
        loaded = rd.Design.from_dict(data)
    assert loaded.surface.rho_l.rho0 == 1e-3
    np.testing.assert_array_equal(loaded.surface.lams, [2.0, 3.0])
    assert loaded.controller.params["ctrl.rho0"] == 1e-3


@settings(max_examples=6, deadline=None, derandomize=True, database=None)
@given(n=st.integers(2, 5), seed=st.integers(0, 2**16))
def test_random_chain_specs_round_trip_and_match_design_chain(n, seed):
    """Random chain specs (order 2..5, random levels with f and d, b given or not): TOML
    round trip exact, and rd.design gives design_chain's lams, rho_l and gains."""
    rng = np.random.default_rng(seed)
    f_levels = sorted(set(rng.integers(1, n + 1, size=rng.integers(0, 3)).tolist()))
    d_levels = sorted(set(rng.integers(1, n + 1, size=rng.integers(1, 3)).tolist()))
    kap = {i: float(rng.uniform(0.0, 0.2 / 4.4 ** (n - 2))) for i in f_levels}
    dis = {i: float(rng.uniform(0.01, 0.5)) for i in d_levels}
    plant = {"kind": "chain", "n": n,
             "f": {str(i): f"{kap[i]!r}*sin(x{1 + (i % n)})" for i in f_levels},
             "d": {str(i): f"{dis[i]!r}*cos(t)" for i in d_levels}}
    b = None
    if rng.uniform() < 0.5:
        lo = float(rng.uniform(0.5, 1.0))
        plant["b"] = [lo, lo * 1.5]
        b = rp.UncertainReal(1.25 * lo, range=(lo, lo * 1.5))
    data = {"plant": plant, "requirements": {"ybar": 0.005, "kappa": {str(i): v for i, v in
                                                                       kap.items()},
                                             "d_bar": {str(i): v for i, v in dis.items()}}}
    lams = None
    if n == 2:  # no optimum to design for n = 2 (design_lambdas): the spec must give lam
        lams = [float(rng.uniform(0.5, 3.0))]
        data["controller"] = {"lams": lams}
    spec = rd.DesignSpec.from_dict(data)
    assert rd.DesignSpec.from_dict(read_back(spec)) == spec
    by_hand = rp.tuning.design_chain(n, kap, dis, b=b if b is not None else 1.0, rbar=0.5,
                                     sigma_bar=0.005, lams=lams)
    d = rd.design(spec)
    assert d.gains == by_hand.gains
    np.testing.assert_array_equal(d.surface.lams, by_hand.lams)
    assert d.surface.rho_l == by_hand.rho


def read_back(spec: rd.DesignSpec) -> dict:
    import tomllib

    return tomllib.loads(spec.to_toml())


# -- bad specs: ValueError from Python, exit 2 from the CLI, the same message ---------------
BAD = {
    "n = 1 is the first-order kind": (("plant", "n"), 1, "plant.n", "first_order"),
    "n above 20": (("plant", "n"), 21, "plant.n", "2 to 20"),
    "n missing": (("plant", "n"), None, "plant.n", "required"),
    "n = 2 without lams": (("plant",), {"kind": "chain", "n": 2, "d": {"2": "0.1"}},
                           "controller.lams", "n = 2"),
    "n not an integer": (("plant", "n"), 2.5, "plant.n", "integer"),
    "f level outside 1..n": (("plant", "f"), {"4": "0.01*sin(x1)"}, "plant.f.4",
                             "outside 1..3"),
    "d level zero": (("plant", "d"), {"0": "0.1"}, "plant.d.0", "outside 1..3"),
    "level not a number": (("plant", "d"), {"top": "0.1"}, "plant.d.top", "integer"),
    "kappa level outside 1..n": (("requirements", "kappa"), {"2": 0.02, "5": 0.1},
                                 "requirements.kappa.5", "outside 1..3"),
    "kappa missing for a level with f": (("requirements", "kappa"), None,
                                         "requirements.kappa.2", "plant.f.2"),
    "d_bar missing for a level with d": (("requirements", "d_bar"), {"1": 0.1},
                                         "requirements.d_bar.3", "plant.d.3"),
    "kappa list of the wrong length": (("requirements", "kappa"), [0.0, 0.02],
                                       "requirements.kappa", "one bound per level"),
    "kappa negative": (("requirements", "kappa"), {"2": -0.02}, "requirements.kappa.2",
                       "nonnegative"),
    "cascade's d1_bar": (("requirements", "d1_bar"), 0.1, "requirements.d1_bar", "cascade"),
    "lams not Hurwitz": (("controller", "lams"), [1.0, -0.5], "controller.lams", "Hurwitz"),
    "lams of the wrong length": (("controller", "lams"), [1.0, 3.0, 3.0], "controller.lams",
                                 "n - 1 = 2"),
    "unknown controller form": (("controller", "form"), "fast", "controller.form", "cancel"),
    "b with a zero lower bound": (("plant", "b"), [0.0, 1.2], "plant.b", "b_low > 0"),
    "b negative": (("plant", "b"), -1.0, "plant.b", "positive"),
    "state beyond n": (("plant", "x40"), 1.0, "plant.x40", "unknown key"),
    "t in f": (("plant", "f"), {"2": "a*sin(t)"}, "plant.f.2", "unknown name 't'"),
    "x in d": (("plant", "d"), {"3": "x1"}, "plant.d.3", "unknown name 'x1'"),
    "sandbox: import in f": (("plant", "f"), {"2": "__import__('os')"}, "plant.f.2",
                             "unknown function"),
    "sandbox: attribute in d": (("plant", "d"), {"3": "t.real"}, "plant.d.3",
                                "not allowed"),
    "a parameter named b": (("plant", "params", "b"), 1.0, "plant.params.b", "input gain"),
    "tracking a reference": (("reference",), {"kind": "sinusoid"}, "reference", "regulation"),
    "a table where an expression table belongs": (("plant", "f"), "0.01*sin(x1)", "plant.f",
                                                   "table"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_chain_spec_is_refused_naming_the_key(case, tmp_path, capsys):
    path_in, value, key, words = BAD[case]
    data = _edit(SHORT, path_in, value)
    with pytest.raises(ValueError) as err:
        rd.design(data)
    assert isinstance(err.value, rd.SpecError) and err.value.key == key, str(err.value)
    assert words in str(err.value)
    path = tmp_path / "spec.toml"
    path.write_text(dumps(data))
    code = main(["design", str(path), "--out", str(tmp_path / "out"), "-q"])
    captured = capsys.readouterr()
    assert code == 2
    assert str(err.value) in captured.err
    assert "Traceback" not in captured.err + captured.out
    assert not (tmp_path / "out").exists()


def test_infeasible_growth_bound_exits_1(tmp_path, capsys):
    """kappa_2 far above what (35') can certify for n = 3: no sliding surface, exit 1."""
    data = _edit(SHORT, ("requirements", "kappa"), {"2": 5.0})
    with pytest.raises(rd.DesignError, match=r"no chain design .*\(35\) cannot be met"):
        rd.design(data)
    path = tmp_path / "spec.toml"
    path.write_text(dumps(data))
    assert main(["design", str(path), "--out", str(tmp_path / "o"), "-q"]) == 1
    err = capsys.readouterr().err
    assert "kappa_max" in err and "Traceback" not in err
