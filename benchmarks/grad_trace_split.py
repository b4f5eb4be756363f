"""Where the cold gradient call's time goes: trace, lower and XLA compile of the batched
gradient program, timed apart (``jax.jit(f).trace`` / ``.lower`` / ``.compile``), no persistent
cache and no export, for reverse and forward mode, each in its own process.

    python benchmarks/grad_trace_split.py --autodiff reverse|forward [--sets 1024] [--horizon 2]
        [--export] [--step-variant untied]

The program is ``Evaluator.value_and_grad_batch``'s (``tuning.evaluate.grad_program``, before its
cache and sharding) on bench_throughput's gradient row (``tracking_problem``): the 2.2 s sled, a
tracking loss of head pitch against the default parameters' own rollout, the 9 PID gains free.
Prints one line of seconds: trace, lower, compile, first run, second run. ``--export`` then
times what ``mjx_rider.aot.cached`` does on a cold start after the same trace: ``jax.export``
(its trace is JAX's cached one), serialize, deserialize, lower and compile the exported call.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax

from mjx_rider import model as M
from mjx_rider import scenarios as sc
from tuning.evaluate import DEFAULT_PENALTY, grad_program

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_throughput import tracking_problem, variant  # the gradient row's problem


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--autodiff", choices=("reverse", "forward"), required=True)
    ap.add_argument("--sets", type=int, default=1024)
    ap.add_argument("--horizon", type=float, default=2.0, help="s after a 0.2 s lead-in")
    ap.add_argument("--export", action="store_true",
                    help="then the exported program's route (mjx_rider.aot), timed the same way")
    ap.add_argument("--step-variant", default="",
                    help="time the program of this bench_throughput --variants state of the "
                         "step (e.g. untied: the carry before rollout._tied)")
    a = ap.parse_args(argv)
    if a.step_variant:
        with variant(a.step_variant):
            return _run(a)
    return _run(a)


def _run(a) -> int:
    model = M.load()
    scen = sc.sled(model.dt, lead_in=0.2).truncated(0.2 + a.horizon)
    ev, spec, zs = tracking_problem(model, scen, a.sets, jax.local_devices()[:1],
                                    checkpoint=a.autodiff == "reverse", seed=0)
    f, _, leaves = grad_program(spec, ev.batch, ev.objective, ev.references, ev.weights,
                                DEFAULT_PENALTY, a.autodiff)
    batch = ev.batch
    args = (zs, *leaves)
    t = [time.perf_counter()]
    traced = jax.jit(f).trace(*args)
    t.append(time.perf_counter())
    lowered = traced.lower()
    t.append(time.perf_counter())
    compiled = lowered.compile()
    t.append(time.perf_counter())
    jax.block_until_ready(compiled(*args))
    t.append(time.perf_counter())
    jax.block_until_ready(compiled(*args))
    t.append(time.perf_counter())
    names = ("trace", "lower", "compile", "first run", "second run")
    dev = jax.devices()[0]
    print(f"{a.autodiff} | step {a.step_variant or 'today'} | "
          f"{getattr(dev, 'device_kind', dev.platform)} | {a.sets} sets | "
          f"{batch.steps} steps | eqns {len(traced.jaxpr.eqns)} | "
          + " | ".join(f"{n} {t[i + 1] - t[i]:.2f} s" for i, n in enumerate(names)), flush=True)
    if a.export:
        t = [time.perf_counter()]
        exp = jax.export.export(jax.jit(f))(*args)
        t.append(time.perf_counter())
        exp = jax.export.deserialize(bytearray(exp.serialize()))
        t.append(time.perf_counter())
        lowered = jax.jit(exp.call).trace(*args).lower()
        t.append(time.perf_counter())
        compiled = lowered.compile()
        t.append(time.perf_counter())
        jax.block_until_ready(compiled(*args))
        t.append(time.perf_counter())
        names = ("export", "serialize + deserialize", "lower", "compile", "first run")
        print(f"{a.autodiff}, exported | "
              + " | ".join(f"{n} {t[i + 1] - t[i]:.2f} s" for i, n in enumerate(names)),
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
