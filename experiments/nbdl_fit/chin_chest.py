"""How close the chin comes to the chest in NBDL runs, for parameter sets (issue 10).

For each parameter set and NBDL run: the head's pitch at sled onset, its flexion peak (change
from onset) and time, and the chin point's least height above the chest plane
(``mjx_rider.chin_contact``: the genial tubercles against the manubrium's plane), with the
set's own contact and with the contact switched off. A height below the set's ``chin_gap``
means the chin is in the chest's bone and soft tissue; below 0, the mandible has passed the
manubrium. Float64 on the CPU, 1 ms records.

    python experiments/nbdl_fit/chin_chest.py --params NAME=result.json [NAME=default ...] \
        --trials experiments/data/nbdl/nbdl_8g_frontal_1590.csv ... [--out table.md]

The NBDL 15 g runs are not read (pass only the 8 g and 12 g calibration runs).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from mjx_rider import chin_contact as cc  # noqa: E402
from mjx_rider import params as rp  # noqa: E402
from mjx_rider import rollout, simulate  # noqa: E402
from mjx_rider.measured_scenarios import from_csv  # noqa: E402
from mjx_rider.model import load  # noqa: E402

WINDOW_S = 0.3  # after onset: the NBDL records' length


def measure(model, contact, scenario, p):
    """(onset pitch, peak change, peak time s, least chin height m) of one run."""
    settings = rollout.Settings(record_state=True, record_every=1)
    s = simulate.simulate(
        model, scenario, p, compare_passive=False, settings=settings, log=lambda *a: None
    )
    tab = s.tables["active"]
    t, pitch = tab["time_s"].values, tab["head_pitch_deg"].values
    q = np.asarray(s.runs["active"].out.qpos)
    i0 = int(np.searchsorted(t, 0.0))
    win = slice(i0, i0 + round(WINDOW_S / model.dt))
    kin = mujoco.MjData(model.mj)
    heights = np.array([cc.height_native(model.mj, contact, x, kin) for x in q[win]])
    k = i0 + int(np.argmax(pitch[win]))
    return pitch[i0], pitch[k] - pitch[i0], t[k], heights.min()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--params", nargs="+", required=True, help="NAME=FILE.json or NAME=default")
    ap.add_argument("--trials", nargs="+", required=True, type=Path)
    ap.add_argument("--out", type=Path, help="also write the table (Markdown) here")
    a = ap.parse_args(argv)
    model = load("rider")
    chin = cc.contact(model.mj, tuple(model.neck_dofs))
    rows = [
        "| set | contact | run | pitch at onset (deg) | peak (deg) | at (ms) | gap (mm) "
        "| least chin height (mm) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, p in rp.load_named(a.params).items():
        own = float(p.chin_stiffness) > 0
        for contact in ("own", "off") if own else ("none",):
            q = p if contact == "own" else p._replace(chin_stiffness=jnp.asarray(0.0))
            for trial in a.trials:
                sc = from_csv(trial, model.dt)
                onset, peak, tpk, hmin = measure(model, chin, sc, q)
                rows.append(
                    f"| {name} | {contact} (k {float(q.chin_stiffness):.3g}) "
                    f"| {trial.stem} | {onset:.1f} | {peak:.1f} | {1e3 * tpk:.0f} "
                    f"| {1e3 * float(p.chin_gap):.0f} | {1e3 * hmin:.1f} |"
                )
                print(rows[-1], flush=True)
    text = "\n".join(rows) + "\n"
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
