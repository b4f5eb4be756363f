"""Neck-resolution variants of the rider MJCF (prototype for issue 9; not used by the package).

``python models/build_variants.py --out DIR`` writes, per variant, ``<name>.xml`` and
``<name>_meta.json`` in the layout of ``build_rider.py`` but with any chain of lumped neck
bodies between the torso and the skull. Each body carries 3 hinges (pitch, roll, yaw) at the
ratio-weighted centre of the HYOID levels below it (as ``build_rider.lumped_joint``), so a
variant with k bodies above the torso has 3k neck dofs, named ``<body>_<axis>``.

Variants (HYOID bodies -> ours; ``base2`` is the current model's lumping):

* ``base2``: C7..C1 | skull (the current rider.xml; 6 neck dofs; as there, the head joint stands
  for HYOID's C2-C1 and C1-skull levels although C1 moves with the neck body)
* ``v3_c1``: C7..C2 | C1 | skull (atlas separate; 9 neck dofs)
* ``v3_mid``: C7..C5 | C4..C1 | skull (9 neck dofs)
* ``v3_c1yaw``: C7..C2 | C1 (yaw only, the atlanto-axial rotation) | skull (pitch, roll):
  6 neck dofs like base2, one more body
* ``v4``: C7..C5 | C4..C2 | C1 | skull (12 neck dofs)
* ``v4_c1yaw``: C7..C5 | C4..C2 | C1 (yaw) | skull (pitch, roll) (9 neck dofs)

Muscles: every HYOID/multifidus path point goes to the body of its vertebra; a muscle with all
its points on one body is dropped (reported); a straight segment that skips bodies of the chain
gets a via point on each skipped body, on the segment at the mean height of that body's lower
and upper joint (neutral length unchanged), so lines follow the curvature as in build_rider.py.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from build_rider import (
    GROUPS,
    HEAD_MASS,
    SEAT_BELOW_T1,
    SEAT_HEIGHT,
    TORSO_COM_HEIGHT,
    TORSO_MASS,
    VEHICLE_MASS,
    VERTEBRA_RADIUS,
    _fmt,
    lumped_joint,
    muscle_group,
    read_multifidus,
)
from hyoid_reader import read_hyoid

TORSO_PARTS = ("spine", "ribcage", "rscapula", "lscapula", "rclavicle", "lclavicle")
AX3 = ("pitch", "roll", "yaw")
UPPER = ("cerv2-cerv1", "cerv1-skull")
# name: tuple of (body, HYOID parts, hinge axes, HYOID levels its hinges stand for or None =
# the levels whose child vertebra is in the body)
VARIANTS = {
    "base2": (
        ("neck", ("cerv7", "cerv6", "cerv5", "cerv4", "cerv3", "cerv2", "cerv1"), AX3, None),
        ("head", ("skull", "jaw"), AX3, UPPER),
    ),
    "v3_c1": (
        ("neck", ("cerv7", "cerv6", "cerv5", "cerv4", "cerv3", "cerv2"), AX3, None),
        ("atlas", ("cerv1",), AX3, None),
        ("head", ("skull", "jaw"), AX3, None),
    ),
    "v3_c1yaw": (
        ("neck", ("cerv7", "cerv6", "cerv5", "cerv4", "cerv3", "cerv2"), AX3, None),
        ("atlas", ("cerv1",), ("yaw",), UPPER),
        ("head", ("skull", "jaw"), ("pitch", "roll"), UPPER),
    ),
    "v3_mid": (
        ("lowneck", ("cerv7", "cerv6", "cerv5"), AX3, None),
        ("neck", ("cerv4", "cerv3", "cerv2", "cerv1"), AX3, None),
        ("head", ("skull", "jaw"), AX3, UPPER),
    ),
    "v4": (
        ("lowneck", ("cerv7", "cerv6", "cerv5"), AX3, None),
        ("neck", ("cerv4", "cerv3", "cerv2"), AX3, None),
        ("atlas", ("cerv1",), AX3, None),
        ("head", ("skull", "jaw"), AX3, None),
    ),
    "v4_c1yaw": (
        ("lowneck", ("cerv7", "cerv6", "cerv5"), AX3, None),
        ("neck", ("cerv4", "cerv3", "cerv2"), AX3, None),
        ("atlas", ("cerv1",), ("yaw",), UPPER),
        ("head", ("skull", "jaw"), ("pitch", "roll"), UPPER),
    ),
}


def build_variant(name: str, with_multifidus: bool = True) -> tuple[str, dict]:
    chain = VARIANTS[name]
    h = read_hyoid()
    lump = {b: "torso" for b in TORSO_PARTS}
    for body, parts, *_ in chain:
        for part in parts:
            lump[part] = body
    order = ["torso"] + [b for b, *_ in chain]
    # levels below each body: those whose child HYOID body is the body's lowest vertebra ...
    # up to the level below the next body
    levels_of = {b: [] for b, *_ in chain}
    for lv in h.levels:
        levels_of[lump[lv.child]].append(lv)
    for b, _, _, names in chain:
        if names is not None:  # explicit levels (base2's head: HYOID's upper coordinates)
            levels_of[b] = [lv for lv in h.levels if lv.name in names]
    if name == "base2":  # as build_rider.py: the lower driver's levels all on the neck
        levels_of["neck"] = [lv for lv in h.levels if lv.driver == "lower"]
    axes_of = {b: ax for b, _, ax, _ in chain}
    joints = {b: {a: lumped_joint(levels_of[b], a) for a in axes_of[b]} for b, *_ in chain}
    t1 = h.levels[0].center
    seat_h = t1 - np.array([0.0, 0.0, SEAT_BELOW_T1])
    offset = np.array([-seat_h[0], 0.0, SEAT_HEIGHT - seat_h[2]])
    frame = {"torso": seat_h + offset}
    for b, *_ in chain:
        frame[b] = joints[b][axes_of[b][0]]["pivot"] + offset

    def local(body, p):
        return np.asarray(p) + offset - frame[body]

    # mean height (HYOID coordinates) of each body's lower and upper joint, for via points
    zj = {b: joints[b][axes_of[b][0]]["pivot"][2] for b, *_ in chain}
    bodies = [b for b, *_ in chain]
    zmid = {}
    for i, b in enumerate(bodies[:-1]):
        zmid[b] = 0.5 * (zj[b] + zj[bodies[i + 1]])

    muscles = list(h.muscles)
    if with_multifidus:
        muscles += read_multifidus({n: h.body_origin[n] for n in h.body_origin})
    tendons, meta_muscles, excluded = [], [], []
    sites = {b: [] for b in order}
    for m in muscles:
        path = [(lump[b], p) for b, p in zip(m["bodies"], m["points"])]
        if len({b for b, _ in path}) == 1:
            excluded.append({"name": f"{m['name']}/{m['side']}", "reason": f"all on {path[0][0]}"})
            continue
        full = [path[0]]
        for (b0, p0), (b1, p1) in zip(path[:-1], path[1:]):
            i0, i1 = order.index(b0), order.index(b1)
            lo, hi = sorted((i0, i1))
            skipped = order[lo + 1 : hi]
            if i0 > i1:
                skipped = skipped[::-1]
            for sb in skipped:
                if sb not in zmid:
                    continue
                s = np.clip((zmid[sb] - p0[2]) / (p1[2] - p0[2] + 1e-12), 0.05, 0.95)
                full.append((sb, p0 + s * (p1 - p0)))
            full.append((b1, p1))
        nm = m["name"] if m["name"].endswith(f"_{m['side']}") else f"{m['name']}_{m['side']}"
        names = []
        for i, (b, p) in enumerate(full):
            sname = f"{nm}_p{i}"
            sites[b].append(f'<site name="{sname}" pos="{_fmt(local(b, p))}"/>')
            names.append(sname)
        tendons.append(
            f'<spatial name="{nm}">' + "".join(f'<site site="{s}"/>' for s in names) + "</spatial>"
        )
        meta_muscles.append(
            {
                "name": nm,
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

    g = 'contype="0" conaffinity="0"'
    skull_com = h.body_com["skull"] + offset
    inert = np.array([0.016622467216640176, 0.018125946523499817, 0.012027834454877118])
    skull_inertia = HEAD_MASS / h.body_mass["skull"] * inert

    def hinges(body):
        out = []
        for a, axis in (("pitch", "0 1 0"), ("roll", "1 0 0"), ("yaw", "0 0 1")):
            if a not in joints[body]:
                continue
            pj = joints[body][a]["pivot"] + offset - frame[body]
            out.append(f'<joint name="{body}_{a}" type="hinge" axis="{axis}" pos="{_fmt(pj)}"/>')
        return "".join(out)

    def body_xml(i):
        b, parts, *_ = chain[i]
        parent = "torso" if i == 0 else chain[i - 1][0]
        pos = frame[b] - frame[parent]
        inner = hinges(b)
        if b == "head":
            inner += (
                f'<inertial pos="{_fmt(skull_com - frame[b])}" mass="{HEAD_MASS}" '
                f'diaginertia="{_fmt(skull_inertia)}"/>'
                f'<site name="head_com" pos="{_fmt(skull_com - frame[b])}"/>'
            )
        else:
            inner += "".join(
                f'<geom type="sphere" size="{VERTEBRA_RADIUS}" mass="{h.body_mass[v]:.6g}" '
                f'pos="{_fmt(h.body_com[v] + offset - frame[b])}" {g}/>'
                for v in parts
            )
        inner += "".join(sites[b])
        child = body_xml(i + 1) if i + 1 < len(chain) else ""
        return f'<body name="{b}" pos="{_fmt(pos)}">{inner}{child}</body>'

    xml = f"""<mujoco model="mjx_rider_{name}">
  <compiler angle="radian" inertiafromgeom="true" autolimits="true"/>
  <option timestep="0.001" integrator="Euler" gravity="0 0 -9.81">
    <flag contact="disable" constraint="disable"/>
  </option>
  <worldbody>
    <body name="vehicle" pos="0 0 0">
      <joint name="veh_x" type="slide" axis="1 0 0"/><joint name="veh_y" type="slide" axis="0 1 0"/>
      <joint name="veh_z" type="slide" axis="0 0 1"/><joint name="veh_yaw" type="hinge" axis="0 0 1"/>
      <geom type="box" size="1.1 0.2 0.25" pos="0 0 0.45" mass="{VEHICLE_MASS}" {g}/>
      <body name="torso" pos="{_fmt(frame["torso"])}">
        <joint name="t1_pitch" type="hinge" axis="0 1 0"/><joint name="t1_roll" type="hinge" axis="1 0 0"/>
        <geom type="capsule" size="0.14" fromto="0 0 0.05 0 0 {2 * TORSO_COM_HEIGHT - 0.05}" mass="{TORSO_MASS}" {g}/>
        <site name="t1" pos="{_fmt(t1 + offset - frame["torso"])}"/>
        {"".join(sites["torso"])}
        {body_xml(0)}
      </body>
    </body>
  </worldbody>
  <tendon>{"".join(tendons)}</tendon>
  <actuator>{"".join(f'<motor name="{m["name"]}" tendon="{m["name"]}" gear="1"/>' for m in meta_muscles)}</actuator>
</mujoco>
"""
    meta = {
        "generator": f"models/build_variants.py {name}",
        "variant": name,
        "chain": [[b, list(p), list(ax)] for b, p, ax, _ in chain],
        "groups": GROUPS,
        "muscles": meta_muscles,
        "excluded_muscles": excluded,
        "neck_dofs": [f"{b}_{a}" for b, _, ax, _ in chain for a in ax],
        "joints": {
            f"{b}_{a}": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in j.items()}
            for b, js in joints.items()
            for a, j in js.items()
        },
        "levels": {
            lv.name: {
                "center": (lv.center + offset).tolist(),
                "driver": lv.driver,
                "ratio": {a: float(r) for a, r in lv.ratio.items()},
            }
            for lv in h.levels
        },
    }
    return xml, meta


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for name in args.variants.split(","):
        xml, meta = build_variant(name)
        (args.out / f"{name}.xml").write_text(xml)
        (args.out / f"{name}_meta.json").write_text(json.dumps(meta, indent=1) + "\n")
        print(
            f"{name}: {len(meta['neck_dofs'])} neck dofs, {len(meta['muscles'])} muscles, "
            f"dropped {[x['name'] for x in meta['excluded_muscles']]}"
        )


if __name__ == "__main__":
    main()
