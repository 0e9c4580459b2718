"""Example 1 (Figure 1) reproduced through the public API and the example script."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from robustpi import ARCTAN, Gamma, RobustPIGains
from robustpi.paper import example1

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    return example1.run(tmp_path_factory.mktemp("ex1"))


def test_the_gains_are_the_papers():
    """The one place the tests type Example 1's printed gains; the others use GAINS."""
    assert example1.GAINS == RobustPIGains(
        kp=3, kd=1, L=50, M1=3, M2=2, gamma=Gamma(ARCTAN, beta0=1, beta1=1, kappa=0.5))
    assert example1.RBAR == 1.5 and example1.Y0 == 0.2


def test_every_comparison_with_the_paper_passes(result):
    failed = [c for c in result.comparisons if not c.passed]
    assert not failed, failed
    assert result.passed


def test_figure_written(result):
    (path,) = result.figures
    assert path.exists() and path.stat().st_size > 30_000


def test_tracking_error_within_y_bar_after_transient(result):
    assert result.data["peak_after"] <= result.data["ybar"]
    assert result.data["t_reach"] < 1.0


def test_simulation_is_converged():
    """The chosen tolerances (LSODA, rtol 1e-8) agree with a 100x tighter run."""
    a = example1.simulate(t_end=10.0, ntimes=1001)
    b = example1.simulate(t_end=10.0, ntimes=1001, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(a.outputs[0], b.outputs[0], atol=1e-7)  # y
    np.testing.assert_allclose(a.outputs[2], b.outputs[2], atol=1e-5)  # u = 150 * dy


def test_default_rk45_is_wrong_for_this_loop():
    """Why the solver is chosen deliberately: RK45 at its default rtol is off."""
    good = example1.simulate(t_end=10.0, ntimes=1001)
    rk45 = example1.simulate(t_end=10.0, ntimes=1001, method="RK45", rtol=1e-3, atol=1e-6)
    e_good = good.outputs[0] - good.outputs[1]
    e_rk45 = rk45.outputs[0] - rk45.outputs[1]
    late = good.time > 1
    assert np.max(np.abs(e_rk45 - e_good)[late]) > 0.05 * np.max(np.abs(e_good[late]))


def test_example_script(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "first_order.py"), "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "(14a)" in proc.stdout and "FAIL]" not in proc.stdout
    assert (tmp_path / "example1_first_order.png").exists()
