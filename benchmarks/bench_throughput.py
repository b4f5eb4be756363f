"""Throughput of the full rider model in one run on one device: forward world-steps/s and
gradients/s against batch size, compile apart from run, peak device memory, beside the baseline
a user would otherwise use (native MuJoCo stepping the same MJCF on all CPU cores of the host).

    python benchmarks/bench_throughput.py [--batches 1,256,4096,16384,65536]
        [--grad-batches 1,64,256,1024] [--paper 10000] [--horizon 2.0] [--out DIR]
        [--before 4096] [--variants mjx,kinematics,armature] [--devices 1]

Rows (appended to ``<out>/throughput.md`` and ``<out>/throughput.csv``; plots
``throughput_forward.png`` / ``throughput_gradient.png``):

* ``forward``: N random PID gain sets on the sled (``--horizon`` s after a 0.2 s lead-in), one
  compiled call of the batch layer (``mjx_rider.batch``, vmap mode), a lean per-world reduce
  (peak tilt); compile s (ahead-of-time, apart), run s (the second call), world-steps/s.
* ``gradient``: ``value_and_grad`` of a tracking loss (RMS of head pitch against a recorded
  trajectory, over the same window) for N parameter sets in one call
  (``Evaluator.value_and_grad_batch``, ``Settings(checkpoint=True)``); gradients/s. The kind
  names how the traced reverse pass came (``mjx_rider.aot``): ``loaded`` from the cache
  directory's saved export, ``exported`` (traced now and saved) or ``jit``.
* ``paper``: ``--paper`` parameter sets x the 4 paper scenarios (sled, circle, braking 0.2 /
  0.4 g at the model's step, padded to the longest), wall time compile included (the issue's
  60 s mark), once per ``--paper-seconds`` length: 8 s (the issue's; lead-in counted) and 0,
  the whole scenarios (9 s).
* ``forward (before: V)``: with ``--before N,...``, the forward row again for each code state
  ``V`` of ``--variants`` (``VARIANTS``: the step before each change of
  ``mjx_rider.kinematics``, cumulative, ``mjx`` being MJX's own stages): the before/after rows
  of those changes on the same device in the same run.
* ``native``: MuJoCo's C stepping (``native_rate.py``: ``mujoco.rollout``, one ``MjData`` per
  thread; one core, then all host cores) of the same MJCF, **physics only**: zero controls, so
  no controller, muscle or passive forces are computed in the loop (those live in JAX); steps/s
  over the same horizon.

``--devices K`` spreads every row's batch over the first K local devices (the batch layer's
sharded chunks; the batched gradient's sets): run it with 1 and then 2 on a 2-GPU machine for
issue 12's scaling rows (the kind says ``[K devices]``; the device and card columns name the
first). Every row names the device, card, versions, batch, horizon, dt and the command.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import datetime
import signal
import sys
import time
import types
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjx_rider import metrics, rollout
from mjx_rider import model as M
from mjx_rider import params as rp
from mjx_rider import scenarios as sc
from mjx_rider.batch import make_batch
from mjx_rider.cli import setup_jax

sys.path.insert(0, str(Path(__file__).resolve().parent))
from native_rate import native  # the baseline, shared with the sensitivity study

HERE = Path(__file__).resolve().parent


def random_params(n: int, seed: int):
    """The random PID gain sets of bench_rollout.py (same distribution)."""
    from bench_rollout import random_params as draw

    return draw(n, seed)

FIELDS = ("kind", "device", "card", "batch", "worlds", "steps", "dt", "compile_s", "first_s",
          "run_s", "rate", "unit", "peak_mem_gb", "status_ok", "jax", "mujoco", "date", "command")
SHOWN = 14  # the columns of the Markdown table


def _device_row(device) -> dict:
    import importlib.metadata as md

    return {"device": device.platform, "card": device.device_kind, "jax": jax.__version__,
            "mujoco": md.version("mujoco"), "date": datetime.date.today().isoformat(),
            "command": "python " + " ".join(sys.argv)}


def _peak_gb(device) -> float | None:
    try:
        stats = device.memory_stats() or {}
    except Exception:
        return None
    b = stats.get("peak_bytes_in_use")
    return None if b is None else round(b / 1e9, 2)


def _lean(batch):
    def peak(m, out, status, aux):
        return metrics.peak_tilt(out, metrics.window(out, 0.0, batch.infos[m].t0))

    return peak


# the code states before each change of mjx_rider.kinematics, cumulative (--variants)
VARIANTS = {
    "mjx": "mjx's own fwd_position / fwd_velocity / kinematics (before 2026-12-22)",
    "kinematics": "+ body frames once per body; mjx's tendon stage and armature terms",
    "armature": "+ no zero tendon-armature terms; mjx's tendon stage and xfrc_applied sum",
    "passive": "+ site tendons, no xfrc_applied sum (4be53a8's algorithm, with today's segment "
               "order and padding); mjx's passive forces, actuation, Cholesky and Euler",
    "solve": "+ no zero passive forces, plain tendon motors; mjx's Cholesky and Euler",
    "jacobian": "+ the Cholesky written out, the plain Euler advance; the tendon Jacobian "
                "ten_J formed and multiplied (3331f15 to ad63951)",
    "points": "today's step with the point-force tendon route forced on (no ten_J; "
              "kinematics.plan's default on a CPU backend before 2026-12-24d)",
    "nochin": "today's step without the chin-chest contact's force (before 2026-12-23; "
              "mjx_rider.chin_contact not evaluated)",
    "quatframes": "the step of c6e4bdd: the frames through mjx's quaternion helpers (before "
                  "0c8f852), mjx's com_pos / com_vel / local_to_global / rne / _advance "
                  "(before 5d2f6f2 and the commits after it) and the solve's derivative by "
                  "autodiff (before 8628957)",
    "explicit": "today's step with the muscles explicit in the Euler step "
                "(rollout.Settings(implicit_muscles=False): the default before 2026-12-24c)",
    "fulljac": "today's step with the whole tendon Jacobian ten_J formed on the Jacobian route "
               "(kinematics.plan(compact_jacobian=False): before 2026-12-24d; change 8)",
    "gathersum": "today's step with the compact Jacobian's moments summed into tendons by a "
                 "static gather (kinematics.Plan.ten_mov) instead of reshapes of grouped "
                 "segments (the first form of change 8, 2026-12-24d)",
    "qaccbarrier": "a candidate, not adopted: qacc materialised (an optimization barrier) "
                   "before the Euler advance, so its fusion does not recompute the solve",
    "cholgrad": "today's step with the Cholesky solve's derivative by autodiff of the "
                "written-out factor (before 2026-12-24b: no closed-form JVP; the forward "
                "program is the same)",
    "noboost": "today's step without the reflex boost's state series (control.boost_series "
               "read as zeros: the step before ad3bc17 but for the boost's multiply)",
    "inloop": "today's step with what the parameters fix for every step (the passive curves, "
              "the carried inertias, the inertial frames and subtree masses: rollout.Invariants) "
              "worked out in the step, not once before the loop (before 2026-12-25c)",
    "untied": "today's step with the step loops' carry not tied to the parameters "
              "(rollout._tied, 2026-12-25: the scans' batching and JVP fixed points transform "
              "the step's jaxpr twice without it; the same numbers, a longer trace)",
}
# mjx's, as before
_OLD = dict(lean_passive=False, lean_actuation=False, lean_solve=False, lean_jacobian=False,
            compact_jacobian=False)


def _gather_jacobian_t(d, pl):
    """``kinematics.compact_jacobian_t`` in its first form (the ``gathersum`` state): the
    moving segments in segment order, summed into tendons by a static padded gather."""
    from mjx_rider import kinematics as K

    moment = K.moving_moments(d, pl, pl.mov_seg)
    return jnp.sum(moment[:, pl.ten_mov] * jnp.asarray(pl.ten_mov_pad, moment.dtype), axis=-1)


def _autodiff_solve(a, b):
    """``kinematics.chol_solve`` before 8628957: the written-out solve, differentiated by
    autodiff through its factor (no closed-form derivative)."""
    from mjx_rider import kinematics as K

    return K._factor_solve(*K._lower_factor(a), b)


def _quaternion_frames(m, qpos):
    """``mjx_rider.kinematics._frames`` as it was before 0c8f852: each body's frame through
    ``mjx``'s quaternion helpers, the matrix from the quaternion (the ``quatframes`` state)."""
    from mujoco.mjx._src import math

    from mjx_rider import kinematics as K

    parent = K._static(m.body_parentid)
    jadr, jnum = K._static(m.body_jntadr), K._static(m.body_jntnum)
    jtype, qadr = K._static(m.jnt_type), K._static(m.jnt_qposadr)
    pos, quat = [m.body_pos[0]], [m.body_quat[0]]
    anchors, axes = [None] * len(jtype), [None] * len(jtype)
    for b in range(1, len(parent)):
        p, q = pos[parent[b]], quat[parent[b]]
        x = p + math.rotate(m.body_pos[b], q)
        r = math.quat_mul(q, m.body_quat[b])
        for j in range(jadr[b], jadr[b] + jnum[b]):
            anchor = math.rotate(m.jnt_pos[j], r) + x
            axis = math.rotate(m.jnt_axis[j], r)
            angle = qpos[qadr[j]] - m.qpos0[qadr[j]]
            if jtype[j] == K._HINGE:
                r = math.quat_mul(r, math.axis_angle_to_quat(m.jnt_axis[j], angle))
                x = anchor - math.rotate(m.jnt_pos[j], r)
            else:
                x = x + axis * angle
            anchors[j], axes[j] = anchor, axis
        x, r = jax.lax.optimization_barrier((x, r))
        pos.append(x)
        quat.append(r)
    xquat = jnp.stack(quat)
    return jnp.stack(pos), xquat, jax.vmap(math.quat_to_mat)(xquat), anchors, axes


