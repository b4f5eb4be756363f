#!/usr/bin/env bash
# The first device call of a GPU session (<= 560 s), written so that one call answers as much as
# it can: the GPU stack alone, then one world of the rider model timed from process start
# (benchmarks/one_world_probe.py, 50 steps, the optimized HLO's census kept); if that
# world runs at a sane rate, the forward half of issue 12's benchmark (bench_throughput.py:
# batches 1 / 4096 / 65536, the 10k x 4 paper-scenario wall time, native MuJoCo beside);
# otherwise benchmarks/gpu_hang_probe.sh with the time left.
#
#   [BUDGET=540] [BATCHES=1,4096,65536] [PAPER=10000] bash benchmarks/gpu_first_call.sh OUT_DIR
#   (BUDGET: s for the whole call; BATCHES, PAPER: the forward benchmark's batches and paper sets)
set -u
out=${1:?usage: gpu_first_call.sh OUT_DIR}
mkdir -p "$out/hlo"
here=$(cd "$(dirname "$0")" && pwd)
export PYTHONPATH="$(cd "$here/.." && pwd)${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1
py=${PYTHON:-python3}
t0=$SECONDS
nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.max.sm --format=csv | tee "$out/gpu.txt"
echo "== trivial"
timeout -k 5 40 "$py" -c "
import time; t = time.perf_counter()
import jax, jax.numpy as jnp
f = jax.jit(lambda x: jnp.sin(x).sum()); x = jnp.ones(1000)
c = f.lower(x).compile(); print(jax.devices(), 'compile', round(time.perf_counter() - t, 3))
for k in range(2):
    t = time.perf_counter(); c(x).block_until_ready(); print('run', k, time.perf_counter() - t)
" 2>&1 | grep -v warp | tee "$out/trivial.log"
echo "== one world, model closed over, XLA defaults"
timeout -k 5 150 "$py" "$here/one_world_probe.py" --steps 50 --runs 3 --hlo "$out/hlo" 2>&1 \
  | grep -v warp | tee "$out/probe_default.log"
# sane: the 50-step world's second run under 0.125 s (2.5 ms a step)
if grep -q "50 steps: run 1" "$out/probe_default.log" && "$py" - "$out/probe_default.log" <<'PY'
import re, sys
t = [float(m.group(1)) for m in re.finditer(r"50 steps: run 1 ([\d.]+) s", open(sys.argv[1]).read())]
sys.exit(0 if t and t[0] < 0.125 else 1)
PY
then
  left=$((${BUDGET:-540} - (SECONDS - t0)))
  echo "== forward benchmark (limit $left s)"
  timeout -k 5 "$left" "$py" "$here/bench_throughput.py" --batches "${BATCHES:-1,4096,65536}" \
    --grad-batches "" --paper "${PAPER:-10000}" --out "$out" 2>&1 | grep -v warp
else
  left=$((${BUDGET:-540} - (SECONDS - t0)))
  echo "== not sane: the hang probe (limit $left s)"
  BUDGET=$left bash "$here/gpu_hang_probe.sh" "$out/hang"
fi
echo "== done after $((SECONDS - t0)) s"
