"""One world: scenario x parameters -> time series and a status. ``vmap`` it for batches.

The step is MJX's ``forward`` pipeline split open, so that the muscle forces can depend on the
current tendon lengths and velocities without a second forward pass::

    fwd_position -> fwd_velocity -> [sensors, controller, activation, Hill muscles, passive neck,
    vehicle drive]  -> fwd_actuation -> fwd_acceleration -> Euler

(all five stages are :mod:`mjx_rider.kinematics`' leaner versions of MJX's: the same stages,
the same results.)

**The muscles implicit in the step** (``Settings.implicit_muscles``, the default since
2026-12-24). The Hill muscles' force falls with shortening and rises with lengthening: a
damper on the tendon, ``C = dT/dv``. Applied explicitly, it made the lightest neck joints (the
two yaw hinges, ~1e-4 kg m^2 of atlas inertia) alternate at the step's Nyquist rate by ~0.9
deg at 1 ms and left a 1 g sled's head pitch 35 deg RMS off the dt / 4 rollout
(``experiments/README.md``, *The 1 ms step is not converged for the active neck*). The step
therefore solves ``(M + dt J^T C J) qacc = qfrc_smooth`` for the Euler update, as MuJoCo's
Euler takes joint damping; ``J`` is the tendon Jacobian (only the columns of the dofs that
change tendon lengths) and ``C`` the plant's forward-mode derivative. Results made before
that date used the explicit step (``implicit_muscles=False``).

The bracket is :func:`mjx_rider.plant.plant_step`, the one definition of the plant that the
native-MuJoCo oracle test calls too. Before the scan, the head body of the ``mjx.Model`` gets
the parameter set's helmet (:func:`mjx_rider.helmet.apply`: mass, centre of mass and inertia
from ``helmet_mass`` / ``helmet_com``, traced; nothing with ``helmet_mass = 0``). Only
``(qpos, qvel, activation, controller state)`` is carried through ``lax.scan`` (MJX-NOTES trap
5); ``mjx.Data`` is rebuilt each step from a template. A world whose state turns non-finite or
leaves the physical range is frozen at its last good state and flagged, so it cannot poison a
batch (``status``: 0 ok, 1 diverged, 2 non-finite).

**Worked out once, before the loop.** What a parameter set fixes for every step is computed
before the scan and closed over by it: the reflex boost's state series
(``control.boost_series``) and :class:`Invariants` (the passive neck's curves under the set's
scales with each side's amplitude and cap resolved, ``plant.prepare``; the carried inertias with
its helmet; the dressed model's inertial frames and subtree masses,
``kinematics.invariants``). The step (what XLA compiles and, for a gradient, what JAX
differentiates at every step) then holds 5194 jaxpr equations instead of 5623
(``benchmarks/loop_invariant_probe.py``; ``benchmarks/results/cpu_loop_invariant.md``).

The step's matrix products (MJX's frames, inertias and bias forces; the plant's group means) run
at full float32 precision (``Settings.matmul_precision = "highest"``). Under JAX's default an
NVIDIA GPU computes float32 matrix products in TF32 (10-bit mantissa): on an H100 the 0.6 g test
trial's head pitch then differed from the float64 CPU rollout by up to 1.84 deg, against
0.0047 deg at "highest", and its finite-difference sensitivities were noise; the forward rate
was the same within 1.3 % (16.77 vs 16.55 M world-steps/s at 65,536 worlds;
``benchmarks/results/gpu_2026-12-23b.md``). CPUs compute float32 products in full either way.

**Moving origin.** The rider's dynamics do not depend on where the vehicle is (no contacts,
uniform gravity), but float32 does: the 1.7 g sled travels 250 m, where a float32 coordinate
resolves 15 um, and every site position, tendon length and the vehicle drive's tracking error
``q - r`` were differences of such numbers. The carried ``qpos`` therefore holds the vehicle's
x, y, z relative to the reference position of the current step, and the plant sees a reference
at the origin; after each step the origin moves on by the reference's step (``Drive.veh_step``,
differenced on the host in float64). The physics is the same (``tests/test_native.py``,
``tests/test_vehicle_coupling.py``; ``tests/test_moving_origin.py``: a path 10 km away gives
the same float32 rollout); what is recorded is unchanged: ``vehicle_error`` is the
carried offset itself, and ``record_state``'s ``qpos`` adds the reference back. In float32 on a
CPU, the default sled's head pitch differed from float64 by up to ~20 deg after 5 s with absolute
coordinates, from two formulations of the same step (``benchmarks/results/gpu_2026-12-23b.md``,
*Moving origin*).

Divergence is judged on physical quantities (:func:`_status`, ``passive.diverged``): a neck
joint more than ``passive.DIVERGE_MARGIN`` (0.35 rad, 20 deg) past the angle where its passive
moment reaches ``M_CAP`` (150 N m: far beyond the passive range of motion, several times the
neck moments of the NBDL 12 g volunteers), or turning faster than ``passive.DIVERGE_RATE``
(150 rad/s; NBDL heads peak at ~30-40 rad/s). Head angles are not used: the head passes 90 deg
of flexion at 12 g, which the old Euler-angle test (|pitch or roll| > 150 deg, where the ZYX
arcsin folds over) flagged.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from mjx_rider import control, helmet, kinematics, passive, plant
from mjx_rider.model import RiderModel
from mjx_rider.params import MAX_DELAY_S, RiderParams
from mjx_rider.scenarios import Drive

STATUS = ("ok", "diverged", "non-finite")


class Settings(NamedTuple):
    """Static recording and numerics options of a rollout (hashable; changing them recompiles).
    The plant's physical constants are :class:`mjx_rider.plant.PlantConstants`."""

    record_every: int = 20  # keep every n-th step in the outputs
    record_forces: bool = False  # also return every muscle's force (large for big batches)
    record_state: bool = False  # also return qpos and each muscle's activation (for render)
    max_delay: float = MAX_DELAY_S  # s, length of the delay line (params.BOUNDS' delay limit)
    checkpoint: bool = False  # jax.checkpoint each recorded block (long reverse-mode horizons)
    # the precision of the step's matrix products (jax.default_matmul_precision): "highest",
    # full float32, by default; "default" lets a GPU round float32 products to TF32 (module
    # docstring: 1.8 deg of head pitch on an H100 for ~1 % of speed)
    matmul_precision: str = "highest"
    # the muscles' force-velocity term implicit in the Euler step: qacc from (M + dt J^T C J)
    # qacc = qfrc, C = d tension / d tendon velocity (>= 0), J the tendon Jacobian (default
    # since 2026-12-24). False: the muscles act explicitly, as every result before that date;
    # at 1 ms the active neck's light yaw hinges then chatter at the step's Nyquist rate
    # (experiments/README.md, "The 1 ms step is not converged for the active neck")
    implicit_muscles: bool = True


