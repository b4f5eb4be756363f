"""Tuned beside Ziegler-Nichols beside the paper: the comparison ``mjx-rider tune`` writes
(``comparison.md`` / ``.json`` / ``.png``): objective, peak deviation from upright and peak
group activation per scenario for each parameter set, next to what the paper reports."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from mjx_rider.model import GROUPS

# What the paper reports for its active model (shared/docs/SCIENCE.md, table "Scenarios and what
# the paper reports", the paper's figures 5-12), as text: it publishes figures, not tables.
PAPER_ACTIVE = {
    "sled": "never more than ~20 deg from vertical; flexors 15-25 % in phase 1; extensors "
            "overshoot then ~15 % during cruise; peak 55 % at braking onset, steady 50 % after "
            "~2 s; T1 rotation < 10 deg; counteracts each change within 1 s; roll stays 0",
    "circle": "max roll < 6 deg within ~2 s, slight inward overshoot, then 0; left rollers "
              "spike to ~20 % in 0.25 s, then rise to a steady ~55 %; right rollers ~0",
    "braking_0.2g": "inverted braking sled (volunteers N=8, aware/unaware); no number for 0.2 g",
    "braking_0.4g": "0.4 g aware, average volunteer: head pitch within +-2 deg; the paper's "
                    "model: up to 6 deg",
}
PAPER_ZN = ("the paper: Ziegler-Nichols gains gave non-physiological reaction times and resonant "
            "oscillation after sudden input changes (SCIENCE.md)")

def metrics_rows(names, ev_result, index: int) -> dict:
    """Per scenario: objective, peak deviations and peak group activation of set ``index``."""
    rows = {}
    mets = ev_result.metrics
    for m, n in enumerate(names):
        peaks = {g: float(mets[f"peak_activation.{g}"][index, m]) for g in GROUPS
                 if f"peak_activation.{g}" in mets}
        g_max = max(peaks, key=lambda g: peaks[g]) if peaks else None
        rows[n] = {
            "objective": float(ev_result.per_scenario[index, m]),
            "peak_tilt_deg": float(mets["peak_tilt_deg"][index, m]),
            "peak_pitch_deg": float(mets["peak_pitch_deg"][index, m]),
            "peak_roll_deg": float(mets["peak_roll_deg"][index, m]),
            "peak_activation": peaks.get(g_max, math.nan) if g_max else math.nan,
            "peak_activation_group": g_max,
            "steady_swing": float(mets["steady_swing"][index, m]) if "steady_swing" in mets
            else math.nan,
            "status": int(ev_result.status[index, m]),
        }
    return rows


def comparison_markdown(comp: dict) -> str:
    def f(x, unit=""):
        return "-" if x is None or not math.isfinite(x) else f"{x:.3g}{unit}"

    w = comp.get("scenario_weights")
    ws = "" if w is None else ", ".join(
        f"{n} {x:.3g}" for n, x in zip(comp["scenarios"], w, strict=True))
    how = {"worst": "the worst over scenarios of objective / ZN's objective, weights",
           "beat": "the mean over scenarios of objective / ZN's objective plus 10 x each "
                   "ratio's excess over 1, weights"}
    mean = "mean over scenarios" if w is None else " ".join(
        [how.get(comp.get("combine"), "scenarios weighted by 1 / ZN's objective, mean weight 1:"),
         ws])
    lines = [
        "# The given parameters (no search: --method rate) vs Ziegler-Nichols"
        if comp["method"] == "rate" else f"# Tuned ({comp['method']}) vs Ziegler-Nichols", "",
        f"Objective: `{comp['objective_text']}` ({mean}: ZN "
        f"{f(comp['overall']['zn'])}, ours {f(comp['overall']['ours'])}). The per-scenario "
        "columns are unweighted.", "",
        f"Paper on ZN: {PAPER_ZN}.", "",
        "| scenario | objective ZN | objective ours | peak dev. ZN (deg) | peak dev. ours (deg) "
        "| peak act. ZN | peak act. ours | steady swing ZN | steady swing ours "
        "| paper (active model) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n, r in comp["scenarios"].items():
        zn, us = r["zn"], r["ours"]

        def act(x):
            if x["peak_activation_group"] is None:
                return "-"
            return f"{x['peak_activation']:.2f} ({x['peak_activation_group']})"

        lines.append(
            f"| {n} | {f(zn['objective'])} | {f(us['objective'])} | {f(zn['peak_tilt_deg'])} | "
            f"{f(us['peak_tilt_deg'])} | {act(zn)} | {act(us)} | "
            f"{f(zn.get('steady_swing', math.nan))} | {f(us.get('steady_swing', math.nan))} | "
            f"{r['paper']} |")
    lines += ["", "Peak deviation: max tilt of the head from upright (sqrt(pitch^2 + roll^2)) "
              "in the objective's window; peak activation: largest group-mean activation "
              "(its group); steady swing: the largest peak to peak of any group or roller "
              "side about its straight line over the last 0.5 s at rest before the event and "
              "of each phase (`mjx-rider validate`'s oscillation rows ask <= 0.05). Status "
              "other than ok marks a failed world (objective inf)."]
    return "\n".join(lines) + "\n"


def plot_comparison(path: Path, names, infos, metrics: dict, labels=("ZN", "tuned")) -> None:
    """Head pitch / roll and group activations per scenario for each parameter set.

    ``metrics``: an evaluator result's metrics with traces (``make_evaluator(traces=True)``),
    sets along axis 0, scenarios along axis 1; ``infos``: the evaluator's scenario infos.
    """
    from mjx_rider.plots import agg
    from mjx_rider.series import COLORS, GROUP_LABELS

    plt = agg()
    n = len(names)
    fig, axes = plt.subplots(2, n, figsize=(4.2 * n + 3.5, 5.6), sharex="col", squeeze=False)
    styles = ("--", "-", ":", "-.")
    for m, (name, info) in enumerate(zip(names, infos, strict=True)):
        k = info.n_rec
        ax_h, ax_a = axes[0, m], axes[1, m]
        for i, lab in enumerate(labels):
            t = info.t0 + np.asarray(metrics["trace.t"][i, m, :k])
            head = np.asarray(metrics["trace.head"][i, m, :k])
            act = np.asarray(metrics["trace.activation"][i, m, :k])
            ls = styles[i % len(styles)]
            ax_h.plot(t, head[:, 0], ls, color=COLORS["pitch"], label=f"pitch, {lab}")
            ax_h.plot(t, head[:, 1], ls, color=COLORS["roll"], label=f"roll, {lab}")
            for j, g in enumerate(GROUPS):
                ax_a.plot(t, act[:, j], ls, color=COLORS[g], lw=1,
                          label=f"{GROUP_LABELS[g]}, {lab}" if m == n - 1 else None)
        ax_h.axhline(0, color="k", lw=0.5)
        ax_h.set_title(name, fontsize=10)
        ax_a.set_ylim(-0.02, 1.02)
        ax_a.set_xlabel("time (s)")
        if m == 0:
            ax_h.set_ylabel("head angle (deg)\npitch + flexion, roll + right")
            ax_a.set_ylabel("activation\nfraction of maximum")
    axes[0, -1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    axes[1, -1].legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    fig.suptitle(" vs ".join(f"{lab} ({styles[i % len(styles)]})"
                             for i, lab in enumerate(labels)), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
