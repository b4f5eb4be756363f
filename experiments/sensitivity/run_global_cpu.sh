#!/usr/bin/env bash
# Issue 11 study, global part on a CPU: Morris (r = R trajectories) then Sobol' (N base samples,
# Saltelli sampling and SALib's estimators), each output from its event (t = 0) on; Sobol' drops
# failed worlds with their blocks and flags the output (none failed in the 2026-12-22 runs).
#   braking: the 0.4 g braking sled over spec_sobol.json (11 controller, plant and helmet
#            parameters around the calibrated default_params()): the braking-onset peak pitch,
#            the peak extensor activation and the extensor activation ripple;
#   nbdl:    NBDL calibration runs 8 g 1587 and 12 g 1607 over spec_nbdl_global.json (12 active
#            and passive neck parameters over their published ranges) around the rest-stable
#            lead2 fit, 2 s lead-in: the head flexion peak;
#   circle:  the 0.8 g circle (9 s) over spec_circle_global.json (10 roll-controller, roller and
#            helmet parameters around default_params()): steady and peak roll, peak left-roller
#            activation.
#   nbdl_chin: the nbdl part on the chin-contact neck (spec_nbdl_global_chin.json: + chin_gap,
#            chin_stiffness), around the adopted NBDL fit that default_params() keeps.
#   bash experiments/sensitivity/run_global_cpu.sh OUT_DIR [braking] [nbdl] [nbdl_chin] [circle]
#                                                            (default: braking nbdl)
# Sizes R (default 16), N (default 128 braking), NBDL_N, CIRCLE_N (default 64). 2-core CPU,
# 2026-12-22: braking 91 s + 673 s, nbdl 104 s + 256 s. The GPU study of issue 11 (N >= 4096
# on a full-length paper scenario) is the same command with a larger N and another scenario.
# circle 228 s + 812 s. NBDL 15 g runs: never read.
set -eu
out=${1:?usage: run_global_cpu.sh OUT_DIR [braking] [nbdl] [circle]}
shift
parts=("$@")
[ ${#parts[@]} -eq 0 ] && parts=(braking nbdl)
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
export PYTHONPATH="$root${PYTHONPATH:+:$PYTHONPATH}"
py=${PYTHON:-python}
mjx() { "$py" -c 'import sys; from tuning.cli import main; sys.exit(main(sys.argv[1:]))' "$@"; }
R=${R:-16} N=${N:-128} NBDL_N=${NBDL_N:-64} CIRCLE_N=${CIRCLE_N:-64}
nbdl="$root/experiments/data/nbdl"
lead2="$root/experiments/results/nbdl_fit/cpu_cmaes_12x25_physio_lead2/result.json"
mkdir -p "$out"

study() {  # name method samples extra-args...
  local name=$1 method=$2 n=$3
  shift 3
  local t0=$SECONDS
  mjx sensitivity --method "$method" --samples "$n" --t-from 0 --seed 0 --no-progress "$@" \
    --out "$out/$name"
  echo "$name ($method, $n): $((SECONDS - t0)) s" | tee -a "$out/times_global_cpu.txt"
}

for p in "${parts[@]}"; do
  case $p in
    braking)
      b=(--scenarios braking_0.4g --spec "$here/spec_sobol.json"
         --outputs peak_pitch_deg,peak_activation.extensor,ripple_activation.extensor)
      study morris_cpu_braking morris "$R" "${b[@]}"
      study sobol_cpu_braking sobol "$N" --failures drop "${b[@]}" ;;
    nbdl)
      n=(--scenarios "$nbdl/nbdl_8g_frontal_1587.csv,$nbdl/nbdl_12g_frontal_1607.csv"
         --spec "$here/spec_nbdl_global.json" --base "$lead2" --lead-in 2
         --outputs peak_pitch_deg,peak_activation.extensor)
      study morris_cpu_nbdl morris "$R" "${n[@]}"
      study sobol_cpu_nbdl sobol "$NBDL_N" --failures drop "${n[@]}" ;;
    nbdl_chin)  # the same NBDL study on the chin-contact neck: around the adopted fit, + 2 contact parameters
      chin="$root/experiments/results/nbdl_fit/cpu_cmaes_12x25_chin_peak_lead2_onset/result.json"
      n=(--scenarios "$nbdl/nbdl_8g_frontal_1587.csv,$nbdl/nbdl_12g_frontal_1607.csv"
         --spec "$here/spec_nbdl_global_chin.json" --base "$chin" --lead-in 2
         --outputs peak_pitch_deg,peak_activation.extensor)
      study morris_cpu_nbdl_chin morris "$R" "${n[@]}"
      study sobol_cpu_nbdl_chin sobol "$NBDL_N" --failures drop "${n[@]}" ;;
    circle)
      c=(--scenarios circle --spec "$here/spec_circle_global.json"
         --outputs steady_roll_deg,peak_roll_deg,peak_activation.roll_left)
      study morris_cpu_circle morris "$R" "${c[@]}"
      study sobol_cpu_circle sobol "$CIRCLE_N" --failures drop "${c[@]}" ;;
    *) echo "unknown part $p (braking, nbdl, nbdl_chin, circle)" >&2; exit 2 ;;
  esac
done
