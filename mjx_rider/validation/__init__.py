"""``mjx-rider validate``: every calibration and validation case on the current model and
parameters, rated against its published target, in one table (Markdown + JSON) with figures.

Cases (targets and sources: :mod:`mjx_rider.validation.targets`):

* strength: all-joint maximum isometric moments (``mjx_rider.strength``, pure moment on the
  head) vs Fice et al. 2014, within 1 SD; the force-at-head variants beside (not rated);
* passive range of motion: head-T1 arcs at 10 N m (``passive_statics.rom``) vs Ferrario et al.
  2002 +- day-to-day variation;
* passive dynamics: the linearised head's response to trunk yaw vs Peng et al. 1996 (5.2 dB at
  2.1 Hz), and a release of the head (native MuJoCo) beside Peng's second-order system;
* NBDL 8 g / 12 g frontal runs (T1 input, one Batch per parameter set with the impact pulses):
  head flexion peak and its time vs the volunteers' range, ISO/TS 18571 against each run's
  measured head pitch (``metrics.iso_per_channel``);
* the paper's scenarios (sled, circle, braking) vs the paper's reported behaviour;
* stability: every world of every batch (NBDL, T1 half-sine pulses 5-15 g frontal and 3-7 g
  lateral, paper scenarios) ends ok, for the default and the passive parameters.

Rollouts go through ``batch.make_batch`` and every number through ``mjx_rider.metrics``; the
whole validation runs in float64 (``jax_enable_x64``). Outputs go into ``out`` atomically
(``provenance.staged_dir``): ``validation.md``, ``validation.json`` and the figures.
"""

from __future__ import annotations

import datetime as _dt
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

from mjx_rider import params as rp
from mjx_rider.model import RiderModel

NBDL_ENV = "MJX_RIDER_NBDL"


def default_nbdl_dir() -> Path | None:
    """``$MJX_RIDER_NBDL``, else the first ``shared/data/nbdl`` in the repository or a folder
    above it (the GPL-3.0 data stays outside the MIT-licensed tree), else None."""
    env = os.environ.get(NBDL_ENV)
    if env:
        return Path(env)
    root = Path(__file__).resolve().parents[2]
    for folder in (root, *root.parents[:3]):
        cand = folder / "shared" / "data" / "nbdl"
        if cand.is_dir():
            return cand
    return None


@dataclass(frozen=True)
class Config:
    """``quick``: a reduced validation (one NBDL run per severity, the two extreme pulses, the
    paper's scenarios truncated and not rated, coarse statics) for tests; ``nbdl``: folder of
    the NBDL runs (None: :func:`default_nbdl_dir`; missing: those cases are skipped, noted)."""

    quick: bool = False
    nbdl: Path | None = None
    params_source: str = "default_params()"  # what the "default" rows ran with (the header)
    # the NBDL fit's own reflex (delay, activation dynamics, boost): rated on the NBDL runs and
    # the T1 pulses only, as `fitted` rows (None: no such rows)
    fitted: rp.RiderParams | None = None
    fitted_source: str = "fitted_params()"


class _Statics(NamedTuple):
    strength: dict
    rom: dict
    yaw: dict


class _Dynamics(NamedTuple):
    nbdl_dir: Path | None
    runs: list  # the NBDL runs found
    impact: list  # scenarios of the impact batch: the NBDL runs, then the T1 pulses
    impacts: dict  # parameter-set label -> results of the impact batch
    paper: dict  # parameter-set label -> results of the paper's scenarios
    per_run: dict  # (NBDL run, label) -> its metrics
    stab: dict  # (batch, label) -> statuses
    convergence: dict  # label -> dynamics.step_convergence's result


