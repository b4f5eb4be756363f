"""tuning.objectives on synthetic Outputs built by hand (no rollouts): every number below is
checkable with pencil and paper."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _helpers import swing_numpy

from mjx_rider.csvio import InputError
from mjx_rider.model import GROUPS
from mjx_rider.rollout import Outputs
from tuning import objectives
from tuning.objectives import Objective, make_reference

DT = 0.001  # s, recorded sample spacing of the synthetic outputs


def outputs(pitch, roll=None, activation=None, side=None, dt=DT) -> Outputs:
    pitch = jnp.asarray(pitch, float)
    n = pitch.shape[0]
    roll = jnp.zeros(n) if roll is None else jnp.broadcast_to(jnp.asarray(roll, float), (n,))
    act = (
        jnp.zeros((n, len(GROUPS)))
        if activation is None
        else jnp.broadcast_to(jnp.asarray(activation, float), (n, len(GROUPS)))
    )
    side = jnp.zeros((n, 2)) if side is None else jnp.broadcast_to(jnp.asarray(side, float), (n, 2))
    return Outputs(
        t=jnp.arange(n) * dt,
        head=jnp.stack([pitch, roll, jnp.zeros(n)], 1),
        t1=jnp.zeros((n, 2)),
        neck_angles=jnp.zeros((n, 6)),
        activation=act,
        activation_side=side,
        forces=jnp.zeros((n, 0)),
        qpos=jnp.zeros((n, 0)),
        muscle_activation=jnp.zeros((n, 0)),
        vehicle_error=jnp.zeros(n),
    )


T = np.arange(2000) * DT  # 2 s


def test_rms_of_constant_tilt_and_sine():
    out = outputs(np.full(100, 3.0), roll=4.0)  # tilt 5 deg everywhere
    assert float(objectives.upright_rms(out)) == pytest.approx(5.0, rel=1e-12)
    out = outputs(2.0 * np.sin(2 * np.pi * T / 0.5))  # 4 whole periods: RMS = A / sqrt 2
    assert float(objectives.upright_rms(out)) == pytest.approx(2.0 / np.sqrt(2), rel=1e-9)
    assert float(objectives.upright_rms(out, smooth=True)) == pytest.approx(
        2.0 / np.sqrt(2), rel=1e-6
    )


def test_peak_exact_and_smooth():
    x = 7.0 * np.exp(-((T - 0.6) ** 2) / 0.01)  # one Gaussian pulse, peak 7 deg at 0.6 s
    out = outputs(x)
    assert float(objectives.upright_peak(out)) == pytest.approx(7.0, rel=1e-12)
    temp = 0.25
    soft = float(objectives.upright_peak(out, temperature=temp))
    assert 7.0 <= soft <= 7.0 + temp * np.log(len(T))  # log-sum-exp bounds
    assert float(objectives.upright_peak(outputs(-x))) == pytest.approx(7.0)  # |pitch|


def test_time_window_excludes_lead_in():
    # scenario time t_offset + t: -0.5 .. 1.5 s; 20 deg during the lead-in, 1 deg after
    t_offset = -0.5
    x = np.where(T + t_offset < 0, 20.0, 1.0)
    out = outputs(x)
    w = objectives.time_weights(out, t_from=0.0, t_offset=t_offset)
    assert float(jnp.sum(w)) == 1500
    assert float(objectives.upright_rms(out, w)) == pytest.approx(1.0, rel=1e-12)
    assert float(objectives.upright_peak(out, w)) == pytest.approx(1.0)
    obj = Objective({"upright_rms": 1.0}, t_from=0.0)
    assert float(obj(out, 0, t_offset=t_offset, smooth=False)) == pytest.approx(1.0)
    assert float(obj(out, 0, smooth=False)) > 10  # t_offset 0: the lead-in counts
    mask = np.arange(len(T)) >= 500  # the same window as a boolean mask
    assert float(
        Objective({"upright_rms": 1.0}, t_from=None)(out, 0, mask=mask, smooth=False)
    ) == pytest.approx(1.0)


def test_settling_time_step_and_decaying_sine():
    step = outputs(np.where(T < 0.3, 5.0, 0.5))  # outside the 2 deg band until 0.3 s
    assert float(objectives.settling_time(step, band=2.0)) == pytest.approx(0.3, abs=1e-12)
    # 10 exp(-t/0.5) cos(2 pi t/0.2): |x| peaks every 0.1 s at 10 exp(-k/5); the last peak above
    # 2 deg is k = 8 (t = 0.8 s, 2.019 deg; k = 9 gives 1.65), above 2 deg for |t - 0.8| < 4.4 ms
    x = 10 * np.exp(-T / 0.5) * np.cos(2 * np.pi * T / 0.2)
    ts = float(objectives.settling_time(outputs(x), band=2.0))
    assert 0.800 < ts < 0.806
    smooth = float(objectives.settling_time(outputs(x), band=2.0, temperature=0.02))
    assert smooth == pytest.approx(ts, abs=0.01)
    assert float(objectives.settling_time(outputs(np.full(50, 0.1)))) == 0.0  # never outside
    assert float(objectives.settling_time(outputs(np.full(50, 3.0)))) == pytest.approx(
        0.05
    )  # never in
    # relative to the window start: the same step seen from t_from = 0.1 s settles at 0.2 s
    w = objectives.time_weights(step, t_from=0.1)
    assert float(objectives.settling_time(step, w, band=2.0)) == pytest.approx(0.2, abs=1e-12)


def test_effort_and_activation_bound():
    a = [0.1, 0.2, 0.0, 0.0, 0.3]
    out = outputs(np.zeros(10), activation=a, side=[0.9, 0.0])
    assert float(objectives.effort(out)) == pytest.approx(0.01 + 0.04 + 0.09, rel=1e-12)
    # only the left rollers exceed the 0.8 cap, by 0.1
    assert float(objectives.activation_bound(out, cap=0.8)) == pytest.approx(0.01, rel=1e-9)
    assert float(objectives.activation_bound(out, cap=0.95)) == 0.0


def test_tracking_rms_with_missing_channel():
    x = np.sin(2 * np.pi * T / 0.4)
    out = outputs(x, roll=5.0)
    ref = make_reference(pitch=x + 1.0)  # roll not measured: masked, whatever it is
    assert float(objectives.tracking_rms(out, ref)) == pytest.approx(1.0, rel=1e-12)
    both = make_reference(pitch=x + 1.0, roll=np.full(len(T), 2.0))  # errors 1 and 3
    assert float(objectives.tracking_rms(out, both)) == pytest.approx(
        np.sqrt((1 + 9) / 2), rel=1e-12
    )
    # a raw (L, 2) array with a channel mask does the same
    raw = np.stack([x + 1.0, np.full(len(T), 99.0)], 1)
    assert float(objectives.tracking_rms(out, raw, mask=[1.0, 0.0])) == pytest.approx(
        1.0, rel=1e-12
    )
    # a window of the outputs: samples 500..1499
    win = make_reference(pitch=x[500:1500], start=500)
    assert float(objectives.tracking_rms(out, win)) == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="outside"):
        objectives.tracking_rms(out, make_reference(pitch=x[:1000], start=1500))


def test_tracking_iso_exact_and_surrogate():
    t = np.arange(200) * 0.005
    x = 5 * np.exp(-((t - 0.4) ** 2) / 0.01) + np.sin(2 * np.pi * t)
    out = outputs(x, roll=0.0, dt=0.005)
    same = make_reference(pitch=x)
    assert float(objectives.tracking_iso(out, same)) == pytest.approx(0.0, abs=1e-12)
    assert float(objectives.tracking_iso(out, same, smooth=True)) == pytest.approx(0.0, abs=2e-3)
    assert float(objectives.tracking_iso(out, np.stack([x, x], 1), mask=[1, 0])) == pytest.approx(
        0.0
    )
    off = make_reference(pitch=1.2 * x)
    exact = float(objectives.tracking_iso(out, off))
    assert 0.0 < exact < 1.0
    assert float(objectives.tracking_iso(out, off, smooth=True)) == pytest.approx(exact, abs=0.1)


def test_weighted_sum_and_failure_gives_inf():
    out = outputs(np.full(100, 3.0), roll=4.0, activation=[0.5, 0, 0, 0, 0])
    obj = Objective({"upright_rms": 2.0, "effort": 10.0}, t_from=None)
    assert float(obj(out, 0, smooth=False)) == pytest.approx(2 * 5.0 + 10 * 0.25, rel=1e-12)
    assert float(obj(out, 1)) == np.inf
    assert float(obj(out, 2)) == np.inf
    bad = out._replace(head=out.head.at[10, 0].set(jnp.nan))
    assert float(obj(bad, 0)) == np.inf


def test_unknown_term_and_missing_reference():
    with pytest.raises(InputError, match=r"unknown term 'uprite'.*upright_rms"):
        Objective({"uprite": 1.0})
    with pytest.raises(InputError, match="weight of effort"):
        Objective({"effort": -1.0})
    with pytest.raises(ValueError, match="needs a reference"):
        Objective({"tracking_rms": 1.0})(outputs(np.zeros(10)), 0)


def test_activation_rate_of_a_swing_and_its_window():
    """Chatter penalty: RMS of the backward-difference rate, by hand (NumPy) and in closed form."""
    dt = 0.01
    t = np.arange(200) * dt  # 2 s, 10 ms samples as in `mjx-rider tune`
    a = np.zeros((200, len(GROUPS)))
    a[:, 0] = 0.5 + 0.3 * np.sin(2 * np.pi * 10 * t)  # flexor: 10 Hz swing of +-0.3
    a[:, 1] = 0.2 + 0.5 * t  # extensor: a ramp of 0.5 1/s
    out = outputs(np.zeros(200), activation=a, dt=dt)
    rate = np.diff(a, axis=0) / dt
    expect = np.sqrt(np.mean(np.sum(rate**2, axis=1)))
    assert float(objectives.activation_rate(out)) == pytest.approx(expect, rel=1e-9)
    # closed form of the sampled sine's difference: amplitude 2 A sin(w dt / 2) / dt, plus the ramp
    amp = 2 * 0.3 * np.sin(np.pi * 10 * dt) / dt
    assert float(objectives.activation_rate(out)) == pytest.approx(
        np.sqrt(amp**2 / 2 + 0.25), rel=2e-2
    )
    # a constant activation has no rate; only pairs inside the window count
    assert float(objectives.activation_rate(outputs(np.zeros(50), activation=[0.3] * 5))) < 1e-5
    w = (t >= 1.0).astype(float)
    a2 = a.copy()
    a2[:100, 0] = np.where(np.arange(100) % 2, 1.0, 0.0)  # violent chatter before the window
    out2 = outputs(np.zeros(200), activation=a2, dt=dt)
    inside = np.sqrt(np.mean(np.sum(rate[100:] ** 2, axis=1)))
    assert float(objectives.activation_rate(out2, w)) == pytest.approx(inside, rel=1e-9)
    assert Objective({"activation_rate": 1.0}, t_from=None)(out, 0) == pytest.approx(expect)



def test_activation_ripple_closed_form():
    """The fast part of the activations, against the closed-form response of a discrete
    first-order low-pass: a sine passes with gain |1 - H(e^jw)|, a ramp leaves slope x tau, a
    constant nothing; only the window counts."""
    dt, tau = 0.01, objectives.metrics.RIPPLE_TAU
    n = 400
    t = np.arange(n) * dt
    alpha = dt / (tau + dt)
    sine = np.zeros((n, len(GROUPS)))
    sine[:, 0] = 0.5 + 0.3 * np.sin(2 * np.pi * 10 * t)  # 10 Hz limit cycle, +-0.3
    w_late = (t >= 2.0).astype(float)  # after the low-pass has forgotten its start
    z = np.exp(-1j * 2 * np.pi * 10 * dt)
    h = alpha / (1 - (1 - alpha) * z)  # lp[k] = lp[k-1] + alpha (x[k] - lp[k-1])
    expect = 0.3 * abs(1 - h) / np.sqrt(2)
    got = float(objectives.activation_ripple(outputs(np.zeros(n), activation=sine, dt=dt), w_late))
    assert got == pytest.approx(expect, rel=2e-2)
    ramp = np.zeros((n, len(GROUPS)))
    ramp[:, 1] = 0.1 + 0.5 * t  # 0.5 1/s: the low-pass lags by tau -> residual 0.5 tau
    got = float(objectives.activation_ripple(outputs(np.zeros(n), activation=ramp, dt=dt), w_late))
    assert got == pytest.approx(0.5 * tau, rel=1e-3)
    assert float(objectives.activation_ripple(outputs(np.zeros(50), activation=[0.3] * 5))) < 1e-5
    # the roller sides count too; chatter before the window does not
    side = np.zeros((n, 2))
    side[:, 0] = sine[:, 0]
    got = float(objectives.activation_ripple(outputs(np.zeros(n), side=side, dt=dt), w_late))
    assert got == pytest.approx(expect, rel=2e-2)
    chat = sine.copy()
    chat[:, 0] = np.where(t < 1.0, np.arange(n) % 2, 0.4)
    got = float(objectives.activation_ripple(outputs(np.zeros(n), activation=chat, dt=dt), w_late))
    assert got < 1e-5
    # over 4 s, a limit cycle costs > 5x what a quick, smooth rise (0 -> 0.5 in 0.2 s) does
    rise = np.zeros((n, len(GROUPS)))
    rise[:, 0] = 0.5 * np.clip(t / 0.2, 0, 1)
    w_all = np.ones(n)
    rise_out = outputs(np.zeros(n), activation=rise, dt=dt)
    smooth = float(objectives.activation_ripple(rise_out, w_all))
    cyc = float(objectives.activation_ripple(outputs(np.zeros(n), activation=sine, dt=dt), w_all))
    assert cyc > 5 * smooth
    assert Objective({"activation_ripple": 1.0}, t_from=None)(
        outputs(np.zeros(n), activation=sine, dt=dt), 0) == pytest.approx(cyc)


def test_activation_swing_sees_a_slow_cycle_in_a_steady_window_only():
    """The swing term against numpy's detrended peak to peak (np.polyfit) over the last 0.5 s
    of each window: a 4 Hz roller cycle of 0.12 p-p in a held phase costs 0.12 - cap; the same
    cycle during the transient before the phase's last 0.5 s, a steady drift, and a fast rise
    cost nothing; the lead-in's rest window counts whatever t_from."""
    dt, t_offset = 0.005, -1.0
    n = 1000  # scenario time -1 .. 4 s
    t = np.arange(n) * dt + t_offset
    windows = ((-0.5, 0.0), (0.0, 2.0), (2.0, 4.0))  # rest before, two phases
    cyc = 0.06 * np.sin(2 * np.pi * 4.0 * t)
    side = np.zeros((n, 2))
    side[:, 1] = 0.2 + np.where((t >= 1.5) & (t < 2.0), cyc, 0.0)  # late in phase 1
    act = np.zeros((n, len(GROUPS)))
    act[:, 0] = np.where(t < 2.0, 0.1, 0.1 + 0.05 * (t - 2.0))  # drift in phase 2
    act[:, 1] = np.clip((t - 2.0) / 0.2, 0.0, 1.0) * 0.5  # a quick rise at 2 s
    out = outputs(np.zeros(n), activation=act, side=side, dt=dt)
    sw = np.asarray(objectives.metrics.steady_swings(out, windows, t_offset, 0.5))
    chans = np.concatenate([act, side], axis=1)
    expect = np.array([[swing_numpy(t, chans[:, c], lo, hi, 0.5) for c in range(7)]
                       for lo, hi in windows])
    np.testing.assert_allclose(sw, expect, atol=1e-9)
    assert 0.118 < sw[1, -1] < 0.15  # the cycle whole (the line's tilt adds a little)
    assert np.max(sw[2]) < 0.02 and np.max(sw[0]) < 1e-9  # the drift's line absorbs it
    obj = Objective({"activation_swing": 1.0}, t_from=0.0)
    got = float(obj(out, 0, t_offset=t_offset, smooth=False, windows=windows))
    assert got == pytest.approx(np.max(expect) - 0.04, rel=1e-9)
    assert float(Objective({"activation_swing": 1.0}, swing_cap=0.2)(
        out, 0, t_offset=t_offset, windows=windows)) == 0.0
    # the same cycle one second earlier (in phase 1's transient, before its last 0.5 s): free
    early = side.copy()
    early[:, 1] = 0.2 + np.where((t >= 0.5) & (t < 1.0), cyc, 0.0)
    out_early = outputs(np.zeros(n), activation=act, side=early, dt=dt)
    assert float(obj(out_early, 0, t_offset=t_offset, windows=windows)) == 0.0
    # at rest in the lead-in (outside t_from's window): counted
    rest = side.copy()
    rest[:, 1] = 0.2 + np.where(t < 0.0, cyc, 0.0)
    out_rest = outputs(np.zeros(n), activation=act, side=rest, dt=dt)
    assert float(obj(out_rest, 0, t_offset=t_offset, windows=windows)) == pytest.approx(
        swing_numpy(t, rest[:, 1], -0.5, 0.0, 0.5) - 0.04, rel=1e-9)
    with pytest.raises(ValueError, match="steady windows"):
        obj(out, 0, t_offset=t_offset)
    with pytest.raises(InputError, match="swing_cap"):
        Objective({"activation_swing": 1.0}, swing_cap=0.0)
    assert float(obj(out, 0, t_offset=t_offset, windows=())) == 0.0  # no windows, nothing


