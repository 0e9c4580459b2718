"""CLI fuzz of chain specs (issues 12 item 3 and 13): never a traceback, the key named.

A seeded generator mutates a valid third-order chain spec (``plant.kind =
"chain"``) in ways that are invalid wherever they land: ``plant.n`` of the
wrong type or range (strings, floats, bools, 0, 1, 21, 400 digits), level keys
that are not levels (strings, floats, 0, negative, n + 1, unicode digits, the
same level twice as ``"2"`` and ``2``), kappa/d_bar lists of the wrong length
or with NaN, inf, negatives and strings, lams that are not Hurwitz, complex,
strings or of the wrong length, expressions that use ``x_(n+1)`` or ``t`` in
f, huge literals, deep nesting or are singular along the run, input gains
whose range crosses 0, and unknown keys. Each spec goes through two doors:

* ``robustpi design`` in-process (as tests/test_cli_fuzz.py does): exit 2
  (spec wrong, a key named) or 1 (design or simulation failed), one line on
  stderr, no traceback, within a time bound, and never the CLI's catch-all
  for an unexpected exception ("run with --debug");
* ``robustpi.design.design(DesignSpec.from_dict(...))``: a SpecError (exit 2)
  or DesignError (exit 1) whose message is the CLI's line, whenever the TOML
  file holds the same data as the dict.

A spec changed by one mutation must be refused at the key of that mutation's
family (a misnamed key fails). The named findings, valid specs at the edges
(exit 1), hand-edited saved chain designs (``robustpi.design.load``) and a
hypothesis layer over level keys run as well. The counts (specs, exit codes,
keys named, 0 tracebacks) are printed.
"""

from __future__ import annotations

import copy
import random
import re
import time
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robustpi.design as rd
from robustpi.design._levels import level_of
from robustpi.design.budget import Deadline
from robustpi.design.tomlio import read_toml
from tests.test_cli_fuzz import _run, _write

BASE: dict[str, Any] = {
    "title": "chain fuzz",
    "plant": {"kind": "chain", "n": 3, "b": [0.8, 1.2], "x10": 0.5, "x20": -0.2,
              "f": {"2": "a*sin(x1)"}, "d": {"3": "0.2 + 0.1*sin(t)"},
              "params": {"a": [0.0, 0.02]}},
    "requirements": {"ybar": 0.005, "kappa": {"2": 0.02}, "d_bar": {"3": 0.3}},
    "controller": {"form": "cancel", "rho0_min": 0.0},
    "verify": {"t_final": 16.0, "after": 10.0, "n_points": 161, "samples": 2, "seed": 1},
}
"""A valid chain spec of order 3 (it passes: a test checks it) that the fuzz mutates."""

SHORT_VERIFY = {"t_final": 3.0, "after": 1.5, "n_points": 61, "samples": 2, "seed": 1}
TIME_LIMIT = "4"  # --time-limit of every run, on the CPU clock (see cpu_time_limits)
RUN_LIMIT = 20.0  # seconds per CLI run, hang or not


@pytest.fixture(autouse=True)
def cpu_time_limits(monkeypatch: pytest.MonkeyPatch) -> None:
    """The CLI's --time-limit counts this process's CPU seconds here, not the wall clock: a
    spec's design search then ends with its own verdict on a loaded machine too (on the wall
    clock, two busy loops beside the suite made searches of 1-2 s reach their limits)."""
    monkeypatch.setattr(Deadline, "_CLOCKS", {**Deadline._CLOCKS, "wall": time.process_time})

BAD_N = ["3", "three", True, False, 2.5, 0, -3, 1, 21, 10**6, 10**400, 1e300, float("nan"),
         float("inf"), [3], {"n": 3}, ""]
BAD_LEVELS = ["0", "-1", "1.5", "4", "x", "", " ", "2a", "٣", "²", "1e1", "+2", "0x2", "-0",
              "99999999999999999999", 0, -1, 4, 10**400, 1.5, 2.0]
BAD_BOUNDS = [float("nan"), float("inf"), -float("inf"), -0.1, "0.1", True, 10**400, 1e300,
              [0.1], {"x": 1.0}, ""]
