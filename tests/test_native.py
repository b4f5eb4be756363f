"""The MJX rollout against native MuJoCo stepping the same MJCF with the same controller.

The oracle is ``mujoco.mj_step`` on ``model.mj`` (Euler, as the MJCF says). Each step, a host
loop runs ``mj_forward`` on the current ``(qpos, qvel)``, evaluates the controller, the Hill
muscles, the activation dynamics and the passive/restraint/vehicle forces with the library's own
JAX functions (one small jitted function, float64) on native MuJoCo's ``xmat``, ``ten_length``
and ``ten_velocity``, sets ``ctrl = -force`` and ``qfrc_applied`` and calls ``mj_step``. So
everything that is MJX (kinematics, tendon geometry, CRB mass matrix, bias forces, actuation,
Euler) is checked against MuJoCo's C implementation; the plant step (``plant.plant_step``:
controller, muscles, passive forces) is the one the rollout calls, so what is compared is the
rollout's plumbing (state carried, step order) and MJX's dynamics.

Window: the sled with a 0.2 s lead-in, the first 1 s (t = -0.2 .. 0.8 s): the +1.7 g onset at
t = 0 and 0.8 s of the pulse, every step recorded (``record_every=1``).

Tolerances: the issue asks for head pitch within 0.1 deg; that is asserted, but it is far too
loose to catch plumbing errors, so a tight bound per case is the real check. In float64 both sides
compute the same quantities in a different order, so the per-step discrepancy is round-off
(~1e-16 relative); what the closed loop does with it differs by case (figures measured with
mujoco 3.17.0 / mjx 3.17.0, dt = 1 ms):

* passive: the neck is a stable spring-damper, round-off is not amplified: max |dpitch| ~2e-13
  deg. Tight bound ``1e-9`` deg.
* active (``default_params``): the PID's derivative term (kd/dt) and the switching of its
  saturation and rectification amplify round-off after the onset. With the defaults of
  2026-12-13 the max |dpitch| is ~2e-11 deg; an earlier default gain set that drove the head
  into a roll/yaw limit cycle in this window (+-30 deg roll, +-57 deg yaw) reached ~4e-7 deg.
  Tight bound ``1e-6`` deg: it tolerates that kind of retuning and is still 1e5 x below the
  requirement. A real modelling difference is far larger: computing the muscle force from the
  already updated activation (one step early) moves the head by 0.2 deg within 0.3 s of the
  onset and by 29 deg over the window (measured with the earlier gains).

The muscles' force-velocity term is implicit in the rollout's Euler step
(``rollout.Settings.implicit_muscles``, the default since 2026-12-24). Native MuJoCo has no such
step, so the oracle writes it with MuJoCo's own pieces: after ``mj_forward`` (``qacc`` with the
muscle forces at the current velocity), ``qacc`` is re-solved from ``(M + dt J^T C J) qacc =
M qacc_explicit`` with MuJoCo's mass matrix (``mj_fullM``) and tendon Jacobian (``ten_J``,
densified) and ``C`` the plant step's ``d tension / d velocity``, then ``mj_Euler`` advances.
The ``active, explicit`` case keeps the plain ``mj_step`` oracle for
``Settings(implicit_muscles=False)``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from _helpers import strong

from mjx_rider import plant, rollout
from mjx_rider import scenarios as sc
from mjx_rider.model import load
from mjx_rider.params import default_params, passive_params

REQUIRED_DEG = 0.1  # the requirement on head pitch
TIGHT_DEG = {"passive": 1e-9, "active": 1e-6, "active, explicit": 1e-6}  # the real checks
WINDOW_S = 1.0

CFG = rollout.Settings(record_every=1)
CASES = {"passive": (passive_params, CFG), "active": (default_params, CFG),
         "active, explicit": (default_params, CFG._replace(implicit_muscles=False))}


@pytest.fixture(scope="module")
def model():
    return load()


@pytest.fixture(scope="module")
def scenario(model):
    scen = sc.sled(model.dt, lead_in=0.2).truncated(WINDOW_S)
    assert scen.t[0] == pytest.approx(-0.2) and scen.t[-1] > 0.75  # onset at t = 0 is inside
    return scen


@pytest.fixture(scope="module")
def mjx_rollout(model):
    """``cfg -> jitted (p, drive) -> Result``."""
    mx = rollout.put_model(model)

    def make(cfg):
        # mx closed over (compile-time constants): ~30x faster on CPU than as an argument
        ro = rollout.make_rollout(model, cfg)
        return jax.jit(lambda p, drive: ro(mx, p, drive))

    return make


def native_rollout(model, cfg, p, scen: sc.Scenario):
    """Head angles (deg, (T, 3)) and T1 angles (deg, (T, 2)) of native MuJoCo, before each step.

    Each step: ``mj_forward`` on the current state, then the library's own plant step
    (:func:`mjx_rider.plant.plant_step`, jitted, float64) on MuJoCo's ``xmat``, ``ten_length``
    and ``ten_velocity``; its tendon controls and ``qfrc_applied`` go into ``mj_step``."""
    m = model.mj
    st = plant.structure(model)
    implicit = cfg.implicit_muscles
    step = jax.jit(lambda p, s, sens, ref: plant.plant_step(st, plant.DEFAULTS, p, s, sens, ref,
                                                            with_dv=implicit))
    d = mujoco.MjData(m)
    drive = scen.drive()
    ref_all = [np.asarray(x) for x in (drive.veh_pos, drive.veh_vel, drive.veh_acc,
                                       drive.t1_pos, drive.t1_vel)]
    t1_drv = jnp.asarray(float(drive.t1_drive))
    # initial state, as rollout.rollout builds it
    d.qpos[:] = m.qpos0
    d.qpos[st.q_veh] = ref_all[0][0]
    d.qpos[st.q_t1] = float(drive.t1_drive) * ref_all[3][0]
    d.qvel[:] = 0.0
    d.qvel[st.v_veh] = ref_all[1][0]
    mujoco.mj_kinematics(m, d)
    xmat0 = jnp.asarray(d.xmat[model.head_body].reshape(3, 3))
    ang0 = plant.sensed_angles(st, xmat0, jnp.asarray(d.qpos)).at[2].set(0.0)
    delay_steps = int(np.ceil(cfg.max_delay / model.dt))
    state = plant.plant_init(st, p, ang0, delay_steps, jnp.float64)

    head, t1 = [], []
    for k in range(scen.steps):
        mujoco.mj_forward(m, d)  # xmat, ten_length, ten_velocity of the current (qpos, qvel)
        sens = plant.read_sensors(st, d, d.ten_length, d.ten_velocity, d.qpos, d.qvel)
        ref = plant.Reference(*(jnp.asarray(r[k]) for r in ref_all), t1_drv)
        state, out = step(p, state, sens, ref)
        head.append(np.asarray(out.angles))
        t1.append(d.qpos[st.q_t1].copy())
        d.ctrl[:] = np.asarray(out.ctrl)
        d.qfrc_applied[:] = np.asarray(out.qfrc_applied)
        if implicit:
            mujoco.mj_forward(m, d)  # qacc with the muscle forces at the current velocity
            d.qacc[:] = implicit_qacc(m, d, np.asarray(out.dtension_dv))
            mujoco.mj_Euler(m, d)
        else:
            mujoco.mj_step(m, d)
    return np.rad2deg(np.array(head)), np.rad2deg(np.array(t1))


def implicit_qacc(m, d, dtension_dv):
    """``(M + dt J^T C J)^-1 M qacc`` from native MuJoCo's mass matrix and tendon Jacobian
    (each muscle i drives tendon i with gear 1: the plant's order), ``C = max(dT/dv, 0)``."""
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    J = np.zeros((m.ntendon, m.nv))
    mujoco.mju_sparse2dense(J, d.ten_J, m.ten_J_rownnz, m.ten_J_rowadr, m.ten_J_colind)
    c = np.maximum(dtension_dv, 0.0)
    return np.linalg.solve(M + m.opt.timestep * J.T @ (c[:, None] * J), M @ d.qacc)


@pytest.fixture(scope="module", params=list(CASES))
def both(request, model, scenario, mjx_rollout):
    make_params, cfg = CASES[request.param]
    p = strong(make_params())
    res = mjx_rollout(cfg)(p, scenario.drive())
    jax.block_until_ready(res)
    nat_head, nat_t1 = native_rollout(model, cfg, p, scenario)
    return request.param, res, nat_head, nat_t1


def test_head_pitch_matches_native(both, scenario):
    name, res, nat_head, nat_t1 = both
    assert rollout.status_names(res.status) == ["ok"]
    head = np.asarray(res.out.head)
    assert head.shape == nat_head.shape == (scenario.steps, 3)
    # the window really contains the event: the head moves by degrees after the onset
    assert np.ptp(nat_head[:, 0]) > 1.0
    err = np.abs(head - nat_head).max(axis=0)
    err_t1 = np.abs(np.asarray(res.out.t1) - nat_t1).max()
    print(f"\n[{name}] max |MJX - native| over {scenario.steps} steps: pitch {err[0]:.3g} deg, "
          f"roll {err[1]:.3g} deg, yaw {err[2]:.3g} deg, T1 {err_t1:.3g} deg "
          f"(pitch range {nat_head[:, 0].min():.2f}..{nat_head[:, 0].max():.2f} deg)")
    assert err[0] < REQUIRED_DEG
    tight = TIGHT_DEG[name]
    assert err[0] < tight
    assert err[1] < tight and err[2] < tight
    assert err_t1 < tight
