"""Run one scenario (active, and passive beside it) and write what a researcher reads.

``run(model, scenario, params, out_dir)`` simulates and writes into ``out_dir`` (all at once:
``provenance.staged_dir``, so an interrupted run leaves nothing half-written):

* ``active.csv`` / ``passive.csv``: the run's table (:mod:`mjx_rider.series`), ``# key: value``
  metadata lines (scenario, run, status, model) before the header;
* ``active.npz`` / ``passive.npz``: the same columns under the same names, plus ``status`` and
  any whole-state arrays the rollout recorded;
* ``<scenario>.png``: the figure (:func:`mjx_rider.plots.plot_run`), drawn from the same tables;
* ``summary.json``: per run its status and the metrics of :mod:`mjx_rider.metrics` over the
  event (t >= 0) and per phase of the scenario, the peak of every input column, the
  parameters, timings, device and versions.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_rider import metrics, plots, rollout, series
from mjx_rider import params as rp
from mjx_rider import scenarios as sc
from mjx_rider.batch import make_batch, stack_params, strong
from mjx_rider.csvio import write_table
from mjx_rider.model import RiderModel
from mjx_rider.provenance import environment_info, json_clean, staged_dir

SUMMARY = "summary.json"
# per-phase summary: the metrics that describe one phase (the others are over the whole event)
PHASE_KEYS = (
    "peak_tilt_deg",
    "pitch_max_deg",
    "pitch_min_deg",
    "roll_max_deg",
    "roll_min_deg",
    "settling_time_s",
    "activation_settling_time_s",
    "peak_activation",
    "steady_activation",
    "ripple_activation",
)


# one compiled program for every window of a run (the whole event, each phase): eager, the
# summary's ~100 small operations cost ~0.5 s a window on a 2-core CPU
_summary = jax.jit(metrics.summary)


def run_metrics(
    t: np.ndarray, out: rollout.Outputs, scenario: sc.Scenario, status, fail_step, cols: dict
) -> dict:
    """Status, whole-event metrics (t >= 0), per-phase metrics and input peaks of one run."""
    t0 = float(t[0])
    o = jax.tree_util.tree_map(jnp.asarray, out)
    s = {
        "status": rollout.STATUS[int(status)],
        "fail_time_s": float(scenario.t[int(fail_step)]) if int(fail_step) >= 0 else None,
    }
    s.update(metrics.nested(_summary(o, metrics.window(o, 0.0, t0), t_offset=t0)))
    phases = []
    for a, b, label in scenario.phases:
        w = metrics.window(o, a, t0) * (o.t + t0 < b - metrics.T_TOL)
        if float(jnp.sum(w)) < 2:
            continue
        ph = metrics.nested(_summary(o, w, t_offset=t0))
        phases.append({"label": label, "start_s": a, "end_s": b, **{k: ph[k] for k in PHASE_KEYS}})
    s["phases"] = phases
    ev = t >= -metrics.T_TOL
    s["input_peak_abs"] = {
        k: float(np.max(np.abs(c.values[ev]))) if ev.any() else None
        for k, c in cols.items()
        if k.startswith("input_")
    }
    return s


def _write_run(folder: Path, name: str, cols: dict, status: str, extra: dict, meta: dict):
    write_table(
        folder / f"{name}.csv",
        series.as_arrays(cols),
        {
            **meta,
            "run": name,
            "status": status,
            "units": ", ".join(f"{k} [{c.unit}]" for k, c in cols.items()),
        },
        float_format=".7g",
    )
    np.savez(
        folder / f"{name}.npz",
        status=np.asarray(rollout.STATUS.index(status)),
        **series.as_arrays(cols),
        **extra,
    )


RECORD_STATE = rollout.Settings(record_state=True)  # the whole state: for `mjx-rider render`


class Run(NamedTuple):
    """One simulated world: its outputs (NumPy), status and first failed step (-1: none)."""

    out: rollout.Outputs
    status: int
    fail_step: int


class Simulation(NamedTuple):
    runs: dict  # name ("active", "passive") -> Run
    tables: dict  # name -> series.table columns
    summary: dict  # what summary.json holds


def _todo(params, passive: bool, compare_passive: bool) -> list:
    """The runs: ``params`` (active) and, beside it, its passive set (``rp.passive_of``: the
    same plant, no feedback and no tone), or the passive set alone."""
    todo = [("passive", rp.passive_of(params))] if passive else [("active", params)]
    if compare_passive and not passive:
        todo.append(("passive", rp.passive_of(params)))
    return todo


def simulate(
    model: RiderModel,
    scenario: sc.Scenario,
    params: rp.RiderParams,
    *,
    passive: bool = False,
    compare_passive: bool = True,
    settings: rollout.Settings = RECORD_STATE,
    log=print,
) -> Simulation:
    """The active rider (and the passive one beside it) on ``scenario``: outputs, tables and
    the summary, nothing written."""
    todo = _todo(params, passive, compare_passive)
    batch = make_batch(model, [scenario], settings)
    log(
        f"compiling and running the rollout ({model.nmus} muscles, {model.mj.nv} dof, "
        f"{scenario.steps} steps = {scenario.steps * model.dt:.1f} s of {scenario.name}; "
        f"{', '.join(n for n, _ in todo)})..."
    )
    t0 = time.perf_counter()
    res = batch.run(stack_params([strong(p) for _, p in todo]), progress=False)
    total = time.perf_counter() - t0
    compile_s = sum(batch.compile_seconds.values())
    runs = {
        name: Run(
            jax.tree_util.tree_map(lambda x, i=i: x[i, 0], res.values),
            int(res.status[i, 0]),
            int(res.fail_step[i, 0]),
        )
        for i, (name, _) in enumerate(todo)
    }
    seat = model.meta.get("anthropometry", {}).get("seat_below_t1", 0.55)
    summary = {
        "scenario": scenario.name,
        "description": scenario.description,
        "phases": [{"label": lab, "start_s": a, "end_s": b} for a, b, lab in scenario.phases],
        "model": model.path.name,
        "timestep_s": model.dt,
        "record_every": settings.record_every,
        "params": rp.to_dict(todo[0][1]),
        "timings": {
            "compile_s": round(compile_s, 2),
            "run_s": round(total - compile_s, 2),
            "runs": len(todo),
        },
        "device": str(jax.devices()[0]),
        "environment": environment_info(),
    }
    tables = {}
    for name, r in runs.items():
        t = scenario.t[0] + r.out.t
        tables[name] = series.table(t, r.out, scenario, seat, settings.record_every)
        summary[name] = run_metrics(t, r.out, scenario, r.status, r.fail_step, tables[name])
    return Simulation(runs, tables, json_clean(summary))


def write(
    out_dir: Path, sim: Simulation, model: RiderModel, scenario: sc.Scenario, force: bool = False
) -> None:
    """The files of a simulation (module docstring), all at once."""
    meta = {"scenario": scenario.name, "model": model.path.name, "generator": "mjx-rider simulate"}
    with staged_dir(out_dir, force) as tmp:
        for name, r in sim.runs.items():
            extra = {
                k: getattr(r.out, k)
                for k in ("forces", "qpos", "muscle_activation")
                if getattr(r.out, k).size
            }
            _write_run(tmp, name, sim.tables[name], sim.summary[name]["status"], extra, meta)
        plots.plot_run(tmp / f"{scenario.name}.png", sim.tables, scenario)
        (tmp / SUMMARY).write_text(json.dumps(sim.summary, indent=1, allow_nan=False) + "\n")


def run(
    model: RiderModel,
    scenario: sc.Scenario,
    params: rp.RiderParams,
    out_dir: Path,
    passive: bool = False,
    compare_passive: bool = True,
    log=print,
    force: bool = False,
    settings: rollout.Settings = RECORD_STATE,
) -> dict:
    """Simulate ``scenario`` and write ``out_dir`` (module docstring); return the summary."""
    from mjx_rider.provenance import check_out_dir

    check_out_dir(out_dir, force)  # before the compile, not after
    sim = simulate(
        model,
        scenario,
        params,
        passive=passive,
        compare_passive=compare_passive,
        settings=settings,
        log=log,
    )
    write(out_dir, sim, model, scenario, force)
    return sim.summary
