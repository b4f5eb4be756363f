"""Sensitivity studies: which parameters drive the head's response, locally and globally.

:func:`sensitivity` studies the rider model (scenarios, named outputs, a :class:`ParamSpec`'s
free parameters); :func:`study` runs the same pipeline on any :class:`Problem` (the analytic test
functions of the tests go through it too). Three methods:

* ``local``: the Jacobian of the outputs at one parameter set by forward-mode automatic
  differentiation, as elasticities ``d log y / d log p`` beside the raw derivatives
  (:mod:`tuning.sensitivity_local`); one compiled call, ~D rollouts' work.
* ``sobol``: Sobol' first-order and total indices with bootstrap intervals (Saltelli 2002/2010,
  Jansen 1999, through SALib); ``N (D + 2)`` rollouts per scenario (``N (2D + 2)`` with
  ``second_order``) for N base samples.
* ``morris``: elementary effects ``mu*``, ``mu``, ``sigma`` (Morris 1991, Campolongo et al.
  2007, through SALib); ``r (D + 1)`` rollouts per scenario for r trajectories.

The global methods sample the spec's bounds in its unit coordinates (log entries uniform in
log p), evaluate every row through the batch layer, checkpoint after every chunk and resume
(:mod:`tuning.sensitivity_global`: failures, convergence). With a run folder a study writes
``manifest.json``, ``indices.csv`` / ``indices.json`` / ``report.md`` (one row per output and
parameter), a figure (``tornado.png``, ``sobol.png`` or ``morris.png``) and, for the global
methods, ``samples/`` (checkpoints, ``history.csv``) and ``samples.npz`` (unit coordinates,
values, outputs and statuses of every row).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from mjx_rider.csvio import InputError
from mjx_rider.model import RiderModel
from mjx_rider.provenance import json_clean
from tuning import sensitivity_global as sg
from tuning import sensitivity_local as sl
from tuning import sensitivity_plots as splots
from tuning.driver import RunConfig
from tuning.runlog import RunDir
from tuning.sensitivity_problems import (
    ModelInputs,
    Problem,
    Space,
    ishigami_problem,
    model_problem,
    output_names,
)

__all__ = [
    "METHODS",
    "ModelInputs",
    "Problem",
    "SensitivityConfig",
    "SensitivityReport",
    "Space",
    "ishigami_problem",
    "model_problem",
    "output_names",
    "sensitivity",
    "study",
]

METHODS = ("local", "sobol", "morris")
DEFAULT_SAMPLES = {"sobol": 1024, "morris": 32}
SAMPLES_DIR = "samples"
RESULT = "indices.json"
FIGURES = {"local": "tornado.png", "sobol": "sobol.png", "morris": "morris.png"}


@dataclasses.dataclass(frozen=True)
class SensitivityConfig:
    """How to study: ``method`` (local | sobol | morris) and its settings (``samples``: Sobol'
    base samples N, a power of 2, or Morris trajectories r, default ``DEFAULT_SAMPLES``;
    ``seed``, ``second_order``, ``levels``, ``resamples``, ``conf_level``, ``failures``,
    ``chunk_size``: :class:`tuning.sensitivity_global.GlobalConfig`; ``at``, ``fd_step``:
    :class:`tuning.sensitivity_local.LocalConfig`), ``plots`` (draw the figure), ``extra``
    (more keys for the manifest's config) and ``inputs`` (name -> file, hashed into it)."""

    method: str = "local"
    samples: int | None = None
    seed: int = 0
    second_order: bool = False
    levels: int = 4
    resamples: int = 1000
    conf_level: float = 0.95
    failures: str = "refuse"
    chunk_size: int | None = None
    at: tuple[float, ...] | None = None
    fd_step: float | None = None
    plots: bool = True
    extra: dict = dataclasses.field(default_factory=dict)
    inputs: dict = dataclasses.field(default_factory=dict)

    def check(self) -> None:
        if self.method not in METHODS:
            raise InputError(f"--method {self.method!r}: use one of {', '.join(METHODS)}")
        if self.method == "local":
            if self.samples is not None:
                raise InputError("--samples: the local method takes no samples (it "
                                 "differentiates at one point); use --method sobol|morris")
        else:
            self.global_config().check()

    def global_config(self) -> sg.GlobalConfig:
        n = DEFAULT_SAMPLES.get(self.method, 0) if self.samples is None else int(self.samples)
        return sg.GlobalConfig(self.method, n, self.seed, self.second_order, self.levels,
                               self.resamples, self.conf_level, self.failures, self.chunk_size)

    def local_config(self) -> sl.LocalConfig:
        return sl.LocalConfig(self.at, self.fd_step)

    def record(self) -> dict:
        if self.method == "local":
            rec = {"method": "local", "at": self.at, "fd_step": self.fd_step}
        else:
            rec = self.global_config().record()
        return {**rec, **self.extra}


@dataclasses.dataclass
class SensitivityReport:
    """Outcome of a study: one row per (output, parameter) in ``rows`` (the table of
    ``indices.csv``), per-output ``failures`` ({output: {"count", "rows"}}; global methods) and
    ``convergence`` ({output: {"converged", "max_abs_diff"}}), the full ``result``
    (:class:`~tuning.sensitivity_local.LocalResult` or
    :class:`~tuning.sensitivity_global.GlobalResult`), ``rollouts`` (parameter sets evaluated)
    and ``timings``."""

    method: str
    params: tuple[str, ...]
    outputs: tuple[str, ...]
    rows: list[dict]
    result: Any
    space: Space
    rollouts: int
    failures: dict
    convergence: dict
    timings: dict
    config: dict
    files: dict = dataclasses.field(default_factory=dict)

    def to_dict(self) -> dict:
        return json_clean({
            "method": self.method, "params": self.space.to_dict(), "outputs": list(self.outputs),
            "rollouts": self.rollouts, "rows": self.rows, "failures": self.failures,
            "convergence": self.convergence, "timings_s": self.timings, "config": self.config,
            "files": self.files})

    def csv_text(self) -> str:
        header: list[str] = []
        for r in self.rows:
            header += [k for k in r if k not in header]
        buf = io.StringIO()
        w = csv.DictWriter(buf, header, lineterminator="\n")
        w.writeheader()
        for r in self.rows:
            w.writerow({k: _cell(r.get(k)) for k in header})
        return buf.getvalue()

    def markdown(self) -> str:
        """The table as Markdown, a line per output for failures and convergence."""
        cols = {"local": ("y", "p", "dy_dp", "elasticity", "dy_du", "flag"),
                "sobol": ("S1", "S1_conf", "ST", "ST_conf", "S1_half", "ST_half", "ST_diff",
                          "flag"),
                "morris": ("mu_star", "mu_star_conf", "mu", "sigma", "mu_star_half",
                           "mu_star_diff", "flag")}[self.method]
        lines = [f"# Sensitivity ({self.method}): {len(self.params)} parameters, "
                 f"{len(self.outputs)} outputs, {self.rollouts} parameter sets", "",
                 "| output | parameter | " + " | ".join(cols) + " |",
                 "|---|---|" + "---|" * len(cols)]
        for r in self.rows:
            cells = [_fmt(r.get(c)) for c in cols]
            lines.append(f"| {r['output']} | {r['parameter']} | " + " | ".join(cells) + " |")
        for o in self.outputs:
            f = self.failures.get(o)
            c = self.convergence.get(o)
            if f and f["count"]:
                lines.append(f"\n- {o}: {f['count']} failed sample(s), rows "
                             f"{f['rows'][:20]}{' ...' if f['count'] > 20 else ''}")
            if c is not None:
                lines.append(f"- {o}: converged (N/2 vs N within the bootstrap interval): "
                             f"{c['converged']}, max |difference| {_fmt(c['max_abs_diff'])}")
        return "\n".join(lines) + "\n"


def _cell(v):
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, np.integer):
        return int(v)
    return "" if v is None else v


