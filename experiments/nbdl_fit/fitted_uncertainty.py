"""Standard errors of the NBDL fit's parameters, the ones on their bounds held there.

    python experiments/nbdl_fit/fitted_uncertainty.py \
        --out experiments/results/nbdl_fit/fitted_uncertainty

Issue 10 asks for the fitted parameters with their uncertainty. The fit behind ``fitted_params()``
is a CMA-ES search, whose report gives the search's spread, not a standard error, and half of its
21 values sit on a bound, where the search-space curvature of ``mjx-rider fit --method
gradient`` does not apply (its sigmoid is flat there). This script takes the Gauss-Newton
curvature of the pooled head-pitch tracking residuals at ``fitted_params()`` on the shipped rider
in each parameter's own bound interval (``tuning.uncertainty.bounded_curvature``): central secants
inside, one-sided inward near a bound, the parameters on a bound held there. It reports, per
parameter, its standard error assuming independent residuals and the same allowing for the
residuals' lag-1 autocorrelation, its correlations, and for a parameter on a bound whether the
data would move it past the bound.

The residuals are those the fit minimised: the fitted NBDL 8 g and 12 g runs (the fit's
``trials`` with role ``fit``; the held-out six are not used), head pitch relative to onset, the
fit's lead-in and record step, read from the fit's ``result.json``. The NBDL 15 g runs are the
validation set: a trial whose name says 15 g stops the script. float64 (``--float32`` to
compare). Writes ``uncertainty.md``, ``uncertainty.json`` (with versions, inputs and the command)
and ``correlation.png`` into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FIT = ROOT / "experiments/results/nbdl_fit/gpu_2026-12-25_com/ptime10/fit_cmaes/result.json"
DATA = ROOT / "experiments/data/nbdl"


def _args(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--fit", default=str(FIT), help="the fit's result.json (trials, spec, "
                    "settings; default: the fit behind fitted_params())")
    ap.add_argument("--params", default="fitted",
                    help="'fitted' (fitted_params()) or a parameter / result JSON: the point")
    ap.add_argument("--model", default="rider", help="rider model (default: the shipped rider)")
    ap.add_argument("--h", type=float, default=0.01,
                    help="secant step in each bound interval's unit coordinate (default 0.01)")
    ap.add_argument("--bound-tol", type=float, default=0.005,
                    help="within this fraction of its interval a value counts as on its bound "
                         "(default 0.005)")
    ap.add_argument("--float32", action="store_true", help="run in float32 (default float64)")
    return ap.parse_args(argv)


def _shown(path: Path) -> str:
    """``path`` relative to the repository's root where it lies inside it."""
    path = path.resolve()
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def _fit_trials(fit: dict, fit_path: Path) -> list[Path]:
    names = [t["name"] for t in fit["trials"] if t["role"] == "fit"]
    if not names:
        raise SystemExit(f"{fit_path}: no trial with role 'fit'")
    paths = []
    for n in names:
        if "15g" in n:
            raise SystemExit(f"{fit_path}: trial {n} is an NBDL 15 g run, the validation set: "
                             "never fitted or used for the fit's uncertainty")
        p = DATA / f"{n}.csv"
        if not p.is_file():
            raise SystemExit(f"{fit_path}: trial {n}: no file {p}")
        paths.append(p)
    return paths