def _f64(p):
    """Parameter sets made before x64 was on hold float32 leaves."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    return jax.tree_util.tree_map(lambda x: jnp.asarray(np.asarray(x, np.float64)), p)


# the parameter set rated only on the impact batch (NBDL runs and T1 pulses)
FITTED = "fitted"


def _parameter_sets(params: rp.RiderParams, fitted: rp.RiderParams | None = None) -> dict:
    """``default``: ``params``; ``passive``: no controller, no activation, the same plant
    (``rp.passive_of``: every plant field is ``params``' own); ``fitted`` (if given): the NBDL
    fit's own parameters, its reflex included. Until 2026-12-24 ``passive`` was
    ``passive_params()`` with only the passive scales and strength copied: a ``--params``
    file's passive rows then ran with the code's default chin contact."""
    sets = {"default": params, "passive": _f64(rp.passive_of(params))}
    if fitted is not None:
        sets[FITTED] = _f64(fitted)
    return sets


def _timer(timings: dict, log):
    """``timed(name, fn, *a)``: ``fn(*a)``, its wall time into ``timings[name]`` and the log."""
    def timed(name, fn, *a):
        t0 = time.perf_counter()
        r = fn(*a)
        timings[name] = round(time.perf_counter() - t0, 2)
        log(f"validate: {name} ({timings[name]:.1f} s)")
        return r

    return timed


def _statics(model: RiderModel, params, config: Config, timed, details: dict):
    """Strength, passive ROM and the passive yaw response: (results, their rows)."""
    from mjx_rider.validation import cases, statics
    from mjx_rider.validation import targets as T

    strength = timed("strength", statics.strength_cases, model, params)
    rom = timed("passive ROM", statics.rom_cases, model, params, T.ROM_MOMENT,
                12 if config.quick else 40)
    yaw = timed("passive yaw response", statics.yaw_response_cases, model, params)
    rows = cases.strength_rows(strength) + cases.rom_rows(rom) + cases.yaw_rows(yaw)
    details.update(strength=strength, rom={k: v for k, v in rom.items() if k != "paths"},
                   yaw_response={k: yaw[k] for k in ("peak_hz", "peak_db", "mode_hz",
                                                     "mode_zeta", "undershoot_ratio")})
    return _Statics(strength, rom, yaw), rows


def _dynamics(model: RiderModel, config: Config, sets: dict, timed, timings: dict,
              log) -> _Dynamics:
    """The impact batch (NBDL runs + T1 pulses) and the paper's scenarios, for every parameter
    set; the NBDL metrics and the statuses."""
    from mjx_rider.validation import dynamics

    nbdl_dir = config.nbdl or default_nbdl_dir()
    runs = dynamics.nbdl_runs(nbdl_dir, model.dt, 1 if config.quick else None) if nbdl_dir else []
    if not runs:
        log(f"validate: no NBDL runs found ({nbdl_dir}); set --nbdl or ${NBDL_ENV}")
    impact = dynamics.impact_scenarios(model, runs, config.quick)
    displacement = any(r.head_rel_t1 is not None for r in runs)  # then record qpos too
    impacts, cs = timed("impact batch (NBDL + pulses)", dynamics.run_batch, model, impact, sets,
                        dynamics.IMPACT_RECORD, displacement)
    timings["impact batch compile"] = cs
    rest = {k: v for k, v in sets.items() if k != FITTED}  # the paper's cases: not the fit's
    paper, cs = timed("paper batch", dynamics.run_batch, model,
                      dynamics.paper_scenarios(model, config.quick), rest,
                      dynamics.PAPER_RECORD)
    timings["paper batch compile"] = cs
    per_run = {}
    for label, rs in impacts.items():
        for r, meas in zip(rs, runs):
            m = dynamics.nbdl_metrics(r, meas, model)
            per_run[(meas.name, label)] = {"severity": meas.severity, **m}
    conv = timed("step convergence (model's step and dt / 4)", dynamics.step_convergence,
                 model, rest, config.quick)
    n = len(runs)
    stab = {}
    for label in sets:
        stab[("NBDL runs", label)] = [r.status for r in impacts[label][:n]]
        stab[("T1 half-sine pulses", label)] = [r.status for r in impacts[label][n:]]
        if label in paper:
            stab[("paper scenarios", label)] = [r.status for r in paper[label]]
    return _Dynamics(nbdl_dir, runs, impact, impacts, paper, per_run, stab, conv)


# per-run time series of the NBDL metrics: for the figures, not the JSON
_SERIES = ("t", "model_pitch", "measured_pitch", "model_x_mm", "measured_x_mm", "model_z_mm",
           "measured_z_mm")


def _dynamics_rows(d: _Dynamics, sets: dict, config: Config, details: dict) -> list:
    """The NBDL, paper-scenario (not in a quick run) and stability rows; their details."""
    from mjx_rider.validation import cases

    rows = []
    for label in sets:
        rows += cases.nbdl_rows({k: v for k, v in d.per_run.items() if k[1] == label}, label)
    if not config.quick:
        for label in d.paper:
            rows += cases.paper_rows(d.paper[label], label)
            if label != "passive":
                rows += cases.smoothness_rows(d.paper[label], label)
                rows += cases.rest_rows(d.paper[label], label)
    rows += cases.convergence_rows(d.convergence)
    rows += cases.stability_rows(d.stab)
    details["step_convergence"] = d.convergence
    n = len(d.runs)
    details["nbdl"] = {f"{k[0]} {k[1]}": {kk: vv for kk, vv in v.items()
                                         if kk not in _SERIES}
                       for k, v in d.per_run.items()}
    details["statuses"] = {f"{k[0]} {k[1]}": [int(s) for s in v] for k, v in d.stab.items()}
    details["pulse_scenarios"] = [s.name for s in d.impact[n:]]
    return rows


def _header(model: RiderModel, params, config: Config, d: _Dynamics, timings: dict):
    """(the JSON's meta, the Markdown's first lines)."""
    from mjx_rider.provenance import environment_info

    env = environment_info()
    meta = {"date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "model": str(model.path.name), "quick": config.quick,
            "nbdl_dir": str(d.nbdl_dir) if d.nbdl_dir else None, "params": rp.to_dict(params),
            "params_source": config.params_source,
            **({"fitted": rp.to_dict(config.fitted), "fitted_source": config.fitted_source}
               if config.fitted is not None else {}),
            "timings_s": timings, "environment": env}
    head = (f"# mjx-rider validate ({meta['date_utc']}, {env['hostname']}, "
            f"{env['devices'].get('backend', '?')}; model {meta['model']}"
            f"{', quick' if config.quick else ''})\n\nParameters: rows marked `default` ran with "
            f"{config.params_source}; `passive`: no controller and no activation, the same "
            "plant (strength and passive-neck scales)."
            + (f" `fitted` (the NBDL runs and the T1 pulses only): {config.fitted_source}, the "
               "neck fitted to the NBDL calibration runs with its own reflex (neural delay, "
               "activation dynamics, reflex boost)." if config.fitted is not None else ""))
    return meta, head


def _write(tmp: Path, s: _Statics, d: _Dynamics, rows: list, head: str) -> list[str]:
    """The figures and ``validation.md`` into ``tmp``; the figures' names."""
    from mjx_rider.validation import report

    n = len(d.runs)
    files = report.plot_statics(tmp, s.strength, s.rom, s.yaw)
    if d.per_run:
        files += report.plot_nbdl(tmp, d.per_run)
    files += report.plot_runs(tmp, {k: v[n:] for k, v in d.impacts.items()}, "pulses.png",
                              "T1 half-sine pulses")
    files += report.plot_runs(tmp, d.paper, "paper_scenarios.png", "the paper's scenarios")
    text = report.markdown(rows, head)
    if d.per_run:
        text += "\n\n## NBDL runs\n\n" + report.nbdl_markdown(d.per_run)
    text += "\n\nFigures: " + ", ".join(files) + "\n"
    (tmp / "validation.md").write_text(text)
    return files


def run(model: RiderModel, params: rp.RiderParams, out: Path, config: Config = Config(),
        log=print, force: bool = False) -> dict:
    """Run every case, write the table and figures into ``out`` (atomically); return the
    summary (counts, file names, the rows)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    params = _f64(params)
    from mjx_rider.provenance import staged_dir
    from mjx_rider.validation import report

    t_start = time.perf_counter()
    timings, details = {}, {}
    sets = _parameter_sets(params, config.fitted)
    timed = _timer(timings, log)
    s, rows = _statics(model, params, config, timed, details)
    d = _dynamics(model, config, sets, timed, timings, log)
    rows += _dynamics_rows(d, sets, config, details)
    meta, head = _header(model, params, config, d, timings)
    with staged_dir(out, force) as tmp:
        files = _write(tmp, s, d, rows, head)
        meta["timings_s"]["total"] = round(time.perf_counter() - t_start, 1)
        report.write_json(tmp / "validation.json", rows, details, meta)
    rated = [r for r in rows if r.passed is not None]
    return {"out": str(out), "rated": len(rated), "passed": sum(r.passed for r in rated),
            "failed": [f"{r.case}: {r.quantity} ({r.params})" for r in rated if not r.passed],
            "files": ["validation.md", "validation.json", *files],
            "seconds": meta["timings_s"]["total"]}
