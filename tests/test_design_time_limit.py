"""The wall-clock budget covers the design step too, and its timeout names where it came from
(tested on an injected clock, so the load of the machine does not matter).

``robustpi design SPEC --time-limit S`` arms one budget over the design (the sliding-surface
search of :func:`robustpi.tuning.design_lambdas`, seconds for a chain of order 14 to 20) and
the verification; ``rd.design(spec, time_limit=S)`` bounds the design step from Python; the
spec's ``verify.time_limit`` is the default. Each :class:`~robustpi.design.DesignTimeout`
names its source: ``--time-limit``, ``time_limit=`` or ``verify.time_limit``.

Measured (2 cores, quiet machine): the n = 20 spec below takes about 4 s to design
(design_lambdas) and about 30 s in all with its full verification; with ``--time-limit 1``
the command ends after about 1.0 s of work.
"""

from __future__ import annotations

import copy
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi.design as rd
from robustpi import tuning
from robustpi.cli.design import run_design
from robustpi.cli.main import main
from robustpi.design.budget import Deadline
from robustpi.design.tomlio import dumps, read_toml

ROOT = Path(__file__).resolve().parents[1]
OVERSHOOT = 0.75
"""Seconds a timed-out command may run past its limit, on the injected clock (the checks run
every ~0.4 ms of the search and at every right-hand-side evaluation; the rest is unwinding)."""


class InjectedClock:
    """The budget's wall clock in these tests: CPU seconds of this process plus the time a test
    injects with :meth:`advance`. A limit then measures the work done, and a loaded machine
    can neither trip it early nor stretch a command past it; the real wall clock is
    :func:`time.monotonic` (``Deadline._CLOCKS``)."""

    def __init__(self) -> None:
        self.offset = 0.0

    def __call__(self) -> float:
        return time.process_time() + self.offset

    def advance(self, seconds: float) -> None:
        self.offset += seconds


CLOCK = InjectedClock()


@pytest.fixture(autouse=True)
def injected_wall_clock(monkeypatch: pytest.MonkeyPatch) -> InjectedClock:
    monkeypatch.setattr(Deadline, "_CLOCKS", {**Deadline._CLOCKS, "wall": CLOCK})
    return CLOCK


def chain_spec(n: int, *, hang: bool = False) -> dict[str, Any]:
    """examples/specs/chain6.toml at order ``n``: the matched terms at level n, the
    mismatched growth bounds of levels 2 and 4 made feasible for that order (the certified
    kappa falls by ~4.4 per order), a short verification; ``hang``: d_n = 0.3 sin(1e9 t),
    which the solver crawls through."""
    data = read_toml(ROOT / "examples" / "specs" / "chain6.toml")
    plant, req = data["plant"], data["requirements"]
    if n < 5:
        raise ValueError("levels 2 and 4 are mismatched: n >= 5")
    plant["n"] = n
    for i in range(1, max(n, 6) + 1):
        if i > n:
            del plant[f"x{i}0"]
        else:
            plant.setdefault(f"x{i}0", 0.0)
    tiny = 1e-14  # feasible up to n = 20: (35') certifies ||kappa|| < ~5e-13 there
    plant["f"] = {"2": plant["f"]["2"], "4": plant["f"]["4"], str(n): plant["f"]["6"]}
    plant["d"] = {"3": plant["d"]["3"],
                  str(n): "0.3*sin(1e9*t)" if hang else plant["d"]["6"]}
    plant["params"]["k2"] = plant["params"]["k4"] = [-tiny, tiny]
    req["kappa"] = {"2": tiny, "4": tiny, str(n): req["kappa"]["6"]}
    req["d_bar"] = {"3": req["d_bar"]["3"], str(n): req["d_bar"]["6"]}
    data["verify"] = {"t_final": 4.0, "after": 2.0, "n_points": 81, "samples": 0}
    return data


def _write(tmp_path: Path, data: dict[str, Any], name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(dumps(data), encoding="utf-8")
    return path


def _cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, float]:
    """Run the CLI in-process; the elapsed time is read on the injected clock."""
    start = CLOCK()
    code = main(argv)
    elapsed = CLOCK() - start
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    return code, err, elapsed


# --- the design step is inside the budget ---------------------------------------------------

def test_cli_time_limit_stops_the_n20_design_and_names_the_option(tmp_path, capsys):
    path = _write(tmp_path, chain_spec(20))
    code, err, elapsed = _cli(["design", str(path), "--out", str(tmp_path / "o"), "-q",
                               "--time-limit", "1"], capsys)
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1, err
    assert "wall-clock time limit of 1 s (--time-limit)" in err, err
    assert "design_lambdas" in err and "controller.lams" in err, err  # where, and the way out
    assert "verify.time_limit" not in err and "run with --debug" not in err, err
    # the unbounded design alone takes ~4 s (~30 s with the verification)
    assert elapsed < 1.0 + OVERSHOOT, f"{elapsed:.2f} s"
    print(f"\nn = 20, --time-limit 1: exit 1 after {elapsed:.2f} s")


