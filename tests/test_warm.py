"""The cold start: ``robustpi warmup`` fills numba's cache, the compile notice, the lock.

The processes run with their own empty ``NUMBA_CACHE_DIR``; what they compiled is read
from numba (its ``numba:compile`` events, which a load from the cache does not raise,
and the dispatchers' cache statistics) and from the cache directory, never from a clock.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import uuid
from pathlib import Path

import control as ct
import numpy as np
import pytest

import robustpi as rp
from robustpi import _warm
from robustpi.ensemble import _numba, _sample_bdf
from robustpi.paper import example1

compiled = pytest.mark.skipif(not _sample_bdf.NUMBA, reason="numba is not installed")

ROOT = Path(rp.__file__).resolve().parents[1]
NOTICE = _numba.NOTICE.split("(")[0]

# an ensemble on the per-sample BDF, then what numba did in this process
_ENSEMBLE = """
import json, sys
import control as ct
import numpy as np
import robustpi as rp
from robustpi.ensemble import _numba, _sample_bdf
from robustpi.paper import example1
_numba.listen()  # count every compile of the package's functions from here on
loop = ct.interconnect([rp.plants.first_order(lambda y, t, p: p["a"] * np.sin(y) + 0 * t,
                        b=1.0, params={{"a": 0.3}}),
                        rp.controllers.robust_pi(example1.GAINS)], inplist=[],
                       outlist=["plant.y"], outputs=["y"], name="loop")
t = np.linspace(0.0, 1.0, 11)
for _ in range({runs}):
    rp.simulate(loop, t, initial_state=[0.3, 0.0], samples={{"plant.a": np.linspace(-1, 1, 3)}},
                progress=False)
if {every}:  # a single run and fixed-step runs too: whatever kernels they use
    rp.simulate(loop, t, initial_state=[0.3, 0.0], progress=False)
    rp.simulate(loop, t, initial_state=[0.3, 0.0], method="RK4", step=0.01, progress=False)
    rp.simulate(loop, t, initial_state=[0.3, 0.0], samples={{"plant.a": np.linspace(-1, 1, 3)}},
                method="RK4", step=0.01, progress=False)
kernels = {{name: getattr(_sample_bdf, name) for name in _sample_bdf._KERNELS}}
kernels = {{name: k for name, k in kernels.items() if hasattr(k, "stats")}}  # compiled ones
print(json.dumps({{
    "compiles": _numba.compiles(),
    "misses": sum(sum(k.stats.cache_misses.values()) for k in kernels.values()),
    "hits": sum(sum(k.stats.cache_hits.values()) for k in kernels.values()),
    "numba": "numba" in sys.modules,
}}))
"""


def _env(cache: Path, **extra: str) -> dict[str, str]:
    env = os.environ | {"PYTHONPATH": str(ROOT), "NUMBA_CACHE_DIR": str(cache),
                        "MPLBACKEND": "Agg"} | extra
    if "ROBUSTPI_COMPILED" not in extra:
        env.pop("ROBUSTPI_COMPILED", None)
    return env


def _run(args: list[str], env: dict[str, str]) -> subprocess.CompletedProcess:
    done = subprocess.run([sys.executable, *args], env=env, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    return done


def _ensemble(env: dict[str, str], runs: int = 1, every: bool = False) -> tuple[dict, str]:
    done = _run(["-c", _ENSEMBLE.format(runs=runs, every=every)], env)
    return json.loads(done.stdout.strip().splitlines()[-1]), done.stderr


def _cache_files(cache: Path) -> list[Path]:
    return [p for p in cache.rglob("*") if p.suffix in (".nbi", ".nbc")]


@compiled
@pytest.mark.slow
def test_warmup_fills_a_fresh_cache_and_then_nothing_compiles(tmp_path):
    """``robustpi warmup`` compiles every module's kernels into an empty cache, one line per
    module; a later process runs ensembles and single runs, adaptive and fixed-step, loading
    every kernel they use and compiling nothing."""
    cache = tmp_path / "cache"
    env = _env(cache)
    done = _run(["-m", "robustpi.cli", "warmup"], env)
    lines = [line for line in done.stderr.splitlines() if "robustpi.ensemble." in line]
    assert [line.split(": ")[1] for line in lines] == _warm.modules()
    assert all("functions compiled" in line for line in lines), done.stderr
    assert NOTICE not in done.stderr  # the warm-up is the compile the notice announces
    names = {p.name for p in _cache_files(cache)}
    for kernel in _sample_bdf._KERNELS:
        stem = "invert" if kernel == "_invert" else kernel
        assert any(f".{stem}-" in n and n.endswith(".nbi") for n in names), (kernel, names)
    assert any(n.endswith(".nbc") for n in names)

    stats, err = _ensemble(env, every=True)
    assert stats["compiles"] == 0 and stats["misses"] == 0, stats
    assert stats["hits"] == len(_sample_bdf._KERNELS)
    assert NOTICE not in err

    again = _run(["-m", "robustpi.cli", "warmup"], env)
    assert again.stderr.count("loaded from the cache") == len(lines), again.stderr


@compiled
@pytest.mark.slow
def test_the_notice_appears_once_with_a_cold_cache_and_never_with_a_warm_one(tmp_path):
    """The first run with a cold cache says once on stderr that it compiles (however many
    kernels and runs); the next process, with the cache filled, says nothing."""
    env = _env(tmp_path / "cache")
    stats, err = _ensemble(env, runs=2)
    assert stats["compiles"] >= len(_sample_bdf._KERNELS), stats
    assert err.count(NOTICE) == 1, err
    assert err.splitlines()[0].startswith(NOTICE)
    stats, err = _ensemble(env)
    assert stats["compiles"] == 0, stats
    assert NOTICE not in err, err


def test_compiled_0_skips_the_warmup_the_notice_and_the_cache(tmp_path):
    """With ROBUSTPI_COMPILED=0 the warm-up has nothing to do and an ensemble (lock step)
    neither compiles nor writes numba's cache."""
    cache = tmp_path / "cache"
    env = _env(cache, ROBUSTPI_COMPILED="0")
    done = _run(["-m", "robustpi.cli", "warmup"], env)
    assert "nothing to compile" in done.stderr and NOTICE not in done.stderr
    stats, err = _ensemble(env)
    assert stats["compiles"] == 0 and stats["misses"] == 0 and stats["hits"] == 0, stats
    assert NOTICE not in err
    assert _cache_files(cache) == []