BAD_LAMS = [[1.0, -0.5], [-1.0, 2.0], [0.0, 1.0], [1.0], [1.0, 3.0, 3.0], [], "1, 2",
            ["a", 1.0], [1 + 1j, 2.0], [complex(1, 0), 1.0], [float("nan"), 1.0],
            [float("inf"), 1.0], [1e300, 1.0], [10**400, 1.0], 2.0, [[1.0, 2.0]], [True, 1.0],
            [1.0] * 25, {"1": 1.0}]
BAD_B = [[-0.5, 1.2], [0.0, 1.0], [1.2, 0.8], [-1.0, -0.5], 0.0, -1.0, "1", True,
         [float("nan"), 1.0], [0.8, float("inf")], {"nominal": 1.0, "plusminus": 2.0},
         {"nominal": 1.0, "percent": 150}, [1e-300, 1e300], [0.8], [0.8, 1.0, 1.2], 1 + 0j]
BAD_F = ["x4", "a*x4", "sin(t)", "x1*t", "x0", "u", "y", "b*x1", "7" * 400 + "*x1",
         "1e999*x1", "sin(" * 60 + "x1" + ")" * 60, "-" * 3000 + "x1", "x1 +" * 4000 + "x1",
         "(", "__import__('os')", "x1.real", "lambda: x1", "[x1]", "x1 if x2 else x3",
         "open('x')", "\x00", "'s'", "x1 < 1", "sum(x1)", "d"]
BAD_D = ["x1", "sin(x2)", "y", "a*x4", "9" * 400, "exp(" * 60 + "t" + ")" * 60, "t.imag",
         "(", "", "t +", "b"]
SINGULAR_F = ["1/(x1 - 0.4)", "log(x1 - 0.3)", "sqrt(x1 - 0.45)", "exp(1000*x1)",
              "x1**-1", "tan(100*x1)", "1/x2", "arcsin(3*x1)", "exp(exp(x1 + 8))"]
SINGULAR_D = ["exp(1000*t)", "1/(t - 0.5)", "log(1 - t)", "tan(t)", "1/sin(t)", "exp(t**4)"]
UNKNOWN = [(("plant",), "x40"), (("plant",), "x00"), (("plant",), "rho"), (("plant",), "d1"),
           (("plant",), "n2"), (("controller",), "lam"), (("controller",), "k_b"),
           (("requirements",), "d1_bar"), (("requirements",), "d2_bar"), ((), "zz"),
           (("plant", "params"), "b"), (("plant", "params"), "x1"), (("plant", "params"), "t")]


def _set(d: dict[str, Any], path: tuple[Any, ...], value: Any) -> None:
    for p in path[:-1]:
        d = d.setdefault(p, {})
    d[path[-1]] = value


def _m_n(spec: dict[str, Any], rng: random.Random) -> None:
    spec["plant"]["n"] = rng.choice(BAD_N + [None])
    if spec["plant"]["n"] is None:
        del spec["plant"]["n"]


def _m_level_key(spec: dict[str, Any], rng: random.Random) -> None:
    table = rng.choice([("plant", "f"), ("plant", "d"), ("requirements", "kappa"),
                        ("requirements", "d_bar")])
    value = rng.choice({"f": ["0.001*sin(x1)"], "d": ["0.01"], "kappa": [0.01],
                        "d_bar": [0.01]}[table[-1]])
    node = spec
    for p in table:
        node = node.setdefault(p, {}) if isinstance(node, dict) else node
    if not isinstance(node, dict):
        raise TypeError
    if rng.random() < 0.25:  # the same level twice: "2" and 2 (or "3" and 3)
        level = rng.choice([2, 3]) if table[-1] != "f" else 2
        node[str(level)] = value
        node[level] = value
    else:
        node[rng.choice(BAD_LEVELS)] = value