ALL_TERMS = {k: 1.0 for k in objectives.TERMS}
WINDOWS = ((0.0, 0.3),)


@pytest.mark.parametrize("pitch", [np.zeros(300), 4 * np.sin(2 * np.pi * T[:300] / 0.1)])
def test_finite_gradients_of_every_gradient_path_term(pitch):
    """Including the singular points (tilt exactly 0, activation exactly at the cap)."""
    ref = make_reference(pitch=0.5 * np.ones(300), roll=np.zeros(300))
    obj = Objective(ALL_TERMS, t_from=None)

    def loss(head, act):
        out = outputs(pitch)._replace(head=head, activation=act)
        return obj(out, 0, ref, smooth=True, windows=WINDOWS)

    base = outputs(pitch, activation=[0.8, 0.1, 0, 0, 0])
    for k, w in ALL_TERMS.items():  # each term alone
        o = Objective({k: w}, t_from=None)
        g = jax.grad(lambda h, o=o: o(base._replace(head=h), 0, ref, smooth=True,
                                      windows=WINDOWS))(base.head)
        assert np.all(np.isfinite(np.asarray(g))), k
    gh, ga = jax.grad(loss, argnums=(0, 1))(base.head, base.activation)
    assert np.all(np.isfinite(np.asarray(gh))) and np.all(np.isfinite(np.asarray(ga)))


