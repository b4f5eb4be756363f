"""What-ifs of the neck's joint structure against the NBDL calibration runs (issue 10: the
model's head turns 13-14 ms before the volunteers' and its flexion peaks come early).

``head_translation.py`` shows that the passive model's head moves forward of T1 on the
volunteers' schedule but turns three times as far while doing so. Two structural changes that
could let the head translate with less rotation, each a copy of ``rider.xml`` edited in one
place, nothing fitted or adopted (``default_params()`` / ``passive_params()`` unchanged, the
calibrated passive curves, strengths and contact as they are):

* ``shear``: a slide ``head_shear`` (x of the atlas frame: forward) at the top of the head's
  joints, a linear spring and damper as MJCF joint ``stiffness`` / ``damping`` (damping ratio
  ``--zeta`` of the head's mass), applied by MuJoCo's own passive force through mjx. Scale: one
  cervical motion segment's anterior shear stiffness is ~60 N/mm (Moroney, Schultz, Miller &
  Andersson 1988, J Biomech 21(9):769), seven in series ~9 N/mm. The chin-chest contact's force
  acts on the hinges only here (its component along the slide is left out; the contact acts
  near the flexion peak, after the onset).
* ``lower hinge``: ``neck_pitch``'s axis moved down along the neck body's z, towards the
  T1-C7 joint (44 mm below: the ``t1`` site). The shipped hinge sits at the ratio-weighted mean
  of HYOID's T1-C7 ... C3-C2 centres, which gives HYOID's coupled lower-neck flexion exactly
  to first order (``models/README.md``); HYOID's coupling turns all those levels the same way,
  so it has no S-curve of its own below C2.

* ``head COM`` (``--head-com``, none by default): the head's centre of mass moved along the
  head frame's z (down for negative values; ``DX:DZ`` moves it forward by DX too), alone and
  with each lower hinge: a lever of the
  deceleration's flexing moment about the hinges. The shifts are from the shipped centre of
  mass: since 2026-12-25 the cadaver one, 64.1 mm above and 25.0 mm in front of the upper pitch
  hinge (``models/build_rider.HEAD_COM_SHIFT``); the tables of ``head_com`` and
  ``head_com_cadaver`` in ``experiments/results/nbdl_fit/`` were made from HYOID's, 65.2 / 16.8
  mm (``--head-com=0.0082:-0.0011`` there is the cadaver one).

* ``--chain v4_c1yaw`` (separately): the 9-dof chain of ``models/build_rider.CHAINS``, with two
  lower bodies (C7..C5 and C4..C2) that can bend against each other, each lower curve of
  ``calibrated.json`` split in series between them (half the angle at the same moment: k0,
  beta, k_tone and damping x 2, end-of-range and tone angles x 1/2, end damping x sqrt 2). It
  reports each set's status on the first 8 g run, where the neck sits at onset and where a world
  fails, at the time steps of ``--dt``: a probe of whether the chain runs at all, not a rating.

Reported per set and severity (means over the 10 runs): the head's rise (times to 10 / 30 deg
of pitch, the flexion peak) as ``rise_rate.py`` measures it, and when the head centre of mass
has moved 20 / 50 mm forward of T1 with the head's pitch at that moment, as
``head_translation.py`` measures it.

    python experiments/nbdl_fit/neck_structure_whatif.py [--out table.md] [--params LABEL=FILE ...]
        [--shear 1e3,10e3,100e3] [--lower=-0.022,-0.044] [--head-com=-0.02,-0.035]

Float64 on the CPU; the 8 g and 12 g calibration runs (the 15 g runs are not read).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import head_translation as ht  # noqa: E402
from rise_rate import features  # noqa: E402

from mjx_rider import chin_contact, provenance, rollout  # noqa: E402
from mjx_rider import params as rp  # noqa: E402
from mjx_rider.model import load, models_dir  # noqa: E402
from mjx_rider.validation import dynamics  # noqa: E402

HEAD_MASS = 4.5  # kg (models/README.md); for the damping ratio of the shear mode
LOWER = '<joint name="neck_pitch" type="hinge" axis="0 1 0" pos="0 0 0"/>'
UPPER = '<joint name="head_pitch"'
HEAD_COM_X = 0.0250152  # m, the head's inertial pos x in rider.xml's head frame (since 2026-12-25;
# HYOID's 0.0168152 before: models/build_rider.HEAD_COM_SHIFT)
HEAD_COM_Z = 0.0640738  # m, and its z (0.0651738 before)
HEAD_COM = f'<inertial pos="{HEAD_COM_X} 0 {HEAD_COM_Z}"'
_CONTACT = chin_contact.contact


def _contact_on_hinges(mj, dofs):
    """The chin-chest contact of ``rider.xml`` with its joint ids looked up in ``mj``
    (``chin_contact.contact`` refuses a slide on the torso-head chain; the slide adds no site or
    body, so the contact's sites and bodies are those of ``rider.xml``)."""
    c = _CONTACT(mujoco.MjModel.from_xml_path(str(models_dir() / "rider.xml")), dofs)
    return c._replace(joints=np.array([mj.joint(n).id for n in dofs]))


def _edited(folder: Path, tag: str, old: str, new: str, more=()):
    """A copy of ``rider.xml`` (and its meta) with ``old`` replaced by ``new`` (and each
    ``(old, new)`` of ``more``), each found exactly once."""
    src = models_dir() / "rider.xml"
    xml = src.read_text()
    for o, n in ((old, new), *more):
        if xml.count(o) != 1:
            raise SystemExit(f"{src}: expected {o!r} once (regenerated model?)")
        xml = xml.replace(o, n, 1)
    out = folder / f"{tag}.xml"
    out.write_text(xml)
    shutil.copy(src.with_name("rider_meta.json"), folder / f"{tag}_meta.json")
    return load(str(out))


def shear_model(folder: Path, stiffness: float, zeta: float):
    damping = 2.0 * zeta * np.sqrt(stiffness * HEAD_MASS)
    joint = (f'<joint name="head_shear" type="slide" axis="1 0 0" pos="0 0 0" '
             f'stiffness="{stiffness:.6g}" damping="{damping:.6g}"/>')
    m = _edited(folder, f"shear_{stiffness:g}", UPPER, joint + UPPER)
    return m, f"shear {stiffness / 1e3:g} N/mm, {damping:.0f} N s/m", m.qadr["head_shear"]


def _lower_edit(dz: float) -> tuple[str, str]:
    """The (old, new) edit that moves ``neck_pitch``'s axis by ``dz`` (m) along the neck's z."""
    return LOWER, LOWER.replace('pos="0 0 0"', f'pos="0 0 {dz:.6g}"')


def lower_hinge_model(folder: Path, dz: float):
    m = _edited(folder, f"lower_{dz:g}", *_lower_edit(dz))
    return m, f"lower hinge {1e3 * dz:+.0f} mm", None


def head_com_model(folder: Path, dz: float, lower: float | None = None, dx: float = 0.0):
    """The head's centre of mass ``dz`` (m) along the head frame's z and ``dx`` along its x
    (forward), with the lower pitch hinge moved by ``lower`` (m) too if given."""
    edits = [(HEAD_COM, f'<inertial pos="{HEAD_COM_X + dx:.7g} 0 {HEAD_COM_Z + dz:.7g}"')]
    label = f"head COM {1e3 * dz:+.0f} mm" if dx == 0 else \
        f"head COM {1e3 * dx:+.1f} mm forward, {1e3 * dz:+.1f} mm up"
    if lower is not None:
        edits.append(_lower_edit(lower))
        label += f", lower hinge {1e3 * lower:+.0f} mm"
    tag = (f"com_{dz:g}" if dx == 0 else f"com_{dx:g}_{dz:g}") + \
        ("" if lower is None else f"_lower_{lower:g}")
    return _edited(folder, tag, *edits[0], more=edits[1:]), label, None


def _com_shifts(text: str) -> list[tuple[float, float]]:
    """``--head-com`` entries, ``DZ`` or ``DX:DZ`` (m), comma-separated, as (dx, dz)."""
    out = []
    for item in (x for x in text.split(",") if x):
        try:
            vals = [float(v) for v in item.split(":")]
        except ValueError:
            vals = []
        if len(vals) not in (1, 2):
            raise SystemExit(f"--head-com: {item!r} is not DZ or DX:DZ (metres)")
        out.append((0.0, vals[0]) if len(vals) == 1 else (vals[0], vals[1]))
    return out


def v4_model(folder: Path, dt: float):
    """The ``v4_c1yaw`` chain (``build_rider.write``) with the series-split passive curves."""
    sys.path.insert(0, str(models_dir()))
    from build_rider import write  # models/ holds the generator; it is not a package

    meta = write(folder, "v4_c1yaw", 0.0, chain_name="v4_c1yaw")
    cal = json.loads((models_dir() / "passive_data" / "calibrated.json").read_text())
    names, P = cal["dofs"], cal["params"]
    cols = {k: [] for k in ("k0", "theta_pos", "theta_neg", "beta_pos", "beta_neg", "k_tone",
                            "theta_tone", "damping", "end_damping", "bias")}
    for dof in meta["neck_dofs"]:
        body, axis = dof.split("_")
        i = names.index(f"{'neck' if body == 'lowneck' else body}_{axis}")
        s = 0.5 if body in ("lowneck", "neck") else 1.0  # share of the lumped lower rotation
        for k, f in (("k0", 1 / s), ("theta_pos", s), ("theta_neg", s), ("beta_pos", 1 / s),
                     ("beta_neg", 1 / s), ("k_tone", 1 / s), ("theta_tone", s),
                     ("damping", 1 / s), ("end_damping", s**-0.5), ("bias", 1.0)):
            cols[k].append(P[k][i] * f)
    cols.update(m_end=P["m_end"], m_cap=P["m_cap"])
    (folder / "v4_c1yaw_passive.json").write_text(json.dumps(
        {"dofs": meta["neck_dofs"], "params": cols, "sources": "series split of calibrated.json"}))
    return load(str(folder / "v4_c1yaw.xml"), timestep=dt)


def v4_probe(runs, dts) -> list[str]:
    """Status, failing step and posture at onset of the first 8 g run on the v4 chain."""
    out_lines = []
    # the chest plane's sternohyoid point is the third site of that path on this chain (a via
    # point on the C7..C5 body comes first)
    sternum = chin_contact.STERNUM_SITES
    chin_contact.STERNUM_SITES = ("Sterno_hyoid_R_p2", "Sterno_hyoid_L_p2")
    try:
        for dt in dts:
            with tempfile.TemporaryDirectory() as tmp:
                m = v4_model(Path(tmp), dt)
                run = [r for r in dynamics.nbdl_runs(runs, m.dt) if r.severity == "8g"][:1]
                scen = dynamics.impact_scenarios(m, run, quick=True)[:1]
                sets = {"passive_params()": rp.passive_params(),
                        "default_params()": rp.default_params()}
                worlds, _ = dynamics.run_batch(m, scen, sets, record_every=1)
                for label, (w,) in worlds.items():
                    fs = int(w.fail_step)
                    n0 = round(-float(scen[0].t[0]) / m.dt)
                    k = min(n0, fs - 1) if fs >= 0 else n0
                    ang = w.out.neck_angles[k]
                    t_fail = "-" if fs < 0 else f"{(fs - n0) * m.dt * 1e3:+.0f} ms"
                    out_lines.append(
                        f"| {run[0].name} | {1e3 * dt:g} ms | {label} | "
                        f"{rollout.STATUS[int(w.status)]} | {t_fail} | "
                        + ", ".join(f"{d} {a:.1f}" for d, a in zip(m.neck_dofs, ang)
                                    if d.endswith("pitch")) + " |")
    finally:
        chin_contact.STERNUM_SITES = sternum
    return out_lines


def rows(label, model, runs, shear_q, sets=None):
    """Table lines of each parameter set (default: ``default_params()`` and
    ``passive_params()``) on ``model``."""
    sets = sets or {"default_params()": rp.default_params(),
                    "passive_params()": rp.passive_params()}
    chin_contact.contact = _contact_on_hinges if shear_q is not None else _CONTACT
    try:
        mod = ht.model_series(model, runs, sets)
    finally:
        chin_contact.contact = _CONTACT
    out = []
    for sev in ht.SEVERITIES:
        names = [r.name for r in runs if r.severity == sev]
        for set_label, ser in mod.items():
            f = np.mean([features(ser[n][0], ser[n][3]) for n in names], 0)
            _, reach = ht.summary(ser, names)
            out.append((sev, f"| {label} | {set_label} | {sev} | {1e3 * f[0]:.0f} | "
                        f"{1e3 * f[1]:.0f} | {1e3 * f[5]:.0f} | {f[6]:.1f} | "
                        + " | ".join(f"{1e3 * t:.0f} | {p:.1f}" for t, p in reach) + " |"))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--nbdl", type=Path, default=Path("experiments/data/nbdl"))
    ap.add_argument("--out", type=Path, help="also write the table (Markdown) and a .json here")
    ap.add_argument("--shear", default="1e3,10e3,100e3", help="shear stiffnesses (N/m)")
    ap.add_argument("--zeta", type=float, default=0.3, help="damping ratio of the shear mode")
    ap.add_argument("--lower", default="-0.022,-0.044",
                    help="shifts of neck_pitch's axis along the neck body's z (m)")
    ap.add_argument("--write-model", type=Path, metavar="DIR",
                    help="only write the --lower and --head-com variants' MJCF (+ meta), "
                         "each alone, into DIR, for "
                         "`FIT_MODEL=DIR/lower_<dz>.xml bash run.sh ...`")
    ap.add_argument("--head-com", default="",
                    help="shifts of the head's centre of mass, each DZ (along the head "
                         "frame's z) or DX:DZ (x forward too), metres, comma-separated; each "
                         "alone and with each --lower hinge")
    ap.add_argument("--params", nargs="+", metavar="LABEL=FILE",
                    help="parameter sets instead of default_params() and passive_params() "
                         "(a params JSON, a fit's or tune's result.json, or 'default')")
    ap.add_argument("--chain", choices=["v4_c1yaw"], help="only the 9-dof chain's probe")
    ap.add_argument("--dt", default="0.001,0.00025", help="time steps of the --chain probe (s)")
    a = ap.parse_args(argv)
    t_start = time.perf_counter()
    if a.write_model:
        a.write_model.mkdir(parents=True, exist_ok=True)
        for dz in (float(x) for x in a.lower.split(",") if x):
            m, label, _ = lower_hinge_model(a.write_model, dz)
            print(f"{m.path} ({label})")
        for dx, dz in _com_shifts(a.head_com):
            m, label, _ = head_com_model(a.write_model, dz, None, dx)
            print(f"{m.path} ({label})")
        return
    if a.chain:
        lines = v4_probe(a.nbdl, [float(x) for x in a.dt.split(",")])
        head = ("| run | dt | set | status | fails at (from onset) | pitch joints (deg) at "
                "onset, or one step before failing |")
        table = "\n".join([head, "|---|---|---|---|---|---|"] + lines)
        print(table)
        if a.out:
            a.out.parent.mkdir(parents=True, exist_ok=True)
            a.out.write_text(table + "\n")
        return
    sets = rp.load_named(a.params) if a.params else None
    base = load("rider")
    runs = dynamics.nbdl_runs(a.nbdl, base.dt)
    if any("15g" in r.name for r in runs):
        raise SystemExit("neck_structure_whatif.py reads only the 8 g and 12 g calibration runs")
    vol = ht.volunteer_series(runs)
    lines = []
    for sev in ht.SEVERITIES:
        names = [r.name for r in runs if r.severity == sev]
        f = np.mean([features(vol[n][0], vol[n][3]) for n in names], 0)
        _, reach = ht.summary(vol, names)
        lines.append((sev, f"| - | volunteers (NBDL) | {sev} | {1e3 * f[0]:.0f} | "
                      f"{1e3 * f[1]:.0f} | {1e3 * f[5]:.0f} | {f[6]:.1f} | "
                      + " | ".join(f"{1e3 * t:.0f} | {p:.1f}" for t, p in reach) + " |"))
    lines += rows("none (rider.xml)", base, runs, None, sets)
    with tempfile.TemporaryDirectory() as tmp:
        for k in (float(x) for x in a.shear.split(",") if x):
            m, label, q = shear_model(Path(tmp), k, a.zeta)
            lines += rows(label, m, runs, q, sets)
        lowers = [float(x) for x in a.lower.split(",") if x]
        for dz in lowers:
            m, label, q = lower_hinge_model(Path(tmp), dz)
            lines += rows(label, m, runs, q, sets)
        for dx, dc in _com_shifts(a.head_com):
            for low in (None, *lowers):
                m, label, q = head_com_model(Path(tmp), dc, low, dx)
                lines += rows(label, m, runs, q, sets)
    head = ("| structure | set | severity | t 10 deg (ms) | t 30 deg (ms) | peak time (ms) "
            "| peak (deg) | x 20 mm at (ms) | pitch then (deg) | x 50 mm at (ms) "
            "| pitch then (deg) |")
    table = "\n".join([head, "|" + "---|" * 11] + [s for sev in ht.SEVERITIES
                                                    for v, s in lines if v == sev])
    print(table)
    secs = time.perf_counter() - t_start
    print(f"\n(means over the 10 runs of each severity; {secs:.0f} s, float64, "
          f"{jax.devices()[0].platform})")
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(table + "\n")
        a.out.with_suffix(".json").write_text(json.dumps(provenance.json_clean({
            "argv": sys.argv, "seconds": secs, "commit": provenance.git_commit(),
            "environment": provenance.environment_info()}), indent=1) + "\n")


if __name__ == "__main__":
    main()