def _m_bound(spec: dict[str, Any], rng: random.Random) -> None:
    name = rng.choice(["kappa", "d_bar"])
    level = "2" if name == "kappa" else "3"
    shape = rng.random()
    if shape < 0.4:
        spec["requirements"][name] = {level: rng.choice(BAD_BOUNDS)}
    elif shape < 0.7:  # a list of the wrong length (n = 3)
        spec["requirements"][name] = [0.02] * rng.choice([0, 1, 2, 4, 5, 21, 30])
    elif shape < 0.85:  # a list of the right length with one bad entry
        values: list[Any] = [0.0, 0.02, 0.3]
        values[rng.randrange(3)] = rng.choice(BAD_BOUNDS)
        spec["requirements"][name] = values
    else:  # a scalar, a string, or the level's bound left out
        spec["requirements"][name] = rng.choice([0.1, "0.1", True, {}, {"1": 0.1}])


def _m_lams(spec: dict[str, Any], rng: random.Random) -> None:
    spec["controller"]["lams"] = copy.deepcopy(rng.choice(BAD_LAMS))


def _m_controller(spec: dict[str, Any], rng: random.Random) -> None:
    key = rng.choice(["form", "rho0_min", "table"])
    if key == "form":
        spec["controller"]["form"] = rng.choice(["fast", "", "CANCEL", 1.0, True, ["cancel"]])
    elif key == "rho0_min":
        spec["controller"]["rho0_min"] = rng.choice([-1.0, float("nan"), float("inf"), "0",
                                                     10**400, True])
    else:
        spec["controller"] = rng.choice([1.0, "lams", [1.0, 2.0], True])


def _m_expr(spec: dict[str, Any], rng: random.Random) -> None:
    if rng.random() < 0.55:
        spec["plant"]["f"] = {"2": rng.choice(BAD_F)}
    else:
        spec["plant"]["d"] = {"3": rng.choice(BAD_D)}


def _m_singular(spec: dict[str, Any], rng: random.Random) -> None:
    """Finite at the trial point, singular or exploding along the run (exit 1, not 2)."""
    spec["verify"] = dict(SHORT_VERIFY)  # a short run: the blow-up comes early or not at all
    if rng.random() < 0.5:
        spec["plant"]["f"] = {"2": f"a*sin(x1) + {rng.choice(SINGULAR_F)}"}
    else:
        spec["plant"]["d"] = {"3": f"0.2 + {rng.choice(SINGULAR_D)}"}


def _m_expr_table(spec: dict[str, Any], rng: random.Random) -> None:
    which = rng.choice(["f", "d"])
    spec["plant"][which] = rng.choice(["0.01*sin(x1)", 1.0, ["x1"], True, {"2": 1.0},
                                       {"2": ""}, {"2": {"3": "x1"}}, {"2": ["x1"]}])


def _m_b(spec: dict[str, Any], rng: random.Random) -> None:
    spec["plant"]["b"] = copy.deepcopy(rng.choice(BAD_B))


def _m_state(spec: dict[str, Any], rng: random.Random) -> None:
    spec["plant"][rng.choice(["x10", "x20", "x30"])] = rng.choice(
        [float("nan"), float("inf"), "0.5", True, 10**400, 1e300, [0.5], {"x": 0.5}])


def _m_requirements(spec: dict[str, Any], rng: random.Random) -> None:
    key = rng.choice(["ybar", "rbar", "table"])
    if key == "table":
        spec["requirements"] = rng.choice([1.0, "x", [0.005]])
    else:
        spec["requirements"][key] = rng.choice([0.0, -0.005, float("nan"), float("inf"),
                                                "0.005", True, 10**400, [0.005]])


def _m_unknown(spec: dict[str, Any], rng: random.Random) -> None:
    table, key = rng.choice(UNKNOWN)
    _set(spec, (*table, key), 0.1)


def _m_param(spec: dict[str, Any], rng: random.Random) -> None:
    spec["plant"]["params"]["a"] = rng.choice([[1.0, 0.0], [-1e300, 1e300], [float("nan"), 1.0],
                                               "0.01", [0.0], True, [0.0, 10**400]])


GAINS = {"kp": 1.0, "kd": 0.1, "L": 100.0, "M1": 1.2, "M2": 0.6}


