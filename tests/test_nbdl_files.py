"""The 20 NBDL frontal volunteer sled runs (8 g and 12 g) load as trials and as T1 scenarios.

The files are in ``experiments/data/nbdl/`` (GPL-3.0 data in their own folder: NOTICE.md,
SOURCE.md says where they come from).
Each file has the T1 motion (``t1_ax_mps2``, ``t1_az_mps2``, ``t1_pitch_deg``), the head pitch
and the head displacements ``head_x_disp_mm``, ``head_z_disp_mm``. Host side only.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from mjx_rider import measured_scenarios
from mjx_rider import scenarios as sc
from mjx_rider.validation.dynamics import read_commented_csv
from tuning import prepare
from tuning.trials import load_trial, load_trials

DT = 1e-3
ROOT = Path(__file__).resolve().parents[1]


NBDL = ROOT / "experiments" / "data" / "nbdl"
FILES = sorted(NBDL.glob("nbdl_*g_frontal_*.csv"))


def test_all_20_runs_are_there():
    assert len(FILES) == 20
    assert sum("_8g_" in f.name for f in FILES) == 10


def test_every_run_loads_as_a_trial(caplog):
    caplog.set_level(logging.WARNING, logger="mjx_rider.input")
    trials = load_trials(NBDL)
    assert [t.path for t in trials] == FILES
    for tr in trials:
        assert tr.input_kind == "t1"
        assert list(tr.inputs) == ["t1_ax_mps2", "t1_az_mps2", "t1_pitch_deg"]
        assert list(tr.measured) == ["head_pitch_deg", "head_x_disp_mm", "head_z_disp_mm"]
        assert tr.extra == {}
        assert 0.29 < tr.duration_s <= 0.3
        assert tr.meta["condition"] == "unaware" and tr.meta["subject"].startswith("NBDL run")
        assert 55.0 < tr.measured["head_pitch_deg"].max() < 100.0  # SOURCE.md: 58-98 deg
        (n,) = tr.notes
        assert n.startswith(f"{tr.path}: note: measured head_x_disp_mm, head_z_disp_mm kept")
        assert "not fitted" in n
    assert [r.getMessage() for r in caplog.records] == [tr.notes[0] for tr in trials]


@pytest.mark.parametrize("path", FILES, ids=[f.stem for f in FILES])
def test_every_run_loads_as_a_t1_scenario(path, caplog):
    caplog.set_level(logging.WARNING, logger="mjx_rider.input")
    s = sc.get(str(path), DT)
    assert s.t1_drive == 1.0 and s.steps == 1000 + 300
    assert s.description == (
        f"T1 motion from {path.name} (columns not used: head_pitch_deg, "
        "head_x_disp_mm, head_z_disp_mm)"
    )
    for a in (s.veh_pos, s.veh_vel, s.veh_acc, s.t1_pos, s.t1_vel):
        assert np.all(np.isfinite(a))
    np.testing.assert_array_equal(s.veh_pos[:, [1, 3]], 0.0)  # frontal: no lateral, no yaw
    np.testing.assert_array_equal(s.t1_pos[:, 1], 0.0)
    (msg,) = [r.getMessage() for r in caplog.records]
    assert msg == (
        f"{path}: note: column(s) head_pitch_deg, head_x_disp_mm, head_z_disp_mm "
        "ignored for the scenario (not T1 motion input)"
    )
    # the trial's scenario is the file's
    got = prepare.trial_scenario(load_trial(path), DT, lead_in=1.0)
    for k in ("t", "veh_pos", "veh_vel", "veh_acc", "t1_pos", "t1_vel"):
        np.testing.assert_array_equal(getattr(got, k), getattr(s, k), err_msg=k)
    ref = measured_scenarios.from_t1_csv(path, DT)
    np.testing.assert_array_equal(ref.veh_acc, s.veh_acc)


@pytest.mark.parametrize("sev", ["8g", "12g"])
def test_t1_displacement_files_match_the_runs(sev):
    """``displacement/`` (experiments/nbdl_fit/t1_displacement.py) has T1 x and z for exactly
    the runs of its severity, on each run's own time base, starting at rest."""
    cols = read_commented_csv(NBDL / "displacement" / f"nbdl_{sev}_t1_displacement.csv")
    runs = sorted(f.stem.rsplit("_", 1)[1] for f in FILES if f"_{sev}_" in f.name)
    assert sorted(k.rsplit("_", 1)[1] for k in cols if k.startswith("t1_x_")) == runs
    assert sorted(k.rsplit("_", 1)[1] for k in cols if k.startswith("t1_z_")) == runs
    for run in runs:
        tr = load_trial(NBDL / f"nbdl_{sev}_frontal_{run}.csv")
        n = len(tr.t)
        np.testing.assert_allclose(cols["time_s"][:n], tr.t, atol=1e-9)
        x = cols[f"t1_x_disp_mm_{run}"]
        assert abs(x[0]) < 1.0 and np.all(np.isfinite(x))
        # T1 moves forward in the harness by several centimetres, less than the head does
        assert 40.0 < x.max() < tr.measured["head_x_disp_mm"].max()
