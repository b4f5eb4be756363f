"""The NBDL runs' head displacement relative to T1 in ``mjx-rider validate``
(``validation.dynamics``): the measured one read from the runs' CSVs and ``displacement/``, the
model's from recorded states, and their ISO/TS 18571 rating. Host side, no rollout."""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import jax
import numpy as np
import pytest
from mujoco import mjx

from mjx_rider import scenarios as sc
from mjx_rider.errors import InputError
from mjx_rider.model import GROUPS, load
from mjx_rider.rollout import Outputs
from mjx_rider.validation import dynamics

ROOT = Path(__file__).resolve().parents[1]
NBDL = ROOT / "experiments" / "data" / "nbdl"
DT = 1e-3


def test_measured_head_relative_to_t1_is_head_minus_t1_on_the_model_time_base():
    runs = dynamics.nbdl_runs(NBDL, DT, limit=1)
    assert [r.name for r in runs] == ["nbdl_8g_frontal_1587", "nbdl_12g_frontal_1607"]
    for r in runs:
        assert r.head_rel_t1.shape == (len(r.t), 2)
        # independent read of the same files: the trial's and the displacement file's columns
        trial = dynamics.read_commented_csv(r.path)
        t1 = dynamics.read_commented_csv(
            NBDL / "displacement" / f"nbdl_{r.severity}_t1_displacement.csv")
        run = r.name.rsplit("_", 1)[1]
        # the model's 1 ms samples are every other 0.5 ms sample of the source
        want_x = (trial["head_x_disp_mm"] - t1[f"t1_x_disp_mm_{run}"][: len(trial["time_s"])])[::2]
        want_z = (trial["head_z_disp_mm"] - t1[f"t1_z_disp_mm_{run}"][: len(trial["time_s"])])[::2]
        n = len(r.t)
        np.testing.assert_allclose(r.head_rel_t1[:, 0], want_x[:n], atol=1e-9)
        np.testing.assert_allclose(r.head_rel_t1[:, 1], want_z[:n], atol=1e-9)
        assert r.head_rel_t1[:, 0].max() > 100.0  # the head ends well forward of T1


def test_without_a_displacement_file_the_runs_have_none(tmp_path):
    shutil.copy(NBDL / "nbdl_8g_frontal_1587.csv", tmp_path)
    (run,) = dynamics.nbdl_runs(tmp_path, DT)
    assert run.head_rel_t1 is None


def test_a_displacement_file_without_the_run_is_a_clear_error(tmp_path):
    shutil.copy(NBDL / "nbdl_8g_frontal_1587.csv", tmp_path)
    (tmp_path / "displacement").mkdir()
    bad = tmp_path / "displacement" / "nbdl_8g_t1_displacement.csv"
    bad.write_text("# a comment\ntime_s,t1_x_disp_mm_1588,t1_z_disp_mm_1588\n0,0,0\n0.0005,0,0\n")
    with pytest.raises(InputError, match=r"nbdl_8g_t1_displacement.csv: no column "
                                         r"'t1_x_disp_mm_1587' for nbdl_8g_frontal_1587.csv"):
        dynamics.nbdl_runs(tmp_path, DT)


def _mjx_rel(model, qpos):
    """Head centre of mass minus the ``t1`` site (mm, x and z) by MJX's kinematics: another
    implementation than the native ``mj_kinematics`` that ``head_rel_t1`` uses."""
    mx = mjx.put_model(model.mj)
    site = model.mj.site("t1").id

    def one(q):
        d = mjx.kinematics(mx, mjx.make_data(mx).replace(qpos=q))
        d = mjx.com_pos(mx, d)
        rel = d.xipos[model.head_body] - d.site_xpos[site]
        return 1e3 * rel[np.array([0, 2])]

    return np.asarray(jax.vmap(one)(qpos))


def test_model_displacement_rates_one_against_itself_and_less_when_shifted():
    model = load("rider")
    t = np.arange(-0.2, 0.3, DT)  # scenario time, 0.2 s lead-in
    n, n_lead = len(t), 200
    qpos = np.tile(model.mj.qpos0, (n, 1))
    s = np.clip(t / 0.2, 0.0, 1.0)
    qpos[:, model.qadr["neck_pitch"]] = 1.0 * s**2  # the neck flexes after onset
    qpos[:, model.qadr["head_pitch"]] = -0.3 * s
    tm = t[n_lead:] - t[n_lead]
    rel = _mjx_rel(model, qpos[n_lead:])
    meas = dynamics.NBDLRun("x", "8g", Path("x.csv"), tm, np.zeros(len(tm)), rel - rel[0])
    z = np.zeros
    out = Outputs(t=t - t[0], head=z((n, 3)), t1=z((n, 2)), neck_angles=z((n, 6)),
                  activation=z((n, len(GROUPS))), activation_side=z((n, 2)), forces=z((n, 0)),
                  qpos=qpos, muscle_activation=z((n, 0)), vehicle_error=z(n))
    run = dynamics.Run(replace(sc.braking(DT, 0.2), t=t, phases=()), out, 0, -1)
    m = dynamics.nbdl_metrics(run, meas, model)
    assert m["iso18571_x"] == pytest.approx(1.0, abs=1e-6)
    assert m["iso18571_z"] == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_allclose(m["model_x_mm"], rel[:, 0] - rel[0, 0], atol=1e-6)
    late = meas._replace(head_rel_t1=np.roll(meas.head_rel_t1, 30, axis=0))
    late.head_rel_t1[:30] = 0.0
    m = dynamics.nbdl_metrics(run, late, model)
    assert m["iso18571_x"] < 0.95 and m["iso18571_z"] < 0.95
    # without a model (or recorded states) the displacement is not rated
    assert "iso18571_x" not in dynamics.nbdl_metrics(run, meas)


def test_validate_draws_the_displacement_figure_only_with_the_data(tmp_path):
    from mjx_rider.validation import report

    t = np.linspace(0.0, 0.3, 301)
    run = {"severity": "8g", "t": t, "measured_pitch": 0 * t, "model_pitch": 0 * t}
    with_disp = {**run, **{f"{w}_{c}_mm": 100 * t for w in ("model", "measured")
                           for c in ("x", "z")}}
    per_run = {("a", "default"): with_disp, ("b", "default"): {**with_disp, "severity": "12g"}}
    assert report.plot_nbdl(tmp_path, per_run) == ["nbdl_head_pitch.png",
                                                    "nbdl_head_displacement.png"]
    assert (tmp_path / "nbdl_head_displacement.png").stat().st_size > 10_000
    per_run[("b", "default")] = {**run, "severity": "12g"}  # one run without: no figure
    assert report.plot_nbdl(tmp_path / ".", per_run) == ["nbdl_head_pitch.png"]
