"""Small things of the design workflow a user trips on, each checked through the public API.

A typo in a spec key names the key and its closest valid key; a report whose failing checks
are a finding about the paper says so in its verdict; an ensemble verification of a loop
without a name takes its title from its blocks; the comparison figure's TV labels are the
table's numbers and sit clear of the traces; the budgets of a design count work, and a
budget that runs out says what ran, how far it got and how to raise it.
"""

from __future__ import annotations

import re

import control as ct
import numpy as np
import pytest

import robustpi as rp
import robustpi.design as rd
from robustpi.design.budget import Deadline
from robustpi.tuning import Check, Report

FIRST = {"plant": {"kind": "first_order", "rho": "0.5*sin(t)"},
         "requirements": {"rbar": 0.5, "ybar": 0.01},
         "verify": {"t_final": 4.0, "n_points": 201}}


@pytest.mark.parametrize(("table", "typo", "right"), [
    ("plant", "rh0", "rho"),
    ("requirements", "ybr", "ybar"),
    ("verify", "sampels", "samples"),
    ("design", "marginn", "margin"),
])
def test_an_unknown_key_is_named_with_its_closest_valid_key(table, typo, right):
    data = {k: dict(v) for k, v in FIRST.items()}
    data.setdefault(table, {})
    value = data[table].pop(right, 1.0)
    data[table][typo] = value
    with pytest.raises(rd.SpecError, match=rf"key '{table}\.{typo}': unknown key; did you mean "
                       rf"'{right}'\?"):
        rd.DesignSpec.from_dict(data)


def test_a_finding_about_the_paper_says_so_in_its_verdict():
    failing = Report("estimate", [Check("sup |p| <= r_bar", 3.0, 2.7, "<=")])
    assert str(failing).splitlines()[-1] == "overall: FAIL"
    finding = Report("estimate", [Check("sup |p| <= r_bar", 3.0, 2.7, "<=")],
                     finding="the stated r_bar is too small")
    assert str(finding).splitlines()[-1] == (
        "overall: FAIL (a finding about the paper, expected: the stated r_bar is too small)")
    passing = Report("estimate", [Check("sup |p| <= r_bar", 2.0, 2.7, "<=")], finding="x")
    assert str(passing).splitlines()[-1] == "overall: PASS"
    with pytest.raises(ValueError, match="'finding'"):
        Report("estimate", finding=3)


def test_a_verification_title_names_the_loop_not_sys_n():
    g = rp.tuning.design_first_order(0.5, 0.05)
    plant = rp.plants.first_order(lambda y, t, p: p["a"] * np.sin(t),
                                  params={"a": rp.UncertainReal(0.4, range=(0.3, 0.5))})
    loop = rp.interconnect([plant, rp.controllers.robust_pi(g)], inplist=[],
                           outlist=["plant.y", "ctrl.u"], outputs=["y", "u"])
    assert re.fullmatch(r"sys\[\d+\]", loop.name)
    rep = rp.verification.verify(loop, plant.uncertainty, bound=0.2, signal="y", after=5.0,
                                 nsamples=4, timepts=np.linspace(0, 10, 201),
                                 initial_state=[0.1, 0.0], progress=False)
    assert "sys[" not in rep.title and "plant, ctrl" in rep.title, rep.title
    named = rp.interconnect([plant, rp.controllers.robust_pi(g)], inplist=[],
                            outlist=["plant.y", "ctrl.u"], outputs=["y", "u"], name="motor")
    rep = rp.verification.verify(named, plant.uncertainty, bound=0.2, signal="y", after=5.0,
                                 nsamples=4, timepts=np.linspace(0, 10, 201),
                                 initial_state=[0.1, 0.0], progress=False)
    assert rep.title.startswith("Robust verification of motor:")