def test_batched_failed_world_has_zero_gradient_others_finite():
    obj = Objective({"upright_rms": 1.0, "upright_peak": 1.0, "settling_time": 1.0}, t_from=None)
    heads = jnp.stack([outputs(np.full(50, s)).head for s in (1.0, 3.0, 1e6)])
    heads = heads.at[2, 5, 0].set(jnp.inf)  # the failed world also holds garbage
    status = jnp.array([0, 0, 1])

    def total(heads):
        def one(h, s):
            return obj(outputs(np.zeros(50))._replace(head=h), s)

        v = jax.vmap(one)(heads, status)
        return jnp.sum(jnp.where(jnp.isfinite(v), v, 0.0)), v

    g, v = jax.grad(total, has_aux=True)(heads)
    assert np.isinf(float(v[2])) and np.all(np.isfinite(np.asarray(v[:2])))
    g = np.asarray(g)
    assert np.all(np.isfinite(g))
    assert np.all(g[2] == 0) and np.any(g[1] != 0)


def test_report_exact_metrics():
    n = 1000  # 1 s: 5 deg pitch for 0.2 s, then 1 deg; roll 0.5 deg everywhere
    pitch = np.where(T[:n] < 0.2, 5.0, 1.0)
    act = np.zeros((n, len(GROUPS)))
    act[:, 1] = np.where(T[:n] < 0.2, 0.6, 0.15)  # extensor: peak 0.6, steady 0.15
    out = outputs(pitch, roll=0.5, activation=act, side=[0.1, 0.2])
    r = Objective({"upright_rms": 1.0}, t_from=None, steady_window=0.5).report(out, 0)
    assert float(r["peak_pitch_deg"]) == pytest.approx(5.0)
    assert float(r["peak_roll_deg"]) == pytest.approx(0.5)
    assert float(r["peak_tilt_deg"]) == pytest.approx(np.hypot(5.0, 0.5))
    assert float(r["rms_pitch_deg"]) == pytest.approx(np.sqrt(0.2 * 25 + 0.8 * 1), rel=1e-12)
    assert float(r["settling_time_s"]) == pytest.approx(0.2, abs=1e-12)
    assert float(r["settled"]) == 1.0
    assert float(r["peak_activation.extensor"]) == pytest.approx(0.6)
    assert float(r["steady_activation.extensor"]) == pytest.approx(0.15)
    assert float(r["steady_activation.roll_right"]) == pytest.approx(0.2)
    assert float(r["status"]) == 0
    assert "iso.pitch" not in r
    ref = make_reference(pitch=pitch)
    r = Objective({"upright_rms": 1.0}, t_from=None).report(out, 0, ref)
    assert float(r["iso.pitch"]) == pytest.approx(1.0)
    assert np.isnan(float(r["iso.roll"]))
    assert float(r["tracking_rms_deg"]) == pytest.approx(0.0, abs=1e-12)
