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
from mjx_rider.model import RiderModel

IMPACT_RECORD = 1  # steps: every ms (the NBDL peaks are 12-23 ms apart between severities)
PAPER_RECORD = 10  # steps: every 10 ms (the paper's scenarios last 3-9 s)
PAPER_SCENARIOS = ("sled", "circle", "braking_0.2g", "braking_0.4g")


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


def nbdl_runs(folder: Path, dt: float, limit: int | None = None) -> list[NBDLRun]:
    """The NBDL runs of ``folder`` (``nbdl_<8g|12g>_frontal_<run>.csv``), the measured head
    pitch resampled on the simulation step from sled onset. ``limit``: the first ``limit``
    runs of each severity (reduced validation)."""
    out = []
    for sev in ("8g", "12g"):
        files = sorted(Path(folder).glob(f"nbdl_{sev}_frontal_*.csv"))
        for path in files[:limit]:
            tab = motion_formats.load_t1_motion(path)
            t_src = tab.columns["time_s"] - tab.columns["time_s"][0]
            if "head_pitch_deg" not in tab.columns:
                continue
            t = dt * np.arange(int(np.floor(t_src[-1] / dt)) + 1)
            pitch = np.interp(t, t_src, tab.columns["head_pitch_deg"])
            out.append(NBDLRun(path.stem, sev, path, t, pitch))
    return out


def run_batch(model: RiderModel, scens, params: dict, record_every: int) -> dict:
    """{label: [Run per scenario]} for each parameter set of ``params`` ({label: RiderParams}),
    all scenarios in one :class:`~mjx_rider.batch.Batch`."""
    b = batch.make_batch(model, scens, rollout.Settings(record_every=record_every))
    res = {}
    for label, p in params.items():
        worlds = b.simulate(p)
        res[label] = [Run(s, jax.tree_util.tree_map(np.asarray, out), st, fs)
                      for s, (out, st, fs) in zip(scens, worlds)]
    return res, b.compile_seconds


def as_jax(out):
    """``out``'s arrays as JAX arrays (the metrics' input)."""
    return jax.tree_util.tree_map(jnp.asarray, out)


def window_summary(run: Run, t_from: float = 0.0, t_to: float | None = None) -> dict:
    """``metrics.summary`` of the event (scenario time in [t_from, t_to]) as floats."""
    out = as_jax(run.out)
    t0 = float(run.scenario.t[0])
    mask = None
    if t_to is not None:
        mask = (np.asarray(run.out.t) + t0 <= t_to + metrics.T_TOL).astype(float)
    w = metrics.window(out, t_from, t0, mask)
    return {k: float(v) for k, v in metrics.summary(out, w, t_offset=t0).items()}


def window_mean(run: Run, column: int, t_from: float, t_to: float, absolute: bool = False):
    """Mean over [t_from, t_to] (scenario time) of head angle ``column`` (deg; |.| if
    ``absolute``): ``metrics.wmean`` on the window."""
    out = as_jax(run.out)
    t0 = float(run.scenario.t[0])
    mask = (np.asarray(run.out.t) + t0 <= t_to + metrics.T_TOL).astype(float)
    x = out.head[:, column]
    return float(metrics.wmean(jnp.abs(x) if absolute else x, metrics.window(out, t_from, t0,
                                                                               mask)))


_ISO = jax.jit(lambda out, ref: metrics.iso_per_channel(out, ref)[0])


def nbdl_metrics(run: Run, meas: NBDLRun) -> dict:
    """Head pitch peak (deg) and its time (s after onset) over the measured span, and the
    ISO/TS 18571 rating against the measured head pitch (``metrics.iso_per_channel``). The
    measured angles are zeroed at sled onset (SOURCE.md: every run starts at 0), so the model's
    head pitch is taken as its change from the onset sample too (as ``fit --relative-angles``
    does); ``onset_pitch_deg`` is the model's absolute pitch there."""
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
    }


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
