"""The validation cases that need rollouts, through the one batch layer
(``batch.make_batch``) and measured with ``mjx_rider.metrics``: the NBDL frontal volunteer
runs (T1-driven, one Batch of all runs and the impact pulses per parameter set), the paper's
scenarios, and the stability of every world.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_rider import batch, metrics, motion_formats, pulses, rollout
from mjx_rider import scenarios as sc
from mjx_rider.errors import InputError
from mjx_rider.iso18571 import iso18571
from mjx_rider.model import RiderModel

IMPACT_RECORD = 1  # steps: every ms (the NBDL peaks are 12-23 ms apart between severities)
PAPER_RECORD = 10  # steps: every 10 ms (the paper's scenarios last 3-9 s)
# the paper's four, then its two brakings held for 4 s (beyond the paper: their smoothness rows
# see a limit cycle that builds up after the 1.5 s tests have ended)
PAPER_SCENARIOS = ("sled", "circle", "braking_0.2g", "braking_0.4g", "braking_0.2g_4s",
                   "braking_0.4g_4s")


class Run(NamedTuple):
    """One world's recorded outputs (NumPy), status and scenario."""

    scenario: sc.Scenario
    out: rollout.Outputs
    status: int
    fail_step: int


class NBDLRun(NamedTuple):
    name: str
    severity: str  # "8g" / "12g"
    path: Path
    t: np.ndarray  # (L,) s after sled onset, the model's recorded time base from 0
    head_pitch: np.ndarray  # (L,) measured head pitch (deg) on that time base
    # (L, 2) measured head displacement relative to T1, x and z (mm, the source's axes), where
    # the folder has ``displacement/nbdl_<sev>_t1_displacement.csv``; else None
    head_rel_t1: np.ndarray | None = None


DISPLACEMENT = "displacement"  # subfolder of T1 x / z displacement per severity


def read_commented_csv(path: Path) -> dict:
    """{column: values} of a CSV whose ``#`` lines are comments (a displacement file)."""
    import csv

    with path.open(newline="") as f:
        rows = list(csv.reader(line for line in f if not line.startswith("#")))
    try:
        a = np.array(rows[1:], float)
    except ValueError as e:
        raise InputError(f"{path}: a value is not a number ({e})") from None
    return {name: a[:, i] for i, name in enumerate(rows[0])}


def _t1_displacement(folder: Path, sev: str) -> tuple[Path, dict] | None:
    """``(path, columns)`` of the severity's T1 displacement file, or None without one
    (``experiments/nbdl_fit/t1_displacement.py`` writes them)."""
    f = Path(folder) / DISPLACEMENT / f"nbdl_{sev}_t1_displacement.csv"
    return (f, read_commented_csv(f)) if f.exists() else None


def _head_rel_t1(t1_file: tuple[Path, dict] | None, path: Path, cols: dict, t: np.ndarray):
    """The run's head displacement minus T1's (x, z, mm) on ``t``, or None without a
    displacement file (``t1_file``: :func:`_t1_displacement`'s) or head displacement columns."""
    if t1_file is None or "head_x_disp_mm" not in cols:
        return None
    f, t1 = t1_file
    run = path.stem.rsplit("_", 1)[1]
    for key in (f"t1_x_disp_mm_{run}", f"t1_z_disp_mm_{run}", "time_s"):
        if key not in t1:
            raise InputError(f"{f}: no column {key!r} for {path.name}")
    t_src = cols["time_s"] - cols["time_s"][0]
    t_t1 = t1["time_s"] - t1["time_s"][0]
    n = min(len(t_src), len(t_t1))
    if np.max(np.abs(t_src[:n] - t_t1[:n])) > 1e-9:
        raise InputError(f"{f}: time base differs from {path.name}'s")
    x = cols["head_x_disp_mm"][:n] - t1[f"t1_x_disp_mm_{run}"][:n]
    z = cols["head_z_disp_mm"][:n] - t1[f"t1_z_disp_mm_{run}"][:n]
    return np.stack([np.interp(t, t_src[:n], x), np.interp(t, t_src[:n], z)], axis=1)


def nbdl_runs(folder: Path, dt: float, limit: int | None = None) -> list[NBDLRun]:
    """The NBDL runs of ``folder`` (``nbdl_<8g|12g>_frontal_<run>.csv``), the measured head
    pitch resampled on the simulation step from sled onset. ``limit``: the first ``limit``
    runs of each severity (reduced validation). With ``displacement/`` in ``folder``, also the
    measured head displacement relative to T1 (``NBDLRun.head_rel_t1``)."""
    out = []
    for sev in ("8g", "12g"):
        files = sorted(Path(folder).glob(f"nbdl_{sev}_frontal_*.csv"))
        t1_file = _t1_displacement(folder, sev) if files else None
        for path in files[:limit]:
            tab = motion_formats.load_t1_motion(path)
            t_src = tab.columns["time_s"] - tab.columns["time_s"][0]
            if "head_pitch_deg" not in tab.columns:
                continue
            t = dt * np.arange(int(np.floor(t_src[-1] / dt)) + 1)
            pitch = np.interp(t, t_src, tab.columns["head_pitch_deg"])
            rel = _head_rel_t1(t1_file, path, tab.columns, t)
            out.append(NBDLRun(path.stem, sev, path, t, pitch, rel))
    return out


