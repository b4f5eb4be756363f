"""All-joint isometric strength of the rider against Fice et al. 2014, group strength scales, and
what the paper's 1.7 g sled asks of the pure flexors (issue 9, item 5).

    python experiments/strength_calibration.py [--model models/rider.xml] [--out DIR]

Native MuJoCo + SciPy (seconds). Prints Markdown tables and writes ``strength.json`` /
``strength.md`` in ``--out`` (default ``experiments/results/strength``).

* Strength: ``mjx_rider.strength`` with a pure moment on the head (every joint carries it), the
  neutral posture, tared load (no gravity, no passive muscle force), HYOID's F0 times the group
  scales. Targets: Fice, Siegmund & Blouin 2014 (Ann Biomed Eng, doi 10.1007/s10439-014-1046-0,
  abstract): 30 +- 6, 51 +- 11, 32 +- 9, 13 +- 5 N m (9 men).
* Group scales (five groups, each in [0.5, 2], Nelder-Mead on ln s): (a) the smallest change,
  sum_g ln(s_g)^2, that puts every principal direction within 0.9 SD of the volunteers; (b) for
  comparison, sum_dir z^2 + LAMBDA sum_g ln(s_g)^2 (onto the means).
* 1.7 g: the generalised force of +1.7 g forward acceleration + gravity on the neck dofs at the
  upright neutral posture (MuJoCo ``qfrc_bias`` with gravity (-1.7 g, 0, -1 g)), the moment about
  C7-T1 it means, and the activation it needs: (a) of the pure flexors alone with free
  individual activations (LP: minimise the largest activation), (b) of the pure flexor group
  at one uniform activation per joint (the paper's group channel), (c) of all muscles.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import mujoco
import numpy as np
from scipy.optimize import linprog, minimize

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mjx_rider import strength  # noqa: E402
from mjx_rider.model import GROUPS  # noqa: E402

LAMBDA = 0.5  # weight of the prior ln(s)^2 (a scale of 2 costs as much as 0.6 SD)
G = 9.80665  # m/s^2, standard gravity (mjx_rider.motion_formats.G0)


def table(m, meta, scales=None, ref="c7_t1", **kw):
    """``strength.strength_table`` with the group ``scales``; ``kw``: other ``LoadOptions``."""
    return strength.strength_table(m, meta, strength.LoadOptions(scales=scales, **kw), ref=ref)


def calibrate(m, meta, mode="within", z_max=0.9):
    """Group scales. ``within``: the smallest change (sum ln(s)^2) that puts every principal
    direction within ``z_max`` SD of Fice et al.; ``mean``: match the means (prior LAMBDA)."""

    def cost(x):
        sc = dict(zip(GROUPS, np.exp(np.clip(x, np.log(0.5), np.log(2.0)))))
        z = np.array(list(strength.within_sd(table(m, meta, sc)["principal"]).values()))
        if mode == "mean":
            return float(np.sum(z * z)) + LAMBDA * float(np.sum(x * x))
        return float(np.sum(x * x)) + 100.0 * float(np.sum(np.maximum(0.0, np.abs(z) - z_max) ** 2))

    best = minimize(
        cost,
        np.zeros(len(GROUPS)),
        method="Nelder-Mead",
        options={"xatol": 1e-4, "fatol": 1e-6, "maxiter": 1500},
    )
    sc = dict(zip(GROUPS, np.exp(np.clip(best.x, np.log(0.5), np.log(2.0)))))
    return sc, best.fun


def sled_demand(m, meta, geo, accel_g=1.7, lateral_g=0.0):
    """Generalised force of a steady vehicle acceleration (``accel_g`` forward, ``lateral_g``
    to the left, in g) with gravity on the neck dofs, and its moment about C7-T1."""
    m2 = mujoco.MjModel.from_xml_path(meta["_path"])
    # the vehicle's acceleration is an inertial load the other way: forward -> backward, a
    # left turn's centripetal acceleration -> to the right (-y)
    m2.opt.gravity[:] = [-accel_g * G, -lateral_g * G, -G]
    d2 = mujoco.MjData(m2)
    mujoco.mj_forward(m2, d2)
    tau = -np.array(d2.qfrc_bias)[geo.dof_idx]  # load on the neck dofs (N m)
    # moment about C7-T1 of the inertial + gravity forces on the head and neck bodies
    c7 = np.asarray(meta["levels"]["spine-cerv7"]["center"])
    torso = m2.body("torso").id
    mom = np.zeros(3)
    for b in range(m2.nbody):
        anc, inside = b, False
        while anc > 0:
            anc = m2.body_parentid[anc]
            if anc == torso:
                inside = True
                break
        if inside:
            mom += np.cross(d2.xipos[b] - c7, m2.body_mass[b] * m2.opt.gravity)
    return tau, mom


def flexor_need(geo, tau, groups=("flexor",), uniform=False, sel=None, rows=None):
    """Largest activation needed to balance ``tau`` (muscles of ``groups`` only, or those of the
    mask ``sel``; on every dof, or only on the dof indices ``rows``), or per-joint
    uniform-activation ratios."""
    sel = np.isin(geo.groups, groups) if sel is None else np.asarray(sel, bool)
    Gm = -(geo.arms * geo.fmax[:, None]).T  # (ndof, nmus)
    if rows is not None:
        Gm, tau = Gm[rows], np.asarray(tau)[rows]
    if uniform:
        cap = Gm[:, sel].sum(axis=1)
        return {
            k: float(-tau[i] / cap[i]) if abs(cap[i]) > 1e-9 else float("nan")
            for i, k in enumerate(geo.dofs)
            if abs(tau[i]) > 1e-6
        }
    n = len(geo.names)
    # variables: a (n), t; minimise t; G a = -tau; 0 <= a_i <= t (sel), a_i = 0 (others)
    c = np.zeros(n + 1)
    c[-1] = 1.0
    A_eq = np.hstack([Gm, np.zeros((len(Gm), 1))])
    A_ub = np.zeros((int(sel.sum()), n + 1))
    for r, i in enumerate(np.where(sel)[0]):
        A_ub[r, i] = 1.0
        A_ub[r, -1] = -1.0
    bounds = [(0.0, 1.0) if s else (0.0, 0.0) for s in sel] + [(0.0, 1.0)]
    res = linprog(
        c, A_ub=A_ub, b_ub=np.zeros(len(A_ub)), A_eq=A_eq, b_eq=-tau, bounds=bounds, method="highs"
    )
    return float(res.x[-1]) if res.status == 0 else float("nan")


def _parse(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, default=ROOT / "models/rider.xml")
    ap.add_argument("--out", type=Path, default=ROOT / "experiments/results/strength")
    return ap.parse_args(argv)


def strength_tables(m, meta, geo) -> dict:
    """The strength tables: lowest joint only, unscaled, the two calibrations' scales and
    tables, and the force loads."""
    lowest = [k for k in geo.dofs if k.split("_")[0] == geo.dofs[0].split("_")[0]]
    t_one = table(m, meta, balance=lowest)
    t0 = table(m, meta)
    sc, _cost = calibrate(m, meta, "within")
    t1 = table(m, meta, sc)
    sc_mean, _ = calibrate(m, meta, "mean")
    t2 = table(m, meta, sc_mean)
    tf = {ref: table(m, meta, load="force", ref=ref) for ref in ("c7_t1", "occipital_condyles")}
    return {"t_one": t_one, "t0": t0, "sc": sc, "t1": t1, "sc_mean": sc_mean, "t2": t2, "tf": tf}


def strength_markdown(T: dict) -> list[str]:
    """The strength section of ``strength.md`` (lines)."""
    t_one, t0, sc, t1, sc_mean, t2, tf = (
        T[k] for k in ("t_one", "t0", "sc", "t1", "sc_mean", "t2", "tf")
    )
    md = ["## All-joint isometric strength (pure moment on the head, neutral, N m)", ""]
    md.append(
        strength.format_table(
            {
                "lowest joint only": t_one,
                "all joints, HYOID F0": t0,
                "all joints, min-change scales": t1,
                "all joints, scaled to the means": t2,
            }
        )
    )
    md += [
        "",
        "Group scales (x HYOID F0), min change to within 0.9 SD: "
        + ", ".join(f"{g} {v:.2f}" for g, v in sc.items()),
        "",
        "Group scales (x HYOID F0), to the means: "
        + ", ".join(f"{g} {v:.2f}" for g, v in sc_mean.items()),
        "",
        "z = (model - mean)/SD, unscaled: "
        + ", ".join(f"{k} {v:+.2f}" for k, v in strength.within_sd(t0["principal"]).items()),
        "",
        "z, min-change scales: "
        + ", ".join(f"{k} {v:+.2f}" for k, v in strength.within_sd(t1["principal"]).items()),
        "",
        "Force at the head's centre of mass, moment about C7-T1 / the occipital condyles "
        "(sensitivity to the load model; lateral/axial force cases are ill-posed, see "
        "strength.py):",
        "",
        strength.format_table({"force, C7-T1": tf["c7_t1"], "force, OC": tf["occipital_condyles"]}),
    ]
    return md


def sled_section(m, meta, geo, sc: dict) -> tuple[list[str], dict]:
    """The +1.7 g sled's static demand on the flexors: (``strength.md`` lines, JSON)."""
    tau, mom = sled_demand(m, meta, geo)
    need_lp = flexor_need(geo, tau)
    need_uni = flexor_need(geo, tau, uniform=True)
    need_all = flexor_need(geo, tau, groups=tuple(GROUPS))
    sc_f = sc["flexor"]
    flex_only = table(m, meta, {g: (sc[g] if g == "flexor" else 0.0) for g in GROUPS})
    md = [
        "",
        "## +1.7 g sled, upright (static)",
        "",
        "- load on the neck dofs (N m, + flexion): "
        + ", ".join(f"{k} {v:+.2f}" for k, v in zip(geo.dofs, tau)),
        f"- moment of head + neck weight and inertia about C7-T1: {mom[1]:+.1f} N m "
        f"(extension); Fice flexion strength 30 +- 6 N m -> {abs(mom[1]) / 30:.0%} of the "
        f"mean, {abs(mom[1]) / 24:.0%} of mean - 1 SD",
        f"- pure flexors alone (HYOID F0), best individual activations: max activation "
        f"{need_lp:.2f}; with the group scale {sc_f:.2f}: {need_lp / sc_f:.2f}",
        "- pure flexor group at one uniform activation per joint: "
        + ", ".join(f"{k} {v:.2f}" for k, v in need_uni.items()),
        f"- all muscles, best activations: max activation {need_all:.2f}",
        f"- all-joint flexion strength of the pure flexors alone (scaled): "
        f"{flex_only['principal']['flexion']:.1f} N m",
    ]
    sled = {
        "tau": dict(zip(geo.dofs, tau.tolist())),
        "moment_c7t1": mom.tolist(),
        "flexors_lp_max_activation": need_lp,
        "flexors_uniform": need_uni,
        "all_muscles_lp_max_activation": need_all,
        "flexor_only_strength": flex_only["principal"],
    }
    return md, sled


