"""The validation table (Markdown + JSON) and its figures."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mjx_rider.provenance import json_clean
from mjx_rider.validation import targets as T
from mjx_rider.validation.cases import Row
from mjx_rider.validation.statics import second_order_release


def _fmt(v) -> str:
    if isinstance(v, str):
        return v
    return f"{v:.3g}" if abs(v) < 10 else f"{v:.1f}"


def markdown(rows: list[Row], header: str) -> str:
    lines = [header, "", "| case | quantity | params | model | target | rating | pass | source |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        mark = "-" if r.passed is None else ("PASS" if r.passed else "FAIL")
        lines.append(f"| {r.case} | {r.quantity} | {r.params} | {_fmt(r.value)} | {r.target} | "
                     f"{r.rating} | {mark} | {r.source} |")
    rated = [r for r in rows if r.passed is not None]
    lines += ["", f"{sum(r.passed for r in rated)} of {len(rated)} rated rows pass."]
    return "\n".join(lines)


def nbdl_markdown(per_run: dict) -> str:
    lines = ["Head pitch as its change from sled onset, as the measured curves (zeroed there); "
             "the model's absolute pitch at onset beside it.", "",
             "| run | params | pitch at onset (deg) | peak (deg) | at (ms) | volunteer peak (deg) "
             "| at (ms) | ISO/TS 18571 | RMS (deg) |", "|---|---|---|---|---|---|---|---|---|"]
    for (name, label), r in per_run.items():
        lines.append(f"| {name} | {label} | {r['onset_pitch_deg']:.1f} | {r['peak_deg']:.1f} | "
                     f"{1e3 * r['peak_time_s']:.0f} | "
                     f"{r['measured_peak_deg']:.1f} | {1e3 * r['measured_peak_time_s']:.0f} | "
                     f"{r['iso18571']:.3f} | {r['rms_deg']:.1f} |")
    return "\n".join(lines)


def write_json(path: Path, rows: list[Row], details: dict, meta: dict) -> None:
    doc = {"meta": meta, "rows": [r._asdict() for r in rows], "details": details}
    path.write_text(json.dumps(json_clean(doc), indent=1) + "\n")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_statics(out: Path, strength: dict, rom: dict, yaw: dict) -> list[str]:
    plt = _plt()
    files = []
    fig, ax = plt.subplots(figsize=(7, 3.8))
    keys = list(T.STRENGTH)
    x = np.arange(len(keys))
    mean = [0.5 * (T.STRENGTH[k].lo + T.STRENGTH[k].hi) for k in keys]
    sd = [0.5 * (T.STRENGTH[k].hi - T.STRENGTH[k].lo) for k in keys]
    ax.bar(x - 0.2, [strength["moment"]["principal"][k] for k in keys], 0.4,
           label="model: pure moment, every joint in equilibrium")
    ax.errorbar(x + 0.2, mean, sd, fmt="o", color="k", capsize=4, label="Fice et al. 2014")
    for ref, mk in (("force_c7_t1", "^"), ("force_occipital_condyles", "v")):
        ax.plot(x - 0.2, [strength[ref]["principal"][k] for k in keys], mk, color="tab:orange",
                label=f"model: force at head COM, about {ref[6:].replace('_', ' ')}")
    ax.set_xticks(x, [k.replace("_", " ") for k in keys])
    ax.set_ylabel("max isometric moment (N m)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "strength.png", dpi=110)
    plt.close(fig)
    files.append("strength.png")

    fig, axs = plt.subplots(1, 3, figsize=(13, 3.8))
    for ax, (axis, (pos, neg)) in zip(axs, (("flexion_extension", ("flexion", "extension")),
                                           ("lateral", ("lateral_right", "lateral_left")),
                                           ("axial", ("axial_left", "axial_right")))):
        for side in (pos, neg):
            a, m = rom["paths"][side]
            ax.plot(a, m, "k-", lw=2)
        tgt = T.ROM[axis]
        for sg in (1, -1):
            ax.axvspan(sg * tgt.lo / 2, sg * tgt.hi / 2, color="tab:green", alpha=0.15)
            ax.axhline(sg * T.ROM_MOMENT, color="tab:orange", ls="--", lw=1)
        ax.set_title(f"{axis.replace('_', '-')}: arc {rom['arcs'][axis]:.1f} deg "
                     f"(Ferrario {tgt.text})", fontsize=9)
        ax.set_xlabel("head angle re T1 (deg)")
        ax.set_ylabel("moment on the head (N m)")
    axs[0].text(0.02, 0.95, "green: Ferrario 2002 half-arcs +- day-to-day\n"
                "orange: McGill 1994 10 N m", transform=axs[0].transAxes, fontsize=7, va="top")
    fig.tight_layout()
    fig.savefig(out / "passive_rom.png", dpi=110)
    plt.close(fig)
    files.append("passive_rom.png")

    from mjx_rider import passive_statics as ps

    fn, zeta = ps.second_order_from_peak(T.PENG_DB, T.PENG_HZ)
    fig, axs = plt.subplots(1, 2, figsize=(11, 3.8))
    f = np.asarray(yaw["freqs"])
    axs[0].semilogx(f, yaw["gain_db"], "k-", lw=2, label="model (linearised, torso locked)")
    axs[0].semilogx(f, 20 * np.log10(ps.transmissibility(f, fn, zeta)), "--", color="tab:red",
                    label=f"Peng et al. 1996: 2nd order, {T.PENG_DB} dB at {T.PENG_HZ} Hz")
    axs[0].set_xlabel("trunk yaw frequency (Hz)")
    axs[0].set_ylabel("|head / trunk yaw| (dB)")
    axs[0].legend(fontsize=7)
    t = np.asarray(yaw["release_t"])
    axs[1].plot(t, yaw["release_yaw_deg"], "k-", lw=2, label="model (native MuJoCo)")
    axs[1].plot(t, second_order_release(t, yaw["release_yaw_deg"][0], fn, zeta), "--",
                color="tab:red", label=f"Peng's system (fn {fn:.2f} Hz, zeta {zeta:.3f})")
    axs[1].set_xlabel("time (s)")
    axs[1].set_ylabel("head yaw re trunk (deg)")
    axs[1].set_title("released from a displacement along the yaw mode", fontsize=9)
    axs[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "passive_yaw_response.png", dpi=110)
    plt.close(fig)
    files.append("passive_yaw_response.png")
    return files


# the NBDL figures' parameter sets (validation._parameter_sets)
COLORS = {"default": "tab:blue", "passive": "tab:red", "fitted": "tab:purple"}
LEGEND = {"default": "model, active (validate's parameters)", "passive": "model, passive",
          "fitted": "model, the NBDL fit's own reflex"}


def plot_nbdl(out: Path, per_run: dict) -> list[str]:
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(12, 4), sharey=True)
    for ax, sev in zip(axs, ("8g", "12g")):
        seen = set()
        for (_, label), r in per_run.items():
            if r["severity"] != sev:
                continue
            t = 1e3 * np.asarray(r["t"])
            if "volunteers" not in seen:
                ax.plot(t, r["measured_pitch"], color="0.5", lw=0.8, label="volunteers")
                seen.add("volunteers")
            elif label == "default":
                ax.plot(t, r["measured_pitch"], color="0.5", lw=0.8)
            lab = None if label in seen else LEGEND.get(label, f"model, {label}")
            seen.add(label)
            ax.plot(t, r["model_pitch"], color=COLORS.get(label, "k"), lw=0.8, label=lab)
        pk, tm = T.NBDL_PEAK[sev]
        ax.add_patch(plt.Rectangle((1e3 * tm.lo, pk.lo), 1e3 * (tm.hi - tm.lo), pk.hi - pk.lo,
                                   color="tab:green", alpha=0.25, label="volunteers' peaks"))
        ax.set_title(f"NBDL {sev} frontal", fontsize=10)
        ax.set_xlabel("time after sled onset (ms)")
        ax.legend(fontsize=7)
    axs[0].set_ylabel("head pitch change from onset (deg), + flexion")
    fig.tight_layout()
    fig.savefig(out / "nbdl_head_pitch.png", dpi=110)
    plt.close(fig)
    files = ["nbdl_head_pitch.png"]
    if all("model_x_mm" in r for r in per_run.values()):
        files.append(_plot_nbdl_displacement(out, per_run))
    return files


def _plot_nbdl_displacement(out: Path, per_run: dict) -> str:
    """Head displacement relative to T1 (x, z) of every NBDL run, model against volunteer."""
    plt = _plt()
    fig, axs = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    for j, sev in enumerate(("8g", "12g")):
        for i, ch in enumerate(("x", "z")):
            ax, seen = axs[i, j], set()
            for (_, label), r in per_run.items():
                if r["severity"] != sev:
                    continue
                t = 1e3 * np.asarray(r["t"])
                if label == "default":
                    ax.plot(t, r[f"measured_{ch}_mm"], color="0.5", lw=0.8,
                            label=None if "volunteers" in seen else "volunteers")
                    seen.add("volunteers")
                lab = None if label in seen else LEGEND.get(label, f"model, {label}")
                seen.add(label)
                ax.plot(t, r[f"model_{ch}_mm"], color=COLORS.get(label, "k"), lw=0.8, label=lab)
            ax.set_title(f"NBDL {sev}: head - T1, {ch} (mm, {'forward' if ch == 'x' else 'up'})",
                         fontsize=10)
            ax.grid(alpha=0.3)
            if i == 1:
                ax.set_xlabel("time after sled onset (ms)")
    axs[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "nbdl_head_displacement.png", dpi=110)
    plt.close(fig)
    return "nbdl_head_displacement.png"


def plot_runs(out: Path, runs: dict, name: str, title: str) -> list[str]:
    """Head pitch and roll of every scenario of ``runs`` ({label: [Run]}), one panel each."""
    plt = _plt()
    first = next(iter(runs.values()))
    n = len(first)
    fig, axs = plt.subplots(1, n, figsize=(3.2 * n, 3.4), squeeze=False)
    for j in range(n):
        ax = axs[0, j]
        for label, rs in runs.items():
            r = rs[j]
            t = np.asarray(r.out.t) + float(r.scenario.t[0])
            ls = "-" if label == "default" else "--"
            ax.plot(t, r.out.head[:, 0], ls, color="black", lw=1, label=f"pitch, {label}")
            ax.plot(t, r.out.head[:, 1], ls, color="tab:orange", lw=1, label=f"roll, {label}")
        ax.set_title(f"{first[j].scenario.name} (status {[rs[j].status for rs in runs.values()]})",
                     fontsize=8)
        ax.set_xlabel("time (s)")
    axs[0, 0].set_ylabel("head angle (deg)")
    axs[0, 0].legend(fontsize=6)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(out / name, dpi=100)
    plt.close(fig)
    return [name]
