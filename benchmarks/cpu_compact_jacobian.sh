#!/usr/bin/env bash
# The compact tendon Jacobian (change 8 of mjx_rider.kinematics) against the routes before it
# on this CPU, one command: forward rows at 1, 16 and 64 worlds of today's step and of the
# states fulljac (the whole ten_J), points (change 6's point-force route, the CPU default
# before 2026-12-24d) and gathersum (change 8's first form) in one process; then the 4-world
# gradient row of today's step and of the points state, each in its own process.
#
#   bash benchmarks/cpu_compact_jacobian.sh OUT_DIR      (~10 min on 2 cores)
set -u
out=${1:?usage: cpu_compact_jacobian.sh OUT_DIR}
here=$(cd "$(dirname "$0")" && pwd)
PYTHON=${PYTHON:-python3}
mkdir -p "$out"
run() {
  "$PYTHON" "$here/bench_throughput.py" --paper 0 "$@" 2>&1 | grep -v warp | grep '^| \(kind\|forward\|gradient\|native\)'
}
echo "== forward, one process"
run --batches 1,16,64 --grad-batches "" --before 1,16,64 --variants fulljac,points,gathersum \
  --out "$out/forward"
for v in "" points; do
  echo "== gradient, ${v:-today}"
  run --batches "" --grad-batches 4 --variants "" ${v:+--step-variant $v} --out "$out/grad_${v:-today}"
done
