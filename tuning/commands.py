"""``mjx-rider tune`` and ``mjx-rider fit``: argument parsing and the calls to the library
(:func:`tuning.tune.tune`, :func:`tuning.fit.fit`); registered by ``tuning.cli``, with
``mjx-rider sensitivity`` (:mod:`tuning.sensitivity_cli`).

Both write into ``--out`` a manifest (``tuning.runlog.RunDir``: config, versions, seeds, input
sha256), the search's checkpoints and history (``search/``), ``result.json`` (its ``"params"``
key is read by ``mjx-rider simulate --params`` and ``ParamSpec.warm_start``) and a report;
``--resume`` continues a run from its last checkpoint (the config must match; the budget knobs
``--generations`` / ``--steps`` may grow); ``--force`` starts afresh. Bad input is an
``InputError`` (one line, exit code 2).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mjx_rider.csvio import InputError
from tuning.driver import RunConfig
from tuning.gradient import AUTODIFF
from tuning.search import JACOBIANS, SearchConfig

SPEC_PRESETS = ("pid", "fit", "model")


# ------------------------------------------------------------------------------------------------
# argument helpers
# ------------------------------------------------------------------------------------------------
def parse_objective(text: str) -> dict[str, float]:
    """``"upright_rms=1,effort=0.1"`` -> ``{"upright_rms": 1.0, "effort": 0.1}``."""
    terms: dict[str, float] = {}
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        name, eq, value = part.partition("=")
        name = name.strip()
        if not eq:
            raise InputError(f"--objective: term {part!r} needs a weight, e.g. {name}=1")
        try:
            w = float(value)
        except ValueError:
            raise InputError(f"--objective: weight of {name!r} is not a number: {value!r}"
                             ) from None
        if name in terms:
            raise InputError(f"--objective: term {name!r} given twice")
        terms[name] = w
    if not terms:
        raise InputError("--objective: give at least one term, e.g. upright_rms=1,effort=0.1")
    return terms


def load_spec(name: str, base_file: str | None = None, init_file: str | None = None):
    """A spec preset (pid | fit | model) or a spec JSON file; optional base / warm start."""
    from mjx_rider import params as rp
    from tuning import spec as sp

    base = rp.load(base_file) if base_file else rp.default_params()
    if name in SPEC_PRESETS:
        spec = {"pid": sp.pid_spec, "fit": sp.fit_spec, "model": sp.model_spec}[name](base)
    else:
        p = Path(name)
        if p.suffix.lower() != ".json":
            raise InputError(f"--spec {name!r}: use one of {', '.join(SPEC_PRESETS)} or a spec "
                             ".json file (ParamSpec.save)")
        spec = sp.ParamSpec.load(p)
        if base_file:
            spec = sp.ParamSpec(spec.free, base)
    if init_file:
        spec = spec.warm_start(init_file)
    return spec


def _load_model(a):
    from mjx_rider import model as M

    return M.load(a.model, timestep=a.timestep)


def _settings(a, **kw):
    from mjx_rider import rollout

    if a.record_every < 1:
        raise InputError(f"--record-every must be >= 1, got {a.record_every}")
    return rollout.Settings(record_every=a.record_every, **kw)


def _positive(a, *names):
    for n in names:
        v = getattr(a, n)
        if v is not None and not v > 0:
            raise InputError(f"--{n.replace('_', '-')} must be > 0, got {v}")


def _run_dir(out: str, resume: bool, force: bool = False):
    import shutil

    from tuning.runlog import RunDir

    if force and resume:
        raise InputError("--force and --resume: pick one (--force deletes the run, --resume "
                         "continues it)")
    if force and Path(out).is_dir():
        shutil.rmtree(out)
    run = RunDir(out)
    if not resume and ((run.path / "result.json").exists()
                       or ((run.path / "search").is_dir()  # probed without creating it
                           and run.subdir("search").checkpoint_steps())
                       or (run.path / "zn.json").exists()):
        raise InputError(f"{run.path}: already holds a run; pass --resume to continue it, --force "
                         "to start it afresh, or use a new --out folder")
    return run


def _log(msg: str) -> None:
    from mjx_rider.cli import log

    log(msg)


def _guard(fn):
    """Turn the run folder's refusals into one-line input errors."""
    from tuning.runlog import ConfigMismatchError

    try:
        return fn()
    except ConfigMismatchError as e:
        raise InputError(f"--resume: {e}") from None
    except FileExistsError as e:
        raise InputError(str(e)) from None


