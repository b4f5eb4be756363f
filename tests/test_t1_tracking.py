"""The simulated T1 point follows a smooth 3-D T1 input (native MuJoCo, the library's plant).

The oracle loop of ``tests/test_native.py``: ``mujoco.mj_step`` on the model, each step the
library's own plant step (``plant.plant_step``, jitted, float64: here it matters for the
vehicle drive and the prescribed torso rotation) on native MuJoCo's state. Input: sin^4 bumps
(C3, no step in the angular acceleration) of -3 g forward, +2 g lateral and +0.5 g vertical T1
acceleration, 15 deg of flexion, 10 deg of roll to the left and 10 deg of yaw to the left,
0.8 s after a 0.3 s lead-in, passive rider without the chin-chest contact. Measured
(mujoco 3.17.0, dt = 1 ms, 2026-12-15):

* the T1 site's acceleration (second differences of its position: exactly the integrator's
  acceleration for semi-implicit Euler) against the input, t >= 0: max error 0.27 / 0.37 /
  0.21 m/s^2 along x / y / z for a peak input of 29.4 m/s^2 (~1 %);
* T1's orientation: max 0.19 deg from the input (pitch; roll 0.12, yaw 0.02).

The residual is the plant's finite tracking, not the kinematics: the torso hinges follow their
reference through a 20 Hz PD without acceleration feed-forward (so the inertial torque of the
3 g seat acceleration on the 46 kg torso deflects them by ~0.2 deg), and the vehicle's
feed-forward is the rigid carried mass times the seat acceleration (the torso's and head's
motion relative to the seat is left to its 8 Hz PD). Tolerances: 1.0 m/s^2 (~3x the
measured error; 3.4 % of the peak input) and 0.5 deg. Ignoring the torso rotation in the seat
motion would be off by the offset's acceleration, 15 m/s^2 here: the test asserts that this is
>= 10x the tolerance. The kinematic identity T1 = seat + ``t1_offset`` holds in the simulated
state to round-off (1e-12 m).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from _helpers import strong

from mjx_rider import measured_scenarios, plant, rollout
from mjx_rider.model import load
from mjx_rider.params import passive_params

G0 = 9.80665
TOL_ACC = 1.0  # m/s^2 (module docstring)
TOL_ANGLE_DEG = 0.5
LEAD_IN = 0.3  # s


def _hump(t, t0, width):
    s = np.clip((t - t0) / width, 0.0, 1.0)
    return np.sin(np.pi * s) ** 4


def _motion() -> measured_scenarios.T1Motion:
    t = np.arange(0.0, 0.8 + 5e-4, 1e-3)
    return measured_scenarios.T1Motion(
        t,
        ax=-3 * G0 * _hump(t, 0.1, 0.3),
        az=0.5 * G0 * _hump(t, 0.15, 0.3),
        pitch_deg=15 * _hump(t, 0.1, 0.6),
        ay=2 * G0 * _hump(t, 0.05, 0.3),
        roll_deg=-10 * _hump(t, 0.1, 0.6),
        yaw_deg=10 * _hump(t, 0.1, 0.6),
    )


def _native(model, p, scen):
    """T1 site position, seat site position, torso xmat and qpos before each step."""
    m = model.mj
    st = plant.structure(model)
    step = jax.jit(lambda p, s, sens, ref: plant.plant_step(st, plant.DEFAULTS, p, s, sens, ref))
    d = mujoco.MjData(m)
    drive = scen.drive()
    refs = [
        np.asarray(x)
        for x in (drive.veh_pos, drive.veh_vel, drive.veh_acc, drive.t1_pos, drive.t1_vel)
    ]
    t1_drv = jnp.asarray(float(drive.t1_drive))
    d.qpos[:] = m.qpos0
    d.qpos[st.q_veh] = refs[0][0]
    d.qpos[st.q_t1] = float(drive.t1_drive) * refs[3][0]
    d.qvel[:] = 0.0
    d.qvel[st.v_veh] = refs[1][0]
    mujoco.mj_kinematics(m, d)
    ang0 = plant.head_angles(jnp.asarray(d.xmat[model.head_body].reshape(3, 3))).at[2].set(0.0)
    state = plant.plant_init(
        st, p, ang0, int(np.ceil(rollout.Settings().max_delay / model.dt)), jnp.float64
    )
    t1, seat, torso, qpos = [], [], [], []
    for k in range(scen.steps):
        mujoco.mj_forward(m, d)
        t1.append(d.site("t1").xpos.copy())
        seat.append(d.site("seat").xpos.copy())
        torso.append(d.body("torso").xmat.reshape(3, 3).copy())
        qpos.append(d.qpos.copy())
        sens = plant.read_sensors(st, d, d.ten_length, d.ten_velocity, d.qpos, d.qvel)
        state, out = step(
            p, state, sens, plant.Reference(*(jnp.asarray(r[k]) for r in refs), t1_drv)
        )
        d.ctrl[:] = np.asarray(out.ctrl)
        d.qfrc_applied[:] = np.asarray(out.qfrc_applied)
        mujoco.mj_step(m, d)
    return np.array(t1), np.array(seat), np.array(torso), np.array(qpos)


@pytest.fixture(scope="module")
def run():
    model = load()
    motion = _motion()
    scen = measured_scenarios.from_t1_motion("smooth_3d", motion, model.dt, LEAD_IN)
    # without the chin-chest contact: with it (default_params since 2026-12-23) the passive head
    # strikes the chest in this input, and the jolt raises the T1 error to 2.3 / 2.7 / 1.2 m/s^2,
    # which this test of the seat drive is not about
    t1, seat, torso, qpos = _native(model, strong(passive_params(chin_stiffness=0.0)), scen)
    return model, motion, scen, t1, seat, torso, qpos


def test_kinematic_identity_in_the_simulated_state(run):
    model, _, _, t1, seat, _, qpos = run
    q = model.qadr
    off = measured_scenarios.t1_offset(
        model.meta["anthropometry"]["seat_below_t1"],
        qpos[:, q["t1_pitch"]],
        qpos[:, q["t1_roll"]],
        qpos[:, q["veh_yaw"]],
    )
    np.testing.assert_allclose(t1 - seat, off, atol=1e-12)


def test_t1_acceleration_follows_the_input(run):
    model, motion, scen, t1, _, _, _ = run
    dt = model.dt
    acc = (t1[2:] - 2 * t1[1:-1] + t1[:-2]) / dt**2
    tt = scen.t[1:-1]
    ev = tt >= 0
    want = np.stack([np.interp(tt[ev], motion.t, c) for c in (motion.ax, motion.ay, motion.az)], 1)
    err = np.abs(acc[ev] - want).max(0)
    # what following the T1 acceleration with the seat, ignoring the rotation, would cost
    ang = np.deg2rad(
        np.stack(
            [
                np.interp(scen.t, motion.t, a)
                for a in (motion.pitch_deg, motion.roll_deg, motion.yaw_deg)
            ]
        )
    )
    off = measured_scenarios.t1_offset(model.meta["anthropometry"]["seat_below_t1"], *ang)
    off_acc = np.abs((off[2:] - 2 * off[1:-1] + off[:-2]) / dt**2).max(0)
    print(
        f"\nT1 acceleration error max {err} m/s^2 (peak input {np.abs(want).max(0)}); "
        f"offset acceleration peak {off_acc}"
    )
    assert np.abs(want).max() > 29.0  # the 3 g bump is in the window
    assert np.all(err < TOL_ACC), err
    assert off_acc.max() > 10 * TOL_ACC


def test_t1_orientation_follows_the_input(run):
    _, motion, scen, _, _, torso, _ = run
    pitch = np.arcsin(-torso[:, 2, 0])
    roll = np.arctan2(torso[:, 2, 1], torso[:, 2, 2])
    yaw = np.arctan2(torso[:, 1, 0], torso[:, 0, 0])
    got = np.rad2deg(np.stack([pitch, roll, yaw], 1))
    want = np.stack(
        [
            np.interp(np.maximum(scen.t, 0), motion.t, a)
            for a in (motion.pitch_deg, motion.roll_deg, motion.yaw_deg)
        ],
        1,
    )
    err = np.abs(got - want).max(0)
    print(f"\nT1 orientation error max {err} deg (pitch, roll, yaw)")
    assert np.ptp(want, 0).min() > 9.0
    assert np.all(err < TOL_ANGLE_DEG), err
