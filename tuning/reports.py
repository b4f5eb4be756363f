"""What a fit reports: per trial (fitted or held out) the RMS and ISO/TS 18571 rating per
measured channel and a plot, per set their means, and the fitted parameters with their
uncertainty (:class:`FitReport`; ``to_dict`` is the run's ``result.json``, ``table`` its
``report.md``)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import jax.numpy as jnp
import numpy as np

from mjx_rider import metrics
from mjx_rider.params import RiderParams
from mjx_rider.params import to_dict as params_to_dict
from mjx_rider.provenance import json_clean
from tuning.prepare import CHANNELS, MEASURED_COLUMNS, PreparedTrial, simulated
from tuning.spec import ParamSpec


@dataclasses.dataclass
class TrialReport:
    name: str
    role: str  # "fit" or "holdout"
    input_kind: str
    channels: tuple[str, ...]
    rms_deg: dict[str, float]  # per measured channel, and "all" (over the measured channels)
    iso: dict[str, float]  # ISO/TS 18571 overall rating per measured channel
    status: str
    n_samples: int
    plot: str | None = None
    # the head's tilt from upright (deg) at the trial's first sample (metrics.onset_tilt): with
    # relative angles the RMS and ISO cannot see a head that starts bent
    onset_tilt_deg: float | None = None
    # the largest group activation at that sample (metrics.held_at_onset): a fit must not meet
    # its trials braced (seated volunteers rest at a few %: metrics.REST_CAP)
    onset_activation: float | None = None
    # per measured channel, the flexion (largest-magnitude) peak of the simulation and of the
    # measurement, signed (deg), and its time on the trial's clock (s): metrics.peak_index, the
    # sample tracking_peak_time reads
    peaks: dict[str, dict[str, float]] | None = None


@dataclasses.dataclass
class FitReport:
    """Outcome of :func:`tuning.fit.fit`; ``to_dict`` is what ``result.json`` holds."""

    method: str
    params: RiderParams
    names: tuple[str, ...]
    values: np.ndarray  # fitted free parameters (parameter units)
    std: np.ndarray  # their standard deviations (delta method), NaN if not computed
    z: np.ndarray
    z_std: np.ndarray
    loss: float  # the optimiser's best loss: mean over fit trials of the RMS error (deg)
    trials: list[TrialReport]
    summary: dict[str, dict[str, float]]
    uncertainty: dict[str, Any]
    history: list[dict]
    timings: dict[str, float]
    spec: ParamSpec
    config: dict
    result_path: Path | None = None

    def trial(self, name: str) -> TrialReport:
        for t in self.trials:
            if t.name == name:
                return t
        raise KeyError(name)

    def free(self) -> dict[str, dict[str, float | None]]:
        out = {}
        for i, (n, e) in enumerate(zip(self.names, self.spec.free, strict=True)):
            out[n] = {"value": _num(self.values[i]), "std": _num(self.std[i]), "lo": e.lo,
                      "hi": e.hi, "log": e.log, "z": _num(self.z[i]),
                      "z_std": _num(self.z_std[i])}
        return out

    def to_dict(self) -> dict:
        """JSON-ready (non-finite numbers as None)."""
        return json_clean({
            "method": self.method,
            "params": params_to_dict(self.params),
            "free": self.free(),
            "loss_deg": _num(self.loss),
            "summary": self.summary,
            "trials": [dataclasses.asdict(t) for t in self.trials],
            "uncertainty": self.uncertainty,
            "timings_s": self.timings,
            "config": self.config,
            "spec": self.spec.to_dict(),
            "n_history": len(self.history),
        })

    def table(self) -> str:
        """Markdown: fitted parameters, then per-trial metrics."""
        kind = self.uncertainty.get("kind")
        col = {"curvature": "std (Gauss-Newton curvature)",
               "population": "search spread (CMA-ES sigma; not a standard error)"}.get(kind, "std")
        obj = self.config.get("objective") if isinstance(self.config, dict) else None
        head = (f"mean RMS over fit trials {self.loss:.4g} deg" if obj is None else
                f"loss over fit trials {self.loss:.4g} (objective "
                + ", ".join(f"{k}={v:g}" for k, v in obj.items())
                + "; the tracking RMS per trial is in the table below)")
        gn = self.uncertainty.get("bounded") or {}
        gn_cols = "std" in gn
        extra = (" std (Gauss-Newton, parameters on a bound held) | the same, autocorrelated "
                 "residuals | on a bound |") if gn_cols else ""
        lines = [f"# Fit ({self.method}): {head}", "",
                 f"| parameter | value | {col} | bounds |{extra}",
                 "|---|---|---|---|" + ("---|---|---|" if gn_cols else "")]
        for i, (n, d) in enumerate(self.free().items()):
            std = "-" if d["std"] is None else f"{d['std']:.3g}"
            row = f"| {n} | {d['value']:.5g} | {std} | [{d['lo']:g}, {d['hi']:g}] |"
            if gn_cols:
                side = int(gn["at_bound"][i])
                where = "-" if side == 0 else (
                    ("lower" if side < 0 else "upper")
                    + (", the data push past it" if gn["pushes"][i] else ""))
                row += (f" {_cell(gn['std'][i])} | {_cell(gn['std_ar1'][i])} | {where} |")
            lines.append(row)
        if gn_cols:
            lines += ["", f"Gauss-Newton errors at the result: {gn['n_points']} residuals, RMS "
                      f"{gn['rms_deg']:.3g} deg, lag-1 autocorrelation {gn['rho']:.3f} (about "
                      f"{gn['n_eff']:.2g} independent ones)."]
        elif "error" in gn:
            lines += ["", f"Gauss-Newton errors at the result: not computed ({gn['error']})."]
        peak_chans = [c for c in CHANNELS if any(c in (t.peaks or {}) for t in self.trials)]
        peak_cols = "".join(f" {c} peak, simulated / measured (deg) | its time (ms) |"
                            for c in peak_chans)
        lines += ["", "| trial | set | status | RMS pitch (deg) | RMS roll (deg) | ISO pitch | "
                  "ISO roll | head tilt at the first sample (deg) | largest group activation "
                  "there |" + peak_cols, "|---|---|---|---|---|---|---|---|---|"
                  + "---|---|" * len(peak_chans)]
        for t in self.trials:
            def f(d, k):
                v = d.get(k)
                return "-" if v is None or not np.isfinite(v) else f"{v:.3f}"

            onset = "-" if t.onset_tilt_deg is None else f"{t.onset_tilt_deg:.1f}"
            held = "-" if t.onset_activation is None else f"{t.onset_activation:.3f}"
            row = (f"| {t.name} | {t.role} | {t.status} | {f(t.rms_deg, 'pitch')} | "
                   f"{f(t.rms_deg, 'roll')} | {f(t.iso, 'pitch')} | {f(t.iso, 'roll')} | "
                   f"{onset} | {held} |")
            for c in peak_chans:
                p = (t.peaks or {}).get(c)
                row += (" - | - |" if p is None else
                        f" {p['simulated_deg']:.1f} / {p['measured_deg']:.1f} | "
                        f"{1e3 * p['simulated_time_s']:.0f} / {1e3 * p['measured_time_s']:.0f} |")
            lines.append(row)
        lines += ["", "| set | trials | mean RMS (deg) | mean ISO |", "|---|---|---|---|"]
        for role, s in self.summary.items():
            lines.append(f"| {role} | {s['n_trials']} | {_fmt(s['rms_deg'])} | "
                         f"{_fmt(s['iso'])} |")
        return "\n".join(lines) + "\n"



def _num(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _fmt(x) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.4g}"


def _cell(x) -> str:
    return "-" if x is None or not math.isfinite(float(x)) else f"{float(x):.3g}"



def trial_peaks(pt: PreparedTrial, comp: np.ndarray) -> dict[str, dict[str, float]]:
    """Per measured channel the simulated (``comp``, as :func:`tuning.prepare.simulated`) and
    the measured peak (signed, deg) and its time (s, the trial's clock), each at
    ``metrics.peak_index``."""
    i_sim, i_meas = np.asarray(metrics.peak_index(comp)), np.asarray(metrics.peak_index(
        pt.measured))
    return {CHANNELS[c]: {"simulated_deg": float(comp[i_sim[c], c]),
                          "measured_deg": float(pt.measured[i_meas[c], c]),
                          "simulated_time_s": float(pt.t[i_sim[c]]),
                          "measured_time_s": float(pt.t[i_meas[c]])}
            for c in range(2) if pt.channels[c]}


def trial_metrics(pt: PreparedTrial, out) -> tuple[dict, dict, np.ndarray, float, float]:
    """``(rms, iso, simulated, onset, held)``: RMS (deg) per measured channel and over all of
    them (``"all"``), the ISO/TS 18571 rating per measured channel (``mjx_rider.metrics``), the
    simulated pitch/roll at the reference samples, the head's tilt at the first of them
    (``metrics.onset_tilt``, deg) and the largest group activation there
    (``metrics.held_at_onset``). :func:`trial_peaks` of the simulated series gives the peaks."""
    o = SimpleNamespace(head=jnp.asarray(np.asarray(out.head)),
                        activation=jnp.asarray(np.asarray(out.activation)))
    ref = pt.reference
    rms = {CHANNELS[i]: float(metrics.tracking_rms(o, ref, mask=np.eye(2)[i]))
           for i in range(2) if pt.channels[i]}
    rms["all"] = float(metrics.tracking_rms(o, ref))
    iso_all = np.asarray(metrics.iso_per_channel(o, ref))
    iso = {CHANNELS[i]: float(iso_all[i]) for i in range(2) if pt.channels[i]}
    return (rms, iso, simulated(pt, out), float(metrics.onset_tilt(o, ref)),
            float(metrics.held_at_onset(o, ref)))


def plot_trial(path: Path, pt: PreparedTrial, comp: np.ndarray, role: str, rms: dict,
               iso: dict) -> None:
    """Measured vs simulated head angles of one trial (PNG, matplotlib Agg)."""
    from mjx_rider.plots import agg
    from mjx_rider.series import COLORS

    plt = agg()
    used = [i for i in range(2) if pt.channels[i]]
    fig, axes = plt.subplots(len(used), 1, figsize=(7, 2.8 * len(used) + 0.6), sharex=True,
                             squeeze=False)
    for ax, i in zip(axes[:, 0], used, strict=True):
        c = CHANNELS[i]
        raw = pt.trial.measured.get(MEASURED_COLUMNS[i])
        if raw is not None and len(raw) > len(pt.t):
            ax.plot(pt.trial.t, raw, "-", lw=0.5, color="0.75", label="measured (raw)")
        ax.plot(pt.t, pt.measured[:, i], ".", ms=3, color="0.35", label="measured (fitted)")
        ax.plot(pt.t, comp[:, i], "-", color=COLORS[c], label="simulated")
        ax.set_ylabel(f"head {c} (deg)\n{'+ flexion' if c == 'pitch' else '+ right'}")
        ax.set_title(f"RMS {rms[c]:.3g} deg, ISO/TS 18571 {iso[c]:.3f}", fontsize=9)
        ax.axhline(0, color="k", lw=0.4)
        ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel("trial time (s)")
    fig.suptitle(f"{pt.name} ({role}, {pt.trial.input_kind} input)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def summarise(reports: list[TrialReport]) -> dict:
    """Mean RMS and ISO per set (fit, holdout) of trials."""
    out = {}
    for role in ("fit", "holdout"):
        rs = [r for r in reports if r.role == role]
        if not rs:
            continue
        isos = [v for r in rs for v in r.iso.values()]
        out[role] = {
            "n_trials": len(rs),
            "rms_deg": float(np.mean([r.rms_deg["all"] for r in rs])),
            "iso": float(np.mean(isos)) if isos else math.nan,
            "rms_pitch_deg": _mean_of(rs, "rms_deg", "pitch"),
            "rms_roll_deg": _mean_of(rs, "rms_deg", "roll"),
            "iso_pitch": _mean_of(rs, "iso", "pitch"),
            "iso_roll": _mean_of(rs, "iso", "roll"),
        }
    return out


def _mean_of(rs, attr, key) -> float:
    v = [getattr(r, attr)[key] for r in rs if key in getattr(r, attr)]
    return float(np.mean(v)) if v else math.nan