def _common(p: argparse.ArgumentParser) -> None:
    from mjx_rider.cli import add_model_args

    add_model_args(p)
    p.add_argument("--record-every", type=int, default=10, metavar="N",
                   help="keep every N-th step of the rollouts: the loss's time base is N x dt "
                        "(e.g. 10 -> 10 ms)")
    p.add_argument("--base", default=None, metavar="FILE.json",
                   help="parameter JSON whose values fill every non-free parameter; default: "
                        "default_params()")
    p.add_argument("--init", default=None, metavar="FILE.json",
                   help="result/params JSON to start from (ParamSpec.warm_start)")
    p.add_argument("--seed", type=int, default=0, help="seed of every random draw")
    p.add_argument("--popsize", type=int, default=16, metavar="N",
                   help="cmaes: population size (parameter sets per generation)")
    p.add_argument("--generations", type=int, default=40, metavar="N",
                   help="cmaes: generations (a --resume may raise it)")
    p.add_argument("--sigma0", type=float, default=0.3, metavar="Z",
                   help="cmaes: initial step size in the spec's unconstrained z (z = logit of "
                        "the position inside the bounds; 0.3 ~ 7 %% of the range)")
    p.add_argument("--steps", type=int, default=100, metavar="N",
                   help="gradient: optimisation steps; lm: iterations at most (it stops when "
                        "converged); a --resume may raise it")
    p.add_argument("--lr", type=float, default=0.05, metavar="Z",
                   help="gradient: Adam learning rate, in z units per step")
    p.add_argument("--lr-decay", type=float, default=1.0, metavar="F",
                   help="gradient: learning rate x F after every step (1: constant)")
    p.add_argument("--clip", type=float, default=1.0, metavar="Z",
                   help="gradient: clip the gradient's global norm to this (0: off)")
    p.add_argument("--autodiff", choices=AUTODIFF, default=AUTODIFF[0],
                   help="gradient: the gradient by reverse mode (jax.value_and_grad) or by "
                        "forward mode (jax.jacfwd: one tangent per free parameter; the same "
                        "gradient, no reverse pass to compile or store: quicker to start for a "
                        "few parameters over long trials)")
    p.add_argument("--restarts", type=int, default=0, metavar="N",
                   help="cmaes: IPOP restarts; gradient, lm: extra random starts")
    p.add_argument("--out", required=True, metavar="DIR", help="run folder")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --out from its last checkpoint")
    p.add_argument("--force", action="store_true",
                   help="delete what --out holds and start afresh")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(resumable=True)


TUNE_EXAMPLES = """examples:
  mjx-rider tune --scenarios sled,circle,braking_0.4g --out runs/tune1
  mjx-rider tune --method cmaes --popsize 32 --generations 60 --objective \\
      upright_rms=1,upright_peak=0.2,effort=0.1,activation_rate=0.2 --out runs/tune2
  mjx-rider tune --method zn --scenarios sled --out runs/zn
  mjx-rider tune --method rate --base my_gains.json --zn runs/zn/zn.json --out runs/rate
      (no search: these gains beside ZN on the objective)
  mjx-rider tune --scenarios sled --duration 3 --out runs/quick     (first 3 s only)
  mjx-rider tune ... --out runs/tune1 --resume                        (continue a killed run)
objective terms (tuning.objectives): upright_rms, upright_peak (deg), effort, settling_time (s),
  activation_bound, activation_rate (1/s), activation_ripple, activation_swing (the largest
  swing of any group about its line in the last 0.5 s at rest and of each phase, above 0.04
  p-p: validate's oscillation rows; with --duration a phase cut short is read over its last
  0.5 s before the cut, which may still be settling); gains are in activation per rad (kp),
  per rad s (ki), s per rad (kd).
"""

