"""mjx_rider.kinematics against native MuJoCo (float64) and against mjx's own stages.

The oracle is ``mujoco.mj_forward``: body frames, site positions, tendon lengths, velocities and
moment arms (or, where the tendon Jacobian is not formed, the actuator forces it would give),
the mass matrix, bias forces and the smooth acceleration, at random states of the rider and of a
small test model with slide joints, a tendon whose two sites share a body and tendons of 2 to 4
sites. Then: the structure the rewrite exists for (no fused kernel of the vmapped position stage
writes out a long quaternion chain: ``mjx_rider.hlo.fusion_expansion``), the fall-backs to
``mjx`` (geometric wrapping, tendon armature, ``xfrc_applied``), and the refusal of other joints.
"""

from __future__ import annotations

import functools
import operator
import re

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from mjx_rider import hlo
from mjx_rider import kinematics as K
from mjx_rider import model as M

SMALL = """
<mujoco>
  <option timestep="0.001"><flag contact="disable" constraint="disable"/></option>
  <worldbody>
    <site name="w0" pos="0.1 0.2 0.3"/>
    <body name="cart">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="z" type="slide" axis="0 0 1"/>
      <geom type="box" size=".1 .1 .1" mass="2"/>
      <site name="c0" pos="0.1 0 0"/>
      <site name="c1" pos="0 0.1 0.05"/>
      <body name="arm" pos="0 0 0.2" quat="0.9 0.1 0.3 0.2">
        <joint name="h1" type="hinge" axis="0 1 0" pos="0 0 -0.05"/>
        <joint name="h2" type="hinge" axis="1 0 1"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.3" size="0.03" mass="1"/>
        <site name="a0" pos="0.02 0 0.1"/>
        <site name="a1" pos="-0.02 0.01 0.25"/>
        <body name="hand" pos="0 0 0.3">
          <joint name="h3" type="hinge" axis="0 0 1"/>
          <geom type="sphere" size="0.05" mass="0.5" pos="0.05 0 0"/>
          <site name="h0" pos="0.05 0.02 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <tendon>
    <spatial name="t0">
      <site site="w0"/><site site="c0"/><site site="a0"/><site site="h0"/>
    </spatial>
    <spatial name="same_body"><site site="c0"/><site site="c1"/></spatial>
    <spatial name="t2"><site site="c1"/><site site="a1"/><site site="h0"/></spatial>
  </tendon>
  <actuator>
    <motor tendon="t0" gear="2"/><motor tendon="t2"/><motor joint="h1"/>
  </actuator>
</mujoco>
"""


def _states(mj: mujoco.MjModel, n: int, seed: int):
    rng = np.random.default_rng(seed)
    q = mj.qpos0 + rng.normal(0.0, 0.4, (n, mj.nq))
    v = rng.normal(0.0, 2.0, (n, mj.nv))
    u = rng.normal(0.0, 1.0, (n, mj.nu))
    return q, v, u


# SMALL with tendon motors only (the rider's kind of actuator: the lean actuation runs), a joint
# spring and damper (mjx's passive forces and its damped Euler step run) and a gear and gain
MOTORS = SMALL.replace(
    '<motor joint="h1"/>', '<general tendon="same_body" gear="0.5" gainprm="3"/>'
).replace(
    '<joint name="h3" type="hinge" axis="0 0 1"/>',
    '<joint name="h3" type="hinge" axis="0 0 1" stiffness="2" damping="0.3"/>',
)
# two trees from the world, a welded body between jointed ones, a body with three hinges about
# oblique axes and an offset inertial frame (the centre-of-mass stages' static chains and sums)
TREES = """
<mujoco>
  <option timestep="0.001" gravity="0.3 -0.2 -9.81">
    <flag contact="disable" constraint="disable"/>
  </option>
  <worldbody>
    <body name="a" pos="0.1 0 0.5" quat="0.8 0.2 0.4 0.1">
      <joint name="a1" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0 0 0.3" size="0.03" mass="1"/>
      <body name="weld" pos="0 0.05 0.3" quat="0.7 0 0.7 0">
        <geom type="box" size=".05 .02 .03" pos="0.02 0 0" mass="0.4"/>
        <body name="b" pos="0 0 0.1">
          <joint name="b1" type="hinge" axis="1 1 0" pos="0.01 0 0"/>
          <joint name="b2" type="hinge" axis="0 0.3 1"/>
          <joint name="b3" type="hinge" axis="1 0 0" pos="0 0.02 -0.01"/>
          <inertial pos="0.03 -0.01 0.02" quat="0.9 0.1 0 0.4" mass="0.7"
                    diaginertia="0.003 0.002 0.001"/>
          <site name="b0" pos="0.05 0.02 0" quat="0.6 0.8 0 0"/>
        </body>
      </body>
    </body>
    <body name="c" pos="-0.4 0.2 0.1">
      <joint name="c1" type="slide" axis="0 0 1"/>
      <joint name="c2" type="hinge" axis="0 0 1"/>
      <geom type="sphere" size="0.05" mass="0.5" pos="0.05 0 0"/>
      <body name="d" pos="0.2 0 0"><geom type="sphere" size="0.03" mass="0.2"/></body>
    </body>
  </worldbody>
</mujoco>
"""
MODELS = {"small": SMALL, "motors": MOTORS, "trees": TREES}


