"""Head translation relative to T1 against head rotation in the NBDL calibration runs, model
against volunteers (issue 10: the model's head turns 13-14 ms early; ``rise_rate.py``).

The volunteers' head displacement relative to T1 is the source's head x / z displacement minus
its T1 x / z displacement (``experiments/data/nbdl/displacement/``, written by
``t1_displacement.py`` from the same ARCGen files as the trial CSVs; both in the source's frame,
mm), on the model's 1 ms time base (``validation.dynamics.nbdl_runs``). The model's is its head
centre of mass relative to the ``t1`` site, in the world frame (x forward, z up), from sled
onset (``validation.dynamics.head_rel_t1``); ``mjx-rider validate`` rates the same. Each set's
means over the 10 runs of each severity: a table of both at fixed times, the time each reaches
20 and 50 mm of forward translation with the head's rotation at that moment, and a figure. With
``--out``, also the ISO/TS 18571 rating of each run's three channels (x, z relative to T1, head
pitch; over the volunteer's 0-299 ms, on the model's 1 ms samples) with its phase shift (ms, + =
the model lags), per run (``iso_per_run.csv``) and as means over the fitted and the held-out
runs of the adopted NBDL fit (``--fit-result``: a ``mjx-rider fit`` result whose
``trials[].role`` names them).

    python experiments/nbdl_fit/head_translation.py [--nbdl experiments/data/nbdl] [--out DIR]
        [--fit-result FIT_RESULT.json]   (default: the adopted fit's, FIT below)
        [--model FILE.xml] [--params LABEL=FILE.json ...]

Float64 on the CPU, 1 ms records; the 8 g and 12 g calibration runs (the 15 g runs are not
read)."""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import jax.numpy as jnp  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mjx_rider import params as rp  # noqa: E402
from mjx_rider import provenance  # noqa: E402
from mjx_rider.iso18571 import iso18571  # noqa: E402
from mjx_rider.model import load  # noqa: E402
from mjx_rider.validation import dynamics  # noqa: E402

FIT = Path("experiments/results/nbdl_fit/cpu_cmaes_12x25_chin_peak_lead2_onset/result.json")
CHANNELS = ("x", "z", "pitch")
_ISO = jax.jit(iso18571)
TIMES_MS = (60, 80, 90, 100, 110, 120, 140, 160, 180, 200)
LEVELS_MM = (20.0, 50.0)
SEVERITIES = ("8g", "12g")


def volunteer_series(runs) -> dict:
    """{run name: (t s, head - T1 x mm, head - T1 z mm, head pitch deg)} on the model's time
    base (``dynamics.nbdl_runs``' ``head_rel_t1``, from the folder's ``displacement/``)."""
    missing = [r.name for r in runs if r.head_rel_t1 is None]
    if missing:
        raise SystemExit(f"no T1 displacement for {missing}: the runs' folder needs "
                         "displacement/ (python experiments/nbdl_fit/t1_displacement.py)")
    return {r.name: (r.t, r.head_rel_t1[:, 0], r.head_rel_t1[:, 1], r.head_pitch) for r in runs}


def model_series(model, runs, params) -> dict:
    """{set label: {run name: (t s, x mm, z mm, pitch deg)}}: head COM relative to the ``t1``
    site (world frame; ``dynamics.head_rel_t1``, native kinematics on the recorded states) and
    head pitch, changes from sled onset."""
    scens = dynamics.impact_scenarios(model, runs, quick=True)[: len(runs)]
    worlds, _ = dynamics.run_batch(model, scens, params, record_every=1, record_state=True)
    res = {}
    for label, ws in worlds.items():
        res[label] = {}
        for r, w in zip(runs, ws):
            if w.status != 0:
                raise SystemExit(f"{label}: {r.name} did not end ok (status {int(w.status)})")
            out = w.out
            pitch = out.head[:, 0]
            n0 = round(-float(w.scenario.t[0]) / float(out.t[1] - out.t[0]))
            rel = dynamics.head_rel_t1(model, out.qpos[n0:])
            rel = rel - rel[0]
            t = out.t[n0:] - out.t[n0]
            res[label][r.name] = (t, rel[:, 0], rel[:, 1], pitch[n0:] - pitch[n0])
    return res


