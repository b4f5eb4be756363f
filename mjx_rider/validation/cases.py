"""Rows of the validation table: each case's model value beside its published target
(:mod:`mjx_rider.validation.targets`), rated "within 1 SD" / "in range" / ISO/TS 18571, or
"info" (shown, not rated)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mjx_rider import metrics
from mjx_rider.model import GROUPS
from mjx_rider.scenarios import steady_windows
from mjx_rider.validation import dynamics
from mjx_rider.validation import targets as T
from mjx_rider.validation.dynamics import window_mean, window_summary


class Row(NamedTuple):
    case: str
    quantity: str
    params: str  # "default", "passive" or "-" (parameter-free)
    value: float | str
    target: str
    rating: str
    passed: bool | None  # None: information only
    source: str


def _rated(case, quantity, params, value, tgt: T.Target, rating="in range") -> Row:
    ok = bool(np.isfinite(value) and tgt.lo <= value <= tgt.hi)
    return Row(case, quantity, params, float(value), tgt.text, rating, ok, tgt.source)


def strength_rows(res: dict) -> list[Row]:
    rows = []
    for k, tgt in T.STRENGTH.items():
        v = res["moment"]["principal"][k]
        rows.append(_rated("strength", f"{k.replace('_', ' ')} (N m), pure moment", "default",
                           v, tgt, "within 1 SD"))
    for ref, label in (("force_c7_t1", "C7-T1"), ("force_occipital_condyles", "OC")):
        for k in ("flexion", "extension"):
            v = res[ref]["principal"][k]
            rows.append(Row("strength", f"{k} (N m), force at head COM about {label}",
                            "default", float(v), T.STRENGTH[k].text, "info (method unverified)",
                            None, T.FICE))
    rows.append(Row("strength", "extension / flexion", "default",
                    float(res["moment"]["ratio_ext_flex"]), "1.70 (means)", "info", None,
                    T.FICE))
    return rows


def rom_rows(res: dict) -> list[Row]:
    rows = [_rated("passive ROM", f"{k.replace('_', '-')} arc (deg) at {T.ROM_MOMENT:g} N m",
                   "default", res["arcs"][k], tgt, "within day-to-day")
            for k, tgt in T.ROM.items()]
    if not res["converged"]:
        rows.append(Row("passive ROM", "statics converged", "default", "no", "yes", "check",
                        False, "passive_statics.rom"))
    return rows


def yaw_rows(res: dict) -> list[Row]:
    return [
        _rated("passive dynamics", "trunk-yaw response peak frequency (Hz)", "default",
               res["peak_hz"], T.YAW_PEAK_HZ),
        _rated("passive dynamics", "trunk-yaw response peak gain (dB)", "default",
               res["peak_db"], T.YAW_PEAK_DB),
        Row("passive dynamics", "yaw mode: frequency (Hz) / damping ratio", "default",
            f"{res['mode_hz']:.2f} / {res['mode_zeta']:.3f}", "2.30 / 0.343 (2nd order)",
            "info", None, T.PENG),
        Row("passive dynamics", "released head: first undershoot / initial", "default",
            float(res["undershoot_ratio"]), "0.32 (2nd order, zeta 0.343)", "info", None,
            T.PENG),
    ]


def nbdl_rows(per_run: dict, label: str) -> list[Row]:
    """Per severity: every run's peak and its time inside the volunteers' range, the mean
    ISO/TS 18571 rating, and the model head's pitch at sled onset (upright, as the
    volunteers sat: the other rows compare changes from onset and do not see it); where the
    runs carry it, the rating of the head's displacement relative to T1 (information)."""
    rows = []
    for sev, (peak_t, time_t) in T.NBDL_PEAK.items():
        runs = [v for v in per_run.values() if v["severity"] == sev]
        if not runs:
            continue
        pk = np.array([r["peak_deg"] for r in runs])
        tm = np.array([r["peak_time_s"] for r in runs])
        iso = np.array([r["iso18571"] for r in runs])
        onset = np.array([r["onset_pitch_deg"] for r in runs])
        case = f"NBDL {sev} frontal ({len(runs)} runs)"

        def inside(x, t):
            return int(np.sum((x >= t.lo) & (x <= t.hi)))

        rows += [
            Row(case, "head flexion peak (deg): mean (min..max)", label,
                f"{pk.mean():.1f} ({pk.min():.1f}..{pk.max():.1f})", peak_t.text,
                f"every run in range ({inside(pk, peak_t)}/{len(pk)})",
                inside(pk, peak_t) == len(pk), peak_t.source),
            Row(case, "time of the peak (ms): mean (min..max)", label,
                f"{1e3 * tm.mean():.0f} ({1e3 * tm.min():.0f}..{1e3 * tm.max():.0f})",
                time_t.text, f"every run in range ({inside(tm, time_t)}/{len(tm)})",
                inside(tm, time_t) == len(tm), time_t.source),
            Row(case, "ISO/TS 18571 head pitch: mean (min..max)", label,
                f"{iso.mean():.3f} ({iso.min():.3f}..{iso.max():.3f})", f">= {T.ISO_MIN:.2f}",
                "ISO/TS 18571 (mean)", bool(iso.mean() >= T.ISO_MIN), T.ISO_SOURCE),
            Row(case, "head pitch at sled onset (deg): mean (min..max)", label,
                f"{onset.mean():.1f} ({onset.min():.1f}..{onset.max():.1f})", T.NBDL_ONSET.text,
                f"every run in range ({inside(onset, T.NBDL_ONSET)}/{len(onset)})",
                inside(onset, T.NBDL_ONSET) == len(onset), T.NBDL_ONSET.source),
        ]
        for ch, axis in (("x", "forward"), ("z", "up")):
            vals = np.array([r[f"iso18571_{ch}"] for r in runs if f"iso18571_{ch}" in r])
            if len(vals) == len(runs):  # the runs' displacement files were there
                rows.append(Row(case, f"ISO/TS 18571 head displacement relative to T1, {ch} "
                                f"({axis}): mean (min..max)", label,
                                f"{vals.mean():.3f} ({vals.min():.3f}..{vals.max():.3f})",
                                f">= {T.ISO_MIN:.2f} (as head pitch)", "info (not fitted)", None,
                                T.NBDL_DISPLACEMENT_SOURCE))
    return rows


