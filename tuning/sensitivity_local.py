"""Local sensitivity: the Jacobian of a problem's outputs at one parameter set, by forward-mode
automatic differentiation (``jax.jacfwd``: one tangent per parameter, all in one compiled call;
the cost of ~D forward rollouts and no reverse-mode tape, the right mode while the parameters
are few and the rollouts long), reported as elasticities.

For output ``y`` and parameter ``p`` (at the point ``p0``):

* ``dy_dp``: the raw derivative (units of y per unit of p);
* ``elasticity = (p / y) dy/dp = d log|y| / d log|p|``: the % change of y per % change of p,
  comparable across parameters of different units. For a log-scaled spec entry (``log=True``,
  ``lo > 0``) this is the derivative in the spec's own coordinate ``log p`` divided by y; the
  same number. It is undefined, reported as NaN with a flag, where ``p = 0`` (a gain or delay at
  0: ``log p`` does not exist; the limit would be 0 whatever the slope, which would read as
  "insensitive") or ``|y| <= ZERO_Y`` (e.g. the roll of a pure braking run); ``dy_du`` is then
  the number to read;
* ``dy_du = dy/dp * dp/du``: the change of y per unit of the spec's unit coordinate u (the whole
  range ``hi - lo``, or the whole log range for log entries, ``dp/du = p (log hi - log lo)``):
  defined everywhere, and the local counterpart of the Morris elementary effects
  (:mod:`tuning.sensitivity_global` samples in the same u).

Outputs with kinks. The exact metrics are piecewise smooth in the parameters: a peak is the
value of the sample at its argmax (the derivative jumps where the argmax moves to another sample
or |x| crosses 0), an activation clipped at 0 or 1 has slope 0 while saturated, the delay line
interpolates between whole steps (a kink at every multiple of dt), and times counted in whole
samples (``settling_time_s``, ``*_time_s``) are piecewise constant: their derivative is 0 almost
everywhere and says nothing (use ``settling_time_smooth_s``). The derivatives reported are the
one-sided values of the smooth piece the point lies on, exact almost everywhere; a central
finite difference agrees unless a kink lies within its step (``LocalConfig.fd_step`` checks
every entry against one, through the batched path).

A failed world (status != 0) at the point has no derivatives: its entries are NaN and flagged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_rider.csvio import InputError
from mjx_rider.rollout import STATUS
from tuning.sensitivity_problems import Problem

ZERO_Y = 1e-12  # |y| at or below this: elasticity undefined (y = 0)


@dataclass(frozen=True)
class LocalConfig:
    """``at``: the parameter values (D,) of the point (None: the problem's default, for the
    model the spec's inits = its base values); ``fd_step``: also compute central finite
    differences with the relative step ``h = fd_step * |p|`` (``fd_step * (hi - lo)`` at p = 0),
    2D rollouts through the batched path, to check the AD derivatives (None: no check)."""

    at: tuple[float, ...] | None = None
    fd_step: float | None = None


class LocalResult(NamedTuple):
    """Local sensitivities; arrays (K outputs, D parameters)."""

    params: tuple[str, ...]
    outputs: tuple[str, ...]
    at: np.ndarray  # (D,) parameter values of the point
    y: np.ndarray  # (K,) outputs at the point
    status: np.ndarray  # (K,) 0 ok
    dy_dp: np.ndarray  # (K, D) raw derivatives (forward-mode AD)
    elasticity: np.ndarray  # (K, D) d log y / d log p (NaN where undefined: flags)
    dy_du: np.ndarray  # (K, D) per unit of the spec's unit coordinate
    flags: list[list[str]]  # (K, D) '' or why an entry is NaN
    dy_dp_fd: np.ndarray | None = None  # (K, D) central finite differences, if asked


def jacobian_program(problem: Problem):
    """The jitted ``(values (D,), point_args) -> (dy/dp, (y, status))`` of a local study:
    ``jax.jacfwd`` of ``problem.point``, with ``problem.point_args`` traced (not folded in)."""
    if problem.point is None:
        raise InputError("sensitivity: this problem has no differentiable point function")

    def f(v, args):
        y, st = problem.point(v) if args is None else problem.point(v, args)
        return y, (y, st)

    return jax.jit(jax.jacfwd(f, has_aux=True))


def jacobian(problem: Problem, at) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(y (K,), status (K,), dy/dp (K, D))`` at ``at`` by ``jax.jacfwd`` of ``problem.point``."""
    fn = jacobian_program(problem)
    v0 = jnp.asarray(np.asarray(at, float), jnp.zeros(()).dtype)
    jac, (y, st) = fn(v0, problem.point_args)
    return np.asarray(y, float), np.asarray(st, np.int32), np.asarray(jac, float)


def central_differences(problem: Problem, at, rel_step: float) -> np.ndarray:
    """(K, D) central differences ``(y(p + h e_i) - y(p - h e_i)) / 2h`` with ``h = rel_step
    |p_i|`` (``rel_step (hi - lo)`` where p_i = 0), all 2D points in one batch."""
    at = np.asarray(at, float)
    d = at.size
    h = rel_step * np.where(at != 0, np.abs(at), np.asarray(problem.space.hi)
                            - np.asarray(problem.space.lo))
    pts = np.concatenate([at + np.diag(h), at - np.diag(h)])
    y, st = problem.batch(pts)
    fd = (y[:d] - y[d:]).T / (2 * h[None, :])
    bad = (st[:d] != 0) | (st[d:] != 0)
    return np.where(bad.T, np.nan, fd)


def elasticities(at, y, dy_dp, status, unit_scale):
    """``(elasticity, dy_du, flags)`` from the raw derivatives (module docstring's rules)."""
    at, y = np.asarray(at, float), np.asarray(y, float)
    k, d = dy_dp.shape
    dy_du = dy_dp * np.asarray(unit_scale, float)[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        el = dy_dp * at[None, :] / y[:, None]
    flags = [["" for _ in range(d)] for _ in range(k)]
    for i in range(k):
        for j in range(d):
            why = ""
            if status[i] != 0:
                why = f"world failed ({STATUS[int(status[i])]})"
            elif not np.isfinite(dy_dp[i, j]):
                why = "non-finite derivative"
            elif abs(y[i]) <= ZERO_Y:
                why = "y = 0: elasticity undefined, read dy_du"
            elif at[j] == 0:
                why = "p = 0: elasticity undefined, read dy_du"
            if why:
                flags[i][j] = why
                el[i, j] = np.nan
                if status[i] != 0 or why.startswith("non-finite"):
                    dy_du[i, j] = dy_dp[i, j] = np.nan
    return el, dy_du, flags


def local_sensitivity(problem: Problem, config: LocalConfig = LocalConfig()) -> LocalResult:
    """Jacobian, elasticities and (optionally) finite-difference check at ``config.at``."""
    at = problem.at if config.at is None else np.asarray(config.at, float)
    if at is None:
        raise InputError("sensitivity: no point given for the local study (LocalConfig.at)")
    at = np.asarray(at, float)
    if at.shape != (problem.space.dim,):
        raise InputError(f"sensitivity: the point has {at.size} values for "
                         f"{problem.space.dim} parameters")
    y, st, jac = jacobian(problem, at)
    dy_dp = np.array(jac, float)
    el, dy_du, flags = elasticities(at, y, dy_dp, st, problem.space.unit_scale(at))
    fd = None
    if config.fd_step is not None:
        if not config.fd_step > 0:
            raise InputError(f"sensitivity: fd_step must be > 0, got {config.fd_step}")
        fd = central_differences(problem, at, config.fd_step)
    return LocalResult(problem.space.names, problem.outputs, at, y, st, dy_dp, el, dy_du,
                       flags, fd)


def rows(res: LocalResult) -> list[dict]:
    """One table row per (output, parameter)."""
    out = []
    for i, o in enumerate(res.outputs):
        for j, p in enumerate(res.params):
            r = {"output": o, "parameter": p, "p": res.at[j], "y": res.y[i],
                 "dy_dp": res.dy_dp[i, j], "elasticity": res.elasticity[i, j],
                 "dy_du": res.dy_du[i, j], "status": STATUS[int(res.status[i])],
                 "flag": res.flags[i][j]}
            if res.dy_dp_fd is not None:
                fd = res.dy_dp_fd[i, j]
                r["dy_dp_fd"] = fd
                scale = max(abs(fd), abs(res.dy_dp[i, j]))
                r["fd_rel_diff"] = (abs(res.dy_dp[i, j] - fd) / scale if scale > 0 else 0.0)
            out.append(r)
    return out
