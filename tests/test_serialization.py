"""Saving and loading (issue 14 item 2): gains, Gamma, sigmoids, specs and designs
round-trip exactly through to_dict/from_dict, TOML and pickle."""

from __future__ import annotations

import json
import math
import pickle
import sys
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp
import robustpi.design as rd
from robustpi.design.tomlio import dumps, loads
from robustpi.nonlinearities import SIGMOIDS, Sigmoid

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
SPECS = sorted((ROOT / "examples" / "specs").glob("*.toml"))

positive = st.floats(1e-6, 1e6, allow_nan=False, allow_infinity=False)


@st.composite
def gains_st(draw):
    gamma = rp.Gamma(draw(st.sampled_from(list(SIGMOIDS.values()))), draw(positive),
                     draw(st.floats(0, 1e3)), draw(st.floats(0.01, 3)))
    return rp.RobustPIGains(draw(positive), draw(positive), draw(positive), draw(positive),
                            draw(positive), gamma)


def test_sigmoids_pickle_by_name():
    for name, alpha in SIGMOIDS.items():
        data = pickle.dumps(alpha)
        assert name.encode() in data and len(data) < 120
        assert pickle.loads(data) is alpha
        assert rp.nonlinearities.sigmoid(name) is alpha
        assert Sigmoid.from_dict(alpha.to_dict()) is alpha
        assert loads(dumps({"a": alpha.to_dict()}))["a"] == name


def test_an_unregistered_sigmoid_pickles_its_functions_or_says_why():
    custom = Sigmoid("mine", np.tanh, np.arctanh, np.cos, 1.0)  # picklable functions
    back = pickle.loads(pickle.dumps(custom))
    assert back.name == "mine" and back(0.5) == np.tanh(0.5)
    with pytest.raises(ValueError, match="not registered"):
        custom.to_dict()
    lam = Sigmoid("lam", lambda x: x, lambda v: v, lambda x: 1.0, 1.0)
    with pytest.raises((pickle.PicklingError, AttributeError)):
        pickle.dumps(lam)


@settings(max_examples=60, deadline=None)
@given(gains_st())
def test_gains_round_trip_exactly(gains):
    d = gains.to_dict()
    assert rp.RobustPIGains.from_dict(d) == gains
    assert rp.RobustPIGains.from_dict(json.loads(json.dumps(d))) == gains
    assert rp.RobustPIGains.from_dict(tomllib.loads(dumps({"gains": d}))["gains"]) == gains
    back = pickle.loads(pickle.dumps(gains))
    assert back == gains and back.gamma.alpha is gains.gamma.alpha
    assert rp.Gamma.from_dict(gains.gamma.to_dict()) == gains.gamma


def _bound(gains: rp.RobustPIGains) -> float:
    return rp.tuning.ultimate_bound(gains, 1.5)


def test_gains_travel_to_a_process_pool():
    g = rp.RobustPIGains(3, 1, 50, 3, 2, rp.Gamma(rp.ALGEBRAIC, 1, 1, 0.5))
    with ProcessPoolExecutor(1) as pool:
        assert pool.submit(_bound, g).result() == _bound(g)


@pytest.mark.parametrize("bad, key", [
    ({"kp": 3, "kd": 1, "L": 50, "M1": 3, "M2": 2}, "gamma"),
    ({"kp": -3, "kd": 1, "L": 50, "M1": 3, "M2": 2, "gamma": {"alpha": "tanh", "beta0": 1}},
     "kp"),
    ({"kp": 3, "kd": 1, "L": 50, "M1": 3, "M2": 2, "gamma": {"alpha": "relu", "beta0": 1}},
     "alpha"),
    ({"kp": 3, "kd": 1, "L": 50, "M1": 3, "M2": 2, "Q": 1, "gamma": {}}, "Q"),
])
def test_gains_from_bad_dicts_name_the_key(bad, key):
    with pytest.raises(ValueError, match=f"'{key}'|'gamma.{key}'"):
        rp.RobustPIGains.from_dict(bad)


toml_scalar = st.one_of(
    st.text(max_size=20), st.booleans(), st.integers(-(2**63), 2**63 - 1),
    st.floats(allow_nan=False), st.just(math.inf), st.just(-math.inf),
)


@settings(max_examples=80, deadline=None)
@given(st.dictionaries(st.text(min_size=1, max_size=8), st.one_of(
    toml_scalar, st.lists(st.floats(allow_nan=False), max_size=4),
    st.dictionaries(st.text(min_size=1, max_size=5), toml_scalar, max_size=3)), max_size=5))
