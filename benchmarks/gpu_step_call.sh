#!/usr/bin/env bash
# One device call (<= 580 s) for a round of changes to the step: issue 12's benchmark with the
# before rows of the changes' variants (bench_throughput --before/--variants), the paper batch,
# the forward row of an older commit's tree run in the same call on the same card (BEFORE_TREE:
# a `git archive` of that commit, e.g. .before/4d08ae0), and the kernel profile by stage.
#
#   [BUDGET=570] [VARIANTS=passive,solve] [BEFORE=65536] [BATCHES=16384,65536] [PAPER=10000]
#   [GRAD=] [PROFILE=65536] [BEFORE_TREE=.before/4d08ae0] bash benchmarks/gpu_step_call.sh OUT
#   (set a variable empty to skip its rows; make the older tree with
#    mkdir -p .before/REV && git archive REV mjx_rider models benchmarks tuning | tar -x -C .before/REV
#    and pass carry [".whl", ".before"] to the device call: .before/ is git-ignored)
set -u
out=${1:?usage: gpu_step_call.sh OUT_DIR}
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/.." && pwd)
export PYTHONUNBUFFERED=1 MJX_RIDER_JAX_CACHE=${MJX_RIDER_JAX_CACHE:-/tmp/mjx_rider_jc}
PYTHON=${PYTHON:-python3}
budget=${BUDGET:-570}
t0=$SECONDS
left() { echo $((budget - (SECONDS - t0))); }
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/gpu.txt"
echo "== this tree: before rows, forward, paper (limit $(( $(left) * 6 / 10 )) s)"
PYTHONPATH="$root:${PYTHONPATH:-}" timeout -k 5 $(( $(left) * 6 / 10 )) "$PYTHON" \
  "$here/bench_throughput.py" --before "${BEFORE-65536}" --variants "${VARIANTS-passive,solve}" \
  --batches "${BATCHES-16384,65536}" --grad-batches "${GRAD-}" --paper "${PAPER:-10000}" \
  --paper-seconds 8 --out "$out/r" 2>&1 | grep -v warp
pb=${PROFILE-65536}
if [ -n "$pb" ]; then
  echo "== kernel profile, $pb worlds, CUDA command buffers off (limit $(( $(left) / 2 )) s)"
  PYTHONPATH="$root:${PYTHONPATH:-}" XLA_FLAGS="${XLA_FLAGS:-} --xla_gpu_enable_command_buffer=" \
  timeout -k 5 $(( $(left) / 2 )) "$PYTHON" "$here/gpu_kernel_profile.py" --batch "$pb" \
    --steps 20 --top 25 --out "$out/k" 2>&1 | grep -v warp
  rm -rf "$out/k/trace"
fi
tree=${BEFORE_TREE-.before/4d08ae0}
if [ -n "$tree" ] && [ -d "$root/$tree" ]; then
  echo "== the tree $tree, same card, forward $(echo "${BEFORE-65536}" | cut -d, -f1) (limit $(left) s)"
  (cd "$root/$tree" && PYTHONPATH="$PWD:${PYTHONPATH:-}" MJX_RIDER_JAX_CACHE=/tmp/mjx_rider_jc_tree \
    timeout -k 5 "$(left)" "$PYTHON" benchmarks/bench_throughput.py --batches \
    "$(echo "${BEFORE-65536}" | cut -d, -f1)" --grad-batches "" --paper 0 --out "$out/tree" 2>&1 \
    | grep -v warp)
fi
rm -f "$out"/*/*.png "$out/tree/throughput.csv"  # the returned files are few; plots redrawn here
echo "== done after $((SECONDS - t0)) s"
