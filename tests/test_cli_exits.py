"""The command line's exit codes and messages: the audit's small things.

Claims: the top-level help lists every command; ``--debug`` adds the traceback but never
changes the exit code; a bad argument exits 2 before any work (nothing printed on stdout,
nothing written); a missing or unreadable spec file is named as a file; a 5000-digit
integer in a spec is a one-line exit 2 naming the file and the line; ``--b-hat`` is a gain,
not a time.
"""

from __future__ import annotations

import argparse
import textwrap
from pathlib import Path

import pytest

from robustpi.cli import build_parser, main

SPEC = textwrap.dedent("""
    [plant]
    kind = "first_order"
    rho = "0.5*sin(t)"
    y0 = 0.2

    [requirements]
    rbar = 0.5
    ybar = 0.01

    [verify]
    t_final = 2.0
    n_points = 101
""")


def _spec(tmp_path: Path, text: str = SPEC) -> Path:
    path = tmp_path / "spec.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    try:
        code = main(argv)
    except SystemExit as stop:  # argparse
        code = stop.code
    out = capsys.readouterr()
    return code, out.out, out.err


def test_top_level_help_lists_every_command(capsys):
    parser = build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert {"reproduce", "design", "export-c"} <= set(commands.choices)
    code, out, _ = _run(["--help"], capsys)
    assert code == 0
    for name in commands.choices:
        assert f"    {name}" in out, f"{name} missing from the help:\n{out}"


def _cases(tmp_path: Path) -> dict[str, tuple[list[str], int]]:
    good = _spec(tmp_path)
    bad_key = tmp_path / "bad_key.toml"
    bad_key.write_text(SPEC.replace("ybar = 0.01", "ybar = -1"), encoding="utf-8")
    infeasible = tmp_path / "infeasible.toml"
    infeasible.write_text(SPEC.replace('rho = "0.5*sin(t)"', 'rho = "1/(y - 0.2)"'),
                          encoding="utf-8")
    out = str(tmp_path / "out")
    return {
        "invalid spec": (["design", str(bad_key), "--out", out, "-q"], 2),
        "missing file": (["design", str(tmp_path / "nope.toml"), "--out", out, "-q"], 2),
        "output folder is a file": (["design", str(good), "--out", str(good), "-q"], 2),
        "failed simulation": (["design", str(infeasible), "--out", out, "-q"], 1),
        "unknown example": (["reproduce", "--only", "nonesuch", "--out", out, "-q"], 2),
    }


@pytest.mark.parametrize("case", ["invalid spec", "missing file", "output folder is a file",
                                  "failed simulation", "unknown example"])
def test_debug_never_changes_the_exit_code(case, tmp_path, capsys):
    argv, want = _cases(tmp_path)[case]
    code, _, err = _run(argv, capsys)
    assert code == want, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    line = err.strip()
    code, _, err = _run([*argv, "--debug"], capsys)
    assert code == want, err
    if want == 1 or "cannot" in line or "key" in line or "file" in line:
        assert "Traceback" in err
    # the same one-line verdict closes the output (without the --debug hint)
    assert err.strip().splitlines()[-1] == line.replace(
        " (run with --debug for the traceback)", "")


@pytest.mark.parametrize("name", ["3bad", "bad-name", "math", "stdio", "__x", "_Upper",
                                  "a" * 300, ""])
def test_bad_name_exits_2_before_any_work(name, tmp_path, capsys):
    out = tmp_path / "out"
    code, stdout, err = _run(["export-c", str(_spec(tmp_path)), "--Ts", "0.01", "--out",
                              str(out), "--name", name], capsys)
    assert code == 2, err
    assert "error: argument --name" in err.strip().splitlines()[-1]  # after argparse's usage
    assert stdout == "", "nothing may be computed or printed for a bad argument"
    assert not out.exists()


def test_missing_spec_file_is_named_as_a_file(tmp_path, capsys):
    missing = tmp_path / "nope.toml"
    code, _, err = _run(["design", str(missing), "--out", str(tmp_path / "o")], capsys)
    assert code == 2
    assert f"file '{missing}' cannot be read" in err and "No such file" in err
    assert "<file>" not in err and "key '" not in err


def test_5000_digit_integer_in_a_spec_is_a_clean_exit_2(tmp_path, capsys):
    path = _spec(tmp_path, SPEC.replace("y0 = 0.2", "y0 = " + "9" * 5000))
    code, _, err = _run(["design", str(path), "--out", str(tmp_path / "o"), "-q"], capsys)
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and len(err) < 400
    assert f"file '{path}'" in err and "line 5" in err and "4300 digits" in err


@pytest.mark.parametrize(("value", "ok"), [("1e6", True), ("0.5", True), ("0", False),
                                           ("-2", False), ("nan", False), ("inf", False),
                                           ("x", False)])
def test_b_hat_is_checked_as_a_gain(value, ok, tmp_path, capsys):
    out = tmp_path / "out"
    code, stdout, err = _run(["export-c", str(_spec(tmp_path)), "--Ts", "0.01", "--out",
                              str(out), "--b-hat", value, "--method", "implicit"], capsys)
    if ok:
        assert code in (0, 1), err  # a verdict, not a usage error
        assert "b_hat = " in stdout
    else:
        assert code == 2 and "--b-hat" in err
        assert "seconds" not in err
        assert stdout == ""
