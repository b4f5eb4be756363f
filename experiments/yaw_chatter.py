"""The two yaw hinges' step-to-step chatter under muscle load, and what it does to the head.

    python experiments/yaw_chatter.py [--out experiments/results/yaw_chatter]
        [--armature 0,1e-4,1e-3] [--write-model DIR]

The rider's muscles are Hill elements evaluated in JAX and applied as generalised forces each
step; their force-velocity relation acts as a damper that the Euler step treats explicitly. On
a light degree of freedom such a damper oscillates at the step's Nyquist rate (period 2 dt)
once ``c dt / I`` exceeds 2. This script measures that in every neck joint: the 1 g forward
sled step of ``identifiability.py --case one`` (0.5 s lead-in, 1 s of +1 g; the ``quick``
case's 0.3 / 0.6 s with ``--short``), recorded every step, float64, for

* the one-trial case's truth (``default_params(delay=0.03, tau_act=0.01, tau_deact=0.04,
  tau_d=0.005)``), ``default_params()`` and ``passive_params()``;
* joint armature (kg m^2) added to ``neck_yaw`` and ``atlas_yaw`` (``--armature``: 0 is the
  committed model). The MJCF is not changed; the values go into the loaded ``MjModel``.

Per run: the largest step-to-step component of each neck joint's angle, ``max_k |x_k - (x_{k-1}
+ 2 x_k + x_{k+1}) / 4|`` (deg, ``mjx_rider.metrics.period_two``; a smooth curve gives ~0, a
pure period-2 oscillation its amplitude), the head pitch's extreme, and for the truth the RMS
pitch difference (deg, on the 5 ms loss time base from sled onset) of rollouts with delays
30.25-32 ms against the 30 ms one: the tracking loss's ripple in the delay that the
identifiability fits see. ``--write-model DIR`` writes ``rider_yaw_armature.xml`` (+ meta) with
the largest ``--armature`` for ``mjx-rider validate --model``. Writes ``yaw_chatter.md`` /
``.json``. CPU: ~1-2 min.
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
try:
    import mjx_rider  # noqa: F401
except ImportError:  # not installed: run from a checkout
    sys.path.insert(0, str(HERE.parent))

YAW_DOFS = ("neck_yaw", "atlas_yaw")
DELAYS = (0.030, 0.03025, 0.0305, 0.03075, 0.031, 0.0315, 0.032)


def _parse(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(HERE / "results" / "yaw_chatter"))
    ap.add_argument("--armature", default="0,1e-4,1e-3",
                    help="comma-separated joint armature on neck_yaw and atlas_yaw (kg m^2)")
    ap.add_argument("--dofs", default=",".join(YAW_DOFS),
                    help="the joints that get --armature (default: the two yaw hinges)")
    ap.add_argument("--timestep", type=float, default=None,
                    help="the MJCF's time step replaced (s; default: its 1 ms)")
    ap.add_argument("--implicit", action="store_true",
                    help="rollout.Settings(implicit_muscles=True): the muscles' force-velocity "
                         "term implicit in the Euler step")
    ap.add_argument("--short", action="store_true", help="the quick case's 0.3 s + 0.6 s sled")
    ap.add_argument("--write-model", default=None,
                    help="folder for the MJCF with the largest --armature (for validate)")
    return ap.parse_args(argv)


def with_armature(model, armature: float, dofs=YAW_DOFS):
    """A copy of ``model`` whose MjModel has ``armature`` on the joints ``dofs``."""
    import copy
    import dataclasses

    import mujoco

    mj = copy.deepcopy(model.mj)
    for name in dofs:
        j = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, name)
        if j < 0:
            raise SystemExit(f"yaw_chatter: no joint {name!r} in {model.path}")
        mj.dof_armature[mj.jnt_dofadr[j]] = armature
    return dataclasses.replace(model, mj=mj)


def sets():
    from mjx_rider import params as rp

    truth = rp.default_params(delay=0.03, tau_act=0.01, tau_deact=0.04, tau_d=0.005)
    return {"one-case truth (delay 30 ms, tau_d 5 ms)": truth,
            "default_params()": rp.default_params(), "passive_params()": rp.passive_params()}


def measure(model, short: bool, implicit: bool = False) -> dict:
    """The rows of one model (module docstring)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from mjx_rider import metrics, rollout
    from mjx_rider.validation.dynamics import convergence_scenario

    settings = rollout.Settings(record_every=1, implicit_muscles=implicit)
    scen = convergence_scenario(model.dt, short)  # validate's step-convergence case
    mx = rollout.put_model(model)
    roll = rollout.make_rollout(model, settings)
    drive = scen.drive()
    run = jax.jit(jax.vmap(lambda p: roll(mx, p, drive)))
    out = {}
    params = sets()
    for name, p in params.items():
        res = run(jax.tree.map(lambda x: jnp.asarray(x)[None], p))
        o = res.out
        t = np.asarray(o.t[0])
        sel = t > 0.0
        na = np.asarray(o.neck_angles[0])[sel]
        pitch = np.asarray(o.head[0, :, 0])
        out[name] = {"status": rollout.STATUS[int(res.status[0])],
                     "step_component_deg": dict(zip(model.neck_dofs,
                                                    np.asarray(metrics.period_two(na)).tolist())),
                     "pitch_min_deg": float(pitch[sel].min()),
                     "pitch_max_deg": float(pitch[sel].max())}
    truth = next(iter(params.values()))
    batch = jax.tree.map(lambda x: jnp.stack([jnp.asarray(x)] * len(DELAYS)), truth)
    batch = batch._replace(delay=jnp.asarray(DELAYS))
    o = run(batch).out
    t = np.asarray(o.t[0])
    every = max(1, round(0.005 / model.dt))  # the 5 ms loss time base
    keep = (t >= -1e-9) & (np.arange(t.size) % every == 0)
    P = np.asarray(o.head[:, :, 0])[:, keep]
    rms = np.sqrt(np.mean((P - P[0]) ** 2, axis=1))
    out["delay_ripple_rms_deg"] = dict(zip([f"{d * 1e3:.2f}" for d in DELAYS], rms.tolist()))
    return out


