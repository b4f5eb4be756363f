#!/usr/bin/env bash
# The reflex boost's cost on the GPU's forward rate (2026-12-25): three code states of the step,
# each in its own process and compilation cache, alternated over ROUNDS rounds, forward 65,536
# worlds (the sled's 2.2 s), then today's tree at 131,072 and its cold 1024-set gradient by
# forward mode. The states:
#   pre   .before/793085b, the step before the boost (ad3bc17)
#   loop  .before/6f23ec2, the boost's state updated inside the step (a 4th delay-line column)
#   new   this tree: the boost's state series computed before the step loop (control.boost_series)
# Make the trees with: mkdir -p .before/REV && git archive REV mjx_rider models benchmarks tuning
#   | tar -x -C .before/REV, and pass carry [".whl", ".before"] to the device call.
#   [ROUNDS=2] [STATES="pre loop new"] [WIDE=131072] [GRAD=1024] bash benchmarks/gpu_boost_ab.sh OUT
# (WIDE / GRAD empty: skip those rows)
set -u
out=${1:?usage: gpu_boost_ab.sh OUT_DIR}
export PYTHONUNBUFFERED=1
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/gpu.txt"
one() {  # label tree batches [bench_throughput arguments]
  local label=$1 dir=$2 b=$3
  shift 3
  echo "== $label ($dir), forward $b"
  (cd "$dir" && PYTHONPATH="$PWD:/tmp/site" MJX_RIDER_JAX_CACHE="/tmp/jc_$label" \
    timeout -k 5 150 python3 benchmarks/bench_throughput.py --batches "$b" --variants "" \
    --grad-batches "" --paper 0 "$@" --out "$out/${label}_$b.$SECONDS" 2>&1 | grep -v warp \
    | grep "^| forward\|^| gradient\|all cores")
}
declare -A tree=([pre]=.before/793085b [loop]=.before/6f23ec2 [new]=.)
for r in $(seq "${ROUNDS:-2}"); do
  for s in ${STATES:-pre loop new}; do one "$s" "${tree[$s]}" 65536; done
done
[ -n "${WIDE-131072}" ] && one new . "${WIDE-131072}"
if [ -n "${GRAD-1024}" ]; then
  echo "== new: gradient ${GRAD-1024} by forward mode, empty cache"
  rm -rf /tmp/jc_grad_new
  (PYTHONPATH="$PWD:/tmp/site" MJX_RIDER_JAX_CACHE=/tmp/jc_grad_new timeout -k 5 200 python3 \
    benchmarks/bench_throughput.py --batches "" --variants "" --grad-batches "${GRAD-1024}" \
    --grad-mode forward --paper 0 --out "$out/grad_new" 2>&1 | grep -v warp \
    | grep "^| gradient\|all cores")
fi
rm -f "$out"/*/*.png
