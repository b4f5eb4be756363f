#!/usr/bin/env bash
# One device call that finds where the GPU time of the rider model goes (the H100 of 2026-12-15
# compiled one world of 100 steps in 64 s and had not finished its first run after 99 s:
# benchmarks/results/gpu_2026-12-15.md). Each step has its own time limit and writes its
# output as it goes, so a hang costs one step, not the call.
#
#   bash benchmarks/gpu_diagnose.sh OUT_DIR        (<= 560 s)
#
# 1. the GPU stack alone: first and second run of a trivial jitted program;
# 2. one world, 100 steps, compile / first run / second run, with XLA's defaults and with CUDA
#    command buffers off (XLA_FLAGS=--xla_gpu_enable_command_buffer=), each in a fresh process;
# 3. the cumulative stage profile (benchmarks/profile_stages.py) at batch 1 and 4096, 100 steps.
set -u
out=${1:?usage: gpu_diagnose.sh OUT_DIR}
mkdir -p "$out"
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/.." && pwd)
export PYTHONPATH="$root${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1
py=${PYTHON:-python}
step() {  # name limit command...
  local name=$1 limit=$2
  shift 2
  echo "== $name (limit $limit s)" | tee -a "$out/diagnose.log"
  timeout -k 5 "$limit" "$@" >> "$out/diagnose.log" 2>&1
  echo "== $name: rc $?" | tee -a "$out/diagnose.log"
}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$out/gpu.txt" 2>&1
step trivial 60 "$py" -c "
import time; t = time.perf_counter()
import jax, jax.numpy as jnp
f = jax.jit(lambda x: jnp.sin(x).sum()); x = jnp.ones(1000)
c = f.lower(x).compile(); print('compile', time.perf_counter() - t)
for k in range(2):
    t = time.perf_counter(); c(x).block_until_ready(); print('run', k, time.perf_counter() - t)
"
one_world='
import time, sys; t = time.perf_counter()
def T(s): print(f"{time.perf_counter() - t:8.2f} s {s}", flush=True)
import jax
from mjx_rider import model as M, params as rp, scenarios as sc, rollout
m = M.load(); mx = rollout.put_model(m)
d = sc.sled(m.dt, lead_in=0.0).truncated(0.1).drive()
g = jax.jit(lambda p, d: rollout.make_rollout(m, rollout.Settings())(mx, p, d))
c = g.lower(rp.default_params(), d).compile(); T("compiled")
for k in range(3):
    jax.block_until_ready(c(rp.default_params(), d)); T(f"run {k}")
'
step one-world-default 130 "$py" -c "$one_world"
XLA_FLAGS="${XLA_FLAGS:-} --xla_gpu_enable_command_buffer=" \
  step one-world-no-command-buffers 130 "$py" -c "$one_world"
step stages-batch1 120 "$py" "$here/profile_stages.py" --batch 1 --steps 100 --out "$out"
step stages-batch4096 120 "$py" "$here/profile_stages.py" --batch 4096 --steps 100 --out "$out"
