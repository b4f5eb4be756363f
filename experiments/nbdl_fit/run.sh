#!/usr/bin/env bash
# Issue 10: fit the active neck to the NBDL 8 g / 12 g calibration runs, then tune the paper's
# three PIDs on the fitted neck, then rate everything with `mjx-rider validate`.
#
#   bash experiments/nbdl_fit/run.sh OUT_DIR [step ...]
#
# steps (default: all, in this order; each reads the previous ones' results from OUT_DIR):
#   fit-cmaes     mjx_rider fit --method cmaes on 14 runs, 6 held out (3 per severity)
#   fit-gradient  the same by gradient descent (Adam through the rollouts), from the same start
#   tune-paper    the paper's controller: flexor/extensor/roll PIDs, no delay, the paper's groups
#                 only (recruit = 0), the fitted neck fixed (controllers.py), mjx_rider tune cmaes
#   tune-recruit  the option beyond the paper: the fitted recruitment of the other extensors
#                 kept, and the flexor PID's recruitment of SCM/scalenes and the yaw group free
#                 (spec_tune_recruit.json)
#   tune-physio   the physiological controller: the fitted delay and activation dynamics kept
#   tune-paper-pitch  tune-paper with only the two pitch PIDs free (spec_tune_pitch.json) and the
#                 roll PID taken from PAPER_ROLL (default: default_params()'s)
#   tune-paper-roll15  tune-paper with the roll loop's kp <= 15, ki <= 50 (spec_tune_roll15.json)
#   (PAPER_FLAGS: extra controllers.py options for the tune-paper steps, e.g. "--activation 0.01,0.04": the
#   paper ignored activation dynamics, so the fitted ones replaced by MuJoCo's defaults)
#   validate      mjx_rider validate with the paper-tuned and the physiological parameters
#
# The NBDL 15 g runs are held out for validation and are not read here. Sizes: POP, GENS (fit
# CMA-ES), STEPS (fit gradient), FIT_AUTODIFF (fit gradient: reverse, or forward for the
# gradient by jax.jacfwd), TPOP, TGENS (tune), LIMIT_<step> (s) per step; QUICK=1 makes a
# CPU smoke run (2+2 runs, tiny searches). FIT_SPEC (default spec_nbdl.json; spec_nbdl_fv.json
# also frees the muscles' force-velocity curve), FIT_OBJ, FIT_LEAD_IN (s, default 0.5; 2 lets the
# ripple term see a reflex limit cycle that takes ~1 s to grow; with relative angles add
# onset_tilt=1 to FIT_OBJ, or a large search starts the head pre-flexed: experiments/README.md,
# *The fit on a GPU*), FIT_BASE (a params or result JSON: the fits' start and non-free values;
# default default_params()), TUNE_FLAGS, OBJ override the
# losses and options, TUNE_SCENARIOS the tunes' scenarios (defaults: the 2026-12-15 runs of
# experiments/README.md). Each step runs under `timeout`; a step cut off by its
# limit resumes with the same command (the fits and tunes checkpoint: RESUME=1).
set -u
out=${1:?usage: run.sh OUT_DIR [step ...]}
shift
steps=("$@")
[ ${#steps[@]} -eq 0 ] && steps=(fit-cmaes fit-gradient tune-paper tune-recruit tune-physio validate)
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
data=${NBDL_DIR:-$root/experiments/data/nbdl}
mkdir -p "$out"
# the repository's code, installed or not (PYTHON: the interpreter, default python)
export PYTHONPATH="$root${PYTHONPATH:+:$PYTHONPATH}"
py=${PYTHON:-python}
mjx_rider() { "$py" -c 'import sys; from tuning.cli import main; sys.exit(main(sys.argv[1:]))' "$@"; }
export -f mjx_rider
export py
export MJX_RIDER_JAX_CACHE=${MJX_RIDER_JAX_CACHE:-$out/jax_cache}

# The split (fixed, stated in experiments/README.md): per severity the three highest run numbers
# are held out, the other seven fitted.
HOLDOUT=(nbdl_8g_frontal_1596 nbdl_8g_frontal_1597 nbdl_8g_frontal_1649
         nbdl_12g_frontal_1615 nbdl_12g_frontal_1616 nbdl_12g_frontal_1617)
trials=("$data"/nbdl_8g_frontal_*.csv "$data"/nbdl_12g_frontal_*.csv)
POP=${POP:-32} GENS=${GENS:-80} STEPS=${STEPS:-60} TPOP=${TPOP:-32} TGENS=${TGENS:-40}
tune_extra=()
if [ "${QUICK:-0}" = 1 ]; then
  trials=("$data"/nbdl_8g_frontal_1587.csv "$data"/nbdl_8g_frontal_1649.csv
          "$data"/nbdl_12g_frontal_1607.csv "$data"/nbdl_12g_frontal_1617.csv)
  HOLDOUT=(nbdl_8g_frontal_1649 nbdl_12g_frontal_1617)
  POP=4 GENS=2 STEPS=2 TPOP=4 TGENS=2
  tune_extra=(--duration 1.5 --zn-points 3 --zn-duration 0.5)
fi
resume=()
[ "${RESUME:-0}" = 1 ] && resume=(--resume) || resume=(--force)
# the fit's loss: head pitch tracking plus the activations' fast part over the whole recording,
# lead-in included: without it a 12 x 25 CPU fit held the head at rest by a flexor limit cycle
# (0.88 peak to peak) whose phase at impact the tracking then exploited (validate, with another
# lead-in, rated that neck 0.60 ISO at 8 g)
FIT_OBJ=${FIT_OBJ:-tracking_rms=1,activation_ripple=30}
fit_args=(--trials "${trials[@]}" --holdout "${HOLDOUT[@]}" --relative-angles
          --spec "${FIT_SPEC:-$here/spec_nbdl.json}" --lead-in "${FIT_LEAD_IN:-0.5}" --record-every 2 --seed 0
          --no-progress --objective "$FIT_OBJ")
# FIT_MODEL: an MJCF file (with its _meta.json) instead of the shipped rider, for every step
model_args=()
[ -n "${FIT_MODEL:-}" ] && model_args=(--model "$FIT_MODEL")
fit_args+=("${model_args[@]}")
# FIT_BASE: a parameter JSON whose values start the fits and fill their non-free parameters
# (mjx-rider fit --base; default default_params()): the same start for a CMA-ES fit and a later
# gradient fit after default_params() changed
[ -n "${FIT_BASE:-}" ] && fit_args+=(--base "$FIT_BASE")
# each scenario weighed by 1 / ZN's objective and the search started at the ZN gains: the sled,
# which no gain set can hold (its flexors are too weak: experiments/README.md), would otherwise
# drown the circle and the braking sled (a 12 x 15 CPU run without them: circle worse than ZN)
TUNE_FLAGS=${TUNE_FLAGS:---zn-relative --start-from-zn}
OBJ=${OBJ:-upright_rms=1,upright_peak=0.2,effort=0.1,activation_rate=0.2,activation_ripple=50}
# the tunes' scenarios; default_params() since the seventeenth session was tuned with the two 4 s
# brakings added (experiments/README.md, *The 0.4 g braking's swing is a roll limit cycle*):
# TUNE_SCENARIOS=sled,circle,braking_0.4g,braking_0.2g_4s,braking_0.4g_4s
TUNE_SCENARIOS=${TUNE_SCENARIOS:-sled,circle,braking_0.4g}

{
  date -u +%FT%TZ
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>/dev/null || true
  "$py" -c "import jax, mujoco; print('jax', jax.__version__, 'mujoco', mujoco.__version__, jax.devices())"
  git -C "$root" rev-parse HEAD 2>/dev/null || true
  echo "POP=$POP GENS=$GENS STEPS=$STEPS TPOP=$TPOP TGENS=$TGENS QUICK=${QUICK:-0} FIT_MODEL=${FIT_MODEL:-}"
} > "$out/environment.txt" 2>&1

run() {  # name default_limit command...
  local name=$1 limit=$2
  shift 2
  local var="LIMIT_${name//-/_}"
  limit=${!var:-$limit}
  local t0=$SECONDS
  echo "== $name (limit ${limit} s): $*" | tee -a "$out/steps.log"
  timeout "$limit" bash -c '"$@"' _ "$@" > "$out/$name.log" 2>&1
  local rc=$?
  echo "== $name: rc $rc, wall $((SECONDS - t0)) s" | tee -a "$out/steps.log"
}

tune_step() {  # name base_variant spec [controllers.py options]
  local name=$1 variant=$2 spec=$3
  shift 3
  "$py" "$here/controllers.py" "$out/fit_cmaes/result.json" "$variant" "$out/$name.base.json" \
    "$@" || return
  run "$name" 420 mjx_rider tune --method cmaes --spec "$spec" --base "$out/$name.base.json" \
    --scenarios "$TUNE_SCENARIOS" --objective "$OBJ" --popsize "$TPOP" \
    --generations "$TGENS" --seed 0 --no-progress $TUNE_FLAGS "${tune_extra[@]}" \
    "${model_args[@]}" "${resume[@]}" --out "$out/$name"
}

for s in "${steps[@]}"; do
  case $s in
    fit-cmaes) run fit-cmaes 300 mjx_rider fit "${fit_args[@]}" --method cmaes \
        --popsize "$POP" --generations "$GENS" "${resume[@]}" --out "$out/fit_cmaes" ;;
    fit-gradient) run fit-gradient 420 mjx_rider fit "${fit_args[@]}" --method gradient \
        --steps "$STEPS" --lr 0.05 --autodiff "${FIT_AUTODIFF:-reverse}" "${resume[@]}" \
        --out "$out/fit_gradient" ;;
    tune-paper) tune_step tune-paper paper pid ${PAPER_FLAGS:-} ;;
    tune-recruit) tune_step tune-recruit recruit "$here/spec_tune_recruit.json" ;;
    tune-physio) tune_step tune-physio physio pid ;;
    tune-paper-pitch) tune_step tune-paper-pitch paper "$here/spec_tune_pitch.json" \
        --roll "${PAPER_ROLL:-default}" ${PAPER_FLAGS:-} ;;
    tune-paper-roll15) tune_step tune-paper-roll15 paper "$here/spec_tune_roll15.json" \
        ${PAPER_FLAGS:-} ;;
    validate)
      q=()
      [ "${QUICK:-0}" = 1 ] && q=(--quick)
      for v in paper paper-pitch recruit physio; do
        [ -f "$out/tune-$v/result.json" ] || continue
        run "validate-$v" 300 mjx_rider validate --params "$out/tune-$v/result.json" \
          --nbdl "$data" "${q[@]}" "${model_args[@]}" --out "$out/validate_$v" --force
      done ;;
    *) echo "unknown step $s" >&2; exit 2 ;;
  esac
done