def run_batch(model: RiderModel, scens, params: dict, record_every: int,
              record_state: bool = False) -> dict:
    """{label: [Run per scenario]} for each parameter set of ``params`` ({label: RiderParams}),
    all scenarios in one :class:`~mjx_rider.batch.Batch` (``record_state``: with ``qpos``)."""
    b = batch.make_batch(model, scens, rollout.Settings(record_every=record_every,
                                                        record_state=record_state))
    res = {}
    for label, p in params.items():
        worlds = b.simulate(p)
        res[label] = [Run(s, jax.tree_util.tree_map(np.asarray, out), st, fs)
                      for s, (out, st, fs) in zip(scens, worlds)]
    return res, b.compile_seconds


REFINE = 4  # the step-convergence case's reference step: the model's dt / REFINE


def convergence_scenario(dt: float, quick: bool = False) -> sc.Scenario:
    """The step-convergence case: a 1 g forward sled step (0.5 s lead-in, 1 s of +1 g; 0.3 s
    and 0.6 s when ``quick``), the loads below the flexors' strength where the active neck
    holds the head (``experiments/yaw_chatter.py``)."""
    lead, acc = (0.3, 0.6) if quick else (0.5, 1.0)
    return sc.sled(dt, lead_in=lead, accel_g=1.0, t_acc=acc, t_cruise=0, t_brake=0)


def step_convergence(model: RiderModel, params: dict, quick: bool = False,
                     refine: int = REFINE) -> dict:
    """{label: {"period_two_deg": {dof: deg}, "worst_dof", "pitch_rms_deg", "status"}} for each
    parameter set: on :func:`convergence_scenario`, the period-2 content
    (``metrics.period_two``) of each neck joint from sled onset at the model's step, and the RMS
    difference of the head pitch from sled onset between the model's step and ``dt / refine``
    (the same MJCF at the finer step, recorded on the model's step)."""
    from mjx_rider import model as M

    fine_model = M.load(str(model.path), timestep=model.dt / refine)
    coarse, _ = run_batch(model, [convergence_scenario(model.dt, quick)], params, 1)
    fine, _ = run_batch(fine_model, [convergence_scenario(fine_model.dt, quick)], params,
                        refine)
    res = {}
    for label in params:
        c, f = coarse[label][0], fine[label][0]
        n = min(c.out.t.shape[0], f.out.t.shape[0])
        onset = (np.asarray(c.out.t[:n]) + float(c.scenario.t[0])) >= -metrics.T_TOL
        p2 = np.asarray(metrics.period_two(np.asarray(c.out.neck_angles)[:n][onset]))
        d = np.asarray(c.out.head[:n, 0] - f.out.head[:n, 0])[onset]
        by_dof = dict(zip(model.neck_dofs, (float(v) for v in p2), strict=True))
        res[label] = {"period_two_deg": by_dof, "worst_dof": max(by_dof, key=by_dof.get),
                      "pitch_rms_deg": float(np.sqrt(np.mean(d**2))),
                      "status": rollout.STATUS[max(int(c.status), int(f.status))],
                      "fine_dt": fine_model.dt}
    return res


def as_jax(out):
    """``out``'s arrays as JAX arrays (the metrics' input)."""
    return jax.tree_util.tree_map(jnp.asarray, out)


def window(run: Run, t_from: float = 0.0, t_to: float | None = None):
    """``(out, w, t0)``: the run's outputs as JAX arrays, the 0/1 weights of scenario time in
    [t_from, t_to] (``metrics.window``) and the scenario's start time."""
    out = as_jax(run.out)
    t0 = float(run.scenario.t[0])
    mask = None
    if t_to is not None:
        mask = (np.asarray(run.out.t) + t0 <= t_to + metrics.T_TOL).astype(float)
    return out, metrics.window(out, t_from, t0, mask), t0


def window_summary(run: Run, t_from: float = 0.0, t_to: float | None = None) -> dict:
    """``metrics.summary`` of the event (scenario time in [t_from, t_to]) as floats."""
    out, w, t0 = window(run, t_from, t_to)
    return {k: float(v) for k, v in metrics.summary(out, w, t_offset=t0).items()}


def window_mean(run: Run, column: int, t_from: float, t_to: float, absolute: bool = False):
    """Mean over [t_from, t_to] (scenario time) of head angle ``column`` (deg; |.| if
    ``absolute``): ``metrics.wmean`` on the window."""
    out, w, _ = window(run, t_from, t_to)
    x = out.head[:, column]
    return float(metrics.wmean(jnp.abs(x) if absolute else x, w))


