#!/usr/bin/env bash
# One device call (<= 560 s) for the changes of mjx_rider/kinematics.py: issue 12's benchmark
# with before rows in the same run (--before N --variants V: the step before each change), the
# forward batches, the paper batch and the 1024-set gradient with an empty compilation cache; the kernel profile of a 4096-world step by stage (CUDA command buffers off,
# so each kernel is seen); then the 1024-set gradient again in a new process, with the cache and
# the saved reverse pass the first process left (GRAD="" skips both gradient parts).
#
#   (set a variable empty to skip its rows)
#   [BUDGET=550] [BEFORE=4096,16384] [VARIANTS=mjx,kinematics,armature] [BATCHES=...]
#   [PAPER=10000] [PAPER_SECONDS=8,0] [GRAD=1024] [PROFILE=4096] bash benchmarks/gpu_kinematics_call.sh OUT_DIR
#   (PROFILE: the profile's batch)
set -u
out=${1:?usage: gpu_kinematics_call.sh OUT_DIR}
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/.." && pwd)
export PYTHONPATH="$root${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1
export MJX_RIDER_JAX_CACHE=${MJX_RIDER_JAX_CACHE:-/tmp/mjx_rider_jc}
PYTHON=${PYTHON:-python3}
budget=${BUDGET:-550}
t0=$SECONDS
left() { echo $((budget - (SECONDS - t0))); }
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"
share=7; [ -n "${GRAD-1024}" ] || share=9  # tenths of the budget for the benchmark
echo "== throughput, before/after (limit $(( $(left) * share / 10 )) s)"
timeout -k 5 $(( $(left) * share / 10 )) "$PYTHON" "$here/bench_throughput.py" \
  --before "${BEFORE-4096,16384}" --variants "${VARIANTS-mjx,kinematics,armature}" \
  --batches "${BATCHES-1,4096,16384,65536}" \
  --grad-batches "${GRAD-1024}" --paper "${PAPER:-10000}" --paper-seconds "${PAPER_SECONDS-8,0}" \
  --out "$out" 2>&1 | grep -v warp
pb=${PROFILE:-4096}
echo "== kernel profile, $pb worlds, CUDA command buffers off (limit $(( $(left) / 2 )) s)"
XLA_FLAGS="${XLA_FLAGS:-} --xla_gpu_enable_command_buffer=" \
timeout -k 5 $(( $(left) / 2 )) "$PYTHON" "$here/gpu_kernel_profile.py" --batch "$pb" --steps 20 \
  --top 25 --out "$out/kernels_$pb" 2>&1 | grep -v warp
rm -rf "$out/kernels_$pb/trace"  # large; kernels.csv and stages.csv hold what was read
[ -n "${GRAD-1024}" ] || { echo "== done after $((SECONDS - t0)) s"; exit 0; }
echo "== gradient again, new process, cache filled (limit $(left) s)"
timeout -k 5 "$(left)" "$PYTHON" "$here/bench_throughput.py" --batches "" --grad-batches "${GRAD-1024}" \
  --paper 0 --out "$out/second" 2>&1 | grep -v warp
echo "== done after $((SECONDS - t0)) s"
