"""Head orientation (``mjx_rider.orientation``) against hand-built rotation matrices and MuJoCo.

Oracles: rotation matrices written out element by element (not through the module's own
``rot_*``), native MuJoCo's head ``xmat`` for the rider MJCF, and central finite differences.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_rider import orientation
from mjx_rider.model import load

DEG = np.pi / 180


def Rx(a):  # hand-written: + turns y towards z
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def Ry(a):  # + turns z towards x
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def Rz(a):  # + turns x towards y
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _angles(R, heading=0.0):
    return np.asarray(orientation.head_orientation(jnp.asarray(R), heading)) / DEG


def test_neutral_is_zero():
    np.testing.assert_allclose(_angles(np.eye(3)), 0.0, atol=1e-12)


@pytest.mark.parametrize("deg", [1, 30, 60, 89, 90, 91, 120, 150, 170, 179])
def test_pure_flexion_to_170(deg):
    R = Ry(deg * DEG)
    # the head's up axis tilts forward (+x) and down: flexion
    assert R[0, 2] > 0
    np.testing.assert_allclose(_angles(R), [deg, 0.0, 0.0], atol=1e-9)


@pytest.mark.parametrize("deg", [1, 45, 89, 90, 91, 135, 170])
def test_pure_extension(deg):
    R = Ry(-deg * DEG)
    assert R[0, 2] < 0  # up axis tilts backwards
    np.testing.assert_allclose(_angles(R), [-deg, 0.0, 0.0], atol=1e-9)


@pytest.mark.parametrize("deg", [-60, -38, -10, 10, 38, 60, 85])
def test_pure_lateral_bending(deg):
    R = Rx(deg * DEG)
    if deg > 0:
        assert R[1, 2] < 0  # up axis towards -y = the head's right: roll + = to the right
    np.testing.assert_allclose(_angles(R), [0.0, deg, 0.0], atol=1e-9)


@pytest.mark.parametrize("deg", [-170, -80, -10, 10, 80, 170])
def test_pure_axial_rotation(deg):
    R = Rz(deg * DEG)
    if deg > 0:
        assert R[1, 0] > 0  # face turns towards +y = left: yaw + = to the left
    np.testing.assert_allclose(_angles(R), [0.0, 0.0, deg], atol=1e-9)


@pytest.mark.parametrize(
    "p, r, y",
    [(20, 10, 5), (-30, -15, 40), (95, 20, -30), (120, -35, 60), (-100, 30, -70), (170, 5, 5)],
)
def test_combinations_invert_the_decomposition(p, r, y):
    R = Ry(p * DEG) @ Rx(r * DEG) @ Rz(y * DEG)
    np.testing.assert_allclose(_angles(R), [p, r, y], atol=1e-9)
    # and the module's own composition is the same matrix
    composed = orientation.compose(p * DEG, r * DEG, y * DEG)
    np.testing.assert_allclose(np.asarray(composed), R, atol=1e-12)


@pytest.mark.parametrize("psi", [-180, -90, -30, 0, 45, 135])
def test_vehicle_heading_offsets(psi):
    rel = Ry(40 * DEG) @ Rx(-12 * DEG) @ Rz(25 * DEG)
    R = Rz(psi * DEG) @ rel  # the head turned with the vehicle
    np.testing.assert_allclose(_angles(R, psi * DEG), [40, -12, 25], atol=1e-9)
    # the heading matters: the same matrix read in the world frame gives other angles
    wrong = _angles(R, 0.0)
    if psi % 360:
        assert not np.allclose(wrong, [40, -12, 25], atol=1e-3)


def test_continuous_through_90_deg_in_flexion_and_extension():
    # a head path that passes straight through 90 deg with some roll and yaw
    ts = np.linspace(0.0, 1.0, 2001)
    ps = -150 + 310 * ts  # -150 .. 160 deg
    Rs = np.stack([Ry(p * DEG) @ Rx(8 * DEG) @ Rz(-12 * DEG) for p in ps])
    a = _angles(Rs)
    jumps = np.abs(np.diff(a, axis=0)).max(axis=0)
    assert jumps.max() < 0.2, jumps  # 0.155 deg per step in pitch, nothing else moves
    np.testing.assert_allclose(a[:, 0], ps, atol=1e-8)
    np.testing.assert_allclose(a[:, 1], 8.0, atol=1e-8)
    np.testing.assert_allclose(a[:, 2], -12.0, atol=1e-8)


def test_euler_arcsin_folds_where_this_does_not():
    # the rollout's ZYX pitch (arcsin) folds back after 90 deg and roll flips by 180 deg
    R = Ry(100 * DEG)
    euler_pitch = np.arcsin(-R[2, 0]) / DEG
    euler_roll = np.arctan2(R[2, 1], R[2, 2]) / DEG
    assert euler_pitch == pytest.approx(80.0) and abs(euler_roll) == pytest.approx(180.0)
    np.testing.assert_allclose(_angles(R), [100, 0, 0], atol=1e-9)


def test_matches_mujoco_head_and_frames():
    """The MJCF's head frame is the identity at neutral; neck+head pitch add up as flexion."""
    model = load()
    m, d = model.mj, mujoco.MjData(model.mj)
    mujoco.mj_forward(m, d)
    head = model.head_body
    np.testing.assert_allclose(d.xmat[head].reshape(3, 3), np.eye(3), atol=1e-12)
    q = model.qadr
    cases = [
        ({"neck_pitch": 0.9, "head_pitch": 0.8}, [(0.9 + 0.8) / DEG, 0, 0]),  # 97 deg flexion
        ({"neck_pitch": -1.0, "head_pitch": -0.7}, [-1.7 / DEG, 0, 0]),
        ({"neck_roll": 0.3, "head_roll": 0.1}, [0, 0.4 / DEG, 0]),
        ({"neck_yaw": 0.5, "atlas_yaw": 0.6}, [0, 0, 1.1 / DEG]),
        ({"veh_yaw": 1.2, "neck_pitch": 0.5}, [0.5 / DEG, 0, 0]),  # heading removed
    ]
    for setq, want in cases:
        d.qpos[:] = m.qpos0
        for k, v in setq.items():
            d.qpos[q[k]] = v
        mujoco.mj_forward(m, d)
        got = _angles(d.xmat[head].reshape(3, 3), d.qpos[q["veh_yaw"]])
        np.testing.assert_allclose(got, want, atol=1e-9, err_msg=str(setq))
    # the t1 hinges tilt the whole head in space: absolute, not relative to T1
    d.qpos[:] = m.qpos0
    d.qpos[q["t1_pitch"]] = 0.2
    d.qpos[q["neck_pitch"]] = -0.2
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(_angles(d.xmat[head].reshape(3, 3)), 0.0, atol=1e-9)


