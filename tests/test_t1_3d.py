"""3-D T1-driven mode against closed-form kinematics (host side; no rollout is compiled).

The seat (the vehicle's x/y/z joints) is driven so that the T1 point, ``h`` above the seat and
turned with the torso by ``Rz(yaw) Ry(pitch) Rx(roll)``, follows the measured acceleration
(``measured_scenarios.from_t1_motion``). Checked here:

* the offset kinematics are the model's joint chain (native MuJoCo ``mj_kinematics``, 1e-12 m:
  the same trigonometry, so round-off only);
* the offset acceleration is the second derivative of the offset (central differences of
  step 1e-4 s on analytic angles: truncation ~1e-7 and round-off ~1e-8 m/s^2, tolerance 1e-6);
* a pure lateral T1 acceleration moves the seat by exactly that acceleration (bit-exact) and a
  constant one by 0.5 a t^2 (the trapezoidal double integral is exact for it: 1e-12 relative);
* a prescribed rotation with zero T1 acceleration moves the seat opposite to the offset's motion,
  and in general seat + offset follows the double integral of the input: to the discretisation
  error of the differentiation (central differences) and integration (trapezoid), second order
  in the step: 1.3e-5 m at dt = 1 ms for offsets of 0.1-0.17 m (measured; 5.2e-5 at 2 ms,
  3.2e-6 at 0.5 ms). Tolerance 5e-5 m at 1 ms, and the residual must shrink >= 3x per halving;
* without the optional columns the scenario is bit-identical to the planar formula the code had
  before they existed (kept below as ``_sagittal_reference``).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjx_rider import measured_scenarios, motion_formats
from mjx_rider import model as M
from mjx_rider.csvio import InputError, write_table
from mjx_rider.scenarios import running_integral

H = 0.55  # m, the model's seat-to-T1 height (asserted below)
DT = 1e-3
TOL_CHAIN_M = 1e-12
TOL_OFFSET_ACC = 1e-6  # m/s^2
TOL_SEAT_M = 5e-5  # m, at dt = 1 ms (module docstring)
EXAMPLE = Path(__file__).resolve().parents[1] / "experiments" / "data" / "t1_example.csv"


def _hump(t, t0, width):
    """0 outside [t0, t0 + width], sin^4 bump of height 1 inside (C3: no step in any
    derivative the kinematics use)."""
    s = np.clip((t - t0) / width, 0.0, 1.0)
    return np.sin(np.pi * s) ** 4


def _grid(dt=1e-4, end=1.0):
    return np.arange(0.0, end + dt / 2, dt)


# ---- the offset and the model's joint chain ---------------------------------------------------


@pytest.fixture(scope="module")
def model():
    return M.load()


def test_offset_is_the_models_joint_chain(model):
    m = model.mj
    d = mujoco.MjData(m)
    assert model.meta["anthropometry"]["seat_below_t1"] == H
    assert np.allclose(m.site("t1").pos - m.site("seat").pos, (0, 0, H))
    rng = np.random.default_rng(1)
    for pitch, roll, yaw in rng.uniform(-1.2, 1.2, (20, 3)):
        d.qpos[:] = m.qpos0
        d.qpos[model.qadr["veh_x"]], d.qpos[model.qadr["veh_y"]] = 0.3, -0.7
        d.qpos[model.qadr["t1_pitch"]] = pitch
        d.qpos[model.qadr["t1_roll"]] = roll
        d.qpos[model.qadr["veh_yaw"]] = yaw
        mujoco.mj_kinematics(m, d)
        got = d.site("t1").xpos - d.site("seat").xpos
        np.testing.assert_allclose(
            got, measured_scenarios.t1_offset(H, pitch, roll, yaw), atol=TOL_CHAIN_M
        )
        # the torso's orientation is Rz(yaw) Ry(pitch) Rx(roll), built by hand
        cy, sy, cp, sp, cr, sr = (f(a) for a in (yaw, pitch, roll) for f in (np.cos, np.sin))
        rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
        rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
        np.testing.assert_allclose(d.body("torso").xmat.reshape(3, 3), rz @ ry @ rx, atol=1e-12)


def test_offset_signs():
    """Pitch + moves T1 forward (+x), roll + to the right (-y), yaw turns the offset left."""
    assert measured_scenarios.t1_offset(H, 0.1, 0, 0)[0] > 0
    assert measured_scenarios.t1_offset(H, 0, 0.1, 0)[1] < 0
    x, y, _ = measured_scenarios.t1_offset(
        H, 0.2, 0, np.pi / 2
    )  # flexed, then turned 90 deg left: T1 at +y
    assert abs(x) < 1e-15 and y == pytest.approx(H * np.sin(0.2))


def test_offset_acceleration_is_the_second_derivative():
    t = np.linspace(0.0, 1.0, 201)
    w = np.array([3.0, 5.0, 2.0])  # rad/s
    amp = np.array([0.5, -0.3, 0.8])  # rad
    ang = amp * np.sin(w * t[:, None])
    d1 = amp * w * np.cos(w * t[:, None])
    d2 = -amp * w**2 * np.sin(w * t[:, None])
    got = measured_scenarios._offset_acceleration(H, ang, d1, d2)
    e = 1e-4

    def off(tt):
        return measured_scenarios.t1_offset(H, *(amp * np.sin(w * tt[:, None])).T)

    want = (off(t + e) - 2 * off(t) + off(t - e)) / e**2
    np.testing.assert_allclose(got, want, atol=TOL_OFFSET_ACC)


# ---- closed-form seat motion ----------------------------------------------------------------


def test_pure_lateral_acceleration_moves_the_seat_exactly():
    t = _grid()
    zero = np.zeros_like(t)
    ay = 3.0 * _hump(t, 0.1, 0.5)
    s = measured_scenarios.from_t1_motion(
        "lat", measured_scenarios.T1Motion(t, zero, zero, zero, ay=ay), DT, 0.2, H
    )
    ev = s.t >= 0
    np.testing.assert_array_equal(s.veh_acc[ev, 1], np.interp(s.t[ev], t, ay))
    for a in (s.veh_pos, s.veh_vel, s.veh_acc):
        np.testing.assert_array_equal(a[:, [0, 2, 3]], 0.0)
    np.testing.assert_array_equal(s.t1_pos, 0.0)
    np.testing.assert_array_equal(s.t1_vel, 0.0)
    assert s.t1_drive == 1.0
    vy = running_integral(s.veh_acc[ev, 1], DT)
    np.testing.assert_array_equal(s.veh_vel[ev, 1], vy)
    np.testing.assert_array_equal(s.veh_pos[ev, 1], running_integral(vy, DT))
    # a constant lateral acceleration: y = a t^2 / 2 (exact for the trapezoid rule)
    c = measured_scenarios.from_t1_motion(
        "c", measured_scenarios.T1Motion(t, zero, zero, zero, ay=zero + 2.0), DT, 0.0, H
    )
    np.testing.assert_allclose(c.veh_pos[:, 1], 0.5 * 2.0 * c.t**2, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(c.veh_vel[:, 1], 2.0 * c.t, rtol=1e-12, atol=1e-15)


def _seat_residual(s: measured_scenarios.Scenario, t, acc_fn):
    """max |seat + offset - (seat + offset)(0) - double integral of the T1 acceleration| (m)."""
    ev = s.t >= -1e-12
    ang = np.concatenate([s.t1_pos, s.veh_pos[:, 3:4]], 1)[ev]
    t1 = s.veh_pos[ev, :3] + measured_scenarios.t1_offset(H, *ang.T)
    return np.abs(t1 - t1[0] - acc_fn(s.t[ev])).max(0)


def test_roll_with_zero_acceleration_moves_the_seat_opposite_to_the_offset():
    t = _grid()
    zero = np.zeros_like(t)
    roll = 10.0 * _hump(t, 0.1, 0.6)
    s = measured_scenarios.from_t1_motion(
        "roll", measured_scenarios.T1Motion(t, zero, zero, zero, roll_deg=roll), DT, 0.1, H
    )
    ev = s.t >= -1e-12
    phi = np.deg2rad(np.interp(s.t[ev], t, roll))
    np.testing.assert_allclose(s.t1_pos[ev, 1], phi, atol=1e-15)
    # the seat moves left (+y) and up by what the rolled offset moved right and down
    want = np.stack([0 * phi, H * np.sin(phi), H * (1 - np.cos(phi))], 1)
    err = np.abs(s.veh_pos[ev, :3] - s.veh_pos[ev, :3][0] - want).max(0)
    print(f"\nroll 10 deg: seat vs closed form max error {err} m (offset moves 0.096 m)")
    assert err[0] == 0.0 and err.max() < TOL_SEAT_M
    assert np.ptp(want[:, 1]) > 0.09  # the effect is ~2000x the tolerance


@pytest.mark.parametrize("dt", [2e-3, 1e-3, 5e-4])
def test_oblique_input_t1_point_follows_the_input(dt):
    """Acceleration in x, y, z, with pitch, roll and yaw: seat + offset = the double integral
    of the input (closed form for sin^4 bumps is awkward: the fine-grid trapezoid stands in)."""
    t = _grid()
    a = np.stack([-20.0 * _hump(t, 0.1, 0.3), 8.0 * _hump(t, 0.05, 0.4), 3 * _hump(t, 0.2, 0.2)])
    ang = (20 * _hump(t, 0.2, 0.5), -10 * _hump(t, 0.1, 0.6), 30 * _hump(t, 0.05, 0.7))
    motion = measured_scenarios.T1Motion(
        t, a[0], a[2], ang[0], ay=a[1], roll_deg=ang[1], yaw_deg=ang[2]
    )
    s = measured_scenarios.from_t1_motion("oblique", motion, dt, 0.1, H)
    fine = np.stack([running_integral(running_integral(c, 1e-4), 1e-4) for c in a], 1)

    def integral(tt):
        return np.stack([np.interp(tt, t, c) for c in fine.T], 1)

    err = _seat_residual(s, t, integral)
    print(f"\ndt {dt * 1e3:g} ms: T1 point vs double integral of the input, max error {err} m")
    scale = (dt / DT) ** 2
    assert err.max() < TOL_SEAT_M * max(scale, 1.0)
    np.testing.assert_allclose(
        s.veh_pos[s.t >= 0, 3], np.deg2rad(np.interp(s.t[s.t >= 0], t, ang[2])), atol=1e-15
    )


def test_discretisation_error_is_second_order():
    t = _grid()
    zero = np.zeros_like(t)
    motion = measured_scenarios.T1Motion(
        t,
        zero,
        zero,
        20 * _hump(t, 0.2, 0.5),
        ay=zero,
        roll_deg=-10 * _hump(t, 0.1, 0.6),
        yaw_deg=30 * _hump(t, 0.05, 0.7),
    )
    errs = [
        _seat_residual(
            measured_scenarios.from_t1_motion("x", motion, dt, 0.1, H),
            t,
            lambda tt: np.zeros((len(tt), 3)),
        ).max()
        for dt in (2e-3, 1e-3, 5e-4)
    ]
    print(f"\nresidual at dt 2, 1, 0.5 ms: {errs}")
    assert errs[1] < TOL_SEAT_M
    assert errs[0] / errs[1] > 3 and errs[1] / errs[2] > 3


def test_lead_in_holds_the_first_posture():
    t = _grid(1e-3, 0.5)
    one = np.ones_like(t)
    motion = measured_scenarios.T1Motion(
        t, 0 * t, 0 * t, 5 * one, ay=0 * t, roll_deg=-3 * one, yaw_deg=7 * one
    )
    s = measured_scenarios.from_t1_motion("x", motion, DT, 0.25, H)
    lead = s.t < 0
    assert lead.sum() == 250
    np.testing.assert_allclose(s.t1_pos[lead], np.deg2rad([5.0, -3.0]) * np.ones((250, 2)))
    np.testing.assert_array_equal(s.t1_vel[lead], 0.0)
    np.testing.assert_allclose(s.veh_pos[lead, 3], np.deg2rad(7.0))
    np.testing.assert_array_equal(s.veh_vel[lead], 0.0)
    np.testing.assert_array_equal(s.veh_acc[lead], 0.0)


# ---- the planar case is unchanged -------------------------------------------------------------


def _sagittal_reference(t, ax, az, pitch_deg, dt, lead_in, h):
    """The planar T1 kinematics as written before the 3-D columns (commit a09d80b), verbatim
    in its arithmetic: veh_pos, veh_vel, veh_acc, t1_pos, t1_vel."""
    t_ev = dt * np.arange(int(np.floor((t[-1] - t[0]) / dt)) + 1)
    ax = np.interp(t_ev + t[0], t, ax)
    az = np.interp(t_ev + t[0], t, az)
    th = np.deg2rad(np.interp(t_ev + t[0], t, pitch_deg))
    th_d = np.gradient(th, dt)
    th_dd = np.gradient(th_d, dt)
    ox = h * (np.cos(th) * th_dd - np.sin(th) * th_d**2)
    oz = h * (-np.sin(th) * th_dd - np.cos(th) * th_d**2)
    sx, sz = ax - ox, az - oz
    vx, vz = running_integral(sx, dt), running_integral(sz, dt)
    x, zz = running_integral(vx, dt), running_integral(vz, dt)
    zero = np.zeros_like(t_ev)
    pos, vel = np.stack([x, zero, zz, zero], 1), np.stack([vx, zero, vz, zero], 1)
    acc = np.stack([sx, zero, sz, zero], 1)
    n = round(lead_in / dt)
    tl = -lead_in + dt * np.arange(n)
    v0 = vel[0].copy()
    v0[3] = 0.0
    out = (
        np.concatenate([pos[0] + (tl[:, None] - 0.0) * v0, pos]),
        np.concatenate([np.repeat(v0[None], n, 0), vel]),
        np.concatenate([np.zeros((n, 4)), acc]),
        np.stack([np.concatenate([np.full(n, th[0]), th]), np.zeros(n + len(th))], 1),
        np.stack([np.concatenate([np.zeros(n), th_d]), np.zeros(n + len(th))], 1),
    )
    return out


def _assert_bit_identical(s: measured_scenarios.Scenario, ref) -> None:
    for name, a, b in zip(
        ("veh_pos", "veh_vel", "veh_acc", "t1_pos", "t1_vel"),
        (s.veh_pos, s.veh_vel, s.veh_acc, s.t1_pos, s.t1_vel),
        ref,
    ):
        assert a.shape == b.shape, name
        np.testing.assert_array_equal(a, b, err_msg=name)


def test_planar_file_is_bit_identical_to_the_planar_formula(tmp_path):
    rng = np.random.default_rng(4)
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, 600))  # non-uniform, from t0 > 0
    ax = -40 * _hump(t, t[0] + 0.1, 0.2) + rng.normal(0, 0.5, t.size)
    az = 5 * _hump(t, t[0] + 0.15, 0.2)
    pitch = 12 * _hump(t, t[0] + 0.1, 0.4)
    p = write_table(
        tmp_path / "planar.csv",
        {"time_s": t, "t1_ax_mps2": ax, "t1_az_mps2": az, "t1_pitch_deg": pitch},
    )
    s = measured_scenarios.from_t1_csv(p, DT, lead_in=0.3, t1_height=H)
    _assert_bit_identical(s, _sagittal_reference(t, ax, az, pitch, DT, 0.3, H))
    # the array entry points agree, and zero-valued optional columns change nothing
    s2 = measured_scenarios.from_t1_arrays("planar", t, ax, az, pitch, DT, 0.3, H)
    _assert_bit_identical(s2, _sagittal_reference(t, ax, az, pitch, DT, 0.3, H))
    z = np.zeros_like(t)
    p3 = write_table(
        tmp_path / "zeros.csv",
        {
            "time_s": t,
            "t1_ax_mps2": ax,
            "t1_az_mps2": az,
            "t1_pitch_deg": pitch,
            "t1_ay_mps2": z,
            "t1_roll_deg": z,
            "t1_yaw_deg": z,
        },
    )
    _assert_bit_identical(
        measured_scenarios.from_t1_csv(p3, DT, 0.3, H),
        _sagittal_reference(t, ax, az, pitch, DT, 0.3, H),
    )


def test_example_file_is_bit_identical_to_the_planar_formula():
    c = motion_formats.load_t1_motion(EXAMPLE).columns
    ref = _sagittal_reference(
        c["time_s"], c["t1_ax_mps2"], c["t1_az_mps2"], c["t1_pitch_deg"], DT, 1.0, H
    )
    _assert_bit_identical(measured_scenarios.from_t1_csv(EXAMPLE, DT), ref)


# ---- the format's checks on the new columns ----------------------------------------------------


def test_t1_yaw_must_be_unwrapped(tmp_path):
    t = np.arange(0, 0.1, 0.01)
    yaw = np.where(t > 0.05, -179.0, 179.0) * (t > 0.0)
    z = np.zeros_like(t)
    p = write_table(
        tmp_path / "yaw.csv",
        {"time_s": t, "t1_ax_mps2": z, "t1_az_mps2": z, "t1_pitch_deg": z, "t1_yaw_deg": yaw},
    )
    with pytest.raises(InputError) as info:
        measured_scenarios.from_t1_csv(p, DT)
    msg = str(info.value)
    assert msg.startswith(f"{p}, row 8, column 't1_yaw_deg': value '-179' jumps by -358"), msg
    assert "unwrapped" in msg