def test_toml_writer_round_trips(data):
    assert loads(dumps({"t": data}))["t"] == data


def test_toml_writer_writes_nan():
    assert math.isnan(loads(dumps({"x": math.nan}))["x"])


@pytest.mark.parametrize("path", SPECS, ids=[p.stem for p in SPECS])
def test_shipped_specs_round_trip(path):
    spec = rd.DesignSpec.from_toml(path)
    again = rd.DesignSpec.from_dict(spec.to_dict())
    assert again == spec and again.to_dict() == spec.to_dict()
    assert rd.DesignSpec.from_dict(loads(spec.to_toml())).to_dict() == spec.to_dict()
    back = pickle.loads(pickle.dumps(spec))
    assert back.to_dict() == spec.to_dict()
    expr = back.plant.expressions
    assert expr, f"{path.name}: no plant expressions"
    assert {k: e.text for k, e in expr.items()} == \
        {k: e.text for k, e in spec.plant.expressions.items()}


TINY = {
    "title": "tiny",
    "plant": {"kind": "first_order", "rho": "a*sin(t) + 0.2", "y0": 0.1,
              "params": {"a": [0.2, 0.4]}},
    "reference": {"kind": "step", "amplitude": 0.5, "t0": 0.5, "rise": 0.5},
    "requirements": {"rbar": 0.7, "ybar": 0.02},
    "verify": {"t_final": 3.0, "after": 2.0, "n_points": 151, "samples": 2},
}


def test_design_saves_loads_and_pickles(tmp_path):
    d = rd.design(TINY)
    ver = d.verify(progress=False)
    assert ver.ok
    path = d.save(tmp_path / "design.toml")
    text = path.read_text()
    assert f'version = "{rp.__version__}"' in text and "[checks]" in text
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a passing design loads without a warning
        back = rd.load(path)
    assert back.gains == d.gains and back.spec == d.spec
    assert back.provenance["version"] == rp.__version__
    assert [c.ok for c in back.check().checks] == [c.ok for c in d.check().checks]
    assert loads(text)["checks"]["verification"]["ok"] is True
    # pickled with its loop dropped; the loop is rebuilt and simulates the same
    clone = pickle.loads(pickle.dumps(d))
    assert clone.gains == d.gains and clone._loop is None
    again = clone.verify(progress=False)
    np.testing.assert_array_equal(again.runs[0]["s"], ver.runs[0]["s"])


def test_loading_a_design_whose_checks_fail_warns_or_raises(tmp_path):
    d = rd.design(TINY)
    data = d.to_dict()
    data["gains"]["M2"] = 0.5 * data["gains"]["M2"]  # (14b) fails with this M2
    path = tmp_path / "tampered.toml"
    path.write_text(dumps(data))
    with pytest.warns(rd.DesignCheckWarning, match=r"\(14b\).*passed when saved and fails now"):
        back = rd.load(path)
    assert not back.check().ok and back.gains.M2 == data["gains"]["M2"]
    with pytest.raises(rd.DesignError, match="14b"):
        rd.load(path, strict=True)
    data = d.to_dict()
    data["checks"]["verification"] = {"ok": False}
    path.write_text(dumps(data))
    with pytest.warns(rd.DesignCheckWarning, match="verification by simulation failed"):
        rd.load(path)


@pytest.mark.parametrize("edit, key", [
    (lambda d: d.pop("gains"), "gains"),
    (lambda d: d["robustpi"].update(format=99), "robustpi.format"),
    (lambda d: d["spec"]["design"].update(kp=-1) if "design" in d["spec"]
     else d["spec"].update(design={"kp": -1}), "design.kp"),
    (lambda d: d.update(extra=1), "extra"),
])
def test_malformed_saved_designs_name_the_key(edit, key, tmp_path):
    data = rd.design(TINY).to_dict()
    edit(data)
    path = tmp_path / "bad.toml"
    path.write_text(dumps(data))
    with pytest.raises(rd.SpecError) as err:
        rd.load(path)
    assert err.value.key == key


def test_cascade_design_saves_its_surface(tmp_path):
    spec = rd.DesignSpec.from_toml(ROOT / "examples" / "specs" / "cascade.toml")
    d = rd.design(spec)
    back = rd.load(d.save(tmp_path / "c.toml"))
    np.testing.assert_array_equal(back.surface.lams, d.surface.lams)
    assert back.surface.rho_l == d.surface.rho_l
    assert back.check().ok