def test_jit_vmap_and_row_major_input():
    Rs = np.stack([Ry(p * DEG) @ Rx(5 * DEG) for p in (10, 100, 160)])
    f = jax.jit(jax.vmap(orientation.head_orientation))
    out = np.asarray(f(jnp.asarray(Rs.reshape(3, 9)), jnp.zeros(3))) / DEG
    np.testing.assert_allclose(out[:, 0], [10, 100, 160], atol=1e-9)
    np.testing.assert_allclose(out[:, 1], 5, atol=1e-9)
    # float32 works and stays continuous at 90 deg
    out32 = np.asarray(orientation.head_orientation(jnp.asarray(Ry(90 * DEG), jnp.float32)))
    assert out32.dtype == np.float32
    np.testing.assert_allclose(out32 / DEG, [90, 0, 0], atol=2e-4)


@pytest.mark.parametrize(
    "p, r, y",
    [
        (0, 0, 0),
        (89.999, 3, -2),
        (90, 0, 0),
        (90, 10, 20),
        (-90, -5, 0),
        (170, 0, 0),
        (45, 60, 170),
    ],
)
def test_gradients_finite_and_exact(p, r, y):
    """d(angles)/d(angles) through compose -> head_orientation is the identity (incl. 90 deg)."""
    x = jnp.array([p, r, y]) * DEG

    def f(x):
        return orientation.head_orientation(orientation.compose(x[0], x[1], x[2]))

    J = np.asarray(jax.jacfwd(f)(x))
    Jr = np.asarray(jax.jacrev(f)(x))
    assert np.all(np.isfinite(J)) and np.all(np.isfinite(Jr))
    np.testing.assert_allclose(J, np.eye(3), atol=1e-8)
    np.testing.assert_allclose(Jr, np.eye(3), atol=1e-8)


def test_gradient_wrt_matrix_entries_matches_finite_differences():
    R0 = Ry(91 * DEG) @ Rx(7 * DEG) @ Rz(-15 * DEG)
    w = np.array([0.3, -1.1, 0.7])

    def g(R):
        return jnp.dot(orientation.head_orientation(R, 0.4), w)

    G = np.asarray(jax.grad(g)(jnp.asarray(R0)))
    h = 1e-6
    fd = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            E = np.zeros((3, 3))
            E[i, j] = h
            fd[i, j] = (float(g(jnp.asarray(R0 + E))) - float(g(jnp.asarray(R0 - E)))) / (2 * h)
    np.testing.assert_allclose(G, fd, atol=1e-6)


def test_tilt_is_heading_free_angle_from_vertical():
    for p, r in ((0, 0), (30, 0), (100, 0), (30, 40)):
        R = Rz(0.7) @ Ry(p * DEG) @ Rx(r * DEG)
        u = R[:, 2]
        want = np.degrees(np.arccos(np.clip(u[2], -1, 1)))
        assert float(orientation.tilt(jnp.asarray(R))) / DEG == pytest.approx(want, abs=1e-7)
