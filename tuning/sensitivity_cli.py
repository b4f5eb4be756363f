"""``mjx-rider sensitivity``: argument parsing and the call to the library
(:func:`tuning.sensitivity.sensitivity`); registered by :func:`tuning.commands.add_subcommands`.

Writes into ``--out`` the manifest, ``indices.csv`` / ``indices.json`` / ``report.md``, a figure,
and for sobol / morris the checkpoints (``samples/``) and ``samples.npz``; ``--resume``
continues a killed study from its last chunk (the config must match), ``--force`` starts afresh.
Bad input is one ``InputError`` line (exit code 2), before anything is compiled.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from mjx_rider.csvio import InputError

DEFAULT_OUTPUTS = ("peak_pitch_deg,rms_tilt_deg,settling_time_s,peak_activation.extensor,"
                   "steady_activation.extensor")

EXAMPLES = """examples:
  mjx-rider sensitivity --scenarios braking_0.4g --spec model --method local --out runs/sens_local
  mjx-rider sensitivity --scenarios braking_0.4g --duration 2.5 --spec pid --method morris \\
      --samples 16 --out runs/sens_morris
  mjx-rider --x64 sensitivity --scenarios circle --spec fit --method local --fd-step 1e-5 \\
      --outputs steady_roll_deg,steady_activation.roll_left --out runs/sens_circle
  mjx-rider sensitivity --trials experiments/data/trial_example.csv --spec fit --method local \\
      --outputs tracking_rms_deg,iso.pitch --out runs/sens_fit
  mjx-rider sensitivity --scenarios sled --spec fit --method sobol --samples 4096 \\
      --outputs peak_pitch_deg,rms_tilt_deg,peak_activation.extensor --out runs/sobol_sled
  mjx-rider sensitivity ... --out runs/sobol_sled --resume         (continue a killed study)
  mjx-rider sensitivity --scenarios braking_0.4g --spec experiments/spec_helmet.json \
      --method local --outputs peak_pitch_deg,peak_activation.extensor --out runs/sens_helmet
                                   (a helmet's mass and centre: RiderParams.helmet_mass, _com)
rollouts per scenario: local ~D forward rollouts' work in one call (+2D with --fd-step); sobol
  N(D+2), N(2D+2) with --second-order; morris r(D+1) (D = free parameters of --spec).
outputs: metrics.summary keys over the window from --t-from (deg, s, activation in [0, 1]):
  peak_pitch_deg, peak_roll_deg, peak_tilt_deg, rms_tilt_deg, rms_pitch_deg, steady_pitch_deg,
  steady_roll_deg, settling_time_s, peak_activation.<g>, steady_activation.<g>,
  ripple_activation.<g> (g: flexor, extensor, roll_flex, roll_ext, yaw, roll_left, roll_right),
  effort, ...; settling_time_smooth_s (a usable local slope); with --trials tracking_rms_deg,
  iso.pitch, iso.roll, tracking_iso. Spec files: `mjx-rider formats spec`.
"""


def add_subcommand(sub) -> None:
    """Register ``sensitivity`` on the CLI's subparsers."""
    from mjx_rider.cli import HelpFormatter, add_model_args

    s = sub.add_parser(
        "sensitivity", help="local (AD elasticities), Sobol' or Morris sensitivity of outputs",
        description="Which parameters drive the head's response: the Jacobian of named outputs "
                    "at one parameter set by forward-mode AD, as elasticities d log y / d log p "
                    "(local); Sobol' first-order and total indices (sobol) or Morris "
                    "elementary effects (morris) over the spec's bounds, through SALib, every "
                    "rollout batched, checkpointed per chunk, failures reported per output.",
        epilog=EXAMPLES, formatter_class=HelpFormatter)
    s.add_argument("--method", choices=("local", "sobol", "morris"), default="local",
                   help="local: AD at --base/--init; sobol / morris: over the spec's bounds")
    s.add_argument("--scenarios", default="", metavar="A,B,...",
                   help="comma-separated scenario names or input CSV files (each output is "
                        "reported per scenario)")
    s.add_argument("--trials", nargs="*", default=[], metavar="FILE.csv|DIR",
                   help="measured trials (scenario + reference, as `fit` prepares them): for "
                        "the tracking outputs")
    s.add_argument("--lead-in", type=float, default=1.0, metavar="S",
                   help="settling time simulated before each trial (s)")
    s.add_argument("--duration", type=float, default=None, metavar="S",
                   help="simulate only the first S seconds of each scenario (lead-in "
                        "included); default: whole scenarios")
    s.add_argument("--spec", default="pid", metavar="pid|fit|model|FILE.json",
                   help="the free parameters and their bounds (log entries sampled in log p)")
    s.add_argument("--outputs", default=DEFAULT_OUTPUTS, metavar="NAME,...",
                   help="outputs to study (see below)")
    s.add_argument("--t-from", type=float, default=0.0, metavar="S",
                   help="start of the outputs' window (scenario time, s; 0 drops the lead-in)")
    s.add_argument("--samples", type=int, default=None, metavar="N",
                   help="sobol: base samples N (a power of 2; default 1024); morris: "
                        "trajectories r (default 32); not for local")
    s.add_argument("--seed", type=int, default=0, help="seed of the sampling and bootstrap")
    s.add_argument("--second-order", action="store_true",
                   help="sobol: also second-order indices (N(2D+2) rollouts)")
    s.add_argument("--levels", type=int, default=4, metavar="P",
                   help="morris: grid levels (even)")
    s.add_argument("--resamples", type=int, default=1000, metavar="B",
                   help="bootstrap resamples of the confidence intervals")
    s.add_argument("--conf-level", type=float, default=0.95, metavar="C",
                   help="confidence level of the bootstrap intervals")
    s.add_argument("--failures", choices=("refuse", "drop"), default="refuse",
                   help="an output whose samples include failed worlds: refuse (no indices, "
                        "flagged) or drop (remove the blocks holding failures; indices "
                        "conditional on success, flagged)")
    s.add_argument("--chunk", type=int, default=None, metavar="N",
                   help="parameter sets per checkpointed step (default: what fits the "
                        "accelerator's memory, 64 on the CPU)")
    s.add_argument("--fd-step", type=float, default=None, metavar="H",
                   help="local: also central finite differences with relative step H "
                        "(2D rollouts) beside the AD derivatives")
    add_model_args(s)
    s.add_argument("--record-every", type=int, default=10, metavar="N",
                   help="keep every N-th step: the outputs' time base is N x dt")
    s.add_argument("--base", default=None, metavar="FILE.json",
                   help="parameter JSON for every non-free parameter (and the local point)")
    s.add_argument("--init", default=None, metavar="FILE.json",
                   help="result/params JSON: the local study's point (ParamSpec.warm_start)")
    s.add_argument("--no-plots", action="store_true", help="skip the figure")
    s.add_argument("--out", required=True, metavar="DIR", help="study folder")
    s.add_argument("--resume", action="store_true",
                   help="continue the study in --out from its last checkpoint")
    s.add_argument("--force", action="store_true", help="delete --out and start afresh")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_sensitivity, resumable=True)


