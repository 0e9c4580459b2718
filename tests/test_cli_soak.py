"""Soak test: the CLI and the API in a loop, random valid and invalid inputs, for a bounded time.

For ``ROBUSTPI_SOAK_SECONDS`` seconds (default 60), in one process, each round picks one of:

* a valid small first-order spec through ``robustpi design`` (in-process ``main``): exit 0
  or 1 (a verdict), one-line stderr on 1;
* a mutated spec (a random key given a random, mostly invalid value) through ``robustpi
  design``: exit 2 or 1 with one line on stderr, no traceback, nothing written for exit 2
  (or exit 0 where the value happens to be valid, which the API must then accept too);
* the same kinds through the API (``rd.design``, ``Design.save``, ``rd.load``): a result, or
  SpecError / DesignError, never another exception;
* a design's report written while a timer interrupts it at a random moment (as Ctrl-C
  would): every file in the folder is then whole (the old version or the new one) and no
  temporary file is left;
* ``rp.simulate`` with a random valid or invalid argument: a result, or a ValueError that
  names the argument.

After every round the output folder holds only whole files. The resident memory (RSS) is
sampled through the run; it must stay flat: the median of the last quarter of the samples
exceeds that of the second quarter (after the warm-up) by less than 25 MB.
"""

from __future__ import annotations

import copy
import gc
import math
import os
import random
import signal
import statistics
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import robustpi as rp
import robustpi.design as rd
from robustpi.cli import main
from robustpi.design import DesignError, SpecError
from robustpi.design.tomlio import dumps
from robustpi.paper import example1

SOAK_SECONDS = float(os.environ.get("ROBUSTPI_SOAK_SECONDS", "60"))
"""How long the soak runs (seconds); CI runs the default 60."""

RSS_GROWTH = 25e6
"""Allowed growth of the median RSS from the second to the last quarter of the run (bytes)."""

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not hasattr(signal, "setitimer"), reason="needs setitimer")]

RHOS = ["0.5*sin(t)", "a*sin(t) + 0.1*sin(y)", "0.3*cos(2*t) + a*0.1", "a*tanh(y) + 0.2"]
JUNK: list[Any] = ["x", -1, 0, 1e300, float("nan"), float("inf"), True, [1, 2], {}, "9" * 30,
                   "__import__('os')", 10**400, -1e-300, {"a": "b"}]
KEYS = [("plant", "rho"), ("plant", "y0"), ("plant", "kind"), ("plant", "params", "a"),
        ("requirements", "rbar"), ("requirements", "ybar"), ("verify", "t_final"),
        ("verify", "n_points"), ("verify", "after"), ("verify", "samples"), ("design", "kp"),
        ("reference", "omega"), ("title",), ("verify", "seed")]


def _valid(rng: random.Random) -> dict[str, Any]:
    rho = rng.choice(RHOS)
    spec: dict[str, Any] = {
        "title": f"soak {rng.randrange(10**6)}",
        "plant": {"kind": "first_order", "rho": rho, "y0": round(rng.uniform(-0.5, 0.5), 3)},
        "requirements": {"rbar": round(rng.uniform(0.6, 1.5), 3),
                         "ybar": round(rng.uniform(0.005, 0.05), 4)},
        "verify": {"t_final": 2.0, "after": 1.0, "n_points": 101, "samples": rng.randrange(3)},
    }
    if "a" in rho:
        spec["plant"]["params"] = {"a": [0.2, 0.4]}
    if rng.random() < 0.5:
        spec["reference"] = {"kind": "sinusoid", "amplitude": 0.5, "omega": 0.5}
    return spec


def _invalid(rng: random.Random) -> dict[str, Any]:
    spec = _valid(rng)
    path = rng.choice(KEYS)
    node = spec
    for k in path[:-1]:
        node = node.setdefault(k, {})
    node[path[-1]] = rng.choice(JUNK)
    return spec


def _rss() -> int:
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError):  # pragma: no cover - no /proc
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


_PNG_END = b"IEND\xaeB`\x82"


def _assert_whole(folder: Path) -> int:
    """Every file under ``folder`` is complete; no temporary file. Returns the file count."""
    n = 0
    for p in folder.rglob("*"):
        if not p.is_file():
            continue
        n += 1
        assert not p.name.startswith("."), f"temporary file left: {p}"
        data = p.read_bytes()
        if p.suffix == ".png":
            assert data.startswith(b"\x89PNG") and data.endswith(_PNG_END), f"half PNG: {p}"
        elif p.suffix == ".html":
            assert data.endswith(b"</html>\n"), f"half HTML: {p}"
        elif p.suffix == ".md":
            assert data.startswith(b"# ") and data.endswith(b"\n"), f"half Markdown: {p}"
        elif p.suffix == ".toml":
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", rd.DesignCheckWarning)
                rd.load(p)  # raises on a truncated file
    return n


class _Alarm(BaseException):
    """The interrupt: a BaseException, as KeyboardInterrupt is, so that no library's broad
    ``except Exception`` swallows it and carries on with half-updated state (matplotlib
    did, then failed on a transform the interrupt left half-computed)."""


