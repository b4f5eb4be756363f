"""Gradient fitting (optax) from several starts at once, and curvature-based uncertainty.

Generic over the loss: ``loss_single(z: (dim,)) -> scalar`` must be differentiable with
``jax.grad`` (e.g. through the simulator) and may return NaN / inf at bad points.

:func:`descent` is the optimiser as a pure pair (:class:`tuning.driver.Algorithm`):
``init(z0s) -> GradientState`` and ``step(state) -> (state, history_row)``. One step optimises
``S`` starting points at once: ``vmap`` over starts of ``value_and_grad(loss_single)`` followed
by a per-start optax update (``clip_by_global_norm`` is therefore per start). With several
local devices the starts are spread over them (:func:`spread`, ``jax.sharding``).
:func:`gradient_fit` runs it with the checkpointed driver (:func:`tuning.driver.run`: manifest,
checkpoints, ``history.csv``, resume, progress bar) and summarises the final state.

NaN safety
----------
A step whose loss or gradient is non-finite for a start *rejects* the point for that start:
its parameters and optimizer state go back to the last accepted point (the point the bad update
came from, i.e. the last point whose loss and gradient were finite, with the optimizer state it
had there), its failure counter is incremented and its learning-rate multiplier is multiplied by
``failure_lr_factor`` (0.5: halved), so the retry from the good point takes a shorter step. The
other starts are unaffected. Parameters therefore never become NaN (unless a starting point is).

Reproducibility and resume
--------------------------
The fit is deterministic given ``z0s`` (``seed`` only drives the optional ``init_noise``
perturbation of the starts). The state holds everything a step needs (parameters, optimizer
states, last good points, learning-rate multipliers, failure counters, best points, the
running totals of the history), so a run resumed from a checkpoint of it is bit-identical to an
uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from mjx_rider.csvio import InputError
from tuning import driver

__all__ = [
    "CurvatureUncertainty",
    "FitResult",
    "GradientOptions",
    "GradientState",
    "curvature_uncertainty",
    "descent",
    "gradient_fit",
    "make_optimizer",
]


@dataclasses.dataclass
class FitResult:
    """Outcome of :func:`gradient_fit` (host-side numpy / Python values).

    Attributes:
        best_z, best_loss: best accepted point over all starts and steps (and the final points).
        z, loss: per start, the final point ``(S, dim)`` and its loss ``(S,)`` (the last accepted
            point if the final one is non-finite).
        best_z_per_start, best_loss_per_start: per start, the best accepted point and its loss.
        n_failed: per start, how many steps were rejected (non-finite loss or gradient).
        lr_mult: per start, the final learning-rate multiplier (``failure_lr_factor**n_failed``
            without ``lr_recovery``).
        history: one dict per step: ``step, best, mean, median`` (over starts with a finite
            loss this step), ``best_so_far, n_failed`` (this step), ``n_failed_total,
            grad_norm_median`` (unclipped, finite ones), ``lr_mult_min``. (``history.csv``
            rows add ``elapsed_s``; these stay free of wall times, so they compare exactly.)
        steps: steps run.
        elapsed_s: wall time of the fit over all sessions (resumes add up).
    """

    best_z: np.ndarray
    best_loss: float
    z: np.ndarray
    loss: np.ndarray
    best_z_per_start: np.ndarray
    best_loss_per_start: np.ndarray
    n_failed: np.ndarray
    lr_mult: np.ndarray
    history: list[dict[str, Any]]
    steps: int = 0
    elapsed_s: float = 0.0


def make_optimizer(
    optimizer: str | optax.GradientTransformation, lr: float, clip: float | None
) -> optax.GradientTransformation:
    """``clip_by_global_norm(clip)`` (if ``clip``) chained with ``optax.<optimizer>(lr)``."""
    if isinstance(optimizer, str):
        fn = getattr(optax, optimizer, None)
        if fn is None or not callable(fn):
            raise ValueError(f"unknown optax optimizer {optimizer!r}")
        if optimizer in ("lbfgs",):
            raise ValueError("line-search optimizers (lbfgs) need the loss; use adam/sgd/...")
        base = fn(learning_rate=lr)
    else:
        base = optimizer
    parts = [optax.clip_by_global_norm(float(clip))] if clip else []
    return optax.chain(*parts, base)


@dataclasses.dataclass(frozen=True)
class GradientOptions:
    """The optimiser's settings (see :func:`gradient_fit` for each)."""

    lr: float = 0.05
    optimizer: str | optax.GradientTransformation = "adam"
    clip: float | None = 1.0
    failure_lr_factor: float = 0.5
    lr_recovery: float = 1.0
    autodiff: str = "reverse"  # or "forward": jax.jacfwd, one tangent per parameter

    def config(self) -> dict[str, Any]:
        """The JSON-able record of these settings (manifest / checkpoint config)."""
        opt = self.optimizer
        return {
            "optimizer": opt if isinstance(opt, str) else f"custom:{type(opt).__name__}",
            "lr": float(self.lr),
            "clip": float(self.clip) if self.clip else None,
            "failure_lr_factor": float(self.failure_lr_factor),
            "lr_recovery": float(self.lr_recovery),
            # recorded only when not the default: run folders from before the option resume
            **({} if self.autodiff == "reverse" else {"autodiff": self.autodiff}),
        }