def circle_section(m, meta, geo, sc: dict, lateral_g=0.8) -> tuple[list[str], dict]:
    """The 0.8 g circle's static demand on the left rollers (the roll PID's muscles that pull a
    head rolled to the right back: ``mjx_rider.model`` channel ``roll_left``)."""
    tau, mom = sled_demand(m, meta, geo, accel_g=0.0, lateral_g=lateral_g)
    side_l = np.array([x["side"] == "L" for x in meta["muscles"]])
    rollers = np.isin(geo.groups, ("roll_flex", "roll_ext")) & side_l
    # the group scales of the calibration (strength in mjx_rider.params: default_params)
    scale = np.array([sc.get(g, 1.0) for g in geo.groups])
    geo_s = dataclasses.replace(geo, fmax=geo.fmax * scale)
    need_lp = flexor_need(geo_s, tau, sel=rollers)
    roll_rows = [i for i, k in enumerate(geo.dofs) if k.endswith("_roll")]
    need_roll = flexor_need(geo_s, tau, sel=rollers, rows=roll_rows)
    need_uni = flexor_need(geo_s, tau, uniform=True, sel=rollers)
    need_all = flexor_need(geo_s, tau, sel=np.ones(len(geo.names), bool))
    md = [
        "",
        f"## {lateral_g:g} g circle to the left, upright (static)",
        "",
        "- load on the neck dofs (N m, + roll to the right): "
        + ", ".join(f"{k} {v:+.2f}" for k, v in zip(geo.dofs, tau)),
        f"- moment of head + neck weight and inertia about C7-T1: {mom[0]:+.1f} N m (lateral); "
        f"Fice lateral strength 32 +- 9 N m -> {abs(mom[0]) / 32:.0%} of the mean",
        f"- left rollers alone (the roll PID's `roll_left` muscles, {int(rollers.sum())} "
        f"elements, calibrated scales), best individual activations: max activation "
        f"{need_lp:.2f} on every neck dof (nan: they cannot balance it, whatever the "
        f"activation), {need_roll:.2f} on the roll dofs alone "
        f"({', '.join(geo.dofs[i] for i in roll_rows)})",
        "- left rollers at one uniform activation per joint: "
        + ", ".join(f"{k} {v:.2f}" for k, v in need_uni.items()),
        f"- all muscles, best activations: max activation {need_all:.2f}",
    ]
    out = {
        "lateral_g": lateral_g,
        "tau": dict(zip(geo.dofs, tau.tolist())),
        "moment_c7t1": mom.tolist(),
        "left_rollers_lp_max_activation": need_lp,
        "left_rollers_lp_max_activation_roll_dofs": need_roll,
        "left_rollers_uniform": need_uni,
        "all_muscles_lp_max_activation": need_all,
        "left_roller_elements": int(rollers.sum()),
    }
    return md, out