class Outputs(NamedTuple):
    """Recorded series (leading axis = recorded time)."""

    t: jax.Array  # (n,) s
    head: jax.Array  # (n, 3) head pitch, roll, yaw (deg; yaw relative to the vehicle heading)
    t1: jax.Array  # (n, 2) T1 (torso) pitch, roll (deg)
    neck_angles: jax.Array  # (n, ndof) lumped neck joint angles (deg), model.neck_dofs order
    activation: jax.Array  # (n, 5) mean activation per group (GROUPS order)
    activation_side: jax.Array  # (n, 2) mean activation of left / right rollers
    forces: jax.Array  # (n, nmus) muscle tension (N), or (n, 0) unless record_forces
    qpos: jax.Array  # (n, nq) generalised positions, or (n, 0) unless record_state
    muscle_activation: jax.Array  # (n, nmus) activation per muscle, or (n, 0) unless record_state
    vehicle_error: jax.Array  # (n,) |vehicle position - reference| (m)


class Result(NamedTuple):
    out: Outputs
    status: jax.Array  # () int32 index into STATUS
    fail_step: jax.Array  # () first bad step (or -1)


class Carry(NamedTuple):
    qpos: jax.Array
    qvel: jax.Array
    plant: plant.PlantState
    status: jax.Array
    fail_step: jax.Array
    step: jax.Array


def _status(st: plant.Structure, pp, d, act):
    """0 ok, 1 diverged (a neck joint far past its passive range or turning at a runaway rate;
    module docstring), 2 non-finite state."""
    finite = (
        jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel)) & jnp.all(jnp.isfinite(act))
    )
    big = passive.diverged(d.qpos[st.q_neck], d.qvel[st.v_neck], pp)
    return jnp.where(~finite, 2, jnp.where(big, 1, 0)).astype(jnp.int32)


class _Program(NamedTuple):
    """The static part of one rollout program (NumPy and Python values, closed over)."""

    st: plant.Structure
    constants: plant.PlantConstants
    cfg: Settings
    delay_steps: int
    qpos0: np.ndarray
    nv: int
    side_mask: np.ndarray  # (2, nmus) left / right roller means
    group_mean: np.ndarray  # (nmus, 5) group means
    plan: kinematics.Plan  # the position, velocity and acceleration stages' static structure


