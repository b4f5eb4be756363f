#!/usr/bin/env bash
# Issue 11's GPU study: Sobol' indices (Saltelli sampling, SALib's estimators) of the full-length
# 0.4 g braking sled (a paper scenario) over spec_sobol.json's 11 controller, plant and helmet
# parameters, N = 4096 base samples (N (D + 2) = 53,248 rollouts), every rollout through the
# batch layer (vmap chunks sharded over the local GPUs), wall time compile included; then, on the
# same host in the same call, native MuJoCo's single-core rate on the same MJCF and scenario
# (benchmarks/native_rate.py, physics only) and the time the same study would take at that rate.
#   bash experiments/sensitivity/run_global_gpu.sh OUT_DIR        (N, CHUNK: sizes)
# Writes OUT_DIR/sobol_gpu_braking/ (the study) and OUT_DIR/times_global_gpu.md (the table).
set -eu
out=${1:?usage: run_global_gpu.sh OUT_DIR}
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
export PYTHONPATH="$root${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1
py=${PYTHON:-python}
N=${N:-4096}
mkdir -p "$out"
card=$(nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null | head -1)
card=${card:-cpu}
t0=$(date +%s.%N)
"$py" -c 'import sys; from tuning.cli import main; sys.exit(main(sys.argv[1:]))' sensitivity \
  --method sobol --samples "$N" --t-from 0 --seed 0 --no-progress --failures drop \
  ${CHUNK:+--chunk "$CHUNK"} --scenarios braking_0.4g --spec "$here/spec_sobol.json" \
  --outputs peak_pitch_deg,peak_activation.extensor,ripple_activation.extensor \
  --out "$out/sobol_gpu_braking" --force
t1=$(date +%s.%N)
"$py" - "$out" "$t0 $t1" "$N" "$card" "$root" <<'PY'
import datetime, json, sys
from pathlib import Path
root = Path(sys.argv[5])
sys.path.insert(0, str(root / "benchmarks"))
from native_rate import native
from mjx_rider import model as M, scenarios as sc
out, n, card = Path(sys.argv[1]), int(sys.argv[3]), sys.argv[4]
t0, t1 = map(float, sys.argv[2].split())
wall = t1 - t0
d = len(json.load(open(root / "experiments/sensitivity/spec_sobol.json"))["free"])
model = M.load()
scen = sc.get("braking_0.4g", model.dt)
rollouts = n * (d + 2)
row = native(model.mj, scen.steps, 16, 1)
native_s = rollouts * scen.steps / row["rate"]
lines = [
    f"\n### {datetime.date.today()} `bash experiments/sensitivity/run_global_gpu.sh` (N={n})\n",
    "| study | card | parameters | N | rollouts | steps each | wall s (compile included) "
    "| native 1 core world-steps/s | native 1 core s (same study) | ratio |",
    "|---|---|---|---|---|---|---|---|---|---|",
    f"| Sobol' braking 0.4 g | {card} | {d} | {n} | {rollouts} | {scen.steps} | {wall:.1f} "
    f"| {row['rate']:.0f} ({row['card']}, physics only) | {native_s:.0f} | {native_s / wall:.1f}x |",
]
with open(out / "times_global_gpu.md", "a") as f:
    f.write("\n".join(lines) + "\n")
print("\n".join(lines))
PY
