"""The plant of one step, as one named pure function: sensors -> controller -> excitation ->
muscle forces -> activation -> passive and drive forces.

:func:`plant_step` is called by the rollout's scan body (between MJX's ``fwd_velocity`` and
``fwd_actuation``) and by the native-MuJoCo oracle test (on ``mj_forward``'s quantities), so
both run the very same controller, muscle and passive-force code. It reads only what MuJoCo's
forward kinematics gives (``Sensors``, built by :func:`read_sensors`: head orientation, tendon
lengths and velocities, the chin-chest contact's points and neck hinges, the state) and returns
what the step applies: tendon actuator controls (``-tension``) and ``qfrc_applied``.

Constants: :class:`Structure` holds the model's NumPy index maps, per-muscle data and the
calibrated passive neck (static, closed over), :class:`PlantConstants` the plant's fixed
physical constants that are not fitted (vehicle drive bandwidth, torso restraint, T1 tracking,
the Hill curve shapes); what is tuned or fitted is in :class:`~mjx_rider.params.RiderParams`
(gains, per-group strength, the passive neck's scales: :func:`neck_passive`; a helmet's share
of the carried inertias: :func:`carried_inertia`). Gravity is read
from the model (``opt.gravity``). Head angles: :mod:`mjx_rider.orientation` (continuous through
90 deg of flexion).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_rider import chin_contact, control, helmet, muscle, orientation, passive
from mjx_rider.model import GROUPS, TORSO_DOFS, VEHICLE_DOFS, RiderModel
from mjx_rider.params import RiderParams


class PlantConstants(NamedTuple):
    """Fixed physical constants of the plant (hashable; changing them recompiles)."""

    # Vehicle tracking (feed-forward of the carried mass x prescribed acceleration + PD):
    drive_hz: float = 8.0
    # Torso restraint about the seat (the paper's pelvis/hands/feet point restraints):
    restraint_stiffness: float = 2650.0  # N m/rad, pitch and roll
    restraint_damping: float = 115.0  # N m s/rad
    t1_track_hz: float = 20.0  # PD bandwidth when T1 rotation is prescribed
    hill: muscle.HillConstants = muscle.NECK_HILL  # Hill curves; vmax, fvmax from RiderParams


DEFAULTS = PlantConstants()


class Structure(NamedTuple):
    """The model's static structure the plant needs (NumPy: constants of the program)."""

    q_neck: np.ndarray
    v_neck: np.ndarray
    q_veh: np.ndarray
    v_veh: np.ndarray
    q_t1: np.ndarray
    v_t1: np.ndarray
    neck_dofs: tuple  # names, the order of q_neck / v_neck and of the passive arrays
    passive: passive.PassiveParams  # calibrated per-dof passive neck (NumPy leaves)
    f0: np.ndarray
    lopt: np.ndarray
    lts: np.ndarray
    pennation: np.ndarray
    channel_mask: np.ndarray
    group_mask: np.ndarray
    roll_left: np.ndarray
    roll_right: np.ndarray
    veh_mass: np.ndarray  # (4,) kg carried by the vehicle's x, y, z slides, kg m^2 about its yaw
    t1_inertia: np.ndarray  # (2,) kg m^2 about the t1 hinges (both the MJCF's at qpos0, without
    # a parameter helmet: carried_inertia adds it)
    gravity: np.ndarray  # (4,) acceleration compensated on the vehicle's x, y, z, yaw joints
    head_body: int
    head: helmet.HeadFrame  # the head's mass properties and neutral geometry (helmet parameters)
    chin: chin_contact.Contact  # the chin-chest contact's sites and hinges (neck_dofs order)
    dt: float


def structure(model: RiderModel) -> Structure:
    gm = model.group_mask()
    rollers = (model.group == GROUPS.index("roll_flex")) | (model.group == GROUPS.index("roll_ext"))
    side_l = np.array([n.endswith("_L") for n in model.muscle_names])
    return Structure(
        q_neck=np.array([model.qadr[j] for j in model.neck_dofs]),
        v_neck=np.array([model.vadr[j] for j in model.neck_dofs]),
        q_veh=np.array([model.qadr[j] for j in VEHICLE_DOFS]),
        v_veh=np.array([model.vadr[j] for j in VEHICLE_DOFS]),
        q_t1=np.array([model.qadr[j] for j in TORSO_DOFS]),
        v_t1=np.array([model.vadr[j] for j in TORSO_DOFS]),
        neck_dofs=tuple(model.neck_dofs),
        passive=model.passive,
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
        gravity=np.array([0.0, 0.0, -float(model.mj.opt.gravity[2]), 0.0]),
        head_body=int(model.head_body),
        head=helmet.head_frame(model.mj, model.head_body),
        chin=chin_contact.contact(model.mj, tuple(model.neck_dofs)),
        dt=model.dt,
    )


def wrap(a):
    """An angle (rad) wrapped to (-pi, pi]."""
    return jnp.arctan2(jnp.sin(a), jnp.cos(a))