def write_model(model, armature: float, folder: Path) -> Path:
    """``rider_yaw_armature.xml`` (+ ``_meta.json``) in ``folder``: the committed MJCF with
    ``armature`` on the two yaw hinges."""
    import re

    folder.mkdir(parents=True, exist_ok=True)
    text = Path(model.path).read_text()
    for name in YAW_DOFS:
        text, n = re.subn(rf'(<joint name="{name}" )', rf'\1armature="{armature:g}" ', text)
        if n != 1:
            raise SystemExit(f"{model.path}: joint {name!r} found {n} times, expected once")
    dst = folder / "rider_yaw_armature.xml"
    dst.write_text(text)
    shutil.copy(Path(model.path).with_name(Path(model.path).stem + "_meta.json"),
                folder / "rider_yaw_armature_meta.json")
    return dst


def report(rows: dict, armatures, dofs, elapsed: float, short: bool, dt: float) -> str:
    import jax

    lines = ["# Step-to-step chatter of the neck joints under muscle load", "",
             f"{jax.devices()[0]}, float64, {platform.node()}, {time.strftime('%Y-%m-%d')}, "
             f"{elapsed:.0f} s, dt {dt * 1e3:g} ms. 1 g forward sled step "
             f"({'0.3 s + 0.6 s' if short else '0.5 s + 1 s'}), every step recorded. "
             "Command: `python experiments/yaw_chatter.py "
             f"{' '.join(sys.argv[1:])}`.", "",
             "Period-2 content of each joint angle from sled onset, `max |x_k - (x_{k-1} + 2 x_k "
             "+ x_{k+1}) / 4|` (deg), and the head pitch's range (deg):", "",
             "| yaw armature (kg m^2) | set | status | " + " | ".join(dofs)
             + " | head pitch min / max |",
             "|---|---|---|" + "---|" * len(dofs) + "---|"]
    for a in armatures:
        for name, r in rows[a].items():
            if name == "delay_ripple_rms_deg":
                continue
            sc = r["step_component_deg"]
            lines.append(f"| {a:g} | {name} | {r['status']} | "
                         + " | ".join(f"{sc[d]:.2g}" for d in dofs)
                         + f" | {r['pitch_min_deg']:.1f} / {r['pitch_max_deg']:.1f} |")
    lines += ["", "The one-case truth's RMS head-pitch difference (deg) against its own 30 ms "
              "rollout, by delay (what the tracking loss sees of the delay; ms):", "",
              "| yaw armature | " + " | ".join(rows[armatures[0]]["delay_ripple_rms_deg"]) + " |",
              "|---|" + "---|" * len(DELAYS)]
    for a in armatures:
        lines.append(f"| {a:g} | " + " | ".join(
            f"{v:.3f}" for v in rows[a]["delay_ripple_rms_deg"].values()) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    a = _parse(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    from mjx_rider import model as M

    base = M.load("rider", timestep=a.timestep)
    armatures = [float(x) for x in a.armature.split(",") if x.strip()]
    t0 = time.perf_counter()
    rows = {}
    for arm in armatures:
        rows[arm] = measure(with_armature(base, arm, tuple(a.dofs.split(","))), a.short,
                            a.implicit)
        print(f"armature {arm:g}: done after {time.perf_counter() - t0:.0f} s", flush=True)
    elapsed = time.perf_counter() - t0
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    text = report(rows, armatures, base.neck_dofs, elapsed, a.short, base.dt)
    (out / "yaw_chatter.md").write_text(text)
    (out / "yaw_chatter.json").write_text(json.dumps(
        {"device": str(jax.devices()[0]), "elapsed_s": elapsed, "short": a.short,
         "dt": base.dt,
         "rows": {f"{k:g}": v for k, v in rows.items()}}, indent=1) + "\n")
    if a.write_model:
        print("wrote", write_model(base, max(armatures), Path(a.write_model)))
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
