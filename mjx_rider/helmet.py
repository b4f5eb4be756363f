"""A helmet as parameters of a rollout: ``RiderParams.helmet_mass`` and ``helmet_com``, no MJCF
rebuilt per value (so a batch can vmap over helmets and a gradient can flow through them).

The helmet is rigid on the head, so the two are one rigid body: before the scan, the rollout
replaces the head body's mass, centre of mass and principal inertia in the ``mjx.Model``
(:func:`apply`) with the combined head + helmet values, computed with ``jnp`` from the
parameters (traced: vmappable, differentiable). The helmet is a thin spherical shell of radius
:data:`RADIUS` (inertia ``2/3 m r^2`` about every axis through its centre), its centre of mass
at ``helmet_com`` from the head body's centre of mass, in the head frame -- the model of
``models/rider_helmet.xml`` (``models/build_rider.py``: 1.5 kg, r = 0.15 m, 1 cm behind / 2 cm
above the head's centre of mass). A motorcycle helmet weighs ~1.3-1.7 kg and moves the centre
of mass (SCIENCE.md).

Combination (head: mass ``m0``, inertia ``I0`` about its centre of mass; helmet: ``m`` at
offset ``e``; ``M = m0 + m``, reduced mass ``mu = m0 m / M``)::

    com  = com0 + (m / M) e
    I    = I0 + (2/3) m r^2 1 + mu (|e|^2 1 - e e^T)            (parallel-axis theorem)

``I`` is diagonalised by cyclic Jacobi rotations (:func:`principal`), which leave a diagonal
matrix exactly as it is: ``helmet_mass = 0`` gives the model's own numbers bit for bit.
What else carries the head's mass in this framework: the vehicle drive's feed-forward mass and
yaw inertia and the T1 tracking gains (``plant.Structure.veh_mass``, ``t1_inertia``, from
``model.load``'s mass matrix at ``qpos0``); :func:`carried` adds the helmet's share to them,
so ``rider.xml`` + helmet parameters runs as ``rider_helmet.xml`` does. MJX reads nothing
else of a body's mass here (``body_subtreemass`` is updated anyway; ``*_invweight0`` serve
only constraints, which the MJCF disables). The parameters add a helmet to whatever head the
MJCF has: use them with ``rider.xml`` (``rider_helmet.xml`` already wears one). The native-
MuJoCo checks (``strength.py``, ``passive_statics.py``: strength, ranges of motion, linearised
modes) read the MJCF, not these parameters.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

RADIUS = 0.15  # m, radius of the helmet shell (models/build_rider.py)
SHELL = 2.0 / 3.0  # inertia of a thin spherical shell about a diameter, in units of m r^2
DEFAULT_COM = (-0.01, 0.0, 0.02)  # m, helmet centre from the head's centre of mass, head frame
# (x forward, z up: 1 cm behind, 2 cm above; models/rider_helmet.xml)
JACOBI_SWEEPS = 5  # cyclic sweeps over the three planes: quadratic convergence, round-off at 4
CARRIED_DOFS = ("veh_yaw", "t1_pitch", "t1_roll")  # hinges whose inertia the plant uses


class HeadFrame(NamedTuple):
    """The head body and the neutral geometry the helmet needs (NumPy: static structure)."""

    body: int  # head body id
    mass: float  # kg, the MJCF's head mass
    ipos: np.ndarray  # (3,) m, its centre of mass in the head frame
    inertia: np.ndarray  # (3,) kg m^2, principal moments
    iquat: np.ndarray  # (4,) principal frame in the head frame (w, x, y, z)
    ancestors: np.ndarray  # body ids whose subtree holds the head (itself, ..., world)
    xpos0: np.ndarray  # (3,) head frame origin in the world at qpos0
    xmat0: np.ndarray  # (3, 3) head frame orientation at qpos0
    axes0: np.ndarray  # (3, 3) world axes of CARRIED_DOFS at qpos0 (rows)
    anchors0: np.ndarray  # (3, 3) world points on those axes at qpos0 (rows)


def head_frame(mj: mujoco.MjModel, head: int) -> HeadFrame:
    """The :class:`HeadFrame` of body ``head`` of a native model (kinematics at ``qpos0``)."""
    d = mujoco.MjData(mj)
    mujoco.mj_kinematics(mj, d)
    anc, b = [], int(head)
    while True:
        anc.append(b)
        if b == 0:
            break
        b = int(mj.body_parentid[b])
    jids = [mj.joint(n).id for n in CARRIED_DOFS]
    return HeadFrame(
        body=int(head),
        mass=float(mj.body_mass[head]),
        ipos=np.array(mj.body_ipos[head]),
        inertia=np.array(mj.body_inertia[head]),
        iquat=np.array(mj.body_iquat[head]),
        ancestors=np.array(anc),
        xpos0=np.array(d.xpos[head]),
        xmat0=np.array(d.xmat[head]).reshape(3, 3),
        axes0=np.array(d.xaxis[jids]),
        anchors0=np.array(d.xanchor[jids]),
    )


def _quat_mul(a, b):
    """Hamilton product (w, x, y, z), MuJoCo's ``mju_mulQuat``: R(a b) = R(a) R(b)."""
    aw, ax, ay, az = a[0], a[1], a[2], a[3]
    bw, bx, by, bz = b[0], b[1], b[2], b[3]
    return jnp.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def _quat_mat(q):
    """Rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return jnp.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


# (p, q, k): the plane of axes p, q is turned about axis k; R_k restricted to (p, q) is
# [[c, -s], [s, c]] in this order (Rz on (x, y), Rx on (y, z), Ry on (z, x)).
_PLANES = ((0, 1, 2), (1, 2, 0), (2, 0, 1))


def _rotate(a, quat, p: int, q: int, k: int):
    """One Jacobi rotation of the (p, q) plane about axis k: zeroes ``a[p, q]``."""
    app, aqq, apq = a[p, p], a[q, q], a[p, q]
    diff = app - aqq
    sgn = jnp.where(diff >= 0, 1.0, -1.0)
    den = jnp.abs(diff)
    den = jnp.where((den == 0) & (apq == 0), 1.0, den)  # atan2(0, 0) has no gradient
    phi = 0.5 * jnp.arctan2(2 * apq * sgn, den)  # tan(2 phi) = 2 a_pq / (a_pp - a_qq)
    c, s = jnp.cos(phi), jnp.sin(phi)
    r = jnp.eye(3, dtype=a.dtype)
    r = r.at[p, p].set(c).at[q, q].set(c).at[p, q].set(-s).at[q, p].set(s)
    half = jnp.zeros(4, a.dtype).at[0].set(jnp.cos(0.5 * phi))
    return r.T @ a @ r, _quat_mul(quat, half.at[1 + k].set(jnp.sin(0.5 * phi)))


def principal(a: jax.Array, sweeps: int = JACOBI_SWEEPS) -> tuple[jax.Array, jax.Array]:
    """Principal moments ``lam`` and frame ``quat`` (w, x, y, z) of a symmetric 3 x 3 inertia:
    ``a = R(quat) diag(lam) R(quat)^T``, by cyclic Jacobi rotations.

    Each rotation takes the smaller angle that zeroes its off-diagonal entry (|angle| <= 45 deg),
    so the moments stay on the axes they started near (no reordering) and a diagonal ``a`` is
    returned exactly (every angle exactly 0: ``lam = diag(a)``, ``quat = (1, 0, 0, 0)``).
    Differentiable (distinct moments); the angle is guarded where a plane is already diagonal
    with equal moments.

    The sweeps are a ``lax.scan``, not a Python loop: unrolled, the 15 chained rotations became
    one elementwise expression that XLA's GPU backend fused into a single kernel whose every
    output element re-evaluated the whole chain (~3e11 operations; the rollout's first run never
    ended on an H100, benchmarks/results/gpu_2026-12-15.md). The scan's carry is materialised
    after each sweep, so a kernel holds at most one sweep of three rotations."""
    a = jnp.asarray(a)
    quat = jnp.zeros(4, a.dtype).at[0].set(1.0)

    def sweep(carry, _):
        a, quat = carry
        for p, q, k in _PLANES:
            a, quat = _rotate(a, quat, p, q, k)
        return (a, quat), None

    (a, quat), _ = jax.lax.scan(sweep, (a, quat), None, length=sweeps)
    return jnp.diagonal(a), quat


def combined(hf: HeadFrame, mass, com, dtype=None):
    """(mass, ipos, principal inertia, iquat) of the head body with a helmet of ``mass`` (kg)
    centred at ``com`` ((3,) m from the head's centre of mass, head frame): module docstring."""
    m = jnp.asarray(mass, dtype)
    dtype = m.dtype
    e = jnp.asarray(com, dtype)
    m0 = jnp.asarray(hf.mass, dtype)
    total = m0 + m
    ipos = jnp.asarray(hf.ipos, dtype) + (m / total) * e
    rot = _quat_mat(jnp.asarray(hf.iquat, dtype))  # head's principal frame -> head frame
    ei = rot.T @ e  # the offset in the head's principal frame
    mu = m0 * m / total
    extra = (SHELL * RADIUS**2) * m * jnp.eye(3, dtype=dtype) + mu * (
        jnp.dot(ei, ei) * jnp.eye(3, dtype=dtype) - jnp.outer(ei, ei)
    )
    lam, q = principal(jnp.diag(jnp.asarray(hf.inertia, dtype)) + extra)
    iquat = _quat_mul(jnp.asarray(hf.iquat, dtype), q)
    return total, ipos, lam, iquat


def apply(mx, hf: HeadFrame, mass, com):
    """``mx`` (an ``mjx.Model``) whose head body carries the helmet (:func:`combined`)."""
    dt = mx.body_mass.dtype
    total, ipos, lam, iquat = combined(hf, jnp.asarray(mass, dt), jnp.asarray(com, dt))
    b = hf.body
    return mx.replace(
        body_mass=mx.body_mass.at[b].set(total),
        body_ipos=mx.body_ipos.at[b].set(ipos),
        body_inertia=mx.body_inertia.at[b].set(lam),
        body_iquat=mx.body_iquat.at[b].set(iquat),
        body_subtreemass=mx.body_subtreemass.at[hf.ancestors].add(
            jnp.asarray(mass, mx.body_subtreemass.dtype)
        ),
    )


def carried(hf: HeadFrame, mass, com):
    """What the helmet adds to the plant's carried inertias: (kg on the vehicle's slides,
    (3,) kg m^2 about the hinges of :data:`CARRIED_DOFS` at ``qpos0``): its mass, and its own
    inertia plus ``m d^2`` (``d``: the distance of its centre from each hinge axis)."""
    m = jnp.asarray(mass)
    dtype = m.dtype
    p = jnp.asarray(hf.xpos0, dtype) + jnp.asarray(hf.xmat0, dtype) @ (
        jnp.asarray(hf.ipos, dtype) + jnp.asarray(com, dtype)
    )
    arm = jnp.cross(p[None, :] - jnp.asarray(hf.anchors0, dtype), jnp.asarray(hf.axes0, dtype))
    return m, m * (SHELL * RADIUS**2 + jnp.sum(arm**2, axis=1))
