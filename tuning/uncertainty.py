"""Parameter uncertainty of a fit, in parameter units.

* ``gradient`` fits: Gauss-Newton curvature of the least-squares tracking loss at the optimum,
  ``H = (2/N) J^T J`` with ``J`` the Jacobian of the N pooled residuals (all fit trials and
  measured channels) by central secants of the rollouts (:func:`curvature` says why not
  tangents), given to :func:`tuning.gradient.curvature_uncertainty` as the local quadratic model
  of the mean squared error, i.e. ``cov(z) = s^2 (J^T J)^-1`` with ``s^2 = sum r^2 / (N - dim)``.
  It assumes independent residuals of one common variance; measured signals sampled faster than
  their noise decorrelates make it too small.
* ``cmaes`` fits: the final search distribution's spread (``population_uncertainty``): a
  sensitivity measure, not a confidence interval.

Both are mapped from the spec's unconstrained ``z`` to parameter units by the delta method
(:func:`delta_method`).
"""

from __future__ import annotations

from collections.abc import Sequence
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np

from mjx_rider.batch import Batch
from tuning.prepare import PreparedTrial, residuals, simulated
from tuning.spec import ParamSpec


def delta_method(spec: ParamSpec, z, cov_z) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(values, cov, std)`` in parameter units from a z-space covariance.

    ``cov = J cov_z J^T`` with ``J = d values / d z`` at ``z`` (``spec.to_params``' Jacobian,
    by forward-mode autodiff). Coordinates whose z-variance is infinite (flat directions) get an
    infinite std for every parameter that depends on them.
    """
    z = jnp.asarray(z)
    cov_z = np.asarray(cov_z, np.float64)

    def values(zz):
        return spec.values(spec.to_params(zz))

    J = np.asarray(jax.jacfwd(values)(z), np.float64)
    v = np.asarray(values(z), np.float64)
    inf = ~np.isfinite(np.diag(cov_z))
    c = np.where(np.isfinite(cov_z), cov_z, 0.0)
    cov = J @ c @ J.T
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    touched = (np.abs(J[:, inf]) > 0).any(axis=1) if inf.any() else np.zeros(len(v), bool)
    std = np.where(touched, np.inf, std)
    return v, cov, std


def residual_fn(spec: ParamSpec, batch: Batch, prepared: Sequence[PreparedTrial], *,
                chunk_size: int | None = None, progress: bool = False):
    """``zs (K, dim) -> (K, N)``: the pooled tracking residuals of ``prepared`` at each ``z``
    (one batched call; ``batch`` holds the trials' scenarios, in that order); a row is NaN
    where any of its rollouts failed (diverged, non-finite). ``chunk_size``: parameter sets
    per compiled call (fixed: one compile for any K)."""
    dtype = jnp.zeros(()).dtype

    def fn(zs):
        zs = jnp.asarray(np.asarray(zs, np.float64).astype(dtype))
        res = batch.run(jax.vmap(spec.to_params)(zs), chunk_size=chunk_size, progress=progress)
        heads = np.asarray(res.values.head)
        rows = []
        for i in range(heads.shape[0]):
            outs = [SimpleNamespace(head=heads[i, m, : batch.infos[m].n_rec])
                    for m in range(len(prepared))]
            r = residuals(prepared, outs)
            rows.append(r if np.all(res.status[i] == 0) else np.full_like(r, np.nan))
        return np.asarray(rows, np.float64)

    return fn


def residual_jacobian_fn(spec: ParamSpec, batch: Batch, prepared: Sequence[PreparedTrial]):
    """``zs (S, dim) -> (r (S, N), J (S, N, dim))``: the pooled tracking residuals of
    ``prepared`` and their Jacobian in z by forward-mode autodiff through the rollouts
    (``jax.jacfwd``: ``dim`` tangents carried along each world's scan, the S starts vmapped, one
    compiled call). Rows of a start whose rollout failed are NaN. Exact derivatives of the
    simulation, so in the delay they see the 1-step zigzag that :func:`curvature`'s secants
    step over: use a PID derivative filter (``tau_d``) when the delay is free."""
    from mjx_rider import rollout

    mx = rollout.put_model(batch.model)
    dtype = jnp.zeros(()).dtype

    def heads(z):  # (M, n, 2) head pitch, roll; aux: themselves and the statuses
        res = batch.worlds(mx, spec.to_params(z))
        h = res.out.head[..., :2]
        return h, (h, res.status)

    def one(z):
        jac, (h, status) = jax.jacfwd(heads, has_aux=True)(z)
        return h, jac, status

    fn = jax.jit(jax.vmap(one))

    def host(zs):
        zs = jnp.asarray(np.asarray(zs, np.float64).astype(dtype))
        h, jac, status = (np.asarray(x) for x in fn(zs))
        rs, Js = [], []
        for i in range(zs.shape[0]):
            outs = [SimpleNamespace(head=h[i, m]) for m in range(len(prepared))]
            r = residuals(prepared, outs)
            parts = []  # simulated() is linear in the head: it maps the tangents alike
            for m, pt in enumerate(prepared):
                d = simulated(pt, SimpleNamespace(head=jac[i, m]))  # (L, 2, dim)
                parts.append(d[:, pt.channels].reshape(-1, spec.dim))
            J = np.concatenate(parts).astype(np.float64)
            ok = np.all(status[i] == 0)
            rs.append(r if ok else np.full_like(r, np.nan))
            Js.append(J if ok else np.full_like(J, np.nan))
        return np.asarray(rs, np.float64), np.asarray(Js, np.float64)

    return host


def default_secant_step() -> float:
    """The secant step in z: 0.01 in float64, 0.04 in float32.

    Float32 rollouts carry rounding noise that a small step divides by itself
    (``benchmarks/precision_probe.py``; 2-core CPU, the 0.6 g test trial, head pitch secants
    against the step-0.04 one). In float32, ki's secant moved 27 % between steps 0.04 and 0.01
    and 197 % at 0.00125, and kp's 2 % and 12 %. In float64 both stayed within 0.3 % down to
    0.00125, so the difference is noise, not curvature. At 0.04 the float64 secants of kp and
    ki are within 0.3 % of the limit."""
    return 1e-2 if jnp.zeros(()).dtype == jnp.float64 else 4e-2


def secant_steps(spec: ParamSpec, z, dt: float, h: float | None = None) -> np.ndarray:
    """Secant steps in z (dim,): ``h`` (default :func:`default_secant_step`), and for
    ``delay`` at least one time step ``dt`` in seconds (:func:`curvature` says why)."""
    h = default_secant_step() if h is None else h
    dvdz = np.diag(np.asarray(jax.jacfwd(lambda zz: spec.values(spec.to_params(zz)))(
        jnp.asarray(np.asarray(z, np.float64), jnp.zeros(()).dtype)), np.float64))
    out = np.full(spec.dim, float(h))
    for j, name in enumerate(spec.names):
        if name == "delay" and dvdz[j] > 0:
            out[j] = max(out[j], dt / dvdz[j])
    return out


def residual_jacobian(spec: ParamSpec, z, h, batch: Batch, prepared: Sequence[PreparedTrial],
                      progress: bool = False, chunk_size: int | None = None) -> np.ndarray:
    """``d residuals / d z`` (N, dim) of the pooled tracking residuals of ``prepared`` at ``z``
    by central secants of the rollouts, ``+-h[j]`` in coordinate ``j``: the 2 dim perturbed
    parameter sets run as one batch (``batch`` holds the trials' scenarios, in that order)."""
    z = np.asarray(z, np.float64)
    h = np.asarray(h, np.float64)
    steps = np.diag(h)
    rp = residual_fn(spec, batch, prepared, chunk_size=chunk_size, progress=progress)(
        np.concatenate([z + steps, z - steps]))
    d = spec.dim
    return (rp[:d] - rp[d:]).T / (2 * h)


def curvature(spec: ParamSpec, z, r0, batch: Batch, prepared: Sequence[PreparedTrial],
              progress: bool = False, chunk_size: int | None = None):
    """Gauss-Newton curvature of the pooled mean squared error (module docstring).

    ``r0``: the residuals at ``z``. The Jacobian is a central secant, ``+-0.01`` in z (float64;
    ``+-0.04`` in float32: :func:`default_secant_step`), and for
    ``delay`` at least ``+-dt`` in seconds: the delay line interpolates linearly between steps,
    and with the PID's derivative on 1-step differences the outputs zigzag in the delay with
    period ``dt`` (measured: the 0.5 s sled trial's RMS 0.52 deg at 29, 30, 31 ms, 0.61 at 29.5
    and 30.5 ms), so a tangent there measures the zigzag, not the information in the data.
    """
    from tuning.gradient import curvature_uncertainty

    z = np.asarray(z, np.float64)
    J = residual_jacobian(spec, z, secant_steps(spec, z, batch.model.dt), batch, prepared,
                          progress, chunk_size)
    N = r0.size
    H = jnp.asarray(2.0 / N * J.T @ J)
    m0 = float(np.mean(r0**2))
    z_j = jnp.asarray(z)

    def quad(zz):  # the local quadratic model of the mean squared error
        d = zz - z_j
        return m0 + 0.5 * d @ H @ d

    return curvature_uncertainty(quad, z_j, n_points=N)
