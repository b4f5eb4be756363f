"""The objective over batches: N parameter sets x M scenarios -> losses, statuses, metrics.

The rollouts, padding, padded-tail rule, chunking, sharding and the CPU-vs-accelerator choice
are :mod:`mjx_rider.batch`'s; this module adds only the objective: ``make_evaluator`` gives a
:class:`~mjx_rider.batch.Batch` a ``reduce`` that computes, per world and inside the compiled
call, the objective of that world (with its scenario's time offset, so the window ``t_from``
is in scenario time) and optionally its exact metrics (``Objective.report``) and traces.

Losses: ``per_scenario[i, m]`` is the objective of world (i, m), +inf if it failed or is not
finite; ``loss[i]`` the (weighted) mean over scenarios, +inf if any scenario with a weight > 0
failed, never NaN. ``loss_fn_batch`` maps a z batch through a spec for population methods;
``loss_fn_single`` is the differentiable ``z -> loss`` of one parameter set for gradient fits.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_rider import aot, rollout
from mjx_rider.batch import (
    Batch,
    BatchOptions,
    batch_size,
    broadcast_params,
    estimate_world_bytes,
    local_split_devices,
    make_batch,
    split_shardings,
    stack_params,
)
from mjx_rider.csvio import InputError
from mjx_rider.model import RiderModel
from mjx_rider.params import RiderParams
from mjx_rider.scenarios import Scenario, steady_windows
from tuning.gradient import value_and_grad
from tuning.objectives import Objective, Reference

__all__ = [
    "BatchOptions",
    "EvalResult",
    "Evaluator",
    "batch_size",
    "broadcast_params",
    "estimate_world_bytes",
    "loss_fn_batch",
    "loss_fn_single",
    "make_evaluator",
    "stack_params",
]

DEFAULT_PENALTY = 1e6  # finite stand-in for a failed world on the gradient path
TRACE_KEYS = ("t", "head", "activation", "activation_side")  # rollout.Outputs fields (traces=)
_TRACKING_KEYS = ("tracking_rms_deg", "iso.pitch", "iso.roll")


class EvalResult(NamedTuple):
    loss: np.ndarray  # (N,) weighted mean over scenarios; inf if any (weighted) world failed
    per_scenario: np.ndarray  # (N, M) objective per world; inf for a failed world
    status: np.ndarray  # (N, M) int, rollout.STATUS index (0 ok)
    metrics: dict  # name -> (N, M) exact metrics of Objective.report (empty if metrics=False)


def _check_refs(references, infos):
    if references is None:
        return (None,) * len(infos)
    references = list(references)
    if len(references) != len(infos):
        raise InputError(f"evaluator: {len(references)} references for {len(infos)} scenarios "
                         "(use None for a scenario without one)")
    for r, info in zip(references, infos, strict=True):
        if r is None:
            continue
        if not isinstance(r, Reference):
            raise InputError(f"scenario {info.name}: reference must be a Reference, got {r!r}")
        L, s = r.head.shape[0], int(r.start)
        if s < 0 or s + L > info.n_rec:
            raise InputError(f"scenario {info.name}: reference window [{s}, {s + L}) outside "
                             f"its {info.n_rec} recorded samples")
    return tuple(references)


def _check_weights(weights, infos):
    if weights is None:
        return np.ones(len(infos))
    w = np.asarray(weights, float)
    if w.shape != (len(infos),) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
        raise InputError(f"evaluator: scenario weights must be {len(infos)} finite numbers >= 0, "
                         f"not all 0; got {weights!r}")
    return w


# how the scenarios' losses combine (``scenario_loss``); ``beat``'s penalty per unit of ratio
COMBINE = ("mean", "worst", "beat")
BEAT_PENALTY = 10.0


def check_combine(combine: str, what: str) -> None:
    """An ``InputError`` naming ``what`` unless ``combine`` is one of :data:`COMBINE`."""
    if combine not in COMBINE:
        raise InputError(f"{what}: combine must be one of {', '.join(COMBINE)}, "
                         f"got {combine!r}")


def scenario_loss(per, w: np.ndarray, combine: str = "mean"):
    """The loss over the scenarios (last axis), scenarios of weight 0 skipped (no 0 * inf):

    * ``mean``: the weighted mean;
    * ``worst``: the largest weighted term ``max_m w_m per_m``: with ``w_m`` = 1 / a baseline's
      objective, the worst ratio to the baseline (< 1 when every scenario beats it);
    * ``beat``: the mean of the weighted terms plus ``BEAT_PENALTY`` x each term's excess over
      1: with those weights, the mean ratio to the baseline, penalised wherever a scenario is
      worse than the baseline (every scenario keeps its pull, unlike ``worst``).
    """
    check_combine(combine, "scenario loss")
    keep = np.flatnonzero(w > 0)
    if combine == "mean":
        ww = jnp.asarray(w[keep] / w[keep].sum(), per.dtype)
        return jnp.sum(per[..., keep] * ww, axis=-1)
    r = per[..., keep] * jnp.asarray(w[keep], per.dtype)
    if combine == "worst":
        return jnp.max(r, axis=-1)
    return jnp.mean(r, axis=-1) + BEAT_PENALTY * jnp.sum(jnp.maximum(r - 1.0, 0.0), axis=-1)


def windows(batch: Batch, m: int, objective: Objective) -> tuple:
    """Scenario ``m``'s steady windows (``scenarios.steady_windows``) as ``(start, end)``
    pairs: what the objective's ``activation_swing`` rates."""
    return tuple((a, b) for a, b, _ in steady_windows(batch.scenarios[m],
                                                        objective.steady_window))


