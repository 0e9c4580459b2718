"""Rich display in Jupyter (issue 7): block summaries, sigmoid/gamma/gains/report HTML."""

from __future__ import annotations

import html.parser

import control as ct
import loops
import numpy as np
import pytest

import robustpi as rp
from robustpi.paper import example1

GAINS = example1.GAINS


class _Checker(html.parser.HTMLParser):
    """Collects text and checks that every opened tag is closed in order."""

    VOID = {"br", "img", "meta", "hr"}

    def __init__(self) -> None:
        super().__init__()
        self.stack: list[str] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        if tag not in self.VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        assert self.stack and self.stack[-1] == tag, f"</{tag}> closes {self.stack[-1:]}"
        self.stack.pop()

    def handle_data(self, data):
        self.text.append(data)


def well_formed_text(markup: str) -> str:
    checker = _Checker()
    checker.feed(markup)
    checker.close()
    assert checker.stack == [], f"unclosed tags {checker.stack}"
    return " ".join(checker.text)


def loop():
    return loops.first_order_loop(lambda y, t, p: p["a"] * np.sin(t),
                                  params={"a": rp.UncertainReal(0.5, plusminus=0.1)},
                                  name="loop")


def test_describe_block_lists_signals_params_and_gains():
    summary = rp.display.describe(rp.controllers.robust_pi(GAINS, reference=True))
    assert summary.inputs == ["y", "r", "dr"] and summary.outputs == ["u"]
    assert summary.states == ["z"]
    assert summary.params["ctrl.kp"] == 3.0 and summary.gains is GAINS
    text = str(summary)
    assert "inputs:  y, r, dr" in text and "ctrl.M2" in text and "RobustPIGains(kp=3" in text
    page = well_formed_text(summary._repr_html_())
    assert "ctrl.kappa" in page and "gains" in page


def test_describe_interconnection_shows_blocks_and_uncertain_ranges():
    summary = rp.display.describe(loop())
    assert [s.name for s in summary.subsystems] == ["plant", "ctrl"]
    assert summary.uncertain == {"plant.a": (0.4, 0.6)}
    text = str(summary)
    assert "block plant: u -> y" in text and "block ctrl: y -> u" in text
    assert "plant.a     0.5  uncertain in [0.4, 0.6]" in text
    page = well_formed_text(summary._repr_html_())
    assert "[0.4, 0.6]" in page


def test_describe_escapes_html():
    sys = ct.nlsys(lambda t, x, u, p: -x, None, inputs=["<u>"], outputs=["y&"], states=1,
                   name="<b>")
    markup = rp.display.describe(sys)._repr_html_()
    assert "<b>" not in markup.replace("<b>NonlinearIOSystem", "")
    assert "&lt;u&gt;" in markup and "y&amp;" in markup


def test_describe_rejects_non_systems():
    with pytest.raises(ValueError, match="parameter 'sys'"):
        rp.display.describe(GAINS)


@pytest.mark.parametrize("alpha", [rp.ARCTAN, rp.TANH, rp.ALGEBRAIC])
def test_sigmoid_html_shows_sup_and_values(alpha):
    text = well_formed_text(alpha._repr_html_())
    assert f"{alpha.sup:.6g}" in text
    assert f"alpha(1) = {float(alpha(1.0)):.4g}" in text


def test_gamma_html_shows_formula_sup_and_slope():
    bounded = rp.Gamma(rp.TANH, 4.0, 0.0, 0.5)
    text = well_formed_text(bounded._repr_html_())
    assert "tanh(s)" in text and "2" in text  # sup = 1 * 4^0.5
    assert f"{bounded.sup:.6g}" in text and "gamma'(0)" in text
    assert f"{float(bounded.derivative(0.0)):.6g}" in text
    assert "inf" in well_formed_text(GAINS.gamma._repr_html_())


def test_gains_and_reports_render_with_pass_fail_marks():
    assert "k = kd/kp = 0.3333" in well_formed_text(GAINS._repr_html_())
    good = rp.tuning.check_conditions(GAINS, 1.5)._repr_html_()
    bad = rp.tuning.check_conditions(GAINS, 2.0)._repr_html_()
    well_formed_text(good)
    well_formed_text(bad)
    assert "&#10004; pass" in good and "&#10008; fail" not in good
    assert bad.count("&#10008; fail") == 1  # (14b) fails at r_bar = 2


def test_describe_a_design_summarises_its_loop():
    import robustpi.design as rd

    d = rd.design({"plant": {"kind": "first_order", "rho": "a*sin(t)",
                             "params": {"a": [0.1, 0.3]}},
                   "requirements": {"rbar": 0.3, "ybar": 0.01}})
    summary = rp.display.describe(d)
    assert summary.name == "design" and [s.name for s in summary.subsystems] == ["plant", "ctrl"]
    assert summary.uncertain == {"plant.a": (0.1, 0.3)}
