"""Multi-process JAX (``mjx_rider.distributed``): two CPU processes run one sharded batch.

Two subprocesses (``tests/_distributed_worker.py``), each with ``JAX_PLATFORMS=cpu``, one CPU
device (``--xla_force_host_platform_device_count=1``) and the coordinator on a free localhost
port, join one program through ``distributed.initialize`` (from ``$JAX_COORDINATOR_ADDRESS``,
``$JAX_NUM_PROCESSES``, ``$JAX_PROCESS_ID``) and run the same ``Batch`` in ``vmap`` mode: 5
parameter sets x the sled scenario (0.2 s at dt 1 ms, every 10th step recorded), chunks of 4
sharded over the 2 global devices (2 sets a device; the second chunk padded), the results
gathered back to both processes (gloo collectives on CPU). Checked:

* each process sees ``process_count() == 2`` and 2 devices, 1 of them its own;
* both processes get the full (5, 1, ...) result, bit for bit the same;
* it equals the oracle, a single-process run of the same batch in this process (``auto`` mode:
  the CPU loop, one parameter set per call), to 1e-9 (the same float64 operations, vmap-ed).

A hang (a process waiting for the other) fails the test after ``TIMEOUT`` s instead of blocking.

Time on 2 cores: ~45 s (65-75 s while other work shared them), most of it process 1 compiling
the sharded program. Process 0 loads
it from the suite's compilation cache (``.jax_cache/``) after the first run, process 1 cannot:
JAX writes the cache from process 0 only, and on CPU its key holds the process's own topology.
One device a process, not 2: the 2-device program compiles ~15 s longer.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _distributed_worker import N_SETS, case, flat

WORKER = Path(__file__).with_name("_distributed_worker.py")
ROOT = Path(__file__).resolve().parents[1]
TIMEOUT = 240  # s per process
ATOL = 1e-9
DEVICES = 1  # CPU devices a process


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _launch(tmp_path: Path, n_proc: int = 2, devices: int = DEVICES):
    port = _free_port()
    procs = []
    for i in range(n_proc):
        env = {
            k: v
            for k, v in os.environ.items()
            if not k.startswith(("JAX_", "XLA_")) and "proxy" not in k.lower()
        }
        env.update(
            JAX_PLATFORMS="cpu",
            XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}",
            JAX_COORDINATOR_ADDRESS=f"127.0.0.1:{port}",
            JAX_NUM_PROCESSES=str(n_proc),
            JAX_PROCESS_ID=str(i),
            PYTHONPATH=str(ROOT),
        )
        log = open(tmp_path / f"proc{i}.log", "wb")  # closed in _wait
        procs.append(
            (
                subprocess.Popen(
                    [sys.executable, str(WORKER), str(tmp_path / f"{i}.npz")],
                    env=env,
                    cwd=ROOT,
                    stdout=log,
                    stderr=log,
                ),
                log,
            )
        )
    return procs


def _wait(procs, tmp_path: Path):
    """Wait for every process; kill all on the first failure or at the timeout."""
    t_end = time.monotonic() + TIMEOUT
    try:
        while any(p.poll() is None for p, _ in procs):
            if any(p.returncode not in (None, 0) for p, _ in procs) or time.monotonic() > t_end:
                break
            time.sleep(0.5)
    finally:
        for p, log in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
            log.close()
    logs = {
        i: (tmp_path / f"proc{i}.log").read_text(errors="replace")[-4000:]
        for i in range(len(procs))
    }
    for i, (p, _) in enumerate(procs):
        assert p.returncode == 0, (
            f"process {i} ended with {p.returncode} (killed: timeout or "
            f"the other failed)\n--- log ---\n{logs[i]}"
        )


# slow: ~95 s on the 2 CI cores, over the default suite's budget; runs under -m slow
@pytest.mark.slow
def test_two_processes_match_single_process(tmp_path):
    t0 = time.perf_counter()
    _wait(_launch(tmp_path), tmp_path)
    make, pb = case()  # the oracle: one process, the CPU loop (after: 2 cores for the 2)
    oracle = make("auto").run(pb, progress=False)
    assert make("auto").loop
    got = [dict(np.load(tmp_path / f"{i}.npz")) for i in range(2)]
    for i, g in enumerate(got):
        assert bool(g["joined"])
        assert int(g["info.process_index"]) == i
        assert int(g["info.process_count"]) == 2
        assert int(g["info.local_devices"]) == DEVICES
        assert int(g["info.devices"]) == 2 * DEVICES  # the sum of both processes'
    assert got[0].keys() == got[1].keys()
    for k in got[0]:
        if not k.startswith("info."):
            np.testing.assert_array_equal(got[0][k], got[1][k], err_msg=k)
    want = {f"values{k}": v for k, v in flat(oracle.values).items()}
    want.update(status=oracle.status, fail_step=oracle.fail_step)
    assert set(want) <= set(got[0])
    for k, v in want.items():
        assert got[0][k].shape == v.shape and v.shape[:2] == (N_SETS, 1), k
        np.testing.assert_allclose(got[0][k], v, rtol=0, atol=ATOL, err_msg=k)
    assert np.all(oracle.status == 0)
    print(f"two processes + oracle: {time.perf_counter() - t0:.1f} s")


def test_initialize_arguments(monkeypatch):
    """Without the three settings it is one process (nothing done); one or two of them, or a
    process id out of range, is an error; one process of one does nothing."""
    from mjx_rider import distributed
    from mjx_rider.batch import batch_devices

    for k in ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID"):
        monkeypatch.delenv(k, raising=False)
    assert distributed.initialize() is False
    monkeypatch.setenv("JAX_NUM_PROCESSES", "2")
    with pytest.raises(ValueError, match="JAX_COORDINATOR_ADDRESS, JAX_PROCESS_ID"):
        distributed.initialize()
    with pytest.raises(ValueError, match="process id 2 of 2"):
        distributed.initialize("127.0.0.1:1", process_id=2)
    monkeypatch.setenv("JAX_NUM_PROCESSES", "two")
    with pytest.raises(ValueError, match="expected an integer"):
        distributed.initialize()
    assert distributed.initialize("127.0.0.1:1", 1, 0) is False
    # one process: the helpers are the single-process path
    assert not distributed.multiprocess()
    assert batch_devices() == jax.local_devices()
    assert distributed.per_process(3).tolist() == [3]
    x = np.arange(4.0)
    np.testing.assert_array_equal(distributed.gather({"a": jnp.asarray(x)})["a"], x)
