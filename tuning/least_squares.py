"""Levenberg-Marquardt on batched rollouts: the fit's tracking loss as a least-squares problem.

A tracking fit minimises ``f(z) = (1/M) sum_m sqrt(||r_m(z)||^2 / N_m + eps^2)``, the mean over
the M fitted trials of each trial's RMS tracking error (``Objective({"tracking_rms": 1})``,
smooth form; ``r_m`` the trial's N_m residuals, simulated - measured, deg). It is a sum of
squares in disguise, and a Gauss-Newton method uses that structure: from the residuals and their
Jacobian ``J`` alone it models the loss's curvature, so it needs no step size (measured: 6
iterations for tests/test_fit.py's trial, 8-10 in the identifiability study's one-trial cases;
experiments/README.md).

Each iteration, for every start at once:

1. the Jacobian ``J_m = dr_m/dz`` by central secants, ``+-h_j`` in each coordinate: the ``2 dim``
   perturbed parameter sets of every start in one batched call (secants, not tangents, for the
   delay's sake: :func:`tuning.uncertainty.curvature`), or, given a ``jacobian`` function, by
   forward-mode autodiff through the rollouts;
2. the weighted Gauss-Newton model ``f(z + d) ~ f(z) + sum_m c_m (||r_m + J_m d||^2 - ||r_m||^2)``
   with ``c_m = 1 / (2 M N_m s_m)``, ``s_m`` trial m's smooth RMS at ``z``: its gradient is
   ``f``'s exactly (IRLS for a mean of RMS; with one trial it is plain least squares);
3. the Marquardt step ``(A + lam D) d = -g`` (``A = sum 2 c_m J_m^T J_m``, ``g`` the gradient,
   ``D = diag A``: scale-free in z) for ``K = 2 dim`` damping values ``lam * 10^[-2 .. 3]`` in
   one batched call of the same shape as the secants' (one compile), the best one accepted if
   it lowers ``f``; if none does, ``lam`` grows beyond the largest tried and the Jacobian is
   kept for the next try.

A start stops when two accepted steps in a row lower ``f`` by less than ``tol`` (relative; one
such step may be a heavily damped one after a rejection) or when no damping up to ``lam_max``
lowers it. Failed rollouts (diverged, non-finite) are residuals of NaN: such a candidate is never
accepted, and a secant whose rollout failed leaves its column of ``J`` zero (that coordinate
does not move in this iteration) and is counted in the history.

It is an :class:`~tuning.driver.Algorithm` (pure ``init`` / ``step`` / ``done`` over a host
state), so :func:`lm_fit` checkpoints and resumes like the other searches. The residual
function is the caller's: ``residuals(zs: (K, dim)) -> (K, N)`` (rows of NaN for failed
rollouts), with ``groups`` (N,) naming each residual's trial.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from tuning import driver

EPS = 1e-3  # deg: the smooth RMS floor of metrics.tracking_rms (smooth=True)


@dataclasses.dataclass(frozen=True)
class LMOptions:
    """``lam0``: initial damping (Marquardt-scaled); ``tol``: relative decrease of the loss
    below which two accepted steps in a row end a start; ``lam_max``: damping beyond which a
    start that finds no descent stops; ``h``: secant step per coordinate of z, (dim,) or a
    scalar."""

    lam0: float = 1e-2
    tol: float = 1e-4
    lam_max: float = 1e8
    h: Any = 1e-2

    def config(self) -> dict:
        h = np.atleast_1d(np.asarray(self.h, np.float64))
        return {"lam0": float(self.lam0), "tol": float(self.tol),
                "lam_max": float(self.lam_max), "h": [float(x) for x in h]}


class Groups(NamedTuple):
    """Which trial each residual belongs to: ``index`` (N,) in ``0..M-1``, ``sizes`` (M,)."""

    index: np.ndarray
    sizes: np.ndarray

    @classmethod
    def from_sizes(cls, sizes) -> Groups:
        sizes = np.asarray(sizes, np.int64)
        return cls(np.repeat(np.arange(len(sizes)), sizes), sizes)


def _smooth_rms(r: np.ndarray, groups: Groups) -> np.ndarray:
    """(K, M) smooth RMS of each group of each row of ``r`` (K, N); non-finite residuals
    count as 0 (the callers mark those rows)."""
    r = np.nan_to_num(np.atleast_2d(np.asarray(r, np.float64)), nan=0.0, posinf=0.0,
                      neginf=0.0)
    ss = np.zeros((r.shape[0], len(groups.sizes)))
    np.add.at(ss.T, groups.index, (r**2).T)
    return np.sqrt(ss / groups.sizes + EPS**2)


def losses(r: np.ndarray, groups: Groups) -> np.ndarray:
    """``f`` of each row of ``r`` (K, N): the mean over groups of the smooth RMS (inf for a row
    with a non-finite residual)."""
    f = np.mean(_smooth_rms(r, groups), axis=1)
    return np.where(np.all(np.isfinite(np.atleast_2d(r)), axis=1), f, np.inf)


def weights(r: np.ndarray, groups: Groups) -> np.ndarray:
    """``sqrt(2 c_m)`` per residual (N,): ``A = J_w^T J_w``, ``g = J_w^T r_w`` with
    ``J_w, r_w`` the rows scaled by it (module docstring, step 2)."""
    s = _smooth_rms(r, groups)[0]
    c = 1.0 / (2 * len(groups.sizes) * groups.sizes * s)
    return np.sqrt(2 * c)[groups.index]


def marquardt_steps(J: np.ndarray, r: np.ndarray, w: np.ndarray, lams) -> np.ndarray:
    """Steps ``d`` (L, dim) solving ``(A + lam D) d = -g`` for each damping in ``lams``."""
    Jw, rw = J * w[:, None], r * w
    A, g = Jw.T @ Jw, Jw.T @ rw
    D = np.maximum(np.diag(A), 1e-12 * max(float(np.max(np.diag(A))), 1e-300))
    out = []
    for lam in np.atleast_1d(lams):
        M = A + lam * np.diag(D)
        try:
            out.append(-np.linalg.solve(M, g))
        except np.linalg.LinAlgError:
            out.append(-np.linalg.lstsq(M, g, rcond=None)[0])
    return np.array(out)


def secant_points(z: np.ndarray, h: np.ndarray) -> np.ndarray:
    """``[z + h_j e_j for j] + [z - h_j e_j for j]`` of each start: (S * 2 dim, dim)."""
    S, d = z.shape
    E = np.diag(h)
    return np.concatenate([np.concatenate([zi + E, zi - E]) for zi in z]).reshape(S * 2 * d, d)


def secant_jacobian(rp: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(J (N, dim), ok (dim,))`` from one start's ``2 dim`` residual rows (+h block, -h
    block); a coordinate whose either rollout failed gets a zero column and ``ok`` False."""
    d = h.size
    J = (rp[:d] - rp[d:]).T / (2 * h)
    ok = np.all(np.isfinite(J), axis=0)
    return np.where(ok, J, 0.0), ok