def _load(which: str) -> mujoco.MjModel:
    return M.load().mj if which == "rider" else mujoco.MjModel.from_xml_string(MODELS[which])


def _native(mj: mujoco.MjModel, q, v, u) -> dict:
    d = mujoco.MjData(mj)
    d.qpos[:], d.qvel[:], d.ctrl[:] = q, v, u
    mujoco.mj_forward(mj, d)
    qm = np.zeros((mj.nv, mj.nv))
    mujoco.mj_fullM(mj, d, qm)
    ten_j = np.zeros((mj.ntendon, mj.nv))  # MuJoCo keeps the tendon Jacobian sparse
    for t in range(mj.ntendon):
        a, n = mj.ten_J_rowadr[t], mj.ten_J_rownnz[t]
        ten_j[t, mj.ten_J_colind[a : a + n]] = d.ten_J[a : a + n]
    return {
        "xpos": d.xpos.copy(),
        "xmat": d.xmat.reshape(-1, 3, 3).copy(),
        "xaxis": d.xaxis.copy(),
        "xanchor": d.xanchor.copy(),
        "site_xpos": d.site_xpos.copy(),
        "site_xmat": d.site_xmat.reshape(-1, 3, 3).copy(),
        "geom_xpos": d.geom_xpos.copy(),
        "geom_xmat": d.geom_xmat.reshape(-1, 3, 3).copy(),
        "xipos": d.xipos.copy(),
        "ximat": d.ximat.reshape(-1, 3, 3).copy(),
        "subtree_com": d.subtree_com.copy(),
        "cinert": d.cinert.copy(),
        "cdof": d.cdof.copy(),
        "cvel": d.cvel.copy(),
        "cdof_dot": d.cdof_dot.copy(),
        "ten_length": d.ten_length.copy(),
        "ten_J": ten_j,
        "M": qm,
        "qfrc_bias": d.qfrc_bias.copy(),
        "qfrc_passive": d.qfrc_passive.copy(),
        "qfrc_actuator": d.qfrc_actuator.copy(),
        "ten_velocity": d.ten_velocity.copy(),
        "qacc_smooth": d.qacc_smooth.copy(),
    }


def _ours(mj: mujoco.MjModel, mx, q, v, u, **plan_kw) -> dict:
    pl = K.plan(mj, **plan_kw)
    d = mjx.make_data(mx).replace(qpos=jnp.asarray(q), qvel=jnp.asarray(v), ctrl=jnp.asarray(u))
    d = K.fwd_position(mx, d, pl)
    d = K.fwd_velocity(mx, d, pl)
    d = K.fwd_acceleration(mx, K.fwd_actuation(mx, d, pl), pl)
    return {
        "xpos": d.xpos,
        "xmat": d.xmat,
        "xaxis": d.xaxis,
        "xanchor": d.xanchor,
        "site_xpos": d.site_xpos,
        "site_xmat": d.site_xmat,
        "geom_xpos": d.geom_xpos,
        "geom_xmat": d.geom_xmat,
        "xipos": d.xipos,
        "ximat": d.ximat,
        "subtree_com": d.subtree_com,
        "cinert": d._impl.cinert,
        "cdof": d.cdof,
        "cvel": d.cvel,
        "cdof_dot": d.cdof_dot,
        "ten_length": d.ten_length,
        "ten_J": K.tendon_jacobian(d, pl),  # formed, or built from the path's ends (points)
        "M": d._impl.M,
        "qfrc_bias": d.qfrc_bias,
        "qfrc_passive": d.qfrc_passive,
        "qfrc_actuator": d.qfrc_actuator,
        "ten_velocity": d._impl.ten_velocity,
        "qacc_smooth": d.qacc_smooth,
    }


