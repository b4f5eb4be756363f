"""Global sensitivity over the bounds of a space: Sobol' indices and Morris elementary effects.

Sampling, estimators and bootstrap intervals are SALib's (Herman & Usher 2017, Iwanaga et al.
2022), never re-implemented here; this module lays them on the batch layer and makes failures
and convergence explicit:

* **Sobol'** (``method="sobol"``): Saltelli's extension of a scrambled Sobol' sequence
  (``SALib.sample.sobol``; Saltelli 2002, Comput. Phys. Commun. 145:280) with N base samples,
  ``N (D + 2)`` rollouts (``N (2D + 2)`` with second-order indices); first-order indices by the
  Saltelli et al. (2010, Comput. Phys. Commun. 181:259) estimator and total indices by Jansen's
  (1999, Comput. Phys. Commun. 117:35), both as ``SALib.analyze.sobol`` computes them, with
  bootstrap confidence intervals (``resamples``, ``conf_level``).
* **Morris** (``method="morris"``): r trajectories of D + 1 points on a ``levels``-level grid
  (Morris 1991, Technometrics 33:161; ``SALib.sample.morris``), ``r (D + 1)`` rollouts;
  ``mu*`` (mean |elementary effect|, Campolongo et al. 2007, Environ. Model. Softw. 22:1509),
  ``mu`` and ``sigma``, ``mu*`` with a bootstrap interval (``SALib.analyze.morris``).

Both sample in the space's **unit coordinates** u in [0, 1]^D (the SALib problem has bounds
[0, 1]; a log-scaled entry is uniform in log p), so Morris effects are per whole range (per
whole log range) and comparable across parameters of any unit.

Every rollout goes through ``problem.batch`` (for the model one batch-layer call per chunk:
CPU loop or vmap chunks sharded over the local devices), one chunk per step of
:func:`tuning.driver.map_chunks`, so a long study checkpoints after every chunk and resumes.

**Failures** (a column's status != 0: the world diverged, went non-finite, or its value is not
finite) are never dropped silently nor averaged in. Each output's failed sample indices are
reported; with ``failures="refuse"`` (default) an output with any failed sample gets no indices
(NaN, flagged); with ``failures="drop"`` every *block* holding a failure (a base sample's
``D + 2`` rows, a Morris trajectory) is removed and the indices are computed on the rest,
flagged as conditional on success (they describe the parameter region where the model runs).

**Convergence**: the indices of the first half of the blocks (N/2 base samples; the Sobol'
sequence is extensible, so these are exactly the indices of an N/2 study with the same seed; r/2
trajectories) beside those of all N, with their difference; ``converged`` when every difference
is within the full estimate's bootstrap half-width.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from mjx_rider.csvio import InputError
from tuning import driver
from tuning.driver import RunConfig
from tuning.sensitivity_problems import Problem, Space

METHODS = ("sobol", "morris")
FAILURES = ("refuse", "drop")
MIN_BLOCKS = 4  # fewer usable blocks than this (in the half): no indices
CPU_CHUNK = 64  # parameter sets per checkpointed step when the problem does not say


@dataclass(frozen=True)
class GlobalConfig:
    """A global study: ``method`` (sobol | morris), ``samples`` (Sobol': base samples N, a power
    of 2 >= 8; Morris: trajectories r >= 4), ``seed`` (sampling and bootstrap),
    ``second_order`` (Sobol' S2 too: N (2D + 2) rollouts), ``levels`` (Morris grid, even),
    ``resamples`` / ``conf_level`` (bootstrap), ``failures`` (refuse | drop, module docstring),
    ``chunk_size`` (parameter sets per checkpointed step; None: the problem's, else 64)."""

    method: str = "sobol"
    samples: int = 1024
    seed: int = 0
    second_order: bool = False
    levels: int = 4
    resamples: int = 1000
    conf_level: float = 0.95
    failures: str = "refuse"
    chunk_size: int | None = None

    def check(self) -> None:
        if self.method not in METHODS:
            raise InputError(f"--method {self.method!r}: use one of {', '.join(METHODS)}")
        n = self.samples
        if self.method == "sobol" and (n < 8 or n & (n - 1)):
            raise InputError(f"--samples {n}: Sobol' needs a power of 2 >= 8 base samples "
                             f"(e.g. {max(8, 1 << max(3, int(n).bit_length() - 1))})")
        if self.method == "morris":
            if n < 2 * MIN_BLOCKS:
                raise InputError(f"--samples {n}: Morris needs >= {2 * MIN_BLOCKS} "
                                 "trajectories (the convergence check uses half of them)")
            if self.levels < 2 or self.levels % 2:
                raise InputError(f"--levels {self.levels}: Morris needs an even number >= 2")
        if self.failures not in FAILURES:
            raise InputError(f"--failures {self.failures!r}: use one of {', '.join(FAILURES)}")
        if not 0 < self.conf_level < 1:
            raise InputError(f"--conf-level {self.conf_level}: must be in (0, 1)")
        if self.resamples < 10:
            raise InputError(f"--resamples {self.resamples}: need >= 10")
        if self.chunk_size is not None and self.chunk_size < 1:
            raise InputError(f"--chunk {self.chunk_size}: must be >= 1")

    def record(self) -> dict:
        return {"method": self.method, "samples": self.samples, "seed": self.seed,
                "second_order": self.second_order, "levels": self.levels,
                "resamples": self.resamples, "conf_level": self.conf_level,
                "failures": self.failures}


def salib_problem(space: Space) -> dict:
    """The SALib problem of ``space`` in unit coordinates (bounds [0, 1] for every entry)."""
    return {"num_vars": space.dim, "names": list(space.names), "bounds": [[0.0, 1.0]] * space.dim}


def block_size(space: Space, cfg: GlobalConfig) -> int:
    """Rows per independent block: a base sample's D + 2 (2D + 2) rows, a trajectory's D + 1."""
    if cfg.method == "morris":
        return space.dim + 1
    return (2 if cfg.second_order else 1) * space.dim + 2


def rollouts(space: Space, cfg: GlobalConfig) -> int:
    """Parameter sets a study evaluates (x the scenarios for the model's worlds)."""
    return cfg.samples * block_size(space, cfg)


def design(space: Space, cfg: GlobalConfig) -> np.ndarray:
    """The unit-coordinate sample (rollouts, D) of SALib's sampler."""
    from SALib.sample import morris, sobol

    prob = salib_problem(space)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if cfg.method == "sobol":
            return sobol.sample(prob, cfg.samples, calc_second_order=cfg.second_order,
                                scramble=True, seed=cfg.seed)
        return morris.sample(prob, cfg.samples, num_levels=cfg.levels, seed=cfg.seed)


def evaluate(problem: Problem, x: np.ndarray, cfg: GlobalConfig, run: RunConfig,
             config: dict) -> tuple[np.ndarray, np.ndarray, driver.RunResult]:
    """``(y (n, K), status (n, K), run result)`` of every row of ``x`` (parameter values),
    chunk by chunk under :func:`tuning.driver.run` (checkpoint per chunk, resumable)."""
    chunk = cfg.chunk_size or problem.chunk or CPU_CHUNK
    chunk = int(min(chunk, x.shape[0]))

    def fn(xs):
        y, st = problem.batch(np.asarray(xs))
        return {"y": np.asarray(y, float), "status": np.asarray(st, np.int32)}

    def summary(got):
        return {"failed": int(np.sum(np.any(got["status"] != 0, axis=1)))}

    lp = driver.map_chunks(fn, x, chunk, name="sensitivity", config=config, summary=summary,
                           pad=problem.chunk is not None)
    lp = dataclasses.replace(lp, label=f"chunks of {chunk} parameter sets",
                             postfix=lambda row: {"failed": row.get("failed", 0)})
    res = driver.run(lp, None, run_dir=run.run_dir, resume=run.resume, progress=run.progress)
    return res.state["out"]["y"], res.state["out"]["status"], res


class Usable(NamedTuple):
    """Rows an output's indices may use, under the failure policy."""

    rows: np.ndarray | None  # row indices (None: refused)
    failed: np.ndarray  # failed sample (row) indices among the candidate blocks
    dropped_blocks: int
    flag: str


def usable_rows(status_k: np.ndarray, block: int, n_blocks: int, policy: str) -> Usable:
    """Rows of the first ``n_blocks`` blocks that the policy lets the estimators use."""
    st = status_k[: n_blocks * block]
    failed = np.flatnonzero(st != 0)
    if failed.size == 0:
        return Usable(np.arange(n_blocks * block), failed, 0, "")
    bad = np.unique(failed // block)
    if policy == "refuse":
        return Usable(None, failed, 0, f"refused: {failed.size} failed sample(s) in "
                                       f"{bad.size} of {n_blocks} blocks")
    keep = np.setdiff1d(np.arange(n_blocks), bad)
    if keep.size < MIN_BLOCKS:
        return Usable(None, failed, bad.size, f"refused: only {keep.size} of {n_blocks} blocks "
                                              "without failures")
    rows = (keep[:, None] * block + np.arange(block)[None, :]).ravel()
    return Usable(rows, failed, bad.size, f"conditional on success: dropped {bad.size} of "
                                          f"{n_blocks} blocks ({failed.size} failed samples)")


def _salib(space: Space, u: np.ndarray, y: np.ndarray, cfg: GlobalConfig) -> tuple[dict, str]:
    """SALib's analysis of one output on usable rows: ``(indices, warnings)``."""
    from SALib.analyze import morris, sobol

    prob = salib_problem(space)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if cfg.method == "sobol":
            r = sobol.analyze(prob, y, calc_second_order=cfg.second_order,
                              num_resamples=cfg.resamples, conf_level=cfg.conf_level,
                              seed=cfg.seed + 1)
            keys = ("S1", "S1_conf", "ST", "ST_conf") + (
                ("S2", "S2_conf") if cfg.second_order else ())
        else:
            r = morris.analyze(prob, u, y, num_resamples=cfg.resamples,
                               conf_level=cfg.conf_level, num_levels=cfg.levels,
                               seed=cfg.seed + 1)
            keys = ("mu", "mu_star", "mu_star_conf", "sigma")
    msgs = sorted({str(w.message).strip().splitlines()[0] for w in caught})
    return {k: np.asarray(r[k], float) for k in keys}, "; ".join(msgs)


def _nan_indices(space: Space, cfg: GlobalConfig) -> dict:
    d = space.dim
    keys = (("S1", "S1_conf", "ST", "ST_conf") if cfg.method == "sobol"
            else ("mu", "mu_star", "mu_star_conf", "sigma"))
    out = {k: np.full(d, np.nan) for k in keys}
    if cfg.method == "sobol" and cfg.second_order:
        out.update(S2=np.full((d, d), np.nan), S2_conf=np.full((d, d), np.nan))
    return out


def _indices(space, u, y_k, status_k, cfg, n_blocks) -> tuple[dict, Usable]:
    block = block_size(space, cfg)
    use = usable_rows(status_k, block, n_blocks, cfg.failures)
    if use.rows is None:
        return _nan_indices(space, cfg), use
    idx, warn = _salib(space, u[use.rows], y_k[use.rows], cfg)
    if warn:
        use = use._replace(flag="; ".join(f for f in (use.flag, f"SALib: {warn}") if f))
    return idx, use


MAIN = {"sobol": ("S1", "ST"), "morris": ("mu_star", "sigma")}
CONF = {"S1": "S1_conf", "ST": "ST_conf", "mu_star": "mu_star_conf", "sigma": None}


def analyze_output(space: Space, u: np.ndarray, y_k: np.ndarray, status_k: np.ndarray,
                   cfg: GlobalConfig) -> dict:
    """Indices of one output over all blocks and over the first half (convergence), with the
    failure record: ``{"full": {...}, "half": {...}, "diff": {...}, "converged": bool|None,
    "failed": [row, ...], "flag": str, "half_flag": str, "blocks": n, "dropped_blocks": n}``."""
    n_blocks = u.shape[0] // block_size(space, cfg)
    full, use = _indices(space, u, y_k, status_k, cfg, n_blocks)
    half, use_h = _indices(space, u, y_k, status_k, cfg, n_blocks // 2)
    diff = {k: full[k] - half[k] for k in MAIN[cfg.method]}
    conv = None
    if use.rows is not None and use_h.rows is not None:
        conv = bool(all(np.all(np.abs(diff[k]) <= full[c] + 1e-12)
                        for k, c in CONF.items() if k in diff and c is not None))
    return {"full": full, "half": half, "diff": diff, "converged": conv,
            "failed": use.failed.tolist(), "flag": use.flag, "half_flag": use_h.flag,
            "blocks": n_blocks, "dropped_blocks": use.dropped_blocks}


class GlobalResult(NamedTuple):
    """A finished global study: the sample, the outputs and every output's indices."""

    method: str
    space: Space
    outputs: tuple[str, ...]
    unit: np.ndarray  # (n, D) unit coordinates
    values: np.ndarray  # (n, D) parameter values
    y: np.ndarray  # (n, K)
    status: np.ndarray  # (n, K)
    indices: dict  # output -> analyze_output(...)
    config: GlobalConfig
    elapsed_s: float
    resumed_from: int | None


def global_sensitivity(problem: Problem, cfg: GlobalConfig, run: RunConfig = RunConfig(),
                       config: dict | None = None) -> GlobalResult:
    """Sample, evaluate (checkpointed, resumable) and analyse every output (module docstring).
    ``config``: what the manifest records (a resume must match it)."""
    cfg.check()
    space = problem.space
    u = design(space, cfg)
    x = space.from_unit(u)
    cfg_rec = {**(config or problem.config), **cfg.record()}
    y, st, res = evaluate(problem, x, cfg, run, cfg_rec)
    idx = {o: analyze_output(space, u, y[:, k], st[:, k], cfg)
           for k, o in enumerate(problem.outputs)}
    return GlobalResult(cfg.method, space, problem.outputs, u, x, y, st, idx, cfg,
                        res.elapsed_s, res.resumed_from)


def rows(res: GlobalResult) -> list[dict]:
    """One table row per (output, parameter): the indices, their half-sample values and
    differences, the failure count and the flag."""
    out = []
    main = MAIN[res.method]
    for o in res.outputs:
        rec = res.indices[o]
        for j, p in enumerate(res.space.names):
            r = {"output": o, "parameter": p}
            for k, v in rec["full"].items():
                if v.ndim == 1:
                    r[k] = v[j]
            for k in main:
                r[f"{k}_half"] = rec["half"][k][j]
                r[f"{k}_diff"] = rec["diff"][k][j]
            r.update(converged=rec["converged"], n_failed=len(rec["failed"]), flag=rec["flag"])
            out.append(r)
    return out
