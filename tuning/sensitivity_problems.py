"""What a sensitivity study evaluates: a parameter :class:`Space` and a :class:`Problem` (named
outputs of a batch of parameter sets, and of one set for automatic differentiation).

Every study of :mod:`tuning.sensitivity` (local, Sobol', Morris) takes a ``Problem`` and nothing
model-specific, so the analytic test functions of the tests (:func:`ishigami_problem`) run
through the very code that studies the rider model (:func:`model_problem`):

* ``Problem.batch(values (n, D)) -> (y (n, K), status (n, K))``: host function, chunked; for the
  model one :meth:`mjx_rider.batch.Batch.run` whose per-world ``reduce`` computes the outputs
  inside the compiled call (CPU loop or sharded vmap chunks: the batch layer decides);
* ``Problem.point(values (D,)[, point_args]) -> (y (K,), status (K,))``: traceable, for
  ``jax.jacfwd``; for the model :meth:`~mjx_rider.batch.Batch.reduced` with the ``mjx.Model``
  closed over and the spec's base parameters as ``point_args``, a traced argument, so one
  compiled program serves every base (a helmet variant, another fit) of the same spec.

Outputs of the model (:data:`OUTPUTS`), each a column ``"<scenario>:<name>"`` per scenario:

* every key of :func:`mjx_rider.metrics.summary` (exact; the window starts at scenario time
  ``t_from``, default 0: after the lead-in), e.g. ``peak_pitch_deg``, ``rms_tilt_deg``,
  ``settling_time_s``, ``peak_activation.extensor``, ``steady_activation.flexor``;
* ``settling_time_smooth_s``: :func:`mjx_rider.metrics.settling_time` with the objective's
  sigmoid surrogate (``SETTLE_TEMPERATURE`` deg): the exact settling time counts whole recorded
  samples, so its derivative is 0 almost everywhere; this one has a usable slope;
* against a measured trial (``tuning.prepare``; only on scenarios with a reference):
  ``tracking_rms_deg`` (:func:`mjx_rider.metrics.tracking_rms`, the fit's loss),
  ``iso.pitch`` / ``iso.roll`` (ISO/TS 18571 ratings, :func:`mjx_rider.metrics.iso_per_channel`)
  and ``tracking_iso`` (``1 - R`` over the measured channels).

A column's status is the world's (``rollout.STATUS``: 1 diverged, 2 non-finite), or 2 where the
world ran but the value is not finite. Values of a failed column are left as computed (they are
the frozen world's): the studies never use them (see :mod:`tuning.sensitivity_global`).
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mjx_rider import metrics, rollout
from mjx_rider.batch import BatchOptions, make_batch, strong
from mjx_rider.csvio import InputError
from mjx_rider.model import GROUPS, RiderModel
from mjx_rider.scenarios import Scenario

SETTLE_TEMPERATURE = 0.25  # deg, as tuning.objectives.Objective.settle_temperature
SETTLE_BAND = 2.0  # deg, metrics.summary's default band
STEADY_S = 0.5  # s, metrics.summary's default steady window
TRACKING_OUTPUTS = ("tracking_rms_deg", "iso.pitch", "iso.roll", "tracking_iso")
SMOOTH_OUTPUTS = ("settling_time_smooth_s",)


def summary_outputs() -> tuple[str, ...]:
    """The keys of :func:`mjx_rider.metrics.summary` (read from the function, so a metric added
    there is an output here)."""
    n = 8
    out = rollout.Outputs(
        t=jnp.arange(n) * 0.01, head=jnp.zeros((n, 3)), t1=jnp.zeros((n, 2)),
        neck_angles=jnp.zeros((n, 6)), activation=jnp.zeros((n, len(GROUPS))),
        activation_side=jnp.zeros((n, 2)), forces=jnp.zeros((n, 0)), qpos=jnp.zeros((n, 0)),
        muscle_activation=jnp.zeros((n, 0)), vehicle_error=jnp.zeros(n))
    return tuple(jax.eval_shape(metrics.summary, out))


def output_names() -> tuple[str, ...]:
    """Every output name a model study accepts."""
    return (*summary_outputs(), *SMOOTH_OUTPUTS, *TRACKING_OUTPUTS)


OUTPUTS_HELP = ("metrics.summary keys (peak_pitch_deg, peak_roll_deg, rms_tilt_deg, "
                "settling_time_s, peak_activation.<group>, steady_activation.<group>, ...), "
                "settling_time_smooth_s, and with --trials tracking_rms_deg, iso.pitch, "
                "iso.roll, tracking_iso")


# ------------------------------------------------------------------------------------------------
# the parameter space
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Space:
    """Named parameters with bounds ``lo < hi``; ``log`` entries (``lo > 0``) are uniform in
    ``log p``. The unit coordinate ``u`` in [0, 1] is the position inside the bounds (of ``log p``
    for log entries): the space every global study samples in (the spec's own map,
    ``ParamSpec.to_params`` = ``from_unit(sigmoid(z))``)."""

    names: tuple[str, ...]
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    log: tuple[bool, ...]

    def __post_init__(self):
        d = len(self.names)
        if d == 0:
            raise InputError("sensitivity: the parameter space has no free parameters")
        if not (len(self.lo) == len(self.hi) == len(self.log) == d):
            raise InputError("sensitivity: names, lo, hi and log must have one entry each")
        for n, a, b, lg in zip(self.names, self.lo, self.hi, self.log, strict=True):
            if not (math.isfinite(a) and math.isfinite(b) and a < b) or (lg and a <= 0):
                raise InputError(f"sensitivity: parameter {n}: bounds [{a}, {b}]"
                                 f"{' (log: lo must be > 0)' if lg else ''} are not valid")

    @classmethod
    def from_spec(cls, spec) -> Space:
        """The free entries of a :class:`tuning.spec.ParamSpec` (names, bounds, log flags)."""
        return cls(tuple(spec.names), tuple(float(e.lo) for e in spec.free),
                   tuple(float(e.hi) for e in spec.free), tuple(bool(e.log) for e in spec.free))

    @property
    def dim(self) -> int:
        return len(self.names)

    def _ab(self):
        lo, hi, lg = np.asarray(self.lo), np.asarray(self.hi), np.asarray(self.log)
        a = np.where(lg, np.log(np.where(lg, lo, 1.0)), lo)
        b = np.where(lg, np.log(np.where(lg, hi, 1.0)), hi)
        return a, b, lg

    def from_unit(self, u) -> np.ndarray:
        """Unit coordinates (..., D) -> parameter values (..., D)."""
        a, b, lg = self._ab()
        v = a + (b - a) * np.asarray(u, float)
        return np.where(lg, np.exp(np.where(lg, v, 0.0)), v)

    def to_unit(self, v) -> np.ndarray:
        """Parameter values (..., D) -> unit coordinates (not clipped: outside [0, 1] = outside
        the bounds)."""
        a, b, lg = self._ab()
        v = np.asarray(v, float)
        w = np.where(lg, np.log(np.where(lg, np.maximum(v, 1e-300), 1.0)), v)
        return (w - a) / (b - a)

    def unit_scale(self, v) -> np.ndarray:
        """``dp/du`` at values ``v`` (D,): ``hi - lo``, or ``p (log hi - log lo)`` for log."""
        a, b, lg = self._ab()
        return np.where(lg, np.asarray(v, float) * (b - a), b - a)

    def to_dict(self) -> dict:
        return {n: {"lo": a, "hi": b, "log": lg}
                for n, a, b, lg in zip(self.names, self.lo, self.hi, self.log, strict=True)}


@dataclass(frozen=True, eq=False)
class Problem:
    """A parameter space, K named outputs and how to evaluate them (module docstring).
    ``config``: JSON description recorded in the manifest (a resume must match it);
    ``chunk``: parameter sets per checkpointed step of a global study (None: automatic)."""

    space: Space
    outputs: tuple[str, ...]
    batch: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
    point: Callable[..., tuple[jax.Array, jax.Array]] | None = None
    config: dict = field(default_factory=dict)
    chunk: int | None = None
    at: np.ndarray | None = None  # default point of a local study (values, (D,))
    # passed to ``point`` as a second, traced argument when not None (the model's base
    # parameters): values that would otherwise be constants folded into the compiled program,
    # so another base would compile it again
    point_args: Any = None


# ------------------------------------------------------------------------------------------------
# the rider model
# ------------------------------------------------------------------------------------------------
def check_outputs(names: Sequence[str], tracked: bool) -> tuple[str, ...]:
    """Validated output names (``InputError`` naming the bad one, with the closest match)."""
    known = output_names()
    names = tuple(n.strip() for n in names if n.strip())
    if not names:
        raise InputError(f"--outputs: give at least one of {', '.join(known)}")
    for n in names:
        if n not in known:
            close = difflib.get_close_matches(n, known, n=1, cutoff=0.6)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise InputError(f"--outputs: unknown output {n!r}{hint}; known: {', '.join(known)}")
        if n in TRACKING_OUTPUTS and not tracked:
            raise InputError(f"--outputs: {n!r} compares with a measured trial: give --trials")
    if len(set(names)) != len(names):
        raise InputError(f"--outputs: an output is listed twice: {','.join(names)}")
    return names


def _world_outputs(names: tuple[str, ...], t0s: Sequence[float], t_from: float | None):
    """The per-world ``reduce``: ``(m, out, status, ref) -> (len(names),)`` (NaN where a
    tracking output has no reference)."""

    def outputs_reduce(m, out, status, ref):
        del status
        w = metrics.window(out, t_from, t0s[m])
        s = metrics.summary(out, w, t_offset=t0s[m], band=SETTLE_BAND, steady=STEADY_S)
        s["settling_time_smooth_s"] = metrics.settling_time(out, w, SETTLE_BAND,
                                                            SETTLE_TEMPERATURE)
        nan = jnp.full((), jnp.nan, out.head.dtype)
        if ref is not None:
            s["tracking_rms_deg"] = metrics.tracking_rms(out, ref)
            iso = metrics.iso_per_channel(out, ref)
            ch = jnp.asarray(ref.channels) > 0
            s["iso.pitch"] = jnp.where(ch[0], iso[0], jnp.nan)
            s["iso.roll"] = jnp.where(ch[1], iso[1], jnp.nan)
            s["tracking_iso"] = metrics.tracking_iso(out, ref)
        return jnp.stack([jnp.asarray(s.get(n, nan), out.head.dtype) for n in names])

    return outputs_reduce


def _columns(scen_names, refs, names):
    """(column names, [(scenario index, output index)]): tracking outputs only where the
    scenario has a reference."""
    cols, where = [], []
    for m, sname in enumerate(scen_names):
        for j, n in enumerate(names):
            if n in TRACKING_OUTPUTS and refs[m] is None:
                continue
            cols.append(f"{sname}:{n}")
            where.append((m, j))
    return tuple(cols), where


def _column_status(y, world_status):
    """Per column: the world's status, or 2 (non-finite) for a non-finite value of an ok world."""
    st = np.asarray(world_status).astype(np.int32)
    return np.where((st == 0) & ~np.isfinite(np.asarray(y)), 2, st).astype(np.int32)


