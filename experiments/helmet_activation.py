"""How much a helmet changes the head's motion and the activation it takes (issue 11, item 3).

    python experiments/helmet_activation.py [--masses 0,1,1.5,2] [--scenarios sled,braking_0.4g]
        [--out DIR]

One vmapped-or-looped batch (``mjx_rider.batch``) of the default active rider on ``rider.xml``
with the helmet as parameters (``RiderParams.helmet_mass``, centre at the default
``helmet_com``: 1 cm behind / 2 cm above the head's centre of mass; ``mjx_rider.helmet``), one
parameter set per mass. Per scenario phase: peak head pitch, and the peak and mean activation of
the flexor and extensor groups. Writes ``helmet_activation.json`` / ``.md`` in ``--out``
(default ``experiments/results/helmet``). float64; ~1 min on 2 CPU cores.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import jax
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
jax.config.update("jax_enable_x64", True)

from mjx_rider import batch, rollout  # noqa: E402
from mjx_rider import params as rp  # noqa: E402
from mjx_rider import scenarios as sc  # noqa: E402
from mjx_rider.model import GROUPS, load  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--masses", default="0,1,1.5,2", help="helmet masses, kg")
    ap.add_argument("--scenarios", default="sled,braking_0.4g")
    ap.add_argument("--out", type=Path, default=ROOT / "experiments/results/helmet")
    a = ap.parse_args(argv)
    masses = [float(x) for x in a.masses.split(",")]
    model = load("rider")
    scens = [sc.get(n, model.dt) for n in a.scenarios.split(",")]
    cfg = rollout.Settings(record_every=10)
    b = batch.make_batch(model, scens, cfg)
    ps = batch.stack_params([batch.strong(rp.default_params(helmet_mass=m)) for m in masses])
    res = b.run(ps, progress=False)
    fi, ei = GROUPS.index("flexor"), GROUPS.index("extensor")
    rows = []
    for j, s in enumerate(scens):
        for i, m in enumerate(masses):
            out = b.cut(jax.tree_util.tree_map(lambda x, i=i, j=j: np.asarray(x)[i, j],
                                               res.values), j)
            t = np.asarray(out.t) + b.infos[j].t0
            for t0, t1, label in s.phases:
                w = (t >= t0) & (t < t1)
                pitch = np.asarray(out.head)[w, 0]
                act = np.asarray(out.activation)[w]
                rows.append({
                    "scenario": s.name, "phase": label, "helmet_kg": m,
                    "status": rollout.STATUS[int(res.status[i, j])],
                    "pitch_max_deg": float(pitch.max()), "pitch_min_deg": float(pitch.min()),
                    "flexor_peak": float(act[:, fi].max()), "flexor_mean": float(act[:, fi].mean()),
                    "extensor_peak": float(act[:, ei].max()),
                    "extensor_mean": float(act[:, ei].mean()),
                })
    head = ("| scenario | phase | helmet kg | status | pitch min..max deg | flexor peak / mean "
            "| extensor peak / mean |\n|---|---|---|---|---|---|---|\n")
    md = head + "".join(
        f"| {r['scenario']} | {r['phase']} | {r['helmet_kg']:g} | {r['status']} | "
        f"{r['pitch_min_deg']:.2f}..{r['pitch_max_deg']:.2f} | {r['flexor_peak']:.3f} / "
        f"{r['flexor_mean']:.3f} | {r['extensor_peak']:.3f} / {r['extensor_mean']:.3f} |\n"
        for r in rows)
    print(md)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "helmet_activation.json").write_text(json.dumps(rows, indent=1) + "\n")
    (a.out / "helmet_activation.md").write_text(
        "Default active rider (rider.xml), helmet as parameters, centre at the default "
        "helmet_com (`python experiments/helmet_activation.py`).\n\n" + md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
