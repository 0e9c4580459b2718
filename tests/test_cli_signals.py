"""SIGINT and SIGTERM stop ``robustpi reproduce -j N``: no process left, no half file.

The real command runs in its own session, on fake reproductions (added to robustpi.paper's
path in the child, as tests/conftest.py's fake_paper does in-process) that do what the
comparison does: start a nested process pool, whose jobs run for a minute, and rewrite a
10 MB file in a loop. The signal goes to the main process alone (the audit's hardest case),
or to its process group (a terminal's Ctrl-C). Then: the exit code is 128 + the signal, no
process of the session is alive 5 s after the signal, and every file in the output folder
is whole (no temporary file, no truncated one).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not hasattr(os, "killpg") or not Path("/proc").is_dir(),
                                reason="POSIX process groups and /proc needed")

SLOW = '''
"""A fake reproduction that works like the comparison: a nested pool, files rewritten."""
import multiprocessing as mp
import time
from pathlib import Path

from robustpi._files import write_text
from robustpi._pool import process_pool

_RUN_SECONDS = 100.0
BIG = "x" * 10_000_000


def _spin(k):
    end = time.monotonic() + 60
    while time.monotonic() < end:
        sum(range(100_000))
    return k


def run(out_dir):
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with process_pool(2, mp_context=mp.get_context("fork")) as pool:
        futures = [pool.submit(_spin, k) for k in range(4)]
        while not all(f.done() for f in futures):
            write_text(out / "big.md", BIG)
            (out / "ready").touch()
    raise AssertionError("never gets here: the test stops it")
'''

LAUNCH = ("import sys, robustpi.paper as p; p.__path__.append(sys.argv[1]); "
          "sys.argv = ['robustpi', *sys.argv[2:]]; "
          "from robustpi.cli.main import main; sys.exit(main())")


def _session(sid: int) -> list[int]:
    """The live (not zombie) processes of session ``sid``."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rpartition(")")[2].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] not in ("Z", "X"):
            pids.append(int(entry.name))
    return pids


def _wait_for(condition, seconds: float) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.05)
    return condition()


@pytest.mark.parametrize(("signum", "to_group", "jobs"), [
    (signal.SIGTERM, False, 2),
    (signal.SIGINT, False, 2),
    (signal.SIGINT, True, 2),
    (signal.SIGTERM, False, 1),
], ids=["TERM-pid-j2", "INT-pid-j2", "INT-group-j2", "TERM-pid-j1"])
def test_signal_stops_reproduce_with_no_process_or_half_file_left(tmp_path, signum, to_group,
                                                                 jobs):
    fake = tmp_path / "fake"
    fake.mkdir()
    names = ["slow_a", "slow_b"] if jobs > 1 else ["slow_a"]
    for name in names:
        (fake / f"{name}.py").write_text(SLOW)
    out = tmp_path / "out"
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(root), os.environ.get(
        "PYTHONPATH", "")]))
    proc = subprocess.Popen(
        [sys.executable, "-c", LAUNCH, str(fake), "reproduce", "-j", str(jobs), "-q",
         "--out", str(out), "--only", *names],
        env=env, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )
    try:
        # every example is writing, and its nested pool is up (3 processes per example)
        expected = 1 + 3 * len(names) if jobs > 1 else 3
        assert _wait_for(lambda: all((out / n / "ready").exists() for n in names)
                         and len(_session(proc.pid)) >= expected, 60), (
            f"the fake examples did not start: {_session(proc.pid)}")
        if to_group:
            os.killpg(proc.pid, signum)
        else:
            os.kill(proc.pid, signum)
        code = proc.wait(timeout=5)
        left = _wait_for(lambda: not _session(proc.pid), 5) or _session(proc.pid)
        assert left is True, f"processes left 5 s after the signal: {left}"
    finally:
        for pid in _session(proc.pid):
            os.kill(pid, signal.SIGKILL)
        proc.kill()
        _, err = proc.communicate()
    assert code == 128 + signum, err.decode()
    assert f"interrupted ({signal.Signals(signum).name})" in err.decode()
    assert "Traceback" not in err.decode()
    files = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert files == sorted(f for n in names for f in (f"{n}/big.md", f"{n}/ready")), files
    for n in names:
        assert (out / n / "big.md").stat().st_size == 10_000_000


SCRIPT = '''
import sys, time
from pathlib import Path
from robustpi._files import write_text
from robustpi.paper._script import script_main

def run(out):
    Path(out).mkdir(parents=True, exist_ok=True)
    while True:
        write_text(Path(out) / "big.md", "y" * 5_000_000)
        (Path(out) / "ready").touch()

sys.exit(script_main(run, "a slow example", ["--out", sys.argv[1]]))
'''


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["TERM", "INT"])
def test_signal_stops_an_example_script(tmp_path, signum):
    """The scripts of examples/ (script_main) stop the same way: exit 128 + signal, whole files."""
    out = tmp_path / "out"
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(root), os.environ.get(
        "PYTHONPATH", "")]))
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT, str(out)], env=env,
                            start_new_session=True, stderr=subprocess.PIPE)
    try:
        assert _wait_for(lambda: (out / "ready").exists(), 60)
        os.kill(proc.pid, signum)
        code = proc.wait(timeout=5)
    finally:
        proc.kill()
        _, err = proc.communicate()
    assert code == 128 + signum, err.decode()
    assert "Traceback" not in err.decode()
    assert sorted(p.name for p in out.iterdir()) == ["big.md", "ready"]
    assert (out / "big.md").stat().st_size == 5_000_000