def _quaternion_kinematics(m, d, inv=None):
    """``mjx_rider.kinematics.kinematics`` as it was at c6e4bdd: :func:`_quaternion_frames`,
    then sites, geoms and inertial frames through ``support.local_to_global``."""
    from mujoco.mjx._src import support

    from mjx_rider import kinematics as K

    with jax.named_scope("kinematics"):
        xpos, xquat, xmat, anchors, axes = _quaternion_frames(m, d.qpos)
        empty = jnp.zeros((0, 3), xpos.dtype)
        to_global = jax.vmap(support.local_to_global)
        xipos, ximat = to_global(xpos, xquat, m.body_ipos, m.body_iquat)
        d = d.replace(xanchor=jnp.stack(anchors) if anchors else empty,
                      xaxis=jnp.stack(axes) if axes else empty, xpos=xpos, xquat=xquat,
                      xmat=xmat, xipos=xipos, ximat=ximat)
        if m.ngeom:
            gb = K._static(m.geom_bodyid)
            gx, gm = to_global(xpos[gb], xquat[gb], m.geom_pos, m.geom_quat)
            d = d.replace(geom_xpos=gx, geom_xmat=gm)
        if m.nsite:
            sb = K._static(m.site_bodyid)
            sx, sm = to_global(xpos[sb], xquat[sb], m.site_pos, m.site_quat)
            d = d.replace(site_xpos=sx, site_xmat=sm)
        return d