def test_python_time_limit_stops_the_design_and_names_the_keyword():
    spec = rd.DesignSpec.from_dict(chain_spec(20))
    start = CLOCK()
    with pytest.raises(rd.DesignTimeout,
                       match=r"wall-clock time limit of 0\.5 s \(time_limit=\)") as exc:
        rd.design(spec, time_limit=0.5)
    elapsed = CLOCK() - start
    # a DesignTimeout as it is, not wrapped into design_chain's "no chain design" DesignError
    assert type(exc.value) is rd.DesignTimeout and "no chain design" not in str(exc.value)
    assert elapsed < 0.5 + OVERSHOOT, f"{elapsed:.2f} s"


def test_spec_limit_bounds_the_cli_design_and_names_the_key(tmp_path, capsys):
    data = chain_spec(20)
    data["verify"]["time_limit"] = 1.0
    path = _write(tmp_path, data)
    code, err, elapsed = _cli(["design", str(path), "--out", str(tmp_path / "o"), "-q"], capsys)
    assert code == 1 and len(err.strip().splitlines()) == 1, err
    assert "wall-clock time limit of 1 s (verify.time_limit)" in err, err
    assert "--time-limit" not in err, err
    assert elapsed < 1.0 + OVERSHOOT, f"{elapsed:.2f} s"


def test_one_budget_over_design_and_verification(tmp_path, capsys, monkeypatch):
    """A design step made to take 1.5 s (its own work topped up to 1.5 s on the injected
    clock, so neither the machine's speed nor its load matters while the search takes less
    than the limit) and a verification that hangs: with --time-limit 3 the command ends at
    ~3 s in the simulation (a fresh 3 s for the verification would end at >= 4.5 s)."""
    import robustpi.design.result as result

    real = result.chain_surface

    def slow(*args: Any, **kwargs: Any) -> Any:
        start = CLOCK()
        out = real(*args, **kwargs)
        CLOCK.advance(max(0.0, 1.5 - (CLOCK() - start)))
        return out

    monkeypatch.setattr(result, "chain_surface", slow)
    path = _write(tmp_path, chain_spec(5, hang=True))
    code, err, elapsed = _cli(["design", str(path), "--out", str(tmp_path / "o"), "-q",
                               "--time-limit", "3"], capsys)
    assert code == 1 and len(err.strip().splitlines()) == 1, err
    assert "plants reached its wall-clock time limit of 3 s (--time-limit)" in err, err
    assert 3.0 <= elapsed < 3.0 + OVERSHOOT, f"{elapsed:.2f} s"


def test_the_default_budget_counts_work_and_names_cpu_limit(tmp_path, capsys):
    """No wall-clock limit unless asked for: the spec's verify.cpu_limit (CPU seconds of the
    process) stops a verification that crawls, and the message says what ran, how far it got
    and which limit to raise, without guessing a cause."""
    data = {"plant": {"kind": "first_order", "rho": "0.3*sin(1e9*t)"},
            "requirements": {"rbar": 0.3, "ybar": 0.01},
            "verify": {"t_final": 4.0, "n_points": 81, "cpu_limit": 1.0}}
    path = _write(tmp_path, data)
    code, err, _ = _cli(["design", str(path), "--out", str(tmp_path / "o"), "-q"], capsys)
    assert code == 1 and len(err.strip().splitlines()) == 1, err
    assert "reached its CPU-time budget of 1 CPU s (verify.cpu_limit)" in err, err
    assert "of t_final = 4 s" in err and "raise verify.cpu_limit" in err, err
    assert "singular" not in err and "wall-clock" not in err, err
    code, err, _ = _cli(["design", str(path), "--out", str(tmp_path / "o"), "-q",
                         "--cpu-limit", "0.5"], capsys)
    assert code == 1 and "CPU-time budget of 0.5 CPU s (--cpu-limit)" in err, err


def test_spec_limit_of_the_verification_from_python_names_the_key():
    data = chain_spec(5, hang=True)
    data["verify"]["time_limit"] = 0.5
    d = rd.design(data)
    start = CLOCK()
    with pytest.raises(rd.DesignTimeout, match=r"0\.5 s \(verify\.time_limit\)"):
        d.verify(progress=False)
    assert CLOCK() - start < 0.5 + OVERSHOOT
    with pytest.raises(rd.DesignTimeout, match=r"0\.4 s \(time_limit=\)"):
        d.verify(progress=False, time_limit=0.4)
    assert d._deadline.expires is None  # disarmed: the design stays usable


# --- a generous limit changes nothing ---------------------------------------------------------

def test_a_generous_limit_gives_the_results_of_no_limit(tmp_path, capsys):
    data = chain_spec(6)
    free = rd.design(data)
    timed = rd.design(data, time_limit=600)
    assert timed.gains == free.gains
    assert np.array_equal(timed.surface.lams, free.surface.lams)
    assert timed.surface.rho_l == free.surface.rho_l
    assert timed.verify(progress=False, time_limit=600).summary() == (
        free.verify(progress=False).summary())
    path = _write(tmp_path, data)
    texts = []
    for extra in ([], ["--time-limit", "600"]):
        out = tmp_path / f"o{len(extra)}"
        code, err, _ = _cli(["design", str(path), "--out", str(out), "-q", *extra], capsys)
        assert code == 0, err
        texts.append([(out / name).read_text(encoding="utf-8")
                      for name in ("design.toml", "spec.md")])
    assert texts[0] == texts[1]
    assert "[checks.verification]" in texts[0][0]  # the verification ran and is recorded