def _record(prog: _Program, carry: Carry, po: plant.PlantOutput, ref: plant.Reference):
    """What one step records (the state at the step's start; the vehicle's x, y, z are carried
    relative to ``ref.veh_pos``: module docstring, *Moving origin*)."""
    st, cfg = prog.st, prog.cfg
    act = carry.plant.act
    offset = carry.qpos[st.q_veh[:3]]
    return (
        po.angles,
        carry.qpos[st.q_t1],
        carry.qpos[st.q_neck],
        act @ prog.group_mean,
        prog.side_mask @ act,
        po.tension,
        carry.qpos.at[st.q_veh[:3]].add(ref.veh_pos[:3]) if cfg.record_state else carry.qpos[:0],
        act if cfg.record_state else act[:0],
        jnp.linalg.norm(offset),
    )


def _implicit_muscle_qacc(mx, d, pl: kinematics.Plan, g, dtension_dv):
    """``qacc`` with the muscles' velocity dependence taken implicitly over the step
    (``Settings.implicit_muscles``): the tendon forces ``-T(v)``, ``v = J qvel``, give
    ``d qfrc / d qvel = -J^T C J`` with ``C = diag(dT/dv)``; the Euler step's velocity
    ``qvel + dt qacc`` then solves ``(M + dt J^T C J) qacc = qfrc_smooth`` (as MuJoCo's Euler
    takes joint damping). ``C`` is clipped at 0 (a force that falls with lengthening would make
    the matrix indefinite); each muscle drives its own tendon (plant order)."""
    with jax.named_scope("implicit_muscles"):
        ix = pl.tendon_dofs  # the other columns of J are zero (kinematics.Plan)
        jt = kinematics.tendon_jacobian_t(d, pl, g, ix)  # (k, ntendon)
        c = jnp.maximum(dtension_dv, 0.0)
        # J^T C J element-wise, reduced over the tendons as the minor axis (no batched small
        # dot: see kinematics.tendon_jacobian_t)
        step = mx.opt.timestep * jnp.sum(jt[:, None, :] * (jt * c)[None, :, :], axis=-1)
        M = d._impl.M if pl.dense_solve else mjx.full_m(mx, d)
        nv = M.shape[-1]
        if ix.size and np.array_equal(ix, np.arange(ix[0], ix[0] + ix.size)):  # a block
            lo, hi = int(ix[0]), nv - int(ix[-1]) - 1
            a = M + jnp.pad(step, ((lo, hi), (lo, hi)))
        else:
            a = M.at[np.ix_(ix, ix)].add(step)
        if pl.dense_solve:  # the dense mass matrix that fwd_acceleration solved with
            return kinematics.chol_solve(a, d.qfrc_smooth)
        return jnp.linalg.solve(a, d.qfrc_smooth)


class Invariants(NamedTuple):
    """What parameter set ``p`` and its helmet-dressed model fix for the whole rollout: the
    plant's (``plant.prepare``: the passive neck's resolved curves, the carried inertias) and
    the kinematics' (``kinematics.invariants``: the inertial frames, the subtree masses)."""

    plant: plant.Prepared
    kin: kinematics.Invariants


def _invariants(prog: _Program, mx, p) -> Invariants:
    return Invariants(plant.prepare(prog.st, p), kinematics.invariants(mx))


def _hoisted(prog: _Program, mx, p) -> Invariants | None:
    """The step loop's :class:`Invariants`, worked out once before it (a benchmark's before
    state returns None: each step then works them out itself)."""
    return _invariants(prog, mx, p)


