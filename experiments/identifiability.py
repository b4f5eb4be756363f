"""Identifiability study: can the fit recover known gains, delay and activation dynamics?

    python experiments/identifiability.py [--out experiments/results] [--methods gradient,cmaes,lm]
        [--case full|one|quick] [--noise 0.5] [--seed 0] [--x64]

Synthetic trials are made by the simulator with known parameters (``tuning.fit.synthesize_trial``)
plus Gaussian noise, then fitted by each method (``cmaes``; ``gradient``: Adam through the rollouts;
``lm``: Levenberg-Marquardt on the secant Jacobian, tuning.least_squares; ``lm_forward``: the same
on the Jacobian by ``jax.jacfwd`` through the rollouts; ``gradient_forward``: Adam on the gradient
by ``jax.jacfwd``) from a start away from the truth (every free value scaled by 1.3 or 0.7,
alternately); the table compares fitted with true values, with the
uncertainty each method reports, and gives the tracking RMS (fit and held-out trial), the ISO/TS
18571 rating and the time. Three fit trials load three loops: a 1 g forward sled step (the head
extends: flexors), a 0.4 g braking plateau (the head flexes: extensors) and a 0.4 g left circle (the
head rolls right: left rollers); a 0.7 g forward step is held out. Free: the nine PID gains of the
paper's three loops, the neural delay and the activation / deactivation time constants (12
parameters). The information matrix (Gauss-Newton, at the truth) is printed too: its standard errors
say which parameters the data can pin down at all.

Cases (``--case``):

* ``full`` (default): the four trials and 12 free parameters above; sized for a GPU
  (populations and trials batched in one call each).
* ``one``: ONE trial (the 1 g sled step, 1 s), free the flexor loop's kp, ki, kd and the delay:
  the GPU timing case of a single-trial fit (wall time with compile).
* ``quick``: a CPU-sized smoke run (0.6 s sled, flexor kp, ki and delay, few iterations);
  ``--quick`` is short for it.
* ``smooth``: tests/test_fit.py's identifiability trial (a 0.6 g sled step of 0.5 s after a 0.3 s
  lead-in; free flexor kp, ki and delay), with its truth: the flexor PID at kp 5, ki 14, kd
  0.16, whose loss is smooth, unlike ``one``'s and ``quick``'s at the calibrated gains (their
  delay landscape has a local minimum every millisecond or so, which no local method leaves);
  run it with ``--tau-d 0.005``, as the test does.

Writes ``identifiability_<case>.md`` and ``identifiability_<case>.json`` into ``--out`` (and the
fits' run folders under ``--out/identifiability_runs_<case>``). Not run in CI.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

if TYPE_CHECKING:
    import numpy as np

HERE = Path(__file__).resolve().parent
CASES = ("full", "one", "quick", "smooth")
# default budgets per case (each overridable on the command line)
SIZES = {
    "full": dict(steps=300, lr=0.05, lr_decay=0.99, popsize=48, generations=120),
    "one": dict(steps=150, lr=0.05, lr_decay=0.98, popsize=24, generations=50),
    "quick": dict(steps=25, lr=0.1, lr_decay=0.9, popsize=6, generations=22),
    "smooth": dict(steps=30, lr=0.1, lr_decay=0.9, popsize=12, generations=30),
}
# the smooth case's flexor loop (tests/test_fit.py's truth): gains whose loss is smooth
SMOOTH_FLEXOR = {"kp": 5.0, "ki": 14.0, "kd": 0.16}
try:
    import tuning  # noqa: F401
except ImportError:  # not installed: run from a checkout
    sys.path.insert(0, str(HERE.parent))


def _parse(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(HERE / "results"))
    ap.add_argument("--methods", default="cmaes,gradient")
    ap.add_argument("--noise", type=float, default=0.5, help="measurement noise (deg, i.i.d.)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--record-every", type=int, default=5, help="loss time base (steps)")
    ap.add_argument("--steps", type=int, default=None, help="gradient steps (SIZES)")
    ap.add_argument("--lr", type=float, default=None, help="Adam learning rate (SIZES)")
    ap.add_argument("--lr-decay", type=float, default=None, help="lr factor per step (SIZES)")
    ap.add_argument("--starts", type=int, default=1,
                    help="gradient starts in one batched call (the given start plus draws)")
    ap.add_argument("--lm-steps", type=int, default=30,
                    help="Levenberg-Marquardt iterations at most (it stops when converged)")
    ap.add_argument("--lm-starts", type=int, default=1,
                    help="Levenberg-Marquardt starts in one batched call")
    ap.add_argument("--popsize", type=int, default=None, help="CMA-ES population (SIZES)")
    ap.add_argument("--generations", type=int, default=None, help="CMA-ES generations (SIZES)")
    ap.add_argument("--case", choices=CASES, default="full", help="see the module docstring")
    ap.add_argument("--quick", action="store_true", help="same as --case quick")
    ap.add_argument("--x64", action="store_true", help="float64 (default float32)")
    ap.add_argument("--tau-d", type=float, default=0.0,
                    help="PID derivative filter (s) of truth and fit (0: none, as the paper; "
                         "experiments/delay_zigzag.py shows why >0 helps a gradient fit the delay)")
    ap.add_argument("--bounds", choices=("spec", "truth"), default="spec",
                    help="spec: tuning.spec's gain bounds (KP/KI/KD_BOUNDS); truth: every gain "
                         "and time constant in a range around its true value (bounds_around): "
                         "the calibrated gains sit at 94-99 %% of the spec's kp and ki ranges, "
                         "where the sigmoid map is flat")
    ap.add_argument("--timestep", type=float, default=None,
                    help="the MJCF's time step replaced (s; default its 1 ms). Pair 0.00025 with "
                         "--record-every 20 to keep the 5 ms loss time base "
                         "(experiments/yaw_chatter.py: the active neck is converged at 0.25 ms)")
    ap.add_argument("--resume", action="store_true",
                    help="continue the fits in --out/identifiability_runs_<case> (default: fresh)")
    a = ap.parse_args(argv)
    if a.quick:
        a.case = "quick"
    for k, v in SIZES[a.case].items():
        if getattr(a, k) is None:
            setattr(a, k, v)
    return a


def truth_params(tau_d: float = 0.0, case: str = "full"):
    from mjx_rider import params as rp

    if case == "smooth":
        return rp.from_dict({"flexor": SMOOTH_FLEXOR}, rp.default_params(
            delay=0.03, tau_act=0.01, tau_deact=0.04, tau_d=tau_d))
    return rp.default_params(delay=0.03, tau_act=0.01, tau_deact=0.04, tau_d=tau_d)


def free_entries(case: str):
    from tuning.spec import KD_BOUNDS, KI_BOUNDS, KP_BOUNDS, Free

    if case in ("quick", "smooth"):
        return (Free("flexor.kp", *KP_BOUNDS, log=True), Free("flexor.ki", *KI_BOUNDS),
                Free("delay", 0.0, 0.12))
    if case == "one":
        return (Free("flexor.kp", *KP_BOUNDS, log=True), Free("flexor.ki", *KI_BOUNDS),
                Free("flexor.kd", *KD_BOUNDS), Free("delay", 0.0, 0.12))
    out = []
    for loop in ("flexor", "extensor", "roll"):
        out += [Free(f"{loop}.kp", *KP_BOUNDS, log=True), Free(f"{loop}.ki", *KI_BOUNDS),
                Free(f"{loop}.kd", *KD_BOUNDS)]
    return (*out, Free("delay", 0.0, 0.12), Free("tau_act", 0.002, 0.05, log=True),
            Free("tau_deact", 0.01, 0.2, log=True))


AROUND_LOG = 5.0  # --bounds truth: log-mapped entries in [true / 5, true * 5]
AROUND_LIN = 3.0  # linear ones with a lower bound of 0 in [0, 3 true]


def bounds_around(entries, true):
    """``entries`` with each gain's and time constant's bounds moved around its true value
    (``--bounds truth``): log-mapped ones to ``[true / AROUND_LOG, true * AROUND_LOG]``, linear
    ones from 0 to ``AROUND_LIN * true``, so the truth sits mid-range in the fit's coordinate
    (log: at its centre; linear: at a third) whatever the calibration put it at. The delay keeps
    its physiological [0, 0.12] s. A true value of 0 keeps the entry's bounds."""
    import dataclasses

    out = []
    for e, t in zip(entries, true, strict=True):
        if e.name == "delay" or t <= 0:
            out.append(e)
        elif e.log:
            out.append(dataclasses.replace(e, lo=float(t) / AROUND_LOG, hi=float(t) * AROUND_LOG))
        else:
            out.append(dataclasses.replace(e, lo=0.0, hi=float(t) * AROUND_LIN))
    return tuple(out)


