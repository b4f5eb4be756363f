"""Native MuJoCo's stepping rate for the rider's MJCF: the baseline a user would otherwise use.

``mujoco.rollout`` steps ``worlds`` copies of the model from its initial state for ``steps``
steps with zero controls, on ``threads`` threads (one ``MjData`` each). **Physics only**: the
controller, muscle activation and passive forces of mjx-rider live in JAX, so they are not in
this loop; the rate is an upper bound on what native MuJoCo would reach with them.

    python benchmarks/native_rate.py [--scenario braking_0.4g] [--threads 1] [--worlds 16]

prints one line: steps/s per thread count. ``bench_throughput.py`` and
``experiments/sensitivity/run_global_gpu.sh`` call :func:`native` in the same run as the GPU
figures they are read against.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np


def native(mj_model, steps: int, worlds: int, threads: int | None = None) -> dict:
    """Time one ``mujoco.rollout`` call of ``worlds`` x ``steps`` on ``threads`` threads
    (None: every host core) after a short warm-up; the row of bench_throughput's table."""
    import mujoco
    from mujoco import rollout as mj_rollout

    nthread = threads or os.cpu_count() or 1
    datas = [mujoco.MjData(mj_model) for _ in range(nthread)]
    d = mujoco.MjData(mj_model)
    kind = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.zeros(mujoco.mj_stateSize(mj_model, kind))
    mujoco.mj_getState(mj_model, d, state0, kind)
    states = np.tile(state0, (worlds, 1))
    ctrl = np.zeros((worlds, steps, mj_model.nu))
    mj_rollout.rollout(mj_model, datas, states[:1], ctrl[:1, :10])  # warm the pool
    t0 = time.perf_counter()
    mj_rollout.rollout(mj_model, datas, states, ctrl, persistent_pool=True)
    run_s = time.perf_counter() - t0
    label = "all cores" if threads is None else f"{nthread} thread{'s' if nthread > 1 else ''}"
    return {"kind": f"native (physics only, C, {label})", "device": "cpu",
            "card": f"{platform.processor() or platform.machine()} x {nthread} threads",
            "batch": worlds, "worlds": worlds, "steps": steps, "dt": mj_model.opt.timestep,
            "compile_s": 0.0, "run_s": round(run_s, 3), "rate": worlds * steps / run_s,
            "unit": "world-steps/s", "peak_mem_gb": None, "status_ok": worlds}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="braking_0.4g")
    ap.add_argument("--threads", type=int, default=1, help="0: every host core")
    ap.add_argument("--worlds", type=int, default=16)
    a = ap.parse_args(argv)
    from mjx_rider import model as M
    from mjx_rider import scenarios as sc

    model = M.load()
    scen = sc.get(a.scenario, model.dt)
    row = native(model.mj, scen.steps, a.worlds, a.threads or None)
    print(f"{row['kind']}: {a.scenario} {row['steps']} steps x {row['worlds']} worlds in "
          f"{row['run_s']} s = {row['rate']:.0f} world-steps/s ({row['card']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