def _inputs(a, model, settings):
    """``(scenarios, references, inputs-to-hash)`` from --scenarios and --trials."""
    from tuning import commands

    scens, refs, files = [], [], {}
    if a.scenarios.strip():
        names, scens = commands._scenarios(a, model.dt)
        refs = [None] * len(scens)
        files = {f"scenario:{n}": n for n in names if Path(n).suffix.lower() == ".csv"}
    if a.trials:
        from tuning.prepare import prepare_trial
        from tuning.trials import load_trials

        for t in load_trials(a.trials):
            pt = prepare_trial(model, t, settings, a.lead_in)
            scens.append(pt.scenario)
            refs.append(pt.reference)
            files[f"trial:{t.name}"] = t.path
    if not scens:
        raise InputError("--scenarios / --trials: give at least one scenario or trial")
    seen = [s.name for s in scens]
    if len(set(seen)) != len(seen):
        raise InputError(f"--scenarios / --trials: a name is used twice: {', '.join(seen)}")
    return scens, refs, files


def _run_dir(out: str, resume: bool, force: bool):
    import shutil

    from tuning.runlog import RunDir
    from tuning.sensitivity import RESULT, SAMPLES_DIR

    if force and resume:
        raise InputError("--force and --resume: pick one")
    p = Path(out)
    if force and p.is_dir():
        shutil.rmtree(p)
    if not resume and ((p / RESULT).exists() or (p / SAMPLES_DIR).is_dir()):
        raise InputError(f"{p}: already holds a sensitivity study; pass --resume to continue "
                         "it, --force to start it afresh, or use a new --out folder")
    return RunDir(p)


def cmd_sensitivity(a: argparse.Namespace) -> int:
    from tuning import commands
    from tuning.driver import RunConfig
    from tuning.sensitivity import ModelInputs, SensitivityConfig, sensitivity
    from tuning.sensitivity_problems import check_outputs

    outputs = check_outputs(a.outputs.split(","), bool(a.trials))
    commands._positive(a, "lead_in", "fd_step", "conf_level")
    config = SensitivityConfig(
        method=a.method, samples=a.samples, seed=a.seed, second_order=a.second_order,
        levels=a.levels, resamples=a.resamples, conf_level=a.conf_level, failures=a.failures,
        chunk_size=a.chunk, fd_step=a.fd_step, plots=not a.no_plots,
        extra={"command": "sensitivity", "spec_arg": a.spec, "duration": a.duration})
    config.check()  # before anything is built or compiled
    spec = commands.load_spec(a.spec, a.base, a.init)
    model = commands._load_model(a)
    settings = commands._settings(a)
    scens, refs, files = _inputs(a, model, settings)
    for key, v in (("spec", a.spec), ("base", a.base), ("init", a.init)):
        if v and Path(v).is_file():
            files[key] = v
    config = dataclasses.replace(config, inputs=files)
    inputs = ModelInputs(tuple(scens), outputs, tuple(refs), a.t_from, settings)
    rd = _run_dir(a.out, a.resume, a.force)
    commands._log(f"sensitivity ({a.method}): {len(scens)} scenario(s), {spec.dim} free "
                  f"parameter(s), {len(outputs)} output(s), out {rd.path}")
    report = commands._guard(lambda: sensitivity(model, spec, inputs, config,
                                                 RunConfig(rd, a.resume, not a.no_progress)))
    print(report.markdown())
    commands._log(f"wrote {rd.path}/ ({', '.join(report.files.values())}, manifest.json)")
    return 0