def head_angles(xmat: jax.Array, heading=0.0) -> jax.Array:
    """(pitch, roll, yaw) in rad of the head's world rotation matrix relative to the vehicle
    heading (``orientation.head_orientation``): pitch + = flexion (continuous through 90 deg
    and beyond), roll + = to the right, yaw + = to the left; pitch and roll absolute
    (relative to gravity's vertical)."""
    return orientation.head_orientation(xmat, heading)


def sensed_angles(st: Structure, xmat_head, qpos) -> jax.Array:
    """The controller's input: head pitch, roll (absolute) and yaw relative to the heading."""
    return head_angles(xmat_head, qpos[st.q_veh[3]])


def neck_passive(st: Structure, p: RiderParams) -> passive.PassiveParams:
    """The passive neck of parameter set ``p``: the calibrated per-dof curves (``st.passive``)
    under ``p``'s scales (``passive.scaled``): ``passive_stiffness`` / ``passive_rom`` per
    direction (flexion, extension, lateral, axial), ``passive_k0``, ``passive_tone`` and
    ``passive_damping`` on every dof."""
    base = jax.tree_util.tree_map(jnp.asarray, st.passive)
    return passive.scaled(
        base,
        st.neck_dofs,
        stiffness_scale=p.passive_stiffness,
        rom_scale=p.passive_rom,
        k0_scale=p.passive_k0,
        damping_scale=p.passive_damping,
        tone_scale=p.passive_tone,
    )


class Reference(NamedTuple):
    """The prescribed motion at one step (a row of ``scenarios.Drive``)."""

    veh_pos: jax.Array  # (4,)
    veh_vel: jax.Array
    veh_acc: jax.Array
    t1_pos: jax.Array  # (2,)
    t1_vel: jax.Array
    t1_drive: jax.Array  # () 0: restraint springs hold T1, 1: T1 rotation prescribed


def carried_inertia(st: Structure, p: RiderParams):
    """(vehicle drive masses (4,), T1 inertias (2,)) of ``st`` with ``p``'s helmet
    (``helmet.carried``; exactly ``st``'s own with ``helmet_mass = 0``)."""
    dm, di = helmet.carried(st.head, p.helmet_mass, p.helmet_com)
    veh = st.veh_mass + jnp.stack([dm, dm, dm, di[0]])
    return veh, st.t1_inertia + di[1:]


class Prepared(NamedTuple):
    """What a parameter set fixes for a whole rollout, worked out once (:func:`prepare`): the
    rollout computes it before its step loop, so the step (what XLA compiles, and JAX
    differentiates, once per step) does not re-derive it."""

    passive: passive.Curves  # the neck's curves under p's scales (neck_passive), resolved
    veh_mass: jax.Array  # (4,) the vehicle drive's masses with p's helmet (carried_inertia)
    t1_inertia: jax.Array  # (2,) the T1 hinges' inertias with p's helmet


def prepare(st: Structure, p: RiderParams) -> Prepared:
    """``p``'s :class:`Prepared`."""
    veh_mass, t1_inertia = carried_inertia(st, p)
    return Prepared(passive.resolve(neck_passive(st, p)), veh_mass, t1_inertia)


def passive_forces(
    st: Structure,
    pc: PlantConstants,
    p: RiderParams,
    qpos,
    qvel,
    ref: Reference,
    chin: chin_contact.Frames,
    pre: Prepared | None = None,
):
    """Generalised forces applied in JAX: neck passive and chin-chest contact (on the step's
    kinematics, ``chin``), torso restraint, vehicle drive. ``pre``: :func:`prepare`'s of ``p``
    (worked out here when not given)."""
    pre = prepare(st, p) if pre is None else pre
    veh_mass, t1_inertia = pre.veh_mass, pre.t1_inertia
    qf = jnp.zeros_like(qvel)
    # neck: nonlinear lumped-joint moment-angle curves + tone + bias + damping (mjx_rider.passive)
    qn, vn = qpos[st.q_neck], qvel[st.v_neck]
    tau = passive.passive_torque(qn, vn, pre.passive)
    # the chin against the chest at large flexion (mjx_rider.chin_contact; 0 with stiffness 0)
    tau = tau + chin_contact.generalised_force(chin, vn, p.chin_gap, p.chin_stiffness)[0]
    qf = qf.at[st.v_neck].set(tau)
    # torso: restraint springs to upright, or tracking of the prescribed T1 rotation
    t1_drive = ref.t1_drive
    qt, vt = qpos[st.q_t1], qvel[st.v_t1]
    w = 2 * np.pi * pc.t1_track_hz
    k_tr = t1_inertia * w**2
    d_tr = t1_inertia * 2 * w
    k = (1 - t1_drive) * pc.restraint_stiffness + t1_drive * k_tr
    d = (1 - t1_drive) * pc.restraint_damping + t1_drive * d_tr
    target = t1_drive * ref.t1_pos
    qf = qf.at[st.v_t1].set(-k * (qt - target) - d * (vt - t1_drive * ref.t1_vel))
    # vehicle: feed-forward + PD on x, y, z, yaw (gravity compensated on z)
    wv = 2 * np.pi * pc.drive_hz
    qv, vv = qpos[st.q_veh], qvel[st.v_veh]
    err = qv - ref.veh_pos
    err = err.at[3].set(wrap(err[3]))
    f = veh_mass * (ref.veh_acc + st.gravity - wv**2 * err - 2 * wv * (vv - ref.veh_vel))
    return qf.at[st.v_veh].set(f)


