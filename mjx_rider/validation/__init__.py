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


def run(model: RiderModel, params: rp.RiderParams, out: Path, config: Config = Config(),
        log=print, force: bool = False) -> dict:
    """Run every case, write the table and figures into ``out`` (atomically); return the
    summary (counts, file names, the rows)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    jax.config.update("jax_enable_x64", True)

    def f64(p):  # parameter sets made before x64 was on hold float32 leaves
        return jax.tree_util.tree_map(lambda x: jnp.asarray(np.asarray(x, np.float64)), p)

    params = f64(params)
    from mjx_rider.provenance import environment_info, staged_dir
    from mjx_rider.validation import cases, dynamics, report, statics
    from mjx_rider.validation import targets as T

    t_start = time.perf_counter()
    timings, details = {}, {}
    sets = {"default": params, "passive": f64(rp.passive_params())._replace(
        strength=params.strength, passive_stiffness=params.passive_stiffness,
        passive_rom=params.passive_rom, passive_k0=params.passive_k0,
        passive_tone=params.passive_tone, passive_damping=params.passive_damping)}

    def timed(name, fn, *a):
        t0 = time.perf_counter()
        r = fn(*a)
        timings[name] = round(time.perf_counter() - t0, 2)
        log(f"validate: {name} ({timings[name]:.1f} s)")
        return r

    strength = timed("strength", statics.strength_cases, model, params)
    rom = timed("passive ROM", statics.rom_cases, model, params, T.ROM_MOMENT,
                12 if config.quick else 40)
    yaw = timed("passive yaw response", statics.yaw_response_cases, model, params)
    rows = cases.strength_rows(strength) + cases.rom_rows(rom) + cases.yaw_rows(yaw)
    details.update(strength=strength, rom={k: v for k, v in rom.items() if k != "paths"},
                   yaw_response={k: yaw[k] for k in ("peak_hz", "peak_db", "mode_hz",
                                                     "mode_zeta", "undershoot_ratio")})

    nbdl_dir = config.nbdl or default_nbdl_dir()
    runs = dynamics.nbdl_runs(nbdl_dir, model.dt, 1 if config.quick else None) if nbdl_dir else []
    if not runs:
        log(f"validate: no NBDL runs found ({nbdl_dir}); set --nbdl or ${NBDL_ENV}")
    impact = dynamics.impact_scenarios(model, runs, config.quick)
    impacts, cs = timed("impact batch (NBDL + pulses)", dynamics.run_batch, model, impact, sets,
                        dynamics.IMPACT_RECORD)
    timings["impact batch compile"] = cs
    paper, cs = timed("paper batch", dynamics.run_batch, model,
                      dynamics.paper_scenarios(model, config.quick), sets,
                      dynamics.PAPER_RECORD)
    timings["paper batch compile"] = cs
    per_run = {}
    for label, rs in impacts.items():
        for r, meas in zip(rs, runs):
            m = dynamics.nbdl_metrics(r, meas)
            per_run[(meas.name, label)] = {"severity": meas.severity, **m}
    for label in sets:
        rows += cases.nbdl_rows({k: v for k, v in per_run.items() if k[1] == label}, label)
    if not config.quick:
        for label in sets:
            rows += cases.paper_rows(paper[label], label)
    n = len(runs)
    stab = {}
    for label in sets:
        stab[("NBDL runs", label)] = [r.status for r in impacts[label][:n]]
        stab[("T1 half-sine pulses", label)] = [r.status for r in impacts[label][n:]]
        stab[("paper scenarios", label)] = [r.status for r in paper[label]]
    rows += cases.stability_rows(stab)
    details["nbdl"] = {f"{k[0]} {k[1]}": {kk: vv for kk, vv in v.items()
                                         if kk not in ("t", "model_pitch", "measured_pitch")}
                       for k, v in per_run.items()}
    details["statuses"] = {f"{k[0]} {k[1]}": [int(s) for s in v] for k, v in stab.items()}
    details["pulse_scenarios"] = [s.name for s in impact[n:]]
    env = environment_info()
    meta = {"date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "model": str(model.path.name), "quick": config.quick,
            "nbdl_dir": str(nbdl_dir) if nbdl_dir else None, "params": rp.to_dict(params),
            "params_source": config.params_source,
            "timings_s": timings, "environment": env}
    head = (f"# mjx-rider validate ({meta['date_utc']}, {env['hostname']}, "
            f"{env['devices'].get('backend', '?')}; model {meta['model']}"
            f"{', quick' if config.quick else ''})\n\nParameters: rows marked `default` ran with "
            f"{config.params_source}; `passive`: no controller and no activation, the same "
            "plant (strength and passive-neck scales).")
    with staged_dir(out, force) as tmp:
        files = report.plot_statics(tmp, strength, rom, yaw)
        if per_run:
            files += report.plot_nbdl(tmp, per_run)
        files += report.plot_runs(tmp, {k: v[n:] for k, v in impacts.items()}, "pulses.png",
                                  "T1 half-sine pulses")
        files += report.plot_runs(tmp, paper, "paper_scenarios.png", "the paper's scenarios")
        text = report.markdown(rows, head)
        if per_run:
            text += "\n\n## NBDL runs\n\n" + report.nbdl_markdown(per_run)
        text += "\n\nFigures: " + ", ".join(files) + "\n"
        (tmp / "validation.md").write_text(text)
        meta["timings_s"]["total"] = round(time.perf_counter() - t_start, 1)
        report.write_json(tmp / "validation.json", rows, details, meta)
    rated = [r for r in rows if r.passed is not None]
    return {"out": str(out), "rated": len(rated), "passed": sum(r.passed for r in rated),
            "failed": [f"{r.case}: {r.quantity} ({r.params})" for r in rated if not r.passed],
            "files": ["validation.md", "validation.json", *files],
            "seconds": meta["timings_s"]["total"]}
