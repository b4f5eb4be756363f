"""A measured trial as the simulator sees it: a scenario on the model's step and a reference on
the rollout's recorded time base.

* Inputs are built by ``measured_scenarios.from_sled_arrays`` / ``from_vehicle_arrays`` /
  ``from_t1_motion``, the code that ``measured_scenarios.from_*_csv`` call after reading a file.
  Only the head angles are fitted: a trial's displacement channels and extra columns
  (``Trial.measured`` beyond the angles, ``Trial.extra``) are not used here.
* The trial's first sample is scenario time 0. A ``lead_in`` (rounded to whole recorded samples)
  of steady motion comes first so the head settles under gravity; it is excluded from the loss
  (the reference starts at the first recorded sample at t = 0).
* The measured channels are linearly resampled onto ``t0 + k * record_every * dt``; a channel the
  trial lacks is masked out (``Reference.channels``). The scenario is extended by at most one
  recorded block (holding its last state) so that the last measured sample is simulated too.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from mjx_rider import measured_scenarios, rollout
from mjx_rider.csvio import InputError, resample
from mjx_rider.metrics import Reference, make_reference
from mjx_rider.model import RiderModel
from mjx_rider.scenarios import Scenario
from tuning.trials import Trial

CHANNELS = ("pitch", "roll")
MEASURED_COLUMNS = ("head_pitch_deg", "head_roll_deg")
DEFAULT_SETTINGS = rollout.Settings(record_every=10)  # 10 ms samples at dt = 1 ms


def trial_scenario(trial: Trial, dt: float, lead_in: float = 1.0,
                   t1_height: float | None = None) -> Scenario:
    """The trial's prescribed input as a scenario on the step ``dt`` with a ``lead_in`` (s).

    Time 0 is the trial's first sample. ``t1_height`` (m, seat below T1) only matters for
    ``t1`` trials; default: the rider model's anthropometry.
    """
    t_src = np.asarray(trial.t, float)
    cols = trial.inputs
    desc = f"trial {trial.name} ({trial.input_kind} input, {trial.duration_s:.3g} s)"
    if trial.input_kind == "sled":
        return measured_scenarios.from_sled_arrays(trial.name, t_src, cols["sled_ax_mps2"], dt,
                                                   lead_in, desc)
    if trial.input_kind == "vehicle":
        return measured_scenarios.from_vehicle_arrays(trial.name, t_src, cols["x_m"], cols["y_m"],
                                             cols["heading_deg"], dt, z=cols.get("z_m"),
                                             lead_in=lead_in, description=desc)
    if trial.input_kind == "t1":  # sagittal, lateral or oblique: the optional columns may be absent
        motion = measured_scenarios.T1Motion.from_columns(t_src, cols)
        return measured_scenarios.from_t1_motion(trial.name, motion, dt, lead_in, t1_height, desc)
    raise InputError(f"trial {trial.name}: unknown input kind {trial.input_kind!r}",
                     path=trial.path)


class PreparedTrial(NamedTuple):
    trial: Trial
    scenario: Scenario
    reference: Reference
    start: int  # index of the first reference sample in the recorded outputs (end of lead-in)
    t: np.ndarray  # (L,) trial time of the reference samples (s, the trial's own clock)
    measured: np.ndarray  # (L, 2) pitch, roll (deg); zeros where a channel is missing
    channels: np.ndarray  # (2,) bool: measured?

    @property
    def name(self) -> str:
        return self.trial.name

    @property
    def n_residuals(self) -> int:
        return int(len(self.t) * self.channels.sum())


def lead_in_steps(lead_in: float, dt: float, every: int) -> int:
    """The lead-in in steps, rounded to whole recorded samples."""
    if not (lead_in >= 0 and math.isfinite(lead_in)):
        raise InputError(f"lead_in must be a number >= 0 s, got {lead_in!r}")
    return every * round(lead_in / (every * dt))


def prepare_trial(model: RiderModel, trial: Trial,
                  settings: rollout.Settings = DEFAULT_SETTINGS,
                  lead_in: float = 1.0, relative: bool = False) -> PreparedTrial:
    """Scenario and reference of one trial (module docstring: time base, lead-in, mask).
    ``relative``: the measured angles are changes from the trial's first sample (markers
    zeroed at the start, as in the NBDL runs), so the simulation is compared likewise."""
    dt, every = model.dt, settings.record_every
    rec_dt = every * dt
    n_lead = lead_in_steps(lead_in, dt, every)
    h = model.meta.get("anthropometry", {}).get("seat_below_t1")
    scen = trial_scenario(trial, dt, n_lead * dt, t1_height=h)
    try:
        t_m, meas = resample(trial.t, trial.measured, rec_dt)
    except ValueError as e:
        raise InputError(f"trial {trial.name}: cannot resample the measured head angles onto "
                         f"{rec_dt * 1e3:g} ms: {e}", path=trial.path) from None
    L = len(t_m)
    if L < 2:
        raise InputError(f"trial {trial.name}: {L} sample(s) at the recorded step "
                         f"{rec_dt * 1e3:g} ms; need >= 2 (lower record_every)", path=trial.path)
    need = n_lead + every * L
    if scen.steps < need:
        scen = scen.padded(need)
    elif scen.steps > need:
        scen = scen.truncated(need * dt)
    start = n_lead // every
    cols = [meas.get(c) for c in MEASURED_COLUMNS]
    ref = make_reference(pitch=cols[0], roll=cols[1], start=start, relative=relative)
    measured = np.stack([np.zeros(L) if c is None else np.asarray(c) for c in cols], 1)
    chans = np.array([c is not None for c in cols])
    return PreparedTrial(trial, scen, ref, start, t_m, measured, chans)


def simulated(pt: PreparedTrial, out) -> np.ndarray:
    """(L, 2) simulated head pitch, roll (deg) at the reference samples of ``pt``, as changes
    from the first one when the reference is relative (``metrics.tracking_rms`` alike)."""
    comp = np.asarray(out.head)[pt.start: pt.start + len(pt.t), :2]
    return comp - float(pt.reference.relative) * comp[0]


def residuals(prepared: Sequence[PreparedTrial], outputs) -> np.ndarray:
    """Pooled residuals (simulated - measured, deg) over trials and their measured channels."""
    parts = [(simulated(pt, o) - pt.measured)[:, pt.channels].ravel()
             for pt, o in zip(prepared, outputs, strict=True)]
    return np.concatenate(parts)