@contextlib.contextmanager
def variant(name: str):
    """The step as it was before the changes after ``name`` (``VARIANTS``); ``a+b``: both
    states at once (candidates)."""
    import functools

    from mujoco import mjx

    from mjx_rider import chin_contact
    from mjx_rider import kinematics as K

    if "+" in name:
        with contextlib.ExitStack() as stack:
            for part in name.split("+"):
                stack.enter_context(variant(part))
            yield
        return
    if name == "gathersum":
        saved_jt = K.compact_jacobian_t
        K.compact_jacobian_t = _gather_jacobian_t
        try:
            yield
        finally:
            K.compact_jacobian_t = saved_jt
        return
    if name == "qaccbarrier":
        saved_euler = K.euler
        K.euler = lambda m, d, pl: saved_euler(
            m, d.replace(qacc=jax.lax.optimization_barrier(d.qacc)), pl)
        try:
            yield
        finally:
            K.euler = saved_euler
        return
    if name == "quatframes":  # c6e4bdd's step: the frames through mjx's quaternion helpers,
        # mjx's com_pos / com_vel / rne / _advance, the solve's derivative by autodiff
        from mujoco.mjx._src import forward, smooth

        names = ("kinematics", "com_pos", "com_vel", "rne", "chol_solve", "euler")
        saved = {k: getattr(K, k) for k in names}
        K.kinematics, K.com_pos, K.com_vel = _quaternion_kinematics, \
            lambda m, d, inv=None: smooth.com_pos(m, d), smooth.com_vel
        K.rne = smooth.rne
        K.euler = lambda m, d, pl: forward._advance(m, d, d.act_dot, d.qacc)
        K.chol_solve = _autodiff_solve
        try:
            yield
        finally:
            for k, v in saved.items():
                setattr(K, k, v)
        return
    if name == "explicit":  # Settings() built inside the benchmark default to explicit muscles
        new = rollout.Settings.__new__
        saved_defaults = new.__defaults__
        i = rollout.Settings._fields.index("implicit_muscles")
        new.__defaults__ = saved_defaults[:i] + (False,) + saved_defaults[i + 1:]
        try:
            yield
        finally:
            new.__defaults__ = saved_defaults
        return
    if name == "cholgrad":  # the solve's derivative by autodiff of the written-out factor
        saved_solve = K.chol_solve
        K.chol_solve = _autodiff_solve
        try:
            yield
        finally:
            K.chol_solve = saved_solve
        return
    if name == "inloop":  # what p fixes for every step worked out in the step (rollout._hoisted)
        saved_hoisted = rollout._hoisted
        rollout._hoisted = lambda prog, mx, p: None
        try:
            yield
        finally:
            rollout._hoisted = saved_hoisted
        return
    if name == "untied":  # the step loops' carry not tied to the parameters (rollout._tied)
        saved_tied = rollout._tied
        rollout._tied = lambda carry, p: carry
        try:
            yield
        finally:
            rollout._tied = saved_tied
        return
    if name == "noboost":  # the boost's series not computed: every step reads 0
        from mjx_rider import control as C

        saved_series = C.boost_series
        C.boost_series = lambda p, accel, dt, delay_steps: jnp.zeros_like(accel)
        try:
            yield
        finally:
            C.boost_series = saved_series
        return
    if name == "nochin":
        saved_force = chin_contact.generalised_force
        chin_contact.generalised_force = lambda f, v, *a, **k: (jnp.zeros_like(v), 0.0, 0.0)
        try:
            yield
        finally:
            chin_contact.generalised_force = saved_force
        return
    # mjx_rider.kinematics as rollout sees it, with this state's stages and plan
    ns = types.SimpleNamespace(**{k: getattr(K, k) for k in dir(K) if not k.startswith("__")})
    if name == "mjx":
        ns.__dict__.update(fwd_position=lambda m, d, pl, inv=None: mjx.fwd_position(m, d),
                           fwd_velocity=lambda m, d, pl, g=None: mjx.fwd_velocity(m, d),
                           fwd_acceleration=lambda m, d, pl: mjx.fwd_acceleration(m, d),
                           fwd_actuation=lambda m, d, pl, g=None: mjx.fwd_actuation(m, d),
                           euler=lambda m, d, pl: mjx.euler(m, d),
                           kinematics=mjx.kinematics, tendon_route=lambda d, pl: None,
                           plan=functools.partial(K.plan, lean_jacobian=False,
                                                  compact_jacobian=False))
    else:
        opts = {"kinematics": dict(lean_tendons=False, skip_armature=False, xfrc=True, **_OLD),
                "armature": dict(lean_tendons=False, xfrc=True, **_OLD),
                "passive": _OLD,
                "solve": dict(lean_solve=False, lean_jacobian=False, compact_jacobian=False),
                "jacobian": dict(lean_jacobian=False, compact_jacobian=False),
                "points": dict(lean_jacobian=True),
                "fulljac": dict(compact_jacobian=False)}[name]
        ns.plan = functools.partial(K.plan, **opts)
    saved = rollout.kinematics
    rollout.kinematics = ns
    try:
        yield
    finally:
        rollout.kinematics = saved