@dataclass(frozen=True)
class ModelInputs:
    """What a model study runs: ``scenarios`` (with ``references``: one measured
    :class:`~mjx_rider.metrics.Reference` or None per scenario), the ``outputs`` by name, the
    window start ``t_from`` (scenario time, s; None: every sample), rollout ``settings`` and
    how the batch layer runs (``options``)."""

    scenarios: tuple[Scenario, ...]
    outputs: tuple[str, ...]
    references: tuple[Any, ...] | None = None
    t_from: float | None = 0.0
    settings: rollout.Settings = rollout.Settings(record_every=10)
    options: BatchOptions = BatchOptions(progress=False)


def model_problem(model: RiderModel, spec, inputs: ModelInputs) -> Problem:
    """The rider model as a :class:`Problem` over the free parameters of ``spec``: the outputs
    of every scenario, batched through :mod:`mjx_rider.batch` and differentiable at a point.
    A helmet or any other ``RiderParams`` field is a spec name like the gains: nothing here
    names parameters."""
    scens = tuple(inputs.scenarios)
    refs = tuple(inputs.references) if inputs.references else (None,) * len(scens)
    if len(refs) != len(scens):
        raise InputError(f"sensitivity: {len(refs)} references for {len(scens)} scenarios")
    names = check_outputs(inputs.outputs, any(r is not None for r in refs))
    batch = make_batch(model, scens, inputs.settings, mode=inputs.options.mode)
    t0s = tuple(i.t0 for i in batch.infos)
    reduce = _world_outputs(names, t0s, inputs.t_from)
    cols, where = _columns([s.name for s in scens], refs, names)
    mi = np.array([m for m, _ in where])
    ji = np.array([j for _, j in where])
    aux = None if all(r is None for r in refs) else refs
    o = inputs.options

    def run_batch(values):
        v = jnp.asarray(np.asarray(values), jnp.zeros(()).dtype)
        res = batch.run(spec.from_values(v), reduce, aux, chunk_size=o.chunk_size,
                        progress=o.progress, devices=o.devices)
        y = np.asarray(res.values)[:, mi, ji]
        return y, _column_status(y, res.status[:, mi])

    mx = rollout.put_model(model)

    def point(v, base):
        p = type(spec)(spec.free, base).from_values(v)  # the spec on a traced base
        y, status, _ = batch.reduced(mx, p, batch.drives, aux, reduce)
        return y[mi, ji], status[mi]

    config = {"scenarios": [s.name for s in scens], "outputs": list(names),
              "columns": list(cols), "t_from": inputs.t_from, "model": str(model.path),
              "timestep_s": model.dt, "record_every": inputs.settings.record_every,
              "spec": spec.to_dict(), "dtype": str(jnp.zeros(()).dtype)}
    chunk = None if batch.loop else batch.chunk(4096, o.chunk_size, o.n_devices)
    return Problem(Space.from_spec(spec), cols, run_batch, point, config, chunk,
                   np.asarray(spec.init_values(), float), point_args=strong(spec.base))


