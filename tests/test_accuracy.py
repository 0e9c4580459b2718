"""The engine's accuracy as stated per loop, its outputs, and its memory.

* The figures of docs/guide/engine.md's accuracy table (benchmarks/results/accuracy.json,
  written by benchmarks/accuracy.py): every loop's agreement (a) between the per-sample BDF
  and scipy's BDF on each sample alone, (b) between the numba kernel and the lock-step
  fallback, (c) between an ensemble and single runs, re-measured here and held to the
  stated figure with a margin (two loops in the quick subset, every loop in the slow one).
* The outputs recorded while solving are the per-time evaluation of the outputs at the
  recorded states, on every shipped continuous loop.
* An ensemble that keeps its traces peaks at about its result (tracemalloc).
"""

from __future__ import annotations

import importlib.util
import json
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

import robustpi as rp
from robustpi.ensemble import StackedSystem, driver

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"
DOCS = Path(__file__).resolve().parents[1] / "docs" / "guide" / "engine.md"


def _bench(name: str):
    spec = importlib.util.spec_from_file_location(f"_bench_{name}", BENCH / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def accuracy():
    return _bench("accuracy")


@pytest.fixture(scope="module")
def stated():
    results = json.loads((BENCH / "results" / "accuracy.json").read_text())
    return results, {r["loop"]: r for r in results["rows"]}


@pytest.fixture(scope="module")
def shipped():
    from shipped_loops import shipped_loops

    return shipped_loops()


MARGIN = 3.0
"""A re-measured figure may exceed the stated one by this factor (another machine's libm,
BLAS and numba may round differently, and move a step decision)."""
FLOOR = 1e-14
"""Figures at or below this (the round-off of states of order one) are held to it."""
QUICK = ("example1", "comparison first_order robust PI (13) explicit")


def _hold(accuracy, stated, shipped, name: str) -> None:
    results, rows = stated
    sys_, x0 = shipped[name]
    got = accuracy.summary(accuracy.measure(name, sys_, x0, results["n"]))
    want = rows[name]
    assert got["kind"] == want["kind"], name
    for key in ("vs scipy BDF", "vs lock step", "vs single"):
        assert (key in got) == (key in want), (name, key)
        if key in got:
            for stat in ("max", "median"):
                bound = max(MARGIN * want[key][stat], FLOOR)
                assert got[key][stat] <= bound, (name, key, stat, got[key][stat], bound)


@pytest.mark.parametrize("name", QUICK)
def test_stated_accuracy_quick(accuracy, stated, shipped, name):
    """Example 1 (per-sample BDF: round-off against scipy's BDF alone and single runs,
    tolerance level against the lock-step stack) and a sampled-data loop (identical)."""
    _hold(accuracy, stated, shipped, name)


def test_stated_accuracy_every_loop(accuracy, stated, shipped):
    """Every shipped loop holds its row of the table, and the table covers every loop."""
    assert set(stated[1]) == set(shipped)
    for name in shipped:
        if name not in QUICK:
            _hold(accuracy, stated, shipped, name)


def test_the_docs_table_is_the_results_file(accuracy, stated):
    """docs/guide/engine.md's accuracy table is rendered from the results file, never retyped;
    the classes it names follow the figures (round-off where every figure is below 1e-9)."""
    text = DOCS.read_text(encoding="utf-8")
    assert "<!-- table: accuracy -->" in text
    assert accuracy.table(stated[0]["rows"]) in text
    tables = _bench("tables")
    assert tables.rewrite(text) == text, "stale table: run python benchmarks/tables.py"
    for row in stated[0]["rows"]:
        worst = max(row[k]["max"] for k in ("vs scipy BDF", "vs single") if k in row)
        assert accuracy.level(row) == ("round-off" if worst < 1e-9 else "tolerance")


def _continuous(shipped):
    return {k: v for k, v in shipped.items() if not StackedSystem(v[0]).hybrid}


@pytest.mark.parametrize("columns", [driver.OUTPUT_COLUMNS, 1])
def test_outputs_recorded_while_solving_are_the_per_time_evaluation(shipped, monkeypatch,
                                                                    columns):
    """On every shipped continuous loop, single runs and ensembles, outputs evaluated in blocks
    of output times (or one time per call) as the solve passes them: the outputs at each
    output time of the states recorded there, to 1e-12."""
    monkeypatch.setattr(driver, "OUTPUT_COLUMNS", columns)
    t = np.linspace(0.0, 2.0, 41)
    loops = _continuous(shipped)
    assert len(loops) > 20
    for name, (sys_, x0) in loops.items():
        eng = StackedSystem(sys_)
        fixed = rp.simulation.is_discontinuous(eng)
        opts = {"method": "RK4", "step": 1e-3} if fixed else {}
        X0 = x0[:, None] * np.array([0.8, 1.0, 1.2])
        for X, N in ((X0, 3), (x0, 1)):
            resp = rp.simulate(sys_, t, initial_state=X, progress=False, **opts)
            states = np.asarray(resp.x).reshape(eng.nstates, N, t.size)
            outputs = np.asarray(resp.y).reshape(eng.noutputs, N, t.size)
            bound = eng.bind({}, N)
            for j in range(t.size):
                ref = bound.outputs(float(t[j]), states[:, :, j], None)
                np.testing.assert_allclose(outputs[:, :, j], ref, rtol=1e-12, atol=1e-300,
                                           err_msg=f"{name}, N = {N}, t = {t[j]}")


def _first_order():
    return _bench("peers").first_order_loop()


@pytest.mark.parametrize("chunk_size", [None, 250])
def test_an_ensemble_peaks_at_about_its_result(chunk_size):
    """Kept traces: the peak (tracemalloc) is at most 1.5x the arrays returned, whole or in
    chunks (each chunk is copied into the joined arrays as it arrives)."""
    loop = _first_order()
    t = np.linspace(0.0, 10.0, 501)
    samples = loop.uncertainty.sample(1000, rng=0)
    rp.simulate(loop, t[:11], initial_state=[0.2, 0.0], samples=loop.uncertainty.sample(
        3, rng=1), progress=False)  # compiled kernels, generated code: not this run's memory
    tracemalloc.start()
    try:
        resp = rp.simulate(loop, t, initial_state=[0.2, 0.0], samples=samples,
                           chunk_size=chunk_size, progress=False)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    result = resp.y.nbytes + resp.x.nbytes
    assert result > 10 * 2**20
    assert peak <= 1.5 * result, (peak / result)