def _objective_reduce(batch: Batch, objective: Objective, smooth: bool, metrics: bool,
                      traces: bool, tracked: bool):
    """The per-world ``reduce`` of an evaluator (one function object: one compile)."""
    n_max = max(i.n_rec for i in batch.infos)

    def objective_and_metrics(m, out, status, ref):
        t0, win = batch.infos[m].t0, windows(batch, m, objective)
        val = {"loss": objective(out, status, ref, t_offset=t0, smooth=smooth, windows=win)}
        if metrics:
            rep = objective.report(out, status, ref, t_offset=t0, windows=win)
            if tracked and ref is None:  # same keys for every scenario
                rep.update({k: jnp.full((), jnp.nan, out.head.dtype) for k in _TRACKING_KEYS})
            val["metrics"] = rep
        if traces:
            pad = n_max - out.t.shape[0]
            val["traces"] = {k: jnp.pad(getattr(out, k), [(0, pad)] + [(0, 0)] *
                                        (getattr(out, k).ndim - 1)) for k in TRACE_KEYS}
        return val

    return objective_and_metrics


@dataclass(frozen=True, eq=False)
class Evaluator:
    """``evaluator(params_batch) -> EvalResult``; built by :func:`make_evaluator`."""

    batch: Batch
    objective: Objective
    references: tuple
    weights: np.ndarray
    smooth: bool
    options: BatchOptions
    _reduce: object = field(repr=False)
    combine: str = "mean"  # how the scenarios' losses combine (scenario_loss)

    @property
    def model(self) -> RiderModel:
        return self.batch.model

    @property
    def scenarios(self) -> tuple[Scenario, ...]:
        return self.batch.scenarios

    @property
    def settings(self) -> rollout.Settings:
        return self.batch.settings

    @property
    def infos(self):
        return self.batch.infos

    @property
    def n_scenarios(self) -> int:
        return self.batch.n_scenarios

    def resolve_chunk(self, n: int) -> int:
        """Parameter sets per compiled call for a batch of ``n`` (``Batch.chunk``)."""
        o = self.options
        return self.batch.chunk(n, o.chunk_size, o.n_devices)

    def __call__(self, params_batch: RiderParams) -> EvalResult:
        refs = None if all(r is None for r in self.references) else self.references
        o = self.options
        res = self.batch.run(params_batch, self._reduce, refs, chunk_size=o.chunk_size,
                             progress=o.progress, devices=o.devices)
        per = np.asarray(res.values["loss"])
        mets = {k: np.asarray(v) for k, v in res.values.get("metrics", {}).items()}
        for k, v in res.values.get("traces", {}).items():
            mets[f"trace.{k}"] = np.asarray(v)
        loss = np.asarray(scenario_loss(jnp.asarray(per), self.weights, self.combine))
        return EvalResult(np.where(np.isnan(loss), np.inf, loss), per, res.status, mets)

    def loss_fn_batch(self, spec):
        """``z_batch (N, dim) -> loss (N,)`` (a host function: chunked, not jit-able)."""
        return loss_fn_batch(spec, self)

    def loss_fn_single(self, spec, *, penalty: float = DEFAULT_PENALTY,
                       report_inf: bool = True, with_aux: bool = False):
        """:func:`loss_fn_single` on this evaluator's batch, objective, references, weights."""
        return _loss_fn_single(spec, self.batch, self.objective, self.references, self.weights,
                               penalty, report_inf, with_aux, self.combine)

    def value_and_grad_batch(self, spec, *, penalty: float = DEFAULT_PENALTY,
                             autodiff: str = "reverse"):
        """``z_batch -> (values, grads, aux)`` over N parameter sets in one call (the smooth
        objective). ``autodiff``: ``reverse`` (``jax.value_and_grad``; for long horizons build the
        evaluator with ``Settings(checkpoint=True)``) or ``forward`` (``jax.jacfwd``: ``dim``
        tangents carried along each world's scan, no reverse pass to store, recompute or
        compile; the same gradient, cheaper for a few parameters over long horizons).
        In one process with several devices (``options.devices``, default all local ones) the
        sets are spread over them (``jax.sharding``; N padded to a multiple of their count)."""
        return _value_and_grad_batch(spec, self.batch, self.objective, self.references,
                                     self.weights, penalty, self.options.devices, autodiff,
                                     self.combine)


