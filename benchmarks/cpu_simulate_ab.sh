#!/usr/bin/env bash
# A/B on the CPU, in one run on one machine: `mjx-rider simulate --scenario sled` (the whole 9 s
# sled, one world, active and passive) at two commits, each from a fresh JAX compilation cache
# (cold: compile included) and again with it (warm), alternating A and B so that a busy machine
# slows both alike.
#
#   bash benchmarks/cpu_simulate_ab.sh BASE_REV [NEW_REV (default: the working tree)] [REPEATS]
#
# Prints one line per run and a Markdown table of medians (wall s of the whole command).
set -eu
base=${1:?usage: cpu_simulate_ab.sh BASE_REV [NEW_REV] [REPEATS]}
new=${2:-WORKTREE}
reps=${3:-2}
root=$(cd "$(dirname "$0")/.." && pwd)
py=${PYTHON:-$root/.venv/bin/python}
source "$root/benchmarks/ab_worktrees.sh"  # $tmp, src[A], src[B]
run() {  # label cache_dir -> wall seconds
  local t0 t1
  t0=$(date +%s.%N)
  (cd "${src[$1]}" && JAX_PLATFORMS=cpu MJX_RIDER_JAX_CACHE="$2" PYTHONPATH="${src[$1]}" "$py" -c \
    'import sys; from tuning.cli import main; sys.exit(main(sys.argv[1:]))' simulate \
    --scenario sled --out "$tmp/out_$1" --force >/dev/null 2>&1)
  t1=$(date +%s.%N)
  echo "$t1 - $t0" | bc
}
declare -A times
for r in $(seq "$reps"); do
  for v in A B; do
    cache="$tmp/cache_${v}_$r"
    cold=$(run $v "$cache"); warm=$(run $v "$cache")
    echo "run $r $v ($([ $v = A ] && echo "$base" || echo "$new")): cold ${cold} s, warm ${warm} s"
    times[$v,cold]+="$cold "; times[$v,warm]+="$warm "
  done
done
med() { echo "$1" | tr ' ' '\n' | grep . | sort -n | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }
echo
echo "| commit | cold s (median of $reps) | warm s (median of $reps) |"
echo "|---|---|---|"
echo "| A $base ($(git -C "$root" rev-parse --short "$base")) | $(med "${times[A,cold]}") | $(med "${times[A,warm]}") |"
echo "| B $new | $(med "${times[B,cold]}") | $(med "${times[B,warm]}") |"
echo "(host $(hostname), $(nproc) cores, $(date -u +%F), commands: mjx-rider simulate --scenario sled)"