def test_compiled_0_warm_all_does_nothing(monkeypatch):
    monkeypatch.setenv("ROBUSTPI_COMPILED", "0")
    assert _warm.modules() == [] and _warm.warm_all() == []
    _sample_bdf.warm()  # nothing to compile: returns at once


@pytest.mark.skipif(sys.platform == "win32", reason="fcntl locks")
def test_the_lock_excludes_another_holder_and_gives_up_after_its_timeout(tmp_path):
    """The lock on a cache directory is not taken while another open file holds it (flock is
    per open file: the raw lock stands for another process); the waiter goes on without it
    after its timeout and gets it once the other lets go. Within a process it is re-entrant
    (a kernel's compile compiling its callees)."""
    import fcntl

    with _numba.lock(tmp_path) as first:
        assert first
        with _numba.lock(tmp_path, timeout=0.2) as again:  # the same process
            assert again
    other = os.open(tmp_path / ".robustpi-compile.lock", os.O_RDWR)
    try:
        fcntl.flock(other, fcntl.LOCK_EX)
        with _numba.lock(tmp_path, timeout=0.2) as waiter:
            assert not waiter
        fcntl.flock(other, fcntl.LOCK_UN)
        with _numba.lock(tmp_path, timeout=0.2) as after:
            assert after
    finally:
        os.close(other)
    with _numba.lock(None) as none:
        assert not none


@compiled
def test_a_lazy_kernel_compiles_under_the_lock(tmp_path, monkeypatch):
    """A kernel made by ``jit`` takes the lock for a compile its cache cannot serve (here the
    lock is held elsewhere, so the compile waits out the timeout, then compiles anyway)."""
    import fcntl

    from numba import types

    def third(x):
        return x / 3.0

    kernel = _numba.jit(third, uuid.uuid4().hex)  # a stamp of its own: a cold cache
    directory = _numba._cache_path(kernel)
    assert directory is not None
    directory.mkdir(parents=True, exist_ok=True)
    waited = []
    real = _numba.lock

    def spy(d, timeout=_numba.LOCK_TIMEOUT):
        waited.append(d)
        return real(d, timeout=0.2)

    monkeypatch.setattr(_numba, "lock", spy)
    other = os.open(directory / ".robustpi-compile.lock", os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(other, fcntl.LOCK_EX)
        sig = (types.float64,)
        assert not _numba.cached(kernel, sig)
        assert kernel(1.5) == 0.5
        assert waited == [directory]
        assert _numba.cached(kernel, sig)
    finally:
        os.close(other)


@compiled
def test_every_kernel_has_exactly_its_declared_signature():
    """After ensembles of several sizes and dimensions, each kernel of the per-sample BDF holds
    one specialization, the one declared (the warm-up compiles what the runs use)."""
    loop = ct.interconnect([rp.plants.first_order(lambda y, t, p: p["a"] * np.sin(y) + 0 * t,
                                                  b=1.0, params={"a": 0.3}),
                            rp.controllers.robust_pi(example1.GAINS)],
                           inplist=[], outlist=["plant.y"], outputs=["y"], name="loop")
    for n in (1, 4):
        rp.simulate(loop, np.linspace(0.0, 1.0, 11), initial_state=[0.3, 0.0],
                    samples={"plant.a": np.linspace(-1.0, 1.0, n)}, progress=False)
    for name in _sample_bdf._KERNELS:
        kernel = getattr(_sample_bdf, name)
        assert kernel.signatures == [_sample_bdf._signature(_sample_bdf._SIGNATURES[name])], name


@compiled
def test_cached_tells_a_compiled_kernel_from_a_new_one():
    """``cached`` is True for a kernel holding its signature and False for a fresh kernel
    whose cache is empty."""
    from numba import types

    _sample_bdf.warm()
    kernel = _sample_bdf._perturb
    sig = _sample_bdf._signature(_sample_bdf._SIGNATURES["_perturb"])
    assert _numba.cached(kernel, sig)
    assert not _numba.cached(kernel, (types.float64,))
    assert not _numba.cached(_numba.jit(lambda x: x + 1.0, None), (types.float64,))


def test_the_notice_is_printed_once_and_never_inside_quiet(capsys, monkeypatch):
    """The notice is one line per process; ``quiet`` (the warm-up, the CLI's ``--quiet``)
    holds it back without using it up."""
    monkeypatch.setitem(_numba._state, "noticed", False)
    with _numba.quiet():
        _numba._notice()
    assert capsys.readouterr().err == ""
    _numba._notice()
    _numba._notice()
    err = capsys.readouterr().err
    assert err.count(NOTICE) == 1 and err.endswith("...\n")