ROUTES = {  # plan() options of each tendon route, and the Plan flags they give
    "full": (dict(lean_jacobian=False, compact_jacobian=False), (False, False)),
    "compact": (dict(lean_jacobian=False), (False, True)),
    "points": (dict(lean_jacobian=True), (True, False)),
}


@pytest.mark.parametrize(
    "which,route",
    [
        ("small", "full"),
        ("motors", "full"),
        ("motors", "compact"),
        ("motors", "points"),
        ("trees", "full"),
        ("rider", "full"),
        ("rider", "compact"),
        ("rider", "points"),
    ],
)
def test_stages_match_native_mujoco(which, route):
    """Every stage's output against mj_forward, on each tendon route the model allows: the
    whole tendon Jacobian formed (``full``), only its nonzero rows (``compact``, the
    default), or none (``points``: tendon velocities and actuator forces through the path's
    sites); and the tendon Jacobian the implicit muscle step builds from each
    (``kinematics.tendon_jacobian``)."""
    mj = _load(which)
    mx = mjx.put_model(mj)
    kw, flags = ROUTES[route]
    pl = K.plan(mj, **kw)
    if which in ("small", "trees"):  # a joint motor / no tendons: only mjx's route
        flags = (False, False)
    assert (pl.point_forces, pl.compact) == flags  # the plan takes the route asked for
    for q, v, u in zip(*_states(mj, 3, seed=7)):
        want, got = _native(mj, q, v, u), _ours(mj, mx, q, v, u, **kw)
        # the implicit muscle step forms only the Plan's tendon dofs: the others are zero
        others = np.setdiff1d(np.arange(mj.nv), K.plan(mj).tendon_dofs)
        assert np.max(np.abs(want["ten_J"][:, others]), initial=0.0) < 1e-12, which  # round-off
        for k, w in want.items():
            g = np.asarray(got[k])
            assert g.shape == w.shape, (which, k, g.shape, w.shape)
            if not w.size:  # "trees" has no tendons or actuators
                continue
            scale = max(1.0, float(np.max(np.abs(w))))
            assert np.max(np.abs(g - w)) <= 1e-9 * scale, (which, k, np.max(np.abs(g - w)))


def test_small_model_exercises_the_cases():
    """The test model has what the rider lacks: slide joints, a same-body segment, a tendon
    anchored in the world, tendons of different lengths (so the padding of the sum is used)."""
    mj = mujoco.MjModel.from_xml_string(SMALL)
    pl = K.plan(mj)
    assert pl.site_tendons and not pl.armature and not pl.xfrc
    assert (pl.seg_moving == 0).sum() == 1  # c0 -> c1 on the cart
    assert pl.ten_seg.shape == (3, 3) and pl.ten_pad.sum() == 3 + 1 + 2  # padding used
    assert pl.no_passive and pl.dense_solve and not pl.euler_damping
    assert pl.actuation is None  # a joint motor: mjx's fwd_actuation
    assert not pl.point_forces  # the joint motor needs the transmission's moments
    mo = K.plan(mujoco.MjModel.from_xml_string(MOTORS))
    assert list(mo.actuation) == [0, 2, 1] and not mo.no_passive and mo.euler_damping
    assert mo.compact and not mo.point_forces  # joint springs do not read ten_J
    assert K.plan(mujoco.MjModel.from_xml_string(MOTORS), lean_jacobian=True).point_forces
    mmo = mujoco.MjModel.from_xml_string(MOTORS)
    starts = [a for a, _ in mo.body_ends]
    assert starts == sorted(starts) and mo.body_ends[-1][1] == 2 * len(mo.seg_site)
    for b, (a, z) in enumerate(mo.body_ends):  # each body's slice holds exactly its ends
        assert np.all(mmo.site_bodyid[mo.end_site[a:z]] == b)
    rider = K.plan(M.load().mj)  # every shortcut holds for the rider
    assert rider.site_tendons and rider.no_passive and rider.dense_solve and rider.compact
    assert rider.actuation is not None and not rider.euler_damping and not rider.armature
    for xml in (
        SMALL.replace('<spatial name="t2">', '<spatial name="t2" stiffness="5">'),
        SMALL.replace('<spatial name="t2">', '<spatial name="t2" limited="true" range="0 1">'),
    ):  # a tendon spring or limit reads ten_J: it is formed again, whole
        other = mujoco.MjModel.from_xml_string(xml.replace('<motor joint="h1"/>', ""))
        assert not K.plan(other).compact and not K.plan(other, lean_jacobian=True).point_forces
    assert not rider.point_forces and list(rider.tendon_dofs) == list(range(6, 12))
    assert rider.mov_seg.size == 114 and rider.ten_mov_pad.sum() == 114
    assert rider.ten_mov.shape == (76, 3)
    assert {int(t) for t in mj.jnt_type} == {
        int(mujoco.mjtJoint.mjJNT_SLIDE),
        int(mujoco.mjtJoint.mjJNT_HINGE),
    }