def _fmt(v) -> str:
    if isinstance(v, (float, np.floating)):
        return "nan" if not np.isfinite(v) else f"{float(v):.4g}"
    return "" if v is None else str(v)


def _write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (a temporary file, then ``os.replace``)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)


# ------------------------------------------------------------------------------------------------
# the study
# ------------------------------------------------------------------------------------------------
def _local_report(problem, config, t0) -> SensitivityReport:
    res = sl.local_sensitivity(problem, config.local_config())
    return SensitivityReport("local", problem.space.names, problem.outputs, sl.rows(res), res,
                             problem.space, 1 if res.dy_dp_fd is None else
                             1 + 2 * problem.space.dim, {}, {},
                             {"total": time.perf_counter() - t0}, {})


def _global_report(problem, config, run, cfg_rec, t0) -> SensitivityReport:
    gcfg = config.global_config()
    res = sg.global_sensitivity(problem, gcfg, run, cfg_rec)
    failures, conv = {}, {}
    for o in problem.outputs:
        rec = res.indices[o]
        failures[o] = {"count": len(rec["failed"]), "rows": rec["failed"], "flag": rec["flag"],
                       "dropped_blocks": rec["dropped_blocks"], "blocks": rec["blocks"]}
        diffs = np.concatenate([np.ravel(v) for v in rec["diff"].values()])
        conv[o] = {"converged": rec["converged"],
                   "max_abs_diff": float(np.max(np.abs(diffs))) if diffs.size else None,
                   "half_flag": rec["half_flag"]}
    timings = {"evaluation": res.elapsed_s, "total": time.perf_counter() - t0}
    if res.elapsed_s > 0:
        timings["parameter_sets_per_s"] = res.values.shape[0] / res.elapsed_s
    return SensitivityReport(res.method, problem.space.names, problem.outputs, sg.rows(res),
                             res, problem.space, int(res.values.shape[0]), failures, conv,
                             timings, {})