def _m_gains(spec: dict[str, Any], rng: random.Random) -> None:
    """A fixed [gains] table with one bad gain, one missing, or none that meets r_bar."""
    gains = dict(GAINS)
    shape = rng.random()
    if shape < 0.6:
        gains[rng.choice(sorted(GAINS))] = rng.choice([-1.0, 0.0, float("nan"), "1", True,
                                                        10**400, [1.0]])
    elif shape < 0.8:
        del gains[rng.choice(sorted(GAINS))]
    else:  # kp*M1 <= r_bar: no root of (16) (exit 1)
        gains["M1"] = rng.choice([0.01, 0.1, 0.4])
    spec["gains"] = rng.choice([gains, gains, "x", [1.0]])


def _m_design(spec: dict[str, Any], rng: random.Random) -> None:
    key = rng.choice(["kp", "kappa", "alpha", "margin", "lams", "lam_max", "n"])
    value = {"alpha": rng.choice(["nope", 1.0, ""]), "lams": [1.0, 2.0], "lam_max": 1.0,
             "n": 3}.get(key, rng.choice([-1.0, 0.0, float("nan"), "2", True, 10**400]))
    spec["design"] = {key: value}


def _m_infeasible(spec: dict[str, Any], rng: random.Random) -> None:
    """A valid spec with no design: kappa_2 far above what (35') certifies (exit 1)."""
    spec["requirements"]["kappa"] = {"2": rng.choice([5.0, 50.0, 1e6])}
    spec["controller"].pop("lams", None)


MUTATIONS = [_m_n, _m_n, _m_level_key, _m_level_key, _m_level_key, _m_bound, _m_bound,
             _m_lams, _m_lams, _m_controller, _m_expr, _m_expr, _m_singular, _m_expr_table,
             _m_b, _m_b, _m_state, _m_requirements, _m_unknown, _m_param, _m_infeasible,
             _m_gains, _m_design]


KEYS = {  # the keys that a spec with one mutation of a family may name (exit 2)
    "n": ("plant.n",),
    "level_key": ("plant.f", "plant.d", "requirements.kappa", "requirements.d_bar"),
    "bound": ("requirements.kappa", "requirements.d_bar"),
    "lams": ("controller.lams",),
    "controller": ("controller",),
    "expr": ("plant.f.2", "plant.d.3"),
    "singular": ("plant.f.2", "plant.d.3"),
    "expr_table": ("plant.f", "plant.d", "requirements.kappa", "requirements.d_bar"),
    "b": ("plant.b",),
    "state": ("plant.x10", "plant.x20", "plant.x30"),
    "requirements": ("requirements.ybar", "requirements.rbar", "requirements"),
    "unknown": tuple(".".join((*t, k)) for t, k in UNKNOWN),
    "param": ("plant.params.a",),
    "infeasible": (),  # a valid spec without a design: exit 1
    "gains": ("gains",),
    "design": ("design",),
}
"""The families of mutations; a spec changed by one must be refused at its own key."""


def _mutate(rng: random.Random) -> tuple[dict[str, Any], list[str]]:
    """A copy of BASE with 1 or 2 mutations, each invalid wherever it lands."""
    spec = copy.deepcopy(BASE)
    names: list[str] = []
    while len(names) < rng.choice([1, 1, 2]):
        fn = rng.choice(MUTATIONS)
        try:
            fn(spec, rng)
        except (TypeError, KeyError, AttributeError):
            continue  # an earlier mutation replaced the table this one aimed at
        names.append(fn.__name__[3:])
    return spec, names


def _python_door(data: dict[str, Any]) -> tuple[str, BaseException | None]:
    """design(DesignSpec.from_dict(data)): "spec" / "design" error, or "ok" (then verify)."""
    try:
        rd.design(rd.DesignSpec.from_dict(copy.deepcopy(data)))
    except rd.SpecError as err:
        return "spec", err
    except rd.DesignError as err:
        return "design", err
    except Exception as err:  # noqa: BLE001 - any other exception is the finding
        return "other", err
    return "ok", None


def _normalised(data: Any) -> Any:
    """``data`` as TOML gives it back: every key a string (None when keys collide)."""
    if isinstance(data, dict):
        out = {}
        for k, v in data.items():
            if str(k) in out:
                return None
            out[str(k)] = _normalised(v)
        return out
    if isinstance(data, (list, tuple)):
        return [_normalised(v) for v in data]
    return data


class Stats:
    codes: dict[int, int] = {}
    keys: set[str] = set()
    same_message = 0
    families: dict[str, int] = {}