def main(argv=None):
    args = _parse(argv)
    m = mujoco.MjModel.from_xml_path(str(args.model))
    meta = json.loads(args.model.with_name(args.model.stem + "_meta.json").read_text())
    meta["_path"] = str(args.model)
    geo = strength.geometry(m, meta)
    T = strength_tables(m, meta, geo)
    md = strength_markdown(T)
    md_sled, sled = sled_section(m, meta, geo, T["sc"])
    md += md_sled
    md_circle, circle = circle_section(m, meta, geo, T["sc"])
    md += md_circle
    text = "\n".join(md)
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "strength.md").write_text(text + "\n")
    t0, t1, t2 = T["t0"], T["t1"], T["t2"]
    out = {
        "model": str(args.model.relative_to(ROOT))
        if args.model.is_relative_to(ROOT)
        else str(args.model),
        "unscaled": {k: t0[k] for k in ("directions", "principal", "ratio_ext_flex")},
        "lowest_joint_only": {
            k: T["t_one"][k] for k in ("directions", "principal", "ratio_ext_flex")
        },
        "scales": T["sc"],
        "scaled": {k: t1[k] for k in ("directions", "principal", "ratio_ext_flex")},
        "z_scaled": strength.within_sd(t1["principal"]),
        "scales_mean": T["sc_mean"],
        "scaled_mean": {k: t2[k] for k in ("directions", "principal", "ratio_ext_flex")},
        "force_load": {
            r: {k: v[k] for k in ("directions", "principal")} for r, v in T["tf"].items()
        },
        "sled_1p7g": sled,
        "circle_0p8g": circle,
    }
    (args.out / "strength.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
