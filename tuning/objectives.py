"""Composable, weighted objectives on the recorded :class:`~mjx_rider.rollout.Outputs` of ONE
world (pure JAX; ``vmap`` for batches).

Terms (``TERMS``) and the metric of :mod:`mjx_rider.metrics` that defines each (one definition:
the reports use the same functions), with the smooth surrogate used on the gradient path:

* ``upright_rms``: ``metrics.rms_tilt``, RMS tilt from upright (deg); surrogate: a 1e-3 deg floor
  inside the root.
* ``upright_peak``: ``metrics.peak_tilt`` (deg); surrogate: ``T logsumexp(tilt / T)``
  (``peak_temperature`` T).
* ``effort``: ``metrics.effort``, mean of the summed squared group activations.
* ``settling_time``: ``metrics.settling_time`` (s, ``band`` deg); surrogate: the indicator
  ``tilt > band`` as ``sigmoid((tilt - band) / T)`` (``settle_temperature`` T).
* ``activation_rate``: ``metrics.activation_rate`` (1/s): penalises a controller that holds the
  head by a fast limit cycle of its muscles (upright_rms and effort barely see it).
* ``activation_ripple``: ``metrics.activation_ripple``: RMS of the activations' fast part (each
  minus its 50 ms low-pass): the limit cycle without the cost of a quick, smooth response.
* ``activation_swing``: ``metrics.swing_excess``: how far the largest swing of any group or
  roller side about its straight line, over the last ``steady_window`` s at rest before the
  event and of each of the scenario's phases (``metrics.steady_swings``, the measure of
  ``mjx-rider validate``'s oscillation rows), exceeds ``swing_cap`` (p-p, default 0.04, under
  the rows' 0.05). It sees a limit cycle of any period up to the window's length, which the
  50 ms ripple term misses when it is slow or small; 0 for a smooth set. The windows are the
  scenario's (``scenarios.steady_windows``; the evaluator passes them), whatever ``t_from``.
  A scenario cut short (``Scenario.truncated``, ``tune --duration``) keeps its phases cut at
  the new end: such a phase is read over its last ``steady_window`` s before the cut, which
  may still be settling.
* ``activation_bound``: ``metrics.activation_excess`` over ``cap`` (default 0.8: sustained
  activation above ~80 % of maximum is not physiological for neck muscles); C1.
* ``tracking_rms``: RMS (deg) of computed minus measured pitch/roll over the reference window,
  missing channels masked out.
* ``tracking_peak``: ``metrics.tracking_peak``: error (deg) of the computed peak against the
  measured one, per measured channel (RMS over channels); surrogate: the computed peak as
  ``T logsumexp(|x| / T)`` (``peak_temperature`` T).
* ``tracking_peak_time``: ``metrics.tracking_peak_time``: error (ms) of the computed peak's time
  against the measured one's, per measured channel (RMS over channels); surrogate: the soft
  argmax of ``|x| / T`` (``peak_temperature`` T). The exact form is a step function of the
  parameters (the recorded sample of the maximum): for gradient-free search.
* ``onset_tilt``: ``metrics.onset_tilt``: the head's tilt from upright (deg) at the reference's
  first sample: a relative reference does not see a head that starts bent.
* ``onset_activation``: ``metrics.onset_activation``: the group activations held at the
  reference's first sample above ``rest_cap`` (default ``metrics.REST_CAP``, 5 %): a fit must not
  meet its trials braced; seated volunteers rest at a few % of their maximum.
* ``tracking_iso``: ``1 - R`` with R the ISO/TS 18571 overall rating (mjx_rider/iso18571.py),
  mean over the measured channels; surrogate: ``iso18571_surrogate``.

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

import jax
import jax.numpy as jnp
import numpy as np

from mjx_rider import metrics
from mjx_rider.csvio import InputError
from mjx_rider.rollout import Outputs

__all__ = [
    "CHANNELS",
    "TERMS",
    "Objective",
    "Reference",
    "activation_bound",
    "activation_rate",
    "activation_ripple",
    "activation_swing",
    "as_reference",
    "effort",
    "make_reference",
    "onset_activation",
    "onset_tilt",
    "settling_time",
    "tilt",
    "time_weights",
    "tracking_iso",
    "tracking_peak",
    "tracking_peak_time",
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
    "activation_ripple",
    "activation_swing",
    "tracking_rms",
    "tracking_peak",
    "tracking_peak_time",
    "tracking_iso",
    "onset_tilt",
    "onset_activation",
)
TRACKING = ("tracking_rms", "tracking_peak", "tracking_peak_time", "tracking_iso")
# the terms that read a Reference: the tracking ones, and the onset terms (its first sample)
READS_REFERENCE = (*TRACKING, "onset_tilt", "onset_activation")
CHANNELS = ("pitch", "roll")
_EPS_DEG = metrics.EPS_DEG


# ------------------------------------------------------------------------------------------------
# terms (one world): the definitions live in mjx_rider.metrics; the objective names them
# ------------------------------------------------------------------------------------------------
time_weights = metrics.window
tilt = metrics.tilt
upright_rms = metrics.rms_tilt
upright_peak = metrics.peak_tilt
effort = metrics.effort
settling_time = metrics.settling_time
activation_bound = metrics.activation_excess
activation_rate = metrics.activation_rate
activation_ripple = metrics.activation_ripple
activation_swing = metrics.swing_excess
Reference = metrics.Reference
make_reference = metrics.make_reference
as_reference = metrics.as_reference
tracking_rms = metrics.tracking_rms
tracking_peak = metrics.tracking_peak
tracking_peak_time = metrics.tracking_peak_time
onset_tilt = metrics.onset_tilt
onset_activation = metrics.onset_activation
iso_per_channel = metrics.iso_per_channel
tracking_iso = metrics.tracking_iso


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
    ``report`` and of ``activation_swing``, ``rest_cap`` of ``onset_activation``,
    ``swing_cap`` of ``activation_swing``.
    """

    terms: dict[str, float]
    t_from: float | None = 0.0
    band: float = 2.0
    cap: float = 0.8
    peak_temperature: float = 0.5
    settle_temperature: float = 0.25
    steady_window: float = 0.5
    rest_cap: float = metrics.REST_CAP
    swing_cap: float = 0.04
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
        for k in ("peak_temperature", "settle_temperature", "band", "swing_cap"):
            if not getattr(self, k) > 0:
                raise InputError(f"objective: {k} must be > 0, got {getattr(self, k)!r}")
        object.__setattr__(
            self, "_active", tuple((k, float(v)) for k, v in self.terms.items() if v > 0)
        )

    @property
    def needs_reference(self) -> bool:
        return any(k in READS_REFERENCE for k, _ in self._active)

    @property
    def tracks(self) -> bool:
        """Whether a term compares the outputs with the reference's samples (a fit needs one)."""
        return any(k in TRACKING for k, _ in self._active)

    def weights(self, outputs: Outputs, t_offset=0.0, mask=None) -> jax.Array:
        return time_weights(outputs, self.t_from, t_offset, mask)

    def term_values(self, outputs: Outputs, reference: Reference | None = None, *,
                    t_offset=0.0, mask=None, smooth: bool = True,
                    windows=None) -> dict[str, jax.Array]:
        """Each weighted term's (unweighted) value, no failure handling. ``windows``: the
        scenario's steady windows, ``(start, end)`` pairs of scenario time
        (``scenarios.steady_windows``), needed by ``activation_swing``."""
        w = self.weights(outputs, t_offset, mask)
        vals = {}
        for k, _ in self._active:
            if k in READS_REFERENCE and reference is None:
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
            elif k == "activation_ripple":
                vals[k] = activation_ripple(outputs, w)
            elif k == "activation_swing":
                if windows is None:
                    raise ValueError("objective term activation_swing needs the scenario's "
                                     "steady windows (windows=)")
                vals[k] = activation_swing(outputs, windows, t_offset, self.steady_window,
                                           self.swing_cap)
            elif k == "tracking_rms":
                vals[k] = tracking_rms(outputs, reference, smooth=smooth)
            elif k == "onset_tilt":
                vals[k] = onset_tilt(outputs, reference, smooth=smooth)
            elif k == "onset_activation":
                vals[k] = onset_activation(outputs, reference, self.rest_cap, smooth=smooth)
            elif k == "tracking_peak":
                vals[k] = tracking_peak(outputs, reference,
                                        temperature=self.peak_temperature if smooth else None)
            elif k == "tracking_peak_time":
                vals[k] = tracking_peak_time(outputs, reference,
                                             temperature=self.peak_temperature if smooth else None)
            elif k == "tracking_iso":
                vals[k] = tracking_iso(outputs, reference, smooth=smooth)
        return vals

    def __call__(self, outputs: Outputs, status, reference: Reference | None = None, *,
                 t_offset=0.0, mask=None, smooth: bool = True, windows=None) -> jax.Array:
        """Scalar loss of one world. ``smooth`` selects the differentiable surrogates (default;
        for gradients) or the exact metrics (gradient-free methods). Failed or non-finite: +inf.
        """
        ok = (jnp.asarray(status) == 0) & _all_finite(outputs)
        safe = _safe(outputs, ok)
        vals = self.term_values(safe, reference, t_offset=t_offset, mask=mask, smooth=smooth,
                                windows=windows)
        total = sum(wk * vals[k] for k, wk in self._active)
        total = jnp.asarray(total, outputs.head.dtype)
        good = ok & jnp.isfinite(total)
        return jnp.where(good, total, jnp.inf)

    def report(self, outputs: Outputs, status, reference: Reference | None = None, *,
               t_offset=0.0, mask=None, windows=None) -> dict[str, jax.Array]:
        """Exact metrics of one world over the objective's window: every key of
        :func:`mjx_rider.metrics.summary` (their definitions are there), plus ``settled`` (1 if
        the tilt is back within ``band`` at the window's last sample) and ``status``; with
        ``windows`` (the scenario's steady windows) also ``steady_swing``, the largest of
        ``metrics.steady_swings`` (p-p; NaN without a window with samples); with a
        reference also ``tracking_rms_deg`` and ``iso.pitch`` / ``iso.roll`` (NaN for a missing
        channel). Not masked for failures: read them together with ``status``."""
        w = self.weights(outputs, t_offset, mask)
        r = metrics.summary(outputs, w, t_offset=t_offset, band=self.band,
                            steady=self.steady_window)
        valid = w > 0
        d = tilt(outputs)
        last_in = jnp.where(valid, d <= self.band, True)
        last_valid = jnp.max(jnp.where(valid, jnp.arange(d.shape[0]), -1))
        r["settled"] = jnp.where(last_valid >= 0, last_in[jnp.maximum(last_valid, 0)], True
                                 ).astype(outputs.head.dtype)
        r["status"] = jnp.asarray(status).astype(outputs.head.dtype)
        if windows is not None:
            s = metrics.steady_swings(outputs, windows, t_offset, self.steady_window)
            r["steady_swing"] = jnp.max(jnp.where(jnp.isfinite(s), s, -jnp.inf), initial=-jnp.inf)
            r["steady_swing"] = jnp.where(jnp.isfinite(r["steady_swing"]), r["steady_swing"],
                                          jnp.nan).astype(outputs.head.dtype)
        if reference is not None:
            r["tracking_rms_deg"] = tracking_rms(outputs, reference)
            iso = iso_per_channel(outputs, reference)
            ch = jnp.asarray(reference.channels) > 0
            for i, c in enumerate(CHANNELS):
                r[f"iso.{c}"] = jnp.where(ch[i], iso[i], jnp.nan)
        return r
