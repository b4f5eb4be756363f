"""Where the fitted reflex is stable at rest: activation ripple against neural delay and the
controller's gain scale (issue 10: the adopted NBDL fit holds the head by a limit cycle).

    python experiments/nbdl_fit/rest_stability.py --params NAME=FILE [NAME=FILE ...] \
        --out DIR [--delays-ms 0,10,...] [--scales 1,0.5,...]

For every parameter file (a ``mjx-rider fit`` ``result.json``, any ``RiderParams`` JSON, or
``default`` for ``default_params()``) and
every (delay, scale): the PID gains of the flexor, extensor and roll controllers (kp, ki and kd
alike) multiplied by ``scale``, the neural delay set to ``delay``, everything else as fitted; one
rollout of the 0.2 g braking sled with a 2 s lead-in (rest, a 1.5 s braking perturbation, 1 s of
rest after it). Rated by ``mjx_rider.validation.cases.ripple``, the number ``mjx-rider validate``
checks against issue 10's 0.05: the largest peak-to-peak group activation over the last 0.5 s
before the event and of each phase. A loop that is unstable at rest shows as a ripple near the
activation's full swing; one that the perturbation tips into a limit cycle shows in the phase
after it.

Writes ``DIR/stability.csv`` (every point), ``DIR/stability.md`` (per file and delay: the
largest scale at which it and every smaller scale are smooth) and ``DIR/stability.png`` (ripple
maps, the fitted point marked). CPU: ~1 s a point after a ~30 s compile.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt

RIPPLE_MAX = 0.05  # issue 10; mjx_rider.validation.targets.RIPPLE_MAX


def scaled(p, scale: float, delay: float):
    """``p`` with the flexor, extensor and roll PID gains times ``scale`` and delay ``delay``."""
    f = np.float32

    def pid(g):
        return g._replace(kp=f(scale * float(g.kp)), ki=f(scale * float(g.ki)),
                          kd=f(scale * float(g.kd)))

    return p._replace(flexor=pid(p.flexor), extensor=pid(p.extensor), roll=pid(p.roll),
                      delay=f(delay))


def oscillation(scen, out, steady: float = 0.5) -> float:
    """The largest peak-to-peak of any group or roller-side activation about its straight-line
    trend, over the windows ``ripple`` rates (the last ``steady`` s before the event and of each
    phase): a swing shows here, a slow settle or drift (which ``ripple`` counts too) does not."""
    from mjx_rider.validation.cases import steady_windows

    ts = np.asarray(out.t) + float(scen.t[0])
    acts = np.concatenate([out.activation, out.activation_side], axis=-1)
    worst = 0.0
    for a, hi, _ in steady_windows(scen, steady):
        lo = max(a, hi - steady)
        sel = (ts >= lo - 1e-9) & (ts <= hi + 1e-9)
        if sel.sum() < 3:
            continue
        x = ts[sel]
        for c in range(acts.shape[1]):
            y = acts[sel, c]
            res = y - np.polyval(np.polyfit(x, y, 1), x)
            worst = max(worst, float(np.ptp(res)))
    return worst


def largest_smooth(scales, ripples) -> float:
    """The largest scale at which it and every smaller one are smooth (0 if the smallest is
    not)."""
    best = 0.0
    for s, r in sorted(zip(scales, ripples)):
        if not (np.isfinite(r) and r <= RIPPLE_MAX):
            break
        best = s
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", nargs="+", required=True, metavar="NAME=FILE")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--delays-ms", default="0,10,20,25,31,40,60,80,110",
                    help="ms; each file's fitted delay is added")
    ap.add_argument("--scales", default="1,0.5,0.35,0.25,0.18,0.125,0.09,0.0625")
    a = ap.parse_args(argv)
    from mjx_rider import batch as B
    from mjx_rider import model as M
    from mjx_rider import params as rp
    from mjx_rider import rollout
    from mjx_rider import scenarios as sc
    from mjx_rider.cli import setup_jax
    from mjx_rider.provenance import environment_info, sha256_file
    from mjx_rider.validation.cases import ripple
    from mjx_rider.validation.dynamics import Run

    setup_jax(x64=False)
    files = {}
    for item in a.params:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise SystemExit(f"--params {item!r}: write NAME=FILE, e.g. adopted=result.json")
        files[name] = (Path(path), rp.default_params() if path == "default" else rp.load(path))
    delays = [float(x) * 1e-3 for x in a.delays_ms.split(",")]
    scales = [float(x) for x in a.scales.split(",")]
    # every file's own fitted delay too, so each map holds the point as fitted
    delays = sorted(set(delays) | {round(float(p.delay), 4) for _, p in files.values()})
    a.out.mkdir(parents=True, exist_ok=True)
    m = M.load()
    scen = sc.braking(m.dt, 0.2, lead_in=2.0)
    b = B.make_batch(m, [scen], rollout.Settings(record_every=5))
    rows = []
    t0 = time.perf_counter()
    for name, (_path, p) in files.items():
        for d in delays:
            for s in scales:
                (out, st, fs), = b.simulate(scaled(p, s, d))
                r, where = ripple(Run(scen, out, st, fs)) if st == 0 else (float("nan"), "")
                osc = oscillation(scen, out) if st == 0 else float("nan")
                rows.append({"params": name, "delay_ms": round(d * 1e3, 3), "scale": s,
                             "ripple": r, "worst": where, "oscillation": osc, "status": st})
                print(f"{time.perf_counter() - t0:7.1f} s  {name} delay {d * 1e3:5.1f} ms "
                      f"scale {s:6.4f}: ripple {r:.3f} ({where}), oscillation {osc:.3f}, "
                      f"status {st}", flush=True)
    with open(a.out / "stability.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)

    def cell(name, d, key):
        sel = [r for r in rows if r["params"] == name and r["delay_ms"] == round(d * 1e3, 3)]
        return f"{largest_smooth([r['scale'] for r in sel], [r[key] for r in sel]):g}"

    lines = ["| params | fitted delay (ms) | as fitted: swing / ripple | "
             + " | ".join(f"{d * 1e3:g} ms" for d in delays) + " |",
             "|---|---|---|" + "---|" * len(delays)]
    for name, (path, p) in files.items():
        own = [r for r in rows if r["params"] == name and r["scale"] == 1.0
               and r["delay_ms"] == round(round(float(p.delay), 4) * 1e3, 3)]
        fitted = f"{own[0]['oscillation']:.3f} / {own[0]['ripple']:.3f}" if own else "-"
        lines.append(f"| {name} (`{path}`) | {1e3 * float(p.delay):.1f} | {fitted} | "
                     + " | ".join(cell(name, d, "oscillation") for d in delays) + " |")
    md = ("Per neural delay: the largest gain scale (the flexor, extensor and roll PIDs' kp, ki "
          "and kd times it) at which it and every smaller scale keep every group's activation "
          f"swing about its trend <= {RIPPLE_MAX}, at rest before, in and after a 0.2 g braking "
          "sled (0: not even the smallest scale). 'As fitted': the swing and validate's ripple "
          "(which also counts a slow settle) at the file's own gains and delay.\n\n"
          + "\n".join(lines) + "\n")
    (a.out / "stability.md").write_text(md)
    print(md)
    keys = (("oscillation", "swing about the trend"), ("ripple", "validate's ripple (p-p)"))
    fig, axes = plt.subplots(2, len(files), figsize=(4.6 * len(files), 7.6), squeeze=False)
    order = np.argsort(scales)
    dms = [round(d * 1e3, 3) for d in delays]
    for j, (name, (_path, p)) in enumerate(files.items()):
        for i, (key, label) in enumerate(keys):
            ax = axes[i, j]
            grid = np.full((len(scales), len(delays)), np.nan)
            for r in rows:
                if r["params"] == name:
                    grid[scales.index(r["scale"]), dms.index(r["delay_ms"])] = r[key]
            im = ax.imshow(grid[order], origin="lower", aspect="auto", cmap="magma_r", vmin=0,
                           vmax=1)
            ax.contour(grid[order], levels=[RIPPLE_MAX], colors="c")
            ax.set_xticks(range(len(delays)), [f"{d:g}" for d in dms])
            ax.set_yticks(range(len(scales)), [f"{scales[k]:g}" for k in order])
            ax.set_xlabel("neural delay (ms)")
            ax.set_ylabel("gain scale (x kp, ki, kd)")
            if 1.0 in scales:
                ax.plot([np.interp(1e3 * float(p.delay), dms, range(len(dms)))],
                        [list(order).index(scales.index(1.0))], "c*", ms=14, label="as fitted")
                ax.legend(loc="upper right", fontsize=8)
            ax.set_title(f"{name}: {label}\ncyan line: {RIPPLE_MAX}", fontsize=10)
            fig.colorbar(im, ax=ax)
    fig.tight_layout()
    fig.savefig(a.out / "stability.png", dpi=110)
    env = {"command": " ".join(sys.argv), **environment_info(),
           "inputs": {str(v[0]): sha256_file(v[0]) for v in files.values() if v[0].is_file()}}
    (a.out / "environment.json").write_text(json.dumps(env, indent=1))
    print(f"wrote {a.out}/stability.csv, stability.md, stability.png "
          f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
