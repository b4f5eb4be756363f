"""Head orientation for sensing, output and fitting: continuous through 90 deg and beyond.

The rollout's ZYX Euler angles (``rollout.head_angles``) take pitch as ``arcsin``: it folds back
at 90 deg of flexion and roll jumps by 180 deg there, which trips the divergence test although
NBDL volunteers reach 98 deg of flexion at 12 g (``shared/data/nbdl/SOURCE.md``). This module
measures the head from its **up axis** instead.

Frames (checked against the MJCF in ``tests/test_orientation.py``):

* world: x forward, y left, z up (MuJoCo, ``models/README.md``);
* vehicle-heading frame ``V``: the world rotated about z by the vehicle heading ``psi``
  (``veh_yaw``; + = to the left), so x is the vehicle's forward direction and z stays vertical;
* head frame: the head body's frame, the identity at the neutral posture (HYOID's body frames
  are unrotated), so its third column ``u`` is the head's up (long) axis and its first column
  ``f`` the facing direction.

With ``R = Rz(psi)^T @ xmat_head`` (the head in ``V``) and ``u = R[:, 2]``::

    pitch = atan2(u_x, u_z)                 + = flexion (head down/forward), in (-180, 180] deg
    roll  = atan2(-u_y, hypot(u_x, u_z))    + = to the right, in [-90, 90] deg
    yaw   = what remains about the head's own up axis, + = to the left

i.e. the decomposition ``R = Ry(pitch) @ Rx(roll) @ Rz(yaw)`` (pitch about the vehicle's y
axis first, then roll about the pitched head's forward axis, then yaw about the head's own up
axis). In pure flexion or extension (any amount up to 180 deg) roll and yaw stay exactly 0 and
pitch is the rotation angle; for pure lateral bending roll is the angle, for pure axial
rotation yaw is. The signs are the paper's (SCIENCE.md: pitch + = head down, roll + = right,
yaw + = left). Near neutral (small angles) these agree with the ZYX Euler angles to first order.

The only singular orientations are roll = +-90 deg (up axis horizontal and sideways: the head
lying on a shoulder), far outside the lateral range of motion (+-38 deg whole neck, Ferrario et
al. 2002, J Orthop Res 20:122-129). Everything is pure ``jax.numpy``; gradients are finite
everywhere else (``hypot`` and ``atan2`` are evaluated away from (0, 0)).
"""

from __future__ import annotations

import jax.numpy as jnp

# Denominator guard for hypot/atan2 at roll = +-90 deg (unreachable; keeps gradients finite).
_TINY = 1e-30


def rot_x(a):
    """Rotation about x by ``a`` (rad); + turns y towards z (with x forward: head to the right)."""
    c, s = jnp.cos(a), jnp.sin(a)
    o, z = jnp.ones_like(a), jnp.zeros_like(a)
    return jnp.stack(
        [jnp.stack([o, z, z], -1), jnp.stack([z, c, -s], -1), jnp.stack([z, s, c], -1)], -2
    )


def rot_y(a):
    """Rotation about y by ``a`` (rad); + turns z towards x (with y left: head down, flexion)."""
    c, s = jnp.cos(a), jnp.sin(a)
    o, z = jnp.ones_like(a), jnp.zeros_like(a)
    return jnp.stack(
        [jnp.stack([c, z, s], -1), jnp.stack([z, o, z], -1), jnp.stack([-s, z, c], -1)], -2
    )


def rot_z(a):
    """Rotation about z by ``a`` (rad); + turns x towards y (with y left: to the left)."""
    c, s = jnp.cos(a), jnp.sin(a)
    o, z = jnp.ones_like(a), jnp.zeros_like(a)
    return jnp.stack(
        [jnp.stack([c, -s, z], -1), jnp.stack([s, c, z], -1), jnp.stack([z, z, o], -1)], -2
    )


def compose(pitch, roll, yaw):
    """``Ry(pitch) @ Rx(roll) @ Rz(yaw)``: the inverse of :func:`head_orientation` (rad)."""
    return rot_y(pitch) @ rot_x(roll) @ rot_z(yaw)


def _safe_hypot(a, b):
    return jnp.sqrt(a * a + b * b + _TINY)


def head_orientation(xmat, heading=0.0):
    """(pitch, roll, yaw) in rad of a head rotation matrix, relative to the vehicle heading.

    Args:
      xmat: (..., 3, 3) head rotation matrix in the world (MuJoCo ``d.xmat[head]`` reshaped), or
        (..., 9) row-major.
      heading: vehicle heading ``psi`` (rad, + = left), broadcasting with the leading axes.

    Returns:
      (..., 3) ``[pitch, roll, yaw]`` with ``Rz(psi)^T xmat = Ry(pitch) Rx(roll) Rz(yaw)``:
      pitch + = flexion, continuous on (-pi, pi]; roll + = to the right, in [-pi/2, pi/2];
      yaw + = to the left, on (-pi, pi]. Pitch and roll are absolute (relative to gravity).
    """
    xmat = jnp.asarray(xmat)
    if xmat.shape[-1] == 9:
        xmat = xmat.reshape(xmat.shape[:-1] + (3, 3))
    heading = jnp.asarray(heading, xmat.dtype)
    c, s = jnp.cos(heading), jnp.sin(heading)
    # R = Rz(psi)^T xmat: rows x' = c*x + s*y, y' = -s*x + c*y, z' = z
    r0 = c[..., None] * xmat[..., 0, :] + s[..., None] * xmat[..., 1, :]
    r1 = -s[..., None] * xmat[..., 0, :] + c[..., None] * xmat[..., 1, :]
    r2 = xmat[..., 2, :]
    ux, uy, uz = r0[..., 2], r1[..., 2], r2[..., 2]  # head up axis in the heading frame
    fx, fy, fz = r0[..., 0], r1[..., 0], r2[..., 0]  # head forward axis in the heading frame
    pitch = jnp.arctan2(ux, uz)
    h = _safe_hypot(ux, uz)
    roll = jnp.arctan2(-uy, h)
    # yaw: Rz(yaw) e_x = Rx(-roll) Ry(-pitch) f. Ry(-p) f = (cp fx - sp fz, fy, sp fx + cp fz)
    # with cp = uz/h, sp = ux/h; then the y row of Rx(-r): cr * v_y + sr * v_z.
    cp, sp = uz / h, ux / h
    vx = cp * fx - sp * fz
    vy = fy
    vz = sp * fx + cp * fz
    cr, sr = h, -uy  # cos(roll) = hypot(ux, uz), sin(roll) = -uy (unit up axis)
    wy = cr * vy + sr * vz
    yaw = jnp.arctan2(wy, vx)
    return jnp.stack([pitch, roll, yaw], axis=-1)


def head_orientation_deg(xmat, heading=0.0):
    """:func:`head_orientation` in degrees."""
    return jnp.rad2deg(head_orientation(xmat, heading))


def tilt(xmat):
    """Angle (rad) between the head's up axis and the vertical, in [0, pi]: heading-free."""
    xmat = jnp.asarray(xmat)
    if xmat.shape[-1] == 9:
        xmat = xmat.reshape(xmat.shape[:-1] + (3, 3))
    u = xmat[..., :, 2]
    return jnp.arctan2(_safe_hypot(u[..., 0], u[..., 1]), u[..., 2])