def first_reach(t, x, level):
    k = np.nonzero(x >= level)[0]
    if len(k) == 0 or k[0] == 0:
        return np.nan
    i = k[0]
    return t[i - 1] + (level - x[i - 1]) / (x[i] - x[i - 1]) * (t[i] - t[i - 1])


def summary(series: dict, names: list[str]):
    """(values at TIMES_MS: (n_times, 3) means of x, z, pitch; per level: (mean time s,
    mean pitch deg at that time))."""
    at = np.array([[np.mean([np.interp(tm / 1e3, series[nm][0], series[nm][k + 1])
                             for nm in names]) for k in range(3)] for tm in TIMES_MS])
    reach = []
    for lv in LEVELS_MM:
        ts = [first_reach(series[nm][0], series[nm][1], lv) for nm in names]
        ps = [np.interp(tt, series[nm][0], series[nm][3]) for tt, nm in zip(ts, names)]
        reach.append((np.nanmean(ts), np.nanmean(ps)))
    return at, reach


def iso_per_run(vol, mod, runs, roles: dict) -> list[dict]:
    """Per set and run: ISO/TS 18571 overall rating and phase shift (ms) of x, z and pitch."""
    rows = []
    for label, ser in mod.items():
        for r in runs:
            t, tv = ser[r.name][0], vol[r.name][0]
            span = t <= tv[-1] + 1e-9
            row = {"set": label, "run": r.name, "severity": r.severity,
                   "role": roles.get(r.name, "-")}
            for k, ch in enumerate(CHANNELS):
                ref = np.interp(t[span], tv, vol[r.name][k + 1])
                sc = _ISO(jnp.asarray(ser[r.name][k + 1][span]), jnp.asarray(ref))
                row[f"iso_{ch}"] = float(sc.overall)
                row[f"shift_{ch}_ms"] = 1e3 * float(sc.shift) * float(t[1] - t[0])
            rows.append(row)
    return rows


def iso_table(rows: list[dict]) -> str:
    head = ("| set | severity | runs | ISO x | ISO z | ISO pitch | phase shift x / z / pitch "
            "(ms, + = model lags) |")
    out = [head, "|---|---|---|---|---|---|---|"]
    for label in dict.fromkeys(r["set"] for r in rows):
        for sev in SEVERITIES:
            for role in ("fit", "holdout", "all"):
                sel = [r for r in rows if r["set"] == label and r["severity"] == sev
                       and (role == "all" or r["role"] == role)]
                if not sel:
                    continue
                m = {k: np.mean([r[k] for r in sel]) for k in sel[0]
                     if k.startswith(("iso", "shift"))}
                out.append(f"| {label} | {sev} ({role}) | {len(sel)} | {m['iso_x']:.3f} | "
                           f"{m['iso_z']:.3f} | {m['iso_pitch']:.3f} | {m['shift_x_ms']:+.1f} / "
                           f"{m['shift_z_ms']:+.1f} / {m['shift_pitch_ms']:+.1f} |")
    return "\n".join(out)


