"""What one rider rollout asks of XLA: its loops (kind, trip count, body size) and its most
frequent primitives, from the jaxpr (no compile, no device: seconds on any machine).

    python benchmarks/jaxpr_census.py [--scenario sled] [--duration 1.2] [--top 25]

A host-synchronised loop inside the step (a ``while`` with a data-dependent trip count, run once
per step on a GPU) would show here as a ``while`` under the step's ``scan``; a step whose body is
tens of thousands of small equations shows as its equation count. The 2026-12-15 H100 run that
compiled one world in 64 s and did not finish 100 steps in 99 s (``results/gpu_2026-12-15.md``)
is what this looks for, on the CPU, before the next device call.
"""

from __future__ import annotations

import argparse
import collections
import sys
from pathlib import Path

import jax

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mjx_rider import model as M  # noqa: E402
from mjx_rider import params as rp  # noqa: E402
from mjx_rider import rollout  # noqa: E402
from mjx_rider import scenarios as sc  # noqa: E402

LOOPS = ("while", "scan", "cond")


def _subjaxprs(eqn):
    for v in eqn.params.values():
        for s in v if isinstance(v, (list, tuple)) else [v]:
            if hasattr(s, "jaxpr") and hasattr(s.jaxpr, "eqns"):
                yield s.jaxpr
            elif hasattr(s, "eqns"):
                yield s


def _size(j) -> int:
    """Equations of ``j``, nested ones included."""
    return sum(1 + sum(_size(s) for s in _subjaxprs(e)) for e in j.eqns)


def census(jaxpr):
    """``(primitive counts, loops)``; a loop is ``(depth, kind, trip count or '', body size)``."""
    counts: collections.Counter = collections.Counter()
    loops = []

    def walk(j, depth):
        for e in j.eqns:
            name = e.primitive.name
            counts[name] += 1
            subs = list(_subjaxprs(e))
            if name in LOOPS:
                trips = e.params.get("length", "") if name == "scan" else ""
                if name == "cond":
                    trips = f"{len(subs)} branches"
                loops.append((depth, name, trips, sum(_size(s) for s in subs)))
            for s in subs:
                walk(s, depth + (name in LOOPS))

    walk(jaxpr, 0)
    return counts, loops


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="sled", help="paper scenario (default: %(default)s)")
    ap.add_argument("--duration", type=float, default=1.2,
                    help="simulated seconds, lead-in included (default: %(default)s)")
    ap.add_argument("--top", type=int, default=25, help="primitives listed (default: %(default)s)")
    a = ap.parse_args(argv)
    m = M.load()
    mx = rollout.put_model(m)
    drive = sc.get(a.scenario, m.dt).truncated(a.duration).drive()
    run = rollout.make_rollout(m, rollout.Settings())
    jx = jax.make_jaxpr(lambda p, d: run(mx, p, d))(rp.default_params(), drive)
    counts, loops = census(jx.jaxpr)
    print(f"# jaxpr census: one world, {a.scenario}, {a.duration} s at dt {m.dt} s, "
          f"jax {jax.__version__}\n")
    print(f"equations in all: {_size(jx.jaxpr)}\n")
    print("| depth | loop | trips | body equations |\n|---|---|---|---|")
    for depth, name, trips, size in loops:
        print(f"| {depth} | {name} | {trips} | {size} |")
    print("\n| primitive | count |\n|---|---|")
    for name, n in counts.most_common(a.top):
        print(f"| {name} | {n} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