def make_evaluator(
    model: RiderModel,
    scenarios: Sequence[Scenario],
    objective: Objective,
    settings: rollout.Settings = rollout.Settings(),
    *,
    references: Sequence[Reference | None] | None = None,
    weights: Sequence[float] | None = None,
    combine: str = "mean",
    smooth: bool = False,
    metrics: bool = True,
    traces: bool = False,
    options: BatchOptions = BatchOptions(),
) -> Evaluator:
    """Compile-once evaluator of N parameter sets x M scenarios.

    ``references``: one :class:`~tuning.objectives.Reference` (or None) per scenario for the
    tracking terms. ``weights``: per-scenario weights of the mean loss (default equal);
    ``combine``: how the weighted scenario losses combine (``mean``, ``worst``, ``beat``:
    :func:`scenario_loss`).
    ``smooth``: the objective's differentiable surrogates (default: the exact metrics, what a
    gradient-free method should rank by). ``metrics``: also return ``Objective.report`` of every
    world. ``traces``: also return the recorded series in ``metrics`` (keys
    ``trace.<TRACE_KEYS>``, each ``(N, M, T_max, ...)``; scenario ``m``'s own samples are the
    first ``infos[m].n_rec``): for plots of a few sets. ``options``: how the batch layer runs
    (mode, chunk size, progress bar, devices).
    """
    if options.chunk_size is not None and int(options.chunk_size) < 1:
        raise InputError(f"chunk_size must be >= 1, got {options.chunk_size}")
    batch = make_batch(model, scenarios, settings, mode=options.mode)
    refs = _check_refs(references, batch.infos)
    if objective.needs_reference and any(r is None for r in refs):
        missing = [i.name for i, r in zip(batch.infos, refs, strict=True) if r is None]
        raise InputError(f"objective has tracking terms but no reference for: {missing}")
    w = _check_weights(weights, batch.infos)
    check_combine(combine, "evaluator")
    tracked = any(r is not None for r in refs)
    reduce = _objective_reduce(batch, objective, smooth, metrics, traces, tracked)
    return Evaluator(batch, objective, refs, w, smooth, options, reduce, combine)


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


def _core(spec, batch: Batch, objective, w, penalty, report_inf, combine="mean"):
    """``core(z, drives, references) -> (value, SingleAux)``: the differentiable loss of one
    parameter set (smooth objective; a failed world's term replaced by ``penalty``)."""
    mx = rollout.put_model(batch.model)

    def per_world(m, out, status, ref):
        return objective(out, status, ref, t_offset=batch.infos[m].t0, smooth=True,
                         windows=windows(batch, m, objective))

    def core(z, drives, references):  # the model closed over (mjx_rider.batch)
        per, status, _ = batch.reduced(mx, spec.to_params(z), drives, references, per_world)
        loss = scenario_loss(jnp.where(jnp.isfinite(per), per, penalty), w, combine)
        reported = scenario_loss(per, w, combine)
        value = loss + jax.lax.stop_gradient(reported - loss) if report_inf else loss
        return value, SingleAux(reported, per, status)

    return core


def _loss_fn_single(spec, batch: Batch, objective, refs, w, penalty, report_inf, with_aux,
                    combine="mean"):
    jcore = jax.jit(_core(spec, batch, objective, w, penalty, report_inf, combine))

    def f(z):
        value, aux = jcore(z, batch.drives, refs)
        return (value, aux) if with_aux else value

    return f


