#!/usr/bin/env bash
# The GPU studies of experiments/README.md, one after another, each under a time limit so that a
# slow one cannot eat the others' time; logs (with wall times) and results go to $1.
#
#   bash experiments/gpu_studies.sh OUT_DIR [one|full-cmaes|full-gradient|tune] ...
#
# one            identifiability.py --case one (one trial, CMA-ES then gradient; wall time with
#                compile from a cold compilation cache: the issue's GPU timing of a 1-trial fit)
# one-gradient   the same, gradient only
# full-cmaes     identifiability.py --case full --methods cmaes (4 trials, 12 parameters)
# full-gradient  identifiability.py --case full --methods gradient
# tune           tune_vs_zn.py (CMA-ES vs Ziegler-Nichols on sled, circle, braking 0.4 g)
#
# Limits (s) are set by LIMIT_<name> (e.g. LIMIT_one=420), extra arguments of a study's script by
# ARGS_<name> (e.g. ARGS_tune="--popsize 48 --generations 30"; '-' for '_' in the name: ARGS_full_cmaes).
# The JAX compilation cache goes to
# $MJX_RIDER_JAX_CACHE (default: a fresh folder under OUT_DIR, so compile times are cold).
set -u
out=${1:?usage: gpu_studies.sh OUT_DIR [study ...]}
shift
studies=("$@")
[ ${#studies[@]} -eq 0 ] && studies=(one full-cmaes tune full-gradient)
here=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$out"
export MJX_RIDER_JAX_CACHE=${MJX_RIDER_JAX_CACHE:-$out/jax_cache}
{
  date -u +%FT%TZ
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>/dev/null || true
  python -c "import jax, mujoco; print('jax', jax.__version__, 'mujoco', mujoco.__version__, jax.devices())"
  git -C "$here/.." rev-parse HEAD 2>/dev/null || true
} > "$out/environment.txt" 2>&1

run() {  # name limit command...
  local name=$1 limit=$2 extra
  shift 2
  extra="ARGS_${name//-/_}"
  # shellcheck disable=SC2206
  local more=(${!extra:-})
  set -- "$@" "${more[@]}"
  local t0=$SECONDS
  echo "== $name (limit ${limit} s): $*" | tee -a "$out/studies.log"
  timeout "$limit" "$@" > "$out/$name.log" 2>&1
  local rc=$?
  echo "== $name: rc $rc, wall $((SECONDS - t0)) s" | tee -a "$out/studies.log"
}

for s in "${studies[@]}"; do
  case $s in
    one-gradient) run one-gradient "${LIMIT_one_gradient:-420}" python "$here/identifiability.py" \
           --case one --methods gradient --out "$out/identifiability_one_gradient" ;;
    one) run one "${LIMIT_one:-420}" python "$here/identifiability.py" --case one \
           --out "$out/identifiability" ;;
    full-cmaes) run full-cmaes "${LIMIT_full_cmaes:-300}" python "$here/identifiability.py" \
           --case full --methods cmaes --out "$out/identifiability_cmaes" ;;
    full-gradient) run full-gradient "${LIMIT_full_gradient:-500}" python \
           "$here/identifiability.py" --case full --methods gradient \
           --out "$out/identifiability_gradient" ;;
    tune) run tune "${LIMIT_tune:-420}" python "$here/tune_vs_zn.py" --out "$out/tune_vs_zn" ;;
    *) echo "unknown study $s" >&2; exit 2 ;;
  esac
done
