"""How fast the head flexes in the NBDL runs, model against volunteers, and which plant
properties move it (issue 10: the model's flexion peaks come 20-30 ms early).

For each parameter set and each NBDL calibration run (8 g and 12 g; the 15 g runs are not read):
the times at which the head's pitch change from sled onset first reaches 10, 30 and 50 deg,
the peak pitch rate (deg/s), the flexion peak's time and size (changes from onset, as the
volunteers' curves are) and where the head sat at onset, beside the volunteer's own. The
variants after the first two are what-ifs, not fitted or adopted: each changes one plant
property of the passive rider (no reflex, no tone; the helmet and the eccentric plateau: of the
active one) to show whether it moves the rise.

    python experiments/nbdl_fit/rise_rate.py [--nbdl experiments/data/nbdl] [--out table.md]

Float64 on the CPU, 1 ms records, one batch of the 20 runs per variant.
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from mjx_rider import params as rp  # noqa: E402
from mjx_rider.model import load  # noqa: E402
from mjx_rider.validation import dynamics  # noqa: E402

LEVELS = (10.0, 30.0, 50.0)  # deg of pitch change from onset


def variants() -> dict:
    pas = rp.passive_params()
    flex_x4 = np.array([4.0, 1.0, 1.0, 1.0]) * np.asarray(pas.passive_stiffness)
    return {
        "default_params() (active)": rp.default_params(),
        "passive_params()": pas,
        "passive, no chin contact": pas._replace(chin_stiffness=np.float64(0.0)),
        "passive, neck damping x 2": pas._replace(passive_damping=np.float64(2.0)),
        "passive, chin contact x 0.1 stiffness": pas._replace(
            chin_stiffness=np.float64(0.1 * float(pas.chin_stiffness))),
        "passive, chin contact x 0.01 stiffness, gap 60 mm": pas._replace(
            chin_stiffness=np.float64(0.01 * float(pas.chin_stiffness)),
            chin_gap=np.float64(0.06)),
        "passive, flexion stiffening x 4": pas._replace(passive_stiffness=flex_x4),
        # passive, a 6 kg head sags 31 deg before onset; with the reflex it starts upright
        "default_params(), 1.5 kg helmet (head 4.5 -> 6.0 kg)": rp.default_params(
            helmet_mass=np.float64(1.5)),
        # the eccentric plateau acts only on active force: on the active rider, with its tone
        "default_params(), eccentric plateau 1.8 F0": rp.default_params(
            muscle_fvmax=np.float64(1.8)),
    }


def crossing(t, x, level):
    """First time (s) ``x`` reaches ``level`` (linear interpolation), nan if never."""
    k = np.nonzero(x >= level)[0]
    if len(k) == 0:
        return np.nan
    i = k[0]
    if i == 0:
        return t[0]
    return t[i - 1] + (level - x[i - 1]) / (x[i] - x[i - 1]) * (t[i] - t[i - 1])


def features(t, pitch):
    """(t10, t30, t50, peak rate deg/s, time of the peak rate, peak time, peak deg) of a pitch
    change."""
    rate = np.gradient(pitch, t)
    k, j = int(np.argmax(rate)), int(np.argmax(pitch))
    return (*(crossing(t, pitch, lv) for lv in LEVELS), rate[k], t[k], t[j], pitch[j])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--nbdl", type=Path, default=Path("experiments/data/nbdl"))
    ap.add_argument("--out", type=Path, help="also write the table (Markdown) here")
    a = ap.parse_args(argv)
    model = load("rider")
    warnings.filterwarnings("ignore", "Mean of empty slice")  # a level never reached: nan
    runs = dynamics.nbdl_runs(a.nbdl, model.dt)
    if any("15g" in r.name for r in runs):
        raise SystemExit("rise_rate.py reads only the 8 g and 12 g calibration runs")
    scens = dynamics.impact_scenarios(model, runs, quick=True)[: len(runs)]
    t_start = time.perf_counter()
    res, _ = dynamics.run_batch(model, scens, variants(), record_every=1)
    head = ("| set | severity | t 10 deg (ms) | t 30 deg (ms) | t 50 deg (ms) | peak rate (deg/s) "
            "| its time (ms) | peak time (ms) | peak (deg) | head at onset (deg) |")
    lines = [head, "|" + "---|" * 10]
    for sev in ("8g", "12g"):
        vol = np.array([(*features(r.t, r.head_pitch), np.nan) for r in runs
                        if r.severity == sev])
        rows = [("volunteers (NBDL)", vol)]
        for label, worlds in res.items():
            feats = []
            for r, w in zip(runs, worlds):
                if r.severity != sev:
                    continue
                if w.status != 0:
                    raise SystemExit(f"{label}: {r.name} did not end ok (status {w.status})")
                m = dynamics.nbdl_metrics(w, r)
                f = features(np.asarray(m["t"]), np.asarray(m["model_pitch"]))
                feats.append((*f, m["onset_pitch_deg"]))
            rows.append((label, np.array(feats)))
        for label, f in rows:
            mean = np.nanmean(f, 0)
            cells = [f"{1e3 * v:.0f}" for v in mean[:3]] + [f"{mean[3]:.0f}",
                                                             f"{1e3 * mean[4]:.0f}",
                                                             f"{1e3 * mean[5]:.0f}",
                                                             f"{mean[6]:.1f}",
                                                             f"{mean[7]:.1f}"]
            lines.append(f"| {label} | {sev} | " + " | ".join(cells) + " |")
    table = "\n".join(lines)
    print(table)
    print(f"\n(means over the {len(runs) // 2} runs of each severity; "
          f"{time.perf_counter() - t_start:.0f} s, float64, {jax.devices()[0].platform})")
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(table + "\n")


if __name__ == "__main__":
    main()
