"""Which kernels one world's rollout spends its device time in (jax profiler, per HLO op).

    python benchmarks/gpu_kernel_profile.py [--steps 2] [--out DIR] [--top 30]

For a rollout of ``--steps`` steps of the 1.7 g sled (one world, model closed over, as
``mjx_rider.batch`` does): compile, a first and a second run (each printed with the seconds since
process start as soon as it ends: a hang shows where), then one run under ``jax.profiler.trace``.
The trace is read back with ``jax.profiler.ProfileData`` and its events are summed per HLO
instruction on the device planes (``/device:GPU:N``: one event per kernel launch) or, on a CPU,
on the host's XLA threads. Printed: the device time of the traced run against its wall time, the
device time per step of each stage (the named scopes in the kernels' op names:
``mjx_rider.kinematics``' and ``rollout._step``'s: ``tendon``, ``euler`` ...) and the
``--top`` kernels by total time with their launch count, share and stage. Written to ``DIR``:
``kernels.csv`` (every kernel, its stage and op name), ``stages.csv``, ``hlo.txt.gz`` (the
optimized program) and the raw trace.

A step is ~100 launches of a few microseconds each on a GPU; a kernel whose share dwarfs the rest
is the pathology the 2026-12-15 H100 runs met (benchmarks/results/gpu_2026-12-15.md).
"""

from __future__ import annotations

import argparse
import collections
import csv
import glob
import gzip
import re
import sys
import time
from pathlib import Path

from one_world_probe import load_world, say  # same folder: run as a script


def kernel_table(xplane: str) -> tuple[list[tuple[str, int, float]], float, str]:
    """(name, count, total_s) per kernel, summed over the device planes (else the host's XLA
    threads), largest first; the total; and which planes were read."""
    import jax

    pd = jax.profiler.ProfileData.from_file(xplane)
    planes = [pl for pl in pd.planes if pl.name.startswith("/device:")]
    where = "device"
    if not planes:  # CPU: XLA's ops run on the host's XLA thread pools
        planes, where = [pl for pl in pd.planes if pl.name == "/host:CPU"], "host XLA threads"
    count, total = collections.Counter(), collections.Counter()
    for pl in planes:
        for line in pl.lines:
            if where == "host XLA threads" and "XLA" not in line.name:
                continue
            if where == "device" and "stream" not in line.name.lower():
                continue  # the device's stream lines hold the kernels
            for ev in line.events:
                if ev.name.startswith(("ThreadpoolListener", "ThunkExecutor")):  # wrappers
                    continue
                op = dict(ev.stats).get("hlo_op") if hasattr(ev, "stats") else None
                key = str(op) if op else ev.name  # the HLO instruction the kernel runs
                count[key] += 1
                total[key] += ev.duration_ns * 1e-9
    rows = sorted(((k, count[k], total[k]) for k in total), key=lambda r: -r[2])
    return rows, sum(total.values()), f"{where}: " + ", ".join(pl.name for pl in planes)


# the stages of a step, by the named scopes in its op names (mjx's own and mjx_rider's)
STAGES = ("kinematics", "com_pos", "tendon", "crb", "transmission", "fwd_velocity",
          "fwd_actuation", "fwd_acceleration", "euler", "plant", "status", "record")
_OP = re.compile(r'^\s*(?:ROOT )?%([\w.\-]+) = .*?metadata=\{op_name="([^"]*)"')


def op_names(hlo_text: str) -> dict[str, str]:
    """HLO instruction name -> its op name (the JAX name stack) in an optimized module."""
    return {m.group(1): m.group(2) for m in map(_OP.match, hlo_text.splitlines()) if m}


def stage_of(op_name: str | None) -> str:
    """The innermost known stage in an op name's scope path, else 'other'."""
    parts = (op_name or "").split("/")
    for part in reversed(parts):
        for st in STAGES:
            if part == st or part.startswith(st + "("):
                return st
    return "loop/other" if "while" in parts else "outside the step loop"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2)
    ap.add_argument("--out", default="out/kernel_profile")
    ap.add_argument("--top", type=int, default=30)
    ap.add_argument("--record-every", type=int, default=1)
    ap.add_argument("--batch", type=int, default=0,
                    help="N > 0: a vmap over N copies of the parameters (one world when 0)")
    a = ap.parse_args(argv)
    from mjx_rider import rollout
    from mjx_rider import scenarios as sc

    jax, m, mx, p = load_world()
    n = a.steps
    full = sc.sled(m.dt, lead_in=0.0).truncated(max(n * m.dt, sc.MIN_EVENT_S)).drive()
    d = full._replace(**{k: getattr(full, k)[:n] for k in full._fields if k != "t1_drive"})
    roll = rollout.make_rollout(m, rollout.Settings(record_every=a.record_every))
    if a.batch > 0:
        from mjx_rider.batch import broadcast_params

        p = broadcast_params(p, a.batch)
        g = jax.jit(jax.vmap(lambda p, d: roll(mx, p, d), in_axes=(0, None)))
    else:
        g = jax.jit(lambda p, d: roll(mx, p, d))
    comp = g.lower(p, d).compile()
    say(f"{n} steps{f', vmap over {a.batch} worlds' if a.batch else ''}: compiled")
    for k in range(2):
        t = time.perf_counter()
        jax.block_until_ready(comp(p, d))
        say(f"{n} steps: run {k} {time.perf_counter() - t:.4f} s")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    t = time.perf_counter()
    with jax.profiler.trace(str(out / "trace")):
        jax.block_until_ready(comp(p, d))
    wall = time.perf_counter() - t
    say(f"{n} steps: traced run {wall:.4f} s (tracing included)")
    xplane = sorted(glob.glob(str(out / "trace" / "**" / "*.xplane.pb"), recursive=True))[-1]
    rows, busy, where = kernel_table(xplane)
    text = comp.as_text()
    ops = op_names(text)
    with gzip.open(out / "hlo.txt.gz", "wt") as f:  # the program the kernels came from
        f.write(text)
    by_stage = collections.Counter()
    for name, _, sec in rows:
        by_stage[stage_of(ops.get(name))] += sec
    say(f"read {where}; {len(rows)} kernels, {sum(r[1] for r in rows)} launches, "
        f"{busy:.4f} s summed ({1e6 * busy / n:.1f} us/step)")
    with open(out / "kernels.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["kernel", "launches", "total_s", "share", "stage", "op_name"])
        for name, c, s in rows:
            w.writerow([name, c, f"{s:.6g}", f"{s / busy:.4f}" if busy else "",
                        stage_of(ops.get(name)), ops.get(name, "")])
    print(f"{'stage':24s} {'us/step':>10s} {'share':>6s}")
    with open(out / "stages.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["stage", "us_per_step", "share"])
        for st, sec in by_stage.most_common():
            w.writerow([st, f"{1e6 * sec / n:.2f}", f"{sec / busy:.4f}" if busy else ""])
            print(f"{st:24s} {1e6 * sec / n:10.1f} {sec / busy if busy else 0:6.1%}")
    print(f"{'kernel':60s} {'launches':>8s} {'total ms':>10s} {'share':>6s}")
    for name, c, s in rows[: a.top]:
        print(f"{name[:60]:60s} {c:8d} {1e3 * s:10.3f} {s / busy if busy else 0:6.1%} "
              f"{stage_of(ops.get(name))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
