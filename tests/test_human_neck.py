"""Issue 9's plant against independent oracles: the adopted neck model's structure, one "g",
the impact-pulse builder (closed form), the T1 loader on the NBDL files (their head columns are
read and ignored), the calibrated strength (LP of ``mjx_rider.strength``) and the physical
divergence rule. The stability rollouts are in ``test_stability.py``."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest

from mjx_rider import model as M
from mjx_rider import motion_formats, passive, pulses, strength
from mjx_rider import params as rp
from mjx_rider import scenarios as sc
from mjx_rider.csvio import write_table
from mjx_rider.motion_formats import G0
from mjx_rider.validation import default_nbdl_dir

NBDL = default_nbdl_dir()


@pytest.fixture(scope="module")
def model():
    return M.load()


# --- the model ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["rider", "rider_helmet"])
def test_neck_chain_and_no_constraints(name):
    """C7..C2 on 3 hinges, the atlas turning in yaw only, the skull in pitch and roll; no
    contacts, limits or equality constraints (MJX skips its solver: MJX-NOTES trap 3)."""
    m = M.load(name)
    mj = m.mj
    assert m.neck_dofs == M.NECK_DOFS == ("neck_pitch", "neck_roll", "neck_yaw", "atlas_yaw",
                                          "head_pitch", "head_roll")
    body_of = {j: mj.body(mj.jnt_bodyid[mj.joint(j).id]).name for j in M.NECK_DOFS}
    assert body_of == {"neck_pitch": "neck", "neck_roll": "neck", "neck_yaw": "neck",
                       "atlas_yaw": "atlas", "head_pitch": "head", "head_roll": "head"}
    assert mj.body("atlas").parentid == mj.body("neck").id
    assert mj.body("head").parentid == mj.body("atlas").id
    np.testing.assert_allclose(mj.jnt_axis[mj.joint("atlas_yaw").id], [0, 0, 1])
    assert mj.neq == 0 and not np.any(mj.jnt_limited)
    d = mujoco.MjData(mj)
    mujoco.mj_forward(mj, d)
    assert d.nefc == 0 and d.ncon == 0
    # obliquus capitis inferior (C2 -> C1) and longus colli's C1 slip act now; only the two
    # intra-cervical multifidus fascicles (every point on C7..C2) are left out
    assert {"obl_cap_inf_R", "obl_cap_inf_L", "long_col_c1c5_R"} <= set(m.muscle_names)
    assert sorted(x["name"].split("/")[0] for x in m.meta["excluded_muscles"]) == sorted(
        ["multifidus_sup_c67c2", "multifidus_sup_c67c2_L", "multifidus_deep_c56c3",
         "multifidus_deep_c56c3_L"])


def test_no_fibre_beyond_optimal_length_at_neutral(model):
    """The neutral tendon slack rule (models/README.md, *Muscles*), checked on MuJoCo's own
    tendon lengths: l_norm <= 1 at neutral for every muscle. Tolerance 2e-4: the MJCF writes
    site and body positions with 6 significant digits (~1e-6 m on coordinates of ~0.1-1 m), a
    path of 2-4 segments is then off by a few 1e-6 m, and the shortest fibre is 2 cm."""
    from mjx_rider import muscle

    d = mujoco.MjData(model.mj)
    mujoco.mj_forward(model.mj, d)
    ln, _ = muscle.fibre_state(d.ten_length[: model.nmus], 0.0, model.lopt, model.lts,
                               model.pennation)
    assert float(np.max(ln)) <= 1.0 + 2e-4
    changed = [x for x in model.meta["muscles"] if "lts_source" in x]
    assert {"levator_scap_R", "stern_mast_R", "trap_acr_R"} <= {x["name"] for x in changed}
    assert all(x["lts"] > x["lts_source"] for x in changed)  # only ever lengthened


def test_one_g(model):
    """Standard gravity everywhere: the MJCF, the scenarios' g unit, the CSV documentation."""
    assert G0 == 9.80665
    for name in ("rider", "rider_helmet"):
        np.testing.assert_array_equal(M.load(name).mj.opt.gravity, [0.0, 0.0, -G0])
    assert sc.sled(model.dt).veh_acc[:, 0].max() == pytest.approx(1.7 * G0, rel=1e-12)
    w = np.sqrt(0.8 * G0 / 5.0)
    assert sc.circle(model.dt).veh_vel[-1, 3] == pytest.approx(w, rel=1e-12)
    assert sc.braking(model.dt, 0.4).veh_acc[:, 0].min() == pytest.approx(-0.4 * G0, rel=1e-12)


def test_long_braking_holds_its_plateau_and_ends_at_rest(model):
    """``braking_0.4g_4s`` (the smoothness rows' steady phase, beyond the paper): 0.4 g from
    the end of the 50 ms on-ramp to the start of the off-ramp 4 s after onset, and the vehicle
    at rest after it (v0 = a (duration - ramp), the trapezoid's area), under its own name."""
    s, short = sc.get("braking_0.4g_4s", model.dt), sc.get("braking_0.4g", model.dt)
    assert (s.name, short.name) == ("braking_0.4g_4s", "braking_0.4g")
    a, t = s.veh_acc[:, 0], s.t
    on = t[np.isclose(a, -0.4 * G0, rtol=1e-9)]
    assert on[0] == pytest.approx(0.05, abs=1.5 * model.dt)
    assert on[-1] == pytest.approx(3.95, abs=1.5 * model.dt)
    v0 = 0.4 * G0 * (4.0 - 0.05)
    assert s.veh_vel[np.searchsorted(t, -0.5), 0] == pytest.approx(v0, rel=1e-9)
    assert abs(s.veh_vel[-1, 0]) < 1e-3 * v0
    assert s.phases[0][:2] == pytest.approx((0.0, 3.95))