def _label(kind: str, devs) -> str:
    return kind if len(devs) == 1 else f"{kind} [{len(devs)} devices]"


def forward(model, scen, n: int, devs) -> dict:
    device = devs[0]
    batch = make_batch(model, [scen], rollout.Settings(), mode="vmap")
    pb = random_params(n, seed=n)
    reduce = _lean(batch)
    opts = dict(chunk_size=n, progress=False, devices=list(devs))
    t0 = time.perf_counter()
    batch.run(pb, reduce, **opts)  # compile (ahead of time, timed apart) + first run
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = batch.run(pb, reduce, **opts)
    run_s = time.perf_counter() - t0
    steps = batch.steps
    compile_s = sum(batch.compile_seconds.values())
    return {"kind": _label("forward", devs), "batch": n, "worlds": n, "steps": steps,
            "dt": model.dt,
            "compile_s": round(compile_s, 2), "first_s": round(first - compile_s, 3),
            "run_s": round(run_s, 3),
            "rate": n * steps / run_s, "unit": "world-steps/s",
            "peak_mem_gb": _peak_gb(device), "status_ok": int((res.status == 0).sum())}


def tracking_problem(model, scen, n: int, devs, checkpoint: bool, seed: int):
    """``(evaluator, spec, zs)`` of the gradient rows: RMS head-pitch tracking of
    ``default_params()``' own rollout on ``scen`` (recorded every 10 steps), the 9 PID gains
    free, ``n`` sets drawn around the spec's start. ``checkpoint``: each 10-step record block
    recomputed in the reverse pass (the default of every fit); False keeps every step's
    residuals instead (one copy of the step less to compile and run, ~residuals x steps x
    worlds of device memory)."""
    from mjx_rider.batch import BatchOptions
    from tuning.evaluate import make_evaluator
    from tuning.objectives import Objective, make_reference
    from tuning.spec import pid_spec

    settings = rollout.Settings(record_every=10, checkpoint=checkpoint)
    batch = make_batch(model, [scen], settings)
    ((out, _, _),) = batch.simulate(rp.default_params())
    start = int(np.sum(np.asarray(out.t) + scen.t[0] < 0))
    ref = make_reference(pitch=np.asarray(out.head)[start:, 0], start=start)
    ev = make_evaluator(model, [scen], Objective({"tracking_rms": 1.0}, t_from=None), settings,
                        references=[ref], options=BatchOptions(devices=tuple(devs)))
    spec = pid_spec()
    zs = jnp.asarray(np.asarray(spec.init_z())[None] + 0.1 * np.random.default_rng(seed).normal(
        size=(n, spec.dim)))
    return ev, spec, zs