class Sensors(NamedTuple):
    """What the plant reads from MuJoCo's forward kinematics at the current state."""

    xmat_head: jax.Array  # (3, 3) head orientation in the world
    ten_length: jax.Array  # (ntendon,) m
    ten_velocity: jax.Array  # (ntendon,) m/s, + = lengthening
    qpos: jax.Array
    qvel: jax.Array
    chin: chin_contact.Frames  # the chin-chest contact's points, normal and neck hinges


def read_sensors(st: Structure, kin, ten_length, ten_velocity, qpos, qvel) -> Sensors:
    """:class:`Sensors` at a state whose forward kinematics is ``kin``: MJX's ``Data`` or
    MuJoCo's ``MjData`` (``xmat``, ``site_xpos``, ``xanchor``, ``xaxis``), so that the rollout
    and the native-MuJoCo oracle read the very same quantities."""
    return Sensors(
        jnp.reshape(jnp.asarray(kin.xmat)[st.head_body], (3, 3)),
        jnp.asarray(ten_length),
        jnp.asarray(ten_velocity),
        jnp.asarray(qpos),
        jnp.asarray(qvel),
        chin_contact.frames(st.chin, kin.site_xpos, kin.xmat, kin.xanchor, kin.xaxis),
    )


class PlantState(NamedTuple):
    act: jax.Array  # (nmus,) muscle activation
    ctrl: control.ControllerState


class PlantOutput(NamedTuple):
    ctrl: jax.Array  # (nmus,) tendon actuator controls: -tension (N)
    qfrc_applied: jax.Array  # (nv,)
    angles: jax.Array  # (3,) sensed head pitch, roll, yaw (rad)
    tension: jax.Array  # (nmus,) muscle tension (N), from the activation at the step's start
    # (nmus,) d tension / d tendon velocity (N s/m) at the step's state, for the implicit
    # muscle step (rollout.Settings.implicit_muscles); None unless plant_step was asked for it
    dtension_dv: jax.Array | None = None


def plant_step(
    st: Structure,
    pc: PlantConstants,
    p: RiderParams,
    state: PlantState,
    sensors: Sensors,
    ref: Reference,
    with_dv: bool = False,
    boost_state=0.0,
    pre: Prepared | None = None,
) -> tuple[PlantState, PlantOutput]:
    """One step of the plant: controller -> excitation -> muscle forces (from the activation
    at the start of the step) -> activation update -> passive and drive forces. ``with_dv``
    (static): also each tension's derivative in its tendon's velocity (forward mode; each
    muscle's force depends on its own tendon's velocity only). ``boost_state``: the reflex
    boost's perturbation state at this step (``control.boost_series``). ``pre``:
    :func:`prepare`'s of ``p``, when the caller worked it out once (else it is done here)."""
    ang = sensed_angles(st, sensors.xmat_head, sensors.qpos)
    cstate, chans = control.controller_update(p, state.ctrl, ang, st.dt, boost_state)
    exc = control.excitation(p, chans, st.channel_mask, st.group_mask)

    def tension_of(v):
        return muscle.tendon_force(
            state.act,
            sensors.ten_length,
            v,
            (p.strength @ st.group_mask) * st.f0,
            st.lopt,
            st.lts,
            st.pennation,
            pc.hill._replace(vmax=p.muscle_vmax, fvmax=p.muscle_fvmax),
        )

    v = sensors.ten_velocity
    if with_dv:
        tension, dtdv = jax.jvp(tension_of, (v,), (jnp.ones_like(v),))
    else:
        tension, dtdv = tension_of(v), None
    act = muscle.activation_step(state.act, exc, st.dt, p.tau_act, p.tau_deact)
    qf = passive_forces(st, pc, p, sensors.qpos, sensors.qvel, ref, sensors.chin, pre)
    return PlantState(act, cstate), PlantOutput(-tension, qf, ang, tension, dtdv)


def plant_init(st: Structure, p: RiderParams, angles0, delay_steps: int, dtype) -> PlantState:
    """Activation at the baseline (co-contraction) and a controller whose delay line holds the
    initial sensed angles."""
    act = jnp.clip(p.cocontraction @ st.group_mask, 0.0, 1.0).astype(dtype)
    return PlantState(act, control.controller_init(delay_steps, angles0))