def test_rider_stages_match_mjx_batched():
    """vmapped over states (the suite runs float64): the same numbers as mjx's own stages."""
    mj = M.load().mj
    mx = mjx.put_model(mj)
    pl = K.plan(mj)
    q, v, u = (jnp.asarray(a) for a in _states(mj, 6, seed=3))
    d0 = mjx.make_data(mx)

    def ref(q, v, u):
        d = mjx.fwd_velocity(mx, mjx.fwd_position(mx, d0.replace(qpos=q, qvel=v, ctrl=u)))
        return mjx.fwd_acceleration(mx, mjx.fwd_actuation(mx, d))

    def ours(q, v, u, pl=pl):
        d = K.fwd_velocity(mx, K.fwd_position(mx, d0.replace(qpos=q, qvel=v, ctrl=u), pl), pl)
        return K.fwd_acceleration(mx, K.fwd_actuation(mx, d, pl), pl)

    jac = K.plan(mj, compact_jacobian=False)
    a, b = jax.jit(jax.vmap(ref))(q, v, u), jax.jit(jax.vmap(ours))(q, v, u)
    c = jax.jit(jax.vmap(functools.partial(ours, pl=jac)))(q, v, u)
    points = K.plan(mj, lean_jacobian=True)
    e = jax.jit(jax.vmap(functools.partial(ours, pl=points)))(q, v, u)
    for name in (
        "xpos",
        "xquat",
        "site_xpos",
        "ten_length",
        "qfrc_bias",
        "qfrc_actuator",
        "qacc_smooth",
        "_impl.ten_velocity",
    ):
        x = np.asarray(operator.attrgetter(name)(a))
        for got in (b, c, e):
            y = np.asarray(operator.attrgetter(name)(got))
            np.testing.assert_allclose(y, x, rtol=1e-10, atol=1e-10 * np.abs(x).max(), err_msg=name)
    np.testing.assert_allclose(c._impl.ten_J, a._impl.ten_J, atol=1e-12)
    for got in (b, c):
        np.testing.assert_allclose(got._impl.wrap_xpos, a._impl.wrap_xpos, atol=1e-12)
        np.testing.assert_array_equal(got._impl.ten_wrapadr, a._impl.ten_wrapadr)


def test_position_stage_has_no_written_out_quaternion_chain():
    """mjx's kinematics under vmap fused the head's 9-hinge quaternion chain into kernels of
    1.6e9 operations per element on this CPU (130 ms a step for 4 worlds); with the frames
    materialised per body no fused kernel of the stage exceeds ~1e5 (float32 or 64 alike)."""
    mj = M.load().mj
    mx = mjx.put_model(mj)
    pl = K.plan(mj)
    d0 = mjx.make_data(mx)
    q = jnp.asarray(np.tile(mj.qpos0, (4, 1)))
    f = jax.jit(jax.vmap(lambda q: K.fwd_position(mx, d0.replace(qpos=q), pl).ten_length))
    text = f.lower(q).compile().as_text()
    worst = hlo.fusion_expansion(text, top=1)
    assert worst and worst[0].expanded < 1e6, worst


