#!/usr/bin/env bash
# Issue 11 study, local part: AD elasticities (d log y / d log p, jacfwd) of the calibrated
# rider without and with a 1.5 kg helmet (SCIENCE.md: helmets 1.3-1.7 kg):
#   paper scenarios, default_params() (the paper's controller tuned on the fitted neck):
#     the 0.4 g braking-onset peak pitch, the circle's steady roll, peak extensor activation;
#   NBDL 8 g / 12 g (one calibration run each, T1 input), the fitted physiological neck
#     (FIT_RESULT, default experiments/results/nbdl_fit/cpu_cmaes_12x25_physio/result.json):
#     the head flexion peak.
# The paper scenarios run their first PAPER_DURATION s (default 3.5: the 1 s lead-in, then the
# whole 0.4 g braking sled and the circle's first 2.5 s, whose last 0.5 s is its steady roll):
# forward mode with 18 tangents over the whole 9 s circle did not finish in 35 min on 2 cores
# shared with a fit, and over these 3.5 s not in 31 min shared with that first run, which had
# not stopped on SIGTERM (2026-12-15): on a CPU, run the parts one by one, machine to itself.
#   bash experiments/sensitivity/run_local.sh OUT_DIR [FIT_RESULT.json]
set -eu
out=${1:?usage: run_local.sh OUT_DIR [FIT_RESULT.json]}
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
fit=${2:-$root/experiments/results/nbdl_fit/cpu_cmaes_12x25_physio/result.json}
export PYTHONPATH="$root${PYTHONPATH:+:$PYTHONPATH}"
py=${PYTHON:-python}
mjx() { "$py" -c 'import sys; from tuning.cli import main; sys.exit(main(sys.argv[1:]))' "$@"; }
nbdl="$root/experiments/data/nbdl"
PAPER_DURATION=${PAPER_DURATION:-3.5}
mkdir -p "$out"
# the four bases: default / fitted, each without and with the helmet
"$py" - "$fit" "$out" <<'PY'
import sys
import numpy as np
from mjx_rider import params as rp
fit, out = sys.argv[1], sys.argv[2]
for name, p in (("default", rp.default_params()), ("fitted", rp.load(fit))):
    rp.save(f"{out}/base_{name}.json", p)
    rp.save(f"{out}/base_{name}_helmet.json", p._replace(helmet_mass=np.asarray(1.5)))
PY
# the NBDL runs first (short), then the paper scenarios; each part's wall time in times.txt
for h in "" _helmet; do
  t0=$SECONDS
  mjx sensitivity --method local --spec "$here/spec_local.json" --base "$out/base_fitted$h.json" \
    --scenarios "$nbdl/nbdl_8g_frontal_1587.csv,$nbdl/nbdl_12g_frontal_1607.csv" \
    --outputs peak_pitch_deg --no-progress --force --out "$out/nbdl$h"
  echo "nbdl$h $((SECONDS - t0)) s" >> "$out/times.txt"
done
for h in "" _helmet; do
  t0=$SECONDS
  mjx sensitivity --method local --spec "$here/spec_local.json" --base "$out/base_default$h.json" \
    --scenarios braking_0.4g,circle --duration "$PAPER_DURATION" \
    --outputs peak_pitch_deg,steady_roll_deg,peak_activation.extensor \
    --no-progress --force --out "$out/paper$h"
  echo "paper$h $((SECONDS - t0)) s" >> "$out/times.txt"
done