class GradientState(NamedTuple):
    """State of :func:`descent`.

    Attributes:
        starts: per start (leading axis ``S``): ``params, opt_state`` (the current point),
            ``good_params, good_opt_state, good_loss`` (the last accepted point),
            ``lr_mult, n_failed, best_z, best_loss``.
        step: steps done (int64 scalar).
        best_so_far: best finite loss of any start so far (float64 scalar; the history's).
        n_failed_total: rejected start-steps so far (int64 scalar).
    """

    starts: dict[str, Any]
    step: np.ndarray
    best_so_far: np.ndarray
    n_failed_total: np.ndarray


def _strong(tree):
    """Replace weakly typed leaves by strongly typed copies (a checkpoint load gives these)."""
    return jax.tree.map(
        lambda x: jnp.asarray(np.asarray(x)) if getattr(x, "weak_type", False) else x, tree
    )


def _bshape(mask, a):
    return mask.reshape(mask.shape + (1,) * (a.ndim - mask.ndim))


AUTODIFF = ("reverse", "forward")


def value_and_grad(f: Callable, autodiff: str = "reverse", *, has_aux: bool = False):
    """``jax.value_and_grad(f, has_aux=has_aux)`` (``autodiff="reverse"``) or the same function
    by forward mode (``"forward"``: ``jax.jacfwd``, one tangent per component of the first
    argument, carried along the rollout's scan: no reverse pass to store, recompute or compile;
    cheaper for a few parameters over long horizons). Both return ``(value, grad)``, or
    ``((value, aux), grad)`` with ``has_aux``."""
    if autodiff == "reverse":
        return jax.value_and_grad(f, has_aux=has_aux)
    if autodiff != "forward":
        raise InputError(f"autodiff must be one of {AUTODIFF}, got {autodiff!r}")

    def both(*args):
        out = f(*args)
        return (out[0] if has_aux else out), out

    jf = jax.jacfwd(both, has_aux=True)

    def vg(*args):
        grad, out = jf(*args)
        return out, grad

    return vg


def _make_update(loss_single, tx: optax.GradientTransformation, options: GradientOptions):
    """The compiled device part of a step: per-start ``value_and_grad``, optax, NaN rollback."""
    vg = jax.vmap(value_and_grad(loss_single, options.autodiff))
    factor, recovery = options.failure_lr_factor, options.lr_recovery

    @jax.jit
    def update(c):
        p = c["params"]
        loss, g = vg(p)
        loss = loss.astype(p.dtype)
        ok = jnp.isfinite(loss) & jnp.all(jnp.isfinite(g), axis=-1)
        gs = jnp.where(ok[:, None], g, 0.0)
        upd, new_opt = jax.vmap(tx.update)(gs, c["opt_state"], p)
        new_p = p + c["lr_mult"][:, None].astype(upd.dtype) * upd

        def sel(a, b):
            return jnp.where(_bshape(ok, a), a, b)

        better = ok & (loss < c["best_loss"])
        recovered = c["lr_mult"]
        if recovery != 1.0:
            recovered = jnp.minimum(recovered * recovery, 1.0)
        out = {
            # accepted: move on; rejected: back to the last accepted point and its opt state
            "params": sel(new_p, c["good_params"]),
            "opt_state": jax.tree.map(sel, new_opt, c["good_opt_state"]),
            "good_params": sel(p, c["good_params"]),
            "good_opt_state": jax.tree.map(sel, c["opt_state"], c["good_opt_state"]),
            "good_loss": jnp.where(ok, loss, c["good_loss"]),
            "lr_mult": jnp.where(ok, recovered, c["lr_mult"] * factor),
            "n_failed": c["n_failed"] + (~ok).astype(jnp.int32),
            "best_z": jnp.where(better[:, None], p, c["best_z"]),
            "best_loss": jnp.where(better, loss, c["best_loss"]),
        }
        gnorm = jnp.sqrt(jnp.sum(jnp.where(jnp.isfinite(g), g, 0.0) ** 2, axis=-1))
        gnorm = jnp.where(jnp.all(jnp.isfinite(g), axis=-1), gnorm, jnp.nan)
        return out, (loss, ok, gnorm)

    return update


