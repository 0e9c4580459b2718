"""Distributed ensemble runs on a real ``dask.distributed`` cluster (issue 12, item 4).

A :class:`distributed.LocalCluster` of two worker processes (one thread each, no
dashboard) runs :func:`robustpi.verification.verify` and :func:`robustpi.simulate`
through ``client.get_executor()``. The results must be bit-identical to the serial runs
with the same chunk size (each chunk has its own step sequence, so only the chunking, not
the executor, may change the numbers). A worker process killed (SIGKILL) while it
integrates a chunk must be survived: the scheduler reschedules its chunks, the nanny
restarts the worker, and the results are still bit-identical, with no sample lost.

The dask extra is installed by ``.ci/run``; in CI these tests must run, not skip. Every
wait has a timeout, and the cluster is closed by a fixture whatever happens.
"""

from __future__ import annotations

import os
import signal
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import control as ct
import numpy as np
import pytest

import robustpi as rp
from robustpi import simulate
from robustpi.paper import example1
from robustpi.verification import verify

if os.environ.get("CI"):
    import distributed  # in CI a missing dask extra is an error, never a skip
else:
    distributed = pytest.importorskip("distributed",
                                      reason="the dask extra: pip install -e .[dask]")

pytestmark = pytest.mark.filterwarnings(
    # the scheduler's HTTP server (health, metrics; not the dashboard, which is off) falls
    # back to a free port when another test's cluster holds 8787
    "ignore:Port 8787 is already in use:UserWarning"
)

RETRIES = 3
"""The scheduler's ``allowed-failures``: how many worker deaths a chunk survives. The
engine relies on them (the retries are the scheduler's, not the engine's); pinned here so
that a change of dask's default cannot make the kill tests pass or fail by accident."""

GAINS = example1.GAINS
"""Example 1 of the paper."""

MARKER_ENV = "ROBUSTPI_TEST_CHUNK_MARKER"
"""Set only on the workers: the directory of the "arm" file (see :func:`marked_example1`)."""

PAUSE = 1.5
"""Seconds the armed chunk pauses (so that the kill lands while it runs)."""

CLUSTER_TIMEOUT = 60.0
RUN_TIMEOUT = 120.0


def marked_example1():
    """Example 1's loop (plant (1), robust PI (13), reference sin(t/2)) whose rho can be
    armed: in a worker process whose environment names a marker directory holding a file
    ``arm``, the first rho call to claim that file (an atomic rename to ``<pid>.started``)
    pauses ``PAUSE`` seconds, so that the test knows which process is inside a chunk.

    The pause changes no number: rho's value is that of Example 1 in every process.
    """

    def rho(y, t, p):
        folder = os.environ.get(MARKER_ENV)
        if folder:
            try:
                os.rename(os.path.join(folder, "arm"),
                          os.path.join(folder, f"{os.getpid()}.started"))
            except FileNotFoundError:
                pass
            else:
                Path(folder, f"{os.getpid()}.started").write_text(repr(time.time()))
                time.sleep(PAUSE)
        return p["a"] * np.sin(t / 4) + np.sin(y)

    plant = rp.plants.first_order(rho, params={"a": rp.UncertainReal(0.5, range=(0.25, 0.75))})
    # rho must run as Python inside each chunk (its marker is the test's evidence that a worker
    # is mid-chunk): a traced rho runs on the tape, called once at the trace and never again
    plant.traceable = False
    ctrl = rp.controllers.robust_pi(GAINS, reference=True)
    ref = rp.reference.sinusoid(1.0, 0.5)
    return ct.interconnect([plant, ctrl, ref], inplist=[],
                           outlist=[["plant.y", "-ref.r"], "ctrl.u"], outputs=["e", "u"],
                           name="example1")


T = np.linspace(0.0, 3.0, 151)
X0 = [0.2, 0.0]
VERIFY_KW = {"bound": 0.0117, "signal": "e", "after": 1.5, "nsamples": 46, "chunk_size": 6,
             "timepts": T, "initial_state": X0, "progress": False, "rng": 11}
"""48 points (46 random + 2 vertices) in 8 chunks; bound = y_bar(1.75) of (16) + 0.1 %."""


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """Two worker processes, one thread each, no dashboard; closed whatever happens."""
    import dask

    marker = tmp_path_factory.mktemp("markers")
    with dask.config.set({"distributed.scheduler.allowed-failures": RETRIES}):
        cl = distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
            env={MARKER_ENV: str(marker)}, timeout=CLUSTER_TIMEOUT, silence_logs=40,
        )
    client = distributed.Client(cl, timeout=CLUSTER_TIMEOUT)
    try:
        client.wait_for_workers(2, timeout=CLUSTER_TIMEOUT)
        client.run(__import__, "robustpi")  # warm the workers up
        yield client, marker
    finally:
        client.close(timeout=CLUSTER_TIMEOUT)
        cl.close(timeout=CLUSTER_TIMEOUT)


def _arm(marker: Path) -> None:
    for old in marker.glob("*.started"):
        old.unlink()
    (marker / "arm").write_text("")


def _worker_pids(client) -> set[int]:
    return set(client.run(os.getpid, wait=True).values())