FIT_EXAMPLES = """examples:
  mjx-rider fit --trials experiments/data/trial_example.csv --out runs/fit1
  mjx-rider fit --trials trials/ --holdout S03_0.4g --method cmaes --out runs/fit2
  mjx-rider fit --trials trials/ --method lm --out runs/fit4   (Levenberg-Marquardt)
  mjx-rider fit --trials trials/ --spec fit --base plant.json --lead-in 0.5 --out runs/fit3
trial files: `mjx-rider formats trial`; spec files: `mjx-rider formats spec`.
"""


def add_subcommands(sub) -> None:
    """Register ``tune``, ``fit``, ``formats`` and ``sensitivity`` on the CLI's subparsers."""
    from mjx_rider.cli import HelpFormatter

    t = sub.add_parser("tune", help="tune gains on scenarios (cmaes | gradient | zn | rate), "
                       "vs ZN",
                       description="Tune parameters on scenarios by CMA-ES, gradient descent or "
                                   "Ziegler-Nichols; always compared with the ZN baseline and "
                                   "the paper (comparison.md / .json / .png).",
                       epilog=TUNE_EXAMPLES, formatter_class=HelpFormatter)
    # tuning.tune.METHODS, spelt out so that building the parser imports no JAX
    t.add_argument("--method", choices=("cmaes", "gradient", "zn", "rate"), default="cmaes",
                   help="search method; rate: no search, the --base parameters (with --init's "
                        "values) rated beside ZN on the objective")
    t.add_argument("--scenarios", default="sled,circle,braking_0.4g", metavar="A,B,...",
                   help="comma-separated scenario names or input CSV files")
    t.add_argument("--duration", type=float, default=None, metavar="S",
                   help="simulate only the first S seconds of each scenario (lead-in "
                        "included); default: whole scenarios")
    t.add_argument("--spec", default="pid", metavar="pid|fit|model|FILE.json",
                   help="which parameters are free, with bounds (presets or a spec JSON)")
    t.add_argument("--objective", default="upright_rms=1,effort=0.1", metavar="TERM=W,...",
                   help="weighted objective terms (see the examples below)")
    t.add_argument("--t-from", type=float, default=0.0, metavar="S",
                   help="start of the objective's window (s; 0 drops the lead-in)")
    t.add_argument("--zn", default=None, metavar="FILE.json",
                   help="load this ZN result (zn.json) instead of running the ZN sweep")
    t.add_argument("--zn-points", type=int, default=16, metavar="N",
                   help="ZN: number of kp values swept per loop (1 .. 1000 1/rad, log)")
    t.add_argument("--zn-duration", type=float, default=1.5, metavar="S",
                   help="ZN: length of each excitation run (s)")
    t.add_argument("--zn-load-g", type=float, default=0.2, metavar="G",
                   help="ZN: size of the load step (g)")
    t.add_argument("--zn-relative", nargs="?", const="mean", default=None,
                   choices=("mean", "worst", "beat"),
                   help="weigh each scenario by 1 / ZN's objective on it and minimise the "
                        "ratios to ZN: their mean (the default; a scenario no gain set can fix "
                        "does not drown the others), their worst (below 1: better than ZN in "
                        "every scenario), or 'beat': their mean plus 10 x each ratio's excess "
                        "over 1 (every scenario pulls, none may lose to ZN)")
    t.add_argument("--start-from-zn", action="store_true",
                   help="start the search at the ZN gains (clipped into the spec's bounds)")
    t.add_argument("--no-plots", action="store_true", help="skip comparison.png")
    _common(t)
    t.set_defaults(func=cmd_tune)

    f = sub.add_parser("fit", help="fit parameters to experimental trials",
                       description="Fit parameters to measured head kinematics (trial CSV "
                                   "files: `mjx-rider formats trial`) by gradient descent "
                                   "through the rollouts, by CMA-ES or by Levenberg-Marquardt; "
                                   "reports RMS and ISO/TS 18571 per trial, fitted and held out.",
                       epilog=FIT_EXAMPLES, formatter_class=HelpFormatter)
    f.add_argument("--trials", nargs="+", required=True, metavar="FILE.csv|DIR",
                   help="trial CSV files or folders of them")
    f.add_argument("--method", choices=("gradient", "cmaes", "lm"), default="gradient",
                   help="search method (lm: Levenberg-Marquardt on the tracking residuals and "
                        "their secant Jacobian; needs --objective tracking_rms alone)")
    f.add_argument("--jacobian", choices=JACOBIANS, default=JACOBIANS[0],
                   help="lm: the residuals' Jacobian by central secants of batched rollouts, or "
                        "by forward-mode autodiff through them (jax.jacfwd; exact, so it sees "
                        "the delay's 1-step zigzag: give the PID a derivative filter, tau_d)")
    f.add_argument("--holdout", nargs="*", default=[], metavar="NAME",
                   help="trial names (file names without .csv) kept out of the fit, reported")
    f.add_argument("--spec", default="fit", metavar="fit|pid|model|FILE.json",
                   help="which parameters are free, with bounds")
    f.add_argument("--lead-in", type=float, default=1.0, metavar="S",
                   help="settling time simulated before each trial (s; not in the loss)")
    f.add_argument("--relative-angles", action="store_true",
                   help="the measured head angles are changes from each trial's first sample "
                        "(markers zeroed at the start, as in the NBDL sled runs): compare the "
                        "simulated change from that sample")
    f.add_argument("--objective", default="tracking_rms=1", metavar="TERM=W,...",
                   help="the loss: a tracking term (tracking_rms, deg, tracking_peak, deg, "
                        "tracking_peak_time, ms: when the head's peak comes, or tracking_iso) "
                        "plus optional terms: onset_tilt (deg, the head's tilt "
                        "at the trial's first sample: relative angles do not see a head that "
                        "starts bent), onset_activation (the group activations held there above "
                        "5 %%: a fit must not meet its trials braced) and terms over the whole "
                        "recording, lead-in included, "
                        "e.g. tracking_rms=1,activation_ripple=30 (no limit cycle at rest)")
    f.add_argument("--no-uncertainty", action="store_true", help="skip the uncertainty")
    f.add_argument("--no-plots", action="store_true", help="skip the per-trial PNGs")
    _common(f)
    f.set_defaults(func=cmd_fit)

    from tuning import formats, sensitivity_cli

    formats.add_subcommand(sub)
    sensitivity_cli.add_subcommand(sub)


