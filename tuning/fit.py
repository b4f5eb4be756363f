"""Fitting the controller (and model) parameters to experimental trials.

:func:`fit` fits a spec's free parameters jointly to the trials (each prepared by
:mod:`tuning.prepare` into a scenario and a reference on the recorded time base): the loss is the
mean over the fitted trials of the RMS tracking error (deg; ``Objective({"tracking_rms": 1})``, its
smooth form ``sqrt(ms + 1e-6 deg^2)``, the exact RMS to ~1e-6 relative, on every path), minimised by
CMA-ES over batched rollouts, by gradient descent through them, or by Levenberg-Marquardt on the
tracking residuals and their secant Jacobian (:mod:`tuning.search`, :mod:`tuning.least_squares`;
tracking_rms objectives only). It then simulates every trial (fitted and held out) at the fitted
parameters, rates each (:mod:`tuning.reports`: RMS and ISO/TS 18571 per channel, a plot) and
estimates the uncertainty (:mod:`tuning.uncertainty`). With a run folder it writes the manifest, the
search's checkpoints and history (``search/``), ``result.json`` (its ``"params"`` key is
``mjx_rider.params.to_dict``, read by ``mjx-rider simulate --params`` and ``ParamSpec.warm_start``),
``report.md`` and ``plots/``.

Delay by gradient: with the paper's unfiltered PID derivative (``tau_d = 0``) the tracking loss
has a local minimum at every whole step ``dt`` of delay (experiments/delay_zigzag.py), so a
gradient fit of ``delay`` only works from within half a step of the answer; give the base
parameters a derivative filter (``tau_d`` ~ 5 ms) or use CMA-ES.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

from mjx_rider import rollout
from mjx_rider.batch import BatchOptions, make_batch
from mjx_rider.csvio import InputError
from mjx_rider.model import RiderModel
from tuning.driver import RunConfig
from tuning.evaluate import make_evaluator
from tuning.objectives import TRACKING, Objective
from tuning.prepare import CHANNELS, DEFAULT_SETTINGS, PreparedTrial, prepare_trial, residuals
from tuning.reports import (
    FitReport,
    TrialReport,
    plot_trial,
    summarise,
    trial_metrics,
    trial_peaks,
)
from tuning.runlog import RunDir
from tuning.search import SearchConfig, SearchOutcome, search
from tuning.spec import ParamSpec
from tuning.trials import Trial, load_trial, load_trials, split_holdout
from tuning.uncertainty import curvature, delta_method

RESULT = "result.json"
REPORT = "report.md"
SEARCH_DIR = "search"
PLOTS_DIR = "plots"
OBJECTIVE = Objective({"tracking_rms": 1.0}, t_from=None)


@dataclasses.dataclass(frozen=True)
class FitConfig:
    """What a fit fits and reports: ``holdout`` (names of trials only reported), rollout
    ``settings`` (``record_every`` sets the reference's time base), ``lead_in`` (s of settling
    before each trial, rounded to whole recorded samples), ``relative`` (the measured angles
    are changes from each trial's first sample: ``tuning.prepare``), ``uncertainty`` and
    ``plots`` (compute / draw them), ``extra`` (more keys for the manifest's config)."""

    holdout: tuple[str, ...] = ()
    settings: rollout.Settings = DEFAULT_SETTINGS
    lead_in: float = 1.0
    relative: bool = False
    uncertainty: bool = True
    plots: bool = True
    extra: dict = dataclasses.field(default_factory=dict)
    # the loss: a tracking term, optionally plus terms on the activations over the whole
    # recording (lead-in included), e.g. activation_ripple against a reflex that holds the head
    # at rest by a limit cycle
    objective: Objective = OBJECTIVE


def _trials(trials) -> list[Trial]:
    if isinstance(trials, (str, Path)):
        trials = load_trials(trials)
    trials = [t if isinstance(t, Trial) else load_trial(t) for t in trials]
    names = [t.name for t in trials]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f"fit: trial name(s) used twice: {', '.join(dup)}")
    return trials


def _manifest_config(model, trials, held, spec, search_cfg, cfg, prepared) -> dict:
    settings = cfg.settings
    first = prepared[trials[0].name]
    return {"fit": {
        "method": search_cfg.method, "model": str(model.path), "timestep_s": model.dt,
        "dtype": str(jnp.zeros(()).dtype), "settings": settings._asdict(),
        "lead_in_s": first.start * settings.record_every * model.dt,
        "trials": {t.name: t.sha256 for t in trials}, "holdout": [t.name for t in held],
        "spec": spec.to_dict(), "seed": int(search_cfg.seed), **search_cfg.record(),
        "uncertainty": bool(cfg.uncertainty), "relative": bool(cfg.relative), **cfg.extra,
        # only when not the default, so that runs made before the option still resume
        **({} if dict(cfg.objective.terms) == dict(OBJECTIVE.terms)
           else {"objective": dict(cfg.objective.terms)}),
    }}


def _open_run(run: RunConfig, config: dict, trials, seed: int) -> RunDir | None:
    if run.run_dir is None:
        return None
    rd = run.run_dir if isinstance(run.run_dir, RunDir) else RunDir(run.run_dir)
    if not run.resume and (rd.subdir(SEARCH_DIR).checkpoint_steps() or (rd.path / RESULT).exists()):
        raise FileExistsError(f"{rd.path} already holds a fit; pass resume=True to continue it, "
                              "or use a new folder")
    inputs = {f"trial:{t.name}": t.path for t in trials if Path(t.path).is_file()}
    rd.write_manifest(config, {"search": int(seed)}, inputs, resume=run.resume)
    return rd


def _losses(spec, model, fit_prep, settings, objective=OBJECTIVE):
    """(population loss ``(N, dim) -> (N,)``, differentiable ``(dim,) -> ()``) of the fit."""
    scen = [pt.scenario for pt in fit_prep]
    refs = [pt.reference for pt in fit_prep]
    ev = make_evaluator(model, scen, objective, settings, references=refs, smooth=True,
                        metrics=False, options=BatchOptions(progress=False))
    return ev.loss_fn_batch(spec), ev.loss_fn_single(spec)


def _jacobian_batch(model, fit_prep, prepared, settings):
    """The batch of the fitted trials that the residual Jacobians run on (LM's iterations and
    the curvature uncertainty: one object, so they share its compiled programs), padded to the
    longest trial."""
    pad_to = max(pt.scenario.steps for pt in prepared)
    return make_batch(model, [pt.scenario for pt in fit_prep], settings, pad_to=pad_to)


def _lm_chunk(search_cfg, spec) -> int:
    """Parameter sets per LM call: every start's 2 dim secants (and as many candidates)."""
    return search_cfg.starts * 2 * spec.dim


def lm_terms(objective: Objective) -> dict:
    """The objective's terms, if method ``lm`` can fit it (tracking_rms alone), else an
    InputError that names the terms."""
    terms = dict(objective.terms)
    if set(terms) != {"tracking_rms"}:
        raise InputError(f"fit: method lm fits a least-squares objective, tracking_rms alone; "
                         f"got {', '.join(f'{k}={v:g}' for k, v in terms.items())} (use cmaes "
                         "or gradient for other terms)")
    return terms


def _least_squares(spec, model, fit_prep, prepared, search_cfg, cfg: FitConfig, batch):
    """The fit as a :class:`tuning.least_squares.Problem` (method ``lm``): the pooled tracking
    residuals of the fitted trials, one compiled shape (``starts x 2 dim`` sets per call), the
    secant steps of :func:`tuning.uncertainty.secant_steps` at the start, or (``jacobian
    forward``) the Jacobian by ``jax.jacfwd`` through the rollouts."""
    from tuning.least_squares import Groups, LMOptions, Problem
    from tuning.uncertainty import residual_fn, residual_jacobian_fn, secant_steps

    terms = lm_terms(cfg.objective)
    fn = residual_fn(spec, batch, fit_prep, chunk_size=_lm_chunk(search_cfg, spec))
    h = secant_steps(spec, spec.init_z(), model.dt)
    jac = (residual_jacobian_fn(spec, batch, fit_prep) if search_cfg.jacobian == "forward"
           else None)
    return Problem(fn, Groups.from_sizes([pt.n_residuals for pt in fit_prep]),
                   LMOptions(h=h), float(terms["tracking_rms"]), jac)


class _Fitted(NamedTuple):
    """A finished search and the rollouts at its result, for the uncertainty."""

    found: SearchOutcome
    params: Any
    order: list  # every PreparedTrial (fit and holdout)
    fit_prep: list  # the fitted ones
    outs: dict  # trial name -> Outputs at the fitted parameters


def _uncertainty(spec, fitted: _Fitted, search_cfg, cfg: FitConfig, model, progress,
                 batch=None):
    """``(values, std, z_std, record)`` of the fitted free parameters (tuning.uncertainty)."""
    best_z, params, prepared = fitted.found.best_z, fitted.params, fitted.order
    fit_prep, outs, pop = fitted.fit_prep, fitted.outs, fitted.found.population
    values = np.asarray(spec.values(params), np.float64)
    nan = np.full(spec.dim, np.nan)
    if not cfg.uncertainty:
        return values, nan, nan, {"kind": None}
    if search_cfg.method in ("gradient", "lm"):
        if progress:
            print(f"uncertainty: {2 * spec.dim} rollouts of {len(fit_prep)} trial(s) for the "
                  "residual Jacobian (--no-uncertainty skips it)...", file=sys.stderr, flush=True)
        r0 = residuals(fit_prep, [outs[pt.name] for pt in fit_prep])
        chunk = None
        if batch is None:
            batch = _jacobian_batch(model, fit_prep, prepared, cfg.settings)
        else:  # LM's batch: its compiled shape
            chunk = _lm_chunk(search_cfg, spec)
        cu = curvature(spec, best_z, r0, batch, fit_prep, progress, chunk)
        z_std, cov_z = np.asarray(cu.std), np.array(cu.cov)
        flat = ~np.isfinite(z_std)
        cov_z[flat, flat] = np.inf
        values, cov, std = delta_method(spec, best_z, cov_z)
        return values, std, z_std, {
            "kind": "curvature", "z_std": z_std, "cov": cov, "scale": cu.scale,
            "eigvals": cu.eigvals, "positive_definite": cu.positive_definite,
            "n_points": int(sum(pt.n_residuals for pt in fit_prep)),
            "note": "Gauss-Newton curvature of the pooled squared tracking error, delta method "
                    "through spec.to_params; assumes independent residuals of one variance "
                    "(too small for autocorrelated measurement noise)"}
    from tuning.population import population_uncertainty

    try:
        z_std = np.asarray(population_uncertainty(pop), np.float64)
    except ValueError:
        z_std = nan
    values, cov, std = delta_method(spec, best_z, np.diag(np.where(np.isfinite(z_std),
                                                                   z_std**2, np.inf)))
    if batch is None:
        batch = _jacobian_batch(model, fit_prep, prepared, cfg.settings)
    return values, std, z_std, {
        "kind": "population", "z_std": z_std, "cov": cov,
        "note": "CMA-ES final search-distribution spread (sigma sqrt(diag C)), delta method "
                "through spec.to_params; a sensitivity measure, not a confidence interval",
        "bounded": _bounded(spec, values, batch, fit_prep, progress)}


def _bounded(spec, values, batch, fit_prep, progress) -> dict:
    """The Gauss-Newton standard errors at ``values`` with the parameters on a bound held
    (:func:`tuning.uncertainty.bounded_curvature`) as the result's record, or the reason they
    could not be computed (a rollout failed at the result or its secants)."""
    from tuning.uncertainty import bounded_curvature

    if progress:
        print(f"uncertainty: {2 * spec.dim + 1} rollouts of {len(fit_prep)} trial(s) for the "
              "Gauss-Newton errors at the result (--no-uncertainty skips it)...",
              file=sys.stderr, flush=True)
    try:
        bc = bounded_curvature(spec, values, batch, fit_prep, progress=progress)
    except ValueError as e:
        return {"error": str(e)}
    return {
        "std": bc.std, "std_ar1": bc.std_ar1, "at_bound": bc.at_bound, "pushes": bc.pushes,
        "slope": bc.slope, "corr": bc.corr, "rho": bc.rho, "n_points": bc.n_points,
        "n_eff": bc.n_eff, "rms_deg": bc.rms, "rollouts": bc.rollouts,
        "note": "Gauss-Newton curvature of the pooled tracking residuals at the result, in each "
                "parameter's bound interval, the parameters on a bound (within 0.5 % of it) "
                "held there; std assumes independent residuals, std_ar1 allows for their lag-1 "
                "autocorrelation rho; pushes: on a bound, and the tracking error falls past it"}


def _trial_reports(order: Sequence[PreparedTrial], sims, held_names, rd: RunDir | None,
                   plots: bool) -> list[TrialReport]:
    plot_dir = None
    if plots and rd is not None:
        plot_dir = rd.path / PLOTS_DIR
        plot_dir.mkdir(exist_ok=True)
    reports = []
    for pt, (o, st, _) in zip(order, sims, strict=True):
        role = "holdout" if pt.name in held_names else "fit"
        rms, iso, comp, onset, held = trial_metrics(pt, o)
        plot = None
        if plot_dir is not None:
            plot = plot_dir / f"{pt.name}.png"
            plot_trial(plot, pt, comp, role, rms, iso)
            plot = str(plot.relative_to(rd.path))
        chans = tuple(c for c, m in zip(CHANNELS, pt.channels, strict=True) if m)
        reports.append(TrialReport(pt.name, role, pt.trial.input_kind, chans, rms, iso,
                                   rollout.STATUS[st], len(pt.t), plot, onset, held,
                                   trial_peaks(pt, comp)))
    return reports


def fit(model: RiderModel, trials: Sequence[Trial | str | Path] | str | Path, spec: ParamSpec,
        search_cfg: SearchConfig = SearchConfig(method="gradient"),
        config: FitConfig = FitConfig(), run: RunConfig = RunConfig()) -> FitReport:
    """Fit ``spec``'s free parameters jointly to ``trials`` (files, a folder, or Trial objects;
    module docstring); ``search_cfg`` says how, ``config`` what, ``run`` where."""
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    if search_cfg.method not in ("gradient", "cmaes", "lm"):
        raise InputError(f"fit: unknown method {search_cfg.method!r}; use gradient, cmaes "
                         "or lm")
    if spec.dim == 0:
        raise InputError("fit: the spec has no free parameters")
    if search_cfg.is_lm:
        lm_terms(config.objective)  # before anything is written or compiled
    trials = _trials(trials)
    fit_set, held = split_holdout(trials, list(config.holdout))
    prepared = {t.name: prepare_trial(model, t, config.settings, config.lead_in, config.relative)
                for t in trials}
    fit_prep = [prepared[t.name] for t in fit_set]
    cfg = _manifest_config(model, trials, held, spec, search_cfg, config, prepared)
    rd = _open_run(run, cfg, trials, search_cfg.seed)
    if not config.objective.tracks or config.objective.t_from is not None:
        raise InputError(f"fit: the objective needs a tracking term ({', '.join(TRACKING)}) "
                         "and the whole recording as its window (t_from=None)")
    loss_batch, loss_single = _losses(spec, model, fit_prep, config.settings, config.objective)
    problem, jbatch = None, None
    if search_cfg.is_lm:
        jbatch = _jacobian_batch(model, fit_prep, list(prepared.values()), config.settings)
        problem = _least_squares(spec, model, fit_prep, list(prepared.values()), search_cfg,
                                 config, jbatch)
    timings["prepare_s"] = time.perf_counter() - t_start

    sub = RunConfig(None if rd is None else rd.subdir(SEARCH_DIR), run.resume, run.progress)
    found = search(spec, search_cfg, sub, loss_batch=loss_batch, loss_single=loss_single,
                   problem=problem)
    timings["search_s"] = found.elapsed_s
    params = spec.to_params(jnp.asarray(found.best_z))

    t0 = time.perf_counter()
    order = [prepared[t.name] for t in trials]
    sims = make_batch(model, [pt.scenario for pt in order], config.settings).simulate(params)
    outs = {pt.name: o for pt, (o, _, _) in zip(order, sims, strict=True)}
    fitted = _Fitted(found, params, order, fit_prep, outs)
    values, std, z_std, unc = _uncertainty(spec, fitted, search_cfg, config, model,
                                           run.progress, jbatch)
    reports = _trial_reports(order, sims, {t.name for t in held}, rd, config.plots)
    timings["report_s"] = time.perf_counter() - t0
    timings["total_s"] = time.perf_counter() - t_start
    report = FitReport(
        method=search_cfg.method, params=params, names=spec.names, values=values, std=std,
        z=found.best_z, z_std=z_std, loss=float(found.best_loss), trials=reports,
        summary=summarise(reports), uncertainty=unc, history=found.history, timings=timings,
        spec=spec, config=cfg["fit"])
    if rd is not None:
        report.result_path = rd.path / RESULT
        text = json.dumps(report.to_dict(), indent=1, allow_nan=False)
        report.result_path.write_text(text + "\n")
        (rd.path / REPORT).write_text(report.table())
    return report

