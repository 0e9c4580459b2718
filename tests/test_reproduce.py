"""``robustpi reproduce``: scheduling, progress (issue 14 item 5) and the examples' run plans."""

from __future__ import annotations

import importlib
import time

import pytest

from robustpi.cli import main
from robustpi.paper._progress import listening, report

cli_main = importlib.import_module("robustpi.cli.main")  # the module (robustpi.cli.main is
# also the name of the entry-point function)

FAKE = '''
"""A fake reproduction that reports progress."""
import time
from robustpi.paper import ExampleResult, PaperComparison
from robustpi.paper._progress import report

_RUN_SECONDS = {seconds}

def run(out_dir):
    for k in range(1, {steps} + 1):
        time.sleep({pause})
        report(k, {steps}, "steps")
    return ExampleResult("{title}", comparisons=[PaperComparison("x", "1", 1.0, True)])
'''


@pytest.fixture
def fake_example(fake_paper):
    """``add(name, seconds=, steps=, pause=)``: a fake reproduction (FAKE) in robustpi.paper."""
    def add(name: str, *, seconds: float, steps: int = 1, pause: float = 0.0) -> None:
        fake_paper(name, FAKE.format(seconds=seconds, steps=steps, pause=pause, title=name))

    return add


def test_report_goes_to_the_listeners_only_while_they_listen():
    seen: list[tuple] = []
    report(1, 2, "ignored")
    with listening(lambda *a: seen.append(("outer", *a))):
        with listening(lambda *a: seen.append(("inner", *a))):
            report(1, 3, "runs")
        report(2, 3, "runs")
        with pytest.raises(RuntimeError), listening(lambda *a: seen.append(("gone", *a))):
            raise RuntimeError("the example failed")
        report(3, 3, "runs")
    report(4, 3, "after")
    assert seen == [("outer", 1, 3, "runs"), ("inner", 1, 3, "runs"),
                    ("outer", 2, 3, "runs"), ("outer", 3, 3, "runs")]


def test_listening_needs_a_callable():
    with pytest.raises(TypeError, match="sink must be callable"), listening(3):
        pass


def test_heartbeat_shows_the_last_progress_of_each_running_example(capsys):
    with cli_main._Heartbeat(quiet=False, every=0.05) as beat:
        beat.start("comparison")
        beat.start("chain6")
        beat.advance("comparison", 3, 75, "runs (cascade: sign SMC (2), 1 kHz)")
        time.sleep(0.3)
        beat.stop("comparison")
        line = beat.line()
    err = capsys.readouterr().err
    assert "waiting for comparison: 3/75 runs (cascade: sign SMC (2), 1 kHz); chain6" in err
    assert "comparison" not in line and "chain6" in line


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_reproduce_shows_each_examples_progress(jobs, tmp_path, fake_example, monkeypatch,
                                                capsys):
    fake_example("zz_slow", seconds=1, steps=4, pause=0.25)
    fake_example("zz_quick", seconds=0)
    monkeypatch.setattr(cli_main, "_BEAT_SECONDS", 0.05)
    code = main(["reproduce", "--out", str(tmp_path), "-j", jobs,
                 "--only", "zz_quick", "zz_slow"])
    err = capsys.readouterr().err
    assert code == 0, err
    steps = [f"zz_slow: {k}/4 steps" for k in range(1, 4)]
    assert sum(s in err for s in steps) >= 2, err  # the heartbeat saw it advance


def test_pool_starts_the_longest_example_first(tmp_path, fake_example, capsys):
    fake_example("zz_a_short", seconds=1)
    fake_example("zz_b_long", seconds=50)
    fake_example("zz_c_middle", seconds=5)
    code = main(["reproduce", "--out", str(tmp_path), "-j", "2",
                 "--only", "zz_a_short", "zz_b_long", "zz_c_middle"])
    captured = capsys.readouterr()
    assert code == 0
    assert "the longest first: zz_b_long, zz_c_middle, zz_a_short" in captured.err
    out = captured.out  # the report keeps paper order (alphabetical here)
    assert out.index("zz_a_short") < out.index("zz_b_long") < out.index("zz_c_middle")


def test_every_paper_module_states_its_run_time():
    for name in cli_main.discover_examples():
        assert cli_main._expected_seconds(name) > 0, name


def test_comparison_runs_every_case_once_case_by_case_longest_first():
    from robustpi.paper import comparison

    cases = comparison.cases()
    jobs = comparison._jobs(cases)
    expected = {(key, lab, st) for key, case in cases.items() for lab in case.controllers
                for st in comparison.settings_of(lab)}
    assert len(jobs) == len(expected) and set(jobs) == expected
    keys = [job[0] for job in jobs]
    blocks = [k for i, k in enumerate(keys) if i == 0 or keys[i - 1] != k]
    assert sorted(blocks) == sorted(cases)  # each case's runs are queued together
    for key in cases:
        costs = [comparison._cost(cases[key], lab, st) for k, lab, st in jobs if k == key]
        assert costs == sorted(costs, reverse=True)
    # the sign-based continuous runs (fixed step h) cost more than the smooth adaptive ones
    fo = cases["first_order"]
    assert comparison._cost(fo, "sign SMC (2)", "continuous") > \
        comparison._cost(fo, "linear PI", "continuous")


def test_cascade_searches_lam_once_and_hands_out_copies():
    from robustpi.paper import cascade

    first = cascade.design()
    hits = cascade._searched_lambdas.cache_info().hits
    lams = first.lams.copy()
    first.lams[0] = 99.0
    again = cascade.design(d1_bar=0.0)
    assert cascade._searched_lambdas.cache_info().hits == hits + 1
    assert again.lams.tolist() == lams.tolist()
    with pytest.raises(ValueError, match="kappa"):
        cascade.design(kappa=float("nan"))