N_FUZZ = 240
PARTS = 2


def _check_one(i: int, data: dict[str, Any], names: list[str], tmp_path: Path,
               capsys: Any) -> None:
    """Both doors on one mutated spec; an AssertionError says what went wrong."""
    where, perr = _python_door(data)
    assert where != "other", f"Python door: {type(perr).__name__}: {perr}"
    path = _write(tmp_path, data, f"c{i}.toml")
    code, err = _run(["design", str(path), "--out", str(tmp_path / "out"), "-q",
                      "--time-limit", TIME_LIMIT], capsys, limit=RUN_LIMIT)
    Stats.codes[code] = Stats.codes.get(code, 0) + 1
    assert code in (1, 2), f"exit {code}: {err}"
    assert len(err.strip().splitlines()) == 1, err
    assert "run with --debug" not in err, err  # the CLI's catch-all: an unexpected exception
    if code == 2:
        assert "key '" in err or ": error: file '" in err, err
        key = ("<file>" if ": error: file '" in err  # the file's own error: not a key's
               else err.split("key '")[1].split("'")[0])
        Stats.keys.add(key)
        if len(names) == 1 and key != "<file>":  # the key of the family, not another one
            assert any(key == k or key.startswith((f"{k}.", f"{k}[")) for k in KEYS[names[0]]), (
                f"names {key!r}: {err}")
    try:
        same_data = read_toml(path) == _normalised(data)
    except ValueError:  # not TOML (a duplicated key): the file error is its own
        same_data = False
    if same_data:
        # the two doors agree: a SpecError is exit 2 and a DesignError of the design
        # exit 1, with the same message; a design that exists fails its verification
        if where == "spec":
            assert code == 2 and str(perr) in err, (str(perr), err)
        elif where == "design":
            assert code == 1 and str(perr) in err, (str(perr), err)
        else:
            assert code == 1, err
        Stats.same_message += where != "ok"
    else:  # TOML cannot hold the dict ("2" and 2, complex): Python must refuse it by itself
        assert where != "ok", f"the Python door accepted it; the CLI said {err}"


@pytest.mark.parametrize("part", range(PARTS))
def test_seeded_fuzz_of_malformed_chain_specs(part, tmp_path, capsys):
    """The seeded sequence in PARTS parts that run in parallel (the slow specs, which reach
    the simulation, dealt out in turn)."""
    rng = random.Random(20261215)
    specs = [_mutate(rng) for _ in range(N_FUZZ)]
    Stats.codes, Stats.keys, Stats.same_message, Stats.families = {}, set(), 0, {}
    start = time.perf_counter()
    failures = []
    slow = [i for i, (_, names) in enumerate(specs) if "singular" in names]
    for i, (data, names) in enumerate(specs):
        if (slow.index(i) if i in slow else i) % PARTS != part:
            continue
        for name in names:
            Stats.families[name] = Stats.families.get(name, 0) + 1
        try:
            _check_one(i, data, names, tmp_path, capsys)
        except AssertionError as err:
            failures.append(f"spec {i} ({', '.join(names)}): {err}\n    {data}"[:1500])
    elapsed = time.perf_counter() - start
    print(f"\nchain CLI fuzz, part {part + 1}/{PARTS} of {N_FUZZ} malformed chain specs in "
          f"{elapsed:.1f} s, exit codes {Stats.codes}, 0 tracebacks; {len(Stats.keys)} keys "
          f"named; the Python door gave the CLI's message {Stats.same_message} times; "
          f"mutations {Stats.families}")
    assert not failures, f"{len(failures)} of {N_FUZZ // PARTS} specs:\n" + "\n".join(failures[:12])
    assert len(Stats.keys) >= 20  # the fuzz reaches many different keys
    assert Stats.codes.get(1, 0) >= 5  # and the design and the simulation, too


def test_the_base_spec_passes(tmp_path, capsys):
    """The fuzz's exit codes mean something: the unmutated spec designs and verifies (exit 0)."""
    path = _write(tmp_path, BASE)
    code, err = _run(["design", str(path), "--out", str(tmp_path / "out"), "-q",
                      "--time-limit", "20"], capsys, limit=60.0)
    assert code == 0, err


