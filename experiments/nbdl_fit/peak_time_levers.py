"""Which parameters move the NBDL flexion peak's time (issue 10: the peaks come early).

Three one-at-a-time grids on the first ``--runs`` calibration runs of each severity (8 g, 12 g;
the 15 g runs are not read), each set's mean peak (deg), the mean time of the peak (ms after sled
onset), the pure extensors' activation at 80 and 120 ms and the mean ISO/TS 18571 of head
pitch, against the same runs' measured means:

* ``pid``: ``default_params()`` with the extensor PID scaled (kp x 0.5 / 1 / 2, ki x 0.3 / 1,
  kd x 1 / 4 / 12): the paper's controller, no delay;
* ``boost``: the boost fit (``BOOST_FIT``, the reflex boost refit of the nineteenth session)
  with ``reflex_boost`` 9.44 (as fitted) / 20 / 40 and ``boost_accel`` 50 / 80 / 120 / 200 m/s^2
  (the spec's bounds are [0, 10] and [2, 50]: the larger values ask what the bounds cost);
* ``chin``: the boost fit with the chin-chest contact's stiffness x 1 / 0.3 / 0.1, its gap
  42.4 (as fitted) / 50 / 60 mm, and ``reflex_boost`` 9.44 / 25.

    python experiments/nbdl_fit/peak_time_levers.py [--grids pid,boost,chin] [--runs 3]
        [--nbdl experiments/data/nbdl]
        [--model FILE.xml] [--out DIR]   (CPU, float32, ~1 min per grid on 2 cores)

``--model``: another MJCF (e.g. the lower pitch hinge at T1 of ``neck_structure_whatif.py
--write-model``). With ``--out``: ``table.md`` and ``run.json`` (command, commit, environment,
runs)."""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np

from mjx_rider import params as rp
from mjx_rider import provenance
from mjx_rider.model import load
from mjx_rider.validation import dynamics

BOOST_FIT = Path("experiments/results/nbdl_fit/gpu_2026-12-24_ptime/"
                 "chinfvb_peak_lead2_onset_rest_ptime/fit_cmaes/result.json")
SEVERITIES = ("8g", "12g")
GRIDS = ("pid", "boost", "chin")


def _f(x) -> np.ndarray:
    return np.asarray(float(x))


EXT_TIMES = (0.08, 0.12)  # s after sled onset: the rise and the middle of the flexion


def extensors_at(run, times) -> np.ndarray:
    """The pure extensors' group activation (``Outputs.activation[:, 1]``) at ``times`` (s
    after sled onset) of one simulated run."""
    t = np.asarray(run.out.t) + float(run.scenario.t[0])
    return np.asarray([np.asarray(run.out.activation)[np.argmin(abs(t - x)), 1] for x in times])


def grid(name: str, boost_fit: rp.RiderParams) -> dict[str, rp.RiderParams]:
    """{label: parameter set} of one grid (module docstring)."""
    if name == "pid":
        base = rp.default_params()
        e = base.extensor
        sets = {"default_params()": base}
        for kp, ki, kd in itertools.product((0.5, 1, 2), (0.3, 1), (1, 4, 12)):
            if (kp, ki, kd) != (1, 1, 1):
                sets[f"extensor kp x{kp}, ki x{ki}, kd x{kd}"] = base._replace(
                    extensor=rp.PID(_f(e.kp * kp), _f(e.ki * ki), _f(e.kd * kd)))
        return sets
    b = boost_fit
    if name == "boost":
        sets = {"boost fit": b}
        for boost, a_half in itertools.product((9.44, 20.0, 40.0), (50.0, 80.0, 120.0, 200.0)):
            sets[f"boost {boost:g}, boost_accel {a_half:g}"] = b._replace(
                reflex_boost=_f(boost), boost_accel=_f(a_half))
        return sets
    if name == "chin":
        sets = {"boost fit": b}
        for k, gap, boost in itertools.product((1.0, 0.3, 0.1), (float(b.chin_gap), 0.05, 0.06),
                                               (float(b.reflex_boost), 25.0)):
            sets[f"chin stiffness x{k:g}, gap {1e3 * gap:.1f} mm, boost {boost:.3g}"] = (
                b._replace(chin_stiffness=_f(float(b.chin_stiffness) * k), chin_gap=_f(gap),
                           reflex_boost=_f(boost)))
        return sets
    raise SystemExit(f"--grids: unknown grid {name!r}; choose from {GRIDS}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grids", default=",".join(GRIDS))
    ap.add_argument("--runs", type=int, default=3, help="calibration runs per severity")
    ap.add_argument("--nbdl", type=Path, default=Path("experiments/data/nbdl"))
    ap.add_argument("--model", default="rider")
    ap.add_argument("--boost-fit", type=Path, default=BOOST_FIT)
    ap.add_argument("--out", type=Path)
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    model = load(a.model)
    runs = dynamics.nbdl_runs(a.nbdl, model.dt)
    sel = [r for s in SEVERITIES for r in [r for r in runs if r.severity == s][: a.runs]]
    if not sel:
        raise SystemExit(f"--nbdl {a.nbdl}: no NBDL 8 g / 12 g runs there")
    scens = dynamics.impact_scenarios(model, sel, quick=True)[: len(sel)]
    boost_fit = rp.load(a.boost_fit)
    head = ["grid", "set"] + [f"{s} {q}" for s in SEVERITIES
                              for q in ("peak (deg)", "peak time (ms)",
                                        "extensors at 80 / 120 ms")] + ["ISO pitch"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    meas = {s: [m for m in sel if m.severity == s] for s in SEVERITIES}
    row = ["", "**volunteers (these runs)**"]
    for s in SEVERITIES:
        row += [f"{np.mean([m.head_pitch.max() for m in meas[s]]):.1f}",
                f"{1e3 * np.mean([m.t[np.argmax(m.head_pitch)] for m in meas[s]]):.0f}", ""]
    lines.append("| " + " | ".join(row + [""]) + " |")
    for g in a.grids.split(","):
        res, _ = dynamics.run_batch(model, scens, grid(g, boost_fit), record_every=1)
        for label, rl in res.items():
            ms = [dynamics.nbdl_metrics(run, m) for run, m in zip(rl, sel, strict=True)]
            row = [g, label]
            for s in SEVERITIES:
                mm = [x for x, r in zip(ms, sel, strict=True) if r.severity == s]
                ext = np.mean([extensors_at(run, EXT_TIMES) for run, r in
                               zip(rl, sel, strict=True) if r.severity == s], axis=0)
                row += [f"{np.mean([x['peak_deg'] for x in mm]):.1f}",
                        f"{1e3 * np.mean([x['peak_time_s'] for x in mm]):.0f}",
                        " / ".join(f"{v:.2f}" for v in ext)]
            row.append(f"{np.mean([x['iso18571'] for x in ms]):.3f}")
            lines.append("| " + " | ".join(row) + " |")
            print(lines[-1], flush=True)
    table = "\n".join(lines)
    print(table)
    if a.out:
        a.out.mkdir(parents=True, exist_ok=True)
        (a.out / "table.md").write_text(
            f"Runs: {', '.join(r.name for r in sel)}; model {a.model}; CPU float32.\n\n"
            + table + "\n")
        (a.out / "run.json").write_text(json.dumps(provenance.json_clean({
            "argv": sys.argv, "seconds": time.perf_counter() - t0,
            "commit": provenance.git_commit(), "environment": provenance.environment_info(),
            "runs": [r.name for r in sel], "boost_fit": str(a.boost_fit)}), indent=1))


if __name__ == "__main__":
    main()
