#!/usr/bin/env bash
# A/B on the CPU, in one run on one machine: the batched gradient of bench_throughput.py (2
# parameter sets, a 0.3 s window: 500 steps) at two commits, each in its own process from an
# empty JAX compilation cache (cold) and then again with the cache that run filled (cached).
# What it separates: the first call's cost before the first gradient (trace, lowering, compile)
# with and without mjx_rider.aot's saved reverse pass. The rows are bench_throughput's, its
# compile_s column = first call - timed run.
#
#   bash benchmarks/cpu_grad_cache_ab.sh BASE_REV [NEW_REV (default: the working tree)]
set -eu
base=${1:?usage: cpu_grad_cache_ab.sh BASE_REV [NEW_REV]}
new=${2:-WORKTREE}
root=$(cd "$(dirname "$0")/.." && pwd)
py=${PYTHON:-$root/.venv/bin/python}
source "$root/benchmarks/ab_worktrees.sh"  # $tmp, src[A], src[B]
for side in A B; do
  for k in cold cached; do
    t0=$(date +%s.%N)
    (cd "${src[$side]}" && JAX_PLATFORMS=cpu MJX_RIDER_JAX_CACHE="$tmp/cache_$side" \
      PYTHONPATH="${src[$side]}" "$py" benchmarks/bench_throughput.py --batches "" \
      --grad-batches 2 --paper 0 --horizon 0.3 --native-batch 4 --out "$tmp/out_${side}_$k" \
      2>&1 | grep '^| gradient' | sed "s/^/$side $k: /")
    t1=$(date +%s.%N)
    "$py" -c "print('$side $k: process wall s', round($t1 - $t0, 1))"
  done
done
