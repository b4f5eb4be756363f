#!/usr/bin/env bash
# One device call of issue 10's tunes on a fitted neck: `run.sh <step>` once per entry of TUNES,
# one after another, each from the same fit (FIT_RESULT) on the same model (FIT_MODEL), into
# OUT/<name>/; the results go back as one archive, $OUT_ARCHIVE (default OUT/all.tar.gz), without
# checkpoints, PNGs or the compilation cache.
#
#   FIT_RESULT=.../fit_cmaes/result.json [FIT_MODEL=...xml] [BUDGET=540] [TPOP=24] [TGENS=25] \
#     TUNES="name:step:tune flags[:controllers.py flags] ..." bash experiments/nbdl_fit/gpu_tunes.sh OUT
#
# e.g. TUNES="beat_rest:tune-paper:--zn-relative beat --start-from-zn --t-from -0.5:--activation 0.01,0.04"
# (flags inside an entry separated by spaces; entries by ';'). Each tune gets the budget left,
# split over the tunes still to run; a tune cut off by its limit has no result.json.
# The NBDL 15 g runs are not read (run.sh reads experiments/data/nbdl: 8 g and 12 g only).
set -u
out=${1:?usage: gpu_tunes.sh OUT_DIR}
here=$(cd "$(dirname "$0")" && pwd)
fit=${FIT_RESULT:?FIT_RESULT: the fit result.json the tunes start from}
budget=${BUDGET:-540}
t0=$SECONDS
mkdir -p "$out"
export PYTHONUNBUFFERED=1 PYTHON=${PYTHON:-python3} MJX_RIDER_JAX_CACHE=${MJX_RIDER_JAX_CACHE:-/tmp/mjx_rider_jc_tunes}
export TPOP=${TPOP:-24} TGENS=${TGENS:-25}
export TUNE_SCENARIOS=${TUNE_SCENARIOS:-sled,circle,braking_0.4g,braking_0.2g_4s,braking_0.4g_4s}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader > "$out/gpu.txt" 2>&1
IFS=';' read -r -a entries <<< "${TUNES:?TUNES: name:step:flags[:controllers flags];...}"
n=${#entries[@]}
for i in "${!entries[@]}"; do
  IFS=':' read -r name step flags cflags <<< "${entries[$i]}"
  name=${name// /}
  lim=$(( (budget - (SECONDS - t0)) / (n - i) ))
  mkdir -p "$out/$name/fit_cmaes" && cp "$fit" "$out/$name/fit_cmaes/result.json"
  echo "== $name: $step, TUNE_FLAGS=$flags PAPER_FLAGS=${cflags:-} (limit $lim s)"
  env TUNE_FLAGS="$flags" PAPER_FLAGS="${cflags:-}" "LIMIT_${step//-/_}=$lim" \
    bash "$here/run.sh" "$out/$name" "$step"
  tail -n 2 "$out/$name/$step.log"
done
rm -rf "$out"/*/jax_cache; find "$out" -name "ckpt_*" -delete; find "$out" -name '*.png' -delete
arch=${OUT_ARCHIVE:-$out/all.tar.gz}
tar -czf /tmp/gpu_tunes.tar.gz -C "$out" . && mv /tmp/gpu_tunes.tar.gz "$arch"
echo "== done after $((SECONDS - t0)) s"
