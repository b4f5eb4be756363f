"""Identifiability study: can the fit recover known gains, delay and activation dynamics?

    python experiments/identifiability.py [--out experiments/results] [--methods gradient,cmaes]
        [--case full|one|quick] [--noise 0.5] [--seed 0] [--x64]

Synthetic trials are made by the simulator with known parameters (``tuning.fit.synthesize_trial``)
plus Gaussian noise, then fitted by both methods from a start away from the truth (every free
value scaled by 1.3 or 0.7, alternately); the table compares fitted with true values, with the
uncertainty each method reports, and gives the tracking RMS (fit and held-out trial), the
ISO/TS 18571 rating and the time. Three fit trials load three loops: a 1 g forward sled step
(the head extends: flexors), a 0.4 g braking plateau (the head flexes: extensors) and a 0.4 g
left circle (the head rolls right: left rollers); a 0.7 g forward step is held out. Free: the
nine PID gains of the paper's three loops, the neural delay and the activation / deactivation
time constants (12 parameters). The information matrix (Gauss-Newton, at the truth) is printed
too: its standard errors say which parameters the data can pin down at all.

Cases (``--case``):

* ``full`` (default): the four trials and 12 free parameters above; sized for a GPU
  (populations and trials batched in one call each).
* ``one``: ONE trial (the 1 g sled step, 1 s), free the flexor loop's kp, ki, kd and the delay:
  the GPU timing case of a single-trial fit (wall time with compile).
* ``quick``: a CPU-sized smoke run (0.6 s sled, flexor kp, ki and delay, few iterations);
  ``--quick`` is short for it.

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

HERE = Path(__file__).resolve().parent
CASES = ("full", "one", "quick")
# default budgets per case (each overridable on the command line)
SIZES = {
    "full": dict(steps=300, lr=0.05, lr_decay=0.99, popsize=48, generations=120),
    "one": dict(steps=150, lr=0.05, lr_decay=0.98, popsize=24, generations=50),
    "quick": dict(steps=25, lr=0.1, lr_decay=0.9, popsize=6, generations=22),
}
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
    ap.add_argument("--popsize", type=int, default=None, help="CMA-ES population (SIZES)")
    ap.add_argument("--generations", type=int, default=None, help="CMA-ES generations (SIZES)")
    ap.add_argument("--case", choices=CASES, default="full", help="see the module docstring")
    ap.add_argument("--quick", action="store_true", help="same as --case quick")
    ap.add_argument("--x64", action="store_true", help="float64 (default float32)")
    ap.add_argument("--tau-d", type=float, default=0.0,
                    help="PID derivative filter (s) of truth and fit (0: none, as the paper; "
                         "experiments/delay_zigzag.py shows why >0 helps a gradient fit the delay)")
    ap.add_argument("--resume", action="store_true",
                    help="continue the fits in --out/identifiability_runs_<case> (default: fresh)")
    a = ap.parse_args(argv)
    if a.quick:
        a.case = "quick"
    return a


def truth_params(tau_d: float = 0.0):
    from mjx_rider import params as P

    return P.default_params(delay=0.03, tau_act=0.01, tau_deact=0.04, tau_d=tau_d)


def free_entries(case: str):
    from tuning.spec import KD_BOUNDS, KI_BOUNDS, KP_BOUNDS, Free

    if case == "quick":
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


def scenarios(dt: float, case: str):
    """(name, scenario, channels, role) of the synthetic trials."""
    from mjx_rider import scenarios as S

    lead = 0.5
    if case == "quick":
        return [("sled_1g", S.sled(dt, lead_in=0.3, accel_g=1.0, t_acc=0.6, t_cruise=0,
                                   t_brake=0), ("pitch",), "fit")]
    if case == "one":
        return [("sled_1g", S.sled(dt, lead_in=lead, accel_g=1.0, t_acc=1.0, t_cruise=0,
                                   t_brake=0), ("pitch",), "fit")]
    return [
        ("sled_1g", S.sled(dt, lead_in=lead, accel_g=1.0, t_acc=1.0, t_cruise=0, t_brake=0),
         ("pitch",), "fit"),
        ("braking_0.4g", S.braking(dt, 0.4, lead_in=lead, duration=1.0, tail=0.5),
         ("pitch",), "fit"),
        ("circle_0.4g", S.circle(dt, lead_in=lead, lateral_g=0.4, radius=5.0, duration=1.5),
         ("pitch", "roll"), "fit"),
        ("sled_0.7g", S.sled(dt, lead_in=lead, accel_g=0.7, t_acc=1.2, t_cruise=0, t_brake=0),
         ("pitch",), "holdout"),
    ]


def information_std(model, spec, truth, prepared, settings, noise, pad_to=None):
    """Standard errors of the free values at the truth from J^T J / noise^2 (Gauss-Newton)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from tuning import fit as F

    z = np.asarray(spec.from_params(truth), np.float64)
    h = np.full(spec.dim, 1e-3 if jnp.zeros(()).dtype == jnp.float64 else 1e-2)
    Jz = F.residual_jacobian(spec, z, h, model, settings, prepared, pad_to=pad_to)
    Jv = np.asarray(jax.jacfwd(lambda zz: spec.values(spec.to_params(zz)))(jnp.asarray(z)))
    cov_z = np.linalg.pinv(Jz.T @ Jz / noise**2)
    cov = Jv @ cov_z @ Jv.T
    return np.sqrt(np.maximum(np.diag(cov), 0.0))