FACTORS_DECADES = (-2.0, 3.0)


def damping_factors(k: int) -> np.ndarray:
    """The ``k`` multipliers of ``lam`` tried in one iteration: ``10^[-2 .. 3]``."""
    return 10.0 ** np.linspace(*FACTORS_DECADES, k)


def levenberg_marquardt(residuals: Callable[[np.ndarray], np.ndarray], groups: Groups,
                        options: LMOptions = LMOptions(),
                        jacobian: Callable | None = None) -> driver.Algorithm:
    """The LM iteration as a :class:`~tuning.driver.Algorithm` (module docstring).

    ``jacobian``: ``zs (S, dim) -> (r (S, N), J (S, N, dim))``, e.g. forward-mode autodiff
    through the rollouts (:func:`tuning.uncertainty.residual_jacobian_fn`), used instead of the
    secants (one call of S rows, counted as S rollouts).

    ``init(z0s: (S, dim)) -> state``; ``step(state) -> (state, row)``: one iteration of every
    start, at most two calls of ``residuals`` with ``S * 2 dim`` rows each; ``done(state)``:
    every start has stopped. The state's leaves are numpy arrays (``z``, ``loss``, ``r``,
    ``lam``, ``J``, ``J_fresh``, ``stopped``, ``small`` per start; counters)."""
    n_res = int(groups.index.size)

    def init(z0s):
        z0s = np.atleast_2d(np.asarray(z0s, np.float64))
        r = np.asarray(residuals(z0s), np.float64).reshape(z0s.shape[0], n_res)
        S, d = z0s.shape
        f = losses(r, groups)
        return {"z": z0s, "loss": f, "r": r,
                "lam": np.full(S, float(options.lam0)), "J": np.zeros((S, n_res, d)),
                "J_fresh": np.zeros(S, np.int8), "stopped": np.zeros(S, np.int8),
                "small": np.zeros(S, np.int8), "iteration": np.int64(0),
                "rollouts": np.int64(S),
                "n_failed_total": np.int64(int((~np.isfinite(f)).sum())),
                "best_so_far": np.float64(np.min(f))}

    def step(state):
        z, loss, r = state["z"], state["loss"], state["r"]
        S, d = z.shape
        h = np.broadcast_to(np.asarray(options.h, np.float64), (d,))
        lam, J = state["lam"].copy(), state["J"].copy()
        fresh, stopped = state["J_fresh"].copy(), state["stopped"].copy()
        small = state["small"].copy()
        rollouts, n_fail = int(state["rollouts"]), 0
        bad_cols = 0
        need = ~(fresh.astype(bool) | stopped.astype(bool))
        if need.any() and jacobian is not None:
            _, Jn = jacobian(z)
            rollouts += S
            for s in np.flatnonzero(need):
                ok = np.all(np.isfinite(Jn[s]), axis=0)
                J[s] = np.where(ok, Jn[s], 0.0)
                bad_cols += int((~ok).sum())
                fresh[s] = 1
        elif need.any():
            rp = np.asarray(residuals(secant_points(z, h)), np.float64).reshape(S, 2 * d, n_res)
            rollouts += S * 2 * d
            n_fail += int((~np.all(np.isfinite(rp), axis=2)).sum())
            for s in range(S):
                if not fresh[s] and not stopped[s]:
                    J[s], ok = secant_jacobian(rp[s], h)
                    bad_cols += int((~ok).sum())
                    fresh[s] = 1
        k = 2 * d
        fac = damping_factors(k)
        cand = np.empty((S, k, d))
        for s in range(S):
            if stopped[s] or not np.isfinite(loss[s]):
                cand[s] = z[s]
                continue
            cand[s] = z[s] + marquardt_steps(J[s], r[s], weights(r[s], groups), lam[s] * fac)
        rc = np.asarray(residuals(cand.reshape(S * k, d)), np.float64).reshape(S, k, n_res)
        rollouts += S * k
        fc = losses(rc.reshape(S * k, n_res), groups).reshape(S, k)
        n_fail += int((~np.isfinite(fc)).sum())
        z, loss, r = z.copy(), loss.copy(), r.copy()
        accepted = np.zeros(S, bool)
        for s in range(S):
            if stopped[s] or not np.isfinite(loss[s]):
                stopped[s] = 1
                continue
            b = int(np.argmin(fc[s]))
            if fc[s, b] < loss[s]:
                rel = (loss[s] - fc[s, b]) / max(loss[s], 1e-300)
                z[s], r[s], loss[s] = cand[s, b], rc[s, b], fc[s, b]
                lam[s] = lam[s] * fac[b] * 0.3
                fresh[s], accepted[s] = 0, True
                small[s] = small[s] + 1 if rel < options.tol else 0
                if small[s] >= 2:
                    stopped[s] = 1
            else:
                lam[s] = lam[s] * fac[-1] * 10.0
                if lam[s] > options.lam_max:
                    stopped[s] = 1
        fin = loss[np.isfinite(loss)]
        best = float(fin.min()) if fin.size else math.inf
        best_so_far = min(float(state["best_so_far"]), best)
        n_failed_total = int(state["n_failed_total"]) + n_fail
        new = {"z": z, "loss": loss, "r": r, "lam": lam, "J": J, "J_fresh": fresh,
               "stopped": stopped, "small": small,
               "iteration": np.int64(int(state["iteration"]) + 1),
               "rollouts": np.int64(rollouts), "n_failed_total": np.int64(n_failed_total),
               "best_so_far": np.float64(best_so_far)}
        row = {"iteration": int(state["iteration"]), "best": best, "best_so_far": best_so_far,
               "median": float(np.median(fin)) if fin.size else math.nan,
               "accepted": int(accepted.sum()), "stopped": int(stopped.sum()),
               "lam_median": float(np.median(lam)), "rollouts": rollouts,
               "n_failed": n_fail, "n_failed_total": n_failed_total,
               "jacobian_columns_failed": bad_cols}
        return new, row

    def done(state):
        return bool(np.all(state["stopped"]))

    def structure(state):
        return {"S": int(state["z"].shape[0]), "dim": int(state["z"].shape[1])}

    def template(st):
        S, d = st["S"], st["dim"]
        zf = np.zeros(S)
        return {"z": np.zeros((S, d)), "loss": zf, "r": np.zeros((S, n_res)), "lam": zf,
                "J": np.zeros((S, n_res, d)), "J_fresh": np.zeros(S, np.int8),
                "stopped": np.zeros(S, np.int8), "small": np.zeros(S, np.int8),
                "iteration": np.int64(0), "rollouts": np.int64(0), "n_failed_total": np.int64(0),
                "best_so_far": np.float64(0)}

    return driver.Algorithm(init=init, step=step, done=done, structure=structure,
                            template=template)


