"""One search over a spec's ``z``, by CMA-ES (or another evosax method), by gradient descent or
(least-squares fits) by Levenberg-Marquardt, for both ``tune`` and ``fit``: the method's settings in
one :class:`SearchConfig`, where the run goes in a :class:`~tuning.driver.RunConfig`, the outcome in
a :class:`SearchOutcome`."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import numpy as np

from mjx_rider.csvio import InputError
from tuning.driver import RunConfig
from tuning.gradient import AUTODIFF
from tuning.spec import ParamSpec

GRADIENT = "gradient"
LM = "lm"
JACOBIANS = ("secant", "forward")  # lm's residual Jacobian: central secants or jax.jacfwd


@dataclasses.dataclass(frozen=True)
class SearchConfig:
    """How to search. ``method``: ``cmaes`` (or any evosax name), ``gradient`` or ``lm``.

    Population methods: ``popsize`` (first restart; doubled at each IPOP restart),
    ``generations`` (total, a resume may raise it), ``sigma0`` (initial step in z), ``restarts``
    (IPOP restarts). Gradient: ``steps`` (a resume may raise it), ``lr`` (Adam, z units per
    step) times ``lr_decay`` after every step, ``clip`` (global-norm clip; None: off), ``starts``
    (the spec's inits plus ``starts - 1`` draws of ``spec.sample_z``). Levenberg-Marquardt
    (:mod:`tuning.least_squares`): ``steps`` (iterations at most; it stops when converged) and
    ``starts`` as for gradient, ``jacobian``: ``secant`` (central differences of batched
    rollouts) or ``forward`` (``jax.jacfwd`` through them). Gradient: ``autodiff``:
    ``reverse`` (``jax.value_and_grad``) or ``forward`` (``jax.jacfwd``, one tangent per free
    parameter: the same gradient without a reverse pass, cheaper to compile and in memory for a
    few parameters over long horizons). ``seed``: every draw.
    """

    method: str = "cmaes"
    seed: int = 0
    popsize: int = 16
    generations: int = 40
    sigma0: float = 0.3
    restarts: int = 0
    steps: int = 100
    lr: float = 0.05
    lr_decay: float = 1.0
    clip: float | None = 1.0
    starts: int = 1
    jacobian: str = "secant"
    autodiff: str = "reverse"

    def __post_init__(self):
        checks = {"popsize": 2, "generations": 0, "steps": 0, "starts": 1, "restarts": 0}
        for k, lo in checks.items():
            if getattr(self, k) < lo:
                raise InputError(f"search: {k} must be >= {lo}, got {getattr(self, k)!r}")
        for k in ("lr", "sigma0"):
            if not getattr(self, k) > 0:
                raise InputError(f"search: {k} must be > 0, got {getattr(self, k)!r}")
        # each method's own derivative option: its choices (the first the default) and owner
        for k, choices, owner in (("jacobian", JACOBIANS, LM), ("autodiff", AUTODIFF, GRADIENT)):
            v = getattr(self, k)
            if v not in choices:
                raise InputError(f"search: {k} must be {' or '.join(choices)}, got {v!r}")
            if v != choices[0] and self.method != owner:
                raise InputError(f"search: {k}={v} is an option of method {owner}, "
                                 f"not of {self.method}")
        if not 0 < self.lr_decay <= 1:
            raise InputError(f"search: lr_decay must be in (0, 1], got {self.lr_decay!r}")

    @property
    def is_gradient(self) -> bool:
        return self.method == GRADIENT

    @property
    def is_lm(self) -> bool:
        return self.method == LM

    def record(self) -> dict[str, Any]:
        """The settings that matter for this method (for manifests and results)."""
        if self.is_lm:
            return {"steps": int(self.steps), "starts": int(self.starts),
                    **({} if self.jacobian == "secant" else {"jacobian": self.jacobian})}
        if self.is_gradient:
            return {"steps": int(self.steps), "lr": float(self.lr),
                    "lr_decay": float(self.lr_decay), "clip": self.clip,
                    "starts": int(self.starts),
                    **({} if self.autodiff == "reverse" else {"autodiff": self.autodiff})}
        return {"popsize": int(self.popsize), "generations": int(self.generations),
                "sigma0": float(self.sigma0), "restarts": int(self.restarts)}


class SearchOutcome(NamedTuple):
    best_z: np.ndarray
    best_loss: float
    history: list
    elapsed_s: float  # wall time of the search over all sessions (resumes included)
    population: Any  # population.SearchResult of a population search, else None


def _starts(spec: ParamSpec, config: SearchConfig) -> np.ndarray:
    """(starts, dim): ``spec.init_z()`` and ``starts - 1`` draws of ``spec.sample_z``."""
    z0 = np.asarray(spec.init_z())
    z0s = z0[None]
    if config.starts > 1:
        extra = spec.sample_z(jax.random.PRNGKey(config.seed), config.starts - 1)
        z0s = np.concatenate([z0s, np.asarray(extra, z0.dtype)])
    return z0s


def search(spec: ParamSpec, config: SearchConfig, run: RunConfig = RunConfig(), *,
           loss_batch: Callable | None = None, loss_single: Callable | None = None,
           problem: Any = None, final_eval: bool = False) -> SearchOutcome:
    """Minimise over ``spec``'s ``z`` from ``spec.init_z()``: a population method on
    ``loss_batch`` (``(N, dim) -> (N,)``), gradient descent on ``loss_single``
    (differentiable ``(dim,) -> ()``) or Levenberg-Marquardt on ``problem``
    (:class:`tuning.least_squares.Problem`), checkpointed in ``run.run_dir``."""
    if config.is_lm:
        from tuning.least_squares import lm_fit

        if problem is None:
            raise InputError("search: method lm needs a least-squares problem (a fit whose "
                             "objective is tracking_rms alone)")
        res = lm_fit(problem.residuals, problem.groups, _starts(spec, config), problem.options,
                     steps=config.steps, run=run, jacobian=problem.jacobian)
        return SearchOutcome(res.best_z, problem.scale * res.best_loss, res.history,
                             res.elapsed_s, None)
    if config.is_gradient:
        from tuning.gradient import GradientOptions, gradient_fit

        opt = "adam"
        if config.lr_decay != 1.0:
            import optax

            opt = optax.adam(optax.exponential_decay(config.lr, 1, config.lr_decay))
        res = gradient_fit(loss_single, _starts(spec, config),
                           GradientOptions(lr=config.lr, optimizer=opt, clip=config.clip,
                                           autodiff=config.autodiff),
                           steps=config.steps, seed=config.seed, run=run,
                           final_eval=final_eval)
        return SearchOutcome(np.asarray(res.best_z), float(res.best_loss), res.history,
                             res.elapsed_s, None)
    from tuning.population import SearchOptions, population_search

    res = population_search(
        loss_batch, np.asarray(spec.init_z()),
        SearchOptions(method=config.method, popsize=config.popsize,
                      sigma0=config.sigma0, restarts=config.restarts),
        generations=config.generations, seed=config.seed, run=run)
    return SearchOutcome(np.asarray(res.best_z), float(res.best_loss), res.history,
                         res.elapsed_s, res)