def paper_rows(runs: dict, label: str) -> list[Row]:
    """The paper's reported behaviour, for the active (default) or the passive rider."""
    by = {r.scenario.name: r for r in runs}
    rows = []
    sled, circle, brake = by.get("sled"), by.get("circle"), by.get("braking_0.4g")
    if label == "default":
        if sled is not None:
            s = window_summary(sled)
            ph1 = window_summary(sled, 0.0, 3.0)
            brk = window_summary(sled, 5.0, 8.0)
            rows += [
                _rated("sled 1.7 g", "max deviation from upright (deg)", label,
                       s["peak_tilt_deg"], T.SLED_ACTIVE_MAX_TILT),
                _rated("sled 1.7 g", "flexor activation peak", label,
                       s["peak_activation.flexor"], T.SLED_ACTIVE_FLEXOR_PEAK),
                _rated("sled 1.7 g", "flexor activation, end of +1.7 g (steady, 0.5 s)",
                       label, ph1["steady_activation.flexor"], T.SLED_ACTIVE_FLEXOR_PHASE1),
                _rated("sled 1.7 g", "extensor activation peak while braking", label,
                       brk["peak_activation.extensor"], T.SLED_ACTIVE_EXTENSOR_PEAK),
                _rated("sled 1.7 g", "T1 rotation peak (deg)", label, s["peak_t1_pitch_deg"],
                       T.SLED_ACTIVE_T1),
            ]
        if circle is not None:
            rows.append(_rated("circle 0.8 g", "max roll (deg)", label,
                               window_summary(circle)["peak_roll_deg"], T.CIRCLE_ACTIVE_ROLL))
        if brake is not None:
            rows.append(_rated("braking 0.4 g", "max abs(pitch) (deg)", label,
                               window_summary(brake)["peak_pitch_deg"], T.BRAKING_ACTIVE_PITCH))
    else:
        if sled is not None:
            ph1 = window_summary(sled, 0.0, 3.0)
            cruise = window_summary(sled, 3.0, 5.0)
            rows += [
                _rated("sled 1.7 g", "extension while accelerating (deg)", label,
                       -ph1["pitch_min_deg"], T.SLED_PASSIVE_EXTENSION),
                _rated("sled 1.7 g", "flexion peak after the acceleration (deg)", label,
                       cruise["pitch_max_deg"], T.SLED_PASSIVE_FLEXION_PEAK),
                _rated("sled 1.7 g", "flexion while braking, mean of 7-8 s (deg)", label,
                       window_mean(sled, 0, 7.0, 8.0), T.SLED_PASSIVE_BRAKING),
            ]
        if circle is not None:
            rows.append(_rated("circle 0.8 g", "roll, mean abs(roll) of the last 2 s (deg)", label,
                               window_mean(circle, 1, 6.0, 8.0, absolute=True),
                               T.CIRCLE_PASSIVE_ROLL))
    return rows


def ripple(run, steady: float = 0.5) -> tuple[float, str]:
    """The largest peak-to-peak activation of any group or roller side over the steady windows
    of a run: the last ``steady`` s at rest before the event (the lead-in) and the last
    ``steady`` s of each of the scenario's phases (``metrics.summary``'s ``ripple_activation``);
    with the window and channel where it is largest."""
    worst, where = -np.inf, ""
    for a, b, label in steady_windows(run.scenario, steady):
        s = window_summary(run, a, b - 1e-9)
        for k, v in s.items():
            if k.startswith("ripple_activation.") and np.isfinite(v) and v > worst:
                worst, where = v, f"{label}, {k.split('.', 1)[1]}"
    return float(worst), where


