"""The rider model: MJCF + the static structure the JAX code needs (index maps, group masks).

Everything here is NumPy and fixed for a given MJCF ("structure is static"); what is tuned,
vmapped or differentiated lives in :class:`mjx_rider.params.RiderParams`.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

from mjx_rider import passive
from mjx_rider.csvio import InputError

GROUPS = ("flexor", "extensor", "roll_flex", "roll_ext", "yaw")
# Controller output channels; each muscle listens to one of them (or none).
CHANNELS = ("flexor", "extensor", "roll_left", "roll_right", "yaw_left", "yaw_right")
# The lumped neck dofs of the shipped models (models/build_rider.py, chain "c1yaw"): C7..C2 on
# three hinges about HYOID's lower coordinates, C1 (atlas) turning in yaw and the skull in pitch
# and roll about its upper ones. Another MJCF may have others (``RiderModel.neck_dofs``).
NECK_DOFS = ("neck_pitch", "neck_roll", "neck_yaw", "atlas_yaw", "head_pitch", "head_roll")
VEHICLE_DOFS = ("veh_x", "veh_y", "veh_z", "veh_yaw")
TORSO_DOFS = ("t1_pitch", "t1_roll")


def models_dir() -> Path:
    """Folder holding the MJCF files (``models/`` of the repository, shipped with the package)."""
    try:
        return Path(str(resources.files("mjx_rider.models")))
    except ModuleNotFoundError:  # running from a source tree that is not installed
        return Path(__file__).resolve().parents[1] / "models"


@dataclass(frozen=True, eq=False)
class RiderModel:
    """Native MuJoCo model plus static index maps. Hashable by identity (use as a static arg)."""

    mj: mujoco.MjModel
    path: Path
    meta: dict
    muscle_names: tuple
    f0: np.ndarray  # (nmus,) N
    lopt: np.ndarray  # (nmus,) m
    lts: np.ndarray  # (nmus,) m
    pennation: np.ndarray  # (nmus,) rad
    group: np.ndarray  # (nmus,) index into GROUPS
    channel: np.ndarray  # (nmus,) index into CHANNELS
    qadr: dict  # joint name -> qpos address
    vadr: dict  # joint name -> dof address
    neck_dofs: tuple  # the lumped neck dofs, torso to head (NECK_DOFS for the shipped models)
    neck_range: np.ndarray  # (ndof, 2) rad, HYOID's range of each lumped dof (calibration)
    passive: passive.PassiveParams  # calibrated passive neck per dof (NumPy; neck_dofs order)
    level_ratios: dict  # lumped joint -> {HYOID level: share of the lumped angle}
    head_body: int
    torso_body: int
    vehicle_mass: float  # kg, whole subtree carried by the vehicle's slides
    vehicle_yaw_inertia: float  # kg m^2 about the yaw hinge at neutral
    torso_inertia: np.ndarray  # (2,) kg m^2 about the t1 hinges at neutral

    @property
    def nmus(self) -> int:
        return len(self.muscle_names)

    @property
    def dt(self) -> float:
        return float(self.mj.opt.timestep)

    def group_mask(self) -> np.ndarray:
        """(5, nmus) one-hot muscle membership of GROUPS."""
        return (self.group[None, :] == np.arange(len(GROUPS))[:, None]).astype(float)

    def channel_mask(self) -> np.ndarray:
        """(6, nmus) one-hot muscle membership of CHANNELS."""
        return (self.channel[None, :] == np.arange(len(CHANNELS))[:, None]).astype(float)


def moment_arms(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    """(ntendon, nv) d ten_length / d qpos at the state in ``d`` (forward already run)."""
    if d.ten_J.size == m.ntendon * m.nv:
        return np.array(d.ten_J).reshape(m.ntendon, m.nv)
    dense = np.zeros((m.ntendon, m.nv))
    mujoco.mju_sparse2dense(dense, d.ten_J, m.ten_J_rownnz, m.ten_J_rowadr, m.ten_J_colind)
    return dense


def _passive_file(xml: Path) -> Path:
    """The calibrated passive neck of a model: ``<stem>_passive.json`` beside the MJCF if there
    is one, else ``models/passive_data/calibrated.json`` (``models/calibrate_passive.py``)."""
    own = xml.with_name(xml.stem + "_passive.json")
    return own if own.exists() else models_dir() / "passive_data" / "calibrated.json"


def _model_files(name_or_path: str) -> tuple[Path, Path]:
    """The MJCF file of ``name_or_path`` and its ``_meta.json``; ``InputError`` if either is
    missing."""
    p = Path(name_or_path)
    if p.suffix != ".xml":
        p = models_dir() / f"{name_or_path}.xml"
    if not p.exists():
        known = sorted(x.stem for x in models_dir().glob("*.xml"))
        raise InputError(f"model {name_or_path!r}: no file {p} (known models: {known})")
    meta_path = p.with_name(p.stem + "_meta.json")
    if not meta_path.exists():
        raise InputError(f"{p.name}: missing its muscle table {meta_path.name}")
    return p, meta_path


def _check_muscles(mj: mujoco.MjModel, names: tuple, p: Path, meta_path: Path) -> None:
    """Actuator and tendon ``i`` of the MJCF are muscle ``i`` of the meta file."""
    for i, n in enumerate(names):
        if mj.actuator(i).name != n or mj.tendon(i).name != n:
            raise InputError(f"{p.name}: actuator/tendon {i} is not muscle {n} of {meta_path.name}")


def _check_neck_dofs(neck_dofs: tuple, vadr: dict, p: Path, meta_path: Path) -> None:
    """The meta file's neck dofs are joints of the MJCF (and NECK_DOFS for a packaged model)."""
    if not neck_dofs or any(j not in vadr for j in neck_dofs):
        raise InputError(
            f"{meta_path.name}: 'neck_dofs' {list(neck_dofs)} must name joints of "
            f"{p.name}; regenerate both with models/build_rider.py"
        )
    if p.parent == models_dir() and neck_dofs != NECK_DOFS:
        raise InputError(
            f"{meta_path.name}: neck dofs {list(neck_dofs)} are not model.NECK_DOFS "
            f"{list(NECK_DOFS)}; regenerate with models/build_rider.py"
        )