def main(argv=None) -> int:
    a = _parse(argv)
    import jax

    if a.x64:
        jax.config.update("jax_enable_x64", True)
    cache = os.environ.get("MJX_RIDER_JAX_CACHE", str(Path.home() / ".cache" / "mjx_rider_jax"))
    jax.config.update("jax_compilation_cache_dir", cache)  # as the CLI: reruns skip compiles
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    import numpy as np

    from mjx_rider import model as M
    from mjx_rider import params as P
    from mjx_rider import rollout as R
    from tuning import fit as F
    from tuning.spec import Free, ParamSpec

    out = Path(a.out)
    tag = a.case + (f"_taud{a.tau_d * 1e3:g}ms" if a.tau_d else "")
    runs = out / f"identifiability_runs_{tag}"
    trials_dir = runs / "trials"
    trials_dir.mkdir(parents=True, exist_ok=True)
    methods = [m.strip() for m in a.methods.split(",") if m.strip()]
    model = M.load("rider")
    settings = R.Settings(record_every=a.record_every)
    truth = truth_params(a.tau_d)
    entries = free_entries(a.case)
    base_spec = ParamSpec(entries, base=truth)
    true = np.asarray(base_spec.values(truth), np.float64)
    start = np.clip(true * np.where(np.arange(len(true)) % 2 == 0, 1.3, 0.7),
                    base_spec.lower, base_spec.upper)
    start = np.where(true == 0, 0.25 * (base_spec.lower + base_spec.upper), start)
    spec = ParamSpec(tuple(Free(e.name, e.lo, e.hi, float(x), e.spread, e.log)
                           for e, x in zip(base_spec.free, start, strict=True)), base=truth)
    for k, v in SIZES[a.case].items():
        if getattr(a, k) is None:
            setattr(a, k, v)
    device = str(jax.devices()[0])
    print(f"device {device}, dtype {jax.numpy.zeros(()).dtype}, {spec.dim} free parameters, "
          f"noise {a.noise} deg", flush=True)

    t0 = time.perf_counter()
    trials, lead_ins, roles = [], {}, {}
    cases = scenarios(model.dt, a.case)
    n_steps = max(c[1].steps for c in cases)  # one compiled shape for every synthesis
    for i, (name, scen, chans, role) in enumerate(cases):
        tr = F.synthesize_trial(model, truth, scen, a.noise, seed=a.seed + i,
                                path=trials_dir / f"{name}.csv", settings=settings,
                                channels=chans, pad_to=n_steps)
        trials.append(tr)
        lead_ins[name] = float(tr.meta["lead_in_s"])
        roles[name] = role
    t_synth = time.perf_counter() - t0
    lead = set(lead_ins.values())
    if len(lead) != 1:
        raise SystemExit(f"trials need one common lead-in, got {lead_ins}")
    lead_in = lead.pop()
    holdout = [n for n, r in roles.items() if r == "holdout"]
    fit_names = [n for n, r in roles.items() if r == "fit"]
    prepared_all = [F.prepare_trial(model, t, settings, lead_in) for t in trials]
    prepared = [pt for pt in prepared_all if pt.name in fit_names]
    t0 = time.perf_counter()
    # padded as fit_trials pads its curvature rollouts (all trials' longest): shared compile
    pad_all = max(pt.scenario.steps for pt in prepared_all)
    info_std = information_std(model, base_spec, truth, prepared, settings, a.noise, pad_all)
    t_info = time.perf_counter() - t0
    print("information-matrix standard errors at the truth:",
          dict(zip(spec.names, np.round(info_std, 5))), flush=True)

    def write_report(results):
        rows = ["| parameter | true | start | info. std | " + " | ".join(
            f"{m} fitted | {m} rel. err | {m} std" for m in results) + " |",
            "|---|---|---|---|" + "---|---|---|" * len(results)]
        for i, n in enumerate(spec.names):
            cells = [n, f"{true[i]:.4g}", f"{start[i]:.4g}", f"{info_std[i]:.3g}"]
            for m in results:
                r = results[m]["report"]
                rel = r.values[i] / true[i] - 1 if true[i] else float("nan")
                cells += [f"{r.values[i]:.4g}", f"{rel:+.1%}", f"{r.std[i]:.3g}"]
            rows.append("| " + " | ".join(cells) + " |")

        def f3(x):
            return "-" if x is None or not np.isfinite(x) else f"{x:.3f}"

        summ = ["| method | wall (s) | search (s) | loss (deg) | fit RMS (deg) | fit ISO | "
                "hold-out RMS (deg) | hold-out ISO | max rel. error |",
                "|---|---|---|---|---|---|---|---|---|"]
        for m in results:
            r = results[m]["report"]
            fit_s, held = r.summary.get("fit", {}), r.summary.get("holdout", {})
            rel = np.abs(r.values / np.where(true == 0, np.nan, true) - 1)
            summ.append(f"| {m} | {results[m]['elapsed_s']:.0f} | "
                        f"{r.timings.get('search_s', float('nan')):.0f} | {f3(r.loss)} | "
                        f"{f3(fit_s.get('rms_deg'))} | {f3(fit_s.get('iso'))} | "
                        f"{f3(held.get('rms_deg'))} | {f3(held.get('iso'))} | "
                        f"{np.nanmax(rel):.1%} |")
        text = "\n".join([
            "# Identifiability of the controller parameters (synthetic trials)", "",
            f"Device {device}, {jax.numpy.zeros(()).dtype}, {platform.node()}; model "
            f"{model.path.name}, dt {model.dt:g} s, loss time base "
            f"{a.record_every * model.dt:g} s; noise {a.noise} deg i.i.d.; lead-in {lead_in:g} s; "
            f"fit trials {fit_names}, held out {holdout}. Synthesis {t_synth:.0f} s, information "
            f"matrix {t_info:.0f} s. 'wall': the whole fit_trials call, compiles included (fresh "
            "process; cold unless the compilation cache held them); 'search': its optimiser "
            "loop.", "",
            f"Truth: `default_params(delay=0.03, tau_act=0.01, tau_deact=0.04, tau_d={a.tau_d:g})`"
            "; start: each free "
            "value x1.3 / x0.7 alternately (clipped into the bounds). 'info. std': standard error "
            "from the Gauss-Newton information matrix at the truth (what the data can resolve); "
            "'std': the uncertainty the method reports (gradient: curvature at its optimum; "
            "cmaes: final search spread).", "",
            *rows, "", *summ, "",
            f"Settings: gradient {a.steps} Adam steps, lr {a.lr} x {a.lr_decay}^k; cmaes "
            f"popsize {a.popsize}, {a.generations} generations, sigma0 0.3. Command: "
            f"`python experiments/identifiability.py {' '.join(sys.argv[1:])}`.", "",
        ])
        out.mkdir(parents=True, exist_ok=True)
        (out / f"identifiability_{tag}.md").write_text(text)
        (out / f"identifiability_{tag}.json").write_text(json.dumps(F._finite_or_none({
            "device": device, "names": list(spec.names), "true": true.tolist(),
            "start": start.tolist(), "information_std": info_std.tolist(),
            "methods": {m: {"elapsed_s": v["elapsed_s"], **v["report"].to_dict()}
                        for m, v in results.items()},
            "params_true": P.to_dict(truth),
        }), indent=1, allow_nan=False) + "\n")
        return text

    results = {}
    for method in methods:
        run = runs / method
        if run.exists() and not a.resume:
            shutil.rmtree(run)
        t0 = time.perf_counter()
        rep = F.fit_trials(
            model, trials, spec, method, holdout=holdout, seed=a.seed, run_dir=run,
            resume=a.resume, settings=settings, lead_in=lead_in,
            steps=a.steps, lr=a.lr, lr_decay=a.lr_decay, popsize=a.popsize,
            generations=a.generations, sigma0=0.3,
        )
        elapsed = time.perf_counter() - t0
        results[method] = {"report": rep, "elapsed_s": elapsed}
        print(rep.table(), flush=True)
        text = write_report(results)  # after each method: a later one may be cut off

    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