def _on_cluster(client, run, kill_in: Path | None = None):
    """``run(executor)`` in a thread through the cluster, waited for with a timeout.

    With ``kill_in`` (the marker directory), the chunks are armed and one worker process is
    SIGKILLed inside its first chunk; the nanny must have replaced it once the run is back.
    Returns the run's result.
    """
    if kill_in is not None:
        client.wait_for_workers(2, timeout=CLUSTER_TIMEOUT)
        before = _worker_pids(client)
        _arm(kill_in)
    pool = ThreadPoolExecutor(1)
    fut = pool.submit(lambda: run(client.get_executor()))
    try:
        killed = None if kill_in is None else _kill_mid_chunk(kill_in, before)
        result = fut.result(timeout=RUN_TIMEOUT)
    finally:
        pool.shutdown(wait=False)
    if killed is not None:
        client.wait_for_workers(2, timeout=CLUSTER_TIMEOUT)
        assert killed not in _worker_pids(client), "the killed process must have been replaced"
    return result


def _wait_for_markers(marker: Path, count: int, timeout: float) -> list[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        pids = [int(p.stem) for p in marker.glob("*.started")]
        if len(pids) >= count:
            return pids
        time.sleep(0.02)
    raise AssertionError(f"no worker started a chunk within {timeout} s")


def _kill_mid_chunk(marker: Path, workers: set[int]) -> int:
    """SIGKILL a worker process while it is inside its first chunk; returns its pid."""
    pid = _wait_for_markers(marker, 1, CLUSTER_TIMEOUT)[0]
    assert not (marker / "arm").exists()
    path = marker / f"{pid}.started"
    deadline = time.monotonic() + 5.0
    while not path.read_text() and time.monotonic() < deadline:  # written after the rename
        time.sleep(0.005)
    started = float(path.read_text())
    assert pid in workers, "the marker must come from a worker process"
    os.kill(pid, signal.SIGKILL)
    # the kill landed while that chunk was still pausing, i.e. before it could return
    assert time.time() - started < PAUSE, "the kill came too late to hit a running chunk"
    return pid


def test_verify_on_local_cluster_is_bit_identical_to_serial(cluster):
    """verify through client.get_executor(): same peaks, entry times, worst sample."""
    client, _ = cluster
    sys = marked_example1()
    serial = verify(sys, **VERIFY_KW)
    par = _on_cluster(client, lambda executor: verify(sys, executor=executor, **VERIFY_KW))
    assert serial.ok, str(serial)
    assert len(par.peak) == 48
    np.testing.assert_array_equal(par.peak, serial.peak)
    np.testing.assert_array_equal(par.entry_time, serial.entry_time)
    assert par.worst == serial.worst and str(par) == str(serial)


def test_simulate_on_local_cluster_is_bit_identical_to_serial(cluster):
    """simulate over samples, full traces: states and outputs equal the serial chunked run."""
    client, _ = cluster
    sys = marked_example1()
    samples = rp.uncertainty.uncertain_parameters(sys).sample(20, rng=4)
    samples["ctrl.kp"] = np.linspace(3.0, 4.0, 20)  # a design parameter per sample too
    kw = {"initial_state": X0, "chunk_size": 3, "rtol": 1e-7, "atol": 1e-10, "progress": False}
    serial = simulate(sys, T, samples=samples, **kw)
    par = _on_cluster(client, lambda executor: simulate(sys, T, samples=samples,
                                                        executor=executor, **kw))
    np.testing.assert_array_equal(par.states, serial.states)
    np.testing.assert_array_equal(par.outputs, serial.outputs)
    for key in samples:
        np.testing.assert_array_equal(par.samples[key], samples[key])


def test_worker_killed_mid_verify_is_survived(cluster):
    """SIGKILL one worker inside a chunk of verify: its chunks are retried (on the
    other worker or the restarted one), no sample is lost, the report is bit-identical."""
    client, marker = cluster
    sys = marked_example1()
    serial = verify(sys, **VERIFY_KW)
    par = _on_cluster(client, lambda executor: verify(sys, executor=executor, **VERIFY_KW),
                      kill_in=marker)
    np.testing.assert_array_equal(par.peak, serial.peak)
    np.testing.assert_array_equal(par.entry_time, serial.entry_time)
    assert len(par.peak) == 48 and par.worst == serial.worst


def test_worker_killed_mid_simulate_is_survived(cluster):
    """SIGKILL one worker inside a chunk of simulate (full traces): every sample
    comes back, bit-identical to the serial run."""
    client, marker = cluster
    sys = marked_example1()
    samples = rp.uncertainty.uncertain_parameters(sys).sample(24, rng=9)
    kw = {"initial_state": X0, "chunk_size": 4, "rtol": 1e-7, "atol": 1e-10, "progress": False}
    serial = simulate(sys, T, samples=samples, **kw)
    par = _on_cluster(client, lambda executor: simulate(sys, T, samples=samples,
                                                        executor=executor, **kw),
                      kill_in=marker)
    assert par.states.shape == serial.states.shape == (2, 24, T.size)
    np.testing.assert_array_equal(par.states, serial.states)
    np.testing.assert_array_equal(par.outputs, serial.outputs)