def gradient(model, scen, n: int, devs, checkpoint: bool = True, mode: str = "reverse") -> dict:
    # mode forward: jax.jacfwd (no reverse pass; the checkpoint is then moot)
    ev, spec, zs = tracking_problem(model, scen, n, devs, checkpoint and mode == "reverse", n)
    batch, device = ev.batch, devs[0]
    with jax.default_device(device):
        f = ev.value_and_grad_batch(spec, autodiff=mode)
        t0 = time.perf_counter()
        jax.block_until_ready(f(zs))
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        values, _, _ = jax.block_until_ready(f(zs))
        run_s = time.perf_counter() - t0
    how = next(iter(f.programs.values()))[1]  # the reverse pass: loaded / exported / jit
    kind = f"gradient ({how})" if checkpoint else f"gradient ({how}, no checkpoint)"
    if mode != "reverse":
        kind = f"gradient ({how}, {mode} mode: jax.jacfwd, {spec.dim} tangents)"
    return {"kind": _label(kind, devs), "batch": n, "worlds": n,
            "steps": batch.steps, "dt": model.dt,
            "compile_s": round(first - run_s, 2), "first_s": None, "run_s": round(run_s, 3),
            "rate": n / run_s,
            "unit": "gradients/s", "peak_mem_gb": _peak_gb(device),
            "status_ok": int(np.isfinite(np.asarray(values)).sum())}


