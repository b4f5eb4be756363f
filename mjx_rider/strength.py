"""Maximum isometric neck strength with **every joint of the model in equilibrium**.

``tests/_helpers.isometric_moments`` adds up each agonist's ``f0 * max(0, -r)`` with ``r`` the sum
of its moment arms about the lower and upper lumped joints: every muscle may pull at full force
whatever it does to the other joint. A real neck (and the model) must also hold every
intermediate joint still: de Bruijn, van der Helm & Happee (2016, Multibody Syst Dyn 36:339)
found that requiring equilibrium at all joints lowers a neck model's predicted strength by 46 %
in flexion and 81 % in axial rotation. Here the maximum is a **linear programme** over the muscle
activations ``a_i in [0, 1]`` and the external load ``w`` on the head, at a fixed posture (native
MuJoCo gives the geometry)::

    maximise   M = -e . (C w)                                 moment about the reference point
    subject to  sum_i G_ki a_i + (B w)_k + tau0_k = 0        for every neck/head dof k
                e_perp . (C w) = 0                            pure direction (2 rows)
                0 <= a_i <= 1

with ``G_ki = -ten_J[i, k] * Fmax_i`` the generalised force of muscle ``i`` at full activation
(tension shortens its tendon; MuJoCo's ``ten_J = d length / d qpos``), ``Fmax_i = s_i f0_i
cos(pennation_i) FL(l_norm_i)`` (the active force-length curve of ``mjx_rider.muscle`` at the
posture's fibre length, isometric so FV = 1, ``s_i`` an optional strength scale), ``B`` the
transpose of the head Jacobian of the load (``mj_jac``), ``C`` the map from the load to its
moment about the reference point and ``tau0`` optional passive/gravity terms (off by default: the
volunteers' load cell is tared, so the measured moment is the voluntary one).

Load cases (``LoadOptions.load``):

* ``"moment"``: a pure couple on the head (3 unknowns). The moment is the same about every point,
  and every joint must carry the same moment: the closest the lumped model comes to the
  volunteer experiment, whose restrained head takes the reaction through a helmet on a load
  cell (see ``models/README.md``, *Strength*).
* ``"force"``: a force at a point of the head (1 unknown: its magnitude), perpendicular to the
  moment axis and to the lever from ``ref`` to the point: a strap or pad dynamometer; moment
  reported about ``ref``. The lever differs between joints, so the upper and lower joints carry
  different moments. Only the component along the direction is required; the off-axis
  component (``r x F`` has one when the lever is not perpendicular to the axis, e.g. lateral
  bending with a point in front of ``ref``) is left free. A force of free direction is not
  offered: a hinge model has no compression limit, and the LP then balances the joints with
  kilonewtons of axial force (428 N m "flexion" with a free force at the vertex).
* ``"wrench"``: force and couple (6 unknowns) = a head rigidly fixed to a load cell. With 6 neck
  dofs the 6 load components can balance any muscle pattern, so this is NOT an all-joint
  equilibrium for the two-joint model (its value is reported only to show that).

Reference points (``ref=``): ``"c7_t1"`` (HYOID's T1-C7 joint centre), ``"occipital_condyles"``
(HYOID's C1-skull centre), ``"lower_pivot"``/``"upper_pivot"`` (the model's lumped hinges), or
a world point (3,). Directions follow the paper's signs: flexion = moment that pitches the head
down (+y), lateral right = rolls it right (+x), axial left = yaws it left (+z).

Everything here is NumPy/SciPy (``scipy.optimize.linprog``, HiGHS): a calibration-time tool, not
part of the JAX rollout.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from scipy.optimize import linprog

from mjx_rider import muscle
from mjx_rider.model import moment_arms

# (name, world axis of the moment, sign): the moment the neck muscles exert on the head.
DIRECTIONS = (
    ("flexion", 1, +1.0),
    ("extension", 1, -1.0),
    ("lateral_right", 0, +1.0),
    ("lateral_left", 0, -1.0),
    ("axial_left", 2, +1.0),
    ("axial_right", 2, -1.0),
)

# Fice, Siegmund & Blouin (2014) Ann Biomed Eng 42:1691, doi 10.1007/s10439-014-1046-0
# (abstract): maximum isometric moments of 9 male volunteers (29 +- 9 years), mean and SD (N m).
FICE_2014 = {
    "flexion": (30.0, 6.0),
    "extension": (51.0, 11.0),
    "lateral_bending": (32.0, 9.0),
    "axial_rotation": (13.0, 5.0),
}
# Table rows: principal directions; lateral bending and axial rotation average left and right.
PRINCIPAL = {
    "flexion": ("flexion",),
    "extension": ("extension",),
    "lateral_bending": ("lateral_right", "lateral_left"),
    "axial_rotation": ("axial_left", "axial_right"),
}

REF_LEVELS = {"c7_t1": "spine-cerv7", "occipital_condyles": "cerv1-skull"}


@dataclass(frozen=True)
class Geometry:
    """Static muscle geometry at one posture (everything the LP needs)."""

    dofs: tuple  # names of the balanced dofs (every hinge between torso and head)
    dof_idx: np.ndarray  # their dof addresses
    arms: np.ndarray  # (nmus, ndof) ten_J restricted to those dofs (m)
    fmax: np.ndarray  # (nmus,) f0 cos(pen) FL at the posture (N), before strength scales
    fpas: np.ndarray  # (nmus,) f0 cos(pen) FP at the posture (N)
    jac_head_rot: np.ndarray  # (3, ndof) head angular Jacobian
    jac_point: dict  # name -> (3, ndof) translational Jacobian of a head point
    points: dict  # name -> world position
    gravity: np.ndarray  # (ndof,) generalised gravity force (-qfrc_bias at rest)
    names: tuple  # muscle names
    groups: np.ndarray  # (nmus,) group name per muscle


@dataclass(frozen=True)
class Solution:
    direction: str
    moment: float  # N m, the maximum (nan if infeasible)
    activation: np.ndarray  # (nmus,) in [0, 1]
    load: np.ndarray  # (nw,) external load on the head (force N and/or moment N m, world)
    load_kind: str
    generalized_load: np.ndarray  # (ndof,) B w
    muscle_force: np.ndarray  # (nmus,) tension (N) = a * Fmax (+ passive if included)
    status: str


@dataclass(frozen=True)
class LoadOptions:
    """The load case of :func:`max_moment` / :func:`strength_table`.

    Attributes:
      load: ``"moment"``, ``"force"`` or ``"wrench"`` (the module docstring).
      point: name in ``Geometry.points`` where a force acts.
      scales: strength scales (see :func:`muscle_scales`).
      balance: names of the dofs held in equilibrium (default: all of ``Geometry.dofs``); e.g.
        only the lower joint's three dofs gives the "one joint" relaxation.
      passive: include the muscles' passive forces (parallel element at the posture).
      gravity: include gravity at the posture.
    """

    load: str = "moment"
    point: str = "head_com"
    scales: Any = None
    balance: Sequence[str] | None = None
    passive: bool = False
    gravity: bool = False


def neck_dofs(m: mujoco.MjModel, top: str = "head", bottom: str = "torso") -> list[int]:
    """Joint ids of every joint on bodies strictly above ``bottom`` up to ``top`` (inclusive)."""
    chain = []
    b = m.body(top).id
    stop = m.body(bottom).id
    while b != stop:
        chain.append(b)
        b = m.body_parentid[b]
        if b == 0:
            raise ValueError(f"{top} is not below {bottom}")
    return [j for j in range(m.njnt) if m.jnt_bodyid[j] in chain]


def reference_point(meta: dict, m: mujoco.MjModel, d: mujoco.MjData, ref) -> np.ndarray:
    """World position of a named reference point (neutral posture values from the meta)."""
    if not isinstance(ref, str):
        return np.asarray(ref, float)
    if ref in REF_LEVELS:
        return np.asarray(meta["levels"][REF_LEVELS[ref]]["center"], float)
    if ref == "lower_pivot":
        return np.array(d.xanchor[m.joint("neck_pitch").id])
    if ref == "upper_pivot":
        return np.array(d.xanchor[m.joint("head_pitch").id])
    if ref == "head_com":
        return np.array(d.xipos[m.body("head").id])
    raise ValueError(f"unknown reference point {ref!r}")


def geometry(
    m: mujoco.MjModel,
    meta: dict,
    qpos=None,
    hill: muscle.HillConstants = muscle.NECK_HILL,
    points: dict | None = None,
) -> Geometry:
    """Moment arms and muscle capacities at ``qpos`` (default ``qpos0``).

    ``points``: name -> world point (at ``qpos``) of the head whose Jacobians are needed for
    ``load="force"`` (default: the head's centre of mass and the vertex 12 cm above it).
    """
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0 if qpos is None else qpos
    mujoco.mj_forward(m, d)
    jids = neck_dofs(m)
    dof_idx = np.array([m.jnt_dofadr[j] for j in jids])
    mus = meta["muscles"]
    n = len(mus)
    arms = moment_arms(m, d)[:n][:, dof_idx]
    f0 = np.array([x["f0"] for x in mus])
    lopt = np.array([x["lopt"] for x in mus])
    lts = np.array([x["lts"] for x in mus])
    pen = np.array([x["pennation"] for x in mus])
    l_norm, _ = muscle.fibre_state(d.ten_length[:n], 0.0, lopt, lts, pen, hill.vmax)
    l_norm = np.asarray(l_norm)
    fl = np.asarray(muscle.force_length(l_norm, hill.lmin, hill.lmax))
    fp = np.asarray(muscle.passive_force(l_norm, hill.lmax, hill.fpmax))
    head = m.body("head").id
    jr = np.zeros((3, m.nv))
    mujoco.mj_jacBody(m, d, None, jr, head)
    if points is None:
        com = np.array(d.xipos[head])
        points = {"head_com": com, "vertex": com + np.array([0.0, 0.0, 0.12])}
    jp = {}
    for name, p in points.items():
        jt = np.zeros((3, m.nv))
        mujoco.mj_jac(m, d, jt, None, np.asarray(p, float), head)
        jp[name] = jt[:, dof_idx]
    return Geometry(
        dofs=tuple(m.joint(j).name for j in jids),
        dof_idx=dof_idx,
        arms=arms,
        fmax=f0 * np.cos(pen) * fl,
        fpas=f0 * np.cos(pen) * fp,
        jac_head_rot=jr[:, dof_idx],
        jac_point=jp,
        points={k: np.asarray(v, float) for k, v in points.items()},
        gravity=-np.array(d.qfrc_bias)[dof_idx],
        names=tuple(x["name"] for x in mus),
        groups=np.array([x["group"] for x in mus]),
    )


def muscle_scales(geo: Geometry, scales=None) -> np.ndarray:
    """(nmus,) strength scale per muscle from None, a scalar, a {group: s} dict or an array."""
    n = len(geo.names)
    if scales is None:
        return np.ones(n)
    if isinstance(scales, dict):
        bad = set(scales) - set(geo.groups)
        if bad:
            raise ValueError(f"unknown muscle group(s) {sorted(bad)}")
        return np.array([float(scales.get(g, 1.0)) for g in geo.groups])
    s = np.broadcast_to(np.asarray(scales, float), (n,)).copy()
    return s


def _skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def load_basis(geo: Geometry, load: str, ref_point, point: str = "head_com", axis=None):
    """(B, C): generalised force B w on the neck dofs and moment C w about ``ref_point``.

    ``axis``: the moment direction (unit, world), needed for ``"force"`` (the force is
    perpendicular to it and to the lever).
    """
    if load == "moment":
        return geo.jac_head_rot.T, np.eye(3)
    p = geo.points[point]
    r = p - np.asarray(ref_point, float)
    if load == "force":
        if axis is None:
            raise ValueError("a force load needs the moment axis")
        n = np.cross(axis, r)
        if np.linalg.norm(n) < 1e-9:
            raise ValueError(f"point {point!r} lies on the moment axis through the reference")
        n /= np.linalg.norm(n)
        return (geo.jac_point[point].T @ n)[:, None], (_skew(r) @ n)[:, None]
    if load == "wrench":
        B = np.hstack([geo.jac_point[point].T, geo.jac_head_rot.T])
        C = np.hstack([_skew(r), np.eye(3)])
        return B, C
    raise ValueError(f"load must be 'moment', 'force' or 'wrench', not {load!r}")


def max_moment(
    geo: Geometry,
    direction: str,
    options: LoadOptions = LoadOptions(),
    ref_point=None,
    cap=None,
) -> Solution:
    """Maximum isometric moment in one direction (LP; see the module docstring).

    Args:
      geo: :func:`geometry` at the posture.
      direction: one of :data:`DIRECTIONS`.
      options: the load case (:class:`LoadOptions`).
      ref_point: world point the moment is reported about (needed for force/wrench).
      cap: optional (nmus,) upper bounds on activation other than 1.
    """
    load, point, scales, balance = options.load, options.point, options.scales, options.balance
    passive, gravity = options.passive, options.gravity
    names = [x[0] for x in DIRECTIONS]
    if direction not in names:
        raise ValueError(f"direction must be one of {names}")
    _, axis, sign = DIRECTIONS[names.index(direction)]
    e = np.zeros(3)
    e[axis] = sign
    if ref_point is None:
        if load != "moment":
            raise ValueError("ref_point is needed for force/wrench loads")
        ref_point = np.zeros(3)
    n = len(geo.names)
    s = muscle_scales(geo, scales)
    G = -(geo.arms * (s * geo.fmax)[:, None]).T  # (ndof, nmus)
    B, C = load_basis(geo, load, ref_point, point, axis=e)
    nw = B.shape[1]
    tau0 = np.zeros(len(geo.dofs))
    if passive:
        tau0 += -(geo.arms * geo.fpas[:, None]).T.sum(axis=1) * 1.0
    if gravity:
        tau0 += geo.gravity
    rows = np.arange(len(geo.dofs))
    if balance is not None:
        rows = np.array([geo.dofs.index(k) for k in balance])
    # pure direction: the two moment components orthogonal to e vanish (not for a 1-D force)
    perp = np.array([v for v in np.eye(3) if abs(v @ e) < 0.5])
    if load == "force":
        perp = np.zeros((0, 3))
    A_eq = np.vstack(
        [np.hstack([G[rows], B[rows]]), np.hstack([np.zeros((len(perp), n)), perp @ C])]
    )
    b_eq = np.concatenate([-tau0[rows], np.zeros(len(perp))])
    # objective: minimise e.(C w) = -M
    c = np.concatenate([np.zeros(n), e @ C])
    ub = np.ones(n) if cap is None else np.asarray(cap, float)
    bounds = [(0.0, float(u)) for u in ub] + [(None, None)] * nw
    res = linprog(c, A_eq=A_eq, b_eq=b_eq, bounds=bounds, method="highs")
    if res.status != 0:
        return Solution(
            direction, float("nan"), np.full(n, np.nan), np.full(nw, np.nan), load,
            np.full(len(geo.dofs), np.nan), np.full(n, np.nan), res.message,
        )  # fmt: skip
    a = res.x[:n]
    w = res.x[n:]
    force = a * s * geo.fmax + (geo.fpas if passive else 0.0)
    return Solution(
        direction=direction,
        moment=float(-(e @ C @ w)),
        activation=a,
        load=w,
        load_kind=load,
        generalized_load=B @ w,
        muscle_force=force,
        status="optimal",
    )


def strength_table(
    m: mujoco.MjModel,
    meta: dict,
    options: LoadOptions = LoadOptions(),
    ref: str | np.ndarray = "c7_t1",
    qpos=None,
    hill: muscle.HillConstants = muscle.NECK_HILL,
) -> dict:
    """Maximum moment per direction and per principal axis (N m), with the LP solutions:
    ``options`` the load case (:class:`LoadOptions`), reported about ``ref`` (a name of
    :func:`reference_point` or a world point), at ``qpos`` (default ``m.qpos0``).

    Returns ``{"directions": {dir: M}, "principal": {axis: M}, "ratio_ext_flex": float,
    "solutions": {dir: Solution}, "settings": {...}}``; lateral bending and axial rotation in
    ``principal`` are the mean of left and right.
    """
    geo = geometry(m, meta, qpos=qpos, hill=hill)
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0 if qpos is None else qpos
    mujoco.mj_forward(m, d)
    refp = reference_point(meta, m, d, ref)
    sols = {name: max_moment(geo, name, options, ref_point=refp) for name, _, _ in DIRECTIONS}
    load, point, balance = options.load, options.point, options.balance
    dirs = {k: v.moment for k, v in sols.items()}
    principal = {k: float(np.mean([dirs[x] for x in v])) for k, v in PRINCIPAL.items()}
    return {
        "directions": dirs,
        "principal": principal,
        "ratio_ext_flex": (
            principal["extension"] / principal["flexion"] if principal["flexion"] > 0 else np.inf
        ),
        "solutions": sols,
        "settings": {
            "load": load,
            "ref": ref if isinstance(ref, str) else list(map(float, ref)),
            "point": point if load != "moment" else None,
            "balanced_dofs": list(geo.dofs if balance is None else balance),
            "passive": options.passive,
            "gravity": options.gravity,
        },
    }


def group_share(table: dict, geo_groups: np.ndarray, fmax: np.ndarray) -> dict:
    """Per direction: fraction of the summed muscle tension contributed by each group."""
    out = {}
    for k, sol in table["solutions"].items():
        f = sol.muscle_force
        tot = max(float(np.nansum(f)), 1e-12)
        out[k] = {g: float(np.nansum(f[geo_groups == g]) / tot) for g in np.unique(geo_groups)}
    return out


def within_sd(principal: dict, target: dict = FICE_2014) -> dict:
    """{axis: (model - mean) / SD} for the principal axes."""
    return {k: (principal[k] - target[k][0]) / target[k][1] for k in target}


def format_table(tables: dict, target: dict = FICE_2014) -> str:
    """Markdown: one column per labelled table (``{label: strength_table(...)}``) + the target."""
    labels = list(tables)
    head = "| direction | " + " | ".join(labels) + " | Fice et al. 2014 (mean +- SD) |"
    rows = [head, "|---" * (len(labels) + 2) + "|"]
    for k in PRINCIPAL:
        vals = " | ".join(f"{tables[lb]['principal'][k]:.1f}" for lb in labels)
        mu, sd = target[k]
        rows.append(f"| {k.replace('_', ' ')} | {vals} | {mu:.0f} +- {sd:.0f} |")
    ratios = " | ".join(f"{tables[lb]['ratio_ext_flex']:.2f}" for lb in labels)
    rows.append(
        f"| extension / flexion | {ratios} | {target['extension'][0] / target['flexion'][0]:.2f} |"
    )
    return "\n".join(rows)
