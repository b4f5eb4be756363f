"""Chin-chest contact: the head's chin against the sternum when the neck flexes far.

Why: in the NBDL frontal runs the head flexes 60-100 deg in the lab, beyond the neck's active
range of motion (Ferrario's flexion-extension arc: 130 deg in all). Without a contact the fits
to those runs brought the chin point to within 6-12 mm of the chest plane at their flexion peaks
(``experiments/nbdl_fit/chin_chest.py``, NBDL 8 g run 1590), through the 3-5 cm of bone and soft
tissue that lie between the two anatomical points: the mandible passed into the chest. A contact
is a structural element of the body, not a bend of the passive neck's curves, and it acts only
at large flexion: rest, the circle and the braking sleds never reach it.

The model: a sphere on the head against a plane on the torso.
* The chin point, on the head: the midpoint of the geniohyoid origins on the mandible
  (HYOID's ``Geniohyoid_{R,L}_p1`` sites: the genial tubercles at the symphysis).
* The chest plane, on the torso: through the midpoint of the sternohyoid origins on the
  manubrium (``Sterno_hyoid_{R,L}_p1``: its posterior surface near the jugular notch), with its
  normal in the sagittal plane, forward and :data:`NORMAL_ELEVATION_DEG` up: the sternum slopes
  forward as it descends. A plane rather than a second sphere: with two spheres the chin rolled
  round the sternum point as the head went on flexing (found on the NBDL 8 g run 1590), which a
  chest cannot let it do.

The chin touches the chest when its height ``d`` above the plane falls below
``RiderParams.chin_gap``: the bone and soft tissue between the two anatomical points
(mandible and chin tissue, manubrium and pre-sternal tissue: a few cm; an anatomical estimate,
which the NBDL fit sets within its bounds). The normal force is Hunt-Crossley's,
``F = k pen^1.5 (1 + 1.5 alpha pen_dot)``, ``pen = gap - d``, kept >= 0, with
``k = RiderParams.chin_stiffness`` (N/m^1.5; 0 = no contact) and ``alpha`` fixed
(:data:`ALPHA`). It pushes the chin out along the normal: the generalised force on the neck's
joints is ``F grad_q d``. ``F`` and its first derivative are 0 at first touch, so the force is
C1 and gradients through it stay finite. No friction: the chin may slide on the chest.

Where it is evaluated: on the step's own forward kinematics (:class:`Frames`: the four sites'
world positions, the torso's orientation, the neck hinges' world anchors and axes; the
rollout's ``fwd_position`` has them all), so no chain is composed twice. ``d`` depends only on
the hinges between the torso and the head (checked when the model is read: they must be exactly
the neck's dofs), and a hinge ``j`` moves the chin point ``c`` at ``axis_j x (c - anchor_j)``
per radian, so ``grad_q d`` is the chest normal times those columns: MuJoCo's point Jacobian of
the chin on the neck dofs, in closed form. ``tests/test_chin_contact.py`` checks the height
against central differences of MuJoCo's own kinematics and the gradient and the generalised
force against ``mj_jac``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import mujoco
import numpy as np

ALPHA = 0.5  # s/m, Hunt-Crossley damping: restitution ~0.3 at 2 m/s of closing speed
NORMAL_ELEVATION_DEG = 20.0  # the chest plane's normal: forward, tilted this far up (estimate)
CHIN_SITES = ("Geniohyoid_R_p1", "Geniohyoid_L_p1")  # on the head (mandible)
STERNUM_SITES = ("Sterno_hyoid_R_p1", "Sterno_hyoid_L_p1")  # on the torso (manubrium)


class Contact(NamedTuple):
    """The contact's static structure (NumPy: indices and constants of the program)."""

    chin_sites: np.ndarray  # (2,) site ids on the head; the chin point is their midpoint
    sternum_sites: np.ndarray  # (2,) site ids on the torso; the plane passes their midpoint
    torso_body: int
    normal: np.ndarray  # (3,) the chest plane's unit normal in the torso frame (outward)
    joints: np.ndarray  # (n,) joint ids of the hinges from the torso to the head, angle order


class Frames(NamedTuple):
    """What the contact reads from a step's forward kinematics (world frame)."""

    chin: jnp.ndarray  # (3,) the chin point
    sternum: jnp.ndarray  # (3,) the chest plane's point
    normal: jnp.ndarray  # (3,) its unit normal
    anchors: jnp.ndarray  # (n, 3) the neck hinges' anchors
    axes: jnp.ndarray  # (n, 3) their unit axes


