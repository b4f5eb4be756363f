"""Generate the rider MJCF (``rider.xml``) and its muscle/joint table (``rider_meta.json``).

Run from anywhere:  ``python models/build_rider.py``  (writes next to this file).

What is built (see README.md here for the reasoning and references):

* ``vehicle``: the motorcycle proxy, slide x / slide y / slide z / hinge yaw, driven by forces
  computed in JAX (feed-forward subtree mass x prescribed acceleration + PD), so that inertial
  loads travel through the rider's body (MJX-NOTES: mocap or overwritten velocities carry none).
* ``torso``: rigid torso below T1 on the seat, with pitch and roll hinges at the seat point whose
  stiffness (in JAX) stands for the paper's pelvis/hands/feet restraints; T1 rotation is its angle.
* the neck as a **chain** of lumped bodies (:data:`CHAINS`; the model is :data:`ADOPTED`,
  ``c1yaw``): ``neck`` = C7..C2 with pitch/roll/yaw hinges standing for HYOID's lower
  coordinates (``pitch2, roll2, yaw2``, spread over T1-C7 ... C3-C2); ``atlas`` = C1 turning
  only in yaw, and ``head`` = skull in pitch and roll, both about HYOID's upper coordinates
  (``pitch1, roll1, yaw1``: C2-C1 and C1-skull). Each hinge sits at the ratio-weighted mean of
  the HYOID joint centres it stands for, which gives the child's motion exactly to first order
  (HYOID distributes each independent coordinate over its levels with fixed linear ratios, so
  the levels act as one rotation about that centre). The atlas turning in yaw only is the C1-C2
  motion that matters (obliquus capitis inferior and longus colli's C1 slip act on it); a
  3-dof atlas collapses flexion strength (models/README.md, *Neck resolution*).
* 72 HYOID muscles (+ multifidus from ``multifidus.csv``) as spatial tendons through sites; a
  straight segment that skips bodies of the chain gets a via point on each skipped body, on the
  segment at the mean height of that body's lower and upper joint (neutral length unchanged), so
  lines of action follow the neck's curvature. Muscles with every point on one body act on
  nothing and are left out (listed in the meta's ``excluded_muscles``).

No contacts, joint limits or equality constraints: MJX then skips its constraint solver, which
keeps reverse-mode differentiation possible (MJX-NOTES, trap 3). Passive joint properties are
applied in JAX (``mjx_rider.passive``, calibrated by ``calibrate_passive.py``).
Gravity is standard gravity, 9.80665 m/s^2 (``mjx_rider.motion_formats.G0``: the one "g").
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path
from typing import NamedTuple

import numpy as np
from hyoid_reader import HERE, OSIM, Hyoid, read_hyoid, to_mj

G0 = 9.80665  # m/s^2, standard gravity (mjx_rider.motion_formats.G0; a test keeps them equal)
TORSO_PARTS = ("spine", "ribcage", "rscapula", "lscapula", "rclavicle", "lclavicle")
AX3 = ("pitch", "roll", "yaw")
UPPER = ("cerv2-cerv1", "cerv1-skull")
# Chains of lumped bodies above the torso: (body, HYOID parts, hinge axes, HYOID levels its
# hinges stand for; None = the levels whose child vertebra is in the body).
CHAINS = {
    # C7..C1 | skull: the model before issue 9 (the head joint stood for C2-C1 and C1-skull
    # although C1 moved with the neck body: obliquus capitis inferior acted on nothing)
    "base2": (
        ("neck", ("cerv7", "cerv6", "cerv5", "cerv4", "cerv3", "cerv2", "cerv1"), AX3, None),
        ("head", ("skull", "jaw"), AX3, UPPER),
    ),
    "c1yaw": (
        ("neck", ("cerv7", "cerv6", "cerv5", "cerv4", "cerv3", "cerv2"), AX3, None),
        ("atlas", ("cerv1",), ("yaw",), UPPER),
        ("head", ("skull", "jaw"), ("pitch", "roll"), UPPER),
    ),
    "c1": (
        ("neck", ("cerv7", "cerv6", "cerv5", "cerv4", "cerv3", "cerv2"), AX3, None),
        ("atlas", ("cerv1",), AX3, None),
        ("head", ("skull", "jaw"), AX3, None),
    ),
    "mid": (
        ("lowneck", ("cerv7", "cerv6", "cerv5"), AX3, None),
        ("neck", ("cerv4", "cerv3", "cerv2", "cerv1"), AX3, None),
        ("head", ("skull", "jaw"), AX3, UPPER),
    ),
    "v4_c1yaw": (
        ("lowneck", ("cerv7", "cerv6", "cerv5"), AX3, None),
        ("neck", ("cerv4", "cerv3", "cerv2"), AX3, None),
        ("atlas", ("cerv1",), ("yaw",), UPPER),
        ("head", ("skull", "jaw"), ("pitch", "roll"), UPPER),
    ),
}
ADOPTED = "c1yaw"

# The paper's five functional groups (SCIENCE.md; van der Horst 2002) from the HYOID table's tag.
GROUP_OF_TAG = {
    "flexor": "flexor",
    "extensor": "extensor",
    "roll+flex": "roll_flex",
    "roll+ext": "roll_ext",
    "yaw": "yaw",
}
# Muscles of HYOID outside van der Horst's 16 (assigned by anatomical action; README.md).
GROUP_EXTRA = {
    "iliocostalis cervicis": "roll_ext",  # lateral flexion with extension of the cervical spine
    "rectcap_post_maj": "extensor",  # suboccipitals: head extension at C0-C2
    "rectcap_post_min": "extensor",
    "obl_cap_sup": "extensor",
    "obl_cap_inf": "yaw",  # C1-C2 axial rotation
}
GROUPS = ["flexor", "extensor", "roll_flex", "roll_ext", "yaw"]

# Rider anthropometry that HYOID does not give (README.md cites each).
HEAD_MASS = 4.5  # kg, 50th percentile male head (SCIENCE.md: 4.3-4.5 kg)
TORSO_MASS = 46.0  # kg, head-arms-trunk minus head-neck, 0.597 x 77.3 kg (Winter 2009, Table 4.1)
TORSO_COM_HEIGHT = 0.30  # m above the seat point
SEAT_BELOW_T1 = 0.55  # m, seat (pelvis restraint) below the T1-C7 joint centre
SEAT_HEIGHT = 0.80  # m, seat above the vehicle origin (ground)
VEHICLE_MASS = 250.0  # kg, touring motorcycle proxy (APROSYS touring class, order of magnitude)
VERTEBRA_RADIUS = 0.02  # m, sphere standing in for each vertebra's inertia (fixes HYOID's
# inertias, which violate the triangle inequality: Iyy 0.085 > Ixx + Izz 0.043 kg m^2)
SKULL_INERTIA_OS = (0.016622467216640176, 0.012027834454877118, 0.018125946523499817)  # HYOID
# The head's centre of mass moved from HYOID's skull's (16.8 mm in front of, 65.2 mm above the
# upper pitch hinge) to the cadaver one, 25.0 / 64.1 mm: Beier et al. 1979 (ONR report, 21
# heads: 0.8 cm in front of the auditory meatus, 3.1 cm above the Frankfort plane) with the
# OC-C2 centre of rotation of Chancey et al. 2007 (J Biomech 40:1953: 17.0 mm behind, 33.1 mm
# below the meatus). x forward, z up in the head frame (m); the inertia, the ellipsoid, the
# head_com site and a helmet's offset move with it.
HEAD_COM_SHIFT = (0.0082, 0.0, -0.0011)
AXIS_VEC = {"pitch": "0 1 0", "roll": "1 0 0", "yaw": "0 0 1"}
BONE = 'rgba="0.9 0.85 0.7 1"'


def _fmt(v) -> str:
    return " ".join(f"{x:.6g}" for x in np.atleast_1d(v))


def muscle_group(m: dict) -> str:
    tag = m["vdhorst_group"]
    for key, g in GROUP_EXTRA.items():
        if m["name"].startswith(key) or key in tag:
            return g
    inner = tag[tag.find("(") + 1 : tag.find(")")]
    if inner not in GROUP_OF_TAG:
        raise ValueError(f"muscle {m['name']}: no group for tag {tag!r}")
    return GROUP_OF_TAG[inner]


def read_multifidus(origin_mj: dict) -> list:
    path = HERE / "multifidus.csv"
    if not path.exists():
        return []
    out = []
    with open(path, newline="") as f:
        for row in csv.DictReader(ln for ln in f if not ln.startswith("#")):
            bodies = row["path_bodies"].split(">")
            pts = [
                np.array([float(x) for x in p.split()]) for p in row["path_points_xyz"].split("|")
            ]
            if len(bodies) != len(pts):
                raise ValueError(f"{path.name}: muscle {row['muscle']}: path size mismatch")
            out.append(
                {
                    "name": row["muscle"],
                    "side": row["side"],
                    "vdhorst_group": "multifidus cervicis (extensor)",
                    "f0": float(row["F0_N"]),
                    "lopt": float(row["lopt_m"]),
                    "lts": float(row["lts_m"]),
                    "pennation": float(row["pennation_rad"]),
                    "bodies": bodies,
                    # HYOID coordinates in the parent body frame -> world (body frames unrotated)
                    "points": [origin_mj[b] + to_mj(p) for b, p in zip(bodies, pts)],
                    "source": row["source"],
                }
            )
    return out


def weighted_pivot(levels, axis: str) -> tuple[np.ndarray, float]:
    r = np.array([lv.ratio[axis] for lv in levels])
    c = np.array([lv.center for lv in levels])
    return (r[:, None] * c).sum(0) / r.sum(), float(r.sum())


def lumped_joint(levels, axis: str) -> dict:
    """One hinge standing for several coupled HYOID levels.

    HYOID level j turns by r_j * theta about c_j; our hinge turns by q = R * theta, R = sum r_j,
    about c = sum r_j c_j / R. The passive energy sum_j k_j (r_j theta)^2 / 2 equals K q^2 / 2 with
    K = sum_j k_j r_j^2 / R^2 (same for damping): HYOID's bushings, kept in the meta for reference
    (the rider's passive neck is ``mjx_rider.passive``).
    """
    pivot, R = weighted_pivot(levels, axis)
    r = np.array([lv.ratio[axis] for lv in levels])
    k = np.array([lv.stiffness[axis] for lv in levels])
    d = np.array([lv.damping[axis] for lv in levels])
    lo, hi = levels[0].range[axis]
    return {
        "pivot": pivot,
        "ratio_total": R,
        "level_ratios": {lv.name: float(x / R) for lv, x in zip(levels, r)},
        "stiffness": float((k * r**2).sum() / R**2),
        "damping": float((d * r**2).sum() / R**2),
        "range": [float(lo * R), float(hi * R)],
    }


def chain_joints(h, chain) -> dict:
    """{body: {axis: lumped_joint}} for a chain (the levels each body's hinges stand for)."""
    lump = {p: b for b, parts, *_ in chain for p in parts}
    levels_of = {b: [] for b, *_ in chain}
    for lv in h.levels:
        if lv.child in lump:
            levels_of[lump[lv.child]].append(lv)
    for b, _, _, names in chain:
        if names is not None:  # explicit levels (HYOID's upper coordinates)
            levels_of[b] = [lv for lv in h.levels if lv.name in names]
    if chain[0][0] == "neck" and "cerv1" in chain[0][1]:  # base2: every lower level on the neck
        levels_of["neck"] = [lv for lv in h.levels if lv.driver == "lower"]
    return {b: {a: lumped_joint(levels_of[b], a) for a in axes} for b, _, axes, _ in chain}


def muscle_paths(muscles, lump, order, zmid):
    """Per muscle: the path on our bodies ((body, world point) pairs) with via points on every
    skipped body of the chain, or None when every point lies on one body."""
    out = []
    for m in muscles:
        path = [(lump[b], p) for b, p in zip(m["bodies"], m["points"])]
        if len({b for b, _ in path}) == 1:
            out.append(None)
            continue
        full = [path[0]]
        for (b0, p0), (b1, p1) in zip(path[:-1], path[1:]):
            i0, i1 = order.index(b0), order.index(b1)
            lo, hi = sorted((i0, i1))
            skipped = order[lo + 1 : hi]
            for sb in skipped if i0 < i1 else skipped[::-1]:
                s = np.clip((zmid[sb] - p0[2]) / (p1[2] - p0[2] + 1e-12), 0.05, 0.95)
                full.append((sb, p0 + s * (p1 - p0)))
            full.append((b1, p1))
        out.append(full)
    return out


def slack_at_neutral(m: dict, path) -> tuple[float, float]:
    """(tendon slack length, neutral fibre length / lopt) under the rule that no fibre is beyond
    its optimal length at the neutral posture: a muscle whose neutral path (the straight segments
    through its sites, via points included) would put the rigid-tendon fibre at ``l_norm > 1``
    gets the tendon slack length that makes it exactly 1; every other keeps HYOID's. HYOID's
    slack lengths belong to its own joint centres and paths; on our lumped chain levator
    scapulae (1.31), SCM (1.17), scalenus anterior (1.16) and trapezius (1.13) would be
    stretched upright and their parallel elastic element would resist every head movement from
    neutral (models/README.md, *Muscles*)."""
    pts = np.array([p for _, p in path])
    l0 = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    cos_p = np.cos(m["pennation"])
    ln = (l0 - m["lts"]) / cos_p / m["lopt"]
    return (l0 - m["lopt"] * cos_p, ln) if ln > 1.0 else (m["lts"], ln)


def _muscle_meta(m: dict, name: str, path) -> dict:
    lts, ln = slack_at_neutral(m, path)
    row = {
        "name": name,
        "side": m["side"],
        "group": muscle_group(m),
        "vdhorst_group": m["vdhorst_group"],
        "f0": m["f0"],
        "lopt": m["lopt"],
        "lts": lts,
        "pennation": m["pennation"],
        "source": m.get("source", "HYOID (Mortensen et al. 2018)"),
    }
    if lts != m["lts"]:
        row["lts_source"] = m["lts"]  # HYOID's (multifidus.csv's) value
        row["l_norm_neutral_source"] = round(ln, 4)
    return row


def _helmet(helmet_mass: float, skull_local) -> str:
    """Helmet shell: a hollow-sphere inertia (2/3 m r^2), centre 2 cm above / 1 cm behind the
    skull's centre of mass."""
    if helmet_mass <= 0:
        return ""
    r = 0.15
    hp = skull_local + np.array([-0.01, 0.0, 0.02])
    return (
        f'<body name="helmet" pos="{_fmt(hp)}"><inertial pos="0 0 0" mass="{helmet_mass}" '
        f'diaginertia="{_fmt([2 / 3 * helmet_mass * r**2] * 3)}"/>'
        f'<geom type="sphere" size="{r}" contype="0" conaffinity="0" rgba="0.2 0.2 0.25 0.3" '
        'mass="0"/></body>'
    )


NO_CONTACT = 'contype="0" conaffinity="0"'


class Layout(NamedTuple):
    """The chain's bodies placed in the world: HYOID's parts lumped into them, their joints and
    frames (HYOID world + ``offset``)."""

    chain_name: str
    chain: tuple
    h: Hyoid
    lump: dict  # HYOID body -> model body
    order: list  # model bodies, torso first
    joints: dict
    axes_of: dict
    t1: np.ndarray
    offset: np.ndarray
    frame: dict  # model body -> its frame's origin (world)
    zmid: dict  # body -> height between its joint and the next one's (HYOID world)


def _layout(chain_name: str) -> Layout:
    chain = CHAINS[chain_name]
    h = read_hyoid()
    lump = {b: "torso" for b in TORSO_PARTS}
    lump.update({p: b for b, parts, *_ in chain for p in parts})
    order = ["torso"] + [b for b, *_ in chain]
    joints = chain_joints(h, chain)
    axes_of = {b: axes for b, _, axes, _ in chain}
    # World placement: HYOID world + offset puts the seat point at SEAT_HEIGHT over the origin.
    t1 = h.levels[0].center
    seat_h = t1 - np.array([0.0, 0.0, SEAT_BELOW_T1])
    offset = np.array([-seat_h[0], 0.0, SEAT_HEIGHT - seat_h[2]])
    frame = {"torso": seat_h + offset}
    for b, *_ in chain:
        frame[b] = joints[b][axes_of[b][0]]["pivot"] + offset
    bodies = [b for b, *_ in chain]
    zj = {b: joints[b][axes_of[b][0]]["pivot"][2] for b in bodies}  # HYOID world heights
    zmid = {b: 0.5 * (zj[b] + zj[bodies[i + 1]]) for i, b in enumerate(bodies[:-1])}
    return Layout(chain_name, chain, h, lump, order, joints, axes_of, t1, offset, frame, zmid)


def _muscles(L: Layout, with_multifidus: bool):
    """(sites per body, tendons, the muscles' meta, the muscles left out)."""
    h, lump, order, zmid, offset, frame = L.h, L.lump, L.order, L.zmid, L.offset, L.frame

    def local(body, p_world_hyoid):
        return np.asarray(p_world_hyoid) + offset - frame[body]

    muscles = list(h.muscles)
    if with_multifidus:
        muscles += read_multifidus({n: h.body_origin[n] for n in h.body_origin})
    tendons, meta_muscles, excluded = [], [], []
    sites = {b: [] for b in order}
    for m, full in zip(muscles, muscle_paths(muscles, lump, order, zmid)):
        if full is None:
            on = lump[m["bodies"][0]]
            excluded.append({"name": f"{m['name']}/{m['side']}", "reason": f"all points on {on}"})
            continue
        name = m["name"] if m["name"].endswith(f"_{m['side']}") else f"{m['name']}_{m['side']}"
        names = [f"{name}_p{i}" for i in range(len(full))]
        for sname, (b, p) in zip(names, full):
            sites[b].append(f'<site name="{sname}" pos="{_fmt(local(b, p))}"/>')
        tendons.append(
            f'<spatial name="{name}">'
            + "".join(f'<site site="{s}"/>' for s in names)
            + "</spatial>"
        )
        meta_muscles.append(_muscle_meta(m, name, full))
    return sites, tendons, meta_muscles, excluded


def _bodies(L: Layout, sites: dict, helmet_mass: float) -> str:
    """The nested bodies of the chain (joints, inertias, geoms, sites, the helmet)."""
    chain, h, joints, axes_of, offset, frame = L.chain, L.h, L.joints, L.axes_of, L.offset, L.frame
    g = NO_CONTACT
    skull_com = h.body_com["skull"] + offset + np.array(HEAD_COM_SHIFT)
    si = HEAD_MASS / h.body_mass["skull"] * np.array(SKULL_INERTIA_OS)
    skull_inertia = np.array([si[0], si[2], si[1]])  # OpenSim y-up -> z-up

    def body_xml(i: int) -> str:
        b, parts, *_ = chain[i]
        parent = "torso" if i == 0 else chain[i - 1][0]
        inner = "".join(
            f'<joint name="{b}_{a}" type="hinge" axis="{AXIS_VEC[a]}" '
            f'pos="{_fmt(joints[b][a]["pivot"] + offset - frame[b])}"/>'
            for a in axes_of[b]
        )
        if b == "head":
            c = skull_com - frame[b]
            inner += (
                f'<inertial pos="{_fmt(c)}" mass="{HEAD_MASS}" diaginertia="{_fmt(skull_inertia)}"/>'
                f'<geom type="ellipsoid" size="0.09 0.075 0.1" pos="{_fmt(c)}" {g} mass="0" rgba="0.9 0.8 0.7 0.6"/>'
                f'<site name="head_com" pos="{_fmt(c)}"/>'
            )
        else:
            inner += "".join(
                f'<geom type="sphere" size="{VERTEBRA_RADIUS}" mass="{h.body_mass[v]:.6g}" '
                f'pos="{_fmt(h.body_com[v] + offset - frame[b])}" {g} {BONE}/>'
                for v in parts
            )
        inner += "".join(sites[b])
        if b == "head":
            inner += _helmet(helmet_mass, skull_com - frame[b])
        child = body_xml(i + 1) if i + 1 < len(chain) else ""
        return f'<body name="{b}" pos="{_fmt(frame[b] - frame[parent])}">{inner}{child}</body>'

    return body_xml(0)


def _mjcf(L: Layout, sites: dict, tendons: list, meta_muscles: list, body0: str) -> str:
    """The model file: vehicle, torso, the chain's bodies, tendons and motors."""
    chain_name, frame, t1, offset = L.chain_name, L.frame, L.t1, L.offset
    g = NO_CONTACT
    xml = f"""<mujoco model="mjx_rider">
  <!-- Generated by models/build_rider.py ({chain_name}) from HYOID (Mortensen et al. 2018, MIT licence). -->
  <compiler angle="radian" inertiafromgeom="true" autolimits="true"/>
  <option timestep="0.001" integrator="Euler" gravity="0 0 -{G0}">
    <flag contact="disable" constraint="disable"/>
  </option>
  <worldbody>
    <light pos="0 -2 3" dir="0 1 -1"/>
    <body name="vehicle" pos="0 0 0">
      <joint name="veh_x" type="slide" axis="1 0 0"/>
      <joint name="veh_y" type="slide" axis="0 1 0"/>
      <joint name="veh_z" type="slide" axis="0 0 1"/>
      <joint name="veh_yaw" type="hinge" axis="0 0 1"/>
      <geom type="box" size="1.1 0.2 0.25" pos="0 0 0.45" mass="{VEHICLE_MASS}" {g} rgba="0.5 0.1 0.1 0.4"/>
      <body name="torso" pos="{_fmt(frame["torso"])}">
        <joint name="t1_pitch" type="hinge" axis="0 1 0"/>
        <joint name="t1_roll" type="hinge" axis="1 0 0"/>
        <geom type="capsule" size="0.14" fromto="0 0 0.05 0 0 {2 * TORSO_COM_HEIGHT - 0.05}" mass="{TORSO_MASS}" {g} rgba="0.3 0.4 0.6 0.5"/>
        <site name="seat" pos="0 0 0"/>
        <site name="t1" pos="{_fmt(t1 + offset - frame["torso"])}"/>
        {"".join(sites["torso"])}
        {body0}
      </body>
    </body>
  </worldbody>
  <tendon>
    {chr(10).join("    " + t for t in tendons).strip()}
  </tendon>
  <actuator>
    {chr(10).join(f'    <motor name="{m["name"]}" tendon="{m["name"]}" gear="1"/>' for m in meta_muscles).strip()}
  </actuator>
</mujoco>
"""
    return xml


def _meta(L: Layout, helmet_mass: float, meta_muscles: list, excluded: list) -> dict:
    """The model's ``*_meta.json``."""
    chain_name, chain, h, joints, offset = L.chain_name, L.chain, L.h, L.joints, L.offset
    meta = {
        "generator": "models/build_rider.py",
        "chain": chain_name,
        "bodies": [[b, list(p), list(ax)] for b, p, ax, _ in chain],
        "neck_dofs": [f"{b}_{a}" for b, _, ax, _ in chain for a in ax],
        "hyoid_file": OSIM.name,
        "helmet_mass": helmet_mass,
        "gravity": G0,
        "groups": GROUPS,
        "muscles": meta_muscles,
        "excluded_muscles": excluded,
        "joints": {
            f"{b}_{a}": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in j.items()}
            for b, js in joints.items()
            for a, j in js.items()
        },
        # HYOID's intervertebral joint centres (world, neutral posture) and each level's share of
        # its driver coordinate: reference points for strength (C7-T1, occipital condyles = C1-skull)
        # and the series combination of per-level passive data (mjx_rider.strength / .passive).
        "levels": {
            lv.name: {
                "center": (lv.center + offset).tolist(),
                "driver": lv.driver,
                "ratio": {a: float(r) for a, r in lv.ratio.items()},
            }
            for lv in h.levels
        },
        "anthropometry": {
            "head_mass": HEAD_MASS,
            "torso_mass": TORSO_MASS,
            "torso_com_height": TORSO_COM_HEIGHT,
            "seat_below_t1": SEAT_BELOW_T1,
            "vehicle_mass": VEHICLE_MASS,
        },
    }
    return meta


def build(
    helmet_mass: float = 0.0, with_multifidus: bool = True, chain_name: str = ADOPTED
) -> tuple[str, dict]:
    L = _layout(chain_name)
    sites, tendons, meta_muscles, excluded = _muscles(L, with_multifidus)
    body0 = _bodies(L, sites, helmet_mass)
    xml = _mjcf(L, sites, tendons, meta_muscles, body0)
    return xml, _meta(L, helmet_mass, meta_muscles, excluded)


def write(out: Path, name: str, helmet: float, chain_name: str = ADOPTED) -> dict:
    xml, meta = build(helmet_mass=helmet, chain_name=chain_name)
    (out / f"{name}.xml").write_text(xml)
    (out / f"{name}_meta.json").write_text(json.dumps(meta, indent=1) + "\n")
    return meta


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE)
    args = ap.parse_args()
    for name, helmet in (("rider", 0.0), ("rider_helmet", 1.5)):
        meta = write(args.out, name, helmet)
        print(
            f"wrote {name}.xml: {len(meta['muscles'])} muscles, excluded {meta['excluded_muscles']}"
        )


if __name__ == "__main__":
    main()
