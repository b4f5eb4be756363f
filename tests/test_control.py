"""mjx_rider.control on its own (no MuJoCo): the derivative filter against SciPy's lfilter of
its transfer function, and the delay line's interpolation artefact that the filter removes."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.signal import lfilter

from mjx_rider import control
from mjx_rider import params as rp

DT = 0.001


def _scan(p, pitch, delay_steps=0, start=(0.0, 0.0)):
    """(channel outputs, flexor and extensor integrators) after each step of a head-pitch
    sequence (rad), roll = yaw = 0, from the integrator values ``start``."""
    angles = jnp.stack([jnp.asarray(pitch), jnp.zeros(len(pitch)), jnp.zeros(len(pitch))], 1)
    st = control.controller_init(delay_steps, angles[0])
    st = st._replace(integ=st.integ.at[:2].set(jnp.asarray(start, st.integ.dtype)))

    def step(st, a):
        st, out = control.controller_update(p, st, a, DT)
        return st, (out, st.integ[:2])

    _, (outs, integ) = jax.lax.scan(step, st, angles)
    return np.asarray(outs), np.asarray(integ)


def _run(p, pitch, delay_steps=0):
    """Flexor and extensor outputs for a head-pitch sequence (rad), roll = yaw = 0."""
    return _scan(p, pitch, delay_steps)[0]


def _d_only(kd, tau_d, delay=0.0):
    zero = rp.PID(0.0, 0.0, 0.0)
    return rp.default_params(flexor=rp.PID(0.0, 0.0, kd), extensor=zero, roll=zero, yaw=zero,
                             tau_d=tau_d, delay=delay, antiwindup=0.0)


@pytest.mark.parametrize("tau_d", [0.0, 0.004])
def test_derivative_filter_is_the_backward_euler_filter(tau_d):
    """Flexor output = its D term (kp = ki = 0) = lfilter of kd s / (tau_d s + 1) on -pitch."""
    t = np.arange(400) * DT
    pitch = -(0.1 * t + 0.0005 * np.sin(2 * np.pi * 15 * t))  # error e = -pitch: rising, wiggly
    kd = 2.0
    out = _run(_d_only(kd, tau_d), pitch)[:, 0]
    e = -pitch
    a = DT / (tau_d + DT)
    # D_k = (1 - a) D_{k-1} + a kd (e_k - e_{k-1}) / dt, with e_{-1} = 0 (controller_init)
    x = np.concatenate([[e[0]], np.diff(e)]) * kd / DT
    ref = lfilter([a], [1.0, -(1.0 - a)], x)
    ok = (ref > 0) & (ref < 1)  # inside the [0, 1] saturation of the flexor channel
    assert ok[1:].mean() > 0.9
    np.testing.assert_allclose(out[ok], ref[ok], rtol=1e-10, atol=1e-12)
    # tau_d = 0 is the plain one-step difference x (the filter is then the identity)
    np.testing.assert_allclose(_run(_d_only(kd, 0.0), pitch)[ok, 0], x[ok], rtol=1e-10)


def test_filter_removes_the_sub_step_delay_artefact():
    """Linear interpolation in the delay line low-passes the delayed signal by an amount set by
    the fractional part of delay/dt; the unfiltered D term passes that on, so its RMS zigzags in
    the delay with period dt. Measure the zigzag as the midpoint defect: at delays 10.5 and 11.5
    ms, the RMS's distance from the mean of its whole-ms neighbours (a smooth function has ~0).
    A 200 Hz component carries the artefact (measured: 11.8 % raw, 0.7 % with tau_d = 5 ms)."""
    t = np.arange(300) * DT
    pitch = -(0.004 + 0.002 * np.sin(2 * np.pi * 3 * t) + 2e-5 * np.sin(2 * np.pi * 200 * t))

    def defect(tau_d):
        r = []
        for d in (0.010, 0.0105, 0.011, 0.0115, 0.012):
            out = _run(_d_only(0.05, tau_d, delay=d), pitch, delay_steps=15)[100:, 0]
            r.append(np.sqrt(np.mean(out**2)))
        r = np.asarray(r)
        return np.max(np.abs(r[[1, 3]] - 0.5 * (r[[0, 2]] + r[[2, 4]]))) / r.mean()

    raw, filt = defect(0.0), defect(0.005)
    assert raw > 0.05  # the artefact: > 5 % within one step of delay
    assert filt < raw / 10


@pytest.mark.parametrize("antiwindup", [0.0, 10.0])
def test_antagonist_integrators_keep_their_weighted_sum_until_one_output_clips(antiwindup):
    """The flexor PID integrates -pitch and the extensor PID +pitch, so while neither output
    clips, ``ki_e * I_f + ki_f * I_e`` is constant (the algebra of ``_pid_step``). Where an
    output is clipped at 0, back-calculation raises its integrator and nothing lowers the
    other: the sum, the pair's co-contraction, ratchets up (experiments/rest_activation.py).
    Without anti-windup it stays constant through the clipping too."""
    kf, ke = rp.PID(0.5, 20.0, 0.0), rp.PID(0.8, 30.0, 0.0)
    zero = rp.PID(0.0, 0.0, 0.0)
    p = rp.default_params(flexor=kf, extensor=ke, roll=zero, yaw=zero, delay=0.0,
                          antiwindup=antiwindup, tau_d=0.0)
    t = np.arange(2000) * DT

    def weighted(integ):
        return ke.ki * integ[:, 0] + kf.ki * integ[:, 1]

    small = 0.002 * np.sin(2 * np.pi * 2.0 * t)  # both outputs inside (0, 1) throughout
    integ = _scan(p, small, start=(0.3, 0.3))[1]
    assert integ.min() > 0.25 and integ.max() < 0.35
    np.testing.assert_allclose(weighted(integ), ke.ki * 0.3 + kf.ki * 0.3, rtol=1e-9)
    big = 0.2 * np.sin(2 * np.pi * 2.0 * t)  # each output clipped at 0 half the time
    s = weighted(_scan(p, big)[1])
    if antiwindup:
        assert s[-1] > s[0] + 1.0  # the ratchet: co-contraction up
        assert np.all(np.diff(s) >= -1e-9)  # and never down
    else:
        np.testing.assert_allclose(s, 0.0, atol=1e-9)


def test_rest_activation_script_writes_its_table(tmp_path):
    """experiments/rest_activation.py on a 1 s standstill: the file it writes has a row per set
    and case, and with the reflex off every set rests where its (shared) plant puts it."""
    from _helpers import load_experiment

    mod = load_experiment("rest_activation")
    out = tmp_path / "t.md"
    assert mod.main(["--duration", "1", "--out", str(out)]) == 0
    rows = [r for r in out.read_text().splitlines() if r.startswith("| ") and "---" not in r]
    body = [r.split(" | ") for r in rows[1:]]
    assert len(body) == 3 * len(mod.load_sets())
    off = {r[3] for r in body if r[1] == "feedback = 0"}  # head pitch at the end
    assert len(off) == 1 and abs(float(off.pop())) > 5.0, off  # the tone's posture, not upright
    assert all(r[2] == "ok" for r in body)
