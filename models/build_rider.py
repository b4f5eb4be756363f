"""Generate the rider MJCF (``rider.xml``) and its muscle/joint table (``rider_meta.json``).

Run from anywhere:  ``python models/build_rider.py``  (writes next to this file).

What is built (see README.md here for the reasoning and references):

* ``vehicle``: the motorcycle proxy, slide x / slide y / slide z / hinge yaw, driven by forces
  computed in JAX (feed-forward subtree mass x prescribed acceleration + PD), so that inertial
  loads travel through the rider's body (MJX-NOTES: mocap or overwritten velocities carry none).
* ``torso``: rigid torso below T1 on the seat, with pitch and roll hinges at the seat point whose
  stiffness (in JAX) stands for the paper's pelvis/hands/feet restraints; T1 rotation is its angle.
* ``neck``: C7..C1 lumped into one body rotating about the T1..C2 levels of HYOID (its ``pitch2,
  roll2, yaw2``); ``head``: skull rotating about HYOID's C2..skull levels (``pitch1, roll1, yaw1``).
  Each hinge sits at the ratio-weighted mean of the HYOID joint centres it stands for, which gives
  the child's motion exactly to first order (HYOID distributes each independent coordinate over
  its levels with fixed linear ratios, so the levels act as one rotation about that centre).
* 72 HYOID muscles (+ multifidus from ``multifidus.csv`` when present) as spatial tendons through
  sites; muscles that jump from the torso straight to the head get a via point on the neck body
  on their neutral line, so that the line of action follows the neck's curvature.

No contacts, joint limits or equality constraints: MJX then skips its constraint solver, which
keeps reverse-mode differentiation possible (MJX-NOTES, trap 3). Passive joint properties are
applied in JAX (``mjx_rider.passive``) from the numbers written to ``rider_meta.json``.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np
from hyoid_reader import HERE, OSIM, read_hyoid, to_mj

# Which HYOID bodies go to which rigid body of ours.
LUMP = {
    "spine": "torso",
    "ribcage": "torso",
    "rscapula": "torso",
    "lscapula": "torso",
    "rclavicle": "torso",
    "lclavicle": "torso",
    "cerv7": "neck",
    "cerv6": "neck",
    "cerv5": "neck",
    "cerv4": "neck",
    "cerv3": "neck",
    "cerv2": "neck",
    "cerv1": "neck",
    "skull": "head",
    "jaw": "head",
}
ORDER = ["torso", "neck", "head"]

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
    K = sum_j k_j r_j^2 / R^2 (same for damping).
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


def build(helmet_mass: float = 0.0, with_multifidus: bool = True) -> tuple[str, dict]:
    h = read_hyoid()
    lower = [lv for lv in h.levels if lv.driver == "lower"]
    upper = [lv for lv in h.levels if lv.driver == "upper"]
    joints = {
        "neck": {a: lumped_joint(lower, a) for a in ("pitch", "roll", "yaw")},
        "head": {a: lumped_joint(upper, a) for a in ("pitch", "roll", "yaw")},
    }
    # World placement: HYOID world + offset puts the seat point at SEAT_HEIGHT over the origin.
    t1 = lower[0].center
    seat_h = t1 - np.array([0.0, 0.0, SEAT_BELOW_T1])
    offset = np.array([-seat_h[0], 0.0, SEAT_HEIGHT - seat_h[2]])
    frame = {
        "torso": seat_h + offset,
        "neck": joints["neck"]["pitch"]["pivot"] + offset,
        "head": joints["head"]["pitch"]["pivot"] + offset,
    }

    def local(body, p_world_hyoid):
        return np.asarray(p_world_hyoid) + offset - frame[body]

    muscles = list(h.muscles)
    if with_multifidus:
        muscles += read_multifidus({n: h.body_origin[n] for n in h.body_origin})

    # Muscle paths on our bodies.
    tendons, meta_muscles, excluded = [], [], []
    body_sites = {b: [] for b in ORDER}
    for m in muscles:
        path = [(LUMP[b], p) for b, p in zip(m["bodies"], m["points"])]
        spanned = {b for b, _ in path}
        if len(spanned) == 1:
            excluded.append(
                {"name": f"{m['name']}/{m['side']}", "reason": f"all points on {path[0][0]}"}
            )
            continue
        # via point on the neck for lines that jump torso -> head
        full = [path[0]]
        for (b0, p0), (b1, p1) in zip(path[:-1], path[1:]):
            if {b0, b1} == {"torso", "head"}:
                zmid = 0.5 * (frame["neck"][2] + frame["head"][2]) - offset[2]
                s = np.clip((zmid - p0[2]) / (p1[2] - p0[2]), 0.2, 0.8)
                full.append(("neck", p0 + s * (p1 - p0)))
            full.append((b1, p1))
        name = m["name"] if m["name"].endswith(f"_{m['side']}") else f"{m['name']}_{m['side']}"
        names = []
        for i, (b, p) in enumerate(full):
            sname = f"{name}_p{i}"
            body_sites[b].append(f'<site name="{sname}" pos="{_fmt(local(b, p))}"/>')
            names.append(sname)
        tendons.append(
            f'<spatial name="{name}">'
            + "".join(f'<site site="{s}"/>' for s in names)
            + "</spatial>"
        )
        meta_muscles.append(
            {
                "name": name,
                "side": m["side"],
                "group": muscle_group(m),
                "vdhorst_group": m["vdhorst_group"],
                "f0": m["f0"],
                "lopt": m["lopt"],
                "lts": m["lts"],
                "pennation": m["pennation"],
                "source": m.get("source", "HYOID (Mortensen et al. 2018)"),
            }
        )

    # Bodies: the neck collects C7..C1, the head the skull (+ helmet).
    def point_masses(names):
        return [(h.body_com[n] + offset, h.body_mass[n]) for n in names]

    neck_parts = point_masses(["cerv7", "cerv6", "cerv5", "cerv4", "cerv3", "cerv2", "cerv1"])
    skull_com = h.body_com["skull"] + offset
    skull_inertia_os = np.array([0.016622467216640176, 0.012027834454877118, 0.018125946523499817])
    scale = HEAD_MASS / h.body_mass["skull"]
    skull_inertia = scale * np.array(
        [skull_inertia_os[0], skull_inertia_os[2], skull_inertia_os[1]]
    )

    def hinges(body):
        out = []
        for a, axis in (("pitch", "0 1 0"), ("roll", "1 0 0"), ("yaw", "0 0 1")):
            pj = joints[body][a]["pivot"] + offset - frame[body]
            out.append(f'<joint name="{body}_{a}" type="hinge" axis="{axis}" pos="{_fmt(pj)}"/>')
        return "".join(out)

    g = 'contype="0" conaffinity="0"'
    neck_geoms = "".join(
        f'<geom type="sphere" size="{VERTEBRA_RADIUS}" mass="{mass:.6g}" '
        f'pos="{_fmt(p - frame["neck"])}" {g} rgba="0.9 0.85 0.7 1"/>'
        for p, mass in neck_parts
    )
    helmet = ""
    if helmet_mass > 0:
        # Helmet shell: a hollow-sphere inertia (2/3 m r^2), centre 2 cm above/behind the skull COM.
        r = 0.15
        hp = skull_com - frame["head"] + np.array([-0.01, 0.0, 0.02])
        helmet = (
            f'<body name="helmet" pos="{_fmt(hp)}"><inertial pos="0 0 0" mass="{helmet_mass}" '
            f'diaginertia="{_fmt([2 / 3 * helmet_mass * r**2] * 3)}"/>'
            f'<geom type="sphere" size="{r}" {g} rgba="0.2 0.2 0.25 0.3" mass="0"/></body>'
        )
    torso_com = np.array([0.0, 0.0, TORSO_COM_HEIGHT])
    xml = f"""<mujoco model="mjx_rider">
  <!-- Generated by models/build_rider.py from HYOID (Mortensen et al. 2018, MIT licence). -->
  <compiler angle="radian" inertiafromgeom="true" autolimits="true"/>
  <option timestep="0.001" integrator="Euler" gravity="0 0 -9.81">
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
        {"".join(body_sites["torso"])}
        <body name="neck" pos="{_fmt(frame["neck"] - frame["torso"])}">
          {hinges("neck")}
          {neck_geoms}
          {"".join(body_sites["neck"])}
          <body name="head" pos="{_fmt(frame["head"] - frame["neck"])}">
            {hinges("head")}
            <inertial pos="{_fmt(skull_com - frame["head"])}" mass="{HEAD_MASS}" diaginertia="{_fmt(skull_inertia)}"/>
            <geom type="ellipsoid" size="0.09 0.075 0.1" pos="{_fmt(skull_com - frame["head"])}" {g} mass="0" rgba="0.9 0.8 0.7 0.6"/>
            <site name="head_com" pos="{_fmt(skull_com - frame["head"])}"/>
            {"".join(body_sites["head"])}
            {helmet}
          </body>
        </body>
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
    _ = torso_com
    meta = {
        "generator": "models/build_rider.py",
        "hyoid_file": OSIM.name,
        "helmet_mass": helmet_mass,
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
    return xml, meta


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE)
    args = ap.parse_args()
    for name, helmet in (("rider", 0.0), ("rider_helmet", 1.5)):
        xml, meta = build(helmet_mass=helmet)
        (args.out / f"{name}.xml").write_text(xml)
        (args.out / f"{name}_meta.json").write_text(json.dumps(meta, indent=1) + "\n")
        print(
            f"wrote {name}.xml: {len(meta['muscles'])} muscles, excluded {meta['excluded_muscles']}"
        )


if __name__ == "__main__":
    main()