def _channels(mus: list, arms: np.ndarray, vadr: dict, neck_dofs: tuple) -> np.ndarray:
    """The PID channel (index into CHANNELS) that drives each muscle."""
    channel = np.full(len(mus), -1)
    yaw_arm = sum(arms[:, vadr[j]] for j in neck_dofs if j.endswith("_yaw"))
    for i, m in enumerate(mus):
        g = m["group"]
        if g in ("flexor", "extensor"):
            channel[i] = CHANNELS.index(g)
        elif g in ("roll_flex", "roll_ext"):
            # anatomical side, as the paper: head rolled right (+) -> left rollers pull it back
            channel[i] = CHANNELS.index("roll_left" if m["side"] == "L" else "roll_right")
        else:
            # yaw muscles by the sign of their moment: shortening turns the head towards
            # -d(length)/d(yaw); positive yaw = to the left (paper's convention)
            channel[i] = CHANNELS.index("yaw_left" if yaw_arm[i] < 0 else "yaw_right")
    return channel


@functools.lru_cache(maxsize=8)
def load(name_or_path: str = "rider", timestep: float | None = None) -> RiderModel:
    """Load ``models/<name>.xml`` (with ``<name>_meta.json``) or an explicit MJCF path."""
    p, meta_path = _model_files(name_or_path)
    meta = json.loads(meta_path.read_text())
    mj = mujoco.MjModel.from_xml_path(str(p))
    if timestep is not None:
        if not (0 < timestep <= 0.005):
            raise InputError(f"timestep {timestep!r} s: must be in (0, 0.005]")
        mj.opt.timestep = timestep
    mus = meta["muscles"]
    names = tuple(m["name"] for m in mus)
    _check_muscles(mj, names, p, meta_path)

    qadr = {mj.joint(j).name: int(mj.jnt_qposadr[j]) for j in range(mj.njnt)}
    vadr = {mj.joint(j).name: int(mj.jnt_dofadr[j]) for j in range(mj.njnt)}

    d = mujoco.MjData(mj)
    mujoco.mj_forward(mj, d)
    arms = moment_arms(mj, d)
    group = np.array([GROUPS.index(m["group"]) for m in mus])
    neck_dofs = tuple(meta.get("neck_dofs", ()))
    _check_neck_dofs(neck_dofs, vadr, p, meta_path)
    channel = _channels(mus, arms, vadr, neck_dofs)

    M = np.zeros((mj.nv, mj.nv))
    mujoco.mj_fullM(mj, d, M)
    jm = meta["joints"]
    head = mj.body("head").id
    return RiderModel(
        mj=mj,
        path=p,
        meta=meta,
        muscle_names=names,
        f0=np.array([m["f0"] for m in mus]),
        lopt=np.array([m["lopt"] for m in mus]),
        lts=np.array([m["lts"] for m in mus]),
        pennation=np.array([m["pennation"] for m in mus]),
        group=group,
        channel=channel,
        qadr=qadr,
        vadr=vadr,
        neck_dofs=neck_dofs,
        neck_range=np.array([jm[j]["range"] for j in neck_dofs]),
        passive=passive.load_params(_passive_file(p), dofs=neck_dofs, as_numpy=True),
        level_ratios={j: jm[j]["level_ratios"] for j in neck_dofs},
        head_body=head,
        torso_body=mj.body("torso").id,
        vehicle_mass=float(mj.body_subtreemass[mj.body("vehicle").id]),
        vehicle_yaw_inertia=float(M[vadr["veh_yaw"], vadr["veh_yaw"]]),
        torso_inertia=np.array([M[vadr[j], vadr[j]] for j in TORSO_DOFS]),
    )
