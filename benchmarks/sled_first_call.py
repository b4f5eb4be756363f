"""One world of the whole 9 s sled with ``default_params()``: the first call (trace, compile and
run, no persistent cache) and the median of 5 later runs, in one line, for A/B runs of two code
trees in alternating processes (``benchmarks/results/cpu_simulate_boost_ab.md``):

    for r in 1 2 3 4; do
      (cd .before/REV && JAX_PLATFORMS=cpu PYTHONPATH=$PWD \
        python ../../benchmarks/sled_first_call.py A)
      JAX_PLATFORMS=cpu PYTHONPATH=$PWD python benchmarks/sled_first_call.py B
    done
"""

import sys
import time

import jax
import numpy as np

from mjx_rider import params as rp
from mjx_rider import rollout
from mjx_rider import scenarios as sc
from mjx_rider.model import load

model = load()
mx = rollout.put_model(model)
scen = sc.sled(model.dt)
drive, p = scen.drive(), rp.default_params()
ro = rollout.make_rollout(model, rollout.Settings(record_every=10))
f = jax.jit(lambda p, d: ro(mx, p, d))
t0 = time.perf_counter()
jax.block_until_ready(f(p, drive))
first = time.perf_counter() - t0
runs = []
for _ in range(5):
    t0 = time.perf_counter()
    jax.block_until_ready(f(p, drive))
    runs.append(time.perf_counter() - t0)
label = sys.argv[1] if len(sys.argv) > 1 else ""
print(f"{label}: first call {first:.2f} s, run median {np.median(runs):.3f} s "
      f"({scen.steps} steps), runs {[round(t, 3) for t in runs]}, {jax.default_backend()}")