def oscillation(run, steady: float = 0.5) -> tuple[float, str]:
    """:func:`ripple` about each window's straight line (``metrics.steady_swings``): the
    largest swing of any group or roller side over the same steady windows, without the drift
    of an activation still settling; with the window and channel where it is largest."""
    windows = steady_windows(run.scenario, steady)
    out = dynamics.as_jax(run.out)
    sw = np.asarray(metrics.steady_swings(out, [(a, b) for a, b, _ in windows],
                                          float(run.scenario.t[0]), steady))
    worst, where = -np.inf, ""
    for (_, _, label), row in zip(windows, sw, strict=True):
        for c, v in zip(metrics.CHANNELS, row, strict=True):
            if np.isfinite(v) and v > worst:
                worst, where = float(v), f"{label}, {c}"
    return float(worst), where


def smoothness_rows(runs: list, label: str) -> list[Row]:
    """Per scenario of an active rider: :func:`ripple` <= 0.05 and :func:`oscillation` <= 0.05
    (issue 10: "no group's activation oscillates by more than 0.05 peak to peak"; the first
    also counts an activation still drifting, the second only its swing)."""
    rows = []
    for r in runs:
        v, where = ripple(r)
        rows.append(_rated(f"smoothness: {r.scenario.name}", "activation ripple (p-p), rest and "
                           f"steady phases; worst: {where}", label, v, T.RIPPLE_MAX))
        v, where = oscillation(r)
        rows.append(_rated(f"smoothness: {r.scenario.name}", "activation oscillation (p-p "
                           f"about the window's straight line), rest and steady phases; worst: "
                           f"{where}", label, v, T.RIPPLE_MAX))
    return rows


def rest_rows(runs: list, label: str, steady: float = 0.5) -> list[Row]:
    """The group activations an active rider holds at rest, means over the last ``steady`` s of
    the first run's lead-in (the paper's scenarios all start from the same standstill): the
    largest rated against seated volunteers' resting EMG (``targets.REST_ACTIVATION``). A neck
    that meets its events braced, by its tone or by its controller's integrators, fails it
    (``experiments/rest_activation.py``)."""
    run = next((r for r in runs if float(r.scenario.t[0]) < 0), None)
    if run is None:
        return []
    t0 = float(run.scenario.t[0])
    out, w, _ = dynamics.window(run, max(t0, -steady), -1e-9)
    held = [float(metrics.wmean(out.activation[:, i], w)) for i in range(len(GROUPS))]
    text = ", ".join(f"{g} {v:.3f}" for g, v in zip(GROUPS, held))
    worst = int(np.argmax(held))
    return [_rated(f"at rest ({run.scenario.name} lead-in)", "activation held over the last "
                   f"{steady:g} s before the event, group means ({text}); largest", label,
                   held[worst], T.REST_ACTIVATION)]


def convergence_rows(res: dict) -> list[Row]:
    """``res``: ``dynamics.step_convergence``'s {label: ...}: per parameter set, the neck
    joints' period-2 content at the model's step <= 0.05 deg and the head pitch within 0.5 deg
    RMS of the finer step's (tolerances ours, ``targets.NUMERICS``)."""
    rows = []
    for label, r in res.items():
        case = "step convergence: 1 g sled step"
        fine = f"{r['fine_dt'] * 1e3:g} ms"
        if r["status"] != "ok":
            rows.append(Row(case, f"rollouts at the model's step and at {fine}", label,
                            r["status"], "ok", "both ok", False, T.NUMERICS))
            continue
        rows.append(_rated(case, "neck joints' period-2 content at the model's step (deg); "
                           f"worst: {r['worst_dof']}", label,
                           r["period_two_deg"][r["worst_dof"]], T.PERIOD_TWO_MAX))
        rows.append(_rated(case, f"head pitch, the model's step against {fine}: RMS "
                           "difference from sled onset (deg)", label, r["pitch_rms_deg"],
                           T.STEP_RMS_MAX))
    return rows


def stability_rows(groups: dict) -> list[Row]:
    """``groups``: {(case, label): [status per world]}: every world ends ok."""
    rows = []
    for (case, label), st in groups.items():
        st = np.asarray(st)
        bad = int(np.sum(st != 0))
        rows.append(Row("stability", f"{case}: worlds ok (not diverged / non-finite)", label,
                        f"{len(st) - bad}/{len(st)}", "all", "every world ok", bad == 0,
                        "issue 9"))
    return rows
