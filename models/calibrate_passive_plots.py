"""The figures of ``models/calibrate_passive.py`` (``--out``; not drawn with ``--quick``): the
segment data, the lumped joints' curves, the whole neck's moment-angle curves with the ROM targets
and the native-MuJoCo step responses."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from calibrate_passive_steps import FERRARIO, M_GRID, M_ROM, arc, level_curves

from mjx_rider import passive
from mjx_rider.model import NECK_DOFS


def plots(out: Path, rows, series, neck, p, step):
    """Draw the four figures into ``out``: ``segments.png``, ``lumped_joints.png``,
    ``whole_neck.png``, ``step_response.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    _segments(plt, out, rows)
    _lumped_joints(plt, out, series, neck, p)
    _whole_neck(plt, out, neck, p)
    _step_responses(plt, out, step)


def _segments(plt, out: Path, rows):
    """1. The per-level data (Nightingale et al. 2002/2007) and their medians."""
    levels = ("C0C2", "C3C4", "C4C5", "C5C6", "C6C7", "C7T1")
    fig, axs = plt.subplots(2, 3, figsize=(12, 7), sharey=True)
    for ax, lv in zip(axs.ravel(), levels):
        for dr, col in (("flexion", "tab:blue"), ("extension", "tab:red")):
            sgn = 1 if dr == "flexion" else -1
            for r in rows:
                if r["level"] == lv and r["direction"] == dr:
                    y = [float(r[f"rot_{m:.1f}"]) if r[f"rot_{m:.1f}"] else np.nan for m in M_GRID]
                    ls = "-" if r["sex"] == "m" else ":"
                    ax.plot(sgn * np.array(y), sgn * M_GRID, ls, color=col, alpha=0.3, lw=0.8)
            med = np.nanmedian(level_curves(rows, lv, dr), 0)
            ax.plot(sgn * med, sgn * M_GRID, "o-", color=col, lw=2, label=f"{dr} median")
        ax.set_title(f"{lv} (solid male 2007, dotted female 2002)", fontsize=9)
        ax.axhline(0, color="k", lw=0.5)
        ax.axvline(0, color="k", lw=0.5)
        ax.set_xlabel("rotation (deg)")
    axs[0, 0].set_ylabel("moment (N m)")
    axs[1, 0].set_ylabel("moment (N m)")
    axs[0, 0].legend(fontsize=8)
    fig.suptitle("Nightingale et al. 2002/2007 segment flexibility (source data)")
    fig.tight_layout()
    fig.savefig(out / "segments.png", dpi=120)
    plt.close(fig)


