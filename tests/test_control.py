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


def _run(p, pitch, delay_steps=0):
    """Flexor and extensor outputs for a head-pitch sequence (rad), roll = yaw = 0."""
    angles = jnp.stack([jnp.asarray(pitch), jnp.zeros(len(pitch)), jnp.zeros(len(pitch))], 1)
    st = control.controller_init(delay_steps, angles[0])

    def step(st, a):
        st, out = control.controller_update(p, st, a, DT)
        return st, out

    _, outs = jax.lax.scan(step, st, angles)
    return np.asarray(outs)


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
