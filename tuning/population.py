"""Population search (CMA-ES & co. from evosax 0.3) over an unconstrained vector ``z``.

Generic over the loss: ``loss_batch(z: (N, dim)) -> (N,)`` is called once per generation (one
batched simulator call); failed worlds return ``+inf`` (or NaN). Nothing here knows about the
simulator, so everything is testable on analytic functions.

Failure handling
----------------
* NaN fitness becomes ``+inf`` ("failed evaluations cannot improve"); any non-finite fitness
  counts as a failure (``n_failed`` in the history) and can never become the best point.
* Before ``tell`` the failures get *finite*, *distinct* penalties above the worst finite value
  of the generation (``worst + g*(1 + j/N)``, ``g = max(span, 1e-3*|worst|, 1e-3)``). evosax 0.3
  ranks fitness with ``jax.scipy.stats.rankdata`` (method "average") and then truncates the rank
  to an integer index into the recombination weights, so tied ``inf`` values would share a
  half-integer rank and mis-assign weights; distinct penalties keep the ranking a permutation,
  and finite values keep value-based shapings (standardisation, GA fitness) finite.
* A generation in which *every* evaluation failed does not update the strategy (there is nothing
  to learn from); the next generation samples again with a fresh key.

Restarts (IPOP)
---------------
With ``restarts > 0`` a restart is triggered when the best loss of the current restart has not
improved for ``patience`` generations, or when the search distribution collapses (effective
step size ``sigma * sqrt(max diag C)`` below ``sigma_tol``, or non-finite). The new restart starts
again from ``z0`` with ``sigma0``, a fresh key and twice the population size. When a trigger
fires and no restarts are left, the search stops early (``stop_reason`` says why). The best
point over all restarts is returned.

Pure functions, one driver; reproducibility and resume
------------------------------------------------------
:func:`evolution` is the search as a pure pair (:class:`tuning.driver.Algorithm`):
``init(key, z0) -> SearchState``, ``step(state) -> (state, history_row)`` and ``done(state)``
(a trigger fired with no restarts left); :func:`population_search` runs it with
:func:`tuning.driver.run` (manifest, a checkpoint after every generation, ``history.csv``,
resume, progress bar). The key for generation ``g`` is ``fold_in(key, g)`` (``g`` counted over
all restarts; ``key = PRNGKey(seed)`` in :func:`population_search`); the key initialising
restart ``r`` is ``fold_in(fold_in(key, 2**31 - 1), r)``. The strategy state goes through host
``numpy`` after every generation (exactly what a checkpoint round trip does), so a resumed run
is bit-identical to an uninterrupted one. A restart changes the population size, so the state's
shapes: ``structure`` / ``template`` rebuild them from the stored restart counter.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from tuning import driver
from tuning.population_evosax import (
    METHOD_ALIASES,
    finite_stats,
    is_population_based,
    normalize,
    penalize_failures,
    prepare_z0,
    resolve_method,
    sigma_stats,
    strategy_and_params,
    to_device,
    z0_digest,
)

__all__ = [
    "METHOD_ALIASES", "STOP_REASONS", "SearchOptions", "SearchResult", "SearchState", "evolution",
    "penalize_failures", "population_search", "population_uncertainty", "resolve_method",
]

_RESTART_SALT = 2**31 - 1
STOP_REASONS = ("generations", "stagnation", "sigma_collapse")  # SearchState.stop indexes it


@dataclasses.dataclass
class SearchResult:
    """Outcome of :func:`population_search` (all host-side numpy / Python values).

    Attributes:
        best_z: best point found over all restarts, ``(dim,)``.
        best_loss: its loss (``inf`` if every evaluation failed).
        history: one dict per generation: ``generation, restart, popsize, best, mean, median,
            std`` (of the generation's finite losses; NaN when none), ``best_so_far, sigma``
            (strategy step size; NaN if it has none), ``sigma_eff, n_failed, n_evals``.
        n_evals: number of points evaluated (failed ones included).
        generations: generations run (may be < requested after an early stop).
        restarts_used: how many restarts happened.
        stop_reason: ``"generations"``, ``"stagnation"`` or ``"sigma_collapse"``.
        method: the evosax algorithm name.
        final_mean: the final search-distribution mean (distribution-based methods), else None.
        final_sigma_z: per-coordinate spread of the final search distribution
            ``sigma * sqrt(diag C)`` (CMA-type) or ``sigma`` (others), else None.
        final_population / final_losses: last evaluated generation (raw losses, failures inf).
        elapsed_s: wall time of the search over all sessions (resumes add up).

    ``history.csv`` rows add ``elapsed_s``; ``history`` stays free of wall times, so it
    compares exactly between a resumed and an uninterrupted run.
    """

    best_z: np.ndarray
    best_loss: float
    history: list[dict[str, Any]]
    n_evals: int
    generations: int = 0
    restarts_used: int = 0
    stop_reason: str = "generations"
    method: str = ""
    final_mean: np.ndarray | None = None
    final_sigma_z: np.ndarray | None = None
    final_population: np.ndarray | None = None
    final_losses: np.ndarray | None = None
    elapsed_s: float = 0.0


# -- the search as a pure init / step pair ----------------------------------------------------


@dataclasses.dataclass(frozen=True)
class SearchOptions:
    """The search's settings (see :func:`population_search` for each)."""

    method: str = "cmaes"
    popsize: int = 64
    sigma0: float = 0.5
    restarts: int = 0
    patience: int = 30
    sigma_tol: float = 1e-10


class SearchState(NamedTuple):
    """State of :func:`evolution` (host ``numpy`` leaves but for the strategy's device arrays).

    Attributes:
        key: the base key; z0: the starting mean (every restart starts from it again).
        strategy: the evosax state of the current restart, None while a population-based
            restart waits for its initial population to be evaluated.
        generation, restart, since_improve, n_evals: counters (int64 scalars).
        stop: index into :data:`STOP_REASONS` (0: running or budget-stopped).
        restart_best, best_loss: best loss of the current restart and overall (float64).
        best_z: the overall best point.
        last_pop, last_losses: the last evaluated generation (``(0, dim)`` before the first).
    """

    key: np.ndarray
    z0: np.ndarray
    strategy: Any
    generation: np.ndarray
    restart: np.ndarray
    since_improve: np.ndarray
    n_evals: np.ndarray
    stop: np.ndarray
    restart_best: np.ndarray
    best_loss: np.ndarray
    best_z: np.ndarray
    last_pop: np.ndarray
    last_losses: np.ndarray


def _trigger(since_improve: int, sigma: float, sigma_eff: float, o: SearchOptions) -> int:
    """Index into STOP_REASONS of what ends this restart (0: nothing)."""
    if since_improve >= o.patience:
        return 1
    if not math.isnan(sigma_eff) and (not math.isfinite(sigma_eff) or sigma_eff < o.sigma_tol):
        return 2
    if not math.isfinite(sigma) and not math.isnan(sigma):
        return 2
    return 0


def _evaluate(loss_batch, x, ps: int) -> np.ndarray:
    """Losses of one generation as float64, NaN -> inf, checked against the population size."""
    losses = np.asarray(loss_batch(x), dtype=np.float64).reshape(-1)
    if losses.shape != (ps,):
        raise ValueError(f"loss_batch returned shape {losses.shape}, expected ({ps},)")
    return np.where(np.isnan(losses), np.inf, losses)


@dataclasses.dataclass(frozen=True)
class _Method:
    """SearchOptions with the evosax name resolved: the strategies of every restart."""

    name: str
    pop_based: bool
    o: SearchOptions

    def strategy(self, restart: int, z0: np.ndarray):
        """``(strategy, params, popsize)`` of restart ``restart`` (cached: compiles once)."""
        ps = int(self.o.popsize) * 2**restart
        st, params = strategy_and_params(self.name, ps, int(z0.shape[0]), str(z0.dtype),
                                          float(self.o.sigma0))
        return st, params, ps

    def init_strategy(self, key, z0: np.ndarray, restart: int):
        """Restart ``restart``'s strategy state (None: population-based, set by its first tell)."""
        if self.pop_based:
            return None
        st, params, _ = self.strategy(restart, z0)
        return normalize(st.init(_restart_key(key, restart), jnp.asarray(z0), params))


def _restart_key(key, restart: int):
    return jax.random.fold_in(jax.random.fold_in(key, _RESTART_SALT), restart)


def _init(m: _Method, key, z0) -> SearchState:
    z0, key = prepare_z0(z0), np.asarray(key)
    i0, f0 = np.int64(0), np.float64(math.inf)
    return SearchState(key, z0, m.init_strategy(key, z0, 0), i0, i0, i0, i0, i0, f0, f0,
                       z0.copy(), np.zeros((0, z0.shape[0]), z0.dtype), np.zeros((0,), np.float64))


def _ask_tell(m: _Method, loss_batch, s: SearchState, restart: int):
    """Sample, evaluate and (unless all failed) tell -> ``(strategy, x, losses, failed)``."""
    strat, params, ps = m.strategy(restart, s.z0)
    k_ask, k_tell = jax.random.split(jax.random.fold_in(s.key, int(s.generation)))
    z0, state = jnp.asarray(s.z0), s.strategy
    if state is None:  # population-based: evaluate the initial population
        x = z0 + m.o.sigma0 * jax.random.normal(k_ask, (ps, s.z0.shape[0]), s.z0.dtype)
        x = x.at[0].set(z0)
    else:
        x, asked = strat.ask(k_ask, to_device(state), params)
    losses = _evaluate(loss_batch, x, ps)
    fit, failed = penalize_failures(losses)
    fit_j = jnp.asarray(fit, dtype=s.z0.dtype)
    if state is None:
        state = normalize(strat.init(_restart_key(s.key, restart), x, fit_j, params))
    elif not failed.all():
        state = normalize(strat.tell(k_tell, x, fit_j, asked, params)[0])
    return state, np.asarray(x), losses, failed


def _step(m: _Method, loss_batch, s: SearchState) -> tuple[SearchState, dict[str, Any]]:
    restart = int(s.restart)
    state, x, losses, failed = _ask_tell(m, loss_batch, s, restart)
    n_evals = int(s.n_evals) + x.shape[0]
    stats = finite_stats(losses)
    best_loss, best_z = float(s.best_loss), s.best_z
    if stats["best"] < best_loss:
        best_loss, best_z = stats["best"], x[int(np.argmin(losses))].copy()
    restart_best, since = float(s.restart_best), int(s.since_improve)
    if stats["best"] < restart_best:
        restart_best, since = stats["best"], 0
    else:
        since += 1
    sigma, sigma_eff, _ = sigma_stats(state, s.z0.shape[0])
    row = {"generation": int(s.generation), "restart": restart, "popsize": x.shape[0], **stats,
           "best_so_far": best_loss, "sigma": sigma, "sigma_eff": sigma_eff,
           "n_failed": int(failed.sum()), "n_evals": n_evals}
    stop = _trigger(since, sigma, sigma_eff, m.o)
    if stop and restart < m.o.restarts:  # IPOP: again from z0, twice the population
        restart, since, restart_best, stop = restart + 1, 0, math.inf, 0
        state = m.init_strategy(s.key, s.z0, restart)
    i64 = np.int64
    return SearchState(s.key, s.z0, state, i64(int(s.generation) + 1), i64(restart), i64(since),
                       i64(n_evals), i64(stop), np.float64(restart_best), np.float64(best_loss),
                       best_z, x, losses), row


def _structure(s: SearchState) -> dict[str, Any]:
    return {"restart": int(s.restart), "pending_init": s.strategy is None,
            "last_pop_shape": list(s.last_pop.shape), "dim": int(s.z0.shape[0]),
            "dtype": s.z0.dtype.str, "key_shape": list(np.shape(s.key))}


def _template(m: _Method, st: dict[str, Any]) -> SearchState:
    z0 = np.zeros((st["dim"],), np.dtype(st["dtype"]))
    strat, params, ps = m.strategy(st["restart"], z0)
    k = jax.random.PRNGKey(0)
    if st["pending_init"]:
        shp = None
    elif m.pop_based:
        shp = jax.eval_shape(strat.init, k, jnp.zeros((ps, z0.shape[0]), z0.dtype),
                             jnp.zeros((ps,), z0.dtype), params)
    else:
        shp = jax.eval_shape(strat.init, k, jnp.asarray(z0), params)
    i0, f0 = np.int64(0), np.float64(0)
    n = st["last_pop_shape"][0]
    return SearchState(np.zeros(st["key_shape"], np.uint32), z0, shp, i0, i0, i0, i0, i0, f0, f0,
                       z0, np.zeros(st["last_pop_shape"], z0.dtype), np.zeros((n,), np.float64))


def evolution(loss_batch: Callable[[jax.Array], Any],
              options: SearchOptions | None = None) -> driver.Algorithm:
    """The evosax search with failure ranking and IPOP restarts as a pure ``init`` / ``step``.

    ``init(key, z0: (dim,)) -> SearchState``; ``step(state) -> (state, row)`` evaluates one
    generation (one ``loss_batch`` call) and returns the history row of :class:`SearchResult`;
    ``done(state)`` once a restart trigger fired with no restarts left. ``structure`` /
    ``template`` rebuild the state's shapes (they depend on the restart counter) for a
    checkpoint load.
    """
    o = SearchOptions() if options is None else options
    if o.popsize < 2:
        raise ValueError("popsize must be >= 2")
    name = resolve_method(o.method)
    m = _Method(name, is_population_based(name), o)
    return driver.Algorithm(
        init=functools.partial(_init, m), step=functools.partial(_step, m, loss_batch),
        done=lambda s: int(s.stop) != 0, structure=_structure,
        template=functools.partial(_template, m))


# -- the convenience entry point and uncertainty ---------------------------------------------


def _summary(res: driver.RunResult, name: str) -> SearchResult:
    """:class:`SearchResult` of the driver's final state."""
    s: SearchState = res.state
    final_mean = final_sigma = None
    if s.strategy is not None:
        _, _, final_sigma = sigma_stats(s.strategy, s.z0.shape[0])
        if getattr(s.strategy, "mean", None) is not None and not is_population_based(name):
            final_mean = np.asarray(s.strategy.mean)
    seen = s.last_pop.shape[0] > 0
    return SearchResult(
        best_z=np.asarray(s.best_z), best_loss=float(s.best_loss),
        history=[{k: v for k, v in r.items() if k != "elapsed_s"} for r in res.history],
        n_evals=int(s.n_evals), generations=int(s.generation), restarts_used=int(s.restart),
        stop_reason=STOP_REASONS[int(s.stop)], method=name, final_mean=final_mean,
        final_sigma_z=final_sigma, final_population=np.asarray(s.last_pop) if seen else None,
        final_losses=np.asarray(s.last_losses) if seen else None, elapsed_s=res.elapsed_s,
    )


def _postfix(row) -> dict[str, Any]:
    return {"best": f"{row['best_so_far']:.4g}", "sigma": f"{row['sigma']:.3g}",
            "restart": row["restart"]}


def population_search(loss_batch: Callable[[jax.Array], Any], z0,
                      options: SearchOptions = SearchOptions(), *, generations: int = 100,
                      seed: int = 0, run: driver.RunConfig = driver.RunConfig()) -> SearchResult:
    """Minimise ``loss_batch`` over ``z`` with an evosax strategy, IPOP restarts, checkpoints.

    A convenience over ``driver.run(driver.loop(evolution(loss_batch, options),
    PRNGKey(seed), z0, ...), generations)`` with a checkpoint after every generation.

    Args:
        loss_batch: ``(N, dim) -> (N,)`` losses; NaN / inf mark failed evaluations.
        z0: starting mean ``(dim,)`` (distribution-based methods) / centre of the initial
            population (population-based methods, whose first generation evaluates
            ``z0`` plus ``N-1`` points ``z0 + sigma0 * normal``).
        options: the search (:class:`SearchOptions`: ``method`` (``"cmaes"``, ``"sep_cmaes"``
            or any name in ``evosax.algorithms.algorithms``), ``popsize`` (first restart;
            doubled at every restart), ``sigma0`` (initial step in z), ``restarts`` (IPOP
            restarts; 0: a trigger stops the search), ``patience`` (generations without
            improvement of the restart's best that trigger a restart or a stop),
            ``sigma_tol`` (effective step below which the distribution counts as collapsed)).
        generations: total generations over all restarts (a resume may raise it).
        seed: base seed of all randomness.
        run: where to write manifest (if none yet), checkpoints and ``history.csv``, whether
            to resume from the last checkpoint (the config, but for ``generations`` /
            ``progress``, must match) and whether to show a progress bar.
    """
    name = resolve_method(options.method)
    options = dataclasses.replace(options, method=name)
    z0 = prepare_z0(z0)
    o = options
    config = {
        "optimizer": "population_search", "method": name, "popsize": int(o.popsize),
        "sigma0": float(o.sigma0), "seed": int(seed), "restarts": int(o.restarts),
        "patience": int(o.patience), "sigma_tol": float(o.sigma_tol), "dim": int(z0.shape[0]),
        "dtype": str(z0.dtype), "z0_sha256": z0_digest(z0), "generations": int(generations),
    }
    lp = driver.loop(evolution(loss_batch, options), jax.random.PRNGKey(seed), z0,
                     name="population_search", config=config, seeds={"seed": int(seed)},
                     postfix=_postfix, label=name)
    res = driver.run(lp, generations, run_dir=run.run_dir, resume=run.resume,
                     checkpoint_every=1, progress=run.progress)
    return _summary(res, name)


def population_uncertainty(result_or_population, losses=None, *,
                           top_fraction: float = 0.5) -> np.ndarray:
    """Rough z-space spread of the good region found by a population search.

    * ``population_uncertainty(result)`` with a :class:`SearchResult` of a CMA-type method:
      the final search distribution's per-coordinate spread ``sigma * sqrt(diag C)``.
    * ``population_uncertainty(population, losses)``, or a result without a distribution: the
      standard deviation of the best ``top_fraction`` of the (finite) evaluated points.

    This is a *sensitivity* measure (how wide the low-loss basin is as the search sees it), not
    a calibrated confidence interval: CMA-ES shrinks its distribution toward the optimum at a
    rate set by its own learning rates, not by the data noise. For a statistical error estimate
    on a least-squares loss use :func:`tuning.gradient.curvature_uncertainty`.
    """
    if isinstance(result_or_population, SearchResult):
        r = result_or_population
        if r.final_sigma_z is not None and losses is None:
            return np.asarray(r.final_sigma_z, dtype=np.float64)
        pop, losses = r.final_population, r.final_losses
    else:
        pop = result_or_population
    if pop is None or losses is None:
        raise ValueError("need a population and its losses")
    pop = np.asarray(pop, dtype=np.float64)
    losses = np.asarray(losses, dtype=np.float64)
    ok = np.isfinite(losses)
    pop, losses = pop[ok], losses[ok]
    if len(losses) < 2:
        raise ValueError("fewer than 2 finite evaluations")
    k = max(2, math.ceil(top_fraction * len(losses)))
    elite = pop[np.argsort(losses, kind="stable")[:k]]
    return elite.std(axis=0, ddof=1)
