"""mjx_rider.metrics against NumPy computations of each definition on made-up series."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from mjx_rider import metrics
from mjx_rider.rollout import Outputs

DT = 0.01


def _outputs(n=200, seed=0):
    rng = np.random.default_rng(seed)
    t = DT * np.arange(n)
    pitch = 10 * np.sin(2 * np.pi * 1.3 * t) * np.exp(-t)
    roll = 3 * np.cos(2 * np.pi * 0.7 * t) * np.exp(-2 * t)
    yaw = rng.normal(0, 1, n)
    act = np.clip(0.3 + 0.2 * np.sin(t[:, None] * np.arange(1, 6)), 0, 1)
    side = np.clip(0.1 + 0.05 * np.cos(t[:, None] * np.array([2.0, 3.0])), 0, 1)
    return Outputs(
        t,
        np.stack([pitch, roll, yaw], 1),
        rng.normal(0, 2, (n, 2)),
        rng.normal(0, 1, (n, 6)),
        act,
        side,
        np.zeros((n, 0)),
        np.zeros((n, 0)),
        np.zeros((n, 0)),
        np.abs(rng.normal(0, 1e-3, n)),
    )


def test_summary_matches_numpy():
    o = _outputs()
    t0 = -0.5  # the scenario time of Outputs.t = 0
    w = np.asarray(metrics.window(o, 0.0, t0))
    assert w.sum() == np.sum(o.t + t0 >= -1e-9)
    s = {k: float(v) for k, v in metrics.summary(o, w, t_offset=t0).items()}
    ev = w > 0
    p, r, t = o.head[ev, 0], o.head[ev, 1], (o.t + t0)[ev]
    d = np.hypot(p, r)
    assert s["peak_tilt_deg"] == pytest.approx(d.max())
    assert s["rms_tilt_deg"] == pytest.approx(np.sqrt(np.mean(d**2)))
    assert s["peak_pitch_deg"] == pytest.approx(np.abs(p).max())
    assert s["pitch_max_deg"] == pytest.approx(p.max())
    assert s["pitch_max_time_s"] == pytest.approx(t[np.argmax(p)])
    assert s["pitch_min_deg"] == pytest.approx(p.min())
    assert s["roll_min_time_s"] == pytest.approx(t[np.argmin(r)])
    assert s["peak_yaw_deg"] == pytest.approx(np.abs(o.head[ev, 2]).max())
    assert s["peak_t1_roll_deg"] == pytest.approx(np.abs(o.t1[ev, 1]).max())
    # settling: first sample after the last one outside the band
    out = np.flatnonzero(d > 2.0)
    assert s["settling_time_s"] == pytest.approx(DT * (out[-1] + 1))
    last = ev & (o.t >= o.t[-1] - 0.5 + 1e-9)
    acts = np.concatenate([o.activation, o.activation_side], 1)
    for i, c in enumerate(metrics.CHANNELS):
        assert s[f"peak_activation.{c}"] == pytest.approx(acts[ev, i].max())
        assert s[f"steady_activation.{c}"] == pytest.approx(acts[last, i].mean())
        assert s[f"ripple_activation.{c}"] == pytest.approx(np.ptp(acts[last, i]))
    dev = np.abs(o.activation - o.activation[last].mean(0)).max(1)[ev]
    outside = np.flatnonzero(dev > 0.05)
    assert s["activation_settling_time_s"] == pytest.approx(DT * (outside[-1] + 1))
    g = o.activation[ev]
    assert s["effort"] == pytest.approx(np.mean(np.sum(g**2, 1)))
    rate = np.diff(g, axis=0) / DT
    assert s["activation_rate"] == pytest.approx(np.sqrt(np.mean(np.sum(rate**2, 1))), rel=1e-6)
    assert s["max_vehicle_error_m"] == pytest.approx(o.vehicle_error[ev].max())


def test_settling_edge_cases_and_smooth_limit():
    o = _outputs()
    zero = o._replace(head=np.zeros_like(o.head))
    w = np.ones(len(o.t))
    assert float(metrics.settling_time(zero, w)) == 0.0  # never outside
    end = o._replace(head=np.concatenate([o.head[:-1], [[50.0, 0, 0]]]))
    assert float(metrics.settling_time(end, w)) == pytest.approx(
        DT * len(o.t)
    )  # outside at the end
    exact = float(metrics.settling_time(o, w))
    smooth = float(metrics.settling_time(o, w, temperature=1e-3))
    assert smooth == pytest.approx(exact, abs=DT)


def test_empty_window_is_nan_not_an_error():
    o = _outputs(n=10)
    s = metrics.summary(o, np.zeros(10))
    assert np.isnan(float(s["peak_pitch_deg"])) and np.isnan(float(s["pitch_max_time_s"]))


def test_summary_vmaps_over_worlds():
    outs = [_outputs(seed=k) for k in range(3)]
    stacked = jax.tree_util.tree_map(lambda *x: np.stack(x), *outs)
    batch = jax.vmap(lambda o: metrics.summary(o))(stacked)
    for k, o in enumerate(outs):
        one = metrics.summary(o)
        for key in ("peak_tilt_deg", "steady_activation.roll_left", "activation_settling_time_s"):
            assert float(batch[key][k]) == pytest.approx(float(one[key]))


def test_nested():
    assert metrics.nested({"a": 1, "b.c": 2, "b.d": 3}) == {"a": 1, "b": {"c": 2, "d": 3}}


def test_relative_reference_compares_changes_from_the_first_sample():
    """A measurement zeroed at its first sample is matched by the simulation's change from that
    sample: a constant offset between the two costs nothing, a change of shape does."""
    o = _outputs()
    start, L = 20, 100
    head = np.asarray(o.head)[start:start + L]
    rel = metrics.make_reference(pitch=head[:, 0] - head[0, 0], start=start, relative=True)
    absolute = metrics.make_reference(pitch=head[:, 0] - head[0, 0], start=start)
    assert float(metrics.tracking_rms(o, rel)) == pytest.approx(0.0, abs=1e-12)
    assert float(metrics.tracking_rms(o, absolute)) == pytest.approx(abs(head[0, 0]), rel=1e-9)
    assert float(metrics.iso_per_channel(o, rel)[0]) == pytest.approx(1.0, abs=1e-9)
    bent = metrics.make_reference(pitch=1.5 * (head[:, 0] - head[0, 0]), start=start,
                                  relative=True)
    err = 0.5 * (head[:, 0] - head[0, 0])
    assert float(metrics.tracking_rms(o, bent)) == pytest.approx(np.sqrt(np.mean(err**2)))


def test_tracking_peak_matches_numpy_and_its_surrogate_bounds_it():
    """The peak error is |max|x_sim| - max|x_meas|| per measured channel, RMS over the channels;
    a missing channel does not count; the smooth surrogate (used by gradient fits) lies between
    the exact error and the exact error plus its stated bound (T log L + T)."""
    from tuning.objectives import Objective

    o = _outputs()
    start, L = 20, 120
    sim = np.asarray(o.head)[start:start + L, :2]
    rng = np.random.default_rng(3)
    meas = 0.7 * sim + rng.normal(0, 0.3, sim.shape)  # peaks lower than the simulation's
    err = np.abs(sim).max(0) - np.abs(meas).max(0)
    both = metrics.make_reference(pitch=meas[:, 0], roll=meas[:, 1], start=start)
    pitch_only = metrics.make_reference(pitch=meas[:, 0], start=start)
    assert float(metrics.tracking_peak(o, both)) == pytest.approx(np.sqrt(np.mean(err**2)))
    assert float(metrics.tracking_peak(o, pitch_only)) == pytest.approx(abs(err[0]))
    T = 0.5
    smooth = float(metrics.tracking_peak(o, pitch_only, temperature=T))
    assert abs(err[0]) <= smooth <= abs(err[0]) + T * np.log(L) + T
    # the objective term reads the same metric: exact for gradient-free search, smooth otherwise
    obj = Objective({"tracking_peak": 1.0}, t_from=None, peak_temperature=T)
    assert float(obj(o, 0, pitch_only, smooth=False)) == pytest.approx(abs(err[0]))
    assert float(obj(o, 0, pitch_only)) == pytest.approx(smooth)
    head = jax.numpy.asarray(o.head)
    g = jax.grad(lambda s: metrics.tracking_peak(
        o._replace(head=head.at[:, 0].multiply(s)), pitch_only, temperature=T))(1.0)
    # d(peak error)/d(scale of the simulated pitch) = sign(err) * peak of |sim pitch| (smoothly)
    assert np.isfinite(float(g)) and float(g) == pytest.approx(np.abs(sim[:, 0]).max(), rel=0.05)


def test_tracking_peak_time_matches_numpy_and_its_surrogate_moves_with_the_peak():
    """The peak-time error is t(argmax|x_sim|) - t(argmax|x_meas|) per measured channel (ms),
    RMS over the channels, on the outputs' own clock from the reference's start; the smooth
    surrogate is near it for a sharp peak, and its derivative with respect to a shift of the
    simulated peak is 1 ms per ms (float64 central differences of the surrogate itself)."""
    from tuning.objectives import Objective

    o = _outputs()
    start, L = 20, 120
    sim = np.asarray(o.head)[start:start + L, :2]
    t = np.asarray(o.t)[start:start + L]
    rng = np.random.default_rng(5)
    meas = np.roll(sim, 7, axis=0) + rng.normal(0, 0.05, sim.shape)  # peaks ~70 ms later
    dt_ms = 1e3 * (t[np.abs(sim).argmax(0)] - t[np.abs(meas).argmax(0)])
    both = metrics.make_reference(pitch=meas[:, 0], roll=meas[:, 1], start=start)
    pitch_only = metrics.make_reference(pitch=meas[:, 0], start=start)
    assert float(metrics.tracking_peak_time(o, both)) == pytest.approx(
        np.sqrt(np.mean(dt_ms**2)))
    assert float(metrics.tracking_peak_time(o, pitch_only)) == pytest.approx(abs(dt_ms[0]))
    assert abs(dt_ms[0]) > 30  # the test's premise: the shift is seen
    obj = Objective({"tracking_peak_time": 1.0}, t_from=None, peak_temperature=0.05)
    assert float(obj(o, 0, pitch_only, smooth=False)) == pytest.approx(abs(dt_ms[0]))
    assert float(obj(o, 0, pitch_only)) == pytest.approx(abs(dt_ms[0]), abs=DT * 1e3)

    # a Gaussian pulse whose centre c moves: the surrogate's time follows c continuously
    jnp = jax.numpy
    # float64 (conftest.py)
    tt = jnp.asarray(DT * np.arange(200), jnp.float64)
    ref = metrics.make_reference(pitch=np.zeros(200), start=0)
    ref = ref._replace(head=ref.head.at[:, 0].set(30.0 * jnp.exp(-((tt - 1.0) / 0.1) ** 2)))

    def err(c):
        pulse = 30.0 * jnp.exp(-((tt - c) / 0.1) ** 2)
        head = jnp.zeros((200, 3), jnp.float64).at[:, 0].set(pulse)
        return metrics.tracking_peak_time(o._replace(t=tt, head=head), ref, temperature=2.0)

    c, h = 0.9234, 1e-6
    fd = (err(c + h) - err(c - h)) / (2 * h)
    g = jax.grad(err)(c)
    assert float(g) == pytest.approx(float(fd), rel=1e-6)
    assert float(g) == pytest.approx(-1e3, rel=0.02)  # ms per s, sign of c - 1 < 0
    assert float(err(c)) == pytest.approx(1e3 * (1.0 - c), rel=0.02)


def test_onset_tilt_reads_the_head_at_the_references_first_sample():
    """The tilt at the reference's start, whatever the (relative) reference holds: a relative
    tracking error is blind to it, the onset term is not."""
    from tuning.objectives import Objective

    o = _outputs()
    start, L = 10, 50
    head = np.asarray(o.head)
    rel = metrics.make_reference(pitch=head[start:start + L, 0] - head[start, 0], start=start,
                                 relative=True)
    want = np.hypot(head[start, 0], head[start, 1])
    assert want > 1.0  # the made-up head is bent there
    assert float(metrics.tracking_rms(o, rel)) == pytest.approx(0.0, abs=1e-12)
    assert float(metrics.onset_tilt(o, rel)) == pytest.approx(want)
    obj = Objective({"tracking_rms": 1.0, "onset_tilt": 2.0}, t_from=None)
    assert float(obj(o, 0, rel, smooth=False)) == pytest.approx(2 * want)


def test_onset_activation_rates_the_groups_held_at_the_references_first_sample():
    """The excess of each group's activation over the cap at the reference's start, in numpy:
    a group under the cap adds nothing, one above adds its excess; the objective term is the
    same number (and a world resting under the cap gets 0 from it)."""
    from tuning.objectives import Objective

    o = _outputs()
    start = 37
    head = np.asarray(o.head)
    ref = metrics.make_reference(pitch=head[start:start + 40, 0], start=start)
    a = np.asarray(o.activation)[start]
    for cap in (0.05, 0.3, 1.0):
        want = np.sqrt(np.sum(np.maximum(a - cap, 0.0) ** 2))
        assert float(metrics.onset_activation(o, ref, cap)) == pytest.approx(want, abs=1e-12)
    assert float(metrics.onset_activation(o, ref, 1.0)) == 0.0
    assert float(metrics.held_at_onset(o, ref)) == pytest.approx(a.max())
    obj = Objective({"tracking_rms": 0.0, "onset_activation": 3.0}, t_from=None, rest_cap=0.3)
    want = 3.0 * np.sqrt(np.sum(np.maximum(a - 0.3, 0.0) ** 2))
    assert float(obj(o, 0, ref, smooth=False)) == pytest.approx(want, rel=1e-12)


def test_detrended_peak_to_peak_matches_numpy_polyfit():
    """The swing about the window's least-squares line, against numpy's own line fit on the
    window's samples: a drift alone gives ~0, a swing on a drift gives the swing."""
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 2.0, 0.001)
    w = ((t >= 1.5) & (t < 2.0)).astype(float)
    sel = w > 0
    drift = 0.34 - 0.18 * (t - 1.5)  # 0.34 -> 0.25 over the window
    swing = 0.04 * np.sin(2 * np.pi * 10 * t + 0.3)  # 0.08 peak to peak
    for x in (drift, drift + swing, drift + swing + 0.01 * rng.standard_normal(t.size)):
        line = np.polyval(np.polyfit(t[sel], x[sel], 1), t[sel])
        want = np.ptp(x[sel] - line)
        got = float(metrics.detrended_peak_to_peak(x, w, t))
        assert got == pytest.approx(want, abs=1e-9)
    assert float(metrics.detrended_peak_to_peak(drift, w, t)) < 1e-9
    # the line also takes a little of the swing's own slope: p-p 0.08 reads 0.080-0.095
    assert 0.08 <= float(metrics.detrended_peak_to_peak(drift + swing, w, t)) <= 0.095
    # the raw window peak to peak counts the drift
    assert np.ptp(drift[sel]) == pytest.approx(0.09, rel=0.01)
    assert np.isnan(float(metrics.detrended_peak_to_peak(drift, np.zeros_like(t), t)))


def test_period_two_reads_a_step_to_step_alternation():
    """metrics.period_two: a pure alternation gives its amplitude, a smooth curve ~x'' dt^2/4;
    columns are independent."""
    k = np.arange(400)
    smooth = 30.0 * np.sin(2 * np.pi * 8.0 * k * 1e-3)  # 8 Hz at a 1 ms step
    chatter = 0.9 * (-1.0) ** k
    bound = 30.0 * (2 * np.pi * 8e-3) ** 2 / 4  # max |x''| dt^2 / 4
    assert float(metrics.period_two(smooth)) <= bound * 1.001
    assert float(metrics.period_two(smooth + chatter)) == pytest.approx(0.9, abs=bound)
    both = np.stack([smooth, smooth + chatter], axis=1)
    np.testing.assert_allclose(np.asarray(metrics.period_two(both)),
                               [metrics.period_two(smooth), metrics.period_two(smooth + chatter)])