def _site(mj: mujoco.MjModel, name: str) -> tuple[int, int]:
    sid = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, name)
    if sid < 0:
        raise ValueError(f"the model has no site {name!r} (needed by the chin-chest contact)")
    return sid, int(mj.site_bodyid[sid])


def _pair(mj, names) -> tuple[np.ndarray, int]:
    (s0, b0), (s1, b1) = (_site(mj, n) for n in names)
    if b0 != b1:
        raise ValueError(f"sites {names} are on different bodies")
    return np.array([s0, s1]), b0


def contact(mj: mujoco.MjModel, angle_dofs: tuple[str, ...]) -> Contact:
    """The contact of ``mj``, whose hinges between the torso (the sternum sites' body) and the
    head (the chin sites' body) must be exactly the joints ``angle_dofs`` (the neck's dofs:
    their order is the order of the gradient)."""
    chin, head = _pair(mj, CHIN_SITES)
    sternum, torso = _pair(mj, STERNUM_SITES)
    on_chain, b = set(), head
    while b != torso:
        if b == 0:
            raise ValueError("the chin's body does not descend from the sternum's")
        for j in range(mj.body_jntadr[b], mj.body_jntadr[b] + mj.body_jntnum[b]):
            name = mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_JOINT, j)
            if mj.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE or name not in angle_dofs:
                raise ValueError(f"joint {name!r} between torso and head is not a neck hinge")
            on_chain.add(name)
        b = int(mj.body_parentid[b])
    if on_chain != set(angle_dofs):
        raise ValueError(f"neck dofs {sorted(set(angle_dofs) - on_chain)} are not on the chain")
    joints = np.array([mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, n) for n in angle_dofs])
    e = np.deg2rad(NORMAL_ELEVATION_DEG)
    return Contact(chin, sternum, torso, np.array([np.cos(e), 0.0, np.sin(e)]), joints)


def frames(c: Contact, site_xpos, xmat, xanchor, xaxis) -> Frames:
    """:class:`Frames` from a forward kinematics' arrays (MJX's ``Data`` or MuJoCo's
    ``MjData``: ``xmat`` as (nbody, 3, 3) or (nbody, 9))."""
    site_xpos = jnp.asarray(site_xpos)
    rot = jnp.reshape(jnp.asarray(xmat)[c.torso_body], (3, 3))
    return Frames(
        0.5 * (site_xpos[c.chin_sites[0]] + site_xpos[c.chin_sites[1]]),
        0.5 * (site_xpos[c.sternum_sites[0]] + site_xpos[c.sternum_sites[1]]),
        rot @ jnp.asarray(c.normal),
        jnp.asarray(xanchor)[c.joints],
        jnp.asarray(xaxis)[c.joints],
    )


def distance(f: Frames):
    """Height (m) of the chin point above the chest plane (negative: behind it)."""
    return f.normal @ (f.chin - f.sternum)


def gradient(f: Frames):
    """(n,) d(height) / d(neck angle) (m/rad): the normal times each hinge's point velocity
    ``axis x (chin - anchor)``; the plane is on the torso, which the neck's hinges do not move."""
    return jnp.cross(f.axes, f.chin - f.anchors) @ f.normal


def generalised_force(f: Frames, rates, gap, stiffness, alpha: float = ALPHA):
    """(generalised force on the neck angles (n,), normal force F (N), height d (m)) of the
    contact: ``F grad d``, ``F = k pen^1.5 (1 + 1.5 alpha pen_dot)`` >= 0; ``rates``: the
    neck angles' rates (rad/s)."""
    d, grad = distance(f), gradient(f)
    pen = jnp.maximum(gap - d, 0.0)
    pen_rate = -(grad @ rates)
    force = stiffness * pen**1.5 * jnp.maximum(1.0 + 1.5 * alpha * pen_rate, 0.0)
    return force * grad, force, d


def height_native(mj: mujoco.MjModel, c: Contact, qpos: np.ndarray, data=None) -> float:
    """The chin's height (m) at ``qpos`` from MuJoCo's own ``mj_kinematics`` (host side: for
    reports on recorded states)."""
    d = mujoco.MjData(mj) if data is None else data
    d.qpos[:] = qpos
    mujoco.mj_kinematics(mj, d)
    return float(distance(frames(c, d.site_xpos, d.xmat, d.xanchor, d.xaxis)))
