"""SCRATCH COPY of mjx_rider/rollout.py (2026-12, branch neck) for the neck-resolution compile
benchmark only: the neck dofs come from the model (``model.meta["neck_dofs"]``) instead of the
6 fixed NECK_DOFS, nothing else changed. Not part of the package; do not import elsewhere.

One world: scenario x parameters -> time series and a status. ``vmap`` it for batches.

The step is MJX's ``forward`` pipeline split open, so that the muscle forces can depend on the
current tendon lengths and velocities without a second forward pass::

    fwd_position -> fwd_velocity -> [sensors, controller, activation, Hill muscles, passive neck,
    vehicle drive]  -> fwd_actuation -> fwd_acceleration -> Euler

Only ``(qpos, qvel, act, controller state)`` is carried through ``lax.scan`` (MJX-NOTES trap 5);
``mjx.Data`` is rebuilt each step from a template. A world whose state turns non-finite or
leaves the physical range is frozen at its last good state and flagged, so it cannot poison a
batch (``status``: 0 ok, 1 diverged, 2 non-finite).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from mjx_rider import control, muscle
from mjx_rider.model import GROUPS, TORSO_DOFS, VEHICLE_DOFS, RiderModel
from mjx_rider.model import NECK_DOFS as NECK_DOFS_DEFAULT
from mjx_rider.params import RiderParams
from mjx_rider.scenarios import Drive

STATUS = ("ok", "diverged", "non-finite")
DIVERGED_DEG = 150.0  # |head pitch or roll| beyond this (deg) is no longer a rider


class Settings(NamedTuple):
    """Static settings of a rollout (hashable; changing them recompiles)."""

    record_every: int = 20  # keep every n-th step in the outputs
    record_forces: bool = False  # also return every muscle's force (large for big batches)
    max_delay: float = 0.15  # s, length of the delay line
    checkpoint: bool = False  # jax.checkpoint each recorded block (long reverse-mode horizons)
    # Vehicle tracking (feed-forward of the carried mass x prescribed acceleration + PD):
    drive_hz: float = 8.0
    # Torso restraint about the seat (the paper's pelvis/hands/feet point restraints):
    restraint_stiffness: float = 2650.0  # N m/rad, pitch and roll
    restraint_damping: float = 115.0  # N m s/rad
    t1_track_hz: float = 20.0  # PD bandwidth when T1 rotation is prescribed
    limit_stiffness: float = 2500.0  # N m/rad^3, cubic soft range limits of the neck joints
    # Linear stiffness added to each lumped neck joint (N m/rad) on top of HYOID's bushings
    # (~2-4 N m/rad lumped): with the bushings alone the passive head buckles sideways under its
    # own weight, as the ligamentous cervical spine does at ~10 N (Panjabi et al. 1998, Clin
    # Biomech 13(1):11-17); living necks are held by muscle tone. Calibrated, not measured:
    # the smallest round value that keeps the passive head upright at rest and under 1.7 g.
    ligament_stiffness: float = 25.0
    # Hill curves: MuJoCo's shapes; passive element scaled down from MuJoCo's fpmax=1.3 so that
    # FP(1.3 lopt) = 0.125 f0 as Thelen's (2003) exponential curve (strain 0.6 at f0) gives.
    hill: muscle.HillConstants = muscle.HillConstants(fpmax=0.25)


class Outputs(NamedTuple):
    """Recorded series (leading axis = recorded time)."""

    t: jax.Array  # (n,) s
    head: jax.Array  # (n, 3) head pitch, roll, yaw (deg; yaw relative to the vehicle heading)
    t1: jax.Array  # (n, 2) T1 (torso) pitch, roll (deg)
    neck_angles: jax.Array  # (n, 6) lumped neck/head joint angles (deg), NECK_DOFS order
    activation: jax.Array  # (n, 5) mean activation per group (GROUPS order)
    activation_side: jax.Array  # (n, 2) mean activation of left / right rollers
    forces: jax.Array  # (n, nmus) muscle tension (N), or (n, 0) unless record_forces
    vehicle_error: jax.Array  # (n,) |vehicle position - reference| (m)


class Result(NamedTuple):
    out: Outputs
    status: jax.Array  # () int32 index into STATUS
    fail_step: jax.Array  # () first bad step (or -1)


class Carry(NamedTuple):
    qpos: jax.Array
    qvel: jax.Array
    act: jax.Array
    ctrl: control.ControllerState
    status: jax.Array
    fail_step: jax.Array
    step: jax.Array


def head_angles(xmat: jax.Array) -> jax.Array:
    """(pitch, roll, yaw) of a rotation matrix, ZYX: R = Rz(yaw) Ry(pitch) Rx(roll).

    With MuJoCo's world (x forward, y left, z up) this gives the paper's signs directly: pitch +
    = head down (flexion), roll + = to the right, yaw + = to the left. Pitch and roll are
    absolute (relative to gravity's vertical), independent of the heading.
    """
    s = jnp.clip(-xmat[2, 0], -1.0 + 1e-9, 1.0 - 1e-9)
    pitch = jnp.arcsin(s)
    roll = jnp.arctan2(xmat[2, 1], xmat[2, 2])
    yaw = jnp.arctan2(xmat[1, 0], xmat[0, 0])
    return jnp.stack([pitch, roll, yaw])


def _wrap(a):
    return jnp.arctan2(jnp.sin(a), jnp.cos(a))


class _Static(NamedTuple):
    """NumPy structure closed over by the step (constants of the compiled program)."""

    q_neck: np.ndarray
    v_neck: np.ndarray
    q_veh: np.ndarray
    v_veh: np.ndarray
    q_t1: np.ndarray
    v_t1: np.ndarray
    k_neck: np.ndarray
    d_neck: np.ndarray
    range_neck: np.ndarray
    f0: np.ndarray
    lopt: np.ndarray
    lts: np.ndarray
    pennation: np.ndarray
    channel_mask: np.ndarray
    group_mask: np.ndarray
    roll_left: np.ndarray
    roll_right: np.ndarray
    veh_mass: np.ndarray
    t1_inertia: np.ndarray


def _static(model: RiderModel) -> _Static:
    NECK_DOFS = tuple(model.meta.get("neck_dofs", NECK_DOFS_DEFAULT))
    gm = model.group_mask()
    rollers = (model.group == GROUPS.index("roll_flex")) | (model.group == GROUPS.index("roll_ext"))
    side_l = np.array([n.endswith("_L") for n in model.muscle_names])
    return _Static(
        q_neck=np.array([model.qadr[j] for j in NECK_DOFS]),
        v_neck=np.array([model.vadr[j] for j in NECK_DOFS]),
        q_veh=np.array([model.qadr[j] for j in VEHICLE_DOFS]),
        v_veh=np.array([model.vadr[j] for j in VEHICLE_DOFS]),
        q_t1=np.array([model.qadr[j] for j in TORSO_DOFS]),
        v_t1=np.array([model.vadr[j] for j in TORSO_DOFS]),
        k_neck=model.neck_stiffness,
        d_neck=model.neck_damping,
        range_neck=model.neck_range,
        f0=model.f0,
        lopt=model.lopt,
        lts=model.lts,
        pennation=model.pennation,
        channel_mask=model.channel_mask(),
        group_mask=gm,
        roll_left=(rollers & side_l) / max((rollers & side_l).sum(), 1),
        roll_right=(rollers & ~side_l) / max((rollers & ~side_l).sum(), 1),
        veh_mass=np.array([model.vehicle_mass] * 3 + [model.vehicle_yaw_inertia]),
        t1_inertia=model.torso_inertia,
    )


def _soft_limit(q, lo, hi, k):
    """Cubic stiffening torque outside [lo, hi] (smooth at the edges; C2)."""
    over = jnp.maximum(q - hi, 0.0)
    under = jnp.maximum(lo - q, 0.0)
    return -k * (over**3 - under**3)


def passive_forces(st: _Static, cfg: Settings, p: RiderParams, qpos, qvel, ref, t1_drive):
    """Generalised forces applied in JAX: neck passive, torso restraint, vehicle drive."""
    qf = jnp.zeros_like(qvel)
    # neck: HYOID bushings lumped (linear, damping 10 %) + soft range limits
    qn, vn = qpos[st.q_neck], qvel[st.v_neck]
    tau = -p.passive_stiffness * ((st.k_neck + cfg.ligament_stiffness) * qn + st.d_neck * vn)
    tau += _soft_limit(qn, st.range_neck[:, 0], st.range_neck[:, 1], cfg.limit_stiffness)
    qf = qf.at[st.v_neck].set(tau)
    # torso: restraint springs to upright, or tracking of the prescribed T1 rotation
    veh_pos, veh_vel, veh_acc, t1_pos, t1_vel = ref
    qt, vt = qpos[st.q_t1], qvel[st.v_t1]
    w = 2 * np.pi * cfg.t1_track_hz
    k_tr = st.t1_inertia * w**2
    d_tr = st.t1_inertia * 2 * w
    k = (1 - t1_drive) * cfg.restraint_stiffness + t1_drive * k_tr
    d = (1 - t1_drive) * cfg.restraint_damping + t1_drive * d_tr
    target = t1_drive * t1_pos
    qf = qf.at[st.v_t1].set(-k * (qt - target) - d * (vt - t1_drive * t1_vel))
    # vehicle: feed-forward + PD on x, y, z, yaw (gravity compensated on z)
    wv = 2 * np.pi * cfg.drive_hz
    g = jnp.array([0.0, 0.0, 9.81, 0.0])
    qv, vv = qpos[st.q_veh], qvel[st.v_veh]
    err = qv - veh_pos
    err = err.at[3].set(_wrap(err[3]))
    f = st.veh_mass * (veh_acc + g - wv**2 * err - 2 * wv * (vv - veh_vel))
    qf = qf.at[st.v_veh].set(f)
    return qf


def make_rollout(model: RiderModel, cfg: Settings = Settings()):
    """Build ``rollout(mx, params, drive) -> Result`` for one world (jit/vmap/grad it)."""
    st = _static(model)
    dt = model.dt
    delay_steps = int(np.ceil(cfg.max_delay / dt))
    head_id = model.head_body
    qpos0 = np.array(model.mj.qpos0)
    ne = cfg.record_every

    def step(mx, d0, p, carry: Carry, ref):
        d = d0.replace(qpos=carry.qpos, qvel=carry.qvel)
        d = mjx.fwd_position(mx, d)
        d = mjx.fwd_velocity(mx, d)
        ang = head_angles(d.xmat[head_id])
        ang = ang.at[2].set(_wrap(ang[2] - carry.qpos[st.q_veh[3]]))
        cstate, chans = control.controller_update(p, carry.ctrl, ang, dt)
        exc = control.excitation(p, chans, st.channel_mask, st.group_mask)
        force = muscle.tendon_force(
            carry.act,
            d.ten_length,
            d._impl.ten_velocity,  # mjx 3.17: public access deprecated
            p.strength * st.f0,
            st.lopt,
            st.lts,
            st.pennation,
            cfg.hill,
        )
        act = muscle.activation_step(carry.act, exc, dt, p.tau_act, p.tau_deact)
        qf = passive_forces(st, cfg, p, carry.qpos, carry.qvel, ref[:5], ref[5])
        d = d.replace(ctrl=-force, qfrc_applied=qf)
        d = mjx.fwd_actuation(mx, d)
        d = mjx.fwd_acceleration(mx, d)
        d = d.replace(qacc=d.qacc_smooth)
        d = mjx.euler(mx, d)
        # status: freeze a world at its last good state
        finite = (
            jnp.all(jnp.isfinite(d.qpos))
            & jnp.all(jnp.isfinite(d.qvel))
            & jnp.all(jnp.isfinite(act))
        )
        big = jnp.max(jnp.abs(jnp.rad2deg(ang[:2]))) > DIVERGED_DEG
        new_status = jnp.where(~finite, 2, jnp.where(big, 1, 0)).astype(jnp.int32)
        bad = (carry.status > 0) | (new_status > 0)
        status = jnp.where(carry.status > 0, carry.status, new_status)
        fail = jnp.where((carry.status == 0) & (new_status > 0), carry.step, carry.fail_step)

        def keep(new, old):
            return jax.tree_util.tree_map(lambda a, b: jnp.where(bad, b, a), new, old)

        qpos, qvel, act, cstate = keep(
            (d.qpos, d.qvel, act, cstate), (carry.qpos, carry.qvel, carry.act, carry.ctrl)
        )
        rec = (
            ang,
            carry.qpos[st.q_t1],
            carry.qpos[st.q_neck],
            carry.act @ st.group_mask.T / np.maximum(st.group_mask.sum(1), 1),
            jnp.stack([carry.act @ st.roll_left, carry.act @ st.roll_right]),
            force,
            jnp.linalg.norm(carry.qpos[st.q_veh[:3]] - ref[0][:3]),
        )
        new = Carry(qpos, qvel, act, cstate, status, fail, carry.step + 1)
        return new, rec

    def rollout(mx: mjx.Model, p: RiderParams, drive: Drive) -> Result:
        dtype = drive.veh_pos.dtype
        q0 = jnp.asarray(qpos0, dtype).at[st.q_veh].set(drive.veh_pos[0])
        v0 = jnp.zeros(model.mj.nv, dtype).at[st.v_veh].set(drive.veh_vel[0])
        q0 = q0.at[st.q_t1].set(drive.t1_drive * drive.t1_pos[0])
        d0 = mjx.make_data(mx)
        d0 = d0.replace(qpos=q0, qvel=v0)
        d_init = mjx.kinematics(mx, d0)
        ang0 = head_angles(d_init.xmat[head_id])
        ang0 = ang0.at[2].set(0.0)
        carry = Carry(
            q0,
            v0,
            jnp.clip(p.cocontraction @ st.group_mask, 0.0, 1.0).astype(dtype),
            control.controller_init(delay_steps, ang0),
            jnp.asarray(0, jnp.int32),
            jnp.asarray(-1, jnp.int32),
            jnp.asarray(0, jnp.int32),
        )
        T = drive.veh_pos.shape[0]
        nrec = T // ne
        ref = (drive.veh_pos, drive.veh_vel, drive.veh_acc, drive.t1_pos, drive.t1_vel)
        ref = jax.tree_util.tree_map(
            lambda x: x[: nrec * ne].reshape((nrec, ne) + x.shape[1:]), ref
        )

        def block(carry, ref_blk):
            def inner(c, r):
                return step(mx, d0, p, c, (*r, drive.t1_drive))

            carry, recs = jax.lax.scan(inner, carry, ref_blk)
            return carry, jax.tree_util.tree_map(lambda x: x[0], recs)

        if cfg.checkpoint:
            block = jax.checkpoint(block)
        carry, recs = jax.lax.scan(block, carry, ref)
        ang, t1, neck, act_g, act_s, force, verr = recs
        out = Outputs(
            t=jnp.arange(nrec) * (ne * dt),
            head=jnp.rad2deg(ang),
            t1=jnp.rad2deg(t1),
            neck_angles=jnp.rad2deg(neck),
            activation=act_g,
            activation_side=act_s,
            forces=force if cfg.record_forces else force[:, :0],
            vehicle_error=verr,
        )
        return Result(out, carry.status, carry.fail_step)

    return rollout


@functools.lru_cache(maxsize=8)
def put_model(model: RiderModel) -> mjx.Model:
    return mjx.put_model(model.mj)


def status_names(status) -> list[str]:
    """Names of a status scalar or array (flattened in C order)."""
    return [STATUS[int(s)] for s in np.asarray(status).ravel()]
