"""The discrete blocks' per-instant shortcuts give the numbers of the plain computation.

The implicit solve of (I1) takes a one-sample path (branches in place of masks), and the
discrete forms compute each instant once (a memo shared by the output and the update). These
tests check, through the public API, that both are exact: the one-sample solve gives the
vectorised algorithm's bits and iteration count, and the memo never answers for arguments it
was not computed for (another time, state, input or params value).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi as rp
from robustpi import controllers as C
from robustpi.digital import discretize
from robustpi.digital.implicit import ImplicitSolveError, solve_implicit
from robustpi.laws import proportional_term

GAINS = {"L": 60.0, "M1": 3.0, "beta0": 60.0, "beta1": 1 / 3600, "kappa": 0.5}


@settings(max_examples=300, deadline=None)
@given(
    s=st.floats(-1e3, 1e3, allow_nan=False),
    c=st.floats(1e-6, 10.0),
    beta0=st.floats(0.1, 100.0),
    beta1=st.floats(0.0, 2.0),
    kappa=st.floats(0.2, 1.5),
    L=st.floats(1.0, 200.0),
    M1=st.floats(0.1, 10.0),
    alpha=st.sampled_from([rp.ARCTAN, rp.TANH, rp.ALGEBRAIC]),
)
def test_one_sample_solve_is_the_vectorised_solve_bit_for_bit(s, c, beta0, beta1, kappa, L,
                                                              M1, alpha):
    g = {"L": L, "M1": M1, "beta0": beta0, "beta1": beta1, "kappa": kappa}
    q, it = solve_implicit(s, c, g, alpha, return_iterations=True)
    # gains given as 0-d arrays take the vectorised solve on the same 0-d sample
    q_vec, it_vec = solve_implicit(s, c, {k: np.asarray(v) for k, v in g.items()}, alpha,
                                   return_iterations=True)
    assert np.asarray(q).tobytes() == np.asarray(q_vec).tobytes()
    assert it == it_vec
    assert np.ndim(q) == 0
    # and it is the root of (I1)
    P = proportional_term(np.asarray(q), g, alpha)
    assert abs(q + c * P - s) <= 1e-9 * max(1.0, abs(s))


@pytest.mark.parametrize("s, c", [(np.nan, 0.04), (0.3, np.nan)])
def test_one_sample_solve_raises_on_nan_input(s, c):
    with pytest.raises(ImplicitSolveError, match="did not converge"):
        solve_implicit(s, c, GAINS, rp.ARCTAN)


def test_one_sample_solve_at_a_small_iteration_bound_raises_as_the_vectorised_one():
    with pytest.raises(ImplicitSolveError, match="within 1 iterations"):
        solve_implicit(1e-3, 0.04, GAINS, rp.ARCTAN, max_iter=1)


def _blocks():
    g = rp.RobustPIGains(kp=3, kd=1, L=50, M1=3, M2=2, gamma=rp.Gamma(rp.ARCTAN, 1.0, 1.0, 0.5))
    ctrl = C.robust_pi(g)
    noisy = {"noise": 1e-3}  # the measurement depends on the sample's time
    return {
        "explicit": discretize(ctrl, 0.01, **noisy),
        "implicit": discretize(ctrl, 0.01, "implicit", **noisy),
        "estimate": discretize(ctrl, 0.01, "implicit", estimate_disturbance=True, **noisy),
        "delayed": discretize(ctrl, 0.01, "implicit", delay=1.0, **noisy),
        "limited": discretize(C.robust_pi(g, u_limits=4.0), 0.01, "implicit", **noisy),
    }


@pytest.mark.parametrize("form", ["explicit", "implicit", "estimate", "delayed", "limited"])
def test_the_instant_memo_answers_only_for_its_own_arguments(form):
    d = _blocks()[form]
    fresh = _blocks()[form]  # never called before: no memo
    x = np.linspace(0.1, 0.4, d.nstates)
    u = np.array([1e-3])
    params = dict(d.params)

    def both(sys, t, x, u, params, update_first=False):
        if update_first:
            xn = sys.updfcn(t, x, u, params)
            return sys.outfcn(t, x, u, params), xn
        return sys.outfcn(t, x, u, params), sys.updfcn(t, x, u, params)

    y0, x0 = both(d, 0.0, x, u, params)
    # the order of the calls does not matter, and a fresh block agrees
    y1, x1 = both(fresh, 0.0, x, u, params, update_first=True)
    np.testing.assert_array_equal(y0, y1)
    np.testing.assert_array_equal(x0, x1)
    # another time, state, input or param value is computed anew (as a fresh block does)
    other = dict(params, **{"ctrl.kp": params["ctrl.kp"] * 1.5})
    for args in ((0.01, x, u, params), (0.0, x + 0.1, u, params), (0.0, x, u + 1e-3, params),
                 (0.0, x, u, other)):
        got = both(d, *args)
        want = both(_blocks()[form], *args)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])
        assert not (np.array_equal(got[0], y0) and np.array_equal(got[1], x0))