def _row(state: GradientState, loss, ok, gnorm, lr_mult) -> tuple[GradientState, dict]:
    """Host bookkeeping of one step: the new running totals and the history row."""
    loss, ok, gnorm = np.asarray(loss, np.float64), np.asarray(ok), np.asarray(gnorm)
    fin = loss[ok]
    n_fail = int((~ok).sum())
    n_failed_total = int(state.n_failed_total) + n_fail
    best_so_far = float(state.best_so_far)
    if fin.size:
        best_so_far = min(best_so_far, float(fin.min()))
    gfin = gnorm[np.isfinite(gnorm)]
    row = {
        "step": int(state.step),
        "best": float(fin.min()) if fin.size else math.inf,
        "mean": float(fin.mean()) if fin.size else math.nan,
        "median": float(np.median(fin)) if fin.size else math.nan,
        "best_so_far": best_so_far,
        "n_failed": n_fail,
        "n_failed_total": n_failed_total,
        "grad_norm_median": float(np.median(gfin)) if gfin.size else math.nan,
        "lr_mult_min": float(np.min(np.asarray(lr_mult))),
    }
    totals = (np.int64(int(state.step) + 1), np.float64(best_so_far), np.int64(n_failed_total))
    return totals, row


def spread(starts: dict) -> dict:
    """The starts' state spread over this process's local devices along the starts axis
    (``jax.sharding``), so the jitted update runs each device's share of the starts; as it is
    with one device, in a multi-process program, or where the number of starts is not a
    multiple of the device count. Placing an already spread state again costs nothing."""
    from mjx_rider.batch import local_split_devices, split_shardings

    devs = local_split_devices()
    n = jax.tree.leaves(starts)[0].shape[0]
    if not devs or n % len(devs):
        return starts
    where, _ = split_shardings(devs)
    return jax.tree.map(lambda x: jax.device_put(x, where), starts)


def descent(loss_single: Callable[[jax.Array], jax.Array],
            options: GradientOptions | None = None) -> driver.Algorithm:
    """The NaN-safe multi-start optax optimiser as a pure ``init`` / ``step`` pair.

    ``init(z0s: (S, dim)) -> GradientState``; ``step(state) -> (state, row)`` (one compiled
    update of every start, then the history row of :class:`FitResult`). It never stops by
    itself (``done`` is always False): the budget is the driver's.
    """
    options = GradientOptions() if options is None else options
    tx = make_optimizer(options.optimizer, options.lr, options.clip)
    update = _make_update(loss_single, tx, options)

    def init(z0s) -> GradientState:
        p = jnp.asarray(z0s)
        S, dtype = p.shape[0], p.dtype
        opt = jax.vmap(tx.init)(p)
        starts = {"params": p, "opt_state": opt, "good_params": p, "good_opt_state": opt,
                  "good_loss": jnp.full((S,), jnp.inf, dtype), "lr_mult": jnp.ones((S,), dtype),
                  "n_failed": jnp.zeros((S,), jnp.int32), "best_z": p,
                  "best_loss": jnp.full((S,), jnp.inf, dtype)}
        starts = jax.tree.map(lambda x: jnp.asarray(np.asarray(x)), starts)  # strong dtypes
        return GradientState(spread(starts), np.int64(0), np.float64(math.inf), np.int64(0))

    def step(state: GradientState):
        starts, (loss, ok, gnorm) = update(spread(state.starts))  # (a resumed state: again)
        starts = _strong(starts)
        totals, row = _row(state, loss, ok, gnorm, starts["lr_mult"])
        return GradientState(starts, *totals), row

    return driver.Algorithm(init=init, step=step)


def _prepare_starts(z0s, seed: int, init_noise: float) -> np.ndarray:
    """``z0s`` as a float ``(S, dim)`` array, perturbed by ``init_noise * normal(seed)``."""
    z0s = np.asarray(z0s)
    if z0s.ndim == 1:
        z0s = z0s[None]
    if z0s.ndim != 2:
        raise ValueError(f"z0s must be (S, dim), got {z0s.shape}")
    if not np.issubdtype(z0s.dtype, np.floating):
        z0s = z0s.astype(jnp.zeros(()).dtype)
    if init_noise:
        noise = jax.random.normal(jax.random.PRNGKey(seed), z0s.shape, z0s.dtype)
        z0s = np.asarray(jnp.asarray(z0s) + init_noise * noise)
    return z0s