def _step(
    prog: _Program,
    mx,
    d0,
    p,
    carry: Carry,
    ref: plant.Reference,
    veh_step,
    boost=0.0,
    inv: Invariants | None = None,
):
    """One Euler step of the rider; a world that fails is frozen at its last good state.
    ``carry.qpos`` holds the vehicle's x, y, z relative to ``ref.veh_pos`` (the moving origin);
    ``veh_step`` moves the origin to the next step's reference; ``boost`` is the reflex boost's
    state at this step (``control.boost_series``, computed before the loop); ``inv``: the
    loop's :class:`Invariants` (worked out here when not given)."""
    st = prog.st
    inv = _invariants(prog, mx, p) if inv is None else inv
    here = ref  # the reference as the plant sees it: the vehicle's x, y, z at the origin
    ref = ref._replace(veh_pos=ref.veh_pos.at[:3].set(0.0))
    d = d0.replace(qpos=carry.qpos, qvel=carry.qvel)
    d = kinematics.fwd_position(mx, d, prog.plan, inv.kin)  # mjx's, leaner (mjx_rider.kinematics)
    # the segment ends' wrench rows or the compact tendon Jacobian, once a step
    with jax.named_scope("tendon_route"):
        g = kinematics.tendon_route(d, prog.plan)
    d = kinematics.fwd_velocity(mx, d, prog.plan, g)
    sensors = plant.read_sensors(
        st,
        d,
        d.ten_length,
        d._impl.ten_velocity,  # mjx 3.17: public access deprecated
        carry.qpos,
        carry.qvel,
    )
    with jax.named_scope("plant"):  # the scopes name the stages in profiles
        ps, po = plant.plant_step(
            st,
            prog.constants,
            p,
            carry.plant,
            sensors,
            ref,
            with_dv=prog.cfg.implicit_muscles,
            boost_state=boost,
            pre=inv.plant,
        )
    d = d.replace(ctrl=po.ctrl, qfrc_applied=po.qfrc_applied)
    d = kinematics.fwd_actuation(mx, d, prog.plan, g)
    d = kinematics.fwd_acceleration(mx, d, prog.plan)
    qacc = d.qacc_smooth
    if prog.cfg.implicit_muscles:
        qacc = _implicit_muscle_qacc(mx, d, prog.plan, g, po.dtension_dv)
    d = d.replace(qacc=qacc)
    d = kinematics.euler(mx, d, prog.plan)
    with jax.named_scope("status"):
        new_status = _status(st, inv.plant.passive, d, ps.act)
        bad = (carry.status > 0) | (new_status > 0)
        status = jnp.where(carry.status > 0, carry.status, new_status)
        fail = jnp.where((carry.status == 0) & (new_status > 0), carry.step, carry.fail_step)

        def keep(new, old):
            return jax.tree_util.tree_map(lambda a, b: jnp.where(bad, b, a), new, old)

        qpos, qvel, ps = keep((d.qpos, d.qvel, ps), (carry.qpos, carry.qvel, carry.plant))
        qpos = qpos.at[st.q_veh[:3]].add(-veh_step)  # relative to the next step's reference
    with jax.named_scope("record"):
        rec = _record(prog, carry, po, here)
    return Carry(qpos, qvel, ps, status, fail, carry.step + 1), rec


def _initial(prog: _Program, mx, p, drive: Drive):
    """(the template mjx.Data, the initial carry): vehicle on its path, T1 at its start."""
    st = prog.st
    dtype = drive.veh_pos.dtype
    # the vehicle's x, y, z relative to the first reference (the moving origin): zero
    q0 = jnp.asarray(prog.qpos0, dtype).at[st.q_veh].set(drive.veh_pos[0].at[:3].set(0.0))
    v0 = jnp.zeros(prog.nv, dtype).at[st.v_veh].set(drive.veh_vel[0])
    q0 = q0.at[st.q_t1].set(drive.t1_drive * drive.t1_pos[0])
    d0 = mjx.make_data(mx).replace(qpos=q0, qvel=v0)
    xmat0 = kinematics.kinematics(mx, d0).xmat[st.head_body]
    ang0 = plant.sensed_angles(st, xmat0, q0).at[2].set(0.0)
    carry = Carry(
        q0,
        v0,
        plant.plant_init(st, p, ang0, prog.delay_steps, dtype),
        jnp.asarray(0, jnp.int32),
        jnp.asarray(-1, jnp.int32),
        jnp.asarray(0, jnp.int32),
    )
    return d0, carry


def _tied(carry, p: RiderParams):
    """``carry`` with every leaf tied to ``p`` by an exact zero (``x + 0 * sum(p)``; 0, not
    NaN, for any ``p``): the same values, but under ``vmap`` over parameter sets every leaf is
    batched from the first step, and under ``jvp`` every leaf's tangent is non-zero. The step
    loops' scans then find their carry's batched / non-zero pattern in one pass: without it, a
    leaf that starts from constants (the seat, the settled state) is found batched only after
    the body's jaxpr has been batched (or differentiated) once, and JAX's fixed point does the
    whole step's jaxpr again (Python traces ``_step`` once either way). Measured
    on the gradient program (2-core CPU, 8 sets): the forward-mode trace 6.2 -> 3.3 s, reverse
    10.4 -> 8.6 s (benchmarks/grad_trace_split.py --step-variant untied;
    benchmarks/results/cpu_trace_tied.md)."""
    floats = [
        jnp.sum(x)
        for x in jax.tree_util.tree_leaves(p)
        if jnp.issubdtype(jnp.asarray(x).dtype, jnp.floating)
    ]
    zero = 0.0 * jnp.nan_to_num(sum(floats))

    def tie(x):
        if jnp.issubdtype(x.dtype, jnp.floating):
            return x + zero.astype(x.dtype)
        return x + (zero > 1.0).astype(x.dtype)  # integer leaves: + 0 as well

    return jax.tree_util.tree_map(tie, carry)