def _interrupted_report(d: rd.Design, verification: Any, out: Path, rng: random.Random) -> None:
    import matplotlib.pyplot as plt

    def ring(signum, frame):
        raise _Alarm

    old = signal.signal(signal.SIGALRM, ring)
    signal.setitimer(signal.ITIMER_REAL, rng.uniform(0.0, 0.4))
    try:
        d.report(out, verification=verification)
    except _Alarm:
        pass
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
        plt.close("all")  # a figure interrupted while drawn is left open in pyplot


def _cli(argv: list[str], capsys) -> tuple[int, str]:
    code = main(argv)
    return code, capsys.readouterr().err


def _simulate_round(rng: random.Random) -> None:
    plant = rp.plants.first_order(lambda y, t, p: p["a"] * np.sin(t) + 0 * y, params={"a": 0.5})
    ctrl = rp.controllers.robust_pi(example1.GAINS)
    import control as ct

    loop = ct.interconnect([plant, ctrl], inplist=[], outlist=["plant.y", "ctrl.u"])
    kwargs: dict[str, Any] = {"timepts": np.linspace(0, 1, 51), "initial_state": [0.1, 0.0]}
    bad = {"rtol": [0.0, -1.0, 1e3, float("nan"), "x"], "atol": [0.0, -1.0, float("inf")],
           "progress": ["yes", 1, 0.5], "max_step": [0.0, -1.0, float("nan")],
           "params": [{"ctrl.kp": -1.0}, {"ctrl.nope": 1.0}, 3.0],
           "initial_state": [[float("nan"), 0.0], [1.0, 2.0, 3.0], "x"]}
    arg = rng.choice(sorted(bad))
    if rng.random() < 0.3:
        resp = rp.simulate(loop, **kwargs)
        assert np.all(np.isfinite(resp.outputs))
        return
    kwargs[arg] = rng.choice(bad[arg])
    with pytest.raises(ValueError) as err:
        rp.simulate(loop, **kwargs)
    names = {"params": ("ctrl.kp", "ctrl.nope", "params")}.get(arg, (arg,))
    assert any(n in str(err.value) for n in names), (arg, kwargs[arg], err.value)


def test_soak_cli_and_api(tmp_path, capsys):
    rng = random.Random(20261218)
    base = _valid(rng)
    d0 = rd.design(base)
    v0 = d0.verify(progress=False)
    reports = tmp_path / "reports"
    d0.report(reports, verification=v0)  # the files the interrupted rewrites replace
    rss: list[int] = []
    counts: dict[str, int] = {}
    end = time.monotonic() + SOAK_SECONDS
    i = 0
    while time.monotonic() < end:
        i += 1
        kind = rng.choice(["cli valid", "cli invalid", "api valid", "api invalid",
                           "interrupted report", "simulate"])
        counts[kind] = counts.get(kind, 0) + 1
        out = tmp_path / f"out{i % 3}"
        if kind.startswith("cli"):
            spec = _valid(rng) if kind == "cli valid" else _invalid(rng)
            path = tmp_path / "spec.toml"
            path.write_text(dumps(spec), encoding="utf-8")
            had = out.exists()
            code, err = _cli(["design", str(path), "--out", str(out), "-q"], capsys)
            assert code in ((0, 1) if kind == "cli valid" else (0, 1, 2)), (code, err, spec)
            if code == 0 and kind == "cli invalid":  # the mutation landed on a valid value
                rd.DesignSpec.from_dict(copy.deepcopy(spec))  # the API agrees: no SpecError
            assert "Traceback" not in err and len(err.strip().splitlines()) <= 1, err
            if code == 2 and not had:
                assert not out.exists(), "exit 2 must write nothing"
        elif kind.startswith("api"):
            spec = _valid(rng) if kind == "api valid" else _invalid(rng)
            try:
                d = rd.design(copy.deepcopy(spec))
                out.mkdir(exist_ok=True)
                saved = d.save(out / "design.toml")
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", rd.DesignCheckWarning)
                    assert rd.load(saved).gains == d.gains
            except (SpecError, DesignError) as err:
                assert kind == "api invalid" or isinstance(err, DesignError), err
        elif kind == "interrupted report":
            _interrupted_report(d0, v0, reports, rng)
            assert _assert_whole(reports) >= 4, "a whole report, figure and design.toml"
        else:
            _simulate_round(rng)
        if out.exists():
            _assert_whole(out)
        gc.collect()
        rss.append(_rss())
    print(f"\nsoak: {i} rounds in {SOAK_SECONDS:g} s {counts}; RSS {rss[0] / 1e6:.0f} -> "
          f"{rss[-1] / 1e6:.0f} MB")
    assert i >= 8, f"only {i} rounds in {SOAK_SECONDS} s"
    q = max(1, len(rss) // 4)
    warm, last = statistics.median(rss[q:2 * q]), statistics.median(rss[-q:])
    assert last - warm < RSS_GROWTH, (
        f"RSS grew {(last - warm) / 1e6:.1f} MB over the run ({warm / 1e6:.0f} -> "
        f"{last / 1e6:.0f} MB, {i} rounds)")
    assert math.isfinite(last)
