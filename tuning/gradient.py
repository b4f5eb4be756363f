"""Gradient fitting (optax) from several starts at once, and curvature-based uncertainty.

Generic over the loss: ``loss_single(z: (dim,)) -> scalar`` must be differentiable with
``jax.grad`` (e.g. through the simulator) and may return NaN / inf at bad points.

:func:`gradient_fit` optimises ``S`` starting points simultaneously: one compiled step is
``vmap`` over starts of ``value_and_grad(loss_single)`` followed by a per-start optax update
(``clip_by_global_norm`` is therefore per start).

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
perturbation of the starts). With a ``run_dir`` the full state (parameters, optimizer states,
last good points, learning-rate multipliers, failure counters, best points) and the history are
checkpointed every ``checkpoint_every`` steps and at the end; ``resume=True`` continues from the
last checkpoint after checking the fit config (everything but ``steps`` / ``progress`` /
``checkpoint_every``) is unchanged, and the result is bit-identical to an uninterrupted run.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm.auto import tqdm

from tuning.runlog import DEFAULT_VOLATILE, ConfigMismatchError, RunDir, config_diff

__all__ = [
    "CurvatureUncertainty",
    "FitResult",
    "curvature_uncertainty",
    "gradient_fit",
    "make_optimizer",
]

_VOLATILE = (*DEFAULT_VOLATILE, "checkpoint_every")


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
            grad_norm_median`` (unclipped, finite ones), ``lr_mult_min``.
        steps: steps run.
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


def _to_host(tree):
    return jax.tree.map(np.asarray, tree)


def _to_device(tree):
    return jax.tree.map(jnp.asarray, tree)


def _strong(tree):
    """Replace weakly typed leaves by strongly typed copies (a checkpoint load gives these)."""
    return jax.tree.map(
        lambda x: jnp.asarray(np.asarray(x)) if getattr(x, "weak_type", False) else x, tree
    )


def _bshape(mask, a):
    return mask.reshape(mask.shape + (1,) * (a.ndim - mask.ndim))


def gradient_fit(
    loss_single: Callable[[jax.Array], jax.Array],
    z0s,
    *,
    steps: int = 200,
    lr: float = 0.05,
    optimizer: str | optax.GradientTransformation = "adam",
    clip: float | None = 1.0,
    seed: int = 0,
    init_noise: float = 0.0,
    failure_lr_factor: float = 0.5,
    lr_recovery: float = 1.0,
    checkpoint_every: int = 10,
    run_dir: RunDir | None = None,
    resume: bool = False,
    progress: bool = True,
    final_eval: bool = True,
) -> FitResult:
    """Minimise ``loss_single`` from every row of ``z0s`` at once (see the module docstring).

    Args:
        loss_single: ``(dim,) -> scalar``, differentiable; NaN / inf mark bad points.
        z0s: starting points ``(S, dim)`` (a single ``(dim,)`` point is one start).
        steps: total optimisation steps (a resume may raise it).
        lr: learning rate of the optax optimizer.
        optimizer: optax optimizer name (``"adam"``, ``"adamw"``, ``"sgd"``, ...) or a ready
            ``optax.GradientTransformation`` (then ``lr`` is ignored; record it in your config).
        clip: per-start ``optax.clip_by_global_norm`` threshold (None / 0: no clipping).
        seed: seed of the ``init_noise`` perturbation.
        init_noise: if > 0, starts are ``z0s + init_noise * normal(seed)``.
        failure_lr_factor: multiplier of a start's learning rate at each rejected step.
        lr_recovery: multiplier of a start's learning rate at each accepted step, capped at 1
            (1.0: a halved rate stays halved; e.g. 1.05 lets a start whose optimum lies at the
            edge of a NaN region keep moving along that edge instead of freezing).
        checkpoint_every: checkpoint period in steps (with ``run_dir``).
        run_dir: where to write manifest (if none yet), checkpoints and ``history.csv``.
        resume: continue from ``run_dir``'s last checkpoint (fresh start if there is none).
        progress: show a tqdm bar over steps.
        final_eval: evaluate the points the last update produced (one more, forward-only
            compile of ``loss_single``). ``False`` skips it: ``z`` / ``loss`` are then the last
            accepted (evaluated) points, and ``best_*`` comes from the evaluated steps only,
            which on an accelerator saves a compile of tens of seconds.
    """
    z0s = np.asarray(z0s)
    if z0s.ndim == 1:
        z0s = z0s[None]
    if z0s.ndim != 2:
        raise ValueError(f"z0s must be (S, dim), got {z0s.shape}")
    if not np.issubdtype(z0s.dtype, np.floating):
        z0s = z0s.astype(jnp.zeros(()).dtype)
    S, dim = z0s.shape
    dtype = z0s.dtype
    if init_noise:
        noise = jax.random.normal(jax.random.PRNGKey(seed), z0s.shape, dtype)
        z0s = np.asarray(jnp.asarray(z0s) + init_noise * noise)
    tx = make_optimizer(optimizer, lr, clip)

    opt_name = optimizer if isinstance(optimizer, str) else f"custom:{type(optimizer).__name__}"
    config = {
        "optimizer_fn": "gradient_fit",
        "optimizer": opt_name,
        "lr": float(lr),
        "clip": float(clip) if clip else None,
        "seed": int(seed),
        "init_noise": float(init_noise),
        "failure_lr_factor": float(failure_lr_factor),
        "lr_recovery": float(lr_recovery),
        "n_starts": int(S),
        "dim": int(dim),
        "dtype": str(dtype),
        "z0s_sha256": hashlib.sha256(np.ascontiguousarray(z0s).tobytes()).hexdigest(),
        "steps": int(steps),
        "checkpoint_every": int(checkpoint_every),
    }

    def init_carry():
        p = jnp.asarray(z0s)
        opt = jax.vmap(tx.init)(p)
        return _to_device(
            _to_host(
                {
                    "params": p,
                    "opt_state": opt,
                    "good_params": p,
                    "good_opt_state": opt,
                    "good_loss": jnp.full((S,), jnp.inf, dtype),
                    "lr_mult": jnp.ones((S,), dtype),
                    "n_failed": jnp.zeros((S,), jnp.int32),
                    "best_z": p,
                    "best_loss": jnp.full((S,), jnp.inf, dtype),
                }
            )
        )

    vg = jax.vmap(jax.value_and_grad(loss_single))
    vloss = jax.jit(jax.vmap(loss_single))

    @jax.jit
    def step_fn(c):
        p = c["params"]
        loss, g = vg(p)
        loss = loss.astype(dtype)
        ok = jnp.isfinite(loss) & jnp.all(jnp.isfinite(g), axis=-1)
        gs = jnp.where(ok[:, None], g, 0.0)
        upd, new_opt = jax.vmap(tx.update)(gs, c["opt_state"], p)
        new_p = p + c["lr_mult"][:, None].astype(upd.dtype) * upd

        def sel(a, b):
            return jnp.where(_bshape(ok, a), a, b)

        better = ok & (loss < c["best_loss"])
        recovered = c["lr_mult"]
        if lr_recovery != 1.0:
            recovered = jnp.minimum(recovered * lr_recovery, 1.0)
        out = {
            # accepted: move on; rejected: back to the last accepted point and its opt state
            "params": sel(new_p, c["good_params"]),
            "opt_state": jax.tree.map(sel, new_opt, c["good_opt_state"]),
            "good_params": sel(p, c["good_params"]),
            "good_opt_state": jax.tree.map(sel, c["opt_state"], c["good_opt_state"]),
            "good_loss": jnp.where(ok, loss, c["good_loss"]),
            "lr_mult": jnp.where(ok, recovered, c["lr_mult"] * failure_lr_factor),
            "n_failed": c["n_failed"] + (~ok).astype(jnp.int32),
            "best_z": jnp.where(better[:, None], p, c["best_z"]),
            "best_loss": jnp.where(better, loss, c["best_loss"]),
        }
        gnorm = jnp.sqrt(jnp.sum(jnp.where(jnp.isfinite(g), g, 0.0) ** 2, axis=-1))
        gnorm = jnp.where(jnp.all(jnp.isfinite(g), axis=-1), gnorm, jnp.nan)
        return out, (loss, ok, gnorm)

    start = 0
    history: list[dict[str, Any]] = []
    carry = init_carry()

    if run_dir is not None:
        man = run_dir.read_manifest()
        if man is None or (resume and set(man.get("config", {})) == {"gradient_fit"}):
            run_dir.write_manifest(
                {"gradient_fit": config}, {"seed": int(seed)}, {}, resume=resume, volatile=_VOLATILE
            )
        elif not resume and run_dir.checkpoint_steps():
            raise FileExistsError(
                f"{run_dir.path} already holds checkpoints; pass resume=True or use a new folder"
            )
        if resume:
            ck = run_dir.latest_checkpoint(carry)
            if ck is not None:
                start, saved, extra = ck
                diff = config_diff(extra["config"], config, _VOLATILE)
                if diff:
                    raise ConfigMismatchError(diff, where=f"checkpoint in {run_dir.path}")
                carry = _to_device(saved)
                history = list(extra["history"])
                run_dir.reset_history(history)

    def checkpoint(step):
        run_dir.save_checkpoint(step, _to_host(carry), {"config": config, "history": history})

    best_so_far = min((h["best_so_far"] for h in history), default=math.inf)
    n_failed_total = int(history[-1]["n_failed_total"]) if history else 0
    bar = tqdm(
        total=steps,
        initial=min(start, steps),
        disable=not progress,
        desc="gradient_fit",
        dynamic_ncols=True,
        leave=False,
    )
    try:
        for s in range(start, steps):
            carry, (loss, ok, gnorm) = step_fn(carry)
            carry = _strong(carry)
            loss, ok, gnorm = np.asarray(loss, np.float64), np.asarray(ok), np.asarray(gnorm)
            fin = loss[ok]
            n_fail = int((~ok).sum())
            n_failed_total += n_fail
            if fin.size:
                best_so_far = min(best_so_far, float(fin.min()))
            gfin = gnorm[np.isfinite(gnorm)]
            row = {
                "step": s,
                "best": float(fin.min()) if fin.size else math.inf,
                "mean": float(fin.mean()) if fin.size else math.nan,
                "median": float(np.median(fin)) if fin.size else math.nan,
                "best_so_far": best_so_far,
                "n_failed": n_fail,
                "n_failed_total": n_failed_total,
                "grad_norm_median": float(np.median(gfin)) if gfin.size else math.nan,
                "lr_mult_min": float(np.min(np.asarray(carry["lr_mult"]))),
            }
            history.append(row)
            if run_dir is not None:
                run_dir.append_history(row)
                if (s + 1) % checkpoint_every == 0 or s + 1 == steps:
                    checkpoint(s + 1)
            bar.update(1)
            bar.set_postfix(best=f"{best_so_far:.4g}", failed=n_failed_total)
    finally:
        bar.close()
    done = max(start, steps)
    if run_dir is not None and start >= steps and not run_dir.checkpoint_steps():
        checkpoint(done)

    # final points: evaluate, fall back to the last accepted point where non-finite
    h = _to_host(carry)
    if final_eval:
        final_loss = np.asarray(vloss(jnp.asarray(h["params"])), np.float64)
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
    return FitResult(
        best_z=bz[i].copy(),
        best_loss=float(bl[i]),
        z=z,
        loss=zl,
        best_z_per_start=bz,
        best_loss_per_start=bl,
        n_failed=np.asarray(h["n_failed"]),
        lr_mult=np.asarray(h["lr_mult"]),
        history=history,
        steps=done,
    )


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
