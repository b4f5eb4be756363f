"""The calibration cases that need no rollout (native MuJoCo + SciPy): all-joint isometric
strength, passive ranges of motion and the passive head's response to trunk rotation.

Each function returns the numbers a row of the validation table shows, plus what its figure
draws; the ratings against the published targets are in :mod:`mjx_rider.validation.cases`.
"""

from __future__ import annotations

import numpy as np

from mjx_rider import passive_statics as ps
from mjx_rider import plant, strength
from mjx_rider.model import GROUPS, RiderModel
from mjx_rider.params import RiderParams

AXIS_DIRECTIONS = {"flexion_extension": ("flexion", "extension"),
                   "lateral": ("lateral_right", "lateral_left"),
                   "axial": ("axial_left", "axial_right")}


def passive_of(model: RiderModel, p: RiderParams):
    """The passive neck of ``p`` (``plant.neck_passive``) as float64 JAX arrays."""
    import jax
    import jax.numpy as jnp

    pp = plant.neck_passive(plant.structure(model), p)
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float64), pp)


def strength_cases(model: RiderModel, p: RiderParams) -> dict:
    """All-joint maximum isometric moments (N m) with ``p``'s group strengths: a pure moment on
    the head (the rated one: every joint carries it, independent of the reference point) and
    a force at the head's centre of mass reported about C7-T1 and about the occipital condyles
    (Fice et al.'s load point and reference could not be read: shown beside, not rated)."""
    scales = dict(zip(GROUPS, np.asarray(p.strength, float).tolist()))
    meta = model.meta
    moment = strength.LoadOptions("moment", scales=scales)
    force = strength.LoadOptions("force", scales=scales)
    out = {"moment": strength.strength_table(model.mj, meta, moment)}
    for ref in ("c7_t1", "occipital_condyles"):
        out[f"force_{ref}"] = strength.strength_table(model.mj, meta, force, ref=ref)
    return {k: {"principal": v["principal"], "directions": v["directions"],
                "ratio_ext_flex": v["ratio_ext_flex"]} for k, v in out.items()}


def rom_cases(model: RiderModel, p: RiderParams, m_rom: float, steps: int = 40) -> dict:
    """Passive ranges of motion (deg, full arcs) at the whole-neck moment ``m_rom`` (N m) and
    the moment-angle paths (``passive_statics.rom``)."""
    neck = ps.Neck.from_model(model.mj, model.meta, model.neck_dofs)
    r = ps.rom(neck, passive_of(model, p), m_rom, steps=steps)
    paths = {}
    for axis, (pos, neg) in AXIS_DIRECTIONS.items():
        comp = ("flexion_extension", "lateral", "axial").index(axis)
        for name, sign in ((pos, 1.0), (neg, -1.0)):
            pts = r[f"{name}_path"]
            paths[name] = ([float(x["angles"][comp]) for x in pts],
                           [sign * x["M"] for x in pts])
    return {
        "arcs": {k: float(r[f"{k}_arc"]) for k in AXIS_DIRECTIONS},
        "sides": {k: float(r[k]) for d in AXIS_DIRECTIONS.values() for k in d},
        "converged": bool(r["converged"]),
        "paths": paths,
    }


def yaw_response_cases(model: RiderModel, p: RiderParams, t_end: float = 2.0) -> dict:
    """The passive head's response to trunk yaw (linearised about its rest posture with
    gravity): frequency response peak (Hz, dB), the yaw mode's frequency and damping ratio,
    and a native-MuJoCo release of the head from a 1 deg displacement along that mode
    (torso locked) with its first undershoot ratio."""
    neck = ps.Neck.from_model(model.mj, model.meta, model.neck_dofs)
    pp = passive_of(model, p)
    q_rest, ok = ps.rest_posture(neck, pp)
    f_pk, db_pk = ps.response_peak(neck, pp, q_rest)
    freqs = np.geomspace(0.2, 10.0, 200)
    gain = np.abs(ps.base_yaw_response(neck, pp, q_rest, freqs))
    modes, _, _ = ps.linear_modes(neck, pp, q_rest)
    yaw = [i for i, d in enumerate(neck.dofs) if d.endswith("_yaw")]
    mode = max(modes, key=lambda md: md["shape"][yaw].sum() / md["shape"].sum())
    shape = np.real(mode["vector"])
    t, q = ps.step_response(neck, pp, q_rest, np.deg2rad(1.0) * shape, t_end=t_end)
    head_yaw = np.rad2deg(q[:, yaw].sum(1) - q_rest[yaw].sum())  # head yaw re the trunk
    x0 = float(np.rad2deg(shape[yaw].sum()))
    return {
        "rest_converged": bool(ok),
        "peak_hz": f_pk,
        "peak_db": db_pk,
        "freqs": freqs.tolist(),
        "gain_db": (20 * np.log10(gain)).tolist(),
        "mode_hz": float(mode["freq_hz"]),
        "mode_zeta": float(mode["zeta"]),
        "release_t": t.tolist(),
        "release_yaw_deg": head_yaw.tolist(),
        "release_x0_deg": x0,
        "undershoot_ratio": float(-head_yaw.min() / head_yaw[0]) if head_yaw[0] else np.nan,
    }


def second_order_release(t, x0: float, fn: float, zeta: float) -> np.ndarray:
    """``x(t)`` of ``x'' + 2 zeta wn x' + wn^2 x = 0`` released from ``x0`` at rest."""
    wn = 2 * np.pi * fn
    wd = wn * np.sqrt(1 - zeta**2)
    t = np.asarray(t, float)
    return x0 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2)
                                          * np.sin(wd * t))