# ------------------------------------------------------------------------------------------------
# an analytic test function: Ishigami & Homma (1990)
# ------------------------------------------------------------------------------------------------
def ishigami(x, a: float = 7.0, b: float = 0.1):
    """``sin x1 + a sin^2 x2 + b x3^4 sin x1`` (x in [-pi, pi]^3), on the last axis."""
    x = jnp.asarray(x)
    return (jnp.sin(x[..., 0]) + a * jnp.sin(x[..., 1]) ** 2
            + b * x[..., 2] ** 4 * jnp.sin(x[..., 0]))


def ishigami_indices(a: float = 7.0, b: float = 0.1) -> dict[str, np.ndarray]:
    """Analytic Sobol' indices of :func:`ishigami` (Ishigami & Homma 1990; Sobol' & Levitan
    1999): ``S1``, ``ST`` for x1, x2, x3 and the variance ``V``."""
    pi = np.pi
    v1 = 0.5 * (1 + b * pi**4 / 5) ** 2
    v2 = a**2 / 8
    v13 = b**2 * pi**8 * (1 / 18 - 1 / 50)
    v = v1 + v2 + v13
    return {"S1": np.array([v1, v2, 0.0]) / v, "ST": np.array([v1 + v13, v2, v13]) / v,
            "V": np.float64(v)}


def ishigami_problem(a: float = 7.0, b: float = 0.1, chunk: int = 512) -> Problem:
    """:func:`ishigami` as a :class:`Problem` (one output ``y``, never failing): the stand-in
    for the rider model in the tests of the studies."""
    space = Space(("x1", "x2", "x3"), (-np.pi,) * 3, (np.pi,) * 3, (False,) * 3)
    f = jax.jit(jax.vmap(lambda x: ishigami(x, a, b)[None]))

    def run_batch(values):
        y = np.asarray(f(jnp.asarray(values, float)))
        return y, np.zeros(y.shape, np.int32)

    def point(v):
        return ishigami(v, a, b)[None], jnp.zeros((1,), jnp.int32)

    return Problem(space, ("y",), run_batch, point, {"function": "ishigami", "a": a, "b": b},
                   chunk, np.array([1.0, 0.5, 2.0]))
