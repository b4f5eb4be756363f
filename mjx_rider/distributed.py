"""Several processes (hosts) as one JAX program: :func:`initialize`, and the batch layer's helpers.

One process per host (or per GPU), all running the same script on the same inputs: after
:func:`initialize`, ``jax.devices()`` lists every process's devices, and the batch layer
(:mod:`mjx_rider.batch`, in ``vmap`` mode) shards each chunk's parameter sets over all of them
and gathers the results back to every process, so each process's ``Batch.run`` (and the
evaluator's losses) returns the full, identical arrays. README, *Several GPUs and several hosts*;
the check is ``tests/test_distributed.py`` (two CPU processes against a single-process run).

Call :func:`initialize` first, before anything else computes with JAX: importing
``mjx_rider.batch`` (or ``params``, ``model``, ...) already starts JAX's backend, after which
``jax.distributed.initialize`` refuses. This module imports only JAX.

In a single process every helper here is the identity of the single-process path
(:func:`multiprocess` is False), so results there are unchanged.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Sequence

import jax
import numpy as np

COORDINATOR_ENV = "JAX_COORDINATOR_ADDRESS"  # host:port of process 0 (read by JAX too)
NUM_PROCESSES_ENV = "JAX_NUM_PROCESSES"
PROCESS_ID_ENV = "JAX_PROCESS_ID"
LOCAL_DEVICES_ENV = "JAX_LOCAL_DEVICE_IDS"  # optional, e.g. "0,1" (read by JAX)
BARRIER_TIMEOUT_S = 3600.0  # how long a process waits for the others before a collective


def _env_int(name: str) -> int | None:
    v = os.environ.get(name)
    if v is None or v.strip() == "":
        return None
    try:
        return int(v)
    except ValueError:
        raise ValueError(f"${name}={v!r}: expected an integer") from None


def initialize(
    coordinator_address: str | None = None,
    num_processes: int | None = None,
    process_id: int | None = None,
    *,
    local_device_ids: Sequence[int] | None = None,
    auto_detect: bool = False,
    timeout_s: int = 300,
) -> bool:
    """Join a multi-process JAX program (``jax.distributed.initialize``); True if it did.

    Each argument falls back to its environment variable: ``coordinator_address`` to
    ``$JAX_COORDINATOR_ADDRESS`` (``host:port`` of process 0, reachable from every host; process
    0 opens the coordinator service on that port), ``num_processes`` to ``$JAX_NUM_PROCESSES``,
    ``process_id`` to ``$JAX_PROCESS_ID`` (0 .. num_processes - 1, one per process);
    ``local_device_ids`` (the GPUs this process uses; default all of the host's) to
    ``$JAX_LOCAL_DEVICE_IDS`` (``"0,1"``). With none of the three set it does nothing and returns
    False (one process), unless ``auto_detect``: then JAX reads them from the cluster (Slurm,
    Open MPI, Kubernetes, Cloud TPU). A set of one or two of the three is an error. With
    ``num_processes == 1`` it does nothing. ``timeout_s``: how long a process waits for the
    others to connect.

    On CPU the cross-process collectives are gloo's (this JAX's default,
    ``jax_cpu_collectives_implementation``); it is set here in case a site changed it.
    """
    addr = coordinator_address or os.environ.get(COORDINATOR_ENV) or None
    n = num_processes if num_processes is not None else _env_int(NUM_PROCESSES_ENV)
    pid = process_id if process_id is not None else _env_int(PROCESS_ID_ENV)
    if jax.distributed.is_initialized():
        return True
    given = [x is not None for x in (addr, n, pid)]
    if not any(given):
        if not auto_detect:
            return False
        jax.distributed.initialize(initialization_timeout=timeout_s)
        return True
    if not all(given):
        missing = [
            name
            for name, g in zip((COORDINATOR_ENV, NUM_PROCESSES_ENV, PROCESS_ID_ENV), given)
            if not g
        ]
        raise ValueError(
            "distributed.initialize: coordinator address, number of processes and "
            f"process id go together; missing {', '.join(missing)}"
        )
    if n < 1 or not 0 <= pid < n:
        raise ValueError(f"distributed.initialize: process id {pid} of {n} processes")
    if n == 1:
        return False
    if jax.config.jax_cpu_collectives_implementation is None:
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
    if local_device_ids is None and (env := os.environ.get(LOCAL_DEVICES_ENV)):
        local_device_ids = [int(x) for x in env.split(",")]
    jax.distributed.initialize(
        addr, n, pid, local_device_ids=local_device_ids, initialization_timeout=timeout_s
    )
    return True


def multiprocess() -> bool:
    """More than one JAX process in this program (after :func:`initialize`)."""
    return jax.process_count() > 1


def process_info() -> dict:
    """This process's place: index, process count, local and global device counts."""
    return {
        "process_index": jax.process_index(),
        "process_count": jax.process_count(),
        "local_devices": jax.local_device_count(),
        "devices": jax.device_count(),
    }


_barriers = itertools.count()


def barrier(name: str = "mjx_rider", timeout_s: float = BARRIER_TIMEOUT_S) -> None:
    """Wait until every process is here, through the coordination service (not a collective).

    Called before each cross-process collective of this module: on CPU, gloo gives up on a
    peer that arrives more than 30 s late for the first collective of a set of devices
    ("Gloo context initialization failed: ... GetKeyValue() timed out"), and two processes
    finish preparing the same program further apart than that when one loads it from the
    compilation cache and the other compiles it. The barrier waits up to ``timeout_s``."""
    if not multiprocess():
        return
    from jax._src import distributed as jax_distributed  # the client JAX's own checkpointing uses

    client = jax_distributed.global_state.client
    client.wait_at_barrier(f"{name}:{next(_barriers)}", int(timeout_s * 1000))


def global_put(tree, sharding):
    """A pytree of host arrays, the same on every process, as global ``jax.Array`` s laid out
    by ``sharding`` (each process fills its own devices' shards from its copy)."""

    def put(x):
        x = np.asarray(x)
        return jax.make_array_from_callback(x.shape, sharding, lambda idx: x[idx])

    return jax.tree_util.tree_map(put, tree)


def gather(tree):
    """A pytree of (possibly global) ``jax.Array`` s as NumPy arrays, the full arrays on every
    process (``multihost_utils.process_allgather`` for those spread over several processes)."""
    from jax.experimental import multihost_utils

    leaves = jax.tree_util.tree_leaves(tree)
    if any(isinstance(x, jax.Array) and not x.is_fully_addressable for x in leaves):
        barrier("gather")

    def get(x):
        if isinstance(x, jax.Array) and not x.is_fully_addressable:
            return np.asarray(multihost_utils.process_allgather(x, tiled=True))
        return np.asarray(x)

    return jax.tree_util.tree_map(get, tree)


def per_process(value: int) -> np.ndarray:
    """Every process's ``value`` (an integer: a batch size, a chunk size), in process order;
    ``[value]`` in a single process."""
    if not multiprocess():
        return np.asarray([value], np.int64)
    from jax.experimental import multihost_utils

    barrier("per_process")
    return np.asarray(multihost_utils.process_allgather(np.int64(value))).reshape(-1)
