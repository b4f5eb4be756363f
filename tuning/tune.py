"""Tuning gains on scenarios, always beside the Ziegler-Nichols baseline and the paper.

:func:`tune` minimises an :class:`~tuning.objectives.Objective` over a spec's free parameters on
a list of scenarios by CMA-ES over batched rollouts, by gradient descent through them, takes
the Ziegler-Nichols gains (``method="zn"``), or rates the spec's start values without a search
(``method="rate"``: the base parameters, with ``--init``'s values; "how do these gains do
against ZN on this objective"); it always runs (or loads) the ZN baseline
(:mod:`tuning.zn`) and evaluates both parameter sets on every scenario, for the comparison of
:mod:`tuning.comparison`. With a run folder it writes the manifest, ``zn.json``, the search's
checkpoints and history (``search/``), ``comparison.md`` / ``.json`` / ``.png`` and
``result.json`` (its ``"params"`` key is read by ``mjx-rider simulate --params``).

Two options tie the search to the baseline (``TuneConfig``): ``zn_relative`` weighs each
scenario by 1 / (ZN's objective on it), so the search minimises the mean ratio to ZN and a
scenario with a large objective that no gain set can lower much (the 1.7 g sled, whose flexors
are too weak for it) does not drown the others; ``start_from_zn`` starts the search at the ZN
gains (clipped into the spec's bounds). ``zn_combine`` says how the ratios combine
(``evaluate.scenario_loss``): ``mean`` (the above), ``worst`` (their maximum: below 1 the tuned
gains beat ZN in every scenario, but a scenario that does not set the maximum has no pull on the
search) or ``beat`` (their mean plus a penalty on each ratio above 1: every scenario pulls, and
none may lose to ZN).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from mjx_rider import rollout
from mjx_rider.batch import BatchOptions, stack_params
from mjx_rider.csvio import InputError
from mjx_rider.jsonio import read_json
from mjx_rider.model import RiderModel
from mjx_rider.params import RiderParams, from_dict
from mjx_rider.params import to_dict as params_to_dict
from mjx_rider.provenance import json_clean
from mjx_rider.scenarios import Scenario
from tuning import comparison
from tuning.driver import RunConfig
from tuning.evaluate import check_combine, make_evaluator
from tuning.objectives import Objective
from tuning.runlog import RunDir
from tuning.search import SearchConfig, search
from tuning.spec import ParamSpec

SEARCH_DIR = "search"
ZN_FILE = "zn.json"
RESULT = "result.json"
SEARCHES = ("cmaes", "gradient")  # the methods that search (a search/ folder, its settings)
METHODS = (*SEARCHES, "zn", "rate")
QUIET = BatchOptions(progress=False)


@dataclasses.dataclass(frozen=True)
class ZNConfig:
    """The Ziegler-Nichols baseline: ``points`` kp values per loop (1 .. 1000 1/rad, log),
    ``duration`` (s) of each excitation run, ``load_g`` (g) of its load step; or ``file``, a
    ``zn.json`` to load instead of sweeping."""

    points: int = 16
    duration: float = 1.5
    load_g: float = 0.2
    file: str | None = None


@dataclasses.dataclass(frozen=True)
class TuneConfig:
    """How to tune: ``method`` (``cmaes``, ``gradient``, or ``zn``: take the Ziegler-Nichols
    gains), the search's settings (``search``), the ZN baseline (``zn``), rollout ``settings``
    (``record_every`` sets the objective's time base) and whether to draw ``comparison.png``;
    ``extra`` (more keys for the manifest's config) and ``inputs`` (name -> file, hashed into
    the manifest)."""

    method: str = "cmaes"
    search: SearchConfig = SearchConfig()
    zn: ZNConfig = ZNConfig()
    settings: rollout.Settings = rollout.Settings()
    plots: bool = True
    zn_relative: bool = False  # scenario weights 1 / ZN's objective (module docstring)
    zn_combine: str = "mean"  # how the ratios to ZN combine: mean, worst, beat (docstring)
    start_from_zn: bool = False  # the search starts at the ZN gains
    extra: dict = dataclasses.field(default_factory=dict)
    inputs: dict = dataclasses.field(default_factory=dict)

    def manifest(self, model, scenarios, spec, objective) -> dict:
        """The run's config as the manifest records it (a resume must match it)."""
        return {"tune": {
            "method": self.method, "scenarios": [s.name for s in scenarios],
            "objective": dict(objective.terms), "t_from": objective.t_from,
            "zn_relative": self.zn_relative, "start_from_zn": self.start_from_zn,
            **({"zn_combine": self.zn_combine} if self.zn_combine != "mean" else {}),
            **({"swing_cap": objective.swing_cap, "steady_window_s": objective.steady_window}
               if objective.terms.get("activation_swing", 0) > 0 else {}),
            "spec": spec.to_dict(), "model": str(model.path), "timestep_s": model.dt,
            "record_every": self.settings.record_every, "dtype": str(jnp.zeros(()).dtype),
            "seed": self.search.seed, "zn": dataclasses.asdict(self.zn),
            **(self.search.record() if self.method in SEARCHES else {}), **self.extra,
        }}


@dataclasses.dataclass
class TuneReport:
    """Outcome of :func:`tune`; ``result`` is what ``result.json`` holds."""

    params: RiderParams
    zn_params: RiderParams
    comparison: dict
    result: dict
    history: list

    def markdown(self) -> str:
        return comparison.comparison_markdown(self.comparison)


def _load_zn(src: Path, rd: RunDir | None, log) -> tuple[RiderParams, dict]:
    d = read_json(src, "ZN result")
    if not isinstance(d, dict) or "params" not in d:
        raise InputError(f"{src}: not a ZN result (no 'params' key)")
    log(f"ZN baseline loaded from {src}")
    if rd is not None and src != rd.path / ZN_FILE:
        (rd.path / ZN_FILE).write_text(json.dumps(d, indent=1) + "\n")
    return from_dict(d["params"], source=str(src)), d


def baseline(model: RiderModel, base: RiderParams, zn: ZNConfig, rd: RunDir | None,
             resume: bool, log) -> tuple[RiderParams, dict]:
    """Run, or load (``zn.file`` / a resumed run's ``zn.json``), the Ziegler-Nichols baseline."""
    from tuning.zn import Excitation, ziegler_nichols

    src = Path(zn.file) if zn.file else (rd.path / ZN_FILE if resume and rd else None)
    if src is not None and src.exists():
        return _load_zn(src, rd, log)
    if zn.file:
        raise InputError(f"--zn {zn.file}: no such file")
    if zn.points < 2:
        raise InputError(f"--zn-points must be >= 2, got {zn.points}")
    grid = tuple(np.geomspace(1.0, 1000.0, zn.points))
    log(f"Ziegler-Nichols: sweeping {zn.points} gains per loop (flexor, extensor, roll)...")
    t0 = time.perf_counter()
    res = ziegler_nichols(model, base, kp_grid=grid,
                          load=Excitation(duration=zn.duration, load_g=zn.load_g))
    d = res.to_dict()
    d["elapsed_s"] = time.perf_counter() - t0
    if rd is not None:
        (rd.path / ZN_FILE).write_text(json.dumps(json_clean(d), indent=1) + "\n")
    log(res.summary())
    return res.params, d


def zn_weights(model, scenarios, objective, settings, zn_params,
               normalise: bool = True) -> np.ndarray:
    """Scenario weights 1 / (ZN's objective on the scenario), normalised to mean 1 (with
    ``normalise=False`` the bare ratios' weights, for ``zn_combine`` worst / beat); a scenario
    where ZN fails (+inf) or scores <= 0 gets the mean weight of the others (1 if none)."""
    ev = make_evaluator(model, scenarios, objective, settings, metrics=False, options=QUIET)
    j = np.asarray(ev(stack_params([zn_params])).per_scenario[0], float)
    good = np.isfinite(j) & (j > 0)
    w = np.ones(len(j))
    if good.any():
        w[good] = 1.0 / j[good]
        w[~good] = w[good].mean()
    return w / w.mean() if normalise else w


def _search(spec, method, search_cfg, model, scenarios, objective, settings, rd, run,
            weights=None, combine="mean"):
    """``(tuned params, best loss, history, elapsed s)`` of the search (None for ``zn``)."""
    sub = RunConfig(None if rd is None else rd.subdir(SEARCH_DIR), run.resume, run.progress)
    if method == "cmaes":
        ev = make_evaluator(model, scenarios, objective, settings, weights=weights,
                            combine=combine, metrics=False, options=QUIET)
        found = search(spec, search_cfg, sub, loss_batch=ev.loss_fn_batch(spec))
    else:
        ev = make_evaluator(model, scenarios, objective, settings._replace(checkpoint=True),
                            weights=weights, combine=combine, metrics=False, options=QUIET)
        found = search(spec, search_cfg, sub, loss_single=ev.loss_fn_single(spec),
                       final_eval=True)
    return spec.to_params(jnp.asarray(found.best_z)), found.best_loss, found.history, \
        found.elapsed_s


def _compare(names, scenarios, model, objective, settings, zn_params, tuned, method, plot,
             weights=None, combine="mean"):
    """Evaluate ZN and tuned on every scenario: (evaluation, comparison dict)."""
    ev = make_evaluator(model, scenarios, objective, settings, weights=weights, combine=combine,
                        metrics=True, traces=plot is not None, options=QUIET)
    both = ev(stack_params([from_dict(params_to_dict(zn_params)),
                            from_dict(params_to_dict(tuned))]))
    if plot is not None:
        comparison.plot_comparison(plot, names, ev.infos, both.metrics,
                                   ("ZN", f"tuned ({method})"))
    zn_rows = comparison.metrics_rows(names, both, 0)
    our_rows = comparison.metrics_rows(names, both, 1)
    comp = {
        "method": method, "objective": dict(objective.terms),
        "objective_text": ",".join(f"{k}={v:g}" for k, v in objective.terms.items()),
        "overall": {"zn": float(both.loss[0]), "ours": float(both.loss[1])},
        "scenario_weights": None if weights is None else [float(x) for x in weights],
        **({"combine": combine} if combine != "mean" else {}),
        "paper_zn": comparison.PAPER_ZN,
        "scenarios": {n: {"paper": comparison.PAPER_ACTIVE.get(
            Path(n).stem if n.endswith(".csv") else n, "-"), "zn": zn_rows[n],
            "ours": our_rows[n]} for n in names},
        "source_paper": "shared/docs/SCIENCE.md, 'Scenarios and what the paper reports' "
                        "(the paper's figures 5-12)",
    }
    return both, comp


def tune(model: RiderModel, scenarios: Sequence[Scenario], spec: ParamSpec,
         objective: Objective, config: TuneConfig = TuneConfig(), run: RunConfig = RunConfig(),
         log: Callable[[str], Any] = print) -> TuneReport:
    """Tune ``spec`` on ``scenarios`` (module docstring); ``config`` says how, ``run`` where
    (``run.run_dir``: a RunDir or a folder; None writes nothing)."""
    method, search_cfg, settings = config.method, config.search, config.settings
    if method not in METHODS:
        raise InputError(f"tune: unknown method {method!r}; use one of {', '.join(METHODS)}")
    if objective.needs_reference:
        raise InputError("tune: tracking terms need measured trials; use `mjx-rider fit`")
    check_combine(config.zn_combine, "tune: --zn-relative")
    if config.zn_combine != "mean" and not config.zn_relative:
        raise InputError(f"tune: zn_combine {config.zn_combine!r} combines the ratios to ZN; it "
                         "needs zn_relative (--zn-relative MODE)")
    if method == "rate" and config.start_from_zn:
        raise InputError("tune: method rate rates the given parameters (--base / --init) "
                         "without a search; start_from_zn (--start-from-zn) would rate ZN's")
    names = [s.name for s in scenarios]
    rd = run.run_dir
    if rd is not None:
        rd = rd if isinstance(rd, RunDir) else RunDir(rd)
        rd.write_manifest(config.manifest(model, scenarios, spec, objective),
                          {"search": search_cfg.seed}, config.inputs, resume=run.resume)
        run = dataclasses.replace(run, run_dir=rd)
    zn_params, zn_dict = baseline(model, spec.base, config.zn, rd, run.resume, log)
    weights, combine = None, config.zn_combine
    if config.zn_relative:
        raw = combine != "mean"  # worst / beat compare each ratio with 1
        weights = zn_weights(model, scenarios, objective, settings, zn_params, normalise=not raw)
        log((f"scenario weights 1 / ZN objective (the loss: the ratios to ZN, {combine}): " if raw
             else "scenario weights 1 / ZN objective (mean 1): ")
            + ", ".join(f"{n} {w:.3g}" for n, w in zip(names, weights, strict=True)))
    if config.start_from_zn:
        spec = spec.warm_start({"params": params_to_dict(zn_params)})
    if method == "zn":
        tuned, best_loss, history, elapsed = zn_params, math.nan, [], 0.0
    elif method == "rate":
        tuned = spec.from_values(spec.init_values())
        best_loss, history, elapsed = math.nan, [], 0.0
    else:
        tuned, best_loss, history, elapsed = _search(
            spec, method, search_cfg, model, scenarios, objective, settings, rd, run, weights,
            combine)
    log(f"evaluating ZN and {'the given' if method == 'rate' else 'the tuned'} gains on every "
        "scenario...")
    plot = rd.path / "comparison.png" if config.plots and rd is not None else None
    both, comp = _compare(names, scenarios, model, objective, settings, zn_params, tuned,
                          method, plot, weights, combine)
    values = np.asarray(spec.values(tuned), float)
    result = {
        "params": params_to_dict(tuned), "method": method, "objective": dict(objective.terms),
        "loss": float(both.loss[1]), "search_best_loss": best_loss,
        "zn_loss": float(both.loss[0]), "zn_params": params_to_dict(zn_params),
        "free": {n: {"value": float(v), "lo": e.lo, "hi": e.hi}
                 for n, v, e in zip(spec.names, values, spec.free, strict=True)},
        "scenarios": names, "scenario_weights": comp["scenario_weights"],
        "n_history": len(history), "timings_s": {"search": elapsed},
        "zn_elapsed_s": zn_dict.get("elapsed_s"),
    }
    if rd is not None:
        (rd.path / "comparison.json").write_text(json.dumps(json_clean(comp), indent=1) + "\n")
        (rd.path / "comparison.md").write_text(comparison.comparison_markdown(comp))
        (rd.path / RESULT).write_text(json.dumps(json_clean(result), indent=1) + "\n")
    return TuneReport(tuned, zn_params, comp, result, history)