def paper(model, n: int, devs, seconds: float | None = None) -> dict:
    device = devs[0]
    scens = [sc.get(k, model.dt) for k in ("sled", "circle", "braking_0.2g", "braking_0.4g")]
    if seconds:  # the mark is 8 s; the scenarios run 9 s (lead-in counted)
        scens = [s.truncated(seconds) for s in scens]
    t0 = time.perf_counter()
    batch = make_batch(model, scens, rollout.Settings(), mode="vmap")
    res = batch.run(random_params(n, seed=1), _lean(batch), progress=False, devices=list(devs))
    wall = time.perf_counter() - t0
    return {"kind": _label("paper", devs), "batch": n, "worlds": n * len(scens),
            "steps": batch.steps, "dt": model.dt,
            "compile_s": round(sum(batch.compile_seconds.values()), 2),
            "run_s": round(wall, 2), "rate": n * len(scens) * batch.steps / wall,
            "unit": "world-steps/s (wall, compile included)", "peak_mem_gb": _peak_gb(device),
            "status_ok": int((res.status == 0).sum())}


def _cells(row) -> str:
    return "| " + " | ".join(f"{row['rate']:,.0f}" if k == "rate" else str(row.get(k, ""))
                             for k in FIELDS[:SHOWN]) + " |"


def _start(out: Path, base: dict) -> None:
    """The Markdown section's header for this run (rows follow as they are measured)."""
    out.mkdir(parents=True, exist_ok=True)
    head = "| " + " | ".join(FIELDS[:SHOWN]) + " |\n|" + "---|" * SHOWN
    with open(out / "throughput.md", "a") as f:
        f.write(f"\n\n### {base['date']} — `{base['command']}`\n"
                f"jax {base['jax']}, mujoco {base['mujoco']}, "
                f"{'float64' if jax.config.jax_enable_x64 else 'float32'}\n\n{head}\n")


def _append(row: dict, out: Path) -> None:
    """One measured row, printed and appended to the CSV and the Markdown table at once: a run
    killed by its time limit keeps every row it finished."""
    print(_cells(row), flush=True)
    new = not (out / "throughput.csv").exists()
    with open(out / "throughput.csv", "a", newline="") as f:
        w = csv.DictWriter(f, FIELDS)
        if new:
            w.writeheader()
        w.writerow({k: row.get(k) for k in FIELDS})
    with open(out / "throughput.md", "a") as f:
        f.write(_cells(row) + "\n")