def _grad_shardings(devices, n_leaves: int):
    """``(n_devices, (in, out) shardings)`` that spread the sets' axis over ``devices`` (default
    the local ones), or ``(1, None)``: one device, or a multi-process program (whose arrays would
    have to be assembled from every process's part: not done here)."""
    devs = local_split_devices(devices)
    if not devs:
        return 1, None
    sets, rep = split_shardings(devs)
    return len(devs), ((sets,) + (rep,) * n_leaves, (sets,) * 5)


def batched_grad(core, tree, autodiff: str = "reverse"):
    """``flat(z_batch, *leaves) -> (values, grads, aux.value, aux.per_scenario, aux.status)``:
    ``value_and_grad`` of one set's ``core(z, drives, references) -> (value, SingleAux)``
    (:func:`_core`) vmapped over the sets, the drives and references passed as the flat leaves
    of ``tree``."""
    vg = jax.vmap(value_and_grad(core, autodiff, has_aux=True), in_axes=(0, None, None))

    def flat(z, *leaves):
        (value, aux), grad = vg(z, *jax.tree.unflatten(tree, leaves))
        return value, grad, aux.value, aux.per_scenario, aux.status

    return flat


def grad_program(spec, batch: Batch, objective, refs, w, penalty, autodiff: str = "reverse",
                 combine: str = "mean"):
    """``(flat, forward, leaves)``: the batched gradient program of
    :func:`_value_and_grad_batch`, before any caching or sharding. ``flat(z_batch, *leaves) ->
    (values, grads, aux.value, aux.per_scenario, aux.status)`` takes flat arrays (what
    ``jax.export`` saves); ``forward`` is the cheap forward trace that keys its saved export
    (:mod:`mjx_rider.aot`); ``leaves`` are the drives' and references' arrays
    (``benchmarks/grad_trace_split.py`` times this program's stages apart)."""
    core = _core(spec, batch, objective, w, penalty, True, combine)
    leaves, tree = jax.tree.flatten((batch.drives, refs))
    flat = batched_grad(core, tree, autodiff)

    def forward(z, *leaves):
        return jax.vmap(core, in_axes=(0, None, None))(z, *jax.tree.unflatten(tree, leaves))

    return flat, forward, leaves


def _value_and_grad_batch(spec, batch: Batch, objective, refs, w, penalty, devices=None,
                          autodiff: str = "reverse", combine: str = "mean"):
    """``z_batch (N, dim) -> (values (N,), grads (N, dim), SingleAux batch)``: ``vmap`` of
    ``value_and_grad`` (``autodiff`` reverse) or of ``jax.jacfwd`` (forward) over parameter sets in
    one compiled call (many starts / candidates of a gradient fit at once; the reported value is
    +inf for a failed world, its gradient finite), the sets spread over several local devices
    where there are (:func:`_grad_shardings`)."""
    flat, forward, leaves = grad_program(spec, batch, objective, refs, w, penalty, autodiff,
                                         combine)
    programs = {}
    n_dev, shardings = _grad_shardings(devices, len(leaves))

    def f(z_batch):
        z = jnp.asarray(z_batch)
        n = z.shape[0]
        if n % n_dev:  # pad to a multiple of the devices with copies of the last set
            z = jnp.concatenate([z, jnp.repeat(z[-1:], n_dev - n % n_dev, axis=0)])
        args = (z, *leaves)
        if shardings is not None:
            args = tuple(jax.device_put(a, s) for a, s in zip(args, shardings[0], strict=True))
        if (z.shape, z.dtype) not in programs:
            programs[z.shape, z.dtype] = aot.cached(flat, args, key_fn=forward,
                                                    tag=("value_and_grad_batch" if autodiff ==
                                                         "reverse" else f"grad_{autodiff}_batch"),
                                                    shardings=shardings)
        value, grad, *aux = (x[:n] for x in programs[z.shape, z.dtype][0](*args))
        return value, grad, SingleAux(*aux)

    f.programs = programs  # (shape, dtype) -> (program, how it came: loaded / exported / jit)
    f.n_devices = n_dev
    return f


def loss_fn_single(
    spec,
    model: RiderModel,
    scenarios: Sequence[Scenario],
    objective: Objective,
    settings: rollout.Settings = rollout.Settings(),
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
    batch = make_batch(model, scenarios, settings)
    refs = _check_refs(references, batch.infos)
    if objective.needs_reference and any(r is None for r in refs):
        raise InputError("objective has tracking terms but a scenario has no reference")
    w = _check_weights(weights, batch.infos)
    return _loss_fn_single(spec, batch, objective, refs, w, penalty, report_inf, with_aux)