# ------------------------------------------------------------------------------------------------
# configs from arguments
# ------------------------------------------------------------------------------------------------
def _search_config(a, method: str) -> SearchConfig:
    _positive(a, "lr", "sigma0", "popsize", "generations", "steps")
    return SearchConfig(method=method, seed=a.seed, popsize=a.popsize,
                        generations=a.generations, sigma0=a.sigma0, restarts=a.restarts,
                        steps=a.steps, lr=a.lr, lr_decay=a.lr_decay, clip=a.clip or None,
                        starts=1 + a.restarts, jacobian=getattr(a, "jacobian", JACOBIANS[0]),
                        autodiff=getattr(a, "autodiff", AUTODIFF[0]))


def _scenarios(a, dt):
    from mjx_rider import scenarios as sc

    names = [s.strip() for s in a.scenarios.split(",") if s.strip()]
    if not names:
        raise InputError("--scenarios: give at least one scenario")
    if len(set(names)) != len(names):
        raise InputError(f"--scenarios: a scenario is listed twice: {a.scenarios}")
    out = []
    for n in names:
        s = sc.get(n, dt)
        if a.duration is not None:
            s = s.truncated(a.duration)
        rec_t = s.t[:: a.record_every][: s.steps // a.record_every]
        if np.sum(rec_t >= a.t_from - 1e-9) < 2:
            raise InputError(
                f"scenario {n}: no samples in the objective's window (t >= {a.t_from:g} s; the "
                f"scenario runs from {s.t[0]:g} to {s.t[-1]:.3g} s, lead-in included): raise "
                "--duration or lower --t-from")
        out.append(s)
    return names, out


# ------------------------------------------------------------------------------------------------
# the commands
# ------------------------------------------------------------------------------------------------
def cmd_fit(a: argparse.Namespace) -> int:
    from tuning.fit import FitConfig, fit
    from tuning.trials import load_trials, split_holdout

    trials = load_trials(a.trials)  # bad files fail here, before anything is compiled
    split_holdout(trials, a.holdout)
    search_cfg = _search_config(a, a.method)
    spec = load_spec(a.spec, a.base, a.init)
    model = _load_model(a)
    from tuning.objectives import TRACKING, Objective

    objective = Objective(parse_objective(a.objective), t_from=None)
    if not objective.tracks:
        raise InputError(f"--objective {a.objective!r}: a fit needs a tracking term "
                         f"({', '.join(TRACKING)})")
    if search_cfg.is_lm:
        from tuning.fit import lm_terms

        lm_terms(objective)  # before the run folder is made
    if a.relative_angles and not objective.terms.get("onset_tilt", 0) > 0:
        _log("note: --relative-angles compares changes from each trial's first sample, so the "
             "loss does not see where the head starts: a fit can start it bent (pre-flexed by "
             "co-contraction) and flex less from there; add onset_tilt=1 to --objective (the "
             "report lists the tilt per trial)")
    config = FitConfig(holdout=tuple(a.holdout), settings=_settings(a), lead_in=a.lead_in,
                       relative=a.relative_angles, objective=objective,
                       uncertainty=not a.no_uncertainty, plots=not a.no_plots,
                       extra={"command": "fit", "spec_arg": a.spec})
    rd = _run_dir(a.out, a.resume, a.force)
    _log(f"fit ({a.method}): {len(trials)} trial(s), {spec.dim} free parameter(s), "
         f"dt = {model.dt:g} s, out {rd.path}")
    report = _guard(lambda: fit(model, trials, spec, search_cfg, config,
                                RunConfig(rd, a.resume, not a.no_progress)))
    print(report.table())
    _log(f"wrote {rd.path}/ (result.json, report.md, plots/, search/, manifest.json)")
    return 0


def _tune_inputs(a, names) -> dict:
    inputs = {f"scenario:{n}": n for n in names if Path(n).suffix.lower() == ".csv"}
    for key, v in (("spec", a.spec), ("base", a.base), ("init", a.init), ("zn", a.zn)):
        if v and Path(v).is_file():
            inputs[key] = v
    return inputs


def cmd_tune(a: argparse.Namespace) -> int:
    from tuning.objectives import Objective
    from tuning.tune import SEARCHES, TuneConfig, ZNConfig, tune

    terms = parse_objective(a.objective)
    objective = Objective(terms, t_from=a.t_from)
    if objective.needs_reference:
        raise InputError("--objective: tracking terms need measured trials; use `mjx-rider fit`")
    _positive(a, "zn_duration", "zn_load_g")
    search_cfg = _search_config(a, "gradient" if a.method == "gradient" else "cmaes")
    spec = load_spec(a.spec, a.base, a.init)
    model = _load_model(a)
    names, scenarios = _scenarios(a, model.dt)
    rd = _run_dir(a.out, a.resume, a.force)
    _log(f"tune ({a.method}): {len(scenarios)} scenario(s) {names}, {spec.dim} free "
         f"parameter(s), objective {terms}, out {rd.path}")
    zn = ZNConfig(points=a.zn_points, duration=a.zn_duration, load_g=a.zn_load_g, file=a.zn)
    config = TuneConfig(a.method, search_cfg, zn, _settings(a), plots=not a.no_plots,
                        zn_relative=a.zn_relative is not None,
                        zn_combine=a.zn_relative or "mean", start_from_zn=a.start_from_zn,
                        extra={"command": "tune", "spec_arg": a.spec, "duration": a.duration},
                        inputs=_tune_inputs(a, names))
    report = _guard(lambda: tune(model, scenarios, spec, objective, config,
                                 RunConfig(rd, a.resume, not a.no_progress), log=_log))
    print(report.markdown())
    searched = "search/, " if a.method in SEARCHES else ""
    _log(f"wrote {rd.path}/ (result.json, comparison.md/json/png, zn.json, {searched}"
         "manifest.json)")
    return 0