def scenarios(dt: float, case: str):
    """(name, scenario, channels, role) of the synthetic trials."""
    from mjx_rider import scenarios as sc

    lead = 0.5
    if case == "quick":
        return [("sled_1g", sc.sled(dt, lead_in=0.3, accel_g=1.0, t_acc=0.6, t_cruise=0,
                                   t_brake=0), ("pitch",), "fit")]
    if case == "one":
        return [("sled_1g", sc.sled(dt, lead_in=lead, accel_g=1.0, t_acc=1.0, t_cruise=0,
                                   t_brake=0), ("pitch",), "fit")]
    if case == "smooth":
        return [("sled_0.6g", sc.sled(dt, lead_in=0.3, accel_g=0.6, t_acc=0.5, t_cruise=0,
                                     t_brake=0), ("pitch",), "fit")]
    return [
        ("sled_1g", sc.sled(dt, lead_in=lead, accel_g=1.0, t_acc=1.0, t_cruise=0, t_brake=0),
         ("pitch",), "fit"),
        ("braking_0.4g", sc.braking(dt, 0.4, lead_in=lead, duration=1.0, tail=0.5),
         ("pitch",), "fit"),
        ("circle_0.4g", sc.circle(dt, lead_in=lead, lateral_g=0.4, radius=5.0, duration=1.5),
         ("pitch", "roll"), "fit"),
        ("sled_0.7g", sc.sled(dt, lead_in=lead, accel_g=0.7, t_acc=1.2, t_cruise=0, t_brake=0),
         ("pitch",), "holdout"),
    ]


