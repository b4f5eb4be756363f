"""CPU compile and run time of the FULL rollout per neck-resolution variant (issue 9).

    python experiments/neck_resolution/bench_compile.py --variants base2,v3_c1,v4 \\
        --out experiments/results/neck_resolution

Builds the variants (``models/build_rider.py``'s ``CHAINS``) into a temp folder, loads each
with ``model.load`` (the passive neck of a dof the calibration lacks borrowed through
``passive.ALIASES``), builds the package's rollout and, in a
FRESH Python process per variant with JAX's persistent compilation cache pointed at an empty
folder, measures ``jit(...).lower(...).compile()`` (compile) and one run of the paper's 1.7 g sled
(1 s lead-in + 8 s, 9000 steps of 1 ms, active, ``default_params``), twice: with the MJX model
as a jit argument (``arg``: tuning, benchmarks and most tests) and closed over (``closed``:
``mjx_rider.simulate`` / the CLI demo, where XLA folds the model in as constants). float32 (the
rollout's default dtype on CPU), batch 1. Prints and writes JSON rows with the machine load.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]


def measure(xml: Path) -> dict:
    """Runs in the child process (empty cache set by the parent through the environment)."""
    import jax

    jax.config.update("jax_compilation_cache_dir", os.environ["BENCH_CACHE"])
    import jax.numpy as jnp
    import numpy as np

    from mjx_rider import model as M
    from mjx_rider import params as rp
    from mjx_rider import rollout
    from mjx_rider import scenarios as sc

    t0 = time.perf_counter()
    model = M.load(str(xml))
    mx = rollout.put_model(model)
    drive = sc.get("sled", model.dt).drive()
    drive = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), drive)
    p = jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float32), rp.default_params())
    roll = rollout.make_rollout(model)
    t_setup = time.perf_counter() - t0
    times = {}
    # (a) model as an argument (tuning, benchmarks, most tests); (b) closed over (simulate/CLI)
    modes = os.environ.get("BENCH_MODES", "arg,closed").split(",")
    for mode, fn, args in (
        ("arg", jax.jit(roll), (mx, p, drive)),
        ("closed", jax.jit(lambda p, d: roll(mx, p, d)), (p, drive)),
    ):
        if mode not in modes:
            continue
        t0 = time.perf_counter()
        compiled = fn.lower(*args).compile()
        tc = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = compiled(*args)
        jax.block_until_ready(res)
        tr = time.perf_counter() - t0
        times[mode] = (tc, tr, res)
    res = times[modes[-1]][2]
    head = np.asarray(res.out.head)
    return {
        "variant": xml.stem,
        "neck_dofs": len(model.meta["neck_dofs"]),
        "nv": int(model.mj.nv),
        "nbody": int(model.mj.nbody),
        "muscles": len(model.muscle_names),
        "setup_s": round(t_setup, 2),
        **{f"compile_s_{k}": round(v[0], 2) for k, v in times.items()},
        **{f"run_s_{k}": round(v[1], 2) for k, v in times.items()},
        **{f"steps_per_s_{k}": round(9000 / v[1]) for k, v in times.items()},
        "status": int(res.status),
        "max_abs_pitch_deg": float(np.nanmax(np.abs(head[:, 0]))),
        "loadavg_after": os.getloadavg(),
        "jax": jax.__version__,
        "device": str(jax.devices()[0]),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", default="c1yaw,v4_c1yaw")
    ap.add_argument("--out", type=Path, default=ROOT / "experiments/results/neck_resolution")
    ap.add_argument("--timeout", type=float, default=900.0, help="s per variant (both modes)")
    ap.add_argument("--modes", default="arg,closed", help="arg and/or closed")
    ap.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print("RESULT " + json.dumps(measure(args.child)), flush=True)
        return
    sys.path.insert(0, str(ROOT / "models"))
    from build_rider import build

    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.variants.split(","):
            xml, meta = build(chain_name=name)
            path = Path(tmp) / f"{name}.xml"
            path.write_text(xml)
            path.with_name(f"{name}_meta.json").write_text(json.dumps(meta))
            cache = Path(tmp) / f"cache_{name}"
            cache.mkdir()
            env = dict(
                os.environ, BENCH_CACHE=str(cache), JAX_PLATFORMS="cpu", BENCH_MODES=args.modes
            )
            load0 = os.getloadavg()
            t0 = time.perf_counter()
            try:
                out = subprocess.run(
                    [sys.executable, __file__, "--child", str(path)],
                    env=env,
                    capture_output=True,
                    text=True,
                    timeout=args.timeout,
                )
            except subprocess.TimeoutExpired:
                row = {
                    "variant": name,
                    "neck_dofs": len(meta["neck_dofs"]),
                    "result": f"did not finish compile + run of both modes in {args.timeout} s",
                    "loadavg_before": load0,
                    "loadavg_after": os.getloadavg(),
                }
                rows.append(row)
                print(json.dumps(row), flush=True)
                (args.out / "compile_times.json").write_text(json.dumps(rows, indent=1) + "\n")
                continue  # fmt: skip
            wall = time.perf_counter() - t0
            line = [ln for ln in out.stdout.splitlines() if ln.startswith("RESULT ")]
            if not line:
                print(out.stdout[-2000:], out.stderr[-4000:])
                continue
            row = json.loads(line[0][7:])
            row.update(wall_s=round(wall, 1), loadavg_before=load0,
                       dropped=[x["name"] for x in meta["excluded_muscles"]])  # fmt: skip
            rows.append(row)
            print(json.dumps(row), flush=True)
            (args.out / "compile_times.json").write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
