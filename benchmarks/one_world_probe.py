"""One world of the rider model, timed stage by stage from process start, with the structure of
the program XLA actually built (what a slow first run on a GPU comes from).

    python benchmarks/one_world_probe.py [--steps 50,200] [--model-arg] [--hlo DIR]

For each step count: lower, compile (ahead of time), first run, second run, each printed with the
seconds since process start as soon as it is done (a hang shows where it hangs). Then a census of
the optimized HLO (``compiled.as_text()``): computations, while loops with their known trip
counts, fusions (GPU kernels), the three fusions with the largest expression when written out
per output element (``mjx_rider.hlo.fusion_expansion``), custom calls by target (cuBLAS /
cuSOLVER calls inside the step are candidates for per-step cost), constants and their bytes (a
large folded model is a candidate for first-run cost), written to ``DIR/hlo_<steps>.txt`` when
``--hlo`` is given.

``--model-arg`` passes the ``mjx.Model`` as an argument (what the 2026-12-15 H100 probe did)
instead of closing over it (what ``mjx_rider.batch`` does).
"""

from __future__ import annotations

import argparse
import collections
import re
import sys
import time
from pathlib import Path

T0 = time.perf_counter()


def say(msg: str) -> None:
    print(f"{time.perf_counter() - T0:8.2f} s  {msg}", flush=True)


def census(text: str) -> dict:
    """Counts of what an optimized HLO module holds (text form of ``compiled.as_text()``)."""
    c = collections.Counter()
    targets = collections.Counter()
    const_bytes = 0
    trips = []
    for line in text.splitlines():
        s = line.strip()
        if s.startswith(("ENTRY", "%")) and s.endswith("{") and "=" not in s.split("(")[0]:
            c["computations"] += 1
        if " fusion(" in s or "= fusion" in s or re.search(r"\bfusion\(", s):
            c["fusion"] += 1
        if re.search(r"\bwhile\(", s):
            c["while"] += 1
            m = re.search(r'"known_trip_count":\{"n":"(\d+)"', s)
            trips.append(int(m.group(1)) if m else None)
        if "custom-call(" in s:
            m = re.search(r'custom_call_target="([^"]+)"', s)
            targets[m.group(1) if m else "?"] += 1
        if re.search(r"\bconstant\(", s):
            c["constant"] += 1
            m = re.match(r"%?\S+ = (\w+)\[([\d,]*)\]", s)
            if m and m.group(2):
                n = 1
                for d in m.group(2).split(","):
                    n *= int(d)
                const_bytes += n * (8 if m.group(1) in ("f64", "s64", "u64") else 4)
        for op in ("gather(", "scatter(", "dot(", "sort(", "conditional("):
            if re.search(r"\b" + re.escape(op), s):
                c[op.rstrip("(")] += 1
    from mjx_rider.hlo import fusion_expansion

    worst = [f"{f.name} {f.expanded:.3g}" for f in fusion_expansion(text, top=3)]
    return {**c, "while_trips": trips, "custom_calls": dict(targets), "largest_expansion": worst,
            "constant_MB": round(const_bytes / 1e6, 2), "lines": len(text.splitlines())}


def load_world():
    """JAX set up as the commands do (float32, their compile cache), the device named, and the
    rider model: ``(jax, model, mjx model, default_params())``."""
    import jax

    from mjx_rider import model as M
    from mjx_rider import params as rp
    from mjx_rider import rollout
    from mjx_rider.cli import setup_jax

    setup_jax(x64=False)
    dev = jax.devices()[0]
    say(f"jax {jax.__version__} on {dev.platform} {dev.device_kind}")
    m = M.load()
    return jax, m, rollout.put_model(m), rp.default_params()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", default="50,200")
    ap.add_argument("--model-arg", action="store_true")
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--hlo", default=None)
    a = ap.parse_args(argv)
    from mjx_rider import rollout
    from mjx_rider import scenarios as sc

    jax, m, mx, p = load_world()
    say("model loaded")
    for n in (int(s) for s in a.steps.split(",")):
        d = sc.sled(m.dt, lead_in=0.0).truncated(n * m.dt).drive()
        roll = rollout.make_rollout(m, rollout.Settings())
        if a.model_arg:
            g, args = jax.jit(lambda mx, p, d, roll=roll: roll(mx, p, d)), (mx, p, d)
        else:
            g, args = jax.jit(lambda p, d, roll=roll: roll(mx, p, d)), (p, d)
        low = g.lower(*args)
        say(f"{n} steps: lowered")
        comp = low.compile()
        say(f"{n} steps: compiled")
        text = comp.as_text()
        if a.hlo:
            Path(a.hlo).mkdir(parents=True, exist_ok=True)
            Path(a.hlo, f"hlo_{n}.txt").write_text(text)
        say(f"{n} steps: optimized HLO census {census(text)}")
        for k in range(a.runs):
            t = time.perf_counter()
            out = jax.block_until_ready(comp(*args))
            dt = time.perf_counter() - t
            say(f"{n} steps: run {k} {dt:.4f} s = {1e6 * dt / n:.1f} us/step "
                f"status {int(out.status) if hasattr(out, 'status') else '?'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
