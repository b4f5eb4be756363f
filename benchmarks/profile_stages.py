"""Where a rider step's time goes: cumulative ablations of the full step, timed on one device.

    python benchmarks/profile_stages.py [--batch 4096] [--steps 500] [--out DIR]

Each stage is the step cut after one more piece of the real step (``mjx_rider.rollout._step``),
vmapped over ``--batch`` worlds (``default_params()``) and scanned over ``--steps`` steps, with
the compile timed apart (ahead of time), then the first run (a first execution can cost more than
the compile: it did on an H100, 2026-12-15), then a second, timed run:

  kinematics      mjx_rider.kinematics.kinematics + mjx com_pos (body poses)
  +tendons        + the 76 muscle paths (kinematics.site_tendons: lengths, Jacobian)
  +mass matrix    + the rest of fwd_position (crb, factor_m, transmission, ...)
  +velocity       + fwd_velocity (com_vel, rne, tendon velocities)

(the stages of ``mjx_rider.kinematics``, which the step runs: ``rollout._step``)
  +plant          + mjx_rider.plant.plant_step (controller, delay line, Hill muscles, passive neck)
  full step       + fwd_actuation, fwd_acceleration, Euler, the status check: rollout._step

A truncated stage feeds its result back into the state by a vanishing term (1e-9 x tanh of a
sum of its outputs), so XLA cannot hoist it out of the loop; the incremental cost of a piece is
the difference between two rows. Prints a Markdown table and appends it, with the device, card,
versions, batch and command, to ``DIR/profile_stages.md`` (default ``benchmarks/results``).
"""

from __future__ import annotations

import argparse
import datetime
import importlib.metadata as md
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from mujoco.mjx._src import smooth

from mjx_rider import kinematics as K
from mjx_rider import model as M
from mjx_rider import params as rp
from mjx_rider import plant, rollout
from mjx_rider import scenarios as sc
from mjx_rider.cli import setup_jax

HERE = Path(__file__).resolve().parent
STAGES = ("kinematics", "+tendons", "+mass matrix", "+velocity", "+plant", "full step")


def _nudge(qpos, *xs):
    """qpos plus a vanishing function of ``xs``: keeps a truncated stage inside the loop."""
    s = sum(jnp.sum(jnp.tanh(x)) for x in xs)
    return qpos + 1e-9 * jnp.tanh(s)


def stage_step(level: int, prog, mx, d0, p):
    """The step cut after stage ``level`` (module docstring): carry -> carry."""
    st = prog.st

    def step(carry, ref):
        if level == len(STAGES) - 1:
            carry, _ = rollout._step(prog, mx, d0, p, carry, ref)
            return carry
        d = d0.replace(qpos=carry.qpos, qvel=carry.qvel)
        d = smooth.com_pos(mx, K.kinematics(mx, d))
        outs = [d.xpos, d.xmat]
        if level >= 1:
            d = K.site_tendons(mx, d, prog.plan) if prog.plan.site_tendons else \
                smooth.tendon(mx, d)
            outs = [d.xmat, d.ten_length]
        if level >= 2:
            d = K.fwd_position(mx, d0.replace(qpos=carry.qpos, qvel=carry.qvel), prog.plan)
            outs = [d.ten_length, d._impl.qLD]
        if level >= 3:
            d = K.fwd_velocity(mx, d, prog.plan)
            outs = [d.ten_length, d.qfrc_bias]
        if level >= 4:
            sensors = plant.read_sensors(st, d, d.ten_length, d._impl.ten_velocity,
                                         carry.qpos, carry.qvel)
            ps, po = plant.plant_step(st, prog.constants, p, carry.plant, sensors, ref)
            outs = [po.ctrl, po.qfrc_applied]
            carry = carry._replace(plant=ps)
        return carry._replace(qpos=_nudge(carry.qpos, *outs), step=carry.step + 1)

    return step


