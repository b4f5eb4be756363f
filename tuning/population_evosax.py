"""The evosax side of :mod:`tuning.population`: method names, cached strategies, host round
trips of the strategy state, failure penalties and per-generation statistics."""

from __future__ import annotations

import functools
import hashlib
import inspect
import math

import jax
import jax.numpy as jnp
import numpy as np

METHOD_ALIASES = {
    "cmaes": "CMA_ES", "cma_es": "CMA_ES", "cma": "CMA_ES", "sep_cmaes": "Sep_CMA_ES",
    "sep_cma_es": "Sep_CMA_ES", "sepcmaes": "Sep_CMA_ES", "ga": "SimpleGA",
    "simple_ga": "SimpleGA", "de": "DifferentialEvolution", "pso": "PSO",
}


def resolve_method(method: str) -> str:
    """Map a user name (``cmaes``, ``sep_cmaes``, any evosax name, case-insensitive) to evosax's."""
    import evosax.algorithms as algs

    table = algs.algorithms
    if method in table:
        return method
    m = method.lower()
    if m in METHOD_ALIASES:
        return METHOD_ALIASES[m]
    norm = {k.lower().replace("_", ""): k for k in table}
    key = m.replace("_", "").replace("-", "")
    if key in norm:
        return norm[key]
    raise ValueError(f"unknown method {method!r}; known: {sorted(table)} or "
                     f"{sorted(METHOD_ALIASES)}")


def is_population_based(name: str) -> bool:
    import evosax.algorithms as algs

    return name in algs.population_based_algorithms


@functools.lru_cache(maxsize=64)
def strategy_and_params(name: str, popsize: int, dim: int, dtype: str, sigma0: float):
    """Cached evosax strategy and params (its jitted ask/tell are keyed on the instance: reuse
    compiles)."""
    import evosax.algorithms as algs
    import optax

    cls = algs.algorithms[name]
    kwargs = {}
    if "std_schedule" in inspect.signature(cls.__init__).parameters:
        kwargs["std_schedule"] = optax.constant_schedule(sigma0)
    st = cls(population_size=popsize, solution=jnp.zeros((dim,), dtype=dtype), **kwargs)
    params = st.default_params
    if hasattr(params, "std_init"):
        params = params.replace(std_init=jnp.asarray(sigma0, dtype=dtype))
    return st, params


def to_device(tree):
    return jax.tree.map(jnp.asarray, tree)


def normalize(tree):
    """Host round trip: strong dtypes, identical to a checkpoint load (bit-identical resume)."""
    return jax.tree.map(lambda x: jnp.asarray(np.asarray(x)), tree)


def penalize_failures(losses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(fitness_for_tell, failed)``: NaN/inf -> distinct finite penalties above the worst.

    All-failed generations get penalties ``1 + j/N`` (the caller skips ``tell`` for them).
    """
    losses = np.asarray(losses, dtype=np.float64)
    failed = ~np.isfinite(losses)
    out = losses.copy()
    if failed.any():
        fin = losses[~failed]
        if fin.size:
            worst, best = float(fin.max()), float(fin.min())
            gap = max(worst - best, 1e-3 * abs(worst), 1e-3)
        else:
            worst, gap = 0.0, 1.0
        j = np.arange(int(failed.sum()), dtype=np.float64)
        out[failed] = worst + gap * (1.0 + j / losses.size)
    return out, failed


def sigma_stats(state, dim: int) -> tuple[float, float, np.ndarray | None]:
    """(sigma, sigma_eff, per-coordinate spread) of a strategy state (NaN if no step size)."""
    std = getattr(state, "std", None) if state is not None else None
    if std is None:
        return math.nan, math.nan, None
    std = np.asarray(std, dtype=np.float64)
    sigma = float(np.mean(std))
    C = getattr(state, "C", None)
    if C is not None:
        C = np.asarray(C, dtype=np.float64)
        diag = np.diag(C) if C.ndim == 2 else C
        per = std * np.sqrt(np.maximum(diag, 0.0))
    else:
        per = np.broadcast_to(std, (dim,)).astype(np.float64)
    sigma_eff = float(np.max(per)) if per.size else sigma
    return sigma, sigma_eff, np.array(per)


def finite_stats(losses: np.ndarray) -> dict[str, float]:
    fin = losses[np.isfinite(losses)]
    if fin.size == 0:
        return {"best": math.inf, "mean": math.nan, "median": math.nan, "std": math.nan}
    return {"best": float(fin.min()), "mean": float(fin.mean()),
            "median": float(np.median(fin)), "std": float(fin.std())}


def prepare_z0(z0) -> np.ndarray:
    z0 = np.asarray(z0)
    if z0.ndim != 1:
        raise ValueError(f"z0 must be (dim,), got {z0.shape}")
    if not np.issubdtype(z0.dtype, np.floating):
        z0 = z0.astype(jnp.zeros(()).dtype)
    return z0


def z0_digest(z0: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(z0).tobytes() + z0.dtype.str.encode()).hexdigest()
