"""Issue 10: the limit cycle of a parameter set's roll loop in a steady 0.4 g braking.

The paper's 0.4 g braking lasts 1.5 s. Under its load the roll PID of a parameter set can sit
close to a limit cycle that takes ~1 s to build up, so the 1.5 s test shows only its start:
an extensor activation that drifts down while the left and right rollers alternate. This
script holds the same deceleration for 4 s (``braking_0.4g_4s``; ``--decel`` another one, held
as long) and reports, over 2-4 s after onset, the peak-to-peak swing of the head's roll and of
each side's roller activation, the extensors' swing and mean, and the circle's largest roll
(the paper's < 6 deg), for the sets given and for one-gain variants of the first (each roll /
extensor gain scaled alone).

    python experiments/braking_limit_cycle.py [--params LABEL=FILE ...] [--decel G] [--out F]

CPU float32, ~25 s for the default sets (one batched call).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

import numpy as np

from mjx_rider import model as M
from mjx_rider import params as rp
from mjx_rider import rollout
from mjx_rider import scenarios as sc
from mjx_rider.batch import make_batch, stack_params
from mjx_rider.params import PID

WINDOW = (2.0, 4.0)  # s after onset: the limit cycle has built up


def _scaled(p: PID, kp=1.0, ki=1.0, kd=1.0) -> PID:
    return PID(p.kp * kp, p.ki * ki, p.kd * kd)


def variants(base: rp.RiderParams, label: str) -> dict[str, rp.RiderParams]:
    """The set, each roll / extensor gain scaled alone, and what might make the rectified roll
    pair cycle: its activation dynamics made symmetric (either time constant set to the
    other), the derivative filter off or doubled, and tone added to both roller groups."""
    r, e = base.roll, base.extensor
    rollers = np.zeros(len(M.GROUPS))
    rollers[[M.GROUPS.index("roll_flex"), M.GROUPS.index("roll_ext")]] = 0.05
    return {
        label: base,
        f"{label}, roll kp x 0.5": base._replace(roll=_scaled(r, kp=0.5)),
        f"{label}, roll kp x 2": base._replace(roll=_scaled(r, kp=2.0)),
        f"{label}, roll ki x 0.5": base._replace(roll=_scaled(r, ki=0.5)),
        f"{label}, roll kd x 2": base._replace(roll=_scaled(r, kd=2.0)),
        f"{label}, roll PID off": base._replace(roll=_scaled(r, 0.0, 0.0, 0.0)),
        f"{label}, extensor ki x 0.5": base._replace(extensor=_scaled(e, ki=0.5)),
        f"{label}, extensor kd x 2": base._replace(extensor=_scaled(e, kd=2.0)),
        f"{label}, tau_deact = tau_act": base._replace(tau_deact=base.tau_act),
        f"{label}, tau_act = tau_deact": base._replace(tau_act=base.tau_deact),
        f"{label}, tau_d 0": base._replace(tau_d=base.tau_d * 0.0),
        f"{label}, tau_d x 2": base._replace(tau_d=base.tau_d * 2.0),
        f"{label}, roller tone +0.05": base._replace(cocontraction=base.cocontraction + rollers),
    }


def table(sets: dict[str, rp.RiderParams], model, decel_g: float = 0.4) -> list[dict]:
    scens = [sc.braking(model.dt, decel_g, duration=4.0), sc.get("circle", model.dt)]
    batch = make_batch(model, scens, rollout.Settings(record_every=5))
    res = batch.run(stack_params(list(sets.values())), progress=False)
    out, rows = res.values, []
    n_circle = batch.infos[1].n_rec  # the circle's own samples (the batch pads to the longest)
    for i, name in enumerate(sets):
        t = np.asarray(out.t[i, 0]) - scens[0].lead_in
        w = (t >= WINDOW[0]) & (t < WINDOW[1])
        head, side = np.asarray(out.head[i, 0]), np.asarray(out.activation_side[i, 0])
        ext = np.asarray(out.activation[i, 0])[:, 1]
        rows.append(
            {
                "set": name,
                "status": "/".join(rollout.STATUS[s] for s in res.status[i]),
                "roll p-p (deg)": np.ptp(head[w, 1]),
                "left rollers p-p": np.ptp(side[w, 0]),
                "right rollers p-p": np.ptp(side[w, 1]),
                "extensors p-p": np.ptp(ext[w]),
                "extensors mean": ext[w].mean(),
                "circle max roll (deg)": np.abs(np.asarray(out.head[i, 1])[:n_circle, 1]).max(),
            }
        )
    return rows


def markdown(rows: list[dict]) -> str:
    keys = list(rows[0])
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    for r in rows:
        lines.append(
            "| " + " | ".join(v if isinstance(v, str) else f"{v:.3f}" for v in r.values()) + " |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--params",
        nargs="*",
        default=[],
        metavar="LABEL=FILE",
        help="parameter files (mjx-rider's JSON); the first gets the variants "
        "(default: default_params())",
    )
    ap.add_argument("--decel", type=float, default=0.4, help="the braking's deceleration (g)")
    ap.add_argument("--out", type=Path, help="also write the table here (markdown)")
    a = ap.parse_args(argv)
    model = M.load()
    try:
        given = rp.load_named(a.params)
    except rp.InputError as e:
        ap.error(str(e))
    if not given:
        given = {"default_params()": rp.default_params()}
    first = next(iter(given))
    sets = {**variants(given[first], first), **{k: v for k, v in given.items() if k != first}}
    text = markdown(table(sets, model, a.decel))
    print(text)
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(
            f"`python experiments/braking_limit_cycle.py {shlex.join(argv or sys.argv[1:])}`"
            f"\n\n{text}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
