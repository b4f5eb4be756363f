"""Composable, weighted objectives on the recorded :class:`~mjx_rider.rollout.Outputs` of ONE
world (pure JAX; ``vmap`` for batches).

Terms (``TERMS``; angles in deg, times in s, activations dimensionless):

* ``upright_rms``: RMS over the evaluation window of the head's tilt from upright,
  ``d(t) = sqrt(pitch^2 + roll^2)`` (the paper's reference is the head upright; pitch and roll
  are absolute, so ``d`` is the small-angle tilt of the head's long axis from the vertical).
* ``upright_peak``: max of ``d`` over the window. Gradient path: the smooth max
  ``T log sum_t exp(d_t / T)`` (``peak_temperature`` T, deg), an upper bound that exceeds the
  max by at most ``T log n``; reports: the exact max.
* ``effort``: mean over the window of ``sum_groups a_g(t)^2`` (group mean activations, GROUPS).
* ``settling_time``: time from the start of the window to the first sample after the last
  excursion of ``d`` outside ``band`` (deg); 0 if never outside, the window length if outside at
  its end. Exact: ``dt_rec * #{valid t : some valid s >= t has d_s > band}``. Gradient path: the
  indicator ``d_s > band`` -> ``sigmoid((d_s - band) / T)`` (``settle_temperature`` T, deg), so
  ``settled_from(t) = prod_{s >= t} (1 - o_s)`` is a reverse cumulative sum of log-sigmoids; the
  exact value is its ``T -> 0`` limit.
* ``activation_rate``: RMS over the window of the rate of change of the group activations
  (1/s): ``sqrt(mean_t sum_g (da_g/dt)^2)`` with ``da/dt`` the backward difference of the
  recorded samples (a pair counts when both samples are in the window). It penalises chatter, a
  controller that holds the head by a fast limit cycle of its muscles (upright_rms and effort
  barely see it). Recorded every 10 ms, a 10 Hz swing of +-0.3 gives ~27 1/s; a smooth
  response, a few 1/s.
* ``activation_bound``: mean over the window of ``sum relu(a - cap)^2`` over the 5 group
  activations and the left/right roller activations (``cap`` default 0.8: sustained activation
  above ~80 % of maximum is not physiological for neck muscles); C1, so on the gradient path.
* ``tracking_rms``: RMS (deg) of computed minus measured pitch/roll over the reference window,
  missing channels masked out.
* ``tracking_iso``: ``1 - R`` with R the ISO/TS 18571 overall rating (tuning/iso18571.py), mean
  over the measured channels. Exact ``iso18571`` for reports and gradient-free methods,
  ``iso18571_surrogate`` on the gradient path.

The evaluation window: samples whose scenario time ``t_offset + Outputs.t`` (``Outputs.t`` starts
at 0; pass ``Scenario.t[0]`` as ``t_offset``) is ``>= t_from``, times an optional ``mask`` (n,).
``Objective(t_from=0.0)`` thus drops the settling lead-in (scenario times < 0). The tracking
terms ignore the window and use the reference's own samples (ISO needs a contiguous interval):
``Reference(head (L, 2), channels (2,), start)`` compares ``Outputs.head[start:start + L, :2]``
with ``head``; with ``start = 0`` and ``L = n`` it is the same time base as the outputs.

Failures: a world with ``status != 0``, a non-finite recorded output, or a non-finite loss gets
``+inf``. Its outputs are
replaced by zeros before any term is computed (``jnp.where`` safe branch), so the gradients of the
other worlds of a batch stay finite and a failed world's gradient is exactly 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_rider.csvio import InputError
from mjx_rider.model import GROUPS
from mjx_rider.rollout import Outputs
from tuning.iso18571 import iso18571_batched, iso18571_surrogate

__all__ = [
    "CHANNELS",
    "TERMS",
    "Objective",
    "Reference",
    "activation_bound",
    "activation_rate",
    "as_reference",
    "effort",
    "make_reference",
    "settling_time",
    "tilt",
    "time_weights",
    "tracking_iso",
    "tracking_rms",
    "upright_peak",
    "upright_rms",
]

TERMS = (
    "upright_rms",
    "upright_peak",
    "effort",
    "settling_time",
    "activation_bound",
    "activation_rate",
    "tracking_rms",
    "tracking_iso",
)
TRACKING = ("tracking_rms", "tracking_iso")
CHANNELS = ("pitch", "roll")
SIDES = ("roll_left", "roll_right")
_EPS_DEG = 1e-3  # smooth sqrt floor (deg): bias <= 1e-3 deg, finite gradient at 0
_T_TOL = 1e-9  # s, sample-time comparison tolerance


class Reference(NamedTuple):
    """Measured head pitch/roll (deg) to track, on the recorded time base of the outputs."""

    head: jax.Array  # (L, 2) pitch, roll (deg); a missing channel may hold anything (zeros)
    channels: jax.Array  # (2,) 1 = measured, 0 = missing
    start: jax.Array  # () int, index into Outputs of the reference's first sample


def make_reference(pitch=None, roll=None, start: int = 0) -> Reference:
    """A :class:`Reference` from one or two series (deg) of equal length; None = missing."""
    series = [pitch, roll]
    lengths = {len(np.asarray(s)) for s in series if s is not None}
    if not lengths:
        raise InputError("reference: give at least one of pitch, roll")
    if len(lengths) > 1:
        raise InputError(f"reference: pitch and roll lengths differ: {sorted(lengths)}")
    (n,) = lengths
    if n < 2:
        raise InputError("reference: need at least 2 samples")
    cols = [np.zeros(n) if s is None else np.asarray(s, float) for s in series]
    chans = np.array([s is not None for s in series], float)
    return Reference(jnp.asarray(np.stack(cols, 1)), jnp.asarray(chans), jnp.asarray(start))


# ------------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------------
def time_weights(out: Outputs, t_from: float | None = None, t_offset=0.0, mask=None) -> jax.Array:
    """(n,) 0/1 weights of the evaluation window: ``t_offset + out.t >= t_from`` and ``mask``."""
    w = jnp.ones(out.t.shape, out.head.dtype)
    if t_from is not None:
        w = jnp.where(out.t + t_offset >= t_from - _T_TOL, w, 0.0)
    if mask is not None:
        w = w * jnp.asarray(mask, w.dtype)
    return w


def _weights(out: Outputs, weights):
    return time_weights(out) if weights is None else jnp.asarray(weights, out.head.dtype)


def _wmean(x, w):
    return jnp.sum(w * x) / jnp.maximum(jnp.sum(w), 1.0)


def _rec_dt(out: Outputs):
    n = out.t.shape[0]
    return out.t[1] - out.t[0] if n > 1 else jnp.zeros((), out.t.dtype)


def tilt(out: Outputs, smooth: bool = False) -> jax.Array:
    """(n,) head tilt from upright ``sqrt(pitch^2 + roll^2)`` (deg). ``smooth`` adds a 1e-3 deg
    floor inside the root (finite gradient at 0)."""
    s = out.head[:, 0] ** 2 + out.head[:, 1] ** 2
    return jnp.sqrt(s + _EPS_DEG**2) if smooth else jnp.sqrt(s)


# ------------------------------------------------------------------------------------------------
# terms (one world)
# ------------------------------------------------------------------------------------------------
def upright_rms(out: Outputs, weights=None, smooth: bool = False) -> jax.Array:
    """RMS tilt (deg) over the window."""
    w = _weights(out, weights)
    ms = _wmean(out.head[:, 0] ** 2 + out.head[:, 1] ** 2, w)
    return jnp.sqrt(ms + _EPS_DEG**2) if smooth else jnp.sqrt(ms)


def upright_peak(out: Outputs, weights=None, temperature: float | None = None) -> jax.Array:
    """Peak tilt (deg): exact max (``temperature`` None) or ``T logsumexp(d / T)`` (smooth)."""
    w = _weights(out, weights)
    d = tilt(out, smooth=temperature is not None)
    if temperature is None:
        m = jnp.max(jnp.where(w > 0, d, -jnp.inf))
        return jnp.where(jnp.isfinite(m), m, 0.0)
    T = float(temperature)
    lse = T * jax.nn.logsumexp(d / T, b=w)
    return jnp.where(jnp.sum(w) > 0, lse, 0.0)


def effort(out: Outputs, weights=None) -> jax.Array:
    """Mean over the window of the sum over groups of the squared group activation."""
    w = _weights(out, weights)
    return _wmean(jnp.sum(out.activation**2, axis=-1), w)


def settling_time(
    out: Outputs, weights=None, band: float = 2.0, temperature: float | None = None
) -> jax.Array:
    """Time (s) from the window start to the first sample after the last excursion of the tilt
    outside ``band`` deg. Exact (``temperature`` None) or the smooth surrogate (module doc)."""
    w = _weights(out, weights)
    d = tilt(out, smooth=temperature is not None)
    if temperature is None:
        log_in = jnp.where(d > band, -jnp.inf, 0.0)
    else:
        log_in = jax.nn.log_sigmoid((band - d) / float(temperature))
    log_in = jnp.where(w > 0, log_in, 0.0)  # samples outside the window never count
    # settled_from[t] = prod_{s >= t} P(in band at s): reverse cumulative sum of logs
    settled_from = jnp.exp(jnp.cumsum(log_in[::-1])[::-1])
    return _rec_dt(out) * jnp.sum(w * (1.0 - settled_from))


def activation_bound(out: Outputs, weights=None, cap: float = 0.8) -> jax.Array:
    """Mean over the window of the summed squared excess of group and roller-side activation
    over ``cap``."""
    w = _weights(out, weights)
    a = jnp.concatenate([out.activation, out.activation_side], axis=-1)
    return _wmean(jnp.sum(jnp.maximum(a - cap, 0.0) ** 2, axis=-1), w)


def activation_rate(out: Outputs, weights=None) -> jax.Array:
    """RMS (1/s) over the window of the backward-difference rate of the group activations."""
    w = _weights(out, weights)
    rate = jnp.diff(out.activation, axis=0) / _rec_dt(out)
    pair = w[1:] * w[:-1]
    ms = _wmean(jnp.sum(rate**2, axis=-1), pair)
    return jnp.sqrt(ms + 1e-12)  # finite gradient at a constant activation


def as_reference(measured, mask=None, start: int = 0) -> Reference:
    """A :class:`Reference` as is, or one from a measured (L, 2) pitch/roll array (deg) with an
    optional channel mask (2,) (1 = measured)."""
    if isinstance(measured, Reference):
        if mask is None:
            return measured
        return measured._replace(channels=jnp.asarray(mask, measured.head.dtype))
    head = jnp.asarray(measured)
    if head.ndim != 2 or head.shape[1] != 2:
        raise ValueError(f"measured head angles must be (L, 2) pitch/roll, got {head.shape}")
    ch = jnp.ones(2, head.dtype) if mask is None else jnp.asarray(mask, head.dtype)
    return Reference(head, ch, jnp.asarray(start))


def _window(out: Outputs, ref: Reference):
    L = ref.head.shape[0]
    n = out.head.shape[0]
    if L > n:
        raise ValueError(f"reference has {L} samples, the outputs only {n}")
    start = ref.start
    try:
        s = int(start)
    except (jax.errors.ConcretizationTypeError, jax.errors.TracerIntegerConversionError,
            TypeError):
        s = None  # traced: checked by the caller
    if s is not None:
        if s < 0 or s + L > n:
            raise ValueError(f"reference window [{s}, {s + L}) outside the {n} recorded samples")
    comp = jax.lax.dynamic_slice_in_dim(out.head[:, :2], jnp.asarray(start, jnp.int32), L, 0)
    return comp, jnp.asarray(ref.head, comp.dtype), jnp.asarray(ref.channels, comp.dtype)


def tracking_rms(out: Outputs, measured, mask=None, smooth: bool = False) -> jax.Array:
    """RMS (deg) of computed - measured head pitch/roll over the measured channels.

    ``measured``: a :class:`Reference`, or an (L, 2) array on the outputs' time base from
    sample 0, with ``mask`` (2,) marking the measured channels."""
    comp, meas, ch = _window(out, as_reference(measured, mask))
    se = jnp.sum(ch * (comp - meas) ** 2, axis=-1)  # (L,)
    ms = jnp.sum(se) / (comp.shape[0] * jnp.maximum(jnp.sum(ch), 1.0))
    return jnp.sqrt(ms + _EPS_DEG**2) if smooth else jnp.sqrt(ms)


def iso_per_channel(out: Outputs, measured, smooth: bool = False) -> jax.Array:
    """(2,) ISO/TS 18571 overall rating of pitch and roll (exact, or the surrogate)."""
    comp, meas, _ = _window(out, as_reference(measured))
    if smooth:
        return iso18571_surrogate(comp.T, meas.T)
    return iso18571_batched(comp.T, meas.T).overall


def tracking_iso(out: Outputs, measured, mask=None, smooth: bool = False) -> jax.Array:
    """``1 - R`` averaged over the measured channels (R: ISO/TS 18571 overall rating;
    ``measured`` and ``mask`` as in :func:`tracking_rms`)."""
    measured = as_reference(measured, mask)
    r = iso_per_channel(out, measured, smooth)
    ch = jnp.asarray(measured.channels, r.dtype)
    return jnp.sum(ch * (1.0 - r)) / jnp.maximum(jnp.sum(ch), 1.0)


# ------------------------------------------------------------------------------------------------
# the weighted objective
# ------------------------------------------------------------------------------------------------
def _all_finite(out: Outputs):
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(v)) for v in out]))


def _safe(out: Outputs, ok) -> Outputs:
    """Zero the outputs of a failed world and any non-finite entry (safe jnp.where branch)."""
    def clean(x):
        return jnp.where(ok & jnp.isfinite(x), x, jnp.zeros_like(x))

    return out._replace(**{k: clean(v) for k, v in out._asdict().items() if k != "t"})


@dataclass(frozen=True, eq=False)
class Objective:
    """``sum_k terms[k] * term_k(outputs)`` of one world; +inf for a failed world.

    ``terms`` maps names of ``TERMS`` to weights (>= 0). ``t_from``: start of the evaluation
    window in scenario time (s; None = all samples). ``band`` (deg) of ``settling_time``, ``cap``
    of ``activation_bound``, ``peak_temperature`` / ``settle_temperature`` (deg) of the smooth
    surrogates, ``steady_window`` (s, the last part of the window) for the steady activation of
    ``report``.
    """

    terms: dict[str, float]
    t_from: float | None = 0.0
    band: float = 2.0
    cap: float = 0.8
    peak_temperature: float = 0.5
    settle_temperature: float = 0.25
    steady_window: float = 0.5
    _active: tuple = field(init=False, repr=False)

    def __post_init__(self):
        if not isinstance(self.terms, dict) or not self.terms:
            raise InputError(f"objective: terms must be a non-empty dict of {{term: weight}}, "
                             f"got {self.terms!r}")
        for k, v in self.terms.items():
            if k not in TERMS:
                raise InputError(f"objective: unknown term {k!r}; known: {', '.join(TERMS)}")
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise InputError(f"objective: weight of {k} must be a finite number >= 0, "
                                 f"got {v!r}")
        for k in ("peak_temperature", "settle_temperature", "band"):
            if not getattr(self, k) > 0:
                raise InputError(f"objective: {k} must be > 0, got {getattr(self, k)!r}")
        object.__setattr__(
            self, "_active", tuple((k, float(v)) for k, v in self.terms.items() if v > 0)
        )

    @property
    def needs_reference(self) -> bool:
        return any(k in TRACKING for k, _ in self._active)

    def weights(self, outputs: Outputs, t_offset=0.0, mask=None) -> jax.Array:
        return time_weights(outputs, self.t_from, t_offset, mask)

    def term_values(self, outputs: Outputs, reference: Reference | None = None, *,
                    t_offset=0.0, mask=None, smooth: bool = True) -> dict[str, jax.Array]:
        """Each weighted term's (unweighted) value, no failure handling."""
        w = self.weights(outputs, t_offset, mask)
        vals = {}
        for k, _ in self._active:
            if k in TRACKING and reference is None:
                raise ValueError(f"objective term {k} needs a reference")
            if k == "upright_rms":
                vals[k] = upright_rms(outputs, w, smooth)
            elif k == "upright_peak":
                vals[k] = upright_peak(outputs, w, self.peak_temperature if smooth else None)
            elif k == "effort":
                vals[k] = effort(outputs, w)
            elif k == "settling_time":
                vals[k] = settling_time(outputs, w, self.band,
                                        self.settle_temperature if smooth else None)
            elif k == "activation_bound":
                vals[k] = activation_bound(outputs, w, self.cap)
            elif k == "activation_rate":
                vals[k] = activation_rate(outputs, w)
            elif k == "tracking_rms":
                vals[k] = tracking_rms(outputs, reference, smooth=smooth)
            elif k == "tracking_iso":
                vals[k] = tracking_iso(outputs, reference, smooth=smooth)
        return vals

    def __call__(self, outputs: Outputs, status, reference: Reference | None = None, *,
                 t_offset=0.0, mask=None, smooth: bool = True) -> jax.Array:
        """Scalar loss of one world. ``smooth`` selects the differentiable surrogates (default;
        for gradients) or the exact metrics (gradient-free methods). Failed or non-finite: +inf.
        """
        ok = (jnp.asarray(status) == 0) & _all_finite(outputs)
        safe = _safe(outputs, ok)
        vals = self.term_values(safe, reference, t_offset=t_offset, mask=mask, smooth=smooth)
        total = sum(wk * vals[k] for k, wk in self._active)
        total = jnp.asarray(total, outputs.head.dtype)
        good = ok & jnp.isfinite(total)
        return jnp.where(good, total, jnp.inf)

    def report(self, outputs: Outputs, status, reference: Reference | None = None, *,
               t_offset=0.0, mask=None) -> dict[str, jax.Array]:
        """Exact metrics of one world (the window as in ``__call__``). Keys: ``peak_deg``,
        ``peak_pitch_deg``, ``peak_roll_deg`` (max |.|), ``rms_deg``, ``rms_pitch_deg``,
        ``rms_roll_deg``, ``settling_time_s``, ``settled`` (1 if back in the band before the
        window ends), ``effort``, ``peak_activation.<g>`` and ``steady_activation.<g>`` (mean
        over the last ``steady_window`` s) for the 5 groups and the roller sides ``roll_left`` /
        ``roll_right``, ``status``; with a reference also ``tracking_rms_deg`` and
        ``iso.pitch`` / ``iso.roll`` (NaN for a missing channel). Not masked for failures: read
        them together with ``status``."""
        w = self.weights(outputs, t_offset, mask)
        valid = w > 0
        head = outputs.head

        def wmax(x):
            m = jnp.max(jnp.where(valid, x, -jnp.inf))
            return jnp.where(jnp.isfinite(m), m, jnp.nan)

        d = tilt(outputs)
        r = {
            "peak_deg": wmax(d),
            "peak_pitch_deg": wmax(jnp.abs(head[:, 0])),
            "peak_roll_deg": wmax(jnp.abs(head[:, 1])),
            "rms_deg": upright_rms(outputs, w),
            "rms_pitch_deg": jnp.sqrt(_wmean(head[:, 0] ** 2, w)),
            "rms_roll_deg": jnp.sqrt(_wmean(head[:, 1] ** 2, w)),
            "settling_time_s": settling_time(outputs, w, self.band),
            "effort": effort(outputs, w),
            "activation_rate": activation_rate(outputs, w),
        }
        # settled: the last valid sample is inside the band
        last_in = jnp.where(valid, d <= self.band, True)
        last_valid = jnp.max(jnp.where(valid, jnp.arange(d.shape[0]), -1))
        r["settled"] = jnp.where(last_valid >= 0, last_in[jnp.maximum(last_valid, 0)], True
                                 ).astype(head.dtype)
        t_end = jnp.max(jnp.where(valid, outputs.t, -jnp.inf))
        steady = valid & (outputs.t >= t_end - self.steady_window + _T_TOL)
        ws = steady.astype(head.dtype)
        acts = jnp.concatenate([outputs.activation, outputs.activation_side], axis=-1)
        for i, g in enumerate((*GROUPS, *SIDES)):
            r[f"peak_activation.{g}"] = wmax(acts[:, i])
            r[f"steady_activation.{g}"] = _wmean(acts[:, i], ws)
        r["status"] = jnp.asarray(status).astype(head.dtype)
        if reference is not None:
            r["tracking_rms_deg"] = tracking_rms(outputs, reference)
            iso = iso_per_channel(outputs, reference)
            ch = jnp.asarray(reference.channels) > 0
            for i, c in enumerate(CHANNELS):
                r[f"iso.{c}"] = jnp.where(ch[i], iso[i], jnp.nan)
        return r
