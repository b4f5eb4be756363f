#!/usr/bin/env bash
# The second device call of a GPU session (<= 560 s), after gpu_first_call.sh found the world
# sane: issue 11's GPU Sobol' study (experiments/sensitivity/run_global_gpu.sh: N = 4096 of the
# 0.4 g braking sled, 53,248 rollouts, wall time compile included, the single-core native time
# of the same study beside it), then the gradient half of issue 12's benchmark
# (bench_throughput.py --grad-batches, native MuJoCo rows again in the same run).
#
#   [BUDGET=540] [N=4096] [GRAD=1,256,1024] bash benchmarks/gpu_second_call.sh OUT_DIR
set -u
out=${1:?usage: gpu_second_call.sh OUT_DIR}
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/.." && pwd)
export PYTHONPATH="$root${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1
export PYTHON=${PYTHON:-python3}
t0=$SECONDS
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"
echo "== Sobol' study on the GPU"
timeout -k 5 $((${BUDGET:-540} * 6 / 10)) bash "$root/experiments/sensitivity/run_global_gpu.sh" \
  "$out/sensitivity" 2>&1 | grep -v warp | tail -20
left=$((${BUDGET:-540} - (SECONDS - t0)))
echo "== gradient benchmark (limit $left s)"
timeout -k 5 "$left" "$PYTHON" "$here/bench_throughput.py" --batches "" \
  --grad-batches "${GRAD:-1,256,1024}" --paper 0 --out "$out" 2>&1 | grep -v warp
echo "== done after $((SECONDS - t0)) s"
