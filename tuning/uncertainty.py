"""Parameter uncertainty of a fit, in parameter units.

* ``gradient`` fits: Gauss-Newton curvature of the least-squares tracking loss at the optimum,
  ``H = (2/N) J^T J`` with ``J`` the Jacobian of the N pooled residuals (all fit trials and
  measured channels) by central secants of the rollouts (:func:`curvature` says why not
  tangents), given to :func:`tuning.gradient.curvature_uncertainty` as the local quadratic model
  of the mean squared error, i.e. ``cov(z) = s^2 (J^T J)^-1`` with ``s^2 = sum r^2 / (N - dim)``.
  It assumes independent residuals of one common variance; measured signals sampled faster than
  their noise decorrelates make it too small.
* ``cmaes`` fits: the final search distribution's spread (``population_uncertainty``): a
  sensitivity measure, not a confidence interval; and beside it the Gauss-Newton errors at the
  result in each parameter's bound interval, the parameters on a bound held there
  (:func:`bounded_curvature`, also usable at any point, e.g. a shipped parameter set).

Both are mapped from the spec's unconstrained ``z`` to parameter units by the delta method
(:func:`delta_method`).
"""

from __future__ import annotations

from collections.abc import Sequence
from types import SimpleNamespace
from typing import NamedTuple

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
        return _residual_rows(batch, prepared, jax.vmap(spec.to_params)(zs), chunk_size,
                              progress)

    return fn


def _residual_rows(batch: Batch, prepared: Sequence[PreparedTrial], params, chunk_size,
                   progress) -> np.ndarray:
    """(K, N) pooled residuals of a batch of K parameter sets; NaN rows where a rollout
    failed."""
    res = batch.run(params, chunk_size=chunk_size, progress=progress)
    heads = np.asarray(res.values.head)
    rows = []
    for i in range(heads.shape[0]):
        outs = [SimpleNamespace(head=heads[i, m, : batch.infos[m].n_rec])
                for m in range(len(prepared))]
        r = residuals(prepared, outs)
        rows.append(r if np.all(res.status[i] == 0) else np.full_like(r, np.nan))
    return np.asarray(rows, np.float64)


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


# ------------------------------------------------------------------------------------------------
# at a point with parameters on their bounds
# ------------------------------------------------------------------------------------------------
class BoundedCurvature(NamedTuple):
    """Gauss-Newton standard errors at a point where some parameters sit on their bounds
    (:func:`bounded_curvature`); arrays over the spec's free parameters, in their units."""

    values: np.ndarray  # (dim,) the point
    at_bound: np.ndarray  # (dim,) -1 on the lower bound, +1 on the upper, 0 inside
    std: np.ndarray  # (dim,) standard errors of the inside ones (NaN on a bound)
    std_ar1: np.ndarray  # (dim,) the same with the residuals' lag-1 autocorrelation allowed for
    corr: np.ndarray  # (dim, dim) their correlations (NaN rows and columns on a bound)
    slope: np.ndarray  # (dim,) d(mean squared residual)/d value (one-sided, inward, on a bound)
    pushes: np.ndarray  # (dim,) bool: on a bound, and the data would move it past the bound
    rms: float  # the residuals' RMS at the point
    rho: float  # lag-1 autocorrelation of the residuals within each trial
    n_points: int
    n_eff: float  # n_points (1 - rho) / (1 + rho)
    eigvals: np.ndarray  # of the inside block's J^T J, in unit coordinates
    rollouts: int  # parameter sets run (each over every trial)


def lag1_autocorrelation(segments: Sequence[np.ndarray]) -> float:
    """Pooled lag-1 autocorrelation of residual series: ``sum r_t r_(t+1) / sum r_t^2`` over
    ``segments``, each (L,) or (L, channels) in time order (one per trial; no product across a
    segment's end or between channels)."""
    num = den = 0.0
    for seg in segments:
        seg = np.asarray(seg, np.float64)
        seg = seg.reshape(len(seg), -1)
        num += float(np.sum(seg[:-1] * seg[1:]))
        den += float(np.sum(seg * seg))
    return num / den if den > 0 else 0.0


