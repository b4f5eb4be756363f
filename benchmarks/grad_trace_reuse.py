"""Where the forward-mode gradient program's trace time goes, and whether building it from the
cache key's jaxpr would save any (issue 12: the cold 1024-set gradient's < 30 s mark).

``mjx_rider.aot.cached`` keys the saved program by the jaxpr of the batched forward rollout, so
a cold call traces the rider's Python step twice: once for that key, once for the gradient
program. This script times, in one process, on bench_throughput's gradient row
(``tracking_problem``: the sled after a 0.2 s lead-in, the 9 PID gains free):

* ``make_jaxpr`` of the forward program (the key), and of one world's loss (``core``);
* the gradient program's trace as the evaluator builds it (``grad_program``'s ``flat``);
* the same program built from one world's closed jaxpr (``jaxpr_as_fun``: MJX's Python is not
  run again), checked equal to the first on the device, output for output;
* the transformations one at a time on that jaxpr, each row paying only what the rows before it
  had not (JAX caches transformed jaxprs): one ``jvp``, then ``jacfwd`` (``vmap`` of ``jvp``
  over the 9 tangents), then ``jacfwd`` under the sets' ``vmap``, then the whole program.

    python benchmarks/grad_trace_reuse.py [--sets 8] [--horizon 0.2] [--autodiff forward]

The trace does not depend on the number of sets or steps (the step is a scan body); the run
checks the two programs' outputs at the given sets and horizon. Prints a table of seconds.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import jax.extend
import numpy as np

from mjx_rider import model as M
from mjx_rider import scenarios as sc
from tuning.evaluate import DEFAULT_PENALTY, _core, batched_grad, grad_program

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_throughput import tracking_problem  # the gradient row's problem, shared


def _timed(rows, label, fn):
    t = time.perf_counter()
    out = fn()
    rows.append((label, time.perf_counter() - t))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", type=int, default=8)
    ap.add_argument("--horizon", type=float, default=0.2, help="s after a 0.2 s lead-in")
    ap.add_argument("--autodiff", choices=("forward", "reverse"), default="forward")
    a = ap.parse_args(argv)
    model = M.load()
    scen = sc.sled(model.dt, lead_in=0.2).truncated(0.2 + a.horizon)
    ev, spec, zs = tracking_problem(model, scen, a.sets, jax.local_devices()[:1],
                                    checkpoint=a.autodiff == "reverse", seed=0)
    flat, forward, leaves = grad_program(spec, ev.batch, ev.objective, ev.references,
                                         ev.weights, DEFAULT_PENALTY, a.autodiff)
    args = (zs, *leaves)
    rows: list[tuple[str, float]] = []
    _timed(rows, "key: make_jaxpr of the batched forward program", lambda: jax.make_jaxpr(
        forward)(*args))
    traced = _timed(rows, "gradient program: trace (as the evaluator builds it)",
                    lambda: jax.jit(flat).trace(*args))
    core = _core(spec, ev.batch, ev.objective, ev.weights, DEFAULT_PENALTY, True)
    d, r = ev.batch.drives, ev.references
    closed, shape = _timed(rows, "one world's loss: make_jaxpr", lambda: jax.make_jaxpr(
        core, return_shape=True)(zs[0], d, r))
    out_tree = jax.tree.structure(shape)
    _, in_tree = jax.tree.flatten((d, r))

    def core2(z, d, r):  # the loss replayed from its jaxpr: no MJX Python
        outs = jax.extend.core.jaxpr_as_fun(closed)(*jax.tree.leaves((z, d, r)))
        return jax.tree.unflatten(out_tree, outs)

    flat2 = batched_grad(core2, in_tree, a.autodiff)  # the evaluator's wrapper, on core2
    loss = lambda z: core2(z, d, r)[0]  # noqa: E731
    t0 = np.zeros_like(np.asarray(zs[0]))
    t0[0] = 1.0
    # JAX caches each transformed jaxpr (by the jaxpr's identity), so each row below pays only
    # what the rows before it had not done: one jvp, then the tangents' vmap, then the sets'
    _timed(rows, "from that jaxpr: one jvp", lambda: jax.make_jaxpr(
        lambda z: jax.jvp(loss, (z,), (t0,)))(zs[0]))
    _timed(rows, "  then jacfwd (the jvp vmapped over the tangents)", lambda: jax.make_jaxpr(
        jax.jacfwd(loss))(zs[0]))
    _timed(rows, "  then jacfwd under the sets' vmap", lambda: jax.make_jaxpr(
        jax.vmap(jax.jacfwd(loss)))(zs))
    traced2 = _timed(rows, "  then the whole gradient program (value, aux, gradient)",
                     lambda: jax.jit(flat2).trace(*args))
    o1 = traced.lower().compile()(*args)
    o2 = traced2.lower().compile()(*args)
    diff = max(float(np.max(np.abs(np.asarray(x, float) - np.asarray(y, float))))
               for x, y in zip(o1, o2, strict=True))
    dev = jax.devices()[0]
    print(f"{a.autodiff} mode | {getattr(dev, 'device_kind', dev.platform)} | jax "
          f"{jax.__version__} | {a.sets} sets | {ev.batch.steps} steps | eqns "
          f"{len(traced.jaxpr.eqns)} / {len(traced2.jaxpr.eqns)} | outputs' largest difference "
          f"{diff:.3g}\n")
    print("| stage | s |\n|---|---|")
    for label, s in rows:
        print(f"| {label} | {s:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