class LMResult(NamedTuple):
    best_z: np.ndarray  # (dim,) the best start's point
    best_loss: float
    z: np.ndarray  # (S, dim) every start's last accepted point
    loss: np.ndarray  # (S,)
    iterations: int
    rollouts: int  # parameter sets evaluated (each on every trial)
    converged: bool  # every start stopped before the budget
    history: list
    elapsed_s: float


def _postfix(row) -> dict[str, Any]:
    return {"best": f"{row['best_so_far']:.4g}", "lam": f"{row['lam_median']:.2g}",
            "stopped": row["stopped"]}


def lm_fit(residuals: Callable[[np.ndarray], np.ndarray], groups: Groups, z0s,
           options: LMOptions = LMOptions(), *, steps: int = 50,
           run: driver.RunConfig = driver.RunConfig(), checkpoint_every: int = 1,
           jacobian: Callable | None = None) -> LMResult:
    """Minimise the mean RMS of ``residuals`` (module docstring) from every row of ``z0s`` by
    Levenberg-Marquardt, at most ``steps`` iterations (a resume may raise it), checkpointed in
    ``run.run_dir``; ``jacobian`` as in :func:`levenberg_marquardt` (None: secants)."""
    z0s = np.atleast_2d(np.asarray(z0s, np.float64))
    config = {"optimizer_fn": "lm_fit", **options.config(), "n_starts": int(z0s.shape[0]),
              "dim": int(z0s.shape[1]), "n_residuals": int(groups.index.size),
              "group_sizes": [int(x) for x in groups.sizes],
              "z0s_sha256": hashlib.sha256(np.ascontiguousarray(z0s).tobytes()).hexdigest(),
              "steps": int(steps), "checkpoint_every": int(checkpoint_every),
              "jacobian": "secant" if jacobian is None else "given"}
    lp = driver.loop(levenberg_marquardt(residuals, groups, options, jacobian), z0s,
                     name="lm_fit",
                     config=config, postfix=_postfix)
    res = driver.run(lp, steps, run_dir=run.run_dir, resume=run.resume,
                     checkpoint_every=checkpoint_every, progress=run.progress)
    st = res.state
    loss = np.asarray(st["loss"], np.float64)
    i = int(np.argmin(loss))
    history = [{k: v for k, v in row.items() if k != "elapsed_s"} for row in res.history]
    return LMResult(np.asarray(st["z"][i]).copy(), float(loss[i]), np.asarray(st["z"]),
                    loss, res.steps, int(st["rollouts"]), bool(res.done), history,
                    res.elapsed_s)


class Problem(NamedTuple):
    """A least-squares fit for :func:`tuning.search.search`: ``residuals``, ``groups`` and
    ``jacobian`` as in :func:`lm_fit`, the ``options``, and ``scale``: the objective's weight
    (the search reports ``scale * f``)."""

    residuals: Callable[[np.ndarray], np.ndarray]
    groups: Groups
    options: LMOptions = LMOptions()
    scale: float = 1.0
    jacobian: Callable | None = None