def bounded_curvature(spec: ParamSpec, values, batch: Batch, prepared: Sequence[PreparedTrial],
                      h: float = 0.01, bound_tol: float = 5e-3, chunk_size: int | None = None,
                      progress: bool = False) -> BoundedCurvature:
    """Gauss-Newton standard errors of ``spec``'s free parameters at ``values`` (parameter
    units) for the pooled tracking residuals of ``prepared``, where some may sit on a bound.

    :func:`curvature` works in the search's unconstrained ``z``, where a value on a bound is at
    infinity (the sigmoid is flat there, and a fit's ``init_z`` moves it 1 % inside). Here the
    Jacobian is taken in the unit coordinate ``u`` of each bound interval
    (:meth:`ParamSpec.unit_of_values`): central secants ``+-h`` inside, one-sided ``h`` inward
    within ``h`` of a bound. A parameter within ``bound_tol`` of a bound (in ``u``) is held
    there, the active-constraint treatment: the covariance is ``s^2 (J_I^T J_I)^-1`` of the
    inside ones ``I`` only, ``s^2 = sum r^2 / (N - |I|)``, mapped to parameter units.
    ``slope`` is d(mean squared residual)/d value for every parameter (one-sided where its
    secant is), and for one on a bound ``pushes`` says whether that error rises inward (the
    data would take it past the bound).

    ``std`` assumes independent residuals. Measured kinematics sampled faster than their error
    decorrelates are not: ``std_ar1`` scales it by ``sqrt((1 + rho) / (1 - rho))``, the
    variance inflation of a regression with AR(1) errors of lag-1 correlation ``rho``
    (:func:`lag1_autocorrelation` of the residuals at ``values``), an estimate of the same
    order, not an exact interval. Every rollout (the point and its at most 2 dim secants) runs
    in one batch.
    """
    v0 = np.asarray(values, np.float64).reshape(spec.dim)
    u0 = spec.unit_of_values(v0)
    tol = 1e-6  # float32 rounding of a value on its bound (e.g. exp(log lo) one ulp under lo)
    if np.any(u0 < -tol) or np.any(u0 > 1 + tol):
        bad = [f"{n}={x:g}" for n, x, u in zip(spec.names, v0, u0, strict=True)
               if not -tol <= u <= 1 + tol]
        raise ValueError(f"bounded_curvature: values outside their bounds: {', '.join(bad)}")
    u0 = np.clip(u0, 0.0, 1.0)
    at = np.where(u0 <= bound_tol, -1, np.where(u0 >= 1 - bound_tol, 1, 0))
    rows, plan = [u0], []  # plan: (j, +row, -row or None, step)
    for j in range(spec.dim):
        lo_room, hi_room = u0[j] >= h, u0[j] <= 1 - h
        e = np.zeros(spec.dim)
        e[j] = h
        if lo_room and hi_room:
            rows += [u0 + e, u0 - e]
            plan.append((j, len(rows) - 2, len(rows) - 1, 2 * h))
        else:  # one-sided, inward
            s = 1.0 if not lo_room else -1.0
            rows.append(u0 + s * e)
            plan.append((j, len(rows) - 1, None, s * h))
    vs = spec.values_of_unit(np.asarray(rows))
    vs[0] = v0  # the point itself, exactly
    dtype = jnp.zeros(()).dtype
    params = spec.from_values(jnp.asarray(vs.astype(dtype)))
    R = _residual_rows(batch, prepared, params, chunk_size, progress)
    r0 = R[0]
    if not np.all(np.isfinite(R)):
        bad = sorted({spec.names[j] for j, a, b, _ in plan
                      if not np.all(np.isfinite(R[a])) or (b is not None
                                                          and not np.all(np.isfinite(R[b])))})
        raise ValueError("bounded_curvature: a rollout failed at the point or its secants "
                         f"({', '.join(bad) or 'the point itself'})")
    N = r0.size
    Ju = np.empty((N, spec.dim))
    for j, a, b, step in plan:
        Ju[:, j] = (R[a] - (R[b] if b is not None else r0)) / step
    # du/dv: 1 / (b - a) for linear entries, 1 / ((b - a) v) for log ones
    dudv = 1.0 / ((spec._b - spec._a) * np.where(spec._log, v0, 1.0))
    slope = 2.0 / N * (Ju.T @ r0) * dudv  # d mean(r^2) / d v
    inward = np.where(at < 0, 1.0, -1.0)
    pushes = (at != 0) & (slope * inward > 0)
    inside = np.flatnonzero(at == 0)
    JI = Ju[:, inside]
    A = JI.T @ JI
    eig = np.linalg.eigvalsh(A) if inside.size else np.zeros(0)
    s2 = float(r0 @ r0) / max(N - inside.size, 1)
    cov_u = s2 * np.linalg.pinv(A) if inside.size else np.zeros((0, 0))
    D = 1.0 / dudv[inside]
    cov = D[:, None] * cov_u * D[None, :]
    std = np.full(spec.dim, np.nan)
    std[inside] = np.sqrt(np.maximum(np.diag(cov), 0.0))
    corr = np.full((spec.dim, spec.dim), np.nan)
    if inside.size:
        d = np.sqrt(np.maximum(np.diag(cov), 1e-300))
        corr[np.ix_(inside, inside)] = cov / np.outer(d, d)
    segments, k = [], 0  # residuals() ravels each trial's (L, channels) block in time order
    for pt in prepared:
        segments.append(r0[k:k + pt.n_residuals].reshape(len(pt.t), -1))
        k += pt.n_residuals
    rho = lag1_autocorrelation(segments)
    rho_c = min(max(rho, 0.0), 1.0 - 1e-12)
    return BoundedCurvature(
        values=v0, at_bound=at, std=std, std_ar1=std * np.sqrt((1 + rho_c) / (1 - rho_c)),
        corr=corr, slope=slope, pushes=pushes, rms=float(np.sqrt(np.mean(r0**2))), rho=rho,
        n_points=N, n_eff=N * (1 - rho_c) / (1 + rho_c), eigvals=eig, rollouts=len(rows))
