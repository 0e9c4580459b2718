"""C for real processors: ``real="float"`` is single precision throughout, files are written safely.

* Every exported form compiles with ``-std=c99 -Wall -Wextra -Werror -pedantic
  -Wdouble-promotion -Wfloat-conversion`` for x86-64 and for Cortex-M4 (hard float), calls only
  single-precision libm functions (no ``pow``, no ``__aeabi_d*`` software double routine) and
  has a static, bounded stack (``-fstack-usage``).
* The header declares only what the form uses (an explicit controller names no ``b_hat``,
  ``MAX_ITER`` or ``NO_CONVERGENCE``).
* ``export_c`` refuses to overwrite without ``overwrite=True``, never writes through a symbolic
  link, refuses standard header names, keywords, reserved prefixes and over-long names.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest
from test_codegen_robust import forms, make

import robustpi as rp
import robustpi.codegen as cg
from robustpi.cli.main import main

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wdouble-promotion",
          "-Wfloat-conversion", "-c", "-fstack-usage"]
M4 = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16", "-Os"]
FLOAT_LIBM = {"atanf", "tanhf", "expf", "sqrtf", "hypotf", "fabsf"}


def arm_gcc() -> str:
    """arm-none-eabi-gcc, or a skip where apt cannot install it (.ci/run installs it)."""
    cc = shutil.which("arm-none-eabi-gcc")
    if cc is None:
        if shutil.which("apt-get") is None:
            pytest.skip("arm-none-eabi-gcc is not installed and apt-get is unavailable here")
        pytest.fail("arm-none-eabi-gcc missing: install gcc-arm-none-eabi (see .ci/run)")
    return cc


def stack_lines(su: Path) -> list[tuple[str, int, str]]:
    out = []
    for line in su.read_text().splitlines():
        where, size, kind = line.rsplit("\t", 2)
        out.append((where, int(size), kind))
    return out


@pytest.mark.parametrize(("key", "method"), forms())
def test_float_c_is_single_precision(tmp_path, key, method):
    d = make(key, method)
    h, c = cg.export_c(d, tmp_path, name="fc", real="float")
    text = h.read_text() + c.read_text()
    assert "double" not in text and "pow" not in text
    assert "typedef float fc_real;" in text
    assert "const fc_real *in, fc_real *u" in text
    for cc, extra, tag in (("gcc", ["-O2"], "x86"), (arm_gcc(), M4, "m4")):
        obj = tmp_path / f"fc_{tag}.o"
        res = subprocess.run([cc, *STRICT, *extra, str(c), "-o", str(obj)], cwd=tmp_path,
                             capture_output=True, text=True, timeout=60)
        assert res.returncode == 0, res.stderr
        su = stack_lines(obj.with_suffix(".su"))
        assert su and all(kind == "static" for _, _, kind in su), su  # bounded, no alloca/VLA
        assert max(size for _, size, _ in su) <= 256
    nm = subprocess.run(["arm-none-eabi-nm", "-u", str(tmp_path / "fc_m4.o")],
                        capture_output=True, text=True, check=True).stdout.split()
    undefined = {s for s in nm if s != "U"}
    assert undefined <= FLOAT_LIBM, undefined  # no __aeabi_d* (software double), no powf


@pytest.mark.parametrize(("key", "method"), forms())
def test_double_c_compiles_strictly(tmp_path, key, method):
    """real='double' compiles under the same strict flags on x86-64 (the delay-compensated forms
    included): no implicit promotion or narrowing conversion anywhere."""
    _, c = cg.export_c(make(key, method), tmp_path, name="dc")
    res = subprocess.run(["gcc", *STRICT, "-O2", str(c), "-o", str(tmp_path / "dc.o")],
                         cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr


def test_no_recursion(tmp_path):
    """The call graph of the generated C is acyclic (-fcallgraph-info, GCC >= 10)."""
    d = make("chain6", "estimate")
    _, c = cg.export_c(d, tmp_path, name="cg", real="float")
    subprocess.run(["gcc", "-std=c99", "-O0", "-c", "-fcallgraph-info", str(c), "-o",
                    str(tmp_path / "cg.o")], cwd=tmp_path, check=True, timeout=60)
    edges: dict[str, set[str]] = {}
    for line in (tmp_path / "cg.ci").read_text().splitlines():
        if line.strip().startswith("edge:"):
            src = line.split('sourcename: "')[1].split('"')[0]
            dst = line.split('targetname: "')[1].split('"')[0]
            edges.setdefault(src, set()).add(dst)
    assert edges

    def reach(a: str, seen: set[str]) -> set[str]:
        for b in edges.get(a, ()):
            if b not in seen:
                seen.add(b)
                reach(b, seen)
        return seen

    assert not any(a in reach(a, set()) for a in edges)


def test_header_declares_only_what_the_form_uses(tmp_path):
    ex = cg.export_c(make("pend", "explicit"), tmp_path, name="ex")[0].read_text()
    for absent in ("B_HAT", "MAX_ITER", "NO_CONVERGENCE", "b_hat"):
        assert absent not in ex
    im = cg.export_c(make("pend", "implicit"), tmp_path, name="im")[0].read_text()
    for present in ("IM_B_HAT", "IM_MAX_ITER 60", "IM_STATUS_NO_CONVERGENCE 1",
                    "IM_STATUS_NONFINITE_RESULT 3", "IM_U_MAX 20.0", "worst case"):
        assert present in im
    lpi = cg.export_c(make("lpi", "implicit"), tmp_path, name="lp")[0].read_text()
    assert "LP_B_HAT" in lpi and "MAX_ITER" not in lpi  # closed-form implicit: no iteration


def test_export_refuses_to_overwrite(tmp_path):
    d = make("pend", "implicit")
    hand = tmp_path / "ctl.c"
    hand.write_text("/* hand-written */\n")
    with pytest.raises(FileExistsError, match="overwrite=True"):
        cg.export_c(d, tmp_path, name="ctl")
    assert hand.read_text() == "/* hand-written */\n" and not (tmp_path / "ctl.h").exists()
    h, c = cg.export_c(d, tmp_path, name="ctl", overwrite=True)
    assert "generated by robustpi" in c.read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ctl.c", "ctl.h"]  # no temporaries
    with pytest.raises(ValueError, match="'overwrite'"):
        cg.export_c(d, tmp_path, name="ctl", overwrite="yes")


def test_export_never_follows_a_symlink(tmp_path):
    d = make("pend", "explicit")
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    os.symlink(victim, tmp_path / "ctl.h")
    for overwrite in (False, True):
        with pytest.raises(ValueError, match="symbolic link"):
            cg.export_c(d, tmp_path, name="ctl", overwrite=overwrite)
    assert victim.read_text() == "precious\n" and not (tmp_path / "ctl.c").exists()
    os.symlink(tmp_path / "nowhere", tmp_path / "dang.c")  # a dangling link too
    with pytest.raises(ValueError, match="symbolic link"):
        cg.export_c(d, tmp_path, name="dang", overwrite=True)


@pytest.mark.parametrize(("name", "match"), [
    ("math", "shadow <math.h>"), ("stdio", "shadow"), ("STDINT", "shadow"), ("int", "keyword"),
    ("_ctl", "starting with a letter"), ("1bad", "C identifier"), ("a-b", "C identifier"),
    ("strain", "C library reserves"), ("isok", "C library reserves"), ("x" * 25, "at most 24"),
    ("x" * 300, "24"),
    (None, "C identifier"),
])
def test_export_refuses_bad_names(tmp_path, name, match):
    with pytest.raises(ValueError, match=match):
        cg.export_c(make("smc", "explicit"), tmp_path, name=name)
    assert not any(tmp_path.iterdir())


def test_cli_export_c_force(tmp_path, capsys):
    """export-c refuses to replace its own earlier output unless --force (exit 1, one line)."""
    spec = Path(__file__).parents[1] / "examples" / "specs" / "chain6.toml"
    args = ["export-c", str(spec), "--Ts", "0.001", "--out", str(tmp_path), "--name", "c6"]
    assert main(args) == 0
    first = (tmp_path / "c6.c").read_text()
    (tmp_path / "c6.c").write_text("/* edited */\n")
    capsys.readouterr()
    assert main(args) == 1
    assert "exists" in capsys.readouterr().err and (tmp_path / "c6.c").read_text() == \
        "/* edited */\n"
    assert main([*args, "--force"]) == 0 and (tmp_path / "c6.c").read_text() == first
    with pytest.raises(SystemExit) as usage:  # a bad name: usage error, before any work
        main([*args[:-1], "math"])
    assert usage.value.code == 2


def _flat(path: Path) -> str:
    """A header's text with the comment's line breaks and margins removed."""
    return " ".join(path.read_text().replace("\n *", " ").split())


def test_delay_compensated_header(tmp_path):
    """The compensated block's header says what the step computes and the state layout; an
    uncompensated delayed block says its law is the undelayed one."""
    ctrl = make("pend", "delay_est").discretization.source
    d = rp.digital.discretize(ctrl, 0.01, "implicit", b_hat=0.8, delay=1,
                              estimate_disturbance=True)
    text = _flat(cg.export_c(d, tmp_path, name="dl")[0])
    for part in ("(D1')-(D2')", "#define DL_DELAY 1.0", "#define DL_ESTIMATE_FILTER 0.5",
                 "State dl_state, in this order: z (the integral state); s_prev",
                 "w_hat (the filtered disturbance estimate)", "delay 1.0 sample(s) compensated"):
        assert part in text, part
    plain = rp.digital.discretize(ctrl, 0.01, "implicit", b_hat=0.8, delay=1, compensate=False)
    text = _flat(cg.export_c(plain, tmp_path, name="un")[0])
    assert "not compensated: the step is the undelayed law" in text and "UN_DELAY" not in text