NAMED: dict[str, tuple[tuple[Any, ...], Any, str, str]] = {
    # case: (path, value, key named, words)
    "level given twice as '2' and 2": (("plant", "f"), {"2": "0.01*x1", 2: "0.02*x1"},
                                       "plant.f.2", "twice"),
    "kappa level given twice": (("requirements", "kappa"), {"2": 0.01, 2: 0.02},
                                "requirements.kappa.2", "twice"),
    "superscript digit as level": (("plant", "d"), {"²": "0.1"}, "plant.d.²", "integer"),
    "arabic-indic digit as level": (("plant", "d"), {"٣": "0.1"}, "plant.d.٣", "integer"),
    "x_(n+1) in f": (("plant", "f"), {"2": "x4"}, "plant.f.2", "unknown name 'x4'"),
    "complex lams": (("controller", "lams"), [1 + 1j, 2.0], "controller.lams[0]", "number"),
    "b range crossing 0": (("plant", "b"), [-0.5, 1.2], "plant.b", "b_low > 0"),
    "huge n": (("plant", "n"), 10**400, "plant.n", "from 2 to 20, got 999..."),
    "n of 1e300": (("plant", "n"), 1e300, "plant.n", "from 2 to 20, got 1e+300"),
    "n NaN": (("plant", "n"), float("nan"), "plant.n", "finite"),
    "n as a string": (("plant", "n"), "3", "plant.n", "number"),
    "kappa level above n": (("requirements", "kappa"), {"2": 0.02, "21": 0.1},
                            "requirements.kappa.21", "outside 1..3"),
    "a 5000-digit level": (("plant", "d"), {"1" * 5000: "0.1"}, "plant.d.11111111111111111...",
                           "outside 1..3"),
    "a 5000-digit kappa level": (("requirements", "kappa"), {"2": 0.02, "1" * 5000: 0.1},
                                 "requirements.kappa.11111111111111111...", "outside 1..n"),
    "kappa NaN in a list": (("requirements", "kappa"), [0.0, float("nan"), 0.0],
                            "requirements.kappa[1]", "finite"),
}


@pytest.mark.parametrize("case", sorted(NAMED))
def test_named_hostile_chain_specs(case, tmp_path, capsys):
    """The findings of the fuzz, each by name: the key and the words of the message."""
    path_in, value, key, words = NAMED[case]
    data = copy.deepcopy(BASE)
    _set(data, path_in, value)
    with pytest.raises(rd.SpecError) as err:
        rd.design(rd.DesignSpec.from_dict(data))
    assert err.value.key == key, str(err.value)
    assert words in str(err.value)
    if read_toml_roundtrips(data, tmp_path):
        code, text = _run(["design", str(tmp_path / "n.toml"), "--out", str(tmp_path / "o"),
                           "-q"], capsys)
        assert code == 2 and str(err.value) in text, text


HOSTILE_VALID: dict[str, dict[str, Any]] = {
    # valid specs at the edges: the design is refused, or the run fails or is cut short
    "lams of 1e11": {"controller": {"lams": [1e11, 1e11]}},
    "lams near the imaginary axis": {"controller": {"lams": [1e-11, 1e-6]}},
    "ybar of 1e11": {"requirements": {"ybar": 1e11}},
    "every d_bar 0": {"requirements": {"d_bar": {"3": 0.0}}},
    "f with a 1e11 gain": {"plant": {"f": {"2": "1e11*a*sin(x1)"}}},
    "b from 1e-11 to 1e11": {"plant": {"b": [1e-11, 1e11]}},
}


@pytest.mark.parametrize("case", sorted(HOSTILE_VALID))
def test_hostile_but_valid_chain_specs(case, tmp_path, capsys):
    """Edges of the valid range: exit 1 with one line (a DesignError's, or the verification's),
    never the CLI's catch-all, each within its time limit."""
    data = copy.deepcopy(BASE)
    data["verify"] = dict(SHORT_VERIFY)
    for table, values in HOSTILE_VALID[case].items():
        for key, value in values.items():
            _set(data, (table, key), value)
    where, perr = _python_door(data)
    assert where in ("design", "ok"), f"{type(perr).__name__}: {perr}"
    path = _write(tmp_path, data)
    code, err = _run(["design", str(path), "--out", str(tmp_path / "o"), "-q",
                      "--time-limit", "3"], capsys, limit=15.0)
    assert code == 1 and len(err.strip().splitlines()) == 1, err
    assert "run with --debug" not in err, err
    if where == "design":
        assert str(perr) in err