def run_stage(model, prog, drive, level: int, batch: int, device) -> dict:
    """Compile and time stage ``level`` over ``batch`` copies of ``default_params()``."""
    mx = rollout.put_model(model)  # closed over, as in mjx_rider.batch: XLA folds its indices

    def one(p):
        d0, carry = rollout._initial(prog, mx, p, drive)
        n = drive.veh_pos.shape[0]
        refs = (drive.veh_pos, drive.veh_vel, drive.veh_acc, drive.t1_pos, drive.t1_vel)
        step = stage_step(level, prog, mx, d0, p)

        def body(c, r):
            return step(c, plant.Reference(*r, drive.t1_drive)), None

        carry, _ = jax.lax.scan(body, carry, refs, length=n)
        return carry.qpos

    p = rp.default_params()
    if batch == 1:  # one world, no vmap (the CPU's way: mjx_rider.batch's loop mode)
        pb, f = jax.device_put(p, device), jax.jit(one)
    else:
        pb = jax.device_put(jax.tree_util.tree_map(
            lambda x: jnp.broadcast_to(jnp.asarray(x), (batch,) + jnp.shape(x)), p), device)
        f = jax.jit(jax.vmap(one))
    t0 = time.perf_counter()
    comp = f.lower(pb).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    jax.block_until_ready(comp(pb))
    first_s = time.perf_counter() - t0  # apart: on the H100 (2026-12-15) it was the slow part
    t0 = time.perf_counter()
    q = jax.block_until_ready(comp(pb))
    run_s = time.perf_counter() - t0
    steps = int(drive.veh_pos.shape[0])
    return {"stage": STAGES[level], "compile_s": compile_s, "first_s": first_s, "run_s": run_s,
            "us_per_world_step": 1e6 * run_s / (batch * steps),
            "world_steps_per_s": batch * steps / run_s, "finite": bool(np.isfinite(q).all())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=4096, help="worlds (1: one world, no vmap)")
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--stages", default=",".join(str(i) for i in range(len(STAGES))),
                    help="stage indices to time (0-5)")
    ap.add_argument("--out", default=str(HERE / "results"))
    a = ap.parse_args(argv)
    setup_jax(x64=False)  # the commands' compilation cache ($MJX_RIDER_JAX_CACHE), float32
    model = M.load()
    device = jax.devices()[0]
    # the sled's first --steps steps from its onset (the +1.7 g phase: muscles working)
    drive = sc.sled(model.dt, lead_in=0.0).truncated(a.steps * model.dt).drive()
    prog = rollout.make_rollout(model, rollout.Settings()).args[0]
    head = ("| stage | compile s | first run s | run s | us / world-step | world-steps/s | "
            "increment us | finite |")
    sep = "|---|---|---|---|---|---|---|---|"
    print(head + "\n" + sep, flush=True)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "profile_stages.md", "a") as f:  # each row written as it is measured
        f.write(f"\n\n### {datetime.date.today()} — `python {' '.join(sys.argv)}`\n"
                f"{device.platform} {device.device_kind}, batch {a.batch}, {a.steps} steps, "
                f"dt {model.dt}, jax {jax.__version__}, mujoco {md.version('mujoco')}, "
                f"{'float64' if jax.config.jax_enable_x64 else 'float32'}\n\n{head}\n{sep}\n")
        f.flush()
        prev = 0.0
        for i in (int(s) for s in a.stages.split(",")):
            r = run_stage(model, prog, drive, i, a.batch, device)
            line = (f"| {r['stage']} | {r['compile_s']:.1f} | {r['first_s']:.2f} | "
                    f"{r['run_s']:.3f} | {r['us_per_world_step']:.4f} | "
                    f"{r['world_steps_per_s']:,.0f} | {r['us_per_world_step'] - prev:+.4f} | "
                    f"{r['finite']} |")
            prev = r["us_per_world_step"]
            print(line, flush=True)
            f.write(line + "\n")
            f.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