# --- impact pulses --------------------------------------------------------------------------


@pytest.mark.parametrize("g", [5.0, 15.0])
def test_frontal_pulse_closed_form(model, g):
    s = pulses.frontal(model.dt, g)
    assert s.t1_drive == 1.0 and np.all(s.t1_pos == 0.0)
    ax = s.veh_acc[:, 0]
    assert ax.min() == pytest.approx(-g * G0, rel=1e-3)
    on = (s.t >= 0) & (s.t <= pulses.DURATION_S)
    assert np.all(ax[~on] == 0.0)
    dv = 2 * g * G0 * pulses.DURATION_S / np.pi  # integral of a half-sine
    assert s.veh_vel[-1, 0] == pytest.approx(-dv, rel=2e-3)
    assert sc.get(f"pulse_frontal_{g:g}g", model.dt).steps == s.steps


def test_lateral_pulse_drives_the_seat_sideways(model):
    s = pulses.lateral(model.dt, 7.0)
    assert s.t1_drive == 1.0 and np.all(s.t1_pos == 0.0) and np.all(s.t1_vel == 0.0)
    assert s.veh_acc[:, 1].max() == pytest.approx(7 * G0, rel=1e-3)
    assert np.all(s.veh_acc[:, [0, 2, 3]] == 0.0)
    assert s.veh_vel[-1, 1] == pytest.approx(2 * 7 * G0 * pulses.DURATION_S / np.pi, rel=2e-3)
    with pytest.raises(Exception, match="pulse peak"):
        pulses.lateral(model.dt, -1.0)


# --- the NBDL files as T1 input -------------------------------------------------------------


@pytest.mark.skipif(NBDL is None, reason="NBDL data (shared/data/nbdl) not available")
def test_nbdl_file_is_a_t1_scenario_and_its_head_columns_are_ignored(model, tmp_path):
    path = sorted(NBDL.glob("nbdl_12g_frontal_*.csv"))[0]
    tab = motion_formats.load_t1_motion(path)
    assert {"head_pitch_deg", "head_x_disp_mm", "head_z_disp_mm"} <= set(tab.columns)
    # oracle: the same file with the head columns removed gives the same scenario
    cols = {k: tab.columns[k] for k in ("time_s", *motion_formats.T1_MOTION_COLUMNS)
            if k in tab.columns}
    bare = tmp_path / path.name
    write_table(bare, cols)
    a, b = sc.get(str(path), model.dt), sc.get(str(bare), model.dt)
    assert a.t1_drive == 1.0 and a.steps == b.steps
    for k in ("veh_pos", "veh_vel", "veh_acc", "t1_pos", "t1_vel"):
        np.testing.assert_allclose(getattr(a, k), getattr(b, k), rtol=0, atol=1e-9)


# --- strength and divergence ----------------------------------------------------------------


def test_calibrated_strength_within_one_sd_of_fice(model):
    scales = dict(zip(M.GROUPS, rp.CALIBRATED_STRENGTH))
    np.testing.assert_allclose(np.asarray(rp.default_params().strength),
                               rp.CALIBRATED_STRENGTH, rtol=1e-6)  # float32 or float64
    t = strength.strength_table(model.mj, model.meta, strength.LoadOptions(scales=scales))
    z = strength.within_sd(t["principal"])
    assert all(abs(v) <= 1.0 for v in z.values()), z


def test_divergence_is_judged_on_joint_angles(model):
    """A head at 100 deg of flexion, within every joint's range, is a rider; a joint far past
    the angle where its passive moment reaches 150 N m, or turning at 200 rad/s, is not."""
    p = passive.load_params(dofs=model.neck_dofs)
    i, j = model.neck_dofs.index("neck_pitch"), model.neck_dofs.index("head_pitch")
    q = np.zeros(6)
    q[i], q[j] = np.deg2rad(70), np.deg2rad(30)
    assert not bool(passive.diverged(q, np.zeros(6), p))
    xp, _ = passive.cap_angles(p)
    q2 = np.zeros(6)
    q2[i] = float(xp[i]) + passive.DIVERGE_MARGIN + 0.01
    assert bool(passive.diverged(q2, np.zeros(6), p))
    assert bool(passive.diverged(np.zeros(6), np.full(6, 200.0), p))
    # every calibrated cap lies beyond the passive range of motion (>= 60 deg past neutral for
    # the lower joint's flexion)
    assert float(np.rad2deg(xp[i])) > 60.0


def test_calibrated_file_matches_the_model(model):
    data = json.loads((M.models_dir() / "passive_data" / "calibrated.json").read_text())
    assert tuple(data["dofs"]) == M.NECK_DOFS