def _rollout(prog: _Program, mx: mjx.Model, p: RiderParams, drive: Drive) -> Result:
    with jax.default_matmul_precision(prog.cfg.matmul_precision):  # set at trace time
        return _traced_rollout(prog, mx, p, drive)


def _traced_rollout(prog: _Program, mx: mjx.Model, p: RiderParams, drive: Drive) -> Result:
    cfg, ne = prog.cfg, prog.cfg.record_every
    mx = helmet.apply(mx, prog.st.head, p.helmet_mass, p.helmet_com)  # the head wears p's helmet
    d0, carry = _initial(prog, mx, p, drive)
    carry = _tied(carry, p)
    # what p fixes for every step, once, before the loop (XLA may hoist it from the compiled
    # loop itself; the trace and the compile would still see it, and JAX would differentiate
    # it, at every step: benchmarks/results/cpu_loop_invariant.md)
    inv = _hoisted(prog, mx, p)
    nrec = drive.veh_pos.shape[0] // ne
    # the reflex boost's state depends on the prescribed seat motion only: its whole series
    # here, outside the step loop (mjx_rider.control, the module docstring)
    boost = control.boost_series(
        p, jnp.linalg.norm(drive.veh_acc[:, :3], axis=-1), prog.st.dt, prog.delay_steps
    )
    ref = (
        drive.veh_pos,
        drive.veh_vel,
        drive.veh_acc,
        drive.t1_pos,
        drive.t1_vel,
        drive.veh_step,
        boost,
    )
    ref = jax.tree_util.tree_map(lambda x: x[: nrec * ne].reshape((nrec, ne) + x.shape[1:]), ref)

    def block(carry, ref_blk):
        def inner(c, r):
            return _step(prog, mx, d0, p, c, plant.Reference(*r[:5], drive.t1_drive), *r[5:], inv)

        carry, recs = jax.lax.scan(inner, carry, ref_blk)
        return carry, jax.tree_util.tree_map(lambda x: x[0], recs)

    if cfg.checkpoint:
        block = jax.checkpoint(block)
    carry, recs = jax.lax.scan(block, carry, ref)
    ang, t1, neck, act_g, act_s, force, qpos, act_mus, verr = recs
    out = Outputs(
        t=jnp.arange(nrec) * (ne * prog.st.dt),
        head=jnp.rad2deg(ang),
        t1=jnp.rad2deg(t1),
        neck_angles=jnp.rad2deg(neck),
        activation=act_g,
        activation_side=act_s,
        forces=force if cfg.record_forces else force[:, :0],
        qpos=qpos,
        muscle_activation=act_mus,
        vehicle_error=verr,
    )
    return Result(out, carry.status, carry.fail_step)


def make_rollout(
    model: RiderModel,
    cfg: Settings = Settings(),
    constants: plant.PlantConstants = plant.DEFAULTS,
):
    """Build ``rollout(mx, params, drive) -> Result`` for one world (jit/vmap/grad it)."""
    st = plant.structure(model)
    prog = _Program(
        st,
        constants,
        cfg,
        int(np.ceil(cfg.max_delay / model.dt)),
        np.array(model.mj.qpos0),
        int(model.mj.nv),
        np.stack([st.roll_left, st.roll_right]),
        st.group_mask.T / np.maximum(st.group_mask.sum(1), 1),
        kinematics.plan(model.mj),
    )
    return functools.partial(_rollout, prog)


@functools.lru_cache(maxsize=8)
def put_model(model: RiderModel) -> mjx.Model:
    """The MJX model of ``model`` (cached). Built eagerly even when called inside a traced
    function, so the cache never holds a tracer of that trace. On this process's first device:
    MJX's default, ``jax.devices()[0]``, is process 0's in a multi-process program (in one
    process the two are the same device)."""
    with jax.ensure_compile_time_eval():
        return mjx.put_model(model.mj, device=jax.local_devices()[0])


def status_names(status) -> list[str]:
    """Names of a status scalar or array (flattened in C order)."""
    return [STATUS[int(s)] for s in np.asarray(status).ravel()]
