"""How much of the step loop's body depends on the parameters alone: the equations of one
``rollout._step`` whose inputs are all loop-invariant (the parameters, the model with the
parameters' helmet, the template data), counted recursively through nested jaxprs, by the line
of the source that made them. Such work is the same at every step; computed once before the
loop it would leave the body (what XLA compiles, and under ``jax.jvp`` / ``jax.vjp`` what it
differentiates at every step) that much smaller. XLA's loop-invariant code motion may hoist some
of it from the compiled loop, but only after compiling it.

    python benchmarks/loop_invariant_probe.py [--top 25] [--step-variant inloop]

The step is today's: what ``rollout._hoisted`` works out before the loop is the prelude's, not
the body's; ``--step-variant inloop`` (bench_throughput's) counts the step that works it out
itself (the state before 2026-12-25c).

It traces on the CPU (no device needed) and prints the body's equation count, the invariant
share and the lines that make most of it. The count is of jaxpr equations, not of run time.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

import jax
from jax._src import source_info_util
from jax.extend import core as jcore

from mjx_rider import helmet, plant, rollout
from mjx_rider import model as M
from mjx_rider import params as rp
from mjx_rider import scenarios as sc


def size(eqn) -> int:
    """The equations under ``eqn``, nested jaxprs included (1 for a leaf)."""
    n = 0
    for v in eqn.params.values():
        for x in v if isinstance(v, (list, tuple)) else [v]:
            j = getattr(x, "jaxpr", x)
            if hasattr(j, "eqns"):
                n += sum(size(e) for e in j.eqns)
    return max(n, 1)


def where(eqn) -> str:
    fr = source_info_util.user_frame(eqn.source_info.traceback)
    if fr is None:
        return "?"
    name = fr.file_name.split("site-packages/")[-1].split("mjx-rider/")[-1]
    return f"{name.split('/work/main/')[-1]}:{fr.start_line} ({fr.function_name})"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--top", type=int, default=25, help="source lines to list")
    ap.add_argument("--step-variant", default="", help="a bench_throughput --variants state")
    a = ap.parse_args(argv)
    if a.step_variant:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from bench_throughput import variant

        with variant(a.step_variant):
            return _run(a)
    return _run(a)


def _run(a) -> int:
    model = M.load()
    prog = rollout.make_rollout(model, rollout.Settings(record_every=10)).args[0]
    mx = rollout.put_model(model)  # closed over, as the batch layer does: its constants fold
    p = rp.default_params()
    drive = sc.sled(model.dt, lead_in=0.2).truncated(0.5).drive()
    ref = plant.Reference(drive.veh_pos[0], drive.veh_vel[0], drive.veh_acc[0],
                          drive.t1_pos[0], drive.t1_vel[0], drive.t1_drive)

    def prelude(p):  # what _traced_rollout does before the loop
        mxh = helmet.apply(mx, prog.st.head, p.helmet_mass, p.helmet_com)
        d0, carry = rollout._initial(prog, mxh, p, drive)
        return mxh, d0, carry, rollout._hoisted(prog, mxh, p)

    def step(p, carry, ref, veh_step, boost):
        mxh, d0, _, inv = prelude(p)
        return rollout._step(prog, mxh, d0, p, carry, ref, veh_step, boost, inv)

    carry = prelude(p)[2]
    jaxpr = jax.make_jaxpr(step)(p, carry, ref, drive.veh_step[0], 0.0).jaxpr
    n_p = len(jax.tree_util.tree_leaves(p))
    invariant = set(jaxpr.invars[:n_p]) | set(jaxpr.constvars)
    total = inv = 0
    by_line = Counter()
    for e in jaxpr.eqns:
        s = size(e)
        total += s
        if all(isinstance(x, jcore.Literal) or x in invariant for x in e.invars):
            invariant.update(e.outvars)
            inv += s
            by_line[where(e)] += s
    pre = 0
    for e in jax.make_jaxpr(prelude)(p).jaxpr.eqns:  # the prelude's own lines, not the body's
        pre += size(e)
        by_line[where(e)] -= size(e)
    body, body_inv = total - pre, inv - pre
    print(f"step body: {body} equations; loop-invariant (parameters and model only): "
          f"{body_inv} ({100 * body_inv / body:.1f} %); the prelude before the loop, "
          f"not counted: {pre}")
    print("| equations | source line |")
    print("|---|---|")
    for line, n in [kv for kv in by_line.most_common() if kv[1] > 0][: a.top]:
        print(f"| {n} | `{line}` |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
