"""Read the parts of the HYOID OpenSim model that the rider model is built from.

HYOID: Mortensen, Vasavada & Merryweather (2018) PLoS ONE 13(6):e0199912, MIT licence (see
``hyoid/SOURCE.md``). Only the standard library is used: this runs at model-build time.

Everything returned here is in MuJoCo's world axes (x forward, y left, z up) at the neutral
posture; OpenSim's axes are x forward, y up, z right, so ``mj = (x, -z, y)``.
"""

from __future__ import annotations

import csv
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
OSIM = HERE / "hyoid" / "Mortensen2014_rigidTorso.osim"
MUSCLE_CSV = HERE / "hyoid" / "HYOID_Mortensen2018_muscles.csv"

# OpenSim (x fwd, y up, z right) -> MuJoCo (x fwd, y left, z up).
OS2MJ = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])

# OpenSim rotation axis -> (our name, sign that makes the angle follow the paper's convention:
# pitch + = flexion (head down), roll + = to the right, yaw + = to the left).
_AXIS = {"0 0 1": ("pitch", -1.0), "1 0 0": ("roll", 1.0), "0 1 0": ("yaw", 1.0)}


def to_mj(v) -> np.ndarray:
    return OS2MJ @ np.asarray(v, dtype=float)


@dataclass(frozen=True)
class Level:
    """One intervertebral joint of HYOID (parent -> child body)."""

    name: str
    parent: str
    child: str
    center: np.ndarray  # joint centre, world, neutral posture (m)
    driver: str  # "lower" (pitch2/roll2/yaw2) or "upper" (pitch1/roll1/yaw1)
    ratio: dict  # axis name -> rotation of this level per unit of the independent coordinate
    stiffness: dict  # axis name -> bushing stiffness (N m/rad)
    damping: dict  # axis name -> bushing damping (N m s/rad)
    range: dict  # axis name -> (lo, hi) of the independent coordinate (rad, paper signs)


@dataclass(frozen=True)
class Hyoid:
    body_origin: dict  # body -> world position of its frame at neutral (m)
    body_mass: dict  # body -> kg
    body_com: dict  # body -> world position of the centre of mass (m)
    levels: list  # Level, from T1-C7 up to C1-skull
    muscles: list  # dicts from the muscle table, path points converted to world


def _vec(text: str) -> np.ndarray:
    return np.array([float(x) for x in text.split()])


def _slope(fn: ET.Element) -> float:
    """Slope of a linear OpenSim function (SimmSpline through 2 points, LinearFunction)."""
    x, y = fn.find("x"), fn.find("y")
    if x is not None and y is not None:
        xs, ys = _vec(x.text), _vec(y.text)
        slope = np.polyfit(xs, ys, 1)[0]
        if not np.allclose(np.polyval(np.polyfit(xs, ys, 1), xs), ys, atol=1e-9):
            raise ValueError(f"{OSIM.name}: function {fn.get('name')} is not linear")
        return float(slope)
    c = fn.find("coefficients")
    if c is not None:
        return float(_vec(c.text)[0])
    raise ValueError(f"{OSIM.name}: unsupported function {fn.tag}")


def _couplers(model: ET.Element) -> dict:
    """Couplers: dependent coordinate -> (independent coordinate, slope)."""
    coupler = {}
    for c in model.iter("CoordinateCouplerConstraint"):
        fn = c.find("coupled_coordinates_function")[0]
        coupler[c.find("dependent_coordinate_name").text.strip()] = (
            c.find("independent_coordinate_names").text.strip(),
            _slope(fn),
        )
    return coupler


def _bushings(model: ET.Element) -> dict:
    """(parent frame, child frame) -> (stiffness, damping) per axis name."""
    bushings = {}
    for b in model.iter("BushingForce"):
        f1 = b.find("socket_frame1").text.split("/")[-1]
        f2 = b.find("socket_frame2").text.split("/")[-1]
        k = _vec(b.find("rotational_stiffness").text)  # about OpenSim x, y, z
        d = _vec(b.find("rotational_damping").text)
        bushings[(f1, f2)] = (
            {"roll": k[0], "yaw": k[1], "pitch": k[2]},
            {"roll": d[0], "yaw": d[1], "pitch": d[2]},
        )
    return bushings