def _open(run: RunConfig, cfg_rec: dict, config: SensitivityConfig) -> RunDir | None:
    if run.run_dir is None:
        return None
    rd = run.run_dir if isinstance(run.run_dir, RunDir) else RunDir(run.run_dir)
    samples = rd.path / SAMPLES_DIR
    if not run.resume and ((rd.path / RESULT).exists()
                           or (samples.is_dir() and RunDir(samples).checkpoint_steps())):
        raise FileExistsError(f"{rd.path} already holds a sensitivity study; pass resume=True "
                              "(--resume) to continue it, or use a new folder")
    rd.write_manifest({"sensitivity": cfg_rec}, {"sampling": int(config.seed)}, config.inputs,
                      resume=run.resume)
    return rd


def _write_outputs(rd: RunDir, report: SensitivityReport, plots: bool) -> None:
    files = {"table_csv": "indices.csv", "table_json": RESULT, "report": "report.md"}
    res = report.result
    if report.method != "local":
        np.savez(rd.path / ".samples.npz", unit=res.unit, values=res.values, y=res.y,
                 status=res.status, params=np.array(res.space.names),
                 outputs=np.array(res.outputs))
        os.replace(rd.path / ".samples.npz", rd.path / "samples.npz")
        files["samples"] = "samples.npz"
    if plots:
        fig = rd.path / FIGURES[report.method]
        title = f"{report.method} sensitivity, {report.rollouts} parameter sets"
        if report.method == "local":
            splots.tornado(fig, res.outputs, res.params, res.elasticity, title)
        elif report.method == "sobol":
            splots.sobol_bars(fig, res.outputs, res.space.names, res.indices, title)
        else:
            splots.morris_plane(fig, res.outputs, res.space.names, res.indices, title)
        files["figure"] = fig.name
    report.files = files
    _write(rd.path / "indices.csv", report.csv_text())
    _write(rd.path / "report.md", report.markdown())
    _write(rd.path / RESULT, json.dumps(report.to_dict(), indent=1) + "\n")


def study(problem: Problem, config: SensitivityConfig = SensitivityConfig(),
          run: RunConfig = RunConfig()) -> SensitivityReport:
    """Run ``config.method`` on ``problem`` (module docstring); ``run.run_dir`` (a RunDir or a
    folder; None writes nothing) gets the manifest, the checkpoints and the tables."""
    t0 = time.perf_counter()
    config.check()
    cfg_rec = {**problem.config, "space": problem.space.to_dict(), **config.record()}
    rd = _open(run, cfg_rec, config)
    if config.method == "local":
        report = _local_report(problem, config, t0)
    else:
        sub = RunConfig(None if rd is None else rd.subdir(SAMPLES_DIR), run.resume,
                        run.progress)
        report = _global_report(problem, config, sub, cfg_rec, t0)
    report.config = cfg_rec
    if rd is not None:
        _write_outputs(rd, report, config.plots)
    return report


def sensitivity(model: RiderModel, spec, inputs: ModelInputs,
                config: SensitivityConfig = SensitivityConfig(),
                run: RunConfig = RunConfig()) -> SensitivityReport:
    """A study of the rider model: ``inputs`` (scenarios, references, outputs, window,
    settings) over ``spec``'s free parameters (any ``RiderParams`` field a spec can name);
    local studies default to the spec's inits (``spec.init_values()``)."""
    if config.method == "local" and config.at is None:
        config = dataclasses.replace(config, at=tuple(float(v) for v in spec.init_values()))
    return study(model_problem(model, spec, inputs), config, run)