def test_the_search_hook_does_not_change_the_search():
    kappa = np.array([0.0, 1e-3, 0.0, 1e-3, 0.0])
    calls: list[int] = []
    plain = tuning.design_lambdas(kappa, n=6)
    hooked = tuning.design_lambdas(kappa, n=6, check=lambda: calls.append(1))
    chain = tuning.design_chain(6, np.append(kappa, 0.0), np.full(6, 0.01), sigma_bar=0.01,
                                check=lambda: calls.append(2))  # design_chain passes it on
    assert np.array_equal(plain, hooked) and np.array_equal(plain, chain.lams)
    assert calls.count(1) > 100 and calls.count(2) == calls.count(1)


def test_the_check_stops_the_search_and_leaves_nothing_behind():
    class Stop(Exception):
        pass

    def stop() -> None:
        raise Stop

    with pytest.raises(Stop):
        tuning.design_lambdas(0.02, check=stop)
    with pytest.raises(Stop):
        tuning.design_chain(4, [0.02, 0.02, 0.02, 0.0], [0.01] * 4, sigma_bar=0.01,
                            check=stop)
    tuning.design_lambdas(0.02)  # no hook is left set by the stopped searches
    with pytest.raises(ValueError, match="parameter 'check'"):
        tuning.design_lambdas(0.02, check=1.0)
    with pytest.raises(ValueError, match="parameter 'check'"):
        tuning.design_chain(4, [0.02] * 4, [0.01] * 4, sigma_bar=0.01, lams=[1.0, 3.0, 3.0],
                            check="stop")


# --- the Deadline: budgets nest ----------------------------------------------------------------

def test_an_inner_budget_cannot_outlast_the_enclosing_one():
    d = Deadline()
    with d.armed(5.0, "--time-limit"):
        outer = d.expires
        with d.armed(60.0, "verify.time_limit"):
            assert (d.expires, d.key, d.limit) == (outer, "--time-limit", 5.0)
        with d.armed(0.5, "time_limit="):
            assert d.key == "time_limit=" and d.expires < outer
        assert (d.expires, d.key) == (outer, "--time-limit")
    assert d.expires is None and not d.active


def test_an_expired_inner_budget_names_itself_and_restores_the_outer():
    d = Deadline()
    with d.armed(60.0, "--time-limit"):
        with pytest.raises(rd.DesignTimeout, match=r"0\.01 s \(time_limit=\)"), \
                d.armed(0.01, "time_limit="):
            CLOCK.advance(0.03)
            d.check(1.5)
        assert d.active and d.key == "--time-limit"
        d.check(0.0)  # the outer budget has time left


@settings(max_examples=25, deadline=None)
@given(st.one_of(st.sampled_from([0, -1.0, 0.0, math.nan, math.inf, -math.inf, 1e9, True,
                                  "1", None, [1.0], 10**400]),
                 st.floats(max_value=0.0), st.floats(min_value=86400.5)))
def test_a_bad_time_limit_is_refused_by_name(value):
    if value is None:  # None is "no limit" for design(); run_design must refuse others only
        return
    spec = rd.DesignSpec(plant={"kind": "first_order", "rho": "0.5*sin(t)"},
                         requirements={"rbar": 0.5, "ybar": 0.01})
    with pytest.raises(rd.SpecError, match="key 'time_limit'"):
        rd.design(spec, time_limit=value)
    with pytest.raises(rd.SpecError, match="key 'time_limit'"):
        run_design(spec, "unused", show_progress=False, time_limit=value)
    with pytest.raises(rd.SpecError, match="key 'time_limit'"):
        rd.design(spec).verify(time_limit=value)


def test_the_deadline_pickles_disarmed():
    import pickle

    d = Deadline()
    with d.armed(30.0, "--time-limit"):
        copy_ = pickle.loads(pickle.dumps(d))
    assert copy_.expires is None and copy_.key == "" and not copy_.active
    assert copy.copy(d).expires is None


# --- robustpi.paper.chain6 searches its surface once -------------------------------------------

def test_chain6_certified_supremum_is_that_of_its_designed_lams():
    """chain6 reports the largest kappa (35') certifies for n = 6 from its designed lams: the
    search's objective does not depend on the per-level kappa, so a search at kappa = 0 (what
    it ran before) finds the same lams, bit for bit."""
    from robustpi.paper import chain6

    des = chain6.design()
    zero = np.zeros(chain6.N - 1)
    assert np.array_equal(tuning.design_lambdas(zero, n=chain6.N), des.lams)
    assert str(tuning.lyapunov_check(des.lams, zero)) == str(
        tuning.lyapunov_check(tuning.design_lambdas(zero, n=chain6.N), zero))
