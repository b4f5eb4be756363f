#!/usr/bin/env bash
# The gradient row's three derivative programs on this machine, each cold (its own process and
# empty caches): reverse mode with 10-step checkpoint blocks (the fits' default), reverse mode
# keeping every step's residuals (--grad-checkpoint none) and forward mode (jax.jacfwd, one
# tangent per PID gain: --grad-mode forward). Then each again with only the exported program
# kept (XLA's cache emptied): the XLA compile alone, without the trace.
#   bash benchmarks/cpu_grad_autodiff_ab.sh OUT [SETS] [HORIZON_S]   (defaults 4 sets, 0.4 s)
set -u
out=${1:?usage: cpu_grad_autodiff_ab.sh OUT [SETS] [HORIZON_S]}
sets=${2:-4}
horizon=${3:-0.4}
here=$(cd "$(dirname "$0")" && pwd)
PYTHON=${PYTHON:-python3}
mkdir -p "$out"
for v in "reverse block" "reverse none" "forward block"; do
  read -r mode ck <<< "$v"
  name=${mode}_${ck}
  cache=$(mktemp -d)
  for pass in cold xla_only; do
    [ "$pass" = xla_only ] && find "$cache" -maxdepth 1 -type f -delete  # keep exported/
    echo "== $name $pass"
    MJX_RIDER_JAX_CACHE="$cache" "$PYTHON" "$here/bench_throughput.py" --batches "" \
      --grad-batches "$sets" --paper 0 --horizon "$horizon" --native-batch 16 \
      --grad-mode "$mode" --grad-checkpoint "$ck" --out "$out/${name}_$pass" 2>&1 \
      | grep "^| gradient"
  done
  rm -rf "$cache"
done