_ISO = jax.jit(lambda out, ref: metrics.iso_per_channel(out, ref)[0])
_ISO_CURVE = jax.jit(iso18571)


def head_rel_t1(model: RiderModel, qpos: np.ndarray) -> np.ndarray:
    """(n, 2) x and z (mm, world axes) of the head's centre of mass relative to the ``t1``
    site at each recorded state (MuJoCo's own ``mj_kinematics``, host side). The head body's
    centre of mass of the MJCF: a helmet given as parameters (``RiderParams.helmet_mass``) does
    not move it here."""
    import mujoco

    mj = model.mj
    d = mujoco.MjData(mj)
    site = mj.site("t1").id
    out = np.empty((len(qpos), 2))
    for k, q in enumerate(np.asarray(qpos)):
        d.qpos[:] = q
        mujoco.mj_kinematics(mj, d)
        rel = d.xipos[model.head_body] - d.site_xpos[site]
        out[k] = 1e3 * rel[0], 1e3 * rel[2]
    return out


def nbdl_metrics(run: Run, meas: NBDLRun, model: RiderModel | None = None) -> dict:
    """Head pitch peak (deg) and its time (s after onset) over the measured span, and the
    ISO/TS 18571 rating against the measured head pitch (``metrics.iso_per_channel``). The
    measured angles are zeroed at sled onset (SOURCE.md: every run starts at 0), so the model's
    head pitch is taken as its change from the onset sample too (as ``fit --relative-angles``
    does); ``onset_pitch_deg`` is the model's absolute pitch there. With ``model``, recorded
    ``qpos`` and a measured ``head_rel_t1``, also ``iso18571_x`` / ``iso18571_z``: the head's
    displacement relative to T1, both as changes from onset (:func:`head_rel_t1`)."""
    t0 = float(run.scenario.t[0])
    n_lead = round(-t0 / float(run.out.t[1] - run.out.t[0]))
    L = len(meas.t)
    onset = float(run.out.head[n_lead, 0])
    head = np.asarray(run.out.head).copy()
    head[:, 0] -= onset
    rel = run._replace(out=run.out._replace(head=head))
    s = window_summary(rel, 0.0, meas.t[-1])
    model_pitch = head[n_lead:n_lead + L, 0]
    ref = metrics.make_reference(pitch=meas.head_pitch, start=n_lead, relative=True)
    iso = float(_ISO(as_jax(run.out), ref))
    return {
        "peak_deg": s["pitch_max_deg"],
        "peak_time_s": s["pitch_max_time_s"],
        "onset_pitch_deg": onset,
        "measured_peak_deg": float(meas.head_pitch.max()),
        "measured_peak_time_s": float(meas.t[int(np.argmax(meas.head_pitch))]),
        "iso18571": iso,
        "rms_deg": float(np.sqrt(np.mean((model_pitch - meas.head_pitch) ** 2))),
        "t": meas.t.tolist(),
        "model_pitch": model_pitch.tolist(),
        "measured_pitch": meas.head_pitch.tolist(),
        **_displacement_metrics(run, meas, model, n_lead),
    }


def _displacement_metrics(run: Run, meas: NBDLRun, model, n_lead: int) -> dict:
    """ISO/TS 18571 of the head's x and z relative to T1 (changes from sled onset) against the
    measured ones, where both exist (a displacement file, ``model`` and recorded ``qpos``)."""
    qpos = np.asarray(run.out.qpos)
    if meas.head_rel_t1 is None or model is None or qpos.shape[-1] == 0:
        return {}
    L = len(meas.t)
    rel = head_rel_t1(model, qpos[n_lead:n_lead + L])
    rel = rel - rel[0]
    out = {}
    for k, ch in enumerate(("x", "z")):
        score = _ISO_CURVE(jnp.asarray(rel[:, k]), jnp.asarray(meas.head_rel_t1[:, k]))
        out[f"iso18571_{ch}"] = float(score.overall)
        out[f"model_{ch}_mm"] = rel[:, k].tolist()
        out[f"measured_{ch}_mm"] = meas.head_rel_t1[:, k].tolist()
    return out


def impact_scenarios(model: RiderModel, runs: list[NBDLRun], quick: bool) -> list:
    """The NBDL runs' T1 input (``scenarios.get``) and the half-sine pulses (all of
    ``pulses.stability_set``, or the two extremes when ``quick``)."""
    scens = [sc.get(str(r.path), model.dt) for r in runs]
    if quick:
        scens += [pulses.frontal(model.dt, pulses.FRONTAL_G[-1]),
                  pulses.lateral(model.dt, pulses.LATERAL_G[-1])]
    else:
        scens += pulses.stability_set(model.dt)
    return scens


def paper_scenarios(model: RiderModel, quick: bool) -> list:
    """The paper's scenarios (whole; their first 1.5 s with ``quick``, then not rated)."""
    scens = [sc.get(n, model.dt) for n in PAPER_SCENARIOS]
    return [s.truncated(1.5) for s in scens] if quick else scens
