"""Every metric mjx-rider reports, defined once (simulate summaries, objective reports, fit
reports, benchmarks and the validation table all call these).

Pure JAX on the recorded :class:`~mjx_rider.rollout.Outputs` of ONE world (``vmap`` for
batches), with the evaluation *window* given as per-sample weights ``w`` (n,) in {0, 1}
(:func:`window`). Units: angles deg, times s, activation dimensionless in [0, 1].

Signals (conventions of ``Outputs``): head pitch ``p`` (+ = flexion, head down), roll ``r``
(+ = to the right), yaw (+ = to the left, relative to the vehicle heading), all absolute, i.e.
relative to the upright head; T1 (torso) pitch/roll relative to the seat; group-mean
activations (``model.GROUPS``) and the roller sides (``SIDES``: both roller groups, left /
right muscles).

Definitions (all over the window; "peak" = maximum of the absolute value, "max"/"min" = signed
extremes; a time is scenario time, ``t_offset + Outputs.t``):

* ``tilt(t) = sqrt(p^2 + r^2)``: the head's deviation from upright (the paper's reference).
* ``peak_tilt_deg``, ``rms_tilt_deg``; ``peak_pitch_deg = max |p|``, ``rms_pitch_deg``,
  ``pitch_max_deg`` (largest flexion; negative if the head never flexes) and ``pitch_min_deg``
  (largest extension, negative) with their times ``pitch_max_time_s`` / ``pitch_min_time_s``;
  the same for roll (``roll_max`` = furthest to the right); ``peak_yaw_deg = max |yaw|``.
* ``steady_pitch_deg``, ``steady_roll_deg``: mean over the last ``steady`` s of the window (the
  posture a phase settles to).
* ``settling_time_s``: from the window start to the first sample after the last one with
  ``tilt > band`` (deg, default 2); 0 if never outside, the window length if outside at its end.
  Measured around *upright* (the controller's goal), not around the final value.
* ``peak_t1_pitch_deg``, ``peak_t1_roll_deg``: max |T1 angle|.
* per activation channel ``c`` (the 5 groups, then ``roll_left``, ``roll_right``):
  ``peak_activation.c`` (max), ``steady_activation.c`` (mean over the last ``steady`` s of the
  window) and ``ripple_activation.c`` (max - min over those same last ``steady`` s: an
  oscillating or still-climbing activation shows here, a settled one gives ~0);
  :func:`detrended_peak_to_peak` is the same about the window's straight line (the swing
  without the drift; the validation's smoothness rows read both).
* ``activation_settling_time_s``: from the window start to the first sample after the last one
  where any group activation is further than ``act_band`` (default 0.05) from its steady value;
  an activation still rising at the end of the window gives ~the window length.
* ``effort``: mean of ``sum_groups a_g^2``; ``activation_rate``: RMS (1/s) of the backward
  difference rate of the group activations (a 10 Hz swing of +-0.3 recorded every 10 ms gives
  ~27 1/s; a smooth response a few 1/s); ``activation_ripple``: RMS of the fast part of the
  group and roller-side activations, each minus its first-order low-pass (``RIPPLE_TAU`` s),
  summed over channels: a limit cycle shows here, a smooth rise or a held level barely does.
* ``max_vehicle_error_m``: max distance of the vehicle from its prescribed path.

Against a measurement (:class:`Reference`: measured head pitch/roll on the recorded time base,
from sample ``start``, optionally as changes from that sample; its own samples, not the
window): ``tracking_rms`` (deg, over the
measured channels), ``tracking_peak`` (deg) and ``tracking_peak_time`` (ms: the error of the
peak's size and of its time) and ``iso_per_channel`` (the ISO/TS 18571 overall rating of pitch
and roll, :mod:`mjx_rider.iso18571`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_rider.csvio import InputError
from mjx_rider.iso18571 import iso18571_batched, iso18571_surrogate
from mjx_rider.model import GROUPS

SIDES = ("roll_left", "roll_right")
TRACKED = ("pitch", "roll")  # the measured channels a Reference may hold
CHANNELS = (*GROUPS, *SIDES)  # activation channels: group means, then the roller sides
EPS_DEG = 1e-3  # smooth sqrt floor (deg): bias <= 1e-3 deg, finite gradient at 0
T_TOL = 1e-9  # s, sample-time comparison tolerance
RIPPLE_TAU = 0.05  # s, low-pass time constant of activation_ripple
# Neck-muscle activity of adults holding static postures: light (< 3 % MVC) to moderate
# (3-8 % MVC) in most tasks (sternocleidomastoid and upper trapezius, 17 participants: Ng,
# McNee, Kieser & Farella, "Neck and shoulder muscle activity during standardized work-related
# postural tasks", Appl. Ergon. 45(3):556-563, 2014, doi:10.1016/j.apergo.2013.07.012).
# REST_CAP: the middle of the moderate band, the level above which onset_activation penalises a
# group; REST_MAX: its top, what `mjx-rider validate` rates at rest.
REST_CAP = 0.05
REST_MAX = 0.08


def window(out, t_from: float | None = 0.0, t_offset=0.0, mask=None) -> jax.Array:
    """(n,) 0/1 weights: samples with scenario time ``t_offset + out.t >= t_from`` (None: all),
    times an optional ``mask`` (n,). ``t_from = 0`` drops the settling lead-in (t < 0)."""
    w = jnp.ones(out.t.shape, out.head.dtype)
    if t_from is not None:
        w = jnp.where(out.t + t_offset >= t_from - T_TOL, w, 0.0)
    if mask is not None:
        w = w * jnp.asarray(mask, w.dtype)
    return w


def _w(out, w):
    return window(out, None) if w is None else jnp.asarray(w, out.head.dtype)


def wmean(x, w):
    """Weighted mean of ``x`` (n, ...) over the first axis; 0 for an empty window."""
    w = jnp.asarray(w, x.dtype)
    s = jnp.tensordot(w, x, axes=(0, 0), precision=jax.lax.Precision.HIGHEST)  # not TF32
    return s / jnp.maximum(jnp.sum(w), 1.0)


def wmax(x, w):
    """Maximum of ``x`` (n,) over the window; NaN for an empty window."""
    m = jnp.max(jnp.where(w > 0, x, -jnp.inf))
    return jnp.where(jnp.isfinite(m), m, jnp.nan)


def detrended_peak_to_peak(x, w, t):
    """Peak to peak (max - min) over the window of ``x`` (n,) minus its weighted least-squares
    straight line in ``t`` (n,): the part of ``x`` that goes up and down. A constant or a steady
    drift gives ~0; a swing of peak-to-peak ``A`` faster than the window gives ~``A``; a swing
    slower than about twice the window's length reads mostly as the line. NaN for an empty
    window."""
    w = jnp.asarray(w, x.dtype)
    n = jnp.maximum(jnp.sum(w), 1.0)
    tc = t - jnp.sum(w * t) / n
    xc = x - jnp.sum(w * x) / n
    slope = jnp.sum(w * tc * xc) / jnp.maximum(jnp.sum(w * tc * tc), jnp.finfo(x.dtype).tiny)
    r = xc - slope * tc
    return wmax(r, w) + wmax(-r, w)


def steady_swings(out, windows, t_offset=0.0, steady: float = 0.5) -> jax.Array:
    """(K, C) :func:`detrended_peak_to_peak` of each activation channel (``CHANNELS``: the
    groups, then the roller sides) over the last ``steady`` s of each of the K ``windows``
    (``(start, end)`` pairs of scenario time ``t_offset + out.t``, both ends included; a
    scenario's are ``scenarios.steady_windows``): how far each channel swings about its
    straight line where the rider should hold still. A limit cycle of any period up to about
    the window's length shows here at its full peak to peak; a settled or steadily drifting
    activation gives ~0. The validation's oscillation rows and the ``activation_swing``
    objective term read it. NaN for a window without samples."""
    a = jnp.concatenate([out.activation, out.activation_side], axis=-1)
    ts = out.t + t_offset
    rows = []
    for lo, hi in windows:
        w = window(out, float(lo), t_offset, ts <= float(hi) + T_TOL)  # [lo, hi]
        ws = steady_window(out, w, steady)
        rows.append(jax.vmap(detrended_peak_to_peak, in_axes=(1, None, None))(a, ws, out.t))
    if not rows:
        return jnp.zeros((0, a.shape[-1]), a.dtype)
    return jnp.stack(rows)


def swing_excess(out, windows, t_offset=0.0, steady: float = 0.5,
                 cap: float = 0.04) -> jax.Array:
    """How far the largest of :func:`steady_swings` (any window, any channel) exceeds ``cap``
    (>= 0; 0 without windows; a window without samples does not count)."""
    s = steady_swings(out, windows, t_offset, steady)
    worst = jnp.max(jnp.where(jnp.isfinite(s), s, 0.0), initial=0.0)
    return jnp.maximum(worst - cap, 0.0)


def period_two(x) -> jax.Array:
    """The largest period-2 (step-to-step alternating) component of ``x`` (n, ...) along axis
    0: ``max_k |x_k - (x_{k-1} + 2 x_k + x_{k+1}) / 4|``. A pure alternation ``A (-1)^k`` gives
    ``A``; a smooth curve ~``|x''| dt^2 / 4``. Read on every step of a rollout it shows an
    integration step that is not converged (``mjx_rider.validation``'s step-convergence case)."""
    x = jnp.asarray(x)
    return jnp.max(jnp.abs(x[1:-1] - 0.25 * (x[:-2] + 2.0 * x[1:-1] + x[2:])), axis=0)


def wargmax_time(x, w, t):
    """Time ``t`` (n,) of the window's maximum of ``x`` (first one); NaN for an empty window."""
    i = jnp.argmax(jnp.where(w > 0, x, -jnp.inf))
    return jnp.where(jnp.sum(w) > 0, t[i], jnp.nan)


def rec_dt(out):
    """The recorded sample interval (s)."""
    n = out.t.shape[0]
    return out.t[1] - out.t[0] if n > 1 else jnp.zeros((), out.t.dtype)


def tilt(out, smooth: bool = False) -> jax.Array:
    """(n,) head tilt from upright ``sqrt(pitch^2 + roll^2)`` (deg). ``smooth`` adds a
    ``EPS_DEG`` floor inside the root (finite gradient at 0)."""
    s = out.head[:, 0] ** 2 + out.head[:, 1] ** 2
    return jnp.sqrt(s + EPS_DEG**2) if smooth else jnp.sqrt(s)


def rms_tilt(out, w=None, smooth: bool = False) -> jax.Array:
    """RMS tilt (deg) over the window."""
    ms = wmean(out.head[:, 0] ** 2 + out.head[:, 1] ** 2, _w(out, w))
    return jnp.sqrt(ms + EPS_DEG**2) if smooth else jnp.sqrt(ms)


def peak_tilt(out, w=None, temperature: float | None = None) -> jax.Array:
    """Peak tilt (deg): the exact max (``temperature`` None; 0 for an empty window) or the
    smooth upper bound ``T logsumexp(tilt / T)`` (exceeds the max by at most ``T log n``)."""
    w = _w(out, w)
    d = tilt(out, smooth=temperature is not None)
    if temperature is None:
        m = jnp.max(jnp.where(w > 0, d, -jnp.inf))
        return jnp.where(jnp.isfinite(m), m, 0.0)
    T = float(temperature)
    return jnp.where(jnp.sum(w) > 0, T * jax.nn.logsumexp(d / T, b=w), 0.0)


def effort(out, w=None) -> jax.Array:
    """Mean over the window of the sum over groups of the squared group activation."""
    return wmean(jnp.sum(out.activation**2, axis=-1), _w(out, w))


def activation_rate(out, w=None) -> jax.Array:
    """RMS (1/s) over the window of the backward-difference rate of the group activations (a
    pair of samples counts when both are in the window)."""
    w = _w(out, w)
    rate = jnp.diff(out.activation, axis=0) / rec_dt(out)
    ms = wmean(jnp.sum(rate**2, axis=-1), w[1:] * w[:-1])
    return jnp.sqrt(ms + 1e-12)  # finite gradient at a constant activation


@jax.jit
def _lowpass(x, alpha):
    """First-order low-pass of ``x`` (n, c) along axis 0, started at ``x[0]``. Jitted at module
    level, so the eager summaries of ``mjx-rider simulate`` compile its scan once per shape."""

    def step(lp, xk):
        lp = lp + alpha * (xk - lp)
        return lp, lp

    return jax.lax.scan(step, x[0], x)[1]


def activation_ripple(out, w=None, tau: float = RIPPLE_TAU) -> jax.Array:
    """RMS over the window of the fast part of the activations: each group and roller-side
    activation minus its first-order low-pass (time constant ``tau`` s, started at the first
    sample), squared and summed over channels. A 10 Hz swing passes almost whole (its low-pass
    keeps ~30 %), a rise over 0.2 s leaves ~``tau`` x its slope for as long as it lasts."""
    a = jnp.concatenate([out.activation, out.activation_side], axis=-1)
    lp = _lowpass(a, rec_dt(out) / (tau + rec_dt(out)))
    ms = wmean(jnp.sum((a - lp) ** 2, axis=-1), _w(out, w))
    return jnp.sqrt(ms + 1e-12)  # finite gradient at a constant activation


def activation_excess(out, w=None, cap: float = 0.8) -> jax.Array:
    """Mean over the window of the summed squared excess of the group and roller-side
    activations over ``cap`` (C1)."""
    a = jnp.concatenate([out.activation, out.activation_side], axis=-1)
    return wmean(jnp.sum(jnp.maximum(a - cap, 0.0) ** 2, axis=-1), _w(out, w))


def time_outside(x, w, band, dt, temperature: float | None = None) -> jax.Array:
    """Settling time of a signal: ``dt`` x the number of window samples at or before the last
    window sample with ``x > band`` (exact), or with the indicator replaced by
    ``sigmoid((x - band) / T)`` (smooth; its ``T -> 0`` limit is the exact value)."""
    if temperature is None:
        log_in = jnp.where(x > band, -jnp.inf, 0.0)
    else:
        log_in = jax.nn.log_sigmoid((band - x) / float(temperature))
    log_in = jnp.where(w > 0, log_in, 0.0)  # samples outside the window never count
    # settled_from[t] = prod_{s >= t} P(inside at s): a reverse cumulative sum of logs
    settled_from = jnp.exp(jnp.cumsum(log_in[::-1])[::-1])
    return dt * jnp.sum(w * (1.0 - settled_from))


def settling_time(out, w=None, band: float = 2.0, temperature: float | None = None):
    """Time (s) from the window start until the tilt stays within ``band`` deg of upright."""
    w = _w(out, w)
    return time_outside(tilt(out, temperature is not None), w, band, rec_dt(out), temperature)


def steady_window(out, w, steady: float = 0.5) -> jax.Array:
    """(n,) 0/1 weights of the last ``steady`` s of the window."""
    t_end = jnp.max(jnp.where(w > 0, out.t, -jnp.inf))
    return jnp.where((w > 0) & (out.t >= t_end - steady + T_TOL), 1.0, 0.0).astype(w.dtype)


def summary(out, w=None, *, t_offset=0.0, band: float = 2.0, steady: float = 0.5,
            act_band: float = 0.05) -> dict[str, jax.Array]:
    """All window metrics of one world (module docstring), as a flat dict of scalars."""
    w = _w(out, w)
    t = out.t + t_offset
    head, t1 = out.head, out.t1
    p, r = head[:, 0], head[:, 1]
    s = {
        "peak_tilt_deg": peak_tilt(out, w),
        "rms_tilt_deg": rms_tilt(out, w),
        "settling_time_s": settling_time(out, w, band),
    }
    for name, x in (("pitch", p), ("roll", r)):
        s[f"peak_{name}_deg"] = wmax(jnp.abs(x), w)
        s[f"rms_{name}_deg"] = jnp.sqrt(wmean(x**2, w))
        s[f"{name}_max_deg"] = wmax(x, w)
        s[f"{name}_max_time_s"] = wargmax_time(x, w, t)
        s[f"{name}_min_deg"] = -wmax(-x, w)
        s[f"{name}_min_time_s"] = wargmax_time(-x, w, t)
    s["peak_yaw_deg"] = wmax(jnp.abs(head[:, 2]), w)
    ws = steady_window(out, w, steady)
    s["steady_pitch_deg"] = wmean(p, ws)
    s["steady_roll_deg"] = wmean(r, ws)
    s["peak_t1_pitch_deg"] = wmax(jnp.abs(t1[:, 0]), w)
    s["peak_t1_roll_deg"] = wmax(jnp.abs(t1[:, 1]), w)
    acts = jnp.concatenate([out.activation, out.activation_side], axis=-1)
    for i, c in enumerate(CHANNELS):
        a = acts[:, i]
        s[f"peak_activation.{c}"] = wmax(a, w)
        s[f"steady_activation.{c}"] = wmean(a, ws)
        s[f"ripple_activation.{c}"] = wmax(a, ws) + wmax(-a, ws)
    g = out.activation
    dev = jnp.max(jnp.abs(g - wmean(g, ws)[None, :]), axis=-1)
    s["activation_settling_time_s"] = time_outside(dev, w, act_band, rec_dt(out))
    s["effort"] = effort(out, w)
    s["activation_rate"] = activation_rate(out, w)
    s["activation_ripple"] = activation_ripple(out, w)
    s["max_vehicle_error_m"] = wmax(out.vehicle_error, w)
    return s


def nested(flat: dict) -> dict:
    """``{"peak_activation.flexor": x}`` -> ``{"peak_activation": {"flexor": x}}``."""
    out: dict = {}
    for k, v in flat.items():
        head, dot, tail = k.partition(".")
        if dot:
            out.setdefault(head, {})[tail] = v
        else:
            out[k] = v
    return out


# ------------------------------------------------------------------------------------------------
# tracking a measurement: RMS error and the ISO/TS 18571 rating
# ------------------------------------------------------------------------------------------------
class Reference(NamedTuple):
    """Measured head pitch/roll (deg) to track, on the recorded time base of the outputs."""

    head: jax.Array  # (L, 2) pitch, roll (deg); a missing channel may hold anything (zeros)
    channels: jax.Array  # (2,) 1 = measured, 0 = missing
    start: jax.Array  # () int, index into Outputs of the reference's first sample
    # 1: the measurement is the change from its first sample (e.g. marker angles zeroed at the
    # start of a sled run), so the simulation is compared as its change from that sample too
    relative: jax.Array | float = 0.0


def make_reference(pitch=None, roll=None, start: int = 0, relative: bool = False) -> Reference:
    """A :class:`Reference` from one or two series (deg) of equal length; None = missing.
    ``relative``: the series are changes from their first sample (see ``Reference``)."""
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
    return Reference(jnp.asarray(np.stack(cols, 1)), jnp.asarray(chans), jnp.asarray(start),
                     jnp.asarray(float(relative)))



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


def _window(out, ref: Reference):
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
    comp = comp - jnp.asarray(ref.relative, comp.dtype) * comp[0]  # exact no-op when absolute
    return comp, jnp.asarray(ref.head, comp.dtype), jnp.asarray(ref.channels, comp.dtype)


def tracking_rms(out, measured, mask=None, smooth: bool = False) -> jax.Array:
    """RMS (deg) of computed - measured head pitch/roll over the measured channels.

    ``measured``: a :class:`Reference`, or an (L, 2) array on the outputs' time base from
    sample 0, with ``mask`` (2,) marking the measured channels."""
    comp, meas, ch = _window(out, as_reference(measured, mask))
    se = jnp.sum(ch * (comp - meas) ** 2, axis=-1)  # (L,)
    ms = jnp.sum(se) / (comp.shape[0] * jnp.maximum(jnp.sum(ch), 1.0))
    return jnp.sqrt(ms + EPS_DEG**2) if smooth else jnp.sqrt(ms)


def _soft_magnitude(x, T: float) -> jax.Array:
    """``|x| / T`` smoothed as ``sqrt(x^2 + T^2) / T``: the peak surrogates' argument."""
    return jnp.sqrt(x**2 + T**2) / T


def _rms_over_channels(err, ch, smooth: bool) -> jax.Array:
    """RMS of the per-channel errors ``err`` (2,) over the measured channels ``ch``; ``smooth``:
    with the ``EPS_DEG`` floor inside the root (a finite gradient at 0)."""
    ms = jnp.sum(ch * err**2) / jnp.maximum(jnp.sum(ch), 1.0)
    return jnp.sqrt(ms + EPS_DEG**2) if smooth else jnp.sqrt(ms)


def tracking_peak(out, measured, mask=None, temperature: float | None = None) -> jax.Array:
    """Peak error (deg): RMS over the measured channels of ``peak(computed) - peak(measured)``,
    the peak being the largest magnitude over the reference's samples (for a frontal sled run,
    the head's flexion peak). Injury assessment reads peaks, which ``tracking_rms`` and ISO/TS
    18571 weigh no more than any other sample.

    ``measured`` and ``mask`` as in :func:`tracking_rms`. ``temperature`` None: the exact max;
    a number T (deg): the smooth surrogate of the computed peak, ``T logsumexp(|x| / T)``
    (exceeds the max by at most ``T log L``; ``|x|`` smoothed as ``sqrt(x^2 + T^2)``)."""
    comp, meas, ch = _window(out, as_reference(measured, mask))
    peak_meas = jnp.max(jnp.abs(meas), axis=0)
    if temperature is None:
        peak_comp = jnp.max(jnp.abs(comp), axis=0)
    else:
        T = float(temperature)
        peak_comp = T * jax.nn.logsumexp(_soft_magnitude(comp, T), axis=0)
    return _rms_over_channels(peak_comp - peak_meas, ch, temperature is not None)


def peak_index(x) -> jax.Array:
    """Per column of ``x`` (time first), the sample of its largest magnitude (the first, on a
    tie): where ``tracking_peak_time`` and the fit's report read a peak (``tracking_peak``'s
    exact ``max |x|`` is the magnitude there)."""
    return jnp.argmax(jnp.abs(jnp.asarray(x)), axis=0)


def tracking_peak_time(out, measured, mask=None, temperature: float | None = None) -> jax.Array:
    """Peak-time error (ms): RMS over the measured channels of ``t(peak computed) - t(peak
    measured)``, each peak the largest magnitude over the reference's samples and its time the
    recorded ``out.t`` of that sample (for a frontal sled run: when the head's flexion peaks,
    which ``tracking_peak`` and ``tracking_rms`` do not see where the peak's size is right).

    ``measured`` and ``mask`` as in :func:`tracking_rms`. ``temperature`` None: the time of the
    exact maximum (the first, on a tie); a number T (deg): the smooth surrogate of the computed
    peak's time, the soft argmax ``sum_i t_i softmax(|x| / T)_i`` (``|x|`` smoothed as
    ``sqrt(x^2 + T^2)``): samples within a few T of the peak share its weight, so the time moves
    continuously with the parameters. The measured peak's time is always exact."""
    ref = as_reference(measured, mask)
    comp, meas, ch = _window(out, ref)
    t = jax.lax.dynamic_slice_in_dim(jnp.asarray(out.t, comp.dtype),
                                     jnp.asarray(ref.start, jnp.int32), comp.shape[0], 0)
    t_meas = t[peak_index(meas)]
    if temperature is None:
        t_comp = t[peak_index(comp)]
    else:
        T = float(temperature)
        w = jax.nn.softmax(_soft_magnitude(comp, T), axis=0)  # (L, 2)
        t_comp = jnp.sum(w * t[:, None], axis=0)
    return _rms_over_channels(1e3 * (t_comp - t_meas), ch, temperature is not None)


def _at_onset(x, measured) -> jax.Array:
    """The row of a recorded series ``x`` (time first) at the reference's first sample."""
    start = jnp.asarray(as_reference(measured).start, jnp.int32)
    return jax.lax.dynamic_index_in_dim(x, start, 0, keepdims=False)


def onset_tilt(out, measured, smooth: bool = False) -> jax.Array:
    """The simulated head's tilt from upright (deg, pitch and roll) at the reference's first
    sample. A relative reference (angles zeroed at that sample, as in the NBDL runs) does not
    see where the head starts, so a fit to one can start the head bent, e.g. pre-flexed by a
    co-contraction at rest, and so shorten its flexion from there; the volunteers sat upright.
    ``smooth`` adds the ``EPS_DEG`` floor inside the root."""
    h = _at_onset(out.head[:, :2], measured)
    s = h[0] ** 2 + h[1] ** 2
    return jnp.sqrt(s + EPS_DEG**2) if smooth else jnp.sqrt(s)


def onset_activation(out, measured, cap: float = REST_CAP, smooth: bool = False) -> jax.Array:
    """The group activations held at the reference's first sample (the onset of a trial, after
    its lead-in at rest) above ``cap``: ``sqrt(sum_g max(a_g - cap, 0)^2)``. A fit that only
    tracks the impact can meet it braced (a tone or an integrator holding the antagonists on);
    seated volunteers rest at a few % of their maximum (``REST_CAP``). ``smooth`` adds a 1e-6
    floor inside the root (a finite gradient at 0)."""
    a = _at_onset(out.activation, measured)
    s = jnp.sum(jnp.maximum(a - cap, 0.0) ** 2)
    return jnp.sqrt(s + 1e-12) if smooth else jnp.sqrt(s)


def held_at_onset(out, measured) -> jax.Array:
    """The largest group activation at the reference's first sample (what
    :func:`onset_activation` rates)."""
    return jnp.max(_at_onset(out.activation, measured))


def iso_per_channel(out, measured, smooth: bool = False) -> jax.Array:
    """(2,) ISO/TS 18571 overall rating of pitch and roll (exact, or the surrogate)."""
    comp, meas, _ = _window(out, as_reference(measured))
    if smooth:
        return iso18571_surrogate(comp.T, meas.T)
    return iso18571_batched(comp.T, meas.T).overall


def tracking_iso(out, measured, mask=None, smooth: bool = False) -> jax.Array:
    """``1 - R`` averaged over the measured channels (R: ISO/TS 18571 overall rating;
    ``measured`` and ``mask`` as in :func:`tracking_rms`)."""
    measured = as_reference(measured, mask)
    r = iso_per_channel(out, measured, smooth)
    ch = jnp.asarray(measured.channels, r.dtype)
    return jnp.sum(ch * (1.0 - r)) / jnp.maximum(jnp.sum(ch), 1.0)
