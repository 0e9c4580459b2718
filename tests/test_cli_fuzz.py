"""CLI fuzz (issue 12 item 3): malformed specs exit 1 or 2 with one line, never a traceback.

A seeded generator mutates a valid spec in ways that are invalid for every
key they touch (wrong types, non-finite or out-of-range numbers, 400-digit
integers, unknown keys, missing tables, garbage expressions); each spec runs
through ``robustpi design`` in-process and must exit 2 (or 1, if it reaches
the design) with a one-line message on stderr. The named cases of the issue
(hangs, singular perturbations, huge literals and sizes, a FIFO, a bad
``--out``) run as well, each bounded in time, some through a real process.
The count of specs and of tracebacks (0) is printed.
"""

from __future__ import annotations

import copy
import os
import random
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robustpi.cli import main
from robustpi.design import SpecError
from robustpi.design.expressions import compile_expression
from robustpi.design.tomlio import dumps

BASE: dict[str, Any] = {
    "title": "fuzz",
    "plant": {"kind": "first_order", "rho": "a*sin(t) + 0.3", "y0": 0.3,
              "params": {"a": [0.3, 0.5], "b": {"nominal": 0.5, "plusminus": 0.1}}},
    "reference": {"kind": "sinusoid", "amplitude": 0.5, "omega": 0.5},
    "requirements": {"rbar": 1.2, "ybar": 0.02},
    "design": {"kp": 3.0, "alpha": "arctan"},
    "verify": {"t_final": 3.0, "after": 1.5, "n_points": 101, "samples": 2, "seed": 1},
}
TIME_LIMIT = "3"  # --time-limit of every run: a hang must end within seconds

BAD_NUMBERS = ["3", True, float("nan"), float("inf"), -float("inf"), 10**400, -(10**400),
               1e13, [1.0, 2.0, 3.0], {"x": 1.0}, "", [], [[1.0]]]
GARBAGE = ["", "(", "a +", "__import__('os')", "a.__class__", "lambda: 1", "[a]", "a[0]",
           "f'{a}'", "(a := 1)", "c*sin(t)", "sin(t, y, y)", "1" * 400, "9" * 20,
           "-" * 2000 + "a", "sin(" * 60 + "t" + ")" * 60, "sum(x for x in t)", "'a'",
           "a if y else t", "y < 1", "not y", "a and y", "min(y)", "open('x')", "\x00",
           "1e999", "a ** 'b'", "{a}", "a, y", "print(a)", "exec('1')"]