def _plots(rows, out: Path) -> None:
    from mjx_rider.plots import agg

    plt = agg()
    for kind, fname, ylab in (("forward", "throughput_forward.png", "world-steps/s"),
                              ("gradient", "throughput_gradient.png", "gradients/s")):
        rs = [r for r in rows if r["kind"].split(" ")[0] == kind]  # its variants, any devices
        if not rs:
            continue
        fig, ax = plt.subplots(figsize=(6, 4))
        for label in dict.fromkeys(r["kind"] for r in rs):  # one line per kind, in order
            own = [r for r in rs if r["kind"] == label]
            ax.loglog([r["batch"] for r in own], [r["rate"] for r in own], "o-",
                      label=f"{rs[0]['card']}: {label}")
        nat = [r for r in rows if r["kind"].startswith("native") and "all cores" in r["kind"]]
        if kind == "forward" and nat:
            ax.axhline(nat[0]["rate"], color="k", ls="--", label=f"native C, {nat[0]['card']}")
        ax.set_xlabel("batch (parameter sets)")
        ax.set_ylabel(ylab)
        ax.legend(fontsize=8)
        ax.grid(True, which="both", lw=0.3)
        fig.tight_layout()
        fig.savefig(out / fname, dpi=110)
        plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", default="1,256,4096,16384,65536")
    ap.add_argument("--grad-batches", default="1,64,256,1024")
    ap.add_argument("--paper", type=int, default=10000, help="parameter sets (0: skip)")
    ap.add_argument("--paper-seconds", default="8,0",
                    help="scenario lengths of the paper rows, s (0: the whole 9 s scenarios)")
    ap.add_argument("--horizon", type=float, default=2.0, help="s after a 0.2 s lead-in")
    ap.add_argument("--native-batch", type=int, default=256)
    ap.add_argument("--out", default=str(HERE / "results"))
    ap.add_argument("--before", default="", help="batches to time in each --variants state too")
    ap.add_argument("--variants", default="mjx,kinematics,armature")
    ap.add_argument("--step-variant", default="",
                    help="run every row with this --variants state of the step (a before row "
                         "of a change in its own process: e.g. cholgrad, the solve's derivative "
                         "before its closed form)")
    ap.add_argument("--grad-checkpoint", default="block", choices=("block", "none"),
                    help="the gradient rows' reverse pass: recompute each 10-step block "
                         "(block, the fits' default) or keep every step's residuals (none)")
    ap.add_argument("--grad-mode", default="reverse", choices=("reverse", "forward"),
                    help="the gradient rows' autodiff: value_and_grad (reverse) or jax.jacfwd "
                         "(forward: one tangent per parameter, no reverse pass)")
    ap.add_argument("--devices", type=int, default=1,
                    help="local devices each row spreads its batch over (the 2-GPU rows: 2)")
    a = ap.parse_args(argv)
    setup_jax(x64=False)  # the commands' compilation cache ($MJX_RIDER_JAX_CACHE), float32
    model = M.load()
    devs = jax.local_devices()[: a.devices]
    if len(devs) < a.devices:
        raise SystemExit(f"--devices {a.devices}: this process has {len(devs)} local devices")
    device = devs[0]
    scen = sc.sled(model.dt, lead_in=0.2).truncated(0.2 + a.horizon)
    base = _device_row(device)
    out = Path(a.out)
    _start(out, base)
    rows = []
    print("| " + " | ".join(FIELDS[:SHOWN]) + " |", flush=True)
    # a time limit (SIGTERM) ends the run between rows; the rows so far are already written
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(124))
    with contextlib.ExitStack() as whole:
        if a.step_variant:
            whole.enter_context(variant(a.step_variant))
        _rows(a, model, scen, base, devs, out, rows)
    return 0


def _rows(a, model, scen, base, devs, out, rows) -> None:
    try:
        # the baseline first: it is cheap, and every later row is read against it
        for threads, worlds in ((1, 16), (None, a.native_batch)):  # one core, then every core
            rows.append({**base, **native(model.mj, scen.steps, worlds, threads)})
            _append(rows[-1], out)
        jobs = [(f"before:{v}", int(n)) for v in a.variants.split(",") if v
                for n in a.before.split(",") if n] + \
               [("forward", int(n)) for n in a.batches.split(",") if n] + \
               [("gradient", int(n)) for n in a.grad_batches.split(",") if n]
        for kind, n in jobs:
            try:
                if kind.startswith("before:"):
                    with variant(kind.split(":")[1]):
                        r = forward(model, scen, n, devs)
                    r["kind"] = _label(f"forward (before: {kind.split(':')[1]})", devs)
                else:
                    r = forward(model, scen, n, devs) if kind == "forward" else \
                        gradient(model, scen, n, devs, a.grad_checkpoint == "block",
                                 a.grad_mode)
            except Exception as e:  # out of memory at the largest batches: say so, go on
                print(f"{kind} batch {n}: {type(e).__name__}: {str(e)[:200]}", flush=True)
                continue
            if a.step_variant:
                r["kind"] += f" (step: {a.step_variant})"
            rows.append({**base, **r})
            _append(rows[-1], out)
        for secs in [float(x) for x in a.paper_seconds.split(",") if x] if a.paper else []:
            rows.append({**base, **paper(model, a.paper, devs, secs or None)})
            _append(rows[-1], out)
    finally:
        if rows:
            _plots(rows, out)


if __name__ == "__main__":
    sys.exit(main())
