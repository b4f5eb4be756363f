"""MJX's position, velocity and acceleration stages for the rider, without costs XLA keeps.

The step of ``mjx_rider.rollout`` runs :func:`fwd_position`, :func:`fwd_velocity` and
:func:`fwd_acceleration`: the same ``mujoco.mjx`` stages in the same order as ``mjx``'s, with
three changes, each checked against ``mjx`` and native MuJoCo (``tests/test_kinematics.py``):

1. **Body frames computed once per body** (:func:`kinematics`). ``mjx``'s ``smooth.kinematics``
   composes each body's orientation as a chain of quaternion products, one per joint from the
   world down (the rider's head sits under 9 hinges). XLA fuses that chain and every consumer of
   it (the body's matrix, its joint axes, each of its sites) into kernels that recompute each
   output element from the chain's start; a quaternion product reads all four entries of the
   previous one, so the expression grows like 4^n with the chain's length. On a CPU with
   ``vmap`` the step's largest kernels were such chains written out to 1.6e9 operations per
   element (``mjx_rider.hlo.fusion_expansion``), and 4 worlds took ~130 ms a step against
   ~0.2 ms for one. Here each body's position and orientation pass through
   ``jax.lax.optimization_barrier``, so XLA materialises them once. (The GPU compiler's fusion
   already avoided the blow-up: no change there, ``benchmarks/results/``.)
2. **Site tendons by their structure** (:func:`site_tendons`). ``mjx``'s ``smooth.tendon``
   computes, for every tendon segment, the full 3 x nv Jacobians of both end points, with each
   point's ancestor mask found by a tree scan at run time, then sums segments into tendons by a
   scatter. For tendons that are chains of sites (the rider's 76 muscle paths, 152 segments) the
   masks are static, and a segment's moment is ``v . (J1 - J0)`` with ``v`` its unit vector,
   i.e. ``lin_j . v + ang_j . ((p - c) x v)`` per dof ``j`` and end ``p``: element-wise
   products, and a static gather-and-sum of segments into tendons, no scatter.
3. **No terms that are zero by construction.** ``mjx`` adds ``J^T A J`` of the tendon
   armature ``A`` to the mass matrix, and the bias of the tendon Jacobian's time derivative,
   for every model with tendons, and accumulates ``xfrc_applied`` through a Jacobian per body
   in every step. MuJoCo's C code skips the armature terms when ``A`` is zero; here they are
   skipped then too, and run as ``mjx`` runs them otherwise; the rider never sets
   ``xfrc_applied`` (:func:`fwd_acceleration`).

:func:`plan` reads the static structure these need from the host ``MjModel``; hinge and slide
joints only and no mocap bodies (what the rider has): anything else is refused.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx
from mujoco.mjx._src import collision_driver, constraint, math, passive, smooth, support

_HINGE, _SLIDE = int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)
_SITE = int(mujoco.mjtWrap.mjWRAP_SITE)


class Plan(NamedTuple):
    """Static structure of the position, velocity and acceleration stages (NumPy, closed
    over)."""

    site_tendons: bool  # every tendon a chain of sites: site_tendons() instead of mjx's
    armature: bool  # some tendon has armature: mjx's tendon_armature / tendon_bias run
    seg_site: np.ndarray  # (nseg, 2) the sites at a segment's two ends
    seg_mask: np.ndarray  # (nseg, 2, nv) 1 where the dof moves that end's body
    seg_root: np.ndarray  # (nseg, 2) the root body of each end (its subtree_com is the origin)
    seg_moving: np.ndarray  # (nseg,) 1 where the two ends lie on different bodies
    ten_seg: np.ndarray  # (ntendon, kmax) a tendon's segments; nseg (a zero row) pads
    wrap_site: np.ndarray  # (nwrap,) the site of each wrap object
    xfrc: bool  # xfrc_applied may be nonzero: mjx's fwd_acceleration accumulates it


def plan(
    mj: mujoco.MjModel, *, lean_tendons: bool = True, skip_armature: bool = True, xfrc: bool = False
) -> Plan:
    """The :class:`Plan` of a host model. ``lean_tendons=False`` / ``skip_armature=False``
    keep ``mjx``'s own tendon stage / armature terms (the before rows of the benchmarks);
    ``xfrc=True`` keeps ``mjx``'s accumulation of ``xfrc_applied`` (the rider never sets it:
    its ``mjx.Data`` is rebuilt each step from a template)."""
    armature = bool(np.any(mj.tendon_armature != 0)) or not skip_armature
    sites = mj.ntendon > 0 and bool(np.all(mj.wrap_type == _SITE)) and lean_tendons
    anc = np.zeros((mj.nbody, mj.nv))  # anc[b, j]: dof j moves body b
    for b in range(mj.nbody):
        a = b
        while a > 0:
            anc[b, mj.dof_bodyid == a] = 1.0
            a = mj.body_parentid[a]
    segs, owner = [], []
    if sites:
        for t in range(mj.ntendon):
            ids = mj.wrap_objid[mj.tendon_adr[t] : mj.tendon_adr[t] + mj.tendon_num[t]]
            segs += [(ids[k], ids[k + 1]) for k in range(len(ids) - 1)]
            owner += [t] * (len(ids) - 1)
    seg_site = np.array(segs, int).reshape(-1, 2)
    body = mj.site_bodyid[seg_site]
    per = [np.flatnonzero(np.asarray(owner) == t) for t in range(mj.ntendon if sites else 0)]
    ten_seg = np.full((len(per), max(map(len, per), default=0)), len(segs), int)
    for t, ids in enumerate(per):
        ten_seg[t, : len(ids)] = ids
    return Plan(
        sites,
        armature,
        seg_site,
        anc[body],
        mj.body_rootid[body],
        (body[:, 0] != body[:, 1]).astype(float),
        ten_seg,
        np.asarray(mj.wrap_objid if sites else [], int),
        xfrc,
    )


def _static(x) -> np.ndarray:
    return np.asarray(x)  # structure fields of an mjx.Model are numpy arrays


def check_joints(m: mjx.Model) -> None:
    """Raise ValueError unless every joint of ``m`` is a hinge or a slide and no body is a
    mocap body (what :func:`kinematics` handles)."""
    if m.nmocap:
        raise ValueError(f"mjx_rider.kinematics handles no mocap bodies; the model has {m.nmocap}")
    bad = sorted({int(t) for t in _static(m.jnt_type)} - {_HINGE, _SLIDE})
    if bad:
        names = [mujoco.mjtJoint(t).name for t in bad]
        raise ValueError(
            f"mjx_rider.kinematics handles hinge and slide joints only; the model "
            f"has {', '.join(names)}"
        )


def _frames(m: mjx.Model, qpos: jax.Array):
    """Per body, in tree order: position, orientation and the anchors and axes of its joints."""
    parent = _static(m.body_parentid)
    jadr, jnum = _static(m.body_jntadr), _static(m.body_jntnum)
    jtype, qadr = _static(m.jnt_type), _static(m.jnt_qposadr)
    pos, quat = [m.body_pos[0]], [m.body_quat[0]]
    anchors, axes = [None] * len(jtype), [None] * len(jtype)
    for b in range(1, len(parent)):
        p, q = pos[parent[b]], quat[parent[b]]
        x = p + math.rotate(m.body_pos[b], q)
        r = math.quat_mul(q, m.body_quat[b])
        for j in range(jadr[b], jadr[b] + jnum[b]):
            anchor = math.rotate(m.jnt_pos[j], r) + x
            axis = math.rotate(m.jnt_axis[j], r)
            angle = qpos[qadr[j]] - m.qpos0[qadr[j]]
            if jtype[j] == _HINGE:
                r = math.quat_mul(r, math.axis_angle_to_quat(m.jnt_axis[j], angle))
                x = anchor - math.rotate(m.jnt_pos[j], r)
            else:  # slide
                x = x + axis * angle
            anchors[j], axes[j] = anchor, axis
        x, r = jax.lax.optimization_barrier((x, r))  # one materialised frame per body
        pos.append(x)
        quat.append(r)
    return jnp.stack(pos), jnp.stack(quat), anchors, axes


def kinematics(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """``mjx.kinematics`` for a tree of hinge and slide joints (module docstring)."""
    check_joints(m)
    with jax.named_scope("kinematics"):
        xpos, xquat, anchors, axes = _frames(m, d.qpos)
        xmat = jax.vmap(math.quat_to_mat)(xquat)
        empty = jnp.zeros((0, 3), xpos.dtype)
        xanchor = jnp.stack(anchors) if anchors else empty
        xaxis = jnp.stack(axes) if axes else empty
        to_global = jax.vmap(support.local_to_global)
        xipos, ximat = to_global(xpos, xquat, m.body_ipos, m.body_iquat)
        d = d.replace(
            xanchor=xanchor,
            xaxis=xaxis,
            xpos=xpos,
            xquat=xquat,
            xmat=xmat,
            xipos=xipos,
            ximat=ximat,
        )
        if m.ngeom:
            gb = _static(m.geom_bodyid)
            gx, gm = to_global(xpos[gb], xquat[gb], m.geom_pos, m.geom_quat)
            d = d.replace(geom_xpos=gx, geom_xmat=gm)
        if m.nsite:
            sb = _static(m.site_bodyid)
            sx, sm = to_global(xpos[sb], xquat[sb], m.site_pos, m.site_quat)
            d = d.replace(site_xpos=sx, site_xmat=sm)
        return d


def site_tendons(m: mjx.Model, d: mjx.Data, pl: Plan) -> mjx.Data:
    """``mjx``'s ``smooth.tendon`` for tendons that are chains of sites (module docstring).

    Written as element-wise products and sums over the 3 spatial axes, so that XLA fuses the
    stage into a few loop kernels (as matrix products of inner size 3, or as a product with the
    segment-to-tendon matrix, it became cuBLAS calls and transposes: benchmarks/results/)."""
    p = d.site_xpos[pl.seg_site]  # (nseg, 2, 3)
    dif = p[:, 1] - p[:, 0]
    sq = jnp.sum(dif * dif, axis=-1)
    pos = sq > 0
    length = jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)  # safe gradient at 0
    tiny = length < mujoco.mjMINVAL
    vec = jnp.where(
        tiny[:, None],
        jnp.array([1.0, 0.0, 0.0], dif.dtype),
        dif / jnp.where(tiny, 1.0, length)[:, None],
    )
    ang, lin = d.cdof[:, :3], d.cdof[:, 3:]  # (nv, 3) each
    # a point's Jacobian column j: lin_j + ang_j x (point - origin); dotted with vec:
    # lin_j . vec + ang_j . ((point - origin) x vec)
    w = jnp.cross(p - d.subtree_com[pl.seg_root], vec[:, None])  # (nseg, 2, 3)

    def dot3(a, b):  # (..., 3) x (nv, 3) -> (..., nv), as three fused products
        return sum(a[..., k, None] * b[:, k] for k in range(3))

    lv = dot3(vec, lin)[:, None]  # (nseg, 1, nv)
    ends = (lv + dot3(w, ang)) * pl.seg_mask  # (nseg, 2, nv)
    moment = (ends[:, 1] - ends[:, 0]) * pl.seg_moving[:, None]
    pad = jnp.zeros((1,), length.dtype)
    ten_length = jnp.sum(jnp.concatenate([length, pad])[pl.ten_seg], axis=1)
    ten_j = jnp.sum(jnp.concatenate([moment, jnp.zeros_like(moment[:1])])[pl.ten_seg], axis=1)
    nwrap = pl.wrap_site.size
    num = np.asarray(m.tendon_num)
    xpos = d.site_xpos[pl.wrap_site]
    return d.tree_replace(
        {
            "ten_length": ten_length,
            "_impl.ten_J": ten_j,
            "_impl.ten_wrapadr": jnp.asarray(np.concatenate([[0], np.cumsum(num)[:-1]]), int),
            "_impl.ten_wrapnum": jnp.asarray(num, int),
            "_impl.wrap_xpos": jnp.concatenate([xpos, jnp.zeros_like(xpos)]).reshape(nwrap, 6),
            "_impl.wrap_obj": jnp.asarray(
                np.concatenate([-np.ones(nwrap), np.zeros(nwrap)]).reshape(nwrap, 2), int
            ),
        }
    )


def fwd_position(m: mjx.Model, d: mjx.Data, pl: Plan) -> mjx.Data:
    """``mjx.fwd_position`` with the changes of the module docstring."""
    with jax.named_scope("fwd_position"):
        d = kinematics(m, d)
        with jax.named_scope("com_pos"):
            d = smooth.com_pos(m, d)
        d = smooth.camlight(m, d)
        with jax.named_scope("tendon"):
            d = site_tendons(m, d, pl) if pl.site_tendons else smooth.tendon(m, d)
        with jax.named_scope("crb"):
            d = smooth.crb(m, d)
            if pl.armature:
                d = smooth.tendon_armature(m, d)
            d = smooth.factor_m(m, d)
        d = collision_driver.collision(m, d)
        d = constraint.make_constraint(m, d)
        with jax.named_scope("transmission"):
            return smooth.transmission(m, d)


def fwd_velocity(m: mjx.Model, d: mjx.Data, pl: Plan) -> mjx.Data:
    """``mjx.fwd_velocity`` with the changes of the module docstring."""
    with jax.named_scope("fwd_velocity"):
        d = d.tree_replace(
            {
                "_impl.actuator_velocity": d._impl.actuator_moment @ d.qvel,
                "_impl.ten_velocity": d._impl.ten_J @ d.qvel,
            }
        )
        with jax.named_scope("com_vel"):
            d = smooth.com_vel(m, d)
        with jax.named_scope("passive"):
            d = passive.passive(m, d)
        with jax.named_scope("rne"):
            d = smooth.rne(m, d)
        if pl.armature:
            d = smooth.tendon_bias(m, d)
        return d


def fwd_acceleration(m: mjx.Model, d: mjx.Data, pl: Plan) -> mjx.Data:
    """``mjx.fwd_acceleration``; without the ``xfrc_applied`` accumulation (a Jacobian per
    body) unless ``pl.xfrc``."""
    if pl.xfrc:
        return mjx.fwd_acceleration(m, d)
    with jax.named_scope("fwd_acceleration"):
        qfrc_smooth = d.qfrc_passive - d.qfrc_bias + d.qfrc_actuator + d.qfrc_applied
        return d.replace(qfrc_smooth=qfrc_smooth, qacc_smooth=smooth.solve_m(m, d, qfrc_smooth))