def _leaves(d: dict[str, Any], path: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    out = []
    for k, v in d.items():
        if isinstance(v, dict) and k not in ("b",):
            out += _leaves(v, (*path, k))
        else:
            out.append((*path, k))
    return out


def _set(d: dict[str, Any], path: tuple[str, ...], value: Any) -> None:
    for p in path[:-1]:
        d = d[p]
    d[path[-1]] = value


def _mutate(rng: random.Random) -> dict[str, Any]:
    """A copy of BASE with 1 to 3 mutations, each invalid wherever it lands."""
    spec = copy.deepcopy(BASE)
    want, applied = rng.randint(1, 3), 0
    while applied < want:
        try:
            applied += _mutate_once(spec, rng)
        except (TypeError, KeyError, AttributeError, IndexError):
            continue  # an earlier mutation replaced the table this one aimed at
    return spec


def _mutate_once(spec: dict[str, Any], rng: random.Random) -> int:
    leaves = _leaves(spec)
    kind = rng.choice(["number", "number", "string", "unknown", "delete", "expr", "table"])
    path = rng.choice(leaves)
    value: Any = spec
    for p in path:
        value = value[p]
    if kind == "unknown":
        table = rng.choice([(), ("plant",), ("verify",), ("design",), ("reference",),
                            ("requirements",)])
        _set(spec, (*table, f"zz{rng.randint(0, 99)}"), 1.0)
    elif kind == "delete":
        target = rng.choice([("plant", "kind"), ("plant", "rho"), ("requirements", "ybar"),
                             ("requirements", "rbar"), ("plant",), ("requirements",)])
        node = spec
        for p in target[:-1]:
            node = node[p]
        del node[target[-1]]
    elif kind == "expr":
        spec["plant"]["rho"] = rng.choice(GARBAGE)
    elif kind == "table":
        spec[rng.choice(["plant", "requirements", "verify", "design"])] = rng.choice(
            [1.0, "x", [1.0], True])
    elif isinstance(value, str) and path[-1] in ("kind", "alpha"):
        _set(spec, path, rng.choice([f"{value}_x", 3.0, "", "NONE"]))
    elif isinstance(value, str) and path[-1] == "rho":
        _set(spec, path, rng.choice(GARBAGE))
    elif isinstance(value, (int, float, list)) and not isinstance(value, bool) and path[-1] not in (
        "title",
    ):
        _set(spec, path, rng.choice(BAD_NUMBERS))
    else:
        return 0
    return 1


class Stats:
    runs = 0
    tracebacks = 0
    codes: dict[int, int] = {}


def _run(argv: list[str], capsys: Any, limit: float = 20.0) -> tuple[int, str]:
    """Run the CLI in-process; ``limit`` bounds its CPU seconds (a load-independent hang guard)."""
    start = time.process_time()
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse: usage errors exit 2 with a usage line
        code = exc.code
    elapsed = time.process_time() - start
    out = capsys.readouterr()
    text = out.err + out.out
    Stats.runs += 1
    Stats.codes[code] = Stats.codes.get(code, 0) + 1
    if "Traceback" in text:
        Stats.tracebacks += 1
    assert "Traceback" not in text, text[-2000:]
    assert elapsed < limit, f"{argv}: {elapsed:.1f} s of CPU"
    return code, out.err


def _write(tmp_path: Path, data: Any, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    try:
        text = dumps(data)
    except TypeError:
        text = str(data)
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    return path


N_FUZZ = 400


def test_seeded_fuzz_of_malformed_specs(tmp_path, capsys):
    rng = random.Random(20261215)
    seen_keys = set()
    for i in range(N_FUZZ):
        data = _mutate(rng)
        path = _write(tmp_path, data, f"s{i}.toml")
        code, err = _run(["design", str(path), "--out", str(tmp_path / "out"), "-q",
                          "--time-limit", TIME_LIMIT], capsys)
        if code == 0:
            # the mutations are invalid wherever they land; a pass means one was not
            pytest.fail(f"spec {i} passed: {data}")
        assert code in (1, 2), (code, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        if code == 2 and "key '" in err:
            seen_keys.add(err.split("key '")[1].split("'")[0])
    print(f"\nCLI fuzz: {N_FUZZ} malformed specs, exit codes {Stats.codes}, "
          f"{Stats.tracebacks} tracebacks; keys named: {len(seen_keys)}")
    assert len(seen_keys) >= 15  # the fuzz reaches many different keys


NAMED = {
    "t_final = 1e300": (("t_final = 3.0", "t_final = 1e300"), 2, "verify.t_final"),
    "omega = 1e12": (("omega = 0.5", "omega = 1e12"), 2, "reference.omega"),
    "rho = 1/(y-0.2)": (('rho = "a*sin(t) + 0.3"', 'rho = "1/(y - 0.2)"'), 1, None),
    "rho = log(y)": (('rho = "a*sin(t) + 0.3"', 'rho = "log(y)"'), 1, None),
    "rho = exp(1000*t)": (('rho = "a*sin(t) + 0.3"', 'rho = "exp(1000*t)"'), 1, None),
    "rho = sin(1e9*t) (a hang)": (('rho = "a*sin(t) + 0.3"', 'rho = "sin(1e9*t)"'), 1,
                                  "time limit"),
    "400-digit literal in rho": (('rho = "a*sin(t) + 0.3"', f'rho = "{"7" * 400}*y"'), 2,
                                 "plant.rho"),
    "400-digit integer": (("y0 = 0.3", f"y0 = {'9' * 400}"), 2, "plant.y0"),
    "5000-digit integer": (("y0 = 0.3", f"y0 = {'9' * 5000}"), 2, "4300 digits"),
    "5000-digit integer in a table": (("a = [0.3, 0.5]", f"a = [0.3, {'5' * 5000}]"), 2,
                                      "4300 digits"),
    "deeply nested expression": (('rho = "a*sin(t) + 0.3"',
                                  'rho = "' + "sin(" * 50 + "y" + ")" * 50 + '"'), 2,
                                 "plant.rho"),
    "deeply nested TOML": (("y0 = 0.3", "y0 = " + "[" * 3000 + "]" * 3000), 2,
                           "nested too deeply"),
    "huge range": (("a = [0.3, 0.5]", "a = [-1e300, 1e300]"), 2, "plant.params.a"),
    "huge point count": (("n_points = 101", "n_points = 1000000000"), 2, "verify.n_points"),
    "huge sample count": (("samples = 2", "samples = 5000000"), 2, "verify.samples"),
    "2^13 corners": (("[plant.params]", "[plant.params]\n" + "\n".join(
        f"c{i} = [0.0, 1.0]" for i in range(13))), 2, "plant.params"),
}


@pytest.fixture
def base_toml() -> str:
    return dumps(BASE).replace("a = [0.3, 0.5]", "a = [0.3, 0.5]")


@pytest.mark.parametrize("case", sorted(NAMED))
def test_named_cases_of_the_issue(case, tmp_path, capsys, base_toml):
    (old, new), want, needle = NAMED[case]
    assert old in base_toml, old
    path = tmp_path / "spec.toml"
    path.write_text(base_toml.replace(old, new), encoding="utf-8")
    code, err = _run(["design", str(path), "--out", str(tmp_path / "out"), "-q",
                      "--time-limit", TIME_LIMIT], capsys)
    assert code == want, err
    assert len(err.strip().splitlines()) <= 1
    if needle:
        assert needle in err


def test_output_folder_that_is_a_file_or_unwritable(tmp_path, capsys, base_toml):
    spec = tmp_path / "spec.toml"
    spec.write_text(base_toml, encoding="utf-8")
    afile = tmp_path / "afile"
    afile.write_text("x")
    code, err = _run(["design", str(spec), "--out", str(afile), "-q"], capsys)
    assert code == 2 and "not a directory" in err
    code, err = _run(["design", str(spec), "--out", str(afile / "sub"), "-q"], capsys)
    assert code == 2 and "--out" in err
    if os.geteuid() != 0:  # root writes everywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        code, err = _run(["design", str(spec), "--out", str(ro / "x"), "-q"], capsys)
        assert code == 2 and "cannot write" in err


@pytest.mark.parametrize("argv", [
    ["design"], ["design", "x.toml", "--time-limit", "-1"], ["design", "x.toml", "--bogus"],
    ["reproduce", "-j", "x"], ["frobnicate"], ["design", "/nonexistent.toml"],
    ["design", "/"], ["design", "/dev/null"],
])
def test_bad_command_lines_exit_2(argv, capsys):
    code, err = _run(argv, capsys)
    assert code == 2, err


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_fifo_spec_and_debug_through_the_real_process(tmp_path):
    """A FIFO as spec ends at once (exit 2); --debug shows the traceback it hides."""
    fifo = tmp_path / "spec.toml"
    os.mkfifo(fifo)
    env = dict(os.environ, MPLBACKEND="Agg")
    # the timeout is the hang guard: reading a FIFO with no writer would block forever
    proc = subprocess.run([sys.executable, "-m", "robustpi.cli", "design", str(fifo)],
                          capture_output=True, text=True, timeout=60, env=env)
    assert proc.returncode == 2 and "not a regular file" in proc.stderr
    assert "Traceback" not in proc.stderr
    spec = tmp_path / "bad.toml"
    spec.write_text(dumps(BASE).replace("kp = 3.0", "kp = -3.0"), encoding="utf-8")
    proc = subprocess.run([sys.executable, "-m", "robustpi.cli", "design", str(spec), "--debug",
                           "--out", str(tmp_path / "o")], capture_output=True, text=True,
                          timeout=60, env=env)
    assert proc.returncode != 0 and "Traceback" in proc.stderr
    assert "key 'design.kp': must be positive, got -3" in proc.stderr


_TOKENS = ["a", "y", "t", "b", "(", ")", "+", "-", "*", "/", "**", "%", "sin", "exp", "log",
           ",", ".", "[", "]", "1", "0", "1e308", "9" * 30, "__class__", "lambda", ":", "=",
           "'s'", " ", "pi", "e", "if", "else", "for", "in", "@", "~", "<", "and"]


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(_TOKENS), max_size=40))
def test_expressions_compile_or_raise_spec_error(tokens):
    """Any token soup either compiles inside the sandbox or raises SpecError, nothing else."""
    text = "".join(tokens)
    try:
        expr = compile_expression(text, {"a", "y", "t", "b"}, "plant.rho")
    except SpecError as err:
        assert err.key == "plant.rho"
        return
    assert expr.names <= {"a", "y", "t", "b", "pi", "e"}


_HOSTILE = ["1/(y - {c})", "log(y + {c})", "exp({k}*t)", "sin({k}*t)", "y**{p}", "{k}*y",
            "sqrt(y - {c})", "tan({k}*y)", "1/sin({k}*t)", "exp(y*{k})", "arcsin(y*{k})",
            "{c}*sign(sin({k}*t))", "cosh({k}*y)", "y % {c}"]


def test_seeded_fuzz_of_hostile_but_valid_perturbations(tmp_path, capsys):
    """Expressions that compile but blow up, crawl or chatter along the run: exit 0 or 1,
    one line, never a traceback, each within its time limit."""
    rng = random.Random(7)
    codes = {}
    for i in range(8):
        terms = [rng.choice(_HOSTILE).format(c=rng.choice([0.1, 0.25, 1.0]),
                                             k=rng.choice([10, 1e3, 1e6]),
                                             p=rng.choice([-1, 0.5, 7]))
                 for _ in range(rng.randint(1, 2))]
        data = copy.deepcopy(BASE)
        data["plant"]["rho"] = " + ".join(terms)
        data["verify"] = {"t_final": 2.0, "after": 1.0, "n_points": 51}
        path = _write(tmp_path, data, f"h{i}.toml")
        code, err = _run(["design", str(path), "--out", str(tmp_path / "out"), "-q",
                          "--time-limit", "2"], capsys, limit=30.0)
        codes[code] = codes.get(code, 0) + 1
        assert code in (0, 1, 2)
        if code:
            assert len(err.strip().splitlines()) == 1, err
    print(f"\nhostile perturbations: exit codes {codes}")
