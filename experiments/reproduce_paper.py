"""Reproduce the paper's figures 5 and 7-11 (and 12) with documented gains.

    python experiments/reproduce_paper.py --out experiments/results/paper [--params FILE]

Figures (numbering of the paper):
  5  acceleration felt during the sled test          -> fig05_sled_acceleration.png
  7  active and passive head pitch, sled              -> fig07_sled_pitch.png
  8  muscle activation, sled                          -> fig08_sled_activation.png
  9  circle trajectory, global x and y over time      -> fig09_circle_xy.png
  10 active (and passive) head roll, circle           -> fig10_circle_roll.png
  11 muscle activation, circle (left/right rollers)   -> fig11_circle_activation.png
  12 active head pitch, inverted braking sled 0.2/0.4 g -> fig12_braking_pitch.png
Writes ``numbers.json`` with the figures that experiments/README.md tabulates beside the paper's:
every number is a :mod:`mjx_rider.metrics` metric of the run over a stated window (scenario
time, s), computed from :func:`mjx_rider.simulate.simulate`'s outputs.
Runs on CPU in a few minutes (each scenario is one compiled world, active and passive).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from mjx_rider import metrics, rollout, simulate
from mjx_rider import model as M
from mjx_rider import params as rp
from mjx_rider import scenarios as sc
from mjx_rider.model import GROUPS


def save_figure(path, title, ylabel, lines, size=(7, 3.5), zero_line=False, legend=None):
    """One figure against time (s), written to ``path`` (PNG, 110 dpi).

    ``lines``: ``(x, y, style, label)`` per curve, in drawing order; ``style`` "" is matplotlib's
    default, ``label`` None leaves the curve out of the legend. ``zero_line`` draws a thin black
    line at 0; ``legend`` is the keywords of ``plt.legend`` (None: no legend).
    """
    plt.figure(figsize=size)
    for x, y, style, label in lines:
        args = (x, y, style) if style else (x, y)
        plt.plot(*args, **({} if label is None else {"label": label}))
    if zero_line:
        plt.axhline(0, color="k", lw=0.5)
    plt.xlabel("time (s)")
    plt.ylabel(ylabel)
    if legend is not None:
        plt.legend(**legend)
    plt.title(title)
    plt.tight_layout()
    plt.savefig(path, dpi=110)
    plt.close()


def window_metrics(scen, run, lo: float, hi: float | None = None) -> dict:
    """:func:`mjx_rider.metrics.summary` of ``run`` over scenario times ``[lo, hi)``."""
    out = jax.tree_util.tree_map(jnp.asarray, run.out)
    t0 = float(scen.t[0])
    w = metrics.window(out, lo, t0)
    if hi is not None:
        w = w * (out.t + t0 < hi - metrics.T_TOL)
    return {k: float(v) for k, v in metrics.summary(out, w, t_offset=t0).items()}


def _sim(model, scen, p):
    s = simulate.simulate(model, scen, p, settings=rollout.Settings(), log=print)
    t = scen.t[0] + np.asarray(s.runs["active"].out.t)
    return t, s


def sled(model, p, out: Path) -> dict:
    """Figures 5, 7, 8 and the sled numbers."""
    scen = sc.get("sled", model.dt)
    t, s = _sim(model, scen, p)
    act, pas = s.runs["active"], s.runs["passive"]
    hp_a, hp_p = np.asarray(act.out.head)[:, 0], np.asarray(pas.out.head)[:, 0]
    a_g = np.asarray(act.out.activation)
    save_figure(out / "fig05_sled_acceleration.png", "Fig. 5: sled acceleration",
                "acceleration (m/s^2)", [(scen.t, scen.veh_acc[:, 0], "", None)], size=(6, 3))
    save_figure(out / "fig07_sled_pitch.png", "Fig. 7: head pitch, sled",
                "head pitch (deg, + flexion)",
                [(t, hp_a, "", "active"), (t, hp_p, "--", "passive"),
                 (t, np.asarray(act.out.t1)[:, 0], ":", "T1 (active)")],
                zero_line=True, legend={})
    save_figure(out / "fig08_sled_activation.png", "Fig. 8: muscle activation, sled",
                "activation", [(t, a_g[:, i], "", g) for i, g in enumerate(GROUPS)],
                legend={"ncol": 3, "fontsize": 8})
    pa, pc, pb = (window_metrics(scen, pas, lo, hi) for lo, hi in ((0, 3), (3, 5), (5, 8)))
    ev, c1, cr, br = (window_metrics(scen, act, lo, hi)
                      for lo, hi in ((0, None), (0, 3), (3, 5), (5, 8)))
    return {
        "passive_max_extension_accel_deg": -pa["pitch_min_deg"],
        "passive_max_flexion_deg": max(pc["pitch_max_deg"], pb["pitch_max_deg"]),
        "passive_flexion_braking_end_deg": pb["steady_pitch_deg"],
        "active_max_abs_pitch_deg": ev["peak_pitch_deg"],
        "active_max_abs_roll_deg": ev["peak_roll_deg"],
        "t1_max_abs_pitch_deg": ev["peak_t1_pitch_deg"],
        "flexor_steady_phase1": c1["steady_activation.flexor"],
        "extensor_steady_cruise": cr["steady_activation.extensor"],
        "extensor_peak_braking": br["peak_activation.extensor"],
        "extensor_steady_braking": br["steady_activation.extensor"],
        "status_active": s.summary["active"]["status"],
        "status_passive": s.summary["passive"]["status"],
        "windows_s": {"acceleration": [0, 3], "cruise": [3, 5], "braking": [5, 8],
                      "steady": "the last 0.5 s of each window"},
    }


def circle(model, p, out: Path) -> dict:
    """Figures 9, 10, 11 and the circle numbers."""
    scen = sc.get("circle", model.dt)
    t, s = _sim(model, scen, p)
    act, pas = s.runs["active"], s.runs["passive"]
    r_a, r_p = np.asarray(act.out.head)[:, 1], np.asarray(pas.out.head)[:, 1]
    side = np.asarray(act.out.activation_side)
    save_figure(out / "fig09_circle_xy.png", "Fig. 9: circle, global X and Y", "position (m)",
                [(scen.t, scen.veh_pos[:, 0], "", "X"), (scen.t, scen.veh_pos[:, 1], "", "Y")],
                size=(6, 3), legend={})
    save_figure(out / "fig10_circle_roll.png", "Fig. 10: head roll, circle",
                "head roll (deg, + right)", [(t, r_a, "", "active"), (t, r_p, "--", "passive")],
                zero_line=True, legend={})
    save_figure(out / "fig11_circle_activation.png", "Fig. 11: roller activation, circle",
                "activation", [(t, side[:, 0], "", "rollers left"),
                               (t, side[:, 1], "", "rollers right")], legend={})
    ev, onset, late = (window_metrics(scen, act, lo, hi) for lo, hi in
                       ((0, None), (0, 0.25), (6, None)))
    plate = window_metrics(scen, pas, 6, None)
    return {
        "passive_roll_steady_deg": plate["steady_roll_deg"],
        "active_max_abs_roll_deg": ev["peak_roll_deg"],
        "active_roll_end_deg": late["steady_roll_deg"],
        "left_rollers_peak_first_0.25s": onset["peak_activation.roll_left"],
        "left_rollers_steady": late["steady_activation.roll_left"],
        "right_rollers_steady": late["steady_activation.roll_right"],
        "status_active": s.summary["active"]["status"],
        "status_passive": s.summary["passive"]["status"],
    }


def braking(model, p, out: Path) -> dict:
    """Figure 12 and the braking numbers (deviation from the pre-braking posture)."""
    lines, numbers = [], {}
    for name in ("braking_0.2g", "braking_0.4g"):
        scen = sc.get(name, model.dt)
        t, s = _sim(model, scen, p)
        act, pas = s.runs["active"], s.runs["passive"]
        hp = np.asarray(act.out.head)[:, 0]
        lines += [(t, hp, "", f"{name} active"),
                  (t, np.asarray(pas.out.head)[:, 0], "--", f"{name} passive")]
        ev, pev = window_metrics(scen, act, 0), window_metrics(scen, pas, 0)
        pre = float(hp[t < 0][-1])  # the settled posture before the event
        numbers[name] = {
            "active_max_abs_pitch_deg": max(ev["pitch_max_deg"] - pre, pre - ev["pitch_min_deg"]),
            "passive_max_pitch_deg": pev["pitch_max_deg"],
            "status_active": s.summary["active"]["status"],
        }
    save_figure(out / "fig12_braking_pitch.png", "Fig. 12: head pitch, inverted braking sled",
                "head pitch (deg, + flexion)", lines, zero_line=True, legend={"fontsize": 8})
    return numbers


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="experiments/results/paper")
    ap.add_argument("--params", default=None, help="parameter JSON (default: default_params)")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    model = M.load()
    p = rp.load(a.params) if a.params else rp.default_params()
    t_start = time.perf_counter()
    numbers = {"params": rp.to_dict(p), "timestep_s": model.dt,
               "sled": sled(model, p, out), "circle": circle(model, p, out),
               **braking(model, p, out)}
    numbers["wall_time_s"] = round(time.perf_counter() - t_start, 1)
    numbers["device"] = str(jax.devices()[0])
    (out / "numbers.json").write_text(json.dumps(numbers, indent=1) + "\n")
    print(json.dumps({k: v for k, v in numbers.items() if k != "params"}, indent=1))


if __name__ == "__main__":
    main()