def test_plan_falls_back_to_mjx_where_its_shortcuts_do_not_hold():
    wrap = SMALL.replace(
        '<site name="h0" pos="0.05 0.02 0"/>',
        '<site name="h0" pos="0.05 0.02 0"/><geom name="cyl" type="cylinder" '
        'size="0.02 0.05" mass="0.1"/>',
    )
    wrap = wrap.replace(
        '<site site="c1"/><site site="a1"/><site site="h0"/>',
        '<site site="c1"/><geom geom="cyl"/><site site="h0"/>',
    )
    assert not K.plan(mujoco.MjModel.from_xml_string(wrap)).site_tendons
    arm = SMALL.replace('<spatial name="t2">', '<spatial name="t2" armature="0.1">')
    assert K.plan(mujoco.MjModel.from_xml_string(arm)).armature
    assert K.plan(mujoco.MjModel.from_xml_string(SMALL), xfrc=True).xfrc
    arm = SMALL.replace('<spatial name="t2">', '<spatial name="t2" armature="0.1">')
    mj = mujoco.MjModel.from_xml_string(arm)
    mx = mjx.put_model(mj)
    q, v, u = (a[0] for a in _states(mj, 1, seed=11))
    want, got = _native(mj, q, v, u), _ours(mj, mx, q, v, u)
    for k in ("M", "qfrc_bias", "qacc_smooth"):
        np.testing.assert_allclose(np.asarray(got[k]), want[k], rtol=1e-9, atol=1e-9, err_msg=k)


def test_other_joint_types_are_refused_by_name():
    ball = SMALL.replace(
        '<joint name="h2" type="hinge" axis="1 0 1"/>', '<joint name="h2" type="ball"/>'
    )
    mx = mjx.put_model(mujoco.MjModel.from_xml_string(ball))
    with pytest.raises(ValueError, match=r"hinge and slide joints only.*mjJNT_BALL"):
        K.kinematics(mx, mjx.make_data(mx))


@pytest.mark.parametrize("which", ["small", "motors", "rider"])
def test_one_euler_step_matches_mj_step(which):
    """The whole step (positions to Euler) against ``mujoco.mj_step``: the lean Euler advance
    where there is no dof damping (small, rider), mjx's damped step where there is (motors)."""
    mj = _load(which)
    mx = mjx.put_model(mj)
    pl = K.plan(mj)
    assert pl.euler_damping == (which == "motors")
    for q, v, u in zip(*_states(mj, 2, seed=5)):
        d = mujoco.MjData(mj)
        d.qpos[:], d.qvel[:], d.ctrl[:] = q, v, u
        mujoco.mj_step(mj, d)
        x = mjx.make_data(mx).replace(qpos=jnp.asarray(q), qvel=jnp.asarray(v), ctrl=jnp.asarray(u))
        x = K.fwd_velocity(mx, K.fwd_position(mx, x, pl), pl)
        x = K.fwd_acceleration(mx, K.fwd_actuation(mx, x, pl), pl)
        x = K.euler(mx, x.replace(qacc=x.qacc_smooth), pl)
        np.testing.assert_allclose(np.asarray(x.qvel), d.qvel, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(np.asarray(x.qpos), d.qpos, rtol=1e-9, atol=1e-12)


def test_chol_solve_against_numpy_and_fused_under_vmap():
    rng = np.random.default_rng(0)
    n = 12
    g = rng.normal(size=(5, n, n))
    a = g @ g.transpose(0, 2, 1) + n * np.eye(n)
    b = rng.normal(size=(5, n))
    f = jax.jit(jax.vmap(K.chol_solve))
    np.testing.assert_allclose(
        np.asarray(f(a, b)), np.linalg.solve(a, b[..., None])[..., 0], rtol=1e-10
    )
    bad = a.copy()
    bad[0, 3, 3] = -1.0  # not positive definite: NaN, as the library Cholesky gives
    assert np.isnan(np.asarray(f(bad, b))[0]).any()
    # element-wise over the batch: no library call (LAPACK here, cuSOLVER on a GPU) remains
    # (read the instructions, not the stack-frame tables the text now also carries)
    ops = _opcodes(f.lower(a, b).compile().as_text())
    assert not {"cholesky", "custom-call"} & ops, ops
    lib = jax.jit(
        jax.vmap(lambda a, b: jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(a), b))
    )
    assert "custom-call" in _opcodes(lib.lower(a, b).compile().as_text())  # the check can fail