def test_the_comparison_figure_prints_the_tables_tv_clear_of_the_traces():
    import matplotlib

    matplotlib.use("Agg")
    from robustpi.paper import comparison as cmp

    t = np.linspace(0.0, 10.0, 4001)
    u = np.where(t < 5.0, 1.0, 0.3 * np.sin(40 * t)) + 0.2 * np.sign(np.sin(300 * t)) * (t > 8)
    resp = ct.TimeResponseData(t, np.stack([u, 0.01 * u]), output_labels=["u", "s"],
                               issiso=False)
    case = cmp.Case(key="x", title="synthetic", plant=lambda: None, ref=lambda: None, x0=(),
                    controllers={"lin": (lambda: None, "")}, surface=lambda r: r.y[1],
                    error=lambda r: r.y[1], s_bar=0.01, t_end=10.0, settle=5.0, step=1e-3,
                    notes=[])
    runs = {("lin", s): resp for s in cmp.SETTINGS}
    fig = cmp._figure(case, runs, window=0.5)
    fig.canvas.draw()
    table_tv = cmp._metrics(case, resp)["tv"]
    window_tv = rp.metrics.chattering(t[(t >= 5.0) & (t <= 5.5)], u[(t >= 5.0) & (t <= 5.5)])
    assert f"{table_tv:.3g}" != f"{window_tv:.3g}"  # the window alone would differ
    for ax in fig.axes:
        (text,) = ax.texts
        assert text.get_text() == f"TV {table_tv:.3g}/s"
        box = text.get_window_extent().transformed(ax.transData.inverted())
        (line,) = ax.lines
        assert np.max(line.get_ydata()) < box.y0  # the label sits above every trace
    assert "as in the table" in fig._suptitle.get_text()


def test_the_default_budget_counts_cpu_time_and_a_timeout_says_how_far_it_got():
    spec = rd.DesignSpec.from_dict(FIRST)
    assert spec.verify.time_limit is None and spec.verify.cpu_limit == 120.0
    d = Deadline()
    with d.armed(0.02, "verify.cpu_limit", clock="cpu"):
        assert d.clock == "cpu"
        d.what, d.horizon = "the verification by simulation of 5 plants", 4.0
        end = __import__("time").process_time() + 0.05
        while __import__("time").process_time() < end:  # 50 ms of work
            pass
        with pytest.raises(rd.DesignTimeout) as err:
            d.check(1.25)
    text = str(err.value)
    assert text.startswith("the verification by simulation of 5 plants reached its CPU-time "
                           "budget of 0.02 CPU s (verify.cpu_limit)")
    assert "at simulated t = 1.25 s of t_final = 4 s" in text
    assert "raise verify.cpu_limit" in text and "singular" not in text
    # sleeping is no work: a CPU budget does not run out while the process waits
    d = Deadline()
    with d.armed(0.02, "verify.cpu_limit", clock="cpu"):
        __import__("time").sleep(0.1)
        d.check(0.0)


def test_b_and_rbar_as_expressions_of_the_shared_parameters():
    params = {"K": {"nominal": 0.05, "percent": 10}, "J": [0.8e-3, 1.2e-3]}
    spec = rd.DesignSpec(plant={"kind": "first_order", "rho": "-0.01*(1 + sin(t))/J",
                                "b": "K/J", "params": params},
                         requirements={"rbar": "0.02/J", "ybar": 0.01})
    assert (spec.plant.b_low, spec.plant.b_high) == pytest.approx((0.045 / 1.2e-3,
                                                                   0.055 / 0.8e-3))
    assert spec.rbar == pytest.approx(0.02 / 0.8e-3)  # the sup over the box
    assert spec.lumped_rbar == pytest.approx(0.02 / 0.045)  # J cancels in rbar/b
    assert spec.lumped_rbar < spec.rbar / spec.plant.b_low
    assert rd.DesignSpec.from_dict(spec.to_dict()).to_dict() == spec.to_dict()
    # an interior extreme is found by the samples and widened, and the report says so
    bumpy = spec.replace(requirements={"rbar": "0.02/J*(1.5 - (K - 0.05)**2/2.5e-5)",
                                       "ybar": 0.01})
    assert "interior extreme" in bumpy.bounds_method
    for key, plant, req, match in [
        ("plant.b", {"b": "K - 0.05"}, {}, "positive on the whole parameter box"),
        ("plant.b", {"b": "2"}, {}, "uses no parameter"),
        ("requirements.rbar", {}, {"rbar": "0.005"}, "uses no parameter"),
        ("requirements.rbar", {}, {"rbar": "0.02/L"}, "unknown name 'L'"),
    ]:
        data = spec.to_dict()
        data["plant"] |= plant
        data["requirements"] |= req
        with pytest.raises(rd.SpecError, match=rf"key '{re.escape(key)}': .*{match}"):
            rd.DesignSpec.from_dict(data)