def information_std(model, spec, truth, prepared, settings, noise, pad_to=None):
    """Standard errors of the free values at the truth from J^T J / noise^2 (Gauss-Newton)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from mjx_rider.batch import make_batch
    from tuning.uncertainty import residual_jacobian, secant_steps

    z = np.asarray(spec.from_params(truth), np.float64)
    # the fits' own secant rule (float32: 0.04 in z, above its rounding noise; the delay at
    # least one time step). Until 2026-12-23 this was 0.01 in float32 for every coordinate: the
    # GPU tables of that date read noise (benchmarks/precision_probe.py)
    h = secant_steps(spec, z, model.dt)
    batch = make_batch(model, [pt.scenario for pt in prepared], settings, pad_to=pad_to)
    Jz = residual_jacobian(spec, z, h, batch, prepared)
    Jv = np.asarray(jax.jacfwd(lambda zz: spec.values(spec.to_params(zz)))(jnp.asarray(z)))
    cov_z = np.linalg.pinv(Jz.T @ Jz / noise**2)
    cov = Jv @ cov_z @ Jv.T
    return np.sqrt(np.maximum(np.diag(cov), 0.0))


class Study(NamedTuple):
    """What every step of the study shares (:func:`setup`)."""

    args: argparse.Namespace  # as _parse returns it, budgets filled in
    out: Path
    tag: str  # case (and derivative filter): names the report and the runs folder
    runs: Path  # the fits' run folders, the synthetic trials in runs/trials
    model: object
    settings: object
    truth: object  # the true parameters
    base_spec: object  # the free entries (information matrix)
    spec: object  # the same, starting at `start` (the fits)
    true: np.ndarray  # free values at the truth
    start: np.ndarray
    device: str


class Data(NamedTuple):
    """The synthetic trials and what the data can resolve (:func:`trial_data`)."""

    trials: list
    lead_in: float  # s, common to all trials
    fit_names: list
    holdout: list
    info_std: np.ndarray  # information-matrix standard errors at the truth
    t_synth: float  # s
    t_info: float  # s


def configure_jax(x64: bool) -> None:
    """float64 if asked; the persistent compilation cache, as the CLI: reruns skip compiles."""
    import jax

    if x64:
        jax.config.update("jax_enable_x64", True)
    cache = os.environ.get("MJX_RIDER_JAX_CACHE", str(Path.home() / ".cache" / "mjx_rider_jax"))
    jax.config.update("jax_compilation_cache_dir", cache)  # as the CLI: reruns skip compiles
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def start_values(base_spec, truth):
    """``(true, start)``: the free values at the truth, and the fits' start: each x1.3 / x0.7
    alternately, clipped into the bounds (a quarter of the bounds' sum where the truth is 0)."""
    import numpy as np

    true = np.asarray(base_spec.values(truth), np.float64)
    start = np.clip(true * np.where(np.arange(len(true)) % 2 == 0, 1.3, 0.7),
                    base_spec.lower, base_spec.upper)
    start = np.where(true == 0, 0.25 * (base_spec.lower + base_spec.upper), start)
    return true, start


def setup(a: argparse.Namespace) -> Study:
    """Output folders, model, truth and the free parameters of case ``a.case``."""
    import jax

    from mjx_rider import model as M
    from mjx_rider import rollout
    from tuning.spec import Free, ParamSpec

    out = Path(a.out)
    tag = (a.case + (f"_taud{a.tau_d * 1e3:g}ms" if a.tau_d else "")
           + ("_around" if a.bounds == "truth" else "")
           + (f"_dt{a.timestep * 1e3:g}ms" if a.timestep else ""))
    runs = out / f"identifiability_runs_{tag}"
    (runs / "trials").mkdir(parents=True, exist_ok=True)
    model = M.load("rider", timestep=a.timestep)
    settings = rollout.Settings(record_every=a.record_every)
    truth = truth_params(a.tau_d, a.case)
    base_spec = ParamSpec(free_entries(a.case), base=truth)
    if a.bounds == "truth":
        base_spec = ParamSpec(bounds_around(base_spec.free, base_spec.values(truth)), base=truth)
    true, start = start_values(base_spec, truth)
    spec = ParamSpec(tuple(Free(e.name, e.lo, e.hi, float(x), e.spread, e.log)
                           for e, x in zip(base_spec.free, start, strict=True)), base=truth)
    device = str(jax.devices()[0])
    print(f"device {device}, dtype {jax.numpy.zeros(()).dtype}, {spec.dim} free parameters, "
          f"noise {a.noise} deg", flush=True)
    return Study(a, out, tag, runs, model, settings, truth, base_spec, spec, true, start, device)


def synthesize(st: Study):
    """The synthetic trials of the case, written to ``runs/trials/<name>.csv``:
    ``(trials, lead_in, roles)``."""
    from tuning.synthetic import synthesize_trial

    a = st.args
    trials, lead_ins, roles = [], {}, {}
    cases = scenarios(st.model.dt, a.case)
    n_steps = max(c[1].steps for c in cases)  # one compiled shape for every synthesis
    for i, (name, scen, chans, role) in enumerate(cases):
        tr = synthesize_trial(st.model, st.truth, scen, a.noise, seed=a.seed + i,
                                path=st.runs / "trials" / f"{name}.csv", settings=st.settings,
                                channels=chans, pad_to=n_steps)
        trials.append(tr)
        lead_ins[name] = float(tr.meta["lead_in_s"])
        roles[name] = role
    lead = set(lead_ins.values())
    if len(lead) != 1:
        raise SystemExit(f"trials need one common lead-in, got {lead_ins}")
    return trials, lead.pop(), roles


def trial_data(st: Study) -> Data:
    """Synthesize the trials, then the information-matrix standard errors at the truth."""
    import numpy as np

    from tuning.prepare import prepare_trial

    t0 = time.perf_counter()
    trials, lead_in, roles = synthesize(st)
    t_synth = time.perf_counter() - t0
    holdout = [n for n, r in roles.items() if r == "holdout"]
    fit_names = [n for n, r in roles.items() if r == "fit"]
    prepared_all = [prepare_trial(st.model, t, st.settings, lead_in) for t in trials]
    prepared = [pt for pt in prepared_all if pt.name in fit_names]
    t0 = time.perf_counter()
    # padded as tuning.fit pads its curvature rollouts (all trials' longest): shared compile
    pad_all = max(pt.scenario.steps for pt in prepared_all)
    info_std = information_std(st.model, st.base_spec, st.truth, prepared, st.settings,
                               st.args.noise, pad_all)
    t_info = time.perf_counter() - t0
    print("information-matrix standard errors at the truth:",
          dict(zip(st.spec.names, np.round(info_std, 5))), flush=True)
    return Data(trials, lead_in, fit_names, holdout, info_std, t_synth, t_info)


def _parameter_rows(st: Study, data: Data, results: dict) -> list:
    """The table of fitted against true values, one row per free parameter."""
    true, start = st.true, st.start
    rows = ["| parameter | bounds | true | start | info. std | " + " | ".join(
        f"{m} fitted | {m} rel. err | {m} std" for m in results) + " |",
        "|---|---|---|---|---|" + "---|---|---|" * len(results)]
    lo, hi = st.spec.lower, st.spec.upper
    for i, n in enumerate(st.spec.names):
        cells = [n, f"[{lo[i]:.4g}, {hi[i]:.4g}]", f"{true[i]:.4g}", f"{start[i]:.4g}",
                 f"{data.info_std[i]:.3g}"]
        for m in results:
            r = results[m]["report"]
            rel = r.values[i] / true[i] - 1 if true[i] else float("nan")
            cells += [f"{r.values[i]:.4g}", f"{rel:+.1%}", f"{r.std[i]:.3g}"]
        rows.append("| " + " | ".join(cells) + " |")
    return rows


REACH = 1.05  # "converged": the best loss within 5 % of the loss at the truth


def time_to_loss(history_csv: Path, target: float, offset: float) -> float | None:
    """Wall seconds from the start of the fit call until the search's best loss so far first
    reached ``target``: ``offset`` (the call's time before its search loop) plus that row's
    ``elapsed_s`` in the search's ``history.csv`` (None if never)."""
    import csv

    with open(history_csv, newline="") as f:
        for row in csv.DictReader(f):
            if float(row["best_so_far"]) <= target:
                return offset + float(row["elapsed_s"])
    return None


def truth_loss(st: Study, data: Data) -> float:
    """The fit's loss (tracking_rms, smooth) at the true parameters on the noisy trials: what a
    perfect fit scores. Evaluated after the fits, so that its compile warms none of theirs."""
    import numpy as np

    from tuning.fit import _losses
    from tuning.prepare import prepare_trial

    prep = [prepare_trial(st.model, t, st.settings, data.lead_in) for t in data.trials
            if t.name in data.fit_names]
    loss_batch, _ = _losses(st.base_spec, st.model, prep, st.settings)
    z = np.asarray(st.base_spec.from_params(st.truth), np.float64)[None]
    return float(np.asarray(loss_batch(z))[0])


def _summary_rows(st: Study, results: dict, truth_loss: float | None = None) -> list:
    """The table of the methods: times, loss (and, given the loss at the truth, the wall time
    to within REACH of it), tracking RMS and ISO rating, worst error."""
    import numpy as np

    true = st.true

    def f3(x):
        return "-" if x is None or not np.isfinite(x) else f"{x:.3f}"

    target = None if truth_loss is None else REACH * truth_loss
    summ = ["| method | wall (s) | search (s) | loss (deg) | "
            + ("" if target is None else f"wall to loss <= {target:.3f} (s) | ")
            + "fit RMS (deg) | fit ISO | hold-out RMS (deg) | hold-out ISO | max rel. error |",
            "|---|---|---|---|" + ("" if target is None else "---|") + "---|---|---|---|---|"]
    for m in results:
        r = results[m]["report"]
        fit_s, held = r.summary.get("fit", {}), r.summary.get("holdout", {})
        rel = np.abs(r.values / np.where(true == 0, np.nan, true) - 1)
        reach = ""
        if target is not None:
            t = time_to_loss(st.runs / m / "search" / "history.csv", target,
                             results[m]["elapsed_s"] - r.timings.get("search_s", 0.0))
            reach = ("not reached" if t is None else f"{t:.1f}") + " | "
        summ.append(f"| {m} | {results[m]['elapsed_s']:.0f} | "
                    f"{r.timings.get('search_s', float('nan')):.0f} | {f3(r.loss)} | {reach}"
                    f"{f3(fit_s.get('rms_deg'))} | {f3(fit_s.get('iso'))} | "
                    f"{f3(held.get('rms_deg'))} | {f3(held.get('iso'))} | "
                    f"{np.nanmax(rel):.1%} |")
    return summ


def report_text(st: Study, data: Data, results: dict, truth_loss: float | None = None) -> str:
    """The Markdown report of the fits so far."""
    import jax

    a, model = st.args, st.model
    return "\n".join([
        "# Identifiability of the controller parameters (synthetic trials)", "",
        f"Device {st.device}, {jax.numpy.zeros(()).dtype}, {platform.node()}; model "
        f"{model.path.name}, dt {model.dt:g} s, loss time base "
        f"{a.record_every * model.dt:g} s; noise {a.noise} deg i.i.d.; lead-in {data.lead_in:g} s; "
        f"fit trials {data.fit_names}, held out {data.holdout}. Synthesis {data.t_synth:.0f} s, "
        f"information matrix {data.t_info:.0f} s. 'wall': the whole tuning.fit.fit call, compiles "
        "included (fresh process; cold unless the compilation cache held them); 'search': its "
        "optimiser loop.", "",
        f"Truth: `default_params(delay=0.03, tau_act=0.01, tau_deact=0.04, tau_d={a.tau_d:g})`"
        + (f", flexor {SMOOTH_FLEXOR}" if a.case == "smooth" else "") +
        "; start: each free "
        "value x1.3 / x0.7 alternately (clipped into the bounds). 'info. std': standard error "
        "from the Gauss-Newton information matrix at the truth (what the data can resolve); "
        "'std': the uncertainty the method reports (gradient, lm: curvature at its optimum; "
        "cmaes: final search spread).", "",
        *_parameter_rows(st, data, results), "", *_summary_rows(st, results, truth_loss), "",
        *([] if truth_loss is None else [
            f"Loss at the truth (the true parameters on these noisy trials): {truth_loss:.4f} "
            f"deg. 'wall to loss': seconds from the start of the fit call (compiles included) "
            f"until the search's best loss so far is within {REACH - 1:.0%} of it (from the "
            "search's history.csv).", ""]),
        f"Settings: gradient {a.steps} Adam steps from {a.starts} start(s) in one batched call, "
        f"lr {a.lr} x {a.lr_decay}^k; lm at most {a.lm_steps} Levenberg-Marquardt iterations "
        f"from {a.lm_starts} start(s) (2 x {st.spec.dim} secants and as many damping "
        "candidates per iteration, each set a batched call); cmaes "
        f"popsize {a.popsize}, {a.generations} generations, sigma0 0.3. Command: "
        f"`python experiments/identifiability.py {' '.join(sys.argv[1:])}`.", "",
    ])


def write_report(st: Study, data: Data, results: dict, truth_loss: float | None = None) -> str:
    """Write ``identifiability_<tag>.md`` and ``.json`` into ``--out``; return the Markdown."""
    from mjx_rider import params as rp
    from mjx_rider.provenance import json_clean

    text = report_text(st, data, results, truth_loss)
    out, tag = st.out, st.tag
    out.mkdir(parents=True, exist_ok=True)
    (out / f"identifiability_{tag}.md").write_text(text)
    (out / f"identifiability_{tag}.json").write_text(json.dumps(json_clean({
        "device": st.device, "names": list(st.spec.names), "true": st.true.tolist(),
        "start": st.start.tolist(), "information_std": data.info_std.tolist(),
        "methods": {m: {"elapsed_s": v["elapsed_s"], **v["report"].to_dict()}
                    for m, v in results.items()},
        "params_true": rp.to_dict(st.truth), "bounds": st.args.bounds,
        "lower": st.spec.lower.tolist(), "upper": st.spec.upper.tolist(),
        "truth_loss": truth_loss,
    }), indent=1, allow_nan=False) + "\n")
    return text


def fit_all(st: Study, data: Data, methods: list) -> str:
    """Fit the trials by each method (fresh run folders unless ``--resume``), rewriting the
    report after each (a later one may be cut off); return the last report."""
    from tuning.driver import RunConfig
    from tuning.fit import FitConfig, fit
    from tuning.search import SearchConfig

    a = st.args
    results = {}
    for method in methods:
        base = {"lm_forward": "lm", "gradient_forward": "gradient"}.get(method, method)
        lm = base == "lm"
        run = st.runs / method
        if run.exists() and not a.resume:
            shutil.rmtree(run)
        t0 = time.perf_counter()
        rep = fit(
            st.model, data.trials, st.spec,
            SearchConfig(base, seed=a.seed, steps=a.lm_steps if lm else a.steps,
                         lr=a.lr, lr_decay=a.lr_decay, popsize=a.popsize,
                         generations=a.generations, sigma0=0.3,
                         starts=a.lm_starts if lm else a.starts,
                         jacobian="forward" if method == "lm_forward" else "secant",
                         autodiff="forward" if method == "gradient_forward" else "reverse"),
            FitConfig(holdout=tuple(data.holdout), settings=st.settings, lead_in=data.lead_in),
            RunConfig(run, a.resume),
        )
        elapsed = time.perf_counter() - t0
        results[method] = {"report": rep, "elapsed_s": elapsed}
        print(rep.table(), flush=True)
        text = write_report(st, data, results)  # after each method: a later one may be cut off
    if results:
        text = write_report(st, data, results, truth_loss(st, data))
    return text


def main(argv=None) -> int:
    a = _parse(argv)
    configure_jax(a.x64)
    st = setup(a)
    methods = [m.strip() for m in a.methods.split(",") if m.strip()]
    data = trial_data(st)
    print(fit_all(st, data, methods))
    return 0


if __name__ == "__main__":
    sys.exit(main())