def _opcodes(hlo_text: str) -> set[str]:
    """The opcodes of an HLO module's instructions (``%x = f32[..] opcode(...)``; a tuple
    shape has spaces, so any lower-case word before a parenthesis counts)."""
    return set(re.findall(r"[\s}]([a-z][a-z-]*)\(", hlo_text))


def test_chol_solve_derivative_is_the_solve_s_against_central_differences():
    """The closed-form JVP / VJP of the written-out solve against central differences of
    numpy's solve (float64), along random directions in both the matrix and the right side."""
    rng = np.random.default_rng(1)
    n = 12
    g = rng.normal(size=(n, n))
    a = g @ g.T + n * np.eye(n)
    b = rng.normal(size=n)
    da = rng.normal(size=(n, n))
    da = da + da.T  # a symmetric direction: the mass matrix stays symmetric
    db = rng.normal(size=n)
    h = 1e-6
    fd = (np.linalg.solve(a + h * da, b + h * db) - np.linalg.solve(a - h * da, b - h * db)) / (
        2 * h
    )
    x, dx = jax.jvp(
        K.chol_solve, (jnp.asarray(a), jnp.asarray(b)), (jnp.asarray(da), jnp.asarray(db))
    )
    np.testing.assert_allclose(np.asarray(x), np.linalg.solve(a, b), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(dx), fd, rtol=1e-7, atol=1e-10)
    # reverse mode: <w, dx> = <grad_a, da> + <grad_b, db> for a random cotangent w
    w = rng.normal(size=n)
    ga, gb = jax.grad(lambda a, b: jnp.dot(w, K.chol_solve(a, b)), argnums=(0, 1))(
        jnp.asarray(a), jnp.asarray(b)
    )
    np.testing.assert_allclose(
        float(np.sum(np.asarray(ga) * da) + np.dot(np.asarray(gb), db)), float(w @ fd), rtol=1e-7
    )
    # under vmap too (the rollout's batch)
    xs = jax.vmap(jax.grad(lambda a, b: jnp.sum(K.chol_solve(a, b) ** 2), argnums=1))(
        jnp.asarray(np.stack([a, a])), jnp.asarray(np.stack([b, 2 * b]))
    )
    ainv = np.linalg.inv(a)
    np.testing.assert_allclose(np.asarray(xs[1]), 2 * ainv.T @ (ainv @ (2 * b)), rtol=1e-10)


def test_rollout_is_the_same_on_every_tendon_route(monkeypatch):
    """A rollout of the active rider through the sled's onset (the implicit muscle term reads
    the tendon Jacobian) gives the same trajectory on the three tendon routes, float64."""
    from mjx_rider import rollout
    from mjx_rider import scenarios as sc
    from mjx_rider.params import default_params

    model = M.load()
    scen = sc.sled(model.dt, lead_in=0.05).truncated(0.15)
    mx = rollout.put_model(model)
    plan = K.plan
    out = {}
    for route, (kw, flags) in ROUTES.items():
        monkeypatch.setattr(K, "plan", functools.partial(plan, **kw))
        assert (K.plan(model.mj).point_forces, K.plan(model.mj).compact) == flags, route
        ro = rollout.make_rollout(model, rollout.Settings(record_every=1))
        res = jax.jit(lambda p, drive, ro=ro: ro(mx, p, drive))(default_params(), scen.drive())
        assert rollout.status_names(res.status) == ["ok"], route
        out[route] = np.concatenate([res.out.neck_angles, res.out.activation], axis=1)
    moved = np.ptp(out["full"][:, :-5], axis=0).max()
    assert moved > 0.1, moved  # the neck moves in this window (deg)
    for route in ("compact", "points"):
        np.testing.assert_allclose(out[route], out["full"], rtol=0, atol=1e-10, err_msg=route)
