#!/usr/bin/env bash
# One device call (<= ~560 s) on the reverse pass's compile (issue 12's 1024-gradient mark):
#   a_cold     bench_throughput's forward 65,536 and gradient 1024 rows, empty compilation cache
#   b_cached   the gradient row again in a new process with a_cold's caches (JAX's compilation
#              cache and mjx_rider.aot's exported reverse pass): what a user's second run pays
#   c_autotune the a_cold rows with XLA_FLAGS=--xla_gpu_autotune_level=0 and another empty cache:
#              how much of the cold compile is XLA's GPU autotuning, and what the step loses
#   d_cholgrad the gradient 1024 row with --step-variant cholgrad (the Cholesky solve's
#              derivative by autodiff, before its closed form) and another empty cache: the
#              before row of that change, in its own process (run it after a_cold)
#   g_quatframes the a_cold rows with --step-variant quatframes (c6e4bdd's step: the frames
#              through mjx's quaternion helpers, mjx's com_pos / com_vel / local_to_global, the
#              solve's derivative by autodiff) and another
#              empty cache: the before rows of both changes of 2026-12-24b, in their own process
#   e_paper    the paper row (10,000 sets x 4 scenarios x 8 s, compile included), empty cache
#   h_explicit the forward 65,536 row with the step before the implicit muscle term
#              (--variants explicit) beside today's, in one process: that change's before row
#   j_fulljac  forward 65,536 and gradient 1024 rows of today's step (the compact tendon
#              Jacobian, change 8 of mjx_rider.kinematics) and the forward row of the step before
#              it (--variants fulljac: the whole ten_J formed) in one process, empty cache
#   k_fulljac  the gradient 1024 row with --step-variant fulljac, empty cache: that change's
#              gradient before row, in its own process (its cold compile beside j_fulljac's)
#   m_candidates the forward 65,536 row of today's step and of each state in CANDIDATES (a
#              comma list of bench_throughput --variants; default fulljac, gathersum and the
#              candidate qaccbarrier) in one process, empty cache
#   n_sweep    forward against batch (SWEEP, default 1,4096,16384,32768,98304,131072) and
#              gradients at 64 and 1024 sets, one process, empty cache, plots (kept)
#   p_forward  forward against batch only (FWD_SWEEP, default 65536,131072,262144), one process,
#              empty cache: the forward mark's best batch on the card at hand
#   l_profile  the step's kernels by stage at 65,536 worlds (gpu_kernel_profile.py)
#   o_base     the gradient 1024 row alone, empty cache, XLA's default flags: the baseline of o_flags
#   o_flags    the same row (another empty cache each) under each setting in OFLAGS (default: XLA's
#              LLVM module parallelism with 16 compile threads; autotuning off; sets split by ';'),
#              each set first tried on a one-op program: a flag this jaxlib refuses skips its row
#              (OUT/o_flags_<k>.err) instead of aborting the step. Run it after o_base
#   q_fwdmode  the gradient rows (QGRAD, default 1024) by forward mode (--grad-mode forward:
#              jax.jacfwd, one tangent per parameter, no reverse pass), empty cache
#   r_fwdcached the same in a new process with q_fwdmode's caches
#   s_split    the XLA compile alone: q_fwdmode's and o_base's rows again, each in a new process
#              whose cache keeps only the exported (traced and lowered) program, XLA's entries
#              deleted (run it after q_fwdmode and o_base)
#   t_untied   q_fwdmode's row with --step-variant untied (the carry before rollout._tied,
#              2026-12-25), its own empty cache: that change's before row
#   v_inloop   q_fwdmode's row with --step-variant inloop (what the parameters fix for every step
#              worked out in the step, before rollout._hoisted, 2026-12-25c), its own empty cache
#   w_before   q_fwdmode's row run from the tree BEFORE (default .before/ed5717b: `git archive
#              ed5717b mjx_rider models tuning benchmarks`, carried), its own empty cache
#   u_split    grad_trace_split.py --autodiff forward, today's step, untied and inloop, each its
#              own process, no cache: trace, lower and compile apart (OUT/u_split.txt)
#   f_flags    XLA's GPU flags as this jaxlib lists them (XLA_FLAGS=--help) into OUT/xla_flags.txt
#   i_one      issue 12's one-trial case (experiments/identifiability.py --case one, tau_d 5 ms):
#              I_METHODS (default CMA-ES 24 x 50 and LM on jax.jacfwd, 8 starts, LM_STEPS
#              iterations, default 60; I_ARGS more arguments, e.g. "--starts 8 --steps 40" for
#              gradient_forward) in one process, empty cache; needs the evosax wheels
#              (benchmarks/README.md)
#   i_warm     i_one again with i_one's caches (run it after i_one): the second fit of a study
# Each step runs bench_throughput.py (native MuJoCo baseline rows included) into OUT/<step>/;
# the results come back as OUT/grad_compile.tar.gz (no PNGs).
#
#   [BUDGET=560] [STEPS="a_cold b_cached c_autotune"] bash benchmarks/gpu_grad_compile_call.sh OUT
set -u
out=${1:?usage: gpu_grad_compile_call.sh OUT_DIR}
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/.." && pwd)
export PYTHONUNBUFFERED=1
PYTHON=${PYTHON:-python3}
budget=${BUDGET:-560}
t0=$SECONDS
left() { echo $((budget - (SECONDS - t0))); }
read -r -a steps <<< "${STEPS:-a_cold b_cached c_autotune}"
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/gpu.txt"
enough() {  # name: false (and says so) when less than 30 s of the budget is left for it
  local lim=$(( $(left) - 10 ))
  [ "$lim" -ge 30 ] && return 0
  echo "== $1: skipped, $lim s of the budget left"; return 1
}
bench() {  # name cache_dir batches [env...] [-- bench_throughput arguments]
  local name=$1 cache=$2 batches=$3
  shift 3
  local envs=() args=(--grad-batches 1024 --paper 0)
  while [ $# -gt 0 ] && [ "$1" != "--" ]; do envs+=("$1"); shift; done
  [ $# -gt 0 ] && { shift; args=("$@"); }
  local lim=$(( $(left) - 10 ))
  enough "$name" || return 0
  echo "== $name: forward [$batches] ${args[*]}, cache $cache, env [${envs[*]}] (limit $lim s)"
  local s0=$SECONDS
  env "${envs[@]}" MJX_RIDER_JAX_CACHE="$cache" PYTHONPATH="$root:${PYTHONPATH:-}" \
    timeout -k 5 "$lim" "$PYTHON" "$here/bench_throughput.py" --batches "$batches" \
    --variants "" "${args[@]}" --out "$out/$name" 2>&1 | grep -v warp
  echo "== $name: process wall $((SECONDS - s0)) s"
}
for s in "${steps[@]}"; do
  enough "$s" || continue  # every step's timeout gets a positive limit (l_profile, i_one too)
  case $s in
    a_cold) rm -rf /tmp/jc_grad_a; bench a_cold /tmp/jc_grad_a 65536 ;;
    b_cached) bench b_cached /tmp/jc_grad_a "" ;;
    c_autotune) rm -rf /tmp/jc_grad_c
      bench c_autotune /tmp/jc_grad_c 65536 XLA_FLAGS="${XLA_FLAGS:-} --xla_gpu_autotune_level=0" ;;
    d_cholgrad) rm -rf /tmp/jc_grad_d
      bench d_cholgrad /tmp/jc_grad_d "" -- --grad-batches 1024 --paper 0 --step-variant cholgrad ;;
    g_quatframes) rm -rf /tmp/jc_grad_g
      bench g_quatframes /tmp/jc_grad_g 65536 -- --grad-batches 1024 --paper 0 \
        --step-variant quatframes ;;
    h_explicit) rm -rf /tmp/jc_grad_h
      bench h_explicit /tmp/jc_grad_h 65536 -- --grad-batches "" --paper 0 --before 65536 \
        --variants explicit ;;
    e_paper) rm -rf /tmp/jc_grad_e
      bench e_paper /tmp/jc_grad_e "" -- --grad-batches "" --paper 10000 --paper-seconds 8 ;;
    i_one|i_warm) [ "$s" = i_one ] && rm -rf /tmp/jc_grad_i
      echo "== $s: identifiability --case one, cache /tmp/jc_grad_i (limit $(( $(left) - 10 )) s)"
      MJX_RIDER_JAX_CACHE=/tmp/jc_grad_i PYTHONPATH="$root:${PYTHONPATH:-}" \
        timeout -k 5 "$(( $(left) - 10 ))" "$PYTHON" "$root/experiments/identifiability.py" \
        --case one --methods "${I_METHODS:-cmaes,lm_forward}" --lm-starts 8 --lm-steps "${LM_STEPS:-60}" \
        --tau-d 0.005 ${I_ARGS:-} --out "$out/$s" 2>&1 | grep -v warp | tail -40
      find "$out/$s" -name 'ckpt_*' -delete ;;
    j_fulljac) rm -rf /tmp/jc_grad_j
      bench j_fulljac /tmp/jc_grad_j 65536 -- --grad-batches 1024 --paper 0 --before 65536 \
        --variants fulljac ;;
    k_fulljac) rm -rf /tmp/jc_grad_k
      bench k_fulljac /tmp/jc_grad_k "" -- --grad-batches 1024 --paper 0 --step-variant fulljac ;;
    m_candidates) rm -rf /tmp/jc_grad_m
      bench m_candidates /tmp/jc_grad_m 65536 -- --grad-batches "" --paper 0 --before 65536 \
        --variants "${CANDIDATES:-fulljac,gathersum,qaccbarrier}" ;;
    n_sweep) rm -rf /tmp/jc_grad_n
      bench n_sweep /tmp/jc_grad_n "${SWEEP:-1,4096,16384,32768,98304,131072}" -- \
        --grad-batches 64,1024 --paper 0 ;;
    p_forward) rm -rf /tmp/jc_grad_p
      bench p_forward /tmp/jc_grad_p "${FWD_SWEEP:-65536,131072,262144}" -- --grad-batches "" \
        --paper 0 ;;
    l_profile) rm -rf /tmp/jc_grad_l
      echo "== l_profile: kernels at 65,536 worlds (limit $(( $(left) - 10 )) s)"
      XLA_FLAGS="${XLA_FLAGS:-} --xla_gpu_enable_command_buffer=" MJX_RIDER_JAX_CACHE=/tmp/jc_grad_l \
        PYTHONPATH="$root:${PYTHONPATH:-}" timeout -k 5 "$(( $(left) - 10 ))" "$PYTHON" \
        "$here/gpu_kernel_profile.py" --batch 65536 --steps 4 --out "$out/l_profile" 2>&1 \
        | grep -v warp | tail -40 ;;
    o_base) rm -rf /tmp/jc_grad_o0; bench o_base /tmp/jc_grad_o0 "" ;;
    o_flags)
      IFS=';' read -r -a osets <<< "${OFLAGS:---xla_gpu_enable_llvm_module_compilation_parallelism=true --xla_gpu_force_compilation_parallelism=16;--xla_gpu_autotune_level=0}"
      for k in "${!osets[@]}"; do
        if ! XLA_FLAGS="${osets[$k]}" "$PYTHON" -c "import jax; jax.numpy.zeros(1).block_until_ready()" \
            > /dev/null 2> "$out/o_flags_$k.err"; then
          echo "== o_flags_$k: this XLA refuses [${osets[$k]}]: skipped"; head -c 300 "$out/o_flags_$k.err"
          continue
        fi
        rm -rf "/tmp/jc_grad_o$((k + 1))"
        bench "o_flags_$k" "/tmp/jc_grad_o$((k + 1))" "" XLA_FLAGS="${XLA_FLAGS:-} ${osets[$k]}"
      done ;;
    q_fwdmode) rm -rf /tmp/jc_grad_q
      bench q_fwdmode /tmp/jc_grad_q "" -- --grad-batches "${QGRAD:-1024}" --paper 0 \
        --grad-mode forward ;;
    t_untied) rm -rf /tmp/jc_grad_t
      bench t_untied /tmp/jc_grad_t "" -- --grad-batches "${QGRAD:-1024}" --paper 0 \
        --grad-mode forward --step-variant untied ;;
    v_inloop) rm -rf /tmp/jc_grad_v
      bench v_inloop /tmp/jc_grad_v "" -- --grad-batches "${QGRAD:-1024}" --paper 0 \
        --grad-mode forward --step-variant inloop ;;
    w_before) rm -rf /tmp/jc_grad_w; b=${BEFORE:-$root/.before/ed5717b}
      [ -f "$b/benchmarks/bench_throughput.py" ] || { echo "== w_before: no $b, skipped"; continue; }
      (cd "$b" && export PYTHONPATH="$b:${PYTHONPATH:-}" && here=$b/benchmarks root=$b
       "$PYTHON" -c "import mjx_rider.rollout as r; print('== w_before imports', r.__file__)"
       bench w_before /tmp/jc_grad_w "" -- --grad-batches "${QGRAD:-1024}" --paper 0 \
         --grad-mode forward) ;;
    u_split) for v in today untied inloop; do
        sv=(); [ "$v" = today ] || sv=(--step-variant "$v")
        echo "== u_split ($v): trace, lower, compile apart, no cache (limit $(( $(left) - 10 )) s)"
        PYTHONPATH="$root:${PYTHONPATH:-}" timeout -k 5 "$(( $(left) - 10 ))" "$PYTHON" \
          "$here/grad_trace_split.py" --autodiff forward "${sv[@]}" 2>&1 | grep -v warp \
          | tee -a "$out/u_split.txt"
      done ;;
    r_fwdcached) bench r_fwdcached /tmp/jc_grad_q "" -- --grad-batches "${QGRAD:-1024}" \
      --paper 0 --grad-mode forward ;;
    s_split)
      for c in q:/tmp/jc_grad_q o:/tmp/jc_grad_o0; do
        d=${c#*:}; [ -d "$d/exported" ] || { echo "== s_split: no $d/exported, skipped"; continue; }
        find "$d" -maxdepth 1 -type f -delete  # XLA's entries; exported/ stays
        if [ "${c%%:*}" = q ]; then
          bench s_split_fwd "$d" "" -- --grad-batches "${QGRAD:-1024}" --paper 0 --grad-mode forward
        else
          bench s_split_rev "$d" ""
        fi
      done ;;
    f_flags) XLA_FLAGS=--help "$PYTHON" -c "import jax; jax.numpy.zeros(1).block_until_ready()" \
      > "$out/xla_flags.txt" 2>&1; grep -c -- "--xla_gpu" "$out/xla_flags.txt" ;;
    *) echo "unknown step $s" >&2; exit 2 ;;
  esac
done
find "$out" -name '*.png' ! -path '*/n_sweep/*' -delete
tar -czf /tmp/grad_compile.tar.gz -C "$out" . && mv /tmp/grad_compile.tar.gz "$out/"
echo "== done after $((SECONDS - t0)) s"
