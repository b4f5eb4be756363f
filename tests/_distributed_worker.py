"""One process of ``tests/test_distributed.py``; also the case that test's oracle runs.

``python tests/_distributed_worker.py OUT.npz`` with ``JAX_PLATFORMS=cpu`` and, to join a
multi-process program, ``JAX_COORDINATOR_ADDRESS``, ``JAX_NUM_PROCESSES`` and
``JAX_PROCESS_ID`` set (``mjx_rider.distributed.initialize`` reads them); the CPU device count
per process comes from ``XLA_FLAGS=--xla_force_host_platform_device_count=K``. It runs
:func:`case`'s batch in ``vmap`` mode (chunks sharded over every process's devices) and writes
its full result and the process's place (``distributed.process_info``) to OUT.
"""

from __future__ import annotations

import sys
from pathlib import Path

N_SETS = 5  # 5 sets on 2 devices: chunks of 4 (2 a device), the second padded (2 calls)
HORIZON = 0.2  # s of the sled scenario (0.1 s lead-in), dt 1 ms: 200 steps
RECORD_EVERY = 10


def case():
    """``(batch maker, parameter batch)``: N_SETS parameter sets x the sled scenario."""
    from mjx_rider import rollout
    from mjx_rider import scenarios as sc
    from mjx_rider.batch import make_batch, stack_params, strong
    from mjx_rider.model import load
    from mjx_rider.params import default_params, passive_params

    model = load()
    scen = sc.sled(model.dt, lead_in=0.1).truncated(HORIZON)
    sets = [default_params(), passive_params()]
    for k in range(N_SETS - 2):
        sets.append(
            default_params(
                flexor={"kp": 4.0 + 2.0 * k, "ki": 4.0, "kd": 0.2},
                extensor={"kp": 2.0, "ki": 10.0 + 5.0 * k, "kd": 0.6},
            )
        )
    pb = stack_params([strong(p) for p in sets])
    settings = rollout.Settings(record_every=RECORD_EVERY)

    def batch(mode: str):
        return make_batch(model, [scen], settings, mode=mode)

    return batch, pb


def flat(tree) -> dict:
    """A result pytree as ``{key path: array}`` (for ``np.savez``)."""
    import jax
    import numpy as np

    return {
        jax.tree_util.keystr(k): np.asarray(v)
        for k, v in jax.tree_util.tree_flatten_with_path(tree)[0]
    }


def main(out: str) -> None:
    import time

    t0 = time.perf_counter()
    import jax

    jax.config.update("jax_enable_x64", True)  # as the test process (conftest.py)
    from mjx_rider import distributed

    joined = distributed.initialize(timeout_s=120)  # before anything starts JAX's backend
    cache = Path(__file__).resolve().parents[1] / ".jax_cache"
    jax.config.update("jax_compilation_cache_dir", str(cache))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)

    import numpy as np

    make, pb = case()
    b = make("vmap")
    t1 = time.perf_counter()
    res = b.run(pb, progress=False)
    t2 = time.perf_counter()
    print(
        f"set-up {t1 - t0:.1f} s, run {t2 - t1:.1f} s (compile {b.compile_seconds})",
        file=sys.stderr,
    )
    info = distributed.process_info()
    np.savez(
        out,
        joined=joined,
        status=res.status,
        fail_step=res.fail_step,
        **{f"info.{k}": v for k, v in info.items()},
        **{f"values{k}": v for k, v in flat(res.values).items()},
    )


if __name__ == "__main__":
    main(sys.argv[1])