def _lumped_joints(plt, out: Path, series, neck, p):
    """2. Lumped joints: the series of the level medians vs the calibrated curve."""
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, joint, di in (
        (axs[0], "lower", NECK_DOFS.index("neck_pitch")),
        (axs[1], "upper", NECK_DOFS.index("head_pitch")),
    ):
        qq = np.linspace(-1.3, 1.4, 400)
        q6 = np.zeros((400, 6))
        q6[:, di] = qq
        mm = np.asarray(jax.vmap(lambda q: passive.elastic_moment(q, p))(jnp.asarray(q6)))[:, di]
        ax.plot(np.rad2deg(qq), mm, "k-", lw=2, label="model (mjx_rider.passive)")
        for dr, sg, col in (("flexion", 1, "tab:blue"), ("extension", -1, "tab:red")):
            th = series[(joint, dr)][0]
            ax.plot(sg * th, sg * M_GRID, "o", color=col, ms=7, label=f"{dr}: levels in series")
            meds = series[(joint, dr)][1]
            if joint == "lower":  # HYOID-coupled (energy-equivalent) curve from the same medians
                lr = neck.meta["joints"]["neck_pitch"]["level_ratios"]
                name = {
                    "spine-cerv7": "C7T1",
                    "cerv7-cerv6": "C6C7",
                    "cerv6-cerv5": "C5C6",
                    "cerv5-cerv4": "C4C5",
                    "cerv4-cerv3": "C3C4",
                    "cerv3-cerv2": "C2C3",
                }
                qs = np.linspace(0, np.deg2rad(th[-1]) * 1.6, 80)
                mc = []
                for q in qs:
                    tot = 0.0
                    for lvn, rho in lr.items():
                        curve = np.concatenate([[0.0], meds[name[lvn]]])
                        mgrid = np.concatenate([[0.0], M_GRID])
                        ang = np.rad2deg(rho * q)
                        tot += rho * (np.interp(ang, curve, mgrid) if ang <= curve[-1] else np.nan)
                    mc.append(tot)
                ax.plot(
                    sg * np.rad2deg(qs),
                    sg * np.array(mc),
                    "--",
                    color=col,
                    alpha=0.7,
                    label=f"{dr}: levels coupled in HYOID's ratios",
                )
        ax.set_ylim(-8, 8)
        ax.axhline(0, color="k", lw=0.5)
        ax.axvline(0, color="k", lw=0.5)
        ax.set_title(
            f"{'lower (T1..C2)' if joint == 'lower' else 'upper (C2..skull)'} lumped joint, pitch"
        )
        ax.set_xlabel("joint angle (deg), + flexion")
        ax.set_ylabel("elastic moment (N m)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "lumped_joints.png", dpi=120)
    plt.close(fig)


def _whole_neck(plt, out: Path, neck, p):
    """3. Whole neck (joints + muscle parallel elastic) vs head angle, with the ROM targets."""
    fig, axs = plt.subplots(1, 3, figsize=(14, 4.3))
    for ax, key, comp, lab in (
        (axs[0], "flexion_extension", 0, "head pitch re T1 (deg), + flexion"),
        (axs[1], "lateral", 1, "head roll re T1 (deg), + right"),
        (axs[2], "axial", 2, "head yaw re T1 (deg), + left"),
    ):
        _, _, a, b = arc(neck, p, key, m_rom=12.0, steps=48)
        for path, sg in ((a, 1), (b, -1)):
            x = [pt["angles"][comp] for pt in path]
            lab1 = "whole neck (joints + muscle parallel elastic)" if sg == 1 else None
            ax.plot(x, [sg * pt["M"] for pt in path], "k-", lw=2, label=lab1)
        # joints only (no muscle parallel elastic)
        _, _, a0, b0 = arc(neck, p, key, m_rom=12.0, steps=48, pe_scale=0.0)
        for path, sg in ((a0, 1), (b0, -1)):
            x = [pt["angles"][comp] for pt in path]
            lab0 = "lumped joints only" if sg == 1 else None
            ax.plot(x, [sg * pt["M"] for pt in path], "k--", lw=1, label=lab0)
        tgt, tol = FERRARIO[key]
        for sg in (1, -1):
            ax.axvspan(sg * (tgt - tol) / 2, sg * (tgt + tol) / 2, color="tab:green", alpha=0.15)
            ax.axhline(sg * M_ROM, color="tab:orange", lw=1, ls="--")
        ax.set_title(f"whole neck: {key.replace('_', '-')}; Ferrario arc {tgt:.0f}+-{tol:.0f}")
        ax.set_xlabel(lab)
        ax.set_ylabel("moment on the head (N m)")
        ax.axhline(0, color="k", lw=0.5)
        ax.axvline(0, color="k", lw=0.5)
    axs[0].legend(fontsize=7, loc="lower right")
    axs[0].text(
        0.02,
        0.95,
        "green: Ferrario 2002 half-arcs +- day-to-day\norange: McGill 1994 10 N m",
        transform=axs[0].transAxes,
        fontsize=7,
        va="top",
    )
    fig.tight_layout()
    fig.savefig(out / "whole_neck.png", dpi=120)
    plt.close(fig)


def _step_responses(plt, out: Path, step):
    """4. The native-MuJoCo step responses."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for name, (t, x) in step.items():
        ax.plot(t, np.rad2deg(x - x[-1]), label=name)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("angle - final (deg)")
    ax.set_title("passive head released from a 1 deg perturbation (native MuJoCo)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "step_response.png", dpi=120)
    plt.close(fig)
