#!/usr/bin/env bash
# One device call (<= ~560 s): is the GPU's float32 noise in secant Jacobians TF32, and what does
# full float32 precision cost? (experiments/README.md, *Levenberg-Marquardt beside CMA-ES and
# Adam*: the H100's information-matrix errors came out 18-165x smaller than the CPU's.)
#   probe_default   precision_probe.py on the GPU, JAX's default matmul precision (TF32)
#   probe_highest   the same with --precision highest (full float32 dot products)
#   probe_cpu64     the same on this host's CPU in float64, --compare against both GPU runs
#   fwd_default     bench_throughput.py's forward row at BATCH worlds (default 65,536), default
#   fwd_highest     the same row with JAX_DEFAULT_MATMUL_PRECISION=highest, its own cache
#   smooth_lm       identifiability.py --case smooth (lm, cmaes; the 0.04 float32 secants of
#                   2026-12-23), with the precision that the probes found smooth (PRECISION)
# Every step runs in its own process under the time left; the results come back as one archive,
# OUT/precision.tar.gz (a device call returns at most 8 files, 2 folders down).
#
#   [BUDGET=560] [BATCH=65536] [PRECISION=highest] [STEPS="..."] \
#     bash benchmarks/gpu_precision_call.sh OUT
set -u
out=${1:?usage: gpu_precision_call.sh OUT_DIR}
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/.." && pwd)
export PYTHONUNBUFFERED=1 PYTHONPATH="$root:${PYTHONPATH:-}"
PYTHON=${PYTHON:-python3}
budget=${BUDGET:-560}
batch=${BATCH:-65536}
t0=$SECONDS
left() { echo $((budget - (SECONDS - t0) - 15)); }
read -r -a steps <<< "${STEPS:-probe_default probe_highest probe_cpu64 fwd_default fwd_highest smooth_lm}"
mkdir -p "$out/probe"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>/dev/null \
  | tee "$out/gpu.txt"
step() {  # name command...
  local name=$1
  shift
  local lim
  lim=$(left)
  if [ "$lim" -lt 20 ]; then echo "== $name: skipped (budget)"; return; fi
  echo "== $name (limit $lim s): $*"
  local s0=$SECONDS
  timeout -k 5 "$lim" "$@" > "$out/$name.log" 2>&1
  echo "== $name: rc $?, wall $((SECONDS - s0)) s"
  grep -v -i warp "$out/$name.log" | tail -n 20
}
probe=("$PYTHON" "$here/precision_probe.py" --results "$out/probe")
for s in "${steps[@]}"; do
  case $s in
    probe_default) step probe_default "${probe[@]}" --save "$out/probe/gpu_default.npz" ;;
    probe_highest) step probe_highest "${probe[@]}" --precision highest \
        --save "$out/probe/gpu_highest.npz" ;;
    probe_cpu64) step probe_cpu64 env JAX_PLATFORMS=cpu JAX_ENABLE_X64=1 "${probe[@]}" \
        --compare "$out"/probe/gpu_*.npz ;;
    fwd_default) step fwd_default env MJX_RIDER_JAX_CACHE=/tmp/jc_prec_d "$PYTHON" \
        "$here/bench_throughput.py" --batches "$batch" --grad-batches "" --paper 0 \
        --variants "" --out "$out/fwd_default" ;;
    fwd_highest) step fwd_highest env MJX_RIDER_JAX_CACHE=/tmp/jc_prec_h \
        JAX_DEFAULT_MATMUL_PRECISION=highest "$PYTHON" "$here/bench_throughput.py" \
        --batches "$batch" --grad-batches "" --paper 0 --variants "" --out "$out/fwd_highest" ;;
    smooth_lm) step smooth_lm env JAX_DEFAULT_MATMUL_PRECISION="${PRECISION:-highest}" \
        "$PYTHON" "$root/experiments/identifiability.py" --case smooth --tau-d 0.005 \
        --record-every 2 --methods lm,cmaes --lm-starts 8 --out "$out/smooth" ;;
    *) echo "unknown step $s" >&2; exit 2 ;;
  esac
done
find "$out" -name '*.png' -delete
find "$out" -name 'ckpt_*' -delete
tar -czf /tmp/precision.tar.gz -C "$out" . && mv /tmp/precision.tar.gz "$out/"
echo "== done after $((SECONDS - t0)) s"