def read_toml_roundtrips(data: dict[str, Any], tmp_path: Path) -> bool:
    """Write ``data`` to n.toml; whether reading it back gives the same data."""
    path = _write(tmp_path, data, "n.toml")
    try:
        return read_toml(path) == _normalised(data)
    except ValueError:
        return False


def test_singular_along_the_run_exits_1(tmp_path, capsys):
    """Finite where the spec reader tries it, singular along the run: the simulation fails."""
    data = copy.deepcopy(BASE)
    data["plant"]["f"] = {"2": "a*sin(x1) + 1/(x1 - 0.4)"}
    data["verify"] = dict(SHORT_VERIFY)
    path = _write(tmp_path, data)
    code, err = _run(["design", str(path), "--out", str(tmp_path / "o"), "-q",
                      "--time-limit", "1"], capsys)
    assert code == 1 and "run with --debug" not in err, err


TAMPERED = {
    # a saved chain design edited by hand: (key in "surface", value, the key the error names)
    "NaN slope": ("lams", [float("nan"), 1.0], "surface.lams[0]"),
    "string slope": ("lams", ["x", 1.0], "surface.lams[0]"),
    "three slopes for n = 3": ("lams", [1.0, 1.0, 1.0], "surface.lams"),
    "a number for lams": ("lams", 1.0, "surface.lams"),
    "NaN rho_l(0)": ("rho_l.rho0", float("nan"), "surface.rho_l.rho0"),
    "negative rho_l(0)": ("rho_l.rho0", -1.0, "surface.rho_l.rho0"),
    "negative rho1": ("rho_l.rho1", -0.5, "surface.rho_l.rho1"),
    "unknown form": ("rho_l.form", "zzz", "surface.rho_l.form"),
    "b_low 0": ("rho_l.b_low", 0.0, "surface.rho_l.b_low"),
    "rbar missing": ("rho_l.rbar", None, "surface.rho_l.rbar"),
    "unknown rho_l key": ("rho_l.rho2", 1.0, "surface.rho_l.rho2"),
}


@pytest.fixture(scope="module")
def saved_chain_design(tmp_path_factory) -> dict[str, Any]:
    path = tmp_path_factory.mktemp("saved") / "design.toml"
    rd.design(copy.deepcopy(BASE)).save(path)
    return read_toml(path)


@pytest.mark.parametrize("case", sorted(TAMPERED))
def test_tampered_saved_chain_design_is_refused(case, saved_chain_design, tmp_path):
    """A saved chain design's surface is used as it is: every value of it is checked on load."""
    key, value, named = TAMPERED[case]
    data = copy.deepcopy(saved_chain_design)
    node = data["surface"]
    *head, last = key.split(".")
    for part in head:
        node = node[part]
    if value is None:
        del node[last]
    else:
        node[last] = value
    path = _write(tmp_path, data, "design.toml")
    with pytest.raises(rd.SpecError, match=f"key '{re.escape(named)}'"):
        rd.load(path)
    rd.load(_write(tmp_path, saved_chain_design, "ok.toml"))  # the untouched file loads


@settings(max_examples=300, deadline=None)
@given(st.one_of(st.text(max_size=30), st.integers(), st.floats(), st.booleans(),
                 st.from_regex(r"-?[0-9]{1,30}", fullmatch=True)), st.integers(2, 20))
def test_a_level_key_is_a_level_or_a_named_error(level, n):
    """Any key of a level table is a level in 1..n, written as an integer, or a SpecError
    naming the table and the key (cut to 20 characters), nothing else."""
    try:
        value = level_of("plant.f", level, n)
    except rd.SpecError as err:
        assert err.key.startswith("plant.f.") and len(err.key) <= len("plant.f.") + 20
        return
    assert 1 <= value <= n
    assert value == level or str(value) == level  # no other spelling of a level passes
