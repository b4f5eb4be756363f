#!/usr/bin/env bash
# One device call (<= ~580 s) of issue 10's NBDL fits on a GPU: `run.sh fit-cmaes` once per
# variant, one after another, each under its share of the budget, into OUT/<variant>/. The
# compilation cache is shared (variants of equal shapes reuse the compile). The results go back
# as one archive, OUT/nbdl_fits.tar.gz (a device call returns at most 8 files, 2 folders down),
# without the per-trial PNGs and the search's checkpoints (`mjx-rider validate` redraws the plots).
#
#   [BUDGET=560] [POP=32] [GENS=80] [VARIANTS="base peak peak_lead2"] \
#     bash experiments/nbdl_fit/gpu_fit_call.sh OUT
#
# variants (name: objective, lead-in; all with spec_nbdl.json, the 14 fitted / 6 held-out runs):
#   base        tracking_rms=1,activation_ripple=30, 0.5 s: the adopted CPU fit's loss, the GPU's search size
#   peak        + tracking_peak=0.5 (the flexion peak's error, deg), 0.5 s
#   peak_lead2  the same with a 2 s lead-in (the ripple term then sees a reflex limit cycle at rest)
#   lead2       tracking_rms=1,activation_ripple=30, 2 s
#   lead2_onset, peak_lead2_onset  lead2, peak_lead2 plus onset_tilt=1 (deg: the head's tilt at
#               sled onset; the relative angles do not see a head that starts pre-flexed, which
#               the variants above used: experiments/README.md, *The fit on a GPU*)
#   lead2_onset_r100  lead2_onset with activation_ripple=100
#   stiff_lead2_onset, stiff_peak_lead2_onset  lead2_onset, peak_lead2_onset with
#               spec_nbdl_stiff.json (the passive flexion stiffening free to x 4)
#   chin_lead2_onset, chin_peak_lead2_onset  the same with spec_nbdl_chin.json (spec_nbdl.json
#               plus the chin-chest contact's gap and stiffness: mjx_rider.chin_contact)
#   chin_peak_lead2_onset_rest  chin_peak_lead2_onset plus onset_activation=50 (the groups'
#               activation held at onset above 5 %: no fit meets its trials braced)
#   chin_peak_lead2_onset_rest_r100  the same with activation_ripple=100
#   chinfv_*    a chin_ variant with spec_nbdl_chin_fv.json (spec_nbdl_chin.json plus the muscles'
#               force-velocity constants muscle_vmax, muscle_fvmax)
#   chinfvb_*   the same with spec_nbdl_chin_fv_boost.json (plus the reflex boost: mjx_rider.control)
#   *_ptime     any variant plus tracking_peak_time=$PTIME_W (default 0.2 per ms: the error of
#               the flexion peak's time, which no other term weighs)
# TUNES="tune-paper tune-physio ..." runs those run.sh steps (TPOP x TGENS, default 32 x 30) on
# each variant's fit after it, splitting the rest of the variant's share between them (the fit
# gets FIT_SHARE %, default 35); TUNE_PAPER=1 is TUNES=tune-paper.
# The NBDL 15 g runs are not read: run.sh reads experiments/data/nbdl (8 g and 12 g only).
set -u
out=${1:?usage: gpu_fit_call.sh OUT_DIR}
here=$(cd "$(dirname "$0")" && pwd)
budget=${BUDGET:-560}
t0=$SECONDS
left() { echo $((budget - (SECONDS - t0))); }
read -r -a variants <<< "${VARIANTS:-base peak peak_lead2}"
mkdir -p "$out"
export PYTHONUNBUFFERED=1 MJX_RIDER_JAX_CACHE=${MJX_RIDER_JAX_CACHE:-/tmp/mjx_rider_jc_nbdl}
export PYTHON=${PYTHON:-python3} POP=${POP:-32} GENS=${GENS:-80}
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/gpu.txt"
n=${#variants[@]}
tunes=${TUNES:-}
[ "${TUNE_PAPER:-0}" = 1 ] && [ -z "$tunes" ] && tunes=tune-paper
for i in "${!variants[@]}"; do
  v=${variants[$i]}
  v0=$SECONDS
  share=$(( $(left) / (n - i) ))
  spec=$here/spec_nbdl.json
  case $v in
    stiff_*) spec=$here/spec_nbdl_stiff.json ;;
    chin_*) spec=$here/spec_nbdl_chin.json ;;
    chinfv_*) spec=$here/spec_nbdl_chin_fv.json ;;
    chinfvb_*) spec=$here/spec_nbdl_chin_fv_boost.json ;;
  esac
  v_obj=${v#stiff_}
  v_obj=${v_obj#chin_}
  v_obj=${v_obj#chinfv_}
  v_obj=${v_obj#chinfvb_}
  ptime=
  case $v_obj in *_ptime) v_obj=${v_obj%_ptime} ptime=,tracking_peak_time=${PTIME_W:-0.2} ;; esac
  case $v_obj in
    base) obj=tracking_rms=1,activation_ripple=30 lead=0.5 ;;
    peak) obj=tracking_rms=1,tracking_peak=0.5,activation_ripple=30 lead=0.5 ;;
    peak_lead2) obj=tracking_rms=1,tracking_peak=0.5,activation_ripple=30 lead=2 ;;
    lead2) obj=tracking_rms=1,activation_ripple=30 lead=2 ;;
    lead2_onset) obj=tracking_rms=1,activation_ripple=30,onset_tilt=1 lead=2 ;;
    lead2_onset_r100) obj=tracking_rms=1,activation_ripple=100,onset_tilt=1 lead=2 ;;
    peak_lead2_onset) obj=tracking_rms=1,tracking_peak=0.5,activation_ripple=30,onset_tilt=1 lead=2 ;;
    peak_lead2_onset_rest) obj=tracking_rms=1,tracking_peak=0.5,activation_ripple=30,onset_tilt=1,onset_activation=50 lead=2 ;;
    peak_lead2_onset_rest_r100) obj=tracking_rms=1,tracking_peak=0.5,activation_ripple=100,onset_tilt=1,onset_activation=50 lead=2 ;;
    *) echo "unknown variant $v" >&2; exit 2 ;;
  esac
  obj=$obj$ptime
  fit_share=$share
  [ -n "$tunes" ] && fit_share=$(( share * ${FIT_SHARE:-35} / 100 ))
  echo "== $v: FIT_SPEC=$spec FIT_OBJ=$obj FIT_LEAD_IN=$lead POP=$POP GENS=$GENS (limit $fit_share s)"
  FIT_SPEC=$spec FIT_OBJ=$obj FIT_LEAD_IN=$lead LIMIT_fit_cmaes=$fit_share \
    bash "$here/run.sh" "$out/$v" fit-cmaes
  tail -n 3 "$out/$v/fit-cmaes.log"
  read -r -a tl_steps <<< "$tunes"
  for j in "${!tl_steps[@]}"; do
    [ -f "$out/$v/fit_cmaes/result.json" ] || break
    ts=${tl_steps[$j]}
    vleft=$(( share - (SECONDS - v0) ))
    tl=$(( vleft / (${#tl_steps[@]} - j) ))
    lim="LIMIT_${ts//-/_}"
    echo "== $v: $ts TPOP=${TPOP:-32} TGENS=${TGENS:-30} (limit $tl s)"
    env TPOP="${TPOP:-32}" TGENS="${TGENS:-30}" "$lim=$tl" bash "$here/run.sh" "$out/$v" "$ts"
    tail -n 5 "$out/$v/$ts.log"
  done
done
find "$out" -name '*.png' -delete
rm -rf "$out"/*/jax_cache; find "$out" -name "ckpt_*" -delete
tar -czf /tmp/nbdl_fits.tar.gz -C "$out" . && mv /tmp/nbdl_fits.tar.gz "$out/"
echo "== done after $((SECONDS - t0)) s"