def _summary(loss_single, res: driver.RunResult, final_eval: bool) -> FitResult:
    """:class:`FitResult` of the driver's final state (evaluating the last update's points)."""
    h = jax.tree.map(np.asarray, res.state.starts)
    S = h["params"].shape[0]
    if final_eval:
        final_loss = np.asarray(jax.jit(jax.vmap(loss_single))(jnp.asarray(h["params"])),
                                np.float64)
    else:
        final_loss = np.full((S,), np.nan)
    fin = np.isfinite(final_loss)
    z = np.where(fin[:, None], h["params"], h["good_params"])
    zl = np.where(fin, final_loss, np.asarray(h["good_loss"], np.float64))
    bz = np.array(h["best_z"])
    bl = np.asarray(h["best_loss"], np.float64).copy()
    better = fin & (final_loss < bl)
    bz[better] = h["params"][better]
    bl[better] = final_loss[better]
    i = int(np.argmin(bl))
    history = [{k: v for k, v in r.items() if k != "elapsed_s"} for r in res.history]
    return FitResult(best_z=bz[i].copy(), best_loss=float(bl[i]), z=z, loss=zl,
                     best_z_per_start=bz, best_loss_per_start=bl,
                     n_failed=np.asarray(h["n_failed"]), lr_mult=np.asarray(h["lr_mult"]),
                     history=history, steps=res.steps, elapsed_s=res.elapsed_s)


def _postfix(row) -> dict[str, Any]:
    return {"best": f"{row['best_so_far']:.4g}", "failed": row["n_failed_total"]}


def gradient_fit(loss_single: Callable[[jax.Array], jax.Array], z0s,
                 options: GradientOptions = GradientOptions(), *, steps: int = 200,
                 seed: int = 0, init_noise: float = 0.0, checkpoint_every: int = 10,
                 run: driver.RunConfig = driver.RunConfig(),
                 final_eval: bool = True) -> FitResult:
    """Minimise ``loss_single`` from every row of ``z0s`` at once (see the module docstring).

    A convenience over ``driver.run(driver.loop(descent(loss_single, options), z0s, ...))``.

    Args:
        loss_single: ``(dim,) -> scalar``, differentiable; NaN / inf mark bad points.
        z0s: starting points ``(S, dim)`` (a single ``(dim,)`` point is one start).
        options: the optimiser (:class:`GradientOptions`: ``lr``, ``optimizer`` (an optax name
            such as ``"adam"`` or a ready ``GradientTransformation``, then ``lr`` is ignored),
            ``clip`` (per-start global-norm threshold; None / 0: none), ``failure_lr_factor``
            (multiplier of a start's learning rate at each rejected step), ``lr_recovery``
            (multiplier at each accepted step, capped at 1; e.g. 1.05 lets a start whose optimum
            lies at the edge of a NaN region keep moving along that edge)).
        steps: total optimisation steps (a resume may raise it).
        seed: seed of the ``init_noise`` perturbation.
        init_noise: if > 0, starts are ``z0s + init_noise * normal(seed)``.
        checkpoint_every: checkpoint period in steps (with ``run.run_dir``).
        run: where to write manifest (if none yet), checkpoints and ``history.csv``, whether
            to resume from the last checkpoint (the config, but for ``steps`` / ``progress`` /
            ``checkpoint_every``, must match) and whether to show a progress bar.
        final_eval: evaluate the points the last update produced (one more, forward-only
            compile of ``loss_single``). ``False`` skips it: ``z`` / ``loss`` are then the last
            accepted (evaluated) points, and ``best_*`` comes from the evaluated steps only,
            which on an accelerator saves a compile of tens of seconds.
    """
    z0s = _prepare_starts(z0s, seed, init_noise)
    oc = options.config()
    config = {
        "optimizer_fn": "gradient_fit", "optimizer": oc["optimizer"], "lr": oc["lr"],
        "clip": oc["clip"], "seed": int(seed), "init_noise": float(init_noise),
        "failure_lr_factor": oc["failure_lr_factor"], "lr_recovery": oc["lr_recovery"],
        "n_starts": int(z0s.shape[0]), "dim": int(z0s.shape[1]), "dtype": str(z0s.dtype),
        "z0s_sha256": hashlib.sha256(np.ascontiguousarray(z0s).tobytes()).hexdigest(),
        "steps": int(steps), "checkpoint_every": int(checkpoint_every),
        **{k: oc[k] for k in ("autodiff",) if k in oc},  # only when not reverse (config())
    }
    lp = driver.loop(descent(loss_single, options), z0s, name="gradient_fit", config=config,
                     seeds={"seed": int(seed)}, postfix=_postfix)
    res = driver.run(lp, steps, run_dir=run.run_dir, resume=run.resume,
                     checkpoint_every=checkpoint_every, progress=run.progress)
    return _summary(loss_single, res, final_eval)


