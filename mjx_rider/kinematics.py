"""MJX's stages of a step for the rider, without costs XLA keeps.

The step of ``mjx_rider.rollout`` runs :func:`fwd_position`, :func:`fwd_velocity`,
:func:`fwd_actuation`, :func:`fwd_acceleration` and :func:`euler`: the same ``mujoco.mjx``
stages in the same order as ``mjx``'s, with eight changes, each checked against ``mjx`` and
native MuJoCo (``tests/test_kinematics.py``):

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
   already avoided the blow-up: no change there, ``benchmarks/results/``.) The frames are
   written as scalar algebra on the model's constants (:func:`_frames`): a hinge about a
   coordinate axis is a plane rotation, a zero joint offset or an identity body orientation
   costs nothing, and each body's rotation matrix is composed alongside its quaternion instead
   of being rebuilt from it. For the rider that is 502 traced equations against 3,841 through
   ``mjx``'s quaternion helpers (``jnp.insert``, ``jnp.cross``, ``jnp.dot`` on 3- and
   4-vectors), and 3,456 against 13,023 for the stage's reverse mode: smaller programs to
   compile, forward and above all reverse.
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
   ``xfrc_applied`` (:func:`fwd_acceleration`). Likewise, where the model has no joint or tendon
   springs or dampers, gravity compensation or fluid, ``qfrc_passive`` is zero and is not
   summed (``mjx`` multiplies ``ten_J^T`` by the zero tendon stiffness and damping).
4. **Plain tendon motors** (:func:`fwd_actuation`). Where every actuator is a stateless
   fixed-gain tendon motor without bias or clamping, one per tendon (the rider's 76),
   ``qfrc_actuator = ten_J^T (gear x gain x ctrl)`` is summed over tendons directly, without
   the transmission's gathered moment matrix and its matrix product.
5. **The solve and the step** (:func:`chol_solve`, :func:`euler`). For a dense mass matrix of
   at most ``DENSE_NV`` dofs the Cholesky factor and both triangular solves are written out
   entry by entry (element-wise over a ``vmap`` batch, no library call); without dof damping
   the Euler step is the plain semi-implicit advance, as in C ``mj_Euler`` (``mjx``
   re-factors the unchanged mass matrix and solves again), element-wise over the dofs where
   every joint is a hinge or a slide and nothing has activations. The solve's derivative is its
   closed form with the primal's factor (:func:`chol_solve`), not autodiff of the factor.
6. **No tendon Jacobian where nothing needs it** (:func:`path_velocity`, :func:`path_forces`).
   When the tendons drive only plain motors (change 4) and have no armature, springs, dampers
   or limits, ``ten_J`` is read twice a step: ``ten_J qvel`` (tendon velocities) and
   ``ten_J^T f`` (actuator forces). Both follow from the path's sites without forming it: a
   segment's rate is its unit vector dotted with the difference of its end points' velocities
   (read off the bodies' ``cvel``), and a tendon's tension acts at each segment's ends as two
   point forces along it, whose wrenches are summed per body, then over the bodies each dof
   moves, and dotted with ``cdof``. That is 2 x 3 numbers a segment end instead of ``nv``: for
   the rider 152 segments x 2 ends x 6 against x 12 dofs, and no (76, 12) ``ten_J`` written and
   read back. ``d._impl.ten_J`` then keeps the template's zeros. On the 2-core CPU a step ran
   1.5-2x faster than with the whole ``ten_J``; on an H100 at 65,536 worlds it ran 24 % slower
   (12.6 against 16.5 M world-steps/s: XLA recomputed the site positions in the velocity kernel
   with the batch axis minor; ``benchmarks/results/gpu_2026-12-23b.md``). Change 8 is faster
   than it on both, so this route is taken only when asked: ``plan(lean_jacobian=True)``.
7. **Centre-of-mass quantities without tree scans** (:func:`com_pos`, :func:`com_vel`).
   ``mjx``'s ``smooth.com_pos`` and ``com_vel`` walk the tree level by level
   (``scan.body_tree``: a gather, a vmapped body function and a scatter per level). For hinge
   and slide joints (one dof each) the subtree sums are static sums over each body's subtree,
   ``cinert`` and ``cdof`` are one element-wise expression over all bodies and joints, the
   velocity before a dof is its parent dof's plus that dof's ``cdof qvel`` (the static dof
   chain), and ``cdof_dot`` is ``mjx``'s motion cross product mapped over all dofs. With
   change 1's frames the rider's step traced 5,331 equations against 7,868 at 5d2f6f2
   (com_vel 148 against 1,680, com_pos 397 against 1,005); the reverse pass shrinks in
   proportion. :func:`rne` does the same for ``smooth.rne``'s bias forces (gravity and
   velocity products, no ``qacc`` term).
8. **A compact tendon Jacobian** (:func:`compact_jacobian_t`). Where ``ten_J`` is formed
   (change 6's route not taken) and read only by the step itself (change 6's conditions), only
   its nonzero part is formed: the rows of ``ten_J^T`` for ``Plan.tendon_dofs`` (the dofs that
   change some tendon's length: the rider's 6 neck dofs of 12), from the segments whose ends
   lie on different bodies (114 of 152), dofs major and tendons minor, which is the layout its
   three readers (tendon velocities, actuator forces, the implicit muscle term) reduce over.
   Change 2's ``_segments`` wrote a (152, 12) moment per world and gathered it into a (76, 12)
   ``ten_J`` through transposes: on an H100 at 65,536 worlds that tendon stage was 35 % of a
   step (``benchmarks/results/gpu_2026-12-24c.md``). ``plan(compact_jacobian=False)`` keeps it.
   On an H100 at 65,536 worlds the step ran 13 % faster than with the whole ``ten_J`` in the
   same process (20.0-20.3 against 17.7-17.9 M world-steps/s on two hosts), and on the 2-core
   CPU 4.0-5.1x faster than that and 2.0-3.1x faster than change 6's route at 1-64 worlds, a
   4-world gradient 1.4x (``benchmarks/results/gpu_2026-12-24d.md``). It is the default on
   every backend.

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
from mujoco.mjx._src import (
    collision_driver,
    constraint,
    forward,
    math,
    passive,
    smooth,
)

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
    ten_seg: np.ndarray  # (ntendon, kmax) a tendon's segments; padding points at segment 0 ...
    ten_pad: np.ndarray  # (ntendon, kmax) ... with weight 0 here (1 for a real segment)
    wrap_site: np.ndarray  # (nwrap,) the site of each wrap object
    xfrc: bool  # xfrc_applied may be nonzero: mjx's fwd_acceleration accumulates it
    no_passive: bool  # no joint or tendon springs / dampers, gravcomp or fluid: qfrc_passive = 0
    actuation: np.ndarray | None  # (ntendon,) the actuator driving each tendon (-1: none)
    # where every actuator is a plain tendon motor (lean_actuation); None: mjx's fwd_actuation
    dense_solve: bool  # nv <= DENSE_NV, dense mass matrix: the Cholesky written out
    euler_damping: bool  # some dof damping: mjx's euler re-factors M + h D
    point_forces: bool  # no tendon Jacobian: velocities and forces through the path's sites
    # the segment ends ("ends"), sorted by the body they lie on (point_forces):
    end_site: np.ndarray  # (nend,) the site at this end ...
    end_other: np.ndarray  # (nend,) ... and at the segment's other end
    end_root: np.ndarray  # (nend,) the root body of the end's body
    end_sign: np.ndarray  # (nend,) +1 for a segment's end 1, -1 for its end 0
    end_moving: np.ndarray  # (nend,) 1 where the segment's two ends lie on different bodies
    end_tendon: np.ndarray  # (nend,) the tendon of the end's segment
    body_ends: tuple  # per body, (start, stop): its ends are the slice start:stop
    ten_end: np.ndarray  # (ntendon, 2 kmax) a tendon's ends; padding points at end 0 ...
    ten_end_pad: np.ndarray  # (ntendon, 2 kmax) ... with weight 0 here
    dof_body: np.ndarray  # (nv, nbody) 1 where the dof moves the body (ancestor mask)
    # the dofs that change some tendon's length: those that move some but not all of the
    # bodies its path's sites lie on (a dof that moves a whole path moves it rigidly); the
    # tendon Jacobian's other columns are zero (tendon_jacobian)
    tendon_dofs: np.ndarray = np.zeros(0, int)
    # the compact Jacobian (compact_jacobian_t: change 8): ten_J^T's tendon_dofs rows only,
    # over the segments whose ends lie on different bodies (the others add nothing)
    compact: bool = False  # formed instead of ten_J (not with point_forces)
    mov_seg: np.ndarray = np.zeros(0, int)  # (nmov,) the moving segments
    ten_mov: np.ndarray = np.zeros((0, 0), int)  # (ntendon, kmov) a tendon's moving segments
    # (indices into mov_seg); padding points at 0 ...
    ten_mov_pad: np.ndarray = np.zeros((0, 0))  # ... with weight 0 here


DENSE_NV = 16  # the largest nv whose Cholesky is written out (dense_solve)


def _plain_tendon_motors(mj: mujoco.MjModel) -> np.ndarray | None:
    """Each tendon's actuator where every actuator is a stateless fixed-gain tendon motor with
    no bias, no clamping and at most one actuator per tendon; None otherwise."""
    if mj.nu == 0 or mj.na or mj.ntendon == 0:
        return None
    ok = (
        np.all(mj.actuator_trntype == int(mujoco.mjtTrn.mjTRN_TENDON))
        and np.all(mj.actuator_dyntype == int(mujoco.mjtDyn.mjDYN_NONE))
        and np.all(mj.actuator_gaintype == int(mujoco.mjtGain.mjGAIN_FIXED))
        and np.all(mj.actuator_biastype == int(mujoco.mjtBias.mjBIAS_NONE))
        and not np.any(mj.actuator_ctrllimited)
        and not np.any(mj.actuator_forcelimited)
        and not np.any(mj.tendon_actfrclimited)
        and not np.any(mj.jnt_actfrclimited)
    )
    tid = mj.actuator_trnid[:, 0]
    if not ok or len(np.unique(tid)) != mj.nu:
        return None
    of = np.full(mj.ntendon, -1, int)
    of[tid] = np.arange(mj.nu)
    return of


def plan(
    mj: mujoco.MjModel,
    *,
    lean_tendons: bool = True,
    skip_armature: bool = True,
    xfrc: bool = False,
    lean_passive: bool = True,
    lean_actuation: bool = True,
    lean_solve: bool = True,
    lean_jacobian: bool = False,
    compact_jacobian: bool = True,
) -> Plan:
    """The :class:`Plan` of a host model. ``lean_tendons=False`` / ``skip_armature=False`` /
    ``lean_passive=False`` / ``lean_actuation=False`` / ``lean_solve=False`` /
    ``compact_jacobian=False`` keep ``mjx``'s own tendon stage / armature terms / passive
    forces / actuation / Cholesky and Euler step / the whole tendon Jacobian ``ten_J`` (the
    before rows of the benchmarks); ``lean_jacobian=True`` takes change 6's point-force route
    (no Jacobian) where the model allows it, else change 8's compact Jacobian is formed (the
    default: faster than either on the 2-core CPU and on an H100, module docstring);
    ``xfrc=True`` keeps ``mjx``'s accumulation of ``xfrc_applied`` (the rider never sets it:
    its ``mjx.Data`` is rebuilt each step)."""
    armature = bool(np.any(mj.tendon_armature != 0)) or not skip_armature
    sites = mj.ntendon > 0 and bool(np.all(mj.wrap_type == _SITE)) and lean_tendons
    anc = np.zeros((mj.nbody, mj.nv))  # anc[b, j]: dof j moves body b
    for b in range(mj.nbody):
        a = b
        while a > 0:
            anc[b, mj.dof_bodyid == a] = 1.0
            a = mj.body_parentid[a]
    per = []
    if sites:
        for t in range(mj.ntendon):
            per.append(mj.wrap_objid[mj.tendon_adr[t] : mj.tendon_adr[t] + mj.tendon_num[t]])
    # segments ordered by their tendon's segment count, tendon-major within a count (the
    # order the H100 rows of benchmarks/results/gpu_2026-12-22d.md were measured with)
    segs, first = [], {}
    for n in sorted({len(ids) - 1 for ids in per}):
        for t in (t for t, ids in enumerate(per) if len(ids) - 1 == n):
            first[t] = len(segs)
            segs += [(per[t][k], per[t][k + 1]) for k in range(n)]
    seg_site = np.array(segs, int).reshape(-1, 2)
    body = mj.site_bodyid[seg_site]
    kmax = max((len(ids) - 1 for ids in per), default=0)
    ten_seg = np.zeros((len(per), kmax), int)
    ten_pad = np.zeros((len(per), kmax))
    for t, ids in enumerate(per):
        ten_seg[t, : len(ids) - 1] = first[t] + np.arange(len(ids) - 1)
        ten_pad[t, : len(ids) - 1] = 1.0
    passive = (
        not np.any(mj.jnt_stiffness)
        and not np.any(mj.dof_damping)
        and not np.any(mj.tendon_stiffness)
        and not np.any(mj.tendon_damping)
        and not np.any(mj.body_gravcomp)
        and mj.opt.viscosity == 0
        and mj.opt.density == 0
    )
    actuation = _plain_tendon_motors(mj) if lean_actuation else None
    # ten_J has no reader but the step's own: tendon velocities, actuator forces and the
    # implicit muscle term (no armature, tendon springs, dampers or limits, plain motors)
    own = (
        sites
        and actuation is not None
        and not armature
        and not np.any(mj.tendon_stiffness)
        and not np.any(mj.tendon_damping)
        and not np.any(mj.tendon_limited)
    )
    points = own and lean_jacobian
    compact = own and not points and compact_jacobian
    # every segment end, sorted by its body (stable: segment order within a body)
    ends = [(b, k, e) for k in range(len(segs)) for e in (0, 1) for b in [body[k, e]]]
    ends.sort(key=lambda x: x[0])
    seg_of = np.array([k for _, k, _ in ends], int).reshape(-1)
    end_of = np.array([e for _, _, e in ends], int).reshape(-1)
    seg_tendon = np.zeros(len(segs), int)
    for t, ids in enumerate(per):
        seg_tendon[first[t] : first[t] + len(ids) - 1] = t
    end_body = body[seg_of, end_of] if len(ends) else np.zeros(0, int)
    seg_moving = (body[:, 0] != body[:, 1]).astype(float)
    bounds = np.searchsorted(end_body, np.arange(mj.nbody + 1))
    ten_end = np.zeros((len(per), 2 * kmax), int)
    ten_end_pad = np.zeros((len(per), 2 * kmax))
    for t in range(len(per)):
        mine = np.flatnonzero(seg_tendon[seg_of] == t)
        ten_end[t, : len(mine)] = mine
        ten_end_pad[t, : len(mine)] = 1.0
    dense = 0 < mj.nv <= DENSE_NV and mj.opt.jacobian != int(mujoco.mjtJacobian.mjJAC_SPARSE)
    eulerdamp = not mj.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP)
    return Plan(
        sites,
        armature,
        seg_site,
        anc[body],
        mj.body_rootid[body],
        seg_moving,
        ten_seg,
        ten_pad,
        np.asarray(mj.wrap_objid if sites else [], int),
        xfrc,
        passive and lean_passive,
        actuation,
        dense and lean_solve,
        bool(eulerdamp and np.any(mj.dof_damping)) or not lean_solve,
        bool(points),
        seg_site[seg_of, end_of] if len(ends) else np.zeros(0, int),
        seg_site[seg_of, 1 - end_of] if len(ends) else np.zeros(0, int),
        mj.body_rootid[end_body],
        2.0 * end_of - 1.0,
        seg_moving[seg_of],
        seg_tendon[seg_of],
        tuple((int(bounds[b]), int(bounds[b + 1])) for b in range(mj.nbody)),
        ten_end,
        ten_end_pad,
        anc.T.copy(),
        _tendon_dofs(mj, anc),
        bool(compact),
        *_moving_segments(seg_moving, ten_seg, ten_pad),
    )


def _moving_segments(seg_moving, ten_seg, ten_pad):
    """(:attr:`Plan.mov_seg`, :attr:`Plan.ten_mov`, :attr:`Plan.ten_mov_pad`)."""
    mov = np.flatnonzero(seg_moving)
    where = np.full(len(seg_moving), -1)
    where[mov] = np.arange(len(mov))
    per = [
        [int(where[k]) for k, w in zip(ks, ws) if w and where[k] >= 0]
        for ks, ws in zip(ten_seg, ten_pad)
    ]
    kmov = max((len(x) for x in per), default=0)
    ten_mov = np.zeros((len(per), kmov), int)
    pad = np.zeros((len(per), kmov))
    for t, x in enumerate(per):
        ten_mov[t, : len(x)], pad[t, : len(x)] = x, 1.0
    return mov, ten_mov, pad


def _tendon_dofs(mj: mujoco.MjModel, anc: np.ndarray) -> np.ndarray:
    """:attr:`Plan.tendon_dofs` (all dofs where a tendon wraps anything but sites)."""
    if mj.ntendon == 0:
        return np.zeros(0, int)
    if not np.all(mj.wrap_type == _SITE):
        return np.arange(mj.nv)
    moved = np.zeros(mj.nv, bool)
    for t in range(mj.ntendon):
        sites = mj.wrap_objid[mj.tendon_adr[t] : mj.tendon_adr[t] + mj.tendon_num[t]]
        a = anc[mj.site_bodyid[sites]]  # (nsite, nv)
        moved |= np.any(a != a[:1], axis=0)
    return np.flatnonzero(moved)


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


def _const(x) -> bool:
    return isinstance(x, float)


def _mul(a, b):
    """``a * b`` for scalars that are Python floats (model constants) or traced arrays; a
    constant 0 or +-1 factor is folded away, so no operation is traced for it."""
    if _const(a) and _const(b):
        return a * b
    if _const(b):
        a, b = b, a
    if _const(a):
        if a == 0.0:
            return 0.0
        if a == 1.0:
            return b
        if a == -1.0:
            return -b
    return a * b


def _add(*xs):
    """The sum of scalars (floats or traced), the constant terms folded into one."""
    c = sum(x for x in xs if _const(x))
    out = None
    for x in xs:
        if not _const(x):
            out = x if out is None else out + x
    if out is None:
        return float(c)
    return out if c == 0.0 else out + c


def _scalars(field, i: int | None = None) -> tuple:
    """A model vector (``field``, or its row ``i``) as a tuple of scalars: Python floats where
    the field is a concrete constant (``mjx.Model`` fields are, unless a caller traces the
    model; index it here, not before: indexing inside a trace gives a tracer), else traced
    entries."""
    if isinstance(field, jax.core.Tracer):
        x = field if i is None else field[i]
        return tuple(x[k] for k in range(x.shape[0]))
    x = np.asarray(field) if i is None else np.asarray(field)[i]
    return tuple(float(v) for v in x)


def _matvec(r, v):
    return tuple(_add(*(_mul(r[i][k], v[k]) for k in range(3))) for i in range(3))


def _matmul(a, b):
    return tuple(
        tuple(_add(*(_mul(a[i][k], b[k][j]) for k in range(3))) for j in range(3)) for i in range(3)
    )


def _quat_mul(u, v):
    return (
        _add(_mul(u[0], v[0]), -_mul(u[1], v[1]), -_mul(u[2], v[2]), -_mul(u[3], v[3])),
        _add(_mul(u[0], v[1]), _mul(u[1], v[0]), _mul(u[2], v[3]), -_mul(u[3], v[2])),
        _add(_mul(u[0], v[2]), -_mul(u[1], v[3]), _mul(u[2], v[0]), _mul(u[3], v[1])),
        _add(_mul(u[0], v[3]), _mul(u[1], v[2]), -_mul(u[2], v[1]), _mul(u[3], v[0])),
    )


def _quat_mat(q):
    """The rotation matrix of a unit quaternion (scalars; constants folded)."""
    w, x, y, z = q
    ww, xx, yy, zz = _mul(w, w), _mul(x, x), _mul(y, y), _mul(z, z)
    xy, xz, yz = _mul(x, y), _mul(x, z), _mul(y, z)
    wx, wy, wz = _mul(w, x), _mul(w, y), _mul(w, z)
    return (
        (_add(ww, xx, -yy, -zz), _mul(2.0, _add(xy, -wz)), _mul(2.0, _add(xz, wy))),
        (_mul(2.0, _add(xy, wz)), _add(ww, -xx, yy, -zz), _mul(2.0, _add(yz, -wx))),
        (_mul(2.0, _add(xz, -wy)), _mul(2.0, _add(yz, wx)), _add(ww, -xx, -yy, zz)),
    )


def _hinge(axis, angle):
    """``(quaternion, matrix)`` of the rotation by ``angle`` about the unit ``axis`` (the
    joint's, in its body's frame): ``c I + s [a]x + (1 - c) a a^T``. For an axis along a
    coordinate axis (the rider's) the matrix is the plane rotation, written exactly."""
    ch, sh = jnp.cos(0.5 * angle), jnp.sin(0.5 * angle)
    quat = (ch, _mul(sh, axis[0]), _mul(sh, axis[1]), _mul(sh, axis[2]))
    c, s = jnp.cos(angle), jnp.sin(angle)
    a = axis
    if all(_const(v) for v in a) and sorted(abs(v) for v in a) == [0.0, 0.0, 1.0]:
        k = [abs(v) for v in a].index(1.0)
        sign = a[k]
        i, j = (k + 1) % 3, (k + 2) % 3  # the plane of the rotation, right-handed about e_k
        r = [[0.0] * 3 for _ in range(3)]
        r[k][k] = 1.0
        r[i][i], r[j][j] = c, c
        r[j][i], r[i][j] = _mul(sign, s), _mul(-sign, s)
        return quat, tuple(tuple(row) for row in r)
    omc = 1.0 - c
    cross = ((0.0, -a[2], a[1]), (a[2], 0.0, -a[0]), (-a[1], a[0], 0.0))
    mat = tuple(
        tuple(
            _add(c if i == j else 0.0, _mul(s, cross[i][j]), _mul(omc, _mul(a[i], a[j])))
            for j in range(3)
        )
        for i in range(3)
    )
    return quat, mat


def _frames(m: mjx.Model, qpos: jax.Array):
    """Per body, in tree order: position, orientation (quaternion and matrix) and the anchors
    and axes of its joints. Scalar algebra on the model's constants: a coordinate axis, a
    zero joint offset or an identity body orientation costs no operation (``_mul``)."""
    parent = _static(m.body_parentid)
    jadr, jnum = _static(m.body_jntadr), _static(m.body_jntnum)
    jtype, qadr = _static(m.jnt_type), _static(m.jnt_qposadr)
    qpos0 = _scalars(m.qpos0)
    q0 = _scalars(m.body_quat, 0)
    pos, quat, mat = [_scalars(m.body_pos, 0)], [q0], [_quat_mat(q0)]
    anchors, axes = [None] * len(jtype), [None] * len(jtype)
    for b in range(1, len(parent)):
        p, q, rp = pos[parent[b]], quat[parent[b]], mat[parent[b]]
        x = tuple(_add(pi, vi) for pi, vi in zip(p, _matvec(rp, _scalars(m.body_pos, b))))
        bq = _scalars(m.body_quat, b)
        r, rm = _quat_mul(q, bq), _matmul(rp, _quat_mat(bq))
        for j in range(jadr[b], jadr[b] + jnum[b]):
            jpos, jaxis = _scalars(m.jnt_pos, j), _scalars(m.jnt_axis, j)
            anchor = tuple(_add(a, xi) for a, xi in zip(_matvec(rm, jpos), x))
            axis = _matvec(rm, jaxis)
            angle = _add(qpos[qadr[j]], -qpos0[qadr[j]])
            if jtype[j] == _HINGE:
                hq, hm = _hinge(jaxis, angle)
                r, rm = _quat_mul(r, hq), _matmul(rm, hm)
                x = tuple(_add(a, -v) for a, v in zip(anchor, _matvec(rm, jpos)))
            else:  # slide
                x = tuple(_add(xi, _mul(ai, angle)) for xi, ai in zip(x, axis))
            anchors[j], axes[j] = anchor, axis
        # one materialised frame per body (jax.lax.optimization_barrier)
        x, r, rm = _barrier(x, r, rm)
        pos.append(x)
        quat.append(r)
        mat.append(rm)
    dt = qpos.dtype
    return (
        _stack(pos, dt),
        _stack(quat, dt),
        _stack(mat, dt),
        [None if a is None else jnp.stack([jnp.asarray(v, dt) for v in a]) for a in anchors],
        [None if a is None else jnp.stack([jnp.asarray(v, dt) for v in a]) for a in axes],
    )


def _barrier(x, r, rm):
    """``(x, r, rm)`` through ``jax.lax.optimization_barrier`` (traced entries only)."""
    flat = [*x, *r, *(v for row in rm for v in row)]
    idx = [k for k, v in enumerate(flat) if not _const(v)]
    out = jax.lax.optimization_barrier(tuple(flat[k] for k in idx))
    for k, v in zip(idx, out):
        flat[k] = v
    mat = tuple(tuple(flat[7 + 3 * i : 10 + 3 * i]) for i in range(3))
    return tuple(flat[:3]), tuple(flat[3:7]), mat


def _stack(items, dtype):
    """Nested tuples of scalars (per body) -> one array, leading axis the bodies."""

    def arr(v):
        if isinstance(v, tuple):
            return jnp.stack([arr(w) for w in v])
        return jnp.asarray(v, dtype)

    return jnp.stack([arr(v) for v in items])


def _local(quat):
    """The rotation matrices (n, 3, 3) of local orientations ``quat`` (n, 4); None where every
    one is a concrete identity (the rider's sites)."""
    if not isinstance(quat, jax.core.Tracer):
        q = np.asarray(quat)
        if np.all(q == np.array([1.0, 0.0, 0.0, 0.0])):
            return None
    return jax.vmap(math.quat_to_mat)(quat)


def _to_global(xpos, xmat, pos, local):
    """World positions and matrices of frames at ``pos`` (n, 3) with orientations ``local``
    (:func:`_local`'s: (n, 3, 3), or None for identities) in the frames ``xpos`` / ``xmat``
    (n, 3) / (n, 3, 3): ``support.local_to_global`` with the body's matrix instead of its
    quaternion, as element-wise sums over 3 (no 3-vector dots)."""
    p = xpos + sum(xmat[:, :, k] * pos[:, None, k] for k in range(3))
    if local is None:
        return p, xmat
    return p, sum(xmat[:, :, k, None] * local[:, None, k, :] for k in range(3))


class Invariants(NamedTuple):
    """What the kinematics reads of the model alone, worked out once (:func:`invariants`).
    Under a parameter helmet (``helmet.apply``) the head's mass and inertial frame are traced
    values, so without this each step (what XLA compiles and JAX differentiates) would
    re-derive them."""

    imat: jax.Array | None  # (nbody, 3, 3) the bodies' inertial frames in the bodies (_local)
    smass: jax.Array  # (nbody,) subtree masses, as com_pos sums them


def _subtree_mass(m: mjx.Model):
    mass = m.body_mass
    return jnp.stack([sum(mass[b] for b in bodies) for bodies in _subtrees(m)])


def invariants(m: mjx.Model) -> Invariants:
    """``m``'s :class:`Invariants` (pass them to :func:`fwd_position` in a loop)."""
    return Invariants(_local(m.body_iquat), _subtree_mass(m))


def com_pos(m: mjx.Model, d: mjx.Data, inv: Invariants | None = None) -> mjx.Data:
    """``smooth.com_pos`` for a tree of hinge and slide joints: subtree centres of mass as
    static sums over each body's subtree, ``cinert`` and ``cdof`` for all bodies and joints at
    once (element-wise; no tree scan, no gathers). ``inv``: ``m``'s :func:`invariants`."""
    subtrees = _subtrees(m)
    mass = m.body_mass
    mp = d.xipos * mass[:, None]
    pos = jnp.stack([sum(mp[b] for b in bodies) for bodies in subtrees])
    smass = _subtree_mass(m) if inv is None else inv.smass
    com = pos / jnp.maximum(smass, mujoco.mjMINVAL)[:, None]
    com = jnp.where((smass < mujoco.mjMINVAL)[:, None], d.xipos, com)
    root_com = com[_static(m.body_rootid)]
    off = d.xipos - root_com
    r, diag = d.ximat, m.body_inertia
    # R diag(I) R^T + mass (|o|^2 1 - o o^T), its upper triangle in MuJoCo's order
    pairs = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
    oo = jnp.sum(off * off, axis=-1)
    inert = [
        sum(r[:, i, k] * diag[:, k] * r[:, j, k] for k in range(3))
        + mass * ((oo if i == j else 0.0) - off[:, i] * off[:, j])
        for i, j in pairs
    ]
    cinert = jnp.concatenate(
        [jnp.stack(inert, axis=-1), off * mass[:, None], mass[:, None]], axis=-1
    )
    jtype = _static(m.jnt_type)
    axis = d.xaxis
    o = root_com[_static(m.jnt_bodyid)] - d.xanchor
    hinge = jnp.asarray(jtype == _HINGE)[:, None]
    cdof = jnp.concatenate(
        [jnp.where(hinge, axis, 0.0), jnp.where(hinge, jnp.cross(axis, o), axis)], axis=-1
    )
    return d.tree_replace({"subtree_com": com, "_impl.cinert": cinert, "cdof": cdof})


def com_vel(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """``smooth.com_vel`` for a tree of hinge and slide joints (one dof each): the velocity
    before each dof is its parent dof's plus that dof's ``cdof qvel`` (a static chain), and
    ``cdof_dot`` is ``math.motion_cross`` mapped over all dofs at once."""
    dpar = _static(m.dof_parentid)
    nv = len(dpar)
    w = d.cdof * d.qvel[:, None]
    zero = jnp.zeros((6,), w.dtype)
    before = []
    for j in range(nv):
        p = dpar[j]
        before.append(zero if p < 0 else before[p] + w[p])
    after = [before[j] + w[j] for j in range(nv)]
    # a body's velocity: after its last dof, else its parent's (no dofs: welded, or the world)
    dbody = _static(m.dof_bodyid)
    parent = _static(m.body_parentid)
    cvel = [zero]
    for b in range(1, len(parent)):
        own = np.flatnonzero(dbody == b)
        cvel.append(after[own[-1]] if len(own) else cvel[parent[b]])
    v = jnp.stack(before) if nv else jnp.zeros((0, 6), w.dtype)
    cdof_dot = jax.vmap(math.motion_cross)(v, d.cdof)
    return d.tree_replace({"cvel": jnp.stack(cvel), "cdof_dot": cdof_dot})


def _subtrees(m: mjx.Model) -> list[np.ndarray]:
    """Per body, the bodies of its subtree (itself included), from the static tree."""
    parent = _static(m.body_parentid)
    sub = np.eye(len(parent), dtype=bool)  # sub[a, b]: b lies in a's subtree
    for b in range(len(parent) - 1, 0, -1):
        sub[parent[b]] |= sub[b]
    return [np.flatnonzero(row) for row in sub]


def rne(m: mjx.Model, d: mjx.Data) -> mjx.Data:
    """``smooth.rne`` without the acceleration term (``flg_acc=False``, what ``fwd_velocity``
    asks) for a tree of hinge and slide joints: each body's acceleration is gravity's plus the
    ``cdof_dot qvel`` of the dofs above it (a static chain down the tree), the body forces are
    static sums over subtrees, and ``qfrc_bias`` is one element-wise product over the dofs."""
    parent = _static(m.body_parentid)
    dbody = _static(m.dof_bodyid)
    w = d.cdof_dot * d.qvel[:, None]
    dtype = w.dtype
    if int(m.opt.disableflags) & int(mujoco.mjtDisableBit.mjDSBL_GRAVITY):
        g = jnp.zeros((6,), dtype)
    else:
        g = jnp.concatenate([jnp.zeros((3,), dtype), -jnp.asarray(m.opt.gravity, dtype)])
    cacc = [g]
    for b in range(1, len(parent)):
        cacc.append(sum((w[j] for j in np.flatnonzero(dbody == b)), cacc[parent[b]]))
    cacc = jnp.stack(cacc)

    def force(cinert, a, v):
        return math.inert_mul(cinert, a) + math.motion_cross_force(v, math.inert_mul(cinert, v))

    loc = jax.vmap(force)(d._impl.cinert, cacc, d.cvel)
    cfrc = jnp.stack([sum(loc[b] for b in bodies) for bodies in _subtrees(m)])
    return d.replace(qfrc_bias=jnp.sum(d.cdof * cfrc[dbody], axis=-1))


def kinematics(m: mjx.Model, d: mjx.Data, inv: Invariants | None = None) -> mjx.Data:
    """``mjx.kinematics`` for a tree of hinge and slide joints (module docstring); ``inv``:
    ``m``'s :func:`invariants`, when worked out once for many steps."""
    check_joints(m)
    with jax.named_scope("kinematics"):
        xpos, xquat, xmat, anchors, axes = _frames(m, d.qpos)
        empty = jnp.zeros((0, 3), xpos.dtype)
        xanchor = jnp.stack(anchors) if anchors else empty
        xaxis = jnp.stack(axes) if axes else empty
        imat = _local(m.body_iquat) if inv is None else inv.imat
        xipos, ximat = _to_global(xpos, xmat, m.body_ipos, imat)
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
            gx, gm = _to_global(xpos[gb], xmat[gb], m.geom_pos, _local(m.geom_quat))
            d = d.replace(geom_xpos=gx, geom_xmat=gm)
        if m.nsite:
            sb = _static(m.site_bodyid)
            sx, sm = _to_global(xpos[sb], xmat[sb], m.site_pos, _local(m.site_quat))
            d = d.replace(site_xpos=sx, site_xmat=sm)
        return d


def _dot3(a, b):  # (..., 3) x (n, 3) -> (..., n), as three fused products
    return sum(a[..., k, None] * b[:, k] for k in range(3))


def _length_and_unit(dif, zero_dir):
    """(length (n,), unit vector (n, 3)) of the vectors ``dif`` (n, 3), with a gradient safe at
    zero; where the length is below ``mjMINVAL`` the unit vector is ``zero_dir`` (MuJoCo's
    rule: the x axis for a zero-length segment, from its end 0 to its end 1)."""
    sq = jnp.sum(dif * dif, axis=-1)
    pos = sq > 0
    length = jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)  # safe gradient at 0
    tiny = length < mujoco.mjMINVAL
    unit = jnp.where(tiny[:, None], zero_dir, dif / jnp.where(tiny, 1.0, length)[:, None])
    return length, unit


def _geometry(d: mjx.Data, pl: Plan):
    """Per segment: its end points (nseg, 2, 3), length (nseg,) and unit vector (nseg, 3),
    from end 0 to end 1 (MuJoCo's rule for a zero-length segment)."""
    p = d.site_xpos[pl.seg_site]  # (nseg, 2, 3)
    dif = p[:, 1] - p[:, 0]
    length, vec = _length_and_unit(dif, jnp.array([1.0, 0.0, 0.0], dif.dtype))
    return p, length, vec


def _to_tendons(x, pl: Plan):  # per segment (nseg, ...) -> per tendon, a static gather-sum
    pad = pl.ten_pad.reshape(pl.ten_pad.shape + (1,) * (x.ndim - 1))
    return jnp.sum(x[pl.ten_seg] * pad, axis=1)


def _segments(d: mjx.Data, pl: Plan):
    """(tendon lengths, tendon Jacobian) from per-segment arrays with the spatial axis minor,
    the segments' moments (nseg, nv), and a gather-sum into tendons."""
    p, length, vec = _geometry(d, pl)
    ang, lin = d.cdof[:, :3], d.cdof[:, 3:]  # (nv, 3) each
    # a point's Jacobian column j: lin_j + ang_j x (point - origin); dotted with vec:
    # lin_j . vec + ang_j . ((point - origin) x vec)
    w = jnp.cross(p - d.subtree_com[pl.seg_root], vec[:, None])  # (nseg, 2, 3)
    lv = _dot3(vec, lin)[:, None]  # (nseg, 1, nv)
    ends = (lv + _dot3(w, ang)) * pl.seg_mask  # (nseg, 2, nv)
    moment = (ends[:, 1] - ends[:, 0]) * pl.seg_moving[:, None]
    return _to_tendons(length, pl), _to_tendons(moment, pl)


def moving_moments(d: mjx.Data, pl: Plan, seg: np.ndarray) -> jax.Array:
    """(len(pl.tendon_dofs), len(seg)) the moments of the segments ``seg`` (each with its ends
    on different bodies) about the dofs ``pl.tendon_dofs``: per dof ``j`` and segment ``s``,
    ``lin_j . v_s (m1 - m0) + ang_j . (m1 w1 - m0 w0)`` with ``v_s`` its unit vector from end 0
    to end 1, ``w_e = (p_e - c_e) x v_s`` at its ends and ``m_e`` the static mask of the dofs
    that move end ``e``'s body; element-wise, the dofs major and the segments minor."""
    ix = pl.tendon_dofs
    p = d.site_xpos[pl.seg_site[seg]]  # (n, 2, 3)
    _, vec = _length_and_unit(p[:, 1] - p[:, 0], jnp.array([1.0, 0.0, 0.0], p.dtype))
    w = jnp.cross(p - d.subtree_com[pl.seg_root[seg]], vec[:, None])  # (n, 2, 3)
    ang, lin = d.cdof[ix, :3], d.cdof[ix, 3:]  # (k, 3) each
    m0, m1 = (jnp.asarray(pl.seg_mask[seg][:, e][:, ix].T, p.dtype) for e in (0, 1))  # (k, n)
    lv = _dot3(lin, vec)  # (k, n)
    return m1 * (lv + _dot3(ang, w[:, 1])) - m0 * (lv + _dot3(ang, w[:, 0]))


def compact_jacobian_t(d: mjx.Data, pl: Plan) -> jax.Array:
    """(len(pl.tendon_dofs), ntendon) the rows ``pl.tendon_dofs`` of ``ten_J^T`` (its other
    rows are zero), from the moving segments only (change 8, :func:`moving_moments`). The sum
    into tendons is by reshapes: the segments are taken in the order of their tendons grouped
    by how many moving segments they have (tendon-major within a group), each group's moments
    are summed over a reshaped minor axis, and the groups, concatenated, are put back in tendon
    order by a static permutation. (A static gather of the moments by ``pl.ten_mov`` ran 5 %
    slower on an H100: ``benchmarks/results/gpu_2026-12-24d.md``.) The rider: 6 x 114
    moments instead of ``_segments``' 12 x 152 x 2, and a (6, 76) result instead of (76, 12)."""
    count = pl.ten_mov_pad.sum(1).astype(int)
    groups = [(k, np.flatnonzero(count == k)) for k in np.unique(count)]
    seg = pl.mov_seg[np.concatenate([pl.ten_mov[t, :k].ravel() for k, t in groups])]
    moment = moving_moments(d, pl, seg)  # (k, nmov), grouped
    parts, a = [], 0
    for k, t in groups:
        if k == 0:  # tendons whose path lies on one body
            parts.append(jnp.zeros((moment.shape[0], t.size), moment.dtype))
            continue
        parts.append(moment[:, a : a + k * t.size].reshape(-1, t.size, k).sum(-1))
        a += k * t.size
    order = np.concatenate([t for _, t in groups])
    return jnp.concatenate(parts, axis=1)[:, np.argsort(order)]


def tendon_route(d: mjx.Data, pl: Plan) -> jax.Array | None:
    """What a step computes once after the position stage for its tendon velocities, actuator
    forces and implicit muscle term: the segment ends' wrench rows where ``pl.point_forces``
    (:func:`end_wrenches`), the compact Jacobian where ``pl.compact``
    (:func:`compact_jacobian_t`), else None (``d._impl.ten_J`` is read)."""
    if pl.point_forces:
        return end_wrenches(d, pl)
    if pl.compact:
        return compact_jacobian_t(d, pl)
    return None


def _to_dofs(x: jax.Array, ix: np.ndarray, nv: int) -> jax.Array:
    """(nv, ...) with ``x`` (len(ix), ...) in the rows ``ix`` and zeros elsewhere (a pad where
    ``ix`` is a block)."""
    if ix.size and np.array_equal(ix, np.arange(ix[0], ix[0] + ix.size)):
        widths = ((int(ix[0]), nv - int(ix[-1]) - 1),) + ((0, 0),) * (x.ndim - 1)
        return jnp.pad(x, widths)
    return jnp.zeros((nv,) + x.shape[1:], x.dtype).at[ix].set(x)


def end_wrenches(d: mjx.Data, pl: Plan) -> jax.Array:
    """(nend, 6) per segment end, in the plan's body order: ``[r x u, u]``, with ``u`` the unit
    vector from the segment's other end to this one and ``r`` the end's offset from its com
    frame's origin (``subtree_com`` of its root); zero where the segment's ends share a body.

    ``ten_J^T f`` puts the point force ``f u`` on every end of the tendon's path (``+f vec``
    on a segment's end 1, ``-f vec`` on its end 0), whose wrench about the origin is
    ``f [r x u, u]``; and ``[r x u, u] . cvel`` is the end's share of the tendon's rate.
    Materialised once (an optimisation barrier): :func:`path_velocity` and
    :func:`path_forces` both read it."""
    p = d.site_xpos[pl.end_site]
    dif = p - d.site_xpos[pl.end_other]
    x_axis = jnp.array([1.0, 0.0, 0.0], dif.dtype)  # +x at a segment's end 1, -x at end 0
    _, u = _length_and_unit(dif, jnp.asarray(pl.end_sign, dif.dtype)[:, None] * x_axis)
    r = p - d.subtree_com[pl.end_root]
    g = jnp.concatenate([jnp.cross(r, u), u], axis=-1) * pl.end_moving[:, None]
    return jax.lax.optimization_barrier(g)


def path_velocity(d: mjx.Data, pl: Plan, g: jax.Array) -> jax.Array:
    """(ntendon,) tendon velocities without the tendon Jacobian: each end's wrench row
    :func:`end_wrenches` dotted with its body's spatial velocity ``cvel`` (``smooth.com_vel``
    already run; one static slice of ends per body), summed over the tendon's ends. Equal to
    ``ten_J qvel``."""
    rates = [
        jnp.sum(g[a:b] * d.cvel[body], axis=-1) for body, (a, b) in enumerate(pl.body_ends) if b > a
    ]
    rate = jnp.concatenate(rates) if rates else jnp.zeros((0,), g.dtype)
    return jnp.sum(rate[pl.ten_end] * pl.ten_end_pad, axis=1)


def tendon_jacobian(
    d: mjx.Data, pl: Plan, g: jax.Array | None = None, dofs: np.ndarray | None = None
) -> jax.Array:
    """(ntendon, len(dofs)) the columns ``dofs`` (default: every dof) of ``ten_J``: the
    transpose of :func:`tendon_jacobian_t`. Columns outside ``pl.tendon_dofs`` are zero."""
    return tendon_jacobian_t(d, pl, g, dofs).T


def tendon_jacobian_t(
    d: mjx.Data, pl: Plan, g: jax.Array | None = None, dofs: np.ndarray | None = None
) -> jax.Array:
    """(len(dofs), ntendon) the rows ``dofs`` of ``ten_J^T``. Where ``pl.point_forces`` (no
    ``ten_J`` formed) they are built as :func:`path_velocity` reads them: each end's wrench row
    ``g`` (:func:`end_wrenches`, computed here when not given) dotted with the ``cdof`` of
    every dof that moves the end's body, then summed over each tendon's ends by a product with
    the constant end-to-tendon incidence matrix. Element-wise products reduced over a minor
    axis and one product with a constant, no batched small dot: under vmap those are a library
    call per world on a CPU (as for :func:`chol_solve`); measured 2.3x the step's cost on the
    2-core CPU with J and J^T C J as batched dots (experiments/README.md)."""
    nv = d.cdof.shape[0]
    dofs = np.arange(nv) if dofs is None else np.asarray(dofs, int)
    if pl.compact:
        jt = compact_jacobian_t(d, pl) if g is None else g
        if np.array_equal(dofs, pl.tendon_dofs):
            return jt
        return _to_dofs(jt, pl.tendon_dofs, nv)[dofs]
    if not pl.point_forces:
        return d._impl.ten_J[:, dofs].T
    g = end_wrenches(d, pl) if g is None else g  # (nend, 6), ends sorted by body
    end_body = (
        np.concatenate([np.full(b - a, body, int) for body, (a, b) in enumerate(pl.body_ends)])
        if pl.body_ends
        else np.zeros(0, int)
    )
    mask = jnp.asarray(pl.dof_body[dofs][:, end_body], g.dtype)  # (k, nend)
    rate = mask * jnp.sum(d.cdof[dofs][:, None, :] * g[None, :, :], axis=-1)  # (k, nend)
    incidence = np.zeros((pl.ten_end.shape[0], g.shape[0]))  # (ntendon, nend), static
    np.add.at(incidence, (np.arange(pl.ten_end.shape[0])[:, None], pl.ten_end), pl.ten_end_pad)
    return rate @ jnp.asarray(incidence.T, g.dtype)


def path_forces(d: mjx.Data, pl: Plan, g: jax.Array, tension: jax.Array) -> jax.Array:
    """(nv,) ``ten_J^T tension`` without the tendon Jacobian: each end's wrench row
    :func:`end_wrenches` times its tendon's force, summed per body (a static slice of ends
    each), then over the bodies each dof moves, and dotted with ``cdof``."""
    f = tension[pl.end_tendon][:, None] * g
    zero = jnp.zeros((6,), g.dtype)
    body = jnp.stack([jnp.sum(f[a:b], axis=0) if b > a else zero for a, b in pl.body_ends])
    moved = jnp.sum(pl.dof_body[..., None] * body[None], axis=1)  # (nv, 6)
    return jnp.sum(d.cdof * moved, axis=-1)


def site_tendons(m: mjx.Model, d: mjx.Data, pl: Plan) -> mjx.Data:
    """``mjx``'s ``smooth.tendon`` for tendons that are chains of sites (module docstring).

    Per-segment arrays with the spatial axis minor, each segment's moment ``(nseg, nv)`` by
    element-wise products over the 3 spatial axes, then a static gather-sum into tendons. (Two
    other layouts, the per-segment quantities as (component, segment) rows with the tendon
    sum fused or by equal-count groups, and an earlier per-tendon-slot one, were each slower on
    an H100: benchmarks/results/gpu_2026-12-22d.md.)"""
    if pl.point_forces or pl.compact:  # no reader of ten_J (changes 6, 8): template's zeros
        ten_length, ten_j = _to_tendons(_geometry(d, pl)[1], pl), d._impl.ten_J
    else:
        ten_length, ten_j = _segments(d, pl)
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


def fwd_position(m: mjx.Model, d: mjx.Data, pl: Plan, inv: Invariants | None = None) -> mjx.Data:
    """``mjx.fwd_position`` with the changes of the module docstring; ``inv``: ``m``'s
    :func:`invariants` (worked out here when not given)."""
    with jax.named_scope("fwd_position"):
        d = kinematics(m, d, inv)
        with jax.named_scope("com_pos"):
            d = com_pos(m, d, inv)
        d = smooth.camlight(m, d)
        with jax.named_scope("tendon"):
            d = site_tendons(m, d, pl) if pl.site_tendons else smooth.tendon(m, d)
        with jax.named_scope("crb"):
            d = smooth.crb(m, d)
            if pl.armature:
                d = smooth.tendon_armature(m, d)
            if not pl.dense_solve:  # else the solve factors M itself (fwd_acceleration)
                d = smooth.factor_m(m, d)
        d = collision_driver.collision(m, d)
        d = constraint.make_constraint(m, d)
        if pl.actuation is not None:  # fwd_actuation reads ten_J directly
            return d
        with jax.named_scope("transmission"):
            return smooth.transmission(m, d)


def _rowdot(a, b):  # (n, k) x (k,) -> (n,) as a reduction over the minor axis, not a dot
    return jnp.sum(a * b, axis=-1)


def fwd_velocity(m: mjx.Model, d: mjx.Data, pl: Plan, g: jax.Array | None = None) -> mjx.Data:
    """``mjx.fwd_velocity`` with the changes of the module docstring; ``g``: the step's
    :func:`tendon_route` (computed here when not given)."""
    with jax.named_scope("fwd_velocity"):
        with jax.named_scope("com_vel"):
            d = com_vel(m, d)
        if pl.point_forces:
            ten_velocity = path_velocity(d, pl, end_wrenches(d, pl) if g is None else g)
        elif pl.compact:
            jt = compact_jacobian_t(d, pl) if g is None else g
            ten_velocity = jnp.sum(jt * d.qvel[pl.tendon_dofs][:, None], axis=0)
        else:
            ten_velocity = _rowdot(d._impl.ten_J, d.qvel)
        if pl.actuation is None:
            act_velocity = d._impl.actuator_moment @ d.qvel
        else:  # a plain tendon motor's velocity: gear x its tendon's
            act_velocity = m.actuator_gear[:, 0] * ten_velocity[_static(m.actuator_trnid)[:, 0]]
        d = d.tree_replace(
            {"_impl.actuator_velocity": act_velocity, "_impl.ten_velocity": ten_velocity}
        )
        with jax.named_scope("passive"):
            if pl.no_passive:  # nothing passive in the model: mjx would sum zeros
                zero = jnp.zeros_like(d.qvel)
                d = d.replace(qfrc_passive=zero, qfrc_gravcomp=zero)
            else:
                d = passive.passive(m, d)
        with jax.named_scope("rne"):
            d = rne(m, d)
        if pl.armature:
            d = smooth.tendon_bias(m, d)
        return d


def fwd_actuation(m: mjx.Model, d: mjx.Data, pl: Plan, g: jax.Array | None = None) -> mjx.Data:
    """``mjx.fwd_actuation``; for plain tendon motors (``pl.actuation``) the force is
    ``gain x ctrl`` and ``qfrc_actuator = ten_J^T (gear x force)``, summed element-wise over
    the tendons (no gathered moment matrix, no matrix product)."""
    if pl.actuation is None:
        return mjx.fwd_actuation(m, d)
    with jax.named_scope("fwd_actuation"):
        force = m.actuator_gainprm[:, 0] * d.ctrl
        of = pl.actuation
        per_tendon = jnp.where(
            jnp.asarray(of >= 0), (m.actuator_gear[:, 0] * force)[np.maximum(of, 0)], 0.0
        )
        if pl.point_forces:
            qfrc = path_forces(d, pl, end_wrenches(d, pl) if g is None else g, per_tendon)
        elif pl.compact:
            jt = compact_jacobian_t(d, pl) if g is None else g
            qfrc = _to_dofs(jnp.sum(jt * per_tendon, axis=-1), pl.tendon_dofs, d.qvel.shape[0])
        else:
            qfrc = jnp.sum(d._impl.ten_J * per_tendon[:, None], axis=0)
        return d.replace(
            act_dot=jnp.zeros((m.na,), force.dtype), actuator_force=force, qfrc_actuator=qfrc
        )


def _lower_factor(a: jax.Array):
    """The lower Cholesky factor of ``a`` written out: ``(low, inv)``, ``low[i, j]`` (i > j)
    its entries below the diagonal and ``inv[j]`` the reciprocal of its diagonal."""
    n = a.shape[-1]
    low = {}
    inv = []
    for j in range(n):
        s = a[j, j] - sum(low[j, k] * low[j, k] for k in range(j))
        r = jax.lax.rsqrt(s)
        inv.append(r)
        for i in range(j + 1, n):
            low[i, j] = (a[i, j] - sum(low[i, k] * low[j, k] for k in range(j))) * r
    return low, inv


def _factor_solve(low, inv, b: jax.Array) -> jax.Array:
    """``(L L^T)^-1 b`` by both triangular solves, written out."""
    n = len(inv)
    y = []
    for i in range(n):  # L y = b
        y.append((b[i] - sum(low[i, k] * y[k] for k in range(i))) * inv[i])
    x = [None] * n
    for i in reversed(range(n)):  # L^T x = y
        x[i] = (y[i] - sum(low[k, i] * x[k] for k in range(i + 1, n))) * inv[i]
    return jnp.stack(x)


@jax.custom_jvp
def chol_solve(a: jax.Array, b: jax.Array) -> jax.Array:
    """``a^-1 b`` for a small dense symmetric positive definite ``a`` (n x n): the Cholesky
    factor and both triangular solves written out entry by entry, so that under ``vmap`` the
    whole solve is element-wise over the batch, with no library call (cuSOLVER's batched
    Cholesky of the rider's 12 x 12 matrix took 4 kernels and its solves 8 more; written out,
    the step gained 2 % on an H100: benchmarks/results/gpu_2026-12-22d.md). A matrix that is
    not positive definite gives NaN, as the library's does.

    Its derivative is the closed form ``dx = a^-1 (db - da x)``, solved with the same factor
    (``_chol_solve_jvp``), not the derivative of the written-out factorisation: the same
    numbers, and a reverse pass that reuses the primal factor (~12^3 / 6 scalar products of
    the factor are neither linearised nor transposed), so a gradient program is smaller and
    compiles faster (``benchmarks/results/``)."""
    low, inv = _lower_factor(a)
    return _factor_solve(low, inv, b)


@chol_solve.defjvp
def _chol_solve_jvp(primals, tangents):
    a, b = primals
    da, db = tangents
    low, inv = _lower_factor(a)
    x = _factor_solve(low, inv, b)
    # d(a x) = db  =>  a dx = db - da x; a symbolic-zero tangent arrives as zeros here
    return x, _factor_solve(low, inv, db - jnp.sum(da * x, axis=-1))  # element-wise, no dot


def fwd_acceleration(m: mjx.Model, d: mjx.Data, pl: Plan) -> mjx.Data:
    """``mjx.fwd_acceleration``; without the ``xfrc_applied`` accumulation (a Jacobian per
    body) unless ``pl.xfrc``, and with :func:`chol_solve` where ``pl.dense_solve``."""
    if pl.xfrc:
        if pl.dense_solve:
            d = smooth.factor_m(m, d)
        return mjx.fwd_acceleration(m, d)
    with jax.named_scope("fwd_acceleration"):
        qfrc_smooth = d.qfrc_passive - d.qfrc_bias + d.qfrc_actuator + d.qfrc_applied
        if pl.dense_solve:
            qacc = chol_solve(d._impl.M, qfrc_smooth)
        else:
            qacc = smooth.solve_m(m, d, qfrc_smooth)
        return d.replace(qfrc_smooth=qfrc_smooth, qacc_smooth=qacc)


def euler(m: mjx.Model, d: mjx.Data, pl: Plan) -> mjx.Data:
    """``mjx.euler``. Without dof damping (``pl.euler_damping`` false) the implicit damping
    term is zero and, as in MuJoCo's C ``mj_Euler``, the step is the plain semi-implicit
    advance with ``d.qacc``; ``mjx`` re-factors the unchanged mass matrix and solves again."""
    if pl.euler_damping:
        return mjx.euler(m, d)
    with jax.named_scope("euler"):
        if m.na or m.nq != m.nv:  # activations, or a joint whose qpos is not its dof's
            return forward._advance(m, d, d.act_dot, d.qacc)
        # hinge and slide joints only (check_joints): qpos advances with its dof's velocity,
        # element-wise, as C mj_integratePos does for them (mjx maps a per-joint function)
        dt = m.opt.timestep
        qvel = d.qvel + d.qacc * dt
        return d.replace(
            qvel=qvel, qpos=d.qpos + qvel * dt, time=d.time + dt, qacc_warmstart=d.qacc
        )
