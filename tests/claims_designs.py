"""Random admissible designs and perturbations for tests/test_claims_at_scale.py.

A *design* is a set of robust PI gains (kp, kd, L, M1, M2, beta0, beta1, kappa) for one
sigmoid alpha, drawn at random and kept only when ``rp.tuning.check_conditions`` says that
the conditions (14) hold for its r_bar. The designs of one draw become the (N,) parameter
samples of one ensemble run (``{"ctrl.kp": array(N), ...}``), together with random
perturbation parameters ("plant.c", "plant.a", ...), so that one stacked integration checks
every design at once.

Everything is seeded: ``draw_first_order(n, seed, alpha)`` returns the same designs for the
same arguments, on every machine.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control as ct
import numpy as np

import robustpi as rp
from robustpi import tuning

__all__ = [
    "ClaimsChecked",
    "record",
    "ALPHAS",
    "DELTA",
    "Designs",
    "draw_first_order",
    "first_order_loop",
    "linear_rates",
    "rho_first_order",
    "PERTURBATION_KEYS",
    "CHAIN_ORDERS",
    "CHAIN_UNITS",
    "chain_design",
    "chain_design_of",
    "chain_keys",
    "chain_loop",
    "chain_terms",
    "draw_chain",
]

class ClaimsChecked(UserWarning):
    """Informational: how many random designs a claims test checked, with 0 violations."""


def record(request, proposition: str, checked: int, violations: int) -> str:
    """Attach the count to the running test's report (tests/conftest_claims.py prints the
    session's totals) and issue it as a :class:`ClaimsChecked` warning (shown in the
    warnings summary, also under pytest-xdist); returns the line."""
    import warnings

    request.node.user_properties.append(("claims", (proposition, int(checked), int(violations))))
    line = f"{proposition}: {checked} random designs checked, {violations} violations"
    warnings.warn(line, ClaimsChecked, stacklevel=2)
    return line


ALPHAS = {"arctan": rp.ARCTAN, "tanh": rp.TANH, "algebraic": rp.ALGEBRAIC}
DELTA = tuning.DEFAULT_DELTA

PERTURBATION_KEYS = ("c", "a", "w", "ph", "b", "s", "sharp", "ws", "m", "q", "wv", "phv")
"""Parameters of :func:`rho_first_order` (all zero by default: rho = 0)."""


def rho_first_order(y, t, p):
    """The perturbation family of the first-order tests, one formula for every class::

        rho = c + a*sin(w*t + ph) + b*sin(y)              constant, slow sinusoid, sin(y)
            + s*tanh(sharp*sin(ws*t))                     (near) square wave: fast switching
            + m*sin(q*y)*cos(wv*t + phv)                  vanishing: |.| <= m*|sin(q*y)|

    so that |rho| <= |c| + |a| + |b| + |s| + |m| for every y and t.
    """
    return (
        p["c"] + p["a"] * np.sin(p["w"] * t + p["ph"]) + p["b"] * np.sin(y)
        + p["s"] * np.tanh(p["sharp"] * np.sin(p["ws"] * t))
        + p["m"] * np.sin(p["q"] * y) * np.cos(p["wv"] * t + p["phv"])
    )


def first_order_loop(alpha, rho_u=None, scale_rho=False):
    """Plant (1) with :func:`rho_first_order` and controller (13) (or (19) with ``rho_u``).

    With ``scale_rho`` the plant's perturbation is ``rho_u(y)*rho_first_order(...)``: the
    unbounded class (18) of Prop. 2. The gains are placeholders: every design parameter is
    overridden per sample.
    """
    gains = rp.RobustPIGains(kp=3, kd=1, L=50, M1=3, M2=2, gamma=rp.Gamma(alpha, 1, 1, 0.5))
    rho = rho_first_order
    if scale_rho:
        rho = lambda y, t, p: rho_u(y) * rho_first_order(y, t, p)  # noqa: E731
    plant = rp.plants.first_order(rho, params=dict.fromkeys(PERTURBATION_KEYS, 0.0))
    ctrl = rp.controllers.robust_pi(gains, rho_u=rho_u)
    return ct.interconnect([plant, ctrl], inplist=[], outlist=["plant.y", "ctrl.u"],
                           outputs=["y", "u"], name=f"first_order_{alpha.name}")


@dataclass
class Designs:
    """N admissible designs: gains, their r_bar and derived bounds, all as (N,) arrays."""

    alpha: object
    gains: list
    rbar: np.ndarray
    tried: int
    values: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.gains)

    def samples(self) -> dict[str, np.ndarray]:
        """The design parameters as ensemble samples ``{"ctrl.<key>": (N,)}``."""
        keys = ("kp", "kd", "L", "M1", "M2", "beta0", "beta1", "kappa")
        return {f"ctrl.{k}": np.array([g.as_params()[k] for g in self.gains]) for k in keys}

    def bound(self, fn, *args, **kw) -> np.ndarray:
        """A tuning bound evaluated per design, e.g. ``d.bound(tuning.ultimate_bound)``."""
        return np.array([fn(g, r, *args, **kw) for g, r in zip(self.gains, self.rbar, strict=True)])

    def bound_at(self, fn, slack, **kw) -> np.ndarray:
        """``fn(g, r_bar + slack)`` per design (slack: an (N,) array of perturbation levels)."""
        rows = zip(self.gains, self.rbar, slack, strict=True)
        return np.array([fn(g, r + s, **kw) for g, r, s in rows])

    def slack(self, after: float, **kw) -> np.ndarray:
        """:func:`transient_slack` per design."""
        rows = zip(self.gains, self.rbar, strict=True)
        return np.array([transient_slack(g, r, after, **kw) for g, r in rows])

    def design(self, k: int) -> dict[str, float]:
        """Design k as a plain dict (for failure messages)."""
        return {**self.gains[k].as_params(), "rbar": float(self.rbar[k])}


def linear_rates(g) -> tuple[float, float]:
    """(a, b) of the loop linearised at y = 0: s^2 + a*s + b, a = kp*L*gamma'(0),
    b = kd*L*gamma'(0).

    The slow root is about b/a = kd/kp = k (the integral state's rate), the fast one a.
    """
    slope = float(g.gamma.derivative(0.0)) * g.L
    return g.kp * slope, g.kd * slope


DESIGN_UNITS = 10
"""Length of the unit vector that :func:`first_order_design` maps to a design."""

TW = 3.0
"""Seconds by which the reaching phase and the integral's unwinding are over (see
:func:`initial_state_bound`)."""


def first_order_design(u, *, k_range=(2.0, 4.0), rbar=None, b_low=1.0, L_range=(10.0, 100.0)):
    """Map a vector of 10 numbers in [0, 1] to ``(gains, r_bar)``, or None if inadmissible.

    kp in [1, 6], k = kd/kp in ``k_range`` (the integral rate; the tests' run lengths are
    set from its lower end), L in [10, 100], beta0 in [0.5, 2], beta1 = 0 (bounded gamma)
    or in [0, 2], kappa in [0.25, 1], r_bar in [0.3, 2]; M1 = (1.3 + 1.7 u)*(2 r_bar/kp)
    (None if gamma cannot reach it); M2 in the middle 60 % of the interval that (14)
    allows. A kept design is confirmed by ``rp.tuning.check_conditions(g, b_low=b_low,
    lumped=r_bar).ok`` (r_bar here is the lumped bound on |rho/b| that (14) uses).
    The same map serves the seeded random draw and the hypothesis layer, which shrinks a
    failing vector towards 0 (small gains, bounded gamma, low r_bar).
    """
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    rbar = 0.3 + 1.7 * u[0] if rbar is None else rbar
    kp = 1.0 + 5.0 * u[1]
    k = k_range[0] + (k_range[1] - k_range[0]) * u[2]
    L = L_range[0] + (L_range[1] - L_range[0]) * u[3]
    beta1 = 0.0 if u[4] < 0.5 else 2.0 * u[5]
    gam = rp.Gamma(alpha_of(u), 0.5 + 1.5 * u[6], beta1, 0.25 + 0.75 * u[7])
    m1 = (1.3 + 1.7 * u[8]) * 2 * rbar / kp
    if m1 >= 0.98 * gam.sup:
        return None
    try:
        y_m = float(gam.inverse(m1)) / L
    except ValueError:  # gamma cannot reach M1 in double precision (e.g. beta1 = 5e-324)
        return None
    lo = rbar + 2 * k / b_low * y_m + DELTA  # (14b) with k = kd/(b_low*kp) (tuning.effective_k)
    hi = kp * m1 - rbar - DELTA
    if lo >= hi:
        return None
    m2 = lo + (0.2 + 0.6 * u[9]) * (hi - lo)
    g = rp.RobustPIGains(kp=kp, kd=k * kp, L=L, M1=m1, M2=m2, gamma=gam)
    try:
        if not tuning.check_conditions(g, b_low=b_low, lumped=rbar).ok:  # rbar: lumped here
            return None
    except ValueError:  # the toolbox refuses the design outright: not admissible either
        return None
    return g, rbar


_ALPHA_ORDER = (rp.ARCTAN, rp.TANH, rp.ALGEBRAIC)
_CURRENT_ALPHA = {"alpha": rp.ARCTAN}


def alpha_of(u):
    """The sigmoid of the current draw (alpha is structural: one ensemble per sigmoid)."""
    return _CURRENT_ALPHA["alpha"]


def draw_first_order(n: int, seed: int, alpha, **kw) -> Designs:
    """``n`` admissible designs for sigmoid ``alpha`` from seeded uniform unit vectors."""
    return _draw(lambda u: first_order_design(u, **kw), DESIGN_UNITS, n, seed, alpha)


def design_of(units, alpha, **kw) -> Designs | None:
    """One design from a unit vector (for the hypothesis layer); None if inadmissible."""
    return _one(lambda u: first_order_design(u, **kw), units, alpha)


def initial_state_bound(g, rbar: float, y_cap: float, tw: float = TW) -> float:
    """Largest |y0| from which reaching and unwinding are over within ``tw`` seconds.

    Outside |y| <= y_M the controller is saturated and |y| falls at least at the (14a)
    margin m_a = kp*M1 - M2 - r_bar, so the band is reached within tau = (|y0| - y_M)/m_a.
    Meanwhile z winds up by at most kd*M1*tau; afterwards, while S_M2[z] is saturated,
    kp*|S_M1[gamma]| >= M2 - r_bar and z unwinds at least at k*(M2 - r_bar). Both phases
    together take at most tau*(1 + kp*M1/(M2 - r_bar)) <= tw for the returned |y0|.
    """
    y_m = tuning.coarse_bound(g)
    m_a = g.kp * g.M1 - g.M2 - rbar
    return float(min(y_cap, y_m + tw * m_a / (1.0 + g.kp * g.M1 / (g.M2 - rbar))))


def transient_slack(g, rbar: float, after: float, rate_factor: float = 1.0,
                    tw: float = TW) -> float:
    """What is left at time ``after`` of the integral transient, as a perturbation level.

    On the quasi-steady manifold kp*gamma(L*y) = w, w = S_M2[z] + rho obeys
    dw/dt = -k*w + drho/dt (k = kd/kp, tuning.second_order's docstring): the mismatch
    left by the transient, at most M2 + 2*r_bar at t = tw, decays like
    exp(-rate_factor*k*(t - tw)). Bounds are checked with r_bar + this slack.
    """
    return float((g.M2 + 2 * rbar) * np.exp(-rate_factor * g.k * (after - tw)))


# -- second order (21), controller (23), Prop. 3 ------------------------------------------------
SECOND_UNITS = DESIGN_UNITS + 4
"""Unit vector of a second-order design: the 10 gain units, then b_low, b, lam, k_b."""


def rho_second_order(x1, x2, t, p):
    """rho = k_b*(t0 + t1*sin(w*t + ph)) + k_a*(t2*sin(x1) + t3*x2) with |t0| + |t1| <= 1 and
    |t2| + |t3| <= 1, so |rho| <= k_b + k_a*||x|| (22); the plant's copy of k_b and k_a
    ("plant.kb", "plant.ka") equals the controller's."""
    return p["kb"] * (p["t0"] + p["t1"] * np.sin(p["w"] * t + p["ph"])) + p["ka"] * (
        p["t2"] * np.sin(x1) + p["t3"] * x2
    )


SECOND_KEYS = ("kb", "ka", "t0", "t1", "t2", "t3", "w", "ph")


def second_order_loop(alpha):
    """Plant (21) with :func:`rho_second_order` and the sliding PI (23), rho_l = (k_b, k_a)."""
    gains = rp.RobustPIGains(kp=5, kd=10, L=60, M1=3, M2=2.5, gamma=rp.Gamma(alpha, 1, 1, 0.5))
    plant = rp.plants.second_order(rho_second_order, 1.0,
                                   params=dict.fromkeys(SECOND_KEYS, 0.0) | {"kb": 1.0})
    ctrl = rp.controllers.sliding_pi(gains, 1.0, (1.0, 0.0))
    return ct.interconnect([plant, ctrl], inplist=[], outlist=["plant.x1", "plant.x2", "ctrl.u"],
                           outputs=["x1", "x2", "u"], name=f"second_order_{alpha.name}")


def second_order_design(u):
    """Map 14 numbers in [0, 1] to a second-order design, or None if (14) fails.

    b_low in [0.5, 1], b in [b_low, 2*b_low], r_bar = 1/b_low (26), k = kd/kp in [4, 6],
    L in [10, 40] (b*rho_l multiplies the loop gain: larger L only makes the run stiffer)
    (so that the integral rate in the time scale b*rho_l, kd/(b*kp), is >= 2), (14) with
    k/b_low (``check_conditions(..., b_low=b_low)``); lam in [0.5, 2]; rho_l = (k_b, k_a)
    with k_b = (1 + u)/b_low (so b*rho_l >= 1: that time scale is never slower than t)
    and k_a in [0, 1].
    """
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    b_low = 0.5 + 0.5 * u[10]
    d = first_order_design(u[:DESIGN_UNITS], k_range=(4.0, 6.0), rbar=tuning.lumped_bound(b_low),
                           b_low=b_low, L_range=(10.0, 40.0))
    if d is None:
        return None
    g, rbar = d
    extra = {"b_low": b_low, "b": b_low * (1 + u[11]), "lam": 0.5 + 1.5 * u[12],
             "k_b": (1 + u[13]) / b_low}
    return g, rbar, extra


def draw_second_order(n: int, seed: int, alpha) -> Designs:
    return _draw(second_order_design, SECOND_UNITS, n, seed, alpha)


def second_design_of(units, alpha) -> Designs | None:
    return _one(second_order_design, units, alpha)


# -- fourth-order cascade (30), controller (32), Prop. 4 ------------------------------------
CASCADE_UNITS = DESIGN_UNITS + 7
"""Unit vector of a cascade design: 10 gain units, 3 pole units, kappa, d1_bar, d2_bar,
d2's frequency."""


def lams_from_poles(poles) -> np.ndarray:
    """(lam1, lam2, lam3) of s^3 + lam3 s^2 + lam2 s + lam1 = prod(s + p_i): A_lam of (34)
    has the eigenvalues -p_i."""
    p1, p2, p3 = poles
    return np.array([p1 * p2 * p3, p1 * p2 + p1 * p3 + p2 * p3, p1 + p2 + p3])


def cascade_design(u):
    """Map 17 numbers in [0, 1] to a cascade design, or None if inadmissible.

    Poles of A_lam in [0.4, 1.6] (lams Hurwitz by construction), kappa a fraction
    (0.1 + 0.85 u) of the largest growth bound that ``rp.tuning.lyapunov_check`` certifies
    for those lams ((35) and (35')); d1_bar in [0, 0.05], d2_bar in [1, 2];
    rho_l = ``rp.tuning.cascade_rho(lams, kappa, d1_bar, d2_bar, rbar=r_bar)``, so
    rho_l >= rho0 >= 1 (the time scale of (31) is never slower than t); the gains satisfy
    (14) for r_bar (:func:`first_order_design`, k = kd/kp in [2, 4]); the design is kept
    when ``lyapunov_check(lams, kappa).ok``.
    """
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    d = first_order_design(u[:DESIGN_UNITS], rbar=0.3 + 0.7 * u[0])
    if d is None:
        return None
    g, rbar = d
    lams = lams_from_poles(0.4 + 1.2 * u[10:13])
    rep = tuning.lyapunov_check(lams, 1e-6)
    kmax = min(float(rep.values["kappa_max"]), float(rep.values["kappa_max (35')"]))
    if not kmax > 0:
        return None
    kappa = (0.1 + 0.85 * u[13]) * kmax
    if not tuning.lyapunov_check(lams, kappa).ok:
        return None
    d1_bar, d2_bar = 0.05 * u[14], 1.0 + u[15]
    rho = tuning.cascade_rho(lams, kappa, d1_bar, d2_bar, rbar=rbar)
    return g, rbar, {"lams": lams, "kappa": kappa, "d1_bar": d1_bar, "d2_bar": d2_bar,
                     "rho0": rho.rho0, "rho1": rho.rho1, "w2": u[16]}


def cascade_loop(alpha):
    """Plant (30) (default f, d1, d2 of robustpi.plants.cascade4) and controller (32)."""
    gains = rp.RobustPIGains(kp=2, kd=4, L=50, M1=2, M2=1.2, gamma=rp.Gamma(alpha, 1, 1, 0.5))
    lams = (1.0, 3.0, 3.0)
    plant = rp.plants.cascade4(params={"kappa": 0.01, "d1_amp": 0.01, "d2_amp": 1.0})
    ctrl = rp.controllers.cascade_pi(gains, lams, tuning.cascade_rho(lams, 0.01, 0.01, 1.0))
    names = ["x1", "x2", "x3", "x4"]
    return ct.interconnect([plant, ctrl], inplist=[],
                           outlist=[f"plant.{n}" for n in names] + ["ctrl.u"],
                           outputs=names + ["u"], name=f"cascade_{alpha.name}")


def draw_cascade(n: int, seed: int, alpha) -> Designs:
    return _draw(cascade_design, CASCADE_UNITS, n, seed, alpha)


def cascade_design_of(units, alpha) -> Designs | None:
    return _one(cascade_design, units, alpha)


def _draw(make, size, n, seed, alpha) -> Designs:
    rng = np.random.default_rng(seed)
    _CURRENT_ALPHA["alpha"] = alpha
    rows, tried = [], 0
    while len(rows) < n:
        tried += 1
        u = rng.uniform(size=size)
        d = make(u)
        if d is not None:
            rows.append((u, d))
    return _designs(alpha, rows, tried)


def _one(make, units, alpha) -> Designs | None:
    _CURRENT_ALPHA["alpha"] = alpha
    d = make(units)
    return None if d is None else _designs(alpha, [(np.asarray(units, float), d)], 1)


def _designs(alpha, rows, tried) -> Designs:
    """The :class:`Designs` of ``rows`` of (units, (gains, r_bar[, extras])): the gains, the
    r_bars, the unit vectors and each extra value stacked over the rows."""
    out = Designs(alpha, [d[0] for _, d in rows], np.array([d[1] for _, d in rows]), tried)
    out.values["units"] = np.array([u for u, _ in rows])
    for key in rows[0][1][2] if rows and len(rows[0][1]) > 2 else ():
        out.values[key] = np.array([d[2][key] for _, d in rows])
    return out


# -- the chain of any order (robustpi.plants.chain), controller chain_pi, design_chain ----------
CHAIN_ORDERS = tuple(range(2, 9))
"""Orders of the chain checked at scale: n = 2..8 (n - 1 = 1..7 slopes)."""

CHAIN_UNITS = DESIGN_UNITS + 17
"""Unit vector of a chain design: 10 gain units, 7 pole units (the first n - 1 used), b_low,
b_high, the kappa fraction, two mismatched f levels, two mismatched d levels, the mismatched
d scale, kappa_n, d_bar_n and the order (for the hypothesis layer)."""


def chain_keys(n: int) -> tuple[str, ...]:
    """The plant params of :func:`chain_loop`: per level i, kf, ca, cb (f_i) and dc, da, wd,
    ph (d_i)."""
    return tuple(f"{k}{i}" for i in range(1, n + 1)
                 for k in ("kf", "ca", "cb", "dc", "da", "wd", "ph"))


def chain_terms(n: int):
    """f_i(x, p) = kf_i*(ca_i sin x_i + cb_i sin x_(i+1 mod n)) and d_i(t, p) = dc_i +
    da_i sin(wd_i t + ph_i) at every level i = 1..n.

    With ca_i^2 + cb_i^2 <= 1 (and two different states, n >= 2), |f_i| <= |kf_i|*||x|| by
    Cauchy-Schwarz and |sin s| <= |s|; |d_i| <= |dc_i| + |da_i|. A level is absent when its
    amplitudes are 0, so one loop serves every subset of nonzero levels."""

    def f_at(i):
        a, b = i - 1, i % n

        def f(x, p):
            return p[f"kf{i}"] * (p[f"ca{i}"] * np.sin(x[a]) + p[f"cb{i}"] * np.sin(x[b]))

        return f

    def d_at(i):
        def d(t, p):
            return p[f"dc{i}"] + p[f"da{i}"] * np.sin(p[f"wd{i}"] * t + p[f"ph{i}"])

        return d

    return ({i: f_at(i) for i in range(1, n + 1)}, {i: d_at(i) for i in range(1, n + 1)})


def chain_loop(n: int, alpha):
    """The chain of order n (:func:`chain_terms` at every level, b a param) and chain_pi
    with K_lam x cancelled; every gain, lam, rho_l and perturbation param is overridden per
    sample."""
    gains = rp.RobustPIGains(kp=2, kd=4, L=50, M1=2, M2=1.2, gamma=rp.Gamma(alpha, 1, 1, 0.5))
    lams = tuning.lams_from_poles(np.zeros(n - 1), n - 1)  # (s + 1)^(n-1)
    f, d = chain_terms(n)
    plant = rp.plants.chain(n, f=f, d=d, b=1.0, params=dict.fromkeys(chain_keys(n), 0.0))
    ctrl = rp.controllers.chain_pi(gains, lams, (1.0, 0.1))
    names = [f"x{i}" for i in range(1, n + 1)]
    return ct.interconnect([plant, ctrl], inplist=[],
                           outlist=[f"plant.{s}" for s in names] + ["ctrl.u"],
                           outputs=names + ["u"], name=f"chain{n}_{alpha.name}")


def _levels(u_pair, m):
    """Up to two distinct levels in 1..m from two units (a unit below 0.25 picks none)."""
    return sorted({1 + min(int(v * m), m - 1) for v in u_pair if v >= 0.25}) if m else []


def chain_design(u, n=None):
    """Map 27 numbers in [0, 1] to a chain design of order ``n`` (from u[26] if None), or
    None if inadmissible.

    * lams: ``tuning.lams_from_poles`` of n - 1 log-parameters (quadratic factors with
      zeta in [0.6, 1.6] and w in [0.5, 1.5], a real pole in [0.5, 1.5] for odd n - 1):
      Hurwitz by construction, every pole pattern of that range;
    * b in [b_low, b_high], b_low in [0.7, 1], b_high = b_low*(1 + 0.6 u);
    * mismatched f at up to two levels of 1..n-1, ||kappa_mis|| a fraction (0.1 + 0.8 u) of
      the largest that (35) and (35') certify for the lams (``lyapunov_check``'s kappa_max),
      so that they hold; the test confirms it per design with ``lyapunov_check``);
      matched kappa_n in [0, 0.5];
    * mismatched d at up to two levels, d_bar_i in [0, 0.05]; matched d_bar_n in [1, 2], so
      that b*rho_l >= b_low*rho0 >= D/r_bar >= 1 (the time scale of (31) is never slower
      than t);
    * rho_l and r_bar = 0.3 + 0.7 u of ``tuning.chain_rho`` for the uncertain b, gains that
      satisfy (14) for r_bar with k = kd/(b_low kp) (:func:`first_order_design`, confirmed
      by ``check_conditions(g, r_bar, b_low=b_low)``; chain_rho's r_bar and b_low are those).
    """
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    n = int(CHAIN_ORDERS[min(int(u[26] * len(CHAIN_ORDERS)), len(CHAIN_ORDERS) - 1)]) \
        if n is None else int(n)
    m = n - 1
    b_low = 0.7 + 0.3 * u[17]
    b_high = b_low * (1.0 + 0.6 * u[18])
    d = first_order_design(u[:DESIGN_UNITS], rbar=0.3 + 0.7 * u[0], b_low=b_low)
    if d is None:
        return None
    g, rbar = d
    pu = u[10:10 + m]
    v = np.empty(m)
    for j in range(m // 2):
        v[2 * j] = np.log(0.6 + 1.0 * pu[2 * j])
        v[2 * j + 1] = np.log(0.5 + 1.0 * pu[2 * j + 1])
    if m % 2:
        v[-1] = np.log(0.5 + 1.0 * pu[-1])
    lams = tuning.lams_from_poles(v, m)
    kappa = np.zeros(n)
    f_levels = _levels(u[20:22], m)
    if f_levels:
        rep = tuning.lyapunov_check(lams, np.full(m, 1e-9))
        # one level (n = 2, or a single vector entry): lyapunov_check also asks (35) as printed
        kmax = min(float(rep.values["kappa_max"]), float(rep.values["kappa_max (35')"]))
        if not kmax > 0:
            return None
        share = (0.1 + 0.8 * u[19]) * kmax / np.sqrt(len(f_levels))
        kappa[[i - 1 for i in f_levels]] = share  # ||kappa_mis|| < kmax: (35') holds
    kappa[n - 1] = 0.5 * u[24]
    d_bar = np.zeros(n)
    for i in _levels(u[22:24], m):
        d_bar[i - 1] = 0.05 * u[25]
    d_bar[n - 1] = 1.0 + u[25]
    b = rp.UncertainReal((b_low + b_high) / 2, range=(b_low, b_high))
    # rho_l for |numerator|/rho_l <= rbar*b_low, so that the lumped p of (31) is within rbar
    rho = tuning.chain_rho(lams, kappa, d_bar, b=b, rbar=rbar * b_low)
    return g, rbar, {"n": n, "lams": lams, "kappa": kappa, "d_bar": d_bar, "b_low": b_low,
                     "b_high": b_high, "rho0": rho.rho0, "rho1": rho.rho1}


def draw_chain(n_designs: int, seed: int, order: int, alpha) -> Designs:
    """``n_designs`` admissible chain designs of one order (the (N,) samples of one run)."""
    out = _draw(lambda u: chain_design(u, order), CHAIN_UNITS, n_designs, seed, alpha)
    out.values["order"] = order
    return out


def chain_design_of(units, alpha) -> Designs | None:
    """One chain design (order from the unit vector) for the hypothesis layer."""
    _CURRENT_ALPHA["alpha"] = alpha
    d = chain_design(units)
    if d is None:
        return None
    out = _designs(alpha, [(np.asarray(units, float), d)], 1)
    out.values["order"] = d[2]["n"]
    return out