# --------------------------------------------------------------------------------------------
# curvature-based uncertainty
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass
class CurvatureUncertainty:
    """Result of :func:`curvature_uncertainty` (z-space; numpy float64).

    Attributes:
        std: standard deviations of ``z`` (``inf`` for coordinates in a flat / negative-curvature
            direction of the Hessian).
        cov: covariance ``scale * H^+`` (pseudo-inverse over the positive eigenvalues).
        hessian: ``H`` at ``z``.
        scale: the factor ``s`` of ``cov = s * H^-1`` (``2 L(z) / (n_points - dim)`` by default).
        loss: ``L(z)``.
        eigvals: eigenvalues of ``H`` (ascending).
        positive_definite: all eigenvalues above ``rcond * max|eig|``.
    """

    std: np.ndarray
    cov: np.ndarray
    hessian: np.ndarray
    scale: float
    loss: float
    eigvals: np.ndarray
    positive_definite: bool


def curvature_uncertainty(
    loss_single: Callable[[jax.Array], jax.Array],
    z,
    *,
    n_points: int | None = None,
    scale_sigma2: float | None = None,
    rcond: float = 1e-10,
) -> CurvatureUncertainty:
    """Laplace / Gauss-Newton standard errors of ``z`` from the loss Hessian at the optimum.

    Model and assumptions:

    * the loss is a (scaled) sum of squared residuals, ``L(z) = c * sum_i r_i(z)**2`` (``c = 1``
      for a sum, ``1/n`` for a mean - ``c`` cancels out below), over ``n_points`` residuals;
    * the residuals at the true parameters are independent Gaussian noise of common variance
      ``sigma**2`` (no autocorrelation: for time series sampled faster than the noise
      decorrelates, pass the *effective* number of independent points, or the errors come out
      too small);
    * ``z`` is a (local) minimum and the model is close to linear in ``z`` around it, so
      ``L`` is close to quadratic there and its Hessian ``H`` stands for ``2c J^T J``.

    Then the negative log-likelihood is ``L / (2 c sigma**2)``, whose Hessian gives
    ``cov(z) = 2 c sigma**2 H^-1``; with the unbiased estimate
    ``sigma**2 = sum r**2 / (n - p) = L(z) / (c (n - p))`` this is
    ``cov(z) = 2 L(z) / (n_points - dim) * H^-1`` - for linear least squares exactly the
    textbook ``s**2 (X^T X)^-1``.

    Args:
        loss_single: ``(dim,) -> scalar`` (twice differentiable with ``jax.hessian``).
        z: the optimum, ``(dim,)``.
        n_points: number of residuals ``n`` (needed unless ``scale_sigma2`` is given).
        scale_sigma2: the factor ``s`` of ``cov = s * H^-1`` directly, i.e. ``2 c sigma**2``
            for a known noise variance; use it for losses not of the form above too (then it is
            your responsibility that ``s * H^-1`` is a covariance).
        rcond: eigenvalues of ``H`` below ``rcond * max|eig|`` count as flat.

    Returns:
        :class:`CurvatureUncertainty`; ``.std`` are the z-space standard deviations. Map them to
        bounded parameters with the spec's transform by the delta method
        (``cov_theta = J cov_z J^T`` with ``J = d theta / d z``).
    """
    z = jnp.asarray(z)
    dim = int(z.shape[0])
    H = np.asarray(jax.hessian(loss_single)(z), dtype=np.float64)
    H = 0.5 * (H + H.T)
    L = float(loss_single(z))
    if scale_sigma2 is None:
        if n_points is None:
            raise ValueError("pass n_points (number of residuals) or scale_sigma2")
        dof = int(n_points) - dim
        if dof <= 0:
            raise ValueError(f"n_points={n_points} must exceed dim={dim}")
        scale = 2.0 * L / dof
    else:
        scale = float(scale_sigma2)
    lam, V = np.linalg.eigh(H)
    tol = rcond * max(float(np.max(np.abs(lam))), np.finfo(np.float64).tiny)
    good = lam > tol
    cov = scale * (V[:, good] / lam[good]) @ V[:, good].T
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    weak = np.sum(V[:, ~good] ** 2, axis=1) > 1e-8
    std = np.where(weak, np.inf, std)
    return CurvatureUncertainty(
        std=std,
        cov=cov,
        hessian=H,
        scale=scale,
        loss=L,
        eigvals=lam,
        positive_definite=bool(good.all()),
    )