def plot(vol, mod, runs, path: Path):
    fig, axs = plt.subplots(2, 3, figsize=(13, 7), sharex=True)
    titles = ("head - T1, x (mm, forward)", "head - T1, z (mm, up)", "head pitch (deg)")
    for i, sev in enumerate(SEVERITIES):
        names = [r.name for r in runs if r.severity == sev]
        for k in range(3):
            ax = axs[i, k]
            tv = vol[names[0]][0]
            v = np.array([np.interp(tv, vol[nm][0], vol[nm][k + 1]) for nm in names])
            ax.fill_between(1e3 * tv, v.min(0), v.max(0), color="0.85", label="volunteers (range)")
            ax.plot(1e3 * tv, v.mean(0), "k", lw=2, label="volunteers (mean)")
            for (label, ser), c in zip(mod.items(), ("C0", "C3")):
                tm = ser[names[0]][0]
                m = np.array([np.interp(tm, ser[nm][0], ser[nm][k + 1]) for nm in names])
                ax.plot(1e3 * tm, m.mean(0), c, label=f"model, {label}")
            ax.set_title(f"NBDL {sev}: {titles[k]}", fontsize=10)
            ax.set_xlim(0, 250)
            ax.grid(alpha=0.3)
            if i == 1:
                ax.set_xlabel("time from sled onset (ms)")
    axs[0, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--nbdl", type=Path, default=Path("experiments/data/nbdl"))
    ap.add_argument("--out", type=Path, help="write table.md, head_translation.png, run.json, "
                    "iso_per_run.csv")
    ap.add_argument("--fit-result", type=Path, default=FIT,
                    help="mjx-rider fit result naming the fitted / held-out runs")
    ap.add_argument("--params", action="append", default=[], metavar="LABEL=FILE.json",
                    help="parameter sets to show instead of default_params() and "
                         "passive_params() (a params file or a fit / tune result; repeatable)")
    ap.add_argument("--model", default="rider", help="rider model: a name or an MJCF file")
    a = ap.parse_args(argv)
    t_start = time.perf_counter()
    model = load(a.model)
    runs = dynamics.nbdl_runs(a.nbdl, model.dt)
    if any("15g" in r.name for r in runs):
        raise SystemExit("head_translation.py reads only the 8 g and 12 g calibration runs")
    vol = volunteer_series(runs)
    sets = {"default_params()": rp.default_params(), "passive_params()": rp.passive_params()}
    if a.params:
        sets = rp.load_named(a.params)
    mod = model_series(model, runs, sets)
    lines = ["| set | severity | " + " | ".join(f"{t} ms" for t in TIMES_MS) + " |",
             "|---|---|" + "---|" * len(TIMES_MS)]
    reach_lines = ["| set | severity | " + " | ".join(
        f"x reaches {lv:g} mm at (ms) | head pitch then (deg)" for lv in LEVELS_MM) + " |",
        "|---|---|" + "---|" * (2 * len(LEVELS_MM))]
    for sev in SEVERITIES:
        names = [r.name for r in runs if r.severity == sev]
        for label, ser in [("volunteers (NBDL)", vol)] + list(mod.items()):
            at, reach = summary(ser, names)
            cells = [f"{x:.0f} / {z:.0f} / {p:.1f}" for x, z, p in at]
            lines.append(f"| {label} | {sev} | " + " | ".join(cells) + " |")
            reach_lines.append(f"| {label} | {sev} | " + " | ".join(
                f"{1e3 * tt:.0f} | {pp:.1f}" for tt, pp in reach) + " |")
    table = ("Head centre of mass relative to T1, x / z (mm) / head pitch (deg), changes from "
             "sled onset, means over the runs of each severity:\n\n" + "\n".join(lines) +
             "\n\nWhen the head has moved 20 and 50 mm forward of T1, and how far it has turned "
             "by then:\n\n" + "\n".join(reach_lines) + "\n")
    print(table)
    secs = time.perf_counter() - t_start
    print(f"({secs:.0f} s, float64, {jax.devices()[0].platform})")
    if a.out:
        roles = {}
        if a.fit_result.exists():
            roles = {t["name"]: t["role"] for t in json.loads(a.fit_result.read_text())["trials"]}
        rows = iso_per_run(vol, mod, runs, roles)
        iso = iso_table(rows)
        print("\n" + iso)
        table += ("\nISO/TS 18571 of each channel against the volunteers (0-299 ms), means; fitted "
                  f"and held-out runs as in {a.fit_result}:\n\n" + iso + "\n")
        a.out.mkdir(parents=True, exist_ok=True)
        with (a.out / "iso_per_run.csv").open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        (a.out / "table.md").write_text(table)
        plot(vol, mod, runs, a.out / "head_translation.png")
        (a.out / "run.json").write_text(json.dumps(provenance.json_clean({
            "argv": sys.argv, "seconds": secs, "environment": provenance.environment_info(),
            "commit": provenance.git_commit(), "runs": [r.name for r in runs],
            "fit_result": str(a.fit_result)}), indent=1) + "\n")


if __name__ == "__main__":
    main()
