"""The batch layer's two modes on this machine: ``loop`` (one parameter set per call, what
``mode="auto"`` does on a CPU) against ``vmap`` (the sets in one call), same worlds, same run.

    python benchmarks/cpu_batch_mode.py [--sets 1,8,24] [--horizon 1.0] [--out DIR]

For each number of random PID gain sets (``bench_rollout.random_params``) on the sled
(``--horizon`` s after a 0.2 s lead-in): the first call (compile included) and a second, timed
call of ``Batch.run`` with a lean per-world reduce, in each mode. Prints a Markdown table and
appends it, with the device and the command, to ``DIR/cpu_batch_mode.md``.
"""

from __future__ import annotations

import argparse
import datetime
import sys
import time
from pathlib import Path

import jax

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", default="1,8,24")
    ap.add_argument("--horizon", type=float, default=1.0)
    ap.add_argument("--out", default=str(HERE / "results"))
    a = ap.parse_args(argv)
    from bench_rollout import random_params
    from bench_throughput import _lean

    from mjx_rider import model as M
    from mjx_rider import rollout
    from mjx_rider import scenarios as sc
    from mjx_rider.batch import make_batch
    from mjx_rider.cli import setup_jax

    setup_jax(x64=False)
    model = M.load()
    scen = sc.sled(model.dt, lead_in=0.2).truncated(0.2 + a.horizon)
    dev = jax.devices()[0]
    rows = []
    for n in [int(x) for x in a.sets.split(",") if x]:
        pb = random_params(n, seed=n)
        for mode in ("loop", "vmap"):
            batch = make_batch(model, [scen], rollout.Settings(), mode=mode)
            reduce = _lean(batch)
            t0 = time.perf_counter()
            batch.run(pb, reduce, progress=False, chunk_size=n)
            first = time.perf_counter() - t0
            t0 = time.perf_counter()
            res = batch.run(pb, reduce, progress=False, chunk_size=n)
            run = time.perf_counter() - t0
            rate = n * batch.steps / run
            ok = int((res.status == 0).sum())
            rows.append(f"| {n} | {mode} | {batch.steps} | {first:.2f} | {run:.3f} | "
                        f"{rate:,.0f} | {ok} |")
            print(rows[-1], flush=True)
    head = ("| sets | mode | steps | first call s (compile incl.) | run s | world-steps/s | ok |\n"
            "|---|---|---|---|---|---|---|")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "cpu_batch_mode.md", "a") as f:
        f.write(f"\n\n### {datetime.date.today()} — {dev.platform} {dev.device_kind}, "
                f"jax {jax.__version__}, float32 — `python {' '.join(sys.argv)}`\n\n"
                + head + "\n" + "\n".join(rows) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