def _table(spec, bc, names) -> str:
    state = {-1: "on its lower bound", 1: "on its upper bound", 0: "inside"}
    lines = [
        "| parameter | value | bounds | state | std (independent residuals) | std (lag-1 "
        "autocorrelation allowed for) | d(MSE)/d value | the data push it past the bound |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for j, n in enumerate(names):
        f = spec.free[j]
        push = "-" if bc.at_bound[j] == 0 else ("yes" if bc.pushes[j] else "no")
        std = "-" if bc.at_bound[j] else f"{bc.std[j]:.3g}"
        std1 = "-" if bc.at_bound[j] else f"{bc.std_ar1[j]:.3g}"
        lines.append(f"| {n} | {bc.values[j]:.4g} | [{f.lo:g}, {f.hi:g}]{' log' if f.log else ''}"
                     f" | {state[int(bc.at_bound[j])]} | {std} | {std1} | {bc.slope[j]:.3g} | "
                     f"{push} |")
    return "\n".join(lines)


def bound_costs(spec, bc, frac: float = 0.1) -> list[dict]:
    """For each parameter on a bound that the data push against: the mean squared residual's
    change, linearised by its one-sided slope, if that bound moved ``frac`` of the parameter's
    interval outward (in the spec's unit coordinate: log entries by a factor). An estimate of
    what the bound costs the fit, not a rollout past it."""
    import numpy as np

    out = []
    for j in np.flatnonzero(bc.pushes):
        f, v, side = spec.free[j], float(bc.values[j]), int(bc.at_bound[j])
        if f.log:
            moved = v * float(np.exp(frac * np.log(f.hi / f.lo) * side))
        else:
            moved = v + frac * (f.hi - f.lo) * side
        out.append({"name": spec.names[j], "value": v, "moved": moved,
                    "d_mse": float(bc.slope[j] * (moved - v))})
    return out


def _costs_text(costs, rms: float, frac: float) -> str:
    import numpy as np

    if not costs:
        return ""
    mse = rms**2
    lines = ["", f"What each pushed bound costs, linearised: the bound moved {frac:g} of its "
             "interval outward (the mean squared residual's one-sided slope times the move; "
             "not a rollout past the bound)", "",
             "| parameter | on its bound | moved to | d(MSE) (deg^2) | RMS (deg) |",
             "|---|---|---|---|---|"]
    for c in costs:
        lines.append(f"| {c['name']} | {c['value']:.4g} | {c['moved']:.4g} | {c['d_mse']:+.3g} "
                     f"| {np.sqrt(max(mse + c['d_mse'], 0.0)):.3f} |")
    tot = sum(c["d_mse"] for c in costs)
    lines.append(f"| all together | | | {tot:+.3g} | {np.sqrt(max(mse + tot, 0.0)):.3f} |")
    return "\n".join(lines) + "\n"


def _plot(bc, names, path: Path, label: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    inside = np.flatnonzero(bc.at_bound == 0)
    c = bc.corr[np.ix_(inside, inside)]
    fig, ax = plt.subplots(figsize=(1.0 + 0.55 * len(inside), 0.6 + 0.5 * len(inside)))
    im = ax.imshow(c, vmin=-1, vmax=1, cmap="RdBu_r")
    labels = [names[j] for j in inside]
    ax.set_xticks(range(len(inside)), labels, rotation=60, ha="right", fontsize=8)
    ax.set_yticks(range(len(inside)), labels, fontsize=8)
    for a in range(len(inside)):
        for b in range(len(inside)):
            ax.text(b, a, f"{c[a, b]:.2f}", ha="center", va="center", fontsize=6)
    fig.colorbar(im, ax=ax, shrink=0.8, label="correlation")
    ax.set_title(f"{label}: correlations of the parameters inside their bounds\n"
                 "(Gauss-Newton, NBDL 8 g / 12 g fitted runs)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    a = _args(argv)
    if not a.float32:
        os.environ.setdefault("JAX_ENABLE_X64", "1")
    import jax
    import numpy as np

    jax.config.update("jax_enable_x64", not a.float32)
    from mjx_rider import params as rp
    from mjx_rider import provenance, rollout
    from mjx_rider.batch import make_batch
    from mjx_rider.model import load
    from tuning.prepare import prepare_trial
    from tuning.spec import ParamSpec
    from tuning.trials import load_trial
    from tuning.uncertainty import bounded_curvature

    t0 = time.perf_counter()
    fit_path = Path(a.fit)
    fit = json.loads(fit_path.read_text())
    cfg = fit["config"]
    point = rp.fitted_params() if a.params == "fitted" else rp.load(a.params)
    spec = ParamSpec.from_dict({"free": fit["spec"]["free"]}, source=str(fit_path))
    spec = ParamSpec(spec.free, base=point)
    model = load(a.model)
    settings = rollout.Settings(**cfg["settings"])
    paths = _fit_trials(fit, fit_path)
    prepared = [prepare_trial(model, load_trial(p), settings, cfg["lead_in_s"], cfg["relative"])
                for p in paths]
    batch = make_batch(model, [pt.scenario for pt in prepared], settings,
                       pad_to=max(pt.scenario.steps for pt in prepared))
    values = np.asarray(spec.values(point), np.float64)
    print(f"{len(prepared)} fitted runs, {spec.dim} parameters, "
          f"{'float32' if a.float32 else 'float64'}; rolling out...", file=sys.stderr, flush=True)
    try:
        bc = bounded_curvature(spec, values, batch, prepared, h=a.h, bound_tol=a.bound_tol,
                               progress=True)
    except ValueError as e:  # values outside the fit's bounds, or a failed rollout
        raise SystemExit(f"{a.params} against the spec of {fit_path}: {e}") from None
    wall = time.perf_counter() - t0
    names = list(spec.names)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    inside = int(np.sum(bc.at_bound == 0))
    cond = float(bc.eigvals.max() / bc.eigvals.min()) if inside and bc.eigvals.min() > 0 else \
        float("inf")
    label = "`fitted_params()` (the NBDL fit)" if a.params == "fitted" else f"`{a.params}`"
    head = (
        f"# Standard errors of {label}, parameters on a bound held\n\n"
        f"`{' '.join(['python', 'experiments/nbdl_fit/fitted_uncertainty.py', *sys.argv[1:]])}`"
        f"\n\n- point: {'fitted_params()' if a.params == 'fitted' else a.params} on model "
        f"`{a.model}`; residuals: head pitch of the {len(prepared)} fitted NBDL runs "
        f"({', '.join(p.stem for p in paths)}), relative to onset, {cfg['lead_in_s']} s lead-in, "
        f"record every {settings.record_every} steps, as in `{_shown(fit_path)}`\n"
        f"- {bc.n_points} residuals, RMS {bc.rms:.3f} deg; lag-1 autocorrelation {bc.rho:.4f}, "
        f"so about {bc.n_eff:.2g} independent ones (the AR(1) column scales the std by "
        f"{np.sqrt((1 + bc.rho) / (1 - bc.rho)):.1f})\n"
        f"- {inside} parameters inside their bounds, {spec.dim - inside} on a bound (within "
        f"{a.bound_tol:g} of its interval); secant step {a.h:g} of each interval; condition "
        f"number of the inside block's J^T J {cond:.3g}\n"
        f"- {bc.rollouts} parameter sets x {len(prepared)} runs in one batch, "
        f"{'float32' if a.float32 else 'float64'}, {wall:.0f} s wall on "
        f"{jax.devices()[0].device_kind} ({os.cpu_count()} host cores)\n\n")
    costs = bound_costs(spec, bc)
    (out / "uncertainty.md").write_text(head + _table(spec, bc, names) + "\n"
                                        + _costs_text(costs, bc.rms, 0.1))
    rec = {
        "command": sys.argv, "fit": _shown(fit_path), "params": a.params, "model": a.model,
        "trials": [p.name for p in paths], "h": a.h, "bound_tol": a.bound_tol,
        "dtype": "float32" if a.float32 else "float64", "wall_s": wall,
        "environment": provenance.environment_info(),
        "names": names, "values": bc.values.tolist(), "at_bound": bc.at_bound.tolist(),
        "std": [None if not np.isfinite(x) else float(x) for x in bc.std],
        "std_ar1": [None if not np.isfinite(x) else float(x) for x in bc.std_ar1],
        "slope": bc.slope.tolist(), "pushes": bc.pushes.tolist(),
        "corr": [[None if not np.isfinite(x) else float(x) for x in row] for row in bc.corr],
        "rms_deg": bc.rms, "rho": bc.rho, "n_points": bc.n_points, "n_eff": bc.n_eff,
        "eigvals": bc.eigvals.tolist(), "rollouts": bc.rollouts, "bound_costs": costs,
    }
    (out / "uncertainty.json").write_text(json.dumps(rec, indent=1) + "\n")
    if inside:
        _plot(bc, names, out / "correlation.png", label.replace("`", ""))
    print((out / "uncertainty.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
