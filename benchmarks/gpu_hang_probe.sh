#!/usr/bin/env bash
# Where one world of the rider model hangs on the H100 (2026-12-15: 50 steps compiled in 76 s, and
# the first run had not finished after 84 s, nor after 120 s with the compile cached; a 12x12
# Cholesky + triangular solve in a 50-step scan, the step's only library calls, ran in 2.9 ms).
# One device call (<= BUDGET s, default 540), each part under its own limit, output as it goes:
#
#   [BUDGET=540] bash benchmarks/gpu_hang_probe.sh OUT_DIR
#
# 1. the probe (benchmarks/one_world_probe.py, 50 steps) in the background; once it prints
#    "compiled", five samples of the GPU's utilisation (busy: a kernel runs; idle: the host
#    waits) and a native backtrace of every thread (gdb); it runs on through part 2 and is
#    stopped before part 3;
# 2. two steps of the same world (benchmarks/gpu_kernel_profile.py): if they finish, one traced
#    run gives each kernel's device time (a pathological kernel stands out; a deadlock hangs here
#    too);
# 3. the same probe once per variant, each in a fresh process: CUDA_LAUNCH_BLOCKING=1 (every
#    launch synchronous: a cross-stream wait cannot hang; the default's compiled program is
#    reused), then, each with a fresh ~80 s compile, the latency-hiding scheduler off (the step's
#    loops hold 13 async fusion-start/-done pairs of their output writes, which XLA schedules on
#    another stream) and dynamic-slice fusion off.
set -u
out=${1:?usage: gpu_hang_probe.sh OUT_DIR}
mkdir -p "$out"
here=$(cd "$(dirname "$0")" && pwd)
export PYTHONPATH="$(cd "$here/.." && pwd)${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1
# a fresh cache: XLA_FLAGS are part of its key, so each XLA variant compiles anew, while
# CUDA_LAUNCH_BLOCKING (not in the key) reuses the default's program and skips its ~80 s compile
export MJX_RIDER_JAX_CACHE=/tmp/hang_probe_cache_$$  # not under OUT: it would travel back
py=${PYTHON:-python3}
t0=$SECONDS
left() { echo $((${BUDGET:-540} - (SECONDS - t0))); }

log=$out/hang_default.log
"$py" "$here/one_world_probe.py" --steps 50 --runs 2 > "$log" 2>&1 &
pid=$!
while ! grep -q "compiled" "$log" 2>/dev/null; do
  kill -0 $pid 2>/dev/null || break
  [ $((SECONDS - t0)) -gt 150 ] && break
  sleep 1
done
sleep 10
for k in 1 2 3 4 5; do
  nvidia-smi --query-gpu=utilization.gpu,utilization.memory,power.draw --format=csv,noheader >> "$out/utilisation.txt" 2>&1
  sleep 1
done
timeout -k 2 30 gdb -p $pid -batch -ex "thread apply all bt 25" > "$out/backtrace.txt" 2>&1
echo "== default, during its first run: utilisation: $(tr '\n' ';' < "$out/utilisation.txt")"
echo "   native frames naming CUDA / PTX / XLA's executable (backtrace.txt):"
grep -o -E "in [A-Za-z_:~0-9]*(cu[A-Z][A-Za-z]*|ptx|Ptx|nvJit|Thunk|Execute|Synchron|Wait)[A-Za-z_:0-9]*" \
  "$out/backtrace.txt" | sort | uniq -c | sort -rn | head -15
# the default probe keeps running during the kernel profile (a first run that is only slow,
# e.g. the driver JIT-compiling PTX, may still end); it is stopped before the variants

variant() {  # name env...
  local name=$1 lim
  shift
  lim=$(left)
  [ "$lim" -gt 170 ] && lim=170
  [ "$lim" -lt 30 ] && { echo "== $name: skipped (time)"; return; }
  echo "== $name (limit $lim s)"
  env "$@" timeout -k 3 "$lim" "$py" "$here/one_world_probe.py" --steps 50 --runs 2 2>&1 \
    | grep -E "compiled|run " | tee "$out/hang_$name.log"
}
lim=$(left); [ "$lim" -gt 170 ] && lim=170
echo "== kernel profile, 2 steps, record every step (limit $lim s)"
timeout -k 3 "$lim" "$py" "$here/gpu_kernel_profile.py" --steps 2 --out "$out/kernels_2" --top 25 2>&1 \
  | grep --line-buffered -v -i warp | tee "$out/kernels_2.log"
kill -9 $pid 2>/dev/null
echo "== default after $((SECONDS - t0)) s: $(grep -c 'run ' "$log") runs finished"
grep -E "compiled|run " "$log"
variant launch_blocking CUDA_LAUNCH_BLOCKING=1
variant no_lhs XLA_FLAGS="${XLA_FLAGS:-} --xla_gpu_enable_latency_hiding_scheduler=false"
variant no_ds_fusion XLA_FLAGS="${XLA_FLAGS:-} --xla_gpu_enable_dynamic_slice_fusion=false"
echo "== done after $((SECONDS - t0)) s"