def _rotations(j: ET.Element, model: ET.Element, coupler: dict):
    """(ratio, range, driver) of a CustomJoint's rotation axes (see :class:`Level`)."""
    ratio, rng, driver = {}, {}, None
    for ta in j.find("SpatialTransform"):
        if not ta.get("name").startswith("rotation"):
            continue
        coord = (ta.find("coordinates").text or "").strip()
        axis, sign = _AXIS[" ".join(ta.find("axis").text.split())]
        fn = next(e for e in ta if e.tag not in ("coordinates", "axis"))
        s = _slope(fn)
        if coord in coupler:
            coord, s2 = coupler[coord]
            s *= s2
        ratio[axis] = s
        for c in model.iter("Coordinate"):
            if c.get("name") == coord:
                lo, hi = _vec(c.find("range").text)
                rng[axis] = tuple(sorted((sign * lo, sign * hi)))
        driver = "lower" if coord.endswith("2") else "upper"
    return ratio, rng, driver


def _chain(model: ET.Element, coupler: dict, bushings: dict) -> tuple[dict, list]:
    """Joints: the chain of body origins (OpenSim axes; all orientations are zero in this file;
    checked) and the levels."""
    origin = {"spine": np.zeros(3)}
    levels = []
    joints = [j for j in model.iter("CustomJoint") if j.get("name") != "spine"]
    for j in model.iter("WeldJoint"):
        joints.append(j)
    pending = list(joints)
    while pending:
        j = pending.pop(0)
        frames = {}
        for f in j.find("frames"):
            frames[f.get("name")] = (
                f.find("socket_parent").text.split("/")[-1],
                _vec(f.find("translation").text),
                _vec(f.find("orientation").text),
            )
        pb, pt, po = frames[j.find("socket_parent_frame").text.strip()]
        cb, ct, co = frames[j.find("socket_child_frame").text.strip()]
        if pb not in origin:
            pending.append(j)
            continue
        if np.any(po) or np.any(co):
            if j.tag == "CustomJoint":
                raise ValueError(f"{OSIM.name}: joint {j.get('name')} has a rotated frame")
        origin[cb] = origin[pb] + pt - ct
        if j.tag != "CustomJoint":
            continue
        ratio, rng, driver = _rotations(j, model, coupler)
        k, d = bushings[(pb, cb)]
        levels.append(
            Level(
                name=f"{pb}-{cb}",
                parent=pb,
                child=cb,
                center=to_mj(origin[pb] + pt),
                driver=driver,
                ratio=ratio,
                stiffness=k,
                damping=d,
                range=rng,
            )
        )
    return origin, levels


def read_hyoid() -> Hyoid:
    root = ET.parse(OSIM).getroot()
    model = root.find("Model")
    bodies = {b.get("name"): b for b in model.iter("Body")}
    mass = {n: float(b.find("mass").text) for n, b in bodies.items()}
    com_local = {n: _vec(b.find("mass_center").text) for n, b in bodies.items()}
    origin, levels = _chain(model, _couplers(model), _bushings(model))
    body_origin = {n: to_mj(p) for n, p in origin.items()}
    body_com = {n: to_mj(origin[n] + com_local[n]) for n in origin}
    return Hyoid(
        body_origin=body_origin,
        body_mass=mass,
        body_com=body_com,
        levels=levels,
        muscles=read_muscles(origin),
    )


def read_muscles(origin_os: dict) -> list:
    rows = []
    with open(MUSCLE_CSV, newline="") as f:
        lines = [ln for ln in f if not ln.startswith('"#') and not ln.startswith("#")]
    for row in csv.DictReader(lines):
        bodies = row["path_bodies"].split(">")
        pts = [_vec(p) for p in row["path_points_xyz"].split("|")]
        if len(bodies) != len(pts) or len(pts) != int(row["n_pathpoints"]):
            raise ValueError(f"{MUSCLE_CSV.name}: muscle {row['muscle']}: path size mismatch")
        world = [to_mj(origin_os[b] + p) for b, p in zip(bodies, pts)]
        rows.append(
            {
                "name": row["muscle"],
                "side": row["side"],
                "vdhorst_group": row["vdHorst16_group"],
                "f0": float(row["F0_N"]),
                "lopt": float(row["lopt_m"]),
                "lts": float(row["lts_m"]),
                "pennation": float(row["pennation_rad"]),
                "bodies": bodies,
                "points": world,
            }
        )
    return rows
