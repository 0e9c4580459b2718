"""Reports read by attribute as well as by label (robustpi.records.Report)."""

from __future__ import annotations

import pickle

import pytest
from hypothesis import given
from hypothesis import strategies as st

import robustpi as rp
from robustpi.paper import example1
from robustpi.records import Check, Report


def _gains() -> rp.RobustPIGains:
    return example1.GAINS


def _reports() -> list[Report]:
    g = _gains()
    return [rp.tuning.check_conditions(g, 1.5), rp.tuning.lyapunov_check([0.84, 1.91, 1.61], 0.02),
            rp.tuning.sampling_check(g, 1e-3, (1.0, 1.0)), rp.tuning.check_twisting(2.4, 1.2, 1.0)]


@pytest.mark.parametrize("rep", _reports(), ids=lambda r: r.title[:30])
def test_every_attribute_reads_the_value_of_its_label(rep):
    assert rep.names, "a design report has values to read"
    for name, label in rep.names.items():
        assert name.isidentifier()
        assert getattr(rep, name) is rep[label]
        assert name in dir(rep)


def test_the_paper_s_bounds_by_name():
    g = _gains()
    cond = rp.tuning.check_conditions(g, 1.5)
    assert cond.y_bar == cond["y_bar (16)"] == rp.tuning.ultimate_bound(g, 1.5)
    lyap = rp.tuning.lyapunov_check([0.84, 1.91, 1.61], 0.02)
    # the exact label wins over a longer one that reads the same ("kappa_max (35')")
    assert lyap.kappa_max == lyap["kappa_max"] != lyap["kappa_max (35')"]


def test_an_unknown_or_shared_name_raises_attribute_error_listing_the_values():
    rep = Report("r", [], {"bound (explicit)": 1.0, "bound (implicit)": 2.0, "x [s]": 3.0,
                           "ok": "a label, not the verdict"})
    assert rep.names == {"x": "x [s]"} and rep.ok is True
    with pytest.raises(AttributeError, match=r"'bound'.*bound \(explicit\)"):
        _ = rep.bound
    assert not hasattr(rep, "missing")
    assert pickle.loads(pickle.dumps(rep)).x == 3.0


@given(st.dictionaries(st.text(min_size=1, max_size=12), st.floats(allow_nan=False), max_size=6))
def test_names_map_to_labels_one_to_one(values):
    rep = Report("r", [Check("a > b", 2.0, 1.0)], dict(values))
    names = rep.names
    assert len(set(names.values())) == len(names)
    for name, label in names.items():
        assert label in values and getattr(rep, name) == values[label]
