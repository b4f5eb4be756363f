#!/usr/bin/env bash
# Issue 11 study, local part: AD elasticities of the calibrated rider (the NBDL fit,
# base_fitted.json) without and with a 1.5 kg helmet, for the braking-onset peak (0.4 g), the
# circle's steady roll and the NBDL 8 g / 12 g head flexion peaks (one run each, T1 input).
#   bash experiments/sensitivity/run_local.sh OUT_DIR        (CPU: ~10-20 min on 2 cores)
set -eu
out=${1:?usage: run_local.sh OUT_DIR}
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
export PYTHONPATH="$root${PYTHONPATH:+:$PYTHONPATH}"
py=${PYTHON:-python}
mjx() { "$py" -c 'import sys; from tuning.cli import main; sys.exit(main(sys.argv[1:]))' "$@"; }
nbdl="$root/experiments/data/nbdl"
for h in "" _helmet; do
  mjx sensitivity --method local --spec "$here/spec_local.json" --base "$here/base_fitted$h.json" \
    --scenarios braking_0.4g,circle --outputs peak_pitch_deg,steady_roll_deg,peak_activation.extensor \
    --no-progress --force --out "$out/paper$h"
  mjx sensitivity --method local --spec "$here/spec_local.json" --base "$here/base_fitted$h.json" \
    --scenarios "$nbdl/nbdl_8g_frontal_1587.csv,$nbdl/nbdl_12g_frontal_1607.csv" \
    --outputs peak_pitch_deg --no-progress --force --out "$out/nbdl$h"
done
