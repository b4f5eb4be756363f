#!/usr/bin/env bash
# Issue 11 study, global part on a CPU: Morris (r = R trajectories) then Sobol' (N = N base
# samples, Saltelli / Jansen through SALib) of the 0.4 g braking sled over spec_sobol.json (11
# controller, plant and helmet parameters around the calibrated default_params()), outputs the
# braking-onset peak pitch, the peak extensor activation and the extensor activation ripple,
# from the braking onset (t = 0) on; failed worlds dropped with their blocks and flagged.
#   bash experiments/sensitivity/run_global_cpu.sh OUT_DIR        (R=16 N=128: ~1.5 + ~16 min on 2 cores)
# The GPU study of issue 11 (N >= 4096 on a full-length paper scenario) is the same command with
# a larger N and another scenario.
set -eu
out=${1:?usage: run_global_cpu.sh OUT_DIR}
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
export PYTHONPATH="$root${PYTHONPATH:+:$PYTHONPATH}"
py=${PYTHON:-python}
mjx() { "$py" -c 'import sys; from tuning.cli import main; sys.exit(main(sys.argv[1:]))' "$@"; }
R=${R:-16} N=${N:-128}
common=(--scenarios braking_0.4g --spec "$here/spec_sobol.json" --t-from 0 --seed 0 --no-progress
        --outputs peak_pitch_deg,peak_activation.extensor,ripple_activation.extensor)
mkdir -p "$out"
t0=$SECONDS
mjx sensitivity --method morris --samples "$R" "${common[@]}" --out "$out/morris_cpu_braking"
echo "morris R=$R: $((SECONDS - t0)) s" | tee -a "$out/times.txt"
t0=$SECONDS
mjx sensitivity --method sobol --samples "$N" --failures drop "${common[@]}" \
  --out "$out/sobol_cpu_braking"
echo "sobol N=$N: $((SECONDS - t0)) s" | tee -a "$out/times.txt"
