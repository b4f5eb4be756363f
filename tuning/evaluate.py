"""Batched evaluation of N parameter sets x M scenarios in one compiled call.

``make_evaluator(model, scenarios, objective)`` compiles ``vmap`` (parameters) of ``vmap``
(scenarios) of one rollout, followed by the objective of each scenario, as a function of
``(mx, params, drives, references)``: the ``mjx.Model`` is an argument, not a closed-over
constant (closing over it bakes its arrays into the program). Scenarios of different lengths
are padded and stacked (``scenarios.stack``); each scenario's objective only sees its own
recorded samples, with its own time offset (``Scenario.t[0]``) for the window ``t_from`` of the
objective, and a world that fails only in the padded tail counts as ok.

Chunking: N is cut into chunks of ``chunk_size`` worlds (times M scenarios); the last chunk is
padded by repeating its last parameter set, so ONE shape is compiled. An explicit
``chunk_size`` (argument, else ``$MJX_RIDER_CHUNK_SIZE``) is used as is for every N (one
compiled shape for every batch size; a smaller N is padded); without one, the chunk is what fits
a memory budget (``$MJX_RIDER_EVAL_MEMORY`` bytes if set, else half of the accelerator's memory,
2 GiB on CPU) by :func:`estimate_world_bytes`, capped at N. Chunks are rounded down to a
multiple of the device count (at least one per device). Sharding: the chunk's N axis is split
over all local devices (``NamedSharding`` on a 1-D mesh ``("n",)``; one CPU device works the
same). A tqdm bar shows progress when there is more than one chunk.

Losses: ``per_scenario[i, m]`` is the objective of world (i, m), +inf if it failed or is not
finite; ``loss[i]`` the (weighted) mean over scenarios, +inf if any scenario with a weight > 0
failed, never NaN.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec
from mujoco import mjx

from mjx_rider import rollout as ro
from mjx_rider import scenarios as sc
from mjx_rider.csvio import InputError
from mjx_rider.model import RiderModel
from mjx_rider.params import RiderParams, default_params
from mjx_rider.scenarios import Scenario
from tuning.objectives import Objective, Reference

__all__ = [
    "EvalResult",
    "Evaluator",
    "broadcast_params",
    "estimate_world_bytes",
    "loss_fn_batch",
    "loss_fn_single",
    "make_evaluator",
    "stack_params",
]

CHUNK_ENV = "MJX_RIDER_CHUNK_SIZE"
MEMORY_ENV = "MJX_RIDER_EVAL_MEMORY"
CPU_BUDGET = 2 * 1024**3  # bytes, default memory budget on CPU
DEFAULT_PENALTY = 1e6  # finite stand-in for a failed world on the gradient path
TRACE_KEYS = ("t", "head", "activation", "activation_side")  # rollout.Outputs fields (traces=)


class EvalResult(NamedTuple):
    loss: np.ndarray  # (N,) weighted mean over scenarios; inf if any (weighted) world failed
    per_scenario: np.ndarray  # (N, M) objective per world; inf for a failed world
    status: np.ndarray  # (N, M) int, rollout.STATUS index (0 ok)
    metrics: dict  # name -> (N, M) exact metrics of Objective.report (empty if metrics=False)


# ------------------------------------------------------------------------------------------------
# parameter batches
# ------------------------------------------------------------------------------------------------
def stack_params(params: Sequence[RiderParams]) -> RiderParams:
    """Stack parameter sets along a new leading axis (N, ...) on every leaf."""
    params = list(params)
    if not params:
        raise InputError("stack_params: empty list")
    return jax.tree_util.tree_map(lambda *x: jnp.stack([jnp.asarray(a) for a in x]), *params)


def broadcast_params(p: RiderParams, n: int) -> RiderParams:
    """``n`` copies of one parameter set, as a batch (n, ...)."""
    return jax.tree_util.tree_map(lambda x: jnp.broadcast_to(jnp.asarray(x),
                                                             (n, *jnp.shape(x))), p)


def batch_size(params_batch: RiderParams) -> int:
    """N of a batch; checks that every leaf has the base shape behind one common leading axis."""
    if not isinstance(params_batch, RiderParams):
        raise InputError(f"expected a RiderParams batch, got {type(params_batch).__name__}")
    ref = default_params()
    sizes = set()
    paths = jax.tree_util.tree_flatten_with_path(params_batch)[0]
    for (path, leaf), base in zip(paths, jax.tree_util.tree_leaves(ref), strict=True):
        shape = jnp.shape(leaf)
        if len(shape) != jnp.ndim(base) + 1 or shape[1:] != jnp.shape(base):
            name = jax.tree_util.keystr(path)
            raise InputError(
                f"parameter batch: leaf {name} has shape {shape}, expected (N, "
                f"{', '.join(map(str, jnp.shape(base)))}) (use stack_params / broadcast_params)"
            )
        sizes.add(shape[0])
    if len(sizes) != 1:
        raise InputError(f"parameter batch: leaves disagree on N: {sorted(sizes)}")
    return sizes.pop()


def _take(params_batch: RiderParams, idx: np.ndarray) -> RiderParams:
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x)[idx], params_batch)


# ------------------------------------------------------------------------------------------------
# memory estimate and chunking
# ------------------------------------------------------------------------------------------------
def estimate_world_bytes(model: RiderModel, steps: int, settings: ro.Settings = ro.Settings(),
                         differentiate: bool = False, itemsize: int | None = None) -> int:
    """Rough device bytes of one world (one scenario, one parameter set).

    Recorded outputs (``steps // record_every`` samples of the Outputs fields) + the scan carry
    (qpos, qvel, activation, delay line) + a few copies of ``mjx.Data`` as step temporaries. When
    differentiating, reverse mode keeps the carry and the step's residuals (~ one ``mjx.Data``)
    for every step (every recorded block with ``settings.checkpoint``).
    """
    itemsize = itemsize or (8 if jax.config.jax_enable_x64 else 4)
    mj = model.mj
    n_rec = steps // settings.record_every
    nforce = model.nmus if settings.record_forces else 0
    rec_width = 1 + 3 + 2 + 6 + 5 + 2 + nforce + 1
    delay_len = int(np.ceil(settings.max_delay / model.dt)) + 2
    carry = mj.nq + mj.nv + model.nmus + 3 * delay_len + 16
    data = _data_floats(model)
    floats = n_rec * rec_width + carry + 4 * data
    if differentiate:
        kept = n_rec if settings.checkpoint else steps
        floats += kept * (carry + data)
    return int(floats * itemsize)


def _data_floats(model: RiderModel) -> int:
    mx = ro.put_model(model)
    shapes = jax.eval_shape(mjx.make_data, mx)
    return int(sum(math.prod(x.shape) for x in jax.tree_util.tree_leaves(shapes)))


def _memory_budget() -> int:
    env = os.environ.get(MEMORY_ENV)
    if env:
        try:
            return int(float(env))
        except ValueError:
            raise InputError(f"${MEMORY_ENV}={env!r}: expected a number of bytes") from None
    dev = jax.local_devices()[0]
    try:
        stats = dev.memory_stats() or {}
    except Exception:  # backends without memory stats
        stats = {}
    limit = stats.get("bytes_limit")
    return int(0.5 * limit) if limit else CPU_BUDGET


def _round_up(n: int, k: int) -> int:
    return -(-n // k) * k


# ------------------------------------------------------------------------------------------------
# the evaluator
# ------------------------------------------------------------------------------------------------
class _ScenarioInfo(NamedTuple):
    name: str
    steps: int  # real (unpadded) steps
    n_rec: int  # real recorded samples
    t0: float  # scenario time of the first sample


def _scenario_infos(model: RiderModel, scenarios: Sequence[Scenario], settings: ro.Settings):
    if not scenarios:
        raise InputError("evaluator: need at least one scenario")
    infos = []
    for s in scenarios:
        if not isinstance(s, Scenario):
            raise InputError(f"evaluator: expected Scenario objects, got {type(s).__name__}")
        if not math.isclose(s.dt, model.dt, rel_tol=1e-9):
            raise InputError(
                f"scenario {s.name}: built for dt={s.dt} s, the model steps dt={model.dt} s"
            )
        n_rec = s.steps // settings.record_every
        if n_rec < 2:
            raise InputError(
                f"scenario {s.name}: {s.steps} steps give {n_rec} recorded samples "
                f"(record_every={settings.record_every}); need >= 2"
            )
        infos.append(_ScenarioInfo(s.name, s.steps, n_rec, float(s.t[0])))
    return tuple(infos)


def _check_refs(references, infos):
    if references is None:
        return [None] * len(infos)
    references = list(references)
    if len(references) != len(infos):
        raise InputError(
            f"evaluator: {len(references)} references for {len(infos)} scenarios (use None for "
            "a scenario without one)"
        )
    for r, info in zip(references, infos, strict=True):
        if r is None:
            continue
        if not isinstance(r, Reference):
            raise InputError(f"scenario {info.name}: reference must be a Reference, got {r!r}")
        L, s = r.head.shape[0], int(r.start)
        if s < 0 or s + L > info.n_rec:
            raise InputError(
                f"scenario {info.name}: reference window [{s}, {s + L}) outside its "
                f"{info.n_rec} recorded samples"
            )
    return references


def _check_weights(weights, infos):
    if weights is None:
        return np.ones(len(infos))
    w = np.asarray(weights, float)
    if w.shape != (len(infos),) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
        raise InputError(
            f"evaluator: scenario weights must be {len(infos)} finite numbers >= 0, not all 0; "
            f"got {weights!r}"
        )
    return w


def _effective_status(status, fail_step, steps: int):
    """A failure in the padded tail (at or after the scenario's own last step) does not count."""
    late = (status != 0) & (fail_step >= steps)
    return jnp.where(late, 0, status).astype(jnp.int32)


def _per_scenario(objective: Objective, infos, res: ro.Result, references, smooth: bool,
                  metrics: bool, batched: bool):
    """Objective (and report) of each scenario from a Result with axes ([C,] M, ...)."""
    lead = 1 if batched else 0
    losses, stats, reps = [], [], []
    for m, info in enumerate(infos):
        def pick(x, m=m, info=info):
            x = x[:, m] if batched else x[m]
            return x[:, : info.n_rec] if batched else x[: info.n_rec]

        out_m = jax.tree_util.tree_map(pick, res.out)
        st = res.status[:, m] if batched else res.status[m]
        fs = res.fail_step[:, m] if batched else res.fail_step[m]
        st = _effective_status(st, fs, info.steps)
        ref = references[m]

        def one(o, s, ref=ref, info=info):
            return objective(o, s, ref, t_offset=info.t0, smooth=smooth)

        def rep(o, s, ref=ref, info=info):
            return objective.report(o, s, ref, t_offset=info.t0)

        f = jax.vmap(one) if batched else one
        losses.append(f(out_m, st))
        stats.append(st)
        if metrics:
            reps.append(jax.vmap(rep)(out_m, st) if batched else rep(out_m, st))
    per = jnp.stack(losses, axis=lead)
    status = jnp.stack(stats, axis=lead)
    mets = {}
    if metrics:
        keys = list(dict.fromkeys(k for r in reps for k in r))
        for k in keys:
            cols = [r[k] if k in r else jnp.full_like(per[..., 0] if batched else per[0], jnp.nan)
                    for r in reps]
            mets[k] = jnp.stack(cols, axis=lead)
    return per, status, mets


def _mean_loss(per, w: np.ndarray):
    """Weighted mean over the last axis; scenarios of weight 0 are skipped (no 0 * inf)."""
    keep = np.flatnonzero(w > 0)
    ww = jnp.asarray(w[keep] / w[keep].sum(), per.dtype)
    return jnp.sum(per[..., keep] * ww, axis=-1)


@dataclass(frozen=True, eq=False)
class Evaluator:
    """``evaluator(params_batch) -> EvalResult``; built by :func:`make_evaluator`."""

    model: RiderModel
    scenarios: tuple[Scenario, ...]
    objective: Objective
    settings: ro.Settings
    chunk_size: int | None
    references: tuple
    weights: np.ndarray
    smooth: bool
    metrics: bool
    progress: bool | None
    infos: tuple = field(repr=False)
    mesh: Mesh = field(repr=False)
    _drives: sc.Drive = field(repr=False)
    _fn: object = field(repr=False)

    @property
    def n_devices(self) -> int:
        return self.mesh.devices.size

    @property
    def n_scenarios(self) -> int:
        return len(self.scenarios)

    @property
    def world_bytes(self) -> int:
        return estimate_world_bytes(self.model, self._drives.veh_pos.shape[1], self.settings)

    def resolve_chunk(self, n: int) -> int:
        """The chunk size used for a batch of ``n``: a multiple of the device count."""
        d = self.n_devices
        c = self.chunk_size
        if c is None:
            env = os.environ.get(CHUNK_ENV)
            if env:
                try:
                    c = int(env)
                except ValueError:
                    raise InputError(f"${CHUNK_ENV}={env!r}: expected an integer") from None
            if c is not None and c < 1:
                raise InputError(f"${CHUNK_ENV} must be >= 1, got {c}")
        if c is None:  # from the memory estimate, never more than the batch
            c = max(1, _memory_budget() // max(1, self.world_bytes * self.n_scenarios))
            c = min(c, n)
        # an explicit chunk size is kept as is (one compiled shape for every N)
        return max(d, (c // d) * d)

    def __call__(self, params_batch: RiderParams) -> EvalResult:
        n = batch_size(params_batch)
        c = self.resolve_chunk(n)
        n_chunks = -(-n // c)
        sharded = NamedSharding(self.mesh, PartitionSpec("n"))
        mx = ro.put_model(self.model)
        show = (n_chunks > 1) if self.progress is None else (self.progress and n_chunks > 1)
        bar = None
        if show:
            from tqdm import tqdm

            bar = tqdm(total=n, desc=f"evaluate {n}x{self.n_scenarios}", unit="param")
        pending, parts = [], []

        def collect(item):
            lo, hi, outs = item
            per, status, mets = jax.tree_util.tree_map(np.asarray, outs)
            parts.append((per[: hi - lo], status[: hi - lo],
                          {k: v[: hi - lo] for k, v in mets.items()}))
            if bar is not None:
                bar.update(hi - lo)

        try:
            for k in range(n_chunks):
                lo, hi = k * c, min((k + 1) * c, n)
                idx = np.minimum(np.arange(lo, lo + c), hi - 1)  # pad with the last set
                chunk = jax.device_put(_take(params_batch, idx), sharded)
                pending.append((lo, hi, self._fn(mx, chunk, self._drives, self.references)))
                if len(pending) > 1:  # keep one chunk in flight while fetching the previous
                    collect(pending.pop(0))
            while pending:
                collect(pending.pop(0))
        finally:
            if bar is not None:
                bar.close()
        per = np.concatenate([p[0] for p in parts])
        status = np.concatenate([p[1] for p in parts]).astype(np.int32)
        mets = {k: np.concatenate([p[2][k] for p in parts]) for k in parts[0][2]}
        loss = np.asarray(_mean_loss(jnp.asarray(per), self.weights))
        loss = np.where(np.isnan(loss), np.inf, loss)
        return EvalResult(loss, per, status, mets)

    def loss_fn_batch(self, spec):
        """``z_batch (N, dim) -> loss (N,)`` (a host function: chunked, not jit-able)."""
        return loss_fn_batch(spec, self)

    def loss_fn_single(self, spec, *, penalty: float = DEFAULT_PENALTY,
                       report_inf: bool = True, with_aux: bool = False):
        """:func:`loss_fn_single` on this evaluator's model, scenarios, objective, settings,
        references and weights."""
        return loss_fn_single(
            spec, self.model, self.scenarios, self.objective, self.settings,
            references=self.references, weights=self.weights, penalty=penalty,
            report_inf=report_inf, with_aux=with_aux,
        )


def make_evaluator(
    model: RiderModel,
    scenarios: Sequence[Scenario],
    objective: Objective,
    settings: ro.Settings = ro.Settings(),
    chunk_size: int | None = None,
    *,
    references: Sequence[Reference | None] | None = None,
    weights: Sequence[float] | None = None,
    smooth: bool = False,
    metrics: bool = True,
    progress: bool | None = None,
    devices: Sequence[jax.Device] | None = None,
    traces: bool = False,
) -> Evaluator:
    """Compile-once evaluator of N parameter sets x M scenarios.

    ``references``: one :class:`~tuning.objectives.Reference` (or None) per scenario for the
    tracking terms. ``weights``: per-scenario weights of the mean loss (default equal).
    ``smooth``: use the objective's differentiable surrogates (default: exact metrics, what a
    gradient-free method should rank by). ``metrics``: also return ``Objective.report`` of every
    world. ``devices``: default all local devices. ``traces``: also return the recorded time
    series in ``metrics`` (keys ``TRACE_KEYS``, each ``(N, M, T_padded, ...)``; scenario ``m``'s
    own samples are the first ``infos[m].n_rec``): for plots of a few sets, not for big batches.
    """
    scenarios = tuple(scenarios)
    infos = _scenario_infos(model, scenarios, settings)
    refs = tuple(_check_refs(references, infos))
    if objective.needs_reference and any(r is None for r in refs):
        missing = [i.name for i, r in zip(infos, refs, strict=True) if r is None]
        raise InputError(f"objective has tracking terms but no reference for: {missing}")
    w = _check_weights(weights, infos)
    if chunk_size is not None and int(chunk_size) < 1:
        raise InputError(f"chunk_size must be >= 1, got {chunk_size}")
    devices = list(jax.local_devices() if devices is None else devices)
    mesh = Mesh(np.array(devices), ("n",))
    rollout = ro.make_rollout(model, settings)
    drives = sc.stack(list(scenarios))

    def batched(mx, params, drives, references):
        per_world = jax.vmap(rollout, in_axes=(None, None, 0))  # scenarios
        res = jax.vmap(per_world, in_axes=(None, 0, None))(mx, params, drives)  # params
        per, status, mets = _per_scenario(objective, infos, res, references, smooth, metrics,
                                          batched=True)
        if traces:
            mets = {**mets, **{f"trace.{k}": getattr(res.out, k) for k in TRACE_KEYS}}
        return per, status, mets

    repl = NamedSharding(mesh, PartitionSpec())
    shard = NamedSharding(mesh, PartitionSpec("n"))
    fn = jax.jit(batched, in_shardings=(repl, shard, repl, repl), out_shardings=shard)
    return Evaluator(
        model=model, scenarios=scenarios, objective=objective, settings=settings,
        chunk_size=None if chunk_size is None else int(chunk_size), references=refs,
        weights=w, smooth=smooth, metrics=metrics, progress=progress, infos=infos, mesh=mesh,
        _drives=drives, _fn=fn,
    )


# ------------------------------------------------------------------------------------------------
# loss functions of z
# ------------------------------------------------------------------------------------------------
def loss_fn_batch(spec, evaluator: Evaluator):
    """``z_batch (N, dim) -> loss (N,)`` (jnp array) for population methods (CMA-ES, ...).

    A host function (it chunks); failed worlds give +inf, never NaN."""
    to_params = jax.jit(spec.to_params)

    def f(z_batch):
        z_batch = jnp.asarray(z_batch)
        if z_batch.ndim != 2 or z_batch.shape[1] != spec.dim:
            raise ValueError(f"expected z_batch of shape (N, {spec.dim}), got {z_batch.shape}")
        return jnp.asarray(evaluator(to_params(z_batch)).loss)

    return f


class SingleAux(NamedTuple):
    value: jax.Array  # () the reported loss: +inf if any (weighted) world failed
    per_scenario: jax.Array  # (M,) objective per scenario (+inf for a failed one)
    status: jax.Array  # (M,) int


def loss_fn_single(
    spec,
    model: RiderModel,
    scenarios: Sequence[Scenario],
    objective: Objective,
    settings: ro.Settings = ro.Settings(),
    *,
    references: Sequence[Reference | None] | None = None,
    weights: Sequence[float] | None = None,
    penalty: float = DEFAULT_PENALTY,
    report_inf: bool = True,
    with_aux: bool = False,
):
    """A jitted, differentiable ``z (dim,) -> scalar`` over all scenarios (for gradient fits).

    The objective runs with its smooth surrogates. A failed world's objective is replaced by
    the finite ``penalty`` on the gradient path (its gradient there is 0: the rollout is frozen
    at the failure, so no descent direction can be read from it; the ok scenarios still give
    theirs). With ``report_inf`` (default) the returned value is nevertheless the reported loss
    (+inf if a world failed): it is computed as ``finite + stop_gradient(reported - finite)``,
    so ``jax.grad`` is always finite while ``value_and_grad`` shows the failure. With
    ``report_inf=False`` the value is the finite, penalised loss. ``with_aux`` returns
    ``(value, SingleAux)`` (use ``jax.value_and_grad(f, has_aux=True)``). For long horizons pass
    ``settings=Settings(checkpoint=True)`` (reverse-mode memory, ``estimate_world_bytes``).
    """
    scenarios = tuple(scenarios)
    infos = _scenario_infos(model, scenarios, settings)
    refs = tuple(_check_refs(references, infos))
    if objective.needs_reference and any(r is None for r in refs):
        raise InputError("objective has tracking terms but a scenario has no reference")
    w = _check_weights(weights, infos)
    rollout = ro.make_rollout(model, settings)
    drives = sc.stack(list(scenarios))
    mx = ro.put_model(model)

    def core(z, mx, drives, references):
        p = spec.to_params(z)
        res = jax.vmap(rollout, in_axes=(None, None, 0))(mx, p, drives)
        per, status, _ = _per_scenario(objective, infos, res, references, True, False,
                                       batched=False)
        finite = jnp.where(jnp.isfinite(per), per, penalty)
        loss = _mean_loss(finite, w)
        reported = _mean_loss(per, w)
        value = loss + jax.lax.stop_gradient(reported - loss) if report_inf else loss
        return value, SingleAux(reported, per, status)

    jcore = jax.jit(core)

    def f(z):
        value, aux = jcore(z, mx, drives, refs)
        return (value, aux) if with_aux else value

    return f
